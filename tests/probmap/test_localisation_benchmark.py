"""benchmarks/localisation.py as a real process: the same figures on one worker process as on two,
static fields and the time-varying sea."""
from __future__ import annotations

import subprocess
import sys

import pytest

# two runs of the benchmark (minutes): with the long cases, outside the default run
pytestmark = [pytest.mark.slow, pytest.mark.long]

METHODS = ("cell map (baseline)", "PAH-only source", "fused PAH + sonar")


def _benchmark(repo_dir, *options: str) -> list[str]:
    """The lines benchmarks/localisation.py prints with ``options``."""
    result = subprocess.run([sys.executable, str(repo_dir / "benchmarks" / "localisation.py"), *options],
                            capture_output=True, text=True, timeout=600, check=True)
    return result.stdout.splitlines()


def _figures(repo_dir, jobs: int) -> list[str]:
    """The printed lines, the times left out (the run's duration, the seconds per estimate)."""
    lines = []
    for line in _benchmark(repo_dir, "--scenarios", "6", "--sea-scenarios", "4", "--jobs", str(jobs)):
        if "wall time" in line:
            line = line.split("wall time")[0].rsplit(";", 1)[0]
        elif line.startswith("seconds per estimate"):
            continue
        lines.append(line)
    return lines


def test_the_figures_do_not_depend_on_the_number_of_worker_processes(repo_dir):
    serial = _figures(repo_dir, 1)
    assert sum(method in line for line in serial for method in METHODS) >= 3 * 2
    assert any("the time-varying sea" in line for line in serial)
    assert any("sonar target alone" in line for line in serial)
    assert _figures(repo_dir, 2) == serial


def _sea_rows(repo_dir, *options: str) -> list[str]:
    """The verbose lines of three sea missions (no static fields), one worker."""
    lines = _benchmark(repo_dir, "--scenarios", "0", "--sea-scenarios", "3", "--jobs", "1", "--verbose", *options)
    return [line for line in lines if line[:3].strip().isdigit() and " sea-" in line]


def test_the_sea_can_be_the_particle_plume_written_apart_from_the_puffs(repo_dir):
    particles, puffs = _sea_rows(repo_dir, "--plume", "particles"), _sea_rows(repo_dir)
    assert len(particles) == 3
    # the same missions' kinds and strengths, read in another sea
    assert [row.split()[:3] for row in particles] == [row.split()[:3] for row in puffs]
    assert particles != puffs
