"""The flight-mode interface: one small class per ArduCopter mode, one file each (mode_*.py).

A mode turns what it is asked (setpoints, sticks, a mission) into the ``Reference`` the
cascade tracks, and says when it is done. ``FlightController`` (flight.py) owns the arming,
the failsafes and the switching; a mode sees it through ``self.fc``.

Contract:

- ``enter()``: called on a switch to the mode; returns None, or why the mode refuses (AUTO
  without a mission), in which case the vehicle stays in its mode;
- ``update(dt)``: called at the mode rate (50 Hz) with the seconds since the last call;
- ``exit()``: called when another mode takes over;
- ``landed()``: called when the land detector completes a landing in the mode.

Also here: the stick shaping the pilot's modes share, as ArduCopter does it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from quad_sitl.autopilot.cascade import Yaw
from quad_sitl.autopilot.pilot import Sticks
from quad_sitl.autopilot.shaping import ShaperLimits

if TYPE_CHECKING:
    from quad_sitl.autopilot.flight import FlightController


class Mode(enum.IntEnum):
    """ArduCopter's mode numbers, for the modes this vehicle has."""

    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    POSHOLD = 16
    BRAKE = 17


class FlightMode:
    """One mode. Subclasses set ``mode`` and may set the flags below."""

    mode: ClassVar[Mode]
    pilot: ClassVar[bool] = False  # the pilot flies it with the sticks (radio failsafe)
    armable: ClassVar[bool] = True  # the vehicle may arm in it (ArduCopter's allows_arming)
    landing: ClassVar[bool] = False  # it is landing the vehicle (FS_OPTIONS' continue bit)
    manual_throttle: ClassVar[bool] = False  # the throttle stick is the collective (STABILIZE)

    def __init__(self, fc: FlightController) -> None:
        self.fc = fc

    def enter(self) -> str | None:
        return None

    def update(self, dt: float) -> None:
        pass

    def hold_or_idle(self) -> None:
        """On entry: flying, stop where the vehicle can and hold; on the ground, idle."""
        if self.fc.flying:
            self.fc.hold_position()
        else:
            self.fc.idle()

    def exit(self) -> None:
        pass

    def landed(self) -> None:
        """The land detector has completed a landing: a mode that is landing disarms (as
        ArduCopter's LAND, RTL and AUTO's NAV_LAND), any other idles the motors on the ground
        until it takes off again."""
        if self.landing_now:
            self.fc.disarm_landed()
        else:
            self.fc.idle()

    @property
    def landing_now(self) -> bool:
        """Whether it is landing at this moment (RTL's last stage, AUTO's NAV_LAND)."""
        return self.landing


@dataclass
class YawSlew:
    """A turn of the heading reference to ``target`` [rad, paper frame] at ``rate`` [rad/s]
    (CONDITION_YAW's param2), by the shorter way round."""

    target: float
    rate: float

    def step(self, psi: float, dt: float) -> tuple[float, bool]:
        """The heading reference after ``dt`` s from ``psi``, and whether it is there."""
        d = (self.target - psi + math.pi) % (2.0 * math.pi) - math.pi
        if abs(d) <= self.rate * dt:
            return self.target, True
        return psi + math.copysign(self.rate * dt, d), False


# --- what the pilot's modes share ------------------------------------------------------------


def lean_from_sticks(s: Sticks, p) -> tuple[float, float]:
    """(phi_r, theta_r) [rad] in the paper's frame: the sticks' lean up to ANGLE_MAX, scaled
    together so that a diagonal stick leans no further than ANGLE_MAX (ArduCopter's
    get_pilot_desired_lean_angles)."""
    angle_max = math.radians(p["ANGLE_MAX"] / 100.0)
    roll, pitch = s.roll * angle_max, s.pitch * angle_max
    total = math.hypot(roll, pitch)
    if total > angle_max:
        roll, pitch = roll * angle_max / total, pitch * angle_max / total
    return roll, -pitch  # stick back is nose up: -theta in the paper's frame


def steer_heading(fc, s: Sticks) -> None:
    """The yaw stick turns the heading at its rate; let go, the heading is held where it is."""
    ref = fc.ref
    if s.yaw != 0.0:
        ref.yaw, ref.psi_rate = Yaw.RATE, yaw_rate_from_stick(s, fc.params)
    elif ref.yaw is Yaw.RATE:
        ref.yaw, ref.psi = Yaw.ANGLE, fc.state[5]


def yaw_rate_from_stick(s: Sticks, p) -> float:
    """The heading rate [rad/s, paper frame] of the yaw stick: PILOT_Y_RATE at full stick."""
    return -math.radians(p["PILOT_Y_RATE"]) * s.yaw  # clockwise from above is -psi'


def climb_rate_from_throttle(s: Sticks, p) -> float:
    """The climb rate [m/s] of the throttle in ALT_HOLD, LOITER and POSHOLD: 0 in the dead
    band THR_DZ (of 1000) around mid-stick, PILOT_SPEED_UP at full, PILOT_SPEED_DN (or UP, if
    0) at zero (ArduCopter's get_pilot_desired_climb_rate)."""
    dz = p["THR_DZ"] / 1000.0
    up = p["PILOT_SPEED_UP"] / 100.0
    dn = (p["PILOT_SPEED_DN"] or p["PILOT_SPEED_UP"]) / 100.0
    mid_hi, mid_lo = 0.5 + dz, 0.5 - dz
    if s.throttle > mid_hi:
        return up * (s.throttle - mid_hi) / max(1.0 - mid_hi, 1e-6)
    if s.throttle < mid_lo:
        return -dn * (mid_lo - s.throttle) / max(mid_lo, 1e-6)
    return 0.0


def pilot_z_limits(p) -> ShaperLimits:
    """The vertical shaper's limits under the pilot: PILOT_SPEED_UP/DN, PILOT_ACCEL_Z."""
    up = p["PILOT_SPEED_UP"] / 100.0
    dn = (p["PILOT_SPEED_DN"] or p["PILOT_SPEED_UP"]) / 100.0
    return ShaperLimits(up, dn, p["PILOT_ACCEL_Z"] / 100.0)


def throttle_to_thrust(s: Sticks, hover: float, thrust_max: float) -> float:
    """STABILIZE's collective [N]: mid-stick hovers, the curve linear below and above it up to
    ``thrust_max`` [N] (ArduCopter's throttle curve with its mid at hover)."""
    if s.throttle <= 0.5:
        return 2.0 * s.throttle * hover
    return hover + (s.throttle - 0.5) * 2.0 * (thrust_max - hover)
