"""The Monte Carlo driver: blocks of samples through an executor, to a store, into estimates.

The driver is generic: it knows nothing of the multibody model. It cuts the sample indices
``0 .. n_samples - 1`` into blocks, hands each block to the user's evaluator through an
executor, writes every finished block to the store, and puts the blocks back in index order
to decide when to stop and to build the result. The contract with the evaluator:

- A block of samples is a :class:`SampleBlock` ``(indices, seed)``: ``indices`` an int64
  array of shape (n_block,), ``seed`` the study's seed. ``block.generators(stream)`` gives
  one generator per sample, ``robustmbs.stochastic._seeds.sample_generator(seed, i,
  stream)``, so that sample ``i`` draws the same numbers whatever the block size, the
  executor, the number of workers or the order of evaluation.
- An evaluator is a picklable callable ``evaluate(block: SampleBlock) -> BlockResult``
  where ``BlockResult(outputs: dict[str, ndarray (n_block, ...)], status: ndarray int8
  (n_block,), message: tuple[str, ...])``: status 0 is ok, nonzero a failed sample (the
  codes of :class:`SampleStatus`: 1 diverged, 2 solver failure, 3 invalid parameters; a
  message per sample says what to try). An evaluator that raises for a whole block: every
  sample of that block is recorded as failed (:attr:`SampleStatus.EVALUATOR_ERROR`) with
  the exception's text, and the run goes on, unless the exception is an
  :class:`~robustmbs.errors.InputError` (bad input), which is raised at once.
"""

from __future__ import annotations

import enum
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np

from robustmbs._progress import NullProgress, Progress, as_progress
from robustmbs._typing import ArrayLike, FloatArray, IntArray
from robustmbs._validation import check_count, check_positive, check_seed
from robustmbs.errors import InputError, SimulationError
from robustmbs.stochastic._estimators import (
    ConvergenceCurve,
    Estimate,
    convergence_curve,
    covariance_estimate,
    mean_estimate,
    pdf_estimate,
    precision_reached,
    quantile_estimate,
    relative_stderr,
    variance_estimate,
)
from robustmbs.stochastic._executors import Executor, make_executor
from robustmbs.stochastic._seeds import sample_generators
from robustmbs.stochastic._store import (
    RESERVED_NAMES,
    BlockStore,
    DamagedBlockError,
    StoredBlock,
    check_dims,
    is_fallback,
    metadata_differences,
    metadata_digest,
    metadata_json,
    to_dataset,
)

if TYPE_CHECKING:
    # Imported where used, by the store: a worker that only evaluates blocks never needs
    # xarray, which takes about a second to import in each new process.
    import xarray as xr

__all__ = [
    "BlockResult",
    "MemoryEstimate",
    "MonteCarloResult",
    "NullProgress",
    "Progress",
    "SampleBlock",
    "SampleStatus",
    "StoppingRule",
    "check_memory",
    "estimate_memory",
    "load_monte_carlo",
    "run_monte_carlo",
]


class SampleStatus(enum.IntEnum):
    """Status of one sample; 0 is success, every other code a failure.

    The evaluator sets ``OK``, ``DIVERGED``, ``SOLVER_FAILURE`` or ``INVALID_PARAMETERS``
    (or a code of its own in 6..127, counted as a failure); the driver sets
    ``NONFINITE_OUTPUT`` and ``EVALUATOR_ERROR``.
    """

    #: The sample's outputs are valid.
    OK = 0
    #: The response grew without bound.
    DIVERGED = 1
    #: The solver failed (no convergence, step size below its minimum, singular matrix).
    SOLVER_FAILURE = 2
    #: The sampled parameters are not admissible for the model.
    INVALID_PARAMETERS = 3
    #: Reported ok, but an output holds NaN or inf (set by the driver).
    NONFINITE_OUTPUT = 4
    #: ``evaluate`` raised for the sample's whole block (set by the driver).
    EVALUATOR_ERROR = 5


# What a failed sample's message says when the evaluator gave none: the failure and what to try.
_ADVICE = {
    SampleStatus.DIVERGED: "diverged: try a smaller time step, or check that the sampled "
    "parameters give a stable system",
    SampleStatus.SOLVER_FAILURE: "solver failure: try tighter tolerances, a smaller time step or another solver",
    SampleStatus.INVALID_PARAMETERS: "invalid parameters: the sampled values are not "
    "admissible; check the probabilistic model's hyperparameters",
}


@dataclass(frozen=True, eq=False)
class SampleBlock:
    """A block of samples to evaluate: their indices and the study's seed.

    Parameters
    ----------
    indices : array_like of int, shape (n_block,)
        Sample indices, >= 0 (the driver gives consecutive ones, in increasing order).
    seed : int
        The study's seed, a non-negative integer.

    Examples
    --------
    >>> block = SampleBlock([3, 4], seed=7)
    >>> len(block), block.indices.dtype
    (2, dtype('int64'))
    >>> g = block.generators("parameters")[0]  # sample 3's own generator
    >>> bool(g.uniform() == SampleBlock([3], seed=7).generators("parameters")[0].uniform())
    True
    """

    indices: IntArray
    seed: int

    def __post_init__(self) -> None:
        raw = np.asarray(self.indices)
        if raw.ndim != 1 or raw.size == 0 or raw.dtype.kind not in "iu" or np.any(raw < 0):
            raise InputError(f"`indices` must be a non-empty 1-D array of integers >= 0, got {self.indices!r}")
        idx = raw.astype(np.int64)
        idx.flags.writeable = False
        object.__setattr__(self, "indices", idx)
        object.__setattr__(self, "seed", check_seed("seed", self.seed))

    def __len__(self) -> int:
        return int(self.indices.size)

    def generators(self, stream: str | None = None) -> list[np.random.Generator]:
        """One generator per sample, in the order of ``indices``.

        ``stream`` is one of the named sub-streams of ``robustmbs.stochastic._seeds.STREAMS``
        ("parameters", "excitation", ...), or None for each sample's root stream.
        """
        return sample_generators(self.seed, self.indices, stream)


