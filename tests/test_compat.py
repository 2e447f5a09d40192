"""The compatibility suite: each scenario of tests/compat/scenarios.py flown against quad-sitl
(always) and against ArduCopter's SITL (given ``--arducopter BINARY`` or QUAD_SITL_ARDUCOPTER),
held to the results recorded from ArduCopter in tests/compat/results.json.

quad-sitl must give ArduCopter's result for every key, except where tests/compat/differences.py
says why it differs (deliberately, or open and tracked); there it must give the value recorded
for it, so the difference stays the one documented in docs/compatibility.md. ArduCopter must
still give what was recorded.
"""

import json

import pytest

from tests.compat.differences import DIFFERENCES
from tests.compat.px4 import PX4_DIFFERENCES, PX4_SCENARIOS
from tests.compat.px4 import RESULTS as PX4_RESULTS
from tests.compat.px4 import compare as px4_compare
from tests.compat.px4 import fly as px4_fly
from tests.compat.scenarios import SCENARIOS
from tests.compat.table import RESULTS, fly, unexplained

RECORDED = json.loads(RESULTS.read_text())["scenarios"]


def test_every_scenario_is_recorded_and_every_difference_explained():
    assert sorted(RECORDED) == sorted(SCENARIOS)
    for name, r in RECORDED.items():
        assert "error" not in r["arducopter"], (name, r["arducopter"])
        keys = unexplained(name, r["arducopter"], r["quad-sitl"])
        assert not keys, f"{name}: {keys} differ from ArduCopter with no reason given"
    for name, keys in DIFFERENCES.items():
        r = RECORDED[name]
        for key in keys:  # a stale reason: the two now agree
            assert r["arducopter"].get(key) != r["quad-sitl"].get(key), (name, key)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_quad_sitl_as_arducopter(name, tmp_path):
    recorded = RECORDED[name]
    got = fly(name, "quad-sitl", tmp_path)
    assert "error" not in got, got["error"]
    deliberate = DIFFERENCES.get(name, {})
    for key, ac in recorded["arducopter"].items():
        want = recorded["quad-sitl"][key] if key in deliberate else ac
        assert got.get(key) == want, f"{key}: quad-sitl {got.get(key)!r}, " + (
            f"documented difference {want!r}" if key in deliberate else f"ArduCopter {ac!r}"
        )


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_arducopter_as_recorded(name, tmp_path, arducopter_binary):
    got = fly(name, "arducopter", tmp_path, arducopter_binary)
    assert got == RECORDED[name]["arducopter"]


# --- the PX4 column: tests/compat/px4.py against PX4 v1.16.0 SIH --------------------------

PX4_RECORDED = json.loads(PX4_RESULTS.read_text())["scenarios"]


def test_every_px4_scenario_is_recorded_and_every_difference_explained():
    assert sorted(PX4_RECORDED) == sorted(PX4_SCENARIOS)
    for name, r in PX4_RECORDED.items():
        assert "error" not in r["px4"], (name, r["px4"])
        _, _, open_ = px4_compare(name, r["px4"], r["quad-sitl"])
        unexplained_keys = [k for k in open_ if k not in PX4_DIFFERENCES.get(name, {})]
        assert not unexplained_keys, f"{name}: {unexplained_keys} differ from PX4, no reason given"
    for name, keys in PX4_DIFFERENCES.items():
        for key in keys:  # a stale reason: the two now agree
            r = PX4_RECORDED[name]
            assert r["px4"].get(key) != r["quad-sitl"].get(key), (name, key)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PX4_SCENARIOS))
def test_quad_sitl_as_px4(name, tmp_path):
    recorded = PX4_RECORDED[name]
    got = px4_fly(name, "quad-sitl", tmp_path)
    assert "error" not in got, got["error"]
    deliberate = PX4_DIFFERENCES.get(name, {})
    for key, want_px4 in recorded["px4"].items():
        want = recorded["quad-sitl"][key] if key in deliberate else want_px4
        assert got.get(key) == want, f"{key}: quad-sitl {got.get(key)!r}, " + (
            f"documented difference {want!r}" if key in deliberate else f"PX4 {want_px4!r}"
        )


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PX4_SCENARIOS))
def test_px4_as_recorded(name, tmp_path, px4_binary):
    got = px4_fly(name, "px4", tmp_path, px4_binary)
    assert got == PX4_RECORDED[name]["px4"]
