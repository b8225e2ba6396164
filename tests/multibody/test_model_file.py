"""Model files: the packaged files build their factories' models; every joint and element as
data; every kind of bad file refused with one error naming each problem's place."""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest

from robustmbs import multibody as mb
from robustmbs.errors import InputError
from robustmbs.models import MODEL_FILES, model_file, quarter_car, reference_vehicle
from robustmbs.multibody._signals import Motion


# -- comparing two models -------------------------------------------------------------------
def _same_value(a, b, where: str) -> None:
    if isinstance(a, mb.Body | mb.Model):
        assert isinstance(b, type(a)) and a.name == b.name, where
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, Motion):
        assert type(a) is type(b), where
        t = np.linspace(0.0, 2.0, 41)
        for x, y in zip(a.evaluate(t), b.evaluate(t), strict=True):
            np.testing.assert_array_equal(x, y, err_msg=where)
    elif isinstance(a, mb.Law):
        assert type(a) is type(b), where
        for k in vars(a):
            _same_value(getattr(a, k), getattr(b, k), f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _same_value(x, y, f"{where}[{k}]")
    elif hasattr(a, "n_equations") and hasattr(a, "body_i"):  # a joint referred to by an element
        assert a.name == b.name, where
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def assert_same_model(m1: mb.Model, m2: mb.Model) -> None:
    """Same gravity, bodies, joints and elements (type, order, every attribute), same
    assembled arrays and nominal parameters, bit for bit."""
    np.testing.assert_array_equal(m1.gravity, m2.gravity)
    for what in ("bodies", "joints", "forces"):
        l1, l2 = getattr(m1, what), getattr(m2, what)
        assert [x.name for x in l1] == [x.name for x in l2], what
        for x, y in zip(l1, l2, strict=True):
            assert type(x) is type(y), x.name
            assert vars(x).keys() == vars(y).keys(), x.name
            for k in vars(x):
                _same_value(getattr(x, k), getattr(y, k), f"{what} {x.name}.{k}")
    a1, a2 = m1.assemble(), m2.assemble()
    for k, v in vars(a1).items():
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(v, getattr(a2, k), err_msg=f"Assembly.{k}")
    assert a1.body_names == a2.body_names and a1.joint_names == a2.joint_names
    assert a1.element_names == a2.element_names and a1.input_names == a2.input_names
    p1, p2 = a1.parameters(1), a2.parameters(1)
    for k in ("mass", "inertia", "com_offset", "joint_point", "joint_axis"):
        np.testing.assert_array_equal(getattr(p1, k), getattr(p2, k), err_msg=k)
    for k in ("spring", "cartesian", "bushing", "friction"):
        d1, d2 = getattr(p1, k), getattr(p2, k)
        assert d1.keys() == d2.keys()
        for q in d1:
            np.testing.assert_array_equal(d1[q], d2[q], err_msg=f"{k}.{q}")


def _defaults(fn) -> dict:
    return {n: p.default for n, p in inspect.signature(fn).parameters.items()}


# -- the packaged files --------------------------------------------------------------------
@pytest.mark.parametrize("name, factory", [("quarter_car", quarter_car), ("reference_vehicle", reference_vehicle)])
def test_packaged_file_builds_the_factory_model(name, factory):
    f = mb.load_model(model_file(name))
    assert_same_model(f.model, factory().model)
    # its parameters are the factory's keyword arguments with their defaults
    got = {k: (tuple(v.tolist()) if isinstance(v, np.ndarray) else v) for k, v in f.parameters.items()}
    assert got == _defaults(factory)
    assert f.inputs == tuple(f.model.assemble().input_names)


def test_overrides_mean_what_the_factory_arguments_mean():
    changes = dict(d3=900.0, d5=450.0, body_inertia=(500.0, 2100.0, 2300.0), half_track=0.8,
                   wheel_radius=0.32, cushion_corner=(0.2, 0.15, -0.1), seat_y=0.42, gravity=9.80665)
    assert_same_model(mb.load_model(model_file("reference_vehicle"), **changes).model,
                      reference_vehicle(**changes).model)
    assert_same_model(mb.load_model(model_file("quarter_car"), sprung_mass=280.0, tyre_damping=50.0).model,
                      quarter_car(sprung_mass=280.0, tyre_damping=50.0).model)


def test_packaged_files_listed():
    assert MODEL_FILES == ("quarter_car", "reference_vehicle")
    with pytest.raises(InputError, match="packaged model files"):
        model_file("half_car")


def _road(n_t: int, dt: float, seed: int, rows: int = 1) -> mb.Signal:
    rng = np.random.default_rng(seed)
    return mb.Signal(np.cumsum(rng.normal(0.0, 1e-3, (rows, n_t)), axis=1), dt=dt)


def test_quarter_car_file_simulates_as_the_factory():
    dt = 1.0 / 512
    road = {"road": _road(200, dt, 1, rows=2)}
    runs = []
    for m in (mb.load_model(model_file("quarter_car")).model, quarter_car().model):
        p = m.assemble().parameters(2)
        runs.append(mb.simulate(m, t_end=0.3, dt=dt, method="rk4-numba", params=p, inputs=road))
    a, b = (r.position("sprung") for r in runs)
    assert np.max(np.abs(a[..., 2] - 0.5)) > 1e-5  # it moved
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_vehicle_file_simulates_as_the_factory():
    dt = 1.0 / 512
    roads = {f"road_{w}": _road(100, dt, k) for k, w in enumerate(("fl", "fr", "rl", "rr"))}
    runs = [mb.simulate(m, t_end=0.15, dt=dt, method="rk4-numba", inputs=roads)
            for m in (mb.load_model(model_file("reference_vehicle")).model, reference_vehicle().model)]
    for body in ("body", "seat_fl", "wheel_rr"):
        np.testing.assert_allclose(runs[0].position(body), runs[1].position(body), rtol=0, atol=1e-12)


# -- every joint and element as data ----------------------------------------------------------
EVERYTHING = """
name = "everything"
gravity = [0.0, 0.0, "-g"]
inputs = ["lift", "push"]

[parameters]
g = 9.81
m = 2.0
J = [0.02, 0.03, 0.04]
k = 1500.0
arm = 0.3
teeth = 12
pitch_radius = 0.06

[bodies.a]
mass = "m"
principal_moments = "J"
position = [0.0, 0.0, 1.0]
velocity = [0.1, 0.0, 0.0]
[bodies.b]
mass = "2 * m"
inertia = [[0.05, 0.001, 0.0], [0.001, 0.06, 0.0], [0.0, 0.0, 0.07]]
position = [1.0, 0.0, 1.0]
angular_velocity = [0.0, 0.0, 0.5]
[bodies.c]
mass = "m / 2"
principal_moments = "J"
position = [2.0, 0.0, 1.0]
orientation = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
[bodies.d]
mass = "m"
principal_moments = "J"
position = [3.0, 0.0, 1.0]
[bodies.e]
mass = "m"
principal_moments = "J"
position = [4.0, 0.0, 1.0]
[bodies.f]
mass = "m"
principal_moments = "J"
position = [5.0, 0.0, 1.0]
[bodies.h]
mass = "m"
principal_moments = "J"
position = [6.0, 0.0, 1.0]
[bodies.i]
mass = "m"
principal_moments = "J"
position = [7.0, 0.0, 1.0]
[bodies.l]
mass = "m"
principal_moments = "J"
position = [8.0, 0.0, 1.0]
[bodies.w]
mass = "m"
principal_moments = "J"
position = [9.0, 0.0, 1.0]
[bodies.ga]
mass = "m"
principal_moments = "J"
position = [10.0, 0.0, 1.0]
[bodies.gb]
mass = "m"
principal_moments = "J"
position = [10.3, 0.0, 1.0]
[bodies.r]
mass = "m"
principal_moments = "J"
position = [10.0, -0.06, 1.0]
[bodies.p]
mass = "m"
principal_moments = "J"
position = [12.0, 0.0, 1.0]
velocity = [0.5, 0.0, 0.0]

[markers.pivot]
body = "b"
position = ["-arm", 0.0, 0.0]
orientation = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]

[joints.ball]
type = "spherical"
body_i = "ground"
body_j = "a"
point = [0.0, 0.0, 1.5]
[joints.hinge]
type = "revolute"
body_i = "ground"
body_j = "b"
point = "pivot"
axis = "pivot.y"
[joints.slide]
type = "prismatic"
body_i = "ground"
body_j = "c"
point = [2.0, 0.0, 1.0]
axis = [0.0, 0.0, 1.0]
[joints.lift_drive]
type = "driving"
body_i = "ground"
body_j = "c"
point = [2.0, 0.0, 1.0]
axis = [0.0, 0.0, 1.0]
motion = "lift"
[joints.crank]
type = "joint_driver"
joint = "hinge"
motion = { type = "polynomial", coefficients = [0.0, 2.0] }
[joints.weld]
type = "fixed"
body_i = "ground"
body_j = "d"
[joints.sleeve]
type = "cylindrical"
body_i = "ground"
body_j = "e"
point = [4.0, 0.0, 1.0]
axis = [1.0, 0.0, 0.0]
[joints.cardan]
type = "universal"
body_i = "ground"
body_j = "f"
point = [5.0, 0.0, 1.5]
axis_i = [1.0, 0.0, 0.0]
axis_j = [0.0, 1.0, 0.0]
[joints.table]
type = "planar"
body_i = "ground"
body_j = "h"
point = [6.0, 0.0, 1.0]
axis = [0.0, 0.0, 1.0]
[joints.rail]
type = "point_on_line"
body_i = "ground"
body_j = "i"
point = [7.0, 0.0, 1.0]
axis = [1.0, 0.0, 0.0]
[joints.floor]
type = "point_on_plane"
body_i = "ground"
body_j = "l"
point = [8.0, 0.0, 1.0]
axis = [0.0, 0.0, 1.0]
[joints.guide_w]
type = "prismatic"
body_i = "ground"
body_j = "w"
point = [9.0, 0.0, 1.0]
axis = [1.0, 0.0, 0.0]
[joints.shaft_a]
type = "revolute"
body_i = "ground"
body_j = "ga"
point = [10.0, 0.0, 1.0]
axis = [0.0, 0.0, 1.0]
[joints.shaft_b]
type = "revolute"
body_i = "gb"
body_j = "ground"
point = [10.3, 0.0, 1.0]
axis = [0.0, 0.0, 1.0]
[joints.mesh]
type = "gear"
joint_a = "shaft_a"
joint_b = "shaft_b"
teeth_a = "teeth"
teeth_b = 30
internal = true
[joints.rack_guide]
type = "prismatic"
body_i = "ground"
body_j = "r"
point = [10.0, -0.06, 1.0]
axis = [1.0, 0.0, 0.0]
[joints.steer]
type = "rack_pinion"
pinion = "shaft_a"
rack = "rack_guide"
radius = "pitch_radius"
[joints.rod]
type = "distance"
body_i = "ground"
point_i = [12.0, 0.0, 2.0]
body_j = "p"
point_j = [12.0, 0.0, 1.0]
length = "2 * arm + 0.4"

[elements.link]
type = "spring_damper"
body_i = "e"
point_i = [4.0, 0.0, 1.0]
body_j = "f"
point_j = [5.0, 0.0, 1.0]
stiffness = "k"
damping = 3.0
rest_length = 0.9
[elements.mount]
type = "cartesian_spring_damper"
body_i = "ground"
point_i = [6.0, 0.0, 1.0]
body_j = "h"
stiffness = ["k", "k", "2 * k"]
damping = 5.0
frame = "h"
[elements.bush]
type = "bushing"
body_i = "i"
body_j = "l"
point = [7.5, 0.0, 1.0]
stiffness = [1000.0, 1000.0, 2000.0, 10.0, 10.0, 20.0]
damping = [[1.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0], [0, 0, 1.0, 0, 0, 0],
           [0, 0, 0, 0.1, 0, 0], [0, 0, 0, 0, 0.1, 0], [0, 0, 0, 0, 0, 0.1]]
[elements.strut]
type = "nonlinear_spring_damper"
body_i = "a"
point_i = [0.0, 0.0, 1.0]
body_j = "l"
point_j = [8.0, 0.0, 1.0]
spring = [{ type = "polynomial", c1 = "k", c3 = 1e6 },
          { type = "bump_stop", clearance = 0.05, stiffness = 1e5, exponent = 1.5 }]
damper = { type = "tabulated", x = [-1.0, 0.0, 1.0], y = [-300.0, 0.0, 150.0] }
[elements.twist]
type = "torsional_spring_damper"
joint = "sleeve"
spring = 20.0
damper = { type = "linear", coefficient = 0.5 }
rest_angle = 0.1
[elements.push_load]
type = "applied_load"
body = "w"
point = [9.0, 0.0, 1.0]
force = [10.0, 0.0, 0.0]
torque = [0.0, 0.0, 1.0]
scale = "push"
[elements.wobble]
type = "applied_load"
body = "h"
point = [6.0, 0.0, 1.0]
force = [0.0, 1.0, 0.0]
scale = { type = "harmonic", amplitude = 2.0, frequency = 1.5, phase = 0.2, offset = 0.1 }
follower = true
[elements.motor]
type = "applied_load"
body = "ga"
point = [10.0, 0.0, 1.0]
torque = [0.0, 0.0, 0.5]
[elements.drag]
type = "joint_friction"
joint = "guide_w"
mu = 0.1
v_reg = 0.01
"""


def _everything_in_python() -> mb.Model:
    m = mb.Model(gravity=(0, 0, -9.81), name="everything")
    J = np.diag([0.02, 0.03, 0.04])
    a = m.add_body("a", 2.0, J, (0, 0, 1.0), velocity=(0.1, 0, 0))
    b = m.add_body("b", 4.0, np.array([[0.05, 0.001, 0], [0.001, 0.06, 0], [0, 0, 0.07]]), (1.0, 0, 1.0),
                   angular_velocity=(0, 0, 0.5))
    c = m.add_body("c", 1.0, J, (2.0, 0, 1.0), orientation=np.array([[0, -1.0, 0], [1.0, 0, 0], [0, 0, 1.0]]))
    d, e, f, h, i, l, w = (m.add_body(n, 2.0, J, (x, 0, 1.0)) for n, x in
                           zip("defhilw", (3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0), strict=True))
    ga, gb = m.add_body("ga", 2.0, J, (10.0, 0, 1.0)), m.add_body("gb", 2.0, J, (10.3, 0, 1.0))
    r = m.add_body("r", 2.0, J, (10.0, -0.06, 1.0))
    p = m.add_body("p", 2.0, J, (12.0, 0, 1.0), velocity=(0.5, 0, 0))
    pivot = mb.Marker(b, (-0.3, 0, 0), np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]))
    g = m.ground
    m.add_joint(mb.Spherical(g, a, (0, 0, 1.5), name="ball"))
    hinge = m.add_joint(mb.Revolute(g, b, pivot.point, pivot.axis(1), name="hinge"))
    m.add_joint(mb.Prismatic(g, c, (2.0, 0, 1.0), (0, 0, 1.0), name="slide"))
    m.add_joint(mb.Driving(g, c, (2.0, 0, 1.0), (0, 0, 1.0), "lift", name="lift_drive"))
    m.add_joint(mb.JointDriver(hinge, mb.FunctionMotion(lambda t: 2.0 * t, lambda t: 2.0 + 0 * t,
                                                        lambda t: 0 * t), name="crank"))
    m.add_joint(mb.Fixed(g, d, name="weld"))
    sleeve = m.add_joint(mb.Cylindrical(g, e, (4.0, 0, 1.0), (1.0, 0, 0), name="sleeve"))
    m.add_joint(mb.Universal(g, f, (5.0, 0, 1.5), (1.0, 0, 0), (0, 1.0, 0), name="cardan"))
    m.add_joint(mb.Planar(g, h, (6.0, 0, 1.0), (0, 0, 1.0), name="table"))
    m.add_joint(mb.PointOnLine(g, i, (7.0, 0, 1.0), (1.0, 0, 0), name="rail"))
    m.add_joint(mb.PointOnPlane(g, l, (8.0, 0, 1.0), (0, 0, 1.0), name="floor"))
    guide = m.add_joint(mb.Prismatic(g, w, (9.0, 0, 1.0), (1.0, 0, 0), name="guide_w"))
    shaft_a = m.add_joint(mb.Revolute(g, ga, (10.0, 0, 1.0), (0, 0, 1.0), name="shaft_a"))
    shaft_b = m.add_joint(mb.Revolute(gb, g, (10.3, 0, 1.0), (0, 0, 1.0), name="shaft_b"))
    m.add_joint(mb.Gear(shaft_a, shaft_b, 12, 30, internal=True, name="mesh"))
    rack = m.add_joint(mb.Prismatic(g, r, (10.0, -0.06, 1.0), (1.0, 0, 0), name="rack_guide"))
    m.add_joint(mb.RackPinion(shaft_a, rack, 0.06, name="steer"))
    m.add_joint(mb.Distance(g, (12.0, 0, 2.0), p, (12.0, 0, 1.0), length=1.0, name="rod"))
    m.add_force(mb.SpringDamper(e, (4.0, 0, 1.0), f, (5.0, 0, 1.0), stiffness=1500.0, damping=3.0,
                                rest_length=0.9, name="link"))
    m.add_force(mb.CartesianSpringDamper(g, (6.0, 0, 1.0), h, stiffness=(1500.0, 1500.0, 3000.0), damping=5.0,
                                         frame=h, name="mount"))
    m.add_force(mb.BushingSpringDamper(i, l, (7.5, 0, 1.0), stiffness=np.diag([1e3, 1e3, 2e3, 10, 10, 20]),
                                       damping=np.diag([1.0, 1, 1, 0.1, 0.1, 0.1]), name="bush"))
    m.add_force(mb.NonlinearSpringDamper(
        a, (0, 0, 1.0), l, (8.0, 0, 1.0), spring=[mb.Polynomial(1500.0, 0.0, 1e6), mb.BumpStop(0.05, 1e5, 1.5)],
        damper=mb.Tabulated([-1.0, 0, 1.0], [-300.0, 0, 150.0]), name="strut"))
    m.add_force(mb.TorsionalSpringDamper(sleeve, spring=20.0, damper=mb.Linear(0.5), rest_angle=0.1, name="twist"))
    m.add_force(mb.AppliedLoad(w, (9.0, 0, 1.0), force=(10.0, 0, 0), torque=(0, 0, 1.0), scale="push",
                               name="push_load"))
    wobble = mb.FunctionMotion(lambda t: 0.1 + 2.0 * np.sin(3.0 * np.pi * t + 0.2),
                               lambda t: 2.0 * 3.0 * np.pi * np.cos(3.0 * np.pi * t + 0.2),
                               lambda t: -2.0 * (3.0 * np.pi) ** 2 * np.sin(3.0 * np.pi * t + 0.2))
    m.add_force(mb.AppliedLoad(h, (6.0, 0, 1.0), force=(0, 1.0, 0), follower=True, name="wobble", scale=wobble))
    m.add_force(mb.AppliedLoad(ga, (10.0, 0, 1.0), torque=(0, 0, 0.5), name="motor"))
    m.add_force(mb.JointFriction(guide, 0.1, v_reg=0.01, name="drag"))
    return m


