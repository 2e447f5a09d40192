"""``quad-sitl selftest``: the reliability figures, against real vehicle processes.

Each check starts ``quad-sitl run`` as a child process on free loopback ports and reports what
it measured; the tests call the same functions and assert on the figures
(``tests/test_fuzz.py``, ``tests/test_load.py``, ``tests/test_durability.py``,
``tests/test_signing.py``).

1. fuzz: random and mutated datagrams (random bytes, truncated frames, bit flips, unknown
   ids, hostile fields, wrong targets) at about 10 000 a second; the vehicle must live, keep
   its loop rate, then answer a parameter read and fly a step;
2. flood: 10 000 valid messages a second on one link while three other clients count their
   telemetry and time their command acks;
3. kill -9: PARAM_SET hammered while the vehicle is killed again and again; after each
   restart the file must parse and hold at least the last acknowledged value;
4. signing: forged, replayed and unsigned orders against a signing vehicle.
"""

from __future__ import annotations

import math
import random
import signal
import socket
import statistics
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.params import read_param_file
from quad_sitl.mavlink_io.links import free_udp_port
from quad_sitl.tools.child import cli_command

M = mavlink


def start_vehicle(state: Path, port: int, *extra: str) -> subprocess.Popen:
    cmd = cli_command("run", "--out", f"udp:127.0.0.1:{port}", "--state-dir", str(state),
                      "--quiet", *extra)  # fmt: skip
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def connect(port: int, sysid: int = 255):
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=sysid)
    if m.wait_heartbeat(timeout=10) is None:
        raise RuntimeError("no heartbeat from the vehicle")
    m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return m


def ack(m, cmd: int, *params: float, timeout: float = 3.0) -> int | None:
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(m.target_system, 1, cmd, 0, *p)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        a = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if a is not None and a.command == cmd:
            return a.result
    return None


def wait_position(m, predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        p = m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.3)
        if p is not None and predicate(p):
            return True
    return False


def flies_a_step(m) -> bool:
    """From wherever the vehicle is: stop, reboot, take off to 3 m, step 1 m north."""
    ack(m, 400, 0, 21196)
    ack(m, 246, 1)
    ok = ack(m, 176, 1, 4) == 0 and ack(m, 400, 1) == 0 and ack(m, 22, 0, 0, 0, 0, 0, 0, 3) == 0
    if not ok or not wait_position(m, lambda p: p.z < -2.9, 15):
        return False
    m.mav.set_position_target_local_ned_send(0, 1, 1, 1, 2552, 1.0, 0, -3.0, 0, 0, 0, 0, 0, 0,
                                             0, 0)  # fmt: skip
    return wait_position(m, lambda p: abs(p.x - 1.0) < 0.02 and abs(p.z + 3) < 0.05, 10)


def hostile_datagrams(rng: np.random.Generator, n: int) -> list[bytes]:
    """A quarter each: random bytes, truncated frames, frames with one flipped bit (bad CRC),
    and whole frames with hostile fields, unknown message ids or wrong targets."""
    c = M.MAVLink(None, srcSystem=255, srcComponent=190)
    pool = []
    for _ in range(400):
        f = [float(v) for v in rng.choice([0.0, 1.0, -1.0, 1e9, np.nan, np.inf, -np.inf], 11)]
        tgt = int(rng.choice([0, 1, 2, 9]))
        cmd = int(rng.choice([400, 22, 21, 176, 192, 511, 512, 246, 9999]))
        pool.append(c.command_long_encode(tgt, 1, cmd, 0, *f[:7]).pack(c))
        pool.append(
            c.set_position_target_local_ned_encode(
                0, tgt, 1, int(rng.integers(0, 12)), int(rng.integers(0, 4096)), *f
            ).pack(c)
        )
        value = float(rng.choice([np.nan, -5.0, 1e6]))
        pool.append(c.param_set_encode(1, 1, b"POS_X_KP", value, 9).pack(c))
        pool.append(c.param_request_list_encode(tgt, 1).pack(c))
        frame = bytearray(c.heartbeat_encode(6, 8, 0, 0, 0).pack(c))
        frame[7:10] = int(rng.integers(300, 2**24)).to_bytes(3, "little")  # unknown id
        pool.append(bytes(frame))
    out = []
    for i in range(n):
        family = i % 4
        if family == 0:
            out.append(rng.bytes(int(rng.integers(1, 300))))
            continue
        frame = bytearray(pool[int(rng.integers(0, len(pool)))])
        if family == 1:
            frame = frame[: int(rng.integers(1, len(frame)))]
        elif family == 2:
            frame[int(rng.integers(0, len(frame)))] ^= 1 << int(rng.integers(0, 8))
        out.append(bytes(frame))
    return out  # fmt: skip


