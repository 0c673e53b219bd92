"""Block clustering and DBSCAN: the thesis' worked examples (§3.8) and randomised properties."""
from __future__ import annotations

import numpy as np
import pytest

from auvplume.detection import ClusterResult, block_cluster, cluster, dbscan_cluster
from auvplume.detection._reference import reference_block_cluster, reference_high_density_blocks
from auvplume.detection.clustering import block_geometry, centers_and_radii


def grid(text: str) -> np.ndarray:
    return np.array([[int(v) for v in line.split()] for line in text.strip().splitlines()])


def crop(padded: np.ndarray, pad: int = 1) -> np.ndarray:
    return padded[pad:-pad, pad:-pad]


def pixels(img):
    """Arguments that make one pixel one metre: the image spans 2 * range = its width."""
    return {"range_m": img.shape[1] / 2.0}


# Fig. 3.15(a): the 8x8 input image; 3-pixel block, 50 % fill.
FIG_3_15_A = grid("""
1 1 1 0 0 1 1 1
1 1 0 0 0 1 0 1
0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0
0 0 0 0 1 1 0 0
0 0 1 1 1 1 0 0
0 1 0 0 0 0 0 1
0 0 0 0 0 0 0 1
""")

# Fig. 3.17(a) and 3.14(a): the padded input (Fig. 3.15(b) misprints row 6 as 0 0 0 0 0 1 1 1 1 0).
FIG_3_17_A = grid("""
0 0 0 0 0 0 0 0 0 0
0 1 1 1 0 0 1 1 1 0
0 1 1 0 0 0 1 0 1 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 1 1 0 0 0
0 0 0 1 1 1 1 0 0 0
0 0 1 0 0 0 0 0 1 0
0 0 0 0 0 0 0 0 1 0
0 0 0 0 0 0 0 0 0 0
""")

FIG_3_15_C = grid("""
0 1 1 1 0 0 1 1 1 0
0 1 1 1 0 0 1 1 1 0
0 1 1 1 0 0 1 1 1 0
0 1 1 1 0 0 0 0 0 0
0 0 0 0 1 1 1 0 0 0
0 0 0 0 1 1 1 0 0 0
0 0 0 0 1 1 1 0 0 0
0 0 0 0 1 1 1 0 0 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0
""")

FIG_3_15_D = grid("""
0 1 1 1 0 0 2 2 2 0
0 1 1 1 0 0 2 2 2 0
0 1 1 1 0 0 2 2 2 0
0 1 1 1 0 0 0 0 0 0
0 0 0 0 1 1 1 0 0 0
0 0 0 0 1 1 1 0 0 0
0 0 0 0 1 1 1 0 0 0
0 0 0 0 1 1 1 0 0 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0
""")

# Fig. 3.15(e) = Fig. 3.20(a), the block clustering output.
FIG_3_15_E = grid("""
0 0 0 0 0 0 0 0 0 0
0 1 1 1 0 0 2 2 2 0
0 1 1 0 0 0 2 0 2 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 1 1 0 0 0
0 0 0 0 1 1 1 0 0 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0
""")

# Fig. 3.20(b), the DBSCAN output: the lower-left cluster splits in two. The thesis prints
# cluster 3 one column to the right; §3.8.6 says both methods mark the same pixels, as here.
FIG_3_20_B = grid("""
0 0 0 0 0 0 0 0 0 0
0 1 1 1 0 0 2 2 2 0
0 1 1 0 0 0 2 0 2 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 3 3 0 0 0
0 0 0 0 3 3 3 0 0 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0 0
""")

FIG_3_17_D = np.zeros((10, 10), int)
FIG_3_17_D[0:3, 1:4] = 1


@pytest.mark.parametrize("clusterer", [block_cluster, reference_block_cluster])
def test_fig_3_11_low_and_high_density_blocks(clusterer):
    low = grid("0 0 0\n0 1 1\n0 1 1")
    high = grid("0 0 0\n1 1 1\n1 1 0")
    result = clusterer(low, block_width_m=3.0, min_fill_percent=50, **pixels(low))
    assert result.min_fill_px == 4.5 and result.block_width_px == 3
    assert result.num_clusters == 0
    assert not result.high_density_blocks.any() and not result.clusters.any()
    result = clusterer(high, block_width_m=3.0, min_fill_percent=50, **pixels(high))
    assert result.num_clusters == 1
    np.testing.assert_array_equal(result.high_density_blocks, np.ones((3, 3)))
    np.testing.assert_array_equal(result.clusters, high)
    np.testing.assert_array_equal(result.centers, [[1.4, 0.8]])


def test_fig_3_15_padding_matches_the_thesis_padded_input():
    np.testing.assert_array_equal(np.pad(FIG_3_15_A, 1), FIG_3_17_A)


