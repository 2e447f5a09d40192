"""The lower bound on horizontal disturbance rejection (autopilot/authority.py)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from quad_sitl.autopilot.authority import (
    _dual_optimum,
    full_range_tilt_acceleration,
    interval_cost,
    long_run_bound,
    rms_lower_bound,
    tilt_acceleration_limit,
    tilt_acceleration_rms,
)
from quad_sitl.sitl.airframe import Airframe, G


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


def test_z_first_and_full_range_limits():
    af = Airframe()
    assert tilt_acceleration_rms(af, z_peak=0.0) == pytest.approx(tilt_acceleration_limit(af))
    # Thrust-to-weight 4: the collective stays below F_max/2, so the room is the collective's
    # own, hover·(1 + d), whose RMS over d uniform on ±p is hover·sqrt(1 + p²/3).
    strong = replace(af, omega_max=af.hover_omega * 2.0)
    p = 0.25
    want = tilt_acceleration_limit(strong) * math.sqrt(1 + p * p / 3)
    assert tilt_acceleration_rms(strong, z_peak=p) == pytest.approx(want, rel=1e-5)
    # On the default airframe hover sits near F_max/2, so any change of collective costs room.
    assert tilt_acceleration_rms(af) < 0.9 * tilt_acceleration_limit(af)
    f_max = af.k_f * af.omega_max**2
    assert full_range_tilt_acceleration(af) == pytest.approx(af.arm_length * f_max / af.Iyy)
    heavy = af.scaled(mass=1.3, Iyy=1.2)
    assert full_range_tilt_acceleration(heavy) > 1.4 * tilt_acceleration_limit(heavy)


def test_long_run_bound_is_what_its_relaxed_policy_flies():
    # At the dual's optimum the LQ policy's mean square x is the bound, and its RMS theta''
    # is alpha (the constraints bind): fly it on the model of eq. (4) and compare.
    alpha, peak, rate = 63.0, 0.25, 10.0
    bound, lq, gains = _dual_optimum(alpha, peak, rate, 2e-3)
    rng = np.random.default_rng(1)
    state = np.zeros((256, 6))  # x, x', theta, theta', q, theta''
    x2 = w2 = 0.0
    for i in range(120):
        state[:, 4] = rng.uniform(-peak, peak, len(state))
        for k in range(lq.n):
            state[:, 5] = -state[:, :5] @ gains[k]
            if i >= 20:
                x2 += float(np.einsum("ri,ij,rj->", state, lq.mx, state))
                w2 += float(np.mean(state[:, 5] ** 2))
            state[:, :5] = state @ lq.phi.T
    flown = math.sqrt(x2 / (len(state) * 100 / rate))
    assert flown == pytest.approx(bound, rel=0.03)
    assert math.sqrt(w2 / (100 * lq.n)) == pytest.approx(alpha, rel=0.03)


def test_long_run_bound_falls_with_authority_and_scales():
    bounds = [long_run_bound(a, 0.25, 10.0, 2e-3) for a in (10.0, 63.0, 106.4, 1000.0)]
    assert bounds == sorted(bounds, reverse=True) and bounds[-1] < 0.05 * bounds[0]
    # Eq. (4) is linear: twice the disturbance with twice the authority is twice the error.
    assert long_run_bound(2 * 63.0, 0.5, 10.0, 2e-3) == pytest.approx(2 * bounds[1], rel=1e-4)
    # The step does not matter at this resolution.
    assert long_run_bound(63.0, 0.25, 10.0, 1e-3) == pytest.approx(bounds[1], rel=1e-3)
    # Carrying the state over is what the one-interval bound leaves out: short of authority,
    # the long-run bound is far above it.
    assert bounds[1] > 1.5 * rms_lower_bound(63.0, 0.25, 10.0)


@pytest.mark.xdist_group("cores")  # the batch stepper on every core
def test_no_simulated_controller_beats_the_bounds():
    from quad_sitl.autopilot.batch import fly_steps
    from quad_sitl.autopilot.params import ParameterSet
    from quad_sitl.autopilot.simulation import plant_airframe
    from quad_sitl.tools.study import VARIED

    af = Airframe()
    configs = ({}, {"COMP_XY": 1}, {"COMP_XY": 1, "COMP_XY_F": 25.0},
               {"COMP_XY": 1, "COMP_XY_F": 20.0, "MIX_PRIORITY": 1})  # fmt: skip
    # Full range is the largest room any mixer can give, so these bounds hold for every one.
    for setup in ({}, VARIED):
        alpha = full_range_tilt_acceleration(plant_airframe(ParameterSet(setup), af))
        bound = max(rms_lower_bound(alpha, 0.25, 10.0), long_run_bound(alpha, 0.25, 10.0))
        cases = [{"DIST_KIND": 3, "DIST_SEED": s, **setup, **c} for c in configs for s in range(16)]
        for axis in ("x", "y"):
            steady = fly_steps(axis, 1.0, 10.0, cases)["steady_rms_error"]
            assert steady.min() > bound, (axis, steady.min(), bound)
