"""The disturbance observer: what it estimates, that it has no algebraic loop, and what it
buys on the vehicle."""

import math

import numpy as np
import pytest

from autopilot.compensator import DisturbanceObserver, zoh_double_pole
from autopilot.experiment import fly_step, hover_state
from autopilot.params import ParameterSet
from autopilot.simulation import Simulation
from tools.study import COMPENSATE, MILD_BANDWIDTH


def _double_integrator(q, b=2.0, f=30.0, dt=0.004, steps=500, comp=True):
    """y'' = b(u + q) under PD, sampled every dt, integrated finely between samples."""
    obs = DisturbanceObserver(f, b, dt)
    obs.reset(0.0)
    y = v = u = qh = 0.0
    for _ in range(steps):
        qh, _ = obs.update(v, u)  # u: what was held over the interval that just ended
        u = -(5 * y + 2 * v) - (qh if comp else 0.0)
        for _ in range(20):
            v += b * (u + q) * dt / 20
            y += v * dt / 20
    return qh, y


def test_estimates_a_constant_disturbance_and_rejects_it():
    qh, y = _double_integrator(0.7)
    assert qh == pytest.approx(0.7, rel=1e-6)
    _, y_plain = _double_integrator(0.7, comp=False)
    assert abs(y) < 1e-2 * abs(y_plain)  # PD alone leaves b q / k_p; the observer removes it


def test_zero_order_hold_matches_scipy():
    from scipy import signal

    f, dt = 37.0, 0.004
    A = np.array([[0.0, 1.0], [-f * f, -2.0 * f]])
    B, C, D = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    Ad, Bd, *_ = signal.cont2discrete((A, B, C, D), dt, "zoh")
    ad, bd = zoh_double_pole(f, dt)
    assert np.allclose(ad, Ad, rtol=1e-12, atol=1e-15)
    assert np.allclose(bd, Bd[:, 0], rtol=1e-12, atol=1e-15)


def test_the_estimate_follows_F_and_its_rate_is_its_derivative():
    """For q(t) = sin(2t), q_hat lags by F's phase and q_hat' is the slope of q_hat."""
    f, b, dt, w = 20.0, 3.0, 0.001, 2.0
    obs = DisturbanceObserver(f, b, dt)
    obs.reset(0.0)
    qs, dqs = [], []
    for k in range(1, 6001):  # y'' = b q with u = 0: the rate is the integral of b q
        t = k * dt
        qh, dqh = obs.update(b * (1.0 - math.cos(w * t)) / w, 0.0)
        qs.append(qh)
        dqs.append(dqh)
    t = np.arange(1, 6001) * dt
    F = f * f / (1j * w + f) ** 2
    expected = abs(F) * np.sin(w * t + np.angle(F))
    assert np.max(np.abs(np.array(qs[3000:]) - expected[3000:])) < 2e-3
    slope = np.gradient(np.array(qs), dt)
    assert np.max(np.abs(slope[3000:-1] - np.array(dqs[3000:-1]))) < 2e-2


def test_the_input_of_the_interval_counts_but_not_a_later_one():
    a, b = DisturbanceObserver(20.0, 3.0, 0.002), DisturbanceObserver(20.0, 3.0, 0.002)
    a.reset(0.1)
    b.reset(0.1)
    assert a.update(0.1, 5.0) != b.update(0.1, -5.0)  # the interval's input is accounted
    qa, qb = a.update(0.1, 0.0), b.update(0.1, 0.0)
    assert qa != qb  # and remembered
    with pytest.raises(ValueError, match="f > 0"):
        DisturbanceObserver(0.0, 1.0, 0.01)


def test_mass_mismatch_sag_is_removed():
    params = {"SIM_MASS_SCALE": 1.3}
    sag = Simulation(ParameterSet(params), state=hover_state()).run(8.0, record_every=100)
    fixed = Simulation(ParameterSet({**params, "COMP_Z": 1}), state=hover_state()).run(
        8.0, record_every=100
    )
    assert 10.0 - sag.x[-1][2] == pytest.approx(0.3 * 0.468 * 9.81 / 13, rel=0.02)
    assert abs(10.0 - fixed.x[-1][2]) < 1e-3


VARIATIONS = [
    {},
    {"SIM_MASS_SCALE": 1.3, "SIM_IXX_SCALE": 1.2, "SIM_IYY_SCALE": 1.2, "SIM_IZZ_SCALE": 1.2},
    {"SIM_MASS_SCALE": 1.3, "SIM_IXX_SCALE": 0.8, "SIM_IYY_SCALE": 0.8, "SIM_IZZ_SCALE": 0.8},
]


def _no_longer(comp, plain):
    """Settling time no longer; NaN (never settles) is longer than any time."""
    if math.isnan(plain.settling_time_s):
        return True
    return not math.isnan(comp.settling_time_s) and comp.settling_time_s <= plain.settling_time_s


@pytest.mark.parametrize("variation", VARIATIONS, ids=["nominal", "heavy+I", "heavy-I"])
def test_altitude_target_under_the_paper_disturbance_and_variations(variation):
    """Issue 6's target on z: 5x smaller RMS error (second half), settling no longer."""
    var = {"DIST_KIND": 3, **variation}
    plain = fly_step("z", 1.0, 10.0, ParameterSet(var)).metrics
    comp = fly_step("z", 1.0, 10.0, ParameterSet({**var, "COMP_Z": 1})).metrics
    assert comp.steady_rms_error * 5 < plain.steady_rms_error
    assert _no_longer(comp, plain)


@pytest.mark.slow
@pytest.mark.parametrize("axis", ["x", "y", "z"])
@pytest.mark.parametrize("variation", VARIATIONS, ids=["nominal", "heavy+I", "heavy-I"])
def test_target_on_every_axis_where_the_vehicle_has_the_authority(axis, variation):
    """Issue 6's target on every position axis, at a 50 mg random disturbance (a fifth of the
    paper's as read here). At 250 mg it holds on z only: cancelling +-0.25 g on x and y asks
    for tilt accelerations beyond this airframe's (autopilot/compensator.py)."""
    var = {"DIST_KIND": 3, "DIST_MAG": 50.0, **variation}
    plain = fly_step(axis, 1.0, 10.0, ParameterSet(var)).metrics
    comp = {**COMPENSATE[axis], **MILD_BANDWIDTH[axis]}  # the reproduce study's comp_mild
    got = fly_step(axis, 1.0, 10.0, ParameterSet({**var, **comp})).metrics
    assert got.steady_rms_error * 5 < plain.steady_rms_error
    assert _no_longer(got, plain)


@pytest.mark.parametrize("variation", VARIATIONS, ids=["nominal", "heavy+I", "heavy-I"])
def test_horizontal_compensation_helps_under_the_paper_disturbance(variation):
    """COMP_XY at its default bandwidth, on all three plants: x and y wander less under the
    paper's disturbance, and settle, where the PD alone does not (or no sooner). It is far from
    the 5x of issue 6: see autopilot/compensator.py on the tilt authority."""
    var = {"DIST_KIND": 3, **variation}
    for axis in ("x", "y"):
        plain = fly_step(axis, 1.0, 10.0, ParameterSet(var)).metrics
        comp = fly_step(axis, 1.0, 10.0, ParameterSet({**var, "COMP_XY": 1})).metrics
        assert comp.steady_rms_error * 1.4 < plain.steady_rms_error
        assert _no_longer(comp, plain)
