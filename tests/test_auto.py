"""AUTO flies uploaded missions as ArduCopter does, through the in-memory MAVLink vehicle."""

import itertools
import math

import pytest
from quad_sitl.autopilot.mission import Item

from tests.mavlink_harness import Harness, M
from tests.test_mission import FENCE, HOME, RALLY, REL, _only, takeoff, upload, wp

AUTO, GUIDED, LOITER = 3, 4, 5
ACCEPTED = M.MAV_RESULT_ACCEPTED


def _armed_in_guided(h):
    assert h.command(176, 1, GUIDED)[0].result == ACCEPTED
    assert h.command(400, 1)[0].result == ACCEPTED


def _ne(h):
    x = h.fc.state
    return x[0], -x[1], x[2]


def _fly(h, seconds, until=None, step=0.5):
    msgs = []
    for _ in range(round(seconds / step)):
        msgs += h.run(step)
        if until is not None and until():
            break
    return msgs


def test_a_mission_is_flown_from_takeoff_to_landing_at_home():
    h = Harness()
    items = [
        takeoff(10.0),  # 1
        wp(30.0, 0.0, 10.0, hold=2.0),  # 2: hold 2 s there
        wp(30.0, 20.0, 12.0),  # 3: passed through (no hold, a waypoint next)
        wp(0.0, 20.0, 12.0),  # 4
        Item(177, 2, 3, 1),  # 5: DO_JUMP to 3, once
        Item(19, REL, 3.0, 0, 0, 0, 0, 0, 12.0),  # 6: LOITER_TIME 3 s here (lat/lon 0)
        Item(20, REL),  # 7: RTL
    ]
    assert _only(upload(h, items), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    _armed_in_guided(h)
    h.received()
    assert h.command(M.MAV_CMD_MISSION_START)[0].result == ACCEPTED
    assert h.fc.mode.value == AUTO
    msgs = _fly(h, 200.0, until=lambda: not h.fc.armed)
    texts = h.texts(msgs)
    reached = [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
    # DO_JUMP is taken while looking for the next command: no item reached of its own
    assert reached == [1, 2, 3, 4, 3, 4, 6, 7]  # jumped back once
    assert "Mission: 2 WP" in texts and "Reached command #2" in texts
    assert not h.fc.armed  # landed at home and disarmed (DISARM_DELAY)
    n, e, z = _ne(h)
    assert math.hypot(n, e) < 0.5 and z < 0.05
    mc = [m for m in msgs if m.get_type() == "MISSION_CURRENT"][-1]
    assert mc.mission_state == M.MISSION_STATE_COMPLETE


def test_the_vehicle_holds_the_waypoint_for_its_hold_time_and_passes_through_without():
    h = Harness()
    upload(h, [takeoff(8.0), wp(20.0, 0.0, 8.0, hold=4.0), wp(20.0, 20.0, 8.0),
               wp(40.0, 20.0, 8.0), Item(17, REL, z=8.0)])  # fmt: skip
    _armed_in_guided(h)
    h.command(M.MAV_CMD_MISSION_START)
    speeds_at_3 = []
    while h.fc.mission.current <= 3 and h.fc.t < 120:
        h.run(0.1)
        x = h.fc.state
        if h.fc.mission.current == 2 and math.hypot(x[0] - 20, x[1]) < 0.3:
            speeds_at_3.append(-1.0)  # at the held waypoint
        if h.fc.mission.current == 3:
            d = math.hypot(x[0] - 20.0, x[1] + 20.0)
            if d < 2.5:
                speeds_at_3.append(math.hypot(x[6], x[7]))
    assert speeds_at_3.count(-1.0) >= 30  # at least 3 s of 0.1 s samples at waypoint 2
    assert max(s for s in speeds_at_3 if s >= 0) > 2.0  # still moving through waypoint 3
    _fly(h, 30.0)
    assert h.fc.mission.current == 5  # LOITER_UNLIM: there for ever
    n, e, _ = _ne(h)
    assert (n, e) == pytest.approx((40.0, 20.0), abs=0.3)


def test_auto_on_the_ground_needs_a_takeoff_first_and_a_mission():
    h = Harness()
    _armed_in_guided(h)
    h.send(h.mav.command_long_encode(1, 1, 176, 0, 1, AUTO, 0, 0, 0, 0, 0))
    msgs = h.received()
    assert _only(msgs, "COMMAND_ACK").result == M.MAV_RESULT_FAILED
    assert any("mission is empty" in t for t in h.texts(msgs))
    upload(h, [wp(5.0, 0.0, 5.0)])
    h.send(h.mav.command_long_encode(1, 1, 176, 0, 1, AUTO, 0, 0, 0, 0, 0))
    msgs = h.received()
    assert _only(msgs, "COMMAND_ACK").result == M.MAV_RESULT_FAILED
    assert any("Missing Takeoff Cmd" in t for t in h.texts(msgs))
    assert h.fc.mode.value == GUIDED


def test_mode_auto_in_the_air_and_loiter_turns_with_radius_and_direction():
    h = Harness()
    h.take_off(10.0)
    upload(h, [wp(0.0, 0.0, 10.0), Item(18, REL, 1.0, 0, -8.0, 0, 0, 0, 10.0), Item(17, REL)])
    assert h.command(176, 1, AUTO)[0].result == ACCEPTED
    angles = []
    for _ in range(400):
        h.run(0.25)
        if h.fc.mission.current == 2:
            n, e, _ = _ne(h)
            if math.hypot(n, e) > 6.0:
                angles.append(math.atan2(e, n))
        if h.fc.mission.current == 3:
            break
    assert h.fc.mission.current == 3  # one turn done
    radii = []
    assert len(angles) > 10
    turn = sum(math.remainder(b - a, math.tau) for a, b in itertools.pairwise(angles))
    assert turn < -1.5 * math.pi  # counter-clockwise seen from above: east to north is negative
    n, e, _ = _ne(h)
    radii.append(math.hypot(n, e))
    assert radii[0] == pytest.approx(8.0, abs=1.0)


def test_do_change_speed_and_mission_start_while_flying():
    h = Harness()
    h.take_off(10.0)
    upload(h, [wp(0, 0, 10), Item(178, 2, 1, 2.0), wp(60.0, 0.0, 10.0)])
    assert h.command(M.MAV_CMD_MISSION_START)[0].result == ACCEPTED
    h.run(15.0)
    assert abs(h.fc.state[6]) == pytest.approx(2.0, abs=0.15)  # at DO_CHANGE_SPEED's 2 m/s
    assert h.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 5.0)[0].result == ACCEPTED
    h.run(5.0)
    assert abs(h.fc.state[6]) == pytest.approx(5.0, abs=0.3)


def test_clear_is_refused_while_the_mission_runs():
    h = Harness()
    h.take_off(5.0)
    upload(h, [wp(0, 0, 5), wp(30.0, 0.0, 5.0)])
    h.command(176, 1, AUTO)
    h.run(1.0)
    h.received()
    h.send(h.mav.mission_clear_all_encode(1, 1, 0))
    msgs = h.received()
    assert _only(msgs, "MISSION_ACK").type == M.MAV_MISSION_DENIED
    assert any("mission is running" in t for t in h.texts(msgs))
    assert len(h.fc.mission.items) == 2


def test_a_new_upload_while_flying_auto_takes_over_and_the_old_one_flies_until_then():
    h = Harness()
    h.take_off(5.0)
    upload(h, [wp(0, 0, 5), wp(30.0, 0.0, 5.0), Item(17, REL)])
    h.command(176, 1, AUTO)
    h.run(3.0)
    h.send(h.mav.mission_count_encode(1, 1, 4, 0))  # an upload starts and stops half-way
    h.run(12.0)
    assert h.fc.mission.current >= 2 and h.fc.state[0] > 10.0  # the old mission flew on
    # ArduPilot keeps the current item's number across an upload: the new list at that place
    upload(h, [wp(0.0, 15.0, 5.0)] * 3 + [Item(17, REL)])
    h.run(12.0)
    assert _ne(h)[1] > 5.0  # now flying the new one


def test_rtl_returns_to_the_nearest_rally_point():
    h = Harness()
    h.take_off(10.0)
    lat, lon, _ = HOME.geodetic(40.0, 0.0, 0.0)
    far_lat, far_lon, _ = HOME.geodetic(-200.0, 0.0, 0.0)
    rally = [Item(5100, REL, x=lat, y=lon, z=10.0), Item(5100, REL, x=far_lat, y=far_lon, z=10.0)]
    assert _only(upload(h, rally, RALLY), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    h.send(h.mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x0DF8, 25.0, 0, -10.0, 0, 0,
                                                      0, 0, 0, 0, 0, 0))  # fmt: skip
    h.run(10.0)
    assert h.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)[0].result == ACCEPTED
    _fly(h, 60.0, until=lambda: not h.fc.flying)
    n, e, _ = _ne(h)
    assert (n, e) == pytest.approx((40.0, 0.0), abs=0.5)


