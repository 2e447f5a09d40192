"""GUIDED setpoints as ArduCopter takes them: every accepted type_mask pattern, the frames, the
timeout, the reported target, SET_ATTITUDE_TARGET, and the commands GUIDED answers."""

import math

import pytest
from quad_sitl.mavlink_io.frames import quaternion_from_euler
from quad_sitl.mavlink_io.setpoints import Pattern, pattern

from tests.mavlink_harness import Harness, M

LOCAL, OFFSET, BODY, BODY_OFFSET = 1, 7, 8, 9
ACCEPTED = M.MAV_RESULT_ACCEPTED

# Masks clients send (../shared/FIELD-NOTES.md): each with what ArduCopter makes of it.
CLIENT_MASKS = {
    0x0DF8: Pattern(True, False, False, False, False),  # position
    0x0FF8: Pattern(True, False, False, False, False),  # position (dronekit)
    0x09F8: Pattern(True, False, False, True, False),  # position + yaw (MAVSDK)
    0x0FC7: Pattern(False, True, False, False, False),  # velocity (dronekit)
    0x09C7: Pattern(False, True, False, True, False),  # velocity + yaw (MAVSDK)
    0x05C7: Pattern(False, True, False, False, True),  # velocity + yaw rate (set_velocity_body)
    0x09C0: Pattern(True, True, False, True, False),  # position + velocity + yaw
    0x0C3F: Pattern(False, False, True, False, False),  # acceleration
    0x0000: Pattern(True, True, True, True, True),  # everything
    0x0C07: Pattern(False, True, True, False, False),  # velocity + acceleration
}


def sp(h, mask, frame=LOCAL, pos=(0, 0, 0), vel=(0, 0, 0), acc=(0, 0, 0), yaw=0.0, rate=0.0,
       target=(1, 1)):  # fmt: skip
    h.send(h.mav.set_position_target_local_ned_encode(0, *target, frame, mask, *pos, *vel, *acc,
                                                      yaw, rate))  # fmt: skip


def ned_velocity(h):
    x = h.fc.state
    return x[6], -x[7], -x[8]


def ned_position(h):
    x = h.fc.state
    return x[0], -x[1], -x[2]


def heading(h):
    return math.remainder(-h.fc.state[5], math.tau)  # MAVLink's yaw


def test_every_client_mask_reads_as_arducopter_reads_it():
    for mask, want in CLIENT_MASKS.items():
        assert pattern(mask) == want, hex(mask)
    # any ignore bit of a vector ignores the whole vector
    assert pattern(0x0DF9) == pattern(0x0DFF) == "no position, velocity or acceleration to follow"
    assert pattern(0x0DC1).velocity and not pattern(0x0DC1).position
    assert "needs velocity" in pattern(0x0C38)
    assert "force" in pattern(0x0E3F)


def test_velocity_ned_is_tracked_and_stops_after_guid_timeout():
    h = Harness()
    h.take_off(10.0)
    for _ in range(8):  # a companion renewing at 1 Hz, as dronekit's send_ned_velocity
        sp(h, 0x0FC7, target=(0, 0), vel=(2.0, -1.0, -0.5))
        h.run(1.0)
    assert ned_velocity(h) == pytest.approx((2.0, -1.0, -0.5), abs=0.2)  # 10 % of 2 m/s
    pt = [m for m in h.run(0.3) if m.get_type() == "POSITION_TARGET_LOCAL_NED"][-1]
    assert pt.type_mask == 0x0C07 and (pt.vx, pt.vy, pt.vz) == pytest.approx((2.0, -1.0, -0.5))
    h.run(6.0)  # no renewal: GUID_TIMEOUT (3 s), then a stop
    assert math.hypot(*ned_velocity(h)) < 0.05
    assert h.fc.guided.submode == "hold"
    n0 = ned_position(h)
    h.run(3.0)
    assert ned_position(h) == pytest.approx(n0, abs=0.1)


