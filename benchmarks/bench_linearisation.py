"""Linearisation of the Monte Carlo samples: the numpy finite differences against the
compiled ones (issue 5), per sample, on batches of the reference vehicle.

Prints, for batches of 64 and 256 samples of the study's uncertain vehicle (its default
study file, level 1), the time per sample of ``static_equilibrium`` and ``linearize`` by the
numpy path (``kernel="numpy"``, the oracle) and by the compiled one (``kernel="numba"``,
the default), side by side with their ratio; the study's ``affine_linear_model`` (the two,
plus its damping slopes, which are numpy force evaluations of the study itself); and the
largest difference of M, K, C, B between the two paths, each from its own equilibrium,
relative to the largest entry.

    .venv/bin/python benchmarks/bench_linearisation.py [--batches 64 256] [--threads 1]

One BLAS thread (the study's setting). Not a test; a shared, loaded machine gives noisy
numbers (printed with them). The first call of the compiled path in a fresh environment
compiles it (about 16 s, 8 s after the RK4 kernel); the warm-up line shows it.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time

import numpy as np
from _common import machine_note

from robustmbs import multibody as mb
from robustmbs.study import default_config
from robustmbs.study._problem import (
    _zero_inputs,
    affine_linear_model,
    apply_design,
    build_vehicle,
    sample_parameters,
)


def best_of(fn, repeat: int) -> tuple[float, object]:
    """(shortest wall time [s], last result) of ``repeat`` calls."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--threads", type=int, default=1, help="threads of the compiled path")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of the compiled path (best of)")
    args = ap.parse_args()
    cfg = default_config()
    veh, asm = build_vehicle(cfg)
    d_init = np.asarray(cfg.design.d_init)
    pts = veh.observation_points
    print(machine_note())
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"compiled path on {args.threads} thread(s), numpy path best of 1, compiled best of "
          f"{args.repeat}")

    def bound(S: int) -> mb.BoundModel:
        params = sample_parameters(cfg, np.arange(S), 1.0)
        apply_design(cfg, params, d_init)
        return asm.bind(params, inputs=_zero_inputs(asm))

    t0 = time.perf_counter()
    mb.linearize(bound(1), points=pts)
    print(f"warm-up (first compiled call: compilation or cache load) {time.perf_counter() - t0:.1f} s")

    for S in args.batches:
        bm = bound(S)
        t_eq_n, eq_n = best_of(lambda bm=bm: mb.static_equilibrium(bm, kernel="numpy"), 1)
        t_lin_n, lin_n = best_of(lambda bm=bm, eq=eq_n: mb.linearize(
            bm, equilibrium=eq, points=pts, kernel="numpy"), 1)
        t_eq_k, eq_k = best_of(lambda bm=bm: mb.static_equilibrium(bm, threads=args.threads),
                               args.repeat)
        t_lin_k, lin_k = best_of(lambda bm=bm, eq=eq_k: mb.linearize(
            bm, equilibrium=eq, points=pts, threads=args.threads), args.repeat)
        params = sample_parameters(cfg, np.arange(S), 1.0)
        t_aff, _ = best_of(lambda p=params: affine_linear_model(cfg, p, d_init), args.repeat)
        t_slopes = max(t_aff - t_eq_k - t_lin_k, 0.0)

        def row(name: str, tn: float, tk: float, S: int = S) -> None:
            print(f"  {name:34s} {1e3 * tn / S:9.2f} {1e3 * tk / S:9.2f} {tn / tk:7.1f}x")

        print(f"\nbatch of {S} vehicle samples            numpy  compiled   ratio  [ms/sample]")
        row("static_equilibrium", t_eq_n, t_eq_k)
        row("linearize", t_lin_n, t_lin_k)
        row("both", t_eq_n + t_lin_n, t_eq_k + t_lin_k)
        row("affine_linear_model (study) *", t_eq_n + t_lin_n + t_slopes, t_aff)
        print(f"    * its numpy column estimated: numpy 'both' + the study's damping slopes "
              f"({1e3 * t_slopes / S:.2f} ms/sample, numpy force evaluations)")
        diffs = []
        for name in ("M", "K", "C", "B"):
            a, b = getattr(lin_k, name), getattr(lin_n, name)
            diffs.append(f"{name} {np.max(np.abs(a - b)) / np.max(np.abs(b)):.1e}")
        dr = np.max(np.abs(eq_k.state.r - eq_n.state.r))
        print(f"  max relative difference, compiled vs numpy: {', '.join(diffs)}; "
              f"equilibrium positions {dr:.1e} m; iterations {eq_k.iterations} and {eq_n.iterations}")


if __name__ == "__main__":
    main()
