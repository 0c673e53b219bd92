"""The simulated sea behaves as a real seep plume does: intermittent, mostly downstream, thinning
with distance, the same for a seed; the fluorometer lags; bad settings are refused by name.

Statistics are judged on the field's samples (time means, centroids, regressions), never with
the model's own formulas."""
import dataclasses
import math

import numpy as np
import pytest

from auvplume.sim.sea import (ADC_CLIPPING, LOW_SIGNAL, SAMPLING_ERROR, CurrentMeter, LaggedFluorometer, PuffPlume,
                              SeaConfig, sample_along)

CALM = dict(current_turn_deg_per_h=0.0, meander_speed=0.0, puff_diffusivity_m2_s=0.0, burst_off_s=0.0, heave_m=0.0)


def unit(deg):
    return np.array([math.sin(math.radians(deg)), math.cos(math.radians(deg))])


def series_at(plume, x, y, depth, times):
    out = []
    for t in times:
        plume.advance(t)
        out.append(float(plume.excess(x, y, depth)))
    return np.array(out)


def test_a_seed_gives_the_same_sea_however_it_is_advanced():
    cfg = SeaConfig(seep_x=0.0, seep_y=0.0)
    xs, ys = np.meshgrid(np.arange(-20.0, 120.0, 3.0), np.arange(-40.0, 40.0, 3.0))
    fields = []
    for step in (1.0, 7.0, 1200.0):
        plume = PuffPlume(cfg, seed=3)
        for t in [*np.arange(step, 1200.0, step), 1200.0]:
            plume.advance(t)
        fields.append(plume.excess(xs, ys, cfg.layer_depth_m))
    assert fields[0].max() > 0.5
    np.testing.assert_allclose(fields[1], fields[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fields[2], fields[0], rtol=1e-12, atol=1e-12)
    other = PuffPlume(cfg, seed=4)
    other.advance(1200.0)
    assert np.abs(other.excess(xs, ys, cfg.layer_depth_m) - fields[0]).max() > 0.5


def test_sample_along_is_the_field_at_each_sample_time():
    cfg = SeaConfig(seep_x=50.0, seep_y=0.0)
    t = np.arange(0.0, 400.0)
    x, y = 1.5 * t - 100.0, 3.0 * np.sin(t / 20.0)
    exact = LaggedFluorometer(response_s=0.0, noise_qsu=0.0, error_rate=0.0)
    values, flags = sample_along(PuffPlume(cfg, seed=5), exact, t, x, y, 30.0)
    plume = PuffPlume(cfg, seed=5)
    one_by_one = []
    for ti, xi, yi in zip(t, x, y):
        plume.advance(ti)
        one_by_one.append(float(plume.excess(xi, yi, 30.0) + plume.background(xi, yi)))
    assert max(one_by_one) > 1.5            # background 1: the track crossed the plume
    np.testing.assert_allclose(values, one_by_one, atol=1e-4)    # puffs beyond 5 radii are cut
    assert not flags.any()


def test_mean_plume_lies_downstream_and_thins_with_distance():
    cfg = SeaConfig(seep_x=10.0, seep_y=-5.0, current_towards_deg=45.0, current_turn_deg_per_h=0.0)
    plume = PuffPlume(cfg, seed=1)
    xs, ys = np.meshgrid(np.arange(-90.0, 111.0, 5.0) + 10.0, np.arange(-100.0, 101.0, 5.0) - 5.0)
    mean = np.zeros_like(xs)
    times = np.arange(900.0, 4500.0, 40.0)
    for t in times:
        plume.advance(t)
        mean += plume.excess(xs, ys, cfg.layer_depth_m) / len(times)
    along, across = unit(45.0), unit(135.0)
    rel = np.stack([xs - 10.0, ys + 5.0], axis=-1)
    centroid = (rel * mean[..., None]).sum(axis=(0, 1)) / mean.sum()
    assert centroid @ along > 5.0
    assert centroid @ along > 3 * abs(centroid @ across)
    upstream = (rel @ along < -10.0)
    downstream = (rel @ along > 10.0)
    assert mean[downstream].sum() > 50 * mean[upstream].sum()
    profile = []
    for distance in (5.0, 20.0, 40.0, 80.0):
        ring = np.abs(np.hypot(rel[..., 0], rel[..., 1]) - distance) < 4.0
        profile.append(mean[ring & (rel @ along > 0)].max())
    assert all(a > b for a, b in zip(profile, profile[1:])), profile


def test_the_plume_is_intermittent_and_a_calm_one_is_not():
    cfg = SeaConfig(seep_x=0.0, seep_y=0.0, current_towards_deg=90.0)
    times = np.arange(600.0, 4200.0, 2.0)
    point = (30.0, 0.0, cfg.layer_depth_m)
    gusty = series_at(PuffPlume(cfg, seed=2), *point, times)
    calm = series_at(PuffPlume(dataclasses.replace(cfg, **CALM), seed=2), *point, times)
    assert (gusty < 0.1 * gusty.mean()).mean() > 0.1      # often nothing there
    assert gusty.max() > 4 * gusty.mean()                  # and sometimes a lot
    assert calm.std() < 0.05 * calm.mean()
    seep = (0.0, 0.0, cfg.layer_depth_m)
    bursts = series_at(PuffPlume(cfg, seed=2), *seep, times)
    steady = series_at(PuffPlume(dataclasses.replace(cfg, burst_off_s=0.0), seed=2), *seep, times)
    assert (bursts < 0.1 * bursts.mean()).mean() > 0.15    # pauses between bursts at the source
    assert (steady < 0.1 * steady.mean()).mean() < 0.02


def test_source_qsu_is_the_mean_at_a_steadily_releasing_seep():
    cfg = SeaConfig(seep_x=0.0, seep_y=0.0, source_qsu=5.0, **CALM)
    at_seep = series_at(PuffPlume(cfg, seed=0), 0.0, 0.0, cfg.layer_depth_m, np.arange(4200.0, 4800.0, 3.7))
    assert at_seep.mean() == pytest.approx(5.0, rel=0.05)


def test_no_seep_no_excess_and_the_gradient_is_what_the_readings_show():
    cfg = SeaConfig(source_qsu=0.0, background_qsu=2.0, gradient_qsu_per_100m=1.5, gradient_towards_deg=30.0)
    t = np.arange(0.0, 600.0)
    x, y = 100.0 * np.cos(t / 100.0), 0.5 * t - 150.0        # a curving track
    plume = PuffPlume(cfg, seed=0)
    values, _ = sample_along(plume, LaggedFluorometer(seed=1), t, x, y, 30.0)
    assert not plume.excess(x, y, 30.0).any()
    design = np.column_stack([x, y, np.ones_like(x)])
    (gx, gy, at_origin), *_ = np.linalg.lstsq(design, values, rcond=None)
    assert 100 * math.hypot(gx, gy) == pytest.approx(1.5, rel=0.1)
    assert math.degrees(math.atan2(gx, gy)) == pytest.approx(30.0, abs=5.0)
    assert at_origin == pytest.approx(2.0, abs=0.1)


@pytest.mark.parametrize("response_s", [2.0, 5.0])
def test_the_reading_lags_the_field_by_the_response_time(response_s):
    """Crossing the plume at 1.5 m/s, the raised readings come response_s later (their centroid in
    time), i.e. 1.5 x response_s metres further along the track than the water that raised them."""
    cfg = SeaConfig(seep_x=0.0, seep_y=0.0, current_towards_deg=90.0, heave_m=0.0)
    plume = PuffPlume(cfg, seed=7)
    plume.advance(900.0)
    t = 900.0 + np.arange(0.0, 80.0)
    x, y = np.full(len(t), 12.0), 1.5 * (t - t[0]) - 60.0       # northwards across, 12 m downstream
    truth = np.array([float(plume.excess_at([ti], [xi], [yi], [30.0])[0]) for ti, xi, yi in zip(t, x, y)])
    sensor = LaggedFluorometer(response_s=response_s, noise_qsu=0.0, error_rate=0.0)
    values, _ = sample_along(plume, sensor, t, x, y, 30.0)
    raised = values - cfg.background_qsu
    assert truth.max() > 1.0 and truth[[0, -1]].max() < 0.01 * truth.max()
    delay = (t * raised).sum() / raised.sum() - (t * truth).sum() / truth.sum()
    assert delay == pytest.approx(response_s, abs=0.2)
    assert 1.5 * delay == pytest.approx(1.5 * response_s, abs=0.3)
    assert raised.max() < truth.max()                       # a lagging sensor smooths the peaks


def test_readings_are_noisy_seeded_and_flagged():
    a, b = LaggedFluorometer(seed=3), LaggedFluorometer(seed=3)
    first = [a.read(1.0, float(t)) for t in range(2000)]
    assert first == [b.read(1.0, float(t)) for t in range(2000)]
    values = np.array([v for v, _ in first])
    flags = np.array([f for _, f in first])
    assert values.std() == pytest.approx(0.15, rel=0.1)
    assert (flags & SAMPLING_ERROR).astype(bool).mean() == pytest.approx(0.01, abs=0.006)
    clipping = LaggedFluorometer(noise_qsu=0.0, error_rate=0.0, clip_qsu=50.0)
    assert clipping.read(80.0, 0.0)[1] == ADC_CLIPPING
    assert clipping.read(0.0, 100.0)[1] == 0                  # still coming down
    assert clipping.read(0.0, 200.0)[1] == LOW_SIGNAL


@pytest.mark.parametrize("name, value", [("current_speed", -0.1), ("puff_radius_m", 0.0), ("decay_s", math.nan),
                                         ("burst_on_s", math.inf), ("layer_thickness_m", 0.0), ("step_s", 60.0)])
def test_bad_settings_are_refused_by_name(name, value):
    with pytest.raises(ValueError, match=f"SeaConfig.{name} = "):
        SeaConfig(**{name: value})


def test_bad_times_are_refused():
    plume = PuffPlume(SeaConfig(), seed=0)
    plume.advance(100.0)
    with pytest.raises(ValueError, match="before"):
        plume.advance(50.0)
    with pytest.raises(ValueError, match="non-decreasing"):
        sample_along(plume, LaggedFluorometer(), [200.0, 150.0], [0.0, 0.0], [0.0, 0.0], 30.0)
    with pytest.raises(ValueError, match="not finite"):
        sample_along(plume, LaggedFluorometer(), [200.0, math.nan], 0.0, 0.0, 30.0)
    sensor = LaggedFluorometer()
    sensor.read(1.0, 10.0)
    with pytest.raises(ValueError, match="before"):
        sensor.read(1.0, 9.0)
    with pytest.raises(ValueError, match="response_s"):
        LaggedFluorometer(response_s=-1.0)


def test_the_layer_heaves_by_its_rms_over_its_correlation_time():
    cfg = SeaConfig(heave_m=3.0, heave_time_s=200.0)
    plume = PuffPlume(cfg, seed=4)
    depth = []
    for chunk in np.split(np.arange(0.0, 40000.0, 20.0), 40):
        plume.advance(chunk[0])
        depth.extend(plume.layer_depth(chunk))
    anomaly = np.array(depth) - np.mean(depth)
    assert anomaly.std() == pytest.approx(3.0, rel=0.15)
    lag = 10                                                   # 200 s
    correlation = np.corrcoef(anomaly[:-lag], anomaly[lag:])[0, 1]
    assert correlation == pytest.approx(math.exp(-1), abs=0.1)


def test_the_plume_turns_with_the_current():
    cfg = SeaConfig(seep_x=0.0, seep_y=0.0, current_towards_deg=90.0, current_turn_deg_per_h=40.0,
                    meander_speed=0.0, burst_off_s=0.0, heave_m=0.0)
    plume = PuffPlume(cfg, seed=0)
    xs, ys = np.meshgrid(np.arange(-40.0, 41.0, 2.0), np.arange(-40.0, 41.0, 2.0))

    def bearing():
        field = plume.excess(xs, ys, cfg.layer_depth_m) * (np.hypot(xs, ys) < 20.0)
        return math.degrees(math.atan2((field * xs).sum(), (field * ys).sum()))

    first = bearing()
    plume.advance(3600.0)
    assert first == pytest.approx(90.0, abs=6.0)
    assert bearing() - first == pytest.approx(40.0, abs=6.0)


def test_the_flow_is_the_mean_current_plus_a_meander_of_its_rms():
    cfg = SeaConfig(current_towards_deg=30.0, current_speed=0.2, current_turn_deg_per_h=0.0, meander_speed=0.05,
                    meander_time_s=120.0)
    plume = PuffPlume(cfg, seed=6)
    flows = []
    for start in np.arange(0.0, 36000.0, 600.0):
        plume.advance(start)
        flows.append(plume.flow(start + np.arange(0.0, 600.0, 10.0)))
    flows = np.concatenate(flows)
    np.testing.assert_allclose(flows.mean(axis=0), 0.2 * unit(30.0), atol=0.01)
    assert flows.std(axis=0) == pytest.approx([0.05, 0.05], rel=0.15)
    # and the puffs go with it
    plume.advance(36000.0)
    xs, ys = np.meshgrid(np.arange(-40.0, 41.0, 2.0) + cfg.seep_x, np.arange(-40.0, 41.0, 2.0) + cfg.seep_y)
    field = plume.excess(xs, ys, cfg.layer_depth_m)
    centroid = np.array([(field * (xs - cfg.seep_x)).sum(), (field * (ys - cfg.seep_y)).sum()]) / field.sum()
    assert math.degrees(math.atan2(*centroid)) == pytest.approx(30.0, abs=30.0)


def test_the_current_meter_turns_biases_and_blurs_the_flow_by_its_spreads():
    flow = np.tile([0.0, 0.2], (4000, 1))  # north at 0.2 m/s
    plain = CurrentMeter(noise_m_s=0.03, bias_m_s=0.0, heading_error_deg=0.0, seed=1).measure(flow)
    np.testing.assert_allclose(plain.mean(axis=0), [0.0, 0.2], atol=0.003)
    assert plain.std(axis=0) == pytest.approx([0.03, 0.03], rel=0.1)
    # per mission: a compass error turns the whole flow, a bias shifts it
    bearings = [math.degrees(math.atan2(*CurrentMeter(noise_m_s=0.0, bias_m_s=0.0, heading_error_deg=10.0,
                                                      seed=s).measure(flow[:1])[0])) for s in range(400)]
    assert np.std(bearings) == pytest.approx(10.0, rel=0.15)
    shifts = [CurrentMeter(noise_m_s=0.0, bias_m_s=0.01, heading_error_deg=0.0, seed=s).measure(flow[:1])[0]
              - flow[0] for s in range(400)]
    assert np.std(shifts, axis=0) == pytest.approx([0.01, 0.01], rel=0.15)
