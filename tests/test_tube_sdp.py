"""The SDP-designed ellipsoidal tube (solvers.tube_sdp) and its tube MPC: certified from P and K
alone, robust in closed loop, refusals typed."""

import numpy as np
import pytest

from casadi_rmpc.errors import InvalidArgumentError, NoEllipsoidError
from casadi_rmpc.formulations import ellipsoidal_tube_mpc
from casadi_rmpc.formulations.problems import pendulum_rmpc
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import MPCController, simulate
from casadi_rmpc.solvers import QPSolver

pytest.importorskip("cvxpy")
from casadi_rmpc.solvers.tube_sdp import certify_tube, ellipsoidal_tube  # noqa: E402

PROB = pendulum_rmpc()
SYS = PROB.system


@pytest.fixture(scope="module")
def tube():
    return ellipsoidal_tube(SYS, PROB.W, PROB.X, PROB.U, 0.9)


def test_the_tube_is_certified_from_P_and_K(tube):
    """Contraction at the design ρ (to the SDP's accuracy), the sampled boundary maps inside for
    every vertex of W, and the tightenings are δ ||P^{-1/2} h||."""
    c = tube.certificate
    assert c["contracts_at_design_rho"] and c["rpi_by_sampling"] and c["fits_in_X_U"]
    AK = SYS.A + SYS.B @ tube.K
    assert np.max(np.linalg.eigvals(AK.T @ tube.P @ AK - tube.rho ** 2 * tube.P).real) <= 1e-9
    Pinv = np.linalg.inv(tube.P)
    np.testing.assert_allclose(tube.state, tube.delta * np.sqrt(np.einsum("ij,jk,ik->i", PROB.X.A, Pinv, PROB.X.A)))
    # the worst one-step image of the tube's boundary under A_K plus a vertex of W, by an eigenproblem
    w = PROB.W.vertices
    ring = tube.rho * tube.delta + np.max(np.sqrt(np.einsum("ij,jk,ik->i", w, tube.P, w)))
    assert ring <= tube.delta * (1 + 1e-12)


def test_tube_mpc_never_violates_under_worst_case_disturbances(tube):
    solver = QPSolver(ellipsoidal_tube_mpc(SYS, tube, PROB.X, PROB.U, N=10, Q=PROB.Q, R=PROB.R))
    rng = np.random.default_rng(0)
    lo, hi = PROB.X.bounds()
    starts = [x for x in rng.uniform(lo, hi, (60, 2)) if solver.solve(x).success][:5]
    assert len(starts) == 5
    for i, x0 in enumerate(starts):
        for sampler in ("vertex", "worst_case"):
            res = simulate(MPCController(solver), LinearPlant(SYS, PROB.W, sampler, seed=i, X=PROB.X), x0, 30)
            assert res.feasible_steps == 30 and res.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}


def test_bad_input(tube):
    for rho in (0.0, 1.0, 1.2):
        with pytest.raises(InvalidArgumentError, match="rho"):
            ellipsoidal_tube(SYS, PROB.W, PROB.X, PROB.U, rho)
    with pytest.raises(NoEllipsoidError, match="contract"):  # u = 0 leaves the upright pendulum unstable
        certify_tube(SYS, tube.P, np.zeros((1, 2)), PROB.W, PROB.X, PROB.U)
    with pytest.raises(NoEllipsoidError, match="definite"):
        certify_tube(SYS, -tube.P, tube.K, PROB.W, PROB.X, PROB.U)
