"""The sonar's acoustic targets as a prior on the seep's position (``auvplume.probmap.source``):
the detections grouped into targets, each a Gaussian, over a uniform floor for a seep the sonar
missed. Its own module because pProbMapper builds it from the detections apart from the PAH.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
# scipy is imported in the functions that use it: apps importing this start without it (benchmarks/startup.py)

from auvplume.survey import group_detections

if TYPE_CHECKING:
    from auvplume.probmap.source import SourceConfig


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
        from scipy.special import logsumexp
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
