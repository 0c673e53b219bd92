"""pSurveyPlanner as a real process on the embedded MOOSDB: the exact strings it publishes."""
from __future__ import annotations

import sys

import pytest

from auvplume.testing import MoosDB, Watcher, run_process, write_mission

OUTPUTS = [
    "SURVEY_UPDATES", "NUM_SURVEY_WAYPOINTS", "SURVEY_REQ", "GEN_FLUOR_SURVEY_WAYPOINTS_CMD",
    "SURVEY_PLANNER_STATE_STRING", "SURVEY_PLANNER_STATE_NUM",
    "SURVEY_PLANNER_STATUS_STRING", "SURVEY_PLANNER_STATUS_NUM",
]
TIMEOUT = 20.0
STARTUP = 60.0  # s for the process to import and connect on a loaded machine


def planner_mission(path, port, width=None, plan_from=None):
    params = {"survey_area_width": width, "plan_from": plan_from}
    return write_mission(path, port, "pSurveyPlanner", {k: v for k, v in params.items() if v is not None})


class Planner:
    """A DB, pSurveyPlanner and a watcher; ``run_search`` plays one search phase."""

    def __init__(self, db, watcher, app):
        self.db, self.watcher, self.app = db, watcher, app

    def state(self, value):
        return self.watcher.wait_for("SURVEY_PLANNER_STATE_STRING", lambda m: m.text == value,
                                     timeout=TIMEOUT, since=self._since("SURVEY_PLANNER_STATE_STRING"))

    def _since(self, name):
        # wait for a state *after* the last one seen, so "ACTIVE" twice means twice
        mail = self.watcher.mail
        seen = [i for i, m in enumerate(list(mail)) if m.key == name]
        return seen[-1] if seen else 0

    def search(self, lists, nav=(0.0, 0.0), confirmed=()):
        w = self.watcher
        w.notify("NAV_X", nav[0])
        w.notify("NAV_Y", nav[1])
        w.notify("SEARCH_ACTIVE", "true")
        self.state("ACTIVE")
        for text in lists:
            w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", text)
        for text in confirmed:
            w.notify("PLUME_DETECTOR_CONFIRMED_LIST", text)
        w.notify("SEARCH_ACTIVE", "false")
        self.state("STANDBY")

    def complete(self):
        self.watcher.notify("SEARCH_COMPLETE", "true")


@pytest.fixture
def planner(tmp_path, request):
    param = getattr(request, "param", None)
    width, plan_from = param if isinstance(param, tuple) else (param, None)
    with MoosDB() as db:
        mission = planner_mission(tmp_path / "planner.moos", db.port, width, plan_from)
        with Watcher(db.port, OUTPUTS) as watcher:
            cmd = [sys.executable, "-m", "auvplume.apps.pSurveyPlanner.app", mission]
            with run_process(cmd, log_path=tmp_path / "pSurveyPlanner.log") as app:
                p = Planner(db, watcher, app)
                watcher.wait_for("SURVEY_PLANNER_STATE_STRING", lambda m: m.text == "STANDBY", timeout=STARTUP)
                yield p


@pytest.mark.slow
def test_states_and_status_on_start(planner):
    w = planner.watcher
    states = [m.text for m in w.messages("SURVEY_PLANNER_STATE_STRING")]
    assert states[:2] == ["DB_CONNECTED", "STANDBY"]
    assert [m.double for m in w.messages("SURVEY_PLANNER_STATE_NUM")][:2] == [1.0, 2.0]
    assert w.latest("SURVEY_PLANNER_STATUS_STRING").text == "GOOD"
    assert w.latest("SURVEY_PLANNER_STATUS_NUM").double == 1.0
    planner.search([])
    assert w.messages("SURVEY_PLANNER_STATE_NUM")[-2].double == 3.0


