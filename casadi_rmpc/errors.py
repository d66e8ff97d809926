"""One exception hierarchy for casadi_rmpc.

Every class subclasses a built-in so that callers who catch ``ValueError`` or
``RuntimeError`` keep working, while callers who want precision catch ours.
Messages name the offending argument.
"""

__all__ = [
    "RmpcError",
    "DimensionError",
    "NonFiniteError",
    "InvalidArgumentError",
    "EmptySetError",
    "UnboundedSetError",
    "UnstableSystemError",
    "ConvergenceError",
    "InfeasibleError",
    "SolverError",
    "BackendError",
]


class RmpcError(Exception):
    """Base class of every error raised on purpose by casadi_rmpc."""


class DimensionError(RmpcError, ValueError):
    """An array has the wrong shape, e.g. ``B has 3 rows; expected nx = 2``."""


class NonFiniteError(RmpcError, ValueError):
    """An array holds NaN or Inf where finite numbers are required."""


class InvalidArgumentError(RmpcError, ValueError):
    """A value is of the right shape but not admissible (lower > upper, non-PSD weight, ...)."""


class EmptySetError(RmpcError, ValueError):
    """An operation needs a non-empty set and was given an empty one."""


class UnboundedSetError(RmpcError, ValueError):
    """An operation needs a bounded set (a polytope) and was given an unbounded polyhedron."""


class UnstableSystemError(RmpcError, ValueError):
    """An invariant-set request for a closed loop that is not (robustly) stable."""


class ConvergenceError(RmpcError, RuntimeError):
    """An iterative method did not converge and the caller asked for a converged result."""


class InfeasibleError(RmpcError, RuntimeError):
    """An optimization problem has no feasible point where one was required."""


class SolverError(RmpcError, RuntimeError):
    """A numerical solver failed for a reason other than infeasibility."""


class BackendError(RmpcError, RuntimeError):
    """A numerical backend (cdd, qhull) failed to convert a representation."""
