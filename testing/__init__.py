"""Scripted SITL tests: start a vehicle, get a connected pymavlink link, and wait for things.

A test written against this API runs against ``quad-sitl run`` or, given its binary, against
ArduCopter's own SITL, unchanged::

    from quad_sitl.testing import start_quad_sitl

    def test_guided_takeoff(tmp_path):
        with start_quad_sitl(tmp_path, speedup=10) as v:
            v.wait_ready()
            v.set_mode("GUIDED")
            v.arm()
            v.takeoff(5.0)
            v.wait_altitude(4.5, 5.5, timeout=20)

Installed with the package, the pytest plugin (``quad_sitl.testing.plugin``) also gives a
``sitl`` fixture and the ``--arducopter BINARY`` option (or ``QUAD_SITL_ARDUCOPTER``).

Every wait counts **simulated** time: ``timeout`` is simulated seconds, read from the
vehicle's own clock (``SYSTEM_TIME.time_boot_ms``), so a script means the same thing at any
speed-up; a wall-clock cap (``timeout`` plus WALL_SLACK_S, since a vehicle runs at least at
real time) stops a test whose vehicle has stalled. While it waits, the link sends a ground
station's HEARTBEAT once a second (``heartbeats = False`` stops them, to lose the ground
station) and repeats the RC override last set ten times a second, as MAVProxy does; both by
the vehicle's clock (the wall clock divided by the speed-up), since ArduCopter times its
failsafes on its own clock.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from pymavlink import mavutil

__all__ = ["ArduCopterSitl", "Px4Sitl", "QuadSitl", "QuadSitlPx4", "Sitl", "SitlError",
           "start_arducopter", "start_px4", "start_quad_sitl"]  # fmt: skip

M = mavutil.mavlink
WALL_SLACK_S = 15.0  # s of wall time a wait may take beyond its simulated timeout
HOME = (-35.363261, 149.165230, 584.0, 353.0)  # ArduPilot SITL's CMAC: lat, lon, m AMSL, yaw °
ARDUCOPTER_ENV = "QUAD_SITL_ARDUCOPTER"
COPTER_MODES = {
    "STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
    "LAND": 9, "POSHOLD": 16, "BRAKE": 17, "SMART_RTL": 21,
}  # fmt: skip
MODE_NAMES = {v: k for k, v in COPTER_MODES.items()}
PX4_ENV = "QUAD_SITL_PX4"
# PX4's modes by the names pymavlink gives them: (main mode, sub-mode) of custom_mode.
PX4_MODES = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "READY": (4, 1), "TAKEOFF": (4, 2),
    "HOLD": (4, 3), "MISSION": (4, 4), "RTL": (4, 5), "LAND": (4, 6), "OFFBOARD": (6, 0),
    "STABILIZED": (7, 0),
}  # fmt: skip
PX4_NAMES = {(main << 16) | (sub << 24): k for k, (main, sub) in PX4_MODES.items()}


def cli_command(*args: str) -> list[str]:
    """The command line of ``quad-sitl ARGS`` run by this interpreter, as
    ``tools.child.cli_command`` builds it (named, not imported: the command line's tools sit
    above this package, and ``quad-sitl bench`` drives vehicles through it)."""
    return [sys.executable, "-P", "-m", "quad_sitl.tools.cli", *args]


class SitlError(AssertionError):
    """A wait timed out, a command was refused, or the vehicle died: one line that says which,
    with what the vehicle said last."""


def free_udp_port() -> int:
    """A UDP port on loopback that nothing is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Sitl:
    """A running vehicle and a pymavlink link to it (``master``). Use as a context manager,
    or call ``close``."""

    kind = "sitl"
    autopilot = "ardupilot"

    def __init__(self, proc: subprocess.Popen, port: int, workdir: Path, log: Path,
                 speedup: float = 1.0) -> None:  # fmt: skip
        self.proc = proc
        # a heartbeat a simulated second and the sticks ten times one, at any speed-up
        self._beat_period = 1.0 / max(speedup, 1.0)
        self.workdir = workdir
        self.log = log
        self.master = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
            dialect="ardupilotmega",
        )  # fmt: skip
        self.heartbeats = True  # send a GCS heartbeat once a wall second while waiting
        self.texts: list[str] = []  # every STATUSTEXT received, in order
        self.last: dict[str, object] = {}  # the last message of each type
        self.sim_time = 0.0  # s, the vehicle's clock at the last SYSTEM_TIME or ATTITUDE
        self._rc: list[int] | None = None
        self._next_beat = 0.0
        self._next_rc = 0.0
        self.system = 1
        self.wait_message("HEARTBEAT", timeout=60, wall=60)
        self.system = self.master.target_system or 1
        self._next_beat = 0.0  # the vehicle's address is known now: say hello at once
        self._pump(0.0)

    # --- lifetime ------------------------------------------------------------------------

    def __enter__(self) -> Sitl:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop the vehicle and close the link."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.master.close()

    def output(self) -> str:
        """What the vehicle printed."""
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    # --- the receive loop ----------------------------------------------------------------

    def _pump(self, timeout: float = 0.05):
        """One message (or None), with the heartbeat and RC override sent when due."""
        now = time.monotonic()
        if self.heartbeats and now >= self._next_beat:
            self._next_beat = now + self._beat_period
            self.master.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        if self._rc is not None and now >= self._next_rc:
            self._next_rc = now + 0.1 * self._beat_period
            self.master.mav.rc_channels_override_send(self.system, 1, *self._rc)
        if self.proc.poll() is not None:
            raise SitlError(f"the vehicle exited with {self.proc.returncode}: "
                            f"{self.output()[-400:]}")  # fmt: skip
        msg = self.master.recv_match(blocking=True, timeout=timeout)
        if msg is None or msg.get_type() == "BAD_DATA":
            return None
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcComponent() != 1:
            return msg  # another component's (PX4 SITL has several): not the autopilot's mode
        self.last[kind] = msg
        if kind == "STATUSTEXT":
            self.texts.append(msg.text)
        elif kind in ("SYSTEM_TIME", "ATTITUDE", "GLOBAL_POSITION_INT"):
            self.sim_time = max(self.sim_time, msg.time_boot_ms / 1000.0)
        return msg

    def wait_message(
        self,
        kind: str | None,
        condition: Callable[[object], bool] | None = None,
        timeout: float = 30.0,
        wall: float | None = None,
    ):
        """The first message of ``kind`` (any, if None) for which ``condition`` holds, within
        ``timeout`` simulated seconds (and ``wall`` wall seconds, by default timeout +
        WALL_SLACK_S); raises SitlError with the last such message otherwise."""
        start = self.sim_time
        wall_end = time.monotonic() + (timeout + WALL_SLACK_S if wall is None else wall)
        seen = None
        while True:
            msg = self._pump()
            if msg is not None and (kind is None or msg.get_type() == kind):
                seen = msg
                if condition is None or condition(msg):
                    return msg
            if self.sim_time - start > timeout or time.monotonic() > wall_end:
                raise SitlError(f"{self.kind}: no {kind or 'message'} as asked within "
                                f"{timeout:g} s (simulated); last: {seen}")  # fmt: skip

    def wait(self, seconds: float) -> None:
        """Let ``seconds`` of simulated time pass, receiving (and heartbeating)."""
        start = self.sim_time
        wall_end = time.monotonic() + seconds + WALL_SLACK_S
        while self.sim_time - start < seconds:
            self._pump()
            if time.monotonic() > wall_end:
                raise SitlError(f"{self.kind}: the clock stalled at {self.sim_time:.1f} s")

    def wait_wall(self, seconds: float) -> None:
        """Let ``seconds`` of wall time pass, receiving (a ground station's timeouts, such as
        FS_GCS_TIMEOUT, run on both clocks in quad-sitl)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._pump()

    def wait_until(self, predicate: Callable[[], bool], timeout: float = 30.0, what: str = ""):
        """Until ``predicate()`` (over ``last`` and the state kept here) holds."""
        start = self.sim_time
        wall_end = time.monotonic() + timeout + WALL_SLACK_S
        while not predicate():
            self._pump()
            if self.sim_time - start > timeout or time.monotonic() > wall_end:
                raise SitlError(f"{self.kind}: not {what or predicate} within {timeout:g} s")

    # --- what every script waits for -------------------------------------------------------

    @property
    def mode(self) -> str:
        hb = self.last.get("HEARTBEAT")
        names = PX4_NAMES if self.autopilot == "px4" else MODE_NAMES
        return names.get(hb.custom_mode, str(hb.custom_mode)) if hb else ""

    @property
    def armed(self) -> bool:
        hb = self.last.get("HEARTBEAT")
        return bool(hb and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def altitude(self) -> float:
        """m above home (GLOBAL_POSITION_INT.relative_alt)."""
        gp = self.last.get("GLOBAL_POSITION_INT")
        return gp.relative_alt / 1000.0 if gp else 0.0

    @property
    def system_status(self) -> int:
        hb = self.last.get("HEARTBEAT")
        return hb.system_status if hb else -1

    @property
    def landed_state(self) -> int:
        ext = self.last.get("EXTENDED_SYS_STATE")
        return ext.landed_state if ext else -1

    def position_ne(self) -> tuple[float, float]:
        """(north, east) [m] from home, from LOCAL_POSITION_NED (its origin is home here)."""
        lp = self.last.get("LOCAL_POSITION_NED")
        return (lp.x, lp.y) if lp else (0.0, 0.0)

    def wait_mode(self, name: str, timeout: float = 10.0) -> None:
        if self.autopilot == "px4":
            main, sub = PX4_MODES[name]
            number = (main << 16) | (sub << 24)
        else:
            number = COPTER_MODES[name]
        self.wait_message("HEARTBEAT", lambda m: m.custom_mode == number, timeout)

    def wait_armed(self, armed: bool = True, timeout: float = 10.0) -> None:
        def ok(m):
            return bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) == armed

        self.wait_message("HEARTBEAT", ok, timeout)

    def wait_altitude(self, low: float, high: float, timeout: float = 30.0) -> float:
        """Until the height above home is within [low, high] m; returns it."""
        m = self.wait_message(
            "GLOBAL_POSITION_INT", lambda m: low <= m.relative_alt / 1000.0 <= high, timeout
        )
        return m.relative_alt / 1000.0

    def wait_position(self, north: float, east: float, tolerance: float = 1.0,
                      timeout: float = 60.0) -> None:  # fmt: skip
        """Until LOCAL_POSITION_NED is within ``tolerance`` m of (north, east)."""

        def near(m):
            return (m.x - north) ** 2 + (m.y - east) ** 2 <= tolerance**2

        self.wait_message("LOCAL_POSITION_NED", near, timeout)

    def wait_text(self, pattern: str, timeout: float = 10.0, since: int = 0) -> str:
        """A STATUSTEXT matching the regular expression ``pattern``, among those received
        from index ``since`` of ``texts`` on (0: any so far); returns its text."""
        rx = re.compile(pattern)
        for t in self.texts[since:]:
            if rx.search(t):
                return t
        msg = self.wait_message("STATUSTEXT", lambda m: bool(rx.search(m.text)), timeout)
        return msg.text

    def wait_ready(self, timeout: float = 120.0) -> None:
        """Until the vehicle would arm (set modes after this): SYS_STATUS's pre-arm bit healthy
        and a 3D GPS fix."""
        bit = M.MAV_SYS_STATUS_PREARM_CHECK

        def ready():
            ss, gps = self.last.get("SYS_STATUS"), self.last.get("GPS_RAW_INT")
            return bool(ss and ss.onboard_control_sensors_health & bit
                        and gps and gps.fix_type >= 3)  # fmt: skip

        self.wait_until(ready, timeout, "ready to arm")

    # --- what every script does ------------------------------------------------------------

    def command(self, cmd: int, *params: float, timeout: float = 5.0, confirmation: int = 0) -> int:
        """COMMAND_LONG ``cmd``; returns the result of its COMMAND_ACK."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.master.mav.command_long_send(self.system, 1, cmd, confirmation, *p)
        ack = self.wait_message("COMMAND_ACK", lambda m: m.command == cmd, timeout)
        return ack.result

    def set_mode(self, name: str, wait: bool = True) -> int:
        flag = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.autopilot == "px4":
            result = self.command(M.MAV_CMD_DO_SET_MODE, flag, *PX4_MODES[name])
        else:
            result = self.command(M.MAV_CMD_DO_SET_MODE, flag, COPTER_MODES[name])
        if wait and result == M.MAV_RESULT_ACCEPTED:
            self.wait_mode(name)
        return result

    def arm(self, force: bool = False) -> None:
        result = self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)
        if result != M.MAV_RESULT_ACCEPTED:
            raise SitlError(f"{self.kind}: arming refused ({result}); said: {self.texts[-3:]}")
        self.wait_armed(True)

    def disarm(self, force: bool = False) -> int:
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)

    def takeoff(self, altitude: float) -> int:
        """NAV_TAKEOFF to ``altitude`` m above home (PX4 reads param7 as AMSL: NaN there is
        its MIS_TAKEOFF_ALT)."""
        if self.autopilot == "px4":
            hp = self.last.get("HOME_POSITION") or self.wait_message("HOME_POSITION", timeout=10)
            amsl = float("nan") if math.isnan(altitude) else hp.altitude / 1000.0 + altitude
            nan = float("nan")
            return self.command(M.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, nan, nan, nan, amsl)
        return self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, altitude)

    def goto_ned(self, north: float, east: float, down: float) -> None:
        """A GUIDED position target, metres from home (LOCAL_NED)."""
        self.master.mav.set_position_target_local_ned_send(
            0, self.system, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8, north, east, down,
            0, 0, 0, 0, 0, 0, 0, 0)  # fmt: skip

    def velocity_ned(self, vn: float, ve: float, vd: float) -> None:
        self.master.mav.set_position_target_local_ned_send(
            0, self.system, 1, M.MAV_FRAME_LOCAL_NED, 0x0DC7, 0, 0, 0, vn, ve, vd,
            0, 0, 0, 0, 0)  # fmt: skip

    def set_param(self, name: str, value: float, timeout: float = 5.0):
        """PARAM_SET, waiting for its PARAM_VALUE echo; returns that message."""
        ptype = self._param_types.get(name, M.MAV_PARAM_TYPE_REAL32)
        sent = float(value)
        if self.autopilot == "px4" and ptype == M.MAV_PARAM_TYPE_INT32:  # PX4's bytewise ints
            sent = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        self.master.mav.param_set_send(self.system, 1, name.encode(), sent, ptype)
        return self.wait_message(
            "PARAM_VALUE",
            lambda m: m.param_id == name and abs(self.param_number(m) - value) < 1e-4,
            timeout,
        )

    def param_number(self, msg) -> float:
        """A PARAM_VALUE's value as a number: PX4 sends its INT32s bytewise."""
        if self.autopilot == "px4" and msg.param_type == M.MAV_PARAM_TYPE_INT32:
            return float(struct.unpack("<i", struct.pack("<f", msg.param_value))[0])
        return msg.param_value

    def get_param(self, name: str, timeout: float = 5.0):
        """PARAM_REQUEST_READ by name; returns the PARAM_VALUE (value and param_type)."""
        self.master.mav.param_request_read_send(self.system, 1, name.encode(), -1)
        msg = self.wait_message("PARAM_VALUE", lambda m: m.param_id == name, timeout)
        self._param_types[name] = msg.param_type
        return msg

    @property
    def _param_types(self) -> dict[str, int]:
        if not hasattr(self, "_types"):
            self._types: dict[str, int] = {}
        return self._types

    def reboot(self, timeout: float = 60.0) -> None:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, then wait for the vehicle's clock to start again
        (a time_boot_ms that goes back), asking for the streams until it does."""
        if self.sim_time < 2.0:  # a restart is seen as the clock going back: let it run first
            self.wait(2.0 - self.sim_time)
        self.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
        last = self.sim_time
        end = time.monotonic() + timeout
        next_ask = 0.0
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= next_ask:
                next_ask = now + 0.5
                self.request_streams()
                self.master.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            msg = self.master.recv_match(type=["SYSTEM_TIME", "ATTITUDE"], blocking=True,
                                         timeout=0.1)  # fmt: skip
            if msg is None:
                continue
            t = msg.time_boot_ms / 1000.0
            if t < last - 0.05:
                self.sim_time = t
                self.last.clear()
                self.wait_message("HEARTBEAT", timeout=10)
                return
            last = max(last, t)
        raise SitlError(f"{self.kind}: no restart within {timeout:g} s of the reboot")

    def upload_mission(self, items: list[tuple], timeout: float = 10.0, kind: int = 0,
                       first: int | None = None) -> int:  # fmt: skip
        """The mission protocol: ``items`` as (command, frame, p1, p2, p3, p4, lat, lon, alt)
        with lat/lon in degrees; for the mission (``kind`` 0) item 0 first (home, as ArduPilot
        keeps it), for the fence (1) and rally (2) lists their own items. With ``first``, a
        MISSION_WRITE_PARTIAL_LIST of ``items`` from that seq on. Returns the MISSION_ACK
        type."""
        if first is None:
            self.master.mav.mission_count_send(self.system, 1, len(items), kind)
        else:
            last = first + len(items) - 1
            self.master.mav.mission_write_partial_list_send(self.system, 1, first, last, kind)
            items = [None] * first + list(items)
        while True:
            msg = self.wait_message(None, lambda m: m.get_type() in (
                "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"), timeout)  # fmt: skip
            if msg.get_type() == "MISSION_ACK":
                return msg.type
            cmd, frame, p1, p2, p3, p4, lat, lon, alt = items[msg.seq]
            self.master.mav.mission_item_int_send(
                self.system, 1, msg.seq, frame, cmd, 0, 1, p1, p2, p3, p4,
                round(lat * 1e7), round(lon * 1e7), alt, kind)  # fmt: skip

    def ned_to_global(self, north: float, east: float) -> tuple[float, float]:
        """(lat, lon) [deg] of a point ``north``, ``east`` m from home (flat earth)."""
        import math

        lat0, lon0 = HOME[0], HOME[1]
        lat = lat0 + math.degrees(north / 6378137.0)
        lon = lon0 + math.degrees(east / (6378137.0 * math.cos(math.radians(lat0))))
        return lat, lon

    def request_streams(self, rate_hz: int = 10) -> None:
        """Ask for every stream (ArduCopter SITL's SRn_* rates are 0), and SYSTEM_TIME."""
        self.master.mav.request_data_stream_send(self.system, 1, M.MAV_DATA_STREAM_ALL,
                                                 rate_hz, 1)  # fmt: skip
        for msg_id in (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                       M.MAVLINK_MSG_ID_BATTERY_STATUS):  # fmt: skip
            self.master.mav.command_long_send(self.system, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL,
                                              0, msg_id, 200000, 0, 0, 0, 0, 0)  # fmt: skip

    def rc(self, throttle: int = 1500, roll: int = 1500, pitch: int = 1500, yaw: int = 1500,
           **channels: int) -> None:  # fmt: skip
        """Hold these sticks (PWM), renewed ten times a second while waiting; ``ch5=1900``
        and the like set other channels."""
        chans = [roll, pitch, throttle, yaw] + [65535] * 4 + [0] * 10
        for key, value in channels.items():
            chans[int(key[2:]) - 1] = value
        self._rc = chans
        self._next_rc = 0.0

    def radio_lost(self) -> None:
        """The pilot's radio stops: the overrides end (and ArduCopter's simulated receiver
        stops too, SIM_RC_FAIL 1)."""
        self._rc = None

    def radio_back(self, throttle: int = 1500) -> None:
        self.rc(throttle=throttle)


class QuadSitl(Sitl):
    """``quad-sitl run``, a child process of this interpreter."""

    kind = "quad-sitl"


class QuadSitlPx4(QuadSitl):
    """``quad-sitl run --autopilot px4``."""

    autopilot = "px4"


class Px4Sitl(Sitl):
    """PX4's own SITL with its SIH quadrotor (``build/px4_sitl_default/bin/px4``)."""

    kind = "px4"
    autopilot = "px4"

    def wait_ready(self, timeout: float = 120.0) -> None:
        """Also until HOME_POSITION is set (PX4 takes off and returns to it)."""
        super().wait_ready(timeout)
        self.wait_message("HOME_POSITION", timeout=timeout)


class ArduCopterSitl(Sitl):
    """ArduCopter's SITL binary (``build/sitl/bin/arducopter``)."""

    kind = "arducopter"

    def wait_ready(self, timeout: float = 120.0) -> None:
        """Also until the EKF has an absolute position (about 40 s after boot): before it,
        ArduCopter arms but refuses a takeoff."""
        super().wait_ready(timeout)
        need = (M.EKF_ATTITUDE | M.EKF_VELOCITY_HORIZ | M.EKF_POS_HORIZ_ABS | M.EKF_POS_VERT_ABS
                | M.EKF_PRED_POS_HORIZ_ABS)  # fmt: skip

        def ekf():
            e = self.last.get("EKF_STATUS_REPORT")
            return bool(e and e.flags & need == need and not e.flags & M.EKF_UNINITIALIZED)

        self.wait_until(ekf, timeout, "EKF ready")
        self.wait(2.0)  # its "using GPS" settles the home altitude; let it

    def radio_lost(self) -> None:
        super().radio_lost()
        self.master.mav.param_set_send(self.system, 1, b"SIM_RC_FAIL", 1.0,
                                       M.MAV_PARAM_TYPE_INT8)  # fmt: skip

    def radio_back(self, throttle: int = 1500) -> None:
        self.master.mav.param_set_send(self.system, 1, b"SIM_RC_FAIL", 0.0,
                                       M.MAV_PARAM_TYPE_INT8)  # fmt: skip
        super().radio_back(throttle)


def _params_file(folder: Path, params: dict[str, float] | None) -> Path | None:
    if not params:
        return None
    f = folder / "test.parm"
    f.write_text("".join(f"{k} {v}\n" for k, v in params.items()))
    return f


_S = TypeVar("_S", bound=Sitl)


def _connected(proc: subprocess.Popen, connect: Callable[[], _S]) -> _S:
    """``connect()``'s vehicle, or ``proc`` stopped and the error raised: a start that fails
    half-way must not leave its process running (a leaked PX4 at 5x takes a core, and the
    starts after it then time out too)."""
    try:
        return connect()
    except BaseException:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        raise


def _speed(speedup: float | str) -> float:
    return 100.0 if str(speedup) == "max" else float(speedup)


def start_quad_sitl(
    workdir: Path | str | None = None,
    params: dict[str, float] | None = None,
    speedup: float | str = 10,
    extra: tuple[str, ...] = (),
    autopilot: str = "ardupilot",
) -> QuadSitl:
    """``quad-sitl run`` in ``workdir`` (a new temporary folder if None: its parameter file and
    mission are kept there), on a free port, with ``params`` set, at ``speedup``."""
    folder = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="sitl-"))
    folder.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    args = ["run", "--out", f"udp:127.0.0.1:{port}", "--state-dir", str(folder),
            "--speedup", str(speedup), "--quiet", "--autopilot", autopilot, *extra]  # fmt: skip
    pf = _params_file(folder, params)
    if pf is not None:
        args += ["--params", str(pf)]
    log = folder / f"quad-sitl-{port}.log"
    with log.open("w") as out:
        proc = subprocess.Popen(cli_command(*args), stdout=out, stderr=subprocess.STDOUT,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})  # fmt: skip
    cls = QuadSitlPx4 if autopilot == "px4" else QuadSitl

    def connect() -> QuadSitl:
        v = cls(proc, port, folder, log, _speed(speedup))
        v.request_streams()
        return v

    return _connected(proc, connect)


