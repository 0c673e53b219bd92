"""Where is the seep? The posterior over the source position from PAH readings and sonar targets.

Model (documented for users in apps/pProbMapper/README.md):

* **Forward model** (``auvplume.probmap.plume``): a reading at ``p`` is
  ``b + A * shape(p - s; current, width, upstream, decay, spread) + e``, with ``s`` the source,
  ``A >= 0`` its strength, ``b`` the background and ``e`` noise of standard deviation ``sigma``.
* **Observations, not visits.** Readings are averaged in square bins of ``bin_m`` (about the
  distance over which successive readings are correlated by the sensor's response and the
  plume's patchiness). Each bin is one observation whatever the number of readings in it, so
  a place crossed five times weighs as much as one crossed once, and the same field sampled
  twice as densely gives the same answer. Given the readings' times, the fluorometer's
  first-order response (time constant ``sensor_lag_s``) is undone twice: *where* the seep is
  comes from the readings restored to what the sensor was reading (``track.undo_response``:
  ``y + tau dy/dt`` along the track; the response drags a plume's sharp upstream start
  downstream), *whether* there is one (P, ``detected``) from the readings as reported, placed
  ``sensor_lag_s`` back along the track (``track.undo_lag``: the mean delay; restoring raises
  the noise, which would hide a weak plume).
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
  (``correlation_inflation``): a field the model does not describe gets a wider posterior.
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
  (``acoustic_source``), unless the PAH's fit beat the held fits by Vuong's test and is steady
  (a puff plume's fitted source lies downstream of its seep, a steady plume's where its plume
  starts: a fish up the current of a seep the sonar missed); a target with much PAH well
  upstream of it is not, nor one with none close to it and clean water read between it and the
  start of a steady plume the PAH is sure of (``cut_off``: a steady plume is continuous from its
  source). Otherwise the fit's source
  is moved up the current to the upstream edge of the raised readings its plume does not
  explain (each with another within ``NEIGHBOUR_M``: noise is raised alone) or, when the fit is
  patchy (its patchiness above ``PATCHY``: a puff plume, which starts at its source), of all
  raised readings, those its upstream tail explains included
  (``upstream_edge``, at most ``EDGE_MAX_MOVE_M``). A fit that is not the model's (patchy, or
  misfit: the "pah-patchy" regime) whose plume start, read with a neighbour, lies further up
  than that goes to the place it was read: its fitted current may point the wrong way, and a
  move along it would miss across. Where the current is known and no clean water was read
  upstream of the start read with a neighbour (``open_edge``: the raised readings reach the end
  of what was flown; a lone one is noise), the seep is beyond it: the waypoint goes to the edge
  and ``OPEN_MOVE_M`` past it, the "pah-open" regime. A water-current estimate, where the vehicle
  has one, bounds the plume's direction to within ``CURRENT_WINDOW_DEG`` of it.
* **Uncertainty**, per evidence regime (``SourceEstimate.regime``): at a target with raised
  readings within ``CONFIRM_CLOSE_M`` downstream, ``sqrt(-2 ln(1 - confidence))`` times its
  standard deviation; "target-far", where the seep may be elsewhere, that combined in quadrature
  with the distance to the alternative: to the PAH's own fit when no raised readings are that
  close (a fish or the seabed beside the plume), or to the far side of another target that has
  them too (two targets in one plume: either may be the fish); from the PAH, the radius of the
  circle around the fit that holds ``confidence`` (90 %) of the posterior mass with the shape
  held, combined in quadrature with the spread the shape's and current's uncertainty adds (law
  of total variance, Laplace) and the move to the edge. Each is scaled by ``RADIUS_SCALE``,
  calibrated over ``benchmarks/localisation.py`` (seed 0, checked on seed 1): the model's
  radius is honest only where the field is the model's. From fewer than ``FEW_RAISED`` raised
  readings (a few puffs) a PAH waypoint's radius widens further; and where no current is
  measured, so the plume's own asymmetry says which way the water went, a fit with the current
  reversed (``_reversed_fit``) that the readings do not rule out (a tempered log likelihood
  ratio below ``ln(confidence / (1 - confidence))``: it holds more than the radius leaves out)
  is combined in quadrature: its source is where the plume starts the other way.
* **Is there a source at all?** ``P = logistic(logit(prior) + log B)``, ``prior`` the
  ``prior_probability`` of a seep in the area, or ``target_probability`` when the sonar saw a
  target (the detector reports bubble columns; few are fish or seabed), ``B = u + (1 - u) B_plume``:
  a seep either left no plume the survey read (chance ``u``: ``unread_probability``, or
  ``target_unread_probability`` where the sonar saw a target; such readings are the flat
  field's) or its plume was read, ``B_plume`` the Laplace approximation of the Bayes factor of a
  plume against a field without one (flat, or a background plane at the BIC's price of its
  gradient: a trend is not a seep; the source, current, shape and strength integrated over their
  priors, the sonar prior among them; the patchiness by BIC). Readings without a plume give P
  ``u prior / (u prior + 1 - prior)``, not nothing: at the default 1 % without a target that is
  0.003, what the plume alone gave before ``u`` (the user's prior speaks there), but at a
  target's 90 % it is 0.35, where the plume alone said a few percent (half such missions of the
  benchmark had a seep). A sonar target without PAH never gives a sample: it raises the odds of a
  source where it is a few hundred times, but a plume fitted to noise pays an Occam factor far
  larger (``log B_plume`` of -4 to -9), while a weak plume at a target (1-2 noise levels) is
  sampled. A sample waypoint needs ``P >= min_probability``; what the PAH shows is judged by P
  from the plume alone: the choice between fits at the plain prior
  (``_Evidence.plain_plume_probability``), whether the closer survey is worth flying at the
  estimate's (``SourceEstimate.plume_probability``). Without a target the sample's bar, ``1 - u``
  counted, is a little above the choice's: a fit the PAH is sure of by the one (``log B_plume``
  6.8-7.2) may not be sampled by the other, and flies the closer survey.
* **Map**: per cell, the likelihood of the source there relative to the best cell and, when
  what the best fit leaves unexplained is worth a second source by the BIC, that second
  source's relative likelihood: two seeps both show, the estimate is the stronger.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from threadpoolctl import threadpool_limits

from auvplume.probmap.fit import (
    NUM_PARAMETERS, SHAPE_LOG_NORMALISER, NoiseModel, Observations, PlumeFit, correlation_inflation, decluster,
    fit_plume, free_parameters, gains, marginal, modes, nll_terms, no_plume_nll,
)
from auvplume.probmap.model import MapConfig, check_all, estimate_background, logistic, logit
from auvplume.probmap.plume import PlumeShape
from auvplume.probmap.posterior import CandidateGrid, SourceMap, credible_radius, posterior_mass, second_source, source_map
from auvplume.probmap.sonar import NO_SONAR, SonarPrior, SonarTarget
from auvplume.probmap.track import undo_lag, undo_response
from auvplume.probmap.upstream import (
    CONFIRM_CLOSE_M, acoustic_source, cut_off, plume_from, plume_start, raised_readings, upstream_edge,
)
from auvplume.tunable import check_tunables, same_as, tunable

__all__ = ["NO_SONAR", "SonarPrior", "SonarTarget", "SourceConfig", "SourceEstimate", "SourceMap", "decluster",
           "locate_source"]

VUONG_Z = 2.5  # standard errors by which the PAH must prefer another place to override an acoustic target
# a water-current estimate (a DVL's or ADCP's, averaged over the mission) bounds the plume's direction
# to within CURRENT_WINDOW_DEG of it (the meander and the estimate's error), unless it is slower than
# MIN_CURRENT_M_S (its direction then means nothing)
CURRENT_WINDOW_DEG = 30.0
MIN_CURRENT_M_S = 0.02
PATCHY = 0.25  # a fit's patchiness above which (or residual correlation inflation above PATCHY_INFLATION)
PATCHY_INFLATION = 2.5  # the plume is not the model's: the "pah-patchy" regime
# the 90 % radius, calibrated per evidence regime over benchmarks/localisation.py's time-varying sea:
# seed 0's 800 missions (both source estimates' waypoints: target 471, pah 312, pah-patchy 401;
# pah-open 12, too few: the patchy regime's), then by the geometric mean of the factors seeds 0 and 1
# still asked for (target 0.98 and 1.04, kept; pah 0.98 and 1.18; pah-patchy 0.95 and 1.28). The
# static fields' model-like plumes need less ("pah" 1.8, the round-2 calibration): their pah
# waypoints are over-covered, as a real sea's must not be under-covered
# "target-far" (round 5) is not scaled: over seeds 0 and 1 its waypoints asked for 0.90 and 0.85, but
# those are mostly true targets, and its misses are the false targets, which the sea-false-target
# kind's coverage needs it for (91 and 90 % at 1.0; with CONFIRM_CLOSE_M 10 m and 0.75, 85 and 86 %)
# "target" again in round 12, by the same rule: the estimator's rounds since asked for 0.94 and
# 0.99 on seeds 0 and 1 (its waypoints are the bubble columns it no longer moves), 0.8 -> 0.77
RADIUS_SCALE = {"target": 0.77, "target-far": 1.0, "pah": 8.3, "pah-patchy": 2.6, "pah-open": 2.6}
# a PAH waypoint from fewer than FEW_RAISED raised readings (a few puffs of a bursty or weak plume)
# widens by sqrt(FEW_RAISED / their count): round 16, seeds 0 and 1's sea, where those waypoints
# held the seep in 67 / 77 % ("pah") and 79 / 83 % ("pah-patchy") and all others in 83-99 %; it
# moves those to 73 / 77 and 83 / 87 % (seed 2, held out: 84 -> 84, 81 -> 89 %) and takes no
# kind's coverage out of 85-95 %. A factor on every PAH waypoint by the share of the places where
# the fit's plume is strong that read raised held more kinds in that band on seeds 0 and 1, but
# only by making the regimes dishonest (pah-patchy held 97-100 %, pah 82-86 %, seed 2 too); one by
# the count itself took seed 0's fused turning kind out of it (96 %) and over-covered others
# (benchmarks/README.md, "Issue 20, round 16")
FEW_RAISED = 20
# a fit with the current reversed starts at the far end of the raised readings and may turn this
# far from the reversal (a patchy plume's asymmetry points either way: round 17, benchmarks/README.md)
REVERSED_WINDOW_DEG = 60.0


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
    # 0.8 until round 4: over benchmarks/localisation.py's sea (seeds 0 and 1) every fused estimate with
    # P in 0.1-0.9 had a seep (30 and 28 missions), and no field without a seep reached P 0.12
    target_probability: float = tunable(
        0.9, "Prior probability of a seep in the surveyed area when the sonar saw a target (bubbles, or a "
        "fish or the seabed)", lo=1e-9, hi=1 - 1e-9)
    min_probability: float = tunable(
        0.9, "A sample waypoint needs the PAH to make a seep at least this probable", lo=1e-9, hi=1 - 1e-9)
    # benchmarks/localisation.py's sea, seeds 0 and 1: of the missions with a seep, the share whose P(seep)
    # without it was below 0.1 (no plume read): 0.27 and 0.36 without an acoustic target, 0.062 and 0.052
    # with one (the closer survey reads down the current from it); the geometric means, rounded
    unread_probability: float = tunable(
        0.3, "Chance that a seep in the surveyed area leaves no plume the survey reads (a quiet release, a "
        "narrow plume between the lanes, a layer away from the vehicle's depth): P(seep)'s floor", lo=0.0,
        hi=1 - 1e-9)
    target_unread_probability: float = tunable(
        0.06, "That chance where the sonar saw any target (the closer survey reads down the current from one "
        "seen often)", lo=0.0, hi=1 - 1e-9)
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

    def prior_and_unread(self, at_target: bool) -> tuple[float, float]:
        """The prior P(seep) and the chance a seep's plume goes unread, where the sonar saw a target or not."""
        if at_target:
            return max(self.prior_probability, self.target_probability), self.target_unread_probability
        return self.prior_probability, self.unread_probability


