"""Implementation of generate / build / load (see the package docstring)."""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .._process import run as run_process
from .._validate import as_vector, writable_folder
from ..errors import ArtifactMismatchError, BackendError, CodegenUnsupportedError, InvalidArgumentError
from ..formulations.declaration import Declaration, ProblemKind
from ..solvers.nlp import nlp_options
from ..solvers.qp import (
    NEEDS_DEFINITE,
    PLUGINS,
    PackedSolver,
    Solution,
    Status,
    definite_cost,
    plugin_options,
)

__all__ = ["CODEGEN_PLUGINS", "NLP_CODEGEN_PLUGINS", "GeneratedSources", "CompiledSolver", "CompiledNLPSolver",
           "generate", "build", "load", "compile_casadi_solver", "library_hash", "library_is_intact",
           "write_generated", "check_library_hash"]

#: qpsol plugins CasADi can generate, and the libraries they link
CODEGEN_PLUGINS = {"daqp": ["-ldaqp"], "osqp": ["-losqp"], "qrqp": []}
#: nlpsol plugins CasADi can generate (checked with casadi 3.8.2 and gcc), and their libraries
NLP_CODEGEN_PLUGINS = {"ipopt": ["-lipopt"], "sqpmethod": [], "fatrop": ["-lfatrop", "-lblasfeo"]}
#: warm.py's sources and the real-time iterations of trajopt.rti and trajopt.mhe_rti (their QP: DAQP,
#: qrqp, or HPIPM's Riccati interior point on BLASFEO) too
_LINK = {**CODEGEN_PLUGINS, **NLP_CODEGEN_PLUGINS, "daqp-warm": ["-ldaqp"], "rti-daqp": ["-ldaqp"], "rti-qrqp": [],
         "rti-hpipm": ["-lhpipm", "-lblasfeo"], "sqp": [], "df-kernel": [], "stage-qp": []}
PHASE1_TOL = 1e-7  # a phase-1 optimum above this certifies infeasibility
# Regularization of z in phase 1: its optimum s* is never below the true minimal violation, and
# 1e-8 (condition number ~1e8) made daqp return s* = 2e-8 where the violation was 1e-3.
PHASE1_REG = 1e-4


@dataclass(frozen=True)
class GeneratedSources:
    name: str
    hash: str
    c_file: Path
    plugin: str


#: an IPOPT library holds a cold and a warm-start solver, as NLPSolver does (part of the hash)
NLP_LAYOUT = "cold+warm-v1"


def library_hash(declaration, plugin: str, options: dict | None = None) -> str:
    """What a library solves: the declaration's fingerprint, the plugin, its options, CasADi's version."""
    h = hashlib.sha256()
    h.update(declaration.fingerprint().encode())
    h.update(plugin.encode())
    if declaration.kind is ProblemKind.NLP and plugin == "ipopt":
        h.update(NLP_LAYOUT.encode())
    h.update(json.dumps(options or {}, sort_keys=True, default=str).encode())
    h.update(ca.__version__.encode())
    return h.hexdigest()[:16]


def _qp_function(d, plugin, options, name):
    opts = {"error_on_fail": True, **plugin_options(d, plugin), **(options or {})}
    f = definite_cost(d) if plugin in NEEDS_DEFINITE else d.f
    qp = ca.qpsol(f"{name}_qp", plugin, {"x": d.z, "p": d.p, "f": f, "g": d.g}, opts)
    p = ca.MX.sym("p", d.n_p)
    r = qp(p=p, lbg=d.lbg, ubg=d.ubg, lbx=d.lbz, ubx=d.ubz)
    return ca.Function(name, [p], [r["x"], r["f"], r["g"]], ["p"], ["z", "f", "g"])


