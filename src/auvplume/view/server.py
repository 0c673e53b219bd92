"""The page's web server (aiohttp): the static page, a WebSocket of events, the log's sonar.

One asyncio loop owns the ``MissionState``: mail from the MOOS client thread is handed over with
``call_soon_threadsafe`` and fed in arrival order, so a page that connects gets the snapshot and
then exactly the events that followed it. Events go out in batches every ``FLUSH_PERIOD``
seconds (the page is at most that much behind the DB plus the network).

WebSocket messages (JSON text): ``{"k": "hello", "mode": "live"|"log", "mount": {...},
"source": "...", "span": [t0, t1], "flags": [...], ...}`` first, then ``{"k": "batch", "events": [...]}``; and
``{"k": "db", "connected": bool}`` when the MOOS connection changes.
"""
from __future__ import annotations

import asyncio
import json
import math
import socket
from importlib import resources

from aiohttp import WSMsgType, web

from auvplume.view.state import APP_SUFFIXES, FLAGS, STALE_APPCAST_S, MissionState, Timeline, mount_json

FLUSH_PERIOD = 0.1       # seconds between batches to the pages
MAX_QUEUED_BATCHES = 600  # a page this far behind is disconnected (it reloads and gets a snapshot)
STATIC_DIR = resources.files("auvplume.view") / "static"


def encode(message: dict) -> str:
    """JSON the page can parse: NaN and infinities (which JSON has not) become null."""
    try:
        return json.dumps(message, allow_nan=False, separators=(",", ":"))
    except ValueError:
        return json.dumps(_without_nan(message), allow_nan=False, separators=(",", ":"))


def _without_nan(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _without_nan(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_without_nan(v) for v in value]
    return value


class ViewServer:
    """Serves one mission: live (``ingest`` mail into ``state``) or a finished ``timeline``."""

    def __init__(self, state: MissionState, source: str, timeline: Timeline | None = None,
                 survey_width: float = 40.0):
        self.state = state
        self.survey_width = survey_width
        self.source = source
        self.timeline = timeline
        self.connected = timeline is not None
        self.loop: asyncio.AbstractEventLoop | None = None
        self._pending: list[dict] = []
        self._pages: dict[web.WebSocketResponse, asyncio.Queue] = {}
        self.app = web.Application()
        self.app.router.add_get("/", self._index)
        self.app.router.add_get("/ws", self._websocket)
        self.app.router.add_get("/api/sonar", self._sonar)
        self.app.router.add_static("/static/", str(STATIC_DIR), follow_symlinks=False)
        self.app.on_shutdown.append(self._close_pages)

    # -- from the MOOS thread ------------------------------------------------------------------

    def post_mail(self, mail: list[tuple]) -> None:
        """Thread-safe: ``(name, value, time, source)`` tuples to feed, in order."""
        if self.loop is not None:
            self.loop.call_soon_threadsafe(self._ingest, mail)

    def post_connected(self, connected: bool) -> None:
        if self.loop is not None:
            self.loop.call_soon_threadsafe(self._set_connected, connected)

    def _ingest(self, mail: list[tuple]) -> None:
        for name, value, time, source in mail:
            self._pending.extend(self.state.feed(name, value, time, source))

    def _set_connected(self, connected: bool) -> None:
        self.connected = connected
        self._send_all(encode({"k": "db", "connected": connected}))

    # -- to the pages ---------------------------------------------------------------------------

    def hello(self) -> dict:
        mode = "live" if self.timeline is None else "log"
        span = list(self.timeline.span) if self.timeline is not None else None
        return {"k": "hello", "mode": mode, "source": self.source, "mount": mount_json(self.state.sonar),
                "span": span, "connected": self.connected, "flags": FLAGS, "app_suffixes": APP_SUFFIXES,
                "survey_width": self.survey_width, "stale_appcast_s": STALE_APPCAST_S}

    async def flush_forever(self) -> None:
        while True:
            await asyncio.sleep(FLUSH_PERIOD)
            if self._pending:
                batch, self._pending = self._pending, []
                self._send_all(encode({"k": "batch", "events": batch}))

    def _send_all(self, text: str) -> None:
        for page, queue in list(self._pages.items()):
            if queue.qsize() >= MAX_QUEUED_BATCHES:
                self._pages.pop(page, None)
                asyncio.ensure_future(page.close(message=b"too far behind"))
            else:
                queue.put_nowait(text)

    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(str(STATIC_DIR / "index.html"))

    async def _sonar(self, request: web.Request) -> web.Response:
        if self.timeline is None:
            beams = sorted(self.state.beams.values(), key=lambda e: e["t"])
        else:
            try:
                time = float(request.query.get("t", "inf"))
            except ValueError:
                raise web.HTTPBadRequest(text="t must be a number") from None
            beams = self.timeline.sonar_at(time)
        return web.Response(text=encode({"k": "batch", "events": beams}), content_type="application/json")

    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        page = web.WebSocketResponse(heartbeat=10.0, max_msg_size=4096)
        await page.prepare(request)
        queue: asyncio.Queue = asyncio.Queue()
        queue.put_nowait(encode(self.hello()))
        snapshot = self.state.history if self.timeline is not None else self.state.snapshot()
        queue.put_nowait(encode({"k": "batch", "events": snapshot}))
        self._pages[page] = queue
        sender = asyncio.ensure_future(self._send(page, queue))
        try:
            async for message in page:  # the page says nothing we act on; this waits for the close
                if message.type == WSMsgType.ERROR:
                    break
        finally:
            self._pages.pop(page, None)
            sender.cancel()
        return page

    async def _send(self, page: web.WebSocketResponse, queue: asyncio.Queue) -> None:
        try:
            while not page.closed:
                await page.send_str(await queue.get())
        except (ConnectionError, RuntimeError):
            pass

    async def _close_pages(self, app: web.Application) -> None:
        for page in list(self._pages):
            await page.close()


def bind(host: str, port: int) -> socket.socket:
    """A listening socket (port 0: any free one), so the URL printed is the real one."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(64)
    sock.setblocking(False)
    return sock


async def serve(server: ViewServer, sock: socket.socket, lifetime: float | None = None,
                started=lambda: None) -> None:
    """Run until cancelled (or ``lifetime`` seconds)."""
    server.loop = asyncio.get_running_loop()
    runner = web.AppRunner(server.app, access_log=None)
    await runner.setup()
    await web.SockSite(runner, sock).start()
    flusher = asyncio.ensure_future(server.flush_forever())
    started()
    try:
        if lifetime is None:
            await asyncio.Event().wait()
        else:
            await asyncio.sleep(lifetime)
    finally:
        flusher.cancel()
        await runner.cleanup()