def test_a_fence_polygon_refuses_targets_outside_and_its_breach_runs_the_action():
    h = Harness({"FENCE_ENABLE": 1, "FENCE_TYPE": 4, "FENCE_ACTION": 1})
    corners = [(-20, -20), (-20, 20), (20, 20), (20, -20)]
    fence = []
    for n, e in corners:
        lat, lon, _ = HOME.geodetic(n, e, 0.0)
        fence.append(Item(5001, 0, 4.0, x=lat, y=lon))
    assert _only(upload(h, fence, FENCE), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    h.take_off(5.0)
    h.send(h.mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x0DF8, 40.0, 0, -5.0, 0, 0,
                                                      0, 0, 0, 0, 0, 0))  # fmt: skip
    assert any("fence" in t.lower() for t in h.texts())
    assert h.fc.state[0] < 1.0
    # a velocity, renewed each second as dronekit sends it, carries it out; the breach
    # action (RTL) brings it back
    msgs = []
    for _ in range(8):
        h.send(h.mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x0DC7, 0, 0, 0, 5.0, 0, 0,
                                                          0, 0, 0, 0, 0))  # fmt: skip
        msgs += h.run(1.0)
    assert any("fence" in t.lower() for t in h.texts(msgs))
    assert h.fc.mode.name == "RTL"
    _fly(h, 40.0, until=lambda: not h.fc.flying)
    assert math.hypot(*_ne(h)[:2]) < 0.5


