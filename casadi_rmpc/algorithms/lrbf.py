"""Algorithm 5 — Learning Robustness with Bounded Failure (LRBF), Chapter 7.

An iterative task (7.3) is solved with the disturbance-feedback MPC (7.4) in receding horizon.
At iteration j the disturbance support Ŵ^j is a (1 - α)-confidence support built from all past
samples (Lemma 7.1), the terminal set is the (T - N)-step robust controllable set (7.5) to the
state constraints under u = K x for w ∈ Ŵ^j, and the closed loop applies v*_{t|t} (7.6).

Build once, solve many: Ŵ^j and the terminal set enter the QP as *parameters* — Ŵ^j through the
offsets of a box template (the coordinates are independent, Assumption 7.3, so every Ŵ^j is a
box), the terminal set through the offsets of a fixed set of facet normals (the rows of (7.5) are
H A_K^i for i = 0..T-N whatever Ŵ^j is; only their offsets depend on it). The template keeps the
rows that are irredundant for a range of supports; at every iteration the kept rows are verified
to describe exactly the set (7.5), and the declaration is rebuilt (and counted) only if not.

This module composes formulations, solvers and sets into a closed-loop task; like ``montecarlo``
it sits on top of the layers it uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validate import as_positive_int, as_probability
from ..errors import InvalidArgumentError
from ..experiments.montecarlo import worker_cache
from ..experiments.seeds import stream
from ..formulations import disturbance_feedback_mpc
from ..formulations.problems import LRBFProblem
from ..learning import confidence_support, convex_hull_support
from ..plants import LinearPlant
from ..runtime import MPCController, run_loop
from ..sets import Box, Polytope, TerminalTemplate
from ..solvers import QPSolver
from ..solvers.protocol import prepare_fallback

__all__ = ["LRBFProblem", "LRBFMPC", "LRBFIteration", "LRBFJob", "run_iterations", "cached_solver", "METHODS"]

METHODS = ("lrbf", "hull", "true")


class LRBFMPC:
    """The MPC (7.4) of a problem, declared once; Ŵ^j and (7.5) are passed as parameters."""

    SCALES = (0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5)

    def __init__(self, problem: LRBFProblem = LRBFProblem(), plugin: str = "daqp", solver_factory=None):
        """``solver_factory(declaration)`` builds the solver (default: ``QPSolver(declaration,
        plugin)``); e.g. ``lambda d: codegen.compile_solver(d, out_dir)`` runs LRBF on the
        real-time backend, whose learned offsets are parameter updates of one library."""
        self.problem = problem
        self.solver_factory = solver_factory or (lambda d: QPSolver(d, plugin))
        self.system = problem.system()
        self.X, self.U, self.W_true = problem.sets()
        nx = self.system.nx
        self.Qm, self.Rm = problem.weights()
        self.K, self.P = self.system.lqr(self.Qm, self.Rm)  # §7.5: LQR gain with Q_LQR = 10 I, R_LQR = 2
        self.template = TerminalTemplate(self.system, self.K, self.X, self.U, problem.T - problem.N)
        rows = set()
        for s in self.SCALES:
            rows.update(self.template.irredundant(self.W_true.scale(s) if s > 0 else _point(nx)).tolist())
        self.plugin = plugin
        self.builds = 0
        self._build(np.array(sorted(rows)))

    def _build(self, rows: np.ndarray) -> None:
        p = self.problem
        self.rows = rows
        XN = Polytope(self.template.A[rows], self.template.offsets(self.W_true)[rows])
        # the template terminal set (7.5) is re-parameterized by every learned support (its offsets are
        # parameters); Algorithm 5 certifies it itself, so the declaration-time check is skipped
        self.declaration = disturbance_feedback_mpc(
            self.system, self.K, self.W_true, self.X, self.U, N=p.N, Q=self.Qm, R=self.Rm,
            P=self.P, terminal_set=XN, x_ref=np.array(p.x_ref), verify_terminal_set=False)
        self.solver = self.solver_factory(self.declaration)
        prepare_fallback(self.solver)  # built with the declaration, not inside an iteration
        self.builds += 1

    def parameters(self, W_hat: Polytope) -> dict:
        """QP parameters for support Ŵ (a box): w_offsets on W's template and (7.5)'s offsets."""
        if not self.template.exactly_described(self.rows, W_hat):
            extra = self.template.irredundant(W_hat)
            self._build(np.union1d(self.rows, extra))
        template_box = W_hat.bounding_box()  # same normals as W_true (Box rows: +e_i then -e_i)
        return {"w_offsets": template_box.b, "terminal_offsets": self.template.offsets(W_hat)[self.rows],
                "x_ref": np.array(self.problem.x_ref)}


def _point(n: int) -> Polytope:
    return Box(np.zeros(n), np.zeros(n))


@dataclass
class IterationRecord:
    j: int
    support: dict  # {"lo": [...], "hi": [...]} of the box the controller used
    steps: int  # T^j: steps completed before a failure (T for a successful iteration)
    dsf: int  # number of steps with w_t ∉ Ŵ^j (Definition 7.2)
    scf: bool  # a State Constraint Failure occurred (Definition 7.1)
    infeasible: bool  # (7.4) became infeasible without a state violation
    cost: float | None  # (7.8), successful iterations only
    scaled_down: int = 0  # Remark 7.6: times Ŵ^j was shrunk to make t = 0 feasible

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class LRBFRun:
    method: str
    family: str
    alpha: float
    seed: tuple | int
    iterations: list = field(default_factory=list)
    builds: int = 1

    def to_dict(self) -> dict:
        return {"method": self.method, "family": self.family, "alpha": self.alpha, "seed": list(np.atleast_1d(self.seed).tolist()),
                "builds": self.builds, "iterations": [it.to_dict() for it in self.iterations]}


def draw_disturbances(family: str, shape, rng, w_lim: float = 3.0) -> np.ndarray:
    """(7.24a) Unif(-3, 3) or (7.24b) N_trunc(0, 1, 3) per coordinate."""
    if family == "uniform":
        return rng.uniform(-w_lim, w_lim, size=shape)
    if family == "truncated_normal":
        from scipy.stats import truncnorm

        return truncnorm.rvs(-3.0, 3.0, loc=0.0, scale=w_lim / 3.0, size=shape, random_state=rng)
    raise InvalidArgumentError(f"family {family!r} unknown; valid: uniform, truncated_normal")


def run_iterations(solver: LRBFMPC, method: str, family: str, alpha: float, J: int, seed: int) -> LRBFRun:
    """Algorithm 5 for ``method`` = "lrbf", or the baselines "hull" (Ŵ^j = C^hull(w^{1:j-1})) and
    "true" (Ŵ^j = W, giving V*). The disturbances of iteration j are drawn from
    ``stream(seed, j)`` (``experiments.seeds``), so every method sees the same realizations.

    Ŵ^1 = {0} (the text leaves it open): the first iteration runs the nominal MPC and collects
    data. For "hull" the controller uses the bounding box of the hull (the box template), while
    Disturbance Support Failures are counted against the hull itself, as in the text.
    """
    if method not in METHODS:
        raise InvalidArgumentError(f"method {method!r} unknown; valid: {METHODS}")
    alpha = as_probability(alpha, "alpha")
    J = as_positive_int(J, "J")
    p = solver.problem
    sys_ = solver.system
    nx = sys_.nx
    run = LRBFRun(method, family, alpha, seed)
    samples = np.zeros((0, nx))
    for j in range(1, J + 1):
        rng = stream(seed, j)
        ws = draw_disturbances(family, (p.T, nx), rng, p.w_lim)
        if method == "true":
            W_exact = solver.W_true
        elif len(samples) == 0:
            W_exact = _point(nx)
        elif method == "lrbf":
            W_exact = confidence_support(samples, alpha, family, rng=stream(seed, j, 7))
        else:
            W_exact = convex_hull_support(samples)
        W_ctrl = W_exact if method != "hull" else W_exact.bounding_box()
        rec = _one_iteration(solver, W_ctrl, W_exact, ws, j)
        run.iterations.append(rec)
        samples = np.vstack([samples, ws[:rec.steps]])
    run.builds = solver.builds
    return run


class LRBFIteration:
    """One iteration of Algorithm 5 as a ``run_loop`` Task: T steps from x_S on the iteration's
    disturbances. Each step records whether w_t lay outside Ŵ^j (a DSF step, Definition 7.2); an
    exit from X (an SCF, Definition 7.1) ends the iteration (Remark 7.2); the outcome is the
    iteration's ``IterationRecord``, with the cost (7.8) of a successful iteration."""

    def __init__(self, problem: LRBFProblem, X: Polytope, W_exact: Polytope, ws: np.ndarray, j: int,
                 support: dict, scaled_down: int):
        self.problem, self.X, self.W_exact, self.ws = problem, X, W_exact, ws
        self.j, self.support, self.scaled_down = j, support, scaled_down

    def measure(self, plant, k: int) -> np.ndarray:
        """The true state (Algorithm 5 is state feedback)."""
        return plant.state()

    def after_step(self, k: int, x, step) -> bool:
        """Was w_k outside the support the failures are counted against?"""
        return not self.W_exact.contains(self.ws[k], tol=1e-12)

    def done(self, k: int, x) -> bool:
        """An SCF ends the iteration."""
        return not self.X.contains(x, tol=1e-9)

    def outcome(self, result) -> IterationRecord:
        """The iteration's record: steps completed, DSF count, SCF, infeasibility, cost (7.8)."""
        p = self.problem
        steps = len(result.x) - 1
        scf = steps > 0 and not self.X.contains(result.x[-1], tol=1e-9)
        success = steps == p.T and not scf
        cost = None
        if success:  # (7.8) with the problem's Q, R over the applied steps
            cost = sum(p.stage_cost(result.x[t], result.u[t], p.x_ref) for t in range(steps))
        return IterationRecord(self.j, self.support, steps, int(sum(result.records)), bool(scf),
                               result.stopped_early and not scf, cost, self.scaled_down)

    def success(self, result) -> bool:
        """T steps inside X."""
        return result.outcome.cost is not None


