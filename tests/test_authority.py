"""The lower bound on horizontal disturbance rejection (autopilot/authority.py)."""

import math

import pytest

from autopilot.authority import interval_cost, rms_lower_bound, tilt_acceleration_limit
from sitl.airframe import Airframe, G


def test_without_authority_the_bound_is_the_free_drift():
    # x = g·d·t²/2 over T with E[d²] = 2 a²/3: RMS = g·a·T²·sqrt(2/60)
    a, T = 0.25, 0.1
    assert rms_lower_bound(0.0, a, 1 / T) == pytest.approx(G * a * T**2 * math.sqrt(2 / 60), 1e-6)
    assert interval_cost(0.3, 0.0, T) == pytest.approx((G * 0.3 / 2) ** 2 * T**5 / 5, 1e-6)


def test_more_authority_lowers_the_bound():
    costs = [interval_cost(0.3, alpha, 0.1) for alpha in (0.0, 30.0, 106.4, 1e4, 1e6)]
    assert costs == sorted(costs, reverse=True) and costs[-1] < 1e-6 * costs[0]


def test_default_airframe_limit():
    af = Airframe()  # hover 1.148 N a rotor, 2.308 N at omega_max: the hover side binds
    assert tilt_acceleration_limit(af) == pytest.approx(
        af.arm_length * af.hover_thrust / 2 / af.Iyy
    )
    heavy = af.scaled(mass=1.3, Iyy=1.2)  # now the headroom binds
    f_max = af.k_f * af.omega_max**2
    want = af.arm_length * 2 * (f_max - heavy.hover_thrust / 4) / heavy.Iyy
    assert tilt_acceleration_limit(heavy) == pytest.approx(want)


@pytest.mark.xdist_group("cores")  # the batch stepper on every core
def test_no_simulated_controller_beats_the_bound():
    from autopilot.batch import fly_steps

    bound = rms_lower_bound(tilt_acceleration_limit(Airframe()), 0.25, 10.0)
    configs = ({}, {"COMP_XY": 1}, {"COMP_XY": 1, "COMP_XY_F": 25.0},
               {"COMP_XY": 1, "COMP_XY_F": 20.0, "MIX_PRIORITY": 1})  # fmt: skip
    cases = [{"DIST_KIND": 3, "DIST_SEED": s, **c} for c in configs for s in range(16)]
    for axis in ("x", "y"):
        steady = fly_steps(axis, 1.0, 10.0, cases)["steady_rms_error"]
        assert steady.min() > bound, (axis, steady.min(), bound)