def _phase1_function(d, plugin, options, name):
    """min s^2 + PHASE1_REG |z|^2 s.t. the inequalities relaxed by s >= 0 (equalities kept exact)."""
    s = ca.SX.sym("s")
    eq = d.lbg == d.ubg
    lo = np.where(eq, 0.0, -1.0)
    g = ca.vertcat(d.g - s * ca.DM(lo), d.g + s * ca.DM(lo), d.z + s, d.z - s)
    inf = np.inf
    lbg = np.concatenate([d.lbg, np.full(d.n_g, -inf), d.lbz, np.full(d.n_z, -inf)])
    ubg = np.concatenate([np.full(d.n_g, inf), d.ubg, np.full(d.n_z, inf), d.ubz])
    keep = np.isfinite(lbg) | np.isfinite(ubg)
    g = g[np.flatnonzero(keep).tolist()]
    z = ca.vertcat(d.z, s)
    opts = {"error_on_fail": False, **PLUGINS[plugin], **(options or {})}
    qp = ca.qpsol(f"{name}_qp", plugin, {"x": z, "p": d.p, "f": s ** 2 + PHASE1_REG * ca.sumsqr(d.z), "g": g}, opts)
    p = ca.MX.sym("p", d.n_p)
    r = qp(p=p, lbg=lbg[keep], ubg=ubg[keep], lbx=np.concatenate([np.full(d.n_z, -inf), [0.0]]),
           ubx=np.full(d.n_z + 1, inf))
    return ca.Function(name, [p], [r["x"][-1]], ["p"], ["s"])


def _nlp_function(d, plugin, options, name, warm: bool = False):
    """p, z_init, lam_z_init, lam_g_init -> z, f, g, lam_g, lam_z; fails (nonzero return) unless
    the solver reports success. ``warm``: IPOPT's warm-start options (NLPSolver's second solver)."""
    opts = {**nlp_options(plugin, options, warm=warm, declaration=d), "error_on_fail": True}
    solver = ca.nlpsol(f"{name}_nlp", plugin, {"x": d.z, "p": d.p, "f": d.f, "g": d.g}, opts)
    p, z0 = ca.MX.sym("p", d.n_p), ca.MX.sym("z_init", d.n_z)
    lz, lg = ca.MX.sym("lam_z_init", d.n_z), ca.MX.sym("lam_g_init", d.n_g)
    r = solver(x0=z0, p=p, lam_x0=lz, lam_g0=lg, lbg=d.lbg, ubg=d.ubg, lbx=d.lbz, ubx=d.ubz)
    return ca.Function(name, [p, z0, lz, lg], [r["x"], r["f"], r["g"], r["lam_g"], r["lam_x"]],
                       ["p", "z_init", "lam_z_init", "lam_g_init"], ["z", "f", "g", "lam_g", "lam_z"])


def check_codegen_plugin(declaration, plugin: str) -> None:
    """Raise CodegenUnsupportedError (before any C is written) for a plugin CasADi cannot generate."""
    if not isinstance(declaration, Declaration):
        raise InvalidArgumentError(f"code generation needs a Declaration; got {type(declaration).__name__}")
    valid = NLP_CODEGEN_PLUGINS if declaration.kind is ProblemKind.NLP else CODEGEN_PLUGINS
    if plugin not in valid:
        raise CodegenUnsupportedError(f"plugin {plugin!r} cannot be code generated for a {declaration.kind.value} "
                                      f"declaration; valid: {sorted(valid)}")


def default_plugin(declaration) -> str:
    """daqp for LP/QP, IPOPT for NLP (the interpreted defaults)."""
    return "ipopt" if declaration.kind is ProblemKind.NLP else "daqp"


def generate(declaration, out_dir, plugin: str | None = None, options: dict | None = None) -> GeneratedSources:
    """Write ``<name>.c`` into ``out_dir``: for LP/QP the qpsol and its phase-1 problem, for NLP
    the nlpsol with its initial guess as inputs; plus the library's hash. Written to a private
    temporary name and renamed, so a reader never sees a half-written file."""
    plugin = plugin or default_plugin(declaration)
    check_codegen_plugin(declaration, plugin)
    digest = library_hash(declaration, plugin, options)
    name = f"{declaration.name}_{plugin}_{digest}"
    out_dir = output_folder(out_dir, f"{name}.c")
    c_file = out_dir / f"{name}.c"
    if not c_file.exists():
        if declaration.kind is ProblemKind.NLP:
            functions = [_nlp_function(declaration, plugin, options, name)]
            if plugin == "ipopt":  # the warm-start solver NLPSolver switches to after its first solve
                functions.append(_nlp_function(declaration, plugin, options, f"{name}_warm", warm=True))
        else:
            functions = [_qp_function(declaration, plugin, options, name),
                         _phase1_function(declaration, plugin, options, f"{name}_phase1")]
        write_generated(functions, out_dir, name, digest)
    return GeneratedSources(name, digest, c_file, plugin)


