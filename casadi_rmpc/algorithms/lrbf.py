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
from ..formulations import disturbance_feedback_mpc
from ..learning import confidence_support, convex_hull_support
from ..sets import Box, Polytope, TerminalTemplate
from ..solvers import QPSolver
from ..systems import LTISystem

__all__ = ["LRBFProblem", "LRBFController", "LRBFTask", "run_iterations", "cached_solver", "METHODS"]

METHODS = ("lrbf", "hull", "true")


@dataclass(frozen=True)
class LRBFProblem:
    """P-7.5 by default: the iterative task of §7.5."""

    A: tuple = ((1.2, 1.3), (0.0, 1.5))
    B: tuple = ((0.0,), (1.0,))
    x_lim: float = 30.0
    u_lim: float = 40.0
    w_lim: float = 3.0  # the true support W = [-3, 3]^2
    x_S: tuple = (0.0, 0.0)
    x_ref: tuple = (27.0, 27.0)
    T: int = 20
    N: int = 4
    Q: float = 10.0
    R: float = 2.0

    def sets(self):
        """(X, U, W): the state and input boxes and the true disturbance support."""
        n = len(self.A)
        return (Box(-self.x_lim * np.ones(n), self.x_lim * np.ones(n)), Box([-self.u_lim], [self.u_lim]),
                Box(-self.w_lim * np.ones(n), self.w_lim * np.ones(n)))

    def system(self) -> LTISystem:
        """The LTISystem (A, B) of the task."""
        return LTISystem(np.array(self.A), np.array(self.B))


class LRBFController:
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
        Qm, Rm = problem.Q * np.eye(nx), problem.R * np.eye(self.system.nu)
        self.K, self.P = self.system.lqr(Qm, Rm)  # §7.5: LQR gain with Q_LQR = 10 I, R_LQR = 2
        self.template = TerminalTemplate(self.system, self.K, self.X, self.U, problem.T - problem.N)
        rows = set()
        for s in self.SCALES:
            rows.update(self.template.irredundant(self.W_true.scale(s) if s > 0 else _point(nx)).tolist())
        self.plugin = plugin
        self.builds = 0
        self._build(np.array(sorted(rows)))

    def _build(self, rows: np.ndarray) -> None:
        p = self.problem
        nx = self.system.nx
        self.rows = rows
        XN = Polytope(self.template.A[rows], self.template.offsets(self.W_true)[rows])
        # the template terminal set (7.5) is re-parameterized by every learned support (its offsets are
        # parameters); Algorithm 5 certifies it itself, so the declaration-time check is skipped
        self.declaration = disturbance_feedback_mpc(
            self.system, self.K, self.W_true, self.X, self.U, N=p.N, Q=p.Q * np.eye(nx), R=p.R * np.eye(self.system.nu),
            P=self.P, terminal_set=XN, x_ref=np.array(p.x_ref), verify_terminal_set=False)
        self.solver = self.solver_factory(self.declaration)
        if callable(getattr(self.solver, "prepare_fallback", None)):
            self.solver.prepare_fallback()  # built with the declaration, not inside an iteration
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
    seed: int
    iterations: list = field(default_factory=list)
    builds: int = 1

    def to_dict(self) -> dict:
        return {"method": self.method, "family": self.family, "alpha": self.alpha, "seed": self.seed,
                "builds": self.builds, "iterations": [it.to_dict() for it in self.iterations]}


def draw_disturbances(family: str, shape, rng, w_lim: float = 3.0) -> np.ndarray:
    """(7.24a) Unif(-3, 3) or (7.24b) N_trunc(0, 1, 3) per coordinate."""
    if family == "uniform":
        return rng.uniform(-w_lim, w_lim, size=shape)
    if family == "truncated_normal":
        from scipy.stats import truncnorm

        return truncnorm.rvs(-3.0, 3.0, loc=0.0, scale=w_lim / 3.0, size=shape, random_state=rng)
    raise InvalidArgumentError(f"family {family!r} unknown; valid: uniform, truncated_normal")


