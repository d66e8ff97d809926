"""Chapter 8: constraint estimates, the Prop. 8.1 certificate, the terminal set (8.3) and
Algorithm 6 in closed loop. Set results are checked independently (LPs, sampling)."""

import numpy as np
import pytest
from independent import lp_support

from casadi_rmpc.algorithms.icl import ICLMPC, run_algorithm6, validate
from casadi_rmpc.errors import InvalidArgumentError
from casadi_rmpc.learning.constraints import (
    IterationCertificate,
    SVMConstraintEstimate,
    convex_hull_estimate,
    iterations_required,
)
from casadi_rmpc.sets import Box, Polytope

pytest.importorskip("sklearn")


def test_iterations_required_prop_8_1():
    assert iterations_required(0.3, 1e-7) == 46 and iterations_required(0.5, 1e-7) == 24
    for eps in (0.0, 1.0, -0.1, 1.5):
        with pytest.raises(InvalidArgumentError, match="ε"):
            iterations_required(eps, 1e-7)
    with pytest.raises(InvalidArgumentError, match="beta"):
        iterations_required(0.3, 0.0)


def test_certificate_counts_and_resets():
    c = IterationCertificate(0.5, 0.25)  # N_it = ceil(ln 4 / ln 2) = 2
    assert c.required == 2
    c.record(1, True)
    c.record(2, False)
    assert c.count == 0 and c.resets == [2] and not c.certified
    c.record(3, True)
    c.record(4, True)
    assert c.certified and c.to_dict()["resets"] == [2]


def _true_3d():
    known = Box(-5 * np.ones(3), 5 * np.ones(3))
    return known, known.intersect(Polytope(np.array([[1.0, 1.0, 1.0]]), np.array([4.0])))


def test_hull_estimate_is_an_inner_approximation():
    """(8.13) ⊆ Z (Prop. 8.2) for feasible data of a convex Z containing 0, in 3-D."""
    known, true = _true_3d()
    rng = np.random.default_rng(0)
    pts = rng.uniform(-5, 5, (400, 3))
    P = convex_hull_estimate(pts[true.contains(pts)], known)
    assert P.contains(np.zeros(3))
    for h, b in zip(true.A, true.b):  # support LPs on P's own rows
        assert lp_support(P.A, P.b, h) <= b + 1e-7


@pytest.mark.parametrize("extraction", ["hull", "template"])
def test_svm_estimate_in_three_dimensions(extraction):
    """The SVM polytope (8.10) works in n = 3: bounded, inside the known set, close to Z."""
    known, true = _true_3d()
    rng = np.random.default_rng(1)
    X = rng.uniform(-5, 5, (600, 3))
    est = SVMConstraintEstimate(known, n_test=2000, extraction=extraction, C=10.0).fit(X, true.contains(X))
    P = est.polytope(np.random.default_rng(2))
    assert est.fallback is None and P.is_bounded and P.issubset(known, tol=1e-7)
    S = rng.uniform(-5, 5, (20000, 3))  # intersection over union by sampling
    inP, inZ = P.contains(S), true.contains(S)
    assert (inP & inZ).sum() / (inP | inZ).sum() > 0.8
    if extraction == "template":
        assert np.allclose(est.offsets(np.random.default_rng(2)), P.support(est.normals))


def test_svm_fallbacks_never_give_an_empty_set():
    known = Box([-20, -20], [20, 20])
    est = SVMConstraintEstimate(known).fit([[1.0, 1.0], [2.0, -3.0]], [True, True])
    assert est.fallback == "known set: one class only" and est.polytope(np.random.default_rng(0)).equals(known)
    # only a tiny feasible cluster: no test point is classified feasible -> the feasible data hull
    rng = np.random.default_rng(0)
    far = rng.uniform(-20, 20, (300, 2))
    near = rng.uniform(-0.05, 0.05, (3, 2))
    est = SVMConstraintEstimate(known, n_test=200).fit(np.vstack([far, near]),
                                                      np.r_[np.zeros(300, bool), np.ones(3, bool)])
    P = est.polytope(np.random.default_rng(1))
    assert not P.is_empty and P.contains(np.zeros(2))
    assert est.fallback in (None, "feasible data hull")
    with pytest.raises(InvalidArgumentError, match="extraction"):
        SVMConstraintEstimate(known, extraction="grid")


