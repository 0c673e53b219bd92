"""pProbMapper as a real process on the embedded MOOSDB: survey and sample waypoints, flags, files."""
from __future__ import annotations

import csv
import math
import re
import sys
import time

import cv2
import numpy as np
import pytest

from auvplume.testing import MoosDB, Watcher, run_process, write_mission

OUTPUTS = ["SURVEY_UPDATES", "NUM_SURVEY_WAYPOINTS", "SURVEY_REQ", "FLUORESCENCE_WAYPOINTS",
           "SAMPLE_WAYPOINT_UNCERTAINTY", "SAMPLE_REQ", "RETURN_REQ", "REFINE_UPDATES", "REFINE_REQ", "APPCAST"]
TIMEOUT = 30.0
CELL = 2.0
BACKGROUND, NOISE = 1.0, 0.15
POLYGON = re.compile(r"^polygon = (-?[\d.]+),(-?[\d.]+) : (-?[\d.]+),(-?[\d.]+)$")


def mapper_mission(path, port, log_dir, **params):
    # the readings here are the field where they are reported (no sensor lag to undo); the thesis'
    # flow, SURVEY_COMPLETE to the sample, unless a test asks for the closer survey (refine)
    return write_mission(path, port, "pProbMapper", {"cell_size": CELL, "log_dir": log_dir, "sensor_lag": 0,
                                                     "refine": "false", **params})


class Vehicle:
    """Plays the mission's part: flags, positions and fluorometer readings, in order."""

    def __init__(self, watcher):
        self.w = watcher
        self.t = watcher.moos_time()

    def flag(self, name, value):
        self.w.notify(name, value)

    def read(self, x, y, pah, pah_flag=0, flag_after=False):
        """One position and PAH reading, its quality flag stamped with the reading's time."""
        self.t += 0.01
        self.w.notify("NAV_X", float(x))
        self.w.notify("NAV_Y", float(y))
        messages = [("UVILUX_PAH_FLUORESCENCE", float(pah)), ("UVILUX_PAH_QUALITY_FLAG", float(pah_flag))]
        for name, value in reversed(messages) if not flag_after else messages:
            self.w.notify(name, value, time=self.t)


@pytest.fixture
def mapper(tmp_path, request):
    log_dir = tmp_path / "maps" / "new"  # created by the app
    params = getattr(request, "param", {})
    with MoosDB() as db:
        mission = mapper_mission(tmp_path / "mapper.moos", db.port, log_dir, **params)
        with Watcher(db.port, OUTPUTS) as watcher:
            cmd = [sys.executable, "-m", "auvplume.apps.pProbMapper.app", mission]
            with run_process(cmd, log_path=tmp_path / "pProbMapper.log") as app:
                # the first appcast comes after the subscriptions: from then on no mail is lost
                watcher.wait_for("APPCAST", lambda m: "proc=pProbMapper" in m.text, timeout=TIMEOUT)
                yield Vehicle(watcher), watcher, app, log_dir


def field(peak, amplitude=3.0, width=8.0):
    def pah(x, y):
        return amplitude * np.exp(-((x - peak[0]) ** 2 + (y - peak[1]) ** 2) / (2 * width**2))

    return pah


def lines(ys, x0, x1, step=1.5):
    for y in ys:
        for x in np.arange(x0, x1 + 1e-9, step):
            yield float(x), float(y)


def fly(vehicle, positions, excess, rng):
    for x, y in positions:
        vehicle.read(x, y, BACKGROUND + excess(x, y) + rng.normal(0, NOISE))


def polygon_point(text):
    match = POLYGON.match(text)
    assert match, text
    x1, y1, x2, y2 = map(float, match.groups())
    assert (x1, y1) == (x2, y2), "the single waypoint is written twice"
    return x1, y1


