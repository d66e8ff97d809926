"""ampyc on the chain of masses (F13, beside the size ladder): where a vertex-explicit peer stops.

ampyc 0.0.3 (ETH's ampyc, an optional peer: ``pip install ampyc``) is run on our chain of masses
(``formulations.problems.chain_of_masses_problem``) at 2, 4 and 8 states with the same X, U, W, Q,
R and N = 10, in its two linear robust families:

* ``ConstraintTighteningRMPC`` (Chisci et al. 2001): the shrinking tube of (2.20), its tightenings
  from explicit disturbance reachable sets (``compute_drs``) and its terminal set by the
  polytopic ``compute_mrpi`` (at most 50 iterations);
* ``RMPC`` (Mayne et al. 2005, with ampyc's ellipsoidal tube by an SDP).

Each build runs in its own process with a time limit (``--timeout``, 300 s by default); what
happens is recorded (built, with its build time and per-step solve time over 20 closed-loop
steps, or the exception, or the time-out), next to our shrinking and rigid tube on the same plant.
Not part of ``casadi-rmpc bench`` (it needs the peer); prints JSON.

    python -m casadi_rmpc.benchmarks.peer_ampyc_scale [--timeout S] [--sizes 2 4 8]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
import types

import numpy as np


def _ampyc_objects(n_masses: int, controller: str):
    from ampyc import controllers
    from ampyc.noise import PolytopeVerticesNoise
    from ampyc.systems import LinearSystem
    from ampyc.utils import Polytope as APolytope

    from casadi_rmpc.formulations.problems import chain_of_masses_problem

    prob = chain_of_masses_problem(n_masses)
    s = prob.system
    W = APolytope(prob.W.A, prob.W.b.reshape(-1, 1))
    sys_params = types.SimpleNamespace(
        n=s.nx, m=s.nu, dt=s.dt, A=s.A, B=s.B, C=np.eye(s.nx), D=np.zeros((s.nx, s.nu)),
        A_x=prob.X.A, b_x=prob.X.b.reshape(-1, 1), A_u=prob.U.A, b_u=prob.U.b.reshape(-1, 1),
        A_w=prob.W.A, b_w=prob.W.b.reshape(-1, 1), noise_generator=PolytopeVerticesNoise(W))
    ctrl_params = types.SimpleNamespace(name=controller, N=10, Q=prob.Q, R=prob.R)
    system = LinearSystem(sys_params)
    return prob, system, ctrl_params, getattr(controllers, controller)


def _ampyc_case(n_masses: int, controller: str, queue) -> None:
    try:
        prob, system, params, cls = _ampyc_objects(n_masses, controller)
        t = time.perf_counter()
        ctrl = cls(system, params)
        build_s = time.perf_counter() - t
        x = np.concatenate([0.5 * np.ones(n_masses), np.zeros(n_masses)]) * 0.25
        times, unsolved = [], 0
        rng = np.random.default_rng(0)
        lo, hi = prob.W.bounds()
        for _ in range(20):
            t = time.perf_counter()
            u, _, err = ctrl.solve(x, additional_parameters={}, verbose=False)
            times.append(time.perf_counter() - t)
            if err is not None:
                unsolved += 1
                break
            u = np.atleast_1d(np.asarray(u, float).reshape(system.m, -1)[:, 0])
            x = prob.system.A @ x + prob.system.B @ u + rng.uniform(lo, hi)
        queue.put({"outcome": "built", "build_s": build_s, "solve_ms_median": 1e3 * float(np.median(times)),
                   "steps": len(times), "unsolved": unsolved})
    except Exception as exc:  # noqa: BLE001 - the peer's failure is the measurement
        queue.put({"outcome": "error", "error": f"{type(exc).__name__}: {str(exc)[:300]}"})


def ampyc_case(n_masses: int, controller: str, timeout: float) -> dict:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_ampyc_case, args=(n_masses, controller, queue))
    t = time.perf_counter()
    proc.start()
    proc.join(timeout)
    if proc.is_alive():
        proc.kill()
        proc.join()
        return {"outcome": "timeout", "after_s": timeout}
    out = queue.get() if not queue.empty() else {"outcome": "died", "exitcode": proc.exitcode}
    return {**out, "wall_s": time.perf_counter() - t}


def ours(n_masses: int) -> dict:
    from casadi_rmpc.formulations import rigid_tube_mpc, shrinking_tube_mpc
    from casadi_rmpc.formulations.problems import chain_of_masses_problem
    from casadi_rmpc.solvers import QPSolver

    prob = chain_of_masses_problem(n_masses)
    K, _ = prob.system.lqr(prob.Q, prob.R)
    out = {}
    for name, build in (("shrinking_tube", shrinking_tube_mpc), ("rigid_tube", rigid_tube_mpc)):
        t = time.perf_counter()
        d = build(prob.system, K, prob.W, prob.X, prob.U, N=10, Q=prob.Q, R=prob.R)
        solver = QPSolver(d)
        build_s = time.perf_counter() - t
        x0 = np.concatenate([0.5 * np.ones(n_masses), np.zeros(n_masses)]) * 0.25
        times = [solver.solve(x0).solve_time_s for _ in range(20)]
        out[name] = {"build_s": build_s, "solve_ms_median": 1e3 * float(np.median(times)), "n_var": d.n_z,
                     "n_g": d.n_g}
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--sizes", type=int, nargs="+", default=[2, 4, 8], help="state dimensions (even)")
    args = ap.parse_args(argv)
    out = {}
    for nx in args.sizes:
        row = {"ours": ours(nx // 2)}
        for ctrl in ("ConstraintTighteningRMPC", "RMPC"):
            row[ctrl] = ampyc_case(nx // 2, ctrl, args.timeout)
        out[str(nx)] = row
        print(json.dumps({str(nx): row}), flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
