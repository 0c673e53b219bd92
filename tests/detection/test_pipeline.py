"""The one sweep pipeline: time order restored, each beam's own nav, sweeps out once the nav is in.

A mission log is written the way pLogger writes it (pings in the .blog, nav and sonar settings in
the .alog) from the sonar simulator's scene and a vehicle on a gentle turn, then run through the
pipeline in time order, through `auvplume detect --alog`, and in the stock uPlayback's order.
"""
from __future__ import annotations

import csv
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from auvplume.detection import Detector, DetectorConfig
from auvplume.detection.navigation import NavHistory
from auvplume.detection.pipeline import ArrivalOrder, SweepPipeline, run_log
from auvplume.moos.alog import ALogWriter, LogEntry, read_alog
from auvplume.moos.player import uplayback_order
from auvplume.ping360.messages import AUTO_DEVICE_DATA, DEVICE_DATA, Ping, decode_ping, encode_ping
from auvplume.ping360.scene import Plume, Pose, Scene
from auvplume.ping360.settings import SectorScan, samples_and_period

PLUME = Plume(x=9.0, y=22.0, radius=1.2, density=0.8)
RANGE_M, SAMPLES, PING_PERIOD, NAV_PERIOD = 20.0, 600, 0.083, 0.1


def pose_at(t: float) -> Pose:
    """1.5 m/s on a 2 deg/s turn to starboard from heading 10."""
    heading = 10.0 + 2.0 * t
    # integral of 1.5 * (sin h, cos h) dt with h in radians
    h0, rate = math.radians(10.0), math.radians(2.0)
    h = h0 + rate * t
    return Pose(1.5 / rate * (math.cos(h0) - math.cos(h)), 1.5 / rate * (math.sin(h) - math.sin(h0)), heading % 360)


SONAR_SETTINGS = [("NUMBER_OF_SAMPLES", SAMPLES), ("NUM_STEPS", 2), ("RANGE", RANGE_M), ("SPEED_OF_SOUND", 1500.0),
                  ("START_ANGLE_GRADS", 150.0), ("STOP_ANGLE_GRADS", 250.0), ("TRANSMIT_ENABLE", 1.0)]


def encoded_beam(scene, t, angle):
    """The sonar simulator's ping at ``angle`` from the vehicle's pose at ``t``, as logged."""
    samples, period = samples_and_period(RANGE_M, SAMPLES)
    data = scene.beam(pose_at(t), angle, samples, period)
    return encode_ping(Ping(DEVICE_DATA, 1, 1, angle, 20, period, 750, samples, data))


def write_mission_log(path, prefix="SONAR_", duration=30.0):
    scene = Scene(plumes=[PLUME], seed=5)
    scan = SectorScan(150, 250, 2)
    events = [(0.5, f"{prefix}{name}", value) for name, value in SONAR_SETTINGS]
    t = 0.0
    while t < duration:
        pose = pose_at(t)
        events += [(t, "NAV_X", pose.x), (t + 1e-5, "NAV_Y", pose.y), (t + 2e-5, "NAV_HEADING", pose.heading)]
        t += NAV_PERIOD
    t = 1.0
    while t < duration:
        events.append((t, f"{prefix}PING_DATA", encoded_beam(scene, t, next(scan))))
        t += PING_PERIOD * (1.0 + 0.2 * math.sin(7.0 * t))  # not quite regular, as a real sonar
    with ALogWriter(path, logstart=1000.0) as log:
        for t, name, value in sorted(events, key=lambda e: e[0]):
            log.write(1000.0 + t, name, "uSim", value)
    return path


@pytest.fixture(scope="module")
def mission_log(tmp_path_factory):
    return write_mission_log(tmp_path_factory.mktemp("mission") / "mission.alog")


@pytest.fixture(scope="module")
def entries(mission_log):
    return read_alog(mission_log).sorted_entries()


def clusters_of(pipeline_sweeps):
    return [[(c.x_m, c.y_m, c.radius_m) for c in finished.process().clusters] for finished in pipeline_sweeps]


@pytest.fixture(scope="module")
def in_time_order(entries):
    pipeline = SweepPipeline()
    return clusters_of(run_log(pipeline, entries))


