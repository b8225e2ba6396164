"""A machine on elastic mounts on a vibrating floor: a robust-design case that is not a vehicle.

The model factory of ``examples/machine_mount.toml`` (``factory = "machine_mount:machine"``,
found next to the case file). A rigid machine (a 400 kg block, its centre of mass 0.3 m above
the mounts) stands on four three-axis mounts on a base plate; the plate is a massless body on
a vertical guide whose motion is the model's input ``floor`` [m], the floor's vertical
displacement (a stationary Gaussian process of tabulated PSD in the case file). The design
variables are the mounts' vertical stiffness and damping; the performance components are the
machine's RMS vertical acceleration at its top and the RMS dynamic force in one mount (the
load passed to the floor and the mount's fatigue).

Run the case: ``robustmbs study examples/machine_mount.toml``.
"""

from __future__ import annotations

import numpy as np

from robustmbs import multibody as mb

__all__ = ["machine"]


def machine(*, mass: float = 400.0, inertia: tuple[float, float, float] = (40.0, 60.0, 50.0),
            com_height: float = 0.3, half_length: float = 0.5, half_width: float = 0.35,
            mount_stiffness: float = 2.0e5, mount_damping: float = 2.0e3,
            mount_shear_stiffness: float = 1.0e5, mount_shear_damping: float = 1.0e3,
            gravity: float = 9.81) -> mb.Model:
    """Build the machine on its four mounts (SI units; x along the machine, z up).

    Parameters
    ----------
    mass : float
        Machine mass [kg].
    inertia : tuple of float
        Principal moments about its centre of mass [kg m^2].
    com_height : float
        Height of the centre of mass above the mounts [m].
    half_length, half_width : float
        Half-distances between the mounts along x and y [m].
    mount_stiffness, mount_damping : float
        Vertical stiffness [N/m] and damping [N s/m] of each mount (the design variables).
    mount_shear_stiffness, mount_shear_damping : float
        Horizontal stiffness [N/m] and damping [N s/m] of each mount.
    gravity : float
        [m/s^2].

    Returns
    -------
    Model
        Bodies ``machine`` and ``base`` (massless, driven by the input ``floor``); elements
        ``mount_fl``, ``mount_fr``, ``mount_rl``, ``mount_rr``.
    """
    m = mb.Model(gravity=(0.0, 0.0, -gravity), name="machine on mounts")
    body = m.add_body("machine", mass, np.diag(inertia), (0.0, 0.0, com_height))
    base = m.add_body("base", 0.0, position=(0.0, 0.0, 0.0))
    m.add_joint(mb.Prismatic(m.ground, base, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), name="base_guide"))
    m.add_joint(mb.Driving(m.ground, base, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "floor", name="floor_drive"))
    for label, sx, sy in (("fl", 1, 1), ("fr", 1, -1), ("rl", -1, 1), ("rr", -1, -1)):
        p = (sx * half_length, sy * half_width, 0.0)
        m.add_force(mb.CartesianSpringDamper(
            base, p, body, p, stiffness=(mount_shear_stiffness, mount_shear_stiffness, mount_stiffness),
            damping=(mount_shear_damping, mount_shear_damping, mount_damping), frame=None, name=f"mount_{label}"))
    return m
