"""``auvplume share mission.moos [alias]``: pShare, to carry MOOS variables between communities.

Wire- and config-compatible with essential-moos' pShare (moos-ivp-formats.md §8): every shared
message goes as one UDP datagram holding one message serialised as ``CMOOSMsg::Serialize`` does
(``codec.encode_message``), its key already renamed to the destination name, its source, time and
community kept. ``ProcessConfig`` keys, as pShare reads them:

* ``output = src_name = X, dest_name = Y, route = host:port & multicast_N & ...`` (optional
  ``frequency``, ``duration``, ``max_shares``; no ``dest_name`` keeps the name), or the shorthand
  ``output = X->Y:host:port@HZ & Z:multicast_8 & host:port``;
* wildcard shares: a ``src_name`` with ``*``, ``?`` or ``:`` is ``var_pattern[:app_pattern]``
  (app pattern ``*`` when left out); the ``dest_name`` is then a prefix of the variable's name,
  none when it has a wildcard itself, and ``^`` with one ``*`` in the pattern forwards ``A_X`` as
  what the ``*`` matched;
* ``input = route = host:port & multicast_N [, white_list = A & B*]``;
* ``multicast_address`` (default 224.1.1.11) and ``multicast_base_port`` (default 24460):
  channel ``multicast_N`` is that group on port base + N;
* ``verbose``.

The command line is pShare's: ``-o=<outputs>`` and ``-i=<inputs>`` (shorthand, comma
separated), ``--verbose``, ``--multicast_base_port=N``, ``--multicast_address=IP``, and the
usual ``--moos_host/--moos_port/--moos_name``. ``<ALIAS>_CMD = cmd=output,...`` or
``cmd=input,...`` adds routes at run time (what uFldNodeBroker and uFldShoreBroker post), as it
does pShare. It posts ``PSHARE_OUTPUT_SUMMARY`` and ``PSHARE_INPUT_SUMMARY`` every second in
pShare's format, and (new) ``PSHARE_STATUS``: its counts, ``sent=..,received=..,posted=..,
refused_bad=..,refused_oversized=..,not_sent_oversized=..,echoes=..,not_white_listed=..``.

Differences from pShare, on purpose:

* a unicast input listens on the route's host only (``localhost:9200`` accepts datagrams from
  this machine only; use the machine's address or ``0.0.0.0:9200`` to listen on a network),
  where pShare listens on every interface whatever the host says;
* nothing from the network is trusted: a datagram over the 48 kB a pShare ever sends, or that is
  not exactly one well-formed NOTIFY with a name, a known type and a finite time, is refused,
  counted (``refused_oversized``, ``refused_bad``) and reported on stderr; the rest go on;
* a received variable this pShare itself shares (by name or by wildcard) is not posted, so two
  pShares cannot bounce it between them (pShare checks only its plain registrations);
* a wildcard share matches each message's variable and source every time (pShare, once a
  variable matched, forwards it from any source).
"""
from __future__ import annotations

import select
import signal
import socket
import sys
import threading
import time as _time
from functools import partial

from auvplume import moos as pymoos
from auvplume.moos import console
from auvplume.moos.codec import Message, MsgType, ProtocolError, encode_message, wildcard_match
from auvplume.moos.mission import ConfigError, MissionFile
from auvplume.moos.share_routes import (
    DEFAULT_MULTICAST_ADDRESS, DEFAULT_MULTICAST_BASE_PORT, Address, RouteError, RoutingTable,
    check_datagram, moos_value,
)

PROG = "auvplume share"
MAX_UDP_SIZE = 48 * 1024          # pShare forwards nothing larger (MAX_UDP_SIZE in Share.cpp)
RECEIVE_BUFFER = 64 * 1024        # larger than any UDP datagram over IPv4
SUMMARY_PERIOD = 1.0
STATUS_COUNTS = ("sent", "received", "posted", "refused_bad", "refused_oversized",
                 "not_sent_oversized", "echoes", "not_white_listed")

say = partial(console.say, prog=PROG)



