"""Shared machinery of the scenarios beyond the plane (the size ladder and the quadrotor): the
robust formulations of Ch. 2 declared on a user's plant with the library's defaults, each set
computed once per plant and certified, the solver chosen the way a user gets it (the compiled
real-time backend where it serves, else the interpreted solver the size rule picks), and closed
loops that count violations of the untightened constraints and infeasible steps."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from casadi_rmpc.codegen import compile_df_riccati, compile_solver
from casadi_rmpc.errors import CodegenUnsupportedError, RmpcError
from casadi_rmpc.formulations import (
    disturbance_feedback_mpc,
    nominal_mpc,
    rigid_tube_mpc,
    rigid_tube_sets,
    safety_filter,
    shrinking_tube_mpc,
)
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import MPCController, SafetyFilterController, ShiftedPlanFallback, simulate
from casadi_rmpc.sets import maximal_positive_invariant, maximal_robust_positive_invariant
from casadi_rmpc.solvers import QPSolver

FORMULATIONS = ("nominal", "shrinking_tube", "rigid_tube", "disturbance_feedback")
#: (2.29) by the structured solver (``solvers.df_riccati``) beside the exact QP
STRUCTURED_DF = "disturbance_feedback_riccati"
LABELS = {"nominal": "nominal MPC", "shrinking_tube": "shrinking tube (2.20)", "rigid_tube": "rigid tube (2.24)",
          "disturbance_feedback": "disturbance feedback (2.29)", "safety_filter": "robust safety filter",
          STRUCTURED_DF: "disturbance feedback (2.29), Riccati descent"}
#: the plan each formulation's fallback shifts (ShiftedPlanFallback)
SHIFT = {"nominal": "open_loop", "shrinking_tube": "tube", "rigid_tube": "tube", "disturbance_feedback": "open_loop",
         "safety_filter": "tube", STRUCTURED_DF: "open_loop"}


@dataclass
class PlantSets:
    """The sets of one plant, computed once and shared by every horizon: the nominal maximal PI
    set (nominal MPC), the maximal RPI set (shrinking tube, disturbance feedback, safety filter),
    the rigid tube's E, tightened sets and terminal set; the seconds each took and its certificate."""

    K: np.ndarray
    sets: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    certified: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)


def plant_sets(prob, formulations) -> PlantSets:
    """What the formulations need, each set once (the library's defaults: LQR K, K_e = K)."""
    s = prob.system
    K, _ = s.lqr(prob.Q, prob.R)
    out = PlantSets(K)
    needs = set(formulations)
    if "nominal" in needs:
        t = time.perf_counter()
        res = maximal_positive_invariant(s, K, X=prob.X, U=prob.U)
        out.sets["mpi"], out.seconds["mpi"], out.certified["mpi"] = res.set, time.perf_counter() - t, res.is_invariant
        out.info["mpi_rows"] = res.set.n_constraints
    if needs & {"shrinking_tube", "disturbance_feedback"}:
        t = time.perf_counter()
        res = maximal_robust_positive_invariant(s, K, X=prob.X, U=prob.U, W=prob.W)
        out.sets["mrpi"], out.seconds["mrpi"], out.certified["mrpi"] = res.set, time.perf_counter() - t, res.is_invariant
        out.info["mrpi_rows"] = res.set.n_constraints
    if "rigid_tube" in needs:
        t = time.perf_counter()
        rt = rigid_tube_sets(s, K, prob.W, prob.X, prob.U, K_e=K)
        out.sets["rigid"], out.seconds["rigid"] = rt, time.perf_counter() - t
        out.certified["rigid"] = bool(rt.info["mrpi"]["verified_invariant"]
                                      and rt.info.get("terminal_set", {}).get("verified_invariant", False))
        out.info["rigid"] = {"E": rt.info["E"], "terminal_rows": rt.terminal_set.n_constraints}
    return out


#: the sets each formulation's offline time includes
SET_KEYS = {"nominal": ("mpi",), "shrinking_tube": ("mrpi",), "rigid_tube": ("rigid",),
            "disturbance_feedback": ("mrpi",), "safety_filter": (), STRUCTURED_DF: ("mrpi",)}


def declare(formulation: str, prob, ps: PlantSets, N: int):
    """The formulation's declaration on the precomputed sets (the given terminal sets are this
    plant's own maximal ones, so they are not re-verified)."""
    s, X, U, W, Q, R, K = prob.system, prob.X, prob.U, prob.W, prob.Q, prob.R, ps.K
    if formulation == "nominal":
        return nominal_mpc(s, X, U, N=N, Q=Q, R=R, terminal_set=ps.sets["mpi"])
    if formulation == "shrinking_tube":
        return shrinking_tube_mpc(s, K, W, X, U, N=N, Q=Q, R=R, terminal_set=ps.sets["mrpi"], verify_terminal_set=False)
    if formulation == "rigid_tube":
        return rigid_tube_mpc(s, K, W, X, U, N=N, Q=Q, R=R, sets=ps.sets["rigid"])
    if formulation == "disturbance_feedback":
        return disturbance_feedback_mpc(s, K, W, X, U, N=N, Q=Q, R=R, terminal_set=ps.sets["mrpi"],
                                        verify_terminal_set=False)
    if formulation == "safety_filter":
        # its sets live in X and U moved inward by its margin: it computes its own terminal set
        return safety_filter(s, X, U, N=N, K=K, W=W)
    raise ValueError(formulation)


