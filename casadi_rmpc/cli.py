"""Command line: ``casadi-rmpc list | run ID [--fast] [--seed S] [--out DIR] | codegen ID [--out DIR] |
export ID [--out DIR] | report | bench``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .errors import InvalidArgumentError, RmpcError, RunFolderError, UnknownScenarioError
from .experiments import runner
from .experiments.outputs import check_writable
from .experiments.seeds import stream

__all__ = ["main", "run_scenario", "STRICT_EXIT"]

#: ``run --strict``'s exit status when a claim does not hold (1 is a failed run, 2 bad input)
STRICT_EXIT = 3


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


def run_scenario(scenario_id: str, fast: bool = False, seed: int = 0, out: str | Path | None = None,
                 force: bool = False, workers: int | None = None, scheduler: str | None = None) -> dict:
    """Run the registered scenario ``scenario_id`` (``experiments.runner.run_module`` on its
    module): ``results.json`` and its figures in ``out``."""
    from . import scenarios

    return runner.run_module(scenarios.load(scenario_id), scenario_id, fast, seed, out, force=force,
                               workers=workers, scheduler=scheduler)


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer; got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer; got {value}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be an integer; got {text!r}") from None
    if not 0 <= value < 2 ** 32:
        raise argparse.ArgumentTypeError(f"--seed must be in [0, 2^32); got {value}")
    return value


def _interrupted(signum, frame):  # SIGTERM ends a run like Ctrl-C: marked interrupted, exit 128 + signal
    raise KeyboardInterrupt(signum)


def _codegen(args) -> int:
    from . import scenarios
    from .experiments.codegen_check import codegen_report
    from .experiments.outputs import write_json

    try:
        rec = scenarios.record(args.id)
    except UnknownScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if rec.codegen_declarations is None:
        print(f"error: scenario {args.id} has no solver to generate", file=sys.stderr)
        return 2
    out = Path(args.out or Path("out") / args.id / "codegen")
    if " " in str(out.resolve()):  # the C harness is built by make, which splits paths at spaces
        raise RunFolderError(f"--out {out}: the C harness is built with make, which cannot take a path with a space")
    check_writable(out, "--out")
    report = {"scenario": args.id, "solvers": {}}
    decls = rec.codegen_declarations()
    for i, (name, decl) in enumerate(decls.items(), start=1):
        print(f"[{i}/{len(decls)}] {name}: generate, build (gcc), check {args.samples} states against the "
              "interpreted solver, run the C harness ...", flush=True)
        entry = codegen_report(name, decl, out, samples=args.samples, lim=rec.codegen_box)
        report["solvers"][name] = entry
        print(f"    harness median {entry['harness_median_us']:.1f} us (p99 {entry['harness_p99_us']:.1f}), "
              f"python compiled {entry['python_compiled_median_us']:.0f} us, interpreted "
              f"{entry['python_interpreted_median_us']:.0f} us, warm-started {entry['warm_python_median_us']:.0f} us, "
              f"status mismatches {entry['status_mismatches']}, "
              f"self-check {'passed' if entry['harness_self_check_passed'] else 'FAILED'}", flush=True)
    write_json(out / "codegen.json", runner.jsonable(report))
    print(f"codegen report: {out / 'codegen.json'}")
    ok = all(e["harness_self_check_passed"] and e["status_mismatches"] == 0 for e in report["solvers"].values())
    return 0 if ok else 1


def _export_targets(target: str):
    """(name -> declaration or bank, sampling box) of a scenario id or of ``module:function``
    (a user's own function returning a Declaration, a DeclarationBank, a solver, or a dict of them)."""
    import importlib

    from . import scenarios
    from .experiments.runner import DEFAULT_CODEGEN_BOX

    if ":" in target:
        mod_name, fn_name = target.split(":", 1)
        if os.getcwd() not in sys.path and "" not in sys.path:  # `python -m` would find the user's module here too
            sys.path.insert(0, os.getcwd())
        try:
            fn = getattr(importlib.import_module(mod_name), fn_name)
        except (ImportError, AttributeError) as exc:
            raise InvalidArgumentError(f"{target}: {exc}") from None
        made = fn()
        return (made if isinstance(made, dict) else {fn_name: made}), DEFAULT_CODEGEN_BOX
    rec = scenarios.record(target)
    if rec.export_controllers is None:
        raise InvalidArgumentError(f"scenario {target} has no controller to export")
    return rec.export_controllers(), rec.codegen_box


def _print_m4(m4: dict) -> bool:
    """One line per precision of the emulated Cortex-M4F; False when a run does not fit the part,
    exits non-zero or loses a status."""
    part, good = m4["part"], True
    for precision, r in m4["emulated"]["precision"].items():
        if not r["fits_part"]:
            print(f"    Cortex-M4 {precision}: REFUSED, does not fit {part['name']} ({part['flash_kib']} KiB flash, "
                  f"{part['ram_kib']} KiB RAM): overflows by {r['overflow_bytes']} bytes; run on the board's "
                  "memory instead:", flush=True)
            good = False
        fine = r["exit_code"] == 0 and r["status_mismatches"] == 0
        good = good and fine
        ips = r["instructions_per_step"]
        print(f"    Cortex-M4 {precision}: {'matches' if fine else 'DOES NOT MATCH'}, {r['status_mismatches']} status "
              f"mismatches, max rel |du| {r['max_rel_diff']:.1e}, {ips['median']:.0f} instructions per step median "
              f"(max {ips['max']:.0f}, ~{ips['median'] / part['mhz']:.0f} us at {part['mhz']:g} MHz)", flush=True)
    print(f"    Cortex-M4 controller: {m4['float']['flash_bytes']} B flash, {m4['float']['ram_bytes']} B RAM in float "
          f"({m4['flash_bytes']} / {m4['ram_bytes']} B in double)", flush=True)
    return good


def _export(args) -> int:
    """``casadi-rmpc export ID|module:function --out DIR``: every controller as a self-contained
    C99 folder DIR/<controller>/, verified by a clean-room build and the example, then run on an
    emulated Cortex-M4F in float and double where the tools are installed (codegen.cortex_m4);
    DIR/export.json (exit 1 when a controller is refused, a folder does not match, a float build
    loses a status, or a runner does not fit the part)."""
    from .codegen.cortex_m4 import cortex_m4_report, toolchain
    from .codegen.export import export, export_members, verify_export
    from .errors import CodegenUnsupportedError
    from .experiments.outputs import write_json

    try:
        targets, box = _export_targets(args.id)
    except InvalidArgumentError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or Path("out") / args.id.replace(":", "_") / "export")
    check_writable(out, "--out")
    report, ok = {"target": args.id, "controllers": {}}, True
    for i, (name, what) in enumerate(targets.items(), start=1):
        print(f"[{i}/{len(targets)}] {name}: export, clean-room build, the example against Python ...",
              flush=True)
        spec = dict(what) if isinstance(what, dict) else {"what": what}  # a dict: export()'s keywords too
        what = spec.pop("what")
        try:
            nx = export_members(what)[0][0].nx  # an RTIScheme too (codegen.SelfExporting)
            if "states" not in spec:
                spec["states"] = stream(args.seed, "codegen_states").uniform(-box, box, (args.samples, nx))
            if args.part is not None:
                spec["part"] = args.part
            folder = export(what, out, name, force=args.force, **spec)
        except CodegenUnsupportedError as exc:  # nothing written for it: the command did not do what was asked
            report["controllers"][name] = {"refused": str(exc)}
            print(f"    refused: {exc}", flush=True)
            ok = False
            continue
        host = verify_export(folder)
        m4 = None if args.no_m4 else cortex_m4_report(folder)
        entry = {"folder": folder.name, "host": host, "cortex_m4": m4}
        report["controllers"][name] = entry
        # a float build that loses a status is a failure, on the host as on the target
        good = host["exit_code"] == 0 and host["allocations_after_init"] == 0 and \
            host.get("single", {}).get("status_mismatches", 0) == 0
        print(f"    {'matches' if good else 'DOES NOT MATCH'}: {host['status_mismatches']} status mismatches "
              f"({host.get('single', {}).get('status_mismatches', 0)} in float), max |du| {host['max_abs_diff']:.1e}, "
              f"{host['allocations_after_init']} allocations, step {host['step_us']['median']:.1f} us median "
              f"(p99 {host['step_us']['p99']:.1f})", flush=True)
        if m4 is not None:
            good = _print_m4(m4) and good
        ok = ok and good
    missing = None if args.no_m4 else toolchain()
    if missing is not None:
        print(f"Cortex-M4: not run ({missing})")
        report["cortex_m4_skipped"] = missing
    write_json(out / "export.json", runner.jsonable(report))
    print(f"export report: {out / 'export.json'}")
    return 0 if ok else 1


