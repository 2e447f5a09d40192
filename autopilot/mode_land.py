"""LAND (9): descend where the vehicle is; the land detector's landing disarms.

The descent is a climb-rate command to the vertical shaper: WPNAV_SPEED_DN (or
LAND_SPEED_HIGH, if set) above LAND_ALT_LOW, LAND_SPEED below it. The horizontal position is
held where the mode began (or, for AUTO's NAV_LAND with a position, where it was flown to).
Touchdown is the land detector's (``land_detector.py``): the flight controller disarms when
it completes a landing in a mode that is landing.
"""

from __future__ import annotations

from quad_sitl.autopilot.cascade import Z
from quad_sitl.autopilot.mode import FlightMode, Mode


def descent(fc) -> None:
    """Set the vertical reference to descend as LAND does."""
    p = fc.params
    ref = fc.ref
    height = fc.state[2] - fc.home[2]
    high = p["LAND_SPEED_HIGH"] or p["WPNAV_SPEED_DN"]
    speed = (high if height > p["LAND_ALT_LOW"] / 100.0 else p["LAND_SPEED"]) / 100.0
    ref.z_mode, ref.vz = Z.VELOCITY, -speed
    ref.limits_z = None


class Land(FlightMode):
    mode = Mode.LAND
    armable = False
    landing = True

    def enter(self) -> str | None:
        return self.hold_or_idle()

    def update(self, dt: float) -> None:
        if self.fc.armed and self.fc.flying:
            descent(self.fc)
