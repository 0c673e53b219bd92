"""The sonar link without MOOS: Ping360.ini's keys checked against their declarations, the
device they open, and the log file names."""
from __future__ import annotations

import pytest

from auvplume.ping360.device import Ping360Device, SerialLink, UdpLink
from auvplume.ping360.link import LinkConfig, LinkError, new_log_path, read_ini
from auvplume.ping360.settings import SonarSettings


@pytest.mark.parametrize("values, problem", [
    ({}, "port_type is required in x.ini"),
    ({"port_type": "tcp"}, "port_type = 'tcp' in x.ini: is not one of udp, serial"),
    ({"port_type": "udp", "udp_port": "0"}, "udp_port = '0' in x.ini: is outside 1..65535"),
    ({"port_type": "udp", "udp_port": "12a"}, "udp_port = '12a' in x.ini: not an integer"),
    ({"port_type": "serial", "baudrate": "300"}, "baudrate = '300' in x.ini: must be one of 2400"),
    ({"port_type": "udp", "sonar_ip": "sonar"}, "sonar_ip = 'sonar' in x.ini: is not an IP address"),
    ({"port_type": "udp", "log_file_dir": " "}, "log_file_dir = '' in x.ini: is empty"),
])
def test_bad_values_name_the_key_and_the_source(values, problem):
    with pytest.raises(LinkError) as error:
        LinkConfig.from_values(values, "x.ini")
    assert problem in str(error.value)


def test_the_link_opens_the_device_it_describes():
    udp = LinkConfig.from_values({"port_type": " UDP ", "sonar_ip": "127.0.0.1", "udp_port": "9"}, "x")
    device = udp.open_device(SonarSettings(range_m=5.0))
    assert isinstance(device, Ping360Device) and isinstance(device.link, UdpLink)
    assert (device.link.host, device.link.port, device.settings.range_m) == ("127.0.0.1", 9, 5.0)
    serial = LinkConfig.from_values({"port_type": "serial", "serial_port": "/dev/ttyUSB0"}, "x")
    assert isinstance(serial.open_device(SonarSettings()).link, SerialLink)
    assert serial.describe() == "serial /dev/ttyUSB0 at 115200 baud"


def test_ini_reader_keeps_the_link_keys_and_names_the_others(tmp_path):
    ini = tmp_path / "Ping360.ini"
    ini.write_text("[parameters]\nport_type = udp\nudp_port = 9092\ncolour = blue\n")
    assert read_ini(ini) == ({"port_type": "udp", "udp_port": "9092"}, ["colour"])
    with pytest.raises(LinkError, match="cannot read"):
        read_ini(tmp_path / "missing.ini")


def test_a_log_started_twice_in_a_second_gets_a_new_name(tmp_path):
    first = new_log_path(tmp_path / "logs")
    first.write_bytes(b"")
    second = new_log_path(tmp_path / "logs")
    assert first.name.startswith("ping360_") and first.suffix == ".bin"
    assert second != first and second.parent == first.parent
