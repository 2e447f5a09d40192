"""FIELD-NOTES' stability result: Table I is stable only with the error-rate D term."""

import numpy as np
import pytest

from autopilot.experiment import fly_step
from autopilot.gains import Gains, Limits
from autopilot.linear import axis_poles, cascade_poles
from autopilot.params import ParameterSet
from sitl.airframe import Airframe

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
