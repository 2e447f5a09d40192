"""ALT_HOLD (2): the pilot flies the attitude, the vehicle holds its height.

The roll, pitch and yaw sticks as STABILIZE's; the throttle asks for a climb rate with a dead
band around mid-stick (``mode.climb_rate_from_throttle``: THR_DZ, PILOT_SPEED_UP and _DN), and
in the band the height is held.
"""

from __future__ import annotations

from quad_sitl.autopilot.cascade import XY, Z
from quad_sitl.autopilot.mode import (
    FlightMode,
    Mode,
    climb_rate_from_throttle,
    lean_from_sticks,
    pilot_z_limits,
    steer_heading,
)
from quad_sitl.autopilot.mode_loiter import pilot_takeoff
from quad_sitl.autopilot.pilot import Sticks


def hold_or_climb(fc, s: Sticks) -> None:
    """The throttle's climb rate, or the height held inside the dead band."""
    p = fc.params
    ref = fc.ref
    if fc.landed_state.name == "TAKEOFF":
        return
    rate = climb_rate_from_throttle(s, p)
    if rate != 0.0:
        if ref.z_mode is not Z.VELOCITY:
            fc.sim.cascade.start_from(fc.state, horizontal=False)
        ref.z_mode, ref.vz, ref.limits_z = Z.VELOCITY, rate, pilot_z_limits(p)
    elif ref.z_mode is not Z.POSITION:
        fc.sim.cascade.start_from(fc.state, horizontal=False)
        ref.z_mode, ref.z, ref.vz, ref.limits_z = Z.POSITION, fc.state[2], 0.0, None


class AltHold(FlightMode):
    mode = Mode.ALT_HOLD
    pilot = True

    def enter(self) -> str | None:
        fc = self.fc
        if fc.flying:
            x = fc.state
            fc.sim.cascade.start_from(x, horizontal=False)
            fc.ref.z_mode, fc.ref.z, fc.ref.vz = Z.POSITION, x[2], 0.0
        else:
            fc.idle()
        return None

    def update(self, dt: float) -> None:
        fc = self.fc
        if not fc.armed:
            return
        s = fc.sticks or Sticks(throttle=0.5)
        if not pilot_takeoff(fc, s):
            return
        p = fc.params
        ref = fc.ref
        ref.xy = XY.ATTITUDE
        ref.phi, ref.theta = lean_from_sticks(s, p)
        hold_or_climb(fc, s)
        steer_heading(fc, s)
