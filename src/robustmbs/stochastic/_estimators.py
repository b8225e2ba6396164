"""Monte Carlo estimators with confidence intervals, as plain functions on sample arrays.

Every function takes the samples with the batch axis first, ``x : array, shape (n, ...)``,
one row per independent, identically distributed sample, and returns a frozen
:class:`Estimate` (value, standard error, confidence interval, number of samples). Trailing
axes are independent components, estimated together. Failed samples must be removed before:
the functions refuse non-finite values rather than average a NaN in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy import stats

from robustmbs._typing import ArrayLike, FloatArray, IntArray
from robustmbs._validation import as_finite_array, check_count, check_in_range, check_positive
from robustmbs.errors import InputError

__all__ = [
    "ConvergenceCurve",
    "Estimate",
    "convergence_curve",
    "covariance_estimate",
    "mean_arrays",
    "mean_estimate",
    "pdf_estimate",
    "precision_reached",
    "quantile_estimate",
    "relative_half_width",
    "variance_arrays",
    "variance_estimate",
]

MeanMethod = Literal["t", "hall"]
VarianceMethod = Literal["bonett", "chi2"]
_MEAN_METHODS = ("t", "hall")
_VARIANCE_METHODS = ("bonett", "chi2")

# Work arrays of the kernel density band are built in chunks of samples of about this many
# entries, so that a band on 1e6 samples does not allocate n_samples * n_grid at once.
_KDE_CHUNK_ENTRIES = 1 << 20


@dataclass(frozen=True, eq=False)
class Estimate:
    """A statistic estimated from samples, with its standard error and confidence interval.

    Attributes
    ----------
    value : float or ndarray
        The estimate; a float for a scalar statistic, else an array of the components' shape.
    stderr : float or ndarray
        Its standard error, same shape as ``value``.
    ci_low, ci_high : float or ndarray
        The bounds of the confidence interval of level ``confidence``, same shape.
    n : int
        The number of samples used.
    confidence : float
        The level of the interval, in (0, 1).

    Examples
    --------
    >>> e = Estimate(2.0, 0.1, 1.8, 2.2, 100, 0.95)
    >>> round(e.rel_stderr, 3)
    0.05
    """

    value: float | FloatArray
    stderr: float | FloatArray
    ci_low: float | FloatArray
    ci_high: float | FloatArray
    n: int
    confidence: float

    @property
    def rel_stderr(self) -> float | FloatArray:
        """Relative standard error ``stderr / |value|`` (0 where both are 0, inf where only
        ``value`` is)."""
        return _scalar(relative_stderr(np.asarray(self.stderr), np.asarray(self.value)))


@dataclass(frozen=True, eq=False)
class ConvergenceCurve:
    """A statistic and its confidence interval against the number of samples.

    Attributes
    ----------
    n : ndarray of int64, shape (n_points,)
        Numbers of samples, increasing; the estimate at ``n[j]`` uses the first ``n[j]``
        samples (in index order).
    value, stderr, ci_low, ci_high : ndarray, shape (n_points, ...)
        The estimate at each ``n[j]``, as in :class:`Estimate`.
    confidence : float
        The level of the intervals.
    stat : str
        The statistic: "mean" or "variance".
    """

    n: IntArray
    value: FloatArray
    stderr: FloatArray
    ci_low: FloatArray
    ci_high: FloatArray
    confidence: float
    stat: str


def relative_stderr(stderr: FloatArray, value: FloatArray) -> FloatArray:
    """``stderr / |value|`` elementwise, with 0/0 = 0 (an exact estimate) and x/0 = inf."""
    stderr = np.asarray(stderr, dtype=float)
    mag = np.abs(np.asarray(value, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = stderr / mag
    return np.where(stderr == 0.0, 0.0, np.where(mag == 0.0, np.inf, rel))


def _check_confidence(confidence: Any) -> float:
    return check_in_range("confidence", confidence, 0.0, 1.0, closed="neither")


def _samples(x: ArrayLike, min_n: int, name: str = "x") -> FloatArray:
    a = as_finite_array(name, x)
    if a.ndim == 0 or a.shape[0] < min_n:
        raise InputError(f"`{name}` must hold at least {min_n} samples along axis 0, got shape {a.shape}")
    return a


def _scalar(a: Any) -> float | FloatArray:
    a = np.asarray(a, dtype=float)
    return float(a) if a.ndim == 0 else a


def _z(confidence: float) -> float:
    return float(stats.norm.ppf(0.5 + 0.5 * confidence))


def _check_method(name: str, method: Any, allowed: tuple[str, ...]) -> str:
    if method not in allowed:
        raise InputError(f"`{name}` must be one of {list(allowed)}, got {method!r}")
    return str(method)


def _masked_moments(
    x: FloatArray, valid: np.ndarray
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Counts, means and centred values of ``x`` (..., N, k) over the rows ``valid`` (..., N).

    Rows not valid become exact zeros in the centred values, so no NaN of a failed row can
    reach a sum.
    """
    w = valid[..., None]
    n = valid.sum(axis=-1)
    n1 = np.maximum(n, 1)[..., None]
    mean = np.where(w, x, 0.0).sum(axis=-2) / n1
    d = np.where(w, x - mean[..., None, :], 0.0)
    return n, mean, d


