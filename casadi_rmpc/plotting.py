"""Matplotlib helpers: polytopes, ROA overlays, trajectories with constraint boxes."""

from __future__ import annotations

import numpy as np

from .errors import DimensionError

__all__ = ["plot_polytope", "new_axes", "save"]


def _ordered_2d(V: np.ndarray) -> np.ndarray:
    c = V.mean(axis=0)
    ang = np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0])
    return V[np.argsort(ang)]


def plot_polytope(P, ax=None, fill: bool = True, alpha: float = 0.35, label=None, **kwargs):
    """Draw a bounded 2-D polytope (filled) or a 1-D one (a segment); returns the axis."""
    import matplotlib.pyplot as plt

    ax = ax or plt.gca()
    if P.is_empty:
        return ax
    V = P.vertices
    if P.dim == 1:
        ax.plot([V.min(), V.max()], [0, 0], lw=4, label=label, **kwargs)
        return ax
    if P.dim != 2:
        raise DimensionError(f"plot_polytope draws 1-D and 2-D sets; this one has dimension {P.dim}")
    V = _ordered_2d(V)
    closed = np.vstack([V, V[:1]])
    line = ax.plot(closed[:, 0], closed[:, 1], label=label, **kwargs)[0]
    if fill and len(V) >= 3:
        ax.fill(V[:, 0], V[:, 1], alpha=alpha, color=line.get_color())
    return ax


def new_axes(title: str = "", xlabel: str = "$x_1$", ylabel: str = "$x_2$"):
    """A new (figure, axis) with title, axis labels and a light grid (Agg backend)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5))
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    return fig, ax


def save(fig, path) -> str:
    """Save a figure as PNG atomically (a temporary file renamed into place), close it, return the path."""
    import os
    from pathlib import Path

    import matplotlib.pyplot as plt

    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")  # written whole, then renamed
    fig.tight_layout()
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    os.replace(tmp, path)
    return str(path)
