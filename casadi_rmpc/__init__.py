"""casadi_rmpc: robust MPC with data-driven learning, declared in CasADi.

Public API (what users import)::

    from casadi_rmpc import LTISystem, LPVSystem, NonlinearSystem, Polytope, Box
    from casadi_rmpc.sets import maximal_robust_positive_invariant, minimal_rpi_outer
    from casadi_rmpc.formulations import disturbance_feedback_mpc, DeclarationBuilder
    from casadi_rmpc.solvers import QPSolver, NLPSolver
    from casadi_rmpc.codegen import compile_solver
    from casadi_rmpc.runtime import MPCController, run_loop
    from casadi_rmpc.trajopt import OCP, TrajectoryOptimizer

``docs/architecture.md`` in the repository describes the layers and the data flow.
"""

from . import errors
from .sets import Box, Polytope, as_polytope, convex_hull
from .systems import LPVSystem, LTISystem, NonlinearSystem, dlqr

__version__ = "0.1.0"

__all__ = ["LTISystem", "LPVSystem", "NonlinearSystem", "dlqr", "Polytope", "Box", "as_polytope", "convex_hull",
           "errors", "__version__"]
