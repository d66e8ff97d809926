"""A compiled, warm-started DAQP solver for one declaration ("daqp-warm"): the real-time backend.

CasADi's daqp interface sets the problem up again at every call (dense copies of H and A, the
Cholesky factor of H, the transformed constraint matrix M = A R^-1, a cold working set). In our
declarations H never changes between solves, and A changes only when a learned set does: the
measured state moves only the linear term and the constraint bounds. This backend writes C that

* holds H, A and the affine maps p -> (f, bounds) as constants (extracted exactly from the
  declaration, which is quadratic in z and affine in p), and A(p) = A0 + Σ p_j A_j for the
  parameters that enter the constraint matrix (a box W's offsets multiply the multipliers of the
  LP-dual rows), as the sparse triplets of the entries that move;
* gives DAQP a row on one variable as a simple bound and a row parallel to another as that row's
  other side (``row_targets``; their p-affine offsets folded by max / min at each solve), so that
  a solve's products run over the rows that remain (the catch QP of Ch. 9: 52 of its 208);
* calls ``setup_daqp`` once, then per solve only ``update_ldp(UPDATE_v | UPDATE_d)`` (two
  matrix-vector products) and ``daqp_solve`` from the previous working set (a warm start);
* when a matrix parameter changed since the previous solve (a learned set was updated), rebuilds
  A in place, re-factors with ``update_ldp(UPDATE_M | ...)`` and starts that solve cold; the
  count is ``WarmDaqpSolver.matrix_updates``;
* returns z, g(z; p) for every declared row and the objective including its p-dependent constant,
  and computes the residual certificate over them in the same C, so the Solution is the same
  object the interpreted solver returns.

A warm solve that ends other than optimal or certified infeasible is solved again at once from a
cold working set (``cold_retries``), before any fallback, and the next solve starts cold too.
DAQP's infeasibility exit is its dual certificate, as in the interpreted daqp path; two rows whose
folded bounds cross beyond rounding are a certificate of their own, returned before DAQP runs. A
success whose residual fails is "inaccurate" and, like every solver here, falls back to an
interpreted HiGHS re-solve.
"""

from __future__ import annotations

import ctypes
import os
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import BackendError, CodegenUnsupportedError, InvalidArgumentError, NotAQPError
from ..solvers.qp import (
    DAQP_PRIMAL_TOL,
    DENSE_MAX_ENTRIES,
    PackedSolver,
    Solution,
    Status,
    definite_cost,
    is_large_qp,
)
from .compile import GeneratedSources, build, check_library_hash, library_hash, output_folder
from .harness import harness_dir

__all__ = ["extract_qp", "matrix_parameters", "generate_warm", "warm_source", "WarmDaqpSolver", "compile_warm_solver",
           "compile_solver", "compile_bank", "WARM_PLUGIN", "row_targets", "daqp_constraints"]

WARM_PLUGIN = "daqp-warm"
_INF = 1e30  # DAQP_INF
_EXIT = {-1: Status.INFEASIBLE}  # DAQP exit flags other than success (1, 2)


def matrix_parameters(d) -> list[str]:
    """Parameters that enter the constraint matrix (e.g. a box W's offsets multiply the dual
    multipliers of the LP-dual rows, so a learned support changes A). The warm backend updates
    A in place when one of them changes (DAQP's ``update_ldp(UPDATE_M)``) and starts that solve
    cold. Raises NotAQPError for a parameter that enters the Hessian."""
    H = ca.hessian(definite_cost(d), d.z)[0]
    Jg = ca.jacobian(d.g, d.z)
    out = []
    for name, (sl, _) in d.parameters.items():
        sym = d.p[sl.start:sl.stop]
        if ca.depends_on(H, sym):
            raise NotAQPError(f"{d.name}: parameter {name!r} enters the Hessian; the warm backend needs it constant")
        if ca.depends_on(Jg, sym):
            out.append(name)
    return out


