"""Executors: where the blocks of a Monte Carlo run are evaluated.

An executor has one job: apply a function to items, possibly elsewhere, and hand back
``(item, result)`` pairs as they finish. The Monte Carlo driver puts the results back in
index order itself, so an executor never needs to keep order, and results never depend on
which executor ran them (DESIGN.md, "Randomness" and "Execution").

Three are provided: :class:`SerialExecutor` (this process, in order; for debugging and
doctests), :class:`ProcessExecutor` (local worker processes; the driver's default) and
:class:`DaskExecutor` (a dask.distributed cluster: a local one, or one on a batch system
joined through its scheduler's address). :func:`make_executor` builds one by name, for the
command line and study files.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import pickle
from collections.abc import Callable, Iterable, Iterator
from types import TracebackType
from typing import Any, Literal, Protocol, TypeVar, runtime_checkable

from robustmbs._validation import check_count, check_positive
from robustmbs.errors import InputError, SimulationError

__all__ = ["DaskExecutor", "Executor", "ProcessExecutor", "SerialExecutor", "make_executor"]

T = TypeVar("T")
R = TypeVar("R")

_START_METHODS = ("spawn", "forkserver")
_END: Any = object()  # marks an exhausted item iterator


@runtime_checkable
class Executor(Protocol):
    """What the Monte Carlo driver needs from an executor.

    ``map_unordered(fn, items)`` applies ``fn`` to each item and yields ``(item, result)``
    pairs in the order they finish. It takes items from the iterable lazily, keeping a
    bounded number in flight, so that a run that stops early (a stopping rule met) has not
    submitted every block; closing the iterator (``.close()``, or leaving a ``for`` loop over
    it) cancels the items not yet started. An exception raised by ``fn`` propagates out of
    the iterator. ``close()`` releases the workers; executors are context managers.
    """

    def map_unordered(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[T, R]]: ...

    def close(self) -> None: ...

    def __enter__(self) -> Executor: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


class _ContextManager:
    def __enter__(self) -> Any:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        pass


class SerialExecutor(_ContextManager):
    """Evaluate every item in this process, one after the other, in the order given.

    Nothing is pickled, so any callable works (a lambda, a closure, a notebook function);
    the right choice for debugging an evaluator (a breakpoint in it stops here) and for
    small runs.

    Examples
    --------
    >>> with SerialExecutor() as ex:
    ...     list(ex.map_unordered(lambda v: v * v, [1, 2, 3]))
    [(1, 1), (2, 4), (3, 9)]
    """

    def map_unordered(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[T, R]]:
        """Yield ``(item, fn(item))`` for each item, in order."""
        for item in items:
            yield item, fn(item)

    def __repr__(self) -> str:
        return "SerialExecutor()"


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform (macOS, Windows)
        return os.cpu_count() or 1


def _check_picklable(fn: Any, where: str) -> None:
    try:
        pickle.dumps(fn)
    except Exception as exc:
        raise InputError(
            f"`fn` must be picklable to run in {where}'s worker processes, got {fn!r} "
            f"({type(exc).__name__}: {exc}); define the evaluator at module level in an "
            f"importable module (not a lambda, a closure or an object holding locks or open "
            f"files), or use SerialExecutor"
        ) from None


def _share_cores(threads: int) -> None:
    """A worker process's initializer: at most ``threads`` threads for the compiled kernels
    (numba's own and the RK4 kernel's thread pool, which reads numba's setting at each call),
    unless the user set NUMBA_NUM_THREADS."""
    if "NUMBA_NUM_THREADS" in os.environ:
        return
    os.environ["NUMBA_NUM_THREADS"] = str(threads)
    import numba

    numba.config.NUMBA_NUM_THREADS = min(threads, numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


class ProcessExecutor(_ContextManager):
    """Evaluate items in local worker processes (:mod:`concurrent.futures`).

    Parameters
    ----------
    n_workers : int, optional
        Number of worker processes, >= 1 (default: the CPUs this process may use).
    start_method : {"spawn", "forkserver"}, optional
        How workers start. Both give fresh interpreters that import what they need, which is
        safe with threads in the parent (numba, BLAS, dask) where "fork" is not; "spawn" is
        the default on every platform for the same behaviour everywhere, "forkserver"
        (POSIX) starts further workers faster.
    max_in_flight : int, optional
        Most items submitted and not yet handed back (default ``2 * n_workers``: every
        worker busy, one item queued behind each).

    Notes
    -----
    The function and the items are pickled to the workers, by reference for functions and
    classes: the evaluator must be defined at module level in a module that the workers can
    import (the parent's ``sys.path`` is passed to them when they start). A callable that
    cannot be pickled is refused at once with an :class:`~robustmbs.errors.InputError`. The
    pool starts at the first :meth:`map_unordered`, and is reused until :meth:`close`. If a
    worker dies (killed, out of memory) the pool breaks and ``BrokenProcessPool``
    propagates: blocks already handed back are kept by the driver's store.

    Examples
    --------
    >>> import math
    >>> with ProcessExecutor(2) as ex:
    ...     sorted(ex.map_unordered(math.sqrt, [1.0, 4.0, 9.0]))
    [(1.0, 1.0), (4.0, 2.0), (9.0, 3.0)]
    """

    def __init__(
        self,
        n_workers: int | None = None,
        *,
        start_method: Literal["spawn", "forkserver"] = "spawn",
        max_in_flight: int | None = None,
    ) -> None:
        self.n_workers = _default_workers() if n_workers is None else check_count("n_workers", n_workers)
        if start_method not in _START_METHODS:
            raise InputError(f"`start_method` must be one of {list(_START_METHODS)}, got {start_method!r}")
        self.start_method = start_method
        self.max_in_flight = (
            2 * self.n_workers if max_in_flight is None else check_count("max_in_flight", max_in_flight)
        )
        self._pool: cf.ProcessPoolExecutor | None = None

    def _ensure_pool(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            ctx = multiprocessing.get_context(self.start_method)
            # the workers share the cores: each gets its part of them for the compiled
            # kernels' own threads (two threads in each of two workers on two cores: the
            # reference study's time-domain stage took 44 s instead of 29 s, the stage timings
            # of two `robustmbs study` runs on 2026-12-20, summary.json's timings_s)
            threads = max(1, (os.cpu_count() or 1) // self.n_workers)
            self._pool = cf.ProcessPoolExecutor(max_workers=self.n_workers, mp_context=ctx,
                                                initializer=_share_cores, initargs=(threads,))
        return self._pool

    def map_unordered(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[T, R]]:
        """Yield ``(item, fn(item))`` as the workers finish them (see :class:`Executor`)."""
        _check_picklable(fn, "ProcessExecutor")
        return self._map(fn, items)

    def _map(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[T, R]]:
        pool = self._ensure_pool()
        source = iter(items)
        pending: dict[cf.Future[R], T] = {}

        def submit_next() -> None:
            item = next(source, _END)
            if item is not _END:
                pending[pool.submit(fn, item)] = item

        try:
            for _ in range(self.max_in_flight):
                submit_next()
            while pending:
                done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    item = pending.pop(fut)
                    result = fut.result()
                    submit_next()
                    yield item, result
        finally:
            for fut in pending:
                fut.cancel()

    def close(self) -> None:
        """Shut the workers down (items not yet started are cancelled)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __repr__(self) -> str:
        return f"ProcessExecutor(n_workers={self.n_workers}, start_method={self.start_method!r})"


class DaskExecutor(_ContextManager):
    """Evaluate items on a dask.distributed cluster.

    Parameters
    ----------
    address : str, optional
        Address of a running scheduler to join, e.g. ``"tcp://10.0.0.5:8786"``. On a SLURM
        machine, start the cluster with dask-jobqueue and pass its scheduler's address::

            from dask_jobqueue import SLURMCluster
            cluster = SLURMCluster(cores=8, memory="16GB", walltime="02:00:00")
            cluster.scale(jobs=10)
            executor = DaskExecutor(address=cluster.scheduler_address)

        The cluster then belongs to the caller: :meth:`close` only disconnects from it.
        None (default) starts a :class:`distributed.LocalCluster` of worker processes,
        closed with this executor.
    n_workers : int, optional
        Workers of the local cluster (ignored with ``address``), >= 1.
    threads_per_worker : int, optional
        Threads of each local worker, >= 1. One suits evaluators that are numpy-bound
        and hold the GIL.
    max_in_flight : int, optional
        Most items submitted and not yet handed back (default: twice the cluster's threads,
        counted again as items finish, so that a cluster still growing gets used).
    retries : int, optional
        Times an item is run again, >= 0 (default 3): after an exception in ``fn``
        (distributed's ``retries=``; the Monte Carlo driver's evaluator turns every exception
        but an InputError into data, so this covers transient faults of the worker), and,
        for the local cluster, after the worker running it was lost (killed, out of memory:
        the scheduler's ``allowed-failures``; a remote scheduler keeps its own setting).
    no_worker_timeout : float, optional
        Seconds (> 0, default 120) that the cluster may have no live worker while items are
        pending before :meth:`map_unordered` stops with a
        :class:`~robustmbs.errors.SimulationError` saying so; the items handed back until
        then are kept (the driver's store: the run resumes where it stopped).
    connect_timeout : float, optional
        Seconds (> 0, default 10) to reach the scheduler at ``address``.

    Notes
    -----
    Dask serialises with cloudpickle: functions of an importable module go by reference (the
    workers must be able to import them), those of ``__main__`` by value. A callable that
    cannot be serialised is refused at once with an :class:`~robustmbs.errors.InputError`.
    Needs the ``distributed`` package (a dependency of robustmbs).

    Examples
    --------
    >>> import math
    >>> with DaskExecutor(n_workers=1) as ex:  # doctest: +SKIP
    ...     sorted(ex.map_unordered(math.sqrt, [1.0, 4.0]))
    [(1.0, 1.0), (4.0, 2.0)]
    """

    def __init__(
        self,
        address: str | None = None,
        n_workers: int = 2,
        *,
        threads_per_worker: int = 1,
        max_in_flight: int | None = None,
        retries: int = 3,
        no_worker_timeout: float = 120.0,
        connect_timeout: float = 10.0,
    ) -> None:
        from distributed import Client, LocalCluster

        if address is not None and not isinstance(address, str):
            raise InputError(f"`address` must be a scheduler address string or None, got {address!r}")
        self.n_workers = check_count("n_workers", n_workers)
        threads = check_count("threads_per_worker", threads_per_worker)
        self.retries = check_count("retries", retries, 0)
        self.no_worker_timeout = check_positive("no_worker_timeout", no_worker_timeout, "s")
        connect_timeout = check_positive("connect_timeout", connect_timeout, "s")
        self._cluster: Any = None
        if address is None:
            import dask

            # Any free port for the HTTP server: the default 8787 warns when taken (another
            # cluster). The client is not the process's default (see _connect).
            with dask.config.set({"distributed.scheduler.allowed-failures": self.retries}):
                self._cluster = LocalCluster(
                    n_workers=self.n_workers,
                    threads_per_worker=threads,
                    processes=True,
                    dashboard_address=":0",
                )
            self._client: Any = Client(self._cluster, set_as_default=False)
        else:
            self._client = _connect(Client, address, connect_timeout)
        self.max_in_flight = None if max_in_flight is None else check_count("max_in_flight", max_in_flight)
        self.address = address

    def _limit(self) -> int:
        if self.max_in_flight is not None:
            return self.max_in_flight
        # Asked again at each refill: a batch-system cluster grows as its jobs start.
        return 2 * max(1, self._live_threads())

    @property
    def client(self) -> Any:
        """The :class:`distributed.Client` in use."""
        return self._client

    def map_unordered(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[T, R]]:
        """Yield ``(item, fn(item))`` as the workers finish them (see :class:`Executor`)."""
        import cloudpickle

        try:
            cloudpickle.dumps(fn)
        except Exception as exc:
            raise InputError(
                f"`fn` must be serialisable by cloudpickle to run on DaskExecutor's workers, "
                f"got {fn!r} ({type(exc).__name__}: {exc}); remove locks, open files or "
                f"other process-bound state from it, or use SerialExecutor"
            ) from None
        return self._map(fn, items)

    def _map(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[tuple[T, R]]:
        from distributed import KilledWorker

        client = self._client
        source = iter(items)
        pending: dict[Any, T] = {}

        def submit_next() -> None:
            item = next(source, _END)
            if item is not _END:
                fut = client.submit(fn, item, pure=False, retries=self.retries)
                pending[fut] = item

        try:
            for _ in range(self._limit()):
                submit_next()
            while pending:
                fut = self._next_done(pending)
                item = pending.pop(fut)
                try:
                    result = self._fetch(fut)
                except KilledWorker as exc:
                    raise SimulationError(
                        f"an item was lost with its Dask worker {self.retries + 1} times "
                        f"(retries={self.retries}): {exc}; the workers may be running out of "
                        "memory (fewer threads per worker, smaller blocks) - the items handed "
                        "back so far are kept: resume the run") from None
                for _ in range(max(1, self._limit() - len(pending))):
                    submit_next()
                yield item, result
        finally:
            if pending:
                client.cancel(list(pending))

    def _next_done(self, pending: dict[Any, Any]) -> Any:
        """A finished future of ``pending``; SimulationError after ``no_worker_timeout`` s
        without a live worker (a cluster whose workers all died would otherwise wait for
        ever). Waits in slices of at most 1 s, asking the scheduler for workers in between."""
        from distributed import wait

        clock = _NoWorkerClock(self)
        while True:
            for fut in pending:
                if fut.done():
                    return fut
            try:
                # distributed's wait finds its client as the current one (ours is not the default)
                with self._client.as_current():
                    wait(list(pending), timeout=clock.poll, return_when="FIRST_COMPLETED")
                continue
            except TimeoutError:
                clock.tick()

    def _fetch(self, fut: Any) -> Any:
        """The result of a finished future, waited for like :meth:`_next_done`: its data may
        live on a worker that died after finishing it, and the scheduler then computes it
        again, which needs a live worker (without a bound, a run whose every worker was killed
        in that moment would wait for ever)."""
        clock = _NoWorkerClock(self)
        while True:
            try:
                return fut.result(timeout=clock.poll)
            except TimeoutError:
                clock.tick()

    def _live_threads(self) -> int:
        try:
            return int(sum(self._client.nthreads().values()))
        except Exception:  # the scheduler itself unreachable: no live worker either
            return 0

    def close(self) -> None:
        """Disconnect; also shut the local cluster down if this executor started it."""
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __repr__(self) -> str:
        where = self.address if self.address is not None else f"local, {self.n_workers} workers"
        return f"DaskExecutor({where})"


class _NoWorkerClock:
    """Counts the time a :class:`DaskExecutor`'s cluster has had no live worker, between waits
    of ``poll`` s; :meth:`tick` raises SimulationError past ``no_worker_timeout``."""

    def __init__(self, ex: DaskExecutor) -> None:
        self.ex, self.since = ex, None
        self.poll = min(1.0, ex.no_worker_timeout / 4)

    def tick(self) -> None:
        import time

        if self.ex._live_threads() > 0:
            self.since = None
            return
        now = time.monotonic()
        self.since = now if self.since is None else self.since
        if now - self.since >= self.ex.no_worker_timeout:
            where = self.ex.address if self.ex.address is not None else "the local cluster"
            raise SimulationError(
                f"no live Dask worker at {where} for {self.ex.no_worker_timeout:g} s with items "
                "pending: start workers (or a new cluster) and resume the run; the items handed "
                "back so far are kept")


def _connect(client_cls: Any, address: str, timeout: float) -> Any:
    """A Client of the scheduler at ``address``, or one InputError that says why not."""
    from distributed.comm import parse_address
    from distributed.comm.registry import backends

    # a malformed address is refused before a Client is made: a Client failing on one
    # leaves a coroutine that is never awaited behind it
    try:
        scheme, location = parse_address(address)
    except Exception:  # parse_address raises ValueError or TypeError on malformed input
        scheme, location = "", ""
    if scheme not in backends or not location.strip(":/"):
        raise InputError(
            f"`scheduler` address {address!r} could not be reached (not an address: expected "
            f"'<scheme>://<host>:<port>' with a scheme of {sorted(backends)}): check the address "
            "(e.g. 'tcp://10.0.0.5:8786') and that a Dask scheduler runs there")
    try:
        # not the process's default client: the driver's own writes (xarray picks a distributed
        # lock, a round trip to the scheduler, for every write while a default client exists)
        # stay local, and a user's client of their own is left as it was
        return client_cls(address, timeout=timeout, set_as_default=False)
    except Exception as exc:  # malformed, closed, refused, timed out: one clear error
        text = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:300]
        raise InputError(
            f"`scheduler` address {address!r} could not be reached ({text}): check the address "
            "(e.g. 'tcp://10.0.0.5:8786') and that a Dask scheduler runs there") from None


def make_executor(
    kind: Literal["serial", "process", "dask"] = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    no_worker_timeout: float | None = None,
) -> Executor:
    """Build an executor by name (for the command line and study files).

    Parameters
    ----------
    kind : {"serial", "process", "dask"}
        :class:`SerialExecutor`, :class:`ProcessExecutor` or :class:`DaskExecutor`.
    workers : int, optional
        Worker processes (process: default all CPUs; dask: local workers, default 2).
        Must be None for "serial".
    scheduler : str, optional
        A dask scheduler's address to join (only with "dask").
    no_worker_timeout : float, optional
        Seconds without a live Dask worker before the run stops (:class:`DaskExecutor`);
        None: its default. Ignored by the other kinds, which have no workers to lose.

    Examples
    --------
    >>> make_executor("serial")
    SerialExecutor()
    >>> make_executor("process", workers=2)
    ProcessExecutor(n_workers=2, start_method='spawn')
    """
    kinds = ("serial", "process", "dask")
    if kind not in kinds:
        raise InputError(f"`kind` must be one of {list(kinds)}, got {kind!r}")
    if scheduler is not None and kind != "dask":
        raise InputError(f"`scheduler` is used only with kind='dask', got {scheduler!r} for {kind!r}")
    if kind == "serial":
        if workers is not None:
            raise InputError(f"`workers` must be None for kind='serial', got {workers!r}")
        return SerialExecutor()
    if kind == "process":
        return ProcessExecutor(workers)
    extra = {} if no_worker_timeout is None else {"no_worker_timeout": no_worker_timeout}
    return DaskExecutor(scheduler, 2 if workers is None else workers, **extra)
