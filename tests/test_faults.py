"""Faults: divergence stops the motors and disarms, the vehicle keeps serving; reboot."""

import math

import pytest
from quad_sitl.autopilot.flight import Mode

from tests.mavlink_harness import Harness, M


def _still_serving(h):
    h.received()
    h.send(h.mav.param_request_read_encode(1, 1, b"POS_X_KP", -1))
    (v,) = h.received("PARAM_VALUE")
    assert v.param_value == 13.0


@pytest.mark.parametrize(
    "damage, reason",
    [
        (lambda x: (*x[:3], math.nan, *x[4:]), "not finite"),
        (lambda x: (*x[:4], 1.6, *x[5:]), "runaway attitude"),
        (lambda x: (*x[:9], 80.0, *x[10:]), "runaway attitude"),
    ],  # rate, or tilt 20 ms on
)
def test_divergence_disarms_and_keeps_serving(damage, reason):
    h = Harness()
    h.take_off(5.0)
    h.fc.sim.plant.state = damage(h.fc.sim.plant.state)
    msgs = h.run(0.1)
    assert not h.fc.armed
    assert all(math.isfinite(v) for v in h.fc.state)
    texts = h.texts(msgs)
    assert any(reason in t and "motors stopped" in t for t in texts), texts
    crit = [
        m for m in msgs if m.get_type() == "STATUSTEXT" and m.severity == M.MAV_SEVERITY_CRITICAL
    ]
    assert crit
    h.run(2.0)  # telemetry of a finite state keeps flowing
    assert h.vehicle.counters["telemetry_errors"] == 0
    _still_serving(h)


def test_hard_landing_is_a_crash():
    h = Harness({"FS_CRASH_SPEED": 3.0})
    h.take_off(10.0, settle=8.0)
    h.fc.sim.armed = False  # the motors quit: a free fall from 10 m
    h.run(2.0)
    h.fc.sim.armed = True
    msgs = h.run(0.1)
    assert not h.fc.armed
    assert any("hit the ground at 14" in t for t in h.texts(msgs))
    _still_serving(h)


def test_normal_landing_is_not_a_crash():
    h = Harness({"LAND_SPEED": 200})
    h.take_off(5.0)
    h.command(21)
    msgs = h.run(6.0)
    assert not any("Fault" in t for t in h.texts(msgs))
    assert "Disarming motors" in h.texts(msgs) and h.fc.last_disarm == "landed"


def test_reboot_restarts_landed_at_home_with_parameters_kept():
    h = Harness()
    h.send(h.mav.param_set_encode(1, 1, b"POS_Z_KP", 21.0, M.MAV_PARAM_TYPE_REAL32))
    h.take_off(5.0)
    assert h.command(246, 1)[0].result == 2  # DENIED while flying
    h.command(21)
    h.run(15.0)
    assert not h.fc.armed
    assert h.command(246, 2)[0].result == 3  # shutdown: UNSUPPORTED
    assert h.command(246, 1)[0].result == 0
    assert h.fc.t == 0.0 and h.fc.mode is Mode.LOITER and h.fc.state == (0.0,) * 12
    assert h.fc.params["POS_Z_KP"] == 21.0
    msgs = h.run(1.1)
    assert [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert h.command(176, 1, 4)[0].result == 0 and h.command(400, 1)[0].result == 0
