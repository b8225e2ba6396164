"""Model description as data: a TOML model file validated into a :class:`Model`.

A model file declares what a Python factory would build: gravity, bodies, body-fixed
markers, joints, force elements and the model's named inputs, with a ``[parameters]`` table
of named numbers that the values may refer to by arithmetic expressions ("sprung_mass * 0.1",
"wheel_centre_z - wheel_radius"). :func:`load_model` reads one; keyword overrides replace
parameters, which is how a study case's ``model.arguments`` reach a model file.

Validation is in two passes, each collecting every problem with its place in the file
(``quarter_car.toml: `bodies.sprung.mass`: ...``) and raising one
:class:`~robustmbs.errors.InputError`: the shape and types (pydantic), then the values
(expressions evaluated, names resolved, each element built by its own constructor, whose
checks name the element). Python callables (``Actuator``, ``PointToPointActuator``,
``SpringDamper(law=...)``, ``FunctionMotion`` of an arbitrary function) cannot be data: such a
model is built in Python. Expressions are parsed by :mod:`ast` and evaluated by a walk that
accepts only numbers, parameter names, ``+ - * /``, unary signs, parentheses and an integer
index into a vector parameter (``cushion_corner[0]``): no ``eval``, no attribute, call or power.
"""

from __future__ import annotations

import ast
import math
import operator
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PlainValidator,
    StrictBool,
    Tag,
    TypeAdapter,
    ValidationError,
    field_validator,
    model_validator,
)

from robustmbs.errors import InputError
from robustmbs.multibody._elements import (
    AppliedLoad,
    Body,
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
    Prismatic,
    RackPinion,
    Revolute,
    Spherical,
    SpringDamper,
    TorsionalSpringDamper,
    Universal,
)
from robustmbs.multibody._friction import JointFriction
from robustmbs.multibody._laws import BumpStop, Polynomial, Tabulated
from robustmbs.multibody._model import Model
from robustmbs.multibody._outputs import Marker
from robustmbs.multibody._signals import FunctionMotion, Signal

__all__ = ["ELEMENT_TYPES", "EXPRESSION_MAX_LENGTH", "JOINT_TYPES", "ModelFile", "load_model",
           "model_from_data"]

#: Longest expression accepted [characters]: a value is a short formula, and the bound keeps
#: the parser's recursion (deeply nested parentheses) far from Python's limit.
EXPRESSION_MAX_LENGTH: int = 200

#: Element types that hold Python callables and so cannot be data, with what to use instead.
_NOT_DATA = {
    "actuator": "its force and torque are Python callables; use 'applied_load' (a constant or "
                "time-scaled force and torque, compiled) or build the model in Python",
    "point_to_point_actuator": "its tension is a Python callable f(t, l, dl); use "
                               "'nonlinear_spring_damper' (tabulated or polynomial laws) or build the model in Python",
    "p2p_actuator": "its tension is a Python callable f(t, l, dl); use 'nonlinear_spring_damper' "
                    "(tabulated or polynomial laws) or build the model in Python",
}


# ---------------------------------------------------------------------------------------
# values: numbers, expressions, vectors, matrices
# ---------------------------------------------------------------------------------------
_BINOPS: dict[type, Callable[[float, float], float]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def _check_tree(node: ast.AST) -> None:
    """Raise ValueError unless ``node`` uses only the expression grammar of the module notes."""
    if isinstance(node, ast.Expression):
        _check_tree(node.body)
    elif isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        _check_tree(node.left)
        _check_tree(node.right)
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.UAdd | ast.USub):
        _check_tree(node.operand)
    elif isinstance(node, ast.Constant) and type(node.value) in (int, float):
        pass
    elif isinstance(node, ast.Name):
        pass
    elif (isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name)
          and isinstance(node.slice, ast.Constant) and type(node.slice.value) is int):
        pass
    else:
        raise ValueError(f"an expression may use numbers, parameter names, + - * /, parentheses and "
                         f"vector[index] only; {ast.unparse(node)!r} is not allowed")


