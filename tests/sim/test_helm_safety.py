"""The helm stand-in's BHV_OpRegion and duration_reset watchdogs, as pHelmIvP 24.8 runs them
(BHV_OpRegion.cpp, IvPBehavior::checkForDurationReset), and the Scott Inlet mission's safety
nets built on them: a silent fluorometer or a lost planner ends in RETURN and MISSION=complete."""
from pathlib import Path

from auvplume.moos.bhv import BehaviorFile
from auvplume.sim.helm import Helm, Nav
from auvplume.sim.vehicle import KinematicVehicle

BHV = Path(__file__).resolve().parents[2] / "missions/scott_inlet/scott_inlet.bhv"
SMALL = {"SEARCH_POINTS": "0,0 : 60,0", "SURVEY_WIDTH": "20", "SURVEY_HEIGHT": "20", "LANE_WIDTH": "10"}

REGION = """
set MODE = ACTIVE {
  DEPLOY = true
} INACTIVE

Behavior = BHV_ConstantSpeed
{
  name = go
  condition = MODE == ACTIVE
  duration = no-time-limit
  speed = 1
}
Behavior = BHV_ConstantDepth
{
  name = depth
  condition = MODE == ACTIVE
  duration = no-time-limit
  depth = 30
}
Behavior = BHV_ConstantHeading
{
  name = east
  condition = MODE == ACTIVE
  duration = no-time-limit
  heading = 90
}
Behavior = BHV_OpRegion
{
  name = region
  condition = MODE == ACTIVE
  polygon = -10,-10 : 10,-10 : 10,10 : -10,10
  trigger_exit_time = 1
  max_depth = 40
  max_time = 100
  breached_poly_flag = BREACH = poly
  breached_poly_flag = RETURN_REQ = true
  breached_depth_flag = BREACH = depth
  breached_time_flag = BREACH = time
}
"""


def helm_for(text: str, tmp_path) -> Helm:
    path = tmp_path / "t.bhv"
    path.write_text(text)
    helm = Helm(BehaviorFile.load(path, {}))
    helm.post("DEPLOY", "true")
    helm.post("MOOS_MANUAL_OVERRIDE", "false")
    return helm


def run(helm: Helm, navs, dt=0.25):
    """Step through ``navs`` (one per iteration); the posts and courses of each."""
    out = []
    for i, nav in enumerate(navs):
        posts, course = helm.step(i * dt, nav)
        out.append((posts, course))
    return out


def test_out_of_the_polygon_longer_than_the_exit_time_halts_the_helm_once(tmp_path):
    helm = helm_for(REGION, tmp_path)
    # one wild fix (0.25 s) outside is ridden through; then out for good
    navs = [Nav(0, 0)] * 4 + [Nav(200, 0)] + [Nav(0, 0)] * 4 + [Nav(11, 0)] * 12
    steps = run(helm, navs)
    posts = [p for step, _ in steps for p in step]
    assert ("BREACH", "poly") in posts and posts.count(("RETURN_REQ", "true")) == 1
    errors = [v for n, v in posts if n == "BHV_ERROR"]
    assert errors[0] == "bhv_opregion: BHV_OpRegion Polygon containment failure:  x=11.0 y=0.0"
    first_error = next(i for i, (step, _) in enumerate(steps) if any(n == "BHV_ERROR" for n, _ in step))
    assert first_error == 9 + 4  # out at step 9, breached once out for the 1 s exit time
    assert all(course is not None for _, course in steps[:first_error])
    assert all(course is None for _, course in steps[first_error:])          # halted for good
    assert ("IVPHELM_ALLSTOP", "BehaviorError") in posts
    assert ("OPREG_ABSOLUTE_PERIM_DIST", 10.0) in posts


def test_depth_time_and_a_missing_altitude(tmp_path):
    helm = helm_for(REGION, tmp_path)
    steps = run(helm, [Nav(0, 0, depth=30)] * 2 + [Nav(0, 0, depth=41)])
    assert ("BREACH", "depth") in steps[-1][0] and steps[-1][1] is None
    assert ("BHV_ERROR", "bhv_opregion: OpRegion Depth failure: max:40 detected:41") in steps[-1][0]
    helm = helm_for(REGION, tmp_path)
    steps = run(helm, [Nav(0, 0)] * 3, dt=60.0)                               # 120 s > max_time 100
    assert ("BREACH", "time") in steps[-1][0] and ("OPREG_TIME_REMAINING", 40.0) in steps[1][0]
    helm = helm_for(REGION.replace("max_depth = 40", "min_altitude = 5"), tmp_path)
    posts, course = helm.step(0.0, Nav(0, 0))
    assert ("BHV_ERROR", "bhv_opregion: No ownship altitude in info_buffer.") in posts and course is None
    helm = helm_for(REGION.replace("max_depth = 40", "min_altitude = 5"), tmp_path)
    helm.post("NAV_ALTITUDE", 6.0)
    assert helm.step(0.0, Nav(0, 0))[1] is not None
    helm.post("NAV_ALTITUDE", 4.0)
    posts, course = helm.step(0.25, Nav(0, 0))
    assert course is None and any(v.startswith("bhv_opregion: OpRegion Altitude failure") for n, v in posts
                                  if n == "BHV_ERROR")


