"""After the dive, in a real browser (headless Chromium, the ``browser`` fixture): the report of
the scripted dive (``auvplume.report.scripted``) opened from its file with every panel drawn, in
print layout too; and ``auvplume view --alog`` saying how old each app's appcast is."""
from __future__ import annotations

import base64
import re
import subprocess
import sys

import pytest

from auvplume.report import scripted
from auvplume.report.scripted import write_dive_log
from auvplume.testing import auvplume_command, run_process

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]


@pytest.fixture
def dive_log(tmp_path):
    return write_dive_log(tmp_path)


def test_the_report_opens_with_every_panel_drawn_and_prints(dive_log, browser, wait_until, tmp_path):
    out = tmp_path / "report.html"
    done = subprocess.run([sys.executable, "-m", "auvplume", "report", str(dive_log), "-o", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    browser.get(out.as_uri())
    wait_until(browser, "document.readyState === 'complete'", what="the report loaded")
    sections = browser.execute_script("""
        return Array.from(document.querySelectorAll('section')).map((s) => {
          const box = s.getBoundingClientRect();
          return [s.id, Math.round(box.width), Math.round(box.height)];
        });""")
    assert [s[0] for s in sections] == ["summary", "timeline", "map", "sweeps", "probmap", "apps"]
    assert all(width > 600 and height > 80 for _, width, height in sections), sections
    # every picture decoded: the inline PNGs in <img> and in the SVGs' <image>
    images = browser.execute_script("""
        return [Array.from(document.images).map((i) => i.complete && i.naturalWidth > 0),
                Array.from(document.querySelectorAll('svg image')).map((i) => i.getBBox().width)];""")
    assert images[0] == [True]
    assert len(images[1]) == 3 and all(width > 20 for width in images[1])   # 2 maps' shading, 1 sweep
    # the zoomed map draws the sample's 90 % circle at its radius, by its own scale bar
    bar, radius = browser.execute_script("""
        const svg = document.querySelectorAll('#map svg')[1];
        const bar = Array.from(svg.querySelectorAll('path')).map((p) => p.getAttribute('d'))
          .find((d) => /^M[0-9.]+,[0-9.]+V[0-9.]+H[0-9.]+V/.test(d));
        const label = Array.from(svg.querySelectorAll('text')).map((t) => t.textContent).find((t) => / m$/.test(t));
        return [[bar, label], Number(svg.querySelector('circle.sample-region').getAttribute('r'))];""")
    start, end = (float(v) for v in re.match(r"M([0-9.]+),[0-9.]+V[0-9.]+H([0-9.]+)V", bar[0]).groups())
    metres_per_px = float(bar[1].split()[0]) / (end - start)
    assert radius * metres_per_px == pytest.approx(scripted.SAMPLE_RADIUS, rel=0.01)
    text = browser.find_element("id", "summary").text
    assert f"x {scripted.SAMPLE[0]:.2f} m, y {scripted.SAMPLE[1]:.2f} m" in text
    assert browser.find_element("css selector", "#apps .warn").text.startswith("last appcast at 0:03")
    browser.save_screenshot(str(tmp_path / "report_screen.png"))

    # printed: A4, the same content, on a few pages
    browser.execute_cdp_cmd("Emulation.setEmulatedMedia", {"media": "print"})
    assert browser.execute_script("return getComputedStyle(document.querySelector('main')).paddingTop") == "0px"
    shot = tmp_path / "report_print.png"
    browser.save_screenshot(str(shot))
    assert shot.stat().st_size > 20_000
    pdf = base64.b64decode(browser.execute_cdp_cmd("Page.printToPDF", {
        "printBackground": True, "paperWidth": 8.27, "paperHeight": 11.69})["data"])
    (tmp_path / "report.pdf").write_bytes(pdf)
    pages = len(re.findall(rb"/Type\s*/Page[^s]", pdf))
    assert 2 <= pages <= 8, pages
    print(f"screenshots: {tmp_path / 'report_screen.png'} {shot}; {pages} printed pages")


def test_the_page_over_a_log_says_how_old_each_appcast_is(dive_log, browser, wait_until, tmp_path):
    cmd = auvplume_command("view", "--alog", dive_log, "--http-port", 0, "--lifetime", 300)
    with run_process(cmd, log_path=tmp_path / "view.log") as proc:
        url = re.search(r"serving (http://\S+)", proc.wait_for_output("serving http://", timeout=60)).group(1)
        browser.get(url)
        wait_until(browser, "document.querySelector('.app[data-proc=\"pPlumeDetector\"] .appcast-age')",
                   what="the appcast's age at the end of the log")
        # one read of the card: the page redraws it as events arrive (an element found before a
        # redraw is stale after it)
        head, age, text = browser.execute_script(
            "const card = document.querySelector('.app[data-proc=\"pPlumeDetector\"]');"
            "return [card.querySelector('.appcast-head').innerText,"
            "        card.querySelector('.appcast-age').innerText, card.innerText];")
        assert "(iter 1, posted at 0:03)" in head
        assert age.startswith("posted 2:17 before 2:20")       # the log ends at 2:20
        assert "PLUME_DETECTOR_STATE_STRING" in text
        browser.save_screenshot(str(tmp_path / "view_appcast_age.png"))
        # early in the log the appcast is fresh: no age is called out
        browser.execute_script("const s = document.getElementById('slider'); s.value = 30;"
                               "s.dispatchEvent(new Event('input'));")
        wait_until(browser, "!document.querySelector('.appcast-age')", what="no stale appcast at 0:04")
        assert proc.alive()
