"""The fluorescence fallback survey's centre (``auvplume.probmap.fallback``): up the current from the
raised search readings, checked in the puff sea of ``auvplume.sim.sea`` (written apart from it)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auvplume.probmap.fallback import PEAK, FallbackConfig, fallback_centre
from auvplume.sim.sea import CurrentMeter, LaggedFluorometer, PuffPlume, SeaConfig, sample_along

SPEED = 1.5
HALF_SQUARE = 20.0  # the missions' 40 m survey lawnmower


def fly(points, start):
    """(times, positions) at 1 Hz along a polyline flown at SPEED."""
    points = np.asarray(points, dtype=float)
    at = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    distance = np.arange(0.0, at[-1], SPEED)
    xy = np.column_stack([np.interp(distance, at, points[:, 0]), np.interp(distance, at, points[:, 1])])
    return start + distance / SPEED, xy


def search_in_the_sea(seed):
    """Two 120 m search legs east-west, 8-20 m either side of a seep in a puff plume whose current
    (0.1-0.2 m/s, a slow meander) flows to 10-80 deg or 190-260 deg (across the legs), read through
    a 3 s lagging fluorometer; the vehicle's current estimate (a DVL's errors) averaged over the search."""
    rng = np.random.default_rng(seed)
    seep = (100.0, 50.0)
    towards = float(rng.uniform(10, 80) + rng.choice([0, 180]))
    config = SeaConfig(seep_x=seep[0], seep_y=seep[1], current_towards_deg=towards, source_qsu=8.0,
                       current_speed=float(rng.uniform(0.1, 0.2)), meander_speed=float(rng.uniform(0.0, 0.03)),
                       burst_off_s=float(rng.uniform(10, 60)))
    plume = PuffPlume(config, seed=seed)
    plume.advance(1200.0)
    south, north = seep[1] - rng.uniform(8, 20), seep[1] + rng.uniform(8, 20)
    times, xy = fly([(seep[0] - 60, south), (seep[0] + 60, south), (seep[0] + 60, north), (seep[0] - 60, north)],
                    1200.0)
    flow = plume.flow(times)
    values, flags = sample_along(plume, LaggedFluorometer(response_s=3.0, seed=seed), times, xy[:, 0], xy[:, 1],
                                 config.layer_depth_m)
    current = tuple(CurrentMeter(seed=seed).measure(flow).mean(axis=0))
    good = flags == 0
    return seep, towards, times[good], xy[good], values[good], current


def along_current(point, seep, towards):
    rad = math.radians(towards)
    return (point[0] - seep[0]) * math.sin(rad) + (point[1] - seep[1]) * math.cos(rad)


def test_in_the_puff_sea_the_survey_is_centred_up_the_current_from_the_highest_reading():
    # the highest reading lies downstream of the seep; the survey centred up the current from the
    # raised readings holds the seep inside its 40 m square in more missions, and nearer the middle
    upstream, at_peak = [], []
    for seed in range(12):
        seep, towards, times, xy, values, current = search_in_the_sea(seed)
        centre = fallback_centre(xy, values, times=times, lag_s=3.0, current=current)
        peak = fallback_centre(xy, values, FallbackConfig(centre=PEAK))
        if "up the current" not in centre.how:  # the search legs saw no raised reading
            assert "no raised reading" in centre.how
            continue
        for found, out in ((centre, upstream), (peak, at_peak)):
            out.append((max(abs(found.x - seep[0]), abs(found.y - seep[1])),
                        along_current((found.x, found.y), seep, towards)))
        # the highest reading (where it was taken, up to 4.5 m behind) stays inside the survey square
        assert max(abs(centre.x - peak.x), abs(centre.y - peak.y)) <= FallbackConfig().reach_m + 3.0 * SPEED
    assert len(upstream) >= 6
    upstream, at_peak = np.array(upstream), np.array(at_peak)
    assert np.median(at_peak[:, 1]) > 10.0  # the thesis' survey: centred well downstream of the seep
    assert np.median(upstream[:, 1]) < np.median(at_peak[:, 1]) - 5.0
    assert np.sum(upstream[:, 0] <= HALF_SQUARE) > np.sum(at_peak[:, 0] <= HALF_SQUARE)
    assert np.sum(upstream[:, 0] <= HALF_SQUARE / 2) > np.sum(at_peak[:, 0] <= HALF_SQUARE / 2)


def line(x0, x1, y, step=1.5):
    xs = np.arange(x0, x1 + 1e-9, step)
    return np.column_stack([xs, np.full(len(xs), y)])


def test_the_edge_is_the_third_most_upstream_raised_reading_and_the_peak_stays_within_reach():
    xy = line(-30, 30, 0.0)
    values = np.where((xy[:, 0] >= 6) & (xy[:, 0] <= 12), 4.0, 1.0)
    values[xy[:, 0] == 12] = 9.0
    values[xy[:, 0] == -27] = 5.0  # one spike far upstream: the edge is the third raised reading
    east = (0.1, 0.0)
    centre = fallback_centre(xy, values, current=east, background=(1.0, 0.15))
    assert (centre.x, centre.y) == pytest.approx((7.5 - 10.0, 0.0))
    # a current to the west: the edge is the third from the east, 9 m; 10 m up is 19, within 15 m of 12
    west = fallback_centre(xy, values, current=(-0.1, 0.0), background=(1.0, 0.15))
    assert (west.x, west.y) == pytest.approx((19.0, 0.0))
    far = fallback_centre(xy, values, FallbackConfig(upstream_m=40.0), current=east, background=(1.0, 0.15))
    assert (far.x, far.y) == pytest.approx((12.0 - 15.0, 0.0))
    # a current across the line: every raised reading is as far up it (the third in order, 7.5 m),
    # and 30 m south is held 15 m from the highest reading
    north = fallback_centre(xy, values, FallbackConfig(upstream_m=30.0), current=(0.0, 0.1), background=(1.0, 0.15))
    assert (north.x, north.y) == pytest.approx((7.5, -15.0))


def test_without_a_current_or_a_raised_reading_the_survey_is_at_the_highest_reading_where_it_was_taken():
    # 3 s lag at 1.5 m/s eastward: the highest reading was taken 4.5 m west of where it was reported
    xy = line(-30, 30, 0.0)
    times = np.arange(len(xy), dtype=float)
    values = np.ones(len(xy))
    values[xy[:, 0] == 12] = 9.0
    for current in (None, (0.01, 0.0)):  # none, or too slow to have a direction
        centre = fallback_centre(xy, values, times=times, lag_s=3.0, current=current, background=(1.0, 0.15))
        assert (centre.x, centre.y, centre.peak_value) == pytest.approx((7.5, 0.0, 9.0))
        assert "no current estimate" in centre.how
    flat = fallback_centre(xy, np.ones(len(xy)), current=(0.1, 0.0), background=(1.0, 0.15))
    assert "no raised reading" in flat.how and (flat.x, flat.y) == (-30.0, 0.0)
    # the thesis' fallback: the highest reading as reported
    thesis = fallback_centre(xy, values, FallbackConfig(centre=PEAK), times=times, lag_s=3.0, current=(0.1, 0.0))
    assert (thesis.x, thesis.y) == (12.0, 0.0)
    assert fallback_centre(np.zeros((0, 2)), np.zeros(0)) is None


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="centre"):
        FallbackConfig(centre="middle")
    with pytest.raises(ValueError, match="reach_m"):
        FallbackConfig(reach_m=-1.0)
    with pytest.raises(ValueError, match="as many"):
        fallback_centre(np.zeros((3, 2)), np.zeros(2))
