"""Estimators with confidence intervals: exact values, coverage, standard errors, bad input.

Coverage tests repeat an experiment R times (the repetitions are the trailing axis, so one
vectorised call does them all) and count how often the interval holds the true value. That
count is Binomial(R, p); the tolerance is 4 of its standard deviations,
sqrt(0.95 * 0.05 / R), so a correct estimator fails about once in 15 000 runs, and a wrong
one (say a normal quantile where Student's is due) fails every time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import stats

from robustmbs.errors import InputError
from robustmbs.stochastic import (
    Estimate,
    convergence_curve,
    covariance_estimate,
    mean_estimate,
    pdf_estimate,
    precision_reached,
    quantile_estimate,
    relative_half_width,
    variance_estimate,
)

R = 4000
BINOMIAL_4SIGMA = 4.0 * math.sqrt(0.95 * 0.05 / R)  # 0.0138


def coverage(est: Estimate, truth: float | np.ndarray) -> float:
    return float(np.mean((est.ci_low <= truth) & (truth <= est.ci_high)))


def test_mean_value_and_stderr_are_the_textbook_formulas():
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, size=(50, 2, 3))
    e = mean_estimate(x, confidence=0.9)
    np.testing.assert_allclose(e.value, x.mean(axis=0), rtol=1e-14)
    np.testing.assert_allclose(e.stderr, x.std(axis=0, ddof=1) / math.sqrt(50), rtol=1e-14)
    half = stats.t.ppf(0.95, 49) * e.stderr
    np.testing.assert_allclose(e.ci_high - e.value, half, rtol=1e-12)
    assert e.value.shape == (2, 3) and e.n == 50 and e.confidence == 0.9
    scalar = mean_estimate([1.0, 2.0, 4.0])
    assert isinstance(scalar.value, float) and scalar.value == pytest.approx(7 / 3)


def test_mean_ci_covers_the_true_mean_95_percent_of_the_time():
    # Uniform(0, 1), n = 30: the CLT regime; true mean 0.5. Seen: 0.948.
    x = np.random.default_rng(1).uniform(size=(30, R))
    assert abs(coverage(mean_estimate(x), 0.5) - 0.95) < BINOMIAL_4SIGMA


def test_mean_ci_uses_student_t_for_small_n():
    # Normal, n = 5: Student's interval is exact (seen 0.949); a normal quantile would
    # cover only about 0.88, far outside the tolerance.
    x = np.random.default_rng(2).standard_normal(size=(5, R))
    assert abs(coverage(mean_estimate(x), 0.0) - 0.95) < BINOMIAL_4SIGMA


@pytest.mark.parametrize(
    ("law", "truth"),
    [("normal", 1.0), ("uniform", 1.0 / 12.0)],
)
def test_variance_ci_covers_the_true_variance(law, truth):
    # n = 400: the asymptotic (normal) interval is fair for these light-tailed laws
    # (seen 0.949 and 0.955).
    rng = np.random.default_rng(3)
    x = rng.standard_normal(size=(400, R)) if law == "normal" else rng.uniform(size=(400, R))
    assert abs(coverage(variance_estimate(x), truth) - 0.95) < BINOMIAL_4SIGMA


def test_variance_stderr_matches_normal_theory():
    # For a normal law Var(s^2) = 2 sigma^4 / (n - 1). With n = 1e5 the plug-in fourth
    # moment has a relative error of about 1 %, so 4 % is a 4-sigma bound.
    n = 100_000
    x = np.random.default_rng(4).normal(0.0, 3.0, size=n)
    e = variance_estimate(x)
    assert e.stderr == pytest.approx(9.0 * math.sqrt(2.0 / (n - 1)), rel=0.04)
    assert e.value == pytest.approx(9.0, abs=4 * e.stderr)


def test_variance_interval_is_positive_and_longer_above():
    # The log-scale interval is asymmetric like the law of s^2; one outlier (a huge fourth
    # moment) widens it but cannot push the lower bound below 0 (the former symmetric
    # interval clipped at 0 here).
    e = variance_estimate([0.0] * 10 + [10.0])
    assert 0.0 < e.ci_low < e.value < e.ci_high
    assert e.ci_high - e.value > e.value - e.ci_low


def _bonett_oracle(x, confidence=0.95):
    # Bonett (2006), eqs. (1)-(3), written out for one sample with scipy's trimmed mean
    # (which cuts int(p n) values at each end, the rule of the paper).
    n = len(x)
    z = stats.norm.ppf(0.5 + confidence / 2)
    m = stats.trim_mean(x, 1.0 / (2.0 * math.sqrt(n - 4)))
    s2 = np.var(x, ddof=1)
    kurt = n * np.sum((x - m) ** 4) / np.sum((x - np.mean(x)) ** 2) ** 2
    c = n / (n - z)
    half = z * c * math.sqrt((kurt - (n - 3) / n) / (n - 1))
    se = s2 * math.sqrt((kurt - (n - 3) / (n - 1)) / n)
    return se, c * s2 * math.exp(-half), c * s2 * math.exp(half)


@pytest.mark.parametrize("n", [5, 6, 7, 8, 9, 10, 16, 50])
def test_variance_interval_and_stderr_are_bonetts_closed_form(n):
    # Reference: the closed form of the Notes evaluated term by term on one sample
    # (exact to rounding, rtol 1e-12), on skewed data where the trimmed mean matters.
    x = np.random.default_rng(n).gamma(2.0, size=n)
    e = variance_estimate(x, 0.9)
    se, lo, hi = _bonett_oracle(x, 0.9)
    assert e.value == pytest.approx(np.var(x, ddof=1), rel=1e-13)
    assert (e.stderr, e.ci_low, e.ci_high) == pytest.approx((se, lo, hi), rel=1e-12)


@pytest.mark.parametrize("n", [6, 8, 10])
def test_variance_interval_on_two_point_data_has_a_closed_form(n):
    # x = -1, +1 in equal numbers: s^2 = n / (n - 1), trimmed mean 0, kurtosis estimate 1.
    # Then stderr = s^2 sqrt((1 - (n-3)/(n-1)) / n) = s^2 sqrt(2 / (n (n-1))) and the
    # interval is c s^2 exp(-/+ z c sqrt(3 / (n (n-1)))), c = n / (n - z).
    x = np.array([-1.0, 1.0] * (n // 2))
    e = variance_estimate(x)
    s2, z = n / (n - 1), stats.norm.ppf(0.975)
    c = n / (n - z)
    half = z * c * math.sqrt(3.0 / (n * (n - 1)))
    assert e.stderr == pytest.approx(s2 * math.sqrt(2.0 / (n * (n - 1))), rel=1e-13)
    assert (e.ci_low, e.ci_high) == pytest.approx((c * s2 * math.exp(-half), c * s2 * math.exp(half)), rel=1e-13)


@pytest.mark.parametrize("n", [5, 6, 7, 8, 9, 10])
def test_chi2_variance_is_the_exact_normal_theory_interval(n):
    # Normal theory: (n-1) s^2 / sigma^2 ~ chi^2_{n-1}; Var(s^2) = 2 sigma^4 / (n - 1), so
    # stderr = s^2 sqrt(2 / (n - 1)) exactly. Its coverage is exact (4 binomial sigma).
    x = np.random.default_rng(20 + n).normal(0.0, 2.0, size=(n, R))
    e = variance_estimate(x, method="chi2")
    s2 = x.var(axis=0, ddof=1)
    np.testing.assert_allclose(e.stderr, s2 * math.sqrt(2.0 / (n - 1)), rtol=1e-13)
    np.testing.assert_allclose(e.ci_low, (n - 1) * s2 / stats.chi2.ppf(0.975, n - 1), rtol=1e-13)
    np.testing.assert_allclose(e.ci_high, (n - 1) * s2 / stats.chi2.ppf(0.025, n - 1), rtol=1e-13)
    assert abs(coverage(e, 4.0) - 0.95) < BINOMIAL_4SIGMA


@pytest.mark.parametrize("n", [5, 6, 7, 8, 9, 10])
def test_bonett_variance_against_the_chi2_reference_at_small_n(n):
    # What Bonett's method implies against the exact chi-square interval on normal samples
    # at n = 5..10: with the normal kurtosis 3 in its formula, its bounds would be the
    # chi-square ones times the closed-form factors r_hi > 1 and r_lo < 1 below (its small
    # sample factor c = n / (n - z) widens it: r_hi = 2.68 at n = 5, 1.28 at n = 10). Its
    # kurtosis estimate is low on average for normal samples, so its median bounds lie
    # between the exact ones and those (seen: 2.35 of 2.68 at n = 5, 1.13 of 1.28 at n = 10).
    # It is therefore conservative there (seen 0.96-0.99), never below the exact level by
    # more than the binomial tolerance.
    x = np.random.default_rng(40 + n).normal(0.0, 2.0, size=(n, R))
    b = variance_estimate(x)
    ref = variance_estimate(x, method="chi2")
    z = stats.norm.ppf(0.975)
    c = n / (n - z)
    half = z * c * math.sqrt((3.0 - (n - 3) / n) / (n - 1))
    r_hi = c * math.exp(half) * stats.chi2.ppf(0.025, n - 1) / (n - 1)
    r_lo = c * math.exp(-half) * stats.chi2.ppf(0.975, n - 1) / (n - 1)
    assert 1.0 < np.median(b.ci_high / ref.ci_high) < r_hi
    assert r_lo < np.median(b.ci_low / ref.ci_low) < 1.0
    assert 0.95 - BINOMIAL_4SIGMA < coverage(b, 4.0) < 0.998


@pytest.mark.parametrize(("law", "n"), [("normal", 16), ("normal", 50), ("gamma16", 16)])
def test_bonett_variance_holds_its_level_for_near_normal_samples(law, n):
    # The bar: nominal within 1.5 points for near-normal samples at n >= 16. The
    # former symmetric interval covered 0.83 at n = 16 (normal) and fails this by far.
    rng = np.random.default_rng(60 + n)
    x = rng.standard_normal((n, R)) if law == "normal" else rng.gamma(16.0, size=(n, R))
    truth = 1.0 if law == "normal" else 16.0
    assert abs(coverage(variance_estimate(x), truth) - 0.95) < 0.015


def test_hall_mean_interval_is_the_inverse_of_halls_transformation():
    # Reference: Hall's g(t) = t + a t^2 + a^2 t^3 / 3 + a / 2 inverted numerically (brentq)
    # at the Student quantiles; the closed-form inverse must agree to 1e-10 relative.
    from scipy.optimize import brentq

    x = np.random.default_rng(70).exponential(size=16)
    e = mean_estimate(x, 0.9, method="hall")
    n, m, s = 16, x.mean(), x.std(ddof=1)
    se = s / math.sqrt(n)
    a = (np.mean((x - m) ** 3) / s**3) / (3 * math.sqrt(n))

    def g(t):
        return t + a * t * t + a * a * t**3 / 3 + a / 2

    q = stats.t.ppf(0.95, n - 1)
    lo = m - se * brentq(lambda t: g(t) - q, -50, 50, xtol=1e-14)
    hi = m - se * brentq(lambda t: g(t) + q, -50, 50, xtol=1e-14)
    assert e.stderr == pytest.approx(se, rel=1e-13)
    assert (e.ci_low, e.ci_high) == pytest.approx((lo, hi), rel=1e-10)
    sym = mean_estimate(np.array([-1.0, 0.0, 1.0, -2.0, 2.0]), method="hall")
    t = mean_estimate(np.array([-1.0, 0.0, 1.0, -2.0, 2.0]))
    assert (sym.ci_low, sym.ci_high) == pytest.approx((t.ci_low, t.ci_high), rel=1e-12)


def test_hall_mean_interval_corrects_the_t_intervals_undercoverage_under_skew():
    # Exponential(1) samples, n = 16: Student's t covers about 0.92 (misses above), Hall's
    # 0.94-0.95. The t figure is asserted to be outside the 1.5-point band, so that the
    # test shows the correction, not the law's mildness.
    x = np.random.default_rng(71).exponential(size=(16, R))
    cov_t = coverage(mean_estimate(x), 1.0)
    cov_h = coverage(mean_estimate(x, method="hall"), 1.0)
    assert cov_t < 0.935 and abs(cov_h - 0.95) < 0.015


def test_covariance_diagonal_is_the_variance_estimate_and_matrix_symmetric():
    x = np.random.default_rng(5).standard_normal(size=(200, 2, 2))
    c = covariance_estimate(x)
    v = variance_estimate(x.reshape(200, 4))
    assert c.value.shape == (4, 4)
    np.testing.assert_allclose(c.value, np.cov(x.reshape(200, 4), rowvar=False), rtol=1e-12)
    np.testing.assert_allclose(np.diag(c.value), v.value, rtol=1e-12)
    np.testing.assert_allclose(np.diag(c.stderr), v.stderr, rtol=1e-12)
    np.testing.assert_allclose(np.diag(c.ci_low), v.ci_low, rtol=1e-12)
    np.testing.assert_array_equal(c.stderr, c.stderr.T)


def test_covariance_ci_covers_a_known_correlation():
    # Bivariate standard normal with correlation 0.6: Var(s_12) ~ (1 + rho^2) / n. Seen:
    # coverage 0.947 and stderr within 1 % of theory (tolerance 4 % for its sampling error).
    rho, n, reps = 0.6, 300, 1000
    z = np.random.default_rng(6).standard_normal(size=(reps, n, 2))
    x = np.stack([z[..., 0], rho * z[..., 0] + math.sqrt(1 - rho**2) * z[..., 1]], axis=-1)
    ests = [covariance_estimate(x[r]) for r in range(reps)]
    hits = np.mean([e.ci_low[0, 1] <= rho <= e.ci_high[0, 1] for e in ests])
    tol = 4.0 * math.sqrt(0.95 * 0.05 / reps)
    assert abs(hits - 0.95) < tol
    se = np.mean([e.stderr[0, 1] for e in ests])
    assert se == pytest.approx(math.sqrt((1 + rho**2) / n), rel=0.04)


def test_quantile_interval_is_made_of_order_statistics():
    e = quantile_estimate(np.arange(1.0, 101.0)[::-1], 0.5)
    # Binomial(100, 1/2): 2.5 % quantile 40, 97.5 % quantile 60, so ranks 40 and 61.
    assert (e.value, e.ci_low, e.ci_high) == (50.5, 40.0, 61.0)
    assert e.stderr == pytest.approx(21.0 / (2 * stats.norm.ppf(0.975)))


def test_quantile_interval_covers_at_least_its_level():
    # Exponential(1), true quantiles -log(1 - q). The interval is conservative by
    # construction (coverage >= 0.95, seen 0.955-0.967 at these n), so only the low side
    # has the binomial tolerance.
    q = np.array([0.5, 0.9])
    x = np.random.default_rng(7).exponential(size=(400, R))
    e = quantile_estimate(x, q)
    assert e.value.shape == (2, R)
    truth = -np.log1p(-q)[:, None]
    hit = np.mean((e.ci_low <= truth) & (truth <= e.ci_high), axis=1)
    assert np.all(hit > 0.95 - BINOMIAL_4SIGMA) and np.all(hit < 0.99)


def test_quantile_interval_is_unbounded_when_n_is_too_small():
    e = quantile_estimate([3.0, 1.0, 2.0], 0.5)
    assert e.value == 2.0 and e.ci_low == -np.inf and e.ci_high == np.inf


def test_pdf_value_is_gaussian_kde():
    x = np.random.default_rng(8).gamma(3.0, size=500)
    grid = np.linspace(0.0, 10.0, 41)
    e = pdf_estimate(x, grid)
    np.testing.assert_allclose(e.value, stats.gaussian_kde(x)(grid), rtol=1e-10, atol=1e-15)
    assert np.all(e.ci_low >= 0.0) and np.all(e.ci_low <= e.value) and e.n == 500


def test_pdf_stderr_matches_the_spread_over_repetitions():
    # 400 repetitions of n = 400 normal samples: the empirical standard deviation of the
    # estimate at y has a relative sampling error of 1/sqrt(2 * 400) = 3.5 %, so 15 % is
    # about 4 sigma. Seen: ratios 0.96 and 1.04.
    rng = np.random.default_rng(9)
    runs = [pdf_estimate(rng.standard_normal(400), [0.0, 1.5]) for _ in range(400)]
    values = np.array([r.value for r in runs])
    stderrs = np.array([r.stderr for r in runs])
    np.testing.assert_allclose(stderrs.mean(axis=0) / values.std(axis=0), 1.0, atol=0.15)


def test_convergence_curve_ends_at_the_full_estimate():
    x = np.random.default_rng(10).uniform(size=(1000, 2))
    cc = convergence_curve(x, 5)
    assert cc.n.tolist() == [10, 32, 100, 316, 1000] and cc.value.shape == (5, 2)
    full = mean_estimate(x)
    np.testing.assert_array_equal(cc.value[-1], full.value)
    np.testing.assert_array_equal(cc.ci_high[-1], full.ci_high)
    first = mean_estimate(x[:10])
    np.testing.assert_array_equal(cc.stderr[0], first.stderr)
    vc = convergence_curve(x[:, 0], 3, stat="variance", n_min=2)
    assert vc.n.tolist() == [2, 45, 1000] and vc.stat == "variance"
    assert vc.value[-1] == variance_estimate(x[:, 0]).value


def test_relative_stderr_conventions():
    assert Estimate(2.0, 0.5, 1.0, 3.0, 10, 0.95).rel_stderr == 0.25
    assert Estimate(0.0, 0.0, 0.0, 0.0, 10, 0.95).rel_stderr == 0.0
    assert Estimate(0.0, 0.1, -0.2, 0.2, 10, 0.95).rel_stderr == np.inf
    vec = Estimate(np.array([-4.0, 1.0]), np.array([1.0, 1.0]), 0.0, 0.0, 3, 0.95)
    np.testing.assert_array_equal(vec.rel_stderr, [0.25, 1.0])


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.integers(2, 40), elements=st.floats(-1e6, 1e6)))
def test_mean_interval_brackets_the_mean_and_ignores_order(x):
    e = mean_estimate(x)
    assert e.ci_low <= e.value <= e.ci_high
    assert mean_estimate(x[::-1]).value == pytest.approx(e.value, rel=1e-12, abs=1e-9)


def test_unknown_methods_are_refused():
    with pytest.raises(InputError, match=r"`method` must be one of \['t', 'hall'\], got 'z'"):
        mean_estimate([1.0, 2.0, 3.0], method="z")  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"`method` must be one of \['bonett', 'chi2'\]"):
        variance_estimate([1.0, 2.0, 3.0], method="normal")  # type: ignore[arg-type]


@pytest.mark.parametrize("fn", [mean_estimate, variance_estimate, covariance_estimate])
@pytest.mark.parametrize("confidence", [0.0, 1.0, 1.5, float("nan"), "high"])
def test_confidence_outside_the_open_unit_interval_is_refused(fn, confidence):
    with pytest.raises(InputError, match=r"`confidence` must be .*got"):
        fn([1.0, 2.0, 3.0], confidence)


def test_bad_samples_are_refused():
    with pytest.raises(InputError, match=r"`x` must hold at least 2 samples.*\(1,\)"):
        mean_estimate([1.0])
    with pytest.raises(InputError, match=r"`x` must be finite"):
        variance_estimate([1.0, np.nan, 2.0])
    with pytest.raises(InputError, match=r"`x` must hold at least 2"):
        mean_estimate(3.0)


def test_bad_quantile_pdf_and_curve_arguments_are_refused():
    x = np.arange(10.0)
    for q in (0.0, 1.0, -0.1, [0.5, 1.2], "median", [[0.5]]):
        with pytest.raises(InputError, match=r"`q` must be a probability in \(0, 1\).*got"):
            quantile_estimate(x, q)
    with pytest.raises(InputError, match=r"`x` must be 1-D.*\(5, 2\)"):
        pdf_estimate(np.ones((5, 2)), [0.0])
    with pytest.raises(InputError, match=r"`x` must not have all samples equal.*2.0"):
        pdf_estimate([2.0, 2.0, 2.0], [0.0])
    with pytest.raises(InputError, match=r"`grid` must be 1-D"):
        pdf_estimate(x, np.zeros((2, 2)))
    with pytest.raises(InputError, match=r"`bw_method` must be .*got 'wide'"):
        pdf_estimate(x, [0.0], bw_method="wide")
    with pytest.raises(InputError, match=r"`n_points` must be an integer >= 2, got 1"):
        convergence_curve(x, 1)
    with pytest.raises(InputError, match=r"`stat` must be one of \['mean', 'variance'\]"):
        convergence_curve(x, stat="median")


def test_relative_half_width_and_the_stopping_rule_on_any_estimator():
    from robustmbs.design import robust_cost

    e = Estimate(np.array([2.0, 0.0, 1.0]), 0.0, np.array([1.5, 0.0, 0.5]),
                 np.array([2.7, 0.0, 1.5]), 10, 0.95)
    np.testing.assert_allclose(relative_half_width(e), [0.3, 0.0, 0.5])
    assert not precision_reached(e, 0.4) and precision_reached(e, 0.5)
    # The variance's asymmetric interval: its own width, not z * stderr.
    x = np.random.default_rng(12).normal(5.0, 1.0, size=(200, 1))
    v = variance_estimate(x[:, 0])
    assert relative_half_width(v) == pytest.approx((v.ci_high - v.ci_low) / (2 * v.value), rel=1e-14)
    c = robust_cost(x, [0.0])
    assert relative_half_width(c) == pytest.approx((c.ci_high - c.ci_low) / (2 * c.value), rel=1e-14)
    assert precision_reached(c, 0.06) and not precision_reached(v, 0.06)
    nan = robust_cost(np.array([[1.0]]), [0.0])
    assert not precision_reached(nan, 10.0)
    with pytest.raises(InputError, match=r"`target` must be > 0"):
        precision_reached(e, 0.0)
    with pytest.raises(InputError, match=r"`estimate` must have value, ci_low and ci_high"):
        relative_half_width(1.0)
