"""pSurveyPlanner in a fleet, as a real process: plumes a peer confirmed first are left to it
(PEER_CONFIRMED_LIST), and with survey_on_confirmation a vehicle's first plume of its own asks
the helm to end its search (SEARCH_END_REQ), and the survey is planned once it has. The expected waypoints are written out by hand from the posted lists."""
from __future__ import annotations

import sys
import time

import pytest

from auvplume.testing import MoosDB, Watcher, run_process

pytestmark = pytest.mark.slow

OUTPUTS = ["SURVEY_UPDATES", "SURVEY_REQ", "GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "RETURN_REQ", "SEARCH_END_REQ",
           "SURVEY_PLANNER_STATE_STRING", "SURVEY_PLANNER_STATUS_STRING"]
TIMEOUT, STARTUP = 20.0, 60.0


@pytest.fixture
def planner(tmp_path, request):
    on_confirmation = getattr(request, "param", False)
    with MoosDB() as db:
        mission = tmp_path / "alpha.moos"
        mission.write_text(f"ServerHost = 127.0.0.1\nServerPort = {db.port}\nCommunity = alpha\n\n"
                           "ProcessConfig = pSurveyPlanner\n{\n  AppTick = 10\n  CommsTick = 10\n"
                           f"  plan_from = confirmed\n  peer_radius = 20\n"
                           f"  survey_on_confirmation = {str(on_confirmation).lower()}\n}}\n")
        with Watcher(db.port, OUTPUTS) as watcher:
            cmd = [sys.executable, "-m", "auvplume.apps.pSurveyPlanner.app", mission]
            with run_process(cmd, log_path=tmp_path / "pSurveyPlanner.log"):
                watcher.wait_for("SURVEY_PLANNER_STATE_STRING", lambda m: m.text == "STANDBY", timeout=STARTUP)
                watcher.notify("NAV_X", 0.0)
                watcher.notify("NAV_Y", 0.0)
                watcher.notify("SEARCH_ACTIVE", "true")
                watcher.wait_for("SURVEY_PLANNER_STATE_STRING", lambda m: m.text == "ACTIVE", timeout=TIMEOUT)
                yield watcher


def test_a_plume_a_peer_confirmed_first_is_left_to_it(planner):
    w = planner
    w.notify("PEER_CONFIRMED_LIST", "70.00,8.00,2.00,3,0.40")
    w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "71.00,9.00,1.00:-30.00,40.00,1.00")
    w.notify("SEARCH_COMPLETE", "true")
    assert w.wait_for("SURVEY_UPDATES", timeout=TIMEOUT).text == "polygon = -30,40 : -30,40"
    assert w.messages("RETURN_REQ") == []


def test_a_vehicle_whose_every_detection_a_peer_claimed_returns(planner):
    w = planner
    w.notify("PEER_CONFIRMED_LIST", "70.00,8.00,2.00,3,0.40")
    w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "71.00,9.00,1.00:65.00,4.00,1.00")
    w.notify("SEARCH_COMPLETE", "true")
    assert w.wait_for("RETURN_REQ", timeout=TIMEOUT).text == "true"
    assert w.messages("SURVEY_UPDATES") == [] and w.messages("GEN_FLUOR_SURVEY_WAYPOINTS_CMD") == []


def _handled(w, errors: int) -> None:
    """A barrier: a malformed PEER_CONFIRMED_LIST makes the planner post PROCESSING_ERROR after
    handling every message sent before it (``errors``: how many such posts that makes)."""
    w.notify("PEER_CONFIRMED_LIST", "not a plume")
    deadline = time.monotonic() + TIMEOUT
    while sum(m.text == "PROCESSING_ERROR" for m in w.messages("SURVEY_PLANNER_STATUS_STRING")) < errors:
        assert time.monotonic() < deadline, "the planner did not report the malformed PEER_CONFIRMED_LIST"
        time.sleep(0.05)


@pytest.mark.parametrize("planner", [True], indirect=True)
def test_its_own_first_confirmation_ends_the_search_and_a_later_peer_report_changes_nothing(planner):
    w = planner
    w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "71.00,9.00,1.00")
    w.notify("PEER_CONFIRMED_LIST", "-30.00,40.00,2.00,3,0.40")          # theirs, far away
    w.notify("PLUME_DETECTOR_CONFIRMED_LIST", "-29.00,41.00,2.00,3,0.40")  # seen second here: theirs
    w.notify("PLUME_DETECTOR_CONFIRMED_LIST", "-29.00,41.00,2.00,3,0.40:70.00,8.00,2.00,3,0.40")
    assert w.wait_for("SEARCH_END_REQ", timeout=TIMEOUT).text == "true"
    # nothing is planned until the helm has ended the search (its lawnmower request withdrawn)
    _handled(w, 1)
    assert w.messages("SURVEY_UPDATES") == []
    w.notify("SEARCH_COMPLETE", "true")                                  # the helm's search_end
    # planned from its confirmed plumes (plan_from = confirmed): the peer's is left out
    assert w.wait_for("SURVEY_UPDATES", timeout=TIMEOUT).text == "polygon = 70,8 : 70,8"
    w.notify("PEER_CONFIRMED_LIST", "70.50,8.50,2.00,3,0.40")            # the peer saw ours later
    w.notify("SEARCH_COMPLETE", "true")
    w.notify("PLUME_DETECTOR_CONFIRMED_LIST", "70.00,8.00,2.00,5,0.30")  # a good list: status GOOD again
    _handled(w, 2)
    assert len(w.messages("SEARCH_END_REQ")) == 1 and len(w.messages("SURVEY_UPDATES")) == 1


def test_the_survey_areas_and_waypoints_are_drawn_for_pmarineviewer(planner):
    w = planner
    w.register("VIEW_POLYGON")
    w.register("VIEW_POINT")
    w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "70.00,8.00,1.00")
    w.notify("SEARCH_COMPLETE", "true")
    assert w.wait_for("SURVEY_UPDATES", timeout=TIMEOUT).text == "polygon = 70,8 : 70,8"
    # survey_area_width 40: the area is the waypoint +- 20 m, in XYPolygon's and XYPoint's spec
    assert w.wait_for("VIEW_POLYGON", timeout=TIMEOUT).text == \
        "pts={50,-12:90,-12:90,28:50,28},label=alpha_survey_area_1,edge_color=orange"
    assert w.wait_for("VIEW_POINT", timeout=TIMEOUT).text == "x=70,y=8,label=alpha_survey_1,vertex_color=orange"
