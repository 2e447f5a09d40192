"""A MAVSDK client, run as its own process by the tests: the mission protocol.

Downloads the mission with MissionRaw, then tries to upload one waypoint, and prints one
JSON line per step. Usage: mavsdk_mission.py PORT
"""

import asyncio
import sys
import time

from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk_common import autopilot, report


async def main(port: int) -> None:
    async with autopilot(port) as system:
        mission = MissionRawAsync(system)
        t = time.monotonic()
        items = await mission.download_mission()
        report(
            "downloaded",
            seconds=round(time.monotonic() - t, 2),
            items=[
                {"seq": i.seq, "frame": i.frame, "command": i.command, "x": i.x, "y": i.y, "z": i.z}
                for i in items
            ],
        )
        wp = MissionItem(
            0, 3, 16, 1, 1, 0.0, 0.0, 0.0, float("nan"), -353632620, 1491652370, 10.0, 0
        )
        t = time.monotonic()
        try:
            await mission.upload_mission([wp])
            report("uploaded", refused=False)
        except Exception as exc:  # MissionRawError: what MAVSDK makes of the refusal
            report("uploaded", refused=True, error=str(exc), seconds=round(time.monotonic() - t, 2))
        await asyncio.sleep(0.5)  # the STATUSTEXT after the ack, for MAVSDK to log


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1])))
