"""``auvplume share`` (pShare): routes read as pShare reads them, and messages carried between two
real MOOSDBs over real UDP, ours to ours and ours <-> the real pShare (AUVPLUME_MOOS_BIN or PATH;
skipped without it). The expected routes are written out from pShare's own help and example; the
messages are judged by what a watcher on the far DB receives, against what was posted."""
from __future__ import annotations

import socket
import struct
import sys
import time
from pathlib import Path

import pytest

from auvplume.moos.codec import DataType, Message, MsgType, encode_message, encode_packet
from auvplume.moos.share_routes import Address, RouteError, RoutingTable, check_datagram
from auvplume.testing import MoosDB, Watcher, auvplume_command, moos_ivp_program, run_process

# --- routes, as pShare's help and example describe them (no sockets) ----------------------------


def test_long_hand_outputs_and_inputs():
    table = RoutingTable()
    table.add_output_config("src_name = X,dest_name=A,route=multicast_8")
    table.add_output_config("src_name = Z, route = oceanai.mit.edu:9020")
    table.add_output_config("src_name = P,dest_name = H,route=multicast_9 & robots.ox.ac.uk:10200 & 178.4.5.6:9001")
    assert [(r.dest_name, r.address) for r in table.plain["X"]] == [("A", Address("224.1.1.11", 24468, True))]
    assert [(r.dest_name, str(r.address)) for r in table.plain["Z"]] == [("Z", "oceanai.mit.edu:9020")]
    assert [str(r.address) for r in table.plain["P"]] == ["224.1.1.11:24469", "robots.ox.ac.uk:10200", "178.4.5.6:9001"]
    table.add_input_config("route = localhost:9069 & multicast_9 & multicast_65")
    assert table.input_summary() == ("224.1.1.11:24469:multicast_9,224.1.1.11:24525:multicast_65,"
                                     "localhost:9069")
    assert table.output_summary() == ("P->H:224.1.1.11:24469:multicast_9 & H:robots.ox.ac.uk:10200 & "
                                      "H:178.4.5.6:9001, X->A:224.1.1.11:24468:multicast_8, Z->Z:oceanai.mit.edu:9020")


def test_shorthand_outputs():
    table = RoutingTable(multicast_base_port=9061, multicast_address="224.1.1.12")
    table.add_shorthand_output("VAR1->Var2:18.38.2.158:10007@4.0")
    table.add_shorthand_output("VAR3->VAR3b:multicast_8 & multicast_2 & oranges:oceanai.mit.edu:10007")
    (var1,) = table.plain["VAR1"]
    assert (var1.dest_name, str(var1.address), var1.frequency) == ("Var2", "18.38.2.158:10007", 4.0)
    assert [(r.dest_name, str(r.address), r.address.multicast) for r in table.plain["VAR3"]] == [
        ("VAR3b", "224.1.1.12:9069", True), ("VAR3", "224.1.1.12:9063", True),
        ("oranges", "oceanai.mit.edu:10007", False)]
    for bad in ("VAR1", "VAR1->", "VAR1->nowhere", "A->B:C:host:1", "A->multicast_300", "A->h:port"):
        with pytest.raises(RouteError):
            table.add_shorthand_output(bad)


def test_wildcard_shares_name_what_they_forward():
    table = RoutingTable()
    assert table.add_shorthand_output("*_WARNING:ST?->localhost:8009@10.0") == [("*_WARNING", "ST?")]
    table.add_shorthand_output("V*:GPS->shared_:localhost:8010")
    table.add_output_config("src_name=*_X,dest_name=^,route=localhost:8011")
    names = lambda key, source: [(r.dest_name, r.address.port) for r in table.routes_for(key, source)]
    assert names("HOT_WARNING", "STA") == [("HOT_WARNING", 8009)]
    assert names("HOT_WARNING", "STAB") == []
    assert names("VX", "GPS") == [("shared_VX", 8010)]
    assert names("VX", "GPS2") == []
    assert names("NAV_X", "anyone") == [("NAV", 8011)]
    assert table.shares("VX", "GPS") and not table.shares("VX", "pNav")


def test_a_restated_route_replaces_the_old_and_limits_apply():
    table = RoutingTable()
    table.add_output_config("src_name=A,route=localhost:9000,max_shares=2")
    (route,) = table.plain["A"]
    route.shares = 2
    assert not route.active(time.monotonic())
    table.add_output_config("src_name=A,route=localhost:9000,max_shares=3")
    (route,) = table.plain["A"]
    assert route.max_shares == 3 and route.active(time.monotonic())


