"""The plant: equilibrium, free fall, symmetry, RK4 against solve_ivp, linear vs nonlinear."""

import math

import numpy as np
import pytest
from quad_sitl.sitl.airframe import Airframe, G, default_airframe, load_airframe
from quad_sitl.sitl.dynamics import linear_dynamics, nonlinear_dynamics, rotor_inputs
from quad_sitl.sitl.plant import Plant
from scipy.integrate import solve_ivp

AF = Airframe()
Q0 = (0.0,) * 6


def hover_omega(af=AF):
    return (af.hover_omega,) * 4


def airborne(z=10.0, **kw):
    x = dict(x=0, y=0, z=z, phi=0, theta=0, psi=0, xd=0, yd=0, zd=0, phid=0, thetad=0, psid=0)
    x.update(kw)
    return tuple(float(v) for v in x.values())


def test_default_airframe_is_luukkonen_with_thrust_to_weight_near_two():
    af = default_airframe()
    assert af == AF
    assert af.mass == 0.468 and af.k_f == 2.980e-6 and af.Izz == 8.801e-3
    assert 1.9 < af.thrust_to_weight < 2.1
    assert af.hover_omega == pytest.approx(620.6, abs=0.1)


def test_airframe_toml_loads_and_rejects_bad_values(tmp_path):
    good = tmp_path / "big.toml"
    good.write_text('name = "big"\nmass = 1.2\nomega_max = 1000.0\n')
    af = load_airframe(good)
    assert af.mass == 1.2 and af.omega_max == 1000.0 and af.Ixx == AF.Ixx
    bad = tmp_path / "bad.toml"
    bad.write_text("mass = -1.0\n")
    with pytest.raises(ValueError, match="mass"):
        load_airframe(bad)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("weight = 1.0\n")
    with pytest.raises(ValueError, match="unknown keys weight"):
        load_airframe(unknown)


def test_hover_is_an_equilibrium():
    p = Plant(AF, state=airborne())
    for _ in range(2000):
        p.step(hover_omega(), Q0)
    assert np.allclose(p.state, airborne(), atol=1e-9)


def test_free_fall_matches_gravity():
    z0 = 100.0
    p = Plant(AF, state=airborne(z0))
    for _ in range(1000):  # 1 s with rotors stopped
        p.step((0.0,) * 4, Q0)
    assert p.state[2] == pytest.approx(z0 - 0.5 * G, abs=1e-9)
    assert p.state[8] == pytest.approx(-G, abs=1e-9)


def test_starts_landed_and_rests_on_the_ground_below_weight():
    p = Plant(AF)
    assert p.on_ground
    w = (AF.hover_omega * 0.95,) * 4  # thrust below weight
    for _ in range(500):
        p.step(w, Q0)
    assert p.state[2] == 0.0 and p.state[8] == 0.0
    for _ in range(500):  # above weight: it lifts off
        p.step((AF.hover_omega * 1.1,) * 4, Q0)
    assert p.state[2] > 0.01 and p.state[8] > 0


def test_cannot_sink_below_the_ground_when_falling_onto_it():
    p = Plant(AF, state=airborne(0.5, zd=-3.0, xd=1.0, phi=0.1))
    for _ in range(1000):
        p.step((0.0,) * 4, Q0)
        assert p.state[2] >= 0.0
    assert p.state[2] == 0.0 and p.state[6] == 0.0 and p.state[3] == 0.0


def test_rotor_speed_saturates_thrust():
    p = Plant(AF, state=airborne())
    p.step((1e6, 1e6, 1e6, 1e6), Q0)
    assert p.omega == (AF.omega_max,) * 4
    p.step((-5.0, 100.0, 100.0, 100.0), Q0)
    assert p.omega[0] == 0.0


def test_eq2_inputs_and_signs():
    w = (600.0, 610.0, 620.0, 630.0)
    u_z, u_phi, u_theta, u_psi, om = rotor_inputs(w, AF)
    s = [wi * wi for wi in w]
    assert u_z == pytest.approx(AF.k_f * sum(s))
    assert u_phi == pytest.approx(AF.k_f * (s[1] - s[3]))
    assert u_theta == pytest.approx(AF.k_f * (s[0] - s[2]))
    assert u_psi == pytest.approx(AF.k_tau * (s[0] - s[1] + s[2] - s[3]))
    assert om == pytest.approx(600 - 610 + 620 - 630)
    # The rear rotor (1) faster pitches the nose down (+theta), which accelerates +x (north).
    d = nonlinear_dynamics(0, airborne(), (650.0, 620.0, 600.0, 620.0), Q0, AF)
    assert d[10] > 0
    d = nonlinear_dynamics(0, airborne(theta=0.1), hover_omega(), Q0, AF)
    assert d[6] > 0


def test_mirror_symmetry_of_roll_and_pitch():
    # Swapping the roles of the rotor pairs mirrors the motion: +pitch <-> +roll responses.
    af = Airframe(Ixx=5e-3, Iyy=5e-3, Izz=9e-3, J_R=0.0)
    p1 = Plant(af, state=airborne())
    p2 = Plant(af, state=airborne())
    h = af.hover_omega
    for _ in range(300):
        p1.step((h + 5, h, h - 5, h), Q0)  # pitch
        p2.step((h, h + 5, h, h - 5), Q0)  # roll
    a, b = p1.state, p2.state
    assert a[4] == pytest.approx(b[3], rel=1e-9)  # theta == phi
    assert a[0] == pytest.approx(-b[1], rel=1e-6)  # x == -y: +phi pushes toward -y
    assert a[2] == pytest.approx(b[2], rel=1e-12)


