"""Invariant and reachability sets of Definitions 2.1-2.9 for LTI and LPV-vertex models.

Every iterative method has an iteration cap and returns an :class:`InvariantSetResult` with a
convergence flag, the iteration count and the verdict of the independent invariance check
:func:`is_robust_invariant`. Convergence is decided by set equality (containment both ways), never
by object identity. A result that was not verified invariant is never labelled invariant.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .._validate import as_matrix, as_positive_int
from ..errors import ComputationTooLargeError, DimensionError, EmptySetError, InvalidArgumentError, UnstableSystemError
from ..systems import spectral_radius
from ._lp import support_lp
from ._symmetry import twins
from .polytope import (
    TOL,
    VERTEX_MAX_DIM,
    VERTEX_METHODS_MAX_DIM,
    Polytope,
    as_bounded_polytope,
    as_polytope,
    convex_hull,
)

__all__ = [
    "InvariantSetResult",
    "pre",
    "succ",
    "maximal_positive_invariant",
    "maximal_robust_positive_invariant",
    "minimal_rpi_outer",
    "MRPI_RELATIVE_EPSILON",
    "minimal_rpi_lpv",
    "rpi_in_template",
    "RPI_MARGIN",
    "robust_controllable_sets",
    "controllable_sets",
    "is_robust_invariant",
    "state_input_constraint_set",
    "disturbance_reachable_sets",
    "disturbance_support",
]


@dataclass
class InvariantSetResult:
    """An invariant-set computation and its certificate."""

    set: Polytope
    converged: bool
    iterations: int
    is_invariant: bool
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Plain-JSON form of the result (the set as H-representation)."""
        return {**self.set.to_dict(), "iterations": self.iterations, "converged": self.converged,
                "verified_invariant": self.is_invariant, **self.info}


# --------------------------------------------------------------------------- inputs
def _closed_loop_matrices(system, K) -> list[np.ndarray]:
    """A_j + B_j K over the model's vertex pairs (one matrix for LTI), validated."""
    if not hasattr(system, "closed_loop_vertices"):
        raise InvalidArgumentError(f"system must be an LTISystem or LPVSystem; got {type(system).__name__}")
    K = as_matrix(K, "K", rows=system.nu, cols=system.nx)
    return system.closed_loop_vertices(K)


def _check_stable(mats: list[np.ndarray]) -> None:
    for j, M in enumerate(mats):
        rho = spectral_radius(M)
        if rho >= 1.0:
            where = "A + B K" if len(mats) == 1 else f"closed-loop vertex {j} (A_m + B_m K)"
            raise UnstableSystemError(
                f"K: {where} has spectral radius {rho:.4g} >= 1; an invariant set is not defined "
                "for an unstable closed loop (Assumption 3.1)")


def _disturbance(W, nx: int) -> Polytope | None:
    return None if W is None else as_bounded_polytope(W, "W", nx)


def state_input_constraint_set(system, K, X, U=None) -> Polytope:
    """{x in X : K x in U}: the constraint set of the autonomous closed loop u = K x."""
    X = as_polytope(X, "X")
    if U is None:
        return X
    U = as_polytope(U, "U")
    if U.dim != system.nu:
        raise DimensionError(f"U has dimension {U.dim}; expected nu = {system.nu}")
    K = as_matrix(K, "K", rows=system.nu, cols=system.nx)
    return X.intersect(U.preimage(K))


# --------------------------------------------------------------------------- one-step operators
def _pre(S: Polytope, mats: list[np.ndarray], W: Polytope | None) -> Polytope:
    hW = W.support(S.A) if W is not None else np.zeros(S.n_constraints)
    A = np.vstack([S.A @ M for M in mats])
    b = np.concatenate([S.b - hW for _ in mats])
    return Polytope(A, b)


def pre(S, system, K, W=None) -> Polytope:
    """Robust precursor set (2.1): {x : (A_j + B_j K) x + w in S, for all w in W, all j}."""
    mats = _closed_loop_matrices(system, K)
    S = as_polytope(S, "S")
    return _pre(S, mats, _disturbance(W, system.nx)).remove_redundancy()


