"""The frequency path of the study: G straight from the modal form, against the PSD path.

Prints, in one run:

1. the linearisation's cost per sample (a one-off: each sample is linearised once, at
   d_init, and every design reuses it through the affine damping slopes);
2. one design x N samples by the former path kept below as the baseline
   (``baseline_performance``: the PSDs of ``baseline_psd``, the former study's
   ``response_psd``, on the former 402-point log grid, then ``weighted_rms``, the trapezoid)
   and by ``CaseProblem.performance_batch`` on the reference case
   (``robustmbs.solvers.weighted_output_power``), on 1 and 2 threads, their ratio and how
   far apart their G are (the baseline's quadrature error);
3. the floor of the new path: LAPACK dgeev alone per sample, and the modal form alone
   (``R V``, ``V^-1 G``; also on random models of 100 and 200 states, where dgeev iterates
   by dlaqr0) by each route: dgeev and a dense inverse (the former route, now
   the fallback), and the real Schur route that the solvers take (dgebal, dgehrd, dormhr,
   dlahqr carrying only the output and input rows, dtrevc, a block back-substitution);
4. the 21 x 21 cost map x 500 samples: the baseline's rank-update path extrapolated from
   one d5 column, the new grouped path measured (``--map-samples``);
5. the family (``OutputPowerFamily``): the build per sample and the cost per further scale;
6. the convergence of Eq. (7) with the number of nodes: the former trapezoid on the log grid
   and the new Gauss-Legendre rule, against a 12 800-node reference, at d_init and the four
   corners of the box.

    .venv/bin/python benchmarks/bench_frequency.py [--samples 1000] [--linearise 64]
        [--map-samples 500] [--quad-samples 64]

The linearised samples are tiled to N (the cost does not depend on which samples they are).
Not a test; a shared, loaded machine gives noisy numbers (its load is printed).
"""

from __future__ import annotations

import argparse
import os

# One BLAS thread per process: on a loaded 2-core machine OpenBLAS's own threads made the
# batched small matmuls of the modal sum 80x slower (measured 1.41 s vs 0.018 s); parallelism
# comes from the solver's threads over samples and from worker processes instead.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time

import numpy as np
from _common import machine_note

from robustmbs.comfort import weighted_rms
from robustmbs.solvers import OutputPowerFamily, transfer_functions, transfer_functions_rank_update
from robustmbs.solvers import _power as power_module
from robustmbs.solvers import _power_kernels as kernels
from robustmbs.solvers._frequency import state_matrix
from robustmbs.study import CaseProblem, calibrate_speed, case_of, default_config, sample_parameters
from robustmbs.study._case_frequency import CaseBank, linear_arrays, mixing


def baseline_grid(case, speed: float, n: int | None = None) -> np.ndarray:
    """The Eq. (7) grid before this work: log-spaced over the comfort band, with the top of the
    road band as a node (the road PSD drops to 0 there)."""
    lo, hi = case.config.solver.band
    f = np.geomspace(lo, hi, case.config.solver.n_frequencies if n is None else n)
    top = case.excitation.road.frequency_band(speed)[1]
    if lo < top < hi:
        f = np.union1d(f, [top, top * (1.0 + 1e-9)])
    return f


def baseline_psd(case, arrays, d_ref, ds, f, *, speed, threads=1, rank_update=False) -> np.ndarray:
    """PSDs (n_designs, S, n_g, n_f) [(m/s^2)^2/Hz] by the former study's ``response_psd``: the
    transfer functions at each design (one eigendecomposition per design and sample), or with
    ``rank_update`` one per sample and d5 shared by several designs, their d3 values by rank-4
    updates (slope ``C_0``); then the road's mixing (the rear wheels delayed) and its PSD."""
    ds = np.atleast_2d(np.asarray(ds, float))
    dd = ds - np.asarray(d_ref, float)
    L = mixing(case, f, speed)
    S_road = case.excitation.road.psd_temporal(f, speed)
    M, K, B, Dz, D = (arrays[k] for k in ("M", "K", "B", "Dz", "D"))
    out = np.empty((ds.shape[0], M.shape[0], case.n_g, f.size))

    def psd(H):  # H (S, n_f, n_g, n_u) -> (S, n_g, n_f): the tracks' responses, squared, summed
        HL = H @ L  # (S, n_f, n_g, n_tracks)
        return np.moveaxis((HL.real**2 + HL.imag**2).sum(-1), 1, 2) * S_road

    single = np.ones(ds.shape[0], dtype=bool)
    if rank_update:
        for d5 in np.unique(ds[:, 1]):
            js = np.flatnonzero(ds[:, 1] == d5)
            if js.size < 2:
                continue
            single[js] = False
            a5 = d5 - d_ref[1]
            H = transfer_functions_rank_update(M, arrays["C"] + a5 * arrays["C_1"], K, B, Dz,
                                               arrays["Dv"] + a5 * arrays["Dv_1"], D, f, dC=arrays["C_0"],
                                               dDv=arrays["Dv_0"], scales=dd[js, 0], threads=threads)
            for k, j in enumerate(js):
                out[j] = psd(H[:, k])
    for j in np.flatnonzero(single):
        C = arrays["C"] + dd[j, 0] * arrays["C_0"] + dd[j, 1] * arrays["C_1"]
        Dv = arrays["Dv"] + dd[j, 0] * arrays["Dv_0"] + dd[j, 1] * arrays["Dv_1"]
        out[j] = psd(transfer_functions(M, C, K, B, Dz, Dv, D, f, threads=threads))
    return out


