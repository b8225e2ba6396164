"""The engine on users' own mechanisms: compiled force laws, and how a step grows with size.

1. A 7-link pendulum chain with a constant motor torque (AppliedLoad), tabulated torsional
   springs in every hinge and a strut with a tabulated damper curve, a bump stop and a
   progressive spring: ``rk4-numba`` against the numpy ``rk4`` (same model, same steps),
   and the same chain with the torque as a Python callable (``Actuator``, the slow escape
   hatch, which sends the model to numpy).
2. Chains (open, revolute joints) and ladders (two chains tied by rungs: closed loops, their
   out-of-plane equations redundant) of 10, 50, 200 bodies on the compiled path: time per
   step per sample, the growth exponent between sizes, and the dense Cholesky's share
   estimated from its flop count (n_rows^3 / 3 per factorisation, 5 per step).

Run: ``.venv/bin/python benchmarks/bench_engine.py [--quick]`` (about a minute on two
loaded cores, the kernel compiled; --quick stops the sweep at 50 bodies).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from robustmbs import multibody as mb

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


def _time(model, method: str, n_steps: int, dt: float, n_samples: int = 1):
    params = model.assemble().parameters(n_samples)
    mb.simulate(model, method=method, t_end=2 * dt, dt=dt, params=params)  # warm (compiled)
    t0 = time.perf_counter()
    res = mb.simulate(model, method=method, t_end=n_steps * dt, dt=dt, params=params)
    return (time.perf_counter() - t0) / n_steps, res


def main() -> None:
    quick = "--quick" in sys.argv
    dt = 1e-3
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
    print("2. size sweep on rk4-numba (2 samples, 1 at 200 bodies): time per step per sample")
    sizes = (10, 50) if quick else (10, 50, 200)
    for kind in ("chain", "ladder"):
        prev = None
        for n in sizes:
            model = chain(n, ladder=(kind == "ladder"))
            asm = model.assemble()
            nr = len(asm.dyn_rows)
            # the step's cost grows about as n^3 (below): few steps at the large sizes
            steps = max(3, int(20000 / n**2))
            ns = 2 if n <= 50 else 1
            t, res = _time(model, "rk4-numba", steps, dt, n_samples=ns)
            per = t / ns
            chol = 5 * nr**3 / 3  # flops of the dense factorisations in a step
            grow = "" if prev is None else f"  exponent {np.log(per / prev[1]) / np.log(n / prev[0]):4.2f}"
            print(f"   {kind:6s} n={n:4d} rows={nr:5d}  {per * 1e3:9.3f} ms/step/sample  "
                  f"Cholesky ~{chol / 1e9 / per:5.2f} GFlop/s if it were all{grow}"
                  f"  ok={bool(res.ok.all())}")
            prev = (n, per)


if __name__ == "__main__":
    main()
