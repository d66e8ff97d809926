"""ampyc's controllers on ampyc's own parameters, for the side-by-side scenarios (ampyc is an
optional peer: ``load`` returns None when it is not installed)."""

from __future__ import annotations

import importlib
import time

import numpy as np


class AmpycController:
    """ampyc's ``controller`` (a class name of ``ampyc.controllers``) on ``params`` (of
    ``ampyc.params``) and its ``system`` class (of ``ampyc.systems``); extra arguments go to the
    controller. ``solve(x, **extra)`` is its first planned input, None when it reports an error."""

    def __init__(self, controller: str, params: str, system: str, *args, **kwargs):
        mods = {name: importlib.import_module(f"ampyc.{name}") for name in ("controllers", "params", "systems")}
        self.params = getattr(mods["params"], params)()
        self.sys = getattr(mods["systems"], system)(self.params.sys)
        self.ctrl = getattr(mods["controllers"], controller)(self.sys, self.params.ctrl, *args, **kwargs)

    def solve(self, x, **extra):
        u, _, err = self.ctrl.solve(np.asarray(x, float), additional_parameters=extra, verbose=False)
        return None if err is not None else np.atleast_1d(np.asarray(u, float).reshape(self.sys.m, -1)[:, 0])


def load(controller: str, params: str, system: str, *args, **kwargs) -> AmpycController | None:
    """The wrapper, or None without ampyc."""
    try:
        return AmpycController(controller, params, system, *args, **kwargs)
    except ImportError:
        return None


def closed_loop(amp: AmpycController, x0, steps: int, step, X, U) -> dict:
    """ampyc's controller in our loop: ``step(x, u, t)`` is the true system; the violations of X
    and U (tolerance 1e-9), whether a solve failed (the run stops there), the solve times."""
    x = np.asarray(x0, float).copy()
    out = {"violations": 0, "unsolved": 0, "steps": 0, "times_s": []}
    for t in range(steps):
        t0 = time.perf_counter()
        u = amp.solve(x)
        out["times_s"].append(time.perf_counter() - t0)
        if u is None:
            out["unsolved"] += 1
            break
        x = step(x, u, t)
        out["steps"] += 1
        out["violations"] += int(not X.contains(x, tol=1e-9)) + int(not U.contains(u, tol=1e-9))
    return out
