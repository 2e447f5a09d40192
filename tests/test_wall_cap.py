"""The telemetry flood guard: capped per wall second, yet no sample lost to a stall at 1x."""

import os
import signal
import time

import numpy as np
import pytest
from quad_sitl.mavlink_io.wall_cap import BURST_S, HEADROOM, WALL_CAP_HZ, WallCap

from tests.conftest import command, connect
from tests.mavlink_harness import Harness, M

CAP_HZ = HEADROOM * WALL_CAP_HZ  # the cap of a 50 Hz stream, sends per wall second


class Wall:
    """A wall clock the test moves by hand."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _stamps(msgs, kind="LOCAL_POSITION_NED") -> np.ndarray:
    return np.array([m.time_boot_ms for m in msgs if m.get_type() == kind])


def test_bucket_fills_only_below_its_cap_and_holds_burst_s():
    cap = WallCap.start(0.0)
    assert cap.take(0.0, 0.02)  # a new stream's first sample goes out
    assert not cap.take(0.0, 0.01)  # and no second one at the same instant: no burst
    assert cap.take(1.0 / CAP_HZ, 0.02)  # one send's worth of wall time buys one send
    assert not cap.take(1.0 / CAP_HZ, 0.02)
    cap.take(100.0, 0.02)  # a long idle fills it no further than BURST_S
    assert sum(cap.take(100.0, 0.02) for _ in range(1000)) == int(CAP_HZ * BURST_S) - 1
    fast = WallCap.start(0.0)  # a 500 Hz stream is capped at its own rate, not 50 Hz
    fast.take(10.0, 0.002)
    assert sum(fast.take(10.0, 0.002) for _ in range(10_000)) == int(HEADROOM * 500 * BURST_S) - 1
    at_1x = WallCap.start(0.0)  # a 50 Hz stream at 1x fills its bucket in 5 s, net
    sent = sum(at_1x.take(k * 0.02, 0.02) for k in range(250))
    assert sent == 250 and at_1x.tokens == pytest.approx(CAP_HZ * BURST_S - 1, abs=1.0)


def test_a_stall_at_1x_loses_no_sample():
    """The loop catches up after a stall by running the missed ticks back to back: every
    sample due in them goes out, stamped on the simulated clock."""
    wall = Wall()
    h = Harness(wall_clock=wall)
    assert h.command(511, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000)[0].result == 0
    dt = h.fc.sim.plant.dt
    msgs = []
    for k in range(round(8.0 / dt)):  # the bucket fills over the first 5 s at 1x
        if not 6.0 <= k * dt < 6.8:  # 0.8 s stall: the wall clock stands still, then jumps
            wall.now = k * dt
        msgs += h.run(dt)
    t = _stamps(msgs)
    assert len(t) >= 399
    assert np.diff(t).max() <= 21, np.diff(t).max()


def test_faster_than_real_time_each_stream_is_capped_per_wall_second():
    wall = Wall()
    h = Harness(wall_clock=wall)
    assert h.command(511, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000)[0].result == 0
    h.received()
    dt = h.fc.sim.plant.dt
    speedup = 50.0
    t0 = h.fc.t
    counts = []
    for _ in range(4):  # four spans of 0.25 wall seconds, 12.5 simulated seconds each
        n = 0
        for _ in range(round(0.25 * speedup / dt)):
            wall.now = (h.fc.t - t0) / speedup
            n += len(_stamps(h.run(dt)))
        counts.append(n)
    for n in counts:  # from the first span on, with no burst; uncapped would be 625
        assert 0.25 * CAP_HZ - 2 <= n <= 0.25 * CAP_HZ + 1, counts


@pytest.mark.slow
@pytest.mark.xdist_group("cores")  # times the stream's gaps: alone, not beside a sweep
def test_a_paused_vehicle_process_resends_what_it_missed(vehicle):
    """End to end: ``quad-sitl run`` is stopped for 0.5 s (SIGSTOP, as a loaded machine may
    stall it), and a pymavlink ground station still gets every 50 Hz sample."""
    v = vehicle("--quiet")
    m = connect(v.port)
    assert command(m, 511, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000) == 0
    time.sleep(5.0)  # at 1x the bucket fills, net 12.5 sends a second
    while m.recv_match(blocking=False) is not None:
        pass
    stamps = []
    paused = False
    t_end = time.monotonic() + 2.5
    while time.monotonic() < t_end:
        if not paused and time.monotonic() > t_end - 1.5:
            os.kill(v.proc.pid, signal.SIGSTOP)
            time.sleep(0.5)
            os.kill(v.proc.pid, signal.SIGCONT)
            paused = True
        msg = m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2)
        if msg is not None:
            stamps.append(msg.time_boot_ms)
    gaps = np.diff(stamps)
    assert len(stamps) >= 110 and gaps.max() <= 25, (len(stamps), gaps.max())
