"""Divergence and accuracy guards of ``simulate``: a step outside RK4's stability region, a
step too coarse for a mode, and a stable run left bit for bit as it was.

References: RK4's stability function R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24, whose region
reaches 2 sqrt 2 = 2.828 on the imaginary axis (Hairer & Wanner, Solving ODEs II, IV.2); an
undamped oscillator of angular frequency w has eigenvalues +-i w.
"""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs import multibody as mb
from robustmbs.models import reference_vehicle

DT = 1.0 / 512.0
U0 = 0.01  # m, initial displacement from equilibrium


def oscillator(omega: float, damping: float = 0.0) -> mb.Model:
    """A 1 kg block on a guide with a spring of stiffness omega^2, started U0 from rest."""
    model = mb.Model(gravity=(0.0, 0.0, 0.0))
    block = model.add_body("block", 1.0, np.diag([0.1, 0.1, 0.1]), (0.0, 0.0, 0.0))
    model.add_joint(mb.Prismatic(model.ground, block, (0, 0, 0), (1, 0, 0), name="guide"))
    model.add_force(mb.SpringDamper(model.ground, (-1, 0, 0), block, (0, 0, 0), stiffness=omega**2,
                                    damping=damping, rest_length=1.0 - U0, name="spring"))
    return model


@pytest.mark.parametrize("method", ["rk4", "rk4-numba"])
def test_a_step_past_the_stability_limit_fails_with_advice(method):
    # omega dt = 3 > 2.828: |R(3i)| = 1.505 per step. Over 25 steps the response grows to
    # metres, far below the old 1e8 test, where the exact answer stays within U0.
    model = oscillator(3.0 / DT)
    res = mb.simulate(model, t_end=25 * DT, dt=DT, method=method)
    assert res.status.tolist() == [1]
    msg = res.message[0]
    assert "outside the stability region" in msg and "2.828 on the imaginary axis" in msg
    assert "generalized-alpha" in msg and "use dt <=" in msg
    assert np.all(np.isnan(res.position("block")))  # never a number
    # the advice is right: at the step it gives, the run passes and stays within U0
    advised = float(msg.split("use dt <= ")[1].split(" s")[0])
    ok = mb.simulate(model, t_end=25 * DT, dt=advised, method=method)
    assert ok.status.tolist() == [0]
    assert np.max(np.abs(ok.position("block")[:, 0] + U0)) <= U0 * (1 + 1e-6)
    # what the guard catches: without it the run says nothing and is metres off
    blind = mb.simulate(model, t_end=25 * DT, dt=DT, method=method, guard=False)
    assert blind.status.tolist() == [0] and np.max(np.abs(blind.position("block"))) > 1.0


def test_a_step_too_coarse_for_a_mode_fails_and_a_finer_one_passes():
    # omega dt = 1.4, lightly damped: inside the region, but RK4 damps the mode by 3 % and
    # delays it by 1 % a step, an error of O(1) of its amplitude over its decay time
    model = oscillator(1.4 / DT, damping=2.0)
    res = mb.simulate(model, t_end=0.2, dt=DT, method="rk4")
    assert res.status.tolist() == [3]
    assert "too coarse" in res.message[0] and "accuracy_tol" in res.message[0]
    assert res.stats["guard"]["max_free_mode_error"] > 0.1
    assert mb.simulate(model, t_end=0.2, dt=DT / 4, method="rk4").status.tolist() == [0]
    # the tolerance is the user's: a loose one lets it through
    assert mb.simulate(model, t_end=0.2, dt=DT, method="rk4", accuracy_tol=2.0).status.tolist() == [0]


def test_implicit_methods_are_not_held_to_rk4s_region():
    res = mb.simulate(oscillator(3.0 / DT), t_end=25 * DT, dt=DT, method="generalized-alpha")
    assert res.status.tolist() == [0]
    assert "not explicit" in res.stats["guard"]["precheck"]


@pytest.mark.parametrize("method", ["rk4", "rk4-numba", "generalized-alpha"])
def test_the_guard_changes_no_number_of_a_stable_run(method):
    model = oscillator(10.0, damping=0.5)
    kw = dict(t_end=0.5, dt=1e-2, method=method, energies=method == "rk4")
    on, off = mb.simulate(model, **kw), mb.simulate(model, guard=False, **kw)
    assert on.status.tolist() == [0] and on.message == ("",)
    assert on.data.keys() == off.data.keys()
    for key in on.data:
        assert on.data[key].tobytes() == off.data[key].tobytes(), key


def _vehicle_run(tyre_stiffness: float):
    veh = reference_vehicle(tyre_stiffness=tyre_stiffness)
    asm = veh.model.assemble()
    bm = asm.bind(inputs={name: 0.0 for name in asm.input_names})
    # from the reference configuration: the start excites the wheel hop
    return mb.simulate(bm, t_end=0.25, dt=DT, method="rk4-numba", bodies=None,
                       points=veh.observation_points)


def test_the_reference_vehicle_with_a_stiff_tyre_is_flagged_at_the_default_step():
    # tyre 2e7 N/m: wheel hop at 112-118 Hz, |lambda dt| = 1.45 at dt = 1/512 s (inside RK4's
    # region: the old test passed it, and the study's G1 was off by its step)
    stiff = _vehicle_run(2e7)
    assert stiff.status.tolist() == [3]
    assert "too coarse" in stiff.message[0] and " Hz)" in stiff.message[0]
    nominal = _vehicle_run(1.9e5)
    assert nominal.status.tolist() == [0]
    assert nominal.stats["guard"]["max_free_mode_error"] < 1e-3
