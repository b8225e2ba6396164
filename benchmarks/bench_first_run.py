"""The first ``robustmbs study`` on a fresh install against the second: wall time, compile included.

Each run is the command line in a subprocess, as a user types it, with ``NUMBA_CACHE_DIR``
pointing at a new empty folder: the first run finds no compiled kernel (a fresh clone or a
fresh ``pip install``), the second finds the first one's. ``--compare`` adds a first run with
``--no-compile-ahead`` (the kernels compiled one after the other as the stages reach them,
as before issue 14), in its own empty cache. Stage times come from each run's summary.json.

Measured (``--clone`` or the working tree, the reference study, this project's 2-core machine,
2026-12-20 and (the first two pairs, a quiet machine, the trees at e68d5ec and ec8c0da) 2026-12-21, shared
with other work; wall times, stage times from summary.json; "stages" of a first run include
the waits for the kernels; the load is sampled during each run, its own processes included):

==============================  =====  ======  =========  ==================================
run                             load   wall    stages     compile-ahead
==============================  =====  ======  =========  ==================================
first (empty cache), e68d5ec    0.2-2  139 s   132 s      90 s beside the stages (equilibrium
                                                          42 s then time 44 s; frequency 55 s)
second (cache warm), e68d5ec    1.6-2  70 s    64 s       none
first (empty cache), ec8c0da    0.6-2  130 s   123 s      85 s beside the stages (equilibrium
                                                          44 s then time 38 s; frequency 54 s)
second (cache warm), ec8c0da    1.9-2  68 s    63 s       none
first (empty cache), 112de14    0.1-2  151 s   63 s       83 s before the stages (frequency
                                                          53 s, time 78 s, in parallel)
second (cache warm), 112de14    1.5-2  64 s    60 s       none
first (empty cache), cc1ad6f    1.8-2  145 s   138 s      96 s beside the stages (equilibrium
                                                          47 s then time 46 s; frequency 62 s)
second (cache warm), cc1ad6f    2.0-2  66 s    61 s       none
first (empty cache), 2d37741    0.6-2  166 s   75 s       87 s (frequency 58 s, time 82 s)
second (cache warm), 2d37741    0.6-2  75 s    70 s       none
first (empty cache), 84e2ca6    3-4    204 s   116 s      83 s (frequency 55 s, time 78 s)
second (cache warm), 84e2ca6    3-4    118 s   113 s      none
first (empty cache), 43e1fe1    7-10   772 s   276 s      481 s (frequency 349 s, time 450 s)
second (cache warm), 43e1fe1    5-7    269 s   257 s      none
==============================  =====  ======  =========  ==================================

The 112de14 and cc1ad6f pairs are one ``--baseline 112de14`` run (ratio first 0.96, second
1.03). At cc1ad6f the frequency-path stages (30 s) ran while the RK4 kernel compiled, and the
first run is at the two cores' floor: about 155 s of CPU compiling (47 + 62 + 46 s) plus 128 s of
stages (the time-domain stage alone 83 s: 32 records of 100 s at about 2.6 s of CPU each) is
283 s of CPU, 141 s on two cores. At ec8c0da on a quiet machine: 54 s before the first stage
(the frequency path's kernels), 27 s of frequency-path stages while the RK4 kernel compiled,
37 s of the time-domain stage; the second run's stages, 63 s (43 s of them the time-domain
stage), are already more than a minute.

Usage::

    python benchmarks/bench_first_run.py                # the reference study, first and second run
    python benchmarks/bench_first_run.py --quick        # a tiny budget: compile time dominates
    python benchmarks/bench_first_run.py --quick --compare
    python benchmarks/bench_first_run.py --baseline 112de14   # that commit's runs, then HEAD's, and the ratios
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _common import machine_note

#: The ``--quick`` study: the reference study's case file with this [budget] (the same model,
#: uncertainty and solvers, hence the same kernels to compile, and little to run).
QUICK_BUDGET = """[budget]
map_grid = 3
map_samples = 8
table_samples = 8
time_samples = 2
time_duration = 10.0
robustness_levels = [0.0, 1.0]
robustness_grid = 2
robustness_samples = 4
maxfev = 10
robustness_maxfev = 5