@pytest.mark.parametrize("clusterer", [block_cluster, reference_block_cluster])
def test_fig_3_15_images(clusterer):
    result = clusterer(FIG_3_15_A, block_width_m=3.0, min_fill_percent=50, **pixels(FIG_3_15_A))
    assert isinstance(result, ClusterResult)
    assert result.high_density_blocks.dtype == np.uint8
    assert result.cluster_regions.dtype == np.int32 and result.clusters.dtype == np.int32
    np.testing.assert_array_equal(result.high_density_blocks, crop(FIG_3_15_C))
    np.testing.assert_array_equal(result.cluster_regions, crop(FIG_3_15_D))
    np.testing.assert_array_equal(result.clusters, crop(FIG_3_15_E))
    assert result.num_clusters == 2
    # Eq. 3.3-3.5 by hand: cluster 1 is (0,0) (0,1) (0,2) (1,0) (1,1) (4,4) (4,5) (5,3) (5,4) (5,5).
    rows = np.array([0, 0, 0, 1, 1, 4, 4, 5, 5, 5])
    cols = np.array([0, 1, 2, 0, 1, 4, 5, 3, 4, 5])
    np.testing.assert_allclose(result.centers[0], [rows.mean(), cols.mean()])
    np.testing.assert_allclose(result.radii[0], np.hypot(rows - 2.5, cols - 2.5).max())
    np.testing.assert_allclose(result.centers[1], [0.4, 6.0])
    np.testing.assert_allclose(result.radii[1], np.hypot(0.6, 1.0))


def test_fig_3_17_high_density_blocks_step_by_step():
    after_first = reference_high_density_blocks(FIG_3_17_A, 1, 4.5, max_evaluations=1)
    np.testing.assert_array_equal(after_first, np.zeros((10, 10)))
    after_second = reference_high_density_blocks(FIG_3_17_A, 1, 4.5, max_evaluations=2)
    np.testing.assert_array_equal(after_second, FIG_3_17_D)
    np.testing.assert_array_equal(reference_high_density_blocks(FIG_3_17_A, 1, 4.5), FIG_3_15_C)


def test_fig_3_20_block_and_dbscan_outputs():
    args = dict(block_width_m=3.0, min_fill_percent=50, **pixels(FIG_3_15_A))
    np.testing.assert_array_equal(cluster(FIG_3_15_A, method="block", **args).clusters,
                                  crop(FIG_3_15_E))
    db = cluster(FIG_3_15_A, method="dbscan", **args)
    np.testing.assert_array_equal(db.clusters, crop(FIG_3_20_B))
    assert db.num_clusters == 3
    np.testing.assert_array_equal(db.high_density_blocks, crop(FIG_3_15_C))


@pytest.mark.parametrize(
    "width_px, range_m, block_m, fill, expected",
    [
        (400, 15.0, 1.0, 30.0, (13, 50.7)),  # 13.33 px
        (400, 10.0, 1.0, 30.0, (21, 132.3)),  # exactly 20 px -> 21
        (400, 5.0, 0.25, 1.0, (11, 1.21)),  # 10 px -> 11
        (400, 5.0, 10.0, 1.0, (401, 1608.01)),  # the degenerate end of the thesis' sweep
        (8, 4.0, 1.0, 50.0, (3, 4.5)),  # 1 px -> minimum of 3
        (100, 10.0, 0.9, 0.0, (5, 0.0)),  # 4.5 px -> 5
    ],
)
def test_block_geometry(width_px, range_m, block_m, fill, expected):
    bw, fill_px = block_geometry(width_px, range_m, block_m, fill)
    assert bw == expected[0]
    assert fill_px == pytest.approx(expected[1])


def test_fill_test_is_strictly_greater():
    img = np.zeros((5, 5), np.uint8)
    img[1:4, 1:4] = 1  # the centre pixel's block holds 9 of 9
    assert block_cluster(img, 2.5, 3.0, 100.0).num_clusters == 0  # 9 > 9 fails
    assert block_cluster(img, 2.5, 3.0, 99.0).num_clusters == 1
    assert dbscan_cluster(img, 2.5, 3.0, 100.0).num_clusters == 0
    assert dbscan_cluster(img, 2.5, 3.0, 99.0).num_clusters == 1


@pytest.mark.parametrize("bad", [dict(range_m=0), dict(range_m=-1), dict(block_width_m=0),
                                 dict(min_fill_percent=101), dict(min_fill_percent=-1),
                                 dict(range_m=float("nan"))])
def test_bad_arguments_raise(bad):
    args = dict(range_m=5.0, block_width_m=1.0, min_fill_percent=30.0) | bad
    with pytest.raises(ValueError):
        block_cluster(np.zeros((4, 4), np.uint8), **args)
    with pytest.raises(ValueError, match="2-D"):
        block_cluster(np.zeros(4, np.uint8), 5.0, 1.0, 30.0)
    with pytest.raises(ValueError, match="unknown clustering method"):
        cluster(np.zeros((4, 4), np.uint8), 5.0, 1.0, 30.0, method="kmeans")


