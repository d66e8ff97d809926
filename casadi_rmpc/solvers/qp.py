"""Declaration -> CasADi ``qpsol``, built once; ``solve`` many times.

Every result carries its certificate: the primal residual is recomputed from the declaration's
own constraint function (not the solver's report), and a solve is ``optimal`` only if the solver
says so *and* that residual is below tolerance. An infeasible problem reports ``infeasible`` and
its input is NaN, never a stale or made-up value flagged as success.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sys
import tempfile
import time
from functools import cached_property

import casadi as ca
import numpy as np

from .._validate import as_probability, as_vector
from ..errors import InvalidArgumentError, NotAQPError, SolverError
from ..formulations.declaration import Declaration, ProblemKind
from .solution import Solution, Status

__all__ = ["Solution", "Status", "PackedSolver", "QPSolver", "PLUGINS", "DEFAULT_PLUGIN", "NEEDS_DEFINITE",
           "DENSE_MAX_ENTRIES", "SPARSE_PLUGIN", "SPARSE_FALLBACK", "INTERIOR_POINT_ENTRIES", "choose_plugin",
           "is_large_qp",
           "definite_cost", "plugin_options", "DAQP_PROXIMAL", "DAQP_PRIMAL_TOL", "check_declaration"]

#: DAQP's primal tolerance here (its default is 1e-6): the robust guarantees are checked against
#: the untightened constraints at 1e-9, and with the default a 12-state shrinking tube's answer
#: violated its own input row by 4.7e-7, once in 10^4 closed-loop steps (the quadrotor). The
#: real-time backend sets the same value in C.
DAQP_PRIMAL_TOL = 1e-9

#: qpsol plugins and their quiet options (casadi_rmpc.codegen lists those that can be generated).
PLUGINS = {
    "daqp": {"daqp": {"primal_tol": DAQP_PRIMAL_TOL}},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000, "polish": True}},
    # HiGHS's QP solver was seen to cycle without end on a near-infeasible DF QP: bound its
    # iterations. Not its time: CasADi keeps one HiGHS instance per solver, whose time limit
    # counts from its creation, so after a few seconds of solves every call "reached" it.
    "highs": {"highs": {"output_flag": False, "qp_iteration_limit": 20000, "simplex_iteration_limit": 1000000}},
    "qpoases": {"printLevel": "none"},
    # sparse interior point: interpreted only (CasADi cannot generate it); on the Ch. 3 QPs with
    # long horizons it is ~7x faster than daqp, which re-factorizes the dense problem every call
    "piqp": {},
}
DEFAULT_PLUGIN = "daqp"
#: dense DAQP keeps the n_g x n_z matrix A R^-1 and factors n_z x n_z: above this many entries
#: (n_z n_g) a QP goes to a sparse solver by default. The text's 2-state problems stay below it (the
#: largest, a disturbance-feedback QP at N = 10, has 3.7e5); the 4-state chain's has 5.9e6.
DENSE_MAX_ENTRIES = 1_000_000
#: the sparse default (first-order, factors the sparse KKT matrix once per solve) and its fallback
#: (a sparse interior point: robust, and it certifies infeasibility)
SPARSE_PLUGIN, SPARSE_FALLBACK = "osqp", "piqp"
#: above this many entries the interior point goes first: measured on disturbance-feedback QPs,
#: OSQP / PIQP per solve 2.4 / 3.7 ms at 4.0e5 entries, 12 / 27 ms at 5.9e6, 750 / 370 ms at 3.3e7,
#: 10 / 3.2 s at 3.9e8 (its iterations grow with the conditioning, PIQP's factorization with the size)
INTERIOR_POINT_ENTRIES = 20_000_000
DENSE_FALLBACK = "highs"
#: active-set solvers that reject a semidefinite Hessian (see ``definite_cost``)
NEEDS_DEFINITE = frozenset({"daqp", "qrqp"})

_INFEASIBLE = {
    "daqp": {"-1"},
    "osqp": {"primal infeasible", "primal infeasible inaccurate"},
    "highs": {"Infeasible", "Primal infeasible or unbounded"},
    "qpoases": {"Premature homotopy termination because QP is infeasible.",
                "QP is infeasible", "Initial QP could not be solved due to infeasibility!"},
    "piqp": {"primal infeasible"},
    "qrqp": set(),  # qrqp has no infeasibility certificate: its failures are reported as "failed"
}


#: DAQP's proximal-point settings for a declaration whose cost is only semidefinite in z
#: (``Declaration.semidefinite_cost``, e.g. a safety filter: only u_0 is weighted). ``eta_prox`` this
#: small makes the outer iterations run until the step is at round-off, and ``primal_tol`` below
#: DAQP's 1e-6 keeps them from stopping early on a degenerate plan, so the answer is the exact
#: optimum (a proposed input a feasible plan starts with comes back unchanged to ~1e-15; with the
#: default primal_tol 1 in 1000 states of the pendulum's filter moved it by 1.5e-7).
DAQP_PROXIMAL = {"eps_prox": 1e-6, "eta_prox": 1e-14, "primal_tol": 1e-9}


def plugin_options(d, plugin: str) -> dict:
    """The qpsol options of ``plugin`` for declaration ``d``: the quiet defaults of ``PLUGINS``,
    with DAQP's proximal iterations for a semidefinite cost (qrqp has none: refused)."""
    opts = dict(PLUGINS[plugin])
    if d.semidefinite_cost:
        if plugin == "daqp":
            opts["daqp"] = {**opts.get("daqp", {}), **DAQP_PROXIMAL}
        elif plugin == "qrqp":
            raise InvalidArgumentError(f"{d.name}: its cost is only semidefinite; qrqp needs a definite Hessian "
                                       "(use daqp, which iterates proximally, or highs)")
    return opts


