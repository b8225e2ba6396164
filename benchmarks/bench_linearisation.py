"""Linearisation of the Monte Carlo samples: the numpy finite differences against the
compiled ones (issue 5), per sample, on batches of the reference vehicle.

Prints, for batches of 64 and 256 samples of the study's uncertain vehicle (the embedded
reference case, level 1), the time per sample of ``static_equilibrium`` and ``linearize`` by the
numpy path (``kernel="numpy"``, the oracle) and by the compiled one (``kernel="numba"``,
the default), side by side with their ratio; the velocity columns alone
(``velocity_only=True``); the study's linearisation with slopes (``linear_arrays``, formerly
``affine_linear_model``) before (numpy, force-difference slopes) and now (compiled,
closed-form slopes); and the largest difference
of M, K, C, B between the two paths, each from its own equilibrium, relative to the largest
entry.

Then the damping slopes (issue 5): the study's former ones (numpy force evaluations at the
34 unit tangent velocities for 3 bound models, kept here as the baseline), the same from two
velocity-only linearisations of the models with d3 or d5 raised (step 1 m/s: exact,
linearize's notes), and the closed form ``damping_derivatives`` (the study's now), with their
largest difference from the baseline.

    .venv/bin/python benchmarks/bench_linearisation.py [--batches 64 256] [--threads 1]

One BLAS thread (the study's setting). Not a test; a shared, loaded machine gives noisy
numbers (printed with them). The first call of the compiled path in a fresh environment
compiles it (about 16 s, 8 s after the RK4 kernel); the warm-up line shows it.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time

import numpy as np
from _common import machine_note

from robustmbs import multibody as mb
from robustmbs.multibody import damping_derivatives
from robustmbs.study import case_of, default_config, sample_parameters
from robustmbs.study._case import apply_design
from robustmbs.study._case_frequency import _zero_inputs, linear_arrays

#: Step [N s/m] of the baseline's force differences (any value: the forces are linear in d).
SLOPE_STEP = 1000.0


def best_of(fn, repeat: int) -> tuple[float, object]:
    """(shortest wall time [s], last result) of ``repeat`` calls."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _points(case) -> tuple[str, ...]:
    """The observation points of G1, G2 (the reference case's outputs: vertical accelerations
    of one point each, so their rows are the points' z rows)."""
    for o in case.outputs:
        assert o.kind == "acceleration" and len(o.points) == 1 and tuple(o.direction) == (0.0, 0.0, 1.0), o
    return tuple(o.points[0][0] for o in case.outputs)


def closed_form_slopes(case, bm: mb.BoundModel, base: mb.LinearModel) -> tuple:
    """``(C_0, Dv_0), (C_1, Dv_1)`` (d3, d5) as the study's ``linear_arrays`` forms them, in
    closed form (``damping_derivatives``; every target of the reference case has factor 1)."""
    groups = {v.name: v.damping_members[1.0] for v in case.variables}
    names = _points(case)
    der = damping_derivatives(bm, base, groups, points={p: case.points[p] for p in names})
    return tuple((der[v.name].C, np.stack([der[v.name].outputs[p][:, 2] for p in names], axis=1))
                 for v in case.variables)


def velocity_slopes(case, params: mb.Parameters, mult: np.ndarray, d_ref: np.ndarray, eq: mb.Equilibrium,
                    base: mb.LinearModel, h: float = 1000.0) -> tuple:
    """The same by differencing velocity-only linearisations (step 1 m/s) in d3 and d5."""
    asm, names = case.asm, _points(case)
    lins = []
    for j in (None, 0, 1):
        dj = d_ref.copy()
        if j is not None:
            dj[j] += h
        pj = params.copy()
        apply_design(case, pj, dj, mult)
        bm = asm.bind(pj, inputs=_zero_inputs(asm), validate=False)
        lins.append(mb.linearize(bm, equilibrium=eq, points=case.points, basis=base.basis,
                                 velocity_only=True, eps=1.0))
    Dv = [np.stack([lm.outputs[p][1][:, 2] for p in names], axis=1) for lm in lins]
    return tuple(((lins[1 + j].C - lins[0].C) / h, (Dv[1 + j] - Dv[0]) / h) for j in range(2))


def _generalized_forces(bm: mb.BoundModel, st: mb.State, kin, t: float) -> np.ndarray:
    """Applied forces in the tangent coordinates of the dynamic bodies (world force, body-frame
    torque, as ``BoundModel.accelerations`` uses them), shape (S, 6 n_d)."""
    r, R, v, W = bm._full(st, kin)
    F, T = bm.forces(t, r, R, v, W)
    nd = bm.nd
    Tb = np.einsum("sbji,sbj->sbi", R[:, :nd], T[:, :nd])
    return np.concatenate([F[:, :nd], Tb], axis=-1).reshape(bm.n_samples, 6 * nd)