@dataclass
class SourceEstimate:
    x: float
    y: float
    radius_m: float  # around (x, y), holding ``confidence`` of the seep's positions (calibrated per regime)
    probability: float  # P(a source in the surveyed area) from the PAH, an unread plume's chance counted
    detected: bool  # probability >= min_probability: worth a sample
    plume_probability: float  # P(seep) from the plume the readings show alone (no unread plume): whether the
    # PAH is undecided about one
    prior: float  # the prior P(seep) stands on: ``prior_probability``, or the larger of it and
    # ``target_probability`` where the sonar saw any target
    fit: PlumeFit
    noise: NoiseModel  # of the estimate's fit, with the inflation the posterior uses
    observations: int
    sonar_target: SonarTarget | None  # the acoustic target the estimate leans on, if any
    make_map: Callable[[], SourceMap] = field(repr=False, compare=False)  # ``map``, made when first asked for
    regime: str = "pah"  # what the waypoint stands on: "target" (acoustic, the PAH confirms it),
    # "target-far" (acoustic, no raised readings close to it, or another target with them too: the
    # radius reaches the PAH's fit or that target), "pah"
    # (the PAH, a plume like the model's), "pah-patchy" (the PAH of a patchy, meandering plume) or
    # "pah-open" (raised readings up to the end of what was flown, the current known: the seep beyond)
    pah_source: tuple[float, float] | None = None  # "target-far" with no raised readings close to the
    # target: where the PAH's own fit puts the seep (the closer survey goes there)

    @functools.cached_property
    def map(self) -> SourceMap:
        """The map: made when first asked for, because its second-seep layer (a pair fit and a
        likelihood over the grid) is a costly part the waypoint, radius and P(seep) do not need,
        so that pProbMapper answers SURVEY_COMPLETE before it draws the map."""
        return self.make_map()



