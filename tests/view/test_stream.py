"""``auvplume view`` on a real MOOSDB: its WebSocket stream, message by message."""
from __future__ import annotations

import base64
import urllib.request

import numpy as np
import pytest

from auvplume.detection.geometry import SonarMount
from auvplume.testing import Watcher
from auvplume.view.state import BEAM_BINS, FLAGS, MissionState
from auvplume.view.scripted import DETECTION, SAMPLE, SONAR_PREFIX, SURVEY, ping_frame

pytestmark = pytest.mark.timeout(120)
MOUNT = SonarMount(200, True, 3.0, 0.0)   # pPlumeDetector's defaults


@pytest.mark.slow
def test_the_page_and_its_script_are_served_from_the_package(view):
    url, _ = view
    page = urllib.request.urlopen(url, timeout=10).read().decode()
    assert '<script src="/static/view.js">' in page and "http" not in page.split("<body>")[1].replace(
        "http://www.w3.org", "")  # nothing fetched from elsewhere (no CDN)
    script = urllib.request.urlopen(url + "static/view.js", timeout=10).read().decode()
    assert "new WebSocket" in script
    with pytest.raises(urllib.error.HTTPError):
        urllib.request.urlopen(url + "static/../state.py", timeout=10)


@pytest.mark.slow
def test_prints_where_it_serves_and_binds_only_this_machine(view):
    url, proc = view
    assert url.startswith("http://127.0.0.1:")
    assert "bound to 127.0.0.1: this machine only" in proc.output()


@pytest.mark.slow
def test_stream_follows_the_scripted_mission_event_by_event(view, scripted, page_stream):
    url, _ = view
    stream = page_stream(url)
    scripted.mission()

    first_nav = stream.wait_for(lambda e: e["k"] == "nav")
    assert (first_nav["x"], first_nav["y"], first_nav["h"]) == (20.0, 17.0, 90.0)
    ping = stream.wait_for(lambda e: e["k"] == "ping")
    assert ping["prefix"] == SONAR_PREFIX and ping["angle"] == 150 and ping["step"] == 2
    assert ping["bearing"] == 350                      # 150 - 200 gradians: port of the bow
    assert ping["range"] == pytest.approx(6.24, abs=0.01)
    bins = np.frombuffer(base64.b64decode(ping["bins"]), np.uint8)
    assert len(bins) == BEAM_BINS and bins.max() == 12
    bow = stream.wait_for(lambda e: e["k"] == "ping" and e["angle"] == 200)
    bins = np.frombuffer(base64.b64decode(bow["bins"]), np.uint8)
    assert bow["bearing"] == 0 and bins.max() == 230 and bins.argmax() == BEAM_BINS // 2 - 5
    last_ping = stream.wait_for(lambda e: e["k"] == "ping" and e["angle"] == 250)
    assert last_ping["bearing"] == 50
    clusters = stream.wait_for(lambda e: e["k"] == "clusters")
    assert clusters["list"] == [list(DETECTION)]
    assert clusters["pose"] == [49.0, 17.0, 90.0]      # the nav when the sweep's clusters came
    assert stream.wait_for(lambda e: e["k"] == "confirmed")["list"] == [list(DETECTION)]
    assert stream.wait_for(lambda e: e["k"] == "survey")["points"] == [list(p) for p in SURVEY]
    assert stream.wait_for(lambda e: e["k"] == "sample")["points"] == [list(SAMPLE)]
    mode = stream.wait_for(lambda e: e["k"] == "var" and e["name"] == "MODE" and "SURVEY" in e["value"])
    assert mode["value"] == "ACTIVE:SURVEY:SURVEY_WAYPOINT"
    flag = stream.wait_for(lambda e: e["k"] == "var" and e["name"] == "SEARCH_COMPLETE")
    assert flag["value"] == "true" and flag["src"] == "uScriptedMission"
    status = stream.wait_for(lambda e: e["k"] == "var" and e["name"] == "SURVEY_PLANNER_STATUS_STRING")
    assert status["value"] == "PROCESSING_ERROR"
    assert stream.wait_for(lambda e: e["k"] == "var" and e["name"] == f"{SONAR_PREFIX}_STATE")["value"] == "Transmitting"
    cast = stream.wait_for(lambda e: e["k"] == "appcast")
    assert cast["proc"] == "pProbMapper" and cast["run_warnings"] == [["bad PAH value 'x'", 2]]
    pah = [e for e in stream.events if e["k"] == "pah"] or [stream.wait_for(lambda e: e["k"] == "pah")]
    assert pah[0]["x"] == 49.0 and pah[0]["v"] == 1.0
    probmap = stream.wait_for(lambda e: e["k"] == "probmap")
    assert "error" not in probmap and probmap["cell"] == 5.0 and len(probmap["cells"]) == 24
    assert probmap["value"] == "probability"
    best = max(probmap["cells"], key=lambda c: c[2])
    assert best[:2] == [57.5, 17.5]
    # hello came first, then batches only
    assert stream.messages[0]["k"] == "hello" and stream.messages[0]["mode"] == "live"
    assert list(stream.messages[0]["flags"]) == list(FLAGS)
    assert {m["k"] for m in stream.messages[1:]} <= {"batch", "db"}


