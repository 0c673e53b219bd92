"""``ALogStream``, the .alog read a line at a time: the same entries, malformed lines and damage as
``read_alog`` on every real log, a names filter that gives exactly the filtered entries, and
.alog.gz (whole or damaged) read the same way."""
from __future__ import annotations

import gzip

import pytest

from auvplume.moos.alog import ALogStream, ALogWriter, banner, format_entry, read_alog

ALOGS = "data/moos-examples/alog"
OBSTACLE_XLOG = (f"{ALOGS}/moosivp-pr51-s1_alpha_obstaclemgr-2025/MOOSLog_12_6_2025_____11_43_18/"
                 "MOOSLog_12_6_2025_____11_43_18.xlog")


def keys(entries):
    return [(e.time, e.name, e.source, type(e.value), e.value, e.lineno) for e in entries]


def test_every_real_log_streams_as_it_reads(shared_file):
    root = shared_file(ALOGS)
    logs = sorted(root.rglob("*.alog")) + sorted(root.rglob("*.xlog"))
    assert len(logs) >= 11
    for path in logs:
        whole = read_alog(path)
        stream = ALogStream(path)
        assert keys(stream) == keys(whole.entries), path
        assert stream.header == whole.header and stream.malformed == whole.malformed == []
        nav = ALogStream(path, names={"NAV_X", "NAV_HEADING"})
        assert keys(nav) == keys(e for e in whole.entries if e.name in ("NAV_X", "NAV_HEADING")), path


def test_a_filter_skips_multi_line_values_whole(shared_file):
    path = shared_file(OBSTACLE_XLOG)
    whole = read_alog(path)
    assert any("\n" in str(e.value) for e in whole.entries)
    others = ALogStream(path, names=lambda name: name != "DB_VARSUMMARY")
    assert keys(others) == keys(e for e in whole.entries if e.name != "DB_VARSUMMARY")
    assert others.malformed == []          # the skipped value's continuation lines are not "no timestamp"


def test_malformed_lines_binary_payloads_and_types_as_read_alog_gives_them(tmp_path, capsys):
    path = tmp_path / "LOG.alog"
    with ALogWriter(path, 100.0) as writer:
        writer.write_relative(0.5, "NAV_X", "uSim", 1.25)
        writer.write_relative(1.0, "PING", "iPing", bytes(range(256)) + b"\n\x00")
        writer.write_relative(1.5, "V", "src", "12")           # a short numeric string: a string
        writer.write_relative(2.0, "NOTE", "src", "two\nlines")
    with open(path, "a") as log:
        log.write(format_entry(2.5, "W", "src", 3.0) + "\ngarbage\n3.0 ONLYNAME\n"
                  "4.0 P src <MOOS_BINARY>File=../x.blog,Offset=0,Bytes=3</MOOS_BINARY>\n"
                  + format_entry(5.0, "V", "src", "text") + "\n")
    whole = read_alog(path)
    reported = capsys.readouterr().err
    stream = ALogStream(path)
    assert keys(stream) == keys(whole.entries)
    assert capsys.readouterr().err == reported and "3 malformed line(s)" in reported
    assert stream.malformed == whole.malformed and len(stream.malformed) == 3
    assert [e.value for e in stream] == [1.25, bytes(range(256)) + b"\n\x00", "12", "two\nlines", 3.0, "text"]
    assert list(ALogStream(path, names={"PING"}))[0].value == bytes(range(256)) + b"\n\x00"


def test_a_variable_found_to_hold_strings_is_strings_from_then_on(tmp_path):
    path = tmp_path / "t.alog"
    path.write_text(banner("t.alog", 0.0) + format_entry(0.0, "V", "s", 1.0) + "\n"
                    + format_entry(1.0, "V", "s", "word") + "\n" + format_entry(2.0, "V", "s", 2.0) + "\n")
    padded = [f"{text:<12}" for text in ("1.00000", "2.00000")]     # pLogger's double columns
    assert [e.value for e in ALogStream(path)] == [1.0, "word", padded[1]]
    assert [e.value for e in read_alog(path).entries] == [padded[0], "word", padded[1]]


@pytest.mark.parametrize("damage", [None, "truncated", "corrupt"])
def test_gzipped_logs_stream_whole_or_to_their_damage(tmp_path, capsys, damage):
    plain = tmp_path / "LOG.alog"
    with ALogWriter(plain, 1000.0) as writer:
        for i in range(3000):
            writer.write(1000.0 + i, "NAV_X", "uSim", float(i))
            writer.write(1000.0 + i, "NOTE", "uSim", f"note {i}")
    packed = bytearray(gzip.compress(plain.read_bytes()))
    if damage == "truncated":
        packed = packed[:len(packed) // 2]
    elif damage == "corrupt":
        packed[len(packed) // 2:len(packed) // 2 + 64] = bytes(64)
    path = tmp_path / "LOG.alog.gz"
    path.write_bytes(bytes(packed))
    whole = read_alog(path)
    capsys.readouterr()
    stream = ALogStream(path)
    # (what a damaged stream inflates to can make a variable look like strings, which read_alog
    # then applies to its earlier values too)
    assert [(e.time, e.name, e.lineno) for e in stream] == [(e.time, e.name, e.lineno) for e in whole.entries]
    assert stream.damage == whole.damage
    if damage is None:
        assert keys(stream) == keys(read_alog(plain).entries) and capsys.readouterr().err == ""
    else:
        assert 100 < len(whole.entries) < 6000 and "compressed data" in capsys.readouterr().err
