"""Error per cost of the study's samplers (mc, lhs, sobol) on its frequency-path estimates.

The quantities are those of Table 1's frequency columns: the mean of each performance
component and the robust cost D = E||G - g*||^2 (weighted), at the case's initial design
d_init, by the frequency path (every sample linearised and its G from Eq. (7)). For each
sampler and each N, ``--seeds`` independent designs of N points (independent seeds: plain
Monte Carlo samples, one Latin hypercube, one scramble of Sobol') give the estimate; the
RMS error over the seeds is taken against a reference from ``--reference`` points (scrambled
Sobol' in replicates, its own standard error printed beside: it must be well below the errors
it is compared with). Every sample costs the same (one linearisation and one frequency
response), so the error at a given N is the error per cost; the variance reduction factor is
MSE(mc) / MSE(sampler) at the same N (the number of Monte Carlo samples one LHS / Sobol'
sample is worth). The RMS errors carry their own sampling error (about 1 / sqrt(2 seeds)
relative).

    .venv/bin/python benchmarks/bench_samplers.py [CASE.toml] [--seeds 12] [--sizes 16,64,256]
                                                  [--reference 4096] [--out samplers.md]

Default: the embedded reference study (the vehicle, its germs: body and seat inertia, tyre
stiffness and damping), about 2-3 minutes on 2 idle cores. Not a test.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import machine_note

from robustmbs.stochastic import (
    LatinHypercubeSampler,
    MonteCarloSampler,
    ReplicatedSampler,
    SobolSampler,
    replicate_mean,
)
from robustmbs.study import CaseProblem, build_case, calibrate_speed, default_config, load_config
from robustmbs.study._case import parameter_space, parameters_from_germs
from robustmbs.study._case_frequency import CaseBank, linear_arrays

#: Rows linearised and evaluated per call (bounds the memory of the bank's matrices).
_CHUNK = 256


def evaluate(case, speed: float, germs: np.ndarray, level: float, threads: int) -> np.ndarray:
    """Per row of ``germs`` (n, n_germs): (G_1, ..., G_ng, Y) at d_init, G in the components'
    units, Y = sum_k w_k (G_k - g*_k)^2; NaN rows for failed samples."""
    d = np.asarray(case.d_init, float)
    out = np.full((germs.shape[0], case.n_g + 1), np.nan)
    for lo in range(0, germs.shape[0], _CHUNK):
        sl = slice(lo, min(germs.shape[0], lo + _CHUNK))
        params, mult = parameters_from_germs(case, germs[sl], level)
        arrays = linear_arrays(case, params, mult, d, slopes=case.affine)
        n = sl.stop - sl.start
        bank = CaseBank(arrays, np.ones(n, bool), tuple(d), np.arange(n), germs[sl])
        prob = CaseProblem(case, speed=speed, bank=lambda lv, b=bank: b, n_samples=n, threads=threads, scaled=True)
        G, ok = prob.performance_batch(d[None], level)
        G = np.where(ok[0][:, None], G[0], np.nan)
        out[sl, : case.n_g] = G / case.scale
        out[sl, case.n_g] = np.sum((G - case.target) ** 2, axis=1)
    return out


def designs(kind: str, n: int, seed: int, n_germs: int) -> np.ndarray:
    """One design of ``n`` points of ``kind`` from ``seed``, (n, n_germs)."""
    idx = np.arange(n)
    if kind == "mc":
        return MonteCarloSampler().uniforms(seed, idx, n_germs)
    if kind == "lhs":
        return LatinHypercubeSampler(n).uniforms(seed, idx, n_germs)
    return SobolSampler(n).uniforms(seed, idx, n_germs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", nargs="?", default=None, help="a case file (default: the embedded reference study)")
    ap.add_argument("--seeds", type=int, default=12, help="independent designs per sampler and N")
    ap.add_argument("--sizes", default="16,64,256", help="the N compared, comma-separated")
    ap.add_argument("--reference", type=int, default=4096, help="points of the reference (power of two, >= 256)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=None, help="also write the table to this markdown file")
    a = ap.parse_args(argv)
    sizes = [int(x) for x in a.sizes.split(",")]
    cfg = default_config() if a.case is None else load_config(a.case)
    case = build_case(cfg, None if a.case is None else Path(a.case).resolve().parent)
    speed, _ = calibrate_speed(case)
    level = float(cfg.uncertainty.level)
    n_germs = parameter_space(case).n_germs
    names = [*case.performance_names, "D"]
    t0 = time.perf_counter()

    # the reference: 8 independent scrambles of Sobol' (its standard error from their spread)
    ref_s = ReplicatedSampler("sobol", a.reference // 8, 8)
    ref_y = evaluate(case, speed, ref_s.uniforms(cfg.seed + 10**6, np.arange(ref_s.n_total), n_germs), level,
                     a.threads)
    ref = replicate_mean(ref_y, ref_s.replicate_of(np.arange(ref_s.n_total)))
    t1 = time.perf_counter()

    # the estimates: Sobol' and MC designs are nested (their prefixes are designs of the smaller
    # N), so one design of the largest N per seed serves every N; each LHS is a design of its own N
    est = {k: np.full((len(sizes), a.seeds, len(names)), np.nan) for k in ("mc", "lhs", "sobol")}
    big = max(sizes)
    for s in range(a.seeds):
        seed = cfg.seed + 1 + s
        for kind in ("mc", "sobol"):
            y = evaluate(case, speed, designs(kind, big, seed, n_germs), level, a.threads)
            for j, n in enumerate(sizes):
                est[kind][j, s] = np.nanmean(y[:n], axis=0)
        for j, n in enumerate(sizes):
            y = evaluate(case, speed, designs("lhs", n, seed, n_germs), level, a.threads)
            est["lhs"][j, s] = np.nanmean(y, axis=0)
    elapsed = time.perf_counter() - t0
    # the cost of one sample, timed after the reference (which pays for the compilation)
    per_sample = (time.perf_counter() - t1) / (a.seeds * (2 * big + sum(sizes)))

    truth = np.asarray(ref.value)
    rms = {k: np.sqrt(np.nanmean((v - truth) ** 2, axis=1)) for k, v in est.items()}  # (n_sizes, n_q)
    units = [f" [{o.units}]" for o in case.outputs] + [" (weighted)"]
    d_init = ", ".join(f"{n} = {v:g}" for n, v in zip(case.design_names, case.d_init, strict=True))
    lines = [f"# Samplers on the frequency path of {cfg.name!r} at d_init ({d_init})", "",
             f"{machine_note()}; {a.seeds} seeds per sampler and N; reference {ref_s.n_total} scrambled Sobol' "
             f"points in 8 replicates; {per_sample * 1e3:.2f} ms per sample (linearisation + frequency path); "
             f"{elapsed:.0f} s in all.", "",
             "Reference values (their standard error from the replicates): "
             + "; ".join(f"{n} {v:.6g} +/- {e:.2g}" for n, v, e in zip(names, truth, np.asarray(ref.stderr),
                                                                        strict=True)), "",
             "RMS error of the estimate over the seeds (relative to the reference value), and the variance "
             "reduction factor MSE(mc) / MSE(sampler):", "",
             "| quantity | N | mc | lhs | sobol | VRF lhs | VRF sobol |", "|---|---|---|---|---|---|---|"]
    for q, name in enumerate(names):
        for j, n in enumerate(sizes):
            r = {k: rms[k][j, q] for k in rms}
            rel = {k: r[k] / abs(truth[q]) for k in r}
            label = f"{'' if name == 'D' else 'mean '}{name}{units[q]}"
            lines.append(f"| {label} | {n} | {rel['mc']:.2e} | {rel['lhs']:.2e} | {rel['sobol']:.2e} | "
                         f"{(r['mc'] / r['lhs']) ** 2:.3g} | {(r['mc'] / r['sobol']) ** 2:.3g} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        Path(a.out).write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
