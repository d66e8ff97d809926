"""Chapter 3 simple robust MPC (issue 4, first part): bounds, bank of horizons, Theorem 3.1, F1."""

import numpy as np
import pytest

from casadi_rmpc.errors import InvalidArgumentError
from casadi_rmpc.formulations import net_additive_bound, simple_robust_mpc, terminal_cost_matrix
from casadi_rmpc.formulations.problems import K_CH3 as K
from casadi_rmpc.formulations.problems import p2_25, p2_54
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import MPCController, simulate
from casadi_rmpc.sets import grid_roa
from casadi_rmpc.solvers import QPSolver, SolverBank

PROB = p2_54()


@pytest.fixture(scope="module")
def bank():
    return simple_robust_mpc(PROB.system, K, PROB.W, PROB.X, PROB.U, N=4, Q=PROB.Q, R=PROB.R)


@pytest.fixture(scope="module")
def controller(bank):
    return MPCController(SolverBank([QPSolver(d) for d in bank.declarations]))


def test_net_additive_bound_against_sampling(rng):
    """(2.57): w̃_max bounds ||Δ_A x + Δ_B u + w||_∞ at sampled uncertainty, states and inputs."""
    wt = net_additive_bound(PROB.system, PROB.W, PROB.X, PROB.U)
    assert wt == pytest.approx(0.1 * 8 + 0.1 * 4 + 0.1)  # ||Δ_A||_∞ = ||Δ_B||_∞ = 0.1 on P-2.54
    dA, dB = PROB.system.delta_A, PROB.system.delta_B
    worst = 0.0
    for _ in range(2000):
        a, b = rng.dirichlet(np.ones(len(dA))), rng.dirichlet(np.ones(len(dB)))
        DA, DB = sum(x * d for x, d in zip(a, dA)), sum(x * d for x, d in zip(b, dB))
        x, u, w = rng.uniform(-8, 8, 2), rng.uniform(-4, 4, 1), rng.uniform(-0.1, 0.1, 2)
        worst = max(worst, np.max(np.abs(DA @ x + DB @ u + w)))
    assert worst <= wt + 1e-12


def test_terminal_cost_satisfies_3_15():
    nom = PROB.system.nominal
    Acl = nom.A + nom.B @ K
    PN = terminal_cost_matrix(Acl, PROB.Q, PROB.R, K)
    M = -PN + PROB.Q + K.T @ PROB.R @ K + Acl.T @ PN @ Acl
    assert np.max(np.abs(np.linalg.eigvalsh((M + M.T) / 2))) < 1e-8
    assert np.min(np.linalg.eigvalsh(PN)) > 0


def test_one_step_problem_is_feasible_on_the_terminal_set(bank):
    """Remark 3.1: (3.6a) is exact, so N_t = 1 is feasible everywhere in X_N (u = Kx works)."""
    s = QPSolver(bank.declarations[0])
    for v in bank.terminal_set.vertices:
        assert s.solve(v).success


def test_closed_loop_vertex_switching_theorem_3_1(bank, controller):
    """F1 + Theorem 3.1: from ROA vertices, with the model switched among the vertex pairs every
    step (and at the true model), some horizon stays feasible and no constraint is violated."""
    roa = grid_roa(lambda x: controller.solver.solve(x).success, PROB.X, 9)
    starts = np.vstack([roa.hull.vertices, roa.hull.vertices.mean(axis=0)])
    true = p2_25().system  # the true (A, B) of (2.54)
    true_model = [(true.A, true.B)]
    for i, x0 in enumerate(starts):
        for models, switching in ((PROB.system.vertex_pairs, True), (true_model, False)):
            for sampler in ("vertex", "worst_case"):
                plant = LinearPlant(PROB.system.nominal, PROB.W, sampler, seed=i, X=PROB.X, models=models,
                                    model_switching=switching)
                traj = simulate(controller, plant, x0, 20)
                assert traj.feasible_steps == 20, (x0, traj.status)
                assert traj.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}


def test_bad_input():
    with pytest.raises(InvalidArgumentError, match="LPVSystem"):
        simple_robust_mpc(PROB.system.nominal, K, PROB.W, PROB.X, PROB.U, N=3, Q=PROB.Q, R=PROB.R)
    with pytest.raises(InvalidArgumentError, match="norm"):
        net_additive_bound(PROB.system, PROB.W, PROB.X, PROB.U, "fro")


def test_rollout_policy_3_25_keeps_constraints(bank):
    """(3.25): one solve at t = 0 with N̄_0, the policy rolled out on the measured w̃, then K x:
    no violation, and x ∈ X_N from t = N̄_0 on, from the vertices of each N̄_0-step set."""
    from casadi_rmpc.runtime import RolloutController
    from casadi_rmpc.solvers import circle_directions, direction_roa

    for N0, d in enumerate(bank.declarations, start=1):
        pts, ok = direction_roa(d, circle_directions(8))
        ctrl = RolloutController(QPSolver(d), PROB.system.nominal, K)
        for i, x0 in enumerate(pts[ok] * 0.999):
            plant = LinearPlant(PROB.system.nominal, PROB.W, "vertex", seed=i, models=PROB.system.vertex_pairs,
                                model_switching=True)
            ctrl.reset()
            tr = simulate(ctrl, plant, x0, N0 + 8)
            assert tr.status[0] == "optimal" and set(tr.status[N0:]) == {"terminal"}
            assert tr.violations(PROB.X, PROB.U) == {"state": 0, "input": 0}
            assert bank.terminal_set.contains(tr.x[N0:], tol=1e-7).all()
