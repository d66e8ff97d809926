"""One scenario's run: its module's ``run(fast, seed, out, ...)`` inside a locked ``RunFolder``,
the results made JSON-safe, its declared ``CLAIMS`` checked on them, ``results.json`` written.

The scenario module is given by the caller (the CLI loads it from ``casadi_rmpc.scenarios``; the
report imports it by the module path of the registry it was handed): nothing here imports the
scenarios, so the library does not depend on its own application.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from .._optional import check_extras
from ..errors import InvalidArgumentError
from .claims import evaluate_claims
from .outputs import RunFolder, check_writable

__all__ = ["ScenarioRecord", "DEFAULT_CODEGEN_BOX", "run_module", "jsonable"]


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


#: states of the codegen self-check and the export are uniform in [-box, box]^nx; the default lies
#: beyond the text's state sets of ±8, so infeasible states are part of every sample
DEFAULT_CODEGEN_BOX = 9.0


@dataclass(frozen=True)
class ScenarioRecord:
    """What a scenario module declares, read once: its summary, claims, the extras it needs,
    whether it uses MuJoCo or fans out a campaign (its ``run`` takes ``workers``), its solvers for
    ``casadi-rmpc codegen``/``export`` (``codegen_declarations``), the box their check states
    are drawn from (``CODEGEN_BOX``), and what ``casadi-rmpc export`` exports
    (``export_controllers``: name -> declaration or bank; default the codegen declarations). ``ScenarioRecord.of`` refuses a module that lacks ``run``
    or ``SUMMARY``."""

    id: str
    module: ModuleType
    summary: str
    claims: tuple
    extras: tuple
    uses_mujoco: bool
    runs_campaign: bool
    codegen_declarations: Callable | None
    codegen_box: float
    export_controllers: Callable | None = None

    @classmethod
    def of(cls, scenario_id: str, module: ModuleType) -> "ScenarioRecord":
        """The record of ``module``, registered as ``scenario_id``."""
        run = getattr(module, "run", None)
        summary = getattr(module, "SUMMARY", None)
        if not callable(run) or not isinstance(summary, str):
            raise InvalidArgumentError(f"scenario {scenario_id}: its module must define run(fast, seed, out) and SUMMARY")
        mujoco = bool(getattr(module, "USES_MUJOCO", False))
        extras = tuple(getattr(module, "EXTRAS", ())) + (("mujoco",) if mujoco else ())
        return cls(scenario_id, module, summary, tuple(getattr(module, "CLAIMS", ())), extras, mujoco,
                   "workers" in inspect.signature(run).parameters, getattr(module, "codegen_declarations", None),
                   float(getattr(module, "CODEGEN_BOX", DEFAULT_CODEGEN_BOX)),
                   getattr(module, "export_controllers", None) or getattr(module, "codegen_declarations", None))

    @property
    def supports(self) -> list[str]:
        """What the scenario offers beyond ``run``: C solvers, MuJoCo, a campaign."""
        return [name for name, ok in (("codegen", self.codegen_declarations is not None), ("mujoco", self.uses_mujoco),
                                      ("campaign", self.runs_campaign)) if ok]


def run_module(module, scenario_id: str, fast: bool = False, seed: int = 0, out: str | Path | None = None,
               force: bool = False, workers: int | None = None, scheduler: str | None = None) -> dict:
    """Run scenario ``module`` (registered as ``scenario_id``) and write ``results.json`` and its
    figures to ``out`` (a RunFolder: locked while it runs, ``run.json`` says whether it
    completed). ``workers`` and ``scheduler`` (a Dask address) go to scenarios that run
    campaigns; others refuse them."""
    record = ScenarioRecord.of(scenario_id, module)
    campaign = {k: v for k, v in (("workers", workers), ("scheduler", scheduler)) if v is not None}
    if campaign and not record.runs_campaign:
        raise InvalidArgumentError(f"{scenario_id} runs no campaign: --workers/--scheduler do not apply")
    check_extras(record.extras + (("dist",) if scheduler else ()), scenario_id)
    out = Path(out or Path("out") / scenario_id)
    check_writable(out, "--out")
    with RunFolder(out, scenario_id, seed, fast, force=force) as folder:
        np.random.seed(seed)
        t0 = time.perf_counter()
        results = module.run(fast=fast, seed=seed, out=out, **campaign)
        results = jsonable({"scenario": scenario_id, "fast": bool(fast), "seed": int(seed), **results,
                            "wall_time_s": time.perf_counter() - t0})
        results["claim_checks"] = evaluate_claims(record.claims, results)
        folder.complete(results)
    return results
