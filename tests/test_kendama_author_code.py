"""The author's code's design choices for the catch (``kendama.author_code``): its start checked by
containment, its QP against the same cost written out in cvxpy, the propagated nominal, the
observer's first estimate, bad input, and roll-outs in MuJoCo."""

import numpy as np
import pytest

from casadi_rmpc.algorithms import kendama as kd
from casadi_rmpc.algorithms.kendama import author_code as ac
from casadi_rmpc.errors import EmptySetError, InvalidArgumentError
from casadi_rmpc.sets import Box

V = Box([-0.06, -0.05], [0.055, 0.05])


@pytest.fixture(scope="module")
def design():
    return kd.design_catch(V, variant="author", choices="author")


@pytest.fixture(scope="module")
def solver(design, tmp_path_factory):
    from casadi_rmpc.codegen import compile_solver

    return compile_solver(kd.catch_declaration(design), tmp_path_factory.mktemp("author_cg"))


def test_start_sets_by_containment(design):
    """ê_0's set S = (Y_0 ⊕ -V̂_sym) ⊖ R^est: S ⊕ R^est ⊆ Y_0 ⊕ -V̂_sym; the nominal box holds
    S ⊕ -R^con; ē_0 - ê_0 = -0.6 x the (-, +) vertex of R^con, which lies in -R^con."""
    st, sets = design.author, design.sets
    m = np.maximum(np.abs(V.bounds()[0]), np.abs(V.bounds()[1]))
    target = design.E_tr.minkowski_sum(Box(-m, m))
    assert st.estimate_set.minkowski_sum(sets.R_est).issubset(target, tol=1e-9)
    assert st.estimate_set.minkowski_sum(sets.R_con.affine_map(-np.eye(2))).issubset(st.X_bar, tol=1e-9)
    lo, hi = sets.R_con.bounds()
    assert np.allclose(st.nominal_offset, -0.6 * np.array([lo[0], hi[1]]))
    assert sets.R_con.contains(-st.nominal_offset / 0.6, tol=1e-12)
    assert design.feasible and design.summary()["choices"] == "author"


def test_qp_against_the_cost_written_out(design, solver):
    """The declared QP's plan equals cvxpy's on the cost of the module docstring, at the first
    step and with a shrunk horizon (pinned stages), and u0 = ū_0 + K(ê - ē)."""
    cp = pytest.importorskip("cvxpy")
    T, sets, st = kd.T, design.sets, design.author
    rng = np.random.default_rng(0)
    for remaining in (T, 7):
        e_bar = rng.uniform(-0.1, 0.1, 2) + np.array([-0.2, -0.15]) * remaining / T
        e_hat, u_rel = e_bar + rng.uniform(-0.02, 0.02, 2), rng.uniform(-1, 1, 2)
        sol = solver.solve(e_bar, e_hat=e_hat, u_match=u_rel, stage_offsets=ac.stage_offsets(sets, T, remaining, st.X_bar),
                           input_offsets=sets.U_bar.b)
        assert sol.success
        u = cp.Variable((remaining, 2))
        e, cost, cons = cp.Constant(e_bar), 0, []
        for k in range(remaining):
            cons += [st.X_bar.A @ e <= st.X_bar.b, sets.U_bar.A @ u[k] <= sets.U_bar.b]
            cost += cp.quad_form(e, kd.Q) + k ** 2 * cp.quad_form(u[k], kd.R)
            if k:
                cost += cp.quad_form(u[k] - u[k - 1], ac.RATE_WEIGHT)
            e = e + kd.DT * u[k]
        # the whole-task declaration's one extra term: the rate from the last free stage to ū = 0
        cost += cp.quad_form(u[remaining - 1], ac.RATE_WEIGHT) if remaining < T else 0
        cost += cp.quad_form(u[0] - u_rel, ac.MATCH_WEIGHT)
        cp.Problem(cp.Minimize(cost), cons + [e == 0]).solve()
        plan = np.asarray(sol.plan["ubar"]).reshape(-1, 2)
        assert np.allclose(plan[:remaining], u.value, atol=1e-5)
        # pinned: -ē_k <= 0 <= ē_k, which the compiled solver holds 2e-11 apart (DAQP's zero tolerance,
        # codegen.warm): ū_k = (ē_{k+1} - ē_k) / dt within 2e-11 / 0.01
        assert np.allclose(plan[remaining:], 0, atol=2.5e-9)
        assert np.allclose(sol.u, plan[0] + kd.K_GAIN @ (e_hat - e_bar), atol=1e-9)


