"""pPlumeDetector as a process: a real MOOSDB, the app in its own process, a test client.

The test client (``auvplume.testing.Watcher``) publishes the sonar settings, navigation and raw
PING_DATA frames, as iPing360Device and pNodeReporter would, and records what the app posts.
"""
from __future__ import annotations

import csv
import math
import sys
import time
from pathlib import Path

import cv2 as cv
import numpy as np
import pyproj
import pytest

from auvplume.detection import Detector, DetectorConfig, NavState, PlumeTracker, TrackerConfig, confirmed_list
from auvplume.detection.pipeline import SweepPipeline, run_log
from auvplume.moos.alog import read_alog
from auvplume.ping360.log import read_log
from auvplume.ping360.messages import AUTO_DEVICE_DATA, Ping, decode_ping, encode_ping
from auvplume.ping360.scene import Plume, Pose, Scene
from auvplume.ping360.settings import SectorScan, samples_and_period
from auvplume.ping360.sim import Ping360Simulator
from auvplume.testing import MoosDB, Watcher, auvplume_command, run_process

from auvplume.apps.pPlumeDetector.app import PlumeDetector, main
from auvplume.formats import format_cluster_list

APP = [sys.executable, "-m", "auvplume.apps.pPlumeDetector.app"]
OUTPUTS = ["PLUME_DETECTOR_*", "VIEW_CIRCLE"]
LAT0, LON0 = 47.389271, -53.134431    # Holyrood, Newfoundland
SCOTT_INLET = (71.376350, -70.076860)
STARTUP = 60.0  # s for a process to import and connect on a loaded machine


def mission(tmp_path: Path, port: int, **params) -> Path:
    """A mission file with a pPlumeDetector block; params are written as key = value."""
    lines = [f"ServerHost = localhost", f"ServerPort = {port}", "Community = plume",
             f"LatOrigin = {LAT0}", f"LongOrigin = {LON0}", "",
             "ProcessConfig = pPlumeDetector", "{", "  AppTick = 20", "  CommsTick = 20"]
    params = {"log_dir": tmp_path, **params}
    lines += [f"  {key} = {value}" for key, value in params.items()]
    lines += ["}", ""]
    path = tmp_path / "detector.moos"
    path.write_text("\n".join(lines))
    return path


def start(tmp_path, db, **params):
    return run_process(APP + [mission(tmp_path, db.port, **params)], log_path=tmp_path / "app.log")


def configure(client: Watcher, start_grads: int, stop_grads: int, samples: int, range_m: float,
              transmit: bool = True) -> None:
    client.notify("SONAR_NUMBER_OF_SAMPLES", samples)
    client.notify("SONAR_NUM_STEPS", 1)
    client.notify("SONAR_RANGE", range_m)
    client.notify("SONAR_SPEED_OF_SOUND", 1500)
    client.notify("SONAR_START_ANGLE_GRADS", start_grads)
    client.notify("SONAR_STOP_ANGLE_GRADS", stop_grads)
    if transmit:
        client.notify("SONAR_TRANSMIT_ENABLE", 1)


def text(message) -> str:
    return message.payload.decode()


def centers_list(clusters) -> str:
    """The library's CLUSTER_CENTERS_LIST of these clusters: what the app must publish."""
    return format_cluster_list((c.x_m, c.y_m, c.radius_m) for c in clusters)


def wait_for_scans(client: Watcher, count: int, timeout: float = 60.0) -> list[str]:
    """Wait until ``count`` sweeps have been published; their CLUSTER_CENTERS_LIST values."""
    client.wait_for("PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS",
                    lambda m: len(client.messages("PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS")) >= count,
                    timeout=timeout)
    return [text(m) for m in client.messages("PLUME_DETECTOR_CLUSTER_CENTERS_LIST")]


def wait_for_file(path: Path, timeout: float = 20.0) -> Path:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{path} was not written within {timeout:g} s")
        time.sleep(0.05)
    return path


def assert_latlon_matches(rows, origin) -> None:
    """CSV lat/lon agree with the local x/y from ``origin`` (an independent geodesic, 0.1 m)."""
    geod = pyproj.Geod(ellps="WGS84")
    for row in rows:
        x, y = float(row["x_m"]), float(row["y_m"])
        lon, lat, _ = geod.fwd(origin[1], origin[0], math.degrees(math.atan2(x, y)), math.hypot(x, y))
        north, east = (lat - float(row["lat"])) * 111_000, (lon - float(row["lon"])) * 111_000 * math.cos(math.radians(lat))
        assert math.hypot(north, east) < 0.1, row


def log_frames(path: Path) -> list[bytes]:
    """The ping frames of a Ping Viewer log, in order."""
    return [r.frame for r in read_log(path) if r.message_id in (2300, 2301)]


# --------------------------------------------------------------------------------------------
# interface


def test_readme_tables_are_the_code_tables(repo_dir):
    readme = (repo_dir / "apps" / "pPlumeDetector" / "README.md").read_text()
    assert PlumeDetector.markdown_tables() in readme


def test_every_c54_publication_is_declared():
    declared = {v.name for v in PlumeDetector.PUBLISHES}
    c54 = {"PLUME_DETECTOR_NUM_SCANS", "PLUME_DETECTOR_CLUSTERING_BLOCK_WIDTH",
           "PLUME_DETECTOR_CLUSTER_<N>_X_M", "PLUME_DETECTOR_CLUSTER_<N>_Y_M",
           "PLUME_DETECTOR_CLUSTER_<N>_RADIUS_M", "PLUME_DETECTOR_NUM_CLUSTERS",
           "PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "PLUME_DETECTOR_STATE_STRING",
           "PLUME_DETECTOR_STATE_NUM", "PLUME_DETECTOR_STATUS_STRING", "PLUME_DETECTOR_STATUS_NUM",
           "PLUME_DETECTOR_CLUSTERING_TIME_SECS", "PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS"}
    assert c54 <= declared