def _hall_inverse(a: FloatArray, x: float) -> FloatArray:
    """``g^{-1}(x)`` of Hall's transformation ``g(t) = ((1 + a t)^3 - 1) / (3 a) + a / 2``."""
    u = x - 0.5 * a
    with np.errstate(divide="ignore", invalid="ignore"):
        exact = (np.cbrt(1.0 + 3.0 * a * u) - 1.0) / a
    # For |a| < 1e-8 the closed form cancels; its expansion u - a u^2 + O(a^2) is exact to
    # rounding there.
    return np.where(np.abs(a) < 1e-8, u - a * u * u, exact)


def mean_arrays(
    x: FloatArray, valid: np.ndarray, confidence: float, method: MeanMethod = "t"
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Means with standard errors and intervals, vectorised over leading axes and a mask.

    The one implementation behind :func:`mean_estimate` and the design layer's robust cost.

    Parameters
    ----------
    x : ndarray, shape (..., N, k)
        Samples along axis -2, ``k`` components.
    valid : ndarray of bool, shape (..., N)
        Rows to use; the others may hold anything, NaN included.
    confidence : float
        Level of the intervals, in (0, 1) (not checked here).
    method : {"t", "hall"}
        Student t interval, or Hall's skewness-corrected t interval (see
        :func:`mean_estimate`).

    Returns
    -------
    mean, stderr, ci_low, ci_high : ndarray, shape (..., k)
        NaN where fewer than 1 (mean) or 2 (the others) rows are valid.
    """
    n, mean, d = _masked_moments(x, valid)
    nn = n[..., None].astype(float)
    nm1 = np.maximum(nn - 1.0, 1.0)
    s2 = (d * d).sum(axis=-2) / nm1
    se = np.sqrt(s2 / np.maximum(nn, 1.0))
    q = stats.t.ppf(0.5 + 0.5 * confidence, np.maximum(nn - 1.0, 1.0))
    if method == "t":
        lo, hi = mean - q * se, mean + q * se
    else:
        # Sample skewness m_3 / s^3 (0 for a sample of equal values, whose interval is a point).
        m3 = (d**3).sum(axis=-2) / np.maximum(nn, 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            skew = np.where(s2 > 0.0, m3 / np.sqrt(s2) ** 3, 0.0)
        a = skew / (3.0 * np.sqrt(np.maximum(nn, 1.0)))
        lo = mean - se * _hall_inverse(a, q)
        hi = mean - se * _hall_inverse(a, -q)
    none = (n < 1)[..., None]
    few = (n < 2)[..., None]
    nan = np.nan
    return (
        np.where(none, nan, mean),
        np.where(few, nan, se),
        np.where(few, nan, lo),
        np.where(few, nan, hi),
    )


def _trimmed_mean(x: FloatArray, valid: np.ndarray, n: IntArray) -> FloatArray:
    """Bonett's trimmed mean of each column: ``floor(p n)`` rows cut at each end,
    ``p = 1 / (2 sqrt(n - 4))`` (n >= 5; the plain mean below), over the valid rows."""
    srt = np.sort(np.where(valid[..., None], x, np.inf), axis=-2)
    finite = np.where(np.isfinite(srt), srt, 0.0)
    zero = np.zeros((*finite.shape[:-2], 1, *finite.shape[-1:]))
    cs = np.concatenate([zero, np.cumsum(finite, axis=-2)], axis=-2)
    nf = n.astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(n >= 5, 0.5 / np.sqrt(np.maximum(nf - 4.0, 1.0)), 0.0)
    k = np.floor(p * nf).astype(np.int64)
    hi_idx = (n - k)[..., None, None]
    lo_idx = k[..., None, None]
    shape = (*cs.shape[:-2], 1, *cs.shape[-1:])
    top = np.take_along_axis(cs, np.broadcast_to(hi_idx, shape), axis=-2)[..., 0, :]
    bottom = np.take_along_axis(cs, np.broadcast_to(lo_idx, shape), axis=-2)[..., 0, :]
    return (top - bottom) / np.maximum(n - 2 * k, 1)[..., None]


def variance_arrays(
    x: FloatArray, valid: np.ndarray, confidence: float, method: VarianceMethod = "bonett"
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Unbiased variances with standard errors and intervals, vectorised over a mask.

    The one implementation behind :func:`variance_estimate`, :func:`covariance_estimate`'s
    diagonal and the design layer's ``var_G``.

    Parameters
    ----------
    x : ndarray, shape (..., N, k)
        Samples along axis -2, ``k`` components.
    valid : ndarray of bool, shape (..., N)
        Rows to use; the others may hold anything, NaN included.
    confidence : float
        Level of the intervals, in (0, 1) (not checked here).
    method : {"bonett", "chi2"}
        See :func:`variance_estimate`.

    Returns
    -------
    var, stderr, ci_low, ci_high : ndarray, shape (..., k)
        NaN where fewer than 2 rows are valid.
    """
    n, _, d = _masked_moments(x, valid)
    nn = n[..., None].astype(float)
    nm1 = np.maximum(nn - 1.0, 1.0)
    ss = (d * d).sum(axis=-2)
    s2 = ss / nm1
    a2 = 0.5 * (1.0 - confidence)
    # Normal theory: (n - 1) s^2 / sigma^2 ~ chi^2_{n-1}, exactly.
    chi_lo = ss / stats.chi2.ppf(1.0 - a2, nm1)
    chi_hi = ss / stats.chi2.ppf(a2, nm1)
    chi_se = s2 * np.sqrt(2.0 / nm1)
    if method == "chi2":
        lo, hi, se = chi_lo, chi_hi, chi_se
    else:
        z = _z(confidence)
        m = _trimmed_mean(x, valid, n)
        e4 = np.where(valid[..., None], x - m[..., None, :], 0.0) ** 4
        with np.errstate(divide="ignore", invalid="ignore"):
            # Bonett's kurtosis n sum (x - m)^4 / (sum (x - xbar)^2)^2 >= 1 (Cauchy-Schwarz);
            # a sample of equal values has no spread to scale: 3, the normal value.
            kurt = np.where(ss > 0.0, nn * e4.sum(axis=-2) / (ss * ss), 3.0)
        c = nn / np.maximum(nn - z, 1e-300)
        se_log = c * np.sqrt(np.maximum(kurt - (nn - 3.0) / np.maximum(nn, 1.0), 0.0) / nm1)
        with np.errstate(divide="ignore"):
            centre = np.log(c * s2)
        b_lo = np.exp(centre - z * se_log)
        b_hi = np.exp(centre + z * se_log)
        b_se = s2 * np.sqrt(np.maximum(kurt - (nn - 3.0) / nm1, 0.0) / np.maximum(nn, 1.0))
        # Bonett's trimmed mean needs n > 4, and c = n / (n - z) is only sensible for n
        # clearly above z: below, the normal-theory interval.
        use = (nn >= 5.0) & (nn > z + 1.0)
        lo = np.where(use, b_lo, chi_lo)
        hi = np.where(use, b_hi, chi_hi)
        se = np.where(use, b_se, chi_se)
        zero = ss == 0.0
        lo, hi = np.where(zero, 0.0, lo), np.where(zero, 0.0, hi)
    few = (n < 2)[..., None]
    nan = np.nan
    return (
        np.where(few, nan, s2),
        np.where(few, nan, se),
        np.where(few, nan, lo),
        np.where(few, nan, hi),
    )