def succ(S, system, K, W=None) -> Polytope:
    """Robust successor set (Def. 2.9): (A + B K) S ⊕ W.

    For an LPV model the successor set is a union over the uncertainty; its convex hull,
    conv(∪_j (A_j + B_j K) S) ⊕ W, is returned (the smallest convex outer approximation).
    """
    mats = _closed_loop_matrices(system, K)
    S = as_polytope(S, "S")
    W = _disturbance(W, system.nx)
    image = convex_hull(*[S.affine_map(M) for M in mats]) if len(mats) > 1 else S.affine_map(mats[0])
    return image if W is None else image.minkowski_sum(W)


# --------------------------------------------------------------------------- certificates
#: the tolerance of the invariance and containment verdicts returned with a set: the LP decisions
#: that build a set work at ``TOL`` (1e-9) per row, and a 12-state set's rows can leave it outside X
#: by that much (seen: 1.02e-9 on the chain's maximal PI set)
VERIFY_TOL = 1e-7


def is_robust_invariant(S, system, *, K=None, W=None, X=None, U=None, tol: float = VERIFY_TOL) -> bool:
    """Independent check of Definitions 2.1/2.4 (and (3.5) for LPV) by LP containment.

    For each facet H_i x <= h_i of S and each closed-loop vertex M_j, solves
    max_{x in S} H_i M_j x by an LP on S's own H-representation and checks
    that value + h_W(H_i) <= h_i. Optionally also S ⊆ X and K S ⊆ U.
    """
    S = as_polytope(S, "S")
    K = np.zeros((system.nu, system.nx)) if K is None else K
    mats = _closed_loop_matrices(system, K)
    W = _disturbance(W, system.nx)
    if S.is_empty:
        return True
    for i in range(S.n_constraints):
        Hi, hi = S.A[i], S.b[i]
        hw = 0.0 if W is None else support_lp(W.A, W.b, Hi)
        for M in mats:
            if support_lp(S.A, S.b, M.T @ Hi) + hw > hi + tol:
                return False
    if X is not None and not S.issubset(as_polytope(X, "X"), tol):
        return False
    if U is not None:
        U = as_polytope(U, "U")
        Kmat = as_matrix(K, "K", rows=system.nu, cols=system.nx)
        if not all(support_lp(S.A, S.b, Kmat.T @ U.A[i]) <= U.b[i] + tol for i in range(U.n_constraints)):
            return False
    return True


def _invariant_by_vertices(S: Polytope, mats, W, tol: float = VERIFY_TOL) -> bool:
    """Containment certificate, independent of the iteration that produced S. In the plane by
    vertices: M_j v + w ∈ S for every vertex v of S, every closed-loop vertex matrix M_j and every
    vertex w of W (exact for convex sets). Above it by LPs on S's own rows:
    max_{x ∈ S} H_i M_j x + h_W(H_i) <= h_i for every row i and every M_j (warm-started batches),
    so no vertex is enumerated. ``is_robust_invariant`` is the same LP check for callers and tests."""
    if S.is_empty:
        return True
    if S.dim > VERTEX_METHODS_MAX_DIM and S._vertices is None:
        hW = np.zeros(S.n_constraints) if W is None else W.support(S.A)
        return all(bool(np.all(S.support(S.A @ M) + hW <= S.b + tol)) for M in mats)
    V = S.vertices
    Wv = np.zeros((1, S.dim)) if W is None else W.vertices
    for M in mats:
        succ_pts = ((V @ M.T)[:, None, :] + Wv[None, :, :]).reshape(-1, S.dim)
        if not np.all(S.contains(succ_pts, tol=tol)):
            return False
    return True


