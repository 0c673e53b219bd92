"""Range-gating, segmentation, grid conversion, the mount, georeferencing and the Detector."""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
import pytest
from pyproj import Geod

from auvplume.detection import (
    Cluster,
    Detector,
    DetectorConfig,
    NavState,
    PolarGrid,
    SonarMount,
    Sweep,
    SweepResult,
    ping_range_m,
    range_gate,
    segment,
)
from auvplume.detection.geometry import body_to_local, image_to_instrument, warp_polar
from auvplume.geodesy import LocalGrid


@dataclass
class FakePing:  # the attributes the detector reads from auvplume.ping360.messages.Ping
    angle: int
    data: np.ndarray
    sample_period: int | None = 222


N = 1200
SAMPLE_PERIOD_5M = 222  # 4.995 m at 1500 m/s with 1200 samples


def beam(angle, targets=(), n=N, level=200):
    """A beam with echoes: targets = [(first_angle, last_angle, first_sample, last_sample)]."""
    data = np.zeros(n, np.uint8)
    for a0, a1, s0, s1 in targets:
        if a0 <= angle <= a1:
            data[s0:s1] = level
    return data


def sweep_pings(angles, targets, sample_period=SAMPLE_PERIOD_5M):
    return [FakePing(a, beam(a, targets), sample_period) for a in angles]


def config(**overrides):
    base = dict(block_width_m=0.25, noise_range_m=0.3, instrument_offset_x_m=0.0,
                instrument_offset_y_m=0.0)
    return DetectorConfig(**(base | overrides))


def run(detector, pings, nav=NavState(0.0, 0.0, 0.0)):
    navs = nav if callable(nav) else (lambda ping: nav)
    return [r for p in pings if (r := detector.feed(p, navs(p))) is not None]


# -- per-ping steps --------------------------------------------------------------------------

@pytest.mark.parametrize("sample_period, expected", [(88, 1.98), (90, 2.025), (222, 4.995),
                                                     (444, 9.99)])
def test_ping_range_from_sample_period(sample_period, expected):
    assert ping_range_m(sample_period, 1200, 1500.0) == pytest.approx(expected)


def test_range_gate_zeroes_the_noise_range():
    data = np.arange(1, 1201) % 256
    gated = range_gate(data.astype(np.uint8), noise_range_m=2.0, range_m=20.0)
    assert not gated[:120].any() and np.array_equal(gated[120:], data[120:].astype(np.uint8))
    assert range_gate(np.full(10, 9, np.uint8), 0.0, 5.0).tolist() == [9] * 10
    assert not range_gate(np.full(10, 9, np.uint8), 50.0, 5.0).any()


def test_segmentation_is_strictly_greater():
    data = np.array([0, 76, 77, 127, 128, 255], np.uint8)
    assert segment(data, 30.0).tolist() == [0, 0, 1, 1, 1, 1]  # 76.5
    assert segment(data, 50.0).tolist() == [0, 0, 0, 0, 1, 1]  # 127.5
    assert segment(data, 100.0).tolist() == [0] * 6
    assert segment(np.array([51], np.uint8), 20.0).tolist() == [0]  # 51 is not > 51


# -- grid conversion -------------------------------------------------------------------------

@pytest.mark.parametrize("samples, width", [(1200, 400), (600, 401), (200, 64), (1200, 2000)])
def test_cached_grid_equals_warp_polar(samples, width):
    rng = np.random.default_rng(samples + width)
    for polar in (rng.integers(0, 256, (400, samples)).astype(np.uint8),
                  (rng.random((400, samples)) < 0.3).astype(np.uint8)):
        np.testing.assert_array_equal(PolarGrid.get(samples, width).convert(polar),
                                      warp_polar(polar, width))


def echo_pixel(mount, device_angle, sample=600, width=400):
    """Where a one-beam echo lands on the grid: (row, col) of its centroid."""
    detector = Detector(config(mount=mount, segmentation_threshold_percent=10))
    detector.set_sector(None, None)
    sweep_angles = [(device_angle + d) % 400 for d in range(-3, 4)]
    for a in sweep_angles:
        detector.add_ping(FakePing(a, beam(a, [(device_angle, device_angle, sample - 20, sample + 20)]
                                           if a == device_angle else [])), NavState(0, 0, 0))
    sweep = detector.flush()
    result = detector.process(sweep)
    rows, cols = np.nonzero(result.grid)
    return rows.mean() - (width - 1) / 2, cols.mean() - (width - 1) / 2


