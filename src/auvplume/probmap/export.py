"""Writing a probability map as a picture (OpenCV PNG) and as a table (CSV), for after the dive."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import cv2
import numpy as np

from auvplume.probmap.model import MapResult

CSV_COLUMNS = (
    "x_m", "y_m", "row", "col", "count", "mean_pah", "mean_cdom", "evidence", "log_odds", "probability",
)
HEADER_PX = 28


def save_csv(result: MapResult, path: str | Path) -> Path:
    """One row per cell (centre coordinates, local frame); empty fields where no reading."""
    path = Path(path)
    rows, cols = result.shape
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(CSV_COLUMNS)
        for row in range(rows):
            for col in range(cols):
                x, y = result.cell_centre(row, col)
                writer.writerow([
                    _number(x), _number(y), row, col, int(result.counts[row, col]),
                    _number(result.mean_pah[row, col]), _number(result.mean_cdom[row, col]),
                    _number(result.evidence[row, col]), _number(result.log_odds[row, col]),
                    _number(result.probability[row, col]),
                ])
    return path


def _number(value: float) -> str:
    return "" if not math.isfinite(value) else f"{value:.6g}"


def render(result: MapResult, marks: list[tuple[float, float]] = (), min_width_px: int = 400) -> np.ndarray:
    """BGR picture: probability in viridis (north up), a dot on every cell with readings,
    a white ring at each mark (the sample waypoint), and a one-line legend."""
    rows, cols = result.shape
    scale = max(1, min(24, math.ceil(min_width_px / cols)))
    levels = np.clip(np.round(result.probability[::-1] * 255), 0, 255).astype(np.uint8)
    picture = cv2.applyColorMap(levels, cv2.COLORMAP_VIRIDIS)
    picture = cv2.resize(picture, (cols * scale, rows * scale), interpolation=cv2.INTER_NEAREST)
    for row, col in zip(*np.nonzero(result.counts[::-1])):
        centre = (int(col * scale + scale // 2), int(row * scale + scale // 2))
        cv2.circle(picture, centre, max(1, scale // 8), (160, 160, 160), -1)
    for x, y in marks:
        px = int(round((x - result.x0) / result.cell_size_m * scale))
        py = int(round(rows * scale - (y - result.y0) / result.cell_size_m * scale))
        cv2.circle(picture, (px, py), max(4, scale), (255, 255, 255), 2)
    header = np.zeros((HEADER_PX, picture.shape[1], 3), dtype=np.uint8)
    bg = result.background
    legend = (
        f"P(oil) 0-1  cell {result.cell_size_m:g} m  background {bg.level:.3g}+-{bg.noise:.3g} QSU"
        f"  max P {float(result.probability.max()):.3f}"
    )
    cv2.putText(header, legend, (4, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([header, picture])


def save_png(result: MapResult, path: str | Path, marks: list[tuple[float, float]] = ()) -> Path:
    path = Path(path)
    if not cv2.imwrite(str(path), render(result, marks)):
        raise OSError(f"could not write {path}")
    return path
