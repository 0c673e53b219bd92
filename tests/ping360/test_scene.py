"""The acoustic scene: geometry contract, vertical beam, seabed, artefacts, files, tracks."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from auvplume.ping360.scene import (Mount, Plume, Pose, Scene, SceneError, Track, default_scene,
                                    load_scene, scene_from_dict)

C = 1500.0
N = 1200


def sample_period_for(range_m: float, n: int = N) -> int:
    return round(2 * range_m / (n * C * 25e-9))


SP30 = sample_period_for(30.0)  # 30 m range
RANGE30 = C * SP30 * 25e-9 * N / 2


def quiet(**kw) -> Scene:
    """A scene with only what the test puts in it (no speckle, boundaries or artefacts)."""
    base = dict(background=0.0, seabed_strength=0.0, surface_strength=0.0, speckle=0.0,
                noise_line_probability=0.0, ringdown_fraction=0.0, ringdown_min_m=0.0, seed=0)
    base.update(kw)
    return Scene(**base)


def ranges(n: int = N, range_m: float = RANGE30) -> np.ndarray:
    return np.arange(n) * range_m / n


# Hand-worked geometry (sonar 3 m forward of the vehicle, device angle 200 = bow, clockwise):
# (heading, plume x, plume y, expected device angle); the plume is 17 m from the sonar each time.
CASES = [
    (0.0, 0.0, 20.0, 200),     # north-bound, plume dead ahead
    (0.0, 17.0, 3.0, 300),     # ... to starboard (east)
    (0.0, -17.0, 3.0, 100),    # ... to port (west)
    (90.0, 20.0, 0.0, 200),    # east-bound, ahead
    (90.0, 3.0, -17.0, 300),   # ... starboard is south
    (180.0, 0.0, -20.0, 200),  # south-bound, ahead
    (180.0, -17.0, -3.0, 300),  # ... starboard is west
    (180.0, 17.0, -3.0, 100),  # ... port is east
    (0.0, 0.0, -14.0, 0),      # astern: device angle 0
]


@pytest.mark.parametrize("heading,px,py,angle", CASES)
def test_plume_appears_at_the_geometric_device_angle_and_range(heading, px, py, angle):
    scene = quiet(plumes=[Plume(px, py, radius=1.0, density=0.8)])
    pose = Pose(0.0, 0.0, heading, 20.0)
    strength = {a: scene.echo_level(pose, a, N, SP30).max() for a in range(0, 400, 2)}
    assert max(strength, key=strength.get) % 400 == angle
    level = scene.echo_level(pose, angle, N, SP30)
    assert level.max() == pytest.approx(0.8, abs=0.02)
    bright = ranges()[level > 0.4]
    assert bright.min() == pytest.approx(16.0, abs=0.2)
    assert bright.max() == pytest.approx(18.0, abs=0.2)
    # well off the plume the beam is empty
    assert scene.echo_level(pose, (angle + 40) % 400, N, SP30).max() < 1e-3


@pytest.mark.parametrize("heading,px,py,angle", CASES[:8])
def test_noisy_beam_shows_the_plume_above_the_detection_threshold(heading, px, py, angle):
    scene = Scene(plumes=[Plume(px, py, radius=1.5, density=0.8)], seed=7)
    pose = Pose(0.0, 0.0, heading, 20.0)
    beam = scene.beam(pose, angle, N, SP30)
    r = ranges()
    inside = beam[(r > 16.0) & (r < 18.0)]
    outside = beam[(r > 5.0) & (r < 12.0)]
    threshold = 0.3 * 255
    assert (inside > threshold).mean() > 0.7
    assert (outside > threshold).mean() < 0.05


def test_mount_options_move_the_plume():
    plume = Plume(17.0, 0.0, radius=1.0)  # east of the origin
    pose = Pose(0.0, 0.0, 0.0, 20.0)
    ccw = quiet(plumes=[plume], mount=Mount(clockwise=False, offset_forward_m=0.0))
    assert ccw.echo_level(pose, 100, N, SP30).max() > 0.7   # starboard is 100 when counter-clockwise
    assert ccw.echo_level(pose, 300, N, SP30).max() < 1e-3
    aft = quiet(plumes=[plume], mount=Mount(bow_angle_grads=0.0, offset_forward_m=0.0))
    assert aft.echo_level(pose, 100, N, SP30).max() > 0.7   # thesis mount: 0 at the bow
    level = aft.echo_level(pose, 100, N, SP30)
    assert ranges()[np.argmax(level > 0.4)] == pytest.approx(16.0, abs=0.2)


def test_mount_bearing_and_device_angle_are_inverse():
    mount = Mount(bow_angle_grads=150.0, clockwise=False)
    for heading in (0.0, 37.0, 271.0):
        for angle in (0, 99, 150, 399):
            bearing = mount.bearing_deg(heading, angle)
            assert mount.device_angle_toward(heading, bearing) == pytest.approx(angle, abs=1e-9)


def test_vertical_extent_against_the_25_degree_beam():
    # plume from 20 m down to the seabed at 25 m; vehicle at 10 m depth: the lower beam edge
    # (12.5 deg) reaches 20 m depth only beyond 10 / tan(12.5 deg) = 45 m.
    deep = Plume(0.0, 30.0, radius=2.0, density=0.8, top_depth=20.0)
    far = Plume(0.0, 53.0, radius=2.0, density=0.8, top_depth=20.0)
    sp60 = sample_period_for(60.0)
    shallow = Pose(0.0, 0.0, 0.0, 10.0)
    assert quiet(plumes=[deep]).echo_level(shallow, 200, N, sp60).max() < 1e-3
    seen_far = quiet(plumes=[far]).echo_level(shallow, 200, N, sp60).max()
    assert 0.0 < seen_far < 0.2  # fills only a sliver of the beam out there
    # vehicle inside the plume's 5 m depth band: a near plume fills the beam, a farther one
    # only 5 m of the beam's 2 r tan(12.5 deg)
    inside = Pose(0.0, 0.0, 0.0, 22.5)
    near = Plume(0.0, 11.0, radius=2.0, density=0.8, top_depth=20.0)
    assert quiet(plumes=[near]).echo_level(inside, 200, N, sp60).max() == pytest.approx(0.8, abs=0.01)
    r_near_edge = 27.0 - 2.0
    expected = 0.8 * 5.0 / (2 * r_near_edge * math.tan(math.radians(12.5)))
    assert quiet(plumes=[deep]).echo_level(inside, 200, N, sp60).max() == pytest.approx(expected, abs=0.02)
    # a plume that ends 2 m above the vehicle, where the beam is 8 m high (r = 4 / tan 12.5):
    # it fills (4 - 2) / 8 of the beam
    r = 4.0 / math.tan(math.radians(12.5))
    above = Plume(0.0, 3.0 + r, radius=0.3, density=1.0, top_depth=0.0, bottom_depth=18.0)
    level = quiet(plumes=[above]).echo_level(Pose(0, 0, 0, 20.0), 200, N, SP30)
    assert level.max() == pytest.approx(0.25, abs=0.01)


def test_seabed_ring_follows_the_altitude():
    scene = quiet(seabed_strength=0.5, water_depth=30.0)
    sp = sample_period_for(50.0)
    r = ranges(N, C * sp * 25e-9 * N / 2)
    peaks = {}
    for depth in (20.0, 25.0):   # altitude 10 m and 5 m
        level = scene.echo_level(Pose(0, 0, 0, depth), 200, N, sp)
        altitude = 30.0 - depth
        assert level[r < altitude].max() == 0.0          # nothing before the seabed is reached
        assert level.max() == pytest.approx(0.5, abs=0.01)
        peaks[depth] = r[np.argmax(level)]
        # the ring peaks near where the -3 dB beam edge (12.5 deg) meets the seabed
        assert altitude / math.sin(math.radians(16)) < peaks[depth] < altitude / math.sin(math.radians(8))
        other = scene.echo_level(Pose(5, 5, 123, depth), 37, N, sp)
        np.testing.assert_allclose(other, level)          # the same ring at every angle
    assert peaks[25.0] < peaks[20.0]


def test_surface_ring_when_shallow():
    scene = quiet(surface_strength=0.4)
    level = scene.echo_level(Pose(0, 0, 0, 2.0), 200, N, SP30)
    r = ranges()
    assert level[r < 2.0].max() == 0.0
    assert level.max() == pytest.approx(0.4, abs=0.01)
    assert quiet(surface_strength=0.4).echo_level(Pose(0, 0, 0, 20.0), 200, N, SP30).max() < 0.01


def test_ringdown_saturates_the_near_field():
    scene = Scene(seed=1)
    for range_m in (2.0, 10.0, 50.0):
        sp = sample_period_for(range_m)
        beam = scene.beam(Pose(), 100, N, sp)
        r = ranges(N, C * sp * 25e-9 * N / 2)
        ring = scene.ringdown_m(r[-1])
        assert beam[r < ring].min() == 255
        assert beam[(r > 3 * ring) & (r < 4 * ring)].mean() < 100
    assert scene.ringdown_m(2.0) == pytest.approx(0.1)
    assert scene.ringdown_m(50.0) == pytest.approx(1.75)


def test_seeded_speckle_is_reproducible_and_rayleigh_like():
    plume = [Plume(0.0, 20.0, radius=3.0, density=0.3)]
    a = Scene(plumes=plume, seed=5, noise_line_probability=0.0)
    b = Scene(plumes=plume, seed=5, noise_line_probability=0.0)
    c = Scene(plumes=plume, seed=6, noise_line_probability=0.0)
    pose = Pose(0, 0, 0, 20.0)
    beams_a = [a.beam(pose, 200, N, SP30) for _ in range(50)]
    beams_b = [b.beam(pose, 200, N, SP30) for _ in range(50)]
    beams_c = [c.beam(pose, 200, N, SP30) for _ in range(50)]
    assert all(np.array_equal(x, y) for x, y in zip(beams_a, beams_b))
    assert not all(np.array_equal(x, y) for x, y in zip(beams_a, beams_c))
    r = ranges()
    band = (r > 16.0) & (r < 18.0)
    samples = np.concatenate([beam[band] for beam in beams_a]).astype(float)
    mean_level = a.echo_level(pose, 200, N, SP30)[band].mean() * 255
    assert samples.mean() == pytest.approx(mean_level, rel=0.08)
    # Rayleigh amplitude: std/mean = sqrt(4/pi - 1) = 0.52
    assert samples.std() / samples.mean() == pytest.approx(0.52, abs=0.08)


def test_noise_lines_are_radial_and_low_level():
    lines = Scene(noise_line_probability=1.0, noise_line_level=0.2, speckle=0.0, background=0.0,
                  seabed_strength=0.0, seed=3)
    beam = lines.beam(Pose(), 100, N, SP30).astype(float)
    r = ranges()
    body = beam[r > 3.0]
    assert (body > 0.10 * 255).mean() > 0.95     # seen at a 10 % threshold (Fig. 4.14) ...
    assert (body > 0.30 * 255).mean() < 0.05     # ... but not at 30 %
    # over the default seabed ring (5 m altitude, peak near 27 m) a line still stays below 30 %
    ringed = Scene(noise_line_probability=1.0, seed=3)
    beams = np.array([ringed.beam(Pose(), a, N, SP30) for a in range(100)])
    assert (beams[:, r > 20.0] > 0.30 * 255).mean() < 0.06
    rare = Scene(noise_line_probability=0.1, noise_line_level=0.2, speckle=0.0, background=0.0,
                 seabed_strength=0.0, seed=4)
    hits = sum(rare.beam(Pose(), 100, N, SP30)[N // 2:].mean() > 25 for _ in range(1000))
    assert 70 < hits < 130


def test_gain_scales_the_echo():
    scene = Scene(plumes=[Plume(0.0, 20.0, radius=3.0, density=0.3)], seed=2,
                  noise_line_probability=0.0)
    r = ranges()
    band = (r > 15.5) & (r < 18.5)
    means = [np.mean([scene.beam(Pose(), 200, N, SP30, gain=g)[band].mean() for _ in range(20)])
             for g in (0, 1, 2)]
    assert means[0] < means[1] < means[2]


def test_default_scene_beam_size_and_type():
    scene = default_scene(seed=1)
    for n in (200, 600, 1200):
        beam = scene.beam(scene.track.pose, 200, n, sample_period_for(30.0, n))
        assert beam.dtype == np.uint8 and beam.shape == (n,)
    assert scene.beam(Pose(), 200, 0, 100).shape == (0,)


def test_json_file_round_trip(tmp_path):
    scene = default_scene(seed=9)
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(scene.to_dict()))
    loaded = load_scene(path, seed=9)
    assert loaded.plumes == scene.plumes
    assert loaded.mount == scene.mount and loaded.track == scene.track
    pose = scene.track.pose
    np.testing.assert_array_equal(loaded.beam(pose, 200, N, SP30), scene.beam(pose, 200, N, SP30))


def test_ini_file(tmp_path):
    path = tmp_path / "scene.ini"
    path.write_text("""