@dataclass(frozen=True, eq=False)
class BlockResult:
    """What an evaluator returns for a :class:`SampleBlock`.

    Parameters
    ----------
    outputs : dict of str to array_like, each of shape (n_block, ...)
        Real-valued outputs, stored as float64; names are Python identifiers other than
        "sample", "status" and "message". Every block of a run must return the same names
        with the same trailing shapes. Values of failed samples are ignored (NaN in the
        result).
    status : array_like of int, shape (n_block,), optional
        Per-sample :class:`SampleStatus` code (int8); default all 0 (ok).
    message : tuple of str, length n_block, optional
        Per-sample message: "" where ok; for a failure what happened and what to try
        (default: the code's standard advice).

    Examples
    --------
    >>> r = BlockResult({"G": np.ones((2, 3))}, status=[0, SampleStatus.DIVERGED])
    >>> r.n, r.status.tolist(), r.message[0]
    (2, [0, 1], '')
    """

    outputs: Mapping[str, FloatArray]
    status: np.ndarray | ArrayLike | None = None
    message: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.outputs, Mapping):
            raise InputError(f"`outputs` must be a dict of name to array, got {type(self.outputs).__name__}")
        outputs: dict[str, FloatArray] = {}
        for name, value in self.outputs.items():
            if not isinstance(name, str) or not name.isidentifier() or name in RESERVED_NAMES:
                raise InputError(
                    f"`outputs` names must be Python identifiers other than {list(RESERVED_NAMES)}, got {name!r}"
                )
            a = np.asarray(value)
            if a.dtype.kind not in "biuf" or a.ndim == 0:
                raise InputError(
                    f"`outputs[{name!r}]` must be a real array of shape (n_block, ...), got "
                    f"dtype {a.dtype} and shape {a.shape}"
                )
            outputs[name] = np.ascontiguousarray(a, dtype=np.float64)
        sizes = {name: a.shape[0] for name, a in outputs.items()}
        if self.status is None:
            if not outputs:
                raise InputError("`status` must be given when `outputs` is empty")
            n = next(iter(sizes.values()))
            status = np.zeros(n, dtype=np.int8)
        else:
            s = np.asarray(self.status)
            if s.ndim != 1 or s.dtype.kind not in "biu" or np.any(s < -128) or np.any(s > 127):
                raise InputError(f"`status` must be a 1-D array of int8 codes, got {self.status!r}")
            status = s.astype(np.int8)
            n = status.size
        bad = {name: k for name, k in sizes.items() if k != n}
        if bad:
            raise InputError(f"`outputs` must all have {n} samples along axis 0 (the length of `status`), got {bad}")
        if self.message is None:
            message = tuple(_ADVICE.get(int(c), f"failed with status {int(c)}") if c else "" for c in status)
        else:
            message = tuple(self.message)
            if len(message) != n or not all(isinstance(m, str) for m in message):
                raise InputError(f"`message` must be a tuple of {n} strings (one per sample), got {self.message!r}")
        object.__setattr__(self, "outputs", outputs)
        object.__setattr__(self, "status", status)
        object.__setattr__(self, "message", message)

    @property
    def n(self) -> int:
        """The number of samples."""
        return int(self.status.size)  # type: ignore[union-attr]


@dataclass(frozen=True)
class StoppingRule:
    """When a Monte Carlo run stops before its ``n_samples``.

    Parameters
    ----------
    max_samples : int, optional
        A sample budget, >= 1 (None: ``n_samples``): the run plans ``min(n_samples,
        max_samples)`` samples.
    target_rel_stderr : float, optional
        Stop once the relative standard error of the mean of output ``on``,
        ``stderr / |mean|``, is at most this (> 0) for every component.
    on : str, optional
        The output a target applies to; required with ``target_rel_stderr`` or
        ``target_rel_half_width``, refused without either.
    time_budget_s : float, optional
        Stop once this many seconds (> 0) have passed since the run started.
    min_samples : int, optional
        Successful samples needed before a target is tested (>= 2), so that a lucky
        first block does not end a run: the standard error itself is uncertain for small
        ``n``.
    target_rel_half_width : float, optional
        Stop once the interval of ``estimator(samples)`` has a relative half-width
        ``(ci_high - ci_low) / (2 |value|)`` at most this (> 0) for every component (see
        :func:`~robustmbs.stochastic.precision_reached`); ``samples`` are the successful
        samples of output ``on`` taken so far, in index order, shape (n_ok, ...) (the
        output's unit). Exclusive with ``target_rel_stderr``: give one target.
    estimator : callable, optional
        ``estimator(samples) -> Estimate`` (or any object with ``value``, ``ci_low`` and
        ``ci_high``, floats or arrays of one shape), used with ``target_rel_half_width``
        only; default :func:`~robustmbs.stochastic.mean_estimate`. For example
        :func:`~robustmbs.stochastic.variance_estimate`, or a robust cost
        ``lambda G: robust_cost(G, target)`` (the rule only calls it: the design layer
        is not imported here). It must not change ``samples``. An estimator that raises
        stops the run with an InputError naming it and the error.

    Notes
    -----
    The rules are tested after each block, with the blocks taken in index order whatever
    order they finish in, so the result is the one of the first ``k`` blocks for the first
    ``k`` that meets a rule: it depends only on the number of blocks taken (with a time
    budget that number depends on the machine, nothing else does); a resumed run stops at
    the same ``k``. The relative standard error is ``s / (sqrt(n) |mean|)`` over the
    successful samples taken, 0 where the samples are all equal to 0 and inf for a zero
    mean; it is kept as running moments, in memory independent of ``n``.

    ``target_rel_half_width`` calls the estimator on all the samples of ``on`` so far
    after each block (its cost grows with ``n``, once per block), and keeps a copy of the
    successful samples of ``on`` (``n_ok x`` the output's size ``x 8`` bytes) for the
    whole run, also when the outputs stream to a store (``keep_in_memory=False``); the
    other rules keep nothing of the samples beyond what the result holds (with a store
    to stream to, nothing). An interval that is undefined (NaN) never
    meets the target. Testing after every block makes a too-wide final interval somewhat
    more likely than one fixed-size run's; ``min_samples`` keeps the effect small.

    Examples
    --------
    >>> StoppingRule(target_rel_stderr=0.01, on="G1", max_samples=5000).min_samples
    30
    >>> from robustmbs.stochastic import variance_estimate
    >>> rule = StoppingRule(target_rel_half_width=0.1, on="G1", estimator=variance_estimate)
    >>> rule.target_rel_half_width, rule.estimator is variance_estimate
    (0.1, True)
    """

    max_samples: int | None = None
    target_rel_stderr: float | None = None
    on: str | None = None
    time_budget_s: float | None = None
    min_samples: int = 30
    target_rel_half_width: float | None = None
    estimator: Callable[[FloatArray], Any] | None = None

    def __post_init__(self) -> None:
        if self.max_samples is not None:
            check_count("max_samples", self.max_samples)
        if self.target_rel_stderr is not None and self.target_rel_half_width is not None:
            # Both at once would leave open whether one or both must hold: one target, one meaning.
            raise InputError(
                f"give one of `target_rel_stderr` and `target_rel_half_width`, got both "
                f"(target_rel_stderr={self.target_rel_stderr!r}, "
                f"target_rel_half_width={self.target_rel_half_width!r})"
            )
        if self.target_rel_stderr is not None:
            check_positive("target_rel_stderr", self.target_rel_stderr)
            if not isinstance(self.on, str):
                raise InputError(f"`on` must name the output that `target_rel_stderr` applies to, got {self.on!r}")
        elif self.target_rel_half_width is not None:
            check_positive("target_rel_half_width", self.target_rel_half_width)
            if not isinstance(self.on, str):
                raise InputError(
                    f"`on` must name the output that `target_rel_half_width` applies to, got {self.on!r}"
                )
        elif self.on is not None:
            raise InputError(
                f"`on` is used only with `target_rel_stderr` or `target_rel_half_width`, got "
                f"on={self.on!r} and no target"
            )
        if self.estimator is not None:
            if not callable(self.estimator):
                raise InputError(
                    f"`estimator` must be a callable estimator(samples) returning an Estimate, "
                    f"got {self.estimator!r}"
                )
            if self.target_rel_half_width is None:
                raise InputError(
                    f"`estimator` is used only with `target_rel_half_width`, got "
                    f"estimator={_name(self.estimator)} and no target_rel_half_width"
                )
        if self.time_budget_s is not None:
            check_positive("time_budget_s", self.time_budget_s, "s")
        check_count("min_samples", self.min_samples, 2)

    @property
    def has_target(self) -> bool:
        """Whether a precision target is set (``converged`` is then reported)."""
        return self.target_rel_stderr is not None or self.target_rel_half_width is not None


