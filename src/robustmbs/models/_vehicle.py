"""The reference vehicle of REFERENCE_VEHICLE.md (the application of the paper, section 5).

Thirteen bodies: the vehicle body (RB1), four wheels (RB2, RB3 front/rear), four massless
road followers (RB4, RB5) and four seats with passengers (RB6, RB7). Units SI; vehicle frame
x forward, y left, z up, origin at the body's centre of mass in the unloaded configuration.
Every number is a keyword argument whose default is the reference value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustmbs import multibody as mb

__all__ = ["WHEELS", "ReferenceVehicle", "reference_vehicle"]

#: Wheel labels in the order used for the road inputs: front-left, front-right, rear-left,
#: rear-right.
WHEELS = ("fl", "fr", "rl", "rr")
SEATS = ("fl", "fr", "rl", "rr")


@dataclass(frozen=True)
class ReferenceVehicle:
    """The assembled reference vehicle and the names a study needs.

    Attributes
    ----------
    model : Model
    inputs : tuple of str
        Names of the road inputs, one per wheel in :data:`WHEELS` order: the road elevation
        [m] under that wheel, relative to the flat road.
    observation_points : dict
        ``{"P1": ("seat_fl", None), "P2": ("seat_rl", None)}``: the centres of mass of the
        front-left and rear-left seats (None: the body's actual centre of mass).
    suspension_dampers, seat_dampers : tuple of str
        Elements whose damping is the design parameter d3 (vertical axis) / d5 (vertical).
    tyres : tuple of str
        The tyre elements (vertical stiffness kt and damping ct uncertain).
    wheelbase : float
        [m], front axle x minus rear axle x.
    """

    model: mb.Model
    inputs: tuple[str, ...]
    observation_points: dict
    suspension_dampers: tuple[str, ...]
    seat_dampers: tuple[str, ...]
    tyres: tuple[str, ...]
    seats: tuple[str, ...]
    wheelbase: float
    settings: dict


def reference_vehicle(
    *,
    d3: float = 2217.0,
    d5: float = 318.0,
    body_mass: float = 1250.0,
    body_inertia=(450.0, 2000.0, 2200.0),
    wheel_mass: float = 40.0,
    wheel_inertia=(0.9, 1.6, 0.9),
    seat_mass: float = 85.0,
    seat_inertia=(5.0, 4.5, 3.0),
    front_axle_x: float = 1.20,
    rear_axle_x: float = -1.50,
    half_track: float = 0.75,
    wheel_centre_z: float = -0.25,
    wheel_radius: float = 0.30,
    front_seat_x: float = 0.30,
    rear_seat_x: float = -0.65,
    seat_y: float = 0.40,
    seat_z: float = 0.25,
    cushion_corner=(0.18, 0.18, -0.15),
    suspension_stiffness_front: float = 22000.0,
    suspension_stiffness_rear: float = 24000.0,
    tyre_stiffness: float = 190000.0,
    tyre_damping: float = 150.0,
    tyre_horizontal_stiffness: float = 100000.0,
    tyre_horizontal_damping: float = 400.0,
    seat_vertical_stiffness: float = 15000.0,
    seat_horizontal_stiffness: float = 20000.0,
    seat_horizontal_damping: float = 300.0,
    gravity: float = 9.81,
) -> ReferenceVehicle:
    """Build the reference vehicle (REFERENCE_VEHICLE.md); the road enters as four inputs.

    Parameters
    ----------
    d3 : float
        Suspension damping, the same on the four wheels [N s/m] (design parameter).
    d5 : float
        Vertical damping of each of the sixteen seat cushion corners [N s/m] (design).

    Notes
    -----
    The other keyword arguments are the numbers of REFERENCE_VEHICLE.md, each in SI units,
    with its name.

    Returns
    -------
    ReferenceVehicle

    Examples
    --------
    >>> veh = reference_vehicle()
    >>> veh.model.n_bodies, veh.model.assemble().n_dof
    (13, 34)
    """
    model = mb.Model(gravity=(0.0, 0.0, -gravity), name="reference_vehicle")
    body = model.add_body("body", body_mass, np.diag(body_inertia), (0.0, 0.0, 0.0))
    axle = {"f": front_axle_x, "r": rear_axle_x}
    side = {"l": half_track, "r": -half_track}
    road_z = wheel_centre_z - wheel_radius
    inputs, susp, tyres = [], [], []
    for w in WHEELS:
        x, y = axle[w[0]], side[w[1]]
        centre = np.array([x, y, wheel_centre_z])
        wheel = model.add_body(f"wheel_{w}", wheel_mass, np.diag(wheel_inertia), centre)
        follower = model.add_body(f"road_{w}", 0.0, position=(x, y, road_z))
        ks = suspension_stiffness_front if w[0] == "f" else suspension_stiffness_rear
        model.add_joint(mb.Prismatic(body, wheel, centre, (0, 0, 1), name=f"suspension_joint_{w}"))
        model.add_force(mb.CartesianSpringDamper(
            body, centre, wheel, centre, stiffness=(0.0, 0.0, ks), damping=(0.0, 0.0, d3),
            frame=body, name=f"suspension_{w}"))
        model.add_joint(mb.Prismatic(model.ground, follower, (x, y, road_z), (0, 0, 1),
                                     name=f"road_guide_{w}"))
        model.add_joint(mb.Driving(model.ground, follower, (x, y, road_z), (0, 0, 1),
                                   f"road_{w}", name=f"road_drive_{w}"))
        model.add_force(mb.CartesianSpringDamper(
            follower, centre, wheel, centre,
            stiffness=(tyre_horizontal_stiffness, tyre_horizontal_stiffness, tyre_stiffness),
            damping=(tyre_horizontal_damping, tyre_horizontal_damping, tyre_damping),
            frame=None, name=f"tyre_{w}"))
        inputs.append(f"road_{w}")
        susp.append(f"suspension_{w}")
        tyres.append(f"tyre_{w}")
    seat_x = {"f": front_seat_x, "r": rear_seat_x}
    seat_dampers, seats = [], []
    cx, cy, cz = cushion_corner
    for s in SEATS:
        c = np.array([seat_x[s[0]], side[s[1]] / half_track * seat_y, seat_z])
        seat = model.add_body(f"seat_{s}", seat_mass, np.diag(seat_inertia), c)
        seats.append(seat.name)
        for k, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            corner = c + np.array([sx * cx, sy * cy, cz])
            name = f"cushion_{s}_{k}"
            model.add_force(mb.CartesianSpringDamper(
                body, corner, seat, corner,
                stiffness=(seat_horizontal_stiffness, seat_horizontal_stiffness,
                           seat_vertical_stiffness),
                damping=(seat_horizontal_damping, seat_horizontal_damping, d5),
                frame=body, name=name))
            seat_dampers.append(name)
    return ReferenceVehicle(
        model=model,
        inputs=tuple(inputs),
        observation_points={"P1": ("seat_fl", None), "P2": ("seat_rl", None)},
        suspension_dampers=tuple(susp),
        seat_dampers=tuple(seat_dampers),
        tyres=tuple(tyres),
        seats=tuple(seats),
        wheelbase=front_axle_x - rear_axle_x,
        settings={"d3": d3, "d5": d5, "road_z": road_z},
    )
