"""Model elements as the user declares them: bodies, ideal joints, force elements.

Every point and axis is given in world coordinates at the model's reference (assembly)
configuration, as in Adams' global definition of markers; the assembly converts them once to
body-frame vectors relative to each centre of mass. Elements are validated when built and
name themselves in every error.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from robustmbs._validation import as_finite_array, check_nonnegative, check_vector
from robustmbs.errors import InputError
from robustmbs.multibody._laws import Law, as_law
from robustmbs.multibody._signals import Motion, as_motion

__all__ = [
    "Actuator",
    "AppliedLoad",
    "Body",
    "BushingSpringDamper",
    "CartesianSpringDamper",
    "Cylindrical",
    "Distance",
    "Driving",
    "Fixed",
    "ForceElement",
    "Gear",
    "Joint",
    "JointDriver",
    "NonlinearSpringDamper",
    "Planar",
    "PointOnLine",
    "PointOnPlane",
    "PointToPointActuator",
    "Prismatic",
    "RackPinion",
    "Revolute",
    "Spherical",
    "SpringDamper",
    "TorsionalSpringDamper",
    "Universal",
    "inertia_problems",
]


def inertia_problems(label: str, inertia: np.ndarray, *, rtol: float = 1e-9) -> list[str]:
    """Problems that make ``inertia`` (3x3, about the centre of mass) not physically realisable.

    A realisable inertia tensor is symmetric, positive definite and its principal moments
    satisfy the triangle inequalities ``J1 <= J2 + J3`` (and permutations), equivalently the
    second-moment matrix ``tr(J)/2 I - J`` is positive semidefinite.
    """
    J = np.asarray(inertia, dtype=float)
    out: list[str] = []
    if J.shape != (3, 3) or not np.all(np.isfinite(J)):
        return [f"`inertia` of {label} must be a finite 3x3 matrix [kg m^2], got {J!r}"]
    scale = max(float(np.max(np.abs(J))), 1e-300)
    if np.max(np.abs(J - J.T)) > rtol * scale * 1e3:
        out.append(f"`inertia` of {label} must be symmetric, got {np.array2string(J)}")
        return out
    ev = np.linalg.eigvalsh(0.5 * (J + J.T))
    if ev[0] <= 0:
        out.append(
            f"`inertia` of {label} must be positive definite, got principal moments "
            f"{np.array2string(ev, precision=6)} kg m^2"
        )
    elif ev[2] > ev[0] + ev[1] + rtol * scale:
        out.append(
            f"`inertia` of {label} violates the triangle inequality J3 <= J1 + J2: principal "
            f"moments {np.array2string(ev, precision=6)} kg m^2"
        )
    return out


def _tidy_messages(fn):
    """Re-raise input errors of ``fn`` with the element-qualified argument names closed.

    Arguments are named ``"axis` of joint 'x' `"`` so that the shared checks print
    "`axis` of joint 'x' ``"; this drops the empty pair: "`axis` of joint 'x' must be ...".
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except InputError as e:
            raise type(e)([msg.replace(" `` ", " ") for msg in e.problems]) from None

    return wrapper


