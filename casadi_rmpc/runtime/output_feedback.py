"""The shrinking-horizon output-feedback tube controller of §9.3.2: (9.12) solved at t = 0..T-1
with the remaining horizon T - t, input (9.13).

The controller receives the observer's estimate ê_t (the loop's Observer, the ``prediction``
form of ``LuenbergerObserver``) and passes the remaining horizon and the learned sets to the
solver as parameters (``formulations.output_feedback``): one solver for the whole task.

An infeasible (9.12) is a Trial Failure's (P1)/(P2) of §9.3.3 and a logged Fault. The input is
then the fallback the shifting argument offers: the latest feasible plan's step,
ū_s + K(ê_t - ē_s) with s = t - t_f (what (9.12) would accept if V̂(n) ⊇ V), clipped to U's box;
without any plan (infeasible at t = 0) u = K ê_t clipped to U's box.
"""

from __future__ import annotations

import time

import numpy as np

from .._validate import as_vector
from ..formulations.output_feedback import stage_offsets
from ..sets import as_polytope
from ..solvers.protocol import prepare_fallback
from .protocols import Fault, Source, Step

__all__ = ["OutputFeedbackTubeController"]


class OutputFeedbackTubeController:
    """(9.12)/(9.13) over a task of T steps; ``solver`` solves ``output_feedback_tube_mpc``.

    ``sets`` (an ``OutputFeedbackTubeSets``) gives the parameters of V̂(n); ``set_sets`` swaps them
    (a new n is a parameter update). ``log`` records per step: t, remaining horizon, status,
    whether the fallback was used. ``reset()`` starts a new task at t = 0.

    ``solver``: any solver here with ``declaration`` and ``solve_packed`` (interpreted, compiled,
    ``RecordingSolver``). The parameter vector of every remaining horizon is packed once per
    V̂(n); a step writes only ê_t into a copy of it."""

    def __init__(self, solver, sets, *, T: int, K, U):
        self.solver, self.T = solver, int(T)
        d = solver.declaration
        self._x, self._nx = d.state_slice, d.nx
        self.K = np.asarray(K, float)
        self.u_lo, self.u_hi = as_polytope(U, "U").bounds()
        prepare_fallback(solver)
        self.set_sets(sets)
        self.reset()

    def set_sets(self, sets) -> None:
        """Use the sets of a new V̂(n) (Ē, Ū and R^con offsets on the declared normals)."""
        self.sets = sets
        if not sets.feasible:
            self._packed = {}
            return
        fixed = {"input_offsets": sets.U_bar.b, "tube_offsets": sets.R_con.b}
        self._packed = self._pack({r: dict(fixed, stage_offsets=stage_offsets(sets, self.T, r))
                                   for r in range(1, self.T + 1)})

    def _pack(self, params: dict) -> dict:
        """Per remaining horizon, the packed parameter vector of those named parameters."""
        d = self.solver.declaration
        return {r: d.pack(None, **kw) for r, kw in params.items()}

    def _estimate(self, e_hat) -> np.ndarray:
        """ê_t as a finite vector of the state's size (the standard typed error otherwise)."""
        e_hat = np.asarray(e_hat, float)
        if e_hat.shape != (self._nx,) or not np.isfinite(e_hat).all():
            e_hat = as_vector(e_hat, "ê_t", self._nx)
        return e_hat

    def reset(self) -> None:
        """Back to t = 0, no plan, an empty log."""
        self.t, self._plan, self.log, self.faults = 0, None, [], []

    def __call__(self, e_hat, deadline_s: float | None = None) -> Step:
        e_hat = self._estimate(e_hat)
        t, remaining = self.t, max(self.T - self.t, 1)
        self.t += 1
        if not self.sets.feasible:  # (P2): Ē(n) or Ū(n) empty, (9.12) has no solution at all
            u, action = self._fallback(e_hat, t)
            fault = Fault(t, "empty_sets", action, "Ē(n) or Ū(n) is empty")
            self.faults.append(fault)
            self.log.append({"t": t, "remaining": remaining, "status": "empty_sets", "fallback": True})
            return Step(u, Source.FALLBACK, None, 0.0, fault, remaining)
        t0 = time.perf_counter()
        p = self._packed[remaining].copy()
        p[self._x] = e_hat
        sol = self.solver.solve_packed(p)
        return self._outcome(t, remaining, e_hat, sol, time.perf_counter() - t0)

    def _outcome(self, t, remaining, e_hat, sol, latency) -> Step:
        """The step for solution ``sol`` at time t: its input and plan, or the fallback and a fault."""
        if sol.success:
            nu = len(sol.u)
            self._plan = (t, np.asarray(sol.plan["ubar"]).reshape(-1, nu), np.asarray(sol.plan["ebar"]).reshape(-1, len(e_hat)))
            self.log.append({"t": t, "remaining": remaining, "status": "optimal", "fallback": False})
            return Step(sol.u, Source.SOLVER, sol, latency, horizon=remaining)
        u, action = self._fallback(e_hat, t)
        fault = Fault(t, str(sol.status), action)
        self.faults.append(fault)
        self.log.append({"t": t, "remaining": remaining, "status": str(sol.status), "fallback": True})
        return Step(u, Source.FALLBACK, sol, latency, fault, remaining)

    def _fallback(self, e_hat, t):
        if self._plan is not None:
            t_f, ubar, ebar = self._plan
            s = t - t_f
            if s < len(ubar):
                u = ubar[s] + self.K @ (e_hat - ebar[s])
                return np.clip(u, self.u_lo, self.u_hi), f"latest feasible plan (t_f = {t_f}, step {s})"
        return np.clip(self.K @ e_hat, self.u_lo, self.u_hi), "u = K ê clipped to U"
