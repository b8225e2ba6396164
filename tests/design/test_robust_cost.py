"""robust_cost and paired_difference against the toy's closed form and a loop oracle."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from robustmbs.design import CostEstimate, paired_difference, robust_cost
from robustmbs.errors import InputError
from robustmbs.stochastic import mean_estimate, variance_estimate

TARGET = np.array([1.0, 2.0])


def test_cost_matches_closed_form_within_its_ci(toy):
    # Reference: D(d) = ||d - g*||^2 + level^2 sum_j Var-coefficients (conftest docstring).
    # Tolerance: 4 estimated standard errors of the Monte Carlo mean of Y (CLT), at fixed
    # seed; same for mean and variance of G with their own standard errors.
    for d, level in [((1.0, 1.5), 1.0), ((0.4, 2.5), 0.5), ((2.0, 0.2), 2.0)]:
        c = robust_cost(toy.performance(np.array(d), level), TARGET)
        truth = toy.true_cost(d, TARGET, level)
        assert abs(c.value - truth) < 4 * c.stderr
        assert c.ci_low < c.value < c.ci_high
        assert np.all(np.abs(c.mean_G.value - np.array(d)) < 4 * c.mean_G.stderr)
        assert np.all(np.abs(c.var_G.value - toy.true_var(d, level)) < 4 * c.var_G.stderr)
        assert c.n == toy.N and c.n_failed == 0


def test_mean_and_variance_of_G_are_the_stochastic_layer_estimates():
    # Reference: robustmbs.stochastic.mean_estimate / variance_estimate on the valid rows,
    # the library's one definition of these estimators and their intervals. The design layer
    # vectorises them over designs and failure masks; the two must agree to rounding
    # (rtol 1e-12: the same sums in another order). A small, skewed sample (n = 12, squared
    # normals) with a failed row exercises the masked trimmed mean of Bonett's interval.
    rng = np.random.default_rng(11)
    G = rng.standard_normal((13, 2)) ** 2
    G[5, 1] = np.nan  # a failed sample, left out of both
    c = robust_cost(G, [0.0, 0.0], confidence=0.9)
    valid = G[np.all(np.isfinite(G), axis=1)]
    for got, ref in ((c.mean_G, mean_estimate(valid, 0.9)), (c.var_G, variance_estimate(valid, 0.9))):
        for field in ("value", "stderr", "ci_low", "ci_high"):
            np.testing.assert_allclose(getattr(got, field), getattr(ref, field), rtol=1e-12, atol=0.0)
        assert got.n == ref.n == 12
    assert np.all(c.var_G.ci_low >= 0.0)


def test_decomposition_identity_holds_to_rounding(toy):
    # D = variance_part + bias^2 is an algebraic identity on the 1/n estimates (the cross
    # term sums to zero exactly), so only rounding separates the two sides: 1e-12 relative.
    for level in (0.3, 1.0, 3.0):
        c = robust_cost(toy.performance(np.array([0.7, 1.9]), level), TARGET)
        assert c.value == pytest.approx(c.variance_part + c.bias2, rel=1e-12)
        n = c.n
        assert c.variance_part == pytest.approx((n - 1) / n * c.var_G.value.sum(), rel=1e-12)
        assert c.bias2 == pytest.approx(np.sum((c.mean_G.value - TARGET) ** 2), rel=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(2, 30), st.integers(1, 4)),
           elements=st.floats(-1e3, 1e3)),
    st.floats(-1e3, 1e3),
)
def test_identity_and_loop_oracle_property(G, t):
    # Oracle: a plain Python loop over samples computing mean ||G_i - g*||^2; agreement to
    # rounding (relative 1e-9, absolute 1e-9 for the near-zero cases of equal rows).
    target = np.full(G.shape[1], t)
    c = robust_cost(G, target)
    ys = [sum((G[i, j] - target[j]) ** 2 for j in range(G.shape[1])) for i in range(len(G))]
    assert c.value == pytest.approx(sum(ys) / len(ys), rel=1e-9, abs=1e-9)
    assert c.value == pytest.approx(c.variance_part + c.bias2, rel=1e-9, abs=1e-6)
    assert c.variance_part >= 0.0


def test_level_zero_has_no_variance(toy):
    # With level 0 every row equals d: the variance part is 0 up to the rounding of the mean
    # of N equal numbers (|error| ~ N eps |d|, squared: < 1e-24), and D = ||d - g*||^2.
    d = np.array([0.9, 1.3])
    c = robust_cost(toy.performance(d, 0.0), TARGET)
    assert c.variance_part == pytest.approx(0.0, abs=1e-24)
    assert c.stderr == pytest.approx(0.0, abs=1e-12)
    assert c.value == pytest.approx(np.sum((d - TARGET) ** 2), rel=1e-12)
    assert np.all(c.var_G.value < 1e-24)


def test_non_finite_rows_are_failed_and_excluded(toy):
    # Reference: the same statistics on the rows kept (exact equality: same arithmetic).
    G = toy.performance(np.array([1.0, 1.0]))
    bad = G.copy()
    bad[[3, 10, 11], 0] = np.nan
    bad[20, 1] = np.inf
    c = robust_cost(bad, TARGET)
    keep = np.ones(len(G), bool)
    keep[[3, 10, 11, 20]] = False
    ref = robust_cost(G[keep], TARGET)
    assert (c.n, c.n_failed, c.n_total) == (toy.N - 4, 4, toy.N)
    assert c.value == pytest.approx(ref.value, rel=1e-13)
    assert c.stderr == pytest.approx(ref.stderr, rel=1e-12)
    assert np.all(np.isnan(c.y[~keep])) and not c.ok[3]
    # the mask route gives the same as the NaN route
    m = robust_cost(G, TARGET, ok=keep)
    assert m.value == pytest.approx(c.value, rel=1e-15) and m.n_failed == 4


def test_all_failed_or_single_sample_gives_nan_not_error():
    c = robust_cost(np.full((5, 2), np.nan), [0.0, 0.0])
    assert c.n == 0 and c.n_failed == 5 and np.isnan(c.value) and np.isnan(c.stderr)
    one = robust_cost(np.array([[1.0, 2.0], [np.nan, 0.0]]), [0.0, 0.0])
    assert one.value == 5.0 and np.isnan(one.stderr) and one.n == 1


def test_one_dimensional_G_is_one_component():
    c = robust_cost(np.array([1.0, 2.0, 3.0]), [0.0])
    assert c.value == pytest.approx(14.0 / 3.0)
    assert c.mean_G.value.shape == (1,)


def test_cost_interval_is_halls_on_Y_at_every_level(toy):
    # D is the mean of Y = ||G - g*||^2: its interval is the stochastic layer's Hall
    # interval on Y (the same numbers to rounding), at two levels.
    G = toy.performance(np.array([1.0, 1.0]))
    y = np.sum((G - TARGET) ** 2, axis=1)
    for conf in (0.9, 0.99):
        c = robust_cost(G, TARGET, confidence=conf)
        ref = mean_estimate(y, conf, method="hall")
        assert (c.value, c.stderr, c.ci_low, c.ci_high) == pytest.approx(
            (ref.value, ref.stderr, ref.ci_low, ref.ci_high), rel=1e-12
        )
        assert c.confidence == conf


@pytest.mark.parametrize("n", [5, 16, 50])
def test_cost_stderr_is_exactly_the_mean_stderr_of_Y(n):
    # Closed form, written out: se(D) = sqrt(sum_i (Y_i - Ybar)^2 / (n - 1) / n). The
    # check is two-sided and exact to rounding (1e-13), so a divisor n - 1 in place of n
    # (a factor sqrt(n / (n - 1)), 3 % at n = 16) or n in place of n - 1 fails it.
    rng = np.random.default_rng(n)
    G = rng.normal(1.0, 0.3, size=(n, 2))
    c = robust_cost(G, TARGET)
    y = [float(np.sum((G[i] - TARGET) ** 2)) for i in range(n)]
    ybar = sum(y) / n
    se = (sum((v - ybar) ** 2 for v in y) / (n - 1) / n) ** 0.5
    assert c.stderr == pytest.approx(se, rel=1e-13)
    assert c.stderr == pytest.approx(mean_estimate(np.array(y)).stderr, rel=1e-13)
    wrong = (sum((v - ybar) ** 2 for v in y) / (n - 1) / (n - 1)) ** 0.5
    assert c.stderr != pytest.approx(wrong, rel=1e-3)


def test_paired_stderr_is_exactly_the_mean_stderr_of_the_difference():
    # se(D_b - D_a) = sd(Y_b - Y_a) / sqrt(n) over the samples valid at both; the interval
    # is Hall's on the differences. Exact to rounding, two-sided.
    rng = np.random.default_rng(5)
    xi = rng.standard_normal((16, 2))
    Ga, Gb = 1.0 + 0.3 * xi, 1.1 + 0.35 * xi + 0.05 * xi**2
    diff = paired_difference(robust_cost(Gb, TARGET), robust_cost(Ga, TARGET))
    delta = np.sum((Gb - TARGET) ** 2, axis=1) - np.sum((Ga - TARGET) ** 2, axis=1)
    se = np.sqrt(np.sum((delta - delta.mean()) ** 2) / 15 / 16)
    assert diff.stderr == pytest.approx(se, rel=1e-13)
    ref = mean_estimate(delta, method="hall")
    assert (diff.ci_low, diff.ci_high) == pytest.approx((ref.ci_low, ref.ci_high), rel=1e-12)


def test_var_G_is_bonetts_interval_on_each_component():
    # var_G is variance_estimate's (Bonett's) on each component; its stderr is the exact
    # Var(s^2) formula with Bonett's kurtosis estimate (closed form below, term by term).
    from scipy import stats as st

    rng = np.random.default_rng(6)
    G = rng.gamma(4.0, size=(16, 2))
    c = robust_cost(G, TARGET)
    n = 16
    for j in range(2):
        x = G[:, j]
        s2 = np.var(x, ddof=1)
        m = st.trim_mean(x, 1 / (2 * np.sqrt(n - 4)))
        kurt = n * np.sum((x - m) ** 4) / np.sum((x - x.mean()) ** 2) ** 2
        assert c.var_G.stderr[j] == pytest.approx(s2 * np.sqrt((kurt - (n - 3) / (n - 1)) / n), rel=1e-12)
        ref = variance_estimate(x)
        assert (c.var_G.ci_low[j], c.var_G.ci_high[j]) == pytest.approx((ref.ci_low, ref.ci_high), rel=1e-12)


def test_crn_paired_ci_is_tighter_and_covers_true_difference(toy, make_toy):
    # Reference: the closed-form D(b) - D(a). Tolerance: 4 paired standard errors. The paired
    # error must be far below the unpaired sqrt(se_a^2 + se_b^2): with designs 0.15 apart
    # the per-sample Y values are strongly correlated (seen: stderr 6.3 times smaller,
    # variance ratio 39; asserted: > 5 and > 25).
    da, db = np.array([1.0, 1.2]), np.array([1.15, 1.35])
    ca = robust_cost(toy.performance(da), TARGET)
    cb = robust_cost(toy.performance(db), TARGET)
    diff = paired_difference(cb, ca)
    truth = toy.true_cost(db, TARGET) - toy.true_cost(da, TARGET)
    assert abs(diff.value - truth) < 4 * diff.stderr
    assert diff.value == pytest.approx(cb.value - ca.value, rel=1e-10)
    assert diff.stderr < diff.stderr_unpaired / 5
    assert diff.variance_ratio > 25
    assert diff.ci_unpaired_high - diff.ci_unpaired_low > 5 * (diff.ci_high - diff.ci_low)
    # Independent samples at b (another seed) would carry the unpaired error: the realised
    # difference from them is within 4 unpaired standard errors of the truth.
    other = make_toy(seed=99)
    cb_ind = robust_cost(other.performance(db), TARGET)
    assert abs(cb_ind.value - ca.value - truth) < 4 * diff.stderr_unpaired


def test_paired_difference_uses_common_valid_samples(toy):
    Ga = toy.performance(np.array([1.0, 1.0]))
    Gb = toy.performance(np.array([1.1, 1.0]))
    Ga[0] = np.nan
    Gb[1] = np.nan
    diff = paired_difference(robust_cost(Gb, TARGET), robust_cost(Ga, TARGET))
    assert diff.n == toy.N - 2
    both = slice(2, None)
    ya = np.sum((Ga[both] - TARGET) ** 2, axis=1)
    yb = np.sum((Gb[both] - TARGET) ** 2, axis=1)
    assert diff.value == pytest.approx(np.mean(yb - ya), rel=1e-12)


def test_result_is_frozen(toy):
    c = robust_cost(toy.performance(np.array([1.0, 1.0])), TARGET)
    assert isinstance(c, CostEstimate)
    with pytest.raises(AttributeError):
        c.value = 0.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        c.y[0] = 0.0


# --- bad input --------------------------------------------------------------------------


def test_target_of_wrong_length_names_expected_length(toy):
    G = toy.performance(np.array([1.0, 1.0]))
    with pytest.raises(InputError, match=r"`target` must have length 2 .*got shape \(3,\)"):
        robust_cost(G, [0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="`target` must be finite"):
        robust_cost(G, [0.0, np.nan])


@pytest.mark.parametrize("conf", [0.0, 1.0, 1.5, -0.1, float("nan")])
def test_confidence_out_of_range(toy, conf):
    with pytest.raises(InputError, match="`confidence`"):
        robust_cost(toy.performance(np.array([1.0, 1.0])), TARGET, confidence=conf)


def test_bad_shapes():
    with pytest.raises(InputError, match=r"`G` must have shape \(N, n_g\).*got shape \(2, 2, 2\)"):
        robust_cost(np.zeros((2, 2, 2)), [0.0, 0.0])
    with pytest.raises(InputError, match=r"`ok` .*shape \(3,\).*got dtype float64 and shape"):
        robust_cost(np.zeros((3, 2)), [0.0, 0.0], ok=np.ones(3))
    with pytest.raises(InputError, match="`G` must be an array of real numbers"):
        robust_cost([["a", "b"]], [0.0, 0.0])


def test_paired_difference_needs_same_samples():
    a = robust_cost(np.zeros((4, 1)), [0.0])
    b = robust_cost(np.zeros((5, 1)), [0.0])
    with pytest.raises(InputError, match=r"same samples.*N = 4 and N = 5"):
        paired_difference(a, b)
    with pytest.raises(InputError, match="`b` must be a CostEstimate"):
        paired_difference(a, 1.0)  # type: ignore[arg-type]
