"""Recovery from large errors through the MAVLink vehicle: pymavlink over real UDP.

The sequence of issue 18 at ``--speedup 4``, and a few of the random sequences that
``tests/test_recovery.py`` flies headless, each timed on the vehicle's own clock.
"""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.cascade import Cascade
from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.autopilot.recovery import POSITION_TOLERANCE, SPEED_TOLERANCE, convergence_bound
from quad_sitl.mavlink_io import frames
from quad_sitl.sitl.airframe import Airframe

from tests.conftest import command, connect
from tests.test_recovery import TILT

pytestmark = pytest.mark.slow
M = mavlink
POSITION_ONLY, POSITION_YAW = 0x0DF8, 0x09F8  # type masks (ArduCopter's, dronekit's, MAVSDK's)
MODES = {"GUIDED": 4, "LOITER": 5, "RTL": 6, "BRAKE": 17}


class Station:
    """A pymavlink ground station that keeps the vehicle's latest state and its clock."""

    def __init__(self, port: int) -> None:
        self.m = connect(port)
        self.t = 0.0  # s, vehicle time of the newest telemetry
        self.pos = self.vel = (0.0, 0.0, 0.0)  # NED
        self.att = (0.0, 0.0, 0.0)  # roll, pitch, yaw
        self.target = None  # the last position setpoint, NED + yaw
        self.reported = None  # the vehicle's shaped reference (POSITION_TARGET_LOCAL_NED), NED
        for mid in (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE,
                    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED):  # fmt: skip
            assert command(self.m, 511, mid, 20_000) == 0  # 50 Hz

    def pump(self, timeout: float = 0.2) -> list:
        """Wait up to ``timeout`` s for telemetry, then read everything that has arrived;
        returns the LOCAL_POSITION_NED samples as (t, pos, vel, reported reference)."""
        samples = []
        msg = self.m.recv_match(blocking=True, timeout=timeout)
        while msg is not None:
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                self.t = msg.time_boot_ms / 1000.0
                self.pos, self.vel = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
                samples.append((self.t, self.pos, self.vel, self.reported))
            elif kind == "POSITION_TARGET_LOCAL_NED":
                self.reported = (msg.x, msg.y, msg.z)
            elif kind == "ATTITUDE":
                self.att = (msg.roll, msg.pitch, msg.yaw)
            msg = self.m.recv_match(blocking=False)
        return samples

    def wait(self, seconds: float) -> list:
        """Let ``seconds`` of vehicle time pass; the position samples seen meanwhile."""
        end = self.t + seconds
        samples = []
        deadline = time.monotonic() + 60 + seconds
        while self.t < end:
            assert time.monotonic() < deadline, "the vehicle's clock stopped"
            samples += self.pump()
        return samples

    def state(self) -> tuple[float, ...]:
        """The vehicle's state in the paper's frame (NWU, 12), from telemetry; body rates are
        not needed by the bound and are left at 0."""
        x, y, z = frames.nwu_from_ned(*self.pos)
        vx, vy, vz = frames.nwu_from_ned(*self.vel)
        phi, theta, psi = frames.euler_paper_from_ned(*self.att)
        return (x, y, z, phi, theta, psi, vx, vy, vz, 0.0, 0.0, 0.0)

    def setpoint(self, north, east, down, yaw=None, frame=M.MAV_FRAME_LOCAL_NED) -> None:
        mask = POSITION_ONLY if yaw is None else POSITION_YAW
        self.m.mav.set_position_target_local_ned_send(
            0, self.m.target_system, 1, frame, mask, north, east, down, 0, 0, 0, 0, 0, 0,
            yaw or 0.0, 0,
        )  # fmt: skip

    def attitude(self, roll: float, pitch: float, yaw: float) -> None:
        q = frames.quaternion_from_euler(roll, pitch, yaw)
        self.m.mav.set_attitude_target_send(0, self.m.target_system, 1, 0b111, q, 0, 0, 0, 0.5)

    def mode(self, name: str) -> None:
        assert command(self.m, 176, 1, MODES[name]) == 0

    def take_off(self, altitude: float = 10.0) -> None:
        self.mode("GUIDED")
        assert command(self.m, 400, 1) == 0
        assert command(self.m, 22, 0, 0, 0, 0, 0, 0, altitude) == 0
        self.pump()
        while not (abs(self.pos[2] + altitude) < 0.02 and max(map(abs, self.vel)) < 0.02):
            self.wait(0.5)
        self.target = (0.0, 0.0, -altitude, None)


