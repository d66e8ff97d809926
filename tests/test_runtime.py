"""The runtime without physics (STYLE: dm_control's loop tests): timing contract, fallbacks, F8."""

import time

import numpy as np
import pytest

from casadi_rmpc.errors import InvalidArgumentError, PlantError
from casadi_rmpc.formulations import shrinking_tube_mpc
from casadi_rmpc.formulations.problems import p2_25
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import MPCController, ShiftedPlanFallback, Source, Step, run_loop
from casadi_rmpc.sets import Box
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.solvers.solution import Solution, Status


def RobustController(solver, K, U, shift=None):
    """The linear-MPC controller of these tests: a solver with the shifted-plan fallback."""
    return MPCController(solver, fallback=ShiftedPlanFallback(K, U, shift))


class FakePlant:
    """x+ = x + u with a 10 ms step; optionally a NaN measurement or a blow-up at given steps."""

    dt = 0.01

    def __init__(self, nan_at=(), explode_at=None):
        self.nan_at, self.explode_at, self.k, self.calls = set(nan_at), explode_at, 0, 0

    def reset(self, x0):
        self.x = np.asarray(x0, float)
        return self.x.copy()

    def state(self):
        return self.x.copy()

    def measure(self):
        return np.full_like(self.x, np.nan) if self.k in self.nan_at else self.x.copy()

    def step(self, u):
        self.calls += 1
        if self.explode_at is not None and self.k >= self.explode_at:
            raise PlantError("simulation unstable")
        self.x = self.x + 0.01 * np.asarray(u, float)
        self.k += 1
        return self.x.copy()


class FakeSolver:
    """Returns a scripted outcome per call: "ok", "infeasible", "raise" or "slow"."""

    def __init__(self, script):
        self.script, self.k = list(script), 0

    def solve(self, x, **params):
        what = self.script[self.k] if self.k < len(self.script) else "ok"
        self.k += 1
        if what == "raise":
            raise RuntimeError("solver crashed")
        if what == "slow":
            time.sleep(0.02)
        ok = what in ("ok", "slow")
        plan = {"v": np.array([1.0, 2.0, 3.0])} if ok else {}
        return Solution(Status.OPTIMAL if ok else Status(what), np.array([1.0]) if ok else np.array([np.nan]),
                        np.zeros(3), 0.0 if ok else np.nan, 0.0 if ok else np.inf, 1e-5, what, "fake",
                        plan_fn=lambda: plan)


U = Box([-5.0], [5.0])
K = np.array([[-1.0, 0.0]])


def test_control_dt_must_be_a_multiple_of_the_plant_step():
    ctrl = RobustController(FakeSolver([]), K, U)
    with pytest.raises(InvalidArgumentError, match="control_dt"):
        run_loop(ctrl, FakePlant(), 3, 0.015, x0=[0.0, 0.0])
    res = run_loop(ctrl, p := FakePlant(), 4, 0.03, x0=[0.0, 0.0])
    assert p.calls == 12 and res.x.shape == (5, 2)  # zero-order hold over 3 plant steps


def test_every_fault_triggers_the_documented_fallback_and_the_next_step_recovers():
    script = ["ok", "infeasible", "ok", "raise", "ok", "slow", "ok"]
    ctrl = RobustController(FakeSolver(script), K, U, shift="open_loop")
    res = run_loop(ctrl, FakePlant(nan_at={7}), 9, 0.01, budget_s=0.01, x0=[1.0, 0.0])
    kinds = [(f.step, f.kind) for f in res.faults]
    assert kinds == [(1, "infeasible"), (3, "exception"), (5, "deadline"), (7, "nan_measurement")]
    assert res.faults[0].action.startswith("shifted plan (k = 1)")  # v_{1|0} = 2
    assert res.u[1] == pytest.approx([2.0])
    assert "crashed" in res.faults[1].detail
    assert np.all(np.isfinite(res.u))
    for k in (2, 4, 6, 8):  # recovered: the solver's input is applied again
        assert res.u[k] == pytest.approx([1.0])
    assert res.deadline_misses >= 1


def test_backup_without_a_plan_is_clipped_state_feedback():
    ctrl = RobustController(FakeSolver(["infeasible"]), K, U)
    res = run_loop(ctrl, FakePlant(), 1, 0.01, x0=[10.0, 0.0])
    assert res.u[0] == pytest.approx([-5.0])  # Kx = -10 clipped to U
    assert res.faults[0].action == "u = Kx clipped to U"


def test_plant_instability_is_a_fault_not_an_exception():
    ctrl = RobustController(FakeSolver([]), K, U)
    res = run_loop(ctrl, FakePlant(explode_at=2), 5, 0.01, x0=[0.0, 0.0])
    assert res.stopped_early and res.faults[-1].kind == "plant"