# --------------------------------------------------------------------------- maximal sets
def maximal_robust_positive_invariant(system, K, *, X, U=None, W=None, max_iter: int = 200,
                                      progress=None, allow_empty: bool = False) -> InvariantSetResult:
    """Maximal (robust) positive invariant set (Defs. 2.2, 2.5; (3.5) for LPV models).

    Iterates O_0 = {x in X : K x in U}, O_{k+1} = O_k ∩ Pre(O_k) until O_{k+1} = O_k
    (tested as O_k ⊆ O_{k+1}), at most ``max_iter`` times; ``iterations`` counts the Pre
    computations, including the last one that confirmed the fixed point. With ``W=None`` this is the
    maximal positive invariant set of the nominal closed loop.

    For an LTI closed loop A_K this is Gilbert and Tan's constraint generation (Kolmanovsky and
    Gilbert's for W): O_k = {x : H A_K^i x <= h - Σ_{j<i} h_W((A_K^j)' H'), i <= k} with
    {H x <= h} = O_0. Each new block of rows is tested by warm-started LPs against the rows kept so
    far, only the rows it does not imply are added, and the first block it implies entirely proves
    O_k = O_∞ (finite determinedness): no vertex is enumerated, and the work is polynomial in the
    state dimension. For an LPV model (3.5) the same generation branches over the vertex models,
    but only from the rows the previous block added (``_constraint_generation``).

    Raises UnstableSystemError if a closed-loop vertex is not Schur stable, and typed errors for
    empty/unbounded X or W. If no RPI subset of X exists (W too large for X, or X and {Kx ∈ U}
    without a common invariant point such as the origin) it raises EmptySetError, unless
    ``allow_empty``: then the empty set is returned with ``is_invariant=False`` and
    ``info["empty"] = True`` (an empty set is never labelled a usable invariant set).
    """
    max_iter = as_positive_int(max_iter, "max_iter")
    mats = _closed_loop_matrices(system, K)
    _check_stable(mats)
    X = as_bounded_polytope(X, "X", system.nx)  # the iteration needs a bounded set
    W = _disturbance(W, system.nx)
    O = state_input_constraint_set(system, K, X, U).remove_redundancy()
    O, converged, k = _constraint_generation(O, mats, W, max_iter, progress)
    method = ("constraint generation (Gilbert-Tan), LP redundancy tests" if len(mats) == 1 else
              "fixed point O_{k+1} = O_k ∩ Pre(O_k) by constraint generation over the vertex models, LP tests")
    if not converged:
        warnings.warn(f"maximal RPI iteration did not converge in {max_iter} iterations", RuntimeWarning,
                      stacklevel=2)
    if O.is_empty:
        if not allow_empty:
            raise EmptySetError(f"no robust positively invariant subset of X exists under this K (found after {k} "
                                "iteration(s)): W is too large for X, or X ∩ {x : Kx ∈ U} holds no invariant point "
                                "(e.g. X does not contain the origin); pass allow_empty=True to get the empty set")
        return InvariantSetResult(O, converged, k, False, {"method": method, "empty": True})
    ok = converged and O.issubset(X, VERIFY_TOL) and _invariant_by_vertices(O, mats, W)
    return InvariantSetResult(O, converged, k, ok, {"method": method, "rows": O.n_constraints})


