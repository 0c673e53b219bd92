"""Ping Viewer logs: the real recordings, both string encodings, odd chunking, writing."""
from __future__ import annotations

import struct
from collections import Counter
from datetime import datetime

import numpy as np
import pytest

from auvplume.ping360.log import (UTF8, UTF16, LogFormatError, LogHeader, LogWriter,
                                  format_timestamp, iter_pings, log_file_name, parse_timestamp,
                                  read_log)
from auvplume.ping360.messages import (AUTO_DEVICE_DATA, DEVICE_DATA, DEVICE_INFORMATION, Ping,
                                       decode_ping, encode_device_information, encode_ping)

DUKE = "data/ping360/duke_robosub/SampleTylerData.bin"
JUNAYED = "data/ping360/junayed/2024-03-13_15-50-16_Gain_0.repacked.pingmsgs"


def test_duke_log_header_and_records(shared_file):
    reader = read_log(shared_file(DUKE))
    assert reader.header == LogHeader(1, "36168c2", "2022-03-07T11:50:10-03:00", "",
                                      "Windows 10 Version 2009", "10", 1, 2, UTF16)
    records = list(reader)
    assert reader.chunks == 530
    assert Counter(r.message_id for r in records) == {DEVICE_DATA: 505, DEVICE_INFORMATION: 22}
    # the three truncated records cost exactly themselves
    assert reader.bad_frames == 3 and not reader.truncated_record
    assert records[0].timestamp == "00:00:00.299" and records[-1].timestamp == "00:00:28.841"
    assert records[-1].seconds == pytest.approx(28.841)
    assert all(a.seconds <= b.seconds for a, b in zip(records, records[1:]))
    info = records[0]
    assert info.message_id == DEVICE_INFORMATION and info.frame[8:13] == bytes([2, 67, 3, 1, 1])


def test_duke_log_pings(shared_file):
    reader = read_log(shared_file(DUKE))
    pings = list(reader.pings())
    assert len(pings) == 505 and reader.malformed_pings == 0
    settings = Counter((p.gain_setting, p.transmit_duration, p.sample_period,
                        p.transmit_frequency, p.number_of_samples) for p in pings)
    assert settings == {(0, 27, 222, 750, 1200): 503, (0, 11, 88, 750, 1200): 2}
    main = [p for p in pings if p.sample_period == 222]
    assert main[0].range_m() == pytest.approx(4.995)
    angles = [p.angle for p in main]
    assert min(angles) == 150 and max(angles) == 250
    assert [p.angle for p in pings[:3]] == [201, 202, 203]   # the two startup pings first
    assert [p.sample_period for p in pings[:3]] == [88, 88, 222]
    # back and forth in 1-grad steps, reversing at the sector edges
    turns = [b for a, b, c in zip(angles, angles[1:], angles[2:]) if (b - a) * (c - b) < 0]
    assert set(turns) <= {150, 250} and len(turns) >= 4
    # the target at about 2.5 m near device angle 195 (PROVENANCE)
    near = [p for p in main if 193 <= p.angle <= 198]
    index = np.arange(1200) * main[0].range_m() / 1200
    strongest = max(near, key=lambda p: p.data[index > 1.0].max())
    peak = index[index > 1.0][strongest.data[index > 1.0].argmax()]
    assert 2.3 < peak < 2.8 and strongest.data.max() >= 150


def test_plain_frame_stream(shared_file):
    reader = read_log(shared_file(JUNAYED))
    assert reader.header is None
    pings = list(reader.pings())
    assert len(pings) == 101 and reader.bad_frames == 0
    assert [p.angle for p in pings] == list(range(150, 251))
    assert {(p.mode, p.gain_setting, p.transmit_duration, p.sample_period,
             p.transmit_frequency, p.number_of_samples) for p in pings} == {(0, 0, 16, 90, 1000, 1200)}
    assert list(iter_pings(shared_file(JUNAYED))) == pings


def test_junayed_frames_match_the_text_dump(shared_file):
    """The repacked frames carry what the brping text dump printed (angles, data)."""
    text = shared_file("data/ping360/junayed/2024-03-13_15-50-16_Gain_0.csv").read_text()
    blocks = text.split("ID: 2300 - device_data")[1:]
    pings = list(iter_pings(shared_file(JUNAYED)))
    assert len(blocks) == len(pings) == 101
    for block, ping in zip(blocks, pings):
        angle = int(block.split("- angle: ")[1].split()[0])
        values = block.split("- data: [")[1].split("]")[0]
        data = bytes(int(v.strip(" '"), 16) for v in values.split(","))
        assert (angle, data) == (ping.angle, ping.data.tobytes())


