"""Properties of the set algebra on random polytopes in dimensions 1-4."""

import numpy as np
import pytest
from independent import lp_support, vertex_support

from casadi_rmpc.errors import EmptySetError, UnboundedSetError
from casadi_rmpc.sets import Box, Polytope, convex_hull

CASES_PER_DIM = 60  # 240 random polytopes (and as many second operands) per property


def random_polytope(rng, n):
    """Either the hull of random points or a random H-polytope (bounded by construction)."""
    if rng.random() < 0.5:
        return Polytope.from_vertices(rng.normal(size=(n + 1 + rng.integers(0, 8), n)))
    m = n + 1 + rng.integers(0, 8)
    A = rng.normal(size=(m, n))
    A = np.vstack([A, -A.sum(axis=0, keepdims=True)])  # positive combination = 0 -> bounded
    return Polytope(A, rng.uniform(0.5, 2.0, size=A.shape[0]))


def directions(rng, n, k=6):
    return np.vstack([np.eye(n), -np.eye(n), rng.normal(size=(k, n))])


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_support_function_matches_independent_lp(n, rng):
    for _ in range(CASES_PER_DIM):
        P = random_polytope(rng, n)
        for d in directions(rng, n):
            assert P.support(d) == pytest.approx(lp_support(P.A, P.b, d), abs=1e-7)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_h_v_h_round_trip(n, rng):
    for _ in range(CASES_PER_DIM):
        P = random_polytope(rng, n)
        V = P.vertices
        for v in V:  # every vertex lies in P and is tight at >= n facets
            assert P.contains(v, tol=1e-7)
            assert np.sum(np.abs(P.A @ v - P.b) < 1e-7) >= n
        Q = Polytope.from_vertices(V)
        assert Q.equals(P, tol=1e-7)
        R = Polytope(Q.A, Q.b)
        assert R.equals(P, tol=1e-7)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_pontryagin_then_minkowski_is_inside(n, rng):
    checked = 0
    for _ in range(CASES_PER_DIM):
        P = random_polytope(rng, n)
        Q = random_polytope(rng, n).scale(0.2)
        D = P.pontryagin_difference(Q)
        if D.is_empty:
            continue
        checked += 1
        S = D.minkowski_sum(Q)
        assert S.issubset(P, tol=1e-7)
        # (P ⊖ Q) is the largest such set: its facet offsets are exactly b - h_Q(A)
        for i in range(P.n_constraints):
            assert D.support(P.A[i]) <= P.b[i] - lp_support(Q.A, Q.b, P.A[i]) + 1e-7
    assert checked >= CASES_PER_DIM // 3


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_minkowski_sum_support_is_additive(n, rng):
    for _ in range(CASES_PER_DIM // 2):
        P, Q = random_polytope(rng, n), random_polytope(rng, n)
        S = P + Q
        for d in directions(rng, n):
            expected = vertex_support(P.vertices, d) + vertex_support(Q.vertices, d)
            assert lp_support(S.A, S.b, d) == pytest.approx(expected, abs=1e-7)


@pytest.mark.parametrize("n", [2, 3])
def test_affine_map_and_preimage(n, rng):
    for _ in range(CASES_PER_DIM // 2):
        P = random_polytope(rng, n)
        M = rng.normal(size=(n, n))
        t = rng.normal(size=n)
        img = P.affine_map(M, t)
        for d in directions(rng, n):
            assert lp_support(img.A, img.b, d) == pytest.approx(vertex_support(P.vertices, M.T @ d) + d @ t, abs=1e-6)
        pre = img.preimage(M, t)
        assert pre.equals(P, tol=1e-6)
        # singular map: a projection onto the first coordinate
        proj = P.affine_map(np.eye(n)[:1])
        assert proj.support(np.ones(1)) == pytest.approx(vertex_support(P.vertices, np.eye(n)[0]), abs=1e-7)


@pytest.mark.parametrize("n", [2, 3])
def test_intersection_and_hull(n, rng):
    for _ in range(CASES_PER_DIM // 2):
        P, Q = random_polytope(rng, n), random_polytope(rng, n)
        I = P & Q
        H = convex_hull(P, Q)
        pts = rng.normal(size=(50, n))
        np.testing.assert_array_equal(I.contains(pts), P.contains(pts) & Q.contains(pts))
        assert P.issubset(H) and Q.issubset(H)
        if not I.is_empty:
            assert I.issubset(P) and I.issubset(Q)


def test_volume_and_chebyshev_center():
    B = Box([-1, -2, 0], [1, 2, 3])
    assert B.volume() == pytest.approx(24.0)
    c, r = B.chebyshev_center()
    assert r == pytest.approx(1.0)
    assert B.contains(c)
    assert Box([0], [2.5]).volume() == pytest.approx(2.5)
    tri = Polytope.from_vertices([[0, 0], [1, 0], [0, 1]])
    assert tri.volume() == pytest.approx(0.5)


# ----------------------------------------------------------------------- degenerate cases
def test_empty_set():
    E = Polytope([[1.0], [-1.0]], [-1.0, -1.0])  # x <= -1 and x >= 1
    assert E.is_empty
    assert E.volume() == 0.0
    assert E.issubset(Box([0], [1]))
    assert E.support([1.0]) == -np.inf
    assert (E + Box([0], [1])).is_empty
    with pytest.raises(EmptySetError):
        E.chebyshev_center()
    with pytest.raises(EmptySetError):
        Box([0], [1]).pontryagin_difference(E)
    with pytest.raises(EmptySetError):
        Polytope.from_vertices(np.zeros((0, 2)))
    assert Box([0, 0], [1, 1]).pontryagin_difference(Box([0, 0], [2, 2])).is_empty


def test_point_and_lower_dimensional_sets():
    pt = Polytope.from_vertices([[1.0, 2.0]])
    assert not pt.is_empty and pt.is_bounded
    np.testing.assert_allclose(pt.vertices, [[1.0, 2.0]])
    assert pt.volume() == 0.0
    seg = Polytope.from_vertices([[0, 0], [1, 1], [0.5, 0.5]])
    assert len(seg.vertices) == 2
    assert seg.volume() == 0.0
    assert seg.contains([0.25, 0.25]) and not seg.contains([0.25, 0.3])
    S = Box([-1, -1], [1, 1]) + seg
    assert S.volume() == pytest.approx(4 + 2 * np.sqrt(2) * np.sqrt(2))  # square swept along a diagonal
    flat = Polytope.from_vertices([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert flat.volume() == 0.0 and flat.support([0, 0, 1]) == pytest.approx(0.0, abs=1e-9)


def test_unbounded_polyhedron():
    H = Polytope([[1.0, 0.0]], [1.0])  # half-plane
    assert not H.is_bounded and not H.is_empty
    assert H.support([1.0, 0.0]) == pytest.approx(1.0)
    assert H.support([0.0, 1.0]) == np.inf
    with pytest.raises(UnboundedSetError):
        H.vertices
    with pytest.raises(UnboundedSetError):
        H.volume()
    with pytest.raises(UnboundedSetError):
        H + Box([0, 0], [1, 1])
    with pytest.raises(UnboundedSetError):
        Box([0, 0], [1, 1]).pontryagin_difference(H)
    D = H.pontryagin_difference(Box([-1, -1], [1, 1]))  # unbounded minuend is fine
    assert D.support([1.0, 0.0]) == pytest.approx(0.0)


def test_near_parallel_facets():
    eps = 1e-9
    A = np.array([[1, 0], [1, eps], [-1, 0], [0, 1], [0, -1]], float)
    P = Polytope(A, [1, 1, 1, 1, 1]).remove_redundancy()
    assert P.equals(Box([-1, -1], [1, 1]), tol=1e-7)
    assert P.volume() == pytest.approx(4.0, abs=1e-6)


def test_redundancy_removal_keeps_the_set(rng):
    for _ in range(30):
        P = random_polytope(rng, 2)
        extra = rng.normal(size=(5, 2))
        Q = Polytope(np.vstack([P.A, extra]), np.concatenate([P.b, P.support(extra) + rng.uniform(0, 1, 5)]))
        R = Q.remove_redundancy()
        assert R.equals(P, tol=1e-7)
        assert R.n_constraints <= P.n_constraints


def test_duck_typed_pytope_boundary():
    class FakePytope:  # pytope.Polytope exposes A, b (and V)
        A = np.array([[1.0], [-1.0]])
        b = np.array([[2.0], [1.0]])

    from casadi_rmpc.sets import as_polytope

    P = as_polytope(FakePytope())
    assert P.equals(Box([-1.0], [2.0]))


def test_json_round_trip():
    P = Polytope.from_vertices([[0, 0], [2, 0], [0, 1]])
    assert Polytope.from_dict(P.to_dict()).equals(P)
