"""The posterior over the source (``auvplume.probmap.source``) with the fit's shape and noise held:
its mass near the estimate in detail, the radius holding a share of it, a second seep's relative
likelihood, and the map pProbMapper exports.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
# scipy is imported in the functions that use it: apps importing this start without it (benchmarks/startup.py)

from auvplume.probmap.fit import (
    NUM_PARAMETERS, SHAPE_BOUNDS, SHAPE_PRIOR, NoiseModel, Observations, PlumeFit, correlation_inflation, gains,
    marginal, shape_residuals, solve, unpack,
)
from auvplume.probmap.plume import plume_shape


@dataclass(frozen=True)
class CandidateGrid:
    """Where the source may be: the map's grid (aligned to the local origin, ``margin_m`` beyond the
    observations), its nodes within ``margin_m`` of a raised reading (elsewhere the posterior is
    negligible) and the surveyed area, over which the sonar prior's floor spreads."""

    step: float
    low: np.ndarray  # the south-west node, in steps
    rows: int
    cols: int
    reach: np.ndarray  # (rows * cols,) which nodes are candidates
    points: np.ndarray  # the candidates (k, 2)
    coarse: np.ndarray  # every other node of them: the first search's
    area_m2: float  # within margin_m of an observation

    @classmethod
    def around(cls, obs: Observations, step: float, margin_m: float, level: float, sigma: float) -> CandidateGrid:
        """The grid about ``obs``; "raised": 2 ``sigma`` above the background ``level``, or a fifth
        of the way up to the highest reading if the plume covered so much of the survey that the
        background estimate is high."""
        from scipy.spatial import cKDTree
        low = np.floor((obs.xy.min(axis=0) - margin_m) / step).astype(int)
        high = np.ceil((obs.xy.max(axis=0) + margin_m) / step).astype(int)
        cols, rows = (high - low + 1).tolist()
        gx, gy = np.meshgrid((low[0] + np.arange(cols)) * step, (low[1] + np.arange(rows)) * step)
        grid = np.column_stack([gx.ravel(), gy.ravel()])
        near, _ = cKDTree(obs.xy).query(grid, distance_upper_bound=margin_m)
        area = np.isfinite(near).sum() * step**2
        floor = float(np.percentile(obs.values, 5))
        raised = obs.xy[obs.values > min(level + 2 * sigma, floor + 0.2 * (obs.values.max() - floor))]
        if len(raised) >= 3:
            near, _ = cKDTree(raised).query(grid, distance_upper_bound=margin_m)
        reach = np.isfinite(near)
        points = grid[reach]
        coarse = points[(np.round(points / step).astype(int) % 2 == 0).all(axis=1)]
        return cls(step, low, rows, cols, reach, points, coarse if len(coarse) else points, area)

    def cell_index(self, xy: np.ndarray) -> np.ndarray:
        """The flat index of the cell holding each of the points (k, 2), clipped to the map."""
        cell = np.clip(np.round((xy - self.low * self.step) / self.step).astype(int), 0, [self.cols - 1, self.rows - 1])
        return cell[:, 1] * self.cols + cell[:, 0]

    def box(self) -> tuple[float, float, float, float]:
        """x_lo, y_lo, x_hi, y_hi: the candidates' bounds a step beyond them (a PAH fit's source box)."""
        return (*(self.points.min(axis=0) - self.step), *(self.points.max(axis=0) + self.step))


@dataclass
class SourceMap:
    """The map on a grid (row 0 = southmost): cell (row, col) is centred on
    (x0 + col * step, y0 + row * step)."""

    x0: float
    y0: float
    step_m: float
    log_likelihood: np.ndarray  # of a source in the cell against none (PAH only); -inf: not computed
    relative_likelihood: np.ndarray  # of a source in the cell, 1 at the best; a second seep's own
    posterior: np.ndarray  # posterior mass per cell (sums to 1), with the sonar prior if any
    observations: np.ndarray  # observations per cell

    @property
    def shape(self) -> tuple[int, int]:
        return self.log_likelihood.shape

    def centre(self, row: int, col: int) -> tuple[float, float]:
        return self.x0 + col * self.step_m, self.y0 + row * self.step_m