def _load_text(tmp_path: Path, text: str, name: str = "m.toml", **overrides) -> mb.ModelFile:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return mb.load_model(p, **overrides)


def test_every_joint_and_element_as_data(tmp_path):
    f = _load_text(tmp_path, EVERYTHING)
    py = _everything_in_python()
    # the harmonic scale's derivatives are computed from the same formula, not the same code
    t = np.linspace(0.0, 2.0, 41)
    for x, y in zip(f.model.element("wobble").scale.evaluate(t), py.element("wobble").scale.evaluate(t), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-12)
    py.element("wobble").scale = f.model.element("wobble").scale
    assert_same_model(f.model, py)
    assert f.inputs == ("lift", "push") and set(f.markers) == {"pivot"}
    np.testing.assert_array_equal(f.markers["pivot"].point, [0.7, 0.0, 1.0])
    inputs = {"lift": mb.Signal(np.linspace(0.0, 0.01, 50), dt=0.01), "push": 1.0}
    # the numpy path (joint friction): a few steps, bit for bit
    r1, r2 = (mb.simulate(m, t_end=0.01, dt=1e-3, inputs=inputs) for m in (f.model, py))
    for b in "abcefhilw":
        np.testing.assert_array_equal(r1.position(b), r2.position(b))


GEAR_TRAIN = """
name = "gear_train"
[parameters]
teeth = 12
radius = 0.06
[bodies.pinion]
mass = 1.0
principal_moments = [0.01, 0.01, 0.02]
[bodies.wheel]
mass = 2.0
principal_moments = [0.05, 0.05, 0.08]
position = [0.3, 0.0, 0.0]
[bodies.rack]
mass = 0.5
principal_moments = [0.01, 0.01, 0.01]
position = [0.0, "-radius", 0.0]
[bodies.bob]
mass = 0.3
principal_moments = [1e-3, 2e-3, 3e-3]
position = [1.0, 0.0, -0.5]
[joints.pinion_shaft]
type = "revolute"
body_i = "ground"
body_j = "pinion"
point = [0.0, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
[joints.wheel_shaft]
type = "revolute"
body_i = "ground"
body_j = "wheel"
point = [0.3, 0.0, 0.0]
axis = [0.0, 0.0, 1.0]
[joints.mesh]
type = "gear"
joint_a = "pinion_shaft"
joint_b = "wheel_shaft"
teeth_a = "teeth"
teeth_b = "teeth * 2.5"
[joints.guide]
type = "prismatic"
body_i = "ground"
body_j = "rack"
point = [0.0, "-radius", 0.0]
axis = [1.0, 0.0, 0.0]
[joints.drive]
type = "rack_pinion"
pinion = "pinion_shaft"
rack = "guide"
radius = "radius"
[joints.rod]
type = "distance"
body_i = "ground"
point_i = [1.0, 0.0, 0.0]
body_j = "bob"
point_j = [1.0, 0.0, -0.5]
[elements.motor]
type = "applied_load"
body = "pinion"
point = [0.0, 0.0, 0.0]
torque = [0.0, 0.0, 2.0]
"""