@pytest.mark.slow
def test_unknown_parameter_is_a_config_warning_naming_the_key_and_the_file(tmp_path):
    """One policy for every app (MOOS-IvP's reportUnhandledConfigWarning): a key no parameter
    names is reported in the appcast and on stderr with its file and line; the app runs."""
    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS + ["APPCAST"]) as client:
        path = mission(tmp_path, db.port, segmentation_treshold=30)
        with run_process(APP + [path], log_path=tmp_path / "app.log") as app:
            client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
            client.notify("APPCAST_REQ", "node=all,app=all,duration=3.0,key=test,thresh=any")
            cast = text(client.wait_for("APPCAST", lambda m: "segmentation_treshold" in text(m), timeout=30))
            assert "Unhandled config line: segmentation_treshold = 30" in cast
            out = app.wait_for_output("segmentation_treshold", timeout=30)
            assert app.alive()
    assert f"config warning: Unhandled config line: segmentation_treshold = 30 ({path}:" in out, out
    assert "Traceback" not in out


@pytest.mark.parametrize("key,value", [
    ("min_fill", "lots"), ("min_fill", "120"), ("clustering_method", "kmeans"), ("image_width", "0"),
    ("image_width", "400.5"), ("sonar_clockwise", "sometimes"), ("block_width", "-1"),
    ("log_dir", "/dev/null/logs"), ("confirm_hits", "0"), ("confirm_gate", "0"),
])
def test_invalid_parameter_is_a_configuration_error_naming_the_key(tmp_path, capsys, key, value):
    path = mission(tmp_path, 1, **{key: value})
    assert main([str(path)]) == 1
    err = capsys.readouterr().err
    assert "configuration error" in err and key in err and str(path) in err, err


def test_more_confirm_hits_than_the_window_is_a_configuration_error(tmp_path, capsys):
    path = mission(tmp_path, 1, confirm_hits=4, confirm_window=3)
    assert main([str(path)]) == 1
    err = capsys.readouterr().err
    assert "confirm_hits" in err and "cannot exceed window" in err and str(path) in err, err


# --------------------------------------------------------------------------------------------
# a real recording: SampleTylerData (5 m pool sector scan, a compact target ~2.5 m ahead)

TYLER_PARAMS = dict(block_width=0.25, min_fill=30, noise_range=1.0, instrument_offset_x=0.0,
                    num_cluster_outputs=3, confirm_hits=2, confirm_window=3, confirm_gate=0.5)


def offline_sweeps(frames, **config) -> list:
    detector = Detector(DetectorConfig(**config), origin=(LAT0, LON0))
    detector.set_sector(150, 250, 1)
    results = []
    for frame in frames:
        result = detector.feed(decode_ping(frame), NavState(0.0, 0.0, 0.0))
        if result is not None:
            results.append(result)
    return results


@pytest.mark.slow
def test_tyler_recording_gives_the_offline_detections(tmp_path, shared_file):
    frames = log_frames(shared_file("data/ping360/duke_robosub/SampleTylerData.bin"))
    expected = offline_sweeps(frames, block_width_m=0.25, min_fill_percent=30.0, noise_range_m=1.0,
                              instrument_offset_x_m=0.0, range_m=5.0)
    assert len(expected) >= 3 and any(r.clusters for r in expected)

    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client, \
            start(tmp_path, db, **TYLER_PARAMS, save_images="false") as app:
        state = client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
        assert text(state) == "DB_CONNECTED"
        client.notify("NAV_X", 0.0)
        client.notify("NAV_Y", 0.0)
        client.notify("NAV_HEADING", 0.0)
        configure(client, 150, 250, 1200, 5.0, transmit=False)
        client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "STANDBY", timeout=30)
        client.notify("SONAR_TRANSMIT_ENABLE", 1)
        client.wait_for("PLUME_DETECTOR_STATE_NUM", lambda m: m.double == 3, timeout=30)
        for frame in frames:
            client.notify("SONAR_PING_DATA", frame)
        published = wait_for_scans(client, len(expected))
        assert app.alive()
        app.stop(grace=20)

    assert published == [centers_list(r.clusters) for r in expected]
    root, = tmp_path.glob("plume_detector_data_*")
    assert not (root / "viewable_images").exists()  # save_images = false
    rows = list(csv.DictReader((root / "cluster_centers.csv").open()))
    assert len(rows) == sum(len(r.clusters) for r in expected)
    assert_latlon_matches(rows, (LAT0, LON0))  # the mission's LatOrigin/LongOrigin
    scans = [m.double for m in client.messages("PLUME_DETECTOR_NUM_SCANS")]
    assert scans == list(range(1, len(expected) + 1))
    counts = [m.double for m in client.messages("PLUME_DETECTOR_NUM_CLUSTERS")]
    assert counts == [len(r.clusters) for r in expected]
    # the target: about 2.5 m out at device angle ~195, i.e. just port of dead ahead
    best = max((c for r in expected for c in r.clusters), key=lambda c: c.radius_m)
    assert math.hypot(best.x_m, best.y_m) == pytest.approx(2.55, abs=0.3)
    assert -0.6 < best.x_m < 0.2
    # zero-filled outputs beyond the clusters found, largest first otherwise
    last = expected[-1].clusters
    for n in range(1, 4):
        radius = client.messages(f"PLUME_DETECTOR_CLUSTER_{n}_RADIUS_M")[-1].double
        assert radius == (pytest.approx(last[n - 1].radius_m) if n <= len(last) else 0.0)
    assert client.messages("PLUME_DETECTOR_CLUSTER_4_X_M") == []
    # cross-sweep confirmation (confirm_* parameters) as the library's tracker makes it
    tracker = PlumeTracker(TrackerConfig(confirm_hits=2, window=3, gate_m=0.5))
    confirmed = [confirmed_list(tracker.update(r.clusters)) for r in expected]
    assert [text(m) for m in client.messages("PLUME_DETECTOR_CONFIRMED_LIST")] == confirmed
    assert confirmed[-1].count(",") == 4  # one plume: the target, x,y,radius,sightings,uncertainty
    assert client.messages("PLUME_DETECTOR_NUM_CONFIRMED")[-1].double == 1.0
    order = [m.key for m in client.mail if m.key in ("PLUME_DETECTOR_CONFIRMED_LIST",
                                                     "PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS")]
    assert order == ["PLUME_DETECTOR_CONFIRMED_LIST", "PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS"] * len(expected)
    with open(root / "confirmed_plumes.csv", newline="") as f:
        (plume,) = csv.DictReader(f)
    assert int(plume["sightings"]) == int(confirmed[-1].split(",")[3])


