"""Inert problem declarations: decision variables, parameters, cost and constraints as CasADi graphs.

One type for every problem: ``Declaration`` with a ``kind`` (LP, QP or NLP). A declaration never
solves anything: ``casadi_rmpc.solvers`` turns it into a callable solver (``qpsol`` for LP/QP,
``nlpsol`` for NLP) and ``casadi_rmpc.codegen`` into C. Every quantity that changes between solves
(the measured state, learned set offsets, a trajectory's initial state or target) is a named
*parameter*, so one declaration serves a whole closed loop or a whole family of offline problems.

A closed loop talks to a declaration only through its typed :class:`MPCInterface`: which
parameter receives the measured state, which decision variables are x_0 and which constraint rows
pin them, which output is the applied input, and the block order of a disturbance-feedback policy.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from enum import Enum

import casadi as ca
import numpy as np

from .._validate import as_vector
from ..errors import DimensionError, InvalidArgumentError, NonFiniteError, NotAQPError
from ..sets import Polytope

__all__ = ["ProblemKind", "MPCInterface", "Declaration", "DeclarationBuilder",
           "STATE_PARAMETER", "RESERVED_NAMES"]

#: the parameter that receives the measured state (not ``x0``: that is nlpsol's initial guess)
STATE_PARAMETER = "x_meas"
#: names of CasADi solver arguments; a parameter named like one of them would be ambiguous
RESERVED_NAMES = frozenset({"x0", "p", "lbx", "ubx", "lbg", "ubg", "lam_x0", "lam_g0"})


class ProblemKind(str, Enum):
    """What class of problem a declaration is; solvers and code generation dispatch on it."""

    LP = "lp"
    QP = "qp"
    NLP = "nlp"


@dataclass(frozen=True)
class MPCInterface:
    """How a closed loop talks to a declaration (no string keys in ``info``).

    ``state_parameter``: the parameter that receives the measured state x_t; ``state_variable``:
    the slice of z holding x_0; ``state_rows``: the rows of g that pin x_0 to x_t (relaxed by
    Algorithm 2's direction LPs); ``input_output``: the output applied to the plant;
    ``policy_blocks``: the (k, j) order of the blocks M_kj stacked in the output ``"M"`` of a
    disturbance-feedback policy (empty for other policies); ``shift``: for a receding-horizon
    NLP, the index map of its warm start one stage later (the guess of the next sample is
    ``z[shift]``: x_k <- x_{k+1}, u_k <- u_{k+1}, the last stage repeated), or None.

    What a runtime controller needs beyond the solve, typed instead of read from ``info``:
    ``horizon`` N; ``gain`` the feedback K of the policy u = K(x - z) + v (or of a filter's
    fallback), None without one; ``model`` the (A, B) that predicts the nominal state z;
    ``nominal_parameter`` the parameter that receives z (a stochastic MPC's nominal state), and
    ``proposal_parameter`` the one that receives the input a safety filter certifies; None where
    the formulation has no such role.
    """

    state_variable: slice
    state_rows: np.ndarray
    nx: int
    nu: int
    state_parameter: str = STATE_PARAMETER
    input_output: str = "u0"
    policy_blocks: tuple = ()
    shift: np.ndarray | None = None
    horizon: int | None = None
    gain: np.ndarray | None = None
    model: tuple | None = None
    nominal_parameter: str | None = None
    proposal_parameter: str | None = None


@dataclass(frozen=True, eq=False)
class Declaration:
    """min f(z; p) s.t. lbg <= g(z; p) <= ubg, lbz <= z <= ubz.

    ``kind`` says what f and g are: LP (both affine in z), QP (f quadratic, g affine in z) or NLP.
    ``parameters`` maps a name to (slice into p, default value); ``outputs`` maps a name to an SX
    expression of (z, p). ``z_init``, ``lam_g_init``, ``lam_z_init`` are the initial guess (primal
    and dual) that a solver uses on its first call. ``mpc`` is the closed-loop interface (None for
    problems that are not receding-horizon controllers, e.g. an offline trajectory).
    ``cost_hessian`` (NLP only, optional) is ∇²f in z as an SX expression of (z, p), for a
    formulation that knows its structure (a sum over rod points of 2x2 blocks, say): cheaper to
    evaluate and to generate than CasADi's AD of f; the NLP solvers and code generation then use
    it for the Lagrangian's Hessian (``solvers.nlp.hessian_of_lagrangian``). ``cost_gradient``
    (NLP only, optional, declared with ``cost_hessian``) is ∇f in z the same way: the two share the
    structure's evaluations (one pass over an obstacle cloud gives both); the few-iteration SQP
    (``solvers.ConvexSQPSolver``) and IPOPT (its ``grad_f``) read it.

    Construction checks everything once (shapes, bounds, the parameter layout, free symbols, the
    kind, the interface) and raises ``DimensionError``, ``InvalidArgumentError`` or
    ``NotAQPError``; solvers and code generation rely on it.
    """

    name: str
    z: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    lbg: np.ndarray
    ubg: np.ndarray
    lbz: np.ndarray
    ubz: np.ndarray
    parameters: dict
    outputs: dict
    kind: ProblemKind = ProblemKind.QP
    mpc: MPCInterface | None = None
    z_init: np.ndarray | None = None
    lam_g_init: np.ndarray | None = None
    lam_z_init: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    set_parameters: dict = field(default_factory=dict)
    cost_hessian: ca.SX | None = None
    cost_gradient: ca.SX | None = None
    #: the cost is only positive semidefinite in z once x_0 is pinned (a safety filter weights u_0
    #: alone): QP solvers must regularize (DAQP's proximal iterations), the dense backends refuse
    semidefinite_cost: bool = False

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen dataclass
        try:
            set_("kind", ProblemKind(self.kind))
        except ValueError:
            raise InvalidArgumentError(f"{self.name}: kind {self.kind!r} unknown; valid: "
                                       f"{[k.value for k in ProblemKind]}") from None
        for sym in ("z", "p", "g"):
            v = getattr(self, sym)
            if not isinstance(v, ca.SX) or v.shape[1] != 1 and v.numel() > 0:
                raise DimensionError(f"{self.name}: {sym} must be an SX column vector")
        if ca.SX(self.f).numel() != 1:
            raise DimensionError(f"{self.name}: the cost f must be scalar; got shape {ca.SX(self.f).shape}")
        for lo, hi, n, what in (("lbz", "ubz", self.n_z, "z"), ("lbg", "ubg", self.n_g, "g")):
            a, b = (np.asarray(getattr(self, k), float).ravel() for k in (lo, hi))
            for k, arr in ((lo, a), (hi, b)):
                if arr.shape != (n,):
                    raise DimensionError(f"{self.name}: {k} has length {arr.size}; expected {n} (size of {what})")
                if np.isnan(arr).any():
                    raise NonFiniteError(f"{self.name}: {k} contains NaN")
            if np.any(a > b):
                i = int(np.argmax(a > b))
                raise InvalidArgumentError(f"{self.name}: {lo}[{i}] = {a[i]} > {hi}[{i}] = {b[i]}")
            set_(lo, a)
            set_(hi, b)
        self._check_parameters()
        # free symbols (a variable used but not declared) make this raise
        try:
            ca.Function("check", [self.z, self.p], [self.f, self.g, *self.outputs.values()])
        except RuntimeError as exc:
            raise InvalidArgumentError(f"{self.name}: cost, constraints or outputs use symbols that are "
                                       f"neither variables nor parameters ({str(exc).splitlines()[-1]})") from None
        self._check_kind()
        self._check_mpc()
        self._check_cost_hessian()
        for k, n in (("z_init", self.n_z), ("lam_g_init", self.n_g), ("lam_z_init", self.n_z)):
            v = getattr(self, k)
            set_(k, np.zeros(n) if v is None else as_vector(v, f"{self.name}: {k}", n).copy())

    def _check_parameters(self) -> None:
        start = 0
        for name, (sl, default) in sorted(self.parameters.items(), key=lambda kv: kv[1][0].start):
            if name in RESERVED_NAMES:
                raise InvalidArgumentError(f"{self.name}: parameter name {name!r} is reserved "
                                           f"(a CasADi solver argument); reserved: {sorted(RESERVED_NAMES)}")
            if sl.start != start or np.size(default) != sl.stop - sl.start:
                raise DimensionError(f"{self.name}: parameter {name!r} occupies p[{sl.start}:{sl.stop}] with a "
                                     f"default of size {np.size(default)}; parameters must tile p contiguously")
            start = sl.stop
        if start != self.n_p:
            raise DimensionError(f"{self.name}: parameters cover {start} entries of p; p has {self.n_p}")

    def _check_kind(self) -> None:
        if self.kind is ProblemKind.NLP:
            return
        if self.n_g and not ca.is_linear(self.g, self.z):
            raise NotAQPError(f"{self.name}: declared {self.kind.value} but g is not affine in z")
        f = ca.SX(self.f)
        ok = ca.is_linear(f, self.z) if self.kind is ProblemKind.LP else ca.is_quadratic(f, self.z)
        if not ok and not f.is_constant():
            what = "affine" if self.kind is ProblemKind.LP else "quadratic"
            raise NotAQPError(f"{self.name}: declared {self.kind.value} but the cost is not {what} in z")

    def _check_cost_hessian(self) -> None:
        for what, M, shape in (("cost_hessian", self.cost_hessian, (self.n_z, self.n_z)),
                               ("cost_gradient", self.cost_gradient, (self.n_z, 1))):
            if M is None:
                continue
            if self.kind is not ProblemKind.NLP:
                raise InvalidArgumentError(f"{self.name}: a {what} is for NLP declarations (a QP's is affine)")
            if not isinstance(M, ca.SX) or M.shape != shape:
                raise DimensionError(f"{self.name}: {what} must be an SX matrix of shape {shape}")
            try:
                ca.Function(f"check_{what}", [self.z, self.p], [M])
            except RuntimeError as exc:
                raise InvalidArgumentError(f"{self.name}: {what} uses symbols that are neither variables nor "
                                           f"parameters ({str(exc).splitlines()[-1]})") from None
        if self.cost_gradient is not None and self.cost_hessian is None:
            raise InvalidArgumentError(f"{self.name}: a cost_gradient is declared with the cost_hessian it shares "
                                       "its evaluations with")

    def _check_mpc(self) -> None:
        m = self.mpc
        if m is None:
            return
        if m.state_parameter not in self.parameters:
            raise InvalidArgumentError(f"{self.name}: the MPC interface names the state parameter "
                                       f"{m.state_parameter!r}, which is not declared")
        sl = self.parameters[m.state_parameter][0]
        if sl.stop - sl.start != m.nx or m.state_variable.stop - m.state_variable.start != m.nx:
            raise DimensionError(f"{self.name}: the state parameter and x_0 must both have nx = {m.nx} entries")
        if m.input_output not in self.outputs:
            raise InvalidArgumentError(f"{self.name}: the declaration must define the output {m.input_output!r}")
        if self.outputs[m.input_output].shape[0] != m.nu:
            raise DimensionError(f"{self.name}: output {m.input_output!r} has {self.outputs[m.input_output].shape[0]} "
                                 f"entries; expected nu = {m.nu}")
        if len(m.state_rows) and (np.min(m.state_rows) < 0 or np.max(m.state_rows) >= self.n_g):
            raise DimensionError(f"{self.name}: state_rows index outside g (n_g = {self.n_g})")
        if m.shift is not None:
            shift = np.asarray(m.shift)
            if shift.shape != (self.n_z,) or not np.issubdtype(shift.dtype, np.integer) or \
                    shift.min(initial=0) < 0 or shift.max(initial=0) >= self.n_z:
                raise DimensionError(f"{self.name}: the MPC interface's shift must be {self.n_z} indices into z")
        for role in ("nominal_parameter", "proposal_parameter"):
            name = getattr(m, role)
            if name is not None and name not in self.parameters:
                raise InvalidArgumentError(f"{self.name}: the MPC interface's {role} {name!r} is not declared")
        if m.gain is not None and np.shape(m.gain) != (m.nu, m.nx):
            raise DimensionError(f"{self.name}: the MPC interface's gain is {np.shape(m.gain)}; expected ({m.nu}, {m.nx})")
        if m.model is not None and (len(m.model) != 2 or np.shape(m.model[0]) != (m.nx, m.nx)
                                    or np.shape(m.model[1]) != (m.nx, m.nu)):
            raise DimensionError(f"{self.name}: the MPC interface's model must be (A, B) of shapes "
                                 f"({m.nx}, {m.nx}) and ({m.nx}, {m.nu})")
        if m.horizon is not None and (int(m.horizon) != m.horizon or m.horizon < 1):
            raise InvalidArgumentError(f"{self.name}: the MPC interface's horizon must be a positive integer; "
                                       f"got {m.horizon!r}")

    # -- sizes
    @property
    def n_z(self) -> int:
        return self.z.shape[0]

    @property
    def n_g(self) -> int:
        return self.g.shape[0]

    @property
    def n_p(self) -> int:
        return self.p.shape[0]

    @property
    def nx(self) -> int:
        """State dimension of the MPC interface (raises for a declaration without one)."""
        return self._interface().nx

    @property
    def nu(self) -> int:
        return self._interface().nu

    @property
    def state_slice(self) -> slice:
        """The slice of p that receives the measured state."""
        return self.parameters[self._interface().state_parameter][0]

    def _interface(self) -> MPCInterface:
        if self.mpc is None:
            raise InvalidArgumentError(f"{self.name}: this declaration has no MPC interface (no measured state)")
        return self.mpc

    def size(self) -> dict:
        """Problem size: variables, general constraints (equalities counted once), bounds."""
        eq = int(np.sum(self.lbg == self.ubg))
        return {"kind": self.kind.value, "variables": self.n_z, "constraints": self.n_g, "equalities": eq,
                "inequalities": self.n_g - eq,
                "bounded_variables": int(np.sum(np.isfinite(self.lbz) | np.isfinite(self.ubz))),
                "parameters": self.n_p}

    def pack(self, x=None, **params) -> np.ndarray:
        """The parameter vector for measured state ``x`` (if the declaration has an MPC interface)
        and optional named overrides; unknown names raise and list the valid ones."""
        unknown = set(params) - set(self.parameters)
        if unknown:
            raise InvalidArgumentError(f"{self.name}: unknown parameter(s) {sorted(unknown)}; "
                                       f"valid: {sorted(self.parameters)}")
        state = self.mpc.state_parameter if self.mpc is not None else None
        if state is not None and state in params:
            raise InvalidArgumentError(f"{self.name}: pass the measured state as x, not as {state!r}")
        defaults = self.__dict__.get("_packed_defaults")
        if defaults is None:  # packed once, beside the frozen fields
            defaults = np.empty(self.n_p)
            for sl, default in self.parameters.values():
                defaults[sl] = default
            self.__dict__["_packed_defaults"] = defaults
        p = defaults.copy()
        given = dict(params)
        if state is not None and x is not None:
            given[state] = x
        for name, value in given.items():
            sl = self.parameters[name][0]
            v = np.asarray(value, dtype=float).ravel() if not isinstance(value, np.ndarray) or value.dtype != float \
                else value.ravel()
            if v.size != sl.stop - sl.start:
                as_vector(v, name, sl.stop - sl.start)  # raises the dimension error
            p[sl] = v
        if not np.isfinite(p).all():
            for name in given:  # the standard error, naming the parameter
                as_vector(p[self.parameters[name][0]], name)
        for name in params:
            if name in self.set_parameters:
                self._check_nonempty(name, p[self.parameters[name][0]])
        return p

    def _check_nonempty(self, name: str, h: np.ndarray) -> None:
        # caches beside the frozen fields (not part of what the declaration solves): a learned support
        # is checked once, not at every solve
        cache = self.__dict__.setdefault("_nonempty_checked", {})
        key = (name, h.tobytes())
        if key in cache:
            return
        A = self.set_parameters[name]
        boxes = self.__dict__.setdefault("_box_pairs", {})
        if name not in boxes:
            boxes[name] = _box_pairs(A)
        pairs = boxes[name]
        empty = bool(np.any(h[pairs[:, 0]] + h[pairs[:, 1]] < -1e-12)) if pairs is not None else \
            Polytope(A, h).is_empty  # a box: O(n); otherwise one LP
        if empty:
            raise InvalidArgumentError(f"{self.name}: {name} = {np.round(h, 6).tolist()} describes an empty set; "
                                       "every robust constraint over it would hold vacuously")
        if len(cache) > 64:
            cache.clear()
        cache[key] = True

    def feasibility(self) -> "Declaration":
        """The same constraints with a zero objective: an LP whose success certifies feasibility
        (used for grid ROAs of problems too large for a QP solver, e.g. the polytopic tube)."""
        return dataclasses.replace(self, name=f"{self.name}_feasibility", f=ca.SX(0), kind=ProblemKind.LP,
                                   info={**self.info, "objective": "zero (feasibility LP)"})

    def fingerprint(self) -> str:
        """A hash of what this declaration solves (kind, graphs, bounds, parameter layout, defaults)."""
        h = hashlib.sha256()
        fun = ca.Function("decl", [self.z, self.p], [self.f, self.g])
        h.update(self.kind.value.encode())
        h.update(fun.serialize().encode())
        if self.cost_hessian is not None:
            h.update(ca.Function("cost_hessian", [self.z, self.p], [self.cost_hessian]).serialize().encode())
        if self.cost_gradient is not None:
            h.update(ca.Function("cost_gradient", [self.z, self.p], [self.cost_gradient]).serialize().encode())
        for arr in (self.lbg, self.ubg, self.lbz, self.ubz):
            h.update(np.ascontiguousarray(arr, float).tobytes())
        for name, (sl, default) in sorted(self.parameters.items()):
            h.update(f"{name}:{sl.start}:{sl.stop}".encode())
            h.update(np.ascontiguousarray(default, float).tobytes())
        return h.hexdigest()[:16]


def _box_pairs(A: np.ndarray):
    """Index pairs (i, j) with A_j = -A_i = ±e_k covering every row, if A is a box template."""
    n_rows, n = A.shape
    if n_rows != 2 * n:
        return None
    pairs = []
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0
        pos = np.flatnonzero(np.all(np.isclose(A, e), axis=1))
        neg = np.flatnonzero(np.all(np.isclose(A, -e), axis=1))
        if len(pos) != 1 or len(neg) != 1:
            return None
        pairs.append((pos[0], neg[0]))
    return np.array(pairs)




class DeclarationBuilder:
    """Collects variables, parameters and constraints, then freezes them into a Declaration."""

    def __init__(self, name: str, kind: ProblemKind | str = ProblemKind.QP):
        self.name = name
        self.kind = ProblemKind(kind)
        self._z, self._lbz, self._ubz, self._zinit = [], [], [], []
        self._p, self._params, self._set_params = [], {}, {}
        self._g, self._lbg, self._ubg = [], [], []
        self._nz = self._np = self._ng = 0
        self.cost = ca.SX(0)
        #: optional ∇²cost in z (NLP; see Declaration.cost_hessian), in the order variables were declared
        self.cost_hessian = None
        #: optional ∇cost in z, declared with it (Declaration.cost_gradient)
        self.cost_gradient = None
        self.outputs: dict = {}
        #: where each named variable sits in z
        self.variable_slices: dict = {}
        self._x0 = None
        self._x0_rows = None

    # -- variables and parameters
    def variable(self, name: str, n: int, lb=-np.inf, ub=np.inf, init=0.0) -> ca.SX:
        """n decision variables with bounds and an initial guess (scalars broadcast)."""
        if name in self.variable_slices:
            raise InvalidArgumentError(f"{self.name}: variable {name!r} declared twice")
        v = ca.SX.sym(name, n)
        self.variable_slices[name] = slice(self._nz, self._nz + n)
        self._z.append(v)
        for store, val in ((self._lbz, lb), (self._ubz, ub), (self._zinit, init)):
            store.append(np.broadcast_to(np.asarray(val, float).ravel() if np.ndim(val) else val, (n,)).copy())
        self._nz += n
        return v

    def bound_variable(self, name: str, lb, ub) -> None:
        """Set the bounds of an already declared variable (scalars broadcast)."""
        if name not in self.variable_slices:
            raise InvalidArgumentError(f"{self.name}: no variable {name!r}")
        i = list(self.variable_slices).index(name)
        n = self._lbz[i].size
        for store, val in ((self._lbz, lb), (self._ubz, ub)):
            store[i] = np.broadcast_to(np.asarray(val, float).ravel() if np.ndim(val) else val, (n,)).copy()

    @property
    def decision_vector(self) -> ca.SX:
        """z so far: the variables in the order they were declared."""
        return ca.vertcat(*self._z) if self._z else ca.SX(0, 1)

    @property
    def n_variables(self) -> int:
        """Decision variables declared so far."""
        return self._nz

    @property
    def n_constraints(self) -> int:
        """Constraint rows declared so far (the next row's index)."""
        return self._ng

    def parameter(self, name: str, default, set_normals=None) -> ca.SX:
        """A named parameter with its default value (its size is the default's). ``set_normals``:
        the parameter is the offset vector h of the set {w : set_normals w <= h} (checked non-empty
        whenever it is overridden)."""
        default = np.asarray(default, float).ravel()
        if name in self._params:
            raise InvalidArgumentError(f"parameter {name!r} declared twice")
        if name in RESERVED_NAMES:
            raise InvalidArgumentError(f"parameter name {name!r} is reserved (a CasADi solver argument); "
                                       f"reserved: {sorted(RESERVED_NAMES)}")
        s = ca.SX.sym(name, default.size)
        self._p.append(s)
        self._params[name] = (slice(self._np, self._np + default.size), default)
        self._np += default.size
        if set_normals is not None:
            self._set_params[name] = np.asarray(set_normals, float)
        return s

    def initial_state(self, nx: int) -> tuple[ca.SX, ca.SX]:
        """Decision variable x_0 pinned to the measured-state parameter by equality rows
        (relaxable: Algorithm 2 drops exactly these rows)."""
        x0_p = self.parameter(STATE_PARAMETER, np.zeros(nx))
        x0 = self.variable("x_0", nx)
        self._x0 = slice(self._nz - nx, self._nz)
        start = self._ng
        self.equal(x0 - x0_p)
        self._x0_rows = np.arange(start, self._ng)
        return x0, x0_p

    # -- constraints
    def leq(self, expr, ub) -> None:
        """expr <= ub (row-wise)."""
        self._add(expr, -np.inf, ub)

    def equal(self, expr, value=0.0) -> None:
        """expr == value (row-wise)."""
        self._add(expr, value, value)

    def between(self, lb, expr, ub) -> None:
        """lb <= expr <= ub (row-wise)."""
        self._add(expr, lb, ub)

    def _add(self, expr, lb, ub) -> None:
        expr = ca.vec(ca.SX(expr)) if not isinstance(expr, ca.SX) else ca.vec(expr)
        n = expr.shape[0]
        if n == 0:
            return
        if any(isinstance(v, (ca.SX, ca.MX, ca.DM)) for v in (lb, ub)):
            raise InvalidArgumentError(f"{self.name}: constraint bounds must be numbers; move parameters into "
                                       "the expression (e.g. leq(expr - p, 0))")
        self._g.append(expr)
        lbv = np.broadcast_to(np.asarray(lb, float).ravel() if np.ndim(lb) else lb, (n,)).copy()
        ubv = np.broadcast_to(np.asarray(ub, float).ravel() if np.ndim(ub) else ub, (n,)).copy()
        self._lbg.append(lbv)
        self._ubg.append(ubv)
        self._ng += n

    def build(self, info: dict | None = None, policy_blocks=(), shift=None, semidefinite_cost: bool = False,
              **interface) -> Declaration:
        """Freeze into a Declaration (checked at construction). A builder with an initial state
        yields an MPC declaration, which must define the output ``"u0"``; ``shift`` is its warm
        start one stage later, and ``interface`` the typed fields of ``MPCInterface`` (horizon,
        gain, model, nominal_parameter, proposal_parameter)."""
        mpc = None
        if self._x0 is not None:
            if "u0" not in self.outputs:
                raise DimensionError(f"{self.name}: an MPC declaration must define the output 'u0'")
            if "gain" in interface and interface["gain"] is not None:
                interface["gain"] = np.array(interface["gain"], float)
            if "model" in interface and interface["model"] is not None:
                interface["model"] = tuple(np.array(M, float) for M in interface["model"])
            mpc = MPCInterface(state_variable=self._x0, state_rows=self._x0_rows,
                               nx=self._x0.stop - self._x0.start, nu=int(self.outputs["u0"].shape[0]),
                               policy_blocks=tuple(policy_blocks),
                               shift=None if shift is None else np.asarray(shift, dtype=np.int64), **interface)
        elif interface:
            raise InvalidArgumentError(f"{self.name}: {sorted(interface)} describe a receding-horizon controller; "
                                       "this declaration has no initial state")
        cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0)  # noqa: E731
        return Declaration(
            name=self.name, kind=self.kind,
            z=ca.vertcat(*self._z), p=ca.vertcat(*self._p) if self._p else ca.SX(0, 1), f=ca.SX(self.cost),
            g=ca.vertcat(*self._g) if self._g else ca.SX(0, 1),
            lbg=cat(self._lbg), ubg=cat(self._ubg), lbz=cat(self._lbz), ubz=cat(self._ubz),
            parameters=dict(self._params), outputs=dict(self.outputs), mpc=mpc, z_init=cat(self._zinit),
            info=dict(info or {}), set_parameters=dict(self._set_params), cost_hessian=self.cost_hessian,
            cost_gradient=self.cost_gradient, semidefinite_cost=bool(semidefinite_cost),
        )


def quad(x, M) -> ca.SX:
    """x^T M x for an SX vector and a numeric matrix."""
    return ca.mtimes([x.T, ca.DM(M), x])
