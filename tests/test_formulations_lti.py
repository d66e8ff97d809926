"""LTI robust MPC (issue 3): statuses (F4), cross-solver agreement, closed loop (F1), Example 2.2."""

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import linprog

from casadi_rmpc.errors import DimensionError, InvalidArgumentError, NonFiniteError, UnstableSystemError
from casadi_rmpc.formulations import (
    disturbance_feedback_mpc,
    nominal_mpc,
    rigid_tube_mpc,
    shrinking_tube_mpc,
)
from casadi_rmpc.formulations.problems import p2_25
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import MPCController, simulate
from casadi_rmpc.scenarios import ex2_2_duality_reformulation
from casadi_rmpc.sets import grid_roa
from casadi_rmpc.solvers import QPSolver, direction_roa
from casadi_rmpc.solvers.roa import circle_directions

PROB = p2_25()
K, P = PROB.system.lqr(PROB.Q, PROB.R)
N = 5


@pytest.fixture(scope="module")
def declarations():
    s, W, X, U = PROB.system, PROB.W, PROB.X, PROB.U
    return {
        "nominal": nominal_mpc(s, X, U, N=N, Q=PROB.Q, R=PROB.R),
        "shrinking_tube": shrinking_tube_mpc(s, K, W, X, U, N=N, Q=PROB.Q, R=PROB.R),
        "rigid_tube": rigid_tube_mpc(s, K, W, X, U, N=N, Q=PROB.Q, R=PROB.R),
        "disturbance_feedback": disturbance_feedback_mpc(s, K, W, X, U, N=N, Q=PROB.Q, R=PROB.R),
    }


@pytest.fixture(scope="module")
def solvers(declarations):
    return {m: QPSolver(d) for m, d in declarations.items()}


def affine_constraints(decl, p):
    """The QP's constraints as numeric matrices at parameter p (independent of any qpsol)."""
    J = ca.Function("J", [decl.z, decl.p], [ca.jacobian(decl.g, decl.z), decl.g])
    Jz, g0 = J(np.zeros(decl.n_z), p)
    return np.asarray(ca.DM(Jz)), np.asarray(g0).ravel()


def lp_feasible(decl, x) -> bool:
    """Feasibility of the declared constraints by scipy's HiGHS LP."""
    p = decl.pack(np.asarray(x, float))
    G, g0 = affine_constraints(decl, p)
    lb, ub = decl.lbg - g0, decl.ubg - g0
    eq = np.isclose(lb, ub)
    A_ub = np.vstack([G[~eq & np.isfinite(ub)], -G[~eq & np.isfinite(lb)]])
    b_ub = np.concatenate([ub[~eq & np.isfinite(ub)], -lb[~eq & np.isfinite(lb)]])
    bounds = list(zip(np.where(np.isfinite(decl.lbz), decl.lbz, None), np.where(np.isfinite(decl.ubz), decl.ubz, None)))
    res = linprog(np.zeros(decl.n_z), A_ub=A_ub, b_ub=b_ub, A_eq=G[eq], b_eq=lb[eq], bounds=bounds, method="highs")
    return res.status == 0


LABELLED_STATES = np.array([[0, 0], [3, 2], [-6, 5], [7.5, -7.5], [7.9, 7.9], [-8, -8], [9, 0], [0, 8.5], [6, 6],
                            [-7.9, 3], [5, -7.9]])


@pytest.mark.parametrize("method", ["nominal", "shrinking_tube", "rigid_tube", "disturbance_feedback"])
def test_status_honesty_against_independent_lp(method, declarations, solvers):
    d, s = declarations[method], solvers[method]
    seen = set()
    for x in LABELLED_STATES:
        sol = s.solve(x)
        truth = lp_feasible(d, x)
        seen.add(truth)
        if truth:
            assert sol.status == "optimal", (x, sol.status, sol.solver_status)
            assert sol.primal_residual <= 1e-6
            assert np.all(np.isfinite(sol.u))
        else:
            assert sol.status == "infeasible", (x, sol.status)
            assert np.all(np.isnan(sol.u)) and not sol.success
    assert seen == {True, False}, "the labelled set must contain feasible and infeasible states"


