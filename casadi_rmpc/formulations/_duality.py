"""Robust linear constraints over a disturbance polytope, replaced by their LP duals.

Every robust row c_i(z) + Σ_j a_ij(z)^T w_j <= b_i for all w_j ∈ W = {H_w w <= h_w} becomes,
exactly as in Example 2.2 ((2.33)-(2.38)), stage by stage:

    c_i + Σ_j h_w^T λ_ij <= b_i,   H_w^T λ_ij = a_ij,   λ_ij >= 0.

W^N is a product set, so the dual splits per stage j. For a box W the dual has the closed form
c^T a + r^T |a|, a row and its opposite share one |a| auxiliary, and a coefficient that does not
depend on the decision variables needs no auxiliary at all. Used by the disturbance-feedback
problem (2.29), Chapter 3's (3.6b)-(3.7) and Algorithm 1's (4.9a), (4.13).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["RobustRows", "ParametricSupport", "abs_bound", "box_row_indices", "opposite_pairs"]


def abs_bound(builder, a, name: str, duals: list):
    """|a| for an SX column a: numeric when a is constant, else a new variable t with t >= a and
    t >= -a (appended to ``duals``), which the worst case r'|a| (r >= 0) may use in its place."""
    if a.is_constant():
        return ca.DM(np.abs(np.asarray(ca.evalf(a)).ravel()))
    t = builder.variable(name, a.shape[0])  # t >= |a| implies t >= 0
    duals.append(t)
    builder.leq(a - t, 0.0)
    builder.leq(-a - t, 0.0)
    return t


class RobustRows:
    """Adds dualized robust rows to a DeclarationBuilder; ``hw`` may be an SX parameter."""

    def __init__(self, builder, W, hw):
        self.b = builder
        self.Hw = W.A
        self.hw = hw
        self.nx = W.dim
        self.duals: list = []  # every auxiliary created (λ blocks or |a| bounds)
        self.box = box_row_indices(W)
        if self.box is not None:  # W = {c - r <= w <= c + r}: h_W(a) = c^T a + r^T |a|
            h_up, h_lo = hw[self.box[0].tolist()], hw[self.box[1].tolist()]
            self.center, self.radius = (h_up - h_lo) / 2, (h_up + h_lo) / 2

    def add(self, H, h, nominal, coeff, extra=None) -> None:
        """H (nominal + Σ_j C_j w_j) + extra <= h for all w ∈ W^N.

        ``coeff`` is a list of (j, C_j) with C_j an SX or numeric (nx_row x nx) matrix; ``h`` may
        be numeric or SX; ``extra`` (per row of H: an SX scalar, or a list of them, or None) is a
        deterministic term added to the row, such as Algorithm 1's tightening (4.10); a list
        imposes the row once per alternative (a maximum over enumerated vertices)."""
        H = np.asarray(H, float)
        extra = [0.0] * H.shape[0] if extra is None else extra
        b = self.b
        if self.box is None:
            for r in range(H.shape[0]):
                lhs = ca.mtimes(ca.DM(H[r:r + 1]), nominal)
                for _, Cj in coeff:
                    lam = b.variable(f"lam_{len(self.duals)}", self.Hw.shape[0], lb=0.0)
                    self.duals.append(lam)
                    b.equal(ca.mtimes(ca.DM(self.Hw.T), lam) - ca.mtimes(ca.SX(Cj).T, ca.DM(H[r])))
                    lhs = lhs + ca.dot(self.hw, lam)
                self._leq(lhs, extra[r], h[r])
            return
        for r, s in opposite_pairs(H):
            lhs_r = ca.mtimes(ca.DM(H[r:r + 1]), nominal)
            lhs_s = -lhs_r
            for _, Cj in coeff:
                a = ca.mtimes(ca.SX(Cj).T, ca.DM(H[r]))
                abs_a = abs_bound(b, a, f"t_{len(self.duals)}", self.duals)
                lhs_r = lhs_r + ca.dot(self.center, a) + ca.dot(self.radius, abs_a)
                lhs_s = lhs_s - ca.dot(self.center, a) + ca.dot(self.radius, abs_a)
            self._leq(lhs_r, extra[r], h[r])
            if s is not None:
                self._leq(lhs_s, extra[s], h[s])

    def _leq(self, lhs, extra, h) -> None:
        for e in (extra if isinstance(extra, list) else [extra]):
            self.b.leq(lhs + e - h, 0.0)

    @property
    def representation(self) -> str:
        return "box (closed-form dual)" if self.box is not None else "H-polytope (LP dual)"


