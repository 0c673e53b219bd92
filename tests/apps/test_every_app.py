"""What every app under apps/ shares: README tables equal to the code, an --example block whose
values are valid, one policy for unknown keys (a config warning, never an error) and one for
errors (the base's report_error/report_exception)."""
from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from auvplume.apps.conventions import StateVars
from auvplume.moos.interface import REQUIRED, read_params
from auvplume.moos.mission import MissionFile
from auvplume.moos.launcher import STAND_INS

APPS_DIR = Path(__file__).resolve().parents[2] / "apps"
APPS = sorted(p.parent.name for p in APPS_DIR.glob("*/app.py"))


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
    params = read_params(config, cls.PARAMETERS)          # a required one has its example value
    for p in cls.PARAMETERS:
        if p.default is not REQUIRED:
            assert params[p.name.lower()] == p.default, p.name
    assert not config.unused_keys()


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
        if name in STAND_INS:   # MOOS-IvP's own name: a console script would shadow the real one
            assert f'{name} = "' not in scripts, name
        else:
            assert f'{name} = "auvplume.apps.{name}.app:main"' in scripts, name


@pytest.mark.parametrize("name", APPS)
def test_errors_go_through_the_base(name):
    """No shell prints tracebacks or keeps its own last error: MOOSApp.report_exception and
    report_error do (and set the STATE/STATUS object's status and the last-error variable)."""
    tree = ast.parse((APPS_DIR / name / "app.py").read_text())
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))
                for alias in node.names} | {node.module for node in ast.walk(tree)
                                            if isinstance(node, ast.ImportFrom)}
    assert "traceback" not in imported and "print_exc" not in imported
    assigned = {target.attr for node in ast.walk(tree) if isinstance(node, (ast.Assign, ast.AnnAssign))
                for target in (node.targets if isinstance(node, ast.Assign) else [node.target])
                if isinstance(target, ast.Attribute)}
    assert not assigned & {"last_error", "flags"}, "use report_error / self.states"


@pytest.mark.parametrize("name", APPS)
def test_state_tables_are_generated(name):
    """An app with STATE/STATUS variables lists the four StateVars.variables entries."""
    cls = app_class(name)
    names = [v.name for v in cls.PUBLISHES]
    for prefixed in [n for n in names if n.endswith("_STATE_STRING")]:
        prefix = prefixed[:-len("_STATE_STRING")]
        module = importlib.import_module(cls.__module__)
        expected = StateVars.variables(prefix, module.STATES, module.STATUSES)
        assert [v for v in cls.PUBLISHES if v.name.startswith(prefix + "_STAT")] == expected