def _constraint_generation(O: Polytope, mats, W: Polytope | None, max_iter: int, progress):
    """(O_∞ or the last O_k, converged, k) by constraint generation: block k holds the rows
    a M_j x <= c - h_W(a) for every row (a, c) block k - 1 added and every closed-loop matrix M_j;
    the rows the current set already implies are dropped, the others added. For one M this is
    Gilbert and Tan's H A_K^k x <= h - Σ_{j<k} h_W((A_K^j)' H'); with several it is the fixed point
    O_{k+1} = O_k ∩ Pre(O_k) of (3.5), generated only where it can still cut.

    Why only the added rows branch: a row (a, c) implied by O_k stays implied one step on, for every
    M_j: x ∈ O_{k+1} gives M_j x ⊕ W ⊆ O_k, so max_{O_{k+1}} a M_j x <= max_{O_k} a y - h_W(a) <= c - h_W(a),
    and its descendants are implied by induction. A block that adds nothing proves O_k = O_∞."""
    from ._lp import PolyhedronLP

    if O.is_empty:
        return O, True, 1
    lp = PolyhedronLP(O.A, O.b, box=O.bounds())  # O_k ⊆ O_0: O_0's box holds every later set
    # O_0 and W symmetric about 0: every block is (its rows come in exact ± pairs), half the LPs
    lp.symmetric = twins(O.A, O.b) is not None and (W is None or twins(W.A, W.b) is not None)
    lo, hi = lp.box
    rows_A, rows_b = [O.A], [O.b]
    # the points each added row cut off (their LP maximizers): the final redundancy removal's rays
    witnesses = [np.full(O.A.shape, np.nan)]
    front_A, front_b = O.A, O.b
    origin_inside = bool(np.all(O.b >= 0))  # then every O_k holding it is non-empty, no LP needed
    converged, empty, k = False, False, 0
    for k in range(1, max_iter + 1):
        hW = W.support(front_A) if W is not None else np.zeros(len(front_b))
        cand_A = np.vstack([front_A @ M for M in mats])
        cand_b = np.tile(front_b - hW, len(mats))
        norms = np.linalg.norm(cand_A, axis=1)
        if np.any((norms < 1e-13) & (cand_b < -TOL)):  # 0 <= negative: nothing is left
            empty = True
            break
        live = norms >= 1e-13
        Ak, bk = cand_A[live] / norms[live, None], cand_b[live] / norms[live]
        # a row O_0's bounding box already implies needs no LP
        undecided = np.maximum(Ak * hi, Ak * lo).sum(axis=1) > bk + TOL
        new = np.zeros(len(bk), bool)
        points = np.full(Ak.shape, np.nan)
        idx = np.flatnonzero(undecided)
        values, points[idx] = lp.support_points(Ak[idx])
        new[idx] = values > bk[idx] + TOL
        if not new.any():
            converged = True
            break
        front_A, front_b = Ak[new], bk[new]
        lp.add_rows(front_A, front_b)
        lp.symmetric = lp.symmetric and twins(front_A, front_b) is not None  # kept only while exact
        rows_A.append(front_A)
        rows_b.append(front_b)
        witnesses.append(points[new])
        origin_inside = origin_inside and bool(np.all(front_b >= 0))
        if not origin_inside and not lp.maximize_feasible():
            empty = True
            break
        if progress is not None:
            progress(k, Polytope(np.vstack(rows_A), np.concatenate(rows_b), _normalized=True))
    if empty:
        return Polytope.empty(O.dim), True, k
    out = Polytope(np.vstack(rows_A), np.concatenate(rows_b), _normalized=True)
    return out.remove_redundancy(np.vstack(witnesses)), converged, k


def _pre_fixed_point(O: Polytope, mats, W: Polytope | None, max_iter: int, progress):
    """(O_∞ or the last O_k, converged, k) by O_{k+1} = O_k ∩ Pre(O_k)."""
    converged = False
    k = 0
    for k in range(1, max_iter + 1):
        if O.is_empty:
            converged = True
            break
        P = _pre(O, mats, W)
        # New rows that are not implied by O are the only way O can shrink.
        if O.issubset(P, TOL):
            converged = True
            break
        O = O.intersect(P)
        if progress is not None:
            progress(k, O)
    return O, converged, k


def maximal_positive_invariant(system, K, *, X, U=None, max_iter: int = 200) -> InvariantSetResult:
    """Maximal positive invariant set of x+ = (A + B K) x in {x in X : K x in U} (Def. 2.2)."""
    return maximal_robust_positive_invariant(system, K, X=X, U=U, W=None, max_iter=max_iter)


