"""Chapter 4, Algorithm 1: offline bounds, the tightening's sufficiency, Theorems 4.1-4.2, F1, F7."""

import numpy as np
import pytest
import scipy.linalg

from casadi_rmpc.errors import DimensionError, InvalidArgumentError
from casadi_rmpc.formulations import algorithm1, optimized_tightening_mpc, tightening_bounds
from casadi_rmpc.formulations.problems import K_CH4 as K
from casadi_rmpc.formulations.problems import p2_54
from casadi_rmpc.learning import consistent_disturbance
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import ShrinkingHorizonController, simulate
from casadi_rmpc.sets import Box, convex_hull
from casadi_rmpc.solvers import QPSolver, circle_directions, direction_roa
from casadi_rmpc.solvers.qp import Solution

PROB = p2_54()
SYS = PROB.system
N = 3
MODES = ("time_invariant", "time_varying")


@pytest.fixture(scope="module", params=MODES)
def alg(request):
    a = algorithm1(SYS, K, PROB.W, PROB.X, PROB.U, N=N, Q=PROB.Q, R=PROB.R, uncertainty=request.param)
    solvers = [QPSolver(d) for d in a.declarations]
    pts, ok = direction_roa(a.declarations[-1], circle_directions(16))
    assert ok.all()
    return a, solvers, convex_hull(pts[ok])


def _rows(X, XN, n):
    """F^x = diag(I_{n-1} ⊗ H^x, H_N^x) and f^x."""
    return scipy.linalg.block_diag(*([X.A] * (n - 1) + [XN.A])), np.concatenate([X.b] * (n - 1) + [XN.b])


def _random_delta(rng, vertices):
    lam = rng.dirichlet(np.ones(len(vertices)))
    return sum(w * v for w, v in zip(lam, vertices))


@pytest.mark.parametrize("n", [2, 3, 4])
def test_bounds_dominate_sampled_realizations(n, rng):
    """(4.27), (4.31): t_0 >= ||F_i A_δ||_1 and t_w >= ||F_i Ā_v A_Δ||_1 at sampled (A_Δ) sequences,
    constant and switching; and the binomial bounds (4.33)-(4.37) dominate the vertex bounds."""
    XN = algorithm1_terminal()
    b = tightening_bounds(SYS, PROB.X, XN, N=n)
    F, _ = _rows(PROB.X, XN, n)
    Abar = SYS.nominal.A
    worst0, worstw = np.zeros(len(F)), np.zeros(len(F))
    for trial in range(300):
        switching = trial % 2 == 1
        const = Abar + _random_delta(rng, SYS.delta_A)
        As = [Abar + _random_delta(rng, SYS.delta_A) if switching else const for _ in range(n)]
        # block (k, j) of A^w - I for k = 1..n, j < k - 1: A_{k-1} ... A_{j+1}
        Aw = np.zeros((2 * n, 2 * n))
        Ad = np.zeros((2 * n, 2 * n))
        for k in range(1, n + 1):
            for j in range(k - 1):
                Phi = np.eye(2)
                for m in range(j + 1, k):
                    Phi = As[m] @ Phi
                d = k - 1 - j
                Aw[2 * (k - 1):2 * k, 2 * j:2 * j + 2] = Phi
                Ad[2 * (k - 1):2 * k, 2 * j:2 * j + 2] = Phi - np.linalg.matrix_power(Abar, d)
        worst0 = np.maximum(worst0, np.abs(F @ Ad).sum(axis=1))
        worstw = np.maximum(worstw, np.abs(F @ Aw).sum(axis=1))
    assert np.all(worst0 <= b.t0 + 1e-12) and np.all(worstw <= b.tw + 1e-12)
    # the vertex bound is attained (up to the relaxation) by some sample: not vacuous
    assert np.max(worst0) > 0.5 * np.max(b.t0)
    if n >= 3:
        bb = tightening_bounds(SYS, PROB.X, XN, N=n, cutoff=2)
        assert np.all(bb.t0 >= b.t0 - 1e-12) and np.all(bb.tw >= b.tw - 1e-12)
        assert np.any(bb.t0 > b.t0 + 1e-9)


