"""``quad-sitl demo``: the paper's steps over MAVLink match the offline steps."""

import os
import re

import pytest

from tests.conftest import ROOT, run_cli

pytestmark = pytest.mark.slow


def test_demo_flies_the_steps_and_matches_offline(tmp_path):
    png = tmp_path / "demo.png"
    r = run_cli(
        "demo",
        "--step-duration",
        "4",
        "--plot",
        str(png),
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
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
