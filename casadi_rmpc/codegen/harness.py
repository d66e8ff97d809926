"""The stand-alone C harness of top-level ``codegen/``: export test vectors, build, run, compare."""

from __future__ import annotations

import importlib.resources
import json
import os
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import BackendError, InvalidArgumentError
from ..timing import time_calls
from ..solvers import QPSolver
from .compile import CODEGEN_PLUGINS, build, generate, load
from .warm import WarmDaqpSolver, generate_warm

__all__ = ["harness_dir", "RecordingSolver", "export_vectors", "build_harness", "run_harness", "codegen_report", "warm_report"]


def harness_dir() -> Path:
    """The C harness (main.c, main_warm.c, Makefile): the repository's ``codegen/`` folder,
    installed as the package data ``casadi_rmpc._harness``."""
    d = Path(importlib.resources.files("casadi_rmpc._harness"))
    if not (d / "main.c").exists():
        raise BackendError(f"the C harness is not at {d}: the installation is incomplete")
    return d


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


def export_vectors(declaration, solver: QPSolver, states, path, params=None) -> int:
    """Write n_p n_z count, then per state: ok p z. ``params``: per state, the named parameters
    of that solve (e.g. a shrinking horizon's offsets), default the declaration's.

    ok = the solver itself reported success (status optimal, or inaccurate: success reported but
    the residual certificate failed), which is what the C flag reproduces."""
    rows = []
    params = [{}] * len(states) if params is None else list(params)
    if len(params) != len(states):
        raise InvalidArgumentError(f"params: {len(params)} entries for {len(states)} states")
    for x, kw in zip(states, params):
        sol = solver.solve(x, **kw)
        p = declaration.pack(np.asarray(x, float), **kw)
        ok = sol.status in ("optimal", "inaccurate")
        z = sol.z if ok else np.zeros(declaration.n_z)
        rows.append(" ".join([str(int(ok))] + [repr(float(v)) for v in p] + [repr(float(v)) for v in z]))
    # atomically: a concurrent run into the same folder must never read a half-written file
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(f"{declaration.n_p} {declaration.n_z} {len(rows)}\n" + "\n".join(rows) + "\n")
    os.replace(tmp, path)
    return len(rows)


def build_harness(sources, out_dir) -> Path:
    """Build the stand-alone C harness for generated sources (skipped if it exists), into a
    private temporary name renamed into place (a concurrent run never executes a half-written binary)."""
    out = Path(out_dir) / f"harness_{sources.name}"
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
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise BackendError(f"harness build failed:\n{res.stdout[-2000:]}{res.stderr[-4000:]}")
    os.replace(tmp, out)
    return out


def run_harness(binary, vectors, repeats: int = 20) -> dict:
    """Run the harness on a vector file; its timing JSON plus whether its self-check passed."""
    res = subprocess.run([str(binary), str(vectors), str(repeats)], capture_output=True, text=True)
    try:
        out = json.loads(res.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError) as exc:
        raise BackendError(f"harness printed no result: {res.stdout} {res.stderr}") from exc
    out["self_check_passed"] = res.returncode == 0
    return out


def _median_us(fn, xs) -> float:
    return time_calls(fn, xs)["median_s"] * 1e6


def codegen_report(name: str, declaration, out_dir, samples: int = 1000, lim=None, seed: int = 0,
                   harness_cases: int = 200, repeats: int = 20) -> dict:
    """generate + build + harness + self-check for one declaration; the codegen.json entry."""
    out_dir = Path(out_dir)
    src = generate(declaration, out_dir)
    lib = build(src)
    compiled = load(lib, declaration)
    interpreted = QPSolver(declaration, fallback=None)
    rng = np.random.default_rng(seed)
    lim = 12.0 if lim is None else float(lim)  # states uniform in [-lim, lim]^nx
    xs = rng.uniform(-lim, lim, size=(samples, declaration.nx))
    referee = _Referee(declaration)
    mism, resolved, diff = referee.compare(interpreted, compiled, xs)
    vec = out_dir / f"{src.name}.vectors.txt"
    export_vectors(declaration, interpreted, xs[: min(samples, harness_cases)], vec)
    h = run_harness(build_harness(src, out_dir), vec, repeats)
    return {"solver": name, "library": str(lib), "hash": src.hash,
            "harness_median_us": h["median_us"], "harness_p99_us": h["p99_us"],
            "harness_self_check_passed": h["self_check_passed"], "harness_cases": h["cases"],
            "python_compiled_median_us": _median_us(compiled.solve, xs[:200]),
            "python_interpreted_median_us": _median_us(interpreted.solve, xs[:200]),
            "equivalence_samples": samples, "equivalence_max_abs_diff": diff, "status_mismatches": int(mism),
            "resolved_interpreted_failures": int(resolved),
            **warm_report(declaration, out_dir, xs, interpreted, harness_cases, repeats, referee)}


