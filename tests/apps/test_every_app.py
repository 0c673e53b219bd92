"""What every app under apps/ shares: README tables equal to the code, an --example block whose
values are valid, and one policy for unknown keys (a config warning, never an error)."""
from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from auvplume.moos.interface import REQUIRED, read_params
from auvplume.moos.mission import MissionFile

APPS = sorted(p.parent.name for p in (Path(__file__).resolve().parents[2] / "apps").glob("*/app.py"))


def app_class(name: str):
    module = importlib.import_module(f"auvplume.apps.{name}.app")
    (cls,) = [v for v in vars(module).values() if isinstance(v, type) and getattr(v, "NAME", None) == name]
    return cls


@pytest.mark.parametrize("name", APPS)
def test_readme_tables_are_the_code_tables(repo_dir, name):
    readme = (repo_dir / "apps" / name / "README.md").read_text()
    assert app_class(name).markdown_tables() in readme


@pytest.mark.parametrize("name", APPS)
def test_example_block_values_are_valid(name, tmp_path):
    cls = app_class(name)
    block = cls.example_text().split("ProcessConfig", 1)[1]
    mission = MissionFile.from_text("Community = x\nProcessConfig" + block, path=tmp_path / "example.moos")
    config = mission.process_config(name)
    params = read_params(config, [p for p in cls.PARAMETERS if p.default is not REQUIRED])
    for p in cls.PARAMETERS:
        if p.default is not REQUIRED:
            assert params[p.name.lower()] == p.default, p.name
    assert set(config.unused_keys()) <= {p.name for p in cls.PARAMETERS if p.default is REQUIRED}


@pytest.mark.parametrize("name", APPS)
def test_help_shows_every_parameter_with_its_bounds(name):
    cls = app_class(name)
    text = cls.help_text()
    for p in cls.PARAMETERS:
        assert p.name in text
        if p.lo is not None:
            assert f"{p.lo:g}" in text


def test_every_app_is_packaged_with_its_console_script(repo_dir):
    setup = (repo_dir / "setup.py").read_text()
    scripts = (repo_dir / "pyproject.toml").read_text()
    for name in APPS:
        assert f'"{name}"' in setup, name
        assert f'{name} = "auvplume.apps.{name}.app:main"' in scripts, name
