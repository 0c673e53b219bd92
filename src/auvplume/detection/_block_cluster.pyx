# cython: boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False, language_level=3
"""Block-clustering kernel (thesis Algorithm 1) in O(pixels), whatever the block width.

Algorithm 1 sums a block around every positive pixel and paints every high-density block, which
costs O(pixels x block_width**2). Here both steps are box sums kept as running sums (a summed-
area table built a row at a time: column counts over the block's rows, slid down the image,
then a prefix sum along the row), so each pixel costs the same at any block width:

1. the block fill of every positive pixel, clipped to the image (the same as the thesis' zero
   border padding); a positive pixel is a *core* when its fill is strictly greater than
   ``min_fill``;
2. the same running sums over the cores mark every pixel whose block holds a core: that is the
   union of the cores' blocks, the high-density-blocks image;
3. ``cv2.connectedComponents`` (8-connectivity) labels the cluster regions;
4. the regions are numbered in raster order of their first pixel (cv2's labels are copied when
   already in that order), and the cluster pixels picked out and listed; passes over that list
   alone give centres and radii.

Sonar grids are mostly empty, so rows without positives (or cores within a block's reach) are
skipped and the columns are limited to those the positives (cores) can reach; the results are
those of the whole image.

Call it through :func:`auvplume.detection.block_cluster`, which validates the arguments.
"""
import cv2
import numpy as np

cimport numpy as cnp
from libc.math cimport floor, sqrt
from libc.string cimport memcpy

cnp.import_array()


cdef inline void window_sums(const int* column_counts, int* strip, int* out,
                             Py_ssize_t cols, Py_ssize_t pad) noexcept nogil:
    """out[c] = sum of column_counts over the block around column c, clipped to [0, cols)."""
    cdef Py_ssize_t c, lo, hi
    cdef int running = 0  # a local sum: strip may alias column_counts for the compiler
    strip[0] = 0
    for c in range(cols):
        running = running + column_counts[c]
        strip[c + 1] = running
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


cdef inline void window_any(const int* column_counts, int* strip, unsigned char* out,
                            Py_ssize_t cols, Py_ssize_t pad) noexcept nogil:
    """out[c] = 1 when the block around column c (clipped to [0, cols)) holds a count."""
    cdef Py_ssize_t c, lo, hi
    cdef int running = 0  # a local sum: strip may alias column_counts for the compiler
    strip[0] = 0
    for c in range(cols):
        running = running + column_counts[c]
        strip[c + 1] = running
    cdef Py_ssize_t left_end = pad if pad < cols else cols
    cdef Py_ssize_t right_start = cols - pad - 1 if cols - pad - 1 > left_end else left_end
    for c in range(left_end):
        hi = c + pad + 1 if c + pad + 1 < cols else cols
        out[c] = strip[hi] > 0
    for c in range(left_end, right_start):
        out[c] = strip[c + pad + 1] > strip[c - pad]
    for c in range(right_start, cols):
        lo = c - pad if c > pad else 0
        hi = c + pad + 1 if c + pad + 1 < cols else cols
        out[c] = strip[hi] > strip[lo]


cdef inline void add_row(int* counts, const unsigned char* row, Py_ssize_t n) noexcept nogil:
    cdef Py_ssize_t c
    for c in range(n):
        counts[c] += row[c] != 0


cdef inline void subtract_row(int* counts, const unsigned char* row, Py_ssize_t n) noexcept nogil:
    cdef Py_ssize_t c
    for c in range(n):
        counts[c] -= row[c] != 0


def _nothing(Py_ssize_t rows, Py_ssize_t cols):
    return (np.zeros((rows, cols), np.uint8), np.zeros((rows, cols), np.int32),
            np.zeros((rows, cols), np.int32), np.empty((0, 2)), np.empty(0))


