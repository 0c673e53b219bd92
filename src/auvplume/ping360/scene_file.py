"""Scene files for the Ping360 simulator: JSON or INI (docs/simulator.md) into a :class:`Scene`;
every unknown key, bad number or boolean is a SceneError naming it (and the file)."""
from __future__ import annotations

import configparser
import json
from dataclasses import fields
from pathlib import Path
from typing import Any, Sequence

from auvplume.formats import parse_bool
from auvplume.ping360.scene import _LISTS, FishSchool, Plume, Pose, Scene, SceneError, Track, Wall
from auvplume.ping360.units import SonarMount


_MOUNT_KEYS = {f.name for f in fields(SonarMount)}
# the lists of things in the water: scene key -> (class, INI section name, required keys)
_THINGS = {"plumes": (Plume, "plume", ("x", "y")),
           "schools": (FishSchool, "school", ("x", "y")),
           "walls": (Wall, "wall", ("x0", "y0", "x1", "y1"))}
_SCENE_KEYS = {f.name for f in fields(Scene)} - set(_LISTS) - {"mount", "track", "seed"}
_TRACK_KEYS = {"pose", "waypoints", "speed", "loop", "depth", "heading"}


def scene_from_dict(data: dict[str, Any], seed: int | None = None, source: str = "scene") -> Scene:
    """Build a Scene from the file format (see docs/simulator.md); unknown keys are errors."""
    try:
        if not isinstance(data, dict):
            raise SceneError("the top level must be an object/table")
        unknown = set(data) - _SCENE_KEYS - set(_LISTS) - {"mount", "track", "seed"}
        if unknown:
            raise SceneError(f"unknown key(s) {sorted(unknown)}")
        values = {k: _number(k, v) for k, v in data.items() if k in _SCENE_KEYS}
        mount = data.get("mount", {})
        _known(mount, _MOUNT_KEYS, "mount")
        values["mount"] = SonarMount(**{k: (_bool(k, v) if k == "clockwise" else _number(k, v))
                                   for k, v in mount.items()})
        for name, (cls, _, required) in _THINGS.items():
            values[name] = [_thing(cls, item, required, f"{name}[{i}]")
                            for i, item in enumerate(data.get(name, []))]
        values["track"] = _track(data.get("track", {}))
        file_seed = data.get("seed")
        values["seed"] = seed if seed is not None else (
            None if file_seed is None else int(_number("seed", file_seed)))
        return Scene(**values)
    except SceneError as exc:
        raise SceneError(f"{source}: {exc}") from None


def _thing(cls, table: Any, required: Sequence[str], where: str):
    """One plume, school or wall from its table of numbers (None kept: a plume's seabed)."""
    _known(table, {f.name for f in fields(cls)}, where)
    for key in required:
        if key not in table:
            raise SceneError(f"{where} needs '{key}'")
    try:
        return cls(**{k: (None if v is None else _number(k, v)) for k, v in table.items()})
    except SceneError as exc:
        raise SceneError(f"{where}.{exc}") from None


def _known(table: Any, keys: set[str], where: str) -> None:
    if not isinstance(table, dict):
        raise SceneError(f"{where} must be an object/table")
    unknown = set(table) - keys
    if unknown:
        raise SceneError(f"unknown key(s) {sorted(unknown)} in {where}")


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool):
        raise SceneError(f"{key} = {value!r} is not a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise SceneError(f"{key} = {value!r} is not a number") from None


def _bool(key: str, value: Any) -> bool:
    flag = parse_bool(value)
    if flag is None:
        raise SceneError(f"{key} = {value!r} is not a boolean")
    return flag


def _track(data: Any) -> Track:
    _known(data, _TRACK_KEYS, "track")
    pose = data.get("pose", [0.0, 0.0, 0.0, 20.0])
    if isinstance(pose, str):
        pose = [p for p in pose.replace(",", " ").split()]
    if len(pose) != 4:
        raise SceneError(f"track.pose = {pose!r} needs 4 values: x, y, heading, depth")
    x, y, heading, depth = (_number("track.pose", v) for v in pose)
    heading = _number("track.heading", data.get("heading", heading))
    depth = _number("track.depth", data.get("depth", depth))
    waypoints = data.get("waypoints", [])
    if isinstance(waypoints, str):
        waypoints = parse_waypoints(waypoints)
    points = []
    for point in waypoints:
        if len(point) != 2:
            raise SceneError(f"track.waypoints: {point!r} is not an x, y pair")
        points.append((_number("track.waypoints", point[0]), _number("track.waypoints", point[1])))
    return Track(pose=Pose(x, y, heading, depth), waypoints=tuple(points),
                 speed=_number("track.speed", data.get("speed", 1.5)),
                 loop=_bool("track.loop", data.get("loop", True)))


def parse_waypoints(text: str) -> list[tuple[float, float]]:
    """``"0,0 ; 0,100 ; 20,100"`` (pairs separated by ';' or whitespace) -> [(x, y), ...]."""
    points = []
    for item in text.replace(";", " ").split():
        parts = item.split(",")
        if len(parts) != 2:
            raise SceneError(f"waypoint {item!r} is not 'x,y'")
        points.append((_number("waypoint", parts[0]), _number("waypoint", parts[1])))
    return points


def _ini_to_dict(text: str, source: str) -> dict[str, Any]:
    parser = configparser.ConfigParser(inline_comment_prefixes=("#",))
    parser.optionxform = str
    try:
        parser.read_string(text, source)
    except configparser.Error as exc:
        raise SceneError(f"{source}: {exc}") from None
    data: dict[str, Any] = {}
    sections = {section: key for key, (_, section, _) in _THINGS.items()}
    for section in parser.sections():
        values = dict(parser[section])
        name = section.strip().lower()
        kind = name.split()[0] if name else ""
        if name == "scene":
            data.update(values)
        elif name in ("mount", "track"):
            data[name] = values
        elif kind in sections:
            data.setdefault(sections[kind], []).append(
                {k: (None if v.strip().lower() == "seabed" else v) for k, v in values.items()})
        else:
            raise SceneError(f"{source}: unknown section [{section}]")
    return data


def load_scene(path: str | Path, seed: int | None = None) -> Scene:
    """Read a scene from JSON (``.json``) or INI (anything else). ``seed`` overrides the file's."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SceneError(f"cannot read scene file {path}: {exc.strerror}") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SceneError(f"{path}: not valid JSON: {exc}") from None
    else:
        data = _ini_to_dict(text, str(path))
    return scene_from_dict(data, seed=seed, source=str(path))
