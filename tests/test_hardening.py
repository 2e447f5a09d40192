"""What a close review of the code found (issue 19), one test per defect, each of which failed
before its fix. The items a longer test covers elsewhere name it."""

from __future__ import annotations

import math
import os
import socket
import time
import tracemalloc
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.params import SPECS, ParameterSet, as_float32, read_param_file
from quad_sitl.autopilot.simulation import Simulation
from quad_sitl.mavlink_io.links import FORGET_S, Endpoint, UdpLink, free_udp_port
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.disturbance import Disturbance, DisturbanceConfig
from quad_sitl.sitl.plant import Plant

from tests.conftest import command, connect, run_cli, wait_for
from tests.mavlink_harness import Harness
from tests.test_wall_cap import Wall

M = mavlink
ROOT = Path(__file__).resolve().parents[1]


# --- 1. a user's folder cannot shadow the package; a dying child is heard ------------------


def _shadowing_folder(tmp_path: Path) -> Path:
    """A user's project with its own ``tools`` and ``autopilot`` packages."""
    for name in ("tools", "autopilot", "sitl"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text("raise ImportError('the user package')\n")
    (tmp_path / "tools" / "cli.py").write_text("raise SystemExit('the user cli')\n")
    return tmp_path


def test_commands_run_from_a_folder_with_its_own_tools_package(tmp_path):
    r = run_cli("params", "--defaults", cwd=_shadowing_folder(tmp_path))
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[1].startswith("# quad-sitl default parameters")


def test_the_demo_says_what_its_vehicle_said_when_it_died(tmp_path):
    """A vehicle that cannot start: the demo reports its error output at once, not 'no
    heartbeat within 10 s'. (tests/test_demo.py flies the demo from a shadowing folder.)"""
    planted = tmp_path / "planted"
    planted.mkdir()
    (planted / "sitecustomize.py").write_text(
        "import sys\n"
        "if 'run' in sys.argv:\n"
        "    sys.stderr.write('planted: the vehicle cannot start\\n')\n"
        "    raise SystemExit(3)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(planted)}
    t0 = time.monotonic()
    r = run_cli("demo", "--step-duration", "1", cwd=_shadowing_folder(tmp_path), env=env)
    assert r.returncode == 1
    first, *rest = r.stderr.splitlines()
    assert first.startswith("quad-sitl: error: quad-sitl run exited with status")
    assert "planted: the vehicle cannot start" in rest  # the child's own words follow
    assert time.monotonic() - t0 < 9.0  # heard at once, not after the heartbeat timeout


# --- 6. every command uses each flag it accepts, or refuses it -----------------------------


@pytest.mark.parametrize(
    "args",
    [
        ["reproduce", "--airframe", "/nonexistent.toml"],
        ["tune", "--axis", "x", "--settling", "1", "--overshoot", "2", "--airframe", "/no.toml"],
        ["poles", "--airframe", "/nonexistent.toml"],
        ["step", "--axis", "x", "--amplitude", "1", "--airframe", "/nonexistent.toml"],
    ],
)
def test_airframe_flags_are_read(args):
    r = run_cli(*args, timeout=60)
    assert r.returncode == 2 and "does not exist" in r.stderr, r.stderr


def test_params_refuses_an_airframe_it_would_not_use():
    r = run_cli("params", "--airframe", "/nonexistent.toml")
    assert r.returncode == 2 and "unrecognized arguments: --airframe" in r.stderr


def test_the_seed_table_flies_the_airframe_it_is_given():
    from quad_sitl.tools.study import SEED_CONDITIONS, seed_rows

    heavy = Airframe(mass=0.7)
    a = seed_rows(seeds=2, conditions=SEED_CONDITIONS[:1], axes=("z",))
    b = seed_rows(seeds=2, conditions=SEED_CONDITIONS[:1], axes=("z",), airframe=heavy)
    assert a[0]["pd_median"] != b[0]["pd_median"]


# --- 7. the loop rates take effect at reboot -----------------------------------------------


def test_a_rate_set_in_flight_waits_for_the_reboot_and_says_so():
    h = Harness()
    h.send(h.mav.param_set_encode(1, 1, b"SIM_RATE_HZ", 2000.0, M.MAV_PARAM_TYPE_INT32))
    msgs = h.received()
    echo = [m for m in msgs if m.get_type() == "PARAM_VALUE"]
    assert echo and echo[0].param_value == 2000.0  # stored and saved
    assert any("SIM_RATE_HZ set: takes effect after reboot" in t for t in h.texts(msgs))
    assert h.fc.dt == pytest.approx(1e-3)  # the clock keeps its step
    t0 = h.fc.t
    h.run(1.0)
    assert h.fc.t - t0 == pytest.approx(1.0)
    assert h.command(246, 1)[0].result == 0  # reboot
    assert h.fc.dt == pytest.approx(5e-4)
    assert SPECS["SIM_RATE_HZ"].reboot and not SPECS["POS_X_KP"].reboot


@pytest.mark.slow
@pytest.mark.xdist_group("cores")  # compares the vehicle's clock with the wall's
def test_after_a_rate_change_and_reboot_the_vehicle_keeps_real_time(vehicle):
    """Over real UDP at 1x: 2 kHz physics after the reboot, and the vehicle's clock still
    runs with the wall clock (it ran at 0.5x when the pacing kept the old period)."""
    m = connect(vehicle("--quiet").port)
    m.mav.param_set_send(m.target_system, 1, b"SIM_RATE_HZ", 2000.0, M.MAV_PARAM_TYPE_INT32)
    wait_for(m, "PARAM_VALUE", lambda p: p.param_id == "SIM_RATE_HZ", 3)
    assert command(m, 246, 1) == 0
    first = wait_for(m, "SYSTEM_TIME", lambda s: True, 3)
    w0 = time.monotonic()
    time.sleep(3.0)
    last = wait_for(m, "SYSTEM_TIME", lambda s: s.time_boot_ms > first.time_boot_ms + 2000, 3)
    ratio = (last.time_boot_ms - first.time_boot_ms) / 1000.0 / (time.monotonic() - w0)
    assert 0.8 < ratio < 1.2, ratio


# --- 9. parameters are float32, as they travel ---------------------------------------------


def test_writing_back_the_value_a_ground_station_was_shown_is_not_a_change(tmp_path):
    store = tmp_path / "p.parm"
    h = Harness(store_path=store)
    h.send(h.mav.param_request_read_encode(1, 1, b"MIX_THR_MIN", -1))
    shown = h.received("PARAM_VALUE")[0].param_value  # 0.05000000074505806 as a double
    version = h.fc.params.version
    h.send(h.mav.param_set_encode(1, 1, b"MIX_THR_MIN", shown, M.MAV_PARAM_TYPE_REAL32))
    assert h.received("PARAM_VALUE")[0].param_value == shown
    assert h.fc.params.version == version and not store.exists()  # nothing changed or saved
    assert h.fc.params["MIX_THR_MIN"] == as_float32(0.05)


def test_every_value_survives_its_wire_encoding():
    for spec in SPECS.values():
        for value in (spec.minimum, spec.maximum, spec.default):
            wire = as_float32(value)  # PARAM_VALUE carries a float32, ints cast to it
            stored = ParameterSet({spec.name: wire})[spec.name] if spec.kind is float else None
            if spec.kind is int:
                assert wire == value, spec.name  # 2**24 - 1 at most (DIST_SEED's range)
            else:
                assert stored == wire, spec.name


def test_a_saved_file_holds_the_short_text_that_reads_back_exactly(tmp_path):
    p = ParameterSet({"ATT_TILT_MAX": 0.61, "POS_X_KP": 13.3})
    from quad_sitl.autopilot.params import write_param_file

    f = tmp_path / "p.parm"
    write_param_file(f, p.changed())
    assert "0.61 " in f.read_text() and "13.3 " in f.read_text()  # not 0.6100000143051147
    assert read_param_file(f) == p.changed()


# --- 10. client-facing windows run on the client's clock ----------------------------------


def test_a_retry_half_a_wall_second_later_is_a_retry_at_any_speedup():
    wall = Wall()
    h = Harness(wall_clock=wall)
    assert h.command(176, 1, 4)[0].result == 0 and h.command(400, 1)[0].result == 0
    assert h.command(22, 0, 0, 0, 0, 0, 0, 5.0)[0].result == 0
    h.run(50.0)  # 50 simulated seconds: half a wall second at 100x
    wall.now += 0.5
    assert h.command(22, 0, 0, 0, 0, 0, 0, 5.0, confirmation=1)[0].result == 0


def test_the_same_text_is_said_once_per_wall_second():
    wall = Wall()
    h = Harness(wall_clock=wall)
    h.received()
    said = []
    for _ in range(5):
        h.vehicle.statustext("hello", "info")
        said += h.texts(h.run(0.5))  # 2.5 simulated seconds, no wall time
    assert said.count("hello") == 1
    wall.now += 1.5
    h.vehicle.statustext("hello", "info")
    assert h.texts().count("hello") == 1


# --- 11. the plant compares rotor commands by value ---------------------------------------


def test_a_rotor_command_changed_in_place_is_a_new_command():
    af = Airframe()
    plant = Plant(af, state=(0, 0, 10.0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    w = [af.hover_omega] * 4
    plant.step(w, (0.0,) * 6)
    w[0] = w[2] = af.hover_omega * 1.2  # more thrust, same list
    plant.step(w, (0.0,) * 6)
    assert plant.omega[0] == pytest.approx(af.hover_omega * 1.2)


# --- 13. the random disturbance at any hour, in bounded memory ------------------------------


def test_a_sample_a_day_in_costs_a_block_and_equals_the_stream():
    import numpy as np

    d = Disturbance(DisturbanceConfig(kind="random", seed=5), Airframe())
    tracemalloc.start()
    day = d.value(24 * 3600.0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 1_000_000  # bytes: the stream up to then would be 41 MB
    k = round(24 * 3600.0 * 10)  # the sample's index at 10 Hz
    rng = np.random.default_rng(5)
    blocks = rng.uniform(-1.0, 1.0, size=(k // 256 + 1, 256, 6)).reshape(-1, 6)
    assert day == pytest.approx(tuple(blocks[k] * np.asarray(d.peak)))


def test_the_disturbance_is_rebuilt_only_when_its_own_parameters_change():
    sim = Simulation(ParameterSet({"DIST_KIND": 3}))
    first = sim.disturbance
    sim.params.set("POS_X_KP", 14.0)
    sim.step()
    assert sim.disturbance is first
    sim.params.set("DIST_MAG", 100.0)
    sim.step()
    assert sim.disturbance is not first and sim.disturbance.config.magnitude_mg == 100.0


# --- 14. peers age out; logs that fail are said, not fatal; links are closed ----------------


def test_a_silent_peer_stops_getting_telemetry():
    link = UdpLink(Endpoint("listen", "127.0.0.1", free_udp_port()), 1, 1)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        client.sendto(b"hello", ("127.0.0.1", link.endpoint.port))
        time.sleep(0.05)
        link.receive()
        peer = ("127.0.0.1", client.getsockname()[1])
        now = time.monotonic()
        assert link.addresses(now) == [peer]
        assert link.addresses(now + FORGET_S + 1.5) == []  # silent for FORGET_S: forgotten
    finally:
        client.close()
        link.close()


def test_a_log_that_cannot_be_written_is_reported_and_the_vehicle_flies_on():
    h = Harness()

    def full_disk(data: bytes) -> None:
        raise OSError(28, "No space left on device")

    h.vehicle.recorder = full_disk
    h.send(h.mav.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0))  # logged: fails
    assert any("Log not written" in t for t in h.texts())
    assert h.vehicle.counters["log_errors"] == 1 and h.vehicle.recorder is None
    h.take_off(3.0)
    assert h.fc.armed and h.fc.state[2] > 2.5


def test_a_link_that_cannot_open_closes_the_ones_opened_before(tmp_path):
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    before = len(os.listdir("/proc/self/fd"))
    try:
        from quad_sitl.tools.cli import build_parser
        from quad_sitl.tools.run import build

        args = build_parser().parse_args(
            ["run", "--out", f"udp:127.0.0.1:{free_udp_port()}", "--listen",
             f"udp:127.0.0.1:{port}", "--state-dir", str(tmp_path)]
        )  # fmt: skip
        with pytest.raises(ValueError, match="cannot open"):
            build(args)
        assert len(os.listdir("/proc/self/fd")) == before
    finally:
        taken.close()


def test_the_status_line_shows_log_and_send_errors():
    from quad_sitl.tools.run import status_line

    h = Harness()
    h.vehicle.counters["log_errors"] = 2
    stats = {"period_mean_ms": 1.0, "period_p99_ms": 1.0, "period_max_ms": 1.0,
             "overruns": 0, "speedup": 1.0, "clock_err_ms": 0.0, "load_pct": 1.0}  # fmt: skip
    assert "LOG ERRORS 2" in status_line(h.vehicle, stats, [])
    assert math.isfinite(stats["speedup"])


# --- 4. without numba (a Python it does not support, or an install where it does not import)
# the readable path works, the vehicle falls back to it, and the rest says what to add


@pytest.mark.slow
def test_without_numba_the_vehicle_flies_and_the_compiled_commands_say_what_to_install(
    tmp_path,
):
    hidden = tmp_path / "hidden"
    (hidden / "numba").mkdir(parents=True)
    (hidden / "numba" / "__init__.py").write_text("raise ImportError('numba is not here')\n")
    env = {**os.environ, "PYTHONPATH": str(hidden)}
    campaign = ROOT / "examples" / "sweeps" / "quick.toml"
    r = run_cli("sweep", str(campaign), "--out", str(tmp_path / "s.csv"), env=env)
    assert r.returncode == 2 and "pip install numba" in r.stderr, r.stderr
    r = run_cli("step", "--axis", "x", "--amplitude", "1", "--duration", "2", env=env)
    assert r.returncode == 0 and "steady-state error" in r.stdout, r.stderr
    r = run_cli("step", "--axis", "x", "--amplitude", "1", "--backend", "numba", env=env)
    assert r.returncode == 2 and "pip install numba" in r.stderr
    # The default backend is the compiled one where numba is installed; where it is but does
    # not import, the vehicle says so and flies the readable path.
    r = run_cli("run", "--out", f"udp:127.0.0.1:{free_udp_port()}", "--state-dir",
                str(tmp_path), "--duration", "1", "--quiet", env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "numba does not import here (numba is not here): flying the readable Python path" in (
        r.stderr
    ), r.stderr
    # The compiled vehicle finds numba missing after its first heartbeat, and says so.
    r = run_cli("run", "--out", f"udp:127.0.0.1:{free_udp_port()}", "--state-dir",
                str(tmp_path), "--duration", "1", "--quiet", "--backend", "compiled",
                env=env)  # fmt: skip
    assert r.returncode == 2 and "pip install numba" in r.stderr, r.stderr
