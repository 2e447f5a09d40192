"""GUIDED setpoints: SET_POSITION_TARGET_LOCAL_NED, ..._GLOBAL_INT and SET_ATTITUDE_TARGET.

Setpoints have no acknowledgement in MAVLink; POSITION_TARGET_LOCAL_NED and ATTITUDE_TARGET
show what the vehicle tracks, and a refused one is said in a STATUSTEXT (and counted).

**type_mask** bits are "ignore" bits, and, as ArduCopter reads them, any ignore bit of a vector
ignores the whole vector. Accepted patterns (``pattern``): position; velocity; acceleration;
position and velocity, with or without acceleration; velocity and acceleration. Each with a
yaw, a yaw and a yaw rate, a yaw rate alone, or neither (the heading then follows the
direction of travel). Refused, as ArduCopter refuses them: position and acceleration without
velocity, nothing at all, FORCE (bit 512) with the acceleration used, a non-finite value the
pattern uses, a velocity faster than 1000 m/s. A refusal in GUIDED makes the vehicle brake
and hold where it stops, as ArduCopter does.

**Frames** (``to_paper``): LOCAL_NED is absolute (metres from the origin, north, east,
down); LOCAL_OFFSET_NED an offset of the position from where the vehicle is, not rotated;
BODY_NED and BODY_OFFSET_NED both offsets, with position, velocity and acceleration rotated
by the heading alone, and yaw relative to the heading. The global frames give latitude,
longitude and an altitude above mean sea level (GLOBAL_INT) or above home (RELATIVE_ALT_INT);
their velocity and acceleration are NED. Targets addressed to 0/0 (broadcast) are taken, as
dronekit sends them.

How each becomes the reference eq. (6) tracks is ``autopilot/mode_guided.py``'s docstring.

**SET_ATTITUDE_TARGET**: the quaternion must be of unit length (within 1e-3) unless
ATTITUDE_IGNORE (bit 128) says it is unused; body rates are all used or all ignored (bits 1,
2, 4); ATTITUDE_IGNORE with the rates used is rate control from the attitude now. Thrust is a
climb-rate demand (0.5 holds, 1 climbs at WPNAV_SPEED_UP, 0 descends at WPNAV_SPEED_DN), or
with GUID_OPTIONS bit 3 (value 8) the collective itself; THROTTLE_IGNORE (bit 64) holds the
height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.mode import Mode
from quad_sitl.mavlink_io import frames

M = mavlink
POS_IGNORE = 0b111
VEL_IGNORE = 0b111 << 3
ACC_IGNORE = 0b111 << 6
FORCE = 1 << 9
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11
ATT_BODY_RATES_IGNORE = 0b111
ATT_THROTTLE_IGNORE = 1 << 6
ATT_ATTITUDE_IGNORE = 1 << 7
SPEED_LIMIT = 1000.0  # m/s: a faster velocity is a garbled message, not a command
QUATERNION_TOLERANCE = 1e-3  # | |q|² - 1 | allowed
GUID_OPTIONS_THRUST = 8  # GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET's thrust is thrust
LOCAL_FRAMES = {M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                M.MAV_FRAME_BODY_OFFSET_NED}  # fmt: skip
BODY_FRAMES = {M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED}
GLOBAL_AMSL = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT}
GLOBAL_RELATIVE = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


@dataclass(frozen=True)
class Pattern:
    """What a type_mask asks the vehicle to follow."""

    position: bool
    velocity: bool
    acceleration: bool
    yaw: bool
    yaw_rate: bool


def pattern(mask: int) -> Pattern | str:
    """The pattern of ``mask``, or why ArduCopter refuses it."""
    p = Pattern(
        position=not mask & POS_IGNORE,
        velocity=not mask & VEL_IGNORE,
        acceleration=not mask & ACC_IGNORE,
        yaw=not mask & YAW_IGNORE,
        yaw_rate=not mask & YAW_RATE_IGNORE,
    )
    if p.acceleration and mask & FORCE:
        return "force setpoints are not supported"
    if p.position and p.acceleration and not p.velocity:
        return "position with acceleration needs velocity too"
    if not (p.position or p.velocity or p.acceleration):
        return "no position, velocity or acceleration to follow"
    return p


def _refuse(vehicle, text: str, hold: bool = True) -> None:
    """Count and say the refusal; in GUIDED, brake and hold as ArduCopter does."""
    vehicle.counters["rejected_setpoints"] += 1
    vehicle.statustext(text, "warning")
    fc = vehicle.fc
    if hold and fc.mode is Mode.GUIDED and fc.armed and fc.flying:
        fc.guided.brake_and_hold()


def _in_guided(vehicle, what: str) -> bool:
    fc = vehicle.fc
    if fc.mode is not Mode.GUIDED:
        _refuse(vehicle, f"{what} ignored: mode is {fc.mode.name}, not GUIDED", hold=False)
        return False
    return True


def to_paper(
    frame: int, pos, vel, acc, yaw, yaw_rate, state, p: Pattern
) -> tuple[tuple | None, tuple | None, tuple | None, float | None, float | None]:
    """A local-frame setpoint in the paper's frame: (position [m, NWU from the origin],
    velocity [m/s], acceleration [m/s²], psi [rad], psi rate [rad/s]), None where unused.
    ``state`` is the vehicle's (12) for the offset and body frames."""
    heading = -state[5]  # MAVLink yaw of the vehicle now
    c, s = math.cos(heading), math.sin(heading)

    def rotated(v):
        if frame not in BODY_FRAMES:
            return v
        return (v[0] * c - v[1] * s, v[0] * s + v[1] * c, v[2])

    out_pos = out_vel = out_acc = None
    if p.position:
        n, e, d = rotated(pos)
        if frame != M.MAV_FRAME_LOCAL_NED:  # the offset frames
            cn, ce, cd = frames.ned_from_nwu(*state[:3])
            n, e, d = cn + n, ce + e, cd + d
        out_pos = frames.nwu_from_ned(n, e, d)
    if p.velocity:
        out_vel = frames.nwu_from_ned(*rotated(vel))
    if p.acceleration:
        out_acc = frames.nwu_from_ned(*rotated(acc))
    psi = rate = None
    if p.yaw:
        psi = frames.wrap_pi(-(yaw + heading if frame in BODY_FRAMES else yaw))
    if p.yaw_rate:
        rate = -yaw_rate
    return out_pos, out_vel, out_acc, psi, rate


