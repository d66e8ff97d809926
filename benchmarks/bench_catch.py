"""The Ch. 9 catch (9.12) per control step: the compiled real-time backend against the interpreted
QP (DAQP) on the same sequences of (ê_t, remaining horizon) from real MuJoCo roll-outs, the
solver's own time and the whole controller step from Python; and roll-outs per second in one
process and on 2 worker processes (the same campaign job). Ratios are within this process."""

from __future__ import annotations

import tempfile
import time

import numpy as np

from casadi_rmpc.algorithms import kendama as kd
from casadi_rmpc.codegen import compile_solver
from casadi_rmpc.codegen.harness import RecordingSolver
from casadi_rmpc.plants import Camera, CupBallPlant
from casadi_rmpc.sets import Box
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.timing import stats

from .timing import campaign_walls

SIGMA = (0.05 / 3, 0.05 / 3)
V = Box([-0.05, -0.05], [0.05, 0.05])


def _replay(solver, calls, repeat):
    """Per solve: wall time of solve() from Python and the solver's own time, over ``repeat`` passes."""
    wall, own = [], []
    for _ in range(repeat):
        if callable(getattr(solver, "reset", None)):
            solver.reset()
        for x, p in calls:
            t = time.perf_counter()
            sol = solver.solve(x, **p)
            wall.append(time.perf_counter() - t)
            own.append(sol.solve_time_s)
    return stats(wall), stats(own)


def run(fast: bool = False) -> dict:
    design = kd.design_catch(V)
    decl = kd.catch_declaration(design)
    plant = CupBallPlant("force")
    rollouts = 5 if fast else 40
    with tempfile.TemporaryDirectory() as tmp:
        compiled = compile_solver(decl, tmp)
        rec = RecordingSolver(compiled)
        rng = np.random.default_rng(0)
        steps = []
        for r in range(rollouts):
            o = kd.catch_rollout(plant, Camera(SIGMA, seed=r), rec, design, initial=kd.author_initial_state(rng))
            steps += o.qp_latency_s
        out = {"rollouts": rollouts, "solves": len(rec.calls), "qp_size": decl.size()}
        for label, solver in (("compiled", compile_solver(decl, tmp)), ("interpreted_daqp", QPSolver(decl))):
            wall, own = _replay(solver, rec.calls, 2 if fast else 5)
            out[label] = {"solve_from_python": wall, "solver_own": own}
        out["speedup_compiled_vs_interpreted"] = (out["interpreted_daqp"]["solve_from_python"]["median_s"]
                                                  / out["compiled"]["solve_from_python"]["median_s"])
        out["controller_step_in_loop"] = stats(steps)
        case = kd.CatchCase(2000, kd.box_bounds(V), kd.box_bounds(kd.author_e_tr("text")), "post_swingup", "text")
        task = kd.CatchCampaign((case,), (kd.box_bounds(V), kd.box_bounds(kd.AUTHOR_E_TR)), tmp, SIGMA, 0)
        trials = 40 if fast else 400
        walls = campaign_walls(task, range(trials))
        out["campaign"] = {"rollouts": trials, "wall_s": walls,
                           "rollouts_per_s_2_workers": trials / walls["workers=2"],
                           "speedup_2_over_1": walls["workers=1"] / walls["workers=2"],
                           "note": "post-swing-up roll-outs (1 s each); the wall time includes starting the workers"}
    return out
