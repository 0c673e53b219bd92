"""The .moos reader: MOOS' rules, real MOOS-IvP missions, typed getters and their errors."""
from __future__ import annotations

import pytest

from auvplume.moos.mission import ConfigError, MissionFile

MISSIONS = "data/moos-examples/missions/moos-ivp"


def test_every_example_mission_parses(shared_file):
    root = shared_file(MISSIONS)
    files = sorted(root.rglob("*.moos"))
    assert len(files) >= 20
    for path in files:
        mission = MissionFile.load(path, {"VNAME": "abe", "WARP": "2", "MOOS_PORT": "9001",
                                          "VPORT": "9001", "XMODE": "SIM"})
        if not path.name.startswith("plug_origin"):   # a plug of globals only
            assert mission.process_names(), path
        for name in mission.process_names():
            assert mission.process_config(name).items(), (path, name)
        # The globals every app reads must be well formed once the template is expanded.
        assert mission.server_port > 0 and mission.time_warp > 0


def test_alpha_globals_and_blocks(shared_file):
    mission = MissionFile.load(shared_file(f"{MISSIONS}/s1_alpha/alpha.moos"))
    assert mission.server_host == "localhost"
    assert mission.server_port == 9000
    assert mission.community == "alpha"
    assert mission.time_warp == 1.0
    assert mission.lat_origin == pytest.approx(43.8253)     # the commented-out MIT datum is ignored
    assert mission.long_origin == pytest.approx(-70.3304)
    assert "ANTLER" in mission.process_names()
    antler = mission.process_config("antler")               # case-insensitive block names
    runs = antler.get_all("RUN")
    assert runs[0] == "MOOSDB        @ NewConsole = false"
    assert runs[-1] == "pRealm	      @ NewConsole = false"
    assert len(runs) == 9
    assert antler.get_int("MSBetweenLaunches") == 200
    logger = mission.process_config("pLogger")
    assert logger.get_all("log") == ["IVPHELM_LIFE_EVENT @ 0 NOSYNC", "REPORT @ 0 NOSYNC",
                                     "BHV_SETTINGS @ 0 NOSYNC", "SUMMARY @ 0 NOSYNC"]
    assert logger.get_all("WildCardOmitPattern") == ["*_STATUS", "DB_VARSUMMARY", "DB_RWSUMMARY"]
    assert logger.get_bool("wildcardlogging") is True
    assert logger.get_bool("LogAuxSrc") is True
    assert logger.get_float("AppTick") == 8.0
    assert set(logger.unused_keys()) == {"AsyncLog", "WildCardExclusionLog"}


def test_berta_template_with_tagged_includes(shared_file):
    path = shared_file(f"{MISSIONS}/m2_berta/meta_vehicle.moos")
    mission = MissionFile.load(path, {"VNAME": "abe", "MOOS_PORT": "9001", "WARP": "10",
                                      "XMODE": "SIM", "START_POS": "0,0", "MAX_SPD": "2",
                                      "PSHARE_PORT": "9201"})
    assert mission.community == "abe"
    assert mission.server_port == 9001
    assert mission.time_warp == 10.0
    assert mission.lat_origin == pytest.approx(43.8253)
    names = mission.process_names()
    assert "uSimMarineV22" in names and "iM300" not in names
    assert mission.process_config("uSimMarineV22").get("start_pos") == "0,0, 0"
    assert mission.process_config("pHostInfo").get("default_hostip_force") == "localhost"
    runs = mission.process_config("ANTLER").get_all("Run")
    assert "uSimMarineV22  @ NewConsole = false" in runs
    assert not any(r.startswith("iM300") for r in runs)


def test_unexpanded_template_gives_a_clear_error(shared_file):
    mission = MissionFile.load(shared_file(f"{MISSIONS}/m2_berta/meta_vehicle.moos"))
    with pytest.raises(ConfigError, match=r"ServerPort.*\$\(MOOS_PORT\).*meta_vehicle\.moos:6"):
        mission.server_port
    assert any("undefined macro" in w for w in mission.warnings)


MOOS_RULES = """\
// a comment
ServerPort = 9127   // trailing comment
Community = my ${UNDEFINED_X} moos // comment
define: SPEED = 2.5
LatOrigin = 43.5
url = "http://example.org" // the quoted // is kept

ProcessConfig = pApp
{
  AppTick = 4
  speed = ${SPEED}
  Mode = Fast
  name = hello world
  empty =
  list = []
  # note = a hash line is a parameter to MOOS
  Log = A @ 0
  log = B @ 1
  bad = 12x
  ServerPort = 1
}

ProcessConfig = pOther {
  x = 1
}

ProcessConfig = pApp
{
  AppTick = 99
}
"""


