"""A pilot's sticks over MAVLink: RC_CHANNELS_OVERRIDE and MANUAL_CONTROL, the manual modes,
the mode switch, and what happens when the input stops."""

import math

import pytest

from tests.mavlink_harness import Harness, M

STABILIZE, ALT_HOLD, AUTO, GUIDED, LOITER, RTL, LAND, POSHOLD = 0, 2, 3, 4, 5, 6, 9, 16
IGNORE = 65535


def rc(h, roll=1500, pitch=1500, throttle=1500, yaw=1500, ch5=IGNORE, sysid=255):
    chans = [roll, pitch, throttle, yaw, ch5, IGNORE, IGNORE, IGNORE] + [0] * 10
    other = M.MAVLink(None, srcSystem=sysid, srcComponent=190)
    h.send_bytes(other.rc_channels_override_encode(1, 1, *chans).pack(other))


def manual(h, x=0, y=0, z=500, r=0, target=1):
    h.send(h.mav.manual_control_encode(target, x, y, z, r, 0))


def hold(h, seconds, **sticks):
    """Hold the sticks for ``seconds``, sent at 10 Hz as MAVProxy's rc module sends them."""
    msgs = []
    for _ in range(round(seconds / 0.1)):
        rc(h, **sticks)
        msgs += h.run(0.1)
    return msgs


def test_the_mode_switch_picks_fltmode_by_pwm_band():
    h = Harness()  # FLTMODE1..6: 7, 9, 6, 3, 5, 0 (ArduPilot SITL's)
    seen = []
    for pwm in (1000, 1300, 1400, 1550, 1700, 1900):
        rc(h, ch5=pwm)
        msgs = h.run(0.05)
        seen.append((h.fc.mode.value, h.texts(msgs)))
    assert [mode for mode, _ in seen] == [LOITER, LAND, RTL, RTL, LOITER, STABILIZE]
    assert "not available" in seen[0][1][0]  # CIRCLE (7) is not flown here: said, mode kept
    assert "mission is empty" in seen[3][1][0]  # AUTO refused without a mission
    rc(h, ch5=1905)
    h.run(0.05)
    h.command(176, 1, LOITER)  # a GCS mode change holds while the switch stays where it is
    h.run(0.5)
    assert h.fc.mode.value == LOITER


def test_stabilize_takes_off_by_throttle_and_leans_with_the_stick():
    h = Harness({"FLTMODE6": STABILIZE})
    hold(h, 0.2, ch5=1900, throttle=1000)
    assert h.fc.mode.value == STABILIZE
    assert h.command(400, 1)[0].result == M.MAV_RESULT_ACCEPTED
    hold(h, 3.0, throttle=1700)
    assert h.fc.state[2] > 1.0 and h.fc.flying
    hold(h, 1.0, throttle=1500, roll=2000)  # full right
    phi = h.fc.state[3]
    angle_max = h.fc.params["ANGLE_MAX"] / 100.0
    assert math.degrees(phi) == pytest.approx(angle_max, abs=2.0)  # roll right is +phi


def test_alt_hold_climbs_with_throttle_and_holds_in_the_dead_band():
    h = Harness()
    h.take_off(10.0)
    assert h.command(176, 1, ALT_HOLD)[0].result == M.MAV_RESULT_ACCEPTED
    hold(h, 3.0, throttle=2000)  # full up: PILOT_SPEED_UP 250 cm/s
    assert h.fc.state[8] == pytest.approx(2.5, abs=0.2)
    hold(h, 3.0, throttle=1540)  # inside THR_DZ: hold
    z = h.fc.state[2]
    hold(h, 3.0, throttle=1460)
    assert h.fc.state[2] == pytest.approx(z, abs=0.15)
    hold(h, 2.0, throttle=1500, pitch=1000)  # forward stick: nose down, north
    assert h.fc.state[4] > 0.3 and h.fc.state[6] > 1.0  # +theta is nose down (paper's NWU)


def test_loiter_flies_by_stick_and_brakes_when_released():
    h = Harness()
    h.take_off(10.0)
    assert h.command(176, 1, LOITER)[0].result == M.MAV_RESULT_ACCEPTED
    hold(h, 4.0, roll=2000)  # right: east
    ve = -h.fc.state[7]
    assert ve > 3.0
    hold(h, 10.0)  # centred: LOIT_BRK_DELAY, then brake at LOIT_BRK_ACCEL
    assert math.hypot(h.fc.state[6], h.fc.state[7]) < 0.1


