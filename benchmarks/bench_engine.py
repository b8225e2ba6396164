"""The engine on users' own mechanisms: compiled force laws, and how a step grows with size.

1. A 7-link pendulum chain with a constant motor torque (AppliedLoad), tabulated torsional
   springs in every hinge and a strut with a tabulated damper curve, a bump stop and a
   progressive spring: ``rk4-numba`` against the numpy ``rk4`` (same model, same steps),
   and the same chain with the torque as a Python callable (``Actuator``, the slow escape
   hatch, which sends the model to numpy).
2. Chains (open, revolute joints) and ladders (two chains tied by rungs: closed loops, their
   out-of-plane equations redundant) of 10, 50, 200 bodies on the compiled path: time per
   step per sample, wall and CPU (the process's, all threads), and the growth exponent
   between sizes.
3. Where a large model's step goes, measured on the kernel's own compiled parts (called
   in loops from small compiled harnesses below, on the model's packed tables, CPU time):
   the rows (``_fill`` + ``_cterms``), ``_schur`` (assembling ``C M^-1 C^T`` from pairs of
   rows sharing a body, then the Cholesky), and the factorisation alone three ways: the
   plain dense loops (the kernel's until the envelope, O(n^3 / 3): the oracle), the
   kernel's envelope Cholesky on the rows as assembled (a banded order from 64 rows,
   ``Assembly._banded_order``), and the same on the rows in the joints' order. A step
   makes about 7 row evaluations and 5 factorisations (3 RK4 stages, a Newton iteration
   of the position projection, the velocity projection). The envelope and the dense
   factors are compared entry by entry (the same terms in the same order: equal).

Measured 2026-12-20 (two cores shared with other jobs, load 2.5-7.5; CPU ms per step per
sample, the run's fixed costs and the guard excluded):

=========  ======  =====  =====  =================  ==================================
model      bodies  rows   band   step, CPU ms       per factorisation (ms): dense loops
                                                    / envelope, banded / joints' order
=========  ======  =====  =====  =================  ==================================
chain      10      50     31     0.15               0.020 / 0.008 (joints' order kept)
chain      50      250    9      0.87  (~17 dense)  3.35 / 0.070 / 0.58
chain      200     1000   9      28.4  (~1200)      235 / 0.82 / 40.5
ladder     10      52     46     0.22               0.026 / 0.015
ladder     50      262    20     1.01  (~19)        3.64 / 0.088 / 1.66
ladder     200     1050   21     32.4  (~1430)      281 / 1.52 / 118
=========  ======  =====  =====  =================  ==================================

With the dense loops a step grew as n^3 (5 factorisations of 1000 rows, 1.2 s of the
step's 1.2 s at 200 links: the bracketed steps are the measured step plus 5 x the
factorisations' difference). The envelope Cholesky on rows in a reverse Cuthill-McKee
order (the band of a chain is 9 rows, of a ladder 21) pays from the first sizes and is
40x at 200 bodies; the factorisation is no longer what grows fastest: at 200 bodies
``_schur`` is 2.8 ms a call, 0.8 ms of it the factorisation and 2 ms the assembly of
``C M^-1 C^T``, which still visits every pair of rows (O(n^2)), as do the triangular
solves; the step now grows as n^2.2-2.6 between 50 and 200 bodies. The factors are
equal bit for bit (the last column). A sparse assembly (pairs of rows from each body's
list) would be the next step above a few hundred bodies.

Run: ``.venv/bin/python benchmarks/bench_engine.py [--quick] [--sweep]`` (a few minutes on
two loaded cores, the kernel compiled; --quick stops the sweeps at 50 bodies, --sweep runs
2 and 3 alone).
"""

from __future__ import annotations

import sys
import time

import numba
import numpy as np

from robustmbs import multibody as mb
from robustmbs.multibody import _kernel as K

LINK = 0.3  # m


def _rod(m: float) -> np.ndarray:
    jt = m * LINK**2 / 12
    return np.diag([0.1 * jt, jt, jt])


