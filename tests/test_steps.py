"""Done-when: with default gains, unit steps on every axis settle on the nonlinear plant."""

import numpy as np
import pytest
from quad_sitl.autopilot.experiment import STEP_AXES, fly_step
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.autopilot.simulation import Simulation


@pytest.mark.parametrize("axis", STEP_AXES)
@pytest.mark.parametrize("amplitude", [1.0, -1.0])
def test_unit_step_settles_within_two_percent(axis, amplitude):
    r = fly_step(axis, amplitude, 8.0)
    assert r.metrics.percent_error < 2.0
    assert r.metrics.settling_time_s < 4.0


def test_x_step_with_yaw_settles_on_all_axes():
    # FIELD-NOTES: a 1 m step in x, y, z with yaw 0.5 rad settles with the error-rate D term.
    sim = Simulation(state=(0, 0, 10, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    ref = sim.reference
    ref.x, ref.y, ref.z, ref.psi = 1.0, 1.0, 11.0, 0.5
    tr = sim.run(8.0, record_every=100)
    assert tr.x[-1][:6] == pytest.approx((1, 1, 11, 0, 0, 0.5), abs=0.01)


def test_hover_feedforward_removes_the_mg_over_kz_offset():
    without = Simulation(ParameterSet({"POS_Z_FF": 0}), state=(0, 0, 10) + (0,) * 9)
    tr = without.run(8.0, record_every=100)
    offset = 10 - tr.x[-1][2]
    assert offset == pytest.approx(0.468 * 9.81 / 13, rel=0.01)
    with_ff = Simulation(state=(0, 0, 10) + (0,) * 9).run(8.0, record_every=100)
    assert with_ff.x[-1][2] == pytest.approx(10, abs=1e-4)


def test_parameter_variation_is_unknown_to_the_controller_but_still_flies():
    r = fly_step("z", 1.0, 8.0, ParameterSet({"SIM_MASS_SCALE": 1.3, "POS_Z_FF": 1}))
    # the hover feed-forward uses the nominal mass: 30 % more mass sags by 0.3·m·g/k_z^p
    assert r.metrics.final_value == pytest.approx(1.0 - 0.3 * 0.468 * 9.81 / 13, abs=0.01)


def test_paper_disturbance_degrades_but_stays_bounded():
    clean = fly_step("y", 1.0, 10.0)
    noisy = fly_step("y", 1.0, 10.0, ParameterSet({"DIST_KIND": 3}))
    half = len(clean.response) // 2
    wander_clean = np.std(clean.response[half:])
    wander_noisy = np.std(noisy.response[half:])
    assert wander_noisy > 100 * wander_clean and wander_noisy > 0.002
    assert noisy.metrics.percent_error > 0.1
    assert abs(noisy.metrics.final_value - 1.0) < 0.2


def test_disturbance_is_reproducible_from_its_seed():
    a = fly_step("x", 1.0, 3.0, ParameterSet({"DIST_KIND": 3, "DIST_SEED": 4}))
    b = fly_step("x", 1.0, 3.0, ParameterSet({"DIST_KIND": 3, "DIST_SEED": 4}))
    c = fly_step("x", 1.0, 3.0, ParameterSet({"DIST_KIND": 3, "DIST_SEED": 5}))
    assert (a.trajectory.x == b.trajectory.x).all()
    assert not (a.trajectory.x == c.trajectory.x).all()


def test_parameter_change_takes_effect_at_the_next_tick():
    sim = Simulation(state=(0, 0, 10) + (0,) * 9)
    sim.reference.z = 11.0
    sim.run(0.5)
    sim.params.set("POS_Z_KP", 0.0)
    assert sim.cascade.gains.z_kp == 13.0
    sim.step()
    assert sim.cascade.gains.z_kp == 0.0