class Share:
    """pShare on the pymoos-API client: mail out as datagrams, datagrams in as mail."""

    def __init__(self, name: str, table: RoutingTable, verbose: bool = False):
        self.name = name
        self.table = table
        self.verbose = verbose
        self.command_key = f"{name.upper()}_CMD"
        self.counts = dict.fromkeys(STATUS_COUNTS, 0)
        self.lock = threading.Lock()
        self.started = pymoos.time()
        self.stop_event = threading.Event()
        self.listeners: dict[Address, threading.Thread] = {}
        self.sockets: dict[Address, socket.socket] = {}
        self.unicast_out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.unicast_out.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 * 64 * 1024)
        self.multicast_out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.multicast_out.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        self.multicast_out.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
        self.resolved: dict[str, str] = {}
        self.comms = pymoos.comms()
        self.comms.fake_source(True)
        self.comms.set_on_connect_callback(self.on_connect)
        self.comms.set_on_mail_callback(self.on_mail)

    # -- MOOS side ----------------------------------------------------------------------------
    def on_connect(self) -> bool:
        self.comms.register(self.command_key, 0.0)
        with self.lock:
            for name in self.table.plain:
                self.comms.register(name, 0.0)
            for var_pattern, app_pattern in self.table.wildcard:
                self.comms.register(var_pattern, app_pattern, 0.0)
        return True

    def register(self, registrations) -> None:
        for item in registrations:
            if isinstance(item, tuple):
                self.comms.register(item[0], item[1], 0.0)
            else:
                self.comms.register(item, 0.0)

    def on_mail(self) -> bool:
        for msg in self.comms.fetch():
            try:
                if msg.name() == self.command_key:
                    self.command(msg)
                else:
                    self.forward(msg.message)
            except Exception as err:  # one bad message or route never stops the others
                say(f"could not share {msg.name()}: {err}")
        return True

    def command(self, msg) -> None:
        """``cmd=output,...`` / ``cmd=input,...``, from after this pShare started (as pShare)."""
        if msg.time() < self.started or not msg.is_string():
            return
        text = msg.string()
        cmd = (moos_value(text, "cmd") or "").lower()
        try:
            with self.lock:
                if cmd == "output":
                    self.register(self.table.add_output_config(text))
                elif cmd == "input":
                    for address in self.table.add_input_config(text):
                        self.listen(address)
                else:
                    raise RouteError(f"cmd=X - X was neither \"output\" or \"input\" in {text!r}")
        except (RouteError, OSError) as err:
            say(f"failed to parse dynamic request {text!r}: {err}")

    def forward(self, message: Message) -> None:
        now = _time.monotonic()
        with self.lock:
            routes = [r for r in self.table.routes_for(message.key, message.source) if r.active(now)]
        for route in routes:
            out = Message(MsgType.NOTIFY, message.data_type, route.dest_name, message.id, message.source,
                          message.source_aux, message.community, message.time, message.double,
                          message.double_aux, message.payload)
            data = encode_message(out)
            if len(data) > MAX_UDP_SIZE:
                self.count("not_sent_oversized")
                say(f"{message.key}: message size {len(data)} exceeded payload size of "
                    f"{MAX_UDP_SIZE // 1024} kB - not forwarding")
                continue
            sender = self.multicast_out if route.address.multicast else self.unicast_out
            try:
                sender.sendto(data, (self.numeric(route.address.host), route.address.port))
            except OSError as err:
                say(f"cannot send {message.key} to {route.address}: {err}")
                continue
            route.last_sent, route.shares = now, route.shares + 1
            self.count("sent")
            if self.verbose:
                say(f"sending {message.key!r} as {route.dest_name!r} to {route.address}")

    def numeric(self, host: str) -> str:
        if host not in self.resolved:
            self.resolved[host] = socket.gethostbyname(host)
        return self.resolved[host]

    def count(self, what: str) -> None:
        with self.lock:
            self.counts[what] += 1

    def status(self) -> str:
        with self.lock:
            return ",".join(f"{k}={v}" for k, v in self.counts.items())

    # -- network side -------------------------------------------------------------------------
    def listen(self, address: Address) -> None:
        """Bind the input (raising OSError at once) and read it on a thread of its own."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 64 * 1024 * 28)
        host = self.numeric(address.host)
        sock.bind((host, address.port))
        if address.multicast:
            membership = socket.inet_aton(host) + socket.inet_aton("0.0.0.0")
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
        self.sockets[address] = sock
        white_list = self.table.inputs.get(address, [])
        thread = threading.Thread(target=self._read, args=(sock, address, white_list),
                                  name=f"pShare input {address}", daemon=True)
        self.listeners[address] = thread
        thread.start()

    def _read(self, sock: socket.socket, address: Address, white_list: list[str]) -> None:
        while not self.stop_event.is_set():
            ready, _, _ = select.select([sock], [], [], 0.2)
            if not ready:
                continue
            try:
                data, sender = sock.recvfrom(RECEIVE_BUFFER)
            except OSError:
                continue
            self.receive(data, f"{sender[0]}:{sender[1]}", white_list)

    def receive(self, data: bytes, sender: str, white_list: list[str]) -> None:
        self.count("received")
        if len(data) > MAX_UDP_SIZE:
            self.count("refused_oversized")
            say(f"refused a datagram of {len(data)} bytes from {sender}: over the "
                f"{MAX_UDP_SIZE // 1024} kB a pShare sends")
            return
        try:
            message = check_datagram(data)
        except ProtocolError as err:
            self.count("refused_bad")
            say(f"refused a datagram of {len(data)} bytes from {sender}: {err}")
            return
        if white_list and not any(wildcard_match(p, message.key) for p in white_list):
            self.count("not_white_listed")
            return
        with self.lock:
            echo = self.table.shares(message.key, message.source)
        if echo:
            self.count("echoes")
            return
        if self.comms.post(message):
            self.count("posted")
            if self.verbose:
                say(f"forwarding share of {message.key!r} from {message.source} ({sender})")

    # -- main loop ------------------------------------------------------------------------------
    def run(self, host: str, port: int, lifetime: float | None = None) -> int:
        def on_signal(_signum, _frame):
            self.stop_event.set()

        previous = {}
        if threading.current_thread() is threading.main_thread():
            previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
        try:
            for address in list(self.table.inputs):
                self.listen(address)
        except OSError as err:
            say(f"cannot listen on {address}: {err}")
            return 1
        say(self.describe())
        self.comms.run(host, port, self.name)
        started = _time.monotonic()
        try:
            while not self.stop_event.wait(SUMMARY_PERIOD):
                if self.comms.is_connected():
                    with self.lock:
                        outputs, inputs = self.table.output_summary(), self.table.input_summary()
                    self.comms.notify("PSHARE_OUTPUT_SUMMARY", outputs)
                    self.comms.notify("PSHARE_INPUT_SUMMARY", inputs)
                    self.comms.notify("PSHARE_STATUS", self.status())
                if lifetime is not None and _time.monotonic() - started > lifetime:
                    break
        finally:
            self.stop_event.set()
            self.comms.close()
            for sock in (*self.sockets.values(), self.unicast_out, self.multicast_out):
                sock.close()
            for s, handler in previous.items():
                signal.signal(s, handler)
        say(f"stopped: {self.status()}")
        return 0

    def describe(self) -> str:
        lines = ["routes:"]
        for name, routes in sorted(self.table.plain.items()):
            for r in routes:
                kind = f"[{self.table.alias(r.address)}]" if r.address.multicast else "[udp]"
                rate = "every notification" if r.frequency == 0 else f"@ {r.frequency:g}Hz"
                lines.append(f"  {name} --> {r.address} as {r.dest_name} {kind} {rate}")
        for (var_pattern, app_pattern), routes in sorted(self.table.wildcard.items()):
            for r in routes:
                lines.append(f"  variables matching {var_pattern!r} from {app_pattern!r} --> {r.address} "
                             f"as {r.dest_name or ''}<name>")
        for address, white_list in sorted(self.table.inputs.items()):
            kind = f"[{self.table.alias(address)}]" if address.multicast else "[udp]"
            lines.append(f"  <-- {address} {kind}" + (f" white list {' & '.join(white_list)}" if white_list else ""))
        return "\n".join(lines)


USAGE = """\
usage: auvplume share [MissionFile] [AppName] [-o=<outputs>] [-i=<inputs>] [--verbose]
                      [--multicast_base_port=N] [--multicast_address=IP]
                      [--moos_host=H] [--moos_port=P] [--moos_name=NAME] [--lifetime=S]

