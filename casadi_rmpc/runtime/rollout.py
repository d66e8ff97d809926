"""Chapter 3's roll-out ("safe open-loop") policy (3.25).

Solve (3.8) once, at t = 0, with a feasible horizon N̄_0; then apply u*_{t|0}(x_t) for
t <= N̄_0 - 1 and u = K x_t afterwards, never re-solving. The policy (3.3) feeds back the
net-additive uncertainty w̃_t = Δ_A x_t + Δ_B u_t + w_t, which — unlike w alone — is measurable:
w̃_t = x_{t+1} - Ā x_t - B̄ u_t. From x_0 in the N̄_0-step robust controllable set the state
reaches X_N at t = N̄_0 and stays there under K (X_N is RPI (3.5)).
"""

from __future__ import annotations

import numpy as np

from .protocols import Source, Step
from .shrinking import decode_policy

__all__ = ["RolloutController"]


class RolloutController:
    """``solver``: (3.8) for horizon N̄_0 (a Ch. 3 declaration); ``nominal``: (Ā, B̄); ``K``."""

    def __init__(self, solver, nominal, K):
        self.solver = solver
        self.A, self.B = np.asarray(nominal.A), np.asarray(nominal.B)
        self.K = np.atleast_2d(np.asarray(K, float))
        self.reset()

    def reset(self) -> None:
        """Back to t = 0 with no plan."""
        self.t = 0
        self._plan = None
        self._w = []
        self._last = None

    def __call__(self, x, deadline_s: float | None = None) -> Step:
        x = np.asarray(x, float)
        if self._last is not None and self._plan is not None:
            xp, up = self._last
            self._w.append(x - self.A @ xp - self.B @ up)  # w̃ of the last transition
        if self.t == 0:
            sol = self.solver.solve(x)
            if not sol.success:
                self.t += 1
                return Step(sol.u, Source.SOLVER, sol, sol.solve_time_s)
            self._plan = decode_policy(sol, self.solver.declaration, self.B.shape[1], self.A.shape[0])
            step = Step(sol.u, Source.SOLVER, sol, sol.solve_time_s)
        elif self._plan is not None and self.t < len(self._plan[0]):
            v, Ms = self._plan
            u = v[self.t] + sum((Ms[(self.t, j)] @ self._w[j] for j in range(self.t)), np.zeros(v.shape[1]))
            step = Step(u, Source.ROLLOUT)
        else:
            step = Step(self.K @ x, Source.TERMINAL)
        self._last = (x, np.asarray(step.u, float))
        self.t += 1
        return step
