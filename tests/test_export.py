"""The self-contained C export (codegen.export): built in a clean folder with only a C compiler
and strict flags, the same inputs as the Python solver, no allocation, a status for bad input."""

import numpy as np
import pytest

from casadi_rmpc.codegen import cortex_m4_sizes, export, verify_export
from casadi_rmpc.errors import ArtifactMismatchError, CodegenUnsupportedError
from casadi_rmpc.formulations import shrinking_tube_mpc
from casadi_rmpc.formulations.problems import p2_25

P = p2_25()
K, _ = P.system.lqr(P.Q, P.R)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=5, Q=P.Q, R=P.R)
    states = np.random.default_rng(0).uniform(-9, 9, (1000, 2))  # beyond X: infeasible states too
    return d, export(d, tmp_path_factory.mktemp("export"), "tube", states=states)


def test_export_builds_alone_and_matches_python(exported):
    d, folder = exported
    assert {p.name for p in folder.iterdir()} >= {"tube.c", "tube.h", "tube_solver.c", "tube_solver.h", "Makefile",
                                                  "CMakeLists.txt", "example_main.c", "example_data.h", "README.md"}
    host = verify_export(folder)  # -std=c99 -Wall -Wextra -Werror -pedantic, no path from Python or CasADi
    assert host["exit_code"] == 0 and host["cases"] == 1000 and host["status_mismatches"] == 0
    assert host["max_abs_diff"] <= 1e-7 and host["allocations_after_init"] == 0
    assert host["step_us"]["median"] > 0


def test_export_symbols_are_prefixed_and_sizes_are_defines(exported):
    _, folder = exported
    header = (folder / "tube.h").read_text()
    assert "#define TUBE_NX 2" in header and "int tube_step(const tube_inputs* in, tube_outputs* out);" in header
    assert "malloc" not in (folder / "tube.c").read_text() + (folder / "tube_solver.c").read_text()


def test_export_refuses_what_it_cannot_serve_and_foreign_folders(exported, tmp_path):
    from casadi_rmpc.trajopt import cartpole_swingup_ocp

    d, folder = exported
    with pytest.raises(CodegenUnsupportedError, match="LP/QP"):
        export(cartpole_swingup_ocp().to_mpc().declaration, tmp_path)
    other = shrinking_tube_mpc(P.system, K, P.W, P.X, P.U, N=3, Q=P.Q, R=P.R)
    with pytest.raises(ArtifactMismatchError, match="another declaration"):
        export(other, folder.parent, "tube")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("a user's file")
    with pytest.raises(ArtifactMismatchError, match="not a casadi_rmpc export"):
        export(other, tmp_path, "mine")


def test_cortex_m4_objects(exported):
    pytest.importorskip("ziglang")
    sizes = cortex_m4_sizes(exported[1])
    if sizes is None:
        pytest.skip("binutils' size is not installed")
    assert sizes["flash_bytes"] > 0 and sizes["ram_bytes"] > 0
