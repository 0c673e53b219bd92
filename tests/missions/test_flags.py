"""The Scott Inlet mission is closed: every flag something reads, something writes, and back.

Readers and writers are the .bhv (conditions, updates, initialize lines, flags, modes), the four
auvplume apps (their interface tables, with the mission's SONAR prefix), and the vehicle's own
apps as missions/scott_inlet/README.md documents them.
"""
from pathlib import Path

import pytest

from auvplume.apps.iPing360Device.app import iPing360Device
from auvplume.apps.pNavXY.app import NavXY
from auvplume.apps.pPlumeDetector.app import PlumeDetector
from auvplume.apps.pProbMapper.app import ProbMapper
from auvplume.apps.pSurveyPlanner.app import SurveyPlanner
from auvplume.apps.uProcessWatch.app import UProcessWatch
from auvplume.moos.bhv import BehaviorFile
from auvplume.moos.mission import MissionFile

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
PREFIX = "SONAR_"
UVILUX = {f"UVILUX_{s}_{q}" for s in ("PAH", "CDOM")
          for q in ("FLUORESCENCE", "QUALITY_FLAG", "EHT", "VIN", "VREF", "TEMP")}
VEHICLE_WRITES = {  # README: what the vehicle's own apps must provide
    "pMoosCrossing": {"AUV_OVERRIDE_ALLOW", "AUV_BSD_CTRL", "NAV_LAT", "NAV_LONG", "NAV_SPEED",
                      "NAV_HEADING", "NAV_DEPTH", "NAV_ALTITUDE"} | UVILUX,
    "pBSDOverride": {"AUV_BSD_STATE", "MOOS_MANUAL_OVERRIDE", "DEPLOY"},
}
VEHICLE_READS = {"pMoosCrossing": {"WATER_SAMPLER_TRIGGER", "MISSION", "AUV_BSD_STATE"},
                 "pBSDOverride": {"AUV_OVERRIDE_ALLOW"},
                 "pHelmIvP": {"MOOS_MANUAL_OVERRIDE"}}  # the helm's own Park/Drive switch
# optional inputs for the operator (pMarineViewer buttons, uPokeDB), never needed by the mission
OPERATOR_COMMANDS = {"LAT_ORIGIN", "LONG_ORIGIN", "PLUME_DETECTOR_CSV_WRITE_CMD",
                     "SONAR_LOG_ENABLE", "SONAR_DEBUG_ENABLE", "DEPTH_UPDATE"}
# optional inputs the one-vehicle mission runs without: the other vehicles' confirmed plumes
# (pShare, missions/fleet) and a current estimate (a DVL's; uSimUviLux in simulation)
OPTIONAL_INPUTS = {"PEER_CONFIRMED_LIST", "WATER_CURRENT_X", "WATER_CURRENT_Y"}
# written for the operator and the logs only: the helm's mode and phase status, the count the
# planners attach to SURVEY_UPDATES (C.5.5 lists it; no behaviour needs it)
STATUS_ONLY = {"MODE", "SAMPLE_ACTIVE", "NUM_SURVEY_WAYPOINTS", "SEARCH_ACTIVE_TIME",
               # the safety nets' record of what happened (README "Safety nets")
               "SONAR_LOST", "FLUOR_LOST", "OPREGION_BREACH", "RETURN_REASON"}


def app_interfaces():
    apps = {}
    for cls in (iPing360Device, PlumeDetector, SurveyPlanner, ProbMapper, NavXY):
        names = lambda table: {v.name.replace("[PREFIX_]", PREFIX) for v in table}
        apps[cls.NAME] = (names(cls.SUBSCRIBES), names(cls.PUBLISHES))
    # uProcessWatch's dedicated postings: WATCH = NAME:VAR in the vehicle's mission
    watch = MissionFile.load(MISSIONS / "scott_inlet/scott_inlet.moos", {}).process_config("uProcessWatch")
    dedicated = {value.partition(":")[2].strip() for value in watch.get_all("watch") if ":" in value}
    apps[UProcessWatch.NAME] = (set(), {v.name for v in UProcessWatch.PUBLISHES if "<" not in v.name} | dedicated)
    return apps


@pytest.fixture(scope="module")
def bhv():
    return BehaviorFile.load(MISSIONS / "scott_inlet/scott_inlet.bhv", {})


