"""The compiled plant step against the readable reference, case by case."""

import numpy as np
import pytest

pytest.importorskip("numba")

from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.plant import Plant

CASES = [
    ((0, 0, 10, 0, 0, 0, 0, 0, 0, 0, 0, 0), (620.0, 620.0, 620.0, 620.0), (0.0,) * 6),
    (
        (1, -2, 5, 0.3, -0.2, 1.0, 0.5, -1, 2, 1, -2, 0.5),
        (700.0, 500.0, 650.0, 600.0),
        (0.1, -0.1, 0.2, 0.01, -0.02, 0.001),
    ),
    ((0, 0, 3, 1.2, 0.9, -2.5, 0, 0, 0, 5, -4, 3), (880.0, 0.0, 880.0, 0.0), (0.0,) * 6),
]


@pytest.mark.parametrize("model", ["nonlinear", "linear"])
@pytest.mark.parametrize("case", range(len(CASES)))
def test_numba_step_equals_python_step(model, case):
    x0, w, q = CASES[case]
    af = Airframe().scaled(mass=1.3, Ixx=0.9)
    a = Plant(af, model, state=x0, backend="python")
    b = Plant(af, model, state=x0, backend="numba")
    for _ in range(500):
        a.step(w, q)
        b.step(w, q)
    assert np.allclose(a.state, b.state, rtol=1e-12, atol=1e-12)


def test_full_step_identical_with_both_backends():
    from quad_sitl.autopilot.experiment import fly_step

    a = fly_step("x", 1.0, 3.0, backend="python")
    b = fly_step("x", 1.0, 3.0, backend="numba")
    assert np.allclose(a.trajectory.x, b.trajectory.x, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("model", ["nonlinear", "linear"])
def test_one_step_from_many_states(model):
    # Attitude rates from slow to tumbling: the compiled RK4 turns its stage angles by the
    # addition formula with a series below 0.02 rad a stage and calls sin and cos above it.
    af = Airframe()
    rng = np.random.default_rng(3)
    a = Plant(af, model, backend="python")
    b = Plant(af, model, backend="numba")
    for rate in (0.1, 5.0, 30.0, 45.0, 200.0):  # rad/s; 40 at 1 kHz is the series' edge
        for _ in range(40):
            position = rng.normal(0, 1, 3) + np.array([0.0, 0.0, 5.0])
            angles, velocity = rng.uniform(-3, 3, 3), rng.normal(0, 2, 3)
            x = np.concatenate([position, angles, velocity, rng.uniform(-rate, rate, 3)])
            w, q = rng.uniform(0, 880, 4), rng.normal(0, 0.1, 6)
            a.state = b.state = tuple(x)
            a.step(tuple(w), tuple(q))
            b.step(tuple(w), tuple(q))
            assert np.allclose(a.state, b.state, rtol=1e-13, atol=1e-13), (rate, x)
