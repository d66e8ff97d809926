"""solvers/qp.py and solvers/solution.py: the QP solver, its certificate, its HiGHS fallback path,
and the immutable Solution shared by every solver."""

import dataclasses

import numpy as np
import pytest

from casadi_rmpc.errors import InvalidArgumentError, NotAQPError, SolverError
from casadi_rmpc.formulations import DeclarationBuilder, disturbance_feedback_mpc, shrinking_tube_mpc
from casadi_rmpc.formulations.problems import p2_25
from casadi_rmpc.solvers import QPSolver, Solution, Status

P = p2_25()
K, _ = P.system.lqr(P.Q, P.R)
TUBE = shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=5, Q=P.Q, R=P.R)


def example_2_2():
    from casadi_rmpc import LTISystem
    from casadi_rmpc.sets import Box

    return disturbance_feedback_mpc(LTISystem([[1.0]], [[1.0]]), None, Box([-1.0], [1.0]), None, Box([-1.0], [1.0]),
                                    N=3, Q=1.0, R=1.0, P=1.0, terminal_set=Box([-1.0], [1.0]),
                                    verify_terminal_set=False)  # Example 2.2's X_N is not invariant (see ex2_2)


def test_optimal_solution_carries_its_certificate_and_multipliers():
    sol = QPSolver(TUBE).solve([3.0, 1.0])
    assert sol.status is Status.OPTIMAL and sol.status == "optimal" and sol.success and sol.is_optimal(1e-6)
    assert sol.primal_residual <= 1e-6 and sol.solve_time_s > 0 and sol.solver == "daqp"
    assert sol.lam_g.shape == (TUBE.n_g,) and sol.lam_z.shape == (TUBE.n_z,)
    # the pinned initial state carries the only equality multipliers; inequality multipliers have one sign
    ineq = TUBE.lbg != TUBE.ubg
    upper = ineq & np.isinf(TUBE.lbg)
    assert np.all(sol.lam_g[upper] >= -1e-8)
    assert set(sol.plan) >= {"u0", "v"} and np.allclose(sol.plan["u0"], sol.u)


def test_solution_is_immutable_and_policy_steps_are_not_solutions():
    sol = QPSolver(TUBE).solve([3.0, 1.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        sol.status = Status.FAILED
    with pytest.raises(TypeError):
        sol.plan["u0"] = np.zeros(1)
    assert Solution("infeasible", np.full(1, np.nan), sol.z, np.nan, 0.0, 0.0, "x").status is Status.INFEASIBLE


def test_infeasible_state_is_certified_and_has_no_input():
    s = QPSolver(TUBE)
    sol = s.solve([9.5, 0.0])  # outside X
    assert sol.status is Status.INFEASIBLE and np.all(np.isnan(sol.u)) and not sol.is_optimal()


def test_highs_fallback_path_resolves_what_daqp_gets_wrong():
    """Example 2.2 at x0 = 1.01 is infeasible (the feasible set is [-1, 1]); daqp reports a
    slightly infeasible 'success' there, which the residual check turns into 'inaccurate', and
    the HiGHS re-solve certifies infeasibility. Without the fallback the status stays honest."""
    d = example_2_2()
    with_fb, without = QPSolver(d), QPSolver(d, fallback=None)
    a, b = with_fb.solve([1.01]), without.solve([1.01])
    assert a.status is Status.INFEASIBLE and a.solver == "highs" and with_fb.fallback_count >= 1
    assert b.status in (Status.INACCURATE, Status.INFEASIBLE) and not b.success
    ok = with_fb.solve([0.99])
    assert ok.success and ok.solver == "daqp"  # the next solve uses the primary again


def test_learned_offsets_that_empty_w_are_not_optimal():
    d = disturbance_feedback_mpc(P.system, K, P.W, P.X, P.U, N=3, Q=P.Q, R=P.R)
    s = QPSolver(d)
    # W = {w : w <= h} with h_+ + h_- < 0 on a coordinate: empty. Then every robust row holds
    # vacuously in the dual (no certificate exists), and the QP must not claim a W-robust optimum.
    bad = np.array([0.1, 0.1, -0.2, 0.1])
    with pytest.raises(InvalidArgumentError, match="empty"):
        s.solve([1.0, 0.0], w_offsets=bad)


def test_bad_arguments_raise_typed_errors():
    with pytest.raises(InvalidArgumentError, match="Declaration"):
        QPSolver("decl")
    with pytest.raises(InvalidArgumentError, match="residual_tol"):
        QPSolver(TUBE, residual_tol=-1)
    with pytest.raises(InvalidArgumentError, match="not supported"):
        QPSolver(TUBE, "gurobi")
    with pytest.raises(SolverError, match="qpsol"):
        QPSolver(TUBE, options={"no_such_option": True})
    with pytest.raises(InvalidArgumentError, match="unknown parameter"):
        QPSolver(TUBE).solve([0.0, 0.0], w_offset=np.ones(4))
    with pytest.raises(InvalidArgumentError, match="x_meas"):
        QPSolver(TUBE).solve([0.0, 0.0], x_meas=[1.0, 0.0])
    b = DeclarationBuilder("nonconvex_constraints")
    z = b.variable("z", 2)
    b.leq(z[0] * z[1], 1.0)
    with pytest.raises(NotAQPError, match="affine"):
        b.build()


def test_lp_kind_is_solved_as_an_lp():
    feas = TUBE.feasibility()
    assert feas.kind.value == "lp"
    assert QPSolver(feas, "highs").solve([3.0, 1.0]).success
    assert not QPSolver(feas, "highs").solve([9.5, 0.0]).success


def test_solution_built_at_once_has_every_field_of_the_dataclass():
    """``Solution._of`` (a solver's hot path) stores exactly the dataclass's fields, with their values."""
    from casadi_rmpc.solvers.solution import Solution, Status

    args = dict(status=Status.OPTIMAL, u=np.ones(1), z=np.zeros(2), objective=1.0, primal_residual=0.0, solve_time_s=1e-5,
                solver_status="x", solver="s", iterations=3, lam_g=None, lam_z=None, dual_residual=0.5, plan_fn=None)
    fast, slow = Solution._of(**args), Solution(**args)
    names = [f.name for f in dataclasses.fields(Solution)]
    assert set(fast.__dict__) == set(names)
    assert all(np.array_equal(getattr(fast, n), getattr(slow, n)) if isinstance(getattr(slow, n), np.ndarray)
               else getattr(fast, n) == getattr(slow, n) for n in names)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.u = np.zeros(1)
