"""The source and the raised readings: a plume drifts downstream of its source, so the source is
at or upstream of the most upstream raised readings, and PAH far upstream of an acoustic target
is not its plume. The rules ``auvplume.probmap.source`` applies to a fit for real plumes (puffs,
bursts, meanders: the brightest readings lie downstream, never upstream, of the seep).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from auvplume.probmap.fit import Observations, PlumeFit
from auvplume.probmap.plume import current_frame
from auvplume.probmap.sonar import SonarPrior, SonarTarget

RAISED_SIGMAS = 3.0  # an observation this many noise levels above the background is raised
UPSTREAM_REACH_M = 6.0  # how far upstream of its source a plume's readings are raised (diffusion, meander)
# an acoustic target with more than UPSTREAM_FRACTION of the raised readings that far upstream, and
# at least UPSTREAM_READINGS of them, is not the source (a few may be a meander's or a turning
# current's: seed 0's 800 sea missions, of 493 held true targets 17 had more than 0.2 of them, 10
# at least 5 readings)
UPSTREAM_READINGS, UPSTREAM_FRACTION = 5, 0.2
CONE_BASE_M, CONE_SLOPE = 6.0, 0.5  # the plume's half-width at its source and its widening per metre
CONFIRM_REACH_M = 60.0  # a PAH source this far downstream of an acoustic target confirms the target
CONFIRM_NEAR_M = 25.0  # if EDGE_RANK raised observations lie this close to it, downstream (a puff
# plume's narrow start is often missed between lanes 10 m apart; seed 0: 12 m gave a fused p90 of 11.2 m, 25 m 9.2 m)
# a target is confirmed when its raised readings lie within CONFIRM_CLOSE_M: one with none so close
# may be a fish or the seabed beside a plume (the "target-far" regime: its radius reaches the PAH's fit).
# Seeds 0 and 1's sea: at 10 m, 68 and 70 true bubble columns were taken for doubtful (a puff plume's
# narrow start passes between lanes 10 m apart) and 4 and 2 false targets confirmed; at 15 m, 41 and
# 42, and 6 and 5 (the false-target kind's radius coverage 91 and 90 % either way)
CONFIRM_CLOSE_M = 15.0
NEIGHBOUR_M = 3.0  # raised readings this close are one plume's (adjacent 2 m bins along a track)
EDGE_RANK = 3  # the upstream edge is the third most upstream raised observation (one or two may be spikes)
EDGE_MAX_MOVE_M = 6.0  # the source is moved at most this far up to the edge (a meander puts PAH upstream too)
# an open edge: no clean water read within OPEN_REACH_M upstream of it (CLEAN_SIGMAS of the background);
# the seep is then taken OPEN_MOVE_M beyond it (seed 0's no-target missions: 1-7 m beyond)
OPEN_REACH_M, CLEAN_SIGMAS, OPEN_MOVE_M = 15.0, 2.0, 5.0
CORRIDOR_M = 4.0  # the half-width of the line from an acoustic target to a plume's start (``cut_off``)


def raised_readings(obs: Observations, fit: PlumeFit, unexplained: bool = False) -> np.ndarray:
    """Positions (k, 2) of the observations clearly above the fit's background (RAISED_SIGMAS);
    with ``unexplained``, only those of which the fit's plume explains less than half, with
    another such within NEIGHBOUR_M (a steady fit's plume is read over consecutive bins: one
    raised alone is noise, and a thousand observations hold a few beyond 3 sigma)."""
    excess = obs.values - fit.background
    raised = excess > RAISED_SIGMAS * fit.noise.sigma
    if not unexplained:
        return obs.xy[raised]
    # and clearly above the plume's own value there: not one of its noisy readings
    raised &= (fit.residual + excess < 0.5 * excess) & (-fit.residual > RAISED_SIGMAS * fit.noise.sigma)
    return with_neighbours(obs.xy[raised])


def with_neighbours(points: np.ndarray) -> np.ndarray:
    """The raised readings (k, 2) with another within NEIGHBOUR_M: a plume is read over
    consecutive bins, noise is raised alone."""
    if len(points) < 2:
        return points[:0]
    return points[cKDTree(points).query_ball_point(points, NEIGHBOUR_M, return_length=True) > 1]


def along_across(points: np.ndarray, origin, towards_deg: float) -> tuple[np.ndarray, np.ndarray]:
    return current_frame(points[:, 0] - origin[0], points[:, 1] - origin[1], towards_deg)


def acoustic_source(held: SonarTarget | None, fit: PlumeFit, raised: np.ndarray,
                     sonar: SonarPrior) -> SonarTarget | None:
    """The acoustic target that is the source: the one the chosen fit is held at, or one the PAH
    source lies downstream of (in the fit's current, within the plume's cone) with raised readings
    near it downstream; either way not one with raised readings well upstream of it (the PAH then
    comes from further up)."""
    def upstream_pah(t: SonarTarget, towards: float) -> bool:
        along, across = along_across(raised, (t.x, t.y), towards)
        up = int(np.count_nonzero((along < -(UPSTREAM_REACH_M + 3 * t.sd_m))
                                  & (np.abs(across) < CONE_BASE_M - along * CONE_SLOPE)))
        return up >= UPSTREAM_READINGS and up > UPSTREAM_FRACTION * len(raised)

    if held is not None:
        return None if upstream_pah(held, fit.towards_deg) else held
    towards = fit.towards_deg
    for t in sorted(sonar.targets, key=lambda t: math.hypot(t.x - fit.x, t.y - fit.y)):
        along, across = current_frame(fit.x - t.x, fit.y - t.y, towards)
        downstream = -3 * t.sd_m <= along <= CONFIRM_REACH_M
        if downstream and abs(across) <= CONE_BASE_M + CONE_SLOPE * max(along, 0.0) \
                and plume_from(t, towards, raised) and not upstream_pah(t, towards):
            return t
    return None


def plume_from(target: SonarTarget, towards_deg: float, raised: np.ndarray, reach_m: float = CONFIRM_NEAR_M) -> bool:
    """Whether EDGE_RANK of the ``raised`` readings lie within ``reach_m`` of the target, downstream
    in the plume's cone (a plume from it)."""
    along, across = along_across(raised, (target.x, target.y), towards_deg)
    near = (along >= -3 * target.sd_m) & (np.hypot(along, across) <= reach_m) \
        & (np.abs(across) <= CONE_BASE_M + CONE_SLOPE * np.maximum(along, 0.0))
    return int(near.sum()) >= EDGE_RANK