# --------------------------------------------------------------------------- minimal RPI
def _mrpi_terms(system, K, W, epsilon, max_iter, who: str) -> dict:
    """Raković et al.'s number of terms: the smallest s with A_K^s W ⊆ α W and
    α <= ε / (ε + M(s)), M(s) = max_j Σ_{i<s} h_W(±(A_K^i)' e_j); supports of W only (cheap).
    Returns AK, W, s, alpha, epsilon, radius (W's ∞-norm radius), relative, and the bounding box
    of Σ_{i<s} A_K^i W as ``box_hi`` / ``box_lo`` (its support in ±e_j)."""
    mats = _closed_loop_matrices(system, K)
    if len(mats) != 1:
        raise InvalidArgumentError(f"{who} is defined here for LTI systems (one closed loop)")
    _check_stable(mats)
    max_iter = as_positive_int(max_iter, "max_iter")
    AK = mats[0]
    W = _disturbance(W, system.nx)
    if np.any(W.b <= TOL):
        raise InvalidArgumentError("W must contain the origin in its interior for the mRPI approximation")
    n = system.nx
    E = np.vstack([np.eye(n), -np.eye(n)])
    radius = float(np.max(W.support(E)))
    relative = epsilon is None
    if relative:
        epsilon = MRPI_RELATIVE_EPSILON * radius
    if not (np.isfinite(epsilon) and epsilon > 0):
        raise InvalidArgumentError(f"epsilon must be positive; got {epsilon}")
    Apow = np.eye(n)
    sum_e = np.zeros(2 * n)  # Σ_{i<s} h_W((A^i)^T (±e_j))
    converged, s, alpha = False, 0, np.inf
    for s in range(1, max_iter + 1):
        sum_e += W.support(E @ Apow)
        Apow = AK @ Apow  # now A^s
        alpha = float(np.max(W.support(W.A @ Apow) / W.b))
        M = float(np.max(sum_e))
        if alpha <= epsilon / (epsilon + M):
            converged = True
            break
    if not converged:
        raise ComputationTooLargeError(
            f"{who}: epsilon = {epsilon:.3g} ({epsilon / radius:.3g} of W's radius {radius:.3g}) needs more "
            f"than max_iter = {max_iter} Minkowski terms (alpha = {alpha:.3g} after {max_iter}; the closed loop's "
            f"spectral radius is {spectral_radius(AK):.4f}): raise epsilon or max_iter")
    return {"AK": AK, "W": W, "s": s, "alpha": alpha, "epsilon": epsilon, "radius": radius, "relative": relative,
            "box_hi": sum_e[:n].copy(), "box_lo": -sum_e[n:].copy()}


def _zonotope_vertex_bound(W, terms: int):
    """For a box W (a zonotope with n generators), the most vertices ⊕_{i<s} A^i W can have: a
    zonotope with m = s n generators in R^n has at most 2 Σ_{i<n} C(m - 1, i); None otherwise."""
    from math import comb

    n = W.dim
    A = W.A
    if A.shape[0] != 2 * n or not np.allclose(np.sort(np.abs(A), axis=0).sum(axis=0), 2 * np.ones(n)) or \
            not np.allclose(np.abs(A).max(axis=1), 1.0) or np.count_nonzero(A) != 2 * n:
        return None
    m = terms * n
    return 2 * sum(comb(m - 1, i) for i in range(n))


#: the default mRPI tolerance relative to W: ε = MRPI_RELATIVE_EPSILON x max over W of ‖w‖∞
MRPI_RELATIVE_EPSILON = 1e-2
#: how far the tube set may reach beyond the mRPI approximation along its directions (``rpi_in_template``)
RPI_MARGIN = 0.1


def rpi_in_template(system, K, W, *, directions=None, epsilon: float | None = None, margin: float = RPI_MARGIN,
                    max_iter: int = 2000) -> InvariantSetResult:
    """A robust positively invariant set E of e+ = (A + B K) e + w that holds the minimal RPI set
    F_∞ and reaches at most (1 + ``margin``) x as far along each of ``directions`` as Raković et
    al.'s F(α, s) = (1 - α)^{-1} ⊕_{i<s} A_K^i W, built by LPs only (no Minkowski sum is formed).

    E is the maximal RPI set inside T = {e : t_j' e <= (1 + margin) h_{F(α,s)}(t_j)} over the rows t_j
    of ``directions`` (always with ±e_i, so that T is bounded). Why it holds: F(α, s) is RPI and lies
    in T, and the maximal RPI set in T contains every RPI subset of T, so F_∞ ⊆ F(α, s) ⊆ E ⊆ T.
    T's offsets are supports of W only (sums over the s terms, ``disturbance_support``), and E comes
    from Gilbert-Tan's constraint generation, which terminates because F_∞ lies in T's interior
    (``margin`` > 0). Give the directions a tightening will use (X's normals, K_e' times U's): the
    tightening by E is then within (1 + margin) of the one by F(α, s). The rigid tube's E beyond the
    plane (``formulations.rigid_tube_sets``)."""
    if not (np.isfinite(margin) and margin > 0):
        raise InvalidArgumentError(f"margin must be positive (T must hold F_∞ in its interior); got {margin}")
    terms = _mrpi_terms(system, K, W, epsilon, max_iter, "rpi_in_template")
    alpha, n = terms["alpha"], system.nx
    if alpha >= 1.0:
        raise ComputationTooLargeError(f"rpi_in_template: alpha = {alpha:.3g} >= 1 after {terms['s']} terms: "
                                       "lower epsilon")
    D = np.vstack([np.eye(n), -np.eye(n)] + ([] if directions is None else
                                             [as_matrix(np.atleast_2d(directions), "directions", cols=n)]))
    D = D[np.linalg.norm(D, axis=1) > 1e-13]
    h = disturbance_support(system, K, terms["W"], D, N=terms["s"])[-1] * (1.0 + margin) / (1.0 - alpha)
    T = Polytope(D, h).remove_redundancy()
    res = maximal_robust_positive_invariant(system, K, X=T, W=terms["W"], max_iter=max_iter)
    info = {**res.info, "method": "maximal RPI set in (1 + margin) x the template hull of Rakovic et al.'s "
            "F(alpha, s) (LPs only)", "alpha": alpha, "s": terms["s"], "epsilon": terms["epsilon"],
            "margin": margin, "template_rows": T.n_constraints, "generation_blocks": res.iterations}
    return InvariantSetResult(res.set, res.converged, res.iterations, res.is_invariant, info)


