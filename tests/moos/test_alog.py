"""pLogger log files: every real MOOS-IvP log reads; the writer reproduces pLogger's bytes."""
from __future__ import annotations

from pathlib import Path

import pytest

from auvplume.moos.alog import ALogWriter, UnreadableLog, banner, format_entry, log_root_name, read_alog

ALOGS = "data/moos-examples/alog"
ALPHA = f"{ALOGS}/moosivp-pr51-s1_alpha-2025/MOOSLog_19_6_2025_____17_34_50/MOOSLog_19_6_2025_____17_34_50.alog"
JULIET = f"{ALOGS}/moosivp-pr51-s10_juliet-2025/JULIET_13_6_2025_____12_40_19/JULIET_13_6_2025_____12_40_19.alog"


def entry_lines(path: Path) -> list[bytes]:
    return [line for line in path.read_bytes().split(b"\n") if line and not line.startswith(b"%")]


def test_every_real_log_reads_without_error(shared_file, capsys):
    root = shared_file(ALOGS)
    logs = sorted(root.rglob("*.alog")) + sorted(root.rglob("*.xlog"))
    assert len(logs) >= 11
    for path in logs:
        log = read_alog(path)
        assert not log.malformed, (path, log.malformed[:3])
        if path.suffix == ".alog":
            assert log.logstart is not None and log.logstart > 1e9
            assert len(log.entries) == len(entry_lines(path)), path   # no continuation lines in alogs
    assert capsys.readouterr().err == ""


def test_alpha_log_contents(shared_file):
    log = read_alog(shared_file(ALPHA))
    assert log.logstart == 1750334690.048564
    assert log.header.log_file == "./MOOSLog_19_6_2025_____17_34_50/MOOSLog_19_6_2025_____17_34_50.alog"
    first = log.entries[0]
    assert (first.time, first.name, first.source, first.value) == (
        0.66422, "LOGGER_DIRECTORY", "pLogger", "./MOOSLog_19_6_2025_____17_34_50")
    rudder = next(e for e in log.entries if e.name == "DESIRED_RUDDER")
    assert rudder.is_double and rudder.value == 0.0 and rudder.source == "pMarinePIDV22"
    deploy = next(e for e in log.entries if e.name == "DEPLOY")
    assert (deploy.src, deploy.src_aux, deploy.value) == ("pHelmIvP", "HELM_VAR_INIT", "false")
    nested = next(e for e in log.entries if e.source.count(":") == 2)
    assert nested.src == "pHelmIvP" and ":" in nested.src_aux           # split at the first ':' only
    assert {"NAV_X", "NAV_Y", "NAV_HEADING"} <= {e.name for e in log.entries}
    assert any(e.value == "" for e in log.entries)                       # empty strings are kept


def test_juliet_negative_times_duplicates_and_modes(shared_file):
    log = read_alog(shared_file(JULIET))
    negative = [e for e in log.entries if e.time < 0]
    assert negative and negative[0].name == "USM_FSUMMARY" and negative[0].time == -0.24551
    times = [e.time for e in log.entries]
    assert times != sorted(times)                                        # out of order, kept as logged
    keys = [(e.time, e.name, e.source, e.value) for e in log.entries]
    assert len(keys) > len(set(keys))                                    # duplicates kept
    assert [e.time for e in log.sorted_entries()] == sorted(times)
    mode = [e for e in log.entries if e.name == "MODE" and e.source == "pHelmIvP:HELM_MODE"]
    assert "ACTIVE:LOITERING" in {e.value for e in mode}


def test_old_three_decimal_logs(shared_file):
    log = read_alog(shared_file(f"{ALOGS}/moosivp-tests-2008/app_alogclip_test.alog"))
    assert log.logstart == 1212385118.5
    assert log.entries[0].time == 0.625 and log.entries[0].value == 0.0
    debug = next(e for e in log.entries if e.name == "MOOS_DEBUG")
    assert debug.value == "** NEW CONTROLLER GAINS ARE **"
    warped = read_alog(shared_file(f"{ALOGS}/moosivp-ivpcheck-2011-warped/test.alog"))
    assert warped.logstart == 19545090399.7
    assert sum(e.name == "NAV_X" for e in warped.entries) == 1088


def test_header_only_log_and_empty_blog(shared_file):
    path = shared_file(f"{ALOGS}/moosivp-pr51-empty-2025/JULIET_13_6_2025_____12_44_23/"
                       "JULIET_13_6_2025_____12_44_23.alog")
    log = read_alog(path)
    assert log.entries == [] and log.logstart == 1749798858.255186
    assert path.with_suffix(".blog").stat().st_size == 0


def test_xlog_multiline_values_are_joined(shared_file):
    path = shared_file(f"{ALOGS}/moosivp-pr51-s1_alpha_obstaclemgr-2025/MOOSLog_12_6_2025_____11_43_18/"
                       "MOOSLog_12_6_2025_____11_43_18.xlog")
    log = read_alog(path)
    summary = next(e for e in log.entries if e.name == "DB_VARSUMMARY")
    lines = summary.value.split("\n")
    assert len(lines) > 10 and lines[0].startswith("AIS_REPORT ") and lines[1].startswith("AIS_REPORT_LOCAL")


