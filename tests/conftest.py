"""Shared fixtures (where ../shared is, a MOOSDB per module or per test) and the marks' rule.

Marks are explicit: a module whose every test starts processes or sockets says
``pytestmark = pytest.mark.slow``, other modules mark those tests one by one. A test that starts
a subprocess or binds or connects a socket without the ``slow`` mark fails, naming what it did,
so ``pytest -m "not slow"`` (the quick run of the cores) stays free of them. ``long`` marks the
cases too long for the default run; ``.ci/run`` runs them separately (``pytest -m long``).
"""
from __future__ import annotations

import os
import socket
import sys
import threading
from pathlib import Path

import pytest

from auvplume.testing import MoosDB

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


@pytest.fixture(scope="module")
def db(request):
    """One MOOSDB for the module's tests; a module's ``MOOSDB_ARGS`` (a tuple) are its options."""
    with MoosDB(None, *getattr(request.module, "MOOSDB_ARGS", ())) as running:
        yield running


@pytest.fixture
def fresh_db():
    """A MOOSDB of the test's own: no variable an earlier test posted is there to be received."""
    with MoosDB() as running:
        yield running


def pytest_collection_modifyitems(config, items):
    """The ``long`` cases run only when asked for (``-m long``, or any -m naming it)."""
    if "long" in (config.option.markexpr or ""):
        return
    long = [item for item in items if item.get_closest_marker("long")]
    if long:
        config.hook.pytest_deselected(items=long)
        items[:] = [item for item in items if not item.get_closest_marker("long")]


# --- the slow mark's rule -------------------------------------------------------------------------

PROCESS_EVENTS = frozenset({"subprocess.Popen", "os.system", "os.posix_spawn", "os.exec", "os.fork"})
SOCKET_EVENTS = frozenset({"socket.bind", "socket.connect"})


class _Guard:
    """Records, while a test not marked ``slow`` runs, the processes and sockets it starts."""

    def __init__(self):
        self.test: str | None = None
        self.seen: list[str] = []
        sys.addaudithook(self.audit)   # audit hooks cannot be removed: inactive between tests

    def audit(self, event: str, args: tuple) -> None:
        if self.test is None:
            return
        if event in PROCESS_EVENTS:
            self.seen.append(f"{event} {args[0]!r}")
        elif event in SOCKET_EVENTS and getattr(args[0], "family", None) in (socket.AF_INET,
                                                                              socket.AF_INET6):
            self.seen.append(f"{event} {args[1]!r} (thread {threading.current_thread().name})")


_guard = _Guard()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    watched = item.get_closest_marker("slow") is None
    _guard.test, _guard.seen = (item.nodeid if watched else None), []
    try:
        return (yield)
    finally:
        _guard.test = None


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if _guard.test == item.nodeid and _guard.seen and report.when == "teardown" and report.passed:
        report.outcome = "failed"
        report.longrepr = (f"{item.nodeid} is not marked slow but started processes or sockets "
                           f"(mark it, or its module, pytest.mark.slow):\n  "
                           + "\n  ".join(dict.fromkeys(_guard.seen)))
    return report
