"""The nominal position PD controller, eq. (6), in the paper's NWU frame.

``theta_r = -(k_x^p e_x + k_x^d de_x)``, ``phi_r = k_y^p e_y + k_y^d de_y`` and
``u_z^N = -(k_z^p e_z + k_z^d de_z)`` with ``e_i = i - r_i``.

What is added to the paper's law, each visible in ``Limits``:

- *Derivative kick.* de_i = d(i)/dt - dr_i/dt uses the reference velocity that the shaper
  (shaping.py) computes, never a numerical derivative of the reference: a step moves the
  P term only, and the D term never sees an impulse.
- *Reference rates.* The attitude D term acts on d(theta - theta_r)/dt (see attitude.py), so this
  loop also returns the rates of theta_r and phi_r, from the law itself: theta_r' needs x'',
  which the cascade takes from the hover model, x'' = g·theta (``hover_acceleration``). A
  measured acceleration (finite difference of velocity) was tried: it carries every jump of a
  random disturbance into theta_r' and did worse under the paper's disturbance.
- *Heading.* Eq. (6) assumes yaw 0. The tilts are rotated by the current yaw so that POS_X acts
  on north and POS_Y on west/east at any heading; at yaw 0 this is exactly eq. (6).
- *Tilt limit.* |theta_r|, |phi_r| < tilt_max; a 1 m step asks for 13 rad otherwise. By default
  the limit is smooth, tilt_max·tanh(r/tilt_max), and the rate goes through it by the chain rule
  (``limit_tilt`` says why); ``ATT_TILT_SMOOTH 0`` clamps, and a clamped reference has zero rate.
- *Hover feed-forward and tilt compensation* on u_z: without m·g, eq. (6) hovers m·g/k_z^p
  below the reference (0.35 m on the default airframe).
"""

from __future__ import annotations

import math

from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.sitl.airframe import G


def tilt_references(
    x,
    a_x: float,
    a_y: float,
    r_x: float,
    r_y: float,
    vr_x: float,
    vr_y: float,
    ar_x: float,
    ar_y: float,
    g: Gains,
    lim: Limits,
    q_x: float = 0.0,
    q_y: float = 0.0,
    dq_x: float = 0.0,
    dq_y: float = 0.0,
) -> tuple[float, float, float, float]:
    """(phi_r, theta_r, phid_r, thetad_r) from the horizontal PD of eq. (6).

    ``a``: measured horizontal acceleration [m/s²]; ``r``, ``vr``, ``ar``: reference position
    [m], velocity [m/s] and acceleration [m/s²]; ``q_x``, ``q_y``: estimated equivalent
    disturbance [rad of world-frame tilt, x'' = g(A_x + q_x)], subtracted by the compensator,
    and ``dq_x``, ``dq_y`` its rate [rad/s], which the reference rates need.

    On the leash (``leash_scale``), the PD's demand sits on the circle of radius
    ``lim.leash``: the cascade drags the reference each tick so it cannot grow, so the part
    of its rate that points outward is not passed to the attitude loop.
    """
    psi = x[5]
    psid = x[11]
    e_x, e_y = x[0] - r_x, x[1] - r_y
    de_x, de_y = x[6] - vr_x, x[7] - vr_y
    cpsi, spsi = math.cos(psi), math.sin(psi)
    dde_x = a_x + G * q_x - ar_x  # x'' = g(A_x + q_x): the estimate completes the model
    dde_y = a_y + G * q_y - ar_y
    a = -(g.x_kp * e_x + g.x_kd * de_x)  # eq. (6): theta_r at yaw 0
    b = g.y_kp * e_y + g.y_kd * de_y  # eq. (6): phi_r at yaw 0 (y'' = -g phi)
    da = -(g.x_kp * de_x + g.x_kd * dde_x)
    db = g.y_kp * de_y + g.y_kd * dde_y
    if lim.leash > 0.0:
        n2 = a * a + b * b
        outward = a * da + b * db
        if outward > 0.0 and n2 >= (lim.leash * (1.0 - 1e-9)) ** 2:
            da -= outward / n2 * a
            db -= outward / n2 * b
    a, b, da, db = a - q_x, b + q_y, da - dq_x, db + dq_y
    theta_r = a * cpsi - b * spsi
    phi_r = a * spsi + b * cpsi
    thetad_r = da * cpsi - db * spsi - phi_r * psid
    phid_r = da * spsi + db * cpsi + theta_r * psid
    theta_r, thetad_r = limit_tilt(theta_r, thetad_r, lim.tilt_max, lim.smooth_tilt)
    phi_r, phid_r = limit_tilt(phi_r, phid_r, lim.tilt_max, lim.smooth_tilt)
    return phi_r, theta_r, phid_r, thetad_r