# --------------------------------------------------------------------------------------------
# the simulator's scene: a plume at a known position, a moving vehicle


PLUME = Plume(x=6.0, y=17.0, radius=1.2, density=0.8)
PING_PERIOD_S = 0.02  # between the recorded pings (the log's stamps)
SIM_RANGE, SIM_SAMPLES = 20.0, 600


def sim_pings(scene: Scene, poses, angles, sector=(150, 250)):
    """(pose, 2301 frame) pairs as iPing360Device would publish them in auto-transmit mode."""
    samples, period = samples_and_period(SIM_RANGE, SIM_SAMPLES)
    for pose, angle in zip(poses, angles):
        data = scene.beam(pose, angle, samples, period)
        ping = Ping(AUTO_DEVICE_DATA, 1, 1, angle, 20, period, 750, samples, data,
                    start_angle=sector[0], stop_angle=sector[1], num_steps=1, delay=0)
        yield pose, encode_ping(ping)


def vehicle_poses(count: int, heading: float = 20.0, step_m: float = 0.02):
    h = math.radians(heading)
    return [Pose(i * step_m * math.sin(h), i * step_m * math.cos(h), heading, 20.0) for i in range(count)]


def publish_ping(client: Watcher, pose: Pose, frame: bytes, prefix: str = "SONAR", time: float | None = None) -> None:
    """The pose, then the ping taken there; stamped ``time`` if given (else when posted)."""
    stamp = {} if time is None else {"time": time}
    client.notify("NAV_X", pose.x, **stamp)
    client.notify("NAV_Y", pose.y, **stamp)
    client.notify("NAV_HEADING", pose.heading, **stamp)
    client.notify(f"{prefix}_PING_DATA", frame, **stamp)


@pytest.mark.slow
def test_simulated_plume_is_georeferenced_and_products_are_written(tmp_path):
    scene = Scene(plumes=[PLUME], seed=7)
    scan = SectorScan(150, 250, 1)
    angles = [next(scan) for _ in range(201)]
    pings = list(sim_pings(scene, vehicle_poses(len(angles)), angles))

    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client, start(tmp_path, db) as app:
        client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
        client.notify("LAT_ORIGIN", SCOTT_INLET[0])  # overrides the mission's LatOrigin/LongOrigin
        client.notify("LONG_ORIGIN", SCOTT_INLET[1])
        configure(client, 150, 250, SIM_SAMPLES, SIM_RANGE)
        client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "ACTIVE", timeout=30)
        for pose, frame in pings:
            publish_ping(client, pose, frame)
        lists = wait_for_scans(client, 2)
        client.register("APPCAST")
        client.notify("APPCAST_REQ", "node=all,app=all,duration=3.0,key=test,thresh=any")
        appcast = text(client.wait_for("APPCAST", lambda m: "Scans: 2" in text(m), timeout=30))
        assert "State: ACTIVE   Status: GOOD" in appcast and "1: x=" in appcast, appcast
        client.notify("PLUME_DETECTOR_CSV_WRITE_CMD", 1)
        data_dirs = list(tmp_path.glob("plume_detector_data_*"))
        assert len(data_dirs) == 1
        root = data_dirs[0]
        csv_path = wait_for_file(root / "cluster_centers.csv")
        circles = [text(m) for m in client.messages("VIEW_CIRCLE")]
        assert app.alive()
        app.stop(grace=20)  # SIGTERM: the app finishes its sweeps and draws the track picture
    log = (tmp_path / "app.log").read_text()
    assert "Traceback" not in log, log

    for listed in lists:
        x, y, r = (float(v) for v in listed.split(":")[0].split(","))
        assert math.hypot(x - PLUME.x, y - PLUME.y) < 0.5, lists
        assert 0.5 < r < 3.0
    assert client.messages("PLUME_DETECTOR_CLUSTER_1_X_M")[-1].double == pytest.approx(x, abs=0.01)
    assert client.messages("PLUME_DETECTOR_CLUSTER_1_Y_M")[-1].double == pytest.approx(y, abs=0.01)
    assert any("label=plume_1" in c and f"x={x:.2f}" in c for c in circles)
    assert client.messages("PLUME_DETECTOR_CLUSTERING_BLOCK_WIDTH")[-1].double == 11  # 1 m at 20 m / 400 px
    clustering = [m.double for m in client.messages("PLUME_DETECTOR_CLUSTERING_TIME_SECS")]
    totals = [m.double for m in client.messages("PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS")]
    assert len(clustering) == len(totals) == 2 and all(0 < c < t for c, t in zip(clustering, totals))

    # products: both image sets and the text for each sweep, the CSV, and the track picture at exit
    for n in (1, 2):
        orig, view = root / "orig_images", root / "viewable_images"
        polar = cv.imread(str(orig / f"Scan_{n}_Im1_Segmented_Unwarped.png"), cv.IMREAD_UNCHANGED)
        assert polar.shape == (400, SIM_SAMPLES) and set(np.unique(polar)) <= {0, 1}
        for original, viewable in [("Im2_Segmented_Warped", "Img2_Segmented"),
                                   ("Img3_ClusteredCores", "Img3_ClusteredCores"),
                                   ("Img5_Clustered", "Img5_Clustered")]:
            labels = cv.imread(str(orig / f"Scan_{n}_{original}.png"), cv.IMREAD_UNCHANGED)
            scaled = cv.imread(str(view / f"Scan_{n}_{viewable}.png"), cv.IMREAD_UNCHANGED)
            assert labels.shape == scaled.shape == (400, 400)
            assert np.array_equal((labels > 0) * 255, scaled) and labels.any()
        regions = cv.imread(str(orig / f"Scan_{n}_Img4_LabelledRegions.png"), cv.IMREAD_UNCHANGED)
        assert regions.max() == len(lists[n - 1].split(":"))
        assert cv.imread(str(view / f"Scan_{n}_Img6_ClusterCircles.png")).shape == (400, 400, 3)
        data = (root / "viewable_images" / f"Scan_{n}_Data.txt").read_text()
        assert f"Num Clusters: {len(lists[n - 1].split(':'))}" in data
    rows = list(csv.DictReader(csv_path.open()))
    assert len(rows) == sum(len(s.split(":")) for s in lists)
    assert_latlon_matches(rows, SCOTT_INLET)
    assert (root / "track_detections.png").stat().st_size > 1000