class ParametricSupport:
    """The support function h_S(a) = max{a' s : T s <= c} of a polytope with fixed normals T and
    offsets c that are parameters (SX), as an expression the QP can bound from above exactly.

    For the box template (T = ±e_i): h_S(a) = m'a + r'|a| with centre m and radius r read from c,
    one |a| auxiliary shared by a and -a. Otherwise the LP dual: h_S(a) = min{c'λ : T'λ = a,
    λ >= 0}, so "row + h_S(a) <= b" holds iff some λ makes "row + c'λ <= b". Used by the
    parameter sets of Ch. 6, whose offsets are learned online."""

    def __init__(self, builder, T, c, tag: str = "s"):
        self.b, self.T, self.c, self.tag = builder, np.asarray(T, float), c, tag
        self.duals: list = []
        self.box = box_row_indices(_Normals(self.T))
        if self.box is not None:
            h_up, h_lo = c[self.box[0].tolist()], c[self.box[1].tolist()]
            self.center, self.radius = (h_up - h_lo) / 2, (h_up + h_lo) / 2

    def pair(self, a):
        """(h_S(a), h_S(-a)) for an SX column a."""
        b = self.b
        if self.box is not None:
            abs_a = abs_bound(b, a, f"{self.tag}_abs_{len(self.duals)}", self.duals)
            lin, rad = ca.dot(self.center, a), ca.dot(self.radius, abs_a)
            return lin + rad, -lin + rad
        out = []
        for sign in (1.0, -1.0):
            lam = b.variable(f"{self.tag}_lam_{len(self.duals)}", self.T.shape[0], lb=0.0)
            self.duals.append(lam)
            b.equal(ca.mtimes(ca.DM(self.T.T), lam) - sign * a)
            out.append(ca.dot(self.c, lam))
        return tuple(out)


class _Normals:
    """Adapter: ``box_row_indices`` reads ``.A``, ``.dim`` and ``.n_constraints``."""

    def __init__(self, T):
        self.A, self.dim, self.n_constraints = T, T.shape[1], T.shape[0]


def box_row_indices(W):
    """Indices (upper rows, lower rows) if W's normals are exactly +e_i and -e_i, else None."""
    n = W.dim
    if W.n_constraints != 2 * n:
        return None
    up, lo = [], []
    for i in range(n):
        e = np.eye(n)[i]
        iu = np.flatnonzero(np.all(np.abs(W.A - e) < 1e-12, axis=1))
        il = np.flatnonzero(np.all(np.abs(W.A + e) < 1e-12, axis=1))
        if len(iu) != 1 or len(il) != 1:
            return None
        up.append(int(iu[0]))
        lo.append(int(il[0]))
    return np.array(up), np.array(lo)


def opposite_pairs(H):
    """Pairs (r, s) of rows with H_s = -H_r (to 1e-12), the first unused s > r; unmatched rows as
    (r, None). Rows are looked up by their rounded entries, so this is linear in the rows (a
    20-state terminal set has 1566)."""
    H = np.asarray(H, float)
    buckets: dict = {}
    for s, key in enumerate(map(bytes, np.round(H, 9) + 0.0)):  # + 0.0: -0.0 and 0.0 share a key
        buckets.setdefault(key, []).append(s)
    used, pairs = set(), []
    for r in range(H.shape[0]):
        if r in used:
            continue
        near = buckets.get(bytes(np.round(-H[r], 9) + 0.0), [])
        match = [s for s in near if s > r and s not in used and np.allclose(H[s], -H[r], atol=1e-12)]
        s = match[0] if match else None
        used.update({r} | ({s} if s is not None else set()))
        pairs.append((r, s))
    return pairs
