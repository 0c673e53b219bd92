"""Plume detection (thesis ch. 3) on numpy arrays, with no middleware.

>>> from auvplume.detection import Detector, DetectorConfig, NavState
>>> detector = Detector(DetectorConfig(range_m=5.0))
>>> detector.set_sector(150, 250)

Feed it pings (``detector.feed(ping, nav)``) and get a :class:`SweepResult` per sweep, or split
the cheap per-ping part (:meth:`Detector.add_ping`) from the per-sweep processing
(:meth:`Detector.process`) to run the latter on a worker thread. :class:`PlumeTracker` confirms plumes seen in N of the last M
sweeps.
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
from auvplume.detection.tracking import ConfirmedPlume, PlumeTracker, TrackerConfig, confirmed_list

__all__ = [
    "Cluster",
    "ClusterResult",
    "ConfirmedPlume",
    "Detector",
    "DetectorConfig",
    "NavState",
    "PlumeTracker",
    "PolarGrid",
    "SonarMount",
    "Sweep",
    "SweepResult",
    "SweepTracker",
    "TrackerConfig",
    "block_cluster",
    "cluster",
    "confirmed_list",
    "dbscan_cluster",
    "ping_range_m",
    "range_gate",
    "segment",
]
