"""The dive report: one self-contained HTML page (inline SVG, inline PNG, inline CSS; nothing
fetched, no script) to open on any laptop, attach to an e-mail or print.

Byte-stable: the same log gives the same bytes (no clock, no absolute path, every number
formatted to a fixed precision, PNGs encoded by OpenCV from the same pixels).
"""
from __future__ import annotations

import base64
import bisect
import math
import re
from html import escape
from pathlib import Path

import cv2
import numpy as np

from auvplume.formats import parse_bool
from auvplume.report.dive import AppStatus, Dive, app_statuses
from auvplume.view.state import PROB_MAP_NAME, STALE_APPCAST_S

MAP_WIDTH_PX = 860
MAP_MIN_SPAN_M = 60.0       # the dive's map is at least this wide and tall (as the page's)...
MAP_MAX_ASPECT = 1.2        # ...and at most this much taller than wide
ZOOM_SPAN_M = 24.0          # the map around the sample point is this wide
SWEEP_PX = 280
MAX_SWEEPS = 4
SWEEP_TURN_WINDOW_S = 8.0   # mission seconds of one sweep and its processing
SWEEP_MAX_TURN_DEG = 10.0
MAX_BAD_LISTED = 40
MAX_PICTURE_BYTES = 5_000_000
MODE_COLOURS = ("#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#76b7b2", "#edc948", "#b07aa1",
                "#ff9da7", "#9c755f", "#bab0ac")

CSS = """
body { font: 13px/1.4 system-ui, -apple-system, "Segoe UI", sans-serif; color: #1b1d21; margin: 0; background: #f4f5f7; }
main { max-width: 900px; margin: 0 auto; background: #fff; padding: 14px 20px 30px; }
h1 { font-size: 20px; margin: 4px 0 2px; } h2 { font-size: 16px; margin: 18px 0 6px; border-bottom: 1px solid #dde; }
h3 { font-size: 13px; margin: 10px 0 4px; }
.sub { color: #556; margin: 0 0 8px; }
table { border-collapse: collapse; } td { padding: 2px 10px 2px 0; vertical-align: top; text-align: left; }
table.summary td:first-child { color: #556; white-space: nowrap; }
.answer { font-weight: 700; }
.mono, .var { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: 12px; }
.warn { color: #d0021b; } .config-warn { color: #b25a00; } .note { color: #667; font-style: italic; }
svg { display: block; max-width: 100%; height: auto; }
.legend { list-style: none; padding: 0; margin: 4px 0; display: flex; flex-wrap: wrap; gap: 2px 14px; font-size: 12px; }
.swatch { display: inline-block; width: 12px; height: 10px; margin-right: 4px; vertical-align: middle; border: 1px solid #0003; }
.sweeps { display: flex; flex-wrap: wrap; gap: 10px; }
.sweeps figure { margin: 0; width: 280px; } figcaption { font-size: 11px; color: #445; }
.apps { display: flex; flex-wrap: wrap; gap: 10px; }
.app { border: 1px solid #dde; border-radius: 3px; padding: 4px 8px; width: 410px; box-sizing: border-box; }
.app h3 { margin: 2px 0; } .app td { font-size: 12px; padding-right: 6px; }
section { break-inside: avoid; page-break-inside: avoid; }
section.long { break-inside: auto; page-break-inside: auto; }
@media print {
  body { background: #fff; } main { max-width: none; padding: 0; }
  @page { size: A4; margin: 12mm; }
  h2 { break-after: avoid; page-break-after: avoid; }
}
"""


# -- formatting -------------------------------------------------------------------------------

