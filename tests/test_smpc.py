"""Stochastic MPC (formulations.stochastic_mpc, runtime.StochasticMPCController) and its
probabilistic reachable sets (sets.probabilistic), each property checked by sampling."""

import numpy as np
import pytest
from scipy.stats import norm

from casadi_rmpc.errors import InconsistentDataError, InvalidArgumentError
from casadi_rmpc.experiments.montecarlo import clustered_interval, wilson_interval
from casadi_rmpc.formulations import stochastic_mpc
from casadi_rmpc.formulations.problems import PENDULUM_SMPC_NOISE_COV as COV
from casadi_rmpc.formulations.problems import pendulum_smpc
from casadi_rmpc.plants import MapPlant
from casadi_rmpc.runtime import StochasticMPCController, run_loop
from casadi_rmpc.sets import error_covariances, noise_covariance, prs_quantile, prs_tightening
from casadi_rmpc.solvers import QPSolver

PROB = pendulum_smpc()
SYS = PROB.system
K, P = SYS.lqr(PROB.Q, PROB.R)
N, T = 10, 40
X0 = np.deg2rad([20.0, 30.0])
X_REF = np.deg2rad([40.0, 0.0])
U_REF = np.linalg.lstsq(SYS.B, (np.eye(2) - SYS.A) @ X_REF, rcond=None)[0]


def _plant(ws):
    k = [0]

    def f(x, u):
        k[0] += 1
        return SYS.A @ x + SYS.B @ u + ws[k[0] - 1]

    return MapPlant(f, 2)


def test_quantiles_and_covariances():
    assert prs_quantile("gaussian_halfspace", 0.1, 2) == pytest.approx(norm.ppf(0.9))
    assert prs_quantile("cantelli_halfspace", 0.1, 2) == pytest.approx(3.0)
    assert prs_quantile("chebyshev_ellipsoid", 0.1, 2) == pytest.approx(np.sqrt(20.0))
    S = error_covariances(SYS, K, COV, 5)
    AK = SYS.A + SYS.B @ K
    direct = sum(np.linalg.matrix_power(AK, i) @ COV @ np.linalg.matrix_power(AK, i).T for i in range(5))
    np.testing.assert_allclose(S[5], direct, rtol=1e-12)
    assert np.all(np.diff([np.trace(s) for s in S]) > 0)  # the PRS grows with k


def test_gaussian_halfspace_prs_is_exact_and_cantelli_conservative():
    """Sampled e_k: P(h'e_k > t_k(h)) = p for the Gaussian half-space, <= p for Cantelli."""
    rng = np.random.default_rng(0)
    k, n = 15, 40000
    AK = SYS.A + SYS.B @ K
    e = np.zeros((n, 2))
    for _ in range(k):
        e = e @ AK.T + rng.multivariate_normal(np.zeros(2), COV, n)
    for kind, exact in (("gaussian_halfspace", True), ("cantelli_halfspace", False)):
        t = prs_tightening(SYS, K, PROB.X, PROB.U, COV, 0.1, k, kind=kind)
        share = np.mean(e @ PROB.X.A.T > t.state[k], axis=0)
        for c in share:
            lo, hi = wilson_interval(int(round(c * n)), n, z=3.0)
            assert lo <= 0.1 and (hi >= 0.1 if exact else hi < 0.02)


def test_indirect_feedback_smpc_keeps_the_chance_constraint_and_stays_feasible():
    """On the tightened boundary (reference beyond θ <= 30°): violation rate not above p = 0.1 and
    every step feasible; recovery initialization resets whenever x itself is feasible."""
    tight = prs_tightening(SYS, K, PROB.X, PROB.U, COV, 0.1, T + N)
    solver = QPSolver(stochastic_mpc(SYS, K, PROB.X, PROB.U, N=N, Q=PROB.Q, R=PROB.R, P=P, terminal="invariant",
                                     tightening=tight))
    for variant in ("indirect_feedback", "recovery_initialization"):
        per_row, resets = [], 0
        for r in range(50):
            ws = np.random.default_rng([r, 1]).multivariate_normal(np.zeros(2), COV, T)
            ctl = StochasticMPCController(solver, tight, variant, x_ref=X_REF, u_ref=U_REF)
            res = run_loop(ctl, _plant(ws), T, x0=X0)
            assert res.feasible_steps == T  # recursive feasibility under unbounded noise
            per_row.append(np.sum(res.x[1:] @ PROB.X.A.T > PROB.X.b, axis=0))
            resets += ctl.resets
        per_row = np.array(per_row)
        for row in per_row.T:  # the half-space PRS bounds each row: not above p (run-clustered, Bonferroni)
            assert clustered_interval(row, T, z=2.5)[0] <= 0.1
        assert per_row[:, 0].sum() > 0.05 * 50 * T  # θ <= 30° is active: a test that could fail
        assert (resets == 50) if variant == "indirect_feedback" else (resets > 50)


