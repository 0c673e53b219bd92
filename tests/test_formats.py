"""The Appendix C string formats: what is formatted reads back, what cannot be read is named."""
from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

import json
import re
import shutil
import subprocess
from pathlib import Path

from auvplume import formats
from auvplume.formats import (CONFIRMED_FIELDS, PointSpecError, format_cluster_list, format_confirmed_list,
                              format_polygon, parse_bool, parse_cluster_list, parse_point_list,
                              parse_waypoint_update)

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


BOOLEANS = {"TRUE": True, " yes ": True, "On": True, "1": True, "2.5": True, "false": False, "No": False,
            "OFF": False, "0": False, "-3": False, "": None, "maybe": None, "nan": None}


def test_one_boolean_rule_for_config_scenes_and_the_page():
    assert {text: parse_bool(text) for text in BOOLEANS} == BOOLEANS
    # the page cannot import Python: its script spells the same words
    script = (Path(formats.__file__).parent / "view" / "static" / "view.js").read_text()
    words = {name: json.loads(re.search(rf"{name} = (\[[^\]]*\])", script).group(1))
             for name in ("TRUE_WORDS", "FALSE_WORDS")}
    assert words == {"TRUE_WORDS": list(formats.TRUE_WORDS), "FALSE_WORDS": list(formats.FALSE_WORDS)}
    assert "number > 0" in script.split("function parseBool", 1)[1].split("}", 1)[0]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed")
def test_the_pages_parse_bool_gives_the_same_answers():
    script = (Path(formats.__file__).parent / "view" / "static" / "view.js").read_text()
    rule = re.search(r"const TRUE_WORDS.*?\nfunction parseBool\(value\) \{.*?\n\}", script, re.S).group(0)
    code = rule + f"\nconsole.log(JSON.stringify({json.dumps(list(BOOLEANS))}.map(parseBool)));"
    out = subprocess.run(["node", "-e", code], capture_output=True, text=True, timeout=60, check=True)
    assert dict(zip(BOOLEANS, json.loads(out.stdout))) == BOOLEANS
