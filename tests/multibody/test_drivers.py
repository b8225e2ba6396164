"""Joint drivers: a revolute joint's angle and a prismatic joint's translation prescribed in
time, with the driving effort as an output.

References: the slider-crank's closed-form kinematics (its position as a function of the
crank angle) and inverse dynamics from its energy, ``tau = dE/dtheta`` at constant crank
speed (no dissipation: the driver's power ``tau omega`` is ``dE/dt``), computed here without
the engine; the numpy RK4 path as the oracle of the compiled one.
"""

from __future__ import annotations

import numpy as np
import pytest
from tests.multibody.test_mb_mechanisms import (
    L_ROD,
    OMEGA0,
    R_CRANK,
    THETA0,
    slider_crank,
)

from robustmbs import multibody as mb
from robustmbs.errors import InputError, ModelError


def _constant_speed(w: float) -> mb.FunctionMotion:
    return mb.FunctionMotion(lambda t: w * t, lambda t: w + 0.0 * t, lambda t: 0.0 * t)


def _driven_crank():
    model = slider_crank()
    model.add_joint(mb.JointDriver(model.element("main_bearing"), _constant_speed(OMEGA0),
                                   name="motor"))
    return model


def _crank_energy(th: np.ndarray, w: float, h: float = 1e-6) -> np.ndarray:
    """Kinetic + gravitational energy of slider_crank() at crank angle th, speed w [J]."""
    r, l = R_CRANK, L_ROD

    def pos(a):
        A = r * np.array([np.cos(a), np.sin(a)])
        B = np.array([r * np.cos(a) + np.sqrt(l**2 - (r * np.sin(a)) ** 2), 0.0 * a])
        return A, B, np.arctan2(B[1] - A[1], B[0] - A[0])

    (A, B, _), (Ap, Bp, pp), (Am, Bm, pm) = pos(th), pos(th + h), pos(th - h)
    dA, dB, dphi = ((x - y) / (2 * h) * w for x, y in ((Ap, Am), (Bp, Bm), (pp, pm)))
    mc, mr, ms = 1.0, 2.0, 0.5
    T = (0.5 * mc * np.sum((dA / 2) ** 2, 0) + 0.5 * mc * r**2 / 12 * w**2
         + 0.5 * mr * np.sum(((dA + dB) / 2) ** 2, 0) + 0.5 * mr * l**2 / 12 * dphi**2
         + 0.5 * ms * np.sum(dB**2, 0))
    V = 9.81 * (mc * A[1] / 2 + mr * (A[1] + B[1]) / 2 + ms * B[1])
    return T + V


@pytest.fixture(scope="module")
def crank_runs():
    # 0.6 s at OMEGA0 = 12 rad/s is 7.2 rad, more than one turn: every crank angle is passed
    # (the kinematics and the torque are periodic in it) and the angle wraps; 1 s repeated it
    kw = {"t_end": 0.6, "dt": 0.002, "reactions": True}
    return mb.simulate(_driven_crank(), method="rk4", **kw), \
        mb.simulate(_driven_crank(), method="rk4-numba", **kw)


def test_crank_turns_at_constant_speed_in_one_run(crank_runs):
    res, _ = crank_runs
    assert res.ok.all()
    p = res.orientation("crank")
    angle = 2 * np.arctan2(p[..., 3], p[..., 0])
    err = (angle - (THETA0 + OMEGA0 * res.t) + np.pi) % (2 * np.pi) - np.pi
    assert OMEGA0 * res.t[-1] > 2 * np.pi  # more than a turn: the angle wraps
    assert np.max(np.abs(err)) < 1e-9
    np.testing.assert_allclose(res.angular_velocity("crank")[:, 2], OMEGA0, rtol=1e-9)


def test_driving_torque_equals_inverse_dynamics(crank_runs):
    res, _ = crank_runs
    tau = mb.driving_effort(res, "motor")
    th = THETA0 + OMEGA0 * res.t
    h = 1e-4
    tau_ref = (_crank_energy(th + h, OMEGA0) - _crank_energy(th - h, OMEGA0)) / (2 * h)
    scale = np.max(np.abs(tau_ref))
    assert scale > 1.0  # the gravity and inertia torques are not small
    assert np.max(np.abs(tau - tau_ref)) < 1e-4 * scale


def test_driving_torque_compiled_equals_numpy(crank_runs):
    res_n, res_k = crank_runs
    assert res_k.stats["kernel"] == "numba"
    tn, tk = mb.driving_effort(res_n, "motor"), mb.driving_effort(res_k, "motor")
    assert np.max(np.abs(tk - tn)) <= 1e-9 * np.max(np.abs(tn))
    np.testing.assert_allclose(res_k.position("slider"), res_n.position("slider"),
                               rtol=0, atol=1e-10)


def test_prismatic_driver_prescribes_the_slider_and_gives_its_force():
    # a mass on a vertical guide lifted at a prescribed law: the force is m (g + x'')
    model = mb.Model(gravity=(0, 0, -9.81))
    box = model.add_body("box", 3.0, np.diag([0.1, 0.1, 0.1]), (0, 0, 0))
    guide = model.add_joint(mb.Prismatic(model.ground, box, (0, 0, 0), (0, 0, 1)))
    a, w = 0.05, 4.0
    motion = mb.FunctionMotion(lambda t: a * np.sin(w * t), lambda t: a * w * np.cos(w * t),
                               lambda t: -a * w * w * np.sin(w * t))
    model.add_joint(mb.JointDriver(guide, motion, name="lift"))
    # an unrelated free body keeps the model from having no degree of freedom at all
    bob = model.add_body("bob", 1.0, np.diag([0.1, 0.1, 0.1]), (1, 0, 0))
    model.add_force(mb.CartesianSpringDamper(model.ground, (1, 0, 0), bob, stiffness=100.0))
    for method in ("rk4", "rk4-numba"):
        # 0.5 s: the lift through its top (w t = 2 rad), where x'' and the force change most
        res = mb.simulate(model, t_end=0.5, dt=2e-3, reactions=True, method=method)
        np.testing.assert_allclose(res.position("box")[:, 2], a * np.sin(w * res.t), atol=1e-10)
        force = mb.driving_effort(res, "lift")
        np.testing.assert_allclose(force, 3.0 * (9.81 - a * w * w * np.sin(w * res.t)),
                                   rtol=1e-8, atol=1e-8)


def test_driver_needs_a_revolute_or_prismatic_joint():
    model = mb.Model()
    b = model.add_body("b", 1.0, np.eye(3), (0, 0, 0))
    sph = mb.Spherical(model.ground, b, (0, 0, 0))
    with pytest.raises(InputError, match="JointDriver must be a Revolute"):
        mb.JointDriver(sph, 0.0)


def test_angle_driver_on_a_massless_body_is_refused():
    model = mb.Model()
    b = model.add_body("follower", 0.0, None, (0, 0, 0))
    rev = model.add_joint(mb.Revolute(model.ground, b, (0, 0, 0), (0, 0, 1)))
    model.add_joint(mb.JointDriver(rev, 0.0))
    with pytest.raises(ModelError, match="angle drivers act on bodies with mass"):
        model.assemble()
