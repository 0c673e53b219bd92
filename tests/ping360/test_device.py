"""Ping360Device against the simulator over UDP on 127.0.0.1 and over a pseudo-terminal."""
from __future__ import annotations

import itertools
import select
import socket
import threading
import time

import pytest

from auvplume.ping360 import messages as m
from auvplume.ping360.device import (CONNECTING, ERROR, READY, TRANSMITTING, Ping360Device,
                                     Timeouts, firmware_supports_auto_transmit)
from auvplume.ping360.messages import decode_ping
from auvplume.ping360.settings import SectorScan, SonarSettings, in_sector
from auvplume.ping360.sim import Ping360Simulator

AUTO_FW, LEGACY_FW = "3.3.1", "3.1.1"
FAST = Timeouts(reply=0.3, max_retries=2, backoff_initial=0.1, backoff_max=0.4, nack_pause=0.1)
SETTINGS = SonarSettings(range_m=5.0, number_of_samples=1200, start_angle=390, stop_angle=10,
                         gain=2, transmit_frequency=800)


def simulator(**kwargs) -> Ping360Simulator:
    kwargs.setdefault("speedup", 10.0)
    return Ping360Simulator(seed=3, log=None, **kwargs).start()


def collect(device: Ping360Device, count: int, timeout: float = 20.0) -> list[m.Ping]:
    start = device.counts["pings"]
    frames = device.wait_until(lambda: device.counts["pings"] >= start + count, timeout)
    assert len(frames) >= count, (device.state, device.last_error, device.counts)
    return [decode_ping(f) for f in frames]


@pytest.fixture
def udp_sim(request):
    sim = simulator(udp_port=0, firmware=request.param)
    yield sim
    sim.stop()


@pytest.mark.parametrize("udp_sim, message_id", [(AUTO_FW, m.AUTO_DEVICE_DATA),
                                                 (LEGACY_FW, m.DEVICE_DATA)], indirect=["udp_sim"])
@pytest.mark.slow
def test_sector_scan_over_udp(udp_sim, message_id):
    device = Ping360Device.udp(*udp_sim.udp_address, settings=SETTINGS, timeouts=FAST)
    assert device.state == "closed"
    device.connect()
    assert device.state == CONNECTING
    device.wait_until(lambda: device.state == READY and device.protocol_version, 5)
    assert device.state == READY
    assert device.firmware_version == tuple(int(v) for v in udp_sim.firmware.__str__().split("."))
    assert device.auto_transmit == (message_id == m.AUTO_DEVICE_DATA)
    assert device.protocol_version == ((1, 1, 0) if device.auto_transmit else (1, 0, 0))
    device.start()
    assert device.state == TRANSMITTING
    pings = collect(device, 45)
    assert {p.message_id for p in pings} == {message_id}
    # back and forth from 390 clockwise across 0 to 10, inclusive, no edge repeated
    assert [p.angle for p in pings[:45]] == list(itertools.islice(SectorScan(390, 10), 45))
    assert device.transmit_angle == pings[-1].angle
    for p in pings:
        assert (p.gain_setting, p.sample_period, p.transmit_duration, p.transmit_frequency,
                p.number_of_samples, len(p.data)) == (2, 222, 27, 800, 1200, 1200)
        if message_id == m.AUTO_DEVICE_DATA:
            assert (p.start_angle, p.stop_angle, p.num_steps) == (390, 10, 1)
    assert device.counts["timeouts"] == 0 and device.bad_checksums == 0
    device.stop()
    assert device.state == READY
    device.wait_until(lambda: False, 0.3)          # drain what was in flight
    assert device.poll(0.3) == [] and device.poll(0.2) == []
    device.close()
    assert device.state == "closed"


@pytest.mark.parametrize("udp_sim", [AUTO_FW, LEGACY_FW], indirect=True)
@pytest.mark.slow
def test_run_time_changes(udp_sim):
    device = Ping360Device.udp(*udp_sim.udp_address, settings=SETTINGS, timeouts=FAST)
    device.connect()
    device.start()
    collect(device, 5)
    new = SonarSettings(range_m=10.0, number_of_samples=1200, start_angle=100, stop_angle=130,
                        num_steps=3)
    device.configure(new)
    pings = collect(device, 40)
    late = pings[-20:]
    assert {p.sample_period for p in late} == {444}
    assert all(in_sector(p.angle, 100, 130) for p in late)
    angles = sorted({p.angle for p in late})
    assert angles[0] == 100 and angles[-1] == 130
    device.close()