def _parse(text: str) -> ast.Expression:
    if len(text) > EXPRESSION_MAX_LENGTH:
        raise ValueError(f"an expression must be at most {EXPRESSION_MAX_LENGTH} characters, got {len(text)}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, RecursionError, MemoryError, ValueError):
        raise ValueError(f"{text!r} is not an arithmetic expression of the parameters") from None
    _check_tree(tree)
    return tree


def _number(v: Any) -> float | str:
    """A number (kept as float) or an expression (kept as its text, checked for grammar)."""
    if isinstance(v, bool) or not isinstance(v, int | float | str):
        raise ValueError("must be a number or an expression of the parameters (a string)")
    if isinstance(v, str):
        _parse(v)
        return v
    try:
        x = float(v)
    except OverflowError:  # a TOML integer has no bound in tomllib: 10**400 is no float
        raise ValueError("must be finite (an integer too large for a float)") from None
    if not math.isfinite(x):
        raise ValueError("must be finite")
    return x


def _vector(v: Any) -> tuple | str:
    """A list of numbers/expressions, or a string: a marker or a vector parameter by name."""
    if isinstance(v, str):
        if not re.fullmatch(r"[A-Za-z_]\w*(\.[xyz])?", v):
            raise ValueError("a vector given by name must name a marker (point), a marker's axis "
                             "('hub.z') or a vector parameter")
        return v
    if not isinstance(v, list | tuple):
        raise ValueError("must be a list of numbers (or expressions), or the name of a marker or vector parameter")
    return tuple(_number(x) for x in v)


def _matrix(v: Any) -> tuple | str:
    """A square matrix as a list of rows, or a vector (its diagonal) / a vector parameter's name."""
    if isinstance(v, list | tuple) and v and all(isinstance(r, list | tuple) for r in v):
        return tuple(tuple(_number(x) for x in r) for r in v)
    return _vector(v)


def _motion(v: Any) -> Any:
    if isinstance(v, bool):
        raise ValueError("must be a number, an input name or a motion table")
    if isinstance(v, int | float):
        return _number(v)
    if isinstance(v, str):
        if not v.isidentifier():
            raise ValueError("a motion given as a string names one of the model's `inputs` (an identifier)")
        return v
    if isinstance(v, dict):
        return v  # a motion table: validated with its place in the second pass (_MOTION)
    raise ValueError("must be a number (constant), the name of an input, or a table with a `type`")


Num = Annotated[Any, PlainValidator(_number)]
Vec = Annotated[Any, PlainValidator(_vector)]
Mat = Annotated[Any, PlainValidator(_matrix)]
MotionSpec = Annotated[Any, PlainValidator(_motion)]
Name = Annotated[str, Field(min_length=1, max_length=200)]


class _S(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _tagged(types: dict[str, type], what: str, extra_errors: dict[str, str] | None = None):
    """A union of table types chosen by their ``type`` key, one error per wrong table."""
    extra_errors = extra_errors or {}

    class _Unknown(_S):
        @model_validator(mode="before")
        @classmethod
        def _refuse(cls, v: Any) -> Any:
            if not isinstance(v, dict):
                raise ValueError(f"must be a table with a `type` (one of {sorted(types)})")
            t = v.get("type")
            if t is None:
                raise ValueError(f"needs a `type`: one of {sorted(types)}")
            if t in extra_errors:
                raise ValueError(f"{what} type {t!r} cannot be given in a model file: {extra_errors[t]}")
            raise ValueError(f"unknown {what} type {t!r}: one of {sorted(types)}")

    def pick(v: Any) -> str:
        t = v.get("type") if isinstance(v, dict) else None
        return f"<{t}>" if isinstance(t, str) and t in types else "<?>"

    members = [Annotated[cls, Tag(f"<{t}>")] for t, cls in types.items()]
    members.append(Annotated[_Unknown, Tag("<?>")])
    return Annotated[Union[tuple(members)], Discriminator(pick)]  # noqa: UP007 - a runtime tuple


# -- laws --------------------------------------------------------------------------------
class PolynomialLaw(_S):
    type: Literal["polynomial"]
    c1: Num = 0.0
    c2: Num = 0.0
    c3: Num = 0.0


class LinearLaw(_S):
    type: Literal["linear"]
    coefficient: Num


class TabulatedLaw(_S):
    type: Literal["tabulated"]
    x: Vec
    y: Vec


class BumpStopLaw(_S):
    type: Literal["bump_stop"]
    clearance: Num = 0.0
    stiffness: Num
    exponent: Num = 1.0
    side: Literal["compression", "extension"] = "compression"


_LAW_TYPES = {"polynomial": PolynomialLaw, "linear": LinearLaw, "tabulated": TabulatedLaw,
              "bump_stop": BumpStopLaw}
_LawTable = _tagged(_LAW_TYPES, "law")


def _law_items(v: Any) -> Any:
    items = v if isinstance(v, list) else [v]
    out = []
    for x in items:
        out.append(_number(x) if not isinstance(x, dict) else x)
    return tuple(out)


LawSpec = Annotated[Any, PlainValidator(_law_items)]


# -- motions -----------------------------------------------------------------------------
class ConstantMotion(_S):
    type: Literal["constant"]
    value: Num


class PolynomialMotion(_S):
    """``sum_k c_k t^k`` [m or rad]: ``coefficients = [0, w]`` is a constant speed w."""

    type: Literal["polynomial"]
    coefficients: Vec


class HarmonicMotion(_S):
    """``offset + amplitude sin(2 pi frequency t + phase)``."""

    type: Literal["harmonic"]
    amplitude: Num
    frequency: Num
    phase: Num = 0.0
    offset: Num = 0.0


class SignalMotion(_S):
    """A :class:`Signal`: samples on a uniform grid (cubic Hermite between them)."""

    type: Literal["signal"]
    values: Vec
    dt: Num
    t0: Num = 0.0
    delay: Num = 0.0
    before: Num = 0.0


_MOTION_TYPES = {"constant": ConstantMotion, "polynomial": PolynomialMotion, "harmonic": HarmonicMotion,
                 "signal": SignalMotion}


# -- bodies and markers --------------------------------------------------------------------
class BodySpec(_S):
    """A rigid body; ``inertia`` (3x3, body frame, about the centre of mass) or
    ``principal_moments`` (its diagonal); none for a massless body."""

    mass: Num
    inertia: Mat | None = None
    principal_moments: Vec | None = None
    position: Vec = (0.0, 0.0, 0.0)
    orientation: Mat | None = None
    velocity: Vec = (0.0, 0.0, 0.0)
    angular_velocity: Vec = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _one_inertia(self) -> BodySpec:
        if self.inertia is not None and self.principal_moments is not None:
            raise ValueError("give `inertia` (3x3) or `principal_moments` (3), not both")
        return self


class MarkerSpec(_S):
    """A point and frame fixed in a body, in the body's frame from its reference position."""

    body: Name
    position: Vec = (0.0, 0.0, 0.0)
    orientation: Mat | None = None


# -- joints ------------------------------------------------------------------------------
class _Pair(_S):
    body_i: Name
    body_j: Name


class SphericalSpec(_Pair):
    type: Literal["spherical"]
    point: Vec


class _PointAxis(_Pair):
    point: Vec
    axis: Vec


class RevoluteSpec(_PointAxis):
    type: Literal["revolute"]


class PrismaticSpec(_PointAxis):
    type: Literal["prismatic"]


class CylindricalSpec(_PointAxis):
    type: Literal["cylindrical"]


class PlanarSpec(_PointAxis):
    type: Literal["planar"]


class PointOnLineSpec(_PointAxis):
    type: Literal["point_on_line"]


class PointOnPlaneSpec(_PointAxis):
    type: Literal["point_on_plane"]


class FixedSpec(_Pair):
    type: Literal["fixed"]
    point: Vec | None = None


class DrivingSpec(_PointAxis):
    type: Literal["driving"]
    motion: MotionSpec


class UniversalSpec(_Pair):
    type: Literal["universal"]
    point: Vec
    axis_i: Vec
    axis_j: Vec


class JointDriverSpec(_S):
    type: Literal["joint_driver"]
    joint: Name
    motion: MotionSpec


class DistanceSpec(_Pair):
    """``point_i`` of body i and ``point_j`` of body j kept ``length`` apart [m] (default:
    their distance at the reference configuration)."""

    type: Literal["distance"]
    point_i: Vec
    point_j: Vec
    length: Num | None = None


class GearSpec(_S):
    """Two revolute (or cylindrical) joints to the ground turning in the ratio of their teeth;
    ``joint_a`` and ``joint_b`` name joints listed before the gear."""

    type: Literal["gear"]
    joint_a: Name
    joint_b: Name
    teeth_a: Num
    teeth_b: Num
    internal: StrictBool = False


class RackPinionSpec(_S):
    """A prismatic joint's travel following a revolute joint's rotation, ``x = radius theta``;
    ``pinion`` and ``rack`` name joints listed before it."""

    type: Literal["rack_pinion"]
    pinion: Name
    rack: Name
    radius: Num


JOINT_TYPES: dict[str, type] = {
    "spherical": SphericalSpec, "revolute": RevoluteSpec, "prismatic": PrismaticSpec, "fixed": FixedSpec,
    "driving": DrivingSpec, "joint_driver": JointDriverSpec, "cylindrical": CylindricalSpec,
    "universal": UniversalSpec, "planar": PlanarSpec, "point_on_line": PointOnLineSpec,
    "point_on_plane": PointOnPlaneSpec, "distance": DistanceSpec, "gear": GearSpec,
    "rack_pinion": RackPinionSpec}

#: The joint types that couple other joints: what they are called in messages, and for each
#: key that names a joint (which must be listed before), the joint types it may name (None:
#: the constructor's check, as for a driver of a revolute, cylindrical or prismatic joint).
_ROTARY = ("revolute", "cylindrical")
_COUPLED: dict[type, tuple[str, dict[str, tuple[str, ...] | None]]] = {
    JointDriverSpec: ("driver", {"joint": None}),
    GearSpec: ("gear", {"joint_a": _ROTARY, "joint_b": _ROTARY}),
    RackPinionSpec: ("rack and pinion", {"pinion": _ROTARY, "rack": ("prismatic",)})}


# -- force elements ------------------------------------------------------------------------
class SpringDamperSpec(_Pair):
    type: Literal["spring_damper"]
    point_i: Vec
    point_j: Vec
    stiffness: Num = 0.0
    damping: Num = 0.0
    rest_length: Num | None = None


class CartesianSpec(_Pair):
    type: Literal["cartesian_spring_damper"]
    point_i: Vec
    point_j: Vec | None = None
    stiffness: Vec | Num = 0.0
    damping: Vec | Num = 0.0
    frame: Name | None = None

    @field_validator("stiffness", "damping", mode="plain")
    @classmethod
    def _triple(cls, v: Any) -> Any:
        return _vector(v) if isinstance(v, list | tuple) else _number(v)


class BushingSpec(_Pair):
    type: Literal["bushing"]
    point: Vec
    stiffness: Mat
    damping: Mat | None = None


class NonlinearSpec(_Pair):
    type: Literal["nonlinear_spring_damper"]
    point_i: Vec
    point_j: Vec
    spring: LawSpec = ()
    damper: LawSpec = ()
    rest_length: Num | None = None


class TorsionalSpec(_S):
    type: Literal["torsional_spring_damper"]
    joint: Name
    spring: LawSpec = ()
    damper: LawSpec = ()
    rest_angle: Num = 0.0


class AppliedLoadSpec(_S):
    type: Literal["applied_load"]
    body: Name
    point: Vec
    force: Vec = (0.0, 0.0, 0.0)
    torque: Vec = (0.0, 0.0, 0.0)
    scale: MotionSpec = 1.0
    follower: bool = False


class JointFrictionSpec(_S):
    type: Literal["joint_friction"]
    joint: Name
    mu: Num
    radius: Num | None = None
    v_reg: Num = 1e-3


ELEMENT_TYPES: dict[str, type] = {
    "spring_damper": SpringDamperSpec, "cartesian_spring_damper": CartesianSpec, "bushing": BushingSpec,
    "nonlinear_spring_damper": NonlinearSpec, "torsional_spring_damper": TorsionalSpec,
    "applied_load": AppliedLoadSpec, "joint_friction": JointFrictionSpec}

_JointTable = _tagged(JOINT_TYPES, "joint")
_ElementTable = _tagged(ELEMENT_TYPES, "element", _NOT_DATA)


def _param(v: Any) -> Any:
    return _vector(v) if isinstance(v, list | tuple) else _number(v)


ParamSpec = Annotated[Any, PlainValidator(_param)]


class ModelFileSpec(_S):
    """The whole model file (its tables as pydantic models)."""

    name: Name = "model"
    description: str = ""
    gravity: Vec = (0.0, 0.0, -9.81)
    inputs: tuple[Name, ...] = ()
    parameters: dict[str, ParamSpec] = Field(default_factory=dict)
    bodies: dict[str, BodySpec] = Field(min_length=1)
    markers: dict[str, MarkerSpec] = Field(default_factory=dict)
    joints: dict[str, _JointTable] = Field(default_factory=dict)  # type: ignore[valid-type]
    elements: dict[str, _ElementTable] = Field(default_factory=dict)  # type: ignore[valid-type]

    @field_validator("parameters")
    @classmethod
    def _identifiers(cls, v: dict[str, Any]) -> dict[str, Any]:
        bad = [k for k in v if not k.isidentifier()]
        if bad:
            raise ValueError(f"parameter names must be identifiers (letters, digits, _), got {bad}")
        return v


# ---------------------------------------------------------------------------------------
# errors with their place in the file
# ---------------------------------------------------------------------------------------
def _loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif isinstance(part, str) and (part.startswith(("<", "function-", "tagged-union")) or part == "[key]"):
            continue  # a union's branch or a validator's name, not a place in the file
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _problems(err: ValidationError, source: str, prefix: str = "") -> list[str]:
    seen: dict[str, None] = {}
    for e in err.errors(include_url=False):
        msg = str(e["msg"]).removeprefix("Value error, ")
        value = e.get("input")
        shown = "" if e["type"] in ("missing", "extra_forbidden") or isinstance(value, dict) else f", got {value!r}"
        if e["type"] == "extra_forbidden":
            msg = "unknown key (not a setting of this table)"
        where = _loc(tuple(e["loc"]))
        where = prefix + ("" if where == "(top level)" and prefix else ("." if prefix else "") + where)
        seen[f"{source}: `{where}`: {msg}{shown}"] = None
    return list(seen)


# ---------------------------------------------------------------------------------------
# the second pass: values
# ---------------------------------------------------------------------------------------
_NAN3 = np.full(3, np.nan)


class _Values:
    """Evaluates the numbers of a validated file, collecting problems with their place."""

    def __init__(self, spec: ModelFileSpec, source: str, overrides: dict[str, Any]):
        self.source = source
        self.problems: list[str] = []
        self.raw: dict[str, Any] = dict(spec.parameters)
        for k, v in overrides.items():
            if k not in self.raw:
                self.problems.append(
                    f"{source}: `overrides`: {k!r} is not a parameter of this model file; its parameters: "
                    f"{sorted(self.raw)}")
                continue
            try:
                v = v.tolist() if isinstance(v, np.ndarray | np.generic) else v
                self.raw[k] = _param(list(v) if isinstance(v, tuple) else v)
            except ValueError as err:
                self.problems.append(f"{source}: `overrides`: {k!r} = {v!r}: {err}")
        self.params: dict[str, float | np.ndarray] = {}
        self.silent = 0
        self._busy: list[str] = []
        self.markers: dict[str, Marker] = {}
        for k in self.raw:
            self.parameter(k)

    def count(self) -> int:
        """Problems so far, plus values left NaN by a problem reported at another place (a
        parameter's): an element with such a value is not built."""
        return len(self.problems) + self.silent

    def add(self, where: str, msg: str) -> None:
        self.problems.append(f"{self.source}: `{where}`: {msg}")

    # -- parameters ----------------------------------------------------------------------
    def parameter(self, name: str) -> float | np.ndarray | None:
        if name in self.params:
            return self.params[name]
        if name in self._busy:
            cycle = [*self._busy[self._busy.index(name):], name]
            self.add(f"parameters.{name}", f"refers to itself through {' -> '.join(cycle)}")
            return None
        self._busy.append(name)
        raw = self.raw[name]
        where = f"parameters.{name}"
        if isinstance(raw, tuple):
            val: Any = np.array([self._scalar(x, f"{where}[{i}]") for i, x in enumerate(raw)])
            if isinstance(raw, tuple) and len(raw) == 0:
                self.add(where, "a vector parameter must have at least one entry")
        else:
            val = self._scalar(raw, where)
        self._busy.pop()
        self.params[name] = val
        return val

    def _lookup(self, name: str, where: str) -> float | np.ndarray:
        if name not in self.raw:
            raise _Bad(f"{name!r} is not a parameter; the parameters: {sorted(self.raw)}")
        v = self.parameter(name)
        if v is None or not np.all(np.isfinite(v)):
            raise _Bad("")  # its own problem is reported at the parameter
        return v

    def _eval(self, node: ast.AST, where: str) -> float:
        if isinstance(node, ast.Expression):
            return self._eval(node.body, where)
        if isinstance(node, ast.BinOp):
            a, b = self._eval(node.left, where), self._eval(node.right, where)
            if isinstance(node.op, ast.Div) and b == 0.0:
                raise _Bad(f"division by zero in {ast.unparse(node)!r}")
            return _BINOPS[type(node.op)](a, b)
        if isinstance(node, ast.UnaryOp):
            v = self._eval(node.operand, where)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            v = self._lookup(node.id, where)
            if np.ndim(v) != 0:
                raise _Bad(f"parameter {node.id!r} is a vector of {np.size(v)}: index it ({node.id}[0])")
            return float(v)
        assert isinstance(node, ast.Subscript)  # the grammar of _check_tree
        name = node.value.id  # type: ignore[attr-defined]
        v = self._lookup(name, where)
        k = node.slice.value  # type: ignore[attr-defined]
        if np.ndim(v) == 0:
            raise _Bad(f"parameter {name!r} is a number, not a vector: it has no [{k}]")
        if not -np.size(v) <= k < np.size(v):
            raise _Bad(f"{name}[{k}] is out of range: {name!r} has {np.size(v)} entries")
        return float(v[k])

    def _scalar(self, raw: float | str, where: str) -> float:
        if isinstance(raw, float):
            return raw
        try:
            v = self._eval(_parse(raw), where)
        except _Bad as bad:
            if str(bad):
                self.add(where, f"{raw!r}: {bad}")
            else:
                self.silent += 1
            return math.nan
        if not math.isfinite(v):
            self.add(where, f"{raw!r} evaluates to {v}, which is not finite")
            return math.nan
        return v

    # -- values of the tables --------------------------------------------------------------
    def num(self, raw: Any, where: str) -> float:
        return self._scalar(raw, where)

    def vec(self, raw: Any, where: str, n: int | None = 3, *, marker: str | None = None) -> np.ndarray:
        """A vector of ``n`` entries; a name is a vector parameter, or a marker's point
        (``marker="point"``) or axis (``marker="axis"``: 'hub.z', or 'hub' for its z axis)."""
        if isinstance(raw, str):
            base, _, ax = raw.partition(".")
            if marker is not None and base in self.markers:
                m = self.markers[base]
                if marker == "point":
                    if ax:
                        self.add(where, f"{raw!r}: a point takes a marker by name, without an axis")
                        return _NAN3.copy()
                    return m.point
                return m.axis("xyz".index(ax) if ax else 2)
            if not ax and raw in self.raw and isinstance(self.raw[raw], tuple):
                v = np.asarray(self.parameter(raw), float)
            else:
                known = f"; the markers: {sorted(self.markers)}" if marker is not None else ""
                vectors = sorted(k for k, x in self.raw.items() if isinstance(x, tuple))
                self.add(where, f"{raw!r} names no vector parameter{' or marker' if marker else ''}; "
                                f"the vector parameters: {vectors}{known}")
                return np.full(n or 1, np.nan)
        else:
            v = np.array([self._scalar(x, f"{where}[{i}]") for i, x in enumerate(raw)])
        if n is not None and v.size != n:
            self.add(where, f"must have {n} entries, got {v.size}")
            return np.full(n, np.nan)
        return v

    def mat(self, raw: Any, where: str, n: int) -> np.ndarray:
        """An n x n matrix: its rows, or a vector of n entries (its diagonal)."""
        if isinstance(raw, tuple) and raw and isinstance(raw[0], tuple):
            if len(raw) != n or any(len(r) != n for r in raw):
                self.add(where, f"must be {n} rows of {n} entries (or a diagonal of {n}), got "
                                f"{len(raw)} rows of {[len(r) for r in raw]}")
                return np.full((n, n), np.nan)
            return np.array([[self._scalar(x, f"{where}[{i}][{j}]") for j, x in enumerate(r)]
                             for i, r in enumerate(raw)])
        return np.diag(self.vec(raw, where, n))

    def teeth(self, raw: Any, where: str) -> int:
        """A number of teeth: a whole number >= 1 (a number or an expression); 0 if refused."""
        v = self._scalar(raw, where)
        if math.isnan(v):
            return 0
        if not v.is_integer() or v < 1:
            self.add(where, f"a number of teeth must be a whole number >= 1, got {v!r}"
                            + (f" (from {raw!r})" if isinstance(raw, str) else ""))
            return 0
        return int(v)

    def law(self, raw: Any, where: str) -> list:
        out = []
        for k, item in enumerate(raw):
            w = f"{where}[{k}]" if len(raw) > 1 else where
            if not isinstance(item, dict):
                out.append(self._scalar(item, w))
                continue
            spec = self._table(_LAW_ADAPTER, item, w)
            if spec is None:
                continue
            try:
                if isinstance(spec, PolynomialLaw):
                    out.append(Polynomial(self.num(spec.c1, w + ".c1"), self.num(spec.c2, w + ".c2"),
                                          self.num(spec.c3, w + ".c3")))
                elif isinstance(spec, LinearLaw):
                    out.append(Polynomial(self.num(spec.coefficient, w + ".coefficient")))
                elif isinstance(spec, TabulatedLaw):
                    out.append(Tabulated(self.vec(spec.x, w + ".x", None), self.vec(spec.y, w + ".y", None)))
                else:
                    out.append(BumpStop(self.num(spec.clearance, w + ".clearance"),
                                        self.num(spec.stiffness, w + ".stiffness"),
                                        self.num(spec.exponent, w + ".exponent"), spec.side))
            except InputError as err:
                self.problems.extend(f"{self.source}: `{w}`: {p}" for p in err.problems)
        return out

    def motion(self, raw: Any, where: str, inputs: tuple[str, ...]) -> Any:
        if isinstance(raw, str):
            if raw not in inputs:
                self.add(where, f"{raw!r} is not one of the model's `inputs` {list(inputs)}: declare it there")
            return raw
        if isinstance(raw, float):
            return raw
        spec = self._table(_MOTION_ADAPTER, raw, where)
        if spec is None:
            return 0.0
        if isinstance(spec, ConstantMotion):
            return self.num(spec.value, where + ".value")
        if isinstance(spec, PolynomialMotion):
            c = self.vec(spec.coefficients, where + ".coefficients", None)
            return _polynomial_motion(c)
        if isinstance(spec, HarmonicMotion):
            a, f = self.num(spec.amplitude, where + ".amplitude"), self.num(spec.frequency, where + ".frequency")
            ph, off = self.num(spec.phase, where + ".phase"), self.num(spec.offset, where + ".offset")
            return _harmonic_motion(a, f, ph, off)
        try:
            return Signal(self.vec(spec.values, where + ".values", None), self.num(spec.dt, where + ".dt"),
                          self.num(spec.t0, where + ".t0"), self.num(spec.delay, where + ".delay"),
                          self.num(spec.before, where + ".before"))
        except InputError as err:
            self.problems.extend(f"{self.source}: `{where}`: {p}" for p in err.problems)
            return 0.0

    def _table(self, adapter, raw: dict, where: str):
        try:
            return adapter.validate_python(raw)
        except ValidationError as err:
            self.problems.extend(_problems(err, self.source, where))
            return None


class _Bad(Exception):
    """An expression that cannot be evaluated (its message, or empty if reported elsewhere)."""


def _polynomial_motion(c: np.ndarray) -> FunctionMotion:
    """``sum_k c_k t^k`` with its exact first and second derivatives."""
    c = np.asarray(c, float)
    p = np.polynomial.Polynomial(c if c.size else [0.0])
    dp, ddp = p.deriv(1), p.deriv(2)
    m = FunctionMotion(lambda t: p(t), lambda t: dp(t), lambda t: ddp(t))
    # its data, for dump_model (a FunctionMotion's functions cannot be written back)
    object.__setattr__(m, "_model_file", {"type": "polynomial", "coefficients": c})
    return m


def _harmonic_motion(a: float, f: float, phase: float, offset: float) -> FunctionMotion:
    w = 2.0 * math.pi * f
    m = FunctionMotion(lambda t: offset + a * np.sin(w * t + phase),
                       lambda t: a * w * np.cos(w * t + phase),
                       lambda t: -a * w * w * np.sin(w * t + phase))
    object.__setattr__(m, "_model_file", {"type": "harmonic", "amplitude": a, "frequency": f, "phase": phase,
                                          "offset": offset})
    return m


_LAW_ADAPTER = TypeAdapter(_LawTable)
_MOTION_ADAPTER = TypeAdapter(_tagged(_MOTION_TYPES, "motion"))


# ---------------------------------------------------------------------------------------
# building
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ModelFile:
    """A model read from a model file (:func:`load_model`).

    Attributes
    ----------
    model : Model
        The model, as its Python factory would build it.
    parameters : dict
        The resolved parameters (overrides applied): ``{name: float or ndarray}``.
    markers : dict
        ``{name: Marker}``: the file's body-fixed markers.
    inputs : tuple of str
        The model's named inputs (motions of driving constraints, scales of loads).
    source : str
        Where the file came from (for messages).
    """

    model: Model
    parameters: dict
    markers: dict
    inputs: tuple[str, ...]
    source: str


def _build(spec: ModelFileSpec, source: str, overrides: dict[str, Any]) -> ModelFile:
    val = _Values(spec, source, overrides)
    names: dict[str, str] = {"ground": "the ground"}
    for section, table in (("bodies", spec.bodies), ("joints", spec.joints), ("elements", spec.elements)):
        for n in table:
            if n in names:
                val.add(f"{section}.{n}", f"the name {n!r} is already used by {names[n]}: bodies, joints and "
                                          "elements share one namespace")
            else:
                names[n] = f"{section}.{n}"
    clash = sorted(set(spec.markers) & set(spec.parameters))
    if clash:
        val.add("markers", f"markers {clash} have the names of parameters: a vector given by name would be ambiguous")
    dup_inputs = sorted({i for i in spec.inputs if spec.inputs.count(i) > 1})
    if dup_inputs:
        val.add("inputs", f"inputs {dup_inputs} are declared more than once")

    model = Model(gravity=(0.0, 0.0, -9.81), name=spec.name)
    g = val.vec(spec.gravity, "gravity")
    if np.all(np.isfinite(g)):
        model.gravity = g
    bodies: dict[str, Body] = {"ground": model.ground}
    for n, b in spec.bodies.items():
        w = f"bodies.{n}"
        n0 = val.count()
        mass = val.num(b.mass, w + ".mass")
        if b.inertia is not None:
            J = val.mat(b.inertia, w + ".inertia", 3)
        elif b.principal_moments is not None:
            J = np.diag(val.vec(b.principal_moments, w + ".principal_moments"))
        else:
            J = None
            if mass > 0:
                val.add(w, f"body {n!r} has a mass of {mass:g} kg but neither `inertia` nor `principal_moments`")
        kw: dict[str, Any] = dict(
            position=val.vec(b.position, w + ".position"), velocity=val.vec(b.velocity, w + ".velocity"),
            angular_velocity=val.vec(b.angular_velocity, w + ".angular_velocity"))
        if b.orientation is not None:
            kw["orientation"] = val.mat(b.orientation, w + ".orientation", 3)
        if val.count() > n0:
            continue  # a NaN from a reported problem would only add a confusing second message
        try:
            bodies[n] = model.add_body(n, mass, J, **kw)
        except InputError as err:
            val.problems.extend(f"{source}: `{w}`: {p}" for p in err.problems)

    def body(name: str, where: str) -> Body | None:
        if name in bodies:
            return bodies[name]
        if name not in spec.bodies:
            val.add(where, f"body {name!r} is not in the model; its bodies: {['ground', *spec.bodies]}")
        return None

    for n, m in spec.markers.items():
        w = f"markers.{n}"
        b = body(m.body, w + ".body")
        pos = val.vec(m.position, w + ".position")
        R = None if m.orientation is None else val.mat(m.orientation, w + ".orientation", 3)
        if b is None or not np.all(np.isfinite(pos)) or (R is not None and not np.all(np.isfinite(R))):
            continue
        try:
            val.markers[n] = Marker(b, pos, R)
        except InputError as err:
            val.problems.extend(f"{source}: `{w}`: {p}" for p in err.problems)

    def point(raw: Any, where: str) -> np.ndarray:
        return val.vec(raw, where, 3, marker="point")

    def axis(raw: Any, where: str) -> np.ndarray:
        return val.vec(raw, where, 3, marker="axis")

    joints: dict[str, Any] = {}
    order = list(spec.joints)

    def coupled(ref: str, where: str, n: str, what: str, types: tuple[str, ...] | None) -> Any:
        """The joint ``ref`` that joint ``n`` (a ``what``) couples, None with a problem recorded."""
        if ref in joints:
            t = spec.joints[ref].type
            if types is None or t in types:
                return joints[ref]
            val.add(where, f"joint {ref!r} is a {t!r} joint; this key of a {what} names a "
                           f"{' or '.join(map(repr, types))} joint")
            return None
        if ref in order[: order.index(n)]:
            val.silent += 1  # listed before but refused: its own problem is reported
        elif ref == n:
            val.add(where, f"a {what} cannot couple itself; the joints before it: {list(joints)}")
        else:
            # the joints are built in the file's order, as the model adds them
            later = " (it is listed after it: move it above)" if ref in order else ""
            val.add(where, f"joint {ref!r} is not a joint listed before this {what}{later}; the joints "
                           f"before it: {list(joints)}")
        return None

    for n, j in spec.joints.items():
        w = f"joints.{n}"
        n0 = val.count()
        try:
            if type(j) in _COUPLED:
                what, keys = _COUPLED[type(j)]
                targets = [coupled(getattr(j, k), f"{w}.{k}", n, what, types) for k, types in keys.items()]
                if isinstance(j, JointDriverSpec):
                    motion = val.motion(j.motion, w + ".motion", spec.inputs)
                    if val.count() == n0:
                        joints[n] = JointDriver(*targets, motion, name=n)
                elif isinstance(j, GearSpec):
                    teeth = [val.teeth(getattr(j, k), f"{w}.{k}") for k in ("teeth_a", "teeth_b")]
                    if val.count() == n0:
                        joints[n] = Gear(*targets, *teeth, internal=j.internal, name=n)
                else:
                    radius = val.num(j.radius, w + ".radius")
                    if val.count() == n0:
                        joints[n] = RackPinion(*targets, radius, name=n)
                continue
            bi, bj = body(j.body_i, w + ".body_i"), body(j.body_j, w + ".body_j")
            if isinstance(j, SphericalSpec):
                args: tuple = (point(j.point, w + ".point"),)
                cls: Any = Spherical
            elif isinstance(j, FixedSpec):
                args = (None if j.point is None else point(j.point, w + ".point"),)
                cls = Fixed
            elif isinstance(j, UniversalSpec):
                args = (point(j.point, w + ".point"), axis(j.axis_i, w + ".axis_i"), axis(j.axis_j, w + ".axis_j"))
                cls = Universal
            elif isinstance(j, DistanceSpec):
                pi, pj = point(j.point_i, w + ".point_i"), point(j.point_j, w + ".point_j")
                length = None if j.length is None else val.num(j.length, w + ".length")
                if bi is not None and bj is not None and val.count() == n0:
                    joints[n] = Distance(bi, pi, bj, pj, length=length, name=n)
                continue
            elif isinstance(j, DrivingSpec):
                args = (point(j.point, w + ".point"), axis(j.axis, w + ".axis"),
                        val.motion(j.motion, w + ".motion", spec.inputs))
                cls = Driving
            else:
                args = (point(j.point, w + ".point"), axis(j.axis, w + ".axis"))
                cls = {RevoluteSpec: Revolute, PrismaticSpec: Prismatic, CylindricalSpec: Cylindrical,
                       PlanarSpec: Planar, PointOnLineSpec: PointOnLine, PointOnPlaneSpec: PointOnPlane}[type(j)]
            if bi is None or bj is None or val.count() > n0:
                continue
            joints[n] = cls(bi, bj, *args, name=n)
        except InputError as err:
            val.problems.extend(f"{source}: `{w}`: {p}" for p in err.problems)

    elements: list[Any] = []
    for n, e in spec.elements.items():
        w = f"elements.{n}"
        n0 = val.count()
        try:
            el = _element(n, e, w, val, body, point, joints, spec, n0)
        except InputError as err:
            val.problems.extend(f"{source}: `{w}`: {p}" for p in err.problems)
            continue
        if el is not None:
            elements.append(el)

    used = {x.motion for x in joints.values() if isinstance(x, Driving | JointDriver) and isinstance(x.motion, str)}
    used |= {x.scale for x in elements if isinstance(x, AppliedLoad) and isinstance(x.scale, str)}
    unused = [i for i in spec.inputs if i not in used]
    if unused and not val.problems:
        val.add("inputs", f"inputs {unused} are declared but no motion or load scale uses them")
    if val.problems:
        raise InputError(val.problems)
    try:
        for j in joints.values():
            model.add_joint(j)
        for el in elements:
            model.add_force(el)
    except InputError as err:
        raise InputError([f"{source}: {p}" for p in err.problems]) from None
    return ModelFile(model=model, parameters=dict(val.params), markers=dict(val.markers),
                     inputs=tuple(spec.inputs), source=source)


def _element(n: str, e: Any, w: str, val: _Values, body, point, joints: dict, spec: ModelFileSpec, n0: int):
    """The force element ``n`` of spec ``e`` (None where a problem was recorded after the
    first ``n0``: a NaN of a reported problem would only add a confusing second message)."""
    def failed() -> bool:
        return val.count() > n0

    if isinstance(e, TorsionalSpec | JointFrictionSpec):
        if isinstance(e, TorsionalSpec):
            kw: dict[str, Any] = dict(spring=val.law(e.spring, w + ".spring") or None,
                                      damper=val.law(e.damper, w + ".damper") or None,
                                      rest_angle=val.num(e.rest_angle, w + ".rest_angle"))
        else:
            kw = dict(mu=val.num(e.mu, w + ".mu"), v_reg=val.num(e.v_reg, w + ".v_reg"))
            if e.radius is not None:
                kw["radius"] = val.num(e.radius, w + ".radius")
        target = joints.get(e.joint)
        if target is None and e.joint in spec.joints:
            val.silent += 1  # a joint that was refused: its own problem is reported
            return None
        if target is None:
            val.add(w + ".joint", f"joint {e.joint!r} is not in the model; its joints: {list(spec.joints)}")
            return None
        if failed():
            return None
        return (TorsionalSpringDamper if isinstance(e, TorsionalSpec) else JointFriction)(target, name=n, **kw)
    if isinstance(e, AppliedLoadSpec):
        b = body(e.body, w + ".body")
        args = dict(force=val.vec(e.force, w + ".force"), torque=val.vec(e.torque, w + ".torque"),
                    scale=val.motion(e.scale, w + ".scale", spec.inputs), follower=e.follower)
        p = point(e.point, w + ".point")
        return None if b is None or failed() else AppliedLoad(b, p, name=n, **args)
    bi, bj = body(e.body_i, w + ".body_i"), body(e.body_j, w + ".body_j")
    if isinstance(e, SpringDamperSpec):
        kw = dict(stiffness=val.num(e.stiffness, w + ".stiffness"), damping=val.num(e.damping, w + ".damping"))
        if e.rest_length is not None:
            kw["rest_length"] = val.num(e.rest_length, w + ".rest_length")
        args: tuple = (point(e.point_i, w + ".point_i"), point(e.point_j, w + ".point_j"))
        cls: Any = SpringDamper
    elif isinstance(e, CartesianSpec):
        def triple(raw: Any, where: str) -> Any:
            return val.vec(raw, where) if isinstance(raw, tuple | str) and not _is_expression(raw, val) \
                else val.num(raw, where)

        frame = None
        if e.frame is not None and e.frame != "ground":
            frame = body(e.frame, w + ".frame")
        kw = dict(stiffness=triple(e.stiffness, w + ".stiffness"), damping=triple(e.damping, w + ".damping"),
                  frame=frame)
        pj = None if e.point_j is None else point(e.point_j, w + ".point_j")
        args = (point(e.point_i, w + ".point_i"), pj)
        cls = CartesianSpringDamper
        if bi is None or bj is None or failed():
            return None
        return cls(bi, args[0], bj, args[1], name=n, **kw)
    elif isinstance(e, BushingSpec):
        kw = dict(stiffness=val.mat(e.stiffness, w + ".stiffness", 6),
                  damping=None if e.damping is None else val.mat(e.damping, w + ".damping", 6))
        p = point(e.point, w + ".point")
        if bi is None or bj is None or failed():
            return None
        return BushingSpringDamper(bi, bj, p, name=n, **kw)
    else:
        assert isinstance(e, NonlinearSpec)
        kw = dict(spring=val.law(e.spring, w + ".spring") or None, damper=val.law(e.damper, w + ".damper") or None)
        if e.rest_length is not None:
            kw["rest_length"] = val.num(e.rest_length, w + ".rest_length")
        args = (point(e.point_i, w + ".point_i"), point(e.point_j, w + ".point_j"))
        cls = NonlinearSpringDamper
    if bi is None or bj is None or failed():
        return None
    return cls(bi, args[0], bj, args[1], name=n, **kw)


def _is_expression(raw: Any, val: _Values) -> bool:
    """Whether a string given for a Cartesian triple is a scalar expression (not a vector parameter)."""
    return isinstance(raw, str) and not (raw in val.raw and isinstance(val.raw[raw], tuple))


# ---------------------------------------------------------------------------------------
# entry points
# ---------------------------------------------------------------------------------------
def model_from_data(data: dict[str, Any], *, source: str = "model", **overrides: Any) -> ModelFile:
    """Build a model from a model file's tables (a dict, as :mod:`tomllib` reads them).

    Parameters
    ----------
    data : dict
        The document.
    source : str
        A label for the messages (the file's name).
    **overrides
        Parameters replacing the file's: a number, an expression, or a list (a vector).

    Returns
    -------
    ModelFile

    Raises
    ------
    InputError
        One error listing every problem, each with its place in the document.
    """
    if not isinstance(data, dict):
        raise InputError(f"`data` of a model file must be a dict of its tables, got {type(data).__name__}")
    try:
        spec = ModelFileSpec.model_validate(data)
    except ValidationError as err:
        raise InputError(_problems(err, source)) from None
    except RecursionError:
        raise InputError(f"{source}: nested too deeply to be a model file") from None
    return _build(spec, source, overrides)


def load_model(path: Any, **overrides: Any) -> ModelFile:
    """Read a model file (TOML) and build its model.

    Parameters
    ----------
    path : str, pathlib.Path or importlib.resources.abc.Traversable
        The model file (``robustmbs.models.model_file("quarter_car")`` for a packaged one).
    **overrides
        Parameters of the file's ``[parameters]`` table to replace (a number, an
        expression string or a list for a vector parameter); an unknown name is an error
        naming the known ones.

    Returns
    -------
    ModelFile
        ``.model`` the :class:`Model`; ``.parameters``, ``.markers``, ``.inputs``.

    Raises
    ------
    InputError
        One error for every problem, each with its place in the file: not UTF-8, not TOML,
        nested too deeply, unknown keys, wrong types, unknown body/joint/parameter/input names,
        an element that cannot be data, a value an element refuses.

    Examples
    --------
    >>> from robustmbs.models import model_file
    >>> qc = load_model(model_file("quarter_car"), suspension_damping=2000.0)
    >>> qc.model.n_bodies, qc.inputs, qc.model.element("suspension").damping
    (3, ('road',), 2000.0)
    """
    if isinstance(path, str | Path):
        p = Path(path)
        if not p.is_file():
            what = "a folder" if p.is_dir() else "missing"
            raise InputError(f"`path` must be an existing model file (TOML), got {str(p)!r} ({what})")
        source = str(p)
    elif hasattr(path, "read_bytes"):
        source = str(getattr(path, "name", path))
    else:
        raise InputError(f"`path` must be a path to a model file (TOML), got {path!r}")
    try:
        raw = path.read_bytes() if not isinstance(path, str) else Path(path).read_bytes()
    except OSError as err:
        raise InputError(f"`path` {source!r} cannot be read: {err.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(f"{source}: a model file must be UTF-8 text (TOML), but byte {err.start} is not "
                         "UTF-8") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{source}: not valid TOML: {err}") from None
    except RecursionError:
        raise InputError(f"{source}: nested too deeply to be a model file") from None
    return model_from_data(data, source=source, **overrides)