@pytest.mark.slow
def test_a_page_that_connects_later_gets_everything_so_far(view, scripted, page_stream):
    url, _ = view
    first = page_stream(url)
    scripted.mission()
    first.wait_for(lambda e: e["k"] == "probmap")
    late = page_stream(url)
    late.wait_for(lambda e: e["k"] == "probmap", timeout=5)
    kinds = {e["k"] for e in late.events}
    assert {"nav", "ping", "clusters", "survey", "sample", "var", "appcast", "pah", "probmap"} <= kinds
    beams = {e["bearing"] for e in late.events if e["k"] == "ping"}
    assert len(beams) == len(range(150, 251, 2))


@pytest.mark.slow
def test_the_page_is_told_when_the_db_goes_and_comes_back(moosdb, view, page_stream):
    url, proc = view
    stream = page_stream(url)
    stream.wait_for_message(lambda m: m.get("connected") is True)   # hello or a db message
    moosdb.kill()
    stream.wait_for_message(lambda m: m == {"k": "db", "connected": False}, timeout=15)
    moosdb.start()
    stream.wait_for_message(lambda m: m == {"k": "db", "connected": True}, timeout=30)
    publisher = Watcher(moosdb.port, name="uAfterRestart")
    publisher.notify("MODE", "ACTIVE:RETURN")
    assert stream.wait_for(lambda e: e["k"] == "var" and e["name"] == "MODE")["value"] == "ACTIVE:RETURN"
    publisher.close()
    assert proc.alive()


@pytest.mark.slow
def test_whatever_a_page_sends_is_ignored(view, scripted, page_stream):
    url, proc = view
    rude = page_stream(url)
    rude.send("{not json")
    rude.send(b"\x00" * 100)
    rude.send("x" * 100_000)                # over the size a page may send: this page is closed
    polite = page_stream(url)
    scripted.watcher.notify("MODE", "ACTIVE:SEARCH")
    assert polite.wait_for(lambda e: e["k"] == "var" and e["name"] == "MODE")["value"] == "ACTIVE:SEARCH"
    assert proc.alive() and "Traceback" not in proc.output()


