"""AUTO (3): fly the stored mission, as ArduCopter's AP_Mission runs it.

Navigation commands (waypoints, loiters, takeoff, land, RTL, delay) are flown one at a time;
the commands that follow one, up to the next, run while it flies: DO commands at once,
CONDITION commands holding back the DO commands after them until they are met. DO_JUMP is
taken when the next navigation command is looked for, counting its repeats (-1 for ever).

How a leg becomes the reference that eq. (6) tracks: from where the last leg ended (or the
vehicle's stopping point) to the waypoint, a point, the carrot, is moved along the straight
line by a one-dimensional square-root shaper (``shaping.AxisShaper``) at the leg's speed
(WPNAV_SPEED horizontally, WPNAV_SPEED_UP and _DN vertically, whichever binds first for the
leg's direction, or DO_CHANGE_SPEED's) and acceleration (WPNAV_ACCEL, at most POS_ACC_MAX).
The carrot, with its velocity as a feed-forward, is the target of the cascade's own shapers,
which follow it without lag, so the vehicle flies the line. A waypoint is reached within its
acceptance radius (param2, else WPNAV_RADIUS); with no hold time and a waypoint next, the
vehicle passes through it, the next leg starting at the speed it carries.
"""

from __future__ import annotations

import math
from collections import deque

from quad_sitl.autopilot.cascade import XY, Yaw, Z
from quad_sitl.autopilot.mission import (
    CONDITION_DELAY,
    CONDITION_DISTANCE,
    CONDITION_YAW,
    DO_CHANGE_SPEED,
    DO_JUMP,
    DO_SET_HOME,
    DO_SET_ROI,
    DO_SET_ROI_LOCATION,
    DO_SET_ROI_NONE,
    NAV_COMMANDS,
    NAV_DELAY,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_LOITER_TURNS,
    NAV_LOITER_UNLIM,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    STORED,
    Item,
    local_position,
)
from quad_sitl.autopilot.mode import FlightMode, Mode, YawSlew
from quad_sitl.autopilot.mode_land import descent
from quad_sitl.autopilot.mode_rtl import Rtl
from quad_sitl.autopilot.shaping import AxisShaper, ShaperLimits

NAMES = {NAV_WAYPOINT: "WP", NAV_LOITER_UNLIM: "LoitUnlim", NAV_LOITER_TURNS: "LoitTurns",
         NAV_LOITER_TIME: "LoitTime", NAV_RETURN_TO_LAUNCH: "RTL", NAV_LAND: "Land",
         NAV_TAKEOFF: "Takeoff", NAV_DELAY: "Delay"}  # fmt: skip
TAKEOFF_DONE_M = 0.5  # m below the takeoff altitude at which it is reached
YAW_DONE_RAD = math.radians(2.0)
CIRCLE_RATE = math.radians(20.0)  # rad/s, ArduCopter's CIRCLE_RATE default
STATE_NO_MISSION, STATE_NOT_STARTED, STATE_ACTIVE, STATE_PAUSED, STATE_COMPLETE = 1, 2, 3, 4, 5


class Leg:
    """The carrot on a straight leg from ``start`` to ``end`` (NWU m)."""

    def __init__(self, start, end, limits: ShaperLimits, v0: float = 0.0) -> None:
        self.start = start
        d = [e - s for s, e in zip(start, end, strict=True)]
        self.length = math.sqrt(sum(c * c for c in d))
        self.u = [c / self.length for c in d] if self.length > 1e-9 else [0.0, 0.0, 0.0]
        self.lim = limits
        self.s = AxisShaper()
        self.s.reset(0.0, max(0.0, min(v0, limits.vel_up)), 0.0, limits)

    def update(self, dt: float) -> tuple[list[float], list[float]]:
        self.s.update(self.length, dt, self.lim)
        r, v = self.s.r, self.s.v
        return [s + u * r for s, u in zip(self.start, self.u, strict=True)], [u * v for u in self.u]

    @property
    def done(self) -> bool:
        return self.s.r >= self.length - 1e-3 and abs(self.s.v) < 1e-2