def minimal_rpi_outer(system, K, W, *, epsilon: float | None = None, max_iter: int = 200,
                      max_vertices: int = 20000, progress: bool | None = None) -> InvariantSetResult:
    """RPI outer ε-approximation of the minimal RPI set (Raković et al., 2005, Algorithm 1).

    For the LTI closed loop A_K = A + B K and W containing the origin in its interior, finds the
    smallest s with A_K^s W ⊆ α W and α <= ε / (ε + M(s)), and returns
    F(α, s) = (1 - α)^{-1} ⊕_{i=0}^{s-1} A_K^i W, which is RPI and satisfies
    F_∞ ⊆ F(α, s) ⊆ F_∞ ⊕ B_∞(ε). The invariance is re-verified independently.

    ``epsilon`` is absolute (a distance in the ∞-norm); by default it is relative to W:
    ``MRPI_RELATIVE_EPSILON`` times W's ∞-norm radius (1e-3 for P-2.25's ‖w‖∞ <= 0.1). The number
    of terms s is found first (cheap) and the work is refused before it starts when s exceeds
    ``max_iter``; the Minkowski sums stop with ``ComputationTooLargeError`` once a partial sum has
    more than ``max_vertices`` vertices (both name the tolerance to change). ``progress``: a bar
    over the sums (default: when there are more than 300 terms).
    """
    max_vertices = as_positive_int(max_vertices, "max_vertices")
    terms = _mrpi_terms(system, K, W, epsilon, max_iter, "minimal_rpi_outer")
    AK, W, s, alpha, epsilon, radius, relative = (terms[k] for k in ("AK", "W", "s", "alpha", "epsilon", "radius",
                                                                      "relative"))
    mats, n, converged = [AK], system.nx, True
    if n > VERTEX_MAX_DIM:
        raise ComputationTooLargeError(
            f"minimal_rpi_outer: the explicit sum of {s} terms in R^{n} needs vertices, refused above VERTEX_MAX_DIM = "
            f"{VERTEX_MAX_DIM}; use sets.rpi_in_template (an RPI set containing the minimal one, by LPs) or "
            "sets.disturbance_support (the support of the sum without the set)")
    predicted = _zonotope_vertex_bound(W, s)
    if predicted is not None and predicted > max_vertices:
        raise ComputationTooLargeError(
            f"minimal_rpi_outer: {s} Minkowski terms of a box W in R^{n} make up to {predicted} vertices "
            f"(max_vertices = {max_vertices}); epsilon = {epsilon:.3g} ({epsilon / radius:.3g} of W's radius {radius:.3g}): "
            "raise epsilon (fewer terms) or max_vertices, or use sets.rpi_in_template (by LPs)")
    if progress is None:
        progress = s > 300
    F = W
    Ai = np.eye(n)
    terms = range(1, s)
    if progress:
        from tqdm import tqdm

        terms = tqdm(terms, desc=f"mRPI: {s} Minkowski terms", unit="term", leave=False)
    for k in terms:
        Ai = AK @ Ai
        F = F.minkowski_sum(W.affine_map(Ai))
        if len(F.vertices) > max_vertices:
            raise ComputationTooLargeError(
                f"minimal_rpi_outer: the partial sum has {len(F.vertices)} vertices after {k + 1} of {s} terms "
                f"(max_vertices = {max_vertices}); epsilon = {epsilon:.3g} ({epsilon / radius:.3g} of W's radius): "
                "raise epsilon (fewer terms) or max_vertices, or use sets.rpi_in_template (by LPs)")
    if alpha >= 1.0:
        return InvariantSetResult(F, False, s, False, {"alpha": alpha, "s": s, "epsilon": epsilon})
    F = F.scale(1.0 / (1.0 - alpha))
    ok = _invariant_by_vertices(F, mats, W)
    return InvariantSetResult(F, converged, s, ok,
                              {"alpha": alpha, "s": s, "epsilon": epsilon, "epsilon_relative_to_W": relative,
                               "vertices": int(len(F.vertices)), "method": "Rakovic et al. 2005, Algorithm 1"})


