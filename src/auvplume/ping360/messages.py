"""Ping-protocol frames and the Ping360 messages: decode, encode and a resynchronising framer.

Field layouts come from brping's ``definitions`` (the protocol's own generated tables, which know
both 2300 device_data and 2301 auto_device_data). The packing and the stream framer are our own
because brping's ``PingMessage`` leaves ``data_length`` at 0 unless told, prints to stdout on
unknown ids, and its ``PingParser`` neither caps the length nor backtracks after a bad checksum,
so one truncated frame swallows the next good one (ping360-protocol.md §3, §6).

Frame: ``B R <u16 payload_length> <u16 message_id> <u8 src> <u8 dst> <payload> <u16 checksum>``,
little-endian, checksum = sum of all preceding bytes mod 2**16.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from brping import definitions as _definitions

from auvplume.ping360 import units

# Message ids.
ACK = 1
NACK = 2
ASCII_TEXT = 3
DEVICE_INFORMATION = 4
PROTOCOL_VERSION = 5
GENERAL_REQUEST = 6
DEVICE_DATA = 2300
AUTO_DEVICE_DATA = 2301
RESET = 2600
TRANSDUCER = 2601
AUTO_TRANSMIT = 2602
MOTOR_OFF = 2903
PING_IDS = (DEVICE_DATA, AUTO_DEVICE_DATA)

HEADER = struct.Struct("<2sHHBB")
HEADER_LENGTH = HEADER.size  # 8
CHECKSUM = struct.Struct("<H")
CHECKSUM_LENGTH = CHECKSUM.size  # 2
START = b"BR"
# Longest payload the framer accepts. Ping360 pings carry at most 1200 samples (1220 bytes of
# payload); the cap only bounds how long a false "BR" inside echo data can hold the stream up.
MAX_PAYLOAD_LENGTH = 4096

HOST_DEVICE_ID = 0       # what brping and Ping Viewer send as src/dst
PING360_DEVICE_ID = 2    # src_device_id in every real Ping360 reply
PING360_DEVICE_TYPE = 2  # device_information.device_type of a Ping360

_PING_HEAD = {
    DEVICE_DATA: struct.Struct("<BBHHHHHH"),
    AUTO_DEVICE_DATA: struct.Struct("<BBHHHHHHBBHH"),
}


class MalformedPing(ValueError):
    """A frame that is not a usable 2300/2301 ping (bad framing, checksum, lengths or no data)."""


class EmptyPing(MalformedPing):
    """A well-formed ping without echo data: the reply to a transducer message with transmit=0."""


@dataclass(frozen=True)
class _Layout:
    name: str
    fixed: struct.Struct
    names: tuple[str, ...]        # the fixed fields, in order
    vector: str | None            # name of the trailing variable-length field, if any


def _layouts() -> dict[int, _Layout]:
    layouts = {}
    for message_id, spec in _definitions.payload_dict_all.items():
        fixed = struct.Struct("<" + spec["format"])
        n_fixed = len(fixed.unpack(bytes(fixed.size)))
        names = tuple(spec["field_names"])
        vector = names[n_fixed] if len(names) > n_fixed else None
        layouts[message_id] = _Layout(spec["name"], fixed, names[:n_fixed], vector)
    return layouts


LAYOUTS: dict[int, _Layout] = _layouts()


def checksum(data: bytes | bytearray | memoryview) -> int:
    return sum(data) & 0xFFFF


def frame_message_id(frame: bytes) -> int:
    """The message id of a frame (no validation beyond the length)."""
    if len(frame) < HEADER_LENGTH:
        raise MalformedPing(f"frame of {len(frame)} bytes is shorter than the 8-byte header")
    return int.from_bytes(frame[4:6], "little")


def build_frame(message_id: int, payload: bytes = b"", src_device_id: int = HOST_DEVICE_ID,
                dst_device_id: int = HOST_DEVICE_ID) -> bytes:
    """Wrap a payload into a whole frame with header and checksum."""
    body = HEADER.pack(START, len(payload), message_id, src_device_id, dst_device_id) + bytes(payload)
    return body + CHECKSUM.pack(checksum(body))


def split_frame(frame: bytes) -> tuple[int, int, int, memoryview]:
    """Validate framing and checksum; return (message_id, src, dst, payload)."""
    frame = bytes(frame)
    if len(frame) < HEADER_LENGTH + CHECKSUM_LENGTH:
        raise MalformedPing(f"frame of {len(frame)} bytes is shorter than header + checksum")
    start, length, message_id, src, dst = HEADER.unpack_from(frame)
    if start != START:
        raise MalformedPing(f"frame starts with {start!r}, not b'BR'")
    if len(frame) != length + HEADER_LENGTH + CHECKSUM_LENGTH:
        raise MalformedPing(f"frame is {len(frame)} bytes but its header says payload_length {length}"
                            f" (expected {length + 10} bytes)")
    (expected,) = CHECKSUM.unpack_from(frame, HEADER_LENGTH + length)
    actual = checksum(memoryview(frame)[: HEADER_LENGTH + length])
    if expected != actual:
        raise MalformedPing(f"bad checksum in message {message_id}: frame says {expected:#06x},"
                            f" bytes sum to {actual:#06x}")
    return message_id, src, dst, memoryview(frame)[HEADER_LENGTH: HEADER_LENGTH + length]


# --------------------------------------------------------------------------------------------
# Generic messages (control and information)


@dataclass(frozen=True)
class Message:
    """Any decoded Ping-protocol message: id, name and its fields as brping names them."""
    message_id: int
    name: str
    fields: dict[str, Any]
    src_device_id: int = HOST_DEVICE_ID
    dst_device_id: int = HOST_DEVICE_ID

    def __getitem__(self, key: str) -> Any:
        return self.fields[key]


def decode_message(frame: bytes) -> Message:
    """Decode any message brping's definitions know. Raises MalformedPing on bad frames."""
    message_id, src, dst, payload = split_frame(frame)
    layout = LAYOUTS.get(message_id)
    if layout is None:
        raise MalformedPing(f"unknown message id {message_id}")
    if len(payload) < layout.fixed.size or (layout.vector is None and len(payload) != layout.fixed.size):
        raise MalformedPing(f"{layout.name} ({message_id}) payload is {len(payload)} bytes,"
                            f" its layout needs {layout.fixed.size}")
    values = dict(zip(layout.names, layout.fixed.unpack_from(payload)))
    if layout.vector is not None:
        values[layout.vector] = bytes(payload[layout.fixed.size:])
    return Message(message_id, layout.name, values, src, dst)