def _checked(vehicle, msg, what: str, p: Pattern) -> bool:
    used = [msg.vx, msg.vy, msg.vz] if p.velocity else []
    used += [msg.afx, msg.afy, msg.afz] if p.acceleration else []
    used += [msg.yaw] if p.yaw else []
    used += [msg.yaw_rate] if p.yaw_rate else []
    if not all(math.isfinite(v) for v in used):
        _refuse(vehicle, f"{what} refused: a field it uses is not finite")
        return False
    if p.velocity and math.hypot(msg.vx, msg.vy, msg.vz) > SPEED_LIMIT:
        _refuse(vehicle, f"{what} refused: velocity above {SPEED_LIMIT:g} m/s")
        return False
    return True


def _fly(vehicle, what: str, p: Pattern, target) -> None:
    position, velocity, acceleration, psi, rate = target
    fc = vehicle.fc
    if position is not None and vehicle.px4 is None:  # PX4 flies offboard setpoints past it
        why = fc.fence.refuses(position, fc.home, fc.params)
        if why:
            _refuse(vehicle, f"{what} refused: {why}")
            return
    ok, reason = fc.guided.set_target(
        position, velocity, acceleration, psi, rate, yaw_follows=not (p.yaw or p.yaw_rate)
    )
    if not ok:
        _refuse(vehicle, reason, hold=False)


def on_local_ned(vehicle, link, msg) -> None:
    what = "Local setpoint"
    if not _in_guided(vehicle, what):
        return
    p = pattern(msg.type_mask)
    if isinstance(p, str):
        _refuse(vehicle, f"{what} refused: {p}")
        return
    if msg.coordinate_frame not in LOCAL_FRAMES:
        _refuse(vehicle, f"{what} refused: frame {msg.coordinate_frame} not supported")
        return
    if p.position and not all(math.isfinite(v) for v in (msg.x, msg.y, msg.z)):
        _refuse(vehicle, f"{what} refused: a field it uses is not finite")
        return
    if not _checked(vehicle, msg, what, p):
        return
    target = to_paper(
        msg.coordinate_frame,
        (msg.x, msg.y, msg.z),
        (msg.vx, msg.vy, msg.vz),
        (msg.afx, msg.afy, msg.afz),
        msg.yaw,
        msg.yaw_rate,
        vehicle.fc.state,
        p,
    )
    _fly(vehicle, what, p, target)


