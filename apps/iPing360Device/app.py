"""iPing360Device: drives a Blue Robotics Ping360 and publishes its pings to the MOOSDB.

The interface of the thesis' app (Appendix C.5.3) over ``auvplume.ping360.device``: link
parameters in ``Ping360.ini`` (beside this file, or the ``config_file`` of the .moos block; keys
in the block override it), sonar settings from MOOS variables that may change at run time, raw
ping frames out as ``[PREFIX_]PING_DATA``, Ping Viewer logs on ``LOG_ENABLE``.

The sonar is polled on a thread of its own so that pings are published as they arrive (a sector
ping takes ~50 ms, far shorter than an AppTick); settings, state and logging are handled on the
app thread.
"""
from __future__ import annotations

import dataclasses
import sys
import threading
from functools import partial
from pathlib import Path

from auvplume.moos.app import ConfigError, MOOSApp, Param, Var, run_app
from auvplume.moos.interface import format_value, params_from
from auvplume.moos.mail import Mail, MailError, message_text, number_value, sonar_prefix
from auvplume.ping360 import device as dev
from auvplume.ping360.link import LINK_KEYS, LinkConfig, LinkError, new_log_path, read_ini
from auvplume.ping360.log import LogWriter
from auvplume.ping360.messages import MalformedPing, decode_ping
from auvplume.ping360.settings import GRADS_PER_TURN, SettingsError, SonarSettings
from auvplume.tunable import Tunable, tunables

INI_NAME = "Ping360.ini"

# STATE values
DB_DISCONNECTED = "DB Disconnected"
DB_CONNECTED = "DB Connected"
READY = "Ready to Transmit"
TRANSMITTING = "Transmitting"
NOT_RESPONDING = "Sonar Not Responding"


def _switch(suffix: str, doc: str) -> Tunable:
    return Tunable(suffix, "int", 0, doc, lo=0, hi=1)


# The sonar settings among the inputs: [PREFIX_]<suffix> -> SonarSettings field.
SETTING_INPUTS = {"START_ANGLE_GRADS": "start_angle", "STOP_ANGLE_GRADS": "stop_angle",
                  "NUM_STEPS": "num_steps", "GAIN": "gain", "RANGE": "range_m",
                  "SPEED_OF_SOUND": "speed_of_sound", "TRANSMIT_FREQUENCY": "transmit_frequency",
                  "NUMBER_OF_SAMPLES": "number_of_samples"}
_SETTINGS = tunables(SonarSettings)
# The input variables (thesis C.5.3), suffix -> type, bounds (inclusive), default, description.
# The sector angles take 0..400 (400 is 0). MOOS carries them all as doubles.
INPUTS = {
    "DEVICE_COMMS_ENABLE": _switch("DEVICE_COMMS_ENABLE", "1 opens the link and configures the sonar, 0 closes it"),
    "TRANSMIT_ENABLE": _switch("TRANSMIT_ENABLE", "1 pings, 0 stops pinging"),
    **{suffix: dataclasses.replace(_SETTINGS[name], name=suffix, **(
        {"hi": GRADS_PER_TURN, "doc": _SETTINGS[name].doc + " (400 is 0)"} if name.endswith("_angle") else {}))
       for suffix, name in SETTING_INPUTS.items()},
    "LOG_ENABLE": _switch("LOG_ENABLE", "1 starts a new Ping Viewer log ping360_YYMMDD_HHMMSS.bin in"
                          " log_file_dir, 0 closes it"),
    "DEBUG_ENABLE": _switch("DEBUG_ENABLE", "1 prints every ping's fields and data on stdout"),
}

APP_DIR = Path(__file__).resolve().parent


def link_config(values: dict[str, str], source: str) -> LinkConfig:
    """The checked link parameters; a ConfigError names the parameter and the source."""
    try:
        return LinkConfig.from_values(values, source)
    except LinkError as exc:
        raise ConfigError(str(exc)) from None


def parse_input(name: str, suffix: str, value) -> float | int:
    """A run-time input (a number, or a string holding one) within its range; MailError (a
    ValueError) names the variable. Angles come back modulo 400."""
    spec = INPUTS[suffix]
    value = number_value(name, value, spec.lo, spec.hi, integer=spec.type == "int")
    return value % GRADS_PER_TURN if suffix in ("START_ANGLE_GRADS", "STOP_ANGLE_GRADS") else value


