"""Shared fixtures of the engine's tests."""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs.models import reference_vehicle


@pytest.fixture(scope="module")
def varied_vehicle():
    """The reference vehicle and 3 parameter samples with different masses, centres of mass,
    seat inertia, tyres and a damper (so that a mix-up of samples would show):
    ``(veh, asm, params)``."""
    veh = reference_vehicle()
    asm = veh.model.assemble()
    p = asm.parameters(3)
    p.set_body("body", mass=[1250.0, 1380.0, 1120.0],
               com_offset=[(0, 0, 0), (0.04, -0.03, 0.015), (-0.05, 0.02, -0.01)])
    p.set_body("seat_fl", mass=[85.0, 100.0, 70.0], inertia=[np.diag([5.0, 4.5, 3.0]),
               np.diag([6.0, 5.0, 3.5]), np.diag([4.0, 4.0, 2.5])])
    p.set_element("tyre_fl", stiffness=[(1e5, 1e5, 1.9e5), (1e5, 1e5, 2.2e5), (1e5, 1e5, 1.6e5)],
                  damping=[(400, 400, 150), (400, 400, 120), (400, 400, 180)])
    p.set_element("suspension_rr", damping=[(0, 0, 2217.0), (0, 0, 900.0), (0, 0, 3500.0)])
    return veh, asm, p
