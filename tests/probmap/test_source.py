"""The source estimate without MOOS: its own forward model, sampling density, flat fields, two
seeps, the round peak of issue 12, the sonar prior and the exported map."""
from __future__ import annotations

import csv
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from auvplume.probmap import (
    NO_SONAR,
    SURVEY,
    FluorescenceMap,
    PlumeShape,
    SonarPrior,
    SourceConfig,
    decluster,
    locate_source,
    plume_shape,
    save_csv,
    save_png,
)
from auvplume.probmap.source import seep_probability

BACKGROUND, NOISE = 1.0, 0.15

LONG = pytest.mark.long   # more seeds and places of the same case: -m long (.ci/run)


def track(points, step):
    """Positions every ``step`` metres along a polyline."""
    out = []
    for (x0, y0), (x1, y1) in zip(points[:-1], points[1:]):
        length = math.hypot(x1 - x0, y1 - y0)
        out += [(x0 + (x1 - x0) * t / length, y0 + (y1 - y0) * t / length) for t in np.arange(0, length, step)]
    return np.array(out)


def lawnmower(centre, size=40.0, lane=10.0, step=1.5):
    cx, cy = centre
    points = []
    for i, x in enumerate(np.arange(cx - size / 2, cx + size / 2 + 1e-9, lane)):
        ends = (cy - size / 2, cy + size / 2)
        points += [(x, ends[i % 2]), (x, ends[1 - i % 2])]
    return track(points, step)


def mission(centre, step=1.5, lane=10.0):
    """Two search lines past the centre, then a lawnmower on it (as the simulated mission flies)."""
    cx, cy = centre
    search = np.vstack([track([(cx - 60, cy + dy), (cx + 60, cy + dy)], step) for dy in (-12.0, 17.0)])
    return np.vstack([search, lawnmower(centre, lane=lane, step=step)])


def plume_readings(xy, seep, towards, rng, peak=8.0, shape=PlumeShape(), noise=NOISE):
    excess = peak * plume_shape(xy[:, 0] - seep[0], xy[:, 1] - seep[1], towards, shape)
    return BACKGROUND + excess + rng.normal(0, noise, len(xy))


@pytest.mark.parametrize("towards, seed", [(0.0, 1), (90.0, 2), (225.0, 3), (313.0, 4)])
def test_recovers_a_known_source_from_its_own_forward_model(towards, seed):
    rng = np.random.default_rng(seed)
    seep = (70.0 + rng.uniform(-3, 3), 8.0 + rng.uniform(-3, 3))
    xy = mission((69.3, 7.3))
    estimate = locate_source(xy, plume_readings(xy, seep, towards, rng))
    assert estimate.detected and estimate.probability > 0.999
    assert math.dist((estimate.x, estimate.y), seep) < 0.6
    # the radius is calibrated over the time-varying sea (RADIUS_SCALE): on the model's own field it
    # is wider than the error, but metres, not the map
    assert estimate.regime in ("pah", "pah-patchy") and 0 < estimate.radius_m < 12.0
    direction_error = (estimate.fit.towards_deg - towards + 180) % 360 - 180
    assert abs(direction_error) < 10  # the current is estimated from the plume itself


def test_a_known_current_is_held():
    rng = np.random.default_rng(5)
    xy = mission((70.0, 8.0))
    estimate = locate_source(xy, plume_readings(xy, (71.0, 9.0), 135.0, rng), SourceConfig(current_towards_deg=135.0))
    assert estimate.fit.towards_deg == pytest.approx(135.0, abs=1e-3)
    assert math.dist((estimate.x, estimate.y), (71.0, 9.0)) < 0.6


