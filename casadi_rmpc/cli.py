"""Command line: ``casadi-rmpc list | run ID [--fast] [--seed S] [--out DIR] | codegen ID [--out DIR] | bench``."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from .errors import UnknownScenarioError

__all__ = ["main"]


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if np.isfinite(f) else str(f)
    return obj


def _summary(results: dict, limit: int = 12) -> str:
    lines = []
    for k, v in results.items():
        if isinstance(v, (int, float, bool)) or (isinstance(v, str) and len(v) < 80):
            lines.append(f"  {k}: {v}")
        elif isinstance(v, dict):
            scalars = [(a, b) for a, b in v.items() if isinstance(b, (int, float, bool))]
            if scalars:
                lines.append(f"  {k}: " + ", ".join(f"{a}={b:.4g}" if isinstance(b, float) else f"{a}={b}"
                                                    for a, b in scalars))
        if len(lines) >= limit:
            break
    return "\n".join(lines)


def run_scenario(scenario_id: str, fast: bool = False, seed: int = 0, out: str | Path | None = None) -> dict:
    """Run one registered scenario and write ``results.json`` and its figures to ``out``."""
    from . import scenarios

    module = scenarios.load(scenario_id)
    out = Path(out or Path("out") / scenario_id)
    out.mkdir(parents=True, exist_ok=True)
    np.random.seed(seed)
    t0 = time.perf_counter()
    results = module.run(fast=fast, seed=seed, out=out)
    results = {"scenario": scenario_id, "fast": bool(fast), "seed": int(seed), **results,
               "wall_time_s": time.perf_counter() - t0}
    (out / "results.json").write_text(json.dumps(_jsonable(results), indent=1))
    return results


def _codegen(args) -> int:
    from . import scenarios
    from casadi_rmpc.codegen.harness import codegen_report

    try:
        module = scenarios.load(args.id)
    except UnknownScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not hasattr(module, "codegen_declarations"):
        print(f"error: scenario {args.id} has no solver to generate", file=sys.stderr)
        return 2
    out = Path(args.out or Path("out") / args.id / "codegen")
    out.mkdir(parents=True, exist_ok=True)
    report = {"scenario": args.id, "solvers": {}}
    for name, decl in module.codegen_declarations().items():
        lim = 35.0 if decl.nx == 2 and "lrbf" in name else 9.0  # beyond X, so infeasible states are sampled
        entry = codegen_report(name, decl, out, samples=args.samples, lim=lim)
        report["solvers"][name] = entry
        print(f"{name}: harness median {entry['harness_median_us']:.1f} us (p99 {entry['harness_p99_us']:.1f}), "
              f"python compiled {entry['python_compiled_median_us']:.0f} us, interpreted "
              f"{entry['python_interpreted_median_us']:.0f} us, status mismatches {entry['status_mismatches']}, "
              f"self-check {'passed' if entry['harness_self_check_passed'] else 'FAILED'}")
    (out / "codegen.json").write_text(json.dumps(_jsonable(report), indent=1))
    print(f"codegen report: {out / 'codegen.json'}")
    ok = all(e["harness_self_check_passed"] and e["status_mismatches"] == 0 for e in report["solvers"].values())
    return 0 if ok else 1


def main(argv=None) -> int:
    """Entry point of ``casadi-rmpc``; returns the exit status."""
    parser = argparse.ArgumentParser(prog="casadi-rmpc", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="print the registered scenario ids")
    p_run = sub.add_parser("run", help="run one scenario")
    p_run.add_argument("id")
    p_run.add_argument("--fast", action="store_true", help="reduced but honest version (stated in results)")
    p_run.add_argument("--seed", type=int, default=0)
    p_run.add_argument("--out", default=None, help="output folder (default out/ID)")
    p_cg = sub.add_parser("codegen", help="generate, build and self-check a scenario's C solvers")
    p_cg.add_argument("id")
    p_cg.add_argument("--out", default=None, help="output folder (default out/ID/codegen)")
    p_cg.add_argument("--samples", type=int, default=1000, help="random states for the equivalence check")
    p_bench = sub.add_parser("bench", help="run the benchmarks and write their JSON")
    p_bench.add_argument("--out", default="out/bench.json")
    p_bench.add_argument("--fast", action="store_true")
    args = parser.parse_args(argv)

    if args.command == "list":
        from . import scenarios

        print("\n".join(scenarios.ids()))
        return 0
    if args.command == "run":
        from . import scenarios

        if args.id not in scenarios.REGISTRY:  # checked first: a KeyError inside a scenario is a bug, not an id
            print(f"error: {UnknownScenarioError(scenarios.unknown_message(args.id))}", file=sys.stderr)
            return 2
        results = run_scenario(args.id, args.fast, args.seed, args.out)
        out = Path(args.out or Path("out") / args.id)
        print(f"{args.id}: done in {results['wall_time_s']:.1f} s{' (fast mode)' if args.fast else ''}")
        print(_summary(results))
        print(f"results: {out / 'results.json'}")
        return 0
    if args.command == "codegen":
        return _codegen(args)
    if args.command == "bench":
        from casadi_rmpc.benchmarks import run_all

        report = run_all(fast=args.fast)
        path = Path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(_jsonable(report), indent=1))
        print(f"benchmarks written to {path}")
        return 0
    return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
