"""Problem declarations: each module builds a Declaration (LP, QP or NLP) once and never solves it."""

from .adaptive_offset import offset_adaptive_mpc, offset_terminal_set
from .bank import DeclarationBank
from .declaration import Declaration, DeclarationBuilder, MPCInterface, ProblemKind
from .disturbance_feedback import disturbance_feedback_mpc
from .ellipsoidal_tube import ellipsoidal_tube_mpc, ellipsoidal_tube_terminal_set
from .lipschitz import UncertaintySDP, lipschitz_adaptive_mpc
from .nominal import nominal_mpc
from .optimized_tightening import (
                              Algorithm1MPC,
                              TighteningBounds,
                              algorithm1,
                              optimized_tightening_mpc,
                              tightening_bounds,
)
from .output_feedback import (
                              OutputFeedbackTubeSets,
                              initial_estimate,
                              output_feedback_tube_mpc,
                              output_feedback_tube_sets,
                              stage_offsets,
)
from .polytopic_tube import polytopic_tube_mpc
from .problem import Problem
from .reconstruction import disturbance_reconstruction
from .rigid_tube import RigidTubeSets, rigid_tube_mpc, rigid_tube_sets
from .safety_filter import safety_filter
from .shrinking_tube import shrinking_tube_mpc, shrinking_tube_offsets
from .simple_lpv import SimpleRobustMPC, net_additive_bound, simple_robust_mpc, terminal_cost_matrix
from .stochastic import constraint_tightening_smpc, stochastic_mpc

__all__ = ["Declaration", "ProblemKind", "MPCInterface", "DeclarationBuilder", "DeclarationBank", "disturbance_reconstruction",
           "Problem", "nominal_mpc", "shrinking_tube_mpc",
           "shrinking_tube_offsets", "rigid_tube_mpc", "rigid_tube_sets", "RigidTubeSets", "safety_filter", "stochastic_mpc", "constraint_tightening_smpc", "ellipsoidal_tube_mpc", "ellipsoidal_tube_terminal_set",
           "disturbance_feedback_mpc", "simple_robust_mpc", "SimpleRobustMPC", "net_additive_bound",
           "terminal_cost_matrix", "algorithm1", "Algorithm1MPC", "optimized_tightening_mpc",
           "tightening_bounds", "TighteningBounds", "polytopic_tube_mpc", "offset_adaptive_mpc",
           "offset_terminal_set", "UncertaintySDP", "lipschitz_adaptive_mpc",
           "OutputFeedbackTubeSets", "output_feedback_tube_sets", "output_feedback_tube_mpc", "initial_estimate",
           "stage_offsets"]
