"""The plume fit behind the source estimate (``auvplume.probmap.source``): the readings as
observations, the noise model, the profiled likelihood of a plume from each candidate source, and
the non-linear fit of source, current, shape and noise.

Split from ``source`` so that the likelihood, which the estimate's steps share, has one home;
the model is documented there and in apps/pProbMapper/README.md.
"""
from __future__ import annotations

import functools
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
# scipy is imported in the functions that use it: apps importing this start without it (benchmarks/startup.py)

from auvplume.probmap import _likelihood  # its functions looked up per call: numpy_likelihood.use() swaps them
from auvplume.probmap.plume import PlumeShape, plume_shape
from auvplume.probmap.sonar import SonarTarget

NUM_PARAMETERS = 9  # source x, y, current, width, upstream, decay, spread, strength, patchiness
# (background and sigma in both the plume and the flat field)
SHAPE_BOUNDS = ((0.5, 40.0), (0.3, 40.0), (3.0, 500.0), (0.0, 1.0))  # width, upstream, decay, spread
# Weak priors on the shape (log-normal on the lengths, normal on the spread): a plume is metres
# wide, does not reach far upstream, and dissolved hydrocarbons decay over tens of metres (20-160 m
# within one standard deviation); they keep a single puff of a patchy plume from passing for a
# source with an implausibly sharp edge.
SHAPE_PRIOR = ((math.log(6.0), 0.7), (math.log(6.0), 0.7), (math.log(60.0), 1.0), (0.15, 0.3))
SHAPE_LOG_NORMALISER = sum(math.log(math.sqrt(2 * math.pi) * sd) for _, sd in SHAPE_PRIOR)
MAX_PATCHINESS = 3.0  # the largest standard deviation of a plume's excess relative to the excess
TAIL_DOF = 4.0  # Student-t errors: a puff or a spike several sigmas out costs logarithmically, not quadratically
WORKERS = os.cpu_count() or 1  # threads sharing a likelihood's blocks
# The fits stop once a step gains less than this share of their cost (scipy's ftol and xtol): the
# cost is a few hundred to a few thousand nats, so 1e-6 is thousandths of a nat, far below what the
# choices weigh (a nat or more); scipy's 1e-8 spent half the fits' 100 evaluations creeping
FIT_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Observations:
    """Readings averaged per bin: positions (n, 2), mean values (n,), readings per bin (n,)."""

    xy: np.ndarray
    values: np.ndarray
    counts: np.ndarray

    def __len__(self) -> int:
        return len(self.values)


def decluster(xy, values, bin_m: float) -> Observations:
    """One observation per occupied ``bin_m`` square: the mean position and the mean reading."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    values = np.asarray(values, dtype=float)
    _, inverse, counts = np.unique(np.floor(xy / bin_m).astype(np.int64), axis=0,
                                   return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 2))
    np.add.at(sums, inverse, xy)
    return Observations(sums / counts[:, None], np.bincount(inverse, values) / counts, counts)


@dataclass(frozen=True)
class NoiseModel:
    """The spread of one observation about the forward model: variance ``sigma^2 + (patchiness *
    excess)^2``, the sensor's and the background's noise plus a part that grows with the modelled
    excess (a patchy or meandering plume is uncertain in proportion to its strength, so its puffs
    are not taken for sources). The log likelihood is divided by ``inflation``: neighbouring
    observations' errors are correlated, so there are fewer independent ones than bins."""

    sigma: float
    patchiness: float = 0.0
    inflation: float = 1.0