def test_the_answer_does_not_depend_on_how_densely_or_how_often_a_place_was_sampled():
    rng = np.random.default_rng(6)
    seep, towards = (70.0, 8.0), 90.0
    sparse = mission((69.0, 7.0), step=1.5)
    dense = mission((69.0, 7.0), step=0.75)
    # and a third: the plume's tail, where the old map piled up evidence, crossed five times more
    tail = np.vstack([sparse] + [track([(75.0, y), (110.0, y)], 1.5) for y in (2.0, 8.0, 14.0)] * 5)
    estimates = [locate_source(xy, plume_readings(xy, seep, towards, rng)) for xy in (sparse, dense, tail)]
    for estimate in estimates:
        assert math.dist((estimate.x, estimate.y), seep) < 0.6
    for other in estimates[1:]:
        assert math.dist((other.x, other.y), (estimates[0].x, estimates[0].y)) < 0.6
        assert 0.3 < other.radius_m / estimates[0].radius_m < 3.0
    # twice the readings, not twice the observations: each bin_m square counts once
    assert len(decluster(dense, np.zeros(len(dense)), 2.0)) < 1.2 * len(decluster(sparse, np.zeros(len(sparse)), 2.0))


@pytest.mark.parametrize("seed", [0] + [pytest.param(s, marks=LONG) for s in (1, 2, 3)])
def test_a_flat_field_gives_no_waypoint(seed):
    rng = np.random.default_rng(10 + seed)
    xy = mission((0.0, 0.0))
    values = BACKGROUND + rng.normal(0, NOISE, len(xy))
    estimate = locate_source(xy, values)
    assert not estimate.detected and estimate.probability < 0.5
    # a sonar target there changes nothing: PAH alone decides whether to sample
    sonar = SonarPrior.from_detections([(5.0, 5.0, 1.0)] * 20, SourceConfig())
    assert locate_source(xy, values, sonar=sonar).probability < 0.5


def test_a_survey_that_read_no_plume_leaves_the_chance_of_a_seep_it_missed():
    # P(seep) at even odds: the flat field's readings are what a seep whose plume went unread
    # gives too, so P falls to 0.5 * u / (0.5 * u + 0.5), not to nothing (0.003 before: half the
    # benchmark's missions so sure had a seep)
    rng = np.random.default_rng(10)
    xy = mission((0.0, 0.0))
    values = BACKGROUND + rng.normal(0, NOISE, len(xy))
    config = SourceConfig(prior_probability=0.5)
    estimate = locate_source(xy, values, config)
    unread = config.unread_probability
    assert estimate.plume_probability < 0.05 and not estimate.detected
    assert estimate.probability == pytest.approx(unread / (unread + 1), rel=0.05)
    assert locate_source(xy, values, replace(config, unread_probability=0.0)).probability < 0.05
    assert estimate.prior == 0.5


def test_the_unread_plume_is_a_mixture_of_the_flat_fields_readings_and_the_plumes():
    # B = u + (1 - u) B_plume: at even odds P = B / (1 + B)
    b = 0.3 + 0.7 * 10.0
    assert seep_probability(0.5, math.log(10.0), 0.3) == pytest.approx(b / (1 + b))
    # no plume at all: the unread chance alone; a sure plume: a seep
    assert seep_probability(0.5, -math.inf, 0.3) == pytest.approx(0.3 / 1.3)
    assert seep_probability(0.01, -math.inf, 0.3) == pytest.approx(0.003 / (0.003 + 0.99))
    assert seep_probability(0.5, 800.0, 0.3) == 1.0
    # without it the plume alone; with it a strong plume is a little less sure (1 - u of it read)
    assert seep_probability(0.2, 2.0) == pytest.approx(1 / (1 + math.exp(-(math.log(0.25) + 2.0))))
    assert seep_probability(0.01, 7.0, 0.3) < 0.9 < seep_probability(0.01, 7.0)


def test_constant_readings_and_too_few_readings():
    xy = mission((0.0, 0.0))
    assert not locate_source(xy, np.full(len(xy), 0.42)).detected
    assert locate_source(xy[:5], np.ones(5)) is None


