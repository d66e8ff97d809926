"""Real-time iteration (SQP-RTI) of a receding-horizon OCP: one condensed QP per sample.

``RTIScheme(layout)`` takes the multiple-shooting NMPC declaration of ``OCP.to_mpc()`` and
builds, once, three CasADi functions whose C a library holds together (``compile_rti``):

* ``prepare(z̄, p) -> data`` (before the measurement): the dynamics, cost and constraints
  linearized along the guess z̄ (the previous iterate, shifted one stage), and the QP condensed
  onto q = (Δu_0..Δu_{N-1}, ΔE): with δ_0 = x_meas - x̄_0 and the defects d_k = F(x̄_k, ū_k) - x̄_{k+1},
  Δx_{k+1} = A_k Δx_k + B_k Δu_k + d_k gives Δz = T q + t + S δ_0, and

      min ½ q'(T'∇²f T + ρI) q + (g_0 + G δ_0)'q
      s.t. lbA - A_δ δ_0 <= A q <= ubA - A_δ δ_0,  lbq <= q <= ubq,

  with g_0 = T'(∇f + ∇²f t), G = T'∇²f S, the state bounds x_1..x_N and the path and terminal
  rows as A. ∇²f is the cost's exact Hessian, without the constraints' curvature: the
  Gauss-Newton Hessian for the (common) quadratic costs, positive definite when R is. ρ (a
  Levenberg-Marquardt term on the step, default 1e-8) changes no fixed point of the iteration.
* ``feedback(data, z̄, x_meas) -> u0, z⁺, q, λ_A, λ_q, x0_violation`` (after the measurement):
  two matrix-vector products, the QP (DAQP by default, CasADi's ``conic``; ``qrqp`` needs no
  library) and the full step z⁺ = z̄ + Δz.
* ``kkt(z, p, λ_A, λ_q) -> primal, dual``: the NLP's KKT residual at an iterate (diagnostic,
  outside the timed step): the largest violation of its constraints (the dynamics gaps included)
  and the stationarity of its reduced Lagrangian, ‖T'∇f + (A T)'λ_A + λ_q‖∞, with the QP's
  multipliers as estimates.

x_0's bounds (the OCP convention at k = 0) do not depend on q: ``RTISolver`` checks x_meas against
them before the QP and calls such a sample infeasible (the C ``feedback`` reports the same
``x0_violation``).

``RTISolver(scheme, library=None)`` runs the iteration: ``prepare(**params)``, ``feedback(x)``,
or ``solve(x, **params)`` (both, then the one-stage shift of ``MPCInterface.shift`` as the next
guess); the interpreted functions and a compiled library have the same buffers and signatures.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import casadi as ca
import numpy as np

from .._process import run as run_process
from .._validate import as_positive_int, as_vector
from ..codegen.compile import GeneratedSources, build, check_library_hash, library_hash, write_generated
from ..codegen.harness import harness_dir, run_harness
from ..errors import BackendError, DimensionError, InvalidArgumentError, NonFiniteError, SolverError
from ..solvers.buffered import BufferedFunction
from ..solvers.qp import _affine_outputs
from ..solvers.solution import Solution, Status
from .condensing import condense, flatten, kkt_function, unflatten
from .export_rti import export_rti
from .transcription import MultipleShooting, TrajectoryLayout

__all__ = ["SQPToTolerance", "RTIScheme", "RTISolver", "compile_rti", "rti_harness", "RTI_QP_SOLVERS"]

#: QP solvers of the feedback phase (CasADi conic plugins that generate C) and their link flags
RTI_QP_SOLVERS = {"daqp": ["-ldaqp"], "qrqp": []}
_QP_OPTIONS = {"daqp": {"error_on_fail": True},
               "qrqp": {"error_on_fail": True, "print_iter": False, "print_header": False, "print_info": False}}
X0_TOL = 1e-9
#: the KKT residual (primal and dual, infinity norms) an RTI sample must reach to be called optimal
#: (acados' default stationarity tolerance)
KKT_TOL = 1e-6


class RTIScheme:
    """The prepare / feedback / kkt functions of one OCP's real-time iteration (module docstring)."""

    def __init__(self, layout: TrajectoryLayout, *, qp_solver: str = "daqp", regularization: float = 1e-8):
        if not isinstance(layout, TrajectoryLayout):
            raise InvalidArgumentError(f"RTIScheme needs the TrajectoryLayout of OCP.to_mpc(); got {type(layout).__name__}")
        d = layout.declaration
        if d.mpc is None or d.mpc.shift is None:
            raise InvalidArgumentError(f"{d.name}: RTI needs a receding-horizon declaration (OCP.to_mpc())")
        if not isinstance(layout.transcription, MultipleShooting) or layout.dynamics_rows is None:
            raise InvalidArgumentError("RTI condenses multiple shooting; this layout is "
                                       f"{layout.transcription.describe()}")
        if qp_solver not in RTI_QP_SOLVERS:
            raise InvalidArgumentError(f"qp_solver {qp_solver!r} unknown; valid: {sorted(RTI_QP_SOLVERS)}")
        if not (np.isfinite(regularization) and regularization >= 0):
            raise InvalidArgumentError(f"regularization must be >= 0; got {regularization!r}")
        self.layout, self.declaration = layout, d
        self.qp_solver, self.regularization = qp_solver, float(regularization)
        self.nx, self.nu, self.N = d.mpc.nx, d.mpc.nu, layout.ocp.N
        self.shift = np.asarray(d.mpc.shift)
        self._build()

    # -- the condensed QP, symbolically
    def _build(self) -> None:
        lay, d = self.layout, self.declaration
        e_idx = np.concatenate([v for v in lay.extra_index.values()]).astype(int) if lay.extra_index else \
            np.zeros(0, int)
        self._condensing = (lay.x_index, lay.u_index, e_idx, lay.dynamics_rows, d.mpc.state_rows)
        pieces, m, nq, _ = condense(d, *self._condensing, regularization=self.regularization)
        flat, self.sparsity = flatten(pieces)
        self.m, self.nq = m, nq
        self.n_data = flat.shape[0]
        self.prepare_fn = ca.Function("rti_prepare", [d.z, d.p], [flat], ["z_bar", "p"], ["data"])
        self._pieces_symbolic = pieces
        self._build_feedback()
        self._build_kkt()

    def hessian(self, data) -> np.ndarray:
        """The condensed QP's Hessian H (nq x nq) read from a preparation's ``data`` vector."""
        sp = self.sparsity["H"]
        return np.array(ca.DM(sp, ca.DM(np.asarray(data, float)[:sp.nnz()])))

    def export_folder(self, out_dir, name: str | None = None, *, records=None, force: bool = False,
                      states=None, part=None) -> Path:
        """The self-contained C99 folder of this iteration (``trajopt.export_rti``; what
        ``codegen.export(scheme, ...)`` calls, the ``codegen.SelfExporting`` protocol)."""
        if not records and states is not None:
            records = recorded_samples(self, states)
        return export_rti(self, out_dir, name, records, force=force, **({} if part is None else {"part": part}))

    def _build_feedback(self) -> None:
        d, nx = self.declaration, self.nx
        self.feedback_fn = self.feedback_function()
        zb, pp, xm = ca.MX.sym("z_bar", d.n_z), ca.MX.sym("p", d.n_p), ca.MX.sym("x_meas", nx)
        outs = self.feedback_fn(self.prepare_fn(zb, pp), zb, xm)
        self.step_fn = ca.Function("rti_step", [zb, pp, xm], [outs[0], outs[1][self.shift.tolist()], outs[5]],
                                   ["z_bar", "p", "x_meas"], ["u0", "z_next", "x0_violation"])

    def feedback_function(self, qp_options: dict | None = None) -> ca.Function:
        """The feedback (data, z_bar, x_meas) -> (u0, z_new, dq, lam_a, lam_q, x0_violation), its QP
        solver's options updated by ``qp_options`` (the export's float build loosens qrqp's
        tolerances of 1e-8, below float's epsilon)."""
        d, nx = self.declaration, self.nx
        data, zbar, x = ca.MX.sym("data", self.n_data), ca.MX.sym("z_bar", d.n_z), ca.MX.sym("x_meas", nx)
        P = unflatten(data, self.sparsity)
        x0 = zbar[d.mpc.state_variable]
        delta = x - x0
        g = P["g0"] + ca.mtimes(P["G"], delta)
        qp_args = {"h": ca.densify(P["H"]), "g": g, "lbx": P["lbq"], "ubx": P["ubq"]}
        sp_A = ca.Sparsity.dense(self.m, self.nq)
        if self.m:
            shift = ca.mtimes(P["A_delta"], delta)
            qp_args.update(a=ca.densify(P["A"]), lba=P["lbA"] - shift, uba=P["ubA"] - shift)
        qp = ca.conic("rti_qp", self.qp_solver, {"h": ca.Sparsity.dense(self.nq, self.nq), "a": sp_A},
                      {**_QP_OPTIONS[self.qp_solver], **(qp_options or {})})
        r = qp(**qp_args)
        dq = r["x"]
        dz = ca.mtimes(P["T"], dq) + P["t"] + ca.mtimes(P["S"], delta)
        z_new = zbar + dz
        u0 = z_new[self.layout.u_index[0].tolist()]
        lo, hi = d.lbz[d.mpc.state_variable], d.ubz[d.mpc.state_variable]
        viol = ca.mmax(ca.vertcat(ca.fmax(ca.DM(lo) - x, 0), ca.fmax(x - ca.DM(hi), 0), ca.DM(0)))
        return ca.Function("rti_feedback", [data, zbar, x], [u0, z_new, dq, r["lam_a"], r["lam_x"], viol],
                           ["data", "z_bar", "x_meas"], ["u0", "z_new", "dq", "lam_a", "lam_q", "x0_violation"])

    def prepare_loops_function(self, name: str = "rti_prepare_loops") -> ca.Function:
        """``prepare_fn`` (the same data vector) with the condensing as matrix operations
        (``condensing.condense(symbolic=ca.MX)``): its generated C is loops over the stages, not
        straight-line products, which is what the export compiles for a microcontroller."""
        pieces, _, _, (z, p) = condense(self.declaration, *self._condensing, regularization=self.regularization,
                                        symbolic=ca.MX)
        flat, _ = flatten(pieces, self.sparsity)
        return ca.Function(name, [z, p], [flat], ["z_bar", "p"], ["data"])

    def qp_data_function(self, name: str = "rti_qp_data") -> ca.Function:
        """(data, z_bar, x_meas) -> (H, g, A', lbA, ubA, lbq, ubq): the feedback's condensed QP for
        a solver of one's own (the export's DAQP), dense; A transposed so that its column-major
        storage is A row by row, as DAQP reads it."""
        d, nx = self.declaration, self.nx
        data, zbar, x = ca.MX.sym("data", self.n_data), ca.MX.sym("z_bar", d.n_z), ca.MX.sym("x_meas", nx)
        P = unflatten(data, self.sparsity)
        delta = x - zbar[d.mpc.state_variable]
        shift = ca.mtimes(P["A_delta"], delta) if self.m else ca.MX(0, 1)
        return ca.Function(name, [data, zbar, x],
                           [ca.densify(P["H"]), P["g0"] + ca.mtimes(P["G"], delta), ca.densify(P["A"]).T,
                            P["lbA"] - shift, P["ubA"] - shift, P["lbq"], P["ubq"]],
                           ["data", "z_bar", "x_meas"], ["H", "g", "At", "lbA", "ubA", "lbq", "ubq"])

    def _step_rows(self, rows=None):
        """The inputs (data, z_bar, x_meas, dq) and rows ``rows`` (all when None) of the step
        z⁺ = z̄ + T dq + t + S δ of a QP solution dq (``qp_data_function``'s), δ = x - x̄_0."""
        d = self.declaration
        data, zbar, x = ca.MX.sym("data", self.n_data), ca.MX.sym("z_bar", d.n_z), ca.MX.sym("x_meas", self.nx)
        dq = ca.MX.sym("dq", self.nq)
        P = unflatten(data, self.sparsity)
        delta = x - zbar[d.mpc.state_variable]
        sel = slice(None) if rows is None else rows
        step = zbar[sel] + ca.mtimes(P["T"][sel, :], dq) + P["t"][sel] + ca.mtimes(P["S"][sel, :], delta)
        return [data, zbar, x, dq], step

    def recover_function(self, name: str = "rti_recover") -> ca.Function:
        """(data, z_bar, x_meas, dq) -> (u0, z_new): the full step of a QP solution dq."""
        ins, z_new = self._step_rows()
        return ca.Function(name, ins, [z_new[self.layout.u_index[0].tolist()], z_new],
                           ["data", "z_bar", "x_meas", "dq"], ["u0", "z_new"])

    def first_input_function(self, name: str = "rti_first_input") -> ca.Function:
        """(data, z_bar, x_meas, dq) -> u0: the rows of ``recover_function``'s step that a feedback
        returns at once (the export's; the rest of the step waits for the next preparation)."""
        ins, u0 = self._step_rows(self.layout.u_index[0].tolist())
        return ca.Function(name, ins, [u0], ["data", "z_bar", "x_meas", "dq"], ["u0"])

    def _build_kkt(self) -> None:
        self.kkt_fn = kkt_function(self.declaration, self._pieces_symbolic, self.m, self.nq, "rti_kkt")

    def functions(self) -> list:
        """The functions a compiled library holds: prepare, feedback, the fused step, kkt."""
        return [self.prepare_fn, self.feedback_fn, self.step_fn, self.kkt_fn]

    def size(self) -> dict:
        """Sizes of the condensed QP."""
        return {"variables": self.nq, "constraints": self.m, "data": self.n_data, "nlp_variables": self.declaration.n_z,
                "qp_solver": self.qp_solver}


