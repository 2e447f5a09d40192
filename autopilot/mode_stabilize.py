"""STABILIZE (0): the pilot flies the attitude; the paper's attitude loop, eq. (7), holds it.

The roll and pitch sticks ask for a lean up to ANGLE_MAX (the horizontal loop released to
them), the yaw stick for a turn rate up to PILOT_Y_RATE, and the throttle is the collective
itself, mid-stick at hover (``mode.throttle_to_thrust``), with the tilt compensation the loop
adds. No sticks: the vehicle levels, keeps its heading, and holds the collective of hover.
"""

from __future__ import annotations

from quad_sitl.autopilot.cascade import XY, Z
from quad_sitl.autopilot.mode import (
    FlightMode,
    Mode,
    lean_from_sticks,
    steer_heading,
    throttle_to_thrust,
)
from quad_sitl.autopilot.pilot import Sticks

THROTTLE_LIFT = 0.05  # of the stick: above this, armed on the ground, the vehicle is flying


class Stabilize(FlightMode):
    mode = Mode.STABILIZE
    pilot = True
    manual_throttle = True

    def enter(self) -> str | None:
        if not self.fc.flying:
            self.fc.idle()
        return None

    def update(self, dt: float) -> None:
        fc = self.fc
        if not fc.armed:
            return
        s = fc.sticks or (Sticks(throttle=0.5) if fc.flying else Sticks())
        p = fc.params
        ref = fc.ref
        if not fc.flying:
            if s.throttle <= THROTTLE_LIFT:
                return
            fc.takeoff_started()
            fc.event("info", "Takeoff by throttle")
        ref.xy = XY.ATTITUDE
        ref.phi, ref.theta = lean_from_sticks(s, p)
        af = fc.sim.nominal
        ref.z_mode = Z.THRUST
        ref.thrust = throttle_to_thrust(s, af.hover_thrust, p["MIX_THR_MAX"] * af.max_thrust)
        steer_heading(fc, s)
