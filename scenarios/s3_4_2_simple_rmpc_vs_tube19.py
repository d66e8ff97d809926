"""E07 — §3.4.2: Chapter 3's robust MPC (N = 5) vs the polytopic tube MPC of [19] (Fig. 3.2, Table 3.2).

By Remark 2.7 the ROA of [19] on P-2.54 is its LMI ellipsoidal terminal set (α log-search).
Text: ours ≈ 28% larger; [19]'s online time is one LMI (0.03 s), its offline time 53.08 s.
"""

from __future__ import annotations

from pathlib import Path

from casadi_rmpc.experiments.claims import Claim

from . import _lpv

SUMMARY = "§3.4.2: Ch. 3 robust MPC vs the ellipsoidal ROA of [19] on P-2.54 (Fig. 3.2, Table 3.2)"
EXTRAS = ("sdp",)  # checked before the run starts (casadi_rmpc._optional.check_extras)
CLAIMS = (
    Claim("roa_larger_than_tube19", "Fig. 3.2: the approximate ROA is larger than the ROA of [19]", "roa_ratio_vs_tube19", "at_least", 1.0),
    Claim("roa_ratio_vs_tube19", "Fig. 3.2: about 28% larger (1.28x, within 10%)", "roa_ratio_vs_tube19", "within", 1.28, tol=0.1),
)
N = 5


def run(fast: bool, seed: int, out: Path) -> dict:
    prob, bank, solvers, offline = _lpv.ch3(N)
    polys = [_lpv.direction_hull(d, _lpv.n_directions(fast)) for d in bank.declarations]
    ours = _lpv.union_area(polys, prob.X)
    ell, rec = _lpv.tube19_ellipsoid(fast)
    xs = _lpv.starts_from(polys, 30 if fast else 200, scale=0.98)
    times = _lpv.online_times(solvers, xs)
    figs = [_lpv.roa_figure([("Proposed robust MPC (Ch. 3), N = 5", polys)], out / "roa.png",
                            "Fig. 3.2 (§3.4.2): approximate ROA vs the ROA of [19]", ell, "ROA of [19] (ellipsoid)")]
    return {
        "problem": prob.source, "N": N, "fast": fast,
        "roa_volume": {"proposed_ch3": ours, "tube19": ell.area},
        "roa_ratio_vs_tube19": ours / ell.area,
        "roa_containment_vs_tube19": _lpv.share_inside([ell], polys, prob.X),  # of the ellipse, in ours
        "online_time_s": {"proposed_ch3": times, "tube19_single_lmi_s": rec["single_lmi_time_s"]},
        "offline_time_s": {"proposed_terminal_set_and_declarations": offline, "tube19_alpha_search": rec["search_time_s"]},
        "tube19": rec,
        "text": {"roa_ratio_vs_tube19": 1.28, "table_3_2_s": {"proposed_offline": 7.12, "tube19_online": 0.03,
                                                               "tube19_offline": 53.08}},
        "choices": {**_lpv.CHOICES, "tube19": "LMI ellipsoidal RPI set with linear feedback, S-procedure with "
                                               "contraction α, box constraints, max log det (see ellipsoidal.py)",
                    "fast_mode": "16 directions, 12 values of α" if fast else None},
        "figures": figs,
    }

