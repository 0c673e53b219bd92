"""The .bhv reader: conditions, hierarchical modes, flags; every real MOOS-IvP .bhv parses."""
import pytest

from auvplume.moos.bhv import BehaviorFile, BehaviorFileError, parse_condition


@pytest.mark.parametrize("text, env, expected", [
    ("MODE == SEARCH", {"MODE": "ACTIVE:SEARCH:SEARCH_WAYPOINT"}, True),
    ("MODE = SEARCH", {"MODE": "ACTIVE:SEARCH"}, False),
    ("MODE = ACTIVE:SEARCH", {"MODE": "ACTIVE:SEARCH"}, True),
    ("RETURN != true", {"RETURN": "false"}, True),
    ("RETURN != true", {}, False),  # undefined variables fail every comparison
    ("(A = true) or (B = true)", {"A": "false", "B": "true"}, True),
    ("(A = true) and (B = true)", {"A": "false", "B": "true"}, False),
    ("NAV_DEPTH > 5", {"NAV_DEPTH": 7.5}, True),
    ("NAV_DEPTH <= 5", {"NAV_DEPTH": 7.5}, False),
    ("not (DEPLOY = TRUE)", {"DEPLOY": "true"}, False),
    ("MISSION = complete", {"MISSION": "complete"}, True),
])
def test_conditions(text, env, expected):
    assert parse_condition(text).evaluate(env) is expected


@pytest.mark.parametrize("bad", ["A =", "(A = 1", "A ~ 3", "A = 1 )"])
def test_bad_conditions_raise(bad):
    with pytest.raises(ValueError):
        parse_condition(bad)


DELTA_LIKE = """
initialize DEPLOY = false, RETURN = false
initialize SURVEY = false
Set MODE = ACTIVE {
  DEPLOY = true
} INACTIVE

set MODE = LOITERING {
  MODE = ACTIVE
  RETURN != true
  SURVEY != true
}

set MODE = RETURNING {
  MODE = ACTIVE
  RETURN = true
}
SURVEYING

Behavior = BHV_Waypoint {
  name = survey
  condition = MODE == SURVEYING
  endflag = SURVEY = false
  wptflag = HIT = $[X],$[Y]
  updates = SURVEY_UPDATES
}
"""


@pytest.mark.parametrize("env, mode", [
    ({"DEPLOY": "false"}, "INACTIVE"),
    ({"DEPLOY": "true", "RETURN": "false", "SURVEY": "false"}, "ACTIVE:LOITERING"),
    ({"DEPLOY": "true", "RETURN": "false", "SURVEY": "true"}, "ACTIVE:SURVEYING"),
    ({"DEPLOY": "true", "RETURN": "true", "SURVEY": "true"}, "ACTIVE:RETURNING"),
])
def test_hierarchical_modes_feed_forward(env, mode):
    bhv = BehaviorFile.parse(DELTA_LIKE)
    assert bhv.evaluate_modes(env) == {"MODE": mode}


def test_flags_and_variables():
    bhv = BehaviorFile.parse(DELTA_LIKE)
    (survey,) = bhv.behaviors
    assert survey.name == "survey" and survey.type == "BHV_Waypoint"
    assert survey.flags() == [("endflag", "SURVEY", "false"), ("wptflag", "HIT", "$[X],$[Y]")]
    assert bhv.variables_read() == {"DEPLOY", "RETURN", "SURVEY", "SURVEY_UPDATES"}
    assert bhv.variables_written() == {"DEPLOY", "RETURN", "SURVEY", "MODE", "HIT"}


def test_errors_name_file_and_line():
    with pytest.raises(BehaviorFileError, match=r"x\.bhv:3: "):
        BehaviorFile.parse("initialize A = 1\n\nBehavior = BHV_Timer\n", path="x.bhv")


def test_every_moos_ivp_example_parses(shared_dir):
    files = sorted((shared_dir / "data/moos-examples/missions").rglob("*.bhv"))
    assert files
    for path in files:
        bhv = BehaviorFile.load(path, {})
        assert bhv.behaviors, path
        assert "MODE" in {entry.variable for entry in bhv.modes} or not bhv.modes
