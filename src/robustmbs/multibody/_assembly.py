"""The compiled, array-based form of a model, evaluated for a batch of parameter sets.

Layout
------
Bodies are ordered dynamic (mass > 0) first, then massless ("kinematic") ones; index
``n_bodies`` is the ground. Every joint is decomposed into two constraint primitives:

* ``dot1``: ``a_i . b_j = 0`` (a vector of body i stays perpendicular to one of body j);
* ``dot2``: ``a_i . (P_j - P_i) = f(t)`` (a point of body j stays at a given distance from a
  point of body i along a vector of body i; ``f = 0`` except for driving constraints).

(Nikravesh 1988, ch. 11; Haug 1989, ch. 9: every lower-pair joint is a set of these.)
A spherical joint is three ``dot2`` along the axes of body i; a revolute joint adds two
``dot1``; a prismatic joint is three ``dot1`` and two ``dot2``; a fixed joint three of each;
a driving constraint one ``dot2`` with ``f(t)``. A cylindrical joint is two ``dot1`` and two
``dot2``, a universal joint three ``dot2`` and one ``dot1``, a planar joint two ``dot1`` and
one ``dot2``, point-on-line two ``dot2``, point-on-plane one. A third primitive, the angle
row of a revolute joint's :class:`JointDriver`, ``atan2(c_i . b_j, a_i . b_j) = f(t)``, is
stored among the ``dot1`` rows (``_Prims.angle``; its error wrapped to [-pi, pi)).

Three more rows, one per joint: a :class:`Distance` joint's ``|P_j - P_i| = length``
among the ``dot2`` rows (``_Prims.dist``); a :class:`Gear`'s
``wrap(m (ratio theta_a + theta_b)) / m = 0`` and a :class:`RackPinion`'s
``radius wrap(theta - x / radius) = 0`` among the ``dot1`` rows (``_Prims.gear``,
``_Prims.rack``), each ``theta`` the angle primitive with the ground as body i, their
extra vectors in ``_Prims.x`` (see :func:`_ground_angle`). Their two bodies are the two
gears, or the pinion and the rack.

Equations of motion (the paper's Eq. 1, Newton-Euler form)
----------------------------------------------------------
Per dynamic body, with world centre-of-mass position ``r``, Euler parameters ``p``, world
velocity ``v`` and body-frame angular velocity ``w'``, the mass matrix is
``blockdiag(m I3, J')``, constant in the body frame, and the Coriolis (gyroscopic) term is
``k = (0, w' x J' w')``. With the velocity-level constraint Jacobian ``C`` (rows of
``phi_u`` mapped to ``(v, w')``) and ``gamma = -dC/dt (v, w') - d(phi_t)/dt``:

    [ M  C^T ] [ a      ]   [ Q - k ]
    [ C  0   ] [ lambda ] = [ gamma ]

solved by the Schur complement on the block-diagonal ``M``:
``(C M^-1 C^T) lambda = C M^-1 (Q - k) - gamma``, ``a = M^-1 (Q - k - C^T lambda)``.

Massless bodies must be fully positioned by joints to the ground (six independent
equations); their motion is then a function of time alone, solved from the constraints
(position by Newton, velocity and acceleration by 6x6 solves) before the dynamics, and forces
acting on them are carried by the reactions of those joints. This eliminates them exactly.

Redundant but consistent equations (a rank-deficient ``C``, e.g. a planar loop of 3D
revolute joints, or Bricard's linkage) are found at assembly by a rank-revealing QR of ``C``
at the reference configuration; the dependent rows are dropped (their multipliers are
reported as indeterminate), which leaves the motion unique.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.csgraph

from robustmbs.errors import InputError, ModelError, ProblemCollector
from robustmbs.multibody._elements import (
    Actuator,
    AppliedLoad,
    BushingSpringDamper,
    CartesianSpringDamper,
    Cylindrical,
    Distance,
    Driving,
    Fixed,
    Gear,
    JointDriver,
    NonlinearSpringDamper,
    Planar,
    PointOnLine,
    PointOnPlane,
    PointToPointActuator,
    Prismatic,
    RackPinion,
    Revolute,
    Spherical,
    SpringDamper,
    TorsionalSpringDamper,
    Universal,
    _tidy_messages,
    inertia_problems,
)
from robustmbs.multibody._friction import FrictionSolver, JointFriction, friction_problems
from robustmbs.multibody._rotations import (
    cross,
    quat_from_matrix,
    quat_multiply,
    quat_to_matrix,
    quat_to_rotvec,
    rotvec_to_quat,
)
from robustmbs.multibody._signals import as_motion

__all__ = ["Assembly", "BoundModel", "Parameters", "State"]

#: Models with this many independent constraint rows or more get their rows in a banded
#: order (:meth:`Assembly._banded_order`). Measured (benchmarks/bench_engine.py, part 3):
#: a 50-link chain's 250 rows factorise in 0.07 ms, in 0.58 ms in the joints' order and
#: 3.4 ms by the dense loops; 1000 rows in 0.8, 41 and 235 ms. Below, the joints' order
#: (and every result bit for bit) is kept: there the factorisation is a few us.
BANDED_ROWS = 64


def _perpendiculars(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``u`` (..., 3) to a right-handed orthonormal basis."""
    e = np.zeros_like(u)
    k = np.argmin(np.abs(u), axis=-1)
    np.put_along_axis(e, k[..., None], 1.0, axis=-1)
    n1 = cross(u, e)
    n1 /= np.linalg.norm(n1, axis=-1, keepdims=True)
    n2 = cross(u, n1)
    return n1, n2


def _pick(f: np.ndarray, drv: np.ndarray) -> np.ndarray:
    """Driver values per row, (..., n_drivers) -> (..., n_rows); rows without a driver get 0."""
    pad = np.concatenate([f, np.zeros((*f.shape[:-1], 1))], axis=-1)
    return pad[..., drv]  # drv = -1 selects the zero pad


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", a, b)


def _wrap(x: np.ndarray) -> np.ndarray:
    """``x`` wrapped to [-pi, pi)."""
    return np.remainder(x + np.pi, 2 * np.pi) - np.pi


def _ground_angle(a: np.ndarray, c: np.ndarray, b: np.ndarray, W: np.ndarray):
    """Angle of a body about a ground-fixed axis: ``theta = atan2(c . b, a . b)``.

    ``a``, ``c``: the ground's perpendiculars ``n1, n2`` of the axis (world); ``b``: the
    body's vector (world now, ``n1`` at the reference configuration); ``W``: the body's
    world angular velocity; all (..., 3). Returns ``theta`` in (-pi, pi], its quadratic
    velocity term (``d2 theta/dt2 = k . dW/dt + quad``) and ``k`` (``dtheta/dt = k . W``):
    the angle row of ``_row_coefficients`` with a body i at rest.
    """
    x, y = _dot(a, b), _dot(c, b)
    rho2 = x * x + y * y
    wb = cross(W, b)
    xd, yd = _dot(a, wb), _dot(c, wb)
    wwb = cross(W, wb)
    qx, qy = _dot(a, wwb), _dot(c, wwb)
    k = (x[..., None] * cross(b, c) - y[..., None] * cross(b, a)) / rho2[..., None]
    quad = (x * qy - y * qx) / rho2 - 2 * (x * xd + y * yd) * (x * yd - y * xd) / (rho2 * rho2)
    return np.arctan2(y, x), quad, k


