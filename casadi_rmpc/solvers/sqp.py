"""A few-iteration SQP with a convexified Hessian for NLPs whose only constraints pin x_0: the
receding-horizon NLPs of single shooting (Ch. 10's leader (10.19)), where IPOPT spends ten
interior-point iterations on a problem of a dozen inputs.

The decision vector is z = (x_0, q) with x_0 = x_meas (the state rows) and lb <= q <= ub. Per
iteration, at q:

    min_Δ  ½ Δ' H⁺ Δ + ∇f(q)' Δ   s.t.  lb <= q + Δ <= ub,

H⁺ the Hessian of f in q with its eigenvalues clipped from below at ``curvature_floor`` (the
positive part of the curvature: a non-convex penalty such as (10.19)'s obstacle term contributes
only where it is convex, a generalized Gauss-Newton in spirit), solved exactly by a primal active
set on the box (a dozen variables: a few linear solves), then an Armijo backtracking on f. It
stops when the projected gradient is at most ``tol`` (status optimal) or after ``max_iterations``
(status inaccurate: an iterate, applied or not by the caller's choice, with the projected
gradient in ``solver_status``). ``functions``: the pair of ``sqp_functions``, f for the line
search's trials and (∇f, ∇²f) at the points it accepts (the declaration's ``cost_gradient`` and
``cost_hessian`` if declared, else AD), e.g. loaded from a compiled library
(``codegen.compile_sqp``); both are evaluated through CasADi's buffer API on fixed arrays
(``buffered.BufferedFunction``): a Python call of a Function costs about 70 µs in conversions
alone, which was a quarter of the leader's solve.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .._validate import as_vector
from ..errors import InvalidArgumentError, NotAQPError, SolverError
from ..formulations.declaration import Declaration, ProblemKind
from .buffered import BufferedFunction
from .qp import _affine_outputs
from .solution import Solution, Status

__all__ = ["ConvexSQPSolver", "sqp_functions"]


def sqp_functions(declaration: Declaration, name: str = "sqp") -> tuple[ca.Function, ca.Function]:
    """The SQP's two functions of ``declaration``: ``{name}_f`` (z, p) -> f, for the line search's
    trials, and ``{name}_gH`` (z, p) -> (∇f, ∇²f) dense, for the points it accepts (its declared
    ``cost_gradient`` and ``cost_hessian`` when it has them, else AD of f). Split so that a trial
    evaluates f alone and an accepted point its derivatives alone."""
    d = declaration
    H = d.cost_hessian if d.cost_hessian is not None else ca.hessian(d.f, d.z)[0]
    g = d.cost_gradient if d.cost_gradient is not None else ca.gradient(d.f, d.z)
    return (ca.Function(f"{name}_f", [d.z, d.p], [d.f], ["z", "p"], ["f"]),
            ca.Function(f"{name}_gH", [d.z, d.p], [ca.densify(g), ca.densify(H)], ["z", "p"], ["g", "H"]))


def _box_qp(H, g, lo, hi, max_sweeps: int = 50):
    """min ½ Δ'HΔ + g'Δ s.t. lo <= Δ <= hi for H positive definite: a primal active set. A pinned
    variable sits exactly on its bound (it is set by the clip), so the bound test is an equality."""
    # start with the variables that sit on a bound (Δ = 0 there) and are pushed out of the box
    # pinned: in a receding horizon the active bounds mostly stay, and each sweep frees or pins one
    free = ~(((lo == 0) & (g > 0)) | ((hi == 0) & (g < 0)))
    delta = np.zeros(len(g))
    for _ in range(max_sweeps):
        fi, fx = np.flatnonzero(free), np.flatnonzero(~free)
        step = delta.copy()
        if fi.size:
            rhs = -g[fi]
            if fx.size:
                rhs -= H[fi[:, None], fx] @ delta[fx]
            step[fi] = np.linalg.solve(H[fi[:, None], fi], rhs)
        out = free & ((step < lo - 1e-12) | (step > hi + 1e-12))
        if out.any():  # a free variable left its box: pin it and solve again
            delta = np.minimum(np.maximum(step, lo), hi)
            free &= ~out
            continue
        delta = step
        if not fx.size:
            return delta
        grad = H[fx] @ delta + g[fx]  # multipliers of the pinned ones: release one with the wrong sign
        wrong = ((delta[fx] == lo[fx]) & (grad < -1e-12)) | ((delta[fx] == hi[fx]) & (grad > 1e-12))
        if not wrong.any():
            return delta
        free[fx[np.argmax(np.where(wrong, np.abs(grad), -1))]] = True
    return delta


class ConvexSQPSolver:
    """The SQP of the module docstring for an NLP declaration with an MPC interface; ``solve(x,
    **params)`` warm-starts from the previous solution (its inputs shifted by the interface's
    ``shift``) or, first, from the declaration's guess."""

    def __init__(self, declaration: Declaration, *, max_iterations: int = 4, tol: float = 1e-6,
                 curvature_floor: float = 1e-6, functions: tuple | None = None, warm_start: bool = True,
                 starts: int = 1):
        d = declaration
        if not isinstance(d, Declaration) or d.kind is not ProblemKind.NLP or d.mpc is None:
            raise InvalidArgumentError("ConvexSQPSolver needs a receding-horizon NLP declaration (OCP.to_mpc())")
        pinned = np.asarray(d.mpc.state_rows)
        if d.n_g != len(pinned):
            raise NotAQPError(f"{d.name}: ConvexSQPSolver takes NLPs whose only constraints pin x_0 (single "
                              f"shooting with input bounds); this one has {d.n_g - len(pinned)} more rows")
        self.declaration = d
        self.max_iterations, self.tol, self.floor = int(max_iterations), float(tol), float(curvature_floor)
        self.warm_start = bool(warm_start)
        if starts not in (1, 2):
            raise InvalidArgumentError(f"starts must be 1 or 2; got {starts!r}")
        self.starts = int(starts)
        self._x = np.arange(d.mpc.state_variable.start, d.mpc.state_variable.stop)
        self._q = np.setdiff1d(np.arange(d.n_z), self._x)
        self._lo, self._hi = d.lbz[self._q], d.ubz[self._q]
        if functions is not None and not (isinstance(functions, (tuple, list)) and len(functions) == 2
                                          and all(isinstance(f, ca.Function) for f in functions)):
            raise InvalidArgumentError("ConvexSQPSolver's functions are the pair of sqp_functions (f, then (∇f, ∇²f)); "
                                       f"got {type(functions).__name__}")
        value_fn, derivatives_fn = functions if functions is not None else sqp_functions(d)
        # the evaluations' fixed arrays: the point and parameters in, f, ∇f and ∇²f (column-major) out
        self._zb, self._pb = np.zeros(d.n_z), np.zeros(d.n_p)
        self._fb, self._gb, self._Hb = np.zeros(1), np.zeros(d.n_z), np.zeros(d.n_z * d.n_z)
        self._value = BufferedFunction(value_fn, [self._zb, self._pb], [self._fb])
        self._derivatives = BufferedFunction(derivatives_fn, [self._zb, self._pb], [self._gb, self._Hb])
        self._p_default = d.pack()
        self._shift = np.asarray(d.mpc.shift) if d.mpc.shift is not None else np.arange(d.n_z)
        self._outputs = _affine_outputs(d)
        self._z = None
        self.compiled = functions is not None

    def reset(self) -> None:
        """Forget the previous solution."""
        self._z = None

    def prepare_fallback(self) -> None:
        """Nothing to prepare (the solver has no second one)."""

    def _f(self, z) -> float:
        """f at z (the parameters already in place)."""
        self._zb[:] = z
        return float(self._fb[0]) if self._value() else np.inf

    def _gH(self, z) -> tuple:
        """(∇f, ∇²f) at z, copies."""
        self._zb[:] = z
        if not self._derivatives():
            raise SolverError(f"{self.declaration.name}: the SQP's derivatives failed ({self._derivatives.message})")
        n = len(z)
        return self._gb.copy(), self._Hb.reshape(n, n, order="F").copy()

    def solve(self, x, *, z_init=None, **params) -> Solution:
        """The SQP iterations at measured state ``x`` (see the module docstring), from ``z_init``
        when given (as ``NLPSolver``), else from the previous solution shifted; with ``starts`` = 2
        also from the declaration's own guess, the lower objective kept."""
        d = self.declaration
        x = as_vector(x, "x", d.nx)
        p = d.pack(**params) if params else self._p_default.copy()
        p[d.state_slice] = x
        if z_init is not None:
            z = as_vector(z_init, "z_init", d.n_z).copy()
        else:
            z = (self._z[self._shift] if (self.warm_start and self._z is not None) else d.z_init).copy()
        best = self._iterate(z, x, p)
        if self.starts > 1:
            other = self._iterate(d.z_init.copy(), x, p)
            if other[0] and (not best[0] or other[2] < best[2] - 1e-9):
                best = other[:-1] + (best[-1] + other[-1],)
        ok, z, f, pg, it, elapsed = best
        self._z = z.copy()
        u = np.asarray(self._outputs[d.mpc.input_output](z, p), float).ravel() if ok else np.full(d.nu, np.nan)
        status = Status.OPTIMAL if ok else Status.INACCURATE
        raw = f"projected gradient {pg:.2g} after {it} iteration(s)" + ("" if ok else f" (> tol {self.tol:g})")

        def plan_fn():
            return {k: fn(z, p) for k, fn in self._outputs.items()}

        return Solution(status, u, z, f, 0.0, elapsed, raw, "sqp-convexified" + ("-compiled" if self.compiled else ""),
                        iterations=it, dual_residual=pg, plan_fn=plan_fn)

    def _iterate(self, z, x, p):
        """(converged, z, f, projected gradient, iterations, seconds) from the guess ``z``."""
        z[self._x] = x
        q = np.clip(z[self._q], self._lo, self._hi)
        z[self._q] = q
        t0 = time.perf_counter()
        self._pb[:] = p
        f = self._f(z)
        g, H = self._gH(z)
        it, pg = 0, np.inf
        for it in range(1, self.max_iterations + 1):
            gq, Hq = g[self._q], H[np.ix_(self._q, self._q)]
            w, V = np.linalg.eigh(0.5 * (Hq + Hq.T))
            Hp = (V * np.maximum(w, self.floor)) @ V.T
            delta = _box_qp(Hp, gq, self._lo - q, self._hi - q)
            slope = float(gq @ delta)
            step = 1.0
            while True:  # Armijo on f: the step is a descent direction of the convexified model
                z_try = z.copy()
                z_try[self._q] = q + step * delta
                f_try = self._f(z_try)
                if f_try <= f + 1e-4 * step * slope or step < 1e-4:
                    break
                step *= 0.5
            z, q, f = z_try, z_try[self._q], f_try
            g, H = self._gH(z)
            pg = float(np.max(np.abs(np.clip(q - g[self._q], self._lo, self._hi) - q))) if len(q) else 0.0
            if pg <= self.tol:
                break
        return pg <= self.tol, z, f, pg, it, time.perf_counter() - t0
