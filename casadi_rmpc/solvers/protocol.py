"""What every solver offers the layers above it, and the one place an optional part is probed.

A solver is anything with ``declaration`` and ``solve(x, **params) -> Solution``: the interpreted
``QPSolver`` and ``NLPSolver``, the compiled backends of ``codegen``, a ``SolverBank``, an
``RTISolver``, a user's own. Some keep a second solver for a failed solve (``QPSolver``'s HiGHS
re-solve) and build it on ``prepare_fallback()``; the runtime calls ``prepare_fallback(solver)``
when a controller is made, so that nothing is built inside a control step.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from .solution import Solution

__all__ = ["Solver", "make_solver", "prepare_fallback"]


@runtime_checkable
class Solver(Protocol):
    """``solve(x, **params)`` for the measured state ``x`` and the declaration's other parameters."""

    declaration: object

    def solve(self, x, **params) -> Solution:
        """One solve; its ``Solution`` says by its status whether ``u`` may be applied."""
        ...


def prepare_fallback(solver) -> None:
    """Build ``solver``'s fallback now if it has one (a no-op for solvers without)."""
    prepare = getattr(solver, "prepare_fallback", None)
    if callable(prepare):
        prepare()


def make_solver(declaration, plugin: str | None = None, **options):
    """The interpreted solver for a declaration's kind: ``QPSolver`` for LP/QP, ``NLPSolver`` for NLP."""
    from ..formulations.declaration import ProblemKind
    from .nlp import DEFAULT_NLP_PLUGIN, NLPSolver
    from .qp import QPSolver

    if getattr(declaration, "kind", None) is ProblemKind.NLP:
        return NLPSolver(declaration, plugin or DEFAULT_NLP_PLUGIN, **options)
    return QPSolver(declaration, plugin or "auto", **options)
