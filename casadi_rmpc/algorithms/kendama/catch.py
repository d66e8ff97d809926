"""The catch phase (§9.3-§9.4): the relative model (9.4), the output-feedback tube MPC (9.12)
designed from V̂(n) and E_tr, the camera-fed observer, the post-catch policy per variant, and one
roll-out (``catch_rollout``) as up to two ``run_loop`` phases."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ...errors import EmptySetError, InvalidArgumentError
from ...formulations.output_feedback import initial_estimate, output_feedback_tube_mpc, output_feedback_tube_sets
from ...runtime import LuenbergerObserver, OutputFeedbackTubeController, PlanController, Source, Step, run_loop
from ...sets import Box, Polytope
from ...systems import LTISystem
from .author_code import (
    CHOICES,
    AuthorStart,
    NearestEstimateObserver,
    PropagatedNominalController,
    author_catch_mpc,
    author_start,
)
from .geometry import (
    _AUTHOR_POINT,
    AUTHOR_DROP,
    GRAVITY,
    SUCCESS_SPEED,
    SUCCESS_TOL,
    TARGET_BELOW_CUP,
    _point,
    author_e_tr,
    relative_position,
    rest_offset,
)

__all__ = ["DT", "T", "K_GAIN", "L_GAIN", "Q", "R", "U_MAX", "DECELERATION", "APPROACH_TIME",
           "ROLLOUT_S", "system", "state_set", "CatchDesign", "design_catch", "catch_declaration",
           "BallPredictor", "RelativeVelocityPlant", "CatchTask", "CatchController",
           "RolloutOutcome", "author_initial_state", "catch_rollout"]


DT, T = 0.01, 25  # §9.3.1, §9.4.2
#: gains and weights open in the text: the author's simulation's (LRC.py); (9.18) gives Q, R, U
K_GAIN = -29.65 * np.eye(2)
L_GAIN = np.diag([0.25, 0.267])
Q, R, U_MAX = 500.0 * np.eye(2), 0.4 * np.eye(2), 8.0
DECELERATION = 3.0  # m/s² per axis, "soft" variant after T: the lips hold ≈ 5.6 m/s² laterally
APPROACH_TIME = 0.03  # s, the "soft" variant's relative approach time constant after T
ROLLOUT_S = 1.0  # catch start to the end of a roll-out


def system() -> LTISystem:
    """(9.4): e⁺ = e + dt u."""
    return LTISystem(np.eye(2), DT * np.eye(2), dt=DT)


def state_set(E_tr: Polytope) -> Polytope:
    """(9.5): E = {-γ <= e <= γ}, γ^(i) the largest |vertex coordinate i| of E_tr."""
    gamma = np.abs(E_tr.vertices).max(axis=0)
    return Box(-gamma, gamma)


@dataclass
class CatchDesign:
    """The sets of one V̂(n): (9.9)-(9.11), E (9.5), U, and the a-priori estimate ê_0 (9.14)."""

    V_hat: Polytope
    E_tr: Polytope
    E: Polytope
    U: Polytope
    sets: object
    e0_hat: np.ndarray | None
    variant: str = "text"
    info: dict = field(default_factory=dict)
    choices: str = "ours"
    author: AuthorStart | None = None  # the author's start (``choices="author"``)

    @property
    def feasible(self) -> bool:
        """Ours: Ē(n), Ū(n) non-empty and (9.14) has a point; the author's: Ū(n) non-empty and
        ê_0's set has a point. Else every roll-out starts with (P2)."""
        if self.choices == "author":
            return not self.sets.U_bar.is_empty and self.author is not None
        return self.sets.feasible and self.e0_hat is not None

    def summary(self) -> dict:
        """Plain-JSON half-widths of the sets."""
        half = lambda P: (np.subtract(*P.bounds()[::-1]) / 2).tolist() if not P.is_empty else None  # noqa: E731
        return {"V_hat": [side.tolist() for side in self.V_hat.bounds()],
                "R_est_half_width": half(self.sets.R_est), "R_con_half_width": half(self.sets.R_con),
                "E_bar_half_width": half(self.sets.E_bar), "U_bar_half_width": half(self.sets.U_bar),
                "e0_hat": None if self.e0_hat is None else self.e0_hat.tolist(), "feasible": self.feasible,
                "choices": self.choices,
                **({} if self.author is None else {
                    "nominal_offset": self.author.nominal_offset.tolist(),
                    "estimate_set": [side.tolist() for side in self.author.estimate_set.bounds()],
                    "X_bar_half_width": half(self.author.X_bar)})}


