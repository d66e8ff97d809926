"""Moving-horizon estimation by real-time iteration: Gauss-Newton QPs per sample until the NLP's
primal residual is small.

``MHERTISolver(layout)`` takes the estimator of ``mhe.moving_horizon_estimator`` and builds, once,
the NLP linearized at a guess z̄ (the previous window's solution shifted one interval, which
``runtime.MHEObserver`` passes as ``z_init``) as a QP, in one of two forms:

* sparse, for this library's stage kernel (``qp_solver="riccati"``, what the default "auto" picks
  where a C compiler is found): one CasADi function of the stages' data (``stage_qp.StageLayout``)
  and, in C, one Riccati recursion over the N stages and a dual active set on the bounds
  (``stage_qp``), O(N (2 n_x)^3) a QP. Compiled (``compile_mhe_rti``), the data function, the
  kernel and a driver form one library, and a whole sample, QPs and residuals, is one C call.
  On the cart-pole (N = 20) it gives the condensed DAQP's estimates at a seventh to a ninth of
  its time per update (``scenarios/mhe_cartpole``);
* condensed onto q = (Δw_0..Δw_{N-1}, Δx_0) (``condensing.condense`` with a free x_0: its arrival
  cost holds it), dense in N n_x + n_x variables, solved by DAQP or qrqp: one CasADi function
  ``mhe_rti_step(z̄, p) -> z⁺, λ_A, λ_q``, z⁺ = z̄ + T q + t, whose C compiles into one library with
  the KKT residual function; or the sparse QP by HPIPM (interpreted).

A sample's status is earned like the NLP's: the iteration repeats (at most ``max_iterations``,
default 3) until the NLP's primal residual, the dynamics gaps and the w, v bounds included, is at
most ``primal_tol``. Then the estimate is consistent with the model and the noise bounds, which
is the bounded MHE's promise; the status is optimal when the stationarity residual is within
``kkt_tol`` too, and inaccurate (a consistent iterate, not yet the NLP's minimizer) otherwise.
``MHEObserver`` takes inaccurate estimates as estimates (``accept_inaccurate``).
"""

from __future__ import annotations

import hashlib
import shutil
import time
from pathlib import Path

import casadi as ca
import numpy as np

from .._validate import as_positive_int, as_vector
from ..codegen.compile import GeneratedSources, build, check_library_hash, library_hash, write_generated
from ..errors import CodegenUnsupportedError, InvalidArgumentError, SolverError
from ..solvers.buffered import BufferedFunction
from ..solvers.solution import Solution, Status
from .condensing import condense, flatten, kkt_function, unflatten
from .mhe import MHELayout
from .rti import _QP_OPTIONS
from .stage_qp import (
    STAGE_QP_STATUS,
    STAGE_RTI_STATUS,
    StageLayout,
    StageQPKernel,
    StageRTI,
    build_stage_qp_kernel,
    rows_by_stage,
    rti_source,
    stage_of,
)
from .stage_qp import TOLERANCE as STAGE_QP_TOLERANCE

__all__ = ["MHERTIScheme", "MHERTISolver", "compile_mhe_rti", "MHE_QP_SOLVERS"]

#: the NLP's largest constraint violation (dynamics gaps, w and v bounds) an estimate may keep (the
#: residual check of every other solver here, ``PackedSolver(residual_tol=1e-6)``)
PRIMAL_TOL = 1e-6
#: its stationarity residual for the status optimal
KKT_TOL = 1e-6


#: the QP solvers of the step: DAQP / qrqp on the QP condensed onto (w, x_0), HPIPM on the sparse
#: QP (the stages' Riccati recursion, no condensing, interior point), or "riccati": the sparse QP
#: by this library's C kernel (``stage_qp``: Riccati recursion and a dual active set)
MHE_QP_SOLVERS = ("daqp", "qrqp", "hpipm", "riccati")
#: what HPIPM reads for an infinite bound of a step (CasADi's default, 1e8, left its interior point
#: at its iteration limit on the cart-pole's QPs, whose answers were right; 1e5 converges in 4
#: iterations). A step that reaches half of it is refused (``MHERTISolver``): the bound was active
HPIPM_INF = 1e5
#: HPIPM's options: its robust mode at its own tolerances (its answers matched OSQP's at 1e-10 to
#: 4e-12 on the cart-pole's QPs)
_HPIPM_OPTIONS = {"hpipm": {"mode": "robust"}, "inf": HPIPM_INF, "error_on_fail": True}


