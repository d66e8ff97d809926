"""The catch as the author's public simulation code makes it (``MPC-Berkeley/kendama``:
``controls/run_kendama_simulation.py`` and ``controls/LRC.py``), offered as the catch's
``choices="author"`` beside ours (``choices="ours"``, the text's (9.12)-(9.14)).

The sets are the same: R^est (9.10), R^con (9.11) and Ū = U ⊖ K R^con (9.9b) are built there as
here, from the same K (LQR of Q = 500 I, R = 0.4 I), L = diag(0.25, 0.267) and V̂(n). Where the
text leaves the design open, or where our reading differs, the author's code chooses:

- **the nominal state is propagated, not re-optimized**: ē_0 = ê_0 - 0.6 v, with v the vertex
  ``V[1]`` of R^con as pytope orders a box's vertices (-, +) (the code's comment: "selected to
  show success improvement despite suboptimal choice"), then ē_{t+1} = ē_t + dt ū_t; the QP at t
  plans from that ē_t. Ours (9.12) chooses ē_t at every step subject to ê_t - ē_t ∈ R^con.
  Since the shift is 0.6 of R^con, the initial tube feedback K(ê_0 - ē_0) shrinks with V̂(n);
- **ê_0 from the first measurement**: the point of (Y_0 ⊕ (-V̂_sym)) ⊖ R^est nearest y_0, with
  Y_0 the initial-error box and V̂_sym the symmetric box of V̂'s largest magnitudes. Ours is the
  fixed a-priori point of (9.14) nearest the origin;
- **the nominal state constraint** is the box of γ̂ = max |(ê_0's set ⊕ (-R^con))| per axis (just
  large enough for every nominal start), not Ē = E ⊖ (R^est ⊕ R^con) (9.9a);
- **the cost**: Σ_k ē_k'Qē_k + k² ū_k'Rū_k + (ū_{k+1} - ū_k)' 50 I (ū_{k+1} - ū_k)
  + (ū_0 - u_rel)' diag(50, 500) (ū_0 - u_rel), with k counted from the current step and u_rel
  the measured relative velocity cup - ball (the code's comment: "encouraging input to stay near
  current velocity"). The heavy late-input weight k² R makes the cup close on the ball slowly
  near T. The code adds the terminal cost P∞ after the objective is set, so it never enters; the
  terminal constraint ē_T = 0 makes it zero anyway.

Two differences remain, both forced by one declaration for the whole task (its Hessian must be
constant, so that every step and every V̂(n) is a parameter update of one compiled solver):
the code's Gurobi variable lookup (linear indices into 2-D MVars) pins u_rel's z entry on ū_1
at t = 0 and on no stage after t = 1; here u_rel weighs ū_0 at every step, as the comment says.
And the rate term also spans the last free stage and the first pinned one (ū = 0 there), which
adds 50 ū_{N_r-1}'ū_{N_r-1} at remaining horizon N_r. What the code leaves equal to ours: the post-catch
phase (the cup stops after T: our ``"text"`` and ``"author"`` variants) and the success criterion
(the ball never more than 0.3 m below the target site within 1 s: ``RolloutOutcome.author_success``).

Outside the QP, the code also measures e from the cup body's origin (the variant ``"author"``),
keeps the string's limit on at its post-swing-up start (``catch_rollout(string=True)``: its
initial offsets put the ball beyond the string's length, so the string jerks the ball at t = 0),
and feeds the simulator's ball velocity forward (``catch_rollout(feedforward="measured")``).
Run here (``benchmarks/peer_author_kendama.py``), the code's catch rate rises with n only with
the string's limit on.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...errors import EmptySetError, InvalidArgumentError
from ...formulations._common import stage_cost
from ...formulations.declaration import Declaration, DeclarationBuilder, quad
from ...formulations.output_feedback import stage_offsets
from ...runtime import LuenbergerObserver, OutputFeedbackTubeController, Step
from ...sets import Box, Polytope

__all__ = ["CHOICES", "NOMINAL_SHIFT", "SHIFT_VERTEX", "RATE_WEIGHT", "MATCH_WEIGHT", "AuthorStart",
           "author_start", "author_catch_mpc", "PropagatedNominalController", "NearestEstimateObserver"]

#: the catch's design choices: the text's (9.12)-(9.14) as we read them, or the author's code's
CHOICES = ("ours", "author")
NOMINAL_SHIFT = 0.6
#: the sign pattern of pytope's vertex V[1] of a centred box (its vertices run (+,+), (-,+), ...)
SHIFT_VERTEX = np.array([-1.0, 1.0])
RATE_WEIGHT = 50.0 * np.eye(2)
MATCH_WEIGHT = np.diag([50.0, 500.0])


@dataclass(frozen=True)
class AuthorStart:
    """Where the author's code starts a catch: the set ê_0 is chosen from, the nominal offset
    ē_0 - ê_0, the box the nominal states are kept in, and the tube R^est ⊕ R^con that e - ē
    stays in (the code's own check: its trial failure)."""

    estimate_set: Polytope
    nominal_offset: np.ndarray
    X_bar: Polytope
    tube: Polytope


def _symmetric(P: Polytope) -> Polytope:
    lo, hi = P.bounds()
    m = np.maximum(np.abs(lo), np.abs(hi))
    return Box(-m, m)


def author_start(V_hat: Polytope, E_tr: Polytope, sets) -> AuthorStart:
    """The author's ê_0 set (Y_0 ⊕ (-V̂_sym)) ⊖ R^est with Y_0 = E_tr, ē_0 - ê_0 = -0.6 v(R^con)
    and the nominal box of γ̂. Raises EmptySetError if ê_0's set is empty (the code then lowers
    its confidence and retries; a V̂(n) here is what it is)."""
    S = E_tr.minkowski_sum(_symmetric(V_hat).affine_map(-np.eye(2))).pontryagin_difference(sets.R_est)
    if S.is_empty:
        raise EmptySetError("the author's ê_0 set (Y_0 ⊕ -V̂) ⊖ R^est is empty")
    lo, hi = sets.R_con.bounds()
    vertex = np.where(SHIFT_VERTEX < 0, lo, hi)
    gamma = np.abs(S.minkowski_sum(sets.R_con.affine_map(-np.eye(2))).vertices).max(axis=0)
    return AuthorStart(S, -NOMINAL_SHIFT * vertex, Box(-gamma, gamma), sets.R_est.minkowski_sum(sets.R_con))


def author_catch_mpc(system, K, sets, start: AuthorStart, *, T: int, Q, R) -> Declaration:
    """The author's catch QP for the whole task (module docstring), declared once.

    Its state ``x_meas`` is the propagated nominal ē_t. Parameters: ``e_hat`` = ê_t (for the
    output u = ū_0 + K(ê_t - ē_t)), ``u_match`` = the measured relative velocity, ``stage_offsets``
    (X̄'s offsets, zero for pinned stages) and ``input_offsets`` (Ū(n)); outputs ``u0``, ``ebar``,
    ``ubar``."""
    Xb, Ub = start.X_bar, sets.U_bar
    if Ub.is_empty:
        raise EmptySetError("(9.9b): Ū(n) is empty; the author's QP has no solution for this V̂(n)")
    K = np.asarray(K, float)
    b = DeclarationBuilder("author_catch_mpc")
    e, _ = b.initial_state(system.nx)
    e_hat = b.parameter("e_hat", np.zeros(system.nx))
    u_match = b.parameter("u_match", np.zeros(system.nu))
    hX = b.parameter("stage_offsets", np.tile(Xb.b, T))
    hU = b.parameter("input_offsets", Ub.b, set_normals=Ub.A)
    m = Xb.n_constraints
    e0, us, es = e, [], [e]
    for k in range(T):
        u = b.variable(f"ubar_{k}", system.nu)
        b.leq(Xb.A @ e - hX[k * m:(k + 1) * m], 0.0)
        b.leq(Ub.A @ u - hU, 0.0)
        b.cost += stage_cost(e, u, Q, k ** 2 * np.asarray(R, float))
        if us:
            b.cost += quad(u - us[-1], RATE_WEIGHT)
        us.append(u)
        e = system.A @ e + system.B @ u
        es.append(e)
    b.equal(e)  # ē_T = 0
    b.cost += quad(us[0] - u_match, MATCH_WEIGHT)
    b.outputs["u0"] = us[0] + K @ (e_hat - e0)
    b.outputs["ebar"] = ca.vertcat(*es)
    b.outputs["ubar"] = ca.vertcat(*us)
    return b.build({"formulation": "the author's catch QP (MPC-Berkeley/kendama, LRC.py construct_Models)",
                    "T": T, "stage_cost": "ē'Qē + k² ū'Rū + rate 50 I + match diag(50, 500) on ū_0",
                    "nominal": "propagated, ē_0 = ê_0 - 0.6 v(R^con)", "terminal": "ē_T = 0"})


class PropagatedNominalController(OutputFeedbackTubeController):
    """The author's tube policy over a task of T steps: the QP plans from the propagated nominal
    ē_t, u_t = ū_0 + K(ê_t - ē_t), then ē_{t+1} = ē_t's plan one step on (A ē_t + B ū_0). The
    interface, the log and the fallback (the latest plan's step, or K ê, clipped to U) are
    ``OutputFeedbackTubeController``'s; ``nominals`` holds the ē_t each step planned from.

    ``relative_velocity()`` gives the measured cup - ball velocity of the match term."""

    def __init__(self, solver, sets, start: AuthorStart, *, T: int, K, U, system, relative_velocity):
        name = getattr(getattr(solver, "declaration", None), "name", "author_catch_mpc")
        if name != "author_catch_mpc":
            raise InvalidArgumentError(f"the author's choices need the solver of author_catch_mpc; got {name!r}")
        self.start, self.system, self.relative_velocity = start, system, relative_velocity
        params = solver.declaration.parameters
        self._e_hat, self._u_match = params["e_hat"][0], params["u_match"][0]
        super().__init__(solver, sets, T=T, K=K, U=U)

    def set_sets(self, sets) -> None:
        """Use the sets of a new V̂(n): Ū's offsets and the nominal box's, per remaining horizon."""
        self.sets = sets
        self._packed = self._pack({r: {"input_offsets": sets.U_bar.b,
                                       "stage_offsets": stage_offsets(sets, self.T, r, self.start.X_bar)}
                                   for r in range(1, self.T + 1)})

    def reset(self) -> None:
        """Back to t = 0: no nominal, no plan, an empty log."""
        super().reset()
        self.e_bar, self.nominals = None, []

    def __call__(self, e_hat, deadline_s: float | None = None) -> Step:
        e_hat = self._estimate(e_hat)
        t, remaining = self.t, max(self.T - self.t, 1)
        self.t += 1
        if self.e_bar is None:
            self.e_bar = e_hat + self.start.nominal_offset
        self.nominals.append(self.e_bar.copy())
        t0 = time.perf_counter()
        p = self._packed[remaining].copy()
        p[self._x], p[self._e_hat], p[self._u_match] = self.e_bar, e_hat, self.relative_velocity()
        sol = self.solver.solve_packed(p)
        step = self._outcome(t, remaining, e_hat, sol, time.perf_counter() - t0)
        if self._plan is not None:  # the nominal moves on along the plan that gave this step's input
            t_f, _, ebar = self._plan
            self.e_bar = ebar[min(t - t_f + 1, len(ebar) - 1)]
        return step


class NearestEstimateObserver(LuenbergerObserver):
    """The §9.3.2 observer (prediction form) whose ê_0 is the point of ``estimate_set`` (a box)
    nearest the first measurement: the Euclidean projection, as the author's code takes it."""

    def __init__(self, system, L, estimate_set: Polytope):
        super().__init__(system, L, x0_hat=None, form="prediction")
        self._lo, self._hi = estimate_set.bounds()
        if not estimate_set.bounding_box().issubset(estimate_set, tol=1e-9):
            raise InvalidArgumentError("NearestEstimateObserver projects onto a box; the estimate set is not one")

    def reset(self, y0) -> np.ndarray:
        """ê_0 = the projection of y0 onto the estimate set."""
        super().reset(y0)
        self.x_hat = np.clip(self.x_hat, self._lo, self._hi)
        return self.x_hat.copy()
