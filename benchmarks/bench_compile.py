"""Where a first run's compile time goes: each warm-up job in a fresh numba cache, kernel by kernel.

Each job of :mod:`robustmbs._warmup` (the time path, the frequency path) runs in a child
process of its own with ``NUMBA_CACHE_DIR`` pointing at a new empty folder, on the reference
study (or a case file) with the warm-up's tiny budget. The child reports its wall time and
its own CPU time (``resource.getrusage``: on a shared machine the CPU time is the number to
compare; the wall time grows with the load), and numba's compile events: for each compiled
function the time spent compiling it, exclusive of the functions it compiled on the way
(a callee compiled during its caller's typing is counted once, as its own), and the number
of specialisations (signatures) each entry point ended with (one is the aim: a second one is
another full compilation).

The compile time of a function includes LLVM's optimisation and machine code of everything
it calls (numba links its callees' IR into each compiled function's module and optimises the
whole again), so every level of functions between an entry point and the equations of
motion costs their compile time once more; the LLVM column is the time spent holding
numba's LLVM lock (parsing, linking, optimising, machine code), the rest is numba's typing
and lowering.

``--env KEY=VALUE`` (repeatable) sets variables in the children, to compare variants in the
same conditions: ``--env NUMBA_OPT=1``. ``--src DIR`` (repeatable) compiles another source
tree (a copy of ``src`` with a change), in the same rounds. ``--repeat N`` alternates the
variants N times. ``--run`` also times the job three times more in the same child, once
compiled (its run time: mostly Python at this budget).

Measured on the reference study (2026-12-20, two cores under a load of 6-11 from other
work, so the CPU times, not the wall times, compare; the working tree of that day):

===============================================  ==========  ===============
variant                                          time path   frequency path
===============================================  ==========  ===============
both jobs compile ``_fd_batch`` (before)         95.1 s      99.5 s
disjoint jobs, one specialisation per function   91.8 s      61.5 s
the same, ``NUMBA_OPT=1``                        86.8 s
===============================================  ==========  ===============

Measured again on a quiet machine (2026-12-21, load 0.4-1.1, ec8c0da; one run per line, in
a fresh cache each; compile time, LLVM's share in brackets; the time path's job compiles
``_fd_batch`` too when run alone):

=================================================  ==================  ================
variant                                            time path           frequency path
=================================================  ==================  ================
default                                            60.1 s (35.5 s)     54.0 s (35.4 s)
``NUMBA_OPT=0``                                    62.1 s (28.0 s)
``NUMBA_OPT=1``                                    71.7 s (37.6 s)
``NUMBA_LOOP_VECTORIZE=0``, ``SLP_VECTORIZE=0``    61.1 s (36.0 s)
no CPython or cfunc wrapper for the callees        70.5 s (37.9 s),
                                                   default beside it
                                                   71.0 s (40.8 s)
the vehicle's unused elements and row types cut    64.5 s (38.7 s),
(an upper bound of a kernel specialised to the     default beside it
model; wrong for other models)                     78.8 s (45.9 s)
=================================================  ==================  ================

The same source compiled in 60 to 79 s in these runs: none of the variants is outside that
spread except perhaps the cut kernel (0.82 of the run beside it). LLVM's optimisation level
moves little because most of LLVM's time is machine code (at ``NUMBA_OPT=0`` it still takes
28 s: every compiled level's module, callees linked in, is code-generated again), and the
rest is numba's own typing and lowering (a cProfile of the equilibrium's job: type inference
and lowering spread over some 40 functions and 15,000 IR instructions, no single hot spot).

And (2026-12-21, load 0.3-1.4, the frequency path's job, a fresh cache each): the frequency
path's two middle levels (``sample_blocks``, ``modal_form``) inlined into their callers
(``inline="always"``), to spare their modules' separate optimisation and machine code: 59.9 and
53.4 s of compile against 45.6 s for the source as it is (one run that morning): worse, since
the inlined levels are typed again in each of their two callers. Not adopted.

Usage::

    python benchmarks/bench_compile.py                              # both jobs, default settings
    python benchmarks/bench_compile.py --job "time path" --env NUMBA_OPT=1 --env NUMBA_OPT=3
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import machine_note

_CHILD = r"""
import json, os, resource, sys, time
t_start = time.perf_counter()
from numba.core import event
import robustmbs._warmup as wu

job, study, run_too = sys.argv[1], sys.argv[2] or None, sys.argv[3] == "1"
from robustmbs.study import build_case, load_config
case = build_case(load_config(study), None)
data, speed = wu._tiny(case)
t_import = time.perf_counter() - t_start
with event.install_recorder("numba:compile") as rec, event.install_recorder("numba:llvm_lock") as llvm:
    wall_job = wu._job(job, data, speed)
# time inside LLVM (parsing, linking, optimising, machine code) against numba's own Python
# work (typing, lowering): the outermost holds of the LLVM lock
depth, t_llvm, t_open = 0, 0.0, 0.0
for ts, ev in llvm.buffer:
    if ev.is_start:
        depth += 1
        if depth == 1:
            t_open = ts
    else:
        depth -= 1
        if depth == 0:
            t_llvm += ts - t_open
