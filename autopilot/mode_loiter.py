"""LOITER (5): hold position; a pilot's sticks move the vehicle, which brakes when let go.

Without sticks the vehicle holds where it stopped. With them: the roll and pitch sticks ask
for a horizontal velocity in the body frame, up to LOIT_SPEED, reached at LOIT_ACC_MAX; the
throttle asks for a climb rate as ALT_HOLD's; the yaw stick turns at up to PILOT_Y_RATE. Let
go, the vehicle waits LOIT_BRK_DELAY, brakes at LOIT_BRK_ACCEL and holds where it stops
(ArduCopter's AC_Loiter, as speed and acceleration limits on the paper's shaper).
"""

from __future__ import annotations

import math

from quad_sitl.autopilot.cascade import XY, Yaw, Z
from quad_sitl.autopilot.mode import (
    FlightMode,
    Mode,
    climb_rate_from_throttle,
    pilot_z_limits,
    steer_heading,
)
from quad_sitl.autopilot.pilot import Sticks


def pilot_takeoff(fc, s: Sticks) -> bool:
    """Throttle raised above the dead band while armed on the ground: take off, to
    PILOT_TKOFF_ALT if set, else climbing as the stick asks (ArduCopter's pilot takeoff).
    Returns whether the vehicle is (now) flying."""
    if fc.flying:
        return True
    if climb_rate_from_throttle(s, fc.params) <= 0.0 or not fc.armed:
        return False
    x = fc.state
    fc.sim.cascade.reset(x[0], x[1], x[2])
    ref = fc.ref
    ref.x, ref.y, ref.psi = x[0], x[1], x[5]
    ref.xy, ref.yaw = XY.POSITION, Yaw.ANGLE
    altitude = fc.params["PILOT_TKOFF_ALT"] / 100.0
    if altitude > 0:
        ref.z_mode, ref.z, ref.vz = Z.POSITION, fc.home[2] + altitude, 0.0
        fc.climbing_to(ref.z)
    else:
        ref.z_mode = Z.VELOCITY
        fc.climbing_to(None)
        fc.takeoff_started()
    fc.event("info", "Takeoff by throttle")
    return True


class Loiter(FlightMode):
    mode = Mode.LOITER
    pilot = True

    def __init__(self, fc) -> None:
        super().__init__(fc)
        self._released_at: float | None = None  # s, when the sticks last centred
        self._braking = False

    def enter(self) -> str | None:
        self._released_at = None
        self._braking = False
        return self.hold_or_idle()

    def update(self, dt: float) -> None:
        fc = self.fc
        s = fc.sticks
        if s is None or not fc.armed:
            return
        if not pilot_takeoff(fc, s):
            return
        p = fc.params
        ref = fc.ref
        if fc.landed_state.name != "TAKEOFF":
            rate = climb_rate_from_throttle(s, p)
            if rate != 0.0 or ref.z_mode is Z.VELOCITY:
                ref.z_mode, ref.vz, ref.limits_z = Z.VELOCITY, rate, pilot_z_limits(p)
                if rate == 0.0:  # the stick back in the band: hold this height
                    fc.sim.cascade.start_from(fc.state, horizontal=False)
                    ref.z_mode, ref.z, ref.vz = Z.POSITION, fc.state[2], 0.0
        steer_heading(fc, s)
        speed, acc = p["LOIT_SPEED"] / 100.0, p["LOIT_ACC_MAX"] / 100.0
        if s.roll != 0.0 or s.pitch != 0.0:
            # body frame: stick forward (pitch -1) is forward, roll right is right (-y in NWU)
            psi = fc.state[5]
            fwd, right = -s.pitch * speed, s.roll * speed
            vx = fwd * math.cos(psi) + right * math.sin(psi)
            vy = fwd * math.sin(psi) - right * math.cos(psi)
            if ref.xy is not XY.VELOCITY:
                fc.sim.cascade.start_from(fc.state, vertical=False)
            ref.xy, ref.vx, ref.vy = XY.VELOCITY, vx, vy
            ref.limits_xy, ref.limits_y = fc.xy_limits(speed, acc), None
            self._released_at, self._braking = None, False
            return
        if ref.xy is XY.VELOCITY and not self._braking:
            if self._released_at is None:
                self._released_at = fc.t
                ref.vx = ref.vy = 0.0  # the sticks centred: coast, then brake
                ref.limits_xy, ref.limits_y = fc.xy_limits(speed, 1e-3), None
            elif fc.t - self._released_at >= p["LOIT_BRK_DELAY"]:
                self._braking = True
                brake = fc.xy_limits(speed, p["LOIT_BRK_ACCEL"] / 100.0)
                psi = ref.psi if ref.yaw is Yaw.ANGLE else fc.state[5]
                z, z_mode = ref.z, ref.z_mode
                fc.hold_position(brake)
                ref.psi = psi
                if z_mode is Z.POSITION:
                    ref.z = z
