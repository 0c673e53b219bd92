"""The fluorometer's response undone along the track, checked through the simulator's own
LaggedFluorometer (auvplume.sim.sea: an exact first-order hold, written apart from the estimator)."""
import numpy as np
import pytest

from auvplume.probmap.track import undo_lag, undo_response
from auvplume.sim.sea import LaggedFluorometer

SPEED = 1.5  # m/s, read at 1 Hz


def _crossing(response_s: float, noise: float, seed: int = 0):
    """A vehicle flying east through a 12 m patch of 10 QSU starting at x = 30 m."""
    t = np.arange(60.0)
    x = SPEED * t
    true = np.where((x >= 30) & (x < 42), 10.0, 1.0)
    sensor = LaggedFluorometer(response_s=response_s, noise_qsu=noise, error_rate=0.0, seed=seed)
    values, _ = sensor.read_many(true, t)
    return t, np.column_stack([x, np.zeros_like(x)]), values


def _upstream_edge(x, values):
    """Where the readings first reach half the patch's excess."""
    return float(x[np.argmax(values >= 5.5)])


@pytest.mark.parametrize("response_s", [2.0, 3.5, 5.0])
def test_restored_readings_start_where_the_patch_starts(response_s):
    t, xy, values = _crossing(response_s, noise=0.0)
    raw = _upstream_edge(xy[:, 0], values)
    restored = _upstream_edge(xy[:, 0], undo_response(t, values, response_s))
    assert raw - 30.0 >= SPEED * np.floor(np.log(2) * response_s)  # the lag drags the edge downstream
    assert restored <= raw
    assert abs(restored - 30.0) <= SPEED * 1.01  # restored to within one reading


def test_restoring_raises_the_noise_only_a_little():
    t, xy, values = _crossing(5.0, noise=0.2, seed=3)
    quiet = slice(0, 15)  # before the patch
    assert np.std(undo_response(t, values, 5.0)[quiet]) < 2.0 * np.std(values[quiet])


def test_untimed_short_or_gapped_runs_keep_their_values():
    t, _, values = _crossing(3.0, noise=0.0)
    assert np.array_equal(undo_response(np.full(len(t), np.nan), values, 3.0), values)
    assert np.array_equal(undo_response(t[:5], values[:5], 3.0), values[:5])
    assert np.array_equal(undo_response(t, values, 0.0), values)
    gapped = np.concatenate([t[:20], t[20:] + 100.0])  # a phase change: two runs, each restored apart
    assert np.allclose(undo_response(gapped, values, 3.0)[:20], undo_response(t[:20], values[:20], 3.0))


def test_shift_and_restore_agree_on_the_edge_for_a_slow_sensor():
    """The mean-delay shift (the detection pass) and the restoration (the location pass) put the
    patch's start at about the same place."""
    t, xy, values = _crossing(4.0, noise=0.0)
    shifted = _upstream_edge(undo_lag(t, xy, 4.0)[:, 0], values)
    restored = _upstream_edge(xy[:, 0], undo_response(t, values, 4.0))
    assert abs(shifted - restored) <= 2 * SPEED


@pytest.mark.parametrize("window", [5, 9])
def test_the_slope_is_scipys_savitzky_golay_derivative(window):
    from scipy.signal import savgol_filter

    from auvplume.probmap.track import _slope

    t = np.arange(40.0) * 1.5
    y = np.cumsum(np.random.default_rng(window).normal(size=40))
    assert np.allclose(_slope(t, y, window, 1.5), savgol_filter(y, window, 2, deriv=1, delta=1.5), atol=1e-12)
