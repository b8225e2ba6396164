"""Samplers: the germ blocks of plain Monte Carlo, Latin hypercube and scrambled Sobol designs.

A sampler has one job, ``uniforms(seed, indices, n_germs)``: the germs of the samples
``indices`` of a study seeded with ``seed``, shape ``(len(indices), n_germs)``, strictly
inside (0, 1). The rows depend only on ``(seed, index)`` (and, for the space-filling designs,
on the sampler's ``n_total``): never on the chunking of the indices into blocks, their
order, or the number of workers (DESIGN.md, "Randomness").

:class:`ReplicatedSampler` strings ``R`` independent randomisations of a space-filling design
together (independent scrambles of Sobol', independent Latin hypercubes), so that an error
estimate can come from the spread of the ``R`` replicate estimates (randomised quasi-Monte
Carlo; :func:`robustmbs.stochastic.replicate_mean`), never from the independent-sample
formula, which the points of one design do not satisfy.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from scipy.stats import qmc

from robustmbs._typing import ArrayLike, FloatArray
from robustmbs._validation import _fmt, check_seed
from robustmbs.errors import InputError
from robustmbs.stochastic._germs import ONE_MINUS, open_uniforms
from robustmbs.stochastic._seeds import sample_generator

__all__ = ["SAMPLER_NAMES", "LatinHypercubeSampler", "MonteCarloSampler", "ReplicatedSampler", "Sampler",
           "SobolSampler", "make_sampler"]

# Point sets (LHS columns, the Sobol scramble) draw from SeedSequence(seed, spawn_key=
# (_POINT_SET_KEY, kind, ...)): a key of two or more words that starts with 2**32 - 1, where
# sample streams use one or two words starting with a sample index (robustmbs.stochastic.
# _seeds; indices stay below 2**31), so the two never coincide. Replicate r >= 1 of a design
# inserts r after the kind (one word more than replicate 0's key, which is the unreplicated
# design's), so replicates never share a generator.
_POINT_SET_KEY = 2**32 - 1
_LHS_KIND = 1
_SOBOL_KIND = 2

#: Bits of scipy's Sobol' points: they are multiples of 2**-_SOBOL_BITS.
_SOBOL_BITS = 30
#: scipy.stats.qmc.Sobol's largest dimension (its direction numbers, Joe & Kuo 2008).
SOBOL_MAX_DIM = 21201

# scipy 1.15 renamed the generator argument of the qmc engines from `seed` to `rng`.
_QMC_RNG_KW = "rng" if "rng" in inspect.signature(qmc.Sobol).parameters else "seed"


@runtime_checkable
class Sampler(Protocol):
    """What a sampler provides: the germs of given samples of a seeded study."""

    def uniforms(self, seed: int, indices: ArrayLike, n_germs: int) -> FloatArray:
        """Germs of samples ``indices``, shape ``(len(indices), n_germs)``, inside (0, 1)."""
        ...

    def hyperparameters(self) -> dict[str, Any]:
        """Flat JSON-able description, saved with results."""
        ...


def _check_indices(indices: ArrayLike, n_total: int | None) -> np.ndarray:
    a = np.asarray(indices)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1 or (a.size and not np.issubdtype(a.dtype, np.integer)):
        raise InputError(
            f"`indices` must be a 1-D sequence of non-negative integers, got {_fmt(indices)}"
        )
    a = a.astype(np.int64)
    if a.size and a.min() < 0:
        raise InputError(f"`indices` must be non-negative, got {_fmt(a[a < 0][:3])}")
    if n_total is not None and a.size and a.max() >= n_total:
        raise InputError(
            f"`indices` must be < n_total = {n_total} (the size of the sampler's point set), "
            f"got {int(a.max())}"
        )
    return a


def _check_n_germs(n_germs: Any) -> int:
    return check_seed("n_germs", n_germs)


def _check_n_total(n_total: Any) -> int:
    n = check_seed("n_total", n_total)
    if n < 1:
        raise InputError(f"`n_total` must be a positive integer, got {n_total!r}")
    return n


def _check_replicate(replicate: Any) -> int:
    return check_seed("replicate", replicate)


def _kind_key(kind: int, replicate: int) -> tuple[int, ...]:
    return (kind,) if replicate == 0 else (kind, replicate)


def _point_set_generator(seed: int, *key: int) -> np.random.Generator:
    ss = np.random.SeedSequence(seed, spawn_key=(_POINT_SET_KEY, *key))
    return np.random.Generator(np.random.PCG64(ss))


@dataclass(frozen=True)
class MonteCarloSampler:
    """Plain Monte Carlo: independent germs, row ``i`` from sample ``i``'s own generator.

    Row ``i`` is ``n_germs`` uniforms drawn from
    ``sample_generator(seed, i, "parameters")`` (:mod:`robustmbs.stochastic._seeds`). A row
    is therefore the same whatever the other indices asked for, and a random input appended
    to a parameter space leaves the germs of the ones before it unchanged.

    Examples
    --------
    >>> u = MonteCarloSampler().uniforms(seed=7, indices=[0, 1, 2], n_germs=4)
    >>> u.shape
    (3, 4)
    >>> bool(np.all(MonteCarloSampler().uniforms(7, [2], 4) == u[2]))
    True
    """

    def uniforms(self, seed: int, indices: ArrayLike, n_germs: int) -> FloatArray:
        """Germs of samples ``indices``, shape ``(len(indices), n_germs)``, inside (0, 1).

        Parameters
        ----------
        seed : int
            The study's seed, >= 0.
        indices : array_like of int, shape (n,)
            Sample indices, >= 0.
        n_germs : int
            Germs per sample.
        """
        seed = check_seed("seed", seed)
        idx = _check_indices(indices, None)
        n_germs = _check_n_germs(n_germs)
        out = np.empty((idx.size, n_germs))
        # One generator per sample is the price of (seed, index) determinism; building it
        # (~20 us) is negligible next to simulating the sample.
        for row, i in enumerate(idx):
            out[row] = open_uniforms(sample_generator(seed, int(i), "parameters"), n_germs)
        return out

    def hyperparameters(self) -> dict[str, Any]:
        """``{"sampler": "MonteCarlo"}``."""
        return {"sampler": "MonteCarlo"}


@dataclass(frozen=True)
class LatinHypercubeSampler:
    """Latin hypercube design of ``n_total`` points (McKay, Beckman & Conover 1979).

    Parameters
    ----------
    n_total : int
        Size of the design; sample indices run over ``0 .. n_total - 1``.

    Notes
    -----
    Column ``j`` of the design is ``(pi_j(i) + V_ij) / n_total``, ``pi_j`` a random
    permutation of ``0 .. n_total - 1`` and ``V_ij`` independent uniforms: each of the
    ``n_total`` equal strata of (0, 1) holds exactly one point in every coordinate. Column
    ``j`` draws from its own generator keyed by ``(seed, j)``, so adding germs leaves the
    earlier columns unchanged. Each call regenerates the whole design (``n_total *
    n_germs`` numbers) and returns the rows asked for.

    References
    ----------
    .. [1] M. D. McKay, R. J. Beckman, W. J. Conover, "A comparison of three methods for
       selecting values of input variables in the analysis of output from a computer code",
       Technometrics 21 (1979) 239-245.

    Examples
    --------
    >>> u = LatinHypercubeSampler(n_total=8).uniforms(seed=1, indices=range(8), n_germs=2)
    >>> np.sort(np.floor(u[:, 0] * 8)).astype(int)
    array([0, 1, 2, 3, 4, 5, 6, 7])
    """

    n_total: int
    #: which independent design of the seed: 0 is the plain design, r >= 1 the r-th replicate
    replicate: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_total", _check_n_total(self.n_total))
        object.__setattr__(self, "replicate", _check_replicate(self.replicate))

    def uniforms(self, seed: int, indices: ArrayLike, n_germs: int) -> FloatArray:
        """Rows ``indices`` of the design, shape ``(len(indices), n_germs)``, inside (0, 1).

        Parameters
        ----------
        seed : int
            The study's seed, >= 0.
        indices : array_like of int, shape (n,)
            Sample indices in ``[0, n_total)``.
        n_germs : int
            Germs per sample (the design's dimension).
        """
        seed = check_seed("seed", seed)
        idx = _check_indices(indices, self.n_total)
        n_germs = _check_n_germs(n_germs)
        n = self.n_total
        out = np.empty((idx.size, n_germs))
        for j in range(n_germs):
            rng = _point_set_generator(seed, *_kind_key(_LHS_KIND, self.replicate), j)
            column = (rng.permutation(n) + open_uniforms(rng, n)) / n
            out[:, j] = column[idx]
        # (n - 1 + V)/n can round up to 1.0.
        return np.minimum(out, ONE_MINUS)

    def hyperparameters(self) -> dict[str, Any]:
        """``{"sampler": "LatinHypercube", "n_total": ...}`` (and ``"replicate"`` when not 0)."""
        out: dict[str, Any] = {"sampler": "LatinHypercube", "n_total": self.n_total}
        if self.replicate:
            out["replicate"] = self.replicate
        return out


@dataclass(frozen=True)
class SobolSampler:
    """Scrambled Sobol' sequence (``scipy.stats.qmc.Sobol``, LMS and digital shift).

    Parameters
    ----------
    n_total : int
        Size of the design; sample indices run over ``0 .. n_total - 1``. A power of two
        keeps the balance properties of the sequence (every coordinate, and every
        elementary interval of a (t, m, s)-net, equally filled).

    Notes
    -----
    The scramble is drawn from a generator keyed by ``seed``; sample ``i`` is point ``i`` of
    the scrambled sequence, which does not depend on ``n_total`` (the sequence is
    extensible: the first 1024 points of a 4096-point design are a 1024-point design). The
    points are multiples of 2**-30; each is moved to the middle of its cell, ``+ 2**-31``,
    which keeps them strictly inside (0, 1) and every balance property intact.

    References
    ----------
    .. [1] I. M. Sobol', "On the distribution of points in a cube and the approximate
       evaluation of integrals", USSR Comput. Math. Math. Phys. 7 (1967) 86-112.
    .. [2] A. B. Owen, "Scrambling Sobol' and Niederreiter-Xing points", J. Complexity 14
       (1998) 466-489.

    Examples
    --------
    >>> u = SobolSampler(n_total=16).uniforms(seed=3, indices=range(16), n_germs=2)
    >>> np.sort(np.floor(u[:, 1] * 16)).astype(int)
    array([ 0,  1,  2,  3,  4,  5,  6,  7,  8,  9, 10, 11, 12, 13, 14, 15])
    """

    n_total: int
    #: which independent scramble of the seed: 0 is the plain design, r >= 1 the r-th replicate
    replicate: int = 0

    def __post_init__(self) -> None:
        n = _check_n_total(self.n_total)
        if n > 2**_SOBOL_BITS:
            raise InputError(f"`n_total` must be <= 2**{_SOBOL_BITS} for a Sobol' design, got {n}")
        object.__setattr__(self, "n_total", n)
        object.__setattr__(self, "replicate", _check_replicate(self.replicate))

    def uniforms(self, seed: int, indices: ArrayLike, n_germs: int) -> FloatArray:
        """Rows ``indices`` of the design, shape ``(len(indices), n_germs)``, inside (0, 1).

        Parameters
        ----------
        seed : int
            The study's seed, >= 0.
        indices : array_like of int, shape (n,)
            Sample indices in ``[0, n_total)``.
        n_germs : int
            Germs per sample (the sequence's dimension), at most 21201.
        """
        seed = check_seed("seed", seed)
        idx = _check_indices(indices, self.n_total)
        n_germs = _check_n_germs(n_germs)
        if n_germs > SOBOL_MAX_DIM:
            raise InputError(
                f"`n_germs` must be <= {SOBOL_MAX_DIM} for a Sobol' design, got {n_germs}"
            )
        if n_germs == 0 or idx.size == 0:
            return np.empty((idx.size, n_germs))
        rng = _point_set_generator(seed, *_kind_key(_SOBOL_KIND, self.replicate))
        engine = qmc.Sobol(d=n_germs, scramble=True, bits=_SOBOL_BITS, **{_QMC_RNG_KW: rng})
        # A power-of-two prefix: scipy warns on others, and the prefix is the same points.
        m = int(idx.max()).bit_length()
        points = engine.random_base2(m)
        return points[idx] + 2.0 ** -(_SOBOL_BITS + 1)

    def hyperparameters(self) -> dict[str, Any]:
        """``{"sampler": "Sobol", "n_total": ..., "scramble": "LMS+shift"}`` (and ``"replicate"``
        when not 0)."""
        out: dict[str, Any] = {"sampler": "Sobol", "n_total": self.n_total, "scramble": "LMS+shift"}
        if self.replicate:
            out["replicate"] = self.replicate
        return out


#: The samplers a study file may name (``budget.sampler``).
SAMPLER_NAMES = ("mc", "lhs", "sobol")


@dataclass(frozen=True)
class ReplicatedSampler:
    """``replicates`` independent randomisations of one space-filling design, end to end.

    Sample ``i`` is point ``i % n_per_replicate`` of replicate ``i // n_per_replicate``;
    replicate ``r`` is ``LatinHypercubeSampler(n_per_replicate, replicate=r)`` or
    ``SobolSampler(n_per_replicate, replicate=r)`` (an independent Latin hypercube, an
    independent scramble of Sobol'), all from the study's seed.

    Parameters
    ----------
    kind : {"lhs", "sobol"}
        The design of each replicate.
    n_per_replicate : int
        Points of one replicate, >= 2 (a power of two for Sobol': its balance properties hold
        for such prefixes only).
    replicates : int
        The number of replicates ``R``, >= 2.

    Notes
    -----
    Each point of a randomised design is uniform on the unit cube, so each replicate's sample
    mean is an unbiased estimate of the mean, and the ``R`` of them are independent: their
    mean is the estimate, and its standard error is their standard deviation over
    ``sqrt(R)``, with a Student-t interval of ``R - 1`` degrees of freedom (the pattern of
    ``scipy.integrate.qmc_quad``; Owen 2013, ch. 17). The points of one replicate are not
    independent, so the independent-sample formula ``s / sqrt(N)`` does not apply to them.

    References
    ----------
    .. [1] A. B. Owen, "Monte Carlo theory, methods and examples", 2013, ch. 17
       (randomised quasi-Monte Carlo).

    Examples
    --------
    >>> s = ReplicatedSampler("sobol", n_per_replicate=8, replicates=4)
    >>> u = s.uniforms(seed=5, indices=range(32), n_germs=2)
    >>> u.shape, s.replicate_of(range(32))[[0, 7, 8, 31]].tolist()
    ((32, 2), [0, 0, 1, 3])
    >>> bool(np.all(u[8:16] == SobolSampler(8, replicate=1).uniforms(5, range(8), 2)))
    True
    """

    kind: str
    n_per_replicate: int
    replicates: int

    def __post_init__(self) -> None:
        if self.kind not in ("lhs", "sobol"):
            raise InputError(f"`kind` must be 'lhs' or 'sobol', got {self.kind!r}")
        m = check_seed("n_per_replicate", self.n_per_replicate)
        r = check_seed("replicates", self.replicates)
        if m < 2:
            raise InputError(f"`n_per_replicate` must be >= 2, got {self.n_per_replicate!r}")
        if r < 2:
            raise InputError(f"`replicates` must be >= 2 (an error estimate needs two replicates), got "
                             f"{self.replicates!r}")
        if self.kind == "sobol" and m & (m - 1):
            raise InputError(f"`n_per_replicate` must be a power of two for Sobol' points, got {m} "
                             f"(nearest: {_pow2_below(m)} or {2 * _pow2_below(m)})")
        object.__setattr__(self, "n_per_replicate", m)
        object.__setattr__(self, "replicates", r)

    @property
    def n_total(self) -> int:
        """``n_per_replicate * replicates``."""
        return self.n_per_replicate * self.replicates

    def replicate_of(self, indices: ArrayLike) -> np.ndarray:
        """The replicate of each sample, int64 array of the shape of ``indices``."""
        return _check_indices(indices, self.n_total) // self.n_per_replicate

    def _design(self, r: int) -> LatinHypercubeSampler | SobolSampler:
        cls = LatinHypercubeSampler if self.kind == "lhs" else SobolSampler
        return cls(self.n_per_replicate, replicate=r)

    def uniforms(self, seed: int, indices: ArrayLike, n_germs: int) -> FloatArray:
        """Germs of samples ``indices``, shape ``(len(indices), n_germs)``, inside (0, 1).

        Parameters
        ----------
        seed : int
            The study's seed, >= 0.
        indices : array_like of int, shape (n,)
            Sample indices in ``[0, n_total)``.
        n_germs : int
            Germs per sample.
        """
        seed = check_seed("seed", seed)
        idx = _check_indices(indices, self.n_total)
        n_germs = _check_n_germs(n_germs)
        out = np.empty((idx.size, n_germs))
        rep, point = np.divmod(idx, self.n_per_replicate)
        for r in np.unique(rep):
            rows = rep == r
            out[rows] = self._design(int(r)).uniforms(seed, point[rows], n_germs)
        return out

    def hyperparameters(self) -> dict[str, Any]:
        """``{"sampler": "ReplicatedLatinHypercube" | "ReplicatedSobol", "n_per_replicate", "replicates"}``."""
        name = "ReplicatedLatinHypercube" if self.kind == "lhs" else "ReplicatedSobol"
        return {"sampler": name, "n_per_replicate": self.n_per_replicate, "replicates": self.replicates}


def _pow2_below(m: int) -> int:
    return 1 << (max(1, m).bit_length() - 1)


def make_sampler(name: str, n_samples: int, replicates: int | None = None) -> Sampler:
    """The sampler of a study's ``budget.sampler`` for ``n_samples`` samples.

    Parameters
    ----------
    name : {"mc", "lhs", "sobol"}
        Plain Monte Carlo, or ``replicates`` independent Latin hypercubes / scrambles of
        Sobol' of ``n_samples / replicates`` points each.
    n_samples : int
        The samples the stage takes (a multiple of ``replicates`` for "lhs" and "sobol").
    replicates : int, optional
        Required for "lhs" and "sobol"; must be None for "mc".

    Returns
    -------
    MonteCarloSampler or ReplicatedSampler
    """
    if name not in SAMPLER_NAMES:
        raise InputError(f"`sampler` must be one of {list(SAMPLER_NAMES)}, got {name!r}")
    if name == "mc":
        if replicates is not None:
            raise InputError(f"`replicates` applies to 'lhs' and 'sobol' only (Monte Carlo samples are "
                             f"independent), got {replicates!r}")
        return MonteCarloSampler()
    if replicates is None:
        raise InputError(f"`replicates` must be given for sampler {name!r}")
    n = check_seed("n_samples", n_samples)
    r = check_seed("replicates", replicates)
    if r < 2:
        raise InputError(f"`replicates` must be >= 2 (an error estimate needs two replicates), got {r}")
    if n % r:
        raise InputError(f"`n_samples` = {n} must be a multiple of `replicates` = {r}")
    return ReplicatedSampler(name, n // r, r)