def px4_binary(binary: str | Path | None = None) -> Path | None:
    """PX4's SITL binary given, or named by QUAD_SITL_PX4, or None."""
    b = binary or os.environ.get(PX4_ENV)
    return Path(b).resolve() if b else None


def start_px4(
    binary: str | Path | None = None,
    workdir: Path | str | None = None,
    params: dict[str, float] | None = None,
    speedup: float = 10,
) -> Px4Sitl:
    """PX4 SITL from ``binary`` (``build/px4_sitl_default/bin/px4``, or QUAD_SITL_PX4) with
    its SIH quadrotor, headless, as instance N in ``workdir`` (its parameters and logs are
    kept there), N chosen so that its API port 14540 + N is free; ``params`` set over
    MAVLink once it heartbeats. PX4's start-up stretches its link timeouts by the speed
    factor; they are set back to PX4's defaults (or ``params``), as quad-sitl keeps them."""
    exe = px4_binary(binary)
    if exe is None:
        raise SitlError(f"no PX4 binary: pass one or set {PX4_ENV}")
    proc, port, folder, log = launch_px4(exe, workdir, speedup)

    def connect() -> Px4Sitl:
        v = Px4Sitl(proc, port, folder, log, float(speedup))
        v.request_streams()
        for name, value in {"COM_DL_LOSS_T": 10, "COM_OF_LOSS_T": 1.0, **(params or {})}.items():
            v.get_param(name)
            v.set_param(name, value)
        return v

    return _connected(proc, connect)


