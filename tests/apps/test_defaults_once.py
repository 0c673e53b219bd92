"""Each default, bound and description of a library parameter is stated once, in its dataclass
(``auvplume.tunable``): the apps' tables and ``auvplume detect``'s options are made from it, and
no app types one again."""
from __future__ import annotations

import ast
import configparser
import dataclasses
import importlib
from pathlib import Path

import pytest

from auvplume.detection import DetectorConfig
from auvplume.detection.offline import DETECTOR_OPTIONS, build_parser
from auvplume.detection.tracking import TrackerConfig
from auvplume.formats import WaypointFormat
from auvplume.moos.interface import REQUIRED
from auvplume.ping360.device import Timeouts
from auvplume.ping360.link import LINK_KEYS, LinkConfig
from auvplume.ping360.scene import Plume, Scene
from auvplume.ping360.settings import SonarSettings
from auvplume.ping360.units import SonarMount
from auvplume.probmap import MapConfig, SourceConfig
from auvplume.sim.vehicle import VehicleLimits
from auvplume.tunable import tunables

from .test_every_app import APPS, app_class

LIBRARY = {cls.__name__: cls for cls in (SonarSettings, LinkConfig, DetectorConfig, SourceConfig,
                                         VehicleLimits, WaypointFormat, Timeouts, SonarMount, MapConfig,
                                         TrackerConfig, Plume, Scene)}
APPS_DIR = Path(__file__).resolve().parents[2] / "apps"


def generated(name: str):
    return [p for p in app_class(name).PARAMETERS if p.origin]


def origin_class(p):
    module, qualname = p.origin.split(":")
    cls_name, field = qualname.rsplit(".", 1)
    return getattr(importlib.import_module(module), cls_name), field


@pytest.mark.parametrize("name", APPS)
def test_generated_entries_are_their_fields(name):
    for p in generated(name):
        cls, field = origin_class(p)
        spec = tunables(cls)[field]
        assert (p.type, p.lo, p.hi, p.choices) == (spec.type, spec.lo, spec.hi, spec.choices), p.name
        assert p.description.startswith(spec.doc), p.name
        # iPing360Device's link keys default to "not given": Ping360.ini's value, else the field's
        assert p.default == spec.default or (name == "iPing360Device" and p.default is None), p.name


def library_keywords(path: Path) -> dict[str, str]:
    """``key -> Class.field`` for every ``Class(field=self.param("key"))`` of an app's source,
    Class a library dataclass: a parameter the shell hands over to the library by hand."""
    found = {}
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.Call):
            continue
        name = getattr(node.func, "id", None) or getattr(node.func, "attr", None)
        if name in LIBRARY:
            for kw in node.keywords:
                value = kw.value
                if (isinstance(value, ast.Call) and getattr(value.func, "attr", None) == "param"
                        and value.args and isinstance(value.args[0], ast.Constant)):
                    found[value.args[0].value] = f"{name}.{kw.arg}"
    return found


@pytest.mark.parametrize("name", APPS)
def test_no_app_types_a_library_default_again(name):
    """A parameter an app passes to a library dataclass is generated from that field."""
    params = {p.name: p for p in app_class(name).PARAMETERS}
    for key, origin in library_keywords(APPS_DIR / name / "app.py").items():
        cls_name, field = origin.split(".")
        if field not in tunables(LIBRARY[cls_name]):
            continue        # a field the library does not declare (Scene.seed: unseeded by default)
        wanted = dataclasses.replace(tunables(LIBRARY[cls_name])[field], name="")
        assert params[key].origin, f"{name}.{key} is typed again: make it params_from({origin})"
        source_cls, source_field = origin_class(params[key])   # the same declaration (same_as)
        assert dataclasses.replace(tunables(source_cls)[source_field], name="") == wanted, (name, key)


def test_the_check_finds_a_default_typed_twice(tmp_path):
    shell = tmp_path / "app.py"
    shell.write_text("x = SonarSettings(gain=self.param('gain'), range_m=self.param('range'))\n"
                     "y = dev.Timeouts(reply=self.param('reply'))\n")
    assert library_keywords(shell) == {"gain": "SonarSettings.gain", "range": "SonarSettings.range_m",
                                       "reply": "Timeouts.reply"}


def test_every_library_field_a_table_takes_is_declared_once():
    for name in APPS:
        for p in generated(name):
            assert p.default is not REQUIRED


def test_shipped_ini_states_the_link_defaults(repo_dir):
    parser = configparser.ConfigParser(interpolation=None)
    parser.read(repo_dir / "apps" / "iPing360Device" / "Ping360.ini")
    shipped = dict(parser.items("parameters"))
    defaults = tunables(LinkConfig)
    assert set(shipped) == set(LINK_KEYS)
    for key, value in shipped.items():
        if key != "port_type":
            assert value == str(defaults[key].default), key


def test_detect_options_are_the_detector_fields():
    args = build_parser().parse_args(["x.bin"])
    for flag, (field, _) in DETECTOR_OPTIONS.items():
        assert getattr(args, field) == getattr(DetectorConfig(), field), flag
    with pytest.raises(SystemExit):
        build_parser().parse_args(["x.bin", "--speed-of-sound", "1600"])


def test_one_sound_speed_and_range_for_the_sonar_and_the_detector():
    """pPlumeDetector accepts the sonar settings iPing360Device accepts (the thesis' table)."""
    from auvplume.apps.iPing360Device.app import INPUTS

    detector, sonar = tunables(DetectorConfig), tunables(SonarSettings)
    for field, suffix in (("speed_of_sound", "SPEED_OF_SOUND"), ("range_m", "RANGE")):
        assert (detector[field].lo, detector[field].hi) == (sonar[field].lo, sonar[field].hi)
        assert (INPUTS[suffix].lo, INPUTS[suffix].hi) == (sonar[field].lo, sonar[field].hi)
    assert (sonar["speed_of_sound"].lo, sonar["speed_of_sound"].hi) == (1450, 1550)


def test_the_waypoint_strings_have_one_precision():
    for name in ("pSurveyPlanner", "pProbMapper"):
        (p,) = [p for p in app_class(name).PARAMETERS if p.name == "waypoint_decimals"]
        assert p.origin.endswith(":WaypointFormat.decimals"), name


def test_the_simulators_share_one_seabed():
    """uSimAUV's NAV_ALTITUDE and uSimPing360's echoes come from the same water depth."""
    depths = [next(p for p in app_class(name).PARAMETERS if p.name == "water_depth")
              for name in ("uSimAUV", "uSimPing360")]
    assert {p.origin for p in depths} == {"auvplume.ping360.scene:Scene.water_depth"}
