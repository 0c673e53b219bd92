"""A MOOSDB, ``auvplume view`` on it, the scripted mission publishing into it, a page reader,
and a real browser: the system's Chromium and chromedriver (``chromium``/``chromedriver`` on
PATH, or ``AUVPLUME_CHROMIUM``/``AUVPLUME_CHROMEDRIVER``), skipping with how to install them."""
from __future__ import annotations

import asyncio
import json
import os
import re
import shutil
import time

import aiohttp
import pytest

from auvplume.testing import MoosDB, Watcher, auvplume_command, run_process
from auvplume.view.scripted import ScriptedMission


@pytest.fixture
def moosdb(tmp_path):
    with MoosDB(log_path=tmp_path / "moosdb.log") as db:
        yield db


@pytest.fixture
def view(moosdb, tmp_path):
    """``auvplume view`` on the DB, any free HTTP port; yields its base URL."""
    cmd = auvplume_command("view", "--port", moosdb.port, "--http-port", 0, "--lifetime", 600)
    with run_process(cmd, log_path=tmp_path / "view.log") as proc:
        out = proc.wait_for_output("serving http://", timeout=30)
        url = re.search(r"serving (http://\S+)", out).group(1)
        # the view posts APPCAST_REQ after its registration: once the DB has it, the view gets
        # everything published from now on
        probe = Watcher(moosdb.port, subscribe=["APPCAST_REQ"], name="uViewProbe")
        probe.wait_for("APPCAST_REQ", lambda m: m.source == "uAuvplumeView", timeout=20)
        probe.close()
        yield url, proc


@pytest.fixture
def scripted(moosdb, tmp_path):
    watcher = Watcher(moosdb.port, name="uScriptedMission")
    yield ScriptedMission(watcher, tmp_path)
    watcher.close()


class PageStream:
    """The view's WebSocket, read as the page reads it: one JSON message at a time."""

    def __init__(self, url: str):
        self.url = url.rstrip("/") + "/ws"
        self.messages: list[dict] = []
        self.events: list[dict] = []
        self._loop = asyncio.new_event_loop()
        self._session = self._ws = None
        self._loop.run_until_complete(self._open())

    async def _open(self):
        self._session = aiohttp.ClientSession()
        self._ws = await self._session.ws_connect(self.url)

    def _take(self, text: str) -> None:
        message = json.loads(text)  # must be strict JSON: no NaN
        self.messages.append(message)
        if message["k"] == "batch":
            self.events.extend(message["events"])

    def wait_for(self, predicate, timeout: float = 10.0) -> dict:
        """The first event so far or to come that satisfies ``predicate``."""
        return self._wait(self.events, predicate, timeout)

    def wait_for_message(self, predicate, timeout: float = 10.0) -> dict:
        """The first message so far or to come (hello, batch, db) that satisfies ``predicate``."""
        return self._wait(self.messages, predicate, timeout)

    def _wait(self, items: list[dict], predicate, timeout: float) -> dict:
        deadline = time.monotonic() + timeout
        seen = 0
        while True:
            for item in items[seen:]:
                if predicate(item):
                    return item
            seen = len(items)
            left = deadline - time.monotonic()
            try:
                if left <= 0:
                    raise asyncio.TimeoutError
                message = self._loop.run_until_complete(asyncio.wait_for(self._ws.receive(), left))
            except asyncio.TimeoutError:
                kinds = sorted({(e["k"], e.get("name", "")) for e in self.events})
                raise TimeoutError(f"nothing matching within {timeout:g} s; events seen: {kinds}") from None
            if message.type != aiohttp.WSMsgType.TEXT:
                raise ConnectionError(f"the view's WebSocket ended: {message}")
            self._take(message.data)

    def send(self, data) -> None:
        """Send the view something, as a page (or anything else on the network) could."""
        send = self._ws.send_bytes if isinstance(data, bytes) else self._ws.send_str
        self._loop.run_until_complete(send(data))

    def close(self) -> None:
        async def shut():
            await self._ws.close()
            await self._session.close()
        self._loop.run_until_complete(shut())
        self._loop.close()


@pytest.fixture
def page_stream():
    streams = []

    def open_stream(url: str) -> PageStream:
        streams.append(PageStream(url))
        return streams[-1]
    yield open_stream
    for stream in streams:
        stream.close()


INSTALL = ("Chromium is needed for the page's browser tests: on Debian/Ubuntu "
           "'sudo apt-get install chromium chromium-driver' (or set AUVPLUME_CHROMIUM and "
           "AUVPLUME_CHROMEDRIVER to a Chrome/Chromium and its chromedriver)")


def _find(env: str, *names: str) -> str | None:
    return os.environ.get(env) or next((p for p in map(shutil.which, names) if p), None)


@pytest.fixture
def browser():
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed: pip install -e '.[test]'")
    from selenium.webdriver.chrome.service import Service

    binary = _find("AUVPLUME_CHROMIUM", "chromium", "chromium-browser", "google-chrome")
    driver_path = _find("AUVPLUME_CHROMEDRIVER", "chromedriver")
    if not binary or not driver_path:
        pytest.skip(INSTALL)
    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1400,1300", "--hide-scrollbars"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    driver.set_script_timeout(30)
    yield driver
    driver.quit()


def _wait_until(driver, script: str, timeout: float = 15.0, what: str = ""):
    """Poll a JavaScript expression until it is truthy; returns its value."""
    deadline = time.monotonic() + timeout
    from selenium.common.exceptions import TimeoutException

    while True:
        try:
            value = driver.execute_script("return " + script)
        except TimeoutException:  # a page busy past the script timeout on a loaded machine
            value = None
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"the page never showed {what or script}")
        time.sleep(0.1)


@pytest.fixture
def wait_until():
    """``wait_until(driver, js_expression, timeout, what)``: poll until the page makes it true."""
    return _wait_until
