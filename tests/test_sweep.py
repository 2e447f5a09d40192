"""``quad-sitl sweep``: the campaign file, reproducibility, the rows, resume and Dask.

Sweeps fly on every core, so the tests that fly them share the "cores" group with the
timing measurements (pyproject.toml)."""

import math
import os
import re
import signal
import subprocess
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from quad_sitl.autopilot.experiment import fly_step
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.tools import sweep_config
from quad_sitl.tools.child import cli_command
from quad_sitl.tools.sweep import run_chunk, sweep, task_of
from quad_sitl.tools.sweep_config import METRICS, ConfigError

from tests.conftest import run_cli

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples" / "sweeps").glob("*.toml"))

SMALL = {
    "scenario": {"axis": "x", "step": 1.0, "duration": 3.0, "samples": 60, "seed": 5, "chunk": 25},
    "params": {"DIST_KIND": 3},
    "sample": {
        "SIM_MASS_SCALE": {"uniform": [0.8, 1.3]},
        "SIM_IXX_SCALE,SIM_IYY_SCALE": {"normal": [1.0, 0.05]},
        "COMP_XY,COMP_Z": {"choice": [0, 1]},
        "POS_X_KP": {"grid": [8.0, 16.0, 3]},
    },
}


def small(**scenario):
    doc = {**SMALL, "scenario": {**SMALL["scenario"], **scenario}}
    return sweep_config.parse(doc)


# -- the campaign file ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ({"scenario": {"axis": "roll"}}, "axis must be one of"),
        ({"scenario": {"samples": 0}}, "samples must be in"),
        ({"scenario": {"step": 0.0}}, "step must be non-zero"),
        ({"scenario": {"speed": 1}}, "unknown \\[scenario\\] key"),
        ({"params": {"NOT_A_PARAM": 1}}, "unknown parameter 'NOT_A_PARAM'"),
        ({"params": {"DIST_KIND": 9}}, "DIST_KIND"),
        ({"sample": {"SIM_MASS_SCALE": {"gamma": [1, 2]}}}, "unknown distribution 'gamma'"),
        ({"sample": {"SIM_MASS_SCALE": {"uniform": [2.0, 1.0]}}}, "lo < hi"),
        ({"sample": {"SIM_MASS_SCALE": {"uniform": [0.5, 50.0]}}}, "outside its range"),
        ({"sample": {"SIM_MASS_SCALE": {"uniform": [1]}}}, "takes 2 numbers"),
        ({"sample": {"SIM_MASS_SCALE": 1.2}}, "must be one of"),
        ({"sample": {"DIST_KIND": {"choice": [1, 2]}}}, "given twice"),
        ({"report": {"by": "SIM_IZZ_SCALE"}}, "not a sampled input"),
        ({"report": {"map": ["POS_X_KP"]}}, "two sampled inputs"),
        ({"extra": {}}, "unknown section"),
        ({"sample": {"speed": {"uniform": [0, 5]}}}, "input of a recover campaign only"),
        ({"scenario": {"kind": "spin"}}, "kind must be one of"),
        ({"scenario": {"kind": "recover"}}, "takes no axis or step"),
    ],
)
def test_bad_campaign_files_are_refused_with_the_reason(edit, message):
    doc = {k: dict(v) for k, v in SMALL.items()}
    for section, values in edit.items():
        doc.setdefault(section, {})
        doc[section] = {**doc[section], **values}
    with pytest.raises(ConfigError, match=message):
        sweep_config.parse(doc)


def test_inputs_do_not_depend_on_chunks_order_or_sample_count():
    a = small(samples=60, chunk=25)
    b = small(samples=200, chunk=7)
    whole = a.inputs()
    assert set(whole) == {
        "SIM_MASS_SCALE",
        "SIM_IXX_SCALE",
        "SIM_IYY_SCALE",
        "COMP_XY",
        "COMP_Z",
        "POS_X_KP",
        "DIST_SEED",
    }
    for name, values in whole.items():
        np.testing.assert_array_equal(values, b.inputs(0, 60)[name])
        np.testing.assert_array_equal(values[25:50], a.inputs(25, 50)[name])
    np.testing.assert_array_equal(whole["SIM_IXX_SCALE"], whole["SIM_IYY_SCALE"])  # one draw
    np.testing.assert_array_equal(whole["COMP_XY"], whole["COMP_Z"])
    assert set(whole["POS_X_KP"][:3]) == {8.0, 12.0, 16.0}  # the grid cycles
    assert len(set(whole["DIST_SEED"])) == 60  # a disturbance of its own per flight
    reordered = sweep_config.parse({**SMALL, "sample": dict(reversed(SMALL["sample"].items()))})
    np.testing.assert_array_equal(reordered.inputs()["SIM_MASS_SCALE"], whole["SIM_MASS_SCALE"])
    other_seed = small(seed=6)
    assert not np.array_equal(other_seed.inputs()["SIM_MASS_SCALE"], whole["SIM_MASS_SCALE"])