def force_difference_slopes(case, params: mb.Parameters, mult: np.ndarray, d_ref: np.ndarray,
                            eq: mb.Equilibrium, base: mb.LinearModel) -> tuple:
    """The study's damping slopes before the closed form (its copy, the baseline): ``(C_0, Dv_0),
    (C_1, Dv_1)`` (d3, d5) from force evaluations alone.

    Notes
    -----
    With ``N`` the orthonormal tangent basis of the linearisation (``x' = N z'``) and
    ``M_z z'' = N^T Q`` (the multipliers drop out, ``C N = 0``), a change of the dampers
    changes only the damping forces, which are linear in the velocities and in the damping
    coefficients: ``dC/dd_j = -N^T (dQ/dv)_j N`` exactly, where ``(dQ/dv)_j N e_k`` is the
    difference of the applied forces at the unit tangent velocity ``N e_k`` with d_j raised by
    h and at d_ref, divided by h (the spring forces and gravity are the same in both and
    cancel). The change of the accelerations lies in the tangent space (the constraint terms
    do not depend on the dampers), ``dx'' = -N M_z^-1 dC z'``, so an output point's
    ``dDv/dd_j = -(J_P N) M_z^-1 dC/dd_j``, with ``J_P N`` its acceleration per unit tangent
    acceleration ``N e_k``. This replaces the ``2 x 2 n_f`` evaluations of the constrained
    accelerations that differencing two more linearisations costs by ``3 n_f`` evaluations
    of the forces.
    """
    asm, names, points = case.asm, _points(case), case.points
    N = base.basis
    S, nf = N.shape[0], N.shape[-1]
    t = eq.t
    bms = []
    for j in (None, 0, 1):
        dj = d_ref.copy()
        if j is not None:
            dj[j] += SLOPE_STEP
        pj = params.copy()  # a bound model reads its parameters' arrays, not a copy of them
        apply_design(case, pj, dj, mult)
        bms.append(asm.bind(pj, inputs=_zero_inputs(asm)))
    drive = tuple(x[0] for x in bms[0].drive(np.array([t])))
    kin = bms[0].kinematics(*drive)
    nd = bms[0].nd
    st = eq.state.copy()
    zero = np.zeros_like(st.v)
    pts = []
    for name in names:
        body, P = points[name]
        k = asm.body_index(body)
        s_loc = np.zeros((S, 1, 3)) if P is None else asm._local_point(
            params, np.array([k]), np.broadcast_to(np.asarray(P, float), (S, 1, 3)))
        pts.append((np.array([k]), s_loc))
    st.v, st.w = zero, zero.copy()
    y0 = [bms[0].point_kinematics(st, kin, (zero, zero), b, s_)[2][:, 0, 2] for b, s_ in pts]
    JPN = np.empty((S, len(names), nf))
    for k in range(nf):  # J_P N: point kinematics are linear in the accelerations
        col = N[:, :, k].reshape(S, nd, 6)
        for o, (b, s_) in enumerate(pts):
            acc = bms[0].point_kinematics(st, kin, (col[..., :3], col[..., 3:]), b, s_)[2][:, 0, 2]
            JPN[:, o, k] = acc - y0[o]
    dQ = np.empty((2, S, 6 * nd, nf))
    for k in range(nf):
        col = N[:, :, k].reshape(S, nd, 6)
        st.v, st.w = col[..., :3], col[..., 3:]
        q0 = _generalized_forces(bms[0], st, kin, t)
        for j in range(2):
            dQ[j, :, :, k] = (_generalized_forces(bms[1 + j], st, kin, t) - q0) / SLOPE_STEP
    out = []
    for j in range(2):
        Cj = -np.einsum("snf,sng->sfg", N, dQ[j])
        out.append((Cj, -JPN @ np.linalg.solve(base.M, Cj)))
    return out[0], out[1]


