"""Codec round trips and its refusal of malformed streams."""
from __future__ import annotations

import struct

import pytest

from auvplume.moos import codec
from auvplume.moos.codec import DataType, Message, MsgType, ProtocolError


def sample_messages():
    return [
        Message(MsgType.NOTIFY, DataType.DOUBLE, "NAV_X", 3, "pNav", "aux", "", 12.5, 4.25),
        Message(MsgType.NOTIFY, DataType.STRING, "NOTE", 4, "p", payload="café °C".encode()),
        Message(MsgType.NOTIFY, DataType.BINARY, "PING_DATA", 5, "iPing", payload=bytes(range(256)) * 5),
        Message(MsgType.NOTIFY, DataType.STRING, "K\udcff", source="s\udc80", payload=b"\xff\x00"),
    ]


def test_round_trip_keeps_every_field_and_any_bytes():
    messages = sample_messages()
    assert codec.PacketDecoder().feed(codec.encode_packet(messages)) == [messages]
    wire = codec.encode_message(messages[3])
    assert b"K\xff" in wire and b"s\x80" in wire


def test_length_fields_include_themselves():
    m = Message(MsgType.NULL, DataType.DOUBLE)
    wire = codec.encode_message(m)
    assert len(wire) == 54 and struct.unpack_from("<i", wire)[0] == 54
    packet = codec.encode_packet([m, m])
    assert struct.unpack_from("<iiB", packet) == (9 + 108, 2, 0)


def test_several_packets_in_one_chunk_and_a_partial_tail():
    one = codec.encode_packet(sample_messages()[:2])
    two = codec.encode_packet(sample_messages()[2:])
    decoder = codec.PacketDecoder()
    got = decoder.feed(one + two + one[:20])
    assert len(got) == 2 and decoder.buffered == 20
    assert decoder.feed(one[20:]) == [sample_messages()[:2]]


@pytest.mark.parametrize("garbage", [
    b"hello world, this is not MOOS at all",          # length 0x6c6c6568: absurd
    struct.pack("<iiB", 5, 0, 0) + b"xxxx",            # shorter than a header
    struct.pack("<iiB", 9 + 4, 1, 0) + b"\0\0\0\0",    # message shorter than 54 bytes
    struct.pack("<iiB", 9, -1, 0),                     # negative count
])
def test_garbage_raises_protocol_error(garbage):
    with pytest.raises(ProtocolError):
        codec.PacketDecoder().feed(garbage)


def test_inconsistent_lengths_raise():
    good = bytearray(codec.encode_packet([sample_messages()[1]]))
    bad_string = bytearray(good)
    struct.pack_into("<i", bad_string, 9 + 10, 10_000)        # source length past the end
    with pytest.raises(ProtocolError):
        codec.decode_packet(bytes(bad_string))
    stray = bytearray(good) + b"zz"
    struct.pack_into("<i", stray, 0, len(stray))               # bytes after the last message
    with pytest.raises(ProtocolError):
        codec.decode_packet(bytes(stray))
    too_many = bytearray(good)
    struct.pack_into("<i", too_many, 4, 2)                     # count says 2, only 1 present
    with pytest.raises(ProtocolError):
        codec.decode_packet(bytes(too_many))


def test_max_packet_size_guards_the_buffer():
    packet = codec.encode_packet([sample_messages()[2]])
    with pytest.raises(codec.PacketTooLarge):
        codec.PacketDecoder(max_packet_size=1000).feed(packet[:8])


def test_feed_can_stop_after_one_packet_so_the_limit_can_change():
    small, big = codec.encode_packet(sample_messages()[:1]), codec.encode_packet(sample_messages()[2:3])
    decoder = codec.PacketDecoder(max_packet_size=len(small))
    assert decoder.feed(small + big, max_packets=1) == [sample_messages()[:1]]
    decoder.max_packet_size = len(big)
    assert decoder.feed(b"") == [sample_messages()[2:3]] and decoder.buffered == 0


def test_wildcard_match_does_not_backtrack():
    # a .* regex takes about 24 s on this; the glob match is one scan per piece
    assert not codec.wildcard_match("*a" * 8 + "b", "a" * 60)
    assert codec.wildcard_match("*a" * 8 + "b", "a" * 60 + "b")
    assert not codec.wildcard_match("*a*" * 128, "b" * 100_000)


def test_overlong_wildcard_patterns_are_refused():
    assert codec.parse_wildcard(codec.format_wildcard("x" * 256))[1] == "x" * 256
    with pytest.raises(ProtocolError, match="longer than 256"):
        codec.parse_wildcard(codec.format_wildcard("*a" * 129))
    with pytest.raises(ProtocolError):
        codec.parse_wildcard(codec.format_wildcard("*", "?" * 257))


def test_protocol_check_is_case_insensitive_and_nul_terminated():
    assert codec.protocol_matches(codec.PROTOCOL_STRING)
    assert codec.protocol_matches(b"elks can't dance 2/8/10".ljust(32, b"\0"))
    assert not codec.protocol_matches(b"ELKS CAN'T DANCE 2/8/1".ljust(32, b"\0"))
    assert not codec.protocol_matches(b"NOT THE MOOS PROTOCOL".ljust(32, b"\0"))
    assert len(codec.PROTOCOL_STRING) == 32


@pytest.mark.parametrize("pattern, text, expected", [
    ("*", "", True), ("*", "ANY", True), ("GOLDEN_W*", "GOLDEN_W1", True),
    ("GOLDEN_W*", "GOLDEN_X", False), ("A?C", "ABC", True), ("A?C", "AC", False),
    ("*_X", "NAV_X", True), ("*_X", "NAV_Y", False), ("a*b*c", "aXbYc", True),
    ("abc", "ABC", False), ("", "", True), ("", "a", False), ("a.b", "aXb", False),
    ("*W*", "GOLDEN_W2", True), ("a*", "b", False), ("??", "abc", False),
])
def test_wildcard_match_is_moos_glob(pattern, text, expected):
    assert codec.wildcard_match(pattern, text) is expected


def test_message_type_helpers():
    d, s, b = sample_messages()[:3]
    assert d.is_double() and not d.is_string()
    assert s.is_string() and not s.is_binary() and s.text == "café °C"
    assert b.is_string() and b.is_binary()
    with pytest.raises(ValueError):
        codec.encode_message(Message("NN", DataType.DOUBLE))