def design_catch(V_hat: Polytope, E_tr: Polytope | None = None, W=None, variant: str = "text",
                 choices: str = "ours") -> CatchDesign:
    """The catch's sets for noise support V̂(n) and initial-error set E_tr (in the variant's
    coordinates; default the author's box). ``choices``: ``"ours"`` (the text's (9.12)-(9.14))
    or ``"author"`` (the author's code's, ``kendama.author_code``)."""
    if choices not in CHOICES:
        raise InvalidArgumentError(f"choices {choices!r} unknown; valid: {', '.join(CHOICES)}")
    E_tr = author_e_tr(variant) if E_tr is None else E_tr
    sys_ = system()
    E, U = state_set(E_tr), Box(-U_MAX * np.ones(2), U_MAX * np.ones(2))
    sets = output_feedback_tube_sets(sys_, K_GAIN, L_GAIN, E, U, V_hat, W)
    try:
        e0 = initial_estimate(sets.R_est, E_tr)
    except EmptySetError:
        e0 = None
    start = None
    if choices == "author":
        try:
            start = author_start(V_hat, E_tr, sets)
        except EmptySetError:
            pass
    return CatchDesign(V_hat, E_tr, E, U, sets, e0, variant, choices=choices, author=start)


def catch_declaration(design: CatchDesign):
    """(9.12) for the whole task, declared once (the offsets of any V̂(n) are its parameters);
    with the author's choices, the author's QP (``author_code.author_catch_mpc``)."""
    if design.choices == "author":
        if design.author is None:
            raise EmptySetError("the author's ê_0 set is empty for this V̂(n); no QP to declare")
        return author_catch_mpc(system(), K_GAIN, design.sets, design.author, T=T, Q=Q, R=R)
    return output_feedback_tube_mpc(system(), K_GAIN, design.sets, T=T, Q=Q, R=R)


class BallPredictor:
    """Assumption 9.3: the ball in free fall from its velocity at the catch's start."""

    def __init__(self, v0, t0: float = 0.0):
        self.v0, self.t0 = np.asarray(v0, float), float(t0)

    def velocity(self, t: float) -> np.ndarray:
        """The predicted velocity at time t."""
        return self.v0 + np.array([0.0, -GRAVITY]) * (t - self.t0)

    def mean_velocity(self, t: float, dt: float) -> np.ndarray:
        """The mean velocity over [t, t + dt] (the displacement over dt divided by dt)."""
        return self.velocity(t + dt / 2)

    def displacement(self, t_a: float, t_b: float) -> np.ndarray:
        """The predicted displacement from t_a to t_b."""
        return self.mean_velocity(t_a, t_b - t_a) * (t_b - t_a)


class RelativeVelocityPlant:
    """The cup-and-ball seen as (9.4): state e (the true relative position), input u (the relative
    velocity). Each physics step commands the cup's servo with u + the ball's predicted mean
    velocity over that step, so that in free fall with a perfect servo e⁺ = e + dt u exactly;
    what the servo and the ball's contacts leave over is the model uncertainty w of (9.4a).
    ``feedforward="measured"`` adds the ball's current velocity instead (the author's code: the
    simulator's velocity, which "in experiment, is estimated"), which also follows a ball the
    string pulls."""

    nx = 2
    FEEDFORWARDS = ("predicted", "measured")

    def __init__(self, servo, predictor: BallPredictor, t0: float = 0.0, variant: str = "text",
                 feedforward: str = "predicted"):
        if feedforward not in self.FEEDFORWARDS:
            raise InvalidArgumentError(f"feedforward {feedforward!r} unknown; valid: {', '.join(self.FEEDFORWARDS)}")
        self.servo, self.cup_ball, self.predictor, self.variant = servo, servo.plant, predictor, variant
        self.feedforward = feedforward
        self.dt, self.time = servo.dt, float(t0)
        self.last_command = np.zeros(2)

    def reset(self, x0):
        """Refused: this plant continues the episode its cup-and-ball is in."""
        raise InvalidArgumentError("RelativeVelocityPlant continues an episode; run the loop with x0=None")

    def state(self) -> np.ndarray:
        """The true relative position e."""
        return relative_position(self.cup_ball, self.variant)

    def step(self, u):
        """One physics step under relative velocity u."""
        ball = (self.cup_ball.joint_state()[6:8] if self.feedforward == "measured"
                else self.predictor.mean_velocity(self.time, self.dt))
        self.last_command = np.asarray(u, float) + ball
        self.servo.advance(self.last_command)
        self.time += self.dt
        return self.state()