def test_a_waypoint_without_hold_before_rtl_stops_there_then_returns():
    h = Harness()
    h.take_off(5.0)
    upload(h, [takeoff(5.0), wp(6.0, 0.0, 5.0), Item(20, REL)])  # no waypoint after 2
    assert h.command(176, 1, AUTO)[0].result == ACCEPTED
    msgs = _fly(h, 80.0, until=lambda: not h.fc.armed)
    assert [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"] == [1, 2, 3]
    assert math.hypot(*_ne(h)[:2]) < 0.5


def _fly_recording(h, seconds, until=None):
    """Fly in 0.1 s steps; (t of each "Reached command #N", all messages)."""
    times, msgs = {}, []
    for _ in range(round(seconds / 0.1)):
        got = h.run(0.1)
        msgs += got
        for m in got:
            if m.get_type() == "MISSION_ITEM_REACHED":
                times.setdefault(m.seq, (h.fc.t, _ne(h), heading(h)))
        if until is not None and until():
            break
    return times, msgs


def heading(h):
    return math.degrees(math.remainder(-h.fc.state[5], math.tau)) % 360.0  # MAVLink's, 0..360


def test_conditions_delays_roi_home_and_land_at_a_position():
    h = Harness()
    roi_lat, roi_lon, _ = HOME.geodetic(10.0, 20.0, 0.0)
    land_lat, land_lon, _ = HOME.geodetic(-6.0, 4.0, 0.0)
    items = [
        takeoff(10.0),  # 1
        Item(115, 2, 90.0, 20.0, 1.0, 0.0),  # 2: CONDITION_YAW to 90 (absolute)
        wp(10.0, 0.0, 10.0, hold=1.0),  # 3
        Item(112, 2, 2.0),  # 4: CONDITION_DELAY 2 s, holding back 5
        Item(178, 2, 1, 2.0),  # 5: DO_CHANGE_SPEED 2 m/s, after the delay
        Item(93, 2, 3.0, -1, -1, -1),  # 6: NAV_DELAY 3 s
        Item(195, REL, x=roi_lat, y=roi_lon, z=0.0),  # 7: DO_SET_ROI_LOCATION
        wp(-6.0, 4.0, 10.0),  # 8: flown facing the ROI
        Item(114, 2, 4.0),  # 9: CONDITION_DISTANCE 4 m from the next waypoint
        Item(197, 2),  # 10: DO_SET_ROI_NONE
        Item(183, 2, 5, 1500),  # 11: DO_SET_SERVO: stored, not flown here
        Item(179, 2, 1.0),  # 12: DO_SET_HOME here
        Item(21, REL, x=land_lat, y=land_lon),  # 13: NAV_LAND at a position
    ]
    assert _only(upload(h, items), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    _armed_in_guided(h)
    h.command(M.MAV_CMD_MISSION_START)
    times, msgs = _fly_recording(h, 150.0, until=lambda: not h.fc.armed)
    texts = h.texts(msgs)
    assert sorted(times) == [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 13]
    assert "Skipping invalid cmd #11" in texts and "Home set" in texts
    assert times[2][2] == pytest.approx(90.0, abs=3.0)  # CONDITION_YAW met at 90°
    # commands after a nav command start with it (ArduPilot's): the delay runs from the start
    # of nav 3, which began when the takeoff (1) was reached, and holds DO 5 back until then
    assert times[5][0] - times[4][0] < 0.2 and times[4][0] - times[1][0] >= 1.9
    assert times[6][0] - times[3][0] >= 3.0  # NAV_DELAY held 3 s
    assert times[8][1][:2] == pytest.approx((-6.0, 4.0), abs=2.0)  # within WPNAV_RADIUS
    n, e = times[9][1][:2]  # CONDITION_DISTANCE met 4 m out: the ROI still on until 10
    assert math.hypot(n + 6.0, e - 4.0) == pytest.approx(4.0, abs=0.3)
    bearing = math.degrees(math.atan2(20.0 - e, 10.0 - n)) % 360.0
    # facing the ROI, a few degrees behind as the bearing turns under the moving vehicle
    assert abs(math.remainder(times[9][2] - bearing, 360.0)) < 5.0
    assert not h.fc.armed and (_ne(h)[0], _ne(h)[1]) == pytest.approx((-6.0, 4.0), abs=0.3)
    # DO_SET_HOME ran right after the condition, 4 m before the waypoint: home is there
    assert (h.fc.home[0], -h.fc.home[1]) == pytest.approx((n, e), abs=0.3)


def test_do_jump_forever_and_the_end_of_a_mission_while_flying():
    h = Harness()
    h.take_off(6.0)
    upload(h, [wp(0, 0, 6), wp(5.0, 0.0, 6.0), wp(0.0, 0.0, 6.0), Item(177, 2, 2, -1)])
    h.command(176, 1, AUTO)
    _, msgs = _fly_recording(h, 40.0)
    reached = [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached.count(2) >= 3  # jumping for ever
    assert h.fc.mode.value == AUTO and not h.fc.mission.complete
    upload(h, [wp(0, 0, 6), wp(3.0, 3.0, 6.0)])  # a mission that ends: loiter where it is
    h.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 2)
    _, msgs = _fly_recording(h, 20.0, until=lambda: h.fc.mission.complete)
    assert "Mission complete" in h.texts(msgs + h.run(0.5))
    h.run(5.0)
    assert h.fc.armed and h.fc.flying
    assert (_ne(h)[0], _ne(h)[1]) == pytest.approx((3.0, 3.0), abs=0.3)


@pytest.mark.parametrize("restart", [0, 1])
def test_leaving_auto_and_coming_back_resumes_or_restarts(restart):
    h = Harness({"MIS_RESTART": restart})
    h.take_off(6.0)
    upload(h, [wp(0, 0, 6), wp(8.0, 0.0, 6.0), wp(8.0, 8.0, 6.0), Item(17, REL)])
    h.command(176, 1, AUTO)
    _fly_recording(h, 30.0, until=lambda: h.fc.mission.current == 3)
    h.command(176, 1, GUIDED)
    h.run(2.0)
    h.command(176, 1, AUTO)
    h.run(0.5)
    assert h.fc.mission.current == (1 if restart else 3)


def test_a_pointer_moved_before_auto_is_where_the_mission_starts():
    h = Harness()
    h.take_off(6.0)
    upload(h, [wp(0, 0, 6), wp(8.0, 0.0, 6.0), wp(8.0, 8.0, 6.0), Item(17, REL)])
    assert h.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 3)[0].result == ACCEPTED
    h.command(176, 1, AUTO)
    _, msgs = _fly_recording(h, 20.0, until=lambda: h.fc.mission.current == 4)
    assert [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"] == [3]


def test_a_do_command_after_a_finished_jump_is_run_with_the_next_nav_command():
    """Issue 25, item 4: takeoff, three waypoints, DO_JUMP (once), CONDITION_YAW 90°, LAND:
    the vehicle reached 1, 2, 3, 4, 2, 3, 4, 7 and never turned; ArduPilot starts the first
    DO command past a finished jump with the next navigation command."""
    h = Harness()
    items = [
        takeoff(5.0),  # 1
        wp(10.0, 0.0, 5.0),  # 2
        wp(10.0, 10.0, 5.0),  # 3
        wp(0.0, 10.0, 5.0),  # 4
        Item(177, 2, 2, 1),  # 5: DO_JUMP to 2, once
        Item(115, 2, 90.0, 0.0, 0.0, 0.0),  # 6: CONDITION_YAW to 90° (east)
        Item(21, REL),  # 7: LAND here
    ]
    assert _only(upload(h, items), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    _armed_in_guided(h)
    h.received()
    assert h.command(M.MAV_CMD_MISSION_START)[0].result == M.MAV_RESULT_ACCEPTED
    headings, reached = [], []
    for _ in range(240):
        msgs = h.run(0.5)
        reached += [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
        if h.fc.mode.value == 3 and h.fc.auto._nav_seq == 7:
            headings.append(math.degrees(-h.fc.state[5]) % 360)  # NWU psi to a compass
        if not h.fc.armed:
            break
    assert reached[:7] == [1, 2, 3, 4, 2, 3, 4]
    assert headings and headings[-1] == pytest.approx(90.0, abs=3.0)


def test_a_partial_write_keeps_the_jump_counters_and_the_place():
    """Issue 25, item 2: MISSION_WRITE_PARTIAL_LIST reset the DO_JUMP counters, so a jump
    meant to repeat once ran twice (1, 2, 3, 2, 3, 2, 3, 5). It replaces items in place."""
    h = Harness()
    items = [
        takeoff(5.0),  # 1
        wp(10.0, 0.0, 5.0),  # 2
        wp(10.0, 10.0, 5.0),  # 3
        Item(177, 2, 2, 1),  # 4: DO_JUMP to 2, once
        Item(21, REL),  # 5: LAND
    ]
    assert _only(upload(h, items), "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    _armed_in_guided(h)
    h.received()
    assert h.command(M.MAV_CMD_MISSION_START)[0].result == M.MAV_RESULT_ACCEPTED
    reached, rewritten = [], False
    for _ in range(300):
        msgs = h.run(0.5)
        reached += [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
        if not rewritten and reached.count(3) == 1 and h.fc.mission.jumps:
            # after the jump was taken once: item 3 rewritten in place, 2 m further east
            h.send(h.mav.mission_write_partial_list_encode(1, 1, 3, 3, 0))
            req = [m for m in h.received() if m.get_type() == "MISSION_REQUEST"]
            assert req and req[-1].seq == 3
            new = wp(10.0, 12.0, 5.0)
            h.send(h.mav.mission_item_int_encode(
                1, 1, 3, new.frame, new.command, 0, 1, 0, 0, 0, 0, round(new.x * 1e7),
                round(new.y * 1e7), new.z, 0))  # fmt: skip
            acks = [m for m in h.received() if m.get_type() == "MISSION_ACK"]
            assert acks and acks[-1].type == M.MAV_MISSION_ACCEPTED
            rewritten = True
        if not h.fc.armed:
            break
    assert rewritten
    assert reached == [1, 2, 3, 2, 3, 5]
    assert h.fc.mission.item(3).y == pytest.approx(wp(10.0, 12.0, 5.0).y)
