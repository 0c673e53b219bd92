"""pNodeReporter stand-in: NODE_REPORT_LOCAL for missions run where MOOS-IvP is not installed.

``auvplume launch`` starts it for ``Run = pNodeReporter`` when the real one is not found. It posts
``NODE_REPORT_LOCAL`` (the real one's default output) every AppTick in pNodeReporter's exact
format (``auvplume.formats.format_node_report``) from the vehicle's NAV_* and the helm's state:
``MODE`` is the helm's ``IVPHELM_STATE`` (PARK, DRIVE), ``MODE@<helm mode>`` while it drives with a
mode, or ``NOHELM-EVER``/``NOHELM-<s>`` when the helm has been silent for ``nohelm_threshold``
seconds, as pNodeReporter writes it; ``ALLSTOP`` is ``IVPHELM_ALLSTOP``.
"""
from __future__ import annotations

from auvplume.formats import NodeReport, format_node_report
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
        Var("IVPHELM_STATE", "string", "PARK or DRIVE: the report's MODE"),
        Var("MODE", "string", "The helm's mode: MODE=MODE@<mode> while the helm drives"),
        Var("IVPHELM_ALLSTOP", "string", "The report's ALLSTOP"),
    ]
    PUBLISHES = [Var("NODE_REPORT_LOCAL", "string", "NAME=<community>,X=..,Y=..,SPD=..,HDG=..,DEP=..,"
                     "LAT=..,LON=..,TYPE=..,MODE=..,ALLSTOP=..,INDEX=..,YAW=..,TIME=..,LENGTH=..")]

    def on_startup(self, config, mission):
        self.report = NodeReport(self.community or mission.community, type=self.param("vessel_type"),
                                 color=self.param("platform_color"), group=self.param("group"),
                                 length=self.param("platform_length"))
        self.output = self.param("node_report_output")
        self.nohelm = self.param("nohelm_threshold")
        self.helm_state = ""
        self.helm_mode = ""
        self.helm_heard: float | None = None
        self.posted = 0

    def mail_table(self):
        table = {name: on_number(lambda value, field=field: setattr(self.report, field, value))
                 for name, field in NAV_FIELDS.items()}
        table["IVPHELM_STATE"] = on_text(self._on_helm_state)
        table["MODE"] = on_text(lambda text: setattr(self, "helm_mode", text))
        table["IVPHELM_ALLSTOP"] = on_text(lambda text: setattr(self.report, "allstop", text))
        return table

    def _on_helm_state(self, text: str) -> None:
        self.helm_state, self.helm_heard = text, self.curr_time

    def mode(self) -> str:
        """pNodeReporter's MODE field (``assembleNodeReport``)."""
        if self.helm_heard is None:
            return "NOHELM-EVER"
        if self.curr_time - self.helm_heard > self.nohelm:
            return f"NOHELM-{self.curr_time - self.helm_heard:.0f}"
        if self.helm_state == "DRIVE" and self.helm_mode:
            return f"MODE@{self.helm_mode}"
        return self.helm_state

    def iterate(self):
        if self.report.x is None or self.report.y is None:
            return   # pNodeReporter posts nothing before it has a position
        self.report.mode = self.mode()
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
