"""Confidence supports (Ch. 7): coverage, bad input, and the E17 counterexample."""

import numpy as np
import pytest
from scipy.stats import binom, truncnorm

from casadi_rmpc.errors import InvalidArgumentError, NonFiniteError
from casadi_rmpc.learning import confidence_support, convex_hull_support
from casadi_rmpc.scenarios import s7_4_1_support_scaling_counterexample as e17

REPEATS = 400


def binomial_upper(alpha, n, level=1e-3):
    """A failure count above this is a < 0.1% event if the true failure rate were alpha."""
    return binom.ppf(1 - level, n, alpha)


def covers(W, lo, hi):
    V = W.vertices
    return bool(np.all(V.min(axis=0) <= lo + 1e-12) and np.all(V.max(axis=0) >= hi - 1e-12))


CASES = [  # family, sampler, true support, samples per learning (bootstrap needs more: it is approximate)
    ("uniform", lambda rng, n: rng.uniform(-3, 3, (n, 2)), (-3, 3), 10),
    ("uniform_ab", lambda rng, n: rng.uniform(-1, 2, (n, 2)), (-1, 2), 10),
    ("truncated_normal", lambda rng, n: truncnorm.rvs(-3, 3, size=(n, 2), random_state=rng), (-3, 3), 80),
]


