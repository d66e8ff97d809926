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

import contextlib
import gc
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
    #: the slowest step and what it was spent on (see ``run_loop``'s ``collector``)
    worst_step: dict = field(default_factory=dict)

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
             paced: bool = False, x0=None, task=None, observer=None, reset: bool = True,
             collector: str = "pause") -> LoopResult:
    """Run ``steps`` control steps of ``controller`` on ``plant`` (see the module docstring).

    control_dt: seconds per control step, an integer multiple of ``plant.dt`` (None: one plant
    step per control step, no deadline). budget_s: the controller's deadline per step (default
    control_dt). x0: initial state (required unless the plant already has one). reset: call the
    controller's ``reset()`` (where it has one) first, so a stateful controller starts a new run.

    collector: Python's cyclic garbage collector during the loop. ``"pause"`` (default): the
    objects alive at the start are frozen out of its reach and automatic collections are off
    while the loop runs; the youngest generation is collected in a paced loop's idle time before
    each tick (every 1000 steps between two steps of an unpaced one), so no collection lands inside
    a step; the collector is as before once the loop returns. ``"on"``:
    left as it is. ``LoopResult.worst_step`` names the slowest step and splits it into the
    measurement (and observer), the controller and the plant, with the collector's time inside it
    and the thread's CPU time (well below the wall time: the thread was descheduled, the OS's stall).
    """
    if collector not in COLLECTOR_MODES:
        raise InvalidArgumentError(f"collector {collector!r} unknown; valid: {COLLECTOR_MODES}")
    with _collector(collector) as clock:
        return _run_loop(controller, plant, steps, control_dt, budget_s, paced, x0, task, observer, reset,
                         collector, clock)


COLLECTOR_MODES = ("pause", "on")
#: a paced loop collects the young generation before a tick when at least this much idle time is left
IDLE_COLLECT_S = 0.002
#: an unpaced loop (no idle time) collects the young generation between steps this often
UNPACED_COLLECT_EVERY = 1000


class _GCClock:
    """Seconds the collector ran, accumulated from ``gc.callbacks``."""

    def __init__(self):
        self.total, self._start = 0.0, None

    def __call__(self, phase, info):
        if phase == "start":
            self._start = time.perf_counter()
        elif self._start is not None:
            self.total += time.perf_counter() - self._start
            self._start = None


@contextlib.contextmanager
def _collector(mode: str):
    clock = _GCClock()
    was_enabled = gc.isenabled()
    if mode == "pause":  # freezing moves the live objects aside (no collection): cheap at every run
        gc.freeze()
        gc.disable()
    gc.callbacks.append(clock)
    try:
        yield clock
    finally:
        gc.callbacks.remove(clock)
        if mode == "pause":
            gc.unfreeze()
            if was_enabled:
                gc.enable()


def _run_loop(controller, plant, steps, control_dt, budget_s, paced, x0, task, observer, reset, collector, clock):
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
    worst = {"step_s": -1.0}
    for k in range(steps):
        t0, cpu0 = time.perf_counter(), time.thread_time()
        gc0 = clock.total
        y = measure(k)
        if observer is not None:
            y = observer.reset(y) if k == 0 else observer.update(y, u_prev)
            est.append(np.asarray(y, float))
        t1 = time.perf_counter()
        step = controller(y, deadline_s=budget)
        t2 = time.perf_counter()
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
        t3 = time.perf_counter()
        if t3 - t0 > worst["step_s"]:  # cpu_s well below step_s: the thread was not running (the OS)
            worst = {"step_s": t3 - t0, "at": k, "measure_s": t1 - t0, "controller_s": t2 - t1, "plant_s": t3 - t2,
                     "collector_s": clock.total - gc0, "cpu_s": time.thread_time() - cpu0}
        xs.append(x)
        u_prev = u
        if after_step is not None:
            task_records.append(after_step(k, x, step))
        if task is not None and task.done(k, x):
            reason = "task done"
            break
        if collector == "pause" and not paced and k % UNPACED_COLLECT_EVERY == UNPACED_COLLECT_EVERY - 1:
            gc.collect(0)  # between two steps, outside their timing: a long unpaced run's young garbage
        if paced:
            next_tick += control_dt
            if collector == "pause" and next_tick - time.perf_counter() > IDLE_COLLECT_S:
                gc.collect(0)  # the young generation, in the idle time before the next tick
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
    faults = [s.fault for s in records if s.fault is not None] + faults
    u_arr = np.array(us).reshape(len(us), -1) if us else np.zeros((0, 0))
    worst.update(collector_total_s=clock.total, collector=collector)
    result = LoopResult(np.array(xs), u_arr, records, np.array(lats), misses, faults,
                        stopped, reason, None, np.array(est) if est else None, task_records, worst_step=worst)
    if task is not None:
        if callable(getattr(task, "outcome", None)):
            result.outcome = task.outcome(result)
        result.success = bool(task.success(result))
    return result


def simulate(controller, plant, x0, T: int, **kwargs) -> LoopResult:
    """The unpaced loop with one plant step per control step and no deadline: ``run_loop``."""
    return run_loop(controller, plant, T, x0=x0, **kwargs)
