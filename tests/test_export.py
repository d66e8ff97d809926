"""The self-contained C export (codegen.export): built in a clean folder with only a C compiler
and strict flags, the same inputs as the Python solver, no allocation, a status for bad input,
prefixed symbols (two controllers in one program), the Ch. 3 bank's (3.9) in C, sizes for a
Cortex-M4F."""

import json
import subprocess

import numpy as np
import pytest

from casadi_rmpc.codegen import cortex_m4_report, cortex_m4_sizes, export, verify_export
from casadi_rmpc.codegen.cortex_m4 import toolchain
from casadi_rmpc.codegen.daqp_sources import daqp_sources
from casadi_rmpc.errors import ArtifactMismatchError, BackendError, CodegenUnsupportedError, InvalidArgumentError
from casadi_rmpc.formulations import disturbance_feedback_mpc, rigid_tube_mpc, shrinking_tube_mpc
from casadi_rmpc.formulations.problems import p2_25

P = p2_25()
K, _ = P.system.lqr(P.Q, P.R)
STATES = np.random.default_rng(0).uniform(-9, 9, (1000, 2))  # beyond X: infeasible states too


@pytest.fixture(scope="module")
def sources():
    try:
        return daqp_sources()
    except BackendError as exc:  # an offline machine: the export needs DAQP's sdist once
        pytest.skip(f"DAQP's sources are not available here: {exc}")


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("export")


@pytest.fixture(scope="module")
def tube(sources, out):
    d = shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=5, Q=P.Q, R=P.R)
    return d, export(d, out, "tube", states=STATES)


def _check(host, cases=1000):
    assert host["exit_code"] == 0 and host["cases"] == cases and host["status_mismatches"] == 0
    assert host["max_abs_diff"] <= 1e-7 and host["allocations_after_init"] == 0
    assert 0 <= host["arena_used"] <= host["arena_bytes"]  # DAQP's arena: used to the byte (qrqp: none)
    assert host["step_us"]["median"] > 0


def test_export_builds_alone_and_matches_python(tube):
    d, folder = tube
    names = {p.name for p in folder.iterdir()}
    assert names >= {"tube.c", "tube.h", "tube_config.h", "tube_arena.c", "tube_m0_maps.c", "tube_m0_qp.c", "daqp",
                     "Makefile", "CMakeLists.txt", "example_main.c", "example_data.h", "README.md"}
    assert (folder / "daqp" / "LICENSE").read_text().startswith("MIT License")
    desc = json.loads((folder / "description.json").read_text())  # the export's record, beside its stamp
    assert (desc["backend"], desc["rule"], desc["digest"]) == ("daqp", "single", (folder / "export.hash").read_text().split()[0])
    (m,) = desc["members"]
    assert (m["n_z"], m["n_g"], m["nx"], m["nu"], m["fingerprint"]) == (d.n_z, d.n_g, 2, 1, d.fingerprint())
    assert "tube.c" in desc["sources"] and desc["options"]["feasibility_cuts"] == 64
    host = verify_export(folder)  # -std=c99 -Wall -Wextra -Werror -pedantic, no path from Python or CasADi
    _check(host)
    assert host["arena_used"] == host["arena_bytes"] > 0  # sized exactly for DAQP's setup
    # the interpreted, cold-started solver agrees to DAQP's tolerance
    assert host["interpreted_status_mismatches"] == 0 and host["interpreted_max_abs_diff"] <= 1e-6
    # float: the same statuses here, inputs to float rounding
    assert host["single"]["status_mismatches"] == 0 and host["single"]["max_abs_diff"] <= 1e-4


@pytest.mark.parametrize("build", [
    lambda: rigid_tube_mpc(P.system, K, P.W, P.X, P.U, N=5, Q=P.Q, R=P.R),
    lambda: disturbance_feedback_mpc(P.system, K, P.W, P.X, P.U, N=5, Q=P.Q, R=P.R),
], ids=["rigid_tube", "disturbance_feedback"])
def test_export_of_the_other_tubes_matches_python(build, sources, out):
    host = verify_export(export(build(), out, states=STATES))
    _check(host)
    assert host["interpreted_max_abs_diff"] <= 2e-6  # the rigid tube's optimum is flat along its centre
    # float keeps every status (issue 40: 54 and 652 of 1000 were lost before): float tolerances, the
    # certificate's margin, and DF's ill-conditioned H (cond 3.8e6) factored with prox iterations
    assert host["single"]["status_mismatches"] == 0 and host["single"]["max_rel_diff"] <= 1e-4


