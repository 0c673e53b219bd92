"""`auvplume detect` as a user runs it: a subprocess over the real Duke pool log, and over a mission
log written by the project's pLogger writer (pings in the .blog, nav and settings in the .alog)."""
from __future__ import annotations

import csv
import subprocess
import sys

import cv2
import pytest

from auvplume.detection.products import CSV_COLUMNS

pytestmark = pytest.mark.slow

PICTURES = [f"orig_images/Scan_N_{name}" for name in
            ("Im1_Segmented_Unwarped", "Im2_Segmented_Warped", "Img3_ClusteredCores", "Img4_LabelledRegions",
             "Img5_Clustered")] + \
           [f"viewable_images/Scan_N_{name}" for name in
            ("Img1_Input", "Img2_Segmented", "Img3_ClusteredCores", "Img4_ClusterRegions", "Img5_Clustered",
             "Img6_ClusterCircles")]
DUKE_LOG = "data/ping360/duke_robosub/SampleTylerData.bin"
POOL = ["--sector", "150", "250", "--block-width", "0.25", "--noise-range", "0.5", "--offset-x", "0"]


def detect(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "auvplume", "detect", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def read_csv(path):
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        assert reader.fieldnames == CSV_COLUMNS
        return list(reader)


def test_detect_writes_pictures_and_csv(shared_file, tmp_path):
    out = tmp_path / "tyler"
    run = detect(shared_file(DUKE_LOG), *POOL, "--out", out)
    assert run.returncode == 0, run.stderr
    assert "sweeps" in run.stdout and "cluster_centers.csv" in run.stdout
    assert "%" in run.stderr  # the progress bar
    rows = read_csv(out / "cluster_centers.csv")
    complete = [r for r in rows if r["complete"] == "1"]
    assert len({r["scan"] for r in complete}) >= 4
    for row in complete:
        assert row["rank"] == "1"
        assert 2.4 <= float(row["sonar_range_m"]) <= 2.75
        assert 192 <= int(row["device_angle"]) <= 199
        assert row["lat"] == "" and float(row["time"]) > 0  # seconds of the log's clock
    scans = sorted({int(p.name.split("_")[1]) for p in (out / "viewable_images").glob("Scan_*_Data.txt")})
    assert scans == list(range(1, len(scans) + 1)) and len(scans) >= 5
    for scan in scans:
        for name in PICTURES:
            image = cv2.imread(str(out / f"{name.replace('N', str(scan), 1)}.png"), cv2.IMREAD_UNCHANGED)
            assert image is not None and image.shape[:2] == ((400, 1200) if "Unwarped" in name else (400, 400))
    assert (out / "track_detections.png").exists()
    # The clusters picture marks the target: its circle's pixels are white.
    target = complete[0]
    image = cv2.imread(str(out / "viewable_images" / f"Scan_{target['scan']}_Img6_ClusterCircles.png"))
    row, col = round(float(target["row"])), round(float(target["col"]))
    radius = round(float(target["radius_px"]))
    assert (image[row, col - radius - 1: col - radius + 2] == 255).all(axis=1).any()


def test_detect_confirms_the_pool_target_across_sweeps(shared_file, tmp_path):
    out = tmp_path / "confirm"
    run = detect(shared_file(DUKE_LOG), *POOL, "--out", out, "--no-images", "--confirm", "3", "4",
                 "--gate", "0.5")
    assert run.returncode == 0, run.stderr
    assert "1 plumes confirmed in 3 of 4 sweeps" in run.stdout
    with open(out / "confirmed_plumes.csv", newline="") as f:
        (plume,) = csv.DictReader(f)
    # ~2.6 m ahead, a little to port; the first sweep (201 -> 250) does not reach it, the next
    # three see it: confirmed on the fourth
    assert 2.4 < float(plume["y_m"]) < 2.75 and -0.5 < float(plume["x_m"]) < 0.0
    assert int(plume["sightings"]) >= 4 and plume["first_scan"] == "2" and plume["confirmed_scan"] == "4"
    assert 0.0 < float(plume["uncertainty_m"]) < 0.3
    bad = detect(shared_file(DUKE_LOG), "--confirm", "3", "2", "--out", tmp_path / "bad")
    assert bad.returncode == 2 and "confirm_hits (3) cannot exceed window (2)" in bad.stderr


def test_detect_options(shared_file, tmp_path):
    out = tmp_path / "opts"
    run = detect(shared_file(DUKE_LOG), *POOL, "--out", out, "--no-images", "--complete-only",
                 "--origin", "47.5", "-52.7", "--nav", "10", "20", "90", "--method", "dbscan",
                 "--image-width", "300", "-q")
    assert run.returncode == 0, run.stderr
    assert run.stdout == "" and "%" not in run.stderr
    assert not (out / "viewable_images").exists() and not (out / "orig_images").exists()
    rows = read_csv(out / "cluster_centers.csv")
    assert rows and all(r["complete"] == "1" for r in rows)
    for row in rows:
        # Heading east: the target, ~2.6 m ahead, is east of the vehicle.
        assert 12.3 < float(row["x_m"]) < 12.8 and abs(float(row["y_m"]) - 20) < 0.5
        assert float(row["lat"]) == pytest.approx(47.5 + 20 / 111_200, abs=2e-5)
        assert float(row["lon"]) > -52.7


def test_detect_reads_a_plain_stream_of_frames(shared_file, tmp_path):
    from auvplume.ping360.log import read_log

    raw = tmp_path / "frames.raw"
    raw.write_bytes(b"".join(record.frame for record in read_log(shared_file(DUKE_LOG))))
    a, b = tmp_path / "a", tmp_path / "b"
    assert detect(shared_file(DUKE_LOG), *POOL, "--out", a, "--no-images").returncode == 0
    run = detect(raw, *POOL, "--out", b, "--no-images")
    assert run.returncode == 0, run.stderr
    strip = lambda rows: [{k: v for k, v in r.items() if k != "time"} for r in rows]
    assert strip(read_csv(b / "cluster_centers.csv")) == strip(read_csv(a / "cluster_centers.csv"))


def test_detect_errors_are_clear(tmp_path):
    run = detect(tmp_path / "missing.bin")
    assert run.returncode == 2 and "cannot read" in run.stderr and "missing.bin" in run.stderr
    garbage = tmp_path / "garbage.bin"
    garbage.write_bytes(b"BR" + bytes(range(256)) * 4)
    run = detect(garbage, "--out", tmp_path / "g")
    assert run.returncode == 0 and "0 sweeps" in run.stdout
    run = detect(garbage, "--min-fill", "150")
    assert run.returncode == 2 and "--min-fill: '150' is outside 0..100" in run.stderr
    run = detect(garbage, "--sector", "150", "400")
    assert run.returncode == 2 and "stop_grads" in run.stderr
    run = detect(garbage, "--method", "kmeans")
    assert run.returncode == 2 and "invalid choice" in run.stderr
