"""A safety filter in the loop: any policy proposes, the filter's QP certifies (a Controller).

``SafetyFilterController(solver, policy)`` asks ``policy(x)`` (or ``policy(x, k)``) for an input
u_L at every step and applies the filter's answer for ``u_learn = u_L`` (``formulations.safety_filter``),
through ``MPCController`` and so with its fault contract (an injected fallback, logged faults). A
proposal that is not a finite vector of the input's size (NaN from a diverging learner, a policy
that raises) is a logged ``bad_proposal`` fault and the filter is asked for the input closest to
the terminal controller's K x instead: the certified input is never skipped. Each Step's detail
records u_L and how much the filter changed it.
"""

from __future__ import annotations

import inspect

import numpy as np

from .._validate import as_matrix
from ..errors import InvalidArgumentError
from .controllers import MPCController
from .protocols import Fault, Step

__all__ = ["SafetyFilterController"]


class SafetyFilterController:
    """The filter's ``solver`` (declared by ``formulations.safety_filter`` or
    ``trajopt.safety_filter_nlp``) around ``policy``. ``K``: the gain whose K x replaces a bad
    proposal (default the linear filter's terminal gain; a declaration without one, 0)."""

    def __init__(self, solver, policy, fallback=None, K=None):
        d = getattr(solver, "declaration", None)
        m = getattr(d, "mpc", None)
        if m is None or m.proposal_parameter is None:
            raise InvalidArgumentError("SafetyFilterController needs a safety-filter solver (formulations.safety_filter "
                                       "or trajopt.safety_filter_nlp: a declaration whose MPC interface names the "
                                       "proposal parameter)")
        if not callable(policy):
            raise InvalidArgumentError(f"policy must be callable (x -> u or (x, k) -> u); got {type(policy).__name__}")
        self.policy = policy
        self._with_step = len(inspect.signature(policy).parameters) >= 2
        self.nu = d.nu
        if K is None:
            K = m.gain if m.gain is not None else np.zeros((d.nu, d.nx))
        # checked here: a wrong K would crash the loop at the first bad proposal, the one moment the
        # filter promises a certified input (docs/safety.md)
        self.K = as_matrix(K, "K", rows=d.nu, cols=d.nx)
        self._proposal_name = m.proposal_parameter
        self.inner = MPCController(solver, fallback=fallback, **{self._proposal_name: np.zeros(self.nu)})
        self.faults: list[Fault] = []
        self.k = 0

    def reset(self) -> None:
        """A new run: the step count, the faults and the inner controller's state."""
        self.k, self.faults = 0, []
        self.inner.reset()

    def _proposal(self, x) -> tuple[np.ndarray, Fault | None]:
        try:
            u = self.policy(x, self.k) if self._with_step else self.policy(x)
            u = np.atleast_1d(np.asarray(u, float)).ravel()
            if u.shape == (self.nu,) and np.all(np.isfinite(u)):
                return u, None
            detail = f"the policy proposed {u!r}"
        except Exception as exc:  # noqa: BLE001 - a failing policy is a logged fault, the filter still acts
            detail = f"the policy raised {type(exc).__name__}: {exc}"
        substitute = self.K @ np.asarray(x, float) if np.all(np.isfinite(x)) else np.zeros(self.nu)
        fault = Fault(self.k, "bad_proposal", "filtered K x instead", detail[:200])
        self.faults.append(fault)
        return substitute, fault

    def __call__(self, x, deadline_s: float | None = None) -> Step:
        u_learn, fault = self._proposal(x)
        self.inner.set_params(**{self._proposal_name: u_learn})
        step = self.inner(x, deadline_s)
        self.k += 1
        change = float(np.max(np.abs(np.asarray(step.u, float) - u_learn))) if np.all(np.isfinite(step.u)) else None
        detail = {**step.detail, "u_learn": u_learn.tolist(), "modification": change}
        return Step(step.u, step.source, step.solution, step.latency_s, step.fault or fault, step.horizon, detail)