@pytest.mark.parametrize("firmware, prefix", [("3.3.1", "SONAR"), ("3.1.1", "PING360")])
@pytest.mark.slow
def test_simulator_recordings_place_the_plume(tmp_path, repo_dir, firmware, prefix):
    """iPing360Device's recordings of the simulator (2301 and 2300 pings, sector 190-210 in
    steps of 2, 25 m): the default scene's plume is 20 m north of the vehicle at the origin."""
    path = repo_dir / "tests" / "fixtures" / "ping360" / f"sim_{firmware}_sector190-210.bin"
    if not path.exists():
        pytest.skip(f"{path} not found")
    frames = log_frames(path)
    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client, \
            start(tmp_path, db, sonar_prefix=prefix, save_images="false") as app:
        client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
        for name, value in [("NUMBER_OF_SAMPLES", 200), ("NUM_STEPS", 2), ("RANGE", 25),
                            ("START_ANGLE_GRADS", 190), ("STOP_ANGLE_GRADS", 210), ("TRANSMIT_ENABLE", 1)]:
            client.notify(f"{prefix}_{name}", value)
        client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "ACTIVE", timeout=30)
        publish_ping(client, Pose(0.0, 0.0, 0.0), frames[0], prefix)
        for frame in frames[1:]:
            client.notify(f"{prefix}_PING_DATA", frame)
        lists = wait_for_scans(client, 3)
        assert app.alive()
    for listed in lists:
        x, y, r = (float(v) for v in listed.split(":")[0].split(","))
        assert math.hypot(x - 0.0, y - 20.0) < 0.5 and 2.0 < r < 4.5, lists

@pytest.mark.slow
def test_malformed_ping_is_a_processing_error_and_the_next_good_ping_clears_it(tmp_path):
    scene = Scene(plumes=[PLUME], seed=3)
    pings = list(sim_pings(scene, vehicle_poses(3), [150, 151, 152]))
    good = pings[0][1]
    bad_checksum = good[:-1] + bytes([good[-1] ^ 0xFF])
    truncated = good[:len(good) // 2]
    ping = decode_ping(pings[2][1])
    other_count = encode_ping(Ping(AUTO_DEVICE_DATA, 1, 1, 152, 20, ping.sample_period, 750, 300,
                                   ping.data[:300], start_angle=150, stop_angle=250, num_steps=1, delay=0))
    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client, start(tmp_path, db) as app:
        client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
        configure(client, 150, 250, SIM_SAMPLES, SIM_RANGE, transmit=False)
        client.notify("SONAR_TRANSMIT_ENABLE", "true")  # a string flag, as some missions post
        client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "ACTIVE", timeout=30)
        # the next good ping: a normal one, then one with another sample count than
        # SONAR_NUMBER_OF_SAMPLES (a device may adjust it), which is used as it is
        for junk, next_good in ((bad_checksum, pings[1][1]), (b"not a ping at all", pings[1][1]),
                                (truncated, other_count)):
            mark = len(client.mail)
            client.notify("SONAR_PING_DATA", junk)
            client.wait_for("PLUME_DETECTOR_STATUS_STRING", lambda m: text(m) == "PROCESSING_ERROR",
                            since=mark, timeout=30)
            assert client.latest("PLUME_DETECTOR_STATUS_NUM").double == -3
            client.notify("SONAR_PING_DATA", next_good)
            client.wait_for("PLUME_DETECTOR_STATUS_STRING", lambda m: text(m) == "GOOD", since=mark, timeout=30)
            assert client.latest("PLUME_DETECTOR_STATUS_NUM").double == 1
        assert app.alive()
    log = (tmp_path / "app.log").read_text()
    assert "checksum" in log and "pings carry 300 samples" in log and "Traceback" not in log, log


