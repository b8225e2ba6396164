"""Estimators over randomised replicates (randomised quasi-Monte Carlo, replicated LHS).

The points of one Latin hypercube or one scrambled Sobol' design are not independent, so the
independent-sample standard error ``s / sqrt(N)`` does not describe the error of their mean
(it overstates it for a smooth integrand, and nothing bounds it in general). ``R`` independent
randomisations of the design (:class:`~robustmbs.stochastic.ReplicatedSampler`) give ``R``
independent, unbiased estimates; their spread is the error estimate, with a Student-t
interval of ``R - 1`` degrees of freedom (``scipy.integrate.qmc_quad``'s pattern).

:func:`replicate_mean` is that pattern for a mean (and so for the robust cost ``D``, the mean
of ``Y = ||G - g*||^2``); :func:`replicate_variance` estimates a variance without bias from the
replicates' moments, with a delete-one-replicate jackknife standard error.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import stats

from robustmbs._typing import ArrayLike, FloatArray
from robustmbs.errors import InputError
from robustmbs.stochastic._estimators import Estimate

__all__ = ["replicate_mean", "replicate_variance"]


def _check(y: ArrayLike, replicate: ArrayLike, confidence: Any) -> tuple[FloatArray, np.ndarray, float]:
    try:
        a = np.asarray(y, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError(f"`y` must be an array of real numbers, got {type(y).__name__}: {err}") from None
    r = np.asarray(replicate)
    if a.ndim < 1 or r.ndim != 1 or r.shape[0] != a.shape[0]:
        raise InputError(f"`replicate` must be a 1-D array of one label per row of `y` ({a.shape[:1]} rows), "
                         f"got shape {r.shape}")
    if r.size and not np.issubdtype(r.dtype, np.integer):
        raise InputError(f"`replicate` must hold integer labels, got dtype {r.dtype}")
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float)) or not 0 < confidence < 1:
        raise InputError(f"`confidence` must be in (0, 1), got {confidence!r}")
    return a, r, float(confidence)


def _replicate_moments(a: FloatArray, r: np.ndarray, c: FloatArray) -> tuple[FloatArray, FloatArray, int]:
    """Per replicate with a valid row: the mean of ``a - c`` and of its square, (R', ...) each,
    and the valid rows used. A row is valid where every entry is finite."""
    good = np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1)
    m1, m2 = [], []
    for lab in np.unique(r[good]):
        x = a[good & (r == lab)] - c
        m1.append(x.mean(axis=0))
        m2.append((x * x).mean(axis=0))
    shape = a.shape[1:]
    if not m1:
        return np.empty((0, *shape)), np.empty((0, *shape)), 0
    return np.stack(m1), np.stack(m2), int(good.sum())


def _interval(value: FloatArray, se: FloatArray, dof: int, confidence: float, n: int) -> Estimate:
    q = stats.t.ppf(0.5 + confidence / 2, dof) if dof >= 1 else np.nan
    value, se = np.asarray(value, float), np.asarray(se, float)
    lo, hi = value - q * se, value + q * se

    def s(x: Any) -> Any:
        return float(x) if np.ndim(x) == 0 else x

    return Estimate(s(value), s(se), s(lo), s(hi), n, confidence)


def replicate_mean(y: ArrayLike, replicate: ArrayLike, confidence: float = 0.95) -> Estimate:
    """The mean of ``y`` from independent replicates, its error from their spread.

    Parameters
    ----------
    y : array_like, shape (N, ...)
        Per-sample values; a row with a non-finite entry (a failed sample) is left out.
    replicate : array_like of int, shape (N,)
        The replicate of each row (:meth:`ReplicatedSampler.replicate_of`).
    confidence : float
        Level of the interval.

    Returns
    -------
    Estimate
        ``value`` the mean of the ``R`` replicate means (replicates whose rows all failed are
        left out), ``stderr`` their standard deviation (ddof 1) over ``sqrt(R)``, the interval
        ``value +/- t_{R-1} stderr``; ``n`` the valid rows. NaN with fewer than 2 replicates.

    Notes
    -----
    With equal replicate sizes and no failure this is the plain mean of ``y``; only the
    error differs from the independent-sample one.

    Examples
    --------
    >>> e = replicate_mean([1.0, 3.0, 2.0, 6.0], [0, 0, 1, 1])
    >>> e.value, e.stderr
    (3.0, 1.0)
    """
    a, r, conf = _check(y, replicate, confidence)
    m1, _, n = _replicate_moments(a, r, np.zeros(a.shape[1:]))
    R = m1.shape[0]
    if R < 2:
        nan = np.full(a.shape[1:], np.nan)
        return _interval(nan, nan, 0, conf, n)
    return _interval(m1.mean(axis=0), m1.std(axis=0, ddof=1) / np.sqrt(R), R - 1, conf, n)


def _unbiased_variance(m1: FloatArray, m2: FloatArray) -> FloatArray:
    # sigma^2 = E[y^2] - mu^2: E[y^2] by the mean of the replicates' mean squares, mu^2 by the
    # mean of the products of two different replicates' means (independent, so unbiased), even
    # though one replicate's points are not independent of each other.
    R = m1.shape[0]
    s1 = m1.sum(axis=0)
    cross = (s1 * s1 - (m1 * m1).sum(axis=0)) / (R * (R - 1))
    return m2.mean(axis=0) - cross


def replicate_variance(y: ArrayLike, replicate: ArrayLike, confidence: float = 0.95) -> Estimate:
    """The variance of ``y`` from independent replicates, unbiased, with a jackknife error.

    Parameters
    ----------
    y : array_like, shape (N, ...)
        Per-sample values; a row with a non-finite entry is left out.
    replicate : array_like of int, shape (N,)
        The replicate of each row.
    confidence : float
        Level of the interval.

    Returns
    -------
    Estimate
        ``value`` the estimate below, ``stderr`` the delete-one-replicate jackknife's, the
        interval ``value +/- t_{R-1} stderr``. NaN with fewer than 3 replicates (the jackknife
        needs the estimate on ``R - 1 >= 2`` of them).

    Notes
    -----
    With ``a_r`` and ``b_r`` the mean of ``y`` and of ``y^2`` over replicate ``r``,

    .. math:: \\hat\\sigma^2 = \\frac1R \\sum_r b_r - \\frac{1}{R(R-1)} \\sum_{r \\ne s} a_r a_s,

    exactly unbiased for any randomised design whose points are each uniform on the cube
    (``E b_r = sigma^2 + mu^2`` and ``E a_r a_s = mu^2`` for independent replicates), where
    each replicate's own sample variance is biased by its points' dependence. The values are
    centred on their mean first, which leaves the estimate unchanged (it is
    shift-invariant) and avoids cancellation.

    Examples
    --------
    >>> e = replicate_variance([0.0, 2.0, 1.0, 3.0], [0, 0, 1, 1])
    >>> round(e.value, 12)  # (2 + 5) / 2 - (1 * 2 + 2 * 1) / 2
    1.5
    """
    a, r, conf = _check(y, replicate, confidence)
    good = np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1)
    c = a[good].mean(axis=0) if good.any() else np.zeros(a.shape[1:])
    m1, m2, n = _replicate_moments(a, r, c)
    R = m1.shape[0]
    nan = np.full(a.shape[1:], np.nan)
    if R < 2:
        return _interval(nan, nan, 0, conf, n)
    value = _unbiased_variance(m1, m2)
    if R < 3:
        return _interval(value, nan, 0, conf, n)
    keep = ~np.eye(R, dtype=bool)
    loo = np.stack([_unbiased_variance(m1[keep[k]], m2[keep[k]]) for k in range(R)])
    se = np.sqrt((R - 1) / R * np.sum((loo - loo.mean(axis=0)) ** 2, axis=0))
    return _interval(value, se, R - 1, conf, n)
