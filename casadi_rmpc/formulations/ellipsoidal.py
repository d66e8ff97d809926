"""Baselines with ellipsoidal invariant sets (LMIs, solved with cvxpy: the ``sdp`` extra).

Declarations only (``casadi_rmpc.solvers.lmi`` solves them):

* :func:`kothare_lmi` — the robust MPC of [71] in the form (2.42)-(2.46): at every state x_t,
  min γ over (γ, Y, Q ≻ 0) s.t. (2.44a) cost bound, (2.44b) ||x⁺||_2 <= x_max, (2.44c)
  ||u||_2 <= u_max, (2.44d) x_t ∈ E, for every joint vertex (Ā + Δ_A^(i), B̄ + Δ_B^(i)) of (2.41);
  policy (2.45) u = Y Q^{-1} x_t; invariant ellipsoid (2.46) {z : z' γ Q^{-1} z <= γ} =
  {z : z' Q^{-1} z <= 1}. The SDP is declared once with x_t as a cvxpy Parameter.
* :func:`ellipsoidal_rpi_lmi` — the LMI ellipsoidal terminal set used as the ROA of [19]
  (Remark 2.7), in the standard form the text alludes to: E = {x : x' Q^{-1} x <= 1} with
  u = Y Q^{-1} x robustly invariant for every model vertex and every disturbance vertex by the
  S-procedure with contraction parameter α,
      [[1 - α, 0, w'], [0, α Q, (A_i Q + B_i Y)'], [w, A_i Q + B_i Y, Q]] ⪰ 0,
  inside the box state constraints (h_r' Q h_r <= b_r²) and input constraints, maximizing
  log det Q; α is found by a logarithmic search (the text: "a logarithmic search required for
  optimizing a parameter (denoted by α in [19])"). [19]'s own internals are not given.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._optional import require
from .._validate import as_psd
from ..errors import InvalidArgumentError
from ..systems import LPVSystem
from ._common import check_set

__all__ = ["SDPDeclaration", "kothare_lmi", "ellipsoidal_rpi_lmi"]


def cvxpy():
    return require("cvxpy", "sdp", "the LMI baselines")


@dataclass(frozen=True, eq=False)
class SDPDeclaration:
    """An SDP declared once in cvxpy: the problem, its Parameters (set before each solve) and
    the Variables a solver reads back. Solved by ``casadi_rmpc.solvers.lmi``."""

    problem: object
    parameters: dict
    variables: dict
    info: dict = field(default_factory=dict)


def kothare_lmi(system: LPVSystem, *, Q, R, x_max: float, u_max: float) -> SDPDeclaration:
    """The SDP (2.44) of [71] with x_t as a Parameter ``x``; variables ``gamma``, ``Q``, ``Y``."""
    if not isinstance(system, LPVSystem):
        raise InvalidArgumentError(f"system must be an LPVSystem; got {type(system).__name__}")
    if not (x_max > 0 and u_max > 0):
        raise InvalidArgumentError("x_max and u_max must be positive")
    cp = cvxpy()
    n, m = system.nx, system.nu
    Qs, R = as_psd(Q, "Q", n), as_psd(R, "R", m)
    Qh, Rh = np.real(_sqrtm(Qs)), np.real(_sqrtm(R))
    x = cp.Parameter(n)
    g = cp.Variable()
    Qv = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    cons = []
    for A, B in system.vertex_pairs:  # (2.41): all joint vertices
        AQ = A @ Qv + B @ Y
        cons.append(cp.bmat([[Qv, AQ.T, Qv @ Qh, Y.T @ Rh],
                             [AQ, Qv, np.zeros((n, n)), np.zeros((n, m))],
                             [Qh @ Qv, np.zeros((n, n)), g * np.eye(n), np.zeros((n, m))],
                             [Rh @ Y, np.zeros((m, n)), np.zeros((m, n)), g * np.eye(m)]]) >> 0)  # (2.44a)
        cons.append(cp.bmat([[Qv, AQ.T], [AQ, x_max ** 2 * np.eye(n)]]) >> 0)  # (2.44b)
    cons.append(cp.bmat([[u_max ** 2 * np.eye(m), Y], [Y.T, Qv]]) >> 0)  # (2.44c)
    xcol = cp.reshape(x, (n, 1), order="F")
    cons.append(cp.bmat([[np.ones((1, 1)), xcol.T], [xcol, Qv]]) >> 0)  # (2.44d)
    return SDPDeclaration(cp.Problem(cp.Minimize(g), cons), {"x": x}, {"gamma": g, "Q": Qv, "Y": Y},
                          {"x_max": x_max, "u_max": u_max, "vertices": len(system.vertex_pairs),
                           "formulation": "[71] as (2.42)-(2.46)"})


def ellipsoidal_rpi_lmi(system: LPVSystem, W, X, U) -> SDPDeclaration:
    """max log det Q s.t. the S-procedure LMIs for every model and disturbance vertex, with the
    contraction α as a Parameter ``alpha``; variables ``Q``, ``Y`` (u = Y Q^{-1} x)."""
    if not isinstance(system, LPVSystem):
        raise InvalidArgumentError(f"system must be an LPVSystem; got {type(system).__name__}")
    cp = cvxpy()
    W = check_set(W, "W", system.nx)
    X, U = check_set(X, "X", system.nx), check_set(U, "U", system.nu)
    n, m = system.nx, system.nu
    alpha = cp.Parameter(nonneg=True)
    Q = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    cons = [Q >> 1e-9 * np.eye(n)]
    for A, B in system.vertex_pairs:
        AQ = A @ Q + B @ Y
        for w in W.vertices:
            wc = w.reshape(n, 1)
            cons.append(cp.bmat([[cp.reshape(1 - alpha, (1, 1), order="F"), np.zeros((1, n)), wc.T],
                                 [np.zeros((n, 1)), alpha * Q, AQ.T],
                                 [wc, AQ, Q]]) >> 0)
    for h, bnd in zip(X.A, X.b):
        cons.append(h @ Q @ h <= bnd ** 2)
    for h, bnd in zip(U.A, U.b):  # (h' K x)² <= b² on E  ⇔  [[b², h'Y], [Y'h, Q]] ⪰ 0
        hY = cp.reshape(h @ Y, (1, n), order="F")
        cons.append(cp.bmat([[np.full((1, 1), bnd ** 2), hY], [hY.T, Q]]) >> 0)
    return SDPDeclaration(cp.Problem(cp.Maximize(cp.log_det(Q)), cons), {"alpha": alpha}, {"Q": Q, "Y": Y},
                          {"formulation": "LMI ellipsoidal RPI set with contraction α (Remark 2.7, [19])"})


def _sqrtm(M):
    w, V = np.linalg.eigh(M)
    return V @ np.diag(np.sqrt(np.maximum(w, 0))) @ V.T