@pytest.mark.slow
def test_survey_waypoint_at_the_highest_search_reading(mapper):
    vehicle, w, app, _ = mapper
    rng = np.random.default_rng(0)
    vehicle.read(0.0, 0.0, 500.0)  # before any phase: ignored
    vehicle.flag("SEARCH_ACTIVE", "true")
    for x, y in lines([0.0, 20.0], -30, 30):
        pah = 9.0 if (x, y) == (12.0, 20.0) else BACKGROUND + rng.normal(0, NOISE)
        vehicle.read(x, y, pah)
    vehicle.read(-6.0, 0.0, 40.0, pah_flag=1)  # flagged (ADC clipping): not used
    vehicle.read(-3.0, 0.0, 30.0, pah_flag=4, flag_after=True)
    vehicle.flag("SEARCH_ACTIVE", "false")
    vehicle.read(30.0, 30.0, 300.0)  # between phases: ignored
    vehicle.flag("SURVEY_ACTIVE", "true")
    vehicle.read(31.0, 31.0, 200.0)  # survey phase: recorded but not a search reading
    vehicle.flag("SURVEY_ACTIVE", "false")
    w.notify("GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "true")
    assert w.wait_for("SURVEY_REQ", timeout=TIMEOUT).text == "true"
    assert w.latest("SURVEY_UPDATES").text == "polygon = 12,20 : 12,20"
    number = w.latest("NUM_SURVEY_WAYPOINTS")
    assert (number.data_type, number.text) == ("S", "1")
    assert w.messages("RETURN_REQ") == []


@pytest.mark.slow
def test_with_a_current_estimate_the_survey_goes_up_the_current_from_the_raised_readings(mapper):
    vehicle, w, app, _ = mapper
    vehicle.flag("SEARCH_ACTIVE", "true")
    w.notify("WATER_CURRENT_X", 0.12)  # the water flows east
    w.notify("WATER_CURRENT_Y", 0.0)
    rng = np.random.default_rng(1)
    for x, y in lines([0.0, 20.0], -30, 30):
        # a plume crossing the first leg from 6 m to 12 m east, brightest downstream at 12 m
        raised = y == 0.0 and 6.0 <= x <= 12.0
        vehicle.read(x, y, (9.0 if x == 12.0 else 4.0) if raised else BACKGROUND + rng.normal(0, NOISE))
    vehicle.flag("SEARCH_ACTIVE", "false")
    w.notify("GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "true")
    assert w.wait_for("SURVEY_REQ", timeout=TIMEOUT).text == "true"
    # the upstream edge is the third raised reading from the west (9 m), the survey 10 m west of it
    # (the thesis' survey would be at the highest reading, 12 m)
    assert w.latest("SURVEY_UPDATES").text == "polygon = -1,0 : -1,0"
    since = len(w.mail)
    w.notify("APPCAST_REQ", "node=all,app=pProbMapper,duration=3.0,key=test,thresh=any")
    cast = w.wait_for("APPCAST", lambda m: "Survey waypoint: survey 10 m up the current" in m.text,
                      timeout=TIMEOUT, since=since)
    assert "(towards 90 deg) from the upstream edge of 5 raised search readings" in cast.text
    assert app.alive()


@pytest.mark.slow
def test_no_reading_means_return(mapper):
    vehicle, w, app, _ = mapper
    vehicle.read(5.0, 5.0, 3.0)  # no phase active
    w.notify("GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "true")
    assert w.wait_for("RETURN_REQ", timeout=TIMEOUT).text == "true"
    assert w.messages("SURVEY_UPDATES") == [] and w.messages("SURVEY_REQ") == []


@pytest.mark.slow
def test_sample_waypoint_near_the_plume_peak_and_map_files(mapper):
    vehicle, w, app, log_dir = mapper
    rng = np.random.default_rng(1)
    peak = (33.0, -12.0)
    excess = field(peak)
    vehicle.flag("SEARCH_ACTIVE", "true")
    fly(vehicle, lines([-60.0, -20.0, 20.0, 60.0], -60, 60, step=3.0), excess, rng)
    vehicle.flag("SEARCH_ACTIVE", "false")
    vehicle.flag("SURVEY_ACTIVE", "true")
    fly(vehicle, lines(np.arange(-32.0, 8.1, 6.0), 13, 53), excess, rng)
    # a clipped patch far from the plume: flagged, so it must not attract the sample
    for x, y in lines([-40.0], -45, -35):
        vehicle.read(x, y, 50.0, pah_flag=1, flag_after=True)
    vehicle.flag("SURVEY_ACTIVE", "false")
    vehicle.read(-40.0, -40.0, 80.0)  # after the survey: ignored
    w.notify("SURVEY_COMPLETE", "true")
    assert w.wait_for("SAMPLE_REQ", timeout=TIMEOUT).text == "true"
    x, y = polygon_point(w.latest("FLUORESCENCE_WAYPOINTS").text)
    assert math.dist((x, y), peak) <= 2.0  # sub-cell: not a cell centre
    radius = w.latest("SAMPLE_WAYPOINT_UNCERTAINTY")
    assert radius.data_type == "D" and 0 < radius.double < 5.0
    assert w.messages("RETURN_REQ") == []
    # the map files appear once the result is published
    table = _wait_for_files(log_dir, "prob_map_*.csv")
    png = cv2.imread(str(next(log_dir.glob("prob_map_*.png"))))
    assert png is not None
    with table.open() as stream:
        rows = list(csv.DictReader(stream))
    best = max(rows, key=lambda r: float(r["posterior"]))
    assert math.dist((float(best["x_m"]), float(best["y_m"])), (x, y)) <= CELL * math.sqrt(0.5)  # its cell
    assert sum(float(r["posterior"]) for r in rows) == pytest.approx(1.0, abs=1e-3)
    used = 4 * 41 + 7 * 27  # readings: the search, the survey, not the flagged or inactive ones
    # the appcast says the same
    since = len(w.mail)
    w.notify("APPCAST_REQ", "node=all,app=pProbMapper,duration=3.0,key=test,thresh=any")
    cast = w.wait_for("APPCAST", lambda m: "Sample waypoint: sample at P" in m.text, timeout=TIMEOUT,
                      since=since)
    assert f"UVILUX_PAH_FLUORESCENCE: used {used}, flagged 7," in cast.text
    assert "outside search/survey 1," in cast.text


def _search_and_survey_to_refine(vehicle, w, excess, rng):
    """The search and a survey of the plume, with no acoustic target: SURVEY_COMPLETE brings REFINE_REQ."""
    vehicle.flag("SEARCH_ACTIVE", "true")
    fly(vehicle, lines([-60.0, -20.0, 20.0, 60.0], -60, 60, step=3.0), excess, rng)
    vehicle.flag("SEARCH_ACTIVE", "false")
    vehicle.flag("SURVEY_ACTIVE", "true")
    fly(vehicle, lines(np.arange(-32.0, 8.1, 8.0), 13, 53), excess, rng)
    vehicle.flag("SURVEY_ACTIVE", "false")
    w.notify("SURVEY_COMPLETE", "true")
    assert w.wait_for("REFINE_REQ", timeout=TIMEOUT).text == "true"


def _fly_closer_survey(vehicle, lanes, excess, rng):
    """The REFINE mode: each lane's 27 readings while REFINE_ACTIVE."""
    vehicle.flag("REFINE_ACTIVE", "true")
    for start, end in zip(lanes[::2], lanes[1::2]):
        fly(vehicle, [tuple(np.add(start, np.subtract(end, start) * f)) for f in np.linspace(0, 1, 27)], excess, rng)
    vehicle.flag("REFINE_ACTIVE", "false")


def _polygon_points(text):
    assert text.startswith("polygon = "), text
    return [tuple(map(float, p.split(","))) for p in text[len("polygon = "):].split(" : ")]


@pytest.mark.slow
@pytest.mark.parametrize("mapper", [{"refine": "true"}], indirect=True)
def test_without_an_acoustic_target_the_closer_survey_comes_before_the_sample(mapper):
    """SURVEY_COMPLETE with the PAH alone: the closer survey's lanes (REFINE_UPDATES, REFINE_REQ)
    and no sample yet; its readings are recorded while REFINE_ACTIVE, and REFINE_COMPLETE brings
    the sample waypoint from all of them."""
    vehicle, w, app, _ = mapper
    rng = np.random.default_rng(1)
    peak = (33.0, -12.0)
    excess = field(peak)
    _search_and_survey_to_refine(vehicle, w, excess, rng)
    lanes = _polygon_points(w.latest("REFINE_UPDATES").text)
    assert len(lanes) == 14 and max(math.dist(p, peak) for p in lanes) <= 40.0
    assert w.messages("FLUORESCENCE_WAYPOINTS") == [] and w.messages("SAMPLE_REQ") == []
    _fly_closer_survey(vehicle, lanes, excess, rng)
    vehicle.read(-40.0, -40.0, 80.0)  # after the closer survey: ignored
    w.notify("REFINE_COMPLETE", "true")
    assert w.wait_for("SAMPLE_REQ", timeout=TIMEOUT).text == "true"
    assert math.dist(polygon_point(w.latest("FLUORESCENCE_WAYPOINTS").text), peak) <= 2.0
    since = len(w.mail)
    w.notify("APPCAST_REQ", "node=all,app=pProbMapper,duration=3.0,key=test,thresh=any")
    cast = w.wait_for("APPCAST", lambda m: "Sample waypoint: sample at P" in m.text, timeout=TIMEOUT, since=since)
    assert f"UVILUX_PAH_FLUORESCENCE: used {4 * 41 + 6 * 27 + 7 * 27}," in cast.text


@pytest.mark.slow
@pytest.mark.parametrize("mapper", [{"refine": "true", "refine_wait": 2}], indirect=True)
def test_a_mission_without_the_closer_survey_gets_the_first_estimate(mapper):
    """No REFINE_ACTIVE within refine_wait of REFINE_REQ (a .bhv without the REFINE mode): the
    sample waypoint is the first estimate's, with a warning, rather than a vehicle left loitering."""
    vehicle, w, app, _ = mapper
    rng = np.random.default_rng(1)
    peak = (33.0, -12.0)
    excess = field(peak)
    _search_and_survey_to_refine(vehicle, w, excess, rng)
    assert w.wait_for("SAMPLE_REQ", timeout=TIMEOUT).text == "true"
    assert math.dist(polygon_point(w.latest("FLUORESCENCE_WAYPOINTS").text), peak) <= 2.0
    w.notify("REFINE_COMPLETE", "true")   # too late: nothing more
    since = len(w.mail)
    w.notify("APPCAST_REQ", "node=all,app=pProbMapper,duration=3.0,key=test,thresh=any")
    cast = w.wait_for("APPCAST", lambda m: "no REFINE_ACTIVE 2 s after REFINE_REQ" in m.text, timeout=TIMEOUT,
                      since=since)
    assert len(w.messages("FLUORESCENCE_WAYPOINTS")) == 1


def _plume_survey(vehicle, excess, rng):
    vehicle.flag("SEARCH_ACTIVE", "true")
    fly(vehicle, lines([-40.0, 0.0, 40.0], -50, 50, step=3.0), excess, rng)
    vehicle.flag("SEARCH_ACTIVE", "false")
    vehicle.flag("SURVEY_ACTIVE", "true")
    fly(vehicle, lines(np.arange(-20.0, 20.1, 8.0), -20, 20), excess, rng)
    vehicle.flag("SURVEY_ACTIVE", "false")


@pytest.mark.slow
def test_the_sonar_target_sharpens_the_sample_waypoint(mapper):
    """A seep the PAH alone places within metres: the acoustic target (recorded while the search
    or survey is active) pins it, and the uncertainty shrinks to the sonar's."""
    vehicle, w, app, _ = mapper
    rng = np.random.default_rng(3)
    seep = (4.3, -6.1)
    w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "40,40,1")  # before any phase: not recorded
    vehicle.flag("SEARCH_ACTIVE", "true")
    w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "4.1,-6.3,1.2:4.6,-5.9,0.8")
    w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "4.2,-6,1:bad,entry")
    vehicle.flag("SEARCH_ACTIVE", "false")
    round_peak = field(seep, amplitude=1.0, width=5.0)
    _plume_survey(vehicle, lambda x, y: round_peak(x, y) * (1 + 0.6 * np.sin(x)), rng)  # patchy
    w.notify("SURVEY_COMPLETE", "true")
    assert w.wait_for("SAMPLE_REQ", timeout=TIMEOUT).text == "true"
    x, y = polygon_point(w.latest("FLUORESCENCE_WAYPOINTS").text)
    assert math.dist((x, y), seep) <= 1.0
    assert w.latest("SAMPLE_WAYPOINT_UNCERTAINTY").double <= 3.0
    since = len(w.mail)
    w.notify("APPCAST_REQ", "node=all,app=pProbMapper,duration=3.0,key=test,thresh=any")
    cast = w.wait_for("APPCAST", lambda m: "Sample waypoint: sample" in m.text, timeout=TIMEOUT, since=since)
    assert "Sonar detections recorded: 3" in cast.text and "near an acoustic target" in cast.text
    assert "entry 2 'bad,entry'" in cast.text


