"""The first version's per-cell map (the localisation benchmark's baseline) and the reading store:
background, evidence, smoothing, quality flags."""
from __future__ import annotations

import csv
import math

import cv2
import numpy as np
import pytest

from auvplume.probmap import (
    SEARCH,
    SURVEY,
    FluorescenceMap,
    MapConfig,
    QualityGate,
    estimate_background,
    logistic,
    reading_log_likelihood_ratio,
    smoothing_kernel,
)

BACKGROUND = 1.0
NOISE = 0.2


def plume(peak, amplitude=1.5, width=8.0):
    def concentration(x, y):
        return amplitude * np.exp(-((x - peak[0]) ** 2 + (y - peak[1]) ** 2) / (2 * width**2))

    return concentration


def lawnmower(centre, size=40.0, lane=6.0, step=1.5):
    """Readings positions of a lawnmower pattern (1.5 m/s at 1 Hz) centred on centre."""
    cx, cy = centre
    for y in np.arange(cy - size / 2, cy + size / 2 + 1e-9, lane):
        for x in np.arange(cx - size / 2, cx + size / 2 + 1e-9, step):
            yield float(x), float(y)


def search_lines(spacing=25.0, extent=100.0, step=1.5):
    for y in np.arange(-extent, extent + 1e-9, spacing):
        for x in np.arange(-extent, extent + 1e-9, step):
            yield float(x), float(y)


def survey_map(rng, concentration, config=None, survey_centre=(30.0, -15.0)):
    fmap = FluorescenceMap(config)
    for phase, positions in ((SEARCH, search_lines()), (SURVEY, lawnmower(survey_centre))):
        for x, y in positions:
            fmap.add_pah(x, y, BACKGROUND + concentration(x, y) + rng.normal(0, NOISE), phase)
    return fmap


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_sample_waypoint_within_one_cell_of_the_plume_peak(seed):
    rng = np.random.default_rng(seed)
    peak = (30.0 + rng.uniform(-8, 8), -15.0 + rng.uniform(-8, 8))
    fmap = survey_map(rng, plume(peak))
    result = fmap.compute()
    found = result.most_probable(fmap.config.min_probability)
    assert found is not None
    x, y, probability = found
    assert probability >= 0.9
    cell = fmap.config.cell_size_m
    assert abs(x - peak[0]) <= cell and abs(y - peak[1]) <= cell


def test_weak_plume_two_and_a_half_noise_levels_high_is_still_found():
    rng = np.random.default_rng(7)
    peak = (33.0, -11.0)
    fmap = survey_map(rng, plume(peak, amplitude=NOISE * 2.5))
    x, y, _ = fmap.compute().most_probable(0.9)
    assert math.hypot(x - peak[0], y - peak[1]) <= 1.5 * fmap.config.cell_size_m


@pytest.mark.parametrize("seed", range(5))
def test_flat_noisy_field_has_no_cell_above_the_minimum_probability(seed):
    rng = np.random.default_rng(seed)
    fmap = survey_map(rng, lambda x, y: 0.0)
    result = fmap.compute()
    assert result.most_probable(fmap.config.min_probability) is None
    assert result.probability.max() < 0.5


def test_constant_readings_give_no_sample_cell():
    fmap = FluorescenceMap()
    for x, y in lawnmower((0, 0)):
        fmap.add_pah(x, y, 0.42, SURVEY)
    result = fmap.compute()
    assert result.background.noise == fmap.config.min_noise
    assert result.most_probable(0.9) is None


def test_without_smoothing_one_spike_is_believed_with_smoothing_it_is_not():
    rng = np.random.default_rng(4)
    positions = list(lawnmower((0, 0)))
    values = BACKGROUND + rng.normal(0, NOISE, len(positions))
    spike = len(positions) // 2
    values[spike] = BACKGROUND + 12 * NOISE

    def build(smoothing_m):
        fmap = FluorescenceMap(MapConfig(smoothing_m=smoothing_m))
        for (x, y), value in zip(positions, values):
            fmap.add_pah(x, y, value, SURVEY)
        return fmap.compute()

    assert build(0.0).most_probable(0.9) is not None
    assert build(5.0).most_probable(0.9) is None