@dataclass(eq=False)
class Body:
    """A rigid body.

    Parameters
    ----------
    name : str
        Unique name in the model.
    mass : float
        Mass [kg], > 0; or 0 for a massless body, whose motion the joints to the ground must
        fix entirely (six independent constraint equations; for example a prismatic joint
        plus a driving constraint along its axis).
    inertia : array_like, shape (3, 3)
        Inertia tensor about the centre of mass in the body frame [kg m^2]; symmetric
        positive definite and satisfying the triangle inequalities (zero for a massless body).
    position : array_like, shape (3,)
        World position of the centre of mass at the reference configuration [m].
    orientation : array_like, shape (3, 3)
        Rotation matrix from the body frame to the world at the reference configuration.
    velocity, angular_velocity : array_like, shape (3,)
        Initial velocity of the centre of mass [m/s] and angular velocity [rad/s], world
        components (projected onto the constraints before a run).
    """

    name: str
    mass: float
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: np.ndarray = field(default_factory=lambda: np.eye(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    is_ground: bool = False

    @_tidy_messages
    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f"`name` of a body must be a non-empty string, got {self.name!r}")
        label = f"body '{self.name}'"
        try:
            m = float(self.mass)
        except (TypeError, ValueError):
            raise InputError(f"`mass` of {label} must be a number [kg], got {self.mass!r}") from None
        if not np.isfinite(m) or m < 0:
            raise InputError(f"`mass` of {label} must be >= 0 kg and finite, got {self.mass!r}")
        self.mass = m
        self.inertia = np.asarray(self.inertia, dtype=float)
        if self.inertia.ndim == 1 and self.inertia.shape == (3,):
            self.inertia = np.diag(self.inertia)
        self.position = as_finite_array(f"position` of {label} `", self.position, (3,))
        self.velocity = as_finite_array(f"velocity` of {label} `", self.velocity, (3,))
        self.angular_velocity = as_finite_array(
            f"angular_velocity` of {label} `", self.angular_velocity, (3,)
        )
        R = as_finite_array(f"orientation` of {label} `", self.orientation, (3, 3))
        if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-9 or np.linalg.det(R) < 0:
            raise InputError(
                f"`orientation` of {label} must be a proper rotation matrix (R^T R = I, det = 1), "
                f"got {np.array2string(R, precision=6)}"
            )
        self.orientation = R
        if self.is_ground:
            return
        if m == 0.0:
            if np.any(self.inertia != 0.0):
                raise InputError(
                    f"{label} has mass 0 but a non-zero `inertia`: a massless body must have "
                    f"zero inertia too, got {np.array2string(self.inertia)}"
                )
        else:
            probs = inertia_problems(label, self.inertia)
            if probs:
                raise InputError(probs)

    @property
    def massless(self) -> bool:
        return (not self.is_ground) and self.mass == 0.0

    def __repr__(self) -> str:
        return f"Body({self.name!r}, mass={self.mass})"


def _unit(name: str, v: object) -> np.ndarray:
    a = check_vector(name, v, nonzero=True)
    return a / np.linalg.norm(a)


def _connect(el, what: str, body_i: Body, body_j: Body, name: str | None) -> None:
    """Check and set the two bodies and the name of a joint or force element."""
    for lab, b in (("body_i", body_i), ("body_j", body_j)):
        if not isinstance(b, Body):
            raise InputError(f"`{lab}` of a {el.kind} {what} must be a Body, got {b!r}")
    if body_i is body_j:
        raise InputError(f"{el.kind} {what} joins body '{body_i.name}' to itself")
    el.body_i = body_i
    el.body_j = body_j
    el.name = name or f"{el.kind}_{body_i.name}_{body_j.name}"


class Joint:
    """Base of ideal joints. A joint constrains body ``j`` relative to body ``i``."""

    kind: str = "joint"
    n_equations: int = 0

    @_tidy_messages
    def __init__(self, body_i: Body, body_j: Body, name: str | None):
        _connect(self, "joint", body_i, body_j, name)


class Spherical(Joint):
    """Spherical (ball) joint: ``point`` of both bodies coincide (3 equations)."""

    kind = "spherical"
    n_equations = 3

    @_tidy_messages
    def __init__(self, body_i: Body, body_j: Body, point, *, name: str | None = None):
        super().__init__(body_i, body_j, name)
        self.point = check_vector(f"point` of joint '{self.name}' `", point)


class Revolute(Joint):
    """Revolute joint: a common point and a common axis (5 equations)."""

    kind = "revolute"
    n_equations = 5

    @_tidy_messages
    def __init__(self, body_i: Body, body_j: Body, point, axis, *, name: str | None = None):
        super().__init__(body_i, body_j, name)
        self.point = check_vector(f"point` of joint '{self.name}' `", point)
        self.axis = _unit(f"axis` of joint '{self.name}' `", axis)


class Prismatic(Joint):
    """Prismatic joint: body j slides along ``axis`` (fixed in body i) through ``point``.

    Five equations: the axes stay parallel (2), no rotation about the axis (1), and the
    point of body j stays on the line of body i (2).
    """

    kind = "prismatic"
    n_equations = 5

    @_tidy_messages
    def __init__(self, body_i: Body, body_j: Body, point, axis, *, name: str | None = None):
        super().__init__(body_i, body_j, name)
        self.point = check_vector(f"point` of joint '{self.name}' `", point)
        self.axis = _unit(f"axis` of joint '{self.name}' `", axis)


class Fixed(Joint):
    """Fixed (weld) joint: no relative motion (6 equations) about ``point``."""

    kind = "fixed"
    n_equations = 6

    @_tidy_messages
    def __init__(self, body_i: Body, body_j: Body, point=None, *, name: str | None = None):
        super().__init__(body_i, body_j, name)
        p = body_j.position if point is None else point
        self.point = check_vector(f"point` of joint '{self.name}' `", p)


class Driving(Joint):
    """Driving constraint: imposes the displacement of a point along an axis (1 equation).

    ``u_i . (P_j - P_i) = u_i . (P_j - P_i)|_ref + motion(t)`` with ``u_i`` the unit ``axis``
    fixed in body i and ``P_i``, ``P_j`` the body points at ``point`` in the reference
    configuration: ``motion(t)`` is the displacement from the reference configuration.

    Parameters
    ----------
    motion : Motion, callable, float or str
        A :class:`Signal`, a :class:`FunctionMotion`, a callable ``f(t)``, a constant, or the
        name of an input supplied when simulating (``inputs={name: Signal(...)}``), which is
        how each Monte Carlo sample gets its own road.
    """

    kind = "driving"
    n_equations = 1

    @_tidy_messages
    def __init__(
        self, body_i: Body, body_j: Body, point, axis, motion, *, name: str | None = None
    ):
        super().__init__(body_i, body_j, name)
        self.point = check_vector(f"point` of joint '{self.name}' `", point)
        self.axis = _unit(f"axis` of joint '{self.name}' `", axis)
        self.motion: Motion | str = as_motion(f"motion` of joint '{self.name}' `", motion)


class ForceElement:
    """Base of force elements between two bodies (or one body and the ground)."""

    kind: str = "force"

    @_tidy_messages
    def __init__(self, body_i: Body, body_j: Body, name: str | None):
        _connect(self, "element", body_i, body_j, name)


class SpringDamper(ForceElement):
    """Point-to-point spring and damper between ``point_i`` on body i and ``point_j`` on j.

    The tension is ``stiffness (l - rest_length) + damping dl/dt``, or ``law(l - rest_length,
    dl/dt)`` when a nonlinear law is given (vectorised over samples; returns N).

    Parameters
    ----------
    stiffness : float
        [N/m], >= 0.
    damping : float
        [N s/m], >= 0.
    rest_length : float, optional
        [m]; default the distance in the reference configuration.
    law : callable, optional
        ``law(stretch, rate) -> tension`` with arrays of shape (n_samples,).
    """

    kind = "spring_damper"

    @_tidy_messages
    def __init__(
        self,
        body_i: Body,
        point_i,
        body_j: Body,
        point_j,
        *,
        stiffness: float = 0.0,
        damping: float = 0.0,
        rest_length: float | None = None,
        law: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        name: str | None = None,
    ):
        super().__init__(body_i, body_j, name)
        self.point_i = check_vector(f"point_i` of element '{self.name}' `", point_i)
        self.point_j = check_vector(f"point_j` of element '{self.name}' `", point_j)
        self.stiffness = check_nonnegative(f"stiffness` of element '{self.name}' `", stiffness, "N/m")
        self.damping = check_nonnegative(f"damping` of element '{self.name}' `", damping, "N s/m")
        l0 = float(np.linalg.norm(self.point_j - self.point_i))
        self.rest_length = l0 if rest_length is None else check_nonnegative(
            f"rest_length` of element '{self.name}' `", rest_length, "m"
        )
        if l0 < 1e-9:
            raise InputError(
                f"element '{self.name}': `point_i` and `point_j` coincide; a point-to-point "
                "spring needs a non-zero length (use CartesianSpringDamper)"
            )
        if law is not None and not callable(law):
            raise InputError(f"`law` of element '{self.name}' must be callable, got {law!r}")
        self.law = law


def _triple(name: str, value, unit: str) -> np.ndarray:
    a = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise InputError(f"`{name}` must be three finite values >= 0 {unit}, got {value!r}")
    return a


class CartesianSpringDamper(ForceElement):
    """Three-axis spring-damper between two body points, in the axes of a frame.

    The relative displacement of ``point_j`` (on body j) from ``point_i`` (on body i),
    ``delta = R_f^T (P_j - P_i) - delta_ref`` in the axes of the frame body ``frame`` (the
    ground by default), and its rate ``R_f^T (v_Pj - v_Pi)``, give the force on body j,
    ``-R_f (K delta + C delta_dot)`` with diagonal K and C, and the opposite force on body i.
    The spring is at rest in the reference configuration. As in Exudyn's
    CartesianSpringDamper with a rotated frame, the frame's own rotation adds no torque.

    Parameters
    ----------
    stiffness : float or array_like, shape (3,)
        Per-axis stiffness [N/m], >= 0.
    damping : float or array_like, shape (3,)
        Per-axis damping [N s/m], >= 0.
    frame : Body, optional
        Body whose axes are used (body i, body j or any other); None means the ground.
    """

    kind = "cartesian_spring_damper"

    @_tidy_messages
    def __init__(
        self,
        body_i: Body,
        point_i,
        body_j: Body,
        point_j=None,
        *,
        stiffness=0.0,
        damping=0.0,
        frame: Body | None = None,
        name: str | None = None,
    ):
        super().__init__(body_i, body_j, name)
        self.point_i = check_vector(f"point_i` of element '{self.name}' `", point_i)
        self.point_j = self.point_i.copy() if point_j is None else check_vector(
            f"point_j` of element '{self.name}' `", point_j
        )
        self.stiffness = _triple(f"stiffness` of element '{self.name}' `", stiffness, "N/m")
        self.damping = _triple(f"damping` of element '{self.name}' `", damping, "N s/m")
        if frame is not None and not isinstance(frame, Body):
            raise InputError(f"`frame` of element '{self.name}' must be a Body or None, got {frame!r}")
        self.frame = frame


def _spd6(name: str, value, *, semidefinite: bool = True) -> np.ndarray:
    a = as_finite_array(name, value, (6, 6))
    if np.max(np.abs(a - a.T)) > 1e-9 * max(1.0, float(np.max(np.abs(a)))):
        raise InputError(f"`{name}` must be symmetric, got {np.array2string(a, precision=4)}")
    ev = np.linalg.eigvalsh(a)
    if ev[0] < -1e-9 * max(1.0, float(ev[-1])):
        raise InputError(
            f"`{name}` must be positive semidefinite, got eigenvalues {np.array2string(ev, precision=4)}"
        )
    return a


class BushingSpringDamper(ForceElement):
    """General (multidimensional) spring-damper between two body frames: 6x6 K and C.

    The relative pose of body j's frame at ``point`` with respect to body i's frame at the
    same point, ``e = (R_i^T (P_j - P_i) - e_ref, theta)`` with ``theta`` the rotation vector of
    ``R_i^T R_j (R_i^T R_j)_ref^T`` in body i's axes, and its rate
    ``(R_i^T (v_Pj - v_Pi), R_i^T (w_j - w_i))`` give the wrench on body j,
    ``-(K e + C e_dot)`` (force and torque in body i's axes, force applied at P_j), and the
    opposite wrench on body i at P_i. K and C are the stiffness and damping matrices that the
    nonparametric approach of Soize makes random.

    Parameters
    ----------
    stiffness : array_like, shape (6, 6)
        Symmetric positive semidefinite [N/m, N/rad, N m/m, N m/rad].
    damping : array_like, shape (6, 6)
        Symmetric positive semidefinite.
    """

    kind = "bushing"

    @_tidy_messages
    def __init__(
        self, body_i: Body, body_j: Body, point, *, stiffness, damping=None, name: str | None = None
    ):
        super().__init__(body_i, body_j, name)
        self.point = check_vector(f"point` of element '{self.name}' `", point)
        self.stiffness = _spd6(f"stiffness` of element '{self.name}' `", stiffness)
        self.damping = _spd6(
            f"damping` of element '{self.name}' `", np.zeros((6, 6)) if damping is None else damping
        )


class Actuator(ForceElement):
    """Applied force and torque on one body, given as functions of time and of its motion.

    Parameters
    ----------
    body : Body
    point : array_like, shape (3,)
        Point of application (world, reference configuration) [m].
    force, torque : callable or array_like (3,), optional
        World-frame force [N] and torque [N m]. A callable is called as
        ``f(t, position, velocity)`` with the point's world position and velocity of shape
        (n_samples, 3) and must return shape (n_samples, 3) or (3,).
    """

    kind = "actuator"

    @_tidy_messages
    def __init__(self, body: Body, point, *, force=None, torque=None, name: str | None = None):
        if not isinstance(body, Body):
            raise InputError(f"`body` of an actuator must be a Body, got {body!r}")
        self.body_i = body
        self.body_j = body
        self.name = name or f"actuator_{body.name}"
        self.point = check_vector(f"point` of element '{self.name}' `", point)
        self.force = self._fn("force", force)
        self.torque = self._fn("torque", torque)

    def _fn(self, what: str, value):
        if value is None:
            return None
        if callable(value):
            return value
        c = check_vector(f"{what}` of element '{self.name}' `", value)
        return lambda t, x, v: c


class PointToPointActuator(ForceElement):
    """A force along the line between two body points: ``tension = force(t, length, rate)``.

    Positive tension pulls the points together. ``force`` returns shape (n_samples,) [N].
    """

    kind = "p2p_actuator"

    @_tidy_messages
    def __init__(self, body_i: Body, point_i, body_j: Body, point_j, *, force, name=None):
        super().__init__(body_i, body_j, name)
        self.point_i = check_vector(f"point_i` of element '{self.name}' `", point_i)
        self.point_j = check_vector(f"point_j` of element '{self.name}' `", point_j)
        if not callable(force):
            raise InputError(f"`force` of element '{self.name}' must be callable f(t, l, dl), got {force!r}")
        self.force = force


# ---------------------------------------------------------------------------------------
# more joints, each a set of the dot1/dot2 primitives (see _assembly's module notes)
# ---------------------------------------------------------------------------------------
class _PointAxisJoint(Joint):
    """A joint given by a point and a unit axis (world, reference configuration)."""

    @_tidy_messages
    def __init__(self, body_i: Body, body_j: Body, point, axis, *, name: str | None = None):
        super().__init__(body_i, body_j, name)
        self.point = check_vector(f"point` of joint '{self.name}' `", point)
        self.axis = _unit(f"axis` of joint '{self.name}' `", axis)


class Cylindrical(_PointAxisJoint):
    """Cylindrical joint: body j rotates about and slides along ``axis`` of body i (4 equations).

    The axes stay parallel (2 ``dot1``) and ``point`` of body j stays on body i's line
    through ``point`` along ``axis`` (2 ``dot2``): a prismatic joint without its ``dot1``
    that stops the rotation about the axis.
    """

    kind = "cylindrical"
    n_equations = 4


class PointOnLine(_PointAxisJoint):
    """Point-on-line: ``point`` of body j stays on body i's line through it along ``axis``
    (2 ``dot2`` along the perpendiculars of the axis; rotations free)."""

    kind = "point_on_line"
    n_equations = 2


class PointOnPlane(_PointAxisJoint):
    """Point-on-plane: ``point`` of body j stays on body i's plane through it with normal
    ``axis`` (1 ``dot2``; the other five motions free)."""

    kind = "point_on_plane"
    n_equations = 1


class Planar(_PointAxisJoint):
    """Planar joint: body j slides in body i's plane of normal ``axis`` through ``point``
    and rotates about that normal (3 equations: the normal of i stays perpendicular to two
    in-plane vectors of j, 2 ``dot1``; the point stays in the plane, 1 ``dot2``)."""

    kind = "planar"
    n_equations = 3


class Universal(Joint):
    """Universal (Cardan, Hooke) joint: a common ``point`` and ``axis_i`` of body i kept
    perpendicular to ``axis_j`` of body j (4 equations: 3 ``dot2`` and 1 ``dot1``).

    The two axes are the cross's pins, given in world coordinates at the reference
    configuration, where they must be perpendicular.
    """

    kind = "universal"
    n_equations = 4

    @_tidy_messages
    def __init__(self, body_i: Body, body_j: Body, point, axis_i, axis_j, *,
                 name: str | None = None):
        super().__init__(body_i, body_j, name)
        self.point = check_vector(f"point` of joint '{self.name}' `", point)
        self.axis = _unit(f"axis_i` of joint '{self.name}' `", axis_i)
        self.axis_j = _unit(f"axis_j` of joint '{self.name}' `", axis_j)
        if abs(float(self.axis @ self.axis_j)) > 1e-9:
            raise InputError(
                f"`axis_i` and `axis_j` of joint '{self.name}' must be perpendicular at the "
                f"reference configuration, got a cosine of {float(self.axis @ self.axis_j):.3g}")


class JointDriver(Joint):
    """Prescribed motion of a revolute joint's angle or a prismatic joint's translation.

    For a :class:`Revolute` (or :class:`Cylindrical`) joint, its relative angle ``theta``,
    body j about ``axis`` relative to body i, zero at the reference configuration, follows
    ``motion(t)`` [rad]: one equation ``theta - motion(t) = 0`` (wrapped to (-pi, pi], so a
    crank may turn any number of times). For a :class:`Prismatic` joint the displacement
    of body j along ``axis`` from the reference configuration follows ``motion(t)`` [m]
    (a :class:`Driving` constraint along the joint's axis through its point).

    The multiplier of the row is the driving effort: ``SimulationResult.driving_effort(name)``
    gives the torque about the axis [N m] (or the force along it [N]) that the driver
    applies to body j.

    Parameters
    ----------
    joint : Revolute, Cylindrical or Prismatic
        The driven joint (already in, or added to, the model).
    motion : Motion, callable, float or str
        As for :class:`Driving`: a :class:`Signal`, a :class:`FunctionMotion` (give its
        derivatives for exact speeds: a constant speed ``w`` is
        ``FunctionMotion(lambda t: w * t, lambda t: w + 0 * t, lambda t: 0 * t)``), a
        callable, a constant or the name of an input.

    Notes
    -----
    The angle is ``atan2(n2_i . n1_j, n1_i . n1_j)`` with ``n1, n2`` the perpendiculars of
    the axis fixed in each body at the reference configuration; its Jacobian and quadratic
    velocity term follow from those of the two ``dot1`` primitives it combines (a third
    primitive, row type 2 of the kernel).
    """

    kind = "joint_driver"
    n_equations = 1

    @_tidy_messages
    def __init__(self, joint: Joint, motion, *, name: str | None = None):
        if not isinstance(joint, (Revolute, Cylindrical, Prismatic)):
            raise InputError(
                "`joint` of a JointDriver must be a Revolute, Cylindrical or Prismatic joint, "
                f"got {joint!r}")
        super().__init__(joint.body_i, joint.body_j, name or f"driver_{joint.name}")
        self.joint = joint
        self.mode = "translation" if isinstance(joint, Prismatic) else "angle"
        self.point = joint.point.copy()
        self.axis = joint.axis.copy()
        self.motion: Motion | str = as_motion(f"motion` of joint '{self.name}' `", motion)


# ---------------------------------------------------------------------------------------
# distance, gears, rack and pinion: one constraint row each (see _assembly's module notes)
# ---------------------------------------------------------------------------------------
class Distance(Joint):
    """Distance joint: ``point_i`` of body i and ``point_j`` of body j stay ``length`` apart
    (1 equation, ``|P_j - P_i| - length = 0``; a massless rigid rod with ball joints).

    The multiplier of the row is the rod's tension [N] (positive pulls the points
    together): ``SimulationResult.reaction`` gives the force ``-tension e`` on body j, with
    ``e`` the unit vector from ``P_i`` to ``P_j``, and no torque about ``P_j``.

    Parameters
    ----------
    body_i, body_j : Body
    point_i, point_j : array_like, shape (3,)
        The two points, world coordinates at the reference configuration [m]; they must
        not coincide (a zero distance is a :class:`Spherical` joint).
    length : float, optional
        [m], > 0; default the distance at the reference configuration (which must then
        satisfy it: the initial state is projected onto the constraint).

    Notes
    -----
    The row is ``phi = |d| - length``, ``d = P_j - P_i``, with the Jacobian of the unit
    vector ``e = d / |d|`` (row type 3 of the kernel): its multiplier is a force in
    newtons whatever the length, which the squared form ``(d.d - length^2) / 2`` would not
    give, and ``|d|`` stays far from zero for any admissible length.
    """

    kind = "distance"
    n_equations = 1

    @_tidy_messages
    def __init__(self, body_i: Body, point_i, body_j: Body, point_j, *,
                 length: float | None = None, name: str | None = None):
        super().__init__(body_i, body_j, name)
        self.point = check_vector(f"point_i` of joint '{self.name}' `", point_i)
        self.point_j = check_vector(f"point_j` of joint '{self.name}' `", point_j)
        l0 = float(np.linalg.norm(self.point_j - self.point))
        if l0 < 1e-9:
            raise InputError(
                f"joint '{self.name}': `point_i` and `point_j` coincide; a distance joint needs "
                "two distinct points (a zero distance is a Spherical joint)")
        if length is None:
            self.length = l0
        else:
            self.length = _positive_size("length", self.name, length, at_least=1e-9)


def _positive_size(key: str, joint: str, value, *, at_least: float = 0.0, why: str = "") -> float:
    """``value`` [m] as a float: a real number (a bool or a string is refused, which
    ``check_positive`` would take), finite, > 0 and >= ``at_least``; else an InputError naming
    ``key`` of joint ``joint`` (``why``: what the size is, in the message)."""
    x = float(value) if isinstance(value, (int, float, np.floating, np.integer)) and \
        not isinstance(value, bool) else float("nan")
    if not (np.isfinite(x) and x > 0 and x >= at_least):
        raise InputError(f"`{key}` of joint '{joint}' must be a finite number > 0 m{why}, got {value!r}")
    return x


def _grounded_revolute(what: str, name: str, joint) -> Body:
    """The body that ``joint`` (a revolute or cylindrical joint to the ground) turns."""
    if not isinstance(joint, (Revolute, Cylindrical)):
        raise InputError(f"`{what}` of joint '{name}' must be a Revolute or Cylindrical joint, "
                         f"got {joint!r}")
    return _grounded(what, name, joint)


def _grounded(what: str, name: str, joint) -> Body:
    ends = [b for b in (joint.body_i, joint.body_j) if not b.is_ground]
    if len(ends) != 1:
        # the row of a gear couples the two gears' bodies; a moving carrier would be a
        # third body in one row, which the kernel's two-body row blocks do not hold
        raise InputError(
            f"`{what}` of joint '{name}' must join its body to the ground, got joint "
            f"'{joint.name}' between '{joint.body_i.name}' and '{joint.body_j.name}': gears and "
            "racks on a moving carrier are not supported (the carrier would be a third body "
            "of the constraint row)")
    return ends[0]


class Gear(Joint):
    """A gear pair: the rotations of two revolute joints to the ground in the ratio of their
    teeth (1 equation). Spur (parallel axes), internal (ring) and bevel (intersecting
    axes) pairs are the same relation.

    With ``theta_a``, ``theta_b`` the rotations of the two gears about their joints' axes
    (right hand, zero at the reference configuration, world axes of the joints):
    ``teeth_a theta_a + teeth_b theta_b = 0`` for an external pair (they turn in opposite
    senses about parallel axes), ``teeth_a theta_a - teeth_b theta_b = 0`` for an
    ``internal`` one, so ``d(theta_b)/dt = -+ (teeth_a / teeth_b) d(theta_a)/dt``. For a
    bevel pair the sense follows the axes as given: flip one joint's axis (or set
    ``internal``) for the other one.

    The multiplier is the mesh torque: the constraint applies ``-lambda u_b`` to gear b and
    ``-lambda (+-teeth_a / teeth_b) u_a`` to gear a (world torques, ``u`` the joints' axes;
    ``reaction(name)`` gives gear b's). The mesh acts as this pair of torques: the tooth
    force at the pitch point, hence its share of the bearing loads, is not resolved (as a
    coupler of joint coordinates in Adams or Simpack); the motion is exact.

    Parameters
    ----------
    joint_a, joint_b : Revolute or Cylindrical
        The gears' joints, each between its gear and the ground (a moving carrier, as in a
        planetary set, is not supported).
    teeth_a, teeth_b : int
        Numbers of teeth, >= 1 (or any integers in the ratio of the pitch radii).
    internal : bool
        Whether the pair turns in the same sense about parallel axes (an internal gear).

    Notes
    -----
    Position level, from the bodies' orientations (no drift): each angle is
    ``atan2(n2 . b, n1 . b)`` of a vector ``b`` of the gear (perpendicular to its axis,
    ``n1`` at the reference configuration) in the ground's ``n1, n2`` (the
    :class:`JointDriver`'s angle with the ground as body i). Each ``atan2`` is known modulo
    ``2 pi`` only, but a full turn of either gear changes ``teeth_a theta_a +- teeth_b
    theta_b`` by a multiple of ``2 pi``: modulo ``2 pi`` it is a function of the bodies'
    orientations alone, and the row ``phi = wrap(teeth_a theta_a +- teeth_b theta_b) /
    teeth_b`` (wrapped to [-pi, pi)) holds for any number of turns with no stored turn
    count, as meshing teeth fix the pair's relative position modulo one tooth. A velocity-level relation of the
    rates would drift by the integrator's error; an integral of the angles would need state
    beyond the bodies' positions. The projection stays on the right branch while the error
    is below half a tooth, ``pi / teeth_b`` rad of gear b.
    """

    kind = "gear"
    n_equations = 1

    @_tidy_messages
    def __init__(self, joint_a: Joint, joint_b: Joint, teeth_a: int, teeth_b: int, *,
                 internal: bool = False, name: str | None = None):
        label = name or "gear"
        gear_a = _grounded_revolute("joint_a", label, joint_a)
        gear_b = _grounded_revolute("joint_b", label, joint_b)
        super().__init__(gear_a, gear_b, name or f"gear_{joint_a.name}_{joint_b.name}")
        for what, n in (("teeth_a", teeth_a), ("teeth_b", teeth_b)):
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
                raise InputError(f"`{what}` of joint '{self.name}' must be an integer >= 1 "
                                 f"(a number of teeth), got {n!r}")
        self.joint_a, self.joint_b = joint_a, joint_b
        self.teeth_a, self.teeth_b = int(teeth_a), int(teeth_b)
        self.internal = bool(internal)
        self.point = joint_a.point.copy()
        self.axis = joint_a.axis.copy()

    @property
    def ratio(self) -> float:
        """``d(theta_b)/dt / d(theta_a)/dt``: ``-teeth_a / teeth_b`` (external) or
        ``+teeth_a / teeth_b`` (internal)."""
        return (1.0 if self.internal else -1.0) * self.teeth_a / self.teeth_b


class RackPinion(Joint):
    """Rack and pinion: a prismatic joint's translation follows a revolute joint's rotation,
    ``x = radius * theta`` (1 equation).

    ``theta`` is the pinion's rotation about its joint's axis (right hand), ``x`` the
    rack's displacement along its prismatic joint's axis, both zero at the reference
    configuration; flip either axis for the other sense. The multiplier is the mesh force
    along the rack: the constraint applies ``lambda u_rack`` to the rack [N] and
    ``-lambda radius u_pinion`` to the pinion [N m] (``reaction(name)`` gives the rack's
    force). As for :class:`Gear`, the tooth force's bearing loads are not resolved.

    Parameters
    ----------
    pinion : Revolute or Cylindrical
        The pinion's joint to the ground.
    rack : Prismatic
        The rack's joint to the ground.
    radius : float
        Pitch radius of the pinion [m], > 0.

    Notes
    -----
    Position level, from the bodies' positions: ``phi = radius wrap(theta - x / radius)``
    (wrapped to [-pi, pi)) in metres of rack travel. ``theta`` from ``atan2`` is known
    modulo ``2 pi`` only, and one turn of the pinion is ``2 pi radius`` of rack travel, so
    the wrapped row holds for any travel with no stored turn count and no drift.
    """

    kind = "rack_pinion"
    n_equations = 1

    @_tidy_messages
    def __init__(self, pinion: Joint, rack: Joint, radius: float, *, name: str | None = None):
        label = name or "rack_pinion"
        body_p = _grounded_revolute("pinion", label, pinion)
        if not isinstance(rack, Prismatic):
            raise InputError(f"`rack` of joint '{label}' must be a Prismatic joint, got {rack!r}")
        body_r = _grounded("rack", label, rack)
        super().__init__(body_p, body_r, name or f"rack_{pinion.name}_{rack.name}")
        self.pinion, self.rack = pinion, rack
        self.radius = _positive_size("radius", self.name, radius, why=" (the pinion's pitch radius)")
        self.point = pinion.point.copy()
        self.axis = pinion.axis.copy()


# ---------------------------------------------------------------------------------------
# compiled force laws and loads
# ---------------------------------------------------------------------------------------
class AppliedLoad(ForceElement):
    """A force and a torque on one body, constant or scaled by a function of time.

    ``F(t) = scale(t) force`` applied at ``point`` and ``T(t) = scale(t) torque``, in world
    axes (``follower=False``) or in the body's axes (``follower=True``: they turn with the
    body). Compiled (``method="rk4-numba"`` keeps its speed); for a load that depends on
    the motion in another way use :class:`Actuator` (a Python callable: numpy path, slow).

    Parameters
    ----------
    body : Body
    point : array_like, shape (3,)
        Point of application, world coordinates at the reference configuration [m].
    force, torque : array_like, shape (3,)
        [N] and [N m]; zero by default.
    scale : Motion, callable, float or str, optional
        A :class:`Signal` (a tabulated history, per sample if it has rows), a
        :class:`FunctionMotion`, a callable ``f(t)``, a number or the name of an input;
        1 by default.
    follower : bool
        Whether ``force`` and ``torque`` are body-fixed vectors (given at the reference
        configuration).
    """

    kind = "load"

    @_tidy_messages
    def __init__(self, body: Body, point, *, force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0),
                 scale=1.0, follower: bool = False, name: str | None = None):
        if not isinstance(body, Body):
            raise InputError(f"`body` of an applied load must be a Body, got {body!r}")
        self.body_i = body
        self.body_j = body
        self.name = name or f"load_{body.name}"
        self.point = check_vector(f"point` of element '{self.name}' `", point)
        self.force = check_vector(f"force` of element '{self.name}' `", force)
        self.torque = check_vector(f"torque` of element '{self.name}' `", torque)
        self.scale: Motion | str = as_motion(f"scale` of element '{self.name}' `", scale)
        self.follower = bool(follower)


