"""Runtime: closed-loop simulation now; the fixed-rate loop and fallbacks with the runtime issue."""

from .simulate import MPCController, Trajectory, simulate

__all__ = ["MPCController", "Trajectory", "simulate"]
