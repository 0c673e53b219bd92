"""The simulated seep plume peaks at the seep, drifts downstream, and the sensor flags bad data."""
import numpy as np
import pytest

from auvplume.sim.fluorometer import ADC_CLIPPING, LOW_SIGNAL, PlumeField, UviLuxSimulator


def test_field_peaks_at_the_seep_and_drifts_downstream():
    field = PlumeField(seep_x=10.0, seep_y=-5.0, current_towards_deg=90.0)
    xs, ys = np.meshgrid(np.arange(-100, 200, 1.0), np.arange(-100, 100, 1.0))
    excess = field.excess(xs, ys, field.layer_depth_m)
    row, col = np.unravel_index(np.argmax(excess), excess.shape)
    assert (xs[row, col], ys[row, col]) == (10.0, -5.0)
    assert excess[row, col] == pytest.approx(field.peak_qsu)
    downstream, upstream = field.excess(40.0, -5.0, 30.0), field.excess(-20.0, -5.0, 30.0)
    assert downstream > 20 * upstream > 0
    assert field.excess(10.0, -5.0, 30.0 + 3 * field.layer_thickness_m) < 0.02 * field.peak_qsu


def test_readings_are_noisy_seeded_and_flagged():
    a = UviLuxSimulator(PlumeField(), seed=3)
    b = UviLuxSimulator(PlumeField(), seed=3)
    readings = [a.read(0.0, 0.0, 30.0) for _ in range(200)]
    assert readings == [b.read(0.0, 0.0, 30.0) for _ in range(200)]
    pah = np.array([r.pah_qsu for r in readings])
    assert pah.std() == pytest.approx(a.noise_qsu, rel=0.3)
    clipped = UviLuxSimulator(PlumeField(peak_qsu=100.0), clip_qsu=50.0, error_rate=0.0)
    seep = clipped.read(clipped.field.seep_x, clipped.field.seep_y, 30.0)
    assert seep.pah_flag & ADC_CLIPPING
    dark = UviLuxSimulator(PlumeField(background_qsu=0.0), noise_qsu=0.0, error_rate=0.0)
    assert dark.read(-500.0, 0.0, 30.0).pah_flag == LOW_SIGNAL