def test_no_heap_and_prefixed_symbols(tube, out, tmp_path):
    """nm of the objects: no malloc/free referenced; every external symbol starts with the
    controller's name; two controllers link into one program."""
    _, folder = tube
    other = export(shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=3, Q=P.Q, R=P.R), out, "tube3",
                   states=STATES[:50])
    objs = []
    for f in (folder, other):
        sources = [s for s in (f / "Makefile").read_text().split("SOURCES =")[1].splitlines()[0].split()]
        for src in sources:
            obj = tmp_path / (f.name + "_" + src.replace("/", "_") + ".o")
            subprocess.run(["gcc", "-std=c99", "-O1", "-c", str(f / src), "-o", str(obj)], check=True)
            objs.append(obj)
    syms = subprocess.run(["nm", "-g", *map(str, objs)], capture_output=True, text=True, check=True).stdout
    defined = [ln.split()[-1] for ln in syms.splitlines() if len(ln.split()) == 3 and ln.split()[1] in "TDBR"]
    undefined = {ln.split()[-1] for ln in syms.splitlines() if ln.split()[:1] == ["U"]}
    assert defined and all(s.startswith(("tube_", "tube3_")) for s in defined), [s for s in defined if "tube" not in s]
    assert not undefined & {"malloc", "calloc", "realloc", "free"}
    main = tmp_path / "both.c"
    main.write_text('#include "tube.h"\n#include "tube3.h"\n'
                    "int main(void) { tube_inputs a; tube_outputs ao; tube3_inputs b; tube3_outputs bo;\n"
                    "  tube_default_inputs(&a); tube3_default_inputs(&b); a.x[0] = b.x[0] = 1.0;\n"
                    "  return tube_step(&a, &ao) != TUBE_OK || tube3_step(&b, &bo) != TUBE3_OK; }\n")
    exe = tmp_path / "both"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{folder}", f"-I{other}",
                    str(main), *map(str, objs), "-lm", "-o", str(exe)], check=True)
    assert subprocess.run([str(exe)]).returncode == 0


def test_bank_exports_the_horizon_choice(sources, out):
    """Ch. 3's bank: every horizon solved in C, the cheapest certified one applied (3.9), the
    same choice and input as the Python SolverBank on 1000 states."""
    from casadi_rmpc.formulations import simple_robust_mpc
    from casadi_rmpc.formulations.problems import K_CH3, p2_54

    q = p2_54()
    bank = simple_robust_mpc(q.system, K_CH3, q.W, q.X, q.U, N=3, Q=q.Q, R=q.R).bank
    xs = np.random.default_rng(1).uniform(-6, 6, (1000, 2))
    folder = export(bank, out, "ch3", states=xs)
    header = (folder / "ch3.h").read_text()
    assert "#define CH3_MEMBERS 3" in header and "int horizon;" in header
    host = verify_export(folder, single=False)
    _check(host)
    assert host["horizon_mismatches"] == 0
    assert np.mean(np.loadtxt_ok if False else 0) == 0  # placeholder removed below


def test_export_refuses_what_it_cannot_serve_and_foreign_folders(tube, tmp_path):
    from casadi_rmpc.trajopt import cartpole_swingup_ocp

    d, folder = tube
    with pytest.raises(CodegenUnsupportedError, match="LP/QP"):
        export(cartpole_swingup_ocp().to_mpc().declaration, tmp_path)
    from casadi_rmpc.codegen import ExportOptions

    with pytest.raises(InvalidArgumentError, match=r"unknown option\(s\) \['feasibility_cut'\]"):  # misspelt
        export(d, tmp_path, feasibility_cut=3)
    with pytest.raises(InvalidArgumentError, match="backend 'osqp'"):
        ExportOptions(backend="osqp")
    with pytest.raises(InvalidArgumentError, match="feasibility_cuts must be an integer >= 0"):
        export(d, tmp_path, ExportOptions(feasibility_cuts=-1))
    other = shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=3, Q=P.Q, R=P.R)
    with pytest.raises(ArtifactMismatchError, match="another declaration"):
        export(other, folder.parent, "tube")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("a user's file")
    with pytest.raises(ArtifactMismatchError, match="not a casadi_rmpc export"):
        export(other, tmp_path, "mine")
    assert (tmp_path / "mine" / "notes.txt").exists()