def plume_start(fit: PlumeFit, raised: np.ndarray, downstream: bool = False) -> np.ndarray | None:
    """Where the plume of ``fit`` starts (east, north): the EDGE_RANK-th most upstream of the
    ``raised`` readings (k, 2) within the cone about its axis (one or two may be spikes); None
    with fewer. With ``downstream``, where it ends: the EDGE_RANK-th most downstream."""
    along, across = along_across(raised, (fit.x, fit.y), fit.towards_deg)
    inside = np.flatnonzero(np.abs(across) <= CONE_BASE_M + CONE_SLOPE * np.abs(along))
    if len(inside) < EDGE_RANK:
        return None
    return raised[inside[np.argsort(-along[inside] if downstream else along[inside])[EDGE_RANK - 1]]]


def upstream_edge(obs: Observations, fit: PlumeFit, raised: np.ndarray, beyond: bool = True,
                  to_start: bool = False) -> tuple[float, float, bool]:
    """The source at or upstream of the most upstream raised readings (a puff plume's brightest
    readings are often well downstream, and a patchy fit may explain the upstream ones with a
    long upstream tail): the fit's source, moved up the current to the edge (``plume_start``)
    when it lies below it, at most EDGE_MAX_MOVE_M. With ``to_start`` (a fit that is not the
    model's), where the plume's start read with neighbours (``with_neighbours``) lies further up
    than that, the source is that reading's place: the plume was read there, while the fit's
    current may point the wrong way (a puff plume's often does), so a move along it would miss
    across. With ``beyond``, whether the start read with neighbours is an open edge
    (``open_edge``): then the seep is likely beyond what was flown, and the source goes
    OPEN_MOVE_M further up."""
    start = plume_start(fit, raised)
    if start is None:
        return fit.x, fit.y, False
    along, _ = current_frame(start[0] - fit.x, start[1] - fit.y, fit.towards_deg)
    edge = max(min(float(along), 0.0), -EDGE_MAX_MOVE_M)
    # an open edge bounds the seep from below: all the way to it, and beyond; so it must be the
    # plume's, not noise raised alone at the end of a closer survey's lanes
    plume = plume_start(fit, with_neighbours(raised)) if beyond or to_start else None
    is_open = False
    if plume is not None:
        along, across = (float(v) for v in current_frame(plume[0] - fit.x, plume[1] - fit.y, fit.towards_deg))
        is_open = beyond and open_edge(obs, fit, along, across)
        if is_open:
            edge = min(along, 0.0) - OPEN_MOVE_M
        elif to_start and along < -EDGE_MAX_MOVE_M:
            return float(plume[0]), float(plume[1]), False
    rad = math.radians(fit.towards_deg)
    return fit.x + edge * math.sin(rad), fit.y + edge * math.cos(rad), is_open


