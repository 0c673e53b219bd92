"""A second sea, written apart from both the estimator and ``auvplume.sim.sea``: a Lagrangian
particle plume in an eddying flow, so that the benchmark's time-varying figures can be checked
on physics neither was made or calibrated with (``localisation.py --plume particles``).

It reads the same regime parameters (``auvplume.sim.sea.SeaConfig``: seep, current, meander,
bursts, decay, layer, background) and turns them into its own dynamics:

* the seep releases ``RELEASE_PER_S`` particles a second while on, in on/off bursts with the
  same mean lengths, each from a random point of the bubble column's footprint (``COLUMN_M``);
* the flow is the mean current (turning as configured) plus a **spatially varying** meander:
  ``MODES`` random Fourier modes of a stream function (wavelengths ``WAVELENGTHS_M``, each
  oscillating at about one over the meander time), divergence-free, with the configured rms
  speed, so neighbouring parts of the plume are bent differently (the puff sea moves them all
  alike);
* each particle adds its own turbulent velocity, a Langevin (Ornstein-Uhlenbeck) process of
  rms ``TURBULENCE_M_S`` and Lagrangian time ``LAGRANGIAN_S`` per axis (Taylor dispersion: the
  plume spreads linearly near the seep and as a square root far from it), and its own vertical
  offset from the layer (an OU process of a third of the layer's thickness);
* the layer's centre heaves as an internal wave (a random period of 5-15 minutes), not a
  random walk, and each particle's mass decays with the configured e-folding time;
* the concentration at a sample is a kernel density of the particles (horizontal ``KERNEL_M``,
  vertical ``KERNEL_Z_M``), scaled so that a continuous release in the mean current alone makes
  ``source_qsu`` at the seep at the layer's centre on average, as the puff sea's does: the seep
  is the end of a line of particles (``RELEASE_PER_S`` / speed of them a metre), so half the
  line's level, the kernel's lateral peak widened by the column, and the vertical kernel's
  level averaged over the particles' offsets.

The fluorometer reading it (lag, noise, flags) is the benchmark's ``LaggedFluorometer``; the
plume answers the calls ``auvplume.sim.sea.sample_along`` makes (``time``, ``advance``,
``excess_at``, ``background``, ``flow``).
"""
from __future__ import annotations

import math

import numpy as np

from auvplume.sim.sea import SeaConfig

STEP_S = 2.0            # the particles' time step (a 1 Hz sample sees them as they are at its step)
RELEASE_PER_S = 3.0     # particles released per second while the seep is on
COLUMN_M = 0.5          # rms radius of the bubble column's footprint the particles start in
MODES = 6               # Fourier modes of the meander's stream function
WAVELENGTHS_M = (60.0, 250.0)
TURBULENCE_M_S = 0.03   # rms of a particle's own velocity, per axis
LAGRANGIAN_S = 40.0     # its correlation time
KERNEL_M = 1.2          # horizontal kernel (Gaussian sigma) of a particle's concentration
KERNEL_Z_M = 3.0        # vertical kernel
OFFSET_TIME_S = 300.0   # correlation time of a particle's vertical offset from the layer
MAX_RANGE_M = 180.0     # particles further than this from the seep are forgotten (beyond any survey)
MASS_FLOOR = 1e-3       # and those decayed to this fraction of their mass