class CatchTask:
    """The catch's Task: y_t = e_t + v_t from the camera, and what the roll-out records.

    The camera sees the ball (the cup's position is known, Assumption 9.1); a stale frame is
    brought to the present with the predicted free-fall displacement since it was recorded (its
    time stamp is known). Records per step the true e, the noise y - e, the ball and target
    heights and whether the ball touches the cup (``outcome``: these as arrays, in
    ``LoopResult.outcome``); ``done`` after ``steps`` steps."""

    def __init__(self, camera, plant: RelativeVelocityPlant, steps: int):
        self.camera, self.plant, self.steps = camera, plant, int(steps)
        self.e, self.noise, self.ball_z, self.target_z, self.contact = [], [], [], [], []

    def measure(self, plant, k):
        """y_t from the camera's latest frame, brought to the present; records the step."""
        cb, t = self.plant.cup_ball, self.plant.time
        frame = self.camera.measure(t, cb.ball_position())
        ball_now = frame + self.plant.predictor.displacement(self.camera.stamp, t)
        e = relative_position(cb, self.plant.variant)
        cup = e + cb.ball_position()  # the cup's reference point, known (Assumption 9.1)
        y = cup - ball_now
        self.e.append(e)
        self.noise.append(y - e)
        self.ball_z.append(cb.ball_position()[1])
        self.target_z.append(cup[1] - TARGET_BELOW_CUP - _point(self.plant.variant)[1])
        self.contact.append(cb.ball_touches_cup())
        return y

    def done(self, k, x):
        """After ``steps`` control steps."""
        return k + 1 >= self.steps

    def outcome(self, result) -> dict:
        """What the camera task recorded per step: e, the noise y - e, the ball and target heights
        and the ball-cup contact."""
        return {"e": np.array(self.e), "noise": np.array(self.noise), "ball_z": np.array(self.ball_z),
                "target_z": np.array(self.target_z), "contact": np.array(self.contact, bool)}

    def success(self, result):
        """The loop ran to its end (the catch's own verdict is ``catch_rollout``'s)."""
        return not result.stopped_early


class CatchController:
    """(9.12)/(9.13) for t < T, then the post-catch policy of the variant (module docstring)."""

    def __init__(self, tube: OutputFeedbackTubeController, plant: RelativeVelocityPlant, variant: str = "text"):
        _point(variant)
        self.tube, self.variant, self.plant = tube, variant, plant
        self.reset()

    def reset(self):
        """A new roll-out: t = 0, the tube controller reset."""
        self.k, self.tube_steps, self._decel_from = 0, [], None
        self.tube.reset()

    def __call__(self, e_hat, deadline_s=None) -> Step:
        k = self.k
        self.k += 1
        if k < self.tube.T:
            step = self.tube(e_hat, deadline_s)
            self.tube_steps.append(step)
            return step
        t0 = time.perf_counter()
        t = self.plant.time
        v_ball = self.plant.predictor.mean_velocity(t, DT)
        if self.variant in ("text", "author"):
            u = -v_ball  # the cup stops: its velocity command is 0
        else:
            gap = rest_offset(self.variant) - np.asarray(e_hat, float)
            if self._decel_from is None and np.max(np.abs(gap)) > 0.004 and k < self.tube.T + 15:
                u = np.clip(gap / APPROACH_TIME, -U_MAX, U_MAX)  # keep following the ball, close the gap
            else:
                if self._decel_from is None:
                    self._decel_from = (t, self.plant.last_command.copy())
                t_s, v_s = self._decel_from
                dv = DECELERATION * (t - t_s + DT)
                v_cup = np.sign(v_s) * np.maximum(np.abs(v_s) - dv, 0.0)
                u = v_cup - v_ball
        return Step(u, Source.TERMINAL, latency_s=time.perf_counter() - t0)