def main(argv=None) -> int:
    """Entry point of ``casadi-rmpc``; returns the exit status."""
    import signal

    from . import __version__

    parser = argparse.ArgumentParser(prog="casadi-rmpc", description=__doc__)
    parser.add_argument("--version", action="version", version=f"casadi-rmpc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p_list = sub.add_parser("list", help="the registered scenarios: id, title, what each supports")
    p_list.add_argument("--ids", action="store_true", help="print only the ids, one per line")
    p_run = sub.add_parser("run", help="run one scenario, write results.json and figures")
    p_run.add_argument("id", help="a scenario id (see `casadi-rmpc list`)")
    p_run.add_argument("--fast", action="store_true", help="reduced but honest version (stated in results)")
    p_run.add_argument("--seed", type=_seed, default=0, help="random seed, an integer in [0, 2^32) (default 0)")
    p_run.add_argument("--out", default=None, help="output folder (default out/ID)")
    p_run.add_argument("--workers", type=int, default=None,
                       help="campaign scenarios: local worker processes (default: one per core)")
    p_run.add_argument("--scheduler", default=None, help="campaign scenarios: a Dask scheduler address")
    p_run.add_argument("--force", action="store_true",
                       help="write into a folder that holds another scenario's outputs")
    p_run.add_argument("--strict", action="store_true",
                       help=f"exit {STRICT_EXIT} when one of the scenario's claims does not hold (for CI)")
    p_cg = sub.add_parser("codegen", help="generate, build and self-check a scenario's C solvers")
    p_cg.add_argument("id", help="a scenario id with C solvers (see `casadi-rmpc list`)")
    p_cg.add_argument("--out", default=None, help="output folder (default out/ID/codegen)")
    p_cg.add_argument("--samples", type=_positive, default=1000, help="random states for the equivalence check")
    p_ex = sub.add_parser("export", help="a scenario's controllers as self-contained C99 folders, verified")
    p_ex.add_argument("id", help="a scenario id with C solvers (see `casadi-rmpc list`), or module:function "
                                 "returning a declaration, a bank, or a dict of them")
    p_ex.add_argument("--out", default=None, help="output folder (default out/ID/export)")
    p_ex.add_argument("--samples", type=_positive, default=1000, help="recorded states checked in the example")
    p_ex.add_argument("--seed", type=_seed, default=0, help="seed of the recorded states (default 0)")
    p_ex.add_argument("--force", action="store_true",
                      help="replace a folder this library exported (its export.hash stamp) for another declaration; "
                           "a folder without the stamp, or holding files the export did not write, is never replaced")
    p_ex.add_argument("--part", default=None, help="the Cortex-M4F whose flash and RAM the bare-metal runner links "
                                                   "into: a name of codegen.PARTS (default cortex-m4f-512k-128k)")
    p_ex.add_argument("--no-m4", action="store_true",
                      help="skip the emulated Cortex-M4F runs (QEMU); the host checks still run")
    p_rep = sub.add_parser("report", help="run scenarios, write REPORT.md and an index.html gallery")
    p_rep.add_argument("--fast", action="store_true", help="every scenario in its fast mode")
    p_rep.add_argument("--only", nargs="+", default=None, metavar="ID", help="these scenarios only")
    p_rep.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    p_rep.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    p_rep.add_argument("--scheduler", default=None, help="a Dask scheduler address")
    p_rep.add_argument("--out", default="out/report", help="output folder (default out/report)")
    p_rep.add_argument("--timeout", type=float, default=None, metavar="S",
                       help="seconds per scenario, each then in a process of its own (default: no limit)")
    p_rep.add_argument("--reuse", action="store_true",
                       help="re-evaluate the claims of complete results already in --out instead of running again")
    p_bench = sub.add_parser("bench", help="run the benchmarks and write their JSON")
    p_bench.add_argument("--out", default="out/bench.json", help="the JSON file to write (default out/bench.json)")
    p_bench.add_argument("--fast", action="store_true", help="fewer repetitions")
    p_bench.add_argument("--only", nargs="+", metavar="NAME", help="run only these benchmarks (e.g. sets nmpc)")
    args = parser.parse_args(argv)
    try:
        previous = signal.signal(signal.SIGTERM, _interrupted)
    except ValueError:  # not the main thread (main() called from a worker thread): keep the default
        previous = None
    try:
        return _dispatch(args)
    except KeyboardInterrupt as exc:
        code = 128 + (exc.args[0] if exc.args and isinstance(exc.args[0], int) else signal.SIGINT)
        where = f" ({args.out or 'out/' + args.id} is marked interrupted in run.json)" if args.command == "run" else ""
        print(f"\ncasadi-rmpc {args.command}: interrupted{where}", file=sys.stderr)  # after a progress bar
        return code
    except RmpcError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _dispatch(args) -> int:
    if args.command == "list":
        from . import scenarios

        for sid in scenarios.ids():
            print(sid if args.ids else "\t".join([sid, *scenarios.describe(sid)]))
        return 0
    if args.command == "run":
        from . import scenarios

        if args.id not in scenarios.REGISTRY:  # checked first: a KeyError inside a scenario is a bug, not an id
            print(f"error: {UnknownScenarioError(scenarios.unknown_message(args.id))}", file=sys.stderr)
            return 2
        results = run_scenario(args.id, args.fast, args.seed, args.out, force=args.force, workers=args.workers,
                               scheduler=args.scheduler)
        out = Path(args.out or Path("out") / args.id)
        print(f"{args.id}: done in {results['wall_time_s']:.1f} s{' (fast mode)' if args.fast else ''}")
        print(_summary(results))
        checks = results.get("claim_checks", [])
        failing = [c for c in checks if c.get("holds") is not True]
        print(f"claims: {len(checks) - len(failing)} of {len(checks)} hold"
              + ("" if not failing else " (not: " + ", ".join(
                  f"{c['name']} [{c['kind']}{'' if c.get('holds') is False else ', not measured'}]"
                  for c in failing) + ")"))
        print(f"results: {out / 'results.json'}")
        return STRICT_EXIT if args.strict and failing else 0
    if args.command == "codegen":
        return _codegen(args)
    if args.command == "export":
        return _export(args)
    if args.command == "report":
        from . import scenarios
        from .experiments.report import run_report

        unknown = [i for i in args.only or () if i not in scenarios.REGISTRY]
        if unknown:
            raise UnknownScenarioError(scenarios.unknown_message(unknown[0]))
        entries = run_report(args.out, scenarios.REGISTRY, fast=args.fast, only=args.only, seed=args.seed, workers=args.workers,
                             scheduler=args.scheduler, timeout=args.timeout, reuse=args.reuse)
        failed = [e["id"] for e in entries if e["status"] != "complete"]
        print(f"report: {Path(args.out) / 'REPORT.md'}, {Path(args.out) / 'index.html'}"
              + (f" ({len(failed)} failed: {', '.join(failed)})" if failed else ""))
        return 1 if failed else 0
    if args.command == "bench":
        path = Path(args.out)
        if path.is_dir():
            raise RunFolderError(f"--out {path} is a folder; give a file name")
        check_writable(path.parent, "--out")  # fail before an hour of benchmarks, not after
        from casadi_rmpc.benchmarks import run_all

        from .experiments.outputs import write_json

        report = run_all(fast=args.fast, only=args.only)
        write_json(path, runner.jsonable(report))
        print(f"benchmarks written to {path}")
        return 0
    return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
