"""Coverage of every confidence interval the project publishes, over replications of known laws.

For each law (normal, Gamma(4), lognormal(0, 0.5)) and N = 16, 50, 200, R independent data
sets are drawn and the share of the nominal 95 % intervals that hold the true value is
printed with its binomial standard error sqrt(p (1 - p) / R), as a markdown table (also
written to ``--out``). The intervals are computed by the library's own functions, vectorised
over the replications (the trailing axis):

* mean of X: ``mean_estimate`` (Student t), also ``robust_cost(...).mean_G``;
* variance of X: ``variance_estimate`` (Bonett; ``robust_cost(...).var_G``), beside the
  normal-theory chi-square interval and the former symmetric interval for comparison;
* D = E||G - g*||^2 for G of two independent components of the law and g* one standard
  deviation below the mean (so that Y is skewed): ``design._cost.cost_arrays``, the
  vectorised core of ``robust_cost`` (Hall's interval), beside Student's t on Y;
* a paired difference D(b) - D(a) with G_b = 0.9 G_a + 0.3 sigma (common random numbers):
  Hall's interval on Y_b - Y_a, the rule of ``paired_difference``;
* multi-fidelity mean, variance and D of a high-fidelity X from N paired samples of
  lo = X (1 + 0.01 e) (a cheap model within about 1 %) and m = 10 N extra lo samples, and
  the variance of hi = X + 1.5 sigma e from N paired samples of lo = X (rho about 0.55: the
  time path's record noise beside the frequency path's exact PSD):
  ``multifidelity_mean`` / ``multifidelity_variance`` (D: ``multifidelity_cost``'s rule, the
  mean on Y); the median variance reduction factor is printed beside;
* Sobol indices of the Ishigami function (first-order and total, 3 inputs) from
  ``sobol_indices`` at N = 200, 1000 and 5000 pick-freeze rows, R / 20 replications.

    .venv/bin/python benchmarks/bench_coverage.py [--reps 4000] [--seed 0] [--out coverage.md]

The default run takes about a minute on one core. Not a test.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
from scipy import stats

from robustmbs.design._cost import cost_arrays
from robustmbs.stochastic import (
    mean_estimate,
    multifidelity_mean,
    multifidelity_variance,
    sobol_indices,
    variance_estimate,
)
from robustmbs.stochastic._estimators import mean_arrays

NS = (16, 50, 200)
CONF = 0.95
LAWS = ("normal", "Gamma(4)", "lognormal(0,0.5)")


def draw(law: str, rng: np.random.Generator, shape: tuple[int, ...]) -> tuple[np.ndarray, float, float]:
    """Samples of ``shape`` and the law's mean and variance."""
    if law == "normal":
        return rng.standard_normal(shape), 0.0, 1.0
    if law == "Gamma(4)":
        return rng.gamma(4.0, size=shape), 4.0, 4.0
    s = 0.5
    return rng.lognormal(0.0, s, size=shape), math.exp(s * s / 2), (math.exp(s * s) - 1) * math.exp(s * s)


def covered(lo, hi, truth) -> np.ndarray:
    return (np.asarray(lo) <= truth) & (truth <= np.asarray(hi))


def cell(hits: np.ndarray) -> str:
    p = float(np.mean(hits))
    return f"{p:.3f} ± {math.sqrt(max(p * (1 - p), 1e-12) / hits.size):.3f}"


def vrf(e) -> str:
    return f" (VRF {np.median(e.variance_reduction):.1f})"


