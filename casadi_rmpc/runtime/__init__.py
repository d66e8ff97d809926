"""Runtime: closed-loop simulation now; the fixed-rate loop and fallbacks with the runtime issue."""

from .simulate import AdaptiveHorizonController, MPCController, Trajectory, simulate

__all__ = ["MPCController", "AdaptiveHorizonController", "Trajectory", "simulate"]
