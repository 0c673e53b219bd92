"""The Ping360 emulator over real UDP sockets and a real pty, decoded with the real decoders
(auvplume.ping360.messages and brping)."""
from __future__ import annotations

import itertools
import json
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import serial
from brping import PingMessage, definitions

from auvplume.ping360 import messages as m
from auvplume.ping360.scene import Plume, Pose, Scene, Track
from auvplume.ping360.settings import SectorScan
from auvplume.ping360.sim import Firmware, Ping360Simulator, Timing, main

pytestmark = pytest.mark.timeout(60)

C = 1500.0
SP30 = round(2 * 30.0 / (1200 * C * 25e-9))
FAST = 50.0  # speed-up for the protocol tests


def transducer(angle: int, transmit: bool = True, **kw) -> bytes:
    settings = dict(gain_setting=1, angle=angle, transmit_duration=80, sample_period=SP30,
                    transmit_frequency=750, number_of_samples=1200, transmit=transmit)
    settings.update(kw)
    return m.encode_transducer(**settings)


def auto_transmit(start: int, stop: int, num_steps: int, **kw) -> bytes:
    settings = dict(gain_setting=1, transmit_duration=80, sample_period=SP30,
                    transmit_frequency=750, number_of_samples=1200, start_angle=start,
                    stop_angle=stop, num_steps=num_steps, delay=0)
    settings.update(kw)
    return m.encode_auto_transmit(**settings)


class UdpClient:
    """A host on a real UDP socket, cutting replies with the project's FrameParser."""

    def __init__(self, address):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(0.2)
        self.address = address
        self.parser = m.FrameParser()
        self.frames: list[bytes] = []

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.address)

    def _pull(self) -> None:
        try:
            data, _ = self.sock.recvfrom(65536)
        except socket.timeout:
            return
        self.frames += self.parser.feed(data)

    def wait_for(self, message_id: int, timeout: float = 5.0) -> bytes:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for i, frame in enumerate(self.frames):
                if m.frame_message_id(frame) == message_id:
                    del self.frames[: i + 1]
                    return frame
            self._pull()
        raise AssertionError(f"no message {message_id} within {timeout} s")

    def collect(self, message_id: int, count: int, timeout: float = 20.0) -> list[bytes]:
        return [self.wait_for(message_id, timeout) for _ in range(count)]

    def request(self, data: bytes, reply_id: int, timeout: float = 5.0) -> bytes:
        self.send(data)
        return self.wait_for(reply_id, timeout)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def udp_sim():
    """Factory: a started simulator on a free UDP port plus a client; both closed afterwards."""
    made = []

    def make(**kw):
        kw.setdefault("speedup", FAST)
        kw.setdefault("seed", 1)
        sim = Ping360Simulator(udp_port=0, **kw).start()
        client = UdpClient(sim.udp_address)
        made.append((sim, client))
        return sim, client

    yield make
    for sim, client in made:
        client.close()
        sim.stop()


def brping_decode(frame: bytes) -> PingMessage:
    msg = PingMessage(msg_data=bytearray(frame))
    assert msg.verify_checksum()
    return msg


# -- pure parts -------------------------------------------------------------------------------


def test_timing_model():
    t = Timing()
    assert t.motor_s(399, 0) == pytest.approx(0.006)   # the short way round
    assert t.motor_s(0, 200) == pytest.approx(1.2)
    # 10 m at 1200 samples: sample_period 444 listens 13.3 ms, plus 30 ms processing
    assert t.ping_s(444, 1200) == pytest.approx(0.0433, abs=1e-4)


def test_firmware_versions():
    assert Firmware.parse("3.3.1").auto_transmit
    assert not Firmware.parse("3.3.0").auto_transmit
    assert not Firmware.parse("3.1.1").auto_transmit
    assert Firmware.parse("3.1.1").protocol_version == (1, 0, 0)
    with pytest.raises(ValueError, match="MAJOR.MINOR.PATCH"):
        Firmware.parse("three")


