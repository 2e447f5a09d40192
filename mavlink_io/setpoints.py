"""GUIDED setpoints: SET_POSITION_TARGET_LOCAL_NED, ..._GLOBAL_INT and SET_ATTITUDE_TARGET.

type_mask bits are "ignore" bits. The vehicle follows position and yaw. A velocity,
acceleration or yaw-rate field that is not ignored and not zero is something it cannot
follow, so the setpoint is refused with a STATUSTEXT rather than silently misread. A zero
velocity at the target position is what holding it means, so it is accepted. Setpoints have
no acknowledgement in MAVLink; POSITION_TARGET_LOCAL_NED shows what the vehicle tracks.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.mavlink_io import frames

M = mavlink
POS_IGNORE = 0b111
VEL_IGNORE = 0b111 << 3
ACC_IGNORE = 0b111 << 6
FORCE = 1 << 9
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11
ATT_BODY_RATES_IGNORE = 0b111
ATT_ATTITUDE_IGNORE = 1 << 7


def _refuse(vehicle, text: str) -> None:
    vehicle.counters["rejected_setpoints"] += 1
    vehicle.statustext(text, "warning")


def _unfollowable(msg, mask: int) -> str | None:
    """Why the non-position fields cannot be followed, or None."""
    if mask & VEL_IGNORE != VEL_IGNORE and any((msg.vx, msg.vy, msg.vz)):
        return "velocity"
    if mask & ACC_IGNORE != ACC_IGNORE and (mask & FORCE or any((msg.afx, msg.afy, msg.afz))):
        return "acceleration or force"
    if not mask & YAW_RATE_IGNORE and msg.yaw_rate:
        return "yaw rate"
    return None


def _common_checks(vehicle, msg, mask: int, what: str) -> bool:
    if mask & POS_IGNORE:
        _refuse(vehicle, f"{what} refused: position fields ignored, only position is followed")
        return False
    values = [msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.yaw, msg.yaw_rate]
    if not all(math.isfinite(v) for v in values):
        _refuse(vehicle, f"{what} refused: non-finite field")
        return False
    bad = _unfollowable(msg, mask)
    if bad:
        _refuse(vehicle, f"{what} refused: cannot follow {bad}")
        return False
    return True


def _yaw(msg, mask: int) -> float | None:
    return None if mask & YAW_IGNORE else frames.wrap_pi(-msg.yaw)


def on_local_ned(vehicle, link, msg) -> None:
    mask = msg.type_mask
    what = "Local setpoint"
    if msg.coordinate_frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED):
        _refuse(vehicle, f"{what} refused: frame {msg.coordinate_frame} not supported")
        return
    if not all(math.isfinite(v) for v in (msg.x, msg.y, msg.z)):
        _refuse(vehicle, f"{what} refused: non-finite position")
        return
    if not _common_checks(vehicle, msg, mask, what):
        return
    n, e, d = msg.x, msg.y, msg.z
    if msg.coordinate_frame == M.MAV_FRAME_LOCAL_OFFSET_NED:
        cn, ce, cd = frames.ned_from_nwu(*vehicle.fc.state[:3])
        n, e, d = cn + n, ce + e, cd + d
    x, y, z = frames.nwu_from_ned(n, e, d)
    ok, reason = vehicle.fc.goto(x, y, z, _yaw(msg, mask))
    if not ok:
        _refuse(vehicle, reason)


def on_global_int(vehicle, link, msg) -> None:
    mask = msg.type_mask
    what = "Global setpoint"
    lat, lon, alt = msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt
    if msg.coordinate_frame in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL):
        rel = alt - vehicle.home.alt
    elif msg.coordinate_frame in (
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    ):
        rel = alt
    else:
        _refuse(vehicle, f"{what} refused: frame {msg.coordinate_frame} not supported")
        return
    if not math.isfinite(alt):
        _refuse(vehicle, f"{what} refused: non-finite altitude")
        return
    if not _common_checks(vehicle, msg, mask, what):
        return
    n, e, _ = vehicle.home.ned(lat, lon, vehicle.home.alt)
    x, y, _ = frames.nwu_from_ned(n, e, 0.0)
    ok, reason = vehicle.fc.goto(x, y, rel, _yaw(msg, mask))
    if not ok:
        _refuse(vehicle, reason)


def on_attitude_target(vehicle, link, msg) -> None:
    """An attitude step: horizontal position loop released, altitude held (thrust not used)."""
    what = "Attitude target"
    mask = msg.type_mask
    if mask & ATT_ATTITUDE_IGNORE:
        _refuse(vehicle, f"{what} refused: attitude ignored, only attitude is followed")
        return
    rates = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
    if not all(math.isfinite(v) for v in (*msg.q, *rates)):
        _refuse(vehicle, f"{what} refused: non-finite field")
        return
    if (mask & ATT_BODY_RATES_IGNORE) != ATT_BODY_RATES_IGNORE and any(rates):
        _refuse(vehicle, f"{what} refused: cannot follow body rates")
        return
    try:
        roll, pitch, yaw = frames.euler_from_quaternion(msg.q)
    except ValueError:
        _refuse(vehicle, f"{what} refused: quaternion has no norm")
        return
    phi, theta, psi = frames.euler_paper_from_ned(roll, pitch, yaw)
    ok, reason = vehicle.fc.attitude_step(phi, theta, psi)
    if not ok:
        _refuse(vehicle, reason)
