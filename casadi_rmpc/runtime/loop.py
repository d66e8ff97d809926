"""The one closed loop: ``run_loop`` (fixed rate, optionally paced) and ``simulate`` (its unpaced form).

Per control step k: the Task measures the plant (default: the true state), the Observer turns the
measurement into an estimate (default: none), the Controller returns a ``Step``, the input is
held for control_dt / plant.dt plant steps (an integer, checked), and the Task says whether the
episode is over. A Task may also keep an episode's record through two optional hooks:
``after_step(k, x, step)`` (its return value is appended to ``LoopResult.records``) and
``outcome(result)`` (stored as ``LoopResult.outcome``), so nothing an episode measures lives in
mutated side state. Every step is recorded (input, source, Solution, latency, fault); the latencies
give median, p99 and max and the deadline misses against a real-time budget. ``paced=True``
waits for the wall clock between ticks; the default runs as fast as possible.

The loop stops early, keeping what it has, when the controller returns a non-finite input (a
robust MPC that reports infeasible inside its ROA is a failure the caller must see), when the
plant raises ``PlantError``, or when the Task is done.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .._validate import as_duration, as_positive_int, as_vector
from ..errors import InvalidArgumentError, PlantError
from .protocols import Fault, Source, Step

__all__ = ["LoopResult", "run_loop", "simulate"]


@dataclass
class LoopResult:
    """A closed-loop run: true states x (T+1, nx), inputs u (T, nu), one Step per control step,
    latencies, deadline misses, faults, why it stopped, the Task's verdict (None without one),
    and what the Task recorded: one entry per plant step from ``after_step`` and its ``outcome``."""

    x: np.ndarray
    u: np.ndarray
    steps: list
    latency_s: np.ndarray
    deadline_misses: int
    faults: list = field(default_factory=list)
    stopped_early: bool = False
    stop_reason: str = ""
    success: bool | None = None
    estimates: np.ndarray | None = None
    records: list = field(default_factory=list)
    outcome: object = None

    @property
    def status(self) -> list[str]:
        """Per step: the solver's status, or the source of a policy step ("backup", "rollout")."""
        return [s.status for s in self.steps]

    @property
    def solve_time_s(self) -> np.ndarray:
        """Per step: the solver's own solve time (0 for steps without a Solution)."""
        return np.array([getattr(s.solution, "solve_time_s", 0.0) for s in self.steps])

    @property
    def feasible_steps(self) -> int:
        """Steps whose solver answer was optimal."""
        return sum(s == "optimal" for s in self.status)

    def violations(self, X, U, tol: float = 1e-9) -> dict:
        """Counts of untightened state and input constraint violations."""
        xs = self.x[np.all(np.isfinite(self.x), axis=1)]
        us = self.u[np.all(np.isfinite(self.u), axis=1)]
        return {"state": int(np.sum(~X.contains(xs, tol=tol))) if len(xs) else 0,
                "input": int(np.sum(~U.contains(us, tol=tol))) if len(us) else 0}

    def latency_stats(self) -> dict:
        """Median, p99 and max controller latency in microseconds (None when nothing was timed)."""
        lat = self.latency_s[np.isfinite(self.latency_s)]
        if len(lat) == 0:
            return {"median_us": None, "p99_us": None, "max_us": None}
        return {"median_us": float(np.median(lat) * 1e6), "p99_us": float(np.percentile(lat, 99) * 1e6),
                "max_us": float(lat.max() * 1e6)}


def _as_input(u, k: int):
    try:
        return np.atleast_1d(np.asarray(u, dtype=float)), None
    except (TypeError, ValueError):
        return None, Fault(k, "bad_input", "run stopped", f"the controller returned {type(u).__name__}: {u!r}"[:200])


