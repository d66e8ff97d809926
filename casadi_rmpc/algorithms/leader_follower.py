"""Algorithm 7 — collaborative obstacle avoidance with environment learning (Ch. 10).

Two point robots carry a rod through obstacles they only see with short-range lidars, without
communicating. Per sampling period T_s (Algorithm 7, with Table 10.1's δ):

1. the leader senses, then solves its MPC (10.19) (``trajopt.leader``, declared once;
   its point cloud is a parameter buffer) and applies u_t (10.11) over the whole period;
2. on [t, t + δ) the follower keeps its previous input; at t + δ it infers û_t from its own
   measurements (Appendix: the Euler step over δ is linear in u), senses, finds its critical
   obstacle point (10.6) and applies (10.13) on [t + δ, t + T_s);
3. at t + T_s the leader infers v̂ from the step over [t + δ, t + T_s) (the footnote's μ = T_s - δ:
   with Table 10.1's δ = 0.02 s > T_s / 2, t + 2δ lies past the period), and where v̂ departs from
   K_2 u it recovers φ̂, d̂ (10.20) and the critical point (10.15), added to its obstacles (10.16);
4. both evaluate the switch (10.18) with their own estimates; a switch exchanges the roles, the
   obstacle memories, and which robot the cost tracks.

Strategies (§10.4): ``no_learning`` (the leader uses only what it sees), ``no_switching``
(learning, fixed roles), ``algorithm7``.

Choices the text leaves open (``CHOICES``): d_cr = 1.1 m (the prose and the author's code; Table
10.1's 1.4 m exceeds the 1.2 m lidar range, so points between could never be seen); the reaction
of (10.8) pushes the follower *away* from the critical point (as printed, [cos φ, -sin φ] in the
rod frame points at it; the author's code adds π to φ); the obstacle layout of the author's code.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidArgumentError, PlantError
from ..experiments.montecarlo import worker_cache
from ..trajopt.leader import leader_nmpc
from ..runtime.protocols import Source, Step
from ..plants.rod_world import Layout, RodModelPlant, lidar_scan, random_layout, rod_hits  # noqa: F401 - re-exported
from ..systems.rod import RodParameters, follower_state, rod_transport

__all__ = ["Layout", "random_layout", "lidar_scan", "rod_hits", "ObstacleMemory", "Config", "TrialResult",
           "run_trial", "LeaderController", "RodPeriodPlant", "TransportTask", "RodModelPlant", "follower_reaction", "infer_critical_point", "STRATEGIES", "LeaderFollowerTrial", "CHOICES", "S0", "S_TAR"]

STRATEGIES = ("no_learning", "no_switching", "algorithm7")
S0 = np.array([7.5, 0.0, 7.2, 0.0, 0.1, 0.0])
S_TAR = np.array([3.0, 0.0, 3.95, 0.0, 0.0, 0.0])
CHOICES = {
    "d_cr": "1.1 m (prose, author's code); Table 10.1 says 1.4 m, beyond the 1.2 m lidar range",
    "reaction_sign": "(10.8)'s reaction pushes the follower away from its critical point (φ + π, as the author's code)",
    "K1": "diag(F̄_a (1 - K_2) / d_cr, F̄_p (1 - K_2) / d_cr, 0) (the text's; the author's code uses 0.75 F̄ / d_cr)",
    "discretization": "Euler, as the author's code: [t, t + δ) with (u_t, v_prev), [t + δ, t + T_s) with (u_t, v_t)",
    "leader_inference": "at t + T_s from the step over [t + δ, t + T_s) (μ = T_s - δ; t + 2δ > t + T_s for δ = 0.02)",
    "inference_threshold": "the leader infers a critical point when |v̂ - K_2 u| >= 0.05 N (the author's code: 1 N)",
    "obstacle_cost": "ℓ(d) = 150 max(0, 0.3 - d)² / (d + 0.01), summed over the cloud (smooth; the author's is not)",
    "buffer": "the NLP sees the 96 stored points nearest the rod within 1 m (points on a 2 cm grid)",
    "layout": "the author's code: Obs1 [3.8+a, 3.9+a] x [6-b, 7-b], Obs2 [5.1-c, 5.8-c] x [4.5+e, 5+e], "
              "Obs3 [6.5, 8] x [3, 6]; a ~ U(0, 0.2), b ~ U(0, 0.5), c ~ U(0, 0.4), e ~ U(0, 0.2)",
    "lidar": "100 rays at 3.6° (endpoint excluded), range 1.2 m, first hit per ray",
    "success": "no collision (the rod segment meets no obstacle) and the initial leader within 0.5 m of S_tar "
               "within 90 steps",
    "solver": "IPOPT, warm-started from the shifted previous solution",
}


class ObstacleMemory:
    """Stored obstacle points (a 2 cm grid: one point per cell), and the buffer an NLP sees."""

    def __init__(self, cell: float = 0.02):
        self.cell, self._cells = cell, {}

    def add(self, points) -> int:
        """Store finite points; returns how many non-finite ones were dropped (a NaN lidar return)."""
        pts = np.asarray(points, float).reshape(-1, 2)
        finite = np.all(np.isfinite(pts), axis=1)
        for q in pts[finite]:
            self._cells.setdefault((int(np.floor(q[0] / self.cell)), int(np.floor(q[1] / self.cell))), q)
        return int(np.sum(~finite))

    @property
    def points(self) -> np.ndarray:
        """The stored points (k, 2)."""
        return np.array(list(self._cells.values())).reshape(-1, 2)

    def __len__(self) -> int:
        return len(self._cells)

    def union(self, *others) -> "ObstacleMemory":
        """A new memory holding this one's points and the others'."""
        out = ObstacleMemory(self.cell)
        out._cells = dict(self._cells)
        for o in others:
            out._cells.update(o._cells)
        return out

    def buffer(self, S, capacity: int, params: RodParameters, radius: float = 1.0):
        """(obstacles, mask, overflow): the points nearest the rod within ``radius``."""
        obs, mask = np.zeros((capacity, 2)), np.zeros(capacity)
        P = self.points
        if len(P) == 0:
            return obs.ravel(), mask, 0
        lead = np.array([S[0], S[2]])
        fol = lead - params.length * np.array([np.cos(S[4]), np.sin(S[4])])
        d = lead - fol
        t = np.clip(((P - fol) @ d) / (d @ d), 0.0, 1.0)
        dist = np.linalg.norm(P - (fol + t[:, None] * d), axis=1)
        near = np.flatnonzero(dist <= radius)
        near = near[np.argsort(dist[near])]
        keep = near[:capacity]
        obs[:len(keep)], mask[:len(keep)] = P[keep], 1.0
        return obs.ravel(), mask, int(max(0, len(near) - capacity))


@dataclass(frozen=True)
class Config:
    """Table 10.1 and §10.4.1 (see ``CHOICES`` for what the text leaves open)."""

    dt: float = 0.03
    delta: float = 0.02
    K2: float = 0.5
    d_cr: float = 1.1
    d_thr: float = 0.8
    F_a: float = 5.0
    F_p: float = 5.0
    tau: float = 0.5
    steps: int = 90
    reach: float = 1.2
    rays: int = 100
    goal_radius: float = 0.5
    infer_threshold: float = 0.05
    params: RodParameters = RodParameters()

    @property
    def K1(self) -> np.ndarray:
        """§10.3.1's K_1 = diag(F̄_a (1 - K_2) / d_cr, F̄_p (1 - K_2) / d_cr, 0)."""
        return np.diag([self.F_a * (1 - self.K2) / self.d_cr, self.F_p * (1 - self.K2) / self.d_cr, 0.0])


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


