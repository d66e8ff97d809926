"""Golden sets with iteration counts and invariance certificates (issue 2)."""

import numpy as np
import pytest
from independent import lp_support

from casadi_rmpc.formulations.problems import p2_25, p2_54
from casadi_rmpc.sets import (
    Box,
    Polytope,
    disturbance_reachable_sets,
    is_robust_invariant,
    maximal_positive_invariant,
    maximal_robust_positive_invariant,
    minimal_rpi_outer,
    pre,
    robust_controllable_sets,
    succ,
)
from casadi_rmpc.systems import LTISystem

# Borrelli, Bemporad, Morari, "Predictive Control for Linear and Hybrid Systems" (2017),
# Example 10.5: x+ = [[0.5, 0], [1, -0.5]] x, X = {|x|_inf <= 10}.
BBM_A = np.array([[0.5, 0.0], [1.0, -0.5]])
ZERO_K = np.zeros((1, 2))


def bbm_system():
    return LTISystem(BBM_A, np.zeros((2, 1)))


def test_golden_bbm_example_10_5_maximal_positive_invariant_set():
    res = maximal_positive_invariant(bbm_system(), ZERO_K, X=Box([-10, -10], [10, 10]))
    # By hand: Pre(X) adds |x1 - 0.5 x2| <= 10 (and |x1| <= 20, redundant); A^2 = 0.25 I makes
    # every later row redundant, so O_inf = X ∩ {|x1 - 0.5 x2| <= 10}, found at the 2nd Pre.
    expected = Polytope(np.vstack([np.eye(2), -np.eye(2), [[1, -0.5], [-1, 0.5]]]), [10] * 6)
    assert res.converged and res.is_invariant
    assert res.iterations == 2
    assert res.set.n_constraints == 6
    for d in np.random.default_rng(0).normal(size=(50, 2)):
        assert res.set.support(d) == pytest.approx(lp_support(expected.A, expected.b, d), abs=1e-6)


def test_golden_bbm_robust_variant():
    # Same system with |w|_inf <= 1: Pre adds |0.5 x1| <= 9 and |x1 - 0.5 x2| <= 9 (redundant
    # beyond that by the same argument), so O = X ∩ {|x1 - 0.5 x2| <= 9} after 2 iterations.
    W = Box([-1, -1], [1, 1])
    res = maximal_robust_positive_invariant(bbm_system(), ZERO_K, X=Box([-10, -10], [10, 10]), W=W)
    expected = Polytope(np.vstack([np.eye(2), -np.eye(2), [[1, -0.5], [-1, 0.5]]]), [10] * 4 + [9, 9])
    assert res.converged and res.is_invariant and res.iterations == 2
    assert res.set.equals(expected, tol=1e-6)


def test_iteration_cap_returns_flag_not_a_false_certificate():
    with pytest.warns(RuntimeWarning):
        res = maximal_positive_invariant(bbm_system(), ZERO_K, X=Box([-10, -10], [10, 10]), max_iter=1)
    assert not res.converged
    assert res.iterations == 1
    assert not res.is_invariant  # one Pre step is not enough here, and the result says so


def test_p2_25_mrpi_and_max_rpi_are_invariant_by_independent_check():
    prob = p2_25()
    K, _ = prob.system.lqr(prob.Q, prob.R)
    eps = 1e-3
    m = minimal_rpi_outer(prob.system, K, prob.W, epsilon=eps, max_iter=1000)
    assert m.converged and m.is_invariant
    assert is_robust_invariant(m.set, prob.system, W=prob.W, K=K)
    # ε-accuracy (Raković et al. 2005): F(α, s) ⊆ F_s ⊕ B_inf(ε) with F_s ⊆ F_inf
    F_s = m.set.scale(1 - m.info["alpha"])
    for d in np.vstack([np.eye(2), -np.eye(2)]):
        assert m.set.support(d) <= F_s.support(d) + eps + 1e-9
    # W ⊆ mRPI and A_K mRPI ⊕ W ⊆ mRPI, checked by vertices (a second, different check)
    AK = prob.system.closed_loop(K)
    succ_pts = (m.set.vertices @ AK.T)[:, None, :] + prob.W.vertices[None]
    assert np.all(m.set.contains(succ_pts.reshape(-1, 2), tol=1e-8))

    r = maximal_robust_positive_invariant(prob.system, K, X=prob.X, U=prob.U, W=prob.W)
    assert r.converged and r.is_invariant
    assert is_robust_invariant(r.set, prob.system, W=prob.W, K=K, X=prob.X, U=prob.U)
    assert m.set.issubset(r.set)  # every RPI set in X contains the minimal one


