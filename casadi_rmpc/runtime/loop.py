"""The fixed-rate control loop, the robust controller with its documented fallbacks, and faults.

``run_loop(controller, plant, steps, control_dt)`` applies each input with a zero-order hold for
control_dt / plant.dt plant steps (an integer, checked), records the trajectory, the solve
latencies (median, p99, max) and deadline misses against a real-time budget. ``paced=True`` waits
for the wall clock between ticks; the default runs as fast as possible.

``RobustController`` wraps an interpreted or compiled solver (anything with ``solve(x)``). Its
fallback, used on an infeasible or failed QP, an exception in the solver, a NaN measurement or a
deadline overrun, is documented and logged (QUALITY.md F8):

1. the time-shifted previous plan, where the declaration has one: for tube formulations
   u = K x + v_{k|t-k} (the shrinking-tube candidate of the shifting argument), for disturbance
   feedback the nominal v_{k|t-k};
2. otherwise, or once the previous plan is used up, u = K x clipped to the box hull of U.

A NaN measurement is replaced by the last finite one (the backup needs a state). The next step
solves normally again: a fault never disables the controller.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .._validate import as_positive_int
from ..errors import InvalidArgumentError, RmpcError

__all__ = ["PlantError", "Fault", "LoopResult", "RobustController", "run_loop"]


class PlantError(RmpcError, RuntimeError):
    """A plant's simulation became unstable or invalid (e.g. MuJoCo warnings, NaN state)."""


@dataclass
class Fault:
    step: int
    kind: str  # "infeasible" | "failed" | "exception" | "nan_measurement" | "deadline" | "plant"
    action: str
    detail: str = ""


class RobustController:
    """solver + fallback policy. ``__call__(x, deadline_s=None) -> (u, info)``."""

    def __init__(self, solver, K, U, shift: str | None = None):
        """shift: "tube" (u = Kx + v_k), "open_loop" (u = v_k) or None (no plan shifting)."""
        if shift not in (None, "tube", "open_loop"):
            raise InvalidArgumentError(f"shift {shift!r} unknown; valid: None, 'tube', 'open_loop'")
        self.solver = solver
        self.K = np.atleast_2d(np.asarray(K, float))
        V = U.vertices
        self.u_lo, self.u_hi = V.min(axis=0), V.max(axis=0)
        self.shift = shift
        self.faults: list[Fault] = []
        self.step = 0
        self._plan = None  # (v sequence, step it was computed at)
        self._last_x = None

    def backup(self, x) -> tuple[np.ndarray, str]:
        if self._plan is not None and self.shift is not None:
            v, t0 = self._plan
            k = self.step - t0
            if k < len(v):
                u = self.K @ x + v[k] if self.shift == "tube" else v[k]
                return np.clip(np.atleast_1d(u), self.u_lo, self.u_hi), f"shifted plan (k = {k})"
        return np.clip(self.K @ x, self.u_lo, self.u_hi), "u = Kx clipped to U"

    def __call__(self, x, deadline_s: float | None = None):
        x = np.asarray(x, float)
        info = {"fallback": None}
        if not np.all(np.isfinite(x)):
            x_used = self._last_x if self._last_x is not None else np.zeros_like(x)
            u, action = self.backup(x_used)
            self._log("nan_measurement", action)
            info["fallback"] = action
            self.step += 1
            return u, info
        self._last_x = x
        t0 = time.perf_counter()
        try:
            sol = self.solver.solve(x)
        except Exception as exc:  # noqa: BLE001 - every solver error becomes a logged fallback
            sol, err = None, f"{type(exc).__name__}: {exc}"
        else:
            err = ""
        latency = time.perf_counter() - t0
        info["latency_s"] = latency
        if sol is not None and sol.success and (deadline_s is None or latency <= deadline_s):
            nu = len(sol.u)
            v = sol.plan.get("v")
            if v is not None:
                self._plan = (np.asarray(v).reshape(-1, nu), self.step)
            info["solution"] = sol
            self.step += 1
            return sol.u, info
        kind = ("exception" if sol is None else "deadline" if sol.success else sol.status)
        u, action = self.backup(x)
        self._log(kind, action, err or (f"{latency * 1e6:.0f} us" if kind == "deadline" else ""))
        info["fallback"] = action
        self.step += 1
        return u, info

    def _log(self, kind, action, detail=""):
        self.faults.append(Fault(self.step, kind, action, detail))


@dataclass
class LoopResult:
    x: np.ndarray
    u: np.ndarray
    latency_s: np.ndarray
    deadline_misses: int
    faults: list = field(default_factory=list)
    stopped_early: bool = False

    def latency_stats(self) -> dict:
        lat = self.latency_s[np.isfinite(self.latency_s)]
        if len(lat) == 0:
            return {"median_us": None, "p99_us": None, "max_us": None}
        return {"median_us": float(np.median(lat) * 1e6), "p99_us": float(np.percentile(lat, 99) * 1e6),
                "max_us": float(lat.max() * 1e6)}


def run_loop(controller, plant, steps: int, control_dt: float, budget_s: float | None = None,
             paced: bool = False, x0=None) -> LoopResult:
    """Run ``steps`` control steps of ``controller`` on ``plant`` (see the module docstring)."""
    steps = as_positive_int(steps, "steps")
    plant_dt = float(getattr(plant, "dt", None) or control_dt)
    ratio = control_dt / plant_dt
    if not (control_dt > 0 and abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1):
        raise InvalidArgumentError(f"control_dt = {control_dt} must be a positive integer multiple of the "
                                   f"plant step {plant_dt}")
    substeps = int(round(ratio))
    budget = control_dt if budget_s is None else float(budget_s)
    x = plant.reset(x0) if x0 is not None else plant.state()
    xs, us, lats, faults, misses = [x], [], [], [], 0
    next_tick = time.perf_counter()
    stopped = False
    for k in range(steps):
        t0 = time.perf_counter()
        u, info = controller(plant.measure() if hasattr(plant, "measure") else x, deadline_s=budget)
        lat = info.get("latency_s", time.perf_counter() - t0)
        lats.append(lat)
        if lat > budget:
            misses += 1
        us.append(np.asarray(u, float))
        try:
            for _ in range(substeps):
                x = plant.step(u)
        except PlantError as exc:
            faults.append(Fault(k, "plant", "run stopped", str(exc)))
            stopped = True
            break
        xs.append(x)
        if paced:
            next_tick += control_dt
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
    faults = list(getattr(controller, "faults", [])) + faults
    nu = len(us[0]) if us else 0
    return LoopResult(np.array(xs), np.array(us).reshape(-1, nu), np.array(lats), misses, faults, stopped)

