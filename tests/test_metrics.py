"""Step metrics against analytic responses."""

import math

import numpy as np
import pytest
from quad_sitl.autopilot.metrics import step_metrics, step_metrics_batch


def test_first_order_response():
    tau = 0.5
    t = np.linspace(0, 10, 200001)
    y = 2.0 * (1 - np.exp(-t / tau))
    m = step_metrics(t, y, 2.0)
    assert m.rise_time_s == pytest.approx(tau * math.log(9), abs=1e-3)
    assert m.settling_time_s == pytest.approx(tau * math.log(50), abs=1e-3)
    assert m.overshoot_pct == 0.0
    assert m.percent_error == pytest.approx(0.0, abs=1e-6)
    assert m.rms_error == pytest.approx(2.0 * math.sqrt(tau / 2 / 10), rel=1e-3)


def test_second_order_overshoot_and_final_value():
    zeta, wn = 0.3, 4.0
    wd = wn * math.sqrt(1 - zeta**2)
    k = zeta / math.sqrt(1 - zeta**2)
    t = np.linspace(0, 20, 400001)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + k * np.sin(wd * t))
    m = step_metrics(t, 5.0 + y, 1.0, y0=5.0)
    assert m.overshoot_pct == pytest.approx(100 * math.exp(-math.pi * k), rel=1e-4)
    # 2 % settling lies under the envelope bound ln(50 / sqrt(1 - zeta²)) / (zeta wn)
    bound = math.log(50 / math.sqrt(1 - zeta**2)) / (zeta * wn)
    assert 0.7 * bound < m.settling_time_s <= bound
    assert m.final_value == pytest.approx(1.0, abs=1e-6)


def test_steady_state_error_and_never_settling():
    t = np.linspace(0, 5, 5001)
    m = step_metrics(t, 0.9 * (1 - np.exp(-5 * t)), 1.0)
    assert m.percent_error == pytest.approx(10.0, abs=0.01)
    assert math.isnan(m.settling_time_s)


def test_negative_steps_and_bad_input():
    t = np.linspace(0, 5, 5001)
    m = step_metrics(t, -(1 - np.exp(-3 * t)), -1.0)
    assert m.percent_error < 1e-3 and m.overshoot_pct == 0.0
    with pytest.raises(ValueError):
        step_metrics(t, t, 0.0)


def test_batch_metrics_equal_one_at_a_time():
    """Responses that settle, overshoot, never settle, never rise, and a negative step."""
    t = np.linspace(0.0, 8.0, 1601)
    wn = 3.0
    responses = [
        1.0 - np.exp(-2.0 * t),
        1.0 - np.exp(-0.3 * wn * t) * np.cos(wn * t),
        1.0 + 0.05 * np.sin(5.0 * t),
        0.05 * (1.0 - np.exp(-t)),
        np.zeros_like(t),
    ]
    for amplitude in (1.0, -0.5):
        Y = np.array([2.0 + amplitude * r for r in responses]).T
        got = step_metrics_batch(t, Y, amplitude, np.full(Y.shape[1], 2.0))
        for j in range(Y.shape[1]):
            want = step_metrics(t, Y[:, j], amplitude, y0=2.0).as_dict()
            for name, value in want.items():
                np.testing.assert_equal(got[name][j], value, err_msg=f"{name} of response {j}")
