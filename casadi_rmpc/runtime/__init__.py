"""Runtime: the one closed loop, its protocols, the MPC and NMPC controllers and their
fallbacks, observers, the safety filter around any policy."""

from .adaptive import AdaptiveController
from .controllers import MPCController, PlanController, ShiftedPlanFallback
from .loop import LoopResult, run_loop, simulate
from .nmpc import InputPlanFallback, NMPCController
from .observers import ExtendedKalmanFilter, LuenbergerObserver, MHEObserver
from .output_feedback import OutputFeedbackTubeController
from .protocols import Controller, FallbackPolicy, Fault, Observer, Plant, Source, Step, Task
from .rollout import RolloutController
from .safety_filter import SafetyFilterController
from .shrinking import ShrinkingHorizonController
from .sls import SLSController
from .stochastic import SMPC_VARIANTS, StochasticMPCController

__all__ = ["run_loop", "simulate", "LoopResult", "Plant", "Controller", "Observer", "Task", "FallbackPolicy",
           "Step", "Source", "Fault", "MPCController", "ShiftedPlanFallback", "PlanController", "LuenbergerObserver", "ExtendedKalmanFilter", "MHEObserver",
           "ShrinkingHorizonController", "RolloutController", "AdaptiveController",
           "OutputFeedbackTubeController", "SLSController", "NMPCController", "InputPlanFallback",
           "SafetyFilterController", "StochasticMPCController", "SMPC_VARIANTS"]
