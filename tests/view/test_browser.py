"""The page in a real browser: headless Chromium (Debian's package) driven by Selenium.

The ``browser`` fixture (conftest.py) is the system's Chromium and chromedriver, given to
Selenium by path so that its manager never downloads anything. Each test saves a screenshot in
its tmp directory.
"""
from __future__ import annotations

import time

import pytest

from auvplume.view.scripted import DETECTION, MODE, SAMPLE, SONAR_PREFIX, SURVEY

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]


def screen_position(driver, selector: str) -> dict:
    """Where an SVG element's centre is on screen, and where the map's own transform puts
    its data-x/data-y (local metres: east, north)."""
    return driver.execute_script("""
        const e = document.querySelector(arguments[0]), map = document.getElementById('map');
        const box = e.getBoundingClientRect(), ctm = map.getScreenCTM();
        const x = Number(e.dataset.x), y = Number(e.dataset.y);
        return {cx: box.left + box.width / 2, cy: box.top + box.height / 2,
                ex: ctm.a * x + ctm.e, ey: ctm.d * -y + ctm.f, svgX: Number(e.getAttribute('cx')),
                svgY: Number(e.getAttribute('cy'))};""", selector)


def canvas_pixel(driver, x: int, y: int) -> list[int]:
    return driver.execute_script(
        "return Array.from(document.getElementById('sonar-image').getContext('2d')"
        ".getImageData(arguments[0], arguments[1], 1, 1).data);", x, y)


def test_page_shows_the_scripted_mission_live(view, scripted, browser, wait_until, tmp_path):
    url, proc = view
    browser.get(url)
    wait_until(browser, "document.getElementById('db').textContent === 'MOOSDB connected'", what="the DB connected")
    assert "No sonar pings yet" in browser.find_element("id", "sonar-empty").text
    assert browser.find_element("id", "sonar-empty").is_displayed()
    assert browser.find_element("id", "map-empty").is_displayed()
    scripted.mission()

    # the detection, at its place on the map
    wait_until(browser, "document.querySelector('#layer-detections circle.detection')", what="a detection")
    wait_until(browser, "document.querySelector('#layer-probmap rect')", what="the probability map")
    time.sleep(0.5)  # the last batch drawn
    position = screen_position(browser, "#layer-detections circle.detection")
    assert (position["svgX"], position["svgY"]) == (DETECTION[0], -DETECTION[1])
    assert position["cx"] == pytest.approx(position["ex"], abs=1.0)
    assert position["cy"] == pytest.approx(position["ey"], abs=1.0)
    confirmed = screen_position(browser, "#layer-confirmed circle.confirmed")
    assert (confirmed["cx"], confirmed["cy"]) == (position["cx"], position["cy"])
    survey = screen_position(browser, "#layer-survey circle.survey-waypoint")
    assert (survey["svgX"], survey["svgY"]) == (SURVEY[0][0], -SURVEY[0][1])
    sample = browser.execute_script("return document.querySelector('#layer-sample path').dataset")
    assert (float(sample["x"]), float(sample["y"])) == SAMPLE
    # north up, east right: the detection east of the track's start and north of the second survey waypoint's south
    start = browser.execute_script(
        "const p = document.getElementById('track').points; return [p.length, p[0].x, p[0].y];")
    assert start[0] >= 20 and (start[1], start[2]) == (20.0, -17.0)

    # MODE
    assert browser.find_element("id", "mode").text == MODE
    # the sonar fan: beams drawn, the echo bright ahead at half range, nothing astern
    beams = int(browser.find_element("id", "sonar").get_attribute("data-beams"))
    assert beams == 51
    assert "PING360_PING_DATA: 51 beams" in browser.find_element("id", "sonar-info").text
    echo = canvas_pixel(browser, 210, 210 - 100)
    background = canvas_pixel(browser, 210 + 70, 210 - 70)     # bearing 50 gradians, in the sector
    astern = canvas_pixel(browser, 210, 210 + 100)
    assert sum(echo[:3]) > 400 and echo[3] == 255
    assert sum(background[:3]) < 120 and background[3] == 255
    assert astern[:3] == [18, 18, 18]                             # no beam there: the dark disc
    rings = browser.find_elements("css selector", "#sonar-overlay circle.ring")
    assert len(rings) == 4
    cluster = browser.find_element("css selector", "#sonar-overlay circle.cluster")
    assert float(cluster.get_attribute("cy")) == pytest.approx(-3.1 * 200 / 6.24, abs=1.0)
    assert float(cluster.get_attribute("cx")) == pytest.approx(-0.3 * 200 / 6.24, abs=1.0)

    # mission timeline and the apps, the run warning in red
    labels = [t.text for t in browser.find_elements("css selector", "#timeline text.name")]
    assert labels[0] == "MODE" and {"DEPLOY", "SEARCH_COMPLETE", "SURVEY_REQ"} <= set(labels)
    warning = browser.find_element("css selector", ".app .run-warning")
    assert warning.text == "2× bad PAH value 'x'" and warning.value_of_css_property("color") == "rgba(208, 2, 27, 1)"
    status = browser.find_element("xpath", "//td[text()='PROCESSING_ERROR']")
    assert "warn" in status.get_attribute("class")
    assert browser.find_element("css selector", f".app[data-group='{SONAR_PREFIX}']").is_displayed()
    assert not browser.find_element("id", "map-empty").is_displayed()
    shot = tmp_path / "view_scripted.png"
    browser.save_screenshot(str(shot))
    assert shot.stat().st_size > 10_000
    print(f"screenshot: {shot}")
    assert proc.alive()


def test_malformed_values_are_listed_on_the_page_as_text(view, scripted, browser, wait_until, tmp_path):
    url, _ = view
    browser.get(url)
    wait_until(browser, "document.getElementById('db').textContent === 'MOOSDB connected'")
    scripted.watcher.notify("MODE", "<img src=x onerror=document.title='owned'>")
    scripted.watcher.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "1,2:<b>3</b>")
    scripted.watcher.notify(f"{SONAR_PREFIX}_PING_DATA", b"BR not a ping")
    wait_until(browser, "document.querySelectorAll('#bad li').length >= 2", what="the malformed values")
    items = [li.text for li in browser.find_elements("css selector", "#bad li")]
    assert any("PLUME_DETECTOR_CLUSTER_CENTERS_LIST = 1,2:<b>3</b>" in text for text in items)
    assert any(f"{SONAR_PREFIX}_PING_DATA = <binary, 13 bytes>" in text for text in items)
    assert browser.find_element("id", "mode").text == "<img src=x onerror=document.title='owned'>"
    assert browser.title == "auvplume view" and not browser.find_elements("css selector", "#bad b, header img")
    browser.save_screenshot(str(tmp_path / "view_malformed.png"))