def test_rewriting_the_duke_log_is_byte_exact(shared_file, tmp_path):
    source = shared_file(DUKE)
    reader = read_log(source)
    out = tmp_path / "copy.bin"
    with LogWriter(out, reader.header) as writer:
        for stamp, chunk in reader.raw_records():
            writer.write(chunk, stamp)
    assert out.read_bytes() == source.read_bytes()


def make_pings(count=6, n=100):
    rng = np.random.default_rng(7)
    pings = []
    for i in range(count):
        extra = dict(start_angle=390, stop_angle=10, num_steps=1, delay=0) if i % 2 else {}
        pings.append(Ping(AUTO_DEVICE_DATA if i % 2 else DEVICE_DATA, 1, 1, (395 + i) % 400, 53,
                          444, 750, n, rng.integers(0, 256, n, dtype=np.uint8), **extra))
    return pings


@pytest.mark.parametrize("encoding", [UTF16, UTF8])
def test_writer_reader_round_trip(tmp_path, encoding):
    pings = make_pings()
    path = tmp_path / "log.bin"
    header = LogHeader(hash="abc1234", date_time="2026-01-02T03:04:05+00:00", tag="v1",
                       os_name="Linux", os_version="6", encoding=encoding)
    with LogWriter(path, header) as writer:
        writer.write(encode_device_information(firmware_version_major=3, firmware_version_minor=3,
                                               firmware_version_patch=1), "00:00:00.001")
        for i, ping in enumerate(pings):
            writer.write(encode_ping(ping), format_timestamp(0.05 * (i + 1)))
    raw = path.read_bytes()
    magic_count = struct.unpack(">I", raw[:4])[0]
    assert magic_count == (52 if encoding == UTF16 else 26)
    reader = read_log(path)
    assert reader.header == header
    records = list(reader)
    assert [r.timestamp for r in records][:3] == ["00:00:00.001", "00:00:00.050", "00:00:00.100"]
    assert list(reader.pings()) == pings
    assert reader.bad_frames == 0 and reader.discarded_bytes == 0


def test_default_timestamps_are_elapsed_time(tmp_path):
    path = tmp_path / "log.bin"
    with LogWriter(path) as writer:
        for ping in make_pings(3):
            writer.write(encode_ping(ping))
        assert writer.records == 3
    reader = read_log(path)
    stamps = [r.seconds for r in reader]
    assert len(stamps) == 3 and all(0 <= s < 60 for s in stamps)
    assert reader.header.family == 1 and reader.header.device_type == 2 and reader.header.hash
    with pytest.raises(ValueError, match="timestamp"):
        LogWriter(tmp_path / "other.bin").write(b"x", "")


def test_records_with_partial_several_and_corrupt_frames(tmp_path):
    pings = make_pings(6)
    frames = [encode_ping(p) for p in pings]
    corrupt = bytearray(frames[2])
    corrupt[40] ^= 0xFF
    stream = frames[0] + frames[1] + bytes(corrupt) + frames[3] + frames[4][:-20]
    # cut the stream at awkward places: inside headers, inside data, several frames per chunk
    cuts = [5, 9, 230, 231, len(frames[0]) * 2 + 3, 400, len(stream)]
    path = tmp_path / "chunks.bin"
    with LogWriter(path) as writer:
        previous = 0
        for i, cut in enumerate(cuts):
            writer.write(stream[previous:cut], format_timestamp(i))
            previous = cut
        writer.write(frames[5], format_timestamp(99))
    reader = read_log(path)
    got = list(reader.pings())
    # frame 2 is corrupt; frame 4 is truncated and frame 5 follows it in the next record
    assert got == [pings[0], pings[1], pings[3], pings[5]]
    assert reader.bad_frames == 2 and reader.chunks == len(cuts) + 1
    records = list(reader)
    # a frame carries the timestamp of the record in which it completed
    assert [r.timestamp for r in records[:2]] == [format_timestamp(2), format_timestamp(5)]
    assert records[-1].timestamp == format_timestamp(99)


def test_truncated_file_keeps_every_complete_frame(shared_file, tmp_path):
    raw = shared_file(DUKE).read_bytes()
    full = list(read_log(shared_file(DUKE)))
    cut = tmp_path / "cut.bin"
    cut.write_bytes(raw[: len(raw) - 700])
    reader = read_log(cut)
    records = list(reader)
    assert reader.truncated_record
    assert [r.frame for r in records] == [r.frame for r in full[:-1]]
    assert reader.bad_frames == 4


