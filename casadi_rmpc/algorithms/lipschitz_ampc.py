"""Algorithm 3 — robust adaptive MPC with an additive L_d-Lipschitz uncertainty, Chapter 5.

x+ = A x + B u + d(x) with d unknown but L_d-Lipschitz. Exploration (lines 1-4): random inputs
until the terminal set (5.13) is non-empty, i.e. until the data bound d over X tightly enough.
Control (lines 5-10): at every step the uncertainty sets along the horizon (5.7)-(5.12) are
bounded by the SDP (5.10), outer-bounded by boxes (5.11) and intersected with the previous step's
(5.12); (5.14) is solved and v*_{t|t} applied (5.15); the terminal set is recomputed every
``refresh`` steps (line 7), which re-declares (5.14) (counted in ``rebuilds``).

Choices the text leaves open (``CHOICES``): the successor sets (5.7a) are bounded by interval
arithmetic on boxes (A 𝒳_{k-1} ⊕ B U ⊕ 𝒫^d_{k-1}, ∩ X) and their minimum-volume enclosing
ellipsoids play 𝒳_{k|t} in (5.9); 𝒫^d is the axis-aligned bounding box of E^d; exploration
inputs u ~ N(0, 1) clipped to U, restarted from x_S when the state leaves X (X ⊆ dom(d));
stage weights of (5.17) Q = 10 I, R = 2 (the text gives only the LQR's); P_N the LQR Riccati
matrix; the data budget (the ``budget`` nearest samples per SDP) keeps the SDP's size fixed — any
subset of the data gives a valid, looser bound.

Like ``icl`` and ``lrbf`` this module composes the layers into a task and sits on top of them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import EmptySetError
from ..formulations import UncertaintySDP, lipschitz_adaptive_mpc
from ..formulations.problems import LipschitzProblem
from ..learning.lipschitz import EllipseBound, LipschitzData, box_ellipse, point_qc_matrix, qc_matrix
from ..plants import MapPlant
from ..runtime import Source, Step, run_loop
from ..sets import Box, Polytope, maximal_robust_positive_invariant
from ..solvers import QPSolver
from ..solvers.protocol import prepare_fallback
from ..solvers.sdp import solve_sdp
from ..solvers.solution import Status
from ..systems import LTISystem

__all__ = ["LipschitzProblem", "LipschitzAMPC", "StepRecord", "CHOICES"]

CHOICES = {
    "successor_sets": "interval arithmetic on boxes (A X ⊕ B U ⊕ P^d) ∩ X, then the min-volume enclosing ellipsoid (5.9)",
    "polytope_5_11": "axis-aligned bounding box of E^d",
    "exploration": "u ~ N(0, 1) clipped to U from x_S, restarted at x_S when x leaves X",
    "stage_weights": "Q = 10 I, R = 2 (the LQR's; (5.17) gives no numbers); P_N the LQR Riccati matrix",
    "A": "[[1.2, 1.3], [0, 1.5]]: the printed A makes x_S infeasible at the first step for every input (typo)",
    "start": "(5.14) must be feasible at x_S (Theorem 5.1's premise): exploration runs until X_N is non-empty and (5.14) is feasible at x_S",
    "L_d": "0.05 (derived: the Jacobian of d is diag(0.05/(1 + x1²), 0.05))",
    "sdp_solver": "Clarabel through cvxpy",
}


@dataclass
class StepRecord:
    """One control step: state, input, status, timings, the per-stage boxes used."""

    x: list
    u: list
    status: str
    sdp_s: float
    qp_s: float
    truth_in_first_box: bool
    boxes: list = field(default_factory=list)


class LipschitzAMPC:
    """The learner, the SDPs (declared once) and the QP (declared per terminal set)."""

    def __init__(self, problem: LipschitzProblem = LipschitzProblem(), budget: int | None = 30, capacity: int = 64,
                 plugin: str = "daqp", solver_factory=None):
        self.problem = p = problem
        self.system = LTISystem(np.array(p.A), np.array(p.B))
        n = self.system.nx
        self.X, self.U = Box(p.x_lo, p.x_hi), Box([p.u_lo], [p.u_hi])
        self.Qm, self.Rm = p.weights()
        self.K, self.P = self.system.lqr(self.Qm, self.Rm)
        self.data = LipschitzData(n, p.L)
        self.budget = budget
        slots = budget if budget is not None else capacity
        self.sdp_point = UncertaintySDP(n, slots, point=True, scale=p.L)
        self.sdp_set = UncertaintySDP(n, slots, point=False, scale=p.L)
        self.solver_factory = solver_factory or (lambda d: QPSolver(d, plugin))
        self.rebuilds = 0
        self.sdp_failures = 0  # SDP answers refused (not optimal, or the LMI did not re-check)
        self.terminal = None
        self.Pd_X: Polytope | None = None
        self._X_bounds = self.X.bounds()
        self._Pd_bounds = None
        self.terminal_history: list[dict] = []  # every (5.13) recomputation: data count, area
        self.solver = None
        self._prev: dict = {}  # absolute step k -> the box 𝒫^d(𝒳_{k|t-1}) of (5.12)
        self.t = 0

    # ------------------------------------------------------------------ bounds
    def _select(self, center) -> np.ndarray:
        idx = self.data.nearest(center, self.budget)
        if len(idx) > self.sdp_point.budget:
            idx = idx[: self.sdp_point.budget]
        return idx

    def point_bound(self, x) -> EllipseBound | None:
        """E^d({x}) by (5.10) with 𝒳 = {x}; None without data or if the SDP fails."""
        if len(self.data) == 0:
            return None
        idx = self._select(x)
        self.sdp_point.set_data([point_qc_matrix(x, self.data.X[i], self.data.D[i], self.data.L) for i in idx])
        return self._read(self.sdp_point)

    def set_bound(self, lo, hi) -> EllipseBound | None:
        """E^d(𝒳) for the ellipsoid enclosing the box [lo, hi] (5.9)."""
        if len(self.data) == 0:
            return None
        # a successor box can be nearly flat (a known d(x)); its enclosing ellipsoid is then so
        # elongated that the SDP is ill-conditioned: widen every side to >= 2e-2 (a larger set only
        # loosens the bound)
        mid, half = (np.asarray(lo) + hi) / 2, np.maximum((np.asarray(hi) - lo) / 2, 1e-2)
        c, q = box_ellipse(mid - half, mid + half)
        idx = self._select(c)
        self.sdp_set.set_data([qc_matrix(self.data.X[i], self.data.D[i], self.data.L) for i in idx],
                              UncertaintySDP.ellipsoid_matrix(c, q))
        return self._read(self.sdp_set)

    def _read(self, sdp) -> EllipseBound | None:
        """Solve; an answer is a bound iff its S-procedure LMI re-checks with the returned values
        (validity needs feasibility, not optimality: an 'inaccurate' but certified answer is a
        valid, perhaps looser, bound). A refused answer falls back to the coarser 𝒫^d(X)."""
        res = solve_sdp(sdp.problem, retry=False)
        if res.status not in (Status.OPTIMAL, Status.INACCURATE) or sdp.p.value is None or not sdp.certified():
            self.sdp_failures += 1
            return None
        return EllipseBound(sdp.center(), sdp.shape())

    def state_set_box(self) -> Polytope | None:
        """𝒫^d(X): the box around E^d(X) (None while the data do not bound d over X)."""
        E = self.set_bound(*self._X_bounds)
        return None if E is None else E.box()

    def terminal_set(self, Pd_X: Polytope) -> Polytope | None:
        """(5.13): the maximal RPI set of x+ = (A + BK)x + d, d ∈ 𝒫^d(X), inside X ∩ {Kx ∈ U}."""
        try:
            res = maximal_robust_positive_invariant(self.system, self.K, X=self.X, U=self.U, W=Pd_X)
        except EmptySetError:
            return None
        return res.set if res.is_invariant and not res.set.is_empty else None

    def refresh_terminal(self) -> bool:
        """Line 3 / line 7: 𝒫^d(X) from the data (intersected with the previous one), X_N from
        (5.13), and (5.14) declared for it. False while X_N is empty."""
        B = self.state_set_box()
        if B is None:
            return False
        if self.Pd_X is not None:
            B = B.intersect(self.Pd_X)
        XN = self.terminal_set(B)
        if XN is None:
            return False
        self.Pd_X, self.terminal = B, XN
        self._Pd_bounds = B.bounds()
        p = self.problem
        d = lipschitz_adaptive_mpc(self.system, self.K, self.X, self.U, N=p.N, Q=self.Qm, R=self.Rm, P=self.P,
                                   terminal_set=XN)
        self.solver = self.solver_factory(d)
        prepare_fallback(self.solver)
        self.rebuilds += 1
        self.terminal_history.append({"samples": len(self.data), "area": XN.volume()})
        return True

    # ------------------------------------------------------------------ Algorithm 3
    def explore(self, rng, j_cap: int = 200, d_true=None, callback=None, refresh: int = 5) -> dict:
        """Lines 1-4: random inputs until X_N is non-empty, and on until (5.14) is feasible at x_S
        (Theorem 5.1's premise). Returns the sample counts at which each happened.
        ``callback(j, self)`` runs after every sample (e.g. to bound d at query points). Once X_N
        exists it is recomputed (and (5.14) re-declared) every ``refresh`` samples, not at every
        one; in between, feasibility is checked with the new data's horizon boxes."""
        d_true = d_true or self.problem.d
        A, B = self.system.A, self.system.B
        x_S = np.array(self.problem.x_S, float)
        x, out = x_S.copy(), {"j_terminal_nonempty": None, "j_feasible_at_x_S": None}
        for j in range(1, j_cap + 1):
            u = np.clip(rng.normal(size=self.system.nu), self.problem.u_lo, self.problem.u_hi)
            d = d_true(x)
            self.data.add(x, d)
            x = A @ x + B @ u + d
            if not self.X.contains(x):
                x = x_S.copy()
            if callback is not None:
                callback(j, self)
            first = out["j_terminal_nonempty"]
            if (first is None or (j - first) % refresh == 0) and self.refresh_terminal() and first is None:
                out["j_terminal_nonempty"] = j
            if out["j_terminal_nonempty"] is not None and self.feasible_at(x_S):
                out["j_feasible_at_x_S"] = j
                return out
        raise EmptySetError(f"after {j_cap} exploration samples (5.14) is still infeasible at x_S "
                            f"(terminal set non-empty from j = {out['j_terminal_nonempty']})")

    def horizon_boxes(self, x, commit: bool = True) -> list[tuple[np.ndarray, np.ndarray]]:
        """(5.7)-(5.12): 𝒫^d(𝒳_{k|t}) ∩ 𝒫^d(𝒳_{k|t-1}) for k = t..t+N-1, as (lo, hi) arrays
        (``commit``: remember them for the next step's intersection (5.12))."""
        N = self.problem.N
        Xlo, Xhi = self._X_bounds
        A, B = self.system.A, self.system.B
        ur = np.array([(self.problem.u_hi - self.problem.u_lo) / 2])
        uc = np.array([(self.problem.u_hi + self.problem.u_lo) / 2])
        boxes, lo, hi = [], np.array(x, float), np.array(x, float)
        for k in range(N):
            E = self.point_bound(x) if k == 0 else self.set_bound(lo, hi)
            blo, bhi = self._Pd_bounds if E is None else E.bounds()
            prev = self._prev.get(self.t + k)
            if prev is not None:
                nlo, nhi = np.maximum(blo, prev[0]), np.minimum(bhi, prev[1])
                # an SDP ellipse that misses the previous box by round-off: keep the previous box
                blo, bhi = (nlo, nhi) if np.all(nlo <= nhi) else prev
            boxes.append((blo, bhi))
            # successor box (5.7a): A [lo, hi] ⊕ B U ⊕ box, intersected with X
            c, r = (lo + hi) / 2, (hi - lo) / 2
            nc = A @ c + B @ uc + (blo + bhi) / 2
            nr = np.abs(A) @ r + np.abs(B) @ ur + (bhi - blo) / 2
            lo, hi = np.maximum(nc - nr, Xlo), np.minimum(nc + nr, Xhi)
            hi = np.maximum(hi, lo)
        if commit:
            self._prev = {self.t + 1 + k: b for k, b in enumerate(boxes[1:])}
            self._prev[self.t + N] = self._Pd_bounds
        return boxes

    @staticmethod
    def _offsets(boxes) -> np.ndarray:
        """``d_offsets`` of (5.14): [hi; -lo] per stage."""
        return np.concatenate([np.concatenate([hi, -lo]) for lo, hi in boxes])

    def feasible_at(self, x) -> bool:
        """Is (5.14) feasible at x with the current data and terminal set (nothing committed)?"""
        if self.solver is None:
            return False
        return self.solver.solve(x, d_offsets=self._offsets(self.horizon_boxes(x, commit=False))).success

    def step(self, x, d_true=None) -> tuple[np.ndarray, StepRecord]:
        """One control step (lines 6, 9): the boxes, the QP, u = v*_{t|t}; then the sample."""
        d_true = d_true or self.problem.d
        t0 = time.perf_counter()
        boxes = self.horizon_boxes(x)
        sdp_s = time.perf_counter() - t0
        sol = self.solver.solve(x, d_offsets=self._offsets(boxes))
        d = d_true(x)
        inside = bool(np.all(boxes[0][0] - 1e-7 <= d) and np.all(d <= boxes[0][1] + 1e-7))
        rec = StepRecord(np.asarray(x).tolist(), np.asarray(sol.u).tolist(), str(sol.status), sdp_s,
                         sol.solve_time_s, inside, [lo.tolist() + hi.tolist() for lo, hi in boxes])
        if not sol.success:
            return np.full(self.system.nu, np.nan), rec
        self.data.add(x, d)
        self.t += 1
        return np.asarray(sol.u), rec

    def run(self, T: int, refresh: int | None = 10, d_true=None) -> list[StepRecord]:
        """Lines 5-10 for T steps from x_S on the true system x⁺ = A x + B u + d(x), through
        ``run_loop``; the terminal set is recomputed every ``refresh`` steps (None: never). Stops
        at the first infeasible step; ``final_state`` is the last state reached."""
        d_true = d_true or self.problem.d
        A, B = self.system.A, self.system.B
        plant = MapPlant(lambda x, u: A @ x + B @ u + d_true(x), self.system.nx)
        res = run_loop(_Policy(self, refresh, d_true), plant, T, x0=np.array(self.problem.x_S, float), reset=False)
        self.final_state = res.x[-1]
        return [s.detail["record"] for s in res.steps]


class _Policy:
    """The closed loop's Controller: one ``LipschitzAMPC.step`` per call (its StepRecord in the
    Step's detail), the terminal set refreshed every ``refresh`` calls."""

    def __init__(self, ampc: LipschitzAMPC, refresh: int | None, d_true):
        self.ampc, self.refresh, self.d_true, self.k = ampc, refresh, d_true, 0

    def __call__(self, x, deadline_s: float | None = None) -> Step:
        if self.refresh and self.k > 0 and self.k % self.refresh == 0:
            self.ampc.refresh_terminal()
        self.k += 1
        u, rec = self.ampc.step(x, self.d_true)
        return Step(u, Source.SOLVER, latency_s=rec.sdp_s + rec.qp_s, detail={"record": rec})
