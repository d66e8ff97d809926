"""The documentation: the getting-started example runs as written, and ``make docs``'s Sphinx
build passes with warnings as errors (the API reference from the docstrings, the generated
chapter and CLI pages, the notebooks rendered)."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_getting_started_example_runs():
    block = re.findall(r"```python\n(.*?)```", (DOCS / "getting_started.md").read_text(), re.S)[0]
    ns: dict = {}
    exec(compile(block, "getting_started.md", "exec"), ns)  # noqa: S102 - our own documentation
    assert ns["run"].violations(ns["p"].X, ns["p"].U) == {"state": 0, "input": 0}


def test_your_own_problem_page_runs(tmp_path, monkeypatch, capsys):
    """docs/your_own_problem.md: every block, in order, in one namespace."""
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    for block in re.findall(r"```python\n(.*?)```", (DOCS / "your_own_problem.md").read_text(), re.S):
        exec(compile(block, "your_own_problem.md", "exec"), ns)  # noqa: S102 - our own documentation
    assert ns["decl"].info["mrpi"]["verified_invariant"]
    assert ns["run"].violations(ns["X"], ns["U"]) == {"state": 0, "input": 0} and not ns["run"].faults
    assert ns["replayed"].violations(ns["X"], ns["U"]) == {"state": 0, "input": 0}
    assert ns["lpv_run"].violations(ns["X2"], ns["U2"]) == {"state": 0, "input": 0} and not ns["lpv_run"].faults
    assert ns["quad_run"].violations(ns["quad"].X, ns["quad"].U) == {"state": 0, "input": 0}
    assert not ns["quad_run"].faults and ns["quad_tube"].info["E"]["tube"] == "template"
    assert ns["quad_df_run"].violations(ns["quad"].X, ns["quad"].U) == {"state": 0, "input": 0}
    assert not ns["quad_df_run"].faults
    assert "raise epsilon" in capsys.readouterr().out


def run_page(page: str, tmp_path, monkeypatch, section: str | None = None) -> dict:
    """Execute the Python blocks of ``docs/<page>`` (of its ``## section`` only, if given) in
    order, in a scratch folder; their namespace."""
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    text = (DOCS / page).read_text()
    if section is not None:
        text = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    for block in re.findall(r"```python\n(.*?)```", text, re.S):
        exec(compile(block, page, "exec"), ns)  # noqa: S102 - our own documentation
    return ns


def test_nmpc_page_runs(tmp_path, monkeypatch):
    """docs/nmpc.md: declare, the leader OCP, compile the RTI and run it against MuJoCo, as written."""
    pytest.importorskip("mujoco")
    ns = run_page("nmpc.md", tmp_path, monkeypatch)
    assert ns["leader"].size()["variables"] == 15
    assert ns["tree"].tree.scenarios == 9 and ns["tree"].declaration.n_z == 1240  # do-mpc's CSTR tree
    result = ns["result"]
    assert not [f for f in result.faults if f.kind != "inaccurate"]  # the RTI's iterates, applied, aside
    assert abs(((result.x[-1, 1] + 3.14159) % 6.28318) - 3.14159) < 0.2
    # the buffered step of the page's own loop is the model's step
    F = ns["ocp"].system.discretize(ns["ocp"].dt, "rk4")
    assert np.allclose(ns["x_next"], np.asarray(F(ns["x0"], 0.0, [])).ravel(), atol=1e-12)


def test_safety_page_runs(tmp_path, monkeypatch):
    """docs/safety.md: a reckless policy filtered nominally and robustly, compiled, as written."""
    ns = run_page("safety.md", tmp_path, monkeypatch)
    assert ns["run"].violations(ns["p"].X, ns["p"].U) == {"state": 0, "input": 0} and ns["run"].feasible_steps == 200
    assert ns["worst"].violations(ns["p"].X, ns["p"].U) == {"state": 0, "input": 0}
    assert ns["worst"].feasible_steps == 200 and max(s.detail["modification"] for s in ns["run"].steps) > 0.1
    assert ns["swing"].feasible_steps == 40 and np.all(np.abs(ns["swing"].u) <= 5.0)


def test_stochastic_page_runs(tmp_path, monkeypatch):
    """docs/stochastic.md: the indirect-feedback SMPC on the tightened boundary, as written."""
    ns = run_page("stochastic.md", tmp_path, monkeypatch)
    rate, half = float(np.mean(ns["rates"])), ns["half"]
    # p = 10 % not below the run-clustered interval (the chance constraint), and the state on the
    # boundary (a rate far below p would mean a needlessly conservative tightening)
    assert rate - half <= 0.1 and rate > 0.03 and ns["res"].feasible_steps == 40


def test_ellipsoidal_tube_page_runs(tmp_path, monkeypatch):
    """docs/ellipsoidal_tube.md: the SDP tube, certified, and its tube MPC under worst-case w."""
    pytest.importorskip("cvxpy")
    ns = run_page("ellipsoidal_tube.md", tmp_path, monkeypatch)
    assert ns["tube"].certificate["rpi_by_sampling"] and ns["run"].feasible_steps == 30
    assert ns["run"].violations(ns["p"].X, ns["p"].U) == {"state": 0, "input": 0}
    assert ns["nl_run"].violations(ns["seg"].X, ns["seg"].U) == {"state": 0, "input": 0} and ns["nl_run"].feasible_steps == 40


def test_sphinx_build_has_no_warnings(tmp_path):
    pytest.importorskip("sphinx")
    pytest.importorskip("myst_nb")
    res = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
                          str(tmp_path / "html")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-4000:]
    assert (tmp_path / "html" / "api.html").exists() and (tmp_path / "html" / "_generated" / "chapters" / "ch10.html").exists()


def test_embedding_section_runs(tmp_path, monkeypatch):
    """docs/codegen.md, "Embedding a controller": the export of the shrinking tube, verified."""
    pytest.importorskip("casadi_rmpc.codegen.daqp_sources")
    from casadi_rmpc.codegen.daqp_sources import daqp_sources
    from casadi_rmpc.errors import BackendError

    try:
        daqp_sources()
    except BackendError as exc:
        pytest.skip(f"DAQP's sources are not available here: {exc}")
    ns = run_page("codegen.md", tmp_path, monkeypatch, section="Embedding a controller")
    assert ns["host"]["status_mismatches"] == 0 and ns["host"]["max_abs_diff"] <= 1e-7
    assert ns["host"]["allocations_after_init"] == 0