def locate_source(xy, values, config: SourceConfig | None = None, sonar: SonarPrior = NO_SONAR,
                  noise: float | None = None, times=None, current=None) -> SourceEstimate | None:
    """The source estimate from PAH readings at positions xy (n, 2), or None with too few readings
    to fit the model. ``noise`` is the background noise of one reading if known (it only seeds
    the search; the fit's residual error is the one used). ``times``: when each reading was
    taken, so the sensor's lag (``sensor_lag_s``) is undone along the track. ``current``: the
    vehicle's estimate of the water current (m/s east, north; averaged over the mission), which
    bounds the plume's direction to within ``CURRENT_WINDOW_DEG`` of it; a held
    ``current_towards_deg`` wins."""
    with _one_blas_thread():
        return _locate_source(xy, values, config or SourceConfig(), sonar, noise, times, current)


def _one_blas_thread():
    """The estimate's fits on one BLAS thread: their matrices are a few hundred rows by nine, and
    BLAS's threads cost more than they give, the more so on a payload computer's cores shared
    with the other apps (the demo's estimate, 746 readings: 1.1-3.0 s of CPU with them, 0.8 s
    without)."""
    return threadpool_limits(1, user_api="blas")


def _locate_source(xy, values, cfg: SourceConfig, sonar: SonarPrior, noise, times, current) -> SourceEstimate | None:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    values = np.asarray(values, dtype=float)
    if times is None or cfg.sensor_lag_s <= 0:
        chosen = _Choice.of(xy, values, cfg, sonar, noise, current)
        return None if chosen is None else chosen.estimate(cfg, sonar, chosen.log_plume_bayes)
    # where: the readings restored to what the sensor was reading, where it was (a first-order
    # response drags a plume's sharp upstream start downstream along the track)
    located = _Choice.of(xy, undo_response(times, values, cfg.sensor_lag_s), cfg, sonar, noise, current)
    # whether: the readings as reported, at their mean delay back along the track (restoring
    # them raises their noise, which would hide a weak plume)
    reported = _Choice.of(undo_lag(times, xy, cfg.sensor_lag_s), values, cfg, sonar, noise, current)
    if located is None or reported is None:
        return None
    return located.estimate(cfg, sonar, reported.log_plume_bayes)


