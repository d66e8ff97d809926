"""casadi_rmpc: robust MPC with data-driven learning, declared in CasADi.

Public API (what users import)::

    from casadi_rmpc import LTISystem, LPVSystem, Polytope, Box
    from casadi_rmpc.sets import maximal_robust_positive_invariant, minimal_rpi_outer
"""

from . import errors
from .sets import Box, Polytope, as_polytope, convex_hull
from .systems import LPVSystem, LTISystem, dlqr

__version__ = "0.1.0"

__all__ = ["LTISystem", "LPVSystem", "dlqr", "Polytope", "Box", "as_polytope", "convex_hull",
           "errors", "__version__"]
