"""``quad-sitl sweep CONFIG.toml``: Monte Carlo campaigns on the batch stepper.

Contract of the parts:

- ``run_chunk(task)`` flies samples [start, stop) of a campaign in one compiled batch and
  returns their rows. It is a pure function of its task (a plain dict), so it runs the same in
  this process or on a Dask worker, and a lost chunk can be flown again anywhere.
- ``Rows`` is the results file: rows are appended a chunk at a time and flushed to disk, so
  an interrupted sweep keeps every chunk it finished; ``--resume`` skips them. At the end the
  file is rewritten in sample order, so it is the same byte for byte however the work was cut,
  scheduled or interrupted.
- ``sweep`` drives the chunks: embedded (this process; numba spreads each batch over all
  cores), or on a Dask cluster (``--scheduler tcp://HOST:PORT``, or ``local:N`` for N
  single-threaded local workers).

A flight *diverged* when its state stopped being finite, it tilted past 1.5 rad (the paper
bounds |phi|, |theta| < pi/2), it touched the ground (it starts hovering at 10 m), or the
stepped axis strayed more than 10 step amplitudes from its reference. Its metrics are NaN.

A *recover* flight (``kind = "recover"``) *converged* when it stayed within the tolerances of
``autopilot/recovery.py`` (0.1 m, 0.1 m/s, 0.05 rad of yaw) of its hold point over the last
``HOLD_S`` of the flight; ``converge_time_s`` is when it entered them for good, ``bound_s``
what ``recovery.bound_from_state`` promises from its starting state, and ``within_bound``
whether it converged by then. It *settled* when it stayed slower than 0.1 m/s over that
time, wherever it was: on a plant heavier than the controller believes, the PD holds an
offset of Δm·g/k_z^p below the hold point (0.14 m at 1.4x) and settles without converging.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from quad_sitl.sitl.dynamics import MODEL_TILT_MAX
from quad_sitl.sitl.errors import InputError
from quad_sitl.tools.progress import Progress
from quad_sitl.tools.sweep_config import METRICS, RECOVERY_INPUTS, SweepConfig

RECORD_EVERY = 5  # ticks between samples of the stepped axis (200 Hz at the default rate)
TILT_LIMIT = MODEL_TILT_MAX  # rad
RUNAWAY = 10.0  # step amplitudes
AXIS_COLUMN = {"x": 0, "y": 1, "z": 2}
HOLD_S = 2.0  # s a recover flight must stay converged at its end
HOVER_Z = 10.0  # m


def task_of(config: SweepConfig, start: int, stop: int, threads: int = 0) -> dict:
    """What a worker needs to fly samples [start, stop): plain data, no config parsing."""
    return {
        "kind": config.kind,
        "axis": config.axis,
        "step": config.step,
        "duration": config.duration,
        "fixed": dict(config.fixed),
        "start": start,
        "inputs": {k: v.tolist() for k, v in config.inputs(start, stop).items()},
        "threads": threads,
    }


def run_chunk(task: dict) -> dict[str, list]:
    """Fly one chunk; returns columns: sample, the inputs, the metrics and diverged."""
    return fly_chunk(prepare_chunk(task))


def prepare_chunk(task: dict) -> tuple[dict, object]:
    """The packed batch of a task (Python work: parameters, disturbance tables)."""
    from quad_sitl.autopilot.batch import BatchSimulation, Case
    from quad_sitl.autopilot.cascade import Reference
    from quad_sitl.autopilot.experiment import hover_state
    from quad_sitl.autopilot.params import ParameterSet

    inputs = task["inputs"]
    n = len(next(iter(inputs.values()))) if inputs else 0
    hover = hover_state(HOVER_Z)
    ref = Reference(z=hover[2])
    recover = task.get("kind") == "recover"
    if not recover:
        setattr(ref, task["axis"], getattr(ref, task["axis"]) + task["step"])
    cases = []
    for i in range(n):
        values = {**task["fixed"], **{k: v[i] for k, v in inputs.items()}}
        start = recovery_state(values) if recover else hover
        params = {k: v for k, v in values.items() if k not in RECOVERY_INPUTS}
        cases.append(Case(ParameterSet(params), start, ref))
    return task, BatchSimulation(cases, task["duration"])


def recovery_state(values: dict) -> tuple[float, ...]:
    """The starting state of a recover flight (NWU, 12): at the hold point, 10 m up, moving
    at ``speed`` toward ``course``, tilted by ``tilt`` toward it (accelerating that way, as
    after an attitude step), facing ``heading_error`` off the reference's north."""
    speed, course = values.get("speed", 0.0), values.get("course", 0.0)
    psi, tilt = values.get("heading_error", 0.0), values.get("tilt", 0.0)
    # Tilts whose hover-model acceleration (position.hover_acceleration) points along the
    # course: [theta, -phi] = tilt·(cos, sin)(course - psi).
    theta, phi = tilt * math.cos(course - psi), -tilt * math.sin(course - psi)
    return (0.0, 0.0, HOVER_Z, phi, theta, psi, speed * math.cos(course),
            speed * math.sin(course), 0.0, 0.0, 0.0, 0.0)  # fmt: skip


