"""missions/fleet: the shoreside and vehicle templates expanded by auvplume.fleet and launched
(MOOSDB, pShare, pNodeReporter of each community), carrying what the layout says each way; the
search split. The expected routes are written out by hand from the layout."""
from __future__ import annotations

import sys
import time

import pytest

from auvplume.fleet import expand_fleet, free_udp_port, plan_fleet, search_boxes
from auvplume.formats import parse_node_report
from auvplume.moos.launcher import free_port
from auvplume.moos.mission import MissionFile
from auvplume.testing import Watcher, run_process, wait_for_port


def test_the_area_is_split_into_boxes_along_x():
    assert search_boxes((0, 0, 140, 70), 1) == [[(0, 0), (140, 0), (140, 70), (0, 70)]]
    boxes = search_boxes((-30, 10, 60, 40), 3)
    assert [b[0][0] for b in boxes] == [-30, 0, 30] and [b[1][0] for b in boxes] == [0, 30, 60]
    with pytest.raises(ValueError):
        search_boxes((0, 0, 0, 10), 2)


def test_the_layout_is_moos_ivps(tmp_path):
    plans = plan_fleet(3)
    assert [(p.name, p.moos_port, p.pshare_port) for p in plans] == [
        ("alpha", 9001, 9201), ("bravo", 9002, 9202), ("charlie", 9003, 9203)]
    shore, alpha, bravo, charlie = expand_fleet(tmp_path, plans, {"WARP": "10"})
    shore_share = MissionFile.load(shore).process_config("pShare")
    assert MissionFile.load(shore).server_port == 9000
    outputs = shore_share.get_all("output")
    assert "src_name = DEPLOY_ALL, dest_name = DEPLOY, route = localhost:9201&localhost:9202&localhost:9203" in outputs
    assert "src_name = RETURN_BRAVO, dest_name = RETURN_REQ, route = localhost:9202" in outputs
    assert shore_share.get("input") == "route = localhost:9200"
    vehicle = MissionFile.load(bravo)
    share = vehicle.process_config("pShare")
    assert (vehicle.server_port, vehicle.community) == (9002, "bravo")
    assert share.get("input").startswith("route = localhost:9202, white_list = DEPLOY & ")
    assert "NODE_REPORT_LOCAL->NODE_REPORT:localhost:9200" in share.get_all("output")
    assert ("src_name = PLUME_DETECTOR_CONFIRMED_LIST, dest_name = PEER_CONFIRMED_LIST, "
            "route = localhost:9201&localhost:9203") in share.get_all("output")
    assert vehicle.process_config("pSurveyPlanner").get("survey_on_confirmation") == "true"
    assert "points = 46.6667,0 : 93.3333,0 : 93.3333,70 : 46.6667,70" in (tmp_path / "targ_bravo.bhv").read_text()


def launch(mission, only):
    return run_process([sys.executable, "-m", "auvplume", "launch", mission, only, "--exit-with-parent"])


@pytest.mark.slow
def test_shoreside_and_two_vehicles_share_what_the_layout_says(tmp_path):
    plans = plan_fleet(2, ports="free")
    shore_port, shore_pshare = free_port(), free_udp_port()
    shore, alpha, bravo = expand_fleet(tmp_path, plans, {"WARP": "1", "LOG_DIR": str(tmp_path)}, shore_port,
                                       shore_pshare)
    with launch(shore, "MOOSDB,pShare"), launch(alpha, "MOOSDB,pShare,pNodeReporter"), \
            launch(bravo, "MOOSDB,pShare,pNodeReporter"):
        for port in (shore_port, plans[0].moos_port, plans[1].moos_port):
            wait_for_port(port, timeout=30)
        with Watcher(shore_port, ["NODE_REPORT", "VIEW_POINT", "MODE", "PSHARE_STATUS"], "op") as op, \
                Watcher(plans[0].moos_port, ["DEPLOY", "RETURN_REQ", "PEER_CONFIRMED_LIST", "PSHARE_STATUS"],
                        "uSimAUV") as a, \
                Watcher(plans[1].moos_port, ["DEPLOY", "RETURN_REQ", "PEER_CONFIRMED_LIST", "PSHARE_STATUS"],
                        "uSimAUV") as b:
            for w in (op, a, b):
                w.wait_for("PSHARE_STATUS", timeout=30)
            for w, x in ((a, 10.0), (b, 80.0)):
                for name, value in (("NAV_SPEED", 1.5), ("NAV_HEADING", 90.0), ("NAV_DEPTH", 30.0), ("NAV_X", x),
                                    ("NAV_Y", -5.0), ("IVPHELM_STATE", "DRIVE"), ("MODE", "ACTIVE:SEARCH")):
                    w.notify(name, value)
                w.notify("VIEW_POINT", f"x={x:g},y=-5,label=here")
            names, deadline = set(), time.monotonic() + 30
            while names != {"alpha", "bravo"} and time.monotonic() < deadline:
                for w in (a, b):   # a helm's state and summary keep coming (pNodeReporter: NOHELM after 5 s)
                    w.notify("IVPHELM_STATE", "DRIVE")
                    w.notify("IVPHELM_SUMMARY", "iter=1,modes=MODE@ACTIVE:SEARCH")
                names |= {parse_node_report(m.text).name for m in op.messages("NODE_REPORT") if "MODE=MODE@ACTIVE" in m.text}
                time.sleep(0.5)
            assert names == {"alpha", "bravo"}
            op.wait_for("VIEW_POINT", lambda m: m.community == "bravo", timeout=20)
            views = {m.community: m.text for m in op.messages("VIEW_POINT")}
            assert views == {"alpha": "x=10,y=-5,label=here", "bravo": "x=80,y=-5,label=here"}
            op.notify("DEPLOY_ALL", "true")
            op.notify("RETURN_BRAVO", "true")
            assert a.wait_for("DEPLOY", timeout=20).text == "true" and b.wait_for("DEPLOY", timeout=20).text == "true"
            assert b.wait_for("RETURN_REQ", timeout=20).source == "op"
            a.notify("PLUME_DETECTOR_CONFIRMED_LIST", "70.00,8.00,2.00,3,0.40")
            assert b.wait_for("PEER_CONFIRMED_LIST", timeout=20).text == "70.00,8.00,2.00,3,0.40"
            assert a.messages("RETURN_REQ") == [] and a.messages("PEER_CONFIRMED_LIST") == []