def _critical_point(R, Rdot, cloud, d_cr):
    """(10.6): the nearest point within d_cr (ties: the largest velocity component toward it)."""
    if len(cloud) == 0:
        return None
    dist = np.linalg.norm(cloud - R, axis=1)
    inside = np.flatnonzero(dist <= d_cr)
    if len(inside) == 0:
        return None
    dmin = dist[inside].min()
    ties = inside[dist[inside] <= dmin + 1e-9]
    if len(ties) > 1 and np.linalg.norm(Rdot) > 0:
        score = [(Rdot @ (cloud[i] - R)) / (np.linalg.norm(Rdot) * dist[i]) for i in ties]
        return cloud[ties[int(np.argmax(score))]]
    return cloud[ties[0]]


def follower_reaction(R, lead, crit, cfg: Config) -> tuple[np.ndarray, float]:
    """(10.8)'s reaction K_1 (d_cr - d)[cos ψ, -sin ψ, 0] in the rod frame, ψ = φ + π (away from
    the critical point; see ``CHOICES``), φ the angle from (lead - R) to (crit - R); and d."""
    to_obs, to_lead = np.asarray(crit) - R, np.asarray(lead) - R
    d = float(np.linalg.norm(to_obs))
    phi = np.arctan2(to_obs[0] * to_lead[1] - to_obs[1] * to_lead[0], to_obs @ to_lead)
    psi = phi + np.pi
    return cfg.K1 @ ((cfg.d_cr - d) * np.array([np.cos(psi), -np.sin(psi), 0.0])), d