def definite_cost(d) -> ca.SX:
    """The cost plus |x_0 - x_meas|^2 for solvers that need a definite Hessian (daqp, qrqp).

    Zero on the feasible set (x_0 = x_meas is an equality), so the optimum and the objective are
    unchanged; it makes the Hessian definite along x_0 for formulations whose cost does not
    involve x_0 (rigid tube, disturbance feedback). Declarations without an MPC interface are
    returned as they are."""
    if d.mpc is None:
        return d.f
    sv, sp = d.mpc.state_variable, d.state_slice
    return d.f + ca.sumsqr(d.z[sv.start:sv.stop] - d.p[sp.start:sp.stop])


def is_large_qp(d) -> bool:
    """Whether the QP is above the dense solvers' size (``DENSE_MAX_ENTRIES``)."""
    return d.n_z * d.n_g > DENSE_MAX_ENTRIES


def choose_plugin(d, plugin: str = "auto", fallback: str | None = "auto") -> dict:
    """The plugin and fallback for declaration ``d``, and why: "auto" takes dense DAQP (HiGHS
    re-solves) for small QPs, the sparse OSQP (PIQP re-solves) above ``DENSE_MAX_ENTRIES`` and
    PIQP (OSQP re-solves) above ``INTERIOR_POINT_ENTRIES``; a named plugin is kept, its "auto"
    fallback follows the same size rule."""
    large = is_large_qp(d)
    size = f"n_z = {d.n_z}, n_g = {d.n_g} ({d.n_z * d.n_g:.2g} entries, dense limit {DENSE_MAX_ENTRIES:.0e})"
    huge = d.n_z * d.n_g > INTERIOR_POINT_ENTRIES
    if plugin == "auto":
        plugin = (SPARSE_FALLBACK if huge else SPARSE_PLUGIN) if large else DEFAULT_PLUGIN
        reason = f"auto by size: {size}"
    else:
        reason = f"given; {size}"
    if fallback == "auto":
        fallback = (SPARSE_PLUGIN if huge else SPARSE_FALLBACK) if large else DENSE_FALLBACK
    return {"plugin": plugin, "fallback": fallback, "reason": reason, "sparse": large}


