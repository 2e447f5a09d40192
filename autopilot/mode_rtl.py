"""RTL (6): climb, return home (or to the nearest rally point), loiter, then land.

As ArduCopter: climb to RTL_ALT above home, or RTL_CLIMB_MIN above where it is if that is
higher (and stay higher if already above), but below the fence's ceiling less FENCE_MARGIN
when the ceiling is on; fly back at RTL_SPEED (WPNAV_SPEED when 0) to the
rally point nearest the vehicle if the rally list has any, else home; loiter RTL_LOIT_TIME
over it; then descend as LAND does, or to RTL_ALT_FINAL and hold there when that is set.
"""

from __future__ import annotations

import math

from quad_sitl.autopilot.cascade import XY, Yaw, Z
from quad_sitl.autopilot.mode import FlightMode, Mode
from quad_sitl.autopilot.mode_land import descent

ARRIVED_M = 0.3  # m: at the return point
SLOW_MS = 0.2  # m/s: and slower than this


class Rtl(FlightMode):
    mode = Mode.RTL
    armable = False

    def __init__(self, fc) -> None:
        super().__init__(fc)
        self.phase = ""
        self._target = (0.0, 0.0, 0.0)  # m, NWU: the return point, at the return height
        self._since = 0.0

    @property
    def landing_now(self) -> bool:
        return self.phase == "land"

    def enter(self) -> str | None:
        fc = self.fc
        if not fc.flying:
            fc.idle()
            self.phase = ""
            return None
        p = fc.params
        x = fc.state
        home_z = fc.home[2]
        climb = max(home_z + p["RTL_ALT"] / 100.0, x[2] + p["RTL_CLIMB_MIN"] / 100.0)
        stop = fc.hold_position()
        tx, ty, tz = fc.mission.rally_point_nearest(stop[0], stop[1], fc.home)
        if tz is not None:
            climb = max(climb, tz)
        # Below the fence's ceiling less its margin, but never a descent (ModeRTL's
        # compute_return_target): a return through the ceiling would breach it.
        ceiling = fc.fence.safe_ceiling(fc.home, p)
        if ceiling is not None:
            climb = min(climb, ceiling)
        climb = max(climb, x[2])
        fc.ref.z = climb
        self._target = (tx, ty, climb)
        self.phase = "climb"
        return None

    def return_at(self, z: float) -> None:
        """Return at height ``z`` [m, world] instead of RTL_ALT's rule, or where the vehicle
        is if higher: for a caller with a rule of its own (PX4's cone, mavlink_io/px4.py).
        Only before the climb has ended."""
        if self.phase != "climb":
            return
        z = max(z, self.fc.state[2])
        self.fc.ref.z = z
        self._target = (self._target[0], self._target[1], z)

    def update(self, dt: float) -> None:
        fc = self.fc
        if not (fc.armed and fc.flying):
            return
        p = fc.params
        ref = fc.ref
        x = fc.state
        if self.phase == "climb" and x[2] >= ref.z - ARRIVED_M:
            self.phase = "return"
            speed = (p["RTL_SPEED"] or p["WPNAV_SPEED"]) / 100.0
            ref.limits_xy, ref.limits_y = fc.xy_limits(speed), None
            ref.x, ref.y = self._target[0], self._target[1]
            ref.xy, ref.yaw = XY.POSITION, Yaw.ANGLE
        elif self.phase == "return":
            near = math.hypot(x[0] - ref.x, x[1] - ref.y) < ARRIVED_M
            if near and math.hypot(x[6], x[7]) < SLOW_MS:
                self.phase, self._since = "loiter", fc.t
        elif self.phase == "loiter" and fc.t - self._since >= p["RTL_LOIT_TIME"] / 1000.0:
            final = p["RTL_ALT_FINAL"] / 100.0
            if final > 0:
                self.phase = "final"
                ref.z_mode, ref.z, ref.vz = Z.POSITION, fc.home[2] + final, 0.0
            else:
                self.phase = "land"
        if self.phase == "land":
            descent(fc)
