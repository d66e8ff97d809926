"""Time-varying LQR along a trajectory: the feedback that lets a designed swing-up run closed loop."""

from __future__ import annotations

import numpy as np

from .._validate import as_pd, as_psd

__all__ = ["tvlqr"]


def tvlqr(linearizations, Q, R, QN=None) -> list[np.ndarray]:
    """Gains K_0..K_{N-1} of the finite-horizon LQR of the linearizations (A_k, B_k) about a
    trajectory (x*, u*): u_k = u*_k + K_k (x_k - x*_k) minimizes Σ δx'Qδx + δu'Rδu + δx_N'QN δx_N
    (backward Riccati recursion; QN defaults to Q)."""
    nx, nu = linearizations[0].nx, linearizations[0].nu
    Q, R = as_psd(Q, "Q", nx), as_pd(R, "R", nu)
    P = Q.copy() if QN is None else as_psd(QN, "QN", nx)
    gains = []
    for lin in reversed(linearizations):
        A, B = lin.A, lin.B
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A + B @ K)
        P = 0.5 * (P + P.T)
        gains.append(K)
    return gains[::-1]
