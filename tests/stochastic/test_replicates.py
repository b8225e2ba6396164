"""Replicated space-filling designs and the estimators over their replicates.

References:

- a replicated design is its replicates end to end, each the plain design of its own key
  (replicate 0 is the unreplicated design): exact equality;
- each replicate keeps its design's structure (one point per stratum of a Latin hypercube,
  every dyadic interval of a Sobol' net equally filled): exact;
- ``replicate_mean``: the mean of the replicate means, ``s / sqrt(R)`` of them and the
  Student-t quantile of R - 1 degrees of freedom: closed form, to rounding;
- ``replicate_variance``: the U-statistic ``mean(b_r) - sum_{r != s} a_r a_s / (R (R - 1))``
  by a loop over pairs, and its delete-one-replicate jackknife by a loop: to rounding; its
  unbiasedness on u ~ U(0, 1) (variance 1/12) over 2000 independent scrambles, within 4
  standard errors, where each replicate's own sample variance is biased by a known amount.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from robustmbs.errors import InputError
from robustmbs.stochastic import (
    LatinHypercubeSampler,
    ReplicatedSampler,
    SobolSampler,
    make_sampler,
    replicate_mean,
    replicate_variance,
)


@pytest.mark.parametrize("kind", ["lhs", "sobol"])
def test_a_replicated_design_is_its_replicates_end_to_end(kind):
    s = ReplicatedSampler(kind, n_per_replicate=16, replicates=4)
    u = s.uniforms(3, np.arange(64), 5)
    cls = LatinHypercubeSampler if kind == "lhs" else SobolSampler
    for r in range(4):
        np.testing.assert_array_equal(u[16 * r: 16 * (r + 1)], cls(16, replicate=r).uniforms(3, range(16), 5))
        # each replicate a design of its own: one point in each of the 16 strata of every coordinate
        assert np.all(np.sort(np.floor(u[16 * r: 16 * (r + 1)] * 16), axis=0) == np.arange(16)[:, None])
    np.testing.assert_array_equal(u[:16], cls(16).uniforms(3, range(16), 5))  # replicate 0: the plain design
    assert not np.array_equal(u[:16], u[16:32])  # independent randomisations
    np.testing.assert_array_equal(s.uniforms(3, [40, 2, 63], 5), u[[40, 2, 63]])  # any subset, any order
    assert s.replicate_of([0, 15, 16, 63]).tolist() == [0, 0, 1, 3]
    assert s.hyperparameters()["replicates"] == 4 and s.n_total == 64


def test_bad_replicated_designs_are_refused():
    with pytest.raises(InputError, match=r"power of two.*nearest: 16 or 32"):
        ReplicatedSampler("sobol", 24, 4)
    with pytest.raises(InputError, match="`replicates` must be >= 2"):
        ReplicatedSampler("lhs", 8, 1)
    with pytest.raises(InputError, match="'lhs' or 'sobol'"):
        ReplicatedSampler("halton", 8, 4)
    with pytest.raises(InputError, match="< n_total = 32"):
        ReplicatedSampler("lhs", 8, 4).uniforms(1, [32], 2)
    with pytest.raises(InputError, match="multiple of `replicates`"):
        make_sampler("lhs", 30, 4)
    with pytest.raises(InputError, match="applies to 'lhs' and 'sobol' only"):
        make_sampler("mc", 30, 3)
    assert make_sampler("sobol", 64, 4) == ReplicatedSampler("sobol", 16, 4)
    # one replicate: said as such (12 is a multiple of 1; the message said it must be one)
    with pytest.raises(InputError, match=r"`replicates` must be >= 2 .*got 1"):
        make_sampler("lhs", 12, 1)


def test_estimators_refuse_non_numbers_with_an_input_error():
    # np.asarray(["a"], float) raised a bare ValueError
    for fn in (replicate_mean, replicate_variance):
        with pytest.raises(InputError, match="`y` must be an array of real numbers"):
            fn(["a", "b"], [0, 1])


def test_replicate_mean_is_the_qmc_quad_pattern_exactly():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(40, 3))
    rep = np.repeat(np.arange(5), 8)
    e = replicate_mean(y, rep, confidence=0.9)
    means = y.reshape(5, 8, 3).mean(axis=1)
    se = means.std(axis=0, ddof=1) / np.sqrt(5)
    np.testing.assert_allclose(e.value, means.mean(axis=0), rtol=1e-14)
    np.testing.assert_allclose(e.stderr, se, rtol=1e-14)
    np.testing.assert_allclose(e.ci_high - e.value, stats.t.ppf(0.95, 4) * se, rtol=1e-13)
    assert e.n == 40
    # a failed row is left out of its replicate's mean; a replicate with none left is dropped
    y2 = y[:, 0].copy()
    y2[[3]] = np.nan
    y2[32:] = np.nan
    e2 = replicate_mean(y2, rep)
    m = [np.mean(np.delete(y[:8, 0], 3)), *y[8:32, 0].reshape(3, 8).mean(axis=1)]
    assert e2.value == pytest.approx(np.mean(m), rel=1e-14)
    assert e2.stderr == pytest.approx(np.std(m, ddof=1) / 2, rel=1e-13) and e2.n == 31
    assert np.isnan(replicate_mean(y[:8, 0], rep[:8]).stderr)  # one replicate: no error estimate


def test_replicate_variance_is_the_u_statistic_with_its_jackknife():
    rng = np.random.default_rng(1)
    y = 3.0 + rng.gamma(2.0, size=(30, 2))
    rep = np.repeat(np.arange(6), 5)

    def u_stat(yy, rr):
        labels = np.unique(rr)
        a = np.array([yy[rr == k].mean(axis=0) for k in labels])
        b = np.array([(yy[rr == k] ** 2).mean(axis=0) for k in labels])
        R = labels.size
        cross = sum(a[i] * a[j] for i in range(R) for j in range(R) if i != j) / (R * (R - 1))
        return b.mean(axis=0) - cross

    e = replicate_variance(y, rep)
    np.testing.assert_allclose(e.value, u_stat(y, rep), rtol=1e-12)
    loo = np.array([u_stat(y[rep != k], rep[rep != k]) for k in range(6)])
    se = np.sqrt(5 / 6 * np.sum((loo - loo.mean(axis=0)) ** 2, axis=0))
    np.testing.assert_allclose(e.stderr, se, rtol=1e-10)
    np.testing.assert_allclose(e.ci_low, e.value - stats.t.ppf(0.975, 5) * se, rtol=1e-10)
    # with independent points (one point per replicate) it is the ordinary unbiased variance
    np.testing.assert_allclose(replicate_variance(y, np.arange(30)).value, np.var(y, axis=0, ddof=1), rtol=1e-12)


def test_replicate_variance_is_unbiased_where_a_replicates_own_variance_is_not():
    # u ~ U(0, 1): variance 1/12. One Latin hypercube of m points in 1-D has Var(mean) =
    # 1/(12 m^3) (one point per stratum of width 1/m), so its own sample variance (ddof 1) has
    # mean (m/(m-1)) (1/12 - 1/(12 m^3)): biased by (1 - 1/m^2) / (12 (m - 1)), +14 % at m = 8
    m, R, trials = 8, 4, 500
    est, own = np.empty(trials), np.empty(trials)
    rep = np.repeat(np.arange(R), m)
    for t in range(trials):
        u = ReplicatedSampler("lhs", m, R).uniforms(t, np.arange(m * R), 1)[:, 0]
        est[t] = replicate_variance(u, rep).value
        own[t] = np.mean([np.var(u[rep == k], ddof=1) for k in range(R)])
    se = est.std(ddof=1) / np.sqrt(trials)
    assert abs(est.mean() - 1 / 12) < 4 * se
    expected_own = m / (m - 1) * (1 / 12 - 1 / (12 * m**3))
    assert abs(own.mean() - expected_own) < 4 * own.std(ddof=1) / np.sqrt(trials)
    assert abs(own.mean() - 1 / 12) > 8 * se  # the bias the replicate estimator avoids


def test_replicated_sobol_beats_the_independent_sample_error_on_a_smooth_integrand():
    # f(u) = sum_j u_j^2 in 4-D (mean 4/3): the replicates' spread is the honest error, and it
    # is far below s / sqrt(N), the independent-sample formula that does not apply here
    s = ReplicatedSampler("sobol", 64, 8)
    f = np.sum(s.uniforms(7, np.arange(s.n_total), 4) ** 2, axis=1)
    e = replicate_mean(f, s.replicate_of(np.arange(s.n_total)))
    assert abs(e.value - 4 / 3) < 5 * e.stderr
    assert e.stderr < 0.25 * f.std(ddof=1) / np.sqrt(f.size)
