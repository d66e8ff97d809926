"""Chapter 5: the QC envelope, the SDP bound (5.10), the QP (5.14) and the terminal set (5.13),
each checked independently (sampling the true d, LP containment, the policy's own rollouts)."""

import numpy as np
import pytest
from independent import lp_support

from casadi_rmpc.algorithms.lipschitz_ampc import LipschitzAMPC, LipschitzProblem
from casadi_rmpc.errors import InconsistentDataError, InvalidArgumentError
from casadi_rmpc.learning.lipschitz import LipschitzData, box_ellipse, point_qc_matrix, qc_matrix

pytest.importorskip("cvxpy")
d_true = LipschitzProblem.d


def _data(k, seed=0, L=0.05):
    rng = np.random.default_rng(seed)
    D = LipschitzData(2, L)
    for x in rng.uniform([-1, -1], [1.5, 3], (k, 2)):
        D.add(x, d_true(x))
    return D


def test_qc_envelope_contains_the_graph():
    """Prop. 5.1 / Cor. 5.1: every (x, d(x)) satisfies the QC of every sample."""
    D = _data(10)
    rng = np.random.default_rng(1)
    for x in rng.uniform(-3, 3, (200, 2)):
        z = np.r_[x, d_true(x), 1.0]
        for xi, di in zip(D.X, D.D):
            assert z @ qc_matrix(xi, di, D.L) @ z <= 1e-12
            zp = np.r_[d_true(x), 1.0]
            assert np.isclose(zp @ point_qc_matrix(x, xi, di, D.L) @ zp, z @ qc_matrix(xi, di, D.L) @ z)
        assert D.range_contains(x, d_true(x))


def test_inconsistent_lipschitz_constant_is_reported():
    D = LipschitzData(2, 0.01)  # d is 0.05-Lipschitz: 0.01 is too small
    D.add([0.0, 0.0], d_true([0.0, 0.0]))
    with pytest.raises(InconsistentDataError, match="too small"):
        D.add([0.0, 2.0], d_true([0.0, 2.0]))
    with pytest.raises(InvalidArgumentError, match="Lipschitz"):
        LipschitzData(2, 0.0)


def test_point_and_set_bounds_contain_the_truth_and_tighten():
    c = LipschitzAMPC(budget=None, capacity=32)
    rng = np.random.default_rng(2)
    traces = []
    xq = np.array([0.5, 0.5])
    for x in rng.uniform([-1, -1], [1.5, 3], (12, 2)):
        c.data.add(x, d_true(x))
        E = c.point_bound(xq)
        assert E is not None and E.contains(d_true(xq))
        traces.append(E.trace)
    assert all(b <= a + 2e-5 for a, b in zip(traces, traces[1:]))  # more data, no larger bound
    lo, hi = np.array([-0.5, 0.0]), np.array([1.0, 2.0])
    E = c.set_bound(lo, hi)
    cx, q = box_ellipse(lo, hi)
    S = rng.uniform(cx - 3, cx + 3, (4000, 2))
    S = S[np.einsum("ij,jk,ik->i", S - cx, q, S - cx) <= 1.0][:500]  # points of the ellipsoid 𝒳
    blo, bhi = E.bounds()
    for x in S:
        assert E.contains(d_true(x), tol=1e-6)
        assert np.all(blo - 1e-7 <= d_true(x)) and np.all(d_true(x) <= bhi + 1e-7)  # (5.11)


def test_data_budget_picks_the_nearest_samples():
    D = _data(30)
    idx = D.nearest([0.0, 0.0], 5)
    dist = np.linalg.norm(D.X, axis=1)
    assert set(idx) == set(np.argsort(dist)[:5])
    assert len(D.nearest([0.0, 0.0], None)) == 30


@pytest.fixture(scope="module")
def explored():
    c = LipschitzAMPC(budget=10)
    js = c.explore(np.random.default_rng(0))
    return c, js


