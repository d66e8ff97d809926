"""The set machinery beyond the plane (issue 37): LPs instead of vertices, Gilbert-Tan constraint
generation, the template RPI tube set, supports of disturbance sums, vertex refusals, and the
solver choice by size. Every result is checked independently (scipy's LPs, vertex enumeration
in low dimensions, containment)."""

import time

import numpy as np
import pytest
from independent import lp_support

from casadi_rmpc.errors import CodegenUnsupportedError, ComputationTooLargeError, UnstableSystemError
from casadi_rmpc.formulations import disturbance_feedback_mpc, rigid_tube_mpc
from casadi_rmpc.formulations.problems import chain_of_masses_problem, p2_25, quadrotor_hover_problem
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.sets import (
    Box,
    Polytope,
    disturbance_reachable_sets,
    disturbance_support,
    is_robust_invariant,
    maximal_positive_invariant,
    maximal_robust_positive_invariant,
    minimal_rpi_outer,
    rpi_in_template,
)
from casadi_rmpc.sets import invariant as inv
from casadi_rmpc.sets._backend import v_to_h
from casadi_rmpc.sets._lp import PolyhedronLP
from casadi_rmpc.sets._redundancy import irredundant_rows
from casadi_rmpc.solvers import QPSolver, choose_plugin
from casadi_rmpc.systems import LTISystem


def _random_polytope(rng, n, m):
    """m random halfspaces around a box (bounded, full-dimensional, most rows redundant or not)."""
    A = np.vstack([rng.standard_normal((m, n)), np.eye(n), -np.eye(n)])
    b = np.concatenate([rng.uniform(0.5, 1.5, m), np.ones(2 * n)])
    return Polytope(A, b)


@pytest.mark.parametrize("n", [3, 4])
def test_lp_redundancy_removal_keeps_exactly_the_facets_qhull_finds(n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        P = _random_polytope(rng, n, 25)
        keep = irredundant_rows(P.A, P.b, 1e-9)
        # independent: the facets of the hull of the vertices (qhull), matched row by row
        V = P.vertices
        A_ref, b_ref, _ = v_to_h(V)
        assert len(keep) == len(b_ref)
        for a, c in zip(P.A[keep], P.b[keep]):
            assert np.min(np.abs(A_ref - a).max(axis=1) + np.abs(b_ref - c)) < 1e-7
        Q = P.remove_redundancy()
        assert Q.equals(P) and Q.n_constraints == len(keep)


def test_lp_redundancy_removal_of_duplicates_unbounded_and_lower_dimensional_sets():
    A = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [1.0, 1.0, 0]])
    b = np.array([1.0, 2.0, 1.0, 1.0, 5.0])  # unbounded along x3 and -x1; rows 1 and 4 redundant
    assert irredundant_rows(Polytope(A, b).A, Polytope(A, b).b, 1e-9).tolist() == [0, 2, 3]
    flat = Polytope(np.vstack([np.eye(3), -np.eye(3), [[1, 1, 1]]]), [1, 1, 0, 1, 1, 0, 5])  # x3 = 0, last redundant
    R = flat.remove_redundancy()
    assert R.n_constraints == 6 and R.equals(flat)


def test_witness_rays_certify_facets_the_lps_agree_with():
    """Constraint generation's witnesses (the points each added row cut off) decide rows by rays,
    not LPs: the rows kept equal those of the LP-only removal, and each kept row is a facet by an
    independent LP (relaxed, it no longer holds), each dropped row implied (scipy's LPs)."""
    prob = chain_of_masses_problem(3)
    s, K = prob.system, prob.system.lqr(prob.Q, prob.R)[0]
    O0 = inv.state_input_constraint_set(s, K, prob.X, prob.U).remove_redundancy()
    calls = {}
    original = Polytope.remove_redundancy

    def spy(self, witnesses=None):
        if witnesses is not None:
            calls["A"], calls["b"], calls["w"] = self.A, self.b, witnesses
        return original(self, witnesses)

    Polytope.remove_redundancy = spy
    try:
        inv._constraint_generation(O0, [s.closed_loop(K)], prob.W, 200, None)
    finally:
        Polytope.remove_redundancy = original
    A, b, w = calls["A"], calls["b"], calls["w"]
    assert np.isfinite(w).all(axis=1).sum() >= len(b) - O0.n_constraints  # every generated row has one
    with_w, without = irredundant_rows(A, b, 1e-9, w), irredundant_rows(A, b, 1e-9)
    assert with_w.tolist() == without.tolist()
    for i in range(len(b)):
        others = np.delete(np.arange(len(b)), i)
        value = lp_support(np.vstack([A[others], A[i]]), np.append(b[others], b[i] + 1.0), A[i])
        assert (value > b[i] + 1e-9) == (i in set(with_w))


