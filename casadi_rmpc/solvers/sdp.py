"""Semidefinite programs (the LMI baselines of Ch. 2-4, Ch. 5's ellipsoids) solved with cvxpy.

Formulations declare a ``cvxpy.Problem`` (with ``cvxpy.Parameter`` for what changes between
solves) and never solve it; ``solve_sdp`` does, with Clarabel by default (SCS if Clarabel is
missing), and reports the shared ``Status``. An answer the solver itself calls inaccurate is
re-solved once with the other solver; if it stays inaccurate it is reported ``inaccurate`` and
callers must not use it as a result (an inaccurate ellipse was seen to poke outside X).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

from .._optional import require
from ..errors import InvalidArgumentError
from .solution import Status

__all__ = ["cvxpy", "default_sdp_solver", "solve_sdp", "SDPResult"]


def cvxpy():
    """The cvxpy module, or MissingDependencyError naming the extra to install."""
    return require("cvxpy", "sdp", "SDP solving")


def default_sdp_solver() -> str:
    """CLARABEL if installed, else SCS."""
    return "CLARABEL" if "CLARABEL" in cvxpy().installed_solvers() else "SCS"


@dataclass(frozen=True)
class SDPResult:
    """Status, the solver that produced the answer, cvxpy's own status, wall time."""

    status: Status
    solver: str
    raw_status: str
    time_s: float

    @property
    def success(self) -> bool:
        return self.status is Status.OPTIMAL


def solve_sdp(problem, solver: str | None = None, retry: bool = True) -> SDPResult:
    """Solve a cvxpy problem; re-solve once with the other solver when the answer is inaccurate
    (``retry=False``: report it inaccurate at once, for callers with a safe fallback of their own)."""
    cp = cvxpy()
    first = solver or default_sdp_solver()
    if not isinstance(first, str) or first.upper() not in cp.installed_solvers():
        raise InvalidArgumentError(f"SDP solver {first!r} is not installed; installed: {sorted(cp.installed_solvers())} "
                                   "(CLARABEL and SCS come with the sdp extra)")
    first = first.upper()
    others = [s for s in ("CLARABEL", "SCS") if s != first and s in cp.installed_solvers()]
    t0 = time.perf_counter()
    raw, used = "solver_error", first
    for name in [first] + others[:1 if retry else 0]:
        used = name
        try:
            with warnings.catch_warnings():  # "Solution may be inaccurate": reported as the status instead
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=name)
            raw = str(problem.status)
        except cp.SolverError:
            raw = "solver_error"
        if raw != "optimal_inaccurate":
            break
    elapsed = time.perf_counter() - t0
    status = {"optimal": Status.OPTIMAL, "optimal_inaccurate": Status.INACCURATE, "infeasible": Status.INFEASIBLE,
              "infeasible_inaccurate": Status.FAILED}.get(raw, Status.FAILED)
    return SDPResult(status, used, raw, elapsed)
