"""Fuzzing every decoder of untrusted bytes: MOOS packets and packet streams, Ping frames and frame
streams, Ping Viewer logs, .alog lines with their binary placeholders (and .alog.gz).

Each may raise only its own documented error type, within a memory bound (tracemalloc's peak)
per input. No time is asserted (``deadline=None``: a busy machine must not fail a test); a
decoder that hangs is stopped by the suite's timeout, and the MOOSDB's linear-time wildcard
match is checked on hostile patterns against an independent matcher. The runs here are short (about 20 s in all);
``AUVPLUME_FUZZ_EXAMPLES=20000 pytest tests/test_fuzz_decoders.py`` runs a long campaign.
"""
from __future__ import annotations

import gzip
import os
import re
import struct
import tracemalloc
from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auvplume.moos import codec
from auvplume.moos.alog import ALogWriter, UnreadableLog, read_alog
from auvplume.moos.codec import Message, ProtocolError
from auvplume.ping360.log import LogFormatError, LogWriter, format_timestamp, read_log
from auvplume.ping360.messages import (AUTO_DEVICE_DATA, DEVICE_DATA, FrameParser, MalformedPing, Ping,
                                       decode_ping, encode_ping)

# thousands of inputs: with the process tests, outside the quick run (-m "not slow")
pytestmark = pytest.mark.slow

MB = 1 << 20


def fuzz(examples: int):
    """Hypothesis settings: ``examples`` here (or AUVPLUME_FUZZ_EXAMPLES), no time limit per input."""
    return settings(max_examples=int(os.environ.get("AUVPLUME_FUZZ_EXAMPLES", examples)), deadline=None,
                    derandomize="AUVPLUME_FUZZ_EXAMPLES" not in os.environ,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                           HealthCheck.data_too_large])


@contextmanager
def memory_bound(limit: int):
    tracemalloc.start()
    try:
        yield
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < limit, f"decoding took {peak / MB:.1f} MB"


@st.composite
def mutated(draw, good: bytes) -> bytes:
    """``good`` with a few flips, cuts, insertions, or int32 fields overwritten by extremes."""
    data = bytearray(good)
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(["flip", "cut", "insert", "int", "delete"]))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if kind == "flip" and data:
            data[at] ^= draw(st.integers(1, 255))
        elif kind == "cut":
            del data[at:]
        elif kind == "insert":
            data[at:at] = draw(st.binary(max_size=16))
        elif kind == "delete":
            del data[at:at + draw(st.integers(1, 8))]
        elif kind == "int" and len(data) >= at + 4:
            value = draw(st.sampled_from([0, 1, -1, 8, 9, 53, 54, 2**31 - 1, -2**31, 0x7FFFFFF0]))
            struct.pack_into("<i", data, at, value)
    return bytes(data)


# --- MOOS packets ------------------------------------------------------------------------------

text_field = st.text(max_size=12)
moos_messages = st.builds(
    Message, st.sampled_from("NRU*/QiWKT.C"), st.sampled_from("DSB~"), text_field, st.integers(-2**31, 2**31 - 1),
    text_field, text_field, text_field, st.floats(allow_nan=False), st.floats(allow_nan=False),
    st.floats(allow_nan=False), st.binary(max_size=64))
moos_packets = st.lists(moos_messages, max_size=4).map(codec.encode_packet)


@fuzz(150)
@given(st.one_of(st.binary(max_size=300), moos_packets.flatmap(mutated)))
def test_fuzz_moos_packet_decodes_or_raises_protocol_error(packet):
    with memory_bound(2 * MB):
        try:
            messages = codec.decode_packet(packet)
        except ProtocolError:
            return
    # what decodes is exactly what was sent (but for the compressed flag, which MOOS never sets)
    assert codec.encode_packet(messages) == packet[:8] + b"\0" + packet[9:]


@fuzz(100)
@given(st.lists(st.one_of(moos_packets, moos_packets.flatmap(mutated)), min_size=1, max_size=6),
       st.lists(st.integers(0, 2000), max_size=8))
