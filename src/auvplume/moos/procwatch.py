"""uProcessWatch's bookkeeping (MOOS-IvP 24.8 ``ProcessWatch.cpp``), without MOOS.

Which processes are watched: those named by ``WATCH`` (``NAME``, a prefix ``NAME*``, or
``NAME:VAR``, which also posts ``VAR = true/false`` as NAME comes and goes), plus, with
``WATCH_ALL`` (``true``: both, ``antler``, ``dbclients``, ``false``: neither), every ``Run``
line of the ANTLER block (its ``~`` alias, never MOOSDB or uProcessWatch) and every client the
DB names in ``DB_CLIENTS``; a name ``NOWATCH`` excludes (``NAME`` or ``NAME*``) is not added
unless ``WATCH`` names it. A watched process missing from ``DB_CLIENTS`` is reported gone only
once the watcher has run ``NOTED_GONE_WAIT`` real seconds (the others may still be starting);
one that posted ``EXITED_NORMALLY = NAME`` is excused instead.

Outputs, as the real app posts them: ``PROC_WATCH_SUMMARY`` ("All Present" or "AWOL: a,b") and
``PROC_WATCH_ALL_OK`` when the summary changes (and every ``summary_wait`` real seconds when that
is not negative), then the ``NAME:VAR`` postings of processes whose presence changed and
``PROC_WATCH_FULL_SUMMARY`` ("name(here/gone),..."); ``PROC_WATCH_EVENT`` for each process
noted present, resurrected, missing or excused. ``post_mapping = VAR,NEWVAR`` renames the
summary, event and full-summary variables.
"""
from __future__ import annotations

from dataclasses import dataclass, field

NOTED_GONE_WAIT = 10.0     # real s after start-up before a missing process counts as gone
ALL_PRESENT = "All Present"
SELF = "uProcessWatch"


class WatchConfigError(ValueError):
    """A WATCH/NOWATCH/WATCH_ALL/ALLOW_RETRACTIONS value the real app would warn about."""


def _names(text: str) -> list[str]:
    return [name.strip() for name in text.split(",") if name.strip()]


@dataclass
class _Pattern:
    name: str
    prefix: bool

    def matches(self, proc: str) -> bool:
        return proc == self.name or (self.prefix and proc.startswith(self.name))


def antler_names(run_values: list[str]) -> list[str]:
    """The MOOS names of the ANTLER block's ``Run`` values (alias after ``~``), as
    ``populateAntlerList`` reads them: never MOOSDB or uProcessWatch itself."""
    names = []
    for value in run_values:
        app, _, options = value.partition("@")
        alias = options.partition("~")[2].strip() if "~" in options else ""
        name = alias or app.strip()
        if name and name != SELF and not name.startswith("MOOSDB"):
            names.append(name)
    return names


