"""Load: three clients each get their telemetry while a fourth floods 10 000 messages a
second, and the control loop keeps its rate."""

import pytest

from tools.selftest import flood

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("cores")]


def test_flood_neither_slows_the_loop_nor_starves_the_others(tmp_path):
    f = flood(tmp_path, seconds=5.0)
    print(f"\nload: {f}")
    assert f["alive"] and f["flood_rate"] > 9000
    assert min(f["attitude_hz"]) > 9.0  # nobody starved (10 Hz asked)
    assert f["held"], f  # the loop kept its rate (tools.selftest.loop_timing)
    assert f["acks"] >= 40 and f["ack_median_ms"] < 20