@dataclass(frozen=True)
class _Choice:
    """The fit an estimate stands on, chosen from readings already where (and what) the sensor
    read, and the log Bayes factor of its plume (P(seep)'s evidence)."""

    obs: Observations
    grid: CandidateGrid
    directions: _Directions
    best: PlumeFit
    pah_fit: PlumeFit  # the PAH's own best fit (no target held)
    target: SonarTarget | None
    inflation: float
    log_plume_bayes: float

    @classmethod
    def of(cls, xy: np.ndarray, values: np.ndarray, cfg: SourceConfig, sonar: SonarPrior, noise: float | None,
           current) -> _Choice | None:
        obs = decluster(xy, values, cfg.bin_m)
        if len(obs) <= NUM_PARAMETERS + 2:
            return None
        level, robust_noise = estimate_background(obs.values, cfg.min_noise)
        sigma0 = max(noise or robust_noise, cfg.min_noise)
        grid = CandidateGrid.around(obs, cfg.grid_m, cfg.margin_m, level, sigma0)
        directions = _Directions.of(cfg, current)
        pah_fits = _pah_fits(obs, grid, directions, sonar, cfg, sigma0)
        pah_fit = min(pah_fits, key=lambda f: f.nll + f.shape_cost)
        inflation = _plume_inflation(obs, pah_fit, cfg.bin_m)
        held_fits = _target_fits(obs, pah_fits, directions, sonar, cfg, sigma0, inflation)
        evidence = _Evidence(obs, pah_fit, inflation, sonar, grid.area_m2, directions, cfg)
        best, target = _choose(obs, pah_fits, held_fits, evidence, sonar, cfg)
        return cls(obs, grid, directions, best, pah_fit, target, inflation, evidence.log_evidence(best))

    def estimate(self, cfg: SourceConfig, sonar: SonarPrior, log_plume_bayes: float) -> SourceEstimate:
        """The waypoint, its radius and the map (the posterior: the costly part), with P(seep) from
        ``log_plume_bayes`` (this choice's own, or that of the readings as reported). An acoustic
        target (bubbles, or a fish or the seabed) makes a seep in the area more probable: it decides
        whether the estimate is worth a sample, not which fit it is (a target the PAH there does not
        make probable at the plain prior loses to a plume the PAH is sure of)."""
        prior, unread = cfg.prior_and_unread(bool(sonar.targets))
        probability = seep_probability(prior, log_plume_bayes, unread)
        best = self.best
        noise_model = NoiseModel(best.noise.sigma, best.noise.patchiness, self.inflation)
        radius, make_map = _posterior(self.obs, self.grid, best, noise_model, self.directions.near(best.towards_deg),
                                      sonar, cfg)
        current_known = self.directions.bounds is not None
        x, y, radius, regime, pah_source = _waypoint(self.obs, best, self.pah_fit, self.target, sonar, radius,
                                                     self.inflation, cfg.confidence, current_known)
        if self.target is None and not current_known:
            radius = math.hypot(radius, self._reversed_reach((x, y), cfg))
        return SourceEstimate(x, y, radius, probability, probability >= cfg.min_probability,
                              seep_probability(prior, log_plume_bayes), prior, best, noise_model, len(self.obs),
                              self.target, make_map, regime, pah_source)

    def _reversed_reach(self, waypoint: tuple[float, float], cfg: SourceConfig) -> float:
        """How far from ``waypoint`` the source of the reversed fit lies (0 when the readings rule
        it out): the 90 % radius must reach an alternative holding more than the tenth it leaves."""
        reversed_fit = _reversed_fit(self.obs, self.best, self.grid.box(), cfg)
        ratio = _tempered_cost(reversed_fit, self.inflation) - _tempered_cost(self.best, self.inflation)
        if ratio >= math.log(cfg.confidence / (1 - cfg.confidence)):
            return 0.0
        x, y, _ = _pah_source(self.obs, reversed_fit, self.inflation, False)
        return math.dist(waypoint, (x, y))


