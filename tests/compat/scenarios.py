"""The compatibility scenarios: one script per behaviour, flown unchanged against quad-sitl and
against ArduCopter's own SITL through ``quad_sitl.testing``.

Each scenario returns what a ground station or a script would act on, coarse enough to be the
same on two different plants: modes, armed, texts said (and how often), landed state, system
status, heights rounded to the metre. ``tests/compat/table.py`` flies all of them against both
and records ArduCopter's results (``arducopter.json``) and the table in
``docs/compatibility.md``; ``tests/test_compat.py`` flies the quad-sitl half in CI and holds it
to ArduCopter's recorded results, except where ``DIFFERENCES`` says why it differs.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from quad_sitl.testing import Sitl, SitlError

M_ON_GROUND, M_IN_AIR = 1, 2  # MAV_LANDED_STATE
STANDBY, ACTIVE, CRITICAL = 3, 4, 5  # MAV_STATE
GCS_FAST = {"FS_GCS_TIMEOUT": 2}  # the shortest ArduCopter allows


@dataclass
class Scenario:
    name: str
    what: str  # one line for the table
    run: Callable[[Sitl], dict]
    params: dict = field(default_factory=dict)  # both vehicles
    arducopter_params: dict = field(default_factory=dict)  # ArduCopter only (AVOID_ENABLE...)
    quad_params: dict = field(default_factory=dict)  # quad-sitl only (its simulated pack)


SCENARIOS: dict[str, Scenario] = {}


def scenario(what: str, params=None, arducopter_params=None, quad_params=None, name=None):
    def register(fn):
        name_ = name or fn.__name__
        SCENARIOS[name_] = Scenario(name_, what, fn, params or {}, arducopter_params or {},
                                    quad_params or {})  # fmt: skip
        return fn

    return register


# --- what the scenarios share ------------------------------------------------------------------


def fly_up(v: Sitl, altitude: float = 5.0) -> None:
    """Ready, GUIDED, armed, taken off to ``altitude`` m and there."""
    v.wait_ready()
    v.set_mode("GUIDED")
    v.arm()
    if v.takeoff(altitude) != 0:
        raise SitlError(f"{v.kind}: takeoff refused; said {v.texts[-3:]}")
    v.wait_altitude(altitude - 0.5, altitude + 1.0, timeout=40)
    v.wait(2.0)


def count(v: Sitl, text: str, since: int = 0) -> int:
    return sum(1 for t in v.texts[since:] if t == text)


def said(v: Sitl, prefix: str, since: int = 0) -> bool:
    return any(t.startswith(prefix) for t in v.texts[since:])


def failsafe_texts(v: Sitl, since: int = 0) -> list[str]:
    """Every text of a failsafe (radio, GCS, battery) from ``since`` on, in order."""
    return [t for t in v.texts[since:] if ("Failsafe" in t or "Unavailable" in t
            or t.startswith("Trying ")) and not t.startswith("Mode ")]  # fmt: skip


def fence_texts(v: Sitl, since: int = 0) -> list[str]:
    """The fence's texts from ``since`` on: breaches, their clearing, manual recovery."""
    return [t for t in v.texts[since:] if ("fence" in t.lower() or "recovery" in t)
            and not t.startswith("Mode ")]  # fmt: skip


def watch(v: Sitl, seconds: float, wall: float = 0.0) -> dict:
    """Fly ``seconds`` (at least ``wall`` wall seconds): the modes seen in order and the
    greatest height."""
    modes, top = [v.mode], v.altitude
    end = v.sim_time + seconds

    def sample():
        nonlocal top
        if v.mode != modes[-1]:
            modes.append(v.mode)
        top = max(top, v.altitude)

    while v.sim_time < end:
        v._pump()
        sample()
    if wall:
        stop = time.monotonic() + wall
        while time.monotonic() < stop:
            v._pump()
            sample()
    return {"modes": modes, "top": top}


