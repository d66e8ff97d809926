"""System models: LTI (2.9), LPV (2.10)-(2.16), and continuous-time nonlinear models in CasADi
(discretization, linearization, Lagrangian mechanics (9.1))."""

from .lagrangian import LagrangianModel, cart_pendulum, lagrangian_system
from .lpv import LPVSystem
from .lti import LTISystem, dlqr, spectral_radius
from .nonlinear import DISCRETIZATIONS, NonlinearSystem

__all__ = ["LTISystem", "LPVSystem", "dlqr", "spectral_radius", "NonlinearSystem", "DISCRETIZATIONS",
           "lagrangian_system", "LagrangianModel", "cart_pendulum"]
