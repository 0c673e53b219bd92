"""Every mission template expands, from the nsplug command lines its README gives, to the
expected files in tests/missions/expected (byte for byte what MOOS-IvP 24.8's nsplug writes), through
`auvplume nsplug` and, when a build is on PATH or in AUVPLUME_MOOS_BIN, the real nsplug.

After editing a mission template, ``python tests/missions/test_nsplug_missions.py`` writes the
expected files anew (review the diff: it is the change the vehicle will see)."""
from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from auvplume.testing import moos_ivp_program

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
EXPECTED = Path(__file__).resolve().parent / "expected"


def readme_commands():
    """(folder, nsplug arguments) for each `nsplug ...` line of a missions/*/README.md code block."""
    for readme in sorted(MISSIONS.glob("*/README.md")):
        in_code = False
        for line in readme.read_text().splitlines():
            if line.startswith("```"):
                in_code = not in_code
            elif in_code and line.startswith("nsplug "):
                yield readme.parent, shlex.split(line.split("#")[0])[1:]


COMMANDS = list(readme_commands())


def expand(program: list[str], folder: Path, args: list[str], out: Path) -> bytes:
    """Run ``program`` as the README says, in the mission's folder, writing to ``out``."""
    infile, _, *rest = args
    subprocess.run([*program, infile, str(out), *rest], cwd=folder, check=True, capture_output=True,
                   timeout=60, stdin=subprocess.DEVNULL)
    return out.read_bytes()


def test_the_readmes_expand_every_mission_template():
    expanded = {(folder / args[0]).resolve() for folder, args in COMMANDS}
    templates = {p.resolve() for p in MISSIONS.glob("*/*") if p.suffix in (".moos", ".bhv")}
    assert templates <= expanded, f"no README command expands {sorted(map(str, templates - expanded))}"


@pytest.mark.parametrize("folder, args", COMMANDS, ids=[f"{f.name}/{a[1]}" for f, a in COMMANDS])
@pytest.mark.slow
def test_auvplume_nsplug_gives_the_expected_expansion(folder, args, tmp_path):
    got = expand([sys.executable, "-m", "auvplume", "nsplug"], folder, args, tmp_path / args[1])
    assert got == (EXPECTED / folder.name / args[1]).read_bytes(), \
        "expansion changed: rerun `python tests/missions/test_nsplug_missions.py` and review the diff"


@pytest.mark.slow
@pytest.mark.skipif(moos_ivp_program("nsplug") is None,
                    reason="MOOS-IvP's nsplug is not on PATH or in AUVPLUME_MOOS_BIN")
@pytest.mark.parametrize("folder, args", COMMANDS, ids=[f"{f.name}/{a[1]}" for f, a in COMMANDS])
def test_the_real_nsplug_gives_the_expected_expansion(folder, args, tmp_path):
    got = expand([moos_ivp_program("nsplug")], folder, args, tmp_path / args[1])
    assert got == (EXPECTED / folder.name / args[1]).read_bytes()


if __name__ == "__main__":
    for folder, args in COMMANDS:
        (EXPECTED / folder.name).mkdir(parents=True, exist_ok=True)
        expand([sys.executable, "-m", "auvplume", "nsplug"], folder, args, EXPECTED / folder.name / args[1])