def test_nominal_is_propagated(design, solver):
    """ē_0 = ê_0 + offset, then ē_{t+1} = ē_t + dt ū_0 whatever ê does."""
    st = design.author
    calls = []
    ctrl = ac.PropagatedNominalController(solver, design.sets, st, T=kd.T, K=kd.K_GAIN, U=design.U,
                                          system=kd.system(), relative_velocity=lambda: np.array([0.8, -0.9]))
    rng = np.random.default_rng(1)
    e_hat = st.estimate_set.bounds()[0] + 0.01
    for t in range(5):
        step = ctrl(e_hat)
        calls.append(np.asarray(step.solution.plan["ubar"]).reshape(-1, 2)[0])
        e_hat = e_hat + kd.DT * step.u + rng.uniform(-0.01, 0.01, 2)
    n = np.array(ctrl.nominals)
    assert np.allclose(n[0], st.estimate_set.bounds()[0] + 0.01 + st.nominal_offset)
    assert np.allclose(n[1:], n[:-1] + kd.DT * np.array(calls[:-1]))
    assert not ctrl.faults
    ctrl.reset()
    assert ctrl.t == 0 and ctrl.nominals == [] and ctrl.e_bar is None


def test_first_estimate_is_the_nearest_point(design):
    obs = ac.NearestEstimateObserver(kd.system(), kd.L_GAIN, design.author.estimate_set)
    lo, hi = design.author.estimate_set.bounds()
    assert np.allclose(obs.reset(hi + [0.3, -0.001]), [hi[0], hi[1] - 0.001])
    assert np.allclose(obs.reset((lo + hi) / 2), (lo + hi) / 2)


def test_bad_input(design, tmp_path):
    from casadi_rmpc.codegen import compile_solver

    with pytest.raises(InvalidArgumentError):
        kd.design_catch(V, choices="nope")
    ours = compile_solver(kd.catch_declaration(kd.design_catch(V)), tmp_path)
    with pytest.raises(InvalidArgumentError):  # the author's policy with (9.12)'s solver
        ac.PropagatedNominalController(ours, design.sets, design.author, T=kd.T, K=kd.K_GAIN, U=design.U,
                                       system=kd.system(), relative_velocity=lambda: np.zeros(2))
    with pytest.raises(EmptySetError):  # Y_0 ⊕ -V̂ smaller than R^est: no ê_0
        ac.author_start(Box([-0.001, -0.001], [0.001, 0.001]), kd.AUTHOR_E_TR, kd.design_catch(Box(
            [-0.2, -0.2], [0.2, 0.2])).sets)


def test_author_catches_in_mujoco(design, solver):
    """Post-swing-up roll-outs with the author's choices: the QP solves at every step, the tube
    e - ē ∈ R^est ⊕ R^con holds (the code's own check, no trial failure), and balls are caught
    (12 roll-outs, seed 2)."""
    pytest.importorskip("mujoco")
    from casadi_rmpc.plants import Camera, CupBallPlant

    plant = CupBallPlant("force")
    rng = np.random.default_rng(2)
    outs = [kd.catch_rollout(plant, Camera([0.05 / 3, 0.05 / 3], seed=r), solver, design,
                             initial=kd.author_initial_state(rng)) for r in range(12)]
    assert all(o.infeasible_steps == 0 and not o.error and len(o.qp_latency_s) == kd.T for o in outs)
    assert sum(o.trial_failure for o in outs) <= 1
    assert sum(o.author_success for o in outs) >= 6


def test_feedforward_and_string_options():
    """The author's plant-side choices: the cup's command adds the ball's current velocity
    (``feedforward="measured"``); the string's limit stays on after a post-swing-up reset
    (``string=True``); an unknown feedforward is refused."""
    pytest.importorskip("mujoco")
    from casadi_rmpc.plants import CupBallPlant, CupVelocityServo

    plant = CupBallPlant("force")
    qpos, qvel = kd.author_initial_state(np.random.default_rng(0))
    plant.model.tendon_limited[:] = 0
    plant.reset_joints(np.r_[qpos, qvel])
    rel = kd.RelativeVelocityPlant(CupVelocityServo(plant), kd.BallPredictor(qvel[2:4]), feedforward="measured")
    ball = plant.joint_state()[6:8].copy()
    rel.step([0.3, -0.2])
    assert np.allclose(rel.last_command, np.array([0.3, -0.2]) + ball)
    with pytest.raises(InvalidArgumentError):
        kd.RelativeVelocityPlant(CupVelocityServo(plant), kd.BallPredictor(qvel[2:4]), feedforward="guess")
    # the author's initial-error box is e measured from the cup body's origin (its ball_to_cup)
    plant.reset_joints(np.r_[qpos, qvel])
    assert kd.AUTHOR_E_TR.contains(kd.relative_position(plant, "author"), tol=1e-12)
    assert kd.author_e_tr("text").contains(kd.relative_position(plant, "text"), tol=1e-12)
