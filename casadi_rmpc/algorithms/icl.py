"""Algorithm 6 — Robust MPC with Iterative Constraint Learning (RMPC-ICL), Chapter 8.

An iterative task (8.16) whose state constraints are partly unknown: the known part H_x^b x <= h_x^b
bounds the state, the unknown part H_x^ub x <= h_x^ub is only seen through flagged violations at
the end of each iteration (Assumptions 8.2, 8.3). Every iteration runs the disturbance-feedback MPC
(8.2) over the true W with the current estimate Ẑ^j and the terminal set (8.3), the (T - N)-step
robust controllable set to Ẑ^j under u = K x, and applies v*_{t|t} (8.4).

Estimates: Ẑ^1 = the known constraints (8.8); the SVM estimate (8.10)-(8.11), re-learned only
after an iteration with a violation, certified by Prop. 8.1 after N_it successful iterations in a
row; for ε = 0 the convex hull of the feasible states (8.13)-(8.14), used as soon as (8.2) is
feasible with it (Prop. 8.2), the SVM estimate otherwise (Remark 8.2). An estimate that makes (8.2)
infeasible at x_S or empties (8.3) is scaled about the origin (Remark 8.1: ×(1 + 0.5 k),
intersected with the known set) until it works; the scaling is recorded.

Declaration: (8.2) is declared per estimate — the estimate's facets are the QP's constraint rows,
so a new estimate with new facets is a new declaration (counted in ``rebuilds``); an unchanged
estimate (every certified iteration, every validation run) reuses it.

Like ``lrbf`` this module composes formulations, solvers, sets and learning into a task and sits
on top of the layers it uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validate import as_positive_int
from ..errors import EmptySetError, InvalidArgumentError
from ..experiments.montecarlo import worker_cache
from ..experiments.seeds import stream
from ..formulations import disturbance_feedback_mpc
from ..formulations.problems import ICLProblem
from ..learning.constraints import IterationCertificate, SVMConstraintEstimate, convex_hull_estimate
from ..plants import LinearPlant
from ..runtime import MPCController, run_loop
from ..sets import Polytope, TerminalTemplate
from ..solvers import QPSolver
from ..solvers.protocol import prepare_fallback

__all__ = ["ICLProblem", "ICLMPC", "ICLRun", "IterationResult", "ICLValidationJob", "run_algorithm6", "validate",
           "warm_start_data", "BETA", "WARM_STARTS"]

#: β of Prop. 8.1 (open in the text; the author's code uses 1e-7)
BETA = 1e-7
_MAX_SCALINGS = 10


@dataclass
class IterationResult:
    """One task iteration: its states (T+1 rows unless it stopped), inputs, closed-loop cost
    Σ ℓ(x_t, v*_t), whether the true constraints were violated, and why it stopped early."""

    states: np.ndarray
    inputs: np.ndarray
    cost: float
    violated: bool
    stopped: str = ""


class ICLMPC:
    """(8.2)-(8.4) for a given state-constraint estimate; rebuilt only when the estimate changes."""

    def __init__(self, problem: ICLProblem = ICLProblem(), plugin: str = "daqp", solver_factory=None):
        """``solver_factory(declaration)`` builds the solver of each estimate (default
        ``QPSolver(declaration, plugin)``); e.g. ``lambda d: codegen.compile_solver(d, out_dir)``
        compiles each estimate's QP (0.5 s) and solves it in ~0.1-0.4 ms instead of ~10 ms."""
        self.problem = problem
        self.solver_factory = solver_factory or (lambda d: QPSolver(d, plugin))
        self.system = problem.system()
        self.known, self.true, self.U, self.W = problem.sets()
        self.Qm, self.Rm = problem.weights()
        self.K, self.P = self.system.lqr(self.Qm, self.Rm)  # §8.5: Q_LQR = 10 I, R_LQR = 2
        self.plugin = plugin
        self.rebuilds = 0
        self.estimate: Polytope | None = None
        self.solver = None
        self._key = None
        self._cache: dict = {}  # estimate -> (estimate, solver): alternating estimates are not rebuilt

    def terminal_set(self, X_hat: Polytope) -> Polytope:
        """(8.3): the (T - N)-step robust controllable set to X̂ under u = K x (rows c A_K^i)."""
        p = self.problem
        tmpl = TerminalTemplate(self.system, self.K, X_hat.remove_redundancy(), self.U, p.T - p.N)
        return Polytope(tmpl.A, tmpl.offsets(self.W)).remove_redundancy()

    def use(self, X_hat: Polytope) -> bool:
        """Install estimate X̂ (declaring (8.2) if it differs from the current one). False if (8.3)
        is empty or (8.2) is infeasible at x_S with it."""
        key = (X_hat.A.tobytes(), X_hat.b.round(12).tobytes())
        if key not in self._cache:
            XN = self.terminal_set(X_hat)
            if XN.is_empty:
                self._cache[key] = (X_hat, None)
            else:
                p = self.problem
                # (8.3) is the (T - N)-step robust controllable set of a finite task, not an invariant set:
                # Theorem 8.1's argument needs exactly that, so the invariance check does not apply
                d = disturbance_feedback_mpc(self.system, self.K, self.W, X_hat, self.U, N=p.N, Q=self.Qm, R=self.Rm,
                                             P=self.P, terminal_set=XN, x_ref=np.array(p.x_ref),
                                             verify_terminal_set=False)
                solver = self.solver_factory(d)
                prepare_fallback(solver)
                self._cache[key] = (X_hat, solver)
                self.rebuilds += 1
            if len(self._cache) > 32:
                self._cache.pop(next(iter(self._cache)))
        estimate, solver = self._cache[key]
        if solver is None:
            return False
        self.estimate, self.solver, self._key = estimate, solver, key
        return self.solver.solve(np.array(self.problem.x_S)).success

    def use_scaled(self, X_hat: Polytope) -> tuple[Polytope, int]:
        """Remark 8.1: X̂, else (1 + 0.5k) X̂ ∩ known for k = 1, 2, ... until (8.2) works at x_S;
        the known set as the last resort. Returns (the estimate used, k)."""
        for k in range(_MAX_SCALINGS + 1):
            S = X_hat if k == 0 else X_hat.scale(1.0 + 0.5 * k).intersect(self.known)
            if self.use(S):
                return S, k
        if not self.use(self.known):
            raise EmptySetError("(8.2) is infeasible at x_S even with the known constraints only")
        return self.known, -1

    def iteration(self, ws: np.ndarray) -> IterationResult:
        """Run one task iteration of T steps from x_S with disturbances ``ws`` (T, n) through
        ``run_loop``: it stops at the first step (8.2) gives no input; the cost is (8.1)'s sum."""
        p = self.problem
        plant = LinearPlant(self.system, self.W, disturbances=ws)
        res = run_loop(MPCController(self.solver), plant, p.T, x0=np.array(p.x_S, float))
        X = res.x
        n_applied = len(X) - 1
        U = res.u[:n_applied]
        stopped = f"(8.2) {res.steps[-1].status} at t = {n_applied}" if res.stopped_early else ""
        cost = sum((p.stage_cost(X[t], U[t], p.x_ref) for t in range(n_applied)), 0.0)
        violated = not bool(np.all(self.true.contains(X, tol=1e-9)))
        return IterationResult(X, U, cost, violated, stopped)