def test_rewriting_real_entries_gives_the_same_bytes(shared_file, tmp_path):
    """pLogger's columns: re-writing every entry of real 5-decimal logs reproduces each line."""
    for relative in (ALPHA, JULIET):
        source = shared_file(relative)
        log = read_alog(source)
        out = tmp_path / "copy.alog"
        with ALogWriter(out, log.logstart) as writer:
            for entry in log.entries:
                writer.write_entry(entry)
        assert entry_lines(out) == entry_lines(source)


def test_banner_layout_matches_real_logs(shared_file):
    real = shared_file(ALPHA).read_text().splitlines()[:5]
    ours = banner("./MOOSLog_19_6_2025_____17_34_50/MOOSLog_19_6_2025_____17_34_50.alog",
                  1750334690.048564).splitlines()
    assert len(ours) == 5
    assert ours[0] == real[0] and ours[1] == real[1] and ours[3] == real[3] and ours[4] == real[4]
    assert ours[2].startswith("%% FILE OPENED ON  ") and len(ours[2]) == len(real[2])
    juliet = shared_file(JULIET).read_text().splitlines()[3]
    assert banner("x", 1749798619.27603).splitlines()[3] == juliet
    assert banner("x", 1.0, mark_datatype=True).splitlines()[4] == "%% DATATYPE MARKING ON"


def test_format_entry_columns():
    assert format_entry(0.66422, "DESIRED_RUDDER", "pMarinePIDV22", 0.0) == \
        "0.66422         DESIRED_RUDDER       pMarinePIDV22   0.00000      "
    assert format_entry(-0.24551, "NAV_SPEED_OVER_GROUND", "uSimMarine", -20.0) == \
        "-0.24551        NAV_SPEED_OVER_GROUND uSimMarine      -20.00000    "
    assert format_entry(1.5, "V", "src", "a b", mark_datatype=True).endswith("S:a b ")
    assert log_root_name("LOG_X", when=0, utc=True) == "LOG_X_1_1_1970_____00_00_00"
    assert log_root_name("LOG_X", timestamp=False) == "LOG_X"


def test_binary_payloads_round_trip_through_the_blog(tmp_path):
    payloads = [bytes(range(256)) * 4 + b"\n\x00end", b"", b"\n", bytes(1224)]
    path = tmp_path / "LOG" / "LOG.alog"
    path.parent.mkdir()
    with ALogWriter(path, 1000.0) as writer:
        writer.write(1000.5, "NAV_X", "uSim", 3.25)
        for i, payload in enumerate(payloads):
            writer.write(1001.0 + i, "PING_DATA", "iPing360", payload)
        writer.write(1010.0, "NOTE", "me", "after binary")
    lines = path.read_text().splitlines()
    assert lines[6] == ("1.00000         PING_DATA            iPing360        "
                        f"<MOOS_BINARY>File=LOG.blog,Offset=53,Bytes={len(payloads[0])}</MOOS_BINARY>")
    blog = path.with_suffix(".blog").read_bytes()
    assert blog.startswith(b"1.00000         PING_DATA            iPing360        " + payloads[0] + b"\n")
    log = read_alog(path)
    assert [e.value for e in log.entries] == [3.25, *payloads, "after binary"]
    assert all(e.is_binary for e in log.entries[1:5])


def test_types_survive_with_marks_and_short_numeric_strings_without(tmp_path):
    values = [("S", "12"), ("S", "1e5"), ("S", "-"), ("S", "2.00000"), ("D", 12.0), ("S", ""),
              ("S", " lead and trail "), ("S", "1750334612.05388")]
    for marked in (True, False):
        path = tmp_path / f"m{marked}.alog"
        with ALogWriter(path, 0.0, mark_datatype=marked) as writer:
            for i, (kind, value) in enumerate(values):
                writer.write(float(i), "V" if kind == "S" else "W", "src", value)
        got = [e.value for e in read_alog(path).entries]
        if marked:
            assert got == [v for _, v in values]
            assert [type(v) for v in got] == [type(v) for _, v in values]
        else:
            # short numeric strings are recognised by the missing double padding
            assert got[:4] == ["12", "1e5", "-", "2.00000"] and got[4] == 12.0 and got[5] == ""
            assert got[6] == "lead and trail "        # leading blanks merge with the padding
            # as long as a padded double, but V also holds strings: a variable keeps one type
            assert got[7] == "1750334612.05388"
        path = tmp_path / f"d{marked}.alog"
        with ALogWriter(path, 0.0, mark_datatype=marked) as writer:
            writer.write(0.0, "NUM", "src", 12.0)
            writer.write(1.0, "LONGSTR", "src", "1750334612.05388")
        assert [e.value for e in read_alog(path).entries] == [12.0, "1750334612.05388" if marked else 1750334612.05388]


