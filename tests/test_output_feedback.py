"""Ch. 9's output-feedback tube MPC: the sets (9.9)-(9.11) and (9.14) checked independently,
problem (9.12) declared once against per-horizon declarations, compiled against interpreted,
the guarantee (9.17) in closed loop, bad input, and the catch in MuJoCo."""

import numpy as np
import pytest
from independent import lp_support, vertex_support

from casadi_rmpc.algorithms import kendama as kd
from casadi_rmpc.errors import EmptySetError, InvalidArgumentError, UnstableSystemError
from casadi_rmpc.formulations import (
    initial_estimate,
    output_feedback_tube_mpc,
    output_feedback_tube_sets,
    stage_offsets,
)
from casadi_rmpc.runtime import LuenbergerObserver, OutputFeedbackTubeController, run_loop
from casadi_rmpc.sets import Box, Polytope
from casadi_rmpc.solvers import QPSolver

SYS = kd.system()
V = Box([-0.05, -0.05], [0.05, 0.05])
E_TR = kd.AUTHOR_E_TR
E = kd.state_set(E_TR)
U = Box([-8.0, -8.0], [8.0, 8.0])


@pytest.fixture(scope="module")
def sets():
    return output_feedback_tube_sets(SYS, kd.K_GAIN, kd.L_GAIN, E, U, V)


def _directions(k=64):
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    return np.c_[np.cos(a), np.sin(a)]


def test_tube_sets_are_robust_invariant_by_vertices(sets):
    """(9.10), (9.11): every vertex maps into the set under every vertex of the disturbances."""
    A_est, A_con = SYS.A - kd.L_GAIN, SYS.A + SYS.B @ kd.K_GAIN
    Re, Rc = sets.R_est, sets.R_con
    for d in Re.vertices:
        for v in V.vertices:
            assert np.all(Re.A @ (A_est @ d - kd.L_GAIN @ v) <= Re.b + 1e-9)
    for d in Rc.vertices:
        for de in Re.vertices:
            for v in V.vertices:
                assert np.all(Rc.A @ (A_con @ d + kd.L_GAIN @ (de + v)) <= Rc.b + 1e-9)


def test_tube_sets_are_near_minimal(sets):
    """For A = I, diagonal 0 < L < 1 and box V, the mRPI set of (9.10) is V itself (Σ (1-l)^i l = 1)."""
    for d in _directions():
        assert vertex_support(sets.R_est.vertices, d) == pytest.approx(vertex_support(V.vertices, d), abs=1e-3)


def test_tightened_sets_by_support_lps(sets):
    """(9.9): Ē ⊕ R^est ⊕ R^con ⊆ E and Ū ⊕ K R^con ⊆ U, support by support (HiGHS LPs)."""
    for d in _directions():
        lhs = (lp_support(sets.E_bar.A, sets.E_bar.b, d) + lp_support(sets.R_est.A, sets.R_est.b, d)
               + lp_support(sets.R_con.A, sets.R_con.b, d))
        assert lhs <= lp_support(E.A, E.b, d) + 1e-9
        KR = sets.R_con.vertices @ kd.K_GAIN.T
        assert lp_support(sets.U_bar.A, sets.U_bar.b, d) + vertex_support(KR, d) <= lp_support(U.A, U.b, d) + 1e-9


def test_initial_estimate_bounds_every_initial_error(sets):
    """(9.14) with E_tr: e_0 - ê_0 ∈ R^est for every vertex e_0 of E_tr; as printed (E) it is empty."""
    e0 = initial_estimate(sets.R_est, E_TR)
    for v in E_TR.vertices:
        assert sets.R_est.contains(v - e0, tol=1e-9)
    with pytest.raises(EmptySetError):
        initial_estimate(sets.R_est, E)  # -(R^est ⊖ E): the printed form


def test_empty_tightening_is_reported_not_raised():
    big = output_feedback_tube_sets(SYS, kd.K_GAIN, kd.L_GAIN, E, U, Box([-0.2, -0.2], [0.2, 0.2]))
    assert not big.feasible
    with pytest.raises(EmptySetError):
        output_feedback_tube_mpc(SYS, kd.K_GAIN, big, T=5, Q=kd.Q, R=kd.R)


def test_bad_gains_raise():
    with pytest.raises(InvalidArgumentError):
        output_feedback_tube_sets(SYS, kd.K_GAIN, 2.5 * np.eye(2), E, U, V)  # A - L not Schur
    with pytest.raises(InvalidArgumentError):
        output_feedback_tube_sets(SYS, kd.K_GAIN, np.eye(3) * 0.2, E, U, V)
    with pytest.raises(UnstableSystemError):
        LuenbergerObserver(SYS, 2.5 * np.eye(2), form="prediction")
    with pytest.raises(InvalidArgumentError):
        LuenbergerObserver(SYS, 0.2 * np.eye(2), form="textbook")


