"""Writing the source map as a picture (OpenCV PNG) and as a table (CSV), for after the dive."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import cv2
import numpy as np

from auvplume.probmap.source import SonarTarget, SourceEstimate

# "probability" is the relative likelihood of a source in the cell (what the PNG and auvplume view draw)
CSV_COLUMNS = ("x_m", "y_m", "row", "col", "observations", "log_likelihood", "probability", "posterior")
HEADER_PX = 28


def save_csv(estimate: SourceEstimate, path: str | Path) -> Path:
    """One row per map cell (centre coordinates, local frame); empty fields where not computed.
    Written beside and then renamed, so that a reader never sees half a table."""
    path = Path(path)
    partial = path.with_name(path.name + ".part")
    m = estimate.map
    rows, cols = m.shape
    with partial.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(CSV_COLUMNS)
        for row in range(rows):
            for col in range(cols):
                x, y = m.centre(row, col)
                writer.writerow([
                    _number(x), _number(y), row, col, int(m.observations[row, col]),
                    _number(m.log_likelihood[row, col]), _number(m.relative_likelihood[row, col]),
                    _number(m.posterior[row, col]),
                ])
    partial.replace(path)
    return path


def _number(value: float) -> str:
    return "" if not math.isfinite(value) else f"{value:.6g}"


def render(estimate: SourceEstimate, targets: list[SonarTarget] = (), min_width_px: int = 400) -> np.ndarray:
    """BGR picture, north up: the relative likelihood of a source in each cell in viridis, a grey dot on every cell with
    observations, red crosses at the sonar targets, and the estimate (white dot) with its
    uncertainty circle (white ring, ``confidence`` of the posterior) when it is worth a sample."""
    m = estimate.map
    rows, cols = m.shape
    scale = max(1, min(24, math.ceil(min_width_px / cols)))
    levels = np.clip(np.round(m.relative_likelihood[::-1] * 255), 0, 255).astype(np.uint8)
    picture = cv2.applyColorMap(levels, cv2.COLORMAP_VIRIDIS)
    picture = cv2.resize(picture, (cols * scale, rows * scale), interpolation=cv2.INTER_NEAREST)

    def pixel(x: float, y: float) -> tuple[int, int]:
        return (int(round((x - m.x0) / m.step_m * scale + scale / 2)),
                int(round(rows * scale - (y - m.y0) / m.step_m * scale - scale / 2)))

    for row, col in zip(*np.nonzero(m.observations)):
        cv2.circle(picture, pixel(*m.centre(row, col)), max(1, scale // 8), (160, 160, 160), -1)
    for target in targets:
        cv2.drawMarker(picture, pixel(target.x, target.y), (0, 0, 255), cv2.MARKER_CROSS, max(8, 2 * scale), 2)
    if estimate.detected:
        centre = pixel(estimate.x, estimate.y)
        cv2.circle(picture, centre, max(3, int(round(estimate.radius_m / m.step_m * scale))), (255, 255, 255), 2)
        cv2.circle(picture, centre, 2, (255, 255, 255), -1)
    header = np.zeros((HEADER_PX, picture.shape[1], 3), dtype=np.uint8)
    legend = (f"source likelihood 0-1  cell {m.step_m:g} m  P {estimate.probability:.3f}  "
              + (f"estimate {estimate.x:.1f},{estimate.y:.1f} +-{estimate.radius_m:.1f} m"
                 if estimate.detected else "no sample"))
    cv2.putText(header, legend, (4, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([header, picture])


def save_png(estimate: SourceEstimate, path: str | Path, targets: list[SonarTarget] = ()) -> Path:
    path = Path(path)
    if not cv2.imwrite(str(path), render(estimate, targets)):
        raise OSError(f"could not write {path}")
    return path
