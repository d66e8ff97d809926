"""The disturbance behind a measured transition, as a QP with a unique answer.

Algorithm 1's backup (4.15) applies the stored disturbance-feedback policy to the disturbances
since the last feasible step, which cannot be measured when (A, B) are uncertain: some
(Δ_A, Δ_B, w) ∈ P_A × P_B × W consistent with each transition x⁺ = (Ā + Δ_A) x + (B̄ + Δ_B) u + w
stands in for the true one (``runtime.ShrinkingHorizonController``). ``learning.
consistent_disturbance`` finds one by an LP, whose vertex is the LP solver's choice. This
declaration picks the consistent w of least norm instead,

    min ½ (|w|² + ε |λ|² + ρ |s|²)  s.t.  r = Σ λ_i c_i + w + s,  λ ∈ simplices,  w ∈ W,

with r = x⁺ - Ā x - B̄ u and c_i = Δ_A,i x (and Δ_B,i u) the vertex directions: strictly convex, so
every solver (the interpreted one, the real-time backend, an exported controller on a target)
returns the same w. s is a slack, ρ-penalized: non-zero only when the transition is inconsistent
with the model (a model mismatch, reported, as by the LP's residual).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..systems import LPVSystem
from ._common import check_set
from .declaration import DeclarationBuilder, quad

__all__ = ["disturbance_reconstruction"]


def disturbance_reconstruction(system: LPVSystem, W, *, slack_weight: float = 1e6,
                               weight_regularization: float = 1e-6):
    """The QP above for ``system`` (vertex or affine form) and W; parameters ``x_prev``,
    ``u_prev``, ``x_next``; outputs ``w`` and ``slack``."""
    nx, nu = system.nx, system.nu
    W = check_set(W, "W", nx)
    b = DeclarationBuilder("disturbance_reconstruction")
    x = b.parameter("x_prev", np.zeros(nx))
    u = b.parameter("u_prev", np.zeros(nu))
    xn = b.parameter("x_next", np.zeros(nx))
    if system.form == "vertex":
        cols = [ca.mtimes(ca.DM(dA), x) for dA in system.delta_A] + [ca.mtimes(ca.DM(dB), u) for dB in system.delta_B]
        groups = [len(system.delta_A), len(system.delta_B)]
    else:
        cols = [ca.mtimes(ca.DM(dA), x) + ca.mtimes(ca.DM(dB), u) for dA, dB in zip(system.delta_A, system.delta_B)]
        groups = [len(cols)]
    lam = b.variable("lambda", len(cols), lb=0.0)
    w = b.variable("w", nx)
    s = b.variable("slack", nx)
    r = xn - ca.mtimes(ca.DM(system.nominal.A), x) - ca.mtimes(ca.DM(system.nominal.B), u)
    b.equal(ca.horzcat(*cols) @ lam + w + s - r, 0.0)
    start = 0
    for size in groups:  # each group's weights form a simplex
        b.equal(ca.sum1(lam[start:start + size]), 1.0)
        start += size
    b.leq(ca.mtimes(ca.DM(W.A), w), W.b)
    b.cost = 0.5 * (ca.sumsqr(w) + weight_regularization * ca.sumsqr(lam) + slack_weight * quad(s, np.eye(nx)))
    b.outputs = {"w": w, "slack": s}
    return b.build(info={"slack_weight": slack_weight, "weight_regularization": weight_regularization})
