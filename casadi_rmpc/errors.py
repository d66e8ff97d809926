"""One exception hierarchy for casadi_rmpc.

Every class subclasses a built-in so that callers who catch ``ValueError`` or
``RuntimeError`` keep working, while callers who want precision catch ours.
Messages name the offending argument. Bad arguments are ``ValueError`` subclasses; failures of a
computation on admissible arguments (a solver, a backend, an artifact on disk, a plant) are
``RuntimeError`` subclasses. The package raises no built-in exception type directly
(``tests/test_structure.py`` checks it).
"""

__all__ = [
    "RmpcError",
    "DimensionError",
    "NonFiniteError",
    "InvalidArgumentError",
    "EmptySetError",
    "UnboundedSetError",
    "UnstableSystemError",
    "NotAQPError",
    "UnknownScenarioError",
    "UnverifiedSetError",
    "SolverError",
    "NoEllipsoidError",
    "BackendError",
    "CodegenUnsupportedError",
    "ArtifactMismatchError",
    "MissingDependencyError",
    "PlantError",
    "RunFolderError",
    "InconsistentDataError",
    "ScenarioFailedError",
    "ComputationTooLargeError",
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


class NotAQPError(RmpcError, ValueError):
    """A declaration of kind "qp" or "lp" whose cost or constraints are not of that class (or
    whose data is not affine in the parameters, where a backend needs that)."""


class UnknownScenarioError(RmpcError, KeyError):
    """A scenario id that is not in the registry."""

    def __str__(self) -> str:  # KeyError would print the message in quotes
        return str(self.args[0]) if self.args else ""


class UnverifiedSetError(RmpcError, RuntimeError):
    """A set that a formulation needs verified (e.g. a terminal set's invariance) failed its check."""


class SolverError(RmpcError, RuntimeError):
    """A numerical solver could not be built or failed for a reason other than infeasibility."""


class NoEllipsoidError(SolverError):
    """The SDP of an ellipsoidal set (an LMI baseline) has no certified solution."""


class BackendError(RmpcError, RuntimeError):
    """A numerical or build backend (cdd, qhull, gcc) failed."""


class CodegenUnsupportedError(RmpcError, ValueError):
    """A solver plugin that CasADi cannot generate C for (raised before any C is written)."""


class ArtifactMismatchError(RmpcError, RuntimeError):
    """A compiled library on disk does not solve what it is loaded for (hash mismatch)."""


class MissingDependencyError(RmpcError, ImportError):
    """An optional dependency (an extra such as ``sdp`` or ``mujoco``) is not installed."""


class PlantError(RmpcError, RuntimeError):
    """A plant's simulation became unstable or invalid (e.g. MuJoCo warnings, NaN state)."""


class RunFolderError(RmpcError, RuntimeError):
    """An output folder cannot be used: not a folder, locked by another run, or it holds another
    scenario's outputs."""



class InconsistentDataError(RmpcError, ValueError):
    """Measured data contradict a model assumption the learning relies on (e.g. two samples of
    d(x) further apart than the Lipschitz constant allows: the constant is too small)."""


class ScenarioFailedError(RmpcError, RuntimeError):
    """A scenario run in a process of its own (``casadi-rmpc report --timeout``) exited with an error."""


class ComputationTooLargeError(RmpcError, RuntimeError):
    """A set computation would exceed its size limits (terms, vertices, memory) before it
    finishes; the message names the tolerance or limit to change."""
