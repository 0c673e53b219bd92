"""The forward model: dissolved hydrocarbons from a point source drifting in a steady current.

In a frame centred on the source with ``along`` the distance downstream (towards the compass
direction the water flows to) and ``across`` the distance to the right of it, the excess
concentration for a unit source is

* downstream (``along >= 0``): ``exp(-(sqrt(along^2 + width^2) - width) / decay) * (width / w)
  * exp(-across^2 / (2 w^2))`` with ``w = width + spread * along``: the dissolved fraction decays
  as it drifts and spreads across the current, keeping its cross-current integral (apart from
  the decay);
* upstream (``along < 0``): ``exp(-(sqrt(along^2 + width^2) - width) / upstream) *
  exp(-across^2 / (2 width^2))``: only diffusion carries anything against the current, so it
  falls off within a few metres (exponentially, as in the steady advection-diffusion solution).

The square root rounds the peak (a seep has a size) and makes the model symmetric when
``upstream == decay`` and ``spread == 0``: a round patch with no current is a special case.

The peak, 1, is at the source, which is where a water sample should be taken. The same model
drives the simulated fluorometer's labelled ``--plume steady`` comparison
(``auvplume.sim.fluorometer``) and is the likelihood of the source estimate
(``auvplume.probmap.source``), which evaluates it compiled (``auvplume.probmap._likelihood``,
held to this function by tests/probmap/test_likelihood.py through benchmarks/numpy_likelihood.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PlumeShape:
    width_m: float = 6.0          # cross-current standard deviation at the source
    upstream_m: float = 6.0       # e-folding length against the current
    decay_m: float = 60.0         # e-folding length downstream
    spread_per_m: float = 0.15    # growth of the width per metre downstream


def current_frame(dx, dy, towards_deg):
    """(along, across) of offsets (dx east, dy north) for a current flowing towards ``towards_deg``
    (a number: the result has the offsets' precision; or an array broadcasting with them)."""
    if np.ndim(towards_deg):
        rad = np.radians(towards_deg)
        sin, cos = np.sin(rad), np.cos(rad)
    else:
        rad = math.radians(towards_deg)
        sin, cos = math.sin(rad), math.cos(rad)
    return dx * sin + dy * cos, dx * cos - dy * sin


def plume_shape(dx, dy, towards_deg, shape: PlumeShape):
    """Unit-peak excess at offsets (dx, dy) from the source (numpy-broadcastable; float32 offsets
    save memory in the rotation, but the float64 constants make the result float64: the
    likelihood's profile needs that precision where the shape is tiny, far from a candidate).
    The direction and the shape's fields may be arrays broadcasting with the offsets (one plume
    per row: a fit's finite differences at once)."""
    dx, dy = np.asarray(dx), np.asarray(dy)
    if dx.dtype != np.float32:
        dx, dy = dx.astype(float), dy.astype(float)
    width, upstream_m, decay_m, spread = (np.asarray(v, dtype=float) if np.ndim(v) else float(v)
                                          for v in (shape.width_m, shape.upstream_m, shape.decay_m,
                                                    shape.spread_per_m))
    along, across = current_frame(dx, dy, towards_deg)
    downstream = np.maximum(along, 0.0)
    inverse_width = 1.0 / (width + spread * downstream)
    length = np.where(along >= 0, decay_m, upstream_m)
    exponent = -(np.hypot(along, width) - width) / length - 0.5 * (across * inverse_width) ** 2
    return width * inverse_width * np.exp(exponent)
