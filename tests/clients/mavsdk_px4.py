"""MAVSDK against the PX4 personality: the flows of MAVSDK-Python's examples that PX4 SITL
runs (telemetry, parameters, takeoff and land, goto, offboard position, velocity and
attitude, a mission with return after it, a geofence), one per run, as their own process.

MAVSDK reads the vehicle as PX4 (its heartbeat says MAV_AUTOPILOT_PX4): PX4's flight-mode
names, PX4's parameter encoding, missions without home. Prints one JSON line per step.
Usage: mavsdk_px4.py PORT FLOW [SPEEDUP]
"""

import asyncio
import math
import sys

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.follow_me import FollowMeAsync
from mavsdk.asyncio.plugins.geofence import GeofenceAsync
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.follow_me import Config, TargetLocation
from mavsdk.plugins.geofence import FenceType, GeofenceData, Point, Polygon
from mavsdk.plugins.mission import MissionItem, MissionPlan
from mavsdk.plugins.offboard import Attitude, PositionNedYaw, VelocityBodyYawspeed, VelocityNedYaw
from mavsdk_common import autopilot, first, report

SCALE = [1.0]  # wall seconds per simulated second


def name(mode) -> str:
    return getattr(mode, "name", str(mode))


async def hold(seconds: float) -> None:
    await asyncio.sleep(seconds * SCALE[0])


async def ready(tel) -> None:
    await first(tel.subscribe_health(), lambda h: h.is_armable and h.is_home_position_ok
                and h.is_global_position_ok, 30)  # fmt: skip


async def take_off(tel, act, altitude: float = 2.5) -> None:
    await ready(tel)
    await act.arm()
    await act.takeoff()
    await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > altitude - 0.3, 60)
    mode = await first(tel.subscribe_flight_mode(), lambda m: name(m) == "HOLD", 30)
    report("took_off", mode=name(mode))


async def land(tel, act) -> None:
    await act.land()
    await first(tel.subscribe_in_air(), lambda a: not a, 90)
    await first(tel.subscribe_armed(), lambda a: not a, 30)
    mode = await first(tel.subscribe_flight_mode(), lambda m: True, 5)
    report("landed", mode=name(mode))


async def telemetry(system) -> None:
    tel = TelemetryAsync(system)
    await ready(tel)
    pos = await first(tel.subscribe_position(), lambda p: True, 10)
    bat = await first(tel.subscribe_battery(), lambda b: True, 10)
    mode = await first(tel.subscribe_flight_mode(), lambda m: True, 10)
    in_air = await first(tel.subscribe_in_air(), lambda a: True, 10)
    armed = await first(tel.subscribe_armed(), lambda a: True, 10)
    report("telemetry", lat=pos.latitude_deg, lon=pos.longitude_deg, rel=pos.relative_altitude_m,
           voltage=bat.voltage_v, remaining=bat.remaining_percent, mode=name(mode),
           in_air=in_air, armed=armed)  # fmt: skip


async def params(system) -> None:
    par = ParamAsync(system)
    everything = await par.get_all_params()
    ints = {p.name: p.value for p in everything.int_params}
    floats = {p.name: p.value for p in everything.float_params}
    report("all", ints=len(ints), floats=len(floats), nav_dll_act=ints.get("NAV_DLL_ACT"),
           takeoff_alt=floats.get("MIS_TAKEOFF_ALT"), gain=floats.get("POS_X_KP"))  # fmt: skip
    await par.set_param_int("NAV_DLL_ACT", 2)
    await par.set_param_float("MIS_TAKEOFF_ALT", 4.5)
    gain = None
    if "POS_X_KP" in floats:  # the paper's gain, quad-sitl's own (PX4 SITL has none)
        await par.set_param_float("POS_X_KP", 14.25)
        gain = await par.get_param_float("POS_X_KP")
    report("set", nav_dll_act=await par.get_param_int("NAV_DLL_ACT"),
           takeoff_alt=await par.get_param_float("MIS_TAKEOFF_ALT"), gain=gain)  # fmt: skip
    try:
        await par.set_param_int("NAV_DLL_ACT", 42)
        report("refused", ok=False)
    except Exception as exc:  # MAVSDK raises on a refused set
        report("refused", ok=True, error=type(exc).__name__)


