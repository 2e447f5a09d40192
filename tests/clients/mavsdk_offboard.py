"""A MAVSDK client, run as its own process by the tests: offboard velocity and position
setpoints, then manual control, as scripted SITL tests fly ArduCopter.

Takes off with Action, starts Offboard (GUIDED on ArduPilot), flies set_velocity_ned,
set_velocity_body and set_position_velocity_ned and measures how well each was tracked from
MAVSDK's own telemetry; then sends MANUAL_CONTROL with the ManualControl plugin and starts
altitude control (ALT_HOLD) and position control (POSHOLD). One JSON line per step.
Usage: mavsdk_offboard.py PORT [SPEEDUP]: the holds are written for the vehicle at 2x and
shortened in wall time for a faster one, so that each lasts as long in simulated time.
"""

import asyncio
import contextlib
import math
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.offboard import PositionNedYaw, VelocityBodyYawspeed, VelocityNedYaw
from mavsdk_common import autopilot, first, report


def name(mode) -> str:
    return getattr(mode, "name", str(mode))


SCALE = [1.0]  # wall seconds per hold second: 2 / the vehicle's speedup


async def velocity_samples(tel, seconds: float) -> list:
    seconds *= SCALE[0]
    out = []

    async def run():
        async for pv in tel.subscribe_position_velocity_ned():
            out.append(pv)

    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(run(), seconds)
    return out


async def hold(send, seconds: float, hz: float = 20.0) -> None:
    """Call ``send`` at ``hz`` for ``seconds``: setpoints are streamed, as MAVSDK users do."""
    seconds *= SCALE[0]
    for _ in range(round(seconds * hz)):
        await send()
        await asyncio.sleep(1.0 / hz)


async def main(port: int) -> None:
    async with autopilot(port) as system:
        tel, act = TelemetryAsync(system), ActionAsync(system)
        off, man = OffboardAsync(system), ManualControlAsync(system)
        await first(tel.subscribe_health(), lambda h: h.is_armable and h.is_home_position_ok, 20)
        await act.set_takeoff_altitude(6.0)
        await act.arm()
        await act.takeoff()
        await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > 5.7, 30)
        await off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await off.start()
        mode = await first(tel.subscribe_flight_mode(), lambda m: True, 5)
        report("offboard", mode=name(mode))

        want = (2.0, 1.0, 0.0)
        await hold(lambda: off.set_velocity_ned(VelocityNedYaw(*want, 0.0)), 4.0)
        samples = []
        task = asyncio.ensure_future(velocity_samples(tel, 2.0))
        await hold(lambda: off.set_velocity_ned(VelocityNedYaw(*want, 0.0)), 2.0)
        samples = await task
        err = max(math.dist((s.velocity.north_m_s, s.velocity.east_m_s, s.velocity.down_m_s),
                            want) for s in samples)  # fmt: skip
        report("velocity_ned", worst_error=err, speed=math.hypot(*want), n=len(samples))

        # body frame: face east first (yaw 90 in NED), then forward 1.5 m/s
        await hold(lambda: off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 90.0)), 4.0)
        await hold(lambda: off.set_velocity_body(VelocityBodyYawspeed(1.5, 0.0, 0.0, 0.0)), 4.0)
        task = asyncio.ensure_future(velocity_samples(tel, 1.5))
        await hold(lambda: off.set_velocity_body(VelocityBodyYawspeed(1.5, 0.0, 0.0, 0.0)), 1.5)
        samples = await task
        err = max(math.dist((s.velocity.north_m_s, s.velocity.east_m_s), (0.0, 1.5))
                  for s in samples)  # fmt: skip
        report("velocity_body", worst_error=err, speed=1.5)

        here = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
        target = PositionNedYaw(here.position.north_m + 4.0, here.position.east_m,
                                here.position.down_m, 0.0)  # fmt: skip
        await hold(lambda: off.set_position_velocity_ned(target, VelocityNedYaw(0, 0, 0, 0)), 8.0)
        there = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
        report("position_velocity", error=math.dist(
            (there.position.north_m, there.position.east_m, there.position.down_m),
            (target.north_m, target.east_m, target.down_m)))  # fmt: skip
        # the stream ends: GUID_TIMEOUT (3 s) later the velocity command stops
        await hold(lambda: off.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 0.0)), 3.0)
        await off.stop()
        mode = await first(tel.subscribe_flight_mode(), lambda m: True, 5)
        await asyncio.sleep(1.0 * SCALE[0])
        moving = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
        await asyncio.sleep(5.0 * SCALE[0])
        still = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
        report("stream_ended", mode_after=name(mode),
               speed_1s=math.hypot(moving.velocity.north_m_s, moving.velocity.east_m_s),
               speed_6s=math.hypot(still.velocity.north_m_s, still.velocity.east_m_s))  # fmt: skip

        # manual control: inputs first, then the mode (MAVSDK's order)
        await hold(lambda: man.set_manual_control_input(0.0, 0.0, 0.5, 0.0), 1.0)
        await man.start_altitude_control()
        alt_mode = await first(tel.subscribe_flight_mode(), lambda m: "ALT" in name(m), 5)
        z0 = (await first(tel.subscribe_position(), lambda p: True, 5)).relative_altitude_m
        await hold(lambda: man.set_manual_control_input(0.0, 0.0, 1.0, 0.0), 2.0)  # climb
        z1 = (await first(tel.subscribe_position(), lambda p: True, 5)).relative_altitude_m
        await hold(lambda: man.set_manual_control_input(0.0, 0.0, 0.5, 0.0), 1.0)
        await man.start_position_control()
        pos_mode = await first(tel.subscribe_flight_mode(), lambda m: "POS" in name(m), 5)
        n0 = (await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)).position
        await hold(lambda: man.set_manual_control_input(1.0, 0.0, 0.5, 0.0), 3.0)  # forward
        n1 = (await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)).position
        await hold(lambda: man.set_manual_control_input(0.0, 0.0, 0.5, 0.0), 8.0)  # let go
        a = (await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)).position
        await hold(lambda: man.set_manual_control_input(0.0, 0.0, 0.5, 0.0), 2.0)
        b = (await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)).position
        report("manual", alt_mode=name(alt_mode), climbed=z1 - z0, pos_mode=name(pos_mode),
               forward=n1.north_m - n0.north_m,
               held_drift=math.dist((a.north_m, a.east_m, a.down_m),
                                    (b.north_m, b.east_m, b.down_m)))  # fmt: skip
        await act.land()
        await first(tel.subscribe_armed(), lambda a: not a, 60)
        report("landed")


if __name__ == "__main__":
    SCALE[0] = 2.0 / float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
    asyncio.run(main(int(sys.argv[1])))
