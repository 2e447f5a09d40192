"""A MAVSDK client, run as its own process by the tests: a mission and a geofence, flown.

Uploads a mission with MissionRaw (home at item 0, as ArduPilot's missions are), reads it
back, uploads a geofence with the Geofence plugin, arms, starts the mission (MAVSDK sets
AUTO) and follows its progress until MAVSDK calls it finished and the vehicle has landed.
Prints one JSON line per step. Usage: mavsdk_mission.py PORT NORTH_DEG_PER_M EAST_DEG_PER_M
"""

import asyncio
import sys
import time

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.geofence import GeofenceAsync
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.geofence import Circle, FenceType, GeofenceData, Point, Polygon
from mavsdk_common import autopilot, first, report

REL = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT
HOME = (-35.363262, 149.165237, 584.0)


def item(seq, command, north=0.0, east=0.0, alt=0.0, p1=0.0, frame=REL, per_m=(0.0, 0.0)):
    lat = round((HOME[0] + north * per_m[0]) * 1e7)
    lon = round((HOME[1] + east * per_m[1]) * 1e7)
    if command not in (16, 21) and frame == REL and north == east == 0.0:
        lat = lon = 0
    yaw = float("nan") if command in (16, 21, 22) else 0.0  # NaN: "as it is", where allowed
    return MissionItem(seq, frame, command, 1 if seq == 0 else 0, 1, p1, 0.0, 0.0, yaw, lat, lon,
                       alt, 0)  # fmt: skip


async def main(port: int, per_m: tuple[float, float]) -> None:
    async with autopilot(port) as system:
        mission, act = MissionRawAsync(system), ActionAsync(system)
        tel, fence = TelemetryAsync(system), GeofenceAsync(system)
        await first(tel.subscribe_health(), lambda h: h.is_armable and h.is_home_position_ok, 20)
        home_int = (round(HOME[0] * 1e7), round(HOME[1] * 1e7))
        items = [
            MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, *home_int, HOME[2], 0),
            item(1, 22, alt=6.0),
            item(2, 16, 15.0, 0.0, 6.0, per_m=per_m),
            item(3, 16, 15.0, 10.0, 8.0, p1=1.0, per_m=per_m),
            item(4, 20),
        ]
        t = time.monotonic()
        await mission.upload_mission(items)
        report("uploaded", seconds=round(time.monotonic() - t, 2))
        got = await mission.download_mission()
        report("downloaded", items=[[i.seq, i.frame, i.command, i.x, i.y, i.z] for i in got])
        square = [Point(HOME[0] + n * per_m[0], HOME[1] + e * per_m[1])
                  for n, e in ((-100, -100), (-100, 100), (100, 100), (100, -100))]  # fmt: skip
        keep_out = Circle(Point(HOME[0] - 50 * per_m[0], HOME[1]), 10.0, FenceType.EXCLUSION)
        await fence.upload_geofence(GeofenceData([Polygon(square, FenceType.INCLUSION)],
                                                 [keep_out]))  # fmt: skip
        stored = await mission.download_geofence()
        report("fence", commands=[i.command for i in stored])
        await act.arm()
        await first(tel.subscribe_armed(), lambda a: a, 5)
        t = time.monotonic()
        await mission.start_mission()
        mode = await first(
            tel.subscribe_flight_mode(), lambda m: "MISSION" in getattr(m, "name", str(m)), 5
        )
        report("started", mode=mode.name)
        seen = []

        async def progress():
            async for p in mission.subscribe_mission_progress():
                if not seen or seen[-1] != [p.current, p.total]:
                    seen.append([p.current, p.total])

        async def finished():
            # polled: the last progress event may come before MAVSDK has seen COMPLETE
            while not await mission.is_mission_finished():
                await asyncio.sleep(0.2)

        watcher = asyncio.ensure_future(progress())
        await asyncio.wait_for(finished(), 120)
        await asyncio.sleep(0.5)  # the last progress event, if it is on its way
        watcher.cancel()
        report("finished", progress=seen, seconds=round(time.monotonic() - t, 1))
        await first(tel.subscribe_armed(), lambda a: not a, 120)
        pos = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
        report("landed", north=pos.position.north_m, east=pos.position.east_m)


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1]), (float(sys.argv[2]), float(sys.argv[3]))))