async def takeoff_and_land(system) -> None:
    tel, act = TelemetryAsync(system), ActionAsync(system)
    await take_off(tel, act)
    pos = await first(tel.subscribe_position(), lambda p: True, 5)
    report("height", rel=pos.relative_altitude_m)
    await land(tel, act)


async def goto(system) -> None:
    tel, act = TelemetryAsync(system), ActionAsync(system)
    await take_off(tel, act)
    pos = await first(tel.subscribe_position(), lambda p: True, 5)
    lat = pos.latitude_deg + 10.0 / 111319.49
    await act.goto_location(lat, pos.longitude_deg, pos.absolute_altitude_m + 2.0, 0.0)
    there = await first(tel.subscribe_position(),
                        lambda p: abs(p.latitude_deg - lat) * 111319.49 < 0.5, 60)  # fmt: skip
    mode = await first(tel.subscribe_flight_mode(), lambda m: True, 5)
    report("moved", rel=there.relative_altitude_m, mode=name(mode))
    await act.return_to_launch()
    await first(tel.subscribe_armed(), lambda a: not a, 120)
    back = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
    mode = await first(tel.subscribe_flight_mode(), lambda m: True, 5)
    report("returned", north=back.position.north_m, east=back.position.east_m, mode=name(mode))


async def offboard(system) -> None:
    tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
    await take_off(tel, act)
    try:
        await off.start()  # no setpoint yet: PX4 refuses
        report("start_without_setpoint", refused=False)
    except Exception as exc:
        report("start_without_setpoint", refused=True, error=type(exc).__name__)
    await off.set_position_ned(PositionNedYaw(0.0, 0.0, -2.5, 0.0))
    await off.start()
    mode = await first(tel.subscribe_flight_mode(), lambda m: name(m) == "OFFBOARD", 10)
    report("started", mode=name(mode))

    async def stream(setpoint, setter, seconds):
        for _ in range(int(seconds * 10)):
            await setter(setpoint)
            await hold(0.1)

    await stream(PositionNedYaw(5.0, 0.0, -5.0, 90.0), off.set_position_ned, 12)
    pv = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
    head = await first(tel.subscribe_heading(), lambda h: True, 5)
    report("position", north=pv.position.north_m, down=pv.position.down_m,
           heading=head.heading_deg)  # fmt: skip
    await stream(VelocityNedYaw(0.0, 1.0, 0.0, 90.0), off.set_velocity_ned, 4)
    pv = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
    report("velocity_ned", east_speed=pv.velocity.east_m_s, east=pv.position.east_m)
    await stream(VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0), off.set_velocity_body, 4)
    pv = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
    report("velocity_body", east_speed=pv.velocity.east_m_s)  # heading 90: body x is east
    await stream(VelocityNedYaw(0.0, 0.0, 0.0, 90.0), off.set_velocity_ned, 3)
    await stream(Attitude(5.0, 0.0, 90.0, 0.5), off.set_attitude, 2)
    att = await first(tel.subscribe_attitude_euler(), lambda a: True, 5)
    report("attitude", roll=att.roll_deg)
    await stream(VelocityNedYaw(0.0, 0.0, 0.0, 90.0), off.set_velocity_ned, 3)
    await off.stop()
    mode = await first(tel.subscribe_flight_mode(), lambda m: name(m) != "OFFBOARD", 10)
    report("stopped", mode=name(mode))
    await land(tel, act)