def leash_scale(e_x: float, de_x: float, e_y: float, de_y: float, g: Gains, leash: float) -> float:
    """The factor s <= 1 by which the horizontal errors [m, m/s] must shrink for eq. (6)'s
    tilt demand |(k_x^p e_x + k_x^d de_x, k_y^p e_y + k_y^d de_y)| [rad] to be at most
    ``leash`` [rad]; 1 when it is already (or ``leash`` is 0, off).

    The cascade moves the shaped reference to the vehicle's position and velocity minus the
    scaled errors. So the vehicle is never further from its reference than the attitude loop
    can follow, as ArduPilot's position controller limits its error (AC_P_2D's error_max),
    and the shaper, not a saturated PD, brings it to its target: see docs/recovery.md.
    """
    if leash <= 0.0:
        return 1.0
    a = g.x_kp * e_x + g.x_kd * de_x
    b = g.y_kp * e_y + g.y_kd * de_y
    n = math.sqrt(a * a + b * b)  # not hypot: numba's differs from CPython's in the last bit
    return 1.0 if n <= leash else leash / n


def limit_tilt(r: float, rd: float, m: float, smooth: bool) -> tuple[float, float]:
    """A tilt reference ``r`` [rad] and its rate ``rd`` [rad/s] limited to ``m`` [rad].

    The attitude D term acts on d(theta - theta_r)/dt, so it needs the reference's true rate
    (attitude.py). With a clamp, a reference that crosses the band |r| < m between two position
    ticks (13 rad/m of gain does that in one tick) reaches the attitude loop without the rate of
    its jump. The jump then goes through Table I's overdamped attitude loop, whose slow pole is
    at -3.2 rad/s: the tilt lags for a second, and x limit-cycles. Under the paper's
    disturbance that happened in 5 of 16 seeds on the nominal plant and in all 16 on a vehicle
    30 % heavy (tests/test_stability.py). ``m·tanh(r/m)`` has no band to jump: its rate is the
    chain rule's, so the attitude loop sees every move it must make. It costs gain at large
    references: 7 % at 0.25 rad, the paper's disturbance.
    """
    if smooth:
        t = math.tanh(r / m)
        return m * t, (1.0 - t * t) * rd
    if r > m or r < -m:
        return math.copysign(m, r), 0.0
    return r, rd


def collective_thrust(
    x, r_z: float, vr_z: float, g: Gains, lim: Limits, mass: float, q_z: float = 0.0
) -> float:
    """u_z [N]: eq. (6) plus the optional hover feed-forward and tilt compensation;
    ``q_z`` [N] is the compensator's estimate of the equivalent disturbance, subtracted."""
    u_z = -(g.z_kp * (x[2] - r_z) + g.z_kd * (x[8] - vr_z)) - q_z  # eq. (6): u_z^N
    if lim.hover_feedforward:
        u_z += mass * G
    if lim.tilt_compensation:
        c = math.cos(x[3]) * math.cos(x[4])
        u_z /= max(c, 0.5)  # beyond 60° of combined tilt, lift is not worth chasing
    return u_z


def hover_acceleration(x) -> tuple[float, float]:
    """Horizontal acceleration of the hover model at the current attitude and heading, m/s²."""
    phi, theta, psi = x[3], x[4], x[5]
    cpsi, spsi = math.cos(psi), math.sin(psi)
    return G * (theta * cpsi + phi * spsi), G * (theta * spsi - phi * cpsi)
