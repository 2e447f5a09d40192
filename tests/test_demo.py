"""``quad-sitl demo``: the paper's steps over MAVLink match the offline steps."""

import re

import pytest

from tests.conftest import run_cli

pytestmark = pytest.mark.slow


def test_demo_flies_the_steps_and_matches_offline(tmp_path):
    """From a user's folder with its own ``tools`` package (issue 19): it used to shadow ours."""
    png = tmp_path / "demo.png"
    (tmp_path / "tools").mkdir()
    (tmp_path / "tools" / "__init__.py").write_text("raise ImportError('the user package')\n")
    r = run_cli("demo", "--step-duration", "4", "--plot", str(png), cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = {}
    for line in r.stdout.splitlines():
        m = re.match(
            r"^(x|y|z|yaw)\s+([\d.]+)\s+([\d.]+|never)\s+([\d.]+)\s+([\d.]+)\s+\|"
            r"\s+([\d.]+)\s+([\d.]+|never)\s+([\d.]+)\s+([\d.]+)",
            line,
        )
        if m:
            rows[m.group(1)] = m.groups()[1:]
    assert set(rows) == {"x", "y", "z", "yaw"}
    for axis, (err, settle, over, rise, off_err, off_settle, off_over, off_rise) in rows.items():
        assert float(err) < 2.0 and float(off_err) < 2.0, axis
        assert settle != "never" and abs(float(settle) - float(off_settle)) <= 0.1, axis
        assert abs(float(rise) - float(off_rise)) <= 0.06, axis  # within a few 50 Hz samples
        assert abs(float(over) - float(off_over)) <= 1.0, axis
    assert "landed and disarmed" in r.stdout
    assert png.read_bytes()[:4] == b"\x89PNG"