@dataclass
class ProcessWatch:
    watch_all_antler: bool = True
    watch_all_db: bool = True
    allow_retractions: float = -1.0     # < 0: always; else only within this many real s of a summary
    summary_wait: float = -1.0          # < 0: the summary is posted on change only
    post_mapping: dict[str, str] = field(default_factory=dict)
    watch_list: list[str] = field(default_factory=list)
    alive: dict[str, bool] = field(default_factory=dict)
    noted_here: dict[str, int] = field(default_factory=dict)
    noted_gone: dict[str, int] = field(default_factory=dict)
    excused: set[str] = field(default_factory=set)
    summary: str = ""
    warnings: list[str] = field(default_factory=list)     # run warnings now standing
    _include: list[_Pattern] = field(default_factory=list)
    _exclude: list[_Pattern] = field(default_factory=list)
    _proc_post: dict[str, str] = field(default_factory=dict)
    _alive_prev: dict[str, bool] = field(default_factory=dict)
    _db_clients: list[str] = field(default_factory=list)
    _changed: bool = False
    _last_post: float | None = None
    _outbox: list[tuple[str, str]] = field(default_factory=list)

    # -- configuration ---------------------------------------------------------------------
    def set_watch_all(self, value: str) -> None:
        modes = {"true": (True, True), "false": (False, False), "antler": (True, False),
                 "dbclients": (False, True), "db_clients": (False, True)}
        if value.lower() not in modes:
            raise WatchConfigError(f"Invalid WATCH_ALL value: {value}")
        self.watch_all_antler, self.watch_all_db = modes[value.lower()]

    def set_allow_retractions(self, value: str) -> None:
        lowered = value.lower()
        if lowered in ("true", "false"):
            self.allow_retractions = -1.0 if lowered == "true" else 0.0
            return
        try:
            self.allow_retractions = float(value)
        except ValueError:
            raise WatchConfigError("Param ALLOW_RETRACTIONS must be Boolean or numerical") from None

    def add_post_mapping(self, value: str) -> None:
        left, _, right = value.partition(",")
        if right.strip() and not any(c.isspace() for c in right.strip()):
            self.post_mapping[left.strip()] = right.strip()

    def watch(self, names: str) -> None:
        """A WATCH value: names, ``NAME*`` prefixes, ``NAME:VAR`` dedicated postings."""
        items = _names(names)
        if not items:
            raise WatchConfigError("Empty list provided to WATCH config param")
        for item in items:
            prefix = item.endswith("*")
            proc, _, post = item.rstrip("*").partition(":")
            proc = proc.strip()
            if not proc or any(c.isspace() for c in proc):
                raise WatchConfigError(f"Bad or Null procname on the WATCH list: [{item}]")
            if not prefix and post.strip():
                self._proc_post[proc] = post.strip()
            existing = next((p for p in self._include if p.name == proc), None)
            if existing is not None:
                existing.prefix = existing.prefix or prefix
                continue
            self._include.append(_Pattern(proc, prefix))
            if not prefix and self._add(proc):
                self._noted_here(proc, 0.0)

    def nowatch(self, names: str) -> None:
        items = _names(names)
        if not items:
            raise WatchConfigError("Empty list provided to NOWATCH config param")
        for item in items:
            prefix = item.endswith("*")
            proc = item.rstrip("*").strip()
            if not proc or any(c.isspace() for c in proc):
                raise WatchConfigError(f"Bad or Null procname on NOWATCH list: [{item}]")
            existing = next((p for p in self._exclude if p.name == proc), None)
            if existing is not None:
                existing.prefix = existing.prefix or prefix
            else:
                self._exclude.append(_Pattern(proc, prefix))

    def watch_antler(self, names: list[str]) -> None:
        if self.watch_all_antler:
            for name in names:
                if self._add(name):
                    self._noted_here(name, 0.0)

    def _add(self, proc: str) -> bool:
        proc = proc.strip()
        if not proc or proc == SELF or proc in self.watch_list:
            return False
        included = any(p.matches(proc) for p in self._include)
        excluded = any(p.matches(proc) for p in self._exclude)
        if included or not excluded:
            self.watch_list.append(proc)
            return True
        return False

    # -- mail ------------------------------------------------------------------------------
    def exited_normally(self, proc: str) -> None:
        self.excused.add(proc.strip())

    def db_clients(self, text: str, elapsed: float) -> list[str]:
        """``DB_CLIENTS`` mail at ``elapsed`` real seconds since start-up; returns the
        processes newly added to the watch list (whose ``<NAME>_STATUS`` to register for)."""
        clients = _names(text)
        self._db_clients = clients
        added = []
        if self.watch_all_db:
            added = [client for client in clients if self._add(client)]
        previous, summary = self.summary, ALL_PRESENT
        for proc in self.watch_list:
            if self._is_alive(proc):
                if not self.alive.get(proc):
                    self._noted_here(proc, elapsed)
                continue
            if elapsed <= NOTED_GONE_WAIT:
                continue
            if proc in self.excused:
                if self.alive.get(proc):
                    self._noted_gone(proc, f"Process [{proc}] is gone but excused.")
                continue
            if self.alive.get(proc):
                self._noted_gone(proc, f"Process [{proc}] is missing.")
            summary = f"AWOL: {proc}" if summary == ALL_PRESENT else f"{summary},{proc}"
        self.summary = summary
        if summary != previous:
            self._changed = True
        return added

    def _is_alive(self, proc: str) -> bool:
        return any(proc == client or proc.rpartition("/")[2] == client for client in self._db_clients)

    def _noted_here(self, proc: str, elapsed: float) -> None:
        self.noted_here[proc] = self.noted_here.get(proc, 0) + 1
        self.alive[proc] = True
        if self.noted_here[proc] <= 1:
            message = f"Noted to be present: [{proc}]"
        else:
            message = f"Resurrected: [{proc}]"
            since = elapsed - (self._last_post or 0.0)
            if self.allow_retractions < 0 or since <= self.allow_retractions:
                warning = f"Process [{proc}] is missing."
                if warning in self.warnings:
                    self.warnings.remove(warning)
        self._outbox.append((self._var("PROC_WATCH_EVENT"), message))

    def _noted_gone(self, proc: str, message: str) -> None:
        self.noted_gone[proc] = self.noted_gone.get(proc, 0) + 1
        self.alive[proc] = False
        self._outbox.append((self._var("PROC_WATCH_EVENT"), message))
        if "missing" in message and message not in self.warnings:
            self.warnings.append(message)

    # -- one iteration ---------------------------------------------------------------------
    def iterate(self, elapsed: float) -> list[tuple[str, str]]:
        """The postings of one iteration at ``elapsed`` real seconds, in the real app's order."""
        out, self._outbox = self._outbox, []
        timed = self.summary_wait >= 0 and (self._last_post is None or elapsed - self._last_post > self.summary_wait)
        if self.summary and (self._changed or timed):
            out.append((self._var("PROC_WATCH_SUMMARY"), self.summary))
            out.append(("PROC_WATCH_ALL_OK", "true" if self.summary == ALL_PRESENT else "false"))
            self._last_post = elapsed
        if self._changed:
            for proc, variable in self._proc_post.items():
                now = self.alive.get(proc, False)
                if self._alive_prev.get(proc, False) != now:
                    out.append((variable, "true" if now else "false"))
            full = ",".join(f"{proc}({self.noted_here.get(proc, 0)}/{self.noted_gone.get(proc, 0)})"
                            for proc in self.watch_list)
            out.append((self._var("PROC_WATCH_FULL_SUMMARY"), full or "No processes to watch"))
            self._alive_prev = dict(self.alive)
        self._changed = False
        return out

    def _var(self, name: str) -> str:
        return self.post_mapping.get(name, name)