def _target_without_pah_to_survey_complete(vehicle, w, rng):
    """A target at 10,10 seen 20 times in the search, no PAH anywhere; then SURVEY_COMPLETE."""
    vehicle.flag("SEARCH_ACTIVE", "true")
    for _ in range(20):
        w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "10,10,2")
    vehicle.flag("SEARCH_ACTIVE", "false")
    _plume_survey(vehicle, lambda x, y: 0.0, rng)
    w.notify("SURVEY_COMPLETE", "true")


def _home_without_a_sample(w):
    assert w.wait_for("SAMPLE_REQ", timeout=TIMEOUT).text == "false"
    assert w.wait_for("RETURN_REQ", timeout=TIMEOUT).text == "true"
    assert w.messages("FLUORESCENCE_WAYPOINTS") == [] and w.messages("SAMPLE_WAYPOINT_UNCERTAINTY") == []


@pytest.mark.slow
def test_a_sonar_target_without_pah_is_never_sampled(mapper):
    vehicle, w, app, _ = mapper
    _target_without_pah_to_survey_complete(vehicle, w, np.random.default_rng(4))
    _home_without_a_sample(w)


@pytest.mark.slow
@pytest.mark.parametrize("mapper", [{"refine": "true"}], indirect=True)
def test_a_sonar_target_without_pah_gets_a_closer_look_and_still_no_sample(mapper):
    """A target seen 20 times where the PAH saw nothing: the closer survey over it (the seep may
    have been quiet while the vehicle passed); nothing there either: home, no sample."""
    vehicle, w, app, _ = mapper
    rng = np.random.default_rng(4)
    _target_without_pah_to_survey_complete(vehicle, w, rng)
    assert w.wait_for("REFINE_REQ", timeout=TIMEOUT).text == "true"
    lanes = _polygon_points(w.latest("REFINE_UPDATES").text)
    assert len(lanes) == 14 and max(math.dist(p, (10.0, 10.0)) for p in lanes) <= 40.0
    assert w.messages("SAMPLE_REQ") == [] and w.messages("RETURN_REQ") == []
    _fly_closer_survey(vehicle, lanes, lambda x, y: 0.0, rng)
    w.notify("REFINE_COMPLETE", "true")
    _home_without_a_sample(w)


