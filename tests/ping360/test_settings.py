"""Range <-> sample period, transmit duration and sector scanning, checked against real data."""
from __future__ import annotations

import itertools

import pytest

from auvplume.ping360.log import iter_pings
from auvplume.ping360.messages import decode_message
from auvplume.ping360.settings import (SectorScan, SettingsError, SonarSettings, in_sector,
                                       max_transmit_duration, range_m, sample_period_for,
                                       samples_and_period, sector_angles, transmit_duration_for)


@pytest.mark.parametrize("range_, period, duration", [
    (2.0, 88, 11),     # Ping Viewer's defaults
    (5.0, 222, 27),    # the Duke 5 m log
    (10.0, 444, 53),   # the 10 m pool log
])
def test_ping_viewer_values_at_1200_samples(range_, period, duration):
    s = SonarSettings(range_m=range_, number_of_samples=1200)
    assert (s.effective_samples, s.sample_period, s.transmit_duration) == (1200, period, duration)
    assert s.actual_range_m <= range_ and s.actual_range_m == pytest.approx(range_, rel=0.011)


def test_settings_reproduce_the_real_log(shared_file):
    pings = [p for p in iter_pings(shared_file("data/ping360/duke_robosub/SampleTylerData.bin"))
             if p.sample_period == 222]
    s = SonarSettings(range_m=5.0, number_of_samples=1200, gain=0, transmit_frequency=750)
    assert (s.sample_period, s.transmit_duration, s.effective_samples) == (
        pings[0].sample_period, pings[0].transmit_duration, pings[0].number_of_samples)


def test_eq_3_2_and_its_inverse():
    assert range_m(222, 1200) == pytest.approx(4.995)
    assert range_m(222, 1200, 1450) == pytest.approx(4.995 * 1450 / 1500)
    for period in (80, 90, 222, 444, 1333, 40000):
        for n in (200, 600, 1200):
            # the inverse is exact up to the truncation to whole ticks
            assert sample_period_for(range_m(period, n) + 1e-9, n) == period


def test_short_ranges_lower_the_number_of_samples():
    n, period = samples_and_period(0.5, 1200)
    assert period >= 80 and n < 1200
    assert samples_and_period(0.5, n + 1)[0] == n      # the fewest samples removed
    assert sample_period_for(0.5, n + 1) < 80
    # and long ranges with very few samples raise it so the period stays <= 40000
    n, period = samples_and_period(50.0, 1)
    assert period <= 40000 and sample_period_for(50.0, n - 1) > 40000


def test_transmit_duration_rule():
    # 8000 R / c, at least 2.5 sample periods, within [5, min(500, 64 periods)]
    assert transmit_duration_for(1333, 600) == 83          # 2.5 * 33.3 µs beats 8000*15/1500=80
    assert transmit_duration_for(2222, 1200) == 267
    assert transmit_duration_for(80, 333) == 5
    assert max_transmit_duration(80) == 128 and max_transmit_duration(2222) == 500
    assert transmit_duration_for(13333, 200) == 500


def test_thesis_defaults_and_validation():
    s = SonarSettings()
    assert (s.gain, s.range_m, s.speed_of_sound, s.transmit_frequency, s.number_of_samples,
            s.start_angle, s.stop_angle, s.num_steps) == (1, 15.0, 1500.0, 750, 600, 350, 50, 1)
    for field, value in [("gain", 3), ("range_m", 0), ("range_m", 51), ("speed_of_sound", 1400),
                         ("transmit_frequency", 1001), ("number_of_samples", 0),
                         ("number_of_samples", 1201), ("start_angle", 400), ("stop_angle", -1),
                         ("num_steps", 11), ("delay", 101)]:
        with pytest.raises(SettingsError, match=field):
            SonarSettings(**{field: value})
    with pytest.raises(SettingsError, match="cannot be sampled"):
        samples_and_period(0.001, 600)


def test_command_frames_carry_the_derived_values():
    s = SonarSettings(range_m=5.0, number_of_samples=1200, gain=2, start_angle=150, stop_angle=250,
                      num_steps=2)
    t = decode_message(s.transducer(420))
    assert t.name == "transducer" and t["angle"] == 20 and t["transmit"] == 1
    assert (t["sample_period"], t["transmit_duration"], t["number_of_samples"], t["gain_setting"],
            t["mode"]) == (222, 27, 1200, 2, 1)
    a = decode_message(s.auto_transmit())
    assert (a["start_angle"], a["stop_angle"], a["num_steps"], a["sample_period"]) == (150, 250, 2, 222)


def test_sector_passes():
    assert sector_angles(150, 155) == [150, 151, 152, 153, 154, 155]
    assert sector_angles(398, 2) == [398, 399, 0, 1, 2]           # clockwise across 0
    assert sector_angles(350, 50, 7)[-3:] == [41, 48, 50]         # stop is always reached
    assert len(sector_angles(350, 50)) == 101
    assert sector_angles(0, 0, 10) == list(range(0, 400, 10))     # full turn
    assert sector_angles(0, 399) == list(range(400))               # Ping Viewer's full turn
    assert sector_angles(200, 199, 100) == [200, 300, 0, 100]
    assert in_sector(0, 350, 50) and in_sector(50, 350, 50) and not in_sector(51, 350, 50)
    assert not in_sector(200, 350, 50) and in_sector(200, 150, 250) and in_sector(7, 7, 7)


def test_sector_scan_goes_back_and_forth_without_repeating_edges():
    scan = SectorScan(398, 2)
    assert list(itertools.islice(scan, 14)) == [398, 399, 0, 1, 2, 1, 0, 399, 398, 399, 0, 1, 2, 1]
    scan = SectorScan(10, 10, 100)                                 # full turn keeps going clockwise
    assert list(itertools.islice(scan, 6)) == [10, 110, 210, 310, 10, 110]
    scan = SectorScan(0, 399, 1)
    assert list(itertools.islice(scan, 402))[398:] == [398, 399, 0, 1]
    scan = SectorScan(5, 5 + 1, 3)
    assert list(itertools.islice(scan, 4)) == [5, 6, 5, 6]
    scan = SectorScan(100, 200, 10)
    scan.restart_near(148)
    assert list(itertools.islice(scan, 3)) == [150, 160, 170]
