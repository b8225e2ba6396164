"""Global sensitivity: first-order and total Sobol indices of groups of germs, by pick-freeze.

Every random input of a :class:`~robustmbs.stochastic.ParameterSpace` is a transform of its
own block of independent uniform germs (:attr:`ParameterSpace.germ_slices`), so a group of
uncertain inputs is a set of germ columns and the Sobol indices of the inputs are those of
the germs. :func:`pick_freeze_germs` builds the germ matrices ``A``, ``B`` and ``AB_g`` (``A``
with the columns of group ``g`` taken from ``B``) for any sampler; the user evaluates the
model on them (``N (2 + n_groups)`` runs) and :func:`sobol_indices` turns the outputs into the
indices with their intervals.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, final

import numpy as np
from scipy import stats

from robustmbs._typing import ArrayLike, FloatArray
from robustmbs._validation import _fmt, as_finite_array, check_count, check_in_range, check_seed
from robustmbs.errors import InputError
from robustmbs.stochastic._estimators import Estimate, _scalar
from robustmbs.stochastic._parameters import ParameterSpace
from robustmbs.stochastic._samplers import MonteCarloSampler, Sampler

__all__ = ["PickFreezeDesign", "SobolIndices", "germ_groups", "pick_freeze_germs", "sobol_indices"]


@final
@dataclass(frozen=True, eq=False)
class PickFreezeDesign:
    """The germ matrices of a pick-freeze (Saltelli) design.

    Attributes
    ----------
    A, B : ndarray, shape (N, n_germs)
        Two independent germ blocks inside (0, 1).
    AB : ndarray, shape (n_groups, N, n_germs)
        ``AB[g]`` is ``A`` with the columns of group ``g`` taken from ``B``.
    names : tuple of str
        The groups' names, in the order of ``AB``.
    columns : tuple of ndarray of int
        Each group's germ columns.
    """

    A: FloatArray = field(repr=False)
    B: FloatArray = field(repr=False)
    AB: FloatArray = field(repr=False)
    names: tuple[str, ...]
    columns: tuple[np.ndarray, ...] = field(repr=False)

    @property
    def n_evaluations(self) -> int:
        """Model runs the design needs: ``N (2 + n_groups)``."""
        return int(self.A.shape[0] * (2 + len(self.names)))


@final
@dataclass(frozen=True, eq=False)
class SobolIndices:
    """First-order and total Sobol indices of groups of inputs, with intervals.

    Attributes
    ----------
    names : tuple of str
        The groups, in the order of the first axis of the estimates.
    first : Estimate
        First-order indices ``S_g = Var(E{Y | X_g}) / Var Y``, shape (n_groups, ...) (the
        trailing shape of one output sample), with standard errors and intervals.
    total : Estimate
        Total indices ``T_g = E{Var(Y | X_~g)} / Var Y``, same shape.
    variance : float or ndarray
        ``Var Y`` estimated on the ``2 N`` rows of ``A`` and ``B``, shape of one output.
    n : int
        Rows ``N`` of the design.
    confidence : float
        Level of the intervals.
    """

    names: tuple[str, ...]
    first: Estimate
    total: Estimate
    variance: float | FloatArray
    n: int
    confidence: float

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """``{name: {"first": ..., "first_ci": [lo, hi], "total": ..., "total_ci": [...]}}``,
        JSON-able (lists for multi-component outputs)."""

        def py(a: Any) -> Any:
            a = np.asarray(a, dtype=float)
            return float(a) if a.ndim == 0 else a.tolist()

        out = {}
        for k, name in enumerate(self.names):
            out[name] = {
                "first": py(np.asarray(self.first.value)[k]),
                "first_ci": [py(np.asarray(self.first.ci_low)[k]), py(np.asarray(self.first.ci_high)[k])],
                "total": py(np.asarray(self.total.value)[k]),
                "total_ci": [py(np.asarray(self.total.ci_low)[k]), py(np.asarray(self.total.ci_high)[k])],
            }
        return out


def _columns(name: str, spec: Any, n_germs: int) -> np.ndarray:
    if isinstance(spec, slice):
        cols = np.arange(n_germs)[spec]
    else:
        try:
            cols = np.atleast_1d(np.asarray(spec))
        except (TypeError, ValueError):
            cols = np.array([object()])
        if cols.dtype == object or not np.issubdtype(cols.dtype, np.integer) or cols.ndim != 1:
            raise InputError(
                f"`groups[{name!r}]` must be a slice or a sequence of germ column indices, got {_fmt(spec)}"
            )
    if cols.size == 0 or cols.min() < 0 or cols.max() >= n_germs or np.unique(cols).size != cols.size:
        raise InputError(
            f"`groups[{name!r}]` must name distinct germ columns in 0..{n_germs - 1}, got {_fmt(spec)}"
        )
    return cols.astype(np.int64)


def germ_groups(
    space: ParameterSpace, groups: Mapping[str, Sequence[str]] | None = None
) -> dict[str, np.ndarray]:
    """Germ columns of groups of a parameter space's inputs.

    Parameters
    ----------
    space : ParameterSpace
    groups : mapping of str to sequence of str, optional
        Group name to the names of the inputs (random inputs or random design parameters) it
        holds. None: one group per input that has germs, named after it.

    Returns
    -------
    dict of str to ndarray of int
        The germ columns of each group, as :func:`pick_freeze_germs` takes them.

    Examples
    --------
    >>> from robustmbs.stochastic import Gamma
    >>> space = ParameterSpace(random={"k": Gamma(mean=1.0, cov=0.1), "c": Gamma(mean=2.0, cov=0.1)})
    >>> {k: v.tolist() for k, v in germ_groups(space).items()}
    {'k': [0], 'c': [1]}
    >>> germ_groups(space, {"both": ["k", "c"]})["both"].tolist()
    [0, 1]
    """
    if not isinstance(space, ParameterSpace):
        raise InputError(f"`space` must be a ParameterSpace, got {_fmt(space)}")
    slices = space.germ_slices
    if groups is None:
        return {name: np.arange(s.start, s.stop) for name, s in slices.items() if s.stop > s.start}
    if not isinstance(groups, Mapping) or not groups:
        raise InputError(f"`groups` must be a non-empty mapping of group names to input names, got {_fmt(groups)}")
    out: dict[str, np.ndarray] = {}
    for gname, members in groups.items():
        if isinstance(members, str) or not isinstance(members, Sequence) or not members:
            raise InputError(f"`groups[{gname!r}]` must be a non-empty list of input names, got {_fmt(members)}")
        unknown = [m for m in members if m not in slices]
        if unknown:
            raise InputError(
                f"`groups[{gname!r}]` names inputs not in the space: {unknown}; expected some of {sorted(slices)}"
            )
        cols = np.concatenate([np.arange(slices[m].start, slices[m].stop) for m in members])
        if cols.size == 0:
            raise InputError(f"`groups[{gname!r}]` holds only deterministic inputs (no germs): {list(members)}")
        out[gname] = cols.astype(np.int64)
    return out


def pick_freeze_germs(
    n: int,
    groups: Mapping[str, Any],
    *,
    n_germs: int,
    seed: int,
    sampler: Sampler | None = None,
) -> PickFreezeDesign:
    """Germ matrices ``A``, ``B`` and ``AB_g`` of a pick-freeze design over groups of germs.

    Parameters
    ----------
    n : int
        Rows ``N`` of each matrix, >= 2.
    groups : mapping of str to slice or sequence of int
        Group name to its germ columns (e.g. :func:`germ_groups`); groups may overlap.
    n_germs : int
        Germs per sample (``ParameterSpace.n_germs``, plus any germs of the caller's own, such
        as a road's, appended after them).
    seed : int
        The study's seed, >= 0.
    sampler : Sampler, optional
        Where the germs come from (default plain Monte Carlo). It draws ``2 n_germs`` germs
        per row; ``A`` is the first ``n_germs`` columns and ``B`` the others, so a Sobol'
        sampler gives Saltelli's quasi-random design.

    Returns
    -------
    PickFreezeDesign

    Notes
    -----
    With :class:`MonteCarloSampler`, row ``i`` of ``A`` is the germ vector of the study's
    own sample ``i`` (its generator's first ``n_germs`` draws), so the rows of ``A`` are the
    study's ordinary samples and ``B``'s the next draws of the same streams.

    Examples
    --------
    >>> d = pick_freeze_germs(8, {"x1": [0], "x23": slice(1, 3)}, n_germs=3, seed=1)
    >>> d.AB.shape, d.n_evaluations
    ((2, 8, 3), 32)
    >>> bool(np.all(d.AB[1][:, 1:] == d.B[:, 1:]) and np.all(d.AB[1][:, 0] == d.A[:, 0]))
    True
    """
    n = check_count("n", n, 2)
    n_germs = check_count("n_germs", n_germs, 1)
    seed = check_seed("seed", seed)
    sampler = MonteCarloSampler() if sampler is None else sampler
    if not isinstance(sampler, Sampler):
        raise InputError(f"`sampler` must be a sampler (MonteCarloSampler, ...), got {_fmt(sampler)}")
    if not isinstance(groups, Mapping) or not groups:
        raise InputError(f"`groups` must be a non-empty mapping of names to germ columns, got {_fmt(groups)}")
    names = tuple(str(k) for k in groups)
    cols = tuple(_columns(name, spec, n_germs) for name, spec in zip(names, groups.values(), strict=True))
    u = sampler.uniforms(seed, np.arange(n), 2 * n_germs)
    A, B = np.ascontiguousarray(u[:, :n_germs]), np.ascontiguousarray(u[:, n_germs:])
    AB = np.repeat(A[None], len(names), axis=0)
    for g, c in enumerate(cols):
        AB[g][:, c] = B[:, c]
    for a in (A, B, AB):
        a.setflags(write=False)
    return PickFreezeDesign(A, B, AB, names, cols)


def sobol_indices(
    f_A: ArrayLike,
    f_B: ArrayLike,
    f_AB: ArrayLike,
    *,
    names: Sequence[str] | None = None,
    confidence: float = 0.95,
) -> SobolIndices:
    """First-order (Saltelli 2010) and total (Jansen) Sobol indices with asymptotic intervals.

    Parameters
    ----------
    f_A, f_B : array_like, shape (N, ...)
        The model's output on the rows of ``A`` and ``B`` (finite; trailing axes are separate
        outputs, e.g. the components of G).
    f_AB : array_like, shape (n_groups, N, ...)
        The output on ``AB_g``, group by group.
    names : sequence of str, optional
        The groups' names (default "0", "1", ...), e.g. ``PickFreezeDesign.names``.
    confidence : float, optional
        Level of the intervals, in (0, 1).

    Returns
    -------
    SobolIndices

    Notes
    -----
    With ``V`` the variance of the ``2N`` outputs of ``A`` and ``B`` (divisor ``2N``),
    Saltelli et al.'s first-order estimator [1]_ and Jansen's total one [2]_ are

    .. math:: S_g = \\frac{1}{N V} \\sum_j \\big(f(B)_j - f_0\\big) \\big(f(AB_g)_j - f(A)_j\\big), \\qquad
              T_g = \\frac{1}{2 N V} \\sum_j \\big(f(A)_j - f(AB_g)_j\\big)^2 ,

    with ``f0`` the mean of all ``N (2 + n_groups)`` outputs: centring the first-order
    estimator keeps it consistent (``E f(AB_g) = E f(A)``) and takes away the part of its
    variance that grows with the output's mean (without it, an output of mean 0.42 and
    standard deviation 0.03 gave a first-order index of 2.1 [-1.7, 6.0] at N = 64); the
    indices are then invariant to adding a constant to the output, as SALib's centred ones.
    Each is a ratio of means over the independent rows ``j``, so the delta method gives its
    standard error from the rows' influence values ``psi_j = (a_j - abar) / V - S (v_j -
    V) / V`` (``a_j`` the summand, ``v_j = ((f(A)_j - fbar)^2 + (f(B)_j - fbar)^2) / 2``, ``fbar``
    the mean of the ``2N`` outputs of ``A`` and ``B``),
    ``se = sd(psi) / sqrt(N)`` (the estimated centres ``f0`` and ``fbar`` add no term to ``psi``:
    the summands' derivatives in them have means ``-E(f(AB_g) - f(A)) = 0`` and
    ``-E(f - E f) = 0``, so they move the estimates by O(1/N) only), and the interval is
    ``S -/+ z se`` (a normal quantile: the estimates are asymptotically normal; a bound may
    pass 0 or 1 when an index is near them). A constant output (``V = 0``) has no indices: NaN. Coverage:
    benchmarks/bench_coverage.py (Ishigami function).

    References
    ----------
    .. [1] A. Saltelli, P. Annoni, I. Azzini, F. Campolongo, M. Ratto, S. Tarantola,
       "Variance based sensitivity analysis of model output. Design and estimator for the
       total sensitivity index", *Comput. Phys. Commun.* 181 (2010) 259-270, table 2.
    .. [2] M. J. W. Jansen, "Analysis of variance designs for model output", *Comput. Phys.
       Commun.* 117 (1999) 35-43.

    Examples
    --------
    >>> d = pick_freeze_germs(4096, {"x1": [0], "x2": [1]}, n_germs=2, seed=0)
    >>> f = lambda u: u[..., 0] + 2.0 * u[..., 1]     # S = (1/5, 4/5), no interaction
    >>> s = sobol_indices(f(d.A), f(d.B), f(d.AB), names=d.names)
    >>> bool(np.all(np.abs(s.first.value - [0.2, 0.8]) < 4 * s.first.stderr + 1e-3))
    True
    """
    c = check_in_range("confidence", confidence, 0.0, 1.0, closed="neither")
    a = as_finite_array("f_A", f_A)
    b = as_finite_array("f_B", f_B)
    ab = as_finite_array("f_AB", f_AB)
    if a.ndim == 0 or a.shape[0] < 2:
        raise InputError(f"`f_A` must hold at least 2 rows along axis 0, got shape {a.shape}")
    if b.shape != a.shape:
        raise InputError(f"`f_B` must have the shape of `f_A`, {a.shape}, got {b.shape}")
    if ab.ndim != a.ndim + 1 or ab.shape[1:] != a.shape or ab.shape[0] < 1:
        raise InputError(
            f"`f_AB` must have shape (n_groups,) + {a.shape} (one block per group), got {ab.shape}"
        )
    k = ab.shape[0]
    if names is None:
        labels = tuple(str(i) for i in range(k))
    else:
        labels = tuple(str(x) for x in names)
        if len(labels) != k:
            raise InputError(f"`names` must hold {k} names (the blocks of `f_AB`), got {len(labels)}")
    n = a.shape[0]
    fbar = 0.5 * (a.mean(axis=0) + b.mean(axis=0))
    v_j = 0.5 * ((a - fbar) ** 2 + (b - fbar) ** 2)
    # a constant output has V = 0 exactly, whatever its value: its mean is not the constant to
    # the last bit (64 copies of 0.1 gave V = 2e-34 > 0 and indices 0 instead of NaN)
    flat = np.all(a == a[0], axis=0) & np.all(b == a[0], axis=0)
    V = np.where(flat, 0.0, v_j.mean(axis=0))
    z = float(stats.norm.ppf(0.5 + 0.5 * c))

    def ratio(summand: FloatArray) -> tuple[FloatArray, FloatArray]:
        with np.errstate(divide="ignore", invalid="ignore"):
            m = summand.mean(axis=1)
            s = m / V
            psi = (summand - m[:, None]) / V - s[:, None] * (v_j - V) / V
            se = psi.std(axis=1, ddof=1) / np.sqrt(n)
        bad = ~(V > 0.0)
        return np.where(bad, np.nan, s), np.where(bad, np.nan, se)

    # centred: the summand's spread grows with the output's mean (f(B) ~ mean +- sd multiplies a
    # difference ~ sd), so an output with |mean| >> sd (a ride-comfort G of 0.42 +- 0.03: a
    # ratio of 13) made first-order indices of 2.1 [-1.7, 6.0] at N = 64. Any constant keeps
    # the estimator consistent (E f(AB_g) = E f(A)); the grand mean of all N (2 + k) outputs
    # is SALib's centre too, and makes the indices invariant to a shift of the output.
    centre = (a.sum(axis=0) + b.sum(axis=0) + ab.sum(axis=(0, 1))) / (n * (2 + k))
    s1, se1 = ratio((b - centre)[None] * (ab - a[None]))
    st, set_ = ratio(0.5 * (a[None] - ab) ** 2)

    def est(v: FloatArray, se: FloatArray) -> Estimate:
        return Estimate(_scalar(v), _scalar(se), _scalar(v - z * se), _scalar(v + z * se), n, c)

    return SobolIndices(labels, est(s1, se1), est(st, set_), _scalar(V), n, c)
