"""The live view's ground station: the MAVLink side of ``quad-sitl view``.

It is a plain MAVLink ground station (system 255, component 190, as QGroundControl) on one
pymavlink connection: it heartbeats, asks for the four messages it plots at ``PLOT_RATE_HZ``,
reads the parameters, downloads the mission and fence, and turns the page's requests into the
messages any ground station sends (COMMAND_LONG, SET_POSITION_TARGET_LOCAL_NED,
SET_ATTITUDE_TARGET, PARAM_SET). Nothing here knows the web side: ``view_server.py`` calls
``poll``, ``frame`` and ``request``.

Time is the vehicle's (``time_boot_ms``), so the 20 s window is 20 simulated seconds at any
speedup. Values are kept in NED, as they arrive; the page turns them into the paper's NWU
frame when asked (``view.js``, ``toFrame``). Each plotted sample pairs a response with the
last reference received before it: position rows are (t, x_ref, x, y_ref, y, z_ref, z) at
LOCAL_POSITION_NED's stamps, attitude rows (t, roll_ref, roll, ...) at ATTITUDE's.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: N812 (pymavlink's own name)
from quad_sitl.autopilot.metrics import step_metrics
from quad_sitl.autopilot.params import GAIN_NAMES, SPECS
from quad_sitl.mavlink_io import frames
from quad_sitl.mavlink_io.params_proto import wire_type
from quad_sitl.sitl.errors import InputError

GCS_SYSID, GCS_COMPID = 255, 190
HISTORY_S = 20.0  # s of vehicle time the plots show
PLOT_RATE_HZ = 25.0  # the rate asked for each plotted message
LOST_AFTER_S = 3.0  # wall s without a message: the vehicle is shown as lost
TRACK_POINTS = 2000  # north-east points kept for the track (decimated to TRACK_EVERY_S)
TRACK_EVERY_S = 0.2  # s of vehicle time between track points
# m or rad: a position target that moves this much between two samples is a step (a go-to
# from any ground station as well as the page's); attitude steps are the page's alone.
STEP_JUMP = 1e-3
ATTITUDE_HOLD_S = 3.0  # s an attitude step is held (resent) before the position hold returns
ATTITUDE_RESEND_S = 0.2  # wall s between resends of a held attitude target
ECHO_WAIT_S = 1.0  # wall s a PARAM_SET waits for its own value before another is its answer
AXES = ("x", "y", "z", "roll", "pitch", "yaw")
PLOTTED = (
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    M.MAVLINK_MSG_ID_ATTITUDE,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET,
)
# What the page may set: the twelve gains of Table I and the disturbance.
SETTABLE = (*GAIN_NAMES, "DIST_KIND", "DIST_MAG")
FENCE_VERTEX = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
FENCE_CIRCLE = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
POSITION_MASK = 0b0000_1001_1111_1000  # position and yaw used (velocity, accel, yaw rate ignored)
EARTH_RADIUS = 6_378_137.0  # m, WGS-84 equatorial, for the flat-earth track around home


@dataclass
class Step:
    """The step being measured: on ``axis`` at vehicle time ``t0`` [s], from ``y0`` by
    ``amplitude`` (NED units: m or rad)."""

    axis: str
    t0: float
    y0: float
    amplitude: float


@dataclass
class PendingSet:
    """A PARAM_SET sent and not yet answered."""

    value: float  # the value asked for
    sent: float  # wall s it was sent
    other: float | None = None  # another value of the name seen since (the answer, if no echo)


@dataclass
class Download:
    """One mission or fence list coming down, item by item."""

    mission_type: int
    count: int | None = None
    items: list = field(default_factory=list)
    asked: float = 0.0  # wall s of the last request


def brief(value: object, limit: int = 40) -> str:
    """``repr(value)``, cut to ``limit`` characters: a refusal never echoes a page's whole
    request back to it."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_setting(name: str, value: object) -> float:
    """``value`` as the number ``name`` takes; raises ``InputError`` saying the range when
    it is not a finite number inside it (the page checks the same before it sends)."""
    if name not in SETTABLE:
        raise InputError(f"{brief(name)} cannot be set from the view")
    spec = SPECS[name]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(
            f"{name}: {brief(value)} is not a number (range {spec.minimum:g}..{spec.maximum:g})"
        )
    v = float(value)
    if not math.isfinite(v) or not spec.minimum <= v <= spec.maximum:
        raise InputError(f"{name}: {value!r} is outside {spec.minimum:g}..{spec.maximum:g}")
    if spec.kind is int and v != int(v):
        raise InputError(f"{name}: {value!r} is not a whole number")
    return v


