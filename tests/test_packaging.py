"""`pip install .` (not editable) gives a working CLI from any directory: the wheel carries the
scenarios, the MJCF assets and the C harness, and installs nothing under a generic top-level name."""

import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    # build from a clean copy: setuptools reuses a build/ folder, which could carry stale modules
    src = out / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "out", "build", "*.egg-info",
                                                             "__pycache__", "*.so"))
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                          str(src), "-w", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    (whl,) = out.glob("casadi_rmpc-*.whl")
    return whl


def test_wheel_holds_the_package_data_and_no_generic_top_level_names(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}
    assert tops == {"casadi_rmpc"}, tops
    for needed in ("casadi_rmpc/plants/assets/block_rail.xml", "casadi_rmpc/plants/assets/cup_ball_force.xml", "casadi_rmpc/_harness/main.c",
                   "casadi_rmpc/_harness/main_warm.c", "casadi_rmpc/_harness/harness_common.h",
                   "casadi_rmpc/_harness/warm_solver.in.c", "casadi_rmpc/_harness/rti_api.in.c",
                   "casadi_rmpc/_harness/rti_api.in.h", "casadi_rmpc/_harness/rti_example_main.in.c",
                   "casadi_rmpc/_harness/example_prelude.in.h", "casadi_rmpc/_harness/Makefile.export.in",
                   "casadi_rmpc/_harness/CMakeLists.export.in.txt", "casadi_rmpc/_harness/README.export.in.md",
                   "casadi_rmpc/_harness/m4_startup.c", "casadi_rmpc/_harness/m4_clock.h",
                   "casadi_rmpc/_harness/m4_link.in.ld",
                   "casadi_rmpc/_harness/export_example_main.in.c", "casadi_rmpc/_harness/export_api.in.h",
                   "casadi_rmpc/_harness/export_config.in.h", "casadi_rmpc/_harness/export_daqp_names.in.h",
                   "casadi_rmpc/_harness/export_daqp_memory.in.h", "casadi_rmpc/_harness/export_arena.in.c",
                   "casadi_rmpc/_harness/export_learner.in.c", "casadi_rmpc/_harness/export_learner_api.in.h",
                   "casadi_rmpc/_harness/export_algorithm1_state.in.c", "casadi_rmpc/_harness/export_algorithm1_step.in.c",
                   "casadi_rmpc/_harness/export_api_source.in.c", "casadi_rmpc/_harness/export_header_top.in.h", "casadi_rmpc/_harness/export_defaults_check.in.c", "casadi_rmpc/_harness/export_member.in.c", "casadi_rmpc/_harness/export_member_call.in.c", "casadi_rmpc/_harness/export_member_cuts.in.c", "casadi_rmpc/_harness/export_member_decls_daqp.in.c", "casadi_rmpc/_harness/export_member_policy.in.c", "casadi_rmpc/_harness/export_member_reject.in.c", "casadi_rmpc/_harness/export_member_solve_daqp.in.c", "casadi_rmpc/_harness/export_member_solve_qrqp.in.c",
                   "casadi_rmpc/_harness/Makefile", "casadi_rmpc/scenarios/flagship_ch3_mujoco.py",
                   "casadi_rmpc/benchmarks/bench_lti.py", "casadi_rmpc/py.typed"):
        assert needed in names, needed


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_installed_wheel_lists_runs_and_generates_from_any_directory(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    # the dependencies come from this environment (no network); the package only from the wheel
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    deps = {sysconfig.get_paths()["purelib"], *site.getsitepackages()}
    Path(purelib, "deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    res = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], capture_output=True,
                         text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    cli = venv / "bin" / "casadi-rmpc"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = subprocess.run([str(py), "-c", "import casadi_rmpc; print(casadi_rmpc.__file__)"], cwd=elsewhere,
                           capture_output=True, text=True, check=True).stdout
    assert str(venv) in where  # the installed copy, not the repository
    ls = subprocess.run([str(cli), "list"], cwd=elsewhere, capture_output=True, text=True)
    assert ls.returncode == 0 and "flagship_ch3_mujoco" in ls.stdout
    cg = subprocess.run([str(cli), "codegen", "ex2_1_shrinking_vs_rigid", "--out", str(tmp_path / "cg"),
                         "--samples", "20"], cwd=elsewhere, capture_output=True, text=True)
    assert cg.returncode == 0, cg.stdout[-2000:] + cg.stderr[-2000:]
    assert (tmp_path / "cg" / "codegen.json").exists()