def encode_message(message_id: int, src_device_id: int = HOST_DEVICE_ID,
                   dst_device_id: int = HOST_DEVICE_ID, **values: Any) -> bytes:
    """Encode any known message from its field values (missing fields are 0, a vector is empty).

    A ``data_length`` field, when the layout has one, is filled from the vector's length.
    """
    layout = LAYOUTS.get(message_id)
    if layout is None:
        raise ValueError(f"unknown message id {message_id}")
    unknown = set(values) - set(layout.names) - {layout.vector}
    if unknown:
        raise ValueError(f"{layout.name} ({message_id}) has no field(s) {sorted(unknown)}")
    vector = b""
    if layout.vector is not None:
        vector = values.get(layout.vector, b"")
        vector = vector.encode("ascii") if isinstance(vector, str) else bytes(vector)
        if "data_length" in layout.names:
            values["data_length"] = len(vector)
    try:
        payload = layout.fixed.pack(*(int(values.get(name, 0)) for name in layout.names))
    except struct.error as exc:
        raise ValueError(f"{layout.name} ({message_id}): a field is out of range: {exc}") from None
    return build_frame(message_id, payload + vector, src_device_id, dst_device_id)


# Host -> device commands.

def encode_general_request(requested_id: int) -> bytes:
    """Ask the device to send message ``requested_id`` (device_information, protocol_version...)."""
    return encode_message(GENERAL_REQUEST, requested_id=requested_id)


def encode_transducer(*, mode: int = 1, gain_setting: int, angle: int, transmit_duration: int,
                      sample_period: int, transmit_frequency: int, number_of_samples: int,
                      transmit: bool = True) -> bytes:
    """Move the head to ``angle`` and (transmit=True) ping once; the device replies with 2300."""
    return encode_message(TRANSDUCER, mode=mode, gain_setting=gain_setting, angle=angle,
                          transmit_duration=transmit_duration, sample_period=sample_period,
                          transmit_frequency=transmit_frequency,
                          number_of_samples=number_of_samples, transmit=int(bool(transmit)))


