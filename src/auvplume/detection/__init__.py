"""Plume detection (thesis ch. 3) on numpy arrays, with no middleware."""
from auvplume.detection.clustering import ClusterResult, block_cluster, cluster, dbscan_cluster

__all__ = ["ClusterResult", "block_cluster", "cluster", "dbscan_cluster"]