def test_fuzz_moos_packet_stream(packets, cuts):
    stream = b"".join(p[:8] + b"\0" + p[9:] for p in packets)      # the compressed flag is not kept
    decoder = codec.PacketDecoder(max_packet_size=64 * 1024)
    got = []
    with memory_bound(2 * MB):
        try:
            previous = 0
            for cut in sorted(min(c, len(stream)) for c in cuts) + [len(stream)]:
                got += decoder.feed(stream[previous:cut])
                previous = cut
        except ProtocolError:
            return
    # no error: every packet must have come back, whole and in order (a mutation can make one
    # valid packet into another, so compare the bytes they re-encode to)
    assert b"".join(codec.encode_packet(p) for p in got) + stream[len(stream) - decoder.buffered:] == stream


@fuzz(300)
@given(st.text(alphabet="ab*?", max_size=10), st.text(alphabet="ab", max_size=12))
def test_fuzz_wildcard_match_agrees_with_the_glob_definition(pattern, text):
    regex = "".join(".*" if c == "*" else "." if c == "?" else re.escape(c) for c in pattern)
    assert codec.wildcard_match(pattern, text) is (re.fullmatch(regex, text, re.DOTALL) is not None)


@fuzz(100)
@given(st.text(alphabet="a*?b", min_size=200, max_size=256),
       st.one_of(st.text(alphabet="a", max_size=5000), st.text(alphabet="ab", max_size=5000)))
def test_fuzz_wildcard_match_is_right_on_hostile_patterns(pattern, text):
    assert codec.wildcard_match(pattern, text) is glob_by_prefixes(pattern, text)


def glob_by_prefixes(pattern: str, text: str) -> bool:
    """MOOS glob by dynamic programming over the text's prefixes (never backtracks)."""
    codes = np.array([ord(c) for c in text], dtype=np.int64)
    matched = np.zeros(len(text) + 1, bool)      # does the pattern so far match text[:j]?
    matched[0] = True
    for c in pattern:
        if c == "*":
            matched = np.maximum.accumulate(matched)
        else:
            step = np.zeros_like(matched)
            step[1:] = matched[:-1] & (True if c == "?" else codes == ord(c))
            matched = step
    return bool(matched[-1])


@fuzz(200)
@given(st.text(max_size=400))
def test_fuzz_wildcard_registration_parses_or_raises_protocol_error(spec):
    try:
        app, var, _ = codec.parse_wildcard(spec)
    except ProtocolError:
        return
    assert len(app) <= codec.MAX_PATTERN_LENGTH and len(var) <= codec.MAX_PATTERN_LENGTH


# --- Ping frames -------------------------------------------------------------------------------

@st.composite
def pings(draw) -> Ping:
    auto = draw(st.booleans())
    n = draw(st.integers(1, 40))
    u16 = st.integers(0, 65535)
    common = dict(mode=1, gain_setting=draw(st.integers(0, 2)), angle=draw(st.integers(0, 399)),
                  transmit_duration=draw(u16), sample_period=draw(u16), transmit_frequency=draw(u16),
                  number_of_samples=n, data=np.frombuffer(draw(st.binary(min_size=n, max_size=n)), np.uint8))
    if auto:
        return Ping(AUTO_DEVICE_DATA, **common, start_angle=draw(st.integers(0, 399)),
                    stop_angle=draw(st.integers(0, 399)), num_steps=draw(st.integers(1, 10)), delay=0)
    return Ping(DEVICE_DATA, **common)


ping_frames = pings().map(encode_ping)


@fuzz(300)
@given(st.one_of(st.binary(max_size=200), ping_frames.flatmap(mutated)))
def test_fuzz_ping_frame_decodes_or_raises_malformed_ping(frame):
    with memory_bound(2 * MB):
        try:
            ping = decode_ping(frame)
        except MalformedPing:
            return
    assert encode_ping(ping, *frame[6:8]) == frame


@fuzz(200)
@given(st.lists(st.tuples(ping_frames, st.binary(max_size=30).map(lambda b: b.replace(b"B", b""))),
                min_size=1, max_size=6), st.lists(st.integers(0, 1000), max_size=8))