def fly_chunk(prepared: tuple[dict, object]) -> dict[str, list]:
    """Fly a prepared batch (compiled, all cores, without the GIL) and score every flight."""
    import numba
    from quad_sitl.autopilot.batch import RATES
    from quad_sitl.autopilot.metrics import step_metrics_batch

    task, batch = prepared
    if task.get("threads"):
        numba.set_num_threads(min(task["threads"], numba.config.NUMBA_NUM_THREADS))
    if task.get("kind") == "recover":
        return _score_recovery(task, batch)
    step = task["step"]
    Y, flags = batch.record(task["duration"], RECORD_EVERY, AXIS_COLUMN[task["axis"]])
    n = Y.shape[1]
    t = np.arange(Y.shape[0]) * RECORD_EVERY * batch.P[0, RATES + 2]
    y0 = Y[0]
    finite = np.isfinite(batch.states).all(axis=1) & np.isfinite(Y).all(axis=0)
    with np.errstate(invalid="ignore"):
        stray = np.nanmax(np.abs(Y - (y0 + step)[None, :]), axis=0) > RUNAWAY * abs(step)
    diverged = ~finite | (flags[:, 0] > TILT_LIMIT) | (flags[:, 1] <= 0.0) | stray
    with np.errstate(invalid="ignore", over="ignore"):
        m = step_metrics_batch(t, np.where(np.isfinite(Y), Y, 0.0), step, y0)
    out: dict[str, list] = {"sample": list(range(task["start"], task["start"] + n))}
    for k, v in task["inputs"].items():
        out[k] = [float(x) for x in v]
    for k in METRICS:
        out[k] = np.where(diverged, np.nan, m[k]).tolist()
    out["diverged"] = diverged.astype(int).tolist()
    return out


