"""The plume's likelihood in numpy, as the estimate computed it until round 15: the baseline of
``estimate_speed.py`` and the oracle ``tests/probmap/test_likelihood.py`` holds the compiled
kernel (``auvplume.probmap._likelihood``) to.

The same formulas as the kernel, written array-wise: the unit shape of every (row, observation)
(``plume.plume_shape``), then the profile of the background and strength over each row.
``plume_gains`` and ``plume_rows`` take the kernel's arguments, so either can be put in its place
(``use()``).
"""
from __future__ import annotations

import contextlib

import numpy as np

from auvplume.probmap import _likelihood
from auvplume.probmap.fit import unpack
from auvplume.probmap.plume import PlumeShape, plume_shape

MAX_CELLS = 400_000  # candidates x observations per vectorised block


def profile(f: np.ndarray, y: np.ndarray, sigma, patchiness, inflation: float = 1.0):
    """Per row of ``f`` (rows, observations: a plume's unit shape) the background, the strength
    ``a >= 0``, the observations' variances and the log likelihood ratio against a flat field of
    noise ``sigma``: ``a`` first by ordinary least squares, then, with patchiness, a second fit of
    ``(b, a)`` weighted by the variances it implies. ``sigma``, ``patchiness``: numbers, or one per row."""
    y = np.asarray(y, dtype=float)
    mean = float(y.mean())
    yc = (y - mean).astype(f.dtype)
    n = f.shape[1]
    per_row = np.ndim(sigma) > 0
    s2 = np.asarray(sigma, dtype=float) ** 2 if per_row else sigma**2

    def column(v):
        return np.asarray(v, dtype=float)[:, None] if per_row else v

    fsum = f.sum(axis=1, dtype=float)
    sfy = (f @ yc).astype(float)
    sff = np.einsum("ij,ij->i", f, f).astype(float) - fsum**2 / n
    a = np.where(sfy > 0, sfy / np.maximum(sff, 1e-12), 0.0)
    if not np.any(patchiness):
        return mean - a * fsum / n, a, s2, 0.5 * a * sfy / s2 / inflation
    variance = column(s2) + (column(patchiness) * a[:, None].astype(f.dtype) * f) ** 2
    w = 1.0 / variance
    wf = w * f
    sw, swf = w.sum(axis=1, dtype=float), wf.sum(axis=1, dtype=float)
    swff = np.einsum("ij,ij->i", wf, f).astype(float)
    swy, swfy = (w @ yc).astype(float), (wf @ yc).astype(float)
    swyy = (w @ (yc * yc)).astype(float)
    det = np.maximum(sw * swff - swf**2, 1e-300)
    a = np.maximum((sw * swfy - swf * swy) / det, 0.0)
    b = (swy - a * swf) / sw
    chi2 = swyy - 2 * b * swy - 2 * a * swfy + b * b * sw + 2 * a * b * swf + a * a * swff
    log_det = np.log(variance * (1.0 / column(s2))).sum(axis=1, dtype=float)
    flat = float(np.dot(yc, yc)) / s2
    return mean + b, a, variance, 0.5 * (flat - chi2 - log_det) / inflation


def plume_gains(candidates, xy, centred, towards_deg, width, upstream_m, decay_m, spread_per_m, sigma,
                patchiness, inflation, out, start, stop):
    """The kernel's ``plume_gains``: float32 offsets in blocks of MAX_CELLS, as round 13 had them."""
    shape = PlumeShape(width, upstream_m, decay_m, spread_per_m)
    xy32, values = np.asarray(xy, dtype=np.float32), np.asarray(centred, dtype=float)
    block = max(1, MAX_CELLS // max(len(values), 1))
    for first in range(start, stop, block):
        cand = np.asarray(candidates[first:min(first + block, stop)], dtype=np.float32)
        dx = xy32[None, :, 0] - cand[:, None, 0]
        dy = xy32[None, :, 1] - cand[:, None, 1]
        for i, towards in enumerate(np.asarray(towards_deg)):
            out[i, first:first + len(cand)] = profile(plume_shape(dx, dy, float(towards), shape), values, sigma,
                                                      patchiness, inflation)[3]


def plume_rows(xy, values, rows):
    """The kernel's ``plume_rows``: residuals, variances (rows, observations), strengths, backgrounds."""
    xy, values, rows = np.asarray(xy), np.asarray(values), np.asarray(rows)
    sx, sy, towards, shape = unpack(rows)
    f = plume_shape(xy[:, 0] - sx, xy[:, 1] - sy, towards, shape)
    b, a, variance, _ = profile(f, values, np.exp(rows[:, 7]), rows[:, 8])
    variance = np.broadcast_to(np.reshape(variance, (len(rows), -1)), f.shape)
    return b[:, None] + a[:, None] * f - values, np.array(variance), a, b


@contextlib.contextmanager
def use():
    """The estimate on this module's likelihood instead of the kernel's, within the block."""
    compiled = _likelihood.plume_gains, _likelihood.plume_rows
    _likelihood.plume_gains, _likelihood.plume_rows = plume_gains, plume_rows
    try:
        yield
    finally:
        _likelihood.plume_gains, _likelihood.plume_rows = compiled