def _name(fn: Any) -> str:
    """A callable's name for a message: its qualified name, else its repr."""
    qual = getattr(fn, "__qualname__", None)
    return qual if isinstance(qual, str) else repr(fn)


@dataclass(frozen=True)
class _GuardedEvaluator:
    """The user's evaluator as the executor runs it: failures become data, results checked.

    Runs where the block is evaluated (a worker), so that checking and casting are spread
    over the workers and only clean results travel back.
    """

    evaluate: Callable[[SampleBlock], BlockResult]

    def __call__(self, block: SampleBlock) -> BlockResult:
        try:
            raw = self.evaluate(block)
        except InputError:
            raise
        except Exception as exc:
            text = f"{type(exc).__name__}: {exc}".replace("\n", " ")
            msg = (
                f"evaluate raised {text} (for the whole block of samples "
                f"{block.indices[0]}..{block.indices[-1]}; to debug, run one of them with "
                f"SerialExecutor)"
            )
            n = len(block)
            return BlockResult({}, np.full(n, SampleStatus.EVALUATOR_ERROR, np.int8), (msg,) * n)
        return _normalise(raw, block)

    def __repr__(self) -> str:
        return f"evaluate={self.evaluate!r}"


def _normalise(raw: Any, block: SampleBlock) -> BlockResult:
    if not isinstance(raw, BlockResult):
        raise InputError(f"`evaluate` must return a BlockResult, got {type(raw).__name__}")
    if raw.n != len(block):
        raise InputError(f"`evaluate` must return one status per sample of the block ({len(block)}), got {raw.n}")
    status = raw.status.copy()  # type: ignore[union-attr]
    messages = list(raw.message)  # type: ignore[arg-type]
    for name, a in raw.outputs.items():
        bad = (status == 0) & ~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)
        for i in np.flatnonzero(bad):
            status[i] = SampleStatus.NONFINITE_OUTPUT
            messages[i] = (
                f"output {name!r} is not finite though the evaluator reported success; "
                f"check the model for an instability at this sample's parameters"
            )
    failed = status != 0
    outputs = dict(raw.outputs)
    if failed.any():
        # One mark for a missing value, whatever the evaluator left there.
        outputs = {k: np.where(_lead(failed, a.ndim), np.nan, a) for k, a in outputs.items()}
    return BlockResult(outputs, status, tuple(messages))


def _lead(mask: np.ndarray, ndim: int) -> np.ndarray:
    return mask.reshape(mask.shape + (1,) * (ndim - 1))


@dataclass(frozen=True, eq=False)
class _Piece:
    """One block as the driver keeps it, from the evaluator or from the store."""

    start: int
    stop: int
    status: np.ndarray
    messages: tuple[str, ...]
    outputs: dict[str, FloatArray]
    shapes: dict[str, tuple[int, ...]]
    #: the outputs' dimension names and units known from this block (declared, or in its file)
    dims: dict[str, tuple[str, ...]] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)

    @classmethod
    def computed(cls, block: SampleBlock, r: BlockResult, keep: list[str] | None) -> _Piece:
        """``keep``: the outputs to hold on to (None: all)."""
        outputs = r.outputs if keep is None else {k: r.outputs[k] for k in keep if k in r.outputs}
        return cls(
            int(block.indices[0]),
            int(block.indices[-1]) + 1,
            r.status,  # type: ignore[arg-type]
            r.message,  # type: ignore[arg-type]
            dict(outputs),
            {k: a.shape[1:] for k, a in r.outputs.items()},
        )

    @classmethod
    def stored(cls, b: StoredBlock, stop: int | None = None) -> _Piece:
        """The stored block's samples ``b.start .. stop - 1`` (default all of them)."""
        # a file's fallback names (an older store's) are no declaration
        dims = {n: d for n, d in b.dims.items() if not is_fallback(n, d)}
        if stop is None or stop == b.stop:
            return cls(b.start, b.stop, b.status, b.messages, b.outputs, b.shapes, dims, dict(b.units))
        k = stop - b.start
        return cls(b.start, stop, b.status[:k], b.messages[:k], {n: a[:k] for n, a in b.outputs.items()}, b.shapes,
                   dims, dict(b.units))


