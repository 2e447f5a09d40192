"""Lockstep: the same inputs at the same simulated times give the same trajectory at 1x, 10x
and as fast as possible. Inputs are real MAVLink messages, packed and parsed, injected at
fixed ticks through the server's schedule; the server runs with a real UDP link."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.flight import FlightController
from quad_sitl.mavlink_io.links import Endpoint, UdpLink
from quad_sitl.mavlink_io.server import Server
from quad_sitl.mavlink_io.vehicle import MavlinkVehicle

from tests.conftest import free_udp_port

M = mavlink
DURATION = 4.0  # s simulated


def scripted_run(speedup: float, backend: str = "python") -> list[tuple[float, ...]]:
    fc = FlightController(backend=backend)
    vehicle = MavlinkVehicle(fc, 1)
    link = UdpLink(Endpoint("out", "127.0.0.1", free_udp_port()), 1, 1)
    server = Server(vehicle, [link], speedup)
    client = M.MAVLink(None, srcSystem=255, srcComponent=190)
    parser = M.MAVLink(None)

    def inject(msg):
        def action(v):
            for m in parser.parse_buffer(msg.pack(client)) or []:
                v.handle(link, ("127.0.0.1", 0), m)

        return action

    script = {
        0: [
            client.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0),
            client.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
            client.command_long_encode(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 3.0),
        ],
        1500: [client.param_set_encode(1, 1, b"POS_X_KP", 20.0, 9)],
        2000: [
            client.set_position_target_local_ned_encode(
                0, 1, 1, 1, 2552, 1.0, 0.5, -3.0, 0, 0, 0, 0, 0, 0, 0.5, 0
            )
        ],
        3000: [client.param_set_encode(1, 1, b"ATT_ROLL_KP", 9.0, 9)],
    }
    for tick, msgs in script.items():
        for msg in msgs:
            server.at_tick(tick, inject(msg))
    states = []
    for tick in range(0, round(DURATION * 1000), 10):
        server.at_tick(tick, lambda v: states.append(v.fc.state))
    server.run(DURATION)
    link.close()
    scripted_run.chunk_ticks = fc.sim._chunk.ticks if fc.sim._chunk is not None else 0
    return states


def test_same_trajectory_at_1x_10x_and_max():
    slow = scripted_run(1.0)
    fast = scripted_run(10.0)
    fastest = scripted_run(math.inf)
    assert len(slow) == len(fast) == len(fastest) == 400
    assert slow == fast == fastest  # bit for bit
    assert slow[-1][2] > 2.5 and slow[-1][0] > 0.3  # and it did fly the script


def test_the_compiled_vehicle_keeps_lockstep_and_flies_as_the_numba_one():
    """In chunks (autopilot/chunk.py), at 10x and as fast as possible, and per tick on the
    compiled plant: the same trajectory, bit for bit."""
    pytest.importorskip("numba")
    per_tick = scripted_run(math.inf, "numba")
    fast = scripted_run(10.0, "compiled")
    fastest = scripted_run(math.inf, "compiled")
    assert scripted_run.chunk_ticks > 0.5 * DURATION * 1000  # most of them in chunks
    assert len(fast) == len(fastest) == 400
    assert fast == fastest == per_tick
    assert fast[-1][2] > 2.5 and fast[-1][0] > 0.3
