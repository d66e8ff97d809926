"""Baseline: polytopic (homothetic, vertex-control) tube MPC for LPV systems, after [15, §5].

The text compares its controllers (E06, E09) with the tube MPC of Langson et al. [15, §5] using
the code of [88], of which it fixes only the tube cross-section Z (the minimal RPI set under a
given gain) and the terminal set X_f = X_N of (3.5). We implement the parametric-uncertainty
tube of that family (the choices are recorded in ``info``):

* tube X_0 = {x_t}, X_k = z_k ⊕ α_k Z (k = 1..N), α_k >= 0, with one control u_k^j per vertex
  z_k + α_k v_j of X_k (and u_0 at x_t); inside X_k the convex combination of the vertex
  controls with the weights of the state is applied (u_0 at the current state);
* containment, for every vertex j, every model vertex (A_l, B_l) and all w ∈ W:
  A_l (z_k + α_k v_j) + B_l u_k^j + w ∈ z_{k+1} ⊕ α_{k+1} Z, i.e. row-wise with Z = {H_Z z <= h_Z}
  H_Z (A_l (z_k + α_k v_j) + B_l u_k^j - z_{k+1}) + h_W(H_Z) <= α_{k+1} h_Z;
* X_k ⊆ X: H_X z_k + α_k h_Z(H_X) <= h_X; u_k^j ∈ U; X_N ⊆ X_f: H_f z_N + α_N h_Z(H_f) <= h_f;
* cost: Σ_k z_k' Q z_k + ū_k' R ū_k (ū_k the mean vertex control) + z_N' P z_N, plus a small
  ε (α_k² + ||u_k^j - ū_k||²) so that the QP is strictly convex.

Starting the tube at the measured state loses nothing: if x_t lies in some z_0 ⊕ α_0 Z, the
convex combination of that tube's vertex controls is a feasible u_0 for the point tube. As the
text notes (E06 footnote), this MPC has no recursive-feasibility guarantee in general.
The QP grows with |vertices(Z)| x |model vertices| x |facets(Z)| rows per stage — the cost the
text's comparison is about.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .._validate import as_positive_int, as_psd
from ..errors import InvalidArgumentError
from ..systems import LPVSystem
from ._common import check_set
from .declaration import Declaration, DeclarationBuilder, quad

__all__ = ["polytopic_tube_mpc"]


def polytopic_tube_mpc(system: LPVSystem, W, X, U, *, Z, N: int, Q, R, P, terminal_set,
                       regularization: float = 1e-4) -> Declaration:
    """Declare the tube MPC of [15, §5] (see the module docstring) for horizon N."""
    if not isinstance(system, LPVSystem):
        raise InvalidArgumentError(f"system must be an LPVSystem; got {type(system).__name__}")
    N = as_positive_int(N, "N")
    nx, nu = system.nx, system.nu
    Q, R, P = as_psd(Q, "Q", nx), as_psd(R, "R", nu), as_psd(P, "P", nx)
    Z = check_set(Z, "Z", nx)
    W = check_set(W, "W", nx)
    X, U = check_set(X, "X", nx), check_set(U, "U", nu)
    Xf = check_set(terminal_set, "terminal_set", nx)
    if not Z.contains(np.zeros(nx)):
        raise InvalidArgumentError("the tube cross-section Z must contain the origin")
    HZ, hZ = Z.A, Z.b
    V = Z.vertices
    hW = W.support(HZ)
    pairs = system.vertex_pairs

    b = DeclarationBuilder(f"polytopic_tube_N{N}")
    x0, _ = b.initial_state(nx)
    hf = b.parameter("terminal_offsets", Xf.b)
    u0 = b.variable("u_0", nu)
    zs = [None] + [b.variable(f"z_{k}", nx) for k in range(1, N + 1)]
    alphas = [None] + [b.variable(f"alpha_{k}", 1, lb=0.0) for k in range(1, N + 1)]
    uv = [None] + [[b.variable(f"u_{k}_{j}", nu) for j in range(len(V))] for k in range(1, N)]

    b.leq(X.A @ x0, X.b)
    b.leq(U.A @ u0, U.b)
    for A, B in pairs:  # X_0 = {x_t} maps into X_1
        b.leq(ca.DM(HZ) @ (ca.DM(A) @ x0 + ca.DM(B) @ u0 - zs[1]) - alphas[1] * ca.DM(hZ), -hW)
    hZ_X, hZ_f = Z.support(X.A), Z.support(Xf.A)
    for k in range(1, N):
        b.leq(ca.DM(X.A) @ zs[k] + alphas[k] * ca.DM(hZ_X), X.b)
        for j, v in enumerate(V):
            b.leq(ca.DM(U.A) @ uv[k][j], U.b)
            vertex = zs[k] + alphas[k] * ca.DM(v)
            for A, B in pairs:
                b.leq(ca.DM(HZ) @ (ca.DM(A) @ vertex + ca.DM(B) @ uv[k][j] - zs[k + 1]) - alphas[k + 1] * ca.DM(hZ), -hW)
    b.leq(ca.DM(Xf.A) @ zs[N] + alphas[N] * ca.DM(hZ_f) - hf, 0.0)

    b.cost += quad(x0, Q) + quad(u0, R)
    for k in range(1, N):
        ubar = sum(uv[k]) / len(V)
        b.cost += quad(zs[k], Q) + quad(ubar, R)
        b.cost += regularization * sum(ca.sumsqr(u - ubar) for u in uv[k])
    b.cost += quad(zs[N], P)
    b.cost += regularization * sum(ca.sumsqr(a) for a in alphas[1:])
    b.outputs["u0"] = u0
    b.outputs["z"] = ca.vertcat(*zs[1:])
    b.outputs["alpha"] = ca.vertcat(*alphas[1:])
    # vertex controls u_k^j, k = 1..N-1 (outer), j over the vertices of Z (inner)
    b.outputs["u_vertices"] = ca.vertcat(*[u for k in range(1, N) for u in uv[k]]) if N > 1 else ca.SX(0, 1)
    return b.build({"formulation": "polytopic vertex-control tube MPC after [15, §5] (baseline)", "N": N,
                    "tube": "X_0 = {x_t}, X_k = z_k ⊕ α_k Z", "Z_vertices": len(V), "Z_facets": len(hZ),
                    "model_vertices": len(pairs), "terminal_set": "given (X_N of (3.5))",
                    "cost": "nominal cost on (z_k, mean vertex control), ε-regularized"})
