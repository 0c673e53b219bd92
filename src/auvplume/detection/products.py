"""What a detector run leaves on disk, live (pPlumeDetector) or offline (``auvplume detect``).

One layout for both, after the thesis' app (Appendix A) so that existing notes and scripts still
find things, under one directory (pPlumeDetector: ``<log_dir>/plume_detector_data_YYYYMMDD_HHMMSS/``;
``auvplume detect``: ``--out``):

* ``orig_images/Scan_N_*.png``: the arrays as the algorithm saw them (values 0/1 or labels);
* ``viewable_images/Scan_N_*.png``: the same scaled to 0-255, the input and a picture of the
  clusters, plus ``Scan_N_Data.txt``;
* ``cluster_centers.csv``: every cluster, one row each (:data:`CSV_COLUMNS`);
* ``confirmed_plumes.csv``: the plumes confirmed across sweeps (:data:`CONFIRMED_COLUMNS`);
* ``track_detections.png``: the vehicle's track and the clusters (Fig. 4.7).

The directory is created on the first write, so a run that never detects or saves anything
leaves no empty folders behind.
"""
from __future__ import annotations

import csv
import math
from dataclasses import astuple, dataclass, fields
from datetime import datetime
from pathlib import Path

import cv2 as cv
import numpy as np


@dataclass(frozen=True)
class ClusterRecord:
    """One cluster of one sweep as reported: a row of ``cluster_centers.csv``.

    ``time`` is the time stamp of the sweep's last beam (MOOS time live and from a mission log,
    seconds of the day for a Ping Viewer log); ``auv_*`` is the vehicle when the beam through
    the cluster centre was received; ``rank`` 1 is the largest cluster of its sweep.
    """

    scan: int
    complete: bool
    time: float | None
    rank: int
    x_m: float
    y_m: float
    radius_m: float
    lat: float | None
    lon: float | None
    auv_x_m: float
    auv_y_m: float
    auv_heading_deg: float
    sonar_range_m: float
    device_angle: int
    row: float
    col: float
    radius_px: float
    range_m: float
    block_width_px: int


CSV_COLUMNS = [f.name for f in fields(ClusterRecord)]
CONFIRMED_COLUMNS = ["track_id", "x_m", "y_m", "radius_m", "sightings", "uncertainty_m", "first_scan",
                     "last_scan", "confirmed_scan"]
_DECIMALS = {"time": 3, "x_m": 3, "y_m": 3, "radius_m": 3, "lat": 8, "lon": 8, "auv_x_m": 3, "auv_y_m": 3,
             "auv_heading_deg": 2, "sonar_range_m": 3, "row": 2, "col": 2, "radius_px": 2, "range_m": 3}


def cluster_records(finished, result, time: float | None = math.nan) -> list[ClusterRecord]:
    """The rows of one processed sweep (a :class:`~auvplume.detection.pipeline.FinishedSweep`);
    ``time`` replaces its last beam's stamp (None: unknown)."""
    time = finished.time if time is not None and math.isnan(time) else time
    rows = []
    for rank, c in enumerate(result.clusters, start=1):
        auv = finished.sweep.nav_at(c.device_angle)
        rows.append(ClusterRecord(finished.scan, result.complete, time, rank, c.x_m, c.y_m,
                                  c.radius_m, c.lat, c.lon, auv.x, auv.y, auv.heading, c.sonar_range_m,
                                  c.device_angle, c.row, c.col, c.radius_px, result.range_m,
                                  result.block_width_px))
    return rows


def _csv_row(record: ClusterRecord) -> list[str]:
    out = []
    for name, value in zip(CSV_COLUMNS, astuple(record)):
        if value is None:
            out.append("")
        elif isinstance(value, bool):
            out.append(str(int(value)))
        elif name in _DECIMALS:
            out.append(f"{value:.{_DECIMALS[name]}f}")
        else:
            out.append(str(value))
    return out


def as_image(array: np.ndarray, scale: int = 1) -> np.ndarray:
    """An array PNG can hold: 0/1 masks times ``scale``, labels in 8 bits when they fit, else 16."""
    values = np.asarray(array)
    if scale != 1:
        return (values != 0).astype(np.uint8) * np.uint8(scale)
    if values.size and values.max() > 255:
        return np.clip(values, 0, 65535).astype(np.uint16)
    return values.astype(np.uint8)


def label_colours(count: int) -> np.ndarray:
    """A distinct bright BGR colour per label 1..count (row 0, background, is black)."""
    hues = (np.arange(count + 1) * 0.618034 % 1.0 * 180).astype(np.uint8)
    hsv = np.stack([hues, np.full(count + 1, 220, np.uint8), np.full(count + 1, 255, np.uint8)], axis=1)
    colours = cv.cvtColor(hsv[None], cv.COLOR_HSV2BGR)[0]
    colours[0] = 0
    return colours


def draw_cluster_circles(result) -> np.ndarray:
    """Fig. 4.6(h), in colour: the input dimmed, each cluster's pixels in its colour, and its
    centre, radius and rank (1 = largest) in white."""
    clustering = result.cluster_result
    palette = label_colours(clustering.num_clusters)
    image = (cv.applyColorMap(as_image(result.intensity_grid), cv.COLORMAP_INFERNO) * 0.5).astype(np.uint8)
    mask = clustering.clusters > 0
    image[mask] = palette[clustering.clusters[mask]]
    for rank, found in enumerate(result.clusters, start=1):
        centre = (int(round(found.col)), int(round(found.row)))
        radius = max(2, int(round(found.radius_px)))
        cv.circle(image, centre, radius, (255, 255, 255), 1, cv.LINE_8)
        cv.drawMarker(image, centre, (255, 255, 255), cv.MARKER_CROSS, 6, 1)
        cv.putText(image, str(rank), (centre[0] + radius + 2, centre[1] + 4),
                   cv.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv.LINE_AA)
    return image


