"""``auvplume ping360 export``: the shared recordings round-trip through CSV, .npz and netCDF
(re-read with csv, numpy and netCDF4, compared with the pings brping decodes from the same
bytes), and an .alog's pings come with the nav interpolated at their times."""
from __future__ import annotations

import contextlib
import csv
import io
import math
import subprocess

import numpy as np
import pytest
from brping import PingParser

from auvplume import cli
from auvplume.moos.alog import ALogWriter
from auvplume.ping360.log import iter_pings, read_log
from auvplume.ping360.messages import AUTO_DEVICE_DATA, DEVICE_DATA, Ping, encode_ping

RECORDINGS = ["data/ping360/duke_robosub/SampleTylerData.bin",
              "data/ping360/junayed/2024-03-13_15-50-16_Gain_0.repacked.pingmsgs"]
FIELDS = ("angle", "gain_setting", "mode", "transmit_duration", "sample_period", "transmit_frequency")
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
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(["ping360", "export", *map(str, args)])
        except SystemExit as exit:          # argparse's errors
            code = exit.code
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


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
