"""``auvplume demo --view``: the simulated mission on the live page, watched in a real browser."""
from __future__ import annotations

import os
import re
import signal
import time

import pytest

from auvplume.testing import auvplume_command, run_process

pytestmark = [pytest.mark.slow, pytest.mark.long, pytest.mark.timeout(420)]   # the whole demo: -m long


def test_demo_view_shows_the_whole_mission(browser, wait_until, tmp_path):
    env = dict(os.environ, BROWSER="true")  # --open's browser: a no-op here, Selenium's is ours
    cmd = auvplume_command("demo", "--view", "--view-port", 0, "--out", tmp_path / "demo", "--quiet")
    with run_process(cmd, log_path=tmp_path / "demo.log", env=env, grace=20) as demo:
        out = demo.wait_for_output("serving http://", timeout=60)
        url = re.search(r"serving (http://\S+)", out).group(1)
        browser.get(url)
        # mid-mission: the sonar fan fills beam by beam, the vehicle moves, MODE and the apps show
        wait_until(browser, "Number(document.getElementById('sonar').dataset.beams) > 20", 120, "sonar beams")
        wait_until(browser, "document.getElementById('mode').textContent.startsWith('ACTIVE')", 60, "an ACTIVE MODE")
        wait_until(browser, "document.getElementById('track').points.length > 20", 60, "a track")
        wait_until(browser, "document.querySelector('#apps .app')", 60, "the apps' states")
        browser.save_screenshot(str(tmp_path / "view_demo_search.png"))
        # the end: what the demo's own summary says, the page shows
        summary = demo.wait_for_output("sample waypoint error:", timeout=300)
        listed = re.search(r"survey waypoints: +(.*?)  \(from", summary)
        survey = [tuple(map(float, p.split(","))) for p in listed.group(1).split(" : ")] if listed else []
        sample = re.search(r"sample waypoint: +(-?[\d.]+), (-?[\d.]+)", summary)
        wait_until(browser, f"document.querySelectorAll('#layer-survey circle.survey-waypoint').length === {len(survey)}",
                   30, "the survey waypoints")
        if sample:  # the map is saved when the survey completes, just before the sample waypoint
            wait_until(browser, "document.querySelector('#layer-sample path')", 30, "the sample waypoint")
            wait_until(browser, "document.querySelector('#layer-probmap rect')", 30, "pProbMapper's map")
        time.sleep(1.0)
        shown = browser.execute_script("""return {
            survey: [...document.querySelectorAll('#layer-survey circle.survey-waypoint')].map(
                (c) => [Number(c.dataset.x), Number(c.dataset.y)]),
            sample: [...document.querySelectorAll('#layer-sample path')].map((c) => [Number(c.dataset.x), Number(c.dataset.y)]),
            detections: document.querySelectorAll('#layer-detections circle').length,
            pah: document.querySelectorAll('#layer-pah circle').length,
            cells: document.querySelectorAll('#layer-probmap rect').length,
            track: document.getElementById('track').points.length,
            flags: document.querySelectorAll('#timeline text.name').length,
            bad: document.querySelectorAll('#bad li').length};""")
        browser.set_window_size(1400, 1900)  # the whole page, apps included
        wait_until(browser, "document.body.dataset.rendered", 5)
        browser.save_screenshot(str(tmp_path / "view_demo_end.png"))
        print(f"shown: {shown}; screenshots in {tmp_path}")
        flat = lambda points: [v for point in points for v in point]  # noqa: E731
        assert len(shown["survey"]) == len(survey) and flat(shown["survey"]) == pytest.approx(flat(survey), abs=0.06)
        if sample:
            assert flat(shown["sample"]) == pytest.approx([float(sample[1]), float(sample[2])], abs=0.06)
            assert shown["cells"] > 10
        else:
            assert shown["sample"] == []
            assert "sample waypoint: none yet" in browser.find_element("id", "map-legend").text
        assert shown["detections"] > 0 and shown["pah"] > 50 and shown["track"] > 100 and shown["flags"] > 10
        assert shown["bad"] == 0
        assert "RETURN" in browser.find_element("id", "mode").text or "INACTIVE" in browser.find_element("id", "mode").text
        demo.signal(signal.SIGINT)
        assert demo.wait(30) == 0
