"""Chapter 6: set-membership parameter sets, the robust adaptive MPC (6.15) and its closed loop.

Every set result is checked independently (containment of the truth by its inequalities,
inclusions by support LPs); the QP's robustness by sampling disturbances and offsets against its
own policy; the compiled backend against the interpreted solver.
"""

import numpy as np
import pytest
from independent import lp_support

from casadi_rmpc.algorithms import set_membership_ampc as sm
from casadi_rmpc.errors import EmptySetError, InvalidArgumentError, NonFiniteError
from casadi_rmpc.formulations import offset_adaptive_mpc, offset_terminal_set
from casadi_rmpc.formulations.problems import p6_7, p6_23
from casadi_rmpc.learning import LPVParameterSet, OffsetParameterSet, lms_estimate, rate_bounds
from casadi_rmpc.plants import OffsetPlant
from casadi_rmpc.runtime import AdaptiveController, MPCController
from casadi_rmpc.scenarios import _ch6
from casadi_rmpc.sets import Box, Polytope
from casadi_rmpc.solvers import QPSolver


@pytest.fixture(scope="module")
def e14():
    return sm.offset_setup()


def _offset_data(prob, T, seed, E=None):
    """(x_t, u_t, x_{t+1}, θ_{t+1}) from the offset plant under random inputs."""
    E = prob.E if E is None else np.asarray(E, float)
    plant = OffsetPlant(prob.system, prob.W, E, prob.theta0, prob.rate, seed=seed)
    rng = np.random.default_rng(seed)
    x = plant.reset([0.0, 0.0])
    out = []
    for _ in range(T):
        u = rng.uniform(-1, 1, 1)
        xn = plant.step(u)
        out.append((x, u, xn, plant.theta.copy()))
        x = 0.5 * xn  # keep the state bounded: the learner only sees (x, u, x_next) triples
        plant.x = x.copy()
    return out


def _learner(prob, form, E=None):
    s = prob.system
    return OffsetParameterSet(s.A, s.B, prob.E if E is None else E, prob.w_bar, prob.Omega,
                              rate_set=prob.rate_set, form=form)


def test_rate_bounds_are_the_lps_of_6_5():
    prob = p6_23()
    lo, hi = rate_bounds(np.eye(2), prob.rate_set)
    assert np.allclose(lo, -0.05) and np.allclose(hi, 0.05)
    lo, hi = rate_bounds([[1.0, 0.5], [0.0, 1.0]], prob.rate_set)
    assert np.allclose(hi, [0.075, 0.05]) and np.allclose(lo, [-0.075, -0.05])


@pytest.mark.parametrize("E", [None, [[1.0, 0.5], [0.0, 1.0]]])
def test_truth_stays_inside_both_forms(E):
    """Prop. 6.1 for both forms. With E = I both are boxes and equal; otherwise neither contains
    the other (the text inflates each row by its own rate bound, the template propagates Θ_t ⊕ 𝒫
    exactly and then takes the box hull), but both contain the truth."""
    prob = p6_23()
    grow, tmpl = _learner(prob, "growing", E), _learner(prob, "template", E)
    for x, u, xn, theta in _offset_data(prob, 20, 3, E):
        assert grow.update(x, u, xn).status == "ok" and tmpl.update(x, u, xn).status == "ok"
        G = grow.set
        assert np.all(G.A @ theta <= G.b + 1e-9)  # the truth, by the rows themselves
        assert np.all(tmpl.T @ theta <= tmpl.offsets + 1e-9)
        if E is None:
            assert G.issubset(tmpl.set, tol=1e-7) and tmpl.set.issubset(G, tol=1e-7)  # support LPs
    assert grow.facets == prob.Omega.n_constraints + 4 * 20  # (6.7): 2n rows per measurement
    if E is None:  # E = I: every set is a box, the template is exact
        assert np.isclose(grow.set.volume(), tmpl.set.volume())


@pytest.mark.parametrize("form", ["growing", "template"])
def test_predicted_sets_are_nested_prop_6_3(form):
    prob = p6_23()
    N = 6
    L = _learner(prob, form)
    data = _offset_data(prob, 8, 5)
    before = L.predicted(N)
    for x, u, xn, _ in data:
        L.update(x, u, xn)
        after = L.predicted(N)
        # Θ_{k|t+1} ⊆ Θ_{k|t} for k = t+1..t+N-1, and Θ_{t+N|t+1} ⊆ Ω
        for k in range(N - 1):
            assert after[k].issubset(before[k + 1], tol=1e-7)
        assert after[N - 1].issubset(prob.Omega, tol=1e-7)
        before = after


@pytest.mark.parametrize("form", ["growing", "template"])
def test_inconsistent_measurement_is_flagged_not_emptied(form):
    prob = p6_23()
    L = _learner(prob, form)
    rec = L.update([0.0, 0.0], [0.0], [5.0, 5.0])  # needs θ ≈ 5 ∉ Ω: model or W violated
    assert rec.status == "inconsistent" and L.inconsistent_steps == 1
    assert not L.set.is_empty and L.set.issubset(prob.Omega, tol=1e-9)