def _library_hash(scheme: RTIScheme) -> str:
    return library_hash(scheme.declaration, f"rti-{scheme.qp_solver}", {"regularization": scheme.regularization,
                                                                        "layout": "rti-v1"})


def compile_rti(scheme: RTIScheme, out_dir, compiler: str = "gcc") -> Path:
    """Generate the C of ``scheme.functions()`` into one library (named by a hash of the
    declaration and the QP solver), build it and return its path; reused when it exists intact."""
    if not isinstance(scheme, RTIScheme):
        raise InvalidArgumentError(f"compile_rti needs an RTIScheme; got {type(scheme).__name__}")
    digest = _library_hash(scheme)
    name = f"{scheme.declaration.name}_rti_{scheme.qp_solver}_{digest}"
    c_file = write_generated(scheme.functions(), Path(out_dir), name, digest)
    # -O1: the condensing's long straight-line C builds in ~6 s instead of ~40 s at -O3, and runs
    # as fast (the cart-pole's prepare/feedback medians within the harness's run-to-run spread)
    return build(GeneratedSources(name, digest, c_file, f"rti-{scheme.qp_solver}"), compiler, extra_flags=("-O1",))


def rti_harness(scheme: RTIScheme, library, records, out_dir, repeats: int = 50) -> dict:
    """Time the compiled RTI in the stand-alone C harness (``codegen/main_rti.c``, no Python) on
    recorded samples (``RTISolver.record``: z̄, p, x, u0) and check its u0 against them (1e-8):
    the harness's JSON (``prepare_us``, ``feedback_us``, ``step_us``: median and p99)."""
    d = scheme.declaration
    records = [r for r in records if len(r) == 4 and np.all(np.isfinite(r[3]))]
    if not records:
        raise InvalidArgumentError("rti_harness: no recorded samples with an input")
    out_dir = Path(out_dir)
    vec = out_dir / f"{Path(library).stem}.rti_vectors.txt"
    lines = [f"{d.n_z} {d.n_p} {d.nx} {d.nu} {len(records)}"]
    lines += [" ".join(repr(float(v)) for v in np.concatenate(r)) for r in records]
    vec.write_text("\n".join(lines) + "\n")
    binary = out_dir / f"harness_{Path(library).stem}"
    if not binary.exists():
        import casadi

        cmd = ["make", "-s", "-C", str(harness_dir()), "rti", f"SRC={Path(library).with_suffix('.c').resolve()}",
               f"CASADI_DIR={os.path.dirname(casadi.__file__)}", f"OUT={binary.resolve()}"]
        res = run_process(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise BackendError(f"RTI harness build failed:\n{res.stdout[-2000:]}{res.stderr[-4000:]}")
    return run_harness(binary, vec, repeats)


def recorded_samples(scheme: RTIScheme, states) -> list:
    """An interpreted RTI's samples (z̄, p, x, u0) at ``states`` (rows, in order, each warm-started
    from the last, as a loop would); a sample whose QP failed or whose x is outside x_0's bounds
    records nothing."""
    rti = RTISolver(scheme)
    rti.record = []
    nx = scheme.declaration.nx
    for x in np.atleast_2d(np.asarray(states, float)):
        if x.shape != (nx,):
            raise InvalidArgumentError(f"states have {x.size} columns; the scheme has nx = {nx}")
        before = len(rti.record)
        if not rti.solve(x, certify=False).success:
            del rti.record[before:]
    return rti.record


class RTISolver:
    """The real-time iteration of an ``RTIScheme`` (see the module docstring).

    ``library``: a library of ``compile_rti`` (checked against the scheme's hash); None runs the
    CasADi functions interpreted. ``guess``: the first linearization point (default: the
    declaration's initial guess; ``set_guess`` with e.g. a converged IPOPT solution is better).
    ``solve(x, iterations=1, **params)`` returns a ``Solution`` whose status is earned: optimal
    when the QP of every iteration was solved, x_meas satisfies x_0's bounds and the NLP's KKT
    residual after it (``kkt_residual()``, primal and dual) is at most ``kkt_tol``; inaccurate when
    only the residual is above it (an iterate of the RTI, not a solution of the NLP: typical during
    a fast transient, persistent on a non-smooth cost); failed, with the cause in
    ``solver_status``, when a QP or the preparation failed.
    """

    def __init__(self, scheme: RTIScheme, library=None, *, kkt_tol: float = KKT_TOL):
        if not isinstance(scheme, RTIScheme):
            raise InvalidArgumentError(f"RTISolver needs an RTIScheme; got {type(scheme).__name__}")
        self.scheme = scheme
        self.declaration = d = scheme.declaration
        fns = {f.name(): f for f in scheme.functions()}
        self.library = None
        if library is not None:
            lib = Path(library)
            check_library_hash(lib, _library_hash(scheme))
            fns = {name: ca.external(name, str(lib)) for name in fns}
            self.library = lib
        self.compiled = library is not None
        if not (np.isfinite(kkt_tol) and kkt_tol > 0):
            raise InvalidArgumentError(f"kkt_tol must be a positive number; got {kkt_tol!r}")
        self.kkt_tol = float(kkt_tol)
        self._p = d.pack()
        self._p_default = self._p.copy()
        self._state = d.state_slice
        self._not_state = np.setdiff1d(np.arange(d.n_p), np.arange(d.n_p)[self._state])
        self._x0_lo, self._x0_hi = d.lbz[d.mpc.state_variable], d.ubz[d.mpc.state_variable]
        self._x0_free = not (np.isfinite(self._x0_lo).any() or np.isfinite(self._x0_hi).any())
        self._z = d.z_init.copy()
        self._x = np.zeros(d.nx)
        self._data = np.zeros(scheme.n_data)
        self._u0, self._znew, self._dq = np.zeros(d.nu), np.zeros(d.n_z), np.zeros(scheme.nq)
        self._lam_a, self._lam_q, self._viol = np.zeros(scheme.m), np.zeros(scheme.nq), np.zeros(1)
        self._primal, self._dual = np.zeros(1), np.zeros(1)
        quiet = not self.compiled  # interpreted CasADi prints a failed QP's inputs; the library's C prints nothing
        self._prepare = BufferedFunction(fns["rti_prepare"], [self._z, self._p], [self._data], quiet)
        self._feedback = BufferedFunction(fns["rti_feedback"], [self._data, self._z, self._x],
                                    [self._u0, self._znew, self._dq, self._lam_a, self._lam_q, self._viol], quiet)
        self._kkt = BufferedFunction(fns["rti_kkt"], [self._znew, self._p, self._lam_a, self._lam_q],
                               [self._primal, self._dual], quiet)
        self._prepared = False
        self._outputs = _affine_outputs(d)  # numpy maps where the outputs are affine (a plan read per step)
        self.last_kkt = (np.nan, np.nan)
        self.preparation_s = np.nan
        #: a list to record every feedback's (z̄, p, x, u0) in (for ``rti_harness``), or None
        self.record = None

    @property
    def guess(self) -> np.ndarray:
        """The current linearization point z̄ (a copy)."""
        return self._z.copy()

    def set_guess(self, z) -> None:
        """Linearize the next sample at ``z`` (e.g. a converged IPOPT solution)."""
        self._z[:] = as_vector(z, "z", self.declaration.n_z)
        self._prepared = False

    def reset(self) -> None:
        """Back to the declaration's initial guess."""
        self.set_guess(self.declaration.z_init)

    def prepare(self, **params) -> float:
        """The preparation phase at the current guess with ``params`` (before the measurement);
        returns its time in seconds."""
        return self._prepare_packed(self._pack(params))

    def _pack(self, params: dict) -> np.ndarray:
        return self.declaration.pack(**params) if params else self._p_default

    def _prepared_for(self, p: np.ndarray) -> bool:
        """Whether the last preparation holds for parameter vector ``p`` (x_meas aside)."""
        return self._prepared and np.array_equal(p[self._not_state], self._p[self._not_state])

    def _prepare_packed(self, p: np.ndarray) -> float:
        x_meas = self._p[self._state].copy()
        self._p[:] = p
        self._p[self._state] = x_meas
        t = time.perf_counter()
        ok = self._prepare()
        self.preparation_s = time.perf_counter() - t
        if not ok:
            raise SolverError(f"{self.declaration.name}: the RTI preparation failed at the current guess "
                              f"({self._prepare.message})")
        self._prepared = True
        return self.preparation_s

    def feedback(self, x) -> Solution:
        """The feedback phase for measured state ``x``: one QP; the guess moves to the new
        iterate z⁺ (not yet shifted)."""
        d = self.declaration
        x = np.asarray(x, float)
        if x.shape != (d.nx,):
            raise DimensionError(f"x has shape {x.shape}; expected ({d.nx},)")
        if not np.all(np.isfinite(x)):
            raise NonFiniteError(f"x_meas holds NaN or Inf ({x.tolist()}): the RTI needs a finite measurement")
        if not self._prepared:
            self.prepare()
        self._x[:] = x
        self._viol[0] = 0.0 if self._x0_free else max(float((self._x0_lo - x).max()), float((x - self._x0_hi).max()), 0.0)
        if self._viol[0] > X0_TOL:  # x_0 ∈ X fails: the NLP is infeasible whatever the QP says
            self._prepared = False
            return self._solution(Status.INFEASIBLE, 0.0, f"x_meas outside x_0's bounds by {self._viol[0]:.3g}")
        if self.record is not None:  # what the C harness replays: z̄ and p of the preparation, x
            self.record.append([self._z.copy(), self._p.copy(), x.copy()])
        t = time.perf_counter()
        ok = self._feedback() and bool(np.isfinite(self._u0).all())  # NaN data can pass a QP solver unseen
        elapsed = time.perf_counter() - t
        self._p[self._state] = x  # for the KKT residual and the plan (x_0 = x_meas)
        self._prepared = False
        if self.record is not None:
            self.record[-1].append(self._u0.copy())
        status = Status.OPTIMAL if ok else Status.FAILED
        if ok:
            self._z[:] = self._znew
        return self._solution(status, elapsed, "qp ok" if ok else self._diagnosis())

    def _diagnosis(self) -> str:
        """Why the feedback's QP failed, in one line (read off the QP data, outside the timed step)."""
        solver = f"{self.scheme.qp_solver}: {self._feedback.message}"
        if not np.all(np.isfinite(self._data)):
            return (f"qp failed: the QP data of the preparation hold NaN or Inf at the current guess (the dynamics, "
                    f"the cost or a constraint is not finite there; {solver})")
        H = self.scheme.hessian(self._data)
        smallest = float(np.linalg.eigvalsh(0.5 * (H + H.T)).min()) if H.size else 1.0
        if smallest <= 0:
            return (f"qp failed: the condensed Hessian is not positive definite (smallest eigenvalue {smallest:.3g}): "
                    f"the cost is not convex in the inputs along the guess (a concave cost?), and the RTI's QP must be "
                    f"({solver})")
        return f"qp failed ({solver})"

    def solve(self, x, *, iterations: int = 1, shift: bool = True, certify: bool = True, **params) -> Solution:
        """``iterations`` SQP steps from the current guess for measured state ``x`` (prepare +
        feedback each), then (``shift``) the guess is shifted one stage for the next sample.
        ``certify``: the status checks the KKT residual against ``kkt_tol`` (see the class
        docstring); ``NMPCController`` checks it itself after the input is known."""
        iterations = as_positive_int(iterations, "iterations")
        prep, p = 0.0, self._pack(params)
        for i in range(iterations):
            if i or not self._prepared_for(p):  # e.g. NMPCController prepared it after the last input
                prep += self._prepare_packed(p)
            sol = self.feedback(x)
            if not sol.success:
                break
        if sol.success and certify:
            sol = self.certified(sol)
        if sol.status in (Status.OPTIMAL, Status.INACCURATE) and shift:
            self._z[:] = self._z[self.scheme.shift]
        self.preparation_s = prep
        return sol

    def certified(self, sol: Solution) -> Solution:
        """``sol`` (the last feedback's) as optimal only when the NLP's KKT residual at its iterate
        is at most ``kkt_tol``; inaccurate, with the residual in ``solver_status``, otherwise."""
        primal, dual = self.kkt_residual()
        if primal <= self.kkt_tol and dual <= self.kkt_tol:
            return sol
        return dataclasses.replace(sol, status=Status.INACCURATE, u=np.full(self.declaration.nu, np.nan),
                                   dual_residual=dual,
                                   solver_status=f"KKT residual primal {primal:.3g}, dual {dual:.3g} above kkt_tol "
                                                 f"{self.kkt_tol:g}: an RTI iterate, not a solution of the NLP")

    def solve_to_tolerance(self, x, *, tol: float = 1e-9, max_iterations: int = 20, shift: bool = True,
                           **params) -> Solution:
        """SQP iterations (prepare + feedback) for measured state ``x`` until the NLP's primal
        residual (every constraint, the dynamics included) is at most ``tol``: a feasible plan of
        the NLP, which is what a tube or safety argument needs (its optimality is not). Status
        optimal when reached within ``max_iterations`` (its ``iterations`` say how many), failed
        otherwise; the guess shifts only after success."""
        p = self._pack(params)
        max_iterations = as_positive_int(max_iterations, "max_iterations")
        prep, total, sol = 0.0, 0.0, None
        for i in range(max_iterations):
            if i or not self._prepared_for(p):
                prep += self._prepare_packed(p)
            sol = self.feedback(x)
            total += sol.solve_time_s
            if not sol.success:
                break
            if self.kkt_residual()[0] <= tol:
                if shift:
                    self._z[:] = self._z[self.scheme.shift]
                self.preparation_s = prep
                return dataclasses.replace(sol, solve_time_s=total + prep, iterations=i + 1)
        self.preparation_s = prep
        if sol is not None and sol.success:  # the QPs were solved, the NLP's constraints not met yet
            sol = dataclasses.replace(sol, status=Status.FAILED, u=np.full(self.declaration.nu, np.nan),
                                      solver_status=f"primal residual {self.last_kkt[0]:.2g} > {tol:g} after "
                                                    f"{max_iterations} iterations")
        return sol

    def kkt_residual(self) -> tuple[float, float]:
        """The NLP's KKT residual (primal, dual) at the last iterate with the last QP's
        multipliers (see the module docstring); a diagnostic, evaluated outside the timed step."""
        if self._kkt():
            self.last_kkt = (float(self._primal[0]), float(self._dual[0]))
        else:
            self.last_kkt = (np.nan, np.nan)
        return self.last_kkt

    def _solution(self, status: Status, elapsed: float, raw: str) -> Solution:
        d = self.declaration
        z = self._znew.copy()
        p = self._p.copy()
        u = self._u0.copy() if status is Status.OPTIMAL else np.full(d.nu, np.nan)
        def plan_fn():
            return {k: f(z, p) for k, f in self._outputs.items()}

        # the status rests on the QP's success and x_0's bounds: the primal residual reported is
        # x_meas's violation of them (the NLP's own residual is ``kkt_residual()``)
        return Solution(status, u, z, float("nan"), float(self._viol[0]), elapsed, raw,
                        f"rti-{self.scheme.qp_solver}" + ("-compiled" if self.compiled else ""),
                        lam_g=self._lam_a.copy(), lam_z=self._lam_q.copy(), iterations=1, plan_fn=plan_fn)


class SQPToTolerance:
    """A solver (``solve(x, **params) -> Solution``, for ``runtime.MPCController``) that runs an
    ``RTISolver``'s SQP iterations until the NLP's constraints hold to ``tol``
    (``RTISolver.solve_to_tolerance``), warm-started from the shifted previous iterate: a
    certified-feasible plan in a few compiled iterations. When ``max_iterations`` do not reach it,
    ``backup`` (e.g. IPOPT on the same declaration) solves the step and reseeds the iteration;
    ``backups`` counts those, ``iterations`` records each step's count."""

    def __init__(self, rti: RTISolver, backup=None, tol: float = 1e-9, max_iterations: int = 15):
        if not isinstance(rti, RTISolver):
            raise InvalidArgumentError(f"SQPToTolerance needs an RTISolver; got {type(rti).__name__}")
        self.rti, self.backup, self.tol, self.max_iterations = rti, backup, float(tol), int(max_iterations)
        self.declaration = rti.declaration
        self.backups, self.iterations = 0, []

    def reset(self) -> None:
        """Back to the declaration's initial guess (a new run)."""
        self.rti.reset()
        self.iterations = []

    def solve(self, x, **params) -> Solution:
        """A feasible plan for measured state ``x``: the SQP to tolerance, else the backup's."""
        sol = self.rti.solve_to_tolerance(x, tol=self.tol, max_iterations=self.max_iterations, **params)
        if sol is not None and sol.success:
            self.iterations.append(sol.iterations)
            return sol
        if self.backup is None:
            return sol
        self.backups += 1
        sol = self.backup.solve(x, **params)
        if sol.success:  # the next step starts from the backup's plan, shifted
            self.rti.set_guess(np.asarray(sol.z)[self.rti.scheme.shift])
        return sol