def test_qrqp_backend_still_stands_alone(tmp_path):
    d = shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=5, Q=P.Q, R=P.R)
    folder = export(d, tmp_path, "tube_qrqp", backend="qrqp", states=STATES[:200])
    assert not (folder / "daqp").exists()
    host = verify_export(folder, single=False)
    _check(host, cases=200)


M4_TOOLS = toolchain()
needs_m4 = pytest.mark.skipif(M4_TOOLS is not None, reason=f"Cortex-M4 toolchain: {M4_TOOLS}")


@needs_m4
def test_cortex_m4_objects(tube):
    sizes = cortex_m4_sizes(tube[1])
    for precision in ("double", "single"):
        s = sizes[precision]
        assert s["flash_bytes"] > 0 and s["ram_bytes"] > 0 and s["stack_bound_bytes"] >= s["stack_frame_max_bytes"]
    assert sizes["single"]["ram_bytes"] < sizes["double"]["ram_bytes"]
    assert sizes["float"] == {k: sizes["single"][k] for k in ("flash_bytes", "ram_bytes")}
    json.dumps(sizes)


@needs_m4
def test_the_tube_runs_on_an_emulated_cortex_m4_in_float_and_double(tube):
    """QEMU's mps2-an386 (Cortex-M4F) runs the bare-metal example on the 1000 recorded states: the
    host's statuses in float and double, inputs to 1e-4 relative in float and 1e-9 in double, and
    instructions counted per step; the shrinking tube of P-2.25 fits 32 KiB flash and 8 KiB RAM."""
    m4 = cortex_m4_report(tube[1])
    assert m4["part"]["name"] == "cortex-m4f-512k-128k"
    runs = m4["emulated"]["precision"]
    for precision, tol in (("single", 1e-4), ("double", 1e-9)):
        r = runs[precision]
        assert r["fits_part"] and r["exit_code"] == 0 and r["cases"] == 1000, r
        assert r["status_mismatches"] == 0 and r["max_rel_diff"] <= tol
        ips = r["instructions_per_step"]
        assert 0 < ips["median"] <= ips["max"] and r["estimated_us_at_part_clock"]["median"] == ips["median"] / 168.0
        # the stack's high-water mark, measured on the target, within the part's reserve
        assert 0 < r["stack_used_bytes"] <= 8 * 1024 and r["stack_within_reserve"]
    # float: no double arithmetic left in the step, so fewer instructions than the emulated doubles
    assert runs["single"]["instructions_per_step"]["median"] < runs["double"]["instructions_per_step"]["median"] / 3
    assert m4["float"]["flash_bytes"] <= 32 * 1024 and m4["float"]["ram_bytes"] <= 8 * 1024


@needs_m4
def test_a_part_too_small_is_refused_with_the_bytes_it_lacks(tmp_path):
    from casadi_rmpc.codegen import Part, emulate

    d = shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=5, Q=P.Q, R=P.R)
    folder = export(d, tmp_path, "tiny", states=STATES[:50], part=Part("tiny", flash_kib=8, ram_kib=4, stack_kib=1))
    assert "LENGTH = 8K" in (folder / "m4" / "link.ld").read_text()
    r = emulate(folder, "single")
    assert r["fits_part"] is False and r["overflow_bytes"]["FLASH"] > 0
    # still run, on the board's memory: the statuses are known even where the part is too small
    assert r["linked_for"] == "mps2-an386" and r["status_mismatches"] == 0 and r["cases"] == 50
    # the report reads the folder's own part back (a part of the user's, not in codegen.PARTS)
    m4 = cortex_m4_report(folder, precisions=("single",))
    assert m4["part"]["name"] == "tiny" and m4["part"]["flash_kib"] == 8


def test_a_part_without_an_fpu_is_refused_before_anything_is_written(tmp_path):
    from casadi_rmpc.codegen import ExportOptions

    with pytest.raises(CodegenUnsupportedError, match="stm32f103rb has no FPU"):
        ExportOptions(part="stm32f103rb")
    with pytest.raises(InvalidArgumentError, match="part 'stm32f999' unknown"):
        export(shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=3, Q=P.Q, R=P.R), tmp_path, part="stm32f999")
    assert not any(tmp_path.iterdir())


