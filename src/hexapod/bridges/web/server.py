"""The phone page's HTTP and WebSocket server: aiohttp on its own thread, with its own event loop.

Routes, every one behind the token (``?token=…``, or the cookie the page
sets from it, or ``Authorization: Bearer …``; anything else gets 401 and
nothing else happens):

* ``GET /`` — the page (`static/index.html`);
* ``GET /static/…`` — its script, style sheet and the vendored joystick
  library, read from the package once at start-up (no CDN: a robot is often
  its own Wi-Fi access point);
* ``GET /ws`` — the WebSocket (`protocol.py`): commands in, status out at
  10 Hz. A handshake whose Origin is another site gets 403.

The control thread is never waited on: commands go through `RemoteTeleop`'s
small lock, the status reads `TelemetryHub.latest()`. A slow page skips
status frames instead of queueing them. aiohttp's access log is off: it
would write the token into the journal.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import mimetypes
import threading
from importlib import resources
from typing import Any
from urllib.parse import urlsplit

from aiohttp import WSMsgType, web

from hexapod.bridges.web.protocol import MAX_MESSAGE, WebClient, WebOperators
from hexapod.control.telemetry import TelemetryHub

__all__ = ["COOKIE", "WebServer", "WebServerError", "load_assets"]

log = logging.getLogger(__name__)

COOKIE = "hexapod_token"
STATUS_HZ = 10.0
_CLOSE_GOING_AWAY = 1001

_UNAUTHORIZED = """<!doctype html><meta charset="utf-8"><meta name="viewport" content="width=device-width">
<title>hexapod: token needed</title>
<body style="font:18px system-ui;background:#111;color:#eee;padding:1.5em">
<h1 style="color:#f66">401 — token needed</h1>
<p>Open the address that <code>hexapod run --web</code> printed, with its <code>?token=…</code>.
<p>The token changes at every start unless <code>[web] token</code> is set in robot.toml.
</body>
"""


class WebServerError(OSError):
    """The server cannot listen (address in use, no such interface, a privileged port)."""


def load_assets() -> dict[str, tuple[bytes, str]]:
    """Every file under the package's static/ folder: path relative to it → (bytes, content type)."""
    assets: dict[str, tuple[bytes, str]] = {}

    def walk(folder, prefix: str) -> None:
        for entry in folder.iterdir():
            if entry.is_dir():
                walk(entry, f"{prefix}{entry.name}/")
            elif entry.is_file():
                kind = mimetypes.guess_type(entry.name)[0] or "application/octet-stream"
                if kind.startswith("text/") or kind.endswith("javascript"):
                    kind += "; charset=utf-8"
                assets[prefix + entry.name] = (entry.read_bytes(), kind)

    walk(resources.files("hexapod.bridges.web") / "static", "")
    return assets