def mission_from(tmp_path, text=MOOS_RULES, name="m.moos"):
    path = tmp_path / name
    path.write_text(text)
    return MissionFile.load(path)


def test_moos_rules(tmp_path, monkeypatch):
    monkeypatch.delenv("UNDEFINED_X", raising=False)
    mission = mission_from(tmp_path)
    assert mission.server_port == 9127
    assert mission.community == "myUNDEFINED_Xmoos"      # blanks removed, bare name for unknown ${}
    assert any("UNDEFINED_X" in w for w in mission.warnings)
    assert mission.global_value("URL") == "http://example.org"
    app = mission.process_config("PAPP")
    assert app.get_float("AppTick") == 4.0                  # the first block of a name wins
    assert app.get_float("SPEED") == 2.5                    # define: expansion
    assert app.get("name") == "hello world"                 # inner blanks preserved in blocks
    assert app.get("empty") is None and app.get("list") == "[]"
    assert app.get("# note") == "a hash line is a parameter to MOOS"
    assert app.get_all("LOG") == ["A @ 0", "B @ 1"]
    assert app.get_choice("mode", ["slow", "fast"]) == "fast"
    assert "pOther" not in mission.process_names()          # "{" on the ProcessConfig line
    assert any("pOther" in w for w in mission.warnings)
    assert mission.process_config("nothing").items() == []
    assert mission.time_warp == 1.0 and mission.server_host == "localhost"


def test_environment_variables_expand(tmp_path, monkeypatch):
    monkeypatch.setenv("AUVPLUME_TEST_PORT", "9555")
    mission = mission_from(tmp_path, "ServerPort = ${AUVPLUME_TEST_PORT}\n")
    assert mission.server_port == 9555


def test_typed_getter_errors_name_key_file_and_line(tmp_path):
    app = mission_from(tmp_path).process_config("pApp")
    with pytest.raises(ConfigError, match=r"'bad' = '12x' is not a number .*m\.moos:19"):
        app.get_float("bad")
    with pytest.raises(ConfigError, match=r"'bad'.*integer.*m\.moos:19"):
        app.get_int("BAD")
    with pytest.raises(ConfigError, match=r"'AppTick' = '4' is outside \[5, 10\].*m\.moos:10"):
        app.get_float("apptick", lo=5, hi=10)
    with pytest.raises(ConfigError, match=r"'Mode' = 'Fast' is not one of slow, medium.*m\.moos:12"):
        app.get_choice("mode", ["slow", "medium"])
    with pytest.raises(ConfigError, match=r"boolean.*m\.moos:12"):
        app.get_bool("mode")
    with pytest.raises(ConfigError, match=r"missing parameter 'gain' in ProcessConfig = pApp of .*m\.moos"):
        app.get_float("gain")
    assert app.get_float("gain", 1.5) == 1.5
    assert app.get_int("AppTick") == 4
    assert app.get_bool("AppTick") is True                   # MOOS: a number > 0 is true


def test_unused_keys_lists_unread_parameters(tmp_path):
    app = mission_from(tmp_path).process_config("pApp")
    app.get("speed")
    app.get_all("log")
    assert app.unused_keys() == ["Mode", "name", "list", "bad", "ServerPort"]


def test_errors_in_included_files_point_at_them(tmp_path):
    (tmp_path / "plug.moos").write_text("ProcessConfig = pX\n{\n  gain = loud\n}\n")
    top = tmp_path / "top.moos"
    top.write_text("ServerPort = 9000\n#include plug.moos\n")
    block = MissionFile.load(top).process_config("pX")
    with pytest.raises(ConfigError, match=r"plug\.moos:3"):
        block.get_float("gain")


def test_defines_reach_the_reader(tmp_path):
    path = tmp_path / "t.moos"
    path.write_text("ServerPort = $(PORT)\nCommunity = %(NAME)\n#ifdef SIM\nMOOSTimeWarp = 5\n#endif\n")
    mission = MissionFile.load(path, {"PORT": "9100", "NAME": "abe", "SIM": "yes"})
    assert (mission.server_port, mission.community, mission.time_warp) == (9100, "ABE", 5.0)
    assert MissionFile.load(path, {"PORT": "9100", "NAME": "abe"}).time_warp == 1.0