def test_in_time_order_the_pipeline_is_the_detector_with_each_beams_own_nav(entries, in_time_order):
    """The reference: every ping fed to a Detector with the nav interpolated at its time from the
    whole log (which the pipeline only has once the nav after the sweep is in)."""
    nav = NavHistory()
    for e in entries:
        if e.name.startswith("NAV_"):
            nav.update({"NAV_X": "x", "NAV_Y": "y", "NAV_HEADING": "heading"}[e.name], e.value, e.time)
    detector = Detector(DetectorConfig(range_m=RANGE_M))
    detector.set_sector(150, 250, 2)
    expected = []
    for e in entries:
        if e.name == "SONAR_PING_DATA":
            result = detector.feed(decode_ping(e.value), nav.at(e.time))
            if result is not None:
                expected.append([(c.x_m, c.y_m, c.radius_m) for c in result.clusters])
    assert len(in_time_order) == len(expected) >= 6
    assert in_time_order == expected
    centres = [c for sweep in in_time_order[1:] for c in sweep[:1]]
    assert centres and all(math.hypot(x - PLUME.x, y - PLUME.y) < 0.6 for x, y, _ in centres), centres


@pytest.mark.parametrize("warp", [1, 10, 50])
def test_uplayback_order_and_stamps_give_the_same_detections(entries, in_time_order, warp):
    """uPlayback's batches (per 10 ms at warp W, newest first, stamped on delivery), as issue 16 found."""
    inputs = [e for e in entries if e.name.startswith(("NAV_", "SONAR_"))]
    replayed = [LogEntry(delay, e.name, e.source, e.value) for delay, e in uplayback_order(inputs, warp)]
    pipeline = SweepPipeline()
    got = clusters_of(run_log(pipeline, replayed))
    assert pipeline.order.player == (warp > 1)
    assert [len(s) for s in got] == [len(s) for s in in_time_order]
    errors = [math.hypot(a[0] - b[0], a[1] - b[1]) for s, t in zip(got, in_time_order) for a, b in zip(s, t)]
    # Within a tick only the order survives: at warp 1 (10 ms of log per tick) the centres are
    # the live ones; at higher warps the ping times inside a tick are estimates.
    assert errors and np.median(errors) < 0.05 and max(errors) < (0.05 if warp == 1 else 0.1), errors


def write_regular_log(path, nav_phase):
    """A 10 Hz sonar and 10 Hz nav: a ping 5 ms into every 100 ms, the nav ``nav_phase`` into it
    (the pose at the middle of the 100 ms, whenever it was stamped)."""
    scene = Scene(plumes=[PLUME], seed=5)
    scan = SectorScan(150, 250, 2)
    with ALogWriter(path, logstart=1000.0) as log:
        for name, value in SONAR_SETTINGS:
            log.write(1000.0, f"SONAR_{name}", "uSim", value)
        for k in range(1, 300):
            ping_time = 0.1 * k + 0.005
            log.write(1000.0 + ping_time, "SONAR_PING_DATA", "uSim", encoded_beam(scene, ping_time, next(scan)))
            pose = pose_at(0.1 * k + 0.05)
            for name, value in (("NAV_X", pose.x), ("NAV_Y", pose.y), ("NAV_HEADING", pose.heading)):
                log.write(1000.0 + 0.1 * k + nav_phase, name, "uSim", value)
    return read_alog(path).sorted_entries()


def test_uplayback_cannot_tell_apart_logs_whose_live_centres_differ(tmp_path):
    """Why the uPlayback-order test allows more than 0.05 m above warp 1: two logs whose nav comes
    15 ms or 95 ms after each ping reach the listener identically at warps 10 and 50 (same
    batches, same order, same stamps), yet live their centres are more than 0.1 m apart, so any
    replayer is more than 0.05 m off for one of them."""
    early, late = (write_regular_log(tmp_path / f"{phase}.alog", phase) for phase in (0.015, 0.095))
    for warp in (10, 50):
        delivered = [[(delay, e.name, e.value) for delay, e in uplayback_order(log, warp)] for log in (early, late)]
        assert delivered[0] == delivered[1]
    live = [clusters_of(run_log(SweepPipeline(), log)) for log in (early, late)]
    assert [len(s) for s in live[0]] == [len(s) for s in live[1]] and sum(map(len, live[0])) >= 2
    gaps = [math.hypot(a[0] - b[0], a[1] - b[1]) for s, t in zip(*live) for a, b in zip(s, t)]
    assert min(gaps) > 0.1, gaps


@pytest.mark.slow  # runs `auvplume detect` as a process
def test_detect_alog_writes_the_same_clusters(mission_log, in_time_order, tmp_path):
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "auvplume", "detect", "--alog", str(mission_log), "-o", str(out),
                          "--no-images", "-q", "--range", str(RANGE_M)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    rows = list(csv.DictReader((out / "cluster_centers.csv").open()))
    by_scan = {}
    for row in rows:
        by_scan.setdefault(int(row["scan"]), []).append((float(row["x_m"]), float(row["y_m"]), float(row["radius_m"])))
    expected = {scan: clusters for scan, clusters in enumerate(in_time_order, 1) if clusters}
    assert by_scan.keys() == expected.keys()
    for scan, clusters in expected.items():
        assert np.allclose(by_scan[scan], clusters, atol=0.0006)
    assert (out / "track_detections.png").stat().st_size > 1000