pShare: shares MOOS variables between communities over UDP (one message per datagram).
Outputs on the command line are the shorthand 'SRC->[DEST:]host:port[@HZ] & [DEST:]multicast_N',
several joined by commas; inputs 'host:port & multicast_N'. ProcessConfig = AppName (default
pShare) takes output = src_name=X,dest_name=Y,route=host:port&multicast_N (or the shorthand) and
input = route=host:port&multicast_N[,white_list=A&B*]. --lifetime=S stops after S seconds.
"""

EXAMPLE = """\
ProcessConfig = pShare
{
  // simple forward of X to A on channel 8
  output = src_name = X, dest_name = A, route = multicast_8
  // simple forward of Y to B on a udp address
  output = src_name = Y, dest_name = B, route = localhost:9010
  // the shorthand: NODE_REPORT_LOCAL as NODE_REPORT to the shoreside, at most 4 Hz
  output = NODE_REPORT_LOCAL->NODE_REPORT:localhost:9200@4
  // every VIEW_* variable, any source, under its own name
  output = src_name = VIEW_*, route = localhost:9200
  // setting up inputs
  input = route = localhost:9201 & multicast_9
  input = route = localhost:9202, white_list = DEPLOY & RETURN & MOOS_MANUAL_OVERRIDE
  multicast_base_port = 24460
  multicast_address = 224.1.1.11
}
"""

INTERFACE = """\
pShare (auvplume share)
Subscriptions:
  <APPNAME>_CMD            string  cmd=output,src_name=..,route=.. | cmd=input,route=..
  every shared variable    any     forwarded as one UDP datagram per message
