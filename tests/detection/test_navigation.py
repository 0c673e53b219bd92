"""Nav by time: interpolation at a ping's time, headings the short way round, holding at the ends."""
from dataclasses import astuple

import pytest

from auvplume.detection.navigation import NavHistory


def history(samples):
    nav = NavHistory(max_age=10.0)
    for t, x, y, heading in samples:
        nav.update("x", x, t)
        nav.update("y", y, t)
        nav.update("heading", heading, t)
    return nav


def test_interpolates_between_samples_and_holds_beyond_them():
    nav = history([(10.0, 0.0, 0.0, 90.0), (11.0, 1.5, -1.0, 100.0)])
    assert astuple(nav.at(10.5)) == pytest.approx((0.75, -0.5, 95.0))
    assert astuple(nav.at(9.0)) == (0.0, 0.0, 90.0)
    assert astuple(nav.at(12.0)) == (1.5, -1.0, 100.0)
    assert nav.newest_time() == 11.0


@pytest.mark.parametrize("h0, h1, middle", [(350.0, 10.0, 0.0), (10.0, 350.0, 0.0), (170.0, 190.0, 180.0),
                                            (359.0, 1.0, 0.0)])
def test_heading_goes_the_short_way(h0, h1, middle):
    nav = history([(0.0, 0.0, 0.0, h0), (1.0, 0.0, 0.0, h1)])
    assert nav.at(0.5).heading % 360.0 == pytest.approx(middle % 360.0)


def test_out_of_order_samples_and_trimming():
    nav = NavHistory(max_age=5.0)
    for t in (0.0, 2.0, 1.0, 3.0):
        nav.update("x", t * 10.0, t)
    assert nav.at(1.5).x == pytest.approx(15.0)
    nav.update("x", 100.0, 10.0)
    assert nav.at(0.0).x == 100.0  # samples more than max_age old are gone
    assert nav.newest_time() == 10.0  # fields never received do not hold it back
    assert NavHistory().newest_time() == float("-inf")


def test_a_position_jump_is_not_interpolated_and_is_listed_for_the_sweeps_it_straddles():
    # 1.5 m/s at 10 Hz, then a GPS fix 120 m east between 2.0 and 2.1 s
    samples = [(0.1 * k, 0.15 * k + (120.0 if k > 20 else 0.0), 5.0, 90.0) for k in range(40)]
    nav = history(samples)
    assert nav.at(2.05).x == pytest.approx(3.0)            # the nav before the jump holds
    assert nav.at(2.15).x == pytest.approx(120.0 + 3.225)  # motion after it is interpolated again
    assert nav.at(1.05).x == pytest.approx(1.575)
    (jump,) = nav.jumps_between(1.0, 3.0)
    assert jump[:2] == pytest.approx((2.0, 2.1)) and jump[2] == pytest.approx(120.15)
    assert nav.jumps_between(0.0, 2.0) == [] and nav.jumps_between(2.1, 4.0) == []


def test_fast_motion_and_a_slow_nav_rate_are_not_jumps():
    nav = history([(0.0, 0.0, 0.0, 0.0), (1.0, 3.0, 0.0, 0.0), (11.0, 33.0, 0.0, 0.0)])  # 3 m/s, a 10 s gap
    assert nav.jumps_between(-1.0, 20.0) == []
    assert nav.at(6.0).x == pytest.approx(18.0)
