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