def block_cluster_kernel(const unsigned char[:, ::1] image, int pad, double min_fill):
    """Cluster a C-contiguous uint8 image (non-zero = positive) with blocks of 2*pad+1 pixels.

    Returns ``(high_density_blocks, cluster_regions, clusters, centers, radii)``.
    """
    cdef Py_ssize_t rows = image.shape[0], cols = image.shape[1]
    cdef Py_ssize_t r, c, i, add, drop
    # Fills are integers: fill > min_fill exactly when fill > floor(min_fill).
    cdef int threshold = <int>floor(min_fill)
    cdef int label, next_label, v, count

    # Positives per row, and the columns they span.
    row_positives_arr = np.zeros(rows, np.int32)
    cdef int[::1] row_positives = row_positives_arr
    cdef Py_ssize_t first_col = cols, last_col = -1, n_positive = 0
    cdef const unsigned char* line
    for r in range(rows):
        line = &image[r, 0]
        count = 0
        for c in range(cols):
            count += line[c] != 0
        row_positives[r] = count
        n_positive += count
        if count:
            c = 0
            while line[c] == 0:
                c += 1
            if c < first_col:
                first_col = c
            c = cols - 1
            while line[c] == 0:
                c -= 1
            if c > last_col:
                last_col = c

    if n_positive == 0:
        return _nothing(rows, cols)

    counts_arr = np.zeros(cols, np.int32)
    strip_arr = np.empty(cols + 1, np.int32)
    fill_arr = np.empty(cols, np.int32)
    cdef int[::1] counts = counts_arr, strip = strip_arr, fill = fill_arr

    # 1. Cores. Only the positives' columns matter: nothing outside them adds to a fill.
    cdef Py_ssize_t c0 = first_col, width = last_col - first_col + 1
    core_arr = np.empty((rows, cols), np.uint8)  # rows read later are the ones written here
    cdef unsigned char[:, ::1] core = core_arr
    row_cores_arr = np.zeros(rows, np.int32)
    cdef int[::1] row_cores = row_cores_arr
    cdef Py_ssize_t first_core = cols, last_core = -1, n_core = 0
    cdef unsigned char* core_line
    for r in range(min(pad, rows)):
        if row_positives[r]:
            add_row(&counts[0], &image[r, c0], width)
    for r in range(rows):
        add = r + pad
        drop = r - pad - 1
        if add < rows and row_positives[add]:
            add_row(&counts[0], &image[add, c0], width)
        if drop >= 0 and row_positives[drop]:
            subtract_row(&counts[0], &image[drop, c0], width)
        if not row_positives[r]:
            continue
        window_sums(&counts[0], &strip[0], &fill[0], width, pad)
        line = &image[r, c0]
        core_line = &core[r, c0]
        count = 0
        for c in range(width):
            v = (line[c] != 0) & (fill[c] > threshold)
            core_line[c] = v
            count += v
        row_cores[r] = count
        n_core += count
        if count:
            c = 0
            while core_line[c] == 0:
                c += 1
            if c0 + c < first_core:
                first_core = c0 + c
            c = width - 1
            while core_line[c] == 0:
                c -= 1
            if c0 + c > last_core:
                last_core = c0 + c
    if n_core == 0:
        return _nothing(rows, cols)

    # 2. High-density blocks, over the columns the cores' blocks reach. The outputs start as
    #    zeroed memory and only the pixels that can be non-zero are written: fresh pages that are
    #    never touched cost nothing, and sonar grids are mostly empty.
    c0 = first_core - pad if first_core > pad else 0
    cdef Py_ssize_t c1 = last_core + pad + 1 if last_core + pad + 1 < cols else cols
    width = c1 - c0
    cdef Py_ssize_t core_offset = first_core - c0, core_width = last_core - first_core + 1
    hd_arr = np.zeros((rows, cols), np.uint8)
    cdef unsigned char[:, ::1] hd = hd_arr
    cdef Py_ssize_t first_row = rows, last_row = -1, in_window = 0
    counts_arr[:] = 0
    for r in range(min(pad, rows)):
        if row_cores[r]:
            add_row(&counts[core_offset], &core[r, first_core], core_width)
            in_window += 1
    for r in range(rows):
        add = r + pad
        drop = r - pad - 1
        if add < rows and row_cores[add]:
            add_row(&counts[core_offset], &core[add, first_core], core_width)
            in_window += 1
        if drop >= 0 and row_cores[drop]:
            subtract_row(&counts[core_offset], &core[drop, first_core], core_width)
            in_window -= 1
        if in_window == 0:
            continue
        if r < first_row:
            first_row = r
        last_row = r
        window_any(&counts[0], &strip[0], &hd[r, c0], width, pad)

    # 3. Cluster regions, 8-connected, within the rows and columns that hold blocks.
    cdef Py_ssize_t r0 = first_row, height = last_row - first_row + 1
    num_labels, labels_arr = cv2.connectedComponents(hd_arr[r0:r0 + height, c0:c1],
                                                     connectivity=8, ltype=cv2.CV_32S)
    cdef int[:, ::1] labels = labels_arr

    # 4. Raster-order labels: find each label's first pixel (stopping once all are found), copy
    #    the labels over when they already are in raster order (as a single region is), else
    #    renumber them; then pick out the cluster pixels on the rows that hold positives.
    remap_arr = np.zeros(num_labels, np.int32)
    cdef int[::1] remap = remap_arr
    cdef int* remap_p = &remap[0]
    cdef int* label_line
    cdef int run_label = 0
    cdef bint in_order = True
    next_label = 1
    for i in range(height):
        if next_label == num_labels:
            break
        label_line = &labels[i, 0]
        for c in range(width):
            label = label_line[c]
            if label != run_label:
                run_label = label
                if label != 0 and remap_p[label] == 0:
                    remap_p[label] = next_label
                    in_order = in_order and label == next_label
                    next_label += 1

    regions_arr = np.zeros((rows, cols), np.int32)
    clusters_arr = np.zeros((rows, cols), np.int32)
    cdef int[:, ::1] regions = regions_arr, clusters = clusters_arr
    cdef int* region_line
    cdef int* cluster_line
    for i in range(height):
        region_line = &regions[r0 + i, c0]
        label_line = &labels[i, 0]
        if in_order:
            memcpy(region_line, label_line, width * sizeof(int))
        else:
            for c in range(width):
                region_line[c] = remap_p[label_line[c]]

    pixel_r_arr = np.empty(n_positive, np.int32)
    pixel_c_arr = np.empty(n_positive, np.int32)
    cdef int[::1] pixel_r = pixel_r_arr, pixel_c = pixel_c_arr
    cdef Py_ssize_t k = 0
    for i in range(height):
        r = r0 + i
        if not row_positives[r]:
            continue
        line = &image[r, c0]
        region_line = &regions[r, c0]
        cluster_line = &clusters[r, c0]
        for c in range(width):
            if line[c] != 0 and region_line[c] != 0:
                cluster_line[c] = region_line[c]
                pixel_r[k] = <int>r
                pixel_c[k] = <int>(c0 + c)
                k += 1

    # 5. Centres (Eq. 3.3-3.4) and radii (Eq. 3.5) over the cluster pixels only.
    cdef Py_ssize_t num_clusters = next_label - 1
    sums_arr = np.zeros((num_clusters + 1, 3), np.int64)
    cdef long long[:, ::1] sums = sums_arr
    for i in range(k):
        label = clusters[pixel_r[i], pixel_c[i]]
        sums[label, 0] += 1
        sums[label, 1] += pixel_r[i]
        sums[label, 2] += pixel_c[i]
    centers_arr = np.empty((num_clusters, 2), np.float64)
    cdef double[:, ::1] centers = centers_arr
    for i in range(num_clusters):
        centers[i, 0] = <double>sums[i + 1, 1] / <double>sums[i + 1, 0]
        centers[i, 1] = <double>sums[i + 1, 2] / <double>sums[i + 1, 0]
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
    return hd_arr, regions_arr, clusters_arr, centers_arr, radii_arr