def chain(n: int, *, laws: bool = True, callable_torque: bool = False,
          ladder: bool = False) -> mb.Model:
    """n links hanging along x from the origin, hinged about y (a ladder: two such rails
    0.4 m apart, tied by a rung at every second link)."""
    model = mb.Model(gravity=(0, 0, -9.81), name=f"chain{n}")
    rails = 2 if ladder else 1
    per = n // rails
    spring = mb.Tabulated([-1.0, -0.2, 0.0, 0.2, 1.0], [-60.0, -8.0, 0.0, 8.0, 60.0])
    links = []
    for rail in range(rails):
        y = 0.4 * rail
        prev, row = model.ground, []
        for k in range(per):
            b = model.add_body(f"l{rail}_{k}", 1.0, _rod(1.0), ((k + 0.5) * LINK, y, 0.0),
                               angular_velocity=(0, 0.5, 0))
            j = model.add_joint(mb.Revolute(prev, b, (k * LINK, y, 0.0), (0, 1, 0),
                                            name=f"h{rail}_{k}"))
            if laws:
                model.add_force(mb.TorsionalSpringDamper(j, spring=spring, damper=0.05,
                                                         name=f"t{rail}_{k}"))
            prev = b
            row.append(b)
        links.append(row)
    if ladder:
        for k in range(1, per, 2):
            model.add_joint(mb.Revolute(links[0][k], links[1][k], ((k + 0.5) * LINK, 0.2, 0.0),
                                        (0, 1, 0), name=f"rung{k}"))
    first, last = links[0][0], links[0][-1]
    if callable_torque:
        model.add_force(mb.Actuator(first, (0.5 * LINK, 0, 0), torque=lambda t, x, v: (0, 2.0, 0),
                                    name="motor"))
    elif laws:
        model.add_force(mb.AppliedLoad(first, (0.5 * LINK, 0, 0), torque=(0, 2.0, 0), name="motor"))
    if laws:
        tip = ((per - 0.5) * LINK + 0.5 * LINK, 0, 0)
        model.add_force(mb.NonlinearSpringDamper(
            model.ground, (tip[0], 0, 0.5), last, tip, name="strut",
            spring=[mb.Polynomial(200.0, 0.0, 2e4), mb.BumpStop(0.1, 1e4, 1.5)],
            damper=mb.Tabulated([-2.0, -0.2, 0.0, 0.2, 2.0], [-80.0, -20.0, 0.0, 10.0, 40.0])))
    return model


def _time(model, method: str, n_steps: int, dt: float, n_samples: int = 1, *,
          cpu: bool = False):
    """Time per step [s] of ``method`` on ``model``: the difference between a run of
    ``n_steps`` and one of 2 steps, over ``n_steps - 2``, so that a run's fixed costs (the
    initial projection, the output) do not count, both without the divergence guard (its
    linearisation before the run, a fixed cost of its own that varies from run to run);
    with ``cpu`` also the process's CPU time per step (all threads). A first two-step run
    compiles or loads the kernel."""
    params = model.assemble().parameters(n_samples)

    def run(n):
        t0, c0 = time.perf_counter(), time.process_time()
        res = mb.simulate(model, method=method, t_end=n * dt, dt=dt, params=params,
                          guard=False)
        return time.perf_counter() - t0, time.process_time() - c0, res

    run(2)  # compiles or loads the kernel
    w2, c2, _ = run(2)
    wn, cn, res = run(n_steps)
    wall, cpu_s = (wn - w2) / (n_steps - 2), (cn - c2) / (n_steps - 2)
    return ((wall, cpu_s) if cpu else wall), res


# -- 3. the parts of a step: compiled harnesses around the kernel's own functions ---------
@numba.njit
def _rep_rows(reps, nd, nb, CN, r, p, v, w, kin, f, df, ddf, wk):
    rA, RA, vA, WA, _F, _T, Cb, Cbod, _MiCt, _A, phi, gam, vrhs, _y, cc, _x6 = wk
    for _ in range(reps):
        K._fill(nd, r, p, v, w, kin, rA, RA, vA, WA)
        K._cterms(nd, nb, CN, kin, rA, RA, vA, WA, f, df, ddf, Cb, Cbod, phi, gam, vrhs, cc)


@numba.njit
def _rep_schur(reps, IN, wk):
    _rA, _RA, _vA, _WA, _F, _T, Cb, Cbod, MiCt, A, phi, _gam, _vrhs, _y, _cc, _x6 = wk
    ok = True
    for _ in range(reps):
        ok &= K._schur(phi.shape[0], IN, Cb, Cbod, MiCt, A)
    return ok


