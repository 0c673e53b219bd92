"""A Ping360 emulator: answers the device's protocol over UDP and over a pseudo-terminal.

The device side of ping360-protocol.md §2: general_request (device_information,
protocol_version, device_data), transducer (2601 -> 2300), auto_transmit (2602 -> a stream of
2301 scanning the clockwise arc start..stop and back, as ``settings.SectorScan`` defines it:
both ends inclusive, edges not repeated, start == stop a whole turn), motor_off (2903 -> ack) and reset (2600); anything else gets
a nack. Timing follows the real device: the head turns at 400 grads per 2.4 s, a ping listens
for number_of_samples * sample_period * 25 ns and then needs ~30 ms to process and send (the pool
logs show a median 47 ms between pings at 5–10 m). ``speedup`` divides every delay.

Intensities come from :class:`auvplume.ping360.scene.Scene`, seen from a vehicle pose taken from
a MOOSDB (NAV_X, NAV_Y, NAV_HEADING, NAV_DEPTH) or from a scripted track. Firmware newer than
3.3.0 supports auto_transmit/motor_off (as Ping Viewer decides); older firmware nacks them, so
drivers can be exercised with and without auto-transmit.

``auvplume ping360 sim --udp PORT | --pty [LINK]`` runs it (``ping360.sim_cli``); :class:`Ping360Simulator`
embeds it; its links are ``ping360.sim_links``.
"""
from __future__ import annotations

import queue
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from auvplume.ping360 import messages as m
from auvplume.ping360.scene import Pose, Scene, default_scene
from auvplume.ping360.settings import SectorScan
from auvplume.ping360.sim_links import LOOP_POLL_S, _PtyLink, _UdpLink
from auvplume.ping360.units import GRADS_PER_TURN, TICK_SECONDS

GRADS = GRADS_PER_TURN


# --------------------------------------------------------------------------------------------
# Device model


@dataclass(frozen=True)
class Firmware:
    """Firmware identity; newer than 3.3.0 means auto_transmit (2602/2301) and motor_off."""
    major: int = 3
    minor: int = 3
    patch: int = 1
    revision: int = 67

    @classmethod
    def parse(cls, text: str) -> "Firmware":
        try:
            major, minor, patch = (int(part) for part in text.split("."))
        except ValueError:
            raise ValueError(f"firmware version {text!r} is not MAJOR.MINOR.PATCH") from None
        if not all(0 <= v <= 255 for v in (major, minor, patch)):
            raise ValueError(f"firmware version {text!r}: each part must be within 0..255")
        return cls(major, minor, patch)

    @property
    def auto_transmit(self) -> bool:
        return (self.major, self.minor, self.patch) > (3, 3, 0)

    @property
    def protocol_version(self) -> tuple[int, int, int]:
        return (1, 1, 0) if self.auto_transmit else (1, 0, 0)

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.patch}"


@dataclass(frozen=True)
class Timing:
    """How long the device takes, in device seconds (divided by the speed-up when simulated)."""
    motor_s_per_grad: float = 2.4 / GRADS  # Ping Viewer's 400 grads per 2400 ms
    ping_overhead_s: float = 0.030         # processing and sending after the listening time
    reply_s: float = 0.001                 # general requests and acks

    def motor_s(self, from_angle: int, to_angle: int) -> float:
        """The head takes the short way round."""
        steps = abs(to_angle - from_angle) % GRADS
        return min(steps, GRADS - steps) * self.motor_s_per_grad

    def ping_s(self, sample_period: int, number_of_samples: int) -> float:
        return number_of_samples * sample_period * TICK_SECONDS + self.ping_overhead_s


class PoseSource(Protocol):
    def pose_at(self, t: float) -> Pose: ...


_LIMITS = {  # field: (lo, hi) accepted in transducer/auto_transmit
    "gain_setting": (0, 2), "angle": (0, GRADS - 1), "transmit_duration": (1, 1000),
    "sample_period": (80, 40000), "transmit_frequency": (500, 1000),
    "number_of_samples": (1, 1200), "start_angle": (0, GRADS - 1), "stop_angle": (0, GRADS - 1),
    "num_steps": (1, 10), "delay": (0, 100), "transmit": (0, 1),
}


# Power-on settings: Ping Viewer's 2 m default range at the firmware's 740 kHz.
DEFAULT_SETTINGS = dict(mode=1, gain_setting=1, transmit_duration=11, sample_period=88,
                        transmit_frequency=740, number_of_samples=1200)


