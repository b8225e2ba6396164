"""Force laws as data (compiled), loads, torsional elements and the energy bookkeeping.

References: scipy's PchipInterpolator (the monotone cubic), the laws' closed-form
integrals (the potential's derivative is the law), the numpy RK4 path as the oracle of the
compiled one (1e-9 relative), conservation of energy for conservative elements and the
energy balance ``E(0) - E(t) = integral of the dampers' power`` with dampers.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.interpolate

from robustmbs import multibody as mb
from robustmbs.errors import InputError
from robustmbs.multibody._assembly import Kinematics, State

X_TAB = np.array([-0.2, -0.05, 0.0, 0.04, 0.1, 0.3])
F_TAB = np.array([-9000.0, -1500.0, 0.0, 900.0, 3000.0, 16000.0])  # a hardening curve, N


def test_tabulated_law_is_scipy_pchip_inside_and_linear_outside():
    law = mb.Tabulated(X_TAB, F_TAB)
    x = np.linspace(-0.2, 0.3, 1001)
    np.testing.assert_allclose(law.value(x), scipy.interpolate.PchipInterpolator(X_TAB, F_TAB)(x),
                               rtol=1e-12, atol=1e-9)
    m_end = scipy.interpolate.PchipInterpolator(X_TAB, F_TAB).derivative()(0.3)
    np.testing.assert_allclose(law.value(np.array([0.5])), F_TAB[-1] + m_end * 0.2, rtol=1e-12)
    assert np.all(np.diff(law.value(np.linspace(-0.5, 0.6, 4001))) >= 0)  # monotone


@pytest.mark.parametrize("law", [
    mb.Tabulated(X_TAB, F_TAB),
    mb.Polynomial(2e4, 3e4, 5e6),
    mb.BumpStop(0.02, 1e6, 1.5),
    mb.BumpStop(0.01, 2e5, 1.0, side="extension"),
], ids=["table", "poly", "bump_smooth", "rebound_stiff"])
def test_potential_is_the_integral_of_the_law(law):
    x = np.linspace(-0.45, 0.55, 2001)
    assert abs(float(law.potential(np.array(0.0)))) < 1e-12
    h = 1e-6
    dV = (law.potential(x + h) - law.potential(x - h)) / (2 * h)
    np.testing.assert_allclose(dV, law.value(x), rtol=1e-6, atol=1e-6 * np.max(np.abs(law.value(x))))


def test_bump_stop_is_one_sided():
    stop = mb.BumpStop(0.02, 1e5, 1.0)
    assert stop.value(np.array(0.05)) == 0.0 and stop.value(np.array(-0.01)) == 0.0
    assert stop.value(np.array(-0.03)) == pytest.approx(-1000.0)
    with pytest.raises(InputError, match="exponent"):
        mb.BumpStop(0.0, 1.0, 0.5)
    with pytest.raises(InputError, match="strictly increasing"):
        mb.Tabulated([0.0, 0.0, 1.0], [0.0, 1.0, 2.0])
    with pytest.raises(InputError, match="slow escape hatch"):
        mb.NonlinearSpringDamper(mb.Body("g", 0.0, is_ground=True), (0, 0, 0),
                                 mb.Body("b", 1.0, np.eye(3)), (0, 0, 1), spring=lambda x: x)


def _model(*, dampers: bool, loads: bool) -> mb.Model:
    """A body on a nonlinear suspension strut, a flap on a revolute joint with a torsional
    spring, a third body on a bushing and a Cartesian spring: every compiled law."""
    model = mb.Model(gravity=(0, 0, -9.81))
    hub = model.add_body("hub", 20.0, np.diag([0.4, 0.5, 0.6]), (0, 0, 0),
                         velocity=(0.3, -0.2, 0.5), angular_velocity=(0.5, 0.2, -0.3))
    flap = model.add_body("flap", 2.0, np.diag([0.02, 0.05, 0.04]), (0.25, 0, 0),
                          velocity=(0.3, -0.2, 0.6))
    tip = model.add_body("tip", 1.0, np.diag([0.01, 0.01, 0.01]), (0, 0.4, 0),
                         angular_velocity=(0, 0, 2.0))
    hinge = model.add_joint(mb.Revolute(hub, flap, (0.1, 0, 0), (0, 1, 0), name="hinge"))
    strut_d = mb.Tabulated([-1.0, -0.1, 0.0, 0.1, 1.0], [-900.0, -300.0, 0.0, 150.0, 600.0]) \
        if dampers else None
    model.add_force(mb.NonlinearSpringDamper(
        model.ground, (0, 0, 0.5), hub, (0, 0, 0), name="strut",
        spring=[mb.Tabulated(X_TAB, F_TAB), mb.Polynomial(0.0, 0.0, 2e6),
                mb.BumpStop(0.03, 5e5, 1.5), mb.BumpStop(0.05, 2e5, 2.0, side="extension")],
        damper=strut_d))
    for k, p in enumerate(((0.3, 0, 0), (-0.3, 0, 0), (0, 0.3, 0), (0, -0.3, 0))):
        model.add_force(mb.SpringDamper(model.ground, (p[0], p[1], 0.4), hub, p, name=f"sd{k}",
                                        stiffness=3000.0, damping=30.0 if dampers else 0.0))
    model.add_force(mb.TorsionalSpringDamper(
        hinge, spring=[mb.Tabulated([-1.0, 0.0, 0.5, 1.0], [-80.0, 0.0, 30.0, 90.0]),
                       mb.Polynomial(20.0, 0.0, 50.0)],
        damper=0.5 if dampers else None, rest_angle=0.05))
    K = np.diag([4e3, 4e3, 4e3, 60.0, 60.0, 60.0])  # isotropic blocks: conservative
    model.add_force(mb.BushingSpringDamper(hub, tip, (0, 0.4, 0), stiffness=K,
                                           damping=0.02 * K if dampers else None))
    model.add_force(mb.CartesianSpringDamper(model.ground, (0, 0.4, 0.2), tip, (0, 0.4, 0),
                                             stiffness=(500.0, 800.0, 600.0),
                                             damping=(2.0, 2.0, 2.0) if dampers else 0.0))
    if loads:
        model.add_force(mb.AppliedLoad(flap, (0.3, 0, 0), torque=(0, 4.0, 0), name="motor"))
        t_tab = np.sin(np.linspace(0, 6, 61)) * np.linspace(1, 2, 61)
        model.add_force(mb.AppliedLoad(hub, (0.1, 0.05, 0), force=(40.0, 0, 80.0),
                                       scale=mb.Signal(t_tab, dt=0.01), follower=True,
                                       name="shaker"))
        model.add_force(mb.AppliedLoad(tip, (0, 0.45, 0), force=(0, 0, 5.0), scale="push",
                                       name="push"))
    return model


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def test_compiled_laws_and_loads_equal_numpy():
    model = _model(dampers=True, loads=True)
    push = mb.Signal(np.array([[0.0, 1.0, -1.0, 0.5, 0.0], [0.0, -2.0, 1.0, 0.0, 0.3]]), dt=0.1)
    p = model.assemble().parameters(2)
    p.set_body("hub", mass=[20.0, 23.0])
    # 200 steps of 2 ms: the numpy oracle's 400 of 1 ms took 8.5 s; round-off at any step
    kw = {"t_end": 0.4, "dt": 2e-3, "params": p, "inputs": {"push": push}, "reactions": True}
    res_k = mb.simulate(model, method="rk4-numba", **kw)
    res_n = mb.simulate(model, method="rk4", **kw)
    assert res_k.stats["kernel"] == "numba", res_k.stats["kernel"]
    assert res_k.ok.all() and res_n.ok.all()
    for key in ("r", "v", "w", "a", "dw", "lambda"):
        assert _rel(res_k.data[key], res_n.data[key]) < 1e-9, key
    # the loads act: without them the hub moves otherwise
    quiet = mb.simulate(_model(dampers=True, loads=False), method="rk4-numba", t_end=0.4, dt=2e-3)
    assert np.max(np.abs(quiet.position("hub") - res_k.position("hub")[0])) > 1e-3


def _states(res):
    d = res.data
    return [State(d["r"][:, k], d["p"][:, k], d["v"][:, k], d["w"][:, k])
            for k in range(res.t.shape[0])]


def test_energy_is_conserved_with_every_conservative_element():
    model = _model(dampers=False, loads=False)
    drift = []
    for dt in (4e-3, 2e-3):
        # the compiled path (its energies are the numpy functions' on the saved states:
        # tests/multibody/test_compiled_outputs.py), ten times faster than numpy's here
        res = mb.simulate(model, t_end=0.6, dt=dt, energies=True, method="rk4-numba")
        assert res.stats["kernel"] == "numba"
        E = res.energy("total")
        assert np.ptp(res.energy("elastic")) > 1.0  # the springs work
        drift.append(np.max(np.abs(E - E[0])) / np.ptp(res.energy("kinetic")))
    # RK4's energy error, O(h^4): small and converging, not a missing or wrong term
    # (measured 2.4e-4 and 6.8e-6 of the kinetic energy's range at 4 and 2 ms)
    assert drift[1] < 2e-5
    assert drift[0] / drift[1] > 8.0


def test_dissipated_energy_is_accounted_for():
    model = _model(dampers=True, loads=False)
    res = mb.simulate(model, t_end=0.6, dt=1e-3, energies=True, method="rk4-numba")
    assert res.stats["kernel"] == "numba"
    bm = res.bound
    e = np.zeros((1, 0, 3))
    kin = Kinematics(e, np.zeros((1, 0, 3, 3)), e, e, e, e)
    power = np.array([bm.dissipation(st, kin)[0] for st in _states(res)])
    lost = scipy.integrate.simpson(power, x=res.t)
    E = res.energy("total")
    assert lost > 0.05 * (E[0] - E.min() + lost)  # the dampers take a real share
    # measured 1.5e-5: RK4's and Simpson's errors at dt = 1 ms (a missing or wrong damper
    # term would show at the percent level)
    assert abs((E[0] - E[-1]) - lost) < 1e-4 * abs(lost)