def launch_px4(
    exe: Path, workdir: Path | str | None = None, speedup: float = 10
) -> tuple[subprocess.Popen, int, Path, Path]:
    """PX4 SITL's process alone, for a client of one's own (MAVSDK) on its API port: returns
    (process, the port it sends to, its folder, its log)."""
    folder = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="px4-"))
    folder.mkdir(parents=True, exist_ok=True)
    instance, lock = _free_px4_instance()
    env = {**os.environ, "HEADLESS": "1", "PX4_SIM_MODEL": "sihsim_quadx",
           "PX4_SIMULATOR": "sihsim", "PX4_SIM_SPEED_FACTOR": f"{speedup:g}"}  # fmt: skip
    log = folder / f"px4-{instance}.log"
    with log.open("w") as out:
        proc = subprocess.Popen([str(exe), "-d", "-i", str(instance), "-w", str(folder),
                                 str(exe.parents[1] / "etc")], cwd=folder, env=env,
                                stdout=out, stderr=subprocess.STDOUT)  # fmt: skip
    proc.instance_lock = lock  # held as long as the process object is
    return proc, 14540 + instance, folder, log


def _free_px4_instance():
    """(N, its lock): an instance N whose ports (14540 + N, and PX4's own 14580 + N,
    18570 + N) are free, held by a lock file until the lock is closed, so that tests in
    parallel processes never take the same one before its PX4 has bound them."""
    import fcntl

    for n in range(1, 200):
        lock = open(Path(tempfile.gettempdir()) / f"quad-sitl-px4-{n}.lock", "w")  # noqa: SIM115
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            for port in (14540 + n, 14580 + n, 18570 + n):
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                    s.bind(("127.0.0.1", port))
        except OSError:
            lock.close()
            continue
        return n, lock
    raise SitlError("no free PX4 instance ports")


