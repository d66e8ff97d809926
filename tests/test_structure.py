"""Tests that guard the structure docs/architecture.md draws: the one-way data flow between
layers, a docstring on everything public, one error hierarchy that is actually used."""

import ast
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import casadi_rmpc
from casadi_rmpc import errors
from casadi_rmpc._optional import EXTRA_MODULES

ROOT = Path(casadi_rmpc.__file__).parent

#: the layers of docs/architecture.md, left to right; a module may import only from its own layer
#: or layers to its left. Only the top (the CLI, the scenarios, the benchmarks) may import anything.
LAYERS = [
    {"errors", "_validate", "_optional", "_capture", "_process", "plotting", "timing", "__version__"},  # utilities that know no domain type
    {"systems"},
    {"sets"},
    {"learning"},
    {"formulations"},
    {"solvers"},
    {"codegen"},  # C from declarations; what it accepts from above are protocols (codegen.protocols)
    {"trajopt"},  # declares with formulations, solves with solvers, compiles and exports with codegen
    {"runtime"},
    {"plants"},
    {"experiments"},  # campaigns, run folders, claims, the runner and the report
    {"algorithms"},  # the text's learning and application algorithms; their campaign tasks use experiments
]
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}
TOP = len(LAYERS)


def _layer_of(module: str) -> str:
    """casadi_rmpc.sets.polytope -> sets."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _package_modules():
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = ["casadi_rmpc", *rel.parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def _imports(module: str, path: Path):
    """Every import of a casadi_rmpc module in ``path``, lazy ones included; those under
    ``if TYPE_CHECKING:`` (annotations only, never run) are not imports."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                   and getattr(block.test, "id", getattr(block.test, "attr", "")) == "TYPE_CHECKING"
                   for n in ast.walk(block)}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("casadi_rmpc"):
                    yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("casadi_rmpc"):
                if target == "casadi_rmpc" or (node.level and not node.module):
                    for a in node.names:  # from .. import sets
                        yield f"{target}.{a.name}", node.lineno
                else:
                    yield target, node.lineno


#: package modules above every layer
TOP_MODULES = {"cli", "scenarios", "benchmarks", "_harness", "__init__", "__main__"}


def test_every_package_module_has_a_layer():
    """A new module or subpackage must be placed in LAYERS (or be one of the top modules)."""
    loose = sorted({_layer_of(m) for m, _ in _package_modules()} - set(RANK) - TOP_MODULES)
    assert not loose, f"modules outside the layers of docs/architecture.md: {loose}"


def test_only_the_cli_imports_the_scenarios():
    """The library never depends on its application: the scenario modules are handed in."""
    bad = [f"{path.relative_to(ROOT.parent)}:{line}" for module, path in _package_modules()
           if _layer_of(module) not in ("cli", "scenarios")
           for target, line in _imports(module, path) if target.startswith("casadi_rmpc.scenarios")]
    assert not bad, "imports of casadi_rmpc.scenarios outside the CLI:\n" + "\n".join(bad)


def test_notebooks_and_docs_use_the_library_not_the_scenarios():
    """A user copies what a notebook or a doc page shows: it must import library API only."""
    repo = Path(__file__).resolve().parents[1]
    pages = sorted(repo.glob("notebooks/*.ipynb")) + sorted(repo.glob("docs/*.md")) + [repo / "README.md"]
    bad = [f"{p.relative_to(repo)}: {line.strip()[:80]}" for p in pages if p.exists()
           for line in p.read_text().splitlines()
           if re.search(r"(from|import) (casadi_rmpc\.)?scenarios\b", line)]
    assert len(pages) > 10 and not bad, "import a scenario module: " + "; ".join(bad)


def test_every_subpackage_is_installed():
    """setup.cfg lists its packages by name: a new subpackage missing there is left out of the wheel."""
    repo = Path(__file__).resolve().parents[1]
    listed = set(repo.joinpath("setup.cfg").read_text().split())
    found = {".".join(p.parent.relative_to(repo).parts) for p in (repo / "casadi_rmpc").rglob("__init__.py")}
    assert found and not found - listed, f"subpackages missing from setup.cfg: {sorted(found - listed)}"


def test_no_module_keeps_a_mutable_cache():
    """Module-level dicts, lists and sets that are filled at run time hide state between calls and
    tests; the one per-process cache of campaign tasks is ``experiments.montecarlo.worker_cache``."""
    allowed = {("experiments/montecarlo.py", "_PROCESS_CACHE")}
    bad = []
    for path in ROOT.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in tree.body:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) \
                else []
            value = getattr(node, "value", None)
            empty = isinstance(value, (ast.Dict, ast.List, ast.Set)) and not (
                getattr(value, "keys", None) or getattr(value, "elts", None)) or (
                isinstance(value, ast.Call) and getattr(value.func, "id", "") in ("dict", "list", "set") and not value.args)
            for t in targets:
                if empty and isinstance(t, ast.Name) and (str(path.relative_to(ROOT)), t.id) not in allowed:
                    bad.append(f"{path.relative_to(ROOT)}: {t.id}")
    assert not bad, "module-level mutable caches: " + ", ".join(bad)


def test_imports_follow_the_data_flow():
    bad = []
    for module, path in _package_modules():
        src = RANK.get(_layer_of(module), TOP)
        if src == TOP:
            continue
        for target, line in _imports(module, path):
            dst = RANK.get(_layer_of(target), TOP)
            if dst > src:
                bad.append(f"{path.relative_to(ROOT.parent)}:{line} ({_layer_of(module)}) imports {target}")
    assert not bad, "imports against the data flow:\n" + "\n".join(bad)