@numba.njit(**{**K._JIT_LOOP, "cache": False})  # the kernel's flags: the same rounding
def _dense_loops(A, n):
    """The kernel's Cholesky before the envelope (every row from column 0): O(n^3 / 3)."""
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            x = A[i, j]
            for k in range(j):
                x -= A[i, k] * A[j, k]
            A[i, j] = x / d
    return True


@numba.njit
def _copy_lower(A0, A):
    n = A0.shape[0]
    for i in range(n):  # the lower triangle, which is all the factorisations read
        for j in range(i + 1):
            A[i, j] = A0[i, j]


@numba.njit
def _rep_factor(reps, which, A0, A):
    """``reps`` copies and factorisations of A0: which = 0 the dense loops, 1 the kernel's
    envelope Cholesky, 2 the copy alone."""
    ok = True
    for _ in range(reps):
        _copy_lower(A0, A)
        if which == 0:
            ok &= _dense_loops(A, A0.shape[0])
        elif which == 1:
            ok &= K._cholesky(A, A0.shape[0])
    return ok


def _clock(fn, *args, min_time: float = 0.3):
    """CPU seconds per call of ``fn(reps, *args)`` (one thread: the process's CPU time, which
    a loaded machine inflates less than the wall time): repetitions doubled until a run
    lasts ``min_time`` (the first call compiles the harness)."""
    fn(1, *args)
    reps = 1
    while True:
        t0 = time.process_time()
        fn(reps, *args)
        t = time.process_time() - t0
        if t >= min_time or reps >= 1 << 16:
            return t / reps
        reps *= 2


def step_parts(model) -> dict:
    """Seconds per call of the parts of the kernel's step on ``model`` (one sample, its
    reference configuration), the profile Cholesky against the dense one, their agreement."""
    bm = model.assemble().bind()
    IN, CN, _, _ = K._pack(bm)
    nd, nb = bm.nd, bm.nb
    nr = bm.n_rows
    INs = (IN[0][0], IN[1][0], IN[2][0], IN[3])
    CNs = (*CN[:4], *(x[0] for x in CN[4:]))
    st = bm.reference_state()
    r, p, v, w = (np.ascontiguousarray(x[0]) for x in (st.r, st.p, st.v, st.w))
    kin = (np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
           np.zeros((0, 3)), np.zeros((0, 3)))
    f, df, ddf = (x[0, 0].copy() for x in K._drive_arrays(bm, np.zeros(1)))
    RA = np.zeros((nb + 1, 3, 3))
    RA[nb] = np.eye(3)
    wk = (np.zeros((nb + 1, 3)), RA, np.zeros((nb + 1, 3)), np.zeros((nb + 1, 3)),
          np.zeros((nb + 1, 3)), np.zeros((nb + 1, 3)), np.zeros((nr, 2, 6)),
          -np.ones((nr, 2), dtype=np.int64), np.zeros((nr, 2, 6)), np.zeros((nr, nr)),
          np.zeros(nr), np.zeros(nr), np.zeros(nr), np.zeros(nr), np.zeros((2, 6)),
          np.zeros((nd, 6)))
    out = {"rows": _clock(_rep_rows, nd, nb, CNs, r, p, v, w, kin, f, df, ddf, wk)}
    out["schur"] = _clock(_rep_schur, INs, wk)
    # the matrix itself, C M^-1 C^T from the row blocks (dense, both triangles)
    Cb, Cbod, MiCt = wk[6], wk[7], wk[8]
    C = np.zeros((nr, 6 * nd))
    MC = np.zeros((nr, 6 * nd))
    for k in range(nr):
        for side in range(2):
            b = Cbod[k, side]
            if b >= 0:
                C[k, 6 * b:6 * b + 6] += Cb[k, side]
                MC[k, 6 * b:6 * b + 6] += MiCt[k, side]
    A0 = np.ascontiguousarray(C @ MC.T)
    A = np.zeros_like(A0)
    copy = _clock(_rep_factor, 2, A0, A)
    out["dense"] = _clock(_rep_factor, 0, A0, A) - copy
    out["envelope"] = _clock(_rep_factor, 1, A0, A) - copy
    # the same matrix with the rows in the joints' order (Assembly._banded_order undone)
    order = np.argsort(bm.rows)
    An = np.ascontiguousarray(A0[np.ix_(order, order)])
    out["joint_order"] = _clock(_rep_factor, 1, An, A) - copy
    nz = np.abs(np.tril(A0)) > 0
    out["bandwidth"] = int(np.max(np.arange(nr) - np.argmax(nz, axis=1)))
    # the dense loops as the oracle of the envelope factor: the same terms, bit for bit
    Ld, Le = np.zeros_like(A0), np.zeros_like(A0)
    _rep_factor(1, 0, A0, Ld)
    _rep_factor(1, 1, A0, Le)
    out["agree"] = float(np.max(np.abs(np.tril(Ld) - np.tril(Le))))
    out["nr"] = nr
    return out