class _Device:
    """One emulated Ping360 behind one link: protocol state machine on its own thread."""

    def __init__(self, name: str, scene: Scene, scene_lock: threading.Lock,
                 pose: Callable[[], Pose], send: Callable[[bytes], None], firmware: Firmware,
                 timing: Timing, speedup: float, log: Callable[[str], None],
                 clock: Callable[[], float] = lambda: 0.0):
        self.name, self.scene, self._scene_lock = name, scene, scene_lock
        self._pose, self._send, self._log, self._clock = pose, send, log, clock
        self.firmware, self.timing, self.speedup = firmware, timing, speedup
        self.settings = dict(DEFAULT_SETTINGS)
        self.head_angle = 0
        self._auto: dict | None = None      # auto_transmit fields while scanning
        self._sweep: SectorScan | None = None
        self._auto_angle = 0
        self._next_auto_at = 0.0
        self._inbox: queue.Queue[bytes] = queue.Queue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"ping360-sim-{name}", daemon=True)
        self.counts = dict(requests=0, pings=0, nacks=0, send_errors=0)

    # -- thread plumbing --

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def submit(self, frame: bytes) -> None:
        self._inbox.put(frame)

    def _sleep(self, device_seconds: float) -> bool:
        """Wait as the device would; False when stopping."""
        return not self._stop.wait(device_seconds / self.speedup)

    def _run(self) -> None:
        while not self._stop.is_set():
            wait = LOOP_POLL_S
            if self._auto is not None:
                wait = self._next_auto_at - time.monotonic()
                if wait <= 0:  # a due scan ping goes first, even when requests keep coming
                    self._auto_ping()
                    continue
            try:
                frame = self._inbox.get(timeout=min(wait, LOOP_POLL_S))
            except queue.Empty:
                continue
            try:
                self._handle(frame)
            except Exception as exc:  # a bug must not kill the device: report and go on
                self._log(f"{self.name}: error handling message: {exc!r}")

    def _transmit(self, frame: bytes) -> None:
        try:
            self._send(frame)
        except OSError as exc:
            self.counts["send_errors"] += 1
            self._log(f"{self.name}: send failed: {exc}")

    def _nack(self, nacked_id: int, text: str) -> None:
        self.counts["nacks"] += 1
        self._log(f"{self.name}: nack {nacked_id}: {text}")
        self._transmit(m.encode_nack(nacked_id, text[:200]))

    # -- protocol --

    def _handle(self, frame: bytes) -> None:
        self.counts["requests"] += 1
        try:
            message = m.decode_message(frame)
        except m.MalformedPing as exc:
            self._nack(m.frame_message_id(frame), str(exc))
            return
        handlers = {m.GENERAL_REQUEST: self._general_request, m.TRANSDUCER: self._transducer,
                    m.RESET: self._reset}
        if self.firmware.auto_transmit:
            handlers.update({m.AUTO_TRANSMIT: self._auto_transmit, m.MOTOR_OFF: self._motor_off})
        handler = handlers.get(message.message_id)
        if handler is None:
            self._nack(message.message_id, f"{message.name} ({message.message_id}) is not"
                                           f" supported by firmware {self.firmware}")
            return
        handler(message.fields)

    def _out_of_range(self, values: dict) -> str | None:
        for name, value in values.items():
            lo, hi = _LIMITS.get(name, (None, None))
            if lo is not None and not lo <= value <= hi:
                return f"{name} = {value} is outside {lo}..{hi}"
        return None

    def _general_request(self, fields: dict) -> None:
        requested = fields["requested_id"]
        if not self._sleep(self.timing.reply_s):
            return
        if requested == m.DEVICE_INFORMATION:
            fw = self.firmware
            self._transmit(m.encode_device_information(
                device_revision=fw.revision, firmware_version_major=fw.major,
                firmware_version_minor=fw.minor, firmware_version_patch=fw.patch))
        elif requested == m.PROTOCOL_VERSION:
            self._transmit(m.encode_protocol_version(*self.firmware.protocol_version))
        elif requested == m.DEVICE_DATA:
            self._transmit(self._empty_device_data())
        else:
            self._nack(m.GENERAL_REQUEST, f"cannot send requested message {requested}")

    def _empty_device_data(self) -> bytes:
        """2300 with the current settings and no echo data (what transmit=0 answers)."""
        return m.encode_message(m.DEVICE_DATA, m.PING360_DEVICE_ID, m.HOST_DEVICE_ID,
                                angle=self.head_angle, data=b"", **self.settings)

    def _transducer(self, fields: dict) -> None:
        problem = self._out_of_range(fields)
        if problem:
            self._nack(m.TRANSDUCER, problem)
            return
        self._auto = None  # a transducer command ends an auto-transmit scan
        self.settings = {k: fields[k] for k in self.settings}
        angle = fields["angle"]
        wait = self.timing.motor_s(self.head_angle, angle)
        if fields["transmit"]:
            wait += self.timing.ping_s(fields["sample_period"], fields["number_of_samples"])
        if not self._sleep(wait):
            return
        self.head_angle = angle
        if not fields["transmit"]:
            self._transmit(self._empty_device_data())
            return
        self._transmit(m.encode_ping(self._ping(m.DEVICE_DATA, angle)))

    def _ping(self, message_id: int, angle: int) -> m.Ping:
        s = self.settings
        with self._scene_lock:
            data = self.scene.beam(self._pose(), angle, s["number_of_samples"], s["sample_period"],
                                   gain=s["gain_setting"], time=self._clock())
        self.counts["pings"] += 1
        extra = {}
        if message_id == m.AUTO_DEVICE_DATA:
            extra = {k: self._auto[k] for k in ("start_angle", "stop_angle", "num_steps", "delay")}
        return m.Ping(message_id, s["mode"], s["gain_setting"], angle, s["transmit_duration"],
                      s["sample_period"], s["transmit_frequency"], s["number_of_samples"], data,
                      **extra)

    def _auto_transmit(self, fields: dict) -> None:
        problem = self._out_of_range(fields)
        if problem:
            self._nack(m.AUTO_TRANSMIT, problem)
            return
        self.settings = {k: fields[k] for k in self.settings}
        self._auto = dict(fields)
        self._sweep = SectorScan(fields["start_angle"], fields["stop_angle"], fields["num_steps"])
        self._schedule_next(next(self._sweep))

    def _schedule_next(self, angle: int) -> None:
        t = self.timing
        wait = (t.motor_s(self.head_angle, angle)
                + t.ping_s(self.settings["sample_period"], self.settings["number_of_samples"])
                + self._auto["delay"] / 1000.0)
        self._auto_angle = angle
        self._next_auto_at = time.monotonic() + wait / self.speedup

    def _auto_ping(self) -> None:
        angle = self._auto_angle
        self.head_angle = angle
        self._transmit(m.encode_ping(self._ping(m.AUTO_DEVICE_DATA, angle)))
        self._schedule_next(next(self._sweep))

    def _motor_off(self, fields: dict) -> None:
        self._auto = None
        if self._sleep(self.timing.reply_s):
            self._transmit(m.encode_ack(m.MOTOR_OFF))

    def _reset(self, fields: dict) -> None:
        """The device reboots: the scan stops, the settings return to defaults, no reply."""
        self._auto = None
        self.settings = dict(DEFAULT_SETTINGS)