def run_iterations(solver: LRBFController, method: str, family: str, alpha: float, J: int, seed: int) -> LRBFRun:
    """Algorithm 5 for ``method`` = "lrbf", or the baselines "hull" (Ŵ^j = C^hull(w^{1:j-1})) and
    "true" (Ŵ^j = W, giving V*). The disturbances of iteration j are drawn from
    ``default_rng([seed, j])``, so every method sees the same realizations.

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
        rng = np.random.default_rng([seed, j])
        ws = draw_disturbances(family, (p.T, nx), rng, p.w_lim)
        if method == "true":
            W_exact = solver.W_true
        elif len(samples) == 0:
            W_exact = _point(nx)
        elif method == "lrbf":
            W_exact = confidence_support(samples, alpha, family, rng=np.random.default_rng([seed, j, 7]))
        else:
            W_exact = convex_hull_support(samples)
        W_ctrl = W_exact if method != "hull" else W_exact.bounding_box()
        rec = _one_iteration(solver, W_ctrl, W_exact, ws, j)
        run.iterations.append(rec)
        samples = np.vstack([samples, ws[:rec.steps]])
    run.builds = solver.builds
    return run


def _one_iteration(solver: LRBFController, W_ctrl: Polytope, W_exact: Polytope, ws: np.ndarray, j: int):
    p = solver.problem
    A, B = solver.system.A, solver.system.B
    x_ref = np.array(p.x_ref)
    params = solver.parameters(W_ctrl)
    x = np.array(p.x_S, float)
    scaled = 0
    sol = solver.solver.solve(x, **params)
    while not sol.success and scaled < 20:  # Remark 7.6: shrink Ŵ^j until t = 0 is feasible
        scaled += 1
        lo, hi = W_ctrl.bounds()
        c = 0.5 * (lo + hi)
        W_ctrl = W_ctrl.translate(-c).scale(0.8).translate(c)
        params = solver.parameters(W_ctrl)
        sol = solver.solver.solve(x, **params)
    lo, hi = W_ctrl.bounds()
    cost, dsf, steps, scf, infeasible = 0.0, 0, 0, False, False
    for t in range(p.T):
        if t > 0:
            sol = solver.solver.solve(x, **params)
        if not sol.success:
            infeasible = not scf
            break
        u = sol.u
        cost += p.Q * float(np.sum((x - x_ref) ** 2)) + p.R * float(np.sum(u ** 2))  # (7.8) with the problem's Q, R
        w = ws[t]
        dsf += int(not W_exact.contains(w, tol=1e-12))
        x = A @ x + B @ u + w
        steps = t + 1
        if not solver.X.contains(x, tol=1e-9):  # Definition 7.1; Remark 7.2: stop the iteration
            scf = True
            break
    success = steps == p.T and not scf
    return IterationRecord(j, {"lo": lo.tolist(), "hi": hi.tolist()}, steps, dsf, scf,
                           infeasible and not scf, cost if success else None, scaled)


def cached_solver(problem: LRBFProblem = LRBFProblem(), plugin: str = "daqp") -> LRBFController:
    """One LRBFController per process and problem: campaign workers build the QP once, not per run."""
    cache = worker_cache("lrbf", problem, plugin)
    if "solver" not in cache:
        cache["solver"] = LRBFController(problem, plugin)
    return cache["solver"]


@dataclass(frozen=True)
class LRBFTask:
    """A picklable campaign task: ``task(seed)`` runs J iterations of one method."""

    method: str
    family: str
    alpha: float
    J: int
    problem: LRBFProblem = LRBFProblem()

    def __call__(self, seed: int) -> dict:
        solver = cached_solver(self.problem)
        return run_iterations(solver, self.method, self.family, self.alpha, self.J, seed).to_dict()