def read_input(suffix: str, msg) -> float | int:
    """The value of an input message; MOOS carries them as doubles (a string holding a number
    is accepted too)."""
    if msg.is_binary():
        raise MailError(f"{msg.key()} must be a number, not binary data")
    return parse_input(msg.key(), suffix, msg.double() if msg.is_double() else message_text(msg))


def _link_param(p: Param) -> Param:
    """A link key of the block: not given, it keeps Ping360.ini's value (or the default)."""
    default = "" if p.default in (None, "") else f" (default {format_value(p.default)})"
    return dataclasses.replace(p, default=None, description=p.description + default)


class iPing360Device(MOOSApp):
    NAME = "iPing360Device"
    SUMMARY = "drive a Blue Robotics Ping360 sonar and publish its pings (thesis Appendix C.5.3)"
    DESCRIPTION = ("Link parameters come from Ping360.ini beside the app (or config_file); the "
                   "same keys in this block override it (an empty value keeps Ping360.ini's). "
                   "Variable names carry the prefix.")
    DEFAULT_APP_TICK = 10.0
    DEFAULT_COMMS_TICK = 10
    PARAMETERS = [
        Param("config_file", "string", None, "the Ping360.ini to read (relative to the mission"
              " file); default: the one beside the app"),
        *map(_link_param, params_from(LinkConfig, {key: key for key in LINK_KEYS})),
        Param("auto_transmit", "string", "auto", "auto: firmware auto-transmit (2301) when the"
              " firmware is newer than 3.3.0; true/false to force it on/off",
              choices=("auto", "true", "false")),
        *params_from(dev.Timeouts, {"reply_timeout": "reply", "retry_backoff_max": "backoff_max"}),
    ]
    SUBSCRIBES = [Var(f"[PREFIX_]{suffix}", "double",
                      f"{spec.doc} ({spec.bounds_text()}, default {format_value(spec.default)})")
                  for suffix, spec in INPUTS.items()]
    PUBLISHES = [
        Var("[PREFIX_]PING_DATA", "binary", "the raw ping frame (header .. checksum) as the sonar"
            " sent it: 2301 auto_device_data with firmware auto-transmit, else 2300 device_data"),
        Var("[PREFIX_]STATE", "string", f"{DB_DISCONNECTED}, {DB_CONNECTED}, {READY},"
            f" {TRANSMITTING} or {NOT_RESPONDING}"),
        Var("[PREFIX_]LAST_ERROR", "string", "the most recent error: a refused input, a sonar"
            " that stopped answering, a lost port"),
        Var("[PREFIX_]LOG_STATUS", "string", "Disabled, Logging: <file>, or Error (<reason>)"),
        Var("[PREFIX_]TRANSMIT_ANGLE_GRADS", "double", "angle of the latest ping, gradians"),
        Var("[PREFIX_]TRANSMIT_ANGLE_DEGS", "double", "angle of the latest ping, degrees"),
    ]

    def __init__(self):
        super().__init__()
        self.link: LinkConfig | None = None
        self.prefix = ""
        self.values = {suffix: spec.default for suffix, spec in INPUTS.items()}
        self.settings = SonarSettings()
        self.device: dev.Ping360Device | None = None
        self._worker: threading.Thread | None = None
        self._worker_stop = threading.Event()
        self._worker_errors: list[str] = []
        self._log_lock = threading.Lock()
        self._log: LogWriter | None = None
        self.log_status = "Disabled"
        self._published: dict[str, str] = {}
        self._device_errors_seen = 0
        self.debug = False
        self.auto_transmit: bool | None = None
        self.timeouts = dev.Timeouts()
        self.malformed_pings = 0

    # -- configuration ----------------------------------------------------------------------

    def on_startup(self, config, mission) -> None:
        given = self.param("config_file")
        if given:
            ini = Path(given).expanduser()
            if not ini.is_absolute():
                ini = mission.path.parent / ini
        else:
            ini = APP_DIR / INI_NAME
        values: dict[str, str] = {}
        if ini.exists() or given:
            values, unknown = read_ini(ini)
            for key in unknown:
                self.report_config_warning(f"{ini}: unknown parameter {key}")
        # block values override the ini; an empty one means "not given" (as in --example)
        overrides = {key: str(self.param(key)) for key in LINK_KEYS if self.param(key) not in (None, "")}
        source = str(ini) + (f" and ProcessConfig = {self.alias} of {mission.path}" if overrides else "")
        self.link = link_config({**values, **overrides}, source)
        self.prefix = sonar_prefix(self.link.prefix)
        self.auto_transmit = {"auto": None, "true": True, "false": False}[self.param("auto_transmit")]
        backoff = self.param("retry_backoff_max")
        self.timeouts = dev.Timeouts(reply=self.param("reply_timeout"), backoff_max=backoff,
                                     backoff_initial=min(dev.Timeouts.backoff_initial, backoff))

    def var(self, suffix: str) -> str:
        return f"{self.prefix}{suffix}"

    # -- mail -------------------------------------------------------------------------------

    def mail_table(self):
        switches = {"DEVICE_COMMS_ENABLE": self._set_comms, "TRANSMIT_ENABLE": self._set_transmit,
                    "LOG_ENABLE": self._set_logging, "DEBUG_ENABLE": self._set_debug}
        return {self.var(suffix): Mail(partial(read_input, suffix),
                                       switches.get(suffix, partial(self._set_setting, suffix)))
                for suffix in INPUTS}

    def on_bad_mail(self, name: str, text: str) -> None:
        self.report_error(f"{text}; keeping {self.values[name[len(self.prefix):]]}")

    def last_error_variable(self) -> str:
        return self.var("LAST_ERROR")

    # -- MOOS hooks -------------------------------------------------------------------------

    def on_connect(self) -> None:
        self._published.clear()        # publish STATE, LOG_STATUS, LAST_ERROR again
        self._publish_status()
        self.notify(self.var("LAST_ERROR"), self.last_error)

    def iterate(self) -> None:
        while self._worker_errors:
            self.report_error(self._worker_errors.pop(0))
        device = self.device
        if device is not None and device.error_count != self._device_errors_seen:
            self._device_errors_seen = device.error_count
            if device.last_error:
                self.report_error(device.last_error)
        self._publish_status()

    def on_quit(self) -> None:
        self._set_comms(0)
        self._set_logging(0)
        self.notify(self.var("STATE"), DB_DISCONNECTED)  # close(True) after on_quit sends it

    def build_report(self) -> str:
        s = self.settings
        lines = [f"link:     {self.link.describe() if self.link else '-'}",
                 f"prefix:   {self.prefix or '(none)'}",
                 f"state:    {self.state()}"]
        device = self.device
        if device is not None:
            fw = device.firmware_version
            mode = "auto-transmit (2602 -> 2301)" if device.auto_transmit else "transducer (2601 -> 2300)"
            lines += [f"firmware: {'.'.join(map(str, fw)) if fw else 'unknown'}, {mode}",
                      f"pings:    {device.counts['pings']}, angle {device.transmit_angle}",
                      f"faults:   timeouts {device.counts['timeouts']}, nacks {device.counts['nacks']},"
                      f" bad checksums {device.bad_checksums}, reopened {device.counts['reconnects']},"
                      f" malformed pings {self.malformed_pings}"]
        lines += [f"sector:   {s.start_angle} -> {s.stop_angle} grads clockwise, step {s.num_steps}",
                  f"settings: range {s.range_m:g} m ({s.actual_range_m:.3f} m), gain {s.gain},"
                  f" {s.transmit_frequency} kHz, {s.effective_samples} samples, sample period"
                  f" {s.sample_period}, tx {s.transmit_duration} us, c {s.speed_of_sound:g} m/s",
                  f"log:      {self.log_status}"]
        return "\n".join(lines)

    # -- state and errors -------------------------------------------------------------------

    def state(self) -> str:
        if not self.comms.is_connected():
            return DB_DISCONNECTED
        device = self.device
        if device is None:
            return DB_CONNECTED
        return {dev.TRANSMITTING: TRANSMITTING, dev.READY: READY,
                dev.ERROR: NOT_RESPONDING}.get(device.state, DB_CONNECTED)

    def _publish_status(self) -> None:
        """STATE and LOG_STATUS when they change (LAST_ERROR: with each error, report_error)."""
        for suffix, value in (("STATE", self.state()), ("LOG_STATUS", self.log_status)):
            if self._published.get(suffix) != value:
                self._published[suffix] = value
                self.notify(self.var(suffix), value)

    # -- inputs -----------------------------------------------------------------------------

    def _set_setting(self, suffix: str, value) -> None:
        values = {**self.values, suffix: value}
        try:
            settings = SonarSettings(**{name: values[key] for key, name in SETTING_INPUTS.items()})
        except SettingsError as exc:
            self.report_error(f"{self.var(suffix)} = {value:g} refused: {exc}; keeping {self.values[suffix]}")
            return
        self.values[suffix] = value
        self.settings = settings
        if self.device is not None:
            self.device.configure(settings)

    def _set_comms(self, value: int) -> None:
        self.values["DEVICE_COMMS_ENABLE"] = value
        if value and self.device is None:
            link = self.link
            device = link.open_device(self.settings, auto_transmit=self.auto_transmit,
                                      timeouts=self.timeouts)
            device.connect()
            if self.values["TRANSMIT_ENABLE"]:
                device.start()
            self.device = device
            self._device_errors_seen = 0
            self._worker_stop.clear()
            self._worker = threading.Thread(target=self._poll_device, args=(device,),
                                            name="iPing360Device-sonar", daemon=True)
            self._worker.start()
            self.report_event(f"sonar link opened: {link.describe()}")
        elif not value and self.device is not None:
            device, self.device = self.device, None
            self._worker_stop.set()
            if self._worker is not None:
                self._worker.join(timeout=5)
            self._worker = None
            device.stop()
            device.close()
            self.report_event("sonar link closed")
        self._publish_status()

    def _set_transmit(self, value: int) -> None:
        self.values["TRANSMIT_ENABLE"] = value
        if self.device is not None:
            self.device.start() if value else self.device.stop()
        self._publish_status()

    def _set_debug(self, value: int) -> None:
        self.values["DEBUG_ENABLE"] = value
        self.debug = bool(value)

    def _set_logging(self, value: int) -> None:
        self.values["LOG_ENABLE"] = value
        with self._log_lock:
            if self._log is not None:
                self._log.close()
                self._log = None
            if not value:
                self.log_status = "Disabled"
            else:
                self._open_log()
        self._publish_status()

    def _open_log(self) -> None:
        directory = self.link.log_dir
        try:
            path = new_log_path(directory)
            self._log = LogWriter(path)
            info = self.device.device_information_frame if self.device is not None else None
            if info is not None:
                self._log.write(info)        # as Ping Viewer's logs begin
        except OSError as exc:
            self._log = None
            self.log_status = f"Error (failed to open file in {directory}: {exc.strerror or exc})"
            self.report_error(f"LOG_ENABLE: {self.log_status}")
            return
        self.log_status = f"Logging: {path.resolve()}"

    # -- the sonar thread -------------------------------------------------------------------

    def _poll_device(self, device: dev.Ping360Device) -> None:
        while not self._worker_stop.is_set():
            try:
                for frame in device.poll(0.05):
                    self._on_frame(frame)
            except Exception:                 # report, keep the sonar running
                self._worker_errors.append(self.print_exception("the sonar thread"))
                self._worker_stop.wait(0.5)

    def _on_frame(self, frame: bytes) -> None:
        try:
            ping = decode_ping(frame)
        except MalformedPing as exc:
            self.malformed_pings += 1
            self._worker_errors.append(f"malformed ping skipped: {exc}")
            return
        self.notify(self.var("PING_DATA"), frame)
        self.notify(self.var("TRANSMIT_ANGLE_GRADS"), float(ping.angle))
        self.notify(self.var("TRANSMIT_ANGLE_DEGS"), ping.angle * 0.9)
        with self._log_lock:
            if self._log is not None:
                try:
                    self._log.write(frame)
                except OSError as exc:
                    self._log.close()
                    self._log = None
                    self.log_status = f"Error (failed to write file: {exc.strerror or exc})"
        if self.debug:
            print(f"{self.alias}: ping {ping.message_id} mode {ping.mode} gain {ping.gain_setting}"
                  f" angle {ping.angle} tx {ping.transmit_duration} period {ping.sample_period}"
                  f" freq {ping.transmit_frequency} samples {ping.number_of_samples}"
                  + (f" sector {ping.start_angle}-{ping.stop_angle} step {ping.num_steps}"
                     f" delay {ping.delay}" if ping.start_angle is not None else "")
                  + f" data {ping.data.tobytes().hex()}", flush=True)


def main(argv: list[str] | None = None) -> int:
    return run_app(iPing360Device, argv)


if __name__ == "__main__":
    sys.exit(main())
