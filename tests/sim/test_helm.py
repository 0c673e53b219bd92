"""The helm stand-in flies the Scott Inlet .bhv as pHelmIvP does: C.4's flags in C.4's order, to
MISSION=complete, with no BHV_ERROR or all-stop on any path; and it reports what pHelmIvP would
(MissingDecVars, NothingToDo, ManualOverride) for a .bhv that leaves a mode without a course."""
from pathlib import Path

import pytest

from auvplume.moos.bhv import BehaviorFile
from auvplume.sim.helm import Helm, Nav, macro_number
from auvplume.sim.vehicle import KinematicVehicle

BHV = Path(__file__).resolve().parents[2] / "missions/scott_inlet/scott_inlet.bhv"
SMALL = {"SEARCH_POINTS": "0,0 : 60,0", "SURVEY_WIDTH": "20", "SURVEY_HEIGHT": "20", "LANE_WIDTH": "10"}


def fly(planners, limit=4000.0, dt=0.5, behaviors=None):
    """Run helm + vehicle; ``planners(name, value, helm)`` plays the apps' part."""
    helm = Helm(behaviors or BehaviorFile.load(BHV, SMALL))
    vehicle = KinematicVehicle(Nav(0.0, -20.0))
    helm.post("DEPLOY", "true")
    helm.post("MOOS_MANUAL_OVERRIDE", "false")
    log, t = [], 0.0
    while t < limit and not (helm.vars.get("MISSION") == "complete" and helm.allstop == "ManualOverride"):
        # the vehicle's altitude (BHV_OpRegion) and the sensors' readings (the mission's watchdogs)
        for name, value in (("NAV_ALTITUDE", 60.0 - vehicle.nav.depth), ("UVILUX_PAH_FLUORESCENCE", 1.0),
                            ("UVILUX_PAH_QUALITY_FLAG", 0.0), ("SONAR_TRANSMIT_ANGLE_GRADS", 200.0)):
            helm.post(name, value)
        posts, course = helm.step(t, vehicle.nav)
        for name, value in posts:
            log.append((t, name, value))
            planners(name, value, helm)
        vehicle.step(dt, course and course.heading, course.speed if course else 0.0, helm.desired_depth)
        t += dt
    return log, helm


def first(log, name, value, start=0):
    return next(i for i, (_, n, v) in enumerate(log) if i >= start and n == name and v == value)


def modes(log):
    return [v for _, n, v in log if n == "MODE"]


def assert_no_helm_error(log):
    """pHelmIvP's fault reports: none while the helm drives (ManualOverride is the park itself)."""
    assert not [e for e in log if e[1] == "BHV_ERROR"]
    assert [v for _, n, v in log if n == "IVPHELM_ALLSTOP"] == ["clear", "ManualOverride"]


def survey_then_sample(survey, sample):
    def planners(name, value, helm):
        if (name, value) == ("SEARCH_COMPLETE", "true"):
            helm.post("SURVEY_UPDATES", survey)
            helm.post("SURVEY_REQ", "true")
        if (name, value) == ("SURVEY_COMPLETE", "true"):
            helm.post("FLUORESCENCE_WAYPOINTS", sample)
            helm.post("SAMPLE_REQ", "true")
    return planners