class _Accumulator:
    """Blocks in index order: the running moments of the stopping output, and the result.

    ``keep_samples``: also keep a copy of the successful samples of ``on`` (a
    ``target_rel_half_width`` rule's estimator needs them all), none otherwise.
    ``hold=False`` (the outputs stream to a store): each block's outputs are dropped once
    the stopping rule has taken what it needs from them.
    """

    def __init__(self, on: str | None, dims: Mapping[str, tuple[str, ...]] | None = None,
                 units: Mapping[str, str] | None = None, *, keep_samples: bool = False,
                 hold: bool = True) -> None:
        self.on = on
        self._hold = hold
        self._keep_samples = keep_samples
        self._kept: list[FloatArray] = []
        # (number of samples, verdict) of the last width test: the end of the run asks again
        self._verdict: tuple[int, bool] | None = None
        self.pieces: list[_Piece] = []
        self.shapes: dict[str, tuple[int, ...]] | None = None
        # the run's declarations; names a stored block carries fill in the undeclared outputs
        self.declared = dict(dims or {})
        self.dims: dict[str, tuple[str, ...]] = dict(self.declared)
        self.units: dict[str, str] = dict(units or {})
        self._n = 0
        self._mean: FloatArray | None = None
        self._m2: FloatArray | None = None

    def add(self, p: _Piece) -> None:
        if p.shapes:
            if self.shapes is None:
                self.shapes = dict(p.shapes)
                if self.on is not None and self.on not in self.shapes:
                    raise InputError(
                        f"`stop.on` must name an output of `evaluate`, got {self.on!r}; the "
                        f"outputs are {sorted(self.shapes)}"
                    )
                _check_declared(self.declared, self.shapes)
            elif p.shapes != self.shapes:
                raise InputError(
                    f"`evaluate` must return the same outputs for every block, got "
                    f"{_describe(p.shapes)} for samples {p.start}..{p.stop - 1} after "
                    f"{_describe(self.shapes)}"
                )
            for name, d in p.dims.items():
                if name in p.shapes and len(d) == len(p.shapes[name]):
                    self.dims.setdefault(name, d)
            for name, u in p.units.items():
                self.units.setdefault(name, u)
        self.pieces.append(p)
        if self.on is not None and self.on in p.outputs:
            ok = p.outputs[self.on][p.status == 0]
            self._merge(ok)
            if self._keep_samples and ok.shape[0]:
                self._kept.append(ok)
        if not self._hold:
            # The piece's own dict (a fresh one per block): the result reads the store instead.
            p.outputs.clear()

    def _merge(self, x: FloatArray) -> None:
        # Chan et al.'s pairwise update: exact for any block sizes, no cancellation.
        k = x.shape[0]
        if k == 0:
            return
        mb = x.mean(axis=0)
        m2b = ((x - mb) ** 2).sum(axis=0)
        if self._n == 0:
            self._n, self._mean, self._m2 = k, mb, m2b
            return
        assert self._mean is not None and self._m2 is not None
        n = self._n + k
        delta = mb - self._mean
        self._mean = self._mean + delta * (k / n)
        self._m2 = self._m2 + m2b + delta * delta * (self._n * k / n)
        self._n = n

    def target_met(self, rule: StoppingRule) -> bool:
        if rule.target_rel_half_width is not None:
            return self._width_met(rule)
        if rule.target_rel_stderr is None or self._n < max(2, rule.min_samples):
            return False
        assert self._mean is not None and self._m2 is not None
        se = np.sqrt(self._m2 / (self._n - 1) / self._n)
        return bool(np.all(relative_stderr(se, self._mean) <= rule.target_rel_stderr))

    def _width_met(self, rule: StoppingRule) -> bool:
        """Whether the rule's estimator on the samples so far has a narrow enough interval."""
        assert rule.target_rel_half_width is not None and self._keep_samples
        if self._n < max(2, rule.min_samples):
            return False
        if self._verdict is not None and self._verdict[0] == self._n:
            return self._verdict[1]
        if len(self._kept) > 1:
            self._kept = [np.concatenate(self._kept)]
        # Read-only: the samples are the run's own, an estimator must not change them.
        x = self._kept[0].view()
        x.flags.writeable = False
        fn = mean_estimate if rule.estimator is None else rule.estimator
        where = f"the {self._n} successful samples of output {self.on!r} (shape {x.shape})"
        try:
            est = fn(x)
        except Exception as exc:
            text = f"{type(exc).__name__}: {exc}".replace("\n", " ")
            raise InputError(f"`stop.estimator` {_name(fn)} raised {text} on {where}") from exc
        try:
            met = precision_reached(est, rule.target_rel_half_width)
        except (InputError, TypeError, ValueError) as exc:
            raise InputError(
                f"`stop.estimator` {_name(fn)} must return an Estimate (value, ci_low and ci_high "
                f"of one shape), got {type(est).__name__} on {where}: {exc}"
            ) from exc
        self._verdict = (self._n, met)
        return met

    def arrays(self) -> tuple[IntArray, np.ndarray, tuple[str, ...]]:
        indices = np.concatenate([np.arange(p.start, p.stop, dtype=np.int64) for p in self.pieces])
        status = np.concatenate([p.status for p in self.pieces]).astype(np.int8)
        messages = tuple(m for p in self.pieces for m in p.messages)
        return indices, status, messages

    def in_memory(self, indices: IntArray) -> xr.Dataset:
        shapes = self.shapes or {}
        outputs = {
            name: np.concatenate(
                [
                    p.outputs[name] if name in p.outputs else np.full((p.stop - p.start, *shape), np.nan)
                    for p in self.pieces
                ]
            )
            for name, shape in shapes.items()
        }
        return to_dataset(indices, outputs, self.dims, self.units)


def _check_declared(declared: Mapping[str, tuple[str, ...]], shapes: Mapping[str, tuple[int, ...]]) -> None:
    """The declared dimensions against the outputs' shapes: one name per trailing axis, of an
    output the evaluator returns, a shared name of one length (InputError listing each problem)."""
    problems = []
    length: dict[str, tuple[int, str]] = {}
    for name, d in declared.items():
        if name not in shapes:
            problems.append(f"`dims` names {name!r}, which is not an output (they are {sorted(shapes)})")
            continue
        shape = shapes[name]
        if len(d) != len(shape):
            problems.append(f"`dims[{name!r}]` = {list(d)} must name each of the output's {len(shape)} axes "
                            f"after the sample axis (its shape is (n{''.join(f', {k}' for k in shape)}))")
            continue
        for dim, k in zip(d, shape, strict=True):
            if dim in shapes:
                # xarray would make that output a coordinate of the dimension (no longer an output),
                # and a block file of it would not read back as written
                problems.append(f"`dims[{name!r}]` names dimension {dim!r}, which is the name of an output: "
                                f"a dimension and an output must not share a name")
            if dim in length and length[dim][0] != k:
                problems.append(f"dimension {dim!r} has length {k} in output {name!r} and {length[dim][0]} in "
                                f"{length[dim][1]!r}: a shared name must have one length")
            length.setdefault(dim, (k, name))
    if problems:
        raise InputError(problems)