def test_shrinking_declaration_equals_per_horizon_declarations(sets):
    """One declaration of horizon T with pinned stages = (9.12) declared for each horizon N_r."""
    T = 8
    one = QPSolver(output_feedback_tube_mpc(SYS, kd.K_GAIN, sets, T=T, Q=kd.Q, R=kd.R))
    e_hat = initial_estimate(sets.R_est, E_TR)
    fixed = {"input_offsets": sets.U_bar.b, "tube_offsets": sets.R_con.b}
    for Nr in (8, 5, 2, 1):
        own = QPSolver(output_feedback_tube_mpc(SYS, kd.K_GAIN, sets, T=Nr, Q=kd.Q, R=kd.R))
        a = one.solve(e_hat * Nr / T, stage_offsets=stage_offsets(sets, T, Nr), **fixed)
        b = own.solve(e_hat * Nr / T, **fixed)
        assert a.status == b.status
        if b.success:
            assert np.allclose(a.u, b.u, atol=1e-6) and a.objective == pytest.approx(b.objective, rel=1e-6, abs=1e-8)
            ebar = np.asarray(a.plan["ebar"]).reshape(-1, 2)
            assert np.allclose(ebar[Nr:], 0.0, atol=1e-7)  # ē_{N_r} = 0 and after


def test_compiled_equals_interpreted_along_a_task(sets, tmp_path):
    from casadi_rmpc.codegen import compile_solver

    d = output_feedback_tube_mpc(SYS, kd.K_GAIN, sets, T=kd.T, Q=kd.Q, R=kd.R)
    c, i = compile_solver(d, tmp_path), QPSolver(d)
    fixed = {"input_offsets": sets.U_bar.b, "tube_offsets": sets.R_con.b}
    e = initial_estimate(sets.R_est, E_TR)
    for t in range(kd.T):
        p = {"stage_offsets": stage_offsets(sets, kd.T, kd.T - t), **fixed}
        a, b = c.solve(e, **p), i.solve(e, **p)
        assert a.status == b.status == "optimal"
        assert np.allclose(a.u, b.u, atol=1e-5)
        e = e + kd.DT * a.u


class _NoisyIntegrator:
    """(9.4) with W = {0}: the plant, and its Task: y = e + v with v i.i.d. uniform in a box."""

    dt, nx = None, 2

    def __init__(self, e0, v_half, rng):
        self.e, self.v_half, self.rng, self.trace = np.asarray(e0, float), v_half, rng, []

    def reset(self, x0):
        self.e = np.asarray(x0, float)
        return self.e

    def state(self):
        return self.e

    def step(self, u):
        self.e = self.e + kd.DT * np.asarray(u, float)
        return self.e

    def measure(self, plant, k):
        self.trace.append(self.e.copy())
        return self.e + self.rng.uniform(-self.v_half, self.v_half)

    def done(self, k, x):
        return False

    def success(self, result):
        return True


def _closed_loop(v_design, v_true, trials, seed):
    sets = output_feedback_tube_sets(SYS, kd.K_GAIN, kd.L_GAIN, E, U, Box(-v_design, v_design))
    d = output_feedback_tube_mpc(SYS, kd.K_GAIN, sets, T=kd.T, Q=kd.Q, R=kd.R)
    solver = QPSolver(d)
    ctrl = OutputFeedbackTubeController(solver, sets, T=kd.T, K=kd.K_GAIN, U=U)
    e0_hat = initial_estimate(sets.R_est, E_TR)
    rng = np.random.default_rng(seed)
    infeasible = violations = 0
    lo, hi = E_TR.vertices.min(axis=0), E_TR.vertices.max(axis=0)
    for _ in range(trials):
        plant = _NoisyIntegrator(rng.uniform(lo, hi), v_true, rng)
        obs = LuenbergerObserver(SYS, kd.L_GAIN, x0_hat=e0_hat, form="prediction")
        res = run_loop(ctrl, plant, kd.T, x0=plant.e, task=plant, observer=obs)
        infeasible += sum(s != "optimal" for s in res.status)
        violations += int(np.sum(~E.contains(res.x, tol=1e-9))) + int(np.sum(~U.contains(res.u, tol=1e-9)))
    return infeasible, violations


def test_guarantee_in_closed_loop_when_the_support_covers_the_noise():
    """Assumption 9.4 / (9.17): with V̂ ⊇ V, (9.12) stays feasible and e_t ∈ E, u_t ∈ U throughout
    (F1: 40 trials x 25 steps, seed 3, noise uniform in V)."""
    infeasible, violations = _closed_loop(np.array([0.05, 0.05]), np.array([0.05, 0.05]), 40, 3)
    assert infeasible == 0 and violations == 0


def test_support_size_decides_feasibility_at_t0():
    """Def. 9.1 (P2): a V̂ much smaller than E_tr leaves (9.14) without a point, a large one empties
    Ē(n); either way the design says it is infeasible (every roll-out is then a Trial Failure)."""
    assert kd.design_catch(Box([-0.05, -0.05], [0.05, 0.05])).feasible
    small = kd.design_catch(Box([-0.005, -0.005], [0.005, 0.005]))
    assert small.e0_hat is None and not small.feasible
    assert not kd.design_catch(Box([-0.2, -0.2], [0.2, 0.2])).feasible