def wait_mode_change(v: Sitl, away_from: str, timeout: float = 60.0) -> str:
    v.wait_until(lambda: v.mode != away_from, timeout, f"a mode other than {away_from}")
    return v.mode


def lose_gcs(v: Sitl) -> None:
    """The ground station goes quiet: no heartbeat, no RC override."""
    v.heartbeats = False
    v._rc = None


def speed(v: Sitl) -> float:
    lp = v.last.get("LOCAL_POSITION_NED")
    return math.hypot(lp.vx, lp.vy) if lp else 0.0


def fly_far_mission(v: Sitl) -> None:
    """In AUTO at 5 m, on the way to a waypoint 200 m north."""
    wp, rel = 16, 3  # MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT
    o, far = v.ned_to_global(0, 0), v.ned_to_global(200, 0)
    v.wait_ready()
    v.upload_mission([(wp, 0, 0, 0, 0, 0, *o, 0), (wp, rel, 0, 0, 0, 0, *far, 5)])
    fly_up(v, 5.0)
    v.set_mode("AUTO")


def land_by_throttle(v: Sitl) -> None:
    fly_up(v, 5.0)
    v.rc(throttle=1500)
    v.set_mode("ALT_HOLD")
    v.rc(throttle=1100)  # down, well out of the dead band
    v.wait_until(lambda: v.altitude < 0.3, 40, "on the ground")
    v.wait_until(lambda: v.landed_state == M_ON_GROUND, 10, "landed")
    v.wait(1.0)


# --- flying ----------------------------------------------------------------------------------


@scenario("GUIDED takeoff to 5 m, then LAND: in the air, then disarmed on the ground")
def takeoff_and_land(v):
    fly_up(v, 5.0)
    out = {"landed_state_flying": v.landed_state, "status_flying": v.system_status}
    v.set_mode("LAND")
    v.wait_armed(False, timeout=60)
    v.wait(1.0)
    out.update(disarmed=not v.armed, said_disarming=said(v, "Disarming motors"),
               landed_state_after=v.landed_state, status_after=v.system_status)  # fmt: skip
    return out


@scenario("LOITER with the sticks centred holds position and height for 10 s")
def loiter_hold(v):
    fly_up(v, 5.0)
    v.rc(throttle=1500)
    v.set_mode("LOITER")
    v.wait(2.0)
    n0, e0 = v.position_ne()
    v.wait(10.0)
    n, e = v.position_ne()
    return {"mode": v.mode, "drift_under_1m": math.hypot(n - n0, e - e0) < 1.0,
            "height_m": round(v.altitude)}  # fmt: skip


@scenario("ALT_HOLD: the height is held at mid-stick and climbs with the throttle up")
def alt_hold(v):
    fly_up(v, 5.0)
    v.rc(throttle=1500)
    v.set_mode("ALT_HOLD")
    v.wait(5.0)
    held = abs(v.altitude - 5.0) < 0.7
    v.rc(throttle=1900)
    v.wait(3.0)
    climbed = v.altitude > 6.0
    v.rc(throttle=1500)
    return {"held_at_mid_stick": held, "climbs_with_throttle": climbed}


@scenario("BRAKE while flying at speed: stops within 10 m and holds")
def brake(v):
    fly_up(v, 5.0)
    v.goto_ned(60.0, 0.0, -5.0)
    v.wait_until(lambda: speed(v) > 3.0, 30, "at speed")
    n0, _ = v.position_ne()
    v.set_mode("BRAKE")
    v.wait(6.0)
    n, _ = v.position_ne()
    return {"mode": v.mode, "stopped": speed(v) < 0.3, "within_10m": n - n0 < 10.0}


@scenario("RTL from 15 m out: climbs to RTL_ALT, returns, lands and disarms",
          params={"RTL_ALT": 1000, "RTL_LOIT_TIME": 2000})  # fmt: skip
