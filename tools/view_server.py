"""``quad-sitl view``: the live view's web server.

One asyncio loop holds the ground station (``view_station.Station``) and a ``websockets``
server. Plain GETs serve the page from ``view_static/`` (uPlot included: nothing is fetched
from the network); ``/ws`` is the page's one websocket. Down it go frames at ``FRAME_HZ``: the
plotted rows the page has not yet had, the station's state and its new events. Up it come
requests (``{"id", "op", ...}``), each answered ``{"reply": id, "ok", "text"}``: the station's
MAVLink requests, and ``analyse`` (poles and margins of gains not yet sent, ``view_gains``).

Who may reach it: a request's one Host header must name this server exactly, as one of the
loopback names (127.0.0.1, ::1, localhost) or a name ``--allow-remote`` gave, with its port;
anything else is refused (403), so a page on another name, rebound by DNS to 127.0.0.1, is
not served. The websocket also needs one Origin, ``http://`` and a name of the same list with
the same port, so another site open in the same browser cannot fly the vehicle through the
station (which holds the signing key: signing cannot protect the vehicle from its own station).

Each page has its own sender: frames are built when that page's sender is free, so a page that
reads slowly gets fewer, larger frames (at most one waits), and a page that stops reading for
``STALL_S`` is closed and said on stderr. No page waits for another.
"""

from __future__ import annotations

import asyncio
import contextlib
import http
import json
import math
import mimetypes
import socket
import sys
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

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
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")  # Host names always served
STALL_S = 5.0  # s a page may leave a frame unread before it is closed
REPLY_QUEUE = 32  # answers waiting for one page before its requests wait in its socket
SEND_BUFFER = 16 * 1024  # bytes: each page's kernel send buffer and its transport's high mark
FILES = {  # URL path -> file under view_static/: nothing else is served
    "/": "index.html",
    "/view.js": "view.js",
    "/view.css": "view.css",
    "/vendor/uPlot.iife.min.js": "vendor/uPlot.iife.min.js",
    "/vendor/uPlot.min.css": "vendor/uPlot.min.css",
}


@dataclass(eq=False)
class Page:
    """One connected page: what it has been sent, and its own sender's queue."""

    ws: ServerConnection
    replies: asyncio.Queue = field(default_factory=lambda: asyncio.Queue(REPLY_QUEUE))
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    frame_due: bool = False  # a frame is owed; it is built when the sender is free
    sent: tuple | None = None  # (epoch, pos_count, att_count, event_count) sent so far
    frames: int = 0  # frames sent
    coalesced: int = 0  # frames folded into a later one because the page read slowly


