"""``quad-sitl run --count N``: many vehicles in one process (mavlink_io/fleet.py)."""

from __future__ import annotations

import math
import random
import socket
import subprocess
import sys
import time

import pytest
from quad_sitl.mavlink_io.links import free_udp_block, free_udp_port
from quad_sitl.sitl.errors import InputError
from quad_sitl.tools.child import cli_command
from quad_sitl.tools.cli import build_parser
from quad_sitl.tools.run import build_fleet

from tests.conftest import ROOT


def _fleet(tmp_path, n: int, *extra: str):
    args = build_parser().parse_args(
        [
            "run",
            "--count",
            str(n),
            "--gcs-port",
            str(free_udp_port()),
            "--sdk-port",
            str(free_udp_block(n)),
            "--state-dir",
            str(tmp_path),
            *extra,
        ]
    )
    return build_fleet(args)


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--count", "0"], "--count must be in 1..200"),
        (["--count", "2", "--out", "udp:127.0.0.1:14999"], "--out is for one vehicle"),
        (["--count", "2", "--sysid", "7"], "--sysid is for one vehicle"),
        (["--count", "2", "--each", "2:POS_X_KP=1"], "index 2 is not in 0..1"),
        (["--count", "2", "--each", "POS_X_KP=1"], "expected I:NAME=VALUE"),
        (["--count", "2", "--each", "1:NO_SUCH=1"], "NO_SUCH"),
        (["--count", "2", "--spacing", "-1"], "--spacing"),
    ],
)
def test_a_fleet_refuses_what_it_cannot_do(tmp_path, extra, words):
    args = build_parser().parse_args(["run", "--state-dir", str(tmp_path), *extra])
    with pytest.raises(InputError, match=words):
        build_fleet(args)


def test_each_vehicle_has_its_id_ports_home_parameters_and_files(tmp_path):
    fleet, shown = _fleet(
        tmp_path,
        4,
        "--spacing",
        "10",
        "--grid",
        "--each",
        "2:SIM_MASS_SCALE=1.2",
        "--set",
        "POS_X_KP=12",
    )
    try:
        vs = fleet.vehicles
        assert [v.system_id for v in vs] == [1, 2, 3, 4]
        sdk = [outs[1].port for _, outs, _ in shown]
        assert sdk == list(range(sdk[0], sdk[0] + 4))
        assert len({outs[0].port for _, outs, _ in shown}) == 1  # one ground-station port
        # 2 x 2 grid, 10 m apart: columns east, rows south
        ned = [vs[0].home.ned(v.home.lat, v.home.lon, v.home.alt) for v in vs]
        for (n, e, _), want in zip(ned, [(0, 0), (0, 10), (-10, 0), (-10, 10)], strict=True):
            assert (n, e) == pytest.approx(want, abs=1e-6)
        assert [v.fc.params["SIM_MASS_SCALE"] for v in vs] == pytest.approx([1.0, 1.0, 1.2, 1.0])
        assert all(v.fc.params["POS_X_KP"] == 12 for v in vs)
        files = sorted(p.name for p in tmp_path.glob("*.parm"))
        assert files == [f"quad-sitl-sys{i}.parm" for i in (1, 2, 3, 4)]
        assert "SIM_MASS_SCALE" in (tmp_path / "quad-sitl-sys3.parm").read_text()
        assert "SIM_MASS_SCALE" not in (tmp_path / "quad-sitl-sys1.parm").read_text()
    finally:
        for link in fleet.links:
            link.close()


def test_a_vehicle_whose_tick_raises_is_stopped_and_disarmed_and_the_others_go_on(tmp_path, capfd):
    fleet, _ = _fleet(tmp_path, 3)
    try:
        broken = fleet.members[1]
        for m in fleet.members:
            assert m.vehicle.fc.arm(force=True)[0]  # armed on the ground, idling
        calls = []

        def boom():
            calls.append(1)
            raise ZeroDivisionError("a bug in one vehicle")

        broken.vehicle.tick = boom
        for _ in range(500):
            fleet.step()
        assert broken.failed == "ZeroDivisionError: a bug in one vehicle"
        assert len(calls) == 1  # stopped at once, never ticked again
        assert not broken.vehicle.fc.armed
        assert fleet.members[0].vehicle.fc.armed and fleet.members[2].vehicle.fc.armed
        ticks = [m.vehicle.fc.tick for m in fleet.members]
        assert ticks[0] == ticks[2] >= 500
        assert "vehicle sysid 2 stopped: ZeroDivisionError" in capfd.readouterr().err
    finally:
        for link in fleet.links:
            link.close()