def test_datagrams_that_are_not_one_notification_are_refused():
    good = Message(MsgType.NOTIFY, DataType.STRING, "X", source="a", time=10.0, payload=b"v")
    assert check_datagram(encode_message(good)).text == "v"
    bad = [encode_message(good)[:-1], encode_message(good) + b"\0", encode_packet([good]),
           encode_message(Message(MsgType.REGISTER, DataType.DOUBLE, "X", time=1.0)),
           encode_message(Message(MsgType.NOTIFY, "Q", "X", time=1.0)),
           encode_message(Message(MsgType.NOTIFY, DataType.DOUBLE, "", time=1.0)),
           encode_message(Message(MsgType.NOTIFY, DataType.DOUBLE, "X", time=float("nan"))), b"", b"\xff" * 60]
    for data in bad:
        with pytest.raises(ValueError):
            check_datagram(data)


# --- two communities over UDP --------------------------------------------------------------------

def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_mission(folder: Path, name: str, db_port: int, *config: str) -> Path:
    path = folder / f"{name}.moos"
    body = "\n".join(f"  {line}" for line in config)
    path.write_text(f"ServerHost = localhost\nServerPort = {db_port}\nCommunity = {name}\n\n"
                    f"ProcessConfig = pShare\n{{\n{body}\n}}\n")
    return path


def status(watcher: Watcher, predicate=lambda counts: True, timeout: float = 20.0) -> dict[str, int]:
    """The next PSHARE_STATUS whose counts satisfy ``predicate``."""
    parse = lambda m: {k: int(v) for k, v in (item.split("=") for item in m.text.split(","))}
    since = max(0, len(watcher.mail) - 1)
    return parse(watcher.wait_for("PSHARE_STATUS", lambda m: predicate(parse(m)), timeout, since=since))


BINARY = bytes(range(256)) * 8 + b"\0\0tail\xff"
VALUES = [("S_DOUBLE", 3.25), ("S_NEGATIVE", -1e300), ("S_STRING", "x=1,y=2,label=a b"),
          ("S_UTF8", "température 5 °C"), ("S_EMPTY", ""), ("S_BINARY", BINARY),
          ("S_BIG_BINARY", bytes(40_000))]
KIND = {float: DataType.DOUBLE, str: DataType.STRING, bytes: DataType.BINARY}


def post_values(watcher: Watcher, prefix: str = "") -> list[tuple[str, object, float]]:
    posted = []
    for i, (name, value) in enumerate(VALUES):
        stamp = watcher.moos_time() - 100 + i
        watcher.notify(prefix + name, value, time=stamp)
        posted.append((prefix + name, value, stamp))
    return posted


def check_arrived(watcher: Watcher, posted, rename=lambda name: name, source: str = "") -> None:
    for name, value, stamp in posted:
        m = watcher.wait_for(rename(name), timeout=15)
        assert m.data_type == KIND[type(value)], name
        assert (m.double if isinstance(value, float) else m.payload) == (
            value.encode() if isinstance(value, str) else value), name
        assert m.time == pytest.approx(stamp, abs=1e-6), name
        assert m.source == source, name


@pytest.fixture
def two_dbs():
    with MoosDB(None, "--community", "shore") as shore, MoosDB(None, "--community", "alpha") as alpha:
        yield shore, alpha


def start_ours(mission: Path, *extra: str):
    return run_process(auvplume_command("share", mission, "pShare", "--lifetime=300", *extra))


def start_real(program: str, mission: Path):
    return run_process([program, str(mission), "pShare"])


def ready(watcher: Watcher, real: bool = False) -> None:
    """The pShare on ``watcher``'s DB is connected and has registered."""
    watcher.wait_for("PSHARE_OUTPUT_SUMMARY" if real else "PSHARE_STATUS", timeout=20)