def main() -> None:
    quick = "--quick" in sys.argv
    dt = 1e-3
    if "--sweep" not in sys.argv:
        _compiled_vs_numpy(dt)
    _sweep(dt, quick)


def _compiled_vs_numpy(dt: float) -> None:
    print("1. 7-link chain, constant torque, tabulated laws (1 sample, dt = 1 ms)")
    m7 = chain(7)
    tk, rk = _time(m7, "rk4-numba", 2000, dt)
    tn, _ = _time(m7, "rk4", 100, dt)
    print(f"   rk4-numba {tk * 1e6:8.1f} us/step   ({rk.stats['kernel']})")
    print(f"   rk4 numpy {tn * 1e6:8.1f} us/step   ratio {tn / tk:6.0f}x")
    tc, rc = _time(chain(7, callable_torque=True), "rk4-numba", 100, dt)
    print(f"   with an Actuator callable: {tc * 1e6:8.1f} us/step ({rc.stats['kernel'][:40]}...)")
    n_cmp = 100
    a = mb.simulate(m7, method="rk4-numba", t_end=n_cmp * dt, dt=dt).data["r"]
    b = mb.simulate(m7, method="rk4", t_end=n_cmp * dt, dt=dt).data["r"]
    print(f"   same run, max |r_numba - r_numpy| = {np.max(np.abs(a - b)):.2e} m")


def _sweep(dt: float, quick: bool) -> None:
    print("2. size sweep on rk4-numba (2 samples, 1 at 200 bodies; one thread per sample): "
          "time per step per sample")
    sizes = (10, 50) if quick else (10, 50, 200)
    steps_of = {}
    for kind in ("chain", "ladder"):
        prev = None
        for n in sizes:
            model = chain(n, ladder=(kind == "ladder"))
            nr = len(model.assemble().dyn_rows)
            # enough steps that the difference of two runs is well above their noise
            steps = max(12, int(4000 / n))
            ns = 2 if n <= 50 else 1
            (wall, cpu), res = _time(model, "rk4-numba", steps, dt, n_samples=ns, cpu=True)
            per, cper = wall / ns, cpu / ns
            steps_of[kind, n] = (per, cper)
            grow = ("" if prev is None
                    else f"  exponent {np.log(per / prev[1]) / np.log(n / prev[0]):4.2f}")
            print(f"   {kind:6s} n={n:4d} rows={nr:5d}  wall {per * 1e3:9.3f}  "
                  f"cpu {cper * 1e3:9.3f} ms/step/sample{grow}  ok={bool(res.ok.all())}")
            prev = (n, per)
    print("3. parts of a step, ms per call (one sample); 5 factorisations and 7 row "
          "evaluations a step")
    print("   model        rows band  rows-eval  schur(all)  dense-loops  envelope  "
          "joint-order  dense/env  5 schur/step  |L_env - L_dense|")
    for kind in ("chain", "ladder"):
        for n in sizes:
            q = step_parts(chain(n, ladder=(kind == "ladder")))
            share = 5 * q["schur"] / steps_of[kind, n][1]
            print(f"   {kind:6s} {n:4d} {q['nr']:5d} {q['bandwidth']:4d}  {q['rows'] * 1e3:9.4f}"
                  f"  {q['schur'] * 1e3:10.4f}  {q['dense'] * 1e3:11.4f}  "
                  f"{q['envelope'] * 1e3:8.4f}  {q['joint_order'] * 1e3:11.4f}  "
                  f"{q['dense'] / q['envelope']:8.0f}x  {share:12.0%}  {q['agree']:.1e}")

if __name__ == "__main__":
    main()
