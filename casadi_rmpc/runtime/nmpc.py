"""Receding-horizon NMPC in the loop: ``NMPCController`` and its plan fallback.

``NMPCController(solver, ...)`` runs the declaration of ``OCP.to_mpc()`` with any of its solvers:

* an ``NLPSolver`` or a compiled NLP (IPOPT, FATROP, sqpmethod): every sample is solved from the
  previous solution shifted one stage (``MPCInterface.shift``) as the primal guess, the first one
  (or the first after a failure) from every predicted state held at the measurement (``hold_guess``);
* an ``RTISolver`` (SQP real-time iteration): the call does the feedback phase only (the QP with
  the new measurement; ``iterations`` > 1 adds full SQP steps when time allows), then the
  preparation of the next sample runs at once, after the input is known, as it would in the idle
  time before the next measurement. ``Step.latency_s`` is the feedback time (what delays the
  input); ``Step.detail`` holds ``preparation_s`` and (``kkt=True``) the NLP's KKT residual
  after the step, both computed after the input is known. With ``kkt=True`` the status is
  earned: a sample whose residual is above the solver's ``kkt_tol`` is ``inaccurate`` and a
  Fault ("inaccurate", the residual in its detail), while its input, the RTI's iterate, stays
  applied; a non-smooth cost shows as every sample inaccurate, a swing-up as its transients.

It has ``MPCController``'s contract (a NaN measurement, a solver exception, a failed or late
solve: a logged Fault and the fallback). The default fallback is ``InputPlanFallback``: the last
optimal plan's inputs, shifted by the samples since it was computed, then its last input.
``previous_input``: the name of a parameter that receives, at every step, the input applied at
the step before (zero after ``reset``): the u_{-1} of an input-rate penalty (``multistage_mpc``'s
``u_prev``). ``steps_per_stage``: control samples per OCP stage (e.g. 5 for a 100 Hz loop on 50 ms stages):
the guess is shifted one stage every that many samples.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .._validate import as_positive_int, as_vector
from ..errors import DimensionError, InvalidArgumentError, SolverError
from ..trajopt.rti import RTISolver
from .controllers import MPCController
from .protocols import Fault, Source

__all__ = ["NMPCController", "InputPlanFallback", "hold_guess", "state_indices"]


def _pair(u_bounds):
    try:
        lo, hi = u_bounds
    except (TypeError, ValueError):
        raise InvalidArgumentError("u_bounds must be a pair (lower, upper)") from None
    return lo, hi


def _bound(value, name: str, nu: int) -> np.ndarray:
    """A scalar (for every input) or nu values."""
    v = np.atleast_1d(np.asarray(value, float))
    if v.ndim != 1 or v.size not in (1, nu):
        raise DimensionError(f"{name} has {v.size} values; the declaration has nu = {nu} inputs (or give one "
                             "value for all)")
    return as_vector(np.broadcast_to(v, (nu,)), name, nu, allow_inf=True)


class InputPlanFallback:
    """The previous optimal plan u_{0..N-1} (output ``"u"``), shifted by the samples since it
    was computed (``steps_per_stage`` samples per stage), then its last input; clipped to
    ``u_bounds``; zero before any plan."""

    def __init__(self, nu: int, u_bounds=None, steps_per_stage: int = 1, output: str = "u"):
        self.nu = as_positive_int(nu, "nu")
        lo, hi = (-np.inf, np.inf) if u_bounds is None else _pair(u_bounds)
        self.u_lo, self.u_hi = (_bound(v, f"u_bounds[{i}]", self.nu) for i, v in enumerate((lo, hi)))
        if np.any(self.u_lo > self.u_hi):
            raise InvalidArgumentError(f"u_bounds: lower {self.u_lo.tolist()} above upper {self.u_hi.tolist()}")
        self.steps_per_stage = as_positive_int(steps_per_stage, "steps_per_stage")
        self.output = output
        self._plan = None

    def reset(self) -> None:
        """Forget the stored plan."""
        self._plan = None

    def observe(self, solution, step: int) -> None:
        """Remember the input plan of an optimal solution."""
        u = solution.plan.get(self.output)
        if u is not None:
            self._plan = (np.asarray(u, float).reshape(-1, self.nu), step)

    def __call__(self, x, step: int) -> tuple[np.ndarray, str]:
        if self._plan is None:
            return np.clip(np.zeros(self.nu), self.u_lo, self.u_hi), "zero input (no plan yet)"
        u, t0 = self._plan
        k = min((step - t0) // self.steps_per_stage, len(u) - 1)
        return np.clip(u[k], self.u_lo, self.u_hi), f"shifted plan (stage {k})"


def state_indices(declaration) -> list[np.ndarray]:
    """Where x_0, x_1, ..., x_N sit in z, read off the MPC interface's shift (x_k <- x_{k+1})."""
    m = declaration.mpc
    idx = np.arange(m.state_variable.start, m.state_variable.stop)
    out = [idx]
    while True:
        nxt = np.asarray(m.shift)[idx]
        if np.array_equal(nxt, idx):
            return out
        out.append(nxt)
        idx = nxt