@pytest.fixture(scope="module")
def ctrl():
    return ICLMPC()


def test_terminal_set_8_3_is_robust_controllable(ctrl):
    """(8.3) by independent LPs: from X_N, u = Kx keeps x and u inside X̂ and U for T - N steps."""
    X_hat = ctrl.true
    XN = ctrl.terminal_set(X_hat)
    A, B, K = ctrl.system.A, ctrl.system.B, ctrl.K
    AK = A + B @ K
    p = ctrl.problem
    for i in range(p.T - p.N + 1):
        Ai = np.linalg.matrix_power(AK, i)
        for h, b in list(zip(X_hat.A, X_hat.b)) + [(r @ K, bb) for r, bb in zip(ctrl.U.A, ctrl.U.b)]:
            h = np.ravel(h)
            reach = sum(p.w_lim * np.abs(np.linalg.matrix_power(AK, m).T @ h).sum() for m in range(i))
            assert lp_support(XN.A, XN.b, Ai.T @ h) + reach <= b + 1e-6


def test_algorithm6_hull_is_safe_in_closed_loop(ctrl):
    """ε = 0: the final set lies inside Z and no validation iteration violates Z (Prop. 8.2, F1)."""
    run = run_algorithm6(ctrl, 0.0, seed=3, max_iterations=30)
    assert "Prop. 8.2" in run.terminated_by
    assert run.final_set.issubset(ctrl.true, tol=1e-7)
    val = validate(ctrl, run.final_set, 15, 0)
    assert val["violations"] == 0 and val["stopped_early"] == 0 and val["scaled"] == 0
    with pytest.raises(InvalidArgumentError, match="epsilon"):
        run_algorithm6(ctrl, 1.0, seed=0)


def test_algorithm6_svm_certifies(ctrl):
    run = run_algorithm6(ctrl, 0.5, seed=4, beta=0.05, max_iterations=40)  # N_it = 5
    assert run.certificate["certified"] and run.certificate["required"] == 5
    assert run.iterations[-1]["j"] >= 5 and not any(it["violated"] for it in run.iterations[-5:])


def _old_iteration(ctrl, ws):
    """The hand-written loop of an ICL iteration before ``run_loop`` (the reference)."""
    p = ctrl.problem
    A, B = ctrl.system.A, ctrl.system.B
    x = np.array(p.x_S, float)
    xs, us, cost, stopped = [x], [], 0.0, ""
    for t in range(p.T):
        sol = ctrl.solver.solve(x)
        if not sol.success:
            stopped = f"(8.2) {sol.status} at t = {t}"
            break
        cost += p.stage_cost(x, sol.u, p.x_ref)
        x = A @ x + B @ sol.u + ws[t]
        xs.append(x)
        us.append(sol.u)
    return np.array(xs), np.array(us).reshape(len(us), -1), cost, stopped


def test_iteration_on_run_loop_equals_the_old_loop(ctrl):
    """ICLMPC.iteration on run_loop gives the old loop's states, inputs, cost and stop,
    with the true constraints and with an estimate that makes (8.2) infeasible on the way."""
    rng = np.random.default_rng(5)
    p = ctrl.problem
    stops = []
    for X_hat in (ctrl.true, ctrl.true.scale(0.6).intersect(ctrl.known)):
        if not ctrl.use(X_hat):
            continue
        for _ in range(3):
            ws = rng.uniform(-p.w_lim, p.w_lim, (p.T, len(p.A)))
            new = ctrl.iteration(ws)
            X, U, cost, stopped = _old_iteration(ctrl, ws)
            np.testing.assert_allclose(new.states, X, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(new.inputs, U, rtol=1e-9, atol=1e-9)
            assert new.cost == pytest.approx(cost, rel=1e-12) and new.stopped == stopped
            stops.append(stopped)
    assert stops
