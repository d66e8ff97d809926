"""Solvers: QP declarations -> CasADi qpsol, with honest statuses."""

from .qp import CODEGEN_PLUGINS, DEFAULT_PLUGIN, PLUGINS, QPSolver, Solution, make_solver
from .roa import direction_roa

__all__ = ["QPSolver", "Solution", "make_solver", "PLUGINS", "DEFAULT_PLUGIN", "CODEGEN_PLUGINS",
           "direction_roa"]