def test_background_is_robust_to_a_plume_minority():
    rng = np.random.default_rng(5)
    values = np.concatenate([rng.normal(2.0, 0.1, 700), rng.uniform(3.0, 20.0, 300)])
    level, noise = estimate_background(values, min_noise=1e-3)
    assert level == pytest.approx(2.0, abs=0.1)
    assert 0.1 <= noise < 0.2  # a one-sided 30 % tail widens the MAD, less than twofold


def test_background_prefers_search_readings_when_there_are_enough():
    fmap = FluorescenceMap(MapConfig(min_background_readings=10))
    for i in range(10):
        fmap.add_pah(i, 0, 1.0 + 0.01 * i, SEARCH)
    for i in range(30):
        fmap.add_pah(i, 5, 9.0, SURVEY)
    background = fmap.background()
    assert (background.phase, background.count) == ("search", 10)
    assert background.level == pytest.approx(1.045)
    few = FluorescenceMap(MapConfig(min_background_readings=11))
    for i in range(10):
        few.add_pah(i, 0, 1.0, SEARCH)
    few.add_pah(0, 5, 3.0, SURVEY)
    assert few.background().phase == "all"


def test_log_likelihood_ratio_changes_sign_half_way_to_the_plume_level():
    k = 3.0
    assert reading_log_likelihood_ratio(np.array([k / 2]), k)[0] == pytest.approx(0.0)
    assert reading_log_likelihood_ratio(np.array([0.0]), k)[0] == pytest.approx(-4.5)
    assert reading_log_likelihood_ratio(np.array([k]), k)[0] == pytest.approx(4.5)


def test_smoothing_kernel_peaks_at_one_and_can_be_off():
    kernel = smoothing_kernel(5.0, 5.0)
    assert len(kernel) == 7 and kernel[3] == 1.0 and kernel[0] == pytest.approx(math.exp(-4.5))
    assert smoothing_kernel(0.0, 5.0).tolist() == [1.0]


def test_logistic_does_not_overflow():
    assert logistic(np.array([-1e6, 0.0, 1e6])).tolist() == [0.0, 0.5, 1.0]


def test_readings_of_one_phase():
    fmap = FluorescenceMap()
    assert len(fmap.pah_readings(SEARCH)[1]) == 0 and fmap.compute() is None
    fmap.add_pah(1, 2, 5.0, SEARCH, 10.0)
    fmap.add_pah(5, 6, 99.0, SURVEY, 11.0)
    fmap.add_pah(3, 4, 7.0, SEARCH, 12.0)
    xy, values = fmap.pah_readings(SEARCH)
    assert xy.tolist() == [[1, 2], [3, 4]] and values.tolist() == [5.0, 7.0]
    assert fmap.pah_times(SEARCH).tolist() == [10.0, 12.0] and fmap.pah_times(SURVEY).tolist() == [11.0]
    assert fmap.pah_readings()[1].tolist() == [5.0, 99.0, 7.0]


def test_bad_readings_are_refused():
    fmap = FluorescenceMap()
    with pytest.raises(ValueError):
        fmap.add_pah(0, 0, math.nan, SEARCH)
    with pytest.raises(ValueError):
        fmap.add_pah(0, 0, 1.0, "diving")
    assert fmap.num_readings == 0


@pytest.mark.parametrize(
    "field, value", [("cell_size_m", 0), ("prior_probability", 1.0), ("min_probability", 0), ("smoothing_m", -1)]
)
def test_config_is_checked(field, value):
    with pytest.raises(ValueError, match=field):
        MapConfig(**{field: value})


def test_grid_is_aligned_to_the_local_origin():
    fmap = FluorescenceMap(MapConfig(cell_size_m=4.0, smoothing_m=0.0))
    fmap.add_pah(-0.5, 9.0, 1.0, SEARCH)
    fmap.add_pah(7.9, 0.1, 1.0, SEARCH)
    result = fmap.compute()
    assert (result.x0, result.y0, result.shape) == (-4.0, 0.0, (3, 3))
    assert result.counts[2, 0] == 1 and result.counts[0, 2] == 1
    assert result.cell_centre(2, 0) == (-2.0, 10.0)


