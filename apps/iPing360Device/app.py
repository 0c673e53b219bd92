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

import configparser
import ipaddress
import sys
import threading
import traceback
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from auvplume.moos.app import ConfigError, MOOSApp, Param, Var, run_app
from auvplume.moos.mail import Mail, MailError, message_text, number_value, sonar_prefix
from auvplume.ping360 import device as dev
from auvplume.ping360.log import LogWriter, log_file_name
from auvplume.ping360.messages import MalformedPing, decode_ping
from auvplume.ping360.settings import SettingsError, SonarSettings

INI_NAME = "Ping360.ini"
INI_SECTION = "parameters"
BAUDRATES = (2400, 4800, 9600, 19200, 38400, 57600, 115200)
LINK_KEYS = ("port_type", "serial_port", "baudrate", "sonar_ip", "udp_port", "prefix",
             "log_file_dir")
LINK_DEFAULTS = {"serial_port": "/dev/ttyS0", "baudrate": "115200", "sonar_ip": "192.168.0.100",
                 "udp_port": "12345", "prefix": "", "log_file_dir": "./"}

# STATE values
DB_DISCONNECTED = "DB Disconnected"
DB_CONNECTED = "DB Connected"
READY = "Ready to Transmit"
TRANSMITTING = "Transmitting"
NOT_RESPONDING = "Sonar Not Responding"

# Input variables: suffix -> (type, lo, hi, default, description). Ranges are inclusive except
# RANGE's lower end. MOOS carries them all as doubles.
INPUTS = {
    "DEVICE_COMMS_ENABLE": ("int", 0, 1, 0, "1 opens the link and configures the sonar, 0 closes it"),
    "TRANSMIT_ENABLE": ("int", 0, 1, 0, "1 pings, 0 stops pinging"),
    "START_ANGLE_GRADS": ("int", 0, 400, 350, "sector start, inclusive; the sector runs clockwise"
                          " from start to stop (400 is 0)"),
    "STOP_ANGLE_GRADS": ("int", 0, 400, 50, "sector stop, inclusive"),
    "NUM_STEPS": ("int", 1, 10, 1, "grads (0.9 degree motor steps) between pings"),
    "GAIN": ("int", 0, 2, 1, "0 low, 1 normal, 2 high"),
    "RANGE": ("float", 0, 50, 15.0, "metres, > 0; sets the sample period (and, at short ranges,"
              " fewer samples) and the transmit duration as Ping Viewer does"),
    "SPEED_OF_SOUND": ("float", 1450, 1550, 1500.0, "m/s, for the range calculation"),
    "TRANSMIT_FREQUENCY": ("int", 500, 1000, 750, "kHz (650-850 is practical)"),
    "NUMBER_OF_SAMPLES": ("int", 1, 1200, 600, "samples per ping"),
    "LOG_ENABLE": ("int", 0, 1, 0, "1 starts a new Ping Viewer log ping360_YYMMDD_HHMMSS.bin in"
                   " log_file_dir, 0 closes it"),
    "DEBUG_ENABLE": ("int", 0, 1, 0, "1 prints every ping's fields and data on stdout"),
}

APP_DIR = Path(__file__).resolve().parent


@dataclass(frozen=True)
class LinkConfig:
    port_type: str
    serial_port: str
    baudrate: int
    sonar_ip: str
    udp_port: int
    prefix: str            # with the underscore rule applied
    log_file_dir: Path
    source: str            # where the values came from, for messages

    def describe(self) -> str:
        if self.port_type == "udp":
            return f"udp {self.sonar_ip}:{self.udp_port}"
        return f"serial {self.serial_port} at {self.baudrate} baud"


def read_ini(path: Path) -> tuple[dict[str, str], list[str]]:
    """The [parameters] of a Ping360.ini, and the names of keys it does not know."""
    parser = configparser.ConfigParser(interpolation=None)
    try:
        with open(path, encoding="utf-8") as f:
            parser.read_file(f)
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror or exc}") from None
    except configparser.MissingSectionHeaderError:
        raise ConfigError(f"{path}: no [{INI_SECTION}] section before the first key") from None
    except configparser.Error as exc:
        raise ConfigError(f"{path}: {exc}") from None
    if not parser.has_section(INI_SECTION):
        raise ConfigError(f"{path}: no [{INI_SECTION}] section")
    values = dict(parser.items(INI_SECTION))
    unknown = [key for key in values if key not in LINK_KEYS]
    return {k: v for k, v in values.items() if k in LINK_KEYS}, unknown