@pytest.mark.parametrize("method", ["nominal", "shrinking_tube", "rigid_tube", "disturbance_feedback"])
def test_cross_check_with_another_qp_solver(method, declarations, solvers, rng):
    other = QPSolver(declarations[method], "highs")
    for x in rng.uniform(-7, 7, size=(15, 2)):
        a, b = solvers[method].solve(x), other.solve(x)
        assert a.status == b.status
        if a.success:
            assert a.objective == pytest.approx(b.objective, rel=1e-6, abs=1e-6)
            np.testing.assert_allclose(a.u, b.u, atol=1e-5)


def test_robust_constraints_hold_for_the_plan_at_every_vertex_sequence(solvers):
    """The DF plan keeps x_k ∈ X and u_k ∈ U for every disturbance vertex sequence (2.29)."""
    s = solvers["disturbance_feedback"]
    sol = s.solve([6.0, 1.0])
    assert sol.success
    v = sol.plan["v"].reshape(N, 1)
    Mflat = iter(sol.plan["M"])
    M = {}
    for k in range(1, N):
        for j in range(k):
            M[(k, j)] = np.array([[next(Mflat), next(Mflat)]])  # nu x nx, column-major of 1x2
    rng = np.random.default_rng(0)
    Wv = PROB.W.vertices
    for _ in range(200):
        ws = Wv[rng.integers(len(Wv), size=N)]
        x = np.array([6.0, 1.0])
        for k in range(N):
            u = v[k] + sum(M[(k, j)] @ ws[j] for j in range(k))
            assert PROB.U.contains(u, tol=1e-7) and PROB.X.contains(x, tol=1e-7)
            x = PROB.system.A @ x + PROB.system.B @ u + ws[k]


