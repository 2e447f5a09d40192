"""The mixer: virtual inputs (u_z, u_phi, u_theta, u_psi) to four rotor speeds, inverting eq. (2).

Rotor forces f_i = k_f·w_i² satisfy f1+f2+f3+f4 = u_z, f2-f4 = u_phi, f1-f3 = u_theta and
(k_tau/k_f)(f1-f2+f3-f4) = u_psi. Its exact inverse is ``sitl.dynamics.rotor_inputs``.

Saturation: collective thrust is clipped to [thrust_min, thrust_max] of the maximum. Then,
by default (thrust first), roll and pitch are scaled together into the headroom left. With
``attitude_first`` (MIX_PRIORITY 1), as ArduPilot and PX4 do, the collective is moved first,
as far as needed, to give roll and pitch their torque; they are scaled only when even half
of every rotor's range is not enough. Yaw gets whatever remains. No rotor is ever asked for
less than 0 or more than omega_max.

Why it matters here: the Table I attitude loop is stiff. Its D term on the error rate carries
the reference rate, which holds -k_x^d·g·theta, so it asks for about 80 N per rad of tilt, and
the rotors give about 2.3 N at hover. Saturated, the loop's effective gain falls with the size
of the demand; the linear x cascade goes unstable when the inner loop's gain falls below about
0.06 of its design value. Thrust first, a vehicle up to 1.4x as heavy as the controller
believes still holds x under the paper's disturbance (with the smooth tilt limit of
position.limit_tilt; the clamp limit-cycled from 1.1x). Beyond that, thrust first runs out of
torque above the collective: 26 % of flights diverge at 1.4-1.6x against 0.6 % attitude first,
where the collective gives way and the vehicle sinks a little instead
(examples/sweeps/mass_mixer.toml).
"""

from __future__ import annotations

import math

from quad_sitl.sitl.airframe import Airframe


def mix(
    u_z: float,
    u_phi: float,
    u_theta: float,
    u_psi: float,
    af: Airframe,
    thrust_min: float = 0.0,
    thrust_max: float = 1.0,
    attitude_first: bool = False,
) -> tuple[float, float, float, float]:
    """Rotor speeds [rad/s] for the virtual inputs, with prioritised saturation."""
    return mix_speeds(u_z, u_phi, u_theta, u_psi, af.k_f, af.k_tau, af.omega_max,
                      thrust_min, thrust_max, attitude_first)  # fmt: skip


def mix_speeds(
    u_z: float,
    u_phi: float,
    u_theta: float,
    u_psi: float,
    k_f: float,
    k_tau: float,
    omega_max: float,
    thrust_min: float,
    thrust_max: float,
    attitude_first: bool,
) -> tuple[float, float, float, float]:
    """``mix`` on plain numbers (k_f [N·s²/rad²], k_tau [N·m·s²/rad²], omega_max [rad/s]),
    so that the batch stepper compiles this same function with numba."""
    f_max = k_f * omega_max**2  # N, one rotor
    lo_z, hi_z = thrust_min * 4.0 * f_max, thrust_max * 4.0 * f_max
    u_z = lo_z if u_z < lo_z else hi_z if u_z > hi_z else u_z
    base = 0.25 * u_z
    # Roll and pitch: f = base ± u/2 must stay in [0, f_max]; scale both by the same factor so
    # the tilt direction is kept.
    room = min(base, f_max - base)
    need = 0.5 * max(abs(u_phi), abs(u_theta))
    if need > room and attitude_first:
        want = min(need, 0.5 * f_max)
        base = min(max(base, want), f_max - want)
        room = min(base, f_max - base)
    if need > room:
        s = room / need
        u_phi, u_theta = u_phi * s, u_theta * s
    f1 = base + 0.5 * u_theta
    f3 = base - 0.5 * u_theta
    f2 = base + 0.5 * u_phi
    f4 = base - 0.5 * u_phi
    # Yaw: +y on rotors 1 and 3, -y on 2 and 4, clipped to the headroom left.
    y = 0.25 * u_psi * k_f / k_tau
    hi = min(f_max - max(f1, f3), f2, f4)
    lo = max(-f1, -f3, f2 - f_max, f4 - f_max)
    y = lo if y < lo else hi if y > hi else y
    inv_kf = 1.0 / k_f
    # The clip above keeps every force in [0, f_max]; abs() only absorbs rounding below zero.
    return (
        math.sqrt(abs(f1 + y) * inv_kf),
        math.sqrt(abs(f2 - y) * inv_kf),
        math.sqrt(abs(f3 + y) * inv_kf),
        math.sqrt(abs(f4 - y) * inv_kf),
    )
