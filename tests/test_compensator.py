"""The disturbance observer: what it estimates, that it has no algebraic loop, and what it
buys on the vehicle."""

import math

import numpy as np
import pytest
from quad_sitl.autopilot.compensator import DisturbanceObserver, zoh_double_pole
from quad_sitl.autopilot.experiment import hover_state
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.autopilot.simulation import Simulation
from quad_sitl.tools.study import SEED_CONDITIONS, seed_rows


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


def _rows(*names, axes=("x", "y", "z")):
    """tools.study.seed_rows for the named conditions: the same table reproduce prints."""
    chosen = [c for c in SEED_CONDITIONS if c[0] in names]
    assert len(chosen) == len(names)
    return seed_rows(conditions=chosen, axes=axes)


PAPER = ("paper", "paper, mass +30 %, inertia +20 %", "paper, mass +30 %, inertia -20 %")


@pytest.mark.xdist_group("cores")  # the batch stepper on every core
def test_altitude_target_under_the_paper_disturbance_and_variations():
    """Issue 6's target on z, in every one of 16 disturbance seeds on the nominal plant and
    on mass +30 % with inertia +-20 %: at least 5x smaller RMS error over the second half, and
    no seed settling later than the PD."""
    rows = _rows(*PAPER, axes=("z",))
    assert len(rows) == 3
    for r in rows:
        assert r["ratio_min"] >= 5.0, r
        assert r["settles_later"] == 0, r


@pytest.mark.xdist_group("cores")
def test_at_50_mg_the_median_seed_gains_5x_on_every_axis():
    """At a fifth of the paper's disturbance, on mass +30 % and inertia +20 %, with the
    bandwidths at 80 rad/s, the median seed is 5x better on x, y and z. It is not the target:
    the least seed gains about 3x on x and y, and about half the seeds settle up to 0.1 s
    later (the compensated loop reaches the +-2 % band later by a few samples)."""
    rows = _rows("50 mg, mass +30 %, inertia +20 %, f 80")
    assert {r["axis"] for r in rows} == {"x", "y", "z"}
    for r in rows:
        assert r["ratio_median"] >= 5.0, r
        assert r["ratio_min"] >= 2.5, r


@pytest.mark.xdist_group("cores")
def test_horizontal_compensation_helps_with_the_attitude_first_mixer():
    """Under the paper's disturbance, with MIX_PRIORITY 1 and COMP_XY_F 15, the compensator
    never does worse than the PD in 16 seeds on x or y, nominal or heavy, and the median seed
    is 1.4x better. Far from issue 6's 5x: see autopilot/compensator.py and authority.py.
    Thrust first (the default), it makes a heavy vehicle worse in most seeds (the reproduce
    table shows it)."""
    rows = _rows(
        "paper, attitude first, f 15",
        "paper, mass +30 %, inertia +20 %, attitude first, f 15",
        axes=("x", "y"),
    )
    assert len(rows) == 4
    for r in rows:
        assert r["ratio_min"] >= 1.0, r
        assert r["ratio_median"] >= 1.4, r