def _slope_diff(a: tuple, b: tuple) -> str:
    """Largest difference of each slope relative to the largest entry of the present one."""
    out = []
    for j, key in enumerate(("_0", "_1")):
        for m, name in enumerate(("C", "Dv")):
            ref = np.max(np.abs(a[j][m]))
            diff = np.max(np.abs(a[j][m] - b[j][m]))
            out.append(f"{name}{key} {diff / ref if ref > 0 else diff:.1e}"
                       + ("" if ref > 0 else " (abs.; zero)"))
    return ", ".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--threads", type=int, default=1, help="threads of the compiled path")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of the compiled path (best of)")
    args = ap.parse_args()
    case = case_of(default_config())  # the embedded reference case: design variables (d3, d5)
    asm = case.asm
    d_init = case.d_init
    pts = case.points
    print(machine_note())
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"compiled path on {args.threads} thread(s), numpy path best of 1, compiled best of "
          f"{args.repeat}")

    def bound(S: int) -> mb.BoundModel:
        params, mult = sample_parameters(case, np.arange(S), 1.0)
        apply_design(case, params, d_init, mult)
        return asm.bind(params, inputs=_zero_inputs(asm))

    t0 = time.perf_counter()
    mb.linearize(bound(1), points=pts)
    print(f"warm-up (first compiled call: compilation or cache load) {time.perf_counter() - t0:.1f} s")

    for S in args.batches:
        bm = bound(S)
        t_eq_n, eq_n = best_of(lambda bm=bm: mb.static_equilibrium(bm, kernel="numpy"), 1)
        t_lin_n, lin_n = best_of(lambda bm=bm, eq=eq_n: mb.linearize(
            bm, equilibrium=eq, points=pts, kernel="numpy"), 1)
        t_eq_k, eq_k = best_of(lambda bm=bm: mb.static_equilibrium(bm, threads=args.threads),
                               args.repeat)
        t_lin_k, lin_k = best_of(lambda bm=bm, eq=eq_k: mb.linearize(
            bm, equilibrium=eq, points=pts, threads=args.threads), args.repeat)
        t_vel_n, _ = best_of(lambda bm=bm, eq=eq_n: mb.linearize(
            bm, equilibrium=eq, points=pts, velocity_only=True, kernel="numpy"), 1)
        t_vel_k, _ = best_of(lambda bm=bm, eq=eq_k, N=lin_k.basis: mb.linearize(
            bm, equilibrium=eq, points=pts, basis=N, velocity_only=True, threads=args.threads),
            args.repeat)
        params, mult = sample_parameters(case, np.arange(S), 1.0)
        t_aff, _ = best_of(lambda p=params, m=mult: linear_arrays(case, p, m, d_init, slopes=True), args.repeat)
        apply_design(case, params, d_init, mult)
        t_sl_old, sl_old = best_of(lambda p=params, m=mult, eq=eq_k, b=lin_k: force_difference_slopes(
            case, p, m, d_init, eq, b), args.repeat)
        t_sl_vel, sl_vel = best_of(lambda p=params, m=mult, eq=eq_k, b=lin_k: velocity_slopes(
            case, p, m, d_init, eq, b), args.repeat)
        t_sl_cf, sl_cf = best_of(lambda bm=bm, b=lin_k: closed_form_slopes(case, bm, b),
                                 args.repeat)

        def row(name: str, tn: float, tk: float, S: int = S) -> None:
            print(f"  {name:34s} {1e3 * tn / S:9.2f} {1e3 * tk / S:9.2f} {tn / tk:7.1f}x")

        print(f"\nbatch of {S} vehicle samples            numpy  compiled   ratio  [ms/sample]")
        row("static_equilibrium", t_eq_n, t_eq_k)
        row("linearize", t_lin_n, t_lin_k)
        row("both", t_eq_n + t_lin_n, t_eq_k + t_lin_k)
        row("linearize(velocity_only=True)", t_vel_n, t_vel_k)
        row("linear_arrays, slopes (study) *", t_eq_n + t_lin_n + t_sl_old, t_aff)
        print(f"    * before: numpy 'both' + the force-difference slopes ({1e3 * t_sl_old / S:.2f} ms/sample); "
              "now: compiled + the closed form")
        diffs = []
        for name in ("M", "K", "C", "B"):
            a, b = getattr(lin_k, name), getattr(lin_n, name)
            diffs.append(f"{name} {np.max(np.abs(a - b)) / np.max(np.abs(b)):.1e}")
        dr = np.max(np.abs(eq_k.state.r - eq_n.state.r))
        print(f"  max relative difference, compiled vs numpy: {', '.join(diffs)}; "
              f"equilibrium positions {dr:.1e} m; iterations {eq_k.iterations} and {eq_n.iterations}")
        print(f"  damping slopes [ms/sample]: force differences {1e3 * t_sl_old / S:.3f}; two velocity-only "
              f"linearisations {1e3 * t_sl_vel / S:.3f} ({t_sl_old / t_sl_vel:.1f}x); closed form "
              f"{1e3 * t_sl_cf / S:.4f} ({t_sl_old / t_sl_cf:.0f}x)")
        print(f"    vs force differences: velocity-only {_slope_diff(sl_old, sl_vel)}")
        print(f"    vs force differences: closed form   {_slope_diff(sl_old, sl_cf)}")


if __name__ == "__main__":
    main()
