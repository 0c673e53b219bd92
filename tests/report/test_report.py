"""``auvplume report``: one self-contained, byte-stable HTML file that tells the scripted dive
(``auvplume.report.scripted``) as its log has it, with the apps summarised at the end."""
from __future__ import annotations

import math
import re
import subprocess
from html.parser import HTMLParser

import pytest
from pyproj import Geod

from auvplume.testing import run_cli
from auvplume.report import scripted
from auvplume.report.scripted import write_dive_log


class Elements(HTMLParser):
    """Every start tag with its attributes, and the page's text."""

    def __init__(self, text: str):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)

    def all(self, tag: str, **attrs) -> list[dict]:
        return [a for t, a in self.tags if t == tag and all(a.get(k) == v for k, v in attrs.items())]

    @property
    def plain(self) -> str:
        return re.sub(r"\s+", " ", " ".join(self.text))


def report(*args) -> subprocess.CompletedProcess:
    """``auvplume report ARGS`` in this process: (returncode, stdout, stderr)."""
    return run_cli("report", *args)


@pytest.fixture(scope="module")
def dive_report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dive")
    alog = write_dive_log(folder)
    done = report(alog, "-o", folder / "report.html")
    assert done.returncode == 0, done.stderr
    return alog, (folder / "report.html").read_text(encoding="utf-8")


@pytest.mark.slow
def test_the_report_is_one_file_with_everything_inline_and_the_same_bytes_each_time(dive_report, tmp_path):
    alog, text = dive_report
    page = Elements(text)
    assert not page.all("script") and not page.all("link") and not page.all("iframe")
    references = [a[k] for _, a in page.tags for k in ("src", "href") if k in a]
    assert references and all(ref.startswith("data:image/png;base64,") for ref in references)
    assert not re.search(r"https?://(?!www\.w3\.org/2000/svg)", text)      # nothing to fetch
    assert len(page.all("section")) == 6
    again = report(alog, "-o", tmp_path / "again.html")
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "again.html").read_text(encoding="utf-8") == text


def test_the_summary_has_the_answer_in_local_metres_and_lat_long(dive_report):
    _, text = dive_report
    plain = Elements(text).plain
    sx, sy = scripted.SAMPLE
    assert f"x {sx:.2f} m, y {sy:.2f} m" in plain
    assert f"90 % of the source's posterior within {scripted.SAMPLE_RADIUS:.2f} m" in plain
    # the lat/long printed is where the local offset lands, by the geodesic from the origin
    lat, lon = map(float, re.search(r"([0-9.]+)° N, ([0-9.]+)° W", plain).groups())
    lon_expected, lat_expected, _ = Geod(ellps="WGS84").fwd(scripted.ORIGIN[1], scripted.ORIGIN[0],
                                                            math.degrees(math.atan2(sx, sy)), math.hypot(sx, sy))
    assert (lat, -lon) == pytest.approx((lat_expected, lon_expected), abs=2e-6)
    assert "started 2026-01-01 12:00:00 UTC" in plain
    assert "duration 2:20 mission time" in plain
    assert "modes flown SEARCH_WAYPOINT → SURVEY_LAWNMOWER → SAMPLE_WAYPOINT → RETURN" in plain
    assert "mission complete yes, at 2:20" in plain
    assert f"51 pings; {scripted.SCANS} sweeps processed; 1 clusters in 1 sweeps" in plain
    assert "confirmed plumes 1: (22.12, 10.00) m, r 0.80 m" in plain
    assert f"PAH readings {scripted.PAH_READINGS}; highest 2.800" in plain
    assert "return requested at 2:09 by pHelmIvP" in plain
    assert f"2 run warnings in the apps' last appcasts; {scripted.BAD_VALUES} values that could not be read" in plain


def test_the_map_sweeps_and_timeline_draw_what_the_log_holds(dive_report):
    _, text = dive_report
    page = Elements(text)
    assert len(page.all("circle", **{"class": "detection"})) == 2          # the map and the zoom
    assert len(page.all("circle", **{"class": "confirmed"})) == 2
    assert len(page.all("circle", **{"class": "sample-region"})) == 2
    # the sweep's cluster is drawn where the echo is: 3.12 m ahead of the sonar, on the bow
    (cluster,) = page.all("circle", **{"class": "cluster"})
    ring = max(float(c["r"]) for c in page.all("circle") if c.get("stroke-dasharray") == "3 3")
    centre = 140.0
    assert float(cluster["cx"]) == pytest.approx(centre, abs=1.0)
    assert (centre - float(cluster["cy"])) / ring * 6.24 == pytest.approx(3.12, abs=0.1)
    assert "PAH readings, 1.00 (purple) to 2.80 (yellow)" in Elements(text).plain     # readings 1.0 .. 2.8
    titles = re.findall(r"<title>([^<]*)</title>", text)
    assert "1:00 MODE = ACTIVE:SURVEY:SURVEY_LAWNMOWER" in titles
    assert "0:59 SEARCH_COMPLETE = true" in titles


def test_apps_are_summarised_from_their_status_at_the_end_not_a_start_of_dive_appcast(dive_report):
    _, text = dive_report
    plain = Elements(text).plain
    detector = plain[plain.index("pPlumeDetector status at the end"):plain.index("pProbMapper status")]
    assert f"PLUME_DETECTOR_NUM_SCANS {scripted.SCANS} 0:35" in detector    # the last count, not "Scans: 0"
    assert "last heard at 0:50" in detector
    assert "last appcast at 0:03 (iteration 1)" in detector
    assert "0:47 before the app's last post" in detector
    assert f"2× {scripted.RUN_WARNING}" in detector
    # a value that could not be read is listed as it came, as text
    assert "1,2:<b>3</b>" in plain and "<b>3</b>" not in text
    assert "UVILUX_PAH_FLUORESCENCE = nan — UVILUX_PAH_FLUORESCENCE is not finite" in plain


@pytest.mark.slow
def test_a_log_without_its_mission_file_still_reports_without_lat_long(tmp_path):
    alog = write_dive_log(tmp_path)
    (alog.parent / "dive._moos").unlink()
    with open(alog, "a") as log:
        log.write("141.00000 TWO_FIELDS\n")              # a line cut short
    done = report(alog, "-o", tmp_path / "r.html")
    assert done.returncode == 0, done.stderr
    assert "1 malformed line(s) skipped" in done.stderr
    plain = Elements((tmp_path / "r.html").read_text(encoding="utf-8")).plain
    assert "lat/long unknown (no LatOrigin/LongOrigin)" in plain
    assert "(1 malformed lines skipped)" in plain
    missing = report(tmp_path / "absent.alog")
    assert missing.returncode == 1 and "absent.alog" in missing.stderr
