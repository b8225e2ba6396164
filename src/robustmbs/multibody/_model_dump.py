"""The inverse of :func:`~robustmbs.multibody.load_model`: a :class:`Model` written as a model file.

:func:`dump_model` writes every body, joint and force element with its numbers (no
``[parameters]`` and no markers: the values are the model's, exactly, as ``repr`` of each
float; points and axes in world coordinates at the reference configuration), so that
``load_model`` of the text builds the same model, bit for bit (tested on the reference vehicle
and on a model with every joint and element type). What is a Python callable cannot be
written: an ``Actuator``, a ``PointToPointActuator``, a ``SpringDamper`` with a ``law``, a
``FunctionMotion`` of an arbitrary function; the error names the element.
"""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np

from robustmbs.errors import InputError
from robustmbs.multibody._elements import (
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
from robustmbs.multibody._signals import FunctionMotion, Signal, as_motion

__all__ = ["dump_model"]

# A constant motion (a number given for a motion or a load's scale) is the FunctionMotion that
# as_motion makes from it: recognised by its function's code, its value read back exactly.
_CONSTANT_CODE = as_motion("c", 0.0).f.__code__  # type: ignore[union-attr]

_JOINT_TYPE = {Spherical: "spherical", Revolute: "revolute", Prismatic: "prismatic", Fixed: "fixed",
               Driving: "driving", JointDriver: "joint_driver", Cylindrical: "cylindrical",
               Universal: "universal", Planar: "planar", PointOnLine: "point_on_line",
               PointOnPlane: "point_on_plane", Distance: "distance", Gear: "gear", RackPinion: "rack_pinion"}


def _key(name: str) -> str:
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else json.dumps(name)


class _Int(int):
    """An integer written as a TOML integer (a gear's teeth); every other number is a float."""


def _value(v: Any) -> str:
    """A TOML value: floats by ``repr`` (exact round trip), strings JSON-quoted (a TOML basic
    string), lists and inline tables."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, _Int):
        return str(int(v))
    if isinstance(v, int | float | np.floating | np.integer):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, np.ndarray):
        return _value(v.tolist())
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML form for {v!r}")  # pragma: no cover - every caller passes the above


def _law(law: Any) -> dict:
    if isinstance(law, Tabulated):
        return {"type": "tabulated", "x": law.x, "y": law.y}
    if isinstance(law, BumpStop):
        return {"type": "bump_stop", "clearance": law.clearance, "stiffness": law.stiffness,
                "exponent": law.exponent, "side": law.side}
    assert isinstance(law, Polynomial)  # the laws there are
    return {"type": "polynomial", "c1": law.c1, "c2": law.c2, "c3": law.c3}


def _motion(m: Any, label: str) -> Any:
    if isinstance(m, str):
        return m
    spec = getattr(m, "_model_file", None)
    if spec is not None:  # a polynomial or harmonic motion of a model file
        return spec
    if isinstance(m, FunctionMotion) and getattr(m.f, "__code__", None) is _CONSTANT_CODE:
        return float(m.f(np.zeros(1))[0])
    if isinstance(m, Signal):
        if np.ndim(m.values) != 1:
            raise InputError(f"{label}: a Signal with one row per sample cannot be written to a model file; "
                             "give it as an input when simulating")
        return {"type": "signal", "values": np.asarray(m.values, float), "dt": m.dt, "t0": m.t0,
                "delay": m.delay, "before": m.before}
    raise InputError(f"{label}: its motion {m!r} is a Python function, which cannot be written to a model "
                     "file; use an input name, a number, a Signal or a model file's polynomial or harmonic motion")


def _joint(j: Any) -> dict:
    label = f"joint '{j.name}'"
    t = _JOINT_TYPE.get(type(j))
    if t is None:
        raise InputError(f"{label}: type {type(j).__name__} has no model-file form")
    if isinstance(j, JointDriver):
        return {"type": t, "joint": j.joint.name, "motion": _motion(j.motion, label)}
    if isinstance(j, Gear):
        return {"type": t, "joint_a": j.joint_a.name, "joint_b": j.joint_b.name, "teeth_a": _Int(j.teeth_a),
                "teeth_b": _Int(j.teeth_b), "internal": j.internal}
    if isinstance(j, RackPinion):
        return {"type": t, "pinion": j.pinion.name, "rack": j.rack.name, "radius": j.radius}
    if isinstance(j, Distance):
        # the length always: the default (the reference distance) is a float read back exactly
        return {"type": t, "body_i": j.body_i.name, "point_i": j.point, "body_j": j.body_j.name,
                "point_j": j.point_j, "length": j.length}
    out: dict[str, Any] = {"type": t, "body_i": j.body_i.name, "body_j": j.body_j.name, "point": j.point}
    if isinstance(j, Universal):
        out.update(axis_i=j.axis, axis_j=j.axis_j)
    elif not isinstance(j, Spherical | Fixed):
        out["axis"] = j.axis
    if isinstance(j, Driving):
        out["motion"] = _motion(j.motion, label)
    return out


def _element(e: Any) -> dict:
    label = f"element '{e.name}'"
    if isinstance(e, SpringDamper):
        if e.law is not None:
            raise InputError(f"{label}: its `law` is a Python callable, which cannot be written to a model file; "
                             "use a NonlinearSpringDamper with data laws")
        return {"type": "spring_damper", "body_i": e.body_i.name, "point_i": e.point_i, "body_j": e.body_j.name,
                "point_j": e.point_j, "stiffness": e.stiffness, "damping": e.damping, "rest_length": e.rest_length}
    if isinstance(e, CartesianSpringDamper):
        out = {"type": "cartesian_spring_damper", "body_i": e.body_i.name, "point_i": e.point_i,
               "body_j": e.body_j.name, "point_j": e.point_j, "stiffness": e.stiffness, "damping": e.damping}
        if e.frame is not None:
            out["frame"] = e.frame.name
        return out
    if isinstance(e, BushingSpringDamper):
        return {"type": "bushing", "body_i": e.body_i.name, "body_j": e.body_j.name, "point": e.point,
                "stiffness": e.stiffness, "damping": e.damping}
    if isinstance(e, NonlinearSpringDamper):
        return {"type": "nonlinear_spring_damper", "body_i": e.body_i.name, "point_i": e.point_i,
                "body_j": e.body_j.name, "point_j": e.point_j, "spring": [_law(x) for x in e.springs],
                "damper": [_law(x) for x in e.dampers], "rest_length": e.rest_length}
    if isinstance(e, TorsionalSpringDamper):
        return {"type": "torsional_spring_damper", "joint": e.joint.name, "spring": [_law(x) for x in e.springs],
                "damper": [_law(x) for x in e.dampers], "rest_angle": e.rest_angle}
    if isinstance(e, AppliedLoad):
        return {"type": "applied_load", "body": e.body_i.name, "point": e.point, "force": e.force,
                "torque": e.torque, "scale": _motion(e.scale, label), "follower": e.follower}
    if isinstance(e, JointFriction):
        out = {"type": "joint_friction", "joint": e.joint.name, "mu": e.mu, "v_reg": e.v_reg}
        if e.radius is not None:
            out["radius"] = e.radius
        return out
    raise InputError(f"{label}: a {type(e).__name__} holds Python callables and cannot be written to a model "
                     "file; build such a model in Python")


def dump_model(model: Model) -> str:
    """The model file (TOML text) of ``model``: :func:`load_model` of it builds the same model.

    Parameters
    ----------
    model : Model

    Returns
    -------
    str
        The document: ``name``, ``gravity``, ``inputs``, ``[bodies.*]``, ``[joints.*]``,
        ``[elements.*]`` with the model's numbers (no ``[parameters]``).

    Raises
    ------
    InputError
        Naming the first element that holds a Python callable (an actuator, a spring's
        ``law``, a motion given as a function).

    Examples
    --------
    >>> from robustmbs.models import quarter_car
    >>> text = dump_model(quarter_car().model)
    >>> text.splitlines()[0], "[elements.tyre]" in text
    ('name = "quarter_car"', True)
    """
    if not isinstance(model, Model):
        raise InputError(f"`model` must be a robustmbs.multibody.Model, got {type(model).__name__}")
    joints = {j.name: _joint(j) for j in model.joints}
    elements = {e.name: _element(e) for e in model.forces}
    inputs = sorted({x["motion"] for x in joints.values() if isinstance(x.get("motion"), str)}
                    | {x["scale"] for x in elements.values() if isinstance(x.get("scale"), str)})
    lines = [f"name = {_value(model.name)}", f"gravity = {_value(model.gravity)}", f"inputs = {_value(inputs)}"]
    for b in model.bodies:
        lines += ["", f"[bodies.{_key(b.name)}]", f"mass = {_value(b.mass)}"]
        if b.mass > 0:
            lines.append(f"inertia = {_value(b.inertia)}")
        lines.append(f"position = {_value(b.position)}")
        if not np.array_equal(b.orientation, np.eye(3)):
            lines.append(f"orientation = {_value(b.orientation)}")
        for k in ("velocity", "angular_velocity"):
            if np.any(getattr(b, k) != 0.0):
                lines.append(f"{k} = {_value(getattr(b, k))}")
    for section, table in (("joints", joints), ("elements", elements)):
        for name, spec in table.items():
            lines += ["", f"[{section}.{_key(name)}]"]
            lines += [f"{_key(k)} = {_value(v)}" for k, v in spec.items()]
    return "\n".join(lines) + "\n"
