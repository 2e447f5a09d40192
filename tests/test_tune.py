"""``quad-sitl tune``: robust gains that meet the specification, ready to load."""

import math
import re

import pytest

from autopilot.params import read_param_file
from tests.conftest import run_cli
from tools.tune import _cases, tune


def test_cases_cross_seeds_with_variations():
    assert len(_cases("x", {}, seeds=3)) == 4  # no disturbance: one seed is enough
    cases = _cases("x", {"DIST_KIND": 3}, seeds=3)
    assert len(cases) == 12 and {c["DIST_SEED"] for c in cases} == {0, 1, 2}
    assert any(c.get("SIM_MASS_SCALE") == 1.3 for c in cases)


@pytest.mark.xdist_group("cores")  # the batch stepper on every core
def test_tune_meets_a_reachable_specification_in_every_case():
    r = tune("x", settling=1.4, overshoot=3.0, show_progress=False)
    assert r.worst.settling_time_s <= 1.4 + 0.05 and r.worst.overshoot_pct <= 3.0 + 0.2
    if r.met:  # "met" may never be claimed for a worst case outside the specification
        assert r.worst.settling_time_s <= 1.4 and r.worst.overshoot_pct <= 3.0
    assert r.worst.percent_error < 0.5


@pytest.mark.xdist_group("cores")  # the batch stepper on every core
def test_tune_prints_loadable_parameter_lines(tmp_path):
    r = run_cli(
        "tune", "--axis", "z", "--settling", "1.5", "--overshoot", "3", "--evaluations", "30"
    )
    assert r.returncode == 0, r.stderr
    f = tmp_path / "tuned.parm"
    f.write_text("\n".join(line for line in r.stdout.splitlines() if line.startswith("POS_Z")))
    values = read_param_file(f)
    assert set(values) == {"POS_Z_KP", "POS_Z_KD"} and all(
        math.isfinite(v) for v in values.values()
    )
    assert "Table II" in r.stdout and "worst case achieved" in r.stdout
    assert re.search(r"^specification met in every case: (yes|no)$", r.stdout, re.M)


def test_tune_refuses_bad_input():
    with pytest.raises(ValueError):
        tune("roll", 1.0, 2.0, show_progress=False)
    with pytest.raises(ValueError):
        tune("x", -1.0, 2.0, show_progress=False)
