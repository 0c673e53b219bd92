"""The helm stand-in flies the Scott Inlet .bhv: C.4's flags in C.4's order, to MISSION=complete."""
from pathlib import Path

from auvplume.moos.bhv import BehaviorFile
from auvplume.sim.helm import Helm, Nav
from auvplume.sim.vehicle import KinematicVehicle

BHV = Path(__file__).resolve().parents[2] / "missions/scott_inlet/scott_inlet.bhv"
SMALL = {"SEARCH_POINTS": "0,0 : 60,0", "SURVEY_WIDTH": "20", "SURVEY_HEIGHT": "20", "LANE_WIDTH": "10"}


def fly(planners, limit=4000.0, dt=0.5):
    """Run helm + vehicle; ``planners(name, value, helm)`` plays the apps' part."""
    helm = Helm(BehaviorFile.load(BHV, SMALL))
    vehicle = KinematicVehicle(Nav(0.0, -20.0))
    helm.post("DEPLOY", "true")
    helm.post("MOOS_MANUAL_OVERRIDE", "false")
    log, t = [], 0.0
    while t < limit and helm.vars.get("MISSION") != "complete":
        posts, course = helm.step(t, vehicle.nav)
        for name, value in posts:
            log.append((t, name, value))
            planners(name, value, helm)
        vehicle.step(dt, course and course.heading, course.speed if course else 0.0, helm.desired_depth)
        t += dt
    return log, helm


def first(log, name, value, start=0):
    return next(i for i, (_, n, v) in enumerate(log) if i >= start and n == name and v == value)


def test_full_mission_follows_appendix_c4():
    def planners(name, value, helm):
        if (name, value) == ("SEARCH_COMPLETE", "true"):
            helm.post("SURVEY_UPDATES", "polygon = 40,10 : 40,10")
            helm.post("SURVEY_REQ", "true")
        if (name, value) == ("SURVEY_COMPLETE", "true"):
            helm.post("FLUORESCENCE_WAYPOINTS", "polygon = 35,5 : 35,5")
            helm.post("SAMPLE_REQ", "true")

    log, helm = fly(planners)
    assert helm.vars["MISSION"] == "complete"
    order = [("MODE", "ACTIVE:SEARCH:SEARCH_WAYPOINT"), ("SEARCH_ACTIVE", "true"),
             ("SEARCH_BOWTIE_REQ", "true"), ("MODE", "ACTIVE:SEARCH:SEARCH_BOWTIE"),
             ("SEARCH_BOWTIE_REQ", "false"), ("SEARCH_WAYPOINT_COMPLETE", "true"),
             ("SEARCH_COMPLETE", "true"), ("MODE", "ACTIVE:SURVEY:SURVEY_WAYPOINT"),
             ("SURVEY_ACTIVE", "true"), ("SURVEY_LAWNMOWER_REQ", "true"),
             ("MODE", "ACTIVE:SURVEY:SURVEY_LAWNMOWER"), ("SURVEY_WAYPOINT_COMPLETE", "true"),
             ("SURVEY_COMPLETE", "true"), ("MODE", "ACTIVE:SAMPLE:SAMPLE_WAYPOINT"),
             ("SAMPLE_WAYPOINT_COMPLETE", "true"), ("MODE", "ACTIVE:SAMPLE:SAMPLE_BOWTIE"),
             ("WATER_SAMPLER_TRIGGER", 1.0), ("SAMPLE_BOWTIE_COMPLETE", "true"),
             ("SAMPLE_COMPLETE", "true"), ("RETURN_REQ", "true"), ("MODE", "ACTIVE:RETURN"),
             ("DEPLOY", "false"), ("MISSION", "complete")]
    position = 0
    for name, value in order:  # each flag appears after the one before it
        position = first(log, name, value, position)
    # the search bowtie is centred where the vehicle captured the waypoint
    bowtie = next(v for _, n, v in log if n == "SEARCH_BOWTIE_UPDATE")
    assert bowtie.startswith("points = format=bowtie, x=") and "$[" not in bowtie


def test_loiter_times_out_to_return_when_no_planner_answers():
    log, helm = fly(lambda *_: None, limit=2000.0)
    assert first(log, "MODE", "ACTIVE:LOITER") < first(log, "RETURN_REQ", "true")
    assert helm.vars["MISSION"] == "complete"


def test_manual_override_parks_the_helm():
    helm = Helm(BehaviorFile.load(BHV, SMALL))
    helm.post("DEPLOY", "true")
    helm.post("MOOS_MANUAL_OVERRIDE", "true")
    _, course = helm.step(0.0, Nav())
    assert course is None