def test_a_seed_per_flight_unless_the_file_fixes_one():
    fixed = sweep_config.parse({**SMALL, "params": {"DIST_KIND": 3, "DIST_SEED": 42}})
    assert "DIST_SEED" not in fixed.inputs()  # the fixed seed is kept for every flight
    kinds = sweep_config.parse(
        {**SMALL, "params": {}, "sample": {**SMALL["sample"], "DIST_KIND": {"choice": [0, 3]}}}
    )
    assert len(set(kinds.inputs()["DIST_SEED"])) == 60
    calm = sweep_config.parse({**SMALL, "params": {}})
    assert "DIST_SEED" not in calm.inputs()


def test_slices_across_stream_blocks_equal_the_whole():
    big = small(samples=9000, chunk=1000)
    whole = big.inputs()
    for a, b in ((4000, 4200), (4095, 4097), (8191, 9000)):
        part = big.inputs(a, b)
        for name, values in whole.items():
            np.testing.assert_array_equal(part[name], values[a:b], err_msg=name)


@pytest.mark.xdist_group("cores")
def test_a_row_is_the_flight_the_reference_simulation_flies():
    config = small(samples=4, chunk=4)
    rows = run_chunk(task_of(config, 0, 4))
    for i in (0, 3):
        values = {**config.fixed, **{k: v[i] for k, v in config.inputs(0, 4).items()}}
        m = fly_step("x", 1.0, 3.0, ParameterSet(values)).metrics.as_dict()
        for k in METRICS:
            got = rows[k][i]
            assert (math.isnan(got) and math.isnan(m[k])) or got == pytest.approx(m[k], 1e-6), k
    assert rows["sample"] == [0, 1, 2, 3]


@pytest.mark.xdist_group("cores")
def test_a_diverging_flight_is_flagged_and_has_no_metrics():
    doc = {
        "scenario": {"axis": "x", "duration": 6.0, "samples": 2, "chunk": 2},
        "sample": {"SIM_MASS_SCALE": {"choice": [2.4]}},  # more than the rotors can lift
    }
    rows = run_chunk(task_of(sweep_config.parse(doc), 0, 2))
    assert rows["diverged"] == [1, 1]
    assert all(math.isnan(rows[k][0]) for k in METRICS)
    stable = run_chunk(task_of(small(samples=2, chunk=2), 0, 2))
    assert stable["diverged"] == [0, 0]


RECOVER = {
    "scenario": {"kind": "recover", "duration": 12.0, "samples": 4, "chunk": 4},
    "params": {"tilt": 0.3, "course": 0.7},
    "sample": {"speed": {"grid": [0.0, 6.0, 2]}, "heading_error": {"grid": [0.0, 2.5, 2]}},
    "report": {"map": ["speed", "heading_error"]},
}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ({"params": {"speed": 80.0}}, "outside"),
        ({"sample": {"speed": {"uniform": [55.0, 60.0]}}}, "outside its range"),
        ({"report": {"metric": "overshoot_pct"}}, "metric must be one of"),
    ],
)
def test_bad_recover_campaigns_are_refused(edit, message):
    doc = {k: dict(v) for k, v in RECOVER.items()}
    for section, values in edit.items():
        doc[section] = {**doc.get(section, {}), **values}
    with pytest.raises(ConfigError, match=message):
        sweep_config.parse(doc)


