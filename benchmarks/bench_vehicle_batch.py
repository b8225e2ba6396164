"""Wall time per sample of the reference vehicle: numpy RK4 vs the compiled kernel.

Run from the repository root::

    .venv/bin/python benchmarks/bench_vehicle_batch.py                 # 100 s, ~10 min
    .venv/bin/python benchmarks/bench_vehicle_batch.py --t-end 10      # shorter

For batches of 1, 16 and 64 samples (each with its own ISO 8608 class D road at 6 m/s,
nominal parameters, from the static equilibrium, h = 1/512 s, outputs P1/P2), it prints
the per-sample wall time of

* ``rk4`` (numpy): run over ``--numpy-t-end`` seconds only and extrapolated linearly to
  ``--t-end`` (its cost per step does not depend on the time reached; it is marked "extrap.");
* ``rk4-numba`` (the kernel): the full ``--t-end``, after a first short call whose time
  (compilation, or loading numba's on-disk cache) is printed on its own line.

Process CPU time is printed beside the wall time: on a shared machine it is the steadier
figure (for the kernel it sums its threads).

Then (``--shared-roads R``, 0 to skip) the study's case: R roads, each under two designs
(d3 = 2217 and 536 N s/m), one batch of 2 R samples, by the kernel as it runs (the road
followers' motion computed once per road) and with every sample its own group (the former
cost), in the same run on numba's threads; the two must be bit-equal.
"""

from __future__ import annotations

import argparse

import numpy as np
from _common import DT, machine_note, road, timed, vehicle_batch

from robustmbs import multibody as mb
from robustmbs.multibody import _kernel


def run(bm, veh, method: str, t_end: float):
    return mb.simulate(bm, t_end=t_end, dt=DT, method=method, initial="equilibrium",
                       points=veh.observation_points, bodies=None)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--t-end", type=float, default=100.0, help="simulated time [s] (100)")
    ap.add_argument("--numpy-t-end", type=float, default=0.5,
                    help="simulated time of the numpy runs, extrapolated [s] (0.5)")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64])
    ap.add_argument("--shared-roads", type=int, default=8, help="roads of the two-design batch (8)")
    args = ap.parse_args()
    print(f"# reference vehicle, h = 1/512 s, {args.t_end:g} s simulated; {machine_note()}")
    _, z = road(max(*args.batches, args.shared_roads), args.t_end)
    veh, bm1 = vehicle_batch(z[:1, :, :64])
    _, w, c = timed(run, bm1, veh, "rk4-numba", 4 * DT)
    print(f"first call of rk4-numba (compile or cache load): wall {w:.1f} s, cpu {c:.1f} s")
    rows = []
    for S in args.batches:
        veh, bm = vehicle_batch(z[:S])
        _, wn, cn = timed(run, bm, veh, "rk4", args.numpy_t_end)
        scale = args.t_end / args.numpy_t_end / S
        res_k, wk, ck = timed(run, bm, veh, "rk4-numba", args.t_end)
        assert res_k.stats["kernel"] == "numba" and res_k.ok.all(), res_k.message
        rows.append((S, wn * scale, cn * scale, wk / S, ck / S))
        print(f"  batch {S:3d}: numpy {wn:.1f} s for {args.numpy_t_end:g} s, kernel {wk:.1f} s "
              f"for {args.t_end:g} s", flush=True)
    print()
    print(f"{'batch':>5} | {'numpy s/sample':>15} {'(cpu)':>8} | {'kernel s/sample':>15} "
          f"{'(cpu)':>8} | {'speed-up':>8}")
    print("-" * 74)
    for S, wn, cn, wk, ck in rows:
        print(f"{S:5d} | {wn:12.2f} ex. {cn:8.2f} | {wk:15.3f} {ck:8.3f} | {wn / wk:8.0f}x")
    print("numpy times extrapolated ('ex.') from runs of "
          f"{args.numpy_t_end:g} s to {args.t_end:g} s.")
    if args.shared_roads:
        shared_roads(z[: args.shared_roads], args.t_end)


def shared_roads(z: np.ndarray, t_end: float) -> None:
    """Two designs per road in one batch: the road followers' motion shared or not."""
    R = z.shape[0]
    zz = np.concatenate([z, z])
    veh, _ = vehicle_batch(zz)
    asm = veh.model.assemble()
    p = asm.parameters(2 * R)
    for name in veh.suspension_dampers:  # the second half at d3 = 536 N s/m
        kind, k = asm.element_index(name)
        getattr(p, kind)["damping"][R:, k] *= 536.0 / 2217.0
    bm = asm.bind(p, inputs={name: mb.Signal(zz[:, k], dt=DT) for k, name in enumerate(veh.inputs)})

    def alone(KN, f, df, ddf, max_size=None):  # every sample its own group
        S = f.shape[0]
        return np.arange(S, dtype=np.int64), np.arange(S + 1, dtype=np.int64)

    kw = dict(t_end=t_end, dt=DT, method="rk4-numba", initial="equilibrium",
              points=veh.observation_points, bodies=None)
    grouping = _kernel._groups
    best = {}
    for _ in range(2):  # alternately, the better of two each (a shared, noisy machine)
        for name, fn in (("shared", grouping), ("single", alone)):
            _kernel._groups = fn
            try:
                res, w, c = timed(mb.simulate, bm, **kw)
            finally:
                _kernel._groups = grouping
            if name not in best or w < best[name][1]:
                best[name] = (res, w, c)
    (shared, ws, cs), (single, wu, cu) = best["shared"], best["single"]
    same = all(np.array_equal(shared.data[k], single.data[k]) for k in shared.data)
    print(f"\n{R} roads x 2 designs, one batch, {t_end:g} s: the followers' motion "
          f"once per road {ws / (2 * R):.3f} s/sample (cpu {cs / (2 * R):.3f}), once per sample "
          f"{wu / (2 * R):.3f} s/sample (cpu {cu / (2 * R):.3f}): {wu / ws:.2f}x; bit-equal: {same}")


if __name__ == "__main__":
    main()