def _describe(shapes: Mapping[str, tuple[int, ...]]) -> str:
    """``{"G": (2,), "x": ()}`` as "G (n, 2), x (n)"."""
    return ", ".join(f"{k} (n{''.join(f', {d}' for d in s)})" for k, s in shapes.items())


@dataclass(frozen=True, eq=False, repr=False)
class MonteCarloResult:
    """The samples of a Monte Carlo run, their status, and estimators on them.

    Attributes
    ----------
    seed : int
        The study's seed.
    indices : ndarray of int64, shape (n_samples,)
        Sample indices taken, ``0 .. n_samples - 1``.
    status : ndarray of int8, shape (n_samples,)
        Per-sample :class:`SampleStatus` code, 0 = ok.
    messages : tuple of str
        Per-sample message ("" where ok).
    outputs : xarray.Dataset
        One variable per output, dimensions ``("sample", ...)``: the names declared by
        :func:`run_monte_carlo`'s ``dims`` (or found in the store), else ``"<name>_dim_0",
        ...``; its ``units`` attribute where declared; coordinate
        ``sample`` = ``indices``; NaN for failed samples. In memory, or lazily backed by the
        store's files (``keep_in_memory=False``; call :meth:`close` when done).
    metadata : dict
        The study's hyperparameters given to the run.
    stop_reason : str
        "completed" (all ``n_samples``), "max_samples", "target", "time_budget", or "loaded"
        (:func:`load_monte_carlo`).
    converged : bool or None
        Whether the stopping rule's target (``target_rel_stderr`` or
        ``target_rel_half_width``) was met by the samples taken (None: no target).
    store : pathlib.Path or None
        The results store.
    n_loaded : int
        Samples read back from the store rather than computed (a resumed run).
    elapsed_s : float
        Wall-clock time of the run, in s.
    recomputed : tuple of str
        Block files of the store found damaged on resume (unreadable, truncated, or not
        matching their checksum), each with what was wrong: moved aside as
        ``<name>.damaged`` and their samples computed again, never trusted.

    Notes
    -----
    Failed samples (status != 0) are left out of every statistic and counted in
    ``n_failed``: an estimate is over the ``n_ok`` successful samples, in index order.
    """

    seed: int
    indices: IntArray
    status: np.ndarray
    messages: tuple[str, ...]
    outputs: xr.Dataset
    metadata: dict[str, Any] = field(default_factory=dict)
    stop_reason: str = "completed"
    converged: bool | None = None
    store: Path | None = None
    n_loaded: int = 0
    elapsed_s: float = 0.0
    recomputed: tuple[str, ...] = ()

    @property
    def n_recomputed(self) -> int:
        """Damaged block files found on resume and computed again."""
        return len(self.recomputed)

    @property
    def n_samples(self) -> int:
        """Samples taken (successful and failed)."""
        return int(self.indices.size)

    @property
    def n_ok(self) -> int:
        """Successful samples."""
        return int(np.count_nonzero(self.status == 0))

    @property
    def n_failed(self) -> int:
        """Failed samples (status != 0), left out of every statistic."""
        return self.n_samples - self.n_ok

    def values(self, name: str) -> FloatArray:
        """The output's values on the successful samples, in index order, shape (n_ok, ...)."""
        if name not in self.outputs.data_vars:
            raise InputError(
                f"`name` must be an output of the run, got {name!r}; the outputs are "
                f"{sorted(map(str, self.outputs.data_vars))}"
            )
        return np.asarray(self.outputs[name].values)[self.status == 0]

    def _ok(self, name: str) -> FloatArray:
        x = self.values(name)
        if x.shape[0] < 2:
            raise InputError(
                f"output {name!r} has {x.shape[0]} successful sample(s) out of "
                f"{self.n_samples} ({self.n_failed} failed: see `status` and `messages`); an "
                f"estimate needs at least 2"
            )
        return x

    def mean(self, name: str, confidence: float = 0.95) -> Estimate:
        """Mean of output ``name``, see :func:`~robustmbs.stochastic.mean_estimate`."""
        return mean_estimate(self._ok(name), confidence)

    def variance(self, name: str, confidence: float = 0.95) -> Estimate:
        """Variance of output ``name``, see :func:`~robustmbs.stochastic.variance_estimate`."""
        return variance_estimate(self._ok(name), confidence)

    def covariance(self, name: str, confidence: float = 0.95) -> Estimate:
        """Covariance matrix of the components of output ``name``, see
        :func:`~robustmbs.stochastic.covariance_estimate`."""
        return covariance_estimate(self._ok(name), confidence)

    def quantile(self, name: str, q: ArrayLike, confidence: float = 0.95) -> Estimate:
        """Quantile(s) ``q`` of output ``name``, see
        :func:`~robustmbs.stochastic.quantile_estimate`."""
        return quantile_estimate(self._ok(name), q, confidence)

    def pdf(self, name: str, x: ArrayLike, confidence: float = 0.95) -> Estimate:
        """Density of the scalar output ``name`` at points ``x``, see
        :func:`~robustmbs.stochastic.pdf_estimate`."""
        return pdf_estimate(self._ok(name), x, confidence)

    def convergence(
        self, name: str, stat: str = "mean", *, n_points: int = 20, confidence: float = 0.95
    ) -> ConvergenceCurve:
        """Convergence curve of a statistic of output ``name`` against the number of
        successful samples, see :func:`~robustmbs.stochastic.convergence_curve`."""
        return convergence_curve(
            self._ok(name),
            n_points,
            stat=stat,
            confidence=confidence,  # type: ignore[arg-type]
        )

    def close(self) -> None:
        """Close the store's files behind a lazily loaded ``outputs``."""
        self.outputs.close()

    def __enter__(self) -> MonteCarloResult:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"MonteCarloResult(n_samples={self.n_samples}, n_ok={self.n_ok}, "
            f"n_failed={self.n_failed}, seed={self.seed}, "
            f"outputs={sorted(map(str, self.outputs.data_vars))}, "
            f"stop_reason={self.stop_reason!r})"
        )


_EXECUTOR_KINDS = ("serial", "process", "dask")