@pytest.mark.xdist_group("cores")
def test_a_recover_row_is_the_flight_the_reference_simulation_flies():
    """The kernel's convergence time against the readable Simulation started from the same
    moving, tilted, mis-headed state, judged at the same instants by the same tolerances."""
    from quad_sitl.autopilot.recovery import POSITION_TOLERANCE, SPEED_TOLERANCE, YAW_TOLERANCE
    from quad_sitl.autopilot.simulation import Simulation
    from quad_sitl.tools.sweep import HOLD_S, RECORD_EVERY, recovery_state

    config = sweep_config.parse(RECOVER)
    rows = run_chunk(task_of(config, 0, 4))
    assert rows["converged"] == [1, 1, 1, 1] and rows["within_bound"] == [1, 1, 1, 1]
    for i in range(4):
        values = {**config.fixed, **{k: v[i] for k, v in config.inputs(0, 4).items()}}
        sim = Simulation(state=recovery_state(values), backend="numba")
        sim.reference.psi = 0.0  # hold facing north
        last_out = -1.0
        for k in range(round(config.duration * 1000) // RECORD_EVERY + 1):
            x = sim.state
            d = math.dist(x[:3], (0.0, 0.0, 10.0))
            v = math.hypot(x[6], x[7], x[8])
            e_psi = abs((x[5] + math.pi) % (2 * math.pi) - math.pi)
            if not (d < POSITION_TOLERANCE and v < SPEED_TOLERANCE and e_psi < YAW_TOLERANCE):
                last_out = k * RECORD_EVERY / 1000
            for _ in range(RECORD_EVERY):
                sim.step()
        assert rows["converge_time_s"][i] == pytest.approx(last_out + RECORD_EVERY / 1000)
        assert rows["converge_time_s"][i] <= min(rows["bound_s"][i], config.duration - HOLD_S)
    assert rows["converge_time_s"][3] > rows["converge_time_s"][0]  # 6 m/s takes longer


# -- rows, reproducibility and resume --------------------------------------------------------


@pytest.mark.xdist_group("cores")
def test_rows_are_the_same_whatever_the_chunk_size(tmp_path):
    a = sweep(small(chunk=60), tmp_path / "a.csv", show_progress=False)
    b = sweep(small(chunk=7), tmp_path / "b.csv", show_progress=False)
    assert a.flown == b.flown == 60
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    header = (tmp_path / "a.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "sample" and header[-1] == "diverged" and "SIM_MASS_SCALE" in header


@pytest.mark.xdist_group("cores")
def test_resume_refuses_another_campaign_and_redoes_a_torn_chunk(tmp_path):
    out = tmp_path / "r.csv"
    whole = tmp_path / "whole.csv"
    sweep(small(), whole, show_progress=False)
    sweep(small(), out, show_progress=False)
    with pytest.raises(ValueError, match="different campaign"):
        sweep(small(seed=99), out, resume=True, show_progress=False)
    # A crash mid-write: the last chunk is torn and its last line cut in half.
    lines = out.read_text().splitlines(keepends=True)
    out.write_text("".join(lines[:40]) + lines[40][:17])
    r = sweep(small(), out, resume=True, show_progress=False)
    assert r.flown == 60 - 25  # chunk [0, 25) was whole and kept; the rest flown again
    assert out.read_bytes() == whole.read_bytes()


@pytest.mark.xdist_group("cores")
@pytest.mark.slow
@pytest.mark.parametrize(
    ("scheduler", "samples"),
    [([], 2000), (["--scheduler", "local:2"], 8000)],
    ids=["embedded", "dask"],
)
def test_ctrl_c_keeps_finished_chunks_and_resume_completes_them(tmp_path, scheduler, samples):
    if scheduler:
        pytest.importorskip("distributed")
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        f'[scenario]\naxis = "y"\nduration = 4.0\nsamples = {samples}\nchunk = 100\nseed = 2\n'
        "[params]\nDIST_KIND = 3\n[sample]\nSIM_MASS_SCALE = { uniform = [0.9, 1.2] }\n"
    )
    out = tmp_path / "c.csv"
    args = ["sweep", str(cfg), "--no-plots", *scheduler]
    proc = subprocess.Popen(
        cli_command(*args, "--out", str(out)),
        cwd=ROOT,
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if out.exists() and len(out.read_text().splitlines()) > 301:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "--resume" in err.splitlines()[-1], err
    kept = len(out.read_text().splitlines()) - 1
    # Under Dask, chunks finish out of order: what is kept is still whole chunks.
    assert 300 <= kept < samples and kept % 100 == 0
    done = run_cli(*args, "--out", str(out), "--resume", cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert f"flew {samples - kept} flights" in done.stdout
    fresh = run_cli(*args, "--out", str(tmp_path / "f.csv"), cwd=ROOT)
    assert fresh.returncode == 0, fresh.stderr
    assert out.read_bytes() == (tmp_path / "f.csv").read_bytes()


# -- Dask ------------------------------------------------------------------------------------


@pytest.fixture
def cluster():
    distributed = pytest.importorskip("distributed")
    c = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    yield c
    c.close()


@pytest.mark.xdist_group("cores")
@pytest.mark.slow
def test_workers_with_several_threads_are_safe_on_numba_s_workqueue_layer(tmp_path, monkeypatch):
    """Two threads in one worker fly chunks at once. Under the workqueue threading layer
    (numba's fallback without TBB or OpenMP) concurrent launches aborted the worker: the
    kernel's launches take turns there (autopilot.batch._Launcher)."""
    distributed = pytest.importorskip("distributed")
    monkeypatch.setenv("NUMBA_THREADING_LAYER", "workqueue")  # the workers inherit it
    embedded = sweep(small(chunk=60), tmp_path / "e.csv", show_progress=False)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None
    ) as c:
        layer = distributed.Client(c).run(lambda: __import__("os").environ["NUMBA_THREADING_LAYER"])
        assert set(layer.values()) == {"workqueue"}
        dask = sweep(small(chunk=5), tmp_path / "d.csv", scheduler=c.scheduler_address,
                     show_progress=False)  # fmt: skip
    assert dask.flown == 60
    for k in ("sample", "diverged", "steady_rms_error"):
        np.testing.assert_array_equal(dask.data[k], embedded.data[k])


@pytest.mark.xdist_group("cores")
@pytest.mark.slow
def test_a_local_cluster_gives_the_embedded_numbers(tmp_path, cluster):
    embedded = sweep(small(chunk=60), tmp_path / "e.csv", show_progress=False)
    dask = sweep(
        small(chunk=10),
        tmp_path / "d.csv",
        scheduler=cluster.scheduler_address,
        show_progress=False,
    )
    assert embedded.flown == dask.flown == 60
    assert (tmp_path / "e.csv").read_bytes() == (tmp_path / "d.csv").read_bytes()


@pytest.mark.xdist_group("cores")
@pytest.mark.slow
def test_a_lost_worker_s_chunks_are_flown_elsewhere(tmp_path, cluster):
    from distributed import Client

    config = replace(small(samples=400, chunk=20), duration=4.0)
    with Client(cluster) as client:
        pids = list(client.run(os.getpid).values())
    killed = []

    def kill_one(flown):
        if not killed:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(flown)

    r = sweep(
        config,
        tmp_path / "d.csv",
        scheduler=cluster.scheduler_address,
        show_progress=False,
        on_chunk=kill_one,
    )
    assert killed and killed[0] < 400
    assert r.flown == 400 and not r.interrupted
    sweep(config, tmp_path / "e.csv", show_progress=False)
    assert (tmp_path / "e.csv").read_bytes() == (tmp_path / "d.csv").read_bytes()


@pytest.mark.slow
def test_a_scheduler_that_does_not_answer_leaves_no_file(tmp_path):
    pytest.importorskip("distributed")
    from quad_sitl.mavlink_io.links import free_udp_port

    port = free_udp_port()  # nothing listens on TCP there either, in practice
    out = tmp_path / "none.csv"
    with pytest.raises(OSError, match="no Dask scheduler answers"):
        sweep(small(), out, scheduler=f"tcp://127.0.0.1:{port}", show_progress=False)
    assert not out.exists()
    with pytest.raises(ValueError, match="tcp://HOST:PORT or local:N"):
        sweep(small(), out, scheduler="127.0.0.1:8786", show_progress=False)
    with pytest.raises(ValueError, match="local:N needs N"):
        sweep(small(), out, scheduler="local:many", show_progress=False)
    assert not out.exists()


# -- the command line and the README's examples ----------------------------------------------


def test_cli_reports_a_bad_file_in_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\naxis = "w"\n')
    r = run_cli("sweep", str(bad), cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "axis must be one of" in r.stderr
    r = run_cli("sweep", str(tmp_path / "missing.toml"), cwd=tmp_path)
    assert r.returncode == 2 and "no such file" in r.stderr


@pytest.mark.xdist_group("cores")
@pytest.mark.slow
@pytest.mark.parametrize("example", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_the_example_campaigns_run(example, tmp_path):
    out = tmp_path / f"{example.stem}.csv"
    r = run_cli("sweep", str(example), "--samples", "240", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "diverged" in r.stdout and "median" in r.stdout
    assert len(out.read_text().splitlines()) == 241
    assert (tmp_path / f"{example.stem}_hist.png").stat().st_size > 10_000
    if "map" in example.read_text():
        assert (tmp_path / f"{example.stem}_map.png").stat().st_size > 10_000


@pytest.mark.xdist_group("cores")
def test_parquet_rows_equal_the_csv_rows(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    r = sweep(small(samples=30), tmp_path / "p.parquet", show_progress=False)
    table = pq.read_table(tmp_path / "p.parquet").to_pydict()
    np.testing.assert_array_equal(np.array(table["SIM_MASS_SCALE"]), r.data["SIM_MASS_SCALE"])
    np.testing.assert_array_equal(np.array(table["sample"]), np.arange(30))


def test_the_readme_names_the_example_campaigns():
    readme = (ROOT / "README.md").read_text()
    named = set(re.findall(r"quad-sitl sweep (examples/sweeps/\S+\.toml)", readme))
    assert named == {str(p.relative_to(ROOT)) for p in EXAMPLES}
