"""A middleware-free Ping360 driver over UDP or a serial port.

``Ping360Device`` is a non-blocking state machine: the caller calls :meth:`poll` in a loop (or
from a thread) and gets back the raw ping frames exactly as the device sent them. It

* asks for device_information and protocol_version, and scans with the firmware's
  auto-transmit (2602 -> a stream of 2301) when the firmware is newer than 3.3.0 (Ping Viewer's
  rule), otherwise with one transducer message per ping (2601 -> 2300); a nack of auto_transmit
  falls back to the legacy loop;
* steps the sector back and forth itself in the legacy mode (:class:`~.settings.SectorScan`);
* notices a device that stops answering (state ``error``, ``last_error`` says so), probes it
  again with exponential backoff and resumes scanning where it was when it answers;
* drops frames with bad checksums (counted in ``bad_checksums``) without losing the next frame;
* reopens a serial port that disappears (a USB adapter unplugged, a pty closed).

The transports are small wrappers over a UDP socket and pyserial rather than brping's
``PingDevice``, whose reader parses with ``PingParser`` (no resynchronisation after a bad
checksum) and blocks while waiting for replies.
"""
from __future__ import annotations

import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Callable

from auvplume.tunable import check_tunables, tunable

from . import messages as m
from .settings import GRADS_PER_TURN, TICK_SECONDS, SectorScan, SonarSettings

BAUDRATES = (2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600, 2000000)
MOTOR_S_PER_GRAD = 2.4 / GRADS_PER_TURN   # Ping Viewer: a full turn in 2.4 s
PROCESSING_S = 0.03                       # after listening, before the reply is on the wire

# states
CLOSED = "closed"
CONNECTING = "connecting"
READY = "ready"
TRANSMITTING = "transmitting"
ERROR = "error"


class DeviceError(OSError):
    """The link cannot be opened or used."""


def firmware_supports_auto_transmit(major: int, minor: int, patch: int) -> bool:
    """Ping Viewer's rule: auto_transmit (2602 -> 2301) only for firmware newer than 3.3.0."""
    return (major, minor, patch) > (3, 3, 0)


# --------------------------------------------------------------------------------------------
# Links


class UdpLink:
    """A UDP socket connected to the sonar (so only its datagrams are received)."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port
        self.sock: socket.socket | None = None

    def open(self) -> None:
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setblocking(False)
            sock.connect((self.host, self.port))
        except OSError as exc:
            raise DeviceError(f"udp {self.host}:{self.port}: {exc}") from None
        self.sock = sock

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self) -> bytes:
        chunks = []
        while True:
            try:
                chunks.append(self.sock.recv(65536))
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                # an ICMP "port unreachable" for an earlier datagram: nobody is listening yet
                break
        return b"".join(chunks)

    def write(self, frame: bytes) -> None:
        try:
            self.sock.send(frame)
        except ConnectionRefusedError:
            pass                      # reported as "not answering" by the reply timeouts
        except OSError as exc:
            raise DeviceError(f"udp {self.host}:{self.port}: send failed: {exc}") from None

    def send_break(self) -> None:
        pass

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    @property
    def is_open(self) -> bool:
        return self.sock is not None

    def describe(self) -> str:
        return f"udp {self.host}:{self.port}"


class SerialLink:
    """A serial port through pyserial. Opening sends a line break and 'U' for autobaud, as brping."""

    def __init__(self, port: str, baudrate: int = 115200) -> None:
        self.port, self.baudrate = port, baudrate
        self.serial = None

    def open(self) -> None:
        import serial

        try:
            self.serial = serial.Serial(self.port, self.baudrate, timeout=0, write_timeout=1.0,
                                        exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceError(f"serial {self.port}: {exc}") from None
        self.send_break()
        self.write(b"U")

    def fileno(self) -> int:
        return self.serial.fileno()

    def read(self) -> bytes:
        import serial

        try:
            waiting = self.serial.in_waiting
            data = self.serial.read(max(waiting, 1))
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"serial {self.port} lost: {exc}") from None
        if not data and waiting == 0:
            # select said readable but nothing came: the other end hung up
            raise DeviceError(f"serial {self.port} lost: the port reports no data (disconnected?)")
        return data

    def write(self, frame: bytes) -> None:
        import serial

        try:
            self.serial.write(frame)
        except (serial.SerialException, OSError) as exc:
            raise DeviceError(f"serial {self.port} lost: write failed: {exc}") from None

    def send_break(self) -> None:
        """Stops an auto-transmit stream and restarts the device's autobaud."""
        try:
            self.serial.send_break(0.01)
        except Exception:   # ptys and some adapters cannot send a break; harmless
            pass

    def close(self) -> None:
        if self.serial is not None:
            try:
                self.serial.close()
            except Exception:
                pass
            self.serial = None

    @property
    def is_open(self) -> bool:
        return self.serial is not None

    def describe(self) -> str:
        return f"serial {self.port} at {self.baudrate} baud"


# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Timeouts:
    """Seconds. The legacy reply timeout adds the head's travel and the listening time."""
    reply: float = tunable(0.5, "seconds allowed beyond the expected time for a sonar reply before"
                           " it counts as missed", lo=1e-3)
    max_retries: int = 3         # consecutive timeouts before the state turns to error
    backoff_initial: float = 0.5
    backoff_max: float = tunable(8.0, "longest wait, in seconds, between attempts to reach a sonar"
                                 " that stopped answering", lo=1e-3)
    nack_pause: float = 0.5      # before retrying a nacked command

    def __post_init__(self) -> None:
        check_tunables(self)


class Ping360Device:
    """Drive a Ping360; see the module docstring. Thread-safe: poll from one thread, command
    (configure/start/stop) from another."""

    def __init__(self, link: UdpLink | SerialLink, settings: SonarSettings | None = None, *,
                 auto_transmit: bool | None = None, timeouts: Timeouts = Timeouts(),
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.link = link
        self.settings = settings or SonarSettings()
        self.force_auto_transmit = auto_transmit
        self.timeouts = timeouts
        self._clock = clock
        self._lock = threading.RLock()
        self._parser = m.FrameParser()
        self.state = CLOSED
        self._last_error = ""
        self.error_count = 0          # bumped with every new last_error, even a repeated text
        self.device_information: dict | None = None
        self.device_information_frame: bytes | None = None   # as received (logs start with it)
        self.protocol_version: tuple[int, int, int] | None = None
        self.auto_transmit = False
        self.transmit_angle: int | None = None
        self.counts = dict(pings=0, timeouts=0, nacks=0, reconnects=0, empty_replies=0)
        self._want_transmit = False
        self._scan: SectorScan | None = None
        self._pending: tuple[str, float] | None = None   # (what we wait for, deadline)
        self._requested_angle: int | None = None
        self._failures = 0
        self._backoff = timeouts.backoff_initial
        self._next_attempt = 0.0
        self._motor_off_tries = 0

    # -- public API ------------------------------------------------------------------------

    @classmethod
    def udp(cls, host: str, port: int, **kwargs) -> Ping360Device:
        return cls(UdpLink(host, port), **kwargs)

    @classmethod
    def serial(cls, port: str, baudrate: int = 115200, **kwargs) -> Ping360Device:
        return cls(SerialLink(port, baudrate), **kwargs)

    @property
    def last_error(self) -> str:
        return self._last_error

    @last_error.setter
    def last_error(self, text: str) -> None:
        self._last_error = text
        self.error_count += 1

    @property
    def bad_checksums(self) -> int:
        return self._parser.bad_checksums

    @property
    def firmware_version(self) -> tuple[int, int, int] | None:
        info = self.device_information
        if info is None:
            return None
        return (info["firmware_version_major"], info["firmware_version_minor"],
                info["firmware_version_patch"])

    def connect(self) -> None:
        """Open the link and ask the device who it is; :meth:`poll` completes the handshake.

        A link that cannot be opened puts the device in the error state; poll retries it.
        """
        with self._lock:
            self.state = CONNECTING
            self._failures = 0
            self._backoff = self.timeouts.backoff_initial
            self._open_and_probe()

    def configure(self, settings: SonarSettings) -> None:
        """New settings; applied at once when transmitting (auto: a new 2602; legacy: next ping)."""
        with self._lock:
            sector_changed = (settings.start_angle, settings.stop_angle, settings.num_steps) != (
                self.settings.start_angle, self.settings.stop_angle, self.settings.num_steps)
            self.settings = settings
            if sector_changed or self._scan is None:
                self._scan = settings.sector()
                if self.transmit_angle is not None:
                    self._scan.restart_near(self.transmit_angle)
            if self.state == TRANSMITTING and self.auto_transmit:
                self._send_auto_transmit(restart=True)

    def start(self) -> None:
        """Start scanning (now if the device is ready, else as soon as it answers)."""
        with self._lock:
            self._want_transmit = True
            if self.state == READY:
                self._begin_transmit()

    def stop(self) -> None:
        """Stop scanning; with auto-transmit, motor_off (resent until the device acks)."""
        with self._lock:
            self._want_transmit = False
            if self.state == TRANSMITTING:
                self.state = READY
                self._pending = None
                if self.auto_transmit:
                    self._motor_off_tries = 0
                    self._send_motor_off()

    def close(self) -> None:
        with self._lock:
            if self.link.is_open and self.state == TRANSMITTING and self.auto_transmit:
                try:
                    self.link.write(m.encode_motor_off())
                except DeviceError:
                    pass
            self.link.close()
            self.state = CLOSED
            self._pending = None

    def poll(self, timeout: float = 0.0) -> list[bytes]:
        """Read what arrived (waiting up to ``timeout`` s), run the timers; return ping frames."""
        with self._lock:
            if self.state == CLOSED:
                return []
            if not self.link.is_open:
                self._run_timers()
                if not self.link.is_open:
                    if timeout:
                        time.sleep(min(timeout, max(0.0, self._next_attempt - self._clock())))
                    return []
            fd = self.link.fileno()
        try:
            readable = select.select([fd], [], [], timeout)[0]
        except (OSError, ValueError):
            readable = [fd]           # the descriptor went away under us: read reports it
        with self._lock:
            frames: list[bytes] = []
            if readable and self.link.is_open:
                try:
                    data = self.link.read()
                except DeviceError as exc:
                    self._link_lost(str(exc))
                    return []
                for frame in self._parser.feed(data):
                    ping = self._handle(frame)
                    if ping is not None:
                        frames.append(ping)
            self._run_timers()
            return frames

    def wait_until(self, predicate: Callable[[], bool], timeout: float) -> list[bytes]:
        """Poll until ``predicate()`` holds or ``timeout`` passes; return the frames received."""
        deadline = self._clock() + timeout
        frames = []
        while not predicate() and self._clock() < deadline:
            frames += self.poll(min(0.05, max(0.0, deadline - self._clock())))
        return frames

    # -- link and handshake -----------------------------------------------------------------

    def _open_and_probe(self) -> None:
        if not self.link.is_open:
            try:
                self.link.open()
            except DeviceError as exc:
                if self.state == ERROR:
                    self.last_error = str(exc)     # the next attempt is already scheduled
                else:
                    self._fail(str(exc))
                return
            self._parser.flush()                   # half a frame from the old link is useless
        self._probe()

    def _probe(self) -> None:
        self._write(m.encode_general_request(m.DEVICE_INFORMATION))
        self._write(m.encode_general_request(m.PROTOCOL_VERSION))
        self._expect("device_information", self.timeouts.reply)

    def _write(self, frame: bytes) -> None:
        if not self.link.is_open:
            return
        try:
            self.link.write(frame)
        except DeviceError as exc:
            self._link_lost(str(exc))

    def _link_lost(self, text: str) -> None:
        self.link.close()
        self.counts["reconnects"] += 1
        self._enter_error(text)

    def _expect(self, what: str, seconds: float) -> None:
        self._pending = (what, self._clock() + seconds)

    # -- failures ---------------------------------------------------------------------------

    def _fail(self, text: str) -> None:
        """A timeout or an unusable link: retry, and after max_retries enter the error state."""
        self._failures += 1
        if self._failures >= self.timeouts.max_retries or not self.link.is_open:
            self._enter_error(text)
        else:
            self.last_error = text
            self._retry_now()

    def _enter_error(self, text: str) -> None:
        if self.state != ERROR:
            self._backoff = self.timeouts.backoff_initial
        self.state = ERROR
        self.last_error = text
        self._pending = None
        self._schedule_attempt()

    def _schedule_attempt(self) -> None:
        """Exponential backoff between attempts to reach a silent device."""
        self._next_attempt = self._clock() + self._backoff
        self._backoff = min(self._backoff * 2, self.timeouts.backoff_max)

    def _retry_now(self) -> None:
        if self.state == TRANSMITTING:
            if self.auto_transmit:
                self._send_auto_transmit()
            else:
                self._request_ping(self._requested_angle)
        else:
            self._probe()

    def _run_timers(self) -> None:
        now = self._clock()
        if self.state == ERROR:
            if now >= self._next_attempt:
                self._schedule_attempt()
                self._open_and_probe()
            return
        if self._pending is not None and now >= self._pending[1]:
            what = self._pending[0]
            self._pending = None
            if what == "motor_off_ack":
                self._send_motor_off()
                return
            if what == "retry_after_nack":
                self._retry_now()
                return
            self.counts["timeouts"] += 1
            self._fail(f"no {what.replace('_', ' ')} from the sonar ({self.link.describe()})")

    def _answered(self) -> None:
        """Any frame from the device: it is alive."""
        self._failures = 0
        self._backoff = self.timeouts.backoff_initial
        if self.state == ERROR:
            self.state = CONNECTING
            self._probe()       # its reply (or a ping) makes the device ready again

    # -- frames -----------------------------------------------------------------------------

    def _handle(self, frame: bytes) -> bytes | None:
        message_id = m.frame_message_id(frame)
        self._answered()
        if message_id in m.PING_IDS:
            return self._on_ping(frame, message_id)
        try:
            message = m.decode_message(frame)
        except m.MalformedPing as exc:
            self.last_error = f"undecodable message from the sonar: {exc}"
            return None
        if message_id == m.DEVICE_INFORMATION:
            self.device_information_frame = frame
            self._on_device_information(message.fields)
        elif message_id == m.PROTOCOL_VERSION:
            f = message.fields
            self.protocol_version = (f["version_major"], f["version_minor"], f["version_patch"])
        elif message_id == m.NACK:
            self._on_nack(message.fields)
        elif message_id == m.ACK and message.fields["acked_id"] == m.MOTOR_OFF:
            if self._pending and self._pending[0] == "motor_off_ack":
                self._pending = None
        return None

    def _on_device_information(self, info: dict) -> None:
        self.device_information = dict(info)
        version = self.firmware_version
        self.auto_transmit = (firmware_supports_auto_transmit(*version)
                              if self.force_auto_transmit is None else self.force_auto_transmit)
        if self.state in (CONNECTING, ERROR):
            self._pending = None
            self.state = READY
            if self._want_transmit:
                self._begin_transmit()

    def _on_nack(self, fields: dict) -> None:
        self.counts["nacks"] += 1
        nacked = fields["nacked_id"]
        error = f"sonar refused message {nacked}: {fields['nack_message'].decode('ascii', 'replace')}"
        if (nacked == m.AUTO_TRANSMIT and self.auto_transmit and self.state == TRANSMITTING
                and self.force_auto_transmit is None):
            self.auto_transmit = False        # firmware claims it but refuses: go legacy
            self.last_error = error + " (falling back to one transducer message per ping)"
            self._request_ping(self._next_angle())
            return
        self.last_error = error
        if nacked in (m.TRANSDUCER, m.AUTO_TRANSMIT) and self.state == TRANSMITTING:
            self._expect("retry_after_nack", self.timeouts.nack_pause)

    def _on_ping(self, frame: bytes, message_id: int) -> bytes | None:
        if self.state == CONNECTING:
            # the device answers, but we never heard its identity: ask again, keep the data
            if self.device_information is None:
                self._probe()
            else:
                self.state = READY
                if self._want_transmit:
                    self._begin_transmit()
        n_data = len(frame) - m.HEADER_LENGTH - m.CHECKSUM_LENGTH - (
            14 if message_id == m.DEVICE_DATA else 20)
        angle = int.from_bytes(frame[10:12], "little")
        if self.state == TRANSMITTING:
            if self.auto_transmit:
                # 2301, or 2300 from firmware that implements the 2020 draft of auto_transmit
                self._expect("auto_device_data", self._auto_ping_timeout())
            elif angle == self._requested_angle:
                # a late reply to an earlier, timed-out request must not start a second loop
                self._request_ping(self._next_angle())
        if n_data <= 0:
            self.counts["empty_replies"] += 1      # a transmit=0 reply carries no echoes
            return None
        self.transmit_angle = angle
        self.counts["pings"] += 1
        return frame

    # -- scanning ---------------------------------------------------------------------------

    def _begin_transmit(self) -> None:
        self.state = TRANSMITTING
        if self._scan is None:
            self._scan = self.settings.sector()
        if self.transmit_angle is not None:
            self._scan.restart_near(self.transmit_angle)
        if self.auto_transmit:
            self._send_auto_transmit()
        else:
            self._request_ping(self._next_angle())

    def _next_angle(self) -> int:
        if self._scan is None:
            self._scan = self.settings.sector()
        return next(self._scan)

    def _listen_s(self) -> float:
        s = self.settings
        return s.effective_samples * s.sample_period * TICK_SECONDS + PROCESSING_S

    def _request_ping(self, angle: int | None) -> None:
        if angle is None:
            angle = self._next_angle()
        head = self.transmit_angle if self.transmit_angle is not None else self._requested_angle
        if head is None:
            travel = GRADS_PER_TURN / 2 * MOTOR_S_PER_GRAD      # head position unknown
        else:
            steps = abs(angle - head) % GRADS_PER_TURN
            travel = min(steps, GRADS_PER_TURN - steps) * MOTOR_S_PER_GRAD
        self._requested_angle = angle
        self._write(self.settings.transducer(angle))
        self._expect("device_data", self.timeouts.reply + travel + self._listen_s())

    def _send_auto_transmit(self, restart: bool = False) -> None:
        if restart:
            self.link.send_break()          # as Ping Viewer: stop the running stream first
        self._write(self.settings.auto_transmit())
        # the head may first have to travel half a turn to the sector
        self._expect("auto_device_data", self.timeouts.reply + 200 * MOTOR_S_PER_GRAD
                     + self._auto_ping_timeout())

    def _auto_ping_timeout(self) -> float:
        s = self.settings
        return (self.timeouts.reply + s.num_steps * MOTOR_S_PER_GRAD + self._listen_s()
                + s.delay / 1000.0)

    def _send_motor_off(self) -> None:
        if self._motor_off_tries >= 3:
            return
        self._motor_off_tries += 1
        self._write(m.encode_motor_off())
        self._expect("motor_off_ack", 0.2)


__all__ = ["Ping360Device", "UdpLink", "SerialLink", "Timeouts", "DeviceError", "BAUDRATES",
           "firmware_supports_auto_transmit", "CLOSED", "CONNECTING", "READY", "TRANSMITTING",
           "ERROR"]