class MHERTIScheme:
    """The step and KKT functions of one estimator's real-time iteration (module docstring).

    ``qp_solver``: "riccati" keeps the QP sparse for the stage kernel (module docstring); "daqp"
    and "qrqp" solve the Gauss-Newton QP condensed onto q = (Δw_0..Δw_{N-1}, Δx_0)
    (``condensing.condense``, x_0 free), a dense QP of N n_x + n_x variables; "hpipm" solves it
    sparse, by the stages' Riccati recursion, in the order HPIPM reads ([x_0 w_0 x_1 w_1 .. x_N],
    each stage's dynamics gap before its own rows), interpreted only (``compile_mhe_rti`` says
    why). "auto" (default): "riccati" when a C compiler is found (the kernel is C even when the
    rest runs interpreted), else "daqp"; ``choice`` records which and why."""

    def __init__(self, layout: MHELayout, *, qp_solver: str = "auto", regularization: float = 1e-8):
        if not isinstance(layout, MHELayout):
            raise InvalidArgumentError(f"MHERTIScheme needs the MHELayout of moving_horizon_estimator; got "
                                       f"{type(layout).__name__}")
        if qp_solver not in MHE_QP_SOLVERS + ("auto",):
            raise InvalidArgumentError(f"qp_solver {qp_solver!r} unknown; valid: {list(MHE_QP_SOLVERS + ('auto',))}")
        if qp_solver == "auto":
            compiler = shutil.which("gcc") is not None
            qp_solver = "riccati" if compiler else "daqp"
            self.choice = {"requested": "auto", "qp_solver": qp_solver,
                           "why": "the stage kernel (a C compiler is found)" if compiler else
                           "no C compiler for the stage kernel: the condensed QP by DAQP"}
        else:
            self.choice = {"requested": qp_solver, "qp_solver": qp_solver, "why": "given"}
        if not (np.isfinite(regularization) and regularization >= 0):
            raise InvalidArgumentError(f"regularization must be >= 0; got {regularization!r}")
        self.layout, self.declaration = layout, layout.declaration
        self.qp_solver, self.regularization = qp_solver, float(regularization)
        # the dynamics are the estimator's first N nx rows (moving_horizon_estimator declares them first)
        self._dynamics = np.arange(layout.N * layout.nx)
        if qp_solver == "hpipm":
            self._build_sparse()
        elif qp_solver == "riccati":
            self._build_staged()
        else:
            self._build_condensed()

    def _build_condensed(self) -> None:
        d, L = self.declaration, self.layout
        pieces, self.m, self.nq, _ = condense(d, L.x_index, L.w_index, np.zeros(0, int), self._dynamics,
                                              free_initial=True, regularization=self.regularization)
        flat, sparsity = flatten(pieces)
        prepare = ca.Function("mhe_rti_prepare", [d.z, d.p], [flat])
        zb, pp = ca.MX.sym("z_bar", d.n_z), ca.MX.sym("p", d.n_p)
        P = unflatten(prepare(zb, pp), sparsity)
        qp_args = {"h": ca.densify(P["H"]), "g": P["g0"], "lbx": P["lbq"], "ubx": P["ubq"]}
        if self.m:
            qp_args.update(a=ca.densify(P["A"]), lba=P["lbA"], uba=P["ubA"])
        qp = ca.conic("mhe_rti_qp", self.qp_solver, {"h": ca.Sparsity.dense(self.nq, self.nq),
                                                     "a": ca.Sparsity.dense(self.m, self.nq)},
                      _QP_OPTIONS[self.qp_solver])
        r = qp(**qp_args)
        z_new = zb + ca.mtimes(P["T"], r["x"]) + P["t"]
        self.step_fn = ca.Function("mhe_rti_step", [zb, pp], [z_new, r["lam_a"], r["lam_x"]],
                                   ["z_bar", "p"], ["z_new", "lam_a", "lam_q"])
        self.kkt_fn = kkt_function(d, pieces, self.m, self.nq, "mhe_rti_kkt")

    def _stage_orders(self):
        """(z in HPIPM's stage order, g in it): every row that is not a dynamics gap goes to the one
        stage whose variables it reads (a row reading two stages is refused: HPIPM's rows are per stage)."""
        d, L = self.declaration, self.layout
        z_order = np.concatenate([np.r_[L.x_index[k], L.w_index[k]] for k in range(L.N)] + [L.x_index[L.N]])
        rows, cols = (np.asarray(v, int) for v in ca.jacobian(d.g, d.z).sparsity().get_triplet())
        by_stage = rows_by_stage(stage_of(d.n_z, L.x_index, L.w_index), rows, cols,
                                 range(self._dynamics.size, d.n_g), L.N)
        nx = L.nx
        g_order = np.concatenate([np.r_[np.arange(k * nx, (k + 1) * nx), by_stage[k]] for k in range(L.N)]
                                 + [np.asarray(by_stage[L.N], int)]).astype(int)
        return z_order.astype(int), g_order

    def _build_sparse(self) -> None:
        d = self.declaration
        zo, go = self._stage_orders()
        zl, gl = zo.tolist(), go.tolist()
        J = ca.jacobian(d.g, d.z)
        H = ca.hessian(d.f, d.z)[0] + self.regularization * ca.SX.eye(d.n_z)
        grad, g = ca.gradient(d.f, d.z), d.g
        self.linearize_fn = linearize = ca.Function("mhe_rti_linearize", [d.z, d.p],
                                [H[zl, zl], grad[zl], J[gl, zl], d.lbg[go] - g[gl], d.ubg[go] - g[gl],
                                 d.lbz[zo] - d.z[zl], d.ubz[zo] - d.z[zl]])
        zb, pp = ca.MX.sym("z_bar", d.n_z), ca.MX.sym("p", d.n_p)
        Hs, gs, As, lba, uba, lbx, ubx = linearize(zb, pp)
        qp = ca.conic("mhe_rti_qp", "hpipm", {"h": Hs.sparsity(), "a": As.sparsity()}, _HPIPM_OPTIONS)
        r = qp(h=Hs, g=gs, a=As, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        z_inv, g_inv = np.argsort(zo).tolist(), np.argsort(go).tolist()
        self.m, self.nq = d.n_g, d.n_z
        self.step_fn = ca.Function("mhe_rti_step", [zb, pp], [zb + r["x"][z_inv], r["lam_a"][g_inv], r["lam_x"][z_inv]],
                                   ["z_bar", "p"], ["z_new", "lam_a", "lam_q"])
        self.kkt_fn = self._sparse_kkt(J)

    def _build_staged(self) -> None:
        d, L = self.declaration, self.layout
        self.stages = StageLayout.of(d, L.x_index, L.w_index, self._dynamics.reshape(L.N, L.nx),
                                     regularization=self.regularization)
        self.m, self.nq = d.n_g, d.n_z
        self.step_fn = self.stages.data_function
        self.kkt_fn = self._sparse_kkt(ca.jacobian(d.g, d.z))

    def _sparse_kkt(self, J) -> ca.Function:
        """The NLP's own KKT residual for a QP kept sparse: T = I, every row of g (the QP's
        multipliers are the NLP's)."""
        d = self.declaration
        return kkt_function(d, {"T": ca.SX.eye(d.n_z), "A": J}, d.n_g, d.n_z, "mhe_rti_kkt")

    def functions(self) -> list:
        """The functions a compiled library holds: the step and the KKT residual."""
        return [self.step_fn, self.kkt_fn]

    def size(self) -> dict:
        """Sizes of the step's QP (condensed, or the sparse one HPIPM solves)."""
        return {"variables": self.nq, "constraints": self.m, "nlp_variables": self.declaration.n_z,
                "qp_solver": self.qp_solver, "choice": self.choice}


def _library_hash(scheme: MHERTIScheme) -> str:
    if scheme.qp_solver == "riccati":  # the kernel's and the driver's C are part of the library
        source = hashlib.sha256(rti_source(scheme.stages).encode()).hexdigest()[:16]
        qp_options = {"tolerance": STAGE_QP_TOLERANCE, "source": source}
    else:
        qp_options = _HPIPM_OPTIONS if scheme.qp_solver == "hpipm" else _QP_OPTIONS[scheme.qp_solver]
    return library_hash(scheme.declaration, f"mhe-rti-{scheme.qp_solver}",
                        {"regularization": scheme.regularization, "layout": "mhe-rti-v1", "qp": qp_options})


def compile_mhe_rti(scheme: MHERTIScheme, out_dir, compiler: str = "gcc") -> Path:
    """The C of ``scheme.functions()`` as one library (named by a hash of the declaration and the
    QP solver), built and returned; reused when it exists intact."""
    if not isinstance(scheme, MHERTIScheme):
        raise InvalidArgumentError(f"compile_mhe_rti needs an MHERTIScheme; got {type(scheme).__name__}")
    if scheme.qp_solver == "hpipm":
        raise CodegenUnsupportedError(
            "compile_mhe_rti: CasADi's generated C of its HPIPM interface failed every other cart-pole QP that the "
            "interpreted interface solves (its options struct is copied whole, and it allocates per call): use "
            "qp_solver='daqp' for C, or run HPIPM interpreted")
    digest = _library_hash(scheme)
    name = f"{scheme.declaration.name}_mhe_rti_{scheme.qp_solver}_{digest}"
    # -O1 as the NMPC's RTI: the condensing (or the stages' data) is long straight-line C, and -O3
    # only doubles its build (the stages' data evaluates in the same 7 µs at -O1 and -O3)
    if scheme.qp_solver == "riccati":  # the stages' data, the kernel and the sample's driver in one library
        c_file = write_generated([scheme.step_fn], Path(out_dir), name, digest, suffix=rti_source(scheme.stages))
        return build(GeneratedSources(name, digest, c_file, "stage-qp"), compiler, extra_flags=("-O1",))
    c_file = write_generated(scheme.functions(), Path(out_dir), name, digest)
    return build(GeneratedSources(name, digest, c_file, f"rti-{scheme.qp_solver}"), compiler, extra_flags=("-O1",))


class MHERTISolver:
    """``solve(z_init=None, **params) -> Solution`` for ``runtime.MHEObserver`` (module docstring).

    ``scheme``: an ``MHERTIScheme`` (or the ``MHELayout``, which builds one); ``library``: its
    ``compile_mhe_rti`` library (hash-checked), None to run the CasADi functions interpreted."""

    def __init__(self, scheme, library=None, *, max_iterations: int = 3, primal_tol: float = PRIMAL_TOL,
                 kkt_tol: float = KKT_TOL):
        scheme = MHERTIScheme(scheme) if isinstance(scheme, MHELayout) else scheme
        if not isinstance(scheme, MHERTIScheme):
            raise InvalidArgumentError(f"MHERTISolver needs an MHERTIScheme or an MHELayout; got "
                                       f"{type(scheme).__name__}")
        for name, tol in (("primal_tol", primal_tol), ("kkt_tol", kkt_tol)):
            if not (np.isfinite(tol) and tol > 0):
                raise InvalidArgumentError(f"{name} must be a positive number; got {tol!r}")
        self.scheme, self.declaration = scheme, scheme.declaration
        self.max_iterations = as_positive_int(max_iterations, "max_iterations")
        self.primal_tol, self.kkt_tol = float(primal_tol), float(kkt_tol)
        fns = {f.name(): f for f in scheme.functions()}
        self.compiled = library is not None
        d = self.declaration
        self._z, self._p, self._znew = d.z_init.copy(), d.pack(), np.zeros(d.n_z)
        self._lam_a, self._lam_q = np.zeros(scheme.m), np.zeros(scheme.nq)
        self._primal, self._dual = np.zeros(1), np.zeros(1)
        #: the compiled sample of qp_solver="riccati": the whole iteration in one C call
        self._sample = None
        #: when a list, every QP's linearization point and parameters are appended to it, (z̄, p)
        self.record = None
        #: the seconds of the last sample's iterations (from Python: the KKT checks between them
        #: excluded; the compiled riccati sample: its one call)
        self.step_s = np.nan
        if library is not None:
            check_library_hash(Path(library), _library_hash(scheme))
            if scheme.qp_solver == "riccati":
                self._sample = StageRTI(scheme.stages, library, self._z, self._p, self._lam_a, self._lam_q)
                return
            fns = {name: ca.external(name, str(library)) for name in fns}
        quiet = not self.compiled
        if scheme.qp_solver == "riccati":
            kernel = build_stage_qp_kernel(scheme.stages.nx, scheme.stages.nu)  # in the user's cache
            self._step = _StagedStep(fns[scheme.step_fn.name()], scheme.stages, kernel, self._z, self._p,
                                     (self._znew, self._lam_a, self._lam_q), quiet)
        else:
            self._step = BufferedFunction(fns["mhe_rti_step"], [self._z, self._p],
                                          [self._znew, self._lam_a, self._lam_q], quiet)
        self._kkt = BufferedFunction(fns["mhe_rti_kkt"], [self._znew, self._p, self._lam_a, self._lam_q],
                               [self._primal, self._dual], quiet)

    def _iterate(self):
        """The sample's QPs from Python: step, KKT check, until the primal residual is small."""
        elapsed, status, message, it = 0.0, Status.FAILED, "", 0
        for it in range(1, self.max_iterations + 1):
            if self.record is not None:
                self.record.append((self._z.copy(), self._p.copy()))
            t = time.perf_counter()
            ok = self._step() and bool(np.isfinite(self._znew).all())
            elapsed += time.perf_counter() - t
            if not ok:
                message = f"qp failed ({self.scheme.qp_solver}: {self._step.message})"
                break
            if self.scheme.qp_solver == "hpipm" and float(np.abs(self._znew - self._z).max()) >= HPIPM_INF / 2:
                message = f"a step reached HPIPM's stand-in for an infinite bound ({HPIPM_INF:g}): the QP was cut off"
                break
            self._z[:] = self._znew
            primal, dual = (float(v[0]) for v in (self._primal, self._dual)) if self._kkt() else (np.inf, np.inf)
            if primal <= self.primal_tol:
                status = Status.OPTIMAL if dual <= self.kkt_tol else Status.INACCURATE
                message = f"primal {primal:.2g}, dual {dual:.2g} after {it} iteration(s)"
                break
            message = f"primal residual {primal:.3g} > {self.primal_tol:g} after {it} iteration(s)"
        return status, message, it, elapsed

    def _iterate_in_c(self):
        """The sample in one call of the compiled driver (``stage_qp.StageRTI``)."""
        t = time.perf_counter()
        code = self._sample(self.max_iterations, self.primal_tol)
        elapsed = time.perf_counter() - t
        it = self._sample.iterations.value
        self._primal[0], self._dual[0] = primal, dual = self._sample.residuals
        if code == 0:
            status = Status.OPTIMAL if dual <= self.kkt_tol else Status.INACCURATE
            return status, f"primal {primal:.2g}, dual {dual:.2g} after {it} iteration(s)", it, elapsed
        if code >= 10:
            return Status.FAILED, f"qp failed (riccati: {STAGE_QP_STATUS.get(code - 10, code - 10)})", it, elapsed
        return Status.FAILED, f"{STAGE_RTI_STATUS.get(code, code)}: primal {primal:.3g} after {it} iteration(s)", \
            it, elapsed

    def step_at(self, z_bar, p) -> np.ndarray:
        """z̄ + one QP's step at the linearization point ``z_bar`` with the packed parameters ``p``
        (a new array; the solver's own iterate is kept): to compare two QP solvers on the same QPs
        (``record``). Not the compiled riccati sample, which runs whole in C."""
        if self._sample is not None:
            raise CodegenUnsupportedError("step_at: the compiled riccati sample runs whole in C; use the "
                                          "interpreted MHERTISolver of the same scheme")
        d = self.declaration
        kept = self._z.copy(), self._p.copy()
        self._z[:], self._p[:] = as_vector(z_bar, "z_bar", d.n_z), as_vector(p, "p", d.n_p)
        try:
            if not self._step():
                raise SolverError(f"step_at: the QP failed ({self.scheme.qp_solver}: {self._step.message})")
            return self._znew.copy()
        finally:
            self._z[:], self._p[:] = kept

    def solve(self, z_init=None, **params) -> Solution:
        """Iterate from ``z_init`` (default: the last iterate) with the estimator's parameters
        (``y``, ``u``, ``x_bar``, ``measured``, ``active``)."""
        d = self.declaration
        return self.solve_packed(d.pack(**params), z_init=None if z_init is None else as_vector(z_init, "z_init", d.n_z))

    def solve_packed(self, p: np.ndarray, z_init=None) -> Solution:
        """``solve`` for the packed parameter vector ``p`` (``Declaration.pack``'s layout; the
        observer's path, which packs on fixed slices)."""
        if z_init is not None:
            self._z[:] = z_init
        self._p[:] = p
        status, message, it, elapsed = self._iterate_in_c() if self._sample is not None else self._iterate()
        self.step_s = elapsed
        return Solution._of(status, np.zeros(0), self._z.copy(), float("nan"), float(self._primal[0]), elapsed,
                            message, f"mhe-rti-{self.scheme.qp_solver}" + ("-compiled" if self.compiled else ""), it,
                            lam_g=self._lam_a.copy(), lam_z=self._lam_q.copy(), dual_residual=float(self._dual[0]))


class _StagedStep:
    """The step of ``qp_solver="riccati"`` with BufferedFunction's contract (``()`` -> ok,
    ``message``): the stages' data at z̄ (CasADi, buffered), then the C kernel on them."""

    def __init__(self, data_fn, stages, kernel_library, z_bar, p, outputs, quiet):
        self.data = np.zeros(data_fn.size1_out(0))
        self._data = BufferedFunction(data_fn, [z_bar, p], [self.data], quiet)
        self.kernel = StageQPKernel(stages, kernel_library)
        self.kernel.bind(self.data)
        self.z_bar, self.outputs, self.message = z_bar, outputs, ""

    def __call__(self) -> bool:
        if not self._data():
            self.message = self._data.message
            return False
        status = self.kernel.solve(self.z_bar, *self.outputs)
        self.message = "" if status == 0 else f"stage QP: {STAGE_QP_STATUS.get(status, status)}"
        return status == 0
