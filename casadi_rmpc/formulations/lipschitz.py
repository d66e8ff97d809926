"""Chapter 5: the uncertainty SDP (5.10) and the tractable robust MPC (5.14), each declared once.

``UncertaintySDP``: the minimum-trace ellipse E^d(𝒳) ⊇ D(𝒳) of the Ch. 5 Appendix, by the
S-procedure: with Σ = (q^d)^{-1} and z = [x; d; 1], the ellipse contains every d that the data
allow for x ∈ 𝒳 if, for some ρ, τ_i >= 0,

    G' Σ^{-1} G ⪯ J + ρ P̄^x + Σ_i τ_i Q_L^d(x_i),   G = [0, I, -p],  z' J z = 1,

i.e. (Schur) [[J + ρ P̄^x + Σ τ_i Q_i, G'], [G, Σ]] ⪰ 0, convex in (Σ, p, ρ, τ); minimize tr Σ. For a
point query 𝒳 = {x} (q^x = diag(∞) in the text) x is substituted and ρ disappears. The problem is a
``cvxpy.Problem`` with the data's QC matrices as *parameters* over a fixed number of slots (the
data budget; an unused slot is a zero matrix), so it is built once and only re-parameterized.

``lipschitz_adaptive_mpc``: (5.14), disturbance feedback on d (5.4), the nominal prediction with
d̄_k = the Chebyshev centre of 𝒫^d(𝒳_{k|t}) (for the box (5.11): its centre), every state, input
and terminal row robust over the per-stage boxes 𝒫^d(𝒳_{k|t}) ∩ 𝒫^d(𝒳_{k|t-1}) (5.12), whose
offsets are the parameter ``d_offsets``: learning is a parameter update of one QP.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._optional import require
from .._validate import as_positive_int
from ..errors import InvalidArgumentError
from ._common import check_gain, check_lti, check_set, check_weights
from ._duality import ParametricSupport, opposite_pairs
from .declaration import Declaration, DeclarationBuilder
from .disturbance_feedback import policy_cost_and_outputs, policy_prediction

__all__ = ["UncertaintySDP", "lipschitz_adaptive_mpc"]


class UncertaintySDP:
    """(5.10) as a parameterized min-trace SDP over ``budget`` data slots (n-dimensional d).

    ``point=True``: the query set is one state (z = [d; 1], slots hold ``point_qc_matrix``);
    otherwise an ellipsoid 𝒳 = {(x - c)' q (x - c) <= 1} given as the parameter P̄^x, and the slots
    hold ``qc_matrix`` (z = [x; d; 1])."""

    def __init__(self, n: int, budget: int, point: bool, scale: float = 1.0):
        """``scale``: the SDP works in d / scale (e.g. scale = L_d), so that the ellipse's shape is
        O(1); a tight bound otherwise needs multipliers τ ~ 1/scale² and the solver loses accuracy."""
        cp = require("cvxpy", "sdp", "the uncertainty SDP (5.10)")
        self.n, self.budget, self.point = int(n), as_positive_int(budget, "budget"), bool(point)
        if not (np.isfinite(scale) and scale > 0):
            raise InvalidArgumentError(f"scale = {scale} must be positive")
        self.scale = float(scale)
        m = self.n + 1 if point else 2 * self.n + 1
        self.Qs = [cp.Parameter((m, m), symmetric=True, value=np.zeros((m, m))) for _ in range(self.budget)]
        self.PX = None if point else cp.Parameter((m, m), symmetric=True, value=np.zeros((m, m)))
        self.Sigma = cp.Variable((self.n, self.n), PSD=True)
        self.p = cp.Variable(self.n)
        self.tau = cp.Variable(self.budget, nonneg=True)
        self.rho = None if point else cp.Variable(nonneg=True)
        self.used = cp.Parameter(self.budget, nonneg=True, value=np.zeros(self.budget))  # 1 for a filled slot
        J = np.zeros((m, m))
        J[-1, -1] = 1.0
        S = J + sum(self.tau[i] * self.Qs[i] for i in range(self.budget))
        if not point:
            S = S + self.rho * self.PX
        zero = np.zeros((self.n, 0 if point else self.n))
        G = cp.hstack([zero, np.eye(self.n), -cp.reshape(self.p, (self.n, 1), order="F")]) if not point else \
            cp.hstack([np.eye(self.n), -cp.reshape(self.p, (self.n, 1), order="F")])
        M = cp.bmat([[S, G.T], [G, self.Sigma]])
        # an empty slot's multiplier is pinned to 0 (free, it drifts to ~1e4 and degrades the solve)
        self.problem = cp.Problem(cp.Minimize(cp.trace(self.Sigma)), [(M + M.T) / 2 >> 0, self.tau <= 1e6 * self.used])

    def set_data(self, Qs, PX=None) -> None:
        """Load up to ``budget`` QC matrices (the rest of the slots are zeroed) and 𝒳's P̄^x."""
        if len(Qs) > self.budget:
            raise InvalidArgumentError(f"{len(Qs)} QC matrices for {self.budget} slots: select a data budget first")
        m = self.Qs[0].shape[0]
        Tz = np.ones(m)  # z = diag(Tz) z̃ with d = scale d̃
        Tz[(0 if self.point else self.n):(self.n if self.point else 2 * self.n)] = self.scale
        for i, slot in enumerate(self.Qs):
            Q = Tz[:, None] * np.asarray(Qs[i], float) * Tz[None, :] if i < len(Qs) else np.zeros((m, m))
            norm = np.abs(Q).max()  # unit scale: τ_i absorbs it, the feasible set is unchanged
            slot.value = Q / norm if norm > 0 else Q
        self.used.value = (np.arange(self.budget) < len(Qs)).astype(float)
        if self.PX is not None:
            self.PX.value = np.asarray(PX, float)  # acts on x and the constant only: unscaled

    def center(self) -> np.ndarray:
        """p of E^d in the original units."""
        return self.scale * np.asarray(self.p.value, float)

    def shape(self) -> np.ndarray:
        """Σ = (q^d)^{-1} of E^d in the original units."""
        S = np.asarray(self.Sigma.value, float)
        return self.scale ** 2 * (S + S.T) / 2

    def certified(self, tol: float = 1e-7) -> bool:
        """Re-check the S-procedure LMI with the solver's values (smallest eigenvalue >= -tol
        relative to the matrix's scale): an answer that fails is not a bound."""
        S = np.zeros_like(self.Qs[0].value)
        S[-1, -1] = 1.0
        for tau, Q in zip(self.tau.value, self.Qs):
            S = S + max(float(tau), 0.0) * Q.value
        if not self.point:
            S = S + max(float(self.rho.value), 0.0) * self.PX.value
        n, p = self.n, self.p.value
        G = np.hstack([np.zeros((n, 0 if self.point else n)), np.eye(n), -p[:, None]])
        M = np.block([[S, G.T], [G, self.Sigma.value]])
        M = (M + M.T) / 2
        return bool(np.linalg.eigvalsh(M).min() >= -tol * max(1.0, np.abs(M).max()))

    @staticmethod
    def ellipsoid_matrix(c, q) -> np.ndarray:
        """P̄^x of (5.9) embedded on z = [x; d; 1]: z'P̄z = (x - c)' q (x - c) - 1."""
        c, q = np.asarray(c, float), np.asarray(q, float)
        n = len(c)
        P = np.zeros((2 * n + 1, 2 * n + 1))
        P[:n, :n] = q
        P[:n, -1] = P[-1, :n] = -q @ c
        P[-1, -1] = c @ q @ c - 1.0
        return P


def lipschitz_adaptive_mpc(system, K, X, U, *, N: int, Q, R, P=None, terminal_set,
                           regularization: float = 1e-3) -> Declaration:
    """(5.14) with the boxes 𝒫^d_k as parameters ``d_offsets`` (N x 2n, stage-major, each [hi; -lo]
    on the box normals [I; -I]) and X_N of (5.13) fixed for this declaration. Terminal cost P
    (default: the LQR Riccati matrix of Q, R)."""
    system = check_lti(system)
    N, Q, R, P = check_weights(system, N, Q, R, P)
    check_gain(system, K)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    XN = check_set(terminal_set, "terminal_set", system.nx)
    nx = system.nx
    T = np.vstack([np.eye(nx), -np.eye(nx)])
    A, B = system.A, system.B

    b = DeclarationBuilder("lipschitz_adaptive_mpc")
    x0, _ = b.initial_state(nx)
    c = b.parameter("d_offsets", np.tile(np.ones(2 * nx), N))
    boxes = [ParametricSupport(b, T, c[k * 2 * nx:(k + 1) * 2 * nx], f"d{k}") for k in range(N)]
    vs, Ms, xhat, D = policy_prediction(b, A, B, x0, N)  # xhat: the prediction without d

    def rows(H, h, nominal, coeff):
        """H (nominal + Σ_j C_j d_j) <= h for all d_j in box_j: H nominal + Σ_j h_box_j(C_j' H_r) <= h."""
        H = np.asarray(H, float)
        for r, s in opposite_pairs(H):
            up = dn = ca.mtimes(ca.DM(H[r:r + 1]), nominal)
            dn = -dn
            for j, Cj in coeff:
                hu, hd = boxes[j].pair(ca.mtimes(ca.SX(Cj).T, ca.DM(H[r])))
                up, dn = up + hu, dn + hd
            b.leq(up - h[r], 0.0)
            if s is not None:
                b.leq(dn - h[s], 0.0)

    b.leq(X.A @ x0, X.b)
    for k in range(1, N + 1):  # H_x x_{k|t} <= h_x, k = t+1..t+N
        rows(X.A, X.b, xhat[k], [(j, D(k, j)) for j in range(k)])
    rows(XN.A, XN.b, xhat[N], [(j, D(N, j)) for j in range(N)])
    b.leq(U.A @ vs[0], U.b)
    for k in range(1, N):
        rows(U.A, U.b, vs[k], [(j, Ms[(k, j)]) for j in range(k)])

    # nominal (5.14): x̄_{k+1} = A x̄_k + B v_k + d̄_k with d̄_k the centre of box k
    centres = [box.center for box in boxes]
    xbar = [x0]
    for k in range(N):
        xbar.append(ca.mtimes(ca.DM(A), xbar[-1]) + ca.mtimes(ca.DM(B), vs[k]) + centres[k])
    duals = [d for box in boxes for d in box.duals]
    policy_cost_and_outputs(b, xbar, vs, Ms, Q, R, P, duals, regularization)
    return b.build({"formulation": "robust adaptive MPC with Lipschitz uncertainty (5.14)", "N": N,
                    "uncertainty_sets": "per-stage boxes (5.11)-(5.12), parameter d_offsets",
                    "terminal_set": "(5.13) fixed per declaration", "regularization": regularization,
                    "dual_blocks": len(duals)}, policy_blocks=sorted(Ms))