def test_body_frame_velocity_is_rotated_by_heading_and_yaw_rate_turns():
    h = Harness()
    h.take_off(10.0)
    sp(h, 0x09F8, pos=ned_position(h), yaw=math.pi / 2)  # face east
    h.run(6.0)
    assert heading(h) == pytest.approx(math.pi / 2, abs=0.02)
    for _ in range(6):
        sp(h, 0x0DC7, frame=BODY, vel=(1.5, 0.0, 0.0))  # forward
        h.run(1.0)
    vn, ve, _ = ned_velocity(h)
    assert (vn, ve) == pytest.approx((0.0, 1.5), abs=0.15)  # forward is east
    psi0 = heading(h)
    sp(h, 0x05C7, frame=BODY, vel=(0.0, 0.0, 0.0), rate=0.3)  # yaw rate only
    h.run(2.0)
    turned = math.remainder(heading(h) - psi0, math.tau)
    assert turned == pytest.approx(0.6, abs=0.1)


def test_offset_frames_and_relative_body_yaw():
    h = Harness()
    h.take_off(10.0)
    sp(h, 0x09F8, pos=ned_position(h), yaw=math.pi / 2)
    h.run(6.0)
    n0, e0, d0 = ned_position(h)
    sp(h, 0x09F8, frame=BODY_OFFSET, pos=(4.0, 0.0, -2.0), yaw=-math.pi / 2)  # 4 m forward
    h.run(8.0)
    assert ned_position(h) == pytest.approx((n0, e0 + 4.0, d0 - 2.0), abs=0.1)
    assert heading(h) == pytest.approx(0.0, abs=0.03)  # relative: 90° left of east is north
    n1, e1, d1 = ned_position(h)
    sp(h, 0x0DF8, frame=OFFSET, pos=(3.0, 0.0, 0.0))  # not rotated
    h.run(8.0)
    assert ned_position(h) == pytest.approx((n1 + 3.0, e1, d1), abs=0.1)


def test_position_with_velocity_moves_the_target_and_never_times_out():
    h = Harness()
    h.take_off(10.0)
    n0, e0, d0 = ned_position(h)
    sp(h, 0x09C0, pos=(n0, e0, d0), vel=(1.0, 0.0, 0.0))
    h.run(2.5)
    assert [m for m in h.run(0.3) if m.get_type() == "POSITION_TARGET_LOCAL_NED"][-1].type_mask \
        == 0x0C00  # fmt: skip
    h.run(6.0)  # after GUID_TIMEOUT the target stops and is held: a position target
    n = ned_position(h)[0]
    assert 2.5 < n - n0 < 4.0 and h.fc.guided.submode == "pos"
    h.run(5.0)
    assert ned_position(h)[0] == pytest.approx(n, abs=0.1)


def test_acceleration_setpoint_integrates_to_a_capped_velocity():
    h = Harness()
    h.take_off(10.0)
    sp(h, 0x0C3F, acc=(1.0, 0.0, 0.0))
    h.run(2.0)
    assert ned_velocity(h)[0] == pytest.approx(2.0, abs=0.4)  # 1 m/s² for 2 s
    assert h.fc.guided.submode == "accel"


def test_heading_follows_travel_without_a_yaw():
    h = Harness()
    h.take_off(10.0)
    for _ in range(6):
        sp(h, 0x0DC7, vel=(0.0, -2.0, 0.0))  # west, no yaw given
        h.run(1.0)
    assert heading(h) == pytest.approx(-math.pi / 2, abs=0.05)


def test_refused_patterns_brake_hold_and_say_why():
    h = Harness()
    h.take_off(10.0)
    for _ in range(3):
        sp(h, 0x0DC7, vel=(3.0, 0.0, 0.0))
        h.run(1.0)
    h.received()
    sp(h, 0x0C38, pos=(50.0, 0.0, -10.0), acc=(1, 0, 0))  # position + acceleration
    msgs = h.run(4.0)
    assert any("needs velocity" in t for t in h.texts(msgs))
    assert h.fc.guided.submode == "hold"
    assert math.hypot(*ned_velocity(h)[:2]) < 0.1  # braked
    assert h.fc.state[0] < 20.0


