"""BRAKE (17): stop as fast as the shaper allows (POS_ACC_MAX) and hold there."""

from __future__ import annotations

from quad_sitl.autopilot.mode import FlightMode, Mode


class Brake(FlightMode):
    mode = Mode.BRAKE
    armable = False

    def enter(self) -> str | None:
        return self.hold_or_idle()
