"""Recovery from large errors: no sequence of valid commands makes the vehicle oscillate.

The headless tests fly the flight controller (``autopilot.flight``) on the compiled plant step
(``tests/test_fast.py`` holds it to the Python plant), so a few hundred command sequences fit
in the suite. ``tests/test_e2e_recovery.py`` flies the same through the MAVLink vehicle.
"""

from __future__ import annotations

import copy
import math
import os

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from quad_sitl.autopilot.cascade import Cascade
from quad_sitl.autopilot.flight import FlightController, Mode
from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.autopilot.linear import circle_criterion_holds, leash_sector
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.autopilot.position import leash_scale
from quad_sitl.autopilot.recovery import (
    POSITION_TOLERANCE,
    SPEED_TOLERANCE,
    YAW_TOLERANCE,
    convergence_bound,
    tracking_time,
)
from quad_sitl.autopilot.shaping import AxisShaper, ShaperLimits
from quad_sitl.autopilot.simulation import Simulation
from quad_sitl.sitl.airframe import Airframe

AF = Airframe()
TILT = Limits().tilt_max
EAST = -math.pi / 2  # paper yaw of a vehicle facing east (MAVLink yaw +90°)


def hovering(params: dict | None = None, altitude: float = 10.0) -> FlightController:
    fc = FlightController(ParameterSet(params or {}), backend="numba")
    fc.set_mode(Mode.GUIDED)
    assert fc.arm()[0] and fc.takeoff(altitude)[0]
    run(fc, 10.0)
    return fc


def run(fc: FlightController, seconds: float) -> None:
    for _ in range(round(seconds / fc.sim.plant.dt)):
        fc.step()


def converged(fc: FlightController) -> bool:
    x, ref = fc.state, fc.sim.reference
    error = math.dist(x[:3], (ref.x, ref.y, ref.z))
    speed = math.hypot(x[6], x[7], x[8])
    yaw = abs((x[5] - ref.psi + math.pi) % (2 * math.pi) - math.pi)
    return error < POSITION_TOLERANCE and speed < SPEED_TOLERANCE and yaw < YAW_TOLERANCE


def assert_converges_by_bound(fc: FlightController, hold: float = 2.0) -> float:
    """Fly to the convergence bound computed now, then check the vehicle stays converged for
    ``hold`` seconds (checked every 20 ms); returns the bound."""
    ref = fc.sim.reference
    bound = convergence_bound(fc.sim.cascade, (ref.x, ref.y, ref.z), ref)
    run(fc, bound)
    assert fc.armed, "the vehicle disarmed (a fault) instead of converging"
    for _ in range(round(hold / 0.02)):
        assert converged(fc), f"not converged {bound:.1f} s after the command: {fc.state}"
        run(fc, 0.02)
    return bound


# --- the mechanisms -----------------------------------------------------------------------


def test_a_shaper_started_moving_keeps_the_motion_it_was_given():
    lim = ShaperLimits()
    s = AxisShaper()
    s.reset(1.0, 4.0, -2.0, lim)
    s.update(100.0, 1e-4, lim)  # a far target: the square-root stage is at its limits
    assert s.v == pytest.approx(4.0, abs=1e-3) and s.a == pytest.approx(-2.0, abs=0.05)


def test_shift_moves_the_reference_and_keeps_its_acceleration():
    lim = ShaperLimits()
    a, b = AxisShaper(), AxisShaper()
    for s in (a, b):
        s.reset(0.0, 1.0, 1.5, lim)
        s.update(5.0, 0.004, lim)
    b.shift(0.3, -0.2, lim)
    a.update(5.0, 1e-9, lim)  # an instant later: the filter's acceleration from its state
    b.update(5.0, 1e-9, lim)
    assert b.a == pytest.approx(a.a, abs=1e-6)
    assert (b.r - a.r, b.v - a.v) == pytest.approx((0.3, -0.2), abs=1e-6)


def test_leash_scale_bounds_the_demand_and_leaves_small_errors_alone():
    g = Gains()
    assert leash_scale(0.01, 0.0, 0.0, 0.01, g, 3.0) == 1.0
    s = leash_scale(2.0, 5.0, -1.0, 0.0, g, 3.0)
    demand = math.hypot(g.x_kp * 2 * s + g.x_kd * 5 * s, g.y_kp * -1 * s)
    assert demand == pytest.approx(3.0)
    assert leash_scale(2.0, 5.0, -1.0, 0.0, g, 0.0) == 1.0  # off


