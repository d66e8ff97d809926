"""E04 — Example 2.4 (Fig. 2.5): the ellipsoidal ROA of [71] vs the terminal set of [19] on P-2.54.

[71]: the SDP (2.44) at x_t = [5, 4] and at 100 sampled states (footnote 3: the figure shows one of
the largest); W = ∅ for [71]. [19]: its LMI ellipsoidal terminal set (Remark 2.7).
Text: the terminal set of [19] is about 2x the ROA of [71].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.formulations.problems import p2_54
from casadi_rmpc.sets import grid_points, union_area
from casadi_rmpc.solvers.lmi import KothareLMI

from . import _lpv

SUMMARY = "Example 2.4: ellipsoidal ROA of [71] vs the terminal set of [19] on P-2.54 (Fig. 2.5)"
EXTRAS = ("sdp",)  # checked before the run starts (casadi_rmpc._optional.check_extras)
CLAIMS = (
    Claim("ratio_tube19_vs_lmi71", "Fig. 2.5: the terminal set of [19] is about 2x the ROA of [71] at x_t = [5, 4] (within 10%)", "ratio_tube19_vs_lmi71_at_5_4", "within", 2.0, tol=0.1),
)
X_MAX, U_MAX = 8.0, 4.0  # the largest 2-norm balls inside X and U (2.43)


def run(fast: bool, seed: int, out: Path) -> dict:
    prob = p2_54()
    lmi = KothareLMI(prob.system, Q=prob.Q, R=prob.R, x_max=X_MAX, u_max=U_MAX)
    status, u, ell_54, t54 = lmi.solve([5.0, 4.0])
    samples = grid_points(prob.X, 4 if fast else 10)
    best, times, feasible = None, [], 0
    for x in samples:
        st, _, ell, t = lmi.solve(x)
        times.append(t)
        if ell is not None:
            feasible += 1
            if best is None or ell.area > best.area:
                best = ell
    e19, rec = _lpv.tube19_ellipsoid(fast)
    fig, ax = plotting.new_axes("Fig. 2.5 (Example 2.4): ellipsoidal ROA of [71] and the ROA of [19]")
    prob.X.plot(ax, fill=False, color="grey", ls=":", label="X")
    for e, lab in ((ell_54, "[71] at x_t = [5, 4]"), (best, "[71], largest of the samples"), (e19, "[19] terminal set")):
        if e is not None:
            B = e.boundary()
            ax.plot(B[:, 0], B[:, 1], label=lab)
    ax.legend(fontsize=8)
    figs = [plotting.save(fig, out / "ellipsoids.png")]
    # independent check: every drawn ellipse lies in X (its support in X's facet normals <= b)
    inside = {lab: bool(np.all(e.support(prob.X.A) <= prob.X.b + 1e-6))
              for e, lab in ((ell_54, "lmi71_at_5_4"), (best, "lmi71_largest_sample"), (e19, "tube19")) if e is not None}
    a54 = ell_54.area if ell_54 is not None else None
    return {
        "problem": prob.source, "fast": fast,
        "roa_volume": {"lmi71_at_5_4": a54, "lmi71_largest_sample": best.area if best else None, "tube19": e19.area},
        "ratio_tube19_vs_lmi71_at_5_4": e19.area / a54 if a54 else None,
        "ratio_tube19_vs_lmi71_largest": e19.area / best.area if best else None,
        "lmi71": {"status_at_5_4": status, "u_at_5_4": None if u is None else np.asarray(u).tolist(),
                  "gamma_at_5_4": ell_54.info["gamma"] if ell_54 else None, "samples": len(samples),
                  "feasible_samples": feasible, **lmi.info},
        "online_time_s": {"lmi71": _lpv.summary(times), "tube19_single_lmi_s": rec["single_lmi_time_s"]},
        "offline_time_s": {"tube19_alpha_search": rec["search_time_s"]},
        "tube19": rec,
        "ellipses_inside_X": inside,
        # (2.44b) bounds the successor states, not E itself: E may extend beyond X, and only E ∩ X
        # holds admissible initial states (area on a 400 x 400 grid of X)
        "roa_volume_within_X": {"lmi71_at_5_4": union_area([ell_54], prob.X) if ell_54 is not None else None,
                                "tube19": union_area([e19], prob.X)},
        "text": {"ratio_tube19_vs_lmi71": 2.0},
        "choices": {"x_max": X_MAX, "u_max": U_MAX, "Q_s": "10 I (from (2.54))", "R": 2,
                    "vertex_pairing": "all 16 joint vertices (P_A x P_B)",
                    "samples": "uniform grid of X (the text: 100 sampled states, distribution unspecified)",
                    "fast_mode": "4x4 sample grid, 12 values of α" if fast else None},
        "ratio_range": _ratio_range(prob, e19, fast),
        "figures": figs,
    }


def _ratio_range(prob, e19, fast: bool) -> dict:
    """Issue 18: which open choice drives the [19]/[71] ratio. For every combination of the 2-norm
    bound x_max (the ball inscribed in X, 8, or circumscribing it, 8√2), the weights (Q_s, R) and
    the vertex pairing (all 16 joint vertices, or the 4 pairs (ΔA_i, ΔB_i)), the largest [71]
    ellipse over the sampled states and the ratio area([19]) / area([71])."""
    from casadi_rmpc.systems import LPVSystem

    s = prob.system
    paired = LPVSystem.affine(s.nominal.A, s.nominal.B, s.delta_A, s.delta_B, np.eye(len(s.delta_A)))
    systems = {"16 joint vertices": s, "4 pairs (ΔA_i, ΔB_i)": paired}
    weights = {"Q_s = 10 I, R = 2": (prob.Q, prob.R), "Q_s = I, R = 1": (np.eye(2), np.eye(1)),
               "Q_s = I, R = 0.01": (np.eye(2), 0.01 * np.eye(1))}
    x_maxes = {"8 (inscribed)": X_MAX, "8√2 (circumscribed)": X_MAX * np.sqrt(2)}
    if fast:
        weights = dict(list(weights.items())[:1])
    samples = grid_points(prob.X, 3 if fast else 8)
    rows = []
    for (pl, sysv), (wl, (Q, R)), (xl, xm) in ((a, b, c) for a in systems.items() for b in weights.items()
                                               for c in x_maxes.items()):
        lmi = KothareLMI(sysv, Q=Q, R=R, x_max=xm, u_max=U_MAX)
        areas = [e.area for e in (lmi.solve(x)[2] for x in samples) if e is not None]
        best = max(areas) if areas else None
        rows.append({"vertex_pairing": pl, "weights": wl, "x_max": xl, "lmi71_largest_area": best,
                     "ratio_tube19_vs_lmi71": e19.area / best if best else None})
    ratios = [r["ratio_tube19_vs_lmi71"] for r in rows if r["ratio_tube19_vs_lmi71"] is not None]
    near_text = [r for r in rows if r["ratio_tube19_vs_lmi71"] is not None and 1.8 <= r["ratio_tube19_vs_lmi71"] <= 2.2]
    return {"cases": rows, "min": min(ratios) if ratios else None, "max": max(ratios) if ratios else None,
            "samples_per_case": len(samples), "text": 2.0,
            "cases_within_10pct_of_text": near_text,
            "note": "the [19] terminal set is held fixed; only the [71] side's open choices vary"}