def output_folder(out_dir, c_name: str) -> Path:
    """``out_dir`` for generated sources: RunFolderError (not a raw FileExistsError or
    PermissionError) when it is a file or cannot be written; a folder that already holds
    ``c_name`` is used as it is (a read-only cache of built libraries loads)."""
    out_dir = Path(out_dir)
    if out_dir.is_dir() and (out_dir / c_name).is_file():
        return out_dir
    return writable_folder(out_dir, "out_dir")


def write_generated(functions, out_dir, name: str, digest: str, suffix: str = "") -> Path:
    """CasADi's C of ``functions`` as ``out_dir/<name>.c`` (and its header), with the hash
    ``digest`` compiled in (``casadi_rmpc_library_hash``); kept when it exists. Written under a
    private temporary name and renamed, so a reader never sees a half-written file. ``suffix``:
    C of our own appended, which calls the generated functions (part of ``digest``'s promise)."""
    out_dir = output_folder(out_dir, f"{name}.c")
    c_file = out_dir / f"{name}.c"
    if c_file.exists():
        return c_file
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": True})
    for fn in functions:
        cg.add(fn)
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            cg.generate()
        finally:
            os.chdir(cwd)
        tmp_c = Path(tmp) / f"{name}.c"
        with open(tmp_c, "a") as fh:  # the library's own record of what it solves (F10)
            fh.write(suffix)
            fh.write(f'\nCASADI_SYMBOL_EXPORT const char* casadi_rmpc_library_hash(void) '
                     f'{{ return "{digest}"; }}\n')
        os.replace(Path(tmp) / f"{name}.h", c_file.with_suffix(".h"))
        os.replace(tmp_c, c_file)
    return c_file


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _sidecar(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def library_is_intact(lib) -> bool:
    """The library exists and its bytes match the checksum written beside it at build time (a
    truncated, corrupt or half-copied file is never loaded: loading one can crash the process)."""
    lib = Path(lib)
    side = _sidecar(lib)
    if not (lib.exists() and side.exists()):
        return False
    recorded = side.read_text().split()
    return bool(recorded) and recorded[0] == _sha256(lib)


def build(sources: GeneratedSources, compiler: str = "gcc", extra_flags=()) -> Path:
    """Compile the shared library next to the sources; reused when it exists and its checksum
    matches, rebuilt otherwise. gcc writes a private temporary file that is renamed into place
    (then its checksum beside it), so concurrent builds into one folder never race."""
    lib = sources.c_file.with_suffix(".so")
    if library_is_intact(lib):
        return lib
    if shutil.which(compiler) is None:
        raise BackendError(f"compiler {compiler!r} not found")
    cdir = os.path.dirname(ca.__file__)
    fd, tmp = tempfile.mkstemp(suffix=".so", prefix=f".{lib.stem}.", dir=lib.parent)
    os.close(fd)
    cmd = [compiler, "-O3", "-Wall", "-Werror", "-fPIC", "-shared", str(sources.c_file), "-I", f"{cdir}/include",
           "-L", cdir, *_LINK[sources.plugin], "-lm", f"-Wl,-rpath,{cdir}", "-o", tmp, *extra_flags]
    res = run_process(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        os.unlink(tmp)
        raise BackendError(f"gcc failed ({' '.join(cmd)}):\n{res.stderr[-4000:]}")
    digest = _sha256(Path(tmp))
    fd, tmp_side = tempfile.mkstemp(suffix=".sha256", prefix=f".{lib.stem}.", dir=lib.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(f"{digest} {sources.hash}\n")
    os.replace(tmp, lib)
    os.replace(tmp_side, _sidecar(lib))
    return lib


def check_library_hash(library, expected: str) -> ctypes.CDLL:
    """Open ``library`` and check the hash compiled into it (ArtifactMismatchError if it differs)."""
    library = Path(library)
    if not library.exists():
        raise InvalidArgumentError(f"library {library} does not exist")
    if not library_is_intact(library):
        raise ArtifactMismatchError(f"{library} does not match the checksum written when it was built (truncated, "
                                    "corrupt or not built by casadi_rmpc): build() rebuilds it")
    try:
        lib = ctypes.CDLL(str(library))
    except OSError as exc:
        raise ArtifactMismatchError(f"{library} cannot be loaded ({exc}); delete it to rebuild") from None
    getter = getattr(lib, "casadi_rmpc_library_hash", None)
    if getter is None:
        raise ArtifactMismatchError(f"{library} does not export casadi_rmpc_library_hash: not a casadi_rmpc library")
    getter.restype = ctypes.c_char_p
    found = getter().decode()
    if found != expected:
        raise ArtifactMismatchError(f"library {library.name} solves hash {found}, not {expected}: "
                                    "it was built for another declaration or options")
    return lib


class CompiledSolver(PackedSolver):
    """A compiled LP/QP declaration with QPSolver's call signature, Solution type and fallback."""

    def __init__(self, library, declaration, name: str, expected_hash: str, *, residual_tol: float = 1e-6,
                 fallback: str | None = "highs"):
        library = Path(library)
        check_library_hash(library, expected_hash)
        super().__init__(declaration, residual_tol=residual_tol, fallback=fallback)
        d = declaration
        self.library, self.name, self.hash = library, name, expected_hash
        self._f = ca.external(name, str(library))
        self._phase1 = ca.external(f"{name}_phase1", str(library))
        self._p = np.zeros(d.n_p)
        self._obj, self._s = np.zeros(1), np.zeros(1)
        self._buf, self._eval = self._f.buffer()
        self._buf.set_arg(0, memoryview(self._p))
        self._buf.set_res(0, memoryview(self._zg[:d.n_z]))
        self._buf.set_res(1, memoryview(self._obj))
        self._buf.set_res(2, memoryview(self._zg[d.n_z:]))
        self._pbuf, self._peval = self._phase1.buffer()
        self._pbuf.set_arg(0, memoryview(self._p))
        self._pbuf.set_res(0, memoryview(self._s))
        self.prepare_fallback()

    def _solve_primary(self, p: np.ndarray) -> Solution:
        self._p[:] = p
        t = time.perf_counter()
        self._eval()
        elapsed = time.perf_counter() - t
        ok = self._buf.ret() == 0
        status, resid = self._certify(ok)
        if status is None:
            self._peval()  # phase 1: is there any point at all?
            certified = self._pbuf.ret() == 0 and float(self._s[0]) > PHASE1_TOL
            status = Status.INFEASIBLE if certified else Status.FAILED
        return self._solution(status, p, self._obj[0], resid, elapsed, "compiled:" + ("ok" if ok else "fail"),
                              f"compiled-{self.name}")


class CompiledNLPSolver(PackedSolver):
    """A compiled NLP declaration with NLPSolver's call signature and warm starts.

    As NLPSolver, an IPOPT library holds two solvers: the first solve (no guess) runs the cold one,
    every later one (or one given ``z_init``) the warm-start one, from the previous primal and dual
    solution, so the compiled and the interpreted solver take the same path. The generated
    function reports only success or failure (no return status), so a failed compiled solve is
    ``failed`` where the interpreted IPOPT may say ``infeasible``."""

    def __init__(self, library, declaration, name: str, expected_hash: str, *, residual_tol: float = 1e-6,
                 warm_start: bool = True):
        library = Path(library)
        check_library_hash(library, expected_hash)
        super().__init__(declaration, residual_tol=residual_tol)
        self.library, self.name, self.hash = library, name, expected_hash
        self.warm_start = bool(warm_start)
        self._f = ca.external(name, str(library))
        try:
            self._f_warm = ca.external(f"{name}_warm", str(library))
        except RuntimeError:  # a plugin without the warm variant (sqpmethod, FATROP)
            self._f_warm = self._f
        self._override = None
        self._guess = None

    def reset(self) -> None:
        """Forget the previous solution: the next solve starts from the declaration's guess."""
        self._guess = None

    def solve(self, x=None, *, z_init=None, **params) -> Solution:
        """As NLPSolver.solve; ``z_init`` overrides the primal guess."""
        d = self.declaration
        base = self._guess
        self._override = None
        if z_init is not None:
            z_init = as_vector(z_init, "z_init", d.n_z)
            self._override = (z_init, base[1] if base else d.lam_g_init, base[2] if base else d.lam_z_init)
        return super().solve(x, **params)

    def _solve_primary(self, p: np.ndarray) -> Solution:
        d = self.declaration
        guess = self._override or self._guess
        warm = guess is not None
        z0, lg0, lz0 = guess if warm else (d.z_init, d.lam_g_init, d.lam_z_init)
        f_solve = self._f_warm if warm else self._f
        t = time.perf_counter()
        try:
            z, f, g, lam_g, lam_z = (np.asarray(v, float).ravel() for v in f_solve(p, z0, lz0, lg0))
            ok = True
        except RuntimeError:  # error_on_fail: the generated solver did not succeed
            z = np.full(d.n_z, np.nan)
            f, g, lam_g, lam_z, ok = np.array([np.nan]), np.full(d.n_g, np.nan), None, None, False
        elapsed = time.perf_counter() - t
        self._zg[:d.n_z] = z
        self._zg[d.n_z:] = g
        status, resid = self._certify(ok)
        status = status or Status.FAILED
        if status is Status.OPTIMAL and self.warm_start:
            self._guess = (z.copy(), lam_g.copy(), lam_z.copy())
        return self._solution(status, p, float(f[0]), resid, elapsed, "compiled:" + ("ok" if ok else "fail"),
                              f"compiled-{self.name}", lam_g=lam_g, lam_z=lam_z)


def load(library, declaration, plugin: str | None = None, options: dict | None = None, **kwargs):
    """Load a library built by :func:`build` for ``declaration``; raises ArtifactMismatchError if
    its hash differs. Returns a CompiledSolver (LP/QP) or CompiledNLPSolver (NLP)."""
    plugin = plugin or default_plugin(declaration)
    check_codegen_plugin(declaration, plugin)
    digest = library_hash(declaration, plugin, options)
    name = f"{declaration.name}_{plugin}_{digest}"
    cls = CompiledNLPSolver if declaration.kind is ProblemKind.NLP else CompiledSolver
    return cls(library, declaration, name, digest, **kwargs)


def compile_casadi_solver(declaration, out_dir, plugin: str | None = None, options: dict | None = None, **kwargs):
    """generate + build + load through CasADi's own code generation (each step skipped when its
    output exists). For QPs this re-sets the solver up at every call; the real-time QP backend is
    ``compile_solver`` (``casadi_rmpc.codegen.warm``)."""
    src = generate(declaration, out_dir, plugin, options)
    return load(build(src), declaration, src.plugin, options, **kwargs)


def compile_sqp(declaration, out_dir, **kwargs):
    """``solvers.ConvexSQPSolver`` on a compiled library of its f and (∇f, ∇²f) (``sqp_functions``,
    CasADi's generated C at -O2, named and checked by the declaration's hash; reused when it exists intact)."""
    from ..solvers.sqp import sqp_functions

    name, digest = _sqp_name(declaration)
    c_file = write_generated(list(sqp_functions(declaration, name)), out_dir, name, digest)
    # -O2: the call nodes keep the C small (6 s to build), and it evaluates in 200 µs against 270 at -O1
    lib = build(GeneratedSources(name, digest, c_file, "sqp"), extra_flags=("-O2",))
    return load_sqp(lib, declaration, **kwargs)


def _sqp_name(declaration) -> tuple[str, str]:
    digest = library_hash(declaration, "sqp", {"functions": "f|g-H-v2"})
    return f"{declaration.name}_sqp_{digest}", digest


def load_sqp(library, declaration, **kwargs):
    """A ``solvers.ConvexSQPSolver`` on a library built by ``compile_sqp`` for ``declaration``
    (ArtifactMismatchError if it was built for another); ``library`` on the solver says which."""
    from ..solvers.sqp import ConvexSQPSolver

    name, digest = _sqp_name(declaration)
    check_library_hash(library, digest)
    functions = tuple(ca.external(f"{name}_{part}", str(library)) for part in ("f", "gH"))
    solver = ConvexSQPSolver(declaration, functions=functions, **kwargs)
    solver.library = Path(library)
    return solver
