"""Closed-loop simulation of a controller against a plant (no wall-clock pacing)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validate import as_positive_int

__all__ = ["Trajectory", "MPCController", "AdaptiveHorizonController", "simulate"]


class MPCController:
    """Wraps a solver: ``u = solver.solve(x).u``; remembers the last Solution."""

    def __init__(self, solver, **params):
        self.solver = solver
        self.params = params
        self.last = None

    def __call__(self, x) -> tuple[np.ndarray, object]:
        self.last = self.solver.solve(x, **self.params)
        return self.last.u, self.last


class AdaptiveHorizonController:
    """(3.9)-(3.10): solve (3.8) for every N_t and apply the first input of the cheapest feasible.

    ``solvers`` are built once (one per N_t). The returned Solution is the chosen one, with
    ``plan["N_t"]`` set; if none is feasible the last solution (not optimal) is returned.
    """

    def __init__(self, solvers):
        self.solvers = list(solvers)
        self.last_horizon = None

    def solve(self, x):
        """The Solution of the cheapest feasible horizon (3.9), with ``plan["N_t"]``."""
        best, last = None, None
        for Nt, s in enumerate(self.solvers, start=1):
            sol = s.solve(x)
            last = sol
            if sol.success and (best is None or sol.objective < best[1].objective):
                best = (Nt, sol)
        if best is None:
            self.last_horizon = None
            return last
        self.last_horizon = best[0]
        best[1].plan["N_t"] = best[0]
        return best[1]

    def __call__(self, x):
        sol = self.solve(x)
        return sol.u, sol


@dataclass
class Trajectory:
    x: np.ndarray  # (T+1, nx)
    u: np.ndarray  # (T, nu), NaN where the controller failed
    status: list = field(default_factory=list)
    solve_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def feasible_steps(self) -> int:
        return sum(s == "optimal" for s in self.status)

    def violations(self, X, U, tol: float = 1e-9) -> dict:
        """Counts of untightened state and input constraint violations (QUALITY.md F1)."""
        xs = self.x[np.all(np.isfinite(self.x), axis=1)]
        us = self.u[np.all(np.isfinite(self.u), axis=1)]
        return {"state": int(np.sum(~X.contains(xs, tol=tol))) if len(xs) else 0,
                "input": int(np.sum(~U.contains(us, tol=tol))) if len(us) else 0}


def simulate(controller, plant, x0, T: int) -> Trajectory:
    """Run ``T`` steps. The loop stops early (keeping what it has) if the controller returns a
    non-finite input: a robust MPC that reports infeasible from inside its ROA is a failure that
    the caller must see, not paper over."""
    T = as_positive_int(T, "T")
    x = plant.reset(x0)
    xs, us, status, times = [x], [], [], []
    for _ in range(T):
        u, sol = controller(x)
        status.append(getattr(sol, "status", "optimal"))
        times.append(getattr(sol, "solve_time_s", 0.0))
        us.append(np.asarray(u, float))
        if not np.all(np.isfinite(u)):
            break
        x = plant.step(u)
        xs.append(x)
    nu = len(us[0]) if us else 0
    return Trajectory(np.array(xs), np.array(us).reshape(-1, nu), status, np.array(times))
