"""Cross-sweep confirmation: N of M sweeps, association gates, drift, refined centres, dropping."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auvplume.detection import Cluster
from auvplume.detection.tracking import (ConfirmedPlume, PlumeTracker, TrackerConfig,
                                         confirmed_list)

# the gate of the earlier default: a fixed distance
FIXED_GATE = dict(gate_radius_fraction=0.0, gate_range_fraction=0.0)
# four consecutive sweeps of the simulated mission's seep (true centre 70, 8; radius 3 m) as
# pPlumeDetector published them while the vehicle passed it (auvplume demo, seed 1): the centre
# of what one sweep sees of a wide plume moves about by metres
DEMO_SEEP = [(69.90, 7.89, 4.36), (70.21, 7.88, 3.98), (71.18, 6.82, 4.09), (71.47, 6.80, 3.43)]
# seed 1 on a loaded machine (sweeps of 5 s): the third sweep sees a part of it 3.8 m off the mean
DEMO_SEEP_SLIVER = [(67.62, 8.62, 2.47), (70.41, 7.80, 4.44), (71.90, 5.77, 2.56), (72.46, 6.13, 1.22)]


def test_a_static_plume_is_confirmed_on_its_second_sighting_and_refined():
    rng = np.random.default_rng(1)
    tracker = PlumeTracker(TrackerConfig(confirm_hits=2, window=3, min_sigma_m=0.01))
    truth = np.array([12.0, -30.0])
    sightings = truth + rng.normal(0, 0.25, (40, 2))
    assert tracker.update([(*sightings[0], 1.0)]) == []
    (plume,) = tracker.update([(*sightings[1], 1.2)])
    assert plume.sightings == 2 and plume.confirmed_scan == 2 and plume.first_scan == 1
    for point in sightings[2:]:
        (plume,) = tracker.update([(*point, 1.1)])
    assert plume.sightings == 40
    assert (plume.x, plume.y) == pytest.approx(sightings.mean(axis=0))
    error = math.dist((plume.x, plume.y), truth)
    assert error < 3 * plume.uncertainty_m
    # the standard error of the mean of 40 sightings scattered 0.25 m per axis
    assert plume.uncertainty_m == pytest.approx(0.25 * math.sqrt(2 / 40), rel=0.3)


def test_things_that_move_more_than_the_gate_between_sweeps_are_never_confirmed():
    tracker = PlumeTracker(TrackerConfig(confirm_hits=2, window=3, gate_m=1.5, **FIXED_GATE))
    for scan in range(20):   # a fish school swimming 2 m per sweep
        assert tracker.update([(2.0 * scan, 5.0, 1.0)]) == []
    assert len(tracker.tracks) <= 2  # old tracks that can no longer be confirmed are dropped


def test_n_of_m_counts_only_the_last_m_sweeps():
    tracker = PlumeTracker(TrackerConfig(confirm_hits=3, window=4))
    here = [(0.0, 0.0, 1.0)]
    for clusters in (here, [], [], [], here, [], here):
        assert tracker.update(clusters) == []   # never 3 in any 4
    assert tracker.update(here)                 # sweeps 5, 7 and 8: 3 of the last 4


def test_speckle_that_comes_back_too_late_starts_afresh():
    tracker = PlumeTracker(TrackerConfig(confirm_hits=2, window=2))
    tracker.update([(0.0, 0.0, 1.0)])
    tracker.update([])
    assert tracker.tracks == []
    assert tracker.update([(0.0, 0.0, 1.0)]) == []


def test_a_split_plume_is_one_sighting_and_clusters_beyond_the_gate_are_another_track():
    tracker = PlumeTracker(TrackerConfig(confirm_hits=2, window=3, gate_m=1.0, **FIXED_GATE))
    tracker.update([(0.0, 0.0, 4.0), (0.8, 0.0, 1.0)])          # one plume in two clusters
    assert len(tracker.tracks) == 1 and tracker.tracks[0].sightings == 1
    assert tracker.tracks[0].points == [(0.4, 0.0, 4.0)]         # their mean, the larger radius
    (plume,) = tracker.update([(1.2, 0.0, 4.0)])                 # 0.8 m from the track's centre
    assert plume.sightings == 2
    assert tracker.update([(3.0, 0.0, 4.0)]) == [plume]          # 2.2 m off: something else
    assert len(tracker.tracks) == 2


def test_two_plumes_keep_their_own_tracks_and_clusters_work_as_input():
    tracker = PlumeTracker(TrackerConfig(confirm_hits=3, window=4))
    def cluster(x, y, r):
        return Cluster(x_m=x, y_m=y, radius_m=r, lat=None, lon=None, row=0.0, col=0.0, radius_px=1.0)
    for _ in range(3):
        confirmed = tracker.update([cluster(0.0, 0.0, 1.0), cluster(5.0, 0.0, 1.0)])
    assert [(p.x, p.y, p.sightings) for p in confirmed] == [(0.0, 0.0, 3), (5.0, 0.0, 3)]
    assert confirmed_list(confirmed) == "0.00,0.00,1.00,3,0.24:5.00,0.00,1.00,3,0.24"  # 0.3*sqrt(2/3)
    assert confirmed_list([]) == ""


def test_confirmed_plumes_are_kept_and_the_oldest_tracks_make_room():
    tracker = PlumeTracker(TrackerConfig(confirm_hits=1, window=1, max_tracks=3))
    for i in range(5):
        tracker.update([(10.0 * i, 0.0, 1.0)])
    assert [p.x for p in tracker.confirmed] == [20.0, 30.0, 40.0]
    assert all(isinstance(p, ConfirmedPlume) for p in tracker.confirmed)


@pytest.mark.parametrize("kwargs, word", [
    ({"confirm_hits": 0}, "confirm_hits"), ({"window": 2, "confirm_hits": 3}, "exceed"),
    ({"gate_m": -1.0}, "gate_m"), ({"min_sigma_m": float("nan")}, "min_sigma_m"),
    ({"window": 2.5}, "window"), ({"boundary_ratio": float("nan")}, "boundary_ratio"),
    ({"steady_m": -0.1}, "steady_m"), ({"spotty_spread": 0}, "spotty_spread"),
])
def test_bad_configuration_names_the_field(kwargs, word):
    assert (TrackerConfig().confirm_hits, TrackerConfig().window) == (2, 3)  # benchmarks/detection.py
    with pytest.raises(ValueError, match=word):
        TrackerConfig(**kwargs)


@pytest.mark.parametrize("sightings", [DEMO_SEEP, DEMO_SEEP_SLIVER])
def test_the_gate_grows_with_the_radius_and_range_so_the_passing_seep_is_confirmed_in_three_sweeps(sightings):
    fixed, default = PlumeTracker(TrackerConfig(3, 4, **FIXED_GATE)), PlumeTracker(TrackerConfig(3, 4))
    for sighting in sightings:
        fixed.update([sighting])
        confirmed = default.update([sighting])
    assert fixed.confirmed == []                       # 1.5 m off the mean after two sweeps
    (plume,) = confirmed
    assert plume.confirmed_scan == 3 and plume.sightings == 4
    assert math.dist((plume.x, plume.y), (70.0, 8.0)) < 1.5
    config = TrackerConfig()
    assert config.gate(4.0, 10.0) == pytest.approx(config.gate_m + 4.0 * config.gate_radius_fraction
                                                   + 10.0 * config.gate_range_fraction)
    assert config.gate(4.0, 10.0) > config.gate(1.0, 10.0) > config.gate(1.0, 0.0)


def test_a_return_that_travels_with_the_sonar_is_not_confirmed_and_stays_when_the_sonar_does():
    def ring(sonar_x):   # the surface ring 16 m ahead of a sonar heading east
        return Cluster(x_m=sonar_x + 16.0, y_m=0.0, radius_m=4.0, lat=None, lon=None, row=0.0, col=0.0,
                       radius_px=1.0, sonar_range_m=16.0, sonar_x_m=sonar_x, sonar_y_m=0.0)
    moving, still = PlumeTracker(TrackerConfig(3, 4)), PlumeTracker(TrackerConfig(3, 4))
    for scan in range(6):
        moving.update([ring(0.8 * scan)])
        still.update([ring(0.0)])
    assert moving.confirmed == []
    assert len(still.confirmed) == 1   # static as a seep: nothing tells them apart


def test_pieces_of_a_wall_are_not_confirmed_unless_one_holds_its_place():
    """Sightings with a boundary lined up beside them (beside ratio >= 0.3) count only when two
    of them hold their track's place (within 0.2 m): a wall's pieces land a metre or two apart
    along it, sweep after sweep, and are never confirmed; the same sightings with nothing beside
    them are."""
    def piece(y, beside):
        return Cluster(x_m=-24.0, y_m=y, radius_m=1.0, lat=None, lon=None, row=0.0, col=0.0,
                       radius_px=1.0, sonar_range_m=30.0, beside_ratio=beside)
    along = [0.0, 1.4, -0.5, 1.1, 2.3, 0.6]     # metres along the wall
    wall, plume = PlumeTracker(), PlumeTracker()
    for y in along:
        wall.update([piece(y, 0.5)])
        plume.update([piece(y, 0.0)])
    assert wall.confirmed == []
    assert len(plume.confirmed) == 1 and plume.confirmed[0].confirmed_scan == 2
    steady = PlumeTracker()              # beside the seabed ring, but it stays where it is
    assert steady.update([piece(0.0, 0.5)]) == []
    assert steady.update([piece(0.3, 0.5)]) == []   # 0.3 m apart: neither holds the place
    (confirmed,) = steady.update([piece(0.1, 0.5)])   # 0.1 m from the first: both count
    assert confirmed.confirmed_scan == 3 and confirmed.sightings == 3
    unmeasured = PlumeTracker()          # no ratio (tuples, NaN): every sighting counts
    unmeasured.update([(-24.0, 0.0, 1.0)])
    assert len(unmeasured.update([(-24.0, 1.4, 1.0)])) == 1


def test_a_school_that_echoes_unevenly_is_not_confirmed_while_it_swims():
    """Two sightings 1.5 m apart (a school swimming, or a plume seen from two sides): with the
    even echo of a bubble column they confirm, with a school's spotty echo (spread >= 0.34) they
    do not; a spotty echo that holds its place (within 0.2 m) does."""
    def seen(y, spread):
        return Cluster(x_m=22.0, y_m=y, radius_m=3.0, lat=None, lon=None, row=0.0, col=0.0,
                       radius_px=1.0, sonar_range_m=11.0, beside_ratio=0.0, echo_spread=spread)
    even, spotty, still = PlumeTracker(), PlumeTracker(), PlumeTracker()
    for y in (0.0, 1.5):
        even.update([seen(y, 0.28)])
        spotty.update([seen(y, 0.37)])
        still.update([seen(y / 10, 0.37)])
    assert len(even.confirmed) == 1 and spotty.confirmed == [] and len(still.confirmed) == 1
