"""Sphinx configuration of the casadi_rmpc documentation (``make docs``; warnings are errors).

Pages that must stay true to the code are generated here at build time into ``_generated/``:
one page per chapter (its scenarios with their SUMMARY and CLAIMS, from the registry, and its
notebooks), the CLI reference (from the argument parser itself), and copies of the notebooks,
rendered without execution (the tests execute them in fast mode).
"""

from __future__ import annotations

import io
import shutil
import sys
from contextlib import redirect_stdout
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
GEN = HERE / "_generated"

project = "casadi_rmpc"
author = "casadi_rmpc developers"
extensions = ["myst_nb", "sphinx.ext.autodoc", "sphinx.ext.viewcode"]
nb_execution_mode = "off"
myst_heading_anchors = 3
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the signatures carry defaults; the docstrings say what the types mean
exclude_patterns = ["_build"]
html_theme = "alabaster"
suppress_warnings = ["myst.header", "misc.highlighting_failure"]

CHAPTERS = {
    2: ("Robust MPC for linear systems: sets, tubes, disturbance feedback", ("sets_", "ex2_"), ("sets", "lti_robust_mpc")),
    3: ("A simple robust MPC for linear parameter-varying systems", ("s3_", "flagship_"), ("lpv_robust_mpc", "codegen_runtime")),
    4: ("Optimization-based constraint tightening (Algorithm 1)", ("s4_",), ("lpv_robust_mpc",)),
    5: ("Lipschitz adaptive MPC", ("s5_",), ("lipschitz_adaptive",)),
    6: ("Set-membership robust adaptive MPC", ("s6_",), ("set_membership",)),
    7: ("Learning disturbance supports (LRBF)", ("s7_",), ("lrbf",)),
    8: ("Iterative constraint learning (ICL)", ("s8_",), ("constraint_learning",)),
    9: ("Cup-and-ball: swing-up and catch", ("s9_",), ("swingup", "kendama")),
    10: ("Leader-follower transport with obstacle inference", ("s10_",), ("leader_follower",)),
}


def _chapter_pages() -> None:
    from casadi_rmpc import scenarios

    (GEN / "chapters").mkdir(parents=True, exist_ok=True)
    names = []
    for ch, (title, prefixes, notebooks) in CHAPTERS.items():
        lines = [f"# Chapter {ch}: {title}", ""]
        for sid in scenarios.ids():
            if not sid.startswith(prefixes):
                continue
            module = scenarios.load(sid)
            lines += [f"## `{sid}`", "", module.SUMMARY, "", f"Run it: `casadi-rmpc run {sid} [--fast] --out DIR`", "",
                      "| claim | kind | what is claimed |", "|---|---|---|"]
            lines += [f"| `{c.name}` | {c.kind} | {c.statement.replace('|', '/')} |" for c in module.CLAIMS]
            lines.append("")
        lines += ["## Notebooks", ""] + [f"- [{nb}](../notebooks/{nb}.ipynb)" for nb in notebooks] + [""]
        (GEN / "chapters" / f"ch{ch}.md").write_text("\n".join(lines))
        names.append(f"ch{ch}")
    (GEN / "chapters" / "index.md").write_text("# Chapters\n\nOne page per chapter of the dissertation: its "
                                               "scenarios, what each claims, and its notebooks.\n\n```{toctree}\n"
                                               ":maxdepth: 1\n\n" + "\n".join(names) + "\n```\n")


def _cli_page() -> None:
    from casadi_rmpc.cli import main

    lines = ["# Command-line reference", "", "`casadi-rmpc COMMAND ...`, generated from the parser itself.", ""]
    for argv in (["--help"], ["list", "--help"], ["run", "--help"], ["codegen", "--help"], ["export", "--help"], ["report", "--help"],
                 ["bench", "--help"]):
        buf = io.StringIO()
        with redirect_stdout(buf):
            try:
                main(argv)
            except SystemExit:
                pass
        lines += [f"## `casadi-rmpc {' '.join(argv[:-1]) or ''}`".replace("` `", "`"), "", "```text",
                  buf.getvalue().rstrip(), "```", ""]
    (GEN / "cli.md").write_text("\n".join(lines))


def _notebooks() -> None:
    (GEN / "notebooks").mkdir(parents=True, exist_ok=True)
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        shutil.copyfile(nb, GEN / "notebooks" / nb.name)
    names = "\n".join(nb.stem for nb in sorted((ROOT / "notebooks").glob("*.ipynb")))
    (GEN / "notebooks" / "index.md").write_text("# Notebooks\n\nRendered as committed (the tests execute them in "
                                                "fast mode).\n\n```{toctree}\n:maxdepth: 1\n\n" + names + "\n```\n")


sys.path.insert(0, str(ROOT))
GEN.mkdir(exist_ok=True)
_chapter_pages()
_cli_page()
_notebooks()
