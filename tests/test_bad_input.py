"""Each class of bad input raises a typed error that names the argument."""

import numpy as np
import pytest

from casadi_rmpc.errors import (
    ComputationTooLargeError,
    DimensionError,
    EmptySetError,
    InvalidArgumentError,
    NonFiniteError,
    UnboundedSetError,
    UnstableSystemError,
)
from casadi_rmpc.sets import (
    Box,
    Polytope,
    as_polytope,
    maximal_robust_positive_invariant,
    minimal_rpi_outer,
)
from casadi_rmpc.systems import LPVSystem, LTISystem, dlqr

A = [[1.0, 0.05], [0.0, 1.0]]
B = [[0.0], [1.1]]
SYS = LTISystem(A, B)
K, _ = SYS.lqr(10 * np.eye(2), 2)
X = Box([-8, -8], [8, 8])
U = Box([-4], [4])
W = Box([-0.1, -0.1], [0.1, 0.1])

CASES = {
    "A not square": (lambda: LTISystem([[1, 2, 3], [4, 5, 6]], B), DimensionError, "A"),
    "B wrong rows": (lambda: LTISystem(A, [[0], [1], [2]]), DimensionError, "B"),
    "A has NaN": (lambda: LTISystem([[np.nan, 0], [0, 1]], B), NonFiniteError, "A"),
    "B has Inf": (lambda: LTISystem(A, [[np.inf], [1]]), NonFiniteError, "B"),
    "A not numeric": (lambda: LTISystem("A", B), InvalidArgumentError, "A"),
    "Q not PSD": (lambda: dlqr(A, B, -np.eye(2), 1.0), InvalidArgumentError, "Q"),
    "R not PD": (lambda: dlqr(A, B, np.eye(2), 0.0), InvalidArgumentError, "R"),
    "Q wrong size": (lambda: dlqr(A, B, np.eye(3), 1.0), DimensionError, "Q"),
    "Q not symmetric": (lambda: dlqr(A, B, [[1, 1], [0, 1]], 1.0), InvalidArgumentError, "Q"),
    "Box lower > upper": (lambda: Box([0, 1], [1, 0]), InvalidArgumentError, "lower bound"),
    "Polytope b length": (lambda: Polytope([[1, 0], [0, 1]], [1, 2, 3]), DimensionError, "b"),
    "Polytope A NaN": (lambda: Polytope([[np.nan, 0]], [1]), NonFiniteError, "A"),
    "Polytope b Inf": (lambda: Polytope([[1, 0]], [np.inf]), NonFiniteError, "b"),
    "dimension mismatch": (lambda: X + Box([0], [1]), DimensionError, "dimension"),
    "point of wrong size": (lambda: X.contains([1, 2, 3]), DimensionError, "x"),
    "negative scale": (lambda: X.scale(-1), InvalidArgumentError, "scale"),
    "not a set": (lambda: as_polytope(3.0, "W"), InvalidArgumentError, "W"),
    "unstable closed loop": (lambda: maximal_robust_positive_invariant(SYS, np.zeros((1, 2)), X=X, U=U, W=W),
                             UnstableSystemError, "K"),
    "K wrong shape": (lambda: maximal_robust_positive_invariant(SYS, np.zeros((2, 2)), X=X, U=U, W=W), DimensionError, "K"),
    "W unbounded": (lambda: maximal_robust_positive_invariant(SYS, K, X=X, U=U, W=Polytope([[1, 0]], [0.1])),
                    UnboundedSetError, "W"),
    "W empty": (lambda: maximal_robust_positive_invariant(SYS, K, X=X, U=U, W=Polytope([[1, 0], [-1, 0]], [-1, -1])),
                EmptySetError, "W"),
    "W wrong dimension": (lambda: maximal_robust_positive_invariant(SYS, K, X=X, U=U, W=Box([-1], [1])),
                          DimensionError, "W"),
    "X unbounded": (lambda: maximal_robust_positive_invariant(SYS, K, X=Polytope([[1, 0]], [8]), U=U, W=W),
                    UnboundedSetError, "X"),
    "max_iter zero": (lambda: maximal_robust_positive_invariant(SYS, K, X=X, U=U, W=W, max_iter=0),
                      InvalidArgumentError, "max_iter"),
    "max_iter float": (lambda: maximal_robust_positive_invariant(SYS, K, X=X, U=U, W=W, max_iter=2.5),
                       InvalidArgumentError, "max_iter"),
    "system wrong type": (lambda: maximal_robust_positive_invariant("sys", K, X=X, U=U, W=W), InvalidArgumentError, "system"),
    "W without origin inside": (lambda: minimal_rpi_outer(SYS, K, Box([0.1, 0.1], [0.2, 0.2])),
                                InvalidArgumentError, "W"),
    "epsilon not positive": (lambda: minimal_rpi_outer(SYS, K, W, epsilon=0.0), InvalidArgumentError, "epsilon"),
    "LPV delta_A shape": (lambda: LPVSystem(A, B, [np.zeros((3, 3))], [np.zeros((2, 1))]), DimensionError, "delta_A"),
    "LPV no vertices": (lambda: LPVSystem(A, B, [], [np.zeros((2, 1))]), InvalidArgumentError, "delta_A"),
    "LPV theta dimension": (lambda: LPVSystem.affine(A, B, [np.eye(2)], [np.zeros((2, 1))], Box([0, 0], [1, 1])),
                            DimensionError, "theta_set"),
    "empty vertex list": (lambda: Polytope.from_vertices(np.zeros((0, 2))), EmptySetError, "V"),
    # what a new user hit (the new-user issue): each a typed error naming the user's argument
    "W larger than X": (lambda: maximal_robust_positive_invariant(SYS, K, X=X, U=U, W=Box([-9, -9], [9, 9])),
                        EmptySetError, "no robust positively invariant subset"),
    "X without the origin": (lambda: maximal_robust_positive_invariant(SYS, K, X=Box([1, 1], [2, 2]), U=U, W=W),
                             EmptySetError, "origin"),
    "dict without b": (lambda: Polytope.from_dict({"A": [[1.0, 0.0]]}), InvalidArgumentError, "'b'"),
    "contains a string": (lambda: X.contains("ab"), InvalidArgumentError, "x must be a point"),
    "scalar offset": (lambda: X + 3, DimensionError, "P \\+ t"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_raises_typed_error_naming_the_argument(case):
    fn, exc, name = CASES[case]
    with pytest.raises(exc, match=name):
        fn()


def test_an_empty_maximal_rpi_set_is_never_labelled_invariant():
    res = maximal_robust_positive_invariant(SYS, K, X=X, U=U, W=Box([-9, -9], [9, 9]), allow_empty=True)
    assert res.set.is_empty and not res.is_invariant and res.info["empty"]


def test_c_level_prints_are_captured_with_the_answer():
    """HiGHS's QP solver prints to file descriptor 1 whatever its options: captured at the source."""
    import os

    from casadi_rmpc.solvers.qp import _captured_stdout

    with _captured_stdout() as printed:
        os.write(1, b"dimension mismatch\n")
    assert bytes(printed) == b"dimension mismatch\n"


def test_errors_subclass_builtins():
    assert issubclass(DimensionError, ValueError)
    assert issubclass(UnstableSystemError, ValueError)
    assert issubclass(ComputationTooLargeError, RuntimeError)


def _triple_integrator():
    dt = 0.1
    sys3 = LTISystem([[1, dt, dt ** 2 / 2], [0, 1, dt], [0, 0, 1]], [[dt ** 3 / 6], [dt ** 2 / 2], [dt]])
    K3, _ = sys3.lqr(np.eye(3), 1.0)
    return sys3, K3, Box([-0.01] * 3, [0.01] * 3)


def test_a_3_state_rigid_tube_refuses_the_explicit_set_within_a_second_and_builds_by_lps():
    """The new user's 3-state rigid tube (dt = 0.1, default tolerance): 150 Minkowski terms of a
    box in R^3 could make 2e5 vertices; the explicit E is refused before any sum, not after minutes
    and 413 GiB, and the default (beyond the plane: the template RPI set by LPs) builds."""
    import time

    from casadi_rmpc.formulations import rigid_tube_mpc

    sys3, K3, W3 = _triple_integrator()
    X3, U3 = Box([-5] * 3, [5] * 3), Box([-10], [10])
    t = time.perf_counter()
    with pytest.raises(ComputationTooLargeError, match="raise epsilon"):
        rigid_tube_mpc(sys3, K3, W3, X3, U3, N=5, Q=np.eye(3), R=1.0, tube="explicit")
    assert time.perf_counter() - t < 1.0
    d = rigid_tube_mpc(sys3, K3, W3, X3, U3, N=5, Q=np.eye(3), R=1.0)
    assert d.info["E"]["tube"] == "template" and d.info["mrpi"]["verified_invariant"]


def test_mrpi_epsilon_is_relative_to_w_by_default_and_capped():
    res = minimal_rpi_outer(SYS, K, W)  # W = |w| <= 0.1: the default ε is 1e-2 of its radius
    assert res.info["epsilon"] == pytest.approx(1e-3) and res.info["epsilon_relative_to_W"] and res.is_invariant
    explicit = minimal_rpi_outer(SYS, K, W, epsilon=1e-3)
    assert explicit.set.equals(res.set) and not explicit.info["epsilon_relative_to_W"]
    with pytest.raises(ComputationTooLargeError, match="max_iter"):
        minimal_rpi_outer(SYS, K, W, epsilon=1e-12, max_iter=3)
    sys3, K3, W3 = _triple_integrator()
    with pytest.raises(ComputationTooLargeError, match="max_vertices"):
        minimal_rpi_outer(sys3, K3, W3, epsilon=5e-3, max_vertices=50)


def test_linear_plant_refuses_bad_inputs_and_replays_a_sequence():
    from casadi_rmpc.errors import NonFiniteError, PlantError
    from casadi_rmpc.plants import LinearPlant

    plant = LinearPlant(SYS, W)
    plant.reset([0.0, 0.0])
    with pytest.raises(DimensionError, match="u"):
        plant.step([1.0, 2.0])
    with pytest.raises(NonFiniteError, match="u"):
        plant.step([np.nan])
    assert np.all(np.isfinite(plant.state()))  # nothing was stepped
    seq = np.array([[0.1, -0.1], [0.0, 0.05]])
    replay = LinearPlant(SYS, W, disturbances=seq)
    replay.reset([0.0, 0.0])
    x1 = replay.step([0.0])
    assert np.allclose(x1, seq[0]) and np.allclose(replay.step([0.0]), SYS.A @ x1 + seq[1])
    with pytest.raises(PlantError, match="2 steps"):
        replay.step([0.0])
    replay.reset([0.0, 0.0])  # a reset replays from the start
    assert np.allclose(replay.step([0.0]), seq[0])
    with pytest.raises(InvalidArgumentError, match="outside W"):
        LinearPlant(SYS, W, disturbances=[[0.5, 0.0]])
    with pytest.raises(DimensionError, match="disturbances"):
        LinearPlant(SYS, W, disturbances=[[0.0, 0.0, 0.0]])


def test_compile_solver_refuses_what_is_not_a_declaration(tmp_path):
    from casadi_rmpc.codegen import compile_solver

    with pytest.raises(InvalidArgumentError, match="Declaration"):
        compile_solver("decl", tmp_path)


def test_cli_refuses_before_any_work(tmp_path, capsys):
    """--out that is a file, --reuse on an empty folder, --samples 0, a path with a space for the
    C harness: exit 2 with a message, nothing run."""
    from casadi_rmpc.cli import main

    afile = tmp_path / "afile"
    afile.write_text("")
    assert main(["run", "sets_p2_25", "--fast", "--out", str(afile)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["report", "--reuse", "--out", str(tmp_path / "empty")]) == 2
    assert "--reuse" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["codegen", "ex2_1_shrinking_vs_rigid", "--samples", "0"])
    assert main(["codegen", "ex2_1_shrinking_vs_rigid", "--out", str(tmp_path / "with space")]) == 2
    assert "space" in capsys.readouterr().err


def test_missing_extras_are_named_before_the_run(monkeypatch):
    import importlib.util

    from casadi_rmpc._optional import check_extras
    from casadi_rmpc.errors import MissingDependencyError

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "cvxpy" else real(name, *a))
    with pytest.raises(MissingDependencyError, match=r"pip install 'casadi_rmpc\[sdp\]'"):
        check_extras(("sdp",), "s5_5_1_lipschitz_exploration")


def test_run_prints_the_claims_line_and_strict_fails_on_a_claim(tmp_path, capsys, monkeypatch):
    import casadi_rmpc.scenarios.sets_p2_25 as sc
    from casadi_rmpc.cli import STRICT_EXIT, main
    from casadi_rmpc.experiments.claims import Claim

    assert main(["run", "sets_p2_25", "--fast", "--out", str(tmp_path / "a"), "--strict"]) == 0
    out = capsys.readouterr().out
    assert f"claims: {len(sc.CLAIMS)} of {len(sc.CLAIMS)} hold" in out
    monkeypatch.setattr(sc, "CLAIMS", sc.CLAIMS + (Claim("never", "a claim that fails", "N", "equals", -1),))
    assert main(["run", "sets_p2_25", "--fast", "--out", str(tmp_path / "b")]) == 0
    assert "(not: never [reproduction])" in capsys.readouterr().out
    assert main(["run", "sets_p2_25", "--fast", "--out", str(tmp_path / "c"), "--strict"]) == STRICT_EXIT


def test_a_given_terminal_set_is_checked_unless_the_user_opts_out():
    """A terminal set that is not robust invariant is refused (it would lose feasibility in closed
    loop), and info says what was checked."""
    from casadi_rmpc.errors import UnverifiedSetError
    from casadi_rmpc.formulations import disturbance_feedback_mpc, shrinking_tube_mpc

    XN = maximal_robust_positive_invariant(SYS, K, X=X, U=U, W=W).set
    ok = shrinking_tube_mpc(SYS, K, W, X, U, N=3, Q=np.eye(2), R=1.0, terminal_set=XN)
    assert ok.info["terminal_set"].startswith("given; checked")
    too_big = Box([-8, -8], [8, 8])  # X itself: not invariant under u = Kx with W
    for build in (shrinking_tube_mpc, disturbance_feedback_mpc):
        with pytest.raises(UnverifiedSetError, match="verify_terminal_set=False"):
            build(SYS, K, W, X, U, N=3, Q=np.eye(2), R=1.0, terminal_set=too_big)
        d = build(SYS, K, W, X, U, N=3, Q=np.eye(2), R=1.0, terminal_set=too_big, verify_terminal_set=False)
        assert "not checked" in d.info["terminal_set"]


def test_minkowski_sum_refuses_a_blow_up_before_allocating(monkeypatch):
    import casadi_rmpc.sets.polytope as poly

    monkeypatch.setattr(poly, "MAX_MINKOWSKI_POINTS", 10)
    with pytest.raises(ComputationTooLargeError, match="MAX_MINKOWSKI_POINTS"):
        W.minkowski_sum(Box([-1, -1], [1, 1]).affine_map(np.array([[1.0, 0.3], [0.2, 1.0]])).minkowski_sum(W))