def loop_timing(loop: dict[str, list[float]]) -> dict[str, float]:
    """The vehicle's per-second loop reports (NAMED_VALUE_FLOAT) over a run, summarised.

    ``held`` is the claim "the loop kept its rate": over the run the simulated clock advanced
    with the wall clock (mean speedup >= 0.97) and it ended on it (clock error above -100 ms).
    The loop paces ticks on deadlines and catches up after a late one (mavlink_io/server.py),
    so a stall of this shared VM dips one window's speedup and the next makes it up; a load
    that really slows the loop drags the clock behind for good. The worst window is reported
    beside it.
    """
    speedups = loop.get("SPEEDUP") or [0.0]
    clock = loop.get("CLOCK_ERR") or [-math.inf]
    mean = sum(speedups) / len(speedups)
    return {
        "speedup_mean": mean,
        "speedup_min": min(speedups),
        "tick_mean_max_ms": max(loop.get("LOOP_MEAN", [math.inf])),
        "clock_err_last_ms": clock[-1],
        "held": mean >= 0.97 and clock[-1] > -100.0,
    }


def _loop_values(m, into: dict[str, list[float]]) -> None:
    while (msg := m.recv_match(type="NAMED_VALUE_FLOAT", blocking=False)) is not None:
        into.setdefault(msg.name, []).append(msg.value)


def fuzz(state: Path, n: int = 100_000, seed: int = 2026) -> dict:
    port, target = free_udp_port(), free_udp_port()
    proc = start_vehicle(state, port, "--listen", f"udp:127.0.0.1:{target}")
    try:
        m = connect(port)
        datagrams = hostile_datagrams(np.random.default_rng(seed), n)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        loop: dict[str, list[float]] = {}
        t0 = time.monotonic()
        for i, d in enumerate(datagrams):
            sock.sendto(d, ("127.0.0.1", target))
            if i % 500 == 499:  # about 10 000 a second
                time.sleep(0.05)
                _loop_values(m, loop)
                m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        wall = time.monotonic() - t0
        sock.close()
        alive = proc.poll() is None
        while m.recv_match(blocking=False) is not None:
            pass
        m.mav.param_request_read_send(1, 1, b"POS_X_KP", -1)
        pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        return {
            "datagrams": n,
            "rate": n / wall,
            "crashes": 0 if alive else 1,
            **loop_timing(loop),
            "answers": pv is not None and pv.param_value == 13.0,
            "flies": alive and flies_a_step(m),
        }
    finally:
        stop(proc)


