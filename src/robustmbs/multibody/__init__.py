"""The nominal multibody model: rigid bodies, ideal joints, force elements, Eq. (1) in time.

Build a :class:`Model`, add bodies, joints and forces, then :func:`simulate` it, or compute
its :func:`static_equilibrium` and :func:`linearize` it about an equilibrium.
"""

from robustmbs.multibody._analysis import (
    DampingDerivative,
    Equilibrium,
    LinearModel,
    damping_derivatives,
    linearize,
    static_equilibrium,
)
from robustmbs.multibody._assembly import Assembly, BoundModel, Parameters, State
from robustmbs.multibody._elements import (
    Actuator,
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
    PointToPointActuator,
    Prismatic,
    RackPinion,
    Revolute,
    Spherical,
    SpringDamper,
    TorsionalSpringDamper,
    Universal,
)
from robustmbs.multibody._friction import JointFriction
from robustmbs.multibody._laws import BumpStop, Law, Linear, Polynomial, Tabulated
from robustmbs.multibody._model import Model
from robustmbs.multibody._model_dump import dump_model
from robustmbs.multibody._model_file import ModelFile, load_model, model_from_data
from robustmbs.multibody._outputs import (
    Marker,
    cardan_angles,
    driving_effort,
    joint_coordinate,
    marker_pose,
    rotation_matrix,
    rotation_vector,
)
from robustmbs.multibody._signals import FunctionMotion, Signal
from robustmbs.multibody._simulate import METHODS, SimulationResult, simulate

__all__ = [
    "METHODS",
    "Actuator",
    "AppliedLoad",
    "Assembly",
    "Body",
    "BoundModel",
    "BumpStop",
    "BushingSpringDamper",
    "CartesianSpringDamper",
    "Cylindrical",
    "DampingDerivative",
    "Distance",
    "Driving",
    "Equilibrium",
    "Fixed",
    "FunctionMotion",
    "Gear",
    "JointDriver",
    "JointFriction",
    "Law",
    "Linear",
    "LinearModel",
    "Marker",
    "Model",
    "ModelFile",
    "NonlinearSpringDamper",
    "Parameters",
    "Planar",
    "PointOnLine",
    "PointOnPlane",
    "PointToPointActuator",
    "Polynomial",
    "Prismatic",
    "RackPinion",
    "Revolute",
    "Signal",
    "SimulationResult",
    "Spherical",
    "SpringDamper",
    "State",
    "Tabulated",
    "TorsionalSpringDamper",
    "Universal",
    "cardan_angles",
    "damping_derivatives",
    "driving_effort",
    "dump_model",
    "joint_coordinate",
    "linearize",
    "load_model",
    "marker_pose",
    "model_from_data",
    "rotation_matrix",
    "rotation_vector",
    "simulate",
    "static_equilibrium",
]