def run_loop(controller, plant, steps: int, control_dt: float | None = None, *, budget_s: float | None = None,
             paced: bool = False, x0=None, task=None, observer=None, reset: bool = True) -> LoopResult:
    """Run ``steps`` control steps of ``controller`` on ``plant`` (see the module docstring).

    control_dt: seconds per control step, an integer multiple of ``plant.dt`` (None: one plant
    step per control step, no deadline). budget_s: the controller's deadline per step (default
    control_dt). x0: initial state (required unless the plant already has one). reset: call the
    controller's ``reset()`` (where it has one) first, so a stateful controller starts a new run.
    """
    steps = as_positive_int(steps, "steps")
    if budget_s is not None and not budget_s > 0:
        raise InvalidArgumentError(f"budget_s must be a positive number of seconds (np.inf: no deadline); got {budget_s!r}")
    plant_dt = getattr(plant, "dt", None)
    if control_dt is None:
        substeps, budget = 1, budget_s
    else:
        control_dt = as_duration(control_dt, "control_dt")
        ratio = control_dt / float(plant_dt or control_dt)
        if not (abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1):
            raise InvalidArgumentError(f"control_dt = {control_dt} must be a positive integer multiple of the "
                                       f"plant step {plant_dt}")
        substeps, budget = int(round(ratio)), (control_dt if budget_s is None else float(budget_s))
    if x0 is not None:
        x = plant.reset(as_vector(x0, "x0", getattr(plant, "nx", np.size(x0))))
    else:
        try:
            x = plant.state()
        except (AttributeError, TypeError):  # a fresh plant has no state yet
            raise InvalidArgumentError("run_loop: pass x0 (the plant has not been reset to a state)") from None
    if reset and callable(getattr(controller, "reset", None)):
        controller.reset()
    measure = (lambda k: task.measure(plant, k)) if task is not None else \
        (lambda k: plant.measure() if hasattr(plant, "measure") else x)
    after_step = getattr(task, "after_step", None)
    xs, us, records, lats, faults, misses, est, task_records = [x], [], [], [], [], 0, [], []
    stopped, reason = False, ""
    next_tick = time.perf_counter()
    u_prev = None
    for k in range(steps):
        t0 = time.perf_counter()
        y = measure(k)
        if observer is not None:
            y = observer.reset(y) if k == 0 else observer.update(y, u_prev)
            est.append(np.asarray(y, float))
        step = controller(y, deadline_s=budget)
        if not isinstance(step, Step):  # a bare function u = f(x): record it as a solver step
            step = Step(step, Source.SOLVER)
        lat = step.latency_s if np.isfinite(step.latency_s) else time.perf_counter() - t0
        u, bad = _as_input(step.u, k)
        if bad is not None:
            faults.append(bad)
            stopped, reason = True, "the controller returned a non-numeric input"
            break
        records.append(step)
        lats.append(lat)
        misses += int(budget is not None and lat > budget)
        us.append(u)
        if not np.all(np.isfinite(u)):
            stopped, reason = True, f"no input at step {k} ({step.status})"
            break
        try:
            for _ in range(substeps):
                x = plant.step(u)
        except PlantError as exc:
            faults.append(Fault(k, "plant", "run stopped", str(exc)))
            stopped, reason = True, "plant error"
            break
        xs.append(x)
        u_prev = u
        if after_step is not None:
            task_records.append(after_step(k, x, step))
        if task is not None and task.done(k, x):
            reason = "task done"
            break
        if paced:
            next_tick += control_dt
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
    faults = [s.fault for s in records if s.fault is not None] + faults
    u_arr = np.array(us).reshape(len(us), -1) if us else np.zeros((0, 0))
    result = LoopResult(np.array(xs), u_arr, records, np.array(lats), misses, faults,
                        stopped, reason, None, np.array(est) if est else None, task_records)
    if task is not None:
        if callable(getattr(task, "outcome", None)):
            result.outcome = task.outcome(result)
        result.success = bool(task.success(result))
    return result


def simulate(controller, plant, x0, T: int, **kwargs) -> LoopResult:
    """The unpaced loop with one plant step per control step and no deadline: ``run_loop``."""
    return run_loop(controller, plant, T, x0=x0, **kwargs)