def test_every_flag_read_is_written(bhv):
    apps = app_interfaces()
    written = bhv.variables_written() | set().union(*(pub for _, pub in apps.values())) \
        | set().union(*VEHICLE_WRITES.values())
    for reader, reads in [("scott_inlet.bhv", bhv.variables_read())] + \
            [(name, subs) for name, (subs, _) in apps.items()]:
        missing = reads - written - OPERATOR_COMMANDS - OPTIONAL_INPUTS
        assert not missing, f"{reader} reads {sorted(missing)}, which nothing writes"


def test_every_flag_written_is_read(bhv):
    apps = app_interfaces()
    read = bhv.variables_read() | set().union(*(subs for subs, _ in apps.values())) \
        | set().union(*VEHICLE_READS.values())
    unread = bhv.variables_written() - read - STATUS_ONLY
    assert not unread, f"scott_inlet.bhv writes {sorted(unread)}, which nothing reads"
    mission_outputs = {"SURVEY_UPDATES", "SURVEY_REQ", "GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "REFINE_UPDATES", "REFINE_REQ",
                       "FLUORESCENCE_WAYPOINTS", "SAMPLE_REQ", "RETURN_REQ", "PLUME_DETECTOR_CLUSTER_CENTERS_LIST",
                       "SONAR_PING_DATA"}
    for name, (_, publishes) in apps.items():
        unread = (publishes & mission_outputs) - read
        assert not unread, f"{name} writes {sorted(unread)}, which nothing reads"


def test_every_c4_flag_is_in_the_behaviours(bhv):
    c4 = {"SEARCH_REQ", "SEARCH_ACTIVE", "SEARCH_BOWTIE_REQ", "SEARCH_BOWTIE_UPDATE", "SEARCH_WAYPOINT_COMPLETE",
          "SEARCH_BOWTIE_COMPLETE", "SEARCH_COMPLETE", "SURVEY_REQ", "SURVEY_ACTIVE", "SURVEY_LAWNMOWER_REQ",
          "SURVEY_LAWNMOWER_UPDATE", "SURVEY_WAYPOINT_COMPLETE", "SURVEY_LAWNMOWER_COMPLETE", "SURVEY_COMPLETE",
          "SAMPLE_REQ", "SAMPLE_BOWTIE_REQ", "SAMPLE_BOWTIE_UPDATE", "SAMPLE_WAYPOINT_COMPLETE",
          "SAMPLE_BOWTIE_COMPLETE", "SAMPLE_COMPLETE", "WATER_SAMPLER_TRIGGER", "RETURN_REQ", "DEPLOY",
          "MOOS_MANUAL_OVERRIDE", "MISSION", "SURVEY_UPDATES", "FLUORESCENCE_WAYPOINTS"}
    assert c4 <= bhv.variables_read() | bhv.variables_written()
    modes = {entry.value for entry in bhv.modes} | {entry.else_value for entry in bhv.modes}
    assert {"ACTIVE", "INACTIVE", "SEARCH", "SEARCH_WAYPOINT", "SEARCH_BOWTIE", "SURVEY", "SURVEY_WAYPOINT",
            "SURVEY_LAWNMOWER", "SAMPLE", "SAMPLE_WAYPOINT", "SAMPLE_BOWTIE", "LOITER", "RETURN"} <= modes
    loiter = next(b for b in bhv.behaviors if b.type == "BHV_Loiter")
    assert ("endflag", "RETURN_REQ", "true") in loiter.flags() and float(loiter.get("duration")) > 0


@pytest.mark.parametrize("mission", ["scott_inlet/scott_inlet.moos", "sim/plume_sim.moos"])
def test_mission_files_configure_every_app_they_run(mission):
    parsed = MissionFile.load(MISSIONS / mission, {})
    runs = [value.split("@")[0].strip() for value in parsed.process_config("ANTLER").get_all("Run")]
    for program in ("MOOSDB", "pLogger", "iPing360Device", "pPlumeDetector", "pSurveyPlanner", "pProbMapper",
                    "uProcessWatch"):
        assert program in runs
    known = {cls.NAME: {p.name.lower() for p in cls.PARAMETERS} | {"apptick", "commstick"}
             for cls in (iPing360Device, PlumeDetector, SurveyPlanner, ProbMapper, NavXY, UProcessWatch)}
    for name, parameters in known.items():
        if name == "pNavXY" and "pNavXY" not in runs:
            continue  # the simulators give NAV_X/NAV_Y themselves
        keys = {key.lower() for key, _ in parsed.process_config(name).items()}
        assert keys and keys <= parameters, f"{mission}: {name} has unknown keys {sorted(keys - parameters)}"
    assert parsed.lat_origin is not None and parsed.long_origin is not None