@pytest.mark.slow
def test_ours_to_ours_every_type_renamed_and_in_order(tmp_path, two_dbs):
    shore, alpha = two_dbs
    inbox = free_udp_port()
    outputs = [f"output = src_name = {n}, dest_name = {n}_ALPHA, route = localhost:{inbox}" for n, _ in VALUES]
    sender = write_mission(tmp_path, "alpha", alpha.port, *outputs)
    receiver = write_mission(tmp_path, "shore", shore.port, f"input = route = localhost:{inbox}")
    with start_ours(receiver), start_ours(sender), Watcher(alpha.port, ["PSHARE_STATUS"], "poster") as a, \
            Watcher(shore.port, ["PSHARE_STATUS", *(f"{n}_ALPHA" for n, _ in VALUES)], "reader") as s:
        ready(a), ready(s)
        posted = post_values(a)
        check_arrived(s, posted, lambda n: n + "_ALPHA", source="poster")
        assert s.latest("S_STRING_ALPHA").community == "alpha"
        received = status(s, lambda c: c["posted"] >= len(VALUES))
        sent = status(a, lambda c: c["sent"] >= len(VALUES))
    assert sent["sent"] == received["received"] == received["posted"] == len(VALUES)
    assert received["refused_bad"] == received["refused_oversized"] == 0


@pytest.mark.slow
def test_bad_and_oversized_datagrams_are_counted_and_nothing_else_is_lost(tmp_path, fresh_db):
    inbox = free_udp_port()
    mission = write_mission(tmp_path, "shore", fresh_db.port, f"input = route = localhost:{inbox}")
    good = lambda i: encode_message(Message(MsgType.NOTIFY, DataType.DOUBLE, "GOOD", source="far_app",
                                            time=1000.0 + i, double=float(i)))
    hostile = [b"", b"garbage" * 10, good(0)[:-3], good(0) + b"x", encode_packet([Message(
        MsgType.NOTIFY, DataType.DOUBLE, "GOOD", time=1.0, double=-1.0)]), struct.pack("<i", 2 ** 31 - 1) * 20,
        encode_message(Message(MsgType.NOTIFY, DataType.DOUBLE, "GOOD", time=float("inf"), double=-1.0)),
        encode_message(Message(MsgType.REGISTER, DataType.DOUBLE, "GOOD", time=1.0))]
    oversized = [encode_message(Message(MsgType.NOTIFY, DataType.BINARY, "GOOD", time=1.0, payload=bytes(n)))
                 for n in (49 * 1024, 65_000)]
    with start_ours(mission) as share, Watcher(fresh_db.port, ["PSHARE_STATUS", "GOOD"]) as w:
        ready(w)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
            for i, bad in enumerate(hostile + oversized):
                out.sendto(good(i), ("127.0.0.1", inbox))
                out.sendto(bad, ("127.0.0.1", inbox))
            n_good = len(hostile) + len(oversized)
            counts = status(w, lambda c: c["received"] >= 2 * n_good)
            assert share.alive()
        values = sorted(m.double for m in w.messages("GOOD"))
    assert values == [float(i) for i in range(n_good)]
    assert all(m.source == "far_app" for m in w.messages("GOOD"))
    assert counts["refused_bad"] == len(hostile)
    assert counts["refused_oversized"] == len(oversized)
    assert counts["posted"] == n_good
    assert "refused a datagram" in share.output()


@pytest.mark.slow
def test_too_large_to_send_is_reported_and_the_next_goes(tmp_path, two_dbs):
    shore, alpha = two_dbs
    inbox = free_udp_port()
    sender = write_mission(tmp_path, "alpha", alpha.port, f"output = BLOB->localhost:{inbox}")
    receiver = write_mission(tmp_path, "shore", shore.port, f"input = route = localhost:{inbox}")
    with start_ours(receiver), start_ours(sender) as out, Watcher(alpha.port, ["PSHARE_STATUS"], "poster") as a, \
            Watcher(shore.port, ["PSHARE_STATUS", "BLOB"]) as s:
        ready(a), ready(s)
        a.notify("BLOB", bytes(49 * 1024))
        a.notify("BLOB", b"small")
        assert s.wait_for("BLOB").payload == b"small"
        counts = status(a, lambda c: c["not_sent_oversized"] == 1 and c["sent"] == 1)
        assert "exceeded payload size of 48 kB" in out.output()
    assert len(s.messages("BLOB")) == 1 and counts["sent"] == 1


