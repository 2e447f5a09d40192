"""The public testing API (quad_sitl.testing) and its pytest plugin, as a user's test uses them:
the README's example runs here as written, and the waits fail as they say."""

import inspect
import re
from pathlib import Path

import pytest
from quad_sitl.testing import SitlError, start_quad_sitl

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.slow
def test_rtl_comes_home(sitl_start):
    v = sitl_start("quad-sitl", params={"RTL_ALT": 1000})  # or "arducopter"
    v.wait_ready()
    v.set_mode("GUIDED")
    v.arm()
    v.takeoff(5.0)
    v.wait_altitude(4.5, 6.0, timeout=30)
    v.set_mode("RTL")
    v.wait_altitude(9.5, 10.5, timeout=30)
    v.wait_armed(False, timeout=90)


def test_the_readme_example_is_the_test_above():
    block = re.search(r"```python\n(def test_rtl_comes_home.*?)```", README.read_text(), re.S)
    assert block is not None
    source = inspect.getsource(test_rtl_comes_home).split("\n", 1)[1]  # without the mark
    assert block.group(1) == source


@pytest.mark.slow
def test_waits_time_out_in_simulated_seconds_and_say_what(tmp_path):
    with start_quad_sitl(tmp_path, speedup=20) as v:
        v.wait_ready()
        t0 = v.sim_time
        with pytest.raises(SitlError, match="HEARTBEAT"):
            v.wait_mode("RTL", timeout=3.0)  # nothing switches it
        assert 3.0 <= v.sim_time - t0 < 4.0
        with pytest.raises(SitlError, match="STATUSTEXT"):
            v.wait_text("no such text", timeout=1.0)
        v.set_param("RTL_ALT", 1234)
        assert v.get_param("RTL_ALT").param_value == 1234
        v.reboot()
        assert v.sim_time < 2.0 and v.get_param("RTL_ALT").param_value == 1234


@pytest.mark.slow
def test_the_ground_station_can_be_lost_and_found(tmp_path):
    params = {"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2}
    with start_quad_sitl(tmp_path, params, speedup=10) as v:
        v.wait_ready()
        v.heartbeats = False
        v.wait_text("^GCS Failsafe$", timeout=60)
        v.heartbeats = True
        v.wait_text("GCS Failsafe Cleared", timeout=20)


def test_arducopter_is_skipped_and_says_why_without_a_binary(pytester, monkeypatch):
    monkeypatch.delenv("QUAD_SITL_ARDUCOPTER", raising=False)
    pytester.makepyfile("def test_a(sitl_start):\n    sitl_start('arducopter')\n")
    result = pytester.runpytest("-rs")
    result.assert_outcomes(skipped=1)
    result.stdout.fnmatch_lines(["*ArduCopter SITL not given*"])