def _score_recovery(task: dict, batch) -> dict[str, list]:
    from quad_sitl.autopilot.gains import Gains, Limits
    from quad_sitl.autopilot.params import ParameterSet
    from quad_sitl.autopilot.recovery import bound_from_state
    from quad_sitl.sitl.airframe import Airframe

    duration = task["duration"]
    starts = batch.states.copy()
    _, flags = batch.record(duration, RECORD_EVERY, 0)
    n = starts.shape[0]
    finite = np.isfinite(batch.states).all(axis=1) & np.isfinite(flags).all(axis=1)
    diverged = ~finite | (flags[:, 0] > TILT_LIMIT) | (flags[:, 1] <= 0.0)
    period = RECORD_EVERY * batch.dt
    converge = np.where(flags[:, 2] < 0, 0.0, flags[:, 2] + period)
    converged = ~diverged & (converge <= duration - HOLD_S)
    settle = np.where(flags[:, 4] < 0, 0.0, flags[:, 4] + period)
    settled = ~diverged & (settle <= duration - HOLD_S)
    af = Airframe()
    bounds = []
    for i in range(n):
        values = {**task["fixed"], **{k: v[i] for k, v in task["inputs"].items()}}
        p = ParameterSet({k: v for k, v in values.items() if k not in RECOVERY_INPUTS})
        bounds.append(bound_from_state(starts[i], (0.0, 0.0, HOVER_Z), Gains.from_params(p),
                                       Limits.from_params(p), af))  # fmt: skip
    bound = np.array(bounds)
    out: dict[str, list] = {"sample": list(range(task["start"], task["start"] + n))}
    for k, v in task["inputs"].items():
        out[k] = [float(x) for x in v]
    out["converge_time_s"] = np.where(converged, converge, np.nan).tolist()
    out["settle_time_s"] = np.where(settled, settle, np.nan).tolist()
    out["bound_s"] = bound.tolist()
    out["converged"] = converged.astype(int).tolist()
    out["settled"] = settled.astype(int).tolist()
    out["within_bound"] = (converged & (converge <= bound)).astype(int).tolist()
    out["max_error_m"] = np.where(diverged, np.nan, flags[:, 3]).tolist()
    out["diverged"] = diverged.astype(int).tolist()
    return out


def columns(config: SweepConfig) -> list[str]:
    return ["sample", *config.input_names, *config.metrics, "diverged"]


class Rows:
    """The results file (CSV while the sweep runs) and its sidecar ``.meta.json``."""

    def __init__(self, path: Path, config: SweepConfig) -> None:
        self.path = Path(path)
        self.config = config
        self.columns = columns(config)
        self.csv_path = (
            self.path if self.path.suffix != ".parquet" else self.path.with_suffix(".partial.csv")
        )
        self.meta = self.path.with_name(self.path.name + ".meta.json")

    def start(self, resume: bool) -> set[int]:
        """Open for writing; returns the samples already done (``resume``), else starts anew."""
        digest = self.config.digest()
        if resume:
            if not self.meta.exists() or not self.csv_path.exists():
                raise FileNotFoundError(
                    f"nothing to resume: {self.csv_path} or {self.meta} is missing"
                )
            meta = json.loads(self.meta.read_text())
            if meta.get("digest") != digest:
                raise InputError(
                    f"{self.path} was made by a different campaign (digest "
                    f"{meta.get('digest')}, this one {digest}): resume refused"
                )
            done = self._keep_whole_chunks()
            return done
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.meta.write_text(json.dumps({"digest": digest, "columns": self.columns}) + "\n")
        with open(self.csv_path, "w", newline="") as f:
            csv.writer(f).writerow(self.columns)
        return set()

    def append(self, chunk: dict[str, list]) -> None:
        buf = io.StringIO()
        w = csv.writer(buf)
        for row in zip(*(chunk[c] for c in self.columns), strict=True):
            w.writerow([_fmt(v) for v in row])
        with open(self.csv_path, "a", newline="") as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())

    def read(self) -> dict[str, np.ndarray]:
        """The rows written so far, as float columns. Parsed in blocks into arrays, so memory
        is about that of the numbers (8 bytes each), not of Python rows; a torn line is
        skipped."""
        blocks, buf = [], []
        with open(self.csv_path, newline="") as f:
            header = f.readline().rstrip("\r\n").split(",")
            for line in f:
                parts = line.rstrip("\r\n").split(",")
                if len(parts) != len(header):
                    continue
                try:
                    buf.append([float(p) for p in parts])
                except ValueError:
                    continue
                if len(buf) == 4096:
                    blocks.append(np.array(buf))
                    buf = []
        if buf:
            blocks.append(np.array(buf))
        data = np.concatenate(blocks) if blocks else np.empty((0, len(header)))
        return {c: data[:, i] for i, c in enumerate(header)}

    def finish(self) -> dict[str, np.ndarray]:
        """Rewrite in sample order (and as Parquet if asked); returns the columns."""
        data = self.read()
        order = np.argsort(data["sample"], kind="stable")
        data = {k: v[order] for k, v in data.items()}
        self._rewrite(data)
        if self.path.suffix == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            pq.write_table(pa.table({k: data[k] for k in self.columns}), self.path)
        return data

    def _keep_whole_chunks(self) -> set[int]:
        """Drop a torn last line and any chunk not wholly written; returns the samples kept."""
        data = self.read()
        have = set(data["sample"].astype(int).tolist())
        keep = set()
        for a, b in self.config.chunks():
            if all(i in have for i in range(a, b)):
                keep.update(range(a, b))
        mask = np.array([int(s) in keep for s in data["sample"]], dtype=bool)
        self._rewrite({k: v[mask] for k, v in data.items()})
        return keep

    def _rewrite(self, data: dict[str, np.ndarray]) -> None:
        """Replace the CSV with these rows, atomically: a crash leaves the old or the new."""
        tmp = self.csv_path.with_name(self.csv_path.name + ".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns)
            for row in zip(*(data[c] for c in self.columns), strict=True):
                w.writerow([_fmt(v, c) for v, c in zip(row, self.columns, strict=True)])
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.csv_path)