def test_every_entry_into_position_control_starts_from_the_vehicle():
    fc = hovering()
    assert fc.attitude_step(0.2, 0.0)[0]
    run(fc, 2.0)
    x = fc.state
    assert math.hypot(x[6], x[7]) > 3.0
    assert fc.goto(x[0], x[1], x[2])[0]
    sx, sy, _ = fc.sim.cascade.shapers
    assert (sx.r, sy.r, sx.v, sy.v) == pytest.approx((x[0], x[1], x[6], x[7]))
    assert fc.attitude_step(0.0, -0.2)[0]
    run(fc, 1.0)
    x = fc.state
    fc.set_mode(Mode.LOITER)
    sx, sy, sz = fc.sim.cascade.shapers
    assert (sx.r, sy.r, sx.v, sy.v, sz.v) == pytest.approx((x[0], x[1], x[6], x[7], x[8]))


def test_the_leash_makes_the_tilt_limit_a_sector_the_circle_criterion_accepts():
    g, lim = Gains(), Limits()
    delay = 1 / 250 + 1 / 500  # s: a position and an attitude period, lumped
    k1 = leash_sector(lim)
    assert k1 == pytest.approx(math.tanh(6.0) / 6.0)
    assert circle_criterion_holds(g, lim, AF, k1, delay)
    # Without the leash the sector reaches 0; the criterion fails well before that.
    assert leash_sector(Limits(leash=0.0)) == 0.0
    assert not circle_criterion_holds(g, lim, AF, 0.09, delay)
    # A leash three times as long (sector 0.06) is beyond what the criterion can prove.
    assert not circle_criterion_holds(g, lim, AF, leash_sector(Limits(leash=18 * TILT)), delay)


def test_tracking_time_is_six_time_constants_of_the_slowest_pole():
    assert tracking_time(Gains(), Limits(), AF) == pytest.approx(6.0 / 3.205, rel=1e-3)


# --- the sequence of the issue and what it took -------------------------------------------


def issue_sequence(params: dict | None = None) -> FlightController:
    """Hover at 10 m facing east, roll 0.2 rad for 2 s (drifting south at about 4 m/s), then
    hold the current position facing north."""
    fc = hovering(params)
    x = fc.state
    assert fc.goto(x[0], x[1], 10.0, EAST)[0]
    run(fc, 8.0)
    assert fc.attitude_step(0.2, 0.0, EAST)[0]
    run(fc, 2.0)
    x = fc.state
    assert math.hypot(x[6], x[7]) > 3.5
    assert fc.goto(x[0], x[1], x[2], 0.0)[0]
    return fc


def test_the_issue_sequence_converges_within_its_bound():
    bound = assert_converges_by_bound(issue_sequence())
    assert bound < 12.0


