"""What pPlumeDetector leaves on disk: per-sweep images and text, the detections CSV, the track picture.

The layout follows the thesis' app (Appendix A) so that existing notes and scripts still find
things: ``<log_dir>/plume_detector_data_YYYYMMDD_HHMMSS/`` with ``orig_images/`` (the arrays as
the algorithm saw them, values 0/1 or labels) and ``viewable_images/`` (the same scaled to
0-255, plus ``Scan_N_Data.txt``). The directory is created on the first write, so a run that
never detects or saves anything leaves no empty folders behind.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import cv2 as cv
import numpy as np


@dataclass(frozen=True)
class Detection:
    """One cluster as reported, with where the vehicle was when the beam through its centre came."""

    scan: int
    time: float            # MOOS time at which the sweep was published
    x_m: float
    y_m: float
    radius_m: float
    lat: float | None
    lon: float | None
    auv_x_m: float
    auv_y_m: float
    auv_heading_deg: float


CSV_COLUMNS = ["scan", "moos_time", "x_m", "y_m", "radius_m", "lat", "lon",
               "auv_x_m", "auv_y_m", "auv_heading_deg"]


def as_image(array: np.ndarray, scale: int = 1) -> np.ndarray:
    """An array PNG can hold: 0/1 masks times ``scale``, labels in 8 bits when they fit, else 16."""
    values = np.asarray(array)
    if scale != 1:
        return (values != 0).astype(np.uint8) * np.uint8(scale)
    if values.size and values.max() > 255:
        return np.clip(values, 0, 65535).astype(np.uint16)
    return values.astype(np.uint8)


def draw_cluster_circles(intensity_grid: np.ndarray, clusters) -> np.ndarray:
    """Fig. 4.6(h): the Cartesian image in grey with each cluster drawn as a circle."""
    image = cv.cvtColor(as_image(intensity_grid), cv.COLOR_GRAY2BGR)
    for cluster in clusters:
        center = (int(round(cluster.col)), int(round(cluster.row)))
        radius = max(1, int(round(cluster.radius_px)))
        cv.circle(image, center, radius, (0, 165, 255), 1, cv.LINE_AA)
        cv.drawMarker(image, center, (0, 0, 255), cv.MARKER_CROSS, 5, 1)
    return image


class ProductWriter:
    """Writes a run's products under one timestamped directory in ``log_dir``."""

    def __init__(self, log_dir: Path | str, save_images: bool = True, now: datetime | None = None):
        stamp = (now or datetime.now()).strftime("%Y%m%d_%H%M%S")
        self.save_images = save_images
        self.root = Path(log_dir) / f"plume_detector_data_{stamp}"
        self.orig_dir = self.root / "orig_images"
        self.viewable_dir = self.root / "viewable_images"
        self.csv_path = self.root / "cluster_centers.csv"
        self.track_path = self.root / "track_detections.png"

    def _write_png(self, path: Path, image: np.ndarray) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        if not cv.imwrite(str(path), image):
            raise OSError(f"could not write {path}")

    def save_sweep(self, scan: int, sweep, result) -> None:
        """The thesis' two image sets for one sweep, plus a picture of the clusters."""
        if not self.save_images:
            return
        clustering = result.cluster_result
        prefix = f"Scan_{scan}"
        originals = {
            "Im1_Segmented_Unwarped": as_image(sweep.segmented),
            "Im2_Segmented_Warped": as_image(result.grid),
            "Img3_ClusteredCores": as_image(clustering.high_density_blocks),
            "Img4_LabelledRegions": as_image(clustering.cluster_regions),
            "Img5_Clustered": as_image(clustering.clusters),
        }
        viewable = {
            "Img1_Input": as_image(result.intensity_grid),
            "Img2_Segmented": as_image(result.grid, 255),
            "Img3_ClusteredCores": as_image(clustering.high_density_blocks, 255),
            "Img4_ClusterRegions": as_image(clustering.cluster_regions, 255),
            "Img5_Clustered": as_image(clustering.clusters, 255),
            "Img6_ClusterCircles": draw_cluster_circles(result.intensity_grid, result.clusters),
        }
        for name, image in originals.items():
            self._write_png(self.orig_dir / f"{prefix}_{name}.png", image)
        for name, image in viewable.items():
            self._write_png(self.viewable_dir / f"{prefix}_{name}.png", image)

    def save_text(self, scan: int, result, total_secs: float | None = None,
                  when: datetime | None = None) -> Path | None:
        """Scan_N_Data.txt: the sweep summary, then one line per cluster, largest first.

        ``total_secs`` is the whole time spent on the sweep, images included (the detector's
        own time when not given)."""
        if not self.save_images:
            return None
        self.viewable_dir.mkdir(parents=True, exist_ok=True)
        path = self.viewable_dir / f"Scan_{scan}_Data.txt"
        lines = [
            f"Timestamp: {(when or datetime.now()).strftime('%Y-%m-%d %H:%M:%S')}",
            f"Num Clusters: {len(result.clusters)}",
            f"Clustering block width: {result.block_width_px} pixels",
            f"Total processing time: {result.total_secs if total_secs is None else total_secs} secs",
            f"Clustering time: {result.clustering_secs} secs",
            "",
        ]
        for cluster in result.clusters:
            lines.append(
                f"center_row_pixels={cluster.row:.2f}, center_col_pixels={cluster.col:.2f}, "
                f"radius_pixels={cluster.radius_px:.2f}, center_local_x_m={cluster.x_m:.3f}, "
                f"center_local_y_m={cluster.y_m:.3f}, radius_m={cluster.radius_m:.3f}, "
                f"center_lat={_optional(cluster.lat, 8)}, center_long={_optional(cluster.lon, 8)}"
            )
        path.write_text("\n".join(lines) + "\n")
        return path

    def write_csv(self, detections: list[Detection]) -> Path:
        """All cluster centres since start-up (rewritten whole, so the file is always complete)."""
        self.root.mkdir(parents=True, exist_ok=True)
        temporary = self.csv_path.with_suffix(".csv.tmp")
        with temporary.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(CSV_COLUMNS)
            for d in detections:
                writer.writerow([d.scan, f"{d.time:.3f}", f"{d.x_m:.3f}", f"{d.y_m:.3f}",
                                 f"{d.radius_m:.3f}", _optional(d.lat, 8), _optional(d.lon, 8),
                                 f"{d.auv_x_m:.3f}", f"{d.auv_y_m:.3f}", f"{d.auv_heading_deg:.2f}"])
        temporary.replace(self.csv_path)
        return self.csv_path

    def write_track_picture(self, track_xy: np.ndarray, detections: list[Detection]) -> Path | None:
        """The Fig. 4.7-style picture; None when there is neither a track nor a detection."""
        image = draw_track_picture(track_xy, detections)
        if image is None:
            return None
        self._write_png(self.track_path, image)
        return self.track_path