def run_monte_carlo(
    evaluate: Callable[[SampleBlock], BlockResult],
    *,
    n_samples: int,
    seed: int,
    block_size: int = 64,
    executor: Executor | str | None = None,
    store: str | Path | None = None,
    resume: bool = False,
    stop: StoppingRule | None = None,
    progress: Progress | None = None,
    metadata: Mapping[str, Any] | None = None,
    keep_in_memory: bool = True,
    dims: Mapping[str, Sequence[str]] | None = None,
    units: Mapping[str, str] | None = None,
) -> MonteCarloResult:
    """Run a Monte Carlo study: evaluate samples ``0 .. n_samples - 1`` in blocks.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(block: SampleBlock) -> BlockResult``, picklable for a process or dask
        executor; the contract is in this module's docstring (and
        :class:`SampleBlock`, :class:`BlockResult`, :class:`SampleStatus`).
    n_samples : int
        Number of samples, >= 1.
    seed : int
        The study's seed, a non-negative integer: sample ``i`` draws from
        ``sample_generator(seed, i, stream)``.
    block_size : int, optional
        Samples per block, >= 1: the unit of work handed to the executor, of the evaluator's
        vectorisation, of the store's files and of what a killed run can lose.
    executor : Executor, {"serial", "process", "dask"} or None, optional
        Where blocks run. None: a :class:`~robustmbs.stochastic.ProcessExecutor` on all the
        CPUs. An executor given as an object is left open for the caller to reuse; one
        given by name (None included) is closed at the end.
    store : str or pathlib.Path, optional
        A directory for the results: one netCDF file per block, written atomically as the
        block finishes (see ``robustmbs.stochastic._store``). None keeps results in memory
        only.
    resume : bool, optional
        With a ``store`` that already holds blocks: verify every block against its
        checksum (a damaged one is moved aside, computed again and listed in the result's
        ``recomputed``), check that the intact ones have this seed and metadata (an
        InputError names the settings that differ), load them and compute only the missing
        samples. The stored blocks are used whatever block size wrote them (results do not
        depend on it); the missing ones are cut into blocks of ``block_size``. The result
        is identical, bitwise, to an uninterrupted run (with a stopping rule, to the one of
        the same blocks). With ``resume=False`` a store holding blocks is refused.
    stop : StoppingRule, optional
        Sample budget, target relative standard error of a mean or relative half-width of
        any estimator's interval, time budget (default: none; all ``n_samples``).
    progress : Progress, optional
        Told the samples planned and done (default: :class:`NullProgress`).
    metadata : dict, optional
        The study's hyperparameters (JSON-serialisable: numbers, text, lists, dicts; numpy
        values are converted): saved with every block as canonical JSON (keys sorted at
        every level) with its sha256 digest, and checked on resume. Put there everything
        the samples depend on (model, probabilistic model, design, solver settings), and
        nothing they do not (the number of workers, the block size), or a resume with
        another value of it is refused.
    keep_in_memory : bool, optional
        False (needs a ``store``): outputs are not kept as they come, only what the stopping
        rule needs (the output ``on``, and with ``target_rel_half_width`` a copy of its
        successful samples); the result's ``outputs`` opens the store's files lazily (dask), so a run
        of any size fits in memory.
    dims : dict of str to sequence of str, optional
        The names of an output's axes after ``sample`` (``{"G": ("design", "component")}``),
        in the result and in the store's files; an output not named here keeps
        ``"<name>_dim_0", ...``. Labels only: not part of the metadata or the blocks'
        checksums, so a store written without them (or with other ones) resumes as it was.
    units : dict of str to str, optional
        The ``units`` attribute of an output, in the result and the store.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    InputError
        For bad arguments, a store that does not match, or an evaluator that raised
        InputError or broke the contract.

    Notes
    -----
    Blocks go to the executor in index order, a bounded number at a time; they are written
    to the store as they finish, in any order, and then taken in index order: the stopping
    rule and the result see the same sequence of blocks whatever the executor, the number
    of workers or the timing, so the same seed gives the same result, bitwise. Blocks
    finished beyond the point where a rule stops the run stay in the store (a later run
    with more samples reuses them) but are not in the result.

    Examples
    --------
    >>> def evaluate(block):
    ...     x = np.array([g.uniform() for g in block.generators("parameters")])
    ...     return BlockResult({"x": x})
    >>> res = run_monte_carlo(evaluate, n_samples=1000, seed=1, executor="serial")
    >>> res.n_ok, res.n_failed
    (1000, 0)
    >>> est = res.mean("x")
    >>> bool(abs(est.value - 0.5) < 4 * est.stderr)
    True
    """
    if not callable(evaluate):
        raise InputError(f"`evaluate` must be a callable evaluate(block), got {evaluate!r}")
    n_samples = check_count("n_samples", n_samples)
    seed = check_seed("seed", seed)
    block_size = check_count("block_size", block_size)
    rule = StoppingRule() if stop is None else stop
    if not isinstance(rule, StoppingRule):
        raise InputError(f"`stop` must be a StoppingRule or None, got {stop!r}")
    for name, flag in (("resume", resume), ("keep_in_memory", keep_in_memory)):
        if not isinstance(flag, bool):
            raise InputError(f"`{name}` must be True or False, got {flag!r}")
    meta = metadata_json(metadata)
    dims_d, units_d = check_dims(dims, units)
    progress = as_progress(progress)
    owned = executor is None or isinstance(executor, str)
    if isinstance(executor, str) and executor not in _EXECUTOR_KINDS:
        raise InputError(f"`executor` must be an Executor, None or one of {list(_EXECUTOR_KINDS)}, got {executor!r}")
    if not owned and not callable(getattr(executor, "map_unordered", None)):
        raise InputError(f"`executor` must have a map_unordered(fn, items) method, got {executor!r}")
    bstore = None if store is None else BlockStore(store)
    if bstore is None and not keep_in_memory:
        raise InputError("`keep_in_memory` may be False only with a `store` to stream to")

    n_plan = n_samples if rule.max_samples is None else min(n_samples, rule.max_samples)
    intact: dict[tuple[int, int], tuple[Path, StoredBlock | None]] = {}
    recomputed: list[str] = []
    if bstore is not None:
        existing = bstore.blocks()
        if existing and not resume:
            raise InputError(
                f"`store` {str(bstore.path)!r} already holds {len(existing)} block file(s) of "
                f"an earlier run; pass resume=True to continue it, or give an empty directory"
            )
        intact, recomputed = _verify_store(existing, seed, meta, keep_in_memory)
    # (start, stop, stored file or None): the stored blocks where they start, the gaps cut
    # into blocks of block_size
    plan = _plan(n_plan, block_size, {k: v[0] for k, v in intact.items()})
    stored = {(a, b): f for a, b, f in plan if f is not None}

    t0 = time.monotonic()
    ex: Any = make_executor(executor or "process") if owned else executor
    # Outputs read from each block: all, or (streaming to the store) only the stopping rule's,
    # which the accumulator drops once it has taken what the rule needs.
    keep = None if keep_in_memory else [rule.on] if rule.on else []
    acc = _Accumulator(rule.on, dims_d, units_d, keep_samples=rule.target_rel_half_width is not None,
                       hold=keep_in_memory)
    paths: dict[tuple[int, int], Path] = {}
    todo = (SampleBlock(np.arange(s, e, dtype=np.int64), seed) for s, e, f in plan if f is None)
    reason = "completed" if n_plan == n_samples else "max_samples"
    results = None
    progress.start(n_plan)
    try:
        results = ex.map_unordered(_GuardedEvaluator(evaluate), todo)
        arrived: dict[tuple[int, int], _Piece] = {}
        for k, (a, b, f) in enumerate(plan):
            key = (a, b)
            if f is not None:
                assert bstore is not None
                fkey = _block_key(f)
                cached = intact[fkey][1]
                block = cached if cached is not None else bstore.read(f, keep)
                piece = _Piece.stored(block, b)
                paths[key] = f
                progress.advance(b - a)
            else:
                while key not in arrived:
                    block, result = _next(results)
                    got = _Piece.computed(block, result, keep)
                    if got.shapes and dims_d:
                        _check_declared(dims_d, got.shapes)  # before the block is written with them
                    if bstore is not None:
                        paths[(got.start, got.stop)] = bstore.write(
                            block.indices,
                            seed=seed,
                            metadata=meta,
                            status=got.status,
                            messages=got.messages,
                            outputs=result.outputs,
                            dims=dims_d,
                            units=units_d,
                        )
                    progress.advance(len(block))
                    arrived[(got.start, got.stop)] = got
                piece = arrived.pop(key)
            acc.add(piece)
            if k == len(plan) - 1:
                break
            if acc.target_met(rule):
                reason = "target"
                break
            if rule.time_budget_s is not None and time.monotonic() - t0 >= rule.time_budget_s:
                reason = "time_budget"
                break
    finally:
        close = getattr(results, "close", None)
        if close is not None:
            close()
        progress.finish()
        if owned:
            ex.close()

    indices, status, messages = acc.arrays()
    if keep_in_memory:
        outputs = acc.in_memory(indices)
    else:
        assert bstore is not None
        outputs = bstore.open_outputs(
            [paths[(p.start, p.stop)] for p in acc.pieces], acc.shapes or {},
            stops=[p.stop for p in acc.pieces], dims=acc.dims, units=acc.units)
    return MonteCarloResult(
        seed=seed,
        indices=indices,
        status=status,
        messages=messages,
        outputs=outputs,
        metadata=json.loads(meta),
        stop_reason=reason,
        converged=acc.target_met(rule) if rule.has_target else None,
        store=None if bstore is None else bstore.path,
        n_loaded=sum(p.stop - p.start for p in acc.pieces if (p.start, p.stop) in stored),
        elapsed_s=time.monotonic() - t0,
        recomputed=tuple(recomputed),
    )


