"""Bad input: structure-aware fuzzing in process, and 100 000 datagrams over real UDP."""

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.flight import Mode
from quad_sitl.autopilot.params import PARAMS, SPECS

from tests.mavlink_harness import Harness

M = mavlink
weird = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.sampled_from([0.0, -1.0, 1.0, 1e30, -1e30, math.nan, math.inf, -math.inf, 21196.0]),
)
small_int = st.integers(min_value=0, max_value=255)


def _bad_param_value(name: str) -> st.SearchStrategy:
    s = SPECS.get(name)
    bad = [math.nan, math.inf, -math.inf]
    if s is not None:
        bad += [s.minimum - 1.0, s.maximum + 1.0, s.maximum * 10 + 1]
    return st.sampled_from(bad)


names = st.sampled_from([p.name for p in PARAMS] + ["NOPE", "", "A" * 16, "../../etc/x"])


@st.composite
def hostile_message(draw):
    c = M.MAVLink(None, srcSystem=draw(small_int), srcComponent=draw(small_int))
    ts, tc = (
        draw(st.sampled_from([(1, 1), (0, 0), (2, 1), (1, 7)])) if draw(st.booleans()) else (1, 1)
    )
    kind = draw(
        st.sampled_from(
            [
                "cmd",
                "cmd_int",
                "local",
                "global",
                "att",
                "param_set",
                "param_read",
                "stream",
                "mode",
                "ftp",
                "rc",
                "manual",
                "mission_count",
                "mission_item",
                "mission_item_float",
                "mission_request",
                "mission_misc",
            ]
        )
    )
    f = [draw(weird) for _ in range(16)]
    cmd = draw(st.sampled_from([400, 22, 21, 20, 176, 192, 511, 512, 520, 410, 246, 12345, 300,
                                224, 178, 115, 179]))  # fmt: skip
    if kind == "cmd":
        return c.command_long_encode(ts, tc, cmd, draw(small_int), *f[:7])
    if kind == "cmd_int":
        return c.command_int_encode(
            ts,
            tc,
            draw(small_int),
            cmd,
            0,
            0,
            *f[:4],
            draw(st.integers(-(2**31), 2**31 - 1)),
            draw(st.integers(-(2**31), 2**31 - 1)),
            f[4],
        )
    # the masks clients send, and any other; the frames ArduCopter takes, and any other
    mask = draw(st.one_of(st.sampled_from(CLIENT_MASKS), st.integers(0, 65535)))
    frame = draw(st.one_of(st.sampled_from([1, 7, 8, 9, 0, 3, 5, 6]), small_int))
    i32 = st.integers(-(2**31), 2**31 - 1)
    if kind == "local":
        return c.set_position_target_local_ned_encode(0, ts, tc, frame, mask, *f[:11])
    if kind == "rc":
        pwm = st.one_of(st.sampled_from([0, 65535, 65534, 799, 800, 1500, 2200, 2201]),
                        st.integers(0, 65535))  # fmt: skip
        return c.rc_channels_override_encode(ts, tc, *[draw(pwm) for _ in range(18)])
    if kind == "manual":
        axis = st.one_of(st.sampled_from([-1001, -1000, 0, 1000, 1001, 32767, -32768]),
                         st.integers(-32768, 32767))  # fmt: skip
        return c.manual_control_encode(ts, draw(axis), draw(axis), draw(axis), draw(axis),
                                       draw(st.integers(0, 65535)))  # fmt: skip
    kind_list = draw(st.sampled_from([0, 1, 2, 3, 255]))
    if kind == "mission_count":
        return c.mission_count_encode(ts, tc, draw(st.integers(0, 65535)), kind_list)
    if kind == "mission_item":
        return c.mission_item_int_encode(ts, tc, draw(st.integers(0, 8)), frame,
                                         draw(st.sampled_from(MISSION_COMMANDS)),
                                         draw(st.sampled_from([0, 1, 2, 3])), draw(small_int),
                                         *f[:4], draw(i32), draw(i32), f[4], kind_list)  # fmt: skip
    if kind == "mission_item_float":
        return c.mission_item_encode(ts, tc, draw(st.integers(0, 8)), frame,
                                     draw(st.sampled_from(MISSION_COMMANDS)),
                                     draw(st.sampled_from([0, 1, 2, 3])), draw(small_int),
                                     *f[:7], kind_list)  # fmt: skip
    if kind == "mission_request":
        return c.mission_request_int_encode(ts, tc, draw(st.integers(0, 65535)), kind_list)
    if kind == "mission_misc":
        which = draw(st.sampled_from(["clear", "current", "partial", "ack", "list"]))
        seq = draw(st.integers(-1, 65535))
        if which == "clear":
            return c.mission_clear_all_encode(ts, tc, kind_list)
        if which == "current":
            return c.mission_set_current_encode(ts, tc, max(seq, 0))
        if which == "partial":
            return c.mission_write_partial_list_encode(ts, tc, draw(st.integers(-32768, 32767)),
                                                       draw(st.integers(-32768, 32767)),
                                                       kind_list)  # fmt: skip
        if which == "ack":
            return c.mission_ack_encode(ts, tc, draw(small_int), kind_list)
        return c.mission_request_list_encode(ts, tc, kind_list)
    if kind == "global":
        return c.set_position_target_global_int_encode(
            0,
            ts,
            tc,
            draw(small_int),
            draw(st.integers(0, 65535)),
            draw(st.integers(-(2**31), 2**31 - 1)),
            draw(st.integers(-(2**31), 2**31 - 1)),
            *f[:9],
        )
    if kind == "att":
        return c.set_attitude_target_encode(0, ts, tc, draw(small_int), f[:4], *f[4:8])
    if kind == "param_set":
        name = draw(names)
        return c.param_set_encode(
            ts, tc, name.encode(), draw(_bad_param_value(name)), draw(small_int)
        )
    if kind == "param_read":
        return c.param_request_read_encode(
            ts, tc, draw(names).encode(), draw(st.integers(-32768, 32767))
        )
    if kind == "stream":
        return c.request_data_stream_encode(
            ts, tc, draw(small_int), draw(st.integers(0, 65535)), draw(small_int)
        )
    if kind == "mode":
        return c.set_mode_encode(ts, draw(small_int), draw(st.integers(0, 2**32 - 1)))
    return c.file_transfer_protocol_encode(0, ts, tc, [draw(small_int) for _ in range(251)])


