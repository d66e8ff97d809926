"""Linear models of real plants beyond the text's 2-state examples, for the size ladder and the
user's-plant guide: exact zero-order-hold discretizations of continuous-time linear models.

* ``chain_of_masses``: n masses in a line, the first tied to a wall, neighbours joined by a spring
  (stiffness k) and a damper (c) in parallel, a force on the last mass; x = [positions,
  velocities] (2n states, one input). With c = 0 its LQR closed loop creeps towards the unit
  circle as n grows (spectral radius 0.951 at n = 2, 0.996 at n = 10 for Q = I, R = 1), because one
  force must damp every mode; c = 0.1 N s/m keeps it at 0.95-0.97.
* ``quadrotor_hover``: the 12-state linearization of a quadrotor at hover (small angles, the yaw
  decoupled): x = [p_x, p_y, p_z, v_x, v_y, v_z, φ, θ, ψ, ω_x, ω_y, ω_z], u = [δT, τ_x, τ_y, τ_z]
  (thrust about m g, body torques); v̇_x = g θ, v̇_y = -g φ, v̇_z = δT / m, ω̇ = J⁻¹ τ.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .._validate import as_duration, as_positive_int
from ..errors import InvalidArgumentError
from .lti import LTISystem

__all__ = ["zero_order_hold", "chain_of_masses", "quadrotor_hover"]


def zero_order_hold(Ac, Bc, dt: float) -> LTISystem:
    """The exact discretization of ẋ = Ac x + Bc u with the input held over ``dt``."""
    dt = as_duration(dt, "dt")
    Ac, Bc = np.asarray(Ac, float), np.asarray(Bc, float)
    nx, nu = Bc.shape
    M = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((nu, nx + nu))]]) * dt)
    return LTISystem(M[:nx, :nx], M[:nx, nx:], dt=dt)


def chain_of_masses(n_masses: int, *, stiffness: float = 1.0, damping: float = 0.0, mass: float = 1.0,
                    dt: float = 0.2) -> LTISystem:
    """The chain of the module docstring (2 n_masses states, the force on the last mass)."""
    n = as_positive_int(n_masses, "n_masses")
    for name, v in (("stiffness", stiffness), ("mass", mass)):
        if not (np.isfinite(v) and v > 0):
            raise InvalidArgumentError(f"{name} must be positive; got {v}")
    if not (np.isfinite(damping) and damping >= 0):
        raise InvalidArgumentError(f"damping must be >= 0; got {damping}")
    # the Laplacian of the chain with the wall at the first mass: force = -L q (springs), -c L q̇
    L = 2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    L[-1, -1] = 1.0
    Ac = np.block([[np.zeros((n, n)), np.eye(n)], [-stiffness / mass * L, -damping / mass * L]])
    Bc = np.zeros((2 * n, 1))
    Bc[-1, 0] = 1.0 / mass
    return zero_order_hold(Ac, Bc, dt)


def quadrotor_hover(*, mass: float = 1.0, inertia=(0.01, 0.01, 0.02), g: float = 9.81,
                    dt: float = 0.1) -> LTISystem:
    """The hover linearization of the module docstring (12 states, 4 inputs)."""
    J = np.asarray(inertia, float)
    if J.shape != (3,) or not np.all(J > 0) or not mass > 0:
        raise InvalidArgumentError(f"mass > 0 and three positive principal inertias are needed; got {mass}, {inertia}")
    Ac = np.zeros((12, 12))
    Ac[0:3, 3:6] = np.eye(3)   # ṗ = v
    Ac[3, 7], Ac[4, 6] = g, -g  # v̇_x = g θ, v̇_y = -g φ
    Ac[6:9, 9:12] = np.eye(3)  # small angles: the Euler rates are the body rates
    Bc = np.zeros((12, 4))
    Bc[5, 0] = 1.0 / mass
    Bc[9:12, 1:4] = np.diag(1.0 / J)
    return zero_order_hold(Ac, Bc, dt)