_XN = {}


def algorithm1_terminal():
    if "XN" not in _XN:
        _XN["XN"] = algorithm1(SYS, K, PROB.W, PROB.X, PROB.U, N=1, Q=PROB.Q, R=PROB.R).terminal_set
    return _XN["XN"]


def _predict(x0, v, Ms, As, Bs, ws):
    """Realized predicted trajectory under u_k = ū_k + Σ_j M_kj w_j (policy (3.3))."""
    xs, us, x = [x0], [], x0
    for k in range(len(v)):
        u = v[k] + sum(Ms[(k, j)] @ ws[j] for j in range(k))
        x = As[k] @ x + Bs[k] @ u + ws[k]
        xs.append(x)
        us.append(u)
    return np.array(xs), np.array(us)


def test_tightening_is_sufficient_for_the_robust_constraints(alg, rng):
    """(4.6): every realization of the plan (vertex Δ sequences, constant or switching by mode,
    and vertex w) keeps x_k ∈ X, u_k ∈ U and x_N ∈ X_N — checked by simulation, not by the bounds."""
    a, solvers, hull = alg
    mode = a.info["uncertainty"]
    pairs = SYS.vertex_pairs
    Wv = PROB.W.vertices
    for x0 in list(hull.vertices * 0.999) + list(rng.uniform(-2, 2, (4, 2))):
        sol = solvers[-1].solve(x0)
        if not sol.success:
            continue
        v = sol.plan["v"].reshape(N, 1)
        blocks = a.declarations[-1].mpc.policy_blocks
        Ms = {kj: sol.plan["M"][2 * i:2 * i + 2].reshape((1, 2), order="F") for i, kj in enumerate(blocks)}
        for _ in range(60):
            if mode == "time_varying":
                idx = rng.integers(len(pairs), size=N)
            else:
                idx = np.full(N, rng.integers(len(pairs)))
            As, Bs = [pairs[i][0] for i in idx], [pairs[i][1] for i in idx]
            ws = Wv[rng.integers(len(Wv), size=N)]
            xs, us = _predict(x0, v, Ms, As, Bs, ws)
            assert PROB.X.contains(xs[:-1], tol=1e-7).all()
            assert PROB.U.contains(us, tol=1e-7).all()
            assert a.terminal_set.contains(xs[-1], tol=1e-7)


def test_closed_loop_f1_and_theorem_4_2(alg):
    """F1 from the Algorithm 2 vertices: no violation, x_t ∈ X_N for t >= N (Theorem 4.2), under
    vertex switching (time-varying bounds) or a constant vertex model (the text's (2.10))."""
    a, solvers, hull = alg
    mode = a.info["uncertainty"]
    ctrl = ShrinkingHorizonController(solvers, SYS, PROB.W)
    for i, x0 in enumerate(hull.vertices * 0.999):
        for seed in range(2):
            if mode == "time_varying":
                plant = LinearPlant(SYS.nominal, PROB.W, "vertex", seed, models=SYS.vertex_pairs, model_switching=True)
            else:
                plant = LinearPlant(SYS.nominal, PROB.W, "vertex", seed, models=[SYS.vertex_pairs[(i + 5 * seed) % 16]])
            ctrl.reset()
            tr = simulate(ctrl, plant, x0, 10)
            assert np.all(np.isfinite(tr.u))
            assert tr.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}
            assert a.terminal_set.contains(tr.x[N:], tol=1e-7).all()
            assert [entry["N_t"] for entry in ctrl.log[:4]] == [3, 2, 1, 1]  # (4.8)


class _Infeasible:
    """Wraps a solver and reports 'infeasible' on chosen calls (fault injection)."""

    def __init__(self, solver, fail_calls):
        self.solver, self.fail_calls, self.calls = solver, set(fail_calls), 0
        self.declaration = solver.declaration

    def solve(self, x):
        self.calls += 1
        sol = self.solver.solve(x)
        if self.calls in self.fail_calls:
            return Solution("infeasible", np.full(1, np.nan), sol.z, np.nan, np.inf, sol.solve_time_s, "forced")
        return sol


