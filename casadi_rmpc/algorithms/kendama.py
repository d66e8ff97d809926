"""The cup-and-ball catch of Ch. 9 (§9.3-§9.4): output-feedback tube MPC with a learned
camera-noise support V̂(n), closing a 100 Hz loop against the MuJoCo cup-and-ball.

One roll-out is one MuJoCo episode in up to two phases, each a ``run_loop``:

1. swing-up (optional, ``SwingUpPlan``): the IPOPT plan of (9.3) with its TVLQR feedback, forces
   on the cup, until i = N, where the string goes slack (§9.2);
2. catch and after: the relative model (9.4), e = cup - ball, u = the relative velocity, driven
   through ``RelativeVelocityPlant`` (the cup's velocity command is u plus the ball's predicted
   velocity, Assumption 9.3, tracked by the cup's velocity servo). The camera (9.15) at 60 FPS
   gives y = e + v through ``CatchTask``; the ``prediction``-form Luenberger observer of §9.3.2
   starts from the a-priori estimate (9.14); for t < T the compiled (9.12) gives (9.13)
   (``OutputFeedbackTubeController``); after T the post-catch policy of the variant runs until
   the roll-out ends.

Variants (the text's task ends at T and says nothing of what follows; it also does not say which
point of the cup e refers to):

- ``"text"``: e refers to the cup's target site (where the swing-up of E22 aims the ball and the
  author's criterion is measured), so ē_T = 0 brings the ball onto the lips within T; after T
  the cup stops and holds still (as the author's simulation does);
- ``"soft"`` (ours, a named improvement): e refers to where a caught ball's centre rests on the
  lips, so the nominal approach ends at zero relative velocity on contact; after T the cup keeps
  following the ball in free fall, closes what gap is left, then decelerates at
  ``DECELERATION`` per axis (below what the lips hold laterally).

Success (§9.3.4, "the ball successfully ending up inside the cup at the end of a roll-out"),
made precise on the MJCF: at the end of the roll-out (1 s after the catch's start) the ball
rests on the lips, within 1 cm per axis of its resting position, with relative speed <= 0.1 m/s.
The author's simulation criterion is recorded beside it: the ball never falls more than 0.3 m
below the cup's target site within that 1 s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import EmptySetError, InvalidArgumentError, PlantError
from ..experiments.montecarlo import worker_cache
from ..formulations.output_feedback import initial_estimate, output_feedback_tube_mpc, output_feedback_tube_sets
from ..runtime import LuenbergerObserver, OutputFeedbackTubeController, PlanController, Source, Step, run_loop
from ..sets import Box, Polytope
from ..systems import LTISystem

__all__ = ["CatchDesign", "design_catch", "catch_declaration", "state_set", "BallPredictor", "RelativeVelocityPlant",
           "CatchTask", "CatchController", "SwingUpPlan", "catch_rollout", "RolloutOutcome", "author_initial_state",
           "CatchCase", "CatchCampaign", "swingup_perturbation", "swingup_rollout", "BallTrace", "relative_position", "rest_offset", "author_e_tr",
           "VARIANTS", "CUP_POINTS", "box_bounds",
           "DT", "T", "K_GAIN", "L_GAIN", "Q", "R", "U_MAX", "AUTHOR_E_TR", "DECELERATION", "GRAVITY"]

DT, T = 0.01, 25  # §9.3.1, §9.4.2
GRAVITY = 9.81
#: gains and weights open in the text: the author's simulation's (LRC.py); (9.18) gives Q, R, U
K_GAIN = -29.65 * np.eye(2)
L_GAIN = np.diag([0.25, 0.267])
Q, R, U_MAX = 500.0 * np.eye(2), 0.4 * np.eye(2), 8.0
#: the author's initial-error box; the text's E_tr (§9.4.1) prints it as [-0.316, 0.349] x
#: [-0.2095, 0.2457], which reads as these magnitudes with garbled signs
AUTHOR_E_TR = Box([-0.3492, -0.2457], [-0.3158, -0.2095])
DECELERATION = 3.0  # m/s² per axis, "soft" variant after T: the lips hold ≈ 5.6 m/s² laterally
APPROACH_TIME = 0.03  # s, the "soft" variant's relative approach time constant after T
ROLLOUT_S = 1.0  # catch start to the end of a roll-out
SUCCESS_TOL, SUCCESS_SPEED = 0.01, 0.1  # m, m/s
AUTHOR_DROP = 0.3  # m below the target site (the author's criterion)
TARGET_BELOW_CUP = 0.05  # the target site in the cup frame


#: the cup's reference point of e per variant, in the cup frame (x, z): the target site, or where
#: a caught ball's centre rests (the MJCF's REST_OFFSET below the cup body)
CUP_POINTS = {"text": (0.0, -TARGET_BELOW_CUP), "soft": (0.0, -0.0277)}
VARIANTS = tuple(CUP_POINTS)
#: e of the author's initial-error box is measured from the target site
_AUTHOR_POINT = CUP_POINTS["text"]


def _point(variant: str) -> np.ndarray:
    if variant not in CUP_POINTS:
        raise InvalidArgumentError(f"variant {variant!r} unknown; valid: {', '.join(CUP_POINTS)}")
    return np.asarray(CUP_POINTS[variant], float)


def relative_position(cup_ball, variant: str = "text") -> np.ndarray:
    """e of (9.4): the variant's cup point minus the ball centre."""
    return cup_ball.relative_position() + _point(variant)