def _one_iteration(solver: LRBFMPC, W_ctrl: Polytope, W_exact: Polytope, ws: np.ndarray, j: int):
    p = solver.problem
    x_S = np.array(p.x_S, float)
    params = solver.parameters(W_ctrl)
    scaled = 0
    while not solver.solver.solve(x_S, **params).success and scaled < 20:
        # Remark 7.6: shrink Ŵ^j about its centre until (7.4) is feasible at t = 0
        scaled += 1
        lo, hi = W_ctrl.bounds()
        c = 0.5 * (lo + hi)
        W_ctrl = W_ctrl.translate(-c).scale(0.8).translate(c)
        params = solver.parameters(W_ctrl)
    lo, hi = W_ctrl.bounds()
    task = LRBFIteration(p, solver.X, W_exact, ws, j, {"lo": lo.tolist(), "hi": hi.tolist()}, scaled)
    plant = LinearPlant(solver.system, solver.W_true, disturbances=ws)
    return run_loop(MPCController(solver.solver, **params), plant, p.T, x0=x_S, task=task).outcome


def cached_solver(problem: LRBFProblem = LRBFProblem(), plugin: str = "daqp") -> LRBFMPC:
    """One LRBFMPC per process and problem: campaign workers build the QP once, not per run."""
    cache = worker_cache("lrbf", problem, plugin)
    if "solver" not in cache:
        cache["solver"] = LRBFMPC(problem, plugin)
    return cache["solver"]


@dataclass(frozen=True)
class LRBFJob:
    """A picklable campaign job: ``job(m)`` runs J iterations of one method as run m of the
    campaign seeded by ``seed`` (its streams are children of (seed, m))."""

    method: str
    family: str
    alpha: float
    J: int
    seed: int = 0
    problem: LRBFProblem = LRBFProblem()

    def __call__(self, m: int) -> dict:
        solver = cached_solver(self.problem)
        return run_iterations(solver, self.method, self.family, self.alpha, self.J, (self.seed, m)).to_dict()
