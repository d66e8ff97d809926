"""Set library on P-2.25 (Example 2.1): mRPI approximation, maximal RPI X_N, tightenings (2.20c-e)."""

from __future__ import annotations

import time
from pathlib import Path

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.formulations.problems import p2_25
from casadi_rmpc.sets import (
    disturbance_reachable_sets,
    is_robust_invariant,
    maximal_positive_invariant,
    maximal_robust_positive_invariant,
    minimal_rpi_outer,
)

SUMMARY = "P-2.25 sets: mRPI outer approximation, maximal RPI X_N, shrinking-tube tightenings"
CLAIMS = (
    Claim("mrpi_is_rpi", "the mRPI outer approximation is robust positively invariant (checked by containment)", "mrpi/independently_verified", kind="guarantee"),
    Claim("max_rpi_is_rpi", "the maximal RPI terminal set is robust positively invariant (checked by containment)", "max_rpi/independently_verified", kind="guarantee"),
)

N = 5
EPSILON = 1e-4  # mRPI accuracy (Raković et al. 2005); the text leaves it open


def compute(N: int = N, epsilon: float = EPSILON) -> dict:
    prob = p2_25()
    sys_ = prob.system
    K, P = sys_.lqr(prob.Q, prob.R)
    timings = {}

    t = time.perf_counter()
    mrpi = minimal_rpi_outer(sys_, K, prob.W, epsilon=epsilon, max_iter=1000)
    timings["mrpi_s"] = time.perf_counter() - t

    t = time.perf_counter()
    max_rpi = maximal_robust_positive_invariant(sys_, K, X=prob.X, U=prob.U, W=prob.W)
    timings["max_rpi_s"] = time.perf_counter() - t

    t = time.perf_counter()
    mpi = maximal_positive_invariant(sys_, K, X=prob.X, U=prob.U)
    timings["max_pi_s"] = time.perf_counter() - t

    t = time.perf_counter()
    F = disturbance_reachable_sets(sys_, K, prob.W, N=N)
    state_sets = [prob.X.pontryagin_difference(Fk) for Fk in F[:-1]]  # (2.20c), k = 1..N-1
    input_sets = [prob.U.pontryagin_difference(Fk.affine_map(K)) for Fk in F[:-1]]  # (2.20d)
    terminal = max_rpi.set.pontryagin_difference(F[-1])  # (2.20e)
    timings["tightenings_s"] = time.perf_counter() - t
    return dict(problem=prob, K=K, P=P, mrpi=mrpi, max_rpi=max_rpi, mpi=mpi, F=F,
                state_sets=state_sets, input_sets=input_sets, terminal=terminal, timings=timings)


def run(fast: bool, seed: int, out: Path) -> dict:
    c = compute()
    prob = c["problem"]
    # Independent certificates, not the iteration's own verdict.
    mrpi_ok = is_robust_invariant(c["mrpi"].set, prob.system, W=prob.W, K=c["K"])
    max_ok = is_robust_invariant(c["max_rpi"].set, prob.system, W=prob.W, K=c["K"], X=prob.X, U=prob.U)

    fig, ax = plotting.new_axes("P-2.25: invariant sets and shrinking-tube tightenings (N = 5)")
    prob.X.plot(ax, label="X", alpha=0.08, color="grey")
    c["max_rpi"].set.plot(ax, label="maximal RPI $X_N$", alpha=0.2)
    for k, S in enumerate(c["state_sets"], start=1):
        S.plot(ax, fill=False, lw=0.8, label=f"X ⊖ F_{k}" if k in (1, N - 1) else None)
    c["terminal"].plot(ax, label="$X_N ⊖ F_N$", alpha=0.25)
    c["mpi"].set.plot(ax, fill=False, ls="--", label="nominal MPI")
    ax.legend(fontsize=7, loc="upper right")
    fig_sets = plotting.save(fig, out / "sets.png")

    fig, ax = plotting.new_axes("mRPI outer approximation E (ε = %.0e)" % EPSILON)
    c["mrpi"].set.plot(ax, label="E = F(α, s)")
    prob.W.plot(ax, label="W", alpha=0.5)
    ax.legend(fontsize=8)
    fig_mrpi = plotting.save(fig, out / "mrpi.png")

    return {
        "problem": prob.source,
        "N": N,
        "K": c["K"].tolist(),
        "terminal_cost_P": c["P"].tolist(),
        "mrpi": {**c["mrpi"].to_dict(), "independently_verified": mrpi_ok},
        "max_rpi": {**c["max_rpi"].to_dict(), "independently_verified": max_ok},
        "nominal_max_pi": c["mpi"].to_dict(),
        "disturbance_reachable_sets": [F.to_dict() for F in c["F"]],
        "tightened_state_sets": [{"k": k, **S.to_dict()} for k, S in enumerate(c["state_sets"], start=1)],
        "tightened_input_sets": [{"k": k, **S.to_dict()} for k, S in enumerate(c["input_sets"], start=1)],
        "tightened_terminal_set": c["terminal"].to_dict(),
        "volumes": {
            "X": prob.X.volume(),
            "mrpi": c["mrpi"].set.volume(),
            "max_rpi": c["max_rpi"].set.volume(),
            "nominal_max_pi": c["mpi"].set.volume(),
            "tightened_state_sets": [S.volume() for S in c["state_sets"]],
            "tightened_terminal_set": c["terminal"].volume(),
        },
        "offline_time_s": c["timings"],
        "choices": {
            "mrpi_epsilon": EPSILON,
            "terminal_set": "maximal RPI of x+ = (A+BK)x + w in {x in X : Kx in U} (text: 'an RPI set')",
            "tightening_index": "(2.20c-d) for k = 1..N-1, (2.20e) with F_N (Def. as printed)",
        },
        "figures": [fig_sets, fig_mrpi],
    }
