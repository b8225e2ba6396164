"""The whole study's wall time by stage, against the issue's goal of 60 s on 2 cores.

Runs ``robustmbs study`` (through :func:`robustmbs.study.run_study`, no figures) on the
embedded reference case (``robustmbs/study/reference_study.toml``) with its default budget,
or with ``--full`` the paper-scale one (21 x 21 map x 500 samples, the optimisation, Table 1
with 2000 samples, time-domain verification), and prints the total, the breakdown by stage
(``summary.json``'s ``timings_s``) and the ratio to the 60 s goal.

    .venv/bin/python benchmarks/bench_study.py [--full] [--workers 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import tempfile

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one BLAS thread per process (see bench_frequency)

from _common import machine_note

from robustmbs.study import FULL_BUDGET, default_config, run_study, validate_config

GOAL_S = 60.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="the paper-scale budget")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="results directory (default: a temporary one)")
    args = ap.parse_args()
    data = default_config().model_dump()
    if args.full:
        data["budget"].update(FULL_BUDGET)
    data["execution"].update({"executor": "process", "workers": args.workers})
    cfg = validate_config(data)
    print(machine_note())
    b = cfg.budget
    print(f"budget: {'full' if args.full else 'default'}: map {b.map_grid}x{b.map_grid} x {b.map_samples} samples, "
          f"table {b.table_samples}, time domain {b.time_samples}; {args.workers} workers")
    with tempfile.TemporaryDirectory() as tmp:
        res = run_study(cfg, out=args.out or tmp, report=False)
    t = res.timings_s
    for k, v in t.items():
        if k != "total":
            print(f"  {k:14s} {v:7.1f} s  ({100 * v / t['total']:4.1f} %)")
    # the goal's scope (issue 5): the map, the optimisation, Table 1 at both designs and the
    # time-domain verification at both, with what they need (calibration, linearisation,
    # the PSDs of Fig. 4); the robustness analysis over 5 levels is reported beside it
    core = sum(v for k, v in t.items() if k not in ("total", "robustness"))
    print(f"  {'total':14s} {t['total']:7.1f} s  = {t['total'] / GOAL_S:.2f} x the {GOAL_S:.0f} s goal")
    print(f"  {'without robustness':14s} {core:7.1f} s  = {core / GOAL_S:.2f} x the {GOAL_S:.0f} s goal "
          "(the goal's scope: map, optimisation, Table 1, time-domain verification)")
    s = res.summary
    d_opt = ", ".join(f"{n} = {v:.0f}" for n, v in zip(s["design_names"], s["d_opt"], strict=True))
    print(f"d_opt: {d_opt} N s/m; mean G init {s['init']['mean_G']}, opt {s['opt']['mean_G']}")


if __name__ == "__main__":
    main()
