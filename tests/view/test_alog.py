"""``auvplume view --alog``: a finished mission, logged by ``auvplume log``, without a MOOSDB."""
from __future__ import annotations

import json
import re
import time
import urllib.error
import urllib.request

import pytest

from auvplume.testing import auvplume_command, run_process
from auvplume.view.scripted import DETECTION, MODE

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]


def _wait_for_text(path_glob, folder, text: str, timeout: float, poke=lambda: None) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if any(text in p.read_text(errors="replace") for p in folder.rglob(path_glob)):
            return
        poke()
        time.sleep(0.2)
    raise TimeoutError(f"{text!r} never reached the log in {folder}")


@pytest.fixture
def logged_mission(moosdb, scripted, tmp_path):
    """The scripted mission flown into a MOOSDB and logged by pLogger; the .alog's path."""
    logs = tmp_path / "logs"
    cmd = auvplume_command("log", "--port", moosdb.port, "--wildcard", "--path", logs,
                           "--file", "scripted", "--no-timestamp")
    with run_process(cmd, log_path=tmp_path / "logger.log", grace=10):
        # once a marker is in the log, pLogger has everything published after it
        _wait_for_text("*.alog", logs, "LOG_STARTED", 20, lambda: scripted.watcher.notify("LOG_STARTED", 1.0))
        scripted.watcher.notify("MODE", "ACTIVE:SEARCH")
        scripted.mission()
        _wait_for_text("*.alog", logs, "PROB_MAP_FILE", 20)
    (alog,) = logs.rglob("scripted.alog")
    return alog


@pytest.fixture
def log_view(logged_mission, tmp_path):
    cmd = auvplume_command("view", "--alog", logged_mission, "--http-port", 0, "--lifetime", 600)
    with run_process(cmd, log_path=tmp_path / "view.log") as proc:
        out = proc.wait_for_output("serving http://", timeout=60)
        yield re.search(r"serving (http://\S+)", out).group(1), proc


def get_json(url: str):
    return json.loads(urllib.request.urlopen(url, timeout=10).read())


def test_a_log_is_served_whole_with_its_sonar_at_any_time(log_view, page_stream):
    url, proc = log_view
    assert "showing log" in proc.output()
    stream = page_stream(url)
    stream.wait_for(lambda e: e["k"] == "probmap")
    hello = stream.messages[0]
    assert hello["k"] == "hello" and hello["mode"] == "log" and hello["connected"]
    t0, t1 = hello["span"]
    assert t1 > t0
    kinds = {e["k"] for e in stream.events}
    assert {"nav", "clusters", "survey", "sample", "var", "pah", "probmap", "appcast"} <= kinds
    assert "ping" not in kinds                       # the sonar is asked for by time
    clusters = next(e for e in stream.events if e["k"] == "clusters")
    assert clusters["list"] == [list(DETECTION)]
    modes = [e["value"] for e in stream.events if e["k"] == "var" and e["name"] == "MODE"]
    assert modes[0] == "ACTIVE:SEARCH" and modes[-1] == MODE
    at_end = get_json(url + f"api/sonar?t={t1}")["events"]
    assert len(at_end) == 51 and {b["bearing"] for b in at_end} == set(range(350, 400, 2)) | set(range(0, 51, 2))
    first_ping = min(b["t"] for b in at_end)
    assert get_json(url + f"api/sonar?t={first_ping - 0.001}")["events"] == []
    assert len(get_json(url + f"api/sonar?t={first_ping}")["events"]) == 1
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(url + "api/sonar?t=soon", timeout=10)
    assert refused.value.code == 400


def test_the_slider_replays_the_log_in_the_browser(log_view, browser, wait_until, tmp_path):
    url, _ = log_view
    browser.get(url)
    wait_until(browser, "document.querySelector('#layer-detections circle.detection')", what="the logged detection")
    assert browser.find_element("id", "slider-bar").is_displayed()
    assert browser.find_element("id", "db").text == "finished log"
    wait_until(browser, "document.getElementById('sonar').dataset.beams === '51'", what="the last sweep")
    assert browser.find_element("id", "mode").text == MODE
    browser.save_screenshot(str(tmp_path / "view_log_end.png"))
    browser.execute_script("const s = document.getElementById('slider'); s.value = 0;"
                           "s.dispatchEvent(new Event('input'));")
    wait_until(browser, "!document.querySelector('#layer-detections circle.detection')", what="no detection at t0")
    assert browser.find_element("id", "mode").text in ("ACTIVE:SEARCH", "— (no MODE yet)")
    browser.save_screenshot(str(tmp_path / "view_log_start.png"))
