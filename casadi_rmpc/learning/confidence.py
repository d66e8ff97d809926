"""Confidence supports of disturbance distributions (Definition 7.4, Lemma 7.1, Proposition 7.1).

For independent coordinates (Assumption 7.3) with a parametric family per coordinate, a
(1 - α/d)-confidence region for each coordinate's parameter gives, by the union bound of Lemma 7.1,
a (1 - α)-confidence support Ŵ = Ŵ_1 × ... × Ŵ_d, and P(w ∉ Ŵ) <= α (Proposition 7.1).

Families are pluggable: any object with ``name`` and ``support_interval(samples_1d, alpha_q, rng)``
returning (lower, upper).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_matrix, as_positive_int, as_probability
from ..errors import InvalidArgumentError
from ..sets import Box, Polytope

__all__ = ["SymmetricUniform", "Uniform", "TruncatedNormal", "confidence_support", "convex_hull_support",
           "author_support", "FAMILIES"]


@dataclass(frozen=True)
class SymmetricUniform:
    """Unif(-θ, θ): the exact interval Θ̂ = [w̄, w̄ / α_q^{1/n}] of §7.4.5, support (7.22)."""

    name: str = "uniform"
    min_samples: int = 1

    def support_interval(self, z: np.ndarray, alpha_q: float, rng=None) -> tuple[float, float]:
        """(lo, hi) of the (1 - alpha_q)-confidence support of this family from samples z."""
        wbar = float(np.max(np.abs(z)))
        theta_hi = wbar / alpha_q ** (1.0 / len(z))
        return -theta_hi, theta_hi


@dataclass(frozen=True)
class Uniform:
    """Unif(a, b) with unknown a < b (Remark 7.8), by an exact pivot.

    With n samples, range R = max - min and R / (b - a) ~ Beta(n - 1, 2), whose CDF is
    F(c) = n c^{n-1} - (n-1) c^n. Choosing c with F(c) = α_q gives P(b - a <= R / c) = 1 - α_q, and
    on that event [a, b] ⊆ [max - R/c, min + R/c]: an exact (1 - α_q)-confidence support.
    """

    name: str = "uniform_ab"
    min_samples: int = 2

    def support_interval(self, z: np.ndarray, alpha_q: float, rng=None) -> tuple[float, float]:
        """(lo, hi) of the (1 - alpha_q)-confidence support of this family from samples z."""
        n = len(z)
        lo, hi = float(np.min(z)), float(np.max(z))
        R = hi - lo
        F = lambda c: n * c ** (n - 1) - (n - 1) * c ** n  # noqa: E731
        a, b = 0.0, 1.0
        for _ in range(80):  # bisection; F is increasing on [0, 1]
            m = 0.5 * (a + b)
            a, b = (m, b) if F(m) < alpha_q else (a, m)
        c = 0.5 * (a + b)
        return hi - R / c, lo + R / c


@dataclass(frozen=True)
class TruncatedNormal:
    """N_trunc(μ, σ², k): percentile-bootstrap (1 - α_q/2) intervals of μ and σ, support (7.23)
    [μ_min - k σ_max, μ_max + k σ_max]. ``resamples`` = 1000 as in §7.5 (approximate, as the text
    says: the bootstrap interval is asymptotic).

    σ is the parameter of the family (the parent normal's), not the standard deviation of the
    truncated law, which is smaller by the factor sqrt(1 - 2kφ(k)/(2Φ(k) - 1)) (0.9866 for k = 3).
    The sample standard deviation is divided by that factor; without it (7.23) would converge to
    [μ - 2.96σ, μ + 2.96σ] and miss the true support with probability -> 1 as samples grow.
    """

    k: float = 3.0
    resamples: int = 1000
    name: str = "truncated_normal"
    min_samples: int = 2

    @property
    def std_factor(self) -> float:
        from scipy.stats import norm

        k = self.k
        return float(np.sqrt(1 - 2 * k * norm.pdf(k) / (2 * norm.cdf(k) - 1)))

    def support_interval(self, z: np.ndarray, alpha_q: float, rng=None) -> tuple[float, float]:
        """(lo, hi) of the (1 - alpha_q)-confidence support of this family from samples z."""
        rng = np.random.default_rng(rng)
        idx = rng.integers(0, len(z), size=(self.resamples, len(z)))
        boot = z[idx]
        mu, sd = boot.mean(axis=1), boot.std(axis=1, ddof=1) / self.std_factor
        a = alpha_q / 2  # split between μ and σ (union bound), each a two-sided interval
        mu_lo, mu_hi = np.quantile(mu, [a / 2, 1 - a / 2])
        sd_hi = np.quantile(sd, 1 - a / 2)
        return float(mu_lo - self.k * sd_hi), float(mu_hi + self.k * sd_hi)


FAMILIES = {"uniform": SymmetricUniform(), "uniform_ab": Uniform(), "truncated_normal": TruncatedNormal()}


def _samples(samples, family) -> np.ndarray:
    Z = as_matrix(samples, "samples")
    if Z.shape[0] < family.min_samples:
        raise InvalidArgumentError(f"samples: {family.name} needs at least {family.min_samples} samples; "
                                   f"got {Z.shape[0]}")
    return Z


def confidence_support(samples, alpha: float, family="uniform", rng=None) -> Polytope:
    """A (1 - α)-confidence support box from i.i.d. samples (rows) with independent coordinates.

    α is split as α/d over the d coordinates (Lemma 7.1). Raises InvalidArgumentError for α
    outside (0, 1), too few samples or an unknown family, NonFiniteError for NaN samples.
    """
    alpha = as_probability(alpha, "alpha")
    if isinstance(family, str):
        if family not in FAMILIES:
            raise InvalidArgumentError(f"family {family!r} unknown; valid: {sorted(FAMILIES)}")
        family = FAMILIES[family]
    Z = _samples(samples, family)
    d = Z.shape[1]
    rng = np.random.default_rng(rng)
    bounds = [family.support_interval(Z[:, q], alpha / d, rng) for q in range(d)]
    lo, hi = np.array(bounds).T
    return Box(lo, hi)


def convex_hull_support(samples) -> Polytope:
    """C^hull(w^{1:j-1}): the baseline support estimate of §7.5 (the hull of the samples)."""
    Z = as_matrix(samples, "samples")
    as_positive_int(Z.shape[0], "number of samples")
    return Polytope.from_vertices(Z)


def author_support(samples, record=None, conf: float = 0.9975, k: float = 3.08, bootstraps: int = 1000,
                   rng=None) -> Polytope:
    """The noise support V̂(n) of the author's public catch code (``v_constructGauss`` in
    MPC-Berkeley/kendama, controls/LRC.py), a named alternative to the Ch. 7 estimate (7.23):

    * the data are the first n - 2 ``samples`` plus, per coordinate, the largest and the smallest
      value of the whole noise ``record`` (the author's 20 000 samples; default the samples
      themselves). **Caveat**: with a record, the estimate uses data beyond the n samples;
    * ``bootstraps`` resamples of the data give the (1 - conf)/2 and 1 - (1 - conf)/2 quantiles
      of the per-coordinate mean, [μ_lo, μ_hi], and the upper quantile σ_hi of the std;
    * V̂ = the data's bounding box ∪ [μ_lo - k σ_hi, μ_hi + k σ_hi] per coordinate (k = 3.08).

    The text's conf = 0.9975 is the author's default (its comment calls it a 95 % support); the
    author's loop that lowers conf while the catch design is infeasible is left out (the design
    here reports infeasibility instead)."""
    conf = as_probability(conf, "conf")
    Z = as_matrix(samples, "samples")
    if Z.shape[0] < 3:
        raise InvalidArgumentError(f"samples: the author's support needs at least 3 samples; got {Z.shape[0]}")
    R = Z if record is None else as_matrix(record, "record", cols=Z.shape[1])
    data = np.vstack([Z[:-2], R.max(axis=0), R.min(axis=0)])
    rng = np.random.default_rng(rng)
    idx = rng.integers(0, len(data), size=(as_positive_int(bootstraps, "bootstraps"), len(data)))
    boot = data[idx]  # (bootstraps, n, d)
    means, stds = boot.mean(axis=1), boot.std(axis=1)
    q_lo, q_hi = (1.0 - conf) / 2.0, 1.0 - (1.0 - conf) / 2.0
    mu_lo, mu_hi = np.quantile(means, q_lo, axis=0), np.quantile(means, q_hi, axis=0)
    sd_hi = np.quantile(stds, q_hi, axis=0)
    lo = np.minimum(data.min(axis=0), mu_lo - k * sd_hi)
    hi = np.maximum(data.max(axis=0), mu_hi + k * sd_hi)
    return Box(lo, hi)
