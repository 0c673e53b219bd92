"""``auvplume report LOG.alog [-o report.html]``: the dive's report as one self-contained HTML file.

``dive.load_dive`` reads the log (through the operator's page's ``MissionState``) and
``html.render`` writes the page: summary, timeline, map, sonar sweeps, pProbMapper's map, and
each app's status at the end with its warnings.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from auvplume.moos.mission import ConfigError

PROG = "auvplume report"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=(
        "Write a finished dive's report: one HTML file with everything inline (open it anywhere, "
        "attach it, print it). The mission file is the log's own copy (<log>._moos) unless given."))
    parser.add_argument("alog", type=Path, help="the mission's .alog")
    parser.add_argument("-o", "--output", type=Path, help="the report (default: the log's name with .html)")
    parser.add_argument("--mission", type=Path, help="the mission file (.moos) for the origin, warp and sonar mount")
    args = parser.parse_args(argv)
    from auvplume.report.dive import load_dive
    from auvplume.report.html import render

    try:
        dive = load_dive(args.alog, args.mission)
        out = args.output or args.alog.with_suffix(".html")
        out.write_text(render(dive), encoding="utf-8")
    except (OSError, ConfigError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    print(f"{PROG}: {out}")
    return 0