def _gear_train_in_python() -> mb.Model:
    m = mb.Model(gravity=(0, 0, -9.81), name="gear_train")
    pinion = m.add_body("pinion", 1.0, np.diag([0.01, 0.01, 0.02]))
    wheel = m.add_body("wheel", 2.0, np.diag([0.05, 0.05, 0.08]), (0.3, 0, 0))
    rack = m.add_body("rack", 0.5, 0.01 * np.eye(3), (0, -0.06, 0))
    bob = m.add_body("bob", 0.3, np.diag([1e-3, 2e-3, 3e-3]), (1.0, 0, -0.5))
    a = m.add_joint(mb.Revolute(m.ground, pinion, (0, 0, 0), (0, 0, 1.0), name="pinion_shaft"))
    b = m.add_joint(mb.Revolute(m.ground, wheel, (0.3, 0, 0), (0, 0, 1.0), name="wheel_shaft"))
    m.add_joint(mb.Gear(a, b, 12, 30, name="mesh"))
    guide = m.add_joint(mb.Prismatic(m.ground, rack, (0, -0.06, 0), (1.0, 0, 0), name="guide"))
    m.add_joint(mb.RackPinion(a, guide, 0.06, name="drive"))
    m.add_joint(mb.Distance(m.ground, (1.0, 0, 0), bob, (1.0, 0, -0.5), name="rod"))
    m.add_force(mb.AppliedLoad(pinion, (0, 0, 0), torque=(0, 0, 2.0), name="motor"))
    return m


