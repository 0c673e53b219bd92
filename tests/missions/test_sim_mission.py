"""End to end: the simulated mission (missions/sim) on the embedded MOOS, as `auvplume demo` runs it.

A short variant of the demo (one search leg past the seep, 20 m survey areas, warp 10): every
process is real, they talk through the embedded MOOSDB, pLogger writes the .alog we check.
"""
from __future__ import annotations

import math
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auvplume.moos.alog import read_alog
from auvplume.testing import MoosDB, Watcher, run_process

pytestmark = pytest.mark.slow

SEEP = (70.0, 8.0)
SHORT = ["--warp", "10", "--search-points", "0,0 : 100,0", "--define", "SURVEY_WIDTH=20",
         "--define", "LOITER_TIMEOUT=60", "--seep", f"{SEEP[0]:g},{SEEP[1]:g}", "--quiet",
         "--timeout", "240", "--helm", "standin"]


def run_demo(out: Path, *extra: str) -> tuple[str, Path]:
    result = subprocess.run([sys.executable, "-m", "auvplume", "demo", "--out", str(out), *SHORT, *extra],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr + (out / "launch.log").read_text()
    (alog,) = (out / "logs").rglob("*.alog")
    return result.stdout, alog


def points(polygon: str) -> list[tuple[float, float]]:
    assert polygon.startswith("polygon = ")
    return [tuple(float(v) for v in p.split(",")) for p in polygon[len("polygon = "):].split(" : ")]


def entries(alog: Path):
    log = read_alog(alog, report=False).sorted_entries()
    # the helm stand-in reports what pHelmIvP would: nothing while it drives
    assert not [e for e in log if e.name == "BHV_ERROR"]
    assert {e.value for e in log if e.name == "IVPHELM_ALLSTOP"} <= {"clear", "ManualOverride"}
    modes = [e.value for e in log if e.name == "MODE"]
    assert modes[0].startswith("ACTIVE:SEARCH") and modes[-1] == "ACTIVE:RETURN"
    return log


def first(log, name, value=None, after=-1.0):
    return next(e for e in log if e.name == name and (value is None or e.value == value) and e.time > after)


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return run_demo(out)


@pytest.fixture(scope="module")
def logged_sweeps(full_run):
    """pPlumeDetector's pipeline over the mission's log in time order, computed once."""
    return pipeline_sweeps(entries(full_run[1]))[0]


def test_search_survey_sample_finds_the_seep(full_run):
    stdout, alog = full_run
    assert stdout.rstrip().splitlines()[-1].startswith("sample waypoint error: ")
    error = float(re.search(r"sample waypoint error: ([0-9.]+) m", stdout).group(1))
    assert error <= 10.0, stdout
    log = entries(alog)
    # C.4's sequence, each after the one before
    search_complete = first(log, "SEARCH_COMPLETE", "true")
    survey = first(log, "SURVEY_UPDATES", after=search_complete.time - 1e-9)
    assert survey.src == "pSurveyPlanner"
    (waypoint, twice) = points(survey.value)
    assert waypoint == twice  # one survey area: the waypoint-behaviour work-around
    assert math.dist(waypoint, SEEP) < 5.0
    assert first(log, "SURVEY_REQ", "true", after=search_complete.time - 1e-9).src == "pSurveyPlanner"
    survey_mode = first(log, "MODE", "ACTIVE:SURVEY:SURVEY_WAYPOINT")
    survey_complete = first(log, "SURVEY_COMPLETE", "true", after=survey_mode.time)
    sample = first(log, "FLUORESCENCE_WAYPOINTS", after=survey_complete.time - 1e-9)
    assert sample.src == "pProbMapper" and len(points(sample.value)) == 2
    assert math.dist(points(sample.value)[0], SEEP) <= 10.0
    sampling = first(log, "WATER_SAMPLER_TRIGGER", 1.0, after=first(log, "SAMPLE_REQ", "true").time)
    assert first(log, "MISSION", "complete", after=sampling.time).src == "pHelmIvP"
    # the sonar saw the plume during the search, and the detector's outputs are well formed
    detections = [e for e in log if e.name == "PLUME_DETECTOR_CLUSTER_CENTERS_LIST" and e.value
                  and e.time < search_complete.time]
    assert detections
    for entry in detections:
        for item in entry.value.split(":"):
            assert re.fullmatch(r"-?\d+\.\d\d,-?\d+\.\d\d,\d+\.\d\d", item)


@pytest.mark.long   # a whole mission of its own: -m long (.ci/run)
def test_fallback_to_fluorescence_survey_without_a_sonar_target(tmp_path):
    _, alog = run_demo(tmp_path, "--no-sonar-target")
    log = entries(alog)
    search_complete = first(log, "SEARCH_COMPLETE", "true")
    command = first(log, "GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "true", after=search_complete.time - 1e-9)
    assert command.src == "pSurveyPlanner"
    survey = first(log, "SURVEY_UPDATES", after=command.time - 1e-9)
    assert survey.src == "pProbMapper"
    assert first(log, "NUM_SURVEY_WAYPOINTS", after=command.time - 1e-9).value == "1"
    # the thesis' fallback centres the survey on the search's highest reading, which in the puff
    # sea lies downstream of the seep (11 m here): the survey's 40 m square must cover the seep
    centre = points(survey.value)[0]
    assert max(abs(centre[0] - SEEP[0]), abs(centre[1] - SEEP[1])) <= 40 / 2
    assert not [e for e in log if e.name == "PLUME_DETECTOR_CLUSTER_CENTERS_LIST" and e.value
                and e.time < search_complete.time]
    # no acoustic target holds the estimate: pProbMapper asks for the closer survey, the helm flies
    # its lanes (MODE REFINE, the readings recorded), and its end brings the sample waypoint
    survey_complete = first(log, "SURVEY_COMPLETE", "true")
    refine = first(log, "REFINE_UPDATES", after=survey_complete.time - 1e-9)
    assert refine.src == "pProbMapper" and len(points(refine.value)) >= 4
    assert first(log, "REFINE_REQ", "true", after=survey_complete.time - 1e-9).src == "pProbMapper"
    flying = first(log, "MODE", "ACTIVE:REFINE", after=refine.time - 1e-9)
    done = first(log, "REFINE_COMPLETE", "true", after=flying.time)
    assert first(log, "REFINE_ACTIVE", "true", after=refine.time - 1e-9).time < done.time
    sample = first(log, "FLUORESCENCE_WAYPOINTS", after=done.time - 1e-9)
    assert sample.src == "pProbMapper" and not [e for e in log if e.name == "FLUORESCENCE_WAYPOINTS"
                                                and e.time < done.time]
    assert math.dist(points(sample.value)[0], SEEP) <= 10.0


@pytest.mark.long   # a whole mission of its own: -m long (.ci/run)
def test_no_signal_at_all_returns_home(tmp_path):
    _, alog = run_demo(tmp_path, "--no-sonar-target", "--no-fluorescence")
    log = entries(alog)
    survey_complete = first(log, "SURVEY_COMPLETE", "true")
    assert first(log, "SAMPLE_REQ", "false", after=survey_complete.time - 1e-9).src == "pProbMapper"
    assert first(log, "RETURN_REQ", "true", after=survey_complete.time - 1e-9).src == "pProbMapper"
    assert not [e for e in log if e.name == "FLUORESCENCE_WAYPOINTS"]
    assert first(log, "MODE", "ACTIVE:RETURN").time > survey_complete.time
    assert first(log, "MISSION", "complete")


DETECTOR_INPUTS = ["SONAR_PING_DATA", "NAV_X", "NAV_Y", "NAV_HEADING", "SONAR_NUMBER_OF_SAMPLES",
                   "SONAR_NUM_STEPS", "SONAR_START_ANGLE_GRADS", "SONAR_STOP_ANGLE_GRADS", "SONAR_RANGE",
                   "SONAR_TRANSMIT_ENABLE", "SONAR_SPEED_OF_SOUND"]


def replay_into_detector(alog: Path, tmp_path: Path, *replay_options: str) -> list[str]:
    """`auvplume replay` of the mission's log into pPlumeDetector alone (the mission's own
    configuration) until the search ends; the PLUME_DETECTOR_CLUSTER_CENTERS_LIST it posts."""
    mission = alog.parents[2] / "targ_plume_sim.moos"
    end = first(entries(alog), "SEARCH_COMPLETE", "true").time
    with MoosDB() as db, Watcher(db.port, subscribe=["PLUME_DETECTOR_CLUSTER_CENTERS_LIST"]) as watcher:
        with run_process([sys.executable, "-m", "auvplume.apps.pPlumeDetector.app", mission,
                          f"--moos_port={db.port}"], log_path=tmp_path / "detector.log") as detector:
            detector.wait_for_output("connected", timeout=20)
            time.sleep(1.0)
            subprocess.run([sys.executable, "-m", "auvplume", "replay", str(alog), "--port", str(db.port),
                            "--end", f"{end:.3f}", "--vars", *DETECTOR_INPUTS, "--no-progress", *replay_options],
                           check=True, timeout=240)
            time.sleep(3.0)
    return [m.payload.decode() for m in watcher.messages("PLUME_DETECTOR_CLUSTER_CENTERS_LIST")]


def test_replaying_the_mission_log_into_the_detector_reproduces_its_detections(full_run, logged_sweeps, tmp_path):
    """Item 5 of the missions issue: `auvplume replay` of the mission's .alog into pPlumeDetector alone."""
    _, alog = full_run
    logged = [e for e in entries(alog) if e.name == "PLUME_DETECTOR_CLUSTER_CENTERS_LIST" and e.value]
    end = first(entries(alog), "SEARCH_COMPLETE", "true").time
    replayed = [listed for listed in replay_into_detector(alog, tmp_path, "--warp", "20") if listed]
    expected = [e.value for e in logged if e.time <= end]
    # each beam is georeferenced with the nav at its own ping time, so mail order does not matter;
    # both sides are rounded to 2 decimals, from values a log's 5 decimals apart
    assert len(replayed) == len(expected)
    for ours, theirs in zip(replayed, expected):
        assert len(centres(ours)) == len(centres(theirs)), (ours, theirs)
        for mine, live in zip(centres(ours), centres(theirs)):
            assert mine == pytest.approx(live, abs=0.01 + LOGGED_DIGITS), (ours, theirs)
    # and offline, the same pipeline over the log (`auvplume detect --alog`): offline == replay == live
    offline = [result.clusters for _, result in logged_sweeps if result.clusters]
    assert len(offline) >= len(expected)
    for clusters, listed in zip(offline, expected):
        assert_same_clusters(clusters, listed)


# --------------------------------------------------------------------------------------------
# offline == replay == live, and the stock uPlayback's order (issues 10 and 16)


def centre_lists(log) -> list[str]:
    """The live run's PLUME_DETECTOR_CLUSTER_CENTERS_LIST, one per sweep (empty when none)."""
    return [e.value for e in log if e.name == "PLUME_DETECTOR_CLUSTER_CENTERS_LIST"]


LOGGED_DIGITS = 1e-4  # pLogger writes 5 decimals: offline results may differ from live by this


def centres(listed: str) -> list[tuple[float, float, float]]:
    """A PLUME_DETECTOR_CLUSTER_CENTERS_LIST value as (x, y, radius) triples."""
    return [tuple(map(float, c.split(","))) for c in listed.split(":")] if listed else []


def assert_same_clusters(clusters, listed: str, tolerance: float = 0.005 + LOGGED_DIGITS) -> None:
    """Clusters computed from the log are the live ones posted (2 decimals) as ``listed``.

    Not string equality: the log's 5-decimal values can put an offline centre a hair across a
    rounding boundary (9.764999 offline, 9.765001 live)."""
    theirs = centres(listed)
    assert len(clusters) == len(theirs), listed
    for cluster, (x, y, r) in zip(clusters, theirs):
        assert (cluster.x_m, cluster.y_m, cluster.radius_m) == pytest.approx((x, y, r), abs=tolerance), listed


def heard_whole(log, logged_sweeps, sweeps) -> tuple[list[str], list]:
    """The live sweeps from the second (its first may be partial), and the same of ``sweeps``
    (the pipeline's over the log in some delivery order, the same scans by assumption), matched by
    :func:`~auvplume.detection.pipeline.live_offset` on ``logged_sweeps``, the pipeline's over the
    log as logged."""
    from auvplume.detection.pipeline import live_offset

    live = centre_lists(log)
    posted = [e.time for e in log if e.name == "PLUME_DETECTOR_NUM_SCANS"][:len(live)]
    offset = live_offset(posted, [finished.time for finished, _ in logged_sweeps])
    return live[1:], sweeps[offset + 1:offset + len(live)]


def pipeline_sweeps(entries):
    """pPlumeDetector's pipeline over the entries as delivered: (finished sweep, result) pairs."""
    from auvplume.detection.pipeline import SweepPipeline, run_log

    pipeline = SweepPipeline()
    return [(finished, finished.process()) for finished in run_log(pipeline, entries)], pipeline


def test_detect_over_the_mission_log_gives_the_live_detections(full_run, logged_sweeps, tmp_path):
    _, alog = full_run
    log = entries(alog)
    live, sweeps = heard_whole(log, logged_sweeps, logged_sweeps)
    assert len(live) - len(sweeps) <= 1  # same scans (the last may not have been published live)
    assert any(live)
    for (_, result), listed in zip(sweeps, live):
        assert_same_clusters(result.clusters, listed)
    # and the command line, with its CSV
    out = tmp_path / "detect"
    run = subprocess.run([sys.executable, "-m", "auvplume", "detect", "--alog", str(alog), "-o", str(out),
                          "--no-images", "-q"], capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stderr
    import csv

    rows = list(csv.DictReader((out / "cluster_centers.csv").open()))
    for (finished, _), listed in zip(sweeps, live):
        ours = [r for r in rows if int(r["scan"]) == finished.scan]
        theirs = centres(listed)
        assert len(ours) == len(theirs), (finished.scan, listed)
        for row, (x, y, r) in zip(ours, theirs):
            assert (float(row["x_m"]), float(row["y_m"]), float(row["radius_m"])) == pytest.approx((x, y, r), abs=0.006)


@pytest.mark.parametrize("warp", [1, 10, 50])
def test_the_mission_in_uplaybacks_order_gives_the_live_detections(full_run, logged_sweeps, warp):
    """Per 10 ms at warp W the tick's entries newest first, restamped on delivery (issue 16)."""
    from auvplume.moos.alog import LogEntry
    from auvplume.moos.player import uplayback_order

    _, alog = full_run
    log = entries(alog)
    inputs = [e for e in log if e.name.startswith(("NAV_", "SONAR_"))]
    delivered = [LogEntry(delay, e.name, e.source, e.value) for delay, e in uplayback_order(inputs, warp)]
    sweeps, pipeline = pipeline_sweeps(delivered)
    assert len(sweeps) == len(logged_sweeps)  # same scans as the log in time order
    live, sweeps = heard_whole(log, logged_sweeps, sweeps)
    assert len(live) - len(sweeps) <= 1  # (the last may not have been published live)
    nav = {name: [(e.time, e.value) for e in log if e.name == name] for name in ("NAV_X", "NAV_Y", "NAV_HEADING")}
    errors = []
    for (finished, result), listed in zip(sweeps, live):
        theirs = centres(listed)
        assert len(result.clusters) == len(theirs), (finished.scan, listed)
        for cluster, (x, y, _) in zip(result.clusters, theirs):
            errors.append(math.hypot(cluster.x_m - x, cluster.y_m - y))
            # Within a tick only the order survives, so the error is at most what the vehicle
            # moved in one tick of log time (at warp 1, 10 ms: nothing at 2 decimals).
            t = finished.sweep.times[cluster.device_angle] * warp + inputs[0].time
            tick = 0.01 * warp
            moved = max(abs(_at(nav["NAV_HEADING"], t + tick) - _at(nav["NAV_HEADING"], t - tick)) % 360, 0.0)
            moved = min(moved, 360 - moved)
            shift = math.hypot(_at(nav["NAV_X"], t + tick) - _at(nav["NAV_X"], t - tick),
                               _at(nav["NAV_Y"], t + tick) - _at(nav["NAV_Y"], t - tick))
            bound = 0.05 + shift + math.radians(moved) * cluster.sonar_range_m
            assert errors[-1] <= bound, (finished.scan, errors[-1], bound)
    # half the centres within 5 cm of the live ones (measured: 0.04 m at warps 10 and 50, 0.006 m at
    # warp 1; a little more when the mission was flown on a loaded machine)
    assert errors and sorted(errors)[len(errors) // 2] <= 0.075, errors
    if warp > 1:
        assert pipeline.order.reordered_batches


def _at(series, t):
    times = [s[0] for s in series]
    import bisect

    i = min(max(bisect.bisect_left(times, t), 1), len(series) - 1)
    (t0, v0), (t1, v1) = series[i - 1], series[i]
    return v0 if t1 == t0 else v0 + (v1 - v0) * (t - t0) / (t1 - t0)


def test_replay_in_uplaybacks_order_into_the_detector(full_run, tmp_path):
    """`auvplume replay --order uplayback` into pPlumeDetector: what the stock uPlayback's batches
    would give (with the pings it cannot carry), the same as the pipeline over that order."""
    from auvplume.moos.alog import LogEntry
    from auvplume.moos.player import uplayback_order

    _, alog = full_run
    log = entries(alog)
    end = first(log, "SEARCH_COMPLETE", "true").time
    inputs = [e for e in log if e.name in DETECTOR_INPUTS and e.time <= end]
    warp = 50
    delivered = [LogEntry(delay, e.name, e.source, e.value) for delay, e in uplayback_order(inputs, warp)]
    expected = [result.clusters for _, result in pipeline_sweeps(delivered)[0]]
    replayed = replay_into_detector(alog, tmp_path, "--warp", str(warp), "--order", "uplayback")
    assert len(replayed) in (len(expected) - 1, len(expected))
    for listed, clusters in zip(replayed, expected):
        theirs = centres(listed)
        assert len(theirs) == len(clusters)
        for (x, y, r), c in zip(theirs, clusters):
            assert (x, y, r) == pytest.approx((c.x_m, c.y_m, c.radius_m), abs=0.011)
