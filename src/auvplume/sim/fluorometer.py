"""A UviLux PAH/CDOM fluorometer in a steady dissolved-hydrocarbon plume downstream of a seep.

This is the estimator's own world, kept for comparison (uSimUviLux ``plume = steady``, ``auvplume
demo --plume steady``); the default simulated sea is ``auvplume.sim.sea``'s time-varying puffs.
The field is a steady advected plume (the forward model of ``auvplume.probmap.plume``): from
the seep the dissolved fraction drifts with the current, decays along it with e-folding length
``decay_length_m`` and spreads across it (width growing linearly with distance), in a layer of
``layer_thickness_m`` around ``layer_depth_m``. Upstream of the source it falls off within
``upstream_length_m``. The peak
is at the seep, which is where a water sample should be taken.

Readings are the field plus Gaussian sensor noise in QSU, with UviLux-style quality flags
(thesis Appendix C.5.1): bit 0 ADC clipping above ``clip_qsu``, bit 2 low signal, bit 6 a random
sampling error with probability ``error_rate`` (``auvplume.sim.sea.quality_flags``). Seedable.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvplume.probmap.plume import PlumeShape, plume_shape
from auvplume.sim.sea import ADC_CLIPPING, LOW_SIGNAL, SAMPLING_ERROR, SeaConfig, quality_flags  # noqa: F401
from auvplume.tunable import tunable


@dataclass
class PlumeField:
    """The steady plume: the seep's and layer's defaults are the simulated sea's (SeaConfig)."""
    seep_x: float = SeaConfig.seep_x
    seep_y: float = SeaConfig.seep_y
    current_towards_deg: float = SeaConfig.current_towards_deg
    peak_qsu: float = tunable(SeaConfig.source_qsu, "PAH excess at the seep (steady plume), QSU", lo=0.0, hi=1e4)
    background_qsu: float = SeaConfig.background_qsu
    decay_length_m: float = tunable(60.0, "e-folding length along the current (steady plume), m", lo=0.1, hi=1e5)
    upstream_length_m: float = tunable(6.0, "fall-off length upstream of the seep (steady plume), m",
                                       lo=0.1, hi=1e4)
    source_width_m: float = tunable(6.0, "plume width at the seep (steady plume), m", lo=0.1, hi=1e4)
    spread_per_m: float = tunable(0.15, "widening per metre downstream (steady plume)", lo=0.0, hi=10.0)
    layer_depth_m: float = SeaConfig.layer_depth_m
    layer_thickness_m: float = SeaConfig.layer_thickness_m
    cdom_fraction: float = SeaConfig.cdom_fraction
    cdom_background_qsu: float = SeaConfig.cdom_background_qsu

    def excess(self, x, y, depth):
        """PAH above background (QSU) at local x, y (m) and depth (m); numpy-broadcastable."""
        shape = PlumeShape(self.source_width_m, self.upstream_length_m, self.decay_length_m, self.spread_per_m)
        dx, dy = np.asarray(x, float) - self.seep_x, np.asarray(y, float) - self.seep_y
        layer = np.exp(-0.5 * ((np.asarray(depth, float) - self.layer_depth_m) / self.layer_thickness_m) ** 2)
        return self.peak_qsu * plume_shape(dx, dy, self.current_towards_deg, shape) * layer


@dataclass
class Reading:
    pah_qsu: float
    cdom_qsu: float
    pah_flag: int
    cdom_flag: int


class UviLuxSimulator:
    """Sample a :class:`PlumeField` as the PAH and CDOM UviLux sensors would."""

    def __init__(self, field: PlumeField | None = None, noise_qsu: float = 0.15, clip_qsu: float = 50.0,
                 low_signal_qsu: float = 0.05, error_rate: float = 0.01, seed: int | None = 0):
        self.field = field or PlumeField()
        self.noise_qsu = noise_qsu
        self.clip_qsu = clip_qsu
        self.low_signal_qsu = low_signal_qsu
        self.error_rate = error_rate
        self.rng = np.random.default_rng(seed)

    def read(self, x: float, y: float, depth: float) -> Reading:
        excess = float(self.field.excess(x, y, depth))
        pah = self.field.background_qsu + excess + self.rng.normal(0.0, self.noise_qsu)
        cdom = self.field.cdom_background_qsu + self.field.cdom_fraction * excess \
            + self.rng.normal(0.0, self.noise_qsu)
        return Reading(pah, cdom, self._flag(pah), self._flag(cdom))

    def _flag(self, value: float) -> int:
        return int(quality_flags(value, self.rng, self.clip_qsu, self.low_signal_qsu, self.error_rate))