def _public_objects():
    for info in pkgutil.walk_packages(casadi_rmpc.__path__, "casadi_rmpc."):
        if info.name.startswith(("casadi_rmpc.benchmarks", "casadi_rmpc._harness")):
            continue
        try:
            mod = importlib.import_module(info.name)
        except ImportError as exc:
            # only an optional extra that is not installed skips; any other ImportError (a broken
            # import in our own code) fails
            if exc.name not in set(EXTRA_MODULES.values()) | {"ampyc", "rockit", "do_mpc"}:
                raise
            pytest.skip(f"{info.name}: {exc}")
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name, None)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == mod.__name__:
                yield f"{mod.__name__}.{name}", obj
                if inspect.isclass(obj):
                    for meth, f in vars(obj).items():
                        if inspect.isfunction(f) and not meth.startswith("_"):
                            yield f"{mod.__name__}.{name}.{meth}", f


def test_every_public_function_and_class_has_a_docstring():
    missing = sorted(name for name, obj in _public_objects() if not (obj.__doc__ or "").strip()
                     and not _inherits_doc(name, obj))
    assert not missing, "no docstring: " + ", ".join(missing)


def _inherits_doc(name, obj):  # a protocol method implemented by a class: documented on the protocol
    return inspect.getdoc(obj) not in (None, "")


def _sources():
    return [(p, p.read_text()) for p in ROOT.rglob("*.py")]


def test_no_builtin_exception_is_raised_directly():
    allowed = {"NotImplementedError", "AttributeError"}  # the abstract-method and module __getattr__ protocols
    bad = []
    for path, text in _sources():
        for m in re.finditer(r"raise (ValueError|RuntimeError|TypeError|KeyError|Exception|ImportError|"
                             r"AttributeError|NotImplementedError|OSError|IndexError)\b", text):
            if m.group(1) not in allowed:
                bad.append(f"{path.relative_to(ROOT.parent)}: {m.group(0)}")
    assert not bad, bad


def test_every_error_class_is_raised_somewhere():
    text = "\n".join(t for _, t in _sources())
    unused = [name for name in errors.__all__ if name != "RmpcError" and not re.search(rf"\b{name}\(", text.replace(
        f"class {name}(", ""))]
    assert not unused, f"error classes never raised: {unused}"


def test_every_benchmark_module_imports():
    """`casadi-rmpc bench` imports every benchmark: one that no longer imports breaks the command
    (seen: bench_icl importing a helper the seed rule removed). Each ``bench_*`` module has a
    ``run(fast)`` and is one of the parts ``run_all`` runs (a benchmark not wired in never runs)."""
    import importlib
    import inspect
    import pkgutil

    import casadi_rmpc.benchmarks as benchmarks

    names = [m.name for m in pkgutil.iter_modules(benchmarks.__path__)]
    modules = {n: importlib.import_module(f"casadi_rmpc.benchmarks.{n}") for n in names}
    benches = sorted(n for n in names if n.startswith("bench_"))
    assert benches, "no benchmark modules found"
    for n in benches:
        assert callable(getattr(modules[n], "run", None)), f"{n} has no run(fast)"
        assert "fast" in inspect.signature(modules[n].run).parameters, f"{n}.run takes no fast flag"
    wired = set(re.findall(r"\b(bench_\w+)\)", inspect.getsource(benchmarks.run_all)))
    assert wired == set(benches), f"not run by casadi-rmpc bench: {sorted(set(benches) - wired)}"


def test_every_scenario_module_imports():
    """The registry names a module per scenario; each imports (the CLI loads them on demand) and
    has what the runner needs: ``run``, a one-line ``SUMMARY`` and ``CLAIMS`` with distinct names."""
    from casadi_rmpc.experiments.claims import Claim
    from casadi_rmpc.scenarios import REGISTRY, load

    assert REGISTRY
    for sid in REGISTRY:
        mod = load(sid)
        assert callable(getattr(mod, "run", None)), f"{sid}: no run(fast, seed, out)"
        assert isinstance(mod.SUMMARY, str) and mod.SUMMARY and "\n" not in mod.SUMMARY, sid
        names = [c.name for c in mod.CLAIMS]
        assert all(isinstance(c, Claim) for c in mod.CLAIMS) and len(set(names)) == len(names), sid


def test_bench_runs_one_small_benchmark_from_the_command(tmp_path):
    """`casadi-rmpc bench --fast --only sets`: the shipped command works end to end (it once died on
    an ImportError no test saw); an unknown name is refused with the known ones."""
    import json

    from casadi_rmpc.cli import main

    out = tmp_path / "bench.json"
    assert main(["bench", "--fast", "--only", "sets", "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["fast"] is True and "sets" in report and "machine" in report
    assert main(["bench", "--fast", "--only", "no_such", "--out", str(out)]) == 2


def test_no_import_cycles():
    """No module reaches itself through imports, lazy ones inside functions included (a package's
    ``__init__`` counts as the package: a submodule that imports its own package back is a cycle)."""
    modules = dict(_package_modules())

    def resolve(target):
        while target and target not in modules:  # a name inside a module: the module (or package)
            target = target.rpartition(".")[0]
        return target or None

    graph = {m: {t for t in (resolve(t) for t, _ in _imports(m, p)) if t and t != m} for m, p in modules.items()}
    cycles, state = [], {}

    def visit(m, stack):
        state[m] = "open"
        for t in sorted(graph[m]):
            if state.get(t) == "open":
                cycles.append(" -> ".join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t, stack + [t])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)