def test_theorem_4_1_backup_policy_keeps_constraints(alg):
    """Force (4.14) infeasible at t = 1..N-2: the time-shifted policy (4.17) of t_f = 0 is applied,
    constraints hold, and at t = N-1 the N_t = 1 problem (4.18) is feasible, as Theorem 4.1 proves."""
    a, solvers, hull = alg
    if a.info["uncertainty"] != "time_varying":
        pytest.skip("the state-feedback realization of the backup is exact for switching-robust bounds")
    for i, x0 in enumerate(hull.vertices * 0.999):
        forced = [solvers[0], _Infeasible(solvers[1], fail_calls=range(1, 100)), solvers[2]]
        ctrl = ShrinkingHorizonController(forced, SYS, PROB.W)
        plant = LinearPlant(SYS.nominal, PROB.W, "vertex", i, models=SYS.vertex_pairs, model_switching=True)
        tr = simulate(ctrl, plant, x0, 6)
        statuses = [entry["status"] for entry in ctrl.log]
        assert statuses[:3] == ["optimal", "backup", "optimal"], statuses
        assert tr.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}
        assert a.terminal_set.contains(tr.x[N:], tol=1e-7).all()
        assert ctrl.model_mismatch == 0


def test_consistent_disturbance_recovers_a_valid_w(rng):
    for _ in range(20):
        A, B = SYS.vertex_pairs[rng.integers(16)]
        x, u, w = rng.uniform(-5, 5, 2), rng.uniform(-4, 4, 1), rng.uniform(-0.1, 0.1, 2)
        w_hat, resid = consistent_disturbance(SYS, PROB.W, x, u, A @ x + B @ u + w)
        assert resid < 1e-8 and PROB.W.contains(w_hat, tol=1e-8)
    _, resid = consistent_disturbance(SYS, PROB.W, np.ones(2), np.ones(1), np.array([50.0, 50.0]))
    assert resid > 1.0  # the transition left the model: reported, not hidden


def test_remark_4_1_enlarges_the_roa(alg):
    """Remark 4.1 lowers conservatism: the ROA with vertex robustification contains the one
    with the bounds (4.12) (checked on the Algorithm 2 points)."""
    a, _, hull = alg
    plain = algorithm1(SYS, K, PROB.W, PROB.X, PROB.U, N=N, Q=PROB.Q, R=PROB.R, remark_4_1=False, terminal_set=a.terminal_set, uncertainty=a.info["uncertainty"])
    pts, ok = direction_roa(plain.declarations[-1], circle_directions(16))
    assert ok.all()
    assert hull.contains(pts, tol=1e-6).all()
    assert convex_hull(pts).volume() < hull.volume()


def test_bad_input():
    XN = algorithm1_terminal()
    with pytest.raises(InvalidArgumentError):
        algorithm1(SYS.nominal, K, PROB.W, PROB.X, PROB.U, N=N, Q=PROB.Q, R=PROB.R)
    with pytest.raises(InvalidArgumentError):
        tightening_bounds(SYS, PROB.X, XN, N=3, uncertainty="sometimes")
    with pytest.raises(InvalidArgumentError):
        tightening_bounds(SYS, PROB.X, XN, N=3, cutoff=3)
    b2 = tightening_bounds(SYS, PROB.X, XN, N=2)
    with pytest.raises(InvalidArgumentError):
        optimized_tightening_mpc(SYS, PROB.W, PROB.X, PROB.U, N=3, Q=PROB.Q, R=PROB.R, P=np.eye(2), terminal_set=XN, bounds=b2)
    with pytest.raises(InvalidArgumentError):
        optimized_tightening_mpc(SYS, PROB.W, PROB.X, PROB.U, N=1, Q=PROB.Q, R=PROB.R, P=np.eye(2), terminal_set=XN, bounds=b2)
    with pytest.raises(DimensionError, match="K has 3 columns"):
        algorithm1(SYS, [[0.0, 0.0, 0.0]], PROB.W, PROB.X, PROB.U, N=N, Q=PROB.Q, R=PROB.R)


