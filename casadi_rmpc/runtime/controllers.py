"""The MPC controller of the loop and its injectable fallback policies.

``MPCController(solver, fallback=...)`` wraps anything with ``solve(x, **params)`` returning a
Solution (an interpreted or compiled solver, a ``SolverBank``). On an infeasible or failed solve,
an exception in the solver, a NaN measurement or a deadline overrun it applies its fallback
policy and logs a Fault; the next step solves normally again. Without a
fallback, a failed solve yields a NaN input (the loop stops and the failure is visible), which is
what the reproductions use: a robust MPC that fails inside its ROA must not be papered over.

``PlanController`` follows a planned trajectory (open loop, or with feedback gains along it).

``ShiftedPlanFallback(K, U, shift)`` is the linear-systems fallback:

1. the time-shifted previous plan, where the declaration has one: for tube formulations
   u = K x + v_{k|t-k} (the shrinking-tube candidate of the shifting argument), for disturbance
   feedback the nominal v_{k|t-k};
2. otherwise, or once the previous plan is used up, u = K x clipped to the box hull of U.

A nonlinear robot injects its own policy (anything with ``observe`` and ``__call__``).
"""

from __future__ import annotations

import time

import numpy as np

from .._validate import as_matrix
from ..errors import DimensionError, InvalidArgumentError
from ..sets import as_polytope
from ..solvers.protocol import prepare_fallback
from .protocols import Fault, Source, Step

__all__ = ["MPCController", "ShiftedPlanFallback", "PlanController"]


class ShiftedPlanFallback:
    """Fallback for linear MPC: the shifted previous plan, else u = K x clipped to U's box."""

    def __init__(self, K, U, shift: str | None = None):
        """shift: "tube" (u = Kx + v_k), "open_loop" (u = v_k) or None (no plan shifting)."""
        if shift not in (None, "tube", "open_loop"):
            raise InvalidArgumentError(f"shift {shift!r} unknown; valid: None, 'tube', 'open_loop'")
        U = as_polytope(U, "U")
        self.K = as_matrix(K, "K", rows=U.dim)
        self.u_lo, self.u_hi = U.bounds()
        self.shift = shift
        self._plan = None  # (v sequence, step it was computed at)

    def reset(self) -> None:
        """Forget the stored plan."""
        self._plan = None

    def observe(self, solution, step: int) -> None:
        """Remember the nominal input sequence ``v`` of an optimal solution."""
        v = solution.plan.get("v") if self.shift is not None else None
        if v is not None:
            self._plan = (np.asarray(v).reshape(-1, len(solution.u)), step)

    def __call__(self, x, step: int) -> tuple[np.ndarray, str]:
        x = np.asarray(x, float)
        if x.shape != (self.K.shape[1],):
            raise InvalidArgumentError(f"fallback: x has shape {x.shape}; expected ({self.K.shape[1]},)")
        if self._plan is not None:
            v, t0 = self._plan
            k = step - t0
            if 0 <= k < len(v):
                u = self.K @ x + v[k] if self.shift == "tube" else v[k]
                return np.clip(np.atleast_1d(u), self.u_lo, self.u_hi), f"shifted plan (k = {k})"
        return np.clip(self.K @ x, self.u_lo, self.u_hi), "u = Kx clipped to U"


def _why(sol) -> str:
    """A failed solve's reason for its Fault: the solver's own status and the residual."""
    where = f"{sol.solver}: " if getattr(sol, "solver", "") else ""
    resid = sol.primal_residual
    tail = f"; primal residual {resid:.2g}" if np.isfinite(resid) and resid > 0 else ""
    return f"{where}{sol.solver_status or 'no status'}{tail}"