def baseline_performance(case, arrays, d_ref, ds, f, *, speed, threads=1, rank_update=False):
    """G (n_designs, S, 2) by the path before this work: PSD arrays, then the trapezoid."""
    S = baseline_psd(case, arrays, d_ref, ds, f, speed=speed, threads=threads, rank_update=rank_update)
    return weighted_rms(f, S, kind="Wk", band=case.config.solver.band)


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def tiled(arrays, n):
    reps = -(-n // next(iter(arrays.values())).shape[0])
    return {k: np.concatenate([v] * reps)[:n] for k, v in arrays.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--linearise", type=int, default=64, help="samples actually linearised (then tiled)")
    ap.add_argument("--map-samples", type=int, default=500)
    ap.add_argument("--quad-samples", type=int, default=64, help="samples of the convergence table")
    args = ap.parse_args()
    cfg = default_config()  # the embedded reference case: design (d3, d5), slopes C_0 (d3), C_1 (d5)
    case = case_of(cfg)
    print(machine_note())
    print(f"BLAS threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    speed, _ = calibrate_speed(case)
    d_init = case.d_init

    # 1. the one-off linearisation
    linear_arrays(case, *sample_parameters(case, [0], 1.0), d_init, slopes=True)  # warm caches
    params, mult = sample_parameters(case, np.arange(args.linearise), 1.0)
    t0 = time.perf_counter()
    arrays = linear_arrays(case, params, mult, d_init, slopes=True)
    t_lin = time.perf_counter() - t0
    print(f"linearisation (one-off per sample, batch of {args.linearise}): {t_lin:.2f} s, "
          f"{1e3 * t_lin / args.linearise:.1f} ms/sample -> {t_lin / args.linearise * args.samples:.1f} s "
          f"for {args.samples} samples on one core")

    # 2. one design x N samples
    N = args.samples
    bank_arrays = tiled(arrays, N)
    bank = CaseBank(bank_arrays, np.ones(N, bool), tuple(d_init))
    probs = {t: CaseProblem(case, speed=speed, bank=lambda level: bank, n_samples=N, threads=t) for t in (1, 2)}
    f_old = baseline_grid(case, speed)
    d = d_init[None]
    kw = {"speed": speed}
    probs[1].performance_batch(d[:, :], 1.0)  # compile / load the kernels
    t_old = {t: best_of(lambda t=t: baseline_performance(case, bank_arrays, d_init, d, f_old, threads=t, **kw), 2)
             for t in (1, 2)}
    t_new = {t: best_of(lambda t=t: probs[t].performance_batch(d, 1.0)) for t in (1, 2)}
    G_old = baseline_performance(case, bank_arrays, d_init, d, f_old, threads=2, **kw)
    G_new, _ = probs[2].performance_batch(d, 1.0)
    power_module._MODAL_ROUTE = kernels.ROUTE_DGEEV  # the same path on the former modal route
    try:
        t_geev = {t: best_of(lambda t=t: probs[t].performance_batch(d, 1.0)) for t in (1, 2)}
        G_geev, _ = probs[2].performance_batch(d, 1.0)
    finally:
        power_module._MODAL_ROUTE = kernels.ROUTE_SCHUR
    print(f"\n1 design x {N} samples (G1, G2 of every sample, after the linearisation):")
    print(f"  baseline: PSDs on {f_old.size} log-spaced points + trapezoid, 1 thread  {t_old[1]:.2f} s")
    print(f"  baseline,                                             2 threads {t_old[2]:.2f} s")
    print(f"  new: weighted_output_power, {probs[1].f.size}-node Gauss-Legendre, 1 thread {t_new[1]:.2f} s "
          f"({t_old[1] / t_new[1]:.1f}x)")
    print(f"  new,                                                  2 threads {t_new[2]:.2f} s "
          f"({t_old[2] / t_new[2]:.1f}x)")
    print(f"  new on the former dgeev route (for comparison): 1 thread {t_geev[1]:.2f} s, 2 threads "
          f"{t_geev[2]:.2f} s; max |G_schur / G_dgeev - 1| = {np.max(np.abs(G_new / G_geev - 1)):.1e}")
    print(f"  max |G_new / G_baseline - 1| = {np.max(np.abs(G_new / G_old - 1)):.1e} (the baseline's "
          f"trapezoid error, see 6.)")

    # 3. the floor: dgeev alone, and the modal form alone by each route
    M, K, C = bank_arrays["M"][:256], bank_arrays["K"][:256], bank_arrays["C"][:256]
    A, _ = state_matrix(M, C, K)
    AT = np.ascontiguousarray(np.swapaxes(A, 1, 2))

    def eigs():
        for a in AT:
            kernels._dgeev(a.copy(), kernels.DGEEV)

    eigs()
    t_eig = best_of(eigs) / AT.shape[0]
    # the kernels' input: X = M^-1 [K, C, B_k...] (the orders present), rows of P1, P2
    Bb = bank_arrays["B"][:256]
    X = np.linalg.solve(M, np.concatenate([K, C, *(Bb[:, k] for k in range(3) if np.any(Bb[:, k]))], axis=2))
    Rz, Rv = bank_arrays["Dz"][:256], bank_arrays["Dv"][:256]

    def modal(route):
        for s in range(X.shape[0]):
            kernels.modal_form(X[s], Rz[s], Rv[s], 1e10, kernels.LAPACK, route)

    t_modal = {}
    for route in (kernels.ROUTE_DGEEV, kernels.ROUTE_SCHUR):
        modal(route)
        t_modal[route] = best_of(lambda route=route: modal(route)) / X.shape[0]
    t_schur = t_modal[kernels.ROUTE_SCHUR]
    print(f"  floor: LAPACK dgeev of the {A.shape[-1]} x {A.shape[-1]} state matrix alone {1e3 * t_eig:.2f} ms/sample; "
          f"the modal form (R V, V^-1 G) by dgeev + inverse {1e3 * t_modal[kernels.ROUTE_DGEEV]:.2f} ms, by the Schur "
          f"route {1e3 * t_schur:.2f} ms/sample -> {t_schur * N:.2f} s on 1 thread, {t_schur * N / 2:.2f} s on 2 "
          f"ideally")
    # larger models, where dgeev iterates by dlaqr0 (N >= 75) instead of dlahqr: random damped
    # models with the vehicle's rows (2 outputs, 3 orders x 4 inputs), 8 of each size
    rng = np.random.default_rng(5)
    for n in (50, 100):
        G = rng.standard_normal((8, n, n))
        Mr = G @ np.swapaxes(G, 1, 2) + n * np.eye(n)
        Xr = np.linalg.solve(Mr, np.concatenate([10 * Mr, 0.3 * Mr + 0.01 * G @ np.swapaxes(G, 1, 2),
                                                 rng.standard_normal((8, n, 12))], axis=2))
        Rzr, Rvr = rng.standard_normal((8, 2, n)), rng.standard_normal((8, 2, n))
        t_r = {}
        for route in (kernels.ROUTE_DGEEV, kernels.ROUTE_SCHUR):
            def rand(route=route, Xr=Xr, Rzr=Rzr, Rvr=Rvr):
                for k in range(8):
                    assert kernels.modal_form(Xr[k], Rzr[k], Rvr[k], 1e10, kernels.LAPACK, route)[:2] == (
                        kernels.MODAL_OK, route)
            rand()
            t_r[route] = best_of(rand) / 8
        print(f"  random model of {2 * n} states: modal form by dgeev + inverse {1e3 * t_r[kernels.ROUTE_DGEEV]:.2f} "
              f"ms, by the Schur route {1e3 * t_r[kernels.ROUTE_SCHUR]:.2f} ms")

    # 4. the cost map, 21 x 21 designs x S samples
    S_map = args.map_samples
    d3s, d5s = np.linspace(case.lower[0], case.upper[0], 21), np.linspace(case.lower[1], case.upper[1], 21)
    grid = np.stack([g.ravel() for g in np.meshgrid(d3s, d5s, indexing="ij")], -1)
    sub = tiled(arrays, S_map)
    col = grid[grid[:, 1] == d5s[0]]
    S_col = min(S_map, 64)
    # compile / load the rank-update kernels first (their first call is seconds of compilation)
    baseline_performance(case, tiled(arrays, 1), d_init, col[:2], f_old, threads=2, rank_update=True, **kw)
    t_col = best_of(lambda: baseline_performance(case, tiled(arrays, S_col), d_init, col, f_old, threads=2,
                                                 rank_update=True, **kw), 1)
    t_map_old = t_col * 21 * S_map / S_col
    bank_map = CaseBank(sub, np.ones(S_map, bool), tuple(d_init))
    pm = CaseProblem(case, speed=speed, bank=lambda level: bank_map, n_samples=S_map, threads=2)
    one = CaseBank(tiled(arrays, 1), np.ones(1, bool), tuple(d_init))  # compile / load the family's kernels
    CaseProblem(case, speed=speed, bank=lambda level: one, n_samples=1).performance_batch(col[:2], 1.0,
                                                                                          rank_update=True)
    t0, c0 = time.perf_counter(), time.process_time()
    G_map, _ = pm.performance_batch(grid, 1.0, rank_update=True)
    t_map_new, c_map_new = time.perf_counter() - t0, time.process_time() - c0
    G_chk = baseline_performance(case, tiled(arrays, S_col), d_init, col, f_old, threads=2, rank_update=True, **kw)
    print(f"\ncost map 21 x 21 designs x {S_map} samples, 2 threads:")
    print(f"  baseline (PSDs, rank-4 updates): {t_map_old:.0f} s (extrapolated from one d5 column x {S_col} "
          f"samples, {t_col:.2f} s)")
    print(f"  new (OutputPowerFamily per d5):  {t_map_new:.1f} s measured ({t_map_old / t_map_new:.0f}x), "
          f"{c_map_new:.1f} s of CPU (two free cores: {c_map_new / 2:.1f} s); the modal forms "
          f"alone {21 * S_map * t_schur:.1f} s of CPU")
    print(f"  max |G_new / G_baseline - 1| on that column: "
          f"{np.max(np.abs(G_map[grid[:, 1] == d5s[0], :S_col] / G_chk - 1)):.1e}")

    # 5. the family: build per sample, then each further scale
    fam_S = min(S_map, 256)
    fa = tiled(arrays, fam_S)
    dd5 = 669.0 - d_init[1]
    (_, pm_weights), = pm.groups  # G1, G2 share one weight (Wk, the road's PSD, the rule)
    fam_args = (fa["M"], fa["C"] + dd5 * fa["C_1"], fa["K"], fa["B"], fa["Dz"], fa["Dv"] + dd5 * fa["Dv_1"],
                fa["D"], pm.f, pm_weights, pm.mixing)
    scales = np.linspace(200.0, 4000.0, 21) - d_init[0]
    for thr in (1, 2):
        t_build = best_of(lambda thr=thr: OutputPowerFamily(*fam_args, dC=fa["C_0"], dDv=fa["Dv_0"], threads=thr), 2)
        fam = OutputPowerFamily(*fam_args, dC=fa["C_0"], dDv=fa["Dv_0"], threads=thr)
        t_scale = best_of(lambda fam=fam: fam.power(scales)) / scales.size
        print(f"  family at d5 = 669, {fam_S} samples, {thr} thread(s): build {1e3 * t_build / fam_S:.2f} ms/sample, "
              f"each further d3 {1e6 * t_scale / fam_S:.1f} us/sample "
              f"({t_build / t_scale:.0f} scales cost one build)")
    print(f"  memory held: {fam.nbytes / fam_S / pm.f.size:.0f} bytes per sample and node -> "
          f"{fam.nbytes / fam_S * 500 / 1e6:.0f} MB for 500 samples on {pm.f.size} nodes")

    # 6. Eq. (7) against the number of nodes at the corners of the box and d_init
    corners = np.array([d_init, [200.0, 100.0], [200.0, 2000.0], [4000.0, 100.0], [4000.0, 2000.0]])
    qa = tiled(arrays, min(args.quad_samples, args.linearise))
    qbank = CaseBank(qa, np.ones(qa["M"].shape[0], bool), tuple(d_init))

    def G_new_rule(nodes: int) -> np.ndarray:
        p = CaseProblem(case_of(cfg.with_changes("solver", n_frequencies=nodes)), speed=speed,
                        bank=lambda level: qbank, n_samples=qbank.n_samples, threads=2)
        return p.performance_batch(corners, 1.0)[0]

    ref = G_new_rule(12800)
    print(f"\nEq. (7): max relative error of G over {qbank.n_samples} samples x (d_init and the 4 corners) "
          f"against 12 800 Gauss-Legendre nodes")
    print("  nodes   trapezoid on the log grid   Gauss-Legendre in ln f (8 per panel, road band)")
    for nodes in (160, 240, 320, 352, 384, 400, 480, 640, 800, 1600):
        fo = baseline_grid(case, speed, nodes)
        e_old = np.max(np.abs(baseline_performance(case, qa, d_init, corners, fo, threads=2, **kw) / ref - 1))
        e_new = np.max(np.abs(G_new_rule(nodes) / ref - 1))
        print(f"  {nodes:5d}   {e_old:.1e}                     {e_new:.1e}")


if __name__ == "__main__":
    main()