@pytest.mark.parametrize("mount, bow, starboard, aft, port", [
    (SonarMount(), 200, 300, 0, 100),  # the thesis: device 0 points aft
    (SonarMount(bow_angle_grads=0), 0, 100, 200, 300),  # CentraleNantes / iPing360Device
    (SonarMount(bow_angle_grads=100), 100, 200, 300, 0),
    (SonarMount(bow_angle_grads=0, clockwise=False), 0, 300, 200, 100),
])
def test_mount_puts_the_bow_up_and_starboard_right(mount, bow, starboard, aft, port):
    up_row, _ = echo_pixel(mount, bow)
    _, right_col = echo_pixel(mount, starboard)
    down_row, _ = echo_pixel(mount, aft)
    _, left_col = echo_pixel(mount, port)
    assert up_row < -90 and right_col > 90 and down_row > 90 and left_col < -90


def test_mount_conversions():
    mount = SonarMount(bow_angle_grads=350.4)
    assert mount.bow == 350
    assert mount.bearing_grads(0) == 50 and mount.device_angle(50) == 0
    reverse = SonarMount(bow_angle_grads=10, clockwise=False)
    assert reverse.bearing_grads(0) == 10 and reverse.device_angle(390) == 20
    with pytest.raises(ValueError):
        SonarMount(bow_angle_grads=float("nan"))


# -- georeferencing --------------------------------------------------------------------------

def test_frames_by_hand():
    assert image_to_instrument(199.5, 199.5, 400, 5.0) == (0.0, 0.0)
    forward, starboard = image_to_instrument(99.5, 249.5, 400, 5.0)  # 100 px up, 50 px right
    assert forward == pytest.approx(2.5) and starboard == pytest.approx(1.25)
    for heading, expected in [(0, (1.0, 10.0)), (90, (10.0, -1.0)), (180, (-1.0, -10.0)),
                              (270, (-10.0, 1.0)), (45, (11 / math.sqrt(2), 9 / math.sqrt(2)))]:
        east, north = body_to_local(10.0, 1.0, NavState(0.0, 0.0, heading))
        assert (east, north) == pytest.approx(expected)


ORIGIN = (47.5, -52.7)


@pytest.mark.parametrize("heading", [0.0, 90.0, 180.0, 270.0])
def test_georeferencing_at_the_four_headings_with_offsets(heading):
    # An echo 2.5 m out, dead ahead of the sonar (device 200 with the default mount); the sonar
    # sits 3 m forward of and 1 m to starboard of the navigation reference.
    offsets = dict(instrument_offset_x_m=3.0, instrument_offset_y_m=1.0)
    detector = Detector(config(**offsets), origin=ORIGIN)
    detector.set_sector(150, 250)
    nav = NavState(100.0, -40.0, heading)
    results = run(detector, sweep_pings(range(150, 251), [(197, 203, 580, 620)]), nav)
    assert len(results) == 1 and results[0].complete
    (found,) = results[0].clusters
    assert isinstance(found, Cluster)
    assert found.sonar_range_m == pytest.approx(2.5, abs=0.05)
    assert found.device_angle in range(198, 203)
    ahead, right = 2.5 + 3.0, 1.0  # body frame
    h = math.radians(heading)
    expected = (100.0 + ahead * math.sin(h) + right * math.cos(h),
                -40.0 + ahead * math.cos(h) - right * math.sin(h))
    assert (found.x_m, found.y_m) == pytest.approx(expected, abs=0.05)
    # lat/lon through the mission's local grid, latitude first (pyproj wants lon, lat); checked
    # independently with a geodesic from the origin: its azimuth and length match x east, y north.
    assert (found.lat, found.lon) == pytest.approx(LocalGrid(*ORIGIN).to_latlon(found.x_m, found.y_m))
    azimuth, _, distance = Geod(ellps="WGS84").inv(ORIGIN[1], ORIGIN[0], found.lon, found.lat)
    assert distance == pytest.approx(math.hypot(found.x_m, found.y_m), rel=1e-3)
    assert azimuth == pytest.approx(math.degrees(math.atan2(found.x_m, found.y_m)), abs=0.05)
    nav_lat, nav_lon = LocalGrid(*ORIGIN).to_latlon(nav.x, nav.y)
    direction = {0.0: (1, 0), 90.0: (0, 1), 180.0: (-1, 0), 270.0: (0, -1)}[heading]
    assert np.sign(round((found.lat - nav_lat) * 1e6)) == direction[0] or direction[0] == 0
    assert np.sign(round((found.lon - nav_lon) * 1e6)) == direction[1] or direction[1] == 0
    # Without an origin there is no lat/lon, the local position is the same.
    plain = Detector(config(**offsets))
    plain.set_sector(150, 250)
    (same,) = run(plain, sweep_pings(range(150, 251), [(197, 203, 580, 620)]), nav)[0].clusters
    assert same.lat is None and same.lon is None and same.x_m == found.x_m