def check_declaration(declaration, kinds, who: str):
    """The declaration if it is a Declaration of one of ``kinds``, else a typed error."""
    if not isinstance(declaration, Declaration):
        raise InvalidArgumentError(f"{who} needs a Declaration; got {type(declaration).__name__}")
    if declaration.kind not in kinds:
        raise NotAQPError(f"{who} solves {'/'.join(k.value for k in kinds)} declarations; "
                          f"{declaration.name} is of kind {declaration.kind.value}")
    return declaration


class PackedSolver:
    """``solve(x, **params)``: pack the measured state and named overrides, then ``solve_packed(p)``.

    Shared by the interpreted and every compiled solver, which differ only in ``_solve_primary``.
    Each of them falls back the same way: when the primary answer fails its certificate
    ("inaccurate" or "failed") and ``fallback`` names a plugin, that interpreted plugin re-solves
    the same problem (built once, on first need) and its answer is returned.
    """

    def __init__(self, declaration: Declaration, *, residual_tol: float = 1e-6, fallback: str | None = None):
        """The set-up every solver of a Declaration shares: its bounds over z and g in one array
        (the residual check is two reductions), its default parameters, its affine output maps,
        and an unbuilt fallback. Subclasses call it first, then build their own solver."""
        d = declaration
        self.declaration = d
        self.residual_tol = as_probability(residual_tol, "residual_tol")
        self.fallback = fallback
        self._fallback_solver = None
        self.fallback_count = 0
        self.nu = d.nu if d.mpc is not None else 0
        self._applied = d.mpc.input_output if d.mpc is not None else "u0"
        self._zg = np.zeros(d.n_z + d.n_g)
        self._zg_lb = np.concatenate([d.lbz, d.lbg])
        self._zg_ub = np.concatenate([d.ubz, d.ubg])
        self._p_default = d.pack()
        self._outputs = _affine_outputs(d)

    def solve(self, x=None, **params) -> Solution:
        """Solve for measured state ``x`` (MPC declarations) and named parameter overrides."""
        d = self.declaration
        if d.mpc is not None:
            x = as_vector(x, "x", d.nx)
        elif x is not None:
            raise InvalidArgumentError(f"{d.name} has no measured state; pass parameters by name")
        if params:
            p = d.pack(x, **params)
        else:
            p = self._p_default.copy()
            if x is not None:
                p[d.state_slice] = x
        return self.solve_packed(p)

    def prepare_fallback(self) -> None:
        """Build the fallback solver now (compiled solvers do so at construction: a control loop
        must never build a solver inside a step)."""
        if self.fallback is not None and self._fallback_solver is None:
            self._fallback_solver = QPSolver(self.declaration, self.fallback, residual_tol=self.residual_tol,
                                             fallback=None)

    def solve_packed(self, p: np.ndarray) -> Solution:
        """Solve for a packed parameter vector (see ``Declaration.pack``)."""
        sol = self._solve_primary(p)
        retry = (Status.INACCURATE, Status.FAILED)
        if self.declaration.semidefinite_cost:
            # DAQP's proximal iterations end without a dual certificate: its "infeasible" is
            # confirmed (or refuted, as seen on a safety filter at the state bound) by the fallback
            retry += (Status.INFEASIBLE,)
        if sol.status in retry and self.fallback is not None:
            self.prepare_fallback()  # the interpreted solver builds it on first need
            self.fallback_count += 1
            fb = self._fallback_solver.solve_packed(p)
            return dataclasses.replace(fb, solve_time_s=fb.solve_time_s + sol.solve_time_s)
        return sol

    def _solve_primary(self, p: np.ndarray) -> Solution:  # pragma: no cover - abstract
        raise NotImplementedError

    def _certify(self, ok: bool) -> tuple[Status | None, float]:
        """'optimal' or 'inaccurate' when the solver reports success, else None (the caller
        decides between 'infeasible' and 'failed'); the residual is max violation of
        lbz <= z <= ubz and lbg <= g <= ubg, with g as CasADi evaluates it from the declaration."""
        resid = self._primal_residual()
        if not ok or not math.isfinite(resid):
            return None, resid
        return (Status.OPTIMAL if resid <= self.residual_tol else Status.INACCURATE), resid

    def _primal_residual(self) -> float:
        """max violation of the bounds over ``_zg`` (inf if a value is not finite)."""
        zg = self._zg
        if not math.isfinite(float(zg.sum())):
            return np.inf
        return max(0.0, float((self._zg_lb - zg).max(initial=0.0)), float((zg - self._zg_ub).max(initial=0.0)))

    def _solution(self, status, p, objective, resid, elapsed, raw, solver, lam_g=None, lam_z=None,
                  iterations=-1, dual_residual=float("nan")) -> Solution:
        """A Solution whose input is NaN unless the status is 'optimal'."""
        status = Status(status)
        z = self._zg[:self._nz].copy()
        lam_g = None if lam_g is None else np.array(lam_g, float)
        lam_z = None if lam_z is None else np.array(lam_z, float)
        if status is not Status.OPTIMAL:
            return Solution._of(status, np.full(self.nu, np.nan), z, np.nan, resid, elapsed, raw, solver,
                                int(iterations), lam_g, lam_z, dual_residual)
        p = p.copy()
        u = self._outputs[self._applied](z, p) if self._applied in self._outputs else np.zeros(0)
        plan_fn = lambda: {n: f(z, p) for n, f in self._outputs.items()}  # noqa: E731
        return Solution._of(status, u, z, float(objective), resid, elapsed, raw, solver, int(iterations), lam_g, lam_z,
                            dual_residual, plan_fn)

    @cached_property
    def _nz(self) -> int:
        return self.declaration.n_z  # asks CasADi, µs: once per solver


