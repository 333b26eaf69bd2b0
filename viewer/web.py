"""The page's server: static files and one WebSocket (``/ws``) on the same port (`websockets`).

On connect a client gets the scene (JSON text); then binary frames (:mod:`viewer.frames`),
at most one waiting per client: a client that falls behind gets the newest frame, not a
backlog. A client selects a UAV with ``{"op": "select", "id": N}`` and from then on gets
``{"type": "detail", ...}`` messages about it.
"""

from __future__ import annotations

import asyncio
import collections
import json
import logging
import math
import mimetypes
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from http import HTTPStatus
from importlib import resources
from typing import Any

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from viewer.errors import ViewerError

log = logging.getLogger(__name__)
_ws_log = logging.getLogger(__name__ + ".connections")
_ws_log.setLevel(logging.WARNING)  # not a line per page request

WS_PATH = "/ws"
STATIC_FILES = ("index.html", "view.js", "view.css")
HISTORY_MESSAGES = 20


def static_files() -> dict[str, tuple[bytes, str]]:
    """URL path -> (body, content type) of the page's files (package data of `viewer`)."""
    root = resources.files("viewer") / "static"
    out: dict[str, tuple[bytes, str]] = {}
    for name in STATIC_FILES:
        kind = mimetypes.guess_type(name)[0] or "application/octet-stream"
        if kind.startswith("text/") or kind.endswith("javascript"):
            kind += "; charset=utf-8"
        out[f"/{name}"] = ((root / name).read_bytes(), kind)
    out["/"] = out["/index.html"]
    return out


CLIENT_TEXTS = 500
"""Text messages held for one page at most."""

@dataclass(eq=False)
class Client:
    connection: ServerConnection
    selected: int | None = None
    frame: bytes | None = None
    texts: collections.deque[str] = field(default_factory=lambda: collections.deque(maxlen=CLIENT_TEXTS))
    """Text messages not sent yet; a page that falls behind loses the oldest."""
    wake: asyncio.Event = field(default_factory=asyncio.Event)


