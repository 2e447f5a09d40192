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


def test_a_start_that_fails_half_way_stops_its_process():
    """A vehicle process whose connection fails after it was started must not be left
    running (a leaked PX4 SITL at 5x took a core, and the starts after it timed out)."""
    import subprocess
    import sys

    from quad_sitl import testing

    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])

    def connect():
        raise SitlError("no PARAM_VALUE as asked within 5 s (simulated)")

    with pytest.raises(SitlError, match="PARAM_VALUE"):
        testing._connected(proc, connect)
    assert proc.poll() is not None


@pytest.mark.slow
def test_px4_sitl_is_stopped_when_its_setup_fails(tmp_path, px4_binary):
    from quad_sitl.testing import start_px4

    with pytest.raises(SitlError, match="no PARAM_VALUE"):  # PX4 does not answer for it
        start_px4(px4_binary, tmp_path, {"NO_SUCH_PARAM": 1.0}, 5)
    assert not _processes_in(tmp_path)


def _processes_in(folder: Path) -> list[str]:
    """The command lines of running processes that name ``folder`` (PX4's ``-w`` folder)."""
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                cmd = (p / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if str(folder) in cmd:
                out.append(cmd)
    return out