def test_each_cluster_uses_the_nav_of_the_beam_that_scanned_it():
    detector = Detector(config())
    detector.set_sector(150, 250)
    # The vehicle creeps east during the sweep: x = angle / 10 metres.
    targets = [(160, 166, 580, 620), (230, 236, 580, 620)]
    results = run(detector, sweep_pings(range(150, 251), targets),
                  lambda p: NavState(p.angle / 10.0, 0.0, 0.0))
    found = sorted(results[0].clusters, key=lambda c: c.device_angle)
    assert [c.device_angle for c in found] == [163, 233]
    for c in found:
        forward, starboard = image_to_instrument(c.row, c.col, 400, results[0].range_m)
        assert c.x_m == pytest.approx(c.device_angle / 10.0 + starboard)
        assert c.y_m == pytest.approx(forward)


# -- the detector ----------------------------------------------------------------------------

def test_sweeps_clusters_sorted_largest_first_and_images():
    detector = Detector(config())
    detector.set_sector(150, 250)
    targets = [(170, 180, 400, 520), (220, 223, 700, 740)]
    results = run(detector, sweep_pings(list(range(150, 251)) + list(range(249, 149, -1)), targets))
    assert [r.scan_index for r in results] == [1, 2] and all(r.complete for r in results)
    for result in results:
        assert isinstance(result, SweepResult)
        assert [round(c.radius_px, 6) for c in result.clusters] == sorted(
            (round(c.radius_px, 6) for c in result.clusters), reverse=True)
        assert len(result.clusters) == 2
        assert result.clusters[0].device_angle in range(170, 181)
        assert result.grid.shape == result.intensity_grid.shape == (400, 400)
        assert result.cluster_result.clusters.shape == (400, 400)
        assert result.block_width_px == 11
        assert 0 < result.clustering_secs <= result.total_secs
        assert result.intensity_grid.max() == 200  # gated intensities, not 0/1
        assert set(np.unique(result.grid)) <= {0, 1}
        assert result.clusters[0].radius_m == pytest.approx(
            result.clusters[0].radius_px * 2 * result.range_m / 400)
    np.testing.assert_array_equal(results[0].grid, results[1].grid)  # same scene both ways


def test_the_noise_range_is_gated_and_dbscan_can_be_chosen():
    ringdown = [(0, 399, 0, 100)]  # 0.42 m of saturated samples on every beam
    for noise, expect in [(0.5, 0), (0.0, 1)]:
        detector = Detector(config(noise_range_m=noise, reject_extended=False))
        detector.set_sector(150, 250)
        (result,) = run(detector, sweep_pings(range(150, 251), ringdown))
        assert len(result.clusters) == expect
    # past the noise range, the ring-down band is an extended return: rejected by default
    detector = Detector(config(noise_range_m=0.0))
    detector.set_sector(150, 250)
    (result,) = run(detector, sweep_pings(range(150, 251), ringdown))
    assert result.clusters == [] and [why for _, why in result.rejected] == ["sector"]
    db = Detector(config(clustering_method="dbscan"))
    db.set_sector(150, 250)
    (result,) = run(db, sweep_pings(range(150, 251), [(190, 200, 560, 640)]))
    assert len(result.clusters) == 1 and result.cluster_result.num_clusters == 1


@pytest.mark.parametrize("steps", [3, 10])
def test_num_steps_gaps_are_filled_from_the_nearest_beam(steps):
    targets = [(185, 215, 560, 640)]
    fine = Detector(config())
    fine.set_sector(150, 250)
    (reference,) = run(fine, sweep_pings(range(150, 251), targets))
    coarse = Detector(config())
    coarse.set_sector(150, 250, num_steps=steps)
    (result,) = run(coarse, sweep_pings(list(range(150, 251, steps)) + [250], targets))
    # No radial gaps: the cluster is one piece, where the fine sweep put it.
    assert len(result.clusters) == 1
    assert result.clusters[0].sonar_range_m == pytest.approx(reference.clusters[0].sonar_range_m, abs=0.05)
    assert abs(result.clusters[0].device_angle - reference.clusters[0].device_angle) <= steps


