"""The layout shows the architecture: nothing a user runs imports the test helpers."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow   # imports everything in a fresh interpreter

APPS = sorted(p.parent.name for p in (Path(__file__).resolve().parents[1] / "apps").glob("*/app.py"))


def test_the_demo_the_cli_and_the_apps_import_no_test_helper():
    modules = ["auvplume.demo", "auvplume.cli"] + [f"auvplume.apps.{name}.app" for name in APPS]
    code = "import importlib, sys\n" + "".join(f"importlib.import_module({m!r})\n" for m in modules) + \
        "print('auvplume.testing' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
