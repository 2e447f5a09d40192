"""Bad input: structure-aware fuzzing in process, and 100 000 datagrams over real UDP."""

import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.params import PARAMS, SPECS
from tests.conftest import command, connect, free_udp_port, wait_for
from tests.mavlink_harness import Harness

M = mavlink
weird = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.sampled_from([0.0, -1.0, 1.0, 1e30, -1e30, math.nan, math.inf, -math.inf, 21196.0]),
)
small_int = st.integers(min_value=0, max_value=255)


def _bad_param_value(name: str) -> st.SearchStrategy:
    s = SPECS.get(name)
    bad = [math.nan, math.inf, -math.inf]
    if s is not None:
        bad += [s.minimum - 1.0, s.maximum + 1.0, s.maximum * 10 + 1]
    return st.sampled_from(bad)


names = st.sampled_from([p.name for p in PARAMS] + ["NOPE", "", "A" * 16, "../../etc/x"])


@st.composite
def hostile_message(draw):
    c = M.MAVLink(None, srcSystem=draw(small_int), srcComponent=draw(small_int))
    ts, tc = (
        draw(st.sampled_from([(1, 1), (0, 0), (2, 1), (1, 7)])) if draw(st.booleans()) else (1, 1)
    )
    kind = draw(
        st.sampled_from(
            [
                "cmd",
                "cmd_int",
                "local",
                "global",
                "att",
                "param_set",
                "param_read",
                "stream",
                "mode",
                "ftp",
            ]
        )
    )
    f = [draw(weird) for _ in range(16)]
    cmd = draw(st.sampled_from([400, 22, 21, 20, 176, 192, 511, 512, 520, 410, 246, 12345]))
    if kind == "cmd":
        return c.command_long_encode(ts, tc, cmd, draw(small_int), *f[:7])
    if kind == "cmd_int":
        return c.command_int_encode(
            ts,
            tc,
            draw(small_int),
            cmd,
            0,
            0,
            *f[:4],
            draw(st.integers(-(2**31), 2**31 - 1)),
            draw(st.integers(-(2**31), 2**31 - 1)),
            f[4],
        )
    if kind == "local":
        return c.set_position_target_local_ned_encode(
            0, ts, tc, draw(small_int), draw(st.integers(0, 65535)), *f[:11]
        )
    if kind == "global":
        return c.set_position_target_global_int_encode(
            0,
            ts,
            tc,
            draw(small_int),
            draw(st.integers(0, 65535)),
            draw(st.integers(-(2**31), 2**31 - 1)),
            draw(st.integers(-(2**31), 2**31 - 1)),
            *f[:9],
        )
    if kind == "att":
        return c.set_attitude_target_encode(0, ts, tc, draw(small_int), f[:4], *f[4:8])
    if kind == "param_set":
        name = draw(names)
        return c.param_set_encode(
            ts, tc, name.encode(), draw(_bad_param_value(name)), draw(small_int)
        )
    if kind == "param_read":
        return c.param_request_read_encode(
            ts, tc, draw(names).encode(), draw(st.integers(-32768, 32767))
        )
    if kind == "stream":
        return c.request_data_stream_encode(
            ts, tc, draw(small_int), draw(st.integers(0, 65535)), draw(small_int)
        )
    if kind == "mode":
        return c.set_mode_encode(ts, draw(small_int), draw(st.integers(0, 2**32 - 1)))
    return c.file_transfer_protocol_encode(0, ts, tc, [draw(small_int) for _ in range(251)])


HARNESS = None


def _harness():
    global HARNESS
    if HARNESS is None:
        HARNESS = Harness()
        HARNESS.take_off(5.0)
    return HARNESS


@settings(max_examples=3000, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.lists(hostile_message(), min_size=1, max_size=5))
def test_hostile_messages_never_reach_the_controllers(msgs):
    h = _harness()
    for msg in msgs:
        h.send(msg)
    h.run(0.01)
    h.received()
    ref = h.fc.sim.reference
    for v in (ref.x, ref.y, ref.z, ref.psi, ref.phi, ref.theta):
        assert math.isfinite(v)
    for name, value in h.fc.params.items():
        s = SPECS[name]
        assert math.isfinite(value) and s.minimum <= value <= s.maximum, name
    assert all(math.isfinite(v) for v in h.fc.state)


