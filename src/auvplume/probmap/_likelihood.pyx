# cython: boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False, language_level=3
"""The plume's likelihood, compiled: the forward model (``plume.plume_shape``) at the observations,
the background and strength profiled, for each candidate source of a search or each parameter
row of a fit.

Profiling: the strength ``a >= 0`` is first fitted by ordinary least squares with the background
``b``; with a patchy plume (noise variance ``sigma^2 + (patchiness * a * f)^2``, ``fit.NoiseModel``)
the variances that strength implies weight a second fit of ``(b, a)``. The log likelihood ratio
against a flat field of noise ``sigma`` follows from the weighted sums.

Why compiled: the posterior and the first search score thousands of candidates against hundreds
of observations in five or more directions, and a fit's finite differences ten parameter rows
at each of its steps; numpy made and walked a (rows, observations) array for each step of the
shape and of the profile. Here each plume walks the observations once, without the GIL (so that
``fit.gains``'s threads share the cores), and keeps its footprint, the observations where the
unit shape exceeds exp(-FOOTPRINT_EXPONENT) (4e-18): only those are walked again, the others
weighing as the flat field's. Beyond the footprint the shape counts as 0; the strength's fit
floors the shape's spread at 1e-12, so no ratio moves by more than rounding, and a fit's finite
differences (relative steps of 1.5e-8) are far above the jump. ``tests/probmap/test_likelihood.py``
holds both entry points to a numpy transcription of the same formulas.

Call them through :func:`auvplume.probmap.fit.gains` and :func:`auvplume.probmap.fit.fit_plume`.
"""
from libc.math cimport M_PI, cos, exp, fmax, log1p, sin, sqrt
from libc.stdlib cimport free, malloc

import numpy as np

cdef double FOOTPRINT_EXPONENT = 40.0


cdef struct Profiled:
    double first_strength  # the ordinary least squares strength (the one the variances use)
    double strength
    double background  # relative to the observations' mean
    double log_ratio  # untempered
    Py_ssize_t inside  # observations in the footprint


cdef Profiled profile_plume(const double[:, ::1] xy, const double[::1] centred, double total, double squares,
                            double sx, double sy, double sin_t, double cos_t, double width, double upstream_m,
                            double decay_m, double spread_per_m, double s2, double patchiness,
                            double* f, Py_ssize_t* footprint) noexcept nogil:
    """The plume from (sx, sy) towards the direction of (sin_t, cos_t): its unit shape on the
    footprint into f / footprint, the profiled strength and background, the log likelihood ratio.
    ``total``, ``squares``: the sum of the centred values and of their squares."""
    cdef Py_ssize_t n = xy.shape[0], j, k, inside = 0
    cdef double inverse_decay = 1.0 / decay_m, inverse_upstream = 1.0 / upstream_m
    cdef double dx, dy, along, across, inverse, scaled, exponent, value, y, excess, w
    cdef double fsum = 0.0, sfy = 0.0, sff = 0.0, a, sw, swf, swff, swy, swfy, swyy, log_det, det, b, chi2
    cdef Profiled out
    for j in range(n):
        dx, dy = xy[j, 0] - sx, xy[j, 1] - sy
        along = dx * sin_t + dy * cos_t
        across = dx * cos_t - dy * sin_t
        inverse = 1.0 / (width + spread_per_m * fmax(along, 0.0))
        scaled = across * inverse
        exponent = -0.5 * scaled * scaled
        if exponent < -FOOTPRINT_EXPONENT:
            continue
        exponent -= (sqrt(along * along + width * width) - width) * (
            inverse_decay if along >= 0 else inverse_upstream)
        if exponent < -FOOTPRINT_EXPONENT:
            continue
        value = width * inverse * exp(exponent)
        f[inside] = value
        footprint[inside] = j
        inside += 1
        fsum += value
        sfy += value * centred[j]
        sff += value * value
    sff -= fsum * fsum / n
    a = sfy / (sff if sff > 1e-12 else 1e-12) if sfy > 0 else 0.0
    out.first_strength, out.inside = a, inside
    if patchiness == 0:
        out.strength, out.background, out.log_ratio = a, -a * fsum / n, 0.5 * a * sfy / s2
        return out
    # the weighted sums times s2; beyond the footprint every weight is the flat field's
    sw, swy, swyy = <double> (n - inside), total, squares
    swf = swff = swfy = log_det = 0.0
    for k in range(inside):
        y = centred[footprint[k]]
        value = f[k]
        excess = patchiness * a * value
        excess = excess * excess / s2
        w = 1.0 / (1.0 + excess)
        sw += w
        swf += w * value
        swff += w * value * value
        swy += (w - 1.0) * y
        swfy += w * value * y
        swyy += (w - 1.0) * y * y
        log_det += log1p(excess)
    det = sw * swff - swf * swf
    if det < 1e-300:
        det = 1e-300
    a = (sw * swfy - swf * swy) / det
    if a < 0:
        a = 0.0
    b = (swy - a * swf) / sw
    chi2 = (swyy - 2 * b * swy - 2 * a * swfy + b * b * sw + 2 * a * b * swf + a * a * swff) / s2
    out.strength, out.background, out.log_ratio = a, b, 0.5 * (squares / s2 - chi2 - log_det)
    return out


