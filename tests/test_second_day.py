"""A new user's second day (issue 38): nothing of the user's deleted, no status or count silently
wrong, every failure typed, and CasADi's diagnostic prints kept off the terminal. Each test is a
case of the probe, with its exact error type and message."""

import json
import os
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from casadi_rmpc.errors import (
    ArtifactMismatchError,
    BackendError,
    DimensionError,
    EmptySetError,
    InvalidArgumentError,
    NonFiniteError,
    RunFolderError,
)
from casadi_rmpc.formulations import shrinking_tube_mpc, stochastic_mpc
from casadi_rmpc.formulations.problems import p2_25
from casadi_rmpc.solvers import QPSolver, Status
from casadi_rmpc.systems import pendulum_on_cart
from casadi_rmpc.trajopt import OCP, RTIScheme, RTISolver

P = p2_25()
K, _ = P.system.lqr(P.Q, P.R)
STATES = np.random.default_rng(0).uniform(-2, 2, (20, 2))


def _tube(N=3):
    return shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=N, Q=P.Q, R=P.R)


def _export(d, out, name):
    from casadi_rmpc.codegen.export import export

    return export(d, out, name, backend="qrqp", states=STATES)


# ------------------------------------------------------------------ 1. --force never deletes a user's files
def test_force_never_replaces_a_folder_the_library_did_not_write(tmp_path):
    from casadi_rmpc.codegen.export import export

    mine = tmp_path / "build"
    (mine / "src").mkdir(parents=True)
    (mine / "main.c").write_text("int main(void) { return 0; }\n")
    (mine / "src" / "plant.c").write_text("/* the user's */\n")
    for force in (False, True):
        with pytest.raises(ArtifactMismatchError, match="is not a casadi_rmpc export .* --force or not"):
            export(_tube(), tmp_path, "build", backend="qrqp", states=STATES, force=force)
    assert (mine / "main.c").read_text().startswith("int main") and (mine / "src" / "plant.c").exists()


def test_force_replaces_only_a_stamped_export_without_foreign_files(tmp_path):
    from casadi_rmpc.codegen.export import export

    folder = _export(_tube(3), tmp_path, "tube")
    stamp = (folder / "export.hash").read_text().splitlines()
    assert len(stamp[0]) == 16 and "tube.c" in stamp[1:] and "Makefile" in stamp[1:]
    other = _tube(4)
    with pytest.raises(ArtifactMismatchError, match=r"another declaration .* pass --force \(force=True in Python\)"):
        export(other, tmp_path, "tube", backend="qrqp", states=STATES)
    (folder / "tube.o").write_text("")  # the export's own build products are the export's
    (folder / "notes.md").write_text("the user's notes")
    with pytest.raises(ArtifactMismatchError, match=r"files the export did not write \(notes.md\)"):
        export(other, tmp_path, "tube", backend="qrqp", states=STATES, force=True)
    assert (folder / "notes.md").exists()
    (folder / "notes.md").unlink()
    again = export(other, tmp_path, "tube", backend="qrqp", states=STATES, force=True)
    assert again == folder and not (folder / "tube.o").exists()
    assert (folder / "export.hash").read_text().split()[0] != stamp[0]


