"""docs/DESIGN.md names only what exists: every module path and dotted name in backquotes
imports, and every file its layout lists is in the tree."""
from __future__ import annotations

import importlib
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DESIGN = (REPO / "docs" / "DESIGN.md").read_text()


def resolve(dotted: str):
    """The object a dotted name names: the longest importable module, then attributes."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            thing = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attribute in parts[cut:]:
            thing = getattr(thing, attribute)
        return thing
    raise ImportError(dotted)


def test_every_dotted_name_exists():
    names = sorted(set(re.findall(r"`(auvplume(?:\.\w+)+)", DESIGN)))
    assert len(names) > 30
    missing = []
    for name in names:
        try:
            resolve(name)
        except (ImportError, AttributeError):
            missing.append(name)
    assert missing == []


def test_every_file_of_the_layout_exists():
    layout = DESIGN.split("## Layout", 1)[1].split("```", 2)[1]
    files = set(re.findall(r"[\w/.<>]+\.(?:py|pyx|md)\b", layout))
    paths = [p for top in ("src", "apps", "tests", "docs", "missions", "benchmarks") for p in (REPO / top).rglob("*.*")]
    tree = {p.name for p in paths} | {str(p.relative_to(REPO)) for p in paths}
    missing = [f for f in sorted(files) if "<" not in f and f not in tree and f.split("/")[-1] not in tree]
    assert len(files) > 40 and missing == []
