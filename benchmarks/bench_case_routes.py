"""Cost per design of the two frequency routes of a case, on the reference vehicle.

The affine route (every design variable a damping coefficient: one linearisation per sample,
each design an eigenproblem, designs along the first variable rank updates) against the general
route (each design re-linearised: static equilibrium and linearisation per design and sample),
at the same designs and samples, and the general route on a case whose second variable is the
rear suspension's spring rate (the case it exists for). Numbers per (design, sample) pair, on
the designs of a small tensor grid, threads as given.

Run: ``python benchmarks/bench_case_routes.py [--samples 32] [--grid 4] [--threads 2]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time

import numpy as np

from robustmbs.study import CaseProblem, build_case, default_config
from robustmbs.study._case import sample_parameters
from robustmbs.study._case_frequency import CaseBank, linear_arrays

SPEED = 6.12  # m/s, the reference study's calibrated speed


def spring_rate_case():
    """The reference study with d5 replaced by the rear suspension's spring rate [N/m]."""
    cfg = default_config()
    d = cfg.model_dump()["design"]
    d["method"] = "Nelder-Mead"
    d["variables"] = list(d["variables"])
    d["variables"][1] = {"name": "rear_spring_rate", "units": "N/m", "init": 24000.0, "lower": 12000.0,
                         "upper": 48000.0, "cov": 0.0,
                         "targets": [{"element": "suspension_r*", "quantity": "stiffness", "component": 2}]}
    return build_case(cfg.with_changes("design", **d))


def bank(case, n: int) -> tuple[CaseBank, float]:
    """The level-1 bank of ``n`` samples and its build time [s]."""
    t0 = time.perf_counter()
    params, mult = sample_parameters(case, np.arange(n), 1.0)
    arrays = linear_arrays(case, params, mult, case.d_init, slopes=case.affine)
    return CaseBank(arrays, np.ones(n, bool), tuple(case.d_init), np.arange(n)), time.perf_counter() - t0


def per_pair(case, b: CaseBank, ds: np.ndarray, threads: int, rank_update: bool) -> tuple[float, np.ndarray]:
    """Seconds per (design, sample) pair of performance_batch, best of two, and G."""
    best, G = np.inf, None
    for _ in range(2):
        prob = CaseProblem(case, speed=SPEED, bank=lambda level: b, n_samples=b.n_samples, threads=threads)
        t0 = time.perf_counter()
        G, _ = prob.performance_batch(ds, 1.0, rank_update=rank_update)
        best = min(best, time.perf_counter() - t0)
    return best / (ds.shape[0] * b.n_samples), G


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--grid", type=int, default=4, help="points per variable of the designs' tensor grid")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    affine = build_case(default_config())
    general = dataclasses.replace(affine, affine=False)
    spring = spring_rate_case()
    ds = np.array([[x, y] for x in np.linspace(400.0, 3600.0, a.grid) for y in np.linspace(150.0, 1500.0, a.grid)])
    ds_k = np.array([[x, y] for x in np.linspace(400.0, 3600.0, a.grid)
                     for y in np.linspace(14000.0, 40000.0, a.grid)])
    # warm the compiled kernels outside the timings
    b1, _ = bank(affine, 2)
    per_pair(affine, b1, ds[:2], a.threads, False)
    per_pair(general, bank(general, 2)[0], ds[:1], a.threads, False)
    b_aff, t_aff = bank(affine, a.samples)
    b_gen, t_gen = bank(general, a.samples)
    b_k, t_k = bank(spring, a.samples)
    rows = []
    t_plain, G_plain = per_pair(affine, b_aff, ds, a.threads, False)
    t_rank, G_rank = per_pair(affine, b_aff, ds, a.threads, True)
    t_g, G_g = per_pair(general, b_gen, ds, a.threads, False)
    t_s, _ = per_pair(spring, b_k, ds_k, a.threads, False)
    rows.append(("affine, plain (one modal form per pair)", t_plain, t_aff))
    rows.append(("affine, rank updates along d3", t_rank, t_aff))
    rows.append(("general (re-linearised), same designs", t_g, t_gen))
    rows.append(("general, d3 x rear spring rate", t_s, t_k))
    print(f"# bench_case_routes: reference vehicle, {a.samples} samples, {ds.shape[0]} designs, "
          f"{a.threads} threads; {platform.machine()}, {time.strftime('%Y-%m-%d')}")
    print("| route | ms per (design, sample) | vs affine plain | bank build [s] |")
    print("|---|---|---|---|")
    for name, t, tb in rows:
        print(f"| {name} | {1e3 * t:.3f} | {t / t_plain:.1f}x | {tb:.2f} |")
    print(f"\nsame numbers: general vs affine max rel {np.nanmax(np.abs(G_g / G_plain - 1)):.1e}, "
          f"rank vs plain {np.nanmax(np.abs(G_rank / G_plain - 1)):.1e}")


if __name__ == "__main__":
    main()
