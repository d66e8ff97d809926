"""The contracts of the closed loop: what a Plant, Controller, Observer, Task and fallback are.

``run_loop`` (``casadi_rmpc.runtime.loop``) is the only loop; it talks to its parts only through
these protocols, so a linear simulator, a MuJoCo model, a state-feedback QP, an output-feedback
tube MPC with an observer, and an episode with its own success criterion all fit the same loop.
Structural typing (``typing.Protocol``): nothing needs to inherit from them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Plant", "Controller", "Observer", "Task", "FallbackPolicy", "Source", "Fault", "Step"]


@runtime_checkable
class Plant(Protocol):
    """A simulated system. ``dt`` is its integration step in seconds (None: a discrete-time model
    that takes one step per control step); ``nx`` its state dimension."""

    dt: float | None
    nx: int

    def reset(self, x0) -> np.ndarray:
        """Set the state to ``x0`` and return it."""

    def state(self) -> np.ndarray:
        """The true state (what a Task measures from)."""

    def step(self, u) -> np.ndarray:
        """Advance one plant step under input ``u``; raise ``PlantError`` if the simulation fails."""


@runtime_checkable
class Controller(Protocol):
    """Maps a measurement (or an estimate) to a Step: the input and where it came from."""

    def __call__(self, y, deadline_s: float | None = None) -> "Step":
        """The input for measurement ``y``; ``deadline_s`` is the real-time budget of this step."""


@runtime_checkable
class Observer(Protocol):
    """Turns measurements into the state estimate the controller sees (output feedback)."""

    def reset(self, y0) -> np.ndarray:
        """Initialize from the first measurement; return the first estimate."""

    def update(self, y, u_prev) -> np.ndarray:
        """The estimate after measurement ``y``, given the input applied before it."""


@runtime_checkable
class Task(Protocol):
    """An episode: how the plant is measured, when the episode ends and whether it succeeded.

    Two optional hooks (not part of the structural check) let an episode keep its own record:
    ``after_step(k, x, step)`` after every plant step (x the new true state, step the Step
    applied; the return value goes to ``LoopResult.records``) and ``outcome(result)`` once at the
    end (to ``LoopResult.outcome``, computed before ``success``, which may read it)."""

    def measure(self, plant: Plant, k: int) -> np.ndarray:
        """The measurement at control step ``k`` (need not be the true state: noise, outputs)."""

    def done(self, k: int, x: np.ndarray) -> bool:
        """True when the episode is over after step ``k`` with true state ``x``."""

    def success(self, result) -> bool:
        """Whether the finished run (a LoopResult) achieved the task."""


@runtime_checkable
class FallbackPolicy(Protocol):
    """What a controller applies when its solver gives no certified input."""

    def observe(self, solution, step: int) -> None:
        """Called with every optimal Solution (e.g. to remember its plan)."""

    def __call__(self, x, step: int) -> tuple[np.ndarray, str]:
        """(input, description of the action) for state ``x`` at control step ``step``."""


class Source(str, Enum):
    """Who decided a step's input."""

    SOLVER = "solver"      # a solver's optimal (or, without fallback, failed) answer
    FALLBACK = "fallback"  # the injected fallback policy, after a fault
    BACKUP = "backup"      # a formulation's own backup policy (Algorithm 1's (4.15))
    ROLLOUT = "rollout"    # Ch. 3's roll-out policy (3.25), no solve
    TERMINAL = "terminal"  # the terminal controller u = K x after a plan is used up


@dataclass(frozen=True)
class Fault:
    """A logged fault: step, kind, the action taken, a detail.

    kind: "infeasible" | "failed" | "inaccurate" | "exception" | "nan_measurement" | "deadline" |
    "plant" | "bad_input" | "bad_proposal" (a safety filter's policy gave no finite input)."""

    step: int
    kind: str
    action: str
    detail: str = ""


@dataclass(frozen=True)
class Step:
    """One control step as the loop records it: the input, its source, the Solution if a solver
    produced it, the controller's latency, a fault if one occurred, and per-policy detail (e.g.
    the horizon N_t that was used)."""

    u: np.ndarray
    source: Source = Source.SOLVER
    solution: object = None
    latency_s: float = float("nan")
    fault: Fault | None = None
    horizon: int | None = None
    detail: dict = field(default_factory=dict)

    @property
    def status(self) -> str:
        """The solver's status for solver steps, else the source ("backup", "rollout", ...)."""
        if self.source is Source.SOLVER and self.solution is not None:
            return str(self.solution.status)
        return self.source.value