@dataclass
class RolloutOutcome:
    """One roll-out: success by the text's and the author's criterion, Def. 9.1's trial failure,
    the faults, the QP latencies, the relative velocity at impact, e at the catch's start."""

    success: bool
    author_success: bool
    trial_failure: bool
    infeasible_steps: int
    e0: list
    e_final: list
    impact_velocity_z: float | None
    qp_latency_s: list
    faults: list
    swing_up: bool
    error: str = ""
    trace: dict | None = None
    velocity_z_at_T: float | None = None  # the commanded relative z velocity of the last tube step, u_{T-1}
    failure_step: int | None = None  # the first t <= T of Def. 9.1's e_t ∉ E (the author's tube check), if any

    def to_dict(self) -> dict:
        """Plain fields (picklable, JSON-able)."""
        return dict(self.__dict__)


def author_initial_state(rng) -> tuple[np.ndarray, np.ndarray]:
    """The author's post-swing-up start: the ball's offset from the cup's point x ~ U[0.3158, 0.3492],
    z ~ U[0.2095, 0.2457] m and velocity ẋ ~ U[-1.4, -0.5], ż ~ U[0.5, 1.4] m/s, the cup at rest.
    Returns the MuJoCo joints (qpos 4, qvel 4) relative to the MJCF's home positions."""
    from ...plants.cup_ball import _BALL_HOME, _CUP_HOME

    offset = np.array([rng.uniform(0.3158, 0.3492), rng.uniform(0.2095, 0.2457)])  # from the cup's point
    v = np.array([rng.uniform(-1.4, -0.5), rng.uniform(0.5, 1.4)])
    qpos = np.r_[0.0, 0.0, _CUP_HOME + np.asarray(_AUTHOR_POINT) + offset - _BALL_HOME]
    return qpos, np.r_[0.0, 0.0, v]