def test_a_reference_left_at_rest_beside_a_moving_vehicle_needs_the_leash():
    """The leash on its own: the reference is put at rest where the vehicle is (as before
    start_from), so the PD sees the vehicle's 5 m/s as error. With the leash it converges;
    without, the saturated cascade oscillates with a growing amplitude."""
    for leash, converges in ((6.0, True), (0.0, False)):
        state = (0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        sim = Simulation(ParameterSet({"POS_LEASH": leash}), state=state, backend="numba")
        sim.cascade.reset(0.0, 0.0, 10.0)  # the reference at rest, as no entry leaves it now
        for _ in range(20_000):
            sim.step()
        x = sim.state
        ok = math.hypot(x[0], x[1]) < 0.1 and math.hypot(x[6], x[7]) < 0.1
        assert ok is converges, (leash, x[:2], x[6:8])


# --- random sequences of valid commands ---------------------------------------------------

# Documented ranges the property covers: targets within 15 m of home horizontally, 2 to 20 m
# up; offsets up to 10 m; attitude targets up to ATT_TILT_MAX, held at most 3 s (ArduCopter's
# GUID_TIMEOUT, after which it levels: issue 15); any heading; waits of up to 4 s.
ANGLE = st.floats(-math.pi, math.pi)
YAW = st.one_of(st.none(), ANGLE)
GOTO = st.tuples(st.just("goto"), st.floats(-15, 15), st.floats(-15, 15), st.floats(2, 20), YAW)
OFFSET = st.tuples(st.just("offset"), st.floats(-10, 10), st.floats(-10, 10), st.floats(-5, 5), YAW)
ATTITUDE = st.tuples(st.just("attitude"), st.floats(-TILT, TILT), st.floats(-TILT, TILT), YAW)
HEADING = st.tuples(st.just("heading"), ANGLE)
MODE = st.tuples(st.just("mode"), st.sampled_from(["GUIDED", "LOITER", "BRAKE", "RTL"]))
COMMAND = st.one_of(GOTO, OFFSET, ATTITUDE, HEADING, MODE)
FINAL = st.one_of(
    st.tuples(st.just("hold"), YAW),
    GOTO,
    st.tuples(st.just("mode"), st.sampled_from(["LOITER", "BRAKE", "GUIDED"])),
)
SEQUENCE = st.tuples(
    st.lists(st.tuples(st.floats(0.0, 4.0), COMMAND), min_size=1, max_size=5),
    st.floats(0.0, 3.0),
    FINAL,
)


def apply(fc: FlightController, cmd: tuple) -> None:
    kind = cmd[0]
    x = fc.state
    if kind == "goto":
        fc.goto(cmd[1], cmd[2], cmd[3], cmd[4])
    elif kind == "offset":
        fc.goto(x[0] + cmd[1], x[1] + cmd[2], max(x[2] + cmd[3], 1.0), cmd[4])
    elif kind == "attitude":
        fc.attitude_step(cmd[1], cmd[2], cmd[3])
    elif kind == "heading":
        ref = fc.sim.reference
        if ref.positional:
            fc.goto(ref.x, ref.y, ref.z, cmd[1])
    elif kind == "hold":
        fc.goto(x[0], x[1], x[2], cmd[1])
    elif kind == "mode":
        fc.set_mode(Mode[cmd[1]])
    else:
        raise AssertionError(kind)


_HOVERING: list[FlightController] = []


def fly(sequence) -> None:
    if not _HOVERING:
        _HOVERING.append(hovering())
    fc = copy.deepcopy(_HOVERING[0])
    commands, last_wait, final = sequence
    tilted = 0.0  # s the current attitude step has been held
    for wait, cmd in [*commands, (last_wait, None)]:
        if not fc.sim.reference.positional:  # an attitude step: at most 3 s (GUID_TIMEOUT)
            wait = min(wait, 3.0 - tilted)
            tilted += wait
        else:
            tilted = 0.0
        run(fc, wait)
        if cmd is not None:
            apply(fc, cmd)
    if fc.mode is Mode.RTL and final[0] != "mode":
        fc.set_mode(Mode.GUIDED)  # a setpoint in RTL is refused; the pilot takes GUIDED first
    apply(fc, final)
    if not fc.sim.reference.positional:  # the final hold was refused: an attitude step runs
        fc.goto(*fc.state[:3])
    assert_converges_by_bound(fc, hold=1.0)


# Found failing by this property on the code before the fix (shrunk by Hypothesis): leaving
# an attitude step put the reference at rest beside the moving vehicle.
@example(([(0.0, ("attitude", 0.0, 0.5, None))], 1.0, ("hold", None)))
# Found by this property in CI (shrunk by Hypothesis): a goto with a 2.6 rad heading change
# after an attitude step tilted the vehicle to 70° until the yaw error was leashed
# (attitude.YAW_ERROR_MAX); it converged 0.3 s after its bound.
@example(([(1.2446, ("offset", 2.7906, -3.9165, 0.0, None)),
           (1.0247, ("goto", 0.0, -11.8582, 16.4415, None)),
           (2.6823, ("offset", 8.9491, -4.5080, 0.0, -0.3360)),
           (2.1808, ("offset", 0.0, 0.0, -1.5384, None)),
           (0.6017, ("attitude", 0.0, -0.2226, None))], 2.8168,
          ("goto", 0.0, 0.0, 2.0, 2.2538)))  # fmt: skip
# Corner cases chosen by hand: the largest tilt on both axes, a half turn then a tilt, two
# far targets back to back, a tilt out of RTL.
@example(([(0.0, ("attitude", TILT, TILT, None))], 3.0, ("hold", 0.0)))
@example(([(0.0, ("heading", math.pi)), (0.5, ("attitude", -TILT, TILT, None))], 3.0,
          ("mode", "BRAKE")))  # fmt: skip
@example(([(0.0, ("goto", 15.0, -15.0, 20.0, math.pi))], 0.5, ("goto", -15.0, 15.0, 2.0, 0.0)))
@example(([(0.0, ("mode", "RTL")), (4.0, ("attitude", TILT, -TILT, None))], 3.0,
          ("mode", "LOITER")))  # fmt: skip
@settings(
    max_examples=int(os.environ.get("QUAD_SITL_SEQUENCES", "120")),  # 2000 were flown too
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(SEQUENCE)
def test_random_command_sequences_converge_within_the_bound(sequence):
    fly(sequence)


def test_cascade_reset_keeps_the_api_for_at_rest_starts():
    c = Cascade(Gains(), Limits(), AF)
    c.reset(1.0, 2.0, 3.0)
    assert c.shaped_reference == (1.0, 2.0, 3.0)
