"""Declaration (kind NLP) -> CasADi ``nlpsol``, built once; ``solve`` many times.

IPOPT by default (exact Hessian, the declaration expanded to SX); ``sqpmethod`` with ``qrqp`` and
FATROP are selectable. A solve is warm-started from the previous primal and dual solution
(``warm_start=True``) or from a given initial guess. The result is the shared ``Solution``: status
certified by the primal residual recomputed from the declaration, the stationarity residual of
the Lagrangian, multipliers, iteration count and solve time.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .._validate import as_vector
from ..errors import InvalidArgumentError, SolverError
from ..formulations.declaration import ProblemKind
from .qp import PackedSolver, check_declaration
from .solution import Solution, Status

__all__ = ["NLPSolver", "NLP_PLUGINS", "DEFAULT_NLP_PLUGIN", "nlp_options", "hessian_of_lagrangian"]

DEFAULT_NLP_PLUGIN = "ipopt"

#: nlpsol plugins and their quiet options
NLP_PLUGINS = {
    "ipopt": {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False},
    # qrqp needs a convex QP: clip the Lagrangian Hessian's negative eigenvalues (exact otherwise)
    "sqpmethod": {"qpsol": "qrqp", "convexify_strategy": "eigen-clip", "print_header": False, "print_iteration": False, "print_status": False,
                  "print_time": False,
                  "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                                    "error_on_fail": False}},
    # structure_detection "none": any NLP; a stage-wise declaration (OCP.to_mpc) gets "auto" (nlp_options)
    "fatrop": {"print_time": False, "structure_detection": "none", "fatrop": {"print_level": 0}},
}

# IPOPT warm start: keep the given multipliers and push the initial point only slightly inside
_IPOPT_WARM = {"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-8,
               "ipopt.warm_start_mult_bound_push": 1e-8, "ipopt.mu_init": 1e-4}

_INFEASIBLE = {"Infeasible_Problem_Detected", "Restoration_Failed"}
_INFEASIBLE_DROP = {"Restoration_Failed"}  # a failed restoration certifies nothing


def hessian_of_lagrangian(declaration, plugin: str):
    """nlpsol's ``hess_lag`` from a declaration's ``cost_hessian``: σ ∇²f + ∇²(λ'g) (the second
    part by AD, zero for linear g), upper triangle for IPOPT, full for the others; None when the
    declaration has no cost_hessian (nlpsol then differentiates f itself)."""
    d = declaration
    if d.cost_hessian is None:
        return None
    sigma, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", d.n_g)
    H = sigma * d.cost_hessian + ca.hessian(ca.dot(lam_g, d.g), d.z)[0]
    H = ca.triu(H) if plugin == "ipopt" else H
    return ca.Function("nlp_hess_l", {"x": d.z, "p": d.p, "lam_f": sigma, "lam_g": lam_g, "hess_gamma_x_x": H},
                       ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])


def nlp_options(plugin: str, options: dict | None = None, warm: bool = False, declaration=None) -> dict:
    """The nlpsol options of ``plugin``: quiet defaults, IPOPT's warm-start set, the declaration's
    own Hessian (``hessian_of_lagrangian``) and gradient (IPOPT's ``grad_f``) when it has them,
    FATROP's structure detection for a
    receding-horizon OCP (``OCP.to_mpc``), the user's."""
    if plugin not in NLP_PLUGINS:
        raise InvalidArgumentError(f"NLP plugin {plugin!r} is not supported; valid: {sorted(NLP_PLUGINS)}")
    opts = {"error_on_fail": False, "expand": True, **NLP_PLUGINS[plugin]}
    if plugin == "fatrop" and declaration is not None and declaration.mpc is not None and \
            declaration.mpc.shift is not None:
        # a transcribed OCP is stage-wise (x_0, u_0, x_1, ..., x_N; x_{k+1} - F(x_k, u_k) = 0):
        # FATROP detects its stages itself, given which rows are equalities
        opts.update(structure_detection="auto", equality=[bool(e) for e in declaration.lbg == declaration.ubg])
    hess = hessian_of_lagrangian(declaration, plugin) if declaration is not None and plugin != "fatrop" else None
    if hess is not None:
        opts["hess_lag"] = hess
    if plugin == "ipopt" and declaration is not None and declaration.cost_gradient is not None:
        # the declared ∇f (a point cost's Σ J' g) instead of CasADi's reverse sweep through f: the
        # leader (10.19) by IPOPT went 22.7 -> 15.9 ms per solve interpreted (the same inputs to
        # 2e-14); compiled it is the same 6.2 ms either way (measured in one process)
        d = declaration
        opts["grad_f"] = ca.Function("nlp_grad_f", [d.z, d.p], [d.f, d.cost_gradient], ["x", "p"], ["f", "grad"])
    if warm and plugin == "ipopt":
        opts.update(_IPOPT_WARM)
    opts.update(options or {})
    return opts


class NLPSolver(PackedSolver):
    """A CasADi nlpsol built once from a Declaration of kind NLP.

    ``solve(x=None, *, z_init=None, lam_g_init=None, lam_z_init=None, **params)``: the measured
    state (for MPC declarations) and named parameter overrides, as for ``QPSolver``. The initial
    guess is, in order of precedence: the one given, the previous optimal solution (when
    ``warm_start``), the declaration's own. ``expand`` turns the problem into SX (faster for the
    small dense problems of trajectory optimization; set False for very large graphs).
    """

    def __init__(self, declaration, plugin: str = DEFAULT_NLP_PLUGIN, *, options: dict | None = None,
                 residual_tol: float = 1e-6, warm_start: bool = True, expand: bool = True):
        d = check_declaration(declaration, tuple(ProblemKind), "NLPSolver")
        super().__init__(d, residual_tol=residual_tol)
        self.plugin = plugin
        self.warm_start = bool(warm_start)
        problem = {"x": d.z, "p": d.p, "f": d.f, "g": d.g}
        self._solvers = {}
        for warm in (False, True) if plugin == "ipopt" and warm_start else (False,):
            opts = nlp_options(plugin, {"expand": bool(expand), **(options or {})}, warm=warm, declaration=d)
            try:
                self._solvers[warm] = ca.nlpsol(f"{d.name}_{plugin}{'_warm' if warm else ''}", plugin, problem, opts)
            except RuntimeError as exc:  # an unknown option, a plugin that cannot load
                raise SolverError(f"nlpsol({plugin!r}) for {d.name}: {str(exc).strip().splitlines()[-1]}") from None
        lam_g, lam_z = ca.SX.sym("lam_g", d.n_g), ca.SX.sym("lam_z", d.n_z)
        lag = d.f + ca.dot(lam_g, d.g) + ca.dot(lam_z, d.z)
        self._kkt = ca.Function("kkt", [d.z, d.p, lam_g, lam_z], [ca.gradient(lag, d.z), d.g])
        self._guess = None  # (z, lam_g, lam_z) of the previous optimal solve
        self._override = None

    def reset(self) -> None:
        """Forget the previous solution: the next solve starts from the declaration's guess."""
        self._guess = None

    def solve(self, x=None, *, z_init=None, lam_g_init=None, lam_z_init=None, **params) -> Solution:
        """Solve for measured state ``x`` and parameters, from the given or remembered guess."""
        d = self.declaration
        self._override = None
        if z_init is not None or lam_g_init is not None or lam_z_init is not None:
            self._override = (as_vector(z_init, "z_init", d.n_z) if z_init is not None else None,
                              as_vector(lam_g_init, "lam_g_init", d.n_g) if lam_g_init is not None else None,
                              as_vector(lam_z_init, "lam_z_init", d.n_z) if lam_z_init is not None else None)
        return super().solve(x, **params)

    def _initial_guess(self):
        d = self.declaration
        base = self._guess if (self.warm_start and self._guess is not None) else \
            (d.z_init, d.lam_g_init, d.lam_z_init)
        if self._override is not None:
            base = tuple(o if o is not None else b for o, b in zip(self._override, base))
        return base

    def _solve_primary(self, p: np.ndarray) -> Solution:
        d = self.declaration
        z0, lg0, lz0 = self._initial_guess()
        warm = self._guess is not None or self._override is not None
        solver = self._solvers.get(warm, self._solvers[False])
        t = time.perf_counter()
        r = solver(x0=z0, p=p, lbx=d.lbz, ubx=d.ubz, lbg=d.lbg, ubg=d.ubg, lam_x0=lz0, lam_g0=lg0)
        elapsed = time.perf_counter() - t
        stats = solver.stats()
        z = np.asarray(r["x"], float).ravel()
        lam_g, lam_z = np.asarray(r["lam_g"], float).ravel(), np.asarray(r["lam_x"], float).ravel()
        grad, g = self._kkt(z, p, lam_g, lam_z)
        self._zg[:d.n_z] = z
        self._zg[d.n_z:] = np.asarray(g, float).ravel()
        raw = str(stats.get("return_status", ""))
        status, resid = self._certify(bool(stats.get("success", False)))
        dual = float(np.max(np.abs(np.asarray(grad, float)), initial=0.0))
        if status is None:
            status = Status.INFEASIBLE if raw in _INFEASIBLE - _INFEASIBLE_DROP else Status.FAILED
        if status is Status.OPTIMAL:
            self._guess = (z.copy(), lam_g.copy(), lam_z.copy())
        return self._solution(status, p, float(r["f"]), resid, elapsed, raw, self.plugin, lam_g=lam_g,
                              lam_z=lam_z, iterations=stats.get("iter_count", -1), dual_residual=dual)
