"""One transport episode of Algorithm 7 on ``runtime.run_loop``: the leader's MPC (10.19) as the
Controller, the rod with the period's later events (the follower at t + δ, the leader's inference
and the switch (10.18) at t + T_s) as the Plant, the transport as the Task."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ...errors import InvalidArgumentError, PlantError
from ...plants.rod_world import Layout, RodModelPlant, rod_hits
from ...runtime.protocols import Source, Step
from ...systems.rod import follower_state, rod_transport
from .robots import (
    S0,
    S_TAR,
    STRATEGIES,
    Config,
    ObstacleMemory,
    _critical_point,
    follower_reaction,
    infer_critical_point,
)

__all__ = ["TrialResult", "LeaderController", "RodPeriodPlant", "TransportTask", "run_trial"]


@dataclass
class TrialResult:
    """One trial: outcome ("success", "collision", "timeout", "invalid_start", "blocked_target"),
    steps, the trajectory, switches, inferred and true critical points, solver statistics."""

    strategy: str
    outcome: str
    steps: int
    states: list = field(default_factory=list)
    leader_is_initial: list = field(default_factory=list)
    switches: list = field(default_factory=list)
    inferred_points: list = field(default_factory=list)
    true_critical_points: list = field(default_factory=list)
    leader_points: list = field(default_factory=list)
    solve_ms: list = field(default_factory=list)
    solver_failures: int = 0
    dropped_returns: int = 0
    buffer_overflow: int = 0
    follower_inference_error: float = 0.0
    leader_inference_error: float = 0.0
    switch_mismatches: int = 0

    def to_dict(self) -> dict:
        """Plain fields (picklable, JSON-able)."""
        return dict(self.__dict__)


class _Model:
    """The joint model's pieces the robots use: f_c and its input Jacobians (linear in u and v)."""

    def __init__(self, params):
        import casadi as ca

        sys_ = rod_transport(params)
        self.f = sys_.f
        w = sys_.u
        jac = ca.jacobian(sys_.xdot, w)
        self.B = ca.Function("B", [sys_.x, w], [jac])
        self.params = params

    def xdot(self, S, u, v):
        return np.asarray(self.f(S, np.r_[u, v], []), float).ravel()

    def infer(self, S_a, S_b, h, known, which):
        """The unknown robot's input from an Euler step S_b = S_a + h f_c(S_a, u, v): the velocity
        rows (2, 4, 6) are affine in it with an invertible 3x3 block (Assumptions 10.4-10.5)."""
        rows = [1, 3, 5]
        zeros = np.zeros(3)
        w0 = np.r_[zeros, known] if which == "leader" else np.r_[known, zeros]
        base = self.xdot(S_a, w0[:3], w0[3:])[rows]
        B = np.asarray(self.B(S_a, w0), float)[rows]
        Bx = B[:, :3] if which == "leader" else B[:, 3:]
        acc = (np.asarray(S_b) - np.asarray(S_a))[rows] / h
        return np.linalg.solve(Bx, acc - base)


class _Team:
    """What the two robots know during one trial, shared by the leader's controller (at t) and
    the period's later events (``RodPeriodPlant``): their obstacle memories, the roles, the
    follower's last input, the leader's plan, and the trial's records."""

    def __init__(self, strategy: str, cfg: Config, res: TrialResult, record: bool):
        self.strategy, self.cfg, self.res, self.record = strategy, cfg, res, record
        self.lead_mem, self.fol_mem, self.inferred = ObstacleMemory(), ObstacleMemory(), ObstacleMemory()
        self.v_prev = np.zeros(3)
        self.initial_leads = True  # is the current leader the initial one?
        self.plan = None
        self.f_err, self.l_err = [], []
        self.k = 0

    def known_obstacles(self) -> ObstacleMemory:
        return self.lead_mem.union(self.inferred) if self.strategy != "no_learning" else self.lead_mem


