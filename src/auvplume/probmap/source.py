"""Where is the seep? The posterior over the source position from PAH readings and sonar targets.

Model (documented for users in apps/pProbMapper/README.md):

* **Forward model** (``auvplume.probmap.plume``): a reading at ``p`` is
  ``b + A * shape(p - s; current, width, upstream, decay, spread) + e``, with ``s`` the source,
  ``A >= 0`` its strength, ``b`` the background and ``e`` noise of standard deviation ``sigma``.
* **Observations, not visits.** Readings are averaged in square bins of ``bin_m`` (about the
  distance over which successive readings are correlated by the sensor's response and the
  plume's patchiness). Each bin is one observation whatever the number of readings in it, so
  a place crossed five times weighs as much as one crossed once, and the same field sampled
  twice as densely gives the same answer. Given the readings' times, each is first placed where
  the vehicle was ``sensor_lag_s`` earlier (``auvplume.probmap.track.undo_lag``: the mean delay
  of the fluorometer's first-order response).
* **Nuisance parameters.** ``b`` and ``A`` are profiled (least squares, ``A >= 0``, weighted by
  the variances below) at every candidate source. The current direction is marginalised over
  ``directions`` directions when no current is given (the plume's own asymmetry tells where the
  water went). The shape (width, upstream length, decay, spread) and the noise (``sigma``,
  patchiness) are estimated by a non-linear fit started from the best candidates, the source
  within ``margin_m`` of a raised reading, under the weak priors of ``SHAPE_PRIOR``.
* **Likelihood** (``NoiseModel``): an observation's error is Student-t (``TAIL_DOF``) with
  variance ``sigma^2 + (patchiness * A * shape)^2``: a patchy plume is uncertain in proportion to
  its strength and its puffs are not taken for sources. The log likelihood is divided by the
  variance inflation of the correlation of neighbouring standardised residuals where the PAH is
  (``_correlation_inflation``): a field the model does not describe gets a wider posterior.
* **Sonar prior** (``SonarPrior``): a mixture of a Gaussian at each acoustic target (the mean of
  the detections grouped within ``sonar_group_m``, with standard deviation ``sonar_sd_m``
  combined with their scatter) and, with weight ``sonar_miss``, a uniform floor over the map for
  a seep the sonar missed; a false target (fish, seabed) has no PAH, so the likelihood there is
  flat and the floor lets the PAH win. No target: the uniform prior alone. A fit held at a
  target loses to the PAH's own only beyond ``VUONG_Z`` standard errors of the per-observation
  log likelihood differences (Vuong's test for misspecified models).
* **Posterior** ``p(s | readings, sonar) ~ prior(s) * likelihood(s)``; the estimate is its mode
  (sub-cell, from the fit), with two rules for real plumes (puffs, bursts, meanders: the
  brightest readings lie downstream, never upstream, of the seep). An acoustic target is the
  source when the chosen fit is held at it, or the PAH's source lies downstream of it with
  raised readings near it: the waypoint is the target, which the PAH confirms and does not move
  (``_acoustic_source``); a target with much PAH well upstream of it is not. Otherwise the
  fit's source is moved up the current to the upstream edge of the raised readings its plume
  does not explain or, when the fit is patchy (a puff plume, which starts at its source), of all
  raised readings, those its upstream tail explains included (``_upstream_edge``, at most
  ``EDGE_MAX_MOVE_M``). A water-current estimate, where the vehicle
  has one, bounds the plume's direction to within ``CURRENT_WINDOW_DEG`` of it.
* **Uncertainty**, per evidence regime (``SourceEstimate.regime``): at a target,
  ``sqrt(-2 ln(1 - confidence))`` times its standard deviation; from the PAH, the radius of the
  circle around the fit that holds ``confidence`` (90 %) of the posterior mass with the shape
  held, combined in quadrature with the spread the shape's and current's uncertainty adds (law
  of total variance, Laplace) and the move to the edge. Each is scaled by ``RADIUS_SCALE``,
  calibrated over ``benchmarks/localisation.py`` (seed 0, checked on seed 1): the model's
  radius is honest only where the field is the model's.
* **Is there a source at all?** ``P = logistic(logit(prior) + log B)``, ``prior`` the
  ``prior_probability`` of a seep in the area, or ``target_probability`` when the sonar saw a
  target (the detector reports bubble columns; few are fish or seabed), ``B`` the
  Laplace approximation of the Bayes factor of a plume against a field without one (flat, or a
  background plane at the BIC's price of its gradient: a trend is not a seep; the source,
  current, shape and strength integrated over their priors, the sonar prior among them; the
  patchiness by BIC). A sonar target without PAH never gives a sample: its odds are a few
  hundred and its prior four to one, the Occam factor of a plume fitted to noise far more
  (``log B`` of -4 to -9), while a weak plume at a target (1-2 noise levels) is sampled. A sample waypoint needs
  ``P >= min_probability``.
* **Map**: per cell, the likelihood of the source there relative to the best cell and, when
  what the best fit leaves unexplained is worth a second source by the BIC, that second
  source's relative likelihood: two seeps both show, the estimate is the stronger.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial import cKDTree
from scipy.special import logsumexp

from auvplume.probmap.model import MapConfig, check_all, estimate_background, logistic, logit
from auvplume.probmap.plume import PlumeShape, current_frame, plume_shape
from auvplume.probmap.track import undo_lag
from auvplume.survey import group_detections
from auvplume.tunable import check_tunables, same_as, tunable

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
VUONG_Z = 2.5  # standard errors by which the PAH must prefer another place to override an acoustic target
TAIL_DOF = 4.0  # Student-t errors: a puff or a spike several sigmas out costs logarithmically, not quadratically
MAX_CELLS = 400_000  # candidates x observations per vectorised block
# the source and the raised readings (a plume drifts downstream of its source, so its upstream
# edge is where the source is, and PAH far upstream of an acoustic target is not its plume)
RAISED_SIGMAS = 3.0  # an observation this many noise levels above the background is raised
UPSTREAM_REACH_M = 6.0  # how far upstream of its source a plume's readings are raised (diffusion, meander)
UPSTREAM_FRACTION = 0.2  # an acoustic target with more of the raised readings that far upstream is not the source
CONE_BASE_M, CONE_SLOPE = 6.0, 0.5  # the plume's half-width at its source and its widening per metre
CONFIRM_REACH_M = 60.0  # a PAH source this far downstream of an acoustic target confirms the target
CONFIRM_NEAR_M = 25.0  # if EDGE_RANK raised observations lie this close to it, downstream (a puff
# plume's narrow start is often missed between lanes 10 m apart; seed 0: 12 m gave a fused p90 of 11.2 m, 25 m 9.2 m)
EDGE_RANK = 3  # the upstream edge is the third most upstream raised observation (one or two may be spikes)
EDGE_MAX_MOVE_M = 6.0  # the source is moved at most this far up to the edge (a meander puts PAH upstream too)
# a water-current estimate (a DVL's or ADCP's, averaged over the mission) bounds the plume's direction
# to within CURRENT_WINDOW_DEG of it (the meander and the estimate's error), unless it is slower than
# MIN_CURRENT_M_S (its direction then means nothing)
CURRENT_WINDOW_DEG = 30.0
MIN_CURRENT_M_S = 0.02
PATCHY = 0.25  # a fit's patchiness above which (or residual correlation inflation above PATCHY_INFLATION)
PATCHY_INFLATION = 2.5  # the plume is not the model's: the "pah-patchy" regime
# the 90 % radius, calibrated per evidence regime over benchmarks/localisation.py (seed 0; checked on seed 1)
RADIUS_SCALE = {"target": 0.72, "pah": 1.8, "pah-patchy": 2.9}  # seed 0 (sea): 97, -, 19 waypoints; "pah": the static fields' (sea: too few)


@dataclass(frozen=True)
class SourceConfig:
    bin_m: float = tunable(2.0, "Readings within one square of this size are one observation (so a place "
                           "visited often does not weigh more)", lo=0.1)
    grid_m: float = tunable(2.0, "Step of the source map, m (cells centred on multiples of it)", lo=0.1)
    margin_m: float = 10.0
    directions: int = 12
    current_towards_deg: float | None = tunable(
        None, "Direction the current flows to, degrees true; default: unknown, estimated from the plume "
        "(marginalised over all directions)", lo=0.0, hi=360.0)
    prior_probability: float = tunable(0.01, "Prior probability of a seep in the surveyed area",
                                       lo=1e-9, hi=1 - 1e-9)
    target_probability: float = tunable(
        0.8, "Prior probability of a seep in the surveyed area when the sonar saw a target (bubbles, or a "
        "fish or the seabed)", lo=1e-9, hi=1 - 1e-9)
    min_probability: float = tunable(
        0.9, "A sample waypoint needs the PAH to make a seep at least this probable", lo=1e-9, hi=1 - 1e-9)
    min_noise: float = same_as(MapConfig, "min_noise")
    sonar_sd_m: float = tunable(1.0, "Standard deviation of an acoustic target's position as a seep "
                                "position, m (navigation, bubble drift)", lo=0.01)
    sonar_miss: float = tunable(0.2, "Prior weight of a seep away from every acoustic target (missed by "
                                "the sonar); the rest is shared by the targets", lo=1e-6, hi=1.0)
    # the live detector scatters one bubble column's detections up to 3.5 m from it (demo missions)
    sonar_group_m: float = tunable(8.0, "Detections within this distance are one acoustic target, m",
                                   lo=0.1)
    confidence: float = 0.9
    sensor_lag_s: float = tunable(3.0, "Mean delay of a PAH reading behind the position it was taken at: the "
                                  "fluorometer's first-order response time, s (undone along the track; 0: none)",
                                  lo=0.0, hi=60.0)
    shape: PlumeShape = field(default_factory=PlumeShape)

    def __post_init__(self) -> None:
        check_tunables(self)
        check_all([
            (self.margin_m >= 0, "margin_m must be >= 0"),
            (self.directions >= 1, "directions must be >= 1"),
            (0 < self.confidence < 1, "confidence must be in (0, 1)"),
        ])


@dataclass(frozen=True)
class SonarTarget:
    x: float
    y: float
    sd_m: float
    detections: int


class SonarPrior:
    """The acoustic targets as a prior on the source: Gaussians plus a uniform floor."""

    def __init__(self, targets: list[SonarTarget], miss: float):
        self.targets = list(targets)
        self.miss = miss if self.targets else 1.0

    @classmethod
    def from_detections(cls, detections, config: SourceConfig) -> SonarPrior:
        """Group detections (n, 2 or 3: x, y[, radius]) within ``sonar_group_m`` into targets."""
        points = np.asarray(detections, dtype=float).reshape(-1, np.shape(detections)[-1] if len(detections) else 2)
        points = points[:, :2]
        targets = []
        if len(points):
            labels = group_detections(points, config.sonar_group_m)
            for label in range(int(labels.max()) + 1):
                members = points[labels == label]
                scatter = float(members.var(axis=0).sum() / 2.0)
                sd = math.sqrt(config.sonar_sd_m**2 + scatter / len(members))
                x, y = members.mean(axis=0)
                targets.append(SonarTarget(float(x), float(y), sd, len(members)))
        return cls(targets, config.sonar_miss)

    def log_density(self, points: np.ndarray, area_m2: float) -> np.ndarray:
        """log prior density (per m^2) at points (..., 2) of a map of ``area_m2``."""
        points = np.asarray(points, dtype=float)
        terms = [np.full(points.shape[:-1], math.log(self.miss / area_m2))]
        weight = (1.0 - self.miss) / max(len(self.targets), 1)
        for t in self.targets:
            d2 = (points[..., 0] - t.x) ** 2 + (points[..., 1] - t.y) ** 2
            terms.append(math.log(weight / (2 * math.pi * t.sd_m**2)) - d2 / (2 * t.sd_m**2))
        return logsumexp(np.stack(terms), axis=0)

    def nearest(self, x: float, y: float) -> SonarTarget | None:
        if not self.targets:
            return None
        return min(self.targets, key=lambda t: math.hypot(t.x - x, t.y - y))


NO_SONAR = SonarPrior([], 1.0)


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
        free = _free_parameters(current_known)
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


@dataclass
class SourceEstimate:
    x: float
    y: float
    radius_m: float  # around (x, y), holding ``confidence`` of the seep's positions (calibrated per regime)
    probability: float  # P(a source in the surveyed area) from the PAH
    detected: bool  # probability >= min_probability: worth a sample
    fit: PlumeFit
    noise: NoiseModel  # of the estimate's fit, with the inflation the posterior uses
    observations: int
    sonar_target: SonarTarget | None  # the acoustic target the estimate leans on, if any
    map: SourceMap
    regime: str = "pah"  # what the waypoint stands on: "target" (acoustic, the PAH confirms it), "pah"
    # (the PAH, a plume like the model's) or "pah-patchy" (the PAH of a patchy, meandering plume)


def _profile(f: np.ndarray, y: np.ndarray, noise: NoiseModel):
    """Per row of ``f`` (rows, observations: a plume's unit shape from each candidate) the
    background ``b``, the strength ``a >= 0``, the observations' variances and the log likelihood
    ratio against a flat field of noise ``sigma``. ``a`` is first fitted by ordinary least
    squares; with a patchy plume the variances it implies then weight a second fit of ``(b, a)``."""
    y = np.asarray(y, dtype=float)
    mean = float(y.mean())
    yc = (y - mean).astype(f.dtype)
    n = f.shape[1]
    s2 = noise.sigma**2
    fsum = f.sum(axis=1, dtype=float)
    sfy = (f @ yc).astype(float)
    sff = np.einsum("ij,ij->i", f, f).astype(float) - fsum**2 / n
    a = np.where(sfy > 0, sfy / np.maximum(sff, 1e-12), 0.0)
    if noise.patchiness == 0.0:
        return mean - a * fsum / n, a, s2, 0.5 * a * sfy / s2 / noise.inflation
    variance = s2 + (noise.patchiness * a[:, None].astype(f.dtype) * f) ** 2
    w = 1.0 / variance
    wf = w * f
    sw, swf = w.sum(axis=1, dtype=float), wf.sum(axis=1, dtype=float)
    swff = np.einsum("ij,ij->i", wf, f).astype(float)
    swy, swfy = (w @ yc).astype(float), (wf @ yc).astype(float)
    swyy = (w @ (yc * yc)).astype(float)
    det = np.maximum(sw * swff - swf**2, 1e-300)
    a = np.maximum((sw * swfy - swf * swy) / det, 0.0)
    b = (swy - a * swf) / sw
    chi2 = swyy - 2 * b * swy - 2 * a * swfy + b * b * sw + 2 * a * b * swf + a * a * swff
    log_det = np.log(variance * (1.0 / s2)).sum(axis=1, dtype=float)
    flat = float(np.dot(yc, yc)) / s2
    return mean + b, a, variance, 0.5 * (flat - chi2 - log_det) / noise.inflation


def _gains(candidates: np.ndarray, obs: Observations, directions: np.ndarray, shape: PlumeShape,
           noise: NoiseModel) -> np.ndarray:
    """log likelihood ratio over a flat field, (directions, candidates), of a plume from each
    candidate (background and strength >= 0 profiled)."""
    n = len(obs)
    xy = obs.xy.astype(np.float32)
    out = np.zeros((len(directions), len(candidates)))
    block = max(1, MAX_CELLS // max(n, 1))
    for start in range(0, len(candidates), block):
        cand = candidates[start:start + block].astype(np.float32)
        dx = xy[None, :, 0] - cand[:, None, 0]
        dy = xy[None, :, 1] - cand[:, None, 1]
        for i, towards in enumerate(directions):
            out[i, start:start + block] = _profile(plume_shape(dx, dy, towards, shape), obs.values, noise)[3]
    return out


def _unpack(p: np.ndarray) -> tuple[float, float, float, PlumeShape]:
    return p[0], p[1], math.degrees(p[2]) % 360.0, PlumeShape(*np.exp(p[3:6]), p[6])


def _fit(obs: Observations, start: tuple[float, float, float], shape: PlumeShape, noise: NoiseModel,
         box: tuple[float, float, float, float], current: tuple[float, float] | None, min_noise: float,
         target: SonarTarget | None = None) -> PlumeFit:
    """Maximum a posteriori source (within ``box`` = x_lo, y_lo, x_hi, y_hi), current, shape and
    noise (sigma, patchiness), background and strength profiled inside; the log likelihood is
    tempered by ``noise.inflation``. ``current``: the direction's bounds (degrees; equal: held), or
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

    def model(p):
        sx, sy, towards, s = _unpack(p)
        f = plume_shape(obs.xy[:, 0] - sx, obs.xy[:, 1] - sy, towards, s)
        b, a, variance, _ = _profile(f[None, :], obs.values, NoiseModel(math.exp(p[7]), p[8]))
        variance = np.broadcast_to(variance, (1, len(obs)))[0]
        return b[0] + a[0] * f - obs.values, variance, a[0], b[0]

    def residuals(p):
        residual, variance, _, _ = model(p)
        data = _data_residuals(residual, variance, log_floor) * temper
        if target is None:
            return np.concatenate([data, _shape_residuals(p)])
        return np.concatenate([data, _shape_residuals(p),
                               [(p[0] - target.x) / target.sd_m, (p[1] - target.y) / target.sd_m]])

    solution = least_squares(residuals, x0, bounds=(lo, hi), x_scale="jac", max_nfev=100)
    sx, sy, towards, s = _unpack(solution.x)
    residual, variance, a, b = model(solution.x)
    nll = float(np.sum(_nll_terms(residual, variance)))
    shape_cost = 0.5 * float(np.sum(_shape_residuals(solution.x) ** 2))
    fitted = NoiseModel(math.exp(solution.x[7]), float(solution.x[8]), noise.inflation)
    f = plume_shape(obs.xy[:, 0] - sx, obs.xy[:, 1] - sy, towards, s)
    weights = 1.0 / variance
    centred = f - float(weights @ f) / float(weights.sum())
    rows = 2 * len(obs)
    return PlumeFit(float(sx), float(sy), towards, s, float(a), float(b), fitted, nll, shape_cost,
                    residual, np.array(variance), solution.fun[:rows], solution.jac[:rows], solution.jac[rows:],
                    float(weights @ centred**2))


def _free_parameters(current_known: bool, noise: bool = True) -> list[int]:
    """Indices into a fit's parameters (x, y, current, width, upstream, decay, spread, sigma,
    patchiness) of those free in it: all but the current when it is known, and sigma and
    patchiness (last) only with ``noise``."""
    return [i for i in range(9 if noise else 7) if not (current_known and i == 2)]


def _data_residuals(residual: np.ndarray, variance: np.ndarray, log_floor: float) -> np.ndarray:
    """Residuals whose half squares sum to the Student-t negative log likelihood of the errors
    (TAIL_DOF degrees of freedom, scale sqrt(variance)) plus half the number of observations times
    ``-log_floor`` (which keeps the square roots real: ``log_floor`` below every ``ln variance``)."""
    z2 = residual**2 / variance
    return np.concatenate([np.sign(residual) * np.sqrt((TAIL_DOF + 1) * np.log1p(z2 / TAIL_DOF)),
                           np.sqrt(np.log(variance) - log_floor)])


def _no_plume_nll(obs: Observations, min_noise: float) -> float:
    """Negative log likelihood, in the fits' terms, of a field with no plume: a flat background,
    or a background plane (level and gradient) at the BIC's price of the gradient, whichever is
    the better (sigma fitted, Student-t errors): a trend in the background is not a plume."""
    log_floor = 2 * math.log(0.5 * min_noise)
    values = obs.values
    design = np.column_stack([np.ones(len(values)), obs.xy - obs.xy.mean(axis=0)])
    best = math.inf
    for columns, price in ((1, 0.0), (3, math.log(max(len(values), 2)))):
        start = np.linalg.lstsq(design[:, :columns], values, rcond=None)[0]
        spread = max(float(np.std(values - design[:, :columns] @ start)), min_noise)

        def residuals(p, columns=columns):
            return _data_residuals(values - design[:, :columns] @ p[:columns],
                                   np.full(len(values), math.exp(2 * p[columns])), log_floor)

        solution = least_squares(residuals, [*start, math.log(spread)],
                                 bounds=([-np.inf] * columns + [math.log(min_noise)], np.inf))
        variance = np.full(len(values), math.exp(2 * solution.x[columns]))
        nll = float(np.sum(_nll_terms(values - design[:, :columns] @ solution.x[:columns], variance)))
        best = min(best, nll + price)
    return best


def _nll_terms(residual: np.ndarray, variance: np.ndarray) -> np.ndarray:
    """Per observation, the Student-t negative log likelihood (without its constant)."""
    return 0.5 * (TAIL_DOF + 1) * np.log1p(residual**2 / variance / TAIL_DOF) + 0.5 * np.log(variance)


def _shape_residuals(p: np.ndarray) -> np.ndarray:
    return np.array([(value - mean) / sd for value, (mean, sd) in zip(p[3:7], SHAPE_PRIOR)])


def _modes(scores: np.ndarray, points: np.ndarray, count: int, separation: float) -> list[int]:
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


def _marginal(log_ratio: np.ndarray, span_deg: float) -> np.ndarray:
    """log of the direction-averaged likelihood ratio; the directions cover ``span_deg`` of 360."""
    return logsumexp(log_ratio, axis=0) - math.log(log_ratio.shape[0]) + math.log(span_deg / 360.0)


def locate_source(xy, values, config: SourceConfig | None = None, sonar: SonarPrior = NO_SONAR,
                  noise: float | None = None, times=None, current=None) -> SourceEstimate | None:
    """The source estimate from PAH readings at positions xy (n, 2), or None with too few readings
    to fit the model. ``noise`` is the background noise of one reading if known (it only seeds
    the search; the fit's residual error is the one used). ``times``: when each reading was
    taken, so the sensor's lag (``sensor_lag_s``) is undone along the track. ``current``: the
    vehicle's estimate of the water current (m/s east, north; averaged over the mission), which
    bounds the plume's direction to within ``CURRENT_WINDOW_DEG`` of it; a held
    ``current_towards_deg`` wins."""
    cfg = config or SourceConfig()
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if times is not None:
        xy = undo_lag(times, xy, cfg.sensor_lag_s)
    obs = decluster(xy, values, cfg.bin_m)
    n = len(obs)
    if n <= NUM_PARAMETERS + 2:
        return None
    # candidate sources: a grid aligned to the local origin, within margin_m of an observation
    step = cfg.grid_m
    low = np.floor((obs.xy.min(axis=0) - cfg.margin_m) / step).astype(int)
    high = np.ceil((obs.xy.max(axis=0) + cfg.margin_m) / step).astype(int)
    cols, rows = (high - low + 1).tolist()
    gx, gy = np.meshgrid((low[0] + np.arange(cols)) * step, (low[1] + np.arange(rows)) * step)
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    near, _ = cKDTree(obs.xy).query(grid, distance_upper_bound=cfg.margin_m)
    area = np.isfinite(near).sum() * step**2  # the surveyed area: the sonar prior's floor spreads over it
    known = cfg.current_towards_deg is not None  # the direction held
    measured = _measured_direction(current)
    if known:
        directions, span = np.array([cfg.current_towards_deg % 360.0]), 360.0 / cfg.directions
        bounds = (float(directions[0]),) * 2
    elif measured is not None:  # the plume within CURRENT_WINDOW_DEG of the measured current
        directions = measured + np.linspace(-CURRENT_WINDOW_DEG, CURRENT_WINDOW_DEG, 5)
        span = 2.0 * CURRENT_WINDOW_DEG
        bounds = (measured - CURRENT_WINDOW_DEG, measured + CURRENT_WINDOW_DEG)
    else:
        directions, span = np.arange(cfg.directions) * 360.0 / cfg.directions, 360.0
        bounds = None
    direction_log_width = 0.0 if known else math.log(math.radians(span))  # the direction's uniform prior
    level, robust_noise = estimate_background(obs.values, cfg.min_noise)
    sigma0 = max(noise or robust_noise, cfg.min_noise)
    # a source has raised readings within margin_m of it: elsewhere the posterior is negligible
    # ("raised": 2 sigma above the background, or a fifth of the way up to the highest reading
    # if the plume covered so much of the survey that the background estimate is high)
    floor = float(np.percentile(obs.values, 5))
    raised = obs.xy[obs.values > min(level + 2 * sigma0, floor + 0.2 * (obs.values.max() - floor))]
    if len(raised) >= 3:
        near, _ = cKDTree(raised).query(grid, distance_upper_bound=cfg.margin_m)
    reach = np.isfinite(near)
    candidates = grid[reach]
    coarse = candidates[(np.round(candidates / step).astype(int) % 2 == 0).all(axis=1)]
    if len(coarse) == 0:
        coarse = candidates

    # 1. the best candidates (every other grid node) under the default shape, with and without
    #    the sonar prior
    gains = _gains(coarse, obs, directions, cfg.shape, NoiseModel(sigma0))
    pah_score = _marginal(gains, span)
    separation = 3 * cfg.shape.width_m
    starts = set(_modes(pah_score, coarse, 2, separation))
    starts |= set(_modes(pah_score + sonar.log_density(coarse, area), coarse, 1, separation))

    # 2. fit source, current, shape and noise from each (the source near raised readings); the
    #    likelihood is tempered by the correlation of the best fit's neighbouring standardised
    #    residuals (model error is not white)
    fits, held_at = [], []  # held_at: the acoustic target each fit after the PAH's own is held at
    pah_box = (*(candidates.min(axis=0) - step), *(candidates.max(axis=0) + step))
    for i in sorted(starts):
        towards = float(directions[int(np.argmax(gains[:, i]))])
        fits.append(_fit(obs, (*coarse[i], towards), cfg.shape, NoiseModel(sigma0), pah_box, bounds, cfg.min_noise))
    pah_fit = min(fits, key=lambda f: f.nll + f.shape_cost)
    # where the PAH is: the model's excess above sigma, or a reading 2 sigma above the background
    in_plume = np.maximum(pah_fit.residual + obs.values, 0.5 * (obs.values + pah_fit.background)) - pah_fit.background \
        > pah_fit.noise.sigma
    inflation = _correlation_inflation(obs, pah_fit.residual / np.sqrt(pah_fit.variance), 1.5 * cfg.bin_m, in_plume)
    n_eff = n / inflation
    for target in sonar.targets:
        # from the nearest fit's current, and from the current that best explains a plume from the
        # target (a patchy plume can make the fits' current point the wrong way)
        nearest = min(fits, key=lambda f: math.hypot(f.x - target.x, f.y - target.y))
        reach_m = 3 * target.sd_m  # the source stays where the target's Gaussian holds it
        box = (target.x - reach_m, target.y - reach_m, target.x + reach_m, target.y + reach_m)
        start_noise = NoiseModel(nearest.noise.sigma, nearest.noise.patchiness, inflation)
        currents = [nearest.towards_deg]
        at_target = _gains(np.array([[target.x, target.y]]), obs, directions, cfg.shape, NoiseModel(sigma0))[:, 0]
        own = float(directions[int(np.argmax(at_target))])
        if abs((own - nearest.towards_deg + 180) % 360 - 180) > 45:
            currents.append(own)
        for towards in currents:
            fits.append(_fit(obs, (target.x, target.y, towards), nearest.shape, start_noise, box, bounds,
                             cfg.min_noise, target))
            held_at.append(target)
    flat_nll = _no_plume_nll(obs, cfg.min_noise)

    def log_posterior(f: PlumeFit) -> float:
        return -f.nll / inflation - f.shape_cost + float(sonar.log_density(np.array([f.x, f.y]), area))

    def acoustic_score(f: PlumeFit) -> float:
        """A fit held at an acoustic target against the best PAH fit: the PAH overrides the target
        only where its preference is beyond VUONG_Z standard errors of the per-observation log
        likelihood differences (Vuong's test: a patchy plume is not the model, and one puff
        downstream must not outweigh the sonar)."""
        differences = _nll_terms(f.residual, f.variance) - _nll_terms(pah_fit.residual, pah_fit.variance)
        return log_posterior(f) + VUONG_Z * math.sqrt(n * float(np.var(differences)) / inflation)

    scores = [log_posterior(f) for f in fits[:len(starts)]] + [acoustic_score(f) for f in fits[len(starts):]]
    chosen = int(np.argmax(scores))
    best = fits[chosen]
    held = held_at[chosen - len(starts)] if chosen >= len(starts) else None
    free = _free_parameters(known, noise=False)  # position, current, shape
    strength_range = max(float(np.ptp(obs.values)), cfg.min_noise)

    # whether there is a plume: the correlation of the residuals over the whole survey (where it is,
    # above: the correlation inside the plume, where a patchy plume's misfit is)
    whole_inflation = _correlation_inflation(obs, pah_fit.residual / np.sqrt(pah_fit.variance), 1.5 * cfg.bin_m)

    def log_evidence(f: PlumeFit) -> float:
        """log Bayes factor of a plume against a flat field, the source, current, shape and strength
        integrated over their priors (Laplace approximation; uniform priors on the current and on the
        strength up to the range of the readings; the Occam factor at most 1), the patchiness by BIC."""
        log_prior = (float(sonar.log_density(np.array([f.x, f.y]), area)) - f.shape_cost - SHAPE_LOG_NORMALISER
                     - direction_log_width - math.log(strength_range))
        covariance = f.covariance(whole_inflation, _free_parameters(known))[:len(free), :len(free)]
        sign, log_det = np.linalg.slogdet(2 * math.pi * covariance)
        strength_sd = math.sqrt(whole_inflation / max(f.strength_information, 1e-300))
        occam = log_prior + 0.5 * log_det + math.log(math.sqrt(2 * math.pi) * strength_sd) if sign > 0 else -math.inf
        return (flat_nll - f.nll) / whole_inflation + min(occam, 0.0) - 0.5 * math.log(max(n / whole_inflation, 2.0))

    def probability(f: PlumeFit, prior: float = cfg.prior_probability) -> float:
        return float(logistic(logit(prior) + log_evidence(f)))

    if probability(best) < cfg.min_probability <= probability(pah_fit):
        best, held = pah_fit, None  # the sonar target has no PAH worth sampling: follow the PAH alone
    target = _acoustic_source(held, best, _raised(obs, best), sonar)
    if target is None and held is not None:
        best = pah_fit  # PAH well upstream of the target: its plume comes from further up
    # an acoustic target (bubbles, or a fish or the seabed) makes a seep in the area more probable:
    # it decides whether the estimate is worth a sample, not which fit it is (a target the PAH
    # there does not make probable at the plain prior loses to a plume the PAH is sure of)
    prior = max(cfg.prior_probability, cfg.target_probability) if sonar.targets else cfg.prior_probability
    noise_model = NoiseModel(best.noise.sigma, best.noise.patchiness, inflation)

    # 3. the posterior over the map with the fitted shape and noise, and around the estimate in
    #    detail (the current is one for the whole area: near the fitted direction)
    if not known:
        directions, span = best.towards_deg + np.arange(-15.0, 15.1, 7.5), 30.0 + 7.5
    log_like = _marginal(_gains(candidates, obs, directions, best.shape, noise_model), span)
    log_post = log_like + sonar.log_density(candidates, area)
    points, mass = _posterior_mass(obs, best, noise_model, sonar, area, candidates, log_post, step, cfg, known)
    # the map's posterior holds the shape and noise at the fit's; the spread their uncertainty adds
    # is a Gaussian's (its confidence radius is sqrt(-2 ln(1 - confidence)) standard deviations)
    radius = math.hypot(_credible_radius(points, mass, (best.x, best.y), cfg.confidence),
                        math.sqrt(-2 * math.log(1 - cfg.confidence)) * best.shape_spread_m(inflation, known))

    full = np.full(rows * cols, -np.inf)
    full[reach] = log_like
    relative = np.exp(full - log_like.max())
    second, gain = _second_source(obs, best, candidates, directions, span, cfg)
    penalty = 0.5 * NUM_PARAMETERS * math.log(max(n_eff, 2.0)) - logit(cfg.prior_probability)
    if gain > penalty:  # a further seep is worth a source of its own (BIC): show it beside the first
        relative[reach] = np.maximum(relative[reach], np.exp(second - second.max()))
    def cell_index(xy: np.ndarray) -> np.ndarray:
        cell = np.clip(np.round((xy - low * step) / step).astype(int), 0, [cols - 1, rows - 1])
        return cell[:, 1] * cols + cell[:, 0]

    post = np.zeros(rows * cols)
    np.add.at(post, cell_index(points), mass)
    counts = np.zeros(rows * cols)
    np.add.at(counts, cell_index(obs.xy), 1)
    source_map = SourceMap(
        x0=float(low[0] * step), y0=float(low[1] * step), step_m=step,
        log_likelihood=full.reshape(rows, cols),
        relative_likelihood=relative.reshape(rows, cols),
        posterior=post.reshape(rows, cols), observations=counts.reshape(rows, cols))
    p = probability(best, prior)
    if target is not None:  # the bubble column is the seep; the PAH downstream of it confirms it
        x, y, regime = target.x, target.y, "target"
        radius = RADIUS_SCALE[regime] * math.sqrt(-2 * math.log(1 - cfg.confidence)) * target.sd_m
    else:
        # a fit is trusted for the upstream tail it explains unless its errors grow with the plume
        # (a puff plume, which starts at its source): then the source goes to the upstream edge of
        # all raised readings
        (x, y) = _upstream_edge(best, _raised(obs, best, unexplained=best.noise.patchiness <= PATCHY))
        patchy = best.noise.patchiness > PATCHY or inflation > PATCHY_INFLATION
        regime = "pah-patchy" if patchy else "pah"
        radius = RADIUS_SCALE[regime] * math.hypot(radius, math.dist((x, y), (best.x, best.y)))
    return SourceEstimate(x, y, radius, p, p >= cfg.min_probability, best, noise_model, n, target,
                          source_map, regime)


def _measured_direction(current) -> float | None:
    """The direction (degrees true) a measured current (m/s east, north) flows to, or None when
    there is none, it is not finite, or it is slower than MIN_CURRENT_M_S."""
    if current is None:
        return None
    east, north = (float(v) for v in current)
    if not (math.isfinite(east) and math.isfinite(north)) or math.hypot(east, north) < MIN_CURRENT_M_S:
        return None
    return math.degrees(math.atan2(east, north)) % 360.0


def _raised(obs: Observations, fit: PlumeFit, unexplained: bool = False) -> np.ndarray:
    """Positions (k, 2) of the observations clearly above the fit's background (RAISED_SIGMAS);
    with ``unexplained``, only those of which the fit's plume explains less than half."""
    excess = obs.values - fit.background
    raised = excess > RAISED_SIGMAS * fit.noise.sigma
    if unexplained:
        raised &= fit.residual + excess < 0.5 * excess
    return obs.xy[raised]


def _along_across(points: np.ndarray, origin, towards_deg: float) -> tuple[np.ndarray, np.ndarray]:
    return current_frame(points[:, 0] - origin[0], points[:, 1] - origin[1], towards_deg)


def _acoustic_source(held: SonarTarget | None, fit: PlumeFit, raised: np.ndarray,
                     sonar: SonarPrior) -> SonarTarget | None:
    """The acoustic target that is the source: the one the chosen fit is held at, or one the PAH
    source lies downstream of (in the fit's current, within the plume's cone) with raised readings
    near it downstream; either way not one with raised readings well upstream of it (the PAH then
    comes from further up)."""
    def plume_from(t: SonarTarget, towards: float) -> bool:
        along, across = _along_across(raised, (t.x, t.y), towards)
        near = (along >= -3 * t.sd_m) & (np.hypot(along, across) <= CONFIRM_NEAR_M) \
            & (np.abs(across) <= CONE_BASE_M + CONE_SLOPE * np.maximum(along, 0.0))
        return int(near.sum()) >= EDGE_RANK

    def upstream_pah(t: SonarTarget, towards: float) -> bool:
        along, across = _along_across(raised, (t.x, t.y), towards)
        up = (along < -(UPSTREAM_REACH_M + 3 * t.sd_m)) & (np.abs(across) < CONE_BASE_M - along * CONE_SLOPE)
        return len(raised) > 0 and up.sum() > UPSTREAM_FRACTION * len(raised)

    if held is not None:
        return None if upstream_pah(held, fit.towards_deg) else held
    towards = fit.towards_deg
    for t in sorted(sonar.targets, key=lambda t: math.hypot(t.x - fit.x, t.y - fit.y)):
        along, across = current_frame(fit.x - t.x, fit.y - t.y, towards)
        downstream = -3 * t.sd_m <= along <= CONFIRM_REACH_M
        if downstream and abs(across) <= CONE_BASE_M + CONE_SLOPE * max(along, 0.0) \
                and plume_from(t, towards) and not upstream_pah(t, towards):
            return t
    return None


def _upstream_edge(fit: PlumeFit, raised: np.ndarray) -> tuple[float, float]:
    """The source at or upstream of the most upstream raised readings (a puff plume's brightest
    readings are often well downstream, and a patchy fit may explain the upstream ones with a
    long upstream tail): the fit's source, moved up the current to the edge (the EDGE_RANK-th
    most upstream of the ``raised`` readings within the cone) when it lies below it."""
    if len(raised) < EDGE_RANK:
        return fit.x, fit.y
    along, across = _along_across(raised, (fit.x, fit.y), fit.towards_deg)
    inside = np.abs(across) <= CONE_BASE_M + CONE_SLOPE * np.abs(along)
    if inside.sum() < EDGE_RANK:
        return fit.x, fit.y
    edge = float(np.sort(along[inside])[EDGE_RANK - 1])
    if edge >= 0:
        return fit.x, fit.y
    edge = max(edge, -EDGE_MAX_MOVE_M)
    rad = math.radians(fit.towards_deg)
    return fit.x + edge * math.sin(rad), fit.y + edge * math.cos(rad)


def _correlation_inflation(obs: Observations, residual: np.ndarray, distance: float,
                           where: np.ndarray | None = None) -> float:
    """Variance inflation (1 + rho) / (1 - rho) from the correlation rho of a fit's residuals at
    neighbouring observations (pairs with one of them ``where``, if given): white noise gives 1,
    a smooth misfit up to 20."""
    pairs = cKDTree(obs.xy).query_pairs(distance, output_type="ndarray")
    if where is not None:
        pairs = pairs[where[pairs[:, 0]] | where[pairs[:, 1]]]
    if len(pairs) < 10:
        return 1.0
    a, b = residual[pairs[:, 0]], residual[pairs[:, 1]]
    rho = float(np.clip(np.sum(a * b) / max(np.sum(0.5 * (a * a + b * b)), 1e-300), 0.0, 0.9))
    return min((1 + rho) / (1 - rho), 20.0)


def _second_source(obs: Observations, best: PlumeFit, candidates, directions, span, cfg) -> tuple[np.ndarray, float]:
    """log likelihood ratio of a further source at each candidate, and that of the best one:
    a second source started where the best fit leaves the most unexplained, both refitted
    together (one current, one shape), with the pair's own residual error. A weaker seep shows
    on the map."""
    rest = Observations(obs.xy, -best.residual, obs.counts)
    white = NoiseModel(best.noise.sigma)
    first = int(np.argmax(_gains(candidates, rest, directions[len(directions) // 2:][:1], best.shape, white)))

    def model(p):
        _, _, towards, shape = _unpack(np.concatenate([p[:2], p[4:]]))
        f1 = plume_shape(obs.xy[:, 0] - p[0], obs.xy[:, 1] - p[1], towards, shape)
        f2 = plume_shape(obs.xy[:, 0] - p[2], obs.xy[:, 1] - p[3], towards, shape)
        design = np.column_stack([np.ones(len(obs)), f1, f2])
        return design, np.linalg.lstsq(design, obs.values, rcond=None)[0]

    def residuals(p):
        design, coefficients = model(p)
        return np.concatenate([(design @ coefficients - obs.values) / white.sigma,
                               _shape_residuals(np.concatenate([p[:2], p[4:]]))])

    start = [best.x, best.y, *candidates[first], math.radians(best.towards_deg), math.log(best.shape.width_m),
             math.log(best.shape.upstream_m), math.log(best.shape.decay_m), SHAPE_PRIOR[3][0]]
    lo = [-np.inf] * 5 + [math.log(b[0]) for b in SHAPE_BOUNDS[:3]] + [SHAPE_BOUNDS[3][0]]
    hi = [np.inf] * 5 + [math.log(b[1]) for b in SHAPE_BOUNDS[:3]] + [SHAPE_BOUNDS[3][1]]
    start = np.clip(start, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
    pair = least_squares(residuals, start, bounds=(lo, hi), x_scale="jac", max_nfev=100).x
    design, (b, a1, a2) = model(pair)
    residual = design @ [b, a1, a2] - obs.values
    dof = max(len(obs) - 2 * NUM_PARAMETERS - 1, 1)
    inflation = _correlation_inflation(obs, residual, 1.5 * cfg.bin_m)
    sigma = max(math.sqrt(float(residual @ residual) / dof * inflation), cfg.min_noise)
    if min(a1, a2) <= 0:
        return np.full(len(candidates), -np.inf), -np.inf
    gain = float(best.residual @ best.residual - residual @ residual) / (2 * sigma**2)
    others = Observations(obs.xy, obs.values - b - a1 * design[:, 1], obs.counts)
    _, _, towards, shape = _unpack(np.concatenate([pair[:2], pair[4:]]))
    return _marginal(_gains(candidates, others, towards + directions - best.towards_deg, shape, NoiseModel(sigma)),
                     span), gain


def _posterior_mass(obs, best: PlumeFit, noise: NoiseModel, sonar, area, candidates, log_post, step, cfg, known):
    """The posterior as points (k, 2) and masses (k,) summing to 1: a fine grid near the
    estimate (a sharp posterior falls between the map's nodes), the map's nodes beyond it."""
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
    fine_post = _marginal(_gains(fine, obs, directions, best.shape, noise), span) + sonar.log_density(fine, area)
    outside = np.max(np.abs(candidates - [best.x, best.y]), axis=1) > half + step / 2
    log_mass = np.concatenate([fine_post + 2 * math.log(fine_step), log_post[outside] + 2 * math.log(step)])
    return np.vstack([fine, candidates[outside]]), np.exp(log_mass - logsumexp(log_mass))


def _credible_radius(points: np.ndarray, mass: np.ndarray, centre: tuple[float, float], confidence: float) -> float:
    """Radius of the circle around ``centre`` holding ``confidence`` of the mass."""
    distance = np.hypot(*(points - centre).T)
    order = np.argsort(distance)
    index = int(np.searchsorted(np.cumsum(mass[order]), confidence))
    return float(distance[order][min(index, len(order) - 1)])
