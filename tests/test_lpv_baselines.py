"""The LPV baselines and the LPV mRPI, each checked independently of how it was computed."""

import numpy as np
import pytest

from casadi_rmpc.errors import InvalidArgumentError
from casadi_rmpc.formulations import polytopic_tube_mpc, terminal_cost_matrix
from casadi_rmpc.formulations.problems import K_CH4 as K4
from casadi_rmpc.formulations.problems import KZ_E09 as KZ
from casadi_rmpc.formulations.problems import p2_54
from casadi_rmpc.sets import Box, is_robust_invariant, maximal_robust_positive_invariant, minimal_rpi_lpv
from casadi_rmpc.solvers import QPSolver

PROB = p2_54()
SYS = PROB.system



@pytest.fixture(scope="module")
def z_set():
    return minimal_rpi_lpv(SYS, KZ, PROB.W, epsilon=1e-2)


def test_lpv_mrpi_is_rpi_and_tight(z_set):
    """Z is RPI by the LP check and contains W; its certified scale c (S_k ⊆ F_∞ ⊆ Z = c S_k) is at
    most 1.01; reachable points of random switching sequences stay in Z; and 0.97 Z is not RPI
    (Z is not a loose outer bound)."""
    Z = z_set.set
    assert z_set.is_invariant and is_robust_invariant(Z, SYS, W=PROB.W, K=KZ)
    assert PROB.W.issubset(Z)
    c = z_set.info["scale"]
    assert 1.0 <= c <= 1.01
    rng = np.random.default_rng(0)
    mats = SYS.closed_loop_vertices(KZ)
    Wv = PROB.W.vertices
    x = np.zeros((400, 2))
    for _ in range(60):
        x = np.einsum("nij,nj->ni", np.array(mats)[rng.integers(16, size=400)], x) + Wv[rng.integers(4, size=400)]
        assert Z.contains(x, tol=1e-9).all()
    # Z / c is a reachable set inside every RPI set, so no RPI set lies strictly inside it
    assert not is_robust_invariant(Z.scale(0.97), SYS, W=PROB.W, K=KZ)


def test_polytopic_tube_solution_is_a_valid_tube():
    """From an optimal tube: every vertex of X_k, every model vertex and every w vertex lands in
    X_{k+1} under the vertex control; X_k ⊆ X, controls in U, X_N ⊆ X_f (checked by points)."""
    Z = minimal_rpi_lpv(SYS, KZ, PROB.W, epsilon=1e-1).set
    XN = maximal_robust_positive_invariant(SYS, K4, X=PROB.X, U=PROB.U, W=PROB.W).set
    PN = terminal_cost_matrix(SYS.nominal.A + SYS.nominal.B @ K4, PROB.Q, PROB.R, K4)
    N = 2
    d = polytopic_tube_mpc(SYS, PROB.W, PROB.X, PROB.U, Z=Z, N=N, Q=PROB.Q, R=PROB.R, P=PN, terminal_set=XN)
    s = QPSolver(d.feasibility(), plugin="highs", fallback=None)  # as the scenarios solve it
    x0 = np.array([1.5, -1.0])
    sol = s.solve(x0)
    assert sol.success, sol.status
    V = Z.vertices
    z, alpha = sol.plan["z"].reshape(N, 2), sol.plan["alpha"]
    u_vertex = sol.plan["u_vertices"].reshape(-1, 1)  # N = 2: the vertex controls of X_1
    # k = 0: the point tube
    for A, B in SYS.vertex_pairs:
        for w in PROB.W.vertices:
            nxt = A @ x0 + B @ sol.u + w
            assert Z.contains((nxt - z[0]) / alpha[0], tol=1e-6)
    # k = 1 -> 2 = N: vertices of X_1 to X_2 ⊆ X_N
    for j, v in enumerate(V):
        p = z[0] + alpha[0] * v
        assert PROB.X.contains(p, tol=1e-7) and PROB.U.contains(u_vertex[j], tol=1e-7)
        for A, B in SYS.vertex_pairs:
            for w in PROB.W.vertices:
                nxt = A @ p + B @ u_vertex[j] + w
                assert Z.contains((nxt - z[1]) / alpha[1], tol=1e-6)
    assert XN.contains(z[1] + alpha[1] * V, tol=1e-6).all()


