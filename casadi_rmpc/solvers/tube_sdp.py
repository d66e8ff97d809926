"""An ellipsoidal tube and its feedback designed by an SDP, then certified by our own check.

The LMIs (as in ampyc's ``RMPC.compute_tightening``, with E = P^-1, Y = K E):

    [ρ² E, (AE + BY)'; AE + BY, E] ⪰ 0        contraction: (A + BK)' P (A + BK) ⪯ ρ² P
    [c_i², h_i'E; E h_i, E] ⪰ 0               c_i >= ||P^{-1/2} h_i||  (rows h_i of X)
    [d_j², g_j'Y; Y'g_j, E] ⪰ 0               d_j >= ||P^{-1/2} K' g_j|| (rows g_j of U)
    [w̄², w_v'; w_v, E] ⪰ 0                    w̄ >= ||P^{1/2} w_v|| (vertices w_v of W)

minimizing a weighted sum of the squared tightenings. Then {e : ||e||_P <= δ}, δ = w̄ / (1 - ρ),
is robust positively invariant for e⁺ = (A + BK) e + w, and c_i δ, d_j δ tighten X and U.

The solver's status and its ρ, δ are never taken as the certificate: from the returned P and K
we compute the contraction factor ρ_c = sqrt(λ_max(P^{-1/2} A_K' P A_K P^{-1/2})) and w̄ =
max_v ||P^{1/2} w_v|| ourselves, and δ = w̄ / (1 - ρ_c): that tube is RPI by construction (up to
round-off, checked again by sampling its boundary with every vertex of W). An SDP that reports
inaccurate is certified the same way and says so; one whose ρ_c >= 1 is refused
(NoEllipsoidError). ampyc's own tube, certified by the same check, contracts slower than its ρ.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidArgumentError, NoEllipsoidError
from ..sets import as_polytope
from .sdp import cvxpy, default_sdp_solver, solve_sdp

__all__ = ["EllipsoidalTube", "ellipsoidal_tube", "certify_tube"]


@dataclass
class EllipsoidalTube:
    """P, K of the tube, its certified contraction ``rho``, ``w_bar`` and ``delta``, and the
    tightenings of the rows of X (``state``) and U (``input``) for the full tube δ."""

    P: np.ndarray
    K: np.ndarray
    rho: float
    w_bar: float
    delta: float
    state: np.ndarray
    input: np.ndarray
    certificate: dict = field(default_factory=dict)


def certify_tube(system, P, K, W, X, U, *, rho_design: float | None = None, samples: int = 2000,
                 seed: int = 0, A_vertices=None, B_vertices=None) -> EllipsoidalTube:
    """The tube of P, K certified as the module docstring says (whoever designed P and K).
    ``A_vertices``: the vertices of a polytopic differential inclusion of a nonlinear model (its
    Jacobians ∂f/∂x over X lie in their hull, B = ∂f/∂u constant), default [A]: the contraction is
    then the worst over the vertices, which bounds it for every pair of trajectories in X.
    ``B_vertices``: with an input Jacobian that varies too, one B per A vertex (the pairs
    (A_i, B_i) span the inclusion)."""
    P = np.asarray(P, float)
    K = np.atleast_2d(np.asarray(K, float))
    W, X, U = as_polytope(W, "W"), as_polytope(X, "X"), as_polytope(U, "U")
    if not np.allclose(P, P.T) or np.min(np.linalg.eigvalsh(P)) <= 0:
        raise NoEllipsoidError("the tube's P is not symmetric positive definite")
    Pinv = np.linalg.inv(P)
    L = np.linalg.cholesky(Pinv)  # Pinv = L L'
    AKs = [np.asarray(A, float) + np.asarray(B, float) @ K for A, B in _pairs(system, A_vertices, B_vertices)]
    rho = max(float(np.sqrt(max(np.max(np.linalg.eigvalsh(L.T @ AK.T @ P @ AK @ L)), 0.0))) for AK in AKs)
    if rho >= 1.0:
        raise NoEllipsoidError(f"the tube does not contract: ρ = {rho:.6f} >= 1")
    Wv = W.vertices
    w_bar = float(np.max(np.sqrt(np.einsum("ij,jk,ik->i", Wv, P, Wv))))
    delta = w_bar / (1.0 - rho)
    norms = lambda G: np.sqrt(np.einsum("ij,jk,ik->i", G, Pinv, G))  # noqa: E731 - ||P^-1/2 g||
    state, inp = delta * norms(X.A), delta * norms(U.A @ K)
    # independent check: points of the boundary ||e||_P = δ, every vertex of W, one step later
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(samples, system.nx))
    E = delta * (d / np.sqrt(np.einsum("ij,jk,ik->i", d, P, d))[:, None])
    worst = 0.0
    for AK in AKs:
        nxt = (E @ AK.T)[:, None, :] + Wv[None, :, :]
        worst = max(worst, float(np.max(np.sqrt(np.einsum("abj,jk,abk->ab", nxt, P, nxt)))) / delta)
    cert = {"contraction_rho": rho, "rho_design": rho_design, "w_bar": w_bar, "delta": delta,
            "contracts_at_design_rho": None if rho_design is None else bool(rho <= rho_design + 1e-6),
            "sampled_boundary_points": samples, "max_next_norm_over_delta": worst,
            "rpi_by_sampling": bool(worst <= 1.0 + 1e-9),
            "fits_in_X_U": bool(np.all(state < X.b) and np.all(inp < U.b))}
    return EllipsoidalTube(P, K, rho, w_bar, delta, state, inp, cert)


def _pairs(system, A_vertices, B_vertices):
    As = list(A_vertices) if A_vertices is not None else [system.A]
    Bs = list(B_vertices) if B_vertices is not None else [system.B] * len(As)
    if len(Bs) != len(As):
        raise InvalidArgumentError(f"{len(Bs)} input Jacobians for {len(As)} state Jacobians: one B per A vertex")
    return list(zip(As, Bs))


def ellipsoidal_tube(system, W, X, U, rho: float = 0.9, *, state_weight: float = 50.0,
                     solver: str | None = None, A_vertices=None, B_vertices=None) -> EllipsoidalTube:
    """Design P, K by the SDP of the module docstring at contraction ``rho`` (ampyc's objective:
    ``state_weight`` x the state tightenings plus the input ones plus (rows) x w̄²), then certify.
    ``A_vertices``: a polytopic differential inclusion of a nonlinear model (one contraction LMI
    per vertex: incremental stability, Bayer et al. 2013), default [A]."""
    rho = float(rho)
    if not 0.0 < rho < 1.0:
        raise InvalidArgumentError(f"rho = {rho}: the contraction factor must lie in (0, 1)")
    cp = cvxpy()
    W, X, U = as_polytope(W, "W"), as_polytope(X, "X"), as_polytope(U, "U")
    n, m = system.nx, system.nu
    E = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    cx, cu, wb = cp.Variable(X.n_constraints), cp.Variable(U.n_constraints), cp.Variable()
    cons = [E >> np.eye(n)]
    for Ai, Bi in _pairs(system, A_vertices, B_vertices):
        M = np.asarray(Ai, float) @ E + np.asarray(Bi, float) @ Y
        cons.append(cp.bmat([[rho ** 2 * E, M.T], [M, E]]) >> 0)
    for i, h in enumerate(X.A):
        cons.append(cp.bmat([[cp.reshape(cx[i], (1, 1), order="C"), h.reshape(1, -1) @ E], [E @ h.reshape(-1, 1), E]]) >> 0)
    for j, g in enumerate(U.A):
        cons.append(cp.bmat([[cp.reshape(cu[j], (1, 1), order="C"), g.reshape(1, -1) @ Y],
                             [Y.T @ g.reshape(-1, 1), E]]) >> 0)
    for w in W.vertices:
        cons.append(cp.bmat([[cp.reshape(wb, (1, 1), order="C"), w.reshape(1, -1)], [w.reshape(-1, 1), E]]) >> 0)
    objective = cp.Minimize((state_weight * cp.sum(cx) + cp.sum(cu) + (X.n_constraints + U.n_constraints) * wb)
                            / (2.0 * (1.0 - rho)))
    res = solve_sdp(cp.Problem(objective, cons), solver or default_sdp_solver())
    if E.value is None or Y.value is None:
        raise NoEllipsoidError(f"the tube SDP gave no solution ({res.raw_status})")
    P = np.linalg.inv(E.value)
    tube = certify_tube(system, 0.5 * (P + P.T), Y.value @ P, W, X, U, rho_design=rho, A_vertices=A_vertices,
                        B_vertices=B_vertices)
    tube.certificate.update(sdp_status=str(res.status), sdp_solver=res.solver, sdp_time_s=res.time_s)
    return tube
