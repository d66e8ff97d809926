"""A bank of solvers solved as a whole: Chapter 3's horizons N_t = 1..N, Algorithm 1's N_t family.

``SolverBank.solve(x)`` solves every member and returns a ``BankSolution``: the member chosen by
(3.9) (the cheapest optimal one) with every member's Solution kept, so a user can report every
horizon's status without wrapping a list by hand. ``bank[N_t - 1]`` is one member (Algorithm 1's
shrinking horizon (4.8) picks its own).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidArgumentError
from .protocol import make_solver, prepare_fallback
from .solution import Status

__all__ = ["SolverBank", "BankSolution"]


@dataclass(frozen=True, eq=False)
class BankSolution:
    """Every member's Solution and the chosen one (None if none is optimal).

    It reads like the chosen Solution (``u``, ``z``, ``objective``, ``plan``, ``success``...);
    without a choice it reads like the last member's (not optimal, NaN input). ``horizon`` is the
    chosen member's label (N_t for horizon banks); ``solve_time_s`` is the whole bank's time."""

    members: tuple
    choice: int | None
    labels: tuple

    @property
    def chosen(self):
        """The chosen Solution, or the last member's when none is optimal."""
        return self.members[self.choice if self.choice is not None else -1]

    @property
    def horizon(self):
        return None if self.choice is None else self.labels[self.choice]

    @property
    def status(self) -> Status:
        if self.choice is not None:
            return Status.OPTIMAL
        statuses = {m.status for m in self.members}
        return Status.INFEASIBLE if statuses == {Status.INFEASIBLE} else self.chosen.status

    @property
    def success(self) -> bool:
        return self.choice is not None

    @property
    def solve_time_s(self) -> float:
        return float(sum(m.solve_time_s for m in self.members))

    def statuses(self) -> dict:
        """label -> status of every member."""
        return {lab: str(m.status) for lab, m in zip(self.labels, self.members)}

    def __getattr__(self, name):  # u, z, objective, plan, primal_residual, solver, ...
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.chosen, name)


class SolverBank:
    """Solvers built once (one per member); ``labels`` default to 1..n (horizons N_t)."""

    def __init__(self, solvers, labels=None):
        self.solvers = list(solvers)
        if not self.solvers:
            raise InvalidArgumentError("a SolverBank needs at least one solver")
        self.labels = tuple(range(1, len(self.solvers) + 1) if labels is None else labels)
        if len(self.labels) != len(self.solvers):
            raise InvalidArgumentError(f"{len(self.labels)} labels for {len(self.solvers)} solvers")
        self.declaration = self.solvers[-1].declaration

    @classmethod
    def interpreted(cls, declarations, labels=None, **solver_options) -> "SolverBank":
        """One interpreted solver per declaration (``make_solver``: QPSolver or NLPSolver)."""
        return cls([make_solver(d, **solver_options) for d in declarations], labels)

    def prepare_fallback(self) -> None:
        """Build every member's fallback solver now (see ``PackedSolver.prepare_fallback``)."""
        for s in self.solvers:
            prepare_fallback(s)

    def __len__(self) -> int:
        return len(self.solvers)

    def __getitem__(self, i):
        return self.solvers[i]

    def __iter__(self):
        return iter(self.solvers)

    def solve_all(self, x=None, **params) -> tuple:
        """Every member's Solution. Each member receives the parameters it declares (a learned
        quantity may enter only some horizons); a name no member declares raises."""
        if params:
            declared = [set(getattr(getattr(s, "declaration", None), "parameters", params)) for s in self.solvers]
            unknown = set(params) - set().union(*declared)
            if unknown:
                raise InvalidArgumentError(f"unknown parameter(s) {sorted(unknown)} for every member of the bank; "
                                           f"valid: {sorted(set().union(*declared))}")
            return tuple(s.solve(x, **{k: v for k, v in params.items() if k in names})
                         for s, names in zip(self.solvers, declared))
        return tuple(s.solve(x) for s in self.solvers)

    def solve(self, x=None, **params) -> BankSolution:
        """(3.9): every member solved, the cheapest optimal one chosen."""
        members = self.solve_all(x, **params)
        best = None
        for i, sol in enumerate(members):
            if sol.success and (best is None or sol.objective < members[best].objective):
                best = i
        return BankSolution(members, best, self.labels)

    def feasible(self, x=None, **params) -> np.ndarray:
        """Which members are optimal at ``x`` (for ROA grids: the union over members)."""
        return np.array([s.success for s in self.solve_all(x, **params)])
