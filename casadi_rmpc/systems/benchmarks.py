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
* ``cstr``: the continuous stirred-tank reactor of do-mpc's robust multi-stage example (Klatt and
  Engell's A -> B -> C, 2 A -> D): x = [C_a, C_b, T_R, T_K] (mol/l, mol/l, °C, °C), u = [F, Q̇]
  (1/h, kW), time in hours; the uncertain parameters p = [α, β] scale the activation energy of
  A -> D and the rate constant of A -> B (nominal 1).
"""

from __future__ import annotations

import casadi as ca

from .nonlinear import NonlinearSystem

__all__ = ["pendulum_on_cart", "segway", "cstr", "CSTR_CONSTANTS"]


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


#: the CSTR's constants (do-mpc's CSTR example, its units)
CSTR_CONSTANTS = {"K0_ab": 1.287e12, "K0_bc": 1.287e12, "K0_ad": 9.043e9, "E_A_ab": 9758.3, "E_A_bc": 9758.3,
                  "E_A_ad": 8560.0, "H_R_ab": 4.2, "H_R_bc": -11.0, "H_R_ad": -41.85, "Rou": 0.9342, "Cp": 3.01,
                  "Cp_k": 2.0, "A_R": 0.215, "V_R": 10.01, "m_k": 5.0, "T_in": 130.0, "K_w": 4032.0,
                  "C_A0": (5.7 + 4.5) / 2.0}


def cstr() -> NonlinearSystem:
    """The reactor of the module docstring, ẋ = f(x, u, p) with p = [α, β]."""
    c = CSTR_CONSTANTS
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", 2)
    C_a, C_b, T_R, T_K = x[0], x[1], x[2], x[3]
    F, Q_dot = u[0], u[1]
    alpha, beta = p[0], p[1]
    K_1 = beta * c["K0_ab"] * ca.exp(-c["E_A_ab"] / (T_R + 273.15))
    K_2 = c["K0_bc"] * ca.exp(-c["E_A_bc"] / (T_R + 273.15))
    K_3 = c["K0_ad"] * ca.exp(-alpha * c["E_A_ad"] / (T_R + 273.15))
    T_dif = T_R - T_K
    xdot = ca.vertcat(
        F * (c["C_A0"] - C_a) - K_1 * C_a - K_3 * C_a ** 2,
        -F * C_b + K_1 * C_a - K_2 * C_b,
        (K_1 * C_a * c["H_R_ab"] + K_2 * C_b * c["H_R_bc"] + K_3 * C_a ** 2 * c["H_R_ad"]) / (-c["Rou"] * c["Cp"])
        + F * (c["T_in"] - T_R) + (c["K_w"] * c["A_R"] * (-T_dif)) / (c["Rou"] * c["Cp"] * c["V_R"]),
        (Q_dot + c["K_w"] * c["A_R"] * T_dif) / (c["m_k"] * c["Cp_k"]))
    return NonlinearSystem(x, u, xdot, p, p_default=[1.0, 1.0], name="cstr", state_names=["C_a", "C_b", "T_R", "T_K"])