def test_bad_input_raises():
    prob = p6_23()
    s = prob.system
    with pytest.raises(InvalidArgumentError, match="ν̲ > ν̄"):
        OffsetParameterSet(s.A, s.B, np.eye(2), prob.w_bar, prob.Omega, nu_bounds=([0.1, 0.0], [0.0, 0.0]))
    with pytest.raises(EmptySetError):
        rate_bounds(np.eye(2), Polytope(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0])))
    with pytest.raises(InvalidArgumentError, match="inside Omega"):
        OffsetParameterSet(s.A, s.B, np.eye(2), prob.w_bar, prob.Omega, rate_set=prob.rate_set,
                           Theta0=Box([-1, -1], [1, 1]))
    with pytest.raises(NonFiniteError):
        OffsetParameterSet(s.A, s.B, np.eye(2), prob.w_bar, prob.Omega, rate_set=prob.rate_set,
                           form="template").update([0.0, np.nan], [0.0], [0.0, 0.0])
    with pytest.raises(InvalidArgumentError, match="form"):
        OffsetParameterSet(s.A, s.B, np.eye(2), prob.w_bar, prob.Omega, rate_set=prob.rate_set, form="grown")
    with pytest.raises(InvalidArgumentError, match="rate_set"):
        OffsetParameterSet(s.A, s.B, np.eye(2), prob.w_bar, prob.Omega, nu_bounds=([0, 0], [0, 0]), form="template")


def test_lms_estimate_prop_6_2_for_a_constant_offset():
    """(6.11) with Δθ = 0: Σ||x̃||² <= ||θ̄_0 - θ||²/μ + Σ||w||² along any bounded run."""
    prob = p6_23()
    rng = np.random.default_rng(0)
    A, B, E = prob.system.A, prob.system.B, np.eye(2)
    theta, mu = np.array([0.3, -0.2]), 0.5
    th_bar, lhs, w_sum = np.zeros(2), 0.0, 0.0
    x = np.zeros(2)
    for _ in range(200):
        u = rng.uniform(-1, 1, 1)
        w = rng.uniform(-0.1, 0.1, 2)
        x_pred = A @ x + B @ u + E @ th_bar
        xn = A @ x + B @ u + E @ theta + w
        lhs += np.sum((A @ x + B @ u + E @ theta - x_pred) ** 2)
        w_sum += np.sum(w ** 2)
        th_bar = lms_estimate(th_bar, E, xn, x_pred, mu, prob.Omega)
        assert prob.Omega.contains(th_bar)
        x = 0.3 * xn
    assert lhs <= np.sum(theta ** 2) / mu + w_sum
    with pytest.raises(InvalidArgumentError, match="μ"):
        lms_estimate(th_bar, E, x, x, 1.0, prob.Omega)


def test_lpv_update_contains_truth_and_vertex_hull_matches_lps():
    prob = p6_7()
    grow, tmpl = (LPVParameterSet(prob.A0, prob.B0, prob.A_list, prob.B_list, prob.W, prob.Theta0,
                                  form=f) for f in ("growing", "template"))
    A, B = sm.true_model(prob)
    rng = np.random.default_rng(2)
    x = np.array([0.8, -0.8])
    for _ in range(30):
        u = rng.uniform(-1, 1, 1)
        xn = A @ x + B @ u + rng.choice([-0.2, 0.2], 2)
        for L in (grow, tmpl):
            assert L.update(x, u, xn).status == "ok"
            assert L.contains(prob.theta_true)
        assert grow.set.issubset(tmpl.set, tol=1e-7)
        # the vectorized vertex enumeration against one LP per template row
        Ab = np.vstack([tmpl.T, grow.set.A])
        bb = np.concatenate([tmpl.offsets, grow.set.b])
        via_lp = Polytope(Ab, bb).support(tmpl.T)
        assert np.allclose(tmpl._hull_by_vertices(Ab, bb), via_lp, atol=1e-7)
        x = np.clip(xn, -1, 1)
    assert tmpl.set.volume() < prob.Theta0.volume() * 0.5


def test_terminal_set_6_16_is_empty_with_the_texts_gain(e14):
    prob = p6_23()
    s = prob.system
    K10, _ = s.lqr(np.eye(2), np.array([[10.0]]))
    with pytest.raises(EmptySetError, match="6.16"):
        offset_terminal_set(s, K10, prob.W, prob.E, prob.Omega, prob.X, prob.U)
    _, K, XN, r_lqr, _, _ = e14
    assert r_lqr == 3.0
    # (6.16) verified independently by LPs on XN's own rows: A_K XN ⊕ (W ⊕ Ω) ⊆ XN, XN ⊆ X, K XN ⊆ U
    AK = s.A + s.B @ K
    for h_row, b_row in zip(XN.A, XN.b):
        worst = lp_support(XN.A, XN.b, AK.T @ h_row) + 0.6 * np.abs(h_row).sum()  # W ⊕ Ω = box of 0.6
        assert worst <= b_row + 1e-7
    for h_row, b_row in zip(prob.X.A, prob.X.b):
        assert lp_support(XN.A, XN.b, h_row) <= b_row + 1e-7
    assert lp_support(XN.A, XN.b, K.ravel()) <= 4 + 1e-7 and lp_support(XN.A, XN.b, -K.ravel()) <= 4 + 1e-7


