"""The land detector and the failsafe events (autopilot/land_detector.py, autopilot/failsafe.py).

The first part holds the detector to its rules on made-up signals. The rest flies the vehicle
through the in-memory MAVLink harness, one test per defect of issue 24, each of which failed
on the code before the detector and the event module: a landed vehicle counted as flying, two
failsafes fought, RTL flew through the fence ceiling, a radio loss on the ground did nothing,
the GCS failsafe that lets the pilot keep control repeated itself and never cleared, and
BATTERY_STATUS.charge_state stayed UNDEFINED.
"""

import itertools
import math

import pytest
from quad_sitl.autopilot.failsafe import fence_names
from quad_sitl.autopilot.fence import ALT_MAX, CIRCLE, POLYGON
from quad_sitl.autopilot.land_detector import MAYBE_S, TRIGGER_S, LandDetector

from tests.mavlink_harness import Harness, M
from tests.test_pilot import hold  # the sticks at 10 Hz, as MAVProxy's rc module

STABILIZE, ALT_HOLD, GUIDED, LOITER, RTL, LAND, BRAKE = 0, 2, 4, 5, 6, 9, 17
DT = 0.02  # s, the mode rate the detector runs at

# --- the detector alone ----------------------------------------------------------------------


def _feed(d, seconds, v=(0.0, 0.0, 0.0), thrust=0.0, lean=0.0, armed=True):
    """Call the detector at the mode rate; returns the times [s] at which it completed."""
    done = []
    for i in range(round(seconds / DT)):
        if d.update(DT, armed, v, thrust, 0.5, 10.0, lean):
            done.append((i + 1) * DT)
    return done


def test_a_landing_completes_after_a_second_at_the_floor_and_maybe_after_a_fifth():
    d = LandDetector()
    d.takeoff()
    _feed(d, MAYBE_S - DT)
    assert not d.maybe_landed and not d.land_complete
    _feed(d, 2 * DT)
    assert d.maybe_landed and not d.land_complete
    d.takeoff()
    assert _feed(d, 2.0) == [pytest.approx(TRIGGER_S)]  # once, at one second
    assert d.land_complete


@pytest.mark.parametrize(
    "signal",
    [
        {"thrust": 0.8},  # the collective above its floor: holding itself up
        {"v": (0.0, 0.0, -1.2)},  # descending faster than 1 m/s
        {"lean": math.radians(20)},  # a large lean asked
    ],
)
def test_no_landing_while_any_sign_of_flight_holds(signal):
    d = LandDetector()
    d.takeoff()
    assert _feed(d, 3.0, **signal) == []
    assert not d.land_complete and not d.maybe_landed


def test_an_acceleration_restarts_the_timer():
    d = LandDetector()
    d.takeoff()
    _feed(d, 0.8)
    for i in range(1, 11):  # 5 m/s² for 0.2 s (a shove), through the 1 Hz filter
        assert not d.update(DT, True, (0.1 * i, 0.0, 0.0), 0.0, 0.5, 10.0, 0.0)
    assert not d.maybe_landed
    # at rest at 1 m/s: the filter falls below 1 m/s² after about 0.2 s, then a full second
    done = _feed(d, 3.0, v=(1.0, 0.0, 0.0))
    assert len(done) == 1 and done[0] > TRIGGER_S + 0.15


def test_disarmed_is_landed():
    d = LandDetector()
    d.takeoff()
    _feed(d, 0.1, thrust=5.0, armed=False)
    assert d.land_complete and d.maybe_landed


def test_fence_names_read_as_ardupilots():
    assert fence_names(ALT_MAX) == "Max Alt fence"
    assert fence_names(ALT_MAX | CIRCLE) == "Max Alt and Circle fences"
    assert fence_names(ALT_MAX | CIRCLE | POLYGON) == "Max Alt, Circle and Polygon fences"


# --- flown over MAVLink ----------------------------------------------------------------------


def gcs_heartbeat(h):
    h.send(h.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))


def with_heartbeats(h, seconds):
    """Fly ``seconds`` with the ground station heartbeating once a second."""
    msgs = []
    for _ in range(round(seconds)):
        gcs_heartbeat(h)
        msgs += h.run(1.0)
    return msgs


def last(msgs, kind):
    return [m for m in msgs if m.get_type() == kind][-1]


def run_watching(h, seconds, step=0.1):
    """Fly ``seconds``; returns (every message, the altitudes, the modes) sampled each ``step``."""
    msgs, alts, modes = [], [], []
    for _ in range(round(seconds / step)):
        msgs += h.run(step)
        alts.append(h.fc.state[2])
        modes.append(h.fc.mode.value)
    return msgs, alts, modes