def rtl(v):
    fly_up(v, 5.0)
    v.goto_ned(15.0, 0.0, -5.0)
    v.wait_position(15.0, 0.0, 1.0, timeout=40)
    v.set_mode("RTL")
    seen = watch(v, 25.0)
    v.wait_armed(False, timeout=60)
    n, e = v.position_ne()
    return {"return_height_m": round(seen["top"]), "home_within_1_5m": math.hypot(n, e) < 1.5,
            "disarmed": not v.armed}  # fmt: skip


@scenario("AUTO: two waypoints, DO_JUMP back once, a waypoint, LAND: the items reached")
def auto_do_jump(v):
    wp, land, jump, rel = 16, 21, 177, 3  # MAV_CMD_NAV_WAYPOINT, _LAND, DO_JUMP; relative alt
    a, b, o = v.ned_to_global(10, 0), v.ned_to_global(10, 10), v.ned_to_global(0, 0)
    items = [(wp, 0, 0, 0, 0, 0, *o, 0), (wp, rel, 0, 0, 0, 0, *a, 5), (wp, rel, 0, 0, 0, 0, *b, 5),
             (jump, rel, 1, 1, 0, 0, 0, 0, 0), (wp, rel, 0, 0, 0, 0, *o, 5),
             (land, rel, 0, 0, 0, 0, *o, 0)]  # fmt: skip
    v.wait_ready()  # ArduCopter takes no mission before its storage is up
    ack = v.upload_mission(items)
    fly_up(v, 5.0)
    start = len(v.texts)
    reached = _reached_in_auto(v, timeout=150)
    return {"upload": ack, "reached": [s for s in reached if s != 5],
            "final_land_reported": 5 in reached, "disarmed": not v.armed, "mode": v.mode,
            "said_mission_complete": said(v, "Mission complete", start)}  # fmt: skip


# --- the six defects of issue 24 --------------------------------------------------------------


@scenario("Defect 1: landed by the throttle in ALT_HOLD: on the ground, and takes off again")
def landed_by_throttle(v):
    land_by_throttle(v)
    out = {"armed": v.armed, "landed_state": v.landed_state, "status": v.system_status}
    v.set_mode("GUIDED")
    out["takeoff_after_landing"] = v.takeoff(3.0)
    return out


@scenario("Defect 1: a radio loss after a landing by the throttle disarms, no RTL")
def radio_loss_after_landing(v):
    land_by_throttle(v)
    start = len(v.texts)
    v.radio_lost()
    seen = watch(v, 8.0, wall=3.0)
    return {"armed": v.armed, "texts": failsafe_texts(v, start),
            "took_off": seen["top"] > 1.0}  # fmt: skip


@scenario("Defect 2: ceiling breached (BRAKE) with the GCS lost (RTL): each acts once",
          params={"FS_GCS_ENABLE": 1, **GCS_FAST, "FS_OPTIONS": 0, "FENCE_TYPE": 1,
                  "FENCE_ALT_MAX": 10, "FENCE_ACTION": 4},
          arducopter_params={"AVOID_ENABLE": 0})  # fmt: skip
def two_failsafes(v):
    fly_up(v, 12.0)
    start = len(v.texts)
    v.set_param("FENCE_ENABLE", 1)
    v.wait_mode("BRAKE", timeout=10)
    lose_gcs(v)
    seen = watch(v, 40.0, wall=4.0)
    return {"modes": seen["modes"], "top_under_13m": seen["top"] < 13.0,
            "max_alt_breached": count(v, "Max Alt fence breached", start),
            "texts": failsafe_texts(v, start)}  # fmt: skip


@scenario("Defect 2: a report-only fence and a GCS failsafe letting the pilot fly: each said once",
          params={"FS_GCS_ENABLE": 1, **GCS_FAST, "FS_OPTIONS": 16, "FS_THR_ENABLE": 0,
                  "RC_OVERRIDE_TIME": -1, "FENCE_TYPE": 1, "FENCE_ALT_MAX": 10,
                  "FENCE_ACTION": 0},
          arducopter_params={"AVOID_ENABLE": 0})  # fmt: skip