async def mission(system) -> None:
    tel, act, mis = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
    await ready(tel)
    home = await first(tel.subscribe_home(), lambda h: True, 10)
    m_lat, m_lon = 1.0 / 111319.49, 1.0 / (111319.49 * math.cos(math.radians(home.latitude_deg)))
    legs = [(10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
    items = [MissionItem(home.latitude_deg + n * m_lat, home.longitude_deg + e * m_lon, 5.0,
                         5.0, True, float("nan"), float("nan"), MissionItem.CameraAction.NONE,
                         float("nan"), float("nan"), 1.0, float("nan"), float("nan"),
                         MissionItem.VehicleAction.NONE) for n, e in legs]  # fmt: skip
    await mis.set_return_to_launch_after_mission(True)
    await mis.upload_mission(MissionPlan(items))
    got = await mis.download_mission()
    report(
        "uploaded",
        count=len(got.mission_items),
        first=[got.mission_items[0].latitude_deg, got.mission_items[0].longitude_deg],
    )
    await act.arm()
    await mis.start_mission()
    seen: list[int] = []

    async def progress():
        async for p in mis.subscribe_mission_progress():
            seen.append(p.current)

    watcher = asyncio.ensure_future(progress())

    async def finished():
        while not await mis.is_mission_finished():
            await asyncio.sleep(0.2)

    await asyncio.wait_for(finished(), 180)
    report("finished", progress=sorted(set(seen)))
    await first(tel.subscribe_armed(), lambda a: not a, 180)
    watcher.cancel()
    back = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
    report("landed", north=back.position.north_m, east=back.position.east_m)


async def geofence(system) -> None:
    tel, fence = TelemetryAsync(system), GeofenceAsync(system)
    await ready(tel)
    home = await first(tel.subscribe_home(), lambda h: True, 10)
    d = 0.0003
    corners = [Point(home.latitude_deg + a * d, home.longitude_deg + b * d)
               for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))]  # fmt: skip
    await fence.upload_geofence(GeofenceData([Polygon(corners, FenceType.INCLUSION)], []))
    report("uploaded", points=len(corners))


async def follow_me(system) -> None:
    """FollowMe as its example flies it: a target walking north at 1 m/s, followed from
    8 m behind at 8 m."""
    tel, act, fol = TelemetryAsync(system), ActionAsync(system), FollowMeAsync(system)
    await take_off(tel, act)
    home = await first(tel.subscribe_home(), lambda h: True, 10)
    await fol.set_config(Config(8.0, 8.0, 0.1, Config.FollowAltitudeMode.CONSTANT, 8.0, 180.0))
    await fol.start()
    mode = await first(tel.subscribe_flight_mode(), lambda m: name(m) == "FOLLOW_ME", 10)
    report("started", mode=name(mode))
    north = 10.0
    for _ in range(30):  # 30 s of the target's walk, a location a second
        lat = home.latitude_deg + north / 111319.49
        await fol.set_target_location(
            TargetLocation(lat, home.longitude_deg, home.absolute_altitude_m, 1.0, 0.0, 0.0)
        )
        await hold(1.0)
        north += 1.0
    pv = await first(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
    report("following", behind=north - 1.0 - pv.position.north_m, east=pv.position.east_m,
           up=-pv.position.down_m, speed=pv.velocity.north_m_s)  # fmt: skip
    await fol.stop()
    mode = await first(tel.subscribe_flight_mode(), lambda m: name(m) != "FOLLOW_ME", 10)
    report("stopped", mode=name(mode))
    await land(tel, act)


FLOWS = {f.__name__: f for f in (telemetry, params, takeoff_and_land, goto, offboard, mission,
                                  geofence, follow_me)}  # fmt: skip


async def main(port: int, flow: str) -> None:
    async with autopilot(port) as system:
        await FLOWS[flow](system)
        report("done")


if __name__ == "__main__":
    if len(sys.argv) > 3:
        SCALE[0] = 1.0 / float(sys.argv[3])
    asyncio.run(main(int(sys.argv[1]), sys.argv[2]))