@pytest.mark.slow
def test_timeout_when_pings_stop_while_active(tmp_path):
    scene = Scene(plumes=[PLUME], seed=4)
    pings = list(sim_pings(scene, vehicle_poses(2), [150, 151]))
    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client, \
            start(tmp_path, db, ping_timeout=0.5) as app:
        client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
        configure(client, 150, 250, SIM_SAMPLES, SIM_RANGE)
        publish_ping(client, *pings[0])
        client.wait_for("PLUME_DETECTOR_STATUS_STRING", lambda m: text(m) == "TIMEOUT", timeout=30)
        assert client.latest("PLUME_DETECTOR_STATUS_NUM").double == -2
        mark = len(client.mail)
        publish_ping(client, *pings[1])
        client.wait_for("PLUME_DETECTOR_STATUS_STRING", lambda m: text(m) == "GOOD", since=mark, timeout=30)
        # transmit off: STANDBY, and no timeout while the sonar is meant to be quiet
        client.notify("SONAR_TRANSMIT_ENABLE", 0)
        client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "STANDBY", since=mark, timeout=30)
        # on again: ACTIVE, and silent again: TIMEOUT (counted from the new start)
        mark = len(client.mail)
        client.notify("SONAR_TRANSMIT_ENABLE", 1)
        client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "ACTIVE", since=mark, timeout=30)
        client.wait_for("PLUME_DETECTOR_STATUS_STRING", lambda m: text(m) == "TIMEOUT", since=mark, timeout=30)
        assert app.alive()


@pytest.mark.slow
def test_mail_keeps_flowing_while_a_sweep_is_clustered(tmp_path):
    """A slow sweep (DBSCAN on a fine grid: seconds) must not hold up the pings of the next one.

    The nav after the last ping lets the second sweep finish at once instead of after the nav
    wait (1 s), which the first sweep's processing would otherwise race against."""
    scene = Scene(plumes=[Plume(x=0.0, y=13.0, radius=2.0, density=0.9)], seed=5)
    scan = SectorScan(190, 210, 1)
    angles = [next(scan) for _ in range(41)]  # two sweeps: 190 -> 210 -> 190
    pings = list(sim_pings(scene, [Pose(0.0, 0.0, 0.0, 20.0)] * len(angles), angles, sector=(190, 210)))
    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client, \
            start(tmp_path, db, clustering_method="dbscan", image_width=2400, save_images="false") as app:
        client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
        configure(client, 190, 210, SIM_SAMPLES, SIM_RANGE)
        client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "ACTIVE", timeout=30)
        for pose, frame in pings:
            publish_ping(client, pose, frame)
        for name in ("NAV_X", "NAV_Y", "NAV_HEADING"):
            client.notify(name, 0.0)
        wait_for_scans(client, 2, timeout=120)
        assert app.alive()
    order = [(m.key, m.double) for m in client.mail
             if m.key in ("PLUME_DETECTOR_NUM_SCANS", "PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS")]
    second_sweep = order.index(("PLUME_DETECTOR_NUM_SCANS", 2.0))
    first_result = [key for key, _ in order].index("PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS")
    assert second_sweep < first_result, order
    centre = [float(v) for v in text(client.latest("PLUME_DETECTOR_CLUSTER_CENTERS_LIST")).split(",")[:2]]
    assert math.hypot(centre[0], centre[1] - 13.0) < 0.5


# --------------------------------------------------------------------------------------------
# a logged run replayed: `auvplume log` records sonar + nav, `auvplume replay` plays it back


def offline_from_alog(alog_path: Path) -> list[str]:
    """The detections of a logged run computed without MOOS: the library's sweep pipeline (the
    app's own, as `auvplume detect --alog` runs it) over the log's entries in time order."""
    pipeline = SweepPipeline(DetectorConfig(), origin=(LAT0, LON0))
    return [centers_list(finished.process().clusters)
            for finished in run_log(pipeline, read_alog(alog_path).sorted_entries())]


def transmitted_frames(alog_path: Path) -> list[bytes]:
    """The PING_DATA frames of a log that the app processes (those while TRANSMIT_ENABLE is 1)."""
    frames, transmitting = [], False
    for entry in read_alog(alog_path).sorted_entries():
        if entry.name == "SONAR_TRANSMIT_ENABLE":
            transmitting = float(entry.value) == 1
        elif entry.name == "SONAR_PING_DATA" and transmitting:
            frames.append(entry.value)
    return frames


def record_sim_run(tmp_path: Path) -> Path:
    scene = Scene(plumes=[PLUME, Plume(x=-4.0, y=16.0, radius=0.8, density=0.7)], seed=11)
    scan = SectorScan(150, 250, 1)
    angles = [next(scan) for _ in range(301)]
    pings = list(sim_pings(scene, vehicle_poses(len(angles), heading=-10.0), angles))
    log_dir = tmp_path / "logs"
    logger_cmd = auvplume_command("log", "--path", log_dir, "--file", "SIM", "--no-timestamp", "--wildcard")
    with MoosDB() as db, Watcher(db.port, subscribe=["LOGGER_DIRECTORY"], name="iPing360Device") as sonar, \
            run_process(logger_cmd + ["--port", db.port], log_path=tmp_path / "logger.log"):
        sonar.wait_for("LOGGER_DIRECTORY", timeout=STARTUP)
        configure(sonar, 150, 250, SIM_SAMPLES, SIM_RANGE)
        # a ping every 20 ms, as a sonar pings: posted at once, two pings could share the log's
        # millisecond, and the replay's batches would then depend on the wall clock (ArrivalOrder)
        start = sonar.moos_time()
        for step, (pose, frame) in enumerate(pings):
            publish_ping(sonar, pose, frame, time=start + PING_PERIOD_S * step)
        sonar.notify("TEST_RECORDING_DONE", 1, time=start + PING_PERIOD_S * len(pings))
        wait_until_logged(log_dir / "SIM" / "SIM.alog", "TEST_RECORDING_DONE")
    return log_dir / "SIM" / "SIM.alog"


