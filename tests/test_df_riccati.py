"""Disturbance feedback (2.29) by Riccati descent (``solvers.df_riccati``) on a user's plant: every
answer robustly feasible (checked by LPs over W^N, not by the solver's own tightening), never worse
than the shrinking tube it starts from, near the exact QP's optimum, and safe in closed loop."""

import numpy as np
import pytest
from independent import lp_support

from casadi_rmpc.errors import InvalidArgumentError, UnstableSystemError
from casadi_rmpc.formulations import disturbance_feedback_mpc
from casadi_rmpc.formulations.problems import chain_of_masses_problem
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import MPCController, ShiftedPlanFallback, simulate
from casadi_rmpc.sets import Polytope, maximal_robust_positive_invariant
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.solvers.df_riccati import RiccatiDFSolver

N = 10


@pytest.fixture(scope="module")
def chain():
    """The 4-state chain of masses with its maximal RPI set, the structured and the exact solver."""
    prob = chain_of_masses_problem(2)
    K, _ = prob.system.lqr(prob.Q, prob.R)
    XN = maximal_robust_positive_invariant(prob.system, K, X=prob.X, U=prob.U, W=prob.W).set
    fast = RiccatiDFSolver(prob.system, K, prob.W, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R, terminal_set=XN,
                           verify_terminal_set=False)
    exact = QPSolver(disturbance_feedback_mpc(prob.system, K, prob.W, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R,
                                              terminal_set=XN, verify_terminal_set=False))
    return prob, K, XN, fast, exact


def _states(prob, count, scale, seed=3):
    return np.random.default_rng(seed).uniform(-1, 1, (count, prob.system.nx)) * scale


def _responses(A, B, x0, v, Mu):
    """x_k = x̄_k + Σ_j Φ_{k,j} w_j, u_k = v_k + Σ_j M_{k,j} w_j of the policy (2.27): the nominal
    states and the disturbance maps, formed here from M alone."""
    nx = A.shape[0]
    xbar, Phi = [x0], {}
    for k in range(N):
        xbar.append(A @ xbar[-1] + B @ v[k])
    for j in range(N):
        P = np.eye(nx)
        for k in range(j + 1, N + 1):
            Phi[k, j] = P
            if k < N:
                P = A @ P + B @ Mu[k, j]
    return xbar, Phi


def _worst_violation(prob, XN, x0, sol):
    """max over the robust rows of [max_{w ∈ W^N} row(x_k or u_k) - h], each maximum by a HiGHS LP
    on W (W^N is a product, so the maximum is a sum of supports of W)."""
    A, B, W = prob.system.A, prob.system.B, prob.W
    v = np.asarray(sol.plan["v"]).reshape(N, -1)
    Mu = sol.plan["Mu"]
    xbar, Phi = _responses(A, B, x0, v, Mu)
    worst = -np.inf
    for k in range(1, N + 1):
        H, h = (XN.A, XN.b) if k == N else (prob.X.A, prob.X.b)
        for i in range(H.shape[0]):
            total = H[i] @ xbar[k] + sum(lp_support(W.A, W.b, Phi[k, j].T @ H[i]) for j in range(k))
            worst = max(worst, total - h[i])
        if k < N:
            for i in range(prob.U.A.shape[0]):
                g = prob.U.A[i]
                total = g @ v[k] + sum(lp_support(W.A, W.b, Mu[k, j].T @ g) for j in range(k))
                worst = max(worst, total - prob.U.b[i])
    return worst


def test_every_answer_is_robustly_feasible_by_independent_lps(chain):
    prob, K, XN, fast, _ = chain
    solved = 0
    for x0 in _states(prob, 6, 2.5):
        fast.reset()
        sol = fast.solve(x0)
        if not sol.success:
            continue
        solved += 1
        assert _worst_violation(prob, XN, x0, sol) <= 1e-7
        Phi, Mu = fast.responses_of(sol.plan["M"])  # the M output's layout round-trips
        assert np.allclose(Phi, sol.plan["Phi"], atol=1e-12) and np.allclose(Mu, sol.plan["Mu"], atol=1e-12)
        assert np.allclose(sol.u, sol.plan["v"][:prob.system.nu])
    assert solved >= 3