def minimal_rpi_lpv(system, K, W, *, epsilon: float = 1e-2, max_iter: int = 200) -> InvariantSetResult:
    """RPI outer approximation of the minimal RPI set of an LPV closed loop (also LTI).

    Iterates the reachable sets S_0 = W, S_{k+1} = conv(∪_j M_j S_k) ⊕ W over the closed-loop
    vertices M_j; every RPI set containing the origin contains S_k. At each k the smallest c with
    M_j (c S_k) ⊕ W ⊆ c S_k for all j is, facet by facet a of S_k,
    c_k = max_a h_W(a) / (h_S(a) - max_j h_S(M_j^T a)) (when the denominators are positive), so
    S_k ⊆ F_∞ ⊆ c_k S_k: the returned Z = c_k S_k is RPI and within a factor c_k of the minimal
    RPI set. Stops when c_k <= 1 + ``epsilon``; the invariance is re-verified independently.
    """
    mats = _closed_loop_matrices(system, K)
    _check_stable(mats)
    if not (np.isfinite(epsilon) and epsilon > 0):
        raise InvalidArgumentError(f"epsilon must be positive; got {epsilon}")
    max_iter = as_positive_int(max_iter, "max_iter")
    W = _disturbance(W, system.nx)
    if np.any(W.b <= TOL):
        raise InvalidArgumentError("W must contain the origin in its interior for the mRPI approximation")
    Wv = W.vertices
    S = W
    c, converged, k = np.inf, False, 0
    for k in range(1, max_iter + 1):
        V = S.vertices
        pts = np.concatenate([(V @ M.T)[:, None, :] + Wv[None, :, :] for M in mats]).reshape(-1, system.nx)
        S = convex_hull(np.vstack([pts, V]))  # S_k ⊆ S_{k+1} since 0 ∈ W; keeps the hull stable
        A, hS = S.A, S.b
        image = np.max([np.max(V_img @ A.T, axis=0) for V_img in (S.vertices @ M.T for M in mats)], axis=0)
        gap = hS - image
        if np.all(gap > TOL):
            c = float(np.max(W.support(A) / gap))
            if c <= 1.0 + epsilon:
                converged = True
                break
    if not converged:
        warnings.warn(f"LPV mRPI approximation did not reach epsilon={epsilon} in {max_iter} iterations",
                      RuntimeWarning, stacklevel=2)
    if not np.isfinite(c):
        return InvariantSetResult(S, False, k, False, {"scale": c, "epsilon": epsilon})
    Z = S.scale(max(c, 1.0))
    ok = _invariant_by_vertices(Z, mats, W)
    return InvariantSetResult(Z, converged, k, ok, {"scale": c, "epsilon": epsilon, "vertices": len(Z.vertices),
                                                    "method": "reachable-set iteration with a certified scaling"})


# --------------------------------------------------------------------------- controllable sets
def robust_controllable_sets(system, K, *, target, X, N: int, U=None, W=None) -> list[Polytope]:
    """N-step robust controllable sets to ``target`` under u = K x (Definition 2.8).

    Returns [C_0 = S, C_1, ..., C_N] with C_{k+1} = Pre(C_k) ∩ X (∩ {K x in U} when U is given).
    """
    N = as_positive_int(N, "N", minimum=0)
    mats = _closed_loop_matrices(system, K)
    W = _disturbance(W, system.nx)
    S = as_polytope(target, "target")
    C = state_input_constraint_set(system, K, X, U)
    sets = [S]
    for _ in range(N):
        prev = sets[-1]
        nxt = Polytope.empty(system.nx) if prev.is_empty else _pre(prev, mats, W).intersect(C)
        sets.append(Polytope.empty(system.nx) if nxt.is_empty else nxt)
    return sets


