"""pShare's routes: its ``output``/``input`` config and shorthand parsed into a routing table
(plain and wildcard shares, unicast and multicast addresses), and the check of a received
datagram. No sockets here: :mod:`auvplume.moos.share` moves the datagrams.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

from auvplume.moos.codec import DataType, Message, MsgType, ProtocolError, decode_message, wildcard_match

DEFAULT_MULTICAST_ADDRESS = "224.1.1.11"
DEFAULT_MULTICAST_BASE_PORT = 24460
MULTICAST_CHANNELS = 256

class RouteError(ValueError):
    """A share or input description pShare would not accept either."""


def moos_value(text: str, token: str) -> str | None:
    """``MOOSValFromString``: the value of ``token=value`` in a comma list, ignoring case."""
    for part in text.split(","):
        name, sep, value = part.partition("=")
        if sep and name.strip().lower() == token.lower():
            return value.strip()
    return None


@dataclass(frozen=True, order=True)
class Address:
    host: str
    port: int
    multicast: bool = False

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"

    @classmethod
    def parse(cls, text: str) -> "Address":
        """``host:port`` as ``IPV4Address`` reads it."""
        host, sep, port = text.partition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise RouteError(f"{text!r} is not of host:port format")
        return cls(host, int(port))


@dataclass
class Route:
    """One output: where ``src_name`` goes and under which name (``Route`` in pShare)."""

    src_name: str
    dest_name: str
    address: Address
    frequency: float = 0.0
    duration: float = -1.0
    max_shares: int = -1
    created: float = field(default_factory=_time.monotonic)
    last_sent: float = -math.inf
    shares: int = 0

    def same(self, other: "Route") -> bool:
        return (self.src_name, self.dest_name, self.address) == (other.src_name, other.dest_name, other.address)

    def active(self, now: float) -> bool:
        """``Route::IsActive``: inside its duration, under its count and its frequency."""
        if self.duration >= 0 and now - self.created > self.duration:
            return False
        if self.max_shares >= 0 and self.shares >= self.max_shares:
            return False
        return not (self.frequency > 0 and now - self.last_sent < 1.0 / self.frequency)


def is_wildcard(src_name: str) -> bool:
    return any(c in src_name for c in "*?:")


def wildcard_dest(var_pattern: str, dest_prefix: str, key: str) -> str:
    """The name a wildcard share gives ``key`` (``ApplyWildcardRoutes``)."""
    if var_pattern.count("*") == 1 and dest_prefix == "^":
        if var_pattern.startswith("*"):
            return key.partition(var_pattern[1:])[0]
        if var_pattern.endswith("*"):
            return key.partition(var_pattern[:-1])[2]
    return dest_prefix + key


class RoutingTable:
    """pShare's routes: plain ones by variable, wildcard ones by (variable, app) pattern, inputs."""

    def __init__(self, multicast_address: str = DEFAULT_MULTICAST_ADDRESS,
                 multicast_base_port: int = DEFAULT_MULTICAST_BASE_PORT):
        if not 0 < multicast_base_port < 65536 - MULTICAST_CHANNELS:
            raise RouteError(f"multicast_base_port {multicast_base_port} must leave room for "
                             f"{MULTICAST_CHANNELS} channels below 65536")
        self.multicast_address = multicast_address
        self.base_port = multicast_base_port
        self.plain: dict[str, list[Route]] = {}
        self.wildcard: dict[tuple[str, str], list[Route]] = {}
        self.derived: dict[tuple[int, str], Route] = {}   # (id of wildcard route, key) -> its state
        self.inputs: dict[Address, list[str]] = {}        # address -> white list

    # -- addresses ----------------------------------------------------------------------
    def channel(self, text: str) -> Address:
        number = text[len("multicast_"):]
        if not number.isdigit() or int(number) >= MULTICAST_CHANNELS:
            raise RouteError(f"cannot parse {text!r}: channels are multicast_0 to multicast_{MULTICAST_CHANNELS - 1}")
        return Address(self.multicast_address, self.base_port + int(number), True)

    def address(self, route: str) -> Address:
        return self.channel(route) if route.startswith("multicast_") else Address.parse(route)

    def alias(self, address: Address) -> str:
        return f"multicast_{address.port - self.base_port}"

    # -- configuration strings ------------------------------------------------------------
    def add_output_config(self, config: str) -> list[str | tuple[str, str]]:
        """``src_name=X,dest_name=Y,route=A&B[,frequency=F,duration=D,max_shares=N]``; returns
        what must be registered for (names, or (var, app) patterns)."""
        config = config.replace(" ", "")
        src = moos_value(config, "src_name")
        if not src:
            raise RouteError(f"{config!r}: \"src_name\" is a required field")
        dest = moos_value(config, "dest_name") or src
        routes = moos_value(config, "route")
        if not routes:
            raise RouteError(f"{config!r}: \"route\" is a required field")
        frequency = _number(config, "frequency", 0.0)
        duration = _number(config, "duration", -1.0)
        max_shares = int(_number(config, "max_shares", -1))
        addresses = [self.address(r) for r in routes.split("&") if r]
        return [self.add_route(src, dest, a, frequency, duration, max_shares) for a in addresses]

    def add_shorthand_output(self, text: str) -> list[str | tuple[str, str]]:
        """``X->Y:host:port@HZ & Z:multicast_8 & host:port & multicast_2``."""
        src, arrow, rest = text.partition("->")
        src = src.strip()
        if not arrow or not src or not rest.strip():
            raise RouteError(f"short hand {text!r} is not SRC->route & route ...")
        registrations = []
        for whole in rest.split("&"):
            description, _, hz = whole.strip().partition("@")
            frequency = float(hz) if _is_number(hz) else 0.0
            if ":" not in description and "multicast_" not in description:
                raise RouteError(f"short hand {text!r}: not enough parts in route {description!r}")
            parts = description.split(":")
            dest = src
            if parts[-1].startswith("multicast_"):
                if len(parts) > 2:
                    raise RouteError(f"short hand {text!r}: too many parts to the route")
                if len(parts) == 2:
                    dest = parts[0]
                address = self.channel(parts[-1])
            else:
                if len(parts) > 3:
                    raise RouteError(f"short hand {text!r}: too many parts to the route")
                if len(parts) == 3:
                    dest = parts.pop(0)
                address = Address.parse(":".join(parts))
            registrations.append(self.add_route(src, dest or src, address, frequency))
        return registrations

    def add_input_config(self, config: str) -> list[Address]:
        """``route=A&B[,white_list=X&Y*]``: the new addresses to listen on."""
        config = config.replace(" ", "")
        routes = moos_value(config, "route")
        if not routes:
            raise RouteError(f"{config!r}: \"route\" is a required field")
        white_list = [p for p in (moos_value(config, "white_list") or "").split("&") if p]
        added = []
        for route in filter(None, routes.split("&")):
            address = self.address(route)
            if address in self.inputs:
                raise RouteError(f"already listening on {address}")
            self.inputs[address] = white_list
            added.append(address)
        return added

    def add_route(self, src: str, dest: str, address: Address, frequency: float = 0.0,
                  duration: float = -1.0, max_shares: int = -1) -> str | tuple[str, str]:
        src, dest = src.strip(), dest.strip()
        if not is_wildcard(src):
            route = Route(src, dest, address, frequency, duration, max_shares)
            routes = self.plain.setdefault(src, [])
            self._add_or_refresh(routes, route)
            return src
        var_pattern, _, app_pattern = src.partition(":")
        dest = "" if any(c in dest for c in "*?") else dest
        route = Route(var_pattern, dest, address, frequency, duration, max_shares)
        self._add_or_refresh(self.wildcard.setdefault((var_pattern, app_pattern or "*"), []), route)
        return var_pattern, app_pattern or "*"

    @staticmethod
    def _add_or_refresh(routes: list[Route], route: Route) -> None:
        """A route stated again replaces the old one (resetting its timer), as pShare does."""
        for i, old in enumerate(routes):
            if old.same(route):
                routes[i] = route
                return
        routes.append(route)

    # -- routing -----------------------------------------------------------------------------
    def routes_for(self, key: str, source: str) -> list[Route]:
        found = list(self.plain.get(key, ()))
        for (var_pattern, app_pattern), routes in self.wildcard.items():
            if wildcard_match(var_pattern, key) and wildcard_match(app_pattern, source):
                for route in routes:
                    state = self.derived.get((id(route), key))
                    if state is None or state.created < route.created:
                        state = Route(key, wildcard_dest(var_pattern, route.dest_name, key), route.address,
                                      route.frequency, route.duration, route.max_shares, route.created)
                        self.derived[(id(route), key)] = state
                    found.append(state)
        return found

    def shares(self, key: str, source: str) -> bool:
        """Whether this pShare sends ``key`` from ``source`` out (so must not post it back)."""
        return key in self.plain or any(wildcard_match(v, key) and wildcard_match(a, source)
                                        for v, a in self.wildcard)

    # -- summaries ---------------------------------------------------------------------------
    def output_summary(self) -> str:
        """``PSHARE_OUTPUT_SUMMARY`` as pShare writes it (plain routes by name)."""
        items = []
        for name in sorted(self.plain):
            targets = [f"{r.dest_name}:{r.address}" + (f":{self.alias(r.address)}" if r.address.multicast else "")
                       for r in self.plain[name]]
            items.append(f"{name}->" + " & ".join(targets))
        return ", ".join(items)

    def input_summary(self) -> str:
        return ",".join(f"{a}" + (f":{self.alias(a)}" if a.multicast else "") for a in sorted(self.inputs))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _number(config: str, token: str, default: float) -> float:
    value = moos_value(config, token)
    if value is None or value == "":
        return default
    try:
        number = float(value)
    except ValueError:
        raise RouteError(f"{config!r}: {token} = {value!r} is not a number") from None
    if not math.isfinite(number):
        raise RouteError(f"{config!r}: {token} = {value!r} is not finite")
    return number


def check_datagram(data: bytes) -> Message:
    """The one message a pShare datagram holds; ``ProtocolError`` saying why not."""
    message, end = decode_message(data, 0, len(data))
    if end != len(data):
        raise ProtocolError(f"{len(data) - end} bytes after the message")
    if message.msg_type != MsgType.NOTIFY:
        raise ProtocolError(f"message type {message.msg_type!r} is not a notification")
    if message.data_type not in (DataType.DOUBLE, DataType.STRING, DataType.BINARY):
        raise ProtocolError(f"data type {message.data_type!r} is not D, S or B")
    if not message.key or any(c in message.key for c in " \t\r\n,\0"):
        raise ProtocolError(f"variable name {message.key!r} is empty or has blanks, commas or NULs")
    if not math.isfinite(message.time):
        raise ProtocolError(f"time {message.time} is not finite")
    return message
