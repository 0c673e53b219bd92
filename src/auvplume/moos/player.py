"""``auvplume replay LOG.alog``: uPlayback without the GUI.

Every entry of the log is published into a MOOSDB under the source it was logged with (the
client fakes the source, as uPlayback's ``FakeSource(true)``), in time order, at the logged
times scaled by ``--warp`` (``--warp 0``: as fast as the DB takes it, with flow control so the
client's outbox never overflows). Binary entries are read from the ``.blog`` next to the log.
``PLAYBACK_DB_TIME`` (LOGSTART + the playback clock, source ``uPlayback``) is posted with each
batch, as uPlayback does. A tqdm progress bar shows on a terminal.

uPlayback's lossy behaviours (moos-ivp-formats.md §2.1) and what this player does instead:

* types: uPlayback turns every numeric-looking value into a double; here a value keeps the type
  the log records (``MarkDataType`` marks when present, else pLogger's column padding, see
  :mod:`auvplume.moos.alog`), so a string ``"12"`` logged as a string is replayed as a string;
* the trailing blank pLogger appends to strings is removed (uPlayback re-publishes it);
* empty strings, negative-time lines (stamped before the logger started) and multi-line
  strings are replayed (uPlayback drops them);
* equal times keep file order (uPlayback's sort is unstable);
* the logged ``src:aux@community`` is split back into source, aux source and community instead
  of being published as one literal source name;
* each message is stamped with its scheduled time, ``replay start + (t - t_start) / warp``
  in MOOS seconds (warp 0: the log's own spacing), not with the moment its line was parsed, so
  time differences between replayed messages are exactly the logged ones.

``--exclude-source`` does what unticking a source in uPlayback does. ``--order uplayback``
reproduces what the stock uPlayback does to order and stamps instead (:func:`uplayback_order`),
so its effect on an app can be tried without the GUI; binaries are still replayed (the stock
uPlayback drops them all: it looks for ``File=`` only at the start of the value or after a
comma, and pLogger writes ``<MOOS_BINARY>File=...``).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time as _time
from functools import partial
from pathlib import Path

from auvplume.moos import console
# The embedded client, whatever AUVPLUME_MOOS says: faking sources needs its extensions
# (make_message, fake_source, post, server_request), and it talks to a real MOOSDB as well.
from auvplume.moos import client as pymoos
from auvplume.moos.alog import LogEntry, read_alog

PROG = "auvplume replay"
OUTBOX_HIGH_WATER = 512         # messages queued in the client before the player waits
PLAYBACK_TIME_PERIOD = 0.01     # s of wall time between PLAYBACK_DB_TIME posts (uPlayback's tick)


say = partial(console.say, prog=PROG)


def split_source(logged: str) -> tuple[str, str, str]:
    """``src:aux@community`` -> (src, aux, community); aux may itself contain ':'."""
    body, _, community = logged.partition("@")
    src, _, aux = body.partition(":")
    return src, aux, community


def uplayback_order(entries: list[LogEntry], warp: float, tick: float = PLAYBACK_TIME_PERIOD):
    """(delay, entry) in the order and with the stamps the stock uPlayback gives ``entries``.

    uPlayback posts one batch per ``tick`` of wall time: the entries logged in that tick's
    ``warp * tick`` seconds of log time, newest first, every one stamped with the moment of
    posting (``delay``: wall seconds from the start), not with its logged time.

    >>> log = [LogEntry(t, "X", "src", t) for t in (0.0, 0.004, 0.012)]
    >>> [(round(delay, 3), e.time) for delay, e in uplayback_order(log, warp=1.0)]
    [(0.01, 0.004), (0.01, 0.0), (0.02, 0.012)]
    """
    if not entries:
        return
    if warp <= 0:
        raise ValueError(f"warp must be positive, got {warp!r}")
    t_start = entries[0].time
    batch, batch_tick = [], 0
    for entry in entries:
        index = int((entry.time - t_start) // (warp * tick))
        if index != batch_tick and batch:
            yield from (((batch_tick + 1) * tick, e) for e in reversed(batch))
            batch = []
        batch_tick = index
        batch.append(entry)
    yield from (((batch_tick + 1) * tick, e) for e in reversed(batch))


def select(entries: list[LogEntry], start: float | None, end: float | None,
           exclude_sources: set[str], only_vars: set[str] | None) -> list[LogEntry]:
    chosen = []
    for e in sorted(entries, key=lambda e: e.time):
        if start is not None and e.time < start or end is not None and e.time > end:
            continue
        if e.src in exclude_sources or e.source in exclude_sources:
            continue
        if only_vars is not None and e.name not in only_vars:
            continue
        chosen.append(e)
    return chosen


class Player:
    def __init__(self, entries: list[LogEntry], logstart: float, warp: float, host: str, port: int,
                 name: str, progress: bool | None, order: str = "logged"):
        self.entries = entries
        self.order = order
        self.logstart = logstart
        self.warp = warp
        self.host, self.port, self.name = host, port, name
        self.progress = progress
        self.stop = threading.Event()
        self.comms = pymoos.comms()
        self.comms.set_on_connect_callback(lambda: True)
        self.comms.fake_source(True)
        self.published = 0

    def _wait_room(self) -> None:
        while self.comms.get_number_of_unsent_messages() > OUTBOX_HIGH_WATER and not self.stop.is_set():
            _time.sleep(0.0005)
        while not self.comms.is_connected() and not self.stop.is_set():
            say("lost the MOOSDB; waiting to reconnect (messages queued meanwhile may be lost)")
            self.comms.wait_until_connected(1000)

    def _send(self, entry: LogEntry, stamp: float) -> None:
        src, aux, community = split_source(entry.source)
        msg = pymoos.make_message(entry.name, entry.value, source=src, source_aux=aux,
                                  community=community, time=stamp)
        self._wait_room()
        if self.comms.post(msg):
            self.published += 1

    def _post_playback_time(self, log_time: float, stamp: float) -> None:
        msg = pymoos.make_message("PLAYBACK_DB_TIME", self.logstart + log_time, source=self.name, time=stamp)
        self.comms.post(msg)

    def run(self) -> int:
        from tqdm import tqdm

        self.comms.run(self.host, self.port, self.name)
        if not self.comms.wait_until_connected(10000):
            say(f"no MOOSDB at {self.host}:{self.port}")
            self.comms.close()
            return 1
        sent_before = self.comms.get_number_messages_sent()
        bar = tqdm(total=len(self.entries), unit="msg", desc="replay", disable=None if self.progress is None
                   else not self.progress, file=sys.stderr)
        t_start = self.entries[0].time if self.entries else 0.0
        scale = 1.0 / self.warp if self.warp > 0 else 1.0
        if self.order == "uplayback":
            schedule = uplayback_order(self.entries, self.warp)
        else:
            schedule = (((entry.time - t_start) * scale, entry) for entry in self.entries)
        moos_start = pymoos.time()
        wall_start = _time.monotonic()
        moos_warp = pymoos.get_moos_timewarp()
        last_clock_post = -1.0
        playback_posts = 0
        try:
            for offset, entry in schedule:
                if self.stop.is_set():
                    break
                if self.warp > 0:
                    delay = offset - (_time.monotonic() - wall_start)
                    if delay > 0 and self.stop.wait(delay):
                        break
                stamp = moos_start + offset * moos_warp
                now = _time.monotonic()
                if now - last_clock_post >= PLAYBACK_TIME_PERIOD:
                    last_clock_post = now
                    self._post_playback_time(entry.time, stamp)
                    playback_posts += 1
                self._send(entry, stamp)
                bar.update(1)
            if self.entries and not self.stop.is_set():
                self._post_playback_time(self.entries[-1].time, moos_start + (self.entries[-1].time - t_start)
                                         * scale * moos_warp)
                playback_posts += 1
            self._drain(sent_before + self.published + playback_posts)
        finally:
            bar.close()
            self.comms.close()
        elapsed = _time.monotonic() - wall_start
        say(f"published {self.published} of {len(self.entries)} entries in {elapsed:.2f} s")
        return 0 if self.published == len(self.entries) else 1

    def _drain(self, expected_sent: int, timeout: float = 30.0) -> None:
        """Wait until the DB has processed everything we sent.

        Written to the socket is not enough: closing a socket the DB has not read to the end
        can reset the connection and lose the tail. A server request is answered only after
        the DB has handled every message sent before it on the same connection."""
        deadline = _time.monotonic() + timeout
        while _time.monotonic() < deadline and not self.stop.is_set():
            if self.comms.get_number_of_unsent_messages() == 0 and \
                    self.comms.get_number_messages_sent() >= expected_sent:
                break
            _time.sleep(0.01)
        if self.stop.is_set():
            return
        if not self.comms.server_request("VAR_SUMMARY", max(1.0, deadline - _time.monotonic())):
            say("warning: the MOOSDB did not confirm the end of the replay; the last messages may be lost")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=(
        "Publish the entries of a pLogger .alog (binary ones from its .blog) into a MOOSDB under "
        "their logged sources, at the logged times scaled by --warp."))
    p.add_argument("alog", help="the .alog to replay")
    p.add_argument("--warp", type=float, default=1.0, help="playback speed (default 1; 0 = as fast as possible)")
    p.add_argument("--start", type=float, help="first log time to replay (seconds, as in the log's time column)")
    p.add_argument("--end", type=float, help="last log time to replay")
    p.add_argument("--host", default="localhost", help="MOOSDB host (default localhost)")
    p.add_argument("--port", type=int, default=9000, help="MOOSDB port (default 9000)")
    p.add_argument("--name", default="uPlayback", help="MOOS name of the player (default uPlayback)")
    p.add_argument("--exclude-source", nargs="+", default=[], metavar="SRC",
                   help="do not replay entries from these sources (apps you run live)")
    p.add_argument("--vars", nargs="+", metavar="VAR", help="replay only these variables")
    p.add_argument("--order", choices=("logged", "uplayback"), default="logged",
                   help="logged (default): in time order, each stamped with its logged time; "
                        "uplayback: as the stock uPlayback, one batch per 10 ms tick, newest first, "
                        "stamped when posted")
    p.add_argument("--blog", help="the .blog to read binary entries from (default: the one the log names)")
    progress = p.add_mutually_exclusive_group()
    progress.add_argument("--progress", dest="progress", action="store_true", default=None,
                          help="always show the progress bar")
    progress.add_argument("--no-progress", dest="progress", action="store_false",
                          help="never show the progress bar (default: only on a terminal)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.warp < 0:
        print(f"{PROG}: --warp must be >= 0", file=sys.stderr)
        return 2
    if args.order == "uplayback" and args.warp == 0:
        print(f"{PROG}: --order uplayback needs a --warp above 0", file=sys.stderr)
        return 2
    if args.start is not None and args.end is not None and args.end < args.start:
        print(f"{PROG}: --end is before --start", file=sys.stderr)
        return 2
    try:
        log = read_alog(Path(args.alog), blog=args.blog)
    except OSError as err:
        print(f"{PROG}: cannot read {args.alog}: {err.strerror or err}", file=sys.stderr)
        return 2
    if log.logstart is None:
        say(f"warning: {args.alog} has no LOGSTART; PLAYBACK_DB_TIME counts from 0")
    entries = select(log.entries, args.start, args.end, set(args.exclude_source),
                     set(args.vars) if args.vars else None)
    if not entries:
        say("nothing to replay")
        return 0
    player = Player(entries, log.logstart or 0.0, args.warp, args.host, args.port, args.name, args.progress,
                    args.order)

    def on_signal(signum, _frame):
        player.stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        code = player.run()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if player.stop.is_set():
        say("stopped before the end of the log")
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