class QPSolver(PackedSolver):
    """A CasADi qpsol built once from an LP or QP Declaration.

    ``solve(x, **params)`` packs the measured state and any named parameter overrides.

    ``plugin``: "auto" (the default) is dense DAQP for small QPs and the sparse OSQP above
    ``DENSE_MAX_ENTRIES`` (``choose_plugin``; the choice and its reason are in ``choice``).

    ``fallback``: a plugin that re-solves the same QP when the primary's answer fails its
    certificate ("inaccurate" or "failed"); "auto" is HiGHS for dense and PIQP for sparse QPs.
    Seen on daqp: it reports success on slightly infeasible QPs (Example 2.2 at x0 = 1.01:
    constraints violated by 3e-3). HiGHS certifies infeasibility. Seen on a 4-state
    disturbance-feedback QP (1778 variables): DAQP and HiGHS both failed a feasible QP that OSQP
    and PIQP solve. ``fallback=None`` reports the primary's status as it is.
    """

    def __init__(self, declaration, plugin: str = "auto", *, options: dict | None = None,
                 residual_tol: float = 1e-6, fallback: str | None = "auto"):
        d = check_declaration(declaration, (ProblemKind.LP, ProblemKind.QP), "QPSolver")
        self.choice = choose_plugin(d, plugin, fallback)
        plugin, fallback = self.choice["plugin"], self.choice["fallback"]
        for name, value in (("plugin", plugin), ("fallback", fallback)):
            if value is not None and value not in PLUGINS:
                raise InvalidArgumentError(f"{name} {value!r} is not supported; valid: {sorted(PLUGINS)}")
        opts = {"error_on_fail": False, **plugin_options(d, plugin), **(options or {})}
        super().__init__(d, residual_tol=residual_tol, fallback=fallback if fallback != plugin else None)
        self.plugin = plugin
        f = definite_cost(d) if plugin in NEEDS_DEFINITE else d.f
        try:
            self._qp = ca.qpsol(f"{d.name}_{plugin}", plugin, {"x": d.z, "p": d.p, "f": f, "g": d.g}, opts)
        except RuntimeError as exc:  # e.g. an unknown option: CasADi's message names it
            raise SolverError(f"qpsol({plugin!r}) for {d.name}: {str(exc).strip().splitlines()[-1]}") from None
        # Zero-copy calls through CasADi's buffer API: converting numpy arrays to DM costs ~50 µs
        # a call from Python, the QP itself a few µs (measured on P-2.25). Not thread-safe.
        self._buf, self._eval = self._qp.buffer()
        self._in = [d.z_init.copy(), d.pack(), d.lbz.copy(), d.ubz.copy(), d.lbg.copy(),
                    d.ubg.copy(), d.lam_z_init.copy(), d.lam_g_init.copy()]
        self._res = [self._zg[:d.n_z], np.zeros(1), self._zg[d.n_z:], np.zeros(d.n_z), np.zeros(d.n_g),
                     np.zeros(d.n_p)]
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._res):
            self._buf.set_res(i, memoryview(a))

    def _solve_primary(self, p: np.ndarray) -> Solution:
        self._in[1][:] = p
        t = time.perf_counter()
        if self.plugin in _PRINTS_TO_STDOUT:
            with _captured_stdout() as printed:
                self._eval()
        else:
            printed = None
            self._eval()
        elapsed = time.perf_counter() - t
        stats = self._buf.stats()
        raw = str(stats.get("return_status", ""))
        if printed:  # kept with the answer, not on the user's terminal
            lines = printed.decode(errors="replace").splitlines()
            raw += f" (printed {len(lines)} line(s), e.g. {lines[0][:60]!r})"
        status, resid = self._certify(bool(stats.get("success", False)))
        if status is None:
            status = Status.INFEASIBLE if raw in _INFEASIBLE.get(self.plugin, set()) else Status.FAILED
        return self._solution(status, p, self._res[1][0], resid, elapsed, raw, self.plugin,
                              lam_g=self._res[4], lam_z=self._res[3], iterations=stats.get("iter_count", -1))


