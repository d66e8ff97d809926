"""Template polytopes: fixed facet normals, offsets that depend on learned data.

``TerminalTemplate`` is the (T - N)-step robust controllable set (7.5) of Ch. 7 to the state
constraints under u = K x: its rows are c_r A_K^i whatever the disturbance support is, so a new
learned support changes only the offsets. That is what lets LRBF pass its terminal set to one
declared QP as parameters.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_positive_int
from .polytope import Polytope, irredundant_indices

__all__ = ["TerminalTemplate"]


class TerminalTemplate:
    """Rows and offsets of the (T - N)-step robust controllable set (7.5) under u = K x.

    Rows: c_r A_K^i for every row c_r of Z's closed-loop constraints [H_x; H_u K] and i = 0..H.
    Offset of that row for a support W: h_r - Σ_{m<i} h_W((A_K^m)^T c_r), exactly (7.5).
    """

    def __init__(self, system, K, X: Polytope, U: Polytope, horizon: int):
        self.horizon = as_positive_int(horizon, "horizon", minimum=0)
        AK = system.A + system.B @ K
        C = np.vstack([X.A, U.A @ K])
        h = np.concatenate([X.b, U.b])
        rows, base, dirs = [], [], []
        P = np.eye(system.nx)
        powers = [P]
        for _ in range(self.horizon):
            powers.append(AK @ powers[-1])
        for i in range(self.horizon + 1):
            for r in range(C.shape[0]):
                rows.append(C[r] @ powers[i])
                base.append(h[r])
                # directions (A_K^m)^T c_r, m < i, whose W-support tightens this row
                dirs.append(np.array([powers[m].T @ C[r] for m in range(i)]).reshape(i, system.nx))
        norms = np.linalg.norm(rows, axis=1)
        keep = norms > 1e-12 * max(1.0, norms.max())  # a row c A_K^i that vanished constrains nothing
        self.A = np.array(rows)[keep] / norms[keep, None]
        self._base, self._norms = np.array(base)[keep], norms[keep]
        self._dirs = [d for d, k in zip(dirs, keep) if k]

    def offsets(self, W: Polytope) -> np.ndarray:
        """Offsets of every template row for support W, exactly (7.5)."""
        out = self._base.copy()
        for r, D in enumerate(self._dirs):
            if len(D):
                out[r] -= float(np.sum(W.support(D)))
        return out / self._norms

    def irredundant(self, W: Polytope) -> np.ndarray:
        """Indices of the template rows that are irredundant for support W."""
        return irredundant_indices(self.A, self.offsets(W))

    def exactly_described(self, rows: np.ndarray, W: Polytope, tol: float = 1e-7) -> bool:
        """Does the sub-template ``rows`` describe the same set as all rows, for support W?"""
        b = self.offsets(W)
        sub = Polytope(self.A[rows], b[rows])
        if sub.is_empty:
            return Polytope(self.A, b).is_empty
        return bool(np.all(sub.support(self.A) <= b + tol))