@pytest.mark.slow
def test_flat_field_sends_the_vehicle_home(mapper):
    vehicle, w, app, log_dir = mapper
    rng = np.random.default_rng(2)
    vehicle.flag("SEARCH_ACTIVE", "true")
    fly(vehicle, lines([-40.0, 0.0, 40.0], -50, 50, step=3.0), lambda x, y: 0.0, rng)
    vehicle.flag("SEARCH_ACTIVE", "false")
    vehicle.flag("SURVEY_ACTIVE", "true")
    fly(vehicle, lines(np.arange(-20.0, 20.1, 6.0), -20, 20), lambda x, y: 0.0, rng)
    vehicle.flag("SURVEY_ACTIVE", "false")
    w.notify("SURVEY_COMPLETE", "true")
    assert w.wait_for("SAMPLE_REQ", timeout=TIMEOUT).text == "false"
    assert w.wait_for("RETURN_REQ", timeout=TIMEOUT).text == "true"
    assert w.messages("FLUORESCENCE_WAYPOINTS") == []
    _wait_for_files(log_dir, "prob_map_*.csv")
    assert app.alive()


@pytest.mark.slow
def test_the_current_estimate_is_averaged_while_recording_and_bad_values_are_reported(mapper):
    vehicle, w, app, _ = mapper
    w.notify("WATER_CURRENT_X", 1.0)  # before any phase: not recorded
    vehicle.flag("SEARCH_ACTIVE", "true")
    for east, north in ((0.1, -0.05), (0.3, 0.05)):
        w.notify("WATER_CURRENT_X", east)
        w.notify("WATER_CURRENT_Y", north)
    w.notify("WATER_CURRENT_Y", 99.0)  # beyond 5 m/s: reported, skipped
    since = len(w.mail)
    w.notify("APPCAST_REQ", "node=all,app=pProbMapper,duration=3.0,key=test,thresh=any")
    cast = w.wait_for("APPCAST", lambda m: "WATER_CURRENT_Y = 99 is out of range -5..5" in m.text, timeout=TIMEOUT,
                      since=since)
    assert "Current estimate: +0.200, +0.000 m/s east, north (mean of 2 estimates)" in cast.text
    assert app.alive()


