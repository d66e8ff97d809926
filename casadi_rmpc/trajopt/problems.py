"""Ready-made OCPs of the NMPC literature (beyond the text), for the NMPC path and its benchmarks.

* ``cartpole_swingup_ocp``: acados' getting-started swing-up of the pendulum on a cart: RK4
  multiple shooting, N = 20 stages over 1 s, |F| <= 80 N, the cost
  ½ Σ (x'Qx + u'Ru) + ½ x_N'Q x_N with Q = diag(1e3, 1e3, 1e-2, 1e-2), R = 1e-2 (acados writes
  W = 2 diag(...) in its ½-scaled least-squares cost); target the upright state 0.
* ``segway_ocp``: ampyc's nominal NMPC (``NonlinearMPCParams``): Euler at dt = 0.1, N = 6,
  Σ_{k<N} x'Qx + u'Ru with Q = 100 I, R = 10, |θ| <= 45°, |θ̇| <= 60°, |u| <= 5, x_N = 0.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..systems.benchmarks import pendulum_on_cart, segway
from .ocp import OCP
from .transcription import MultipleShooting

__all__ = ["cartpole_swingup_ocp", "segway_ocp", "CARTPOLE_TRANSCRIPTION", "SEGWAY_TRANSCRIPTION"]

CARTPOLE_TRANSCRIPTION = MultipleShooting("rk4")
SEGWAY_TRANSCRIPTION = MultipleShooting("euler")  # ampyc's x⁺ = x + dt f(x, u)


def _quadratic(M):
    M = ca.DM(M)
    return lambda v: ca.mtimes([v.T, M, v])


def cartpole_swingup_ocp(N: int = 20, horizon_s: float = 1.0, f_max: float = 80.0) -> OCP:
    """The cart-pole swing-up OCP of the module docstring."""
    q = _quadratic(np.diag([1e3, 1e3, 1e-2, 1e-2]))
    r = _quadratic(np.diag([1e-2]))
    return OCP(pendulum_on_cart(), N=N, dt=horizon_s / N, stage_cost=lambda x, u, P: 0.5 * (q(x) + r(u)),
               terminal_cost=lambda x, P, E: 0.5 * q(x), u_bounds=([-f_max], [f_max]), name="cartpole")


def segway_ocp(N: int = 6, dt: float = 0.1) -> OCP:
    """ampyc's segway NMPC of the module docstring."""
    q, r = _quadratic(100 * np.eye(2)), _quadratic(10 * np.eye(1))
    th, om = np.deg2rad(45.0), np.deg2rad(60.0)
    return OCP(segway(), N=N, dt=dt, stage_cost=lambda x, u, P: q(x) + r(u), x_bounds=([-th, -om], [th, om]),
               u_bounds=([-5.0], [5.0]), terminal_state=np.zeros(2), name="segway")
