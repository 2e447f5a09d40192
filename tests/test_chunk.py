"""The compiled vehicle (``--backend compiled``, autopilot/chunk.py) against the readable
cascade on the compiled plant step (``--backend numba``), case by case: headless per
reference kind, then through the MAVLink vehicle, every mode flown from a ground station's
messages, where not only the trajectory but every message the vehicle sends must be the same.

The compiled kernel takes about a minute to build on a cold cache (CI's first run); the tests
of this file share one build through numba's on-disk cache.
"""

import contextlib
from dataclasses import astuple

import numpy as np
import pytest
from quad_sitl.autopilot.cascade import XY, Yaw, Z
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.autopilot.simulation import Simulation

from tests.mavlink_harness import Harness, M
from tests.test_mission import upload, wp

pytest.importorskip("numba")

HOVER = (0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
# Each reference kind of cascade.Reference, with the parameters that change the kernel's path
CASES = [
    ({}, dict(x=1.0, y=1.0, z=11.0, psi=0.5)),
    ({"COMP_XY": 1, "COMP_Z": 1, "COMP_ATT": 1, "DIST_KIND": 3}, dict(x=1.0, z=10.5)),
    ({}, dict(xy=XY.VELOCITY, vx=2.0, vy=-1.0, z_mode=Z.VELOCITY, vz=0.5)),
    ({"ATT_D_MODE": 1}, dict(xy=XY.ATTITUDE, phi=0.1, theta=-0.2, yaw=Yaw.RATE, psi_rate=0.5)),
    ({"SIM_BATT_THRUST": 1, "MIX_PRIORITY": 1}, dict(z_mode=Z.THRUST, thrust=14.0, xy=XY.ATTITUDE)),
    ({"DIST_KIND": 2, "DIST_MAG": 100.0, "POS_SHAPE": 0}, dict(x=0.3, z=10.2, psi=-0.4)),
    ({"POS_LEASH": 0.5, "ATT_TILT_SMOOTH": 0}, dict(x=30.0, vx=0.5, yaw=Yaw.RATE, psi_rate=-1.0)),
]


def _fly(backend: str, params: dict, reference: dict, seconds: float = 3.0) -> np.ndarray:
    sim = Simulation(ParameterSet(params), state=HOVER, backend=backend)
    for name, value in reference.items():
        setattr(sim.reference, name, value)
    out = []
    for _ in range(round(seconds * 1000) // 20):
        if backend == "compiled":
            sim.advance(20)
        else:
            for _ in range(20):
                sim.step()
        out.append(sim.state)
    if backend == "compiled":
        assert sim._chunk.ticks > 0.9 * round(seconds * 1000)  # flown in chunks, not in Python
    return np.array(out)


@pytest.mark.parametrize("params, reference", CASES)
def test_the_compiled_simulation_flies_each_reference_kind_as_the_readable_one(params, reference):
    want = _fly("numba", params, reference)
    got = _fly("compiled", params, reference)
    assert np.isfinite(want).all()
    np.testing.assert_array_equal(got, want)


# --- through the MAVLink vehicle -------------------------------------------------------------

GUIDED, LOITER, ALT_HOLD, STABILIZE, POSHOLD, BRAKE, AUTO, RTL, LAND = 4, 5, 2, 0, 16, 17, 3, 6, 9
IGNORED = ("SYSTEM_TIME", "TIMESYNC")  # wall clock fields
VELOCITY_YAW_RATE = 0b0000_0101_1100_0111  # SET_POSITION_TARGET: velocity and yaw rate used


def _controller_state(fc) -> tuple[float, ...]:
    """The plant's state and what the cascade holds: its targets, virtual inputs, estimates
    and shapers."""
    c = fc.sim.cascade
    shapers = [v for sh in c.shapers for v in (sh.r, sh.v, sh.a, sh._r_s, sh._v_s)]
    return (*fc.state, *astuple(c.target), *c.u, *c.q_hat, *shapers, *fc.sim.plant.omega)


def _session(backend: str):
    """A ground station's flight through every mode; returns (states every 0.1 s, every
    message the vehicle sent, as dictionaries)."""
    h = Harness(backend=backend)
    h.fc.params.set("ARMING_CHECK", 0)
    states, msgs = [], []

    def fly(seconds, sticks=None):
        for _ in range(round(seconds / 0.1)):
            if sticks is not None:  # the pilot's sticks, resent as a transmitter does
                h.send(h.mav.rc_channels_override_encode(1, 1, *sticks, *[0] * 10))
            msgs.extend(h.run(0.1))
            states.append(_controller_state(h.fc))

    def goto(n, e, d, yaw):  # SET_POSITION_TARGET_LOCAL_NED, position and yaw used
        h.send(h.mav.set_position_target_local_ned_encode(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, 2552, n, e, d, 0, 0, 0, 0, 0, 0, yaw, 0))  # fmt: skip

    def mode(number):
        assert h.command(176, 1, number)[0].result == M.MAV_RESULT_ACCEPTED

    mode(GUIDED)
    assert h.command(400, 1)[0].result == M.MAV_RESULT_ACCEPTED
    assert h.command(22, 0, 0, 0, 0, 0, 0, 5.0)[0].result == M.MAV_RESULT_ACCEPTED
    fly(5.0)
    goto(3.0, -2.0, -6.0, 0.5)
    fly(3.0)
    h.send(h.mav.set_position_target_local_ned_encode(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, VELOCITY_YAW_RATE, 0, 0, 0, 1.5, -1.0, -0.3, 0, 0, 0,
        0, 0.4))  # fmt: skip
    fly(2.0)
    q = (0.9988, 0.0, -0.0499, 0.0)  # 0.1 rad nose down
    h.send(h.mav.set_attitude_target_encode(0, 1, 1, 0b0000_0111, q, 0, 0, 0, 0.5))
    fly(1.0)
    for name, value in (("COMP_XY", 1), ("DIST_KIND", 3), ("SIM_BATT_THRUST", 1), ("COMP_ATT", 1)):
        h.send(h.mav.param_set_encode(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_INT32))
    goto(0.0, 0.0, -5.0, 0.0)
    fly(3.0)
    mode(LOITER)
    fly(2.0, sticks=(1500, 1300, 1500, 1600))  # pitch forward, yaw right
    mode(ALT_HOLD)
    fly(1.5, sticks=(1600, 1500, 1550, 1500))
    mode(POSHOLD)
    fly(1.5, sticks=(1400, 1500, 1500, 1500))
    mode(STABILIZE)
    fly(1.0, sticks=(1500, 1500, 1500, 1500))
    mode(BRAKE)
    fly(1.5)
    upload(h, [wp(4.0, 3.0, 6.0), wp(0.0, 6.0, 5.0, hold=1.0)])
    mode(AUTO)
    fly(6.0)
    mode(RTL)
    fly(4.0)
    mode(LAND)
    fly(8.0)
    return np.array(states), [m.to_dict() for m in msgs if m.get_type() not in IGNORED], h


def test_the_compiled_vehicle_flies_every_mode_as_the_readable_one_message_for_message():
    want_states, want_msgs, _ = _session("numba")
    got_states, got_msgs, h = _session("compiled")
    chunk = h.fc.sim._chunk
    assert chunk.ticks > 0.8 * h.fc.tick and chunk.ticks / chunk.chunks > 5  # in chunks
    assert want_states[:, 2].max() > 4.0  # it flew
    assert np.abs(want_states[:, 23:29]).max() > 0.0  # with the compensator on
    np.testing.assert_array_equal(got_states, want_states)
    assert len(got_msgs) == len(want_msgs)
    for got, want in zip(got_msgs, want_msgs, strict=True):
        assert got == want


# --- the fleet: every vehicle's chunks in one kernel call --------------------------------------

FLEET_PARAMS = [
    {},
    {"COMP_XY": 1, "COMP_Z": 1, "COMP_ATT": 1, "DIST_KIND": 3, "DIST_SEED": 7},
    {"POS_X_KP": 9.0, "DIST_KIND": 2, "DIST_MAG": 100.0, "ATT_D_MODE": 1},
    {"SIM_BATT_THRUST": 1, "MIX_PRIORITY": 1, "DIST_KIND": 3, "DIST_SEED": 3},
]


def _fleet_script(stations, run):
    """The same ground-station session on each vehicle of ``stations`` (Harnesses), a
    different target each; ``run(seconds)`` flies them all and returns what each sent.
    Returns (states every 0.1 s per
    vehicle, every message each vehicle sent)."""
    states = [[] for _ in stations]
    msgs = [[] for _ in stations]

    def fly(seconds):
        for _ in range(round(seconds / 0.1)):
            for i, sent in enumerate(run(0.1)):
                msgs[i].extend(sent)
                states[i].append(_controller_state(stations[i].fc))

    for h in stations:
        to = (h.vehicle.system_id, 1)
        assert h.command(176, 1, GUIDED, target=to)[0].result == M.MAV_RESULT_ACCEPTED
        assert h.command(400, 1, target=to)[0].result == M.MAV_RESULT_ACCEPTED
        assert h.command(22, 0, 0, 0, 0, 0, 0, 5.0, target=to)[0].result == 0
    fly(4.0)
    for i, h in enumerate(stations):
        h.send(h.mav.set_position_target_local_ned_encode(
            0, h.vehicle.system_id, 1, M.MAV_FRAME_LOCAL_NED, 2552, 1.0 + i, -i, -6.0, 0, 0, 0,
            0, 0, 0, 0.3 * i, 0))  # fmt: skip
    fly(3.0)
    for h in stations:
        h.send(
            h.mav.param_set_encode(
                h.vehicle.system_id, 1, b"POS_Z_KP", 9.0, M.MAV_PARAM_TYPE_REAL32
            )
        )
        assert h.command(176, 1, RTL, target=(h.vehicle.system_id, 1))[0].result == 0
    fly(3.0)
    ignored = [[m.to_dict() for m in ms if m.get_type() not in IGNORED] for ms in msgs]
    return [np.array(s) for s in states], ignored


def test_a_batched_fleet_flies_each_vehicle_as_it_flies_alone_message_for_message(tmp_path):
    """``run --count 4`` (compiled, every vehicle's chunks in one kernel call a round)
    against each vehicle flown alone on the readable cascade (``--backend numba``), from the
    same ground-station messages: the same states, bit for bit, and the same messages."""
    from tests.test_fleet import _fleet

    each = [f"{i}:{k}={v}" for i, p in enumerate(FLEET_PARAMS) for k, v in p.items()]
    args = [a for e in each for a in ("--each", e)]
    fleet, _ = _fleet(tmp_path, 4, "--spacing", "0", "--set", "ARMING_CHECK=0", *args)
    try:
        in_fleet = [Harness(vehicle=m.vehicle) for m in fleet.members]
        assert {h.fc.sim.backend for h in in_fleet} == {"compiled"}  # the default
        for m in fleet.members:
            m.vehicle.fc.sim.warm_up()

        def run_fleet(seconds):
            fleet.step(round(seconds / fleet.dt))
            return [h.received() for h in in_fleet]

        got_states, got_msgs = _fleet_script(in_fleet, run_fleet)
    finally:
        for link in fleet.links:
            link.close()
    alone = [
        Harness({"ARMING_CHECK": 0, **p}, system_id=i + 1, backend="numba")
        for i, p in enumerate(FLEET_PARAMS)
    ]
    phases = [h.vehicle.stream_phase for h in in_fleet]
    assert len(set(phases)) == 4  # a fleet spreads its vehicles' streams
    for h, phase in zip(alone, phases, strict=True):
        h.vehicle.set_stream_phase(phase)

    def run_alone(seconds):
        return [h.run(seconds) for h in alone]

    want_states, want_msgs = _fleet_script(alone, run_alone)
    batch = fleet.batch
    assert batch.calls > 0 and batch.rows / batch.calls > 3.5  # all four, nearly every call
    assert sum(h.fc.sim._chunk.ticks for h in in_fleet) > 0.8 * 4 * in_fleet[0].fc.tick
    for i in range(4):
        assert want_states[i][:, 2].max() > 4.0  # it flew
        np.testing.assert_array_equal(got_states[i], want_states[i])
        assert len(got_msgs[i]) == len(want_msgs[i])
        for got, want in zip(got_msgs[i], want_msgs[i], strict=True):
            assert got == want
    # the vehicles did differ: a fleet that flew one vehicle's row four times would not pass
    assert not np.array_equal(want_states[0], want_states[1])


# --- start-up: the clock waits for the compiled code -----------------------------------------


@contextlib.contextmanager
def _booting_vehicle(slow, duration: float):
    """A compiled vehicle run by a ``Server`` in a thread for ``duration`` s, its warm-up made
    ``slow(real_warm_up)``, sending to a pymavlink ground station: yields the flight
    controller, the station and the wall time the server started."""
    import threading
    import time

    from pymavlink import mavutil
    from quad_sitl.autopilot.flight import FlightController
    from quad_sitl.mavlink_io.links import Endpoint, UdpLink, free_udp_port
    from quad_sitl.mavlink_io.server import Server
    from quad_sitl.mavlink_io.vehicle import MavlinkVehicle

    fc = FlightController(ParameterSet({"ARMING_CHECK": 0}), backend="compiled")
    real_warm_up = fc.sim.warm_up
    fc.sim.warm_up = lambda: slow(real_warm_up)
    port = free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    link = UdpLink(Endpoint("out", "127.0.0.1", port), 1, 1)
    server = Server(MavlinkVehicle(fc, 1), [link], speedup=1.0)
    runner = threading.Thread(target=server.run, args=(duration,), daemon=True)
    t0 = time.monotonic()
    runner.start()
    try:
        yield fc, gcs, t0
    finally:
        server.running = False
        runner.join(10)
        link.close()
        gcs.close()


def test_the_vehicle_heartbeats_boot_while_it_compiles_and_starts_its_clock_when_ready():
    """A compile is made slow on purpose (a minute on a cold cache cannot be ordered up):
    meanwhile the vehicle says BOOT and why, and an ARM sent then is handled at tick 0."""
    import time

    def slow(real_warm_up):
        time.sleep(2.5)
        return real_warm_up()

    with _booting_vehicle(slow, 4.0) as (fc, gcs, t0):
        first = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert first is not None and first.system_status == M.MAV_STATE_BOOT
        assert time.monotonic() - t0 < 1.0
        assert fc.tick == 0
        gcs.mav.command_long_send(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)  # GUIDED
        gcs.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)  # ARM, while booting
        texts, statuses, acks = [], [], []
        while time.monotonic() - t0 < 4.5:
            msg = gcs.recv_match(blocking=True, timeout=0.5)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "STATUSTEXT":
                texts.append(msg.text)
            elif kind == "HEARTBEAT":
                statuses.append(msg.system_status)
            elif kind == "COMMAND_ACK" and msg.command == 400:
                acks.append((msg.result, fc.tick))
                assert fc.tick <= 50  # answered at the clock's start, not at a compile's end
            if acks and statuses and statuses[-1] != M.MAV_STATE_BOOT:
                break
        assert any("Compiling the flight code" in t for t in texts), texts
        assert any(t.startswith("Flight code ready in") for t in texts), texts
        assert M.MAV_STATE_BOOT in statuses[:2]
        assert acks and acks[0][0] == M.MAV_RESULT_ACCEPTED
        assert statuses[-1] != M.MAV_STATE_BOOT
        assert fc.sim.warm


def test_input_sent_early_in_a_long_boot_is_dropped_and_fresh_input_is_handled_at_tick_0(
    monkeypatch,
):
    """Issue 26, item 8: everything sent while the code compiled (20-60 s on a cold cache)
    ran at tick 0, so an ARM its client gave up on long ago armed the vehicle then. Now what
    is older than BOOT_INPUT_MAX_AGE_S when the clock starts is dropped, and said; what is
    younger is handled at tick 0. Here the age is 2.75 s, and the code is loaded and then
    held 4 s more: the ARM is sent at once (4 s or more before the clock starts), the mode
    change 2.5 s after the load (1.5 s before)."""
    import threading
    import time

    from quad_sitl.mavlink_io import server as server_module

    monkeypatch.setattr(server_module, "BOOT_INPUT_MAX_AGE_S", 2.75, raising=False)
    loaded = threading.Event()

    def slow(real_warm_up):
        seconds = real_warm_up()
        loaded.set()
        time.sleep(4.0)
        return seconds

    with _booting_vehicle(slow, 30.0) as (fc, gcs, _):
        first = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert first is not None and first.system_status == M.MAV_STATE_BOOT
        gcs.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)  # ARM: stale by tick 0
        assert loaded.wait(120)
        t1 = time.monotonic()
        while time.monotonic() - t1 < 2.5:
            gcs.recv_match(blocking=True, timeout=0.1)
        assert fc.tick == 0
        gcs.mav.command_long_send(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)  # GUIDED: fresh
        texts, acks = [], {}
        while time.monotonic() - t1 < 6.0 and 176 not in acks:
            msg = gcs.recv_match(blocking=True, timeout=0.5)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
            elif msg.get_type() == "COMMAND_ACK":
                acks[msg.command] = (msg.result, fc.tick)
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:  # an ARM ack, if one came, comes with it
            msg = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            if msg is not None:
                acks[msg.command] = (msg.result, fc.tick)
        assert acks.get(176, (None,))[0] == M.MAV_RESULT_ACCEPTED, acks
        assert acks[176][1] <= 50  # at the clock's start
        assert 400 not in acks and not fc.armed, acks
        assert "1 messages sent while booting dropped (stale)" in texts, texts


def test_the_random_disturbance_table_stays_small_however_long_the_flight():
    """Issue 25, item 12: the chunk's table covered t = 0 to now, redrawn from zero at each
    doubling (86 MB after half an hour at DIST_RATE_HZ 1000). It keeps only the blocks the
    chunk flies, and their rows are the readable path's own samples."""
    pytest.importorskip("numba")
    from quad_sitl.autopilot.chunk import Chunk

    sim = Simulation(ParameterSet({"DIST_KIND": 3, "DIST_RATE_HZ": 1000}),  # random
                     backend="compiled")  # fmt: skip
    d = sim.disturbance
    chunk = Chunk()
    for t in (0.0, 0.5, 600.0, 1800.0, 86_400.0):  # from boot to a day
        table = chunk._cover(sim, t, t + 0.02)
        assert table.shape[0] <= 2 * d.BLOCK
        k = int((t - d.config.t0) * d.config.rate_hz + 1e-9) - chunk._table_first
        np.testing.assert_array_equal(table[k], d.value(t + 1e-6))
