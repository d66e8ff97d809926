"""Nonlinear tube MPC (trajopt.nonlinear_tube_ocp) on a tube designed on the model's differential
inclusion: the certificate, the closed loop under worst-case state-dependent disturbances, refusals."""

import dataclasses

import numpy as np
import pytest

from casadi_rmpc.errors import EmptySetError, InvalidArgumentError
from casadi_rmpc.plants import MapPlant
from casadi_rmpc.runtime import MPCController, run_loop
from casadi_rmpc.solvers import NLPSolver
from casadi_rmpc.systems import LTISystem
from casadi_rmpc.trajopt import SEGWAY_TRANSCRIPTION, nonlinear_tube_ocp
from casadi_rmpc.trajopt.problems import segway_robust_nmpc

pytest.importorskip("cvxpy")
from casadi_rmpc.solvers.tube_sdp import ellipsoidal_tube  # noqa: E402

PROB = segway_robust_nmpc()


@pytest.fixture(scope="module")
def tube():
    return ellipsoidal_tube(LTISystem(PROB.A_vertices[0], PROB.B), PROB.W, PROB.X, PROB.U, 0.6,
                            A_vertices=list(PROB.A_vertices))


def test_the_tube_contracts_on_every_vertex_and_on_sampled_jacobians(tube):
    """The certificate's ρ bounds the contraction of A_K at Jacobians sampled inside the inclusion."""
    assert tube.certificate["rpi_by_sampling"] and tube.rho <= 0.6 + 1e-6
    Pinv_sqrt = np.linalg.cholesky(np.linalg.inv(tube.P))
    for theta in np.linspace(-np.deg2rad(30.0), np.deg2rad(30.0), 13):
        A = PROB.A_vertices[0].copy()
        A[1, 0] = 0.1 * (-4.0 + 9.81 / 1.3 * np.cos(theta))
        AK = A + PROB.B @ tube.K
        assert np.sqrt(np.max(np.linalg.eigvalsh(Pinv_sqrt.T @ AK.T @ tube.P @ AK @ Pinv_sqrt))) <= tube.rho + 1e-9


def test_closed_loop_under_worst_case_state_dependent_disturbances(tube):
    solver = NLPSolver(nonlinear_tube_ocp(PROB.ocp, tube).to_mpc(SEGWAY_TRANSCRIPTION).declaration)
    for x0 in (np.deg2rad([20.0, 10.0]), np.deg2rad([-25.0, 30.0])):
        def f(x, u):  # ξ ∈ {0, 1}: the one that takes the next state closest to a bound
            nxt = [PROB.step(x, u, xi) for xi in (0.0, 1.0)]
            return max(nxt, key=lambda z: np.max((PROB.X.A @ z - PROB.X.b) / PROB.X.b))

        res = run_loop(MPCController(solver), MapPlant(f, 2), 30, x0=x0)
        assert res.feasible_steps == 30 and res.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}


def test_bad_input(tube):
    with pytest.raises(InvalidArgumentError, match="finite"):
        nonlinear_tube_ocp(dataclasses.replace(PROB.ocp, x_bounds=None), tube)
    big = dataclasses.replace(tube, delta=tube.delta * 40, w_bar=tube.w_bar * 40)
    with pytest.raises(EmptySetError, match="terminal"):
        nonlinear_tube_ocp(PROB.ocp, big)


def test_sqp_to_tolerance_gives_a_feasible_plan_or_the_backups(tube, tmp_path):
    """Compiled SQP iterations until the NLP's primal residual <= 1e-9: the same inputs as IPOPT
    to 1e-5 once converged, every step feasible in closed loop; one iteration allowed from a cold
    guess is not enough, so the backup (IPOPT) answers and is counted."""
    from casadi_rmpc.trajopt import RTIScheme, RTISolver, SQPToTolerance, compile_rti

    layout = nonlinear_tube_ocp(PROB.ocp, tube).to_mpc(SEGWAY_TRANSCRIPTION)
    ipopt = NLPSolver(layout.declaration)
    scheme = RTIScheme(layout)
    lib = compile_rti(scheme, tmp_path)
    sqp = SQPToTolerance(RTISolver(scheme, lib), backup=ipopt)
    x0 = np.deg2rad([20.0, 10.0])
    sol = sqp.solve(x0)
    assert sol.success and sqp.rti.last_kkt[0] <= 1e-9 and abs(float(sol.u[0]) - float(ipopt.solve(x0).u[0])) < 1e-5
    sqp.reset()
    res = run_loop(MPCController(sqp), MapPlant(lambda x, u: PROB.step(x, u, 1.0), 2), 30, x0=x0)
    assert res.feasible_steps == 30 and res.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}
    assert sqp.backups == 0 and max(sqp.iterations) <= 15
    impatient = SQPToTolerance(RTISolver(scheme, lib), backup=ipopt, max_iterations=1)
    assert impatient.solve(x0).success and impatient.backups == 1
    with pytest.raises(InvalidArgumentError, match="RTISolver"):
        SQPToTolerance(ipopt)


def test_differential_inclusion_contains_the_sampled_jacobians():
    """The vertex pairs' interval hull holds every Jacobian of the Euler cart-pole sampled in the box."""
    import casadi as ca

    from casadi_rmpc.systems.benchmarks import pendulum_on_cart
    from casadi_rmpc.trajopt import differential_inclusion

    sysn, hi = pendulum_on_cart(), np.array([1.0, np.deg2rad(15.0), 1.0, 1.0])
    A_v, B_v = differential_inclusion(sysn, 0.05, (-hi, hi), ([-10.0], [10.0]))
    assert len(A_v) == len(B_v) == 64
    lo_a, hi_a = np.min(A_v, axis=0), np.max(A_v, axis=0)
    lo_b, hi_b = np.min(B_v, axis=0), np.max(B_v, axis=0)
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    nxt = sysn.discretize(0.05, "euler")(x, u, sysn.p_default)
    J = ca.Function("J", [x, u], [ca.jacobian(nxt, x), ca.jacobian(nxt, u)])
    rng = np.random.default_rng(0)
    for _ in range(2000):
        a, b = (np.array(m) for m in J(rng.uniform(-hi, hi), rng.uniform(-10.0, 10.0, 1)))
        assert np.all(lo_a - 1e-12 <= a) and np.all(a <= hi_a + 1e-12)
        assert np.all(lo_b - 1e-12 <= b) and np.all(b <= hi_b + 1e-12)
