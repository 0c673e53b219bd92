"""The one product writer: per-sweep pictures, the cluster CSV and the Fig. 4.7-style track picture."""
from __future__ import annotations

import csv
from datetime import datetime

import cv2 as cv
import numpy as np
import pytest

from auvplume.detection.products import (CSV_COLUMNS, ClusterRecord, ProductWriter, as_image,
                                         draw_track_picture, nice_step)


def record(scan, x, y, r, auv=(0.0, 0.0)):
    return ClusterRecord(scan, True, 100.0 + scan, 1, x, y, r, 47.5 + y * 1e-5, -53.1 + x * 1e-5, auv[0], auv[1],
                         45.0, 10.0, 200, 100.0, 120.0, 8.0, 20.0, 11)


def test_csv_holds_every_cluster_and_is_rewritten_whole(tmp_path):
    writer = ProductWriter.in_log_dir(tmp_path, now=datetime(2026, 1, 2, 3, 4, 5))
    assert not writer.root.exists()  # nothing written, nothing created
    first = [record(1, 10.0, 20.0, 1.5), record(1, -3.25, 4.0, 0.5)]
    path = writer.write_csv(first)
    assert path.parent.name == "plume_detector_data_20260102_030405"
    writer.write_csv(first + [record(2, 7.0, 8.0, 2.0)])
    rows = list(csv.reader(path.open()))
    assert rows[0] == CSV_COLUMNS
    assert [r[0] for r in rows[1:]] == ["1", "1", "2"]
    by_name = dict(zip(CSV_COLUMNS, rows[2]))
    assert [float(by_name[k]) for k in ("x_m", "y_m", "radius_m")] == [-3.25, 4.0, 0.5]
    assert by_name["complete"] == "1" and by_name["time"] == "101.000"
    assert float(dict(zip(CSV_COLUMNS, rows[1]))["lat"]) == pytest.approx(47.5002)


def test_unknown_values_are_empty_cells(tmp_path):
    unknown = ClusterRecord(1, False, None, 1, 1.0, 2.0, 0.5, None, None, 0.0, 0.0, 0.0, 3.0, 5, 1.0, 2.0, 3.0,
                            20.0, 11)
    row = dict(zip(CSV_COLUMNS, list(csv.reader(ProductWriter(tmp_path).write_csv([unknown]).open()))[1]))
    assert row["time"] == row["lat"] == row["lon"] == "" and row["complete"] == "0"


def test_track_picture_draws_track_detections_and_auv(tmp_path):
    track = np.array([(0.0, 0.0), (50.0, 0.0), (50.0, 40.0), (0.0, 40.0)])
    found = [record(3, 25.0, 20.0, 3.0, auv=(25.0, 0.0))]
    path = ProductWriter(tmp_path).write_track_picture(track, found)
    image = cv.imread(str(path))
    assert image.shape[0] > 500 and image.shape[1] == 1000
    orange = np.all(np.abs(image.astype(int) - (0, 140, 255)) < 40, axis=2)
    blue = np.all(np.abs(image.astype(int) - (160, 80, 20)) < 40, axis=2)
    assert orange.sum() > 50 and blue.sum() > 500
    # the detection is drawn in the middle of the track's box, the track around it
    rows, cols = np.nonzero(orange)
    track_rows, track_cols = np.nonzero(blue)
    assert track_cols.min() < cols.mean() < track_cols.max()
    assert track_rows.min() < rows.mean() < track_rows.max()


def test_track_picture_needs_something_to_draw(tmp_path):
    assert draw_track_picture(np.zeros((0, 2)), []) is None
    assert ProductWriter(tmp_path / "run").write_track_picture(np.zeros((0, 2)), []) is None
    assert not any(tmp_path.iterdir())
    assert draw_track_picture(np.zeros((0, 2)), [record(1, 5.0, 5.0, 1.0)]) is not None


def test_png_conversion_keeps_labels_and_masks():
    labels = np.array([[0, 1], [300, 2]], np.int32)
    assert as_image(labels).dtype == np.uint16 and as_image(labels)[1, 0] == 300
    assert as_image(labels[:1]).dtype == np.uint8
    assert as_image(labels, 255).tolist() == [[0, 255], [255, 255]]


@pytest.mark.parametrize("span,step", [(10, 2), (100, 20), (1, 0.2), (37, 5)])
def test_grid_step(span, step):
    assert nice_step(span) == pytest.approx(step)