@pytest.mark.slow
def test_wildcards_commands_white_list_and_no_echo(tmp_path, two_dbs):
    shore, alpha = two_dbs
    to_shore, to_alpha = free_udp_port(), free_udp_port()
    vehicle = write_mission(tmp_path, "alpha", alpha.port, f"output = src_name = VIEW_*, route = localhost:{to_shore}",
                            f"input = route = localhost:{to_alpha}, white_list = DEPLOY & RETURN* & VIEW_*")
    shoreside = write_mission(tmp_path, "shore", shore.port, f"input = route = localhost:{to_shore}")
    with start_ours(shoreside), start_ours(vehicle), Watcher(alpha.port, ["PSHARE_STATUS", "DEPLOY", "RETURN_NOW",
                                                                           "SECRET"], "veh") as a, \
            Watcher(shore.port, ["PSHARE_STATUS", "PSHARE_OUTPUT_SUMMARY", "VIEW_POINT", "VIEW_CIRCLE"], "op") as s:
        ready(a), ready(s)
        a.notify("VIEW_POINT", "x=1,y=2,label=a")
        a.notify("VIEW_CIRCLE", "x=1,y=2,radius=5")
        assert s.wait_for("VIEW_POINT").text == "x=1,y=2,label=a"
        assert s.wait_for("VIEW_CIRCLE").source == "veh"
        # the shore opens a route to the vehicle at run time, as uFldShoreBroker does
        s.notify("PSHARE_CMD", f"cmd=output,src_name=DEPLOY,route=localhost:{to_alpha}")
        s.notify("PSHARE_CMD", f"cmd=output,src_name=SECRET,route=localhost:{to_alpha}")
        s.notify("PSHARE_CMD", f"cmd=output,src_name=RETURN_NOW,route=localhost:{to_alpha}")
        s.wait_for("PSHARE_OUTPUT_SUMMARY", lambda m: "RETURN_NOW->" in m.text, timeout=10)
        for name, value in (("SECRET", "x"), ("DEPLOY", "true"), ("RETURN_NOW", "false")):
            s.notify(name, value)
        assert a.wait_for("DEPLOY").text == "true"
        assert a.wait_for("RETURN_NOW").text == "false"
        # a VIEW_* variable coming back in is not posted again (no bounce between two pShares)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
            out.sendto(encode_message(Message(MsgType.NOTIFY, DataType.STRING, "VIEW_POINT", source="other",
                                              time=a.moos_time(), payload=b"x=9,y=9")), ("127.0.0.1", to_alpha))
        counts = status(a, lambda c: c["not_white_listed"] >= 1 and c["echoes"] >= 1)
        assert a.messages("SECRET") == []
    assert counts["refused_bad"] == 0 and counts["posted"] == 2
    assert [m.text for m in s.messages("VIEW_POINT")] == ["x=1,y=2,label=a"]


# --- against the real pShare -----------------------------------------------------------------------

@pytest.fixture
def real_pshare():
    program = moos_ivp_program("pShare")
    if program is None:
        pytest.skip("the real pShare is not in AUVPLUME_MOOS_BIN or on PATH")
    return program


@pytest.mark.slow
@pytest.mark.parametrize("direction", ["ours_to_real", "real_to_ours"])
def test_interop_with_the_real_pshare(tmp_path, two_dbs, real_pshare, direction):
    shore, alpha = two_dbs
    inbox = free_udp_port()
    outputs = [f"output = src_name = {n}, dest_name = R_{n}, route = localhost:{inbox}" for n, _ in VALUES]
    sender = write_mission(tmp_path, "alpha", alpha.port, *outputs)
    receiver = write_mission(tmp_path, "shore", shore.port, f"input = route = localhost:{inbox}")
    real_sends = direction == "real_to_ours"
    start_sender = (lambda: start_real(real_pshare, sender)) if real_sends else (lambda: start_ours(sender))
    start_receiver = (lambda: start_ours(receiver)) if real_sends else (lambda: start_real(real_pshare, receiver))
    with start_receiver(), start_sender(), Watcher(alpha.port, ["PSHARE_STATUS", "PSHARE_OUTPUT_SUMMARY"], "poster") as a, \
            Watcher(shore.port, ["PSHARE_STATUS", "PSHARE_OUTPUT_SUMMARY",
                                 *(f"R_{n}" for n, _ in VALUES)], "reader") as s:
        ready(a, real=real_sends), ready(s, real=not real_sends)
        posted = post_values(a)
        check_arrived(s, posted, lambda n: "R_" + n, source="poster")
        counts = status(s if real_sends else a, lambda c: c["posted" if real_sends else "sent"] >= len(VALUES))
    print(f"{direction}: {len(VALUES)} of {len(VALUES)} messages arrived; our counts: {counts}")
    assert counts["refused_bad"] == counts["refused_oversized"] == 0