class _Referee:
    """Where the interpreted daqp gives no clean verdict ("failed": e.g. cycling; "inaccurate":
    success claimed, residual too large) and a compiled solver answers, HiGHS decides: if it
    agrees with the compiled answer the state counts as resolved, not as a mismatch."""

    def __init__(self, declaration):
        self.declaration, self._highs = declaration, None

    def compare(self, interpreted, other, xs) -> tuple[int, int, float]:
        """(status mismatches, resolved interpreted failures, max |Δu| where both are optimal)."""
        mism, resolved, diff = 0, 0, 0.0
        for x in xs:
            a, b = interpreted.solve(x), other.solve(x)
            if a.status != b.status:
                if self.resolves(x, a, b):
                    resolved += 1
                else:
                    mism += 1
            elif a.success:
                diff = max(diff, float(np.max(np.abs(a.u - b.u))))
        return mism, resolved, diff

    def resolves(self, x, interpreted_sol, other) -> bool:
        if interpreted_sol.status not in ("failed", "inaccurate"):
            return False
        if self._highs is None:
            self._highs = QPSolver(self.declaration, plugin="highs", fallback=None)
        return self._highs.solve(x).status == other.status


def warm_report(declaration, out_dir, xs, interpreted, harness_cases: int = 200, repeats: int = 20,
                referee=None) -> dict:
    """The warm-started DAQP backend on the same states: equivalence with the interpreted solver
    (statuses; u within the solvers' tolerance), its C harness and its Python latency.

    States where the interpreted daqp gave no clean verdict and HiGHS agrees with the warm
    solver are counted in ``warm_resolved_interpreted_failures``, not as mismatches."""
    referee = referee or _Referee(declaration)
    out_dir = Path(out_dir)
    src = generate_warm(declaration, out_dir)
    warm = WarmDaqpSolver(build(src), declaration)
    warm.reset()
    mism, resolved, diff = referee.compare(interpreted, warm, xs)
    vec = out_dir / f"{src.name}.vectors.txt"
    warm.reset()
    export_vectors(declaration, warm, xs[:harness_cases], vec)
    binary = build_harness(src, out_dir)
    h = run_harness(binary, vec, repeats)
    # consecutive states, as in a control loop: a random walk (steps of 0.02 per coordinate) from 0
    walk = np.cumsum(np.random.default_rng(1).normal(scale=0.02, size=(harness_cases, declaration.nx)), axis=0)
    seq = out_dir / f"{src.name}.sequence.txt"
    warm.reset()
    export_vectors(declaration, warm, walk, seq)
    hs = run_harness(binary, seq, repeats)
    return {"warm_library": str(src.c_file.with_suffix(".so")), "warm_hash": src.hash,
            "warm_harness_median_us": h["median_us"], "warm_harness_p99_us": h["p99_us"],
            "warm_harness_self_check_passed": h["self_check_passed"] and hs["self_check_passed"],
            "warm_harness_sequence_median_us": hs["median_us"], "warm_harness_sequence_p99_us": hs["p99_us"],
            "warm_python_median_us": _median_us(warm.solve, xs[:200]),
            "warm_equivalence_max_abs_diff": diff, "warm_status_mismatches": int(mism),
            "warm_resolved_interpreted_failures": int(resolved),
            "warm_matrix_parameters": warm.matrix_parameters}
