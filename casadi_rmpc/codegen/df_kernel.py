"""The structured disturbance-feedback solver compiled: ``compile_df_riccati`` is
``solvers.RiccatiDFSolver`` with its nominal QP on the real-time backend (``compile_solver``) and its
two inner loops (the tightening of the rows by the responses, one reweighted Riccati recursion
per response column) in C (``codegen/df_riccati_kernel.c``, invariant C: one library per machine
and folder serves every size). The descent itself, the multipliers and the line search stay in
Python; the kernel's answers equal the numpy kernel's to rounding (``tests/test_df_riccati.py``).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from ..errors import BackendError
from .harness import build_harness_library

__all__ = ["compile_df_riccati", "RiccatiKernel", "build_kernel"]

#: the kernel's C file in the harness folder
KERNEL_SOURCE = "df_riccati_kernel.c"


def build_kernel(out_dir) -> Path:
    """The kernel's shared library in ``out_dir`` (``harness.build_harness_library``)."""
    return build_harness_library(KERNEL_SOURCE, out_dir, "df-kernel")


class RiccatiKernel:
    """``offsets(Phi, Mu)`` and ``columns(Phi, Mu, mux, muu, muN, rho)`` of a ``RiccatiDFSolver``
    (its numpy kernel's contract) on the C library ``library``."""

    def __init__(self, solver, library):
        self.lib = ctypes.CDLL(str(library))
        s = solver
        self.N, self.nx, self.nu = s.N, s.nx, s.nu
        self.sizes = (s.Hx.shape[0], s.Hu.shape[0], s.HN.shape[0])
        arr = lambda a: np.ascontiguousarray(a, float)  # noqa: E731
        self.A, self.B, self.Hx, self.hx, self.Hu, self.hu = map(arr, (s.A, s.B, s.Hx, s.hx, s.Hu, s.hu))
        self.HN, self.hN, self.c, self.r = map(arr, (s.HN, s.hN, s.c, s.r))
        self.eps, self.floor = s.eps, s.majorizer_floor
        N, nx, nu = self.N, self.nx, self.nu
        dp, i, d = ctypes.POINTER(ctypes.c_double), ctypes.c_int, ctypes.c_double
        self.lib.df_columns_work_size.argtypes = [i] * 3
        self.lib.df_columns_work_size.restype = ctypes.c_long
        self.work = np.zeros(self.lib.df_columns_work_size(N, nx, nu))
        ip = ctypes.POINTER(ctypes.c_int)
        self.lib.df_offsets.argtypes = [i] * 9 + [dp, ip, dp, dp] * 3 + [dp, dp, i, dp, dp, dp, dp, dp, dp]
        self.lib.df_offsets.restype = None
        self.lib.df_offsets_work_size.argtypes = [i] * 3
        self.lib.df_offsets_work_size.restype = ctypes.c_long
        self.lib.df_columns.argtypes = [i] * 6 + [dp] * 12 + [d, d, d, dp, dp, dp]
        self.lib.df_columns.restype = ctypes.c_int
        self._p = p = lambda a: a.ctypes.data_as(dp)  # noqa: E731
        sx, su, sN = self.sizes
        # the families of rows up to sign, as the solver's numpy tightening takes them
        self._families = []
        for (U, idx, sign), h in zip((s._rows["x"], s._rows["u"], s._rows["N"]), (self.hx, self.hu, self.hN)):
            self._families.append((arr(U), np.ascontiguousarray(idx, np.int32), arr(sign), h))
        uniques = [len(f[0]) for f in self._families]
        self._offsets_work = np.zeros(self.lib.df_offsets_work_size(N, nx, max(uniques)))
        # the constant arguments converted once (a ctypes conversion costs about a microsecond)
        fam_args = []
        for U, idx, sign, h in self._families:
            fam_args += [p(U), idx.ctypes.data_as(ip), p(sign), p(h)]
        self._offsets_args = (N, nx, nu, sx, su, sN, *uniques, *fam_args, p(self.c), p(self.r), int(s._centred))
        self._columns_args = (N, nx, nu, sx, su, sN, *map(p, (self.A, self.B, self.Hx, self.Hu, self.HN, self.c,
                                                             self.r)))
        self._out = (np.empty(N * sx), np.empty(N * su), np.empty(sN))
        self._out_p = tuple(map(p, self._out))

    def offsets(self, Phi, Mu):
        """h - τ of the state, input and terminal rows, as the solver's parameters (fresh arrays)."""
        Phi, Mu = np.ascontiguousarray(Phi), np.ascontiguousarray(Mu)
        self.lib.df_offsets(*self._offsets_args, self._p(Phi), self._p(Mu), *self._out_p, self._p(self._offsets_work))
        ox, ou, oN = (v.copy() for v in self._out)
        return {"state_offsets": ox, "input_offsets": ou, "terminal_offsets": oN}

    def columns(self, Phi, Mu, mux, muu, muN, rho: float):
        """The new (Φ, M) of the reweighted Riccati recursions (the solver's ``_columns_step``)."""
        Phi2, Mu2 = np.zeros_like(Phi), np.zeros_like(Mu)
        Phi, Mu = np.ascontiguousarray(Phi), np.ascontiguousarray(Mu)
        mux, muu, muN = (np.ascontiguousarray(v, float) for v in (mux, muu, muN))
        p = self._p
        flag = self.lib.df_columns(*self._columns_args, p(Phi), p(Mu), p(mux), p(muu), p(muN), float(rho), self.eps,
                                   self.floor, p(Phi2), p(Mu2), p(self.work))
        if flag != 0:
            raise BackendError("df_riccati kernel: a column's input weight lost positive definiteness")
        return Phi2, Mu2


def compile_df_riccati(system, K, W, X, U, *, out_dir, **kwargs):
    """``solvers.RiccatiDFSolver(system, K, W, X, U, **kwargs)`` with its nominal QP compiled
    (``compile_solver`` into ``out_dir``) and its inner loops in C (the kernel, built into
    ``out_dir`` too). ``kwargs``: N, Q, R and the solver's other keywords."""
    from ..solvers.df_riccati import RiccatiDFSolver
    from .warm import compile_solver

    solver = RiccatiDFSolver(system, K, W, X, U, nominal_solver=lambda d: compile_solver(d, out_dir), **kwargs)
    solver.kernel = RiccatiKernel(solver, build_kernel(out_dir))
    return solver
