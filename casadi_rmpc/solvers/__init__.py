"""Solvers: declarations -> CasADi qpsol (LP/QP) or nlpsol (NLP), with honest statuses."""

from .bank import BankSolution, SolverBank
from .df_riccati import RiccatiDFSolver
from .nlp import DEFAULT_NLP_PLUGIN, NLP_PLUGINS, NLPSolver
from .protocol import Solver, make_solver, prepare_fallback
from .qp import DEFAULT_PLUGIN, PLUGINS, PackedSolver, QPSolver, choose_plugin
from .roa import circle_directions, direction_hull, direction_roa, support_roa
from .solution import Solution, Status
from .sqp import ConvexSQPSolver

__all__ = ["QPSolver", "NLPSolver", "SolverBank", "BankSolution", "PackedSolver", "Solution", "Status", "PLUGINS", "DEFAULT_PLUGIN",
           "NLP_PLUGINS", "DEFAULT_NLP_PLUGIN", "direction_roa", "direction_hull", "support_roa", "circle_directions", "make_solver",
           "choose_plugin", "Solver", "prepare_fallback", "ConvexSQPSolver", "RiccatiDFSolver"]

