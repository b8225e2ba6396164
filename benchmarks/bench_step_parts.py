"""Where an RK4 step of the reference vehicle goes: each part's marginal cost, by doing it twice.

Profilers do not see inside numba's compiled code, so this measures by difference: a copy of
HEAD's ``src`` (git archive) in which ``_kernel._accelerations`` does one of its parts twice,
on the same inputs, with the same results (each part overwrites what it writes):

* ``forces``: :func:`_forces` (every element's force; 4 calls per step);
* ``rows``: :func:`_fill` and :func:`_cterms` (the bodies' full arrays, every constraint row's
  coefficients, residual and quadratic term; 4 calls per step);
* ``schur``: :func:`_schur` (``M^-1 C^T`` and the Cholesky factor of ``C M^-1 C^T``; the 3
  calls per step at the RK4 stages 2-4; the projection's 1-2 more are not doubled).

Each variant and HEAD run in child processes two at a time (HEAD beside each variant, so
that both see the same machine), with one numba thread and their own numba cache (the first
call compiles, about 80 s each), on 8 nominal samples of the vehicle on a class D road for
``--t-end`` seconds; the best of three runs' process CPU time per sample and per 100 s
simulated is printed, and the difference with HEAD is the doubled part's cost.

Measured (2026-12-21, this project's 2-core machine, 10 s runs, after a compile; CPU seconds
per sample per 100 s simulated; two runs of the script, the first stopped after ``forces``):

=========  ==========  ===========  =========================================
variant    HEAD        doubled      the part's cost, share of HEAD's step
=========  ==========  ===========  =========================================
forces     2.20, 2.71  2.40, 2.73   +0.20, +0.03 s for 4 calls: 1-9 %
rows       3.10        3.56         +0.46 s for 4 calls: 15 %
schur      2.47        2.84         +0.37 s for 3 calls: 15 % (the
                                    projection's 1-2 calls more: 20-25 %)
=========  ==========  ===========  =========================================

HEAD's own time moves by a quarter between pairs (a shared machine), hence the pairs; the
differences are good to a few per cent of the step. The rows (the bodies' full arrays and
every row's coefficients, 4 times per step, and more in the projection's Newton) and the
Schur complement with its factorisation are the largest parts: on the vehicle every one of
the 20 rows touches the body, so ``C M^-1 C^T`` is dense and rebuilt at every stage; the
elements' forces are cheap.

Usage::

    python benchmarks/bench_step_parts.py              # all three parts, 10 s runs
    python benchmarks/bench_step_parts.py --part schur --t-end 20
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import machine_note

#: Per variant: a line of ``_accelerations`` as it reads in its source, and what is inserted
#: after it (the part once more, on the same inputs).
_PARTS = {
    "forces": ("    _forces(nd, IN, FE, rA, RA, vA, WA, F, T, f)\n",
               "    _forces(nd, IN, FE, rA, RA, vA, WA, F, T, f)\n"),
    "rows": ("    _cterms(nd, nb, CN, kin, rA, RA, vA, WA, f, df, ddf, Cb, Cbod, phi, gam, vrhs, cc)\n",
             "    _fill(nd, r, p, v, w, kin, rA, RA, vA, WA)\n"
             "    _cterms(nd, nb, CN, kin, rA, RA, vA, WA, f, df, ddf, Cb, Cbod, phi, gam, vrhs, cc)\n"),
    "schur": ("    if not reuse and not _schur(nr, IN, Cb, Cbod, MiCt, A):\n        return False\n",
              "    if not reuse and not _schur(nr, IN, Cb, Cbod, MiCt, A):\n        return False\n"),
}

_CHILD = r"""
import sys, time
sys.path.insert(0, sys.argv[2])
from _common import DT, road, vehicle_batch
from robustmbs import multibody as mb

t_end = float(sys.argv[1])
t, z = road(8, t_end)
veh, bm = vehicle_batch(z)

def once(t1):
    return mb.simulate(bm, t_end=t1, dt=DT, method="rk4-numba", initial="equilibrium",
                       points=veh.observation_points, bodies=None)

once(0.1)  # compile (or load the cache)
best = float("inf")
for _ in range(3):
    c0 = time.process_time()
    once(t_end)
    best = min(best, time.process_time() - c0)
print(f"RESULT {best / 8 * 100 / t_end:.4f}")
"""


def _tree(dest: Path, part: str | None) -> Path:
    """HEAD's ``src`` under ``dest``, with ``part``'s calls done twice (None: unchanged)."""
    root = Path(__file__).resolve().parents[1]
    dest.mkdir(parents=True)
    arch = subprocess.run(["git", "-C", str(root), "archive", "HEAD", "src"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch, check=True)
    kernel = dest / "src" / "robustmbs" / "multibody" / "_kernel.py"
    text = kernel.read_text(encoding="utf-8")
    if part is not None:
        a = text.index("def _accelerations(")
        b = text.index("@numba.njit", a)
        body = text[a:b]
        anchor, extra = _PARTS[part]
        if anchor not in body:
            raise SystemExit(f"_accelerations no longer reads {anchor!r}: update _PARTS")
        body = body.replace(anchor, anchor + extra, 1)
        text = text[:a] + body + text[b:]
        kernel.write_text(text, encoding="utf-8")
    return dest / "src"


def _start(src: Path, cache: Path, t_end: float) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(cache), "NUMBA_NUM_THREADS": "1"}
    bench = str(Path(__file__).resolve().parent)
    return subprocess.Popen([sys.executable, "-c", _CHILD, str(t_end), bench], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen, label: str) -> float:
    out, err = proc.communicate()
    lines = [ln for ln in out.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise SystemExit(f"{label} failed:\n{out}\n{err}")
    return float(lines[-1].split()[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", action="append", choices=list(_PARTS), help="the parts to double (default: all)")
    ap.add_argument("--t-end", type=float, default=10.0, help="simulated time per run [s] (10)")
    args = ap.parse_args()
    print(machine_note())
    print("CPU s per sample per 100 s simulated (one thread, best of 3 runs of 8 samples)")
    with tempfile.TemporaryDirectory(prefix="bench-step-parts-") as t:
        tmp = Path(t)
        head = _tree(tmp / "head", None)
        for k, part in enumerate(args.part or list(_PARTS)):
            src = _tree(tmp / part, part)
            # HEAD beside the variant, in a cache of its own per pair (both compile, then run)
            ph = _start(head, tmp / f"cache-head-{k}", args.t_end)
            pv = _start(src, tmp / f"cache-{part}", args.t_end)
            base, var = _result(ph, "HEAD"), _result(pv, part)
            calls = 3 if part == "schur" else 4
            print(f"{part:<7} HEAD {base:.3f}  doubled {var:.3f}  difference {var - base:+.3f} s "
                  f"({(var - base) / base:+.0%} of HEAD's step, {calls} calls per step)", flush=True)


if __name__ == "__main__":
    main()
