"""The battery: the pack model against hand arithmetic, its telemetry as ArduPilot sends it, its
failsafe, and the readiness QGroundControl reads (SYS_STATUS, HEARTBEAT)."""

import math

import pytest
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.battery import Battery, PackSpec, cell_voltage, rotor_power

from tests.mavlink_harness import Harness, M

G = 9.81


def hover_power() -> float:
    """Electrical power [W] at hover: 4·k_tau·w³ over the efficiency, w from m·g = 4·k_f·w²."""
    a = Airframe()
    w = math.sqrt(a.mass * G / (4 * a.k_f))
    return 4 * a.k_tau * w**3 / PackSpec().efficiency


def test_cell_curve_meets_sitls_points():
    assert cell_voltage(1.0) == pytest.approx(4.173)
    assert cell_voltage(0.5) == pytest.approx(3.742)
    assert cell_voltage(0.02) == pytest.approx(3.091)
    assert cell_voltage(0.25) == pytest.approx((3.62 + 3.68) / 2)


def test_pack_drains_by_the_rotors_power_and_sags_under_current():
    spec = PackSpec(voltage=12.6, capacity_ah=3.3, resistance=0.02, efficiency=0.7)
    b = Battery(spec)
    a = Airframe()
    w = math.sqrt(a.mass * G / (4 * a.k_f))
    for _ in range(1000):
        b.step([w] * 4, a.k_tau, 0.01)  # 10 s
    p = rotor_power([w] * 4, a.k_tau) / 0.7
    assert b.energy_j == pytest.approx(p * 10.0, rel=1e-9)
    # terminal voltage = rest - I·R with I = P / terminal
    assert b.current * (b.resting_voltage - b.current * 0.02) == pytest.approx(p, rel=1e-5)
    assert b.used_ah == pytest.approx(b.current * 10 / 3600, rel=0.01)
    assert b.voltage < b.resting_voltage - 0.9 * b.current * 0.02  # sag shows, filtered
    assert b.remaining_pct == round(100 * (1 - b.used_ah / 3.3))


def test_battery_status_and_sys_status_carry_the_pack():
    h = Harness({"SIM_BATT_CAP_AH": 3.3})
    msgs = h.run(1.2)
    bs = [m for m in msgs if m.get_type() == "BATTERY_STATUS"][-1]
    assert bs.voltages[0] == 12600  # full: SIM_BATT_VOLTAGE, as SITL reports it
    assert list(bs.voltages[1:]) == [65535] * 9
    assert bs.current_battery == 0 and bs.current_consumed == 0 and bs.battery_remaining == 100
    h.take_off(10.0, settle=10.0)
    msgs = h.run(1.2)
    bs = [m for m in msgs if m.get_type() == "BATTERY_STATUS"][-1]
    ss = [m for m in msgs if m.get_type() == "SYS_STATUS"][-1]
    amps = hover_power() / (bs.voltages[0] / 1000)
    assert bs.current_battery / 100 == pytest.approx(amps, rel=0.05)
    assert bs.current_consumed > 0 and bs.energy_consumed > 0
    assert ss.voltage_battery == bs.voltages[0] and ss.current_battery == bs.current_battery
    assert ss.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_BATTERY
    assert ss.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_BATTERY


def test_no_monitor_means_unknown_battery_fields():
    h = Harness({"BATT_MONITOR": 0})
    msgs = h.run(1.2)
    ss = [m for m in msgs if m.get_type() == "SYS_STATUS"][-1]
    assert (ss.voltage_battery, ss.current_battery, ss.battery_remaining) == (65535, -1, -1)
    assert not ss.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_BATTERY


def test_low_battery_failsafe_returns_and_is_said():
    # a 60 mAh pack at about 12 A of hover: low (30 mAh left) after about 9 s
    h = Harness({"SIM_BATT_CAP_AH": 0.06, "BATT_CAPACITY": 60, "BATT_LOW_MAH": 30,
                 "BATT_FS_LOW_ACT": 2})  # fmt: skip
    h.take_off(10.0, settle=3.0)
    msgs = []
    for _ in range(20):
        msgs += h.run(1.0)
        if h.fc.mode.name == "RTL":
            break
    assert h.fc.mode.name == "RTL"
    assert any("Battery 1 is low" in t for t in h.texts(msgs))
    hb = [m for m in h.run(1.1) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.system_status == M.MAV_STATE_CRITICAL  # a failsafe acts


def test_ready_to_fly_is_the_prearm_bit_and_the_reason_repeats_while_disarmed():
    h = Harness({"SIM_BATT_CAP_AH": 0.01, "BATT_CAPACITY": 10, "BATT_CRT_MAH": 11})
    msgs = h.run(1.2)
    ss = [m for m in msgs if m.get_type() == "SYS_STATUS"][-1]
    assert ss.onboard_control_sensors_enabled & M.MAV_SYS_STATUS_PREARM_CHECK
    assert not ss.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert "PreArm: Battery critical" in h.texts(msgs)
    assert h.command(176, 1, 4)[0].result == 0
    h.received()
    h.send(h.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    msgs = h.received()
    assert [m.result for m in msgs if m.get_type() == "COMMAND_ACK"] == [M.MAV_RESULT_FAILED]
    assert "PreArm: Battery critical" in h.texts(msgs)
    texts = h.texts(h.run(31.0))
    assert texts.count("PreArm: Battery critical") == 1  # every 30 s, not every check
    good = Harness()
    ss = [m for m in good.run(1.2) if m.get_type() == "SYS_STATUS"][-1]
    assert ss.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK


def test_heartbeat_status_and_extended_sys_state_agree():
    h = Harness()

    def both():
        msgs = h.run(1.05)
        hb = [m for m in msgs if m.get_type() == "HEARTBEAT"][-1]
        ext = [m for m in msgs if m.get_type() == "EXTENDED_SYS_STATE"][-1]
        return hb.system_status, ext.landed_state

    assert both() == (M.MAV_STATE_STANDBY, M.MAV_LANDED_STATE_ON_GROUND)
    h.take_off(10.0)
    assert both() == (M.MAV_STATE_ACTIVE, M.MAV_LANDED_STATE_IN_AIR)
    h.command(21)
    h.run(30.0)
    assert both() == (M.MAV_STATE_STANDBY, M.MAV_LANDED_STATE_ON_GROUND)


def test_thrust_ceiling_follows_the_pack_only_when_asked():
    def ceiling(follow: int) -> float:
        h = Harness({"SIM_BATT_CAP_AH": 0.5, "SIM_BATT_THRUST": follow})
        h.take_off(5.0, settle=20.0)  # about 8 % of the pack drawn
        return h.fc.sim.plant.speed_limit

    a = Airframe()
    assert ceiling(0) == a.omega_max  # off by default: the paper's plant
    sagged = ceiling(1)
    assert sagged < a.omega_max * 0.99  # the voltage sag under load and charge lowers it
