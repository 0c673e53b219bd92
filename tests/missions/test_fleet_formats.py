"""NODE_REPORT_LOCAL and the VIEW_* specs: written exactly as MOOS-IvP writes them, judged against
what the real pNodeReporter logged (../shared) and the spec strings quoted in moos-ivp-formats.md."""
from __future__ import annotations

import time

import pytest

from auvplume.formats import (NodeReport, PointSpecError, format_node_report, heading_to_yaw, parse_node_report,
                              view_circle,
                              view_point, view_polygon)
from auvplume.moos.alog import read_alog

REAL_LOGS = ["data/moos-examples/alog/moosivp-pr51-s1_alpha-2025/MOOSLog_19_6_2025_____17_34_50/"
             "MOOSLog_19_6_2025_____17_34_50.alog",
             "data/moos-examples/alog/moosivp-pr51-s10_juliet-2025/JULIET_13_6_2025_____12_40_19/"
             "JULIET_13_6_2025_____12_40_19.alog"]


@pytest.mark.parametrize("relative", REAL_LOGS)
def test_node_reports_are_written_as_the_real_pnodereporter_wrote_them(shared_file, relative):
    log = read_alog(shared_file(relative), report=False)
    reports = [str(e.value) for e in log.sorted_entries()
               if e.name == "NODE_REPORT_LOCAL" and e.src == "pNodeReporter"]
    assert len(reports) > 30
    for text in reports:
        report = parse_node_report(text)
        assert format_node_report(report) == text
        # YAW is the heading's, from the unrounded heading (HDG has two decimals)
        assert heading_to_yaw(report.heading) == pytest.approx(report.yaw, abs=1e-4)


def test_node_report_fields():
    text = format_node_report(NodeReport("bravo", 12.345, -3, 1.5, 359.999, 30, mode="MODE@ACTIVE:SEARCH",
                                         allstop="clear", index=7, yaw=heading_to_yaw(359.999), time=100.0, length=3))
    assert text == ("NAME=bravo,X=12.35,Y=-3,SPD=1.5,HDG=360,DEP=30,MODE=MODE@ACTIVE:SEARCH,ALLSTOP=clear,"
                    "INDEX=7,YAW=1.5708138,TIME=100,LENGTH=3")
    for bad in ("X=1,Y=2", "NAME=a,X=east"):
        with pytest.raises(PointSpecError):
            parse_node_report(bad)


def test_view_specs_as_moos_ivp_formats_quotes_them():
    # moos-ivp-formats.md section 8: x=10,y=20,label=sample,vertex_color=green and pts={0,0:10,0:10,10},label=survey_1
    assert view_point(10, 20, "sample", vertex_color="green") == "x=10,y=20,label=sample,vertex_color=green"
    assert view_polygon([(0, 0), (10, 0), (10, 10)], "survey_1") == "pts={0,0:10,0:10,10},label=survey_1"
    assert view_circle(5, -5, 2.5, "p90", active=False) == "x=5,y=-5,radius=2.5,active=false,label=p90"


@pytest.mark.slow
def test_the_node_reporter_stand_in_reports_nav_and_helm_mode(tmp_path, fresh_db):
    from auvplume.testing import Watcher, run_process

    import sys

    mission = tmp_path / "alpha.moos"
    mission.write_text(f"ServerHost = localhost\nServerPort = {fresh_db.port}\nCommunity = alpha\n"
                       "ProcessConfig = pNodeReporter\n{\n  AppTick = 10\n  vessel_type = UUV\n}\n")
    cmd = [sys.executable, "-m", "auvplume.apps.pNodeReporter.app", mission, "pNodeReporter"]
    with run_process(cmd), Watcher(fresh_db.port, ["NODE_REPORT_LOCAL"], "uSim") as w:
        for name, value in (("NAV_SPEED", 1.5), ("NAV_HEADING", 90.0), ("NAV_DEPTH", 30.0),
                            ("NAV_X", 70.126), ("NAV_Y", -8.5)):
            w.notify(name, value)
        first = parse_node_report(w.wait_for("NODE_REPORT_LOCAL", timeout=20).text)
        w.notify("IVPHELM_STATE", "DRIVE")
        w.notify("MODE", "ACTIVE:SEARCH")
        driving = w.wait_for("NODE_REPORT_LOCAL", lambda m: "MODE=MODE@" in m.text, timeout=20).text
    assert first.mode == "NOHELM-EVER"
    assert (first.name, first.x, first.y, first.speed, first.heading, first.depth) == ("alpha", 70.13, -8.5, 1.5, 90, 30)
    assert driving.startswith("NAME=alpha,X=70.13,Y=-8.5,SPD=1.5,HDG=90,DEP=30,TYPE=UUV,MODE=MODE@ACTIVE:SEARCH,"
                              "ALLSTOP=unknown,INDEX=")
    assert ",YAW=" not in driving and driving.endswith(",LENGTH=4")   # no NAV_YAW came


NAV = (("NAV_SPEED", 1.25), ("NAV_HEADING", 247.5), ("NAV_DEPTH", 30.125), ("NAV_YAW", -2.7), ("NAV_LAT", 71.37612345),
       ("NAV_LONG", -70.07512345), ("NAV_X", 70.126), ("NAV_Y", -8.5))
HELM = (("IVPHELM_STATE", "DRIVE"), ("IVPHELM_SUMMARY", "iter=12,modes=MODE@ACTIVE:SEARCH:SEARCH_WAYPOINT"),
        ("IVPHELM_ALLSTOP", "clear"))


@pytest.mark.slow
def test_the_stand_in_writes_what_the_real_pnodereporter_writes(tmp_path):
    """The same mail to the real pNodeReporter (AUVPLUME_MOOS_BIN or PATH; skipped without it)
    and to the stand-in, each on a MOOSDB of its own: the same report but for TIME and INDEX."""
    import sys

    from auvplume.testing import MoosDB, Watcher, moos_ivp_program, run_process

    real = moos_ivp_program("pNodeReporter")
    if real is None:
        pytest.skip("the real pNodeReporter is not in AUVPLUME_MOOS_BIN or on PATH")
    reports = {}
    for name, program in (("real", [real]), ("stand_in", [sys.executable, "-m", "auvplume.apps.pNodeReporter.app"])):
        with MoosDB(None, "--community", "alpha") as db:
            mission = tmp_path / f"{name}.moos"
            mission.write_text(f"ServerHost = localhost\nServerPort = {db.port}\nCommunity = alpha\n"
                               "LatOrigin = 71.376\nLongOrigin = -70.077\n"
                               "ProcessConfig = pNodeReporter\n{\n  AppTick = 4\n  CommsTick = 4\n"
                               "  vessel_type = UUV\n  platform_length = 4\n  platform_color = yellow\n}\n")
            with run_process([*program, mission, "pNodeReporter"]), Watcher(db.port, ["NODE_REPORT_LOCAL"], "sim") as w:
                for _ in range(60):
                    for var, value in NAV + HELM:
                        w.notify(var, value)
                    found = [m for m in w.messages("NODE_REPORT_LOCAL") if "MODE=MODE@" in m.text]
                    if found:
                        break
                    time.sleep(0.5)
                reports[name] = w.wait_for("NODE_REPORT_LOCAL", lambda m: "MODE=MODE@" in m.text, timeout=30).text
    strip = lambda text: ",".join(p for p in text.split(",") if not p.startswith(("TIME=", "INDEX=")))
    print(reports)
    assert strip(reports["stand_in"]) == strip(reports["real"])