def test_malformed_lines_are_reported_and_skipped(tmp_path, capsys):
    path = tmp_path / "bad.alog"
    path.write_text(
        banner("bad.alog", 100.0)
        + "garbage before any entry\n"
        + format_entry(1.0, "A", "src", 1.0) + "\n"
        + "2.0 ONLYNAME\n"
        + "3.0.1 X src 4 \n"
        + format_entry(4.0, "B", "src", "multi") [:-1] + "\nline two \n"
        + "5.0 P src <MOOS_BINARY>File=none.blog,Offset=0,Bytes=3</MOOS_BINARY>\n"
        + format_entry(6.0, "C", "src", "ok") + "\n"
    )
    log = read_alog(path)
    assert [(e.name, e.value) for e in log.entries] == [("A", 1.0), ("B", "multi\nline two"), ("C", "ok")]
    assert [m.lineno for m in log.malformed] == [6, 8, 9, 12]
    err = capsys.readouterr().err
    assert "4 malformed line(s)" in err and "none.blog" in err


def test_continuation_after_double_is_kept_as_string_join(tmp_path):
    path = tmp_path / "c.alog"
    path.write_text(format_entry(1.0, "S", "src", "a\nb\n\nc") + "\n")
    assert read_alog(path).entries[0].value == "a\nb\n\nc"


def test_missing_log_file_raises(tmp_path):
    with pytest.raises(OSError):
        read_alog(tmp_path / "nothing.alog")


def test_gzipped_logs_read_too(shared_file, tmp_path):
    import gzip

    source = shared_file(ALPHA)
    packed = tmp_path / "x.alog.gz"
    packed.write_bytes(gzip.compress(source.read_bytes()))
    assert [(e.time, e.name, e.value) for e in read_alog(packed).entries] == \
        [(e.time, e.name, e.value) for e in read_alog(source).entries]


def write_pinged_log(directory: Path, count: int = 200) -> Path:
    path = directory / "LOG.alog"
    with ALogWriter(path, 1000.0) as writer:
        for i in range(count):
            writer.write(1000.0 + i, "NAV_X", "uSim", float(i))
            writer.write(1000.0 + i, "PING", "iPing", bytes([i % 256]) * 100)
    return path


@pytest.mark.parametrize("damage", ["truncated", "corrupt", "not gzip"])
def test_a_damaged_gzipped_log_gives_its_good_prefix_and_a_report(tmp_path, capsys, damage):
    import gzip

    plain = write_pinged_log(tmp_path, 3000)
    packed = bytearray(gzip.compress(plain.read_bytes()))
    if damage == "truncated":                     # a logger killed while compressing
        packed = packed[:len(packed) // 2]
    elif damage == "corrupt":
        packed[len(packed) // 2:len(packed) // 2 + 64] = bytes(64)
    else:
        packed = bytearray(b"this was never gzip\n")
    path = tmp_path / "LOG.alog.gz"
    path.write_bytes(bytes(packed))
    if damage == "not gzip":  # nothing readable at all: an error naming the file, not an empty log
        with pytest.raises(UnreadableLog, match="not a readable gzip file: compressed data damaged") as error:
            read_alog(path)
        assert error.value.filename == str(path)
        return
    log = read_alog(path)
    assert log.damage is not None
    good = read_alog(plain, report=False).entries
    assert 100 < len(log.entries) < len(good)
    # (a CRC error is found only at the end of the stream: the damage can retype a variable)
    assert [(e.time, e.name) for e in log.entries[:50]] == [(e.time, e.name) for e in good[:50]]
    assert "compressed data" in capsys.readouterr().err


@pytest.mark.parametrize("placeholder, reason", [
    ("File=../outside.blog,Offset=0,Bytes=6", "not a file in the log's directory"),
    ("File={outside},Offset=0,Bytes=6", "not a file in the log's directory"),
    ("File=sub/LOG.blog,Offset=0,Bytes=6", "not a file in the log's directory"),
    ("File=LOG.blog,Offset=-12,Bytes=6", "has no 6 bytes at offset -12"),
    ("File=LOG.blog,Offset=0,Bytes=99999999999999999999999", "has no 99999999999999999999999 bytes"),
    ("File=LOG.blog,Offset=999999,Bytes=1", "has no 1 bytes at offset 999999"),
    ("File=LOG.blog,Offset=0,Bytes=" + "9" * 5000, "bad <MOOS_BINARY> placeholder"),
])
def test_binary_placeholders_are_not_trusted(tmp_path, capsys, placeholder, reason):
    outside = tmp_path / "outside.blog"
    outside.write_bytes(b"secret")
    logdir = tmp_path / "logs"
    logdir.mkdir()
    (logdir / "sub").mkdir()
    path = write_pinged_log(logdir, 2)
    (logdir / "sub" / "LOG.blog").write_bytes(b"secret")
    with open(path, "a") as f:
        f.write(format_entry(5.0, "EVIL", "x", "<MOOS_BINARY>" + placeholder.format(outside=outside)
                             + "</MOOS_BINARY>") + "\n")
        f.write(format_entry(6.0, "AFTER", "x", "fine") + "\n")
    log = read_alog(path)
    assert [e.name for e in log.entries] == ["NAV_X", "PING", "NAV_X", "PING", "AFTER"]
    assert len(log.malformed) == 1 and reason in log.malformed[0].reason
    assert "1 malformed line(s) skipped" in capsys.readouterr().err