def test_attitude_target_rates_thrust_and_the_level_after_timeout():
    h = Harness()
    h.take_off(10.0)
    q = quaternion_from_euler(0.1, 0.0, 0.0)
    h.received()
    h.send(h.mav.set_attitude_target_encode(0, 1, 1, 0x07, [1.0, 0.2, 0, 0], 0, 0, 0, 0.5))
    assert any("unit length" in t for t in h.texts())
    # thrust 1: climb at WPNAV_SPEED_UP (2.5 m/s)
    h.send(h.mav.set_attitude_target_encode(0, 1, 1, 0x07, q, 0, 0, 0, 1.0))
    h.run(2.5)
    assert h.fc.state[8] == pytest.approx(2.5, abs=0.3)
    h.run(3.0)  # GUID_TIMEOUT: level, keeping yaw
    x = h.fc.state
    assert abs(x[3]) < 0.02 and abs(x[4]) < 0.02
    # ATTITUDE_IGNORE with body rates: rate control; a yaw rate turns the vehicle
    psi0 = heading(h)
    h.send(h.mav.set_attitude_target_encode(0, 1, 1, 0x80, [1, 0, 0, 0], 0, 0, 0.4, 0.5))
    h.run(1.5)
    assert math.remainder(heading(h) - psi0, math.tau) == pytest.approx(0.6, abs=0.12)


def test_attitude_thrust_as_thrust_with_guid_options():
    h = Harness({"GUID_OPTIONS": 8})
    h.take_off(10.0)
    h.send(h.mav.set_attitude_target_encode(0, 1, 1, 0x07, [1, 0, 0, 0], 0, 0, 0, 0.9))
    h.run(1.0)
    w0 = h.fc.state[8]
    hover = h.fc.plant_airframe.mass * 9.81 / h.fc.snapshot().max_thrust  # about 0.5
    assert (0.9 - hover) * 9.23 / 0.468 * 0.8 < w0  # the collective itself: a hard climb
    h.send(h.mav.set_attitude_target_encode(0, 1, 1, 0x07, [1, 0, 0, 0], 0, 0, 0, 0.2))
    h.run(1.0)
    assert h.fc.state[8] < w0 - 4.0  # below hover: decelerating at about 6 m/s²
    h.run(6.0)  # GUID_TIMEOUT: level, and the height held
    assert abs(h.fc.state[8]) < 0.1


def test_condition_yaw_change_speed_and_the_broadcast_target():
    h = Harness()
    h.take_off(10.0)
    assert h.command(M.MAV_CMD_CONDITION_YAW, 90, 0, 1, 0)[0].result == ACCEPTED
    h.run(5.0)
    assert heading(h) == pytest.approx(math.pi / 2, abs=0.02)
    assert h.command(M.MAV_CMD_CONDITION_YAW, 45, 0, -1, 1)[0].result == ACCEPTED  # relative CCW
    h.run(5.0)
    assert heading(h) == pytest.approx(math.pi / 4, abs=0.02)
    assert h.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0)[0].result == ACCEPTED
    sp(h, 0x0DF8, target=(0, 0), pos=(60.0, 0.0, -10.0))
    h.run(15.0)
    assert math.hypot(*ned_velocity(h)[:2]) == pytest.approx(3.0, abs=0.2)
    assert h.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 200.0)[0].result == M.MAV_RESULT_DENIED


def test_condition_yaw_turns_at_its_rate():
    """Issue 25, item 9: param2's rate was ignored (90° at 10°/s turned in 0.8 s)."""
    h = Harness()
    h.take_off(10.0)
    assert h.command(M.MAV_CMD_CONDITION_YAW, 90, 10, 1, 0)[0].result == ACCEPTED
    h.run(4.5)
    assert math.degrees(heading(h)) == pytest.approx(45.0, abs=5.0)  # halfway at 10°/s
    h.run(6.0)
    assert math.degrees(heading(h)) == pytest.approx(90.0, abs=1.0)