def load_monte_carlo(store: str | Path, *, keep_in_memory: bool = True) -> MonteCarloResult:
    """Read a finished (or interrupted) run back from its store.

    Parameters
    ----------
    store : str or pathlib.Path
        The run's store directory: block files covering samples ``0 .. n - 1`` with no gap.
    keep_in_memory : bool, optional
        False: ``outputs`` opens the files lazily (dask).

    Returns
    -------
    MonteCarloResult
        With ``stop_reason="loaded"`` and ``n_loaded = n_samples``; its statistics are those
        of the run that wrote the store.

    Raises
    ------
    InputError
        If the store holds no blocks, has a gap, mixes seeds or metadata, or holds a
        damaged block (:class:`~robustmbs.stochastic._store.DamagedBlockError`, which names
        it: resume the run to recompute it).
    """
    bstore = BlockStore(store)
    blocks = bstore.blocks()
    if not blocks:
        raise InputError(f"`store` must hold block files, got none in {str(bstore.path)!r}")
    expected = 0
    for start, stop in blocks:
        if start != expected:
            raise InputError(
                f"`store` must hold blocks covering samples 0.. with no gap or overlap, got "
                f"block {start}..{stop - 1} after samples 0..{expected - 1}; resume the run "
                f"to fill it"
            )
        expected = stop
    acc = _Accumulator(None)
    seed_text = meta = None
    for path in blocks.values():
        try:
            b = BlockStore.read(path, None if keep_in_memory else [])
        except DamagedBlockError as exc:
            raise DamagedBlockError(f"{exc}; resume the run (resume=True) to compute it again") from None
        if seed_text is None:
            seed_text, meta = b.seed, b.metadata
        _check_block(b, path, int(seed_text), str(meta))
        acc.add(_Piece.stored(b))
    assert seed_text is not None and meta is not None
    indices, status, messages = acc.arrays()
    outputs = acc.in_memory(indices) if keep_in_memory else bstore.open_outputs(
        list(blocks.values()), acc.shapes or {}, dims=acc.dims, units=acc.units)
    return MonteCarloResult(
        seed=int(seed_text),
        indices=indices,
        status=status,
        messages=messages,
        outputs=outputs,
        metadata=json.loads(meta),
        stop_reason="loaded",
        store=bstore.path,
        n_loaded=int(indices.size),
    )


def _block_key(path: Path) -> tuple[int, int]:
    start, stop = path.name[len("block-"):-len(".nc")].split("-")
    return int(start), int(stop)


def _mismatch(b: StoredBlock, seed: int, meta: str) -> list[str]:
    """What differs between an intact stored block and this run ([] if nothing)."""
    problems = []
    if b.seed != str(seed):
        problems.append(f"`seed` must match the store's, got {seed} and the store has {b.seed}")
    if metadata_digest(b.metadata) != metadata_digest(meta):
        diffs = metadata_differences(b.metadata, meta)
        problems.append("`metadata` must match the store's (the samples depend on it); settings "
                        "that differ: " + ", ".join(diffs or ["(the same values, written differently)"]))
    return problems


def _check_block(b: StoredBlock, path: Path, seed: int, meta: str) -> None:
    problems = _mismatch(b, seed, meta)
    if problems:
        raise InputError([f"{p} (block file {path.name})" for p in problems])