def test_gears_racks_and_distances_as_data_run_compiled(tmp_path):
    """The three coupling joints in a mechanism the compiled kernel runs (the every-type model
    falls back to numpy for its joint friction): same model, same compiled run, bit for bit."""
    f = _load_text(tmp_path, GEAR_TRAIN)
    py = _gear_train_in_python()
    assert_same_model(f.model, py)
    mesh = next(j for j in f.model.joints if j.name == "mesh")
    assert (mesh.teeth_a, mesh.teeth_b, mesh.internal) == (12, 30, False) and type(mesh.teeth_b) is int
    text = mb.dump_model(f.model)
    assert 'teeth_b = 30\n' in text and "length = 0.5\n" in text
    assert_same_model(_load_text(tmp_path, text, name="dumped.toml").model, py)
    r1, r2 = (mb.simulate(m, t_end=0.2, dt=1e-3, method="rk4-numba") for m in (f.model, py))
    assert r1.stats["kernel"] == r2.stats["kernel"] == "numba"
    # the motor's 2 N m accelerates the pinion, the wheel (reflected by (12/30)^2) and the rack
    # (reflected by radius^2) uniformly: x = radius alpha t^2 / 2, the file's ratio and radius
    alpha = 2.0 / (0.02 + 0.08 * (12 / 30) ** 2 + 0.5 * 0.06**2)
    np.testing.assert_allclose(r1.position("rack")[:, 0], 0.06 * alpha * r1.t**2 / 2, rtol=1e-6, atol=1e-12)
    for b in ("pinion", "wheel", "rack", "bob"):
        np.testing.assert_array_equal(r1.position(b), r2.position(b), err_msg=b)
        np.testing.assert_array_equal(r1.orientation(b), r2.orientation(b), err_msg=b)

