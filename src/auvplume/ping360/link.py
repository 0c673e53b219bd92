"""The sonar link of iPing360Device (thesis Appendix C.5.3): Ping360.ini, its keys' defaults and
checks, the device they open and where its logs go.

``Ping360.ini`` has one ``[parameters]`` section; every key but ``port_type`` may be left out
and then takes the default declared here (the app's ProcessConfig table and README are made
from these declarations).
"""
from __future__ import annotations

import configparser
import ipaddress
from dataclasses import dataclass, fields, replace
from pathlib import Path

from auvplume.tunable import problems, tunable

from .device import Ping360Device, Timeouts
from .log import log_file_name
from .settings import SonarSettings

INI_SECTION = "parameters"
BAUDRATES = (2400, 4800, 9600, 19200, 38400, 57600, 115200)   # the thesis' table


class LinkError(ValueError):
    """A Ping360.ini that cannot be read, or a link parameter that cannot be used; the message
    names the key and where its value came from."""


@dataclass(frozen=True)
class LinkConfig:
    """The link parameters as Ping360.ini and the ProcessConfig block give them (strings and
    numbers), checked; ``source`` says where they came from, for messages."""
    port_type: str | None = tunable(None, "udp or serial (required, here or in Ping360.ini)",
                                    choices=("udp", "serial"))
    serial_port: str = tunable("/dev/ttyS0", "serial port")
    baudrate: int = tunable(115200, "serial baud rate: one of " + ", ".join(map(str, BAUDRATES)))
    sonar_ip: str = tunable("192.168.0.100", "the sonar's IP address")
    udp_port: int = tunable(12345, "the sonar's UDP port", lo=1, hi=65535)
    prefix: str = tunable("", "variable prefix; an underscore is appended unless empty (empty: no"
                          " prefix)")
    log_file_dir: str = tunable("./", "where LOG_ENABLE writes logs")
    source: str = "the defaults"

    def __post_init__(self) -> None:
        if self.port_type is None:
            raise LinkError(f"port_type is required in {self.source} (udp or serial)")
        for name, problem in problems(self)[:1]:
            raise self._bad(name, problem)
        if self.baudrate not in BAUDRATES:
            raise self._bad("baudrate", f"must be one of {', '.join(map(str, BAUDRATES))}")
        if self.sonar_ip != "localhost":
            try:
                ipaddress.ip_address(self.sonar_ip)
            except ValueError:
                raise self._bad("sonar_ip", "is not an IP address") from None
        for name in ("serial_port", "log_file_dir"):
            if not getattr(self, name):
                raise self._bad(name, "is empty")
        if any(c.isspace() for c in self.prefix.strip()):
            raise self._bad("prefix", "MOOS variable names cannot contain spaces")

    def _bad(self, key: str, why: str) -> LinkError:
        return LinkError(f"{key} = {str(getattr(self, key))!r} in {self.source}: {why}")

    @classmethod
    def from_values(cls, values: dict[str, str], source: str) -> LinkConfig:
        """The link from text values (Ping360.ini's, the block's), the rest defaulted."""
        typed = {}
        for f in fields(cls):
            if f.name not in values:
                continue
            text = values[f.name].strip()
            if f.name == "port_type":
                text = text.lower()
            if f.type == "int":
                try:
                    text = int(text)
                except ValueError:
                    raise LinkError(f"{f.name} = {values[f.name]!r} in {source}: not an integer") from None
            typed[f.name] = text
        return cls(**typed, source=source)

    @property
    def log_dir(self) -> Path:
        return Path(self.log_file_dir).expanduser()

    def describe(self) -> str:
        if self.port_type == "udp":
            return f"udp {self.sonar_ip}:{self.udp_port}"
        return f"serial {self.serial_port} at {self.baudrate} baud"

    def open_device(self, settings: SonarSettings, *, auto_transmit: bool | None = None,
                    timeouts: Timeouts = Timeouts()) -> Ping360Device:
        """The (not yet connected) driver of this link."""
        options = dict(settings=settings, auto_transmit=auto_transmit, timeouts=timeouts)
        if self.port_type == "udp":
            return Ping360Device.udp(self.sonar_ip, self.udp_port, **options)
        return Ping360Device.serial(self.serial_port, self.baudrate, **options)

    def with_source(self, source: str) -> LinkConfig:
        return replace(self, source=source)


LINK_KEYS = tuple(f.name for f in fields(LinkConfig) if f.name != "source")


def read_ini(path: Path) -> tuple[dict[str, str], list[str]]:
    """The link keys of a Ping360.ini's [parameters], and the names of keys it does not know."""
    parser = configparser.ConfigParser(interpolation=None)
    try:
        with open(path, encoding="utf-8") as f:
            parser.read_file(f)
    except OSError as exc:
        raise LinkError(f"cannot read {path}: {exc.strerror or exc}") from None
    except configparser.MissingSectionHeaderError:
        raise LinkError(f"{path}: no [{INI_SECTION}] section before the first key") from None
    except configparser.Error as exc:
        raise LinkError(f"{path}: {exc}") from None
    if not parser.has_section(INI_SECTION):
        raise LinkError(f"{path}: no [{INI_SECTION}] section")
    values = dict(parser.items(INI_SECTION))
    unknown = [key for key in values if key not in LINK_KEYS]
    return {k: v for k, v in values.items() if k in LINK_KEYS}, unknown


def new_log_path(directory: Path) -> Path:
    """A new ``ping360_YYMMDD_HHMMSS.bin`` in ``directory`` (made if missing); ``_2``, ``_3``...
    when LOG_ENABLE was toggled more than once within a second. OSError when it cannot be made."""
    directory.mkdir(parents=True, exist_ok=True)
    name = log_file_name()
    path = directory / name
    serial = 1
    while path.exists():
        serial += 1
        path = directory / name.replace(".bin", f"_{serial}.bin")
    return path
