"""pNodeReporter stand-in: NODE_REPORT_LOCAL for missions run where MOOS-IvP is not installed.

``auvplume launch`` starts it for ``Run = pNodeReporter`` when the real one is not found. It posts
``NODE_REPORT_LOCAL`` (the real one's default output) every AppTick in pNodeReporter's exact
format (``auvplume.formats.format_node_report``) from the vehicle's NAV_* and the helm's state,
as pNodeReporter decides them: ``MODE`` is the helm's ``IVPHELM_STATE`` (PARK, DRIVE, ...), the
``modes=`` of its ``IVPHELM_SUMMARY`` while it drives, or ``NOHELM-EVER``/``NOHELM-<s>`` when the
helm has been silent for ``nohelm_threshold`` seconds; ``ALLSTOP`` is ``IVPHELM_ALLSTOP``
(``unknown`` until it comes); ``YAW`` is written once ``NAV_YAW`` has come. Unlike pNodeReporter
it also takes the helm's mode from ``MODE`` (as ``MODE@<MODE>``, the summary's form) when no
``IVPHELM_SUMMARY`` comes: the pHelmIvP stand-in posts no summary.
"""
from __future__ import annotations

from auvplume.formats import NodeReport, format_node_report, heading_to_yaw
from auvplume.moos.app import MOOSApp, Param, Var, on_number, on_text, run_app

NAV_FIELDS = {"NAV_X": "x", "NAV_Y": "y", "NAV_SPEED": "speed", "NAV_HEADING": "heading", "NAV_DEPTH": "depth",
              "NAV_LAT": "lat", "NAV_LONG": "lon", "NAV_ALTITUDE": "altitude"}


class NodeReporter(MOOSApp):
    NAME = "pNodeReporter"
    SUMMARY = "Posts NODE_REPORT_LOCAL in pNodeReporter's format (stand-in for MOOS-IvP's pNodeReporter)"
    DEFAULT_APP_TICK = 2
    PARAMETERS = [
        Param("vessel_type", "string", "UUV", "TYPE of the report (pNodeReporter's vessel_type)"),
        Param("platform_length", "double", 4.0, "LENGTH of the report, m", lo=0),
        Param("platform_color", "string", "", "COLOR of the report (left out when empty)"),
        Param("group", "string", "", "GROUP of the report (left out when empty)"),
        Param("node_report_output", "string", "NODE_REPORT_LOCAL", "Variable the reports are posted to"),
        Param("nohelm_threshold", "double", 5.0, "Seconds without helm mail before MODE is NOHELM-<s>", lo=0),
    ]
    SUBSCRIBES = [
        *(Var(name, "double", f"The report's {field}") for name, field in NAV_FIELDS.items()),
        Var("NAV_YAW", "double", "Once it comes, the report has YAW (from the heading, as pNodeReporter)"),
        Var("IVPHELM_STATE", "string", "PARK, DRIVE, ...: the report's MODE"),
        Var("IVPHELM_SUMMARY", "string", "The helm's summary: its modes= is MODE while the helm drives"),
        Var("MODE", "string", "The helm's mode, MODE=MODE@<mode> while the helm drives and no IVPHELM_SUMMARY came"),
        Var("IVPHELM_ALLSTOP", "string", "The report's ALLSTOP"),
    ]
    PUBLISHES = [Var("NODE_REPORT_LOCAL", "string", "NAME=<community>,X=..,Y=..,SPD=..,HDG=..,DEP=..,"
                     "LAT=..,LON=..,TYPE=..,MODE=..,ALLSTOP=..,INDEX=..,YAW=..,TIME=..,LENGTH=..")]

    def on_startup(self, config, mission):
        self.report = NodeReport(self.community or mission.community, type=self.param("vessel_type"),
                                 color=self.param("platform_color"), group=self.param("group"),
                                 allstop="unknown", length=self.param("platform_length"))
        self.output = self.param("node_report_output")
        self.nohelm = self.param("nohelm_threshold")
        self.helm_state = "unknown"
        self.helm_mode = ""             # MODE@<mode>: from IVPHELM_SUMMARY, else from MODE
        self.summary_heard = False
        self.yaw_heard = False
        self.helm_heard: float | None = None
        self.posted = 0

    def mail_table(self):
        table = {name: on_number(lambda value, field=field: setattr(self.report, field, value))
                 for name, field in NAV_FIELDS.items()}
        table["NAV_YAW"] = on_number(lambda value: setattr(self, "yaw_heard", True))
        table["IVPHELM_STATE"] = on_text(self._on_helm_state)
        table["IVPHELM_SUMMARY"] = on_text(self._on_helm_summary)
        table["MODE"] = on_text(self._on_mode)
        table["IVPHELM_ALLSTOP"] = on_text(self._on_allstop)
        return table

    def _on_helm_state(self, text: str) -> None:
        self.helm_state, self.helm_heard = text.strip(), self.curr_time

    def _on_helm_summary(self, text: str) -> None:
        self.helm_heard, self.summary_heard = self.curr_time, True
        for item in text.split(","):
            key, _, value = item.partition("=")
            if key == "modes":
                self.helm_mode = value

    def _on_mode(self, text: str) -> None:
        if not self.summary_heard:
            self.helm_mode = f"MODE@{text}"

    def _on_allstop(self, text: str) -> None:
        self.helm_heard, self.report.allstop = self.curr_time, text

    def mode(self) -> str:
        """pNodeReporter's MODE field (``assembleNodeReport``)."""
        if self.helm_heard is None:
            return "NOHELM-EVER"
        if self.curr_time - self.helm_heard > self.nohelm:
            return f"NOHELM-{self.curr_time - self.helm_heard:.0f}"
        if self.helm_state in ("DRIVE", "DRIVE+") and self.helm_mode not in ("", "none"):
            return self.helm_mode
        return self.helm_state

    def iterate(self):
        if self.report.x is None or self.report.y is None:
            return   # pNodeReporter posts nothing before it has a position
        self.report.mode = self.mode()
        self.report.yaw = heading_to_yaw(self.report.heading) if self.yaw_heard and self.report.heading is not None else None
        self.report.time = self.curr_time
        self.report.index = self.posted
        self.notify(self.output, format_node_report(self.report))
        self.posted += 1

    def build_report(self):
        return f"Reports posted: {self.posted}\nLatest mode: {self.report.mode or 'none yet'}"


def main(argv=None) -> int:
    return run_app(NodeReporter, argv)


if __name__ == "__main__":
    raise SystemExit(main())
