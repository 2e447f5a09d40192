"""The PD laws of eqs. (6) and (7), the mixer and its inverse, saturation and shaping."""

import math

import pytest
from quad_sitl.autopilot.attitude import attitude_pd, wrap_pi
from quad_sitl.autopilot.cascade import Cascade, Reference
from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.autopilot.mixer import mix
from quad_sitl.autopilot.position import (
    collective_thrust,
    hover_acceleration,
    limit_tilt,
    tilt_references,
)
from quad_sitl.autopilot.shaping import AxisShaper, ShaperLimits
from quad_sitl.sitl.airframe import Airframe, G
from quad_sitl.sitl.dynamics import rotor_inputs

AF = Airframe()
GAINS = Gains()
WIDE = Limits(tilt_max=1.4, smooth_tilt=False)  # eq. (6) itself, never limited here


def state(**kw):
    names = ("x", "y", "z", "phi", "theta", "psi", "xd", "yd", "zd", "phid", "thetad", "psid")
    return tuple(float(kw.get(n, 0.0)) for n in names)


def test_position_pd_is_eq6_at_yaw_zero():
    x = state(x=0.01, y=-0.02, xd=0.03, yd=0.01)
    a = hover_acceleration(x)
    phi_r, theta_r, phid_r, thetad_r = tilt_references(x, *a, 0, 0, 0, 0, 0, 0, GAINS, WIDE)
    assert theta_r == pytest.approx(-(13 * 0.01 + 3 * 0.03))  # theta_r = -(k_x^p e_x + k_x^d de_x)
    assert phi_r == pytest.approx(8 * -0.02 + 2.5 * 0.01)  # phi_r = k_y^p e_y + k_y^d de_y
    # reference rates from the law itself, with x'' = g·theta = 0 here
    assert thetad_r == pytest.approx(-(13 * 0.03))
    assert phid_r == pytest.approx(8 * 0.01)


def test_position_pd_uses_the_error_to_a_reference():
    x = state(x=1.0)
    a = hover_acceleration(x)
    _, theta_r, _, _ = tilt_references(x, *a, 1.02, 0, 0, 0, 0, 0, GAINS, WIDE)
    assert theta_r == pytest.approx(13 * 0.02)  # behind the reference: nose down, go north


def test_heading_rotation_keeps_gains_on_world_axes():
    # At yaw 90°, a north error must be corrected by rolling, with the same magnitude.
    x0 = state(x=-0.01)
    x90 = state(x=-0.01, psi=math.pi / 2)
    _, th0, _, _ = tilt_references(x0, 0, 0, 0, 0, 0, 0, 0, 0, GAINS, WIDE)
    ph90, th90, _, _ = tilt_references(x90, 0, 0, 0, 0, 0, 0, 0, 0, GAINS, WIDE)
    assert th90 == pytest.approx(0, abs=1e-12)
    assert ph90 == pytest.approx(th0)
    # check with the plant: at yaw 90° a positive phi accelerates +x
    from quad_sitl.sitl.dynamics import nonlinear_dynamics

    d = nonlinear_dynamics(
        0, state(z=5, psi=math.pi / 2, phi=0.1), (AF.hover_omega,) * 4, (0.0,) * 6, AF
    )
    assert d[6] > 0


def test_tilt_limit_clips_and_zeroes_the_rate():
    lim = Limits(tilt_max=0.3, smooth_tilt=False)
    x = state(x=-1.0)
    _phi_r, theta_r, _, thetad_r = tilt_references(x, 0, 0, 0, 0, 0, 0, 0, 0, GAINS, lim)
    assert theta_r == 0.3 and thetad_r == 0.0


def test_smooth_tilt_limit_is_tanh_and_carries_its_rate():
    m = 0.3
    for r in (-5.0, -0.4, -0.05, 0.0, 0.02, 0.29, 0.31, 13.0):
        got, rate = limit_tilt(r, 2.0, m, True)
        assert got == pytest.approx(m * math.tanh(r / m)) and abs(got) <= m
        h = 1e-6  # the rate is the chain rule's: d/dt m·tanh(r(t)/m) at r' = 2
        slope = (limit_tilt(r + h, 0.0, m, True)[0] - limit_tilt(r - h, 0.0, m, True)[0]) / (2 * h)
        assert rate == pytest.approx(2.0 * slope, rel=1e-6, abs=1e-12)
    assert limit_tilt(0.01, 1.0, m, True)[0] == pytest.approx(0.01, rel=1e-3)  # small: untouched


def test_collective_thrust_feedforward_and_tilt_compensation():
    x = state(z=0.1, zd=0.2)
    u = collective_thrust(
        x, 0.0, 0.0, GAINS, Limits(hover_feedforward=False, tilt_compensation=False), AF.mass
    )
    assert u == pytest.approx(-(13 * 0.1 + 3 * 0.2))  # eq. (6)
    u_ff = collective_thrust(x, 0.0, 0.0, GAINS, Limits(tilt_compensation=False), AF.mass)
    assert u_ff - u == pytest.approx(AF.mass * G)
    xt = state(phi=0.2, theta=0.1)
    u_t = collective_thrust(xt, 0.0, 0.0, GAINS, Limits(), AF.mass)
    assert u_t == pytest.approx(AF.mass * G / (math.cos(0.2) * math.cos(0.1)))


