"""benchmarks/particle_sea.py, the second sea the localisation benchmark checks its figures on:
the physics it claims (a plume downstream, a divergence-free meander of the asked rms, bursts,
decay, the scaling of its source), and that auvplume.sim.sea's sampling reads it."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from particle_sea import ParticlePlume  # noqa: E402

from auvplume.sim.sea import LaggedFluorometer, SeaConfig, sample_along  # noqa: E402

STEADY = dict(seep_x=0.0, seep_y=0.0, current_towards_deg=90.0, current_speed=0.1, current_turn_deg_per_h=0.0,
              meander_speed=0.0, burst_off_s=0.0, heave_m=0.0, source_qsu=10.0)


def _mean_excess(plume, x, y, times, depth=30.0):
    return float(np.mean([plume.excess_at([t], [x], [y], [depth])[0] for t in times]))


def _steady_means(x_points, thickness_m):
    means = []
    for x in x_points:  # each point in its own plume of the same seed: a sample steps the particles
        plume = ParticlePlume(SeaConfig(**STEADY, layer_thickness_m=thickness_m), seed=1)
        plume.advance(600.0)
        means.append(_mean_excess(plume, x, 0.0, np.arange(600.0, 1000.0, 2.0)))
    return means


@pytest.mark.parametrize("thickness_m", [0.3, 12.0])
def test_a_steady_release_makes_its_source_level_at_the_seep_and_lies_downstream(thickness_m):
    at_seep, downstream, upstream = _steady_means([0.0, 5.0, -5.0], thickness_m)
    assert 0.6 * 10.0 < at_seep < 1.4 * 10.0  # source_qsu, as the puff sea means it
    assert downstream > at_seep  # the whole line's level, not its end's
    assert upstream < 0.01 * at_seep


def test_the_meander_is_divergence_free_with_the_asked_rms_speed():
    plume = ParticlePlume(SeaConfig(**{**STEADY, "meander_speed": 0.06}), seed=2)
    rng = np.random.default_rng(0)
    points = rng.uniform(-500, 500, (4000, 2))
    speeds = np.concatenate([plume._meander(points, t) for t in (0.0, 500.0, 2000.0)])
    assert math.sqrt(np.mean(np.sum(speeds**2, axis=1))) == pytest.approx(0.06, rel=0.2)
    h = 1e-3  # the divergence by central differences, against the speeds themselves
    du = plume._meander(points + [h, 0], 0.0)[:, 0] - plume._meander(points - [h, 0], 0.0)[:, 0]
    dv = plume._meander(points + [0, h], 0.0)[:, 1] - plume._meander(points - [0, h], 0.0)[:, 1]
    assert np.max(np.abs(du + dv)) / (2 * h) < 1e-6 * np.max(np.abs(du)) / (2 * h) + 1e-9


def test_a_bursty_seep_leaves_gaps_a_continuous_one_does_not():
    def near_seep_over_time(burst):
        plume = ParticlePlume(SeaConfig(**{**STEADY, **burst}), seed=3)
        plume.advance(300.0)
        return np.array([plume.excess_at([t], [1.0], [0.0], [30.0])[0] for t in np.arange(300.0, 900.0, 2.0)])

    continuous = near_seep_over_time({"burst_off_s": 0.0})
    bursty = near_seep_over_time({"burst_on_s": 10.0, "burst_off_s": 80.0})
    assert np.mean(continuous < 0.05 * continuous.mean()) < 0.05
    assert np.mean(bursty < 0.05 * continuous.mean()) > 0.4


def test_the_particles_mass_decays():
    def far_level(decay_s):
        plume = ParticlePlume(SeaConfig(**STEADY, decay_s=decay_s), seed=4)
        plume.advance(900.0)
        return _mean_excess(plume, 40.0, 0.0, np.arange(900.0, 1100.0, 2.0))

    # 400 s of travel to 40 m: e^-4 of the mass with a 100 s decay, most of it with 10^4 s
    assert far_level(100.0) < 0.1 * far_level(1e4)


def test_the_same_seed_reads_the_same_sea_through_sample_along():
    def readings(seed):
        cfg = SeaConfig(**{**STEADY, "meander_speed": 0.01, "burst_on_s": 60.0, "burst_off_s": 20.0})
        plume = ParticlePlume(cfg, seed=seed)
        plume.advance(600.0)
        t = 600.0 + np.arange(120.0)
        x = np.linspace(-20.0, 40.0, len(t))
        return sample_along(plume, LaggedFluorometer(response_s=3.0, noise_qsu=0.05, seed=0), t, x,
                            np.zeros_like(t), 30.0)

    values, flags = readings(5)
    again, _ = readings(5)
    other, _ = readings(6)
    assert np.array_equal(values, again) and not np.array_equal(values, other)
    assert values.max() > 1.0 + 10 * 0.05  # the plume read above the background (1 QSU) and its noise


def test_time_does_not_go_back():
    plume = ParticlePlume(SeaConfig(**STEADY), seed=0)
    plume.advance(10.0)
    with pytest.raises(ValueError, match="before the plume"):
        plume.advance(5.0)
    with pytest.raises(ValueError, match="before the plume"):
        plume.excess_at([4.0], [0.0], [0.0], [30.0])
