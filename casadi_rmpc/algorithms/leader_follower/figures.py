"""Figures of Ch. 10 (Figs. 10.3-10.5): one trial drawn in the plane, with the strategies' labels."""

from __future__ import annotations

import numpy as np

from ...systems.rod import RodParameters, follower_state
from .robots import S_TAR

__all__ = ["LABELS", "draw_trial"]

LABELS = {"no_learning": "Strategy 1: no environment learning", "no_switching": "Strategy 2: no role switching",
          "algorithm7": "Strategy 3: Algorithm 7"}


def draw_trial(ax, trial: dict, layout, title: str) -> None:
    """Rod snapshots (yellow), leader (red) and follower (blue) dots, the leader's own obstacle
    points (red x), inferred critical points (blue x), the target (red star)."""
    import matplotlib.patches as mpatches

    p = RodParameters()
    for a, b, c, e in layout.boxes:
        ax.add_patch(mpatches.Rectangle((a, c), b - a, e - c, color="0.6"))
    S = np.array(trial["states"])
    lead_initial = np.array(trial["leader_is_initial"], bool)
    for k in range(0, len(S), 3):
        lead = np.array([S[k, 0], S[k, 2]])
        fol = follower_state(S[k], p)[[0, 2]]
        first, second = (lead, fol) if lead_initial[k] else (fol, lead)
        ax.plot([lead[0], fol[0]], [lead[1], fol[1]], "-y", lw=1)
        ax.plot(*first, "or", ms=3)
        ax.plot(*second, "ob", ms=3)
    pts = np.array(trial["leader_points"]).reshape(-1, 2)
    if len(pts):
        ax.plot(pts[:, 0], pts[:, 1], "xr", ms=2)
    inf = np.array(trial["inferred_points"]).reshape(-1, 2)
    if len(inf):
        ax.plot(inf[:, 0], inf[:, 1], "xb", ms=4)
    ax.plot(S_TAR[0], S_TAR[2], "*r", ms=12)
    ax.set_xlim(2.5, 8.5)
    ax.set_ylim(3.5, 8.5)
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]", fontsize=8)
    ax.set_ylabel("Y [m]", fontsize=8)
    from matplotlib.lines import Line2D

    ax.legend(handles=[mpatches.Patch(color="0.6", label="obstacle"), Line2D([], [], color="y", label="rod (every 3rd step)"),
                       Line2D([], [], ls="", marker="o", color="r", ms=3, label="initial leader"),
                       Line2D([], [], ls="", marker="o", color="b", ms=3, label="initial follower"),
                       Line2D([], [], ls="", marker="x", color="r", ms=3, label="leader's obstacle points"),
                       Line2D([], [], ls="", marker="x", color="b", ms=4, label="inferred critical points"),
                       Line2D([], [], ls="", marker="*", color="r", ms=8, label="target S_tar")],
              fontsize=6, loc="lower right")
    ax.set_title(f"{title}\n{trial['outcome']} after {trial['steps']} steps, {len(trial['switches'])} switches",
                 fontsize=8)

