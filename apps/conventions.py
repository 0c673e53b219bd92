"""What the thesis' apps share beyond the MOOS app base: their STATE/STATUS variables, /log and
the mission-origin mail.

The base (``auvplume.moos.app``) knows MOOS and MOOS-IvP; this module knows the thesis
(Appendix C): each app publishes ``<PREFIX>_STATE_STRING``/``_NUM`` (what it is doing) and
``<PREFIX>_STATUS_STRING``/``_NUM`` (GOOD or the last error), DB_REGISTRATION_ERROR when the DB
refused a subscription, and writes its products under /log on the vehicle.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from auvplume.moos.app import MOOSApp, Var, on_number

REGISTRATION_ERROR = "DB_REGISTRATION_ERROR"
ORIGIN_VARS = [  # the mission origin as mail (pPlumeDetector, pNavXY): it moves the local frame
    Var("LAT_ORIGIN", "double", "Local frame origin latitude (else the LatOrigin global)"),
    Var("LONG_ORIGIN", "double", "Local frame origin longitude (else the LongOrigin global)"),
]

# the vehicle's water-current estimate (a DVL's or ADCP's): uSimUviLux publishes the sea's, pProbMapper
# bounds the plume's direction with it
CURRENT_VARS = [
    Var("WATER_CURRENT_X", "double", "The vehicle's estimate of the water current, m/s east"),
    Var("WATER_CURRENT_Y", "double", "The vehicle's estimate of the water current, m/s north"),
]
MAX_CURRENT_M_S = 5.0  # a current estimate beyond this is refused (reported, skipped)


def on_origin(set_origin) -> dict:
    """LAT_ORIGIN/LONG_ORIGIN mail entries: ``set_origin(lat=...)`` or ``set_origin(lon=...)``
    with a latitude in -90..90 or a longitude in -180..180."""
    return {"LAT_ORIGIN": on_number(lambda lat: set_origin(lat=lat), -90, 90),
            "LONG_ORIGIN": on_number(lambda lon: set_origin(lon=lon), -180, 180)}


def default_log_dir() -> Path:
    """/log on a vehicle (where the thesis' apps write), else the working directory."""
    log = Path("/log")
    return log if log.is_dir() else Path.cwd()


class StateVars:
    """The STATE/STATUS variables of a thesis app, as a pair of pairs: the app's ``states``.

    ``states`` and ``statuses`` map each name to its number. A change is published at once;
    after every (re)connect the current values are published again. Errors go through the
    app's ``report_error``, which sets the status here (``error_status``).
    """

    def __init__(self, app: MOOSApp, prefix: str, states: Mapping[str, int], statuses: Mapping[str, int],
                 state: str, status: str = "GOOD"):
        self.app = app
        self.prefix = prefix
        self.states = dict(states)
        self.statuses = dict(statuses)
        self._check(state, self.states, "state")
        self._check(status, self.statuses, "status")
        self.state = state
        self.status = status
        app.states = self
        app.post_on_connect(self.publish)

    @staticmethod
    def variables(prefix: str, states: Mapping[str, int] | None = None,
                  statuses: Mapping[str, int] | None = None) -> list[Var]:
        """The four entries for an app's PUBLISHES table, naming the values when given."""
        def names(table, generic):
            if not table:
                return generic
            *first, last = table
            return f"{', '.join(first)} or {last}" if first else last

        def numbers(table, generic):
            return ", ".join(f"{number:g} {name}" for name, number in table.items()) if table else generic

        return [
            Var(f"{prefix}_STATE_STRING", "string", names(states, "what the app is doing")),
            Var(f"{prefix}_STATE_NUM", "double", numbers(states, "the state as a number")),
            Var(f"{prefix}_STATUS_STRING", "string", names(statuses, "GOOD, or the last error")),
            Var(f"{prefix}_STATUS_NUM", "double", numbers(statuses, "the status as a number")),
        ]

    @staticmethod
    def _check(name: str, table: Mapping[str, int], what: str) -> None:
        if name not in table:
            raise ValueError(f"unknown {what} {name!r}; known: {', '.join(table)}")

    def set_state(self, state: str) -> bool:
        """Change the state (published when it changes); True if it changed."""
        self._check(state, self.states, "state")
        if state == self.state:
            return False
        self.state = state
        self._publish_state()
        return True

    def set_status(self, status: str) -> bool:
        """Change the status (published when it changes); True if it changed."""
        self._check(status, self.statuses, "status")
        if status == self.status:
            return False
        self.status = status
        self._publish_status()
        return True

    def error_status(self, status: str) -> None:
        """The status after an error (MOOSApp.report_error): a registration error stands until
        the next successful connect; a status the app does not have leaves it as it is."""
        if self.status != REGISTRATION_ERROR and status in self.statuses:
            self.set_status(status)

    def connected(self) -> None:
        """After a (re)connect: DB_REGISTRATION_ERROR if the DB refused a subscription, else
        that error is cleared."""
        if not self.app.registered:
            self.app.report_error("could not register for every input variable", REGISTRATION_ERROR)
        elif self.status == REGISTRATION_ERROR:
            self.set_status("GOOD")

    def publish(self) -> None:
        self._publish_state()
        self._publish_status()

    # the number goes first: whoever sees the new string (what people wait for) has the number

    def _publish_state(self) -> None:
        self.app.notify(f"{self.prefix}_STATE_NUM", float(self.states[self.state]))
        self.app.notify(f"{self.prefix}_STATE_STRING", self.state)

    def _publish_status(self) -> None:
        self.app.notify(f"{self.prefix}_STATUS_NUM", float(self.statuses[self.status]))
        self.app.notify(f"{self.prefix}_STATUS_STRING", self.status)
