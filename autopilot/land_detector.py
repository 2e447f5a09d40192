"""The land detector: whether the armed vehicle is on the ground, as ArduCopter decides it.

ArduCopter (``ArduCopter/land_detector.cpp``) never asks a sensor "are we on the ground?":
barometers lie in ground effect, and uneven ground tilts the airframe. It asks the
controller instead. A vehicle whose collective is at its floor (the controller wants to go
down and cannot), with no large lean asked, whose vertical speed is under 1 m/s and whose
acceleration (low-passed at 1 Hz) is under 1 m/s², has landed once that has held for a
second; after 0.2 s it has *maybe* landed. The same test runs in every mode, so a landing by
the sticks, by a GUIDED descent or by LAND is one landing.

A takeoff is the flight mode's to declare (``takeoff``): the detector only sets
``land_complete``. Disarmed, the vehicle is always landed.

Contract: ``update(dt, ...)`` at the mode rate with the seconds since the last call and the
signals named below; it returns True on the call that completes a landing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

TRIGGER_S = 1.0  # s the landed test must hold (LAND_DETECTOR_TRIGGER_SEC)
MAYBE_S = 0.2  # s for maybe_landed (LAND_DETECTOR_MAYBE_TRIGGER_SEC)
ACCEL_MAX = 1.0  # m/s², filtered acceleration below this (LAND_DETECTOR_ACCEL_MAX)
ACCEL_CUTOFF_HZ = 1.0  # Hz, that filter's cut-off (LAND_DETECTOR_ACCEL_LPF_CUTOFF)
VZ_MAX = 1.0  # m/s, vertical speed below this (LAND_DETECTOR_VEL_Z_MAX)
LEAN_REQUEST_MAX = math.radians(
    15.0
)  # rad: a larger lean asked is flying (LAND_CHECK_LARGE_ANGLE_CD)
FLOOR_TOLERANCE = 0.01  # of the maximum thrust: a collective this close to its floor is at it


@dataclass
class LandDetector:
    """The landed flags and the timer behind them."""

    land_complete: bool = True  # landed: the detector's verdict, or disarmed
    maybe_landed: bool = True  # the test has held MAYBE_S (or landed)
    _held_s: float = 0.0  # s the landed test has held without a break
    _accel: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m/s², filtered
    _v_last: tuple[float, float, float] | None = None  # m/s, world velocity at the last call

    def reset(self, landed: bool) -> None:
        """Arming, disarming, a reboot: landed or not, with the timer and filter cleared."""
        self.land_complete = self.maybe_landed = landed
        self._held_s = 0.0
        self._accel = [0.0, 0.0, 0.0]
        self._v_last = None

    def takeoff(self) -> None:
        """A flight mode has started a takeoff: no longer landed."""
        self.land_complete = self.maybe_landed = False
        self._held_s = 0.0

    def update(
        self,
        dt: float,
        armed: bool,
        velocity: tuple[float, float, float],
        thrust: float,
        thrust_floor: float,
        thrust_max: float,
        lean_request: float,
    ) -> bool:
        """One check. ``velocity`` [m/s] is the world-frame velocity, ``thrust`` [N] the
        collective the controller asks, ``thrust_floor`` [N] the least the mixer gives,
        ``thrust_max`` [N] the most, ``lean_request`` [rad] the tilt the attitude loop is asked
        for. Returns True when this call completes a landing."""
        accel = self._filter_accel(dt, velocity)
        if not armed:
            self.land_complete = self.maybe_landed = True
            self._held_s = 0.0
            return False
        if self.land_complete:
            return False
        at_floor = thrust <= thrust_floor + FLOOR_TOLERANCE * thrust_max
        landed_now = (
            at_floor
            and lean_request <= LEAN_REQUEST_MAX
            and accel <= ACCEL_MAX
            and abs(velocity[2]) < VZ_MAX
        )
        self._held_s = self._held_s + dt if landed_now else 0.0
        self.maybe_landed = self._held_s >= MAYBE_S - 1e-9
        if self._held_s >= TRIGGER_S - 1e-9:
            self.land_complete = True
            self._held_s = 0.0
            return True
        return False

    def _filter_accel(self, dt: float, velocity: tuple[float, float, float]) -> float:
        """The world-frame acceleration, from the change of velocity, through a first-order
        low-pass at ACCEL_CUTOFF_HZ; returns its norm [m/s²]."""
        last, self._v_last = self._v_last, (velocity[0], velocity[1], velocity[2])
        if last is None or dt <= 0.0:
            return math.sqrt(sum(a * a for a in self._accel))
        alpha = dt / (dt + 1.0 / (2.0 * math.pi * ACCEL_CUTOFF_HZ))
        f = self._accel
        for i in range(3):
            f[i] += alpha * ((velocity[i] - last[i]) / dt - f[i])
        return math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