class PageServer:
    """HTTP + WebSocket server on its own asyncio loop thread; the publishing methods are thread-safe."""

    def __init__(self, host: str, port: int) -> None:
        self.host = host
        self._requested_port = port
        self.port = port
        self._files = static_files()
        self._scene = json.dumps({"type": "scene", "bounds": None, "uavs": {"ids": []}})
        self._clients: set[Client] = set()
        self._selections: dict[int, int] = {}
        self._history: collections.deque[str] = collections.deque(maxlen=HISTORY_MESSAGES)
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: Server | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._failure: BaseException | None = None
        self._closed: asyncio.Event | None = None
        self.on_control: Callable[[bool, float], None] | None = None
        """Called with (paused, speed) when a page steers the replay it watches (speed 0: unchanged)."""

    # --- lifecycle ------------------------------------------------------------------------------

    def start(self, timeout_s: float = 10.0) -> None:
        self._thread = threading.Thread(target=self._run, name="viewer-web", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise ViewerError(f"the web server did not start on {self.host}:{self._requested_port}")
        if self._failure is not None:
            raise ViewerError(f"cannot serve on http://{self.host}:{self._requested_port}/: {self._failure}")

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except Exception as exc:  # reported by start() in the caller's thread
            self._failure = exc
            self._ready.set()

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._closed = asyncio.Event()
        async with serve(self._handle, self.host, self._requested_port, process_request=self._process_request,
                         max_size=2 ** 16, compression=None, logger=_ws_log) as server:
            self._server = server
            self.port = int(next(iter(server.sockets)).getsockname()[1])
            self._ready.set()
            await self._closed.wait()

    def stop(self) -> None:
        if self._loop is not None and self._closed is not None and not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(self._closed.set)
            except RuntimeError:  # the loop closed meanwhile
                pass
        if self._thread is not None:
            self._thread.join(10.0)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    # --- HTTP -----------------------------------------------------------------------------------

    def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        path = request.path.split("?", 1)[0]
        if path == WS_PATH:
            return None
        found = self._files.get(path)
        if found is None:
            return connection.respond(HTTPStatus.NOT_FOUND, f"{path} not found\n")
        body, kind = found
        headers = Headers([("Content-Type", kind), ("Content-Length", str(len(body))),
                           ("Cache-Control", "no-cache"), ("Connection", "close")])
        return Response(200, "OK", headers, body)

    # --- WebSocket ------------------------------------------------------------------------------

    async def _handle(self, connection: ServerConnection) -> None:
        client = Client(connection)
        with self._lock:
            self._clients.add(client)
            scene = self._scene
            history = list(self._history)
        sender = asyncio.create_task(self._send_loop(client))
        try:
            await connection.send(scene)
            for text in history:  # the recent event log, so a late page is not blank
                await connection.send(text)
            async for message in connection:
                if isinstance(message, str):
                    self._on_text(client, message)
        except ConnectionClosed:
            pass
        finally:
            sender.cancel()
            with self._lock:
                self._clients.discard(client)
                self._select(client, None)

    async def _send_loop(self, client: Client) -> None:
        try:
            while True:
                await client.wake.wait()
                client.wake.clear()
                texts, client.texts = list(client.texts), collections.deque(maxlen=CLIENT_TEXTS)
                frame, client.frame = client.frame, None
                for text in texts:
                    await client.connection.send(text)
                if frame is not None:
                    await client.connection.send(frame)
        except ConnectionClosed:
            pass

    def _on_text(self, client: Client, text: str) -> None:
        try:
            message = json.loads(text)
            if message.get("op") == "select":
                uav = message.get("id")
                with self._lock:
                    self._select(client, int(uav) if uav is not None else None)
            elif message.get("op") == "control" and self.on_control is not None:
                speed = float(message.get("speed", 0.0))
                if not math.isfinite(speed) or speed < 0:
                    raise ValueError(f"replay speed must be a positive number, got {speed}")
                self.on_control(bool(message.get("paused", False)), speed)
        except (ValueError, TypeError, AttributeError, OverflowError) as exc:
            log.warning("ignoring a bad message from the page: %s", exc)

    def _select(self, client: Client, uav: int | None) -> None:
        """Under the lock."""
        if client.selected is not None:
            left = self._selections.get(client.selected, 1) - 1
            if left:
                self._selections[client.selected] = left
            else:
                self._selections.pop(client.selected, None)
        client.selected = uav
        if uav is not None:
            self._selections[uav] = self._selections.get(uav, 0) + 1

    # --- publishing (any thread) ------------------------------------------------------------------

    @property
    def clients(self) -> int:
        with self._lock:
            return len(self._clients)

    def selections(self) -> set[int]:
        """UAV ids some page has selected."""
        with self._lock:
            return set(self._selections)

    def set_scene(self, scene: dict[str, Any]) -> None:
        text = json.dumps(scene)
        with self._lock:
            self._scene = text
        self._post(lambda c: c.texts.append(text))

    def broadcast_frame(self, frame: bytes) -> None:
        def put(c: Client) -> None:
            c.frame = frame
        self._post(put)

    def send_text(self, message: dict[str, Any], keep: bool = False) -> None:
        """Send to every page; with `keep`, also to pages that connect later (the last few such messages)."""
        text = json.dumps(message)
        if keep:
            with self._lock:
                self._history.append(text)
        self._post(lambda c: c.texts.append(text))

    def restart(self) -> None:
        """The run starts over (a replay's next loop): pages clear their event log, later pages get none of before."""
        with self._lock:
            self._history.clear()
        self.send_text({"type": "restart"})

    def send_details(self, details: dict[int, dict[str, Any]]) -> None:
        texts = {uav: json.dumps(d) for uav, d in details.items()}

        def put(c: Client) -> None:
            if c.selected in texts:
                c.texts.append(texts[c.selected])
        self._post(put)

    def _post(self, action: Any) -> None:
        loop = self._loop
        if loop is None or loop.is_closed():
            return

        def apply() -> None:
            with self._lock:
                clients = list(self._clients)
            for c in clients:
                action(c)
                c.wake.set()
        try:
            loop.call_soon_threadsafe(apply)
        except RuntimeError:  # the loop closed meanwhile
            pass
