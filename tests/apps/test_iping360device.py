"""iPing360Device as a process: a real MOOSDB, the app, the Ping360 simulator over UDP and a pty.

Every input variable of thesis Appendix C.5.3 is exercised, with run-time changes and refused
out-of-range values; every output is checked against what the simulated sonar sent.
"""
from __future__ import annotations

import itertools
import sys
from pathlib import Path

import pytest

from auvplume.ping360.log import read_log
from auvplume.ping360.messages import AUTO_DEVICE_DATA, DEVICE_DATA, DEVICE_INFORMATION, decode_ping
from auvplume.ping360.settings import SectorScan, samples_and_period
from auvplume.ping360.sim import Ping360Simulator
from auvplume.testing import MoosDB, Watcher, run_process, write_mission

from auvplume.apps.iPing360Device.app import (INPUTS, LINK_KEYS, iPing360Device, link_config,
                                              sonar_prefix)

APP = [sys.executable, "-m", "auvplume.apps.iPing360Device.app"]
AUTO_FW, LEGACY_FW = "3.3.1", "3.1.1"


def write_ini(tmp_path: Path, **params) -> Path:
    path = tmp_path / "Ping360.ini"
    path.write_text("[parameters]\n" + "".join(f"{k} = {v}\n" for k, v in params.items()))
    return path


def sonar_mission(tmp_path: Path, port: int, **block) -> Path:
    params = {"AppTick": 20, "reply_timeout": 0.2, "retry_backoff_max": 0.4, **block}
    return write_mission(tmp_path / "sonar.moos", port, "iPing360Device", params, community="sonar",
                         host="localhost")


def start_app(tmp_path: Path, db: MoosDB, **block):
    return run_process(APP + [sonar_mission(tmp_path, db.port, **block)],
                       log_path=tmp_path / "app.log")


def text(message) -> str:
    return message.payload.decode()


class Sonar:
    """A Watcher that talks to the app with its prefix."""

    def __init__(self, watcher: Watcher, prefix: str):
        self.w, self.p = watcher, prefix

    def set(self, **values) -> None:
        for suffix, value in values.items():
            self.w.notify(self.p + suffix, value)

    def wait(self, suffix: str, predicate=None, timeout: float = 15.0, since: int = 0):
        return self.w.wait_for(self.p + suffix, predicate, timeout=timeout, since=since)

    def wait_state(self, state: str, timeout: float = 15.0, since: int = 0):
        return self.wait("STATE", lambda m: text(m) == state, timeout, since)

    def pings(self, since: int = 0):
        return [decode_ping(m.payload) for m in self.w.mail[since:] if m.key == self.p + "PING_DATA"]

    def wait_pings(self, count: int, since: int = 0, timeout: float = 20.0):
        self.wait("PING_DATA", lambda m: len(self.pings(since)) >= count, timeout, since)
        return self.pings(since)

    def mark(self) -> int:
        return len(self.w.mail)


