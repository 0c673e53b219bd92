"""The Ping Viewer logs iPing360Device recorded from the simulator (tests/fixtures/ping360).

``tests/fixtures/ping360/record.py`` made them: default scene (a 2 m plume 20 m north of the
vehicle, 25 m of water, the vehicle at 20 m depth heading north), sector 190 -> 210 grads in
steps of 2, 25 m range, 200 samples, with firmware 3.3.1 (auto-transmit, 2301) and 3.1.1
(transducer loop, 2300).
"""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from auvplume.ping360.log import read_log
from auvplume.ping360.messages import (AUTO_DEVICE_DATA, DEVICE_DATA, DEVICE_INFORMATION,
                                       decode_message)
from auvplume.ping360.settings import SectorScan

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "ping360"
CASES = [("3.3.1", AUTO_DEVICE_DATA), ("3.1.1", DEVICE_DATA)]


@pytest.mark.parametrize("firmware, message_id", CASES)
def test_recorded_log_structure(firmware, message_id):
    path = FIXTURES / f"sim_{firmware}_sector190-210.bin"
    assert path.stat().st_size < 16_000
    reader = read_log(path)
    records = list(reader)
    assert reader.header.device_type == 2 and reader.header.family == 1
    assert reader.header.hash == "auvplume" and reader.header.encoding == "utf-16-be"
    assert reader.bad_frames == 0 and reader.discarded_bytes == 0 and reader.chunks == 34
    # the device_information frame first, as Ping Viewer's own logs begin
    info = decode_message(records[0].frame)
    assert records[0].message_id == DEVICE_INFORMATION
    assert "{firmware_version_major}.{firmware_version_minor}.{firmware_version_patch}".format(
        **info.fields) == firmware
    # elapsed-time stamps, increasing, about 75 ms per ping in real time
    seconds = [r.seconds for r in records]
    assert seconds == sorted(seconds) and 1.5 < seconds[-1] - seconds[1] < 5.0
    pings = list(reader.pings())
    assert len(pings) == 33 and {p.message_id for p in pings} == {message_id}
    for p in pings:
        assert (p.mode, p.gain_setting, p.transmit_frequency, p.sample_period,
                p.transmit_duration, p.number_of_samples) == (1, 1, 750, 6666, 416, 200)
        assert p.range_m() == pytest.approx(24.997, abs=1e-3)
        if message_id == AUTO_DEVICE_DATA:
            assert (p.start_angle, p.stop_angle, p.num_steps, p.delay) == (190, 210, 2, 0)
    # three sweeps back and forth, in steps of 2, edges not repeated
    angles = [p.angle for p in pings]
    cycle = list(itertools.islice(SectorScan(190, 210, 2), 60))
    start = next(i for i in range(20) if cycle[i:i + 33] == angles)
    assert cycle[start:start + 33] == angles


@pytest.mark.parametrize("firmware, message_id", CASES)
def test_recorded_echoes_show_the_plume(firmware, message_id):
    pings = list(read_log(FIXTURES / f"sim_{firmware}_sector190-210.bin").pings())
    r = np.arange(200) * pings[0].range_m() / 200
    mean = {a: np.mean([p.data for p in pings if p.angle == a], axis=0) for a in range(190, 211, 2)}
    # saturated transmit ring-down at the start of every beam
    assert all(p.data[:3].min() == 255 for p in pings)
    plume_band = (r > 18) & (r < 22)
    quiet_band = (r > 2) & (r < 15)
    centre = np.mean([mean[a][plume_band].mean() for a in (198, 200, 202)])
    edges = np.mean([mean[a][plume_band].mean() for a in (190, 210)])
    water = np.mean([mean[a][quiet_band].mean() for a in mean])
    # the plume 18-22 m ahead of the bow (device angle 200), 2 m wide: it fills the centre beams
    assert centre > 1.5 * edges and centre > 3 * water
