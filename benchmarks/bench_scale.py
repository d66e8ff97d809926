"""Set algorithms beyond the plane: LP-first (warm HiGHS, Gilbert-Tan) against the vertex path.

In one process and interleaved, on the chain of masses at 4 states (where both run): redundancy
removal of the maximal positive invariant set's rows and the set itself, by the LP path (the
default above the plane) and by the vertex path the library took before (qhull vertices, the
Pre fixed point; ``sets.polytope.VERTEX_METHODS_MAX_DIM`` raised for the baseline). Then the LP
path alone at 8 and 12 states, where the vertex path does not finish (the issue's 6-state nominal
MPC died in qhull after 29 s). Medians with spread, and the ratios.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from casadi_rmpc.formulations.problems import chain_of_masses_problem
from casadi_rmpc.sets import Polytope, maximal_positive_invariant
from casadi_rmpc.sets import invariant as inv
from casadi_rmpc.sets import polytope as poly


@contextlib.contextmanager
def _vertex_path(dim: int):
    """The vertex-based operations up to ``dim`` (the baseline), restored afterwards."""
    saved = poly.VERTEX_METHODS_MAX_DIM, inv.VERTEX_METHODS_MAX_DIM
    poly.VERTEX_METHODS_MAX_DIM = inv.VERTEX_METHODS_MAX_DIM = dim
    try:
        yield
    finally:
        poly.VERTEX_METHODS_MAX_DIM, inv.VERTEX_METHODS_MAX_DIM = saved


def _mpi_vertex_path(prob, K):
    with _vertex_path(prob.system.nx):
        O0 = inv.state_input_constraint_set(prob.system, K, prob.X, prob.U).remove_redundancy()
        return inv._pre_fixed_point(O0, prob.system.closed_loop_vertices(K), None, 200, None)[0]


def _interleaved(fns: dict, repeat: int) -> dict:
    samples = {k: [] for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            t = time.perf_counter()
            fn()
            samples[k].append(time.perf_counter() - t)
    out = {k: {"median_s": float(np.median(v)), "min_s": float(np.min(v)), "max_s": float(np.max(v)),
               "repeat": repeat} for k, v in samples.items()}
    out["ratio_vertex_over_lp"] = out["vertex"]["median_s"] / out["lp"]["median_s"]
    return out


def run(fast: bool = False) -> dict:
    rep = 2 if fast else 7
    prob = chain_of_masses_problem(2)
    K, _ = prob.system.lqr(prob.Q, prob.R)
    O = maximal_positive_invariant(prob.system, K, X=prob.X, U=prob.U).set
    rows = Polytope(np.vstack([O.A, O.A * 1.0]), np.concatenate([O.b, O.b + 0.5]))  # each row and a looser copy

    def redundancy_vertex():
        with _vertex_path(4):
            return Polytope(rows.A, rows.b).remove_redundancy()

    out = {
        "redundancy_4_states": _interleaved({"lp": lambda: Polytope(rows.A, rows.b).remove_redundancy(),
                                             "vertex": redundancy_vertex}, rep),
        "max_pi_4_states": _interleaved({"lp": lambda: maximal_positive_invariant(prob.system, K, X=prob.X, U=prob.U),
                                         "vertex": lambda: _mpi_vertex_path(prob, K)}, rep),
    }
    out["redundancy_4_states"]["rows"] = [rows.n_constraints, O.n_constraints]
    for n_masses in ((4,) if fast else (4, 6)):
        p = chain_of_masses_problem(n_masses)
        Kp, _ = p.system.lqr(p.Q, p.R)
        times, res = [], None
        for _ in range(max(1, rep // 2)):
            t = time.perf_counter()
            res = maximal_positive_invariant(p.system, Kp, X=p.X, U=p.U)
            times.append(time.perf_counter() - t)
        out[f"max_pi_{2 * n_masses}_states_lp"] = {"median_s": float(np.median(times)), "min_s": float(min(times)),
                                                  "max_s": float(max(times)), "rows": res.set.n_constraints,
                                                  "blocks": res.iterations, "certified": res.is_invariant}
    return out