def extract_qp(d) -> dict:
    """min ½ z'Hz + (f0 + Fp p)'z + c(p) s.t. lbg <= A(p) z + b0 + Bp p <= ubg, lbz <= z <= ubz,
    with A(p) = A0 + Σ_j p_j A_j over the entries j of the matrix parameters (``AP``: a list of
    (j, A_j)). The cost is ``definite_cost(d)`` (DAQP needs a definite Hessian)."""
    f = definite_cost(d)
    z0, p0 = np.zeros(d.n_z), np.zeros(d.n_p)
    H = ca.hessian(f, d.z)[0]
    Jg = ca.jacobian(d.g, d.z)
    grad = ca.gradient(f, d.z)
    fun = ca.Function("qp_data", [d.z, d.p], [H, Jg, ca.jacobian(grad, d.p), ca.jacobian(d.g - ca.mtimes(Jg, d.z), d.p),
                                             ca.hessian(f, d.p)[0], grad, d.g, f, ca.gradient(f, d.p)])
    H_, A_, Fp, Bp, Pp, f0, b0, c0, q = (np.asarray(v, float) for v in fun(z0, p0))
    jac = ca.Function("A_of_p", [d.p], [ca.substitute(Jg, d.z, ca.DM(z0))])
    AP = []
    for name in matrix_parameters(d):
        sl = d.parameters[name][0]
        for j in range(sl.start, sl.stop):
            e = np.zeros(d.n_p)
            e[j] = 1.0
            Aj = np.asarray(jac(e), float) - A_
            if np.any(Aj):
                AP.append((j, Aj))
    # the declaration must be a QP with p-affine data: check at a random (z, p)
    rng = np.random.default_rng(1)
    zr, pr = rng.normal(size=d.n_z), rng.normal(size=d.n_p)
    H2, A2, Fp2, Bp2, Pp2, _, g2, f2, _ = (np.asarray(v, float) for v in fun(zr, pr))
    A_pr = A_ + sum((pr[j] * Aj for j, Aj in AP), np.zeros_like(A_))
    for a, b in ((H_, H2), (A_pr, A2), (Fp, Fp2), (Pp, Pp2)):
        if not np.allclose(a, b, rtol=0, atol=1e-12):
            raise NotAQPError(f"{d.name}: not a QP with data affine in the parameters")
    f0, b0, q = f0.ravel(), b0.ravel(), q.ravel()
    f_pred = 0.5 * zr @ H_ @ zr + (f0 + Fp @ pr) @ zr + c0.item() + q @ pr + 0.5 * pr @ Pp @ pr
    if not np.isclose(f_pred, f2.item(), rtol=1e-9, atol=1e-9):
        raise NotAQPError(f"{d.name}: the objective has z-p cross terms beyond f0 + Fp p")
    if not np.allclose(A_pr @ zr + b0 + Bp @ pr, g2.ravel(), atol=1e-9):
        raise NotAQPError(f"{d.name}: g is not affine in z with p-affine data")
    return {"H": H_, "A": A_, "AP": AP, "f0": f0, "Fp": Fp, "c0": c0.item(), "q": q, "Pp": Pp, "b0": b0, "Bp": Bp}


def _int_arr(name, a) -> str:
    vals = ",".join(str(int(v)) for v in np.ravel(a)) or "0"
    return f"static const int {name}[{max(np.size(a), 1)}] = {{{vals}}};\n"


def _arr(name, a) -> str:
    """A constant array of DAQP's real type (c_float: double, or float in a single-precision export)."""
    vals = ",".join(repr(float(v)) for v in np.ravel(a)) or "0"
    return f"static const c_float {name}[{max(np.size(a), 1)}] = {{{vals}}};\n"


def _csr(name, M) -> str:
    """A matrix as compressed rows (NAME_PTR, NAME_IDX, NAME_VAL): the parameter maps are mostly
    zeros (a row of g depends on a few offsets), and dense products over them dominated a solve."""
    M = np.atleast_2d(np.asarray(M, float))
    ptr, idx, val = [0], [], []
    for row in M:
        nz = np.flatnonzero(row)
        idx += nz.tolist()
        val += row[nz].tolist()
        ptr.append(len(idx))
    return _int_arr(f"{name}_PTR", ptr) + _int_arr(f"{name}_IDX", idx) + _arr(f"{name}_VAL", val)


def _bound(v):
    return np.clip(np.where(np.isfinite(v), v, np.sign(v) * _INF), -_INF, _INF)


