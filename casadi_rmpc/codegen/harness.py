"""The stand-alone C harness of top-level ``codegen/``: export test vectors, build, run, compare."""

from __future__ import annotations

import hashlib
import importlib.resources
import json
import os
from pathlib import Path

import casadi as ca
import numpy as np

from .._process import run as run_process
from ..errors import BackendError, InvalidArgumentError
from ..solvers import QPSolver
from .compile import CODEGEN_PLUGINS, GeneratedSources, build, check_library_hash, output_folder

__all__ = ["harness_dir", "build_harness_library", "RecordingSolver", "export_vectors", "build_harness", "run_harness"]


def harness_dir() -> Path:
    """The C harness (main.c, main_warm.c, Makefile): the repository's ``codegen/`` folder,
    installed as the package data ``casadi_rmpc._harness``."""
    d = Path(importlib.resources.files("casadi_rmpc._harness"))
    if not (d / "main.c").exists():
        raise BackendError(f"the C harness is not at {d}: the installation is incomplete")
    return d


def build_harness_library(source: str, out_dir, plugin: str, defines: dict | None = None) -> Path:
    """One of the harness folder's invariant C files (``source``: a kernel that serves every size)
    as a shared library in ``out_dir``, named and hash-stamped by its text; reused when intact.
    ``defines``: macros written above the text (a build for one shape), part of the name and hash."""
    defines = defines or {}
    text = "".join(f"#define {k} {v}\n" for k, v in defines.items()) + (harness_dir() / source).read_text()
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    name = f"{Path(source).stem}_{digest}"
    out = output_folder(out_dir, f"{name}.c")
    c_file = out / f"{name}.c"
    if not c_file.exists():
        tmp = c_file.with_suffix(".c.tmp")
        tmp.write_text(text + f'\nconst char* casadi_rmpc_library_hash(void) {{ return "{digest}"; }}\n')
        tmp.replace(c_file)
    lib = build(GeneratedSources(name, digest, c_file, plugin))
    check_library_hash(lib, digest)
    return lib


class RecordingSolver:
    """A solver that remembers every call (state and named parameters): the sequence a control
    loop asked for, to replay in the C harness (``export_vectors(..., params=...)``) or in a benchmark."""

    def __init__(self, solver):
        self.solver, self.calls = solver, []

    @property
    def declaration(self):
        return self.solver.declaration

    def solve(self, x, **params):
        """Record the call, then solve it."""
        self.calls.append((np.array(x, float), params))
        return self.solver.solve(x, **params)

    def solve_packed(self, p):
        """Record the call (its state and every named parameter), then solve it."""
        d = self.declaration
        state = d.mpc.state_parameter if d.mpc is not None else None
        x = np.array(p[d.state_slice], float) if state is not None else None
        self.calls.append((x, {n: np.array(p[sl], float) for n, (sl, _) in d.parameters.items() if n != state}))
        return self.solver.solve_packed(p)


def export_vectors(declaration, solver: QPSolver, states, path, params=None) -> int:
    """Write n_p n_z count, then per state: ok p z. ``params``: per state, the named parameters
    of that solve (e.g. a shrinking horizon's offsets), default the declaration's.

    ok = 1 when the solver itself reported success (status optimal, or inaccurate: success
    reported but the residual certificate failed), which is what the C flag reproduces; 0 when
    it reported failure; 2 when its primary's answer failed the certificate and the interpreted
    fallback answered: the C solver has no fallback, so such a case is solved but not compared
    (its z need not match where the QP's optimum is not unique)."""
    rows = []
    params = [{}] * len(states) if params is None else list(params)
    if len(params) != len(states):
        raise InvalidArgumentError(f"params: {len(params)} entries for {len(states)} states")
    for x, kw in zip(states, params):
        sol = solver.solve(x, **kw)
        p = declaration.pack(np.asarray(x, float), **kw)
        ok = sol.status in ("optimal", "inaccurate")
        fell_back = getattr(solver, "fallback", None) is not None and sol.solver == solver.fallback
        z = sol.z if ok else np.zeros(declaration.n_z)
        flag = 2 if fell_back else int(ok)
        rows.append(" ".join([str(flag)] + [repr(float(v)) for v in p] + [repr(float(v)) for v in z]))
    # atomically: a concurrent run into the same folder must never read a half-written file
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(f"{declaration.n_p} {declaration.n_z} {len(rows)}\n" + "\n".join(rows) + "\n")
    os.replace(tmp, path)
    return len(rows)


def _harness_sources_hash() -> str:
    """Of the harness's own C sources: a binary built from older ones is never reused."""
    h = hashlib.sha256()
    for name in ("main.c", "main_warm.c", "harness_common.h"):
        h.update((harness_dir() / name).read_bytes())
    return h.hexdigest()[:8]


def build_harness(sources, out_dir) -> Path:
    """Build the stand-alone C harness for generated sources (skipped if it exists), into a
    private temporary name renamed into place (a concurrent run never executes a half-written binary)."""
    out = Path(out_dir) / f"harness_{sources.name}_{_harness_sources_hash()}"
    if out.exists():
        return out
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp").resolve()
    if sources.plugin == "daqp-warm":
        cmd = ["make", "-s", "-C", str(harness_dir()), "warm", f"SRC={sources.c_file.resolve()}",
               f"CASADI_DIR={os.path.dirname(ca.__file__)}", f"OUT={tmp}"]
    else:
        cmd = ["make", "-s", "-C", str(harness_dir()), f"SOLVER={sources.name}", f"SRC={sources.c_file.resolve()}",
               f"CASADI_DIR={os.path.dirname(ca.__file__)}", f"LIBS={' '.join(CODEGEN_PLUGINS[sources.plugin])}",
               f"OUT={tmp}"]
    res = run_process(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise BackendError(f"harness build failed:\n{res.stdout[-2000:]}{res.stderr[-4000:]}")
    os.replace(tmp, out)
    return out


def run_harness(binary, vectors, repeats: int = 20) -> dict:
    """Run the harness on a vector file; its timing JSON plus whether its self-check passed."""
    res = run_process([str(binary), str(vectors), str(repeats)], capture_output=True, text=True)
    try:
        out = json.loads(res.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError) as exc:
        raise BackendError(f"harness printed no result: {res.stdout} {res.stderr}") from exc
    out["self_check_passed"] = res.returncode == 0
    return out