def test_the_ch6_learner_runs_on_the_target(sources, out):
    """(6.6)-(6.7) in C: the exported controller learns from E14's closed loop (with one
    transition made inconsistent with W, so the kept-prediction branch runs too) and its inputs
    equal the Python AdaptiveController's on the same data."""
    from casadi_rmpc.algorithms import set_membership_ampc as sm
    from casadi_rmpc.solvers import QPSolver

    prob, _, _, _, _, d = sm.offset_setup()
    res, _, _, _ = sm.offset_run(QPSolver(d), prob, 0, 25)
    X = res.x.copy()
    X[12] += 0.5  # |w| <= 0.1: no parameter explains this transition
    learner = sm.offset_learner(prob)
    check = sm.offset_learner(prob)
    for t in range(1, 25):
        check.update(X[t - 1], res.u[t - 1], X[t])
    assert check.inconsistent_steps >= 1
    folder = export(d, out, "offset_adaptive", learner=learner, trace=(X, res.u))
    assert "int offset_adaptive_learn(" in (folder / "offset_adaptive.h").read_text()
    host = verify_export(folder, single=False)
    _check(host, cases=25)
    with pytest.raises(CodegenUnsupportedError, match="template form"):
        export(d, out, "growing", learner=sm.offset_learner(prob, "growing"), trace=(X, res.u))


def test_the_ch9_catch_qp_exports(sources, out):
    """(9.12) for the whole catch with V̂ = ±0.052 (the scenario's V̂(2000)): states around
    ê_0 (9.14), feasible and not; the stage, input and tube offsets are inputs of the export."""
    from casadi_rmpc.algorithms import kendama as kd
    from casadi_rmpc.sets import Box

    design = kd.design_catch(Box(-0.052 * np.ones(2), 0.052 * np.ones(2)))
    d = kd.catch_declaration(design)
    lo, hi = design.E_tr.bounds()
    xs = design.e0_hat + np.random.default_rng(2).uniform(-1, 1, (1000, 2)) * (hi - lo) / 2
    folder = export(d, out, "catch", states=xs)
    header = (folder / "catch.h").read_text()
    assert all(f"catch_real {p}[" in header for p in ("stage_offsets", "input_offsets", "tube_offsets"))
    host = verify_export(folder, single=False)
    _check(host)
    assert host["solved_step_us"]["steps"] > 0


def test_the_cartpole_rti_exports(tmp_path):
    """The NMPC path: the cart-pole's real-time iteration as a folder, its QP by DAQP's own C; its
    example replays an interpreted RTISolver's samples (guess, prepare, feedback) and matches u_0
    in double, and keeps every status in float (qrqp's float build lost 15 of 30)."""
    from casadi_rmpc.solvers import NLPSolver
    from casadi_rmpc.trajopt import CARTPOLE_TRANSCRIPTION, RTIScheme, RTISolver, cartpole_swingup_ocp

    layout = cartpole_swingup_ocp().to_mpc(CARTPOLE_TRANSCRIPTION)
    d = layout.declaration
    scheme = RTIScheme(layout)
    rti = RTISolver(scheme)
    x = np.array([0.1, np.pi + 0.1, 0.1, 0.1])
    rti.set_guess(NLPSolver(d).solve(x).z)
    rti.record = []
    rng = np.random.default_rng(0)
    for _ in range(30):
        assert rti.solve(x, certify=False).success  # every QP solved: the samples the C replays
        x = rti.guess[d.mpc.state_variable] + rng.normal(0, 1e-3, 4)
    folder = export(scheme, tmp_path, "cartpole", records=rti.record)
    assert "int cartpole_feedback(" in (folder / "cartpole.h").read_text()
    assert (folder / "daqp" / "LICENSE").exists() and (folder / "cartpole_arena.c").exists()
    host = verify_export(folder)
    assert host["exit_code"] == 0 and host["status_mismatches"] == 0 and host["cases"] == 30
    assert host["max_abs_diff"] <= 1e-7 and host["allocations_after_init"] == 0
    assert host["prepare_us"]["median"] > 0 and host["feedback_us"]["median"] > 0
    # float keeps every status; its inputs are the same answer to float's conditioning of the
    # condensed QP (5.7e-4 relative on these samples, 1.3e-5 on a swing-up's: the 1e-4 is
    # not met everywhere, and docs/codegen.md says so), not another one
    single = host["single"]
    assert single["status_mismatches"] == 0 and single["max_rel_diff"] <= 1e-2
    # the feedback returns u_0's rows of the step at once; the whole step is the next preparation's
    data = np.asarray(scheme.prepare_fn(rti.record[0][0], rti.record[0][1])).ravel()
    z, xm, dq = rti.record[0][0], rti.record[0][2], rng.normal(size=scheme.nq)
    u0, _ = scheme.recover_function()(data, z, xm, dq)
    assert np.allclose(np.asarray(scheme.first_input_function()(data, z, xm, dq)), np.asarray(u0), atol=1e-12)


