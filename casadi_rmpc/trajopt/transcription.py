"""Transcriptions of an OCP into one NLP Declaration: multiple shooting and direct collocation.

Both declare the NLP once, with the initial state and the OCP's parameters as Declaration
parameters, and record where each x_k and u_k sits in the decision vector (``TrajectoryLayout``),
so a solution is read back, and a guess written in, without knowing the transcription.

* ``MultipleShooting(method="rk4" | "euler", substeps=1)``: x_{k+1} = F(x_k, u_k), F the explicit
  integrator of the model (Euler is the text's (9.3)).
* ``SingleShooting(method="euler" | "rk4", substeps=1)``: only x_0 and the inputs are variables;
  x_{k+1} = F(x_k, u_k) are expressions, and finite state bounds become constraint rows (the
  leader MPC (10.19), whose N = 3 makes the states cheap to eliminate).
* ``DirectCollocation(degree=3, scheme="legendre" | "radau")``: on every interval the state is
  the Lagrange polynomial through x_k and ``degree`` collocation states; the dynamics hold at the
  collocation points and the polynomial's end value is x_{k+1}. Piecewise-constant inputs.

``transcribe(ocp, tr, mpc=True)`` (what ``OCP.to_mpc`` calls) declares the same NLP as a
receding-horizon controller: the initial state is the measured-state parameter ``x_meas`` (the
OCP's callables still see it as ``P["x_init"]``), x_0 is pinned to it by the MPC interface's
state rows, ``u0`` is the applied input and ``MPCInterface.shift`` the one-stage shifted warm start.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..errors import InvalidArgumentError
from ..formulations.declaration import Declaration, DeclarationBuilder

if TYPE_CHECKING:  # the OCP calls transcribe (OCP.to_mpc); this module only names its type
    from .ocp import OCP

__all__ = ["MultipleShooting", "SingleShooting", "DirectCollocation", "TrajectoryLayout", "transcribe"]


class OCPParameters(dict):
    """The ``P`` an OCP's callables see: its declared parameters by name (and ``x_init``). A name
    the OCP does not declare is an error that lists the declared ones, not a bare KeyError."""

    def __missing__(self, key):
        raise InvalidArgumentError(f"P[{key!r}]: the OCP declares no parameter {key!r} (declared: {sorted(self)}); "
                                   f"add it with OCP(..., parameters={{{key!r}: default}})")


@dataclass(frozen=True)
class MultipleShooting:
    """x_{k+1} = F(x_k, u_k) with an explicit integrator (``method``, ``substeps``).

    ``lifted``: the RK4 slopes k_1..k_4 of every step become decision variables with the
    equalities k_i = f(x_k + c_i h k_{i-1}, u_k) and x_{k+1} = x_k + h/6 (k_1 + 2k_2 + 2k_3 + k_4):
    the same feasible set and optimum as plain RK4, but every constraint holds one model
    evaluation, so the Lagrangian's Hessian is a sum of per-slope blocks instead of the nested
    RK4 composition (much cheaper to evaluate for a model like (9.1)).

    ``call_nodes``: F stays one function call per stage in the graph (``never_inline``) instead
    of N inlined copies, so generated C holds F and its derivatives once (the swing-up NLP (9.3)
    with RK4: 6.6 MB of C instead of 111 MB); for code generation, the interpreted default inlines."""

    method: str = "rk4"
    substeps: int = 1
    lifted: bool = False
    call_nodes: bool = False

    def __post_init__(self):
        if self.lifted and (self.method != "rk4" or self.substeps != 1):
            raise InvalidArgumentError("lifted multiple shooting lifts one RK4 step per interval (method 'rk4', "
                                       "substeps 1)")

    def describe(self) -> str:
        """A one-line name of the transcription (for results.json)."""
        lifted = ", lifted slopes" if self.lifted else ""
        calls = ", step as a call node" if self.call_nodes else ""
        return f"multiple shooting, {self.method}, {self.substeps} substep(s){lifted}{calls}"


@dataclass(frozen=True)
class SingleShooting:
    """x_{k+1} = F(x_k, u_k) substituted: the inputs (and x_0) are the only variables."""

    method: str = "rk4"
    substeps: int = 1

    def describe(self) -> str:
        """A one-line name of the transcription (for results.json)."""
        return f"single shooting, {self.method}, {self.substeps} substep(s)"


@dataclass(frozen=True)
class DirectCollocation:
    """Lagrange-polynomial collocation of ``degree`` at Legendre or Radau points."""

    degree: int = 3
    scheme: str = "legendre"

    def __post_init__(self):
        if self.scheme not in ("legendre", "radau"):
            raise InvalidArgumentError(f"scheme {self.scheme!r} unknown; valid: legendre, radau")
        if not (isinstance(self.degree, int) and 1 <= self.degree <= 9):
            raise InvalidArgumentError(f"degree must be an integer in 1..9; got {self.degree!r}")

    def describe(self) -> str:
        """A one-line name of the transcription (for results.json)."""
        return f"direct collocation, {self.scheme}, degree {self.degree}"

    def coefficients(self):
        """(C, D): C[r, j] = dℓ_r/dτ(τ_j) for j = 1..d, D[r] = ℓ_r(1), with τ_0 = 0."""
        tau = np.append(0.0, ca.collocation_points(self.degree, self.scheme))
        d = self.degree
        C, D = np.zeros((d + 1, d + 1)), np.zeros(d + 1)
        for r in range(d + 1):
            coeff = np.array([1.0])
            for m in range(d + 1):
                if m != r:
                    coeff = np.convolve(coeff, [1.0, -tau[m]]) / (tau[r] - tau[m])
            poly = np.poly1d(coeff)
            D[r] = poly(1.0)
            dpoly = np.polyder(poly)
            for j in range(d + 1):
                C[r, j] = dpoly(tau[j])
        return C, D


@dataclass(frozen=True, eq=False)
class TrajectoryLayout:
    """The NLP Declaration and where x_k (N+1 x nx; x_0 alone for single shooting), u_k (N x nu),
    the extra variables and (for collocation) the collocation states of each interval
    (degree x nx) sit in z."""

    declaration: Declaration
    x_index: np.ndarray
    u_index: np.ndarray
    extra_index: dict
    transcription: object
    ocp: OCP
    colloc_index: tuple = ()
    #: rows of g that hold the dynamics x_{k+1} = F(x_k, u_k) (multiple shooting; one block per stage)
    dynamics_rows: np.ndarray | None = None

    @property
    def states_need_parameters(self) -> bool:
        """Single shooting: the states are expressions of (z, p), not entries of z."""
        return isinstance(self.transcription, SingleShooting)

    @cached_property
    def _states_fn(self) -> ca.Function:
        d = self.declaration
        return ca.Function("states", [d.z, d.p], [d.outputs["x"]])

    def unpack(self, z, p=None):
        """(xs, us, extras) from a decision vector; single shooting computes the states from the
        declaration's output ``x`` and needs the parameter vector ``p``."""
        z = np.asarray(z, float)
        if self.states_need_parameters:
            if p is None:
                raise InvalidArgumentError("a single-shooting layout computes its states: pass the parameter vector p")
            xs = np.asarray(self._states_fn(z, np.asarray(p, float))).reshape(-1, self.ocp.system.nx)
        else:
            xs = z[self.x_index]
        return xs, z[self.u_index], {k: z[v] for k, v in self.extra_index.items()}

    def pack_guess(self, xs=None, us=None, extras=None) -> np.ndarray:
        """A decision vector from a state/input trajectory (collocation states take the interval's
        start state); missing parts keep the declaration's own guess."""
        z = self.declaration.z_init.copy()
        if xs is not None:
            xs = np.asarray(xs, float)
            z[self.x_index] = xs[: len(self.x_index)]  # single shooting: x_0 only
            for k, idx in enumerate(self.colloc_index):
                z[idx] = xs[k]
        if us is not None:
            z[self.u_index] = np.asarray(us, float).reshape(self.u_index.shape)
        for k, v in (extras or {}).items():
            z[self.extra_index[k]] = v
        return z