def test_full_mission_follows_appendix_c4():
    log, helm = fly(survey_then_sample("polygon = 40,10 : 40,10", "polygon = 35,5 : 35,5"))
    assert helm.vars["MISSION"] == "complete"
    order = [("MODE", "ACTIVE:SEARCH:SEARCH_WAYPOINT"), ("SEARCH_ACTIVE", "true"),
             ("SEARCH_BOWTIE_REQ", "true"), ("MODE", "ACTIVE:SEARCH:SEARCH_BOWTIE"),
             ("SEARCH_BOWTIE_REQ", "false"), ("SEARCH_WAYPOINT_COMPLETE", "true"),
             ("SEARCH_COMPLETE", "true"), ("MODE", "ACTIVE:SURVEY:SURVEY_WAYPOINT"),
             # the second copy of the single survey point is captured before the lawnmower starts
             ("SURVEY_ACTIVE", "true"), ("SURVEY_WAYPOINT_COMPLETE", "true"),
             ("SURVEY_LAWNMOWER_REQ", "true"), ("MODE", "ACTIVE:SURVEY:SURVEY_LAWNMOWER"),
             ("SURVEY_LAWNMOWER_COMPLETE", "true"), ("SURVEY_COMPLETE", "true"), ("MODE", "ACTIVE:SAMPLE:SAMPLE_WAYPOINT"),
             ("SAMPLE_WAYPOINT_COMPLETE", "true"), ("MODE", "ACTIVE:SAMPLE:SAMPLE_BOWTIE"),
             ("WATER_SAMPLER_TRIGGER", 1.0), ("SAMPLE_BOWTIE_COMPLETE", "true"),
             ("SAMPLE_COMPLETE", "true"), ("RETURN_REQ", "true"), ("MODE", "ACTIVE:RETURN"),
             ("DEPLOY", "false"), ("MISSION", "complete")]
    position = 0
    for name, value in order:  # each flag appears after the one before it
        position = first(log, name, value, position)
    # bowtie and lawnmower are centred on the waypoint captured, as pHelmIvP's $[PX],$[PY] say
    bowtie = next(v for _, n, v in log if n == "SEARCH_BOWTIE_UPDATE")
    assert bowtie == "points = format=bowtie, x=0, y=0, height=20, wid1=5, wid2=15, wid3=20"
    lawnmower = next(v for _, n, v in log if n == "SURVEY_LAWNMOWER_UPDATE")
    assert lawnmower.startswith("points = format=lawnmower, x=40, y=10, width=20,")
    assert_no_helm_error(log)


def test_one_lawnmower_per_distinct_survey_point():
    """The duplicated single point ("x,y : x,y") is surveyed once; two distinct points twice."""
    log, _ = fly(survey_then_sample("polygon = 40,10 : 40,10", "polygon = 35,5 : 35,5"))
    assert modes(log).count("ACTIVE:SURVEY:SURVEY_LAWNMOWER") == 1
    log, helm = fly(survey_then_sample("polygon = 40,10 : 90,10", "polygon = 35,5 : 35,5"))
    assert modes(log).count("ACTIVE:SURVEY:SURVEY_LAWNMOWER") == 2
    centres = [v.split(", width")[0] for _, n, v in log if n == "SURVEY_LAWNMOWER_UPDATE"]
    assert centres == ["points = format=lawnmower, x=40, y=10", "points = format=lawnmower, x=90, y=10"]
    assert helm.vars["MISSION"] == "complete"
    assert_no_helm_error(log)


def test_mode_strings_at_start_and_end_are_the_real_helms():
    """pHelmIvP posts MODE only while it drives: no INACTIVE before deployment, and the mode it
    had when the return behaviour handed control back stays."""
    log, _ = fly(lambda *_: None, limit=2000.0)
    assert modes(log)[0] == "ACTIVE:SEARCH:SEARCH_WAYPOINT"
    assert modes(log)[-1] == "ACTIVE:RETURN"
    assert "INACTIVE" not in modes(log)


def test_loiter_times_out_to_return_when_no_planner_answers():
    log, helm = fly(lambda *_: None, limit=2000.0)
    assert first(log, "MODE", "ACTIVE:LOITER") < first(log, "RETURN_REQ", "true")
    assert helm.vars["MISSION"] == "complete"
    assert_no_helm_error(log)


def test_manual_override_parks_the_helm():
    helm = Helm(BehaviorFile.load(BHV, SMALL))
    helm.post("DEPLOY", "true")
    helm.post("MOOS_MANUAL_OVERRIDE", "true")
    posts, course = helm.step(0.0, Nav())
    assert course is None
    assert ("IVPHELM_ALLSTOP", "ManualOverride") in posts
    assert not [p for p in posts if p[0] == "MODE"]


DRIVE = """
Behavior = BHV_ConstantSpeed
{
  name = go
  duration = no-time-limit
  speed = 1
}
Behavior = BHV_ConstantHeading
{
  name = east
  duration = no-time-limit
  heading = 90
}
Behavior = BHV_ConstantDepth
{
  name = dive
  duration = no-time-limit
  depth = 10
}
"""


