"""``quad-sitl demo``: the vehicle, a pymavlink ground station, and the paper's steps.

Starts ``quad-sitl run`` as a child process on a free port, connects pymavlink to it, takes off
and flies unit steps in x (north), y (east), z (up) and yaw, each from a settled hover. The
metrics of each step are computed from the telemetry the ground station received and printed
beside those of the offline ``quad-sitl step`` for the same step, then the vehicle lands.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass

import numpy as np
from quad_sitl.autopilot.experiment import StepResult, fly_step
from quad_sitl.autopilot.metrics import StepMetrics, step_metrics
from quad_sitl.mavlink_io.links import free_udp_port
from quad_sitl.tools.child import Child, FlightError

HOVER_ALT = 5.0  # m

STREAM_HZ = 50.0
BOOT_WAIT_S = 300.0  # s: a cold compile on a slow machine (about 10 s here)


@dataclass
class GroundStep:
    axis: str
    t: np.ndarray
    y: np.ndarray
    ref: float
    metrics: StepMetrics
    offline: StepMetrics


class GroundStation:
    """A few pymavlink helpers; everything over the real UDP link."""

    def __init__(self, port: int, alive=lambda: None, log=print) -> None:
        """``alive()`` raises if the vehicle has died (``Child.check_alive``), so a vehicle
        that fails to start is reported at once, with its error, not after 10 s. Returns
        once the vehicle is past BOOT: the first run after an install compiles its code."""
        from pymavlink import mavutil

        self.mavutil = mavutil
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        deadline = time.monotonic() + 10.0
        while (hb := self.m.wait_heartbeat(timeout=0.5)) is None:
            alive()
            if time.monotonic() > deadline:
                raise FlightError("no heartbeat from the vehicle within 10 s")
        booting = mavutil.mavlink.MAV_STATE_BOOT
        said = False
        first = time.monotonic()
        deadline = first + BOOT_WAIT_S
        while hb is None or hb.system_status == booting:
            alive()
            if not said and time.monotonic() - first > 2.0:  # loading a warm cache takes 0.6 s
                said = True
                log("demo: the vehicle is compiling its flight code (the first run after an "
                    "install only)")  # fmt: skip
            if time.monotonic() > deadline:
                raise FlightError(f"the vehicle was still booting after {BOOT_WAIT_S:g} s")
            hb = self.m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)

    def command(self, cmd: int, *params: float, timeout: float = 3.0) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(self.m.target_system, 1, cmd, 0, *p)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            ack = self.m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            if ack is not None and ack.command == cmd:
                return ack.result
        raise FlightError(f"no COMMAND_ACK for command {cmd}")

    def stream(self, msg_id: int, hz: float) -> None:
        self.command(511, msg_id, 1e6 / hz)

    def setpoint(self, north: float, east: float, down: float, yaw: float) -> None:
        mask = 0b100111111000  # position and yaw, as MAVSDK's offboard position (2552)
        self.m.mav.set_position_target_local_ned_send(
            0, self.m.target_system, 1, 1, mask, north, east, down, 0, 0, 0, 0, 0, 0, yaw, 0
        )

    def drain(self) -> tuple[float, tuple[float, float, float, float]] | None:
        """Read everything queued; the newest POSITION_TARGET_LOCAL_NED as (vehicle time [s],
        (n, e, d [m], yaw [rad])), or None if none came."""
        newest = None
        while True:
            msg = self.m.recv_match(blocking=False)
            if msg is None:
                return newest
            if msg.get_type() == "POSITION_TARGET_LOCAL_NED":
                newest = (msg.time_boot_ms / 1000.0, (msg.x, msg.y, msg.z, msg.yaw))

    def record(self, seconds: float) -> dict[str, list]:
        """Position, attitude and position-target samples for ``seconds`` of wall time."""
        out = {"t": [], "pos": [], "yaw_t": [], "yaw": [], "target_t": [], "target": []}
        kinds = ["LOCAL_POSITION_NED", "ATTITUDE", "POSITION_TARGET_LOCAL_NED"]
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            msg = self.m.recv_match(type=kinds, blocking=True, timeout=0.2)
            if msg is None:
                continue
            t = msg.time_boot_ms / 1000.0
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                out["t"].append(t)
                out["pos"].append((msg.x, msg.y, msg.z))
            elif kind == "ATTITUDE":
                out["yaw_t"].append(t)
                out["yaw"].append(msg.yaw)
            else:
                out["target_t"].append(t)
                out["target"].append((msg.x, msg.y, msg.z, msg.yaw))
        return out

    def wait(self, predicate, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.5)
            if msg is not None and predicate(msg):
                return
        raise FlightError(f"timed out waiting for {what}")


def fly_demo(port: int, step_s: float, log=print, alive=lambda: None) -> list[GroundStep]:
    gs = GroundStation(port, alive, log)
    M = gs.mavutil.mavlink
    gs.stream(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, STREAM_HZ)
    gs.stream(M.MAVLINK_MSG_ID_ATTITUDE, STREAM_HZ)
    gs.stream(M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, STREAM_HZ)
    log("demo: GUIDED, arm, takeoff to 5 m")
    for cmd, params in ((176, (1, 4)), (400, (1,)), (22, (0, 0, 0, 0, 0, 0, HOVER_ALT))):
        result = gs.command(cmd, *params)
        if result != M.MAV_RESULT_ACCEPTED:
            raise FlightError(f"command {cmd} refused with result {result}")
    gs.wait(lambda m: m.z < -(HOVER_ALT - 0.02) and abs(m.vz) < 0.02, 30, "the takeoff")
    time.sleep(1.0)
    target = [0.0, 0.0, -HOVER_ALT, 0.0]  # north, east, down, yaw
    steps = []
    for axis, index, delta in (("x", 0, 1.0), ("y", 1, 1.0), ("z", 2, -1.0), ("yaw", 3, 1.0)):
        start = list(target)
        target[index] += delta
        log(f"demo: step {axis} by {abs(delta):g} {'rad' if axis == 'yaw' else 'm'}")
        before = gs.drain()
        gs.setpoint(*target)
        rec = gs.record(step_s)
        offline = fly_step(axis, 1.0, step_s)
        if before is None:
            raise FlightError("no POSITION_TARGET_LOCAL_NED from the vehicle before the step")
        t_step = step_time(rec, index, before, offline)
        if axis == "yaw":
            t, y = np.array(rec["yaw_t"]), np.array(rec["yaw"])
        else:
            t, y = np.array(rec["t"]), np.array([p[index] for p in rec["pos"]])
        keep = t >= t_step
        t, y = t[keep] - t_step, y[keep]
        y0 = start[index]
        metrics = step_metrics(t, y, delta, y0=y0)
        steps.append(GroundStep(axis, t, y - y0, delta, metrics, offline.metrics))
    log("demo: land")
    gs.command(21)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        hb = gs.m.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if (
            hb is not None
            and hb.get_srcSystem() == gs.m.target_system
            and not (hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        ):
            break
    log("demo: landed and disarmed")
    return steps


START_M = 1e-3  # m the shaped reference moves before its start is timed


def step_time(
    rec: dict[str, list], index: int, before: tuple[float, tuple], offline: StepResult
) -> float:
    """The vehicle time [s] at which it took the step, from its POSITION_TARGET_LOCAL_NED.

    Timed on the vehicle's clock, so neither the ground side's nor the vehicle's scheduling
    moves it (on this shared VM a stall between reading and sending once shifted a
    ground-timed step by 0.1 s). For a position step, the shaped reference leaves its old value
    smoothly from ``before``, its last sample before the setpoint was sent: the step time is when
    it has moved ``START_M``, interpolated between samples,
    minus the time the offline flight's reference takes to move as far. For yaw the commanded
    value jumps: midway between the last old sample and the first new one.
    """
    t0, values = before
    old = values[index]
    t = np.array([t0, *rec["target_t"]])
    v = np.array([old, *(p[index] for p in rec["target"])])
    if index == 3:
        new = np.flatnonzero(np.abs(v - old) > 1e-3)
        if len(new) == 0:
            raise FlightError("could not see the yaw step in POSITION_TARGET_LOCAL_NED")
        return float(0.5 * (t[new[0] - 1] + t[new[0]]))
    return _crossing(t, np.abs(v - old)) - _crossing(
        offline.trajectory.t,
        np.abs(offline.trajectory.ref[:, 3 + index] - offline.trajectory.ref[0, 3 + index]),
    )


def _crossing(t: np.ndarray, moved: np.ndarray) -> float:
    k = int(np.argmax(moved >= START_M))
    if moved[k] < START_M or k == 0:
        raise FlightError("could not see the step in the shaped reference")
    f = (START_M - moved[k - 1]) / (moved[k] - moved[k - 1])
    return float(t[k - 1] + f * (t[k] - t[k - 1]))


def format_table(steps: list[GroundStep]) -> str:
    head = (
        f"{'step':<5} {'error %':>8} {'settle s':>9} {'overshoot %':>12} {'rise s':>7}"
        f"   | offline: {'error %':>8} {'settle s':>9} {'overshoot %':>12} {'rise s':>7}"
    )
    lines = [head, "-" * len(head)]

    def cols(m: StepMetrics) -> str:
        settle = "never" if math.isnan(m.settling_time_s) else f"{m.settling_time_s:.2f}"
        return f"{m.percent_error:8.3f} {settle:>9} {m.overshoot_pct:12.2f} {m.rise_time_s:7.2f}"

    for s in steps:
        lines.append(f"{s.axis:<5} {cols(s.metrics)}   |          {cols(s.offline)}")
    return "\n".join(lines)


def plot_demo(steps: list[GroundStep], path: str) -> None:
    from quad_sitl.tools.plotting import _pyplot

    plt = _pyplot()
    fig, axes = plt.subplots(len(steps), 1, figsize=(7, 2.3 * len(steps)))
    for ax, s in zip(axes, steps, strict=True):
        off = fly_step(s.axis, 1.0, float(s.t[-1]) if len(s.t) else 8.0)
        sign = 1.0 if s.ref > 0 else -1.0
        ax.plot(s.t, sign * s.y, lw=1.5, label="over MAVLink (ground side)")
        ax.plot(off.trajectory.t, off.response, "--", lw=1, label="offline quad-sitl step")
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_ylabel(f"{s.axis} [{'rad' if s.axis == 'yaw' else 'm'}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    axes[-1].set_xlabel("time since the step [s]")
    fig.suptitle("quad-sitl demo: unit steps flown over MAVLink", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def cmd_demo(args) -> int:
    port = free_udp_port()
    with tempfile.TemporaryDirectory(prefix="quad-sitl-demo-") as state:
        vehicle = Child("run", "--out", f"udp:127.0.0.1:{port}", "--state-dir", state, "--quiet")
        try:
            print(f"demo: vehicle started (pid {vehicle.pid}), ground station on udp port {port}")
            try:
                steps = fly_demo(port, args.step_duration, alive=vehicle.check_alive)
            except FlightError as exc:
                vehicle.check_alive()  # a dead vehicle is the cause: say what it said
                tail = vehicle.error_tail()
                said = f"; the vehicle said:\n{tail}" if tail else ""
                raise FlightError(f"{exc}{said}") from exc
        finally:
            vehicle.stop()
    print()
    print("unit steps, measured on the ground side from telemetry at 50 Hz:")
    print(format_table(steps))
    if args.plot:
        plot_demo(steps, args.plot)
        print(f"\nplot written to {args.plot}")
    return 0