def test_two_seeps_the_stronger_is_the_estimate_and_the_map_shows_both():
    rng = np.random.default_rng(7)
    strong, weak, towards = (60.0, 0.0), (85.0, 10.0), 90.0
    xy = np.vstack([mission((72.0, 5.0)), lawnmower((72.0, 5.0), size=50.0, lane=5.0)])
    excess = 8.0 * plume_shape(xy[:, 0] - strong[0], xy[:, 1] - strong[1], towards, PlumeShape()) \
        + 4.0 * plume_shape(xy[:, 0] - weak[0], xy[:, 1] - weak[1], towards, PlumeShape())
    estimate = locate_source(xy, BACKGROUND + excess + rng.normal(0, NOISE, len(xy)))
    assert math.dist((estimate.x, estimate.y), strong) < 1.5
    m = estimate.map

    def likelihood_near(point, reach=2.0):
        rows, cols = np.indices(m.shape)
        x, y = m.x0 + cols * m.step_m, m.y0 + rows * m.step_m
        return m.relative_likelihood[np.hypot(x - point[0], y - point[1]) <= reach].max()

    assert likelihood_near(strong) == 1.0 and likelihood_near(weak) > 0.5
    assert likelihood_near((45.0, 15.0)) < 0.01 and likelihood_near((72.0, 5.0)) < 0.01  # no source there


def test_the_radius_reaches_the_other_end_where_the_readings_do_not_tell_the_currents_sense():
    # two equal plumes back to back read as one ridge: it fits a plume flowing either way, and the
    # 90 % radius must then reach the reversed fit's source (about 30 m off); one plume keeps its own
    xy = lawnmower((60.0, 40.0), size=72.0, lane=4.0, step=1.0)

    def radii(plumes):
        out = []
        for seed in range(8):
            values = BACKGROUND + np.random.default_rng(seed).normal(0, NOISE, len(xy))
            for seep, towards in plumes:
                values += 1.5 * plume_shape(xy[:, 0] - seep[0], xy[:, 1] - seep[1], towards, PlumeShape())
            out.append(locate_source(xy, values).radius_m)
        return np.array(out)

    assert np.all(radii([((42.0, 40.0), 90.0)]) < 8.0)
    assert np.count_nonzero(radii([((42.0, 40.0), 90.0), ((78.0, 40.0), 270.0)]) > 20.0) >= 2


@pytest.mark.parametrize("peak", [(0.0, 0.0), (2.5, 2.5)] + [pytest.param(p, marks=LONG) for p in
                                  ((60.0, -40.0), (3.0, 0.0), (4.4, 1.1), (-1.7, 5.2))])