def _estimate_on_rows(
    core: Any, x: ArrayLike, confidence: float, method: str
) -> Estimate:
    a = _samples(x, 2)
    n = a.shape[0]
    flat = a.reshape(n, -1)
    parts = core(flat, np.ones(n, dtype=bool), confidence, method)
    shape = a.shape[1:]
    return Estimate(*(_scalar(p.reshape(shape)) for p in parts), n, confidence)


def mean_estimate(x: ArrayLike, confidence: float = 0.95, *, method: MeanMethod = "t") -> Estimate:
    """Sample mean with its standard error and a Student t (or skewness-corrected) interval.

    Parameters
    ----------
    x : array_like, shape (n, ...)
        ``n >= 2`` independent samples (finite); trailing axes are separate components.
    confidence : float, optional
        Level of the interval, in (0, 1).
    method : {"t", "hall"}, optional
        "t": the interval ``value -/+ t_{n-1} stderr``. "hall": Hall's skewness-corrected
        t interval, for skewed samples (a robust cost's ``Y = ||G - g*||^2``).

    Returns
    -------
    Estimate
        ``value`` the mean, ``stderr = s / sqrt(n)`` (``s`` the sample standard deviation,
        divisor ``n - 1``) whatever the method, and the interval; shapes those of one sample.

    Notes
    -----
    By the central limit theorem the mean of ``n`` samples of a second-order random variable
    is asymptotically normal with variance ``sigma^2 / n``. The "t" interval uses the quantile
    ``t_{n-1}((1 + confidence) / 2)`` of Student's law, exact for normal samples at any
    ``n`` and equal to the normal quantile as ``n`` grows (within 0.1 % for n > 1000).

    For a skewed law the studentised mean ``T = (xbar - mu) / stderr`` is itself skewed
    (its Edgeworth expansion has a term in ``gamma / sqrt(n)``, ``gamma`` the skewness),
    and the t interval misses mostly on one side: for exponential samples it covers 0.92
    at n = 16 instead of 0.95. Hall's transformation [2]_ removes that term:
    ``g(T) = T + a T^2 + a^2 T^3 / 3 + a / 2`` with ``a = gamma_hat / (3 sqrt(n))``
    (``gamma_hat = m_3 / s^3``) is monotone with a closed-form inverse,
    ``g^{-1}(x) = ((1 + 3 a (x - a / 2))^{1/3} - 1) / a``, and the interval is
    ``[xbar - stderr g^{-1}(t_q), xbar - stderr g^{-1}(-t_q)]`` (Student's quantile, as
    Zhou & Dinh [3]_ recommend for small n). It reduces to the t interval when
    ``gamma_hat = 0``. Measured by benchmarks/bench_coverage.py (4000 replications) on
    robust-cost samples ``Y`` of normal ``G``: 0.945-0.957 at n = 16, 50, 200 where the t
    interval covers 0.924 at n = 16; of Gamma(4) ``G``: 0.932-0.950 (t: 0.893-0.940); of
    lognormal(0, 0.5) ``G``: 0.920-0.936 (t: 0.862-0.927).

    References
    ----------
    .. [1] R. Y. Rubinstein, D. P. Kroese, *Simulation and the Monte Carlo Method*, 3rd ed.,
       Wiley, 2016, sec. 4.2.
    .. [2] P. Hall, "On the removal of skewness by transformation", *J. R. Statist. Soc. B*
       54 (1992) 221-228.
    .. [3] X.-H. Zhou, P. Dinh, "Nonparametric confidence intervals for the one- and
       two-sample problems", *Biostatistics* 6 (2005) 187-200.

    Examples
    --------
    >>> e = mean_estimate([1.0, 2.0, 3.0, 4.0])
    >>> e.value, round(e.stderr, 4), e.n
    (2.5, 0.6455, 4)
    >>> h = mean_estimate([1.0, 1.0, 1.0, 2.0, 5.0], method="hall")
    >>> bool(h.ci_high - h.value > h.value - h.ci_low)  # longer on the skewed side
    True
    """
    c = _check_confidence(confidence)
    m = _check_method("method", method, _MEAN_METHODS)
    return _estimate_on_rows(mean_arrays, x, c, m)


