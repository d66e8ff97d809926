"""The constrained LQR of [84] (formulations.sls, solvers.lmi.SLSConstrainedLQR, runtime.SLSController):
the FIR bounded-real LMI against the H∞ norm on a frequency grid, the responses' achievability,
robust constraint satisfaction in closed loop for every model within ε (F1), and bad input."""

import numpy as np
import pytest

pytest.importorskip("cvxpy")

import cvxpy as cp  # noqa: E402

from casadi_rmpc.errors import InvalidArgumentError  # noqa: E402
from casadi_rmpc.formulations.problems import p2_54  # noqa: E402
from casadi_rmpc.formulations.sls import fir_hinf_lmi, sls_constrained_lqr, small_gain_bound  # noqa: E402
from casadi_rmpc.plants import LinearPlant  # noqa: E402
from casadi_rmpc.runtime import SLSController, simulate  # noqa: E402
from casadi_rmpc.sets import grid_points  # noqa: E402
from casadi_rmpc.solvers.lmi import SLSConstrainedLQR  # noqa: E402
from casadi_rmpc.solvers.sdp import solve_sdp  # noqa: E402


def hinf_by_frequency(G) -> float:
    """max over a fine frequency grid of σ_max(Σ_k G_k e^{-jω(k+1)})."""
    ws = np.linspace(0, np.pi, 4001)
    return max(np.linalg.norm(sum(g * np.exp(-1j * w * (k + 1)) for k, g in enumerate(G)), 2) for w in ws)


def test_fir_bounded_real_lmi_matches_the_hinf_norm():
    rng = np.random.default_rng(0)
    G = [rng.normal(size=(3, 2)) * 0.5 ** k for k in range(4)]
    norm = hinf_by_frequency(G)
    for gamma, feasible in ((1.02 * norm, True), (0.98 * norm, False)):
        prob = cp.Problem(cp.Minimize(0), fir_hinf_lmi([cp.Constant(g) for g in G], gamma))
        assert solve_sdp(prob).success is feasible, (gamma, norm)


@pytest.fixture(scope="module")
def small_eps():
    prob = p2_54()
    solver = SLSConstrainedLQR(prob.system, prob.X, prob.U, sigma_w=0.1, eps_A=0.02, eps_B=0.02, Q=prob.Q, R=prob.R,
                               hinf=False)
    return prob, solver


def test_responses_are_achievable_fir(small_eps):
    prob, solver = small_eps
    status, (Px, Pu), _ = solver.solve([1.0, -1.0])
    A, B = prob.system.nominal.A, prob.system.nominal.B
    assert status == "optimal" and np.allclose(Px[0], np.eye(2))
    for k in range(len(Px) - 1):
        assert np.allclose(Px[k + 1], A @ Px[k] + B @ Pu[k], atol=1e-6)
    assert np.allclose(A @ Px[-1] + B @ Pu[-1], 0, atol=1e-6)
    assert 0.02 * np.max(np.abs(Px).sum(axis=(0, 2))) + 0.02 * np.max(np.abs(Pu).sum(axis=(0, 2))) <= 0.2 + 1e-6


def test_closed_loop_keeps_constraints_for_every_model_within_eps(small_eps):
    """F1: from every feasible grid state, 40 steps under models switching among the vertices of
    P-2.54's uncertainty scaled to ε = 0.02, vertex disturbances: no violation."""
    prob, solver = small_eps
    A0, B0 = prob.system.nominal.A, prob.system.nominal.B
    models = [(A0 + 0.2 * (A - A0), B0 + 0.2 * (B - B0)) for A, B in prob.system.vertex_pairs]
    runs = 0
    for i, x0 in enumerate(grid_points(prob.X, 10)):
        status, resp, _ = solver.solve(x0)
        if resp is None:
            continue
        plant = LinearPlant(prob.system.nominal, prob.W, "vertex", seed=i, models=models, model_switching=True)
        tr = simulate(SLSController(resp), plant, x0, 40)
        assert tr.violations(prob.X, prob.U) == {"state": 0, "input": 0}
        runs += 1
    assert runs >= 3


def test_p2_54_bounds_leave_no_feasible_state():
    """With ε = 0.1 the small-gain margin alone exceeds τ_∞ = 0.2: infeasible everywhere; the bound
    scales with ε and allows ε = 0.02."""
    prob = p2_54()
    b1, b02 = small_gain_bound(prob.system, 0.1, 0.1), small_gain_bound(prob.system, 0.02, 0.02)
    assert b1 > 0.2 > b02 and abs(b1 / b02 - 5) < 1e-3
    solver = SLSConstrainedLQR(prob.system, prob.X, prob.U, sigma_w=0.1, eps_A=0.1, eps_B=0.1, hinf=False)
    assert solver.solve([0.0, 0.0])[1] is None


def test_bad_input_is_refused():
    prob = p2_54()
    with pytest.raises(InvalidArgumentError, match="τ"):
        sls_constrained_lqr(prob.system, prob.X, prob.U, sigma_w=0.1, eps_A=0.1, eps_B=0.1, tau_inf=1.0)
    with pytest.raises(InvalidArgumentError, match="non-negative"):
        sls_constrained_lqr(prob.system, prob.X, prob.U, sigma_w=-0.1, eps_A=0.1, eps_B=0.1)
    with pytest.raises(InvalidArgumentError, match="LPVSystem"):
        sls_constrained_lqr(prob.system.nominal, prob.X, prob.U, sigma_w=0.1, eps_A=0.1, eps_B=0.1)
