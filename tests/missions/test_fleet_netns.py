"""A shoreside and a vehicle in two network namespaces joined by a veth pair (a private /30 that
exists only inside them): the fleet templates' pShares carry a mission's shared variables over
a real network, not 127.0.0.1, with nothing lost. Skipped unless the test may create namespaces
(root, iproute2). Each community's MOOSDB listens on its own namespace's loopback, so the
clients posting and recording run inside the namespaces too (``python -c`` below), their
findings written to files the test reads."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from auvplume.fleet import expand_fleet, plan_fleet
from auvplume.testing import run_process

pytestmark = pytest.mark.slow

SHORE_ADDR, VEHICLE_ADDR = "10.231.23.1", "10.231.23.2"      # a /30 of their own
SHORE_PORT, SHORE_PSHARE, VEHICLE_PORT, VEHICLE_PSHARE = 9000, 9200, 9001, 9201
REPEATS = 25
# what the vehicle shares with the shoreside (missions/fleet/vehicle.moos), as the shore sees it
UP = {"NODE_REPORT_LOCAL": "NODE_REPORT", "VIEW_POINT": "VIEW_POINT", "VIEW_POLYGON": "VIEW_POLYGON",
      "MODE": "MODE", "PLUME_DETECTOR_CLUSTER_CENTERS_LIST": "PLUME_DETECTOR_CLUSTER_CENTERS_LIST",
      "PLUME_DETECTOR_CONFIRMED_LIST": "PLUME_DETECTOR_CONFIRMED_LIST", "SURVEY_UPDATES": "SURVEY_UPDATES",
      "FLUORESCENCE_WAYPOINTS": "FLUORESCENCE_WAYPOINTS", "APPCAST": "APPCAST"}
DOWN = {"DEPLOY_ALL": "DEPLOY", "MOOS_MANUAL_OVERRIDE_ALL": "MOOS_MANUAL_OVERRIDE", "RETURN_ALPHA": "RETURN_REQ"}

CLIENT = textwrap.dedent("""
    import json, sys, time
    from auvplume.testing import Watcher
    port, name, posts, wanted, count, out = int(sys.argv[1]), sys.argv[2], json.loads(sys.argv[3]), \\
        json.loads(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
    with Watcher(port, [*wanted, "PSHARE_STATUS"], name, timeout=30) as w:
        w.wait_for("PSHARE_STATUS", timeout=60)
        open(out + ".ready", "w").close()
        while not __import__("os").path.exists(out + ".go"):
            time.sleep(0.05)
        for i in range(count):
            for var in posts:
                w.notify(var, f"{var.lower()}_{i},x={i}")
            time.sleep(0.02)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and any(len(w.messages(v)) < count for v in wanted):
            w.poke(); time.sleep(0.2)
        status = w.wait_for("PSHARE_STATUS", timeout=10, since=len(w.mail) - 1).text
        with open(out + ".part", "w") as f:
            json.dump({"got": {v: [m.text for m in w.messages(v)] for v in wanted},
                       "community": {v: sorted({m.community for m in w.messages(v)}) for v in wanted},
                       "status": status}, f)
        __import__("os").replace(out + ".part", out)   # whole, or not there
""")


def ip(*args):
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=20)


@pytest.fixture
def namespaces():
    if shutil.which("ip") is None or os.geteuid() != 0:
        pytest.skip("needs root and iproute2 to make network namespaces")
    tag = f"{os.getpid() % 100000}"
    shore, vehicle = f"t23s{tag}", f"t23v{tag}"
    try:
        ip("netns", "add", shore)
    except (subprocess.CalledProcessError, OSError) as err:
        pytest.skip(f"cannot make a network namespace: {err}")
    try:
        ip("netns", "add", vehicle)
        ip("link", "add", f"t23a{tag}", "type", "veth", "peer", "name", f"t23b{tag}")
        ip("link", "set", f"t23a{tag}", "netns", shore)
        ip("link", "set", f"t23b{tag}", "netns", vehicle)
        for ns, dev, addr in ((shore, f"t23a{tag}", SHORE_ADDR), (vehicle, f"t23b{tag}", VEHICLE_ADDR)):
            ip("-n", ns, "addr", "add", f"{addr}/30", "dev", dev)
            ip("-n", ns, "link", "set", dev, "up")
            ip("-n", ns, "link", "set", "lo", "up")
        yield shore, vehicle
    finally:
        for ns in (shore, vehicle):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=20)


def in_ns(ns, *cmd):
    return ["ip", "netns", "exec", ns, *map(str, cmd)]


def client(ns, port, name, posts, wanted, out):
    return run_process(in_ns(ns, sys.executable, "-c", CLIENT, port, name, json.dumps(posts), json.dumps(wanted),
                             REPEATS, out))


def wait_file(path, procs, timeout=90.0):
    import time
    deadline = time.monotonic() + timeout
    while not os.path.exists(path):
        for proc in procs:
            if not proc.alive() and not os.path.exists(path):
                raise RuntimeError(f"{proc.cmd[-7:]} exited:\n{proc.output()[-3000:]}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"{path} not written within {timeout:g} s")
        time.sleep(0.1)


def test_a_mission_s_shared_variables_cross_a_veth_pair_with_nothing_lost(tmp_path, namespaces):
    shore_ns, vehicle_ns = namespaces
    (plan,) = plan_fleet(1)
    plan.host = VEHICLE_ADDR
    shore_moos, vehicle_moos = expand_fleet(tmp_path, [plan], {"WARP": "1", "LOG_DIR": str(tmp_path)},
                                            SHORE_PORT, SHORE_PSHARE, shore_host=SHORE_ADDR)
    up_out, down_out = str(tmp_path / "shore.json"), str(tmp_path / "vehicle.json")
    launch = [sys.executable, "-m", "auvplume", "launch"]
    with run_process(in_ns(shore_ns, *launch, shore_moos, "MOOSDB,pShare", "--exit-with-parent")) as s, \
            run_process(in_ns(vehicle_ns, *launch, vehicle_moos, "MOOSDB,pShare", "--exit-with-parent")) as v, \
            client(shore_ns, SHORE_PORT, "operator", list(DOWN), list(UP.values()), up_out) as shore_client, \
            client(vehicle_ns, VEHICLE_PORT, "apps", list(UP), list(DOWN.values()), down_out) as vehicle_client:
        # each client is waited for with the communities; a client done with its file exits
        wait_file(up_out + ".ready", [s, v, shore_client])
        wait_file(down_out + ".ready", [s, v, vehicle_client])
        open(up_out + ".go", "w").close()
        open(down_out + ".go", "w").close()
        wait_file(up_out, [s, v, shore_client])
        wait_file(down_out, [s, v, vehicle_client])
    up, down = json.load(open(up_out)), json.load(open(down_out))
    print(f"shoreside pShare: {up['status']}\nvehicle pShare: {down['status']}")
    for posted, seen in UP.items():
        assert up["got"][seen] == [f"{posted.lower()}_{i},x={i}" for i in range(REPEATS)], seen
        assert up["community"][seen] == ["alpha"]
    for posted, seen in DOWN.items():
        assert down["got"][seen] == [f"{posted.lower()}_{i},x={i}" for i in range(REPEATS)], seen
    for status in (up["status"], down["status"]):
        counts = dict(item.split("=") for item in status.split(","))
        assert counts["refused_bad"] == counts["refused_oversized"] == "0"