def encode_auto_transmit(*, mode: int = 1, gain_setting: int, transmit_duration: int,
                         sample_period: int, transmit_frequency: int, number_of_samples: int,
                         start_angle: int, stop_angle: int, num_steps: int = 1,
                         delay: int = 0) -> bytes:
    """Let the firmware scan start..stop by itself, one 2301 reply per ping."""
    return encode_message(AUTO_TRANSMIT, mode=mode, gain_setting=gain_setting,
                          transmit_duration=transmit_duration, sample_period=sample_period,
                          transmit_frequency=transmit_frequency,
                          number_of_samples=number_of_samples, start_angle=start_angle,
                          stop_angle=stop_angle, num_steps=num_steps, delay=delay)


def encode_motor_off() -> bytes:
    """Stop the motor (and an auto-transmit scan); the device acks."""
    return encode_message(MOTOR_OFF)


# Device -> host replies (src = the Ping360's id, as real devices send).

def encode_device_information(*, device_type: int = PING360_DEVICE_TYPE, device_revision: int = 0,
                              firmware_version_major: int, firmware_version_minor: int,
                              firmware_version_patch: int) -> bytes:
    return encode_message(DEVICE_INFORMATION, PING360_DEVICE_ID, HOST_DEVICE_ID,
                          device_type=device_type, device_revision=device_revision,
                          firmware_version_major=firmware_version_major,
                          firmware_version_minor=firmware_version_minor,
                          firmware_version_patch=firmware_version_patch)


def encode_protocol_version(major: int, minor: int, patch: int) -> bytes:
    return encode_message(PROTOCOL_VERSION, PING360_DEVICE_ID, HOST_DEVICE_ID,
                          version_major=major, version_minor=minor, version_patch=patch)


def encode_ack(acked_id: int) -> bytes:
    return encode_message(ACK, PING360_DEVICE_ID, HOST_DEVICE_ID, acked_id=acked_id)


def encode_nack(nacked_id: int, text: str = "") -> bytes:
    return encode_message(NACK, PING360_DEVICE_ID, HOST_DEVICE_ID, nacked_id=nacked_id,
                          nack_message=text)


# --------------------------------------------------------------------------------------------
# Pings


@dataclass(frozen=True, eq=False)
class Ping:
    """One beam, decoded from a 2300 device_data or 2301 auto_device_data frame."""
    message_id: int
    mode: int
    gain_setting: int
    angle: int                      # device angle, gradians 0..399
    transmit_duration: int          # µs
    sample_period: int              # 25 ns ticks
    transmit_frequency: int         # kHz
    number_of_samples: int
    data: np.ndarray = field(repr=False)   # uint8, len == number_of_samples
    start_angle: int | None = None  # 2301 only
    stop_angle: int | None = None
    num_steps: int | None = None
    delay: int | None = None

    def range_m(self, speed_of_sound: float = 1500.0) -> float:
        """Range of the last sample, thesis Eq. 3.2: c * sample_period * 25 ns * N / 2."""
        return units.range_m(self.sample_period, self.number_of_samples, speed_of_sound)

    @property
    def angle_degrees(self) -> float:
        return self.angle * 0.9

    def _key(self) -> tuple:
        return tuple(getattr(self, f.name) for f in fields(self) if f.name != "data")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Ping):
            return NotImplemented
        return self._key() == other._key() and np.array_equal(self.data, other.data)

    def __hash__(self) -> int:
        return hash((self._key(), self.data.tobytes()))


def decode_ping(frame: bytes) -> Ping:
    """Decode a whole 2300/2301 frame (header … checksum). Raises MalformedPing.

    Pings without echo data (replies to transducer transmit=0) and pings whose
    number_of_samples/data_length disagree with the bytes carried are refused.
    """
    frame = bytes(frame)
    message_id, _src, _dst, payload = split_frame(frame)
    head = _PING_HEAD.get(message_id)
    if head is None:
        raise MalformedPing(f"message {message_id} is not a ping (2300 or 2301)")
    if len(payload) < head.size:
        raise MalformedPing(f"ping {message_id} payload is {len(payload)} bytes,"
                            f" shorter than its {head.size}-byte fixed part")
    values = head.unpack_from(payload)
    data = np.frombuffer(frame, dtype=np.uint8, count=len(payload) - head.size,
                         offset=HEADER_LENGTH + head.size)
    if message_id == DEVICE_DATA:
        mode, gain, angle, tx, period, freq, n_samples, data_length = values
        extra = {}
    else:
        (mode, gain, angle, tx, period, freq, start, stop, steps, delay,
         n_samples, data_length) = values
        extra = dict(start_angle=start, stop_angle=stop, num_steps=steps, delay=delay)
    if len(data) == 0:
        raise EmptyPing(f"ping {message_id} at angle {angle} carries no echo data")
    if data_length != len(data) or n_samples != len(data):
        raise MalformedPing(f"ping {message_id} at angle {angle}: number_of_samples {n_samples}"
                            f" and data_length {data_length} disagree with the {len(data)}"
                            " data bytes carried")
    return Ping(message_id, mode, gain, angle, tx, period, freq, n_samples, data, **extra)