def test_never_worse_than_the_shrinking_tube_and_near_the_exact_optimum(chain):
    """F starts at the shrinking tube's value (u = K x) and only decreases; against the exact QP's
    policy, evaluated by the same F (its nominal QP re-solved at that policy's tightening)."""
    prob, K, XN, fast, exact = chain
    gaps = []
    for x0 in _states(prob, 8, 2.5, seed=1):
        ref = exact.solve(x0)
        fast.reset()
        sol = fast.solve(x0)
        assert sol.success == ref.success  # these states: feasible for both or neither
        if not ref.success:
            continue
        _, F_tube, _ = fast._value(x0, *fast._gain_responses())
        assert sol.objective <= F_tube + 1e-9
        F_exact = fast.value_at(x0, ref.plan["M"])
        gaps.append((sol.objective - F_exact) / F_exact)
    gaps = np.array(gaps)
    assert len(gaps) >= 4
    # the exact QP also carries ε||λ||² on its dual auxiliaries, so it can sit a little above F's optimum
    assert gaps.min() >= -1e-4
    # measured: 1e-5 - 1e-4 on most states, 1.8 % on the worst (first order on a nonsmooth F)
    assert np.median(gaps) <= 1e-3 and gaps.max() <= 5e-2, gaps


def test_closed_loop_under_vertex_disturbances_is_safe_and_feasible(chain):
    prob, K, XN, fast, _ = chain
    fast.reset()
    ctrl = MPCController(fast, fallback=ShiftedPlanFallback(K, prob.U, shift="open_loop"))
    x0 = np.array([1.5, -1.0, 0.5, 0.8])
    res = simulate(ctrl, LinearPlant(prob.system, prob.W, "vertex", seed=7), x0, 60)
    viol = res.violations(prob.X, prob.U)
    assert viol["state"] == 0 and viol["input"] == 0
    assert all(s.solution is not None and s.solution.success for s in res.steps)  # recursive feasibility
    assert not res.faults


def test_bad_input_is_refused_with_the_way_out(chain):
    prob, K, XN, _, _ = chain
    nx = prob.system.nx
    diamond = Polytope(np.vstack([np.eye(nx), -np.eye(nx), np.ones((1, nx))]), np.r_[0.01 * np.ones(2 * nx), 0.01])
    with pytest.raises(InvalidArgumentError, match="box W"):
        RiccatiDFSolver(prob.system, K, diamond, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R, terminal_set=XN,
                        verify_terminal_set=False)
    with pytest.raises(UnstableSystemError):
        RiccatiDFSolver(prob.system, np.zeros((1, nx)) + 5.0, prob.W, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R,
                        terminal_set=XN, verify_terminal_set=False)
    with pytest.raises(InvalidArgumentError, match="regularization"):
        RiccatiDFSolver(prob.system, K, prob.W, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R, terminal_set=XN,
                        verify_terminal_set=False, regularization=0.0)
    fast = chain[3]
    with pytest.raises(InvalidArgumentError):
        fast.solve(np.zeros(nx), w_offsets=prob.W.b)


def test_the_export_refuses_it_plainly(chain, tmp_path):
    """Its .declaration is only the nominal QP: exporting that would be the shrinking tube, silently."""
    from casadi_rmpc.codegen import export
    from casadi_rmpc.errors import CodegenUnsupportedError

    with pytest.raises(CodegenUnsupportedError, match="does not export yet"):
        export(chain[3], tmp_path / "df")


