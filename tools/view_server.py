"""``quad-sitl view``: the live view's web server.

One asyncio loop holds the ground station (``view_station.Station``) and a ``websockets``
server. Plain GETs serve the page from ``view_static/`` (uPlot included: nothing is fetched
from the network); ``/ws`` is the page's one websocket. Down it go frames at ``FRAME_HZ``: the
plotted rows the page has not yet had, the station's state and its new events. Up it come
requests (``{"id", "op", ...}``), each answered ``{"reply": id, "ok", "text"}``: the station's
MAVLink requests, and ``analyse`` (poles and margins of gains not yet sent, ``view_gains``).

Loopback only unless ``--allow-remote``: a request whose Host is not a loopback name is
refused (a DNS-rebinding page cannot reach it), and the websocket takes only connections whose
Origin is the page's own, so another site open in the same browser cannot fly the vehicle.
"""

from __future__ import annotations

import asyncio
import contextlib
import http
import json
import math
import mimetypes
from pathlib import Path

from quad_sitl.autopilot.params import SPECS
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.errors import InputError
from quad_sitl.tools.view_gains import analyse
from quad_sitl.tools.view_station import AXES, HISTORY_S, SETTABLE, Station
from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

STATIC = Path(__file__).with_name("view_static")
FRAME_HZ = 25.0  # frames a second to each page (the page draws each: 20 is the least asked)
TRACK_EVERY = 10  # frames between two sends of the whole track
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
FILES = {  # URL path -> file under view_static/: nothing else is served
    "/": "index.html",
    "/view.js": "view.js",
    "/view.css": "view.css",
    "/vendor/uPlot.iife.min.js": "vendor/uPlot.iife.min.js",
    "/vendor/uPlot.min.css": "vendor/uPlot.min.css",
}


class ViewServer:
    """The page's server for one station; ``run`` serves until cancelled."""

    def __init__(
        self,
        station: Station,
        host: str = "127.0.0.1",
        port: int = 8765,
        allow_remote: bool = False,
        airframe: Airframe | None = None,
    ) -> None:
        self.station = station
        self.host, self.port = host, port
        self.allow_remote = allow_remote
        self.airframe = airframe or Airframe()
        self.clients: set[ServerConnection] = set()
        self.ready = asyncio.Event()  # set once listening; self.port is then the real port

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        loop.add_reader(self.station.fileno(), self.station.poll)
        try:
            async with serve(
                self._client,
                self.host,
                self.port,
                process_request=self._http,
                max_size=64 * 1024,
                compression=None,
            ) as server:
                self.port = server.sockets[0].getsockname()[1]
                self.ready.set()
                await self._push()
        finally:
            loop.remove_reader(self.station.fileno())

    # --- HTTP -------------------------------------------------------------------------------

    def _http(self, connection: ServerConnection, request: Request) -> Response | None:
        host = request.headers.get("Host", "")
        if not self.allow_remote and not host.startswith(LOOPBACK_NAMES):
            return _text(http.HTTPStatus.FORBIDDEN, f"refused: Host {host!r} is not loopback")
        path = request.path.split("?", 1)[0]
        if path == "/ws":
            origin = request.headers.get("Origin")
            if origin != f"http://{host}":
                return _text(http.HTTPStatus.FORBIDDEN, f"refused: Origin {origin!r}")
            return None  # go on with the websocket handshake
        name = FILES.get(path)
        if name is None:
            return _text(http.HTTPStatus.NOT_FOUND, f"no {path}")
        body = (STATIC / name).read_bytes()
        kind = mimetypes.guess_type(name)[0] or "application/octet-stream"
        headers = Headers(
            [
                ("Content-Type", kind),
                ("Content-Length", str(len(body))),
                ("Cache-Control", "no-cache"),
                ("X-Content-Type-Options", "nosniff"),
            ]
        )
        return Response(200, "OK", headers, body)

    # --- the websocket -------------------------------------------------------------------------

    async def _client(self, ws: ServerConnection) -> None:
        ws.sent = None  # (epoch, pos_count, att_count, event_count) sent so far
        ws.frames = 0
        await ws.send(json.dumps(self._hello()))
        self.clients.add(ws)
        try:
            async for text in ws:
                await ws.send(json.dumps(self._answer(text)))
        except ConnectionClosed:
            pass
        finally:
            self.clients.discard(ws)

    def _hello(self) -> dict:
        return {
            "hello": True,
            "history_s": HISTORY_S,
            "axes": AXES,
            "settable": {
                n: {
                    "min": SPECS[n].minimum,
                    "max": SPECS[n].maximum,
                    "unit": SPECS[n].unit,
                    "int": SPECS[n].kind is int,
                    "default": SPECS[n].default,
                }
                for n in SETTABLE
            },
            "analysis": analyse({}, self.airframe),
        }

    def _answer(self, text: str) -> dict:
        try:
            req = json.loads(text)
            if not isinstance(req, dict):
                raise InputError("a request is a JSON object")
        except (json.JSONDecodeError, InputError) as exc:
            return {"reply": None, "ok": False, "text": f"bad request: {exc}"}
        rid = req.get("id")
        try:
            if req.get("op") == "analyse":
                values = req.get("values")
                if not isinstance(values, dict):
                    raise InputError("analyse needs the values to analyse")
                return {
                    "reply": rid,
                    "ok": True,
                    "analysis": _json_safe(analyse(values, self.airframe)),
                }
            return {"reply": rid, "ok": True, "text": self.station.request(req)}
        except InputError as exc:
            return {"reply": rid, "ok": False, "text": str(exc)}

    async def _push(self) -> None:
        period = 1.0 / FRAME_HZ
        loop = asyncio.get_running_loop()
        next_at = loop.time()
        while True:
            self.station.poll()
            for ws in list(self.clients):
                with contextlib.suppress(ConnectionClosed):
                    await ws.send(json.dumps(self._frame(ws)))
            next_at += period
            await asyncio.sleep(max(0.0, next_at - loop.time()))

    def _frame(self, ws: ServerConnection) -> dict:
        st = self.station
        epoch, pos, att, ev = ws.sent or (None, 0, 0, 0)
        reset = epoch != st.epoch
        if reset:
            pos, att = 0, 0
        new_pos = min(st.pos_count - pos, len(st.pos_rows)) if not reset else len(st.pos_rows)
        new_att = min(st.att_count - att, len(st.att_rows)) if not reset else len(st.att_rows)
        new_ev = min(st.event_count - ev, len(st.events))
        ws.sent = (st.epoch, st.pos_count, st.att_count, st.event_count)
        snap = st.snapshot(track=ws.frames % TRACK_EVERY == 0)  # the track is copied only then
        ws.frames += 1
        frame = {
            "reset": reset,
            "pos": [_row(r) for r in list(st.pos_rows)[len(st.pos_rows) - new_pos :]],
            "att": [_row(r) for r in list(st.att_rows)[len(st.att_rows) - new_att :]],
            "events": list(st.events)[len(st.events) - new_ev :] if new_ev else [],
            **snap,
        }
        return _json_safe(frame)


def _row(r: tuple[float, ...]) -> list[float | None]:
    return [round(v, 5) if math.isfinite(v) else None for v in r]


def _json_safe(v):
    """NaN and infinities as null: JSON has no such numbers and the page's JSON.parse fails."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    return v


def _text(status: http.HTTPStatus, text: str) -> Response:
    body = (text + "\n").encode()
    headers = Headers(
        [("Content-Type", "text/plain; charset=utf-8"), ("Content-Length", str(len(body)))]
    )
    return Response(status.value, status.phrase, headers, body)
