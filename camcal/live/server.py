"""The live page's server: aiohttp, on 127.0.0.1 by default.

*Why aiohttp.* One well-kept library is the HTTP server, the WebSocket server and the static
files, with flow control on every write (``await ws.send_bytes`` waits while the client's
socket is full) and a runner that binds the port when asked and shuts down when told, so a
port in use is an ``OSError`` the command turns into one line, and Ctrl-C closes the pages
and keeps the session's views. Starlette on uvicorn would do the same with three packages
(uvicorn, starlette and a WebSocket implementation), and uvicorn installs its own signal
handlers and exits the process when the port is taken.

*Frames.* Each page holds one WebSocket (``/ws``). A frame is one binary message: four bytes
(big-endian) giving the length of a JSON header (``seq``, frame ``number``, the board's
``corners``, how ``near`` it is to the suggestion), the header, then the JPEG. The page
draws it and answers ``{"ack": seq}``; the server sends a page its next frame - always the
latest one - only once the previous one is acknowledged (:data:`WINDOW`). So a slow page,
or a slow network, gets fewer frames, never older ones: frames are dropped, not queued, and
each page's memory on the server is one frame and one state message. The acknowledgements
also give the delivered frame rate and the delay from a frame's capture to its display on
each page (``clients`` in the state; the ack leaves the page once the frame is drawn, so the
delay includes the page's decoding and drawing, and the ack's own trip, under a millisecond
on one machine).

*State.* Counts, guidance, coverage polygons and the calibration's summary go to every page
as JSON text messages when they change, at most :data:`STATE_HZ` times a second (the
coverage polygons incrementally: each page is sent the ones it has not had).

*Routes.* ``/`` the page, ``/static/*`` its script and style (package data; the page loads
nothing from elsewhere), ``/ws``, ``/state.json``, ``/frame.jpg`` (the latest picture;
``?camera=NAME`` for a rig's),
``POST /calibrate`` (202, or 409 while one runs), ``POST /keep`` (``{"frame": n}``),
``/report`` and ``/camera`` (the files written).
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import errno
import itertools
import json
import os
import signal
import struct
import time
from concurrent.futures import ThreadPoolExecutor
from importlib import resources

from aiohttp import WSMsgType, web

from camcal.errors import InputError
from camcal.live.session import Busy, Session

__all__ = ["LiveServer", "STATE_HZ", "serve"]

#: State messages per second at most (and at least one a second: the rates change).
STATE_HZ = 5.0
#: Frames of one camera sent to a page and not yet acknowledged, at most.
WINDOW = 1
_STATIC = {"live.js": "text/javascript", "live.css": "text/css"}
_IDS = itertools.count(1)


class _Client:
    """One page: what it was sent, what it acknowledged, its rate and delay."""

    def __init__(self, ws: web.WebSocketResponse, transport=None):
        self.id = next(_IDS)
        self.ws = ws
        self.transport = transport
        self.wake = asyncio.Event()
        self.state: str | None = None  # the latest state message not yet sent
        self.hulls_sent = 0
        self.sent_seq: dict[str, int] = {}  # camera -> the last frame sent
        # (seq, capture time, time it was ready) of the frame sent and not acknowledged
        # seq -> (camera, capture time, ready time) of the frames not yet acknowledged
        self.in_flight: dict[int, tuple[str, float, float]] = {}
        self.acks: collections.deque = collections.deque(maxlen=300)  # (t, delay, prepare) s
        self.frames = 0

    def stats(self, now: float) -> dict:
        recent = [d for t, d, _ in self.acks if now - t <= 3.0]
        prep = [p for t, _, p in self.acks if now - t <= 3.0]
        span = min(3.0, now - self.acks[0][0]) if self.acks else 0.0
        try:
            buffered = self.transport.get_write_buffer_size() if self.transport else 0
        except (AttributeError, RuntimeError):  # closed meanwhile
            buffered = 0
        out = {"id": self.id, "frames": self.frames, "buffered_bytes": buffered,
               "fps": round(len(recent) / span, 1) if span > 0.5 else None,
               "delay_ms": None, "delay_ms_p90": None, "prepare_ms": None}
        if recent:
            ms = sorted(1000.0 * d for d in recent)
            out["delay_ms"] = round(ms[len(ms) // 2], 1)
            out["delay_ms_p90"] = round(ms[min(len(ms) - 1, int(0.9 * len(ms)))], 1)
            out["prepare_ms"] = round(1000.0 * sorted(prep)[len(prep) // 2], 1)
        return out


class LiveServer:
    """The aiohttp application over a :class:`~camcal.live.session.Session`.

    Parameters
    ----------
    session : Session
    host : str
    port : int
        0 picks a free port (see :attr:`port` once started).
    """

    def __init__(self, session: Session, host: str = "127.0.0.1", port: int = 8765):
        self.session = session
        self.host, self.port = host, int(port)
        self.clients: set[_Client] = set()
        self.executor = ThreadPoolExecutor(max_workers=2, thread_name_prefix="camcal-live-job")
        self._calibration: asyncio.Future | None = None
        self._state_dirty = True
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner: web.AppRunner | None = None
        self._ticker: asyncio.Task | None = None
        self.app = self._make_app()

    def _make_app(self) -> web.Application:
        app = web.Application()
        app.router.add_get("/", self._index)
        app.router.add_get("/static/{name}", self._static)
        app.router.add_get("/ws", self._ws)
        app.router.add_get("/state.json", self._state_json)
        app.router.add_get("/frame.jpg", self._frame)
        app.router.add_post("/calibrate", self._calibrate)
        app.router.add_post("/keep", self._keep)
        app.router.add_get("/report", self._report)
        app.router.add_get("/camera", self._camera)
        return app

    # --- life cycle ---------------------------------------------------------------------------
    async def start(self) -> str:
        """Bind the port and start serving; returns the page's URL.

        Raises
        ------
        InputError
            The port is in use or cannot be bound.
        """
        self._loop = asyncio.get_running_loop()
        self.session.add_listener(self._on_session)
        self._runner = web.AppRunner(self.app, handle_signals=False, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port, reuse_port=False)
        try:
            await site.start()
        except OSError as exc:
            await self._runner.cleanup()
            if exc.errno == errno.EADDRINUSE:
                raise InputError(f"port {self.port} on {self.host} is in use (another camcal "
                                 "live?); stop it or give another --port") from None
            raise InputError(f"cannot serve on {self.host}:{self.port}: {exc.strerror or exc}; "
                             "give another --host or --port") from None
        if self.port == 0 and self._runner.addresses:
            self.port = int(self._runner.addresses[0][1])
        self._ticker = asyncio.create_task(self._tick())
        return self.url

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    async def close(self) -> None:
        """Close every page and the server (the session is left to its owner)."""
        if self._ticker is not None:
            self._ticker.cancel()
        for c in list(self.clients):
            with contextlib.suppress(Exception):
                await c.ws.close(code=1001, message=b"camcal live stopped")
        if self._runner is not None:
            await self._runner.cleanup()
        self.executor.shutdown(wait=False, cancel_futures=True)

    # --- from the session's threads -----------------------------------------------------------
    def _on_session(self, what: str) -> None:
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
            loop.call_soon_threadsafe(self._wake_frame if what == "frame" else self._mark_state)

    def _wake_frame(self) -> None:
        for c in self.clients:
            c.wake.set()

    def _mark_state(self) -> None:
        self._state_dirty = True

    async def _tick(self) -> None:
        last = 0.0
        while True:
            await asyncio.sleep(1.0 / STATE_HZ)
            now = time.monotonic()
            if not self.clients or not (self._state_dirty or now - last >= 1.0):
                continue
            self._state_dirty, last = False, now
            try:
                text = json.dumps({"type": "state", **self.state()})
            except Exception as exc:  # noqa: BLE001 - a bug must not stop the pages' updates
                text = json.dumps({"type": "state", **_broken(exc)})
            for c in self.clients:
                c.state = text
                c.wake.set()

    def state(self) -> dict:
        now = time.monotonic()
        st = self.session.state()
        st["clients"] = [c.stats(now) for c in sorted(self.clients, key=lambda c: c.id)]
        st["url"] = self.url
        return st

    # --- pages --------------------------------------------------------------------------------
    async def _index(self, request: web.Request) -> web.Response:
        html = resources.files("camcal.live").joinpath("static/index.html").read_text("utf-8")
        return web.Response(text=html, content_type="text/html",
                            headers={"Cache-Control": "no-store"})

    async def _static(self, request: web.Request) -> web.Response:
        name = request.match_info["name"]
        if name not in _STATIC:
            raise web.HTTPNotFound()
        body = resources.files("camcal.live").joinpath(f"static/{name}").read_bytes()
        return web.Response(body=body, content_type=_STATIC[name],
                            headers={"Cache-Control": "no-store"})

    async def _state_json(self, request: web.Request) -> web.Response:
        return web.json_response(self.state())

    async def _frame(self, request: web.Request) -> web.Response:
        camera = request.query.get("camera")
        if camera is not None and camera not in self.session.cameras:
            raise web.HTTPNotFound(text=f"no camera {camera!r}")
        shown = self.session.shown(camera)
        if shown is None:
            raise web.HTTPServiceUnavailable(text="no frame yet (no page is watching)")
        return web.Response(body=shown.jpeg, content_type="image/jpeg",
                            headers={"X-Frame": str(shown.number)})

    async def _file(self, path, what: str) -> web.StreamResponse:
        if path is None or not os.path.exists(path):
            raise web.HTTPNotFound(text=f"no {what} yet: press Calibrate")
        return web.FileResponse(path, headers={"Cache-Control": "no-store"})

    async def _report(self, request: web.Request) -> web.StreamResponse:
        s = self.session.state()["summary"]
        return await self._file(s and s["report_file"], "report")

    async def _camera(self, request: web.Request) -> web.StreamResponse:
        s = self.session.state()["summary"]
        return await self._file(s and s["camera_file"], "camera file")

    # --- actions ------------------------------------------------------------------------------
    async def _calibrate(self, request: web.Request) -> web.Response:
        if (self._calibration is not None and not self._calibration.done()) \
                or self.session.calibrating:
            return web.json_response({"started": False, "error": "a calibration is already "
                                      "running; its result will show on every page"},
                                     status=409)
        loop = asyncio.get_running_loop()
        self._calibration = loop.run_in_executor(self.executor, self._run_calibration)
        self._state_dirty = True
        return web.json_response({"started": True}, status=202)

    def _run_calibration(self) -> None:
        try:
            self.session.calibrate()
        except Busy:
            pass
        except Exception:  # noqa: BLE001 - the session keeps the message for the page
            pass

    async def _keep(self, request: web.Request) -> web.Response:
        try:
            body = await request.json()
        except (json.JSONDecodeError, ValueError):
            body = {}
        number = body.get("frame") if isinstance(body, dict) else None
        if number is not None and not isinstance(number, int):
            return web.json_response({"message": "frame must be a frame number"}, status=400)
        loop = asyncio.get_running_loop()
        msg = await loop.run_in_executor(self.executor, self.session.keep, number)
        return web.json_response({"message": msg})

    # --- the WebSocket ------------------------------------------------------------------------
    async def _ws(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=1 << 16)
        await ws.prepare(request)
        c = _Client(ws, request.transport)
        self.clients.add(c)
        self.session.watchers += 1
        self._on_session("frame")  # the preview wakes for its first watcher
        c.state = json.dumps({"type": "state", "you": c.id, **self.state()})
        c.wake.set()
        sender = asyncio.create_task(self._send_loop(c))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    self._on_message(c, msg.data)
                elif msg.type == WSMsgType.ERROR:
                    break
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender
            self.clients.discard(c)
            self.session.watchers -= 1
        return ws

    def _on_message(self, c: _Client, text: str) -> None:
        try:
            msg = json.loads(text)
        except json.JSONDecodeError:
            return
        seq = msg.get("ack") if isinstance(msg, dict) else None
        if isinstance(seq, int) and seq in c.in_flight:
            now = time.monotonic()
            _, t, ready = c.in_flight.pop(seq)
            if not self.session.ended:  # a frame shown after the end is old, not late
                c.acks.append((now, now - t, ready - t))
            c.wake.set()

    async def _send_loop(self, c: _Client) -> None:
        try:
            await self._send(c)
        except (ConnectionError, RuntimeError):  # the page went away mid-message
            pass
        with contextlib.suppress(Exception):
            await c.ws.close()

    async def _send(self, c: _Client) -> None:
        ws = c.ws
        while not ws.closed:
            await c.wake.wait()
            c.wake.clear()
            if c.state is not None:
                text, c.state = c.state, None
                hulls = self.session.hulls(c.hulls_sent)
                c.hulls_sent += len(hulls)
                await ws.send_str(text)
                if hulls:
                    await ws.send_str(json.dumps({"type": "hulls", "hulls": hulls}))
            for name in self.session.names:  # each camera's picture flows on its own
                shown = self.session.shown(name)
                busy = sum(1 for cam, _, _ in c.in_flight.values() if cam == name)
                if shown is None or busy >= WINDOW or shown.seq <= c.sent_seq.get(name, 0):
                    continue
                head = json.dumps({"type": "frame", **shown.header()}).encode()
                c.sent_seq[name] = shown.seq
                c.in_flight[shown.seq] = (name, shown.t, shown.ready)
                c.frames += 1
                await ws.send_bytes(struct.pack(">I", len(head)) + head + shown.jpeg)


def _broken(exc: BaseException) -> dict:
    return {"errors": [f"internal error: {type(exc).__name__}: {exc}"]}


async def _serve(server: LiveServer, ready, stop: asyncio.Event | None) -> None:
    stop = stop or asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            loop.add_signal_handler(sig, stop.set)
    url = await server.start()
    try:
        server.session.start()
        if ready is not None:
            ready(url)
        await stop.wait()
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.remove_signal_handler(sig)
        await server.close()
        await loop.run_in_executor(None, server.session.stop)


def serve(session: Session, host: str = "127.0.0.1", port: int = 8765, ready=None,
          stop: asyncio.Event | None = None) -> None:
    """Serve the session's page until Ctrl-C (SIGINT) or SIGTERM, then stop the session.

    Parameters
    ----------
    session : Session
        Not yet started: it starts once the port is bound.
    host, port
    ready : callable, optional
        ``ready(url)`` once the page is served.
    stop : asyncio.Event, optional
        Set it (on the server's loop) to stop.

    Raises
    ------
    InputError
        The port is in use or cannot be bound (the session is not started).
    """
    asyncio.run(_serve(LiveServer(session, host, port), ready, stop))
