"""Central symmetry of {x : A x <= b}: a set with P = -P answers half of its LPs for free.

With X, U and W symmetric about the origin (boxes, norms balls: the usual case) every set the
library builds from them is symmetric too: the maximal (robust) invariant sets, the tubes, the
tightened sets. Then h_P(-d) = h_P(d), and a row a'x <= c is redundant iff -a'x <= c is, so a batch
of support functions or redundancy tests needs an LP for one direction of each pair only (the
maximizer of -d is minus that of d). Pairs are matched bitwise (the rows a generation builds as
-a M are exact negatives), never to a tolerance, so that the shortcut is exact.
"""

from __future__ import annotations

import numpy as np


def rows_up_to_sign(D: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(reps, idx, sign): D[i] = sign[i] * D[reps[idx[i]]], the first of each row and its exact
    negative chosen as the representative (-0.0 and 0.0 are the same entry). Equal rows share one too."""
    D = np.asarray(D, float)
    first: dict[bytes, int] = {}
    reps: list[int] = []
    idx, sign = np.empty(len(D), int), np.ones(len(D))
    for i, row in enumerate(D):
        key = (row + 0.0).tobytes()
        neg = (-row + 0.0).tobytes()
        if key in first:
            idx[i] = first[key]
        elif neg in first:
            idx[i], sign[i] = first[neg], -1.0
        else:
            first[key] = idx[i] = len(reps)
            reps.append(i)
    return np.asarray(reps, int), idx, sign


def twins(A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """For a centrally symmetric {A x <= b} (every row's exact negative present with the same
    offset), the index of each row's twin; None otherwise (or when a row is its own negative, a
    zero row)."""
    A, b = np.asarray(A, float), np.asarray(b, float)
    where: dict[bytes, int] = {}
    for i, row in enumerate(A):
        where.setdefault((row + 0.0).tobytes() + np.float64(b[i]).tobytes(), i)
    out = np.empty(len(A), int)
    for i, row in enumerate(A):
        j = where.get((-row + 0.0).tobytes() + np.float64(b[i]).tobytes())
        if j is None or j == i:
            return None
        out[i] = j
    return out if np.array_equal(out[out], np.arange(len(A))) else None  # a pairing (duplicates break it)
