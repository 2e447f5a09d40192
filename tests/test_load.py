"""Load: three clients each get their telemetry and their acks while a fourth floods the
vehicle. The rates it holds under the flood are benchmarks: ``quad-sitl selftest`` prints
them against their targets."""

import pytest
from quad_sitl.tools.selftest import flood

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("cores")]


def test_flood_neither_slows_the_loop_nor_starves_the_others(tmp_path):
    f = flood(tmp_path, seconds=5.0)
    print(f"\nload: {f}")
    assert f["alive"] and f["flood_sent"] > 10_000
    assert min(f["attitude_hz"]) > 0  # every client got its telemetry through the flood
    assert f["acks"] == f["commands"]  # and an answer to every command it sent