[scene]
water_depth = 40     # metres
speckle = 0.5
[mount]
bow_angle_grads = 0
clockwise = false
[plume big]
x = 10
y = 20
radius = 3
top_depth = 5
bottom_depth = seabed
[plume small]
x = -5
y = 7
density = 0.4
[track]
pose = 0, 0, 90, 30
waypoints = 0,0; 0,100; 20,100
speed = 2
""")
    scene = load_scene(path)
    assert scene.water_depth == 40 and scene.speckle == 0.5
    assert scene.mount == Mount(bow_angle_grads=0.0, clockwise=False)
    assert scene.plumes == (Plume(10, 20, radius=3, top_depth=5),
                            Plume(-5, 7, density=0.4))
    assert scene.track.waypoints == ((0, 0), (0, 100), (20, 100)) and scene.track.speed == 2
    assert scene.track.pose.depth == 30


@pytest.mark.parametrize("data,words", [
    ({"water_depht": 20}, ["water_depht"]),
    ({"plumes": [{"x": 1}]}, ["plumes[0]", "'y'"]),
    ({"plumes": [{"x": 1, "y": 2, "density": 3}]}, ["plumes[0]", "density"]),
    ({"plumes": [{"x": 1, "y": 2, "colour": 3}]}, ["colour"]),
    ({"speckle": "lots"}, ["speckle", "lots"]),
    ({"mount": {"clockwise": "maybe"}}, ["clockwise"]),
    ({"track": {"pose": [1, 2]}}, ["track.pose"]),
    ({"track": {"waypoints": [[1, 2, 3]]}}, ["track.waypoints"]),
])
def test_bad_scene_values_name_the_key(data, words):
    with pytest.raises(SceneError) as info:
        scene_from_dict(data, source="my.json")
    for word in ["my.json", *words]:
        assert word in str(info.value)


def test_bad_files_are_reported(tmp_path):
    with pytest.raises(SceneError, match="cannot read"):
        load_scene(tmp_path / "missing.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(SceneError, match="broken.json"):
        load_scene(broken)
    ini = tmp_path / "scene.ini"
    ini.write_text("[weather]\nwind = 3\n")
    with pytest.raises(SceneError, match="weather"):
        load_scene(ini)


def test_track_constant_and_waypoints():
    assert Track(pose=Pose(1, 2, 30, 4)).pose_at(100.0) == Pose(1, 2, 30, 4)
    track = Track(pose=Pose(depth=15), waypoints=((0, 0), (0, 100), (100, 100)), speed=2.0,
                  loop=False)
    p = track.pose_at(10.0)  # 20 m along the first leg, heading north
    assert (p.x, p.y, p.heading, p.depth) == pytest.approx((0, 20, 0, 15))
    p = track.pose_at(75.0)  # 150 m: 50 m along the second leg, heading east
    assert (p.x, p.y, p.heading) == pytest.approx((50, 100, 90))
    assert track.pose_at(1e6) == Pose(100, 100, 90, 15)  # holds at the end
    looped = Track(waypoints=((0, 0), (0, 10)), speed=1.0)
    p = looped.pose_at(15.0)  # 10 m out, 5 m back: heading south
    assert (p.x, p.y, p.heading) == pytest.approx((0, 5, 180))
    assert looped.pose_at(20.0).y == pytest.approx(0.0)


@pytest.mark.parametrize("heading,plume_xy,sector,angle", [
    (0.0, (0.0, 20.0), (150, 250), 200),
    (90.0, (3.0, -17.0), (250, 350), 300),
    (180.0, (17.0, -3.0), (50, 150), 100),
    (90.0, (15.0, 12.0), (100, 200), 150),
    (45.0, (-10.0, 10.0), (40, 140), 87),
])
def test_the_detector_finds_the_plume_where_the_scene_put_it(heading, plume_xy, sector, angle):
    """The contract with auvplume.detection: same mount, same offsets, same range convention."""
    from auvplume.detection import Detector, DetectorConfig, NavState
    from auvplume.ping360.messages import AUTO_DEVICE_DATA, Ping

    scene = Scene(plumes=[Plume(*plume_xy, radius=2.0, density=0.8)], seed=5)
    pose = Pose(0.0, 0.0, heading, 20.0)
    detector = Detector(DetectorConfig())
    start, stop = sector
    detector.set_sector(start, stop)
    results = []
    for a in range(start, stop + 1):
        ping = Ping(AUTO_DEVICE_DATA, 1, 1, a, 80, SP30, 750, N, scene.beam(pose, a, N, SP30),
                    start, stop, 1, 0)
        result = detector.feed(ping, NavState(pose.x, pose.y, pose.heading))
        if result is not None:
            results.append(result)
    assert len(results) == 1
    (found,) = results[0].clusters
    assert (found.x_m, found.y_m) == pytest.approx(plume_xy, abs=0.3)
    assert abs(found.device_angle - angle) <= 1
    assert 1.5 < found.radius_m < 4.0


def r_peak(level):
    return ranges()[np.argmax(level)]


def test_a_fish_school_is_point_echoes_at_its_depth_and_swims():
    from auvplume.ping360.scene import FishSchool

    school = FishSchool(0.0, 20.0, depth=20.0, radius=1.0, thickness=0.5, count=10,
                        strength=0.7, vx=1.0, seed=3)
    scene = quiet(schools=[school])
    pose = Pose(0.0, 0.0, 0.0, 20.0)
    profile = np.max([scene.echo_level(pose, a, N, SP30) for a in range(190, 211)], axis=0)
    bright = ranges()[profile > 0.3]
    assert bright.min() > 16.0 - 0.3 and bright.max() < 18.0 + 0.3
    one = quiet(schools=[FishSchool(0.0, 20.0, radius=0.01, thickness=0.0, count=1, strength=0.7)])
    on_axis = one.echo_level(pose, 200, N, SP30)
    assert on_axis.max() == pytest.approx(0.7, abs=0.01)
    assert r_peak(on_axis) == pytest.approx(17.0, abs=0.03)
    assert one.echo_level(pose, 202, N, SP30).max() < 0.35  # 1.8 deg off: past the -3 dB edge
    # the fish are the same whatever the scene's seed, and 10 s later 10 m to the east
    assert np.array_equal(school.fish(0.0), FishSchool(**{**school.__dict__}).fish(0.0))
    moved = school.fish(10.0) - school.fish(0.0)
    assert np.allclose(moved, [10.0, 0.0, 0.0])
    later = scene.echo_level(pose, 200, N, SP30, time=10.0)
    assert later.max() < 0.05  # it swam out of the beam
    # well above the vehicle the vertical beam hardly sees it
    high = quiet(schools=[FishSchool(0.0, 20.0, depth=5.0, radius=1.0, count=10, seed=3)])
    assert high.echo_level(pose, 200, N, SP30).max() < 0.05


def test_a_wall_echoes_where_the_beam_meets_it_strongest_head_on():
    from auvplume.ping360.scene import Wall

    scene = quiet(walls=[Wall(-50.0, 20.0, 50.0, 20.0, strength=0.6)])  # east-west, 17 m ahead
    pose = Pose(0.0, 0.0, 0.0, 20.0)
    ahead = scene.echo_level(pose, 200, N, SP30)
    r = ranges()
    assert ahead.max() == pytest.approx(0.6, abs=0.01)
    assert r[np.argmax(ahead)] == pytest.approx(17.0, abs=0.05)
    assert ahead[r < 16.5].max() < 0.01      # nothing before it ...
    assert 0.1 < ahead[(r > 17.3) & (r < 17.5)].min() < 0.5   # ... the vertical beam's spread
    assert ahead[r > 19.5].max() < 0.05      # out to 17 / cos(12.5 deg) and a little beyond
    oblique = scene.echo_level(pose, 250, N, SP30)   # 45 deg to starboard: cos 45 weaker, farther
    assert oblique.max() == pytest.approx(0.6 * math.cos(math.radians(45)), abs=0.02)
    assert r[np.argmax(oblique)] == pytest.approx(17.0 * math.sqrt(2), abs=0.1)
    assert scene.echo_level(pose, 0, N, SP30).max() < 1e-6   # astern: no wall


def test_schools_and_walls_in_scene_files(tmp_path):
    from auvplume.ping360.scene import FishSchool, Wall

    scene = Scene(schools=[FishSchool(1.0, 2.0, vx=0.5, seed=4)], walls=[Wall(0, 30, 10, 30)], seed=1)
    path = tmp_path / "s.json"
    path.write_text(json.dumps(scene.to_dict()))
    loaded = load_scene(path)
    assert loaded.schools == scene.schools and loaded.walls == scene.walls
    ini = tmp_path / "s.ini"
    ini.write_text("[school a]\nx = 1\ny = 2\nvx = 0.5\nseed = 4\n[wall quay]\nx0 = 0\ny0 = 30\n"
                   "x1 = 10\ny1 = 30\n")
    loaded = load_scene(ini)
    assert loaded.schools == scene.schools and loaded.walls == scene.walls
    with pytest.raises(SceneError, match=r"walls\[0\].*'y1'"):
        scene_from_dict({"walls": [{"x0": 0, "y0": 0, "x1": 1}]})
    with pytest.raises(SceneError, match=r"schools\[0\].*count"):
        scene_from_dict({"schools": [{"x": 0, "y": 0, "count": 0.5}]})
