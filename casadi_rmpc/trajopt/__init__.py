"""Trajectory optimization: an OCP, its transcription (multiple shooting or collocation) into one
NLP Declaration, solved with the NLP solvers of ``casadi_rmpc.solvers``; time-varying LQR along it."""

from .lqr import tvlqr
from .ocp import OCP
from .optimizer import Trajectory, TrajectoryOptimizer
from .transcription import DirectCollocation, MultipleShooting, TrajectoryLayout, transcribe

__all__ = ["OCP", "MultipleShooting", "DirectCollocation", "TrajectoryLayout", "transcribe", "TrajectoryOptimizer",
           "Trajectory", "tvlqr"]