def _fmt(v, column: str = "") -> str:
    if column in ("sample", "diverged") or isinstance(v, int):
        return str(int(v))
    v = float(v)
    return "nan" if math.isnan(v) else repr(v)


@dataclass
class SweepResult:
    data: dict[str, np.ndarray]
    flown: int  # samples flown by this call (not resumed)
    wall_s: float
    interrupted: bool = False


def sweep(
    config: SweepConfig,
    out: Path,
    scheduler: str | None = None,
    resume: bool = False,
    show_progress: bool = True,
    on_chunk: Callable[[int], None] | None = None,
) -> SweepResult:
    """Fly the campaign into ``out``; Ctrl-C keeps the finished chunks (``interrupted``)."""
    rows = Rows(out, config)
    # Connect first: a scheduler that does not answer leaves no file behind.
    connection = _Cluster(scheduler) if scheduler is not None else None
    try:
        done = rows.start(resume)
    except BaseException:
        if connection is not None:
            connection.close()
        raise
    todo = [(a, b) for a, b in config.chunks() if not all(i in done for i in range(a, b))]
    progress = Progress(len(config.chunks()), "sweep")
    progress.enabled = progress.enabled and show_progress
    for _ in range(len(config.chunks()) - len(todo)):
        progress.done += 1
    t0 = time.perf_counter()
    flown = 0
    interrupted = False
    results = _embedded(config, todo) if connection is None else _dask(connection, config, todo)
    try:
        for chunk in results:
            rows.append(chunk)
            flown += len(chunk["sample"])
            progress.advance(f"{flown} flights")
            if on_chunk:
                on_chunk(flown)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        results.close()
    wall = time.perf_counter() - t0
    data = rows.read() if interrupted else rows.finish()
    return SweepResult(data, flown, wall, interrupted)


def _embedded(config: SweepConfig, todo):
    """Chunks in order; the next one is packed in a thread while this one flies (the
    compiled kernel runs without the GIL), which keeps both cores busy."""
    from concurrent.futures import ThreadPoolExecutor

    if not todo:
        return
    with ThreadPoolExecutor(1) as pool:
        nxt = pool.submit(prepare_chunk, task_of(config, *todo[0]))
        for k in range(len(todo)):
            prepared = nxt.result()
            if k + 1 < len(todo):
                nxt = pool.submit(prepare_chunk, task_of(config, *todo[k + 1]))
            yield fly_chunk(prepared)