"""


def quick_case(path: Path) -> None:
    """Write the reference study with :data:`QUICK_BUDGET` in place of its [budget] to ``path``."""
    import importlib.resources

    text = importlib.resources.files("robustmbs.study").joinpath("reference_study.toml").read_text(encoding="utf-8")
    head, sep, rest = text.partition("\n[budget]\n")
    if not sep:
        raise SystemExit("the reference study has no [budget] table to replace")
    tail = rest[rest.index("\n["):]  # the next table
    path.write_text(head + "\n" + QUICK_BUDGET + tail.lstrip("\n"), encoding="utf-8")


class _Load:
    """The 1-minute load average sampled every 5 s while open: its range, for the record."""

    def __enter__(self) -> _Load:
        self.values = [os.getloadavg()[0]]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def _sample(self) -> None:
        while not self._stop.wait(5.0):
            self.values.append(os.getloadavg()[0])

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def __str__(self) -> str:
        return f"load {min(self.values):.1f}-{max(self.values):.1f}"


def run(tmp: Path, label: str, cache: Path, study: Path | None, extra: list[str],
        src: Path | None = None) -> dict[str, float]:
    out = tmp / f"out-{label.split()[0]}-{len(list(tmp.iterdir()))}"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "COLUMNS": "200"}
    if src is not None:  # the fresh clone's package ahead of any installed one
        env["PYTHONPATH"] = str(src)
    cmd = [sys.executable, "-m", "robustmbs", "study", *([str(study)] if study else []), "--out", str(out),
           "--no-report", *extra]
    t0 = time.perf_counter()
    with _Load() as load:
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False, cwd=tmp)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(f"{label}: {' '.join(cmd)} failed:\n{res.stdout}\n{res.stderr}")
    compiled = [ln for ln in res.stderr.splitlines() if ln.startswith(("compiled the numba", "compiling the"))]
    stages = json.loads((out / "summary.json").read_text())["timings_s"]
    print(f"{label:<28} wall {wall:6.1f} s   stages {stages.get('total', float('nan')):6.1f} s   ({load})   "
          + "  ".join(f"{k} {v:.1f}" for k, v in stages.items() if k != "total"), flush=True)
    for line in compiled:
        print(f"{'':<28} {line}")
    return {"wall": wall, **stages}


def _clone(tmp: Path, rev: str) -> tuple[Path, str]:
    """``src`` of revision ``rev`` extracted under ``tmp/<rev>`` (git archive); its short hash."""
    root = Path(__file__).resolve().parents[1]
    short = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", rev], capture_output=True, text=True,
                           check=True).stdout.strip()
    dest = tmp / f"clone-{short}-{len(list(tmp.glob('clone-*')))}"  # --baseline HEAD: two clones of one commit
    dest.mkdir()
    archive = subprocess.run(["git", "-C", str(root), "archive", rev, "src"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest / "src", short


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a tiny budget (compile time dominates)")
    ap.add_argument("--compare", action="store_true", help="also a first run without --compile-ahead")
    ap.add_argument("--clone", action="store_true",
                    help="run a fresh clone of HEAD (git archive), so that edits to the working tree during the "
                         "runs cannot invalidate the cache between them")
    ap.add_argument("--baseline", metavar="REV", default=None,
                    help="also a first and a second run of a fresh clone of REV (e.g. an older commit), before "
                         "HEAD's, and the ratios HEAD / REV (implies --clone)")
    args = ap.parse_args()
    print(machine_note())
    with tempfile.TemporaryDirectory(prefix="bench-first-run-") as t:
        tmp = Path(t)
        study = None
        if args.quick:
            study = tmp / "quick.toml"
            quick_case(study)
        base = None
        if args.baseline:
            bsrc, bhead = _clone(tmp, args.baseline)
            print(f"baseline: fresh clone of {bhead}")
            base = (run(tmp, f"first run, {bhead}", tmp / "cache-base", study, [], bsrc),
                    run(tmp, f"second run, {bhead}", tmp / "cache-base", study, [], bsrc))
        src = None
        head = "working tree"
        if args.clone or args.baseline:
            src, head = _clone(tmp, "HEAD")
            print(f"fresh clone of {head}")
        cache = tmp / "numba-cache"
        first = run(tmp, f"first run (empty cache), {head}", cache, study, [], src)
        second = run(tmp, f"second run (cache warm), {head}", cache, study, [], src)
        if base is not None:
            print(f"ratio {head} / {bhead}: first run {first['wall'] / base[0]['wall']:.2f}, "
                  f"second run {second['wall'] / base[1]['wall']:.2f}")
        if args.compare:
            run(tmp, "first run, no compile-ahead", tmp / "numba-cache-2", study, ["--no-compile-ahead"], src)


if __name__ == "__main__":
    main()
