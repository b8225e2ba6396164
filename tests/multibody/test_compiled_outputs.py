"""Reactions, driving efforts and energies on the compiled path, and the energy balance.

References: the numpy RK4 path as the oracle of the compiled one (1e-9 relative: the
reactions and stored energies are evaluated by the same functions from the saved states, the
dissipated and input work integrated by the same RK4 step in both); the energy balance
``E(t) + W_diss(t) - W_in(t) = E(0)`` of the equations of motion, which RK4 keeps to O(h^4)
when the works ride along as extra states (halving the step divides its error by ~16).
"""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs import multibody as mb
from robustmbs.errors import InputError
from robustmbs.multibody import _kernel

X_TAB = np.array([-0.2, -0.05, 0.0, 0.04, 0.1, 0.3])
F_TAB = np.array([-9000.0, -1500.0, 0.0, 900.0, 3000.0, 16000.0])  # a hardening curve, N


def _sine(a: float, w: float) -> mb.FunctionMotion:
    return mb.FunctionMotion(lambda t: a * np.sin(w * t), lambda t: a * w * np.cos(w * t),
                             lambda t: -a * w * w * np.sin(w * t))


def _mechanism(*, dampers: bool, sources: bool, smooth: bool = False) -> mb.Model:
    """Five bodies on revolute, prismatic and spherical joints, with a nonlinear strut
    (table, progressive polynomial, two bump stops), linear, Cartesian and bushing
    springs, a torsional spring on the revolute joint; ``sources``: a prescribed slider
    (JointDriver), a massless shaker moved by a Driving constraint pulling a body through a
    spring-damper, a constant torque, a time-scaled follower force and a Cartesian spring
    in the hub's rotating axes (not conservative: BoundModel.dissipation). ``smooth``: laws
    whose pieces the motion does not leave (tables with knots beyond it, a cubic bump stop)
    and smooth inputs, so that the integrator's order is the only limit."""
    model = mb.Model(gravity=(0, 0, -9.81))
    hub = model.add_body("hub", 20.0, np.diag([0.4, 0.5, 0.6]), (0, 0, 0),
                         velocity=(0.3, -0.2, 0.5), angular_velocity=(0.5, 0.2, -0.3))
    flap = model.add_body("flap", 2.0, np.diag([0.02, 0.05, 0.04]), (0.25, 0, 0),
                          velocity=(0.3, -0.2, 0.6))
    tip = model.add_body("tip", 1.0, np.diag([0.01, 0.01, 0.01]), (0, 0.4, 0),
                         angular_velocity=(0, 0, 2.0))
    slider = model.add_body("slider", 3.0, np.diag([0.03, 0.03, 0.03]), (0, -0.6, 0),
                            velocity=(0.4, 0, 0))
    ball = model.add_body("ball", 0.5, np.diag([0.002, 0.002, 0.002]), (0, -0.6, -0.3))
    hinge = model.add_joint(mb.Revolute(hub, flap, (0.1, 0, 0), (0, 1, 0), name="hinge"))
    guide = model.add_joint(mb.Prismatic(model.ground, slider, (0, -0.6, 0), (1, 0, 0),
                                         name="guide"))
    model.add_joint(mb.Spherical(slider, ball, (0, -0.6, 0), name="socket"))
    if smooth:
        table = mb.Tabulated([-2.0, -1.0, 1.0, 2.0], [-5e4, -2e4, 2e4, 5e4])
        stops = [mb.BumpStop(0.03, 5e6, 3.0), mb.BumpStop(0.05, 2e6, 3.0, side="extension")]
        t_table = mb.Tabulated([-9.0, -4.0, 4.0, 9.0], [-400.0, -150.0, 150.0, 400.0])
    else:
        table = mb.Tabulated(X_TAB, F_TAB)
        stops = [mb.BumpStop(0.03, 5e5, 1.5), mb.BumpStop(0.05, 2e5, 2.0, side="extension")]
        t_table = mb.Tabulated([-1.0, 0.0, 0.5, 1.0], [-80.0, 0.0, 30.0, 90.0])
    model.add_force(mb.NonlinearSpringDamper(
        model.ground, (0, 0, 0.5), hub, (0, 0, 0), name="strut",
        spring=[table, mb.Polynomial(0.0, 0.0, 2e6), *stops],
        damper=mb.Tabulated([-1.0, -0.1, 0.0, 0.1, 1.0], [-900.0, -300.0, 0.0, 150.0, 600.0])
        if dampers else None))
    for k, p in enumerate(((0.3, 0, 0), (-0.3, 0, 0), (0, 0.3, 0), (0, -0.3, 0))):
        model.add_force(mb.SpringDamper(model.ground, (p[0], p[1], 0.4), hub, p, name=f"sd{k}",
                                        stiffness=3000.0, damping=30.0 if dampers else 0.0))
    model.add_force(mb.TorsionalSpringDamper(
        hinge, spring=[t_table, mb.Polynomial(20.0, 0.0, 50.0)],
        damper=0.5 if dampers else None, rest_angle=0.05))
    K = np.diag([4e3, 4e3, 4e3, 60.0, 60.0, 60.0])  # isotropic blocks: conservative
    model.add_force(mb.BushingSpringDamper(hub, tip, (0, 0.4, 0), stiffness=K,
                                           damping=0.02 * K if dampers else None))
    model.add_force(mb.CartesianSpringDamper(model.ground, (0, 0.4, 0.2), tip, (0, 0.4, 0),
                                             stiffness=(500.0, 800.0, 600.0),
                                             damping=(2.0, 2.0, 2.0) if dampers else 0.0))
    model.add_force(mb.SpringDamper(model.ground, (-0.3, -0.6, 0), slider, (0, -0.6, 0),
                                    name="slider_spring", stiffness=400.0, rest_length=0.3,
                                    damping=3.0 if dampers else 0.0))
    if sources:
        shaker = model.add_body("shaker", 0.0, position=(0, 0, -0.5))
        model.add_joint(mb.Prismatic(model.ground, shaker, (0, 0, -0.5), (0, 0, 1),
                                     name="shaker_guide"))
        model.add_joint(mb.Driving(model.ground, shaker, (0, 0, -0.5), (0, 0, 1),
                                   _sine(0.02, 7.0) if smooth else "shake",
                                   name="shaker_drive"))
        model.add_force(mb.SpringDamper(shaker, (0, 0, -0.5), ball, (0, -0.6, -0.3),
                                        name="shaker_spring", stiffness=200.0, damping=1.0))
        model.add_force(mb.AppliedLoad(flap, (0.3, 0, 0), torque=(0, 4.0, 0), name="motor"))
        model.add_force(mb.AppliedLoad(
            hub, (0.1, 0.05, 0), force=(40.0, 0, 80.0), follower=True, name="push",
            scale=_sine(1.0, 5.0) if smooth else mb.Signal(np.sin(np.linspace(0, 6, 61)), dt=0.01)))
        model.add_joint(mb.JointDriver(guide, _sine(0.05, 3.0), name="slide"))
        # a Cartesian spring in the axes of a rotating body: its frame's work is counted
        model.add_force(mb.CartesianSpringDamper(hub, (-0.2, 0, 0), flap, (0.35, 0, 0),
                                                 stiffness=(300.0, 500.0, 200.0),
                                                 damping=(1.0, 0.0, 2.0), frame=hub,
                                                 name="hub_axes"))
    return model


