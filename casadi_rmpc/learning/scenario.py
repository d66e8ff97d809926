"""The bounding box of samples as a distribution-free set estimate (the scenario approach).

Fig. 9.2 builds the catch's initial-error set E_tr as the bounding box of the relative positions
after m calibration swing-ups. How likely a new swing-up lands outside that box is a property of
m alone: the box is the solution of the convex scenario program "smallest box containing the m
samples" with 2d decision variables (a lower and an upper bound per coordinate), so for any
distribution of i.i.d. samples (Campi & Garatti, SIAM J. Optim. 19(3), 2008, Theorem 1)

    P^m{ P(x ∉ B_m) > ε } <= Σ_{i < 2d} C(m, i) ε^i (1 - ε)^{m - i},      E[P(x ∉ B_m)] <= 2d / (m + 1).

``box_sample_count(ε, β, d)`` is the smallest m whose box misses at most ε of the distribution
with confidence 1 - β (m = 1001 for ε = β = 1 %, d = 2).
"""

from __future__ import annotations

from scipy.stats import binom

from .._validate import as_matrix, as_positive_int, as_probability
from ..errors import InvalidArgumentError
from ..sets import Box

__all__ = ["sample_box", "box_violation_tail", "box_sample_count"]


def sample_box(samples) -> Box:
    """The bounding box of the rows of ``samples`` (m x d)."""
    X = as_matrix(samples, "samples")
    if X.shape[0] == 0:
        raise InvalidArgumentError("sample_box needs at least one sample")
    return Box(X.min(axis=0), X.max(axis=0))


def box_violation_tail(m: int, epsilon: float, dim: int) -> float:
    """An upper bound on the probability (over the m samples) that their bounding box misses more
    than ``epsilon`` of the distribution, for any distribution in ``dim`` coordinates."""
    m, dim = as_positive_int(m, "m"), as_positive_int(dim, "dim")
    epsilon = as_probability(epsilon, "epsilon")
    return float(binom.cdf(2 * dim - 1, m, epsilon)) if m >= 2 * dim else 1.0


def box_sample_count(epsilon: float, beta: float, dim: int) -> int:
    """The smallest m with ``box_violation_tail(m, epsilon, dim) <= beta``: the bounding box of m
    samples then misses at most ``epsilon`` of the distribution with confidence 1 - ``beta``."""
    epsilon, beta = as_probability(epsilon, "epsilon"), as_probability(beta, "beta")
    dim = as_positive_int(dim, "dim")
    lo, hi = 2 * dim, 2 * dim
    while box_violation_tail(hi, epsilon, dim) > beta:  # the tail falls with m: bracket, then bisect
        lo, hi = hi, 2 * hi
    while lo < hi:
        mid = (lo + hi) // 2
        if box_violation_tail(mid, epsilon, dim) <= beta:
            hi = mid
        else:
            lo = mid + 1
    return int(hi)
