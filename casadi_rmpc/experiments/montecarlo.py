"""Monte-Carlo campaigns of independent closed-loop runs.

``run_campaign(job, seeds)`` runs ``job(seed)`` for every seed on a local process pool (default),
in this process (``workers=1``), or on a Dask distributed cluster (``scheduler="tcp://host:port"``
or a ``distributed.Client``). A run is a pure function of its seed, so the results are identical
whichever backend is used. A run that raises is reported with its seed and traceback — never
dropped silently.
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

from .._validate import as_positive_int
from ..errors import InvalidArgumentError

__all__ = ["CampaignResult", "run_campaign", "worker_cache", "ClosedLoopTally", "wilson_interval", "clustered_interval",
           "rate", "guarantee_record"]


@dataclass
class CampaignResult:
    seeds: list
    results: dict = field(default_factory=dict)  # seed -> result
    failures: dict = field(default_factory=dict)  # seed -> traceback text
    backend: str = "local"

    @property
    def ok(self) -> list:
        """Results of the successful runs, in seed order."""
        return [self.results[s] for s in self.seeds if s in self.results]


#: True in a pool worker while it runs a job (its SIGTERM handler unwinds the job, or exits when idle)
_IN_TASK = False

#: what campaign jobs build once per process (see ``worker_cache``); the package's only
#: module-level cache (tests/test_structure.py checks that)
_PROCESS_CACHE: dict = {}


def worker_cache(*key) -> dict:
    """A dict that lives as long as this process, one per ``key``: a picklable campaign job
    keeps in it what it builds once per worker (a solver, a plant, a design) instead of per job.
    The key must hold everything the cached objects depend on (the job's own fields)."""
    return _PROCESS_CACHE.setdefault(key, {})


class _Safe:
    """Picklable wrapper: returns ("ok", value) or ("error", traceback) so no backend loses a failure."""

    def __init__(self, job):
        self.job = job

    def __call__(self, seed):
        global _IN_TASK
        _IN_TASK = True
        try:
            return seed, "ok", self.job(seed)
        except Exception:  # noqa: BLE001 - reported to the caller with the seed
            return seed, "error", traceback.format_exc()
        finally:
            _IN_TASK = False


def _bar(total: int, desc: str, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm  # a core dependency

    return tqdm(total=total, desc=desc, mininterval=1.0, leave=False)


def _worker_signals() -> None:
    """A pool worker ignores Ctrl-C (the parent gets it and decides) and turns SIGTERM, which the
    parent sends on an interrupt, into KeyboardInterrupt, so the job unwinds: a run folder is
    marked interrupted, a child process group is stopped."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def interrupted(signum, frame):
        if not _IN_TASK:  # idle between jobs: nothing to unwind, leave without a traceback
            os._exit(128 + signum)
        raise KeyboardInterrupt(signum)

    signal.signal(signal.SIGTERM, interrupted)


def run_campaign(job, seeds, workers: int | None = None, scheduler=None, progress: bool = True,
                 desc: str = "campaign") -> CampaignResult:
    """Run ``job(seed)`` for each seed; see the module docstring for the backends.

    A seed here is a run's key (an int or a tuple such as (case, roll-out)); the job derives
    its random streams from its own base seed and this key by ``experiments.seeds.stream``.

    ``job`` must be picklable (a module-level function or an instance of a module-level class)
    for the process-pool and Dask backends.
    """
    seeds = list(seeds)
    if len(set(seeds)) != len(seeds):
        raise InvalidArgumentError("seeds must be distinct")
    safe = _Safe(job)
    out = CampaignResult(seeds)
    bar = _bar(len(seeds), desc, progress and len(seeds) > 1)

    def collect(item):
        seed, kind, value = item
        (out.results if kind == "ok" else out.failures)[seed] = value
        if bar is not None:
            bar.update(1)

    if scheduler is not None:
        out.backend = "dask"
        from distributed import Client
        from distributed import as_completed as dask_completed

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        try:
            futures = client.map(safe, seeds, pure=False)
            for fut in dask_completed(futures):
                collect(fut.result())
        finally:
            if client is not scheduler:
                client.close()
    else:
        workers = (os.cpu_count() or 1) if workers is None else as_positive_int(workers, "workers")
        if workers == 1:
            out.backend = "in-process"
            for seed in seeds:
                collect(safe(seed))
        else:
            out.backend = f"local process pool ({workers} workers)"
            # spawn, not fork: a forked child inherits OpenBLAS's thread pool state and can spin
            # forever in its first BLAS call (seen here: both workers at 100% CPU, no progress).
            ctx = multiprocessing.get_context("spawn")
            # workers ignore Ctrl-C: the parent gets it, cancels what has not started, stops what
            # runs (SIGTERM: the job unwinds as interrupted) and says so once
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_signals) as pool:
                futures = [pool.submit(safe, s) for s in seeds]
                try:
                    for fut in as_completed(futures):
                        collect(fut.result())
                except KeyboardInterrupt:
                    _stop_workers(pool)
                    raise
    if bar is not None:
        bar.close()
    return out


def _stop_workers(pool, grace_s: float = 10.0) -> None:
    """Cancel the pending jobs and stop the running ones (SIGTERM, then SIGKILL after ``grace_s``)."""
    procs = list(getattr(pool, "_processes", {}).values())  # the executor keeps no public handle
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(grace_s)
        if proc.is_alive():
            proc.kill()


@dataclass
class ClosedLoopTally:
    """Counts over closed-loop runs: runs, steps, untightened state and input
    violations, steps without a certified input, and steps decided by a backup policy.

    ``add(result, X, U, steps)`` counts one LoopResult of a run that was asked for ``steps``
    steps (steps it never reached count as infeasible: the run stopped without an input)."""

    runs: int = 0
    steps: int = 0
    state_violations: int = 0
    input_violations: int = 0
    infeasible_steps: int = 0
    backup_steps: int = 0

    def add(self, result, X, U, steps: int) -> None:
        """Count one run."""
        v = result.violations(X, U)
        status = result.status
        self.runs += 1
        self.steps += len(status)
        self.state_violations += v["state"]
        self.input_violations += v["input"]
        self.backup_steps += sum(s == "backup" for s in status)
        self.infeasible_steps += sum(s not in ("optimal", "backup") for s in status) + steps - len(status)

    def to_dict(self) -> dict:
        """Plain-JSON counts."""
        return dict(self.__dict__)


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % for the default z)."""
    if trials <= 0:
        return (0.0, 1.0)
    p = successes / trials
    d = 1 + z * z / trials
    c = (p + z * z / (2 * trials)) / d
    h = z * ((p * (1 - p) / trials + z * z / (4 * trials * trials)) ** 0.5) / d
    return (max(0.0, c - h), min(1.0, c + h))


def clustered_interval(successes_per_run, trials_per_run, z: float = 1.959964) -> tuple[float, float]:
    """An interval for a rate pooled over runs whose trials are correlated within a run (the steps
    of one closed loop: a violation at t makes one at t + 1 likelier) but independent across runs:
    the ratio estimator's normal interval, its standard error from the spread of the per-run
    counts. The Wilson interval of the pooled count would assume independent steps and be too
    narrow."""
    import numpy as np

    s = np.asarray(successes_per_run, float)
    n = np.asarray(trials_per_run, float) * np.ones_like(s)
    if len(s) < 2 or n.sum() <= 0:
        return (0.0, 1.0)
    r = s.sum() / n.sum()
    se = np.sqrt(np.sum((s - r * n) ** 2) / (len(s) * (len(s) - 1))) / n.mean()
    return (max(0.0, float(r - z * se)), min(1.0, float(r + z * se)))


def rate(successes: int, trials: int, seed, text_value: float | None = None) -> dict:
    """A rate as results.json reports it: value, trials, seed, its 95 % Wilson interval and, for a
    figure of the text, whether the text's value lies inside the interval."""
    lo, hi = wilson_interval(int(successes), int(trials))
    out = {"value": successes / trials if trials else None, "successes": int(successes), "trials": int(trials),
           "seed": seed, "wilson95": [lo, hi]}
    if text_value is not None:
        out.update({"text": text_value, "text_inside_interval": bool(lo <= text_value <= hi)})
    return out



def guarantee_record(claim: str, trials: int, violations: int, holds: bool, ci95=None, **extra) -> dict:
    """A guarantee as results.json reports it (the contract of the method families' scenarios):
    ``claim``, ``holds``, ``trials``, ``violations``, ``rate`` and ``ci95`` (the Wilson interval
    unless given, e.g. a run-clustered one), then ``extra``."""
    trials, violations = int(trials), int(violations)
    ci = list(wilson_interval(violations, trials)) if ci95 is None else [float(v) for v in ci95]
    return {"claim": claim, "holds": bool(holds and trials > 0), "trials": trials, "violations": violations,
            "rate": violations / trials if trials else None, "ci95": ci, **extra}
