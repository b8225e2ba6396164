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
    Body,
    BushingSpringDamper,
    CartesianSpringDamper,
    Driving,
    Fixed,
    PointToPointActuator,
    Prismatic,
    Revolute,
    Spherical,
    SpringDamper,
)
from robustmbs.multibody._friction import JointFriction
from robustmbs.multibody._model import Model
from robustmbs.multibody._signals import FunctionMotion, Signal
from robustmbs.multibody._simulate import METHODS, SimulationResult, simulate

__all__ = [
    "METHODS",
    "Actuator",
    "Assembly",
    "Body",
    "BoundModel",
    "BushingSpringDamper",
    "CartesianSpringDamper",
    "DampingDerivative",
    "Driving",
    "Equilibrium",
    "Fixed",
    "FunctionMotion",
    "JointFriction",
    "LinearModel",
    "Model",
    "Parameters",
    "PointToPointActuator",
    "Prismatic",
    "Revolute",
    "Signal",
    "SimulationResult",
    "Spherical",
    "SpringDamper",
    "State",
    "damping_derivatives",
    "linearize",
    "simulate",
    "static_equilibrium",
]
