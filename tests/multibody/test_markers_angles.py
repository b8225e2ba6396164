"""Body-fixed markers and the rotation helpers against scipy's Rotation and rigid-body
kinematics (a marker's world position is ``r + R s``)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from robustmbs import multibody as mb


def test_rotation_helpers_match_scipy():
    rng = np.random.default_rng(3)
    R = Rotation.random(20, random_state=rng)
    p = R.as_quat(scalar_first=True)
    np.testing.assert_allclose(mb.rotation_matrix(p), R.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(mb.rotation_vector(p), R.as_rotvec(), atol=1e-12)
    np.testing.assert_allclose(mb.cardan_angles(p), R.as_euler("ZYX"), atol=1e-12)


def test_marker_follows_its_body():
    model = mb.Model(gravity=(0, 0, -9.81))
    R0 = Rotation.from_rotvec([0, 0, 0.4]).as_matrix()
    arm = model.add_body("arm", 1.0, np.diag([1e-3, 2e-3, 2e-3]), (0.5, 0, 0), orientation=R0)
    tip = mb.Marker(arm, (0.5, 0.1, 0.0), Rotation.from_rotvec([0.3, 0, 0]).as_matrix())
    model.add_joint(mb.Spherical(model.ground, arm, (0, 0, 0)))
    np.testing.assert_allclose(tip.point, (0.5, 0, 0) + R0 @ (0.5, 0.1, 0.0))
    res = mb.simulate(model, t_end=0.2, dt=1e-3)
    pos, rot = mb.marker_pose(res, tip)
    R = mb.rotation_matrix(res.orientation("arm"))
    np.testing.assert_allclose(pos, res.position("arm") + R @ np.array([0.5, 0.1, 0.0]), atol=1e-14)
    np.testing.assert_allclose(rot, R @ tip.orientation, atol=1e-14)
    # the spherical joint holds the world origin: the marker stays on its sphere
    np.testing.assert_allclose(np.linalg.norm(pos, axis=-1), np.linalg.norm(tip.point), rtol=1e-9)
