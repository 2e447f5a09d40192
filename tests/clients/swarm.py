"""A swarm client: N vehicles of ``quad-sitl run --count N``, one pymavlink link each.

It takes them all off, flies a formation step (every vehicle 2 m north of its own home, then
back), lands them all, and checks each vehicle's response: that its system id is 1+i, that
its home is ``SPACING`` m east of the last, that it reached each target within 0.15 m, and
its settling time. It prints one line per check, ``CHECK name ok|FAIL detail``, and exits
non-zero if any failed. Usage: swarm.py N SDK_PORT SPACING
"""

from __future__ import annotations

import math
import sys
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: N812 (pymavlink's own name)

TAKEOFF_M = 2.0
STEP_M = 2.0
TOLERANCE_M = 0.15
failures: list[str] = []


def check(name: str, ok: bool, detail: str = "") -> bool:
    print(f"CHECK {name} {'ok' if ok else 'FAIL'} {detail}".rstrip(), flush=True)
    if not ok:
        failures.append(name)
    return ok


class Link:
    """One vehicle's SDK port: the latest of each message, and commands with their acks."""

    def __init__(self, port: int) -> None:
        self.m = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}",
            source_system=255,
            source_component=190,
            dialect="ardupilotmega",
        )
        self.last: dict[str, object] = {}
        self.acks: dict[int, int] = {}
        self.beat = 0.0

    def pump(self) -> None:
        while (msg := self.m.recv_match(blocking=False)) is not None:
            kind = msg.get_type()
            self.last[kind] = msg
            if kind == "COMMAND_ACK":
                self.acks[msg.command] = msg.result
        now = time.monotonic()
        if now - self.beat >= 1.0 and self.m.target_system:
            self.beat = now
            self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def command(self, cmd: int, *params: float) -> None:
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self.acks.pop(cmd, None)
        self.m.mav.command_long_send(self.m.target_system, 1, cmd, 0, *p)

    def goto(self, north: float, east: float, down: float) -> None:
        self.m.mav.set_position_target_local_ned_send(
            0,
            self.m.target_system,
            1,
            M.MAV_FRAME_LOCAL_NED,
            0b0000_1101_1111_1000,
            north,
            east,
            down,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        )


def wait_all(links, what: str, done, timeout: float) -> dict[int, float]:
    """Pump every link until ``done(i, link)`` holds for all; returns when each got there."""
    t0 = time.monotonic()
    when: dict[int, float] = {}
    while time.monotonic() - t0 < timeout and len(when) < len(links):
        for i, link in links.items():
            link.pump()
            if i not in when and done(i, link):
                when[i] = time.monotonic() - t0
        time.sleep(0.005)
    check(
        what,
        len(when) == len(links),
        f"{len(when)} of {len(links)} in {time.monotonic() - t0:.1f} s"
        + ("" if len(when) == len(links) else f"; missing {sorted(set(links) - set(when))}"),
    )
    return when


def command_all(links, cmd: int, *params: float, what: str) -> None:
    for link in links.values():
        link.command(cmd, *params)
    wait_all(links, what, lambda i, link: link.acks.get(cmd) == M.MAV_RESULT_ACCEPTED, 5.0)


def main() -> int:
    n, port, spacing = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    all_links = {i: Link(port + i) for i in range(n)}
    for i, link in all_links.items():
        hb = link.m.wait_heartbeat(timeout=10)
        check(
            f"heartbeat_{i}",
            hb is not None and link.m.target_system == 1 + i,
            f"sysid {link.m.target_system}",
        )
    # Homes: each GLOBAL_POSITION_INT is spacing m east of the one before (a line).
    wait_all(all_links, "positions", lambda i, link: "GLOBAL_POSITION_INT" in link.last, 5.0)
    lon0 = all_links[0].last["GLOBAL_POSITION_INT"].lon / 1e7
    lat0 = all_links[0].last["GLOBAL_POSITION_INT"].lat / 1e7
    for i, link in all_links.items():
        east = (
            math.radians(link.last["GLOBAL_POSITION_INT"].lon / 1e7 - lon0)
            * 6378137.0
            * math.cos(math.radians(lat0))
        )
        check(f"home_{i}", abs(east - i * spacing) < 0.05, f"{east:.2f} m east of vehicle 0")
    links = all_links
    command_all(links, M.MAV_CMD_DO_SET_MODE, 1, 4, what="guided_all")
    command_all(links, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="armed_all")
    command_all(
        links, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, TAKEOFF_M, what="takeoff_all"
    )

    def at(north: float, down: float):
        def done(i, link):
            p = link.last.get("LOCAL_POSITION_NED")
            return p is not None and math.hypot(p.x - north, p.z - down) < TOLERANCE_M

        return done

    wait_all(links, "at_altitude_all", at(0.0, -TAKEOFF_M), 30.0)
    for north in (STEP_M, 0.0):
        for link in links.values():
            link.goto(north, 0.0, -TAKEOFF_M)
        when = wait_all(links, f"formation_{north:g}m_all", at(north, -TAKEOFF_M), 30.0)
        for i in links:
            check(
                f"step_{north:g}m_{i}",
                i in when,
                f"within {TOLERANCE_M} m after {when.get(i, math.nan):.2f} s",
            )
    command_all(links, M.MAV_CMD_DO_SET_MODE, 1, 9, what="land_all")
    wait_all(
        links,
        "disarmed_all",
        lambda i, link: "HEARTBEAT" in link.last and not link.last["HEARTBEAT"].base_mode & 128,
        40.0,
    )
    print(f"swarm: {n} vehicles, {len(failures)} failed checks", flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