@pytest.mark.slow
def test_no_cluster_asks_pprobmapper_for_a_fluorescence_survey(planner):
    planner.watcher.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "10,10,2")  # before the search
    planner.search(["", ""])
    planner.watcher.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "20,20,2")  # after it
    planner.complete()
    cmd = planner.watcher.wait_for("GEN_FLUOR_SURVEY_WAYPOINTS_CMD", timeout=TIMEOUT)
    assert cmd.text == "true" and cmd.data_type == "S"
    # the app handles mail in order: once it answers the next state change, it has finished
    planner.search([])
    assert planner.watcher.messages("SURVEY_UPDATES") == []
    assert planner.watcher.messages("SURVEY_REQ") == []


@pytest.mark.slow
def test_one_cluster_is_written_twice(planner):
    planner.search(["12.5,-7.25,1.5"], nav=(100.0, 100.0))
    planner.complete()
    w = planner.watcher
    assert w.wait_for("SURVEY_REQ", timeout=TIMEOUT).text == "true"
    assert w.latest("SURVEY_UPDATES").text == "polygon = 12.5,-7.25 : 12.5,-7.25"
    number = w.latest("NUM_SURVEY_WAYPOINTS")
    assert (number.data_type, number.double) == ("D", 1.0)
    order = [m.key for m in w.mail if m.key in ("SURVEY_UPDATES", "NUM_SURVEY_WAYPOINTS", "SURVEY_REQ")]
    assert order == ["SURVEY_UPDATES", "NUM_SURVEY_WAYPOINTS", "SURVEY_REQ"]
    assert w.messages("GEN_FLUOR_SURVEY_WAYPOINTS_CMD") == []


@pytest.mark.parametrize("planner", [30], indirect=True)
@pytest.mark.slow
def test_many_clusters_grouped_by_width_and_ordered_greedily(planner):
    # three seeps: A near (0,0) seen three times within 30 m, B at (200,0) (two detections 35 m
    # apart: farther than the width, so two surveys), C at (90,60)
    lists = [
        "0,0,2:200,0,3",
        "20,5,1.5:90,60,2",
        "10,-10,1",
        "235,0,1",
    ]
    planner.search(lists, nav=(250.0, 10.0))
    planner.complete()
    w = planner.watcher
    assert w.wait_for("SURVEY_REQ", timeout=TIMEOUT).text == "true"
    # groups: A bbox x 0..20, y -10..5 -> (10,-2.5); B1 (200,0); B2 (235,0); C (90,60)
    # greedy from (250,10): (235,0), (200,0), (90,60), (10,-2.5)
    assert w.latest("SURVEY_UPDATES").text == "polygon = 235,0 : 200,0 : 90,60 : 10,-2.5"
    assert w.latest("NUM_SURVEY_WAYPOINTS").double == 4.0
    since = len(w.mail)
    w.register("APPCAST")
    w.notify("APPCAST_REQ", "node=all,app=pSurveyPlanner,duration=3.0,key=test,thresh=any")
    cast = w.wait_for("APPCAST", lambda m: "6 clusters -> 4 survey waypoints" in m.text,
                      timeout=TIMEOUT, since=since)
    assert "Cluster lists recorded: 4" in cast.text


@pytest.mark.slow
def test_survey_area_width_mail_overrides_the_default(planner):
    planner.watcher.notify("SURVEY_AREA_WIDTH", 50.0)
    planner.search(["0,0,1:45,0,1:100,0,1"], nav=(0.0, 0.0))
    planner.complete()
    w = planner.watcher
    w.wait_for("SURVEY_REQ", timeout=TIMEOUT)
    # width 50 (default 40 would have split 0 and 45)
    assert w.latest("SURVEY_UPDATES").text == "polygon = 22.5,0 : 100,0"