cdef class _Buffers:
    """A plume's footprint: its shape's values and their observations."""
    cdef double* f
    cdef Py_ssize_t* footprint

    def __cinit__(self, Py_ssize_t n):
        self.f = <double*> malloc(max(n, 1) * sizeof(double))
        self.footprint = <Py_ssize_t*> malloc(max(n, 1) * sizeof(Py_ssize_t))
        if self.f == NULL or self.footprint == NULL:
            raise MemoryError()

    def __dealloc__(self):
        free(self.f)
        free(self.footprint)


def plume_gains(const double[:, ::1] candidates, const double[:, ::1] xy, const double[::1] centred,
                const double[::1] towards_deg, double width, double upstream_m, double decay_m,
                double spread_per_m, double sigma, double patchiness, double inflation,
                double[:, ::1] out, Py_ssize_t start, Py_ssize_t stop):
    """Fill ``out[direction, start:stop]`` with the log likelihood ratio over a flat field (tempered
    by ``inflation``) of a plume from candidates ``start:stop``, one shape and noise for all.
    ``centred``: the observations' values less their mean."""
    cdef Py_ssize_t i, c, j, n = xy.shape[0]
    cdef double total = 0.0, squares = 0.0, rad, sin_t, cos_t
    cdef _Buffers buffers = _Buffers(n)
    for j in range(n):
        total += centred[j]
        squares += centred[j] * centred[j]
    with nogil:
        for i in range(towards_deg.shape[0]):
            rad = towards_deg[i] * M_PI / 180.0
            sin_t, cos_t = sin(rad), cos(rad)
            for c in range(start, stop):
                out[i, c] = profile_plume(xy, centred, total, squares, candidates[c, 0], candidates[c, 1],
                                          sin_t, cos_t, width, upstream_m, decay_m, spread_per_m,
                                          sigma * sigma, patchiness, buffers.f, buffers.footprint).log_ratio / inflation


def plume_rows(const double[:, ::1] xy, const double[::1] values, const double[:, ::1] rows):
    """Per row of a fit's parameters (x, y, current in radians, log width, log upstream, log decay,
    spread, log sigma, patchiness): the residuals (model - observation) and the variances of the
    observations (rows, observations), the strength and the background (rows,)."""
    cdef Py_ssize_t n = xy.shape[0], r, j, k
    cdef double mean = 0.0, total = 0.0, squares = 0.0, s2, level, a0
    cdef Profiled fitted
    cdef _Buffers buffers = _Buffers(n)
    residual_array = np.empty((rows.shape[0], n))
    variance_array = np.empty((rows.shape[0], n))
    strength_array = np.empty(rows.shape[0])
    background_array = np.empty(rows.shape[0])
    cdef double[:, ::1] residual = residual_array, variance = variance_array
    cdef double[::1] strength = strength_array, background = background_array
    centred_array = np.empty(n)
    cdef double[::1] centred = centred_array
    for j in range(n):
        mean += values[j]
    mean /= max(n, 1)
    for j in range(n):
        centred[j] = values[j] - mean
        total += centred[j]
        squares += centred[j] * centred[j]
    with nogil:
        for r in range(rows.shape[0]):
            s2 = exp(2.0 * rows[r, 7])
            fitted = profile_plume(xy, centred, total, squares, rows[r, 0], rows[r, 1], sin(rows[r, 2]),
                                   cos(rows[r, 2]), exp(rows[r, 3]), exp(rows[r, 4]), exp(rows[r, 5]), rows[r, 6],
                                   s2, rows[r, 8], buffers.f, buffers.footprint)
            level = mean + fitted.background
            for j in range(n):
                residual[r, j] = level - values[j]
                variance[r, j] = s2
            a0 = rows[r, 8] * fitted.first_strength
            for k in range(fitted.inside):
                j = buffers.footprint[k]
                residual[r, j] += fitted.strength * buffers.f[k]
                if rows[r, 8] != 0:
                    variance[r, j] += (a0 * buffers.f[k]) ** 2
            strength[r], background[r] = fitted.strength, level
    return residual_array, variance_array, strength_array, background_array
