"""The compiled likelihood (``auvplume.probmap._likelihood``) against its numpy transcription
(benchmarks/numpy_likelihood.py, the estimate's likelihood until round 15): the same ratios,
residuals and variances, on plumes with and without patchiness, near and far from the readings."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from auvplume.probmap import fit
from auvplume.probmap._likelihood import plume_gains, plume_rows
from auvplume.probmap.fit import NoiseModel, Observations
from auvplume.probmap.plume import PlumeShape

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import numpy_likelihood  # noqa: E402

SHAPE = PlumeShape(5.0, 3.0, 70.0, 0.12)


def _survey(seed: int = 0, n: int = 400):
    """Observations over a 100 m box with a plume from (40, 55) towards 60 degrees in them."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 100.0, (n, 2))
    dx, dy = xy[:, 0] - 40.0, xy[:, 1] - 55.0
    along = dx * np.sin(np.radians(60.0)) + dy * np.cos(np.radians(60.0))
    across = dx * np.cos(np.radians(60.0)) - dy * np.sin(np.radians(60.0))
    excess = np.where(along > 0, 3.0 * np.exp(-along / 40.0 - across**2 / 72.0), 0.0) * rng.uniform(0.0, 2.0, n)
    return xy, 1.0 + excess + rng.normal(0.0, 0.1, n)


@pytest.mark.parametrize("patchiness", [0.0, 0.8])
def test_the_kernels_ratios_are_the_numpy_ones(patchiness):
    xy, values = _survey()
    candidates = np.vstack([np.random.default_rng(1).uniform(-20.0, 120.0, (300, 2)), [[40.0, 55.0], [900.0, 900.0]]])
    towards = np.array([0.0, 55.0, 60.0, 200.0])
    centred = values - values.mean()
    compiled, reference = (np.zeros((len(towards), len(candidates))) for _ in range(2))
    arguments = (SHAPE.width_m, SHAPE.upstream_m, SHAPE.decay_m, SHAPE.spread_per_m, 0.1, patchiness, 1.7)
    plume_gains(candidates, xy, centred, towards, *arguments, compiled, 0, len(candidates))
    numpy_likelihood.plume_gains(candidates, xy, centred, towards, *arguments, reference, 0, len(candidates))
    # float64 offsets against float32 ones: equal to a part in 1e5 of the survey's largest ratio
    assert np.abs(compiled - reference).max() <= 1e-5 * np.abs(reference).max()
    best = candidates[np.argmax(compiled[2])]
    assert np.hypot(*(best - [40.0, 55.0])) < 10 and compiled[2].max() > 100  # the source, the right way
    assert compiled[:2, -1] == pytest.approx(0.0, abs=1e-12)  # a kilometre off, flowing away: no plume read


def test_the_kernel_fills_only_its_block_and_the_threads_share_them():
    xy, values = _survey(2)
    candidates = np.random.default_rng(3).uniform(0.0, 100.0, (101, 2))
    towards = np.array([30.0, 60.0])
    out = np.full((2, 101), np.nan)
    plume_gains(candidates, xy, values - values.mean(), towards, 5.0, 3.0, 70.0, 0.12, 0.1, 0.5, 1.0, out, 10, 20)
    assert np.isfinite(out[:, 10:20]).all() and np.isnan(out[:, :10]).all() and np.isnan(out[:, 20:]).all()
    obs = Observations(xy, values, np.ones(len(values)))
    noise = NoiseModel(0.1, 0.5)
    threaded = fit.gains(candidates, obs, towards, SHAPE, noise)
    workers, fit.WORKERS = fit.WORKERS, 1
    try:
        single = fit.gains(candidates, obs, towards, SHAPE, noise)
    finally:
        fit.WORKERS = workers
    np.testing.assert_array_equal(threaded, single)


def test_the_kernels_rows_are_the_numpy_ones():
    xy, values = _survey(4)
    rows = np.array([
        # x, y, current (radians), log width, log upstream, log decay, spread, log sigma, patchiness
        [40.0, 55.0, np.radians(60.0), np.log(5.0), np.log(3.0), np.log(70.0), 0.12, np.log(0.1), 0.0],
        [40.0, 55.0, np.radians(60.0), np.log(5.0), np.log(3.0), np.log(70.0), 0.12, np.log(0.1), 0.9],
        [42.0, 50.0, np.radians(75.0), np.log(8.0), np.log(6.0), np.log(30.0), 0.0, np.log(0.3), 2.5],
        [500.0, 500.0, 0.0, np.log(5.0), np.log(3.0), np.log(70.0), 0.12, np.log(0.1), 0.4],
    ])
    for got, expected in zip(plume_rows(xy, values, rows), numpy_likelihood.plume_rows(xy, values, rows[:1])):
        np.testing.assert_allclose(got[:1], expected, rtol=1e-9, atol=1e-12)  # no patchiness in any row
    residual, variance, strength, background = plume_rows(xy, values, rows)
    reference = numpy_likelihood.plume_rows(xy, values, rows)
    for got, expected in zip((residual, variance, strength, background), reference):
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    assert strength[3] == 0.0 and background[3] == pytest.approx(values.mean())  # no plume reaches the survey
    assert (variance[1] >= 0.01 - 1e-15).all() and variance[1].max() > 0.02  # patchiness widens the plume's


def test_a_survey_of_no_observations_beside_the_plume_gains_nothing_and_breaks_nothing():
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    values = np.array([1.0, 1.0, 1.0])
    out = np.zeros((1, 1))
    plume_gains(np.array([[0.5, 0.5]]), xy, values - values.mean(), np.array([0.0]), 5.0, 3.0, 70.0, 0.1, 0.1,
                0.5, 1.0, out, 0, 1)
    assert out[0, 0] == pytest.approx(0.0, abs=1e-12)  # a flat survey: no ratio either way
    residual, variance, strength, _ = plume_rows(xy, values, np.array([[0.5, 0.5, 0.0, 1.6, 1.1, 4.2, 0.1, -2.3, 0.5]]))
    assert strength[0] == 0.0 and np.allclose(residual, 0.0) and np.allclose(variance, np.exp(-4.6))
