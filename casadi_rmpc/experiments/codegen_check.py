"""The code generation self-check behind ``casadi-rmpc codegen``: for one declaration, generate
and build the C solver and its warm-started DAQP backend, compare both with the interpreted solver
on random states (HiGHS referees where the interpreted solver gives no clean verdict), run the C
harness and time every path; one ``codegen.json`` entry."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..codegen.compile import build, generate, load
from ..codegen.harness import build_harness, export_vectors, run_harness
from ..codegen.warm import WarmDaqpSolver, generate_warm
from ..solvers import QPSolver
from ..timing import time_calls
from .seeds import stream

__all__ = ["codegen_report", "warm_report"]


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
    rng = stream(seed)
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