def test_the_c_kernel_equals_the_numpy_one(chain, tmp_path):
    """``codegen.compile_df_riccati``: the tightening and the column recursions in C give numpy's
    numbers to rounding, and the same descent (the chain: one input)."""
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("no gcc: the kernel is C")
    from casadi_rmpc.codegen import compile_df_riccati

    prob, K, XN, fast, _ = chain
    compiled = compile_df_riccati(prob.system, K, prob.W, prob.X, prob.U, out_dir=tmp_path, N=N, Q=prob.Q, R=prob.R,
                                  terminal_set=XN, verify_terminal_set=False)
    assert compiled.kernel is not None
    Phi, Mu = fast._gain_responses()
    rng = np.random.default_rng(5)
    Phi, Mu = Phi + 0.01 * rng.standard_normal(Phi.shape), Mu + 0.01 * rng.standard_normal(Mu.shape)
    Phi[:, :, :, :] *= np.tril(np.ones((N + 1, N)), -1)[:, :, None, None]  # only Φ_{k,j}, j < k, exist
    ref, got = fast._offsets(Phi, Mu), compiled.kernel.offsets(Phi, Mu)
    assert all(np.allclose(ref[k], got[k], rtol=0, atol=1e-12) for k in ref)
    x0 = np.array([1.5, -1.0, 0.5, 0.8])
    fast.reset()
    sol = fast.solve(x0)
    p = (x0, fast._offsets(*fast._gain_responses()))
    nominal = fast.nominal.solve(x0, **p[1])
    mus = fast._row_multipliers(nominal, p)
    P1, M1 = fast._columns_step(*fast._gain_responses(), mus, 0.7)
    P2, M2 = compiled._columns_step(*fast._gain_responses(), mus, 0.7)
    assert np.abs(P1 - P2).max() <= 1e-12 and np.abs(M1 - M2).max() <= 1e-12
    compiled.reset()
    assert abs(compiled.solve(x0).objective - sol.objective) <= 1e-9 * abs(sol.objective)


def test_the_tightening_over_rows_up_to_sign_on_an_off_centre_w(chain, tmp_path):
    """The tightening shares a row and its exact negative (h_W(-g) = h_W(g) - 2 g'c): on a W that is
    not centred at 0, numpy's and the C kernel's offsets equal the support of W summed over the
    responses row by row, by independent LPs."""
    import shutil

    from casadi_rmpc.codegen import compile_df_riccati

    prob, K, XN, _, _ = chain
    shift = np.array([0.3, -0.2, 0.1, 0.25]) * prob.W.b[: prob.system.nx]
    W = Polytope(prob.W.A, prob.W.b + prob.W.A @ shift)
    kw = dict(N=N, Q=prob.Q, R=prob.R, terminal_set=XN, verify_terminal_set=False)
    fast = RiccatiDFSolver(prob.system, K, W, prob.X, prob.U, **kw)
    assert not fast._centred and len(fast._rows["N"][0]) < XN.n_constraints
    rng = np.random.default_rng(2)
    Phi, Mu = fast._gain_responses()
    Phi, Mu = Phi + 0.05 * rng.standard_normal(Phi.shape), Mu + 0.05 * rng.standard_normal(Mu.shape)
    Phi *= np.tril(np.ones((N + 1, N)), -1)[:, :, None, None]
    Mu *= np.tril(np.ones((N, N)), -1)[:, :, None, None]
    got = [fast._offsets(Phi, Mu)]
    if shutil.which("gcc") is not None:
        got.append(compile_df_riccati(prob.system, K, W, prob.X, prob.U, out_dir=tmp_path, **kw).kernel.offsets(Phi, Mu))
    k = 3
    want_x = [prob.X.b[i] - sum(lp_support(W.A, W.b, Phi[k, j].T @ prob.X.A[i]) for j in range(k))
              for i in range(prob.X.n_constraints)]
    want_N = [XN.b[i] - sum(lp_support(W.A, W.b, Phi[N, j].T @ XN.A[i]) for j in range(N)) for i in range(0, XN.n_constraints, 7)]
    for off in got:
        sx = prob.X.n_constraints
        assert np.allclose(off["state_offsets"][k * sx:(k + 1) * sx], want_x, rtol=0, atol=1e-9)
        assert np.allclose(off["terminal_offsets"][::7], want_N, rtol=0, atol=1e-9)