@pytest.mark.slow  # runs `auvplume detect` as a process
def test_detect_alog_takes_the_sonar_prefix(tmp_path):
    log = write_mission_log(tmp_path / "prefixed.alog", prefix="PING360_", duration=12.0)
    runs = {}
    for prefix in ("PING360", "SONAR"):
        out = tmp_path / prefix
        run = subprocess.run([sys.executable, "-m", "auvplume", "detect", "--alog", str(log), "-o", str(out),
                              "--sonar-prefix", prefix, "--no-images"], capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        runs[prefix] = run
    assert "0 sweeps" not in runs["PING360"].stdout
    assert "0 sweeps" in runs["SONAR"].stdout and "holds no SONAR_PING_DATA" in runs["SONAR"].stderr


# --------------------------------------------------------------------------------------------
# the parts, one at a time


def ping(angle, message_id=DEVICE_DATA, sector=None):
    extra = dict(start_angle=sector[0], stop_angle=sector[1], num_steps=sector[2], delay=0) if sector else {}
    return Ping(message_id, 1, 1, angle, 20, 222, 750, 100, np.zeros(100, np.uint8), **extra)


def test_live_stamps_are_kept_even_out_of_order():
    order = ArrivalOrder()
    released = []
    # nav from one sender, a ping from another stamped just before it but delivered after
    for stamp, kind, item in [(10.0, "x", 1.0), (9.99, "ping", 150), (10.05, "ping", 151), (10.1, "x", 2.0)]:
        released += order.add(stamp, kind, item)
    released += order.release()
    assert released == [(9.99, "ping", 150), (10.0, "x", 1.0), (10.05, "ping", 151), (10.1, "x", 2.0)]
    assert not order.player


def test_a_players_batch_is_put_in_order_and_spread_over_its_tick():
    order = ArrivalOrder(tick=0.01)
    released = order.add(0.99, "ping", 244)
    # uPlayback's tick: 246, 248, 250, 248 and nav, delivered newest first with one stamp
    for kind, item in [("ping", 248), ("x", 2.0), ("ping", 250), ("ping", 248), ("x", 1.0), ("ping", 246)]:
        released += order.add(1.0, kind, item)
    released += order.release()
    assert [item for _, _, item in released] == [244, 246, 1.0, 248, 250, 2.0, 248]
    times = [t for t, _, _ in released]
    assert times == sorted(times) and 0.99 < times[1] and times[-1] < 1.0
    assert order.player


def test_a_head_slew_before_a_players_batch_does_not_decide_its_order():
    """The sonar's first ping is where its head was (350); the batch after it starts the sector."""
    order = ArrivalOrder(tick=0.01)
    released = order.add(0.5, "ping", 350)
    for angle in (154, 152, 150):  # newest first, one stamp
        released += order.add(1.0, "ping", angle)
    released += order.release()
    assert [item for _, _, item in released] == [350, 150, 152, 154]


def test_a_sweep_waits_for_the_nav_after_its_last_beam():
    pipeline = SweepPipeline()
    pipeline.set_sector(150, 152)
    for field in ("x", "y", "heading"):
        pipeline.add_nav(field, 0.0, 0.0)
    for t, angle in enumerate((150, 151, 152), start=1):
        pipeline.add_ping(ping(angle), float(t))
    pipeline.add_nav("x", 0.0, 3.5)  # closes the last ping's batch; y and heading are not in yet
    assert pipeline.poll() == []
    pipeline.add_nav("y", 4.0, 3.5)
    pipeline.add_nav("heading", 0.0, 3.5)
    pipeline.add_nav("x", 0.0, 3.6)
    (finished,) = pipeline.poll()
    assert finished.scan == 1 and finished.time == 3.0
    assert finished.sweep.nav_at(152).y == pytest.approx(4.0 * 3 / 3.5)  # interpolated at its own time


def test_without_nav_a_sweep_goes_after_nav_wait_on_the_clock():
    now = [0.0]
    pipeline = SweepPipeline(clock=lambda: now[0], nav_wait=1.0)
    pipeline.set_sector(150, 151)
    pipeline.add_ping(ping(150), 1.0)
    pipeline.add_ping(ping(151), 2.0)
    now[0] = 2.5
    assert pipeline.poll() == []          # the last ping's batch is released (hold over), the sweep waits
    now[0] = 3.6
    assert [f.scan for f in pipeline.poll()] == [1]


def test_settings_rebuild_the_detector_and_2301_pings_set_the_sector():
    pipeline = SweepPipeline(DetectorConfig(range_m=5.0))
    pipeline.set_sonar("RANGE", 12.0)
    pipeline.add_ping(ping(100, AUTO_DEVICE_DATA, (100, 104, 2)), 1.0)
    pipeline.add_ping(ping(102, AUTO_DEVICE_DATA, (100, 104, 2)), 2.0)
    pipeline.flush()
    assert (pipeline.start_grads, pipeline.stop_grads, pipeline.num_steps) == (100, 104, 2)
    first = pipeline.detector
    assert first.config.range_m == 12.0
    pipeline.set_sonar("SPEED_OF_SOUND", 1480.0)
    pipeline.add_ping(ping(104, AUTO_DEVICE_DATA, (100, 104, 2)), 3.0)
    assert pipeline.flush() == []         # the partial sweep was dropped with the old detector
    assert pipeline.detector is not first and pipeline.detector.config.speed_of_sound == 1480.0
    with pytest.raises(ValueError, match="angle"):
        pipeline.add_ping(SimpleNamespace(angle=400, data=np.zeros(5, np.uint8)), 4.0)
    assert not pipeline.active
    pipeline.set_sonar("TRANSMIT_ENABLE", 1)
    assert pipeline.active


def _still_pipeline(**kwargs):
    from types import SimpleNamespace

    pipeline = SweepPipeline(DetectorConfig(range_m=5.0), **kwargs)
    pipeline.set_sonar("START_ANGLE_GRADS", 150)
    pipeline.set_sonar("STOP_ANGLE_GRADS", 250)
    pipeline.set_sonar("TRANSMIT_ENABLE", 1)
    ping = lambda angle: SimpleNamespace(angle=angle, data=np.zeros(100, np.uint8), sample_period=0)
    return pipeline, ping


def _feed(pipeline, ping, angles, t0, x_of):
    for step, angle in enumerate(angles):
        t = t0 + 0.1 * step
        for field, value in (("x", x_of(step)), ("y", 0.0), ("heading", 0.0)):
            pipeline.add_nav(field, value, t)
        pipeline.add_ping(ping(angle), t)


def test_the_stale_ping_and_nav_a_db_hands_over_are_not_used_for_sweeps():
    pipeline, ping = _still_pipeline(not_before=100.0)
    _feed(pipeline, ping, [199], 50.0, lambda step: 500.0)   # the DB's last values, long ago
    _feed(pipeline, ping, range(150, 251), 100.0, lambda step: 0.0)
    (finished,) = pipeline.poll() + pipeline.flush()
    assert pipeline.stale_entries == 4          # one ping, one x, one y, one heading
    assert finished.sweep.angles == tuple(range(150, 251))
    assert np.all(finished.sweep.nav[150:251, 0] == 0.0)


def test_a_log_replayed_with_its_old_stamps_is_processed_after_the_handover():
    """A player publishes a log with its logged times, all before the app started: only the first
    of each kind can be the DB's handover; the rest is fresh mail."""
    pipeline, ping = _still_pipeline(not_before=1000.0)
    _feed(pipeline, ping, range(149, 251), 10.0, lambda step: 0.0)
    (finished,) = pipeline.poll() + pipeline.flush()
    assert pipeline.stale_entries == 4
    assert finished.sweep.angles == tuple(range(150, 251))


@pytest.mark.parametrize("jump_at, kept", [(50, None), (98, tuple(range(150, 248)))])
def test_a_sweep_straddling_a_nav_jump_is_dropped_or_loses_only_its_few_beams_past_it(jump_at, kept):
    pipeline, ping = _still_pipeline()
    _feed(pipeline, ping, range(150, 251), 0.0, lambda step: 200.0 if step >= jump_at else 0.0)
    finished = pipeline.poll() + pipeline.flush()
    assert pipeline.cut_sweeps == 1 and "straddled a nav jump of 200.0 m" in pipeline.last_cut
    if kept is None:
        assert finished == [] and pipeline.dropped_sweeps == 1
    else:
        (sweep,) = [f.sweep for f in finished]
        assert sweep.angles == kept and not sweep.complete and not sweep.present[248:251].any()
        assert np.all(sweep.nav[list(kept), 0] == 0.0)
