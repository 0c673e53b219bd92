# cython: boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False, language_level=3
"""Block-clustering kernel (thesis Algorithm 1) in O(pixels), whatever the block width.

Algorithm 1 sums a block around every positive pixel and paints every high-density block, which
costs O(pixels x block_width**2). Here both steps are box sums read from summed-area tables
(``cv2.integral``), so each pixel costs the same at any block width:

1. the table of positives gives each pixel's block fill, clipped to the image (the same as the
   thesis' zero border padding); a positive pixel is a *core* when its fill is strictly greater
   than ``min_fill``;
2. the table of cores marks every pixel whose block holds at least one core: that is the union
   of the cores' blocks, the high-density-blocks image;
3. ``cv2.connectedComponents`` (8-connectivity) labels the cluster regions;
4. one pass renumbers the regions in raster order of their first pixel, masks the cluster pixels
   and lists them; passes over that list alone give centres and radii.

Call it through :func:`auvplume.detection.block_cluster`, which validates the arguments.
"""
import cv2
import numpy as np

cimport numpy as cnp
from libc.math cimport floor, sqrt

cnp.import_array()


cdef inline void window_sums(const int* upper, const int* lower, int* strip, int* out,
                             Py_ssize_t cols, Py_ssize_t pad) noexcept nogil:
    """out[c] = count in the block around column c, from two rows of a summed-area table.

    ``upper`` and ``lower`` are the table rows just below and at the top of the block, so
    ``strip[c] = upper[c] - lower[c]`` is the count in the block's rows over columns [0, c).
    """
    cdef Py_ssize_t c, lo, hi
    for c in range(cols + 1):
        strip[c] = upper[c] - lower[c]
    # Blocks clipped on the left, unclipped, clipped on the right (the middle loop vectorises).
    cdef Py_ssize_t left_end = pad if pad < cols else cols
    cdef Py_ssize_t right_start = cols - pad - 1 if cols - pad - 1 > left_end else left_end
    for c in range(left_end):
        hi = c + pad + 1 if c + pad + 1 < cols else cols
        out[c] = strip[hi]
    for c in range(left_end, right_start):
        out[c] = strip[c + pad + 1] - strip[c - pad]
    for c in range(right_start, cols):
        lo = c - pad if c > pad else 0
        hi = c + pad + 1 if c + pad + 1 < cols else cols
        out[c] = strip[hi] - strip[lo]


cdef inline void mark_cores(const unsigned char* binary, const int* fill, int threshold,
                            unsigned char* core, Py_ssize_t cols) noexcept nogil:
    cdef Py_ssize_t c
    for c in range(cols):
        core[c] = binary[c] & (fill[c] > threshold)


cdef inline void mark_positive(const int* count, unsigned char* out, Py_ssize_t cols) noexcept nogil:
    cdef Py_ssize_t c
    for c in range(cols):
        out[c] = count[c] > 0


