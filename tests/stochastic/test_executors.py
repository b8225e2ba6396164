"""Executors: completeness, laziness, errors, and the same Monte Carlo result on each.

Worker processes unpickle the functions of this module by reference, so they must be able
to import it under the name pytest gave it: the ``importable`` fixture puts the directory
that name is relative to on ``sys.path``, which spawned workers inherit.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from robustmbs.errors import InputError
from robustmbs.stochastic import (
    BlockResult,
    DaskExecutor,
    Executor,
    ProcessExecutor,
    SampleBlock,
    SerialExecutor,
    make_executor,
    run_monte_carlo,
)


def square(v: float) -> float:
    return v * v


def fail_on_three(v: int) -> int:
    if v == 3:
        raise ValueError("three is not allowed")
    return v


@dataclass(frozen=True)
class Oscillator:
    """Steady-state response of a damped oscillator with random mass, stiffness, damping.

    Each sample draws (m, k, c) from its own generator; the output is the receptance
    magnitude |H(w)| = 1 / sqrt((k - m w^2)^2 + (c w)^2) on a grid of frequencies, and the
    natural frequency sqrt(k / m): closed forms, vectorised over the block.
    """

    omegas: tuple[float, ...] = (0.5, 1.0, 2.0)

    def __call__(self, block: SampleBlock) -> BlockResult:
        draws = np.array([g.uniform(0.5, 1.5, size=3) for g in block.generators("parameters")])
        m, k, c = draws[:, 0:1], draws[:, 1:2], 0.1 * draws[:, 2:3]
        w = np.asarray(self.omegas)[None, :]
        h = 1.0 / np.sqrt((k - m * w * w) ** 2 + (c * w) ** 2)
        return BlockResult({"receptance": h, "omega_n": np.sqrt(k / m)[:, 0]})


class Unpicklable:
    """An evaluator holding a lock: no pickler can send it to another process."""

    def __init__(self) -> None:
        self.lock = threading.Lock()

    def __call__(self, block: SampleBlock) -> BlockResult:
        return BlockResult({"x": np.zeros(len(block))})


@pytest.fixture
def importable(monkeypatch):
    root = Path(__file__).resolve().parents[len(__name__.split(".")) - 1]
    monkeypatch.syspath_prepend(str(root))


@pytest.fixture(scope="module")
def process_executor():
    with ProcessExecutor(2) as ex:
        yield ex


def test_serial_executor_keeps_order_and_takes_items_lazily():
    pulled = []

    def items():
        for i in range(5):
            pulled.append(i)
            yield i

    it = SerialExecutor().map_unordered(square, items())
    assert next(it) == (0, 0) and pulled == [0]
    assert list(it) == [(1, 1), (2, 4), (3, 9), (4, 16)]
    assert isinstance(SerialExecutor(), Executor)


def test_process_executor_returns_every_item_once(importable, process_executor):
    out = sorted(process_executor.map_unordered(square, range(20)))
    assert out == [(i, i * i) for i in range(20)]


def test_process_executor_bounds_the_items_in_flight(importable, process_executor):
    pulled = []

    def items():
        for i in range(1000):
            pulled.append(i)
            yield float(i)

    it = process_executor.map_unordered(math.sqrt, items())
    next(it)
    # At most max_in_flight submitted, plus one refill after the first result.
    assert len(pulled) <= process_executor.max_in_flight + 1 == 5
    it.close()


def test_process_executor_passes_worker_exceptions_on(importable, process_executor):
    with pytest.raises(ValueError, match="three is not allowed"):
        list(process_executor.map_unordered(fail_on_three, range(6)))
    # The pool survives an exception in a task.
    assert sorted(process_executor.map_unordered(square, [2])) == [(2, 4)]


def test_process_executor_refuses_what_cannot_be_pickled():
    with pytest.raises(InputError, match=r"`fn` must be picklable.*lambda.*SerialExecutor"):
        ProcessExecutor(1).map_unordered(lambda v: v, [1])


def test_unpicklable_evaluator_is_refused_before_any_work():
    # The driver's default executor is local processes: a lock-holding evaluator must be
    # refused at once with advice, not fail in the workers.
    with pytest.raises(InputError, match=r"must be picklable.*Unpicklable.*SerialExecutor"):
        run_monte_carlo(Unpicklable(), n_samples=4, seed=0)


def test_same_seed_gives_bitwise_the_same_result_on_every_executor(importable, process_executor):
    # Serial, 2 local processes and a real dask LocalCluster (2 worker processes, 1 thread
    # each): the blocks finish in different orders, the result must not change by one bit.
    kw = dict(n_samples=90, seed=2024, block_size=8)
    ref = run_monte_carlo(Oscillator(), executor=SerialExecutor(), **kw)
    assert ref.n_ok == 90
    runs = {"process": run_monte_carlo(Oscillator(), executor=process_executor, **kw)}
    with DaskExecutor(n_workers=2, threads_per_worker=1) as dask_ex:
        runs["dask"] = run_monte_carlo(Oscillator(), executor=dask_ex, **kw)
        with pytest.raises(InputError, match=r"`fn` must be serialisable by cloudpickle"):
            run_monte_carlo(Unpicklable(), executor=dask_ex, **kw)
    for name, res in runs.items():
        assert res.outputs.identical(ref.outputs), name
        np.testing.assert_array_equal(res.status, ref.status)
        assert res.messages == ref.messages
        for out in ("receptance", "omega_n"):
            a = res.outputs[out].values
            assert a.tobytes() == ref.outputs[out].values.tobytes(), (name, out)


def test_make_executor_builds_by_name():
    assert isinstance(make_executor("serial"), SerialExecutor)
    ex = make_executor("process", workers=3)
    assert isinstance(ex, ProcessExecutor) and ex.n_workers == 3 and ex.max_in_flight == 6
    ex.close()


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        (dict(kind="mpi"), r"`kind` must be one of \['serial', 'process', 'dask'\], got 'mpi'"),
        (dict(kind="serial", workers=2), r"`workers` must be None for kind='serial', got 2"),
        (dict(kind="process", scheduler="tcp://x:1"), r"`scheduler` is used only with"),
        (dict(kind="process", workers=0), r"`n_workers` must be an integer >= 1, got 0"),
        (dict(kind="process", workers=1.5), r"`n_workers` must be an integer >= 1, got 1.5"),
    ],
)
def test_make_executor_refuses_bad_arguments(kwargs, pattern):
    with pytest.raises(InputError, match=pattern):
        make_executor(**kwargs)


def test_process_executor_refuses_bad_arguments():
    with pytest.raises(InputError, match=r"`start_method` must be one of.*got 'fork'"):
        ProcessExecutor(2, start_method="fork")
    with pytest.raises(InputError, match=r"`max_in_flight` must be an integer >= 1, got 0"):
        ProcessExecutor(2, max_in_flight=0)
    with pytest.raises(InputError, match=r"`address` must be a scheduler address"):
        DaskExecutor(address=8786)


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:9", "no-such-scheme://x:1", "tcp://"])
def test_a_bad_scheduler_address_is_one_clear_error(address):
    with pytest.raises(InputError, match=r"`scheduler` address .* could not be reached .*a Dask scheduler runs"):
        DaskExecutor(address=address, connect_timeout=2.0)


def test_a_cluster_without_live_workers_stops_and_stays_resumable(importable, tmp_path):
    from distributed import LocalCluster

    from robustmbs.errors import SimulationError

    kw = dict(n_samples=12, seed=3, block_size=4, store=tmp_path / "s")
    with LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as cluster:
        with DaskExecutor(address=cluster.scheduler_address, no_worker_timeout=1.0) as ex:
            with pytest.raises(SimulationError, match=r"no live Dask worker at \S+ for 1 s with items pending"):
                run_monte_carlo(Oscillator(), executor=ex, **kw)
    res = run_monte_carlo(Oscillator(), executor=SerialExecutor(), resume=True, **kw)
    ref = run_monte_carlo(Oscillator(), executor=SerialExecutor(), n_samples=12, seed=3, block_size=4)
    assert res.outputs.identical(ref.outputs)


def test_dask_executor_refuses_bad_settings():
    with pytest.raises(InputError, match=r"`retries` must be an integer >= 0, got -1"):
        DaskExecutor(address="tcp://127.0.0.1:9", retries=-1)
    with pytest.raises(InputError, match=r"`no_worker_timeout` must be"):
        DaskExecutor(address="tcp://127.0.0.1:9", no_worker_timeout=0)
