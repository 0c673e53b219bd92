"""Ping360 frames: decoding, encoding, control messages and the resynchronising framer."""
from __future__ import annotations

import numpy as np
import pytest
from brping import PingMessage, PingParser

from auvplume.ping360 import messages as m
from auvplume.ping360.messages import (AUTO_DEVICE_DATA, DEVICE_DATA, FrameParser, MalformedPing,
                                       Ping, decode_message, decode_ping, encode_ping)


def make_ping(message_id=DEVICE_DATA, angle=123, n=50, seed=0) -> Ping:
    data = np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8)
    extra = {}
    if message_id == AUTO_DEVICE_DATA:
        extra = dict(start_angle=350, stop_angle=50, num_steps=2, delay=5)
    return Ping(message_id, 1, 1, angle, 27, 222, 750, n, data, **extra)


@pytest.mark.parametrize("message_id", [DEVICE_DATA, AUTO_DEVICE_DATA])
def test_ping_round_trip(message_id):
    ping = make_ping(message_id)
    frame = encode_ping(ping)
    assert len(frame) == 50 + (24 if message_id == DEVICE_DATA else 30)
    assert decode_ping(frame) == ping
    assert decode_ping(frame).data.dtype == np.uint8


@pytest.mark.parametrize("message_id", [DEVICE_DATA, AUTO_DEVICE_DATA])
def test_frames_agree_with_brping(message_id):
    ping = make_ping(message_id, n=1200)
    ours = encode_ping(ping)
    theirs = PingMessage(msg_data=bytearray(ours))
    assert theirs.verify_checksum()
    assert theirs.angle == ping.angle and theirs.data_length == 1200
    assert bytes(theirs.data) == ping.data.tobytes()
    if message_id == AUTO_DEVICE_DATA:
        assert (theirs.start_angle, theirs.stop_angle, theirs.num_steps, theirs.delay) == (350, 50, 2, 5)
    # and brping-packed frames (data_length set by hand, pitfall 11) decode here
    packed = PingMessage(message_id)
    for name in theirs.payload_field_names:
        setattr(packed, name, getattr(theirs, name))
    packed.src_device_id = 2
    assert decode_ping(bytes(packed.pack_msg_data())) == ping
    assert bytes(packed.msg_data) == ours


def test_real_frames_decode_and_reencode_byte_exact(shared_file):
    raw = shared_file("data/ping360/junayed/2024-03-13_15-50-16_Gain_0.repacked.pingmsgs").read_bytes()
    frames = [raw[i:i + 1224] for i in range(0, len(raw), 1224)]
    pings = [decode_ping(f) for f in frames]
    assert [p.angle for p in pings] == list(range(150, 251))
    assert {(p.mode, p.gain_setting, p.transmit_duration, p.sample_period, p.transmit_frequency)
            for p in pings} == {(0, 0, 16, 90, 1000)}
    assert pings[0].range_m() == pytest.approx(2.025)
    assert [encode_ping(p) for p in pings] == frames


def test_range_is_eq_3_2():
    ping = make_ping(n=1200)
    assert ping.range_m() == pytest.approx(4.995)
    assert ping.range_m(1450.0) == pytest.approx(4.995 * 1450 / 1500)


def corrupt(frame: bytes, index: int) -> bytes:
    b = bytearray(frame)
    b[index] ^= 0x55
    return bytes(b)


def test_malformed_pings_are_refused_with_reasons():
    frame = encode_ping(make_ping())
    with pytest.raises(MalformedPing, match="checksum"):
        decode_ping(corrupt(frame, 30))
    with pytest.raises(MalformedPing, match="payload_length"):
        decode_ping(frame[:-1])
    with pytest.raises(MalformedPing, match="not a ping"):
        decode_ping(m.encode_ack(2601))
    with pytest.raises(m.EmptyPing, match="no echo data"):
        decode_ping(m.encode_message(DEVICE_DATA, number_of_samples=1200))
    with pytest.raises(MalformedPing, match="shorter"):
        decode_ping(b"BR")
    # number_of_samples says 2 while 50 bytes are carried (pitfall 4)
    bad = m.encode_message(DEVICE_DATA, angle=5, number_of_samples=2, data=bytes(50))
    with pytest.raises(MalformedPing, match="number_of_samples 2"):
        decode_ping(bad)
    assert issubclass(MalformedPing, ValueError)


