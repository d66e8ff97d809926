"""The few-iteration SQP with a convexified Hessian (solvers.ConvexSQPSolver, codegen.compile_sqp):
IPOPT's answer where it converges, compiled as interpreted, refusals typed."""

import casadi as ca
import numpy as np
import pytest

from casadi_rmpc.errors import ArtifactMismatchError, InvalidArgumentError, NotAQPError
from casadi_rmpc.solvers import ConvexSQPSolver, NLPSolver
from casadi_rmpc.solvers.sqp import sqp_functions
from casadi_rmpc.systems import pendulum_on_cart
from casadi_rmpc.trajopt import OCP
from casadi_rmpc.trajopt.leader import leader_nmpc
from casadi_rmpc.trajopt.transcription import SingleShooting, transcribe


def _leader_case():
    rng = np.random.default_rng(0)
    obs, mask = np.zeros(192), np.zeros(96)
    obs[:80] = np.c_[rng.uniform(0.5, 3, 40), rng.uniform(-0.5, 1.5, 40)].ravel()
    mask[:40] = 1
    return np.array([0.5, 0.0, 0.0, 0.0, 0.2, 0.0]), {"obstacles": obs, "obstacle_mask": mask}


def test_the_sqp_reaches_ipopts_optimum_of_the_leader_nlp():
    """(10.19) with 40 obstacle points in view: the same objective and inputs as IPOPT's
    converged solve (projected gradient 1e-9), in a handful of iterations."""
    d = leader_nmpc(capacity=96)
    x, params = _leader_case()
    a = NLPSolver(d).solve(x, **params)
    b = ConvexSQPSolver(d, max_iterations=30, tol=1e-8).solve(x, **params)
    assert a.success and b.success and b.iterations <= 10
    assert abs(a.objective - b.objective) <= 1e-6 * abs(a.objective)
    assert np.max(np.abs(a.u - b.u)) <= 1e-5


def test_an_unconverged_sqp_says_so():
    d = leader_nmpc(capacity=96)
    x, params = _leader_case()
    sol = ConvexSQPSolver(d, max_iterations=1, tol=1e-12).solve(x, **params)
    assert sol.status == "inaccurate" and np.all(np.isnan(sol.u)) and "> tol" in sol.solver_status


def test_compiled_as_interpreted_and_checked_by_hash(tmp_path):
    from casadi_rmpc.codegen import compile_sqp, load_sqp

    d = leader_nmpc(capacity=8, call_nodes=True)
    x, _ = _leader_case()
    params = {"obstacles": np.r_[1.0, 0.2, np.zeros(14)], "obstacle_mask": np.r_[1.0, np.zeros(7)]}
    compiled = compile_sqp(d, tmp_path, max_iterations=30)
    a = ConvexSQPSolver(d, max_iterations=30).solve(x, **params)
    b = compiled.solve(x, **params)
    assert a.success and b.success and np.allclose(a.u, b.u, atol=1e-10)
    with pytest.raises(ArtifactMismatchError):
        load_sqp(compiled.library, leader_nmpc(capacity=8, call_nodes=True, N=4))


def test_what_it_cannot_solve_is_refused():
    ocp = OCP(pendulum_on_cart(), N=3, dt=0.05, stage_cost=lambda x, u, P: ca.sumsqr(x) + ca.sumsqr(u),
              u_bounds=([-5.0], [5.0]), name="ms")
    with pytest.raises(NotAQPError, match="only constraints pin x_0"):
        ConvexSQPSolver(ocp.to_mpc().declaration)  # multiple shooting: its dynamics are constraints
    with pytest.raises(InvalidArgumentError, match="receding-horizon NLP"):
        ConvexSQPSolver(transcribe(ocp, SingleShooting("rk4")).declaration)
    with pytest.raises(InvalidArgumentError, match="starts must be 1 or 2"):
        ConvexSQPSolver(transcribe(ocp, SingleShooting("rk4"), mpc=True).declaration, starts=3)
    d = transcribe(ocp, SingleShooting("rk4"), mpc=True).declaration
    with pytest.raises(InvalidArgumentError, match="pair of sqp_functions"):
        ConvexSQPSolver(d, functions=sqp_functions(d)[1])  # one Function, not the pair