def report_only_fence(v):
    fly_up(v, 12.0)
    v.rc(throttle=1500)
    v.set_mode("LOITER")
    v.wait(2.0)
    start = len(v.texts)
    v.set_param("FENCE_ENABLE", 1)
    lose_gcs(v)
    watch(v, 15.0, wall=5.0)
    return {"mode": v.mode, "max_alt_breached": count(v, "Max Alt fence breached", start),
            "texts": failsafe_texts(v, start)}  # fmt: skip


@scenario("Defect 3: RTL with FENCE_ALT_MAX 10 m and RTL_ALT 15 m returns below the ceiling",
          params={"FENCE_ENABLE": 1, "FENCE_TYPE": 1, "FENCE_ALT_MAX": 10, "FENCE_ACTION": 4,
                  "RTL_ALT": 1500},
          arducopter_params={"AVOID_ENABLE": 0})  # fmt: skip
def rtl_below_fence(v):
    fly_up(v, 5.0)
    v.goto_ned(20.0, 0.0, -5.0)
    v.wait_position(20.0, 0.0, 1.0, timeout=40)
    start = len(v.texts)
    v.set_mode("RTL")
    seen = watch(v, 30.0)
    v.wait_armed(False, timeout=60)
    return {"return_height_m": round(seen["top"]), "modes": seen["modes"],
            "breached": said(v, "Max Alt fence breached", start),
            "disarmed": not v.armed}  # fmt: skip


@scenario("Defect 4: armed in STABILIZE on the ground, the radio lost: disarms at once",
          params={"DISARM_DELAY": 0})  # fmt: skip
def radio_loss_on_ground(v):
    v.rc(throttle=1000)
    v.wait_ready()
    v.set_mode("STABILIZE")
    v.arm()
    v.wait(1.0)
    start = len(v.texts)
    v.radio_lost()
    watch(v, 6.0, wall=3.0)
    return {"armed": v.armed, "texts": failsafe_texts(v, start)}


@scenario("Defect 5: GCS lost in LOITER with FS_OPTIONS 16: said once, CRITICAL, cleared",
          params={"FS_GCS_ENABLE": 1, **GCS_FAST, "FS_OPTIONS": 16, "FS_THR_ENABLE": 0,
                  "RC_OVERRIDE_TIME": -1})  # fmt: skip
def gcs_pilot_control(v):
    fly_up(v, 5.0)
    v.rc(throttle=1500)
    v.set_mode("LOITER")
    v.wait(2.0)
    start = len(v.texts)
    lose_gcs(v)
    v.wait_text("GCS Failsafe", timeout=60, since=start)
    watch(v, 10.0, wall=3.0)
    out = {"mode": v.mode, "status_lost": v.system_status, "texts": failsafe_texts(v, start)}
    again = len(v.texts)
    v.heartbeats = True
    v.wait_text("GCS Failsafe Cleared", timeout=20, since=again)
    v.wait(2.0)
    out["status_back"] = v.system_status
    return out


@scenario("Defect 6: BATTERY_STATUS.charge_state through low (RTL) and critical (LAND)",
          params={"BATT_FS_LOW_ACT": 2, "BATT_FS_CRT_ACT": 1, "RTL_ALT": 1000,
                  "RTL_LOIT_TIME": 60000},
          quad_params={"SIM_BATT_CAP_AH": 3.3})  # fmt: skip