def test_override_from_another_system_is_ignored_and_said():
    h = Harness()
    h.received()
    rc(h, ch5=1900, sysid=42)
    msgs = h.run(0.1)
    assert h.fc.mode.value != STABILIZE
    assert any("SYSID_MYGCS" in t for t in h.texts(msgs))
    assert h.vehicle.counters["rejected_pilot"] == 1


def test_release_values_and_rc_override_time():
    h = Harness()
    rc(h, throttle=1300)
    assert h.fc.pilot.channels[2] == 1300
    rc(h, throttle=IGNORE, roll=1600)  # 65535 leaves channel 3 as it is
    assert h.fc.pilot.channels[2] == 1300 and h.fc.pilot.channels[0] == 1600
    rc(h, throttle=0)  # 0 releases it
    assert h.fc.pilot.channels[2] is None
    rc(h, roll=1400)
    h.run(3.5)  # RC_OVERRIDE_TIME (3 s) without renewal: released
    assert not h.fc.pilot.active


def test_manual_control_maps_axes_and_drops_negative_throttle():
    h = Harness()
    manual(h, x=1000, y=-500, z=750, r=250)
    p = h.fc.params
    ch = h.fc.pilot.channels
    assert ch[p["RCMAP_PITCH"] - 1] == 1000  # forward stick: low PWM
    assert ch[p["RCMAP_ROLL"] - 1] == 1250
    assert ch[p["RCMAP_THROTTLE"] - 1] == 1750
    assert ch[p["RCMAP_YAW"] - 1] == 1625
    h.received()
    manual(h, z=-1)
    assert any("z -1 < 0" in t for t in h.texts())
    assert ch[p["RCMAP_THROTTLE"] - 1] == 1750  # unchanged
    manual(h, x=100, target=9)  # another system's
    assert h.fc.pilot.channels[p["RCMAP_PITCH"] - 1] == 1000


def test_pilot_input_counts_as_the_ground_stations_heartbeat():
    h = Harness({"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2})
    h.take_off(10.0)
    h.send(h.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    h.command(176, 1, ALT_HOLD)
    hold(h, 6.0)  # only sticks, no heartbeat: no GCS failsafe
    assert h.fc.mode.value == ALT_HOLD
    h.run(3.0)  # both stop: GCS failsafe and (RC_FS_TIMEOUT) the radio's
    assert h.fc.mode.value in (RTL, LAND)


def test_radio_failsafe_when_sticks_stop_while_flying_a_pilot_mode():
    h = Harness()
    h.take_off(10.0)
    h.command(176, 1, LOITER)
    hold(h, 1.0)
    h.received()
    msgs = h.run(1.5)  # RC_FS_TIMEOUT 1 s
    assert any("Radio Failsafe" in t for t in h.texts(msgs))
    assert h.fc.mode.value == RTL
    assert any("Radio Failsafe Cleared" in t for t in h.texts(hold(h, 0.3)))


def test_throttle_below_fs_thr_value_is_a_radio_failsafe():
    h = Harness()
    h.take_off(10.0)
    h.command(176, 1, ALT_HOLD)
    hold(h, 1.0)
    hold(h, 0.3, throttle=900)  # below FS_THR_VALUE (975)
    assert h.fc.mode.value == RTL


def test_one_channel_alone_flies_with_the_others_centred():
    """MAVProxy's ``rc 3 1900`` overrides the throttle only: the other sticks rest centred,
    as on ArduPilot SITL's simulated radio."""
    h = Harness()
    h.take_off(10.0)
    h.command(176, 1, ALT_HOLD)
    for _ in range(30):
        chans = [IGNORE, IGNORE, 1900] + [IGNORE] * 5 + [0] * 10
        h.send(h.mav.rc_channels_override_encode(1, 1, *chans))
        h.run(0.1)
    assert h.fc.state[8] > 1.5  # 0.9 throttle: (0.9 - 0.55) / 0.45 of PILOT_SPEED_UP, 1.9 m/s
    assert abs(h.fc.state[3]) < 0.01 and abs(h.fc.state[4]) < 0.01  # level: roll, pitch centred


def test_rc_channels_shows_what_the_override_holds():
    h = Harness()
    msgs = h.run(0.6)
    rcs = [m for m in msgs if m.get_type() == "RC_CHANNELS"]
    assert rcs and rcs[-1].chancount == 0  # nothing held
    rc(h, roll=1600, throttle=1400)
    rc_msg = [m for m in h.run(0.6) if m.get_type() == "RC_CHANNELS"][-1]
    assert (rc_msg.chan1_raw, rc_msg.chan3_raw, rc_msg.chan5_raw) == (1600, 1400, 65535)
    assert rc_msg.chancount == 16