#: plugins whose C code prints to stdout whatever its options say: HiGHS's QP solver printed
#: "dimension mismatch" 3830 times in one cycling solve of an LRBF QP (output_flag off)
_PRINTS_TO_STDOUT = frozenset({"highs"})


@contextlib.contextmanager
def _captured_stdout():
    """Capture what C code writes to file descriptor 1 (the bytes are yielded in a list)."""
    sys.stdout.flush()
    saved = os.dup(1)
    out = bytearray()
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 1)
        try:
            yield out
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            tmp.seek(0)
            out.extend(tmp.read())


def _affine_outputs(d):
    """Outputs are affine in (z, p) for every formulation here: evaluate them with numpy, on the
    column ranges the output depends on (the applied input of an MPC reads a few entries)."""
    maps = {}
    for name, expr in d.outputs.items():
        Jz, Jp = ca.jacobian(expr, d.z), ca.jacobian(expr, d.p)
        if not (Jz.is_constant() and Jp.is_constant()):
            f = ca.Function(name, [d.z, d.p], [expr])
            maps[name] = lambda z, p, f=f: np.asarray(f(z, p)).ravel()
            continue
        Jz, Jp = np.asarray(ca.evalf(Jz)), np.asarray(ca.evalf(Jp))
        c = np.asarray(ca.Function("c", [d.z, d.p], [expr])(np.zeros(d.n_z), np.zeros(d.n_p))).ravel()
        (sz, Jz), (sp, Jp) = _used_columns(Jz), _used_columns(Jp)
        maps[name] = lambda z, p, Jz=Jz, Jp=Jp, c=c, sz=sz, sp=sp: Jz @ z[sz] + Jp @ p[sp] + c
    return maps


def _used_columns(J: np.ndarray) -> tuple[slice, np.ndarray]:
    """The smallest range of columns holding J's nonzeros, and J on it."""
    cols = np.flatnonzero(np.any(J != 0, axis=0))
    sl = slice(int(cols[0]), int(cols[-1]) + 1) if len(cols) else slice(0, 0)
    return sl, np.ascontiguousarray(J[:, sl])