def hold_bound(gs: Station, target_ned=None) -> float:
    """The convergence bound [s] of an entry into position control now, toward
    ``target_ned``, or, for LOITER and BRAKE, toward where the shaper stops."""
    cascade = Cascade(Gains(), Limits(), Airframe())
    stop = cascade.stop_here(gs.state())
    target = frames.nwu_from_ned(*target_ned) if target_ned is not None else stop
    return convergence_bound(cascade, target)


def assert_holds(gs: Station, target_ned, bound: float) -> None:
    """From ``bound`` after now, for 2 s, every sample within the tolerances of the target:
    ``target_ned``, or (LOITER, BRAKE: where the vehicle chose to stop) the reference it
    reports, at rest."""
    start = gs.t
    samples = gs.wait(bound + 2.0)
    late = [(p, v, r) for t, p, v, r in samples if t >= start + bound]
    # At --speedup 8 the wall cap (50 sends per wall second) leaves 6.25 of the 10 samples a
    # simulated second, about 12 in these 2 s; a loaded machine that falls behind its speedup
    # and catches up drops a few more (CI saw 9). Five are enough to see it holding.
    assert len(late) >= 5
    if target_ned is None:
        assert math.dist(late[0][2], late[-1][2]) < 1e-3, "the reference should be at rest"
    for p, v, reported in late:
        error = math.dist(p, target_ned if target_ned is not None else reported)
        speed = math.hypot(*v)
        assert error < POSITION_TOLERANCE and speed < SPEED_TOLERANCE, (bound, p, v, target_ned)


def test_the_issue_sequence_through_the_vehicle(vehicle):
    """Hover at 10 m, turn east, roll 0.2 rad with thrust 0.5 for 2 s, hold the current
    position facing north: converged within the bound, and no oscillation after it."""
    gs = Station(vehicle("--quiet", "--speedup", "4").port)
    gs.take_off(10.0)
    gs.setpoint(0.0, 0.0, -10.0, math.pi / 2)
    gs.wait(8.0)
    assert abs(gs.att[2] - math.pi / 2) < 0.02
    gs.attitude(0.2, 0.0, math.pi / 2)
    gs.wait(2.0)
    speed = math.hypot(*gs.vel[:2])
    assert speed > 3.5, f"the attitude step should drift the vehicle, got {speed:.2f} m/s"
    target = gs.pos
    gs.setpoint(*target, 0.0)
    assert_holds(gs, target, hold_bound(gs, target))


def apply(gs: Station, cmd: tuple) -> None:
    """A command of ``tests/test_recovery.py``'s sequences, as a ground station sends it."""
    kind = cmd[0]
    if kind == "goto":
        north, east, down = frames.ned_from_nwu(cmd[1], cmd[2], cmd[3])
        yaw = None if cmd[4] is None else frames.wrap_pi(-cmd[4])
        gs.setpoint(north, east, down, yaw)
        gs.target = (north, east, down)
    elif kind == "attitude":
        roll, pitch, yaw = frames.euler_ned_from_paper(cmd[1], cmd[2], 0.0)
        gs.attitude(roll, pitch, gs.att[2] if cmd[3] is None else frames.wrap_pi(-cmd[3]))
        gs.target = None
    elif kind == "hold":
        gs.setpoint(*gs.pos, None if cmd[1] is None else frames.wrap_pi(-cmd[1]))
        gs.target = gs.pos
    elif kind == "mode":
        gs.mode(cmd[1])
        gs.target = None
    else:
        raise AssertionError(kind)


@pytest.mark.parametrize(
    "sequence",
    [
        ([(0.0, ("attitude", 0.0, 0.5, None))], 1.0, ("hold", None)),
        ([(0.0, ("attitude", TILT, -TILT, 1.0))], 2.5, ("mode", "BRAKE")),
        (
            [(0.0, ("goto", 12.0, -9.0, 16.0, 2.5)), (3.0, ("attitude", -0.3, 0.4, None))],
            2.0,
            ("goto", -10.0, 10.0, 4.0, -2.0),
        ),
    ],
    ids=["pitch-then-hold", "tilt-then-brake", "goto-tilt-goto"],
)
def test_sequences_through_the_vehicle(vehicle, sequence):
    gs = Station(vehicle("--quiet", "--speedup", "8").port)
    gs.take_off(10.0)
    commands, last_wait, final = sequence
    for wait, cmd in commands:
        gs.wait(wait)
        apply(gs, cmd)
    gs.wait(last_wait)
    apply(gs, final)
    assert_holds(gs, gs.target, hold_bound(gs, gs.target))