def test_attitude_pd_is_eq7_on_the_error_rate():
    x = state(phi=0.1, theta=-0.2, psi=0.3, phid=0.5, thetad=-0.4, psid=0.2)
    u_phi, u_theta, u_psi = attitude_pd(x, 0.05, 0.1, 0.0, 0.2, -0.1, GAINS, Limits())
    assert u_phi == pytest.approx(-(7.5 * (0.1 - 0.05) + 1.0 * (0.5 - 0.2)))
    assert u_theta == pytest.approx(-(8 * (-0.2 - 0.1) + 2.5 * (-0.4 + 0.1)))
    assert u_psi == pytest.approx(-(13 * 0.3 + 2 * 0.2))
    # rate-only mode ignores the reference rates
    u_phi1, u_theta1, _ = attitude_pd(
        x, 0.05, 0.1, 0.0, 0.2, -0.1, GAINS, Limits(error_rate_d=False)
    )
    assert u_phi1 == pytest.approx(-(7.5 * 0.05 + 1.0 * 0.5))
    assert u_theta1 == pytest.approx(-(8 * -0.3 + 2.5 * -0.4))


def test_yaw_error_wraps_the_short_way():
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    x = state(psi=3.0)
    _, _, u_psi = attitude_pd(x, 0, 0, -3.0, 0, 0, GAINS, Limits())
    # From 3.0 to -3.0 the short way is up through pi: error wrap(6.0) = -0.28, torque positive.
    assert u_psi == pytest.approx(13 * (2 * math.pi - 6.0))


@pytest.mark.parametrize("u", [(4.6, 0.1, -0.2, 0.01), (5.0, -0.3, 0.0, -0.02), (3.0, 0, 0, 0)])
def test_mixer_inverts_eq2(u):
    w = mix(*u, AF)
    back = rotor_inputs(w, AF)[:4]
    assert back == pytest.approx(u, rel=1e-9, abs=1e-12)


def test_mixer_saturation_keeps_rotors_in_range_and_thrust_first():
    w = mix(AF.max_thrust * 0.9, 3.0, -3.0, 1.0, AF)
    assert all(0.0 <= wi <= AF.omega_max * (1 + 1e-12) for wi in w)
    u_z, u_phi, u_theta, _u_psi, _ = rotor_inputs(w, AF)
    assert u_z == pytest.approx(AF.max_thrust * 0.9, rel=1e-9)  # thrust kept
    assert u_phi / u_theta == pytest.approx(-1.0)  # tilt direction kept
    assert abs(u_phi) < 3.0
    # yaw is what gives way
    w2 = mix(AF.hover_thrust, 0.2, 0.0, 5.0, AF)
    uz2, uphi2, _, upsi2, _ = rotor_inputs(w2, AF)
    assert uz2 == pytest.approx(AF.hover_thrust) and uphi2 == pytest.approx(0.2)
    assert 0 < upsi2 < 5.0


def test_mixer_attitude_first_moves_the_collective_before_scaling():
    f_max = AF.max_thrust / 4
    # Near full thrust, 1.2 N of pitch does not fit above the collective: thrust gives way.
    w = mix(AF.max_thrust * 0.9, 0.0, 1.2, 0.0, AF, attitude_first=True)
    u_z, u_phi, u_theta, _, _ = rotor_inputs(w, AF)
    assert u_theta == pytest.approx(1.2, rel=1e-9) and u_phi == pytest.approx(0.0, abs=1e-12)
    assert u_z == pytest.approx(4 * (f_max - 0.6), rel=1e-9)  # lowered just enough
    assert rotor_inputs(mix(AF.max_thrust * 0.9, 0.0, 1.2, 0.0, AF), AF)[2] < 1.2  # default
    # More than half a rotor's range: the collective goes to the middle, then both scale.
    w = mix(AF.max_thrust * 0.9, 2 * f_max, -4 * f_max, 0.0, AF, attitude_first=True)
    u_z, u_phi, u_theta, _, _ = rotor_inputs(w, AF)
    assert u_z == pytest.approx(2 * f_max, rel=1e-9)
    assert u_theta == pytest.approx(-f_max, rel=1e-9) and u_phi / u_theta == pytest.approx(-0.5)
    assert all(0.0 <= wi <= AF.omega_max * (1 + 1e-12) for wi in w)
    # With room to spare nothing changes.
    assert mix(AF.hover_thrust, 0.1, 0.2, 0.0, AF, attitude_first=True) == mix(
        AF.hover_thrust, 0.1, 0.2, 0.0, AF
    )


def test_mixer_thrust_limits():
    w = mix(100.0, 0, 0, 0, AF, thrust_min=0.05, thrust_max=0.9)
    assert rotor_inputs(w, AF)[0] == pytest.approx(0.9 * AF.max_thrust)
    w = mix(-5.0, 0, 0, 0, AF, thrust_min=0.05, thrust_max=0.9)
    assert rotor_inputs(w, AF)[0] == pytest.approx(0.05 * AF.max_thrust)


@pytest.mark.parametrize("target", [0.01, 1.0, 25.0, -7.0])
def test_shaper_reaches_target_within_limits_without_overshoot(target):
    s, lim, dt = AxisShaper(), ShaperLimits(), 0.004
    peak_v = peak_a = 0.0
    extreme = 0.0
    for _ in range(int(30 / dt)):
        s.update(target, dt, lim)
        peak_v, peak_a = max(peak_v, abs(s.v)), max(peak_a, abs(s.a))
        extreme = max(extreme, s.r / target)
    assert s.r == pytest.approx(target, abs=1e-6 + 1e-6 * abs(target))
    assert peak_v <= lim.speed_toward(target) * 1.001 and peak_a <= lim.acc_max * 1.05
    assert extreme <= 1.0 + 1e-6


def test_cascade_output_holds_hover():
    c = Cascade(GAINS, Limits(), AF)
    x = state(z=10)
    c.reset(0, 0, 10)
    c.update_position(0.0, x, Reference(z=10))
    w = c.update_attitude(0.0, x)
    assert w == pytest.approx((AF.hover_omega,) * 4)