def rest_offset(variant: str = "text") -> np.ndarray:
    """e with the ball at rest on the lips."""
    from ..plants.cup_ball import REST_OFFSET

    return REST_OFFSET + _point(variant)


def author_e_tr(variant: str = "text") -> Polytope:
    """The author's initial-error box in the variant's coordinates."""
    return AUTHOR_E_TR.translate(_point(variant) - np.asarray(_AUTHOR_POINT))


def box_bounds(P: Polytope) -> tuple:
    """(lower, upper) of P's bounding box as tuples of floats (hashable, picklable: campaign cases)."""
    return tuple(tuple(float(v) for v in side) for side in P.bounds())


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

    @property
    def feasible(self) -> bool:
        """Ē(n), Ū(n) non-empty and (9.14) has a point: else every roll-out starts with (P2)."""
        return self.sets.feasible and self.e0_hat is not None

    def summary(self) -> dict:
        """Plain-JSON half-widths of the sets."""
        half = lambda P: (np.subtract(*P.bounds()[::-1]) / 2).tolist() if not P.is_empty else None  # noqa: E731
        return {"V_hat": [side.tolist() for side in self.V_hat.bounds()],
                "R_est_half_width": half(self.sets.R_est), "R_con_half_width": half(self.sets.R_con),
                "E_bar_half_width": half(self.sets.E_bar), "U_bar_half_width": half(self.sets.U_bar),
                "e0_hat": None if self.e0_hat is None else self.e0_hat.tolist(), "feasible": self.feasible}


def design_catch(V_hat: Polytope, E_tr: Polytope | None = None, W=None, variant: str = "text") -> CatchDesign:
    """The catch's sets for noise support V̂(n) and initial-error set E_tr (in the variant's
    coordinates; default the author's box)."""
    E_tr = author_e_tr(variant) if E_tr is None else E_tr
    sys_ = system()
    E, U = state_set(E_tr), Box(-U_MAX * np.ones(2), U_MAX * np.ones(2))
    sets = output_feedback_tube_sets(sys_, K_GAIN, L_GAIN, E, U, V_hat, W)
    try:
        e0 = initial_estimate(sets.R_est, E_tr)
    except EmptySetError:
        e0 = None
    return CatchDesign(V_hat, E_tr, E, U, sets, e0, variant)


def catch_declaration(design: CatchDesign):
    """(9.12) for the whole task, declared once (the offsets of any V̂(n) are its parameters)."""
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
    what the servo and the ball's contacts leave over is the model uncertainty w of (9.4a)."""

    nx = 2

    def __init__(self, servo, predictor: BallPredictor, t0: float = 0.0, variant: str = "text"):
        self.servo, self.cup_ball, self.predictor, self.variant = servo, servo.plant, predictor, variant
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
        self.last_command = np.asarray(u, float) + self.predictor.mean_velocity(self.time, self.dt)
        self.servo.advance(self.last_command)
        self.time += self.dt
        return self.state()


class CatchTask:
    """The catch's Task: y_t = e_t + v_t from the camera, and what the roll-out records.

    The camera sees the ball (the cup's position is known, Assumption 9.1); a stale frame is
    brought to the present with the predicted free-fall displacement since it was recorded (its
    time stamp is known). Records per step the true e, the noise y - e, the ball and target
    heights, and the relative velocity; ``done`` after ``steps`` steps."""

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
        if self.variant == "text":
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


@dataclass(frozen=True)
class SwingUpPlan:
    """The swing-up of (9.3): planned inputs u (N x 2), states x (N+1 x 6), TVLQR gains, bounds."""

    u: np.ndarray
    x: np.ndarray
    gains: list
    u_bounds: tuple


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

    def to_dict(self) -> dict:
        """Plain fields (picklable, JSON-able)."""
        return dict(self.__dict__)