def catch_rollout(cup_ball, camera, solver, design: CatchDesign, *, swingup=None,
                  swingup_x0=None, swingup_gain: float = 1.0, initial=None, string: bool = False,
                  feedforward: str = "predicted", record: bool = False) -> RolloutOutcome:
    """One roll-out (see the module docstring) on ``cup_ball`` (a force-actuated CupBallPlant),
    in the variant of ``design``.

    swingup: a ``SwingUpPlan`` run from ``swingup_x0`` with command gain ``swingup_gain`` first
    (end to end); else ``initial`` = (qpos, qvel) from ``author_initial_state``, with the string's
    limit switched off (the author's offsets put the ball 0.45-0.48 m from the string's anchor,
    beyond its 0.43 m), or, ``string=True``, kept on as in the author's simulation: the string
    then jerks the ball towards the cup at the start. ``feedforward``: the ball velocity added to
    the cup's command (``RelativeVelocityPlant``). ``record``: keep the roll-out's e, y, ê and
    u in ``trace``."""
    from ...plants.cup_ball import CommandGain, CupVelocityServo

    if swingup is not None:
        cup_ball.model.tendon_limited[:] = 1
        run = run_loop(PlanController(swingup.u, swingup.x, swingup.gains, swingup.u_bounds),
                       CommandGain(cup_ball, swingup_gain), len(swingup.u), DT, x0=swingup_x0)
        if run.stopped_early:
            return _failed(run.stop_reason, True)
    else:
        qpos, qvel = initial
        cup_ball.model.tendon_limited[:] = int(string)
        cup_ball.reset_joints(np.r_[qpos, qvel])
    variant = design.variant
    e0 = relative_position(cup_ball, variant)
    predictor = BallPredictor(cup_ball.joint_state()[6:8])
    plant = RelativeVelocityPlant(CupVelocityServo(cup_ball), predictor, variant=variant, feedforward=feedforward)
    steps = int(round(ROLLOUT_S / DT))
    camera.reset()
    task = CatchTask(camera, plant, steps)
    if design.choices == "author":
        if design.author is None:
            return _failed("the author's ê_0 set is empty for this V̂(n)", swingup is not None)
        tube = PropagatedNominalController(solver, design.sets, design.author, T=T, K=K_GAIN, U=design.U,
                                           system=system(), relative_velocity=lambda: _relative_velocity(cup_ball))
        observer = NearestEstimateObserver(system(), L_GAIN, design.author.estimate_set)
    else:
        tube = OutputFeedbackTubeController(solver, design.sets, T=T, K=K_GAIN, U=design.U)
        e0_hat = design.e0_hat if design.e0_hat is not None else np.zeros(2)
        observer = LuenbergerObserver(system(), L_GAIN, x0_hat=e0_hat, form="prediction")
    controller = CatchController(tube, plant, variant)
    res = run_loop(controller, plant, steps, DT, task=task, observer=observer)
    seen = res.outcome
    E = seen["e"]
    # Def. 9.1: e_t ∉ E for some t <= T; (P1)/(P2): (9.12) infeasible at some step, or no design.
    # The author's code has no E for the true state; it checks (and prints) e_t - ē_t ∉ R^est ⊕ R^con
    # with a 1e-4 slack: that tube is its trial failure
    if design.choices == "author":
        nominal = np.array(tube.nominals)
        outside = ~design.author.tube.contains(E[:len(nominal)] - nominal, tol=1e-4)
    else:
        outside = ~design.E.contains(E[:T + 1], tol=1e-9)
    trial_failure = bool(np.any(outside) or tube.faults or not design.feasible)
    failure_step = int(np.argmax(outside)) if np.any(outside) else None
    v_rel = _relative_velocity(cup_ball)
    e_end = relative_position(cup_ball, variant)
    ok = bool(not res.stopped_early and np.all(np.abs(e_end - rest_offset(variant)) <= SUCCESS_TOL)
              and np.linalg.norm(v_rel) <= SUCCESS_SPEED)
    drop = seen["target_z"] - seen["ball_z"]
    author_ok = bool(not res.stopped_early and np.all(drop <= AUTHOR_DROP))
    lat = [s.latency_s for s in controller.tube_steps if s.solution is not None]
    impact = _impact_velocity_z(seen["contact"], res.u)
    trace = None
    if record:
        trace = {"e": E.tolist(), "y": (E + seen["noise"]).tolist(),
                 "e_hat": [] if res.estimates is None else res.estimates.tolist(), "u": res.u.tolist()}
    return RolloutOutcome(ok, author_ok, trial_failure, len(tube.faults), e0.tolist(), e_end.tolist(), impact, lat,
                          [f"{f.step}:{f.kind}" for f in tube.faults], swingup is not None,
                          res.stop_reason if res.stopped_early else "", trace,
                          float(res.u[T - 1][1]) if len(res.u) >= T else None, failure_step)


def _failed(reason: str, swing: bool) -> RolloutOutcome:
    return RolloutOutcome(False, False, True, 0, [], [], None, [], [], swing, reason)


def _relative_velocity(cup_ball) -> np.ndarray:
    q = cup_ball.joint_state()
    return q[4:6] - q[6:8]


def _impact_velocity_z(contact, U: np.ndarray) -> float | None:
    """(u*_{T_im - 1})_z of Fig. 9.6: the commanded relative z velocity (9.13) at the step before
    the ball first touches the cup (MuJoCo contact), T_im <= T; None if it touches later or never."""
    hits = np.flatnonzero(np.asarray(contact, bool))
    if len(hits) == 0 or hits[0] == 0 or hits[0] > T or hits[0] - 1 >= len(U):
        return None
    return float(U[hits[0] - 1][1])