def _wait_for_files(directory, pattern, timeout=TIMEOUT):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = sorted(directory.glob(pattern))
        if found and found[-1].stat().st_size > 0:
            return found[-1]
        time.sleep(0.05)
    raise TimeoutError(f"no {pattern} in {directory}")


def test_readme_tables_and_example_match_the_code(repo_dir):
    from auvplume.apps.pProbMapper.app import ProbMapper
    from auvplume.moos.mission import MissionFile

    app_dir = repo_dir / "apps" / "pProbMapper"
    assert ProbMapper.markdown_tables() in (app_dir / "README.md").read_text()
    example = MissionFile.load(app_dir / "example.moos").process_config("pProbMapper")
    keys = {key.lower() for key, _ in example.items()}
    documented = {p.name.lower() for p in ProbMapper.PARAMETERS} | {"apptick", "commstick"}
    # log_dir is machine-specific and current_towards unknown by default: both shown commented out
    assert keys == documented - {"log_dir", "current_towards"}


@pytest.mark.slow
def test_bad_configuration_stops_with_a_clear_error(tmp_path):
    mission = tmp_path / "bad.moos"
    mission.write_text("ServerPort = 9\nCommunity = t\nProcessConfig = pProbMapper\n{\n  cell_size = -2\n}\n")
    with run_process([sys.executable, "-m", "auvplume.apps.pProbMapper.app", mission],
                 log_path=tmp_path / "bad.log") as app:
        assert app.wait(timeout=TIMEOUT) == 1
        assert "cell_size" in app.output()