def test_prediction_observer_error_dynamics():
    """ê⁺ = Aê + Bu + L(y - ê): e⁺ - ê⁺ = (A - L)(e - ê) - L v exactly."""
    rng = np.random.default_rng(0)
    obs = LuenbergerObserver(SYS, kd.L_GAIN, x0_hat=np.zeros(2), form="prediction")
    e = np.array([0.1, -0.2])
    v = rng.uniform(-0.05, 0.05, 2)
    e_hat = obs.reset(e + v)
    for _ in range(10):
        u = rng.uniform(-1, 1, 2)
        delta = e - e_hat
        e_next = e + kd.DT * u
        v_next = rng.uniform(-0.05, 0.05, 2)
        e_hat = obs.update(e_next + v_next, u)
        assert np.allclose(e_next - e_hat, (SYS.A - kd.L_GAIN) @ delta - kd.L_GAIN @ v)
        e, v = e_next, v_next


def test_state_set_9_5():
    B = kd.state_set(Polytope.from_vertices([[-0.3, -0.2], [-0.1, 0.25], [0.2, 0.0]]))
    assert np.allclose(B.vertices.max(axis=0), [0.3, 0.25])


@pytest.fixture(scope="module")
def mujoco_catch(tmp_path_factory):
    pytest.importorskip("mujoco")
    from casadi_rmpc.codegen import compile_solver
    from casadi_rmpc.plants import CupBallPlant

    design = kd.design_catch(V, variant="soft")
    solver = compile_solver(kd.catch_declaration(kd.design_catch(V)), tmp_path_factory.mktemp("cg"))
    return CupBallPlant("force"), solver, design


def test_velocity_servo_tracks_its_command():
    pytest.importorskip("mujoco")
    from casadi_rmpc.plants import CupBallPlant, CupVelocityServo

    plant = CupBallPlant("force")
    plant.reset(np.zeros(6))
    servo = CupVelocityServo(plant)
    for _ in range(5):  # one control step
        servo.step([0.5, -0.3])
    assert np.allclose(servo.cup_velocity(), [0.5, -0.3], atol=0.03)
    with pytest.raises(InvalidArgumentError):
        CupVelocityServo(CupBallPlant("velocity"))
    with pytest.raises(InvalidArgumentError):
        CupVelocityServo(plant, tau=1e-4)


def test_catch_in_mujoco(mujoco_catch):
    """Post-swing-up catches ("soft" variant, true support): (9.12) feasible at all T steps, e in E,
    and most balls end in the cup (20 roll-outs, seed 5; the campaign measures 75-95 %)."""
    from casadi_rmpc.plants import Camera, CupVelocityServo

    plant, solver, design = mujoco_catch
    rng = np.random.default_rng(5)
    outcomes = [kd.catch_rollout(plant, Camera([0.05 / 3, 0.05 / 3], seed=5 + r), solver, design,
                                 initial=kd.author_initial_state(rng), record=r == 0) for r in range(20)]
    assert all(o.infeasible_steps == 0 and not o.trial_failure and not o.error for o in outcomes)
    assert sum(o.success for o in outcomes) >= 12 and sum(o.author_success for o in outcomes) >= 12
    first = outcomes[0]
    assert len(first.qp_latency_s) == kd.T and len(first.trace["e"]) == int(kd.ROLLOUT_S / kd.DT)
    with pytest.raises(InvalidArgumentError):
        kd.design_catch(V, variant="nope")
    with pytest.raises(InvalidArgumentError):  # the relative plant continues an episode, it never resets
        kd.RelativeVelocityPlant(CupVelocityServo(plant),
                                 kd.BallPredictor([0.0, 0.0])).reset(np.zeros(2))


def test_catch_campaign_task_is_a_pure_function_of_its_seed(mujoco_catch, tmp_path):
    """A roll-out that raises is reported with its seed; the same seed gives the same roll-out."""
    from casadi_rmpc.experiments.montecarlo import run_campaign

    bounds = kd.box_bounds
    case = kd.CatchCase(50, bounds(V), bounds(kd.author_e_tr("text")), "post_swingup", "text")
    bad = kd.CatchCase(50, bounds(V), bounds(kd.author_e_tr("text")), "end_to_end", "text")  # no swing-up plan
    task = kd.CatchCampaign((case, bad), (bounds(V), bounds(kd.AUTHOR_E_TR)), str(tmp_path), (0.05 / 3, 0.05 / 3), 0)
    res = run_campaign(task, [(0, 0), (0, 1), (1, 0)], workers=1, progress=False)
    again = task((0, 1))
    assert res.results[(0, 1)]["success"] == again["success"] and res.results[(0, 1)]["e_final"] == again["e_final"]
    assert list(res.failures) == [(1, 0)] and "swing-up plan" in res.failures[(1, 0)]
