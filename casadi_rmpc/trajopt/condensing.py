"""The Gauss-Newton QP of a multiple-shooting NLP at a guess z̄, condensed onto its free variables.

Shared by the real-time iterations of an NMPC (``rti.RTIScheme``: x_0 is measured) and of a
moving-horizon estimator (``mhe_rti.MHERTISolver``: x_0 is free, held back by the arrival cost).
With the stage variables q_k (the inputs u_k, or the process noise w_k), the extra variables e
(and x_0 itself when it is free), and the dynamics rows g_k = x_{k+1} - F(x_k, q_k) = 0, the
linearized dynamics Δx_{k+1} = A_k Δx_k + B_k Δq_k - g_k(z̄) give every Δz affinely:
Δz = T q + t + S δ_0, δ_0 = x_meas - x̄_0 (no columns when x_0 is free). Then

    min ½ q'(T'∇²f T + ρI) q + (g_0 + G δ_0)'q
    s.t. lbA - A_δ δ_0 <= A q <= ubA - A_δ δ_0,  lbq <= q <= ubq,

with g_0 = T'(∇f + ∇²f t), G = T'∇²f S; A holds the bounds of x_1..x_N that have a finite side
and every row of g that is neither a dynamics row nor ``pinned``. ∇²f is the cost's exact
Hessian without the constraints' curvature (Gauss-Newton for quadratic costs).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["condense", "PIECES", "kkt_function", "flatten", "unflatten"]

#: the pieces of the condensed QP, in the order their nonzeros are flattened
PIECES = ("H", "g0", "G", "A", "lbA", "ubA", "A_delta", "lbq", "ubq", "T", "t", "S")


def condense(d, x_index, stage_index, extra_index, dynamics_rows, pinned_rows=(), *, free_initial: bool = False,
             regularization: float = 1e-8, symbolic=ca.SX):
    """The condensed QP's pieces (``PIECES``), the number of rows m and of variables nq, and the
    symbols (z, p) they are expressions of. ``x_index`` (N+1 rows) and ``stage_index`` (N rows)
    are the positions of x_k and q_k in z; q = (q_0..q_{N-1}, extra, x_0 if ``free_initial``).

    ``symbolic``: ``ca.SX`` (the declaration's own symbols: every product expanded to scalar
    operations, straight-line C that is fast and long) or ``ca.MX`` (new symbols; the NLP's
    derivatives are one SX function called once, the recursion and the products T'∇²f T are
    matrix operations, which CasADi generates as loops: a fraction of the code, for a
    microcontroller's flash)."""
    x_index, stage_index = np.asarray(x_index, int), np.asarray(stage_index, int)
    N, nx = stage_index.shape[0], x_index.shape[1]
    nu = stage_index.shape[1]
    q_idx = np.concatenate([stage_index.ravel(), np.asarray(extra_index, int)]
                           + ([x_index[0]] if free_initial else [])).astype(int)
    nq = len(q_idx)
    dyn = np.asarray(dynamics_rows, int)
    fixed = set(np.asarray(pinned_rows, int).tolist()) | set(dyn.tolist())
    other = np.array([i for i in range(d.n_g) if i not in fixed], int)
    derivatives = [ca.jacobian(d.g[dyn.tolist()], d.z), d.g[dyn.tolist()], ca.hessian(d.f, d.z)[0],
                   ca.gradient(d.f, d.z)]
    if len(other):
        derivatives += [ca.jacobian(d.g[other.tolist()], d.z), d.g[other.tolist()]]
    X = symbolic
    if X is ca.SX:
        z, p = d.z, d.p
    else:
        z, p = ca.MX.sym("z_bar", d.n_z), ca.MX.sym("p", d.n_p)
        derivatives = ca.Function("condensing_derivatives", [d.z, d.p], derivatives)(z, p)
    J_dyn, g_dyn, Hf, grad = derivatives[:4]
    nd = 0 if free_initial else nx  # the columns of S: δ_0 when x_0 is measured
    # Δz by blocks of z's rows (assembled once, in z's order): the q variables are q, x_0 is δ_0
    # (or q's own part), x_{k+1} follows the recursion, any other variable does not move
    blocks = []  # (indices in z, T rows, t rows, S rows)
    position = {int(zi): j for j, zi in enumerate(q_idx)}

    def selector(idx):
        E = np.zeros((len(idx), nq))
        for r, zi in enumerate(idx):
            E[r, position[int(zi)]] = 1.0
        return X(ca.DM(ca.sparsify(ca.DM(E))))

    q_only = [int(zi) for zi in q_idx if int(zi) not in set(x_index[0].tolist())]
    blocks.append((q_only, selector(q_only), X(len(q_only), 1), X(len(q_only), nd)))
    Tk = selector(x_index[0]) if free_initial else X(nx, nq)
    tk, Sk = X(nx, 1), (X(nx, 0) if free_initial else X.eye(nx))
    blocks.append((x_index[0].tolist(), Tk, tk, Sk))
    for k in range(N):
        rows = list(range(k * nx, (k + 1) * nx))
        A = -J_dyn[rows, x_index[k].tolist()]
        B = -J_dyn[rows, stage_index[k].tolist()]
        Bq = ca.horzcat(X(nx, k * nu), B, X(nx, nq - (k + 1) * nu))
        Tk = ca.mtimes(A, Tk) + Bq
        tk = ca.mtimes(A, tk) - g_dyn[rows]
        Sk = ca.mtimes(A, Sk)
        blocks.append((x_index[k + 1].tolist(), Tk, tk, Sk))
    covered = [i for b in blocks for i in b[0]]
    rest = sorted(set(range(d.n_z)) - set(covered))
    blocks.append((rest, X(len(rest), nq), X(len(rest), 1), X(len(rest), nd)))
    order = np.argsort(np.concatenate([np.asarray(b[0], int) for b in blocks])).tolist()
    T, t, S = (ca.vertcat(*[b[i] for b in blocks])[order, :] for i in (1, 2, 3))
    TH = ca.mtimes(T.T, Hf)
    H = ca.mtimes(TH, T) + regularization * X.eye(nq)
    g0 = ca.mtimes(T.T, grad) + ca.mtimes(TH, t)
    G = ca.mtimes(TH, S)
    # inequality rows: state bounds x_1..x_N with a finite side, then the other rows of g
    sel = [int(x_index[k][i]) for k in range(1, N + 1) for i in range(nx)
           if np.isfinite(d.lbz[x_index[k][i]]) or np.isfinite(d.ubz[x_index[k][i]])]
    A_rows, lo_rows, hi_rows, Ad_rows = [], [], [], []
    if sel:
        A_rows.append(T[sel, :])
        lo_rows.append(d.lbz[sel] - z[sel] - t[sel])
        hi_rows.append(d.ubz[sel] - z[sel] - t[sel])
        Ad_rows.append(S[sel, :])
    if len(other):
        J_o, g_o = derivatives[4:6]
        A_rows.append(ca.mtimes(J_o, T))
        off = g_o + ca.mtimes(J_o, t)
        lo_rows.append(d.lbg[other] - off)
        hi_rows.append(d.ubg[other] - off)
        Ad_rows.append(ca.mtimes(J_o, S))
    m = sum(r.shape[0] for r in A_rows)
    pieces = {"H": H, "g0": g0, "G": G,
              "A": ca.vertcat(*A_rows) if A_rows else X(0, nq),
              "lbA": ca.vertcat(*lo_rows) if lo_rows else X(0, 1),
              "ubA": ca.vertcat(*hi_rows) if hi_rows else X(0, 1),
              "A_delta": ca.vertcat(*Ad_rows) if Ad_rows else X(0, nd),
              "lbq": d.lbz[q_idx] - z[q_idx.tolist()], "ubq": d.ubz[q_idx] - z[q_idx.tolist()],
              "T": T, "t": t, "S": S}
    return pieces, m, nq, (z, p)


def kkt_function(d, pieces, m: int, nq: int, name: str) -> ca.Function:
    """(z, p, λ_A, λ_q) -> (primal, dual): the NLP's largest constraint violation at z (the
    dynamics gaps included) and the stationarity of its reduced Lagrangian,
    ‖T'∇f + (A T)'λ_A + λ_q‖∞, with the QP's multipliers as estimates."""
    lam_a, lam_q = ca.SX.sym("lam_a", m), ca.SX.sym("lam_q", nq)
    stat = ca.mtimes(pieces["T"].T, ca.gradient(d.f, d.z)) + lam_q
    if m:
        stat += ca.mtimes(pieces["A"].T, lam_a)
    viol = ca.vertcat(ca.fmax(d.lbg - d.g, 0), ca.fmax(d.g - d.ubg, 0), ca.fmax(d.lbz - d.z, 0),
                      ca.fmax(d.z - d.ubz, 0))
    primal = ca.mmax(ca.vertcat(viol, ca.DM(0)))
    dual = ca.mmax(ca.vertcat(ca.fabs(stat), ca.DM(0)))
    return ca.Function(name, [d.z, d.p, lam_a, lam_q], [primal, dual], ["z", "p", "lam_a", "lam_q"],
                       ["primal", "dual"])


def flatten(pieces: dict, sparsity: dict | None = None):
    """(every piece's nonzeros in one column, each piece's sparsity): the data vector a
    preparation hands to the feedback. ``sparsity``: lay the pieces out on these patterns (an MX
    condensing's pieces on the SX one's, so that both fill the same data vector)."""
    if sparsity is not None:
        pieces = {k: ca.project(v, sparsity[k]) for k, v in pieces.items()}
    cols = [v.nz[:] if isinstance(v, ca.MX) else ca.vertcat(*v.nonzeros()) for v in pieces.values() if v.nnz()]
    kind = type(next(iter(pieces.values())))
    return (ca.vertcat(*cols) if cols else kind(0, 1)), {k: v.sparsity() for k, v in pieces.items()}


def unflatten(data: ca.MX, sparsity: dict) -> dict:
    """The pieces back from ``flatten``'s data vector (MX, in the feedback)."""
    out, start = {}, 0
    for name, sp in sparsity.items():
        n = sp.nnz()
        out[name] = ca.MX(sp, data[start:start + n]) if n else ca.MX(sp.size1(), sp.size2())
        start += n
    return out