def sweep_pictures(sweep, result) -> dict[str, np.ndarray]:
    """Every per-sweep picture, by its path under the products directory with N for the scan."""
    clustering = result.cluster_result
    return {
        "orig_images/Scan_N_Im1_Segmented_Unwarped": as_image(sweep.segmented),
        "orig_images/Scan_N_Im2_Segmented_Warped": as_image(result.grid),
        "orig_images/Scan_N_Img3_ClusteredCores": as_image(clustering.high_density_blocks),
        "orig_images/Scan_N_Img4_LabelledRegions": as_image(clustering.cluster_regions),
        "orig_images/Scan_N_Img5_Clustered": as_image(clustering.clusters),
        "viewable_images/Scan_N_Img1_Input": as_image(result.intensity_grid),
        "viewable_images/Scan_N_Img2_Segmented": as_image(result.grid, 255),
        "viewable_images/Scan_N_Img3_ClusteredCores": as_image(clustering.high_density_blocks, 255),
        "viewable_images/Scan_N_Img4_ClusterRegions": as_image(clustering.cluster_regions, 255),
        "viewable_images/Scan_N_Img5_Clustered": as_image(clustering.clusters, 255),
        "viewable_images/Scan_N_Img6_ClusterCircles": draw_cluster_circles(result),
    }


class Track:
    """The vehicle's track for the track picture: a point every ``spacing_m``, at most ``max_points``."""

    def __init__(self, spacing_m: float = 0.25, max_points: int = 200_000):
        self.spacing_m = spacing_m
        self.max_points = max_points
        self._points: list[tuple[float, float]] = []

    def add(self, x: float, y: float) -> None:
        if self._points and math.hypot(x - self._points[-1][0], y - self._points[-1][1]) < self.spacing_m:
            return
        if len(self._points) < self.max_points:
            self._points.append((float(x), float(y)))

    def points(self) -> np.ndarray:
        return np.array(self._points, float).reshape(-1, 2)


class ProductWriter:
    """Writes a run's products under ``root`` (see the module's layout).

    ``save_images`` False keeps the CSV and the track picture but no per-sweep files.
    """

    def __init__(self, root: Path | str, save_images: bool = True):
        self.save_images = save_images
        self.root = Path(root)
        self.csv_path = self.root / "cluster_centers.csv"
        self.confirmed_path = self.root / "confirmed_plumes.csv"
        self.track_path = self.root / "track_detections.png"

    @classmethod
    def in_log_dir(cls, log_dir: Path | str, save_images: bool = True, now: datetime | None = None) -> ProductWriter:
        """pPlumeDetector's: ``<log_dir>/plume_detector_data_YYYYMMDD_HHMMSS``."""
        stamp = (now or datetime.now()).strftime("%Y%m%d_%H%M%S")
        return cls(Path(log_dir) / f"plume_detector_data_{stamp}", save_images)

    def _write_png(self, path: Path, image: np.ndarray) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        if not cv.imwrite(str(path), image):
            raise OSError(f"could not write {path}")

    def save_sweep(self, finished, result, total_secs: float | None = None, when: datetime | None = None) -> None:
        """The pictures and ``Scan_N_Data.txt`` of one processed sweep (nothing without save_images).

        ``total_secs`` is the whole time spent on the sweep, pictures included (the
        detector's own time when not given)."""
        if not self.save_images:
            return
        for name, image in sweep_pictures(finished.sweep, result).items():
            self._write_png(self.root / f"{name.replace('Scan_N_', f'Scan_{finished.scan}_')}.png", image)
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
        (self.root / "viewable_images" / f"Scan_{finished.scan}_Data.txt").write_text("\n".join(lines) + "\n")

    def write_csv(self, records: list[ClusterRecord]) -> Path:
        """All clusters so far (rewritten whole, so the file is always complete)."""
        self.root.mkdir(parents=True, exist_ok=True)
        temporary = self.csv_path.with_suffix(".csv.tmp")
        with temporary.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(CSV_COLUMNS)
            writer.writerows(_csv_row(r) for r in records)
        temporary.replace(self.csv_path)
        return self.csv_path

    def write_confirmed_csv(self, plumes) -> Path:
        """The confirmed plumes (:class:`~auvplume.detection.tracking.ConfirmedPlume`), rewritten whole."""
        self.root.mkdir(parents=True, exist_ok=True)
        temporary = self.confirmed_path.with_suffix(".csv.tmp")
        with temporary.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(CONFIRMED_COLUMNS)
            writer.writerows([p.track_id, f"{p.x:.3f}", f"{p.y:.3f}", f"{p.radius:.3f}", p.sightings,
                              f"{p.uncertainty_m:.3f}", p.first_scan, p.last_scan, p.confirmed_scan]
                             for p in plumes)
        temporary.replace(self.confirmed_path)
        return self.confirmed_path

    def write_track_picture(self, track_xy: np.ndarray, records: list[ClusterRecord]) -> Path | None:
        """The Fig. 4.7-style picture; None when there is neither a track nor a cluster."""
        image = draw_track_picture(track_xy, records)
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


def draw_track_picture(track_xy, detections: list[ClusterRecord], width_px: int = 1000):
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