def test_vehicles_at_another_rate_keep_the_worlds_time(tmp_path):
    fleet, _ = _fleet(tmp_path, 2, "--each", "1:SIM_RATE_HZ=500")
    try:
        for _ in range(1000):
            fleet.step()
        a, b = (m.vehicle.fc for m in fleet.members)
        assert (a.dt, b.dt) == (0.001, 0.002)
        assert a.t == pytest.approx(1.0) and b.t == pytest.approx(1.0)
        assert (a.tick, b.tick) == (1000, 500)
    finally:
        for link in fleet.links:
            link.close()


class FleetProcess:
    def __init__(self, tmp_path, n: int, *extra: str) -> None:
        self.sdk = free_udp_block(n)
        self.log = (tmp_path / "fleet.log").open("w")
        self.proc = subprocess.Popen(
            cli_command(
                "run",
                "--count",
                str(n),
                "--gcs-port",
                str(free_udp_port()),
                "--sdk-port",
                str(self.sdk),
                "--state-dir",
                str(tmp_path),
                "--quiet",
                *extra,
            ),
            cwd=ROOT,
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.log.close()


@pytest.fixture
def fleet_process(tmp_path):
    started = []

    def start(n: int, *extra: str) -> FleetProcess:
        f = FleetProcess(tmp_path, n, *extra)
        started.append(f)
        return f

    yield start
    for f in started:
        f.stop()


@pytest.mark.slow
@pytest.mark.xdist_group("cores")
def test_the_swarm_client_flies_ten_vehicles_of_one_process(fleet_process, compiled_code):
    # The compiled vehicle (autopilot/chunk.py), which the many vehicles need; the
    # readable one flies the fleet's other tests.
    f = fleet_process(10, "--spacing", "4", "--backend", "compiled")
    out = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "clients" / "swarm.py"), "10", str(f.sdk), "4"],
        capture_output=True,
        text=True,
        timeout=240,
    )
    checks = [line for line in out.stdout.splitlines() if line.startswith("CHECK ")]
    failed = [line for line in checks if " FAIL" in line]
    assert out.returncode == 0 and not failed, out.stdout + out.stderr
    assert len([c for c in checks if c.startswith("CHECK step_2m_")]) == 10
    assert f.proc.poll() is None


@pytest.mark.slow
def test_one_vehicle_crashing_and_flooded_leaves_the_others_flying(fleet_process):
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: N812

    from tests.conftest import command, wait_for

    f = fleet_process(3)
    links = []
    for i in range(3):
        m = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{f.sdk + i}", source_system=255, dialect="ardupilotmega"
        )
        assert m.wait_heartbeat(timeout=15) is not None
        links.append(m)
    for m in links:
        assert command(m, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 3) == 0
    # Vehicle 2's motors stop in the air (a forced disarm): it falls 3 m and hits the ground.
    wait_for(links[1], "LOCAL_POSITION_NED", lambda p: p.z < -2.9, 15)
    assert command(links[1], M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == 0
    wait_for(links[1], "LOCAL_POSITION_NED", lambda p: p.z > -0.01, 10)  # down
    # Flood the failed vehicle's socket with garbage while the others fly.
    flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target = next(iter(links[1].clients))  # where vehicle 2 sends from
    end = time.monotonic() + 3.0
    sent = 0
    while time.monotonic() < end:
        flood.sendto(b"\xfd" + bytes(random.getrandbits(8) for _ in range(40)), target)
        sent += 1
    flood.close()
    assert sent > 1000
    for i in (0, 2):
        m = links[i]
        first = wait_for(m, "SYSTEM_TIME", lambda s: True, 5)
        w0 = time.monotonic()
        wait_for(m, "LOCAL_POSITION_NED", lambda p: abs(p.z + 3.0) < 0.2, 15)
        time.sleep(2.0)
        last = wait_for(m, "SYSTEM_TIME", lambda s: True, 5)
        rate = (last.time_boot_ms - first.time_boot_ms) / 1000 / (time.monotonic() - w0)
        assert 0.8 < rate < 1.2, rate
        hb = wait_for(m, "HEARTBEAT", lambda h, i=i: h.get_srcSystem() == i + 1, 5)
        assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    hb = wait_for(links[1], "HEARTBEAT", lambda h: True, 5)
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert f.proc.poll() is None