SHAKE = mb.Signal(np.array([[0.0, 0.02, -0.01, 0.03, 0.0], [0.0, -0.02, 0.01, 0.0, 0.01]]),
                  dt=0.1)


@pytest.fixture(scope="module")
def both_paths():
    model = _mechanism(dampers=True, sources=True)
    p = model.assemble().parameters(2)
    p.set_body("hub", mass=[20.0, 23.0])
    kw = {"t_end": 0.03, "dt": 1e-3, "params": p, "inputs": {"shake": SHAKE},
          "reactions": True, "energies": True, "bodies": ["hub"]}
    return (mb.simulate(model, method="rk4-numba", **kw), mb.simulate(model, method="rk4", **kw))


def test_compiled_reactions_and_energies_equal_numpy(both_paths):
    res_k, res_n = both_paths
    assert res_k.stats["kernel"] == "numba", res_k.stats["kernel"]
    assert res_k.ok.all() and res_n.ok.all()
    assert set(res_k.data) == set(res_n.data)
    asm = res_n.bound.asm
    # reactions: relative to the largest force (torque) of any joint, since a joint's own
    # torque may be round-off (the prismatic guide's is 1e-14 N m)
    for what in ("force", "torque"):
        keys = [f"reaction_{what}:{j}" for j in asm.joint_names]
        scale = max(np.max(np.abs(np.nan_to_num(res_n.data[k]))) for k in keys)
        for k in keys:
            a, b = res_k.data[k], res_n.data[k]
            np.testing.assert_array_equal(np.isnan(a), np.isnan(b))  # massless: NaN in both
            assert np.max(np.abs(np.nan_to_num(a - b))) <= 1e-9 * scale, k
    for kind in ("kinetic", "gravitational", "elastic", "total", "dissipated", "input"):
        a, b = res_k.energy(kind), res_n.energy(kind)
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)), kind
    a, b = mb.driving_effort(res_k, "slide"), mb.driving_effort(res_n, "slide")
    assert np.max(np.abs(b)) > 0.1
    assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b))
    with pytest.raises(InputError, match="massless"):  # its effort is not a multiplier
        mb.driving_effort(res_k, "shaker_drive")
    # the sources work: input, dissipated and stored energies all of the order of joules
    assert np.all(res_k.energy("input")[:, -1] > 0.05)
    assert np.all(res_k.energy("dissipated")[:, -1] > 0.05)
    # and the subset of saved bodies is the subset of the full states
    assert res_k.data["r"].shape == (2, 31, 1, 3)