def open_edge(obs: Observations, fit: PlumeFit, along_m: float, across_m: float) -> bool:
    """Whether the raised readings' upstream edge (at ``along_m``, ``across_m`` in the fit's frame)
    is the end of what was flown rather than the plume's start: no observation of clean water
    (within CLEAN_SIGMAS of the background) 2 to OPEN_REACH_M m upstream of it, in a cone about
    the plume's axis through it."""
    along, across = along_across(obs.xy, (fit.x, fit.y), fit.towards_deg)
    behind = along_m - along
    upstream = (behind > 2.0) & (behind < OPEN_REACH_M) & (np.abs(across - across_m) <= 4.0 + 0.3 * behind)
    return not np.any(upstream & clean_water(obs, fit))


def clean_water(obs: Observations, fit: PlumeFit) -> np.ndarray:
    """Which observations read clean water: within CLEAN_SIGMAS of the fit's background."""
    return obs.values - fit.background < CLEAN_SIGMAS * fit.noise.sigma


def cut_off(obs: Observations, fit: PlumeFit, target: SonarTarget) -> bool:
    """Whether clean water was read between an acoustic target and the start of the ``fit``'s
    plume (``plume_start``): of the observations within CORRIDOR_M of the line from one to the
    other (its ends' tenths left out), at least EDGE_RANK and two thirds read clean water
    (``clean_water``). A steady plume is continuous from its source, so then its plume is not the
    target's (a fish or the seabed up the current of a seep the sonar missed). A patchy one's
    puffs leave clean water between them: the caller asks this of steady fits only."""
    start = plume_start(fit, raised_readings(obs, fit))
    if start is None:
        return False
    line = start - (target.x, target.y)
    length2 = float(line @ line)
    if length2 <= 0:
        return False
    share = np.clip(((obs.xy - (target.x, target.y)) @ line) / length2, 0.0, 1.0)
    apart = np.linalg.norm(obs.xy - ((target.x, target.y) + share[:, None] * line), axis=1)
    between = (share > 0.1) & (share < 0.9) & (apart < CORRIDOR_M)
    clean = int(np.count_nonzero(between & clean_water(obs, fit)))
    return clean >= EDGE_RANK and 3 * clean >= 2 * int(np.count_nonzero(between))