def infer_critical_point(S, diff, cfg: Config) -> tuple[np.ndarray, float]:
    """The leader's (10.20a)-(10.20b) and (10.14)-(10.15): from the follower's inferred extra force
    ``diff`` = (v̂ - K_2 u)[:2] at joint state S, the critical point Ĉ and its distance d̂."""
    mag = float(np.linalg.norm(diff))
    psi = -np.arctan2(diff[1], diff[0])  # (10.20a): the reaction's angle ψ = φ + π
    k1a, k1p = cfg.K1[0, 0], cfg.K1[1, 1]
    d_hat = cfg.d_cr - mag / np.sqrt((k1a * np.cos(psi)) ** 2 + (k1p * np.sin(psi)) ** 2)  # (10.20b)
    phi_hat, th = psi - np.pi, S[4]
    R = np.array([S[0], S[2]]) - cfg.params.length * np.array([np.cos(th), np.sin(th)])  # (10.14)
    return R + d_hat * np.array([np.cos(th - phi_hat), np.sin(th - phi_hat)]), d_hat  # (10.15)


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
        self.outcome = "timeout"

    def measure(self, plant, k: int) -> np.ndarray:
        """The rod's state (both robots measure it)."""
        return plant.state()

    def done(self, k: int, S) -> bool:
        """A collision or the goal ends the episode (``outcome`` says which)."""
        if self.physical.collides():
            self.outcome = "collision"
            return True
        p = self.team.cfg.params
        first = np.array([S[0], S[2]]) if self.team.initial_leads else follower_state(S, p)[[0, 2]]
        if np.linalg.norm(first - S_TAR[[0, 2]]) <= self.team.cfg.goal_radius:
            self.outcome = "success"
            return True
        return False

    def success(self, result) -> bool:
        """The initial leader reached S_tar without a collision."""
        return self.outcome == "success"


def run_trial(strategy: str, layout: Layout, solver, cfg: Config = Config(), *, record: bool = False,
              plant=None) -> TrialResult:
    """One trial of ``strategy`` on ``layout`` with the leader's NLP ``solver`` (declared by
    ``leader_nmpc``; interpreted or compiled) on ``plant`` (default the text's model,
    ``RodModelPlant``; or ``plants.MujocoRodPlant`` of the same layout), through
    ``runtime.run_loop``: the leader is the Controller, the rod with the period's later events
    (the follower at t + δ, the leader's inference and the switch at t + T_s) the Plant, the
    transport the Task."""
    from ..runtime import run_loop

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
    res.outcome, res.steps = task.outcome, len(loop.u)
    if record:  # what the initial leader saw itself (its memory follows it through switches)
        res.leader_points = (team.lead_mem if team.initial_leads else team.fol_mem).points.tolist()
    res.follower_inference_error = max(team.f_err) if team.f_err else 0.0
    res.leader_inference_error = max(team.l_err) if team.l_err else 0.0
    return res


@dataclass(frozen=True)
class LeaderFollowerTrial:
    """A picklable campaign task: seed = (layout index * 10 + strategy index) * 2 + plant index
    (0: the text's model, 1: MuJoCo); one leader NLP per worker process. ``library``: a compiled
    leader (``compile_solver(leader_nmpc(capacity=..., call_nodes=True))``'s library) that the
    workers load instead of building IPOPT interpreted; a worker that cannot see the file (a
    remote Dask worker) falls back to the interpreted solver, and every trial says which it used."""

    seed: int
    capacity: int = 96
    library: str | None = None

    PLANTS = ("model", "mujoco")

    def __call__(self, s: int) -> dict:
        rest, plant_id = divmod(int(s), 2)
        layout_id, j = divmod(rest, 10)
        cache = worker_cache("leader_follower", self.capacity, self.library)
        if "solver" not in cache:
            cache["solver"], cache["kind"] = self._solver()
        layout = random_layout(np.random.default_rng([self.seed, layout_id]))
        plant = None
        if self.PLANTS[plant_id] == "mujoco":
            from ..plants.rod_mujoco import MujocoRodPlant

            plant = MujocoRodPlant(layout.boxes)
        out = run_trial(STRATEGIES[j], layout, cache["solver"], plant=plant).to_dict()
        out.update(layout=[list(b) for b in layout.boxes], layout_id=layout_id, plant=self.PLANTS[plant_id],
                   leader_solver=cache["kind"])
        return out

    def _solver(self):
        from pathlib import Path

        from ..solvers import NLPSolver

        if self.library is not None and Path(self.library).exists():
            from ..codegen.compile import load

            return load(self.library, leader_nmpc(capacity=self.capacity, call_nodes=True), "ipopt"), "compiled"
        return NLPSolver(leader_nmpc(capacity=self.capacity)), "interpreted"
