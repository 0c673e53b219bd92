"""A MOOSDB, ``auvplume view`` on it, the scripted mission publishing into it, a page reader."""
from __future__ import annotations

import asyncio
import json
import re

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
        async def read():
            seen = 0
            while True:
                for event in self.events[seen:]:
                    if predicate(event):
                        return event
                seen = len(self.events)
                message = await self._ws.receive(timeout=timeout)
                if message.type != aiohttp.WSMsgType.TEXT:
                    raise ConnectionError(f"the view's WebSocket ended: {message}")
                self._take(message.data)
        try:
            return self._loop.run_until_complete(asyncio.wait_for(read(), timeout))
        except asyncio.TimeoutError:
            kinds = sorted({(e["k"], e.get("name", "")) for e in self.events})
            raise TimeoutError(f"no matching event within {timeout:g} s; seen: {kinds}") from None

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
