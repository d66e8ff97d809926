"""Safety filters (formulations.safety_filter, runtime.SafetyFilterController) and the controllable
sets they rest on (sets.controllable_sets): each guarantee checked independently of the filter."""

import numpy as np
import pytest
from scipy.optimize import linprog

from casadi_rmpc.errors import EmptySetError, InvalidArgumentError
from casadi_rmpc.formulations import safety_filter
from casadi_rmpc.formulations.problems import pendulum_sf
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import SafetyFilterController, simulate
from casadi_rmpc.sets import Box, controllable_sets, maximal_robust_positive_invariant
from casadi_rmpc.solvers import QPSolver

PROB = pendulum_sf()
SYS = PROB.system
K, _ = SYS.lqr(PROB.Q, PROB.R)
N = 12  # shorter than the scenario's 30: the same properties, faster sets


@pytest.fixture(scope="module")
def filters():
    return {"predictive": QPSolver(safety_filter(SYS, PROB.X, PROB.U, N=N, K=K)),
            "explicit": QPSolver(safety_filter(SYS, PROB.X, PROB.U, N=N, K=K, form="explicit")),
            "tube": QPSolver(safety_filter(SYS, PROB.X, PROB.U, N=N, K=K, W=PROB.W * 5)),
            "robust_explicit": QPSolver(safety_filter(SYS, PROB.X, PROB.U, N=N, K=K, W=PROB.W * 5, form="explicit"))}


def _states(rng, n):
    lo, hi = PROB.X.bounds()
    return rng.uniform(lo * 1.2, hi * 1.2, (n, 2))


def test_controllable_sets_by_independent_lps():
    """Each vertex of C_{k+1} has an input u ∈ U with A x + B u ∈ C_k ⊖ W (an LP per vertex);
    the sets are nested (the target is robust invariant under u = Kx) and lie in X."""
    W = PROB.W * 5
    target = maximal_robust_positive_invariant(SYS, K, X=PROB.X, U=PROB.U, W=W).set
    C = controllable_sets(SYS, target=target, X=PROB.X, U=PROB.U, N=4, W=W)
    for k in range(4):
        assert C[k].issubset(C[k + 1], tol=1e-7) and C[k + 1].issubset(PROB.X, tol=1e-9)
        S = C[k].pontryagin_difference(W)
        for v in C[k + 1].vertices:  # min 0 s.t. S.A (A v + B u) <= S.b, |u| <= 2
            res = linprog([0.0], A_ub=S.A @ SYS.B, b_ub=S.b - S.A @ SYS.A @ v + 1e-9, bounds=[(-2.0, 2.0)])
            assert res.status == 0, (k, v)
    # and nothing outside C_1 can be steered into C_0 ⊖ W: a point just beyond a facet of C_1 has no input
    a, b = C[1].A[0], C[1].b[0]
    x = C[1].chebyshev_center()[0] + (b - a @ C[1].chebyshev_center()[0] + 1e-3) * a / (a @ a)
    S = C[0].pontryagin_difference(W)
    res = linprog([0.0], A_ub=S.A @ SYS.B, b_ub=S.b - S.A @ SYS.A @ x, bounds=[(-2.0, 2.0)])
    assert res.status == 2 or not PROB.X.contains(x)


def test_explicit_filter_is_the_predictive_filter(filters):
    """Nominal: the same feasible states and the same certified input (1e-8) on random (x, u_L)."""
    rng = np.random.default_rng(0)
    agree = 0
    for x in _states(rng, 300):
        uL = rng.uniform(-4.0, 4.0, 1)
        a, b = filters["predictive"].solve(x, u_learn=uL), filters["explicit"].solve(x, u_learn=uL)
        assert a.success == b.success, x
        if a.success:
            assert np.max(np.abs(a.u - b.u)) <= 1e-8
            agree += 1
    assert agree > 100


def test_a_safe_proposal_is_returned_unchanged(filters):
    """A proposal that a feasible plan starts with (the filter's own answer) comes back unchanged."""
    rng = np.random.default_rng(1)
    worst = 0.0
    for x in _states(rng, 200):
        for name in ("predictive", "explicit", "tube"):
            first = filters[name].solve(x, u_learn=rng.uniform(-4.0, 4.0, 1))
            if first.success:
                worst = max(worst, float(np.max(np.abs(filters[name].solve(x, u_learn=first.u).u - first.u))))
    assert worst <= 1e-8


@pytest.mark.parametrize("name", ["explicit", "predictive"])
def test_unsafe_policies_never_violate(filters, name):
    """F1: random proposals twice the input bound, from feasible starts: no state or input violation
    and every step certified."""
    rng = np.random.default_rng(2)
    starts = [x for x in _states(rng, 60) if filters[name].solve(x, u_learn=[0.0]).success][:6]
    assert len(starts) == 6
    for i, x0 in enumerate(starts):
        ctl = SafetyFilterController(filters[name], lambda x, k, i=i: np.random.default_rng([i, k]).uniform(-4, 4, 1))
        res = simulate(ctl, LinearPlant(SYS, PROB.W, "zero"), x0, 60)
        assert len(res.u) == 60 and res.feasible_steps == 60
        assert res.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}


