"""A literal, deliberately plain implementation of thesis Algorithm 1 (§3.8.5).

It pads the image, sums the block around every positive pixel, paints each high-density block,
labels the padded image with scikit-image and crops. Its cost grows with the square of the block
width: it is the yardstick for tests and benchmarks, not for use.
"""
from __future__ import annotations

import numpy as np
from skimage.measure import label

from auvplume.detection.clustering import ClusterResult, block_geometry


def reference_high_density_blocks(padded, padding, min_fill_px, max_evaluations=None):
    """High-density blocks image of a padded image, one positive pixel at a time (row major).

    ``max_evaluations`` stops after that many clustering-block evaluations, to replay the
    thesis' Fig. 3.17 step by step.
    """
    rows, cols = padded.shape
    hd = np.zeros(padded.shape, np.uint8)
    evaluations = 0
    for y in range(padding, rows - padding):
        for x in range(padding, cols - padding):
            if not padded[y, x]:
                continue
            if max_evaluations is not None and evaluations >= max_evaluations:
                return hd
            evaluations += 1
            block = padded[y - padding : y + padding + 1, x - padding : x + padding + 1]
            if block.sum() > min_fill_px:
                hd[y - padding : y + padding + 1, x - padding : x + padding + 1] = 1
    return hd


def _raster_relabel(labels: np.ndarray) -> np.ndarray:
    """Renumber labels 1.. in raster order of their first pixel (the library's convention)."""
    flat = labels.ravel()
    present, first = np.unique(flat, return_index=True)
    order = present[np.argsort(first)]
    order = order[order != 0]
    mapping = np.zeros(int(flat.max()) + 1 if flat.size else 1, np.int32)
    mapping[order] = np.arange(1, len(order) + 1, dtype=np.int32)
    return mapping[labels]


def reference_block_cluster(input_img, range_m, block_width_m, min_fill_percent) -> ClusterResult:
    """Algorithm 1 as written, returning the same result as :func:`block_cluster`."""
    img = (np.asarray(input_img) != 0).astype(np.uint8)
    block_width_px, min_fill_px = block_geometry(
        img.shape[1], range_m, block_width_m, min_fill_percent
    )
    padding = block_width_px // 2
    padded = np.pad(img, padding, constant_values=0)
    hd = reference_high_density_blocks(padded, padding, min_fill_px)
    regions = label(hd, connectivity=2).astype(np.int32)
    clusters = padded.astype(np.int32) * regions
    inner = (slice(padding, padding + img.shape[0]), slice(padding, padding + img.shape[1]))
    hd, regions, clusters = hd[inner], regions[inner], clusters[inner]
    # Cropping keeps every region (each contains its core pixel) but may reorder first pixels.
    relabelled = _raster_relabel(regions)
    clusters = np.where(clusters > 0, relabelled, 0).astype(np.int32)
    regions = relabelled
    num_clusters = int(regions.max()) if regions.size else 0
    centers = np.empty((num_clusters, 2))
    radii = np.empty(num_clusters)
    for i in range(num_clusters):
        rows, cols = np.nonzero(clusters == i + 1)
        centers[i] = rows.mean(), cols.mean()
        dr = rows - centers[i, 0]
        dc = cols - centers[i, 1]
        radii[i] = np.sqrt(dr * dr + dc * dc).max()
    return ClusterResult(
        high_density_blocks=np.ascontiguousarray(hd),
        cluster_regions=np.ascontiguousarray(regions),
        clusters=np.ascontiguousarray(clusters),
        num_clusters=num_clusters,
        centers=centers,
        radii=radii,
        block_width_px=block_width_px,
        min_fill_px=min_fill_px,
    )
