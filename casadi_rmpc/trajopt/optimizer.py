"""Solving a transcribed OCP: built once, re-solved for new initial states or targets, warm-started.

``TrajectoryOptimizer(ocp, transcription)`` declares the NLP once (``transcribe``) and builds one
``NLPSolver`` (IPOPT by default, exact Hessian, the graph expanded to SX). ``solve(x_init, ...)``
returns a ``Trajectory``: states, inputs, extra variables, the Solution (status, iterations, time)
and, on request, time-varying LQR gains along it. The next solve starts from the previous optimal
primal-dual solution unless a guess is given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_vector
from ..solvers.nlp import NLPSolver
from .lqr import tvlqr
from .ocp import OCP
from .transcription import transcribe

__all__ = ["Trajectory", "TrajectoryOptimizer"]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """x (N+1, nx), u (N, nu), the extra variables, the Solution, and the OCP's time step."""

    x: np.ndarray
    u: np.ndarray
    extras: dict
    solution: object
    dt: float

    @property
    def success(self) -> bool:
        """The NLP's Solution is optimal (a trajectory that is not is never marked solved)."""
        return self.solution.success

    @property
    def t(self) -> np.ndarray:
        """Times of the states."""
        return np.arange(len(self.x)) * self.dt


class TrajectoryOptimizer:
    """One NLP for an OCP; ``solve`` many times (see the module docstring)."""

    def __init__(self, ocp: OCP, transcription=None, *, plugin: str = "ipopt", options: dict | None = None,
                 warm_start: bool = True):
        self.ocp = ocp
        self.layout = transcribe(ocp, transcription)
        self.declaration = self.layout.declaration
        self.solver = NLPSolver(self.declaration, plugin, options=options, warm_start=warm_start)

    def solve(self, x_init, *, guess: Trajectory | None = None, xs=None, us=None, extras=None,
              **params) -> Trajectory:
        """Solve from ``x_init`` with the OCP's named parameters; the initial guess is ``guess``
        (a Trajectory) or ``xs``/``us``/``extras``, else the previous optimal solution."""
        x_init = as_vector(x_init, "x_init", self.ocp.system.nx)
        if guess is not None:
            xs, us, extras = guess.x, guess.u, guess.extras
        kwargs = {}
        if xs is not None or us is not None or extras:
            kwargs["z_init"] = self.layout.pack_guess(xs, us, extras)
        sol = self.solver.solve(x_init=x_init, **params, **kwargs)
        p = self.declaration.pack(x_init=x_init, **params) if self.layout.states_need_parameters else None
        X, U, E = self.layout.unpack(sol.z, p)
        return Trajectory(X, U, E, sol, self.ocp.dt)

    def tvlqr_gains(self, traj: Trajectory, Q, R, QN=None, method: str = "rk4") -> list[np.ndarray]:
        """Time-varying LQR gains along ``traj`` (the model linearized with ``method``)."""
        lins = self.ocp.system.linearize_along(traj.x[:-1], traj.u, dt=self.ocp.dt, method=method)
        return tvlqr(lins, Q, R, QN)
