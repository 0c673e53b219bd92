"""Plume detection (thesis ch. 3) on numpy arrays, with no middleware.

>>> from auvplume.detection import Detector, DetectorConfig, NavState
>>> detector = Detector(DetectorConfig(range_m=5.0))
>>> detector.set_sector(150, 250)

Feed it pings (``detector.feed(ping, nav)``) and get a :class:`SweepResult` per sweep, or split
the cheap per-ping part (:meth:`Detector.add_ping`) from the per-sweep processing
(:meth:`Detector.process`) to run the latter on a worker thread.
"""
from auvplume.detection.clustering import ClusterResult, block_cluster, cluster, dbscan_cluster
from auvplume.detection.detector import (
    Cluster,
    Detector,
    DetectorConfig,
    Sweep,
    SweepResult,
    ping_range_m,
    range_gate,
    segment,
)
from auvplume.detection.geometry import NavState, PolarGrid, SonarMount
from auvplume.detection.sweep import SweepTracker

__all__ = [
    "Cluster",
    "ClusterResult",
    "Detector",
    "DetectorConfig",
    "NavState",
    "PolarGrid",
    "SonarMount",
    "Sweep",
    "SweepResult",
    "SweepTracker",
    "block_cluster",
    "cluster",
    "dbscan_cluster",
    "ping_range_m",
    "range_gate",
    "segment",
]
