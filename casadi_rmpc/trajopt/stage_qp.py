"""Stagewise QPs of a declaration, solved in C by Riccati recursion and a dual active set.

A real-time iteration's QP is staged when its variables split into stages x_0..x_N, u_0..u_{N-1}
that couple only through the dynamics rows x_{k+1} = F_k(x_k, u_k), and every other row and every
Hessian block reads one stage. Condensed onto (x_0, u), the QP is dense in N (n_x + n_u) variables
and a dense solver pays O(N^3 (n_x + n_u)^3) per factorization; staged, one Riccati recursion costs
O(N (n_x + n_u)^3). ``codegen/stage_qp.c`` solves it so: the Riccati factorization, then
Goldfarb and Idnani's dual active set on the inequalities, each added constraint one more
O(N (n_x + n_u)^2) solve (its C docstring has the method).

``StageLayout.of(declaration, x_index, u_index, dynamics)`` checks the structure once (a coupling
row or Hessian block is refused with its index) and builds ``data_function``: (z̄, p) -> the
kernel's data at the linearization point z̄ (A_k, B_k, c_k = the negative gaps, the Hessian
blocks of the cost plus ``regularization`` I, the gradient, the bounds' distances and each stage's
other rows padded to one count). ``StageQPKernel`` runs the C on it and scatters the step and
the multipliers back to the declaration's z and g. Only a free x_0 is served (its weight is the
cost's Hessian block, an arrival cost): the MHE's QP.

Compiled, a sample's whole real-time iteration runs in C (``rti_source``: the kernel and the
driver ``codegen/stage_rti.in.c`` appended to the generated data function; ``StageRTI`` calls it):
QP, step, the data at the new point and the NLP's residuals from it, until the primal residual
is small, in one call.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen._templates import render
from ..codegen.daqp_sources import user_cache_dir
from ..codegen.harness import build_harness_library, harness_dir
from ..errors import InvalidArgumentError

__all__ = ["StageLayout", "StageQPKernel", "StageRTI", "build_stage_qp_kernel", "rti_source", "rows_by_stage",
           "stage_of", "STAGE_QP_STATUS"]

KERNEL_SOURCE = "stage_qp.c"
#: the kernel's return codes
STAGE_QP_STATUS = {0: "solved", 1: "iteration limit", 2: "infeasible", 3: "not positive definite",
                   4: "active set outgrew its room", 5: "a shape other than the kernel's build"}
#: the largest violation of an inequality the dual active set leaves (absolute, the QP's units)
TOLERANCE = 1e-10


def build_stage_qp_kernel(nx: int, nu: int, out_dir=None) -> Path:
    """The kernel's library for stages of n_x states and n_u inputs (its loops unrolled for them)
    in ``out_dir`` (default: the user's cache, ``$XDG_CACHE_HOME/casadi_rmpc/kernels``)."""
    if out_dir is None:
        out_dir = user_cache_dir() / "kernels"
    return build_harness_library(KERNEL_SOURCE, out_dir, "stage-qp",
                                 {"STAGE_QP_NX": int(nx), "STAGE_QP_NU": int(nu)})


def stage_of(n_z: int, x_index, u_index) -> np.ndarray:
    """The stage of every variable of z (-1 where none): x_index[k] and u_index[k] are stage k's."""
    stage = np.full(n_z, -1)
    for k, idx in enumerate(x_index):
        stage[idx] = k
    for k, idx in enumerate(u_index):
        stage[idx] = k
    return stage


def rows_by_stage(stage: np.ndarray, rows: np.ndarray, cols: np.ndarray, others, N: int) -> list[list[int]]:
    """The rows ``others`` of g grouped by the one stage whose variables each reads (``stage``: the
    stage of every variable; ``rows``, ``cols``: g's Jacobian pattern); a row without variables
    goes to stage 0, a row reading two stages is refused with its index."""
    by_stage = [[] for _ in range(N + 1)]
    for r in others:
        stages = set(stage[cols[rows == r]].tolist())
        if len(stages) > 1:
            raise InvalidArgumentError(f"row {r} reads the variables of stages {sorted(stages)}: a staged QP "
                                       "needs every row but the dynamics within one stage (a condensed QP, "
                                       "qp_solver='daqp', takes it)")
        by_stage[stages.pop() if stages else 0].append(int(r))
    return by_stage


@dataclass(frozen=True)
class StageLayout:
    """Where the stages sit in a declaration's z and g, and the function of the kernel's data."""

    N: int
    nx: int
    nu: int
    ng: int
    x_index: np.ndarray  # (N+1, nx)
    u_index: np.ndarray  # (N, nu)
    dynamics: np.ndarray  # (N, nx): the rows x_{k+1} - F_k(x_k, u_k)
    rows: np.ndarray  # (N+1, ng): each stage's other rows of g, -1 where padded
    data_function: ca.Function
    #: the data vector's pieces in the kernel's argument order: name -> (start, size)
    pieces: dict

    @classmethod
    def of(cls, d, x_index, u_index, dynamics, *, regularization: float = 1e-8) -> StageLayout:
        x_index, u_index = np.asarray(x_index, int), np.asarray(u_index, int)
        dynamics = np.asarray(dynamics, int)
        N, nx = len(u_index), x_index.shape[1]
        nu = u_index.shape[1]
        if x_index.shape[0] != N + 1 or dynamics.shape != (N, nx):
            raise InvalidArgumentError(f"a staged QP needs N + 1 = {N + 1} state blocks and N dynamics blocks of "
                                       f"{nx} rows; got {x_index.shape[0]} and {dynamics.shape}")
        stage = stage_of(d.n_z, x_index, u_index)
        if np.any(stage < 0):
            raise InvalidArgumentError(f"z[{int(np.argmax(stage < 0))}] belongs to no stage")
        J = ca.jacobian(d.g, d.z)
        rows, cols = (np.asarray(v, int) for v in J.sparsity().get_triplet())
        for k in range(N):
            own = np.r_[x_index[k], u_index[k], x_index[k + 1]]
            for r in dynamics[k]:
                if not np.isin(cols[rows == r], own).all():
                    raise InvalidArgumentError(f"dynamics row {r} reads variables outside stages {k} and {k + 1}")
            ident = J[dynamics[k].tolist(), x_index[k + 1].tolist()]
            if not (ident.is_constant() and np.array_equal(np.asarray(ca.DM(ident)), np.eye(nx))):
                raise InvalidArgumentError(f"dynamics rows of stage {k} must read x_{k + 1} with the identity "
                                           "(x_{k+1} - F(x_k, u_k) = 0)")
        by_stage = rows_by_stage(stage, rows, cols, np.setdiff1d(np.arange(d.n_g), dynamics.ravel()), N)
        ng = max(len(b) for b in by_stage)
        row_table = -np.ones((N + 1, ng), int)
        for k, b in enumerate(by_stage):
            row_table[k, :len(b)] = b
        H = ca.hessian(d.f, d.z)[0]
        hr, hc = (np.asarray(v, int) for v in H.sparsity().get_triplet())
        cross = stage[hr] != stage[hc]
        if cross.any():
            raise InvalidArgumentError(f"the cost couples z[{hr[cross][0]}] and z[{hc[cross][0]}] of different "
                                       "stages: a staged QP needs a stagewise cost")
        H = H + regularization * ca.SX.eye(d.n_z)
        grad, g = ca.gradient(d.f, d.z), d.g
        zb = d.z
        lbz, ubz = np.asarray(d.lbz, float).ravel(), np.asarray(d.ubz, float).ravel()
        lbg, ubg = np.asarray(d.lbg, float).ravel(), np.asarray(d.ubg, float).ravel()
        vec = lambda M: ca.vec(ca.densify(M))  # noqa: E731  (column-major, the kernel's layout)
        L = lambda idx: idx.tolist()  # noqa: E731
        parts = {n: [] for n in ("A", "B", "c", "Q", "S", "R", "q", "r", "lbx", "ubx", "lbu", "ubu", "D", "E",
                                 "lg", "ug")}
        for k in range(N + 1):
            xk = L(x_index[k])
            parts["Q"].append(vec(H[xk, xk]))
            parts["q"].append(grad[xk])
            parts["lbx"].append(lbz[x_index[k]] - zb[xk])
            parts["ubx"].append(ubz[x_index[k]] - zb[xk])
            real = [r for r in row_table[k] if r >= 0]
            pad = ng - len(real)
            Dk = ca.vertcat(J[real, xk], ca.SX(pad, nx)) if real else ca.SX(pad, nx)
            parts["D"].append(vec(Dk))
            lo = ca.vertcat(lbg[real] - g[real], -np.inf * np.ones(pad)) if real else ca.DM(-np.inf * np.ones(pad))
            hi = ca.vertcat(ubg[real] - g[real], np.inf * np.ones(pad)) if real else ca.DM(np.inf * np.ones(pad))
            parts["lg"].append(lo)
            parts["ug"].append(hi)
            if k == N:
                continue
            uk, dk = L(u_index[k]), L(dynamics[k])
            parts["A"].append(vec(-J[dk, xk]))
            parts["B"].append(vec(-J[dk, uk]))
            parts["c"].append(-g[dk])
            parts["S"].append(vec(H[uk, xk]))
            parts["R"].append(vec(H[uk, uk]))
            parts["r"].append(grad[uk])
            parts["lbu"].append(lbz[u_index[k]] - zb[uk])
            parts["ubu"].append(ubz[u_index[k]] - zb[uk])
            parts["E"].append(vec(ca.vertcat(J[real, uk], ca.SX(pad, nu)) if real else ca.SX(pad, nu)))
        pieces, flat, start = {}, [], 0
        for name, items in parts.items():
            col = ca.vertcat(*[ca.SX(v) for v in items]) if items else ca.SX(0, 1)
            pieces[name] = (start, col.shape[0])
            start += col.shape[0]
            flat.append(col)
        fn = ca.Function(f"{d.name}_stage_qp_data", [d.z, d.p], [ca.vertcat(*flat)], ["z_bar", "p"], ["data"])
        return cls(N, nx, nu, ng, x_index, u_index, dynamics, row_table, fn, pieces)


class StageQPKernel:
    """The C kernel on one layout's data: ``bind(data)`` once (the data function's output array,
    refilled before each solve), then ``solve(z_bar, z_new, lam_g, lam_z) -> status`` writes
    z̄ + the step and the multipliers in the declaration's order (CasADi's signs)."""

    def __init__(self, layout: StageLayout, library, *, max_iterations: int | None = None):
        self.layout, self.lib = layout, ctypes.CDLL(str(library))
        L = layout
        dp, i = ctypes.POINTER(ctypes.c_double), ctypes.c_int
        self.lib.stage_qp_work_size.argtypes = [i] * 4
        self.lib.stage_qp_work_size.restype = ctypes.c_long
        self.lib.stage_qp_solve.argtypes = [i] * 4 + [ctypes.c_void_p] * 16 + [ctypes.c_double, i] + [dp] * 5 + \
            [ctypes.POINTER(ctypes.c_int), dp]
        self.lib.stage_qp_solve.restype = ctypes.c_int
        self.work = np.zeros(self.lib.stage_qp_work_size(L.N, L.nx, L.nu, L.ng))
        nz = (L.N + 1) * L.nx + L.N * L.nu
        self.max_iterations = max_iterations or 4 * (nz + (L.N + 1) * L.ng)
        self.step, self.lam_x, self.lam_u = np.zeros(nz), np.zeros((L.N + 1) * L.nx), np.zeros(L.N * L.nu)
        self.lam_rows, self.lam_dyn = np.zeros((L.N + 1) * max(L.ng, 1)), np.zeros(L.N * L.nx)
        self.iterations = ctypes.c_int(0)
        p = lambda a: a.ctypes.data_as(dp)  # noqa: E731
        self._out = (p(self.step), p(self.lam_x), p(self.lam_u), p(self.lam_rows), p(self.lam_dyn),
                     ctypes.byref(self.iterations), p(self.work))
        self.z_of_step, self.dyn_rows, self.g_rows, self.rows_real = self.index_maps(L)
        self._bound_data = None

    @staticmethod
    def index_maps(layout: StageLayout):
        """Where the kernel's vectors go in the declaration: (the step's entries -> z, lam_dyn ->
        the dynamics rows of g, the real rows of lam_rows -> g, their places in lam_rows)."""
        real = layout.rows.ravel() >= 0
        return (np.r_[layout.x_index.ravel(), layout.u_index.ravel()], layout.dynamics.ravel(),
                layout.rows.ravel()[real], np.flatnonzero(real))

    def bind(self, data: np.ndarray) -> None:
        """Point the kernel at ``data`` (the data function's output array, filled before each solve)."""
        base = data.ctypes.data
        self._args = (self.layout.N, self.layout.nx, self.layout.nu, self.layout.ng,
                      *(base + 8 * start for start, _ in self.layout.pieces.values()))
        self._bound_data = data

    def solve(self, z_bar, z_new, lam_g, lam_z) -> int:
        """One QP on the bound data: z_new = z̄ + its step, lam_g and lam_z its multipliers (the
        rows and variables it does not touch keep their values); the kernel's status."""
        status = self.lib.stage_qp_solve(*self._args, TOLERANCE, self.max_iterations, *self._out)
        z_new[:] = z_bar
        z_new[self.z_of_step] += self.step
        lam_z[self.layout.x_index.ravel()] = self.lam_x
        lam_z[self.layout.u_index.ravel()] = self.lam_u
        lam_g[self.dyn_rows] = self.lam_dyn
        lam_g[self.g_rows] = self.lam_rows[self.rows_real]
        return int(status)


def rti_source(layout: StageLayout) -> str:
    """The C appended to the generated data function for a compiled sample (module docstring): the
    kernel built for the layout's shape and the driver ``stage_rti_sample``."""
    fn = layout.data_function
    defines = f"\n#define STAGE_QP_NX {layout.nx}\n#define STAGE_QP_NU {layout.nu}\n"
    offsets = ", ".join(str(start) for start, _ in layout.pieces.values())
    driver = render("stage_rti.in.c", data_fn=fn.name(), N=layout.N, nx=layout.nx, nu=layout.nu, ng=layout.ng,
                    offsets=offsets, sz_w=fn.sz_w(), sz_iw=fn.sz_iw(), sz_arg=fn.sz_arg(), sz_res=fn.sz_res())
    return defines + (harness_dir() / KERNEL_SOURCE).read_text() + driver


#: ``StageRTI``'s return codes below the kernel's (10 + a kernel status: that QP failed)
STAGE_RTI_STATUS = {0: "converged", 1: "primal residual above the tolerance after the last QP",
                    2: "the stages' data could not be evaluated"}


class StageRTI:
    """One compiled sample (``stage_rti_sample`` of a library holding ``rti_source``) on fixed
    arrays: ``(max_iterations, primal_tol) -> code`` moves ``z`` in place and fills ``lam_g``,
    ``lam_z`` and ``residuals`` (primal, dual); ``iterations`` is the QPs it took."""

    def __init__(self, layout: StageLayout, library, z, p, lam_g, lam_z):
        self.lib = lib = ctypes.CDLL(str(library))
        lib.stage_rti_work_size.restype = ctypes.c_long
        lib.stage_rti_sample.restype = ctypes.c_int
        self.work = np.zeros(lib.stage_rti_work_size())
        self.data = np.zeros(layout.data_function.size1_out(0))
        self.residuals, self.iterations = np.zeros(2), ctypes.c_int(0)
        self._maps = [np.ascontiguousarray(v, np.int32) for v in StageQPKernel.index_maps(layout)]
        self.z, self.p, self.lam_g, self.lam_z = z, p, lam_g, lam_z
        ptr = lambda a: a.ctypes.data_as(ctypes.c_void_p)  # noqa: E731
        z_of_step, dyn_rows, g_rows, rows_real = map(ptr, self._maps)
        self._tail = (ptr(z), ptr(p), z_of_step, dyn_rows, g_rows, rows_real, ctypes.c_int(len(self._maps[3])),
                      ptr(lam_g), ptr(lam_z), ptr(self.residuals), ctypes.byref(self.iterations), ptr(self.data),
                      ptr(self.work))
        self._qp_tol = ctypes.c_double(TOLERANCE)

    def __call__(self, max_iterations: int, primal_tol: float) -> int:
        return self.lib.stage_rti_sample(ctypes.c_int(max_iterations), ctypes.c_double(primal_tol), self._qp_tol,
                                         *self._tail)