def variance_estimate(
    x: ArrayLike, confidence: float = 0.95, *, method: VarianceMethod = "bonett"
) -> Estimate:
    """Unbiased sample variance with its standard error and a log-scale (Bonett) interval.

    Parameters
    ----------
    x : array_like, shape (n, ...)
        ``n >= 2`` independent samples (finite); trailing axes are separate components.
    confidence : float, optional
        Level of the interval, in (0, 1).
    method : {"bonett", "chi2"}, optional
        "bonett" (default): Bonett's interval, which holds its level for near-normal samples
        and degrades gracefully under skew. "chi2": the normal-theory interval, exact for
        normal samples only.

    Returns
    -------
    Estimate
        ``value = s^2`` (divisor ``n - 1``), its standard error and the interval (both
        bounds >= 0, asymmetric about ``s^2`` like the law of ``s^2``).

    Notes
    -----
    The variance of the unbiased sample variance of ``n`` independent samples is exactly [1]_

    .. math:: \\operatorname{Var}(s^2) = \\frac{\\sigma^4}{n}\\Big(\\kappa - \\frac{n-3}{n-1}\\Big),

    ``kappa = mu_4 / sigma^4`` the kurtosis. ``stderr`` is its square root with ``s^2`` for
    ``sigma^2`` and, by "bonett", Bonett's kurtosis estimate below; by "chi2", the normal
    value ``kappa = 3``, i.e. ``s^2 sqrt(2 / (n - 1))``.

    "chi2": ``(n - 1) s^2 / sigma^2 ~ chi^2_{n-1}`` for normal samples gives the exact
    interval ``[(n-1) s^2 / chi^2_{n-1}(1 - alpha/2), (n-1) s^2 / chi^2_{n-1}(alpha/2)]``;
    under excess kurtosis it undercovers at every n (0.87 for Gamma(4) samples at n = 200).

    "bonett" [2]_: on the log scale, where the law of ``s^2`` is nearly symmetric,

    .. math:: \\exp\\Big(\\ln(c\\, s^2) \\mp z\\, c \\sqrt{\\frac{\\hat\\kappa - (n-3)/n}{n-1}}\\Big),
              \\quad c = \\frac{n}{n - z},
              \\quad \\hat\\kappa = \\frac{n \\sum_i (x_i - m)^4}{\\big(\\sum_i (x_i - \\bar x)^2\\big)^2},

    ``m`` the mean trimmed by ``floor(n / (2 sqrt(n - 4)))`` samples at each end (the
    trimming and ``c`` correct the small-sample bias of the kurtosis estimate and of the
    log). Measured by benchmarks/bench_coverage.py (4000 replications, n = 16, 50, 200):
    Bonett's covers 0.942-0.946 for normal samples, 0.922-0.946 for Gamma(4) and
    0.881-0.918 for lognormal(0, 0.5); the chi-square interval 0.945-0.953, 0.871-0.897 and
    0.698-0.790; the former symmetric ``s^2 -/+ z stderr`` 0.836-0.938, 0.767-0.921 and
    0.682-0.879. It is conservative for n < 10 (0.99 at n = 5). Below n = 5 (no trimming rule) or for ``n <= z + 1`` the
    normal-theory interval is used.

    References
    ----------
    .. [1] A. M. Mood, F. A. Graybill, D. C. Boes, *Introduction to the Theory of
       Statistics*, 3rd ed., McGraw-Hill, 1974, ch. VI, thm. 2.
    .. [2] D. G. Bonett, "Approximate confidence interval for standard deviation of
       nonnormal distributions", *Computational Statistics & Data Analysis* 50 (2006)
       775-782.

    Examples
    --------
    >>> e = variance_estimate([1.0, 2.0, 3.0, 4.0])
    >>> round(e.value, 4), e.n
    (1.6667, 4)
    >>> x = np.random.default_rng(0).normal(0.0, 2.0, size=50)
    >>> b, c = variance_estimate(x), variance_estimate(x, method="chi2")
    >>> bool(b.ci_low < 4.0 < b.ci_high and c.ci_low < 4.0 < c.ci_high)
    True
    """
    c = _check_confidence(confidence)
    m = _check_method("method", method, _VARIANCE_METHODS)
    return _estimate_on_rows(variance_arrays, x, c, m)


