"""``quad-sitl bench --sweep N``: sweep throughput, embedded and on local Dask clusters.

The campaign is ten-second flights at the default rates: a 1 m step on x under the paper's
disturbance, on airframes of mass x0.8-1.4 and inertia x0.8-1.2 (``examples/sweeps/quick.toml``).
Cluster figures start timing after every worker has flown a warm-up chunk (numba's compiled
cache loaded), so they measure flying, not start-up.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from quad_sitl.tools import sweep_config
from quad_sitl.tools.sweep import sweep

TARGET_S = 300.0  # s for 100 000 ten-second flights on this machine, embedded
CAMPAIGN = {
    "scenario": {"axis": "x", "step": 1.0, "duration": 10.0, "seed": 1, "chunk": 1000},
    "params": {"DIST_KIND": 3},
    "sample": {
        "SIM_MASS_SCALE": {"uniform": [0.8, 1.4]},
        "SIM_IXX_SCALE,SIM_IYY_SCALE,SIM_IZZ_SCALE": {"uniform": [0.8, 1.2]},
    },
}


def campaign(samples: int, chunk: int = 1000) -> sweep_config.SweepConfig:
    sc = {**CAMPAIGN["scenario"], "samples": samples, "chunk": chunk}
    return sweep_config.parse({**CAMPAIGN, "scenario": sc})


def run_sweep_bench(samples: int, cluster_samples: int, max_workers: int) -> int:
    cores = os.cpu_count() or 1
    print(f"quad-sitl bench --sweep, {time.strftime('%Y-%m-%d %H:%M')}; {cores} cores")
    with tempfile.TemporaryDirectory(prefix="quad-sitl-sweep-bench-") as tmp:
        tmp = Path(tmp)
        sweep(campaign(200, 200), tmp / "warm.csv", show_progress=False)  # compile once
        t0 = time.perf_counter()
        r = sweep(campaign(samples), tmp / "embedded.csv")
        wall = time.perf_counter() - t0
        per_100k = wall * 100_000 / samples
        verdict = "meets" if per_100k <= TARGET_S else "misses"
        print(
            f"embedded: {r.flown} ten-second flights in {wall:.1f} s, {r.flown / wall:.0f} "
            f"flights/s, {r.flown * 10 / wall:.0f}x real time in total; 100 000 flights "
            f"would take {per_100k:.0f} s ({verdict} {TARGET_S:.0f} s)"
        )
        try:
            from distributed import LocalCluster
        except ImportError:
            print("cluster: dask distributed is not installed (pip install 'quad-sitl[cluster]')")
            return 0
        print(f"LocalCluster, single-threaded workers, {cluster_samples} flights, chunk 250:")
        base = None
        for n in range(1, max_workers + 1):
            with LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster:
                warm = campaign(250 * n, 250)
                sweep(warm, tmp / f"warm{n}.csv", cluster.scheduler_address, show_progress=False)
                t0 = time.perf_counter()
                r = sweep(
                    campaign(cluster_samples, 250),
                    tmp / f"c{n}.csv",
                    cluster.scheduler_address,
                    show_progress=False,
                )
                rate = r.flown / (time.perf_counter() - t0)
            base = base or rate
            print(
                f"   {n} worker{'s' if n > 1 else ' '}: {rate:7.0f} flights/s  "
                f"(x{rate / base:.2f} of one worker)"
            )
    return 0