class NonlinearSpringDamper(ForceElement):
    """Point-to-point element with force laws given as data (compiled).

    The tension (positive pulls the points together) is ``spring(l - rest_length) +
    damper(dl/dt)``, each law a :class:`~robustmbs.multibody.Polynomial` (progressive
    spring), a :class:`~robustmbs.multibody.Tabulated` curve (measured damper
    force-velocity or spring force-deflection, monotone cubic), a
    :class:`~robustmbs.multibody.BumpStop` (one-sided) or a number (linear). Several
    spring laws add (``spring=[main, bump_stop, rebound_stop]``). The stored energy is the
    integral of the spring laws; the damper's power is ``-damper(dl/dt) dl/dt``.

    Parameters
    ----------
    spring, damper : Law, float, or list of them, optional
    rest_length : float, optional
        [m]; default the distance at the reference configuration.
    """

    kind = "nonlinear_spring_damper"

    @_tidy_messages
    def __init__(self, body_i: Body, point_i, body_j: Body, point_j, *, spring=None,
                 damper=None, rest_length: float | None = None, name: str | None = None):
        super().__init__(body_i, body_j, name)
        self.point_i = check_vector(f"point_i` of element '{self.name}' `", point_i)
        self.point_j = check_vector(f"point_j` of element '{self.name}' `", point_j)
        l0 = float(np.linalg.norm(self.point_j - self.point_i))
        if l0 < 1e-9:
            raise InputError(
                f"element '{self.name}': `point_i` and `point_j` coincide; a point-to-point "
                "element needs a non-zero length")
        self.rest_length = l0 if rest_length is None else check_nonnegative(
            f"rest_length` of element '{self.name}' `", rest_length, "m")
        self.springs = _laws(f"spring` of element '{self.name}' `", spring)
        self.dampers = _laws(f"damper` of element '{self.name}' `", damper)


