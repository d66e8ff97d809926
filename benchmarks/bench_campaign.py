"""Campaign throughput (runs per second) on 1 and 2 local workers and a 2-worker Dask LocalCluster,
as ratios measured in one run (LRBF runs of P-7.5)."""

from __future__ import annotations

import time

from casadi_rmpc.algorithms.lrbf import LRBFJob
from casadi_rmpc.experiments.montecarlo import run_campaign


def run(fast: bool = False) -> dict:
    task = LRBFJob("lrbf", "uniform", 0.05, 3 if fast else 10)
    seeds = list(range(6 if fast else 24))
    out = {}
    for name, kwargs in (("in_process", {"workers": 1}), ("local_2_workers", {"workers": 2})):
        t = time.perf_counter()
        res = run_campaign(task, seeds, progress=False, **kwargs)
        dt = time.perf_counter() - t
        out[name] = {"runs": len(res.ok), "seconds": dt, "runs_per_s": len(res.ok) / dt}
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        out["dask_2_workers"] = {"skipped": "distributed is not installed (extra 'dist')"}
    else:
        with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as c, \
                Client(c) as client:
            t = time.perf_counter()
            res = run_campaign(task, seeds, scheduler=client, progress=False)
            dt = time.perf_counter() - t
        out["dask_2_workers"] = {"runs": len(res.ok), "seconds": dt, "runs_per_s": len(res.ok) / dt}
    base = out["in_process"]["runs_per_s"]
    per_run = 1.0 / base
    for v in out.values():
        if "runs_per_s" in v:
            v["speedup_vs_in_process"] = v["runs_per_s"] / base
            # T(n) = start-up + n t_1 / 2 on two workers against n t_1 in process: the start-up this
            # run implies, and from how many runs the two workers pay off (n* = 2 start-up / t_1)
            startup = max(v["seconds"] - v["runs"] * per_run / 2, 0.0)
            v["startup_s"] = startup
            v["break_even_runs"] = 2 * startup / per_run
    out["in_process"].pop("break_even_runs", None)
    out["in_process"].pop("startup_s", None)
    out["note"] = ("pool and cluster times include worker start-up (a spawned interpreter importing casadi) and one "
                   "QP build per worker: with this few runs they are slower than in process; break_even_runs is "
                   "the campaign size from which two workers pay off, under T(n) = start-up + n t_1 / 2")
    return out