class MPCController:
    """``solver`` + optional ``fallback`` policy; ``__call__(x, deadline_s=None) -> Step``.

    ``params`` are passed to every solve (e.g. learned offsets); ``set_params`` replaces them
    (a learning update is a parameter update, never a new solver). ``faults`` lists every fault
    so far; ``step`` counts calls (the time index a fallback's shifted plan refers to)."""

    def __init__(self, solver, fallback=None, **params):
        if not callable(getattr(solver, "solve", None)):
            raise InvalidArgumentError(f"solver must have a solve(x) method; got {type(solver).__name__}")
        self.solver = solver
        # a solver's own fallback (HiGHS re-solve) is built now, never inside a control step
        prepare_fallback(solver)
        self.fallback = fallback
        self.params = params
        self.faults: list[Fault] = []
        self.step = 0
        self.last = None
        self._last_x = None

    def set_params(self, **params) -> None:
        """Replace the parameters passed to every solve."""
        self.params = params

    def reset(self) -> None:
        """Forget the step count, the last measurement, the faults and the fallback's plan (a new run)."""
        self.faults, self.step, self.last, self._last_x = [], 0, None, None
        if callable(getattr(self.fallback, "reset", None)):
            self.fallback.reset()

    def __call__(self, x, deadline_s: float | None = None) -> Step:
        if deadline_s is not None and not deadline_s > 0:
            raise InvalidArgumentError(f"deadline_s must be a positive number of seconds or None; got {deadline_s!r}")
        x = np.asarray(x, float)
        d = getattr(self.solver, "declaration", None)
        if d is not None and getattr(d, "mpc", None) is not None and x.shape != (d.nx,):
            raise DimensionError(f"x has shape {x.shape}; the controller's declaration expects nx = {d.nx}")
        k = self.step
        self.step += 1
        if not np.all(np.isfinite(x)):
            if self.fallback is None:
                return Step(np.full(self._nu(), np.nan), Source.SOLVER,
                            fault=self._log(k, "nan_measurement", "none (no fallback)"))
            x_used = self._last_x if self._last_x is not None else np.zeros_like(x)
            u, action = self.fallback(x_used, k)
            return Step(u, Source.FALLBACK, fault=self._log(k, "nan_measurement", action))
        self._last_x = x
        t0 = time.perf_counter()
        try:
            sol = self.solver.solve(x, **self.params)
        except Exception as exc:  # noqa: BLE001 - every solver error becomes a logged fault
            sol, err = None, f"{type(exc).__name__}: {exc}"
            if self.fallback is None:
                raise
        else:
            err = ""
        latency = time.perf_counter() - t0
        self.last = sol
        horizon = getattr(sol, "horizon", None)
        if sol is not None and sol.success and (deadline_s is None or latency <= deadline_s):
            if self.fallback is not None:
                self.fallback.observe(sol, k)
            return Step(sol.u, Source.SOLVER, sol, latency, horizon=horizon)
        kind = "exception" if sol is None else "deadline" if sol.success else str(sol.status)
        detail = err or (f"{latency * 1e6:.0f} us" if kind == "deadline" else _why(sol))
        if self.fallback is None:  # deadline without fallback: apply the (late) answer, logged
            u = sol.u
            return Step(u, Source.SOLVER, sol, latency, self._log(k, kind, "none (no fallback)", detail), horizon)
        u, action = self.fallback(x, k)
        return Step(u, Source.FALLBACK, sol, latency, self._log(k, kind, action, detail), horizon)

    def _nu(self) -> int:
        d = getattr(self.solver, "declaration", None)
        return d.nu if d is not None and d.mpc is not None else 1

    def _log(self, step, kind, action, detail="") -> Fault:
        fault = Fault(step, kind, action, detail)
        self.faults.append(fault)
        return fault


class PlanController:
    """Follows a planned trajectory: u_k = u*_k, or u*_k + K_k (x_k - x*_k) with feedback gains
    (e.g. time-varying LQR along the plan), clipped to ``u_bounds``. The plan's step k is the
    controller's k-th call since ``reset()``; after the plan it holds the last input."""

    def __init__(self, u_plan, x_plan=None, gains=None, u_bounds=None):
        self.u_plan = np.atleast_2d(np.asarray(u_plan, float))
        if gains is not None and (x_plan is None or len(gains) != len(self.u_plan)):
            raise InvalidArgumentError("gains need the planned states and one gain per planned input")
        self.x_plan = None if x_plan is None else np.atleast_2d(np.asarray(x_plan, float))
        self.gains = gains
        self.u_bounds = u_bounds
        self.k = 0

    def reset(self) -> None:
        """Back to the plan's first step."""
        self.k = 0

    def __call__(self, x, deadline_s: float | None = None) -> Step:
        k = min(self.k, len(self.u_plan) - 1)
        u = self.u_plan[k].copy()
        if self.gains is not None:
            u = u + self.gains[k] @ (np.asarray(x, float) - self.x_plan[k])
        if self.u_bounds is not None:
            u = np.clip(u, self.u_bounds[0], self.u_bounds[1])
        self.k += 1
        return Step(u, Source.ROLLOUT, horizon=k)