def link_config(values: dict[str, str], source: str) -> LinkConfig:
    """Validate the link parameters; a ConfigError names the parameter and the source."""
    def bad(key: str, why: str) -> ConfigError:
        return ConfigError(f"{key} = {values.get(key, '')!r} in {source}: {why}")

    merged = {**LINK_DEFAULTS, **{k: v.strip() for k, v in values.items()}}
    port_type = merged.get("port_type", "").lower()
    if "port_type" not in values:
        raise ConfigError(f"port_type is required in {source} (udp or serial)")
    if port_type not in ("udp", "serial"):
        raise bad("port_type", "must be 'udp' or 'serial'")
    try:
        baudrate = int(merged["baudrate"])
    except ValueError:
        raise bad("baudrate", "not an integer") from None
    if baudrate not in BAUDRATES:
        raise bad("baudrate", f"must be one of {', '.join(map(str, BAUDRATES))}")
    sonar_ip = merged["sonar_ip"]
    try:
        ipaddress.ip_address(sonar_ip)
    except ValueError:
        if sonar_ip != "localhost":
            raise bad("sonar_ip", "not an IP address") from None
    try:
        udp_port = int(merged["udp_port"])
    except ValueError:
        raise bad("udp_port", "not an integer") from None
    if not 1 <= udp_port <= 65535:
        raise bad("udp_port", "must be within 1..65535")
    if not merged["serial_port"]:
        raise bad("serial_port", "empty")
    prefix = merged["prefix"]
    if any(c.isspace() for c in prefix.strip()):
        raise bad("prefix", "MOOS variable names cannot contain spaces")
    if not merged["log_file_dir"]:
        raise bad("log_file_dir", "empty")
    return LinkConfig(port_type, merged["serial_port"], baudrate, sonar_ip, udp_port,
                      sonar_prefix(prefix), Path(merged["log_file_dir"]).expanduser(), source)


def parse_input(name: str, suffix: str, value) -> float | int:
    """A run-time input (a number, or a string holding one) within its range; MailError (a
    ValueError) names the variable. Angles come back modulo 400."""
    kind, lo, hi, _, _ = INPUTS[suffix]
    if suffix == "RANGE":
        value = number_value(name, value)
        if not lo < value <= hi:
            raise MailError(f"{name} = {value:g} is out of range: more than {lo} up to {hi} m")
        return value
    value = number_value(name, value, lo, hi, integer=kind == "int")
    return value % 400 if suffix in ("START_ANGLE_GRADS", "STOP_ANGLE_GRADS") else value


def read_input(suffix: str, msg) -> float | int:
    """The value of an input message; MOOS carries them as doubles (a string holding a number
    is accepted too)."""
    if msg.is_binary():
        raise MailError(f"{msg.key()} must be a number, not binary data")
    return parse_input(msg.key(), suffix, msg.double() if msg.is_double() else message_text(msg))


