"""E23 — §9.3.3: the camera-noise data behind V̂(n). A ball held still under a simulated 60 FPS
camera gives n noise samples per axis from (9.15); Fig. 9.3 is their histogram for n = 400,000.
V̂(n) is the (1 - ε)-Confidence Support of Ch. 7 for the truncated normal (7.23), which promises
P(V̂(n) ⊉ V) <= ε (9.16): checked here over repetitions per n (F9), with Wilson intervals.

The text gives no μ_q, σ_q: μ = 0 and σ_q = 0.05/3 m, so that the support of (9.15) with k = 3 is
the ±0.05 m the author's simulation clips its noise to (it draws σ = 0.03 clipped at ±0.05, i.e.
k = 5/3, which is not the text's model).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.montecarlo import rate
from casadi_rmpc.experiments.seeds import seed_sequence, stream
from casadi_rmpc.learning import confidence_support
from casadi_rmpc.plants import Camera

SUMMARY = "§9.3.3: camera-noise histogram (Fig. 9.3) and the failure rate of V̂(n) against ε (9.16)"
CLAIMS = (
    Claim("failure_rate_within_epsilon", "(9.16): P(V̂(n) ⊉ V) <= ε, within each Wilson interval", "claims/failure_rate_within_epsilon", kind="guarantee"),
)
SIGMA = np.array([0.05 / 3, 0.05 / 3])  # m, per axis (x, z)
N_GRID = (50, 100, 200, 500, 1000, 2000)  # the n of Fig. 9.4
EPSILONS = (0.05, 0.2)


def run(fast: bool, seed: int, out: Path) -> dict:
    cam = Camera(SIGMA, seed=seed)
    n_hist = 20_000 if fast else 400_000
    V = cam.static_samples(n_hist)
    lo, hi = cam.support
    reps = 20 if fast else 200
    grid = N_GRID[:3] if fast else N_GRID
    cases = []
    for eps in EPSILONS:
        for n in grid:
            misses, widths = 0, []
            for r in range(reps):
                Z = Camera(SIGMA, seed=int(seed_sequence(seed, n, r).generate_state(1)[0])).static_samples(n)
                S = confidence_support(Z, eps, "truncated_normal", rng=stream(seed, n, r, 1))
                Vlo, Vhi = S.vertices.min(axis=0), S.vertices.max(axis=0)
                misses += int(np.any(Vlo > lo + 1e-12) or np.any(Vhi < hi - 1e-12))  # V̂(n) ⊉ V
                widths.append((Vhi - Vlo).tolist())
            r_ = rate(misses, reps, [seed, n])
            cases.append({"epsilon": eps, "n": n, "repetitions": reps, "failures": misses,
                          "failure_rate": r_["value"], "ci95": r_["wilson95"],
                          "bound_holds": r_["wilson95"][0] <= eps,
                          "mean_width_m": np.mean(widths, axis=0).tolist(), "true_width_m": (hi - lo).tolist()})
    # the 60 FPS camera read at 100 Hz: how often a control step sees a repeated (stale) frame
    seen = [cam.measure(k * 0.01, np.zeros(2)) for k in range(600)]
    repeats = sum(np.array_equal(a, b) for a, b in zip(seen, seen[1:])) / (len(seen) - 1)
    figs = [_histogram(V, lo, hi, out / "noise_histogram.png", n_hist),
            _failure_figure(cases, out / "support_failure_rate.png")]
    return {"fast": fast, "n_histogram": n_hist, "noise_model": {"mu": [0.0, 0.0], "sigma": SIGMA.tolist(), "k": 3},
            "sample_mean": V.mean(axis=0).tolist(), "sample_std": V.std(axis=0).tolist(),
            "sample_range": [V.min(axis=0).tolist(), V.max(axis=0).tolist()],
            "cases": cases, "stale_frame_share_at_100Hz": repeats,
            "choices": {"noise": "μ = 0, σ = 0.05/3 m per axis, k = 3 ((9.15); the author's clip of ±0.05 m as support)",
                        "camera": "60 FPS, read at 100 Hz by zero-order hold",
                        "support": "Ch. 7 truncated-normal confidence support (7.23), bootstrap 1000, α split over 2 axes"},
            "claims": {"failure_rate_within_epsilon": all(c["bound_holds"] for c in cases)},
            "figures": figs}


def _histogram(V, lo, hi, path, n) -> str:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for q, (ax, name) in enumerate(zip(axes, ("x", "z"))):
        ax.hist(V[:, q], bins=120, density=True, alpha=0.7)
        ax.axvline(lo[q], color="r", ls="--", label="support of (9.15)")
        ax.axvline(hi[q], color="r", ls="--")
        ax.set_xlabel(f"{name} noise [m]")
        ax.legend(fontsize=8)
    fig.suptitle(f"Fig. 9.3 (§9.3.3): camera noise, n = {n:,} samples")
    return plotting.save(fig, path)


def _failure_figure(cases, path) -> str:
    fig, ax = plotting.new_axes("(9.16): P(V̂(n) ⊉ V) against ε", "n (samples)", "failure rate")
    for eps in sorted({c["epsilon"] for c in cases}):
        cs = [c for c in cases if c["epsilon"] == eps]
        ns = [c["n"] for c in cs]
        ax.errorbar(ns, [c["failure_rate"] for c in cs],
                    yerr=np.abs(np.array([c["ci95"] for c in cs]).T - [c["failure_rate"] for c in cs]),
                    fmt="o-", capsize=3, label=f"measured, ε = {eps}")
        ax.axhline(eps, ls="--", lw=0.8)
    ax.set_xscale("log")
    ax.legend()
    return plotting.save(fig, path)