class TestQualityGate:
    def test_flag_before_the_reading_rejects_it(self):
        gate = QualityGate(tolerance_s=0.5)
        gate.add_flag(10.0, 4)
        gate.add_reading(10.0, 1.0, "a")
        assert gate.release(now=10.2) == []  # still waiting
        assert gate.release(now=10.5) == []
        assert (gate.rejected, gate.accepted) == (1, 0)

    def test_flag_arriving_just_after_the_reading_applies_to_it(self):
        gate = QualityGate(tolerance_s=0.5)
        gate.add_reading(10.0, 1.0, "a")
        gate.add_flag(10.1, 1)
        gate.add_reading(11.0, 2.0, "b")
        gate.add_flag(11.05, 0)
        assert gate.release(now=20.0) == [(11.0, 2.0, "b")]
        assert (gate.rejected, gate.accepted) == (1, 1)

    def test_flag_later_than_the_tolerance_does_not_apply(self):
        gate = QualityGate(tolerance_s=0.5)
        gate.add_flag(9.0, 0)
        gate.add_reading(10.0, 1.0, None)
        gate.add_flag(11.0, 8)
        assert gate.release() == [(10.0, 1.0, None)]

    def test_closely_spaced_readings_take_their_own_flag(self):
        gate = QualityGate(tolerance_s=0.5)
        for i in range(20):
            t = 100.0 + 0.01 * i
            if i % 2:
                gate.add_reading(t, float(i), None)
                gate.add_flag(t, i % 4 == 1)  # flag after the reading for odd i
            else:
                gate.add_flag(t, 0)
                gate.add_reading(t, float(i), None)
        kept = [value for _, value, _ in gate.release()]
        assert kept == [float(i) for i in range(20) if i % 4 != 1]

    def test_mask_selects_the_bits_that_count(self):
        gate = QualityGate(tolerance_s=0.0, mask=0b1)
        gate.add_flag(0.0, 0b100)
        gate.add_reading(1.0, 5.0, None)
        gate.add_flag(2.0, 0b101)
        gate.add_reading(3.0, 6.0, None)
        assert gate.release() == [(1.0, 5.0, None)]

    def test_no_flag_ever_means_accepted_and_bad_flags_mean_rejected(self):
        gate = QualityGate()
        gate.add_reading(1.0, 5.0, None)
        assert len(gate.release()) == 1
        gate.add_flag(2.0, math.nan)
        gate.add_reading(2.0, 5.0, None)
        assert gate.release() == [] and gate.rejected == 1

    def test_flagged_spikes_never_reach_the_map(self):
        rng = np.random.default_rng(2)
        gate = QualityGate(tolerance_s=0.25)
        t = 0.0
        for x, y in lawnmower((0.0, 0.0)):
            t += 1.0
            spike = abs(x - 5) < 8 and abs(y - 2) < 8  # ADC clipping over one patch
            gate.add_flag(t, 1 if spike else 0)
            gate.add_reading(t, 50.0 if spike else BACKGROUND + rng.normal(0, NOISE), (x, y))
        fmap = FluorescenceMap()
        for _, value, (x, y) in gate.release():
            fmap.add_pah(x, y, value, SURVEY)
        assert gate.rejected > 10
        assert fmap.num_readings == gate.accepted
        assert fmap.compute().most_probable(0.9) is None

    def test_old_flags_are_forgotten(self):
        gate = QualityGate(tolerance_s=0.5)
        for i in range(1000):
            gate.add_flag(float(i), 0)
            gate.add_reading(float(i), 1.0, None)
            gate.release(now=float(i))
        assert len(gate._flags) < 5 and gate.pending == 1


def test_background_ignores_a_plume_tail_in_the_search_readings():
    """A third of the search along a plume's tail must not inflate the noise estimate."""
    from auvplume.probmap.model import estimate_background

    rng = np.random.default_rng(5)
    background = rng.normal(1.0, 0.15, 600)
    tail = 1.0 + rng.uniform(0.5, 4.0, 300) + rng.normal(0.0, 0.15, 300)
    level, noise = estimate_background(np.concatenate([background, tail]), min_noise=0.01)
    assert level == pytest.approx(1.0, abs=0.05)
    assert noise == pytest.approx(0.15, rel=0.25)