# -- the protocol over UDP ----------------------------------------------------------------------


@pytest.mark.slow
def test_general_requests_are_answered(udp_sim):
    sim, client = udp_sim(firmware="3.3.5")
    info = client.request(m.encode_general_request(m.DEVICE_INFORMATION), m.DEVICE_INFORMATION)
    decoded = m.decode_message(info)
    assert (decoded["device_type"], decoded["firmware_version_major"],
            decoded["firmware_version_minor"], decoded["firmware_version_patch"]) == (2, 3, 3, 5)
    assert decoded.src_device_id == m.PING360_DEVICE_ID
    assert brping_decode(info).firmware_version_patch == 5
    version = m.decode_message(
        client.request(m.encode_general_request(m.PROTOCOL_VERSION), m.PROTOCOL_VERSION))
    assert (version["version_major"], version["version_minor"]) == (1, 1)
    data = m.decode_message(
        client.request(m.encode_general_request(m.DEVICE_DATA), m.DEVICE_DATA))
    assert data["data"] == b""
    nack = m.decode_message(client.request(m.encode_general_request(1234), m.NACK))
    assert nack["nacked_id"] == m.GENERAL_REQUEST and "1234" in nack["nack_message"].decode()


@pytest.mark.slow
def test_transducer_pings_at_the_requested_angle(udp_sim):
    sim, client = udp_sim()
    for angle in (200, 17, 399):
        frame = client.request(transducer(angle, mode=0, gain_setting=2), m.DEVICE_DATA)
        ping = m.decode_ping(frame)
        assert (ping.message_id, ping.angle, ping.mode, ping.gain_setting) == (2300, angle, 0, 2)
        assert (ping.sample_period, ping.transmit_duration, ping.transmit_frequency) == (SP30, 80, 750)
        assert ping.data.shape == (1200,) and ping.data[0] == 255      # ring-down
        assert ping.range_m() == pytest.approx(30.0, abs=0.05)
        legacy = brping_decode(frame)
        assert legacy.angle == angle and bytes(legacy.data) == ping.data.tobytes()
    # transmit = 0 only moves the head: an empty data field
    moved = m.decode_message(client.request(transducer(50, transmit=False), m.DEVICE_DATA))
    assert moved["angle"] == 50 and moved["data"] == b""
    assert sim.stats()["pings"] == 3


@pytest.mark.slow
def test_number_of_samples_and_range_follow_the_request(udp_sim):
    sim, client = udp_sim()
    ping = m.decode_ping(client.request(transducer(200, number_of_samples=600, sample_period=444),
                                        m.DEVICE_DATA))
    assert ping.number_of_samples == 600 and len(ping.data) == 600
    assert ping.range_m() == pytest.approx(600 * 444 * 25e-9 * 1500 / 2)


def scan(start: int, stop: int, num_steps: int, count: int) -> list[int]:
    return list(itertools.islice(SectorScan(start, stop, num_steps), count))