def test_a_landing_by_the_throttle_is_a_landing_and_a_radio_loss_there_disarms():
    """Defect 1: landed by the throttle in ALT_HOLD, the vehicle reported IN_AIR, refused
    NAV_TAKEOFF, and a radio loss switched it to RTL, which took off to 15 m."""
    h = Harness()
    h.take_off(6.0)
    assert h.command(176, 1, ALT_HOLD)[0].result == 0
    hold(h, 6.0, throttle=1100)  # well below the dead band: down at PILOT_SPEED_DN
    msgs = hold(h, 2.5, throttle=1100)
    assert h.fc.state[2] < 0.05 and h.fc.armed
    ext = last(msgs, "EXTENDED_SYS_STATE")
    assert ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    assert last(msgs, "HEARTBEAT").system_status == M.MAV_STATE_STANDBY
    h.received()
    msgs, alts, modes = run_watching(h, 3.0)  # the sticks stop: RC_FS_TIMEOUT 1 s
    assert not h.fc.armed
    assert "Radio Failsafe - Disarming" in h.texts(msgs)
    assert RTL not in modes and max(alts) < 0.05


def test_a_landed_vehicle_takes_off_again_in_guided():
    """Defect 1 continued: descended onto the ground in GUIDED by a velocity setpoint, the
    vehicle is landed, and NAV_TAKEOFF is accepted, not "already flying"."""
    h = Harness({"DISARM_DELAY": 0})
    h.take_off(3.0)
    for _ in range(80):  # 8 s down at 1 m/s (NED +z), renewed at 10 Hz
        h.send(h.mav.set_position_target_local_ned_encode(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DC7, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0))  # fmt: skip
        h.run(0.1)
    msgs = h.run(1.5)
    assert h.fc.armed and not h.fc.flying
    assert last(msgs, "EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
    ack = h.command(22, 0, 0, 0, 0, 0, 0, 4.0)[0]
    assert ack.result == M.MAV_RESULT_ACCEPTED
    h.run(6.0)
    assert h.fc.state[2] == pytest.approx(4.0, abs=0.3)


def test_disarm_delay_counts_from_the_landing_in_loiter():
    h = Harness({"DISARM_DELAY": 3})
    h.take_off(4.0)
    assert h.command(176, 1, LOITER)[0].result == 0
    hold(h, 8.0, throttle=1000)  # down, then resting on the ground with the throttle at zero
    assert not h.fc.armed
    assert h.fc.last_disarm == "DISARM_DELAY"


def _fence_ceiling_breached_with_the_gcs_lost(action):
    # FS_OPTIONS 0: BRAKE is not an autopilot mode, so the default (16) would let it carry on
    h = Harness({"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2, "FS_OPTIONS": 0, "FENCE_TYPE": 1,
                 "FENCE_ALT_MAX": 10, "FENCE_ACTION": action})  # fmt: skip
    gcs_heartbeat(h)
    h.take_off(12.0, settle=0.0)  # the fence is still off: up to 12 m
    with_heartbeats(h, 10.0)
    h.send(h.mav.param_set_encode(1, 1, b"FENCE_ENABLE", 1, M.MAV_PARAM_TYPE_INT8))
    h.received()
    return h, run_watching(h, 40.0)  # no heartbeat after the first: lost after 2 s


def test_two_failsafes_act_once_each_and_never_climb():
    """Defect 2: with the GCS lost (RTL) and the ceiling breached (BRAKE), the mode flipped
    RTL <-> BRAKE every 0.1 s and each RTL entry climbed on: 182 m after 46 s."""
    h, (msgs, alts, modes) = _fence_ceiling_breached_with_the_gcs_lost(4)
    texts = h.texts(msgs)
    assert texts.count("Max Alt fence breached") == 1
    assert texts.count("GCS Failsafe") == 1
    switches = sum(1 for a, b in itertools.pairwise(modes) if a != b)
    assert switches <= 3, modes
    assert modes[-1] in (RTL, LAND) and BRAKE in modes
    assert max(alts) < 12.8


def test_a_report_only_fence_and_a_continuing_gcs_failsafe_each_speak_once():
    """Defect 2, the texts: "Fence breach" was queued 50 times a second and the GCS
    failsafe's text was repeated every check."""
    h = Harness({"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2, "FS_OPTIONS": 16, "FENCE_TYPE": 1,
                 "FENCE_ALT_MAX": 10, "FENCE_ACTION": 0})  # fmt: skip
    gcs_heartbeat(h)
    h.take_off(12.0, settle=0.0)
    with_heartbeats(h, 10.0)
    assert h.command(176, 1, LOITER)[0].result == 0
    h.send(h.mav.param_set_encode(1, 1, b"FENCE_ENABLE", 1, M.MAV_PARAM_TYPE_INT8))
    msgs = h.run(10.0)
    texts = h.texts(msgs)
    assert texts.count("Max Alt fence breached") == 1
    assert texts.count("GCS Failsafe - Continuing Pilot Control") == 1
    assert h.fc.mode.value == LOITER


def test_rtl_returns_below_the_fence_ceiling():
    """Defect 3: with FENCE_ALT_MAX 10 m and RTL_ALT 15 m the return was flown at 15 m,
    through the ceiling; ArduCopter returns at the ceiling less FENCE_MARGIN (8 m)."""
    h = Harness({"FENCE_ENABLE": 1, "FENCE_TYPE": 1, "FENCE_ALT_MAX": 10,
                 "FENCE_ACTION": 4, "RTL_ALT": 1500})  # fmt: skip
    h.take_off(5.0)
    lat, lon = h.vehicle.home.geodetic(20.0, 0.0, 0.0)[:2]
    h.send(h.mav.set_position_target_global_int_encode(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0x0DF8,
        round(lat * 1e7), round(lon * 1e7), 5.0, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    h.run(12.0)
    assert h.command(176, 1, RTL)[0].result == 0
    msgs, alts, modes = run_watching(h, 40.0)
    assert BRAKE not in modes
    assert "Max Alt fence breached" not in h.texts(msgs)
    assert max(alts) == pytest.approx(8.0, abs=0.3)
    assert not h.fc.armed and math.hypot(*h.fc.state[:2]) < 1.0


def test_a_radio_loss_on_the_ground_disarms_at_once():
    """Defect 4: armed in STABILIZE on the ground with DISARM_DELAY 0, the overrides
    stopped: still armed 15 s later, no text."""
    h = Harness({"DISARM_DELAY": 0, "FLTMODE6": STABILIZE})
    hold(h, 0.3, ch5=1900, throttle=1000)
    assert h.fc.mode.value == STABILIZE
    assert h.command(400, 1)[0].result == M.MAV_RESULT_ACCEPTED
    hold(h, 0.5, ch5=1900, throttle=1000)
    h.received()
    msgs = h.run(1.6)  # RC_FS_TIMEOUT 1 s, and the next check
    assert not h.fc.armed
    assert "Radio Failsafe - Disarming" in h.texts(msgs)


def test_the_gcs_failsafe_that_leaves_the_pilot_flying_says_so_once_and_clears():
    """Defect 5: the text was not ArduCopter's, repeated once a second, HEARTBEAT stayed
    STANDBY, and no "GCS Failsafe Cleared" came back."""
    h = Harness({"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2, "FS_OPTIONS": 16})
    h.take_off(5.0)
    assert h.command(176, 1, LOITER)[0].result == 0
    gcs_heartbeat(h)
    h.received()
    msgs = h.run(10.0)
    texts = h.texts(msgs)
    assert texts.count("GCS Failsafe - Continuing Pilot Control") == 1
    assert h.fc.mode.value == LOITER
    assert last(msgs, "HEARTBEAT").system_status == M.MAV_STATE_CRITICAL
    gcs_heartbeat(h)
    msgs = h.run(1.2)
    assert "GCS Failsafe Cleared" in h.texts(msgs)
    assert last(msgs, "HEARTBEAT").system_status == M.MAV_STATE_ACTIVE


def test_charge_state_follows_the_battery_failsafe_and_critical_lands():
    """Defect 6: BATTERY_STATUS.charge_state was always UNDEFINED. Also the precedence: low
    returns (RTL), critical lands, and a GCS failsafe after it keeps landing."""
    h = Harness({"SIM_BATT_CAP_AH": 0.06, "BATT_CAPACITY": 60, "BATT_LOW_MAH": 30,
                 "BATT_CRT_MAH": 20, "BATT_FS_LOW_ACT": 2, "BATT_FS_CRT_ACT": 1,
                 "FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2, "RTL_LOIT_TIME": 60000})  # fmt: skip
    msgs = h.run(1.2)
    assert last(msgs, "BATTERY_STATUS").charge_state == M.MAV_BATTERY_CHARGE_STATE_OK
    h.take_off(10.0, settle=3.0)
    seen, modes = {}, []
    for _ in range(20):
        gcs_heartbeat(h)
        msgs = h.run(1.0)
        state = last(msgs, "BATTERY_STATUS").charge_state
        seen.setdefault(state, h.fc.mode.value)
        modes.append(h.fc.mode.value)
        if state == M.MAV_BATTERY_CHARGE_STATE_CRITICAL:
            break
    assert list(seen) == [M.MAV_BATTERY_CHARGE_STATE_OK, M.MAV_BATTERY_CHARGE_STATE_LOW,
                          M.MAV_BATTERY_CHARGE_STATE_CRITICAL]  # fmt: skip
    assert RTL in modes
    assert h.fc.mode.value == LAND
    h.received()
    msgs = h.run(3.0)  # the ground station is lost now too: the landing goes on
    assert "GCS + Battery Failsafe - Continuing Landing" in h.texts(msgs)
    assert h.fc.mode.value == LAND


def test_a_mode_chosen_during_a_failsafe_stands():
    h = Harness({"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2})
    h.take_off(5.0)
    gcs_heartbeat(h)
    h.run(3.0)
    assert h.fc.mode.value == RTL
    assert h.command(176, 1, LOITER)[0].result == 0  # the link is still lost
    msgs, _, modes = run_watching(h, 5.0)
    assert set(modes) == {LOITER}
    assert h.texts(msgs).count("GCS Failsafe") == 0