def encode_ping(ping: Ping, src_device_id: int = PING360_DEVICE_ID,
                dst_device_id: int = HOST_DEVICE_ID) -> bytes:
    """Whole frame for a ping, with data_length and number_of_samples taken from ``ping.data``."""
    data = np.ascontiguousarray(ping.data, dtype=np.uint8).tobytes()
    common = dict(mode=ping.mode, gain_setting=ping.gain_setting, angle=ping.angle,
                  transmit_duration=ping.transmit_duration, sample_period=ping.sample_period,
                  transmit_frequency=ping.transmit_frequency, number_of_samples=len(data),
                  data=data)
    if ping.message_id == AUTO_DEVICE_DATA:
        auto = dict(start_angle=ping.start_angle, stop_angle=ping.stop_angle,
                    num_steps=ping.num_steps, delay=ping.delay)
        missing = [name for name, value in auto.items() if value is None]
        if missing:
            raise ValueError(f"a 2301 ping needs {missing}")
        common.update(auto)
    elif ping.message_id != DEVICE_DATA:
        raise ValueError(f"message_id {ping.message_id} is not a ping id (2300 or 2301)")
    return encode_message(ping.message_id, src_device_id, dst_device_id, **common)


# --------------------------------------------------------------------------------------------
# Streaming


def _plausible_header(message_id: int, length: int) -> bool:
    """Reject headers that cannot be real, so false 'BR's in echo data resync quickly."""
    if length > MAX_PAYLOAD_LENGTH:
        return False
    layout = LAYOUTS.get(message_id)
    if layout is None:
        return True
    if layout.vector is None:
        return length == layout.fixed.size
    return length >= layout.fixed.size


class FrameParser:
    """Cut a byte stream into checksum-valid frames.

    Chunks may hold partial frames or several frames. A candidate frame whose checksum fails is
    counted in ``bad_checksums`` and the search restarts one byte after its 'B', so a truncated
    frame never swallows the good frame that follows it. Bytes that end up in no valid frame are
    counted in ``discarded_bytes``.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.frames = 0
        self.bad_checksums = 0
        self.discarded_bytes = 0

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a frame."""
        return len(self._buffer)

    def feed(self, chunk: bytes) -> list[bytes]:
        buf = self._buffer
        buf += chunk
        out: list[bytes] = []
        pos = 0
        end = len(buf)
        while True:
            start = buf.find(START, pos)
            if start < 0:
                # keep a trailing 'B' that may be the first half of a start marker
                keep = end - 1 if end > pos and buf[end - 1] == START[0] else end
                self.discarded_bytes += keep - pos
                pos = keep
                break
            self.discarded_bytes += start - pos
            pos = start
            if end - pos < HEADER_LENGTH:
                break
            _, length, message_id, _, _ = HEADER.unpack_from(buf, pos)
            if not _plausible_header(message_id, length):
                self.discarded_bytes += 1
                pos += 1
                continue
            size = HEADER_LENGTH + length + CHECKSUM_LENGTH
            if end - pos < size:
                break
            body_end = pos + HEADER_LENGTH + length
            (expected,) = CHECKSUM.unpack_from(buf, body_end)
            if checksum(buf[pos:body_end]) != expected:
                self.bad_checksums += 1
                self.discarded_bytes += 1
                pos += 1
                continue
            out.append(bytes(buf[pos:pos + size]))
            self.frames += 1
            pos += size
        del buf[:pos]
        return out

    def flush(self) -> int:
        """End of stream: drop what is pending (a truncated frame); return how many bytes."""
        dropped = len(self._buffer)
        self.discarded_bytes += dropped
        self._buffer.clear()
        return dropped
