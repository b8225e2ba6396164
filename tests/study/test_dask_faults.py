"""Every Dask worker of a study killed mid-run, then a new worker and a resume (issue 12).

A scheduler in this process and worker processes started by the test (``dask worker
--no-nanny``: no nanny restarts a killed worker behind the test's back). Once the time-domain
stage has stored a block, every worker is killed (SIGKILL): the run must stop within its
``execution.no_worker_timeout`` with a :class:`~robustmbs.errors.SimulationError` that says so
(no hang, no other exception), keeping its blocks; a new worker and ``resume=True`` then give
an uninterrupted serial run's numbers bit for bit, reusing the blocks stored before the kill.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from robustmbs.errors import SimulationError
from robustmbs.study import build_case, run_study, validate_config

from .test_cases import quarter_case

#: seconds without a live worker before the run stops
TIMEOUT = 3.0


def _case(**execution):
    data = quarter_case()
    # six one-sample time-domain blocks: a kill after the first lands with others pending
    data["budget"] = {**data["budget"], "block_size": 1, "time_samples": 6}
    data["execution"] = {"executor": "serial"} if not execution else {"executor": "dask", **execution}
    return build_case(validate_config(data))


def numbers(s: dict) -> dict:
    """What must not depend on the executor or on interruptions."""
    out = {k: v for k, v in s.items() if k not in ("timings_s", "store", "config")}
    out["budget"] = {k: v for k, v in s["budget"].items() if k not in ("executor", "workers")}
    return out


def _worker(address: str) -> subprocess.Popen:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
         "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)


def _wait_for_workers(client, n: int, procs: list[subprocess.Popen], timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while len(client.scheduler_info(n_workers=-1)["workers"]) < n:
        assert all(p.poll() is None for p in procs), "a Dask worker process exited"
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"{n} Dask workers did not start in {timeout:g} s")
        time.sleep(0.2)


@pytest.mark.slow
def test_every_worker_killed_then_a_new_worker_and_resume(tmp_path):
    from distributed import Client, LocalCluster

    ref = run_study(_case(), out=tmp_path / "serial", report=False).summary
    out = tmp_path / "out"
    blocks = out / "samples" / "time_domain"
    # a scheduler in this process on TCP (the workers are other processes), no workers of its own
    with LocalCluster(n_workers=0, processes=False, protocol="tcp", host="127.0.0.1",
                      dashboard_address=":0") as cluster, \
            Client(cluster, set_as_default=False) as client:
        address = cluster.scheduler_address
        workers = [_worker(address), _worker(address)]
        try:
            _wait_for_workers(client, 2, workers)
            outcome: dict = {}

            def run() -> None:
                try:
                    outcome["summary"] = run_study(
                        _case(scheduler=address, no_worker_timeout=TIMEOUT), out=out, report=False).summary
                except BaseException as exc:  # the outcome under test, whatever it is
                    outcome["error"] = exc
                outcome["end"] = time.monotonic()

            thread = threading.Thread(target=run)
            thread.start()
            t0 = time.monotonic()
            while not list(blocks.glob("block-*.nc")) and thread.is_alive():
                assert time.monotonic() - t0 < 240, "the time-domain stage never stored a block"
                time.sleep(0.05)
            for w in workers:
                w.send_signal(signal.SIGKILL)
            killed = time.monotonic()
            thread.join(TIMEOUT + 60)
            if thread.is_alive():  # where it waits, for the report
                import traceback
                stack = "".join(traceback.format_stack(sys._current_frames()[thread.ident]))
                raise AssertionError(f"the run hangs without live workers, in:\n{stack}")
            kept = {p.name: p.stat().st_mtime_ns for p in blocks.glob("block-*.nc")}
            err = outcome.get("error")
            assert isinstance(err, SimulationError), outcome
            assert f"no live Dask worker at {address} for {TIMEOUT:g} s" in str(err)
            assert "resume" in str(err)
            assert TIMEOUT <= outcome["end"] - killed < TIMEOUT + 30
            assert 1 <= len(kept) < 6
            assert not (out / "summary.json").exists()

            workers.append(_worker(address))
            _wait_for_workers(client, 1, workers[-1:])
            again = run_study(_case(scheduler=address, no_worker_timeout=TIMEOUT), out=out, resume=True,
                              report=False).summary
        finally:
            for w in workers:
                if w.poll() is None:
                    w.kill()
                w.wait(30)
    assert numbers(again) == numbers(ref)
    assert again["store"]["recomputed_blocks"] == []
    # the blocks stored before the kill were reused, not written again
    assert {n: (blocks / n).stat().st_mtime_ns for n in kept} == kept


@pytest.mark.slow
def test_a_result_lost_with_its_worker_after_finishing_stops_too():
    # a block finished, then its worker killed before the result was fetched: the scheduler
    # computes it again, which needs a live worker; without one the fetch must stop as a wait
    # for a block does (it waited for ever before)
    import operator

    from distributed import Client, LocalCluster

    from robustmbs.stochastic import DaskExecutor

    with LocalCluster(n_workers=0, processes=False, protocol="tcp", host="127.0.0.1",
                      dashboard_address=":0") as cluster, \
            Client(cluster, set_as_default=False) as client:
        worker = _worker(cluster.scheduler_address)
        try:
            _wait_for_workers(client, 1, [worker])
            with DaskExecutor(address=cluster.scheduler_address, no_worker_timeout=1.0) as ex:
                fut = ex.client.submit(operator.neg, 3, pure=False)
                t0 = time.monotonic()
                while not fut.done():
                    assert time.monotonic() - t0 < 60
                    time.sleep(0.05)
                worker.send_signal(signal.SIGKILL)
                worker.wait(30)
                t0 = time.monotonic()
                with pytest.raises(SimulationError, match=r"no live Dask worker .* for 1 s with items pending"):
                    ex._fetch(fut)
                assert time.monotonic() - t0 < 20
        finally:
            if worker.poll() is None:
                worker.kill()
            worker.wait(30)