class ParticlePlume:
    """The particle plume of a :class:`SeaConfig` (see the module docstring)."""

    def __init__(self, cfg: SeaConfig | None = None, seed=0):
        self.cfg = c = cfg or SeaConfig()
        self.rng = np.random.default_rng(seed)
        self.time = 0.0          # what sample_along has advanced the plume to
        self._clock = 0.0        # how far the particles have been stepped (never behind ``time``)
        self._seep = np.array([c.seep_x, c.seep_y])
        # the meander's modes: wave vectors, frequencies, phases and amplitudes of the stream function
        wavelength = np.exp(self.rng.uniform(*np.log(WAVELENGTHS_M), MODES))
        bearing = self.rng.uniform(0, 2 * math.pi, MODES)
        self._k = (2 * math.pi / wavelength)[:, None] * np.column_stack([np.cos(bearing), np.sin(bearing)])
        self._omega = self.rng.uniform(0.5, 1.5, MODES) / c.meander_time_s * self.rng.choice([-1, 1], MODES)
        self._phase = self.rng.uniform(0, 2 * math.pi, MODES)
        # each mode's rms speed is amplitude * |k| / sqrt(2): the modes share the meander's variance
        self._amplitude = c.meander_speed * math.sqrt(2.0 / MODES) / np.hypot(*self._k.T)
        self._heave_period = self.rng.uniform(300.0, 900.0)
        self._heave_phase = self.rng.uniform(0, 2 * math.pi)
        # the seep is the end of a line of particles (half a line's level), seen through the
        # particles' vertical offsets (their spread about the layer's centre, with the kernel's)
        offset_m = c.layer_thickness_m / 3
        vertical = KERNEL_Z_M / math.hypot(KERNEL_Z_M, offset_m)
        lateral = math.sqrt(2 * math.pi) * math.hypot(KERNEL_M, COLUMN_M / math.sqrt(2))
        self._mass = 2 * c.source_qsu * max(c.current_speed, 0.02) * lateral / RELEASE_PER_S / vertical
        self._offset_m = offset_m
        self._on = c.burst_off_s == 0 or self.rng.random() < c.burst_on_s / (c.burst_on_s + c.burst_off_s)
        self._switch = self._burst_length()
        self._xy = np.zeros((0, 2))
        self._velocity = np.zeros((0, 2))
        self._offset = np.zeros(0)
        self._born = np.zeros(0)

    def _burst_length(self) -> float:
        c = self.cfg
        if c.burst_off_s == 0:
            return math.inf
        return self.rng.exponential(c.burst_on_s if self._on else c.burst_off_s)

    # ---- the flow ------------------------------------------------------------------------------
    def _current(self, t) -> np.ndarray:
        c = self.cfg
        heading = np.radians(c.current_towards_deg + c.current_turn_deg_per_h * np.asarray(t, float) / 3600.0)
        return c.current_speed * np.stack([np.sin(heading), np.cos(heading)], -1)

    def _meander(self, xy: np.ndarray, t) -> np.ndarray:
        """The meander's velocity at points (n, 2) at time t (one, or one per point):
        u = dpsi/dy, v = -dpsi/dx."""
        argument = xy @ self._k.T - self._omega * np.asarray(t, float)[..., None] + self._phase
        speed = self._amplitude * np.cos(argument)
        return np.column_stack([speed @ self._k[:, 1], -(speed @ self._k[:, 0])])

    def flow(self, t) -> np.ndarray:
        """The flow at the seep at time(s) ``t``, shape ``t.shape + (2,)``: what a current meter
        near the plume measures."""
        t = np.asarray(t, float)
        meander = self._meander(np.broadcast_to(self._seep, (t.size, 2)), t.ravel())
        return self._current(t) + meander.reshape(t.shape + (2,))

    def background(self, x, y):
        """PAH background (QSU) at x, y: the configured level and gradient, as in the puff sea."""
        return self.cfg.background(x, y)

    def _layer_depth(self, t: float) -> float:
        c = self.cfg
        return c.layer_depth_m + math.sqrt(2) * c.heave_m * math.sin(2 * math.pi * t / self._heave_period
                                                                   + self._heave_phase)

    # ---- the particles -------------------------------------------------------------------------
    def _step(self) -> None:
        c, t = self.cfg, self._clock
        released = 0
        if c.source_qsu > 0:
            while self._switch <= t + STEP_S:  # the source switches inside this step
                self._on = not self._on
                self._switch += self._burst_length()
            released = self.rng.poisson(RELEASE_PER_S * STEP_S) if self._on else 0
        if released:
            self._xy = np.vstack([self._xy, self._seep + self.rng.normal(0, COLUMN_M / math.sqrt(2), (released, 2))])
            self._velocity = np.vstack([self._velocity, self.rng.normal(0, TURBULENCE_M_S, (released, 2))])
            self._offset = np.r_[self._offset, self.rng.normal(0, self._offset_m, released)]
            self._born = np.r_[self._born, t + self.rng.uniform(0, STEP_S, released)]
        n = len(self._born)
        if n:
            phi = math.exp(-STEP_S / LAGRANGIAN_S)
            self._velocity = phi * self._velocity + self.rng.normal(0, TURBULENCE_M_S * math.sqrt(1 - phi * phi),
                                                                    (n, 2))
            psi = math.exp(-STEP_S / OFFSET_TIME_S)
            self._offset = psi * self._offset + self.rng.normal(0, self._offset_m * math.sqrt(1 - psi * psi),
                                                                n)
            self._xy = self._xy + STEP_S * (self._current(t) + self._meander(self._xy, t) + self._velocity)
        self._clock = t + STEP_S
        keep = (np.hypot(*(self._xy - self._seep).T) < MAX_RANGE_M) & \
            (self._clock - self._born < c.decay_s * math.log(1 / MASS_FLOOR))
        if not keep.all():
            self._xy, self._velocity = self._xy[keep], self._velocity[keep]
            self._offset, self._born = self._offset[keep], self._born[keep]

    def _step_to(self, t: float) -> None:
        while self._clock + STEP_S <= t:
            self._step()

    def advance(self, t: float) -> None:
        t = float(t)
        if not math.isfinite(t) or t < self.time:
            raise ValueError(f"ParticlePlume.advance: time {t!r} is not finite or is before the plume's "
                             f"{self.time:g} s")
        self.time = t
        self._step_to(t)

    def excess_at(self, t, x, y, depth) -> np.ndarray:
        """PAH excess (QSU) at each (t, x, y, depth): 1-D arrays, t non-decreasing, not before the
        plume's time; each sample sees the particles as they are at the step it falls in."""
        t, x, y, depth = (np.asarray(v, float) for v in (t, x, y, depth))
        out = np.zeros(len(t))
        if len(t) and t[0] < self.time:
            raise ValueError(f"ParticlePlume.excess_at: time {t[0]:g} s is before the plume's {self.time:g} s")
        for i in range(len(t)):
            self._step_to(t[i])
            if not len(self._born):
                continue
            layer = self._layer_depth(t[i])
            r2 = (self._xy[:, 0] - x[i]) ** 2 + (self._xy[:, 1] - y[i]) ** 2
            near = r2 < (5 * KERNEL_M) ** 2
            if not near.any():
                continue
            dz = depth[i] - layer - self._offset[near]
            mass = np.exp(-(t[i] - self._born[near]) / self.cfg.decay_s)
            out[i] = self._mass * float(np.sum(mass * np.exp(-r2[near] / (2 * KERNEL_M ** 2) - dz * dz
                                                              / (2 * KERNEL_Z_M ** 2)))) / (2 * math.pi * KERNEL_M ** 2)
        return out