CLIENT_MASKS = [0x0DF8, 0x0FF8, 0x09F8, 0x0FC7, 0x09C7, 0x05C7, 0x09C0, 0x0C3F, 0x0000, 0x0C07,
                0xFFF8, 0x0C38, 0x0E3F]  # fmt: skip
MISSION_COMMANDS = [16, 17, 18, 19, 20, 21, 22, 93, 112, 114, 115, 177, 178, 179, 195, 197,
                    5000, 5001, 5002, 5003, 5004, 5100, 9999]  # fmt: skip
HOVER = (0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _harness() -> Harness:
    """A vehicle hovering at 5 m in GUIDED, fresh for each example, so that a failing example
    replays, and shrinks, on the same vehicle it failed on (armed in the air, as a forced
    arm does, rather than flown up: a takeoff per example would cost seconds)."""
    h = Harness()
    h.fc.sim.reset_state(HOVER)
    h.fc.set_mode(Mode.GUIDED)
    assert h.fc.arm(force=True)[0] and h.fc.flying
    return h


@settings(max_examples=1500, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.lists(hostile_message(), min_size=1, max_size=5))
def test_hostile_messages_never_reach_the_controllers(msgs):
    h = _harness()
    for msg in msgs:
        h.send(msg)
    h.run(0.01)
    h.received()
    ref = h.fc.sim.reference
    for v in (ref.x, ref.y, ref.z, ref.psi, ref.phi, ref.theta, ref.vx, ref.vy, ref.vz,
              ref.psi_rate):  # fmt: skip
        assert math.isfinite(v)
    assert math.isfinite(ref.thrust)
    for name, value in h.fc.params.items():
        s = SPECS[name]
        assert math.isfinite(value) and s.minimum <= value <= s.maximum, name
    assert all(math.isfinite(v) for v in h.fc.state)


@pytest.mark.slow
@pytest.mark.xdist_group("cores")  # measures the loop's timing
def test_100k_datagrams_leave_the_vehicle_flying(tmp_path):
    from quad_sitl.tools.selftest import fuzz

    f = fuzz(tmp_path, n=100_000)
    print(f"\nfuzz: {f}")  # the loop rate it held is a benchmark: quad-sitl selftest
    assert f["datagrams"] == 100_000 and f["crashes"] == 0
    assert f["answers"] and f["flies"]


def test_a_stall_caught_up_holds_the_rate_and_a_lag_does_not():
    from quad_sitl.tools.selftest import loop_timing

    stall = {"SPEEDUP": [1.0, 0.9, 1.1, 1.0], "CLOCK_ERR": [0.5, -98.0, 0.4, 0.6]}
    assert loop_timing(stall)["held"] and loop_timing(stall)["speedup_min"] == 0.9
    lag = {"SPEEDUP": [0.95] * 5, "CLOCK_ERR": [-50.0, -100.0, -150.0, -200.0, -250.0]}
    assert not loop_timing(lag)["held"]
    behind = {"SPEEDUP": [1.0, 1.0, 0.99], "CLOCK_ERR": [0.0, -60.0, -130.0]}
    assert not loop_timing(behind)["held"]  # on rate on average, but it never caught up
    assert not loop_timing({})["held"]  # no reports: nothing shows the loop ran


FENCE_KINDS = [5000, 5001, 5002, 5003, 5004]


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.lists(st.tuples(st.sampled_from(FENCE_KINDS), st.integers(-2, 7),
                          st.floats(-80.0, 80.0), st.floats(-80.0, 80.0)),
                max_size=12))  # fmt: skip