def test_compiled_warm_start_failures_retry_cold_before_any_fallback(tmp_path):
    """Issue 26's probe: Algorithm 1 (time-varying bounds) at the feasible boundary state
    x_0 = [-1, 8] after solving another state first. A warm start that ends uncertified is solved
    again from a cold working set (no fallback configured here): every solve is optimal and
    equals the interpreted solver's. Since DAQP works at a primal tolerance of 1e-9 (issue 37) this
    probe's warm starts end certified; the retry path is then forced by a certificate no answer
    meets (every warm answer uncertified: each solve retries cold once, never falls back)."""
    from casadi_rmpc.codegen import compile_solver

    a = algorithm1(SYS, K, PROB.W, PROB.X, PROB.U, N=N, Q=PROB.Q, R=PROB.R, uncertainty="time_varying")
    d = a.declarations[-1]
    compiled, interpreted = compile_solver(d, tmp_path, fallback=None), QPSolver(d, fallback=None)
    target = np.array([-1.0, 8.0])
    ref = interpreted.solve(target)
    assert ref.success
    rng = np.random.default_rng(0)
    for _ in range(20):
        compiled.solve(rng.uniform(-8, 8, 2))
        sol = compiled.solve(target)
        assert sol.success, sol.solver_status
        assert np.allclose(sol.u, ref.u, atol=1e-6)
    assert compiled.fallback_count == 0
    retries = compiled.cold_retries
    compiled.residual_tol = -1.0  # no residual meets it: every warm answer fails its certificate
    for _ in range(3):
        assert compiled.solve(target).status.value == "inaccurate"
    assert compiled.cold_retries == retries + 3 and compiled.fallback_count == 0  # the retry path was taken


def test_least_norm_reconstruction_explains_consistent_transitions():
    """formulations.disturbance_reconstruction: for transitions of the LPV model (random vertex
    weights, w ∈ W) the QP's w lies in W, its slack is ~0, and some model in P_A x P_B explains
    the transition with it (the LP's check); an inconsistent transition shows a slack."""
    from casadi_rmpc.formulations import disturbance_reconstruction
    from casadi_rmpc.formulations.problems import p2_54
    from casadi_rmpc.learning import consistent_disturbance
    from casadi_rmpc.solvers import QPSolver

    q = p2_54()
    s = q.system
    solver = QPSolver(disturbance_reconstruction(s, q.W))
    rng = np.random.default_rng(0)
    for _ in range(50):
        x, u = rng.uniform(-5, 5, 2), rng.uniform(-1, 1, 1)
        lam, mu = rng.dirichlet(np.ones(len(s.delta_A))), rng.dirichlet(np.ones(len(s.delta_B)))
        A = s.nominal.A + sum(l * M for l, M in zip(lam, s.delta_A))
        B = s.nominal.B + sum(m * M for m, M in zip(mu, s.delta_B))
        w_true = q.W.vertices[rng.integers(len(q.W.vertices))] * rng.uniform()
        xn = A @ x + B @ u + w_true
        sol = solver.solve(None, x_prev=x, u_prev=u, x_next=xn)
        assert sol.success
        w = np.asarray(sol.plan["w"])
        assert q.W.contains(w, tol=1e-7) and np.abs(sol.plan["slack"]).sum() <= 1e-7
        # the model part left over, r - w, is reachable by P_A x P_B: w is consistent
        _, resid = consistent_disturbance(s, Box(w - 1e-9, w + 1e-9), x, u, xn)
        assert resid <= 1e-6
    sol = solver.solve(None, x_prev=np.zeros(2), u_prev=np.zeros(1), x_next=np.array([5.0, 5.0]))
    assert np.abs(sol.plan["slack"]).sum() > 1.0