ru = resource.getrusage(resource.RUSAGE_SELF)
cpu = ru.ru_utime + ru.ru_stime
# exclusive compile time per function: an END closes the innermost open START
stack, excl, incl = [], {}, {}
for ts, ev in rec.buffer:
    d = ev.data["dispatcher"]
    name = f"{d.py_func.__module__.rsplit('.', 1)[-1]}.{d.py_func.__name__}"
    if ev.is_start:
        stack.append([name, ts, 0.0])
    else:
        n, t0, child = stack.pop()
        dt = ts - t0
        excl[n] = excl.get(n, 0.0) + dt - child
        incl[n] = incl.get(n, 0.0) + dt
        if stack:
            stack[-1][2] += dt
sigs = {}
for mod in ("robustmbs.multibody._kernel", "robustmbs.solvers._power_kernels"):
    m = sys.modules.get(mod)
    for k, v in vars(m).items() if m else ():
        if hasattr(v, "signatures") and hasattr(v, "py_func") and v.signatures:
            sigs[f"{mod.rsplit('.', 1)[-1]}.{k}"] = [str(s) for s in v.signatures]
out = {"wall_job": wall_job, "import": t_import, "cpu": cpu, "llvm": t_llvm, "excl": excl, "incl": incl, "sigs": sigs}
if run_too:
    c0, t0 = time.process_time(), time.perf_counter()
    for _ in range(3):
        wu._job(job, data, speed)
    out["run_cpu"], out["run_wall"] = (time.process_time() - c0) / 3, (time.perf_counter() - t0) / 3
print("RESULT " + json.dumps(out))
"""


def child(job: str, study: str | None, env_extra: dict[str, str], run_too: bool, src: Path) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench-compile-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(src), **env_extra}
        res = subprocess.run([sys.executable, "-c", _CHILD, job, study or "", "1" if run_too else "0"],
                             env=env, capture_output=True, text=True, check=False)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")]
    if res.returncode != 0 or not lines:
        raise SystemExit(f"{job} ({env_extra}) failed:\n{res.stdout}\n{res.stderr}")
    return json.loads(lines[-1][len("RESULT "):])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--job", action="append", choices=["equilibrium", "time path", "frequency path"],
                    help="the warm-up job (default: the time path and the frequency path; in a fresh cache the "
                         "time path's job also compiles the equilibrium's kernel, which its static "
                         "equilibrium calls)")
    ap.add_argument("--study", type=Path, default=None, help="a case file (default: the reference study)")
    ap.add_argument("--env", action="append", default=[], metavar="KEY=VALUE[,KEY=VALUE]",
                    help="a variant: variables set in its children (repeat for several variants)")
    ap.add_argument("--repeat", type=int, default=1, help="rounds over the variants")
    ap.add_argument("--src", action="append", type=Path, default=[],
                    help="a source tree (a folder holding robustmbs/) to compare (repeatable; default: a "
                         "copy of this checkout's src taken at the start, so that edits made during the "
                         "runs do not change what they compile)")
    ap.add_argument("--run", action="store_true", help="also time the job again once compiled")
    ap.add_argument("--top", type=int, default=8, help="functions listed per run, by exclusive time")
    ap.add_argument("--dump", type=Path, default=None, help="write every run's full record (JSON lines) here")
    args = ap.parse_args()
    print(machine_note())
    variants = [dict(kv.split("=", 1) for kv in v.split(",")) for v in args.env] or [{}]
    with tempfile.TemporaryDirectory(prefix="bench-compile-src-") as t:
        srcs = args.src
        if not srcs:
            srcs = [Path(t) / "src"]
            shutil.copytree(Path(__file__).resolve().parents[1] / "src", srcs[0],
                            ignore=shutil.ignore_patterns("__pycache__"))
        rounds(args, variants, srcs)


def rounds(args: argparse.Namespace, variants: list[dict[str, str]], srcs: list[Path]) -> None:
    for rnd in range(args.repeat):
        for job in args.job or ["time path", "frequency path"]:
            for var, src in [(v, s) for s in srcs for v in variants]:
                r = child(job, None if args.study is None else str(args.study), var, args.run, src)
                if args.dump is not None:
                    with args.dump.open("a", encoding="utf-8") as fh:
                        fh.write(json.dumps({"job": job, "env": var, "src": str(src), **r}) + "\n")
                label = ",".join(f"{k}={v}" for k, v in var.items()) or "default"
                if len(srcs) > 1:
                    label = f"{src.parent.name}/{src.name} {label}"
                total = sum(r["excl"].values())
                run = f"   run: cpu {r['run_cpu']:5.2f} s wall {r['run_wall']:5.2f} s" if "run_cpu" in r else ""
                print(f"[{rnd}] {job:<15} {label:<24} job wall {r['wall_job']:6.1f} s  process cpu "
                      f"{r['cpu']:6.1f} s  compile {total:6.1f} s (LLVM {r['llvm']:6.1f} s){run}")
                for name, t in sorted(r["excl"].items(), key=lambda kv: -kv[1])[:args.top]:
                    print(f"      {name:<40} {t:6.1f} s excl  {r['incl'][name]:6.1f} s incl")
                multi = {k: v for k, v in r["sigs"].items() if len(v) > 1}
                for name, s in multi.items():
                    print(f"      {name}: {len(s)} specialisations: " + " | ".join(x[:200] for x in s))


if __name__ == "__main__":
    main()
