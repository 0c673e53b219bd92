"""The source estimate in the time-varying sea of ``auvplume.sim.sea`` (written apart from the
estimator): the sensor's lag undone along the track, a background gradient without a seep, and
an acoustic target that the PAH downstream confirms rather than moves, and the vehicle's
current estimate bounding the plume's direction."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from auvplume.probmap import NO_SONAR, SonarPrior, SourceConfig, locate_source
from auvplume.probmap.refine import RefineConfig, plan_refine
from auvplume.probmap.sonar import SonarTarget
from auvplume.probmap.source import CURRENT_WINDOW_DEG
from auvplume.probmap.track import undo_lag
from auvplume.probmap.upstream import EDGE_MAX_MOVE_M
from auvplume.sim.sea import CurrentMeter, LaggedFluorometer, PuffPlume, SeaConfig, sample_along

SPEED = 1.5


def fly(points, start=0.0):
    """(times, positions) at 1 Hz along a polyline flown at SPEED."""
    points = np.asarray(points, dtype=float)
    at = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    distance = np.arange(0.0, at[-1], SPEED)
    xy = np.column_stack([np.interp(distance, at, points[:, 0]), np.interp(distance, at, points[:, 1])])
    return start + distance / SPEED, xy


def mission(seep, start, centre=None):
    """Two search legs past the seep, then the 40 m lawnmower (lanes 10 m, north-south) on it (or
    on ``centre``)."""
    sx, sy = seep
    search = [(sx - 60, sy - 12), (sx + 60, sy - 12), (sx + 60, sy + 15), (sx - 60, sy + 15)]
    cx, cy = seep if centre is None else centre
    lanes = []
    for i, x in enumerate(np.arange(cx - 20, cx + 20.1, 10.0)):
        ends = (cy - 20, cy + 20)
        lanes += [(x, ends[i % 2]), (x, ends[1 - i % 2])]
    t1, xy1 = fly(search, start)
    t2, xy2 = fly(lanes, t1[-1] + 30.0)
    return np.concatenate([t1, t2]), np.vstack([xy1, xy2])


def sea_readings(config: SeaConfig, lag_s=3.0, noise=0.15, seed=0, centre=None):
    plume = PuffPlume(config, seed=seed)
    plume.advance(1200.0)
    times, xy = mission((config.seep_x, config.seep_y), 1200.0, centre)
    values, flags = sample_along(plume, LaggedFluorometer(response_s=lag_s, noise_qsu=noise, seed=seed),
                                 times, xy[:, 0], xy[:, 1], config.layer_depth_m)
    good = flags == 0
    return times[good], xy[good], values[good]


def test_the_lag_is_undone_along_the_track_in_both_directions():
    # a front crossed east then west by a lagging sensor: the raw readings put it on either side
    # of the front, the readings moved back along the track put it at the front both times
    sensor = LaggedFluorometer(response_s=4.0, noise_qsu=0.0, error_rate=0.0, seed=0)
    times, xy = fly([(0, 0), (100, 0), (100, 5), (0, 5)])
    values = np.array([sensor.read(10.0 if x >= 50 else 0.0, t)[0] for t, (x, _) in zip(times, xy)])

    def crossing(positions, eastward):
        leg = positions[:, 1] < 1 if eastward else positions[:, 1] > 4
        half_way = np.flatnonzero(leg & (values > 5.0) if eastward else leg & (values < 5.0))
        return positions[half_way[0], 0]

    raw = (crossing(xy, True), crossing(xy, False))
    moved = undo_lag(times, xy, 4.0)
    fixed = (crossing(moved, True), crossing(moved, False))
    assert raw[0] - raw[1] > 6.0  # 4 s at 1.5 m/s on each side
    assert abs(fixed[0] - 50) < 3.0 and abs(fixed[1] - 50) < 3.0


def test_undo_lag_keeps_readings_without_times_and_across_gaps():
    times = np.array([0.0, 1.0, 2.0, np.nan, 100.0, 101.0])
    xy = np.column_stack([np.arange(6.0) * 10, np.zeros(6)])
    moved = undo_lag(times, xy, 1.0)
    assert moved[3, 0] == 30.0 and moved[4, 0] == 40.0  # no time; the gap before it
    assert moved[2, 0] == 10.0 and moved[5, 0] == 40.0


def test_a_background_gradient_without_a_seep_gives_no_sample():
    config = SeaConfig(source_qsu=0.0, gradient_qsu_per_100m=0.5, gradient_towards_deg=60.0)
    times, xy, values = sea_readings(config, noise=0.15)
    estimate = locate_source(xy, values, SourceConfig(), NO_SONAR, times=times)
    assert estimate is not None and not estimate.detected and estimate.probability < 0.5


def test_pah_downstream_of_a_good_sonar_target_confirms_it_and_does_not_move_it():
    seep = (70.0, 8.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1, source_qsu=20.0)
    times, xy, values = sea_readings(config, seed=3)
    target = (seep[0] + 0.8, seep[1] - 0.5)
    rng = np.random.default_rng(0)
    detections = [(*(np.array(target) + rng.normal(0, 0.3, 2)), 1.0) for _ in range(12)]
    sonar = SonarPrior.from_detections(detections, SourceConfig())
    fused = locate_source(xy, values, SourceConfig(), sonar, times=times)
    assert fused.detected and fused.regime == "target"
    assert (fused.x, fused.y) == (sonar.targets[0].x, sonar.targets[0].y)
    assert math.dist((fused.x, fused.y), seep) <= fused.radius_m


def test_a_false_target_with_pah_far_upstream_of_it_is_not_the_source():
    seep = (70.0, 8.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1,
                       source_qsu=20.0, meander_speed=0.0, current_turn_deg_per_h=0.0)
    times, xy, values = sea_readings(config, seed=5)
    false_target = [(seep[0] + 35.0, seep[1], 1.0)] * 5  # in the plume, well downstream of the seep
    sonar = SonarPrior.from_detections(false_target, SourceConfig())
    fused = locate_source(xy, values, SourceConfig(current_towards_deg=90.0), sonar, times=times)
    assert fused.detected and fused.sonar_target is None and not fused.regime.startswith("target")
    assert math.dist((fused.x, fused.y), seep) < 15.0


@pytest.mark.parametrize("seed", [0, 3, 7])
def test_a_false_target_beside_the_plume_gets_a_radius_that_reaches_the_pahs_source(seed):
    # the sonar missed the seep and saw a fish school 14 m up the current and 13 m across, with no
    # PAH near it; the survey is centred on it. Taken as the source, it must say it may be wrong
    seep = (70.0, 8.0)
    fish = (seep[0] - 14.0, seep[1] + 13.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1, source_qsu=20.0)
    times, xy, values = sea_readings(config, seed=seed, centre=fish)
    rng = np.random.default_rng(seed)
    sonar = SonarPrior.from_detections([(*(np.array(fish) + rng.normal(0, 0.7, 2)), 1.0) for _ in range(10)],
                                       SourceConfig())
    fused = locate_source(xy, values, SourceConfig(), sonar, times=times)
    assert fused.detected and fused.radius_m >= math.dist((fused.x, fused.y), seep)  # a confirmed target's is under 2 m
    if fused.sonar_target is None:  # clean water read between the fish and a steady plume's start
        assert fused.regime.startswith("pah") and math.dist((fused.x, fused.y), seep) < 10.0
        return
    assert fused.regime == "target-far"
    # the closer survey goes to the PAH's own source, not to the target
    assert fused.pah_source is not None and math.dist(fused.pah_source, seep) < 12.0
    plan = plan_refine(fused)
    down = np.array([math.sin(math.radians(plan.towards_deg)), math.cos(math.radians(plan.towards_deg))])
    assert (plan.x, plan.y) == pytest.approx(tuple(np.array(fused.pah_source) - 10.0 * down))


def test_the_closer_survey_at_the_pahs_source_overrides_a_fish_beside_the_plume():
    seep = (70.0, 8.0)
    fish = (seep[0] - 14.0, seep[1] + 13.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1, source_qsu=20.0)
    plume = PuffPlume(config, seed=3)
    plume.advance(1200.0)
    sensor = LaggedFluorometer(response_s=3.0, noise_qsu=0.15, seed=3)
    times, xy = mission(seep, 1200.0, centre=fish)
    values, flags = sample_along(plume, sensor, times, xy[:, 0], xy[:, 1], config.layer_depth_m)
    rng = np.random.default_rng(3)
    sonar = SonarPrior.from_detections([(*(np.array(fish) + rng.normal(0, 0.7, 2)), 1.0) for _ in range(10)],
                                       SourceConfig())
    good = flags == 0
    first = locate_source(xy[good], values[good], SourceConfig(), sonar, times=times[good])
    # the fish taken for the source, saying it may be wrong, or not taken: clean water was read between it
    # and a steady-looking plume's start
    assert first.regime == "target-far" and math.dist((first.x, first.y), seep) > 15.0 \
        or first.sonar_target is None and math.dist((first.x, first.y), seep) < 10.0, (first.regime, first.x, first.y)
    plan = plan_refine(first, start=tuple(xy[-1]))
    t, p = fly(plan.points, times[-1] + math.dist(xy[-1], plan.points[0]) / SPEED)
    v, f = sample_along(plume, sensor, t, p[:, 0], p[:, 1], config.layer_depth_m)
    times, xy, values, flags = (np.concatenate(a) for a in ((times, t), (xy, p), (values, v), (flags, f)))
    good = flags == 0
    closer = locate_source(xy[good], values[good], SourceConfig(), sonar, times=times[good])
    assert closer.sonar_target is None and math.dist((closer.x, closer.y), seep) <= 3.0  # 1.3 m


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_two_targets_with_pah_at_both_the_radius_holds_either(seed):
    # the seep's bubbles and a fish school 12 m downstream in its plume: PAH at both, so whichever
    # is taken, the 90 % radius must hold the other
    seep, fish = (70.0, 8.0), (82.0, 8.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1, source_qsu=20.0)
    times, xy, values = sea_readings(config, seed=seed)
    rng = np.random.default_rng(seed)
    sonar = SonarPrior.from_detections([(*(np.array(at) + rng.normal(0, 0.7, 2)), 1.0)
                                        for at in (seep, fish) for _ in range(10)], SourceConfig())
    fused = locate_source(xy, values, SourceConfig(), sonar, times=times)
    assert len(sonar.targets) == 2 and fused.sonar_target is not None and fused.regime == "target-far"
    assert fused.radius_m >= math.dist(seep, fish) >= math.dist((fused.x, fused.y), seep) - 1.0


def _angle(a, b):
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_a_current_estimate_bounds_the_plumes_direction():
    """The vehicle's current estimate (the sea's flow through a DVL's errors, averaged over the
    mission) keeps the fitted plume within CURRENT_WINDOW_DEG of it, even an estimate pointing
    against the plume (it is trusted); one too slow to have a direction, or not finite, is none."""
    seep = (70.0, 8.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1, source_qsu=20.0)
    plume = PuffPlume(config, seed=2)
    plume.advance(1200.0)
    times, xy = mission(seep, 1200.0)
    measured = CurrentMeter(seed=2).measure(plume.flow(times)).mean(axis=0)  # before the sea moves on
    values, flags = sample_along(plume, LaggedFluorometer(seed=2), times, xy[:, 0], xy[:, 1], config.layer_depth_m)
    times, xy, values = times[flags == 0], xy[flags == 0], values[flags == 0]
    bearing = math.degrees(math.atan2(*measured))

    def estimate(current):
        return locate_source(xy, values, SourceConfig(), NO_SONAR, times=times, current=current)

    along = estimate(measured)
    assert along.detected and _angle(along.fit.towards_deg, bearing) <= CURRENT_WINDOW_DEG + 1e-3
    against = estimate(-measured)
    assert _angle(against.fit.towards_deg, bearing + 180.0) <= CURRENT_WINDOW_DEG + 1e-3
    free = estimate(None)
    for no_estimate in ((0.001, 0.0), (math.nan, 0.1)):
        same = estimate(no_estimate)
        assert (same.x, same.y, same.fit.towards_deg) == (free.x, free.y, free.fit.towards_deg)


def test_raised_readings_reaching_the_surveys_upstream_end_put_the_seep_beyond_it():
    """A survey flown downstream of the seep (its upstream lane 2 m past it): the raised readings
    reach the end of what was flown, so with the current known the waypoint goes beyond them,
    upstream of the whole survey, and the radius holds the seep; the same survey on the seep reads
    clean water upstream of the plume, and without a current estimate there is no upstream to go to."""
    seep = (70.0, 8.0)
    east = (0.1, 0.0)
    for seed in (2, 5):
        config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1,
                           source_qsu=20.0)
        times, xy, values = sea_readings(config, seed=seed, centre=(seep[0] + 22.0, seep[1]))
        beyond = locate_source(xy, values, SourceConfig(), NO_SONAR, times=times, current=east)
        assert beyond.detected and beyond.regime == "pah-open"
        assert beyond.x < seep[0] + 2.0 and math.dist((beyond.x, beyond.y), seep) <= beyond.radius_m
        assert locate_source(xy, values, SourceConfig(), NO_SONAR, times=times).regime != "pah-open"
        times, xy, values = sea_readings(config, seed=seed)
        assert locate_source(xy, values, SourceConfig(), NO_SONAR, times=times, current=east).regime != "pah-open"


def test_lone_raised_readings_at_the_surveys_upstream_end_do_not_open_it():
    """Three noisy readings, each alone, on the survey's upstream lane (nothing flown upstream of
    them there): they are not a plume running out of what was flown, so the waypoint stays at the
    seep instead of going 25 m up the current past them (a closer survey's lanes end like that)."""
    seep = (70.0, 8.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1, source_qsu=20.0)
    for seed in (2, 5):
        times, xy, values = sea_readings(config, seed=seed)
        spikes = [int(np.argmin(np.hypot(xy[:, 0] - (seep[0] - 20.0), xy[:, 1] - (seep[1] + dy)))) for dy in (-6, 0, 6)]
        values = values.copy()
        values[spikes] = np.median(values) + 2.0
        estimate = locate_source(xy, values, SourceConfig(), NO_SONAR, times=times, current=(0.1, 0.0))
        assert estimate.detected and estimate.regime != "pah-open"
        assert math.dist((estimate.x, estimate.y), seep) < min(6.0, estimate.radius_m)


def test_a_puff_plume_read_well_down_its_axis_puts_the_waypoint_where_its_start_was_read():
    """A bursty seep whose survey is centred 15 m down the current, no current estimate: the patchy
    fit's own source lies well downstream (12-19 m from the seep), and a move of EDGE_MAX_MOVE_M
    along its current would leave it there; the waypoint goes to where the plume's start was read
    (the lane nearest the seep, 5 m down from it), inside the radius."""
    seep = (70.0, 8.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1, source_qsu=20.0,
                       burst_on_s=10.0, burst_off_s=60.0)
    for seed in (31, 41):
        times, xy, values = sea_readings(config, seed=seed, centre=(seep[0] + 15.0, seep[1]))
        estimate = locate_source(xy, values, SourceConfig(), NO_SONAR, times=times)
        assert estimate.detected and estimate.regime == "pah-patchy"
        assert math.dist((estimate.x, estimate.y), (estimate.fit.x, estimate.fit.y)) > EDGE_MAX_MOVE_M
        assert math.dist((estimate.x, estimate.y), seep) < 6.5 <= estimate.radius_m


def test_the_closer_survey_runs_with_the_current_up_from_a_pah_only_estimate():
    seep = (70.0, 8.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1, source_qsu=20.0)
    times, xy, values = sea_readings(config, seed=3)
    estimate = locate_source(xy, values, SourceConfig(), NO_SONAR, times=times, current=(0.1, 0.0))
    start = (150.0, 40.0)
    plan = plan_refine(estimate, RefineConfig(), current=(0.1, 0.0), start=start)
    assert plan is not None and plan.towards_deg == pytest.approx(90.0)
    assert (plan.x, plan.y) == pytest.approx((estimate.x - 10.0, estimate.y))
    lanes = plan.points.reshape(-1, 2, 2)
    assert len(lanes) == 7   # 30 m across, 5 m apart
    assert np.allclose(lanes[:, 0, 1], lanes[:, 1, 1])              # each lane runs east-west...
    assert np.allclose(np.abs(lanes[:, 1, 0] - lanes[:, 0, 0]), 40.0)  # ...its whole length
    assert np.allclose(np.diff(lanes[:, 0, 1]) ** 2, 25.0)
    # the lanes start at the corner nearest the vehicle
    corners = [(plan.x + dx, plan.y + dy) for dx in (-20, 20) for dy in (-15, 15)]
    assert tuple(plan.points[0]) == pytest.approx(min(corners, key=lambda c: math.dist(c, start)))
    # without a measured current the lanes run with the fit's
    assert plan_refine(estimate).towards_deg == pytest.approx(estimate.fit.towards_deg % 360.0)


def test_no_closer_survey_at_an_acoustic_target_or_without_a_seep():
    seep = (70.0, 8.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1, source_qsu=20.0)
    times, xy, values = sea_readings(config, seed=3)
    rng = np.random.default_rng(0)
    sonar = SonarPrior.from_detections([(*(np.array(seep) + rng.normal(0, 0.3, 2)), 1.0) for _ in range(12)],
                                       SourceConfig())
    assert plan_refine(locate_source(xy, values, SourceConfig(), sonar, times=times)) is None
    times, xy, values = sea_readings(SeaConfig(source_qsu=0.0, gradient_qsu_per_100m=0.5), noise=0.15)
    assert plan_refine(locate_source(xy, values, SourceConfig(), NO_SONAR, times=times)) is None
    times, xy, values = sea_readings(config, seed=3)
    assert plan_refine(locate_source(xy, values, SourceConfig(), NO_SONAR, times=times),
                       RefineConfig(enabled=False)) is None


def _quiet_seep_under_a_target():
    """A quiet seep (no PAH at all) under a target seen 12 times: the estimate and the sonar."""
    seep = (70.0, 8.0)
    times, xy, values = sea_readings(SeaConfig(seep_x=seep[0], seep_y=seep[1], source_qsu=0.0))
    rng = np.random.default_rng(0)
    sonar = SonarPrior.from_detections([(*(np.array(seep) + rng.normal(0, 0.3, 2)), 1.0) for _ in range(12)],
                                       SourceConfig())
    return locate_source(xy, values, SourceConfig(), sonar, times=times, current=(0.1, 0.0)), sonar


def test_a_bubble_column_whose_plume_the_pah_missed_gets_the_closer_survey_down_the_current():
    # the PAH shows no plume (its P(seep) from the plume alone far below undecided; with the chance
    # that a seep at a target leaves none read, the bubble column's P(seep) is undecided, as it
    # is), and the closer survey reads the plume the target would make, 10 m down the current
    estimate, sonar = _quiet_seep_under_a_target()
    assert not estimate.detected and estimate.plume_probability < RefineConfig().min_probability
    assert estimate.probability == pytest.approx(0.9 * 0.06 / (0.9 * 0.06 + 0.1), rel=0.05)
    assert estimate.prior == 0.9
    target = sonar.targets[0]
    plan = plan_refine(estimate, current=(0.1, 0.0), sonar=sonar)
    assert plan is not None and plan.towards_deg == pytest.approx(90.0)
    assert (plan.x, plan.y) == pytest.approx((target.x + 10.0, target.y))
    assert "the acoustic target at" in plan.how and "the PAH did not see" in plan.how
    # not without the target, nor for one seen fewer than target_detections times
    assert plan_refine(estimate, current=(0.1, 0.0)) is None
    assert plan_refine(estimate, RefineConfig(target_detections=13), current=(0.1, 0.0), sonar=sonar) is None
    assert plan_refine(estimate, RefineConfig(target_detections=0), current=(0.1, 0.0), sonar=sonar) is None


def test_a_target_the_pah_left_undecided_with_its_own_source_elsewhere_gets_the_closer_survey_at_the_target():
    # the demo, seed 5, current 90 (round 11): P(seep) 0.15 at SURVEY_COMPLETE, no raised readings
    # near the bubble column, the PAH's own weak source 45 m away; the closer survey flown there
    # read nothing, and the vehicle went home without a sample
    estimate, sonar = _quiet_seep_under_a_target()
    target = sonar.targets[0]
    undecided = replace(estimate, probability=0.5, plume_probability=0.5, regime="target-far",
                        pah_source=(target.x, target.y + 45.0))
    plan = plan_refine(undecided, current=(0.1, 0.0), sonar=sonar)
    assert (plan.x, plan.y) == pytest.approx((target.x + 10.0, target.y))
    # a PAH source it is sure of is looked at, 10 m up the current from it (a fish beside the plume?)
    sure = plan_refine(replace(undecided, probability=0.99, plume_probability=0.99, detected=True),
                       current=(0.1, 0.0), sonar=sonar)
    assert (sure.x, sure.y) == pytest.approx((target.x - 10.0, target.y + 45.0))
    # and so is the undecided one without a target seen target_detections times
    few = plan_refine(undecided, RefineConfig(target_detections=13), current=(0.1, 0.0), sonar=sonar)
    assert (few.x, few.y) == pytest.approx((target.x - 10.0, target.y + 45.0))


@pytest.mark.parametrize("seed", [1, 2, 4])
def test_the_closer_survey_brings_a_downstream_estimate_to_the_seep(seed):
    """The survey centred 15 m downstream of the seep, where a plume's brightest readings lie: the
    PAH-only estimate lands downstream; the closer survey, flown next in the same sea, reads where
    the plume starts, and the estimate from all readings lands within 4 m of the seep, a fifth nearer
    at least."""
    seep = (70.0, 8.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1,
                       source_qsu=20.0, burst_on_s=10.0, burst_off_s=40.0, meander_speed=0.03)
    plume = PuffPlume(config, seed=seed)
    plume.advance(1200.0)
    sensor = LaggedFluorometer(response_s=3.0, noise_qsu=0.15, seed=seed)
    times, xy = mission(seep, 1200.0, centre=(seep[0] + 15.0, seep[1] + 4.0))
    values, flags = sample_along(plume, sensor, times, xy[:, 0], xy[:, 1], config.layer_depth_m)
    first = locate_source(xy[flags == 0], values[flags == 0], SourceConfig(), NO_SONAR, times=times[flags == 0],
                          current=(0.1, 0.0))
    plan = plan_refine(first, current=(0.1, 0.0), start=tuple(xy[-1]))
    assert plan is not None
    t, p = fly(plan.points, times[-1] + math.dist(xy[-1], plan.points[0]) / SPEED)
    v, f = sample_along(plume, sensor, t, p[:, 0], p[:, 1], config.layer_depth_m)
    times, xy, values, flags = (np.concatenate(a) for a in ((times, t), (xy, p), (values, v), (flags, f)))
    good = flags == 0
    closer = locate_source(xy[good], values[good], SourceConfig(), NO_SONAR, times=times[good], current=(0.1, 0.0))
    # seeds 1, 2, 4: 3.7, 6.9, 4.6 m, then 2.8, 3.3, 1.4 m
    before, after = math.dist((first.x, first.y), seep), math.dist((closer.x, closer.y), seep)
    assert closer.detected and after <= 4.0 and after < 0.8 * before


def test_an_undecided_first_estimate_flies_the_closer_survey_which_decides_it():
    """A weak burst plume (2 QSU, 10 s on in 50): the survey leaves P(seep) undecided (0.37) and the
    estimate 12 m off. The closer survey still flies (``min_probability`` 0.1, not the sample's 0.9):
    from all readings P passes the sample's bar, and the seep lies inside the 90 % radius."""
    seep = (70.0, 8.0)
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=90.0, current_speed=0.1,
                       source_qsu=2.0, burst_on_s=10.0, burst_off_s=40.0)
    plume = PuffPlume(config, seed=3)
    plume.advance(1200.0)
    sensor = LaggedFluorometer(response_s=3.0, noise_qsu=0.15, seed=3)
    times, xy = mission(seep, 1200.0)
    values, flags = sample_along(plume, sensor, times, xy[:, 0], xy[:, 1], config.layer_depth_m)
    good = flags == 0
    first = locate_source(xy[good], values[good], SourceConfig(), NO_SONAR, times=times[good], current=(0.1, 0.0))
    assert 0.1 <= first.probability < 0.9 and 0.1 <= first.plume_probability and not first.detected
    assert plan_refine(first, RefineConfig(min_probability=1.0), current=(0.1, 0.0)) is None
    plan = plan_refine(first, current=(0.1, 0.0), start=tuple(xy[-1]))
    assert plan is not None and (plan.x, plan.y) == pytest.approx((first.x - 10.0, first.y))
    # undecided at an acoustic target: the lanes read the plume it would make, down the current
    at_target = replace(first, x=seep[0], y=seep[1], sonar_target=SonarTarget(*seep, 1.0, 12))
    near = plan_refine(at_target, current=(0.1, 0.0))
    assert (near.x, near.y) == pytest.approx((seep[0] + 10.0, seep[1]))
    assert plan_refine(replace(at_target, detected=True), current=(0.1, 0.0)) is None
    t, p = fly(plan.points, times[-1] + math.dist(xy[-1], plan.points[0]) / SPEED)
    v, f = sample_along(plume, sensor, t, p[:, 0], p[:, 1], config.layer_depth_m)
    times, xy, values, flags = (np.concatenate(a) for a in ((times, t), (xy, p), (values, v), (flags, f)))
    good = flags == 0
    closer = locate_source(xy[good], values[good], SourceConfig(), NO_SONAR, times=times[good], current=(0.1, 0.0))
    assert closer.detected and math.dist((closer.x, closer.y), seep) <= closer.radius_m