def wait_until_logged(alog: Path, marker: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not (alog.exists() and marker in alog.read_text(errors="replace")):
        assert time.monotonic() < deadline, f"the logger did not record {marker} in {alog}"
        time.sleep(0.1)


def replay_into_detector(tmp_path: Path, alog: Path, count: int) -> list[str]:
    """`auvplume replay` the log into a fresh MOOSDB with pPlumeDetector; its sweeps' lists."""
    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client, \
            start(tmp_path, db, save_images="false") as app:
        client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
        with run_process(auvplume_command("replay", alog, "--port", db.port, "--warp", "4"),
                         log_path=tmp_path / "replay.log") as player:
            assert player.wait(60) == 0, player.output()
        published = wait_for_scans(client, count)
        assert app.alive()
    return published


@pytest.mark.slow
def test_replayed_log_gives_the_offline_detections(tmp_path):
    alog = record_sim_run(tmp_path)
    expected = offline_from_alog(alog)
    assert len(expected) >= 2 and all(expected[1:]), expected
    assert replay_into_detector(tmp_path, alog, len(expected)) == expected


@pytest.mark.slow
def test_live_sonar_run_logged_and_replayed(tmp_path):
    """iPing360Device driving the simulator over UDP, all logged by `auvplume log`; the log
    replayed into pPlumeDetector gives the detections of `auvplume detect` over the same pings,
    and the plume where the scene has it (20 m north of the vehicle)."""
    logs = tmp_path / "logs"
    with Ping360Simulator(udp_port=0, firmware="3.3.1", speedup=10, seed=21, log=None) as sim:
        (tmp_path / "Ping360.ini").write_text(
            f"[parameters]\nport_type = udp\nsonar_ip = 127.0.0.1\nudp_port = {sim.udp_address[1]}\n"
            "prefix = SONAR\n")
        with MoosDB() as db, Watcher(db.port, name="uMission",
                                     subscribe=["LOGGER_DIRECTORY", "SONAR_STATE", "SONAR_PING_DATA"]) as w, \
                run_process(auvplume_command("log", "--path", logs, "--file", "LIVE", "--no-timestamp",
                                             "--wildcard", "--port", db.port), log_path=tmp_path / "logger.log"):
            sonar_mission = tmp_path / "sonar.moos"
            sonar_mission.write_text(f"ServerHost = localhost\nServerPort = {db.port}\nCommunity = auv\n"
                                     "ProcessConfig = iPing360Device\n{\n  AppTick = 20\n"
                                     "  config_file = Ping360.ini\n}\n")
            with run_process([sys.executable, "-m", "auvplume.apps.iPing360Device.app", sonar_mission],
                             log_path=tmp_path / "sonar.log"):
                w.wait_for("LOGGER_DIRECTORY", timeout=STARTUP)
                w.wait_for("SONAR_STATE", lambda m: text(m) == "DB Connected", timeout=STARTUP)
                for name, value in [("NAV_X", 0.0), ("NAV_Y", 0.0), ("NAV_HEADING", 0.0),
                                    ("SONAR_DEVICE_COMMS_ENABLE", 1)]:
                    w.notify(name, value)
                w.wait_for("SONAR_STATE", lambda m: text(m) == "Ready to Transmit", timeout=30)
                configure(w, 190, 210, 200, 25.0, transmit=False)
                w.notify("SONAR_NUM_STEPS", 2)
                mark = len(w.mail)
                w.notify("SONAR_TRANSMIT_ENABLE", 1)
                w.wait_for("SONAR_PING_DATA", lambda m: len(w.messages("SONAR_PING_DATA")) >= 45,
                           since=mark, timeout=60)
                w.notify("SONAR_TRANSMIT_ENABLE", 0)
                w.notify("TEST_RECORDING_DONE", 1)
                wait_until_logged(logs / "LIVE" / "LIVE.alog", "TEST_RECORDING_DONE")
    alog = logs / "LIVE" / "LIVE.alog"
    expected = offline_from_alog(alog)
    assert len(expected) >= 3, expected
    replayed = replay_into_detector(tmp_path, alog, len(expected))
    assert replayed == expected
    for listed in expected[1:]:
        x, y, _ = (float(v) for v in listed.split(":")[0].split(","))
        assert math.hypot(x, y - 20.0) < 0.5, expected

    # `auvplume detect` over the same pings (the vehicle stood still at the origin)
    frames = tmp_path / "pings.raw"
    frames.write_bytes(b"".join(transmitted_frames(alog)))
    out = tmp_path / "detect"
    with run_process(auvplume_command("detect", frames, "--nav", 0, 0, 0, "--origin", LAT0, LON0,
                                      "--no-images", "-q", "-o", out),
                     log_path=tmp_path / "detect.log") as detect:
        assert detect.wait(120) == 0, detect.output()
    rows = list(csv.DictReader((out / "cluster_centers.csv").open()))
    for scan, listed in enumerate(replayed, start=1):
        offline = sorted((r for r in rows if int(r["scan"]) == scan), key=lambda r: int(r["rank"]))
        ours = [tuple(map(float, c.split(","))) for c in listed.split(":")] if listed else []
        assert len(offline) == len(ours), (scan, listed, offline)
        for (x, y, r), row in zip(ours, offline):
            assert (x, y, r) == pytest.approx((float(row["x_m"]), float(row["y_m"]), float(row["radius_m"])),
                                              abs=0.006)


@pytest.mark.slow
def test_db_restart_keeps_the_configuration_and_the_detections_coming(tmp_path):
    scene = Scene(plumes=[PLUME], seed=9)
    scan = SectorScan(150, 250, 1)
    angles = [next(scan) for _ in range(201)]
    pings = list(sim_pings(scene, vehicle_poses(len(angles)), angles))
    db = MoosDB(log_path=tmp_path / "db.log").start()
    try:
        with start(tmp_path, db, save_images="false") as app:
            with Watcher(db.port, subscribe=OUTPUTS) as client:
                client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
                configure(client, 150, 250, SIM_SAMPLES, SIM_RANGE)
                client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "ACTIVE", timeout=30)
                for pose, frame in pings[:101]:
                    publish_ping(client, pose, frame)
                wait_for_scans(client, 1)
            db.kill()
            db.start()  # same port: the app reconnects and says where it is
            with Watcher(db.port, subscribe=OUTPUTS) as client:
                state = client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
                assert text(state) == "ACTIVE"
                for pose, frame in pings[101:]:
                    publish_ping(client, pose, frame)
                lists = wait_for_scans(client, 1)
                assert client.latest("PLUME_DETECTOR_NUM_SCANS").double == 2
                assert app.alive()
    finally:
        db.stop()
    x, y, _ = (float(v) for v in lists[-1].split(":")[0].split(","))
    assert math.hypot(x - PLUME.x, y - PLUME.y) < 0.5


