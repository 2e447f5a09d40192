"""The command line, run as a user runs it."""

import json

import pytest

from tests.conftest import run_cli as run


def test_step_json_has_the_documented_fields():
    r = run("step", "--axis", "z", "--amplitude", "1", "--duration", "6", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for key in (
        "axis",
        "amplitude",
        "percent_error",
        "settling_time_s",
        "overshoot_pct",
        "rise_time_s",
        "rms_error",
        "final_value",
        "sim_time_s",
        "wall_time_s",
    ):
        assert key in d
    assert d["axis"] == "z" and d["amplitude"] == 1.0 and d["percent_error"] < 2.0


def test_step_with_set_and_disturbance_changes_the_result():
    a = json.loads(run("step", "--axis", "y", "--amplitude", "1", "--json").stdout)
    b = json.loads(
        run("step", "--axis", "y", "--amplitude", "1", "--json", "--disturbance", "paper").stdout
    )
    c = json.loads(
        run("step", "--axis", "y", "--amplitude", "1", "--json", "--set", "POS_Y_KP=4").stdout
    )
    assert b["rms_error"] != a["rms_error"] and c["rise_time_s"] > a["rise_time_s"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["step", "--axis", "x", "--amplitude", "1", "--set", "POS_X_KP=nan"], "POS_X_KP"),
        (["step", "--axis", "x", "--amplitude", "1", "--set", "NOPE=1"], "unknown parameter"),
        (["step", "--axis", "x", "--amplitude", "1", "--set", "POS_X_KP=-3"], "[0, 1000]"),
        (
            ["step", "--axis", "x", "--amplitude", "1", "--params", "/nonexistent.parm"],
            "does not exist",
        ),
        (["step", "--axis", "x", "--amplitude", "0"], "amplitude"),
        (["poles", "--airframe", "/nonexistent.toml"], "does not exist"),
    ],
)
def test_user_errors_are_one_line_without_traceback(args, message):
    r = run(*args)
    assert r.returncode == 2
    assert message in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_poles_warns_on_an_unstable_cascade():
    ok = run("poles")
    assert ok.returncode == 0 and "UNSTABLE" not in ok.stdout
    bad = run("poles", "--set", "ATT_D_MODE=1")
    assert bad.returncode == 1 and "UNSTABLE" in bad.stdout and "x" in bad.stderr
    assert "phase margin" in ok.stdout and "x (outer)" in bad.stdout
    step = run(
        "step", "--axis", "z", "--amplitude", "1", "--duration", "1", "--set", "ATT_D_MODE=1"
    )
    assert step.returncode == 0 and "warning: x loop unstable" in step.stderr


def test_params_defaults_is_a_loadable_file(tmp_path):
    r = run("params", "--defaults")
    assert r.returncode == 0
    f = tmp_path / "defaults.parm"
    f.write_text(r.stdout)
    assert "POS_X_KP" in r.stdout
    r2 = run("step", "--axis", "x", "--amplitude", "0.5", "--params", str(f), "--json")
    assert r2.returncode == 0, r2.stderr