def clock(t: float) -> str:
    """Mission time since the log started, h:mm:ss or m:ss."""
    s = max(0, int(round(t)))
    h, m = divmod(s // 60, 60)
    return f"{h}:{m:02d}:{s % 60:02d}" if h else f"{m}:{s % 60:02d}"


def utc(dive: Dive, t: float) -> str:
    moment = dive.wall_clock(t)
    return "" if moment is None else moment.strftime("%Y-%m-%d %H:%M:%S UTC")


def latlon_text(dive: Dive, x: float, y: float) -> str:
    found = dive.latlon(x, y)
    if found is None:
        return "lat/long unknown (no LatOrigin/LongOrigin)"
    lat, lon = found
    return f"{abs(lat):.6f}° {'N' if lat >= 0 else 'S'}, {abs(lon):.6f}° {'E' if lon >= 0 else 'W'}"


def png_uri(image: np.ndarray) -> str:
    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise ValueError("an image could not be encoded")
    return "data:image/png;base64," + base64.b64encode(data.tobytes()).decode("ascii")


def viridis(values: np.ndarray) -> np.ndarray:
    """(n, 3) RGB uint8 for values in 0..1."""
    levels = np.clip(np.nan_to_num(values) * 255, 0, 255).astype(np.uint8).reshape(-1, 1)
    return cv2.applyColorMap(levels, cv2.COLORMAP_VIRIDIS)[:, 0, ::-1]


def rgb(colour) -> str:
    return f"#{int(colour[0]):02x}{int(colour[1]):02x}{int(colour[2]):02x}"


def is_on(value: str) -> bool:
    """A flag set, or a text shown as set: the page's rule (formats.parse_bool, not false)."""
    return value != "" and parse_bool(value) is not False


# -- the map ------------------------------------------------------------------------------------

class Frame:
    """Local metres to SVG pixels, north up, for a box around the given extent: at least
    ``min_span`` metres across and at most ``max_aspect`` times as tall as wide (a narrow
    extent is widened about its centre)."""

    def __init__(self, x0: float, x1: float, y0: float, y1: float, width_px: int, pad: float = 0.05,
                 min_span: float = 1.0, max_aspect: float = math.inf):
        w, h = max(x1 - x0, min_span), max(y1 - y0, min_span)
        w = max(w, h / max_aspect)
        x0, y1 = (x0 + x1) / 2 - w / 2, (y0 + y1) / 2 + h / 2
        self.x0, self.y1 = x0 - pad * w, y1 + pad * h
        self.scale = width_px / (w * (1 + 2 * pad))
        self.width = width_px
        self.height = int(math.ceil(h * (1 + 2 * pad) * self.scale))

    def __call__(self, x: float, y: float) -> tuple[float, float]:
        return (x - self.x0) * self.scale, (self.y1 - y) * self.scale

    def xy(self, x: float, y: float) -> str:
        px, py = self(x, y)
        return f'{px:.1f},{py:.1f}'


def prob_map_image(probmap: dict) -> tuple[str, tuple[float, float, float, float]] | None:
    """pProbMapper's cells as a transparent PNG, and its extent (x0, x1, y0, y1) in metres."""
    cells = np.array(probmap.get("cells") or [], float).reshape(-1, 3)
    if not len(cells):
        return None
    c = float(probmap["cell"]) or 1.0
    x0, y0 = cells[:, 0].min(), cells[:, 1].min()
    cols = np.rint((cells[:, 0] - x0) / c).astype(int)
    rows = np.rint((cells[:, 1] - y0) / c).astype(int)
    image = np.zeros((rows.max() + 1, cols.max() + 1, 4), np.uint8)
    # a likelihood relative to the best cell spans decades: its square root shows the slopes (as the page)
    shade = cells[:, 2] if probmap.get("value") == "probability" else np.sqrt(cells[:, 2])
    colours = viridis(shade)
    image[rows.max() - rows, cols, :3] = colours[:, ::-1]
    image[rows.max() - rows, cols, 3] = np.rint(40 + 200 * np.clip(shade, 0, 1)).astype(np.uint8) * (shade > 0)
    extent = (x0 - c / 2, x0 + c * (cols.max() + 0.5), y0 - c / 2, y0 + c * (rows.max() + 0.5))
    return png_uri(image), extent


def _extent(dive: Dive) -> tuple[float, float, float, float]:
    xs, ys = [], []
    for e in dive.track:
        xs.append(e["x"]); ys.append(e["y"])
    for e in dive.detections:
        for x, y, r in e["list"]:
            xs += [x - r, x + r]; ys += [y - r, y + r]
    survey = dive.latest("survey")
    half = dive.survey_width / 2
    for x, y in (survey["points"] if survey else []):
        xs += [x - half, x + half]; ys += [y - half, y + half]
    if dive.sample:
        xs.append(dive.sample[0]); ys.append(dive.sample[1])
    if not xs:
        return -50.0, 50.0, -50.0, 50.0
    return min(xs), max(xs), min(ys), max(ys)


def map_svg(dive: Dive, frame: Frame, detail: bool = False) -> str:
    """Track, PAH readings, pProbMapper's map, survey areas, detections, confirmed plumes and the
    sample waypoint with its 90 % circle."""
    f, parts = frame, []
    parts.append(f'<rect width="{f.width}" height="{f.height}" fill="#fbfcfd" stroke="#ccd"/>')
    probmap = dive.latest("probmap")
    if probmap:
        drawn = prob_map_image(probmap)
        if drawn:
            uri, (x0, x1, y0, y1) = drawn
            left, top = f(x0, y1)
            parts.append(f'<image href="{uri}" x="{left:.1f}" y="{top:.1f}" width="{(x1 - x0) * f.scale:.1f}" '
                         f'height="{(y1 - y0) * f.scale:.1f}" preserveAspectRatio="none" '
                         f'style="image-rendering:pixelated" opacity="0.8"/>')
    pah = dive.of("pah")
    if pah:
        values = np.array([e["v"] for e in pah])
        lo, hi = pah_scale(values)
        colours = viridis((values - lo) / max(hi - lo, 1e-9))
        radius = 3.0 if detail else 2.2
        for e, colour in zip(pah, colours):
            parts.append(f'<circle cx="{f(e["x"], e["y"])[0]:.1f}" cy="{f(e["x"], e["y"])[1]:.1f}" '
                         f'r="{radius}" fill="{rgb(colour)}"/>')
    if len(dive.track) > 1:
        points = " ".join(f.xy(e["x"], e["y"]) for e in dive.track)
        parts.append(f'<polyline points="{points}" fill="none" stroke="#444" stroke-width="1"/>')
    survey = dive.latest("survey")
    half = dive.survey_width / 2
    for i, (x, y) in enumerate(survey["points"] if survey else []):
        left, top = f(x - half, y + half)
        side = 2 * half * f.scale
        parts.append(f'<rect x="{left:.1f}" y="{top:.1f}" width="{side:.1f}" height="{side:.1f}" '
                     f'fill="none" stroke="#0078c8" stroke-width="1.5" stroke-dasharray="6 3"/>')
        cx, cy = f(x, y)
        parts.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="3" fill="#0078c8"/>'
                     f'<text x="{left + 3:.1f}" y="{top + 13:.1f}" font-size="11" fill="#0078c8">survey {i + 1}</text>')
    for e in dive.detections:
        for x, y, r in e["list"]:
            cx, cy = f(x, y)
            parts.append(f'<circle class="detection" cx="{cx:.1f}" cy="{cy:.1f}" r="{max(r * f.scale, 2):.1f}" '
                         f'fill="#e0301e0d" stroke="#e0301e" stroke-width="0.7"/>')
    for x, y, r in dive.confirmed:
        cx, cy = f(x, y)
        parts.append(f'<circle class="confirmed" cx="{cx:.1f}" cy="{cy:.1f}" r="{max(r * f.scale, 3):.1f}" '
                     f'fill="none" stroke="#8b0000" stroke-width="2.2"/>')
    if dive.sample:
        cx, cy = f(*dive.sample)
        a = 5 if detail else 8
        parts.append(f'<path class="sample" d="M{cx - a:.1f},{cy - a:.1f}L{cx + a:.1f},{cy + a:.1f}'
                     f'M{cx - a:.1f},{cy + a:.1f}L{cx + a:.1f},{cy - a:.1f}" stroke="#0a9d3a" stroke-width="2"/>')
        if dive.sample_radius is not None:   # on top: a tight region is smaller than the cross
            parts.append(f'<circle class="sample-region" cx="{cx:.1f}" cy="{cy:.1f}" '
                         f'r="{max(dive.sample_radius * f.scale, 1.5):.2f}" fill="#0a9d3a55" stroke="#fff" '
                         f'stroke-width="1.5"/>')
        label = "sample" + (f" (90 % within {dive.sample_radius:.2f} m)" if detail and dive.sample_radius is not None
                            else "")
        parts.append(f'<text x="{cx + a + 3:.1f}" y="{cy + 4:.1f}" font-size="12" fill="#0a6d2a">{label}</text>')
    parts.append(_scale_bar(f))
    return (f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {f.width} {f.height}" '
            f'width="{f.width}" height="{f.height}" font-family="sans-serif">{"".join(parts)}</svg>')