@pytest.mark.parametrize("num_steps", [1, 3])
@pytest.mark.slow
def test_auto_transmit_sweeps_back_and_forth_across_zero(udp_sim, num_steps):
    sim, client = udp_sim(speedup=200.0)
    client.send(auto_transmit(350, 50, num_steps))
    # one clockwise pass 350 -> 399 -> 0 -> 50 (stop always included), then back, then again
    forward = [(350 + k) % 400 for k in range(0, 101, num_steps)]
    if forward[-1] != 50:
        forward.append(50)
    expected = forward + forward[-2::-1] + forward[1:]    # edges not repeated: ...49, 50, 49...
    expected = expected[:2 * len(forward) + 1]
    frames = client.collect(m.AUTO_DEVICE_DATA, len(expected))
    pings = [m.decode_ping(f) for f in frames]
    assert all(p.message_id == 2301 and (p.start_angle, p.stop_angle, p.num_steps) ==
               (350, 50, num_steps) and len(p.data) == 1200 for p in pings)
    angles = [p.angle for p in pings]
    assert angles == expected
    assert angles == scan(350, 50, num_steps, len(angles))   # the driver's SectorScan agrees
    assert {350, 50} <= set(angles) and (num_steps > 1 or {399, 0} <= set(angles))
    assert all(brping_decode(f).angle == a for f, a in zip(frames, angles))
    # the detector's end-of-sweep tracker sees one sweep per pass, ending at (within a step of)
    # each edge
    from auvplume.detection.sweep import SweepTracker

    tracker = SweepTracker(350, 50, num_steps)
    ends = [a for a in angles if tracker.update(a)]
    assert len(ends) == 2
    assert 0 <= 50 - ends[0] < num_steps and ends[1] == 350
    # motor_off ends the stream: after the ack nothing more comes
    ack = m.decode_message(client.request(m.encode_motor_off(), m.ACK))
    assert ack["acked_id"] == m.MOTOR_OFF
    time.sleep(0.3)
    client._pull()
    client._pull()
    assert not [f for f in client.frames if m.frame_message_id(f) == m.AUTO_DEVICE_DATA]


@pytest.mark.slow
def test_transducer_interrupts_auto_transmit(udp_sim):
    sim, client = udp_sim(speedup=200.0)
    client.send(auto_transmit(0, 399, 1))
    client.collect(m.AUTO_DEVICE_DATA, 3)
    ping = m.decode_ping(client.request(transducer(123), m.DEVICE_DATA))
    assert ping.angle == 123
    time.sleep(0.2)
    client._pull()
    client._pull()
    assert not [f for f in client.frames if m.frame_message_id(f) == m.AUTO_DEVICE_DATA]


@pytest.mark.slow
def test_requests_during_auto_transmit_are_answered_and_the_scan_goes_on(udp_sim):
    sim, client = udp_sim(speedup=200.0)
    client.send(auto_transmit(100, 300, 1))
    client.collect(m.AUTO_DEVICE_DATA, 2)
    for _ in range(20):
        client.send(m.encode_general_request(m.DEVICE_INFORMATION))
    infos = client.collect(m.DEVICE_INFORMATION, 20)
    assert len(infos) == 20
    angles = [m.decode_ping(f).angle for f in client.collect(m.AUTO_DEVICE_DATA, 10)]
    assert all(b - a == 1 for a, b in zip(angles, angles[1:]))


@pytest.mark.slow
def test_reset_stops_the_scan_without_reply(udp_sim):
    sim, client = udp_sim(speedup=200.0)
    client.send(auto_transmit(100, 300, 1))
    client.collect(m.AUTO_DEVICE_DATA, 2)
    client.send(m.encode_message(m.RESET, bootloader=0))
    # the next reply is to a later request: nothing was sent for the reset itself
    data = m.decode_message(client.request(m.encode_general_request(m.DEVICE_DATA), m.DEVICE_DATA))
    assert data["sample_period"] == 88          # back to the power-on settings
    time.sleep(0.2)
    client._pull()
    client._pull()
    assert not [f for f in client.frames
                if m.frame_message_id(f) in (m.AUTO_DEVICE_DATA, m.ACK, m.NACK)]


@pytest.mark.slow
def test_legacy_firmware_nacks_auto_transmit_and_motor_off(udp_sim):
    sim, client = udp_sim(firmware="3.1.1")
    version = m.decode_message(
        client.request(m.encode_general_request(m.PROTOCOL_VERSION), m.PROTOCOL_VERSION))
    assert (version["version_major"], version["version_minor"]) == (1, 0)
    for request, request_id in ((auto_transmit(350, 50, 1), m.AUTO_TRANSMIT),
                                (m.encode_motor_off(), m.MOTOR_OFF)):
        nack = m.decode_message(client.request(request, m.NACK))
        assert nack["nacked_id"] == request_id
        assert "3.1.1" in nack["nack_message"].decode()
    assert m.decode_ping(client.request(transducer(210), m.DEVICE_DATA)).angle == 210