def _reversed_fit(obs: Observations, best: PlumeFit, box: tuple[float, float, float, float],
                  cfg: SourceConfig) -> PlumeFit:
    """The best fit with the current reversed (within REVERSED_WINDOW_DEG), started at the far end
    of the raised readings down the best's current and at its source: a patchy plume's asymmetry,
    or a bursty one's few puffs, may point the fit the wrong way."""
    towards = (best.towards_deg + 180.0) % 360.0
    starts = [(best.x, best.y)]
    end = plume_start(best, raised_readings(obs, best), downstream=True)
    if end is not None:
        starts.append(tuple(end))
    fits = [fit_plume(obs, (float(sx), float(sy), towards), best.shape, NoiseModel(best.noise.sigma), box,
                      (towards - REVERSED_WINDOW_DEG, towards + REVERSED_WINDOW_DEG), cfg.min_noise)
            for sx, sy in starts]
    return min(fits, key=lambda f: f.nll + f.shape_cost)


@dataclass(frozen=True)
class _Directions:
    """The current's directions the search tries, the share of the circle they stand for, and the
    fit's bounds on it: held by the configuration, within CURRENT_WINDOW_DEG of a measured current,
    or anywhere."""

    values: np.ndarray  # degrees true, towards
    span: float  # degrees of the 360 they cover
    bounds: tuple[float, float] | None  # the fit's bounds (equal: held; None: free)
    known: bool  # held by the configuration

    @classmethod
    def of(cls, cfg: SourceConfig, current) -> _Directions:
        measured = measured_direction(current)
        if cfg.current_towards_deg is not None:
            held = np.array([cfg.current_towards_deg % 360.0])
            return cls(held, 360.0 / cfg.directions, (float(held[0]),) * 2, True)
        if measured is not None:
            return cls(measured + np.linspace(-CURRENT_WINDOW_DEG, CURRENT_WINDOW_DEG, 5), 2.0 * CURRENT_WINDOW_DEG,
                       (measured - CURRENT_WINDOW_DEG, measured + CURRENT_WINDOW_DEG), False)
        return cls(np.arange(cfg.directions) * 360.0 / cfg.directions, 360.0, None, False)

    @property
    def log_width(self) -> float:
        """The log width (radians) of the direction's uniform prior; 0 when it is held."""
        return 0.0 if self.known else math.log(math.radians(self.span))

    def near(self, towards_deg: float) -> _Directions:
        """The directions within 15 degrees of a fitted one (the current is one for the whole area)."""
        if self.known:
            return self
        return replace(self, values=towards_deg + np.arange(-15.0, 15.1, 7.5), span=30.0 + 7.5)


def measured_direction(current) -> float | None:
    """The direction (degrees true) a measured current (m/s east, north) flows to, or None when
    there is none, it is not finite, or it is slower than MIN_CURRENT_M_S."""
    if current is None:
        return None
    east, north = (float(v) for v in current)
    if not (math.isfinite(east) and math.isfinite(north)) or math.hypot(east, north) < MIN_CURRENT_M_S:
        return None
    return math.degrees(math.atan2(east, north)) % 360.0


