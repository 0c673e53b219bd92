"""The survey planner core: parsing detections, grouping by survey width, greedy order, strings."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from auvplume.survey import (
    Detection,
    format_coordinate,
    format_polygon,
    greedy_order,
    group_centres,
    group_detections,
    parse_cluster_list,
    plan_survey,
)


def test_parse_cluster_list_reads_every_entry():
    detections, errors = parse_cluster_list("10.5,-20,3: -1e2 , 4 ,0")
    assert detections == [Detection(10.5, -20.0, 3.0), Detection(-100.0, 4.0, 0.0)]
    assert errors == []


def test_parse_empty_string_means_no_cluster():
    assert parse_cluster_list("") == ([], [])
    assert parse_cluster_list("  ") == ([], [])


def test_malformed_entries_are_reported_and_skipped():
    text = "1,2,3:abc,1,2:4,5:6,7,8,9:nan,1,1:1,1,-2:::9,9,1:"
    detections, errors = parse_cluster_list(text)
    assert detections == [Detection(1, 2, 3), Detection(9, 9, 1)]
    assert len(errors) == 5
    assert errors[0].startswith("entry 2 'abc,1,2'")
    assert "entry 3 '4,5'" in errors[1]
    assert "entry 6 '1,1,-2'" in errors[4]


def test_closer_than_width_is_one_group_farther_is_two():
    width = 20.0
    close = np.array([[0.0, 0.0], [19.0, 0.0]])
    far = np.array([[0.0, 0.0], [21.0, 0.0]])
    assert list(group_detections(close, width)) == [0, 0]
    assert list(group_detections(far, width)) == [0, 1]


def test_exactly_the_width_apart_still_merges():
    # thesis: merging is not performed when the distance is *more* than the width
    assert list(group_detections(np.array([[0.0, 0.0], [3.0, 4.0]]), 5.0)) == [0, 0]


def test_complete_linkage_keeps_every_group_within_the_width():
    # a chain of points 8 m apart: single linkage would make one 80 m group
    width = 20.0
    chain = np.column_stack([np.arange(11) * 8.0, np.zeros(11)])
    labels = group_detections(chain, width)
    assert labels.max() + 1 >= 4
    for label in set(labels):
        members = chain[labels == label]
        spread = max(np.hypot(*(a - b)) for a, b in itertools.product(members, members))
        assert spread <= width


def test_random_detections_groups_never_wider_than_the_width():
    rng = np.random.default_rng(3)
    points = rng.uniform(-100, 100, size=(300, 2))
    width = 30.0
    labels = group_detections(points, width)
    for label in set(labels):
        members = points[labels == label]
        diffs = members[:, None, :] - members[None, :, :]
        assert np.hypot(diffs[..., 0], diffs[..., 1]).max() <= width * 1.0001


def test_single_detection_is_its_own_group():
    assert list(group_detections(np.array([[5.0, 6.0]]), 10.0)) == [0]
    waypoints = plan_survey([Detection(5, 6, 1)], 10.0, (0, 0))
    assert waypoints.tolist() == [[5.0, 6.0]]


def test_repeated_detections_of_one_seep_make_one_waypoint():
    rng = np.random.default_rng(0)
    seep = np.array([40.0, -25.0])
    scatter = seep + rng.normal(0, 2.0, size=(5000, 2))
    detections = [Detection(x, y, 1.0) for x, y in scatter]
    waypoints = plan_survey(detections, 40.0, (0, 0))
    assert len(waypoints) == 1
    assert np.hypot(*(waypoints[0] - seep)) < 2.0


def test_group_centre_is_the_bounding_box_centre():
    points = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [10.0, 4.0]])
    labels = np.zeros(4, dtype=int)
    assert group_centres(points, labels).tolist() == [[5.0, 2.0]]


def test_greedy_order_nearest_first_then_nearest_to_last():
    waypoints = np.array([[100.0, 0.0], [10.0, 0.0], [0.0, 50.0], [-45.0, 0.0]])
    # from the origin: (10,0); from there (0,50) at 51 beats (-45,0) at 55 and (100,0) at 90;
    # from (0,50): (-45,0) at 67 beats (100,0) at 112
    assert greedy_order(waypoints, (0.0, 0.0)).tolist() == [1, 2, 3, 0]
    assert greedy_order(waypoints, (200.0, 0.0)).tolist() == [0, 1, 2, 3]
    assert greedy_order(np.zeros((0, 2)), (0, 0)).tolist() == []


def test_plan_survey_orders_group_centres_from_the_vehicle():
    detections, _ = parse_cluster_list("0,0,1:4,0,1:100,0,1:102,2,1:50,80,1")
    waypoints = plan_survey(detections, 10.0, (110.0, 0.0))
    assert waypoints.tolist() == [[101.0, 1.0], [50.0, 80.0], [2.0, 0.0]]


def test_format_polygon_strings():
    assert format_polygon([(50, 150), (60, 160), (70, 170)]) == "polygon = 50,150 : 60,160 : 70,170"
    assert format_polygon(np.array([[1.234, -5.5]])) == "polygon = 1.23,-5.5 : 1.23,-5.5"
    assert format_coordinate(-0.004) == "0"
    assert format_coordinate(2.0, decimals=0) == "2"
    with pytest.raises(ValueError):
        format_polygon(np.zeros((0, 2)))


def test_width_must_be_positive():
    with pytest.raises(ValueError):
        group_detections(np.zeros((2, 2)), 0.0)