@dataclass
class PlumeFit:
    x: float
    y: float
    towards_deg: float
    shape: PlumeShape
    strength: float
    background: float
    noise: NoiseModel  # fitted sigma and patchiness; the inflation the fit was weighted by
    nll: float  # negative log likelihood, untempered (sum of (r^2 / v + ln v) / 2)
    shape_cost: float  # minus the log prior of the shape
    residual: np.ndarray  # model - observation, per observation
    variance: np.ndarray  # of each observation under the fitted noise model
    data_residuals: np.ndarray  # the (tempered) least-squares residuals of the readings at the fit
    jac_data: np.ndarray  # their Jacobian, per parameter
    jac_prior: np.ndarray  # Jacobian of the prior residuals (shape, sonar target)
    strength_information: float  # Fisher information of the strength (untempered)

    def covariance(self, inflation: float, free: list[int]) -> np.ndarray:
        """Posterior covariance (Gauss-Newton) of the ``free`` parameters (indices into x, y, current,
        width, upstream, decay, spread, sigma, patchiness) with the likelihood tempered by ``inflation``."""
        data, prior = self.jac_data[:, free], self.jac_prior[:, free]
        return np.linalg.pinv(data.T @ data * (self.noise.inflation / inflation) + prior.T @ prior)

    def position_sd_m(self, inflation: float, current_known: bool) -> float:
        """The position's standard deviation, the other parameters marginalised (Laplace), from the
        sandwich covariance ``H^-1 (B + P) H^-1`` (H: the curvature of the log posterior, B: the
        spread of the observations' scores, neighbours correlated by ``inflation``, P: the prior's
        curvature): a field the model does not describe (a patchy plume) widens it; one it does
        gives ``H^-1``."""
        free = free_parameters(current_known)
        scale = math.sqrt(self.noise.inflation / inflation)
        data, residuals, prior = self.jac_data[:, free] * scale, self.data_residuals * scale, self.jac_prior[:, free]
        n = len(self.residual)
        scores = residuals[:n, None] * data[:n] + residuals[n:, None] * data[n:]
        prior_curvature = prior.T @ prior
        inverse = np.linalg.pinv(data.T @ data + prior_curvature)
        covariance = inverse @ (inflation * scores.T @ scores + prior_curvature) @ inverse
        return math.sqrt(max(float(np.trace(covariance[:2, :2])) / 2.0, 0.0))

    def shape_spread_m(self, inflation: float, current_known: bool) -> float:
        """The part of the position's standard deviation that the uncertain current, shape and
        noise add to that with them held (the law of total variance, Laplace)."""
        held = self.covariance(inflation, [0, 1])
        return math.sqrt(max(self.position_sd_m(inflation, current_known) ** 2 - float(np.trace(held)) / 2.0, 0.0))