MALFORMED = [
    ("NAV_X", float("nan")),
    ("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "1,2:abc,4,5:1e999,0,1"),
    ("SURVEY_UPDATES", "polygon = x,y : 1"),
    ("FLUORESCENCE_WAYPOINTS", 3.0),
    (f"{SONAR_PREFIX}_PING_DATA", b"BR\xff\xff garbage"),
    ("APPCAST", "proc=x!@#iter=notanumber"),
    ("APPCAST", "no fields at all"),
    ("PROB_MAP_FILE", "/etc/passwd"),
    ("PROB_MAP_FILE", "/nonexistent/prob_map_20260101_000000.csv"),
    ("MODE", "<script>alert(1)</script>" + "x" * 5000),
    ("UVILUX_PAH_FLUORESCENCE", float("inf")),
]


@pytest.mark.slow
def test_malformed_values_are_shown_as_such_and_the_stream_goes_on(view, scripted, page_stream):
    url, proc = view
    stream = page_stream(url)
    scripted.navigation(points=2)
    for name, value in MALFORMED:
        scripted.watcher.notify(name, value)
    scripted.watcher.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "5,6,1")
    good = stream.wait_for(lambda e: e["k"] == "clusters" and e["list"] == [[5.0, 6.0, 1.0]])
    bad = [e for e in stream.events if e["k"] == "bad"]
    named = [(e["name"], e["value"]) for e in bad]
    assert ("NAV_X", "nan") in named
    assert any(n == f"{SONAR_PREFIX}_PING_DATA" and v == "<binary, 12 bytes>" and "not a Ping360 ping" in e["error"]
               for e, (n, v) in zip(bad, named))
    assert sum(n == "APPCAST" for n, _ in named) == 2
    assert any(n == "SURVEY_UPDATES" for n, _ in named) and any(n == "FLUORESCENCE_WAYPOINTS" for n, _ in named)
    assert ("UVILUX_PAH_FLUORESCENCE", "inf") in named
    # every entry of that list is bad: the sweep shows no cluster, and the three reasons
    assert any(e["k"] == "clusters" and e["list"] == [] for e in stream.events)
    reasons = next(e["error"] for e in bad if e["name"] == "PLUME_DETECTOR_CLUSTER_CENTERS_LIST")
    assert reasons.count("entry") == 3
    refused = [e for e in stream.events if e["k"] == "probmap"]
    assert len(refused) == 2 and all(e["cells"] == [] and "cannot be read" in e["error"] for e in refused)
    assert "not a pProbMapper map" in refused[0]["error"]
    mode = next(e for e in stream.events if e["k"] == "var" and e["name"] == "MODE")
    assert mode["value"].startswith("<script>") and mode["value"].endswith("(5025 characters)")
    assert good["pose"] is not None
    assert proc.alive() and "Traceback" not in proc.output()


@pytest.mark.parametrize("name, value", [
    ("NAV_Y", "north"), ("PING_DATA", "not binary"), ("SONAR_PING_DATA", 7.0),
    ("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", b"\x00\x01"), ("SURVEY_UPDATES", b"polygon"),
    ("APPCAST", 1.0), ("PROB_MAP_FILE", b"/tmp/prob_map_1.csv"), ("MODE", float("nan")),
])
def test_a_value_of_the_wrong_type_is_reported_not_raised(name, value):
    """The MOOSDB keeps a variable's type, but nothing says the first value had the right one."""
    state = MissionState(MOUNT)
    (event,) = state.feed(name, value, 3.0, "uOdd")
    assert event["k"] == "bad" and event["name"] == name and event["src"] == "uOdd" and event["error"]
    assert state.history == [event]


def test_a_bad_time_stamp_is_reported_not_raised():
    (event,) = MissionState(MOUNT).feed("MODE", "ACTIVE", float("nan"))
    assert event["k"] == "bad" and event["t"] == 0.0 and "time" in event["error"]


def test_a_source_map_is_read_by_its_relative_likelihood(tmp_path):
    """pProbMapper's later maps hold where the source is, relative to the best cell."""
    csv = tmp_path / "prob_map_20261215_053212.csv"
    csv.write_text("x_m,y_m,row,col,observations,log_likelihood,relative_likelihood,posterior\n"
                   "2.5,2.5,0,0,3,-1.0,1,0.7\n7.5,2.5,0,1,0,,,\n2.5,7.5,1,0,1,-2.0,0.25,0.3\n")
    (event,) = MissionState(MOUNT).feed("PROB_MAP_FILE", str(csv), 5.0)
    assert event["k"] == "probmap" and event["value"] == "relative_likelihood" and event["cell"] == 5.0
    assert event["cells"] == [[2.5, 2.5, 1.0], [2.5, 7.5, 0.25]]
    csv.write_text("x_m,y_m,colour\n1,2,red\n")
    (event,) = MissionState(MOUNT).feed("PROB_MAP_FILE", str(csv), 6.0)
    assert event["cells"] == [] and "none of the columns" in event["error"]


def test_sonar_mount_maps_device_angles_to_bearings_from_the_bow():
    assert MOUNT.bearing_grads(200) == 0 and MOUNT.bearing_grads(100) == 300
    assert SonarMount(0, False, 3, 0).bearing_grads(100) == 300
    state = MissionState(SonarMount(0, True, 3, 0))
    (ping,) = state.feed("PING_DATA", ping_frame(100), 1.0)
    assert ping["prefix"] == "(none)" and ping["bearing"] == 100