@pytest.mark.slow
def test_every_variable_over_udp_with_auto_transmit(tmp_path, fresh_db):
    logs = tmp_path / "logs"
    with Ping360Simulator(udp_port=0, firmware=AUTO_FW, speedup=10, seed=2, log=None) as sim:
        ini = write_ini(tmp_path, port_type="udp", sonar_ip="127.0.0.1", udp_port=sim.udp_address[1],
                        prefix="PING360", log_file_dir=logs)
        with start_app(tmp_path, fresh_db, config_file=ini.name) as app, \
                Watcher(fresh_db.port, subscribe=["PING360_*"]) as w:
            s = Sonar(w, "PING360_")
            s.wait_state("DB Connected")
            assert text(s.wait("LOG_STATUS")) == "Disabled"
            s.set(DEVICE_COMMS_ENABLE=1)
            s.wait_state("Ready to Transmit")
            s.set(GAIN=2, RANGE=5, SPEED_OF_SOUND=1450, TRANSMIT_FREQUENCY=800,
                  NUMBER_OF_SAMPLES=300, START_ANGLE_GRADS=390, STOP_ANGLE_GRADS=10, NUM_STEPS=2)
            mark = s.mark()
            s.set(TRANSMIT_ENABLE=1)
            s.wait_state("Transmitting", since=mark)
            pings = s.wait_pings(25, since=mark)
            n, period = samples_and_period(5.0, 300, 1450.0)
            for p in pings:
                assert p.message_id == AUTO_DEVICE_DATA
                assert (p.gain_setting, p.transmit_frequency, p.sample_period, p.number_of_samples,
                        p.start_angle, p.stop_angle, p.num_steps) == (2, 800, period, n, 390, 10, 2)
            assert [p.angle for p in pings[:25]] == list(itertools.islice(SectorScan(390, 10, 2), 25))
            grads = [m.double for m in w.messages("PING360_TRANSMIT_ANGLE_GRADS")]
            degs = [m.double for m in w.messages("PING360_TRANSMIT_ANGLE_DEGS")]
            assert set(grads) <= {float(p.angle) for p in s.pings()}
            assert degs[-1] == pytest.approx(grads[-1] * 0.9)

            # run-time changes: range and sector
            mark = s.mark()
            s.set(RANGE=10, START_ANGLE_GRADS=100, STOP_ANGLE_GRADS=120, NUM_STEPS=1)
            s.wait("PING_DATA", lambda m: decode_ping(m.payload).start_angle == 100, since=mark)
            late = s.wait_pings(15, since=s.mark())
            assert {p.sample_period for p in late} == {samples_and_period(10.0, 300, 1450.0)[1]}
            assert all(100 <= p.angle <= 120 for p in late)

            # a refused value keeps the old one and says why
            mark = s.mark()
            s.set(GAIN=7)
            error = text(s.wait("LAST_ERROR", lambda m: "GAIN" in text(m), since=mark))
            assert error.startswith("PING360_GAIN = 7 is out of range 0..2")
            assert {p.gain_setting for p in s.wait_pings(5, since=s.mark())} == {2}

            # logging
            mark = s.mark()
            s.set(LOG_ENABLE=1)
            status = text(s.wait("LOG_STATUS", lambda m: text(m).startswith("Logging"), since=mark))
            logged = s.wait_pings(20, since=s.mark())
            s.set(DEBUG_ENABLE=1)
            app.wait_for_output("ping 2301 mode 1 gain 2 angle ", timeout=10)
            s.set(DEBUG_ENABLE=0)
            mark = s.mark()
            s.set(LOG_ENABLE=0)
            s.wait("LOG_STATUS", lambda m: text(m) == "Disabled", since=mark)
            path = Path(status.split(": ", 1)[1])
            assert path.parent == logs.resolve() and path.name.startswith("ping360_")
            reader = read_log(path)
            records = list(reader)
            assert reader.header.device_type == 2 and reader.bad_frames == 0
            assert records[0].message_id == DEVICE_INFORMATION        # as Ping Viewer's logs
            frames = {r.frame for r in records}
            published = [m.payload for m in w.messages("PING360_PING_DATA")]
            assert sum(f in frames for f in published) >= len(logged)  # byte-identical frames

            # stop pinging, close the link
            mark = s.mark()
            s.set(TRANSMIT_ENABLE=0)
            s.wait_state("Ready to Transmit", since=mark)
            s.set(DEVICE_COMMS_ENABLE=0)
            s.wait_state("DB Connected", since=mark)
            assert "Traceback" not in app.output()


@pytest.mark.parametrize("value_of", [
    ("DEVICE_COMMS_ENABLE", 2), ("TRANSMIT_ENABLE", 0.5), ("START_ANGLE_GRADS", 401),
    ("STOP_ANGLE_GRADS", -1), ("NUM_STEPS", 11), ("GAIN", 3), ("RANGE", 0), ("RANGE", 51),
    ("SPEED_OF_SOUND", 1449), ("TRANSMIT_FREQUENCY", 1001), ("NUMBER_OF_SAMPLES", 1201),
    ("LOG_ENABLE", "yes"), ("DEBUG_ENABLE", -1)], ids=lambda v: f"{v[0]}={v[1]}")
def test_unit_check_of_every_input_range(value_of):
    from auvplume.apps.iPing360Device.app import parse_input

    suffix, value = value_of
    with pytest.raises(ValueError, match=suffix):
        parse_input(suffix, suffix, value)