@pytest.mark.parametrize("active", ["none", "early", "late", "terminal"])
def test_the_c_kernel_shares_the_recursion_above_the_last_active_row(chain, tmp_path, active):
    """Above the last stage with an active row every column has the same weights, and the kernel runs
    one Riccati recursion for all of them: the same columns as numpy's per-column recursions, for
    multipliers with no active row, active rows at stage 1 only, at stage N - 1, and on the
    terminal rows."""
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("no gcc: the kernel is C")
    from casadi_rmpc.codegen import compile_df_riccati

    prob, K, XN, fast, _ = chain
    compiled = compile_df_riccati(prob.system, K, prob.W, prob.X, prob.U, out_dir=tmp_path, N=N, Q=prob.Q, R=prob.R,
                                  terminal_set=XN, verify_terminal_set=False)
    rng = np.random.default_rng(11)
    Phi, Mu = fast._gain_responses()
    Phi, Mu = Phi + 0.01 * rng.standard_normal(Phi.shape), Mu + 0.01 * rng.standard_normal(Mu.shape)
    Phi *= np.tril(np.ones((N + 1, N)), -1)[:, :, None, None]
    mux, muu = np.zeros((N, prob.X.n_constraints)), np.zeros((N, prob.U.n_constraints))
    muN = np.zeros(XN.n_constraints)
    if active == "early":
        mux[1, 0], muu[1, 1] = 0.3, 0.2
    elif active == "late":
        mux[N - 1, 2], mux[2, 1] = 0.4, 0.1
    elif active == "terminal":
        muN[:3] = 0.5
    P1, M1 = fast.columns(Phi, Mu, mux, muu, muN, 0.3)
    P2, M2 = compiled.kernel.columns(Phi, Mu, mux, muu, muN, 0.3)
    assert np.abs(P1 - P2).max() <= 1e-11 and np.abs(M1 - M2).max() <= 1e-11


def test_the_c_kernel_with_several_inputs(tmp_path):
    """The quadrotor's four inputs: the kernel's Cholesky of each column's input weight."""
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("no gcc: the kernel is C")
    from casadi_rmpc.codegen import compile_df_riccati
    from casadi_rmpc.formulations.problems import quadrotor_hover_problem

    quad = quadrotor_hover_problem()
    K, _ = quad.system.lqr(quad.Q, quad.R)
    kw = dict(N=N, Q=quad.Q, R=quad.R)
    compiled = compile_df_riccati(quad.system, K, quad.W, quad.X, quad.U, out_dir=tmp_path, **kw)
    plain = RiccatiDFSolver(quad.system, K, quad.W, quad.X, quad.U, terminal_set=compiled.terminal_set,
                            verify_terminal_set=False, nominal_solver=lambda d: compiled.nominal, **kw)
    x0 = 0.2 * quad.X.b[:12]
    a, b = plain.solve(x0), compiled.solve(x0)
    assert a.success and b.success and a.iterations == b.iterations
    assert abs(a.objective - b.objective) <= 1e-9 * abs(a.objective)
    assert np.abs(np.asarray(a.plan["M"]) - np.asarray(b.plan["M"])).max() <= 1e-9


def test_a_failing_nominal_solver_is_a_status_and_the_loop_falls_back(chain):
    """Fault injection: every nominal QP of the third step fails. The solver says so (no input), the
    controller logs it and applies its fallback, and the next steps solve again."""
    from casadi_rmpc.errors import DimensionError
    from casadi_rmpc.solvers import Status

    prob, K, XN, fast, _ = chain

    class Flaky:
        fail = False

        def __init__(self, inner):
            self.inner = inner

        def solve(self, x, **params):
            sol = self.inner.solve(x, **params)
            if self.fail:
                return type(sol)._of(Status.FAILED, np.full(1, np.nan), sol.z, float("nan"), float("inf"), 0.0,
                                     "injected", "flaky", 0)
            return sol

    flaky = RiccatiDFSolver(prob.system, K, prob.W, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R, terminal_set=XN,
                            verify_terminal_set=False, nominal_solver=lambda d: Flaky(QPSolver(d, "daqp")))
    ctrl = MPCController(flaky, fallback=ShiftedPlanFallback(K, prob.U, shift="open_loop"))
    plant = LinearPlant(prob.system, prob.W, "vertex", seed=3)
    x = plant.reset(np.array([1.5, -1.0, 0.5, 0.8]))
    steps = []
    for t in range(6):
        flaky.nominal.fail = t == 2
        step = ctrl(x)
        steps.append(step)
        x = plant.step(step.u)
    assert steps[2].source.value == "fallback", ctrl.faults
    assert steps[2].solution.status is Status.FAILED, ctrl.faults
    assert np.all(np.isfinite(steps[2].u)) and prob.U.contains(steps[2].u)
    assert all(s.solution.success for i, s in enumerate(steps) if i != 2)
    assert [f.kind for f in ctrl.faults] == ["failed"]
    with pytest.raises(DimensionError):
        flaky.solve(np.zeros(3))