def test_polyhedron_lp_matches_scipy_on_bounded_unbounded_and_empty_sets():
    rng = np.random.default_rng(0)
    P = _random_polytope(rng, 6, 40)
    lp = PolyhedronLP(P.A, P.b)
    D = rng.standard_normal((50, 6))
    assert np.allclose(lp.support(D), [lp_support(P.A, P.b, d) for d in D], atol=1e-9)
    half = PolyhedronLP(np.array([[1.0, 0, 0]]), np.array([1.0]))
    assert half.maximize([1.0, 0, 0]) == pytest.approx(1.0) and half.maximize([0, 1.0, 0]) == np.inf
    empty = PolyhedronLP(np.array([[1.0, 0, 0], [-1.0, 0, 0]]), np.array([-1.0, -1.0]))
    assert empty.maximize([0, 0, 1.0]) == -np.inf and not empty.maximize_feasible()


def _stable_random_system(rng, n):
    A = rng.standard_normal((n, n))
    A *= 0.9 / max(abs(np.linalg.eigvals(A)))
    return LTISystem(A, rng.standard_normal((n, 1)))


@pytest.mark.parametrize("n", [3, 4])
def test_constraint_generation_equals_the_pre_fixed_point(n):
    """Gilbert-Tan (LTI) against O_{k+1} = O_k ∩ Pre(O_k): the same set, the same count."""
    rng = np.random.default_rng(10 + n)
    for _ in range(3):
        s = _stable_random_system(rng, n)
        K = np.zeros((1, n))
        X, W = Box(-np.ones(n), np.ones(n)), Box(-0.02 * np.ones(n), 0.02 * np.ones(n))
        res = maximal_robust_positive_invariant(s, K, X=X, W=W)
        O0 = inv.state_input_constraint_set(s, K, X).remove_redundancy()
        ref, converged, k = inv._pre_fixed_point(O0, s.closed_loop_vertices(K), W, 200, None)
        assert converged and res.converged and res.is_invariant and res.iterations == k
        assert res.set.equals(ref, tol=1e-8)
        assert is_robust_invariant(res.set, s, K=K, W=W, X=X)


def test_constraint_generation_reproduces_p2_25_sets_facet_for_facet():
    """The text's 2-state sets: facets equal to 1e-9 between the two algorithms."""
    prob = p2_25()
    K, _ = prob.system.lqr(prob.Q, prob.R)
    res = maximal_robust_positive_invariant(prob.system, K, X=prob.X, U=prob.U, W=prob.W)
    O0 = inv.state_input_constraint_set(prob.system, K, prob.X, prob.U).remove_redundancy()
    ref, _, k = inv._pre_fixed_point(O0, prob.system.closed_loop_vertices(K), prob.W, 200, None)
    assert res.iterations == k and res.set.n_constraints == ref.n_constraints
    for a, c in zip(ref.A, ref.b):
        assert np.min(np.abs(res.set.A - a).max(axis=1) + np.abs(res.set.b - c)) < 1e-9


