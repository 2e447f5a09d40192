"""Load: three clients each get their telemetry while a fourth floods 10 000 messages a
second, and the control loop keeps its rate. Prints the figures."""

import socket
import statistics
import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conftest import free_udp_port

pytestmark = pytest.mark.slow


def test_flood_neither_slows_the_loop_nor_starves_the_others(vehicle):
    ports = [free_udp_port() for _ in range(3)]  # two ground stations and one SDK
    flood_port = free_udp_port()
    v = vehicle(
        "--quiet",
        "--out",
        f"udp:127.0.0.1:{ports[1]}",
        "--out",
        f"udp:127.0.0.1:{ports[2]}",
        "--listen",
        f"udp:127.0.0.1:{flood_port}",
        port=ports[0],
    )
    clients = [
        mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=240 + i)
        for i, p in enumerate(ports)
    ]
    for c in clients:
        assert c.wait_heartbeat(timeout=10)
        c.mav.heartbeat_send(6, 8, 0, 0, 0)
    # the flood: valid PARAM_REQUEST_READs, each one answered, 10 000 a second for 5 s
    enc = mavlink.MAVLink(None, srcSystem=200, srcComponent=1)
    frame = enc.param_request_read_encode(1, 1, b"POS_X_KP", -1).pack(enc)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = [0]
    stop = threading.Event()

    def flood():
        t0 = time.monotonic()
        while not stop.is_set():
            target = int((time.monotonic() - t0) * 10_000)
            while sent[0] < target:
                sock.sendto(frame, ("127.0.0.1", flood_port))
                sent[0] += 1
            time.sleep(0.002)

    counts = [0, 0, 0]
    loop_mean, speedup, acks = [], [], []
    th = threading.Thread(target=flood, daemon=True)
    t_start = time.monotonic()
    th.start()
    try:
        next_cmd = sent_at = time.monotonic()
        while time.monotonic() - t_start < 5.0:
            for i, c in enumerate(clients):
                while (msg := c.recv_match(blocking=False)) is not None:
                    kind = msg.get_type()
                    if kind == "ATTITUDE":
                        counts[i] += 1
                    elif kind == "NAMED_VALUE_FLOAT" and i == 0:
                        {"LOOP_MEAN": loop_mean, "SPEEDUP": speedup}.get(msg.name, []).append(
                            msg.value
                        )
                    elif kind == "COMMAND_ACK" and i == 2:
                        acks.append(time.monotonic() - sent_at)
            if time.monotonic() >= next_cmd:  # the SDK asks for HOME_POSITION every 0.1 s
                sent_at = time.monotonic()
                clients[2].mav.command_long_send(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)
                next_cmd = sent_at + 0.1
            time.sleep(0.001)
    finally:
        stop.set()
        th.join()
        sock.close()
    wall = time.monotonic() - t_start
    rate = sent[0] / wall
    print(
        f"\nload: flood {rate:.0f} msg/s for {wall:.1f} s; ATTITUDE per client "
        f"{[round(n / wall, 1) for n in counts]} Hz (10 Hz asked); loop mean worst "
        f"{max(loop_mean):.3f} ms, speedup min {min(speedup):.3f}; command ack "
        f"median {statistics.median(acks) * 1e3:.1f} ms, max {max(acks) * 1e3:.1f} ms"
    )
    assert rate > 9000
    assert all(n / wall > 9.0 for n in counts), counts  # nobody starved
    assert min(speedup) > 0.95 and max(loop_mean) < 1.05  # the loop kept its rate
    assert len(acks) >= 40 and statistics.median(acks) < 0.02
    assert v.proc.poll() is None