def _scale_bar(f: Frame) -> str:
    target = f.width / 6 / f.scale
    step = 10 ** math.floor(math.log10(target))
    metres = next(m * step for m in (1, 2, 5, 10) if m * step >= target)
    length = metres * f.scale
    x, y = 12, f.height - 12
    return (f'<path d="M{x},{y - 5}V{y}H{x + length:.1f}V{y - 5}" fill="none" stroke="#000" stroke-width="1.5"/>'
            f'<text x="{x}" y="{y - 8}" font-size="11">{metres:g} m</text>'
            f'<path d="M{f.width - 20},{34}l-6,14h12z" fill="#000"/>'
            f'<text x="{f.width - 24}" y="28" font-size="12">N</text>')


def pah_scale(values: np.ndarray) -> tuple[float, float]:
    """The PAH colour scale's ends: the 5th and 99.5th percentiles (a spike does not wash it out)."""
    return float(np.percentile(values, 5)), float(np.percentile(values, 99.5))


def map_legend(dive: Dive) -> str:
    pah = np.array([e["v"] for e in dive.of("pah")])
    scale = "PAH readings: none"
    if len(pah):
        lo, hi = pah_scale(pah)
        scale = f"PAH readings, {lo:.2f} (purple) to {hi:.2f} (yellow)"
    items = [("#444", "track"), ("#e0301e", "sonar detections (each sweep's clusters)"),
             ("#8b0000", "confirmed plumes"), ("#0078c8", f"survey areas ({dive.survey_width:g} m)"),
             ("#21918c", scale), ("#0a9d3a", "sample waypoint and its 90 % region")]
    if dive.latest("probmap"):
        items.append(("#fde725", "pProbMapper's map (shaded under the rest)"))
    return '<ul class="legend">' + "".join(
        f'<li><span class="swatch" style="background:{c}"></span>{escape(t)}</li>' for c, t in items) + "</ul>"