def covariance_estimate(x: ArrayLike, confidence: float = 0.95) -> Estimate:
    """Unbiased sample covariance matrix with entrywise standard errors and intervals.

    Parameters
    ----------
    x : array_like, shape (n, ...)
        ``n >= 2`` independent samples (finite); the trailing axes are flattened, in C
        order, into ``p`` components.
    confidence : float, optional
        Level of the intervals, in (0, 1).

    Returns
    -------
    Estimate
        ``value`` the covariance matrix, shape (p, p) (divisor ``n - 1``), and for each
        off-diagonal entry its standard error and a normal interval; the diagonal (the
        variances) is :func:`variance_estimate`'s, standard error and interval alike.

    Notes
    -----
    With ``mu_22 = E{(X_j - mu_j)^2 (X_k - mu_k)^2}``, the variance of the sample covariance
    ``s_jk`` of ``n`` independent samples is [1]_

    .. math:: \\operatorname{Var}(s_{jk}) = \\frac{\\mu_{22} - \\sigma_{jk}^2}{n}
              + \\frac{\\sigma_{jj}\\sigma_{kk} + \\sigma_{jk}^2}{n(n-1)},

    estimated by plugging in the sample moments; the interval takes ``s_jk`` as normal, fair
    for a few hundred samples of a law with moderate kurtosis.

    References
    ----------
    .. [1] M. G. Kendall, A. Stuart, *The Advanced Theory of Statistics*, vol. 1, 4th ed.,
       Griffin, 1977, sec. 13.3 (sampling moments of product moments).

    Examples
    --------
    >>> e = covariance_estimate([[0.0, 0.0], [1.0, 2.0], [2.0, 4.0]])
    >>> e.value.tolist()
    [[1.0, 2.0], [2.0, 4.0]]
    """
    c = _check_confidence(confidence)
    a = _samples(x, 2)
    n = a.shape[0]
    a = a.reshape(n, -1)
    d = a - a.mean(axis=0)
    s = d.T @ d / (n - 1)
    d2 = d * d
    mu22 = d2.T @ d2 / n
    sd = np.diag(s)
    var_s = (mu22 - s * s) / n + (np.outer(sd, sd) + s * s) / (n * (n - 1))
    se = np.sqrt(np.maximum(var_s, 0.0))
    z = _z(c)
    lo = s - z * se
    hi = s + z * se
    # The diagonal is a variance: its interval is variance_estimate's (Bonett's), not the
    # symmetric normal one, which undercovers there.
    _, v_se, v_lo, v_hi = variance_arrays(a, np.ones(n, dtype=bool), c)
    diag = np.diag_indices(s.shape[0])
    se[diag], lo[diag], hi[diag] = v_se, v_lo, v_hi
    return Estimate(s, se, lo, hi, n, c)


