"""Monte Carlo throughput on 1 and 2 local workers and a Dask LocalCluster, and flat memory.

1. Throughput (samples/s) of a real evaluator with SerialExecutor, ProcessExecutor(1),
   ProcessExecutor(2) and a Dask LocalCluster of 2 workers with 1 thread each; speed-up
   against serial. ``--evaluator time`` (default): the paper's method, the study's
   ``CaseTimeDomain`` on the reference case (nonlinear integration of the reference vehicle
   at 1/512 s on its own road, periodogram, G) on records of ``--duration`` s;
   ``linearisation``: the study's ``CaseLinearisation`` (2 ms of compiled work per sample and
   50 kB of results: the transfer to the driver then weighs). One numba thread per process, so that serial is one
   core. Worker start-up is excluded (each executor is warmed on one block first), as a
   long run amortises it.
2. Memory: peak RSS of ``run_monte_carlo(..., store=..., keep_in_memory=False)`` as the sample
   count grows (256, 1024, 4096), with a cheap evaluator producing a 4000-float PSD per sample;
   each run in a fresh process, so that its peak is its own. The store grows with n, the
   peak must not.

    .venv/bin/python benchmarks/bench_scaling.py [--evaluator time|linearisation] [--samples 32]
        [--block 8] [--duration 40]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one BLAS thread per worker process
os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # one kernel thread per process: serial is one core

import numpy as np
from _common import machine_note

from robustmbs.stochastic import (
    BlockResult,
    DaskExecutor,
    ProcessExecutor,
    SerialExecutor,
    run_monte_carlo,
)
from robustmbs.study import case_of, default_config
from robustmbs.study._case_frequency import CaseLinearisation
from robustmbs.study._case_time import CaseTimeDomain


def psd_evaluator(block):
    """A cheap evaluator with realistic per-sample output: a 4000-point PSD and G (2,)."""
    rngs = block.generators("parameters")
    psd = np.stack([g.gamma(2.0, 1.0, 4000) for g in rngs])
    return BlockResult({"psd": psd, "G": psd[:, :2].copy()})


def _memory_child(n: int, store: str) -> None:
    import resource

    res = run_monte_carlo(psd_evaluator, n_samples=n, seed=1, block_size=64, executor=SerialExecutor(),
                          store=store, keep_in_memory=False)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB -> MB on Linux
    size = sum(os.path.getsize(os.path.join(store, f)) for f in os.listdir(store)) / 2**20
    print(json.dumps({"n": n, "peak_rss_mb": peak, "store_mb": size, "n_ok": int(res.n_ok)}))


def throughput(n: int, block: int, evaluator: str, duration: float) -> None:
    cfg = default_config()  # the embedded reference case (a vehicle model: no base_dir)
    d_init = tuple(float(x) for x in case_of(cfg).d_init)
    if evaluator == "time":
        cfg = cfg.with_changes("budget", time_duration=duration, time_transient=min(2.0, duration / 2))
        ev = CaseTimeDomain(cfg, None, (d_init,), 6.12, 1.0)
    else:
        ev = CaseLinearisation(cfg, None, 1.0, d_init)
    rows = []
    makers = [("serial", SerialExecutor), ("process x1", lambda: ProcessExecutor(1)),
              ("process x2", lambda: ProcessExecutor(2)),
              ("dask LocalCluster 2x1", lambda: DaskExecutor(n_workers=2, threads_per_worker=1))]
    for name, make in makers:
        with make() as ex:
            # warm: start the workers, import, fill the caches
            run_monte_carlo(ev, n_samples=2 * block if "2" in name else block, seed=3,
                            block_size=block, executor=ex)
            t0 = time.perf_counter()
            res = run_monte_carlo(ev, n_samples=n, seed=3, block_size=block, executor=ex)
            dt = time.perf_counter() - t0
        rows.append((name, n / dt, res.n_ok))
        print(f"  {name:24s} {n / dt:6.2f} samples/s  ({dt:.1f} s, {res.n_ok} ok)", flush=True)
    base = rows[0][1]
    print("  speed-up vs serial: " + ", ".join(f"{nm} {r / base:.2f}x" for nm, r, _ in rows[1:]))


def main() -> None:
    if len(sys.argv) == 4 and sys.argv[1] == "--memory-child":
        _memory_child(int(sys.argv[2]), sys.argv[3])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evaluator", choices=["time", "linearisation"], default="time")
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--block", type=int, default=8)
    ap.add_argument("--duration", type=float, default=40.0, help="time records [s] (--evaluator time)")
    ap.add_argument("--memory-sizes", type=int, nargs="*", default=[256, 1024, 4096])
    args = ap.parse_args()
    print(machine_note())
    what = (f"the time path ({args.duration:g} s records at 1/512 s)" if args.evaluator == "time"
            else "the study's linearisation")
    print(f"throughput of {what}, {args.samples} samples in blocks of {args.block}:")
    throughput(args.samples, args.block, args.evaluator, args.duration)
    print("memory of run_monte_carlo(keep_in_memory=False), 4000-float PSD per sample, blocks of 64:")
    for n in args.memory_sizes:
        with tempfile.TemporaryDirectory() as d:
            out = subprocess.run([sys.executable, __file__, "--memory-child", str(n), os.path.join(d, "s")],
                                 capture_output=True, text=True, check=True, cwd=os.path.dirname(__file__))
            r = json.loads(out.stdout.strip().splitlines()[-1])
            print(f"  n = {r['n']:5d}: peak RSS {r['peak_rss_mb']:6.1f} MB, store {r['store_mb']:6.1f} MB "
                  f"(results held in memory would be {r['n'] * 4002 * 8 / 2**20:.1f} MB)", flush=True)


if __name__ == "__main__":
    main()