class iPing360Device(MOOSApp):
    NAME = "iPing360Device"
    SUMMARY = "drive a Blue Robotics Ping360 sonar and publish its pings (thesis Appendix C.5.3)"
    DESCRIPTION = ("Link parameters come from Ping360.ini beside the app (or config_file); the "
                   "same keys in this block override it. Variable names carry the prefix.")
    DEFAULT_APP_TICK = 10.0
    DEFAULT_COMMS_TICK = 10
    PARAMETERS = [
        Param("config_file", "string", None, "the Ping360.ini to read (relative to the mission"
              " file); default: the one beside the app"),
        Param("port_type", "string", None, "udp or serial (required, here or in Ping360.ini)",
              choices=("udp", "serial")),
        Param("serial_port", "string", None, "serial port (Ping360.ini default /dev/ttyS0)"),
        Param("baudrate", "int", None, "one of 2400, 4800, 9600, 19200, 38400, 57600, 115200"
              " (default 115200)"),
        Param("sonar_ip", "string", None, "the sonar's IP address (default 192.168.0.100)"),
        Param("udp_port", "int", None, "the sonar's UDP port (default 12345)"),
        Param("prefix", "string", None, "variable prefix; an underscore is appended unless"
              " empty (default empty: no prefix; an empty value here keeps Ping360.ini's)"),
        Param("log_file_dir", "string", None, "where LOG_ENABLE writes logs (default ./)"),
        Param("auto_transmit", "string", "auto", "auto: firmware auto-transmit (2301) when the"
              " firmware is newer than 3.3.0; true/false to force it on/off",
              choices=("auto", "true", "false")),
        Param("reply_timeout", "double", 0.5, "seconds allowed beyond the expected time for a"
              " sonar reply before it counts as missed", lo=1e-3),
        Param("retry_backoff_max", "double", 8.0, "longest wait, in seconds, between attempts to"
              " reach a sonar that stopped answering", lo=1e-3),
    ]
    SUBSCRIBES = [Var(f"[PREFIX_]{suffix}", "double",
                      f"{desc} ({lo}..{hi}, default {default})")
                  for suffix, (kind, lo, hi, default, desc) in INPUTS.items()]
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
        self.values = {suffix: spec[3] for suffix, spec in INPUTS.items()}
        self.settings = SonarSettings()
        self.device: dev.Ping360Device | None = None
        self._worker: threading.Thread | None = None
        self._worker_stop = threading.Event()
        self._worker_errors: list[str] = []
        self._log_lock = threading.Lock()
        self._log: LogWriter | None = None
        self.log_status = "Disabled"
        self.last_error = ""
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
        self.prefix = self.link.prefix
        self.auto_transmit = {"auto": None, "true": True, "false": False}[self.param("auto_transmit")]
        reply = self.param("reply_timeout")
        backoff = self.param("retry_backoff_max")
        self.timeouts = dev.Timeouts(reply=reply, backoff_initial=min(0.5, backoff),
                                     backoff_max=backoff)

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
        self._error(f"{text}; keeping {self.values[name[len(self.prefix):]]}")

    # -- MOOS hooks -------------------------------------------------------------------------

    def on_connect(self) -> None:
        self._published.clear()        # publish STATE, LOG_STATUS, LAST_ERROR again
        self._publish_status()

    def iterate(self) -> None:
        while self._worker_errors:
            text = self._worker_errors.pop(0)
            self.report_run_warning(text)
            self._error(text)
        device = self.device
        if device is not None and device.error_count != self._device_errors_seen:
            self._device_errors_seen = device.error_count
            if device.last_error:
                self._error(device.last_error)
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
        if self.last_error:
            lines.append(f"last error: {self.last_error}")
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
        for suffix, value in (("STATE", self.state()), ("LOG_STATUS", self.log_status),
                              ("LAST_ERROR", self.last_error)):
            if self._published.get(suffix) != value:
                self._published[suffix] = value
                self.notify(self.var(suffix), value)

    def _error(self, text: str) -> None:
        self.last_error = text
        self._published.pop("LAST_ERROR", None)      # publish even a repeat of the same error
        self.report_event(text)
        self._publish_status()

    # -- inputs -----------------------------------------------------------------------------

    def _set_setting(self, suffix: str, value) -> None:
        values = {**self.values, suffix: value}
        try:
            settings = SonarSettings(
                gain=values["GAIN"], range_m=float(values["RANGE"]),
                speed_of_sound=float(values["SPEED_OF_SOUND"]),
                transmit_frequency=values["TRANSMIT_FREQUENCY"],
                number_of_samples=values["NUMBER_OF_SAMPLES"],
                start_angle=values["START_ANGLE_GRADS"], stop_angle=values["STOP_ANGLE_GRADS"],
                num_steps=values["NUM_STEPS"])
        except SettingsError as exc:
            self._error(f"{self.var(suffix)} = {value:g} refused: {exc}; keeping {self.values[suffix]}")
            return
        self.values[suffix] = value
        self.settings = settings
        if self.device is not None:
            self.device.configure(settings)

    def _set_comms(self, value: int) -> None:
        self.values["DEVICE_COMMS_ENABLE"] = value
        if value and self.device is None:
            link = self.link
            if link.port_type == "udp":
                device = dev.Ping360Device.udp(link.sonar_ip, link.udp_port, settings=self.settings,
                                               auto_transmit=self.auto_transmit,
                                               timeouts=self.timeouts)
            else:
                device = dev.Ping360Device.serial(link.serial_port, link.baudrate,
                                                  settings=self.settings,
                                                  auto_transmit=self.auto_transmit,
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
        directory = self.link.log_file_dir
        try:
            directory.mkdir(parents=True, exist_ok=True)
            name = log_file_name()
            path = directory / name
            serial = 1
            while path.exists():             # LOG_ENABLE toggled twice within a second
                serial += 1
                path = directory / name.replace(".bin", f"_{serial}.bin")
            self._log = LogWriter(path)
            info = self.device.device_information_frame if self.device is not None else None
            if info is not None:
                self._log.write(info)        # as Ping Viewer's logs begin
        except OSError as exc:
            self._log = None
            self.log_status = f"Error (failed to open file in {directory}: {exc.strerror or exc})"
            self._error(f"LOG_ENABLE: {self.log_status}")
            return
        self.log_status = f"Logging: {path.resolve()}"

    # -- the sonar thread -------------------------------------------------------------------

    def _poll_device(self, device: dev.Ping360Device) -> None:
        while not self._worker_stop.is_set():
            try:
                for frame in device.poll(0.05):
                    self._on_frame(frame)
            except Exception as exc:          # report, keep the sonar running
                text = f"sonar thread: {type(exc).__name__}: {exc}"
                print(f"{self.alias}: {text}", file=sys.stderr)
                traceback.print_exc()
                self._worker_errors.append(text)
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
