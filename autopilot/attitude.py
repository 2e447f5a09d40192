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

# rad: the heading error the yaw PD acts on is held to this. A heading change larger than a
# radian (a goto with a new yaw after an attitude step: 2.6 rad) otherwise asks for a yaw
# torque the mixer can only give by starving one rotor, roll and pitch lose their authority
# and the vehicle tilts to 70°. Held to a radian, the demand stays where the mixer has
# headroom and the turn goes on at the rate it settles to, as ArduCopter slews a large
# heading change (ATC_SLEW_YAW). The paper's yaw step is 1 rad, so it is untouched.
YAW_ERROR_MAX = 1.0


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
    e_psi = min(max(wrap_pi(x[5] - psi_r), -YAW_ERROR_MAX), YAW_ERROR_MAX)  # the yaw leash
    u_psi = -(g.yaw_kp * e_psi + g.yaw_kd * (x[11] - psid_r))
    return u_phi, u_theta, u_psi