def test_terminal_set_5_13_is_robust_invariant(explored):
    c, _ = explored
    XN = c.terminal
    AK = c.system.A + c.system.B @ c.K
    lo, hi = c._Pd_bounds
    mid, rad = (lo + hi) / 2, (hi - lo) / 2
    for h, b in zip(XN.A, XN.b):
        assert lp_support(XN.A, XN.b, AK.T @ h) + h @ mid + np.abs(h) @ rad <= b + 1e-7
    for h, b in zip(c.X.A, c.X.b):
        assert lp_support(XN.A, XN.b, h) <= b + 1e-7
    for h, b in zip(c.U.A, c.U.b):
        assert lp_support(XN.A, XN.b, (h @ c.K).ravel()) <= b + 1e-7


def test_qp_policy_is_robust_by_sampling(explored):
    """(5.14) at x_S: the predicted policy keeps every sampled d-sequence inside X, U and X_N."""
    c, _ = explored
    x0 = np.array(c.problem.x_S)
    boxes = c.horizon_boxes(x0, commit=False)
    sol = c.solver.solve(x0, d_offsets=c._offsets(boxes))
    assert sol.success
    d = c.solver.declaration
    N = c.problem.N
    v = np.asarray(sol.plan["v"]).reshape(N, 1)
    Mv = np.asarray(sol.plan["M"]).ravel()
    M = {blk: Mv[2 * i:2 * i + 2].reshape(1, 2) for i, blk in enumerate(d.mpc.policy_blocks)}
    A, B = c.system.A, c.system.B
    rng = np.random.default_rng(3)
    for _ in range(300):
        x, ds = x0.copy(), []
        for k in range(N):
            u = v[k] + sum(M[(k, j)] @ ds[j] for j in range(k))
            assert c.U.contains(u, tol=1e-6)
            lo, hi = boxes[k]
            ds.append(rng.choice([0, 1], 2) * (hi - lo) + lo)
            x = A @ x + B @ u + ds[-1]
            assert c.X.contains(x, tol=1e-6)
        assert c.terminal.contains(x, tol=1e-6)


def test_closed_loop_theorem_5_1(explored):
    c, js = explored
    assert js["j_terminal_nonempty"] <= js["j_feasible_at_x_S"]
    recs = c.run(8, refresh=4)
    X = np.array([r.x for r in recs] + [c.final_state])
    assert all(r.status == "optimal" for r in recs) and all(r.truth_in_first_box for r in recs)
    assert np.all(c.X.contains(X, tol=1e-9))
    assert np.all(c.U.contains(np.array([r.u for r in recs]), tol=1e-9))


def _old_run(c, T, refresh):
    """The hand-written closed loop of Algorithm 3 before ``run_loop`` (the reference)."""
    A, B = c.system.A, c.system.B
    x = np.array(c.problem.x_S, float)
    out = []
    for t in range(T):
        if refresh and t > 0 and t % refresh == 0:
            c.refresh_terminal()
        u, rec = c.step(x, d_true)
        out.append(rec)
        if not np.all(np.isfinite(u)):
            break
        x = A @ x + B @ u + d_true(x)
    return out, x


def test_closed_loop_on_run_loop_equals_the_old_loop():
    """LipschitzAMPC.run on run_loop gives the old loop's states, inputs, statuses and boxes
    (two learners explored from the same seed, one per loop)."""
    a, b = LipschitzAMPC(budget=10), LipschitzAMPC(budget=10)
    a.explore(np.random.default_rng(1))
    b.explore(np.random.default_rng(1))
    new = a.run(9, refresh=3)
    old, x_last = _old_run(b, 9, 3)
    assert len(new) == len(old)
    for r, q in zip(new, old):
        assert (r.x, r.u, r.status, r.truth_in_first_box, r.boxes) == (q.x, q.u, q.status, q.truth_in_first_box, q.boxes)
    np.testing.assert_array_equal(a.final_state, x_last)
