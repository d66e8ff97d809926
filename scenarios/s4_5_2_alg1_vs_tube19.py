"""E10 — §4.5.2: Algorithm 1 (N = 3) vs the ellipsoidal ROA of [19] (Fig. 4.2, Table 4.2).

Text: Algorithm 1's ROA ≈ 30% larger; lower online and offline times than [19].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.seeds import stream

from . import _lpv

SUMMARY = "§4.5.2: Algorithm 1 vs the ellipsoidal ROA of [19] on P-2.54 (Fig. 4.2, Table 4.2)"
EXTRAS = ("sdp",)  # checked before the run starts (casadi_rmpc._optional.check_extras)
CLAIMS = (
    Claim("roa_larger_than_tube19", "Fig. 4.2: Algorithm 1's ROA is larger than the ROA of [19]", "roa_ratio_vs_tube19", "at_least", 1.0),
    Claim("roa_ratio_vs_tube19", "Fig. 4.2: about 30% larger (1.30x, within 10%)", "roa_ratio_vs_tube19", "within", 1.30, tol=0.1),
)
N = 3


def run(fast: bool, seed: int, out: Path) -> dict:
    prob, alg, solvers, offline = _lpv.alg1(N)
    hull = _lpv.direction_hull(alg.declarations[-1], _lpv.n_directions(fast))
    ell, rec = _lpv.tube19_ellipsoid(fast)
    rng = stream(seed)
    xs = np.vstack([hull.vertices * 0.98, rng.dirichlet(np.ones(len(hull.vertices)), 20 if fast else 150) @ hull.vertices])
    times = _lpv.online_times(solvers, xs)
    figs = [_lpv.roa_figure([("Algorithm 1, N = 3", [hull])], out / "roa.png",
                            "Fig. 4.2 (§4.5.2): approximate ROA vs the ROA of [19]", ell, "ROA of [19] (ellipsoid)")]
    return {
        "problem": prob.source, "N": N, "fast": fast,
        "roa_volume": {"alg1": hull.volume(), "tube19": ell.area},
        "roa_ratio_vs_tube19": hull.volume() / ell.area,
        "roa_containment_vs_tube19": _lpv.share_inside([ell], [hull], prob.X),
        "online_time_s": {"alg1": times, "tube19_single_lmi_s": rec["single_lmi_time_s"]},
        "offline_time_s": {**alg.offline_time_s, "declarations_total": offline,
                           "tube19_alpha_search": rec["search_time_s"]},
        "tube19": rec,
        "text": {"roa_ratio_vs_tube19": 1.30, "table_4_2_s": {"alg1_online": [0.0019, 0.0058, 0.0111],
                                                               "alg1_offline": [0.0, 0.0279, 0.0687],
                                                               "tube19_online": 0.03, "tube19_offline": 53.08}},
        "choices": {**_lpv.CHOICES, **alg.info, "fast_mode": "16 directions, 12 values of α" if fast else None},
        "figures": figs,
    }