def test_fence_uploads_with_any_vertex_counts_store_only_valid_fences(shapes):
    """Whole fence uploads of arbitrary shapes, counts and orders: each gets one MISSION_ACK,
    and the vehicle stores a fence only when it is one ArduPilot would store."""
    from quad_sitl.autopilot.fence import fence_refusal
    from quad_sitl.autopilot.mission import Item
    from quad_sitl.mavlink_io.frames import Home

    from tests.test_mission import FENCE, upload

    home = Home()
    items = []
    for command, count, north, east in shapes:
        lat, lon, _ = home.geodetic(north, east, 0.0)
        items.append(Item(command, 0, float(count) * (10.0 if command in (5003, 5004) else 1.0),
                          x=lat, y=lon))  # fmt: skip
    h = Harness()
    msgs = upload(h, items, FENCE)
    acks = [m for m in msgs if m.get_type() == "MISSION_ACK"]
    assert len(acks) == 1
    if acks[0].type == M.MAV_MISSION_ACCEPTED:
        assert fence_refusal(h.fc.mission.fence) is None
        polygons, i = 0, 0
        while i < len(items):  # a valid list: each polygon is param1 vertices in a row
            step = int(items[i].param1) if items[i].command in (5001, 5002) else 1
            polygons += items[i].command == 5001
            i += step
        assert len(h.fc.fence.inclusion) == polygons
    else:
        assert h.fc.mission.fence == []  # the fence before the upload: none
    assert h.fc.arm(force=False) is not None  # the vehicle still answers


@settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.integers(-3, 8), st.integers(-3, 8), st.lists(st.sampled_from(MISSION_COMMANDS),
                                                          max_size=6))  # fmt: skip
def test_partial_writes_keep_the_mission_whole(first, last, commands):
    """MISSION_WRITE_PARTIAL_LIST with any bounds and items: one ack, the mission's length
    unchanged, and only the items in bounds replaced."""
    from tests.test_mission import MISSION, REL, upload, wp

    h = Harness()
    base = [wp(10.0 * i, 0.0, 5.0) for i in range(1, 6)]
    acks = [m for m in upload(h, base) if m.get_type() == "MISSION_ACK"]
    assert acks[-1].type == M.MAV_MISSION_ACCEPTED
    before = list(h.fc.mission.items)
    h.received()
    h.send(h.mav.mission_write_partial_list_encode(1, 1, first, last, MISSION))
    msgs = h.received()
    for command in commands:
        req = [m for m in msgs if m.get_type() == "MISSION_REQUEST"]
        if not req:
            break
        it = wp(1.0, 1.0, 7.0, command=command)
        h.send(h.mav.mission_item_int_encode(1, 1, req[-1].seq, REL, it.command, 0, 1, 0, 0,
                                             0, 0, round(it.x * 1e7), round(it.y * 1e7), it.z,
                                             MISSION))  # fmt: skip
        msgs = h.received()
    assert len(h.fc.mission.items) == len(before)
    acks = [m for m in msgs if m.get_type() == "MISSION_ACK"]
    if acks and acks[-1].type == M.MAV_MISSION_ACCEPTED:
        changed = [i + 1 for i, (a, b) in enumerate(zip(before, h.fc.mission.items,
                                                        strict=True)) if a != b]  # fmt: skip
        end = first if last == -1 else last  # -1: the start item alone, as the vehicle reads it
        assert all(first <= seq <= end for seq in changed)
    else:
        assert h.fc.mission.items == before