class ViewServer:
    """The page's server for one station; ``run`` serves until cancelled.

    ``remote_names``: host names (or addresses) by which other machines reach this one; with
    any, the server listens on every interface and serves them besides the loopback names."""

    def __init__(
        self,
        station: Station,
        host: str = "127.0.0.1",
        port: int = 8765,
        remote_names: tuple[str, ...] = (),
        airframe: Airframe | None = None,
        stall_s: float = STALL_S,
    ) -> None:
        self.station = station
        self.host, self.port = host, port
        self.names = frozenset(LOOPBACK_NAMES) | {_bare(n) for n in remote_names}
        self.airframe = airframe or Airframe()
        self.stall_s = stall_s
        self.pages: set[Page] = set()
        self.ready = asyncio.Event()  # set once listening; self.port is then the real port

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host == "0.0.0.0" else self.host
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/"

    @property
    def remote_urls(self) -> list[str]:
        """The page's address on each name ``--allow-remote`` gave."""
        return [
            f"http://{f'[{n}]' if ':' in n else n}:{self.port}/"
            for n in sorted(self.names - set(LOOPBACK_NAMES))
        ]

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
                write_limit=SEND_BUFFER,
                compression=None,
            ) as server:
                self.port = server.sockets[0].getsockname()[1]
                self.ready.set()
                await self._push()
        finally:
            loop.remove_reader(self.station.fileno())

    # --- HTTP -------------------------------------------------------------------------------

    def _http(self, connection: ServerConnection, request: Request) -> Response | None:
        hosts = request.headers.get_all("Host")
        if len(hosts) != 1:
            return _text(http.HTTPStatus.BAD_REQUEST, f"refused: {len(hosts)} Host headers")
        if not self._names_me(hosts[0]):
            return _text(http.HTTPStatus.FORBIDDEN, f"refused: Host {hosts[0]!r} is not mine")
        path = request.path.split("?", 1)[0]
        if path == "/ws":
            origins = request.headers.get_all("Origin")
            if len(origins) > 1:
                return _text(http.HTTPStatus.BAD_REQUEST, "refused: more than one Origin")
            if not origins or not self._same_origin(origins[0]):
                return _text(
                    http.HTTPStatus.FORBIDDEN, f"refused: Origin {(origins or [None])[0]!r}"
                )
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

    def _names_me(self, host: str) -> bool:
        """``host`` (a Host header) is one of this server's names, with its port."""
        name, port = _split_host(host)
        return name in self.names and port == self.port

    def _same_origin(self, origin: str) -> bool:
        try:
            u = urlsplit(origin)
            port = u.port if u.port is not None else 80
        except ValueError:
            return False
        plain = not (u.path or u.query or u.fragment or u.username or u.password)
        return u.scheme == "http" and plain and u.hostname in self.names and port == self.port

    # --- the websocket -------------------------------------------------------------------------

    async def _client(self, ws: ServerConnection) -> None:
        page = Page(ws)
        sock = ws.transport.get_extra_info("socket")
        if sock is not None:  # a fixed buffer: a page that stops reading holds little memory
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER)
        page.replies.put_nowait(json.dumps(self._hello()))
        page.wake.set()
        sender = asyncio.create_task(self._sender(page))
        self.pages.add(page)
        try:
            async for text in ws:
                await page.replies.put(json.dumps(self._answer(text)))  # waits if it reads none
                page.wake.set()
        except ConnectionClosed:
            pass
        finally:
            self.pages.discard(page)
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sender

    async def _sender(self, page: Page) -> None:
        """Everything this page is sent, in order: answers first, then the frame it is owed,
        built now from what it has not yet had. A send that waits ``stall_s`` closes it."""
        ws = page.ws
        try:
            while True:
                await page.wake.wait()
                page.wake.clear()
                while not page.replies.empty():
                    await self._send(page, page.replies.get_nowait())
                if page.frame_due:
                    page.frame_due = False
                    await self._send(page, json.dumps(self._frame(page)))
        except ConnectionClosed:
            pass
        except TimeoutError:
            peer = ws.remote_address
            print(
                f"quad-sitl view: the page at {peer[0]}:{peer[1]} read nothing for "
                f"{self.stall_s:g} s; closed it ({page.frames} frames sent, "
                f"{page.coalesced} folded into later ones)",
                file=sys.stderr,
                flush=True,
            )
            ws.transport.abort()
        except Exception:  # a bug in building this page's frames: that page goes, no other
            traceback.print_exc()
            ws.transport.abort()

    async def _send(self, page: Page, text: str) -> None:
        async with asyncio.timeout(self.stall_s):
            await page.ws.send(text)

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
            for page in self.pages:
                if page.frame_due:  # its sender has not taken the last one yet
                    page.coalesced += 1
                page.frame_due = True
                page.wake.set()
            next_at += period
            await asyncio.sleep(max(0.0, next_at - loop.time()))

    def _frame(self, page: Page) -> dict:
        st = self.station
        epoch, pos, att, ev = page.sent or (None, 0, 0, 0)
        reset = epoch != st.epoch
        if reset:
            pos, att = 0, 0
        new_pos = min(st.pos_count - pos, len(st.pos_rows)) if not reset else len(st.pos_rows)
        new_att = min(st.att_count - att, len(st.att_rows)) if not reset else len(st.att_rows)
        new_ev = min(st.event_count - ev, len(st.events))
        page.sent = (st.epoch, st.pos_count, st.att_count, st.event_count)
        snap = st.snapshot(track=page.frames % TRACK_EVERY == 0)  # the track is copied only then
        page.frames += 1
        frame = {
            "reset": reset,
            "pos": [_row(r) for r in list(st.pos_rows)[len(st.pos_rows) - new_pos :]],
            "att": [_row(r) for r in list(st.att_rows)[len(st.att_rows) - new_att :]],
            "events": list(st.events)[len(st.events) - new_ev :] if new_ev else [],
            **snap,
        }
        return _json_safe(frame)


def _bare(name: str) -> str:
    """A host name as Host headers are compared: lower case, no IPv6 brackets."""
    return name.strip().lower().removeprefix("[").removesuffix("]")


def _split_host(host: str) -> tuple[str, int | None]:
    """A Host header's name and port (80 when it gives none; None when it is malformed)."""
    host = host.strip().lower()
    if host.startswith("["):  # [v6]:port
        name, sep, rest = host[1:].partition("]")
        if not sep:
            return "", None
        port_text = rest.removeprefix(":") if rest.startswith(":") else ("" if not rest else "x")
    elif host.count(":") == 1:
        name, port_text = host.split(":")
    elif ":" in host:  # an unbracketed v6 address is not a valid Host
        return "", None
    else:
        name, port_text = host, ""
    if not port_text:
        return name, 80
    if not port_text.isdigit() or len(port_text) > 5:
        return name, None
    return name, int(port_text)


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