def test_a_sweep_is_a_snapshot_and_processing_is_thread_safe():
    detector = Detector(config())
    detector.set_sector(150, 250)
    nav = NavState(0.0, 0.0, 0.0)
    sweeps = []
    scenes = [[(170 + 5 * i, 180 + 5 * i, 400 + 40 * i, 500 + 40 * i)] for i in range(6)]
    angles = list(range(150, 251)), list(range(249, 149, -1))
    for i, targets in enumerate(scenes):
        for p in sweep_pings(angles[i % 2], targets):
            if (s := detector.add_ping(p, nav)) is not None:
                sweeps.append(s)
    assert [s.scan_index for s in sweeps] == [1, 2, 3, 4, 5, 6]
    assert all(isinstance(s, Sweep) and s.complete for s in sweeps)
    first = sweeps[0]
    assert first.segmented.shape == first.intensities.shape == (400, N)
    assert first.present.sum() == 101 and first.angles[0] == 150 and first.angles[-1] == 250
    assert first.nav_at(200) == nav and np.isnan(first.nav[0]).all()
    sequential = [detector.process(s) for s in sweeps]
    parallel = [None] * len(sweeps)

    def work(i):
        parallel[i] = detector.process(sweeps[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(sweeps))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(sequential, parallel):
        np.testing.assert_array_equal(a.grid, b.grid)
        np.testing.assert_array_equal(a.cluster_result.clusters, b.cluster_result.clusters)
        assert [(c.x_m, c.y_m) for c in a.clusters] == [(c.x_m, c.y_m) for c in b.clusters]
    # Each sweep kept its own scene although the detector has moved on.
    ranges = [r.clusters[0].sonar_range_m for r in sequential]
    assert ranges == sorted(ranges)


def test_bad_and_empty_pings_lose_nothing():
    targets = [(190, 200, 560, 640)]
    clean = Detector(config())
    clean.set_sector(150, 250)
    (expected,) = run(clean, sweep_pings(range(150, 251), targets))
    detector = Detector(config())
    detector.set_sector(150, 250)
    results = []
    for p in sweep_pings(range(150, 251), targets):
        if p.angle == 195:
            for bad in (FakePing(400, p.data), FakePing(-1, p.data), FakePing(195.5, p.data)):
                with pytest.raises(ValueError, match="angle"):
                    detector.add_ping(bad, NavState(0, 0, 0))
            assert detector.add_ping(FakePing(195, np.zeros(0, np.uint8)), NavState(0, 0, 0)) is None
            for bad in (np.full((2, 600), 9, np.uint8), np.full(N, 300), np.full(N, 0.5)):
                with pytest.raises(ValueError, match="ping data"):
                    detector.add_ping(FakePing(195, bad), NavState(0, 0, 0))
        results += run(detector, [p])
    assert detector.ignored_pings == 1
    (result,) = results
    np.testing.assert_array_equal(result.grid, expected.grid)
    assert result.clusters == expected.clusters


def test_bytes_or_list_data_and_unknown_sample_period_use_the_configured_range():
    detector = Detector(config(range_m=10.0))
    detector.set_sector(150, 250)
    pings = [FakePing(a, bytes(beam(a, [(190, 200, 560, 640)])), None) for a in range(150, 200)]
    pings += [FakePing(a, beam(a, [(190, 200, 560, 640)]).tolist(), 0) for a in range(200, 251)]
    (result,) = run(detector, pings)
    assert result.range_m == 10.0
    assert result.clusters[0].sonar_range_m == pytest.approx(5.0, abs=0.1)


def test_a_settings_change_mid_sweep_makes_that_sweep_incomplete():
    detector = Detector(config())
    detector.set_sector(150, 250)
    pings = sweep_pings(range(150, 200), []) + sweep_pings(range(200, 251), [], sample_period=444)
    pings += sweep_pings(range(249, 149, -1), [], sample_period=444)
    results = run(detector, pings)
    assert [(r.complete, r.range_m) for r in results] == [(False, pytest.approx(9.99)),
                                                          (True, pytest.approx(9.99))]


def test_flush_returns_the_partial_sweep():
    detector = Detector(config())
    detector.set_sector(150, 250)
    for p in sweep_pings(range(150, 200), [(190, 199, 560, 640)]):
        assert detector.add_ping(p, NavState(0, 0, 0)) is None
    sweep = detector.flush()
    assert sweep is not None and not sweep.complete and len(sweep.angles) == 50
    assert len(detector.process(sweep).clusters) == 1
    assert detector.flush() is None


def test_turning_beam_starts_the_next_sweep_without_limits():
    detector = Detector(config())
    detector.set_sector(None, None)
    angles = list(range(180, 251)) + list(range(249, 149, -1)) + list(range(151, 200))
    sweeps = [s for p in sweep_pings(angles, []) if (s := detector.add_ping(p, NavState(0, 0, 0)))]
    assert [(s.angles[0], s.angles[-1], s.complete) for s in sweeps] == [(180, 249, False),
                                                                          (249, 151, True)]


@pytest.mark.parametrize("bad", [dict(segmentation_threshold_percent=101), dict(block_width_m=0),
                                 dict(min_fill_percent=-1), dict(noise_range_m=-1),
                                 dict(image_width_px=4), dict(image_width_px=400.0),
                                 dict(range_m=0), dict(speed_of_sound=float("nan")),
                                 dict(clustering_method="kmeans"), dict(mount=200),
                                 dict(instrument_offset_x_m=float("inf")), dict(reject_extended=1)])
def test_config_validation(bad):
    with pytest.raises(ValueError, match="DetectorConfig." + next(iter(bad))):
        DetectorConfig(**bad)


def test_thesis_defaults():
    c = DetectorConfig()
    assert (c.segmentation_threshold_percent, c.block_width_m, c.min_fill_percent, c.noise_range_m,
            c.image_width_px, c.instrument_offset_x_m, c.range_m, c.clustering_method) == (
        30.0, 1.0, 30.0, 2.0, 400, 3.0, 15.0, "block")
    assert c.mount == SonarMount(200.0, True)


def test_extended_returns_are_rejected_and_a_plume_beside_them_is_kept():
    """A ring across the sector (the seabed, cut in three by speckle), a line across the beams
    (a wall) and a blob (a plume): only the blob is a cluster; without the stage all are."""
    ring = [(150, 168, 900, 960), (176, 219, 900, 960), (227, 250, 900, 960)]  # 3.75-4 m
    wall = [(a, a, 300 + 12 * (a - 150), 330 + 12 * (a - 150)) for a in range(150, 186)]
    plume = [(195, 205, 500, 620)]         # 2.1-2.6 m, 10 grads
    pings = [FakePing(a, beam(a, ring + plume + wall)) for a in range(150, 251)]
    kept = Detector(config())
    kept.set_sector(150, 250)
    (result,) = run(kept, pings)
    assert len(result.clusters) == 1
    assert abs(result.clusters[0].sonar_range_m - 2.35) < 0.1
    assert abs(result.clusters[0].device_angle - 200) <= 1
    reasons = {round(c.sonar_range_m): why for c, why in result.rejected}
    assert len(result.rejected) == 4 and set(reasons.values()) <= {"continues", "thin"}
    thesis = Detector(config(reject_extended=False))
    thesis.set_sector(150, 250)
    (result,) = run(thesis, pings)
    assert len(result.clusters) == 5 and result.rejected == []


def test_a_piece_of_a_broken_wall_is_kept_but_says_the_wall_is_beside_it():
    """Speckle leaves one piece of a faint wall whole; the rest, every other sample, is too thin
    to cluster: the piece is kept (the beams beside it are not as dense as it is) with its beside
    ratio near 0.5, while a plume in open water has nothing beside it."""
    pings = []
    for a in range(150, 251):
        data = np.zeros(N, np.uint8)
        if 197 <= a <= 203:
            data[600:640] = 200               # the piece, 2.5 m out
        elif a <= 192 or a >= 208:
            data[600:640:2] = 200             # the rest of the wall, broken up
        if 160 <= a <= 166:
            data[150:230] = 200               # a plume 0.6-1 m out
        pings.append(FakePing(a, data))
    detector = Detector(config())
    detector.set_sector(150, 250)
    (result,) = run(detector, pings)
    by_angle = {c.device_angle: c for c in result.clusters}
    assert set(by_angle) == {163, 200}
    assert 0.3 <= by_angle[200].beside_ratio < 0.7     # kept, below the "continues" share
    assert by_angle[163].beside_ratio < 0.1
    assert all(why == "continues" for _, why in result.rejected)


def test_the_echo_spread_tells_an_even_column_from_a_spotty_school():
    """A bubble column fills the beam and echoes evenly; a school is a few strong point targets
    among weak ones, every sample above the threshold in both."""
    pings = []
    for a in range(150, 251):
        data = np.zeros(N, np.uint8)
        if 160 <= a <= 170:
            data[400:520] = 200                       # even: 1.7-2.2 m out
        if 220 <= a <= 230:
            data[700:820] = np.where(np.arange(120) % 8 < 2, 250, 90)   # spotty: 2.9-3.4 m
        pings.append(FakePing(a, data))
    detector = Detector(config())
    detector.set_sector(150, 250)
    (result,) = run(detector, pings)
    spread = {round(c.sonar_range_m): c.echo_spread for c in result.clusters}
    assert set(spread) == {2, 3}
    assert spread[2] < 0.15 < 0.3 < spread[3]