def block_cluster_kernel(const unsigned char[:, ::1] binary, int pad, double min_fill):
    """Cluster a C-contiguous 0/1 uint8 image with square blocks of 2*pad+1 pixels.

    Returns ``(high_density_blocks, cluster_regions, clusters, centers, radii)``.
    """
    cdef Py_ssize_t rows = binary.shape[0], cols = binary.shape[1]
    cdef Py_ssize_t r, c, lo, hi, k, i
    # Fills are integers: fill > min_fill exactly when fill > floor(min_fill).
    cdef int threshold = <int>floor(min_fill)
    cdef int label, mapped, next_label, v

    strip_arr = np.empty(cols + 1, np.int32)
    fill_arr = np.empty(cols + 1, np.int32)
    cdef int[::1] strip = strip_arr, fill = fill_arr
    cdef int* strip_row = &strip[0]
    cdef int* fill_row = &fill[0]

    # 1. Cores: positive pixels whose clipped block holds more than min_fill positives.
    cdef int[:, ::1] sat = cv2.integral(np.asarray(binary), sdepth=cv2.CV_32S)
    core_arr = np.empty((rows, cols), np.uint8)
    cdef unsigned char[:, ::1] core = core_arr
    for r in range(rows):
        lo = r - pad if r > pad else 0
        hi = r + pad + 1 if r + pad + 1 < rows else rows
        window_sums(&sat[hi, 0], &sat[lo, 0], strip_row, fill_row, cols, pad)
        mark_cores(&binary[r, 0], fill_row, threshold, &core[r, 0], cols)

    # 2. High-density blocks: pixels whose clipped block holds a core.
    cdef int[:, ::1] core_sat = cv2.integral(core_arr, sdepth=cv2.CV_32S)
    hd_arr = core_arr  # each row of cores is read (through core_sat) before it is overwritten
    cdef unsigned char[:, ::1] hd = hd_arr
    for r in range(rows):
        lo = r - pad if r > pad else 0
        hi = r + pad + 1 if r + pad + 1 < rows else rows
        window_sums(&core_sat[hi, 0], &core_sat[lo, 0], strip_row, fill_row, cols, pad)
        mark_positive(fill_row, &hd[r, 0], cols)

    # 3. Cluster regions, 8-connected.
    num_labels, labels_arr = cv2.connectedComponents(hd_arr, connectivity=8, ltype=cv2.CV_32S)
    cdef int[:, ::1] regions = labels_arr

    # 4. Raster-order labels, cluster pixels and the list of them, in one branch-light pass.
    remap_arr = np.zeros(num_labels, np.int32)
    cdef int[::1] remap = remap_arr
    clusters_arr = np.empty((rows, cols), np.int32)
    cdef int[:, ::1] clusters = clusters_arr
    cdef Py_ssize_t n_pixels = sat[rows, cols]
    pixel_r_arr = np.empty(n_pixels + 1, np.int32)
    pixel_c_arr = np.empty(n_pixels + 1, np.int32)
    cdef int[::1] pixel_r = pixel_r_arr, pixel_c = pixel_c_arr
    k = 0
    next_label = 1
    cdef int* region_row
    cdef int* cluster_row
    cdef const unsigned char* binary_row
    cdef int* remap_p = &remap[0]
    cdef int* pr = &pixel_r[0]
    cdef int* pc = &pixel_c[0]
    for r in range(rows):
        region_row = &regions[r, 0]
        cluster_row = &clusters[r, 0]
        binary_row = &binary[r, 0]
        for c in range(cols):
            label = region_row[c]
            mapped = remap_p[label]
            if mapped == 0 and label != 0:
                mapped = next_label
                remap_p[label] = mapped
                next_label += 1
            region_row[c] = mapped
            v = binary_row[c] & (mapped != 0)
            cluster_row[c] = mapped * v
            pr[k] = <int>r
            pc[k] = <int>c
            k += v

    # 5. Centres (Eq. 3.3-3.4) and radii (Eq. 3.5) over the cluster pixels only.
    cdef Py_ssize_t num_clusters = next_label - 1
    counts_arr = np.zeros(num_clusters + 1, np.int64)
    sum_r_arr = np.zeros(num_clusters + 1, np.int64)
    sum_c_arr = np.zeros(num_clusters + 1, np.int64)
    cdef long long[::1] counts = counts_arr, sum_r = sum_r_arr, sum_c = sum_c_arr
    for i in range(k):
        label = clusters[pixel_r[i], pixel_c[i]]
        counts[label] += 1
        sum_r[label] += pixel_r[i]
        sum_c[label] += pixel_c[i]
    centers_arr = np.empty((num_clusters, 2), np.float64)
    cdef double[:, ::1] centers = centers_arr
    for i in range(num_clusters):
        centers[i, 0] = <double>sum_r[i + 1] / <double>counts[i + 1]
        centers[i, 1] = <double>sum_c[i + 1] / <double>counts[i + 1]
    radii_arr = np.zeros(num_clusters, np.float64)
    cdef double[::1] radii = radii_arr
    cdef double dr, dc, d2
    for i in range(k):
        label = clusters[pixel_r[i], pixel_c[i]] - 1
        dr = pixel_r[i] - centers[label, 0]
        dc = pixel_c[i] - centers[label, 1]
        d2 = dr * dr + dc * dc
        if d2 > radii[label]:
            radii[label] = d2
    for i in range(num_clusters):
        radii[i] = sqrt(radii[i])
    return hd_arr, labels_arr, clusters_arr, centers_arr, radii_arr
