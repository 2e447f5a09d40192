"""The compiled batch stepper against the readable reference, case by case."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from quad_sitl.autopilot.batch import BatchSimulation, Case
from quad_sitl.autopilot.cascade import Reference
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.autopilot.simulation import Simulation

HOVER = (0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
CASES = [
    ({}, Reference(x=1.0, y=1.0, z=11.0, psi=0.5)),
    (
        {"SIM_MASS_SCALE": 1.3, "SIM_IXX_SCALE": 0.8, "DIST_KIND": 3, "DIST_SEED": 7},
        Reference(x=-1.0, z=10.0),
    ),
    (
        {"POS_X_KP": 20.0, "ATT_PITCH_KD": 3.0, "DIST_KIND": 2, "DIST_MAG": 100.0},
        Reference(x=2.0, y=-0.5, z=9.0, psi=-1.0),
    ),
    ({"POS_SHAPE": 0, "ATT_D_MODE": 0, "DIST_KIND": 1, "DIST_T0": 1.0}, Reference(z=10.5)),
    ({"ATT_D_MODE": 1}, Reference(x=0.05, z=10.0)),  # the unstable cascade diverges alike
    (
        {"COMP_XY": 1, "COMP_Z": 1, "COMP_ATT": 1, "DIST_KIND": 3, "SIM_MASS_SCALE": 1.3},
        Reference(x=1.0, y=-1.0, z=10.5, psi=0.3),
    ),
    ({"COMP_Z": 1, "COMP_Z_F": 40.0, "SIM_IZZ_SCALE": 1.2}, Reference(z=11.0)),
    ({"COMP_ATT": 1, "DIST_KIND": 1, "DIST_ATT_MAG": 2.0}, Reference(y=1.0, z=10.0)),
    (
        {"MIX_PRIORITY": 1, "SIM_MASS_SCALE": 1.4, "DIST_KIND": 3, "COMP_Z": 1},
        Reference(x=2.0, z=10.0),
    ),
    ({"ATT_TILT_SMOOTH": 0, "DIST_KIND": 3}, Reference(x=1.5, y=1.0, z=10.0, psi=0.4)),
]
DURATION = 4.0


def reference_run(params, ref, duration=DURATION):
    # The readable controller on the compiled plant step, which the kernel shares: some cases
    # (COMP_ATT under a step on the attitude channels) turn a 1e-14 change of state into 5e-7
    # over 4 s, so only the same arithmetic agrees at 1e-9. tests/test_fast.py holds the
    # compiled step to the Python one.
    sim = Simulation(ParameterSet(params), state=HOVER, backend="numba")
    for name in ("x", "y", "z", "psi"):
        setattr(sim.reference, name, getattr(ref, name))
    out = [sim.state]
    for _ in range(round(duration * 1000) // 100):
        for _ in range(100):
            sim.step()
        out.append(sim.state)
    return np.array(out)


def test_batch_equals_reference_case_by_case():
    batch = BatchSimulation([Case(ParameterSet(p), HOVER, r) for p, r in CASES], DURATION)
    got = batch.run(DURATION, record_every=100)
    for i, (p, r) in enumerate(CASES):
        want = reference_run(p, r)
        assert got[:, i].shape == want.shape
        np.testing.assert_allclose(got[:, i], want, rtol=1e-9, atol=1e-9, err_msg=str(p))


def test_vehicles_are_independent():
    one = BatchSimulation([Case(ParameterSet(CASES[1][0]), HOVER, CASES[1][1])], DURATION)
    many = BatchSimulation([Case(ParameterSet(p), HOVER, r) for p, r in CASES], DURATION)
    one.run(DURATION)
    many.run(DURATION)
    np.testing.assert_array_equal(one.states[0], many.states[1])
    assert not np.allclose(many.states[0], many.states[1])


@pytest.mark.parametrize("n", [1, 8])
def test_split_runs_equal_one_run(n):
    a = BatchSimulation([Case(ParameterSet(CASES[2][0]), HOVER, CASES[2][1])], DURATION)
    b = BatchSimulation([Case(ParameterSet(CASES[2][0]), HOVER, CASES[2][1])], DURATION)
    a.run(DURATION)
    for _ in range(n):
        b.run(DURATION / n)
    np.testing.assert_array_equal(a.states, b.states)


def test_the_linear_model_is_refused_not_misflown():
    with pytest.raises(ValueError, match="batch stepper"):
        BatchSimulation([Case(ParameterSet({"SIM_MODEL": 1}), HOVER, Reference(z=10.0))], 1.0)


def test_a_sagging_pack_is_refused_not_misflown():
    with pytest.raises(ValueError, match="full pack"):
        BatchSimulation([Case(ParameterSet({"SIM_BATT_THRUST": 1}), HOVER, Reference(z=10.0))], 1.0)


def test_recording_equals_stepping_and_its_flags_are_the_extremes():
    cases = [Case(ParameterSet(p), HOVER, r) for p, r in CASES]
    a, b = BatchSimulation(cases, DURATION), BatchSimulation(cases, DURATION)
    full = a.run(1.0, record_every=1)  # every tick
    one, flags = b.record(1.0, 10, 0)
    np.testing.assert_array_equal(one, full[::10, :, 0])
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(flags[:, 0], np.max(np.abs(full[1:, :, 3:5]), axis=(0, 2)))
    np.testing.assert_array_equal(flags[:, 1], np.min(full[1:, :, 2], axis=0))


MOVING = (0.5, -0.3, 10.0, 0.2, -0.3, 2.0, 8.0, -5.0, 0.5, 0.1, 0.0, -0.2)


@pytest.mark.parametrize(
    "params",
    [{}, {"POS_LEASH": 1.0}, {"POS_X_KP": 30.0, "DIST_KIND": 3, "SIM_MASS_SCALE": 1.3}],
    ids=["start-from-motion", "short-leash", "leash-under-disturbance"],
)
def test_batch_equals_reference_from_a_moving_state(params):
    """The kernel's start from the vehicle's motion (Cascade.start_from) and its leash
    (position.leash_scale, AxisShaper.shift) against the readable cascade, engaged hard."""
    ref = Reference(x=0.0, y=0.0, z=10.0, psi=0.0)
    batch = BatchSimulation([Case(ParameterSet(params), MOVING, ref)], DURATION)
    got = batch.run(DURATION, record_every=100)[:, 0]
    sim = Simulation(ParameterSet(params), state=MOVING, backend="numba")
    sim.reference.x, sim.reference.y, sim.reference.z, sim.reference.psi = 0.0, 0.0, 10.0, 0.0
    want = [sim.state]
    for _ in range(round(DURATION * 1000) // 100):
        for _ in range(100):
            sim.step()
        want.append(sim.state)
    np.testing.assert_allclose(got, np.array(want), rtol=1e-9, atol=1e-9)


def test_a_run_past_the_first_duration_draws_more_disturbance():
    """The kernel's disturbance table was drawn for the duration given at construction; a
    run beyond it used to hold the last sample for ever."""
    params = {"DIST_KIND": 3, "DIST_SEED": 3}
    ref = Reference(x=1.0, z=10.0)
    batch = BatchSimulation([Case(ParameterSet(params), HOVER, ref)], 1.0)
    got = batch.run(3.0, record_every=100)[:, 0]
    np.testing.assert_allclose(got, reference_run(params, ref, 3.0), rtol=1e-9, atol=1e-9)


# --- every parameter the kernel reads, varied at random against the readable path --------


class _Recorder(ParameterSet):
    """A ParameterSet that notes every name read from it."""

    read: set = set()  # noqa: RUF012 - filled by the coverage test only

    def __getitem__(self, name):
        type(self).read.add(name)
        return super().__getitem__(name)


def kernel_reads() -> set[str]:
    """The parameters ``autopilot.batch.pack`` reads: what the kernel flies with."""
    from quad_sitl.autopilot.batch import pack
    from quad_sitl.sitl.airframe import Airframe

    _Recorder.read = set()
    pack(Case(_Recorder({}), HOVER, Reference(z=10.0)), Airframe())
    return set(_Recorder.read)


RATE_SETS = [
    {"SIM_RATE_HZ": 1000, "ATT_RATE_HZ": 500, "POS_RATE_HZ": 250},
    {"SIM_RATE_HZ": 2000, "ATT_RATE_HZ": 1000, "POS_RATE_HZ": 100},
    {"SIM_RATE_HZ": 500, "ATT_RATE_HZ": 250, "POS_RATE_HZ": 50},
]
# Ranges that keep a flight meaningful for 1.5 s (the table's own ranges are wider).
RANGES = {
    "POS_X_KP": (2, 30), "POS_X_KD": (0.5, 8), "POS_Y_KP": (2, 30), "POS_Y_KD": (0.5, 8),
    "POS_Z_KP": (5, 50), "POS_Z_KD": (1, 12), "ATT_ROLL_KP": (2, 20), "ATT_ROLL_KD": (0.3, 4),
    "ATT_PITCH_KP": (2, 20), "ATT_PITCH_KD": (0.3, 4), "ATT_YAW_KP": (2, 30),
    "ATT_YAW_KD": (0.5, 5), "ATT_TILT_MAX": (0.1, 1.0), "WPNAV_SPEED": (50, 500),
    "WPNAV_SPEED_UP": (30, 400), "WPNAV_SPEED_DN": (30, 300), "POS_ACC_MAX": (0.5, 6),
    "POS_LEASH": (0.0, 9.0), "MIX_THR_MIN": (0.0, 0.2), "MIX_THR_MAX": (0.7, 1.0),
    "COMP_XY_F": (2, 40), "COMP_Z_F": (5, 150), "COMP_ATT_F": (5, 150),
    "SIM_MASS_SCALE": (0.7, 1.5), "SIM_IXX_SCALE": (0.7, 1.5), "SIM_IYY_SCALE": (0.7, 1.5),
    "SIM_IZZ_SCALE": (0.7, 1.5), "SIM_ARM_SCALE": (0.8, 1.2), "DIST_MAG": (0, 400),
    "DIST_ATT_MAG": (0, 3), "DIST_RATE_HZ": (1, 50), "DIST_FREQ_HZ": (0.1, 5),
    "DIST_T0": (0, 1.0),
}  # fmt: skip
SWITCHES = {
    "POS_Z_FF": (0, 1), "POS_Z_TILT": (0, 1), "ATT_TILT_SMOOTH": (0, 1), "POS_SHAPE": (0, 1),
    "ATT_D_MODE": (0, 1), "MIX_PRIORITY": (0, 1), "COMP_XY": (0, 1), "COMP_Z": (0, 1),
    "COMP_ATT": (0, 1), "DIST_KIND": (0, 3), "DIST_AXES": (0, 63),
    "DIST_SEED": (0, 16_777_215),
}  # fmt: skip
RATE_NAMES = {"SIM_RATE_HZ", "ATT_RATE_HZ", "POS_RATE_HZ"}
# the kernel flies the nonlinear model on a full pack only, and refuses the others
FIXED = {"SIM_MODEL", "SIM_BATT_THRUST"}


def test_every_parameter_the_kernel_reads_is_varied_by_the_differential_test():
    varied = set(RANGES) | set(SWITCHES) | RATE_NAMES | FIXED
    assert kernel_reads() <= varied, kernel_reads() - varied


@st.composite
def parameter_sets(draw):
    values = dict(draw(st.sampled_from(RATE_SETS)))
    for name, (lo, hi) in RANGES.items():
        if draw(st.booleans()):
            values[name] = draw(st.floats(lo, hi))
    for name, (lo, hi) in SWITCHES.items():
        if draw(st.booleans()):
            values[name] = draw(st.integers(lo, hi))
    if values.get("MIX_THR_MIN", 0.05) >= values.get("MIX_THR_MAX", 0.95):
        values.pop("MIX_THR_MIN")
    return values


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    parameter_sets(),
    st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(8, 12), st.floats(-3, 3)),
    st.tuples(st.floats(-4, 4), st.floats(-4, 4), st.floats(-0.3, 0.3), st.floats(-2, 2)),
)
def test_kernel_equals_the_readable_cascade_for_random_parameters(params, target, motion):
    vx, vy, tilt, psi = motion
    state = (0.0, 0.0, 10.0, tilt, -tilt / 2, psi, vx, vy, 0.0, 0.0, 0.0, 0.0)
    ref = Reference(x=target[0], y=target[1], z=target[2], psi=target[3])
    duration = 1.5
    batch = BatchSimulation([Case(ParameterSet(params), state, ref)], duration)
    got = batch.run(duration, record_every=100)[:, 0]
    sim = Simulation(ParameterSet(params), state=state, backend="numba")
    sim.reference.x, sim.reference.y, sim.reference.z = ref.x, ref.y, ref.z
    sim.reference.psi = ref.psi
    per_record = 100  # ticks, as run(record_every=100) records
    want = [sim.state]
    for _ in range(round(duration / sim.plant.dt) // per_record):
        for _ in range(per_record):
            sim.step()
        want.append(sim.state)
    np.testing.assert_allclose(got, np.array(want), rtol=1e-9, atol=1e-9, err_msg=str(params))
