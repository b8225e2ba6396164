"""The least-squares robust cost D(d) = E{||G_d - g*||^2}, estimated by Monte Carlo.

Everything here acts on samples already drawn: ``G`` of shape (N, n_g), one row per Monte
Carlo sample (the batch axis first), or (..., N, n_g) for several designs at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, final

import numpy as np
import numpy.typing as npt
from scipy import stats

from robustmbs._typing import ArrayLike, FloatArray
from robustmbs._validation import _fmt, check_finite
from robustmbs.errors import InputError
from robustmbs.stochastic._estimators import Estimate, mean_arrays, variance_arrays

BoolArray = npt.NDArray[np.bool_]

__all__ = ["CostDifference", "CostEstimate", "Estimate", "paired_difference", "robust_cost"]


@final
@dataclass(frozen=True, eq=False)
class CostEstimate:
    """The estimated robust cost at one design, its decomposition and diagnostics.

    Attributes
    ----------
    value : float
        ``D``, the sample mean of ``Y = ||G - g*||^2`` over the valid samples, in the squared
        unit of ``G`` (for ride comfort, m^2/s^4).
    stderr, ci_low, ci_high : float
        Standard error of ``value``, ``s_Y / sqrt(n)``, and its confidence interval (Hall's
        skewness-corrected t interval on ``Y``, see :func:`robust_cost`).
    confidence : float
        Level of every interval here.
    variance_part : float
        ``(1/n) sum_i ||G_i - mean_G||^2``, the trace of the sample covariance with the 1/n
        normalisation, so that ``value == variance_part + bias2`` exactly, up to rounding.
    bias2 : float
        ``||mean_G - g*||^2``.
    mean_G : Estimate
        Per-component sample mean of ``G``, arrays of shape (n_g,).
    var_G : Estimate
        Per-component unbiased (1/(n-1)) sample variance of ``G``, shape (n_g,), the figure a
        table such as the paper's Table 1 reports, with Bonett's interval
        (:func:`~robustmbs.stochastic.variance_estimate`); note ``variance_part == (n-1)/n *
        sum(var_G.value)``.
    n : int
        Number of valid samples (finite row, not masked as failed).
    n_failed : int
        Number of rows left out: non-finite or masked as failed.
    target : ndarray, shape (n_g,)
        The target ``g*``.
    y : ndarray, shape (N,)
        Per-sample ``Y_i = ||G_i - g*||^2``, NaN on failed rows; kept for paired comparisons
        between designs evaluated with common random numbers.
    ok : ndarray of bool, shape (N,)
        Which rows are valid.
    """

    value: float
    stderr: float
    ci_low: float
    ci_high: float
    confidence: float
    variance_part: float
    bias2: float
    mean_G: Estimate
    var_G: Estimate
    n: int
    n_failed: int
    target: FloatArray = field(repr=False)
    y: FloatArray = field(repr=False)
    ok: BoolArray = field(repr=False)

    @property
    def n_total(self) -> int:
        """Number of rows, valid or failed (N)."""
        return int(self.ok.size)


@final
@dataclass(frozen=True, eq=False)
class CostDifference:
    """``D(a) - D(b)`` estimated from the per-sample values at both designs.

    Attributes
    ----------
    value : float
        Mean of ``Y_i(a) - Y_i(b)`` over the samples valid at both designs.
    stderr, ci_low, ci_high : float
        Its standard error and confidence interval, from the paired differences: with common
        random numbers ``Y(a)`` and ``Y(b)`` are strongly correlated, so this is far tighter
        than the unpaired figures below.
    stderr_unpaired, ci_unpaired_low, ci_unpaired_high : float
        What the standard error and interval would be with independent samples at the two
        designs, ``sqrt(se_a^2 + se_b^2)``, for comparison.
    n : int
        Number of samples valid at both designs.
    confidence : float
        Level of the intervals.
    """

    value: float
    stderr: float
    ci_low: float
    ci_high: float
    stderr_unpaired: float
    ci_unpaired_low: float
    ci_unpaired_high: float
    n: int
    confidence: float

    @property
    def significant(self) -> bool:
        """Whether the paired confidence interval excludes 0 (the designs are distinguishable)."""
        return bool(self.ci_low > 0.0 or self.ci_high < 0.0)

    @property
    def variance_ratio(self) -> float:
        """``(stderr_unpaired / stderr)^2``: how many times fewer samples pairing needs."""
        if self.stderr == 0.0:
            return float("inf") if self.stderr_unpaired > 0.0 else 1.0
        return float((self.stderr_unpaired / self.stderr) ** 2)


def check_confidence(confidence: Any) -> float:
    """Return ``confidence`` as a float in (0, 1), or raise naming it."""
    c = check_finite("confidence", confidence)
    if not 0.0 < c < 1.0:
        raise InputError(f"`confidence` must be in (0, 1), got {confidence!r}")
    return c


def t_quantile(confidence: float, n: Any) -> Any:
    """Two-sided Student t quantile with ``n - 1`` degrees of freedom (NaN where n < 2)."""
    n = np.asarray(n)
    q = stats.t.ppf(0.5 + 0.5 * confidence, np.maximum(n - 1, 1))
    return np.where(n >= 2, q, np.nan)


def check_samples(
    G: ArrayLike, ok: ArrayLike | None = None, *, label: str = "`G`", lead: int = 0
) -> tuple[FloatArray, np.ndarray]:
    """Return ``G`` as floats of shape (..., N, n_g) and the mask of its valid rows.

    ``lead`` is the number of leading design axes expected before (N, n_g). With ``lead = 0``
    a 1-D ``G`` is one performance component (n_g = 1). A row is valid when all its entries
    are finite and ``ok`` (if given) is true there.
    """
    try:
        g = np.asarray(G, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{label} must be an array of real numbers, got {_fmt(G)}") from None
    if lead == 0 and g.ndim == 1:
        g = g[:, None]
    if g.ndim != lead + 2 or g.shape[-2] == 0 or g.shape[-1] == 0:
        want = "(" + "n_designs, " * lead + "N, n_g)"
        raise InputError(f"{label} must have shape {want} with N, n_g >= 1, got shape {g.shape}")
    valid = np.all(np.isfinite(g), axis=-1)
    if ok is not None:
        m = np.asarray(ok)
        if m.shape != g.shape[:-1] or not (m.dtype == bool or np.issubdtype(m.dtype, np.integer)):
            raise InputError(
                f"`ok` (the mask of valid samples) must be booleans of shape {g.shape[:-1]}, "
                f"got dtype {m.dtype} and shape {m.shape}"
            )
        valid &= m.astype(bool)
    return g, valid


def check_target(target: ArrayLike, n_g: int, *, source: str = "G") -> FloatArray:
    """Return the target as floats (n_g,), or raise naming the expected length."""
    try:
        t = np.atleast_1d(np.asarray(target, dtype=float))
    except (TypeError, ValueError):
        raise InputError(
            f"`target` must be an array of {n_g} real numbers, got {_fmt(target)}"
        ) from None
    if t.shape != (n_g,):
        raise InputError(
            f"`target` must have length {n_g} (n_g, the number of performance components, "
            f"the columns of {source}), got shape {t.shape}: {_fmt(t)}"
        )
    if not np.all(np.isfinite(t)):
        raise InputError(f"`target` must be finite, got {_fmt(t)}")
    return t


def cost_arrays(
    g: FloatArray, valid: np.ndarray, target: FloatArray, confidence: float
) -> dict[str, Any]:
    """Cost statistics of several designs at once, vectorised over the leading axes.

    ``g`` has shape (..., N, n_g), ``valid`` (..., N). Returns arrays with the leading shape
    (scalar quantities) or leading shape + (n_g,) (per-component ones). The means, variances
    and their intervals come from the stochastic layer's one implementation
    (:func:`~robustmbs.stochastic._estimators.mean_arrays`,
    :func:`~robustmbs.stochastic._estimators.variance_arrays`), so that they equal
    :func:`~robustmbs.stochastic.mean_estimate` and
    :func:`~robustmbs.stochastic.variance_estimate` on the valid rows.
    """
    n = valid.sum(axis=-1)
    n1 = np.maximum(n, 1)[..., None]
    w = valid[..., None]

    # Failed rows become zeros before any sum, so a NaN never enters a statistic.
    dev = np.where(w, g - target, 0.0)
    y = np.where(valid, np.sum(dev * dev, axis=-1), np.nan)
    # D is the mean of the right-skewed Y: Hall's skewness-corrected t interval (see
    # robust_cost's Notes), its standard error s_Y / sqrt(n) as for any mean.
    D, D_se, D_lo, D_hi = (v[..., 0] for v in mean_arrays(y[..., None], valid, confidence, "hall"))
    mean, mean_se, mean_lo, mean_hi = mean_arrays(g, valid, confidence, "t")
    var_u, var_se, var_lo, var_hi = variance_arrays(g, valid, confidence, "bonett")

    c = np.where(w, g - np.where(np.isnan(mean), 0.0, mean)[..., None, :], 0.0)
    var_n = (c * c).sum(axis=-2) / n1
    variance_part = var_n.sum(axis=-1)
    bias2 = ((mean - target) ** 2).sum(axis=-1)
    none = n < 1
    variance_part = np.where(none, np.nan, variance_part)
    return {
        "D": D,
        "D_se": D_se,
        "D_lo": D_lo,
        "D_hi": D_hi,
        "variance_part": variance_part,
        "bias2": bias2,
        "mean": mean,
        "mean_se": mean_se,
        "mean_lo": mean_lo,
        "mean_hi": mean_hi,
        "var": var_u,
        "var_se": var_se,
        "var_lo": var_lo,
        "var_hi": var_hi,
        "n": n,
        "n_failed": valid.shape[-1] - n,
        "y": y,
    }


def estimate_at(
    arrays: dict[str, Any], index: tuple[int, ...], valid: np.ndarray, target: FloatArray,
    confidence: float,
) -> CostEstimate:
    """The :class:`CostEstimate` of one design out of :func:`cost_arrays`' output."""

    def vec(key: str) -> FloatArray:
        a = np.array(arrays[key][index], dtype=float)
        a.setflags(write=False)
        return a

    n = int(arrays["n"][index])
    y = vec("y")
    ok = np.array(valid[index], dtype=bool)
    ok.setflags(write=False)
    t = np.array(target, dtype=float)
    t.setflags(write=False)
    return CostEstimate(
        value=float(arrays["D"][index]),
        stderr=float(arrays["D_se"][index]),
        ci_low=float(arrays["D_lo"][index]),
        ci_high=float(arrays["D_hi"][index]),
        confidence=confidence,
        variance_part=float(arrays["variance_part"][index]),
        bias2=float(arrays["bias2"][index]),
        mean_G=Estimate(vec("mean"), vec("mean_se"), vec("mean_lo"), vec("mean_hi"), n, confidence),
        var_G=Estimate(vec("var"), vec("var_se"), vec("var_lo"), vec("var_hi"), n, confidence),
        n=n,
        n_failed=int(arrays["n_failed"][index]),
        target=t,
        y=y,
        ok=ok,
    )


