"""The energy balance over long runs: every conservative element, then dampers and sources.

The model is the five-body mechanism of ``tests/multibody/test_compiled_outputs.py``
(revolute, prismatic and spherical joints; a nonlinear strut with a table, a progressive
polynomial and cubic bump stops; linear, Cartesian and bushing springs; a torsional spring
on the hinge; with ``--dampers`` also every damper, a prescribed slider, a shaker, loads and
a Cartesian spring in rotating axes), with smooth laws so that the step is the only limit.
On the compiled path the dissipated and input work ride along as RK4 states, so the balance
``E(t) + W_diss(t) - W_in(t) - E(0)`` measures the integration error alone. Printed: the
largest balance error over the run relative to the largest kinetic energy, for halved steps,
and the ratio between successive steps (16 for a fourth-order error; a ratio near 1 is the
round-off floor). The tests run these runs for 2 s and 20 s at coarser steps; this script
runs them for ``--t-end`` seconds (100 by default) at every step down to 2^-14 s.

Measured 2026-12-20 (this project's 2-core machine, load 1.0-1.4), 100 s simulated:

=========  =====================================  ======================================
step [s]   every conservative element: error      with dampers and sources: error
           (ratio to the step before)             (ratio to the step before)
=========  =====================================  ======================================
2^-10      2.74e-05                               4.04e-07
2^-11      8.57e-07 (32.0)                        2.47e-08 (16.4)
2^-12      2.68e-08 (32.0)                        1.53e-09 (16.2)
2^-13      8.36e-10 (32.1)                        9.61e-11 (15.9)
2^-14      2.18e-11 (38.4)                        not run
=========  =====================================  ======================================

The errors are relative to the largest kinetic energy. With dampers and sources the
balance falls as h^4 (RK4's order); on the conservative model the energy error falls as
h^5 and is at 2e-11 after 100 s at 2^-14 s (1.6 million steps; over 2 s the floor is
1.2e-12, reached at 2^-14 s).

Run: ``.venv/bin/python benchmarks/bench_energy.py [--t-end 100] [--dampers]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from _common import machine_note

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "multibody"))
from test_compiled_outputs import _balance, _mechanism  # the tests' own model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--t-end", type=float, default=100.0, help="simulated time [s] (100)")
    ap.add_argument("--dampers", action="store_true", help="dampers, drivers and loads too")
    ap.add_argument("--steps", type=int, nargs="+", default=[10, 11, 12, 13, 14],
                    help="the steps as powers of 1/2 (10 11 12 13 14: 1/1024 .. 1/16384 s)")
    args = ap.parse_args()
    model = _mechanism(dampers=args.dampers, sources=args.dampers, smooth=True)
    kind = "with dampers and sources" if args.dampers else "every conservative element"
    print(f"# energy balance, {kind}, {args.t_end:g} s; {machine_note()}")
    print(f"{'step [s]':>12} {'max |balance| / max KE':>24} {'ratio':>7} {'wall [s]':>9}")
    prev = None
    for k in args.steps:
        t0 = time.perf_counter()
        err = _balance(model, 2.0**-k, args.t_end, 0.5)
        wall = time.perf_counter() - t0
        ratio = "" if prev is None else f"{prev / err:7.1f}"
        print(f"{'2^-' + str(k):>12} {err:24.3e} {ratio:>7} {wall:9.1f}", flush=True)
        prev = err


if __name__ == "__main__":
    main()