# -- bad files ------------------------------------------------------------------------------
QC = model_file("quarter_car").read_text(encoding="utf-8")


def _problems(tmp_path, text, **overrides) -> list[str]:
    with pytest.raises(InputError) as err:
        _load_text(tmp_path, text, **overrides)
    return err.value.problems


def test_not_utf8_not_toml_too_deep_missing(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_bytes(b'name = "\xff"\n')
    with pytest.raises(InputError, match=r"must be UTF-8 text .* byte 8"):
        mb.load_model(p)
    with pytest.raises(InputError, match="not valid TOML"):
        _load_text(tmp_path, "name = ")
    with pytest.raises(InputError, match="nested too deeply"):
        _load_text(tmp_path, "x = " + "[" * 5000 + "]" * 5000)
    with pytest.raises(InputError, match=r"existing model file .*missing"):
        mb.load_model(tmp_path / "nope.toml")
    with pytest.raises(InputError, match=r"existing model file .*a folder"):
        mb.load_model(tmp_path)


def test_every_problem_at_once_with_its_place(tmp_path):
    text = (QC.replace('type = "spring_damper"\nbody_i = "unsprung"', 'type = "spring_damper"\nbody_i = "unsprng"')
            .replace('mass = "sprung_mass"', 'mass = true')
            .replace("[joints.guide_road]", "[joints.guide_road]\ncolour = 3")
            .replace('damping = "tyre_damping"', 'damping = "tyre_dampng * 2"'))
    probs = _problems(tmp_path, text)
    assert len(probs) == 2, probs  # the first pass: types and keys
    assert any("`bodies.sprung.mass`: must be a number" in p for p in probs)
    assert any("`joints.guide_road.colour`: unknown key" in p for p in probs)
    text = text.replace("mass = true", 'mass = "sprung_mass"').replace("colour = 3\n", "")
    probs = _problems(tmp_path, text)
    assert len(probs) == 2, probs  # the second pass: names
    assert any("`elements.suspension.body_i`: body 'unsprng' is not in the model; its bodies: ['ground', 'sprung',"
               in p for p in probs)
    assert any("`elements.tyre.damping`: 'tyre_dampng * 2': 'tyre_dampng' is not a parameter" in p for p in probs)
    assert all(p.startswith(str(tmp_path / "m.toml") + ": ") for p in probs)


@pytest.mark.parametrize("value, message", [
    ('"__import__(\'os\').getcwd()"', "is not allowed"),
    ('"sprung_mass ** 2"', "is not allowed"),
    ('"sprung_mass.real"', "is not allowed"),
    ('"300 +"', "is not an arithmetic expression"),
    ('"' + "(" * 150 + "1" + ")" * 150 + '"', "at most 200 characters"),
    ('"sprung_mass / (tyre_damping * 1)"', "division by zero"),
    ('"sprung_mass[0]"', "is a number, not a vector"),
    ("[300.0]", "must be a number"),
])
def test_expressions_are_safe_and_checked(tmp_path, value, message):
    probs = _problems(tmp_path, QC.replace('mass = "sprung_mass"', f"mass = {value}"))
    assert len(probs) == 1 and "`bodies.sprung.mass`" in probs[0] and message in probs[0], probs


def test_parameter_cycles_and_vectors(tmp_path):
    text = QC.replace("sprung_mass = 300.0", 'sprung_mass = "unsprung_mass * 7.5"\nnot_used = "a_"\na_ = "not_used"')
    probs = _problems(tmp_path, text)
    assert any("`parameters.not_used`: refers to itself through not_used -> a_ -> not_used" in p for p in probs), probs
    f = _load_text(tmp_path, QC.replace("sprung_mass = 300.0", 'sprung_mass = "unsprung_mass * 7.5"'))
    assert f.model.body("sprung").mass == 300.0
    probs = _problems(tmp_path, QC.replace('principal_moments = ["sprung_mass * 0.1", "sprung_mass * 0.1", '
                                            '"sprung_mass * 0.1"]', 'principal_moments = "moments"'))
    assert "`bodies.sprung.principal_moments`: 'moments' names no vector parameter" in probs[0]


def test_callables_inputs_and_overrides(tmp_path):
    act = QC + '\n[elements.motor]\ntype = "actuator"\nbody = "sprung"\npoint = [0, 0, 0.5]\n'
    probs = _problems(tmp_path, act)
    assert "`elements.motor`: element type 'actuator' cannot be given in a model file: its force and torque " \
           "are Python callables; use 'applied_load'" in probs[0]
    probs = _problems(tmp_path, QC.replace('type = "spring_damper"', 'type = "springdamper"', 1))
    assert "`elements.suspension`: unknown element type 'springdamper': one of [" in probs[0]
    probs = _problems(tmp_path, QC.replace('motion = "road"', 'motion = "raod"'))
    assert any("`joints.road_drive.motion`: 'raod' is not one of the model's `inputs` ['road']" in p for p in probs)
    probs = _problems(tmp_path, QC.replace('inputs = ["road"]', 'inputs = ["road", "wind"]'))
    assert "`inputs`: inputs ['wind'] are declared but no motion or load scale uses them" in probs[0]
    probs = _problems(tmp_path, QC, suspension_dampng=100.0, tyre_stiffness="x")
    assert len(probs) == 2
    assert "`overrides`: 'suspension_dampng' is not a parameter of this model file; its parameters: [" in probs[0]
    assert "`overrides`: 'tyre_stiffness' = 'x'" not in probs[1] and "'x' is not a parameter" in probs[1]


def test_element_checks_carry_the_place(tmp_path):
    probs = _problems(tmp_path, QC.replace('stiffness = "tyre_stiffness"', "stiffness = -5.0")
                      .replace('stiffness = "suspension_stiffness"', 'stiffness = "-suspension_stiffness"')
                      .replace("mass = 0.0", "mass = 0.0\nprincipal_moments = [1.0, 1.0, 1.0]"))
    assert len(probs) == 2, probs  # the tyre's body 'road' failed: the tyre is not built
    assert any("`elements.suspension`: `stiffness` of element 'suspension' must be >= 0 N/m, got -22000"
               in p for p in probs), probs
    probs = _problems(tmp_path, QC.replace('stiffness = "tyre_stiffness"', "stiffness = -5.0"))
    assert len(probs) == 1 and probs[0].endswith("`elements.tyre`: `stiffness` of element 'tyre' must be >= 0 N/m, "
                                                 "got -5.0"), probs
    probs = _problems(tmp_path, QC.replace('principal_moments = ["unsprung_mass * 0.01", "unsprung_mass * 0.01", '
                                            '"unsprung_mass * 0.01"]\n', ""))
    assert "`bodies.unsprung`: body 'unsprung' has a mass of 40 kg but neither `inertia` nor" in probs[0]
    probs = _problems(tmp_path, QC.replace("[joints.guide_road]", "[joints.sprung]"))
    assert "`joints.sprung`: the name 'sprung' is already used by bodies.sprung" in probs[0]


def test_laws_motions_and_references_carry_the_place(tmp_path):
    text = (EVERYTHING
            .replace("exponent = 1.5 }", "exponent = 0.5 }")
            .replace('damper = { type = "linear", coefficient = 0.5 }', 'damper = { type = "cubic", c = 0.5 }')
            .replace('coefficients = [0.0, 2.0] }', 'coefficients = [0.0, 2.0], speed = 1 }')
            .replace('scale = { type = "harmonic", amplitude = 2.0,', 'scale = { type = "signal", values = [1.0, 2.0], '
                     'dt = -0.1 }\nunused = { amplitude = 2.0,')
            .replace('joint = "sleeve"', 'joint = "sleve"')
            .replace('stiffness = ["k", "k", "2 * k"]', 'stiffness = ["k", "k"]'))
    text = text.replace("unused = { amplitude = 2.0, frequency = 1.5, phase = 0.2, offset = 0.1 }\n", "")
    probs = _problems(tmp_path, text)
    expected = [
        "`elements.strut.spring[1]`: `exponent` of a BumpStop must be >= 1, got 0.5",
        "`elements.twist.damper`: unknown law type 'cubic': one of ['bump_stop', 'linear', 'polynomial', 'tabulated']",
        "`joints.crank.motion.speed`: unknown key",
        "`elements.wobble.scale`: `dt` must be > 0 s, got -0.1",
        "`elements.twist.joint`: joint 'sleve' is not in the model; its joints: ['ball', 'hinge',",
        "`elements.mount.stiffness`: must have 3 entries, got 2",
    ]
    for e in expected:
        assert any(e in p for p in probs), (e, probs)
    assert len(probs) == len(expected), probs
    # a driver before its joint, and a driver of a refused joint (reported once, at the joint)
    moved = EVERYTHING.replace('joint = "hinge"', 'joint = "sleeve"')
    probs = _problems(tmp_path, moved)
    assert "`joints.crank.joint`: joint 'sleeve' is not a joint listed before this driver (it is listed after it: " \
           "move it above); the joints before it: ['ball', 'hinge', 'slide', 'lift_drive']" in probs[0]
    probs = _problems(tmp_path, EVERYTHING.replace('axis = "pivot.y"', 'axis = [0.0, 0.0, 0.0]'))
    assert len(probs) == 1 and "`joints.hinge`: `axis` of joint 'hinge' must be" in probs[0], probs


def test_coupling_joints_carry_the_place(tmp_path):
    """Gears, racks and distances: every problem at once with its key; a joint named before
    it is listed, or of the wrong type, or a non-integer number of teeth, is refused."""
    text = (GEAR_TRAIN.replace('joint_b = "wheel_shaft"', 'joint_b = "guide"')
            .replace('teeth_a = "teeth"', 'teeth_a = "teeth / 5"')
            .replace('rack = "guide"', 'rack = "wheel_shaft"')
            .replace('point_j = [1.0, 0.0, -0.5]', 'point_j = [1.0, 0.0, 0.0]'))
    probs = _problems(tmp_path, text)
    expected = [
        "`joints.mesh.joint_b`: joint 'guide' is not a joint listed before this gear (it is listed after it: move "
        "it above); the joints before it: ['pinion_shaft', 'wheel_shaft']",
        "`joints.mesh.teeth_a`: a number of teeth must be a whole number >= 1, got 2.4 (from 'teeth / 5')",
        "`joints.drive.rack`: joint 'wheel_shaft' is a 'revolute' joint; this key of a rack and pinion names a "
        "'prismatic' joint",
        "`joints.rod`: joint 'rod': `point_i` and `point_j` coincide",
    ]
    for e in expected:
        assert any(e in p for p in probs), (e, probs)
    assert len(probs) == len(expected), probs
    probs = _problems(tmp_path, GEAR_TRAIN.replace('joint_a = "pinion_shaft"', 'joint_a = "pinion_shft"')
                      .replace('teeth_b = "teeth * 2.5"', 'teeth_b = 30\ninternal = "yes"'))
    assert len(probs) == 1 and "`joints.mesh.internal`: Input should be a valid boolean" in probs[0], probs
    probs = _problems(tmp_path, GEAR_TRAIN.replace('joint_a = "pinion_shaft"', 'joint_a = "pinion_shft"')
                      .replace('radius = "radius"', 'radius = "-radius"')
                      .replace('point_j = [1.0, 0.0, -0.5]', 'point_j = [1.0, 0.0, -0.5]\nlength = "radius * 0"'))
    expected = [
        "`joints.mesh.joint_a`: joint 'pinion_shft' is not a joint listed before this gear; the joints before it: "
        "['pinion_shaft', 'wheel_shaft']",
        "`joints.drive`: `radius` of joint 'drive' must be",
        "`joints.rod`: `length` of joint 'rod' must be a finite number > 0 m, got 0.0",
    ]
    for e in expected:
        assert any(e in p for p in probs), (e, probs)
    assert len(probs) == len(expected), probs
    # a refused shaft is reported once, at the shaft: its gear and rack add nothing
    probs = _problems(tmp_path, GEAR_TRAIN.replace("axis = [0.0, 0.0, 1.0]", "axis = [0.0, 0.0, 0.0]", 1))
    assert len(probs) == 1 and "`joints.pinion_shaft`: `axis` of joint 'pinion_shaft' must be" in probs[0], probs

# -- the inverse: dump_model ------------------------------------------------------------------
def test_dump_model_round_trips_bit_for_bit(tmp_path):
    for model in (reference_vehicle(d3=1234.5).model, quarter_car(tyre_damping=12.3).model,
                  _load_text(tmp_path, EVERYTHING).model):
        text = mb.dump_model(model)
        again = _load_text(tmp_path, text, name="dumped.toml").model
        assert_same_model(again, model)
        assert mb.dump_model(again) == text


def test_dump_model_refuses_callables():
    m = quarter_car().model
    m.add_force(mb.Actuator(m.body("sprung"), (0, 0, 0.5), force=lambda t, x, v: 0 * x))
    with pytest.raises(InputError, match="element 'actuator_sprung': a Actuator holds Python callables"):
        mb.dump_model(m)
    py = _everything_in_python()
    with pytest.raises(InputError, match=r"joint 'crank': its motion .* is a Python function"):
        mb.dump_model(py)


def test_an_integer_too_large_for_a_float_is_an_input_error(tmp_path):
    # tomllib reads integers of any size: float() of 10**400 overflowed to a traceback
    huge = "1" + "0" * 400
    probs = _problems(tmp_path, QC.replace("sprung_mass = 300.0", f"sprung_mass = {huge}", 1))
    assert any("`parameters.sprung_mass`: must be finite (an integer too large for a float)" in p for p in probs), probs
    probs = _problems(tmp_path, QC.replace("position = [0.0, 0.0, 0.5]", f"position = [0.0, 0.0, {huge}]", 1))
    assert any("`bodies.sprung.position" in p and "must be finite" in p for p in probs), probs
