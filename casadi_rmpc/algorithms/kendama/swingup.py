"""The swing-up phase of a roll-out (§9.2): the IPOPT plan of (9.3) with its TVLQR feedback run as
a ``run_loop`` on the MuJoCo cup-and-ball until the string goes slack, and E22's perturbations."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import PlantError
from ...runtime import PlanController, run_loop
from .catch import DT

__all__ = ["SwingUpPlan", "BallTrace", "swingup_rollout", "swingup_perturbation"]


@dataclass(frozen=True)
class SwingUpPlan:
    """The swing-up of (9.3): planned inputs u (N x 2), states x (N+1 x 6), TVLQR gains, bounds."""

    u: np.ndarray
    x: np.ndarray
    gains: list
    u_bounds: tuple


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

    def outcome(self, result) -> list:
        """The ball's positions at the measurements."""
        return list(self.balls)

    def success(self, result):
        """The plan ran to its end."""
        return not result.stopped_early


def swingup_rollout(plant, x0, F, gain: float = 1.0, feedback=None, plan=None, u_bounds=None):
    """A swing-up on the MuJoCo cup-and-ball: apply F (N x 2) from x0 through the runtime loop, each input held over one control period
    (DT / plant.dt physics steps); with ``feedback`` (gains K_i) u_i = F_i + K_i (x_i - plan_i).
    Returns the states (N+1, 6), the relative position at N and the ball positions along the way."""
    from ...plants.cup_ball import CommandGain

    task = BallTrace(plant)
    res = run_loop(PlanController(F, plan, feedback, u_bounds), CommandGain(plant, gain), len(F), DT, x0=x0,
                   task=task)
    if not res.success:
        raise PlantError(f"the roll-out stopped early: {res.stop_reason}")
    return res.x, plant.relative_position(), np.array(res.outcome + [plant.ball_position()])


def swingup_perturbation(rng) -> tuple[np.ndarray, float]:
    """E22's perturbation of a swing-up: φ_0 ~ U(±0.05 rad), φ̇_0 ~ U(±0.1 rad/s), anchor ~ U(±2 mm),
    command gain ~ U(1 ± 0.02)."""
    dx0 = np.array([rng.uniform(-0.002, 0.002), rng.uniform(-0.002, 0.002), rng.uniform(-0.05, 0.05), 0.0, 0.0,
                    rng.uniform(-0.1, 0.1)])
    return dx0, float(rng.uniform(0.98, 1.02))
