"""Algorithm 1's closed loop: shrinking horizon (4.8) with the safe backup policy (4.15)/(4.17).

At step t the horizon is N_t = N - t (t <= N - 2), else 1, and problem (4.14) is solved with the
N_t solver. If it is infeasible, the policy of the latest feasible step t_f is applied,
time-shifted: u_{t|t_f}(x_t) = ū_{t-t_f} + Σ_{j<t-t_f} M_{t-t_f, j} ŵ_j.

The disturbance-feedback policy needs the disturbances w_j, which cannot be measured when (A, B)
are uncertain (the text points to [55, §5]). We realize it in state-feedback form from the
measured transitions: for each transition (x_j, u_j, x_{j+1}) since t_f, a small LP finds some
(Δ_A, Δ_B, w) ∈ P_A × P_B × W consistent with it (one exists: the true one). The trajectory is
then exactly the one the plan predicted for that uncertainty sequence, so it satisfies the
constraints whenever the plan is robust to vertex switching (``uncertainty="time_varying"``
bounds); with the text's time-invariant bounds the consistent Δ may vary between steps and the
guarantee of Theorem 4.1 is no longer formal. An inconsistent transition (the plant left the
model) is reported through ``model_mismatch`` (the LP minimizes the residual instead).
"""

from __future__ import annotations

import numpy as np

from ..formulations.optimized_tightening import horizon_4_8
from ..learning import consistent_disturbance
from .protocols import Source, Step

__all__ = ["ShrinkingHorizonController", "decode_policy"]


def decode_policy(sol, declaration, nu: int, nx: int):
    """(ū_0..ū_{N-1}, {(k, j): M_kj}) of a disturbance-feedback Solution (outputs "v", "M")."""
    v = np.asarray(sol.plan["v"]).reshape(-1, nu)
    Mvec = np.asarray(sol.plan.get("M", np.zeros(0)))
    blocks = declaration.mpc.policy_blocks
    Ms = {kj: Mvec[i * nu * nx:(i + 1) * nu * nx].reshape((nu, nx), order="F") for i, kj in enumerate(blocks)}
    return v, Ms


class ShrinkingHorizonController:
    """Algorithm 1: ``solvers[N_t - 1]`` solves (4.14) for horizon N_t (built once, outside).

    State, and how it evolves: ``t`` (the time index, +1 per call), the plan of the latest
    feasible step t_f (its ū and M_kj), and the transitions measured since t_f (for the backup's
    disturbance reconstruction). A call at time t uses horizon (4.8) N_t; a feasible solve replaces
    the plan and clears the transitions; an infeasible one applies the backup (4.15) of the stored
    plan. ``run_loop`` calls ``reset()`` at the start of every run. ``first_step(x)`` evaluates the
    t = 0 step at a state without touching this state (e.g. over a grid of initial states).
    ``log`` records, per step, N_t, the status and whether the backup was used.
    """

    def __init__(self, solvers, system, W, N: int | None = None, mismatch_tol: float = 1e-7,
                 reconstruction=None):
        self.solvers = list(solvers)
        self.N = len(self.solvers) if N is None else int(N)
        self.system, self.W = system, W
        self.mismatch_tol = mismatch_tol
        #: None: the LP of ``learning.consistent_disturbance`` (some consistent w, the LP solver's
        #: vertex); a solver of ``formulations.disturbance_reconstruction``: its unique least-norm w
        #: (what an exported controller computes on the target)
        self.reconstruction = reconstruction
        self.reset()

    def reset(self) -> None:
        """Back to t = 0 with no plan, no history and an empty log."""
        self.t = 0
        self._plan = None  # (t_f, ū (N_t x nu), {(k, j): M_kj}, N_t)
        self._history = []  # transitions since t_f: (x, u)
        self._w_hat = []
        self.log = []
        self.model_mismatch = 0

    def horizon(self, t: int) -> int:
        """(4.8)."""
        return horizon_4_8(t, self.N)

    def first_step(self, x) -> Step:
        """The t = 0 step at ``x`` (horizon N), without changing the controller's state."""
        sol = self.solvers[self.horizon(0) - 1].solve(np.asarray(x, float))
        return Step(sol.u, Source.SOLVER, sol, sol.solve_time_s, horizon=self.horizon(0))

    def __call__(self, x, deadline_s: float | None = None) -> Step:
        x = np.asarray(x, float)
        if self._history and len(self._history[-1]) == 2:  # close the previous transition
            xp, up = self._history[-1]
            self._history[-1] = (xp, up, x)
        Nt = self.horizon(self.t)
        sol = self.solvers[Nt - 1].solve(x)
        source = Source.SOLVER
        if sol.success:
            self._store_plan(sol, Nt)
            u = sol.u
        else:
            backup = self._backup(x)
            if backup is not None:
                u, source = backup, Source.BACKUP
            else:
                u = sol.u  # NaN: no certificate left (outside the guarantees of Theorem 4.1)
        self._history.append((x, np.asarray(u, float)))
        step = Step(u, source, sol, sol.solve_time_s, horizon=Nt)
        self.log.append({"t": self.t, "N_t": Nt, "status": step.status, "backup": source is Source.BACKUP})
        self.t += 1
        return step

    def _store_plan(self, sol, Nt) -> None:
        d = self.solvers[Nt - 1].declaration
        v, Ms = decode_policy(sol, d, d.nu, d.nx)
        self._plan = (self.t, v, Ms, Nt)
        self._history, self._w_hat = [], []

    def _backup(self, x):
        """u_{t|t_f}(x_t) of (4.15), or None if no stored plan covers step t."""
        if self._plan is None:
            return None
        t_f, v, Ms, Nt = self._plan
        s = self.t - t_f
        if s >= Nt:
            return None
        while len(self._w_hat) < s:  # reconstruct the disturbances of the transitions since t_f
            xj, uj, xn = self._history[len(self._w_hat)]
            w, resid = self._reconstruct(xj, uj, xn)
            self.model_mismatch += int(resid > self.mismatch_tol)
            self._w_hat.append(w)
        u = v[s].copy()
        for j in range(s):
            u += Ms[(s, j)] @ self._w_hat[j]
        return u

    def _reconstruct(self, x, u, x_next):
        if self.reconstruction is None:
            return consistent_disturbance(self.system, self.W, x, u, x_next)
        sol = self.reconstruction.solve(None, x_prev=x, u_prev=u, x_next=x_next)
        if not sol.success:
            return np.zeros(len(x)), float("inf")
        return np.asarray(sol.plan["w"], float), float(np.abs(sol.plan["slack"]).sum())