def generate_warm(declaration, out_dir) -> GeneratedSources:
    """Write ``<name>.c`` for the warm-started DAQP solver of ``declaration`` (atomically)."""
    d = declaration
    digest = library_hash(d, WARM_PLUGIN, _TEMPLATE_VERSION)
    name = f"{d.name}_daqpwarm_{digest}"
    out_dir = output_folder(out_dir, f"{name}.c")
    c_file = out_dir / f"{name}.c"
    if c_file.exists():
        return GeneratedSources(name, digest, c_file, WARM_PLUGIN)
    src = warm_source(d, "casadi_rmpc_warm", "casadi_rmpc_library_hash", digest)
    fd, tmp = tempfile.mkstemp(suffix=".c", prefix=f".{name}.", dir=out_dir)
    with os.fdopen(fd, "w") as fh:
        fh.write(src)
    os.replace(tmp, c_file)
    return GeneratedSources(name, digest, c_file, WARM_PLUGIN)


def row_targets(A: np.ndarray, equality, fixed_rows=()) -> tuple[np.ndarray, np.ndarray]:
    """Where each general row of A (n_g x n_z) goes in DAQP's constraints, and with what scale.

    A row with one nonzero entry a_ij (lbg <= a_ij z_j + b(p) <= ubg: an input box, the tube's
    constraint on the initial nominal state) is a bound on z_j, (lbg - b(p)) / a_ij: DAQP treats
    simple bounds without a row of M. A row parallel to an earlier one (a_i = c a_k: the two
    faces of a box, -ē <= h and ē <= h') is the other side of that row. Both are folded by max /
    min, so such rows leave the O(n_g n_z) products of every solve. Equalities and rows whose
    entries move with a matrix parameter (``fixed_rows``) stay rows of their own.

    Returns (target, scale): target j < n_z for a bound on z_j, else n_z + the index of the row
    kept; row i is scale_i times its target's row (e_j for a bound)."""
    n_g, n_z = A.shape
    target, scale = np.empty(n_g, int), np.ones(n_g)
    kept, seen, fixed = 0, {}, set(fixed_rows)
    for i in range(n_g):
        nz = np.flatnonzero(A[i])
        own = bool(equality[i]) or i in fixed or len(nz) == 0
        if not own and len(nz) == 1:
            target[i], scale[i] = nz[0], A[i, nz[0]]
            continue
        if not own:  # the normalized row, to 12 digits, finds a parallel candidate; exactness is checked
            key = (int(nz[0]), tuple(np.round(A[i] / A[i, nz[0]], 12)))
            k = seen.get(key)
            if k is not None:
                c = A[i, nz[0]] / A[k, nz[0]]
                if np.allclose(A[i], c * A[k], rtol=0, atol=1e-14 * np.abs(A[i]).max()):
                    target[i], scale[i] = target[k], c
                    continue
            seen.setdefault(key, i)
        target[i], kept = n_z + kept, kept + 1
    return target, scale