def test_rk4_matches_solve_ivp_on_the_same_inputs():
    x0 = airborne(z=5.0, phi=0.2, theta=-0.1, psi=0.3, xd=1.0, phid=0.5, thetad=-0.3, psid=0.2)
    w = (640.0, 600.0, 615.0, 630.0)
    q = (0.01, -0.02, 0.1, 0.001, -0.002, 0.0005)
    p = Plant(AF, state=x0)
    for _ in range(1000):  # 1 s at 1 kHz
        p.step(w, q)
    ref = solve_ivp(
        lambda t, x: nonlinear_dynamics(t, x, w, q, AF),
        (0, 1.0),
        x0,
        rtol=1e-12,
        atol=1e-12,
        method="DOP853",
    )
    assert np.allclose(p.state, ref.y[:, -1], rtol=1e-8, atol=1e-8)


def test_coupling_signs_conserve_rotational_energy():
    # Torque-free: with the model's body rates (phid, thetad, psid) and no rotor imbalance,
    # 1/2 (Ix p² + Iy q² + Iz r²) is constant. The paper's printed theta line breaks this.
    af = Airframe(Ixx=4e-3, Iyy=6e-3, Izz=9e-3)
    w = (0.0,) * 4  # rotors stopped: no torque, Omega_R = 0; high up, so it falls freely
    x = airborne(1000.0, phid=1.0, thetad=-0.7, psid=0.5)

    def energy(s):
        return 0.5 * (af.Ixx * s[9] ** 2 + af.Iyy * s[10] ** 2 + af.Izz * s[11] ** 2)

    p = Plant(af, state=x)
    e0 = energy(x)
    for _ in range(2000):
        p.step(w, Q0)
    assert energy(p.state) == pytest.approx(e0, rel=1e-8)
    # and the gyroscopic term does no work either
    w = (520.0, 480.0, 520.0, 480.0)
    omega_r = rotor_inputs(w, af)[4]
    d = nonlinear_dynamics(0, x, w, Q0, af)
    gyro_x = af.J_R / af.Ixx * x[10] * omega_r
    assert omega_r != 0 and gyro_x != 0
    power = af.Ixx * x[9] * d[9] + af.Iyy * x[10] * d[10] + af.Izz * x[11] * d[11]
    torque_power = x[11] * rotor_inputs(w, af)[3]
    assert power == pytest.approx(torque_power, abs=1e-12)


def test_linear_model_matches_nonlinear_near_hover():
    x0 = airborne(phi=0.01, theta=-0.01, phid=0.02)
    h = AF.hover_omega
    w = (h + 2, h - 1, h - 2, h + 1)
    a, b = Plant(AF, "nonlinear", state=x0), Plant(AF, "linear", state=x0)
    for _ in range(200):
        a.step(w, Q0)
        b.step(w, Q0)
    assert np.allclose(a.state, b.state, atol=2e-4)
    assert not np.allclose(a.state, b.state, atol=1e-12)  # they are different models


def test_disturbance_enters_as_in_eq4():
    q = (0.1, 0.2, 0.3, 0.01, 0.02, 0.003)
    d0 = linear_dynamics(0, airborne(), hover_omega(), Q0, AF)
    d1 = linear_dynamics(0, airborne(), hover_omega(), q, AF)
    diff = np.subtract(d1, d0)[6:]
    expected = (
        G * 0.1,
        -G * 0.2,
        0.3 / AF.mass,
        AF.arm_length / AF.Ixx * 0.01,
        AF.arm_length / AF.Iyy * 0.02,
        0.003 / AF.Izz,
    )
    assert np.allclose(diff, expected)
    n1 = nonlinear_dynamics(0, airborne(), hover_omega(), q, AF)
    n0 = nonlinear_dynamics(0, airborne(), hover_omega(), Q0, AF)
    assert np.allclose(np.subtract(n1, n0)[6:], expected)


def test_scaled_airframe():
    s = AF.scaled(mass=1.3, Ixx=0.8, Iyy=1.2, arm_length=1.1)
    assert s.mass == pytest.approx(AF.mass * 1.3)
    assert s.Ixx == pytest.approx(AF.Ixx * 0.8) and s.Iyy == pytest.approx(AF.Iyy * 1.2)
    assert s.Izz == AF.Izz and s.arm_length == pytest.approx(AF.arm_length * 1.1)
    assert math.isclose(AF.mass, 0.468)  # the original is untouched


@pytest.mark.parametrize("backend", ["python", "numba"])
@pytest.mark.parametrize("model", ["nonlinear", "linear"])
def test_the_step_a_resting_vehicle_skips_is_the_one_it_would_have_taken(backend, model):
    """At rest on the ground with the rotors stopped and no disturbance, Plant.step returns
    the state without integrating; integrated, the step gives that same state, exactly."""
    from quad_sitl.sitl.integrator import rk4_step
    from quad_sitl.sitl.plant import ground_contact

    rest = (3.0, -2.0, 0.0, 0.0, 0.0, 1.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    p = Plant(Airframe(), model, 1000.0, rest, backend)
    integrated = rk4_step(p._f, 0.0, rest, p.dt, p._inputs, (0.0,) * 6, p.airframe)
    assert integrated[2] < 0.0 and integrated[8] > -0.05  # below the ground, no impact
    assert ground_contact(integrated) == rest
    for _ in range(100):
        assert p.step((0.0,) * 4, (0.0,) * 6) == rest
    assert p.last_impact_speed == 0.0
    # Rotors above hover speed are integrated: the vehicle leaves the ground.
    climbing = p.step((700.0,) * 4, (0.0,) * 6)
    assert climbing[2] > 0.0 and climbing[8] > 0.0