@pytest.mark.slow
def test_out_of_range_inputs_are_refused_with_empty_prefix(tmp_path, fresh_db):
    (tmp_path / "a_file").write_text("not a directory")
    ini = write_ini(tmp_path, port_type="udp", sonar_ip="127.0.0.1", udp_port=9, prefix="",
                    log_file_dir=tmp_path / "a_file" / "logs")
    bad = {"DEVICE_COMMS_ENABLE": 2, "TRANSMIT_ENABLE": 0.5, "START_ANGLE_GRADS": 401,
           "STOP_ANGLE_GRADS": -1, "NUM_STEPS": 11, "GAIN": 3, "RANGE": 0,
           "SPEED_OF_SOUND": 1600, "TRANSMIT_FREQUENCY": 499, "NUMBER_OF_SAMPLES": 0,
           "LOG_ENABLE": 2, "DEBUG_ENABLE": "on"}   # (a variable keeps its first type)
    assert set(bad) == set(INPUTS)
    with start_app(tmp_path, fresh_db, config_file=ini) as app, \
            Watcher(fresh_db.port, subscribe=["LAST_ERROR", "STATE", "LOG_STATUS"]) as w:
        s = Sonar(w, "")
        s.wait_state("DB Connected")
        for suffix, value in bad.items():
            mark = s.mark()
            s.set(**{suffix: value})
            error = text(s.wait("LAST_ERROR", lambda m: text(m).startswith(suffix + " "), since=mark))
            assert "keeping" in error
        # a range under SonarSettings' 0.1 m (one the sonar could not sample) names the variable too
        mark = s.mark()
        s.set(RANGE=0.001)
        assert "0.1..50" in text(s.wait("LAST_ERROR", lambda m: "RANGE" in text(m), since=mark))
        # nothing was applied: no link opened, no log started
        assert text(w.latest("STATE")) == "DB Connected"
        assert text(w.latest("LOG_STATUS")) == "Disabled"
        assert app.alive()
        # a log directory that cannot be made: LOG_STATUS and LAST_ERROR say so
        mark = s.mark()
        s.set(LOG_ENABLE=1)
        status = text(s.wait("LOG_STATUS", lambda m: text(m).startswith("Error"), since=mark))
        assert status.startswith("Error (failed to open file in") and "a_file" in status
        assert "LOG_ENABLE" in text(s.wait("LAST_ERROR", lambda m: "LOG_ENABLE" in text(m), since=mark))
        mark = s.mark()
        s.set(LOG_ENABLE=0)
        s.wait("LOG_STATUS", lambda m: text(m) == "Disabled", since=mark)
        mark = s.mark()
        assert app.stop() == 0
        s.wait_state("DB Disconnected", since=mark, timeout=5)


@pytest.mark.parametrize("firmware, message_id", [(LEGACY_FW, DEVICE_DATA), (AUTO_FW, AUTO_DEVICE_DATA)])
@pytest.mark.slow
def test_serial_over_a_pty_and_the_port_disappearing(tmp_path, fresh_db, firmware, message_id):
    link = tmp_path / "ttyPing360"
    sim = Ping360Simulator(pty_link=link, firmware=firmware, speedup=10, seed=4, log=None).start()
    try:
        ini = write_ini(tmp_path, port_type="serial", serial_port=link, baudrate=115200,
                        log_file_dir=tmp_path)
        with start_app(tmp_path, fresh_db, config_file=ini) as app, \
                Watcher(fresh_db.port, subscribe=["*"]) as w:
            s = Sonar(w, "")
            s.wait_state("DB Connected")
            s.set(NUMBER_OF_SAMPLES=200, RANGE=3, START_ANGLE_GRADS=195, STOP_ANGLE_GRADS=205,
                  TRANSMIT_ENABLE=1, DEVICE_COMMS_ENABLE=1)
            s.wait_state("Transmitting")
            pings = s.wait_pings(15)
            assert {p.message_id for p in pings} == {message_id}
            assert all(195 <= p.angle <= 205 and p.number_of_samples == 200 for p in pings)
            sim.stop()                                   # the port goes away
            mark = s.mark()
            s.wait_state("Sonar Not Responding", since=mark)
            assert str(link) in text(s.wait("LAST_ERROR", lambda m: str(link) in text(m), since=mark))
            sim = Ping360Simulator(pty_link=link, firmware=firmware, speedup=10, seed=4,
                                   log=None).start()       # and comes back
            mark = s.mark()
            s.wait_state("Transmitting", since=mark)
            assert len(s.wait_pings(5, since=mark)) >= 5
            assert app.alive()
    finally:
        sim.stop()