@dataclass
class ICLRun:
    """What Algorithm 6 did for one ε: the final estimate, j̄, every iteration's outcome, the
    certificate (ε > 0) or the hull's Prop. 8.2 (ε = 0), scalings and rebuilds."""

    epsilon: float
    final_set: Polytope
    j_bar: int
    iterations: list = field(default_factory=list)  # per j: {"j", "estimate", "violated", "cost", ...}
    certificate: dict | None = None
    terminated_by: str = ""
    rebuilds: int = 0
    data_points: int = 0

    def to_dict(self) -> dict:
        """Plain JSON: the outcome, every iteration and the final set."""
        return {"epsilon": self.epsilon, "j_bar": self.j_bar, "terminated_by": self.terminated_by,
                "certificate": self.certificate, "rebuilds": self.rebuilds, "data_points": self.data_points,
                "iterations_run": len(self.iterations), "iterations": self.iterations,
                "final_set": self.final_set.to_dict()}


def _disturbances(problem: ICLProblem, seed, j: int) -> np.ndarray:
    rng = stream(seed, j)
    return rng.uniform(-problem.w_lim, problem.w_lim, size=(problem.T, len(problem.A)))


WARM_STARTS = ("uniform_states", "random_input_trajectories")


def warm_start_data(ctrl: ICLMPC, rng, kind: str = "uniform_states", count: int = 40):
    """Labelled data before iteration 1 (§8.5.1: "exciting the system with random inputs ... two
    trajectories"). ``"random_input_trajectories"``: ``count`` trajectories of T steps from x_S
    under u uniform in U (with ``|u| <= 30`` they leave the known box within a few steps);
    ``"uniform_states"`` (default, the author's code): ``count`` states uniform in the known box,
    plus x_S and x_ref."""
    p = ctrl.problem
    if kind == "uniform_states":
        X = np.vstack([rng.uniform(-p.known_lim, p.known_lim, size=(count, len(p.A))), [p.x_S, p.x_ref]])
    elif kind == "random_input_trajectories":
        A, B = ctrl.system.A, ctrl.system.B
        X = []
        for _ in range(count):
            x = np.array(p.x_S, float)
            X.append(x)
            for _ in range(p.T):
                x = A @ x + B @ rng.uniform(-p.u_lim, p.u_lim, 1) + rng.uniform(-p.w_lim, p.w_lim, len(x))
                X.append(x)
        X = np.array(X)
    else:
        raise InvalidArgumentError(f"warm start {kind!r} unknown; valid: {WARM_STARTS}")
    return X, ctrl.true.contains(X, tol=1e-9)