@pytest.mark.parametrize("firmware", [AUTO_FW, LEGACY_FW])
def test_over_a_pty_and_the_port_disappearing(tmp_path, firmware):
    link = tmp_path / "ttyPING"
    sim = simulator(pty_link=link, firmware=firmware)
    device = Ping360Device.serial(str(link), 115200, settings=SETTINGS, timeouts=FAST)
    try:
        device.connect()
        device.start()
        pings = collect(device, 25)
        assert [p.angle for p in pings[:25]] == list(itertools.islice(SectorScan(390, 10), 25))
        sim.stop()                                   # the port goes away under the driver
        device.wait_until(lambda: device.state == ERROR, 5)
        assert device.state == ERROR and str(link) in device.last_error
        device.wait_until(lambda: False, 0.5)        # retries while the port does not exist
        assert device.state == ERROR and "could not open" in device.last_error
        sim = simulator(pty_link=link, firmware=firmware)  # a new port at the same path
        pings = collect(device, 15)
        assert device.state == TRANSMITTING and device.counts["reconnects"] >= 1
        assert all(in_sector(p.angle, 390, 10) for p in pings)
    finally:
        device.close()
        sim.stop()


@pytest.mark.parametrize("firmware", [AUTO_FW, LEGACY_FW])
@pytest.mark.slow
def test_silent_device_error_state_and_resume(firmware):
    sim = simulator(udp_port=0, firmware=firmware)
    address = sim.udp_address
    device = Ping360Device.udp(*address, settings=SETTINGS, timeouts=FAST)
    try:
        device.connect()
        device.start()
        collect(device, 10)
        sim.stop()                                   # the sonar stops answering
        device.wait_until(lambda: device.state == ERROR, 10)
        assert device.state == ERROR
        assert "from the sonar" in device.last_error and "udp 127.0.0.1" in device.last_error
        assert device.counts["timeouts"] >= FAST.max_retries
        device.wait_until(lambda: False, 0.5)
        assert device.state == ERROR
        sim = simulator(udp_port=address[1], firmware=firmware)   # it comes back
        pings = collect(device, 10)
        assert device.state == TRANSMITTING
        assert all(in_sector(p.angle, 390, 10) for p in pings)
    finally:
        device.close()
        sim.stop()


class UdpWire(threading.Thread):
    """A noisy wire between driver and simulator: ``transform`` edits device -> host frames."""

    def __init__(self, target, transform):
        super().__init__(daemon=True)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.connect(target)
        self.address = self.front.getsockname()
        self.transform = transform
        self.client = None
        self.done = threading.Event()
        self.deadline = time.monotonic() + 60      # stops by itself

    def run(self):
        while not self.done.is_set() and time.monotonic() < self.deadline:
            ready = select.select([self.front, self.back], [], [], 0.1)[0]
            if self.front in ready:
                data, self.client = self.front.recvfrom(65536)
                self.back.send(data)
            if self.back in ready:
                try:
                    data = self.back.recv(65536)
                except ConnectionRefusedError:
                    continue
                if self.client:
                    self.front.sendto(self.transform(data), self.client)
        self.front.close()
        self.back.close()

    def stop(self):
        self.done.set()
        self.join(5)


