"""Declaration -> CasADi ``qpsol``, built once; ``solve`` many times.

Every result carries its certificate: the primal residual is recomputed from the declaration's
own constraint function (not the solver's report), and a solve is ``optimal`` only if the solver
says so *and* that residual is below tolerance. An infeasible problem reports ``infeasible`` and
its input is NaN, never a stale or made-up value flagged as success.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .._validate import as_vector, reject_unknown
from ..errors import InvalidArgumentError

__all__ = ["Solution", "QPSolver", "PLUGINS", "DEFAULT_PLUGIN"]

#: qpsol plugins and their quiet options. The first three can be code generated.
PLUGINS = {
    "daqp": {},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000, "polish": True}},
    "highs": {"highs": {"output_flag": False}},
    "qpoases": {"printLevel": "none"},
}
DEFAULT_PLUGIN = "daqp"
CODEGEN_PLUGINS = ("daqp", "qrqp", "osqp")

_INFEASIBLE = {
    "daqp": {"-1"},
    "osqp": {"primal infeasible", "primal infeasible inaccurate"},
    "highs": {"Infeasible", "Primal infeasible or unbounded"},
    "qpoases": {"Premature homotopy termination because QP is infeasible.",
                "QP is infeasible", "Initial QP could not be solved due to infeasibility!"},
    "qrqp": set(),  # qrqp has no infeasibility certificate: its failures are reported as "failed"
}


@dataclass
class Solution:
    """The result of one solve, with status, independently checked residual and timing."""

    status: str  # "optimal" | "infeasible" | "failed" | "inaccurate"
    u: np.ndarray  # first input to apply (NaN unless status == "optimal")
    z: np.ndarray
    objective: float
    primal_residual: float
    solve_time_s: float
    solver_status: str
    plan: dict = field(default_factory=dict)
    solver: str = ""  # the plugin whose answer this is (the fallback's, if it was used)

    @property
    def success(self) -> bool:
        return self.status == "optimal"


class QPSolver:
    """A CasADi qpsol built once from a QPDeclaration.

    ``solve(x, **params)`` packs the measured state and any named parameter overrides.

    ``fallback``: a plugin that re-solves the same QP when the primary's answer fails its
    certificate ("inaccurate" or "failed"). Seen on daqp: it reports success on slightly
    infeasible QPs (Example 2.2 at x0 = 1.01: constraints violated by 3e-3). HiGHS certifies
    infeasibility. ``fallback=None`` reports the primary's status as it is.
    """

    def __init__(self, declaration, plugin: str = DEFAULT_PLUGIN, options: dict | None = None,
                 residual_tol: float = 1e-6, fallback: str | None = "highs"):
        for name, value in (("plugin", plugin), ("fallback", fallback)):
            if value is not None and value not in PLUGINS:
                raise InvalidArgumentError(f"{name} {value!r} is not supported; valid: {sorted(PLUGINS)}")
        opts = {"error_on_fail": False, **PLUGINS[plugin], **(options or {})}
        self.declaration = d = declaration
        self.plugin = plugin
        self.residual_tol = float(residual_tol)
        self._qp = ca.qpsol(f"{d.name}_{plugin}", plugin, {"x": d.z, "p": d.p, "f": d.f, "g": d.g}, opts)
        self._g = ca.Function("g", [d.z, d.p], [d.g])
        self._f = ca.Function("f", [d.z, d.p], [d.f])
        names = sorted(d.outputs)
        self._out_names = names
        self._out = ca.Function("outputs", [d.z, d.p], [d.outputs[n] for n in names])
        self._lbg, self._ubg = ca.DM(d.lbg), ca.DM(d.ubg)
        self._lbz, self._ubz = ca.DM(d.lbz), ca.DM(d.ubz)
        self.nu = d.outputs["u0"].shape[0]
        self.fallback = fallback if fallback != plugin else None
        self._fallback_solver = None
        self.fallback_count = 0

    def residual(self, z: np.ndarray, p: np.ndarray) -> float:
        """max violation of lbg <= g(z, p) <= ubg and lbz <= z <= ubz (declaration, not solver)."""
        g = np.asarray(self._g(z, p)).ravel()
        d = self.declaration
        viol = [np.max(d.lbg - g, initial=0.0), np.max(g - d.ubg, initial=0.0),
                np.max(d.lbz - z, initial=0.0), np.max(z - d.ubz, initial=0.0)]
        return float(max(viol))

    def solve(self, x, **params) -> Solution:
        d = self.declaration
        x = as_vector(x, "x", d.nx)
        p = d.pack(x, **params)
        return self.solve_packed(p)

    def solve_packed(self, p: np.ndarray) -> Solution:
        t = time.perf_counter()
        res = self._qp(p=p, lbg=self._lbg, ubg=self._ubg, lbx=self._lbz, ubx=self._ubz)
        elapsed = time.perf_counter() - t
        stats = self._qp.stats()
        sol = self._classify(res, stats, p, elapsed, self.plugin)
        if sol.status in ("inaccurate", "failed") and self.fallback is not None:
            if self._fallback_solver is None:  # built once, on first need
                self._fallback_solver = QPSolver(self.declaration, self.fallback, residual_tol=self.residual_tol,
                                                 fallback=None)
            self.fallback_count += 1
            fb = self._fallback_solver.solve_packed(p)
            fb.solve_time_s += elapsed
            return fb
        return sol

    def _classify(self, res, stats, p, elapsed, plugin) -> Solution:
        z = np.asarray(res["x"]).ravel()
        raw = str(stats.get("return_status", ""))
        ok = bool(stats.get("success", False))
        finite = bool(np.all(np.isfinite(z)))
        resid = self.residual(z, p) if finite else np.inf
        if ok and finite and resid <= self.residual_tol:
            status = "optimal"
        elif ok and finite:
            status = "inaccurate"
        elif raw in _INFEASIBLE.get(self.plugin, set()):
            status = "infeasible"
        else:
            status = "failed"
        plan = {}
        u = np.full(self.nu, np.nan)
        obj = np.nan
        if status == "optimal":
            outs = self._out(z, p)
            outs = outs if isinstance(outs, (list, tuple)) else [outs]
            plan = {n: np.asarray(o).ravel() for n, o in zip(self._out_names, outs)}
            u = plan["u0"]
            obj = float(res["f"])
        return Solution(status, u, z, obj, resid, elapsed, raw, plan, plugin)


def make_solver(declaration, plugin: str = DEFAULT_PLUGIN, **kwargs) -> QPSolver:
    reject_unknown(kwargs, {"options", "residual_tol"}, "make_solver")
    return QPSolver(declaration, plugin, **kwargs)