def test_indirect_feedback_is_feasible_even_under_noise_far_beyond_the_prs():
    """The nominal state never sees the measurement: 20x the noise, still feasible at every step."""
    tight = prs_tightening(SYS, K, PROB.X, PROB.U, COV, 0.1, T + N)
    solver = QPSolver(stochastic_mpc(SYS, K, PROB.X, PROB.U, N=N, Q=PROB.Q, R=PROB.R, P=P))
    ws = np.random.default_rng(5).multivariate_normal(np.zeros(2), 400 * COV, T)
    res = run_loop(StochasticMPCController(solver, tight), _plant(ws), T, x0=X0)
    assert res.feasible_steps == T


def test_bad_input():
    for p in (0.0, 1.0, -0.1, 1.5):
        with pytest.raises(InvalidArgumentError):
            prs_quantile("gaussian_halfspace", p, 2)
    with pytest.raises(InvalidArgumentError, match="kind"):
        prs_quantile("student", 0.1, 2)
    with pytest.raises(InvalidArgumentError, match="symmetric"):
        error_covariances(SYS, K, [[1.0, 0.5], [0.0, 1.0]], 3)
    rng = np.random.default_rng(0)
    with pytest.raises(InconsistentDataError, match="not Gaussian"):
        noise_covariance(rng.uniform(-1.0, 1.0, (2000, 2)), "gaussian_ellipsoid")
    np.testing.assert_allclose(noise_covariance(rng.normal(0.0, 0.1, (5000, 2))), 0.01 * np.eye(2), atol=1e-3)
    with pytest.raises(InvalidArgumentError, match="20"):
        noise_covariance(rng.normal(size=(5, 2)))
    with pytest.raises(InvalidArgumentError, match="tightening"):
        stochastic_mpc(SYS, K, PROB.X, PROB.U, N=N, Q=PROB.Q, R=PROB.R, terminal="invariant")
    tight = prs_tightening(SYS, K, PROB.X, PROB.U, COV, 0.1, 5)
    with pytest.raises(InvalidArgumentError, match="variant"):
        StochasticMPCController(QPSolver(stochastic_mpc(SYS, K, PROB.X, PROB.U, N=3, Q=PROB.Q, R=PROB.R)), tight,
                                variant="direct")
    from casadi_rmpc.formulations import shrinking_tube_mpc

    plain = QPSolver(shrinking_tube_mpc(SYS, K, PROB.W, PROB.X, PROB.U, N=3, Q=PROB.Q, R=PROB.R))
    with pytest.raises(InvalidArgumentError, match="stochastic_mpc"):
        StochasticMPCController(plain, tight)


def test_constraint_tightening_smpc_is_recursively_feasible_and_refuses_bad_input():
    """Kouvaritakis & Cannon's SMPC on ampyc's sim_RMPC_SMPC: feasible at every step under vertex
    noise (its robust tightening of stages >= 2), with the stage-1 back-off at probability p."""
    from casadi_rmpc.formulations import constraint_tightening_smpc
    from casadi_rmpc.formulations.problems import pendulum_rmpc_smpc
    from casadi_rmpc.plants import LinearPlant
    from casadi_rmpc.runtime import MPCController, simulate
    from casadi_rmpc.sets import Polytope

    prob = pendulum_rmpc_smpc()
    s = prob.system
    Kc, Pc = s.lqr(prob.Q, prob.R)
    decl, offsets = constraint_tightening_smpc(s, Kc, prob.W, prob.X, prob.U, N=6, Q=prob.Q, R=prob.R, p=0.1, P=Pc)
    solver = QPSolver(decl)
    x_s = np.deg2rad([20.0, -5.0])  # the offsets are the defaults: solve(x) alone is the SMPC
    np.testing.assert_array_equal(solver.solve(x_s).u, solver.solve(x_s, **offsets).u)
    for r in range(10):
        res = simulate(MPCController(solver, **offsets), LinearPlant(s, prob.W, "vertex", seed=r, X=prob.X),
                       np.deg2rad([20.0, -5.0]), 40)
        assert res.feasible_steps == 40 and res.violations(prob.X, prob.U)["input"] == 0
    with pytest.raises(InvalidArgumentError, match="p ="):
        constraint_tightening_smpc(s, Kc, prob.W, prob.X, prob.U, N=6, Q=prob.Q, R=prob.R, p=1.0)
    tri = Polytope(np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]]), np.full(3, 0.01))
    with pytest.raises(InvalidArgumentError, match="box"):
        constraint_tightening_smpc(s, Kc, tri, prob.X, prob.U, N=6, Q=prob.Q, R=prob.R, p=0.1)
