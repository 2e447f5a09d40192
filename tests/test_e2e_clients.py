"""MAVProxy and MAVSDK, installed from PyPI, flying the vehicle as separate processes."""

import json
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from quad_sitl.autopilot.params import PARAMS, read_param_file
from quad_sitl.mavlink_io.frames import Home

from tests.conftest import run_cli

pytestmark = pytest.mark.slow
CLIENTS = Path(__file__).parent / "clients"


class MavproxyConsole:
    """MAVProxy driven through its command line on stdin, its output collected."""

    def __init__(self, port: int, cwd: Path) -> None:
        exe = Path(sys.executable).with_name("mavproxy.py")
        self.proc = subprocess.Popen(
            [sys.executable, str(exe), f"--master=udpin:127.0.0.1:{port}", "--nowait"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            cwd=cwd,
        )
        self.lines: list[tuple[float, str]] = []
        self.t0 = time.monotonic()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append((time.monotonic() - self.t0, line.rstrip()))

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def wait(self, pattern: str, timeout: float) -> tuple[float, str]:
        deadline = time.monotonic() + timeout
        rx = re.compile(pattern)
        seen = 0
        while time.monotonic() < deadline:
            for t, line in self.lines[seen:]:
                if rx.search(line):
                    return t, line
            seen = len(self.lines)
            time.sleep(0.05)
        raise AssertionError(
            f"MAVProxy never printed {pattern!r}; got:\n"
            + "\n".join(line for _, line in self.lines[-30:])
        )

    def poll_position(self, axis: str, done, timeout: float = 20.0) -> float:
        """Ask for LOCAL_POSITION_NED once a second until ``done(value of axis)``; returns the
        last value MAVProxy printed (0 if none)."""
        rx = re.compile(rf"LOCAL_POSITION_NED.*\b{axis} : ([-\d.e]+)")
        deadline = time.monotonic() + timeout
        value = 0.0
        while time.monotonic() < deadline and not done(value):
            self.send("status LOCAL_POSITION_NED")
            time.sleep(1.0)
            values = [float(m.group(1)) for _, line in self.lines if (m := rx.search(line))]
            value = values[-1] if values else 0.0
        return value

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def test_mavproxy_downloads_sets_and_flies(vehicle, tmp_path):
    v = vehicle("--quiet")
    mp = MavproxyConsole(v.port, tmp_path)
    try:
        t_detect, _ = mp.wait(r"Detected vehicle 1:1", 15)
        t_params, line = mp.wait(r"Received \d+ parameters", 20)
        assert int(re.search(r"Received (\d+)", line).group(1)) == len(PARAMS)
        # FTP is NAKed at once, so the download does not wait for MAVProxy's FTP timeout.
        assert t_params - t_detect < 8.0
        mp.send("param set POS_Y_KP 9.25")
        for _ in range(20):  # the echo may still be on its way: ask until MAVProxy has it
            time.sleep(0.25)
            mp.send("param show POS_Y_KP")
            if any(re.search(r"POS_Y_KP\s+9\.25", line) for _, line in mp.lines):
                break
        mp.wait(r"POS_Y_KP\s+9\.25", 2)
        assert read_param_file(tmp_path / "quad-sitl-sys1.parm")["POS_Y_KP"] == 9.25
        mp.send("wp list")  # the mission is home, as ArduPilot's empty one
        mp.wait(r"Requesting 1 waypoints", 5)
        mp.wait(r"^16 0 -35\.36326\d* 149\.16523\d* 584\.0", 5)
        mp.send("mode guided")
        mp.wait(r"DO_SET_MODE: ACCEPTED|Mode GUIDED", 10)
        mp.send("arm throttle")
        mp.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", 10)
        time.sleep(1.5)  # MAVProxy refuses takeoff until a heartbeat shows the vehicle armed
        mp.send("takeoff 3")
        mp.wait(r"NAV_TAKEOFF: ACCEPTED", 10)
        z = mp.poll_position("z", lambda z: z < -2.9)
        assert z < -2.9, "MAVProxy did not see the vehicle climb to 3 m"
        # MAVProxy's guided sends DO_REPOSITION (COMMAND_INT): 2 m north, 3 m above home
        lat, lon, _ = Home().geodetic(2.0, 0.0, 0.0)
        mp.send(f"guided {lat:.8f} {lon:.8f} 3")
        mp.wait(r"DO_REPOSITION: ACCEPTED", 10)
        x = mp.poll_position("x", lambda x: abs(x - 2.0) <= 0.05)
        assert abs(x - 2.0) <= 0.05, f"MAVProxy saw x = {x} after guided"
        assert not any("fence breach" in line for _, line in mp.lines)
    finally:
        mp.close()


def test_mavsdk_health_param_arm_takeoff_move_land(vehicle):
    v = vehicle("--quiet", "--set", "LAND_SPEED=150")
    r = subprocess.run(
        [sys.executable, str(CLIENTS / "mavsdk_flight.py"), str(v.port)],
        capture_output=True,
        text=True,
        timeout=150,
    )
    steps = {}
    for line in r.stdout.splitlines():
        if line.startswith("{"):
            d = json.loads(line)
            steps[d["step"]] = d
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert steps["connected"]["ok"]
    assert steps["healthy"]["gyro"] and steps["healthy"]["accel"] and steps["healthy"]["mag"]
    assert steps["param"]["before"] == 13.0 and steps["param"]["after"] == 14.25
    assert steps["took_off"]["rel_alt"] > 3.8 and steps["took_off"]["in_air"]
    moved = steps["moved"]
    assert moved["north"] > 2.9 and abs(moved["east"]) < 0.05 and abs(moved["heading"] - 90) < 3
    assert "landed" in steps
    assert read_param_file(v.state_dir / "quad-sitl-sys1.parm")["POS_X_KP"] == 14.25


def _mavsdk(script: str, *args, timeout: float = 200) -> dict:
    r = subprocess.run(
        [sys.executable, str(CLIENTS / script), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    steps = {d["step"]: d for d in map(json.loads, filter(lambda s: s.startswith("{"),
                                                           r.stdout.splitlines()))}  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    return steps


def _deg_per_m() -> tuple[float, float]:
    home = Home()
    lat, lon, _ = home.geodetic(1.0, 1.0, 0.0)
    return lat - home.lat, lon - home.lon


def test_mavsdk_uploads_a_mission_and_a_fence_and_flies_the_mission(vehicle, tmp_path):
    from quad_sitl.tools.tlog_plot import read_mission

    v = vehicle("--quiet", "--speedup", "3", "--log", str(tmp_path / "logs"))
    steps = _mavsdk("mavsdk_mission.py", v.port, *_deg_per_m())
    got = steps["downloaded"]["items"]
    assert [i[2] for i in got] == [16, 22, 16, 16, 20]  # home at 0, then what was sent
    assert got[0][1] == 0 and got[0][3] == round(Home().lat * 1e7)
    assert steps["uploaded"]["seconds"] < 2.0
    assert steps["fence"]["commands"] == [5001] * 4 + [5004]  # polygon vertices, a circle
    assert "MISSION" in steps["started"]["mode"]
    progress = steps["finished"]["progress"]  # MAVSDK counts items from 1, home included
    assert progress == [[1, 5], [2, 5], [3, 5], [4, 5], [5, 5]]
    assert abs(steps["landed"]["north"]) < 0.5 and abs(steps["landed"]["east"]) < 0.5
    stored = (v.state_dir / "quad-sitl-sys1.mission").read_text().splitlines()
    assert stored[0] == "QGC WPL 110" and len(stored) == 6  # header, home, 4 items
    assert len((v.state_dir / "quad-sitl-sys1.fence").read_text().splitlines()) == 7
    v.stop()
    (log,) = (tmp_path / "logs").glob("*.tlog")
    logged = read_mission(log)  # the plot's reading of the log: what went up the link
    assert [i[1] for i in logged["mission"]] == [16, 22, 16, 16, 20]
    assert [i[1] for i in logged["fence"]] == [5001] * 4 + [5004]
    assert max(n for _, n, _ in logged["track"]) > 14.0  # it flew to 15 m north
    r = run_cli("plot", str(log), "--out", str(tmp_path / "flight.png"), timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "flight_mission.png").read_bytes()[:4] == b"\x89PNG"


def test_signed_mavproxy_and_pymavlink_fly_unsigned_orders_are_refused(vehicle, tmp_path):
    from quad_sitl.mavlink_io.signing import key_from_passphrase

    from tests.conftest import command, connect, free_udp_port, wait_for

    keyfile = tmp_path / "signing.key"
    keyfile.write_text("quadsitl-test-passphrase\n")
    mp_port = free_udp_port()
    v = vehicle("--quiet", "--signing-key", str(keyfile), "--out", f"udp:127.0.0.1:{mp_port}")
    # pymavlink with the key: its orders are obeyed
    m = connect(v.port)
    m.setup_signing(key_from_passphrase("quadsitl-test-passphrase"), sign_outgoing=True)
    assert command(m, 176, 1, 4) == 0
    # MAVProxy's signing module with the same passphrase sets a parameter
    mp = MavproxyConsole(mp_port, tmp_path)
    try:
        mp.wait(r"Received \d+ parameters", 20)  # unsigned reads are allowed
        mp.send("signing key quadsitl-test-passphrase")
        time.sleep(0.5)
        for _ in range(20):
            mp.send("param set POS_Y_KD 3.5")
            time.sleep(0.3)
            if read_param_file(v.state_dir / "quad-sitl-sys1.parm").get("POS_Y_KD") == 3.5:
                break
        assert read_param_file(v.state_dir / "quad-sitl-sys1.parm")["POS_Y_KD"] == 3.5
    finally:
        mp.close()
    # a client without the key is refused, and told so
    from pymavlink import mavutil

    plain_port = free_udp_port()
    v2 = vehicle("--quiet", "--signing-key", str(keyfile), port=plain_port, state_dir=tmp_path)
    plain = mavutil.mavlink_connection(f"udpin:127.0.0.1:{plain_port}", source_system=250)
    plain.wait_heartbeat(timeout=10)
    plain.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    st = wait_for(plain, "STATUSTEXT", lambda s: "signing is on" in s.text, 5)
    assert "unsigned" in st.text
    assert plain.recv_match(type="COMMAND_ACK", blocking=True, timeout=1) is None
    assert v2.proc.poll() is None
