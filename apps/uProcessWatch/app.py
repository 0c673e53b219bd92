"""uProcessWatch: MOOS-IvP's process watchdog, for missions run where MOOS-IvP is not installed.

``auvplume launch`` starts it for ``Run = uProcessWatch`` when the real one is not found. It
reads the same block (WATCH, NOWATCH, WATCH_ALL, ALLOW_RETRACTIONS, SUMMARY_WAIT, POST_MAPPING)
and posts the same ``PROC_WATCH_*`` variables, so a mission reacts to a lost app alike on either
(the rules: ``auvplume.moos.procwatch``).
"""
from __future__ import annotations

from auvplume.moos.app import MOOSApp, Param, Var, on_message, on_text, run_app
from auvplume.moos.mission import ConfigError
from auvplume.moos.procwatch import ProcessWatch, WatchConfigError, antler_names


class UProcessWatch(MOOSApp):
    NAME = "uProcessWatch"
    SUMMARY = "Watches that the mission's processes are connected to the MOOSDB (MOOS-IvP uProcessWatch's config and outputs)"
    PARAMETERS = [
        Param("watch", "string", None, "Processes to watch, comma-separated (repeatable): NAME, a prefix "
              "NAME*, or NAME:VAR to also post VAR = true/false when NAME comes and goes"),
        Param("nowatch", "string", None, "Processes (NAME or NAME*) never watched unless WATCH names them "
              "(repeatable)"),
        Param("watch_all", "string", "true", "Watch every Run line of the ANTLER block and every DB client "
              "(true), only one of them (antler, dbclients) or neither (false)",
              choices=("true", "false", "antler", "dbclients", "db_clients")),
        Param("allow_retractions", "string", "true", "A process that comes back retracts its 'missing' run "
              "warning: true, false, or a number N: only within N real seconds of the last summary"),
        Param("summary_wait", "double", -1.0, "Real seconds between PROC_WATCH_SUMMARY posts besides those "
              "on change; negative: on change only"),
        Param("post_mapping", "string", None, "VAR,NEWVAR: post NEWVAR in place of PROC_WATCH_SUMMARY, "
              "PROC_WATCH_EVENT or PROC_WATCH_FULL_SUMMARY (repeatable)"),
    ]
    SUBSCRIBES = [
        Var("DB_CLIENTS", "string", "The DB's connected clients, comma-separated"),
        Var("EXITED_NORMALLY", "string", "A process name: its absence is excused"),
        Var("<NAME>_STATUS", "string", "Each watched process's status (MOOSName=..., cpuload=...): its CPU load"),
    ]
    PUBLISHES = [
        Var("PROC_WATCH_SUMMARY", "string", "'All Present' or 'AWOL: name,name', on change"),
        Var("PROC_WATCH_ALL_OK", "string", "'true' when all are present, else 'false', with the summary"),
        Var("PROC_WATCH_EVENT", "string", "'Noted to be present: [NAME]', 'Resurrected: [NAME]', "
            "'Process [NAME] is missing.' or 'Process [NAME] is gone but excused.'"),
        Var("PROC_WATCH_FULL_SUMMARY", "string", "Every watched process with its times noted here and gone: "
            "'NAME(here/gone),...'"),
        Var("PROC_WATCH_TIME_WARP", "double", "The MOOS time warp, at start-up"),
        Var("<VAR> of WATCH = NAME:VAR", "string", "'true'/'false' as NAME comes and goes"),
    ]

    def on_startup(self, config, mission):
        self.watcher = ProcessWatch(summary_wait=self.param("summary_wait"))
        self.cpu: dict[str, tuple[float, float]] = {}
        try:
            self.watcher.set_watch_all(self.param("watch_all"))
            self.watcher.set_allow_retractions(self.param("allow_retractions"))
            for key, handle in (("watch", self.watcher.watch), ("nowatch", self.watcher.nowatch),
                                ("post_mapping", self.watcher.add_post_mapping)):
                for value, line in config.entries(key):
                    try:
                        handle(value)
                    except WatchConfigError as err:
                        self.report_config_warning(str(err), line.where())
        except WatchConfigError as err:
            raise ConfigError(f"{err} (ProcessConfig = {config.name} of {config.source})") from None
        antler = mission.process_config("ANTLER")
        self.watcher.watch_antler(antler_names([value for value, _ in antler.entries("Run")]))
        self.warp = mission.time_warp or 1.0
        self.post_on_connect(lambda: self.notify("PROC_WATCH_TIME_WARP", self.warp))

    def mail_table(self):
        table = {"DB_CLIENTS": on_message(self._on_clients), "EXITED_NORMALLY": on_text(self.watcher.exited_normally)}
        table.update({f"{proc.upper()}_STATUS": on_text(self._on_status) for proc in self.watcher.watch_list})
        return table

    def _elapsed(self) -> float:
        return (self.curr_time - self.start_time) / self.warp

    def _on_clients(self, msg):
        for proc in self.watcher.db_clients(msg.string(), self._elapsed()):
            self._mail_table[f"{proc.upper()}_STATUS"] = on_text(self._on_status)  # kept on reconnects
            self.register(f"{proc.upper()}_STATUS")

    def _on_status(self, text: str) -> None:
        fields = dict(item.partition("=")[::2] for item in text.split(","))
        name, load = fields.get("MOOSName", ""), fields.get("cpuload", "")
        try:
            now = float(load)
        except ValueError:
            self.report_run_warning(f"Unhandled STATUS update: {'Missing cpuload for ' + name if name else 'Missing MOOSName.'}")
            return
        self.cpu[name] = (now, max(now, self.cpu.get(name, (0.0, 0.0))[1]))

    def iterate(self):
        before = set(self.watcher.warnings)
        for name, value in self.watcher.iterate(self._elapsed()):
            self.notify(name, value)
        after = set(self.watcher.warnings)
        for text in sorted(after - before):
            self.report_run_warning(text)
        for text in sorted(before - after):
            self.retract_run_warning(text)

    def build_report(self):
        lines = [f"Summary: {self.watcher.summary}", "", "ProcName | Status | CPU Load | Max CPU Load"]
        for proc in self.watcher.watch_list:
            status = ("OK" if self.watcher.alive.get(proc) else
                      "EXCUSED" if proc in self.watcher.excused else "MISSING")
            now, top = self.cpu.get(proc, (0.0, 0.0))
            lines.append(f"{proc} | {status} | {now:.2f} | {top:.2f}")
        return "\n".join(lines)


def main(argv=None) -> int:
    return run_app(UProcessWatch, argv)


if __name__ == "__main__":
    raise SystemExit(main())
