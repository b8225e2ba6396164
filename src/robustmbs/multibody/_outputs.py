"""Outputs derived from a run: driving efforts, joint coordinates, body-fixed markers, angles.

These read a :class:`~robustmbs.multibody.SimulationResult` (its saved orientations, angular
velocities and multipliers) and its bound model; nothing here integrates. Shapes follow the
result: ``(n_t, ...)`` for one sample, ``(n_samples, n_t, ...)`` for a batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustmbs._validation import as_finite_array
from robustmbs.errors import InputError
from robustmbs.multibody._elements import Body, Cylindrical, Prismatic, Revolute
from robustmbs.multibody._rotations import cross, quat_to_matrix, quat_to_rotvec

__all__ = [
    "Marker",
    "cardan_angles",
    "driving_effort",
    "joint_coordinate",
    "marker_pose",
    "rotation_matrix",
    "rotation_vector",
]


def rotation_matrix(p) -> np.ndarray:
    """Rotation matrices (body to world) of Euler parameters ``p`` (..., 4) -> (..., 3, 3).

    Examples
    --------
    >>> rotation_matrix(np.array([np.cos(0.25), 0, 0, np.sin(0.25)])).round(3)[0]
    array([ 0.878, -0.479,  0.   ])
    """
    p = np.asarray(p, dtype=float)
    return quat_to_matrix(p / np.linalg.norm(p, axis=-1, keepdims=True))


def rotation_vector(p) -> np.ndarray:
    """Rotation vectors (axis times angle [rad], |angle| <= pi) of Euler parameters (..., 4)."""
    p = np.asarray(p, dtype=float)
    return quat_to_rotvec(p / np.linalg.norm(p, axis=-1, keepdims=True))


def cardan_angles(p) -> np.ndarray:
    """Yaw, pitch, roll [rad] (z-y'-x'' intrinsic, ``R = Rz(yaw) Ry(pitch) Rx(roll)``) of
    Euler parameters (..., 4) -> (..., 3); pitch in [-pi/2, pi/2] (gimbal lock at the ends).

    Examples
    --------
    >>> cardan_angles(np.array([np.cos(0.25), 0, 0, np.sin(0.25)])).round(6) + 0.0
    array([0.5, 0. , 0. ])
    """
    R = rotation_matrix(p)
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([yaw, pitch, roll], -1)


def _bound(result):
    bm = getattr(result, "bound", None)
    if bm is None:
        raise InputError("`result` carries no bound model: pass the SimulationResult of simulate()")
    return bm


def _squeeze(result, x: np.ndarray) -> np.ndarray:
    return x[0] if result.squeeze and x.shape[0] == 1 else x


def driving_effort(result, driver: str) -> np.ndarray:
    """The torque [N m] (or force [N]) that a driver applies to its body j, along its axis.

    Parameters
    ----------
    result : SimulationResult
        A run with ``reactions=True`` (the multipliers are saved, by every method).
    driver : str
        Name of a :class:`~robustmbs.multibody.JointDriver` or
        :class:`~robustmbs.multibody.Driving` constraint.

    Returns
    -------
    ndarray, shape (n_t,) or (n_samples, n_t)
        ``-lambda`` of the driver's row: the effort the motor must supply.
    """
    bm = _bound(result)
    asm = bm.asm
    if driver not in asm.driver_names:
        raise InputError(f"`driver` must name a driving constraint, got {driver!r}; drivers: "
                         f"{asm.driver_names}")
    if "lambda" not in result.data:
        raise InputError("the multipliers were not saved: run with reactions=True")
    d = asm.driver_names.index(driver)
    k = np.flatnonzero(bm.rows_driver == d)
    if not k.size:
        raise InputError(f"driver {driver!r} acts on massless bodies or is redundant: its "
                         "effort is not among the multipliers")
    return _squeeze(result, -result.data["lambda"][..., int(k[0])])


def _pose(result, body_index: int):
    """World r (S, n_t, 3), R (S, n_t, 3, 3), v, W of a dynamic body or the ground."""
    bm = _bound(result)
    S, nt = result.n_samples, result.t.shape[0]
    if body_index == bm.nb:
        z = np.zeros((S, nt, 3))
        return z, np.broadcast_to(np.eye(3), (S, nt, 3, 3)), z, z
    name = bm.asm.body_names[body_index]
    if body_index >= bm.nd:
        raise InputError(f"body {name!r} is massless: its motion is not saved")
    if name not in result.body_names:
        raise InputError(f"body {name!r} was not saved (simulate(save=...))")
    q = list(result.body_names).index(name)
    R = rotation_matrix(result.data["p"][:, :, q])
    W = np.einsum("stij,stj->sti", R, result.data["w"][:, :, q])
    return result.data["r"][:, :, q], R, result.data["v"][:, :, q], W


def joint_coordinate(result, joint: str) -> tuple[np.ndarray, np.ndarray]:
    """A joint's coordinate and its rate: a revolute (or cylindrical) joint's angle [rad] and
    angular rate [rad/s], or a prismatic joint's translation [m] and speed [m/s].

    The angle is body j's rotation about the joint axis relative to body i, zero at the
    reference configuration, in (-pi, pi]; the translation is the displacement of body j's
    joint point along the axis from the reference configuration.

    Returns
    -------
    value, rate : ndarray, shape (n_t,) or (n_samples, n_t)
    """
    bm = _bound(result)
    asm = bm.asm
    j = asm.joints[asm.joint_index(joint)]
    if not isinstance(j, (Revolute, Cylindrical, Prismatic)):
        raise InputError(f"joint {joint!r} is a {j.kind} joint: joint coordinates are those of "
                         "revolute, cylindrical and prismatic joints")
    bi, bj = asm._bi(j.body_i), asm._bi(j.body_j)
    ri, Ri, vi, Wi = _pose(result, bi)
    rj, Rj, vj, Wj = _pose(result, bj)
    u = bm.params.joint_axis[:, asm.joint_index(joint)]
    if isinstance(j, Prismatic):
        P = bm.params.joint_point[:, asm.joint_index(joint)]
        si = asm._local_point(bm.params, np.array([bi]), P[:, None])[:, 0]
        sj = asm._local_point(bm.params, np.array([bj]), P[:, None])[:, 0]
        ul = np.einsum("ji,sj->si", asm.ref_R[bi], u)
        swi = np.einsum("stij,sj->sti", Ri, si)
        swj = np.einsum("stij,sj->sti", Rj, sj)
        d = rj + swj - ri - swi
        dd = vj + cross(Wj, swj) - vi - cross(Wi, swi)
        uw = np.einsum("stij,sj->sti", Ri, ul)
        # both joint points are at P in the reference configuration: d = 0 there
        val = np.einsum("sti,sti->st", uw, d)
        rate = np.einsum("sti,sti->st", uw, dd) + np.einsum("sti,sti->st", cross(Wi, uw), d)
        return _squeeze(result, val), _squeeze(result, rate)
    from robustmbs.multibody._assembly import _perpendiculars

    n1, n2 = _perpendiculars(u)
    loc = lambda b, x: np.einsum("ji,sj->si", asm.ref_R[b], x)  # noqa: E731
    a = np.einsum("stij,sj->sti", Ri, loc(bi, n1))
    c = np.einsum("stij,sj->sti", Ri, loc(bi, n2))
    b = np.einsum("stij,sj->sti", Rj, loc(bj, n1))
    x, y = np.sum(a * b, -1), np.sum(c * b, -1)
    g = (x[..., None] * cross(c, b) - y[..., None] * cross(a, b)) / (x * x + y * y)[..., None]
    return _squeeze(result, np.arctan2(y, x)), _squeeze(result, np.sum(g * (Wi - Wj), -1))


@dataclass(frozen=True, eq=False)
class Marker:
    """A point and a frame fixed in a body, given in the body's frame.

    Parameters
    ----------
    body : Body
    position : array_like, shape (3,)
        From the body's reference position (its nominal centre of mass), body axes [m].
    orientation : array_like, shape (3, 3)
        Marker axes in body axes (columns), a rotation matrix; identity by default.

    Notes
    -----
    ``point`` and ``axis(k)`` give the marker's world point and axes at the reference
    configuration, the form joints and force elements take: ``mb.Revolute(a, b,
    point=m.point, axis=m.axis(2))``.
    """

    body: Body
    position: np.ndarray
    orientation: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if not isinstance(self.body, Body):
            raise InputError(f"`body` of a Marker must be a Body, got {self.body!r}")
        object.__setattr__(self, "position", as_finite_array("position of a Marker",
                                                             self.position, (3,)))
        R = np.eye(3) if self.orientation is None else as_finite_array(
            "orientation of a Marker", self.orientation, (3, 3))
        if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-9 or np.linalg.det(R) < 0:
            raise InputError(f"`orientation` of a Marker must be a rotation matrix, got {R!r}")
        object.__setattr__(self, "orientation", R)

    @property
    def point(self) -> np.ndarray:
        """World position at the reference configuration [m], shape (3,)."""
        return self.body.position + self.body.orientation @ self.position

    def axis(self, k: int) -> np.ndarray:
        """World direction of the marker's axis ``k`` (0, 1, 2) at the reference configuration."""
        return (self.body.orientation @ self.orientation)[:, int(k)]


def marker_pose(result, marker: Marker) -> tuple[np.ndarray, np.ndarray]:
    """World position [m] and axes (rotation matrix) of a body-fixed marker over a run.

    Returns
    -------
    position : ndarray, shape (n_t, 3) or (n_samples, n_t, 3)
    rotation : ndarray, shape (n_t, 3, 3) or (n_samples, n_t, 3, 3)
    """
    bm = _bound(result)
    asm = bm.asm
    b = asm._bi(marker.body)
    r, R, _, _ = _pose(result, b)
    s = asm._local_point(bm.params, np.array([b]), np.broadcast_to(
        marker.point, (bm.n_samples, 1, 3)))[:, 0]
    pos = r + np.einsum("stij,sj->sti", R, s)
    rot = np.einsum("stij,jk->stik", R, marker.orientation)
    return _squeeze(result, pos), _squeeze(result, rot)
