"""The robust cost D and the statistics of G from an expensive path sharpened by a cheap one.

The paper's method, the nonlinear time integration, is the high-fidelity path; the frequency
path on the same samples is the low-fidelity one (it agrees within a percent, with a
correlation near 1), and it is cheap enough to run on many more samples. This module turns
``n`` paired rows and ``m`` extra cheap rows into control-variate estimates of ``D``, of the
mean and of the variance of each component of ``G``
(:func:`~robustmbs.stochastic.multifidelity_mean`,
:func:`~robustmbs.stochastic.multifidelity_variance`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import final

import numpy as np

from robustmbs._typing import ArrayLike, FloatArray
from robustmbs.design._cost import check_confidence, check_samples, check_target
from robustmbs.errors import InputError
from robustmbs.stochastic._multifidelity import (
    MultiFidelityEstimate,
    multifidelity_mean,
    multifidelity_variance,
)

__all__ = ["MultiFidelityCost", "multifidelity_cost"]


@final
@dataclass(frozen=True, eq=False)
class MultiFidelityCost:
    """Control-variate estimates of the robust cost and of the statistics of ``G``.

    Attributes
    ----------
    D : MultiFidelityEstimate
        The robust cost ``E{||G_hi - g*||^2}`` (scalar fields), in the squared unit of ``G``;
        ``D.plain`` is the high-fidelity rows' own mean of ``Y`` (Student t interval).
    mean_G : MultiFidelityEstimate
        Per-component mean of ``G_hi``, fields of shape (n_g,).
    var_G : MultiFidelityEstimate
        Per-component variance of ``G_hi`` (unbiased), fields of shape (n_g,).
    n_failed : int
        Paired rows left out (non-finite at either fidelity).
    m_failed : int
        Extra low-fidelity rows left out (non-finite).
    target : ndarray, shape (n_g,)
        The target ``g*``.
    """

    D: MultiFidelityEstimate
    mean_G: MultiFidelityEstimate
    var_G: MultiFidelityEstimate
    n_failed: int
    m_failed: int
    target: FloatArray = field(repr=False)


def multifidelity_cost(
    G_hi: ArrayLike,
    G_lo: ArrayLike,
    G_lo_extra: ArrayLike | None,
    target: ArrayLike,
    *,
    confidence: float = 0.95,
) -> MultiFidelityCost:
    """Estimate ``D``, ``E G`` and ``Var G`` of the expensive path with the cheap one's help.

    Parameters
    ----------
    G_hi : array_like, shape (n, n_g)
        The expensive (high-fidelity) performance on ``n`` samples; a 1-D array is one
        component.
    G_lo : array_like, shape (n, n_g)
        The cheap path on the same ``n`` samples, row by row.
    G_lo_extra : array_like, shape (m, n_g) or None
        The cheap path on ``m`` further samples, independent of the paired ones.
    target : array_like, shape (n_g,)
        The target ``g*``.
    confidence : float, default 0.95
        Level of the intervals, in (0, 1).

    Returns
    -------
    MultiFidelityCost

    Notes
    -----
    ``D`` is the mean of ``Y = ||G - g*||^2``, so its control variate is the cheap
    ``Y_lo = ||G_lo - g*||^2`` of the same rows: :func:`multifidelity_mean` on ``(Y_hi,
    Y_lo, Y_lo_extra)``, exactly unbiased (leave-one-out coefficients). A row failed at
    either fidelity is left out of the pairs, a failed extra row out of the extras; as for
    :func:`robust_cost` this is unbiased only if failure is independent of ``G``. The
    variance reduction factor and the equivalent number of expensive samples are in each
    estimate (``D.variance_reduction``, ``D.n_equivalent``).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> G = rng.normal(0.8, 0.07, size=(216, 2))
    >>> lo = G * (1.0 + 0.005 * rng.standard_normal((216, 2)))
    >>> c = multifidelity_cost(G[:16], lo[:16], lo[16:], [0.0, 0.0])
    >>> bool(c.D.variance_reduction > 5), c.D.n, c.D.m
    (True, 16, 200)
    """
    conf = check_confidence(confidence)
    hi, ok_hi = check_samples(G_hi, label="`G_hi`")
    lo, ok_lo = check_samples(G_lo, label="`G_lo`")
    if hi.shape != lo.shape:
        raise InputError(
            f"`G_lo` must have the shape of `G_hi` (the same samples, row by row), got "
            f"{lo.shape} and {hi.shape}"
        )
    n_g = hi.shape[1]
    t = check_target(target, n_g, source="G_hi")
    # no further low-fidelity rows (None, or none left: a study whose time-domain samples are
    # all its table's samples) is the paired control variate alone
    if G_lo_extra is None or np.shape(G_lo_extra)[:1] == (0,):
        ex, ok_ex = np.empty((0, n_g)), np.empty(0, dtype=bool)
    else:
        ex, ok_ex = check_samples(G_lo_extra, label="`G_lo_extra`")
        if ex.shape[1] != n_g:
            raise InputError(
                f"`G_lo_extra` must have {n_g} columns (those of `G_hi`), got shape {ex.shape}"
            )
    both = ok_hi & ok_lo
    hi, lo, ex_ok = hi[both], lo[both], ex[ok_ex]
    if hi.shape[0] < 4:
        raise InputError(
            f"`G_hi` and `G_lo` must have at least 4 rows valid at both fidelities, got {hi.shape[0]}"
        )

    def y(g: FloatArray) -> FloatArray:
        return np.sum((g - t) ** 2, axis=1)

    frozen = np.array(t)
    frozen.setflags(write=False)
    extra = ex_ok if ex_ok.shape[0] else None
    return MultiFidelityCost(
        D=multifidelity_mean(y(hi), y(lo), None if extra is None else y(extra), conf),
        mean_G=multifidelity_mean(hi, lo, extra, conf),
        var_G=multifidelity_variance(hi, lo, extra, conf),
        n_failed=int((~both).sum()),
        m_failed=int((~ok_ex).sum()),
        target=frozen,
    )