def flood(state: Path, seconds: float = 5.0, rate: float = 10_000.0) -> dict:
    ports = [free_udp_port() for _ in range(3)]
    flood_port = free_udp_port()
    proc = start_vehicle(
        state,
        ports[0],
        "--out",
        f"udp:127.0.0.1:{ports[1]}",
        "--out",
        f"udp:127.0.0.1:{ports[2]}",
        "--listen",
        f"udp:127.0.0.1:{flood_port}",
    )
    try:
        clients = [connect(p, 240 + i) for i, p in enumerate(ports)]
        enc = M.MAVLink(None, srcSystem=200, srcComponent=1)
        frame = enc.param_request_read_encode(1, 1, b"POS_X_KP", -1).pack(enc)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sent, halt = [0], threading.Event()

        def flooder():
            t0 = time.monotonic()
            while not halt.is_set():
                due = int((time.monotonic() - t0) * rate)
                while sent[0] < due:
                    sock.sendto(frame, ("127.0.0.1", flood_port))
                    sent[0] += 1
                time.sleep(0.002)

        counts, loop, acks, commands = [0, 0, 0], {}, [], [0]
        th = threading.Thread(target=flooder, daemon=True)
        t_start = next_cmd = sent_at = time.monotonic()
        th.start()
        try:
            while time.monotonic() - t_start < seconds:
                for i, c in enumerate(clients):
                    while (msg := c.recv_match(blocking=False)) is not None:
                        kind = msg.get_type()
                        if kind == "ATTITUDE":
                            counts[i] += 1
                        elif kind == "NAMED_VALUE_FLOAT" and i == 0:
                            loop.setdefault(msg.name, []).append(msg.value)
                        elif kind == "COMMAND_ACK" and i == 2:
                            acks.append(time.monotonic() - sent_at)
                if time.monotonic() >= next_cmd:
                    sent_at = time.monotonic()
                    clients[2].mav.command_long_send(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)
                    commands[0] += 1
                    next_cmd = sent_at + 0.1
                time.sleep(0.001)
        finally:
            halt.set()
            th.join()
            sock.close()
        wall = time.monotonic() - t_start
        deadline = time.monotonic() + 1.0  # the last command's ack may still be on its way
        while len(acks) < commands[0] and time.monotonic() < deadline:
            msg = clients[2].recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
            if msg is not None:
                acks.append(time.monotonic() - sent_at)
        return {
            "flood_sent": sent[0],
            "commands": commands[0],
            "flood_rate": sent[0] / wall,
            "attitude_hz": [n / wall for n in counts],
            **loop_timing(loop),
            "ack_median_ms": 1e3 * statistics.median(acks) if acks else float("inf"),
            "ack_max_ms": 1e3 * max(acks) if acks else float("inf"),
            "acks": len(acks),
            "alive": proc.poll() is None,
        }
    finally:
        stop(proc)


def kills(state: Path, rounds: int = 8, seed: int = 1) -> dict:
    rng = random.Random(seed)
    file = state / "quad-sitl-sys1.parm"
    value, intact, lost = 20.0, 0, []
    for _ in range(rounds):
        if value > 900.0:
            # POS_Z_KP's range ends at 1000: a round that walked into it would send only
            # refused values, none of which can be the one saved
            value = 20.0
        port = free_udp_port()
        proc = start_vehicle(state, port)
        m = connect(port)
        acked, sent = [], []
        # The kill's moment is drawn from the first acknowledgement on: counted from the
        # heartbeat, a loaded machine once answered nothing before the kill, and the round
        # tested nothing (CI, with the file not yet written).
        window = rng.uniform(0.3, 1.2)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            value += 0.25
            sent.append(value)
            m.mav.param_set_send(m.target_system, 1, b"POS_Z_KP", value, 9)
            echo = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.05)
            if echo is not None and echo.param_id == "POS_Z_KP":
                if not acked:
                    deadline = time.monotonic() + window
                acked.append(echo.param_value)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        m.close()
        # Raises if the file does not parse; absent, nothing was saved.
        saved = read_param_file(file)["POS_Z_KP"] if file.exists() else None
        port = free_udp_port()
        proc = start_vehicle(state, port)
        try:
            m = connect(port)
            m.mav.param_request_read_send(m.target_system, 1, b"POS_Z_KP", -1)
            echo = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        finally:
            stop(proc)
            m.close()
        ok = bool(acked) and saved is not None and saved >= max(acked) and saved in sent
        ok = ok and echo is not None and abs(echo.param_value - saved) < 1e-4
        intact += ok
        if not ok:
            lost.append((max(acked) if acked else None, saved))
        value = saved if saved is not None else value
    return {"kills": rounds, "intact": intact, "lost": lost}