def _datagrams(rng: np.random.Generator, n: int) -> list[bytes]:
    """Random bytes, truncated frames, frames with a flipped byte (bad CRC), frames with
    hostile fields, unknown message ids, wrong targets: a quarter of each family."""
    c = M.MAVLink(None, srcSystem=255, srcComponent=190)
    pool = []
    for _ in range(400):
        f = [float(v) for v in rng.choice([0.0, 1.0, -1.0, 1e9, np.nan, np.inf, -np.inf], 11)]
        tgt = int(rng.choice([0, 1, 2, 9]))
        pool.append(
            c.command_long_encode(
                tgt, 1, int(rng.choice([400, 22, 21, 176, 192, 511, 512, 246, 9999])), 0, *f[:7]
            ).pack(c)
        )
        pool.append(
            c.set_position_target_local_ned_encode(
                0, tgt, 1, int(rng.integers(0, 12)), int(rng.integers(0, 4096)), *f
            ).pack(c)
        )
        pool.append(
            c.param_set_encode(1, 1, b"POS_X_KP", float(rng.choice([np.nan, -5.0, 1e6])), 9).pack(c)
        )
        pool.append(c.param_request_list_encode(tgt, 1).pack(c))
        frame = bytearray(c.heartbeat_encode(6, 8, 0, 0, 0).pack(c))
        frame[7:10] = int(rng.integers(300, 2**24)).to_bytes(3, "little")  # unknown id
        pool.append(bytes(frame))
    out = []
    for i in range(n):
        family = i % 4
        if family == 0:
            out.append(rng.bytes(int(rng.integers(1, 300))))
        else:
            frame = bytearray(pool[int(rng.integers(0, len(pool)))])
            if family == 1:
                frame = frame[: int(rng.integers(1, len(frame)))]
            elif family == 2:
                j = int(rng.integers(0, len(frame)))
                frame[j] ^= 1 << int(rng.integers(0, 8))
            out.append(bytes(frame))
    return out


@pytest.mark.slow
def test_100k_datagrams_leave_the_vehicle_flying(vehicle):
    import socket

    listen = free_udp_port()
    v = vehicle("--quiet", "--listen", f"udp:127.0.0.1:{listen}")
    m = connect(v.port)
    m.mav.heartbeat_send(6, 8, 0, 0, 0)
    rng = np.random.default_rng(2026)
    datagrams = _datagrams(rng, 100_000)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 0
    loop_ms, speedups = [], []
    t0 = time.monotonic()
    for i, d in enumerate(datagrams):
        sock.sendto(d, ("127.0.0.1", listen))
        sent += 1
        if i % 500 == 499:  # about 10 000 datagrams a second, and watch the loop meanwhile
            time.sleep(0.05)
            while (msg := m.recv_match(type="NAMED_VALUE_FLOAT", blocking=False)) is not None:
                if msg.name == "LOOP_MEAN":
                    loop_ms.append(msg.value)
                elif msg.name == "SPEEDUP":
                    speedups.append(msg.value)
            m.mav.heartbeat_send(6, 8, 0, 0, 0)
    wall = time.monotonic() - t0
    sock.close()
    assert sent == 100_000 and v.proc.poll() is None, "the vehicle died"
    assert speedups and min(speedups) > 0.9, speedups  # the loop held its rate under fire
    assert loop_ms and max(loop_ms) < 1.1, loop_ms
    # afterwards: it answers, and it flies a step
    while m.recv_match(blocking=False) is not None:
        pass
    command(m, 400, 0, 21196)
    command(m, 246, 1)
    m.mav.param_request_read_send(1, 1, b"POS_X_KP", -1)
    assert wait_for(m, "PARAM_VALUE", lambda p: p.param_id == "POS_X_KP", 3).param_value == 13.0
    assert command(m, 176, 1, 4) == 0
    assert command(m, 400, 1) == 0
    assert command(m, 22, 0, 0, 0, 0, 0, 0, 3.0) == 0
    wait_for(m, "LOCAL_POSITION_NED", lambda p: p.z < -2.9, 15)
    m.mav.set_position_target_local_ned_send(0, 1, 1, 1, 2552, 1.0, 0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0)
    wait_for(m, "LOCAL_POSITION_NED", lambda p: abs(p.x - 1.0) < 0.02, 10)
    print(
        f"fuzz: {sent} datagrams in {wall:.1f} s, loop mean {max(loop_ms):.3f} ms worst, "
        f"speedup held >= {min(speedups):.2f}"
    )
