"""The disturbance observer: what it estimates, that it has no algebraic loop, and what it
buys on the vehicle."""

import pytest

from autopilot.compensator import DisturbanceObserver
from autopilot.experiment import fly_step, hover_state
from autopilot.params import ParameterSet
from autopilot.simulation import Simulation


def _double_integrator(q, b=2.0, f=30.0, dt=0.004, steps=500, comp=True):
    obs = DisturbanceObserver(f, b, dt)
    obs.reset(0.0, 0.0)
    y = v = u = qh = 0.0
    for _ in range(steps):
        qh = obs.update(y, u)
        u = -(5 * y + 2 * v) - (qh if comp else 0.0)
        for _ in range(20):
            v += b * (u + q) * dt / 20
            y += v * dt / 20
    return qh, y


def test_estimates_a_constant_disturbance_and_rejects_it():
    qh, y = _double_integrator(0.7)
    assert qh == pytest.approx(0.7, rel=2e-3)
    _, y_plain = _double_integrator(0.7, comp=False)
    assert abs(y) < 1e-2 * abs(y_plain)  # PD alone leaves b q / k_p; the observer removes it


def test_no_algebraic_loop_the_input_of_a_tick_acts_only_from_the_next():
    a, b = DisturbanceObserver(20.0, 3.0, 0.002), DisturbanceObserver(20.0, 3.0, 0.002)
    a.reset(0.1, 0.0)
    b.reset(0.1, 0.0)
    assert a.update(0.1, 5.0) == b.update(0.1, -5.0)  # q_hat now does not see u now
    assert a.update(0.1, 0.0) != b.update(0.1, 0.0)  # ...but at the next tick it does


def test_mass_mismatch_sag_is_removed():
    params = {"SIM_MASS_SCALE": 1.3}
    sag = Simulation(ParameterSet(params), state=hover_state()).run(8.0, record_every=100)
    fixed = Simulation(ParameterSet({**params, "COMP_Z": 1}), state=hover_state()).run(
        8.0, record_every=100
    )
    assert 10.0 - sag.x[-1][2] == pytest.approx(0.3 * 0.468 * 9.81 / 13, rel=0.02)
    assert abs(10.0 - fixed.x[-1][2]) < 1e-3


def test_altitude_under_the_paper_disturbance_and_variations():
    var = {"DIST_KIND": 3, "SIM_MASS_SCALE": 1.3, "SIM_IXX_SCALE": 1.2, "SIM_IYY_SCALE": 0.8}
    plain = fly_step("z", 1.0, 10.0, ParameterSet(var)).metrics
    comp = fly_step("z", 1.0, 10.0, ParameterSet({**var, "COMP_Z": 1})).metrics
    assert comp.steady_rms_error * 5 < plain.steady_rms_error
    assert comp.percent_error < 0.5 < plain.percent_error
