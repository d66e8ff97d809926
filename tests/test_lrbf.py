"""Algorithm 5 (LRBF): parameters-only learning, (7.5) exactness, P(DSF) <= α, campaigns."""

import numpy as np
import pytest
from scipy.stats import binom

from casadi_rmpc.algorithms.lrbf import LRBFMPC, LRBFJob, run_iterations
from casadi_rmpc.errors import InvalidArgumentError
from casadi_rmpc.experiments.montecarlo import run_campaign
from casadi_rmpc.sets import Box, Polytope


@pytest.fixture(scope="module")
def solver():
    return LRBFMPC()


def test_terminal_template_is_exact_and_robust(solver, rng):
    """(7.5): every state of the template set stays in Z for T - N steps under u = Kx, all w ∈ Ŵ."""
    W = Box([-2.0, -1.0], [2.5, 1.5])
    b = solver.template.offsets(W)
    full = Polytope(solver.template.A, b)
    sub = Polytope(solver.template.A[solver.rows], b[solver.rows])
    assert solver.template.exactly_described(solver.rows, W)
    assert sub.equals(full, tol=1e-7)
    AK = solver.system.A + solver.system.B @ solver.K
    V, Wv = full.vertices, W.vertices
    for _ in range(200):
        x = rng.dirichlet(np.ones(len(V))) @ V
        for _ in range(solver.problem.T - solver.problem.N):
            assert solver.X.contains(x, tol=1e-7) and solver.U.contains(solver.K @ x, tol=1e-7)
            x = AK @ x + Wv[rng.integers(len(Wv))]


def test_learning_updates_parameters_only(solver):
    """One declaration and one solver object serve every iteration and every method."""
    decl, qp, builds = solver.declaration, solver.solver, solver.builds
    for method in ("lrbf", "hull", "true"):
        run = run_iterations(solver, method, "uniform", 0.05, 4, seed=3)
        assert run.builds == builds
    assert solver.declaration is decl and solver.solver is qp and solver.builds == builds == 1


def test_dsf_probability_bounded_by_alpha_in_closed_loop(solver):
    """F9 / Proposition 7.1 in closed loop: per iteration j >= 2, P(DSF) <= α (binomial margin)."""
    alpha, J = 0.3, 4
    runs = [run_iterations(solver, "lrbf", "uniform", alpha, J, seed=s) for s in range(6)]
    for j in range(1, J):
        steps = sum(r.iterations[j].steps for r in runs)
        dsf = sum(r.iterations[j].dsf for r in runs)
        assert dsf <= binom.ppf(1 - 1e-3, steps, alpha), (j, dsf, steps)
    # the true support never fails, and V* is finite
    true = run_iterations(solver, "true", "uniform", alpha, 2, seed=0)
    assert all(it.dsf == 0 and it.cost is not None for it in true.iterations)


def test_same_seed_same_disturbances_across_methods(solver):
    a = run_iterations(solver, "true", "uniform", 0.05, 2, seed=11)
    b = run_iterations(solver, "true", "uniform", 0.05, 2, seed=11)
    assert a.to_dict() == b.to_dict()


def test_bad_method_and_alpha(solver):
    with pytest.raises(InvalidArgumentError, match="method"):
        run_iterations(solver, "magic", "uniform", 0.05, 2, 0)
    with pytest.raises(InvalidArgumentError, match="alpha"):
        run_iterations(solver, "lrbf", "uniform", 1.2, 2, 0)


def _boom(seed):
    if seed == 2:
        raise RuntimeError("injected failure")
    return seed * seed


def test_campaign_reports_failures_with_their_seed():
    res = run_campaign(_boom, [1, 2, 3], workers=1, progress=False)
    assert res.results == {1: 1, 3: 9}
    assert list(res.failures) == [2] and "injected failure" in res.failures[2]
    with pytest.raises(InvalidArgumentError, match="distinct"):
        run_campaign(_boom, [1, 1])


def test_campaign_backends_agree():
    """In-process, a 2-process pool and a 2-worker Dask LocalCluster on loopback give identical results."""
    from distributed import Client, LocalCluster

    task = LRBFJob("lrbf", "uniform", 0.05, 3)
    seeds = [0, 1, 2, 3]
    ref = run_campaign(task, seeds, workers=1, progress=False)
    pool = run_campaign(task, seeds, workers=2, progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                      processes=True) as cluster, Client(cluster) as client:
        dask = run_campaign(task, seeds, scheduler=client, progress=False)
    assert not ref.failures and not pool.failures and not dask.failures
    assert ref.ok == pool.ok == dask.ok


def _old_iteration(solver, W_ctrl, W_exact, ws):
    """The hand-written loop Algorithm 5's iteration ran on before ``run_loop`` (kept as the
    reference): (steps, dsf, scf, infeasible, cost)."""
    p = solver.problem
    A, B = solver.system.A, solver.system.B
    params = solver.parameters(W_ctrl)
    x = np.array(p.x_S, float)
    cost, dsf, steps, scf, infeasible = 0.0, 0, 0, False, False
    for t in range(p.T):
        sol = solver.solver.solve(x, **params)
        if not sol.success:
            infeasible = True
            break
        u = sol.u
        cost += p.stage_cost(x, u, p.x_ref)
        dsf += int(not W_exact.contains(ws[t], tol=1e-12))
        x = A @ x + B @ u + ws[t]
        steps = t + 1
        if not solver.X.contains(x, tol=1e-9):
            scf = True
            break
    return steps, dsf, scf, infeasible, cost if steps == p.T and not scf else None


def test_iteration_on_run_loop_equals_the_old_loop(solver):
    """The run_loop iteration (LRBFIteration's hooks) gives the old loop's record: successful
    iterations, DSF steps against a small support, and an SCF under a support far too small."""
    from casadi_rmpc.algorithms.lrbf import _one_iteration

    rng = np.random.default_rng(3)
    cases = [(solver.W_true, solver.W_true), (solver.W_true.scale(0.5), solver.W_true.scale(0.5)),
             (Box([-0.1, -0.1], [0.1, 0.1]), Box([-0.1, -0.1], [0.1, 0.1]))]
    seen = set()
    for W_ctrl, W_exact in cases:
        for _ in range(4):
            ws = rng.uniform(-3.0, 3.0, (solver.problem.T, 2))
            rec = _one_iteration(solver, W_ctrl, W_exact, ws, 1)
            steps, dsf, scf, infeasible, cost = _old_iteration(solver, W_ctrl, W_exact, ws)
            assert (rec.steps, rec.dsf, rec.scf, rec.infeasible) == (steps, dsf, scf, infeasible)
            assert (rec.cost is None) == (cost is None)
            if cost is not None:
                assert rec.cost == pytest.approx(cost, rel=1e-12)
            seen.add("scf" if scf else "dsf" if dsf else "clean")
    assert {"clean", "dsf"} <= seen