class WebServer:
    """Serve the page and its WebSocket on host:port (port 0: any free port) until `close`.

    operators: what the pages' messages do (`WebOperators`); hub: the control loop's telemetry.
    token: the access token (URL-safe characters).
    """

    def __init__(self, operators: WebOperators, hub: TelemetryHub, *, host: str, port: int, token: str,
                 status_hz: float = STATUS_HZ) -> None:
        self.operators = operators
        self.hub = hub
        self.host = host
        self.port = port
        self._token = token
        self._period = 1.0 / status_hz
        self._assets = load_assets()
        self._sockets: dict[int, tuple[WebClient, web.WebSocketResponse]] = {}
        self._sending: set[int] = set()
        self._tasks: set[asyncio.Task] = set()
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None

    # -- life cycle (the caller's thread) ----------------------------------------------------------

    def start(self, timeout: float = 10.0) -> None:
        """Listen; returns once the socket is bound (self.port is then the real port), or raises WebServerError."""
        self._thread = threading.Thread(target=self._run, name="hexapod-web", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise WebServerError(f"web: the server did not start within {timeout:g} s")
        if self._error is not None:
            raise self._error

    def close(self, timeout: float = 5.0) -> None:
        """Close every page's connection (their commands stop the robot) and stop listening."""
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    # -- the server's thread ------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # pragma: no cover - reported to start() or logged
            if not self._ready.is_set():
                self._error = exc
                self._ready.set()
            else:
                log.exception("web: the server stopped on an error")

    async def _main(self) -> None:
        app = web.Application(middlewares=[self._auth], client_max_size=MAX_MESSAGE * 4)
        app.router.add_get("/", self._index)
        app.router.add_get("/static/{path:.+}", self._static)
        app.router.add_get("/ws", self._websocket)
        runner = web.AppRunner(app, access_log=None, handle_signals=False, shutdown_timeout=1.0)
        await runner.setup()
        try:
            site = web.TCPSite(runner, self.host, self.port)
            await site.start()
        except OSError as exc:
            await runner.cleanup()
            self._error = WebServerError(exc.errno, f"web: cannot listen on {self.host}:{self.port}: "
                                                    f"{exc.strerror or exc}")
            self._ready.set()
            return
        self.port = runner.addresses[0][1]
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        self._ready.set()
        broadcaster = asyncio.create_task(self._broadcast())
        try:
            await self._stop.wait()
        finally:
            broadcaster.cancel()
            for client, ws in list(self._sockets.values()):
                await ws.close(code=_CLOSE_GOING_AWAY, message=b"the robot is stopping")
                self.operators.disconnect(client)
            await runner.cleanup()

    # -- HTTP ---------------------------------------------------------------------------------------

    def _authorized(self, request: web.Request) -> bool:
        header = request.headers.get("Authorization", "")
        offered = [request.query.get("token"), request.cookies.get(COOKIE),
                   header[7:] if header.startswith("Bearer ") else None]
        token = self._token.encode()
        return any(t is not None and hmac.compare_digest(t.encode(), token) for t in offered)

    @web.middleware
    async def _auth(self, request: web.Request, handler) -> web.StreamResponse:
        if not self._authorized(request):
            log.info("web: %s %s from %s refused: no valid token", request.method, request.path, request.remote)
            return web.Response(status=401, text=_UNAUTHORIZED, content_type="text/html",
                                headers={"Cache-Control": "no-store"})
        return await handler(request)

    def _asset(self, path: str, *, cache: str = "no-cache") -> web.Response:
        body, kind = self._assets[path]
        return web.Response(body=body, headers={
            "Content-Type": kind, "Cache-Control": cache, "X-Content-Type-Options": "nosniff",
            "Content-Security-Policy": "default-src 'self'; connect-src 'self'; img-src 'self' data:; "
                                       "frame-ancestors 'none'"})

    async def _index(self, request: web.Request) -> web.Response:
        response = self._asset("index.html", cache="no-store")
        if request.query.get("token"):
            # The page may drop the token from the address bar; its assets and WebSocket then use this cookie.
            response.set_cookie(COOKIE, self._token, httponly=True, samesite="Strict", path="/")
        return response

    async def _static(self, request: web.Request) -> web.Response:
        path = request.match_info["path"]
        if path not in self._assets or path == "index.html":
            raise web.HTTPNotFound()
        return self._asset(path)

    # -- WebSocket ----------------------------------------------------------------------------------

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        origin = request.headers.get("Origin")
        if origin is not None and urlsplit(origin).netloc != request.host:
            log.warning("web: WebSocket from origin %s refused (served as %s)", origin, request.host)
            return web.Response(status=403, text="cross-site WebSocket refused")
        ws = web.WebSocketResponse(heartbeat=2.0, max_msg_size=64 * 1024, compress=False)
        await ws.prepare(request)
        client = self.operators.connect(request.remote or "?")
        self._sockets[client.id] = (client, ws)
        try:
            await ws.send_str(json.dumps(self.operators.hello(client)))
            async for message in ws:
                if message.type in (WSMsgType.TEXT, WSMsgType.BINARY):
                    for reply in self.operators.handle(client, message.data):
                        await ws.send_str(json.dumps(reply))
                elif message.type == WSMsgType.ERROR:
                    log.info("web: page %d: connection error: %s", client.id, ws.exception())
                    break
        finally:
            self._sockets.pop(client.id, None)
            self.operators.disconnect(client)
        return ws

    async def _broadcast(self) -> None:
        """Status to every page at STATUS_HZ, on absolute deadlines; a page still busy with the last one skips."""
        loop = asyncio.get_running_loop()
        deadline = loop.time()
        while True:
            deadline += self._period
            delay = deadline - loop.time()
            if delay < 0:  # fell behind (a stalled machine): start afresh instead of bursting
                deadline, delay = loop.time(), 0.0
            await asyncio.sleep(delay)
            sample = self.hub.latest()
            for client, ws in list(self._sockets.values()):
                if client.id in self._sending or ws.closed:
                    continue
                self._sending.add(client.id)
                task = asyncio.create_task(self._send(client, ws, self.operators.status(client, sample)))
                self._tasks.add(task)
                task.add_done_callback(self._tasks.discard)

    async def _send(self, client: WebClient, ws: web.WebSocketResponse, payload: dict[str, Any]) -> None:
        try:
            await ws.send_str(json.dumps(payload))
        except (ConnectionError, RuntimeError) as exc:  # closing under our feet: the reader cleans up
            log.debug("web: page %d: status not sent: %s", client.id, exc)
        finally:
            self._sending.discard(client.id)