def test_the_helm_starts_parked_and_only_true_or_false_moves_it():
    """HelmIvP's m_has_control: false at start; MOOS_MANUAL_OVERRIDE (or the legacy
    MOOS_MANUAL_OVERIDE) reading FALSE in any case hands it control, TRUE takes it back, any
    other word or a number changes nothing."""
    helm = Helm(BehaviorFile.parse(DRIVE))
    states = []
    for name, value in [(None, None), ("MOOS_MANUAL_OVERRIDE", "FALSE"), ("MOOS_MANUAL_OVERRIDE", "maybe"),
                        ("MOOS_MANUAL_OVERRIDE", 1.0), ("MOOS_MANUAL_OVERRIDE", "True"),
                        ("MOOS_MANUAL_OVERRIDE", " false"), ("MOOS_MANUAL_OVERIDE", "false"),
                        ("MOOS_MANUAL_OVERIDE", "tRuE")]:
        if name:
            helm.post(name, value)
        posts, course = helm.step(float(len(states)), Nav(0.0, -20.0))
        states.append((helm.state, course is not None, ("IVPHELM_ALLSTOP", "ManualOverride") in posts))
    assert states == [("PARK", False, True), ("DRIVE", True, False), ("DRIVE", True, False),
                      ("DRIVE", True, False), ("PARK", False, True), ("PARK", False, False),
                      ("DRIVE", True, False), ("PARK", False, True)]


HANDOVER = """
initialize PHASE = go
set MODE = ACTIVE {
  DEPLOY = true
} INACTIVE
set MODE = GO {
  MODE = ACTIVE
  PHASE = go
} WAIT
Behavior = BHV_ConstantDepth
{
  name = depth
  condition = MODE == ACTIVE
  duration = no-time-limit
  depth = 10
}
Behavior = BHV_Waypoint
{
  name = leg
  condition = MODE == GO
  endflag = PHASE = wait
  speed = 1.0
  radius = 3
  points = 0,10
}
Behavior = BHV_Timer
{
  name = wait_timer
  condition = MODE == WAIT
}
"""


def step_until(helm, nav, predicate, limit=200):
    posts = []
    for i in range(limit):
        out, course = helm.step(i * 0.5, nav)
        posts += out
        if predicate(out, course):
            return posts, course
        nav.y += 0.5
    raise AssertionError("never happened")


def test_a_mode_without_a_course_is_a_bhv_error_and_an_all_stop_as_phelmivp_posts_them():
    helm = Helm(BehaviorFile.parse(HANDOVER))
    helm.post("DEPLOY", "true")
    helm.post("MOOS_MANUAL_OVERRIDE", "false")
    nav = Nav(0.0, 0.0)
    posts, course = step_until(helm, nav, lambda out, _: ("PHASE", "wait") in out)
    # the iteration the leg ends in has only a depth: the helm holds the last course once...
    assert ("BHV_ERROR", "MissingDecVars:speed,course") in posts
    assert ("IVPHELM_ALLSTOP", "MissingDecVars:speed,course") in posts
    assert course is not None and course.owner == "leg"
    # ...then, in WAIT (a timer and a depth), it all-stops with the same error each iteration
    posts, course = helm.step(1000.0, nav)
    assert ("MODE", "ACTIVE:WAIT") in posts and course is None
    assert ("BHV_ERROR", "MissingDecVars:speed,course") in posts
    # with no objective function at all it is NothingToDo, with no BHV_ERROR
    no_depth = Helm(BehaviorFile.parse(HANDOVER.replace("condition = MODE == ACTIVE", "condition = MODE == GO")))
    no_depth.post("DEPLOY", "true")
    no_depth.post("MOOS_MANUAL_OVERRIDE", "false")
    no_depth.post("PHASE", "wait")
    posts, course = no_depth.step(0.0, Nav())
    assert ("IVPHELM_ALLSTOP", "NothingToDo") in posts and not [p for p in posts if p[0] == "BHV_ERROR"]