def test_the_round_peak_of_issue_12_wherever_it_lies_relative_to_the_cells(peak):
    """40 QSU above 5, sigma 12 m, noise 1, a regular 6 m grid of readings: the old cell map put the
    waypoint 7-11 m off; a round patch is the no-current case of the forward model."""
    rng = np.random.default_rng(8)
    grid = np.arange(-60.0, 60.1, 6.0)
    gx, gy = np.meshgrid(grid + peak[0] // 6 * 6, grid + peak[1] // 6 * 6)
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    values = 5.0 + 40.0 * np.exp(-((xy[:, 0] - peak[0]) ** 2 + (xy[:, 1] - peak[1]) ** 2) / (2 * 12.0**2))
    estimate = locate_source(xy, values + rng.normal(0, 1.0, len(xy)))
    assert estimate.detected
    assert math.dist((estimate.x, estimate.y), peak) <= 2.0


def test_the_sonar_target_pins_the_source_and_a_false_target_does_not():
    rng = np.random.default_rng(9)
    seep, towards = (70.0, 8.0), 90.0
    xy = mission((69.0, 7.0))
    # a meandering plume: not the model's, so the PAH alone is off by a metre or more
    along = np.maximum(xy[:, 0] - seep[0], 0.0)
    swing = 4.0 * np.sin(2 * math.pi * along / 30.0) * np.minimum(along / 10.0, 1.0)
    values = plume_readings(np.column_stack([xy[:, 0], xy[:, 1] - swing]), seep, towards, rng)
    config = SourceConfig()
    pah_only = locate_source(xy, values, config)
    target = SonarPrior.from_detections([(70.2 + rng.normal(0, 0.5), 7.9 + rng.normal(0, 0.5), 1.0)
                                         for _ in range(15)], config)
    fused = locate_source(xy, values, config, target)
    assert fused.sonar_target is not None
    assert math.dist((fused.x, fused.y), seep) <= min(1.0, math.dist((pah_only.x, pah_only.y), seep))
    assert fused.radius_m <= pah_only.radius_m
    # a fish school 20 m away with no PAH: the estimate stays with the PAH
    fish = SonarPrior.from_detections([(70.0 + rng.normal(0, 0.5), 28.0 + rng.normal(0, 0.5), 2.0)
                                       for _ in range(30)], config)
    misled = locate_source(xy, values, config, fish)
    assert misled.sonar_target is None and misled.detected
    assert math.dist((misled.x, misled.y), (pah_only.x, pah_only.y)) < 0.5


def steady_gaussian_readings(xy, seep, rng, peak=3.0):
    """A steady Gaussian plume flowing east, written apart from ``plume_shape``: 2 m wide at the
    seep, spreading as the square root of the distance, with 2 m of diffusion up the current."""
    x, y = xy[:, 0] - seep[0], xy[:, 1] - seep[1]
    width2 = 2.0**2 + 2 * 0.5 * np.maximum(x, 0.0)
    downstream = 2.0 / np.sqrt(width2) * np.exp(-np.maximum(x, 0.0) / 60.0 - 0.5 * y**2 / width2)
    upstream = np.exp(-0.5 * (x / 2.0) ** 2 - 0.5 * (y / 2.0) ** 2)
    return BACKGROUND + peak * np.where(x > 0, downstream, upstream) + rng.normal(0, NOISE, len(xy))


def test_a_target_up_the_current_of_clean_water_is_not_the_source_of_a_steady_plume():
    """A fish or the seabed 22 m up the current of a seep the sonar missed: the survey centred
    between them reads clean water on the lanes between the target and the plume's start, so the
    plume is not the target's (a steady plume is continuous from its source)."""
    rng = np.random.default_rng(4)
    seep = (70.0, 8.0)
    xy = mission((60.0, 8.0))
    values = steady_gaussian_readings(xy, seep, rng)
    config = SourceConfig(current_towards_deg=90.0)
    fish = SonarPrior.from_detections([(48.0 + rng.normal(0, 0.5), 8.0 + rng.normal(0, 0.5), 2.0)
                                       for _ in range(20)], config)
    estimate = locate_source(xy, values, config, fish)
    assert estimate.detected and estimate.sonar_target is None
    assert math.dist((estimate.x, estimate.y), seep) < 2.0


def test_a_steady_plume_the_pah_places_beyond_vuongs_test_is_not_a_targets_downstream_of_it():
    """A fish 14 m up the current of a seep the sonar missed, the survey between them: the
    plume's start lies within CONFIRM_CLOSE_M of the fish, so it looks like the fish's plume, but
    a steady plume the PAH places at its own source beyond Vuong's test against the fit held at
    the fish is not the fish's (seed 0's static fields 152 and 197: 24.9 and 11.7 m off)."""
    rng = np.random.default_rng(0)
    seep = (70.0, 8.0)
    xy = mission((63.0, 8.0), lane=5.0)
    values = steady_gaussian_readings(xy, seep, rng)
    config = SourceConfig()
    pah_only = locate_source(xy, values, config)
    assert pah_only.detected and math.dist((pah_only.x, pah_only.y), seep) < 2.0
    fish = SonarPrior.from_detections([(56.0 + rng.normal(0, 0.5), 8.0 + rng.normal(0, 0.5), 2.0)
                                       for _ in range(20)], config)
    estimate = locate_source(xy, values, config, fish)
    assert estimate.detected and estimate.sonar_target is None
    assert math.dist((estimate.x, estimate.y), seep) < 2.0


def patchy_readings(xy, seep, towards, rng, peak=6.0):
    """A plume whose water at the seep happens to be dim (x0.4) and a bright puff (x3) 15 m
    downstream: the brightest place is not the source."""
    along = np.cos(math.radians(towards)) * (xy[:, 1] - seep[1]) + np.sin(math.radians(towards)) * (xy[:, 0] - seep[0])
    across = np.cos(math.radians(towards)) * (xy[:, 0] - seep[0]) - np.sin(math.radians(towards)) * (xy[:, 1] - seep[1])
    dim = 1.0 - 0.6 * np.exp(-(along**2 + across**2) / (2 * 4.0**2))
    puff = 1.0 + 2.0 * np.exp(-((along - 15.0) ** 2 + across**2) / (2 * 4.0**2))
    excess = peak * plume_shape(xy[:, 0] - seep[0], xy[:, 1] - seep[1], towards, PlumeShape()) * dim * puff
    return BACKGROUND + excess + rng.normal(0, NOISE, len(xy))


def test_a_bright_puff_downstream_does_not_outvote_the_sonar():
    rng = np.random.default_rng(12)
    seep, towards = (70.0, 8.0), 90.0
    xy = mission((70.0, 8.0))
    values = patchy_readings(xy, seep, towards, rng)
    config = SourceConfig()
    pah_only = locate_source(xy, values, config)
    assert pah_only.detected and math.dist((pah_only.x, pah_only.y), seep) > 5.0  # the puff misleads the PAH
    assert pah_only.noise.patchiness > 0.1  # and the fit knows the plume is patchy
    target = SonarPrior.from_detections([(seep[0] + rng.normal(0, 0.5), seep[1] + rng.normal(0, 0.5), 1.0)
                                         for _ in range(15)], config)
    fused = locate_source(xy, values, config, target)
    assert fused.detected and fused.sonar_target is not None
    assert math.dist((fused.x, fused.y), seep) < 2.0  # where the sonar saw it, +- its 1 m


def test_a_weak_plume_at_a_sonar_target_is_sampled_and_without_it_is_not():
    rng = np.random.default_rng(21)
    seep, towards = (70.0, 8.0), 90.0
    xy = mission(seep)
    values = plume_readings(xy, seep, towards, rng, peak=0.25)  # under 2 noise levels
    config = SourceConfig()
    assert not locate_source(xy, values, config).detected  # the PAH alone: too weak to be sure
    target = SonarPrior.from_detections([(seep[0] + rng.normal(0, 0.5), seep[1] + rng.normal(0, 0.5), 1.0)
                                         for _ in range(15)], config)
    fused = locate_source(xy, values, config, target)  # bubbles there make a seep likely a priori
    assert fused.detected and math.dist((fused.x, fused.y), seep) < 1.0


def test_a_spike_far_from_the_plume_does_not_move_the_source():
    rng = np.random.default_rng(13)
    seep, towards = (70.0, 8.0), 45.0
    xy = mission((70.0, 8.0))
    values = plume_readings(xy, seep, towards, rng)
    clean = locate_source(xy, values)
    values[np.argmin(np.hypot(xy[:, 0] - 40.0, xy[:, 1] + 4.0))] += 30.0  # one reading, 60 sigmas: a spike
    spiked = locate_source(xy, values)
    assert spiked.detected and math.dist((spiked.x, spiked.y), (clean.x, clean.y)) < 0.3
    assert math.dist((spiked.x, spiked.y), seep) < 0.6


def test_detections_are_grouped_into_targets_with_their_scatter():
    config = SourceConfig(sonar_sd_m=0.5, sonar_group_m=5.0)
    prior = SonarPrior.from_detections([(0, 0, 1), (1, 0, 1), (0, 1, 1), (1, 1, 1), (30, 30, 2)], config)
    assert [(t.x, t.y, t.detections) for t in prior.targets] == [(0.5, 0.5, 4), (30.0, 30.0, 1)]
    assert prior.targets[0].sd_m == pytest.approx(math.sqrt(0.25 + 0.25 / 4))
    assert prior.targets[1].sd_m == pytest.approx(0.5)
    assert NO_SONAR.targets == [] and SonarPrior.from_detections([], config).miss == 1.0


def test_map_exports(tmp_path):
    rng = np.random.default_rng(11)
    fmap = FluorescenceMap()
    xy = mission((70.0, 8.0))
    for (x, y), value in zip(xy, plume_readings(xy, (70.0, 8.0), 90.0, rng)):
        fmap.add_pah(x, y, value, SURVEY)
    positions, values = fmap.pah_readings()
    sonar = SonarPrior.from_detections([(70.3, 8.1, 1.0)], SourceConfig())
    estimate = locate_source(positions, values, sonar=sonar)
    # the map (its second-seep layer a costly part) is made when first asked for, after the
    # waypoint is out, and once
    assert "map" not in vars(estimate)
    rows = list(csv.DictReader(save_csv(estimate, tmp_path / "map.csv").open()))
    assert "map" in vars(estimate) and estimate.map is estimate.map
    assert len(rows) == estimate.map.log_likelihood.size
    assert sum(int(r["observations"]) for r in rows) == estimate.observations
    assert sum(float(r["posterior"]) for r in rows) == pytest.approx(1.0, abs=1e-6)
    assert max(float(r["probability"]) for r in rows) == 1.0  # relative likelihood, 1 at the best cell
    best = max(rows, key=lambda r: float(r["posterior"]))
    assert math.dist((float(best["x_m"]), float(best["y_m"])), (estimate.x, estimate.y)) <= 2.0
    assert any(r["log_likelihood"] == "" for r in rows)  # far from any raised reading: not computed
    png = cv2.imread(str(save_png(estimate, tmp_path / "map.png", sonar.targets)))
    assert png is not None and png.shape[1] >= estimate.map.shape[1]


@pytest.mark.parametrize("field, value", [("bin_m", 0), ("prior_probability", 1.0), ("target_probability", 0.0),
                                          ("sonar_miss", 0.0),
                                          ("confidence", 1.0), ("directions", 0)])
def test_config_is_checked(field, value):
    with pytest.raises(ValueError, match=field):
        SourceConfig(**{field: value})


@pytest.mark.long   # many fits over many seeds: -m long
def test_the_90_percent_radius_holds_the_seep_on_the_models_own_fields():
    """On the model's own fields (random seep, current, shape and strength) the published radius
    holds the seep at least nine times in ten, and is metres, not the whole map. It is calibrated
    on the time-varying sea (RADIUS_SCALE), whose PAH-only waypoints need 4-5 times the radius the
    model's own plumes do, so here it is wider than it needs to be (about 11 m, median)."""
    rng = np.random.default_rng(14)
    held, radii = 0, []
    for _ in range(20):
        seep = (70.0 + rng.uniform(-4, 4), 8.0 + rng.uniform(-4, 4))
        shape = PlumeShape(rng.uniform(3, 9), rng.uniform(3, 9), rng.uniform(30, 100), rng.uniform(0.05, 0.3))
        xy = mission((70.0, 8.0))
        values = plume_readings(xy, seep, rng.uniform(0, 360), rng, peak=rng.uniform(0.5, 3.0), shape=shape)
        estimate = locate_source(xy, values)
        held += math.dist((estimate.x, estimate.y), seep) <= estimate.radius_m
        radii.append(estimate.radius_m)
    assert held >= 18 and np.median(radii) < 15.0
