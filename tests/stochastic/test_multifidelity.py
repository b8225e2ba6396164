"""Control-variate (multi-fidelity) estimators on synthetic correlated data with known answers.

The expensive output is ``hi = u`` and the cheap one ``lo = u + noise`` on the same inputs:
the true mean and variance of ``hi`` are those of the law of ``u``. Coverage is counted over
R repetitions, with the binomial tolerance of tests/stochastic/test_estimators.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robustmbs.design import multifidelity_cost, robust_cost
from robustmbs.errors import InputError
from robustmbs.stochastic import (
    MultiFidelityEstimate,
    mean_estimate,
    multifidelity_mean,
    multifidelity_variance,
    variance_estimate,
)

R = 1500
TOL = 4.0 * math.sqrt(0.95 * 0.05 / R)  # 0.0225


def _pairs(rng, n, m, noise, size=()):
    u = rng.normal(1.0, 0.2, size=(n + m, *size))
    lo = u + noise * 0.2 * rng.standard_normal(u.shape)
    return u[:n], lo[:n], lo[n:]


def test_leave_one_out_estimator_is_the_closed_form():
    # Oracle: the estimator of the Notes written as a loop: beta_(-i) from the other n - 1
    # pairs by np.polyfit-free sums, then xbar - (m/N) mean_i beta_(-i) (y_i - zbar).
    rng = np.random.default_rng(0)
    x, y, z = _pairs(rng, 12, 30, 0.3)
    n, m = 12, 30
    terms = []
    for i in range(n):
        keep = np.arange(n) != i
        xi, yi = x[keep], y[keep]
        b = np.sum((xi - xi.mean()) * (yi - yi.mean())) / np.sum((yi - yi.mean()) ** 2)
        terms.append(b * (y[i] - z.mean()))
    e = multifidelity_mean(x, y, z)
    assert e.value == pytest.approx(x.mean() - m / (n + m) * np.mean(terms), rel=1e-13)
    b = np.sum((x - x.mean()) * (y - y.mean())) / np.sum((y - y.mean()) ** 2)
    assert e.coefficient == pytest.approx(b, rel=1e-13)
    assert e.correlation == pytest.approx(np.corrcoef(x, y)[0, 1], rel=1e-12)
    assert isinstance(e, MultiFidelityEstimate) and (e.n, e.m) == (12, 30)


def test_without_extra_samples_it_is_the_plain_estimate():
    rng = np.random.default_rng(1)
    x, y, _ = _pairs(rng, 16, 0, 0.1)
    for mf, plain in ((multifidelity_mean(x, y), mean_estimate(x)),
                      (multifidelity_variance(x, y), variance_estimate(x))):
        assert (mf.value, mf.stderr, mf.ci_low, mf.ci_high) == (
            plain.value, plain.stderr, plain.ci_low, plain.ci_high)
        assert mf.variance_reduction == 1.0 and mf.n_equivalent == 16.0 and mf.m == 0


def test_identical_fidelities_give_the_mean_of_all_samples():
    # lo == hi: beta = 1 (leave-one-out too), the estimate is the mean of all N cheap
    # samples and its standard error is theirs, sqrt(s_N^2 / N), up to the O(1/n) residual
    # term, which is 0 here: exact to rounding.
    rng = np.random.default_rng(2)
    u = rng.normal(1.0, 0.2, size=80)
    e = multifidelity_mean(u[:16], u[:16], u[16:])
    assert e.value == pytest.approx(u.mean(), rel=1e-13)
    assert e.stderr == pytest.approx(u.std(ddof=1) / math.sqrt(80), rel=1e-12)
    assert e.n_equivalent == pytest.approx(16 * (u[:16].var(ddof=1) / 16) / (u.var(ddof=1) / 80), rel=1e-10)


def test_unbiased_even_for_a_skewed_nonlinear_pair():
    # lo = exp(u) is a nonlinear, skewed cheap model of hi = u + u^2 (u standard normal),
    # n = 8 small so that an estimated-coefficient bias O(1/n) would show. The mean over
    # 20 000 repetitions must be within 4 of its standard errors of E hi = 1.
    rng = np.random.default_rng(3)
    reps, n, m = 20_000, 8, 40
    u = rng.standard_normal((n + m, reps))
    hi, lo = u[:n] + u[:n] ** 2, np.exp(u)
    e = multifidelity_mean(hi, lo[:n], lo[n:])
    vals = np.asarray(e.value)
    assert abs(vals.mean() - 1.0) < 4 * vals.std() / math.sqrt(reps)
    # the same check on the plug-in estimator (beta from all n pairs) shows that the test
    # can see a bias of that order: it is outside 4 standard errors
    dx, dy = hi - hi.mean(0), lo[:n] - lo[:n].mean(0)
    beta = (dx * dy).sum(0) / (dy * dy).sum(0)
    plug = hi.mean(0) - beta * (m / (n + m)) * (lo[:n].mean(0) - lo[n:].mean(0))
    assert abs(plug.mean() - 1.0) > 4 * plug.std() / math.sqrt(reps)


@pytest.mark.parametrize(("n", "m", "noise"), [(16, 200, 0.05), (16, 50, 0.3)])
def test_mean_interval_covers_and_reduces_variance(n, m, noise):
    # Known answer E hi = 1. Coverage within the binomial tolerance of 0.95 (seen
    # 0.945-0.955); variance reduction near its asymptote 1 / (1 - (m/N) rho^2) (seen
    # median 10.8 and 3.0 of 12.5 and 3.3) and above half of it.
    rng = np.random.default_rng(n + m)
    x, y, z = _pairs(rng, n, m, noise, size=(R,))
    e = multifidelity_mean(x, y, z)
    assert abs(np.mean((e.ci_low <= 1.0) & (1.0 <= e.ci_high)) - 0.95) < TOL
    rho2 = 1.0 / (1.0 + noise**2)
    vrf = 1.0 / (1.0 - m / (n + m) * rho2)
    assert 0.5 * vrf < np.median(e.variance_reduction) < 1.2 * vrf
    np.testing.assert_allclose(e.n_equivalent, n * e.variance_reduction)


def test_variance_interval_covers_with_a_close_cheap_model():
    # Known answer Var hi = 0.04; a cheap model within 1 % (the frequency path's case):
    # seen 0.944 over repetitions, variance reduction about 11.
    rng = np.random.default_rng(5)
    x, y, z = _pairs(rng, 16, 200, 0.01, size=(R,))
    e = multifidelity_variance(x, y, z)
    assert abs(np.mean((e.ci_low <= 0.04) & (0.04 <= e.ci_high)) - 0.95) < TOL
    assert np.median(e.variance_reduction) > 5


@pytest.mark.parametrize("n", [8, 16])
def test_variance_interval_covers_with_a_cheap_model_that_misses_much_of_the_spread(n):
    # hi = lo + 1.5 sd e (rho about 0.55), as the time path's record noise beside the frequency
    # path's exact PSD, at the study's time-sample counts: Var hi = 3.25 * 0.04. The delta-method
    # interval covered 0.81 (n = 8) and 0.87 (n = 16). Calibrated on Bonett's interval of the
    # expensive samples, about 0.935 at both (0.92-0.95 over five seeds; bench_coverage.py:
    # 0.934 and 0.938 at n = 16 and 50 over 4000 replications): a little under the nominal
    # level with a coefficient from so few pairs, so asserted above 0.935 less the binomial
    # tolerance. Its median variance reduction is near 1 (the cheap model cannot sharpen a
    # spread it does not see).
    rng = np.random.default_rng(40 + n)
    u = rng.normal(1.0, 0.2, size=(n + 192, R))
    hi = u[:n] + 1.5 * 0.2 * rng.standard_normal((n, R))
    e = multifidelity_variance(hi, u[:n], u[n:])
    cover = np.mean((e.ci_low <= 0.13) & (0.13 <= e.ci_high))
    assert cover > 0.935 - TOL, cover
    assert 0.7 < np.median(e.variance_reduction) < 1.3
    # the standard error describes the estimate's spread over the replications (seen: its root
    # mean square 0.93 and 1.05 times the standard deviation of the estimates at n = 16 and 8)
    ratio = np.sqrt(np.mean(e.stderr**2)) / np.std(e.value)
    assert 0.8 < ratio < 1.25, ratio


def test_variance_without_a_usable_control_variate_is_the_plain_estimate():
    # V <= 0 (a coefficient from very few pairs far off: V -/+ z se then covered the truth a
    # quarter of the time) and a constant cheap output (beta = 0, where r > 1 only widened the
    # plain interval) give the plain estimate and interval, with no reduction claimed
    rng = np.random.default_rng(9)
    u = rng.normal(1.0, 0.2, size=(4 + 200, R))
    hi = u[:4] + 1.5 * 0.2 * rng.standard_normal((4, R))
    e = multifidelity_variance(hi, u[:4], u[4:])
    s2 = hi.var(axis=0, ddof=1)
    fell_back = e.value == s2
    assert 0.02 < fell_back.mean() < 0.3  # about a tenth of the runs at n = 4
    assert np.all(e.value > 0)
    np.testing.assert_array_equal(e.ci_low[fell_back], e.plain.ci_low[fell_back])
    np.testing.assert_array_equal(e.ci_high[fell_back], e.plain.ci_high[fell_back])
    np.testing.assert_array_equal(e.variance_reduction[fell_back], 1.0)
    flat = multifidelity_variance(hi[:, 0], np.full(4, 2.0), np.full(50, 2.0))
    plain = variance_estimate(hi[:, 0])
    assert (flat.value, flat.ci_low, flat.ci_high, flat.variance_reduction) == \
        (plain.value, plain.ci_low, plain.ci_high, 1.0)


def test_cost_uses_Y_as_its_own_control_variate_and_drops_failed_rows():
    rng = np.random.default_rng(6)
    G = rng.normal(0.8, 0.07, size=(116, 2))
    lo = G * (1.0 + 0.005 * rng.standard_normal(G.shape))
    hi = G[:16].copy()
    hi[3, 0] = np.nan
    extra = lo[16:].copy()
    extra[0, 1] = np.inf
    c = multifidelity_cost(hi, lo[:16], extra, [0.0, 0.0])
    keep = np.arange(16) != 3
    ref = multifidelity_mean(np.sum(hi[keep] ** 2, 1), np.sum(lo[:16][keep] ** 2, 1),
                             np.sum(extra[1:] ** 2, 1))
    assert (c.D.value, c.D.stderr) == (ref.value, ref.stderr)
    assert (c.n_failed, c.m_failed, c.D.n, c.D.m) == (1, 1, 15, 99)
    plain = robust_cost(hi, [0.0, 0.0])
    assert c.D.plain.value == pytest.approx(plain.value, rel=1e-13)
    assert c.D.plain.stderr == pytest.approx(plain.stderr, rel=1e-13)
    assert c.mean_G.value.shape == (2,) and c.var_G.value.shape == (2,)
    assert c.D.variance_reduction > 3


def test_cost_with_no_further_low_fidelity_rows_is_the_paired_estimate():
    # a study whose time-domain samples are all its table's samples passes an empty extra
    rng = np.random.default_rng(7)
    G = rng.normal(0.8, 0.07, size=(16, 2))
    lo = G * (1.0 + 0.005 * rng.standard_normal(G.shape))
    empty = multifidelity_cost(G, lo, np.empty((0, 2)), [0.0, 0.0])
    none = multifidelity_cost(G, lo, None, [0.0, 0.0])
    assert (empty.D.value, empty.D.stderr, empty.D.m) == (none.D.value, none.D.stderr, 0)
    np.testing.assert_array_equal(empty.mean_G.value, none.mean_G.value)


def test_bad_inputs_are_refused():
    x = np.ones(8)
    with pytest.raises(InputError, match=r"`lo` must have the shape of `hi`.*\(7,\) and \(8,\)"):
        multifidelity_mean(x, np.ones(7))
    with pytest.raises(InputError, match=r"`hi` must hold at least 4 samples"):
        multifidelity_mean(np.ones(3), np.ones(3))
    with pytest.raises(InputError, match=r"`lo_extra` must have shape"):
        multifidelity_variance(np.ones((8, 2)), np.ones((8, 2)), np.ones((5, 3)))
    with pytest.raises(InputError, match=r"`confidence`"):
        multifidelity_mean(x, x, x, confidence=1.0)
    with pytest.raises(InputError, match=r"`G_lo` must have the shape of `G_hi`"):
        multifidelity_cost(np.ones((8, 2)), np.ones((8, 1)), None, [0.0, 0.0])
    with pytest.raises(InputError, match=r"`G_lo_extra` must have 2 columns"):
        multifidelity_cost(np.ones((8, 2)), np.ones((8, 2)), np.ones((3, 1)), [0.0, 0.0])
