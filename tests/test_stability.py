"""FIELD-NOTES' stability result: Table I is stable only with the error-rate D term."""

import numpy as np
import pytest
from quad_sitl.autopilot.experiment import fly_step
from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.autopilot.linear import axis_poles, cascade_poles
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.sitl.airframe import Airframe

AF = Airframe()


def test_linear_cascade_poles_stable_with_error_rate_d():
    poles = cascade_poles(Gains(), Limits(error_rate_d=True), AF)
    assert all(p.stable for p in poles.values())


def test_rate_only_d_is_unstable_on_x_as_routh_hurwitz_predicts():
    g = Gains()
    assert g.pitch_kp * g.x_kd < g.pitch_kd * g.x_kp  # 8·3 < 2.5·13
    p = axis_poles("x", g, Limits(error_rate_d=False), AF)
    assert not p.stable
    assert max(p.poles.real) == pytest.approx(0.863, abs=0.01)
    # y satisfies the condition (7.5·2.5 > 1·8) and is stable either way
    assert axis_poles("y", g, Limits(error_rate_d=False), AF).stable


def test_x_characteristic_polynomial_matches_field_notes():
    g, b = Gains(), AF.arm_length / AF.Iyy
    A = np.poly(axis_poles("x", g, Limits(error_rate_d=False), AF).poles).real
    G = 9.81
    expected = [
        1,
        b * g.pitch_kd,
        b * g.pitch_kp,
        G * b * g.pitch_kp * g.x_kd,
        G * b * g.pitch_kp * g.x_kp,
    ]
    assert np.allclose(A, expected, rtol=1e-9)


def test_nonlinear_plant_diverges_with_rate_only_d_and_settles_with_error_rate():
    good = fly_step("x", 0.05, 6.0, ParameterSet({"ATT_D_MODE": 0}))
    bad = fly_step("x", 0.05, 6.0, ParameterSet({"ATT_D_MODE": 1}))
    assert good.metrics.percent_error < 0.5
    tail = bad.response[len(bad.response) // 2 :]
    assert np.ptp(tail) > 0.5  # a growing oscillation, far beyond the 0.05 m step


def test_margins_agree_with_the_poles():
    from quad_sitl.autopilot.linear import loop_margins, warnings_for

    good = {m.loop: m for m in loop_margins(Gains(), Limits(), AF)}
    assert all(m.phase_margin_deg > 45 for m in good.values())
    bad = {m.loop: m for m in loop_margins(Gains(), Limits(error_rate_d=False), AF)}
    assert bad["x (outer)"].phase_margin_deg < 0  # unstable: negative phase margin
    assert 0 < bad["y (outer)"].phase_margin_deg < 5  # stable, barely (damping 0.01)
    # inner loops do not depend on the D-term choice
    assert bad["pitch (inner)"].phase_margin_deg == pytest.approx(
        good["pitch (inner)"].phase_margin_deg
    )
    assert warnings_for(Gains(), Limits(), AF) == []
    w = warnings_for(Gains(), Limits(error_rate_d=False), AF)
    assert any(t.startswith("x loop unstable") for t in w)
    assert any(t.startswith("y loop badly damped") for t in w)


def test_pm_of_a_pure_pd_on_a_double_integrator_is_analytic():
    import math

    from quad_sitl.autopilot.linear import loop_margins

    # z: L = (kp + kd s)/(m s²); at crossover the phase is -180 + atan(kd w / kp)
    g = Gains(z_kp=13.0, z_kd=3.0)
    z = next(m for m in loop_margins(g, Limits(), AF) if m.loop == "z (inner)")
    w = z.crossover_rad_s
    assert abs(complex(13, 3 * w)) / (AF.mass * w * w) == pytest.approx(1.0, rel=2e-3)
    assert z.phase_margin_deg == pytest.approx(math.degrees(math.atan(3 * w / 13)), abs=0.2)


HEAVY = {"SIM_MASS_SCALE": 1.3, "SIM_IXX_SCALE": 1.2, "SIM_IYY_SCALE": 1.2, "SIM_IZZ_SCALE": 1.2}


def _steady(axis, smooth, plant=None, mix=0, seeds=16):
    """RMS error over the second half of a 1 m step, under the paper's disturbance, per seed."""
    from quad_sitl.autopilot.batch import fly_steps

    cases = [
        {"DIST_KIND": 3, "DIST_SEED": s, "ATT_TILT_SMOOTH": smooth, "MIX_PRIORITY": mix,
         **(plant or {})} for s in range(seeds)
    ]  # fmt: skip
    return fly_steps(axis, 1.0, 10.0, cases)["steady_rms_error"]


@pytest.mark.xdist_group("cores")  # the batch stepper on every core
def test_smooth_tilt_limit_keeps_x_from_limit_cycling():
    """Table I under the paper's disturbance, 16 seeds, without the leash (POS_LEASH 0): with
    the clamp the tilt reference crosses the band below the limit between ticks without its
    rate (position.limit_tilt), and x limit-cycles in 5 seeds of the nominal plant and in all
    16 of a vehicle 30 % heavy (20 % more inertia). Smooth, the nominal plant holds x within
    4 cm in every seed, and so does the heavy one with the attitude-first mixer."""
    off = {"POS_LEASH": 0.0}
    assert (_steady("x", 0, off) > 0.1).sum() == 5
    assert _steady("x", 1, off).max() < 0.05
    assert (_steady("x", 0, {**HEAVY, **off}) > 0.1).sum() == 16
    assert (_steady("x", 1, {**HEAVY, **off}) > 0.1).sum() == 2  # thrust first runs out
    assert _steady("x", 1, {**HEAVY, **off}, mix=1).max() < 0.05


@pytest.mark.xdist_group("cores")
def test_the_leash_stops_what_is_left_of_the_deep_saturation():
    """The same with the leash (the default): it caps the PD's demand, so no seed runs away.
    The clamp still jumps the band on the nominal plant, but in 2 seeds (at most 0.32 m RMS,
    against 3.1 m), and the heavy vehicle flying thrust first is off by 0.13 m at worst in
    1 seed, against 0.55 m in 2."""
    clamp = _steady("x", 0)
    assert (clamp > 0.1).sum() == 2 and clamp.max() < 0.35
    heavy = _steady("x", 1, HEAVY)
    assert (heavy > 0.1).sum() == 1 and heavy.max() < 0.15
    assert _steady("x", 1).max() < 0.05