def test_12_state_sets_by_lps_are_certified_independently():
    prob = quadrotor_hover_problem()
    K, _ = prob.system.lqr(prob.Q, prob.R)
    t = time.perf_counter()
    res = maximal_robust_positive_invariant(prob.system, K, X=prob.X, U=prob.U, W=prob.W)
    assert time.perf_counter() - t < 30.0  # polynomial work: about 0.3 s here
    assert res.converged and res.is_invariant
    S, M = res.set, prob.system.closed_loop(K)
    hW = prob.W.support(S.A)
    worst = max(lp_support(S.A, S.b, M.T @ a) + w - c for a, c, w in zip(S.A, S.b, hW))
    assert worst <= 1e-7  # (2.1) by scipy's LPs, row by row
    assert S.issubset(prob.X) and all(lp_support(S.A, S.b, K.T @ a) <= c + 1e-9 for a, c in zip(prob.U.A, prob.U.b))


def test_disturbance_support_equals_the_supports_of_the_explicit_sums():
    prob = p2_25()
    K, _ = prob.system.lqr(prob.Q, prob.R)
    F = disturbance_reachable_sets(prob.system, K, prob.W, N=6)
    D = np.random.default_rng(3).standard_normal((10, 2))
    h = disturbance_support(prob.system, K, prob.W, D, N=6)
    assert np.allclose(h[0], 0.0)
    for k in range(1, 7):
        assert np.allclose(h[k], F[k - 1].support(D), atol=1e-12)


def test_rpi_in_template_holds_the_mrpi_approximation_and_bounds_the_tightening():
    prob = p2_25()
    K, _ = prob.system.lqr(prob.Q, prob.R)
    explicit = minimal_rpi_outer(prob.system, K, prob.W)
    D = np.vstack([prob.X.A, prob.U.A @ K])
    res = rpi_in_template(prob.system, K, prob.W, directions=D, margin=0.1)
    E = res.set
    assert res.is_invariant and is_robust_invariant(E, prob.system, K=K, W=prob.W)
    assert explicit.set.issubset(E, tol=1e-9)  # F_∞ ⊆ F(α, s) ⊆ E
    assert np.all(E.support(D) <= 1.1 * explicit.set.support(D) + 1e-9)  # ... ⊆ T


def test_rigid_tube_beyond_the_plane_records_its_tube_set_and_keeps_the_plane_exact():
    prob = chain_of_masses_problem(2)
    K, _ = prob.system.lqr(prob.Q, prob.R)
    d = rigid_tube_mpc(prob.system, K, prob.W, prob.X, prob.U, N=10, Q=prob.Q, R=prob.R)
    assert d.info["E"]["tube"] == "template" and d.info["mrpi"]["verified_invariant"]
    plane = p2_25()
    Kp, _ = plane.system.lqr(plane.Q, plane.R)
    d2 = rigid_tube_mpc(plane.system, Kp, plane.W, plane.X, plane.U, N=5, Q=plane.Q, R=plane.R)
    assert d2.info["E"]["tube"] == "explicit"


def test_vertices_above_the_bound_are_refused_at_once_with_the_lp_way():
    P = _random_polytope(np.random.default_rng(1), 12, 30)
    t = time.perf_counter()
    for what in (lambda: P.vertices, P.volume, lambda: P.minkowski_sum(P), lambda: P.affine_map(np.ones((2, 12)))):
        with pytest.raises(ComputationTooLargeError, match="support"):
            what()
    assert time.perf_counter() - t < 1.0
    lo, hi = P.bounds()  # LPs, no vertex
    assert np.all(lo >= -1 - 1e-9) and np.all(hi <= 1 + 1e-9)
    B = Box(-np.ones(12), 2 * np.ones(12))
    d = np.random.default_rng(2).standard_normal(12)
    assert B.support(d) == pytest.approx(lp_support(B.A, B.b, d)) and B.volume() == pytest.approx(3.0 ** 12)
    assert len(B.vertices) == 2 ** 12
    with pytest.raises(ComputationTooLargeError, match="closed forms"):
        Box(-np.ones(20), np.ones(20)).vertices