@pytest.mark.slow
def test_sonar_that_stops_answering_over_udp(tmp_path, fresh_db):
    sim = Ping360Simulator(udp_port=0, firmware=LEGACY_FW, speedup=10, seed=5, log=None).start()
    port = sim.udp_address[1]
    try:
        ini = write_ini(tmp_path, port_type="udp", sonar_ip="127.0.0.1", udp_port=port,
                        prefix="sonar_", log_file_dir=tmp_path)
        with start_app(tmp_path, fresh_db, config_file=ini), Watcher(fresh_db.port, subscribe=["sonar_*"]) as w:
            s = Sonar(w, "sonar_")
            s.set(NUMBER_OF_SAMPLES=200, RANGE=3, DEVICE_COMMS_ENABLE=1, TRANSMIT_ENABLE=1)
            s.wait_pings(10)
            sim.stop()
            mark = s.mark()
            s.wait_state("Sonar Not Responding", since=mark)
            error = text(s.wait("LAST_ERROR", lambda m: "from the sonar" in text(m), since=mark))
            assert f"udp 127.0.0.1:{port}" in error
            sim = Ping360Simulator(udp_port=port, firmware=LEGACY_FW, speedup=10, seed=5,
                                   log=None).start()
            mark = s.mark()
            s.wait_state("Transmitting", since=mark)
            assert len(s.wait_pings(10, since=mark)) >= 10
    finally:
        sim.stop()


@pytest.mark.parametrize("params, problem", [
    ({}, "port_type is required"),
    ({"port_type": "tcp"}, "port_type = 'tcp'"),
    ({"port_type": "serial", "baudrate": 1234}, "baudrate = '1234'"),
    ({"port_type": "udp", "sonar_ip": "sonar.local"}, "sonar_ip = 'sonar.local'"),
    ({"port_type": "udp", "udp_port": 70000}, "udp_port = '70000'"),
    ({"port_type": "udp", "udp_port": "x"}, "udp_port = 'x'"),
    ({"port_type": "udp", "prefix": "A B"}, "prefix = 'A B'"),
])
@pytest.mark.slow
def test_bad_ini_values_stop_the_app_naming_the_parameter(tmp_path, params, problem):
    ini = write_ini(tmp_path, **params)
    result = run_app_once(tmp_path, config_file=ini)
    assert result.returncode == 1
    assert problem in result.stderr and str(ini) in result.stderr


def run_app_once(tmp_path, **block):
    import subprocess

    mission = sonar_mission(tmp_path, 1, **block)
    return subprocess.run(APP + [mission], capture_output=True, text=True, timeout=30)


@pytest.mark.slow
def test_ini_problems_and_block_overrides(tmp_path):
    (tmp_path / "Ping360.ini").write_text("port_type = udp\n")
    result = run_app_once(tmp_path, config_file="Ping360.ini")
    assert result.returncode == 1 and "no [parameters] section" in result.stderr
    (tmp_path / "Ping360.ini").write_text("[other]\nport_type = udp\n")
    result = run_app_once(tmp_path, config_file="Ping360.ini")
    assert result.returncode == 1 and "no [parameters] section" in result.stderr
    result = run_app_once(tmp_path, config_file="missing.ini")
    assert result.returncode == 1 and "missing.ini" in result.stderr
    write_ini(tmp_path, port_type="udp")
    result = run_app_once(tmp_path, config_file="Ping360.ini", auto_transmit="sometimes")
    assert result.returncode == 1 and "auto_transmit" in result.stderr
    # the block overrides the ini, and is validated the same way
    result = run_app_once(tmp_path, config_file="Ping360.ini", baudrate=300)
    assert result.returncode == 1 and "baudrate = '300'" in result.stderr and "sonar.moos" in result.stderr


def test_link_config_and_prefix_rule():
    assert sonar_prefix("PING360") == "PING360_"
    assert sonar_prefix("sonar_") == "sonar_"
    assert sonar_prefix("") == "" and sonar_prefix("  ") == ""
    c = link_config({"port_type": "UDP"}, "x.ini")
    assert (c.port_type, c.sonar_ip, c.udp_port, c.serial_port, c.baudrate, c.prefix,
            str(c.log_dir)) == ("udp", "192.168.0.100", 12345, "/dev/ttyS0", 115200, "", ".")
    for rate in (2400, 4800, 9600, 19200, 38400, 57600, 115200):
        assert link_config({"port_type": "serial", "baudrate": str(rate)}, "x").baudrate == rate


def test_shipped_ini_and_readme_match_the_code(repo_dir):
    from auvplume.apps.iPing360Device.app import APP_DIR, read_ini

    values, unknown = read_ini(APP_DIR / "Ping360.ini")
    assert set(values) == set(LINK_KEYS) and not unknown
    assert link_config(values, "Ping360.ini").port_type == "udp"
    readme = (repo_dir / "apps" / "iPing360Device" / "README.md").read_text()
    assert iPing360Device.markdown_tables() in readme