def arducopter_binary(binary: str | Path | None = None) -> Path | None:
    """The ArduCopter SITL binary given, or named by QUAD_SITL_ARDUCOPTER, or None."""
    b = binary or os.environ.get(ARDUCOPTER_ENV)
    return Path(b).resolve() if b else None


def start_arducopter(
    binary: str | Path | None = None,
    workdir: Path | str | None = None,
    params: dict[str, float] | None = None,
    speedup: float = 10,
) -> ArduCopterSitl:
    """ArduCopter SITL from ``binary`` (or QUAD_SITL_ARDUCOPTER) in ``workdir`` (its eeprom.bin
    is written there), frame "+", home at CMAC, ArduPilot's copter defaults plus logging off
    and ``params``, sending to a free port on loopback. Set a mode only after ``wait_ready``:
    ArduCopter sets its INITIAL_MODE at the end of its start-up, over any mode set before.
    Its instance number is drawn from the
    port, so several run side by side."""
    exe = arducopter_binary(binary)
    if exe is None:
        raise SitlError(f"no ArduCopter binary: pass one or set {ARDUCOPTER_ENV}")
    tree = exe.parents[3]  # build/sitl/bin/arducopter in the source tree
    folder = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="ac-"))
    folder.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    base = {"LOG_BACKEND_TYPE": 0, **(params or {})}  # logging off
    pf = _params_file(folder, base)
    defaults = tree / "Tools/autotest/default_params/copter.parm"
    local = folder / "copter.parm"
    shutil.copy(defaults, local)
    instance = port % 200 + 10
    home = ",".join(f"{v:g}" for v in HOME)
    log = folder / f"arducopter-{port}.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [str(exe), "--model", "+", "--speedup", str(speedup), "--home", home,
             "--defaults", f"{local},{pf}", "-I", str(instance), "-w",
             "--serial0", f"udpclient:127.0.0.1:{port}"],
            cwd=folder, stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip

    def connect() -> ArduCopterSitl:
        v = ArduCopterSitl(proc, port, folder, log, float(speedup))
        v.request_streams()
        return v

    return _connected(proc, connect)