def test_linear_plant_samples_a_20_state_box_without_its_vertices():
    s = LTISystem(0.5 * np.eye(20), np.ones((20, 1)))
    W = Box(-0.1 * np.ones(20), 0.1 * np.ones(20))
    for sampler in ("vertex", "uniform"):
        plant = LinearPlant(s, W, sampler, seed=0)
        plant.reset(np.zeros(20))
        w = plant.step([0.0])
        assert W.contains(w, tol=1e-12)
        if sampler == "vertex":
            assert np.allclose(np.abs(w), 0.1)


def test_an_unstable_gain_is_refused_before_any_set_work():
    prob = chain_of_masses_problem(3)
    with pytest.raises(UnstableSystemError, match="spectral radius"):
        maximal_positive_invariant(prob.system, np.zeros((1, 6)) + 5.0, X=prob.X, U=prob.U)


def test_qp_solver_is_chosen_by_size_and_recorded():
    small = chain_of_masses_problem(1)
    K, _ = small.system.lqr(small.Q, small.R)
    d = disturbance_feedback_mpc(small.system, K, small.W, small.X, small.U, N=5, Q=small.Q, R=small.R)
    assert choose_plugin(d)["plugin"] == "daqp" and QPSolver(d).choice["fallback"] == "highs"
    big = chain_of_masses_problem(2)
    K, _ = big.system.lqr(big.Q, big.R)
    d = disturbance_feedback_mpc(big.system, K, big.W, big.X, big.U, N=10, Q=big.Q, R=big.R)
    solver = QPSolver(d)
    assert solver.choice["plugin"] == "osqp" and solver.choice["fallback"] == "piqp" and solver.choice["sparse"]
    assert solver.solve(0.2 * np.ones(4)).status.value == "optimal"
    assert QPSolver(d, "piqp").choice["reason"].startswith("given")
    from casadi_rmpc.codegen import compile_solver

    with pytest.raises(CodegenUnsupportedError, match="QPSolver"):
        compile_solver(d, "/nonexistent-never-written")
    from casadi_rmpc.codegen import export

    with pytest.raises(CodegenUnsupportedError, match="sparse form"):
        export(d, "/nonexistent-never-written")


def test_disturbance_feedback_too_large_is_refused_within_a_second_naming_the_knob():
    prob = chain_of_masses_problem(10)
    K, _ = prob.system.lqr(prob.Q, prob.R)
    t = time.perf_counter()
    with pytest.raises(ComputationTooLargeError, match="RiccatiDFSolver.*max_variables"):
        disturbance_feedback_mpc(prob.system, K, prob.W, prob.X, prob.U, N=30, Q=prob.Q, R=prob.R)
    assert time.perf_counter() - t < 1.0


def test_lpv_maximal_rpi_beyond_the_plane_by_lps_is_certified():
    """(3.5) in R^3: constraint generation over the vertex models equals the Pre fixed point and is
    certified by scipy's LPs over every vertex model."""
    from casadi_rmpc.systems import LPVSystem

    rng = np.random.default_rng(7)
    A = rng.standard_normal((3, 3))
    A *= 0.6 / max(abs(np.linalg.eigvals(A)))
    lpv = LPVSystem(A, np.ones((3, 1)), [np.zeros((3, 3)), 0.1 * rng.standard_normal((3, 3))],
                    [np.zeros((3, 1)), 0.1 * np.ones((3, 1))])
    K = np.zeros((1, 3))
    X, W = Box(-np.ones(3), np.ones(3)), Box(-0.05 * np.ones(3), 0.05 * np.ones(3))
    res = maximal_robust_positive_invariant(lpv, K, X=X, W=W)
    assert res.converged and res.is_invariant and res.info["method"].startswith("fixed point")
    O0 = inv.state_input_constraint_set(lpv, K, X).remove_redundancy()
    ref, converged, k = inv._pre_fixed_point(O0, lpv.closed_loop_vertices(K), W, 200, None)
    assert converged and k == res.iterations and res.set.equals(ref, tol=1e-8)
    S = res.set
    hW = W.support(S.A)
    for M in lpv.closed_loop_vertices(K):
        assert max(lp_support(S.A, S.b, M.T @ a) + w - c for a, c, w in zip(S.A, S.b, hW)) <= 1e-7