def quantile_estimate(x: ArrayLike, q: ArrayLike, confidence: float = 0.95) -> Estimate:
    """Sample quantile with a distribution-free confidence interval from order statistics.

    Parameters
    ----------
    x : array_like, shape (n, ...)
        ``n >= 2`` independent samples (finite); trailing axes are separate components.
    q : float or array_like, shape (n_q,)
        Probability levels, each in (0, 1).
    confidence : float, optional
        Least level of the interval, in (0, 1).

    Returns
    -------
    Estimate
        ``value`` the sample quantile (numpy's default, linear interpolation), shape
        ``q.shape + x.shape[1:]``; ``ci_low, ci_high`` order statistics; ``stderr`` the
        interval's half-width divided by the normal quantile ``z``. A bound that no order
        statistic can give at this ``n`` (too few samples for the level) is -inf or +inf.

    Notes
    -----
    The number ``B`` of samples at or below the true quantile ``xi_q`` is Binomial(n, q),
    so for a continuous law ``P(X_(l) <= xi_q < X_(u)) = P(l <= B <= u - 1)``. The ranks
    ``l = F_B^{-1}(alpha / 2)`` and ``u = F_B^{-1}(1 - alpha / 2) + 1`` (``alpha = 1 -
    confidence``) give a coverage of at least ``confidence`` whatever the law [1]_. The
    standard error so derived is a Siddiqui-type estimate of the asymptotic
    ``sqrt(q (1 - q) / n) / f(xi_q)`` that needs no density estimate.

    References
    ----------
    .. [1] H. A. David, H. N. Nagaraja, *Order Statistics*, 3rd ed., Wiley, 2003, sec. 7.1.

    Examples
    --------
    >>> e = quantile_estimate(np.arange(1.0, 101.0), 0.5)
    >>> e.value, e.ci_low, e.ci_high
    (50.5, 40.0, 61.0)
    """
    c = _check_confidence(confidence)
    a = _samples(x, 2)
    bad_q = f"`q` must be a probability in (0, 1) or a 1-D array of them, got {q!r}"
    try:
        qv = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise InputError(bad_q) from None
    if qv.ndim > 1 or not np.all((qv > 0.0) & (qv < 1.0)):
        raise InputError(bad_q)
    n = a.shape[0]
    srt = np.sort(a, axis=0)
    value = np.quantile(a, qv, axis=0)
    alpha = 1.0 - c
    lo_rank = stats.binom.ppf(alpha / 2.0, n, qv).astype(np.int64)
    hi_rank = stats.binom.ppf(1.0 - alpha / 2.0, n, qv).astype(np.int64) + 1
    # Order statistic X_(r) is srt[r - 1]; ranks outside 1..n mean an unbounded side.
    lo = np.take(srt, np.clip(lo_rank - 1, 0, n - 1), axis=0)
    hi = np.take(srt, np.clip(hi_rank - 1, 0, n - 1), axis=0)
    extra = (1,) * (a.ndim - 1)
    lo = np.where(np.reshape(lo_rank >= 1, lo_rank.shape + extra), lo, -np.inf)
    hi = np.where(np.reshape(hi_rank <= n, hi_rank.shape + extra), hi, np.inf)
    se = (hi - lo) / (2.0 * _z(c))
    return Estimate(_scalar(value), _scalar(se), _scalar(lo), _scalar(hi), n, c)