def test_energies_no_longer_send_the_model_to_numpy():
    bm = _mechanism(dampers=True, sources=False).assemble().bind()
    assert _kernel.unsupported_reason(bm, energies=True) is None


def _balance(model, dt: float, t_end: float, every: float) -> float:
    """Largest |E(t) + W_diss(t) - W_in(t) - E(0)| over the run, relative to the largest
    kinetic energy; outputs every ``every`` seconds (the balance is integrated at every
    step whatever the output grid; outputs cost ~5 ms each on this model)."""
    res = mb.simulate(model, method="rk4-numba", t_end=t_end, dt=dt, energies=True,
                      save_every=round(every / dt), projection_tol=1e-13)
    assert res.ok.all(), res.message
    assert res.stats["kernel"] == "numba"
    return float(np.max(np.abs(res.energy("balance"))) / np.max(res.energy("kinetic")))


def test_energy_balance_is_fourth_order_with_dampers_and_inputs():
    # every element, dampers, a driver, a moving massless body and loads; smooth inputs and
    # laws, so that the step is the only limit: the balance error falls as h^4
    model = _mechanism(dampers=True, sources=True, smooth=True)
    errs = [_balance(model, dt, 1.0, 0.05) for dt in (2e-3, 1e-3, 5e-4)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    # measured 1.27e-5, 7.6e-7, 4.7e-8 of the kinetic energy: ratios 16.6 and 16.4
    assert all(12.0 < r < 22.0 for r in ratios), (errs, ratios)
    assert errs[2] < 1e-6


def test_energy_balance_over_a_long_run_reaches_round_off():
    # every conservative element, 20 s: the energy error falls at least as h^4 (measured
    # 5.2e-6 and 1.6e-7 of the kinetic energy at 1 and 0.5 ms: a ratio of 32, the energy
    # error of RK4 on this conservative system falling faster than its order). At
    # h = 2^-14 s it is at round-off: measured over 2 s, 1.4e-11 at 2^-13 s, 1.4e-12 at
    # 2^-14 s and 1.2e-12 at 2^-15 s (the floor: no further gain from halving).
    model = _mechanism(dampers=False, sources=False, smooth=True)
    e1 = _balance(model, 1e-3, 20.0, 0.5)
    e2 = _balance(model, 5e-4, 20.0, 0.5)
    assert e1 / e2 > 12.0, (e1, e2)
    assert e2 < 1e-6
    assert _balance(model, 2.0**-14, 2.0, 0.5) < 1e-11


def test_callable_sources_work_is_input_on_the_numpy_path():
    # a Python-callable actuator (the numpy path): its work is input, and the balance is
    # RK4's O(h^4) (measured over 1 s at 20 and 10 ms: 4.0e-6 and 2.7e-7 J, a ratio of 15)
    m = mb.Model(gravity=(0, 0, -9.81))
    arm = m.add_body("arm", mass=1.0, inertia=np.diag([1e-3] * 3), position=(1, 0, 0))
    m.add_joint(mb.Revolute(m.ground, arm, point=(0, 0, 0), axis=(0, 1, 0)))
    m.add_force(mb.SpringDamper(m.ground, (0, 0, 1), arm, (1, 0, 0), stiffness=50.0,
                                damping=0.5))
    m.add_force(mb.Actuator(arm, (1, 0, 0), force=lambda t, P, V: np.array([0.0, 0.0, 1.0])
                            * np.sin(t)))
    err = []
    for dt in (2e-2, 1e-2):
        res = mb.simulate(m, t_end=1.0, dt=dt, energies=True, guard=False)
        assert abs(res.energy("input")[-1]) > 0.1 and res.energy("dissipated")[-1] > 0.1
        err.append(np.max(np.abs(res.energy("balance"))))
    assert err[0] / err[1] > 12.0 and err[1] < 1e-6, err
