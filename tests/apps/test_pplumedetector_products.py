"""pPlumeDetector's files: the detections CSV and the Fig. 4.7-style track picture."""
from __future__ import annotations

import csv
from datetime import datetime

import cv2 as cv
import numpy as np
import pytest

from auvplume.apps.pPlumeDetector.products import (CSV_COLUMNS, Detection, ProductWriter,
                                                    as_image, draw_track_picture, nice_step)


def detection(scan, x, y, r, auv=(0.0, 0.0)):
    return Detection(scan, 100.0 + scan, x, y, r, 47.5 + y * 1e-5, -53.1 + x * 1e-5, auv[0], auv[1], 45.0)


def test_csv_holds_every_detection_and_is_rewritten_whole(tmp_path):
    writer = ProductWriter(tmp_path, now=datetime(2026, 1, 2, 3, 4, 5))
    assert not writer.root.exists()  # nothing written, nothing created
    first = [detection(1, 10.0, 20.0, 1.5), detection(1, -3.25, 4.0, 0.5)]
    path = writer.write_csv(first)
    assert path.parent.name == "plume_detector_data_20260102_030405"
    writer.write_csv(first + [detection(2, 7.0, 8.0, 2.0)])
    rows = list(csv.reader(path.open()))
    assert rows[0] == CSV_COLUMNS
    assert [r[0] for r in rows[1:]] == ["1", "1", "2"]
    assert [float(v) for v in rows[2][2:5]] == [-3.25, 4.0, 0.5]
    assert float(rows[1][5]) == pytest.approx(47.5002)


def test_track_picture_draws_track_detections_and_auv(tmp_path):
    track = np.array([(0.0, 0.0), (50.0, 0.0), (50.0, 40.0), (0.0, 40.0)])
    found = [detection(3, 25.0, 20.0, 3.0, auv=(25.0, 0.0))]
    writer = ProductWriter(tmp_path)
    path = writer.write_track_picture(track, found)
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
    assert ProductWriter(tmp_path).write_track_picture(np.zeros((0, 2)), []) is None
    assert not any(tmp_path.iterdir())
    only_detection = draw_track_picture(np.zeros((0, 2)), [detection(1, 5.0, 5.0, 1.0)])
    assert only_detection is not None


def test_png_conversion_keeps_labels_and_masks():
    labels = np.array([[0, 1], [300, 2]], np.int32)
    assert as_image(labels).dtype == np.uint16 and as_image(labels)[1, 0] == 300
    assert as_image(labels[:1]).dtype == np.uint8
    assert as_image(labels, 255).tolist() == [[0, 255], [255, 255]]


@pytest.mark.parametrize("span,step", [(10, 2), (100, 20), (1, 0.2), (37, 5)])
def test_grid_step(span, step):
    assert nice_step(span) == pytest.approx(step)