# --- coverage-guided fuzzing (tools/fuzz.py, atheris) ---------------------------------------


def test_every_input_of_the_corpus_runs_clean_on_fresh_vehicles():
    """The seeds (real traffic of MAVProxy, MAVSDK and QGroundControl-style flights) and every
    input the fuzzer kept, each on fresh vehicles: no exception, nothing non-finite."""
    from quad_sitl.tools.fuzz import CORPUS, Target, replay

    files = sorted(CORPUS.iterdir())
    assert len(files) > 50
    assert replay(files) == []
    t = Target(reset_every=10**9)
    for f in files:
        t.one_input(f.read_bytes())
    assert t.stats.messages > 5 * len(files) // 2  # the seeds carry real messages


def test_the_seeds_reach_the_handlers_signed_and_unsigned():
    from quad_sitl.tools.fuzz import CORPUS, Target

    t = Target(reset_every=10**9)
    for f in sorted(CORPUS.glob("tlog-signed-*")):
        t.one_input(f.read_bytes())
    counters = t.signed[0].signing.counters
    assert counters["accepted"] > 50 and counters["unsigned_rejected"] == 0, counters
    for f in sorted(CORPUS.glob("qgc-*")):
        t.one_input(f.read_bytes())
    plain = t.plain[0]
    assert plain.fc.armed and plain.fc.flying  # the QGC-style session armed and took off
    assert len(plain.fc.mission.lists()[1]) == 4  # its fence arrived whole


def test_a_non_finite_reference_or_state_is_a_finding():
    from quad_sitl.tools.fuzz import NonFiniteError, Target, check_finite

    t = Target()
    vehicle = t.plain[0]
    check_finite(vehicle)
    vehicle.fc.sim.reset_state((math.nan,) * 12)
    with pytest.raises(NonFiniteError, match="state is not finite"):
        check_finite(vehicle)


def test_a_handler_exception_is_a_crash_for_the_fuzzer():
    """The vehicle counts a handler's exception and flies on; the fuzzer must see it."""
    from quad_sitl.tools.fuzz import Target, encode

    t = Target()
    vehicle = t.plain[0]

    def broken(self, link, msg):
        raise ZeroDivisionError("a bug")

    vehicle._HANDLERS = {**vehicle._HANDLERS, "PARAM_REQUEST_LIST": broken}
    mk = M.MAVLink(None, srcSystem=255, srcComponent=190)
    data = encode([(mk.param_request_list_encode(1, 1).pack(mk), 0, False)])
    with pytest.raises(ZeroDivisionError):
        t.one_input(data)


@pytest.mark.slow
def test_the_fuzzer_runs_from_the_command_line_and_finds_no_crash(tmp_path):
    """CI's smoke run of ``quad-sitl selftest --fuzz``: 20 s from the repository's corpus."""
    import re
    import subprocess

    from quad_sitl.tools.child import cli_command

    out = subprocess.run(cli_command("selftest", "--fuzz", "20"), capture_output=True,
                         text=True, timeout=180, cwd=tmp_path)  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    m = re.search(r"fuzz: (\d+) executions in (\d+) s \((\d+)/s.*coverage (\d+) edges, "
                  r"([\d.]+) % of mavlink_io's lines.*crashes (\d+)", out.stdout)  # fmt: skip
    assert m, out.stdout
    runs, _, _rate, edges, lines, crashes = m.groups()
    assert int(runs) > 2000 and int(edges) > 500 and float(lines) > 40, out.stdout
    assert crashes == "0"
