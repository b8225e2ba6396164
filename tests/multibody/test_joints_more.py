"""Cylindrical, universal, planar, point-on-line and point-on-plane joints, each on a
mechanism with a closed-form solution.

References: free fall along a cylindrical joint with a steady spin; the Cardan joint's
kinematics ``tan(theta_2) = cos(beta) tan(theta_1)`` (input yoke perpendicular to the
shafts' plane at theta_1 = 0); a body sliding without friction on an inclined line or plane,
``r(t) = g_parallel t^2 / 2`` (the reaction acts at the centre of mass: no torque).
"""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs import multibody as mb
from robustmbs.errors import InputError

G = np.array([0.0, 0.0, -9.81])
ALPHA = np.deg2rad(25.0)
N_PLANE = np.array([np.sin(ALPHA), 0.0, np.cos(ALPHA)])  # normal of the incline
D_LINE = np.array([np.cos(ALPHA), 0.0, -np.sin(ALPHA)])  # a line down the incline
ISO = np.diag([0.1, 0.1, 0.1])


def test_cylindrical_joint_free_fall_with_steady_spin():
    model = mb.Model(gravity=G)
    b = model.add_body("b", 2.0, np.diag([0.1, 0.2, 0.3]), (0, 0, 0), angular_velocity=(0, 0, 3.0))
    model.add_joint(mb.Cylindrical(model.ground, b, (0, 0, 0), (0, 0, 1), name="cyl"))
    assert model.assemble().n_dof == 2
    # dt = 2 ms (250 numpy steps, not 500): the fall is exact for RK4 (a quadratic), the spin's
    # angle error is RK4's dt^4 one, 1e-12 rad here (6e-14 at 1 ms), far below the 1e-9 checked
    res = mb.simulate(model, t_end=0.5, dt=2e-3)
    np.testing.assert_allclose(res.position("b")[:, 2], 0.5 * G[2] * res.t**2, atol=1e-10)
    np.testing.assert_allclose(res.position("b")[:, :2], 0.0, atol=1e-12)
    angle, rate = mb.joint_coordinate(res, "cyl")
    err = (angle - 3.0 * res.t + np.pi) % (2 * np.pi) - np.pi
    assert np.max(np.abs(err)) < 1e-9
    np.testing.assert_allclose(rate, 3.0, rtol=1e-10)


@pytest.mark.parametrize("method", ["rk4", "rk4-numba"])
def test_universal_joint_follows_the_cardan_law(method):
    beta, w = np.deg2rad(30.0), 5.0
    d = np.array([np.cos(beta), np.sin(beta), 0.0])
    model = mb.Model(gravity=(0, 0, 0))
    inp = model.add_body("input", 1.0, np.diag([0.02, 0.1, 0.1]), (-0.5, 0, 0))
    out_R = np.column_stack([d, np.cross([0, 0, 1], d), [0, 0, 1]])
    out = model.add_body("output", 1.0, np.diag([0.02, 0.1, 0.1]), 0.5 * d, orientation=out_R)
    rin = model.add_joint(mb.Revolute(model.ground, inp, (-0.5, 0, 0), (1, 0, 0), name="in"))
    model.add_joint(mb.Revolute(model.ground, out, 0.5 * d, d, name="out"))
    model.add_joint(mb.Universal(inp, out, (0, 0, 0), (0, 0, 1), np.cross([0, 0, 1], d),
                                 name="cardan"))
    model.add_joint(mb.JointDriver(rin, mb.FunctionMotion(
        lambda t: w * t, lambda t: w + 0 * t, lambda t: 0 * t), name="motor"))
    # dt = 2 ms (half the numpy path's steps of 1 ms): RK4's dt^4 error is then 1e-11 rad on
    # theta_1, 6e-11 rad on theta_2 and 8e-12 on the rate, still 80x or more below the checks
    res = mb.simulate(model, t_end=0.5, dt=2e-3, method=method)
    assert res.ok.all()
    th1, _ = mb.joint_coordinate(res, "in")
    th2, rate2 = mb.joint_coordinate(res, "out")
    np.testing.assert_allclose(th1, (w * res.t + np.pi) % (2 * np.pi) - np.pi, atol=1e-9)
    ref = np.arctan2(np.cos(beta) * np.sin(th1), np.cos(th1))
    err = (th2 - ref + np.pi) % (2 * np.pi) - np.pi
    assert np.max(np.abs(err)) < 1e-8
    # the output speed's closed form: w cos(beta) / (1 - sin^2(beta) sin^2(theta_1))
    np.testing.assert_allclose(rate2, w * np.cos(beta) / (1 - np.sin(beta)**2 * np.sin(th1)**2),
                               rtol=1e-7)


@pytest.mark.parametrize("joint", ["point_on_plane", "planar", "point_on_line"])
def test_sliding_on_an_incline(joint):
    model = mb.Model(gravity=G)
    spin = 2.0 if joint == "planar" else 0.0
    b = model.add_body("b", 3.0, ISO, (0, 0, 0), angular_velocity=spin * N_PLANE)
    if joint == "point_on_plane":
        model.add_joint(mb.PointOnPlane(model.ground, b, (0, 0, 0), N_PLANE))
        g_par = G - (G @ N_PLANE) * N_PLANE
    elif joint == "planar":
        model.add_joint(mb.Planar(model.ground, b, (0, 0, 0), N_PLANE))
        g_par = G - (G @ N_PLANE) * N_PLANE
    else:
        model.add_joint(mb.PointOnLine(model.ground, b, (0, 0, 0), D_LINE))
        g_par = (G @ D_LINE) * D_LINE
    dof = {"point_on_plane": 5, "planar": 3, "point_on_line": 4}[joint]
    assert model.assemble().n_dof == dof
    # dt = 5 ms (100 numpy steps, not 500): RK4 is exact on the quadratic r(t) and on the
    # steady spin about the plane's normal (isotropic inertia), so the errors are round-off
    # (1e-15 m, the same at 1, 2 and 5 ms) against the 1e-10 checked, over the same 0.5 s
    res = mb.simulate(model, t_end=0.5, dt=5e-3)
    np.testing.assert_allclose(res.position("b"), 0.5 * np.outer(res.t**2, g_par), atol=1e-10)
    W = np.einsum("tij,tj->ti", mb.rotation_matrix(res.orientation("b")),
                  res.angular_velocity("b"))
    np.testing.assert_allclose(W, np.broadcast_to(spin * N_PLANE, W.shape), atol=1e-10)


def test_universal_axes_must_be_perpendicular():
    model = mb.Model()
    b = model.add_body("b", 1.0, ISO, (0, 0, 0))
    with pytest.raises(InputError, match="perpendicular"):
        mb.Universal(model.ground, b, (0, 0, 0), (0, 0, 1), (0, 1, 1))