class TorsionalSpringDamper(ForceElement):
    """Torsional spring-damper about the axis of a revolute (or cylindrical) joint.

    The torque on body j about the joint's axis is ``-(spring(theta - rest_angle) +
    damper(dtheta/dt))`` and the opposite one acts on body i, with ``theta`` the joint's
    relative angle (zero at the reference configuration, in (-pi, pi]: a spring wound more
    than half a turn would jump; keep ``|theta - rest_angle| < pi``).

    Parameters
    ----------
    joint : Revolute or Cylindrical
    spring, damper : Law, float, or list of them, optional
        [N m/rad ...], [N m s/rad ...].
    rest_angle : float
        [rad].
    """

    kind = "torsional_spring_damper"

    @_tidy_messages
    def __init__(self, joint: Joint, *, spring=None, damper=None, rest_angle: float = 0.0,
                 name: str | None = None):
        if not isinstance(joint, (Revolute, Cylindrical)):
            raise InputError(
                "`joint` of a TorsionalSpringDamper must be a Revolute or Cylindrical joint, "
                f"got {joint!r}")
        super().__init__(joint.body_i, joint.body_j, name or f"torsion_{joint.name}")
        self.joint = joint
        self.axis = joint.axis.copy()
        self.rest_angle = float(rest_angle)
        if not np.isfinite(self.rest_angle):
            raise InputError(f"`rest_angle` of element '{self.name}' must be finite, got "
                             f"{rest_angle!r}")
        self.springs = _laws(f"spring` of element '{self.name}' `", spring)
        self.dampers = _laws(f"damper` of element '{self.name}' `", damper)


def _laws(name: str, value) -> list[Law]:
    if value is None:
        return []
    items = value if isinstance(value, (list, tuple)) else [value]
    return [as_law(name, v) for v in items]