def second_source(obs: Observations, best: PlumeFit, candidates, cfg, worth: float) -> np.ndarray | None:
    """log likelihood ratio of a further source at each candidate, where the best one gains more
    than ``worth`` (the BIC's price of a source), else None: a second source started where the
    best fit leaves the most unexplained, both refitted together (one current, one shape), with
    the pair's own residual error. A weaker seep shows on the map (only then is the map of it,
    a costly part of the estimate, computed)."""
    rest = Observations(obs.xy, -best.residual, obs.counts)
    white = NoiseModel(best.noise.sigma)
    first = int(np.argmax(gains(candidates, rest, np.array([best.towards_deg]), best.shape, white)))

    def designs(rows):
        """Per row of the pair's parameters (x1, y1, x2, y2, current, shape): the design matrix
        (background, the two plumes) and its least-squares coefficients."""
        x1, y1, towards, shape = unpack(np.concatenate([rows[:, :2], rows[:, 4:]], axis=1))
        f1 = plume_shape(obs.xy[:, 0] - x1, obs.xy[:, 1] - y1, towards, shape)
        f2 = plume_shape(obs.xy[:, 0] - rows[:, 2:3], obs.xy[:, 1] - rows[:, 3:4], towards, shape)
        for one, two in zip(f1, f2):
            design = np.column_stack([np.ones(len(obs)), one, two])
            yield design, np.linalg.lstsq(design, obs.values, rcond=None)[0]

    def residuals(rows):
        fitted = np.array([design @ coefficients for design, coefficients in designs(rows)])
        return np.concatenate([(fitted - obs.values) / white.sigma,
                               shape_residuals(np.concatenate([rows[:, :2], rows[:, 4:]], axis=1))], axis=1)

    start = [best.x, best.y, *candidates[first], math.radians(best.towards_deg), math.log(best.shape.width_m),
             math.log(best.shape.upstream_m), math.log(best.shape.decay_m), SHAPE_PRIOR[3][0]]
    lo = [-np.inf] * 5 + [math.log(b[0]) for b in SHAPE_BOUNDS[:3]] + [SHAPE_BOUNDS[3][0]]
    hi = [np.inf] * 5 + [math.log(b[1]) for b in SHAPE_BOUNDS[:3]] + [SHAPE_BOUNDS[3][1]]
    start = np.clip(start, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
    pair = solve(residuals, start, lo, hi).x
    design, (b, a1, a2) = next(designs(pair[None]))
    residual = design @ [b, a1, a2] - obs.values
    dof = max(len(obs) - 2 * NUM_PARAMETERS - 1, 1)
    inflation = correlation_inflation(obs, residual, 1.5 * cfg.bin_m)
    sigma = max(math.sqrt(float(residual @ residual) / dof * inflation), cfg.min_noise)
    gain = float(best.residual @ best.residual - residual @ residual) / (2 * sigma**2)
    if min(a1, a2) <= 0 or gain <= worth:
        return None
    # the map of it at the pair's own current (one for the whole area, fitted with both): a
    # layer of the map only, which neither the waypoint nor its radius uses
    others = Observations(obs.xy, obs.values - b - a1 * design[:, 1], obs.counts)
    _, _, towards, shape = unpack(np.concatenate([pair[:2], pair[4:]]))
    return gains(candidates, others, np.array([towards]), shape, NoiseModel(sigma))[0]


def posterior_mass(obs, best: PlumeFit, noise: NoiseModel, sonar, area, candidates, log_post, step, cfg, known):
    """The posterior as points (k, 2) and masses (k,) summing to 1: a fine grid near the
    estimate (a sharp posterior falls between the map's nodes), the map's nodes beyond it."""
    from scipy.special import logsumexp
    laplace_sd = best.position_sd_m(noise.inflation, known)
    half = min(max(4.0 * laplace_sd, step / 2.0), 2.0 * step) if math.isfinite(laplace_sd) else 2.0 * step
    fine_step = half / 12.0
    offsets = np.arange(-half, half + 1e-9, fine_step)
    fx, fy = np.meshgrid(best.x + offsets, best.y + offsets)
    fine = np.column_stack([fx.ravel(), fy.ravel()])
    if known:
        directions, span = np.array([best.towards_deg]), 360.0 / cfg.directions
    else:
        directions = best.towards_deg + np.arange(-15.0, 15.1, 7.5)
        span = 30.0 + 7.5
    fine_post = marginal(gains(fine, obs, directions, best.shape, noise), span) + sonar.log_density(fine, area)
    outside = np.max(np.abs(candidates - [best.x, best.y]), axis=1) > half + step / 2
    log_mass = np.concatenate([fine_post + 2 * math.log(fine_step), log_post[outside] + 2 * math.log(step)])
    return np.vstack([fine, candidates[outside]]), np.exp(log_mass - logsumexp(log_mass))


def credible_radius(points: np.ndarray, mass: np.ndarray, centre: tuple[float, float], confidence: float) -> float:
    """Radius of the circle around ``centre`` holding ``confidence`` of the mass."""
    distance = np.hypot(*(points - centre).T)
    order = np.argsort(distance)
    index = int(np.searchsorted(np.cumsum(mass[order]), confidence))
    return float(distance[order][min(index, len(order) - 1)])


def source_map(obs: Observations, grid: CandidateGrid, log_like: np.ndarray, points: np.ndarray, mass: np.ndarray,
               second: np.ndarray | None) -> SourceMap:
    """The map over ``grid``: the candidates' log likelihood, their relative likelihood (with a
    further seep's own where it is worth one: ``second``), the posterior mass per cell of
    ``points`` and the observations per cell."""
    rows, cols = grid.rows, grid.cols
    full = np.full(rows * cols, -np.inf)
    full[grid.reach] = log_like
    relative = np.exp(full - log_like.max())
    if second is not None:
        relative[grid.reach] = np.maximum(relative[grid.reach], np.exp(second - second.max()))
    post = np.zeros(rows * cols)
    np.add.at(post, grid.cell_index(points), mass)
    counts = np.zeros(rows * cols)
    np.add.at(counts, grid.cell_index(obs.xy), 1)
    return SourceMap(
        x0=float(grid.low[0] * grid.step), y0=float(grid.low[1] * grid.step), step_m=grid.step,
        log_likelihood=full.reshape(rows, cols),
        relative_likelihood=relative.reshape(rows, cols),
        posterior=post.reshape(rows, cols), observations=counts.reshape(rows, cols))