class _Cluster:
    """A connection to a Dask scheduler (and the LocalCluster behind ``local:N``)."""

    def __init__(self, scheduler: str) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise InputError(
                "--scheduler needs Dask distributed: pip install 'quad-sitl[cluster]'"
            ) from None
        self.cluster = None
        if scheduler.startswith("local:"):
            n = scheduler.split(":", 1)[1]
            if not (n.isdigit() and 1 <= int(n) <= 256):
                raise InputError(f"--scheduler local:N needs N in [1, 256], got {n!r}")
            # silence_logs: a worker still heartbeating while Ctrl-C closes the scheduler logs
            # its race as an ERROR with a traceback, which reads as a crash of the sweep.
            self.cluster = LocalCluster(
                n_workers=int(n), threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.CRITICAL,
            )  # fmt: skip
            self.client = Client(self.cluster)
        elif scheduler.startswith(("tcp://", "tls://")):
            try:
                self.client = Client(scheduler, timeout=5)
            except (OSError, TimeoutError) as e:
                raise OSError(f"no Dask scheduler answers at {scheduler}: {e}") from None
        else:
            raise InputError(f"--scheduler takes tcp://HOST:PORT or local:N, got {scheduler!r}")

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _dask(connection: _Cluster, config: SweepConfig, todo):
    from distributed import as_completed

    client = connection.client
    tag = f"sweep-{config.digest()}-{uuid.uuid4().hex[:8]}"
    try:
        # One core per task: a worker runs as many chunks at once as it has threads, and the
        # kernel releases the GIL, so threads and processes both fill the cores.
        futures = [
            client.submit(
                run_chunk, task_of(config, a, b, 1), key=f"{tag}-{a}", pure=False, retries=3
            )
            for a, b in todo
        ]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.cancel(futures)
    finally:
        connection.close()


def summary(config: SweepConfig, data: dict[str, np.ndarray]) -> str:
    """Quantiles per metric over the flights that did not diverge, and divergence rates."""
    if config.kind == "recover":
        return recovery_summary(config, data)
    n = len(data["sample"])
    div = data["diverged"].astype(bool)
    lines = [
        f"{n} flights of a {config.step:g} m step on {config.axis}, {config.duration:g} s each; "
        f"diverged {div.sum()} ({100.0 * div.mean() if n else 0.0:.2f} %)",
        "",
        f"{'metric':<18} {'p5':>10} {'p25':>10} {'median':>10} {'p75':>10} {'p95':>10} "
        f"{'never':>7}",
    ]
    for k in METRICS:
        v = data[k][~div]
        never = ""
        if k in ("settling_time_s", "rise_time_s"):
            never = f"{100.0 * np.isnan(v).mean():6.1f}%" if len(v) else ""
        v = v[np.isfinite(v)]
        q = np.quantile(v, [0.05, 0.25, 0.5, 0.75, 0.95]) if len(v) else [math.nan] * 5
        lines.append(f"{k:<18} " + " ".join(f"{x:10.4g}" for x in q) + f" {never:>7}")
    rep = config.report
    if rep.by:
        lines += ["", *divergence_table(data, rep.by, rep.bins, rep.split, rep.metric)]
    return "\n".join(lines)


def divergence_table(
    data, by: str, bins: int, split: str | None, metric: str = "steady_rms_error"
) -> list[str]:
    """Per bin of ``by`` (and value of ``split``): divergence rate, the median of ``metric``
    over the flights that did not diverge, and the number of flights."""
    x = data[by]
    edges = np.linspace(x.min(), x.max(), bins + 1) if len(x) else np.zeros(bins + 1)
    groups = [None] if split is None else sorted(set(data[split].tolist()))
    width = 26
    head = f"{by + ' bin':<20} " + " ".join(
        f"{'all' if g is None else f'{split}={g:g}':>{width}}" for g in groups
    )
    lines = [
        f"by {by}"
        + (f" and {split}" if split else "")
        + f": diverged %, median {metric} (flights)",
        head,
    ]
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1)
    div = data["diverged"].astype(bool)
    for b in range(bins):
        cells = []
        for g in groups:
            m = idx == b
            if g is not None:
                m &= data[split] == g
            k = int(m.sum())
            rate = 100.0 * div[m].mean() if k else math.nan
            v = data[metric][m & ~div]
            v = v[np.isfinite(v)]
            med = float(np.median(v)) if len(v) else math.nan
            cells.append(f"{rate:6.1f}% {med:9.4g} ({k:5d})")
        row = " ".join(f"{c:>{width}}" for c in cells)
        lines.append(f"[{edges[b]:7.3g}, {edges[b + 1]:7.3g}]   {row}")
    return lines