@pytest.mark.slow
def test_interface_and_example_are_printed_from_the_tables(tmp_path):
    with run_process(APP + ["--interface"], log_path=tmp_path / "interface.log") as proc:
        assert proc.wait(30) == 0
        interface = proc.output()
    for var in PlumeDetector.SUBSCRIBES + PlumeDetector.PUBLISHES:
        assert var.name in interface
    with run_process(APP + ["--example"], log_path=tmp_path / "example.log") as proc:
        assert proc.wait(30) == 0
        example = proc.output()
    for param in PlumeDetector.PARAMETERS:
        assert f"  {param.name} =" in example


@pytest.mark.slow
def test_the_example_mission_runs(tmp_path, repo_dir):
    example = repo_dir / "apps" / "pPlumeDetector" / "example.moos"
    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client, \
            run_process(APP + [example, f"--moos_port={db.port}"], cwd=tmp_path,
                        log_path=tmp_path / "app.log") as app:
        state = client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
        assert text(state) == "DB_CONNECTED"
        assert client.wait_for("PLUME_DETECTOR_STATUS_STRING", timeout=30).payload == b"GOOD"
        assert app.alive()
    assert "config warning" not in (tmp_path / "app.log").read_text()


# --------------------------------------------------------------------------------------------
# numeric mail that cannot be used: refused, named, and the last good value kept (issue 14)

BAD_MAIL = [("SONAR_START_ANGLE_GRADS", math.nan), ("LONG_ORIGIN", "inf"),  # (the DB keeps a variable's first type)
            ("SONAR_STOP_ANGLE_GRADS", math.inf), ("SONAR_NUM_STEPS", math.nan),
            ("SONAR_NUMBER_OF_SAMPLES", -math.inf), ("NAV_X", math.nan), ("NAV_Y", math.inf),
            ("NAV_HEADING", math.nan), ("SONAR_RANGE", math.inf), ("SONAR_SPEED_OF_SOUND", 0.0),
            ("LAT_ORIGIN", math.nan), ("PLUME_DETECTOR_CSV_WRITE_CMD", "maybe")]


@pytest.fixture(scope="module")
def active_detector(tmp_path_factory):
    """One pPlumeDetector, ACTIVE on the simulated plume; the pings of two sweeps to feed it."""
    tmp = tmp_path_factory.mktemp("bad_mail")
    scan = SectorScan(150, 250, 1)
    angles = [next(scan) for _ in range(201)]
    pings = list(sim_pings(Scene(plumes=[PLUME], seed=7), vehicle_poses(len(angles)), angles))
    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client, \
            start(tmp, db, save_images="false") as app:
        client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
        configure(client, 150, 250, SIM_SAMPLES, SIM_RANGE)
        client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "ACTIVE", timeout=30)
        yield client, app, iter(pings)


@pytest.mark.parametrize("name,value", BAD_MAIL, ids=[f"{n}={v}" for n, v in BAD_MAIL])
@pytest.mark.slow
def test_unusable_mail_is_a_processing_error_naming_the_variable(active_detector, name, value):
    client, app, pings = active_detector
    mark = len(client.mail)
    client.notify(name, value)
    client.wait_for("PLUME_DETECTOR_STATUS_STRING", lambda m: text(m) == "PROCESSING_ERROR", since=mark, timeout=30)
    app.wait_for_output(f"run warning: {name} = ", timeout=10)
    mark = len(client.mail)
    publish_ping(client, *next(pings))  # the next good ping is processed as before: GOOD again
    client.wait_for("PLUME_DETECTOR_STATUS_STRING", lambda m: text(m) == "GOOD", since=mark, timeout=30)
    assert client.latest("PLUME_DETECTOR_STATE_STRING").payload == b"ACTIVE"


@pytest.mark.slow
def test_after_unusable_mail_the_last_good_values_still_find_the_plume(active_detector):
    client, app, pings = active_detector
    for pose, frame in pings:
        publish_ping(client, pose, frame)
    lists = wait_for_scans(client, 1)
    x, y, _ = (float(v) for v in lists[-1].split(":")[0].split(","))
    assert math.hypot(x - PLUME.x, y - PLUME.y) < 0.5, lists
    assert "Traceback" not in app.output()


# --------------------------------------------------------------------------------------------
# nav jumps and restarts (issue 21)

JUMP_STOPS = [(0.0, 0.0), (120.0, 60.0), (-60.0, 330.0)]   # jumps of 134 and 324 m