def transcribe(ocp: OCP, transcription=None, *, mpc: bool = False) -> TrajectoryLayout:
    """Declare the NLP of ``ocp`` under ``transcription`` (default: multiple shooting with RK4);
    ``mpc``: as a receding-horizon controller (see the module docstring)."""
    tr = transcription or MultipleShooting()
    sys_ = ocp.system
    nx, nu, N = sys_.nx, sys_.nu, ocp.N
    suffix = "_mpc" if mpc else ""
    b = DeclarationBuilder(f"{ocp.name}_{type(tr).__name__.lower()}{suffix}", kind="nlp")
    xlo, xhi = ocp.x_bounds
    ulo, uhi = ocp.u_bounds
    x0lo, x0hi = (xlo, xhi) if ocp.bound_initial_state else (-np.inf, np.inf)
    if mpc:
        x0, x_meas = b.initial_state(nx)
        P = OCPParameters(x_init=x_meas)
    else:
        P = OCPParameters(x_init=b.parameter("x_init", np.zeros(nx)))
    for name, default in ocp.parameters.items():
        P[name] = b.parameter(name, default)
    p_model = b.parameter("model_p", sys_.p_default) if sys_.n_p else ca.SX(0, 1)
    E = {name: b.variable(name, size, lb, ub, init) for name, (size, lb, ub, init) in ocp.extra_variables.items()}
    if mpc:
        xs = [x0]
        b.bound_variable("x_0", x0lo, x0hi)
    else:
        xs = [b.variable("x_0", nx, x0lo, x0hi)]
        b.equal(xs[0] - P["x_init"])
    us, colloc, dyn_rows = [], [], []
    if isinstance(tr, (MultipleShooting, SingleShooting)):
        F = sys_.discretize(ocp.dt, tr.method, tr.substeps)
        if getattr(tr, "call_nodes", False):
            F = ca.Function(f"{F.name()}_step", [sys_.x, sys_.u, sys_.p], [F(sys_.x, sys_.u, sys_.p)],
                            ["x", "u", "p"], ["x_next"], {"never_inline": True})
    elif isinstance(tr, DirectCollocation):
        C, D = tr.coefficients()
    else:
        raise InvalidArgumentError(f"transcription must be MultipleShooting, SingleShooting or DirectCollocation; "
                                   f"got {tr!r}")
    for k in range(N):
        u = b.variable(f"u_{k}", nu, ulo, uhi)
        us.append(u)
        if isinstance(tr, MultipleShooting) and tr.lifted:
            h, slopes = ocp.dt, []
            for i, c in enumerate((0.0, 0.5, 0.5, 1.0)):
                ki = b.variable(f"k{i + 1}_{k}", nx)
                base = xs[k] if i == 0 else xs[k] + c * h * slopes[-1]
                b.equal(ki - sys_.f(base, u, p_model))
                slopes.append(ki)
            x_end = xs[k] + h / 6 * (slopes[0] + 2 * slopes[1] + 2 * slopes[2] + slopes[3])
        elif isinstance(tr, (MultipleShooting, SingleShooting)):
            x_end = F(xs[k], u, p_model)
        else:
            Xc = [b.variable(f"xc_{k}_{j}", nx, xlo, xhi) for j in range(1, tr.degree + 1)]
            colloc.append(Xc)
            pts = [xs[k]] + Xc
            for j in range(1, tr.degree + 1):
                xp = sum(C[r, j] * pts[r] for r in range(tr.degree + 1))
                b.equal(xp - ocp.dt * sys_.f(pts[j], u, p_model))
            x_end = sum(D[r] * pts[r] for r in range(tr.degree + 1))
        if isinstance(tr, SingleShooting):
            x_next = x_end
            bounded = np.flatnonzero(np.isfinite(xlo) | np.isfinite(xhi))
            if bounded.size:
                b.between(xlo[bounded], x_next[bounded.tolist()], xhi[bounded])
        else:
            x_next = b.variable(f"x_{k + 1}", nx, xlo, xhi)
            dyn_rows.append(np.arange(b.n_constraints, b.n_constraints + nx))
            b.equal(x_next - x_end)
        xs.append(x_next)
        if ocp.stage_cost is not None:
            b.cost += ocp.stage_cost(xs[k + 1] if ocp.stage_cost_state == "next" else xs[k], u, P)
        for expr, lo, hi in (_path_constraints(ocp, xs[k], u, P, k) if ocp.path_constraints else []):
            b.between(lo, expr, hi)
    if ocp.terminal_cost is not None:
        b.cost += ocp.terminal_cost(xs[N], P, E)
    if ocp.point_costs:
        _add_point_costs(b, ocp, xs, P)
    for expr, lo, hi in (ocp.terminal_constraints(xs[N], P, E) if ocp.terminal_constraints else []):
        b.between(lo, expr, hi)
    if ocp.terminal_set is not None:
        b.leq(ca.mtimes(ca.DM(ocp.terminal_set.A), xs[N]), ocp.terminal_set.b)
    if ocp.terminal_state is not None:
        b.equal(xs[N] - ca.DM(ocp.terminal_state))
    b.outputs["x"] = ca.vertcat(*xs)
    b.outputs["u"] = ca.vertcat(*us)
    at = lambda name: np.arange(b.variable_slices[name].start, b.variable_slices[name].stop)  # noqa: E731
    x_index = np.array([at(f"x_{k}") for k in range(N + 1 if "x_1" in b.variable_slices else 1)])
    u_index = np.array([at(f"u_{k}") for k in range(N)])
    colloc_index = tuple(np.array([at(f"xc_{k}_{j}") for j in range(1, tr.degree + 1)]) for k in range(len(colloc)))
    info = {"ocp": ocp.name, "N": N, "dt": ocp.dt, "transcription": tr.describe(),
            "x_bounds_at_k0": ocp.bound_initial_state, **ocp.info}
    shift = None
    if mpc:
        b.outputs["u0"] = us[0]
        shift = _shift_map(b.n_variables, x_index, u_index, colloc_index)
    decl = b.build(info, shift=shift)
    return TrajectoryLayout(decl, x_index, u_index, {k: at(k) for k in E}, tr, ocp, colloc_index,
                            np.concatenate(dyn_rows) if isinstance(tr, MultipleShooting) and not tr.lifted else None)