def assert_same_result(a: ClusterResult, b: ClusterResult):
    np.testing.assert_array_equal(a.high_density_blocks, b.high_density_blocks)
    np.testing.assert_array_equal(a.cluster_regions, b.cluster_regions)
    np.testing.assert_array_equal(a.clusters, b.clusters)
    assert a.num_clusters == b.num_clusters
    np.testing.assert_array_equal(a.centers, b.centers)
    np.testing.assert_array_equal(a.radii, b.radii)
    assert (a.block_width_px, a.min_fill_px) == (b.block_width_px, b.min_fill_px)


def random_cases(count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        rows, cols = rng.integers(1, 40, size=2)
        density = rng.choice([0.02, 0.1, 0.3, 0.6, 0.95])
        img = (rng.random((rows, cols)) < density).astype(np.uint8)
        if rng.random() < 0.5:  # positives along the edges and corners
            img[[0, -1], :] |= (rng.random((2, cols)) < 0.7).astype(np.uint8)
            img[:, [0, -1]] |= (rng.random((rows, 2)) < 0.7).astype(np.uint8)
        block_px = rng.choice([1, 3, 4, 5, 7, 9, 15, 2 * max(rows, cols) + 3])
        fill = rng.choice([0.0, 1.0, 10.0, 30.0, 50.0, 80.0, 100.0])
        yield img, cols / 2.0, float(block_px), float(fill)


@pytest.mark.parametrize("seed", range(6))
def test_cython_kernel_equals_reference_on_random_images(seed):
    for img, range_m, block_m, fill in random_cases(60, seed):
        assert_same_result(block_cluster(img, range_m, block_m, fill),
                           reference_block_cluster(img, range_m, block_m, fill))


def test_cython_kernel_equals_reference_on_edge_cases():
    cases = [np.zeros((6, 9), np.uint8), np.ones((6, 9), np.uint8), np.ones((1, 1), np.uint8),
             np.eye(12, dtype=np.uint8), np.ones((1, 30), np.uint8), np.ones((30, 1), np.uint8)]
    frame = np.zeros((15, 15), np.uint8)
    frame[[0, -1], :] = 1
    frame[:, [0, -1]] = 1
    cases.append(frame)
    # Regions that reach the image edge at different depths: the padded labelling orders them
    # differently from the cropped one, which must still match.
    staggered = np.zeros((12, 20), np.uint8)
    staggered[0:3, 12:15] = 1
    staggered[1:4, 2:5] = 1
    cases.append(staggered)
    # Mostly empty, as sonar grids are: the kernel skips empty rows and unreachable columns.
    sparse = np.zeros((120, 150), np.uint8)
    sparse[40:46, 100:108] = 1
    sparse[90:93, 10:12] = 1
    sparse[119, 149] = sparse[0, 75] = 1
    cases.append(sparse)
    for img in cases:
        for block_m in (3.0, 5.0, 9.0, 41.0, 301.0):
            for fill in (0.0, 20.0, 50.0):
                args = (img.shape[1] / 2.0, block_m, fill)
                assert_same_result(block_cluster(img, *args), reference_block_cluster(img, *args))


def test_non_binary_and_non_contiguous_inputs_count_nonzero_pixels():
    rng = np.random.default_rng(7)
    img = (rng.random((30, 40)) < 0.4) * rng.integers(1, 255, (30, 40))
    expected = block_cluster((img != 0).astype(np.uint8), 20.0, 5.0, 30.0)
    assert_same_result(block_cluster(img.astype(np.float32), 20.0, 5.0, 30.0), expected)
    assert_same_result(block_cluster(img.astype(bool), 20.0, 5.0, 30.0), expected)
    wide = np.zeros((30, 80), np.uint8)
    wide[:, ::2] = img != 0
    assert_same_result(block_cluster(wide[:, ::2], 20.0, 5.0, 30.0), expected)


def test_centers_and_radii_helper_matches_the_kernel():
    rng = np.random.default_rng(3)
    img = (rng.random((60, 60)) < 0.3).astype(np.uint8)
    result = block_cluster(img, 30.0, 5.0, 30.0)
    centers, radii = centers_and_radii(result.clusters, result.num_clusters)
    np.testing.assert_allclose(centers, result.centers, rtol=1e-12)
    np.testing.assert_allclose(radii, result.radii, rtol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_block_and_dbscan_mark_the_same_cluster_pixels(seed):
    for img, range_m, block_m, fill in random_cases(40, 100 + seed):
        block = block_cluster(img, range_m, block_m, fill)
        db = dbscan_cluster(img, range_m, block_m, fill)
        np.testing.assert_array_equal(block.clusters > 0, db.clusters > 0)
        np.testing.assert_array_equal(block.high_density_blocks, db.high_density_blocks)
        assert db.num_clusters >= block.num_clusters
        # Every DBSCAN cluster lies inside one block cluster.
        for label in range(1, db.num_clusters + 1):
            assert len(np.unique(block.clusters[db.clusters == label])) == 1
        centers, radii = centers_and_radii(db.clusters, db.num_clusters)
        np.testing.assert_array_equal(db.centers, centers)
        np.testing.assert_array_equal(db.radii, radii)