def _pah_fits(obs: Observations, grid: CandidateGrid, directions: _Directions, sonar: SonarPrior,
              cfg: SourceConfig, sigma0: float) -> list[PlumeFit]:
    """The PAH's own fits: source, current, shape and noise fitted (the source near raised
    readings) from the best candidates (every other grid node) under the default shape, with and
    without the sonar prior."""
    coarse_gains = gains(grid.coarse, obs, directions.values, cfg.shape, NoiseModel(sigma0))
    pah_score = marginal(coarse_gains, directions.span)
    separation = 3 * cfg.shape.width_m
    starts = set(modes(pah_score, grid.coarse, 2, separation))
    starts |= set(modes(pah_score + sonar.log_density(grid.coarse, grid.area_m2), grid.coarse, 1, separation))
    box = grid.box()
    return [fit_plume(obs, (*grid.coarse[i], float(directions.values[int(np.argmax(coarse_gains[:, i]))])),
                      cfg.shape, NoiseModel(sigma0), box, directions.bounds, cfg.min_noise)
            for i in sorted(starts)]


def _plume_inflation(obs: Observations, fit: PlumeFit, bin_m: float) -> float:
    """The likelihood's tempering: the variance inflation of the correlation of the fit's
    neighbouring standardised residuals where the PAH is (the model's excess above sigma, or a
    reading 2 sigma above the background): model error is not white."""
    in_plume = np.maximum(fit.residual + obs.values, 0.5 * (obs.values + fit.background)) - fit.background \
        > fit.noise.sigma
    return correlation_inflation(obs, fit.residual / np.sqrt(fit.variance), 1.5 * bin_m, in_plume)


def _target_fits(obs: Observations, pah_fits: list[PlumeFit], directions: _Directions, sonar: SonarPrior,
                 cfg: SourceConfig, sigma0: float, inflation: float) -> list[tuple[PlumeFit, SonarTarget]]:
    """Fits held at each acoustic target by its Gaussian, from the nearest fit's current and from
    the current that best explains a plume from the target (a patchy plume can make the fits'
    current point the wrong way)."""
    fits, held = list(pah_fits), []
    for target in sonar.targets:
        nearest = min(fits, key=lambda f: math.hypot(f.x - target.x, f.y - target.y))
        reach_m = 3 * target.sd_m  # the source stays where the target's Gaussian holds it
        box = (target.x - reach_m, target.y - reach_m, target.x + reach_m, target.y + reach_m)
        start_noise = NoiseModel(nearest.noise.sigma, nearest.noise.patchiness, inflation)
        currents = [nearest.towards_deg]
        at_target = gains(np.array([[target.x, target.y]]), obs, directions.values, cfg.shape,
                          NoiseModel(sigma0))[:, 0]
        own = float(directions.values[int(np.argmax(at_target))])
        if abs((own - nearest.towards_deg + 180) % 360 - 180) > 45:
            currents.append(own)
        for towards in currents:
            fit = fit_plume(obs, (target.x, target.y, towards), nearest.shape, start_noise, box, directions.bounds,
                            cfg.min_noise, target)
            fits.append(fit)
            held.append((fit, target))
    return held


class _Evidence:
    """How the fits compare: their log posterior, a held fit's score against the PAH's own
    (Vuong), and whether there is a plume at all (the Bayes factor against no plume, P(seep))."""

    def __init__(self, obs: Observations, pah_fit: PlumeFit, inflation: float, sonar: SonarPrior, area_m2: float,
                 directions: _Directions, cfg: SourceConfig):
        self.obs, self.pah_fit, self.inflation, self.sonar, self.area_m2 = obs, pah_fit, inflation, sonar, area_m2
        self.directions, self.cfg = directions, cfg
        self.flat_nll = no_plume_nll(obs, cfg.min_noise)
        self.strength_range = max(float(np.ptp(obs.values)), cfg.min_noise)
        # whether there is a plume: the correlation of the residuals over the whole survey (the
        # tempering, ``inflation``: the correlation inside the plume, where a patchy plume's misfit is)
        self.whole_inflation = correlation_inflation(obs, pah_fit.residual / np.sqrt(pah_fit.variance), 1.5 * cfg.bin_m)

    def log_posterior(self, f: PlumeFit) -> float:
        return -_tempered_cost(f, self.inflation) + float(self.sonar.log_density(np.array([f.x, f.y]), self.area_m2))

    def acoustic_score(self, f: PlumeFit) -> float:
        """A fit held at an acoustic target against the best PAH fit: the PAH overrides the target
        only where its preference is beyond VUONG_Z standard errors of the per-observation log
        likelihood differences (Vuong's test: a patchy plume is not the model, and one puff
        downstream must not outweigh the sonar)."""
        differences = nll_terms(f.residual, f.variance) - nll_terms(self.pah_fit.residual, self.pah_fit.variance)
        return self.log_posterior(f) + VUONG_Z * math.sqrt(len(self.obs) * float(np.var(differences)) / self.inflation)

    def log_evidence(self, f: PlumeFit) -> float:
        """log Bayes factor of a plume against a flat field, the source, current, shape and strength
        integrated over their priors (Laplace approximation; uniform priors on the current and on the
        strength up to the range of the readings; the Occam factor at most 1), the patchiness by BIC."""
        known, whole = self.directions.known, self.whole_inflation
        log_prior = (float(self.sonar.log_density(np.array([f.x, f.y]), self.area_m2)) - f.shape_cost
                     - SHAPE_LOG_NORMALISER - self.directions.log_width - math.log(self.strength_range))
        free = len(free_parameters(known, noise=False))  # position, current, shape
        covariance = f.covariance(whole, free_parameters(known))[:free, :free]
        sign, log_det = np.linalg.slogdet(2 * math.pi * covariance)
        strength_sd = math.sqrt(whole / max(f.strength_information, 1e-300))
        occam = log_prior + 0.5 * log_det + math.log(math.sqrt(2 * math.pi) * strength_sd) if sign > 0 else -math.inf
        n = len(self.obs)
        return (self.flat_nll - f.nll) / whole + min(occam, 0.0) - 0.5 * math.log(max(n / whole, 2.0))

    def plain_plume_probability(self, f: PlumeFit) -> float:
        """P(seep) from the plume the fit shows (an unread one not counted) at the plain prior (no
        acoustic target): whether the PAH makes its plume probable."""
        return seep_probability(self.cfg.prior_probability, self.log_evidence(f))