def run_algorithm6(ctrl: ICLMPC, epsilon: float, seed: int, beta: float = BETA, max_iterations: int = 200,
                   n_test: int = 1000, svm_options: dict | None = None, warm_start: str = "uniform_states",
                   warm_count: int = 40) -> ICLRun:
    """Algorithm 6 for one ε (0 for the convex-hull estimate). ``seed`` is an int or a list of
    ints; the iteration-j disturbances come from the generator seeded by (seed, j), the SVM's test
    points from (seed, j, 1), the warm start from (seed, 0)."""
    epsilon = float(epsilon)
    if not (0.0 <= epsilon < 1.0):
        raise InvalidArgumentError(f"epsilon = {epsilon}: must lie in [0, 1) (0: the convex-hull estimate)")
    max_iterations = as_positive_int(max_iterations, "max_iterations")
    rebuilds0 = ctrl.rebuilds
    cert = IterationCertificate(epsilon, beta) if epsilon > 0 else None
    data_X, data_ok = warm_start_data(ctrl, stream(seed, 0), warm_start, warm_count)
    svm = SVMConstraintEstimate(ctrl.known, n_test=n_test, **(svm_options or {}))
    Z_svm, j_bar, scale = ctrl.known, 1, 0
    run = ICLRun(epsilon, ctrl.known, 1)
    last_violated = False
    for j in range(1, max_iterations + 1):
        source = "known (8.8)" if j == 1 else "svm (8.11)"
        if j >= 2:
            if last_violated:  # lines 2-3: re-learn from all data
                svm.fit(data_X, data_ok)
                Z_svm, j_bar = svm.polytope(stream(seed, j, 1)), j
                if cert is not None:
                    cert.record(j - 1, False)
            elif cert is not None:  # lines 5-6
                cert.record(j - 1, True)
                if cert.certified:
                    run.terminated_by = f"Prop. 8.1: {cert.count} successive successful iterations"
                    break
            if epsilon == 0.0:  # lines 8-15
                Z_cvx = convex_hull_estimate(data_X[data_ok], ctrl.known)
                if ctrl.use(Z_cvx):
                    run.final_set, run.j_bar = Z_cvx, j
                    run.terminated_by = "Prop. 8.2: (8.2) feasible with the convex-hull estimate"
                    break
        Z_used, scale = ctrl.use_scaled(Z_svm)
        res = ctrl.iteration(_disturbances(ctrl.problem, seed, j))
        run.iterations.append({"j": j, "estimate": source, "scaled": scale, "violated": res.violated,
                               "cost": res.cost, "stopped": res.stopped, "svm_fallback": svm.fallback})
        data_X = np.vstack([data_X, res.states])
        data_ok = np.concatenate([data_ok, ctrl.true.contains(res.states, tol=1e-9)])
        last_violated = res.violated
        run.final_set, run.j_bar = Z_used, j_bar
    else:
        run.terminated_by = f"max_iterations = {max_iterations} reached"
    run.certificate = cert.to_dict() if cert is not None else {"proposition": "8.2", "inner_approximation":
                                                                 bool(run.final_set.issubset(ctrl.true, tol=1e-7))}
    run.rebuilds = ctrl.rebuilds - rebuilds0
    run.data_points = len(data_X)
    return run


def validate(ctrl: ICLMPC, X_hat: Polytope, trials: int, seed) -> dict:
    """§8.5.1-8.5.2: ``trials`` offline iterations with X̂ fixed, disturbance sequence m seeded by
    (seed, 999, m), identical across estimates: the fraction that violates the true constraints
    (ε̂) and the average closed-loop cost."""
    _, scale = ctrl.use_scaled(X_hat)
    violated, costs, stopped = 0, [], 0
    for m in range(as_positive_int(trials, "trials")):
        res = ctrl.iteration(_disturbances(ctrl.problem, [seed, 999], m))
        violated += int(res.violated)
        stopped += int(bool(res.stopped))
        costs.append(res.cost)
    return {"trials": trials, "violations": violated, "eps_hat": violated / trials, "mean_cost": float(np.mean(costs)),
            "stopped_early": stopped, "scaled": scale}


@dataclass(frozen=True)
class ICLValidationJob:
    """A picklable campaign job: ``job(m)`` runs validation iteration m with the estimate
    {A x <= b} (one interpreted controller per process), for ``montecarlo.run_campaign``."""

    A: tuple
    b: tuple
    seed: int = 0
    problem: ICLProblem = ICLProblem()

    def __call__(self, m: int) -> dict:
        cache = worker_cache("icl", self.problem)
        if "controller" not in cache:
            cache["controller"] = ICLMPC(self.problem)
        ctrl = cache["controller"]
        ctrl.use_scaled(Polytope(np.array(self.A), np.array(self.b)))
        res = ctrl.iteration(_disturbances(self.problem, [self.seed, 999], m))
        return {"violated": res.violated, "cost": res.cost, "stopped": res.stopped}
