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


@pytest.mark.slow
def test_a_vehicle_stopped_for_a_while_says_it_fell_behind_and_caught_up(vehicle):
    """As the fleet (issue 26, item 6): one vehicle, its process stopped for 2.5 s as a loaded
    machine might stop it, says so once on its ground stations and on stderr, and again when
    it keeps 1x again; its clock owes at most 1 s meanwhile."""
    import signal
    import time

    from tests.conftest import clock_watch, connect

    v = vehicle("--quiet")
    m = connect(v.port)
    texts, errs = [], []
    collect = clock_watch(m, texts, errs)
    collect(10, lambda: len(errs) >= 2)
    v.proc.send_signal(signal.SIGSTOP)
    time.sleep(2.5)
    v.proc.send_signal(signal.SIGCONT)
    n = len(errs)
    collect(10, lambda: any("again" in t for t in texts) and len(errs) > n + 1)
    said = [t for t in texts if t.startswith("Clock ")]
    assert len(said) == 2, (texts, v.output())
    assert said[0].startswith("Clock behind: x0.") and said[0].endswith(", 1.0 s late"), said
    assert said[1].startswith("Clock keeps x1 again, 1."), said
    assert min(errs) >= -1001.0 and abs(errs[-1]) < 50.0, errs  # ms: bounded, then caught up
    v.stop()
    assert "quad-sitl: Clock behind: x0." in v.output()
