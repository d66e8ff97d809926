"""Trajectory optimization: an OCP, its transcription (multiple shooting or collocation) into one
NLP Declaration, solved with the NLP solvers of ``casadi_rmpc.solvers``; time-varying LQR along it;
the same OCP as a receding-horizon NMPC (``OCP.to_mpc``) and its real-time iteration (``rti``)."""

from .leader import leader_nmpc, leader_ocp
from .lqr import tvlqr
from .mhe import MHELayout, moving_horizon_estimator
from .mhe_rti import MHERTIScheme, MHERTISolver, compile_mhe_rti
from .multistage import MultiStageLayout, ScenarioTree, multistage_mpc
from .nonlinear_tube import differential_inclusion, nonlinear_tube_ocp
from .ocp import OCP, PointCost
from .optimizer import Trajectory, TrajectoryOptimizer
from .problems import CARTPOLE_TRANSCRIPTION, SEGWAY_TRANSCRIPTION, cartpole_swingup_ocp, segway_ocp, swingup_ocp
from .rti import RTIScheme, RTISolver, SQPToTolerance, compile_rti
from .safety_filter import safety_filter_nlp
from .transcription import DirectCollocation, MultipleShooting, SingleShooting, TrajectoryLayout, transcribe

__all__ = ["OCP", "PointCost", "safety_filter_nlp", "nonlinear_tube_ocp", "differential_inclusion", "SQPToTolerance", "MultipleShooting", "SingleShooting", "DirectCollocation", "TrajectoryLayout", "transcribe", "TrajectoryOptimizer",
           "Trajectory", "tvlqr", "RTIScheme", "RTISolver", "compile_rti", "MHERTIScheme", "MHERTISolver", "compile_mhe_rti", "moving_horizon_estimator", "MHELayout", "multistage_mpc",
           "MultiStageLayout", "ScenarioTree",
           "cartpole_swingup_ocp", "segway_ocp", "CARTPOLE_TRANSCRIPTION", "SEGWAY_TRANSCRIPTION", "swingup_ocp",
           "leader_ocp", "leader_nmpc"]