def test_qp_policy_is_robust_by_sampling(e14):
    """At the optimum, the predicted policy keeps every sampled (w, θ) trajectory feasible."""
    prob, K, XN, _, _, d = e14
    L = _learner(prob, "template")
    for x, u, xn, _ in _offset_data(prob, 3, 1):
        L.update(x, u, xn)
    N = prob.N
    c = L.predicted_offsets(N)
    x0 = prob.x_S
    sol = QPSolver(d, plugin="highs").solve(x0, theta_offsets=c.ravel())
    assert sol.success
    v = np.asarray(sol.plan["v"]).reshape(N, 1)
    Mv = np.asarray(sol.plan["M"]).ravel()
    M, i = {}, 0
    for blk in d.mpc.policy_blocks:
        M[blk] = Mv[i:i + 2].reshape(2, 1, order="F").T  # nu x nx, column-major
        i += 2
    A, B = prob.system.A, prob.system.B
    rng = np.random.default_rng(0)
    for _ in range(300):
        ds = []
        x = x0.copy()
        for k in range(N):
            uk = v[k] + sum(M[(k, j)] @ ds[j] for j in range(k))
            assert prob.U.contains(uk, tol=1e-6)
            if k > 0:
                assert prob.X.contains(x, tol=1e-6)
            hi, lo = c[k][:2], -c[k][2:]
            theta = rng.uniform(lo, hi)
            w = rng.choice([-0.1, 0.1], 2)
            ds.append(w + theta)
            x = A @ x + B @ uk + ds[-1]
        assert XN.contains(x, tol=1e-6)


def test_split_and_merged_duals_agree(e14):
    """The closed-form merged dual (box W ⊕ box Θ) against the LP dual over a non-box template."""
    prob, K, XN, _, _, d = e14
    T = np.vstack([np.eye(2), -np.eye(2), [[1.0, 1.0]]])  # a redundant row: not a box template
    d2 = offset_adaptive_mpc(prob.system, K, prob.W, prob.X, prob.U, E=prob.E, Omega=prob.Omega,
                             N=prob.N, Q=prob.Q, R=prob.R, terminal_set=XN, theta_normals=T)
    assert "LP dual" in d2.info["theta_representation"] and "merged" in d.info["theta_representation"]
    c = np.tile([0.3, 0.1, 0.2, 0.4], (prob.N, 1))
    c2 = np.hstack([c, np.full((prob.N, 1), 10.0)])
    s1 = QPSolver(d, plugin="highs").solve(prob.x_S, theta_offsets=c.ravel())
    s2 = QPSolver(d2, plugin="highs").solve(prob.x_S, theta_offsets=c2.ravel())
    assert s1.success and s2.success
    assert np.isclose(s1.u[0], s2.u[0], atol=1e-4)


def test_compiled_backend_tracks_learned_offsets(e14, tmp_path):
    """The warm DAQP library (rows re-factored in place when Θ moves) against interpreted HiGHS."""
    from casadi_rmpc.codegen import compile_solver

    prob, *_, d = e14
    cs = compile_solver(d, tmp_path)
    ref = QPSolver(d, plugin="highs")
    L = _learner(prob, "template")
    updates0 = cs.matrix_updates
    x = prob.x_S
    for xa, u, xn, _ in _offset_data(prob, 8, 4):
        L.update(xa, u, xn)
        c = L.predicted_offsets(prob.N).ravel()
        a, b = cs.solve(x, theta_offsets=c), ref.solve(x, theta_offsets=c)
        assert a.success and b.success and a.solver == "daqp-warm"
        assert np.allclose(a.u, b.u, atol=1e-5) and np.isclose(a.objective, b.objective, rtol=1e-5, atol=1e-6)
    assert cs.matrix_updates - updates0 == 8


def test_adaptive_controller_contract(e14):
    prob, *_, d = e14
    with pytest.raises(InvalidArgumentError, match="update"):
        AdaptiveController(MPCController(QPSolver(d)), object(), lambda L: {})
    with pytest.raises(InvalidArgumentError, match="together"):
        AdaptiveController(MPCController(QPSolver(d)), _learner(prob, "template"), lambda L: {}, rebuild=lambda L: None)


def test_e14_closed_loop_guarantees(e14):
    """Prop. 6.1 and Theorem 6.1 in closed loop: 5 runs, truth inside, no violation, no rebuild."""
    prob, *_, d = e14
    solver = QPSolver(d, plugin="highs")
    out = _ch6.e14_monte_carlo(solver, prob, 5, 12, 7, prob.X, prob.U)
    assert out["theta_contains_truth"] and out["truth_checks"] == 5 * 12
    mc = out["mc"]
    assert mc["state_violations"] == 0 and mc["input_violations"] == 0 and mc["infeasible_steps"] == 0
