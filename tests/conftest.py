"""Shared fixtures: where ../shared is, and skipping cleanly when it is not beside the clone."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("AUVPLUME_SHARED", REPO.parent / "shared"))


@pytest.fixture(scope="session")
def repo_dir() -> Path:
    return REPO


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The read-only reference data beside the repository (never copied into it)."""
    if not SHARED.is_dir():
        pytest.skip(f"reference data not found at {SHARED}")
    return SHARED


@pytest.fixture
def shared_file(shared_dir):
    """shared_file('data/ping360/...') -> Path, skipping when that file is absent."""

    def find(relative: str) -> Path:
        path = shared_dir / relative
        if not path.exists():
            pytest.skip(f"{relative} not found in {shared_dir}")
        return path

    return find


PROCESS_HELPERS = ("MoosDB", "Watcher", "run_process", "auvplume_command", "subprocess")
FUZZING = ("given",)   # hypothesis


def _is_slow_module(module) -> bool:
    names = vars(module)
    return any(name in names for name in PROCESS_HELPERS + FUZZING)


def pytest_collection_modifyitems(config, items):
    """Tests that start processes or servers (a MOOSDB, an app, ``auvplume ...``, a MOOS client
    on a socket), directly or through a fixture, and the fuzz tests are ``slow``:
    ``pytest -m "not slow"`` is the quick run of the cores; the default run includes everything."""
    for item in items:
        modules = [getattr(item, "module", None)]
        for definitions in getattr(item, "_fixtureinfo").name2fixturedefs.values():
            modules += [sys.modules.get(d.func.__module__) for d in definitions]
        if any(m is not None and _is_slow_module(m) for m in modules):
            item.add_marker(pytest.mark.slow)