class BallTrace:
    """The roll-out's Task: measures the true state and records the ball's position at each step."""

    def __init__(self, cup_ball):
        self.cup_ball, self.balls = cup_ball, []

    def measure(self, plant, k):
        """The true state; the ball's position is recorded."""
        self.balls.append(self.cup_ball.ball_position())
        return plant.state()

    def done(self, k, x):
        """A swing-up runs its whole plan."""
        return False

    def success(self, result):
        """The plan ran to its end."""
        return not result.stopped_early


def swingup_rollout(plant, x0, F, gain: float = 1.0, feedback=None, plan=None, u_bounds=None):
    """A swing-up on the MuJoCo cup-and-ball: apply F (N x 2) from x0 through the runtime loop, each input held over one control period
    (DT / plant.dt physics steps); with ``feedback`` (gains K_i) u_i = F_i + K_i (x_i - plan_i).
    Returns the states (N+1, 6), the relative position at N and the ball positions along the way."""
    from ..plants.cup_ball import CommandGain

    task = BallTrace(plant)
    res = run_loop(PlanController(F, plan, feedback, u_bounds), CommandGain(plant, gain), len(F), DT, x0=x0,
                   task=task)
    if not res.success:
        raise PlantError(f"the roll-out stopped early: {res.stop_reason}")
    return res.x, plant.relative_position(), np.array(task.balls + [plant.ball_position()])


def author_initial_state(rng) -> tuple[np.ndarray, np.ndarray]:
    """The author's post-swing-up start: the ball's offset from the cup's point x ~ U[0.3158, 0.3492],
    z ~ U[0.2095, 0.2457] m and velocity ẋ ~ U[-1.4, -0.5], ż ~ U[0.5, 1.4] m/s, the cup at rest.
    Returns the MuJoCo joints (qpos 4, qvel 4) relative to the MJCF's home positions."""
    from ..plants.cup_ball import _BALL_HOME, _CUP_HOME

    offset = np.array([rng.uniform(0.3158, 0.3492), rng.uniform(0.2095, 0.2457)])  # from the cup's point
    v = np.array([rng.uniform(-1.4, -0.5), rng.uniform(0.5, 1.4)])
    qpos = np.r_[0.0, 0.0, _CUP_HOME + np.asarray(_AUTHOR_POINT) + offset - _BALL_HOME]
    return qpos, np.r_[0.0, 0.0, v]


def catch_rollout(cup_ball, camera, solver, design: CatchDesign, *, swingup=None,
                  swingup_x0=None, swingup_gain: float = 1.0, initial=None, record: bool = False) -> RolloutOutcome:
    """One roll-out (see the module docstring) on ``cup_ball`` (a force-actuated CupBallPlant),
    in the variant of ``design``.

    swingup: a ``SwingUpPlan`` run from ``swingup_x0`` with command gain ``swingup_gain`` first
    (end to end); else ``initial`` = (qpos, qvel) from ``author_initial_state``, with the string
    slack-free (its limit switched off: the author's offsets exceed its 0.43 m). ``record``: keep
    the roll-out's e, y, ê and u in ``trace``."""
    from ..plants.cup_ball import CommandGain, CupVelocityServo

    if swingup is not None:
        cup_ball.model.tendon_limited[:] = 1
        run = run_loop(PlanController(swingup.u, swingup.x, swingup.gains, swingup.u_bounds),
                       CommandGain(cup_ball, swingup_gain), len(swingup.u), DT, x0=swingup_x0)
        if run.stopped_early:
            return _failed(run.stop_reason, True)
    else:
        qpos, qvel = initial
        cup_ball.model.tendon_limited[:] = 0
        cup_ball.reset_joints(np.r_[qpos, qvel])
    variant = design.variant
    e0 = relative_position(cup_ball, variant)
    predictor = BallPredictor(cup_ball.joint_state()[6:8])
    plant = RelativeVelocityPlant(CupVelocityServo(cup_ball), predictor, variant=variant)
    steps = int(round(ROLLOUT_S / DT))
    camera.reset()
    task = CatchTask(camera, plant, steps)
    tube = OutputFeedbackTubeController(solver, design.sets, T=T, K=K_GAIN, U=design.U)
    controller = CatchController(tube, plant, variant)
    e0_hat = design.e0_hat if design.e0_hat is not None else np.zeros(2)
    observer = LuenbergerObserver(system(), L_GAIN, x0_hat=e0_hat, form="prediction")
    res = run_loop(controller, plant, steps, DT, task=task, observer=observer)
    E = np.array(task.e)
    # Def. 9.1: e_t ∉ E for some t <= T; (P1)/(P2): (9.12) infeasible at some step, or no design
    trial_failure = bool(np.any(~design.E.contains(E[:T + 1], tol=1e-9)) or tube.faults or not design.feasible)
    v_rel = _relative_velocity(cup_ball)
    e_end = relative_position(cup_ball, variant)
    ok = bool(not res.stopped_early and np.all(np.abs(e_end - rest_offset(variant)) <= SUCCESS_TOL)
              and np.linalg.norm(v_rel) <= SUCCESS_SPEED)
    drop = np.array(task.target_z) - np.array(task.ball_z)
    author_ok = bool(not res.stopped_early and np.all(drop <= AUTHOR_DROP))
    lat = [s.latency_s for s in controller.tube_steps if s.solution is not None]
    impact = _impact_velocity_z(task.contact, res.u)
    trace = None
    if record:
        trace = {"e": E.tolist(), "y": (E + np.array(task.noise)).tolist(),
                 "e_hat": [] if res.estimates is None else res.estimates.tolist(), "u": res.u.tolist()}
    return RolloutOutcome(ok, author_ok, trial_failure, len(tube.faults), e0.tolist(), e_end.tolist(), impact, lat,
                          [f"{f.step}:{f.kind}" for f in tube.faults], swingup is not None,
                          res.stop_reason if res.stopped_early else "", trace)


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