def jump_pings(scene: Scene, stops, changes, count: int, start_time: float):
    """``count`` (time, pose, frame) of a vehicle creeping north-north-east that is moved to the
    next of ``stops`` at the ping indices in ``changes``; one time for each ping and its nav."""
    scan = SectorScan(150, 250, 1)
    poses = vehicle_poses(count)
    out = []
    for i, (pose, angle) in enumerate(zip(poses, (next(scan) for _ in poses))):
        dx, dy = stops[sum(i >= c for c in changes)]
        moved = Pose(pose.x + dx, pose.y + dy, pose.heading, pose.depth)
        ((_, frame),) = sim_pings(scene, [moved], [angle])
        out.append((start_time + 0.01 * i, moved, frame))
    return out


def publish_at(client: Watcher, t: float, pose: Pose, frame: bytes) -> None:
    """A ping and the nav of that moment, all stamped with one MOOS time."""
    for name, value in (("NAV_X", pose.x), ("NAV_Y", pose.y), ("NAV_HEADING", pose.heading)):
        client.notify(name, value, time=t)
    client.notify("SONAR_PING_DATA", frame, time=t)


def published_clusters(client: Watcher) -> list[tuple[float, float]]:
    return [tuple(map(float, c.split(",")[:2])) for m in client.messages("PLUME_DETECTOR_CLUSTER_CENTERS_LIST")
            for c in text(m).split(":") if c]


def appcast(client: Watcher, wanted: str) -> str:
    client.register("APPCAST")
    client.notify("APPCAST_REQ", "node=all,app=all,duration=3.0,key=test,thresh=any")
    return text(client.wait_for("APPCAST", lambda m: wanted in text(m), since=len(client.mail), timeout=30))


@pytest.mark.slow
def test_nav_jumps_between_and_within_sweeps_never_place_a_cluster_at_the_old_position(tmp_path):
    plumes = [Plume(PLUME.x + dx, PLUME.y + dy, PLUME.radius, PLUME.density) for dx, dy in JUMP_STOPS]
    scene = Scene(plumes=plumes, seed=11)
    # sweeps are pings 0-100, 101-200, 201-300 ...: the first jump is in the middle of the third
    # sweep (which is dropped, and said so), the second between the sixth and the seventh
    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client, start(tmp_path, db, save_images="false") as app:
        client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
        configure(client, 150, 250, SIM_SAMPLES, SIM_RANGE)
        client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "ACTIVE", timeout=30)
        for t, pose, frame in jump_pings(scene, JUMP_STOPS, [250, 601], 701, client.moos_time()):
            publish_at(client, t, pose, frame)
        wait_for_scans(client, 6, timeout=90)   # 7 sweeps end, one straddles a jump
        report = appcast(client, "Sweeps cut at a nav jump: 1")
        assert "straddled a nav jump of 120.0 m" in report and "dropped" in report
        assert app.alive()
    clusters = published_clusters(client)
    nearest = [min(range(3), key=lambda k: math.dist(c, (plumes[k].x, plumes[k].y))) for c in clusters]
    errors = [math.dist(c, (plumes[k].x, plumes[k].y)) for c, k in zip(clusters, nearest)]
    assert max(errors) < 0.5, (clusters, report)
    assert set(nearest) == {0, 1, 2}   # each stop's plume found at its own place
    assert "Traceback" not in (tmp_path / "app.log").read_text()


@pytest.mark.slow
def test_a_restarted_detector_ignores_the_stale_ping_and_nav_the_db_hands_it(tmp_path):
    plumes = [Plume(PLUME.x + dx, PLUME.y + dy, PLUME.radius, PLUME.density) for dx, dy in JUMP_STOPS[:2]]
    scene = Scene(plumes=plumes, seed=12)
    with MoosDB() as db, Watcher(db.port, subscribe=OUTPUTS) as client:
        launched = client.moos_time()
        with start(tmp_path, db, save_images="false") as first:
            client.wait_for("PLUME_DETECTOR_STATE_STRING", timeout=STARTUP)
            configure(client, 150, 250, SIM_SAMPLES, SIM_RANGE)
            client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "ACTIVE", timeout=30)
            while client.moos_time() < launched + 2.5:   # stamps after the first start, all past
                time.sleep(0.1)
            before = jump_pings(scene, JUMP_STOPS[:1], [], 201, client.moos_time() - 2.05)
            for t, pose, frame in before:
                publish_at(client, t, pose, frame)
            wait_for_scans(client, 2)
            first.stop(grace=20)
        heard = len(client.messages("PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS"))
        # the vehicle goes on 134 m away while the detector restarts; the DB still holds the
        # last ping and nav of the old place (and the sonar settings, which stay good)
        with start(tmp_path, db, save_images="false") as second:
            client.wait_for("PLUME_DETECTOR_STATE_STRING", lambda m: text(m) == "ACTIVE",
                            since=len(client.mail), timeout=STARTUP)
            after = jump_pings(scene, JUMP_STOPS[1:], [], 301, client.moos_time() + 1.0)
            for t, pose, frame in after:
                publish_at(client, t, pose, frame)
            wait_for_scans(client, heard + 2)
            # the three nav values at least (the ping too, unless it came before the settings)
            report = appcast(client, "Scans: 3")
            assert int(report.split("before start-up, ignored: ")[1].split("!@")[0]) >= 3, report
            assert second.alive()
    clusters = published_clusters(client)
    errors = [min(math.dist(c, (p.x, p.y)) for p in plumes) for c in clusters]
    assert max(errors) < 0.5, (clusters, report)
    assert any(math.dist(c, (plumes[1].x, plumes[1].y)) < 0.5 for c in clusters)
    assert "Cut at a nav jump: 0" in report.replace("Sweeps cut", "Cut")
