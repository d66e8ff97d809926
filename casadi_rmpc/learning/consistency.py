"""Disturbances consistent with a measured transition of an uncertain linear system.

For an LPV model x+ = (Ā + Δ_A) x + (B̄ + Δ_B) u + w with Δ in its polytopes and w ∈ W, a
measured transition (x, u, x+) is explained by some (Δ_A, Δ_B, w); one is found by an LP. Used
by Algorithm 1's backup policy (4.15), which needs the disturbances of past steps ([55, §5]).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

__all__ = ["consistent_disturbance"]


def consistent_disturbance(system, W, x, u, x_next) -> tuple[np.ndarray, float]:
    """Some w ∈ W with x⁺ = (Ā + Δ_A) x + (B̄ + Δ_B) u + w, Δ_A ∈ P_A, Δ_B ∈ P_B (an LP).

    Returns (w, residual): the residual ||slack||_1 is 0 when the transition is consistent."""
    nx = system.nx
    Abar, Bbar = system.nominal.A, system.nominal.B
    r = np.asarray(x_next) - Abar @ x - Bbar @ u
    if system.form == "vertex":
        cols = [dA @ x for dA in system.delta_A] + [dB @ u for dB in system.delta_B]
        groups = [len(system.delta_A), len(system.delta_B)]
    else:
        cols = [dA @ x + dB @ u for dA, dB in zip(system.delta_A, system.delta_B)]
        groups = [len(cols)]
    nl = len(cols)
    # variables: λ (nl), w (nx), slack+ (nx), slack- (nx)
    n = nl + 3 * nx
    A_eq = np.zeros((nx + len(groups), n))
    A_eq[:nx, :nl] = np.column_stack(cols)
    A_eq[:nx, nl:nl + nx] = np.eye(nx)
    A_eq[:nx, nl + nx:nl + 2 * nx] = np.eye(nx)
    A_eq[:nx, nl + 2 * nx:] = -np.eye(nx)
    start = 0
    for g, size in enumerate(groups):  # each group's weights form a simplex
        A_eq[nx + g, start:start + size] = 1.0
        start += size
    b_eq = np.concatenate([r, np.ones(len(groups))])
    A_ub = np.zeros((W.A.shape[0], n))
    A_ub[:, nl:nl + nx] = W.A
    c = np.concatenate([np.zeros(nl + nx), np.ones(2 * nx)])
    bounds = [(0, None)] * nl + [(None, None)] * nx + [(0, None)] * (2 * nx)
    res = linprog(c, A_ub=A_ub, b_ub=W.b, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if res.status != 0:  # cannot happen for a bounded W (slacks make it feasible); keep the residual
        return np.zeros(nx), float("inf")
    return res.x[nl:nl + nx], float(res.fun)