def _verify_store(
    existing: Mapping[tuple[int, int], Path], seed: int, meta: str, keep: bool
) -> tuple[dict[tuple[int, int], tuple[Path, StoredBlock | None]], list[str]]:
    """Verify every block file; move the damaged ones aside; check the intact ones' seed and
    metadata (InputError naming what differs). Returns the intact blocks (with their content
    where ``keep``: it is read to be verified anyway) and the damaged ones' descriptions."""
    intact: dict[tuple[int, int], tuple[Path, StoredBlock | None]] = {}
    damaged: list[str] = []
    problems: dict[str, None] = {}  # ordered and free of repeats
    for key, path in existing.items():
        try:
            b = BlockStore.read(path)
        except DamagedBlockError as exc:
            BlockStore.quarantine(path)
            damaged.append(str(exc))
            continue
        for p in _mismatch(b, seed, meta):
            problems[p] = None
        intact[key] = (path, b if keep else None)
    if problems:
        raise InputError(list(problems))
    return intact, damaged


def _plan(n_plan: int, block_size: int, stored: Mapping[tuple[int, int], Path]) -> list[tuple[int, int, Path | None]]:
    """Cover samples ``0 .. n_plan - 1``: a stored block wherever one starts (the longest,
    cut at ``n_plan``), the gaps between in blocks of at most ``block_size``."""
    by_start: dict[int, tuple[int, Path]] = {}
    for (a, b), f in stored.items():
        if a < n_plan and (a not in by_start or b > by_start[a][0]):
            by_start[a] = (b, f)
    starts = sorted(by_start)
    plan: list[tuple[int, int, Path | None]] = []
    p = 0
    while p < n_plan:
        if p in by_start:
            b, f = by_start[p]
            plan.append((p, min(b, n_plan), f))
            p = min(b, n_plan)
            continue
        nxt = next((a for a in starts if a > p), n_plan)
        stop = min(p + block_size, nxt, n_plan)
        plan.append((p, stop, None))
        p = stop
    return plan


def _next(results: Any) -> tuple[SampleBlock, BlockResult]:
    try:
        return next(results)
    except StopIteration:
        raise SimulationError(
            "the executor handed back fewer blocks than were submitted; its map_unordered "
            "must yield one (item, result) pair per item"
        ) from None




@dataclass(frozen=True)
class MemoryEstimate:
    """What a Monte Carlo request needs in memory, in bytes, before any work.

    Attributes
    ----------
    results : int
        The outputs kept for the result: ``n_samples x values_per_sample x 8`` (float64).
    workers : int
        Per-worker buffers: ``workers x block_size x work_per_sample`` (the evaluator's
        working arrays for one block, e.g. the records of a time integration).
    total : int
        ``results + workers``.
    available : int or None
        The machine's available memory (psutil), None where it cannot be known.
    """

    results: int
    workers: int
    total: int
    available: int | None


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def estimate_memory(
    *,
    n_samples: int,
    values_per_sample: int,
    block_size: int,
    workers: int,
    work_per_sample: int = 0,
    keep_in_memory: bool = True,
) -> MemoryEstimate:
    """Memory a Monte Carlo request needs: the kept results and the workers' block buffers.

    Parameters
    ----------
    n_samples : int
        Samples requested, >= 1.
    values_per_sample : int
        Float64 values each sample keeps in the result, >= 0 (e.g. outputs x frequencies;
        a record of ``n_t`` steps of ``k`` channels is ``n_t * k``).
    block_size : int
        Samples per block, >= 1 (what one worker holds at once).
    workers : int
        Workers evaluating blocks at the same time, >= 1.
    work_per_sample : int, optional
        Bytes of working arrays the evaluator needs per sample of a block, >= 0 (e.g. the
        time histories of a simulation: steps x channels x 8).
    keep_in_memory : bool, optional
        False: the results stream to a store and are not held (``results`` is then 0).

    Returns
    -------
    MemoryEstimate

    Examples
    --------
    >>> est = estimate_memory(n_samples=1000, values_per_sample=2 * 8193, block_size=32, workers=2,
    ...                       work_per_sample=51201 * 6 * 8)
    >>> round(est.results / 2**20), round(est.workers / 2**20)
    (125, 150)
    """
    n_samples = check_count("n_samples", n_samples)
    values = check_count("values_per_sample", values_per_sample, 0)
    block_size = check_count("block_size", block_size)
    workers = check_count("workers", workers)
    work = check_count("work_per_sample", work_per_sample, 0)
    results = n_samples * values * 8 if keep_in_memory else 0
    buffers = workers * min(block_size, n_samples) * work
    return MemoryEstimate(results, buffers, results + buffers, _available_memory())


def _available_memory() -> int | None:
    try:
        import psutil
    except ImportError:  # psutil comes with distributed; without it nothing is known
        return None
    return int(psutil.virtual_memory().available)


def check_memory(estimate: MemoryEstimate, *, fraction: float = 0.8, what: str = "the request") -> MemoryEstimate:
    """Raise InputError, with the figures and what to change, if ``estimate`` exceeds
    ``fraction`` of the available memory; return it otherwise (or when unknown).

    Parameters
    ----------
    estimate : MemoryEstimate
        From :func:`estimate_memory`.
    fraction : float, optional
        Share of the available memory a run may take, in (0, 1] (default 0.8: the rest for
        the interpreter, the libraries and the operating system).
    what : str, optional
        Named in the message (e.g. "the time-domain stage").

    Examples
    --------
    >>> est = MemoryEstimate(results=2**50, workers=0, total=2**50, available=2**34)
    >>> check_memory(est)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    robustmbs.errors.InputError: the request needs about 1.05e+06 GiB of memory (...), more than 80 % of the 16 GiB ...
    """
    if not isinstance(estimate, MemoryEstimate):
        raise InputError(f"`estimate` must be a MemoryEstimate, got {estimate!r}")
    if not 0.0 < fraction <= 1.0:
        raise InputError(f"`fraction` must be in (0, 1], got {fraction!r}")
    if estimate.available is None or estimate.total <= fraction * estimate.available:
        return estimate
    raise InputError(
        f"{what} needs about {_gib(estimate.total)} of memory (results {_gib(estimate.results)}, "
        f"workers' buffers {_gib(estimate.workers)}), more than {100 * fraction:.0f} % of the "
        f"{_gib(estimate.available)} available: reduce the number of samples, the record length "
        "(duration / dt) or the outputs kept, stream the results to a store (keep_in_memory=False), "
        "or use fewer workers or smaller blocks"
    )
