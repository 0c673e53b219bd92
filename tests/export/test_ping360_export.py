"""``auvplume ping360 export``: the shared recordings round-trip through CSV, .npz and netCDF
(re-read with csv, numpy and netCDF4, compared with the pings brping decodes from the same
bytes), and an .alog's pings come with the nav interpolated at their times: streamed, the nav
is what interpolating over the whole log gives (a real pLogger log with real pings in it), and
the window a ping waits in is bounded."""
from __future__ import annotations

import contextlib
import csv
import gzip
import math
import subprocess

import numpy as np
import pytest
from brping import PingParser

from auvplume.testing import run_cli
from auvplume.moos.alog import ALogWriter, read_alog
from auvplume.ping360.export import NavAtPings
from auvplume.ping360.log import iter_pings, read_log
from auvplume.ping360.messages import AUTO_DEVICE_DATA, DEVICE_DATA, PING_IDS, Ping, decode_ping, encode_ping

RECORDINGS = ["data/ping360/duke_robosub/SampleTylerData.bin",
              "data/ping360/junayed/2024-03-13_15-50-16_Gain_0.repacked.pingmsgs"]
FIELDS = ("angle", "gain_setting", "mode", "transmit_duration", "sample_period", "transmit_frequency")
NAV_LOG = "data/moos-examples/alog/moosivp-ivpcheck-2011-warped/test.alog"     # 100 s, nav at 10 Hz
NAV = {"nav_x": "NAV_X", "nav_y": "NAV_Y", "nav_heading": "NAV_HEADING", "nav_depth": "NAV_DEPTH",
       "nav_lat": "NAV_LAT", "nav_long": "NAV_LONG"}
COLUMNS = ("angle_grads", "gain_setting", "mode", "transmit_duration_us", "sample_period_ticks",
           "transmit_frequency_khz")


def brping_pings(path):
    """Every ping with data in the recording, decoded by brping from the log's raw bytes."""
    parser, pings = PingParser(), []
    for _, chunk in read_log(path).raw_records():
        for byte in chunk:
            if parser.parse_byte(byte) == PingParser.NEW_MESSAGE and \
                    parser.rx_msg.message_id in (DEVICE_DATA, AUTO_DEVICE_DATA) and parser.rx_msg.data_length:
                msg = parser.rx_msg
                pings.append({**{f: getattr(msg, f) for f in FIELDS}, "data": bytes(msg.data)})
    return pings


def _same(ping: dict, original: Ping) -> bool:
    return [getattr(original, f) for f in FIELDS] == [ping[f] for f in FIELDS] and \
        original.data.tobytes() == ping["data"]


def export(*args) -> subprocess.CompletedProcess:
    """``auvplume ping360 export ARGS`` in this process: (returncode, stdout, stderr)."""
    return run_cli("ping360", "export", *args)