def pdf_estimate(
    x: ArrayLike,
    grid: ArrayLike,
    confidence: float = 0.95,
    *,
    bw_method: str | float | None = None,
) -> Estimate:
    """Gaussian kernel density estimate on a grid, with a pointwise confidence band.

    Parameters
    ----------
    x : array_like, shape (n,)
        ``n >= 2`` independent samples of a scalar (finite, not all equal).
    grid : array_like, shape (m,)
        Points where the density is estimated, in the unit of ``x``.
    confidence : float, optional
        Level of the pointwise band, in (0, 1).
    bw_method : str, float or None, optional
        Bandwidth rule passed to :class:`scipy.stats.gaussian_kde` (None: Scott's rule).

    Returns
    -------
    Estimate
        ``value`` the density on ``grid``, shape (m,), in 1 / unit of ``x``; ``stderr`` its
        pointwise standard error; the band ``value -/+ z stderr``, clipped at 0.

    Notes
    -----
    The estimate ``f_h(y) = (1/n) sum_i K_h(y - X_i)`` is the mean of ``n`` independent
    terms, so its standard error is the sample standard deviation of the terms
    ``K_h(y - X_i)`` over ``i``, divided by ``sqrt(n)``; asymptotically this is
    ``sqrt(f(y) R(K) / (n h))`` with ``R(K) = 1 / (2 sqrt(pi))`` [1]_. The band is one for
    the smoothed density ``E{f_h(y)} = (K_h * f)(y)``: the smoothing bias, of order ``h^2
    f''(y) / 2``, is not in it. The bandwidth ``h`` is the one
    :class:`scipy.stats.gaussian_kde` chooses, and ``value`` equals its evaluation.

    References
    ----------
    .. [1] B. W. Silverman, *Density Estimation for Statistics and Data Analysis*, Chapman &
       Hall, 1986, sec. 3.3.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> e = pdf_estimate(rng.standard_normal(2000), [0.0])
    >>> bool(abs(e.value[0] - 0.3989) < 4 * e.stderr[0] + 0.01)
    True
    """
    c = _check_confidence(confidence)
    a = _samples(x, 2)
    if a.ndim != 1:
        raise InputError(f"`x` must be 1-D (samples of a scalar), got shape {a.shape}")
    if np.ptp(a) == 0.0:
        raise InputError(f"`x` must not have all samples equal for a density estimate, got all {a[0]!r}")
    y = as_finite_array("grid", grid)
    if y.ndim != 1:
        raise InputError(f"`grid` must be 1-D, got shape {y.shape}")
    try:
        kde = stats.gaussian_kde(a, bw_method=bw_method)
    except (TypeError, ValueError) as exc:
        raise InputError(
            f"`bw_method` must be 'scott', 'silverman', a positive float or None, got {bw_method!r} ({exc})"
        ) from None
    h = math.sqrt(float(kde.covariance[0, 0]))
    n = a.shape[0]
    chunk = max(1, _KDE_CHUNK_ENTRIES // max(1, y.size))

    def terms(lo: int) -> FloatArray:
        u = (y[None, :] - a[lo : lo + chunk, None]) / h
        return np.exp(-0.5 * u * u) / (h * math.sqrt(2.0 * math.pi))

    # Two passes (mean, then squared deviations) keep the variance free of cancellation.
    f = sum((terms(lo).sum(axis=0) for lo in range(0, n, chunk)), np.zeros(y.size)) / n
    ss = sum((((terms(lo) - f) ** 2).sum(axis=0) for lo in range(0, n, chunk)), np.zeros(y.size))
    se = np.sqrt(ss / (n - 1) / n)
    z = _z(c)
    return Estimate(f, se, np.maximum(f - z * se, 0.0), f + z * se, n, c)


def convergence_curve(
    x: ArrayLike,
    n_points: int = 20,
    *,
    stat: Literal["mean", "variance"] = "mean",
    confidence: float = 0.95,
    n_min: int = 10,
) -> ConvergenceCurve:
    """A statistic and its confidence interval computed on the first N samples, against N.

    Parameters
    ----------
    x : array_like, shape (n, ...)
        Samples in index order (finite), ``n >= 2``.
    n_points : int, optional
        Most numbers N of samples, spaced geometrically from ``n_min`` to ``n`` (both kept;
        duplicates after rounding are dropped), >= 2.
    stat : {"mean", "variance"}, optional
        The statistic, by :func:`mean_estimate` or :func:`variance_estimate`.
    confidence : float, optional
        Level of the intervals, in (0, 1).
    n_min : int, optional
        Smallest N (clipped to ``n``), >= 2.

    Returns
    -------
    ConvergenceCurve
        With ``n`` of shape (n_points',) and the estimates of shape (n_points', ...).

    Notes
    -----
    For a converged Monte Carlo estimate the interval width falls like ``N^(-1/2)``; a
    curve still drifting outside its own intervals means ``N`` is too small.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> cc = convergence_curve(rng.uniform(size=1000), n_points=4)
    >>> cc.n.tolist()
    [10, 46, 215, 1000]
    """
    c = _check_confidence(confidence)
    n_points = check_count("n_points", n_points, 2)
    n_min = check_count("n_min", n_min, 2)
    fns = {"mean": mean_estimate, "variance": variance_estimate}
    if stat not in fns:
        raise InputError(f"`stat` must be one of {sorted(fns)}, got {stat!r}")
    a = _samples(x, 2)
    n = a.shape[0]
    ns = np.unique(np.rint(np.geomspace(min(n_min, n), n, n_points)).astype(np.int64))
    # One estimate per point (a few dozen), each a vectorised pass over its prefix.
    ests = [fns[stat](a[:k], c) for k in ns]

    def stack(field: str) -> FloatArray:
        return np.stack([np.asarray(getattr(e, field), dtype=float) for e in ests])

    return ConvergenceCurve(ns, stack("value"), stack("stderr"), stack("ci_low"), stack("ci_high"), c, stat)


def relative_half_width(estimate: Any) -> float | FloatArray:
    """Half the interval's width over the estimate's magnitude, ``(ci_high - ci_low) / (2 |value|)``.

    Parameters
    ----------
    estimate : Estimate, CostEstimate, MultiFidelityEstimate or any object with
        ``value``, ``ci_low`` and ``ci_high`` (floats or arrays of one shape).

    Returns
    -------
    float or ndarray
        Shape of ``value``; 0 where the interval is a point, inf where only ``value`` is 0,
        NaN where the interval is undefined (too few samples).

    Examples
    --------
    >>> round(relative_half_width(Estimate(2.0, 0.1, 1.8, 2.3, 100, 0.95)), 12)
    0.125
    """
    try:
        v = np.asarray(estimate.value, dtype=float)
        w = 0.5 * (np.asarray(estimate.ci_high, dtype=float) - np.asarray(estimate.ci_low, dtype=float))
    except AttributeError:
        raise InputError(
            f"`estimate` must have value, ci_low and ci_high (an Estimate), got {type(estimate).__name__}"
        ) from None
    with np.errstate(invalid="ignore"):
        out = np.where(np.isnan(w), np.nan, relative_stderr(np.where(np.isnan(w), 0.0, w), v))
    return _scalar(out)


def precision_reached(estimate: Any, target: float) -> bool:
    """Whether every component's relative half-width is at most ``target`` (a stopping rule).

    Parameters
    ----------
    estimate : object with ``value``, ``ci_low``, ``ci_high``
        See :func:`relative_half_width`: a mean, a variance (its asymmetric interval), the
        robust cost D, a multi-fidelity estimate.
    target : float
        Largest acceptable ``(ci_high - ci_low) / (2 |value|)``, > 0 (e.g. 0.05 for +/- 5 %).

    Returns
    -------
    bool
        False while any component's interval is undefined (NaN).

    Notes
    -----
    Testing the interval's width, not the standard error, is what makes the rule apply to
    any published estimator, the variance's asymmetric interval included. Checked after
    every block of samples, the rule stops a run early with a probability of a too-wide
    final interval that grows with the number of looks; a minimum number of samples
    (e.g. :class:`~robustmbs.stochastic.StoppingRule`'s ``min_samples``) keeps it small.

    Examples
    --------
    >>> x = np.random.default_rng(0).normal(10.0, 1.0, size=400)
    >>> precision_reached(mean_estimate(x), 0.05), precision_reached(variance_estimate(x), 0.05)
    (True, False)
    """
    t = check_positive("target", target)
    r = np.asarray(relative_half_width(estimate), dtype=float)
    return bool(np.all(r <= t))