@pytest.mark.slow
def test_unknown_and_out_of_range_requests_get_nack(udp_sim):
    sim, client = udp_sim()
    unknown = m.build_frame(1234, b"\x01\x02")
    assert m.decode_message(client.request(unknown, m.NACK))["nacked_id"] == 1234
    # a known id the device does not take (a ping sent *to* it)
    assert m.decode_message(client.request(m.encode_ack(5), m.NACK))["nacked_id"] == m.ACK
    for bad in (transducer(400), transducer(10, number_of_samples=0),
                transducer(10, sample_period=79), transducer(10, gain_setting=3)):
        nack = m.decode_message(client.request(bad, m.NACK))
        assert nack["nacked_id"] == m.TRANSDUCER and "outside" in nack["nack_message"].decode()
    nack = m.decode_message(client.request(auto_transmit(0, 10, 11), m.NACK))
    assert nack["nacked_id"] == m.AUTO_TRANSMIT and "num_steps" in nack["nack_message"].decode()
    assert sim.stats()["nacks"] == 7


@pytest.mark.slow
def test_garbage_is_skipped_and_the_device_keeps_answering(udp_sim):
    sim, client = udp_sim()
    good = m.encode_general_request(m.DEVICE_INFORMATION)
    corrupt = bytearray(good)
    corrupt[-1] ^= 0xFF
    rng = np.random.default_rng(0)
    client.send(rng.integers(0, 256, 500, dtype=np.uint8).tobytes())
    client.send(bytes(corrupt))
    client.send(b"BR\xff\xff")                     # a header claiming 65535 bytes
    client.send(m.build_frame(m.TRANSDUCER, bytes(13)))   # one byte short, valid checksum
    client.send(b"U" + good[:5])                   # autobaud byte and half a frame ...
    client.send(good[5:])                          # ... completed by the next datagram
    assert m.decode_message(client.wait_for(m.DEVICE_INFORMATION))["device_type"] == 2
    stats = sim.stats()
    assert stats["bad_checksums"] >= 1 and stats["discarded_bytes"] >= 500 + 23
    assert stats["pings"] == 0 and stats["requests"] == 1


@pytest.mark.slow
def test_brping_driver_talks_to_the_udp_device(udp_sim):
    from brping import Ping360

    sim, _ = udp_sim(speedup=20.0)
    device = Ping360()
    device.connect_udp("127.0.0.1", sim.udp_address[1])
    try:
        assert device.initialize()
        assert device.get_device_information()["device_type"] == 2
        assert device.set_sample_period(SP30)            # transmit=0 round trip
        reply = device.transmitAngle(200)
        assert reply is not None and reply.angle == 200 and len(reply.data) == 1200
        device.control_auto_transmit(1, 1, 80, SP30, 750, 1200, 390, 10, 2, 0)
        angles = [device.wait_message([definitions.PING360_AUTO_DEVICE_DATA], 2.0).angle
                  for _ in range(8)]
        assert angles == [390, 392, 394, 396, 398, 0, 2, 4]
        device.control_motor_off()
    finally:
        device.iodev.close()


@pytest.mark.slow
def test_same_seed_same_pings(udp_sim):
    replies = []
    for _ in range(2):
        sim, client = udp_sim(seed=42)
        replies.append([client.request(transducer(a), m.DEVICE_DATA) for a in (195, 200, 205)])
    assert replies[0] == replies[1]


# -- the plume contract: known position -> device angle and range --------------------------------