def test_a_non_convex_polygon_is_refused(tmp_path):
    helm = helm_for(REGION.replace("-10,-10 : 10,-10 : 10,10 : -10,10", "0,0 : 10,0 : 1,1 : 0,10"), tmp_path)
    assert any("not convex" in w for w in helm.warnings)


def test_a_duration_reset_without_a_value_makes_a_timer_a_watchdog(tmp_path):
    helm = helm_for(REGION + """
Behavior = BHV_Timer
{
  name = watchdog
  condition = MODE == ACTIVE
  duration = 2
  duration_reset = HEARTBEAT
  duration_idle_decay = false
  endflag = SILENT = true
}
""", tmp_path)
    fired = []
    for i in range(40):
        if i < 20:
            helm.post("HEARTBEAT", float(i))        # a number: any fresh post resets it
        posts, _ = helm.step(i * 0.25, Nav(0, 0))
        fired += [i for n, v in posts if n == "SILENT"]
    assert fired == [19 + 8]  # 2 s (8 iterations) after the last heartbeat, once


def fly(sensors, limit=4000.0, dt=0.5, planners_present=lambda t: True):
    """The Scott Inlet mission on the stand-in; ``sensors(t)`` says which still report."""
    helm = Helm(BehaviorFile.load(BHV, SMALL))
    vehicle = KinematicVehicle(Nav(0.0, -20.0))
    helm.post("DEPLOY", "true")
    helm.post("MOOS_MANUAL_OVERRIDE", "false")
    log, t, present = [], 0.0, None
    while t < limit and not (helm.vars.get("MISSION") == "complete" and helm.allstop == "ManualOverride"):
        helm.post("NAV_ALTITUDE", 60.0 - vehicle.nav.depth)
        if "pah" in sensors(t):
            helm.post("UVILUX_PAH_FLUORESCENCE", 1.0)
            helm.post("UVILUX_PAH_QUALITY_FLAG", 0.0)
        if "sonar" in sensors(t):
            helm.post("SONAR_TRANSMIT_ANGLE_GRADS", 200.0)
        if planners_present(t) != present:     # uProcessWatch posts on change
            present = planners_present(t)
            helm.post("PROB_MAPPER_PRESENT", "true" if present else "false")
        posts, course = helm.step(t, vehicle.nav)
        log += [(t, name, value) for name, value in posts]
        vehicle.step(dt, course and course.heading, course.speed if course else 0.0, helm.desired_depth)
        t += dt
    return log, helm


def test_a_silent_fluorometer_sends_the_mission_home(tmp_path):
    log, helm = fly(lambda t: {"sonar", "pah"} if t < 100 else {"sonar"})
    names = {(n, v): t for t, n, v in reversed(log)}
    assert names[("FLUOR_LOST", "true")] == 99.5 + 60        # FLUOR_TIMEOUT after the last reading
    assert names[("RETURN_REASON", "fluorometer_silent")] == 99.5 + 60
    assert ("MODE", "ACTIVE:RETURN") in names and helm.vars["MISSION"] == "complete"
    assert not [v for _, n, v in log if n == "BHV_ERROR"]


def test_sensors_still_starting_are_not_lost():
    log, helm = fly(lambda t: {"sonar", "pah"} if t > 150 else set(), limit=400)
    assert not [(n, v) for _, n, v in log if n in ("SONAR_LOST", "FLUOR_LOST") and v == "true"]


def test_a_lost_sonar_is_recorded_and_the_mission_goes_on():
    log, helm = fly(lambda t: {"sonar", "pah"} if t < 50 else {"pah"}, limit=400)
    assert ("SONAR_LOST", "true") in [(n, v) for _, n, v in log]
    assert not [v for _, n, v in log if n == "RETURN_REQ" and v == "true"]   # the search goes on


def test_a_planner_gone_longer_than_the_grace_sends_the_mission_home():
    # gone 40 s and back (a restart): the mission goes on; gone again past the 60 s in all: RETURN
    present = lambda t: not (30 <= t < 70 or t >= 200)
    log, helm = fly(lambda t: {"sonar", "pah"}, planners_present=present)
    reasons = [(t, v) for t, n, v in log if n == "RETURN_REASON"]
    # 39.5 s counted in the first absence (its first iteration starts the clock), 20.5 in the second
    assert reasons == [(220.5, "planner_lost")] and helm.vars["MISSION"] == "complete"


def test_a_halted_helm_runs_no_behaviour_after_the_op_region(tmp_path):
    """HelmEngine stops at a behaviour that is not OK: the flags of the ones after it never post."""
    helm = helm_for(REGION + """
Behavior = BHV_Timer
{
  name = later
  condition = MODE == ACTIVE
  duration = 2
  endflag = LATER = done
}
""", tmp_path)
    posts = [p for step, _ in run(helm, [Nav(0, 0)] + [Nav(50, 0)] * 12) for p in step]  # 3 s
    assert ("BREACH", "poly") in posts and ("LATER", "done") not in posts    # breached at 1.25 s
    helm = helm_for(REGION.replace("Behavior = BHV_OpRegion", "Behavior = BHV_Timer\n{\n  name = later\n"
                                   "  condition = MODE == ACTIVE\n  duration = 2\n  endflag = LATER = done\n}\n"
                                   "Behavior = BHV_OpRegion"), tmp_path)
    posts = [p for step, _ in run(helm, [Nav(0, 0)] + [Nav(50, 0)] * 12) for p in step]
    assert ("LATER", "done") in posts                                          # the ones before it run