@pytest.mark.parametrize("recording", RECORDINGS)
def test_shared_recordings_round_trip_in_every_format(recording, shared_file, tmp_path):
    path = shared_file(recording)
    originals = list(iter_pings(path))
    # brping agrees on every ping it finds; its parser loses the frame after each of the Duke
    # log's 3 truncated records, which the resynchronising reader keeps
    independent = brping_pings(path)
    assert len(originals) - 3 <= len(independent) <= len(originals)
    remaining = iter(originals)
    assert all(any(_same(ping, o) for o in remaining) for ping in independent)
    expected = [{**{f: getattr(o, f) for f in FIELDS}, "data": o.data.tobytes()} for o in originals]
    done = export(path, "--csv", tmp_path / "p.csv", "--npz", tmp_path / "p.npz",
                  "--netcdf", tmp_path / "p.nc", "--no-progress")
    assert done.returncode == 0, done.stderr
    assert f"{len(expected)} pings" in done.stdout

    with open(tmp_path / "p.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == len(expected)
    for row, ping in zip(rows, expected):
        assert [int(row[c]) for c in COLUMNS] == [ping[f] for f in FIELDS]
        n = int(row["number_of_samples"])
        assert bytes(int(row[f"s{i}"]) for i in range(n)) == ping["data"]
        # the range from its definition: two-way travel at 1500 m/s over N samples of 25 ns ticks
        assert float(row["range_m"]) == pytest.approx(1500 * ping["sample_period"] * 25e-9 * n / 2)

    with np.load(tmp_path / "p.npz") as npz:
        assert npz["samples"].shape[0] == len(expected)
        for i, ping in enumerate(expected):
            assert [int(npz[c][i]) for c in COLUMNS] == [ping[f] for f in FIELDS]
            assert npz["samples"][i, :int(npz["number_of_samples"][i])].tobytes() == ping["data"]
        assert "time_s\ts\t" in str(npz["schema"][0])

    netCDF4 = pytest.importorskip("netCDF4")
    with netCDF4.Dataset(tmp_path / "p.nc") as nc:
        assert nc.sonar_convention_name == "SONAR-netCDF4"
        beam = nc["Sonar/Beam_group1"]
        assert beam.dimensions["ping_time"].size == len(expected)
        angles = beam["angle_grads"][:]
        counts = beam["number_of_samples"][:]
        samples = beam["backscatter_r"][:]
        for i, ping in enumerate(expected):
            assert int(angles[i]) == ping["angle"]
            assert np.asarray(samples[i, :counts[i]], np.uint8).tobytes() == ping["data"]
            assert float(beam["sample_interval"][i]) == pytest.approx(ping["sample_period"] * 25e-9)


def test_a_mission_log_gives_each_ping_the_nav_at_its_time(tmp_path):
    """A vehicle at x = 2 t, y = 100 - t, turning through north (350 -> 10 degrees) with fixes
    every second, pinging every 0.25 s: the nav at each ping is the straight line's."""
    alog = tmp_path / "dive.alog"
    pings = []
    with ALogWriter(alog, logstart=1_700_000_000.0) as log:
        for second in range(11):
            t = float(second)
            log.write_relative(t, "NAV_X", "uSimAUV", 2.0 * t)
            log.write_relative(t, "NAV_Y", "uSimAUV", 100.0 - t)
            log.write_relative(t, "NAV_HEADING", "uSimAUV", (350.0 + 2.0 * t) % 360.0)
        log.write_relative(0.1, "SONAR_SPEED_OF_SOUND", "iPing360Device", 1480.0)
        for k in range(1, 39):
            t = 0.25 * k + 0.05
            n = 150 if k % 7 == 0 else 300                     # a few shorter beams: padded rows
            data = (np.arange(n, dtype=np.uint16).astype(np.uint8) ^ k) | 1
            ping = Ping(AUTO_DEVICE_DATA, 1, 2, (k * 3) % 400, 30, 400, 750, n, data,
                        start_angle=0, stop_angle=399, num_steps=3, delay=0)
            pings.append((t, ping))
            log.write_relative(t, "SONAR_PING_DATA", "iPing360Device", encode_ping(ping))
        log.write_relative(5.0, "SONAR_PING_DATA", "iPing360Device", b"BR not a ping")
    done = export(alog, "--csv", tmp_path / "d.csv", "--netcdf", tmp_path / "d.nc", "--no-progress")
    assert done.returncode == 0, done.stderr
    assert "skipped SONAR_PING_DATA" in done.stderr          # the bad one is named, the rest exported
    with open(tmp_path / "d.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == len(pings)
    for row, (t, ping) in zip(rows, pings):
        assert float(row["time_s"]) == pytest.approx(t)
        assert float(row["nav_x"]) == pytest.approx(2.0 * t)
        assert float(row["nav_y"]) == pytest.approx(100.0 - t)
        heading = float(row["nav_heading"])
        assert math.cos(math.radians(heading - (350.0 + 2.0 * t))) == pytest.approx(1.0)
        assert 0.0 <= heading < 360.0
        assert row["nav_lat"] == ""                            # not in this log: NaN, written empty
        assert float(row["speed_of_sound"]) == 1480.0
        assert (int(row["num_steps"]), int(row["gain_setting"]), int(row["angle_grads"])) == (3, 2, ping.angle)
        assert int(row["number_of_samples"]) == len(ping.data)
        samples = bytes(int(row[f"s{i}"]) for i in range(300))
        assert samples[:len(ping.data)] == ping.data.tobytes() and not any(samples[len(ping.data):])
    netCDF4 = pytest.importorskip("netCDF4")
    with netCDF4.Dataset(tmp_path / "d.nc") as nc:
        times = nc["Sonar/Beam_group1/ping_time"][:]
        assert times[0] == pytest.approx(1_700_000_000.0 + pings[0][0])
        assert "since 1970" in nc["Sonar/Beam_group1/ping_time"].units
        assert list(np.asarray(nc["Platform/nav_x"][:])) == pytest.approx([2.0 * t for t, _ in pings])


def test_a_log_without_pings_is_an_error_that_says_so(tmp_path):
    empty = tmp_path / "none.bin"
    empty.write_bytes(b"no frames at all")
    done = export(empty, "--csv", tmp_path / "x.csv")
    assert done.returncode == 1 and "no ping to export" in done.stderr
    assert not (tmp_path / "x.csv").exists()
    assert "nav_heading" in export("--schema").stdout


def test_a_real_log_with_real_pings_streams_to_the_nav_of_the_whole_log(shared_file, tmp_path):
    """The Duke recording's frames spread in time order over a real pLogger log's 100 s (its
    20,000 entries, nav at 10 Hz, lines up to 0.2 s out of order as pLogger wrote them): every
    ping comes back as recorded, and its nav is np.interp over the whole log's sorted fixes (the
    heading unwrapped), as the export gave when it held the log."""
    nav_log = read_alog(shared_file(NAV_LOG))
    frames = [record.frame for record in read_log(shared_file(RECORDINGS[0])) if record.message_id in PING_IDS]
    pings = []
    for frame in frames:
        with contextlib.suppress(ValueError):        # the replies without echo data
            pings.append((frame, decode_ping(frame)))
    start, span = nav_log.entries[0].time, nav_log.entries[-1].time - nav_log.entries[0].time
    times = [start + span * (i + 0.5) / len(pings) for i in range(len(pings))]
    alog = tmp_path / "dive.alog"
    with ALogWriter(alog, logstart=nav_log.logstart) as log:
        entries, waiting = iter(nav_log.entries), list(zip(times, pings))
        for entry in entries:
            while waiting and waiting[0][0] < entry.time:
                t, (frame, _) = waiting.pop(0)
                log.write_relative(t, "SONAR_PING_DATA", "iPing360Device", frame)
            log.write_entry(entry)
    assert not waiting
    done = export(alog, "--npz", tmp_path / "d.npz", "--no-progress")
    assert done.returncode == 0 and f"{len(pings)} pings" in done.stdout, done.stderr
    fixes = {column: np.array([(e.time, e.value) for e in read_alog(alog).sorted_entries() if e.name == name])
             for column, name in NAV.items()}
    with np.load(tmp_path / "d.npz") as npz:
        assert list(npz["time_s"]) == pytest.approx(times, abs=1e-5)
        for i, (_, ping) in enumerate(pings):
            assert [int(npz[c][i]) for c in COLUMNS] == [getattr(ping, f) for f in FIELDS]
            assert npz["samples"][i, :ping.number_of_samples].tobytes() == ping.data.tobytes()
        for column, series in fixes.items():
            values = series[:, 1] if column != "nav_heading" else np.unwrap(series[:, 1], period=360)
            whole = np.interp(npz["time_s"], series[:, 0], values, left=np.nan, right=np.nan)
            if column == "nav_heading":
                assert np.allclose(np.cos(np.radians(npz[column] - whole)), 1.0)
            else:
                assert np.allclose(npz[column], whole, rtol=1e-12, atol=1e-9, equal_nan=True), column
            assert np.isfinite(npz[column]).sum() >= len(pings) - 2, column
        packed = tmp_path / "dive.alog.gz"                 # CompressAlogs: the same, streamed
        packed.write_bytes(gzip.compress(alog.read_bytes()))
        assert export(packed, "--npz", tmp_path / "z.npz", "--no-progress").returncode == 0
        with np.load(tmp_path / "z.npz") as again:
            assert all(np.array_equal(again[name], npz[name], equal_nan=npz[name].dtype.kind == "f")
                       for name in npz.files)


def test_a_ping_waits_for_the_next_fix_in_a_bounded_window():
    """A vehicle at x = t with fixes every second, pinging every 0.1 s, whose depth gauge falls
    silent at 5 s: a ping comes out once the fix after it is in, or once 20 pings wait behind it
    (then the silent depth is NaN, as after the last fix); nothing waits longer."""
    nav = NavAtPings(["nav_x", "nav_depth"], lookahead=20)
    out, waited = [], 0
    for tenth in range(200):
        t = tenth / 10
        if tenth % 10 == 0:
            out += nav.fix("nav_x", t, t)
            if t <= 5:
                out += nav.fix("nav_depth", t, 30.0 + t)
        out += nav.ping(t + 0.05, t + 0.05)
        waited = max(waited, len(nav.waiting))
        assert all(len(times) <= 20 for times, _ in nav.fixes.values())
    out += nav.close()
    assert waited == 20
    assert [t for t, _ in out] == pytest.approx([tenth / 10 + 0.05 for tenth in range(200)])
    for t, values in out:
        assert values["nav_x"] == pytest.approx(t) if t <= 19 else math.isnan(values["nav_x"])
        assert values["nav_depth"] == pytest.approx(30.0 + t) if t <= 5 else math.isnan(values["nav_depth"])
