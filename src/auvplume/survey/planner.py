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
from dataclasses import dataclass

import numpy as np



def preload_grouping() -> None:
    """Import scikit-learn (used by ``group_detections``) in the background, now.

    Reading cluster lists needs no scikit-learn, so it is imported only to group; an app that
    will group calls this at start-up: on a busy computer the import takes seconds, which at a
    high time warp would otherwise be spent while the helm waits for an answer."""
    threading.Thread(target=importlib.import_module, args=("sklearn.cluster",), daemon=True).start()

@dataclass(frozen=True)
class Detection:
    """One cluster reported by the plume detector, in the local frame (metres east, north)."""

    x: float
    y: float
    radius: float


CLUSTER_FIELDS = ("x", "y", "radius")
CONFIRMED_FIELDS = ("x", "y", "radius", "sightings", "uncertainty")  # PLUME_DETECTOR_CONFIRMED_LIST


def parse_cluster_list(text: str, fields: tuple[str, ...] = CLUSTER_FIELDS
                       ) -> tuple[list[Detection], list[str]]:
    """Parse a PLUME_DETECTOR_CLUSTER_CENTERS_LIST value ``"x,y,r:x,y,r"`` (or, with
    ``fields=CONFIRMED_FIELDS``, a PLUME_DETECTOR_CONFIRMED_LIST ``"x,y,r,sightings,sigma:..."``,
    whose first three fields are the same).

    Returns the detections and one message per malformed entry (which is skipped, so one bad
    entry does not lose the others). An empty string means no cluster; empty pieces between
    colons are ignored.

    >>> parse_cluster_list("10,20,1.5:-3,4,0.5")
    ([Detection(x=10.0, y=20.0, radius=1.5), Detection(x=-3.0, y=4.0, radius=0.5)], [])
    >>> parse_cluster_list("1,2")[1]
    ["entry 1 '1,2': expected x,y,radius"]
    >>> parse_cluster_list("10,20,1.5,3,0.25", CONFIRMED_FIELDS)[0]
    [Detection(x=10.0, y=20.0, radius=1.5)]
    """
    detections: list[Detection] = []
    errors: list[str] = []
    for number, entry in enumerate(text.split(":"), start=1):
        entry = entry.strip()
        if not entry:
            continue
        values = [value.strip() for value in entry.split(",")]
        if len(values) != len(fields):
            errors.append(f"entry {number} '{entry}': expected {','.join(fields)}")
            continue
        try:
            numbers = [float(value) for value in values]
        except ValueError:
            errors.append(f"entry {number} '{entry}': not a number")
            continue
        x, y, radius = numbers[:3]
        if not all(math.isfinite(v) for v in numbers) or radius < 0:
            errors.append(f"entry {number} '{entry}': values must be finite, radius >= 0")
            continue
        detections.append(Detection(x, y, radius))
    return detections, errors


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


def format_coordinate(value: float, decimals: int = 2) -> str:
    """A coordinate for a waypoint string: rounded, trailing zeros dropped, never "-0".

    >>> format_coordinate(50.0), format_coordinate(-12.345), format_coordinate(-0.001)
    ('50', '-12.35', '0')
    """
    text = f"{value:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def format_polygon(points: np.ndarray, decimals: int = 2) -> str:
    """A waypoint-behaviour update ``"polygon = X1,Y1 : X2,Y2"`` (thesis C.5.5-C.5.7).

    A single waypoint is written twice: the waypoint behaviour does not update its flags
    correctly when its list holds only one point.

    >>> format_polygon([(50, 150), (60.5, 160)])
    'polygon = 50,150 : 60.5,160'
    >>> format_polygon([(3, -4)])
    'polygon = 3,-4 : 3,-4'
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) == 0:
        raise ValueError("a waypoint update needs at least one point")
    if len(points) == 1:
        points = np.vstack([points, points])
    pairs = (f"{format_coordinate(x, decimals)},{format_coordinate(y, decimals)}" for x, y in points)
    return "polygon = " + " : ".join(pairs)