# -- sonar sweeps ------------------------------------------------------------------------------

def _turn_before(dive: Dive, t: float, seconds: float = SWEEP_TURN_WINDOW_S) -> float:
    """How far the heading swung (degrees) in the ``seconds`` before ``t``: a sweep taken while
    turning does not line up with the pose its clusters are drawn from."""
    times = [e["t"] for e in dive.track]
    end = bisect.bisect_right(times, t)
    start = bisect.bisect_left(times, t - seconds)
    headings = [e["h"] for e in dive.track[start:end]]
    if len(headings) < 2:
        return 0.0
    return max(abs((h - headings[-1] + 180) % 360 - 180) for h in headings)


def representative_sweeps(dive: Dive) -> list[dict]:
    """Up to MAX_SWEEPS cluster lists: the first detection, the one with the largest cluster,
    the one with the most clusters and the last, among those taken on a straight course when
    there are such; a quiet dive gets its middle sweep."""
    found = dive.detections
    straight = [e for e in found if _turn_before(dive, e["t"]) < SWEEP_MAX_TURN_DEG]
    found = straight or found
    if not found:
        quiet = dive.of("clusters")
        return [quiet[len(quiet) // 2]] if quiet else []
    picks = [found[0], max(found, key=lambda e: max(c[2] for c in e["list"])),
             max(found, key=lambda e: len(e["list"])), found[-1]]
    unique = {id(e): e for e in picks}
    return sorted(unique.values(), key=lambda e: e["t"])[:MAX_SWEEPS]


def sonar_fan(beams: list[dict], size: int) -> tuple[np.ndarray, float]:
    """The sonar image (BGR, bow up) of the latest beam of each bearing, and its range."""
    if not beams:
        return np.zeros((size, size, 3), np.uint8), 0.0
    range_m = max(b["range"] for b in beams)
    bins = max(len(base64.b64decode(b["bins"])) for b in beams)
    table = np.zeros((400, bins), np.uint8)
    ranges = np.zeros(400)
    present = np.zeros(400, bool)
    for b in beams:                        # oldest first: a newer beam covers an older one
        data = np.frombuffer(base64.b64decode(b["bins"]), np.uint8)
        half = (b["step"] - 1) // 2
        for j in range(-half, b["step"] - half):
            bearing = (b["bearing"] + j) % 400
            table[bearing, :len(data)] = data
            table[bearing, len(data):] = 0
            ranges[bearing] = b["range"]
            present[bearing] = True
    centre = size / 2
    py, px = np.mgrid[0:size, 0:size] + 0.5
    dx, dy = px - centre, py - centre
    radius = np.hypot(dx, dy) / centre * range_m
    bearing = np.rint((np.degrees(np.arctan2(dx, -dy)) % 360) / 0.9).astype(int) % 400
    inside = (radius <= range_m) & present[bearing]
    with np.errstate(divide="ignore", invalid="ignore"):
        index = np.where(inside, radius / np.where(ranges[bearing] > 0, ranges[bearing], 1) * bins, bins)
    valid = inside & (index < bins)
    values = np.zeros((size, size), np.uint8)
    values[valid] = table[bearing[valid], index[valid].astype(int)]
    image = cv2.applyColorMap(values, cv2.COLORMAP_INFERNO)
    disc = np.hypot(dx, dy) <= centre
    image[disc & ~inside] = (40, 32, 28)
    image[~disc] = (255, 255, 255)
    return image, range_m


def sweep_svg(dive: Dive, event: dict) -> str:
    beams = dive.timeline.sonar_at(event["t"])
    image, range_m = sonar_fan(beams, SWEEP_PX)
    c = SWEEP_PX / 2
    parts = [f'<image href="{png_uri(image)}" x="0" y="0" width="{SWEEP_PX}" height="{SWEEP_PX}"/>']
    if range_m > 0:
        for k in range(1, 5):
            r = c * k / 4
            parts.append(f'<circle cx="{c}" cy="{c}" r="{r:.1f}" fill="none" stroke="#7c9" stroke-width="0.6" '
                         f'stroke-dasharray="3 3"/><text x="{c + 2:.0f}" y="{c - r + 10:.1f}" font-size="9" '
                         f'fill="#9db">{range_m * k / 4:.1f} m</text>')
        pose = event.get("pose")
        if pose:
            vx, vy, heading = pose
            sx, sy = dive.timeline.state.sonar.sonar_position(vx, vy, heading)
            h = math.radians(heading)
            fwd, stbd = (math.sin(h), math.cos(h)), (math.cos(h), -math.sin(h))
            scale = c / range_m
            for x, y, r in event["list"]:
                ahead = (x - sx) * fwd[0] + (y - sy) * fwd[1]
                right = (x - sx) * stbd[0] + (y - sy) * stbd[1]
                parts.append(f'<circle class="cluster" cx="{c + right * scale:.1f}" cy="{c - ahead * scale:.1f}" '
                             f'r="{max(r * scale, 3):.1f}" fill="none" stroke="#00e5ff" stroke-width="2"/>')
    parts.append(f'<path d="M{c},2l-5,9h10z" fill="#000"/>')
    return (f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {SWEEP_PX} {SWEEP_PX}" width="{SWEEP_PX}" '
            f'height="{SWEEP_PX}" font-family="sans-serif">{"".join(parts)}</svg>')


# -- the mission timeline ----------------------------------------------------------------------

def timeline_svg(dive: Dive) -> str:
    t0, t1 = dive.span
    t1 = max(t1, t0 + 1.0)
    left, width, row_h = 190, MAP_WIDTH_PX, 15
    modes, flags = dive.modes(), dive.flags()
    rows = 1 + len(flags)
    height = rows * row_h + 30

    def X(t: float) -> float:
        return left + (t - t0) / (t1 - t0) * (width - left - 8)

    parts = []
    colours: dict[str, str] = {}
    for i, (t, mode) in enumerate(modes):
        end = modes[i + 1][0] if i + 1 < len(modes) else t1
        colour = colours.setdefault(mode, MODE_COLOURS[len(colours) % len(MODE_COLOURS)])
        parts.append(f'<rect x="{X(t):.1f}" y="2" width="{max(X(end) - X(t), 0.5):.1f}" height="{row_h - 3}" '
                     f'fill="{colour}"><title>{escape(clock(t))} MODE = {escape(mode)}</title></rect>')
    parts.append(f'<text x="0" y="{row_h - 3}" font-size="11" font-weight="600">MODE</text>')
    for r, (name, changes) in enumerate(flags.items(), start=1):
        y = r * row_h
        parts.append(f'<text x="0" y="{y + row_h - 4}" font-size="10.5">{escape(name)}</text>')
        parts.append(f'<line x1="{left}" x2="{width - 8}" y1="{y + row_h / 2:.1f}" y2="{y + row_h / 2:.1f}" '
                     f'stroke="#e3e5ea"/>')
        for i, (t, value) in enumerate(changes):
            end = changes[i + 1][0] if i + 1 < len(changes) else t1
            if is_on(value):
                parts.append(f'<rect x="{X(t):.1f}" y="{y + 3}" width="{max(X(end) - X(t), 1.5):.1f}" '
                             f'height="{row_h - 6}" fill="#3b9c5a"><title>{escape(clock(t))} {escape(name)} = '
                             f'{escape(value)}</title></rect>')
    axis = rows * row_h + 4
    parts.append(f'<line x1="{left}" x2="{width - 8}" y1="{axis}" y2="{axis}" stroke="#888"/>')
    target = (t1 - t0) / 8
    step = 10 ** math.floor(math.log10(target))
    step = next(m * step for m in (1, 2, 5, 10) if m * step >= target)
    t = math.ceil(t0 / step) * step
    while t <= t1:
        parts.append(f'<line x1="{X(t):.1f}" x2="{X(t):.1f}" y1="{axis}" y2="{axis + 4}" stroke="#888"/>'
                     f'<text x="{X(t) - 12:.1f}" y="{axis + 16}" font-size="10" fill="#556">{clock(t)}</text>')
        t += step
    legend = "".join(f'<li><span class="swatch" style="background:{c}"></span>{escape(m)}</li>'
                     for m, c in colours.items())
    return (f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" width="{width}" '
            f'height="{height}" font-family="sans-serif">{"".join(parts)}</svg>'
            f'<ul class="legend">{legend}<li><span class="swatch" style="background:#3b9c5a"></span>'
            f'flag true</li></ul>')


# -- sections ----------------------------------------------------------------------------------

def summary_rows(dive: Dive) -> list[tuple[str, str]]:
    t0, t1 = dive.span
    rows = [("log", escape(dive.path.name) + (f" ({dive.malformed_lines} malformed lines skipped)"
                                              if dive.malformed_lines else "")),
            ("started", escape(utc(dive, t0) or "unknown (no LOGSTART)")),
            ("duration", f"{clock(t1 - t0)} mission time"
             + (f" (MOOSTimeWarp {dive.time_warp:g}: {clock((t1 - t0) / dive.time_warp)} of wall clock)"
                if dive.time_warp != 1 else ""))]
    if dive.grid is not None:
        rows.append(("local frame origin", f"{dive.grid.lat_origin:.6f}, {dive.grid.long_origin:.6f} "
                                           "(LatOrigin, LongOrigin; x east, y north in metres)"))
    phases = [m.split(":")[-1] for _, m in dive.modes() if m.startswith("ACTIVE")]
    compact = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    rows.append(("modes flown", escape(" → ".join(compact) or "none")))
    complete = dive.first_time("MISSION", "complete")
    rows.append(("mission complete", f"yes, at {clock(complete)}" if complete is not None else
                 '<span class="warn">no</span>'))
    track = dive.track
    length = sum(math.dist((a["x"], a["y"]), (b["x"], b["y"])) for a, b in zip(track, track[1:]))
    rows.append(("track", f"{length:.0f} m ({len(track)} fixes drawn)"))
    scans = dive.value("PLUME_DETECTOR_NUM_SCANS")
    clusters = sum(len(e["list"]) for e in dive.detections)
    rows.append(("sonar", f"{len(dive.timeline.pings)} pings; "
                          f"{'%d' % scans if isinstance(scans, float) else 'unknown'} sweeps processed; "
                          f"{clusters} clusters in {len(dive.detections)} sweeps"))
    first = dive.detections[0]["t"] if dive.detections else None
    if first is not None:
        rows.append(("first detection", clock(first)))
    confirmed = "; ".join(f"({x:.2f}, {y:.2f}) m, r {r:.2f} m" for x, y, r in dive.confirmed)
    rows.append(("confirmed plumes", f"{len(dive.confirmed)}" + (f": {confirmed}" if confirmed else "")))
    survey = dive.latest("survey")
    if survey:
        points = "; ".join(f"({x:.1f}, {y:.1f})" for x, y in survey["points"])
        rows.append(("survey waypoints", f"{points} m, from {escape(survey['src'])} at {clock(survey['t'])}"))
    else:
        rows.append(("survey waypoints", "none"))
    pah = dive.of("pah")
    if pah:
        peak = max(pah, key=lambda e: e["v"])
        rows.append(("PAH readings", f"{len(pah)}; highest {peak['v']:.3f} at ({peak['x']:.1f}, {peak['y']:.1f}) m, "
                                     f"{clock(peak['t'])}"))
    else:
        rows.append(("PAH readings", "none"))
    if dive.sample:
        x, y = dive.sample
        sample = dive.latest("sample")
        radius = (f"90 % of the source's posterior within {dive.sample_radius:.2f} m"
                  if dive.sample_radius is not None else "no uncertainty logged")
        rows.append(("source estimate / sample waypoint",
                     f'<span class="answer">x {x:.2f} m, y {y:.2f} m; {latlon_text(dive, x, y)}</span>'
                     f"<br>{radius}; from {escape(sample['src'])} at {clock(sample['t'])}"))
    else:
        rows.append(("source estimate / sample waypoint", '<span class="warn">none</span>'))
    returned = dive.first_time("RETURN_REQ", "true")
    if returned is not None:
        who = next((e["src"] for e in dive.of("var") if e["name"] == "RETURN_REQ" and e["value"] == "true"), "")
        rows.append(("return requested", f"at {clock(returned)} by {escape(who)}"))
    warnings = sum(c["run_warning_total"] for c in dive.appcasts().values())
    rows.append(("warnings", f"{warnings} run warnings in the apps' last appcasts; "
                             f"{len(dive.of('bad'))} values that could not be read"))
    return rows


def apps_section(dive: Dive) -> str:
    casts = dive.appcasts()
    statuses = {s.name: s for s in app_statuses(dive)}
    cards = []
    for name in sorted(set(statuses) | set(casts)):
        status: AppStatus | None = statuses.get(name)
        cast = casts.get(name)
        body = [f"<h3>{escape(name)}</h3>"]
        if status is not None:
            heard = f"last heard at {clock(status.last_heard)}"
            if status.uptime is not None:
                heard += f", up {status.uptime:.0f} s"
            body.append(f'<div class="note">status at the end of the log ({heard}):</div><table>')
            for entry in status.values:
                value = f"{entry.value:g}" if isinstance(entry.value, float) else str(entry.value)
                # the apps' statuses are GOOD or an error's NAME; free text (a simulator's) is not an error
                bad = (entry.name.endswith("_STATUS_STRING") and value != "GOOD" and
                       re.fullmatch(r"[A-Z_]+", value) is not None) or \
                      (entry.name.endswith("_LAST_ERROR") and value not in ("", "None"))
                body.append(f'<tr><td class="var">{escape(entry.name)}</td>'
                            f'<td class="{"warn" if bad else ""}">{escape(value[:200])}</td>'
                            f'<td class="note">{clock(entry.time)}</td></tr>')
            body.append("</table>")
        if cast is not None:
            age = (status.last_heard - cast["t"]) if status is not None else 0.0
            stale = (f" — {clock(age)} before the app's last post (appcasts come only when asked): "
                     "the state then, not at the end" if age > STALE_APPCAST_S else "")
            body.append(f'<div class="{"warn" if cast["run_warning_total"] else ""}">last appcast at '
                        f'{clock(cast["t"])} (iteration {cast["iter"]}): {len(cast["config_warnings"])} config / '
                        f'{cast["run_warning_total"]} run warnings<span class="note">{escape(stale)}</span></div>')
            body += [f'<div class="config-warn">config: {escape(w)}</div>' for w in cast["config_warnings"]]
            body += [f'<div class="warn">{n}× {escape(w)}</div>' for w, n in cast["run_warnings"]]
        else:
            body.append('<div class="note">no appcast in the log</div>')
        cards.append(f'<div class="app">{"".join(body)}</div>')
    bad = dive.of("bad")
    listing = "".join(f'<li class="mono">{clock(b["t"])} {escape(b["name"])} = {escape(b["value"][:120])} — '
                      f'{escape(b["error"][:200])}</li>' for b in bad[:MAX_BAD_LISTED])
    more = f"<p>… and {len(bad) - MAX_BAD_LISTED} more.</p>" if len(bad) > MAX_BAD_LISTED else ""
    bad_html = (f"<h3>Values that could not be read ({len(bad)})</h3><ul>{listing}</ul>{more}" if bad else
                "<h3>Values that could not be read</h3><p>none</p>")
    return f'<div class="apps">{"".join(cards)}</div>{bad_html}'


def sweeps_section(dive: Dive) -> str:
    chosen = representative_sweeps(dive)
    if not chosen:
        return '<p class="note">No sweep was processed (no PLUME_DETECTOR_CLUSTER_CENTERS_LIST in the log).</p>'
    figures = []
    for event in chosen:
        listed = "; ".join(f"({x:.1f}, {y:.1f}) r {r:.1f}" for x, y, r in event["list"]) or "no cluster"
        figures.append(f'<figure>{sweep_svg(dive, event)}<figcaption>{clock(event["t"])}: '
                       f'{len(event["list"])} cluster(s) {escape(listed)} m</figcaption></figure>')
    return (f'<p class="sub">The latest beam of each bearing when the sweep\'s clusters were posted, bow up, '
            f'range rings in metres; clusters in cyan (from the local frame through the pose they came '
            f'with).</p><div class="sweeps">{"".join(figures)}</div>')


def saved_picture(dive: Dive, probmap: dict) -> Path | None:
    """The PNG pProbMapper saved beside its CSV, looked for by name in the log's folders only."""
    name = Path(probmap["path"].strip()).name
    if not PROB_MAP_NAME.fullmatch(name):
        return None
    for folder in dive.timeline.state.map_dirs:
        picture = folder / (name[:-len(".csv")] + ".png")
        if picture.is_file() and picture.stat().st_size <= MAX_PICTURE_BYTES:
            return picture
    return None


def probmap_section(dive: Dive) -> str:
    probmap = dive.latest("probmap")
    if probmap is None:
        return '<p class="note">pProbMapper saved no map (no PROB_MAP_FILE in the log).</p>'
    if probmap.get("error"):
        return f'<p class="warn">{escape(probmap["error"])}</p>'
    text = (f'<p class="sub">The map\'s &quot;{escape(probmap["value"])}&quot; column (0 to 1, as pProbMapper wrote '
            f'it): {len(probmap["cells"])} cells of {probmap["cell"]:g} m, saved at '
            f'{clock(probmap["t"])} ({escape(Path(probmap["path"]).name)}); shaded under the map above '
            f'(transparent where it is 0).</p>')
    picture = saved_picture(dive, probmap)
    if picture is None:
        return text + '<p class="note">The picture pProbMapper saved beside it is not in the log\'s folders.</p>'
    image = cv2.imread(str(picture), cv2.IMREAD_COLOR)
    if image is None:
        return text + f'<p class="warn">{escape(picture.name)} cannot be read as an image.</p>'
    return (text + f'<figure><img src="{png_uri(image)}" width="{image.shape[1]}" height="{image.shape[0]}" '
            f'alt="pProbMapper\'s saved map"><figcaption>As pProbMapper drew it ({escape(picture.name)}).'
            f'</figcaption></figure>')


def render(dive: Dive) -> str:
    """The report of a dive, as one HTML document."""
    x0, x1, y0, y1 = _extent(dive)
    main_map = map_svg(dive, Frame(x0, x1, y0, y1, MAP_WIDTH_PX, min_span=MAP_MIN_SPAN_M, max_aspect=MAP_MAX_ASPECT))
    zoom = ""
    if dive.sample:
        sx, sy = dive.sample
        half = ZOOM_SPAN_M / 2
        region = (f"; its 90 % region, radius {dive.sample_radius:.2f} m, in green"
                  if dive.sample_radius is not None else "")
        zoom = (f'<h3>Around the sample waypoint</h3><p class="sub">x {sx:.2f} m, y {sy:.2f} m '
                f'({escape(latlon_text(dive, sx, sy))}){region}.</p>'
                + map_svg(dive, Frame(sx - half, sx + half, sy - half * 0.6, sy + half * 0.6, 560), detail=True))
    summary = "".join(f"<tr><td>{k}</td><td>{v}</td></tr>" for k, v in summary_rows(dive))
    sample_text = ""
    if dive.sample:
        sx, sy = dive.sample
        radius = f" ± {dive.sample_radius:.2f} m (90 %)" if dive.sample_radius is not None else ""
        sample_text = f"Sample at x {sx:.2f} m, y {sy:.2f} m{radius}: {latlon_text(dive, sx, sy)}."
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>Dive report: {escape(dive.path.name)}</title>
<style>{CSS}</style></head>
<body><main>
<h1>Dive report: {escape(dive.path.name)}</h1>
<p class="sub">{escape(utc(dive, dive.span[0]))} · auvplume report · {escape(sample_text)}</p>
<section id="summary"><h2>Summary</h2><table class="summary">{summary}</table></section>
<section id="timeline"><h2>Timeline: modes and flags</h2>{timeline_svg(dive)}</section>
<section id="map"><h2>Map (local frame, north up)</h2>{map_legend(dive)}{main_map}{zoom}</section>
<section id="sweeps"><h2>Sonar sweeps</h2>{sweeps_section(dive)}</section>
<section id="probmap"><h2>pProbMapper's map</h2>{probmap_section(dive)}</section>
<section id="apps" class="long"><h2>Apps: status at the end, warnings</h2>{apps_section(dive)}</section>
</main></body></html>
"""
