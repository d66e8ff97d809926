"""A controller that learns between steps: measure, update the learned set, re-parameterize, solve.

``AdaptiveController(controller, learner, parameters)`` wraps an ``MPCController`` (or anything
with ``set_params`` and ``__call__``). At every call after the first it hands the learner the last
transition (x_{t-1}, u_{t-1}, x_t), then asks ``parameters(learner)`` for the solve's parameters,
then calls the controller. The learner is anything with ``update(x, u, x_next)``: the parameter
sets of Ch. 6, for example (Algorithm 4, lines 3-5). The solver is never rebuilt; a learner whose
shape changes (the text's growing sets) goes through ``rebuild`` instead, which is counted.

The learning and the solve are timed separately (``update_times_s``, the step's latency).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..errors import InvalidArgumentError
from .protocols import Step

__all__ = ["AdaptiveController"]


class AdaptiveController:
    """Learner + controller, one closed-loop step at a time.

    ``parameters(learner) -> dict`` gives the controller's solve parameters from the learner's
    current state. ``rebuild(learner) -> controller`` (optional) is called instead when
    ``needs_rebuild(learner)`` says the declared structure no longer fits (counted in
    ``rebuilds``)."""

    def __init__(self, controller, learner, parameters, rebuild=None, needs_rebuild=None):
        if not callable(getattr(learner, "update", None)):
            raise InvalidArgumentError(f"learner must have update(x, u, x_next); got {type(learner).__name__}")
        if not callable(parameters):
            raise InvalidArgumentError("parameters must be a callable learner -> dict")
        if (rebuild is None) != (needs_rebuild is None):
            raise InvalidArgumentError("rebuild and needs_rebuild go together")
        self.controller, self.learner = controller, learner
        self.parameters, self.rebuild, self.needs_rebuild = parameters, rebuild, needs_rebuild
        self.rebuilds = 0
        self.update_times_s: list[float] = []
        self._last = None  # (x, u) of the previous step

    def reset(self) -> None:
        """A new run: forget the last transition (the learner keeps what it learned)."""
        self._last = None
        if callable(getattr(self.controller, "reset", None)):
            self.controller.reset()

    def __call__(self, x, deadline_s: float | None = None) -> Step:
        """One step; the Step's latency is the whole step (learning, parameters and solve), its
        ``detail`` splits it into ``update_s``, ``parameters_s`` and ``solve_s``."""
        t0 = time.perf_counter()
        x = np.asarray(x, float)
        update_s = 0.0
        if self._last is not None and np.all(np.isfinite(x)):
            self.learner.update(self._last[0], self._last[1], x)
            update_s = time.perf_counter() - t0
            self.update_times_s.append(update_s)
        if self.needs_rebuild is not None and self.needs_rebuild(self.learner):
            self.controller = self.rebuild(self.learner)
            self.rebuilds += 1
        t1 = time.perf_counter()
        params = self.parameters(self.learner)
        t2 = time.perf_counter()
        remaining = None if deadline_s is None else deadline_s - (t2 - t0)
        self.controller.set_params(**params)
        step = self.controller(x, remaining)
        self._last = (x, np.asarray(step.u, float))
        detail = {**step.detail, "update_s": update_s, "parameters_s": t2 - t1, "solve_s": step.latency_s}
        return dataclasses.replace(step, latency_s=time.perf_counter() - t0, detail=detail)