def _add_point_costs(b: DeclarationBuilder, ocp: OCP, xs: list, P: dict) -> None:
    """Add the OCP's point costs at x_1..x_N and declare the cost's gradient and Hessian by
    structure (see ``PointCost``): AD for the other cost terms, the per-point terms for the
    penalties (one evaluation of their derivatives serves both)."""
    z = b.decision_vector
    H, grad = ca.hessian(b.cost, z)  # CasADi's hessian gives the gradient with it
    for pc in ocp.point_costs:
        args = [P[name] for name in pc.parameters]
        for x in xs[1:]:
            for point in pc.points(x, P):
                b.cost += pc.penalty(point, *args)
                g_terms, H_terms = pc.derivative_terms(point, z, args)
                grad += g_terms
                H += H_terms
    b.cost_gradient, b.cost_hessian = grad, H


def _shift_map(n_z: int, x_index, u_index, colloc_index) -> np.ndarray:
    """z[shift] is the guess one stage later: every stage takes the next one's values, the last
    stage keeps its own (extra variables are unchanged)."""
    shift = np.arange(n_z)
    for idx in (x_index, u_index, np.array(colloc_index) if len(colloc_index) else None):
        if idx is None:
            continue
        shift[idx[:-1].ravel()] = idx[1:].ravel()
    return shift


def _path_constraints(ocp, x, u, P, k):
    """``path_constraints(x, u, P)``, or ``(x, u, P, k)`` for constraints that change along the
    horizon (a tube's tightening growing with the stage k)."""
    import inspect

    if len(inspect.signature(ocp.path_constraints).parameters) >= 4:
        return ocp.path_constraints(x, u, P, k)
    return ocp.path_constraints(x, u, P)