def robust_cost(
    G: ArrayLike,
    target: ArrayLike,
    *,
    confidence: float = 0.95,
    ok: ArrayLike | None = None,
) -> CostEstimate:
    """Estimate the robust cost ``D = E{||G - g*||^2}`` from Monte Carlo samples of ``G``.

    Parameters
    ----------
    G : array_like, shape (N, n_g)
        One row per Monte Carlo sample of the performance vector (a 1-D array is one
        component). A row with a non-finite entry is a failed sample: it is left out of every
        statistic and counted in ``n_failed``.
    target : array_like, shape (n_g,)
        The deterministic target performance ``g*`` (the reference vehicle: zeros).
    confidence : float, default 0.95
        Level of the confidence intervals, in (0, 1).
    ok : array_like of bool, shape (N,), optional
        Mask of the valid samples, for a solver that reports failure by status rather than by
        NaN; rows where it is false are failed too.

    Returns
    -------
    CostEstimate
        ``D``, its standard error and interval, the split ``D = variance_part + bias2``, the
        per-component mean and variance of ``G`` with intervals, ``n`` and ``n_failed``.
        Where fewer than two samples are valid the quantities that need them are NaN.

    Notes
    -----
    With ``n`` valid samples ``G_i`` and ``Y_i = ||G_i - g*||^2``, the paper's Eq. (6),
    ``D = E{||G - E G||^2} + ||g* - E G||^2``, is estimated by

    .. math:: \\hat D = \\frac1n \\sum_i Y_i
              = \\frac1n \\sum_i \\|G_i - \\bar G\\|^2 + \\|\\bar G - g^*\\|^2 ,

    an identity that holds exactly on the estimates when the variance part uses the 1/n
    normalisation (the cross term vanishes since ``sum_i (G_i - Gbar) = 0``); ``var_G``
    reports the unbiased 1/(n-1) per-component variance instead.

    ``D`` is a mean, so by the central limit theorem its standard error is ``s_Y / sqrt(n)``
    exactly as :func:`~robustmbs.stochastic.mean_estimate`'s on ``Y``. ``Y`` is a sum of
    squares and right-skewed (an exponential law when ``g*`` is the mean of two normal
    components), and Student's interval on it covers 0.92 at n = 16 and 0.93 at n = 50,
    missing mostly below the truth. The interval is therefore Hall's skewness-corrected t
    interval [2]_ (``mean_estimate(Y, method="hall")``), equal to Student's when ``Y`` is
    symmetric. Measured by benchmarks/bench_coverage.py at n = 16, 50, 200 (4000
    replications, ``g*`` one standard deviation below the mean of two components): 0.945-0.957
    for normal ``G`` (Student: 0.924 at n = 16), 0.932-0.950 for Gamma(4) and 0.920-0.936
    for lognormal(0, 0.5) ``G`` (Student: 0.893 and 0.862 at n = 16).
    :func:`paired_difference` uses the same rule on ``Y(a) - Y(b)``, which holds for normal
    ``G`` (0.951-0.955) but not at n = 16 under skew (0.895 for Gamma(4), 0.844 for
    lognormal ``G``; 0.93-0.94 at n = 200).

    ``mean_G`` is :func:`~robustmbs.stochastic.mean_estimate` (Student t) and ``var_G``
    :func:`~robustmbs.stochastic.variance_estimate` (Bonett's log-scale interval [3]_, with
    the exact ``Var(s^2) = sigma^4 (kappa - (n-3)/(n-1)) / n`` and Bonett's kurtosis estimate
    as standard error) on the valid rows. Leaving failed samples out is unbiased only if
    failure is independent of ``G``; ``n_failed`` says how much it matters.

    References
    ----------
    .. [1] A. Batou, C. Soize, "Robust design in multibody dynamics - application to
       vehicle ride-comfort optimization", Eqs. (5)-(6).
    .. [2] P. Hall, "On the removal of skewness by transformation", *J. R. Statist. Soc. B*
       54 (1992) 221-228.
    .. [3] D. G. Bonett, "Approximate confidence interval for standard deviation of
       nonnormal distributions", *Comput. Stat. Data Anal.* 50 (2006) 775-782.

    Examples
    --------
    >>> G = np.array([[0.8, 0.9], [0.7, 1.0], [0.9, np.nan], [0.6, 0.8]])
    >>> c = robust_cost(G, [0.0, 0.0])
    >>> c.n, c.n_failed
    (3, 1)
    >>> bool(np.isclose(c.value, c.variance_part + c.bias2))
    True
    >>> round(c.value, 4)
    1.3133
    """
    confidence = check_confidence(confidence)
    g, valid = check_samples(G, ok)
    t = check_target(target, g.shape[-1])
    arrays = cost_arrays(g, valid, t, confidence)
    return estimate_at(arrays, (), valid, t, confidence)


