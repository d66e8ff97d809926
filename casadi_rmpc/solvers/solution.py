"""The result of one solve, shared by every solver (interpreted, compiled, LP, QP, NLP).

A ``Solution`` is immutable: status, primal and dual values, the residuals recomputed from the
declaration, timing and iteration count are fixed when the solver returns it. Steps that a
closed loop decides by a policy other than the solver (a backup, a roll-out, a terminal
controller) are not Solutions: the runtime records them as ``casadi_rmpc.runtime.Step`` with their
own source.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from functools import cached_property
from types import MappingProxyType

import numpy as np

__all__ = ["Status", "Solution"]


class Status(str, Enum):
    """Outcome of a solve. ``str`` valued, so ``sol.status == "optimal"`` keeps working.

    * ``optimal``: the solver reports success *and* the primal residual recomputed from the
      declaration is within tolerance;
    * ``inaccurate``: the solver reports success but the residual check fails;
    * ``infeasible``: the solver (or the phase-1 problem of a compiled QP) certifies that no
      feasible point exists; for NLPs this is IPOPT's local infeasibility (restoration converged
      to a point of minimal violation), not a global certificate;
    * ``failed``: anything else (iteration limit, numerical failure, an uncertified exit).
    """

    OPTIMAL = "optimal"
    INACCURATE = "inaccurate"
    INFEASIBLE = "infeasible"
    FAILED = "failed"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, eq=False)
class Solution:
    """One solve. ``u`` is the applied input (NaN unless ``status`` is optimal); ``z``, ``lam_g``
    and ``lam_z`` are the primal and dual values the solver returned; ``primal_residual`` is the
    largest violation of lbz <= z <= ubz and lbg <= g(z; p) <= ubg with g evaluated from the
    declaration; ``dual_residual`` is the stationarity residual ``max |∇f + J_g' λ_g + λ_z|`` where the
    solver computes it (NaN otherwise). ``plan`` maps every named output of the declaration to its
    value (evaluated on first access, read-only)."""

    status: Status
    u: np.ndarray
    z: np.ndarray
    objective: float
    primal_residual: float
    solve_time_s: float
    solver_status: str
    solver: str = ""
    lam_g: np.ndarray | None = None
    lam_z: np.ndarray | None = None
    iterations: int = -1
    dual_residual: float = float("nan")
    plan_fn: object = field(default=None, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "status", Status(self.status))

    @classmethod
    def _of(cls, status: Status, u, z, objective, primal_residual, solve_time_s, solver_status, solver, iterations,
            lam_g=None, lam_z=None, dual_residual=float("nan"), plan_fn=None) -> "Solution":
        """A Solution with its fields stored at once (a solver's hot path: a frozen dataclass's
        ``__init__`` assigns each field through ``object.__setattr__``, a fifth of a compiled
        solve's Python time). ``status`` must already be a ``Status``."""
        sol = object.__new__(cls)
        d = sol.__dict__
        d["status"], d["u"], d["z"], d["objective"], d["primal_residual"] = status, u, z, objective, primal_residual
        d["solve_time_s"], d["solver_status"], d["solver"], d["iterations"] = solve_time_s, solver_status, solver, iterations
        d["lam_g"], d["lam_z"], d["dual_residual"], d["plan_fn"] = lam_g, lam_z, dual_residual, plan_fn
        return sol

    @cached_property
    def plan(self):
        """Every named output of the declaration at this solution (read-only mapping)."""
        return MappingProxyType(self.plan_fn() if self.plan_fn is not None else {})

    @property
    def success(self) -> bool:
        """Status optimal (the solver's success confirmed by the residual check)."""
        return self.status is Status.OPTIMAL

    def is_optimal(self, eps: float | None = None) -> bool:
        """Status optimal and, if ``eps`` is given, primal (and, where computed, dual) residuals
        at most ``eps``."""
        if self.status is not Status.OPTIMAL:
            return False
        if eps is None:
            return True
        dual_ok = not np.isfinite(self.dual_residual) or self.dual_residual <= eps
        return self.primal_residual <= eps and dual_ok