def test_control_messages_encode_as_brping_reads_them():
    cases = {
        m.encode_general_request(m.DEVICE_INFORMATION): ("general_request", {"requested_id": 4}),
        m.encode_transducer(gain_setting=1, angle=10, transmit_duration=27, sample_period=222,
                            transmit_frequency=750, number_of_samples=1200):
            ("transducer", {"angle": 10, "transmit": 1, "mode": 1, "number_of_samples": 1200}),
        m.encode_auto_transmit(gain_setting=2, transmit_duration=53, sample_period=444,
                               transmit_frequency=740, number_of_samples=1200, start_angle=350,
                               stop_angle=50, num_steps=3, delay=7):
            ("auto_transmit", {"start_angle": 350, "stop_angle": 50, "num_steps": 3, "delay": 7}),
        m.encode_motor_off(): ("motor_off", {}),
        m.encode_device_information(device_revision=67, firmware_version_major=3,
                                    firmware_version_minor=1, firmware_version_patch=1):
            ("device_information", {"device_type": 2, "device_revision": 67, "firmware_version_patch": 1}),
        m.encode_protocol_version(1, 1, 0): ("protocol_version", {"version_major": 1, "version_minor": 1}),
        m.encode_ack(2903): ("ack", {"acked_id": 2903}),
    }
    for frame, (name, expected) in cases.items():
        theirs = PingMessage(msg_data=bytearray(frame))
        assert theirs.name == name and theirs.verify_checksum()
        ours = decode_message(frame)
        assert ours.name == name
        for key, value in expected.items():
            assert getattr(theirs, key) == value == ours[key]
    nack = decode_message(m.encode_nack(2601, "angle out of range"))
    assert nack["nacked_id"] == 2601 and nack["nack_message"] == b"angle out of range"
    assert nack.src_device_id == m.PING360_DEVICE_ID


def test_encode_message_names_bad_fields():
    with pytest.raises(ValueError, match="no field"):
        m.encode_message(m.TRANSDUCER, angel=3)
    with pytest.raises(ValueError, match="out of range"):
        m.encode_message(m.TRANSDUCER, angle=70000)
    with pytest.raises(ValueError, match="unknown message id"):
        m.encode_message(9999)


def frames(count=5, n=40):
    return [encode_ping(make_ping(DEVICE_DATA if i % 2 else AUTO_DEVICE_DATA, angle=i, n=n, seed=i))
            for i in range(count)]


def test_parser_several_frames_per_chunk_and_byte_by_byte():
    stream = b"".join(frames())
    parser = FrameParser()
    assert parser.feed(stream) == frames()
    parser = FrameParser()
    got = []
    for byte in stream:
        got += parser.feed(bytes([byte]))
    assert got == frames() and parser.pending == 0 and parser.bad_checksums == 0
    assert parser.discarded_bytes == 0 and parser.frames == 5


def test_parser_counts_bad_checksum_and_keeps_next_frame():
    good = frames()
    stream = good[0] + corrupt(good[1], 20) + good[2] + b"\x00garbageBRx" + good[3]
    parser = FrameParser()
    out = []
    for i in range(0, len(stream), 7):
        out += parser.feed(stream[i:i + 7])
    assert out == [good[0], good[2], good[3]]
    assert parser.bad_checksums == 1
    assert parser.discarded_bytes == len(good[1]) + len(b"\x00garbageBRx")


def test_truncated_frame_does_not_swallow_the_next():
    good = frames()
    stream = good[0][:-15] + good[1] + good[2]
    parser = FrameParser()
    assert parser.feed(stream) == [good[1], good[2]]
    assert parser.bad_checksums == 1
    # stock brping loses the frame after the truncated one (pitfall 10)
    stock = PingParser()
    complete = sum(stock.parse_byte(b) == PingParser.NEW_MESSAGE for b in stream)
    assert complete < 2


def test_false_start_with_huge_length_is_skipped_at_once():
    good = frames(1)[0]
    parser = FrameParser()
    assert parser.feed(b"BR\xff\xff\x00\x00\x00\x00" + good) == [good]
    assert parser.discarded_bytes == 8


def test_flush_drops_a_truncated_tail():
    good = frames(2)
    parser = FrameParser()
    assert parser.feed(good[0] + good[1][:30]) == [good[0]]
    assert parser.pending == 30
    assert parser.flush() == 30 and parser.discarded_bytes == 30 and parser.pending == 0