def battery_stages(v):
    states = []

    def track():
        b = v.last.get("BATTERY_STATUS")
        if b is not None and (not states or states[-1][0] != b.charge_state):
            states.append((b.charge_state, v.mode))
        return bool(states) and states[-1][0] == 3  # MAV_BATTERY_CHARGE_STATE_CRITICAL

    v.wait_until(lambda: v.last.get("BATTERY_STATUS") is not None, 10, "BATTERY_STATUS")
    fly_up(v, 5.0)
    track()
    # low 15 mAh from now and critical 40 mAh from now, whatever was drawn before
    used = v.last["BATTERY_STATUS"].current_consumed
    capacity = v.get_param("BATT_CAPACITY").param_value
    v.set_param("BATT_LOW_MAH", capacity - used - 15)
    v.set_param("BATT_CRT_MAH", capacity - used - 40)
    start = len(v.texts)
    v.wait_until(track, 120, "the battery critical")
    v.wait(2.0)
    track()
    return {"charge_states": [s for s, _ in states], "mode_at_low": [m for s, m in states
            if s == 2][:1], "mode_at_critical": v.mode,
            "texts": [re.sub(r" [\d.]+V used \d+ mAh$", "", t) for t in v.texts[start:]
                      if t.startswith("Battery")]}  # fmt: skip


# --- the GCS failsafe, each action and option -------------------------------------------------


def _gcs_action(n: int):
    @scenario(f"GCS lost in GUIDED with FS_GCS_ENABLE {n}: the mode it goes to",
              params={"FS_GCS_ENABLE": n, **GCS_FAST, "FS_OPTIONS": 0},
              name=f"gcs_action_{n}")  # fmt: skip
    def run(v):
        fly_up(v, 5.0)
        start = len(v.texts)
        lose_gcs(v)
        mode = wait_mode_change(v, "GUIDED")
        v.wait(3.0)
        return {"mode": mode, "mode_after_3s": v.mode, "texts": failsafe_texts(v, start)}

    return run


for _n in range(1, 8):
    _gcs_action(_n)


@scenario("GCS lost in AUTO with FS_OPTIONS 2: the mission goes on",
          params={"FS_GCS_ENABLE": 1, **GCS_FAST, "FS_OPTIONS": 2})  # fmt: skip
def gcs_option_auto(v):
    fly_far_mission(v)
    start = len(v.texts)
    lose_gcs(v)
    v.wait_text("GCS Failsafe", timeout=60, since=start)
    v.wait(2.0)
    return {"mode": v.mode, "texts": failsafe_texts(v, start)}


@scenario("GCS lost while landing with FS_OPTIONS 8: the landing goes on",
          params={"FS_GCS_ENABLE": 1, **GCS_FAST, "FS_OPTIONS": 8,
                  "LAND_SPEED": 30, "WPNAV_SPEED_DN": 50})  # fmt: skip
def gcs_option_landing(v):
    fly_up(v, 20.0)
    v.set_mode("LAND")
    start = len(v.texts)
    lose_gcs(v)
    v.wait_text("GCS Failsafe", timeout=30, since=start)
    mode = v.mode
    v.wait_armed(False, timeout=90)
    return {"mode": mode, "texts": failsafe_texts(v, start), "disarmed": not v.armed}


# --- the radio failsafe --------------------------------------------------------------------------


@scenario("Radio lost in LOITER in the air: RTL")
def radio_loss_in_air(v):
    fly_up(v, 5.0)
    v.rc(throttle=1500)
    v.set_mode("LOITER")
    v.wait(2.0)
    start = len(v.texts)
    v.radio_lost()
    mode = wait_mode_change(v, "LOITER", timeout=20)
    return {"mode": mode, "texts": failsafe_texts(v, start)}


@scenario("Radio lost in GUIDED with FS_OPTIONS 4: GUIDED goes on",
          params={"FS_OPTIONS": 4})  # fmt: skip
def radio_option_guided(v):
    fly_up(v, 5.0)
    v.rc(throttle=1500)
    return _radio_lost_flying(v)


