"""Every nsplug macro of a mission template is in its README's macro table (the sim mission's
may be in the vehicle's table: plume_sim.bhv includes scott_inlet.bhv)."""
import re
from pathlib import Path

import pytest

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
MACRO = re.compile(r"\$\((\w+)|^#ifn?def\s+(\w+)|^#define\s+(\w+)", re.MULTILINE)


def macros(path: Path) -> set[str]:
    return {next(g for g in m.groups() if g) for m in MACRO.finditer(path.read_text())}


def documented(*readmes: Path) -> set[str]:
    rows = [line for readme in readmes for line in readme.read_text().splitlines() if line.startswith("| `")]
    return {name for row in rows for name in re.findall(r"`(\w+)`", row.split("|")[1])}


@pytest.mark.parametrize("template", ["scott_inlet/scott_inlet.moos", "scott_inlet/scott_inlet.bhv",
                                      "sim/plume_sim.moos", "sim/plume_sim.bhv"])
def test_every_macro_is_documented(template):
    path = MISSIONS / template
    readmes = [path.parent / "README.md", MISSIONS / "scott_inlet/README.md"]
    missing = macros(path) - documented(*dict.fromkeys(readmes))
    assert not missing, f"{template}: {sorted(missing)} not in the README's macro table"
