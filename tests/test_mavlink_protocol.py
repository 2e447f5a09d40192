"""The MAVLink protocol through in-memory links: identity, telemetry, parameters, commands,
modes, setpoints, FTP and the failsafe. No sockets; the wire format is real."""

import itertools
import math

import pytest
from quad_sitl.autopilot.flight import Mode
from quad_sitl.autopilot.params import PARAMS, read_param_file
from quad_sitl.mavlink_io import identity

from tests.mavlink_harness import Harness, M

ACCEPTED, DENIED, UNSUPPORTED, FAILED = 0, 2, 3, 4


# --- identity and telemetry ----------------------------------------------------------------


def test_heartbeat_identity_at_one_hertz():
    h = Harness()
    h.vehicle.tick()
    assert h.link.out[0] == 0xFD  # MAVLink 2 framing
    hbs = [m for m in h.received() + h.run(2.5) if m.get_type() == "HEARTBEAT"]
    assert len(hbs) == 3  # t = 0, 1, 2 s
    hb = hbs[0]
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == 5 and hb.system_status == M.MAV_STATE_STANDBY  # LOITER, standby
    h.command(176, 1, 4)
    h.command(400, 1)
    hb = [m for m in h.run(1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 4
    # ArduCopter: STANDBY while landed (armed or not), ACTIVE once flying; QGroundControl
    # reads "flying" from armed plus ACTIVE, so an armed vehicle on the pad is not flying.
    assert hb.system_status == M.MAV_STATE_STANDBY
    h.command(22, 0, 0, 0, 0, 0, 0, 5.0)
    hb = [m for m in h.run(2.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.system_status == M.MAV_STATE_ACTIVE


def test_every_telemetry_message_streams_unasked():
    h = Harness()
    kinds = {m.get_type() for m in h.run(5.5)}
    for kind in (
        "HEARTBEAT",
        "SYS_STATUS",
        "ATTITUDE",
        "ATTITUDE_QUATERNION",
        "LOCAL_POSITION_NED",
        "GLOBAL_POSITION_INT",
        "GPS_RAW_INT",
        "HOME_POSITION",
        "EXTENDED_SYS_STATE",
        "VFR_HUD",
        "SYSTEM_TIME",
        "SERVO_OUTPUT_RAW",
        "POSITION_TARGET_LOCAL_NED",
        "ATTITUDE_TARGET",
    ):
        assert kind in kinds, kind
    assert "AUTOPILOT_VERSION" not in kinds  # on request only


def test_sys_status_bits_satisfy_mavsdk_health():
    h = Harness()
    s = [m for m in h.run(1.0) if m.get_type() == "SYS_STATUS"][-1]
    for bit in (
        M.MAV_SYS_STATUS_SENSOR_3D_GYRO,
        M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
        M.MAV_SYS_STATUS_SENSOR_3D_MAG,
        M.MAV_SYS_STATUS_SENSOR_GPS,
        M.MAV_SYS_STATUS_PREARM_CHECK,
    ):
        assert s.onboard_control_sensors_present & bit
        assert s.onboard_control_sensors_enabled & bit
        assert s.onboard_control_sensors_health & bit


def test_global_position_and_gps_from_the_settable_home():
    from quad_sitl.mavlink_io.frames import Home
    from quad_sitl.mavlink_io.vehicle import MavlinkVehicle

    from tests.mavlink_harness import MemoryLink

    h = Harness()
    home = Home(47.397742, 8.545594, 488.0)
    v = MavlinkVehicle(h.fc, 1, home)
    link = MemoryLink(1)
    v.add_link(link)
    v.tick()
    parser = M.MAVLink(None)
    msgs = parser.parse_buffer(bytes(link.out)) or []
    gp = next(m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT")
    assert gp.lat == 473977420 and gp.lon == 85455940 and gp.alt == 488000
    hp = next(m for m in msgs if m.get_type() == "HOME_POSITION")
    assert hp.latitude == 473977420 and hp.altitude == 488000
    gps = next(m for m in msgs if m.get_type() == "GPS_RAW_INT")
    assert gps.fix_type == 3 and gps.satellites_visible > 5


def test_extended_sys_state_follows_the_flight():
    h = Harness()

    def landed():  # EXTENDED_SYS_STATE streams at 1 Hz
        return [m for m in h.run(1.0) if m.get_type() == "EXTENDED_SYS_STATE"][-1].landed_state

    assert landed() == M.MAV_LANDED_STATE_ON_GROUND
    h.command(176, 1, 4)
    h.command(400, 1)
    h.command(22, 0, 0, 0, 0, 0, 0, 5.0)
    assert landed() == M.MAV_LANDED_STATE_TAKEOFF
    h.run(6.0)
    assert landed() == M.MAV_LANDED_STATE_IN_AIR
    h.command(21)
    assert landed() == M.MAV_LANDED_STATE_LANDING


def test_targets_show_the_reference_being_tracked():
    h = Harness()
    h.take_off(5.0)
    h.send(
        h.mav.set_position_target_local_ned_encode(
            0, 1, 1, 1, 2552, 2.0, 0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    msgs = h.run(0.5)
    pt = [m for m in msgs if m.get_type() == "POSITION_TARGET_LOCAL_NED"]
    # ArduCopter reports the position target of its position submode, with its mask
    assert (pt[-1].x, pt[-1].y, pt[-1].z) == pytest.approx((2.0, 0.0, -5.0))
    assert pt[-1].type_mask == 0x0DF8
    assert 0.0 < h.fc.snapshot().position_target[0] < 2.0  # the shaped reference, on its way
    at = [m for m in msgs if m.get_type() == "ATTITUDE_TARGET"][-1]
    assert at.q[2] < 0  # negative pitch reference (nose down to go north)
    so = [m for m in msgs if m.get_type() == "SERVO_OUTPUT_RAW"][-1]
    assert all(
        1000 < p < 2000 for p in (so.servo1_raw, so.servo2_raw, so.servo3_raw, so.servo4_raw)
    )


def test_set_message_interval_and_request_data_stream_change_rates():
    h = Harness()
    h.run(1.0)
    ack = h.command(511, M.MAVLINK_MSG_ID_ATTITUDE, 20000)  # 50 Hz
    assert ack[0].result == ACCEPTED
    n = sum(1 for m in h.run(1.0) if m.get_type() == "ATTITUDE")
    assert 49 <= n <= 51
    assert h.command(511, M.MAVLINK_MSG_ID_ATTITUDE, -1)[0].result == ACCEPTED
    assert not [m for m in h.run(1.0) if m.get_type() == "ATTITUDE"]
    assert h.command(511, M.MAVLINK_MSG_ID_ATTITUDE, 0)[0].result == ACCEPTED  # default again
    assert 9 <= sum(1 for m in h.run(1.0) if m.get_type() == "ATTITUDE") <= 11
    assert h.command(511, 9999, 1000)[0].result == UNSUPPORTED
    assert h.command(511, math.nan, 1000)[0].result == DENIED
    h.send(h.mav.request_data_stream_encode(1, 1, M.MAV_DATA_STREAM_ALL, 4, 1))
    msgs = h.run(2.0)
    assert 7 <= sum(1 for m in msgs if m.get_type() == "ATTITUDE") <= 9
    assert 7 <= sum(1 for m in msgs if m.get_type() == "VFR_HUD") <= 9
    h.send(h.mav.request_data_stream_encode(1, 1, M.MAV_DATA_STREAM_EXTRA1, 0, 0))
    assert not [m for m in h.run(1.0) if m.get_type() == "ATTITUDE"]


def test_request_message_sends_once_or_is_unsupported_at_once():
    h = Harness()
    h.received()
    h.send(
        h.mav.command_long_encode(
            1, 1, 512, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
        )
    )
    msgs = h.received()
    av = [m for m in msgs if m.get_type() == "AUTOPILOT_VERSION"]
    assert len(av) == 1 and av[0].capabilities == identity.CAPABILITIES
    assert not av[0].capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP  # only what it really has
    assert av[0].capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT  # the mission is read
    assert [m.result for m in msgs if m.get_type() == "COMMAND_ACK"] == [ACCEPTED]
    assert h.command(512, 12345)[0].result == UNSUPPORTED
    assert h.command(512, M.MAVLINK_MSG_ID_HOME_POSITION)[0].result == ACCEPTED
    assert h.command(520, 1)[0].result == ACCEPTED
    assert h.command(410)[0].result == ACCEPTED


# --- parameters ------------------------------------------------------------------------------


def test_param_request_list_sends_all_with_count_and_index():
    h = Harness()
    h.received()
    h.send(h.mav.param_request_list_encode(1, 1))
    values = h.received("PARAM_VALUE")
    assert len(values) == len(PARAMS)
    assert [v.param_index for v in values] == list(range(len(PARAMS)))
    assert {v.param_count for v in values} == {len(PARAMS)}
    by_name = {v.param_id: v for v in values}
    assert by_name["POS_X_KP"].param_value == 13.0
    assert by_name["POS_X_KP"].param_type == M.MAV_PARAM_TYPE_REAL32
    assert by_name["SIM_RATE_HZ"].param_type == M.MAV_PARAM_TYPE_INT16  # as ArduPilot SITL's
    assert by_name["SIM_RATE_HZ"].param_value == 1000.0  # C-cast encoding
    # issue 25, item 10: ArduCopter's widths, as its SITL sends them (INT32 for all before)
    assert by_name["FS_GCS_ENABLE"].param_type == M.MAV_PARAM_TYPE_INT8
    assert by_name["DISARM_DELAY"].param_type == M.MAV_PARAM_TYPE_INT8
    assert by_name["LAND_SPEED"].param_type == M.MAV_PARAM_TYPE_INT16
    assert by_name["RTL_ALT"].param_type == M.MAV_PARAM_TYPE_INT32
    assert by_name["DIST_SEED"].param_type == M.MAV_PARAM_TYPE_INT32  # the project's own


def test_param_request_read_by_name_and_index():
    h = Harness()
    h.received()
    h.send(h.mav.param_request_read_encode(1, 1, b"ATT_YAW_KD", -1))
    (v,) = h.received("PARAM_VALUE")
    assert v.param_id == "ATT_YAW_KD" and v.param_value == 2.0
    h.send(h.mav.param_request_read_encode(1, 1, b"", 4))
    (v,) = h.received("PARAM_VALUE")
    assert v.param_id == "POS_Z_KP" and v.param_index == 4
    h.send(h.mav.param_request_read_encode(1, 1, b"NOPE", -1))
    msgs = h.received()
    assert not [m for m in msgs if m.get_type() == "PARAM_VALUE"]
    assert any("unknown parameter" in t for t in h.texts(msgs))


def test_param_set_takes_effect_next_tick_and_is_saved(tmp_path):
    store = tmp_path / "quad-sitl-sys1.parm"
    h = Harness(store_path=store)
    h.received()
    h.send(h.mav.param_set_encode(1, 1, b"POS_Z_KP", 20.0, M.MAV_PARAM_TYPE_REAL32))
    (v,) = h.received("PARAM_VALUE")
    assert v.param_id == "POS_Z_KP" and v.param_value == 20.0
    assert h.fc.sim.cascade.gains.z_kp == 13.0  # not before the next tick...
    h.vehicle.tick()
    assert h.fc.sim.cascade.gains.z_kp == 20.0  # ...but at it
    assert read_param_file(store) == {"POS_Z_KP": 20.0}


@pytest.mark.parametrize(
    "name, value, why",
    [
        (b"POS_Z_KP", math.nan, "not finite"),
        (b"POS_Z_KP", math.inf, "not finite"),
        (b"POS_Z_KP", -1.0, "outside the valid range"),
        (b"POS_Z_KP", 5000.0, "outside"),
        (b"ATT_RATE_HZ", 300.0, "must divide"),
    ],
)
def test_refused_param_set_echoes_unchanged_value_and_says_why(tmp_path, name, value, why):
    store = tmp_path / "p.parm"
    h = Harness(store_path=store)
    h.received()
    h.send(h.mav.param_set_encode(1, 1, name, value, M.MAV_PARAM_TYPE_REAL32))
    msgs = h.received()
    (v,) = [m for m in msgs if m.get_type() == "PARAM_VALUE"]
    expected = {b"POS_Z_KP": 13.0, b"ATT_RATE_HZ": 500.0}[name]
    assert v.param_value == expected
    texts = h.texts(msgs)
    assert any((why in t and "POS_Z_KP" in t) or "ATT_RATE_HZ" in t for t in texts), texts
    assert any(why in t for t in texts), texts
    assert not store.exists()


def test_unknown_param_set_gets_statustext_only():
    h = Harness()
    h.received()
    h.send(h.mav.param_set_encode(1, 1, b"NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32))
    msgs = h.received()
    assert not [m for m in msgs if m.get_type() == "PARAM_VALUE"]
    assert any("unknown parameter" in t for t in h.texts(msgs))


# --- commands and modes ----------------------------------------------------------------------


def test_every_command_gets_exactly_one_ack():
    h = Harness()
    for cmd in (400, 22, 21, 20, 176, 511, 512, 520, 410, 31000, 246):
        acks = h.command(cmd, 1)
        assert len(acks) == 1 and acks[0].command == cmd
    assert h.command(31000)[0].result == UNSUPPORTED
    acks = h.command_int(M.MAV_CMD_DO_REPOSITION, 6)
    assert len(acks) == 1


def test_arming_refusals_force_and_idempotent_repeats():
    h = Harness()
    h.command(176, 1, 9)  # LAND: not armable
    h.send(h.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    msgs = h.received()
    assert [m.result for m in msgs if m.get_type() == "COMMAND_ACK"] == [FAILED]
    assert any("not armable" in t for t in h.texts(msgs))
    assert h.command(400, 1, 21196)[0].result == ACCEPTED  # force
    assert h.fc.armed
    assert h.command(400, 0)[0].result == ACCEPTED
    h.command(176, 1, 4)
    assert h.command(400, 1)[0].result == ACCEPTED
    # MAVSDK retries with confirmation > 0: the same answer, not "already armed" trouble.
    # A retry is answered from the cache, not run again: a second ground station disarms
    # meanwhile, and the retry must not arm the vehicle again.
    other = M.MAVLink(None, srcSystem=255, srcComponent=191)
    h.send_bytes(other.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0).pack(other))
    assert not h.fc.armed
    assert h.command(400, 1, confirmation=1)[0].result == ACCEPTED
    assert not h.fc.armed, "the retry ran the arm again instead of repeating its answer"
    assert h.command(400, 1)[0].result == ACCEPTED and h.fc.armed  # a new order runs
    assert h.command(400, 2)[0].result == DENIED
    assert h.command(400, math.nan)[0].result == DENIED


def test_takeoff_needs_guided_and_armed_and_repeat_is_idempotent():
    h = Harness()
    assert h.command(22, 0, 0, 0, 0, 0, 0, 5.0)[0].result == FAILED  # LOITER, disarmed
    h.command(176, 1, 4)
    assert h.command(22, 0, 0, 0, 0, 0, 0, 5.0)[0].result == FAILED  # disarmed
    h.command(400, 1)
    assert h.command(22, 0, 0, 0, 0, 0, 0, math.nan)[0].result == DENIED
    assert h.command(22, 0, 0, 0, 0, 0, 0, 5.0)[0].result == ACCEPTED
    assert h.command(22, 0, 0, 0, 0, 0, 0, 5.0, confirmation=1)[0].result == ACCEPTED
    assert h.command(22, 0, 0, 0, 0, 0, 0, 5.0)[0].result == FAILED  # a new one: flying
    msgs = h.run(6.0)
    lp = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"][-1]
    assert lp.z == pytest.approx(-5.0, abs=0.05)


def test_a_retry_with_a_nan_parameter_is_the_same_command():
    """Issue 25, item 6: MAVSDK and QGroundControl send a takeoff's yaw as NaN; their retry
    (confirmation 1) was compared with ==, NaN != NaN, and run again: "already flying"."""
    h = Harness()
    h.command(176, 1, 4)
    h.command(400, 1)
    assert h.command(22, 0, 0, 0, math.nan, 0, 0, 5.0)[0].result == ACCEPTED
    assert h.command(22, 0, 0, 0, math.nan, 0, 0, 5.0, confirmation=1)[0].result == ACCEPTED
    assert h.command(22, 0, 0, 0, math.nan, 0, 0, 6.0, confirmation=1)[0].result == FAILED


def test_modes_by_command_and_by_set_mode_message():
    h = Harness()
    for number, mode in identity.MODE_BY_NUMBER.items():
        if mode is Mode.AUTO:  # refused without a mission, as ArduCopter refuses it
            h.send(h.mav.command_long_encode(1, 1, 176, 0, 1, number, 0, 0, 0, 0, 0))
            msgs = h.received()
            assert [m.result for m in msgs if m.get_type() == "COMMAND_ACK"] == [FAILED]
            assert any("mission is empty" in t for t in h.texts(msgs))
            continue
        assert h.command(176, 1, number)[0].result == ACCEPTED
        assert h.fc.mode is mode
    assert h.command(176, 1, 1)[0].result == DENIED  # ACRO: not available
    assert h.command(176, 0, 4)[0].result == DENIED  # no custom-mode flag
    h.send(h.mav.set_mode_encode(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4))
    (ack,) = h.received("COMMAND_ACK")
    assert ack.command == M.MAVLINK_MSG_ID_SET_MODE and ack.result == ACCEPTED
    assert h.fc.mode is Mode.GUIDED


def test_land_descends_and_disarms_on_the_ground():
    h = Harness({"LAND_SPEED": 100})
    h.take_off(5.0)
    assert h.command(21, 0, 0, 0, math.nan)[0].result == ACCEPTED  # MAVSDK sends yaw NaN
    h.run(3.0)
    assert 1.0 < h.fc.state[2] < 3.5
    msgs = h.run(6.0)
    assert not h.fc.armed and h.fc.state[2] == 0.0
    assert "Disarming motors" in h.texts(msgs)  # ArduCopter's words
    assert h.fc.last_disarm == "landed"  # by the land detector


def test_rtl_climbs_returns_home_and_lands():
    h = Harness({"RTL_ALT": 800, "LAND_SPEED": 200})
    h.take_off(4.0)
    h.send(
        h.mav.set_position_target_local_ned_encode(
            0, 1, 1, 1, 2552, 5.0, 3.0, -4.0, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    h.run(6.0)
    assert h.command(20)[0].result == ACCEPTED
    peak = 0.0
    for _ in range(30):
        h.run(1.0)
        peak = max(peak, h.fc.state[2])
        if not h.fc.armed:
            break
    assert peak == pytest.approx(8.0, abs=0.3)
    assert not h.fc.armed
    assert math.hypot(h.fc.state[0], h.fc.state[1]) < 0.3


def test_brake_and_loiter_hold_position():
    h = Harness()
    h.take_off(5.0)
    h.send(
        h.mav.set_position_target_local_ned_encode(
            0, 1, 1, 1, 2552, 10.0, 0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )
    h.run(2.0)
    v = h.fc.state[6]
    assert v > 1.0
    assert h.command(176, 1, 17)[0].result == ACCEPTED  # BRAKE, as MAVSDK's offboard stop
    x_brake = h.fc.state[0]
    xs = []
    for _ in range(50):
        h.run(0.1)
        xs.append(h.fc.state[0])
    assert all(b >= a - 1e-3 for a, b in itertools.pairwise(xs))  # no turning back
    stop = x_brake + 2 * v / 8.0 + v * v / (2 * 3.0)  # filter lag, then braking at 3 m/s²
    assert xs[-1] == pytest.approx(stop, abs=0.3) and abs(h.fc.state[6]) < 0.01
    assert h.command(176, 1, 5)[0].result == ACCEPTED
    x_loiter = h.fc.state[0]
    h.run(3.0)
    assert h.fc.state[0] == pytest.approx(x_loiter, abs=0.01)


def test_do_reposition_as_command_int():
    h = Harness()
    h.take_off(5.0)
    home = h.vehicle.home
    lat, lon, _ = home.geodetic(3.0, -2.0, 0.0)
    acks = h.command_int(
        192,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        -1,
        1,
        0,
        math.nan,
        round(lat * 1e7),
        round(lon * 1e7),
        6.0,
    )
    assert acks[0].result == ACCEPTED
    h.run(6.0)
    x = h.fc.state
    assert (x[0], -x[1], x[2]) == pytest.approx((3.0, -2.0, 6.0), abs=0.05)
    # outside GUIDED without the change-mode flag: denied
    h.command(176, 1, 5)
    acks = h.command_int(
        192,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        -1,
        0,
        0,
        0,
        round(lat * 1e7),
        round(lon * 1e7),
        6.0,
    )
    assert acks[0].result == DENIED


# --- setpoints --------------------------------------------------------------------------------


def _local(h, mask, frame=1, pos=(1.0, 0.0, -5.0), vel=(0, 0, 0), yaw=0.0, yaw_rate=0.0):
    h.send(
        h.mav.set_position_target_local_ned_encode(
            0, 1, 1, frame, mask, *pos, *vel, 0, 0, 0, yaw, yaw_rate
        )
    )
    return h.texts()


def test_local_ned_setpoints_accepted_and_refused_fields():
    h = Harness()
    h.take_off(5.0)
    h.received()
    assert _local(h, 2552) == []
    assert h.fc.guided.submode == "pos"
    assert _local(h, 0x0DC7, vel=(1, 0, 0)) == []  # velocity: flown now
    assert h.fc.guided.submode == "vel"
    assert any("frame 3" in t for t in _local(h, 2552, frame=3))
    assert any("not finite" in t for t in _local(h, 2552, pos=(math.nan, 0, -5)))
    assert any("needs velocity" in t for t in _local(h, 0x0C38))  # position + acceleration
    assert any("no position" in t for t in _local(h, 0x0FFF))
    assert any("force" in t for t in _local(h, 0x0E3F))  # FORCE with acceleration
    assert any("above 1000" in t for t in _local(h, 0x0DC7, vel=(2000, 0, 0)))
    assert h.vehicle.counters["rejected_setpoints"] == 6
    assert h.fc.guided.submode == "hold"  # a refusal brakes and holds, as ArduCopter
    # LOCAL_OFFSET_NED is relative to the current position
    h.run(6.0)
    y0 = h.fc.state[1]
    _local(h, 2552, frame=7, pos=(0.0, 2.0, 0.0))
    assert h.fc.sim.reference.y == pytest.approx(y0 - 2.0, abs=0.02)  # 2 m east = -2 m west


def test_setpoints_outside_guided_or_on_the_ground_are_refused():
    h = Harness()
    assert any("not GUIDED" in t for t in _local(h, 2552))
    h.command(176, 1, 4)
    h.command(400, 1)
    assert any("take off first" in t for t in _local(h, 2552))


def test_global_int_setpoint():
    h = Harness()
    h.take_off(5.0)
    lat, lon, _ = h.vehicle.home.geodetic(-2.0, 1.0, 0.0)
    h.send(
        h.mav.set_position_target_global_int_encode(
            0,
            1,
            1,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            2552,
            round(lat * 1e7),
            round(lon * 1e7),
            7.0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        )
    )
    h.run(6.0)
    x = h.fc.state
    assert (x[0], -x[1], x[2]) == pytest.approx((-2.0, 1.0, 7.0), abs=0.05)


def test_attitude_target_is_the_papers_attitude_step_with_altitude_held():
    from quad_sitl.mavlink_io.frames import quaternion_from_euler

    h = Harness()
    h.take_off(10.0)
    q = quaternion_from_euler(0.0, -0.2, 0.0)  # pitch 0.2 rad nose down
    h.send(h.mav.set_attitude_target_encode(0, 1, 1, 0b00000111, q, 0, 0, 0, 0.5))
    msgs = h.run(2.0)
    att = [m for m in msgs if m.get_type() == "ATTITUDE"][-1]
    assert att.pitch == pytest.approx(-0.2, abs=0.01)
    assert h.fc.state[2] == pytest.approx(10.0, abs=0.3)  # altitude held
    assert h.fc.state[6] > 1.0  # horizontal loop released: it accelerates north
    h.send(h.mav.set_attitude_target_encode(0, 1, 1, 0b001, q, 0.3, 0, 0, 0.5))
    assert any("body rates" in t for t in h.texts())


# --- FTP, targeting, failsafe, statustext ------------------------------------------------------


def test_ftp_open_is_nakked_file_not_found():
    h = Harness()
    h.received()
    payload = bytearray(251)
    payload[0:2] = (7).to_bytes(2, "little")
    payload[3] = 4  # OpenFileRO
    payload[12:24] = b"@PARAM/param"
    h.send(h.mav.file_transfer_protocol_encode(0, 1, 1, payload))
    (reply,) = h.received("FILE_TRANSFER_PROTOCOL")
    data = bytes(reply.payload)
    assert int.from_bytes(data[0:2], "little") == 8
    assert data[3] == 129 and data[5] == 4 and data[4] == 1 and data[12] == 10


def test_messages_for_another_system_or_component_are_ignored():
    h = Harness()
    h.command(176, 1, 4)
    assert h.command(400, 1, target=(2, 1)) == []
    assert h.command(400, 1, target=(1, 50)) == []
    assert not h.fc.armed
    assert h.vehicle.counters["ignored_target"] == 2
    assert h.command(400, 1, target=(0, 0))[0].result == ACCEPTED  # broadcast is for everyone


def test_gcs_heartbeat_loss_triggers_land():
    h = Harness({"FS_GCS_TIMEOUT": 2.0, "FS_GCS_ENABLE": 5})
    gcs = h.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    h.send(gcs)
    h.run(5.0)  # on the ground, a silent ground station is no emergency
    h.send(gcs)
    h.take_off(5.0, settle=0.0)
    for _ in range(12):  # 6 s of flight with heartbeats every 0.5 s: no failsafe
        h.send(gcs)
        h.run(0.5)
    assert h.fc.mode is Mode.GUIDED
    h.send(gcs)
    h.received()
    h.run(1.9)
    assert h.fc.mode is Mode.GUIDED
    msgs = h.run(0.2)
    assert h.fc.mode is Mode.LAND
    assert any("Failsafe" in t for t in h.texts(msgs))


def test_failsafe_does_not_trip_when_only_the_simulation_is_fast():
    # Wall clock frozen: the vehicle runs far faster than real time while the ground station
    # heartbeats on the wall clock, so 10 simulated seconds of silence are no loss.
    h = Harness({"FS_GCS_TIMEOUT": 2.0, "FS_GCS_ENABLE": 5}, wall_clock=lambda: 0.0)
    h.send(h.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    h.take_off(5.0, settle=10.0)
    assert h.fc.mode is Mode.GUIDED


def test_no_failsafe_without_a_ground_station():
    h = Harness({"FS_GCS_TIMEOUT": 2.0, "FS_GCS_ENABLE": 5})
    h.take_off(5.0)
    h.run(3.0)
    assert h.fc.mode is Mode.GUIDED


def test_statustext_for_pilot_events():
    h = Harness()
    h.command(176, 1, 4)
    h.command(400, 1)
    texts = h.texts(h.run(0.1))
    assert "Mode GUIDED (was LOITER)" in texts and "Arming motors" in texts


def test_garbage_bytes_are_counted_not_fatal():
    h = Harness()
    h.send_bytes(b"\xfd\x09\x00\x00\x00\xff\xbe\x00\x00\x00garbage-garbage")
    assert h.vehicle.counters["bad_frames"] >= 1
    before = h.vehicle.counters["bad_frames"]
    h.send_bytes(bytes(range(256)))
    assert h.vehicle.counters["bad_frames"] > before
    acks = h.command(512, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert acks and acks[0].result == ACCEPTED


def test_no_parameter_name_or_value_writes_outside_the_parameter_file(tmp_path):
    state = tmp_path / "state"
    state.mkdir()
    store = state / "p.parm"
    h = Harness(store_path=store)
    for name in (b"../escape", b"/etc/passwd", b"..\\x", b"POS_X_KP/../../y", b"\x00\xff"):
        h.send(h.mav.param_set_encode(1, 1, name, 1.0, M.MAV_PARAM_TYPE_REAL32))
    h.send(h.mav.param_set_encode(1, 1, b"POS_X_KP", 14.0, M.MAV_PARAM_TYPE_REAL32))
    files = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert [str(f) for f in files] == ["state/p.parm"]
    assert read_param_file(store) == {"POS_X_KP": 14.0}


def test_a_destabilising_parameter_change_is_warned():
    h = Harness()
    h.received()
    h.send(h.mav.param_set_encode(1, 1, b"ATT_D_MODE", 1.0, M.MAV_PARAM_TYPE_INT32))
    texts = h.texts()
    assert any("Warning: x loop unstable" in t for t in texts), texts
    h.send(h.mav.param_set_encode(1, 1, b"ATT_D_MODE", 0.0, M.MAV_PARAM_TYPE_INT32))
    assert not any("Warning" in t for t in h.texts())


def test_qgcs_optional_requests_are_refused_at_once_and_inert_parameters_say_so():
    h = Harness()
    h.received()
    for msg_id in (435, 397):  # AVAILABLE_MODES, COMPONENT_METADATA
        (ack,) = h.command(M.MAV_CMD_REQUEST_MESSAGE, msg_id)
        assert ack.result == M.MAV_RESULT_UNSUPPORTED  # in the same tick: never silence
    h.send(h.mav.param_request_read_encode(1, 1, b"COMPASS_OFS_X", -1))
    msgs = h.received()
    assert [m.param_value for m in msgs if m.get_type() == "PARAM_VALUE"] == [5.0]
    assert any("COMPASS_OFS_X: stored only" in t for t in h.texts(msgs))
    h.send(h.mav.param_request_read_encode(1, 1, b"RTL_ALT", -1))
    msgs = h.received()
    assert [m.param_value for m in msgs if m.get_type() == "PARAM_VALUE"] == [1500.0]
    assert not h.texts(msgs)  # a parameter that acts says nothing


def test_a_defect_in_a_handler_is_said_and_the_vehicle_flies_on(monkeypatch):
    from quad_sitl.mavlink_io import vehicle as vehicle_module

    h = Harness()
    h.vehicle.raise_errors = False  # as `quad-sitl run` has it
    h.take_off(5.0)

    def broken(v, link, msg):
        raise RuntimeError("injected")

    monkeypatch.setitem(vehicle_module.MavlinkVehicle._HANDLERS, "MISSION_REQUEST_LIST", broken)
    h.send(h.mav.mission_request_list_encode(1, 1, 0))
    msgs = h.received()
    assert any("Internal error handling MISSION_REQUEST_LIST" in t for t in h.texts(msgs))
    assert h.vehicle.counters["handler_errors"] == 1
    h.run(1.0)
    assert h.fc.armed and abs(h.fc.state[2] - 5.0) < 0.1  # still flying, still serving
    assert h.command(176, 1, 5)[0].result == M.MAV_RESULT_ACCEPTED


def test_do_set_home_by_command_long_reads_its_altitude_as_amsl():
    """Issue 25, item 1: COMMAND_LONG's DO_SET_HOME altitude was read as relative, so home at
    the vehicle's own AMSL altitude (584 m) went 584 m above the origin."""
    h = Harness()
    home = h.vehicle.home
    lat, lon, alt = home.geodetic(10.0, 0.0, 0.0)  # 10 m north, on the ground (AMSL 584 m)
    assert h.command(179, 0, 0, 0, 0, lat, lon, alt)[0].result == ACCEPTED
    assert h.fc.home[0] == pytest.approx(10.0, abs=0.5)  # float32 params: 0.2 m in latitude
    assert h.fc.home[2] == pytest.approx(0.0, abs=0.01)
    # COMMAND_INT in GLOBAL_RELATIVE_ALT: 5 m above the home it replaces
    h.command_int(179, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=round(lat * 1e7),
                  y=round(lon * 1e7), z=5.0)  # fmt: skip
    assert h.fc.home[2] == pytest.approx(5.0, abs=0.01)
