"""Benchmark models of the NMPC literature (beyond the text), as ``NonlinearSystem``.

* ``pendulum_on_cart``: the cart-pole swing-up of acados' getting-started example: cart mass
  M = 1 kg, a point mass m = 0.1 kg at the end of a massless pole of length l = 0.8 m, force F on
  the cart; x = [p, θ, v, ω] with θ = 0 upright and θ = π hanging. The equations follow from the
  Lagrangian with the pole tip at (p - l sin θ, l cos θ):
  (M + m - m cos²θ) v̇ = F + m g sin θ cos θ - m l sin θ ω²,
  l (M + m - m cos²θ) ω̇ = F cos θ + (M + m) g sin θ - m l sin θ cos θ ω².
* ``segway``: the inverted pendulum of ampyc's nominal-NMPC example (ETH's ampyc,
  ``NonlinearMPCParams``): x = [θ, θ̇], θ̈ = -k θ - c θ̇ + (g / l) sin θ + u with k = 4, g = 9.81,
  l = 1.3, c = 1.5; ampyc discretizes it by explicit Euler with dt = 0.1 (``MultipleShooting("euler")``).
"""

from __future__ import annotations

import casadi as ca

from .nonlinear import NonlinearSystem

__all__ = ["pendulum_on_cart", "segway"]


def pendulum_on_cart(M: float = 1.0, m: float = 0.1, length: float = 0.8, g: float = 9.81) -> NonlinearSystem:
    """The cart-pole of the module docstring (continuous time)."""
    x = ca.SX.sym("x", 4)
    F = ca.SX.sym("F", 1)
    th, v, om = x[1], x[2], x[3]
    s, c = ca.sin(th), ca.cos(th)
    den = M + m - m * c ** 2
    vdot = (F + m * g * s * c - m * length * s * om ** 2) / den
    omdot = (F * c + (M + m) * g * s - m * length * s * c * om ** 2) / (length * den)
    return NonlinearSystem(x, F, ca.vertcat(v, om, vdot, omdot), name="pendulum_on_cart",
                           state_names=["p", "theta", "v", "omega"])


def segway(k: float = 4.0, g: float = 9.81, length: float = 1.3, c: float = 1.5) -> NonlinearSystem:
    """ampyc's segway of the module docstring (continuous time)."""
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    rhs = ca.vertcat(x[1], -k * x[0] - c * x[1] + g / length * ca.sin(x[0]) + u)
    return NonlinearSystem(x, u, rhs, name="segway", state_names=["theta", "omega"])