def _radio_lost_flying(v) -> dict:
    """The radio lost 2 s after the sticks came: the mode 3 s after its text, and the texts."""
    v.wait(2.0)
    start = len(v.texts)
    v.radio_lost()
    v.wait_text("Radio Failsafe", timeout=20, since=start)
    v.wait(3.0)
    return {"mode": v.mode, "texts": failsafe_texts(v, start)}


@scenario("Radio lost in AUTO with FS_OPTIONS 1: the mission goes on",
          params={"FS_OPTIONS": 1})  # fmt: skip
def radio_option_auto(v):
    fly_far_mission(v)
    v.rc(throttle=1500)
    return _radio_lost_flying(v)


# --- fences --------------------------------------------------------------------------------------


@scenario("The altitude fence (FENCE_ALT_MAX 10 m, action RTL), climbed through in ALT_HOLD",
          params={"FENCE_ENABLE": 1, "FENCE_TYPE": 1, "FENCE_ALT_MAX": 10, "FENCE_ACTION": 1,
                  "RTL_ALT": 500},
          arducopter_params={"AVOID_ENABLE": 0})  # fmt: skip
def fence_altitude(v):
    fly_up(v, 5.0)
    v.rc(throttle=1500)
    v.set_mode("ALT_HOLD")
    start = len(v.texts)
    v.rc(throttle=1900)
    mode = wait_mode_change(v, "ALT_HOLD", timeout=30)
    v.rc(throttle=1500)
    v.wait(1.0)  # the text may come after the HEARTBEAT of the new mode
    return {"mode": mode, "texts": fence_texts(v, start)}


@scenario("The circle fence (FENCE_RADIUS 30 m, action RTL), flown through in LOITER",
          params={"FENCE_ENABLE": 1, "FENCE_TYPE": 2, "FENCE_RADIUS": 30, "FENCE_ACTION": 1},
          arducopter_params={"AVOID_ENABLE": 0})  # fmt: skip
def fence_circle(v):
    fly_up(v, 5.0)
    v.rc(throttle=1500)
    v.set_mode("LOITER")
    start = len(v.texts)
    v.rc(throttle=1500, pitch=1100)  # forward: north
    mode = wait_mode_change(v, "LOITER", timeout=60)
    v.rc(throttle=1500)
    v.wait(1.0)
    return {"mode": mode, "texts": fence_texts(v, start)}


# --- the ground ----------------------------------------------------------------------------------


@scenario("DISARM_DELAY 3: armed in GUIDED on the ground, never taken off: disarmed after 3 s",
          params={"DISARM_DELAY": 3})  # fmt: skip
def disarm_delay(v):
    v.wait_ready()
    v.set_mode("GUIDED")
    v.arm()
    armed_at = v.sim_time
    v.wait_armed(False, timeout=20)
    return {"disarmed_after_s": round(v.sim_time - armed_at)}


@scenario("PILOT_TKOFF_ALT 300: throttle raised in LOITER takes off to 3 m",
          params={"PILOT_TKOFF_ALT": 300})  # fmt: skip
def pilot_takeoff_alt(v):
    v.rc(throttle=1000)
    v.wait_ready()
    v.set_mode("LOITER")
    v.arm()
    v.rc(throttle=1800)
    v.wait_until(lambda: v.altitude > 0.5, 10, "off the ground")
    v.rc(throttle=1500)
    v.wait(10.0)
    return {"height_m": round(v.altitude), "landed_state": v.landed_state}


@scenario("Parameters: set, read back, reboot, read again (value and wire type)")
def param_round_trip(v):
    v.wait_ready()
    names = {"RTL_ALT": 2000, "WPNAV_SPEED": 750, "FS_GCS_ENABLE": 1, "FENCE_ALT_MAX": 50}
    out = {}
    for name, value in names.items():
        v.get_param(name)
        echo = v.set_param(name, value)
        out[name] = [echo.param_value, echo.param_type]
    v.reboot()
    for name in names:
        m = v.get_param(name)
        out[name] += [m.param_value, m.param_type]
    return out