def _tempered_cost(f: PlumeFit, inflation: float) -> float:
    """Minus a fit's log posterior without the sonar: its likelihood tempered by the residuals'
    ``inflation`` (correlated neighbours are fewer independent observations), and its shape prior."""
    return f.nll / inflation + f.shape_cost


def seep_probability(prior: float, log_plume_bayes: float, unread: float = 0.0) -> float:
    """P(seep) at ``prior`` from the log Bayes factor of a plume against none, a seep that left no
    plume read (chance ``unread``: its readings are the flat field's) counted."""
    log_bayes = np.logaddexp(math.log(unread), math.log1p(-unread) + log_plume_bayes) if unread > 0 else log_plume_bayes
    return float(logistic(logit(prior) + log_bayes))


def _choose(obs: Observations, pah_fits: list[PlumeFit], held_fits: list[tuple[PlumeFit, SonarTarget]],
            evidence: _Evidence, sonar: SonarPrior, cfg: SourceConfig) -> tuple[PlumeFit, SonarTarget | None]:
    """The fit the estimate stands on, and the acoustic target that is the source, if any: the
    best score; the PAH's own when the held fit's target has no PAH worth sampling, or PAH well
    upstream of the target (its plume comes from further up). A target the PAH's source lies
    downstream of is the source only where the PAH's fit that beat the held fits is not steady:
    a puff plume's source is estimated downstream of its seep, while a steady plume's fit, the
    model's own, reads where its plume starts."""
    scores = [evidence.log_posterior(f) for f in pah_fits] + [evidence.acoustic_score(f) for f, _ in held_fits]
    chosen = int(np.argmax(scores))
    best, held = (pah_fits[chosen], None) if chosen < len(pah_fits) else held_fits[chosen - len(pah_fits)]
    pah_fit = evidence.pah_fit
    if evidence.plain_plume_probability(best) < cfg.min_probability <= evidence.plain_plume_probability(pah_fit):
        best, held = pah_fit, None
    raised = raised_readings(obs, best)
    # a steady plume the PAH places elsewhere beyond Vuong's test against every held fit: no target's
    outscored = chosen < len(pah_fits) and _steady(best, evidence.inflation)
    target = None if outscored else acoustic_source(held, best, raised, sonar)
    if target is not None and _steady(pah_fit, evidence.inflation) and cut_off(obs, pah_fit, target) \
            and not plume_from(target, best.towards_deg, raised, CONFIRM_CLOSE_M) \
            and evidence.plain_plume_probability(pah_fit) >= cfg.min_probability:
        target = None  # a plume the PAH is sure of, steady, read starting below clean water: not the target's
    if target is None and held is not None:
        best = pah_fit
    return best, target


def _steady(fit: PlumeFit, inflation: float) -> bool:
    """Whether a fit's plume is steady: neither patchy (PATCHY) nor misfit (PATCHY_INFLATION)."""
    return fit.noise.patchiness <= PATCHY and inflation <= PATCHY_INFLATION


