"""One scenario's run: its module's ``run(fast, seed, out, ...)`` inside a locked ``RunFolder``,
the results made JSON-safe, its declared ``CLAIMS`` checked on them, ``results.json`` written.

The scenario module is given by the caller (the CLI loads it from ``casadi_rmpc.scenarios``; the
report imports it by the module path of the registry it was handed): nothing here imports the
scenarios, so the library does not depend on its own application.
"""

from __future__ import annotations

import inspect
import time
from pathlib import Path

import numpy as np

from .._optional import check_extras
from ..errors import InvalidArgumentError
from .claims import evaluate_claims
from .outputs import RunFolder, check_writable

__all__ = ["run_scenario", "scenario_extras", "supports", "jsonable"]


def jsonable(obj):
    """``obj`` with numpy scalars and arrays as Python values and non-finite floats as strings."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if np.isfinite(f) else str(f)
    return obj


def scenario_extras(module) -> tuple:
    """The extras a scenario module needs: its ``EXTRAS``, and ``mujoco`` when it uses MuJoCo."""
    return tuple(getattr(module, "EXTRAS", ())) + (("mujoco",) if getattr(module, "USES_MUJOCO", False) else ())


def supports(module) -> list[str]:
    """What a scenario module offers beyond ``run``: C solvers, MuJoCo, a campaign."""
    return [name for name, ok in (("codegen", hasattr(module, "codegen_declarations")),
                                  ("mujoco", getattr(module, "USES_MUJOCO", False)),
                                  ("campaign", runs_campaign(module))) if ok]


def runs_campaign(module) -> bool:
    """Whether the scenario's ``run`` takes ``workers``/``scheduler`` (it fans out a campaign)."""
    return "workers" in inspect.signature(module.run).parameters


def run_scenario(module, scenario_id: str, fast: bool = False, seed: int = 0, out: str | Path | None = None,
                 force: bool = False, workers: int | None = None, scheduler: str | None = None) -> dict:
    """Run scenario ``module`` (registered as ``scenario_id``) and write ``results.json`` and its
    figures to ``out`` (a RunFolder: locked while it runs, ``run.json`` says whether it
    completed). ``workers`` and ``scheduler`` (a Dask address) go to scenarios that run
    campaigns; others refuse them."""
    campaign = {k: v for k, v in (("workers", workers), ("scheduler", scheduler)) if v is not None}
    if campaign and not runs_campaign(module):
        raise InvalidArgumentError(f"{scenario_id} runs no campaign: --workers/--scheduler do not apply")
    check_extras(scenario_extras(module) + (("dist",) if scheduler else ()), scenario_id)
    out = Path(out or Path("out") / scenario_id)
    check_writable(out, "--out")
    with RunFolder(out, scenario_id, seed, fast, force=force) as folder:
        np.random.seed(seed)
        t0 = time.perf_counter()
        results = module.run(fast=fast, seed=seed, out=out, **campaign)
        results = jsonable({"scenario": scenario_id, "fast": bool(fast), "seed": int(seed), **results,
                            "wall_time_s": time.perf_counter() - t0})
        results["claim_checks"] = evaluate_claims(getattr(module, "CLAIMS", ()), results)
        folder.complete(results)
    return results