def test_export_help_says_what_force_replaces(capsys):
    from casadi_rmpc.cli import main

    with pytest.raises(SystemExit):
        main(["export", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "export.hash stamp" in text and "never replaced" in text


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed")
def test_two_exports_add_to_one_cmake_project(tmp_path):
    _export(_tube(3), tmp_path, "tube_a")
    _export(_tube(4), tmp_path, "tube_b")
    (tmp_path / "CMakeLists.txt").write_text("cmake_minimum_required(VERSION 3.10)\nproject(firmware C)\n"
                                             "add_subdirectory(tube_a)\nadd_subdirectory(tube_b)\n")
    res = subprocess.run(["cmake", "-S", str(tmp_path), "-B", str(tmp_path / "cm")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]


# ------------------------------------------------------------------ 2. a tightening that does not cover the run
def test_a_tightening_shorter_than_the_run_is_refused_with_the_length_it_needs():
    from casadi_rmpc.formulations.problems import PENDULUM_SMPC_NOISE_COV as cov
    from casadi_rmpc.formulations.problems import pendulum_smpc
    from casadi_rmpc.runtime import StochasticMPCController
    from casadi_rmpc.sets import prs_tightening

    p = pendulum_smpc()
    s = p.system
    Ks, _ = s.lqr(p.Q, p.R)
    tight = prs_tightening(s, Ks, p.X, p.U, cov, 0.1, 3)
    assert tight.window(0, 4)["state_tightening"].size == 4 * p.X.n_constraints
    with pytest.raises(InvalidArgumentError, match=r"covers times 0..3; stages t..t\+N-1 = 1..4 need T >= 4"):
        tight.window(1, 4)
    smpc = QPSolver(stochastic_mpc(s, Ks, p.X, p.U, N=10, Q=p.Q, R=p.R))
    with pytest.raises(InvalidArgumentError, match=r"the first solve alone needs 0..9"):
        StochasticMPCController(smpc, tight)
    with pytest.raises(InvalidArgumentError, match="PRSTightening"):
        StochasticMPCController(smpc, {"state": 0})


def test_a_tightening_that_empties_the_set_names_the_tightened_set():
    from casadi_rmpc.sets import prs_tightening

    tight = prs_tightening(P.system, K, P.X, P.U, 4 * np.eye(2), 0.1, 20)
    with pytest.raises(EmptySetError, match=r"X ⊖ PRS \(the last tightening\) is empty"):
        stochastic_mpc(P.system, K, P.X, P.U, N=3, Q=P.Q, R=P.R, terminal="invariant", tightening=tight)


# ------------------------------------------------------------------ 3. statuses are earned
def _rti(stage_cost, name, N=10, **kw):
    ocp = OCP(pendulum_on_cart(), N=N, dt=0.05, stage_cost=stage_cost, u_bounds=([-5.0], [5.0]), name=name, **kw)
    return RTISolver(RTIScheme(ocp.to_mpc()))


def test_an_rti_on_a_non_smooth_cost_is_not_called_optimal():
    """|x| + |u|: u chatters between the bounds and the KKT residual stays near 4; every sample is
    inaccurate, and NMPCController logs each as a Fault with the residual, the input still applied."""
    from casadi_rmpc.plants import MapPlant
    from casadi_rmpc.runtime import NMPCController, run_loop

    rti = _rti(lambda x, u, P: ca.sum1(ca.fabs(x)) + ca.sum1(ca.fabs(u)), "nonsmooth")
    x = np.array([0.1, 0.2, 0.0, 0.0])
    sols = [rti.solve(x) for _ in range(5)]
    assert all(s.status is Status.INACCURATE for s in sols[1:])
    assert "KKT residual" in sols[-1].solver_status and np.all(np.isnan(sols[-1].u))
    rti.reset()
    ctrl = NMPCController(rti, u_bounds=([-5.0], [5.0]))
    res = run_loop(ctrl, MapPlant(lambda x, u: 0.95 * x, 4), 20, x0=x)
    inaccurate = [f for f in res.faults if f.kind == "inaccurate"]
    assert len(inaccurate) >= 18 and "KKT residual primal" in inaccurate[-1].detail
    assert np.all(np.isfinite(res.u)) and not res.stopped_early  # the RTI's iterate is applied


def test_an_rti_from_a_converged_guess_is_optimal():
    from casadi_rmpc.solvers import NLPSolver

    rti = _rti(lambda x, u, P: ca.sumsqr(x) + ca.sumsqr(u), "smooth")
    x = np.array([0.05, 0.1, 0.0, 0.0])
    rti.set_guess(NLPSolver(rti.declaration).solve(x).z)
    sol = rti.solve(x, shift=False)
    assert sol.status is Status.OPTIMAL and max(rti.last_kkt) <= rti.kkt_tol


def test_grid_roa_refuses_a_method_without_its_call():
    from casadi_rmpc.sets import Box, grid_roa

    s = QPSolver(_tube())
    with pytest.raises(InvalidArgumentError, match=r"is_feasible must return True or False; it returned method .*"
                                                   r"\(a method without its call"):
        grid_roa(lambda x: s.solve(x).is_optimal, Box([-1, -1], [1, 1]), 5)
    roa = grid_roa(lambda x: s.solve(x).is_optimal(), Box([-30, -30], [30, 30]), 5)
    assert 0 < roa.feasible.sum() < 25


# ------------------------------------------------------------------ 5. the RTI's failure paths, quiet and typed
def test_rti_failures_are_typed_and_print_nothing(capfd):
    concave = _rti(lambda x, u, P: -ca.sumsqr(x) - ca.sumsqr(u), "concave")
    sol = concave.solve(np.array([0.1, 0.2, 0.0, 0.0]))
    assert sol.status is Status.FAILED and "condensed Hessian is not positive definite" in sol.solver_status
    nan_dyn = _rti(lambda x, u, P: ca.sumsqr(x) + ca.sumsqr(u) + ca.sqrt(-1 - x[0] ** 2), "nan_cost")
    sol = nan_dyn.solve(np.array([0.1, 0.2, 0.0, 0.0]))
    assert sol.status is Status.FAILED and "NaN or Inf" in sol.solver_status
    captured = capfd.readouterr()
    assert "Input 0 (h)" not in captured.out + captured.err  # CasADi's dump of the QP stays off the terminal
    smooth = _rti(lambda x, u, P: ca.sumsqr(x) + ca.sumsqr(u), "ok")
    with pytest.raises(NonFiniteError, match="x_meas holds NaN"):
        smooth.solve(np.array([np.nan, 0.2, 0.0, 0.0]))
    with pytest.raises(InvalidArgumentError, match="iterations"):
        smooth.solve(np.zeros(4), iterations=0)


def test_nmpc_controller_checks_its_input_bounds():
    from casadi_rmpc.runtime import NMPCController

    rti = _rti(lambda x, u, P: ca.sumsqr(x) + ca.sumsqr(u), "bounds")
    with pytest.raises(DimensionError, match=r"u_bounds\[0\] has 3 values; the declaration has nu = 1"):
        NMPCController(rti, u_bounds=([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]))
    with pytest.raises(InvalidArgumentError, match="a pair"):
        NMPCController(rti, u_bounds=5.0)


def test_an_undeclared_parameter_in_a_cost_is_named():
    with pytest.raises(InvalidArgumentError, match=r"P\['w'\]: the OCP declares no parameter 'w' \(declared: "
                                                   r"\['x_init'\]\)"):
        _rti(lambda x, u, P: ca.sumsqr(x - P["w"]) + ca.sumsqr(u), "undeclared")


# ------------------------------------------------------------------ 6. a loop never stops without a reason
def test_a_failed_solve_in_the_loop_carries_the_solvers_reason():
    from casadi_rmpc.runtime import MPCController, ShiftedPlanFallback

    ctrl = MPCController(QPSolver(_tube()), fallback=ShiftedPlanFallback(K, P.U))
    step = ctrl(np.array([50.0, 50.0]))  # far outside the feasible set
    assert step.fault is not None and step.fault.kind == "infeasible"
    assert step.fault.detail.startswith("daqp") and "primal residual" in step.fault.detail


# ------------------------------------------------------------------ 7. the export from the CLI
def test_cli_export_finds_the_users_module_in_the_current_folder(tmp_path, monkeypatch, capsys):
    from casadi_rmpc.cli import main

    (tmp_path / "mypkg").mkdir()
    (tmp_path / "mypkg" / "__init__.py").write_text("")
    (tmp_path / "mypkg" / "controllers.py").write_text(
        "from casadi_rmpc.formulations import shrinking_tube_mpc\nfrom casadi_rmpc.formulations.problems import p2_25\n"
        "from casadi_rmpc.trajopt import cartpole_swingup_ocp\n"
        "def build():\n    p = p2_25()\n    K, _ = p.system.lqr(p.Q, p.R)\n"
        "    return {'tube': {'what': shrinking_tube_mpc(p.system, K, p.W, p.X, p.U, N=3, Q=p.Q, R=p.R)}}\n"
        "def nlp():\n    return cartpole_swingup_ocp().to_mpc().declaration\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("sys.path", [p for p in __import__("sys").path if p not in ("", str(tmp_path))])
    assert main(["export", "mypkg.controllers:build", "--out", "exp", "--samples", "50"]) == 0
    assert (tmp_path / "exp" / "tube" / "export.hash").exists()
    assert main(["export", "mypkg.controllers:nlp", "--out", "exp2", "--samples", "5"]) == 1  # refused: not 0
    report = json.loads((tmp_path / "exp2" / "export.json").read_text())
    assert "LP/QP" in report["controllers"]["nlp"]["refused"]
    assert "refused" in capsys.readouterr().out


def test_an_rti_scheme_exports_with_samples_it_records_itself(tmp_path):
    from casadi_rmpc.codegen.export import export, verify_export

    ocp = OCP(pendulum_on_cart(), N=5, dt=0.05, stage_cost=lambda x, u, P: ca.sumsqr(x) + ca.sumsqr(u),
              u_bounds=([-5.0], [5.0]), name="small")
    scheme = RTIScheme(ocp.to_mpc(), qp_solver="qrqp")
    with pytest.raises(InvalidArgumentError, match=r"rti.record = \[\]"):
        export(scheme, tmp_path, "rti")
    states = np.random.default_rng(1).uniform(-0.1, 0.1, (10, 4))
    folder = export(scheme, tmp_path, "rti", states=states)
    host = verify_export(folder, single=False)
    assert host["exit_code"] == 0 and host["status_mismatches"] == 0 and host["cases"] == 10


def test_a_missing_daqp_sdist_is_a_typed_error_even_with_a_cache(tmp_path, monkeypatch):
    from casadi_rmpc.codegen.daqp_sources import DAQP_VERSION, daqp_sources

    cached = tmp_path / f"daqp-{DAQP_VERSION}"
    cached.mkdir()
    (cached / ".verified").write_text("x\n")
    monkeypatch.setenv("CASADI_RMPC_DAQP_SDIST", str(tmp_path / "nowhere.tar.gz"))
    with pytest.raises(BackendError, match=r"CASADI_RMPC_DAQP_SDIST=.*nowhere.tar.gz: cannot be read"):
        daqp_sources(tmp_path)


# ------------------------------------------------------------------ 8. raw errors elsewhere
def test_report_reuse_of_a_truncated_results_json_is_typed(tmp_path):
    from casadi_rmpc.experiments.report import run_report
    from casadi_rmpc.scenarios import REGISTRY

    (tmp_path / "sets_p2_25").mkdir()
    (tmp_path / "sets_p2_25" / "results.json").write_text('{"scenario": "sets_p2_25", "fast": tr')
    (tmp_path / "report.json").write_text('{"entries": [')
    with pytest.raises(RunFolderError, match="--reuse: .* holds no complete fast-mode results"):
        run_report(tmp_path, REGISTRY, fast=True, only=["sets_p2_25"], workers=1, reuse=True)


def test_compiling_into_a_file_or_a_read_only_folder_is_typed(tmp_path):
    from casadi_rmpc.codegen import compile_solver
    from casadi_rmpc.trajopt import compile_rti

    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(RunFolderError, match="is a file, not a folder"):
        compile_solver(_tube(), blocker)
    with pytest.raises(RunFolderError, match="is a file, not a folder"):
        compile_rti(_rti(lambda x, u, P: ca.sumsqr(x) + ca.sumsqr(u), "rti_file").scheme, blocker)
    if os.geteuid() == 0:
        return  # root writes anywhere: the read-only case cannot be made here
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(RunFolderError, match="cannot be written"):
            compile_solver(_tube(), locked)
    finally:
        locked.chmod(0o700)


def test_a_safety_filter_refuses_a_gain_of_the_wrong_shape():
    from casadi_rmpc.formulations import safety_filter
    from casadi_rmpc.formulations.problems import pendulum_sf
    from casadi_rmpc.runtime import SafetyFilterController

    p = pendulum_sf()
    Ks, _ = p.system.lqr(p.Q, p.R)
    solver = QPSolver(safety_filter(p.system, p.X, p.U, N=5, K=Ks))
    with pytest.raises(DimensionError, match="K has 3 columns; expected 2"):
        SafetyFilterController(solver, lambda x: np.zeros(1), K=np.zeros((1, 3)))


def test_an_ellipsoidal_tube_of_another_system_is_refused():
    pytest.importorskip("cvxpy")
    from casadi_rmpc.formulations import ellipsoidal_tube_mpc
    from casadi_rmpc.formulations.problems import pendulum_rmpc
    from casadi_rmpc.solvers.tube_sdp import ellipsoidal_tube
    from casadi_rmpc.systems import LTISystem

    p = pendulum_rmpc()
    tube = ellipsoidal_tube(p.system, p.W, p.X, p.U, 0.9)
    three = LTISystem(np.eye(3) * 0.9, np.ones((3, 1)))
    from casadi_rmpc.sets import Box

    with pytest.raises(DimensionError, match=r"the tube has K \(1, 2\) and P \(2, 2\); this system needs K \(1, 3\)"):
        ellipsoidal_tube_mpc(three, tube, Box(-np.ones(3), np.ones(3)), p.U, N=3, Q=np.eye(3), R=np.eye(1))


def test_an_unknown_sdp_solver_is_named():
    cp = pytest.importorskip("cvxpy")
    from casadi_rmpc.solvers.sdp import solve_sdp

    x = cp.Variable()
    with pytest.raises(InvalidArgumentError, match=r"SDP solver 'NO_SUCH' is not installed; installed: \["):
        solve_sdp(cp.Problem(cp.Minimize(x), [x >= 1]), "NO_SUCH")


# ------------------------------------------------------------------ and the rest of the re-probe
def _more_cases():
    from casadi_rmpc.formulations import safety_filter
    from casadi_rmpc.formulations.problems import pendulum_sf
    from casadi_rmpc.plants import LinearPlant
    from casadi_rmpc.runtime import MPCController, run_loop
    from casadi_rmpc.trajopt import compile_rti

    sf = pendulum_sf()
    return {
        "an OCP cost that is not a function": (
            lambda: OCP(pendulum_on_cart(), N=5, dt=0.05, stage_cost=3), InvalidArgumentError,
            "stage_cost must be a function"),
        "compile_rti of something else": (lambda: compile_rti("scheme", "/tmp"), InvalidArgumentError,
                                           "compile_rti needs an RTIScheme; got str"),
        "a plant seed that is a word": (lambda: LinearPlant(P.system, P.W, seed="a"), InvalidArgumentError,
                                        "seed must be None, a non-negative integer"),
        "a negative deadline": (lambda: MPCController(QPSolver(_tube()))(np.zeros(2), deadline_s=-1.0),
                                InvalidArgumentError, "deadline_s must be a positive number"),
        "a zero budget": (lambda: run_loop(MPCController(QPSolver(_tube())), LinearPlant(P.system, P.W, seed=0), 3,
                                           budget_s=0.0, x0=np.zeros(2)), InvalidArgumentError, "budget_s must be"),
        "a safety filter of horizon 0": (lambda: safety_filter(sf.system, sf.X, sf.U, N=0, K=np.zeros((1, 2))),
                                         InvalidArgumentError, "N must be >= 1"),
        "a NaN index that reads as a number": (lambda: QPSolver(_tube()).solve(np.array([0.0, np.nan])),
                                               NonFiniteError, "x contains NaN at index 1$"),
    }


@pytest.mark.parametrize("case", list(_more_cases()))
def test_more_bad_input_is_typed(case):
    fn, error, message = _more_cases()[case]
    with pytest.raises(error, match=message):
        fn()


# ------------------------------------------------------------------ issue 39: typed MPC interface
def test_runtime_controllers_read_the_typed_interface_not_info_or_parameter_names():
    """A stochastic MPC and a safety filter carry their horizon, gain, model and parameter roles
    in ``MPCInterface``; a declaration whose interface names an undeclared role or a gain of the
    wrong shape is refused at construction."""
    import dataclasses

    from casadi_rmpc.formulations import safety_filter
    from casadi_rmpc.formulations.declaration import Declaration
    from casadi_rmpc.formulations.problems import pendulum_smpc
    from casadi_rmpc.runtime import SafetyFilterController

    p = pendulum_smpc()
    Ks, _ = p.system.lqr(p.Q, p.R)
    m = stochastic_mpc(p.system, Ks, p.X, p.U, N=10, Q=p.Q, R=p.R).mpc
    assert (m.horizon, m.nominal_parameter, m.proposal_parameter) == (10, "z_nominal", None)
    np.testing.assert_array_equal(m.gain, Ks)
    np.testing.assert_array_equal(m.model[0], p.system.A)
    f = safety_filter(P.system, P.X, P.U, N=5, K=K)
    assert (f.mpc.horizon, f.mpc.proposal_parameter) == (5, "u_learn")
    # the filter's fallback gain is the interface's, with info's copy gone
    ctrl = SafetyFilterController(QPSolver(dataclasses.replace(f, info={})), policy=lambda x: K @ x)
    np.testing.assert_array_equal(ctrl.K, K)
    fields = {fl.name: getattr(f, fl.name) for fl in dataclasses.fields(Declaration)}
    with pytest.raises(InvalidArgumentError, match="proposal_parameter 'u_other' is not declared"):
        Declaration(**{**fields, "mpc": dataclasses.replace(f.mpc, proposal_parameter="u_other")})
    with pytest.raises(DimensionError, match=r"gain is \(2, 2\); expected \(1, 2\)"):
        Declaration(**{**fields, "mpc": dataclasses.replace(f.mpc, gain=np.eye(2))})


# ------------------------------------------------------------------ issue 40: a lost float status is loud
def test_a_float_build_that_loses_statuses_fails_the_export(tmp_path, monkeypatch, capsys):
    """CasADi's generated qrqp fails every solve in float: `casadi-rmpc export` reports the lost
    statuses in export.json and exits 1, never 0 with a quietly broken float build."""
    from casadi_rmpc.cli import main

    (tmp_path / "floatcheck.py").write_text(
        "from casadi_rmpc.formulations import shrinking_tube_mpc\nfrom casadi_rmpc.formulations.problems import p2_25\n"
        "def build():\n    p = p2_25()\n    K, _ = p.system.lqr(p.Q, p.R)\n"
        "    return {'tube': {'what': shrinking_tube_mpc(p.system, K, p.W, p.X, p.U, N=3, Q=p.Q, R=p.R), "
        "'backend': 'qrqp'}}\n")
    monkeypatch.chdir(tmp_path)
    assert main(["export", "floatcheck:build", "--out", "exp", "--samples", "20", "--no-m4"]) == 1
    host = json.loads((tmp_path / "exp" / "export.json").read_text())["controllers"]["tube"]["host"]
    assert host["status_mismatches"] == 0 and host["single"]["status_mismatches"] > 0
    assert f"({host['single']['status_mismatches']} in float)" in capsys.readouterr().out