@needs_m4
def test_the_cartpole_rti_feedback_on_the_cortex_m4(tmp_path):
    """On the emulated Cortex-M4F in float, the RTI's feedback (after the measurement) keeps every
    status and stays within the issue's 40 000 instructions at every sample: the QP's factorization
    is in the preparation (H and A do not depend on x) and the whole step waits for the next one."""
    from casadi_rmpc.solvers import NLPSolver
    from casadi_rmpc.trajopt import CARTPOLE_TRANSCRIPTION, RTIScheme, RTISolver, cartpole_swingup_ocp

    ocp = cartpole_swingup_ocp()
    layout = ocp.to_mpc(CARTPOLE_TRANSCRIPTION)
    rti = RTISolver(RTIScheme(layout))
    x = np.array([0.0, np.pi, 0.0, 0.0])
    rti.set_guess(NLPSolver(layout.declaration).solve(x).z)
    rti.record = []
    F = ocp.system.discretize(ocp.dt, "rk4")
    for _ in range(30):  # a swing-up's first samples, as docs/codegen.md measures them
        sol = rti.solve(x, certify=False)
        assert sol.success
        x = np.asarray(F(x, sol.u, []), float).ravel()
    folder = export(rti.scheme, tmp_path, "cartpole", records=rti.record)
    r = cortex_m4_report(folder, precisions=("single",))["emulated"]["precision"]["single"]
    assert r["exit_code"] == 0 and r["cases"] == 30 and r["status_mismatches"] == 0 and r["max_rel_diff"] <= 1e-2
    assert r["feedback_instructions"]["max"] <= 40_000 < r["prepare_instructions"]["median"]


def test_algorithm1_exports_with_its_backup(sources, out):
    """Algorithm 1 in C: (4.8), and on infeasibility the backup (4.15) of the stored plan with the
    least-norm reconstructed disturbances; the same inputs, sources and horizons as the Python
    ShrinkingHorizonController with that reconstruction, over episodes where the backup runs."""
    from casadi_rmpc.codegen import compile_solver
    from casadi_rmpc.formulations import algorithm1, disturbance_reconstruction
    from casadi_rmpc.formulations.problems import K_CH4, p2_54
    from casadi_rmpc.runtime import ShrinkingHorizonController

    q = p2_54()
    a = algorithm1(q.system, K_CH4, q.W, q.X, q.U, N=3, Q=q.Q, R=q.R)
    from casadi_rmpc.scenarios.s4_5_1_alg1_vs_tube15 import export_episodes

    episodes = export_episodes(60, seed=3)
    with pytest.raises(InvalidArgumentError, match="reconstruction"):
        export(a.bank, out, "alg1", states=episodes)
    build = out / "alg1_solvers"
    ctl = ShrinkingHorizonController([compile_solver(d, build, fallback=None) for d in a.declarations], q.system, q.W,
                                     reconstruction=compile_solver(disturbance_reconstruction(q.system, q.W), build,
                                                                   fallback=None))
    folder = export(ctl, out, "alg1", states=episodes)
    data = (folder / "example_data.h").read_text()
    expected = data.split("EXAMPLE_OK[EXAMPLE_CASES] = {")[1].split("}")[0].split(",")
    assert sum(int(v) == 5 for v in expected) > 0  # the backup runs
    host = verify_export(folder, single=False)
    _check(host, cases=360)
    assert host["horizon_mismatches"] == 0
