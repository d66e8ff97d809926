"""Stochastic MPC in the loop: the nominal state z a controller carries between steps.

``StochasticMPCController(solver, tightening, variant)`` runs ``formulations.stochastic_mpc``:

* ``"indirect_feedback"`` (Hewing, Wabersich & Zeilinger 2020): z_0 = x_0, then always the
  previous prediction z_1; the tightening window moves with time (the error has run since t = 0);
* ``"recovery_initialization"`` (Hewing & Zeilinger 2018): z = x (the error restarts, the window
  from 0) when that is feasible, else the previous prediction with the window continuing.

Each Step's detail says which nominal state was used (``reset``) and the time index of its window.
"""

from __future__ import annotations

import numpy as np

from ..errors import DimensionError, InvalidArgumentError
from ..sets.probabilistic import PRSTightening
from .controllers import MPCController
from .protocols import Step

__all__ = ["StochasticMPCController", "SMPC_VARIANTS"]

SMPC_VARIANTS = ("indirect_feedback", "recovery_initialization")


class StochasticMPCController:
    """A stochastic MPC over ``solver`` with ``tightening`` (a ``sets.PRSTightening``)."""

    def __init__(self, solver, tightening, variant: str = "indirect_feedback", fallback=None, **params):
        d = getattr(solver, "declaration", None)
        m = getattr(d, "mpc", None)
        if m is None or m.nominal_parameter is None or m.model is None or m.gain is None or m.horizon is None:
            raise InvalidArgumentError("StochasticMPCController needs a solver of formulations.stochastic_mpc (a "
                                       "declaration whose MPC interface has a nominal parameter, model, gain and horizon)")
        if variant not in SMPC_VARIANTS:
            raise InvalidArgumentError(f"variant {variant!r} unknown; valid: {SMPC_VARIANTS}")
        if not isinstance(tightening, PRSTightening):
            raise InvalidArgumentError(f"tightening must be a sets.PRSTightening (prs_tightening); got "
                                       f"{type(tightening).__name__}")
        self.declaration, self.tightening, self.variant = d, tightening, variant
        self.N = int(m.horizon)
        need = {"state_tightening": tightening.state.shape[1], "input_tightening": tightening.input.shape[1]}
        for name, rows in need.items():
            size = d.parameters[name][0].stop - d.parameters[name][0].start
            if size != self.N * rows:
                raise DimensionError(f"the tightening has {rows} rows per stage for {name!r}; the declaration's "
                                     f"N = {self.N} stages hold {size} values: build both from the same X and U")
        if len(tightening.state) < self.N:
            raise InvalidArgumentError(f"the tightening covers times 0..{len(tightening.state) - 1}; the first solve "
                                       f"alone needs 0..{self.N - 1}: prs_tightening(..., T=the run's steps + N - 1)")
        self.K = m.gain
        self.A, self.B = m.model  # z's model
        self._nominal = m.nominal_parameter
        self.params = params  # e.g. the cost's x_ref, u_ref: passed at every solve
        self.inner = MPCController(solver, fallback=fallback)
        self.reset()

    def reset(self) -> None:
        """A new run: no nominal state yet (the first measurement becomes z), time 0."""
        self.z, self.t, self.resets = None, 0, 0
        self.inner.reset()

    def _solve(self, x, z, t, deadline_s):
        self.inner.set_params(**{self._nominal: z}, **self.tightening.window(t, self.N), **self.params)
        return self.inner(x, deadline_s)

    def __call__(self, x, deadline_s: float | None = None) -> Step:
        x = np.asarray(x, float)
        reset = self.z is None or self.variant == "recovery_initialization"
        if reset:
            step, z, t = self._solve(x, x, 0, deadline_s), x, 0
            if not step.solution or not step.solution.success:
                reset = False
        if not reset:
            if self.z is None:  # the first step could not start from x: nothing to recover with
                return step
            z, t = self.z, self.t
            step = self._solve(x, z, t, deadline_s)
        self.resets += int(reset)
        if np.all(np.isfinite(step.u)):
            v0 = np.asarray(step.u, float) - self.K @ (x - z)
            self.z = self.A @ z + self.B @ v0
            self.t = t + 1
        return Step(step.u, step.source, step.solution, step.latency_s, step.fault, step.horizon,
                    {**step.detail, "reset": bool(reset), "window_start": int(t)})
