"""``quad-sitl tune``: robust gains that meet the specification, ready to load."""

import math
import re

import pytest
from quad_sitl.autopilot.params import read_param_file
from quad_sitl.tools.tune import _cases, tune

from tests.conftest import run_cli


def test_cases_cross_seeds_with_variations():
    assert len(_cases("x", {}, seeds=3)) == 4  # no disturbance: one seed is enough
    cases = _cases("x", {"DIST_KIND": 3}, seeds=3)
    assert len(cases) == 12 and {c["DIST_SEED"] for c in cases} == {0, 1, 2}
    assert any(c.get("SIM_MASS_SCALE") == 1.3 for c in cases)


@pytest.mark.xdist_group("cores")  # the batch stepper on every core
def test_tune_meets_a_reachable_specification_in_every_case():
    r = tune("x", settling=1.4, overshoot=3.0, show_progress=False)
    assert r.met
    assert r.worst.settling_time_s <= 1.4 and r.worst.overshoot_pct <= 3.0
    assert r.worst.percent_error < 0.5


@pytest.mark.xdist_group("cores")
def test_tune_times_its_cases_at_the_physics_rate_they_fly():
    """At SIM_RATE_HZ 2000 the cases' samples are 0.5 ms apart: a time axis taken at 1 kHz
    doubled every settling time it scored, and the same specification was missed."""
    fast = {"SIM_RATE_HZ": 2000}
    r1 = tune("x", settling=1.4, overshoot=3.0, show_progress=False)
    r2 = tune("x", settling=1.4, overshoot=3.0, show_progress=False, base=fast)
    assert r2.met and r2.worst.settling_time_s <= 1.4
    assert r2.kp == pytest.approx(r1.kp, rel=0.05) and r2.kd == pytest.approx(r1.kd, rel=0.05)


def _gains(stdout: str) -> dict:
    return {line.split()[0]: float(line.split()[1]) for line in stdout.splitlines()
            if line.startswith("POS_")}  # fmt: skip


@pytest.mark.xdist_group("cores")  # the batch stepper on every core
def test_tune_prints_loadable_parameter_lines_and_its_verdict(tmp_path):
    r = run_cli("tune", "--axis", "x", "--settling", "1.4", "--overshoot", "3")
    assert r.returncode == 0, r.stderr
    f = tmp_path / "tuned.parm"
    f.write_text("\n".join(line for line in r.stdout.splitlines() if line.startswith("POS_X")))
    values = read_param_file(f)
    assert set(values) == {"POS_X_KP", "POS_X_KD"} and all(
        math.isfinite(v) for v in values.values()
    )
    assert "Table II" in r.stdout and "worst case achieved" in r.stdout
    assert re.search(r"^specification met in every case: yes$", r.stdout, re.M)
    # z cannot settle in 1.5 s with no overshoot over a vehicle 30 % heavy: the PD's offset
    unreachable = run_cli(
        "tune", "--axis", "z", "--settling", "1.5", "--overshoot", "3", "--evaluations", "30"
    )
    assert unreachable.returncode == 0, unreachable.stderr
    assert re.search(r"^specification met in every case: no$", unreachable.stdout, re.M)
    assert "edge of its range" in unreachable.stdout


@pytest.mark.xdist_group("cores")
def test_tune_flies_the_airframe_it_is_given(tmp_path):
    heavy = tmp_path / "heavy.toml"
    heavy.write_text('name = "heavy"\nmass = 0.9\n')
    args = ("tune", "--axis", "x", "--settling", "1.4", "--overshoot", "3", "--evaluations", "6")
    default, other = run_cli(*args), run_cli(*args, "--airframe", str(heavy))
    assert default.returncode == other.returncode == 0, other.stderr
    assert _gains(default.stdout) != _gains(other.stdout)


def test_tune_refuses_bad_input():
    with pytest.raises(ValueError):
        tune("roll", 1.0, 2.0, show_progress=False)
    with pytest.raises(ValueError):
        tune("x", -1.0, 2.0, show_progress=False)
