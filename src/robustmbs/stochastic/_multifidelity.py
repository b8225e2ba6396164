"""Multi-fidelity Monte Carlo: a cheap model's samples as a control variate for an expensive one.

The data are ``n`` paired samples ``(hi_i, lo_i)`` of the expensive ("high-fidelity", the
time-domain path) and cheap ("low-fidelity", the frequency path) outputs evaluated on the same
inputs, and ``m`` further samples ``lo_extra_j`` of the cheap output alone, on independent
inputs. A strong correlation between ``hi`` and ``lo`` turns the ``N = n + m`` cheap samples
into a sharper estimate of the expensive output's statistics, with no bias: the cheap model
only ever enters as a difference of two unbiased estimates of the same cheap statistic.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import final

import numpy as np
from scipy import stats

from robustmbs._typing import ArrayLike, FloatArray
from robustmbs._validation import as_finite_array, check_in_range
from robustmbs.errors import InputError
from robustmbs.stochastic._estimators import (
    Estimate,
    _scalar,
    mean_estimate,
    variance_estimate,
)

__all__ = ["MultiFidelityEstimate", "multifidelity_mean", "multifidelity_variance"]


@final
@dataclass(frozen=True, eq=False)
class MultiFidelityEstimate:
    """A high-fidelity statistic estimated with a low-fidelity control variate.

    Attributes
    ----------
    value : float or ndarray
        The estimate, in the unit of the statistic; a float for one component, else shape
        (k,) (or the trailing shape of the samples).
    stderr : float or ndarray
        Its standard error, same shape.
    ci_low, ci_high : float or ndarray
        Confidence interval of level ``confidence``, same shape.
    n : int
        Paired (high- and low-fidelity) samples.
    m : int
        Extra low-fidelity samples.
    confidence : float
        Level of the interval, in (0, 1).
    coefficient : float or ndarray
        The control-variate coefficient ``beta`` estimated from the paired samples.
    correlation : float or ndarray
        Sample correlation of the paired quantities the control variate acts on (``hi`` and
        ``lo`` for a mean; their squared deviations for a variance).
    variance_reduction : float or ndarray
        ``plain.stderr**2 / stderr**2``: how many times smaller the estimate's variance is
        than that of the ``n`` high-fidelity samples alone (1 with ``m = 0``).
    n_equivalent : float or ndarray
        ``n * variance_reduction``: the number of high-fidelity samples that plain Monte Carlo
        would need for the same standard error.
    plain : Estimate
        The high-fidelity samples' own estimate (no control variate), for comparison.
    """

    value: float | FloatArray
    stderr: float | FloatArray
    ci_low: float | FloatArray
    ci_high: float | FloatArray
    n: int
    m: int
    confidence: float
    coefficient: float | FloatArray
    correlation: float | FloatArray
    variance_reduction: float | FloatArray
    n_equivalent: float | FloatArray
    plain: Estimate


def _inputs(
    hi: ArrayLike, lo: ArrayLike, lo_extra: ArrayLike | None
) -> tuple[FloatArray, FloatArray, FloatArray, tuple[int, ...]]:
    x = as_finite_array("hi", hi)
    y = as_finite_array("lo", lo)
    if x.ndim == 0 or x.shape[0] < 4:
        raise InputError(f"`hi` must hold at least 4 samples along axis 0, got shape {x.shape}")
    if y.shape != x.shape:
        raise InputError(
            f"`lo` must have the shape of `hi` (the same samples, paired row by row), got "
            f"{y.shape} and {x.shape}"
        )
    tail = x.shape[1:]
    if lo_extra is None:
        z = np.empty((0, *tail))
    else:
        z = as_finite_array("lo_extra", lo_extra)
        if z.ndim == 0 or z.shape[1:] != tail:
            raise InputError(
                f"`lo_extra` must have shape (m,) + {tail} (extra low-fidelity samples of the "
                f"components of `hi`), got shape {z.shape}"
            )
    n = x.shape[0]
    k = int(np.prod(tail, dtype=np.int64))
    return x.reshape(n, k), y.reshape(n, k), z.reshape(z.shape[0], k), tail


def _welch_df(a: FloatArray, dfa: float, b: FloatArray, dfb: float) -> FloatArray:
    """Welch-Satterthwaite degrees of freedom of ``a + b``, two variance estimates."""
    with np.errstate(divide="ignore", invalid="ignore"):
        df = (a + b) ** 2 / (a * a / dfa + b * b / dfb)
    return np.where(np.isfinite(df) & (df > 0), df, dfa)


def _finish(
    value: FloatArray, se: FloatArray, lo: FloatArray, hi: FloatArray, n: int, m: int, c: float,
    beta: FloatArray, rho: FloatArray, plain: Estimate, tail: tuple[int, ...],
) -> MultiFidelityEstimate:
    plain_se = np.asarray(plain.stderr, dtype=float).reshape(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        vrf = np.where(se > 0.0, plain_se**2 / se**2, np.where(plain_se > 0.0, np.inf, 1.0))

    def shaped(a: FloatArray) -> float | FloatArray:
        return _scalar(np.asarray(a, dtype=float).reshape(tail))

    return MultiFidelityEstimate(
        value=shaped(value), stderr=shaped(se), ci_low=shaped(lo), ci_high=shaped(hi),
        n=n, m=m, confidence=c, coefficient=shaped(beta), correlation=shaped(rho),
        variance_reduction=shaped(vrf), n_equivalent=shaped(n * vrf), plain=plain,
    )


def multifidelity_mean(
    hi: ArrayLike, lo: ArrayLike, lo_extra: ArrayLike | None = None, confidence: float = 0.95
) -> MultiFidelityEstimate:
    """Mean of a high-fidelity output with the low-fidelity output as control variate.

    Parameters
    ----------
    hi : array_like, shape (n, ...)
        ``n >= 4`` high-fidelity samples (finite); trailing axes are separate components.
    lo : array_like, shape (n, ...)
        The low-fidelity output on the same ``n`` inputs, row ``i`` paired with ``hi[i]``.
    lo_extra : array_like, shape (m, ...), optional
        ``m`` further low-fidelity samples on inputs independent of the paired ones (e.g. the
        next sample indices of the same study). None: ``m = 0``.
    confidence : float, optional
        Level of the interval, in (0, 1).

    Returns
    -------
    MultiFidelityEstimate
        With ``m = 0`` the value and interval are those of :func:`mean_estimate` on ``hi``
        (no information is added, none is claimed).

    Notes
    -----
    With ``ybar_n`` the mean of the paired ``lo`` and ``zbar`` that of ``lo_extra``, the
    control-variate (two-model MFMC [1]_) estimator is

    .. math:: \\hat\\mu = \\bar x - \\beta\\,(\\bar y_n - \\bar y_N)
              = \\bar x - \\beta \\frac{m}{N} (\\bar y_n - \\bar z), \\qquad N = n + m,

    unbiased for any fixed ``beta``; the variance-optimal ``beta = Cov(x, y) / Var(y)``
    gives ``Var = sigma_x^2 (1 - (m/N) rho^2) / n``. Estimating ``beta`` on the same
    samples would leave a bias of order 1/n; here each paired sample's term uses the
    coefficient estimated without it (leave-one-out, downdated in closed form),

    .. math:: \\hat\\mu = \\bar x - \\frac{m}{N}\\,\\frac1n \\sum_i \\hat\\beta_{(-i)} (y_i - \\bar z),

    and since ``beta_(-i)`` is independent of ``y_i`` and of ``zbar``, every term has mean
    0: the estimator is exactly unbiased, whatever the laws. Writing ``x = a + beta y + e``,
    its variance is about ``sigma_e^2 / n (1 + (m/N)^2 (1/n + 1/m)) + beta^2 sigma_y^2 / N``
    (the residual, the coefficient's own error, and the cheap model's Monte Carlo error);
    the standard error plugs in the residual variance (divisor n - 2) and the variance of
    all ``N`` cheap samples, and the interval is Student's with Welch-Satterthwaite degrees
    of freedom between ``n - 2`` and ``N - 1``. Coverage: benchmarks/bench_coverage.py.

    References
    ----------
    .. [1] B. Peherstorfer, K. Willcox, M. Gunzburger, "Optimal model management for
       multifidelity Monte Carlo estimation", *SIAM J. Sci. Comput.* 38 (2016) A3163-A3194.
    .. [2] B. L. Nelson, "Control variate remedies", *Operations Research* 38 (1990)
       974-992 (the bias of an estimated coefficient).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> u = rng.normal(1.0, 0.2, size=216)
    >>> lo = u + 0.01 * rng.standard_normal(216)
    >>> hi = 1.02 * u[:16]          # the expensive model on the first 16 inputs only
    >>> e = multifidelity_mean(hi, lo[:16], lo[16:])
    >>> bool(e.variance_reduction > 5), e.n, e.m
    (True, 16, 200)
    """
    c = check_in_range("confidence", confidence, 0.0, 1.0, closed="neither")
    x, y, z, tail = _inputs(hi, lo, lo_extra)
    n, m = x.shape[0], z.shape[0]
    N = n + m
    plain = mean_estimate(x.reshape((n, *tail)), c)
    dx, dy = x - x.mean(axis=0), y - y.mean(axis=0)
    sxx, syy, sxy = (dx * dx).sum(0), (dy * dy).sum(0), (dx * dy).sum(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = np.where(syy > 0.0, sxy / syy, 0.0)
        rho = np.where((sxx > 0.0) & (syy > 0.0), sxy / np.sqrt(sxx * syy), 0.0)
    if m == 0:
        ps = np.asarray(plain.stderr, dtype=float).reshape(-1)
        return _finish(
            np.asarray(plain.value).reshape(-1), ps, np.asarray(plain.ci_low).reshape(-1),
            np.asarray(plain.ci_high).reshape(-1), n, 0, c, beta, rho, plain, tail,
        )
    # Leave-one-out sums: removing sample i from centred sums S changes them by
    # n / (n - 1) d_i d_i' (Welford's downdate), exactly.
    f = n / (n - 1.0)
    syy_i = syy - f * dy * dy
    sxy_i = sxy - f * dx * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        beta_i = np.where(syy_i > 0.0, sxy_i / syy_i, 0.0)
    zbar = z.mean(axis=0)
    value = x.mean(axis=0) - (m / N) * np.mean(beta_i * (y - zbar), axis=0)
    # Residual variance of the regression of hi on lo, divisor n - 2.
    see = np.maximum(sxx - beta * sxy, 0.0) / (n - 2)
    all_lo = np.concatenate([y, z], axis=0)
    s_all = all_lo.var(axis=0, ddof=1)
    a = see / n * (1.0 + (m / N) ** 2 * (1.0 / n + 1.0 / m))
    b = beta * beta * s_all / N
    se = np.sqrt(a + b)
    df = _welch_df(a, n - 2.0, b, N - 1.0)
    q = stats.t.ppf(0.5 + 0.5 * c, df)
    return _finish(value, se, value - q * se, value + q * se, n, m, c, beta, rho, plain, tail)


def multifidelity_variance(
    hi: ArrayLike, lo: ArrayLike, lo_extra: ArrayLike | None = None, confidence: float = 0.95
) -> MultiFidelityEstimate:
    """Variance of a high-fidelity output with the low-fidelity variance as control variate.

    Parameters
    ----------
    hi, lo, lo_extra, confidence
        As :func:`multifidelity_mean`.

    Returns
    -------
    MultiFidelityEstimate
        ``value`` an estimate of ``Var(hi)``; with ``m = 0`` that of
        :func:`variance_estimate` on ``hi``.

    Notes
    -----
    With ``s_x^2`` the unbiased variance of the paired ``hi``, ``s_{y,n}^2`` that of the
    paired ``lo`` and ``s_{y,N}^2`` that of all ``N = n + m`` low-fidelity samples, [1]_

    .. math:: \\hat V = s_x^2 - \\beta\\,(s_{y,n}^2 - s_{y,N}^2),

    unbiased for any fixed ``beta`` (both ``s_y^2`` are unbiased for ``Var(lo)``). The
    variances are asymptotically means of the squared deviations ``u = (x - mu_x)^2`` and
    ``v = (y - mu_y)^2``, so ``beta = Cov(u, v) / Var(v)``, estimated on the paired
    samples. As for the mean, ``Var(V)`` is about ``sigma_r^2 / n (1 + (m/N)^2 (1/n + 1/m))
    + beta^2 Var(s_{y,N}^2)``, ``r`` the residual of ``u`` regressed on ``v`` (estimated with
    divisor n - 2) and ``Var(s_{y,N}^2)`` the variance of the squared deviations of all ``N``
    cheap samples over ``N``. The estimated ``beta`` leaves a bias of order 1/n, against a
    standard error of order n^(-1/2).

    The interval is calibrated on the high-fidelity samples' own: with ``r`` the ratio of
    the estimator's delta-method standard error above to that of the plain ``s_x^2`` by the
    same rule (``sqrt(Var(u) / n)``, on the same squared deviations), the log-scale half-widths
    of :func:`variance_estimate`'s (Bonett's) interval of ``s_x^2`` are scaled by ``r`` about
    ``ln V``; ``stderr`` is ``r`` times that estimate's relative standard error, times ``V``
    (its root mean square over replications is 0.93-1.05 times the estimates' standard
    deviation at n = 8 and 16, tests/stochastic/test_multifidelity.py). In the ratio the two
    estimates' common small-sample error largely cancels. The delta-method standard error
    alone underestimates at small ``n`` (the variance of the squared deviations, from ``n`` of
    them, is mostly underestimated): its interval ``V exp(-/+ t se / V)`` covered, where the cheap model
    explains a third of the expensive one's variance (``hi = lo + 1.5 sd e``, rho 0.55;
    benchmarks/bench_coverage.py, 4000 replications, n = 16 / 50 / 200), 0.872 / 0.920 /
    0.950 for normal samples, 0.863 / 0.915 / 0.939 for Gamma(4) and 0.850 / 0.894 / 0.933
    for lognormal(0, 0.5); the calibrated one 0.934 / 0.938 / 0.956, 0.930 / 0.939 / 0.945
    and 0.920 / 0.923 / 0.941. With a cheap model within 1 % it covers 0.944-0.972 (it was
    0.910-0.956). Where ``V <= 0`` (a coefficient far from its optimum, estimated from very
    few pairs: 10 % of the runs at n = 4 in that case, 1 % at n = 8) or ``beta = 0`` (a
    constant cheap output), the control variate is not used: the plain estimate and its
    interval are returned.

    References
    ----------
    .. [1] E. Qian, B. Peherstorfer, D. O'Malley, V. V. Vesselinov, K. Willcox,
       "Multifidelity Monte Carlo estimation of variance and sensitivity indices",
       *SIAM/ASA J. Uncertainty Quantification* 6 (2018) 683-706.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> u = rng.normal(1.0, 0.2, size=416)
    >>> e = multifidelity_variance(u[:16] * 1.01, u[:16], u[16:])
    >>> bool(e.variance_reduction > 3 and e.ci_low < 0.0408 < e.ci_high)
    True
    """
    c = check_in_range("confidence", confidence, 0.0, 1.0, closed="neither")
    x, y, z, tail = _inputs(hi, lo, lo_extra)
    n, m = x.shape[0], z.shape[0]
    N = n + m
    plain = variance_estimate(x.reshape((n, *tail)), c)
    u = (x - x.mean(axis=0)) ** 2
    v = (y - y.mean(axis=0)) ** 2
    du, dv = u - u.mean(axis=0), v - v.mean(axis=0)
    suu, svv, suv = (du * du).sum(0), (dv * dv).sum(0), (du * dv).sum(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = np.where(svv > 0.0, suv / svv, 0.0)
        rho = np.where((suu > 0.0) & (svv > 0.0), suv / np.sqrt(suu * svv), 0.0)
    if m == 0:
        ps = np.asarray(plain.stderr, dtype=float).reshape(-1)
        return _finish(
            np.asarray(plain.value).reshape(-1), ps, np.asarray(plain.ci_low).reshape(-1),
            np.asarray(plain.ci_high).reshape(-1), n, 0, c, beta, rho, plain, tail,
        )
    all_lo = np.concatenate([y, z], axis=0)
    value = x.var(axis=0, ddof=1) - beta * (y.var(axis=0, ddof=1) - all_lo.var(axis=0, ddof=1))
    # As for the mean, with u, v for x, y: the residual of u on v over the paired samples
    # (divisor n - 2, with the coefficient's own error), and the cheap variance over all N
    # samples (below).
    see = np.maximum(suu - beta * suv, 0.0) / (n - 2)
    a = see / n * (1.0 + (m / N) ** 2 * (1.0 / n + 1.0 / m))
    # the cheap variance over all N samples, by the same delta rule as the rest (a ratio of
    # like with like below): the variance of its squared deviations over N
    v_all = (all_lo - all_lo.mean(axis=0)) ** 2
    b = beta * beta * v_all.var(axis=0, ddof=1) / N
    # r: this estimator's delta-method standard error over the plain s_x^2's by the same rule
    # (the variance of u over n); its interval is the plain (Bonett) one of s_x^2, its
    # log-scale half-widths scaled by r (Notes: the delta method alone undercovered, 0.81 at
    # n = 8 and 0.87 at n = 16)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(suu > 0.0, np.sqrt((a + b) / (suu / (n - 1.0) / n)), 0.0)
    s2 = np.asarray(plain.value, dtype=float).reshape(-1)
    p_lo = np.asarray(plain.ci_low, dtype=float).reshape(-1)
    p_hi = np.asarray(plain.ci_high, dtype=float).reshape(-1)
    p_se = np.asarray(plain.stderr, dtype=float).reshape(-1)
    # Where the control variate cannot be used, the plain estimate, its interval and no
    # claimed reduction: V <= 0 (a coefficient far off, from very few pairs: 10 % of the runs
    # at n = 4, where V -/+ z se covered the truth a quarter of the time), or beta = 0 exactly
    # (a constant cheap output: V = s_x^2, and r > 1 would only widen the plain interval).
    use = (value > 0.0) & (p_lo > 0.0) & (s2 > 0.0) & (beta != 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lo_w = np.where(use, np.log(s2 / p_lo), 0.0)
        hi_w = np.where(use, np.log(p_hi / s2), 0.0)
        lo_b = np.where(use, value * np.exp(-r * lo_w), p_lo)
        hi_b = np.where(use, value * np.exp(r * hi_w), p_hi)
        # the standard error of the same relative size as the plain one's, times r: the
        # interval's width is relative to V
        se = np.where(use, r * p_se * value / np.where(s2 > 0.0, s2, 1.0), p_se)
    return _finish(np.where(use, value, s2), se, lo_b, hi_b, n, m, c, beta, rho, plain, tail)