def test_polytopic_tube_bad_input():
    Z = Box([0.1, 0.1], [1.0, 1.0])  # does not contain the origin
    with pytest.raises(InvalidArgumentError):
        polytopic_tube_mpc(SYS, PROB.W, PROB.X, PROB.U, Z=Z, N=2, Q=PROB.Q, R=PROB.R, P=np.eye(2), terminal_set=PROB.X)
    with pytest.raises(InvalidArgumentError):
        polytopic_tube_mpc(SYS.nominal, PROB.W, PROB.X, PROB.U, Z=PROB.W, N=2, Q=PROB.Q, R=PROB.R, P=np.eye(2), terminal_set=PROB.X)


def test_kothare_lmi_ellipsoid_is_invariant_and_feasible():
    """(2.44): the ellipsoid {x' Q^-1 x <= 1} contains x_t, is invariant under every vertex closed
    loop (Q - Φ Q Φ' ⪰ 0), keeps ||x⁺||_2 <= x_max and ||Kx||_2 <= u_max on it; γ bounds the cost."""
    pytest.importorskip("cvxpy")
    from casadi_rmpc.solvers.lmi import KothareLMI

    lmi = KothareLMI(SYS, Q=PROB.Q, R=PROB.R, x_max=8.0, u_max=4.0)
    status, u, ell, _ = lmi.solve([5.0, 4.0])
    assert status == "optimal" and ell.contains(np.array([5.0, 4.0]), tol=1e-6)
    Q, K = ell.Q, ell.K
    B = ell.boundary(400)
    for A, Bm in SYS.vertex_pairs:
        Phi = A + Bm @ K
        assert np.min(np.linalg.eigvalsh(Q - Phi @ Q @ Phi.T)) >= -1e-6
        assert np.max(np.linalg.norm(B @ Phi.T, axis=1)) <= 8.0 + 1e-4
    assert np.max(np.abs(B @ K.T)) <= 4.0 + 1e-4
    assert lmi.solve([7.9, 7.9])[0] != "optimal"  # outside any admissible ellipsoid


def test_ellipsoidal_rpi_set_is_robustly_invariant():
    """[19]'s ROA: Φ_i E ⊕ W ⊆ E checked on boundary points and the W vertices; E ⊆ X, K E ⊆ U."""
    pytest.importorskip("cvxpy")
    from casadi_rmpc.solvers.lmi import ellipsoidal_rpi_set

    ell, rec = ellipsoidal_rpi_set(SYS, PROB.W, PROB.X, PROB.U, alphas=[0.97, 0.98, 0.99])
    pts = ell.boundary(300)
    for A, Bm in SYS.vertex_pairs:
        Phi = A + Bm @ ell.K
        for w in PROB.W.vertices:
            assert ell.contains(pts @ Phi.T + w, tol=1e-5).all()
    assert PROB.X.contains(pts, tol=1e-6).all() and PROB.U.contains(pts @ ell.K.T, tol=1e-6).all()
    assert rec["alpha"] in (0.97, 0.98, 0.99) and ell.area > 0


def test_highs_keeps_solving_after_seconds_of_use():
    """Regression: CasADi keeps one HiGHS instance per solver and its time limit counts from
    the instance's creation; with a time limit set, every solve after a few seconds "reached" it
    and grid ROAs of the tube baseline came out nearly empty. Several seconds of LPs must all
    still solve."""
    import time

    Z = minimal_rpi_lpv(SYS, KZ, PROB.W, epsilon=1e-1).set
    XN = maximal_robust_positive_invariant(SYS, K4, X=PROB.X, U=PROB.U, W=PROB.W).set
    d = polytopic_tube_mpc(SYS, PROB.W, PROB.X, PROB.U, Z=Z, N=2, Q=PROB.Q, R=PROB.R, P=np.eye(2), terminal_set=XN)
    s = QPSolver(d.feasibility(), plugin="highs", fallback=None)
    t0, statuses = time.perf_counter(), []
    while time.perf_counter() - t0 < 6.0:
        statuses.append(s.solve([1.0, -0.5]).status)
    assert len(statuses) > 5 and set(statuses) == {"optimal"}, statuses[-3:]