def test_a_symmetric_set_answers_half_its_lps_with_the_same_values():
    """Central symmetry (``sets._symmetry``): on a symmetric 10-D set a batch of supports over
    directions in ± pairs runs one LP per pair, with the values of the full batch (to the LPs'
    certified tolerance) and maximizers negated; redundancy removal keeps the same rows; a set
    that is not symmetric, or a shifted one, is not taken for one."""
    import highspy

    from casadi_rmpc.sets._symmetry import rows_up_to_sign, twins

    rng = np.random.default_rng(4)
    n, m = 10, 60
    H = np.vstack([rng.standard_normal((m, n)), np.eye(n)])
    H /= np.linalg.norm(H, axis=1, keepdims=True)
    A, b = np.vstack([H, -H]), np.concatenate([np.ones(m + n), np.ones(m + n)])
    assert twins(A, b) is not None and twins(A, b + np.r_[1e-3, np.zeros(len(b) - 1)]) is None
    D = rng.standard_normal((40, n))
    D = np.vstack([D, -D, D[:5]])
    reps, idx, sign = rows_up_to_sign(D)
    assert len(reps) == 40 and np.array_equal(D, sign[:, None] * D[reps][idx])
    runs = {}
    out = {}
    for symmetric in (False, True):
        lp = PolyhedronLP(A, b)
        lp.symmetric = symmetric
        count = [0]
        original = highspy.Highs.run

        def counted(self, *a, _count=count, _run=original):
            _count[0] += 1
            return _run(self, *a)

        highspy.Highs.run = counted
        try:
            out[symmetric] = lp.support_points(D)
        finally:
            highspy.Highs.run = original
        runs[symmetric] = count[0]
    assert runs[False] - runs[True] == 45  # the 40 negated and 5 repeated directions (both also find a box: 2n LPs)
    assert np.allclose(out[True][0], out[False][0], rtol=0, atol=1e-8)
    assert np.allclose(out[True][0], [lp_support(A, b, d) for d in D], rtol=0, atol=1e-8)
    assert np.allclose(out[True][1][40:80], -out[True][1][:40])
    import casadi_rmpc.sets._redundancy as red

    keep = irredundant_rows(A, b, 1e-9)
    tw = twins(A, b)
    assert all(tw[i] in set(keep) for i in keep)  # the kept rows come in pairs
    red.twins = lambda A, b: None  # the same removal without the shortcut
    try:
        assert np.array_equal(irredundant_rows(A, b, 1e-9), keep)
    finally:
        red.twins = twins
    plain = Polytope(A, b + np.r_[1e-3, np.zeros(len(b) - 1)])
    assert not plain._lp_model().symmetric
    assert Polytope(A, b)._lp_model().symmetric


def test_the_maximal_rpi_set_by_symmetric_generation_is_the_same_set():
    """The 8-state chain's maximal RPI set, generated with the symmetric shortcut and without it:
    the same rows (offsets to 1e-9), certified invariant."""
    prob = chain_of_masses_problem(4)
    K, _ = prob.system.lqr(prob.Q, prob.R)
    res = maximal_robust_positive_invariant(prob.system, K, X=prob.X, U=prob.U, W=prob.W)
    original = PolyhedronLP.support_points

    def no_shortcut(self, D):
        return PolyhedronLP._support_points(self, np.atleast_2d(D))

    PolyhedronLP.support_points = no_shortcut
    try:
        ref = maximal_robust_positive_invariant(prob.system, K, X=prob.X, U=prob.U, W=prob.W)
    finally:
        PolyhedronLP.support_points = original
    assert res.is_invariant and ref.is_invariant and res.set.n_constraints == ref.set.n_constraints
    d = np.abs(res.set.A[:, None, :] - ref.set.A[None, :, :]).max(axis=2)
    match = d.argmin(axis=1)
    assert d.min(axis=1).max() <= 1e-12 and len(set(match)) == ref.set.n_constraints
    assert np.abs(res.set.b - ref.set.b[match]).max() <= 1e-9