def test_step_plot_writes_a_png(tmp_path):
    png = tmp_path / "x.png"
    r = run("step", "--axis", "x", "--amplitude", "1", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_reproduce_writes_figures_and_tables(tmp_path):
    r = run("reproduce", "--out", str(tmp_path), timeout=900)
    assert r.returncode == 0, r.stderr
    for name in (
        "fig3_nominal_position.png",
        "fig4_nominal_attitude.png",
        "fig5_disturbed.png",
        "fig6_retuned.png",
        "fig7_compensator.png",
        "metrics.csv",
        "metrics.md",
        "compensator_seeds.md",
    ):
        assert (tmp_path / name).stat().st_size > 0
    csv = (tmp_path / "metrics.csv").read_text().splitlines()
    assert csv[0].startswith("case,axis,kp,kd,percent_error")
    assert len(csv) == 1 + 6 + 3 + 3 + 3 + 5 * 3
    assert "| retuned | z |" in r.stdout
    head = csv[0].split(",")
    rows = {(c[0], c[1]): dict(zip(head, c, strict=True)) for c in (x.split(",") for x in csv[1:])}
    steady = {k: float(v["steady_rms_error"]) for k, v in rows.items()}
    assert steady[("comp_varied", "z")] * 5 < steady[("varied", "z")]
    seed_table, _, bound_table, _ = (tmp_path / "compensator_seeds.md").read_text().split("\n\n")
    seeds = seed_table.splitlines()
    table = [line.split(" | ") for line in seeds if line.startswith("| paper") or
             line.startswith("| 50 mg")]  # fmt: skip
    assert len(table) == 3 * 3 + 2 * 2 + 3  # every condition on every axis it names
    z_paper = [row for row in table if row[1] == "z" and row[0].startswith("| paper")]
    assert len(z_paper) == 3 and all(float(row[4]) >= 5 and row[6] == "0/16 |" for row in z_paper)
    # Beside it, the least error any controller could reach on x and y: on the heavy plant,
    # out of reach with either mixer; on the nominal one, x is not excluded.
    bounds = {
        (row[0].lstrip("| "), row[1]): row
        for row in (line.split(" | ") for line in bound_table.splitlines()[2:])
    }
    assert len(bounds) == 5 * 2
    for (condition, _), row in bounds.items():
        least, asks = float(row[5]), float(row[3])
        if least != asks:  # a tie in the printed digits can go either way
            assert (least > asks) == (row[6] == "out of reach |"), row
        if condition.startswith("paper, mass +30 %, inertia +20 %"):
            assert row[6] == "out of reach |", row
    assert bounds[("paper", "x")][6] == "not excluded |"


@pytest.mark.slow
def test_bench_prints_every_figure():
    args = ("--duration 2 --backend compiled --realtime-seconds 3 --fleet-sizes 2 --soak-hours 0.01"
            " --only items")  # fmt: skip
    r = run("bench", *args.split())
    assert r.returncode == 0, r.stderr
    for marker in (
        "0. headless",
        "x real time",
        "1. run --speedup max",
        "2. run --speedup 100",
        "3. at 1x",
        "a bare select loop",
        "4. run --count N",
        "largest N holding 1x",
        "5. batch",
        "6. PARAM_SET round trip",
        "bare write + fsync + rename",
        "7. first HEARTBEAT",
        "compiled, numba's cache warm",
        "ARM accepted",
        "kernel",
        "8. a 1000-item mission",
        "9. ",
        "10. soak",
    ):
        assert marker in r.stdout, marker


def test_each_headless_command_defaults_to_its_fastest_backend_where_it_runs(monkeypatch):
    from quad_sitl.tools import cli

    assert cli.fastest_backend("step") == "python"
    assert cli.fastest_backend("reproduce") == ("compiled" if cli.numba_available() else "python")
    monkeypatch.setattr(cli, "numba_available", lambda: False)  # an install without [fast]
    assert cli.fastest_backend("reproduce") == "python"


@pytest.mark.slow
def test_bench_versus_prints_every_target_of_the_speed_issue_alone_without_arducopter():
    r = run("bench", "--only", "versus", "--rounds", "1", "--versus-fleet-sizes", "2")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    for marker in (
        "V. against ArduCopter SITL (no --arducopter: quad-sitl alone)",
        "the default install: run flies 'compiled' (meets the compiled vehicle)",
        "on a cold cache",
        "quad-sitl, default install",
        "quad-sitl --backend python",
        "CPU at 1x hovering",
        "moonshot",
        "--speedup 100, flying, MAVProxy and MAVSDK connected, default install",
        "N = 2 ",
        "2/2 hovering",
        "largest N holding 1x",
    ):
        assert marker in out, (marker, out)
    assert "ArduCopter SITL processes" not in out  # nothing measured of a binary not given


def test_bench_refuses_an_arducopter_that_is_not_one(tmp_path):
    r = run("bench", "--only", "versus", "--arducopter", str(tmp_path / "arducopter"))
    assert r.returncode == 2 and "not an executable file" in r.stderr, r.stderr
    fake = tmp_path / "arducopter"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    r = run("bench", "--only", "versus", "--arducopter", str(fake))
    assert r.returncode == 2 and "in an ArduPilot source tree" in r.stderr, r.stderr
    r = run("bench", "--versus-fleet-sizes", "300")
    assert r.returncode == 2 and "each count must be in 1..254" in r.stderr, r.stderr
