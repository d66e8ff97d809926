"""Equations of motion from energies: M(q) q̈ + C(q, q̇) q̇ + G(q) = F (Lagrange, (9.1)).

Given the kinetic energy T(q, q̇) (quadratic in q̇) and the potential energy V(q) as CasADi
expressions of the generalized coordinates, ``lagrangian_system`` derives symbolically

* M(q) = ∂²T/∂q̇²,
* C(q, q̇) q̇ = (∂/∂q (∂T/∂q̇)) q̇ - ∂T/∂q   (the Coriolis and centrifugal terms),
* G(q) = ∂V/∂q,

and returns the state-space model x = [q; q̇], ẋ = [q̇; M⁻¹(S F - C q̇ - G)] as a NonlinearSystem,
where S maps the inputs to generalized forces (default: identity). No equation of motion is typed
by hand. A mass matrix that is singular (at sampled configurations) raises before any solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import DimensionError, InvalidArgumentError
from .nonlinear import NonlinearSystem

__all__ = ["LagrangianModel", "lagrangian_system", "cart_pendulum"]


@dataclass(frozen=True, eq=False)
class LagrangianModel:
    """The derived terms as CasADi Functions of (q, q̇, p), the energies, and the NonlinearSystem."""

    M: ca.Function
    Cqdot: ca.Function
    G: ca.Function
    energy: ca.Function  # T + V
    system: NonlinearSystem


def lagrangian_system(q, qdot, T, V, *, u=None, S=None, p=None, p_default=None, name: str = "lagrangian",
                      check_points: int = 8, seed: int = 0) -> LagrangianModel:
    """Derive M, C q̇, G from T(q, q̇, p) and V(q, p); see the module docstring.

    u: input symbols (default: one generalized force per coordinate); S: the n_q x n_u matrix that
    maps u to generalized forces. The mass matrix is checked positive definite at ``check_points``
    random configurations (InvalidArgumentError if singular or indefinite there).
    """
    nq = q.shape[0]
    if qdot.shape != q.shape:
        raise DimensionError(f"qdot has shape {qdot.shape}; expected {q.shape}")
    u = ca.SX.sym("F", nq) if u is None else u
    S = np.eye(nq) if S is None else np.asarray(S, float)
    if S.shape != (nq, u.shape[0]):
        raise DimensionError(f"S has shape {S.shape}; expected ({nq}, {u.shape[0]})")
    p = ca.SX(0, 1) if p is None else p
    T, V = ca.SX(T), ca.SX(V)
    dT_dqdot = ca.gradient(T, qdot)
    M = ca.jacobian(dT_dqdot, qdot)
    Cqdot = ca.mtimes(ca.jacobian(dT_dqdot, q), qdot) - ca.gradient(T, q)
    G = ca.gradient(V, q)
    if ca.depends_on(M, qdot):
        raise InvalidArgumentError(f"{name}: T is not quadratic in q̇ (the mass matrix depends on q̇)")
    args = [q, qdot, p]
    fM = ca.Function(f"{name}_M", args, [M])
    pd = np.zeros(p.shape[0]) if p_default is None else np.asarray(p_default, float).ravel()
    rng = np.random.default_rng(seed)
    for _ in range(check_points):
        Mv = np.asarray(fM(rng.uniform(-np.pi, np.pi, nq), np.zeros(nq), pd), float)
        w = np.linalg.eigvalsh((Mv + Mv.T) / 2)
        if w.min() <= 1e-12 * max(1.0, w.max()):
            raise InvalidArgumentError(f"{name}: the mass matrix M(q) is singular or indefinite (eigenvalues "
                                       f"{np.round(w, 6).tolist()}); check the kinetic energy")
    qddot = ca.solve(M, ca.mtimes(ca.DM(S), u) - Cqdot - G)
    x = ca.vertcat(q, qdot)
    system = NonlinearSystem(x, u, ca.vertcat(qdot, qddot), p, pd, name=name)
    return LagrangianModel(fM, ca.Function(f"{name}_Cqdot", args, [Cqdot]), ca.Function(f"{name}_G", args, [G]),
                           ca.Function(f"{name}_energy", args, [T + V]), system)


def cart_pendulum(m_cup: float, m_ball: float, length: float, g: float = 9.81) -> LagrangianModel:
    """The planar cup (point mass, coordinates x_c, z_c) with the ball on a rigid string (angle φ
    from hanging straight down): §9.2's (9.1), x = [x_c, z_c, φ, ẋ_c, ż_c, φ̇], input F = the
    forces on the cup along x and z. Ball at (x_c + l sin φ, z_c - l cos φ)."""
    for name, v in (("m_cup", m_cup), ("m_ball", m_ball), ("length", length)):
        if not (np.isfinite(v) and v > 0):
            raise InvalidArgumentError(f"{name} must be a positive number; got {v!r}")
    q = ca.SX.sym("q", 3)
    qd = ca.SX.sym("qd", 3)
    zc, phi = q[1], q[2]  # the potential does not depend on the cup's x
    vxb = qd[0] + length * ca.cos(phi) * qd[2]
    vzb = qd[1] + length * ca.sin(phi) * qd[2]
    T = 0.5 * m_cup * (qd[0] ** 2 + qd[1] ** 2) + 0.5 * m_ball * (vxb ** 2 + vzb ** 2)
    V = m_cup * g * zc + m_ball * g * (zc - length * ca.cos(phi))
    F = ca.SX.sym("F", 2)
    S = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    model = lagrangian_system(q, qd, T, V, u=F, S=S, name="cart_pendulum")
    model.system.state_names = ["x_cup", "z_cup", "phi", "vx_cup", "vz_cup", "phi_dot"]
    return model
