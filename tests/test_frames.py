"""The frame conversion, pinned: paper NWU/FLU against MAVLink NED/FRD."""

import math

import pytest
from quad_sitl.mavlink_io import frames

from tests.mavlink_harness import Harness


def test_position_and_euler_conversions_are_involutions():
    assert frames.ned_from_nwu(1.0, 2.0, 3.0) == (1.0, -2.0, -3.0)
    assert frames.nwu_from_ned(*frames.ned_from_nwu(1.0, 2.0, 3.0)) == (1.0, 2.0, 3.0)
    e = frames.euler_ned_from_paper(0.1, 0.2, 0.3)
    assert e == pytest.approx((0.1, -0.2, -0.3))
    assert frames.euler_paper_from_ned(*e) == pytest.approx((0.1, 0.2, 0.3))


@pytest.mark.parametrize("rpy", [(0.1, -0.2, 0.3), (0.0, 0.0, 3.0), (-0.5, 0.4, -2.0)])
def test_quaternion_round_trip(rpy):
    q = frames.quaternion_from_euler(*rpy)
    assert sum(v * v for v in q) == pytest.approx(1.0)
    assert frames.euler_from_quaternion(q) == pytest.approx(rpy)


def test_geodetic_round_trip_and_scale():
    home = frames.Home()
    lat, lon, alt = home.geodetic(100.0, -50.0, -20.0)
    assert lat > home.lat and lon < home.lon and alt == pytest.approx(home.alt + 20.0)
    assert home.ned(lat, lon, alt) == pytest.approx((100.0, -50.0, -20.0), abs=1e-6)
    assert (lat - home.lat) * 111319.49 == pytest.approx(100.0, rel=1e-3)


def test_setpoint_north_gives_positive_x_and_climbing_gives_negative_z():
    h = Harness()
    h.take_off(5.0)
    lp = [m for m in h.run(0.3) if m.get_type() == "LOCAL_POSITION_NED"][-1]
    assert lp.z == pytest.approx(-5.0, abs=0.05)  # climbing gives negative z
    h.send(
        h.mav.set_position_target_local_ned_encode(
            0, 1, 1, 1, 2552, 1.0, 0, -5.0, 0, 0, 0, 0, 0, 0, 0.0, 0
        )
    )
    msgs = h.run(0.6)
    att = [m for m in msgs if m.get_type() == "ATTITUDE"]
    assert min(a.pitch for a in att) < -0.05  # nose down to accelerate north: negative pitch
    msgs = h.run(6.0)
    lp = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"][-1]
    assert lp.x == pytest.approx(1.0, abs=0.02) and abs(lp.y) < 0.01


def test_yaw_zero_north_and_half_pi_east():
    h = Harness()
    h.take_off(5.0)
    h.received()
    h.send(
        h.mav.set_position_target_local_ned_encode(
            0, 1, 1, 1, 2552, 0, 0, -5.0, 0, 0, 0, 0, 0, 0, math.pi / 2, 0
        )
    )
    msgs = h.run(4.0)
    att = [m for m in msgs if m.get_type() == "ATTITUDE"][-1]
    assert att.yaw == pytest.approx(math.pi / 2, abs=0.01)
    gp = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"][-1]
    assert gp.hdg == pytest.approx(9000, abs=60)


def test_pos_x_gains_act_on_north_and_pos_y_on_east():
    # With the POS_X gains zero the vehicle has no north authority; an east step still works.
    # (POS_X_KD alone would still follow the shaped reference's velocity.)
    h = Harness({"POS_X_KP": 0.0, "POS_X_KD": 0.0})
    h.take_off(5.0)
    for north, east in ((1.0, 0.0), (0.0, 1.0)):
        h.send(
            h.mav.set_position_target_local_ned_encode(
                0, 1, 1, 1, 2552, north, east, -5.0, 0, 0, 0, 0, 0, 0, 0, 0
            )
        )
        lp = [m for m in h.run(6.0) if m.get_type() == "LOCAL_POSITION_NED"][-1]
        if north:
            assert abs(lp.x) < 0.05
        else:
            assert lp.y == pytest.approx(1.0, abs=0.02)


def test_attitude_reports_body_rates_not_euler_rates():
    """The model's state holds Euler-angle rates (eq. 1); ATTITUDE's rollspeed, pitchspeed
    and yawspeed are FRD body rates. Pitched 0.5 rad and turning at 1 rad/s of yaw, the body
    rolls at sin(0.5)·1 = 0.479 rad/s, where the Euler rates show 0."""
    h = Harness()
    # Pitched nose down by 0.5 rad (paper theta = +0.5), yawing at -1 rad/s in the paper's
    # frame (+1 rad/s clockwise seen from above, MAVLink's positive yaw rate).
    x = (0.0, 0.0, 10.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0)
    p, q, r = frames.body_rates_frd(x)
    assert p == pytest.approx(math.sin(0.5) * 1.0)  # p = roll' - yaw'·sin(pitch), in NED
    assert q == pytest.approx(0.0) and r == pytest.approx(math.cos(0.5))
    h.fc.sim.reset_state(x)
    att = h.vehicle.telemetry.attitude()
    assert (att.rollspeed, att.pitchspeed, att.yawspeed) == pytest.approx((p, q, r), abs=1e-6)
    assert att.rollspeed == pytest.approx(0.479, abs=1e-3)
    # Level, body rates are the Euler rates with FRD's signs.
    level = (0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, -0.2, 0.1)
    assert frames.body_rates_frd(level) == pytest.approx((0.3, 0.2, -0.1))