def test_launch_runs_the_embedded_pshare_when_the_real_one_is_not_found(tmp_path, monkeypatch):
    from auvplume.moos.launcher import build_children
    from auvplume.moos.mission import MissionFile

    monkeypatch.setenv("PATH", str(tmp_path))
    mission = tmp_path / "m.moos"
    mission.write_text("ServerPort = 9001\nProcessConfig = ANTLER\n{\n  Run = MOOSDB @ NewConsole = false\n"
                       "  Run = pShare @ NewConsole = false ~ pShare_alpha\n}\n")
    children, _ = build_children(MissionFile.load(mission), str(mission))
    assert children[1].argv[1:] == ["-m", "auvplume", "share", str(mission), "pShare_alpha"]


def test_launch_runs_the_node_reporter_stand_in_when_the_real_one_is_not_found(tmp_path, monkeypatch):
    from auvplume.moos.launcher import build_children
    from auvplume.moos.mission import MissionFile

    monkeypatch.setenv("PATH", str(tmp_path))
    mission = tmp_path / "m.moos"
    mission.write_text("ProcessConfig = ANTLER\n{\n  Run = pNodeReporter @ NewConsole = false\n}\n")
    children, _ = build_children(MissionFile.load(mission), str(mission))
    assert children[0].argv[1:] == ["-m", "auvplume.apps.pNodeReporter.app", str(mission), "pNodeReporter"]


MULTICAST_SCENARIO = """
import json, sys, tempfile
from pathlib import Path
from auvplume.testing import MoosDB, Watcher, auvplume_command, run_process
base, folder = int(sys.argv[1]), Path(sys.argv[2])
def mission(name, port, line):
    path = folder / f"{name}.moos"
    path.write_text(f"ServerPort = {port}\\nCommunity = {name}\\nProcessConfig = pShare\\n{{\\n"
                    f"  multicast_base_port = {base}\\n  {line}\\n}}\\n")
    return path
with MoosDB(None, "--community", "alpha") as a_db, MoosDB(None, "--community", "shore") as s_db, \\
        MoosDB(None, "--community", "bravo") as b_db:
    share = lambda m: run_process(auvplume_command("share", m, "pShare", "--lifetime=120"))
    with share(mission("shore", s_db.port, "input = route = multicast_7")), \\
            share(mission("bravo", b_db.port, "input = route = multicast_7")), \\
            share(mission("alpha", a_db.port, "output = CH_X->CH_Y:multicast_7")), \\
            Watcher(a_db.port, ["PSHARE_STATUS"]) as a, Watcher(s_db.port, ["PSHARE_STATUS", "PSHARE_INPUT_SUMMARY", "CH_Y"]) as s, \\
            Watcher(b_db.port, ["PSHARE_STATUS", "CH_Y"]) as b:
        for w in (a, s, b):
            w.wait_for("PSHARE_STATUS", timeout=30)
        a.notify("CH_X", "over the group")
        print(json.dumps({"shore": s.wait_for("CH_Y").text, "bravo": b.wait_for("CH_Y").text,
                          "summary": s.wait_for("PSHARE_INPUT_SUMMARY").text}))
"""


@pytest.mark.slow
def test_multicast_channels_reach_every_listener(tmp_path):
    """multicast_N is the group 224.1.1.11 on base port + N: two communities listening on one channel
    both get it. Run in a network namespace of the test's own, its group routed over its loopback,
    so that no datagram leaves this computer (skipped when namespaces cannot be made)."""
    import json
    import os
    import shutil
    import subprocess

    if shutil.which("ip") is None or os.geteuid() != 0:
        pytest.skip("needs root and iproute2 to make a network namespace")
    ns = f"t23m{os.getpid() % 100000}"
    if subprocess.run(["ip", "netns", "add", ns], capture_output=True).returncode:
        pytest.skip("cannot make a network namespace")
    try:
        for cmd in (["link", "set", "lo", "up", "multicast", "on"], ["route", "add", "224.0.0.0/4", "dev", "lo"]):
            subprocess.run(["ip", "-n", ns, *cmd], check=True, capture_output=True)
        base = free_udp_port()
        done = subprocess.run(["ip", "netns", "exec", ns, sys.executable, "-c", MULTICAST_SCENARIO, str(base),
                               str(tmp_path)], capture_output=True, text=True, timeout=180)
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result == {"shore": "over the group", "bravo": "over the group",
                      "summary": f"224.1.1.11:{base + 7}:multicast_7"}