@pytest.mark.parametrize("family,draw,support,n", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("alpha", [0.05, 0.3])
def test_confidence_support_failure_rate_within_binomial_margin(family, draw, support, n, alpha):
    """F9: the share of learned supports that miss the true support is <= α (binomial margin, p = 1e-3)."""
    rng = np.random.default_rng(2024)
    fails = sum(not covers(confidence_support(draw(rng, n), alpha, family, rng), *support) for _ in range(REPEATS))
    assert fails <= binomial_upper(alpha, REPEATS), (family, alpha, fails)


def test_uniform_support_is_the_analytic_interval():
    z = np.array([[0.5, -1.0], [-2.0, 0.25]])
    W = confidence_support(z, 0.1, "uniform")
    r = np.array([2.0, 1.0]) / (0.05 ** (1 / 2))  # (7.22): w̄ / (α/d)^{1/n}
    np.testing.assert_allclose(W.vertices.max(axis=0), r)


def test_held_out_samples_fall_outside_with_probability_at_most_alpha():
    """Proposition 7.1: P(w ∉ Ŵ) <= α for a fresh sample."""
    rng = np.random.default_rng(7)
    alpha, outside, total = 0.2, 0, 0
    for _ in range(300):
        W = confidence_support(rng.uniform(-3, 3, (5, 2)), alpha, "uniform", rng)
        held = rng.uniform(-3, 3, (20, 2))
        outside += int(np.sum(~W.contains(held)))
        total += 20
    assert outside <= binomial_upper(alpha, total)


def test_convex_hull_baseline():
    H = convex_hull_support([[0, 0], [1, 0], [0, 1], [0.2, 0.2]])
    assert H.volume() == pytest.approx(0.5)


@pytest.mark.parametrize("alpha", [0.0, 1.0, -0.1, 1.5, "0.1"])
def test_bad_alpha(alpha):
    with pytest.raises(InvalidArgumentError, match="alpha"):
        confidence_support(np.ones((5, 2)), alpha)


def test_bad_samples():
    with pytest.raises(InvalidArgumentError, match="samples"):
        confidence_support(np.ones((1, 2)), 0.1, "truncated_normal")
    with pytest.raises(NonFiniteError, match="samples"):
        confidence_support([[np.nan, 0.0], [1.0, 1.0]], 0.1)
    with pytest.raises(InvalidArgumentError, match="family"):
        confidence_support(np.ones((3, 2)), 0.1, "cauchy")


def test_e17_scalings():
    """E17: 1.5 x C_hull suffices for p1, 6 x C_hull is needed for p2 (α = 0.1)."""
    assert e17.minimal_scaling(e17.DENSITIES["p1"], 1.0, 0.1) == pytest.approx(1.5, abs=1e-9)
    assert e17.minimal_scaling(e17.DENSITIES["p2"], 1.0, 0.1) == pytest.approx(6.0, abs=1e-9)


def test_author_support_contains_the_record_and_shrinks_with_n():
    """The author's V̂(n) (kendama's v_constructGauss): the record's extremes are inside it, so is
    every sample of the record; it is about 1.7x the true support at n = 50 and approaches it by
    n = 2000 (the mechanism of Fig. 9.4 in the author's code)."""
    from scipy.stats import truncnorm

    from casadi_rmpc.errors import InvalidArgumentError
    from casadi_rmpc.learning import author_support

    sigma = 0.05 / 3
    record = truncnorm.rvs(-3, 3, scale=sigma, size=(20000, 2), random_state=np.random.default_rng(0))
    widths = {}
    for n in (50, 2000):
        V = author_support(record[:n], record, rng=1)
        assert np.all(V.contains(record, tol=1e-15))
        lo, hi = V.bounds()
        widths[n] = (hi - lo) / (6 * sigma)
    assert np.all(widths[50] > 1.4) and np.all(widths[2000] < 1.15) and np.all(widths[2000] >= 1.0)
    with pytest.raises(InvalidArgumentError, match="3 samples"):
        author_support(record[:2])
    with pytest.raises(InvalidArgumentError):
        author_support(record[:50], conf=1.5)


def test_box_sample_count_is_the_smallest_count_with_the_scenario_bound():
    """Fig. 9.2's calibration count: the smallest m with Σ_{i<2d} C(m,i) ε^i (1-ε)^{m-i} <= β."""
    from casadi_rmpc.learning import box_sample_count, box_violation_tail

    m = box_sample_count(0.01, 0.01, 2)
    assert m == 1001
    assert box_violation_tail(m, 0.01, 2) <= 0.01 < box_violation_tail(m - 1, 0.01, 2)
    assert box_violation_tail(m, 0.01, 2) == pytest.approx(binom.cdf(3, m, 0.01))
    assert box_sample_count(0.1, 0.2, 1) < box_sample_count(0.1, 0.2, 3)  # more coordinates, more samples


def test_sample_box_misses_at_most_epsilon_with_confidence_one_minus_beta():
    """The scenario guarantee, checked independently: boxes of m uniform samples on [0, 1]², whose
    missed mass is exactly 1 - the box's area; the share of boxes missing more than ε is <= β
    (binomial margin, p = 1e-3), and the mean missed mass is <= 2d / (m + 1) (within 3 standard
    errors of the mean: the bound is on the expectation; here it is 1 - (1 - 2/(m+1))², just below)."""
    from casadi_rmpc.learning import box_sample_count, sample_box

    eps, beta, d = 0.1, 0.2, 2
    m = box_sample_count(eps, beta, d)
    rng = np.random.default_rng(92)
    missed = []
    for _ in range(REPEATS):
        lo, hi = sample_box(rng.uniform(0, 1, (m, d))).bounds()
        missed.append(1 - np.prod(hi - lo))
    missed = np.array(missed)
    assert np.sum(missed > eps) <= binomial_upper(beta, REPEATS)
    assert missed.mean() <= 2 * d / (m + 1) + 3 * missed.std() / np.sqrt(REPEATS)


@pytest.mark.parametrize("call", [lambda f: f.box_sample_count(0.0, 0.1, 2), lambda f: f.box_sample_count(0.1, 1.0, 2),
                                  lambda f: f.box_sample_count(0.1, 0.1, 0), lambda f: f.box_violation_tail(0, 0.1, 2),
                                  lambda f: f.sample_box(np.zeros((0, 2)))])
def test_scenario_bad_input(call):
    import casadi_rmpc.learning as f

    with pytest.raises(InvalidArgumentError):
        call(f)
