"""Survey planning: group the detections of the search phase into survey areas and order them.

The plume detector reports cluster centres every sector scan; one seep is seen many times from
many places. pSurveyPlanner (thesis Appendix C.5.6) turns everything recorded during the search
into as few lawnmower surveys as possible: complete-linkage agglomerative clustering with the
survey area width as the cut-off, so that no group is wider than one survey area, then one
waypoint per group, visited nearest-first from the vehicle.
"""
from __future__ import annotations

import importlib
import math
import threading

import numpy as np

from auvplume.formats import (  # noqa: F401  (re-exported: the survey's formats)
    CLUSTER_FIELDS, CONFIRMED_FIELDS, Detection, format_coordinate, format_polygon, parse_cluster_list)


def preload_grouping() -> None:
    """Import scikit-learn (used by ``group_detections``) in the background, now.

    Reading cluster lists needs no scikit-learn, so it is imported only to group; an app that
    will group calls this at start-up: on a busy computer the import takes seconds, which at a
    high time warp would otherwise be spent while the helm waits for an answer."""
    threading.Thread(target=importlib.import_module, args=("sklearn.cluster",), daemon=True).start()


def group_detections(points: np.ndarray, survey_width: float) -> np.ndarray:
    """Label points (n, 2) so that no two points of one group are farther apart than survey_width.

    Complete linkage merges two groups only while their farthest pair is within the width (the
    thesis: "if the distance ... is more than the survey area width, merging is not performed",
    so exactly the width still merges). Points closer together than survey_width / 100 are
    merged before the linkage, which bounds the work for a long search that saw one seep in
    thousands of scans; a group's extent can grow by at most that resolution.

    Returns int labels 0..k-1, numbered in order of each group's first point.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if not survey_width > 0:
        raise ValueError(f"survey width must be > 0, got {survey_width}")
    if len(points) == 0:
        return np.zeros(0, dtype=int)
    resolution = survey_width / 100.0
    _, first, cell_of_point = np.unique(
        np.floor(points / resolution).astype(np.int64), axis=0, return_index=True, return_inverse=True
    )
    cell_of_point = cell_of_point.reshape(-1)
    cell_means = np.zeros((len(first), 2))
    np.add.at(cell_means, cell_of_point, points)
    cell_means /= np.bincount(cell_of_point)[:, None]
    if len(cell_means) == 1:
        cell_labels = np.zeros(1, dtype=int)
    else:
        from sklearn.cluster import AgglomerativeClustering  # here: reading cluster lists needs no sklearn

        clustering = AgglomerativeClustering(
            n_clusters=None,
            linkage="complete",
            distance_threshold=float(np.nextafter(survey_width, math.inf)),
        )
        cell_labels = clustering.fit_predict(cell_means)
    labels = cell_labels[cell_of_point]
    # Renumber by first appearance so the result does not depend on sklearn's internal order.
    _, first_index, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first_index))
    return rank[inverse.reshape(-1)]


def group_centres(points: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Centre of each group's bounding box, (k, 2) in label order.

    The bounding-box centre (rather than the mean) keeps every detection of a group inside a
    square survey area of the grouping width centred on the waypoint.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    count = int(labels.max()) + 1 if len(labels) else 0
    centres = np.empty((count, 2))
    for label in range(count):
        members = points[labels == label]
        centres[label] = (members.min(axis=0) + members.max(axis=0)) / 2.0
    return centres


def greedy_order(waypoints: np.ndarray, start: tuple[float, float]) -> np.ndarray:
    """Visiting order: the waypoint nearest to start first, then always the nearest to the last.

    Returns indices into waypoints; ties go to the lower index.
    """
    waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    remaining = list(range(len(waypoints)))
    order: list[int] = []
    here = np.asarray(start, dtype=float)
    while remaining:
        distances = np.hypot(*(waypoints[remaining] - here).T)
        nearest = remaining.pop(int(np.argmin(distances)))
        order.append(nearest)
        here = waypoints[nearest]
    return np.asarray(order, dtype=int)


def plan_survey(
    detections: list[Detection], survey_width: float, start: tuple[float, float]
) -> np.ndarray:
    """The survey waypoints (k, 2) for the recorded detections, in visiting order."""
    if not detections:
        return np.zeros((0, 2))
    points = np.array([(d.x, d.y) for d in detections], dtype=float)
    labels = group_detections(points, survey_width)
    centres = group_centres(points, labels)
    return centres[greedy_order(centres, start)]


def near_any(points, centres, radius: float) -> np.ndarray:
    """For each point (n, 2): is it within ``radius`` of one of ``centres`` (m, 2)?

    >>> near_any([(0, 0), (10, 0)], [(1, 1)], 2.0).tolist()
    [True, False]
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    if len(points) == 0 or len(centres) == 0:
        return np.zeros(len(points), dtype=bool)
    distances = np.hypot(*(points[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
    return (distances <= radius).any(axis=1)


class PeerClaims:
    """Plumes a fleet's other vehicles confirmed first: this vehicle leaves them to them.

    A peer's plume is theirs when it arrives while none of this vehicle's own confirmed plumes
    is within ``radius``; one this vehicle confirmed first stays its own. ``unclaimed`` keeps the
    detections no peer has claimed.

    >>> claims = PeerClaims(20.0)
    >>> claims.own([(70, 8)]); claims.peer([(72, 9), (-50, 0)])
    >>> claims.claimed, claims.unclaimed([Detection(71, 8, 1), Detection(-48, 1, 1)])
    ([(-50.0, 0.0)], [Detection(x=71, y=8, radius=1)])
    """

    def __init__(self, radius: float):
        self.radius = radius
        self.mine: list[tuple[float, float]] = []
        self.claimed: list[tuple[float, float]] = []

    def own(self, plumes) -> None:
        """This vehicle's confirmed plumes (each list holds all of them so far)."""
        self.mine = [(float(x), float(y)) for x, y in plumes]

    def peer(self, plumes) -> None:
        for x, y in plumes:
            point = [(float(x), float(y))]
            if not near_any(point, self.mine, self.radius)[0] and not near_any(point, self.claimed, self.radius)[0]:
                self.claimed.append(point[0])

    def new_own(self) -> list[tuple[float, float]]:
        """This vehicle's confirmed plumes that no peer claimed."""
        keep = ~near_any(self.mine, self.claimed, self.radius)
        return [p for p, k in zip(self.mine, keep) if k]

    def unclaimed(self, detections: list[Detection]) -> list[Detection]:
        keep = ~near_any([(d.x, d.y) for d in detections], self.claimed, self.radius)
        return [d for d, k in zip(detections, keep) if k]
