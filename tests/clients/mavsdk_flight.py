"""A MAVSDK (native binding, mavsdk >= 4) client, run as its own process by the tests.

Connects, waits for health, reads and sets a gain with the Param plugin, arms, takes off,
moves with goto_location, lands, and prints one JSON line per step so the test can assert on
what MAVSDK saw. Usage: mavsdk_flight.py PORT
"""

import asyncio
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk_common import autopilot, first, report


async def main(port: int) -> None:
    async with autopilot(port) as system:
        tel, act, par = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)
        h = await first(
            tel.subscribe_health(),
            lambda h: (
                h.is_global_position_ok
                and h.is_home_position_ok
                and h.is_armable
                and h.is_local_position_ok
            ),
            20,
        )
        report(
            "healthy",
            gyro=h.is_gyrometer_calibration_ok,
            accel=h.is_accelerometer_calibration_ok,
            mag=h.is_magnetometer_calibration_ok,
        )
        before = await par.get_param_float("POS_X_KP")
        await par.set_param_float("POS_X_KP", 14.25)
        after = await par.get_param_float("POS_X_KP")
        report("param", before=before, after=after)
        await act.arm()
        await first(tel.subscribe_armed(), lambda a: a, 5)
        report("armed")
        await act.set_takeoff_altitude(4.0)
        await act.takeoff()
        pos = await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > 3.8, 30)
        mode = await first(tel.subscribe_flight_mode(), lambda m: True, 5)
        in_air = await first(tel.subscribe_in_air(), lambda a: True, 5)
        report("took_off", rel_alt=pos.relative_altitude_m, mode=str(mode), in_air=in_air)
        target_lat = pos.latitude_deg + 3.0 / 111319.49  # 3 m north
        await act.goto_location(target_lat, pos.longitude_deg, pos.absolute_altitude_m, 90.0)
        pv = await first(
            tel.subscribe_position_velocity_ned(), lambda pv: pv.position.north_m > 2.9, 30
        )
        heading = await first(tel.subscribe_heading(), lambda h: abs(h.heading_deg - 90) < 3, 20)
        report(
            "moved",
            north=pv.position.north_m,
            east=pv.position.east_m,
            down=pv.position.down_m,
            heading=heading.heading_deg,
        )
        await act.land()
        await first(tel.subscribe_armed(), lambda a: not a, 40)
        report("landed")


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1])))