def gains(candidates: np.ndarray, obs: Observations, directions: np.ndarray, shape: PlumeShape,
           noise: NoiseModel) -> np.ndarray:
    """log likelihood ratio over a flat field, (directions, candidates), of a plume from each
    candidate (background and strength >= 0 profiled; compiled, ``_likelihood``), the candidates
    shared among WORKERS threads."""
    candidates = np.ascontiguousarray(candidates, dtype=float).reshape(-1, 2)
    xy = np.ascontiguousarray(obs.xy, dtype=float)
    centred = np.ascontiguousarray(obs.values - obs.values.mean(), dtype=float)
    towards = np.ascontiguousarray(directions, dtype=float).reshape(-1)
    out = np.zeros((len(towards), len(candidates)))
    block = max(1, -(-len(candidates) // WORKERS))

    def fill(start: int) -> None:
        _likelihood.plume_gains(candidates, xy, centred, towards, shape.width_m, shape.upstream_m,
                                shape.decay_m, shape.spread_per_m, noise.sigma, noise.patchiness,
                                noise.inflation, out, start, min(start + block, len(candidates)))

    starts = range(0, len(candidates), block)
    if len(starts) == 1:
        fill(0)
    else:  # the kernel leaves the GIL: the blocks share the cores
        list(_blocks().map(fill, starts))
    return out


@functools.cache
def _blocks() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=WORKERS, thread_name_prefix="gains")


os.register_at_fork(after_in_child=_blocks.cache_clear)  # a forked worker has none of its parent's threads


def unpack(p: np.ndarray) -> tuple[float, float, float, PlumeShape]:
    """A fit's source, current (degrees true) and shape from its parameters; given rows of them, each
    value is a column (one plume per row, as ``plume_shape`` broadcasts them)."""
    if np.ndim(p) == 2:
        return p[:, 0:1], p[:, 1:2], np.degrees(p[:, 2:3]), PlumeShape(*np.exp(p[:, 3:6]).T[:, :, None], p[:, 6:7])
    return p[0], p[1], math.degrees(p[2]) % 360.0, PlumeShape(*np.exp(p[3:6]), p[6])


def finite_differences(batch, p: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The Jacobian of ``batch`` (rows of parameters -> rows of residuals) at ``p`` by forward
    differences, all in one call: scipy's '2-point' steps (sqrt(eps) relative, turned back at an
    upper bound)."""
    step = np.sqrt(np.finfo(float).eps) * np.where(p >= 0, 1.0, -1.0) * np.maximum(1.0, np.abs(p))
    step = np.where(p + step > hi, -step, step)
    step = (p + step) - p  # exactly representable
    rows = batch(np.vstack([p, p + np.diag(step)]))
    return ((rows[1:] - rows[0]) / step[:, None]).T


def solve(batch, start, lo, hi):
    """scipy's bounded least squares of ``batch`` (rows of parameters -> rows of residuals) from
    ``start`` within ``lo``..``hi``, as both of the estimate's non-linear fits run it: scaled by
    the Jacobian (``finite_differences``, one batched call), at most 100 evaluations, stopped at
    FIT_TOLERANCE."""
    from scipy.optimize import least_squares
    return least_squares(lambda p: batch(p[None])[0], start, bounds=(lo, hi), x_scale="jac", max_nfev=100,
                         ftol=FIT_TOLERANCE, xtol=FIT_TOLERANCE,
                         jac=lambda p: finite_differences(batch, p, np.asarray(hi)))


def fit_plume(obs: Observations, start: tuple[float, float, float], shape: PlumeShape, noise: NoiseModel,
         box: tuple[float, float, float, float], current: tuple[float, float] | None, min_noise: float,
         target: SonarTarget | None = None) -> PlumeFit:
    """Maximum a posteriori source (within ``box`` = x_lo, y_lo, x_hi, y_hi), current, shape and
    noise (sigma, patchiness), background and strength profiled inside (compiled, ``_likelihood``);
    the log likelihood is tempered by ``noise.inflation``. ``current``: the direction's bounds (degrees; equal: held), or
    None (free). With an acoustic ``target``: its Gaussian as two more residuals."""
    x0 = np.array([start[0], start[1], math.radians(start[2]), math.log(shape.width_m),
                   math.log(shape.upstream_m), math.log(shape.decay_m), shape.spread_per_m,
                   math.log(max(noise.sigma, min_noise)), max(noise.patchiness, 0.05)])
    lo = [box[0], box[1], -np.inf] + [math.log(b[0]) for b in SHAPE_BOUNDS[:3]] + [SHAPE_BOUNDS[3][0],
                                                                                 math.log(min_noise), 0.0]
    hi = [box[2], box[3], np.inf] + [math.log(b[1]) for b in SHAPE_BOUNDS[:3]] + [SHAPE_BOUNDS[3][1],
                                                                                 np.inf, MAX_PATCHINESS]
    if current is not None:  # the direction within its bounds (held: a tiny box, least_squares needs lo < hi)
        centre = (current[0] + current[1]) / 2.0
        x0[2] = math.radians(centre + (start[2] - centre + 180.0) % 360.0 - 180.0)
        lo[2], hi[2] = math.radians(current[0]) - 1e-6, math.radians(current[1]) + 1e-6
    x0 = np.clip(x0, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
    log_floor = 2 * math.log(0.5 * min_noise)  # ln v - log_floor > 0: a residual's square root
    temper = 1.0 / math.sqrt(noise.inflation)

    xy, values = np.ascontiguousarray(obs.xy, dtype=float), np.ascontiguousarray(obs.values, dtype=float)

    def model(rows):
        """Per row of parameters: the residuals, the observations' variances, strength, background."""
        return _likelihood.plume_rows(xy, values, np.ascontiguousarray(rows, dtype=float))

    def residuals(rows):
        residual, variance, _, _ = model(rows)
        parts = [data_residuals(residual, variance, log_floor) * temper, shape_residuals(rows)]
        if target is not None:
            parts.append(np.column_stack([(rows[:, 0] - target.x) / target.sd_m, (rows[:, 1] - target.y) / target.sd_m]))
        return np.concatenate(parts, axis=-1)

    solution = solve(residuals, x0, lo, hi)
    sx, sy, towards, s = unpack(solution.x)
    residual, variance, a, b = (v[0] for v in model(solution.x[None]))
    nll = float(np.sum(nll_terms(residual, variance)))
    shape_cost = 0.5 * float(np.sum(shape_residuals(solution.x) ** 2))
    fitted = NoiseModel(math.exp(solution.x[7]), float(solution.x[8]), noise.inflation)
    f = plume_shape(obs.xy[:, 0] - sx, obs.xy[:, 1] - sy, towards, s)
    weights = 1.0 / variance
    centred = f - float(weights @ f) / float(weights.sum())
    rows = 2 * len(obs)
    return PlumeFit(float(sx), float(sy), towards, s, float(a), float(b), fitted, nll, shape_cost,
                    residual, np.array(variance), solution.fun[:rows], solution.jac[:rows], solution.jac[rows:],
                    float(weights @ centred**2))


def free_parameters(current_known: bool, noise: bool = True) -> list[int]:
    """Indices into a fit's parameters (x, y, current, width, upstream, decay, spread, sigma,
    patchiness) of those free in it: all but the current when it is known, and sigma and
    patchiness (last) only with ``noise``."""
    return [i for i in range(9 if noise else 7) if not (current_known and i == 2)]


def data_residuals(residual: np.ndarray, variance: np.ndarray, log_floor: float) -> np.ndarray:
    """Residuals whose half squares sum to the Student-t negative log likelihood of the errors
    (TAIL_DOF degrees of freedom, scale sqrt(variance)) plus half the number of observations times
    ``-log_floor`` (which keeps the square roots real: ``log_floor`` below every ``ln variance``)."""
    z2 = residual**2 / variance
    return np.concatenate([np.sign(residual) * np.sqrt((TAIL_DOF + 1) * np.log1p(z2 / TAIL_DOF)),
                           np.sqrt(np.log(variance) - log_floor)], axis=-1)


def no_plume_nll(obs: Observations, min_noise: float) -> float:
    """Negative log likelihood, in the fits' terms, of a field with no plume: a flat background,
    or a background plane (level and gradient) at the BIC's price of the gradient, whichever is
    the better (sigma fitted, Student-t errors): a trend in the background is not a plume."""
    from scipy.optimize import least_squares
    log_floor = 2 * math.log(0.5 * min_noise)
    values = obs.values
    design = np.column_stack([np.ones(len(values)), obs.xy - obs.xy.mean(axis=0)])
    best = math.inf
    for columns, price in ((1, 0.0), (3, math.log(max(len(values), 2)))):
        start = np.linalg.lstsq(design[:, :columns], values, rcond=None)[0]
        spread = max(float(np.std(values - design[:, :columns] @ start)), min_noise)

        def residuals(p, columns=columns):
            return data_residuals(values - design[:, :columns] @ p[:columns],
                                   np.full(len(values), math.exp(2 * p[columns])), log_floor)

        solution = least_squares(residuals, [*start, math.log(spread)],
                                 bounds=([-np.inf] * columns + [math.log(min_noise)], np.inf))
        variance = np.full(len(values), math.exp(2 * solution.x[columns]))
        nll = float(np.sum(nll_terms(values - design[:, :columns] @ solution.x[:columns], variance)))
        best = min(best, nll + price)
    return best


def nll_terms(residual: np.ndarray, variance: np.ndarray) -> np.ndarray:
    """Per observation, the Student-t negative log likelihood (without its constant)."""
    return 0.5 * (TAIL_DOF + 1) * np.log1p(residual**2 / variance / TAIL_DOF) + 0.5 * np.log(variance)


def shape_residuals(p: np.ndarray) -> np.ndarray:
    """The shape's prior residuals of a fit's parameters (or of each row of them)."""
    mean, sd = np.array(SHAPE_PRIOR).T
    return (p[..., 3:7] - mean) / sd


def modes(scores: np.ndarray, points: np.ndarray, count: int, separation: float) -> list[int]:
    """Indices of the ``count`` best points at least ``separation`` apart (greedy)."""
    chosen: list[int] = []
    for index in np.argsort(scores)[::-1]:
        if not np.isfinite(scores[index]):
            break
        if all(math.dist(points[index], points[c]) >= separation for c in chosen):
            chosen.append(int(index))
            if len(chosen) == count:
                break
    return chosen


def marginal(log_ratio: np.ndarray, span_deg: float) -> np.ndarray:
    """log of the direction-averaged likelihood ratio; the directions cover ``span_deg`` of 360."""
    from scipy.special import logsumexp
    return logsumexp(log_ratio, axis=0) - math.log(log_ratio.shape[0]) + math.log(span_deg / 360.0)


def correlation_inflation(obs: Observations, residual: np.ndarray, distance: float,
                           where: np.ndarray | None = None) -> float:
    """Variance inflation (1 + rho) / (1 - rho) from the correlation rho of a fit's residuals at
    neighbouring observations (pairs with one of them ``where``, if given): white noise gives 1,
    a smooth misfit up to 20."""
    from scipy.spatial import cKDTree
    pairs = cKDTree(obs.xy).query_pairs(distance, output_type="ndarray")
    if where is not None:
        pairs = pairs[where[pairs[:, 0]] | where[pairs[:, 1]]]
    if len(pairs) < 10:
        return 1.0
    a, b = residual[pairs[:, 0]], residual[pairs[:, 1]]
    rho = float(np.clip(np.sum(a * b) / max(np.sum(0.5 * (a * a + b * b)), 1e-300), 0.0, 0.9))
    return min((1 + rho) / (1 - rho), 20.0)