@dataclass(frozen=True)
class CatchCase:
    """One cell of a campaign: the noise support V̂(n) (lower, upper), the initial-error set
    E_tr (lower, upper) in the variant's coordinates, the start ("end_to_end" or "post_swingup")
    and the variant ("text" or "soft")."""

    n: int
    V_hat: tuple
    E_tr: tuple
    start: str
    variant: str


@dataclass(frozen=True)
class CatchCampaign:
    """A picklable ``run_campaign`` task over ``cases``: seed = case index * STRIDE + roll-out r.

    Each worker process builds its plant, loads the one compiled (9.12) from ``codegen_dir``
    (declared from ``reference`` = (V̂, E_tr) bounds, the same in every process) and caches the
    designs. Roll-out r of every case draws the same initial state, swing-up perturbation and
    camera noise (common random numbers: cases differ only in what they are meant to compare)."""

    cases: tuple
    reference: tuple
    codegen_dir: str
    sigma: tuple
    seed: int
    swingup: SwingUpPlan | None = None
    x_init: tuple = ()
    record: int = 0  # roll-outs r < record keep their trace

    STRIDE = 100_000

    def __call__(self, seed: int) -> dict:
        from ..plants import Camera
        from ..plants.cup_ball import CupBallPlant

        c, r = divmod(int(seed), self.STRIDE)
        case = self.cases[c]
        cache = worker_cache("kendama", self.codegen_dir, self.reference, self.seed)
        if "solver" not in cache:
            from ..codegen import compile_solver

            ref = design_catch(Box(*self.reference[0]), Box(*self.reference[1]))
            cache["solver"] = compile_solver(catch_declaration(ref), self.codegen_dir)
            cache["plant"] = CupBallPlant("force")
        design = cache.get(("design", c))
        if design is None:
            design = cache[("design", c)] = design_catch(Box(*case.V_hat), Box(*case.E_tr), variant=case.variant)
        rng = np.random.default_rng([self.seed, r])
        camera = Camera(np.asarray(self.sigma), seed=int(rng.integers(2 ** 31)))
        kwargs = {"record": r < self.record}
        if case.start == "end_to_end":
            if self.swingup is None:
                raise InvalidArgumentError("an end-to-end case needs the swing-up plan")
            dx0, gain = swingup_perturbation(rng)
            kwargs.update(swingup=self.swingup, swingup_x0=np.asarray(self.x_init) + dx0, swingup_gain=gain)
        else:
            kwargs["initial"] = author_initial_state(rng)
        out = catch_rollout(cache["plant"], camera, cache["solver"], design, **kwargs)
        return out.to_dict()


def swingup_perturbation(rng) -> tuple[np.ndarray, float]:
    """E22's perturbation of a swing-up: φ_0 ~ U(±0.05 rad), φ̇_0 ~ U(±0.1 rad/s), anchor ~ U(±2 mm),
    command gain ~ U(1 ± 0.02)."""
    dx0 = np.array([rng.uniform(-0.002, 0.002), rng.uniform(-0.002, 0.002), rng.uniform(-0.05, 0.05), 0.0, 0.0,
                    rng.uniform(-0.1, 0.1)])
    return dx0, float(rng.uniform(0.98, 1.02))
