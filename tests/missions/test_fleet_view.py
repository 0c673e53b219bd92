"""The shoreside's page shows every vehicle of a fleet: a shoreside and two vehicles from the
fleet templates (MOOSDB, pShare, pNodeReporter each), ``auvplume view`` on the shoreside, read
in the real browser (the system's Chromium and chromedriver; skipped without them) and over its
WebSocket."""
from __future__ import annotations

import re
import shutil
import sys
import time

import pytest

from auvplume.fleet import expand_fleet, free_udp_port, plan_fleet
from auvplume.moos.launcher import free_port
from auvplume.testing import Watcher, auvplume_command, run_process, wait_for_port

pytestmark = pytest.mark.slow


@pytest.fixture
def browser():
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed: pip install -e '.[test]'")
    from selenium.webdriver.chrome.service import Service

    binary = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_path = shutil.which("chromedriver")
    if not binary or not driver_path:
        pytest.skip("needs chromium and chromedriver (apt-get install chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1300"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    yield driver
    driver.quit()


def wait_until(driver, script: str, timeout: float = 30.0):
    deadline = time.monotonic() + timeout
    while True:
        value = driver.execute_script("return " + script)
        if value:
            return value
        if time.monotonic() > deadline:
            legend = driver.execute_script("return document.getElementById('map-legend').textContent")
            raise TimeoutError(f"{script} stayed false; legend: {legend}")
        time.sleep(0.3)


def launch(mission, only):
    return run_process([sys.executable, "-m", "auvplume", "launch", mission, only, "--exit-with-parent"])


def test_the_shoreside_page_shows_every_vehicle(tmp_path, browser):
    plans = plan_fleet(2, ports="free")
    shore_port, shore_pshare = free_port(), free_udp_port()
    shore, alpha, bravo = expand_fleet(tmp_path, plans, {"WARP": "1", "LOG_DIR": str(tmp_path)}, shore_port,
                                       shore_pshare)
    for vehicle in (alpha, bravo):   # no NOHELM-<s> while the test drives the other vehicle
        vehicle.write_text(vehicle.read_text().replace("  vessel_type     = UUV", "  vessel_type     = UUV\n  nohelm_threshold = 1e6"))
    view_cmd = auvplume_command("view", shore, "--http-port", 0, "--lifetime", 300)
    with launch(shore, "MOOSDB,pShare"), launch(alpha, "MOOSDB,pShare,pNodeReporter"), \
            launch(bravo, "MOOSDB,pShare,pNodeReporter"):
        for port in (shore_port, plans[0].moos_port, plans[1].moos_port):
            wait_for_port(port, timeout=30)
        with run_process(view_cmd) as view, Watcher(plans[0].moos_port, ["PSHARE_STATUS"], "uSimAUV") as a, \
                Watcher(plans[1].moos_port, ["PSHARE_STATUS"], "uSimAUV") as b:
            url = re.search(r"serving (http://\S+)", view.wait_for_output("serving http://", timeout=60)).group(1)
            browser.get(url)
            for w, (x, survey) in ((a, (10.0, "30,20 : 30,20")), (b, (90.0, "100,40 : 100,40"))):
                w.wait_for("PSHARE_STATUS", timeout=30)
                w.notify("NAV_HEADING", 45.0)
                w.notify("MODE", "ACTIVE:SEARCH:SEARCH_WAYPOINT")
                for step in range(5):
                    w.notify("IVPHELM_STATE", "DRIVE")
                    w.notify("IVPHELM_SUMMARY", "iter=1,modes=MODE@ACTIVE:SEARCH:SEARCH_WAYPOINT")
                    w.notify("NAV_X", x + 2 * step)
                    w.notify("NAV_Y", -5.0 + step)
                    time.sleep(0.6)
                w.notify("SURVEY_UPDATES", f"polygon = {survey}")
                w.notify("UVILUX_PAH_FLUORESCENCE", 2.5)
            names = wait_until(browser, "Array.from(document.querySelectorAll('#layer-nodes path.node'))"
                                        ".map(p => p.dataset.name).sort().join(',') === 'alpha,bravo' && 'ok'")
            assert names == "ok"
            legend = wait_until(browser, "document.getElementById('map-legend').textContent.includes('bravo ACTIVE') "
                                         "&& document.getElementById('map-legend').textContent")
            assert "alpha ACTIVE:SEARCH:SEARCH_WAYPOINT" in legend
            labels = wait_until(browser, "Array.from(document.querySelectorAll('#layer-survey text'))"
                                         ".map(t => t.textContent).sort().join('|').includes('(bravo)') && "
                                         "Array.from(document.querySelectorAll('#layer-survey text')).map(t => t.textContent).sort().join('|')")
            assert labels == "survey 1 (alpha)|survey 1 (bravo)"
            tracks = browser.execute_script("return Array.from(document.querySelectorAll('#layer-nodes polyline'))"
                                            ".map(p => p.getAttribute('points').split(' ').length)")
            assert len(tracks) == 2 and min(tracks) >= 3
            # each vehicle's PAH reading is drawn where that vehicle's NODE_REPORT put it
            wait_until(browser, "document.querySelectorAll('#layer-pah circle').length === 2")
