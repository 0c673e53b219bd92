"""The one way auvplume's MOOS tools (launcher, logger, player, MOOSDB) talk to the operator.

>>> import sys; sys.stderr = sys.stdout   # (so that the doctest sees it)
>>> say("logging to x.alog", "pLogger")
[pLogger] logging to x.alog
>>> sys.stderr = sys.__stderr__
"""
from __future__ import annotations

import sys


def say(text: str, prog: str = "", *, stdout: bool = False) -> None:
    """One line, ``[prog] text`` (just ``text`` without a prog), on stderr (stdout for a
    server's banner), flushed at once so that it interleaves with the children's output."""
    print(f"[{prog}] {text}" if prog else text, file=sys.stdout if stdout else sys.stderr, flush=True)
