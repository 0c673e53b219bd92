"""Appcasting as MOOS-IvP's AppCastingMOOSApp does it (moos-ivp-formats.md §5.1).

An app answers ``APPCAST_REQ`` mail (``node=<community|all>,app=<name|all>,duration=<s>,
key=<requester>,thresh=<any|run_warning>``) by posting ``APPCAST`` strings while the request has
not expired. The string's fields are separated by ``!@#`` and list items by ``!@``::

    proc=NAME!@#iter=N!@#node=COMMUNITY!@#iter=N!@#messages=line!@line!@!@#config_warnings=w!@w
    !@#events_total=N!@#events=e!@e!@#run_warning_total=N!@#run_warnings=count:text!@count:text

(``node`` is left out when the community is unknown; ``iter`` really appears twice.)
"""
from __future__ import annotations

import collections
from dataclasses import dataclass, field

OUTER = "!@#"
INNER = "!@"
MAX_EVENTS = 8
MAX_RUN_WARNINGS = 10
MAX_CONFIG_WARNINGS = 100
OTHER_RUN_WARNINGS = "Other Run Warnings"
MAX_REQUEST_DURATION = 30.0


class AppCast:
    """The report of one app: free-text messages, config warnings, events, run warnings."""

    def __init__(self, proc: str = "", node: str = "", max_events: int = MAX_EVENTS,
                 max_run_warnings: int = MAX_RUN_WARNINGS):
        self.proc = proc
        self.node = node
        self.iteration = 0
        self.messages = ""
        self.config_warnings: list[str] = []
        self.events: collections.deque[str] = collections.deque(maxlen=max_events)
        self.run_warnings: dict[str, int] = {}
        self.run_warning_count = 0
        self.max_run_warnings = max_run_warnings

    def event(self, text: str, timestamp: float | None = None) -> None:
        """Add an event; with a timestamp (MOOS seconds since start) it reads ``[12.34]: text``."""
        self.events.append(text if timestamp is None or timestamp < 0 else f"[{timestamp:.2f}]: {text}")

    def config_warning(self, text: str) -> None:
        if len(self.config_warnings) <= MAX_CONFIG_WARNINGS:
            self.config_warnings.append(text)

    def run_warning(self, text: str) -> None:
        """Count a run warning; past ``max_run_warnings`` distinct texts they share one entry."""
        if text not in self.run_warnings and len(self.run_warnings) >= self.max_run_warnings:
            text = OTHER_RUN_WARNINGS
        self.run_warnings[text] = self.run_warnings.get(text, 0) + 1
        self.run_warning_count += 1

    def retract_run_warning(self, text: str) -> bool:
        count = self.run_warnings.pop(text, None)
        if count is None:
            return False
        self.run_warning_count = max(0, self.run_warning_count - count)
        return True

    def to_string(self) -> str:
        """The APPCAST value, field for field as AppCast::getAppCastString builds it."""
        parts = [f"proc={self.proc}", f"iter={self.iteration}"]
        if self.node:
            parts.append(f"node={self.node}")
        parts.append(f"iter={self.iteration}")
        lines = _chomp_lines(self.messages)
        parts.append("messages=" + "".join(line + INNER for line in lines))
        parts.append(f"config_warnings={INNER.join(self.config_warnings)}" if self.config_warnings else "")
        parts.append(f"events_total={len(self.events)}")
        parts.append(f"events={INNER.join(self.events)}" if self.events else "")
        text = OUTER.join(parts) + OUTER + f"run_warning_total={self.run_warning_count}" + OUTER
        if self.run_warnings:
            text += "run_warnings=" + INNER.join(f"{n}:{w}" for w, n in sorted(self.run_warnings.items()))
        return text

    def formatted(self) -> str:
        """The terminal report (AppCast::getFormattedString with its header)."""
        rule = "=" * 62
        title = f"{self.proc} {self.node}"
        counts = f"{len(self.config_warnings)}/{self.run_warning_count}"
        iteration = f"({self.iteration})"
        pad = " " * max(0, 62 - len(title) - len(counts) - len(iteration))
        out = [rule, f"{title}{pad}{counts}{iteration}", rule]
        if self.config_warnings:
            n = len(self.config_warnings)
            out.append(f"Configuration Warnings: {n}")
            out += [f" [{i} of {n}]: {w}" for i, w in enumerate(self.config_warnings, start=1)]
            out.append("")
        if self.run_warning_count:
            out.append(f"Runtime Warnings: {self.run_warning_count}")
            out += [f" [{n}]: {w}" for w, n in sorted(self.run_warnings.items())]
            out.append("")
        out.append(self.messages)
        if self.events:
            out += ["=" * 67, f"Most Recent Events ({len(self.events)}):", "=" * 67]
            out += list(reversed(self.events))
        return "\n".join(out) + "\n"

    @classmethod
    def from_string(cls, text: str) -> "AppCast":
        """Parse an APPCAST value (like string2AppCast, but keeping every character so that
        ``AppCast.from_string(s).to_string() == s`` for what MOOS-IvP apps post)."""
        cast = cls(max_events=1000, max_run_warnings=1000)
        for pair in text.split(OUTER):
            param, _, value = pair.partition("=")
            param = param.strip()
            if param == "proc":
                cast.proc = value
            elif param == "iter":
                cast.iteration = int(value or 0)
            elif param == "node":
                cast.node = value
            elif param == "messages":
                cast.messages = "".join(line + "\n" for line in value.split(INNER)[:-1])
            elif param == "config_warnings":
                cast.config_warnings = value.split(INNER) if value else []
            elif param == "events":
                cast.events.extend(value.split(INNER) if value else [])
            elif param == "run_warning_total":
                cast.run_warning_count = int(value or 0)
            elif param == "run_warnings":
                for item in value.split(INNER):
                    count, _, warning = item.partition(":")
                    if count.strip().isdigit():
                        cast.run_warnings[warning] = int(count)
        return cast


def _chomp_lines(text: str) -> list[str]:
    """Split like repeated MOOSChomp(text, "\\n"): a trailing newline adds no empty line."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return lines


@dataclass
class _Request:
    start: float
    duration: float
    thresh: str


@dataclass
class AppCastRequests:
    """The un-expired APPCAST_REQ subscriptions of one app, keyed by requester."""

    app_name: str
    community: str
    requests: dict[str, _Request] = field(default_factory=dict)

    def handle(self, text: str, now: float) -> bool:
        """Take in an APPCAST_REQ value; False when it is not for this app or has no key."""
        key, duration, thresh = "", "", "any"
        for pair in text.split(","):
            param, _, value = pair.partition("=")
            param, value = param.strip().upper(), value.strip()
            if param == "NODE":
                if value not in (self.community, "all"):
                    return False
            elif param == "APP":
                if value not in (self.app_name, "all"):
                    return False
            elif param == "DURATION":
                duration = value
            elif param == "THRESH":
                thresh = value
            elif param == "KEY":
                key = value
        if not key:
            return False
        try:
            seconds = float(duration)
        except ValueError:
            seconds = 0.0
        self.requests[key] = _Request(now, min(max(seconds, 0.0), MAX_REQUEST_DURATION), thresh)
        return True

    def wanted(self, now: float, new_run_warning: bool, new_config_warning: bool) -> bool:
        """Does any live request (or a new config warning) call for an appcast now?"""
        for request in self.requests.values():
            if now - request.start < request.duration:
                if request.thresh == "any" or (request.thresh == "run_warning" and new_run_warning):
                    return True
        return new_config_warning