class LivePose:
    """The latest NAV_X, NAV_Y, NAV_HEADING, NAV_DEPTH, updated from one thread and read from the
    simulator's. Until a value arrives, ``initial`` stands for it."""

    VARIABLES = ("NAV_X", "NAV_Y", "NAV_HEADING", "NAV_DEPTH")

    def __init__(self, initial: Pose = Pose()):
        self._values = dict(zip(self.VARIABLES, (initial.x, initial.y, initial.heading,
                                                 initial.depth)))
        self._lock = threading.Lock()

    def update(self, name: str, value: float) -> None:
        if name in self._values:
            with self._lock:
                self._values[name] = value

    def pose_at(self, t: float) -> Pose:
        with self._lock:
            v = self._values
            return Pose(v["NAV_X"], v["NAV_Y"], v["NAV_HEADING"], v["NAV_DEPTH"])


# --------------------------------------------------------------------------------------------
# The simulator


def _stderr(text: str) -> None:
    print(f"ping360 sim: {text}", file=sys.stderr, flush=True)


class Ping360Simulator:
    """An emulated Ping360 on UDP and/or a pty, with threads; ``with`` starts and stops it.

    ``udp_port=0`` binds a free port (see :attr:`udp_address`); ``pty=True`` (or a ``pty_link``
    path for a symlink) opens a pseudo-terminal (see :attr:`pty_path`). Each link is its own
    device; both look at the same scene. ``pose_source`` defaults to the scene's track, driven
    by simulated time (wall time since start times ``speedup``).
    """

    def __init__(self, scene: Scene | None = None, *, udp_port: int | None = None,
                 host: str = "127.0.0.1", pty: bool = False, pty_link: str | Path | None = None,
                 firmware: Firmware | str = Firmware(), speedup: float = 1.0,
                 pose_source: PoseSource | None = None, timing: Timing = Timing(),
                 seed: int | None = None, log: Callable[[str], None] | None = _stderr):
        if udp_port is None and not pty and pty_link is None:
            raise ValueError("give udp_port and/or pty/pty_link")
        if not speedup > 0:
            raise ValueError(f"speedup = {speedup} must be > 0")
        self.scene = scene if scene is not None else default_scene(seed)
        if scene is not None and seed is not None:
            self.scene.rng = np.random.default_rng(seed)
        self.firmware = Firmware.parse(firmware) if isinstance(firmware, str) else firmware
        self.speedup, self.timing = float(speedup), timing
        self.pose_source: PoseSource = pose_source or self.scene.track
        self._udp_request = (host, udp_port) if udp_port is not None else None
        self._pty_request = pty or pty_link is not None
        self._pty_link = pty_link
        self._log = log or (lambda text: None)
        self._links: list = []
        self._devices: list[_Device] = []
        self._readers: list[threading.Thread] = []
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self.udp_address: tuple[str, int] | None = None
        self.pty_path: str | None = None

    def sim_time(self) -> float:
        """Simulated seconds since start."""
        return (time.monotonic() - self._t0) * self.speedup

    def pose(self) -> Pose:
        return self.pose_source.pose_at(self.sim_time())

    def start(self) -> "Ping360Simulator":
        self._t0 = time.monotonic()
        lock = threading.Lock()
        try:
            if self._udp_request is not None:
                link = _UdpLink(*self._udp_request)
                self.udp_address = link.address
                self._links.append(link)
            if self._pty_request:
                link = _PtyLink(self._pty_link)
                self.pty_path = link.path
                self._links.append(link)
        except Exception:
            self._close_links()
            raise
        for link in self._links:
            kind = "udp" if isinstance(link, _UdpLink) else "pty"
            device = _Device(kind, self.scene, lock, self.pose, link.send, self.firmware,
                             self.timing, self.speedup, self._log, clock=self.sim_time)
            self._devices.append(device)
            reader = threading.Thread(target=self._read, args=(link, device),
                                      name=f"ping360-sim-{kind}-reader", daemon=True)
            self._readers.append(reader)
            device.start()
            reader.start()
        return self

    def _read(self, link, device: _Device) -> None:
        while not self._stop.is_set():
            try:
                frames = link.receive()
            except OSError as exc:
                if self._stop.is_set():
                    return
                self._log(f"{link.describe()}: read failed: {exc}")
                time.sleep(LOOP_POLL_S)
                continue
            for frame in frames:
                device.submit(frame)

    def stop(self) -> None:
        self._stop.set()
        for device in self._devices:
            device.stop()
        for reader in self._readers:
            reader.join(timeout=5)
        self._close_links()
        self._devices, self._readers = [], []
        close = getattr(self.pose_source, "close", None)
        if close is not None:
            close()

    def _close_links(self) -> None:
        for link in self._links:
            link.close()
        self._links = []

    def __enter__(self) -> "Ping360Simulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def describe(self) -> list[str]:
        return [link.describe() for link in self._links]

    def stats(self) -> dict[str, int]:
        """Counters summed over the links: requests, pings, nacks, send_errors, bad input."""
        total = dict(requests=0, pings=0, nacks=0, send_errors=0, bad_checksums=0,
                     discarded_bytes=0)
        for device in self._devices:
            for key, value in device.counts.items():
                total[key] += value
        for link in self._links:
            total["bad_checksums"] += link.parser.bad_checksums
            total["discarded_bytes"] += link.parser.discarded_bytes
        return total


def __getattr__(name: str):
    """``MoosPose`` lives with the command line (``ping360.sim_cli``); importable from here as before."""
    if name == "MoosPose":
        from auvplume.ping360.sim_cli import MoosPose

        return MoosPose
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def main(argv: list[str] | None = None) -> int:
    """``auvplume ping360 sim`` (:func:`auvplume.ping360.sim_cli.main`)."""
    from auvplume.ping360.sim_cli import main as run

    return run(argv)


if __name__ == "__main__":
    sys.exit(main())
