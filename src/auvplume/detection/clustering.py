"""Density clustering of a segmented image (thesis §3.8): block clustering and DBSCAN.

Both methods share the plume detector's clustering interface (§3.8.2): a *clustering block* is
the square of ``block_width_px`` pixels centred on a positive pixel, it is *high-density* when it
holds strictly more than ``min_fill_px`` positives, and the *cluster pixels* are the positives
inside high-density blocks. They differ only in how cluster pixels are grouped (§3.8.6).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from auvplume.detection._block_cluster import block_cluster_kernel

METHODS = ("block", "dbscan")


@dataclass
class ClusterResult:
    """What clustering found in one image; every image has the input's shape.

    Attributes
    ----------
    high_density_blocks : ndarray of uint8
        1 where a pixel lies in a high-density block, else 0.
    cluster_regions : ndarray of int32
        Cluster region labels 1..num_clusters (0 = none). Block clustering numbers regions in
        raster order of their first pixel.
    clusters : ndarray of int32
        The cluster pixels, labelled with their cluster (0 = background or noise).
    num_clusters : int
    centers : ndarray of float64, shape (num_clusters, 2)
        Row and column of each cluster's centre in pixels, the mean of its pixels (Eq. 3.3-3.4);
        row ``i`` is cluster ``i + 1``.
    radii : ndarray of float64, shape (num_clusters,)
        Distance in pixels from each centre to its farthest cluster pixel (Eq. 3.5).
    block_width_px : int
        The clustering block width actually used (odd, at least 3).
    min_fill_px : float
        A block is high-density when it holds strictly more positives than this.
    """

    high_density_blocks: np.ndarray
    cluster_regions: np.ndarray
    clusters: np.ndarray
    num_clusters: int
    centers: np.ndarray
    radii: np.ndarray
    block_width_px: int
    min_fill_px: float


def block_geometry(
    width_px: int, range_m: float, block_width_m: float, min_fill_percent: float
) -> tuple[int, float]:
    """Block width in pixels and fill threshold in pixels, as in Algorithm 1.

    The image spans ``2 * range_m`` across ``width_px`` pixels. The block width is taken to an
    odd number of pixels by ``2 * floor(w / 2) + 1`` so the block centres on a pixel, with a
    3-pixel minimum so a block always has neighbours.

    Examples
    --------
    >>> block_geometry(400, 15.0, 1.0, 30.0)   # 13.3 px -> 13 px, 30 % of 169 px
    (13, 50.7)
    >>> block_geometry(8, 4.0, 1.0, 50.0)      # 1 px -> the 3-pixel minimum
    (3, 4.5)
    """
    if not (math.isfinite(range_m) and range_m > 0):
        raise ValueError(f"range_m must be a positive number, got {range_m!r}")
    if not (math.isfinite(block_width_m) and block_width_m > 0):
        raise ValueError(f"block_width_m must be a positive number, got {block_width_m!r}")
    if not (0.0 <= min_fill_percent <= 100.0):
        raise ValueError(f"min_fill_percent must be within 0..100, got {min_fill_percent!r}")
    width = block_width_m * width_px / (2.0 * range_m)
    block_width_px = max(3, 2 * math.floor(width / 2.0) + 1)
    return block_width_px, block_width_px**2 * min_fill_percent / 100.0


def _binary_image(input_img) -> np.ndarray:
    """The image as C-contiguous uint8, non-zero where positive (no copy when it already is)."""
    img = np.asarray(input_img)
    if img.ndim != 2:
        raise ValueError(f"input_img must be a 2-D image, got shape {img.shape}")
    if img.dtype == np.uint8 and img.flags.c_contiguous:
        return img
    return np.ascontiguousarray(img != 0).view(np.uint8)


def block_cluster(input_img, range_m: float, block_width_m: float, min_fill_percent: float):
    """Block clustering (thesis Algorithm 1) of a segmented image, in O(pixels).

    Parameters
    ----------
    input_img : (M, N) array
        Segmented image; non-zero pixels are positive detections.
    range_m : float
        Sonar range: the image spans ``2 * range_m`` metres across its N columns.
    block_width_m : float
        Clustering block width in metres.
    min_fill_percent : float
        A block is high-density when more than this share of its pixels is positive.

    Returns
    -------
    ClusterResult
        Cluster regions are the 8-connected sets of high-density blocks; a cluster is the
        positives inside one region.

    Examples
    --------
    The thesis' Fig. 3.11(b): five positives fill a 3x3 block beyond 50 %.

    >>> img = np.array([[0, 0, 0], [1, 1, 1], [1, 1, 0]], np.uint8)
    >>> result = block_cluster(img, range_m=1.5, block_width_m=3.0, min_fill_percent=50)
    >>> result.num_clusters, result.block_width_px, result.min_fill_px
    (1, 3, 4.5)
    >>> result.centers, result.radii.round(3)
    (array([[1.4, 0.8]]), array([1.265]))
    """
    img = _binary_image(input_img)
    block_width_px, min_fill_px = block_geometry(
        img.shape[1], range_m, block_width_m, min_fill_percent
    )
    hd, regions, clusters, centers, radii = block_cluster_kernel(
        img, block_width_px // 2, min_fill_px
    )
    return ClusterResult(
        high_density_blocks=hd,
        cluster_regions=regions,
        clusters=clusters,
        num_clusters=len(radii),
        centers=centers,
        radii=radii,
        block_width_px=block_width_px,
        min_fill_px=min_fill_px,
    )


def centers_and_radii(clusters: np.ndarray, num_clusters: int) -> tuple[np.ndarray, np.ndarray]:
    """Centre (Eq. 3.3-3.4) and radius (Eq. 3.5) of every labelled cluster, with numpy.

    Examples
    --------
    >>> centers_and_radii(np.array([[1, 1, 0], [0, 0, 2]]), 2)
    (array([[0. , 0.5],
           [1. , 2. ]]), array([0.5, 0. ]))
    """
    rows, cols = np.nonzero(clusters)
    labels = clusters[rows, cols] - 1
    counts = np.bincount(labels, minlength=num_clusters).astype(np.float64)
    centers = np.empty((num_clusters, 2))
    centers[:, 0] = np.bincount(labels, rows, minlength=num_clusters) / counts
    centers[:, 1] = np.bincount(labels, cols, minlength=num_clusters) / counts
    dr = rows - centers[labels, 0]
    dc = cols - centers[labels, 1]
    radii = np.zeros(num_clusters)
    np.maximum.at(radii, labels, dr * dr + dc * dc)
    return centers, np.sqrt(radii)


def dbscan_cluster(input_img, range_m: float, block_width_m: float, min_fill_percent: float):
    """Cluster a segmented image with scikit-learn's DBSCAN, configured as in thesis §3.8.3.

    The positives' pixel coordinates are clustered with the Chebyshev metric (a square
    neighbourhood, the clustering block), ``eps`` = half the block width in pixels and
    ``min_samples`` = the smallest count strictly greater than the fill threshold (sklearn counts
    the point itself, as the block fill does). Core points are the pixels whose block is
    high-density, so both methods mark the same cluster pixels; DBSCAN only splits them into
    more clusters where core points are farther apart than ``eps`` (Fig. 3.20).

    ``cluster_regions`` labels each core point's block with the core's cluster; where blocks of
    different clusters overlap the lower label wins. Clusters are numbered in raster order of
    their first core point. scikit-learn holds every point's neighbour list at once, so memory
    (and time) grow with the number of positive pairs within a block: a degenerate image with
    wide blocks can need gigabytes, which is the reason for the block method.

    Examples
    --------
    >>> img = np.zeros((8, 8), np.uint8); img[1:4, 1:4] = 1; img[5:8, 5:8] = 1
    >>> dbscan_cluster(img, range_m=4.0, block_width_m=3.0, min_fill_percent=50).num_clusters
    2
    """
    from sklearn.cluster import DBSCAN

    img = _binary_image(input_img)
    block_width_px, min_fill_px = block_geometry(
        img.shape[1], range_m, block_width_m, min_fill_percent
    )
    points = np.argwhere(img)
    clusters = np.zeros(img.shape, np.int32)
    regions = np.zeros(img.shape, np.int32)
    num_clusters = 0
    if len(points):
        model = DBSCAN(
            eps=block_width_px / 2.0,
            min_samples=math.floor(min_fill_px) + 1,
            metric="chebyshev",
        ).fit(points)
        labels = model.labels_
        num_clusters = int(labels.max()) + 1
        clusters[points[:, 0], points[:, 1]] = labels + 1
        cores = points[model.core_sample_indices_]
        core_labels = labels[model.core_sample_indices_] + 1
        regions = _paint_core_blocks(img.shape, cores, core_labels, block_width_px, num_clusters)
    centers, radii = centers_and_radii(clusters, num_clusters)
    return ClusterResult(
        high_density_blocks=(regions > 0).astype(np.uint8),
        cluster_regions=regions,
        clusters=clusters,
        num_clusters=num_clusters,
        centers=centers,
        radii=radii,
        block_width_px=block_width_px,
        min_fill_px=min_fill_px,
    )


def _paint_core_blocks(shape, cores, core_labels, block_width_px, num_clusters):
    """Label image of the union of the cores' blocks; the lowest label wins on overlaps."""
    # Dilating (num_clusters + 1 - label) with a max filter keeps the lowest label.
    seeds = np.zeros(shape, np.float32)
    seeds[cores[:, 0], cores[:, 1]] = num_clusters + 1 - core_labels
    kernel = np.ones((block_width_px, block_width_px), np.uint8)
    grown = cv2.dilate(seeds, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return np.where(grown > 0, num_clusters + 1 - grown, 0).astype(np.int32)


def cluster(
    input_img,
    range_m: float,
    block_width_m: float,
    min_fill_percent: float,
    method: str = "block",
) -> ClusterResult:
    """Cluster with the method named ``"block"`` (default, fast) or ``"dbscan"``.

    Examples
    --------
    >>> img = np.ones((5, 5), np.uint8)
    >>> cluster(img, 2.5, 3.0, 50, method="dbscan").num_clusters
    1
    """
    if method == "block":
        return block_cluster(input_img, range_m, block_width_m, min_fill_percent)
    if method == "dbscan":
        return dbscan_cluster(input_img, range_m, block_width_m, min_fill_percent)
    raise ValueError(f"unknown clustering method {method!r}; choose one of {', '.join(METHODS)}")