def test_fuzz_ping_frame_stream_recovers_every_frame_between_garbage(parts, cuts):
    # garbage without 'B' cannot start a false frame: every real frame must come out
    stream = b"".join(frame + junk for frame, junk in parts)
    parser = FrameParser()
    got = []
    with memory_bound(2 * MB):
        previous = 0
        for cut in sorted(min(c, len(stream)) for c in cuts) + [len(stream)]:
            got += parser.feed(stream[previous:cut])
            previous = cut
        parser.flush()
    assert got == [frame for frame, _ in parts]


# --- Ping Viewer logs --------------------------------------------------------------------------

def ping_viewer_log(directory, frames) -> bytes:
    path = directory / "seed.bin"
    path.unlink(missing_ok=True)
    with LogWriter(path) as writer:
        for i, frame in enumerate(frames):
            writer.write(frame, format_timestamp(i * 0.1))
    return path.read_bytes()


@fuzz(150)
@given(st.lists(ping_frames, max_size=4), st.data())
def test_fuzz_ping_viewer_log_reads_or_raises_log_format_error(tmp_path_factory, frames, data):
    work = tmp_path_factory.getbasetemp() / "fuzz_pingviewer"
    work.mkdir(exist_ok=True)
    raw = data.draw(mutated(ping_viewer_log(work, frames)))
    path = work / "fuzzed.bin"
    path.write_bytes(raw)
    with memory_bound(4 * MB):
        try:
            reader = read_log(path)
        except LogFormatError:
            return
        list(reader.pings())
        list(reader.raw_records())


# --- .alog lines and binary placeholders ------------------------------------------------------

numbers = st.sampled_from(["0", "12", "-12", "1e30", "99999999999999999999999", "nan", "x", "", "9" * 5000])
placeholders = st.builds(
    lambda name, offset, size: f"<MOOS_BINARY>File={name},Offset={offset},Bytes={size}</MOOS_BINARY>",
    st.sampled_from(["LOG.blog", "../LOG.blog", "/etc/passwd", "", ".", "sub/LOG.blog", "LOG.alog", "nope"]),
    numbers, numbers)
alog_lines = st.one_of(
    st.builds(lambda t, n, s, v: f"{t} {n} {s} {v}", st.sampled_from(["1.00000", "-3.5", "x", "1e9", ""]),
              st.sampled_from(["NAV_X", "PING", "%", ""]), st.sampled_from(["src", "a:b@c", ""]),
              st.one_of(placeholders, st.text(max_size=20), numbers)),
    st.sampled_from(["%% LOGSTART 12.5", "%% DATATYPE MARKING ON", "%", "D:x", "S:"]),
    st.text(max_size=40))


@fuzz(200)
@given(st.lists(alog_lines, max_size=20), st.booleans(), st.data())
def test_fuzz_alog_lines_and_placeholders_read_without_raising(tmp_path_factory, lines, compressed, data):
    base = tmp_path_factory.getbasetemp() / "fuzz_alog"
    work = base / "logs"
    if not work.exists():
        (work / "sub").mkdir(parents=True)
        (work / "sub" / "LOG.blog").write_bytes(b"outside")
        (base / "LOG.blog").write_bytes(b"outside")
        with ALogWriter(work / "LOG.alog", 0.0) as writer:      # a real .blog beside the log
            for i in range(5):
                writer.write(float(i), "PING", "iPing", bytes([65 + i]) * 10)
    blog = (work / "LOG.blog").read_bytes()
    text = "\n".join(lines).encode("utf-8", "surrogateescape")
    path = work / ("fuzzed.alog.gz" if compressed else "fuzzed.alog")
    if compressed:
        text = data.draw(mutated(gzip.compress(text)))
    path.write_bytes(text)
    with memory_bound(8 * MB):
        try:
            log = read_alog(path, report=False)
        except UnreadableLog as error:   # nothing decompresses: one error naming the file
            assert compressed and str(path) in str(error)
            return
    for entry in log.entries:
        if isinstance(entry.value, bytes):
            assert entry.value in blog and entry.value != b"outside"