class Auto(FlightMode):
    mode = Mode.AUTO
    armable = False

    def __init__(self, fc) -> None:
        super().__init__(fc)
        self.reached: deque[int] = deque(maxlen=100)  # seqs completed, for MISSION_ITEM_REACHED
        self.started = False
        self._nav: Item | None = None
        self._nav_seq = 0
        self._leg: Leg | None = None
        self._phase = ""
        self._since = 0.0
        self._do_seq = 0  # next DO/CONDITION command after the nav one
        self._jump_do: int | None = None  # a DO past a finished DO_JUMP, started with the nav
        self._slew: YawSlew | None = None  # CONDITION_YAW turning at its rate
        self._condition: tuple[Item, float, int] | None = None  # (item, since [s], seq)
        self._speed_xy: float | None = None  # m/s, DO_CHANGE_SPEED's
        self._speed_up: float | None = None
        self._speed_dn: float | None = None
        self._roi: tuple[float, float, float] | None = None
        self._target = (0.0, 0.0, 0.0)
        self._rtl: Rtl | None = None
        self._turned = 0.0
        self._angle = 0.0

    # --- entering ------------------------------------------------------------------------

    def enter(self) -> str | None:
        fc = self.fc
        m = fc.mission
        if not m.items:
            return "Auto: mission is empty"
        # MIS_RESTART 1 starts over; 0 resumes where it left, or where the pointer was moved
        if fc.params["MIS_RESTART"] or m.complete or not (self.started or m.pointer_set):
            m.restart()
        if fc.armed and not fc.flying:
            first = self._next_nav(m.current, dry=True)
            if first is None or m.item(first).command != NAV_TAKEOFF:
                return "Auto: Missing Takeoff Cmd"
        self._speed_xy = self._speed_up = self._speed_dn = None
        self._roi = None
        self.started = True
        if fc.armed:
            self._start(m.current)
        return None

    def exit(self) -> None:
        self._leg = None

    def goto_item(self, seq: int) -> None:
        """Fly item ``seq`` now (MISSION_SET_CURRENT while in AUTO): from where the vehicle
        is, as ArduCopter starts the new command."""
        self._leg = None
        if self.fc.flying:
            self._start(seq)

    def mission_changed(self, seq: int) -> None:
        """A new mission was accepted while this one flew: carry on from item ``seq`` of the
        new one (its last item if it is shorter), as ArduPilot keeps its place."""
        m = self.fc.mission
        if not m.items:
            self._finish()
            return
        m.set_current(min(seq, len(m.items)))
        self.goto_item(m.current)

    @property
    def landing_now(self) -> bool:
        if self._rtl is not None:
            return self._rtl.landing_now
        return self._nav is not None and self._nav.command == NAV_LAND and self._phase == "land"

    def mission_state(self) -> tuple[int, int]:
        """(MISSION_CURRENT's mission_state, mission_mode): 1 in AUTO, 2 suspended."""
        m = self.fc.mission
        in_auto = self.fc.mode is Mode.AUTO
        if not m.items:
            state = STATE_NO_MISSION
        elif m.complete:
            state = STATE_COMPLETE
        elif not self.started:
            state = STATE_NOT_STARTED
        else:
            state = STATE_ACTIVE if in_auto else STATE_PAUSED
        return state, 1 if in_auto else 2

    # --- commands ------------------------------------------------------------------------

    def _next_nav(self, seq: int, dry: bool = False) -> int | None:
        """The first navigation command from ``seq`` on, taking DO_JUMPs (and counting them,
        unless ``dry``). The first DO command found past a finished DO_JUMP is kept in
        ``_jump_do``, to start with that navigation command, as ArduPilot's mission does
        (``_run_do`` stops at a DO_JUMP, so nothing else would run it)."""
        m = self.fc.mission
        hops = 0
        past_jump, first_do = False, None
        while 1 <= seq <= len(m.items) and hops < 10 * len(m.items) + 10:
            hops += 1
            it = m.item(seq)
            if it.command in NAV_COMMANDS:
                if not dry and first_do is not None:
                    self._jump_do = first_do
                return seq
            if it.command == DO_JUMP:
                repeats, done = int(it.param2), m.jumps.get(seq, 0)
                if repeats < 0 or done < repeats:
                    if not dry:
                        m.jumps[seq] = done + 1
                    seq = int(it.param1)
                    continue
                past_jump = True
            elif past_jump and first_do is None:
                first_do = seq
            seq += 1
        return None

    def _start(self, seq: int) -> None:
        fc = self.fc
        m = fc.mission
        nav = self._next_nav(seq)
        if nav is None:
            self._finish()
            return
        m.current = nav
        it = m.item(nav)
        self._nav, self._nav_seq = it, nav
        self._do_seq = nav + 1
        self._condition = self._slew = None
        self._phase = "go"
        self._since = fc.t
        self._rtl = None
        fc.event("info", f"Mission: {nav} {NAMES[it.command]}")
        x = fc.state
        if it.command == NAV_TAKEOFF:
            target = (x[0], x[1], fc.home[2] + it.z)
            if not fc.flying:
                fc.sim.cascade.reset(x[0], x[1], x[2])
                fc.climbing_to(target[2])
            self._go(target)
        elif it.command == NAV_RETURN_TO_LAUNCH:
            self._rtl = Rtl(fc)
            self._rtl.enter()
        elif it.command == NAV_LAND:
            if it.x == 0.0 and it.y == 0.0:
                fc.hold_position()
                self._phase = "land"
            else:
                tx, ty, _ = local_position(it, fc.mission.origin, fc.home, x)
                self._go((tx, ty, fc.ref.z))
        elif it.command == NAV_DELAY:
            fc.hold_position()
            self._phase = "hold"
        else:  # waypoint, loiters
            self._go(local_position(it, fc.mission.origin, fc.home, x))
        if self._jump_do is not None:
            seq, self._jump_do = self._jump_do, None
            self._start_do(m.item(seq), seq)
        self._run_do()

    def _leg_limits(self, u) -> ShaperLimits:
        p = self.fc.params
        h = self._speed_xy or p["WPNAV_SPEED"] / 100.0
        up = self._speed_up or p["WPNAV_SPEED_UP"] / 100.0
        dn = self._speed_dn or p["WPNAV_SPEED_DN"] / 100.0
        horizontal = math.hypot(u[0], u[1])
        speed = h / horizontal if horizontal > 1e-9 else math.inf
        if u[2] > 1e-9:
            speed = min(speed, up / u[2])
        elif u[2] < -1e-9:
            speed = min(speed, dn / -u[2])
        speed = min(speed, h if horizontal > 1e-9 else max(up, dn))
        acc = min(p["WPNAV_ACCEL"] / 100.0, p["POS_ACC_MAX"])
        return ShaperLimits(speed, speed, acc)

    def _go(self, target, v0: float = 0.0) -> None:
        fc = self.fc
        ref = fc.ref
        start = (ref.x, ref.y, ref.z) if ref.positional and ref.z_mode is Z.POSITION else (
            fc.state[0], fc.state[1], fc.state[2])  # fmt: skip
        if self._leg is None or self._phase != "go":
            stop = fc.hold_position() if fc.flying else (fc.state[0], fc.state[1], ref.z)
            start = stop
        self._target = tuple(target)
        leg = Leg(start, target, ShaperLimits(), v0)
        leg.lim = self._leg_limits(leg.u)
        self._leg = leg
        ref.xy, ref.z_mode = XY.POSITION, Z.POSITION
        ref.limits_xy = ref.limits_y = ref.limits_z = None
        d = math.hypot(target[0] - start[0], target[1] - start[1])
        if d > 2.0 and self._roi is None:  # WP_YAW_BEHAVIOR 2: face the next waypoint
            ref.yaw, ref.psi = Yaw.ANGLE, math.atan2(target[1] - start[1], target[0] - start[0])

    def _run_do(self) -> None:
        """DO commands after the current nav one, until a CONDITION holds them back."""
        fc = self.fc
        m = fc.mission
        while self._condition is None and 1 <= self._do_seq <= len(m.items):
            it = m.item(self._do_seq)
            if it.command in NAV_COMMANDS or it.command == DO_JUMP:
                return
            seq = self._do_seq
            self._do_seq += 1
            self._start_do(it, seq)

    def _start_do(self, it: Item, seq: int) -> None:
        """One DO command, or a CONDITION that holds the ones after it back."""
        if it.command in (CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW):
            self._condition = (it, self.fc.t, seq)
            if it.command == CONDITION_YAW:
                self._start_yaw(it)
            self._check_condition()
            return
        self._do(it, seq)

    def _do(self, it: Item, seq: int) -> None:
        fc = self.fc
        if it.command == DO_CHANGE_SPEED:
            self.change_speed(int(it.param1), it.param2)
        elif it.command == DO_SET_HOME:
            x = fc.state
            fc.home = (x[0], x[1], x[2]) if it.param1 == 1 else local_position(
                it, fc.mission.origin, fc.home, x)  # fmt: skip
            fc.event("info", "Home set")
        elif it.command in (DO_SET_ROI_LOCATION, DO_SET_ROI):
            self._roi = local_position(it, fc.mission.origin, fc.home, fc.state)
        elif it.command == DO_SET_ROI_NONE:
            self._roi = None
        elif it.command in STORED:
            fc.event("warning", f"Skipping invalid cmd #{seq}")
            return
        self._complete(seq)

    def change_speed(self, kind: int, speed: float) -> None:
        """DO_CHANGE_SPEED: ``kind`` 0/1 horizontal, 2 climb, 3 descent; ``speed`` [m/s], and
        a speed not above 0 keeps the one in use, as ArduCopter."""
        if not speed > 0:
            return
        if kind in (0, 1):
            self._speed_xy = speed
        elif kind == 2:
            self._speed_up = speed
        elif kind == 3:
            self._speed_dn = speed
        if self._leg is not None:
            self._leg.lim = self._leg_limits(self._leg.u)

    def _start_yaw(self, it: Item) -> None:
        """CONDITION_YAW: to param1 at param2 deg/s (0: as fast as the attitude loop turns)."""
        psi = yaw_target(it.param1, it.param3, it.param4, self.fc.state[5])
        ref = self.fc.ref
        if it.param2 > 0.0:
            start = ref.psi if ref.yaw is Yaw.ANGLE else self.fc.state[5]
            self._slew = YawSlew(psi, math.radians(it.param2))
            ref.yaw, ref.psi = Yaw.ANGLE, start
        else:
            self._slew = None
            ref.yaw, ref.psi = Yaw.ANGLE, psi

    def _check_condition(self) -> None:
        if self._condition is None:
            return
        it, since, seq = self._condition
        fc = self.fc
        x = fc.state
        done = False
        if it.command == CONDITION_DELAY:
            done = fc.t - since >= it.param1
        elif it.command == CONDITION_DISTANCE:
            done = math.dist(x[:3], self._target) <= it.param1
        elif it.command == CONDITION_YAW:
            err = (x[5] - fc.ref.psi + math.pi) % (2 * math.pi) - math.pi
            done = abs(err) < YAW_DONE_RAD and self._slew is None
        if done:
            self._condition = None
            self._complete(seq)

    def _complete(self, seq: int) -> None:
        self.reached.append(seq)
        self.fc.event("info", f"Reached command #{seq}")

    def _finish(self) -> None:
        fc = self.fc
        self._jump_do = None
        fc.mission.complete = True
        self._nav = None
        fc.event("info", "Mission complete")
        if fc.flying:
            fc.hold_position()
        elif fc.armed:
            fc.disarm()

    def landed(self) -> None:
        landing = self.landing_now
        super().landed()
        if landing and not self.fc.armed and self._nav is not None:
            self._nav_done()  # NAV_LAND or RTL: the command is complete

    # --- flying ----------------------------------------------------------------------------

    def update(self, dt: float) -> None:
        fc = self.fc
        if not fc.armed or self._nav is None:
            return
        it = self._nav
        ref = fc.ref
        if self._roi is not None:
            x = fc.state
            if math.hypot(self._roi[0] - x[0], self._roi[1] - x[1]) > 1.0:
                ref.yaw = Yaw.ANGLE
                ref.psi = math.atan2(self._roi[1] - x[1], self._roi[0] - x[0])
        if self._slew is not None:
            ref.psi, done = self._slew.step(ref.psi, dt)
            if done:
                self._slew = None
        self._check_condition()
        self._run_do()
        if it.command == NAV_RETURN_TO_LAUNCH:
            self._rtl.update(dt)
            if not fc.armed:
                self._nav_done()
            return
        if self._phase == "go" and self._leg is not None:
            carrot, v = self._leg.update(dt)
            ref.x, ref.y, ref.z = carrot
            ref.vx, ref.vy, ref.vz = v
            if self._arrived(it):
                self._arrive(it)
            return
        if self._phase == "hold":
            if it.command == NAV_LOITER_UNLIM:
                return
            hold = it.param1 if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_DELAY) else 0
            if fc.t - self._since >= hold:
                self._nav_done()
        elif self._phase == "circle":
            self._circle(it, dt)
        elif self._phase == "land":
            descent(fc)
            if not fc.armed:
                self._nav_done()

    def _radius(self, it: Item) -> float:
        if it.command == NAV_WAYPOINT and it.param2 > 0:
            return it.param2
        return self.fc.params["WPNAV_RADIUS"] / 100.0

    def _arrived(self, it: Item) -> bool:
        x = self.fc.state
        d = math.dist(x[:3], self._target)
        if it.command == NAV_TAKEOFF:
            return x[2] >= self._target[2] - TAKEOFF_DONE_M
        if it.command == NAV_WAYPOINT and self._passes_through(it):
            return d <= self._radius(it)
        return d <= self._radius(it) and self._leg.done

    def _passes_through(self, it: Item) -> bool:
        if it.param1 > 0:
            return False
        nxt = self._next_nav(self._nav_seq + 1, dry=True)
        return nxt is not None and self.fc.mission.item(nxt).command == NAV_WAYPOINT

    def _arrive(self, it: Item) -> None:
        fc = self.fc
        self._since = fc.t
        if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_TAKEOFF):
            if it.command == NAV_TAKEOFF or (it.command == NAV_WAYPOINT and it.param1 <= 0):
                self._nav_done(carry=it.command == NAV_WAYPOINT and self._passes_through(it))
                return
            self._phase = "hold"
        elif it.command == NAV_LOITER_TURNS:
            self._phase = "circle"
            self._turned = 0.0
            x = fc.state
            self._angle = math.atan2(x[1] - self._target[1], x[0] - self._target[0])
        elif it.command == NAV_LAND:
            self._phase = "land"

    def _circle(self, it: Item, dt: float) -> None:
        fc = self.fc
        ref = fc.ref
        radius = max(abs(it.param3), 1.0)
        # p3 < 0: counter-clockwise seen from above, which in NWU is the positive turn
        sense = 1.0 if it.param3 < 0 else -1.0
        rate = min(CIRCLE_RATE, (self._speed_xy or fc.params["WPNAV_SPEED"] / 100.0) / radius)
        rate = min(rate, math.sqrt(0.5 * fc.params["POS_ACC_MAX"] / radius))
        if self._turned == 0.0:  # first, out to the circle
            cx, cy = self._target[0], self._target[1]
            ref.x = cx + radius * math.cos(self._angle)
            ref.y = cy + radius * math.sin(self._angle)
            if math.hypot(fc.state[0] - ref.x, fc.state[1] - ref.y) > 0.5:
                return
        self._angle += sense * rate * dt
        self._turned += rate * dt
        cx, cy = self._target[0], self._target[1]
        ref.x = cx + radius * math.cos(self._angle)
        ref.y = cy + radius * math.sin(self._angle)
        ref.vx = -sense * radius * rate * math.sin(self._angle)
        ref.vy = sense * radius * rate * math.cos(self._angle)
        if self._turned >= 2.0 * math.pi * max(it.param1, 0.0):
            ref.vx = ref.vy = 0.0
            self._nav_done()

    def _nav_done(self, carry: bool = False) -> None:
        """The navigation command is complete: report it, and start the next one (a
        pass-through carries the speed into the next leg)."""
        seq = self._nav_seq
        self._complete(seq)
        fc = self.fc
        v = self._leg.s.v if carry and self._leg is not None else 0.0
        nxt = self._next_nav(seq + 1)
        if nxt is None:
            self._finish()
            return
        if carry and fc.mission.item(nxt).command == NAV_WAYPOINT:
            it = fc.mission.item(nxt)
            fc.mission.current = nxt
            self._nav, self._nav_seq = it, nxt
            self._do_seq = nxt + 1
            self._condition = self._slew = None
            self._phase = "go"
            fc.event("info", f"Mission: {nxt} {NAMES[it.command]}")
            target = local_position(it, fc.mission.origin, fc.home, fc.state)
            start = (fc.ref.x, fc.ref.y, fc.ref.z)
            leg = Leg(start, target, ShaperLimits(), 0.0)
            leg.lim = self._leg_limits(leg.u)
            prev = self._leg
            along = sum(a * b for a, b in zip(prev.u, leg.u, strict=True)) if prev else 0.0
            leg.s.reset(0.0, max(0.0, min(v * along, leg.lim.vel_up)), 0.0, leg.lim)
            self._leg, self._target = leg, tuple(target)
            if self._roi is None and math.hypot(target[0] - start[0], target[1] - start[1]) > 2:
                fc.ref.psi = math.atan2(target[1] - start[1], target[0] - start[0])
            if self._jump_do is not None:
                seq, self._jump_do = self._jump_do, None
                self._start_do(fc.mission.item(seq), seq)
            self._run_do()
            return
        self._start(nxt)


def yaw_target(angle_deg: float, direction: float, relative: float, psi_now: float) -> float:
    """CONDITION_YAW's heading as the paper's psi [rad]: ``angle_deg`` clockwise from north,
    or with ``relative`` = 1 from the current heading, clockwise unless ``direction`` < 0."""
    angle = math.radians(angle_deg)
    if relative != 1:
        return -angle  # MAVLink's yaw is -psi
    return psi_now - (-1.0 if direction < 0 else 1.0) * angle