def test_paced_mode_keeps_the_rate():
    ctrl = RobustController(FakeSolver([]), K, U)
    t = time.perf_counter()
    res = run_loop(ctrl, FakePlant(), 10, 0.01, paced=True, x0=[0.0, 0.0])
    assert time.perf_counter() - t >= 0.09 and res.deadline_misses == 0


def test_robust_controller_on_a_real_qp_falls_back_outside_the_roa():
    p = p2_25()
    Kl, _ = p.system.lqr(p.Q, p.R)
    s = QPSolver(shrinking_tube_mpc(p.system, Kl, p.W, p.X, p.U, N=5, Q=p.Q, R=p.R))
    ctrl = RobustController(s, Kl, p.U, shift="tube")
    plant = LinearPlant(p.system, p.W, "vertex", seed=0)
    res = run_loop(ctrl, plant, 30, 0.05, x0=[7.0, 1.0])
    assert not res.faults  # inside the ROA: no fallback, all QPs solved
    stats = res.latency_stats()
    assert stats["median_us"] > 0 and stats["max_us"] >= stats["p99_us"] >= stats["median_us"]
    step = ctrl([9.5, 0.0])  # outside X: infeasible -> shifted tube plan
    assert step.source is Source.FALLBACK and step.fault.action.startswith("shifted plan")
    assert np.all(np.abs(step.u) <= 4)


def test_iteration_limit_is_a_failed_solve_and_a_logged_fallback():
    """F8: a real QP solver stopped by its iteration limit reports "failed" (never a made-up
    success), the controller falls back to the shifted plan, and the next good solve recovers."""
    p = p2_25()
    Kl, _ = p.system.lqr(p.Q, p.R)
    d = shrinking_tube_mpc(p.system, Kl, p.W, p.X, p.U, N=5, Q=p.Q, R=p.R)
    good = QPSolver(d)
    starved = QPSolver(d, plugin="osqp", options={"osqp": {"max_iter": 2, "verbose": False, "polish": False}},
                       fallback=None)
    x = np.array([6.0, 1.0])
    sol = starved.solve(x)
    assert sol.status in ("failed", "inaccurate") and not sol.success and np.all(np.isnan(sol.u))

    class Switch:  # the good solver, then the starved one, then the good one again
        def __init__(self):
            self.k = 0

        def solve(self, x, **params):
            self.k += 1
            return (starved if self.k == 2 else good).solve(x)

    ctrl = RobustController(Switch(), Kl, p.U, shift="tube")
    res = run_loop(ctrl, LinearPlant(p.system, p.W, "vertex", seed=1), 5, 0.05, x0=x)
    assert [f.step for f in res.faults] == [1]
    assert res.faults[0].kind in ("failed", "inaccurate") and res.faults[0].action.startswith("shifted plan")
    assert np.all(p.X.contains(res.x, tol=1e-9)) and np.all(p.U.contains(res.u, tol=1e-9))


# --------------------------------------------------------------------------- the protocols
def _mock_plant(nx=2, dt=0.01):
    """A Plant fake typed by the protocol: x+ = x + dt u."""
    from unittest.mock import Mock

    from casadi_rmpc.runtime import Plant

    plant = Mock(spec=Plant)
    plant.dt, plant.nx = dt, nx
    state = {"x": np.zeros(nx)}

    def reset(x0):
        state["x"] = np.asarray(x0, float).copy()
        return state["x"].copy()

    def step(u):
        state["x"] = state["x"] + dt * np.asarray(u, float)
        return state["x"].copy()

    plant.reset.side_effect = reset
    plant.step.side_effect = step
    plant.state.side_effect = lambda: state["x"].copy()
    return plant


