"""The Appendix C string formats: what is formatted reads back, what cannot be read is named."""
from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

from auvplume.formats import (CONFIRMED_FIELDS, PointSpecError, format_cluster_list, format_confirmed_list,
                              format_polygon, parse_cluster_list, parse_point_list, parse_waypoint_update)

coordinate = st.floats(-1e5, 1e5, allow_nan=False)
radius = st.floats(0, 1e3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(coordinate, coordinate, radius), max_size=20))
def test_a_cluster_list_reads_back_to_two_decimals(circles):
    detections, errors = parse_cluster_list(format_cluster_list(circles))
    assert errors == []
    assert [(d.x, d.y, d.radius) for d in detections] == \
        [(round(x, 2) + 0.0, round(y, 2) + 0.0, round(r, 2) + 0.0) for x, y, r in circles]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(coordinate, coordinate, radius, st.integers(1, 10_000), radius), max_size=20))
def test_a_confirmed_list_reads_back_and_has_five_fields_an_entry(plumes):
    text = format_confirmed_list(plumes)
    detections, errors = parse_cluster_list(text, CONFIRMED_FIELDS)
    assert errors == [] and len(detections) == len(plumes)
    assert [entry.split(",")[3] for entry in text.split(":") if entry] == [str(n) for _, _, _, n, _ in plumes]
    assert parse_cluster_list(text)[1] == [f"entry {i} '{e}': expected x,y,radius"
                                           for i, e in enumerate(text.split(":"), 1) if e]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(coordinate, coordinate), min_size=1, max_size=20))
def test_a_polygon_reads_back_to_two_decimals_and_one_point_is_written_twice(points):
    read = parse_waypoint_update(format_polygon(points))
    expected = [(round(x, 2) + 0.0, round(y, 2) + 0.0) for x, y in points]
    assert read == (expected * 2 if len(points) == 1 else expected)


def test_bad_entries_are_named_and_the_good_ones_kept():
    detections, errors = parse_cluster_list("1,2,3: :4,5:6,7,-1:8,9,x:inf,1,1:10,11,0.5")
    assert [(d.x, d.y, d.radius) for d in detections] == [(1, 2, 3), (10, 11, 0.5)]
    assert errors == ["entry 3 '4,5': expected x,y,radius",
                      "entry 4 '6,7,-1': values must be finite, radius >= 0",
                      "entry 5 '8,9,x': not a number",
                      "entry 6 'inf,1,1': values must be finite, radius >= 0"]
    assert parse_cluster_list("") == ([], [])


@pytest.mark.parametrize("text", ["", "polygon = ", "1,2 : x,3", "points = 1"])
def test_a_waypoint_update_without_points_is_refused(text):
    with pytest.raises(PointSpecError):
        parse_waypoint_update(text)


def test_the_keys_of_a_behaviour_update_and_moos_ivp_point_lists():
    assert parse_waypoint_update("Polygon = 1,2 : 3,4") == [(1, 2), (3, 4)]
    assert parse_waypoint_update("point=5,6") == [(5, 6)]
    assert parse_point_list("pts={1,2:3,4}") == [(1, 2), (3, 4)]
    with pytest.raises(ValueError):
        format_polygon([])