def hold_guess(declaration, x) -> np.ndarray:
    """The declaration's initial guess with every predicted state set to the measured ``x`` (a
    first guess without a previous solution: the zero states of the default guess would put the
    whole initial defect on the first shooting interval)."""
    z = declaration.z_init.copy()
    for idx in state_indices(declaration):
        z[idx] = x
    return z


class _RecedingHorizon:
    """The solver as the controller sees it: every solve warm-started from the previous one,
    shifted one stage every ``steps_per_stage`` samples."""

    def __init__(self, solver, steps_per_stage: int, iterations: int):
        self.solver = solver
        self.declaration = solver.declaration
        self.rti = isinstance(solver, RTISolver)
        self.steps_per_stage, self.iterations = steps_per_stage, iterations
        self.shift = np.asarray(self.declaration.mpc.shift)
        self.k, self._guess = 0, None

    def reset(self) -> None:
        self.k, self._guess = 0, None

    def solve(self, x, **params):
        shift = (self.k + 1) % self.steps_per_stage == 0
        self.k += 1
        if self.rti:  # the KKT check runs after the input is known (NMPCController.__call__)
            return self.solver.solve(x, iterations=self.iterations, shift=shift, certify=False, **params)
        guess = self._guess if self._guess is not None else hold_guess(self.declaration, x)
        sol = self.solver.solve(x, z_init=guess, **params)
        self._guess = (sol.z[self.shift] if shift else sol.z.copy()) if sol.success else None
        return sol


class NMPCController(MPCController):
    """A receding-horizon NMPC of ``OCP.to_mpc()`` (see the module docstring)."""

    def __init__(self, solver, fallback="plan", *, steps_per_stage: int = 1, iterations: int = 1, u_bounds=None,
                 kkt: bool = True, previous_input: str | None = None, **params):
        d = getattr(solver, "declaration", None)
        if d is None or d.mpc is None or d.mpc.shift is None:
            raise InvalidArgumentError("NMPCController needs a solver of a receding-horizon declaration "
                                       "(OCP.to_mpc())")
        steps_per_stage = as_positive_int(steps_per_stage, "steps_per_stage")
        iterations = as_positive_int(iterations, "iterations")
        if fallback == "plan":
            fallback = InputPlanFallback(d.nu, u_bounds, steps_per_stage)
        super().__init__(_RecedingHorizon(solver, steps_per_stage, iterations), fallback=fallback, **params)
        self.nmpc_solver = solver
        self.rti = isinstance(solver, RTISolver)
        self.kkt = bool(kkt)
        if previous_input is not None:
            if previous_input not in d.parameters:
                raise InvalidArgumentError(f"previous_input {previous_input!r} is not a parameter of {d.name}; "
                                           f"parameters: {sorted(d.parameters)}")
            sl = d.parameters[previous_input][0]
            if sl.stop - sl.start != d.nu:
                raise DimensionError(f"previous_input {previous_input!r} has {sl.stop - sl.start} values; nu = {d.nu}")
        self.previous_input = previous_input
        self._u_applied = np.zeros(d.nu)

    def reset(self) -> None:
        """A new run: MPCController's reset and the shifted warm start forgotten (an RTI keeps its
        linearization point: set it with ``warm_start``)."""
        super().reset()
        self.solver.reset()
        self._u_applied = np.zeros(self.nmpc_solver.declaration.nu)

    def warm_start(self, z) -> None:
        """The first guess of the next sample (e.g. a converged IPOPT solution at x_0)."""
        z = as_vector(z, "z", self.nmpc_solver.declaration.n_z)
        if self.rti:
            self.nmpc_solver.set_guess(z)
        else:
            self.solver._guess = z.copy()

    def __call__(self, x, deadline_s: float | None = None):
        if self.previous_input is not None:  # the input applied last (an input-rate penalty's u_{-1})
            self.params[self.previous_input] = self._u_applied.copy()
        step = super().__call__(x, deadline_s)
        if self.previous_input is not None and np.all(np.isfinite(step.u)):
            self._u_applied = np.asarray(step.u, float).copy()
        if self.rti:
            t = time.perf_counter()
            try:
                self.nmpc_solver.prepare(**self.params)
            except SolverError as exc:  # the next feedback prepares again and fails visibly
                step.detail["preparation_fault"] = str(exc)
                self.faults.append(Fault(self.step - 1, "exception", "preparation retried at the next sample",
                                         str(exc)))
            step.detail["preparation_s"] = time.perf_counter() - t
            if self.kkt and step.solution is not None and step.solution.success and step.source is Source.SOLVER:
                step = self._certified(step)
        return step

    def _certified(self, step):
        """The RTI's status earned after the input is known: a sample whose KKT residual is above
        the solver's ``kkt_tol`` is inaccurate and a Fault; its input, the RTI's iterate, stays
        applied (the iteration converges over samples, not within one)."""
        sol = self.nmpc_solver.certified(step.solution)
        step.detail["kkt"] = self.nmpc_solver.last_kkt
        if sol.success:
            return step
        fault = Fault(self.step - 1, "inaccurate", "applied the RTI iterate", sol.solver_status)
        self.faults.append(fault)
        return dataclasses.replace(step, solution=sol, fault=fault)
