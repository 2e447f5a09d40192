"""The one place where the paper's frames meet MAVLink's.

Paper: world NWU (x north, y west, z up), body FLU, Z-Y-X Euler (phi, theta, psi).
MAVLink: world NED (x north, y east, z down), body FRD, Z-Y-X Euler (roll, pitch, yaw).
Both pairs differ by a half turn about x, so:

    x_ned = x,  y_ned = -y,  z_ned = -z
    roll = phi,  pitch = -theta,  yaw = -psi

A nose-down tilt (+theta, accelerating north) is negative MAVLink pitch; yaw 0 faces north and
+pi/2 faces east. Positions are relative to home; ``geodetic`` turns them into latitude and
longitude on a flat earth around home, which is exact to millimetres over a few kilometres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from quad_sitl.autopilot.attitude import wrap_pi
from quad_sitl.sitl.earth import Origin
from quad_sitl.sitl.errors import InputError


def ned_from_nwu(x: float, y: float, z: float) -> tuple[float, float, float]:
    return x, -y, -z


nwu_from_ned = ned_from_nwu  # the conversion is its own inverse


def euler_ned_from_paper(phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of the FRD body in NED from the paper's (phi, theta, psi)."""
    return phi, -theta, wrap_pi(-psi)


def euler_paper_from_ned(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    return roll, -pitch, wrap_pi(-yaw)


def body_rates_frd(x: Sequence[float]) -> tuple[float, float, float]:
    """(p, q, r) [rad/s] of the FRD body from the paper's state ``x`` (12), whose rates are
    Z-Y-X Euler-angle rates. Through the kinematic matrix in the paper's FLU body:
    p = phi' - psi'·sin(theta), q = theta'·cos(phi) + psi'·sin(phi)·cos(theta),
    r = -theta'·sin(phi) + psi'·cos(phi)·cos(theta); then FRD flips q and r, as it flips
    pitch and yaw."""
    phi, theta = x[3], x[4]
    dphi, dtheta, dpsi = x[9], x[10], x[11]
    sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    p = dphi - dpsi * st
    q = dtheta * cp + dpsi * sp * ct
    r = -dtheta * sp + dpsi * cp * ct
    return p, -q, -r


def euler_rates_from_body_frd(
    attitude: Sequence[float], rates: Sequence[float]
) -> tuple[float, float, float]:
    """The paper's Euler-angle rates (phi', theta', psi') [rad/s] of FRD body rates (p, q, r)
    at the paper's attitude (phi, theta): the inverse of ``body_rates_frd``."""
    phi, theta = attitude[0], attitude[1]
    p, q, r = rates[0], -rates[1], -rates[2]  # FRD to the paper's FLU body
    sp, cp = math.sin(phi), math.cos(phi)
    ct = max(math.cos(theta), 1e-6)
    turn = q * sp + r * cp
    return p + turn * math.sin(theta) / ct, q * cp - r * sp, turn / ct


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    """(w, x, y, z) of Z-Y-X Euler angles."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quaternion(q: Sequence[float]) -> tuple[float, float, float]:
    """Z-Y-X Euler angles (roll, pitch, yaw) of a (w, x, y, z) quaternion."""
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0 or not math.isfinite(n):
        raise ValueError("quaternion has no finite non-zero norm")
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


@dataclass(frozen=True)
class Home(Origin):
    """The origin (``sitl.earth.Origin``) in MAVLink's NED terms."""

    def geodetic(self, north: float, east: float, down: float) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m AMSL) of a NED offset from the origin."""
        return self.to_global(north, -east, -down)

    def ned(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """NED offset from the origin of (lat deg, lon deg, alt m AMSL)."""
        x, y, z = self.to_local(lat, lon, alt)
        return x, -y, -z


def offset_home(home: Home, north: float, east: float) -> Home:
    """The home ``north`` and ``east`` metres from ``home``, at its altitude (one vehicle of a
    fleet: each has its own origin, as each ArduPilot SITL instance has its own --home)."""
    lat, lon, alt = home.geodetic(north, east, 0.0)
    return Home(lat, lon, alt)


def parse_home(text: str) -> Home:
    """``LAT,LON,ALT`` in degrees and metres."""
    parts = text.split(",")
    if len(parts) != 3:
        raise InputError(f"--home expects LAT,LON,ALT, got {text!r}")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise InputError(f"--home expects numbers LAT,LON,ALT, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
        raise InputError(f"--home {text!r}: latitude or longitude out of range")
    return Home(lat, lon, alt)