def scalar_rows(law: str, n: int, R: int, rng: np.random.Generator) -> dict[str, str]:
    out: dict[str, str] = {}
    x, mu, var = draw(law, rng, (n, R))
    e = mean_estimate(x, CONF)
    out["mean (Student t)"] = cell(covered(e.ci_low, e.ci_high, mu))
    v = variance_estimate(x, CONF)
    out["variance (Bonett, published)"] = cell(covered(v.ci_low, v.ci_high, var))
    c = variance_estimate(x, CONF, method="chi2")
    out["variance (chi-square, normal theory)"] = cell(covered(c.ci_low, c.ci_high, var))
    # The former interval, s^2 -/+ z sqrt((m4 - (n-3)/(n-1) s^4) / n), for comparison.
    d = x - x.mean(axis=0)
    s2 = (d * d).sum(0) / (n - 1)
    se = np.sqrt(np.maximum(((d**4).mean(0) - (n - 3) / (n - 1) * s2 * s2) / n, 0.0))
    z = stats.norm.ppf(0.975)
    out["variance (former symmetric)"] = cell(covered(np.maximum(s2 - z * se, 0.0), s2 + z * se, var))

    # D: G of two components of the law, g* one standard deviation below the mean.
    sd = math.sqrt(var)
    G, _, _ = draw(law, rng, (R, n, 2))
    target = np.full(2, mu - sd)
    truth_D = 2.0 * (var + sd * sd)
    arr = cost_arrays(G, np.ones((R, n), dtype=bool), target, CONF)
    out["D (Hall, published)"] = cell(covered(arr["D_lo"], arr["D_hi"], truth_D))
    t = stats.t.ppf(0.975, n - 1)
    out["D (Student t, former)"] = cell(covered(arr["D"] - t * arr["D_se"], arr["D"] + t * arr["D_se"], truth_D))

    # Paired difference: G_b = 0.9 G_a + 0.3 sd on the same samples.
    Gb = 0.9 * G + 0.3 * sd
    yb = np.sum((Gb - target) ** 2, axis=-1)
    ya = arr["y"]
    mb = 0.9 * mu + 0.3 * sd - (mu - sd)
    truth_diff = 2.0 * (0.81 * var + mb * mb) - truth_D
    _, _, lo, hi = mean_arrays((yb - ya)[..., None], np.ones((R, n), dtype=bool), CONF, "hall")
    out["paired difference of D (Hall)"] = cell(covered(lo[..., 0], hi[..., 0], truth_diff))

    # Multi-fidelity: hi = X, lo = X (1 + 0.01 e), m = 10 n extra cheap samples.
    m = 10 * n
    u, _, _ = draw(law, rng, (n + m, R))
    lo_all = u * (1.0 + 0.01 * rng.standard_normal(u.shape))
    mf = multifidelity_mean(u[:n], lo_all[:n], lo_all[n:], CONF)
    out["multi-fidelity mean"] = cell(covered(mf.ci_low, mf.ci_high, mu)) + vrf(mf)
    mv = multifidelity_variance(u[:n], lo_all[:n], lo_all[n:], CONF)
    out["multi-fidelity variance"] = cell(covered(mv.ci_low, mv.ci_high, var)) + vrf(mv)
    # ... and a cheap model that misses much of the expensive one's spread: hi = lo + 1.5 sd e
    # (rho about 0.55), as the time path's record noise beside the exact-PSD frequency path
    hi_far = u[:n] + 1.5 * sd * rng.standard_normal(u[:n].shape)
    mw = multifidelity_variance(hi_far, u[:n], u[n:], CONF)
    out["multi-fidelity variance, rho 0.55"] = cell(covered(mw.ci_low, mw.ci_high, 3.25 * var)) + vrf(mw)
    Gu, _, _ = draw(law, rng, (n + m, R, 2))
    Gl = Gu * (1.0 + 0.01 * rng.standard_normal(Gu.shape))
    Yh = np.sum((Gu[:n] - target) ** 2, axis=-1)
    Yl = np.sum((Gl - target) ** 2, axis=-1)
    md = multifidelity_mean(Yh, Yl[:n], Yl[n:], CONF)
    out["multi-fidelity D"] = cell(covered(md.ci_low, md.ci_high, truth_D)) + vrf(md)
    return out


def ishigami(u: np.ndarray) -> np.ndarray:
    x = -math.pi + 2.0 * math.pi * u
    return np.sin(x[..., 0]) + 7.0 * np.sin(x[..., 1]) ** 2 + 0.1 * x[..., 2] ** 4 * np.sin(x[..., 0])


def sobol_rows(R: int, rng: np.random.Generator) -> tuple[tuple[int, ...], dict[str, list[str]]]:
    a, b, p = 7.0, 0.1, math.pi
    V = a * a / 8 + b * p**4 / 5 + b * b * p**8 / 18 + 0.5
    V1, V13 = 0.5 * (1 + b * p**4 / 5) ** 2, 8 * b * b * p**8 / 225
    first = np.array([V1, a * a / 8, 0.0]) / V
    total = np.array([V1 + V13, a * a / 8, V13]) / V
    ns = (200, 1000, 5000)
    rows: dict[str, list[str]] = {}
    for n in ns:
        A, B = rng.uniform(size=(2, R, n, 3))
        AB = np.repeat(A[None], 3, axis=0)
        for g in range(3):
            AB[g][..., g] = B[..., g]
        # Rows on axis 0 for the estimator, the replications trailing.
        s = sobol_indices(ishigami(A).T, ishigami(B).T, np.moveaxis(ishigami(AB), 1, 2), confidence=CONF)
        for g in range(3):
            rows.setdefault(f"Sobol first-order x{g + 1} (Ishigami)", []).append(
                cell(covered(s.first.ci_low[g], s.first.ci_high[g], first[g])))
            rows.setdefault(f"Sobol total x{g + 1} (Ishigami)", []).append(
                cell(covered(s.total.ci_low[g], s.total.ci_high[g], total[g])))
    return ns, rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=4000, help="replications per cell (default 4000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="also write the markdown table to this file")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    lines = [
        f"Coverage of nominal 95 % intervals, {args.reps} replications per cell (binomial "
        f"standard error after ±; seed {args.seed}).",
        "",
        "| interval | law | " + " | ".join(f"N = {n}" for n in NS) + " |",
        "|---|---|" + "---|" * len(NS),
    ]
    for law in LAWS:
        cells = [scalar_rows(law, n, args.reps, rng) for n in NS]
        for key in cells[0]:
            lines.append(f"| {key} | {law} | " + " | ".join(c[key] for c in cells) + " |")
    r_sobol = max(args.reps // 20, 50)
    ns, rows = sobol_rows(r_sobol, rng)
    lines += [
        "",
        f"Sobol indices of the Ishigami function (a = 7, b = 0.1), {r_sobol} replications:",
        "",
        "| interval | " + " | ".join(f"N = {n}" for n in ns) + " |",
        "|---|" + "---|" * len(ns),
    ]
    lines += [f"| {k} | " + " | ".join(v) + " |" for k, v in rows.items()]
    lines += ["", f"({time.perf_counter() - t0:.0f} s)"]
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