@pytest.mark.parametrize("udp_sim", [AUTO_FW, LEGACY_FW], indirect=True)
@pytest.mark.slow
def test_bad_checksums_are_counted_and_dropped(udp_sim):
    counter = itertools.count()
    corrupted = []

    def corrupt_every_fourth_ping(data: bytes) -> bytes:
        if m.frame_message_id(data) in m.PING_IDS and next(counter) % 4 == 3:
            data = bytearray(data)
            data[len(data) // 2] ^= 0xFF
            corrupted.append(bytes(data))
            return bytes(data)
        return data

    wire = UdpWire(udp_sim.udp_address, corrupt_every_fourth_ping)
    wire.start()
    # a lost legacy reply costs one reply timeout; keep it short
    device = Ping360Device.udp(*wire.address, settings=SETTINGS,
                               timeouts=Timeouts(reply=0.1, max_retries=3))
    try:
        device.connect()
        device.start()
        pings = collect(device, 30)
        assert device.bad_checksums == len(corrupted) >= 5
        assert all(len(p.data) == 1200 for p in pings)      # every frame handed out is good
        assert device.state == TRANSMITTING
    finally:
        device.close()
        wire.stop()


@pytest.mark.parametrize("udp_sim", [LEGACY_FW], indirect=True)
@pytest.mark.slow
def test_auto_transmit_nacked_by_the_firmware(udp_sim):
    # the firmware claims 3.3.1 but refuses 2602: the driver falls back to 2601 -> 2300
    def claim_new_firmware(data: bytes) -> bytes:
        if m.frame_message_id(data) == m.DEVICE_INFORMATION:
            return m.encode_device_information(device_revision=67, firmware_version_major=3,
                                               firmware_version_minor=3, firmware_version_patch=1)
        return data

    wire = UdpWire(udp_sim.udp_address, claim_new_firmware)
    wire.start()
    device = Ping360Device.udp(*wire.address, settings=SETTINGS, timeouts=FAST)
    try:
        device.connect()
        device.start()
        pings = collect(device, 10)
        assert {p.message_id for p in pings} == {m.DEVICE_DATA}
        assert "2602" in device.last_error and "falling back" in device.last_error
        assert not device.auto_transmit and device.counts["nacks"] >= 1
    finally:
        device.close()
        wire.stop()
    # forcing auto-transmit keeps asking (and reporting the refusal)
    device = Ping360Device.udp(*udp_sim.udp_address, settings=SETTINGS, timeouts=FAST,
                               auto_transmit=True)
    device.connect()
    device.start()
    device.wait_until(lambda: device.counts["nacks"] >= 2, 5)
    assert device.counts["nacks"] >= 2 and "refused message 2602" in device.last_error
    device.close()


@pytest.mark.slow
def test_backoff_between_attempts_grows_to_the_cap():
    """A device that never answers: probes at growing intervals (a fake clock, no timing)."""
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    silent.setblocking(False)
    now = [0.0]
    timeouts = Timeouts(reply=0.5, max_retries=2, backoff_initial=1.0, backoff_max=4.0)
    device = Ping360Device.udp(*silent.getsockname(), timeouts=timeouts, clock=lambda: now[0])
    probes = []
    try:
        device.connect()
        states = set()
        for step in range(400):                       # 20 fake seconds
            device.poll(0)
            states.add(device.state)
            time.sleep(0.001)
            while True:
                try:
                    frame = silent.recv(100)
                except BlockingIOError:
                    break
                if m.decode_message(frame)["requested_id"] == m.DEVICE_INFORMATION:
                    probes.append(now[0])
            now[0] = round(now[0] + 0.05, 2)
        assert device.state == ERROR and "no device information" in device.last_error
        gaps = [round(b - a, 2) for a, b in zip(probes, probes[1:])]
        # two quick retries, then 1, 2, 4, 4, ... seconds apart
        assert gaps[:5] == [0.5, 1.5, 2.0, 4.0, 4.0]
        assert states == {CONNECTING, ERROR}
    finally:
        device.close()
        silent.close()


def test_a_serial_port_that_does_not_exist(tmp_path):
    device = Ping360Device.serial(str(tmp_path / "nothing"), 115200, timeouts=FAST)
    device.connect()
    assert device.state == ERROR and "nothing" in device.last_error
    assert device.poll(0.05) == []
    device.close()


def test_firmware_rule():
    assert firmware_supports_auto_transmit(3, 3, 1)
    assert not firmware_supports_auto_transmit(3, 3, 0)
    assert not firmware_supports_auto_transmit(3, 1, 1)
    assert firmware_supports_auto_transmit(4, 0, 0)


@pytest.mark.slow
def test_first_ping_allows_for_the_head_travelling_half_a_turn():
    # real-time simulator: the head starts at 0 and needs ~1.1 s to reach 190
    with Ping360Simulator(udp_port=0, firmware=LEGACY_FW, speedup=1.0, seed=1, log=None) as sim:
        settings = SonarSettings(range_m=2.0, number_of_samples=200, start_angle=190, stop_angle=194,
                                 num_steps=2)
        device = Ping360Device.udp(*sim.udp_address, settings=settings,
                                   timeouts=Timeouts(reply=0.3))
        device.connect()
        device.start()
        pings = collect(device, 3)
        assert [p.angle for p in pings[:3]] == [190, 192, 194]
        assert device.counts["timeouts"] == 0
        device.close()