class LeaderController:
    """Algorithm 7 at time t: the leader senses, solves (10.19) warm from its shifted previous
    solution, and applies u_t (10.11) over the period; a failed solve is counted and falls back
    to the previous plan's next input (else zero). A ``runtime`` Controller."""

    def __init__(self, solver, team: _Team, physical):
        self.solver, self.team, self.physical = solver, team, physical
        self.capacity = len(solver.declaration.parameters["obstacle_mask"][1])  # the declaration's buffer

    def __call__(self, S, deadline_s: float | None = None) -> Step:
        team, cfg, res = self.team, self.team.cfg, self.team.res
        S = np.asarray(S, float)
        res.dropped_returns += team.lead_mem.add(self.physical.scan(np.array([S[0], S[2]]), cfg.rays, cfg.reach))
        obs, mask, over = team.known_obstacles().buffer(S, self.capacity, cfg.params)
        res.buffer_overflow = max(res.buffer_overflow, over)
        plan = team.plan
        warm = {} if plan is None else {"z_init": np.r_[S, plan[3:], plan[-3:]]}  # x_0, u_1.., u_{N-1}, u_{N-1}
        t0 = time.perf_counter()
        sol = self.solver.solve(S, obstacles=obs, obstacle_mask=mask, target=S_TAR,
                                track_follower=[0.0 if team.initial_leads else 1.0], **warm)
        res.solve_ms.append((time.perf_counter() - t0) * 1e3)
        if sol.success:
            team.plan = np.asarray(sol.plan["u"]).ravel()
            u, source = team.plan[:3].copy(), Source.SOLVER
        else:  # a logged fallback: the previous plan's next input, else nothing
            res.solver_failures += 1
            u = plan[3:6].copy() if plan is not None else np.zeros(3)
            team.plan = None if plan is None else np.r_[plan[3:], plan[-3:]]
            source = Source.FALLBACK
        bound = np.array([cfg.F_a, cfg.F_p, cfg.tau])
        return Step(np.clip(u, -bound, bound), source, sol, sol.solve_time_s)


class RodPeriodPlant:
    """The rod over one sampling period as the leader's input meets it (a ``runtime`` Plant): on
    [t, t + δ) the follower keeps its previous input; at t + δ it infers û_t, senses and reacts
    (10.13); on [t + δ, t + T_s) both inputs act; at t + T_s the leader infers v̂ and the critical
    point (10.14)-(10.16), and a switch (10.18) that both robots decide swaps the roles. ``physical``
    is the text's model (``RodModelPlant``) or ``plants.MujocoRodPlant``."""

    dt = None
    nx = 6

    def __init__(self, physical, team: _Team, model: "_Model"):
        self.physical, self.team, self.model = physical, team, model

    def reset(self, x0) -> np.ndarray:
        """The rod at ``x0``."""
        return self.physical.reset(x0)

    def state(self) -> np.ndarray:
        """The rod's state in the current leader's coordinates (10.2)."""
        return self.physical.state()

    def step(self, u) -> np.ndarray:
        """One sampling period under the leader's u_t (see the class docstring)."""
        team, cfg, res, model = self.team, self.team.cfg, self.team.res, self.model
        p, plant = cfg.params, self.physical
        bound = np.array([cfg.F_a, cfg.F_p, cfg.tau])
        S = plant.state()
        plant.advance(u, team.v_prev, cfg.delta)
        S_d = plant.state()
        # t + δ: the follower infers û, senses, reacts (10.13)
        u_hat = model.infer(S, S_d, cfg.delta, team.v_prev, "leader")
        team.f_err.append(float(np.max(np.abs(u_hat - u))))
        fs = follower_state(S_d, p)
        R, Rdot = fs[[0, 2]], fs[[1, 3]]
        res.dropped_returns += team.fol_mem.add(plant.scan(R, cfg.rays, cfg.reach))
        crit = _critical_point(R, Rdot, team.fol_mem.points, cfg.d_cr)
        v = cfg.K2 * u_hat
        fol_switch = False
        if crit is not None:
            reaction, d = follower_reaction(R, np.array([S_d[0], S_d[2]]), crit, cfg)
            v = v + reaction
            fol_switch = d <= cfg.d_thr
            if team.record:
                res.true_critical_points.append(crit.tolist())
        v = np.clip(v, -bound, bound)
        h = cfg.dt - cfg.delta
        plant.advance(u, v, h)
        S_next = plant.state()
        # t + T_s: the leader infers v̂ and, where it departs from K_2 u, the critical point
        v_hat = model.infer(S_d, S_next, h, u, "follower")
        team.l_err.append(float(np.max(np.abs(v_hat - v))))
        lead_switch = False
        diff = v_hat[:2] - cfg.K2 * u[:2]
        if team.strategy != "no_learning" and float(np.linalg.norm(diff)) >= cfg.infer_threshold:
            c_hat, d_hat = infer_critical_point(S_d, diff, cfg)
            team.inferred.add(c_hat[None, :])
            if team.record:
                res.inferred_points.append(c_hat.tolist())
            lead_switch = d_hat <= cfg.d_thr
        team.v_prev = v
        team.k += 1
        if team.strategy == "algorithm7":
            res.switch_mismatches += int(lead_switch != fol_switch)
            if lead_switch and fol_switch:  # (10.18), simultaneous
                plant.swap()
                team.lead_mem, team.fol_mem = team.fol_mem, team.lead_mem
                team.inferred = ObstacleMemory()  # the new leader's inferred points are its own now
                team.initial_leads = not team.initial_leads
                team.plan = None
                res.switches.append(team.k)
        S = plant.state()
        if team.record:
            res.states.append(S.tolist())
            res.leader_is_initial.append(team.initial_leads)
        return S