@pytest.mark.parametrize("field", ["record", "timestamp"])
def test_a_record_length_is_bounded_by_the_file_size(tmp_path, field):
    import tracemalloc

    good = make_pings(2)
    path = tmp_path / "claims.bin"
    with LogWriter(path) as writer:
        writer.write(encode_ping(good[0]), format_timestamp(0))
    stamp = format_timestamp(1).encode("utf-16-be")
    with open(path, "ab") as f:                     # a record claiming 0xFFFFFFFE bytes
        if field == "record":
            f.write(struct.pack(">I", len(stamp)) + stamp + struct.pack(">I", 0xFFFFFFFE))
        else:
            f.write(struct.pack(">I", 0xFFFFFFFE) + stamp)
        f.write(encode_ping(good[1]))
    reader = read_log(path)
    tracemalloc.start()
    try:
        got = list(reader.pings())
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # what follows a lying length is read as the truncated last record, frames and all
    assert got == (good if field == "record" else good[:1]) and reader.truncated_record
    assert peak < 16 * 2**20, f"reading asked for {peak / 2**20:.0f} MB"


def test_empty_and_malformed_pings_are_skipped_and_counted(tmp_path):
    from auvplume.ping360.messages import encode_message

    good = make_pings(1)[0]
    path = tmp_path / "odd.bin"
    with LogWriter(path) as writer:
        writer.write(encode_message(DEVICE_DATA, angle=3, number_of_samples=1200), "00:00:00.000")
        writer.write(encode_message(DEVICE_DATA, angle=4, number_of_samples=2, data=bytes(40)),
                     "00:00:00.010")
        writer.write(encode_ping(good), "00:00:00.020")
    reader = read_log(path)
    assert list(reader.pings()) == [good]
    assert reader.empty_pings == 1 and reader.malformed_pings == 1


def test_bad_headers_are_clear_errors(tmp_path):
    path = tmp_path / "bad.bin"
    with LogWriter(path, LogHeader(version=7)) as _:
        pass
    with pytest.raises(LogFormatError, match="version 7"):
        read_log(path)
    with LogWriter(tmp_path / "good.bin") as _:
        pass
    raw = (tmp_path / "good.bin").read_bytes()
    (tmp_path / "short.bin").write_bytes(raw[:60])
    with pytest.raises(LogFormatError, match="ends inside the log header"):
        read_log(tmp_path / "short.bin")


def test_names_and_timestamps():
    assert log_file_name(datetime(2023, 1, 31, 17, 58, 45)) == "ping360_230131_175845.bin"
    assert format_timestamp(3723.0456) == "01:02:03.046"
    assert parse_timestamp("01:02:03.046") == pytest.approx(3723.046)
    assert parse_timestamp("") is None
    assert decode_ping(encode_ping(make_pings(1)[0])).angle == 395


@pytest.mark.slow
def test_read_command_summarises_a_real_log(shared_file):
    import subprocess
    import sys

    path = shared_file(DUKE)
    result = subprocess.run([sys.executable, "-m", "auvplume", "ping360", "read", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "Ping Viewer log" in out and "firmware 3.1.1" in out
    assert "pings 505" in out and "bad frames 3" in out
    assert "angles 150..250 grads" in out and "sector 150->250 clockwise" in out
    assert "503 x 2300: mode 1, gain 0, tx 27 us, sample period 222" in out
    assert "range 4.995 m" in out and "duration 28.542 s" in out


def test_read_command_json_and_errors(shared_file, tmp_path, capsys):
    import json

    from auvplume.ping360.cli import covering_arc, main

    assert main(["read", "--json", "--speed-of-sound", "1450",
                 str(shared_file(JUNAYED))]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["pings"] == 101 and summary["header"] is None
    assert summary["angles"]["sector"] == [150, 250]
    assert summary["settings"][0]["range_m"] == pytest.approx(2.025 * 1450 / 1500, abs=1e-3)
    (tmp_path / "notes.txt").write_text("not sonar data")
    assert main(["read", str(tmp_path / "notes.txt"), str(tmp_path / "missing.bin")]) == 1
    err = capsys.readouterr().err
    assert "no Ping-protocol frames" in err and "missing.bin" in err
    assert covering_arc({398, 399, 0, 1, 2}) == (398, 2)
    assert covering_arc(set(range(400))) == (0, 399)
    assert main(["bogus"]) == 2