def test_task_owns_measurement_termination_and_success_and_the_observer_estimates():
    """Output feedback through the one loop: the Task measures y = C x + noise, the Observer
    turns it into x̂, the controller sees only x̂, the Task ends the episode and judges it."""
    from unittest.mock import Mock

    from casadi_rmpc import LTISystem
    from casadi_rmpc.runtime import Controller, LuenbergerObserver, Task

    sys_ = LTISystem([[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]], C=[[1.0, 0.0]], dt=0.1)
    assert sys_.ny == 1 and sys_.dt == 0.1
    L = np.array([[0.6], [0.9]])
    obs = LuenbergerObserver(sys_, L, x0_hat=[0.0, 0.0])
    rng = np.random.default_rng(0)

    class Plant:
        dt, nx = 0.1, 2

        def reset(self, x0):
            self.x = np.asarray(x0, float)
            return self.x.copy()

        def state(self):
            return self.x.copy()

        def step(self, u):
            self.x = sys_.step(self.x, u)
            return self.x.copy()

    task = Mock(spec=Task)
    task.measure.side_effect = lambda plant, k: sys_.C @ plant.state() + rng.normal(scale=1e-3, size=1)
    task.done.side_effect = lambda k, x: np.linalg.norm(x) < 0.05
    task.success.side_effect = lambda res: res.stop_reason == "task done"
    Kfb = np.array([[-3.0, -3.5]])
    seen = []
    ctrl = Mock(spec=Controller)
    ctrl.side_effect = lambda y, deadline_s=None: (seen.append(y), Step(Kfb @ y, Source.SOLVER))[1]
    res = run_loop(ctrl, Plant(), 400, 0.1, x0=[1.0, 0.0], task=task, observer=obs)
    assert res.success and res.stop_reason == "task done" and len(res.steps) < 400
    assert all(np.shape(y) == (2,) for y in seen)  # the controller got estimates, not y
    assert res.estimates.shape == (len(res.steps), 2)
    assert np.linalg.norm(res.estimates[-1] - res.x[-2]) < 0.05  # the estimate converged
    assert task.measure.call_count == len(res.steps)


def test_observer_rejects_unstable_error_dynamics():
    from casadi_rmpc import LTISystem
    from casadi_rmpc.errors import UnstableSystemError
    from casadi_rmpc.runtime import LuenbergerObserver

    sys_ = LTISystem([[1.1, 0.0], [0.0, 1.0]], [[0.0], [1.0]], C=[[1.0, 0.0]])
    with pytest.raises(UnstableSystemError, match="L"):
        LuenbergerObserver(sys_, [[0.5], [0.0]])


def test_loop_arguments_and_controller_output_are_checked():
    plant = _mock_plant()
    ok = MPCController(FakeSolver([]))
    with pytest.raises(InvalidArgumentError, match="control_dt"):
        run_loop(ok, plant, 3, 0.0, x0=[0.0, 0.0])
    fresh = _mock_plant()
    fresh.state.side_effect = AttributeError("no state")
    with pytest.raises(InvalidArgumentError, match="x0"):
        run_loop(ok, fresh, 3, 0.01)
    from casadi_rmpc.errors import DimensionError

    with pytest.raises(DimensionError, match="x0"):
        run_loop(ok, plant, 3, 0.01, x0=[0.0, 0.0, 0.0])  # a 3-vector for a 2-state plant
    res = run_loop(lambda y, deadline_s=None: "fast", plant, 3, 0.01, x0=[0.0, 0.0])
    assert res.stopped_early and res.faults[-1].kind == "bad_input" and "str" in res.faults[-1].detail
    with pytest.raises(InvalidArgumentError, match="solve"):
        MPCController("not a solver")


def test_linear_plant_rejects_a_disturbance_set_of_the_wrong_dimension():
    from casadi_rmpc.errors import DimensionError

    p = p2_25()
    with pytest.raises(DimensionError, match="W"):
        LinearPlant(p.system, Box([-0.1], [0.1]))


def test_fallback_policy_is_injectable():
    """A nonlinear robot's own fallback (here: brake to zero input) replaces the linear one."""
    class Brake:
        def observe(self, solution, step):
            pass

        def __call__(self, x, step):
            return np.zeros(1), "brake"

    ctrl = MPCController(FakeSolver(["infeasible"]), fallback=Brake())
    res = run_loop(ctrl, _mock_plant(), 2, 0.01, x0=[1.0, 0.0])
    assert res.faults[0].action == "brake" and res.u[0] == pytest.approx([0.0])
    assert res.steps[0].source is Source.FALLBACK and res.steps[1].source is Source.SOLVER
    assert res.status == ["fallback", "optimal"]


def test_plan_controller_follows_the_plan_with_feedback_and_bounds():
    from casadi_rmpc.runtime import PlanController

    u_plan, x_plan = np.array([[1.0], [2.0]]), np.zeros((3, 2))
    ctrl = PlanController(u_plan, x_plan, gains=[np.array([[-1.0, 0.0]])] * 2, u_bounds=([-1.5], [1.45]))
    res = run_loop(ctrl, _mock_plant(), 3, 0.01, x0=[0.5, 0.0])
    x = res.x[:, 0]
    assert res.u[0] == pytest.approx([1.0 - x[0]])  # u*_0 + K (x_0 - x*_0)
    assert res.u[1] == pytest.approx([1.45])  # 2 - x_1 = 1.495, clipped to the bound
    assert res.u[2] == pytest.approx([min(2.0 - x[2], 1.45)])  # after the plan: its last input and gain
    assert all(step.source is Source.ROLLOUT for step in res.steps)
    with pytest.raises(InvalidArgumentError, match="gains"):
        PlanController(u_plan, gains=[np.eye(1)])