@pytest.mark.slow
def test_malformed_entries_are_reported_and_the_rest_kept(planner):
    w = planner.watcher
    planner.search(["5,5,1:oops:7,7"], nav=(0.0, 0.0))
    status = w.wait_for("SURVEY_PLANNER_STATUS_STRING", lambda m: m.text == "PROCESSING_ERROR", timeout=TIMEOUT)
    assert status is not None
    assert w.latest("SURVEY_PLANNER_STATUS_NUM").double == -2.0
    planner.complete()
    w.wait_for("SURVEY_REQ", timeout=TIMEOUT)
    assert w.latest("SURVEY_UPDATES").text == "polygon = 5,5 : 5,5"
    assert planner.app.alive()


@pytest.mark.parametrize("planner", [(30, "confirmed")], indirect=True)
@pytest.mark.slow
def test_plan_from_confirmed_plumes_only(planner):
    # the single-sweep clusters (a fish school at 100,0) are ignored; each confirmed list holds
    # every plume so far, refined, so the last one is planned from; a malformed one only adds
    planner.search(["0,0,2:100,0,1", "1,1,2"],
                   confirmed=["0.4,0.2,2.0,2,0.35", "0.5,0.5,2.0,3,0.25:60,5,1,2,0.3", "oops:61,5,1"],
                   nav=(70.0, 0.0))
    planner.complete()
    w = planner.watcher
    assert w.wait_for("SURVEY_REQ", timeout=TIMEOUT).text == "true"
    assert w.latest("SURVEY_UPDATES").text == "polygon = 60,5 : 0.5,0.5"
    assert w.messages("SURVEY_PLANNER_STATUS_STRING")[-1].text == "PROCESSING_ERROR"


@pytest.mark.slow
def test_by_default_a_detector_that_confirms_is_planned_from_its_confirmed_plumes(planner):
    # a fish school crossing the search (95,0 then 97,2) is clustered twice and never confirmed;
    # the seep at 70,8 is; the clusters heard before the first confirmed list are dropped then
    planner.search(["95,0,2", "69.5,8.2,3:97,2,2", "70.4,7.6,4"],
                   confirmed=["", "", "70.1,7.9,3.5,3,0.4"], nav=(0.0, 0.0))
    planner.complete()
    w = planner.watcher
    assert w.wait_for("SURVEY_REQ", timeout=TIMEOUT).text == "true"
    assert w.latest("SURVEY_UPDATES").text == "polygon = 70.1,7.9 : 70.1,7.9"


@pytest.mark.parametrize("planner", [(20, "all")], indirect=True)
@pytest.mark.slow
def test_plan_from_all_groups_every_cluster_as_the_thesis_does(planner):
    planner.search(["95,0,2", "69.5,8.2,3:97,2,2", "70.4,7.6,4"],
                   confirmed=["", "", "70.1,7.9,3.5,3,0.4"], nav=(0.0, 0.0))
    planner.complete()
    w = planner.watcher
    assert w.wait_for("SURVEY_REQ", timeout=TIMEOUT).text == "true"
    assert w.latest("SURVEY_UPDATES").text == "polygon = 69.95,7.9 : 96,1"


@pytest.mark.slow
def test_search_complete_is_handled_once(planner):
    planner.search(["1,2,1"])
    planner.complete()
    w = planner.watcher
    w.wait_for("SURVEY_REQ", timeout=TIMEOUT)
    planner.complete()
    planner.search(["50,50,1"])
    planner.complete()
    planner.search([])  # a barrier: everything before it has been handled
    assert len(w.messages("SURVEY_UPDATES")) == 1
    assert len(w.messages("SURVEY_REQ")) == 1


def test_readme_tables_and_example_match_the_code(repo_dir):
    from auvplume.apps.pSurveyPlanner.app import SurveyPlanner
    from auvplume.moos.mission import MissionFile

    app_dir = repo_dir / "apps" / "pSurveyPlanner"
    assert SurveyPlanner.markdown_tables() in (app_dir / "README.md").read_text()
    example = MissionFile.load(app_dir / "example.moos").process_config("pSurveyPlanner")
    keys = {key.lower() for key, _ in example.items()}
    assert keys == {p.name.lower() for p in SurveyPlanner.PARAMETERS} | {"apptick", "commstick"}
