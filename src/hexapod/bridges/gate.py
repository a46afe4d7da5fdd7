"""A token in front of a WebSocket server that has none: the Foxglove server reachable from the network.

The Foxglove WebSocket protocol has no authentication, and foxglove-sdk's
server offers no hook to refuse a connection. So when `hexapod run
--foxglove HOST:PORT` names an address beyond localhost, the SDK's server
listens on 127.0.0.1 (an ephemeral port) and a `TokenGate` listens on
HOST:PORT: it answers a WebSocket upgrade carrying ``?token=…`` (compared in
constant time) by opening the same subprotocol to the server behind it and
passing every frame both ways unchanged; anything else gets HTTP 401 and never
reaches the server. Foxglove's "Open connection" takes the whole URL,
``ws://robot:8765/?token=…``, and keeps its query.

The gate runs its own asyncio loop on its own thread (aiohttp, the `web`
extra); the control loop never waits on it.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import threading
from typing import Any

from hexapod.bridges import BridgeError, Endpoint

__all__ = ["TokenGate"]

log = logging.getLogger(__name__)

PROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
"""Subprotocols passed through, in the order the gate prefers them."""


class TokenGate:
    """HTTP 401 without ``?token=…``; with it, a transparent WebSocket relay to ws://127.0.0.1:`upstream_port`.

    public: where the gate listens (port 0 picks one: `port`). token: URL-safe characters.
    """

    def __init__(self, public: Endpoint, upstream_port: int, token: str) -> None:
        self.public = public
        self.upstream = f"ws://127.0.0.1:{int(upstream_port)}/"
        self._token = token.encode()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._runner: Any = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.port: int | None = None

    def start(self) -> None:
        try:
            import aiohttp  # noqa: F401  (the `web` extra)
        except ImportError:
            raise BridgeError("a Foxglove server beyond localhost needs its token gate, which needs aiohttp: "
                              "pip install 'hexapod[foxglove]'") from None
        self._thread = threading.Thread(target=self._serve, name="foxglove-gate", daemon=True)
        self._thread.start()
        self._ready.wait(timeout=10.0)
        if self._error is not None:
            raise BridgeError(f"--foxglove {self.public}: cannot listen there ({self._error})") from None
        if self.port is None:
            raise BridgeError(f"--foxglove {self.public}: the token gate did not start")

    def close(self) -> None:
        loop = self._loop
        if loop is not None and self._runner is not None:
            asyncio.run_coroutine_threadsafe(self._runner.cleanup(), loop).result(timeout=5.0)
            loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    # -- the gate's thread ----------------------------------------------------------------------------
    def _serve(self) -> None:
        loop = self._loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._open())
        except BaseException as exc:
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            loop.close()

    async def _open(self) -> None:
        from aiohttp import web

        app = web.Application()
        app.router.add_get("/", self._connect)
        self._runner = web.AppRunner(app, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.public.host, self.public.port)
        await site.start()
        self.port = int(self._runner.addresses[0][1])  # the port picked for 0

    def _allowed(self, request: Any) -> bool:
        offered = request.query.get("token")
        return offered is not None and hmac.compare_digest(offered.encode(), self._token)

    async def _connect(self, request: Any) -> Any:
        import aiohttp
        from aiohttp import web

        if not self._allowed(request):
            log.info("foxglove: a connection from %s refused: no valid token", request.remote)
            return web.Response(status=401, text="401: token needed (the ?token=… that hexapod run printed)\n")
        client = web.WebSocketResponse(protocols=PROTOCOLS, max_msg_size=0, autoping=True)
        await client.prepare(request)
        if client.ws_protocol is None:
            await client.close(code=aiohttp.WSCloseCode.PROTOCOL_ERROR, message=b"subprotocol foxglove.sdk.v1 needed")
            return client
        async with aiohttp.ClientSession() as session:
            try:
                server = await session.ws_connect(self.upstream, protocols=(client.ws_protocol,), max_msg_size=0)
            except aiohttp.ClientError as exc:
                log.error("foxglove: the gate cannot reach the server behind it (%s)", exc)
                await client.close(code=aiohttp.WSCloseCode.TRY_AGAIN_LATER)
                return client
            async with server:
                await asyncio.gather(_pump(client, server), _pump(server, client))
        return client


async def _pump(source: Any, sink: Any) -> None:
    """Every data frame from `source` to `sink` as it came (text or binary); a close closes the other side."""
    import aiohttp

    async for message in source:
        if message.type is aiohttp.WSMsgType.TEXT:
            await sink.send_str(message.data)
        elif message.type is aiohttp.WSMsgType.BINARY:
            await sink.send_bytes(message.data)
        else:
            break
    await sink.close()