# --- issue 25: missions, GUIDED and parameters ------------------------------------------------

WP, LAND, JUMP, YAW, REL, MISSION_FRAME = 16, 21, 177, 115, 3, 2


def _reached_in_auto(v: Sitl, timeout: float = 200.0, during=None) -> list[int]:
    """Switch to AUTO and collect MISSION_ITEM_REACHED until disarmed; ``during(v, reached)``
    runs each message."""
    reached: list[int] = []
    v.set_mode("AUTO")
    end = v.sim_time + timeout
    after = None  # the landing's own report may come just after the disarm: 2 s more
    while (v.armed or after is None or v.sim_time < after) and v.sim_time < end:
        if not v.armed and after is None:
            after = v.sim_time + 2.0
        msg = v._pump()
        is_reached = msg is not None and msg.get_type() == "MISSION_ITEM_REACHED"
        if is_reached and (not reached or reached[-1] != msg.seq):
            reached.append(msg.seq)
        if during is not None:
            during(v, reached)
    return reached


@scenario("Item 1: DO_SET_HOME by COMMAND_LONG with an AMSL altitude (584 m, the ground)")
def set_home_amsl(v):
    v.wait_ready()
    lat, lon = v.ned_to_global(10.0, 0.0)
    result = v.command(179, 0, 0, 0, 0, lat, lon, 584.0)
    v.command(512, 242)  # MAV_CMD_REQUEST_MESSAGE: HOME_POSITION
    home = v.wait_message("HOME_POSITION", timeout=5)
    return {"result": result, "home_amsl_m": round(home.altitude / 1000.0)}


@scenario("Item 2: a partial write of one item while AUTO flies a DO_JUMP loop")
def partial_write_in_auto(v):
    a, b, o = v.ned_to_global(10, 0), v.ned_to_global(10, 10), v.ned_to_global(0, 0)
    v.wait_ready()
    v.upload_mission([(WP, 0, 0, 0, 0, 0, *o, 0), (WP, REL, 0, 0, 0, 0, *a, 5),
                      (WP, REL, 0, 0, 0, 0, *b, 5), (JUMP, MISSION_FRAME, 1, 1, 0, 0, 0, 0, 0),
                      (LAND, REL, 0, 0, 0, 0, *o, 0)])  # fmt: skip
    fly_up(v, 5.0)
    acks = []

    def rewrite(v, reached):
        if not acks and reached.count(1) == 2:  # the jump taken once: item 2, 2 m further
            lat, lon = v.ned_to_global(10, 12)
            acks.append(v.upload_mission([(WP, REL, 0, 0, 0, 0, lat, lon, 5)], first=2))

    reached = _reached_in_auto(v, during=rewrite)
    return {"ack": acks, "reached": [s for s in reached if s != 4],
            "final_land_reported": 4 in reached}  # fmt: skip


@scenario("Item 3: degenerate fences (2 vertices; a count that does not match) are refused")
def degenerate_fence(v):
    v.wait_ready()
    p = [v.ned_to_global(n, e) for n, e in ((-50, -50), (-50, 50), (50, 50), (50, -50))]
    two = v.upload_mission([(5001, 0, 2, 0, 0, 0, *p[0], 0), (5001, 0, 2, 0, 0, 0, *p[1], 0)],
                           kind=1)  # fmt: skip
    short = v.upload_mission([(5001, 0, 4, 0, 0, 0, *q, 0) for q in p[:3]], kind=1)
    square = v.upload_mission([(5001, 0, 4, 0, 0, 0, *q, 0) for q in p], kind=1)
    return {"two_vertices": two, "count_mismatch": short, "square": square}