def _posterior(obs: Observations, grid: CandidateGrid, best: PlumeFit, noise: NoiseModel, directions: _Directions,
               sonar: SonarPrior, cfg: SourceConfig) -> tuple[float, Callable[[], SourceMap]]:
    """The radius around the fit holding ``confidence`` of the posterior, and what makes the map:
    the posterior over the grid with the fitted shape and noise, around the estimate in detail. The
    map's posterior holds the shape and noise at the fit's; the spread their uncertainty adds is
    a Gaussian's (its confidence radius is sqrt(-2 ln(1 - confidence)) standard deviations)."""
    log_like = marginal(gains(grid.points, obs, directions.values, best.shape, noise), directions.span)
    log_post = log_like + sonar.log_density(grid.points, grid.area_m2)
    points, mass = posterior_mass(obs, best, noise, sonar, grid.area_m2, grid.points, log_post, grid.step, cfg,
                                  directions.known)
    radius = math.hypot(credible_radius(points, mass, (best.x, best.y), cfg.confidence),
                        _gaussian_radius(best.shape_spread_m(noise.inflation, directions.known), cfg.confidence))

    def make_map() -> SourceMap:
        # a further seep is worth a source of its own (BIC): show it beside the first
        penalty = 0.5 * NUM_PARAMETERS * math.log(max(len(obs) / noise.inflation, 2.0)) - logit(cfg.prior_probability)
        with _one_blas_thread():  # made later, outside locate_source's
            return source_map(obs, grid, log_like, points, mass, second_source(obs, best, grid.points, cfg, penalty))

    return radius, make_map


def _waypoint(obs: Observations, best: PlumeFit, pah_fit: PlumeFit, target: SonarTarget | None, sonar: SonarPrior,
              radius: float, inflation: float, confidence: float, current_known: bool):
    """The waypoint, its radius (calibrated by RADIUS_SCALE), its evidence regime and, at a target
    with no raised readings close to it, the PAH's own source (else None). The bubble
    column is the seep (``_at_target``). Otherwise a fit is trusted for the upstream tail it
    explains unless its errors grow with the plume (a puff plume, which starts at its source):
    then the source goes to the upstream edge of all raised readings. Beyond an open edge only
    where the current is known (measured or given): a plume's own asymmetry may point it the wrong
    way, and the move would take the waypoint downstream."""
    if target is not None:
        return _at_target(obs, best, pah_fit, target, sonar, confidence)
    x, y, is_open = _pah_source(obs, best, inflation, current_known)
    regime = "pah-open" if is_open else "pah" if _steady(best, inflation) else "pah-patchy"
    few = math.sqrt(max(FEW_RAISED / max(len(raised_readings(obs, best)), 1), 1.0))  # readings that show the plume
    return x, y, RADIUS_SCALE[regime] * few * math.hypot(radius, math.dist((x, y), (best.x, best.y))), regime, None


def _pah_source(obs: Observations, fit: PlumeFit, inflation: float, current_known: bool) -> tuple[float, float, bool]:
    """The fit's source moved to the upstream edge of the raised readings (``_waypoint``), and
    whether that edge is open."""
    raised = raised_readings(obs, fit, unexplained=fit.noise.patchiness <= PATCHY)
    return upstream_edge(obs, fit, raised, current_known, to_start=not _steady(fit, inflation))


def _at_target(obs: Observations, best: PlumeFit, pah_fit: PlumeFit, target: SonarTarget, sonar: SonarPrior,
               confidence: float):
    """The acoustic target as the waypoint: the PAH downstream of it confirms it and does not move
    it. With no raised readings within CONFIRM_CLOSE_M of it, or beside another target that has
    them too, the seep may be elsewhere ("target-far"): the radius reaches the alternative. Also
    the PAH's own source where no raised readings are close (else None)."""
    own = _gaussian_radius(target.sd_m, confidence)
    raised = raised_readings(obs, best)
    if not plume_from(target, best.towards_deg, raised, CONFIRM_CLOSE_M):
        # a fish school or the seabed beside the plume? the seep may be the PAH's own
        reach = math.dist((target.x, target.y), (pah_fit.x, pah_fit.y))
        pah_source = (pah_fit.x, pah_fit.y)
    else:
        # two targets in one plume: either may be the fish, so the far side of the other's circle
        rivals = [math.dist((t.x, t.y), (target.x, target.y))
                  + RADIUS_SCALE["target"] * _gaussian_radius(t.sd_m, confidence)
                  for t in sonar.targets if t is not target and plume_from(t, best.towards_deg, raised, CONFIRM_CLOSE_M)]
        if not rivals:
            return target.x, target.y, RADIUS_SCALE["target"] * own, "target", None
        reach, pah_source = max(rivals), None
    return target.x, target.y, RADIUS_SCALE["target-far"] * math.hypot(own, reach), "target-far", pah_source


def _gaussian_radius(sd_m: float, confidence: float) -> float:
    """The radius holding ``confidence`` of a round 2-D Gaussian of standard deviation ``sd_m`` a side."""
    return math.sqrt(-2 * math.log(1 - confidence)) * sd_m