@pytest.mark.parametrize("heading,plume_xy,angle", [
    (0.0, (0.0, 20.0), 200),     # dead ahead (the sonar is 3 m forward of NAV_X/NAV_Y)
    (90.0, (3.0, -17.0), 300),   # east-bound, plume to starboard (south)
    (180.0, (17.0, -3.0), 100),  # south-bound, plume to port (east)
])
@pytest.mark.slow
def test_plume_shows_at_its_device_angle_and_range(udp_sim, heading, plume_xy, angle):
    scene = Scene(plumes=[Plume(*plume_xy, radius=1.5, density=0.8)], seed=3,
                  noise_line_probability=0.0)
    sim, client = udp_sim(scene=scene, pose_source=Track(pose=Pose(0.0, 0.0, heading, 20.0)))
    threshold = 0.3 * 255
    r = np.arange(1200) * 30.0 / 1200
    band = (r > 15.8) & (r < 18.2)
    on = m.decode_ping(client.request(transducer(angle), m.DEVICE_DATA))
    assert (on.data[band] > threshold).mean() > 0.7
    assert (on.data[(r > 4) & (r < 13)] > threshold).mean() < 0.05
    for off in (angle - 30, angle + 30):
        beam = m.decode_ping(client.request(transducer(off % 400), m.DEVICE_DATA))
        assert (beam.data[band] > threshold).mean() < 0.1


@pytest.mark.slow
def test_detector_places_the_simulated_plume(udp_sim):
    """End to end: auto-transmit frames off the wire into auvplume.detection."""
    from auvplume.detection import Detector, DetectorConfig, NavState

    heading, plume = 90.0, (3.0, -17.0)             # east-bound, plume to starboard
    scene = Scene(plumes=[Plume(*plume, radius=2.0, density=0.8)], seed=8)
    sim, client = udp_sim(scene=scene, speedup=200.0,
                          pose_source=Track(pose=Pose(0.0, 0.0, heading, 20.0)))
    detector = Detector(DetectorConfig())
    detector.set_sector(250, 350)
    client.send(auto_transmit(250, 350, 2))
    nav = NavState(0.0, 0.0, heading)
    results = []
    deadline = time.monotonic() + 20
    while not results and time.monotonic() < deadline:
        ping = m.decode_ping(client.wait_for(m.AUTO_DEVICE_DATA))
        result = detector.feed(ping, nav)
        if result is not None:
            results.append(result)
    client.send(m.encode_motor_off())
    (found,) = results[0].clusters
    assert (found.x_m, found.y_m) == pytest.approx(plume, abs=0.3)
    assert abs(found.device_angle - 300) <= 2


@pytest.mark.slow
def test_scripted_track_moves_the_plume_through_the_beam(udp_sim):
    # driving north at 1 m/s (simulated) towards a plume 40 m ahead: its range shrinks
    scene = Scene(plumes=[Plume(0.0, 43.0, radius=1.0, density=0.9)], seed=3, speckle=0.0,
                  noise_line_probability=0.0, seabed_strength=0.0)
    track = Track(pose=Pose(depth=20.0), waypoints=((0.0, 0.0), (0.0, 100.0)), speed=1.0, loop=False)
    sim, client = udp_sim(scene=scene, pose_source=track, speedup=20.0)
    sp50 = round(2 * 50.0 / (1200 * C * 25e-9))
    r = np.arange(1200) * (1200 * sp50 * 25e-9 * C / 2) / 1200
    seen = []
    for _ in range(3):
        ping = m.decode_ping(client.request(transducer(200, sample_period=sp50), m.DEVICE_DATA))
        t = sim.sim_time()
        bright = r[(ping.data > 150) & (r > 5)]
        seen.append((t, bright.mean()))
        time.sleep(0.3)
    for t, centre in seen:
        assert centre == pytest.approx(40.0 - t, abs=1.5)
    assert seen[0][1] > seen[-1][1]


# -- the pseudo-terminal -------------------------------------------------------------------------


