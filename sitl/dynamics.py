"""Equations of motion of the quadrotor: the nonlinear model (1)-(2) and the hover model (3)-(4).

Frames (the paper's): world x north, y west, z up (NWU), gravity along -z; body x forward,
y left, z up (FLU); attitude is Z-Y-X Euler (psi, then theta, then phi). Positive theta tilts the
thrust toward +x (nose down), positive phi toward -y. ``mavlink_io`` converts to NED/FRD.

Signals have a fixed order:

- state ``x`` (12): x, y, z [m], phi, theta, psi [rad], xd, yd, zd [m/s], phid, thetad, psid [rad/s]
- rotor speeds ``omega`` (4): rotor 1 rear (-x), 2 left (+y), 3 front (+x), 4 right (-y), rad/s;
  rotors 1 and 3 turn clockwise seen from above, 2 and 4 counter-clockwise
- virtual inputs ``u`` (4): u_z [N] collective thrust, u_phi, u_theta [N] differential thrust
  (torque / arm length), u_psi [N·m] yaw torque (eq. 2)
- equivalent disturbance ``q`` (6) of eq. (4): q_x, q_y [rad of equivalent tilt], q_z [N],
  q_phi, q_theta [N], q_psi [N·m]

All functions here are pure: plain floats in, tuples out, no state and no clock.
``sitl.fast`` compiles ``nonlinear_accel_trig`` and ``linear_accel`` with numba, from this source.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from quad_sitl.sitl.airframe import Airframe, G

STATE_NAMES = (
    "x",
    "y",
    "z",
    "phi",
    "theta",
    "psi",
    "xd",
    "yd",
    "zd",
    "phid",
    "thetad",
    "psid",
)
N_STATES = 12
# rad: the paper bounds |phi|, |theta| < pi/2, where Z-Y-X Euler angles meet their singularity;
# beyond this the model means nothing. Attitude references stop here, and a vehicle past it is
# a runaway.
MODEL_TILT_MAX = 1.5
DISTURBANCE_CHANNELS = ("x", "y", "z", "phi", "theta", "psi")
ZERO_DISTURBANCE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def rotor_inputs(omega: Sequence[float], af: Airframe) -> tuple[float, float, float, float, float]:
    """Virtual inputs of eq. (2) from rotor speeds.

    Returns ``(u_z, u_phi, u_theta, u_psi, Omega_R)``: thrust [N], differential thrusts [N],
    yaw torque [N·m] and the residual rotor speed Omega_R = w1 - w2 + w3 - w4 [rad/s] of the
    gyroscopic term.
    """
    w1, w2, w3, w4 = omega
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    k_f = af.k_f
    return (
        k_f * (s1 + s2 + s3 + s4),  # u_z, eq. (2)
        k_f * (s2 - s4),  # u_phi
        k_f * (s1 - s3),  # u_theta
        af.k_tau * (s1 - s2 + s3 - s4),  # u_psi (a torque: the paper's k_tau·u_psi)
        w1 - w2 + w3 - w4,  # Omega_R
    )


def nonlinear_accel_trig(
    x, cphi, sphi, cth, sth, cpsi, spsi, u_z, u_phi, u_theta, u_psi, Omega_R, q, m, L, Ixx, Iyy,
    Izz, J_R,
) -> tuple[float, ...]:  # fmt: skip
    """State derivative of the nonlinear model, eq. (1), with the disturbance of eq. (4).

    Scalar arguments in SI units: the cosines and sines of phi, theta, psi (taken apart so that
    ``sitl.fast``'s RK4 can carry them from stage to stage instead of calling sin and cos four
    times a step), the virtual inputs of eq. (2) and the airframe constants. Written in the
    subset of Python that numba compiles, so ``sitl.fast`` runs this very source.

    Two signs differ from the paper's print of the theta line, which has
    ``phid*psid*(Ix - Iz)/Iy + J_R/Iy*phid*Omega_R``. Euler's equations give the cyclic
    ``(Iz - Ix)/Iy`` (the phi and psi lines of the paper are cyclic), and the rotors' angular
    momentum ``-J_R*Omega_R*e_z`` gives gyroscopic torques ``(+J_R*Omega_R*q, -J_R*Omega_R*p)``;
    with the paper's signs rotational energy is not conserved. ``tests/test_plant.py`` pins this.
    """
    phid, thetad, psid = x[9], x[10], x[11]
    a = u_z / m
    return (
        x[6],
        x[7],
        x[8],
        phid,
        thetad,
        psid,
        (cphi * sth * cpsi + sphi * spsi) * a + G * q[0],  # eq. (1) and q_x of eq. (4)
        (cphi * sth * spsi - sphi * cpsi) * a - G * q[1],
        cphi * cth * a - G + q[2] / m,
        thetad * psid * (Iyy - Izz) / Ixx + J_R / Ixx * thetad * Omega_R + L / Ixx * (u_phi + q[3]),
        phid * psid * (Izz - Ixx) / Iyy - J_R / Iyy * phid * Omega_R + L / Iyy * (u_theta + q[4]),
        phid * thetad * (Ixx - Iyy) / Izz + (u_psi + q[5]) / Izz,
    )


def linear_accel(
    x, u_z, u_phi, u_theta, u_psi, Omega_R, q, m, L, Ixx, Iyy, Izz, J_R
) -> tuple[float, ...]:
    """State derivative of the hover-linearised model, eqs. (3)-(4) (small angles, yaw near 0).

    Arguments as ``nonlinear_accel_trig``'s, without the trig; ``Omega_R`` and ``J_R`` are
    unused.
    """
    return (
        x[6],
        x[7],
        x[8],
        x[9],
        x[10],
        x[11],
        G * (x[4] + q[0]),  # eq. (4)
        -G * (x[3] + q[1]),
        (u_z + q[2]) / m - G,
        L / Ixx * (u_phi + q[3]),
        L / Iyy * (u_theta + q[4]),
        (u_psi + q[5]) / Izz,
    )


def nonlinear_dynamics(
    t: float, x: Sequence[float], omega: Sequence[float], q: Sequence[float], af: Airframe
) -> tuple[float, ...]:
    """``f(t, x, omega, q, af)``: derivative of the nonlinear model for rotor speeds ``omega``.

    ``t`` is unused (the model is time-invariant) and kept for the ``f(t, x, ...)`` convention.
    """
    return nonlinear_virtual(t, x, rotor_inputs(omega, af), q, af)


def linear_dynamics(
    t: float, x: Sequence[float], omega: Sequence[float], q: Sequence[float], af: Airframe
) -> tuple[float, ...]:
    """``f(t, x, omega, q, af)``: derivative of the hover-linear model for rotor speeds."""
    return linear_virtual(t, x, rotor_inputs(omega, af), q, af)


def nonlinear_virtual(
    t: float, x: Sequence[float], u: Sequence[float], q: Sequence[float], af: Airframe
) -> tuple[float, ...]:
    """``nonlinear_dynamics`` for the virtual inputs ``u`` of eq. (2) (``rotor_inputs``'
    5-tuple). ``sitl.plant.Plant`` computes them once per command, not at every RK4 stage."""
    phi, theta, psi = x[3], x[4], x[5]
    u_z, u_phi, u_theta, u_psi, Omega_R = u
    cos, sin = math.cos, math.sin  # four times a physics tick on the readable path: no lookups
    return nonlinear_accel_trig(
        x, cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi), u_z, u_phi, u_theta,
        u_psi, Omega_R, q, af.mass, af.arm_length, af.Ixx, af.Iyy, af.Izz, af.J_R,
    )  # fmt: skip


def linear_virtual(
    t: float, x: Sequence[float], u: Sequence[float], q: Sequence[float], af: Airframe
) -> tuple[float, ...]:
    """``linear_dynamics`` for the virtual inputs ``u`` of eq. (2)."""
    return linear_accel(x, *u, q, af.mass, af.arm_length, af.Ixx, af.Iyy, af.Izz, af.J_R)


MODELS = {"nonlinear": nonlinear_dynamics, "linear": linear_dynamics}
VIRTUAL_MODELS = {"nonlinear": nonlinear_virtual, "linear": linear_virtual}