def _layout(d, q) -> tuple:
    """DAQP's constraints for declaration d with QP data q: (target, scale) of ``row_targets``, the
    kept rows (each by its own index in g) and A(p)'s moving entries as (flat index into the kept
    rows, parameter j, value) triplets."""
    nz = d.n_z
    moving = {int(k) // nz for _, Aj in q["AP"] for k in np.flatnonzero(Aj.ravel())} if nz else set()
    target, scale = row_targets(q["A"], d.lbg == d.ubg, moving)
    keep = np.array([np.flatnonzero(target == t)[0] for t in range(nz, int(target.max(initial=nz - 1)) + 1)], int)
    row_of = {int(i): r for r, i in enumerate(keep)}
    trip = [(row_of[int(k) // nz] * nz + int(k) % nz, j, float(Aj.ravel()[k]))
            for j, Aj in q["AP"] for k in np.flatnonzero(Aj.ravel())]
    return target, scale, keep, trip


def daqp_constraints(d) -> int:
    """How many constraints DAQP is given for declaration d: its n_z simple bounds plus the general
    rows kept (``row_targets``): what a static arena for DAQP's setup is sized by."""
    return d.n_z + len(_layout(d, extract_qp(d))[2])


#: DAQP's primal tolerance in a float build (warm_solver.in.c's WARM_PRIMAL_TOL): on its unit rows
FLOAT_PRIMAL_TOL = 1e-4
#: the certificate's tolerance in a float build (the export's RESIDUAL_TOL there, at least): float's
#: epsilon is 1.2e-7, so a row of terms in the hundreds is evaluated to about 1e-5
FLOAT_RESIDUAL_TOL = 1e-4


def float_margins(H, A) -> np.ndarray:
    """How far a float build moves each of DAQP's constraints (the simple bounds, then the kept rows
    ``A``) inward: DAQP's primal tolerance on its normalized row a' R^-1 / |a' R^-1|, in the row's
    own units, i.e. FLOAT_PRIMAL_TOL sqrt(a' H^-1 a), twice over for rounding. The float answer
    then satisfies the declaration's rows, so the certificate holds where the double one does; a
    state feasible only within the margin of X's boundary is called infeasible instead."""
    nz = np.shape(H)[0]
    rows = np.vstack([np.eye(nz), np.reshape(A, (-1, nz))])
    ev, V = np.linalg.eigh(0.5 * (np.asarray(H, float) + np.asarray(H, float).T))
    W = rows @ V / np.sqrt(np.maximum(ev, ev.max() * 1e-12))
    return 2 * FLOAT_PRIMAL_TOL * np.linalg.norm(W, axis=1)


def warm_source(d, prefix: str, hash_symbol: str, digest: str, include: str = "daqp/", preamble: str = "") -> str:
    """The C of the warm-started DAQP solver of declaration ``d``: functions ``<prefix>_init``,
    ``_solve``, ``_residual``, ``_reset``, ``_sizes``, ``_matrix_updates`` and ``<hash_symbol>()``; DAQP's headers
    from ``include`` (the CasADi wheel's ``daqp/``, or an export's own copy). Shared by the
    compiled backend and the self-contained export (``codegen.export``), so both solve the same C.
    Single-variable rows are passed to DAQP as simple bounds and parallel rows as one two-sided
    row (``row_targets``); g is returned for every row of the declaration."""
    q = extract_qp(d)
    nz, ng, npar = d.n_z, d.n_g, d.n_p
    target, scale, keep, trip = _layout(d, q)
    ngr = len(keep)
    eq = (d.lbz == d.ubz).tolist() + (d.lbg == d.ubg)[keep].tolist()
    mp = sorted({j for j, _ in q["AP"]})
    crows = sorted({t[0] // nz for t in trip}) if nz else []  # kept rows whose A entries move
    includes = "".join(f'#include "{include}{h}"\n' for h in ("api.h", "utils.h", "auxiliary.h"))
    src = [f"/* {prefix}: warm-started DAQP for declaration {d.name} (casadi_rmpc, generated) */\n", preamble,
           "#include <float.h>\n#include <math.h>\n#include <string.h>\n", includes,
           "#ifdef DAQP_SINGLE_PRECISION\n#define REAL_EPS FLT_EPSILON\n#else\n#define REAL_EPS DBL_EPSILON\n#endif\n",
           f"#define NZ {nz}\n#define NG {ng}\n#define NGR {ngr}\n#define NP {npar}\n#define NAP {len(trip)}\n"
           f"#define NMP {len(mp)}\n#define PRIMAL_TOL {DAQP_PRIMAL_TOL!r}\n#define FLOAT_PRIMAL_TOL {FLOAT_PRIMAL_TOL!r}\n"
           f"#define FLOAT_RESIDUAL_TOL {FLOAT_RESIDUAL_TOL!r}\n",
           "#ifdef DAQP_SINGLE_PRECISION\n", _arr("FLOAT_MARGIN", float_margins(q["H"], q["A"][keep])), "#endif\n",
           _arr("H", q["H"]), _arr("A", q["A"][keep]),  # A row-major (numpy C order) as DAQP expects
           _int_arr("AP_IDX", [t[0] for t in trip]), _int_arr("AP_P", [t[1] for t in trip]),
           _arr("AP_VAL", [t[2] for t in trip]), _int_arr("MP", mp),
           f"#define NCR {len(crows)}\n", _int_arr("CROWS", crows), _arr("PDEF", d.pack()),
           _arr("F0", q["f0"]), _csr("FP", np.reshape(q["Fp"], (nz, npar))), _arr("B0", q["b0"]),
           _csr("BP", np.reshape(q["Bp"], (ng, npar))), _arr("QV", q["q"]), _csr("PP", np.reshape(q["Pp"], (npar, npar))),
           f"static const c_float C0 = {q['c0']!r};\n",
           _arr("LB", _bound(np.concatenate([d.lbz, d.lbg]))), _arr("UB", _bound(np.concatenate([d.ubz, d.ubg]))),
           _int_arr("TGT", target), _arr("SCL", scale),
           f"static const int EQ[{nz + ngr}] = {{{','.join(str(int(e)) for e in eq)}}};\n",
           _TEMPLATE.replace("PREFIX", prefix).replace("LIBHASH", hash_symbol).replace("HASH", digest)]
    return "".join(src)


#: the generated C's layout: part of every warm library's hash, so a library generated by an
#: older template is never loaded as this one (2: sparse parameter maps; 3: DAQP's c_float throughout; 4: H and a fixed A used in place;
#: 5: single-variable rows as parametric simple bounds, parallel rows as one two-sided row; 6: float
#: accumulators, tolerances, margins and refinement in a float build; only the moving rows of A in RAM)
_TEMPLATE_VERSION = {"warm_template": 7}

#: the invariant C (real C, read from the harness folder: ``codegen/warm_solver.in.c``), after its
#: first comment, which says what it is
_TEMPLATE = "\n" + (harness_dir() / "warm_solver.in.c").read_text().split("*/", 1)[1].lstrip("\n")


class WarmDaqpSolver(PackedSolver):
    """``solve(x, **params)`` with QPSolver's signature and Solution; warm-started between calls.

    The workspace is global to the loaded library: instances of the same library share the
    working set. That affects speed only (a working set is just where DAQP starts), not answers."""

    def __init__(self, library, declaration, *, warm: bool = True, residual_tol: float = 1e-6,
                 fallback: str | None = "highs"):
        expected = library_hash(declaration, WARM_PLUGIN, _TEMPLATE_VERSION)
        d = declaration
        self.matrix_parameters = matrix_parameters(d)
        lib = check_library_hash(library, expected)
        super().__init__(d, residual_tol=residual_tol, fallback=fallback)
        self.library, self.hash = Path(library), expected
        self.warm = bool(warm)
        if lib.casadi_rmpc_warm_init() < 0:
            raise BackendError(f"{self.library.name}: DAQP setup failed (is H positive definite?)")
        self._reset = lib.casadi_rmpc_warm_reset
        self._updates = lib.casadi_rmpc_warm_matrix_updates
        self._updates.restype = ctypes.c_long
        self._residual = lib.casadi_rmpc_warm_residual
        self._residual.restype = ctypes.c_double
        self._solve = lib.casadi_rmpc_warm_solve
        self._solve.restype = ctypes.c_int
        dp = ctypes.POINTER(ctypes.c_double)
        self._solve.argtypes = [dp, dp, dp, dp, ctypes.POINTER(ctypes.c_int), ctypes.c_int]
        self._p = np.zeros(d.n_p)
        self._obj = np.zeros(1)
        self._iters = ctypes.c_int(0)
        self._args = (self._p.ctypes.data_as(dp), self._zg.ctypes.data_as(dp),
                      self._zg[d.n_z:].ctypes.data_as(dp), self._obj.ctypes.data_as(dp), ctypes.byref(self._iters))
        #: warm solves that failed and were solved again from a cold working set
        self.cold_retries = 0
        self.prepare_fallback()

    def reset(self) -> None:
        """Forget the working set: the next solve starts cold."""
        self._reset()

    @property
    def matrix_updates(self) -> int:
        """How many solves re-factored the constraint matrix because a matrix parameter changed
        (shared by every instance of the same library)."""
        return int(self._updates())

    def _primal_residual(self) -> float:
        """The certificate's residual as the C solve computed it (the same max violation of
        lbz <= z <= ubz and lbg <= g <= ubg, over the z and g it returned)."""
        return self._residual()

    def _solve_primary(self, p: np.ndarray) -> Solution:
        self._p[:] = p
        t = time.perf_counter()
        flag = self._solve(*self._args, int(self.warm))
        raw = f"daqp-warm:{flag}"
        status, resid = self._certify(flag in (1, 2))
        if self.warm and status is not Status.OPTIMAL and flag != -1:
            # a warm start that did not finish (iteration limit, cycling) or whose answer fails its
            # certificate: the same data from a cold working set, before any fallback (a working
            # set carried over from a distant state can stall DAQP where a cold start converges)
            self.cold_retries += 1
            self._reset()
            flag = self._solve(*self._args, 0)
            raw = f"{raw}, cold retry:{flag}"
            status, resid = self._certify(flag in (1, 2))
        elapsed = time.perf_counter() - t
        if status is None:
            status = _EXIT.get(flag, Status.FAILED)
        return self._solution(status, p, self._obj[0], resid, elapsed, raw, WARM_PLUGIN, iterations=self._iters.value)


def compile_warm_solver(declaration, out_dir, *, warm: bool = True, **kwargs) -> WarmDaqpSolver:
    """generate + build + load (each skipped when its output exists)."""
    return WarmDaqpSolver(build(generate_warm(declaration, out_dir)), declaration, warm=warm, **kwargs)


def compile_solver(declaration, out_dir, plugin: str | None = None, **kwargs):
    """The default compile path: the real-time backend for LP/QP (warm-started DAQP, its matrices
    compiled as constants and updated in place when a learned set changes them) and CasADi's
    generated nlpsol for NLP (``plugin``: ipopt, sqpmethod or fatrop); a QP whose cost is only
    semidefinite (a safety filter) gets CasADi's generated DAQP with its proximal iterations. A QP
    above ``solvers.qp.DENSE_MAX_ENTRIES`` (a disturbance-feedback QP beyond the plane) is refused
    with CodegenUnsupportedError (``plugin="daqp"`` forces the dense backend)."""
    from ..formulations.declaration import Declaration, ProblemKind
    from .compile import compile_casadi_solver

    if not isinstance(declaration, Declaration):
        raise InvalidArgumentError(f"compile_solver needs a Declaration (from casadi_rmpc.formulations or "
                                   f"trajopt); got {type(declaration).__name__}")
    if declaration.kind is ProblemKind.NLP:
        return compile_casadi_solver(declaration, out_dir, plugin, **kwargs)
    if declaration.semidefinite_cost:
        # the warm backend factors H once and updates DAQP's factors in place, which its proximal
        # iterations (needed for a singular H) do not allow: CasADi's generated daqp, proximal
        return compile_casadi_solver(declaration, out_dir, "daqp", **kwargs)
    if plugin not in (None, WARM_PLUGIN, "daqp"):
        raise InvalidArgumentError(f"compile_solver builds the warm DAQP backend for QPs; for plugin {plugin!r} "
                                   "use compile_casadi_solver")
    if plugin is None and is_large_qp(declaration):
        # The warm backend writes H and A R^-1 as dense C constants (n_g x n_z doubles). CasADi's
        # generated OSQP keeps A sparse but only calls the same library as the interpreted solver:
        # on the 4-state chain's disturbance-feedback QP (1778 x 3318) it took 296 s to build and
        # solved in the same 12 ms, so it is not offered as the real-time form.
        raise CodegenUnsupportedError(
            f"compile_solver: {declaration.name} has n_z = {declaration.n_z} and n_g = {declaration.n_g} "
            f"({declaration.n_z * declaration.n_g:.2g} entries, above solvers.qp.DENSE_MAX_ENTRIES = "
            f"{DENSE_MAX_ENTRIES:.0e}); the real-time backend is dense DAQP. Solve it with QPSolver(d) (sparse "
            "OSQP by default), or pass plugin='daqp' to force the dense backend")
    return compile_warm_solver(declaration, out_dir, **kwargs)


def compile_bank(bank, out_dir, plugin: str | None = None, **kwargs):
    """A DeclarationBank (or a list of declarations) compiled as a whole: one ``compile_solver``
    library per member, returned as a ``solvers.SolverBank`` with the bank's labels."""
    from ..solvers.bank import SolverBank

    labels = getattr(bank, "labels", None)
    return SolverBank([compile_solver(d, out_dir, plugin, **kwargs) for d in bank], labels)