class SerialClient:
    def __init__(self, path):
        self.port = serial.Serial(str(path), 115200, timeout=0.1)
        self.parser = m.FrameParser()
        self.frames: list[bytes] = []

    def wait_for(self, message_id: int, timeout: float = 5.0) -> bytes:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for i, frame in enumerate(self.frames):
                if m.frame_message_id(frame) == message_id:
                    del self.frames[: i + 1]
                    return frame
            self.frames += self.parser.feed(self.port.read(4096))
        raise AssertionError(f"no message {message_id} within {timeout} s")

    def request(self, data: bytes, reply_id: int) -> bytes:
        self.port.write(data)
        return self.wait_for(reply_id)


def test_pty_link_works_with_pyserial(tmp_path):
    link = tmp_path / "ttyPing360"
    with Ping360Simulator(pty_link=link, speedup=FAST, seed=2) as sim:
        assert link.is_symlink() and os.readlink(link) == sim.pty_path
        client = SerialClient(link)
        try:
            client.port.write(b"U")                       # autobaud byte, ignored
            info = m.decode_message(client.request(
                m.encode_general_request(m.DEVICE_INFORMATION), m.DEVICE_INFORMATION))
            assert info["device_type"] == 2
            ping = m.decode_ping(client.request(transducer(250), m.DEVICE_DATA))
            assert ping.angle == 250 and len(ping.data) == 1200
            client.port.write(auto_transmit(150, 250, 5))
            angles = [m.decode_ping(client.wait_for(m.AUTO_DEVICE_DATA)).angle for _ in range(25)]
            assert angles == scan(150, 250, 5, 25)
            assert m.decode_message(client.request(m.encode_motor_off(), m.ACK))["acked_id"] == 2903
            client.port.write(b"\x00garbage BR\x01")
            assert m.decode_message(client.request(
                m.encode_general_request(m.PROTOCOL_VERSION), m.PROTOCOL_VERSION))
        finally:
            client.port.close()
    assert not link.exists()


def test_pty_with_brping_serial_driver(tmp_path):
    from brping import Ping360

    link = tmp_path / "ttyUSB0"
    with Ping360Simulator(pty_link=link, speedup=20.0, seed=2):
        device = Ping360()
        device.connect_serial(str(link), 115200)
        try:
            assert device.initialize()
            reply = device.transmitAngle(100)
            assert reply is not None and reply.angle == 100 and len(reply.data) == 1200
        finally:
            device.iodev.close()


def test_pty_nobody_reading_does_not_block_stop(tmp_path):
    sim = Ping360Simulator(pty=True, speedup=500.0, seed=2).start()
    port = serial.Serial(sim.pty_path, 115200, timeout=0.1)
    port.write(auto_transmit(0, 399, 1, sample_period=80, number_of_samples=1200))
    port.close()                                          # nobody reads the stream any more
    time.sleep(1.0)
    sim.stop()
    assert sim.pty_path is not None


def test_pty_link_refuses_to_replace_a_file(tmp_path):
    path = tmp_path / "precious"
    path.write_text("keep me")
    with pytest.raises(FileExistsError):
        Ping360Simulator(pty_link=path).start()
    assert path.read_text() == "keep me"


# -- command line ------------------------------------------------------------------------------