def test_do_change_speed_sets_the_climb_and_descent_speed_in_guided():
    """Issue 25, item 9: type 2 (climb) was UNSUPPORTED in GUIDED; ArduCopter accepts it."""
    h = Harness()
    h.take_off(5.0)
    assert h.command(M.MAV_CMD_DO_CHANGE_SPEED, 2, 1.0)[0].result == ACCEPTED
    sp(h, 0x0DF8, pos=(0.0, 0.0, -25.0))
    h.run(10.0)
    assert -ned_velocity(h)[2] == pytest.approx(1.0, abs=0.1)  # WPNAV_SPEED_UP is 2.5 m/s
    assert h.command(M.MAV_CMD_DO_CHANGE_SPEED, 3, 0.5)[0].result == ACCEPTED
    sp(h, 0x0DF8, pos=(0.0, 0.0, -5.0))
    h.run(8.0)
    assert ned_velocity(h)[2] == pytest.approx(0.5, abs=0.1)


def test_an_acceleration_setpoint_streamed_grows_the_velocity():
    """Issue 25, item 7: streamed at 5 Hz with afx = -1 m/s², each setpoint restarted the
    velocity from zero: it settled at -0.64 m/s instead of growing to the speed limit."""
    h = Harness()
    h.take_off(10.0)
    for _ in range(25):  # 5 s at 5 Hz
        sp(h, 0x0C3F, acc=(-1.0, 0.0, 0.0))
        h.run(0.2)
    assert ned_velocity(h)[0] == pytest.approx(-5.0, abs=0.6)
    for _ in range(40):  # 8 s more: on to WPNAV_SPEED (10 m/s)
        sp(h, 0x0C3F, acc=(-1.0, 0.0, 0.0))
        h.run(0.2)
    assert ned_velocity(h)[0] == pytest.approx(-10.0, abs=0.5)


def test_setpoints_for_another_vehicle_are_ignored():
    h = Harness()
    h.take_off(10.0)
    sp(h, 0x0DF8, target=(7, 1), pos=(20.0, 0.0, -10.0))
    h.run(2.0)
    assert h.fc.ref.x == pytest.approx(0.0, abs=0.01)  # still the takeoff's position
    assert h.vehicle.counters["ignored_target"] >= 1


def test_outside_guided_the_position_target_is_the_shaped_reference():
    """Issue 25, item 11, kept as a deliberate difference (docs/compatibility.md): ArduCopter
    sends POSITION_TARGET_LOCAL_NED in GUIDED only; here it goes out in every mode, carrying
    the reference the paper's position loop tracks, which `quad-sitl plot`, the demo and the
    live view draw against the response."""
    h = Harness()
    h.take_off(10.0)
    assert h.command(176, 1, 5)[0].result == ACCEPTED  # LOITER
    msgs = h.run(1.2)
    pt = [m for m in msgs if m.get_type() == "POSITION_TARGET_LOCAL_NED"][-1]
    sx, sy, sz = h.fc.sim.cascade.shapers
    assert (pt.x, pt.y, pt.z) == pytest.approx((sx.r, -sy.r, -sz.r), abs=0.01)
    assert pt.type_mask != 0


@pytest.mark.parametrize("north, east", [(40.0, 0.0), (28.3, 28.3), (34.6, -20.0)])
def test_the_speed_limit_holds_as_a_vector_in_any_direction(north, east):
    """Issue 25, item 8: each horizontal axis was shaped to WPNAV_SPEED on its own, so a
    diagonal 40 m move peaked at 12.6 m/s with WPNAV_SPEED 10 m/s. Along a line each axis
    now gets its share, and the two arrive together."""
    h = Harness()
    h.take_off(10.0)
    sp(h, 0x0DF8, pos=(north, east, -10.0))
    peak = 0.0
    for _ in range(400):
        h.run(0.05)
        peak = max(peak, math.hypot(*ned_velocity(h)[:2]))
    assert 9.5 < peak <= 10.1
    assert ned_position(h)[:2] == pytest.approx((north, east), abs=0.1)