Publications:
  PSHARE_OUTPUT_SUMMARY    string  X->Y:host:port & Z:224.1.1.11:24468:multicast_8, ...
  PSHARE_INPUT_SUMMARY     string  localhost:9201,224.1.1.11:24469:multicast_9
  PSHARE_STATUS            string  (new) sent=N,received=N,posted=N,refused_bad=N,
                                   refused_oversized=N,not_sent_oversized=N,echoes=N,not_white_listed=N
  every received variable  any     posted under the sender's source and time
"""


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    options: dict[str, str] = {}
    positional: list[str] = []
    for arg in argv:
        if arg in ("-h", "--help"):
            print(USAGE, end="")
            return 0
        if arg in ("-e", "--example"):
            print(EXAMPLE, end="")
            return 0
        if arg in ("--interface",):
            print(INTERFACE, end="")
            return 0
        name, sep, value = arg.partition("=")
        if arg == "--verbose":
            options["verbose"] = "true"
        elif sep and name in ("-o", "-i", "--multicast_base_port", "--multicast_address", "--moos_host",
                              "--moos_port", "--moos_name", "--moos_file", "--lifetime"):
            options[name.lstrip("-")] = value
        elif arg.startswith("--moos_"):
            continue
        elif arg.startswith("-"):
            print(f"{PROG}: unknown option {arg}\n\n{USAGE}", file=sys.stderr, end="")
            return 2
        else:
            positional.append(arg)
    mission_path = options.get("moos_file") or (positional[0] if positional else None)
    alias = options.get("moos_name") or (positional[1] if len(positional) > 1 else "pShare")
    try:
        mission = MissionFile.load(mission_path) if mission_path else None
        block = mission.process_config(alias) if mission else None
        if mission is not None:
            pymoos.set_moos_timewarp(mission.time_warp)

        def setting(key: str, default: str) -> str:
            if key in options:
                return options[key]
            return (block.get(key) if block else None) or default

        table = RoutingTable(setting("multicast_address", DEFAULT_MULTICAST_ADDRESS),
                             int(setting("multicast_base_port", str(DEFAULT_MULTICAST_BASE_PORT))))
        verbose = setting("verbose", "false").lower() == "true"
        lifetime = float(options["lifetime"]) if "lifetime" in options else None
        host = options.get("moos_host") or (mission.server_host if mission else "localhost")
        port = int(options.get("moos_port") or (mission.server_port if mission else 9000))
    except (ConfigError, OSError, ValueError) as err:
        print(f"{PROG}: {err}", file=sys.stderr)
        return 2
    entries: list[tuple[str, str, str]] = []    # (text, where, kind)
    if block:
        # a block's output is long hand when it says "route" (pShare's test), else shorthand
        entries += [(v, line.where(), "output" if "route" in v or "Route" in v else "shorthand")
                    for v, line in block.entries("output")]
        entries += [(v, line.where(), "input") for v, line in block.entries("input")]
        for key in block.unused_keys():
            if key.lower() not in ("multicast_address", "multicast_base_port", "verbose"):
                say(f"warning: unknown parameter {key!r} in ProcessConfig = {alias}")
    entries += [(o, "-o", "shorthand") for o in options.get("o", "").split(",") if o.strip()]
    entries += [(f"route={i}", "-i", "input") for i in options.get("i", "").split(",") if i.strip()]
    parsers = {"output": table.add_output_config, "shorthand": table.add_shorthand_output,
               "input": table.add_input_config}
    for text, where, kind in entries:
        try:
            parsers[kind](text)
        except RouteError as err:
            say(f"error: {err} ({where}); this share is left out")
    return Share(alias, table, verbose).run(host, port, lifetime)


if __name__ == "__main__":
    sys.exit(main())