def _optional(value: float | None, decimals: int) -> str:
    return "" if value is None else f"{value:.{decimals}f}"


def nice_step(span: float, target_lines: int = 8) -> float:
    """A 1/2/5 x 10^k grid spacing giving about ``target_lines`` lines over ``span``."""
    raw = max(span, 1e-9) / target_lines
    power = 10.0 ** math.floor(math.log10(raw))
    for factor in (1.0, 2.0, 5.0, 10.0):
        if raw <= factor * power:
            return factor * power
    return 10.0 * power


TRACK_COLOUR = (160, 80, 20)        # BGR
DETECTION_COLOUR = (0, 140, 255)
CENTRE_COLOUR = (0, 0, 220)
AUV_COLOUR = (40, 40, 40)


def draw_track_picture(track_xy, detections: list[Detection], width_px: int = 1000):
    """AUV track line, cluster detections (circles of their radius) and the AUV at each detection.

    Local frame, metres, east to the right and north up, equal scale on both axes.
    """
    track = np.asarray(track_xy, dtype=np.float64).reshape(-1, 2)
    if not len(track) and not detections:
        return None
    xs = [track[:, 0]] + [np.array([d.x_m - d.radius_m, d.x_m + d.radius_m, d.auv_x_m]) for d in detections]
    ys = [track[:, 1]] + [np.array([d.y_m - d.radius_m, d.y_m + d.radius_m, d.auv_y_m]) for d in detections]
    x_all, y_all = np.concatenate(xs), np.concatenate(ys)
    span = max(x_all.max() - x_all.min(), y_all.max() - y_all.min(), 10.0) * 1.1
    cx, cy = (x_all.max() + x_all.min()) / 2, (y_all.max() + y_all.min()) / 2
    x0, y0 = cx - span / 2, cy - span / 2

    margin_left, margin_bottom, margin_top, margin_right = 90, 70, 100, 30
    plot = width_px - margin_left - margin_right
    height_px = plot + margin_top + margin_bottom
    scale = plot / span
    image = np.full((height_px, width_px, 3), 255, np.uint8)

    def pixel(x: float, y: float) -> tuple[int, int]:
        return (int(round(margin_left + (x - x0) * scale)),
                int(round(margin_top + plot - (y - y0) * scale)))

    font = cv.FONT_HERSHEY_SIMPLEX
    step = nice_step(span)
    for value in np.arange(math.ceil(x0 / step) * step, x0 + span + 1e-9, step):
        px = pixel(value, y0)[0]
        cv.line(image, (px, margin_top), (px, margin_top + plot), (225, 225, 225), 1)
        cv.putText(image, f"{value:g}", (px - 18, margin_top + plot + 22), font, 0.45, (0, 0, 0), 1, cv.LINE_AA)
    for value in np.arange(math.ceil(y0 / step) * step, y0 + span + 1e-9, step):
        py = pixel(x0, value)[1]
        cv.line(image, (margin_left, py), (margin_left + plot, py), (225, 225, 225), 1)
        cv.putText(image, f"{value:g}", (8, py + 5), font, 0.45, (0, 0, 0), 1, cv.LINE_AA)
    cv.rectangle(image, (margin_left, margin_top), (margin_left + plot, margin_top + plot), (0, 0, 0), 1)
    cv.putText(image, "x (m, east)", (margin_left + plot // 2 - 50, height_px - 18), font, 0.55, (0, 0, 0), 1, cv.LINE_AA)
    cv.putText(image, "y (m, north)", (8, margin_top - 14), font, 0.55, (0, 0, 0), 1, cv.LINE_AA)
    title = f"AUV track and plume detections ({len(detections)} clusters)"
    cv.putText(image, title, (margin_left, 30), font, 0.7, (0, 0, 0), 2, cv.LINE_AA)

    overlay = image.copy()
    for d in detections:
        cv.circle(overlay, pixel(d.x_m, d.y_m), max(2, int(round(d.radius_m * scale))), DETECTION_COLOUR, -1, cv.LINE_AA)
    cv.addWeighted(overlay, 0.35, image, 0.65, 0, dst=image)
    if len(track) > 1:
        points = np.array([pixel(x, y) for x, y in track], np.int32).reshape(-1, 1, 2)
        cv.polylines(image, [points], False, TRACK_COLOUR, 2, cv.LINE_AA)
    if len(track):
        cv.circle(image, pixel(*track[0]), 6, (0, 160, 0), -1, cv.LINE_AA)
        cv.circle(image, pixel(*track[-1]), 6, (0, 0, 160), 2, cv.LINE_AA)
    for d in detections:
        centre = pixel(d.x_m, d.y_m)
        cv.line(image, pixel(d.auv_x_m, d.auv_y_m), centre, (170, 170, 170), 1, cv.LINE_AA)
        cv.circle(image, centre, max(2, int(round(d.radius_m * scale))), DETECTION_COLOUR, 1, cv.LINE_AA)
        cv.drawMarker(image, centre, CENTRE_COLOUR, cv.MARKER_CROSS, 9, 2)
        cv.circle(image, pixel(d.auv_x_m, d.auv_y_m), 3, AUV_COLOUR, -1, cv.LINE_AA)

    legend = [("AUV track", TRACK_COLOUR), ("cluster (radius)", DETECTION_COLOUR),
              ("cluster centre", CENTRE_COLOUR), ("AUV at detection", AUV_COLOUR)]
    x = margin_left
    for text, colour in legend:  # one row between the title and the plot, clear of the data
        cv.line(image, (x, 56), (x + 24, 56), colour, 3, cv.LINE_AA)
        cv.putText(image, text, (x + 32, 61), font, 0.45, (0, 0, 0), 1, cv.LINE_AA)
        x += 40 + cv.getTextSize(text, font, 0.45, 1)[0][0] + 24
    return image