class TransportTask:
    """The episode (a ``runtime`` Task): a collision of the rod segment or a robot ends it, so
    does the initial leader within ``goal_radius`` of S_tar; the measurement is the rod's state."""

    def __init__(self, team: _Team, physical):
        self.team, self.physical = team, physical
        self._ended = "timeout"  # what ended the episode, as ``done`` saw it

    def measure(self, plant, k: int) -> np.ndarray:
        """The rod's state (both robots measure it)."""
        return plant.state()

    def done(self, k: int, S) -> bool:
        """A collision or the goal ends the episode (``outcome`` says which)."""
        if self.physical.collides():
            self._ended = "collision"
            return True
        p = self.team.cfg.params
        first = np.array([S[0], S[2]]) if self.team.initial_leads else follower_state(S, p)[[0, 2]]
        if np.linalg.norm(first - S_TAR[[0, 2]]) <= self.team.cfg.goal_radius:
            self._ended = "success"
            return True
        return False

    def outcome(self, result) -> str:
        """"success", "collision" or "timeout"."""
        return self._ended

    def success(self, result) -> bool:
        """The initial leader reached S_tar without a collision."""
        return result.outcome == "success"


def run_trial(strategy: str, layout: Layout, solver, cfg: Config = Config(), *, record: bool = False,
              plant=None) -> TrialResult:
    """One trial of ``strategy`` on ``layout`` with the leader's NLP ``solver`` (declared by
    ``leader_nmpc``; interpreted or compiled) on ``plant`` (default the text's model,
    ``RodModelPlant``; or ``plants.MujocoRodPlant`` of the same layout), through
    ``runtime.run_loop``: the leader is the Controller, the rod with the period's later events
    (the follower at t + δ, the leader's inference and the switch at t + T_s) the Plant, the
    transport the Task."""
    from ...runtime import run_loop

    if strategy not in STRATEGIES:
        raise InvalidArgumentError(f"strategy {strategy!r} unknown; valid: {', '.join(STRATEGIES)}")
    res = TrialResult(strategy, "timeout", 0)
    physical = RodModelPlant(layout, cfg.params) if plant is None else plant
    S = physical.reset(S0)
    if layout.contains(S_TAR[[0, 2]]):
        res.outcome = "blocked_target"
        return res
    if rod_hits(S, layout, cfg.params):
        res.outcome = "invalid_start"
        return res
    team = _Team(strategy, cfg, res, record)
    task = TransportTask(team, physical)
    loop = run_loop(LeaderController(solver, team, physical), RodPeriodPlant(physical, team, _Model(cfg.params)),
                    cfg.steps, task=task, reset=False)
    if loop.stopped_early:  # a plant failure (MuJoCo): the trial is not a success, and says why
        raise PlantError(f"trial stopped: {loop.stop_reason}")
    res.outcome, res.steps = loop.outcome, len(loop.u)
    if record:  # what the initial leader saw itself (its memory follows it through switches)
        res.leader_points = (team.lead_mem if team.initial_leads else team.fol_mem).points.tolist()
    res.follower_inference_error = max(team.f_err) if team.f_err else 0.0
    res.leader_inference_error = max(team.l_err) if team.l_err else 0.0
    return res