def paired_difference(
    a: CostEstimate, b: CostEstimate, *, confidence: float | None = None
) -> CostDifference:
    """Estimate ``D(a) - D(b)`` from two cost estimates made on the same samples.

    Parameters
    ----------
    a, b : CostEstimate
        Estimates at two designs from the same ``N`` sample seeds (common random numbers:
        row ``i`` of both comes from sample ``i``).
    confidence : float, optional
        Level of the intervals; default that of ``a``.

    Returns
    -------
    CostDifference
        The difference, its paired standard error and interval, and the unpaired ones for
        comparison.

    Notes
    -----
    With ``Delta_i = Y_i(a) - Y_i(b)`` over the ``n`` samples valid at both designs, the
    difference is ``mean(Delta)`` with standard error ``s_Delta / sqrt(n)`` and Hall's
    skewness-corrected t interval, as for ``D`` itself (:func:`robust_cost`). Since
    ``Var(Delta) = Var Y(a) + Var Y(b) - 2 Cov(Y(a), Y(b))``, the positive correlation that
    common random numbers give between nearby designs is what makes it small. Where a sample
    failed at one design only, it is left out of the difference, which then differs slightly
    from ``a.value - b.value``.

    Examples
    --------
    >>> xi = np.random.default_rng(0).standard_normal((400, 1))
    >>> ca = robust_cost(1.0 + 0.3 * xi, [0.0])
    >>> cb = robust_cost(1.1 + 0.3 * xi, [0.0])
    >>> diff = paired_difference(ca, cb)
    >>> diff.significant, bool(diff.stderr < diff.stderr_unpaired / 5)
    (True, True)
    """
    for name, c in (("a", a), ("b", b)):
        if not isinstance(c, CostEstimate):
            raise InputError(f"`{name}` must be a CostEstimate, got {type(c).__name__}")
    if a.ok.shape != b.ok.shape:
        raise InputError(
            f"`a` and `b` must come from the same samples (common random numbers), got "
            f"N = {a.ok.size} and N = {b.ok.size}"
        )
    conf = a.confidence if confidence is None else check_confidence(confidence)
    both = a.ok & b.ok
    n = int(both.sum())
    delta = np.where(both, a.y, 0.0) - np.where(both, b.y, 0.0)
    # The same rule as D itself: a mean, its standard error s_Delta / sqrt(n), Hall's
    # skewness-corrected t interval (a difference of skewed Y is skewed too).
    value, se, lo, hi = (float(v[0]) for v in mean_arrays(delta[:, None], both, conf, "hall"))
    se_u = float(np.hypot(a.stderr, b.stderr))
    # The unpaired interval is the one for a.value - b.value from independent runs; the
    # smaller sample count of the two sets its quantile.
    q_u = float(t_quantile(conf, min(a.n, b.n)))
    dv = a.value - b.value
    return CostDifference(
        value=value,
        stderr=se,
        ci_low=lo,
        ci_high=hi,
        stderr_unpaired=se_u,
        ci_unpaired_low=dv - q_u * se_u,
        ci_unpaired_high=dv + q_u * se_u,
        n=n,
        confidence=conf,
    )