@pytest.mark.parametrize("method", ["shrinking_tube", "rigid_tube", "disturbance_feedback"])
def test_closed_loop_zero_violations_from_roa_vertices(method, solvers):
    """Closed-loop guarantees: from ROA vertices and interior points, three samplers, 0 violations, 100% feasible."""
    s = solvers[method]
    roa = grid_roa(lambda x: s.solve(x).success, PROB.X, 12)
    V = roa.hull.vertices
    starts = np.vstack([V, V.mean(axis=0), 0.5 * (V[0] + V[len(V) // 2])])
    ctrl = MPCController(s)
    for sampler in ("vertex", "uniform", "worst_case"):
        for i, x0 in enumerate(starts):
            traj = simulate(ctrl, LinearPlant(PROB.system, PROB.W, sampler, seed=i, X=PROB.X), x0, 25)
            assert traj.feasible_steps == 25, (sampler, x0, traj.status)
            assert traj.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}


def test_roa_nesting_on_a_coarse_grid(solvers):
    r = {m: grid_roa(lambda x, s=solvers[m]: s.solve(x).success, PROB.X, 15)
         for m in ("disturbance_feedback", "shrinking_tube", "rigid_tube")}
    assert r["rigid_tube"].hull.issubset(r["shrinking_tube"].hull, tol=1e-7)
    assert r["shrinking_tube"].hull.issubset(r["disturbance_feedback"].hull, tol=1e-7)
    assert np.all(r["rigid_tube"].feasible <= r["shrinking_tube"].feasible)


def test_algorithm_2_points_are_extreme_feasible_states(declarations, solvers):
    d, s = declarations["shrinking_tube"], solvers["shrinking_tube"]
    pts, ok = direction_roa(d, circle_directions(12))
    assert ok.all()
    for x in pts:
        assert s.solve(0.999 * x).success
        assert not s.solve(1.01 * x).success


def test_learned_disturbance_bound_is_a_parameter(declarations):
    """A smaller W (learned support) enlarges feasibility without rebuilding the solver."""
    d = declarations["disturbance_feedback"]
    s = QPSolver(d)
    x = np.array([7.85, 2.0])  # x1 + 0.05 x2 + w1 <= 8 fails for |w| <= 0.1, holds for 0.01
    assert not s.solve(x).success
    assert s.solve(x, w_offsets=0.01 * np.ones(4)).success


def test_example_2_2_analytic_result():
    """E02: feasible initial states are exactly [-1, 1]; M_{2,1} = -1, M_{1,0} = -1, M_{2,0} = 0."""
    s = QPSolver(ex2_2_duality_reformulation.declaration())
    for x0 in np.linspace(-1, 1, 21):
        sol = s.solve([x0])
        assert sol.success
        M10, M20, M21 = sol.plan["M"]
        assert M10 == pytest.approx(-1, abs=1e-6) and M21 == pytest.approx(-1, abs=1e-6)
        assert M20 == pytest.approx(0, abs=1e-6)
        v0, v1, v2 = sol.plan["v"]
        assert v0 == pytest.approx(-x0, abs=1e-6) and v1 == pytest.approx(0, abs=1e-6) and v2 == pytest.approx(0, abs=1e-6)
    for x0 in (-1.001, 1.001, 2.0, -3.0):
        assert s.solve([x0]).status == "infeasible"


@pytest.mark.parametrize("N_", [1, 2, 10])
def test_horizons_including_one(N_):
    s = QPSolver(shrinking_tube_mpc(PROB.system, K, PROB.W, PROB.X, PROB.U, N=N_, Q=PROB.Q, R=PROB.R))
    assert s.solve([1.0, 1.0]).success
    s = QPSolver(disturbance_feedback_mpc(PROB.system, K, PROB.W, PROB.X, PROB.U, N=N_, Q=PROB.Q, R=PROB.R))
    assert s.solve([1.0, 1.0]).success


BAD = {
    "N zero": (lambda: nominal_mpc(PROB.system, PROB.X, PROB.U, N=0, Q=PROB.Q, R=PROB.R), InvalidArgumentError, "N"),
    "R not PD": (lambda: nominal_mpc(PROB.system, PROB.X, PROB.U, N=3, Q=PROB.Q, R=-1.0), InvalidArgumentError, "R"),
    "Q wrong size": (lambda: nominal_mpc(PROB.system, PROB.X, PROB.U, N=3, Q=np.eye(3), R=PROB.R), DimensionError, "Q"),
    "unstable K": (lambda: shrinking_tube_mpc(PROB.system, np.zeros((1, 2)), PROB.W, PROB.X, PROB.U, N=3, Q=PROB.Q, R=PROB.R),
                   UnstableSystemError, "K"),
    "U wrong dim": (lambda: nominal_mpc(PROB.system, PROB.X, PROB.X, N=3, Q=PROB.Q, R=PROB.R), DimensionError, "U"),
    "system type": (lambda: nominal_mpc("sys", PROB.X, PROB.U, N=3, Q=PROB.Q, R=PROB.R), InvalidArgumentError, "system"),
    "unknown plugin": (lambda: QPSolver(nominal_mpc(PROB.system, PROB.X, PROB.U, N=3, Q=PROB.Q, R=PROB.R), "gurobi"),
                       InvalidArgumentError, "plugin"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_formulation_bad_input(case):
    fn, exc, name = BAD[case]
    with pytest.raises(exc, match=name):
        fn()


def test_solve_bad_input(solvers):
    s = solvers["shrinking_tube"]
    with pytest.raises(DimensionError, match="x"):
        s.solve([1.0, 2.0, 3.0])
    with pytest.raises(NonFiniteError, match="x"):
        s.solve([np.nan, 0.0])
    with pytest.raises(InvalidArgumentError, match="unknown parameter"):
        s.solve([0.0, 0.0], h_w=[1, 2])
    with pytest.raises(DimensionError, match="state_offsets"):
        s.solve([0.0, 0.0], state_offsets=[1.0])