def forgeries(state: Path, n: int = 20) -> dict:
    from quad_sitl.mavlink_io.signing import key_from_passphrase, sign_encoder

    keyfile = state / "selftest.key"
    keyfile.write_text("selftest-passphrase\n")
    key = key_from_passphrase("selftest-passphrase")
    port, listen = free_udp_port(), free_udp_port()
    proc = start_vehicle(
        state, port, "--signing-key", str(keyfile), "--listen", f"udp:127.0.0.1:{listen}"
    )
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        connect(port).close()  # the vehicle is up
        good = M.MAVLink(None, srcSystem=250, srcComponent=190)
        sign_encoder(good, key, 7)
        forger = M.MAVLink(None, srcSystem=250, srcComponent=191)
        sign_encoder(forger, key_from_passphrase("not-the-key"), 7)
        plain = M.MAVLink(None, srcSystem=250, srcComponent=192)
        parser = M.MAVLink(None)

        def acks_for(frames: list[bytes]) -> int:
            for f in frames:
                sock.sendto(f, ("127.0.0.1", listen))
                time.sleep(0.01)
            count, deadline = 0, time.monotonic() + 1.0
            sock.settimeout(0.1)
            while time.monotonic() < deadline:
                try:
                    data, _ = sock.recvfrom(4096)
                except TimeoutError:
                    continue
                count += sum(1 for x in parser.parse_buffer(data) or []
                             if x.get_type() == "COMMAND_ACK")  # fmt: skip
            return count

        cmd = (1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)  # harmless: REQUEST_MESSAGE HOME_POSITION

        def genuine() -> bytes:  # a fresh signature each time: a new timestamp
            return good.command_long_encode(*cmd).pack(good)

        first = genuine()
        out = {"genuine_accepted": acks_for([first]), "sent_each": n}
        batches = {
            "forged": [forger.command_long_encode(*cmd).pack(forger) for _ in range(n)],
            "replayed": [first] * n,
            "unsigned": [plain.command_long_encode(*cmd).pack(plain) for _ in range(n)],
        }
        for name, frames in batches.items():
            # A batch counts as rejected only if no order of it was answered and the vehicle,
            # alive, still answers a genuine order right after it: a vehicle that died on
            # the first hostile datagram must not score full marks.
            answered = acks_for(frames)
            alive = proc.poll() is None and acks_for([genuine()]) == 1
            out[f"{name}_rejected"] = n - answered if alive else 0
            out[f"alive_after_{name}"] = alive
        return out
    finally:
        sock.close()
        stop(proc)


def run_selftest() -> int:
    print(f"quad-sitl selftest, {time.strftime('%Y-%m-%d %H:%M')}")
    ok = True
    with tempfile.TemporaryDirectory(prefix="quad-sitl-selftest-") as tmp:
        root = Path(tmp)
        for name in ("fuzz", "flood", "kills", "forgeries"):
            (root / name).mkdir()
        f = fuzz(root / "fuzz")
        good = f["crashes"] == 0 and f["held"] and f["answers"] and f["flies"]
        ok &= good
        print(
            f"1. fuzz: {f['datagrams']} datagrams at {f['rate']:.0f}/s, crashes {f['crashes']}, "
            f"loop speedup {f['speedup_mean']:.3f} (worst second {f['speedup_min']:.3f}), clock "
            f"{f['clock_err_last_ms']:+.1f} ms; then answered {f['answers']}, flew a step "
            f"{f['flies']}  [{'ok' if good else 'FAIL'}]"
        )
        fl = flood(root / "flood")
        good = fl["alive"] and fl["held"] and min(fl["attitude_hz"]) > 9
        ok &= good
        print(
            f"2. flood: {fl['flood_rate']:.0f} msg/s; ATTITUDE per client "
            f"{', '.join(f'{h:.1f}' for h in fl['attitude_hz'])} Hz; loop speedup "
            f"{fl['speedup_mean']:.3f} (worst second {fl['speedup_min']:.3f}), clock "
            f"{fl['clock_err_last_ms']:+.1f} ms; "
            f"command ack median {fl['ack_median_ms']:.1f} ms, max {fl['ack_max_ms']:.1f} ms"
            f"  [{'ok' if good else 'FAIL'}]"
        )
        k = kills(root / "kills")
        good = k["intact"] == k["kills"]
        ok &= good
        print(
            f"3. kill -9 while setting parameters: {k['intact']}/{k['kills']} restarts with "
            f"every acknowledged value intact  [{'ok' if good else 'FAIL'}]"
        )
        s = forgeries(root / "forgeries")
        n = s["sent_each"]
        good = (s["genuine_accepted"] == 1 and s["forged_rejected"] == n
                and s["replayed_rejected"] == n and s["unsigned_rejected"] == n
                and s["alive_after_unsigned"])  # fmt: skip
        ok &= good
        print(
            f"4. signing: forged {s['forged_rejected']}/{n}, replayed "
            f"{s['replayed_rejected']}/{n}, unsigned {s['unsigned_rejected']}/{n} rejected; "
            f"the genuine order accepted, and again after each batch  [{'ok' if good else 'FAIL'}]"
        )
    print("selftest: " + ("all checks passed" if ok else "FAILED"))
    return 0 if ok else 1