@scenario("Item 4: a CONDITION_YAW right after a finished DO_JUMP is flown")
def do_after_jump(v):
    a, b, o = v.ned_to_global(10, 0), v.ned_to_global(10, 10), v.ned_to_global(0, 0)
    v.wait_ready()
    v.upload_mission([(WP, 0, 0, 0, 0, 0, *o, 0), (WP, REL, 0, 0, 0, 0, *a, 5),
                      (WP, REL, 0, 0, 0, 0, *b, 5), (JUMP, MISSION_FRAME, 1, 1, 0, 0, 0, 0, 0),
                      (YAW, MISSION_FRAME, 90, 0, 0, 0, 0, 0, 0),
                      (LAND, REL, 0, 0, 0, 0, *b, 0)])  # fmt: skip
    fly_up(v, 5.0)
    headings = []

    def heading(v, reached):
        hud = v.last.get("VFR_HUD")
        if hud is not None and v.altitude < 1.0:
            headings.append(hud.heading)

    reached = _reached_in_auto(v, during=heading)
    last = round(headings[-1], -1) % 360 if headings else None
    return {"reached": [s for s in reached if s != 5], "final_land_reported": 5 in reached,
            "heading_landing_10deg": last}  # fmt: skip


@scenario("Item 5: a mission item in MAV_FRAME_LOCAL_NED is UNSUPPORTED_FRAME")
def local_ned_item(v):
    v.wait_ready()
    o = v.ned_to_global(0, 0)
    return {"ack": v.upload_mission([(WP, 0, 0, 0, 0, 0, *o, 0), (WP, 1, 0, 0, 0, 0, 0, 0, 5)])}


@scenario("Item 6: NAV_TAKEOFF with yaw NaN, then its retry with confirmation 1")
def takeoff_retry_nan(v):
    v.wait_ready()
    v.set_mode("GUIDED")
    v.arm()
    first = v.command(22, 0, 0, 0, math.nan, 0, 0, 5.0)
    retry = v.command(22, 0, 0, 0, math.nan, 0, 0, 5.0, confirmation=1)
    return {"first": first, "retry": retry}


@scenario("Item 7: an acceleration setpoint (afx -1 m/s²) streamed at 5 Hz for 5 s")
def acceleration_setpoint(v):
    fly_up(v, 10.0)
    end = v.sim_time + 5.0
    while v.sim_time < end:
        v.master.mav.set_position_target_local_ned_send(
            0, v.system, 1, 1, 0x0C3F, 0, 0, 0, 0, 0, 0, -1.0, 0, 0, 0, 0)  # fmt: skip
        v.wait(0.2)
    lp = v.last["LOCAL_POSITION_NED"]
    return {"vx_after_5s": round(lp.vx)}


@scenario("Item 8: a 40 m diagonal GUIDED move with WPNAV_SPEED 10 m/s: the peak speed")
def diagonal_speed(v):
    fly_up(v, 10.0)
    v.goto_ned(28.3, 28.3, -10.0)
    top = 0.0
    end = v.sim_time + 15.0
    while v.sim_time < end:
        v._pump()
        top = max(top, speed(v))
    return {"over_the_limit_by_10pct": top > 11.0}


@scenario("Item 9: CONDITION_YAW 90° at 10°/s in GUIDED: the heading after 4.5 s")
def condition_yaw_rate(v):
    fly_up(v, 5.0)
    result = v.command(115, 90, 10, 1, 0)
    v.wait(4.5)
    midway = v.last["VFR_HUD"].heading
    v.wait(8.0)
    return {"result": result, "turning_at_the_rate": 20 <= midway <= 60,
            "there_after_12s": abs(v.last["VFR_HUD"].heading - 90) <= 3}  # fmt: skip


@scenario("Item 9: DO_CHANGE_SPEED climb (type 2) 1 m/s in GUIDED, then a climb of 20 m")
def change_climb_speed(v):
    fly_up(v, 5.0)
    result = v.command(178, 2, 1.0, -1, 0)
    v.goto_ned(0, 0, -25.0)
    v.wait(10.0)
    return {"result": result, "climb_rate_m_s": round(-v.last["LOCAL_POSITION_NED"].vz, 1)}
