"""Shared fixtures: where ../shared is, and skipping cleanly when it is not beside the clone."""
from __future__ import annotations

import os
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


PROCESS_HELPERS = ("MoosDB", "Watcher", "run_process", "auvplume_command")


def pytest_collection_modifyitems(config, items):
    """Tests in a module that uses the process helpers of auvplume.testing (a MOOSDB, an app
    process, a MOOS client on a socket) are ``slow``: ``pytest -m "not slow"`` is the quick run
    of the cores (under a minute); the default run includes everything."""
    for item in items:
        module = getattr(item, "module", None)
        if module is not None and any(name in vars(module) for name in PROCESS_HELPERS):
            item.add_marker(pytest.mark.slow)