def on_global_int(vehicle, link, msg) -> None:
    what = "Global setpoint"
    if not _in_guided(vehicle, what):
        return
    p = pattern(msg.type_mask)
    if isinstance(p, str):
        _refuse(vehicle, f"{what} refused: {p}")
        return
    frame = msg.coordinate_frame
    if frame not in GLOBAL_AMSL | GLOBAL_RELATIVE:
        _refuse(vehicle, f"{what} refused: frame {frame} not supported")
        return
    lat, lon, alt = msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt
    if p.position and (not math.isfinite(alt) or not (-90 <= lat <= 90 and -180 <= lon <= 180)):
        _refuse(vehicle, f"{what} refused: position out of range or not finite")
        return
    if not _checked(vehicle, msg, what, p):
        return
    fc = vehicle.fc
    position = None
    if p.position:
        x, y, _ = vehicle.home.to_local(lat, lon, vehicle.home.alt)
        z = alt - vehicle.home.alt if frame in GLOBAL_AMSL else fc.home[2] + alt
        position = (x, y, z)
    _, vel, acc, psi, rate = to_paper(
        M.MAV_FRAME_LOCAL_NED, (0.0, 0.0, 0.0), (msg.vx, msg.vy, msg.vz),
        (msg.afx, msg.afy, msg.afz), msg.yaw, msg.yaw_rate, fc.state,
        Pattern(False, p.velocity, p.acceleration, p.yaw, p.yaw_rate),
    )  # fmt: skip
    _fly(vehicle, what, p, (position, vel, acc, psi, rate))


def on_attitude_target(vehicle, link, msg) -> None:
    what = "Attitude target"
    if not _in_guided(vehicle, what):
        return
    mask = msg.type_mask
    rates_used = mask & ATT_BODY_RATES_IGNORE
    if rates_used not in (0, ATT_BODY_RATES_IGNORE):
        _refuse(vehicle, f"{what} refused: body rates must be all used or all ignored")
        return
    use_rates = rates_used == 0
    use_attitude = not mask & ATT_ATTITUDE_IGNORE
    if not (use_rates or use_attitude):
        _refuse(vehicle, f"{what} refused: attitude and body rates both ignored")
        return
    rates = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
    used = [*msg.q] if use_attitude else []
    used += list(rates) if use_rates else []
    use_thrust = not mask & ATT_THROTTLE_IGNORE
    used += [msg.thrust] if use_thrust else []
    if not all(math.isfinite(v) for v in used):
        _refuse(vehicle, f"{what} refused: a field it uses is not finite")
        return
    fc = vehicle.fc
    x = fc.state
    if use_attitude:
        if abs(sum(c * c for c in msg.q) - 1.0) > QUATERNION_TOLERANCE:
            _refuse(vehicle, f"{what} refused: quaternion is not of unit length")
            return
        phi, theta, psi = frames.euler_paper_from_ned(*frames.euler_from_quaternion(msg.q))
    else:  # rate control from the attitude now
        phi, theta, psi = x[3], x[4], x[5]
    euler_rates = None
    if use_rates:
        euler_rates = frames.euler_rates_from_body_frd((phi, theta), rates)
    climb = thrust = None
    if use_thrust:
        if not 0.0 <= msg.thrust <= 1.0:
            _refuse(vehicle, f"{what} refused: thrust {msg.thrust:g} outside 0..1")
            return
        if fc.params["GUID_OPTIONS"] & GUID_OPTIONS_THRUST:
            thrust = msg.thrust
        else:
            lim = fc.sim.cascade.limits
            d = 2.0 * (msg.thrust - 0.5)
            climb = d * (lim.vel_up if d >= 0 else lim.vel_dn)
    else:
        climb = 0.0
    ok, reason = fc.guided.set_attitude(phi, theta, psi, climb, thrust, euler_rates)
    if not ok:
        _refuse(vehicle, reason, hold=False)