@pytest.mark.slow
def test_cli_serves_udp_and_exits_by_itself(tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"plumes": [{"x": 0, "y": 20, "radius": 2}],
                                 "track": {"pose": [0, 0, 0, 20]}}))
    proc = subprocess.Popen(
        [sys.executable, "-m", "auvplume.ping360.sim", "--udp", "0", "--scene", str(scene),
         "--seed", "4", "--speedup", "20", "--duration", "20", "--firmware", "3.1.1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert "firmware 3.1.1" in line and "udp 127.0.0.1:" in line
        port = int(line.rsplit(":", 1)[1])
        client = UdpClient(("127.0.0.1", port))
        ping = m.decode_ping(client.request(transducer(200), m.DEVICE_DATA))
        assert ping.angle == 200
        client.request(auto_transmit(0, 10, 1), m.NACK)   # legacy firmware
        client.close()
        proc.send_signal(15)
        _, err = proc.communicate(timeout=10)
        assert proc.returncode == 0
        assert "pings 1" in err and "nacks 1" in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.slow
def test_cli_duration_ends_the_process():
    proc = subprocess.run([sys.executable, "-m", "auvplume.ping360.sim", "--pty", "--duration",
                           "0.5"], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0 and "serial /dev/" in proc.stdout


def test_cli_errors(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"plumes": [{"x": 0, "y": 1, "density": 7}]}))
    assert main(["--udp", "0", "--scene", str(bad)]) == 2
    assert "density" in capsys.readouterr().err
    assert main(["--scene", str(bad.with_name("none.json")), "--udp", "0"]) == 2
    assert main([]) == 2
    assert "--udp" in capsys.readouterr().err
    assert main(["--udp", "0", "--firmware", "x.y"]) == 2


def test_cli_print_scene_is_a_loadable_scene_file(tmp_path, capsys):
    from auvplume.ping360.scene import default_scene, load_scene

    assert main(["--print-scene"]) == 0
    path = tmp_path / "default.json"
    path.write_text(capsys.readouterr().out)
    assert load_scene(path).plumes == default_scene().plumes


# -- pose from a MOOSDB ------------------------------------------------------------------------


NAV = dict(NAV_X=100.0, NAV_Y=80.0, NAV_HEADING=0.0, NAV_DEPTH=20.0)


@pytest.mark.slow
def test_pose_from_moosdb():
    from auvplume.ping360.sim import MoosPose
    from auvplume.testing import MoosDB, Watcher

    with MoosDB() as db:
        publisher = Watcher(db.port, name="nav")
        source = MoosPose("localhost", db.port, initial=Pose(0, 0, 0, 5))
        try:
            assert source.pose_at(0) == Pose(0, 0, 0, 5)
            deadline = time.monotonic() + 10
            wanted = Pose(100.0, 80.0, 0.0, 20.0)
            while time.monotonic() < deadline and source.pose_at(0) != wanted:
                for name, value in NAV.items():
                    publisher.notify(name, value)
                time.sleep(0.1)
            assert source.pose_at(0) == wanted
        finally:
            source.close()
            publisher.close()


@pytest.mark.slow
def test_cli_takes_the_pose_from_a_moosdb(tmp_path):
    from auvplume.testing import MoosDB, Watcher, auvplume_command, run_process

    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"plumes": [{"x": 100, "y": 100, "radius": 1.5}],
                                 "noise_line_probability": 0}))
    threshold = 0.3 * 255
    r = np.arange(1200) * 30.0 / 1200
    band = (r > 15.8) & (r < 18.2)
    with MoosDB() as db:
        cmd = auvplume_command("ping360", "sim", "--udp", "0", "--scene", scene, "--seed", 1,
                               "--speedup", 20, "--moos-port", db.port, "--duration", 60)
        with run_process(cmd, log_path=tmp_path / "sim.log") as proc:
            line = proc.wait_for_output("udp 127.0.0.1:")
            port = int(line.split("udp 127.0.0.1:")[1].split()[0])
            client = UdpClient(("127.0.0.1", port))
            publisher = Watcher(db.port, name="nav")
            try:
                # the scene's own pose (the origin) sees no plume ahead
                first = m.decode_ping(client.request(transducer(200), m.DEVICE_DATA))
                assert (first.data[band] > threshold).mean() < 0.1
                deadline = time.monotonic() + 15
                seen = 0.0
                while time.monotonic() < deadline and seen < 0.7:
                    for name, value in NAV.items():
                        publisher.notify(name, value)
                    ping = m.decode_ping(client.request(transducer(200), m.DEVICE_DATA))
                    seen = (ping.data[band] > threshold).mean()
                assert seen > 0.7   # 17 m ahead of the sonar at NAV_X, NAV_Y + 3 m
            finally:
                client.close()
                publisher.close()
