"""The nominal attitude PD controller, eq. (7): ``u_i = -(K_i^p e_i + K_i^d de_i)``.

``e_i = i - r_i``, so ``de_i = di/dt - dr_i/dt``: the D term acts on the error rate, using the
reference rate the position loop computed analytically (``error_rate_d``). With the measured
rate alone (``ATT_D_MODE 1``) the Table I cascade is unstable on x on the default airframe:
Routh-Hurwitz needs K_theta^p·k_x^d > K_theta^d·k_x^p, and Table I has 8·3 < 2.5·13
(``autopilot/linear.py`` and ``tests/test_stability.py``). For a step in the attitude
reference itself the reference rate is zero, so there is no derivative kick.
"""

from __future__ import annotations

import math

from quad_sitl.autopilot.gains import Gains, Limits


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def attitude_pd(
    x,
    phi_r: float,
    theta_r: float,
    psi_r: float,
    phid_r: float,
    thetad_r: float,
    g: Gains,
    lim: Limits,
    psid_r: float = 0.0,
) -> tuple[float, float, float]:
    """(u_phi [N], u_theta [N], u_psi [N·m]) from eq. (7); ``psid_r`` [rad/s] is the rate of
    a turning heading reference (a yaw-rate command), 0 for a heading held."""
    if not lim.error_rate_d:
        phid_r = thetad_r = 0.0
    u_phi = -(g.roll_kp * (x[3] - phi_r) + g.roll_kd * (x[9] - phid_r))  # eq. (7)
    u_theta = -(g.pitch_kp * (x[4] - theta_r) + g.pitch_kd * (x[10] - thetad_r))
    u_psi = -(g.yaw_kp * wrap_pi(x[5] - psi_r) + g.yaw_kd * (x[11] - psid_r))
    return u_phi, u_theta, u_psi