def solver_for(decl, out_dir):
    """(solver, backend): the compiled real-time backend, or, where it refuses (above the dense
    size), the interpreted solver of the size rule (``solvers.qp.choose_plugin``)."""
    try:
        return compile_solver(decl, out_dir), "compiled (warm DAQP)" if not decl.semidefinite_cost \
            else "compiled (CasADi's DAQP, proximal)"
    except CodegenUnsupportedError:
        solver = QPSolver(decl)
        return solver, f"interpreted {solver.choice['plugin']} (fallback {solver.choice['fallback']}): " \
                       f"{solver.choice['reason']}"


def build(formulation: str, prob, ps: PlantSets, N: int, out_dir):
    """(record, solver, backend, bytes held) of one formulation the way a user gets it, or (record,
    None, None, None) where it did not build; the record has ``outcome``, ``declare_s``,
    ``compile_s``, ``n_var``, ``n_g`` (and ``refused_s``, ``message``). The structured DF solver
    declares its nominal QP and compiles it in one (its declare_s)."""
    rec = {}
    if formulation == STRUCTURED_DF:
        built, outcome, build_s, msg = safe_call(lambda: structured_df(prob, ps, N, out_dir))
        rec.update(outcome=outcome, declare_s=build_s, compile_s=0.0)
        if outcome != "ok":
            return {**rec, "refused_s": build_s, "message": msg, "n_var": None, "n_g": None}, None, None, None
        solver, backend, n_var, n_g, memory = built
        return {**rec, "n_var": n_var, "n_g": n_g}, solver, backend, memory
    decl, outcome, build_s, msg = safe_call(lambda: declare(formulation, prob, ps, N))
    rec.update(outcome=outcome, declare_s=build_s)
    if outcome != "ok":
        return {**rec, "refused_s": build_s, "message": msg, "n_var": None, "n_g": None}, None, None, None
    rec.update(n_var=int(decl.n_z), n_g=int(decl.n_g))
    (solver, backend), outcome, compile_s, msg = safe_call(lambda: solver_for(decl, out_dir))
    rec.update(compile_s=compile_s)
    if outcome != "ok":
        return {**rec, "outcome": outcome, "refused_s": compile_s, "message": msg}, None, None, None
    return rec, solver, backend, qp_bytes(decl, backend)


def structured_df(prob, ps: PlantSets, N: int, out_dir):
    """(solver, backend, n_var, n_g, bytes) of (2.29) by ``RiccatiDFSolver`` on the maximal RPI set,
    compiled (``codegen.compile_df_riccati``: the nominal QP on the warm DAQP, the inner loops in
    C): the unknowns are v and M as in the QP, the rows the nominal QP's, the memory the nominal
    QP's dense data and the responses Φ, M."""
    s = prob.system
    solver = compile_df_riccati(s, ps.K, prob.W, prob.X, prob.U, out_dir=out_dir, N=N, Q=prob.Q, R=prob.R,
                                terminal_set=ps.sets["mrpi"], verify_terminal_set=False)
    d = solver.declaration
    n_var = N * s.nu + s.nu * s.nx * N * (N - 1) // 2
    memory = qp_bytes(d, "compiled") + 8 * ((N + 1) * N * s.nx * s.nx + N * N * s.nu * s.nx)
    return solver, "Riccati descent (codegen.compile_df_riccati: warm DAQP nominal QP, C kernel)", n_var, int(d.n_g), memory


def qp_bytes(decl, backend: str) -> int:
    """The QP data the backend holds: dense H and A R^-1 for DAQP (8 bytes an entry), the sparse
    matrices' nonzeros (value and index) otherwise."""
    if backend.startswith("compiled"):
        return 8 * (decl.n_z * decl.n_z + decl.n_g * decl.n_z)
    import casadi as ca

    nnz = ca.jacobian(decl.g, decl.z).nnz() + ca.hessian(decl.f, decl.z)[0].nnz()
    return 12 * int(nnz)


def controller(formulation: str, solver, K, U, policy=None):
    fallback = ShiftedPlanFallback(K, U, shift=SHIFT[formulation])
    if formulation == "safety_filter":
        return SafetyFilterController(solver, policy, fallback=fallback)
    return MPCController(solver, fallback=fallback)


def feasible_start(solve, x0, tries: int = 8):
    """The largest x0 / 2^i (i < tries) the solver finds feasible, and the factor (0 when none)."""
    scale = 1.0
    for _ in range(tries):
        sol = solve(scale * x0)
        if sol.status.value == "optimal":
            return scale * x0, scale, sol.solve_time_s
        scale /= 2
    return np.zeros_like(x0), 0.0, float("nan")


def run(formulation, solver, prob, K, x0, steps: int, sampler: str, seed: int, policy=None) -> dict:
    """One closed loop: violations of the untightened X and U (tolerance 1e-9), infeasible steps
    (a solver answer that was not optimal), faults, and the solver's own solve times."""
    ctrl = controller(formulation, solver, K, prob.U, policy)
    res = simulate(ctrl, LinearPlant(prob.system, prob.W, sampler, seed=seed), x0, steps)
    viol = res.violations(prob.X, prob.U)
    infeasible = sum(1 for s in res.steps if s.solution is None or s.solution.status.value != "optimal")
    times = res.solve_time_s
    return {"steps": len(res.steps), "state_violations": viol["state"], "input_violations": viol["input"],
            "infeasible": int(infeasible), "faults": len(res.faults), "stopped_early": bool(res.stopped_early),
            "solve_times_s": times[times > 0].tolist()}


def safe_call(fn):
    """(value, outcome, seconds, message): outcome "ok", "refused" (a typed error of the library:
    it names the knob) or "error" (anything else: a defect)."""
    t = time.perf_counter()
    try:
        return fn(), "ok", time.perf_counter() - t, ""
    except RmpcError as exc:
        return None, "refused", time.perf_counter() - t, f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - recorded as a defect, never hidden
        return None, "error", time.perf_counter() - t, f"{type(exc).__name__}: {exc}"