def recovery_summary(config: SweepConfig, data: dict[str, np.ndarray]) -> str:
    """Shares converged and within the bound, quantiles of the times, and the convergence map
    over ``[report] map`` for each value of ``split``."""
    n = len(data["sample"])
    conv, within = data["converged"].astype(bool), data["within_bound"].astype(bool)
    div = data["diverged"].astype(bool)

    def pct(m):
        return 100.0 * m.mean() if len(m) else math.nan

    lines = [
        f"{n} recover flights, {config.duration:g} s each: converged {conv.sum()} "
        f"({pct(conv):.2f} %), within their bound {within.sum()} ({pct(within):.2f} %), "
        f"diverged {div.sum()} ({pct(div):.2f} %)",
        "",
        f"{'metric':<18} {'p5':>10} {'median':>10} {'p95':>10} {'max':>10}",
    ]
    settled = data["settled"].astype(bool)
    lines.insert(1, f"settled (came to rest anywhere) {settled.sum()} ({pct(settled):.2f} %)")
    for k in ("converge_time_s", "settle_time_s", "bound_s", "max_error_m"):
        v = data[k][np.isfinite(data[k])]
        q = [*np.quantile(v, [0.05, 0.5, 0.95]), v.max()] if len(v) else [math.nan] * 4
        lines.append(f"{k:<18} " + " ".join(f"{x:10.4g}" for x in q))
    rep = config.report
    if rep.split:
        lines += ["", f"{rep.split:<16} {'flights':>8} {'converged':>10} {'in bound':>9} "
                  f"{'settled':>8} {'diverged':>9}"]  # fmt: skip
        for g in np.unique(data[rep.split]):
            m = data[rep.split] == g
            lines.append(f"{g:<16.4g} {m.sum():8d} {pct(conv[m]):9.1f}% {pct(within[m]):8.1f}% "
                         f"{pct(settled[m]):7.1f}% {pct(div[m]):8.1f}%")  # fmt: skip
    if rep.map:
        lines += ["", *convergence_map(data, rep.map, rep.split, rep.metric)]
    return "\n".join(lines)


def convergence_map(
    data: dict[str, np.ndarray],
    axes: tuple[str, str],
    split: str | None,
    metric: str = "converged",
) -> list[str]:
    """% of flights ``metric`` (converged, settled, within_bound) per value of ``axes[0]``
    (rows) and ``axes[1]`` (columns), one Markdown table per value of ``split``."""
    rows, cols = (np.unique(data[a]) for a in axes)
    groups = [None] if split is None else np.unique(data[split]).tolist()
    conv = data[metric].astype(bool)
    out = []
    for g in groups:
        sel = np.ones(len(conv), bool) if g is None else data[split] == g
        out.append(f"% {metric}, {axes[0]} down, {axes[1]} across"
                   + ("" if g is None else f", {split} = {g:g}"))  # fmt: skip
        out.append("")
        out.append(f"| {axes[0]} \\ {axes[1]} | " + " | ".join(f"{c:.3g}" for c in cols) + " |")
        out.append("|---" * (len(cols) + 1) + "|")
        for r in rows:
            cells = []
            for c in cols:
                m = sel & (data[axes[0]] == r) & (data[axes[1]] == c)
                cells.append(f"{100.0 * conv[m].mean():.0f}" if m.any() else "")
            out.append(f"| {r:.3g} | " + " | ".join(cells) + " |")
        out.append("")
    return out