CONFIG = """
Behavior = BHV_Waypoint
{
  name = mower
  condition = GO = true
  updates = MOWER_UPDATE
  perpetual = true
  configflag = MOWER_CONFIGURED = $[BHVNAME]
  speed = 1.0
  points = 0,0
}
"""


def test_configflags_post_at_start_up_and_on_each_new_update_only():
    helm = Helm(BehaviorFile.parse(CONFIG))
    helm.post("MOOS_MANUAL_OVERRIDE", "false")
    assert ("MOWER_CONFIGURED", "mower") in helm.step(0.0, Nav())[0]
    helm.post("MOWER_UPDATE", "points = 5,5")
    assert ("MOWER_CONFIGURED", "mower") in helm.step(0.5, Nav())[0]
    helm.post("MOWER_UPDATE", "points = 5,5")  # identical: ignored, as pHelmIvP does
    assert ("MOWER_CONFIGURED", "mower") not in helm.step(1.0, Nav())[0]
    helm.post("MOWER_UPDATE", "points = 6,5")
    assert ("MOWER_CONFIGURED", "mower") in helm.step(1.5, Nav())[0]


@pytest.mark.parametrize("value, text", [(70.39, "70.39"), (0.0, "0"), (-0.0001, "0"), (140.0, "140"),
                                         (-2.5, "-2.5"), (1.23456, "1.235")])
def test_macro_numbers_as_phelmivp_writes_them(value, text):
    assert macro_number(value) == text


def test_deferred_initialize_keeps_what_the_db_already_holds(tmp_path):
    """initialize_ posts only variables the helm has no value of (HelmIvP phase 2): a restarted
    helm keeps the mission's state; a plain initialize overwrites."""
    bhv = tmp_path / "restart.bhv"
    bhv.write_text("initialize_ SEARCH_REQ = true, SURVEY_REQ = false\ninitialize_ MISSION = pending\n"
                   "initialize GAIN = 1\n")
    initialized = {"SEARCH_REQ", "SURVEY_REQ", "MISSION", "GAIN"}
    fresh = Helm(BehaviorFile.load(bhv))
    posts, _ = fresh.step(0.0, Nav())
    assert sorted(p for p in posts if p[0] in initialized) == sorted([("GAIN", 1.0), ("SEARCH_REQ", "true"), ("SURVEY_REQ", "false"),
                                    ("MISSION", "pending")])
    restarted = Helm(BehaviorFile.load(bhv))
    for name, value in (("SEARCH_REQ", "false"), ("SURVEY_REQ", "true"), ("GAIN", 3.0)):
        restarted.post(name, value)                  # the DB's answer to the registrations
    restarted.initialize_deferred()
    posts, _ = restarted.step(0.0, Nav())
    assert sorted(p for p in posts if p[0] in initialized) == sorted([("GAIN", 1.0), ("MISSION", "pending")])
    assert restarted.vars["SURVEY_REQ"] == "true" and restarted.vars["SEARCH_REQ"] == "false"


def test_a_constant_behaviour_needs_a_duration_as_in_phelmivp():
    """BHV_ConstantSpeed/Heading/Depth and BHV_MaintainHeading default to duration 0: without
    one they end at their first run (endflag); a waypoint has no time limit by default."""
    text = DRIVE.replace("  name = go\n  duration = no-time-limit\n", "  name = go\n  endflag = GO_ENDED = true\n")
    helm = Helm(BehaviorFile.parse(text))
    helm.post("MOOS_MANUAL_OVERRIDE", "false")
    posts, course = helm.step(0.0, Nav())
    assert ("GO_ENDED", "true") in posts and ("IVPHELM_ALLSTOP", "MissingDecVars:speed") in posts
    helm = Helm(BehaviorFile.parse(CONFIG.replace("condition = GO = true", "endflag = LEG_ENDED = true")))
    helm.post("MOOS_MANUAL_OVERRIDE", "false")
    posts = [p for t in range(20) for p in helm.step(t * 100.0, Nav(50.0, 50.0))[0]]
    assert ("LEG_ENDED", "true") not in posts