def controllable_sets(system, *, target, X, U, N: int, W=None) -> list[Polytope]:
    """N-step robust controllable sets with the input a decision (Definition 2.8 for the set of all
    policies): [C_0 = target, C_1, ..., C_N] with

        C_{k+1} = {x ∈ X : ∃ u ∈ U, A x + B u ∈ C_k ⊖ W},

    each the projection onto x of a polytope in (x, u) (exact, by its vertices: meant for the
    state dimensions where vertex enumeration is cheap). For a robust control invariant target
    (e.g. the maximal RPI set under some u = Kx) the sets are nested and each is robust control
    invariant; C_N is then the largest safe set a horizon-N filter can certify. An LTI system only."""
    N = as_positive_int(N, "N", minimum=0)
    if not hasattr(system, "A") or getattr(system, "vertex_pairs", None) is not None:
        raise InvalidArgumentError("controllable_sets: an LTI system (A, B) is needed")
    nx, nu = system.nx, system.nu
    X, U, S = as_polytope(X, "X"), as_polytope(U, "U"), as_polytope(target, "target")
    W = _disturbance(W, nx)
    project = np.hstack([np.eye(nx), np.zeros((nx, nu))])
    sets = [S]
    for _ in range(N):
        prev = sets[-1] if W is None else sets[-1].pontryagin_difference(W)
        if prev.is_empty:
            sets.append(Polytope.empty(nx))
            continue
        lifted = Polytope(np.vstack([np.hstack([X.A, np.zeros((X.n_constraints, nu))]),
                                     np.hstack([np.zeros((U.n_constraints, nx)), U.A]),
                                     np.hstack([prev.A @ system.A, prev.A @ system.B])]),
                          np.concatenate([X.b, U.b, prev.b]))
        sets.append(Polytope.empty(nx) if lifted.is_empty else lifted.affine_map(project).remove_redundancy())
    return sets


def disturbance_reachable_sets(system, K, W, *, N: int) -> list[Polytope]:
    """F_i = ⊕_{l=0}^{i-1} (A + B K)^l W for i = 1..N: the shrinking-tube error sets of (2.20c-e)."""
    mats = _closed_loop_matrices(system, K)
    if len(mats) != 1:
        raise InvalidArgumentError("disturbance_reachable_sets is defined for LTI systems")
    N = as_positive_int(N, "N")
    W = _disturbance(W, system.nx)
    out, F, Apow = [], W, np.eye(system.nx)
    for i in range(1, N + 1):
        if i > 1:
            Apow = mats[0] @ Apow
            F = F.minkowski_sum(W.affine_map(Apow))
        out.append(F)
    return out


def disturbance_support(system, K, W, D, *, N: int) -> np.ndarray:
    """h_{F_k}(d) for k = 0..N and every row d of ``D``, with F_k = ⊕_{i<k} A_K^i W (F_0 = {0}).

    The support of a Minkowski sum is the sum of the supports, h_{A F}(d) = h_F(A' d), so the
    tube tightenings of (2.20c-e) and (2.24) need only supports of W: LPs on W (a closed form for a
    box), never the sets F_k themselves. Returns an (N + 1, len(D)) array."""
    mats = _closed_loop_matrices(system, K)
    if len(mats) != 1:
        raise InvalidArgumentError("disturbance_support is defined for LTI systems")
    N = as_positive_int(N, "N", minimum=0)
    W = _disturbance(W, system.nx)
    D = as_matrix(np.atleast_2d(np.asarray(D, float)), "D", cols=system.nx)
    out = np.zeros((N + 1, D.shape[0]))
    Dk = D.copy()  # rows d' A_K^k
    for k in range(1, N + 1):
        out[k] = out[k - 1] + W.support(Dk)
        Dk = Dk @ mats[0]
    return out