def _mv(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", R, x)


def _mtv(R: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("...ji,...j->...i", R, x)


@dataclass
class Parameters:
    """Per-sample physical parameters of an assembled model; batch axis first.

    Arrays are in the assembly's body order (see ``Assembly.body_names``), joint order
    (``Assembly.joint_names``) and per-kind element order (``Assembly.element_names[kind]``).
    Use the ``set_*`` methods, which take names and broadcast values over samples.

    Attributes
    ----------
    mass : ndarray, shape (n_samples, n_bodies)  [kg]
    inertia : ndarray, shape (n_samples, n_bodies, 3, 3)  [kg m^2], about the centre of mass
    com_offset : ndarray, shape (n_samples, n_bodies, 3)  [m], shift of the centre of mass
        from its nominal position, body frame (moves the initial configuration: U0 of Eq. 4)
    joint_point, joint_axis : ndarray, shape (n_samples, n_joints, 3)  world, reference config
    spring : dict of ndarray
        ``stiffness``, ``damping``, ``rest_length``, shape (n_samples, n_spring)
    cartesian : dict of ndarray
        ``stiffness``, ``damping``, shape (n_samples, n_cartesian, 3)
    bushing : dict of ndarray
        ``stiffness``, ``damping``, shape (n_samples, n_bushing, 6, 6)
    friction : dict of ndarray
        ``mu``, shape (n_samples, n_friction): Coulomb coefficients of JointFriction elements
    """

    assembly: Assembly
    mass: np.ndarray
    inertia: np.ndarray
    com_offset: np.ndarray
    joint_point: np.ndarray
    joint_axis: np.ndarray
    spring: dict[str, np.ndarray]
    cartesian: dict[str, np.ndarray]
    bushing: dict[str, np.ndarray]
    friction: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return self.mass.shape[0]

    def copy(self) -> Parameters:
        return Parameters(
            self.assembly, self.mass.copy(), self.inertia.copy(), self.com_offset.copy(),
            self.joint_point.copy(), self.joint_axis.copy(),
            {k: v.copy() for k, v in self.spring.items()},
            {k: v.copy() for k, v in self.cartesian.items()},
            {k: v.copy() for k, v in self.bushing.items()},
            {k: v.copy() for k, v in self.friction.items()},
        )

    def _bcast(self, name: str, value, shape: tuple[int, ...]) -> np.ndarray:
        a = np.asarray(value, dtype=float)
        S = self.n_samples
        try:
            return np.broadcast_to(a, (S, *shape)).copy()
        except ValueError:
            raise InputError(
                f"`{name}` must broadcast to shape {(S, *shape)} (n_samples first), got shape {a.shape}"
            ) from None

    @_tidy_messages
    def set_body(self, name: str, *, mass=None, inertia=None, com_offset=None) -> None:
        """Set a body's mass (n_samples,), inertia (n_samples, 3, 3), com_offset (n_samples, 3)."""
        k = self.assembly.body_index(name)
        if k >= self.assembly.n_dynamic and (mass is not None or inertia is not None):
            raise InputError(f"body '{name}' is massless: its mass and inertia cannot be set")
        if mass is not None:
            self.mass[:, k] = self._bcast(f"mass` of body '{name}' `", mass, ())
        if inertia is not None:
            self.inertia[:, k] = self._bcast(f"inertia` of body '{name}' `", inertia, (3, 3))
        if com_offset is not None:
            self.com_offset[:, k] = self._bcast(f"com_offset` of body '{name}' `", com_offset, (3,))

    @_tidy_messages
    def set_joint(self, name: str, *, point=None, axis=None) -> None:
        """Set a joint's point and axis per sample (world, reference configuration)."""
        k = self.assembly.joint_index(name)
        if point is not None:
            self.joint_point[:, k] = self._bcast(f"point` of joint '{name}' `", point, (3,))
        if axis is not None:
            a = self._bcast(f"axis` of joint '{name}' `", axis, (3,))
            n = np.linalg.norm(a, axis=-1)
            if np.any(n < 1e-12):
                raise InputError(f"`axis` of joint '{name}' must be non-zero for every sample")
            self.joint_axis[:, k] = a / n[:, None]

    @_tidy_messages
    def set_element(self, name: str, **values) -> None:
        """Set a force element's constitutive parameters per sample (stiffness, damping, ...)."""
        kind, k = self.assembly.element_index(name)
        table = {"spring": self.spring, "cartesian": self.cartesian, "bushing": self.bushing,
                 "friction": self.friction}.get(kind)
        if table is None:
            raise InputError(f"element '{name}' ({kind}) has no per-sample parameters")
        for key, val in values.items():
            if key not in table:
                raise InputError(
                    f"element '{name}' has no parameter {key!r}; expected one of {sorted(table)}"
                )
            shape = table[key].shape[2:]
            table[key][:, k] = self._bcast(f"{key}` of element '{name}' `", val, shape)

    def validate(self) -> None:
        """Raise one InputError listing every non-physical value (per sample)."""
        asm = self.assembly
        pc = ProblemCollector()
        nd = asm.n_dynamic
        for k in range(nd):
            m = self.mass[:, k]
            bad = np.flatnonzero(~np.isfinite(m) | (m <= 0))
            if bad.size:
                pc.add(f"`mass` of body '{asm.body_names[k]}' must be > 0 kg, got {float(m[bad[0]])!r} "
                       f"(sample {bad[0]})")
            # vectorised over samples (a Monte Carlo batch may hold thousands); the first
            # few offenders are then described in full by inertia_problems
            J = self.inertia[:, k]
            finite = np.all(np.isfinite(J), axis=(-2, -1))
            Jc = np.where(finite[:, None, None], J, np.eye(3))
            Js = 0.5 * (Jc + np.swapaxes(Jc, -1, -2))
            scale = np.maximum(np.max(np.abs(Jc), axis=(-2, -1)), 1e-300)
            ev = np.linalg.eigvalsh(Js)
            bad = (~finite | (np.max(np.abs(Jc - Js), axis=(-2, -1)) > 5e-7 * scale)
                   | (ev[:, 0] <= 0) | (ev[:, 2] > ev[:, 0] + ev[:, 1] + 1e-9 * scale))
            idx = np.flatnonzero(bad)
            for s in idx[:3]:
                pc.extend(inertia_problems(f"body '{asm.body_names[k]}' (sample {s})", J[s]))
            if idx.size > 3:
                pc.add(f"`inertia` of body '{asm.body_names[k]}' is not physically realisable in "
                       f"{idx.size - 3} more samples")
        for table, kind in ((self.spring, "spring"), (self.cartesian, "cartesian"),
                            (self.bushing, "bushing")):
            names = asm.element_names[kind]
            for key, unit in (("stiffness", "N/m"), ("damping", "N s/m"), ("rest_length", "m")):
                arr = table.get(key)
                if arr is None or not arr.size:
                    continue
                flat = arr.reshape(*arr.shape[:2], -1)
                bad = ~np.all(np.isfinite(flat), axis=-1)
                if kind == "bushing":
                    A = np.where(bad[..., None, None], 0.0, arr)
                    ev = np.linalg.eigvalsh(0.5 * (A + np.swapaxes(A, -1, -2)))
                    bad |= ev[..., 0] < -1e-9 * np.maximum(1.0, ev[..., -1])
                    what = "finite and positive semidefinite"
                else:
                    bad |= np.any(flat < 0, axis=-1)
                    what = f"finite and >= 0 {unit}"
                for s, e in np.argwhere(bad)[:3]:
                    pc.add(f"`{key}` of element '{names[e]}' must be {what}, got "
                           f"{np.array2string(arr[s, e], precision=6)} (sample {s})")
        mu = self.friction.get("mu")
        if mu is not None and mu.size:
            for s, e in np.argwhere(~np.isfinite(mu) | (mu < 0))[:3]:
                pc.add(f"`mu` of friction element '{asm.element_names['friction'][e]}' must be "
                       f"finite and >= 0, got {float(mu[s, e])!r} (sample {s})")
        pc.raise_if_any()


@dataclass
class State:
    """Dynamic state of a batch: shapes (n_samples, n_dynamic, k)."""

    r: np.ndarray  # (S, nd, 3) world centre-of-mass positions [m]
    p: np.ndarray  # (S, nd, 4) Euler parameters
    v: np.ndarray  # (S, nd, 3) world velocities [m/s]
    w: np.ndarray  # (S, nd, 3) body-frame angular velocities [rad/s]

    def copy(self) -> State:
        return State(self.r.copy(), self.p.copy(), self.v.copy(), self.w.copy())


@dataclass
class Kinematics:
    """Motion of the massless (kinematic) bodies, world frame; leading shape (..., n_k)."""

    r: np.ndarray
    R: np.ndarray
    v: np.ndarray
    W: np.ndarray
    a: np.ndarray
    alpha: np.ndarray

    def at(self, k) -> Kinematics:
        return Kinematics(self.r[k], self.R[k], self.v[k], self.W[k], self.a[k], self.alpha[k])


@dataclass
class _Prims:
    """Constraint primitive tables (static topology + per-sample local vectors)."""

    bi: np.ndarray
    bj: np.ndarray
    joint: np.ndarray  # joint index of each row
    driver: np.ndarray  # driver index or -1
    # local vectors, shape (S, n, 3)
    a: np.ndarray
    b: np.ndarray  # dot1 only
    si: np.ndarray  # dot2 only
    sj: np.ndarray  # dot2 only
    # angle rows among the dot1 rows (JointDriver of a revolute joint): the second vector
    # of body i (n2; ``a`` is n1, ``b`` body j's n1) and the mask of those rows
    c: np.ndarray | None = None
    angle: np.ndarray | None = None
    # distance rows among the dot2 rows (length in a[..., 0]); gear and rack-and-pinion rows
    # among the dot1 rows, with their extra vectors and scalars in x (S, n, 11): gear
    # (a, c, b) = (n1_a, n2_a world, b_a on body i), x = (n1_b, n2_b world, b_b on body j,
    # ratio, m); rack (a, c, b) = the pinion's, x = (u_rack world, radius, x0, 0 ...)
    dist: np.ndarray | None = None
    gear: np.ndarray | None = None
    rack: np.ndarray | None = None
    x: np.ndarray | None = None


class Assembly:
    """Compiled topology of a :class:`Model`; see the module notes for the formulation.

    Use :meth:`parameters` for the nominal per-sample parameters and :meth:`bind` to get a
    :class:`BoundModel`, which evaluates the equations of motion for a batch.
    """

    def __init__(self, model):
        self.model = model
        pc = ProblemCollector(ModelError)
        dyn = [b for b in model.bodies if not b.massless]
        kin = [b for b in model.bodies if b.massless]
        self.bodies = dyn + kin
        self.n_dynamic = len(dyn)
        self.n_kinematic = len(kin)
        self.n_bodies = len(self.bodies)
        self.body_names = [b.name for b in self.bodies]
        self._bidx = {id(b): k for k, b in enumerate(self.bodies)}
        self._bidx[id(model.ground)] = self.n_bodies
        self.gravity = model.gravity.copy()
        self.joint_names = [j.name for j in model.joints]
        self.joints = list(model.joints)
        # force elements by kind
        self.springs = [f for f in model.forces if isinstance(f, SpringDamper)]
        self.cartesians = [f for f in model.forces if isinstance(f, CartesianSpringDamper)]
        self.bushings = [f for f in model.forces if isinstance(f, BushingSpringDamper)]
        self.actuators = [f for f in model.forces if isinstance(f, Actuator)]
        self.p2p = [f for f in model.forces if isinstance(f, PointToPointActuator)]
        self.frictions = [f for f in model.forces if isinstance(f, JointFriction)]
        self.loads = [f for f in model.forces if isinstance(f, AppliedLoad)]
        self.nonlinear = [f for f in model.forces if isinstance(f, NonlinearSpringDamper)]
        self.torsions = [f for f in model.forces if isinstance(f, TorsionalSpringDamper)]
        self.element_names = {
            "spring": [f.name for f in self.springs],
            "cartesian": [f.name for f in self.cartesians],
            "bushing": [f.name for f in self.bushings],
            "actuator": [f.name for f in self.actuators],
            "p2p_actuator": [f.name for f in self.p2p],
            "friction": [f.name for f in self.frictions],
            "load": [f.name for f in self.loads],
            "nonlinear": [f.name for f in self.nonlinear],
            "torsion": [f.name for f in self.torsions],
        }
        # drivers (their values are columns 0 .. n_drivers - 1 of BoundModel.drive; the
        # time functions of applied loads follow them)
        self.drivers = [j for j in self.joints if isinstance(j, (Driving, JointDriver))]
        self.driver_names = [j.name for j in self.drivers]
        self.input_names = sorted(
            {j.motion for j in self.drivers if isinstance(j.motion, str)}
            | {f.scale for f in self.loads if isinstance(f.scale, str)})
        # reference configuration
        nb = self.n_bodies
        self.ref_r = np.zeros((nb + 1, 3))
        self.ref_R = np.tile(np.eye(3), (nb + 1, 1, 1))
        for k, b in enumerate(self.bodies):
            self.ref_r[k] = b.position
            self.ref_R[k] = b.orientation
        self._build_rows()
        self._check_structure(pc)
        pc.extend(friction_problems(self))
        pc.raise_if_any()

    # -- indices ------------------------------------------------------------------------
    def body_index(self, name: str) -> int:
        for k, n in enumerate(self.body_names):
            if n == name:
                return k
        if name == "ground":
            return self.n_bodies
        raise InputError(f"no body named {name!r}; bodies: {self.body_names}")

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise InputError(f"no joint named {name!r}; joints: {self.joint_names}") from None

    def element_index(self, name: str) -> tuple[str, int]:
        for kind, names in self.element_names.items():
            if name in names:
                return kind, names.index(name)
        raise InputError(f"no force element named {name!r}")

    def _bi(self, body) -> int:
        return self._bidx[id(body)]

    # -- rows ---------------------------------------------------------------------------
    def _build_rows(self) -> None:
        """Static topology of the primitive rows of every joint."""
        d1 = {"bi": [], "bj": [], "joint": [], "spec": [], "driver": []}
        d2 = {"bi": [], "bj": [], "joint": [], "spec": [], "driver": []}
        for jk, j in enumerate(self.joints):
            bi, bj = self._bi(j.body_i), self._bi(j.body_j)

            def add1(spec, drv=-1, jk=jk, bi=bi, bj=bj):
                d1["bi"].append(bi), d1["bj"].append(bj), d1["joint"].append(jk)
                d1["spec"].append(spec), d1["driver"].append(drv)

            def add2(spec, drv=-1, jk=jk, bi=bi, bj=bj):
                d2["bi"].append(bi), d2["bj"].append(bj), d2["joint"].append(jk)
                d2["spec"].append(spec), d2["driver"].append(drv)

            if isinstance(j, (Spherical, Revolute, Fixed, Universal)):
                for e in ("ex", "ey", "ez"):
                    add2(e)
            if isinstance(j, (Revolute, Cylindrical)):
                add1(("n1", "u")), add1(("n2", "u"))
            if isinstance(j, (Cylindrical, PointOnLine)):
                add2("n1"), add2("n2")
            if isinstance(j, Universal):
                add1(("u", "w"))
            if isinstance(j, Planar):
                add1(("u", "n1")), add1(("u", "n2"))
            if isinstance(j, (Planar, PointOnPlane)):
                add2("u")
            if isinstance(j, JointDriver):
                if j.mode == "angle":
                    add1(("angle", "angle"), self.drivers.index(j))
                else:
                    add2("u", self.drivers.index(j))
            if isinstance(j, Fixed):
                add1(("ex", "ey")), add1(("ey", "ez")), add1(("ez", "ex"))
            if isinstance(j, Prismatic):
                add1(("n1", "u")), add1(("n2", "u")), add1(("n1", "n2"))
                add2("n1"), add2("n2")
            if isinstance(j, Driving):
                add2("u", self.drivers.index(j))
            if isinstance(j, Distance):
                add2("dist")
            if isinstance(j, (Gear, RackPinion)):
                for jj in (j.joint_a, j.joint_b) if isinstance(j, Gear) else (j.pinion, j.rack):
                    if not any(jj is x for x in self.joints):
                        raise ModelError(
                            f"joint '{jj.name}' of {j.kind} '{j.name}' is not in the model: "
                            "add it first")
                add1((j.kind, j.kind))
        self._d1 = {k: (np.asarray(v, dtype=np.int64) if k != "spec" else v) for k, v in d1.items()}
        self._d2 = {k: (np.asarray(v, dtype=np.int64) if k != "spec" else v) for k, v in d2.items()}
        self.n_dot1 = len(d1["bi"])
        self.n_dot2 = len(d2["bi"])
        self.n_rows = self.n_dot1 + self.n_dot2
        # row r < n_dot1 is a dot1 row; r >= n_dot1 is dot2 row r - n_dot1
        self.row_bi = np.concatenate([self._d1["bi"], self._d2["bi"]]).astype(np.int64)
        self.row_bj = np.concatenate([self._d1["bj"], self._d2["bj"]]).astype(np.int64)
        self.row_joint = np.concatenate([self._d1["joint"], self._d2["joint"]]).astype(np.int64)
        self.row_driver = np.concatenate([self._d1["driver"], self._d2["driver"]]).astype(np.int64)
        self.row_angle = np.array([sp[0] == "angle" for sp in d1["spec"]]
                                  + [False] * self.n_dot2, dtype=bool)
        self.row_gear = np.array([sp[0] == "gear" for sp in d1["spec"]]
                                 + [False] * self.n_dot2, dtype=bool)
        self.row_rack = np.array([sp[0] == "rack_pinion" for sp in d1["spec"]]
                                 + [False] * self.n_dot2, dtype=bool)
        self.row_dist = np.array([False] * self.n_dot1 + [sp == "dist" for sp in d2["spec"]],
                                 dtype=bool)
        nd, nb = self.n_dynamic, self.n_bodies
        is_dyn = lambda b: b < nd  # noqa: E731
        self.dyn_rows_all = np.array(
            [r for r in range(self.n_rows) if is_dyn(self.row_bi[r]) or is_dyn(self.row_bj[r])],
            dtype=np.int64,
        )
        self.kin_rows_all = np.array(
            [r for r in range(self.n_rows)
             if not (is_dyn(self.row_bi[r]) or is_dyn(self.row_bj[r]))],
            dtype=np.int64,
        )
        _ = nb

    # -- structure checks ---------------------------------------------------------------
    def _check_structure(self, pc: ProblemCollector) -> None:
        nd, nk, nb = self.n_dynamic, self.n_kinematic, self.n_bodies
        params = self.parameters(1)
        prims = self._bind_prims(params)
        r = self.ref_r[None]
        R = self.ref_R[None]
        zeros = np.zeros_like(r)
        vals = self._row_coefficients(prims, r, R, zeros, zeros)
        # kinematic rows: each must join one massless body to the ground
        self.kin_rows = np.zeros((nk, 6), dtype=np.int64)
        for k in range(nk):
            b = nd + k
            name = self.body_names[b]
            rows = [rr for rr in self.kin_rows_all if b in (self.row_bi[rr], self.row_bj[rr])]
            if any(self.row_angle[rr] for rr in rows):
                pc.add(f"massless body '{name}' is driven by a JointDriver of a revolute joint: "
                       "angle drivers act on bodies with mass only (give it mass and inertia)")
                continue
            if any(self.row_gear[rr] or self.row_rack[rr] for rr in rows):
                pc.add(f"massless body '{name}' is a gear, pinion or rack: these couple bodies "
                       "with mass only (give it mass and inertia)")
                continue
            other = {int(self.row_bi[rr]) if self.row_bj[rr] == b else int(self.row_bj[rr]) for rr in rows}
            if other - {nb}:
                pc.add(
                    f"massless body '{name}' is jointed to another massless body "
                    f"{[self.body_names[o] for o in other - {nb}]}: massless bodies must be "
                    "positioned by joints to the ground alone"
                )
                continue
            Ck = np.array([self._side_block(vals, rr, b)[0] for rr in rows]) if rows else np.zeros((0, 6))
            rank = np.linalg.matrix_rank(Ck, tol=1e-9) if rows else 0
            if rank < 6:
                pc.add(
                    f"massless body '{name}' is not fully positioned by its joints to the ground: "
                    f"its {len(rows)} constraint equations fix {rank} of its 6 coordinates. Give it "
                    "mass and inertia, or add joints (e.g. a prismatic joint and a driving "
                    "constraint along its axis)"
                )
                continue
            _, _, piv = scipy.linalg.qr(Ck.T, pivoting=True)
            sel = sorted(piv[:6])
            self.kin_rows[k] = [rows[s] for s in sel]
            self._check_drivers_independent(pc, Ck, np.asarray(sel), np.sort(piv[6:]),
                                            np.asarray(rows))
        if pc:
            return
        # dynamic rows: drop dependent ones (redundant but consistent constraints)
        Cd = self._dyn_matrix(vals, self.dyn_rows_all)[0]
        self.redundant_rows = np.zeros(0, dtype=np.int64)
        if Cd.shape[0]:
            _, Rq, piv = scipy.linalg.qr(Cd.T, pivoting=True, mode="economic")
            diag = np.abs(np.diag(Rq))
            tol = max(Cd.shape) * np.finfo(float).eps * 1e3 * (diag[0] if diag.size else 1.0)
            rank = int(np.sum(diag > tol))
            keep = np.sort(piv[:rank])
            drop = np.sort(piv[rank:])
            self.redundant_rows = self.dyn_rows_all[drop]
            self.dyn_rows = self.dyn_rows_all[keep]
            self._check_drivers_independent(pc, Cd, keep, drop, self.dyn_rows_all)
            if rank > 6 * nd:
                pc.add("more independent constraint equations than coordinates")
        else:
            self.dyn_rows = self.dyn_rows_all
        self.dyn_rows = self._banded_order(self.dyn_rows)
        self.n_dof = 6 * nd - len(self.dyn_rows)
        self.indeterminate = sorted({self.joint_names[self.row_joint[r]] for r in self.redundant_rows})

    def _banded_order(self, rows: np.ndarray) -> np.ndarray:
        """``rows`` in a banded order (reverse Cuthill-McKee on rows sharing a body) when
        there are at least :data:`BANDED_ROWS` of them and it narrows the envelope of
        ``C M^-1 C^T``; else as they are.

        The compiled kernel's Cholesky skips the zeros left of each row's first entry
        (``_kernel._cholesky``), so a narrow envelope makes it O(n b^2): a chain's rows in
        the joints' order are not banded (the ``dot1`` rows of every joint come before the
        ``dot2`` ones). Smaller models keep their order, and so their results bit for bit.
        The order is that of the multipliers (``SimulationResult.multipliers``); every
        reader finds a row through ``rows``.
        """
        n = len(rows)
        if n < BANDED_ROWS:
            return rows
        nd = self.n_dynamic
        ends = np.concatenate([self.row_bi[rows], self.row_bj[rows]])
        at = np.concatenate([np.arange(n), np.arange(n)])
        on = ends < nd
        inc = scipy.sparse.csr_matrix((np.ones(int(on.sum())), (at[on], ends[on])),
                                      shape=(n, max(nd, 1)))
        share = (inc @ inc.T).tocsr()
        perm = scipy.sparse.csgraph.reverse_cuthill_mckee(share, symmetric_mode=True)

        coo = share.tocoo()

        def envelope(order):
            # sum over the rows, at their new places, of the distance to their first entry
            pos = np.empty(n, dtype=np.int64)
            pos[order] = np.arange(n)
            first = np.arange(n)
            np.minimum.at(first, pos[coo.row], pos[coo.col])
            return int(np.sum(np.arange(n) - first))

        if envelope(perm) < envelope(np.arange(n)):
            return rows[np.asarray(perm, dtype=np.int64)]
        return rows

    def _is_driver_row(self, row: int) -> bool:
        return bool(self.row_driver[row] >= 0)

    def _check_drivers_independent(self, pc, C, keep, drop, rows) -> None:
        """Report every dependency among constraint rows that involves a driving constraint.

        Which row of a dependent set the pivoted QR drops is arbitrary: it may keep the
        driver and drop a joint row, so checking the dropped rows alone misses half the
        conflicts. Each dropped row is written as a combination of the kept ones; a driven
        motion in that combination cannot follow its own law of time.
        """
        if not any(self._is_driver_row(int(x)) for x in rows):
            # nothing to report, and each least-squares fit below is O(n^3): a 200-body
            # ladder's 150 dependent rows took minutes at assembly
            return
        seen = set()
        for d in drop:
            c = np.linalg.lstsq(C[keep].T, C[d], rcond=None)[0]
            big = np.abs(c) > 1e-8 * max(1.0, float(np.max(np.abs(c), initial=0.0)))
            involved = [int(rows[d])] + [int(rows[k]) for k in np.asarray(keep)[big]]
            drivers = sorted({self.joint_names[self.row_joint[x]] for x in involved
                              if self._is_driver_row(x)})
            if not drivers:
                continue
            joints = sorted({self.joint_names[self.row_joint[x]] for x in involved} - set(drivers))
            key = (tuple(drivers), tuple(joints))
            if key in seen:
                continue
            seen.add(key)
            others = f" with joint(s) {joints}" if joints else " with each other"
            pc.add(
                f"driving constraint(s) {drivers} cannot be satisfied together{others}: their "
                "equations are dependent (the joints already fix or forbid the driven motion); "
                "remove the driving constraint or free that motion"
            )

    # -- parameters ---------------------------------------------------------------------
    def parameters(self, n_samples: int = 1) -> Parameters:
        """The nominal parameters, repeated for ``n_samples`` samples."""
        if not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
            raise InputError(f"`n_samples` must be an integer >= 1, got {n_samples!r}")
        S = int(n_samples)
        nb = self.n_bodies

        def rep(x):
            x = np.asarray(x, dtype=float)
            return np.broadcast_to(x, (S, *x.shape)).copy()

        mass = rep([b.mass for b in self.bodies])
        inertia = rep(np.array([b.inertia for b in self.bodies]).reshape(nb, 3, 3))
        com = np.zeros((S, nb, 3))
        jp = rep(np.array([j.point for j in self.joints]).reshape(-1, 3))
        ja = rep(np.array([getattr(j, "axis", np.array([0.0, 0.0, 1.0])) for j in self.joints]).reshape(-1, 3))
        spring = {
            "stiffness": rep([f.stiffness for f in self.springs]),
            "damping": rep([f.damping for f in self.springs]),
            "rest_length": rep([f.rest_length for f in self.springs]),
        }
        cart = {
            "stiffness": rep(np.array([f.stiffness for f in self.cartesians]).reshape(-1, 3)),
            "damping": rep(np.array([f.damping for f in self.cartesians]).reshape(-1, 3)),
        }
        bush = {
            "stiffness": rep(np.array([f.stiffness for f in self.bushings]).reshape(-1, 6, 6)),
            "damping": rep(np.array([f.damping for f in self.bushings]).reshape(-1, 6, 6)),
        }
        friction = {"mu": rep([f.mu for f in self.frictions])}
        return Parameters(self, mass, inertia, com, jp, ja, spring, cart, bush, friction)

    # -- binding ------------------------------------------------------------------------
    def _local_point(self, params: Parameters, b: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Body-frame vector from the (shifted) centre of mass of bodies ``b`` to world points P."""
        S = params.n_samples
        com = np.concatenate([params.com_offset, np.zeros((S, 1, 3))], axis=1)
        Rb = self.ref_R[b]
        return _mtv(Rb, P - self.ref_r[b]) - com[:, b]

    def _vec(self, spec: str, R_ref: np.ndarray, u: np.ndarray) -> np.ndarray:
        """World vector at the reference configuration for a row's spec."""
        if spec in ("ex", "ey", "ez"):
            e = np.zeros_like(u)
            e[..., "xyz".index(spec[1])] = 1.0
            return e
        if spec == "u":
            return u
        n1, n2 = _perpendiculars(u)
        return n1 if spec == "n1" else n2

    def _bind_prims(self, params: Parameters) -> tuple[_Prims, _Prims]:
        S = params.n_samples
        ju = params.joint_axis
        jp = params.joint_point

        def build1():
            n = self.n_dot1
            a = np.zeros((S, n, 3))
            b = np.zeros((S, n, 3))
            c = np.zeros((S, n, 3))
            for k, (sa, sb) in enumerate(self._d1["spec"]):
                jk = self._d1["joint"][k]
                u = ju[:, jk]
                if sa == "angle":
                    # theta = atan2(n2_i . n1_j, n1_i . n1_j): a = n1 on i, b = n1 on j, c = n2 on i
                    a[:, k], c[:, k] = _perpendiculars(u)
                    b[:, k] = a[:, k]
                    continue
                a[:, k] = self._vec(sa, None, u)
                if sb == "w":  # the second pin of a universal joint (nominal)
                    b[:, k] = self.joints[jk].axis_j
                else:
                    b[:, k] = self._vec(sb, None, u)
            bi, bj = self._d1["bi"], self._d1["bj"]
            a = _mtv(self.ref_R[bi], a)
            b = _mtv(self.ref_R[bj], b)
            c = _mtv(self.ref_R[bi], c)
            z = np.zeros((S, n, 3))
            gear, rack = self.row_gear[:n].copy(), self.row_rack[:n].copy()
            x = np.zeros((S, n, 11)) if np.any(gear | rack) else None
            for k in np.flatnonzero(gear | rack):
                self._bind_coupler(params, k, a, b, c, x)
            return _Prims(bi, bj, self._d1["joint"], self._d1["driver"], a, b, z, z, c,
                          self.row_angle[:n].copy(), gear=gear, rack=rack, x=x)

        def build2():
            n = self.n_dot2
            a = np.zeros((S, n, 3))
            P = np.zeros((S, n, 3))
            for k, sa in enumerate(self._d2["spec"]):
                jk = self._d2["joint"][k]
                u = ju[:, jk]
                if sa in ("ex", "ey", "ez"):
                    # axes of body i at the reference configuration
                    a[:, k] = self.ref_R[self._d2["bi"][k]][:, "xyz".index(sa[1])]
                else:
                    a[:, k] = self._vec(sa, None, u)
                P[:, k] = jp[:, jk]
            bi, bj = self._d2["bi"], self._d2["bj"]
            al = _mtv(self.ref_R[bi], a)
            dist = self.row_dist[self.n_dot1:].copy()
            si = self._local_point(params, bi, P)
            sj = self._local_point(params, bj, P)
            for k in np.flatnonzero(dist):
                # a distance row: the joint's point (per sample) on body i, its point_j on
                # body j, the length a scalar kept in a[..., 0]
                jn = self.joints[self._d2["joint"][k]]
                P2 = np.broadcast_to(jn.point_j, (S, 1, 3))
                sj[:, k] = self._local_point(params, self._d2["bj"][k:k + 1], P2)[:, 0]
                al[:, k] = 0.0
                al[:, k, 0] = jn.length
            z = np.zeros((S, n, 3))
            return _Prims(bi, bj, self._d2["joint"], self._d2["driver"], al, z, si, sj,
                          dist=dist)

        return build1(), build2()

    def _bind_coupler(self, params: Parameters, k: int, a, b, c, x) -> None:
        """Vectors of gear or rack-and-pinion row ``k`` (dot1 table) in place; see _Prims.

        Each angle is that of the gear's body about its joint's (per-sample) axis, from the
        ground's ``n1, n2`` and the body's vector that is ``n1`` at the reference
        configuration (:func:`_ground_angle`)."""
        el = self.joints[self._d1["joint"][k]]
        ju = params.joint_axis

        def angle_vectors(joint, body):
            n1, n2 = _perpendiculars(ju[:, self.joint_index(joint.name)])
            return n1, n2, _mtv(self.ref_R[self._bi(body)], n1)

        if isinstance(el, Gear):
            a[:, k], c[:, k], b[:, k] = angle_vectors(el.joint_a, el.body_i)
            n1, n2, bb = angle_vectors(el.joint_b, el.body_j)
            x[:, k, 0:3], x[:, k, 3:6], x[:, k, 6:9] = n1, n2, bb
            # teeth_a theta_a + s teeth_b theta_b = 0 (mod 2 pi): ratio = s teeth_a / teeth_b
            # multiplies theta_a and m = teeth_b scales the wrap (s = -1: internal)
            s = -1.0 if el.internal else 1.0
            x[:, k, 9] = s * el.teeth_a / el.teeth_b
            x[:, k, 10] = el.teeth_b
            return
        a[:, k], c[:, k], b[:, k] = angle_vectors(el.pinion, el.body_i)
        u = ju[:, self.joint_index(el.rack.name)]
        # the rack's travel is that of its centre of mass along the axis (it does not
        # rotate), from its per-sample reference position (a random centre of mass moves it)
        br = self._bi(el.body_j)
        com = self.ref_r[br] + _mv(self.ref_R[br], params.com_offset[:, br])
        x[:, k, 0:3] = u
        x[:, k, 3] = el.radius
        x[:, k, 4] = _dot(u, com)

    def bind(self, params: Parameters | None = None, *, inputs=None, validate: bool = True) -> BoundModel:
        """Bind per-sample parameters (and named inputs) for evaluation."""
        if params is None:
            params = self.parameters(1)
        if params.assembly is not self:
            raise InputError("`params` were made for another assembly")
        if validate:
            params.validate()
        return BoundModel(self, params, inputs or {})

    # -- row evaluation (shared by the bound model and the structure check) -------------
    def _row_coefficients(self, prims, r, R, v, W):
        """Per-row coefficients, for both sides: translational (.., n, 3), world angular (.., n, 3).

        r, R, v, W are full body arrays with ground appended: shapes (..., nb+1, k).
        Returns dict with phi (..., nr), cti, cwi, ctj, cwj (..., nr, 3), quad (..., nr)
        (the quadratic velocity terms; gamma = -quad + ddf).
        """
        p1, p2 = prims
        out = {}
        # dot1
        Ri, Rj = R[..., p1.bi, :, :], R[..., p1.bj, :, :]
        a = _mv(Ri, p1.a)
        b = _mv(Rj, p1.b)
        Wi, Wj = W[..., p1.bi, :], W[..., p1.bj, :]
        axb = cross(a, b)
        wa = cross(Wi, a)
        wb = cross(Wj, b)
        phi1 = _dot(a, b)
        quad1 = _dot(cross(Wi, wa), b) + 2 * _dot(wa, wb) + _dot(a, cross(Wj, wb))
        cw1 = axb
        if p1.angle is not None and np.any(p1.angle):
            # angle rows: theta = atan2(y, x), x = a.b, y = c.b; dtheta = (x dy - y dx)/rho^2,
            # its Jacobian and quadratic term from those of the two dot1 products
            ang = p1.angle
            aa, bb = a[..., ang, :], b[..., ang, :]
            cc = _mv(Ri[..., ang, :, :], p1.c[:, ang])
            Wia, Wja = Wi[..., ang, :], Wj[..., ang, :]
            x, y = _dot(aa, bb), _dot(cc, bb)
            rho2 = x * x + y * y
            axb_a, cxb = cross(aa, bb), cross(cc, bb)
            dW = Wia - Wja
            xd, yd = _dot(axb_a, dW), _dot(cxb, dW)
            qx = quad1[..., ang]
            wc, wb_ = cross(Wia, cc), cross(Wja, bb)
            qy = _dot(cross(Wia, wc), bb) + 2 * _dot(wc, wb_) + _dot(cc, cross(Wja, wb_))
            g = (x[..., None] * cxb - y[..., None] * axb_a) / rho2[..., None]
            phi1 = phi1.copy()
            quad1 = quad1.copy()
            cw1 = axb.copy()
            phi1[..., ang] = np.arctan2(y, x)
            quad1[..., ang] = ((x * qy - y * qx) / rho2
                               - 2 * (x * xd + y * yd) * (x * yd - y * xd) / (rho2 * rho2))
            cw1[..., ang, :] = g
        z1 = np.zeros_like(axb)
        ct1j = z1
        cw1j = -cw1
        if p1.x is not None:
            # gear and rack-and-pinion rows (see _Prims): angles about ground-fixed axes
            phi1, quad1, cw1, cw1j, ct1j = (phi1.copy(), quad1.copy(), cw1.copy(), cw1j.copy(),
                                            z1.copy())
            x = p1.x
            for mask, is_gear in ((p1.gear, True), (p1.rack, False)):
                if not np.any(mask):
                    continue
                xm = x[:, mask]
                th_a, q_a, k_a = _ground_angle(p1.a[:, mask], p1.c[:, mask],
                                               _mv(Ri[..., mask, :, :], p1.b[:, mask]),
                                               Wi[..., mask, :])
                if is_gear:
                    th_b, q_b, k_b = _ground_angle(xm[..., 0:3], xm[..., 3:6],
                                                   _mv(Rj[..., mask, :, :], xm[..., 6:9]),
                                                   Wj[..., mask, :])
                    ratio, m = xm[..., 9], xm[..., 10]
                    phi1[..., mask] = _wrap(m * (ratio * th_a + th_b)) / m
                    quad1[..., mask] = ratio * q_a + q_b
                    cw1[..., mask, :] = ratio[..., None] * k_a
                    cw1j[..., mask, :] = k_b
                else:
                    u, rad, x0 = xm[..., 0:3], xm[..., 3], xm[..., 4]
                    travel = _dot(u, r[..., p1.bj[mask], :]) - x0
                    phi1[..., mask] = rad * _wrap(th_a - travel / rad)
                    quad1[..., mask] = rad * q_a
                    cw1[..., mask, :] = rad[..., None] * k_a
                    cw1j[..., mask, :] = 0.0
                    ct1j[..., mask, :] = -u
        # dot2
        bi, bj = p2.bi, p2.bj
        Ri, Rj = R[..., bi, :, :], R[..., bj, :, :]
        a2 = _mv(Ri, p2.a)
        swi = _mv(Ri, p2.si)
        swj = _mv(Rj, p2.sj)
        ri, rj = r[..., bi, :], r[..., bj, :]
        Wi, Wj = W[..., bi, :], W[..., bj, :]
        Pi, Pj = ri + swi, rj + swj
        d = Pj - Pi
        vPi = v[..., bi, :] + cross(Wi, swi)
        vPj = v[..., bj, :] + cross(Wj, swj)
        dd = vPj - vPi
        wa2 = cross(Wi, a2)
        phi2 = _dot(a2, d)
        quad2 = (
            _dot(cross(Wi, wa2), d)
            + 2 * _dot(wa2, dd)
            + _dot(a2, cross(Wj, cross(Wj, swj)) - cross(Wi, cross(Wi, swi)))
        )
        ct2i, ct2j = -a2, a2
        cw2i, cw2j = cross(a2, Pj - ri), cross(swj, a2)
        if p2.dist is not None and np.any(p2.dist):
            # distance rows: phi = |d| - length, the Jacobian of the unit vector e = d/|d|
            dm = p2.dist
            phi2, quad2 = phi2.copy(), quad2.copy()
            ct2i, ct2j, cw2i, cw2j = ct2i.copy(), ct2j.copy(), cw2i.copy(), cw2j.copy()
            dk, ddk = d[..., dm, :], dd[..., dm, :]
            ln = np.linalg.norm(dk, axis=-1)
            e = dk / ln[..., None]
            swi_k, swj_k = swi[..., dm, :], swj[..., dm, :]
            Wik, Wjk = Wi[..., dm, :], Wj[..., dm, :]
            acc_q = cross(Wjk, cross(Wjk, swj_k)) - cross(Wik, cross(Wik, swi_k))
            rate = _dot(e, ddk)
            phi2[..., dm] = ln - p2.a[:, dm, 0]
            quad2[..., dm] = (_dot(ddk, ddk) - rate * rate) / ln + _dot(e, acc_q)
            ct2i[..., dm, :], ct2j[..., dm, :] = -e, e
            cw2i[..., dm, :], cw2j[..., dm, :] = cross(e, swi_k), cross(swj_k, e)
        out["phi"] = np.concatenate([phi1, phi2], axis=-1)
        out["quad"] = np.concatenate([quad1, quad2], axis=-1)
        out["cti"] = np.concatenate([z1, ct2i], axis=-2)
        out["ctj"] = np.concatenate([ct1j, ct2j], axis=-2)
        out["cwi"] = np.concatenate([cw1, cw2i], axis=-2)
        out["cwj"] = np.concatenate([cw1j, cw2j], axis=-2)
        return out

    def _side_block(self, vals, row, body):
        """(6,) world-velocity coefficients of ``row`` for ``body``; batch index 0."""
        if self.row_bi[row] == body:
            return np.concatenate([vals["cti"][0, row], vals["cwi"][0, row]]), "i"
        return np.concatenate([vals["ctj"][0, row], vals["cwj"][0, row]]), "j"

    def _dyn_matrix(self, vals, rows, R=None):
        """Velocity Jacobian of ``rows`` w.r.t. dynamic (v, w') of shape (..., n_rows, 6 nd).

        With R given (..., nb+1, 3, 3), angular columns are body-frame; else world-frame.
        """
        nd = self.n_dynamic
        lead = vals["phi"].shape[:-1]
        C = np.zeros((*lead, len(rows), 6 * nd))
        for side in ("i", "j"):
            bodies = (self.row_bi if side == "i" else self.row_bj)[rows]
            ct = vals["ct" + side][..., rows, :]
            cw = vals["cw" + side][..., rows, :]
            if R is not None:
                cw = _mtv(R[..., bodies, :, :], cw)
            m = bodies < nd
            if not np.any(m):
                continue
            rr = np.flatnonzero(m)
            cols = 6 * bodies[m][:, None] + np.arange(6)[None, :]
            C[..., rr[:, None], cols] = np.concatenate([ct[..., m, :], cw[..., m, :]], axis=-1)
        return C


class BoundModel:
    """An assembly with per-sample parameters and inputs: evaluates Eq. (1) for a batch.

    Shapes use ``S = n_samples``, ``nd`` dynamic bodies, ``nk`` massless bodies.
    """

    def __init__(self, assembly: Assembly, params: Parameters, inputs: dict):
        self.asm = asm = assembly
        self.params = params
        S = self.n_samples = params.n_samples
        nd, nk, nb = asm.n_dynamic, asm.n_kinematic, asm.n_bodies
        self.nd, self.nk, self.nb = nd, nk, nb
        # inertial data of dynamic bodies
        self.m = params.mass[:, :nd].copy()
        self.J = params.inertia[:, :nd].copy()
        self.Jinv = np.linalg.inv(self.J) if nd else self.J
        self.prims = asm._bind_prims(params)
        # motions of drivers
        missing = [n for n in asm.input_names if n not in inputs]
        if missing:
            raise InputError(
                f"inputs {missing} are needed by driving constraints: pass inputs={{name: Signal}}"
            )
        unknown = sorted(set(inputs) - set(asm.input_names))
        if unknown:
            raise InputError(f"unknown inputs {unknown}; the model's inputs are {asm.input_names}")
        self.motions = []
        for j in asm.drivers:
            if isinstance(j.motion, str):
                # inputs may be given as a Signal, a callable or a constant, like a motion
                mo = as_motion(f"inputs['{j.motion}']", inputs[j.motion])
                if isinstance(mo, str):
                    raise InputError(
                        f"`inputs['{j.motion}']` must be a Signal, a FunctionMotion, a callable "
                        f"f(t) or a number, got the string {mo!r}"
                    )
            else:
                mo = j.motion
            ns = getattr(mo, "n_samples", None)
            if ns is not None and ns not in (1, S):
                raise InputError(
                    f"input of driving constraint '{j.name}' has {ns} sample rows, expected "
                    f"1 or n_samples = {S}"
                )
            self.motions.append(mo)
        # force element local vectors
        def lp(bodies, pts):
            b = np.array([asm._bi(x) for x in bodies], dtype=np.int64)
            P = np.broadcast_to(np.asarray(pts, dtype=float).reshape(-1, 3), (S, len(b), 3))
            return b, asm._local_point(params, b, P) if len(b) else np.zeros((S, 0, 3))

        sp = asm.springs
        self.sp_i, self.sp_si = lp([f.body_i for f in sp], [f.point_i for f in sp])
        self.sp_j, self.sp_sj = lp([f.body_j for f in sp], [f.point_j for f in sp])
        self.sp_k = params.spring["stiffness"]
        self.sp_c = params.spring["damping"]
        self.sp_l0 = params.spring["rest_length"]
        self.sp_laws = [(k, f.law) for k, f in enumerate(sp) if f.law is not None]
        # 1 for the linear spring-dampers, 0 for those with a callable law (energy bookkeeping)
        self._sp_linear = np.array([f.law is None for f in sp], dtype=float)
        ca = asm.cartesians
        self.ca_i, self.ca_si = lp([f.body_i for f in ca], [f.point_i for f in ca])
        self.ca_j, self.ca_sj = lp([f.body_j for f in ca], [f.point_j for f in ca])
        self.ca_f = np.array([asm._bi(f.frame) if f.frame is not None else nb for f in ca], dtype=np.int64)
        self.ca_k = params.cartesian["stiffness"]
        self.ca_c = params.cartesian["damping"]
        # reference relative displacement in frame axes (rest at the reference configuration)
        if len(ca):
            Pi = np.array([f.point_i for f in ca])
            Pj = np.array([f.point_j for f in ca])
            self.ca_d0 = _mtv(asm.ref_R[self.ca_f], Pj - Pi)
        else:
            self.ca_d0 = np.zeros((0, 3))
        bu = asm.bushings
        self.bu_i, self.bu_si = lp([f.body_i for f in bu], [f.point for f in bu])
        self.bu_j, self.bu_sj = lp([f.body_j for f in bu], [f.point for f in bu])
        self.bu_k = params.bushing["stiffness"]
        self.bu_c = params.bushing["damping"]
        if len(bu):
            self.bu_Rrel0 = np.einsum("nji,njk->nik", asm.ref_R[self.bu_i], asm.ref_R[self.bu_j])
        ac = asm.actuators
        self.ac_b, self.ac_s = lp([f.body_i for f in ac], [f.point for f in ac])
        pa = asm.p2p
        self.pa_i, self.pa_si = lp([f.body_i for f in pa], [f.point_i for f in pa])
        self.pa_j, self.pa_sj = lp([f.body_j for f in pa], [f.point_j for f in pa])
        # compiled force laws: loads, nonlinear point-to-point elements, torsional elements
        self.load_motions = []
        for f_ in asm.loads:
            mo = f_.scale
            if isinstance(mo, str):
                mo = as_motion(f"inputs['{mo}']", inputs[mo])
            self.load_motions.append(mo)
        ld = asm.loads
        self.ld_b, self.ld_s = lp([f.body_i for f in ld], [f.point for f in ld])
        self.ld_follow = np.array([f.follower for f in ld], dtype=bool)
        # body-fixed (follower) vectors are given at the reference configuration
        RL = asm.ref_R[self.ld_b] if len(ld) else np.zeros((0, 3, 3))
        F0 = np.array([f.force for f in ld]).reshape(-1, 3)
        T0 = np.array([f.torque for f in ld]).reshape(-1, 3)
        self.ld_F = np.where(self.ld_follow[:, None], _mtv(RL, F0), F0)
        self.ld_T = np.where(self.ld_follow[:, None], _mtv(RL, T0), T0)
        nl = asm.nonlinear
        self.nl_i, self.nl_si = lp([f.body_i for f in nl], [f.point_i for f in nl])
        self.nl_j, self.nl_sj = lp([f.body_j for f in nl], [f.point_j for f in nl])
        self.nl_l0 = np.array([f.rest_length for f in nl], dtype=float)
        to = asm.torsions
        self.to_i = np.array([asm._bi(f.body_i) for f in to], dtype=np.int64)
        self.to_j = np.array([asm._bi(f.body_j) for f in to], dtype=np.int64)
        self.to_a = np.zeros((S, len(to), 3))
        self.to_b = np.zeros((S, len(to), 3))
        self.to_c = np.zeros((S, len(to), 3))
        for k, f_ in enumerate(to):
            n1, n2 = _perpendiculars(params.joint_axis[:, asm.joint_index(f_.joint.name)])
            self.to_a[:, k] = _mtv(asm.ref_R[self.to_i[k]], n1)
            self.to_c[:, k] = _mtv(asm.ref_R[self.to_i[k]], n2)
            self.to_b[:, k] = _mtv(asm.ref_R[self.to_j[k]], n1)
        self.to_th0 = np.array([f.rest_angle for f in to], dtype=float)
        self.g = asm.gravity
        # dynamic rows
        self.rows = asm.dyn_rows
        self.n_rows = len(self.rows)
        self.rows_driver = self._row_drivers(self.rows)
        self.kin_rows = asm.kin_rows
        self.kin_rows_driver = (self._row_drivers(asm.kin_rows.reshape(-1)).reshape(nk, 6) if nk
                                else np.zeros((0, 6), dtype=np.int64))
        # Coulomb friction in joints: evaluated with the multipliers in accelerations()
        self.friction = FrictionSolver(self) if asm.frictions else None

    def _row_drivers(self, rows: np.ndarray) -> np.ndarray:
        return self.asm.row_driver[np.asarray(rows, dtype=np.int64)].copy()

    # -- inputs -------------------------------------------------------------------------
    def drive(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Driver values at times t (n_t,): f, df, ddf each of shape (n_t, S, n_drivers + n_loads).

        Columns ``0 .. n_drivers - 1`` are the driving constraints' motions, the following
        ones the time functions (``scale``) of the applied loads, in ``Assembly.loads``
        order (the compiled kernel reads them from the same table)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        motions = self.motions + self.load_motions
        S, nt, nm = self.n_samples, t.shape[0], len(motions)
        f = np.zeros((nt, S, nm))
        df = np.zeros((nt, S, nm))
        ddf = np.zeros((nt, S, nm))
        for k, mo in enumerate(motions):  # loop over drivers, vectorised over time
            a, b, c = mo.evaluate(t)
            f[:, :, k] = np.broadcast_to(np.asarray(a).reshape(nt, -1), (nt, S))
            df[:, :, k] = np.broadcast_to(np.asarray(b).reshape(nt, -1), (nt, S))
            ddf[:, :, k] = np.broadcast_to(np.asarray(c).reshape(nt, -1), (nt, S))
        return f, df, ddf

    # -- initial state ------------------------------------------------------------------
    def reference_state(self) -> State:
        """Reference configuration with the (per-sample) shifted centres of mass; initial
        velocities from the bodies' definitions (rigid-body velocity of the shifted CoM)."""
        asm, S, nd = self.asm, self.n_samples, self.nd
        R0 = asm.ref_R[:nd]
        off = _mv(R0, self.params.com_offset[:, :nd])
        r = asm.ref_r[:nd] + off
        p = np.broadcast_to(quat_from_matrix(R0), (S, nd, 4)).copy()
        v0 = np.array([b.velocity for b in asm.bodies[:nd]]).reshape(nd, 3)
        w0 = np.array([b.angular_velocity for b in asm.bodies[:nd]]).reshape(nd, 3)
        v = v0 + cross(w0, off)
        w = np.broadcast_to(_mtv(R0, w0), (S, nd, 3)).copy()
        return State(r, p, v, w)

    # -- kinematic bodies ---------------------------------------------------------------
    def kinematics(self, f, df, ddf, *, tol: float = 1e-12, max_iter: int = 25) -> Kinematics:
        """Motion of massless bodies for driver values of shape (..., S, n_drivers)."""
        asm = self.asm
        nd, nk, nb = self.nd, self.nk, self.nb
        lead = f.shape[:-1]
        if nk == 0:
            e = np.zeros((*lead, 0, 3))
            return Kinematics(e, np.zeros((*lead, 0, 3, 3)), e, e, e, e)
        rows = self.kin_rows.reshape(-1)
        drv = self.kin_rows_driver.reshape(-1)
        fr, dfr, ddfr = _pick(f, drv), _pick(df, drv), _pick(ddf, drv)
        r = np.broadcast_to(asm.ref_r[nd:nb], (*lead, nk, 3)).copy()
        p = np.broadcast_to(quat_from_matrix(asm.ref_R[nd:nb]), (*lead, nk, 4)).copy()
        side_i = asm.row_bi[rows] >= nd  # kinematic body on side i of the row
        side_i = side_i & (asm.row_bi[rows] < nb)

        def full(rk, Rk, vk, Wk):
            z = np.zeros((*lead, nd, 3))
            zR = np.broadcast_to(np.eye(3), (*lead, nd, 3, 3))
            g3 = np.zeros((*lead, 1, 3))
            gR = np.broadcast_to(np.eye(3), (*lead, 1, 3, 3))
            return (np.concatenate([z, rk, g3], -2), np.concatenate([zR, Rk, gR], -3),
                    np.concatenate([z, vk, g3], -2), np.concatenate([z, Wk, g3], -2))

        def coeff(vals):
            sel = lambda a, b: np.where(side_i[:, None], a[..., rows, :], b[..., rows, :])  # noqa: E731
            C = np.concatenate([sel(vals["cti"], vals["ctj"]), sel(vals["cwi"], vals["cwj"])], -1)
            return C.reshape(*lead, nk, 6, 6)

        zero = np.zeros((*lead, nk, 3))
        for _ in range(max_iter):
            Rk = quat_to_matrix(p)
            vals = asm._row_coefficients(self.prims, *full(r, Rk, zero, zero))
            res = (vals["phi"][..., rows] - fr).reshape(*lead, nk, 6)
            # converged bodies are left alone, so that a sample's motion does not depend on
            # the other samples of its batch
            active = np.max(np.abs(res), axis=-1) >= tol
            if not np.any(active):
                break
            dx = np.linalg.solve(coeff(vals), -res[..., None])[..., 0]
            r = np.where(active[..., None], r + dx[..., :3], r)
            pn = quat_multiply(rotvec_to_quat(dx[..., 3:]), p)
            p = np.where(active[..., None], pn / np.linalg.norm(pn, axis=-1, keepdims=True), p)
        else:
            raise ModelError("the positions of the massless bodies did not converge: check the "
                             "driving constraints' inputs for jumps or non-finite values")
        Rk = quat_to_matrix(p)
        vals = asm._row_coefficients(self.prims, *full(r, Rk, zero, zero))
        Ck = coeff(vals)
        vel = np.linalg.solve(Ck, dfr.reshape(*lead, nk, 6)[..., None])[..., 0]
        vk, Wk = vel[..., :3], vel[..., 3:]
        vals = asm._row_coefficients(self.prims, *full(r, Rk, vk, Wk))
        gam = (-vals["quad"][..., rows] + ddfr).reshape(*lead, nk, 6)
        acc = np.linalg.solve(Ck, gam[..., None])[..., 0]
        return Kinematics(r, Rk, vk, Wk, acc[..., :3], acc[..., 3:])

    # -- full body arrays ---------------------------------------------------------------
    def _full(self, st: State, kin: Kinematics):
        S = self.n_samples
        p = st.p / np.linalg.norm(st.p, axis=-1, keepdims=True)
        Rd = quat_to_matrix(p)
        Wd = _mv(Rd, st.w)
        g3 = np.zeros((S, 1, 3))
        gR = np.broadcast_to(np.eye(3), (S, 1, 3, 3))
        r = np.concatenate([st.r, kin.r, g3], axis=1)
        R = np.concatenate([Rd, kin.R, gR], axis=1)
        v = np.concatenate([st.v, kin.v, g3], axis=1)
        W = np.concatenate([Wd, kin.W, g3], axis=1)
        return r, R, v, W

    # -- forces -------------------------------------------------------------------------
    def forces(self, t: float, r, R, v, W):
        """World forces at the centres of mass and world torques about them, (S, nb+1, 3)."""
        S, nb, nd = self.n_samples, self.nb, self.nd
        F = np.zeros((S, nb + 1, 3))
        T = np.zeros((S, nb + 1, 3))
        F[:, :nd] += self.m[..., None] * self.g

        def point(b, s):
            sw = _mv(R[:, b], s)
            return r[:, b] + sw, v[:, b] + cross(W[:, b], sw), sw

        def apply(b, sw, f):
            np.add.at(F, (slice(None), b), f)
            np.add.at(T, (slice(None), b), cross(sw, f))

        if len(self.sp_i):
            Pi, vi, swi = point(self.sp_i, self.sp_si)
            Pj, vj, swj = point(self.sp_j, self.sp_sj)
            d = Pj - Pi
            ln = np.linalg.norm(d, axis=-1)
            e = d / np.maximum(ln, 1e-300)[..., None]
            rate = _dot(e, vj - vi)
            ten = self.sp_k * (ln - self.sp_l0) + self.sp_c * rate
            for k, law in self.sp_laws:
                ten[:, k] = np.asarray(law(ln[:, k] - self.sp_l0[:, k], rate[:, k]), dtype=float)
            fj = -ten[..., None] * e
            apply(self.sp_i, swi, -fj)
            apply(self.sp_j, swj, fj)
        if len(self.ca_i):
            Pi, vi, swi = point(self.ca_i, self.ca_si)
            Pj, vj, swj = point(self.ca_j, self.ca_sj)
            Rf = R[:, self.ca_f]
            dl = _mtv(Rf, Pj - Pi) - self.ca_d0
            dd = _mtv(Rf, vj - vi)
            fl = self.ca_k * dl + self.ca_c * dd
            fj = -_mv(Rf, fl)
            apply(self.ca_i, swi, -fj)
            apply(self.ca_j, swj, fj)
        if len(self.bu_i):
            Pi, vi, swi = point(self.bu_i, self.bu_si)
            Pj, vj, swj = point(self.bu_j, self.bu_sj)
            Ri, Rj = R[:, self.bu_i], R[:, self.bu_j]
            Rrel = np.einsum("snji,snjk->snik", Ri, Rj)
            dR = np.einsum("snij,nkj->snik", Rrel, self.bu_Rrel0)
            th = quat_to_rotvec(quat_from_matrix(dR))
            # the two frames coincide at ``point`` in the reference configuration
            e = np.concatenate([_mtv(Ri, Pj - Pi), th], -1)
            ed = np.concatenate([_mtv(Ri, vj - vi), _mtv(Ri, W[:, self.bu_j] - W[:, self.bu_i])], -1)
            wr = np.einsum("snij,snj->sni", self.bu_k, e) + np.einsum("snij,snj->sni", self.bu_c, ed)
            fj = -_mv(Ri, wr[..., :3])
            tj = -_mv(Ri, wr[..., 3:])
            apply(self.bu_i, swi, -fj)
            apply(self.bu_j, swj, fj)
            np.add.at(T, (slice(None), self.bu_i), -tj)
            np.add.at(T, (slice(None), self.bu_j), tj)
        for k, f in enumerate(self.asm.actuators):
            b = self.ac_b[k : k + 1]
            P, vP, sw = point(b, self.ac_s[:, k : k + 1])
            if f.force is not None:
                fv = np.broadcast_to(np.asarray(f.force(t, P[:, 0], vP[:, 0]), dtype=float), (S, 3))
                apply(b, sw, fv[:, None])
            if f.torque is not None:
                tv = np.broadcast_to(np.asarray(f.torque(t, P[:, 0], vP[:, 0]), dtype=float), (S, 3))
                np.add.at(T, (slice(None), b), tv[:, None])
        for k, f in enumerate(self.asm.p2p):
            Pi, vi, swi = point(self.pa_i[k : k + 1], self.pa_si[:, k : k + 1])
            Pj, vj, swj = point(self.pa_j[k : k + 1], self.pa_sj[:, k : k + 1])
            d = Pj - Pi
            ln = np.linalg.norm(d, axis=-1)
            e = d / ln[..., None]
            rate = _dot(e, vj - vi)
            ten = np.broadcast_to(np.asarray(f.force(t, ln[:, 0], rate[:, 0]), dtype=float), (S,))
            fj = -ten[:, None, None] * e
            apply(self.pa_i[k : k + 1], swi, -fj)
            apply(self.pa_j[k : k + 1], swj, fj)
        self._compiled_law_forces(t, r, R, v, W, apply, T)
        return F, T

    # -- the force elements the kernel also evaluates (its oracle) -------------------------
    def _load_scales(self, t: float) -> np.ndarray:
        """(S, n_loads) values of the loads' time functions at time t."""
        S = self.n_samples
        out = np.zeros((S, len(self.load_motions)))
        for k, mo in enumerate(self.load_motions):
            out[:, k] = np.broadcast_to(np.asarray(mo.evaluate(np.array([t]))[0]).reshape(-1), (S,))
        return out

    def _nonlinear_state(self, r, R, v, W):
        Pi = r[:, self.nl_i] + _mv(R[:, self.nl_i], self.nl_si)
        Pj = r[:, self.nl_j] + _mv(R[:, self.nl_j], self.nl_sj)
        swi = _mv(R[:, self.nl_i], self.nl_si)
        swj = _mv(R[:, self.nl_j], self.nl_sj)
        vi = v[:, self.nl_i] + cross(W[:, self.nl_i], swi)
        vj = v[:, self.nl_j] + cross(W[:, self.nl_j], swj)
        d = Pj - Pi
        ln = np.linalg.norm(d, axis=-1)
        e = d / np.maximum(ln, 1e-300)[..., None]
        return swi, swj, e, ln - self.nl_l0, _dot(e, vj - vi)

    def _torsion_state(self, R, W):
        """Angle (wrapped, minus the rest angle), its rate and the vector g with
        dtheta/dt = g . (W_i - W_j), each (S, n_torsion[, 3])."""
        a = _mv(R[:, self.to_i], self.to_a)
        c = _mv(R[:, self.to_i], self.to_c)
        b = _mv(R[:, self.to_j], self.to_b)
        x, y = _dot(a, b), _dot(c, b)
        g = (x[..., None] * cross(c, b) - y[..., None] * cross(a, b)) / (x * x + y * y)[..., None]
        th = np.remainder(np.arctan2(y, x) - self.to_th0 + np.pi, 2 * np.pi) - np.pi
        return th, _dot(g, W[:, self.to_i] - W[:, self.to_j]), g

    def _compiled_law_forces(self, t, r, R, v, W, apply, T):
        asm = self.asm
        if len(self.ld_b):
            sc = self._load_scales(t)
            Rb = R[:, self.ld_b]
            Fv = np.where(self.ld_follow[:, None], _mv(Rb, self.ld_F), self.ld_F) * sc[..., None]
            Tv = np.where(self.ld_follow[:, None], _mv(Rb, self.ld_T), self.ld_T) * sc[..., None]
            apply(self.ld_b, _mv(Rb, self.ld_s), Fv)
            np.add.at(T, (slice(None), self.ld_b), Tv)
        if len(self.nl_i):
            swi, swj, e, x, rate = self._nonlinear_state(r, R, v, W)
            ten = np.zeros_like(x)
            for k, f_ in enumerate(asm.nonlinear):
                for law in f_.springs:
                    ten[:, k] += law.value(x[:, k])
                for law in f_.dampers:
                    ten[:, k] += law.value(rate[:, k])
            fj = -ten[..., None] * e
            apply(self.nl_i, swi, -fj)
            apply(self.nl_j, swj, fj)
        if len(self.to_i):
            th, rate, g = self._torsion_state(R, W)
            tau = np.zeros_like(th)
            for k, f_ in enumerate(asm.torsions):
                for law in f_.springs:
                    tau[:, k] += law.value(th[:, k])
                for law in f_.dampers:
                    tau[:, k] += law.value(rate[:, k])
            tj = tau[..., None] * g  # -tau d(theta)/d(w_j), with d(theta)/d(w_j) = -g
            np.add.at(T, (slice(None), self.to_j), tj)
            np.add.at(T, (slice(None), self.to_i), -tj)

    # -- equations of motion --------------------------------------------------------------
    def constraint_terms(self, t_drive, r, R, v, W, kin: Kinematics):
        """Dynamic-row residual phi, Jacobian C (S, nr, 6nd) with body-frame angular columns,
        and gamma (S, nr) with the massless bodies' accelerations moved to the right side."""
        f, df, ddf = t_drive
        asm = self.asm
        vals = asm._row_coefficients(self.prims, r, R, v, W)
        rows = self.rows
        drv = self.rows_driver
        fr, dfr, ddfr = _pick(f, drv), _pick(df, drv), _pick(ddf, drv)
        phi = vals["phi"][..., rows] - fr
        ang = asm.row_angle[rows]
        if np.any(ang):  # an angle's error, wrapped: a driven crank turns any number of times
            phi[..., ang] = np.remainder(phi[..., ang] + np.pi, 2 * np.pi) - np.pi
        C = asm._dyn_matrix(vals, rows, R)
        gamma = -vals["quad"][..., rows] + ddfr
        # known accelerations of massless bodies on mixed rows
        nd, nb = self.nd, self.nb
        for side in ("i", "j"):
            bodies = (asm.row_bi if side == "i" else asm.row_bj)[rows]
            m = (bodies >= nd) & (bodies < nb)
            if np.any(m):
                kb = bodies[m] - nd
                gamma[..., m] -= _dot(vals["ct" + side][..., rows[m], :], kin.a[..., kb, :])
                gamma[..., m] -= _dot(vals["cw" + side][..., rows[m], :], kin.alpha[..., kb, :])
        return phi, C, gamma, dfr

    def _minv_ct(self, C):
        nd = self.nd
        S, nr = C.shape[0], C.shape[1]
        Cb = C.reshape(S, nr, nd, 6)
        out = np.empty_like(Cb)
        out[..., :3] = Cb[..., :3] / self.m[:, None, :, None]
        out[..., 3:] = np.einsum("sbij,srbj->srbi", self.Jinv, Cb[..., 3:])
        return out.reshape(S, nr, 6 * nd).transpose(0, 2, 1)

    def accelerations(self, t: float, st: State, kin: Kinematics, drive):
        """Accelerations (a (S, nd, 3) world, dw'/dt (S, nd, 3) body) and multipliers (S, nr)."""
        r, R, v, W = self._full(st, kin)
        F, T = self.forces(t, r, R, v, W)
        nd = self.nd
        Rd = R[:, :nd]
        Tb = _mtv(Rd, T[:, :nd])
        Jw = np.einsum("sbij,sbj->sbi", self.J, st.w)
        Qr = F[:, :nd]
        Qw = Tb - cross(st.w, Jw)
        a_free = np.concatenate([Qr / self.m[..., None], np.einsum("sbij,sbj->sbi", self.Jinv, Qw)], -1)
        a_free = a_free.reshape(self.n_samples, 6 * nd)
        if self.n_rows:
            _, C, gamma, _ = self.constraint_terms(drive, r, R, v, W, kin)
            MiCt = self._minv_ct(C)
            A = C @ MiCt
            rhs = np.einsum("srk,sk->sr", C, a_free) - gamma
            lam = np.linalg.solve(A, rhs[..., None])[..., 0]
            if self.friction is not None:
                # friction depends on the reactions: a fixed point (see _friction.JointFriction)
                a_free, lam = self.friction.solve(self, (r, R, v, W), C, A, a_free, lam)
            acc = a_free - np.einsum("skr,sr->sk", MiCt, lam)
        else:
            lam = np.zeros((self.n_samples, 0))
            acc = a_free
        acc = acc.reshape(self.n_samples, nd, 6)
        return acc[..., :3], acc[..., 3:], lam

    # -- projections ----------------------------------------------------------------------
    def project(self, st: State, kin: Kinematics, drive, *, tol: float = 1e-10,
                max_iter: int = 10, velocities: bool = True) -> tuple[State, np.ndarray, np.ndarray]:
        """Mass-weighted projection of positions and velocities onto the constraints.

        Returns the projected state and the residual norms (S,) of position and velocity
        constraints after projection.
        """
        st = st.copy()
        S, nd = self.n_samples, self.nd
        if not self.n_rows:
            z = np.zeros(S)
            return st, z, z
        for _ in range(max_iter):
            r, R, v, W = self._full(st, kin)
            phi, C, _, dfr = self.constraint_terms(drive, r, R, v, W, kin)
            # each sample iterates until its own residual is below tol, then is left alone:
            # its result must not depend on the other samples of its batch
            active = np.max(np.abs(phi), axis=-1) >= tol
            if not np.any(active):
                break
            MiCt = self._minv_ct(C)
            dx = -np.einsum("skr,sr->sk", MiCt, np.linalg.solve(C @ MiCt, phi[..., None])[..., 0])
            dx = dx.reshape(S, nd, 6)
            on = active[:, None, None]
            st.r = np.where(on, st.r + dx[..., :3], st.r)
            pn = quat_multiply(st.p, rotvec_to_quat(dx[..., 3:]))
            st.p = np.where(on, pn / np.linalg.norm(pn, axis=-1, keepdims=True), st.p)
        r, R, v, W = self._full(st, kin)
        phi, C, _, dfr = self.constraint_terms(drive, r, R, v, W, kin)
        # velocity rows: C x = df - (contribution of massless bodies' velocities)
        vals_full = self.asm._row_coefficients(self.prims, r, R, v, W)
        rhs_v = dfr - self._kin_velocity_terms(vals_full, kin)
        if velocities:
            x = np.concatenate([st.v, st.w], -1).reshape(S, 6 * nd)
            res = np.einsum("srk,sk->sr", C, x) - rhs_v
            MiCt = self._minv_ct(C)
            x = x - np.einsum("skr,sr->sk", MiCt, np.linalg.solve(C @ MiCt, res[..., None])[..., 0])
            x = x.reshape(S, nd, 6)
            st.v, st.w = x[..., :3].copy(), x[..., 3:].copy()
        x = np.concatenate([st.v, st.w], -1).reshape(S, 6 * nd)
        vres = np.max(np.abs(np.einsum("srk,sk->sr", C, x) - rhs_v), axis=-1)
        return st, np.max(np.abs(phi), axis=-1), vres

    def _kin_velocity_terms(self, vals, kin):
        asm, rows, nd, nb = self.asm, self.rows, self.nd, self.nb
        out = np.zeros((self.n_samples, len(rows)))
        for side in ("i", "j"):
            bodies = (asm.row_bi if side == "i" else asm.row_bj)[rows]
            m = (bodies >= nd) & (bodies < nb)
            if np.any(m):
                kb = bodies[m] - nd
                out[:, m] += _dot(vals["ct" + side][:, rows[m], :], kin.v[:, kb, :])
                out[:, m] += _dot(vals["cw" + side][:, rows[m], :], kin.W[:, kb, :])
        return out

    def constraint_residuals(self, st: State, kin: Kinematics, drive) -> tuple[np.ndarray, np.ndarray]:
        """Max-norm position and velocity constraint residuals per sample, (S,) each."""
        r, R, v, W = self._full(st, kin)
        phi, C, _, dfr = self.constraint_terms(drive, r, R, v, W, kin)
        vals = self.asm._row_coefficients(self.prims, r, R, v, W)
        x = np.concatenate([st.v, st.w], -1).reshape(self.n_samples, 6 * self.nd)
        vres = np.einsum("srk,sk->sr", C, x) - (dfr - self._kin_velocity_terms(vals, kin))
        return np.max(np.abs(phi), axis=-1, initial=0.0), np.max(np.abs(vres), axis=-1, initial=0.0)

    # -- energies -------------------------------------------------------------------------
    def energies(self, st: State, kin: Kinematics) -> dict[str, np.ndarray]:
        """Kinetic, gravitational and elastic energies [J], (S,) each, and their total.

        Elastic: every element that stores energy, linear point-to-point and Cartesian
        springs, bushings (``e^T K e / 2`` of the 6-vector deflection), the spring laws of
        nonlinear point-to-point and torsional elements (the exact integral of each law,
        :meth:`Law.potential`: piecewise for tables and bump stops). A spring-damper with a
        Python-callable ``law`` stores no energy here: its work is counted as input
        (:meth:`input_power`), since a callable's split into stored and dissipated energy
        is unknown.
        """
        r, R, _, _ = self._full(st, kin)
        kinetic = 0.5 * np.sum(self.m * _dot(st.v, st.v), -1) + 0.5 * np.sum(
            _dot(st.w, np.einsum("sbij,sbj->sbi", self.J, st.w)), -1
        )
        grav = -np.sum(self.m * _dot(st.r, self.g), -1)
        el = np.zeros(self.n_samples)
        if len(self.sp_i):
            Pi = r[:, self.sp_i] + _mv(R[:, self.sp_i], self.sp_si)
            Pj = r[:, self.sp_j] + _mv(R[:, self.sp_j], self.sp_sj)
            ln = np.linalg.norm(Pj - Pi, axis=-1)
            el += np.sum(0.5 * self.sp_k * (ln - self.sp_l0) ** 2 * self._sp_linear, -1)
        if len(self.ca_i):
            Pi = r[:, self.ca_i] + _mv(R[:, self.ca_i], self.ca_si)
            Pj = r[:, self.ca_j] + _mv(R[:, self.ca_j], self.ca_sj)
            dl = _mtv(R[:, self.ca_f], Pj - Pi) - self.ca_d0
            el += np.sum(0.5 * self.ca_k * dl * dl, axis=(-1, -2))
        if len(self.bu_i):
            e, _ = self._bushing_deflection(r, R, np.zeros_like(r), np.zeros_like(r))
            el += np.sum(0.5 * np.einsum("sni,snij,snj->sn", e, self.bu_k, e), -1)
        if len(self.nl_i):
            zeros = np.zeros_like(r)
            _, _, _, x, _ = self._nonlinear_state(r, R, zeros, zeros)
            for k, f_ in enumerate(self.asm.nonlinear):
                for law in f_.springs:
                    el += law.potential(x[:, k])
        if len(self.to_i):
            th, _, _ = self._torsion_state(R, np.zeros_like(r))
            for k, f_ in enumerate(self.asm.torsions):
                for law in f_.springs:
                    el += law.potential(th[:, k])
        return {"kinetic": kinetic, "gravitational": grav, "elastic": el,
                "total": kinetic + grav + el}

    def _bushing_deflection(self, r, R, v, W):
        """Bushing deflections e and rates (S, n_bushing, 6), as :meth:`forces` uses them."""
        Ri, Rj = R[:, self.bu_i], R[:, self.bu_j]
        swi, swj = _mv(Ri, self.bu_si), _mv(Rj, self.bu_sj)
        Pi, Pj = r[:, self.bu_i] + swi, r[:, self.bu_j] + swj
        vi = v[:, self.bu_i] + cross(W[:, self.bu_i], swi)
        vj = v[:, self.bu_j] + cross(W[:, self.bu_j], swj)
        Rrel = np.einsum("snji,snjk->snik", Ri, Rj)
        dR = np.einsum("snij,nkj->snik", Rrel, self.bu_Rrel0)
        th = quat_to_rotvec(quat_from_matrix(dR))
        e = np.concatenate([_mtv(Ri, Pj - Pi), th], -1)
        ed = np.concatenate([_mtv(Ri, vj - vi), _mtv(Ri, W[:, self.bu_j] - W[:, self.bu_i])], -1)
        return e, ed

    def dissipation(self, st: State, kin: Kinematics) -> np.ndarray:
        """Power dissipated by every damper [W], (S,): what the dampers take out of the
        mechanical energy (``d(total)/dt = -dissipation`` for a model whose other elements
        are conservative, with no driven or applied inputs).

        Linear point-to-point and Cartesian dampers, bushing damping (``ed^T C ed``), the
        damper laws of nonlinear and torsional elements (``F(rate) rate``); and the work of a
        Cartesian spring's rotating frame, ``(K delta) . (w_f' x e)`` (``e = R_f^T (P_j -
        P_i)``, ``w_f'`` the frame body's body-frame angular velocity), by which its forces'
        power differs from ``-d(K delta^2 / 2)/dt``: the frame's rotation adds no torque
        (:class:`~robustmbs.multibody.CartesianSpringDamper`), so such a spring is not
        conservative; the term is zero in a fixed frame and of either sign otherwise.
        (An anisotropic bushing is not conservative either; its like term is not counted.)
        """
        r, R, v, W = self._full(st, kin)
        out = np.zeros(self.n_samples)
        if len(self.sp_i):
            Pi, Pj = (r[:, b] + _mv(R[:, b], s) for b, s in ((self.sp_i, self.sp_si),
                                                              (self.sp_j, self.sp_sj)))
            vi = v[:, self.sp_i] + cross(W[:, self.sp_i], _mv(R[:, self.sp_i], self.sp_si))
            vj = v[:, self.sp_j] + cross(W[:, self.sp_j], _mv(R[:, self.sp_j], self.sp_sj))
            d = Pj - Pi
            rate = _dot(d / np.linalg.norm(d, axis=-1, keepdims=True), vj - vi)
            out += np.sum(self.sp_c * rate * rate * self._sp_linear, -1)
        if len(self.ca_i):
            vi = v[:, self.ca_i] + cross(W[:, self.ca_i], _mv(R[:, self.ca_i], self.ca_si))
            vj = v[:, self.ca_j] + cross(W[:, self.ca_j], _mv(R[:, self.ca_j], self.ca_sj))
            Rf = R[:, self.ca_f]
            dd = _mtv(Rf, vj - vi)
            out += np.sum(self.ca_c * dd * dd, axis=(-1, -2))
            Pi = r[:, self.ca_i] + _mv(R[:, self.ca_i], self.ca_si)
            Pj = r[:, self.ca_j] + _mv(R[:, self.ca_j], self.ca_sj)
            e = _mtv(Rf, Pj - Pi)
            out += np.sum(self.ca_k * (e - self.ca_d0) * cross(_mtv(Rf, W[:, self.ca_f]), e),
                          axis=(-1, -2))
        if len(self.bu_i):
            _, ed = self._bushing_deflection(r, R, v, W)
            out += np.sum(np.einsum("sni,snij,snj->sn", ed, self.bu_c, ed), -1)
        if len(self.nl_i):
            _, _, _, _, rate = self._nonlinear_state(r, R, v, W)
            for k, f_ in enumerate(self.asm.nonlinear):
                for law in f_.dampers:
                    out += law.value(rate[:, k]) * rate[:, k]
        if len(self.to_i):
            _, rate, _ = self._torsion_state(R, W)
            for k, f_ in enumerate(self.asm.torsions):
                for law in f_.dampers:
                    out += law.value(rate[:, k]) * rate[:, k]
        return out

    def friction_power(self, st: State, kin: Kinematics, drive, lam: np.ndarray) -> np.ndarray:
        """Power dissipated by joint friction [W], (S,), >= 0 (zeros without friction).

        Needs the multipliers ``lam`` of :meth:`accelerations` at this state (the friction
        force follows the joint's normal reaction), hence apart from :meth:`dissipation`.
        """
        if self.friction is None:
            return np.zeros(self.n_samples)
        full = self._full(st, kin)
        _, C, _, _ = self.constraint_terms(drive, *full, kin)
        return self.friction.power(full, C, lam)

    def input_power(self, t: float, st: State, kin: Kinematics, drive, lam: np.ndarray) -> np.ndarray:
        """Power delivered to the model from outside its stored energy [W], (S,).

        ``d(total)/dt + dissipation = input_power`` along any motion that satisfies Eq. (1)
        (:meth:`energies`, :meth:`dissipation`), with three terms:

        * the constraint forces on the dynamic bodies, ``-lambda^T C x`` (``x`` their
          velocities, ``C`` the Jacobian of :meth:`constraint_terms`): the work of the
          driving constraints and of the massless bodies' prescribed motion through the
          joints; zero for scleronomic ideal joints;
        * the sources, applied loads, actuators, point-to-point actuators and
          spring-dampers with a callable ``law``, at their points' velocities;
        * minus the power of the force elements on the massless bodies (the road moving a
          tyre spring's end), ``-sum F . v + T . W`` over those bodies.

        Parameters
        ----------
        t : float
            Time [s] (the loads' and actuators' time functions).
        st : State
        kin : Kinematics
            The massless bodies' motion at ``t``.
        drive : tuple of ndarray
            The drivers' values ``f, df, ddf`` at ``t``, (S, n_drivers) each.
        lam : ndarray, shape (S, n_rows)
            Multipliers of :meth:`accelerations` at this state.

        Returns
        -------
        ndarray, shape (S,)

        Notes
        -----
        Joint friction (:class:`~robustmbs.multibody.JointFriction`) is dissipation, not
        input: :meth:`friction_power`.
        """
        r, R, v, W = self._full(st, kin)
        S, nd, nb = self.n_samples, self.nd, self.nb
        out = np.zeros(S)
        if self.n_rows:
            _, C, _, _ = self.constraint_terms(drive, r, R, v, W, kin)
            x = np.concatenate([st.v, st.w], -1).reshape(S, 6 * nd)
            out -= np.einsum("sr,srk,sk->s", lam, C, x)

        def vel(b, s):
            sw = _mv(R[:, b], s)
            return v[:, b] + cross(W[:, b], sw)

        # sources on every body (those on massless bodies cancel with the term below)
        if len(self.ld_b):
            sc = self._load_scales(t)
            Rb = R[:, self.ld_b]
            Fv = np.where(self.ld_follow[:, None], _mv(Rb, self.ld_F), self.ld_F) * sc[..., None]
            Tv = np.where(self.ld_follow[:, None], _mv(Rb, self.ld_T), self.ld_T) * sc[..., None]
            out += np.sum(_dot(Fv, vel(self.ld_b, self.ld_s)) + _dot(Tv, W[:, self.ld_b]), -1)
        for k, f in enumerate(self.asm.actuators):
            b = self.ac_b[k : k + 1]
            sw = _mv(R[:, b], self.ac_s[:, k : k + 1])
            P, vP = (r[:, b] + sw)[:, 0], vel(b, self.ac_s[:, k : k + 1])[:, 0]
            if f.force is not None:
                out += _dot(np.broadcast_to(np.asarray(f.force(t, P, vP), dtype=float), (S, 3)), vP)
            if f.torque is not None:
                tv = np.broadcast_to(np.asarray(f.torque(t, P, vP), dtype=float), (S, 3))
                out += _dot(tv, W[:, b[0]])
        callables = [(k, law) for k, law in self.sp_laws]
        if callables:
            Pi = r[:, self.sp_i] + _mv(R[:, self.sp_i], self.sp_si)
            Pj = r[:, self.sp_j] + _mv(R[:, self.sp_j], self.sp_sj)
            d = Pj - Pi
            ln = np.linalg.norm(d, axis=-1)
            rate = _dot(d / np.maximum(ln, 1e-300)[..., None],
                        vel(self.sp_j, self.sp_sj) - vel(self.sp_i, self.sp_si))
            for k, law in callables:  # the tension's power: -ten * rate
                ten = np.asarray(law(ln[:, k] - self.sp_l0[:, k], rate[:, k]), dtype=float)
                out -= ten * rate[:, k]
        for k, f in enumerate(self.asm.p2p):
            bi, bj = self.pa_i[k : k + 1], self.pa_j[k : k + 1]
            si, sj = self.pa_si[:, k : k + 1], self.pa_sj[:, k : k + 1]
            d = (r[:, bj] + _mv(R[:, bj], sj) - r[:, bi] - _mv(R[:, bi], si))[:, 0]
            ln = np.linalg.norm(d, axis=-1)
            rate = _dot(d / ln[..., None], (vel(bj, sj) - vel(bi, si))[:, 0])
            out -= np.broadcast_to(np.asarray(f.force(t, ln, rate), dtype=float), (S,)) * rate
        if nb > nd:
            F, T = self.forces(t, r, R, v, W)
            out -= np.sum(_dot(F[:, nd:nb], v[:, nd:nb]) + _dot(T[:, nd:nb], W[:, nd:nb]), -1)
        return out

    def joint_reactions(self, st: State, kin: Kinematics, lam: np.ndarray):
        """World force and torque that each joint applies to its body j, (S, n_joints, 3) each.

        From the multipliers ``lam`` (S, n_rows) of the independent rows: the constraint
        wrench on body j is ``-C_j^T lambda`` (Eq. 1 reads ``M a = Q - C^T lambda``), a force
        at its centre of mass and a torque about it, here moved to the joint's point on
        body j. The torque is about that point [N m]. Joints of massless bodies to the ground
        get NaN (their reactions carry the forces on the massless body and are not solved
        for); joints listed in ``Assembly.indeterminate`` get one of many admissible splits.
        """
        asm = self.asm
        r, R, v, W = self._full(st, kin)
        vals = asm._row_coefficients(self.prims, r, R, v, W)
        rows = self.rows
        S, nj = self.n_samples, len(asm.joints)
        F = np.zeros((S, nj, 3))
        T = np.zeros((S, nj, 3))
        jr = asm.row_joint[rows]
        np.add.at(F, (slice(None), jr), -lam[..., None] * vals["ctj"][:, rows])
        np.add.at(T, (slice(None), jr), -lam[..., None] * vals["cwj"][:, rows])
        # every joint has dot2 rows, all through its point: take the first one's arm on j
        # (an angle driver has none: its reaction is a pure torque)
        p2 = self.prims[1]
        has = np.array([np.any(p2.joint == k) for k in range(nj)], dtype=bool)
        first = np.array([int(np.flatnonzero(p2.joint == k)[0]) if has[k] else 0
                          for k in range(nj)], dtype=np.int64)
        if len(first) and p2.joint.size:
            arm = _mv(R[:, p2.bj[first]], p2.sj[:, first]) * has[:, None]
            T -= cross(arm, F)
        kin_joints = np.unique(asm.row_joint[asm.kin_rows_all])
        F[:, kin_joints] = np.nan
        T[:, kin_joints] = np.nan
        return F, T

    def point_kinematics(self, st: State, kin: Kinematics, acc, body: np.ndarray, s: np.ndarray):
        """Position, velocity, acceleration (world) of body points; s (S, n, 3) body frame."""
        a_r, dw = acc
        r, R, v, W = self._full(st, kin)
        nd = self.nd
        S = self.n_samples
        Rd = R[:, :nd]
        alpha = np.concatenate([_mv(Rd, dw), kin.alpha, np.zeros((S, 1, 3))], 1)
        a = np.concatenate([a_r, kin.a, np.zeros((S, 1, 3))], 1)
        sw = _mv(R[:, body], s)
        Wb = W[:, body]
        pos = r[:, body] + sw
        vel = v[:, body] + cross(Wb, sw)
        accp = a[:, body] + cross(alpha[:, body], sw) + cross(Wb, cross(Wb, sw))
        return pos, vel, accp
