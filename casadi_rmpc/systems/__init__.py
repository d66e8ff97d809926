"""System models: LTI (2.9), LPV (2.10)-(2.16), and continuous-time nonlinear models in CasADi
(discretization, linearization, Lagrangian mechanics (9.1), the two-robot rod (10.3)); benchmark
models of the NMPC literature (the pendulum on a cart, ampyc's segway); linear plants beyond the
plane (a chain of masses, a quadrotor at hover)."""

from .benchmarks import pendulum_on_cart, segway
from .lagrangian import LagrangianModel, cart_pendulum, lagrangian_system
from .lpv import LPVSystem
from .lti import LTISystem, dlqr, spectral_radius
from .nonlinear import DISCRETIZATIONS, NonlinearSystem
from .plants import chain_of_masses, quadrotor_hover, zero_order_hold
from .rod import RodParameters, rod_transport

__all__ = ["LTISystem", "LPVSystem", "dlqr", "spectral_radius", "NonlinearSystem", "DISCRETIZATIONS",
           "lagrangian_system", "LagrangianModel", "cart_pendulum", "RodParameters", "rod_transport",
           "pendulum_on_cart", "segway", "chain_of_masses", "quadrotor_hover", "zero_order_hold"]