@pytest.mark.parametrize("name", ["tube", "robust_explicit"])
def test_robust_filters_never_violate_under_worst_case_disturbances(filters, name):
    W = PROB.W * 5
    rng = np.random.default_rng(3)
    starts = [x for x in _states(rng, 60) if filters[name].solve(x, u_learn=[0.0]).success][:4]
    for sampler in ("worst_case", "uniform", "vertex"):
        for i, x0 in enumerate(starts):
            ctl = SafetyFilterController(filters[name], lambda x, k: rng.uniform(-4, 4, 1))
            res = simulate(ctl, LinearPlant(SYS, W, sampler, seed=i, X=PROB.X), x0, 50)
            assert res.feasible_steps == 50 and res.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}


def test_the_explicit_robust_filter_certifies_at_least_the_tube_filters_states(filters):
    rng = np.random.default_rng(4)
    for x in _states(rng, 300):
        if filters["tube"].solve(x, u_learn=[0.0]).success:
            assert filters["robust_explicit"].solve(x, u_learn=[0.0]).success, x


def test_bad_proposals_are_logged_and_still_filtered(filters):
    """A policy that proposes NaN, a wrong size or raises: a logged fault, K x filtered instead."""
    def policy(x, k):
        if k % 3 == 1:
            return np.array([np.nan])
        if k % 3 == 2:
            raise RuntimeError("learner diverged")
        return np.array([1.0, 2.0])

    ctl = SafetyFilterController(filters["explicit"], policy)
    res = simulate(ctl, LinearPlant(SYS, PROB.W, "zero"), np.deg2rad([10.0, -20.0]), 9)
    assert len(res.u) == 9 and res.feasible_steps == 9
    assert len(ctl.faults) == 9 and {f.kind for f in ctl.faults} == {"bad_proposal"}
    assert "diverged" in ctl.faults[2].detail and "nan" in ctl.faults[1].detail
    assert res.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}
    np.testing.assert_allclose(res.steps[0].detail["u_learn"], K @ np.deg2rad([10.0, -20.0]))


def test_bad_input():
    with pytest.raises(InvalidArgumentError, match="form"):
        safety_filter(SYS, PROB.X, PROB.U, N=5, K=K, form="implicit")
    with pytest.raises(InvalidArgumentError, match="N must be >= 1"):  # a bad argument, not an empty set
        safety_filter(SYS, PROB.X, PROB.U, N=0, K=K)
    with pytest.raises(EmptySetError):  # a disturbance that does not fit in X under u = Kx
        safety_filter(SYS, PROB.X, PROB.U, N=5, K=K, W=Box([-1.0, -1.0], [1.0, 1.0]))
    d = safety_filter(SYS, PROB.X, PROB.U, N=5, K=K)
    with pytest.raises(InvalidArgumentError, match="semidefinite"):
        QPSolver(d, "qrqp")
    with pytest.raises(InvalidArgumentError, match="callable"):
        SafetyFilterController(QPSolver(d), policy=3.0)
    from casadi_rmpc.formulations import shrinking_tube_mpc

    plain = QPSolver(shrinking_tube_mpc(SYS, K, PROB.W, PROB.X, PROB.U, N=5, Q=PROB.Q, R=PROB.R))
    with pytest.raises(InvalidArgumentError, match="proposal parameter"):
        SafetyFilterController(plain, policy=lambda x: K @ x)
    with pytest.raises(InvalidArgumentError, match="LTI"):
        from casadi_rmpc.formulations.problems import p2_54

        controllable_sets(p2_54().system, target=PROB.X, X=PROB.X, U=PROB.U, N=1)


def test_nonlinear_filter_keeps_the_segway_inside_its_bounds():
    """trajopt.safety_filter_nlp on ampyc's segway OCP (x_N = 0): a random policy twice the input
    bound, filtered by IPOPT, never leaves the bounds; an OCP without a terminal constraint is refused."""
    import dataclasses

    from casadi_rmpc.plants import ModelPlant
    from casadi_rmpc.runtime import InputPlanFallback
    from casadi_rmpc.solvers import NLPSolver
    from casadi_rmpc.trajopt import SEGWAY_TRANSCRIPTION, safety_filter_nlp, segway_ocp

    ocp = segway_ocp(N=12)
    solver = NLPSolver(safety_filter_nlp(ocp, SEGWAY_TRANSCRIPTION).declaration)
    X, U = Box(*ocp.x_bounds), Box(*ocp.u_bounds)
    rng = np.random.default_rng(0)
    for x0 in (np.deg2rad([20.0, 0.0]), np.deg2rad([-25.0, 30.0])):
        ctl = SafetyFilterController(solver, lambda x, k: rng.uniform(-10.0, 10.0, 1), K=np.zeros((1, 2)),
                                     fallback=InputPlanFallback(1, ocp.u_bounds))  # an IPOPT failure: the shifted plan
        res = simulate(ctl, ModelPlant(ocp.system, ocp.dt, "euler"), x0, 30)
        assert len(res.u) == 30 and res.violations(X, U) == {"state": 0, "input": 0}
        assert sum(st.source.value == "fallback" for st in res.steps) <= 2
    first = solver.solve(np.deg2rad([5.0, 0.0]), u_learn=[0.5])  # a mild proposal: admissible, returned as is
    assert abs(float(first.u[0]) - 0.5) < 1e-7
    with pytest.raises(InvalidArgumentError, match="terminal"):
        safety_filter_nlp(dataclasses.replace(ocp, terminal_state=None))
