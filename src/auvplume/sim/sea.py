"""A time-varying seep plume of puffs, and a fluorometer that lags: the simulated sea.

Written apart from the estimator (nothing here comes from ``auvplume.probmap``), so a test or a
benchmark that samples this sea does not grade the estimator with its own formula. The model
follows the filament/puff plumes of Farrell et al. (2002), in a uniform flow:

* the seep releases puffs in **bursts**: an on/off Markov source (mean ``burst_on_s`` on,
  ``burst_off_s`` off), one puff per ``step_s`` while on;
* every puff drifts with one **common flow**: the mean current (``current_speed`` towards
  ``current_towards_deg``, turning at ``current_turn_deg_per_h``) plus a large-scale
  **meander**, an Ornstein-Uhlenbeck velocity (``meander_speed`` rms, ``meander_time_s``
  correlation time). Puffs released at different times have seen different flows: the plume
  snakes;
* each puff also wanders on its own (**relative dispersion**: a random walk of diffusivity
  ``puff_diffusivity_m2_s``, resolved every ``KNOT_S``), **grows** as Farrell's puffs do,
  r(a) = (r0³ + γ·a)^(2/3), and its mass **decays** with e-folding time ``decay_s``;
* the dissolved PAH sits in a Gaussian **layer** (``layer_thickness_m`` sigma) around
  ``layer_depth_m``, which **heaves** (OU, ``heave_m`` rms, ``heave_time_s``);
* the **background** may rise linearly (``gradient_qsu_per_100m`` towards
  ``gradient_towards_deg``).

Everything is drawn ahead in fixed chunks from one generator, so a seed gives the same sea
however ``advance`` is called. Puffs are kept in arrays; a query looks only at the puffs whose
track during its ``KNOT_S`` window comes within ``CUTOFF_RADII`` radii of it.

:class:`LaggedFluorometer` is the UviLux seen through its first-order response (time constant
``response_s``), with Gaussian noise and the UviLux quality flags (thesis Appendix C.5.1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from auvplume.tunable import check_tunables, tunable

ADC_CLIPPING = 1 << 0
LOW_SIGNAL = 1 << 2
SAMPLING_ERROR = 1 << 6

KNOT_S = 30.0           # s between the knots of each puff's random walk (and the query windows)
CUTOFF_RADII = 5.0      # a puff is ignored beyond this many radii (exp(-12.5) of its centre)
CHUNK_S = 600.0         # s of sea drawn at a time
DENSE_PAIRS = 20000     # up to this many (sample, puff) pairs, all are evaluated; beyond, a k-d tree picks them
PEAK_FLOOR = 1e-3       # a puff is dropped when its peak has fallen to this fraction of a new one's


@dataclass(frozen=True)
class SeaConfig:
    """The simulated sea around one seep (local metres: x east, y north; depth down)."""
    seep_x: float = tunable(70.0, "seep position east, m", lo=-1e5, hi=1e5)
    seep_y: float = tunable(8.0, "seep position north, m", lo=-1e5, hi=1e5)
    source_qsu: float = tunable(8.0, "mean PAH excess at the seep while it releases, in the mean current "
                                     "alone, QSU", lo=0.0, hi=1e4)
    current_towards_deg: float = tunable(90.0, "direction the mean current flows to at t = 0, deg true",
                                         lo=-360.0, hi=360.0)
    current_speed: float = tunable(0.1, "mean current speed, m/s", lo=0.0, hi=2.0)
    current_turn_deg_per_h: float = tunable(5.0, "rate at which the mean current turns, deg/h (+ clockwise)",
                                            lo=-90.0, hi=90.0)
    meander_speed: float = tunable(0.05, "rms of the large-scale meander velocity common to all puffs, m/s",
                                   lo=0.0, hi=1.0)
    meander_time_s: float = tunable(300.0, "correlation time of the meander, s", lo=1.0, hi=1e5)
    burst_on_s: float = tunable(20.0, "mean length of a release burst, s", lo=0.1, hi=1e5)
    burst_off_s: float = tunable(40.0, "mean pause between bursts, s (0: continuous release)", lo=0.0, hi=1e5)
    puff_radius_m: float = tunable(1.0, "puff radius (Gaussian sigma) at release, m", lo=0.05, hi=50.0)
    puff_growth_m3_s: float = tunable(0.01, "puff growth rate gamma: radius (r0^3 + gamma age)^(2/3), m^3/s",
                                      lo=0.0, hi=100.0)
    puff_diffusivity_m2_s: float = tunable(0.02, "relative dispersion: each puff's random-walk diffusivity, "
                                                 "m^2/s", lo=0.0, hi=10.0)
    decay_s: float = tunable(600.0, "e-folding time of a puff's mass, s", lo=1.0, hi=1e6)
    layer_depth_m: float = tunable(30.0, "mean depth of the PAH layer, m", lo=0.0, hi=11000.0)
    layer_thickness_m: float = tunable(12.0, "half-thickness (Gaussian sigma) of the layer, m", lo=0.1, hi=1000.0)
    heave_m: float = tunable(2.0, "rms heave of the layer, m", lo=0.0, hi=100.0)
    heave_time_s: float = tunable(600.0, "correlation time of the heave, s", lo=1.0, hi=1e5)
    background_qsu: float = tunable(1.0, "PAH background at the local origin, QSU", lo=0.0, hi=1e4)
    gradient_qsu_per_100m: float = tunable(0.0, "rise of the PAH background per 100 m, QSU", lo=-100.0, hi=100.0)
    gradient_towards_deg: float = tunable(0.0, "direction in which the background rises, deg true",
                                          lo=-360.0, hi=360.0)
    cdom_fraction: float = tunable(0.3, "CDOM excess as a fraction of the PAH excess", lo=0.0, hi=100.0)
    cdom_background_qsu: float = tunable(5.0, "CDOM background, QSU", lo=0.0, hi=1e4)
    step_s: float = tunable(2.0, "time step of the flow and the heave, and between puffs, s", lo=0.05, hi=KNOT_S)

    def __post_init__(self):
        check_tunables(self)

    def background(self, x, y):
        """PAH background (QSU) at x, y: the level at the origin plus the gradient, never below 0."""
        towards = math.radians(self.gradient_towards_deg)
        along = np.asarray(x, float) * math.sin(towards) + np.asarray(y, float) * math.cos(towards)
        return np.maximum(self.background_qsu + self.gradient_qsu_per_100m * along / 100.0, 0.0)

    def puff_radius(self, age):
        """Farrell's puff growth: radius (m) at ``age`` s."""
        return (self.puff_radius_m ** 3 + self.puff_growth_m3_s * np.asarray(age, float)) ** (2.0 / 3.0)

    @cached_property
    def _ages(self) -> np.ndarray:
        """A fine grid of puff ages (s), densest where puffs are young, up to where the mass alone
        has decayed to PEAK_FLOOR."""
        upper = self.decay_s * math.log(1.0 / PEAK_FLOOR)
        return np.unique(np.r_[np.geomspace(1e-3, upper, 20000), np.linspace(0.0, upper, 20000)])

    @cached_property
    def max_age_s(self) -> float:
        """Age (s) at which a puff's peak, decayed and spread, is PEAK_FLOOR of its first."""
        ages = self._ages
        peak = np.exp(-ages / self.decay_s) * (self.puff_radius_m / self.puff_radius(ages)) ** 2
        return float(ages[min(int(np.searchsorted(-peak, -PEAK_FLOOR)), len(ages) - 1)])

    def release_rate(self) -> float:
        """Mass (QSU m²) released per second while on, so that the mean excess at the seep of a
        continuous release in the mean current alone is ``source_qsu`` (trapezoid rule over ages)."""
        ages = self._ages[self._ages <= self.max_age_s]
        r2 = self.puff_radius(ages) ** 2
        at_seep = np.exp(-ages / self.decay_s - (self.current_speed * ages) ** 2 / (2 * r2)) / (2 * np.pi * r2)
        per_unit_rate = float(np.sum((at_seep[1:] + at_seep[:-1]) / 2 * np.diff(ages)))
        return self.source_qsu / per_unit_rate