class Station:
    """The ground station of one vehicle, on ``master`` (a pymavlink address, ``udpin:``
    to wait for the vehicle to send). ``clock`` is wall time in seconds."""

    def __init__(
        self,
        master: str,
        signing_key: bytes | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.conn = mavutil.mavlink_connection(
            master, source_system=GCS_SYSID, source_component=GCS_COMPID, dialect="ardupilotmega"
        )
        self.signing_key = signing_key  # set up once the link is MAVLink 2 (_on_connect)
        self.clock = clock
        self.target: tuple[int, int] | None = None  # (sysid, compid) of the vehicle
        self.last_seen: float | None = None  # wall s of its last message
        self.was_lost = False
        self.pos_rows: deque[tuple[float, ...]] = deque()
        self.att_rows: deque[tuple[float, ...]] = deque()
        self.track: deque[tuple[float, float]] = deque(maxlen=TRACK_POINTS)  # (north, east) m
        self.heading = 0.0  # rad, NED yaw
        self.ref = dict.fromkeys(AXES, math.nan)  # last references, NED
        self.now = dict.fromkeys(AXES, math.nan)  # last responses, NED
        self.t = 0.0  # s, vehicle time of the last sample
        self.params: dict[str, float] = {}
        # What the page lists: {"kind": "text", "text"} for STATUSTEXT and COMMAND_ACK,
        # {"kind": "echo", "name", "value"} for the PARAM_VALUE answering a PARAM_SET.
        self.events: deque[dict] = deque(maxlen=200)
        self.event_count = 0  # events ever added; the page asks for those past its own count
        self.pos_count = self.att_count = 0  # rows ever added, likewise
        self.epoch = 0  # grows when the vehicle's clock restarts and the rows are dropped
        self.status = {"mode": "", "armed": False, "system_status": 0, "sysid": 0}
        self.step: Step | None = None
        self.metrics: dict | None = None
        self.home: tuple[float, float] | None = None  # lat, lon in degrees
        self.mission: list[tuple[float, float]] = []  # (north, east) m of positioned items
        self.fence: dict = {"polygon": [], "circles": []}
        self._downloads: dict[int, Download] = {}
        self._mission_items: list = []  # MISSION_ITEM_INT as downloaded, placed by _place_plans
        self._fence_items: list = []
        self._attitude_hold: tuple[float, float, list[float]] | None = None  # until, resend, q
        self._last_beat = -math.inf
        self._last_track_t = -math.inf
        self._pending_set: dict[str, PendingSet] = {}

    # --- the link ---------------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self.last_seen is not None and self.clock() - self.last_seen < LOST_AFTER_S

    def fileno(self) -> int:
        return self.conn.port.fileno()

    def poll(self) -> int:
        """Read every message waiting, heartbeat when due, resend a held attitude target;
        returns how many messages were read."""
        n = 0
        while True:
            msg = self.conn.recv_msg()
            if msg is None:
                break
            n += 1
            self._handle(msg)
        now = self.clock()
        if now - self._last_beat >= 1.0:
            self._last_beat = now
            self.conn.mav.heartbeat_send(
                M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE
            )
        if self.target is not None and self.last_seen is not None and not self.connected:
            self.was_lost = True
        self._hold_attitude(now)
        self._continue_downloads(now)
        self._settle_pending_sets(now)
        return n

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS or src[1] != M.MAV_COMP_ID_AUTOPILOT1:
                return
            first = self.target is None or self.was_lost or src != self.target
            self.target = src
            self.last_seen = self.clock()
            self.status.update(
                mode=mavutil.mode_string_v10(msg),
                armed=bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED),
                system_status=msg.system_status,
                sysid=src[0],
            )
            if first:
                self.was_lost = False
                self._on_connect()
            return
        if self.target is None or src[0] != self.target[0]:
            return
        self.last_seen = self.clock()
        handler = getattr(self, "_on_" + kind.lower(), None)
        if handler is not None:
            handler(msg)

    def _event(self, **event) -> None:
        self.events.append(event)
        self.event_count += 1

    def _on_connect(self) -> None:
        """A vehicle (again): ask for the plotted messages, its parameters, mission, fence."""
        # pymavlink starts in MAVLink 1 and makes a new MAVLink 2 encoder at the first v2
        # packet, which drops a signing set up before it: so it is set up here, on that one.
        signing = getattr(self.conn.mav, "signing", None)
        if self.signing_key is not None and signing is not None and not signing.sign_outgoing:
            self.conn.setup_signing(self.signing_key, sign_outgoing=True)
        self._event(kind="text", text=f"connected to system {self.target[0]}")
        for msg_id in PLOTTED:
            self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / PLOT_RATE_HZ)
        self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HOME_POSITION, 1e6)
        self.conn.mav.param_request_list_send(*self.target)
        self.download_plans()

    def download_plans(self) -> None:
        """Download the mission and the fence again (on connect and when asked)."""
        for mission_type in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE):
            self._downloads[mission_type] = Download(mission_type, asked=self.clock())
            self.conn.mav.mission_request_list_send(*self.target, mission_type)

    def command(self, cmd: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.conn.mav.command_long_send(*self.target, cmd, 0, *p)

    # --- telemetry ----------------------------------------------------------------------------

    def _on_local_position_ned(self, msg) -> None:
        t = msg.time_boot_ms / 1000.0
        self._clock_check(t)
        self.now.update(x=msg.x, y=msg.y, z=msg.z)
        self.pos_rows.append((t, self.ref["x"], msg.x, self.ref["y"], msg.y, self.ref["z"], msg.z))
        self.pos_count += 1
        _trim(self.pos_rows, t)
        if t - self._last_track_t >= TRACK_EVERY_S:
            self._last_track_t = t
            self.track.append((msg.x, msg.y))
        self._detect_step(t, ("x", "y", "z"))

    def _on_position_target_local_ned(self, msg) -> None:
        if not msg.type_mask & 0b111:  # position used
            self.ref.update(x=msg.x, y=msg.y, z=msg.z)
        if math.isfinite(msg.yaw):
            self.ref["yaw"] = msg.yaw

    def _on_attitude(self, msg) -> None:
        t = msg.time_boot_ms / 1000.0
        self._clock_check(t)
        self.heading = msg.yaw
        self.now.update(roll=msg.roll, pitch=msg.pitch, yaw=msg.yaw)
        r = self.ref
        self.att_rows.append((t, r["roll"], msg.roll, r["pitch"], msg.pitch, r["yaw"], msg.yaw))
        self.att_count += 1
        _trim(self.att_rows, t)
        self._detect_step(t, ("roll", "pitch", "yaw"))  # yaw: the position target's heading

    def _on_attitude_target(self, msg) -> None:
        if not msg.type_mask & 0b1000_0000:  # attitude used
            roll, pitch, yaw = frames.euler_from_quaternion(msg.q)
            self.ref.update(roll=roll, pitch=pitch)
            if not math.isfinite(self.ref["yaw"]):
                self.ref["yaw"] = yaw

    def _on_param_value(self, msg) -> None:
        # A PARAM_VALUE of the name is not yet the answer to its PARAM_SET: one of the list
        # asked for at connect may still be in flight with the old value. So the echo is the
        # value asked for; another value is the answer only if that does not come within
        # ECHO_WAIT_S (a refused or clamped set, which the vehicle answers with what it kept).
        name = msg.param_id
        value = float(msg.param_value)
        self.params[name] = value
        pending = self._pending_set.get(name)
        if pending is None:
            return
        if np.float32(value) == np.float32(pending.value):
            self._pending_set.pop(name)
            self._event(kind="echo", name=name, value=value)
        else:
            pending.other = value

    def _settle_pending_sets(self, now: float) -> None:
        for name, pending in list(self._pending_set.items()):
            if now - pending.sent < ECHO_WAIT_S:
                continue
            if pending.other is not None:
                self._pending_set.pop(name)
                self._event(kind="echo", name=name, value=pending.other)
            elif now - pending.sent > LOST_AFTER_S:
                self._pending_set.pop(name)
                self._event(kind="text", text=f"PARAM_SET {name}: no answer from the vehicle")

    def _on_statustext(self, msg) -> None:
        self._event(kind="text", text=msg.text)

    def _on_command_ack(self, msg) -> None:
        name = M.enums["MAV_CMD"].get(msg.command)
        result = M.enums["MAV_RESULT"].get(msg.result)
        if msg.command != M.MAV_CMD_SET_MESSAGE_INTERVAL or msg.result != M.MAV_RESULT_ACCEPTED:
            text = f"{name.name if name else msg.command}: {result.name if result else msg.result}"
            self._event(kind="text", text=text)

    def _on_home_position(self, msg) -> None:
        self.home = (msg.latitude / 1e7, msg.longitude / 1e7)

    def _on_mission_count(self, msg) -> None:
        d = self._downloads.get(msg.mission_type)
        if d is None:
            return
        d.count, d.items = msg.count, []
        self._ask_next(d)

    def _on_mission_item_int(self, msg) -> None:
        d = self._downloads.get(msg.mission_type)
        if d is None or d.count is None or msg.seq != len(d.items):
            return
        d.items.append(msg)
        self._ask_next(d)

    def _ask_next(self, d: Download) -> None:
        d.asked = self.clock()
        if len(d.items) < d.count:
            self.conn.mav.mission_request_int_send(*self.target, len(d.items), d.mission_type)
            return
        self.conn.mav.mission_ack_send(*self.target, M.MAV_MISSION_ACCEPTED, d.mission_type)
        del self._downloads[d.mission_type]
        if d.mission_type == M.MAV_MISSION_TYPE_MISSION:
            self._mission_items = d.items
        else:
            self._fence_items = d.items
        self._place_plans()

    def _continue_downloads(self, now: float) -> None:
        for d in list(self._downloads.values()):
            if now - d.asked > 1.0:  # a lost request or item: ask again
                if d.count is None:
                    d.asked = now
                    self.conn.mav.mission_request_list_send(*self.target, d.mission_type)
                else:
                    self._ask_next(d)

    def _place_plans(self) -> None:
        """Mission and fence in metres north and east of home (flat earth)."""
        if self.home is None:
            return
        lat0, lon0 = self.home

        def ne(item) -> tuple[float, float]:
            n = math.radians(item.x / 1e7 - lat0) * EARTH_RADIUS
            e = math.radians(item.y / 1e7 - lon0) * EARTH_RADIUS * math.cos(math.radians(lat0))
            return n, e

        items = self._mission_items
        self.mission = [ne(i) for i in items if i.seq > 0 and (i.x or i.y)]
        fence = self._fence_items
        self.fence = {
            "polygon": [ne(i) for i in fence if i.command == FENCE_VERTEX],
            "circles": [(*ne(i), i.param1) for i in fence if i.command == FENCE_CIRCLE],
        }

    def _clock_check(self, t: float) -> None:
        if t + 1.0 < self.t:  # the vehicle rebooted: its clock restarted
            self.pos_rows.clear()
            self.att_rows.clear()
            self.step, self.metrics = None, None
            self.epoch += 1
            self._last_track_t = -math.inf
        self.t = t

    # --- step metrics -------------------------------------------------------------------

    def _detect_step(self, t: float, axes: tuple[str, ...]) -> None:
        rows = self.pos_rows if axes[0] == "x" else self.att_rows
        if len(rows) >= 2:
            prev, last = rows[-2], rows[-1]
            for i, axis in enumerate(axes):
                if axis in ("roll", "pitch"):
                    continue  # the position loop moves these all the time: a step is asked
                before, after = prev[1 + 2 * i], last[1 + 2 * i]
                if math.isfinite(before) and math.isfinite(after):
                    jump = after - before
                    if axis == "yaw":
                        jump = _wrap(jump)
                    if abs(jump) > STEP_JUMP:
                        self.step = Step(axis, t, before, jump)
        if self.step is not None and self.step.axis in axes:
            self._measure(rows, axes)

    def _measure(self, rows, axes) -> None:
        s = self.step
        i = axes.index(s.axis)
        data = np.array([r for r in rows if r[0] >= s.t0])
        if len(data) < 3:
            return
        y = data[:, 2 + 2 * i]
        if s.axis == "yaw":
            y = s.y0 + _wrap_array(y - s.y0)
        m = step_metrics(data[:, 0] - s.t0, y, s.amplitude, s.y0)
        self.metrics = {
            "axis": s.axis,
            "amplitude": s.amplitude,
            "elapsed_s": float(data[-1, 0] - s.t0),
            "percent_error": m.percent_error,
            "settling_time_s": m.settling_time_s,
            "overshoot_pct": m.overshoot_pct,
            "rise_time_s": m.rise_time_s,
        }

    # --- requests from the page -----------------------------------------------------------

    def request(self, req: dict) -> str:
        """Carry out one request of the page; returns what was sent, in words, or raises
        ``InputError`` with why nothing was."""
        op = req.get("op")
        if op == "set":
            name = req.get("name")
            value = check_setting(str(name), req.get("value"))
            self._need_vehicle()
            ptype = wire_type(name)
            self._pending_set[name] = PendingSet(value, self.clock())
            self.conn.mav.param_set_send(*self.target, name.encode(), value, ptype)
            return f"PARAM_SET {name} {value:g}"
        self._need_vehicle()
        if op == "arm":
            self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            return "arm"
        if op == "disarm":
            self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
            return "disarm"
        if op == "mode":
            numbers = {name: n for n, name in mavutil.mode_mapping_acm.items()}
            number = numbers.get(str(req.get("mode", "")).upper())
            if number is None:
                raise InputError(f"unknown mode {brief(req.get('mode'))}")
            self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
            return f"mode {req['mode']}"
        if op == "takeoff":
            alt = _number(req.get("altitude"), "takeoff altitude", 0.5, 100.0)
            self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt)
            return f"takeoff to {alt:g} m"
        if op == "land":
            self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9)
            return "land"
        if op == "plans":
            self.download_plans()
            return "mission and fence requested"
        if op == "step":
            return self._step(req)
        raise InputError(f"unknown request {brief(op)}")

    def _need_vehicle(self) -> None:
        if self.target is None or not self.connected:
            raise InputError("no vehicle: nothing sent")

    def _step(self, req: dict) -> str:
        axis = req.get("axis")
        if axis not in AXES:
            raise InputError(f"unknown axis {brief(axis)}")
        limit = 50.0 if axis in ("x", "y", "z") else 1.0
        a = _number(req.get("amplitude"), f"{axis} step", -limit, limit)
        if a == 0:
            raise InputError(f"{axis} step: the amplitude must not be 0")
        if req.get("frame", "ned") == "paper" and axis in ("y", "z", "pitch", "yaw"):
            a = -a  # NWU/FLU against NED/FRD: y, z, pitch and yaw change sign (mavlink_io.frames)
        ref = {k: (v if math.isfinite(v) else self.now[k]) for k, v in self.ref.items()}
        if not all(math.isfinite(ref[k]) for k in ("x", "y", "z", "yaw")):
            raise InputError("no position yet: nothing sent")
        if axis in ("roll", "pitch"):
            roll = (ref["roll"] if self._attitude_hold else 0.0) + (a if axis == "roll" else 0.0)
            pitch = (ref["pitch"] if self._attitude_hold else 0.0) + (a if axis == "pitch" else 0.0)
            q = list(frames.quaternion_from_euler(roll, pitch, ref["yaw"]))
            before = roll - a if axis == "roll" else pitch - a
            self.step = Step(axis, self.t, before, a)
            now = self.clock()
            self._attitude_hold = (now + ATTITUDE_HOLD_S, -math.inf, q)
            self._hold_attitude(now)
            return f"{axis} step {a:+g} rad for {ATTITUDE_HOLD_S:g} s"
        target = [ref["x"], ref["y"], ref["z"], ref["yaw"]]
        target[("x", "y", "z", "yaw").index(axis)] += a
        self._send_position(*target)
        return f"{axis} step {a:+g}"

    def _send_position(self, n: float, e: float, d: float, yaw: float) -> None:
        self.conn.mav.set_position_target_local_ned_send(
            0,
            *self.target,
            M.MAV_FRAME_LOCAL_NED,
            POSITION_MASK,
            n,
            e,
            d,
            0,
            0,
            0,
            0,
            0,
            0,
            _wrap(yaw),
            0,
        )

    def _hold_attitude(self, now: float) -> None:
        if self._attitude_hold is None or self.target is None:
            return
        until, sent, q = self._attitude_hold
        if now >= until:  # the held attitude ends: hold where the vehicle is now
            self._attitude_hold = None
            yaw = self.ref["yaw"] if math.isfinite(self.ref["yaw"]) else self.now["yaw"]
            self._send_position(self.now["x"], self.now["y"], self.now["z"], yaw)
            return
        if now - sent >= ATTITUDE_RESEND_S:
            self._attitude_hold = (until, now, q)
            self.conn.mav.set_attitude_target_send(
                0, *self.target, 0b0000_0111 | 0b0100_0000, q, 0, 0, 0, 0.5
            )

    # --- what the page draws --------------------------------------------------------------

    def snapshot(self, track: bool = True) -> dict:
        """The state the page shows besides the plots; the track (up to TRACK_POINTS points)
        only when ``track``."""
        out = {
            "connected": self.connected,
            "lost": self.was_lost or (self.last_seen is not None and not self.connected),
            "status": dict(self.status),
            "t": self.t,
            "metrics": self.metrics,
            "params": {n: self.params[n] for n in (*SETTABLE, "ATT_D_MODE") if n in self.params},
            "heading": self.heading,
            "mission": self.mission,
            "fence": self.fence,
        }
        if track:
            out["track"] = list(self.track)
        return out


def _trim(rows: deque, t: float) -> None:
    while rows and rows[0][0] < t - HISTORY_S:
        rows.popleft()


def _number(value: object, what: str, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{what}: {brief(value)} is not a number")
    if not lo <= value <= hi:
        raise InputError(f"{what}: {value:g} is outside {lo:g}..{hi:g}")
    return float(value)


_wrap = frames.wrap_pi


def _wrap_array(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
