"""POSHOLD (16): the pilot leans the vehicle directly; let go, it brakes and holds position.

With the roll or pitch stick off centre the horizontal loop is released to the sticks' lean,
as ALT_HOLD's; centred, the vehicle brakes from its motion at POS_ACC_MAX and holds where it
stops (ArduCopter brakes by a lean rate, PHLD_BRAKE_RATE; here the shaper brakes). The
throttle and yaw as ALT_HOLD's.
"""

from __future__ import annotations

from quad_sitl.autopilot.cascade import XY
from quad_sitl.autopilot.mode import FlightMode, Mode, lean_from_sticks, steer_heading
from quad_sitl.autopilot.mode_alt_hold import hold_or_climb
from quad_sitl.autopilot.mode_loiter import pilot_takeoff
from quad_sitl.autopilot.pilot import Sticks


class PosHold(FlightMode):
    mode = Mode.POSHOLD
    pilot = True

    def enter(self) -> str | None:
        return self.hold_or_idle()

    def update(self, dt: float) -> None:
        fc = self.fc
        if not fc.armed:
            return
        s = fc.sticks or Sticks(throttle=0.5)
        if not pilot_takeoff(fc, s):
            return
        p = fc.params
        ref = fc.ref
        if s.roll != 0.0 or s.pitch != 0.0:
            ref.xy = XY.ATTITUDE
            ref.phi, ref.theta = lean_from_sticks(s, p)
        elif ref.xy is XY.ATTITUDE:  # let go: brake and hold
            z, z_mode, vz = ref.z, ref.z_mode, ref.vz
            psi = fc.state[5]
            fc.hold_position()
            ref.z, ref.z_mode, ref.vz, ref.psi = z, z_mode, vz, psi
        hold_or_climb(fc, s)
        steer_heading(fc, s)