def _ou_path(rng, shape, sigma, tau, dt, last):
    """The next ``shape[0]`` values of a stationary Ornstein-Uhlenbeck process after ``last``
    (its exact AR(1) sampling at step ``dt``): y_k = phi^(k+1) (last + sum_j<=k e_j phi^-(j+1)),
    in blocks short enough that phi^-k stays finite (numpy alone: scipy.signal takes seconds to
    import on a busy machine, and an app starting that slowly trips the mission's watchdogs)."""
    phi = math.exp(-dt / tau)
    shocks = rng.standard_normal(shape) * sigma * math.sqrt(1.0 - phi * phi)
    path = np.empty(shape)
    value = np.asarray(last, float)
    block = max(1, int(200.0 * tau / dt))
    for lo in range(0, shape[0], block):
        part = shocks[lo:lo + block]
        powers = (phi ** np.arange(1, len(part) + 1)).reshape((-1,) + (1,) * (part.ndim - 1))
        path[lo:lo + len(part)] = powers * (value + np.cumsum(part / powers, axis=0))
        value = path[lo + len(part) - 1]
    return path


class PuffPlume:
    """The puff plume of a :class:`SeaConfig`, evolving in time (see the module docstring)."""

    def __init__(self, cfg: SeaConfig | None = None, seed=0):
        self.cfg = c = cfg or SeaConfig()
        self.rng = np.random.default_rng(seed)
        self.time = 0.0
        self._rate = c.release_rate() if c.source_qsu > 0 else 0.0
        self._knot_steps = max(1, round(KNOT_S / c.step_s))
        self.window_s = self._knot_steps * c.step_s    # walk knots and query windows, s
        self._n_knots = int(math.ceil(c.max_age_s / self.window_s)) + 3
        self._seep = np.array([c.seep_x, c.seep_y])
        # the flow on a grid of steps k0, k0 + 1, ...: common displacement and heave. It starts a
        # puff's lifetime before t = 0, so the plume is fully developed when the clock starts.
        self._k0 = -int(math.ceil(c.max_age_s / self.window_s)) * self._knot_steps
        self._drift = np.zeros((1, 2))
        self._heave = np.array([self.rng.standard_normal() * c.heave_m])
        self._meander = self.rng.standard_normal(2) * c.meander_speed
        self._on = c.burst_off_s == 0 or self.rng.random() < c.burst_on_s / (c.burst_on_s + c.burst_off_s)
        self._next_switch = self._k0 * c.step_s + self._burst_length()
        # the puffs, in release order: release step, start (common frame), walk knots (n, n_knots, 2)
        self._step = np.zeros(0, int)
        self._start = np.zeros((0, 2))
        self._walk = np.zeros((0, self._n_knots, 2))
        self._draw_until(0.0)

    @property
    def _horizon(self) -> float:
        return (self._k0 + len(self._drift) - 1) * self.cfg.step_s

    # ---- drawing the sea ahead -----------------------------------------------------------------
    def _burst_length(self) -> float:
        c = self.cfg
        if c.burst_off_s == 0:
            return math.inf
        return self.rng.exponential(c.burst_on_s if self._on else c.burst_off_s)

    def _draw_until(self, t: float) -> None:
        while self._horizon <= t + self.window_s:
            self._draw_chunk()

    def _draw_chunk(self) -> None:
        c, dt = self.cfg, self.cfg.step_s
        n = int(round(CHUNK_S / self.window_s)) * self._knot_steps
        steps = self._k0 + len(self._drift) - 1 + np.arange(n)       # the new steps' first grid points
        times = steps * dt
        meander = _ou_path(self.rng, (n, 2), c.meander_speed, c.meander_time_s, dt, self._meander)
        self._meander = meander[-1]
        heading = np.radians(c.current_towards_deg + c.current_turn_deg_per_h * times / 3600.0)
        velocity = c.current_speed * np.column_stack([np.sin(heading), np.cos(heading)]) + meander
        drift = np.concatenate([self._drift, self._drift[-1] + np.cumsum(velocity * dt, axis=0)])
        heave = _ou_path(self.rng, (n,), c.heave_m, c.heave_time_s, dt, self._heave[-1])
        released = steps[self._release_mask(times)]
        self._add_puffs(released, drift[released - self._k0])
        self._drift, self._heave = drift, np.concatenate([self._heave, heave])
        self._prune()

    def _release_mask(self, times: np.ndarray) -> np.ndarray:
        """Whether the source is on at each time (the on/off switches drawn as they come)."""
        on = np.empty(len(times), bool)
        i = 0
        while i < len(times):
            j = int(np.searchsorted(times, self._next_switch))
            on[i:j] = self._on
            if j >= len(times):
                break
            self._on = not self._on
            self._next_switch += self._burst_length()
            i = j
        return on & (self._rate > 0)

    def _add_puffs(self, released: np.ndarray, drift_then: np.ndarray) -> None:
        """New puffs at steps ``released``: where they start and their whole random walk."""
        if not len(released):
            return
        c = self.cfg
        first_knot = (released // self._knot_steps + 1) * self._knot_steps
        gaps = np.full((len(released), self._n_knots - 1), self.window_s)
        gaps[:, 0] = (first_knot - released) * c.step_s
        shocks = self.rng.standard_normal((len(released), self._n_knots - 1, 2))
        walk = np.zeros((len(released), self._n_knots, 2))
        walk[:, 1:] = np.cumsum(shocks * np.sqrt(2 * c.puff_diffusivity_m2_s * gaps)[..., None], axis=1)
        self._step = np.concatenate([self._step, released])
        self._start = np.concatenate([self._start, self._seep - drift_then])
        self._walk = np.concatenate([self._walk, walk])

    def _prune(self) -> None:
        """Forget the puffs dead by now and the flow before now (queries never go back)."""
        c = self.cfg
        dead = int(np.searchsorted(self._step * c.step_s, self.time - c.max_age_s - self.window_s))
        if dead:
            self._step, self._start, self._walk = self._step[dead:], self._start[dead:], self._walk[dead:]
        old = min(int(self.time // c.step_s) - self._k0 - 1, len(self._drift) - 1)
        if old > 0:
            self._drift, self._heave = self._drift[old:], self._heave[old:]
            self._k0 += old

    # ---- the field -----------------------------------------------------------------------------
    @property
    def puffs(self) -> int:
        """How many puffs are in the sea now."""
        born = self._step * self.cfg.step_s
        return int(np.count_nonzero((born <= self.time) & (born >= self.time - self.cfg.max_age_s)))

    def advance(self, t: float) -> None:
        """Evolve the sea to time ``t`` (s since the start; never backwards)."""
        t = float(t)
        if not math.isfinite(t) or t < self.time:
            raise ValueError(f"PuffPlume.advance: time {t!r} is not finite or is before the plume's {self.time:g} s")
        self.time = t
        self._draw_until(t)

    def _on_grid(self, values: np.ndarray, t: np.ndarray) -> np.ndarray:
        u = t / self.cfg.step_s - self._k0
        k = np.clip(np.floor(u).astype(int), 0, len(values) - 2)
        w = (u - k)[(...,) + (None,) * (values.ndim - 1)]
        return values[k] * (1 - w) + values[k + 1] * w

    def flow(self, t) -> np.ndarray:
        """The common flow (m/s east, north; mean current plus meander) at time(s) ``t`` (not
        before the plume's time), shape ``t.shape + (2,)``: what a vehicle's current estimate
        would measure."""
        t = np.asarray(t, float)
        self._draw_until(float(np.max(t, initial=self.time)))
        k = np.clip(np.floor(t / self.cfg.step_s).astype(int) - self._k0, 0, len(self._drift) - 2)
        return (self._drift[k + 1] - self._drift[k]) / self.cfg.step_s

    def layer_depth(self, t) -> np.ndarray:
        """Depth (m) of the layer's centre at time(s) ``t`` (not before the plume's time)."""
        t = np.asarray(t, float)
        self._draw_until(float(np.max(t, initial=self.time)))
        return self.cfg.layer_depth_m + self._on_grid(self._heave, t)

    def background(self, x, y):
        """PAH background (QSU) at x, y (``SeaConfig.background``)."""
        return self.cfg.background(x, y)

    def excess(self, x, y, depth):
        """PAH above background (QSU) at the current time; numpy-broadcastable."""
        x, y, depth = np.broadcast_arrays(*(np.asarray(v, float) for v in (x, y, depth)))
        t = np.full(x.size, self.time)
        return self.excess_at(t, x.ravel(), y.ravel(), depth.ravel()).reshape(x.shape)

    def excess_at(self, t, x, y, depth) -> np.ndarray:
        """PAH excess (QSU) at each (t, x, y, depth): 1-D arrays, t non-decreasing and not before
        the plume's time (which this does not change)."""
        t, x, y, depth = (np.asarray(v, float) for v in (t, x, y, depth))
        out = np.zeros(len(t))
        if not len(t) or self._rate == 0:
            return out
        if t[0] < self.time:
            raise ValueError(f"PuffPlume.excess_at: time {t[0]:g} s is before the plume's {self.time:g} s")
        self._draw_until(float(t[-1]))
        window = np.floor(t / self.window_s).astype(int)
        bounds = np.flatnonzero(np.diff(window)) + 1
        for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, len(t)]):
            out[lo:hi] = self._window_excess(window[lo], t[lo:hi], x[lo:hi], y[lo:hi], depth[lo:hi])
        return out

    def _window_excess(self, n, t, x, y, depth):
        """Excess at samples inside query window n. Each puff's walk is linear there, so its
        track is a segment, and the puffs whose segment stays far from every sample are skipped."""
        c, dt = self.cfg, self.cfg.step_s
        t_lo, t_hi = n * self.window_s, (n + 1) * self.window_s
        released = self._step * dt
        first = int(np.searchsorted(released, t_lo - c.max_age_s))
        last = int(np.searchsorted(released, t[-1], side="right"))
        if last <= first:
            return np.zeros(len(t))
        rows = np.arange(first, last)
        knot = n - self._step[rows] // self._knot_steps          # the walk knot at or before t_lo
        walk_lo, walk_hi = self._walk[rows, knot], self._walk[rows, knot + 1]
        start = self._start[rows]
        here = np.column_stack([x, y]) - self._on_grid(self._drift, t)       # samples, common frame
        reach = CUTOFF_RADII * c.puff_radius(t_hi - released[rows])[:, None]
        near = np.all((start + np.minimum(walk_lo, walk_hi) - reach <= here.max(axis=0))
                      & (start + np.maximum(walk_lo, walk_hi) + reach >= here.min(axis=0)), axis=1)
        if not near.any():
            return np.zeros(len(t))
        rows, start, walk_lo, walk_hi, reach = rows[near], start[near], walk_lo[near], walk_hi[near], reach[near, 0]
        sample, puff = _pairs(here, start + (walk_lo + walk_hi) / 2,
                              reach + np.hypot(*(walk_hi - walk_lo).T) / 2)
        born = released[rows][puff]
        knot_t = np.maximum(born, t_lo)
        ts = t[sample]
        frac = np.clip((ts - knot_t) / (t_hi - knot_t), 0.0, 1.0)[:, None]
        centre = start[puff] + walk_lo[puff] + (walk_hi[puff] - walk_lo[puff]) * frac
        d2 = np.sum((here[sample] - centre) ** 2, axis=-1)
        age = ts - born
        alive = (age >= 0) & (age <= c.max_age_s)
        age = np.clip(age, 0.0, c.max_age_s)
        r2 = c.puff_radius(age) ** 2
        mass = self._rate * dt * np.exp(-age / c.decay_s)
        level = np.where(alive, mass / (2 * np.pi * r2) * np.exp(-0.5 * d2 / r2), 0.0)
        layer = np.exp(-0.5 * ((depth - self.cfg.layer_depth_m - self._on_grid(self._heave, t))
                               / c.layer_thickness_m) ** 2)
        return layer * np.bincount(sample, weights=level, minlength=len(t))


def _pairs(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(point, centre) index pairs to evaluate: every pair when there are few, else only those
    within ``radii`` of the centres (a k-d tree over the points)."""
    if len(points) * len(centres) <= DENSE_PAIRS:
        return np.repeat(np.arange(len(points)), len(centres)), np.tile(np.arange(len(centres)), len(points))
    from scipy.spatial import cKDTree    # only for large grids: scipy takes seconds to import on a busy machine

    found = cKDTree(points).query_ball_point(centres, radii)
    counts = np.fromiter(map(len, found), int, len(found))
    return np.concatenate(found).astype(int), np.repeat(np.arange(len(centres)), counts)


def quality_flags(values, rng: np.random.Generator, clip_qsu: float, low_signal_qsu: float,
                  error_rate: float) -> np.ndarray:
    """UviLux quality flags of readings: bit 0 ADC clipping, bit 2 low signal, bit 6 a random
    sampling error (drawn from ``rng``)."""
    values = np.asarray(values, float)
    flags = np.where(values >= clip_qsu, ADC_CLIPPING, 0) | np.where(values <= low_signal_qsu, LOW_SIGNAL, 0)
    return flags | np.where(rng.random(values.shape) < error_rate, SAMPLING_ERROR, 0)


@dataclass
class LaggedFluorometer:
    """A UviLux fluorometer: first-order response to the true level, then noise and flags."""
    response_s: float = tunable(3.0, "first-order response time constant, s (0: none)", lo=0.0, hi=600.0)
    noise_qsu: float = tunable(0.15, "sensor noise, QSU (1 sigma)", lo=0.0, hi=1e3)
    clip_qsu: float = tunable(50.0, "ADC clipping level, QSU", lo=0.0, hi=1e6)
    low_signal_qsu: float = tunable(0.05, "low-signal flag at or below, QSU", lo=-1e6, hi=1e6)
    error_rate: float = tunable(0.01, "probability of a sampling-error flag", lo=0.0, hi=1.0)
    seed: object = field(default=0, metadata={"doc": "random seed (anything numpy's default_rng takes)"})

    def __post_init__(self):
        check_tunables(self)
        self.rng = np.random.default_rng(self.seed)
        self.level: float | None = None
        self.time: float | None = None
        self._input: float | None = None

    def read(self, true_qsu: float, t: float) -> tuple[float, int]:
        """The reading and its flag at time ``t`` (s, non-decreasing) for the true level now."""
        values, flags = self.read_many([true_qsu], [t])
        return float(values[0]), int(flags[0])

    def read_many(self, true_qsu, t) -> tuple[np.ndarray, np.ndarray]:
        """Readings and flags for true levels at times ``t`` (1-D, non-decreasing, not before the
        last reading). The true level is taken to change linearly between readings."""
        true_qsu, t = np.asarray(true_qsu, float).ravel(), np.asarray(t, float).ravel()
        if not (np.all(np.isfinite(true_qsu)) and np.all(np.isfinite(t))):
            raise ValueError("LaggedFluorometer.read: true levels and times must be finite")
        if len(t) and (np.any(np.diff(t) < 0) or self.time is not None and t[0] < self.time):
            raise ValueError(f"LaggedFluorometer.read: time {t[0]:g} s is before the last reading's "
                             f"{self.time if self.time is not None else t[0]:g} s, or times go back")
        level = np.empty(len(t))
        y, x0, t0 = self.level, self._input, self.time
        for i, (x1, t1) in enumerate(zip(true_qsu.tolist(), t.tolist())):
            if y is None or self.response_s == 0:
                y = x1
            elif t1 > t0:
                h = (t1 - t0) / self.response_s
                settle = -math.expm1(-h)
                y = y * (1 - settle) + x0 * settle + (x1 - x0) * (1 - settle / h)
            level[i], x0, t0 = y, x1, t1
        self.level, self._input, self.time = y, x0, t0
        readings = level + self.rng.normal(0.0, self.noise_qsu, len(t)) if self.noise_qsu else level
        return readings, quality_flags(readings, self.rng, self.clip_qsu, self.low_signal_qsu, self.error_rate)


@dataclass
class CurrentMeter:
    """A vehicle's estimate of the water current, as a DVL-equipped AUV makes it (water track less
    bottom track, or an ADCP's cells): the flow it is in plus noise on each estimate, a bias and a
    compass error fixed for the mission."""
    noise_m_s: float = tunable(0.03, "noise of one estimate, m/s per axis (1 sigma)", lo=0.0, hi=1.0)
    bias_m_s: float = tunable(0.01, "bias for the mission, m/s per axis (1 sigma)", lo=0.0, hi=1.0)
    heading_error_deg: float = tunable(3.0, "compass error for the mission, deg (1 sigma)", lo=0.0, hi=45.0)
    seed: object = field(default=0, metadata={"doc": "random seed (anything numpy's default_rng takes)"})

    def __post_init__(self):
        check_tunables(self)
        self.rng = np.random.default_rng(self.seed)
        self.bias = self.rng.normal(0.0, self.bias_m_s, 2)
        self.turn = math.radians(self.rng.normal(0.0, self.heading_error_deg))

    def measure(self, flow) -> np.ndarray:
        """Estimates (..., 2: m/s east, north) of the true flows (..., 2), e.g. ``PuffPlume.flow(t)``."""
        flow = np.asarray(flow, float)
        cos, sin = math.cos(self.turn), math.sin(self.turn)  # a bearing turned by the compass error
        turned = np.stack([flow[..., 0] * cos + flow[..., 1] * sin, flow[..., 1] * cos - flow[..., 0] * sin], -1)
        return turned + self.bias + self.rng.normal(0.0, self.noise_m_s, flow.shape)


def sample_along(plume: PuffPlume, sensor: LaggedFluorometer, t, x, y, depth) -> tuple[np.ndarray, np.ndarray]:
    """The sensor's readings (QSU) and flags along a track: arrays of time (non-decreasing, not
    before ``plume.time``), x, y and depth. The plume is advanced to the last time."""
    t, x, y, depth = np.broadcast_arrays(*(np.asarray(v, float).ravel() for v in (t, x, y, depth)))
    for values, name in ((t, "t"), (x, "x"), (y, "y"), (depth, "depth")):
        if not np.all(np.isfinite(values)):
            raise ValueError(f"sample_along: {name} has values that are not finite")
    if len(t) and (np.any(np.diff(t) < 0) or t[0] < plume.time):
        raise ValueError(f"sample_along: times must be non-decreasing and not before the plume's {plume.time:g} s")
    true = np.empty(len(t))
    batch = np.floor((t - plume.time) / CHUNK_S).astype(int)
    bounds = np.flatnonzero(np.diff(batch)) + 1
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, len(t)]):
        plume.advance(t[lo])
        true[lo:hi] = plume.excess_at(t[lo:hi], x[lo:hi], y[lo:hi], depth[lo:hi]) + plume.background(x[lo:hi], y[lo:hi])
    if len(t):
        plume.advance(t[-1])
    return sensor.read_many(true, t)