def test_lpv_maximal_rpi_p2_54_under_random_models(rng):
    prob = p2_54()
    K = np.array([[-0.4866, -0.4374]])  # §3.4
    r = maximal_robust_positive_invariant(prob.system, K, X=prob.X, U=prob.U, W=prob.W)
    assert r.converged and r.is_invariant
    # simulation with random convex combinations of the vertex models: never leaves the set
    pairs = prob.system.vertex_pairs
    V = r.set.vertices
    for _ in range(300):
        lam = rng.dirichlet(np.ones(len(V)))
        x = lam @ V
        mu = rng.dirichlet(np.ones(len(pairs)))
        A = sum(m * a for m, (a, _) in zip(mu, pairs))
        B = sum(m * b for m, (_, b) in zip(mu, pairs))
        w = rng.uniform(-0.1, 0.1, 2)
        assert r.set.contains((A + B @ K) @ x + w, tol=1e-8)
        assert abs(K @ x) <= 4 + 1e-9


def test_pre_and_succ_agree(rng):
    prob = p2_25()
    K, _ = prob.system.lqr(prob.Q, prob.R)
    S = Box([-1, -1], [1, 1])
    P = pre(S, prob.system, K, prob.W)
    assert succ(P, prob.system, K, prob.W).issubset(S, tol=1e-8)
    pts = rng.uniform(-3, 3, size=(200, 2))
    AK = prob.system.closed_loop(K)
    for x, inside in zip(pts, P.contains(pts)):
        worst = max(np.max(np.abs(AK @ x + w)) for w in prob.W.vertices)
        assert inside == (worst <= 1 + 1e-9)


def test_robust_controllable_sets_are_nested_and_contain_target():
    prob = p2_25()
    K, _ = prob.system.lqr(prob.Q, prob.R)
    XN = maximal_robust_positive_invariant(prob.system, K, X=prob.X, U=prob.U, W=prob.W).set
    sets = robust_controllable_sets(prob.system, K, target=XN, X=prob.X, N=4, U=prob.U, W=prob.W)
    assert len(sets) == 5 and sets[0] is XN
    for C in sets[1:]:
        assert C.equals(XN, tol=1e-7)  # XN is RPI and maximal: the controllable sets stay equal
    small = Box([-0.5, -0.5], [0.5, 0.5])
    grow = robust_controllable_sets(prob.system, K, target=small, X=prob.X, N=3, U=prob.U, W=prob.W)
    for k in range(1, 4):  # C_k's points reach C_{k-1} in one step for all w
        assert succ(grow[k], prob.system, K, prob.W).issubset(grow[k - 1], tol=1e-8)


def test_disturbance_reachable_sets_support():
    prob = p2_25()
    K, _ = prob.system.lqr(prob.Q, prob.R)
    F = disturbance_reachable_sets(prob.system, K, prob.W, N=4)
    AK = prob.system.closed_loop(K)
    d = np.array([0.3, -1.0])
    for i, Fi in enumerate(F, start=1):
        expected = sum(0.1 * np.abs(np.linalg.matrix_power(AK, l).T @ d).sum() for l in range(i))
        assert Fi.support(d) == pytest.approx(expected, abs=1e-9)
