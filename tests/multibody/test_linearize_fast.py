"""The compiled finite differences of linearize and static_equilibrium (kernel="numba")
against the numpy ones (kernel="numpy"), their oracle.

Both take the same steps: the same tangent increments, projections and central
differences, with the tangent basis from the same SVD. What differs is the round-off of
each evaluation of the accelerations (two implementations of Eq. 1), ~1e-16 relative to the
largest force terms; the differences divide it by 2 eps = 2e-6, so the matrices agree to
~1e-10 of their largest entry (seen on the vehicle: K 2e-11, C 1.2e-10, B 2e-12, outputs
1e-10). The tolerance 1e-8 leaves two orders of margin for other machines and is far below
any error of substance (a missing or wrong term is O(1) of some entry).

References: the numpy path; the exact linear frequency of a physical pendulum,
``omega^2 = m g L / (J + m L^2)``, whose stiffness comes from the reaction of the pivot
alone (geometric stiffness); each sample computed alone (the batch must not change it).
"""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs import multibody as mb
from robustmbs.errors import InputError, SimulationError
from robustmbs.models import reference_vehicle

TOL = 1e-8  # compiled vs numpy, relative to the largest entry (module notes)
G, L, MASS = 9.81, 0.8, 2.0  # pendulum: m/s^2, pivot to centre of mass [m], kg
J_YY = 0.05  # kg m^2 about the centre of mass, about the joint axis


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference relative to the largest magnitude of the oracle (0 if both are 0
    or empty)."""
    assert a.shape == b.shape
    scale = np.max(np.abs(b), initial=0.0)
    diff = np.max(np.abs(a - b), initial=0.0)
    return float(diff / scale) if scale > 0 else float(diff)


def _one(p: mb.Parameters, s: int) -> mb.Parameters:
    """Sample s of a batch as a batch of one."""
    q = p.copy()
    for name in ("mass", "inertia", "com_offset", "joint_point", "joint_axis"):
        setattr(q, name, getattr(q, name)[s : s + 1].copy())
    for table in (q.spring, q.cartesian, q.bushing, q.friction):
        for key in table:
            table[key] = table[key][s : s + 1].copy()
    return q


@pytest.fixture(scope="module")
def vehicle():
    """Reference vehicle, 3 samples with different masses, centres of mass, inertia, tyres
    and dampers (so that a mix-up of samples would show)."""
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
    inputs = {name: 0.0 for name in veh.inputs}
    bm = asm.bind(p, inputs=inputs)
    eq_n = mb.static_equilibrium(bm, kernel="numpy")
    eq_k = mb.static_equilibrium(bm)
    lin_n = mb.linearize(bm, equilibrium=eq_n, points=veh.observation_points, kernel="numpy")
    lin_k = mb.linearize(bm, equilibrium=eq_n, points=veh.observation_points)
    return veh, asm, p, inputs, bm, eq_n, eq_k, lin_n, lin_k


def test_vehicle_linearisation_equals_numpy(vehicle):
    # Oracle: the numpy path from the same equilibrium and basis; TOL from the module notes.
    *_, lin_n, lin_k = vehicle
    assert lin_k.kernel == "numba" and lin_n.kernel == "numpy"
    np.testing.assert_array_equal(lin_k.basis, lin_n.basis)
    np.testing.assert_array_equal(lin_k.M, lin_n.M)  # same code on the same basis
    for name in ("K", "C", "B"):
        assert _rel(getattr(lin_k, name), getattr(lin_n, name)) < TOL, name
    for point, (Dz, Dv, D) in lin_n.outputs.items():
        for a, b in zip(lin_k.outputs[point], (Dz, Dv, D), strict=True):
            assert _rel(a, b) < TOL, point
    # the samples really differ, and K is not trivially small where it is compared
    assert _rel(lin_k.K[0], lin_k.K[1]) > 1e-3
    assert np.max(np.abs(lin_k.K)) > 1e4


def test_vehicle_equilibrium_equals_numpy(vehicle):
    # Oracle: the numpy Newton iterations. Same steps, so the same iteration count and
    # states equal to round-off (seen 2e-15 m); 1e-12 m leaves three orders of margin,
    # and is a thousand times below the tolerance of the search itself (1e-8 m g / k_tyre).
    *_, eq_n, eq_k, _, _ = vehicle
    assert eq_k.kernel == "numba" and eq_n.kernel == "numpy"
    assert eq_k.iterations == eq_n.iterations
    assert np.max(np.abs(eq_k.state.r - eq_n.state.r)) < 1e-12
    assert np.max(np.abs(eq_k.state.p - eq_n.state.p)) < 1e-12
    assert np.all(eq_k.state.v == 0) and np.all(eq_k.state.w == 0)


def test_vehicle_equilibrium_residual_below_tol(vehicle):
    # Independent check by the numpy evaluation at the compiled equilibrium: the
    # generalized forces N^T M a (the convergence test) are below tol m |g| per sample, and
    # the constraints hold to the projection's tolerance.
    _, _, _, _, bm, _, eq_k, _, lin_k = vehicle
    drive = tuple(x[0] for x in bm.drive(np.array([0.0])))
    kin = bm.kinematics(*drive)
    a, dw, _ = bm.accelerations(0.0, eq_k.state, kin, drive)
    acc = np.concatenate([a, dw], -1)
    Ma = np.concatenate([bm.m[..., None] * acc[..., :3],
                         np.einsum("sbij,sbj->sbi", bm.J, acc[..., 3:])], -1)
    N = lin_k.basis
    gen = np.einsum("snf,sn->sf", N, Ma.reshape(bm.n_samples, -1))
    scale = np.max(bm.m, axis=1) * G
    assert np.all(np.max(np.abs(gen), axis=1) < 1e-8 * scale)
    np.testing.assert_allclose(eq_k.residual, np.max(np.abs(gen), axis=1), rtol=1e-6, atol=1e-9)
    phi, _ = bm.constraint_residuals(eq_k.state, kin, drive)
    assert np.all(phi < 1e-10)


def test_sample_alone_equals_sample_in_batch(vehicle):
    # Each sample is computed alone (its own Newton iterations, projections, differences),
    # so its result is that of a batch of one, and does not depend on the threads: exactly
    # (bitwise; numpy's batched SVD of the basis runs matrix by matrix too).
    veh, asm, p, inputs, bm, _, eq_k, _, _ = vehicle
    s = 1
    bm1 = asm.bind(_one(p, s), inputs=inputs)
    lin1 = mb.linearize(bm1, points=veh.observation_points)
    np.testing.assert_array_equal(lin1.equilibrium.state.r[0], eq_k.state.r[s])
    lin_b = mb.linearize(bm, equilibrium=eq_k, points=veh.observation_points)
    for name in ("M", "K", "C", "B", "basis"):
        np.testing.assert_array_equal(getattr(lin1, name)[0], getattr(lin_b, name)[s])
    for point in lin1.outputs:
        for a, b in zip(lin1.outputs[point], lin_b.outputs[point], strict=True):
            np.testing.assert_array_equal(a[0], b[s])
    lin_t = mb.linearize(bm, equilibrium=eq_k, points=veh.observation_points, threads=2)
    for name in ("K", "C", "B"):
        np.testing.assert_array_equal(getattr(lin_t, name), getattr(lin_b, name))
    eq_t = mb.static_equilibrium(bm, threads=2)
    np.testing.assert_array_equal(eq_t.state.r, eq_k.state.r)


def pendulum(theta0: float = 0.5) -> mb.Model:
    """Arm on a revolute joint at the origin (axis y) under gravity, its centre of mass at L
    from the pivot, defined turned by theta0 [rad] from the hanging position (the
    equilibrium is to be found)."""
    model = mb.Model(gravity=(0.0, 0.0, -G), name="pendulum")
    e = np.array([np.sin(theta0), 0.0, -np.cos(theta0)])
    c, s = np.cos(theta0), np.sin(theta0)
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    arm = model.add_body("arm", MASS, np.diag([0.03, J_YY, 0.04]), L * e, orientation=R)
    model.add_joint(mb.Revolute(model.ground, arm, (0, 0, 0), (0, 1, 0), name="pivot"))
    return model


def test_pendulum_geometric_stiffness():
    # Two samples (masses 2 and 3 kg). The only stiffness is the geometric one of the
    # loaded pivot: omega^2 = m g L / (J + m L^2) exactly for the one degree of freedom;
    # the central differences are exact to ~eps^2 (1e-12) plus round-off / eps (~1e-10),
    # hence 1e-8. Compiled against numpy at TOL (module notes).
    m = pendulum()
    asm = m.assemble()
    p = asm.parameters(2)
    p.set_body("arm", mass=[MASS, 3.0])
    bm = asm.bind(p)
    lin_k = mb.linearize(bm, points={"tip": ("arm", (0.0, 0.0, -0.5))})
    lin_n = mb.linearize(bm, points={"tip": ("arm", (0.0, 0.0, -0.5))}, kernel="numpy")
    assert lin_k.kernel == "numba" and lin_k.n_dof == 1
    # the equilibrium hangs straight down from the 0.5 rad start
    np.testing.assert_allclose(lin_k.equilibrium.state.r, [[[0.0, 0.0, -L]]] * 2, atol=1e-9)
    assert np.max(np.abs(lin_k.equilibrium.state.r - lin_n.equilibrium.state.r)) < 1e-12
    for name in ("M", "K", "C", "B"):
        assert _rel(getattr(lin_k, name), getattr(lin_n, name)) < TOL, name
    for a, b in zip(lin_k.outputs["tip"], lin_n.outputs["tip"], strict=True):
        assert _rel(a, b) < TOL
    mass = np.array([MASS, 3.0])
    w2 = mass * G * L / (J_YY + mass * L**2)
    np.testing.assert_allclose(lin_k.K[:, 0, 0] / lin_k.M[:, 0, 0], w2, rtol=1e-8)
    assert np.all(lin_k.C == 0)


def test_unsupported_model_falls_back_to_numpy():
    # A force given by a Python callable has no compiled form: both analyses run the numpy
    # path, say why, and give its results exactly.
    m = pendulum()
    m.add_force(mb.Actuator(m.bodies[0], (0.0, 0.0, 0.0), force=lambda t, P, V: -0.1 * V,
                            name="drag"))
    bm = m.assemble().bind()
    lin = mb.linearize(bm)
    assert lin.kernel.startswith("numpy (fallback: actuator 'drag'")
    assert lin.equilibrium.kernel == lin.kernel
    ref = mb.linearize(bm, kernel="numpy")
    assert ref.kernel == "numpy"
    for name in ("M", "K", "C", "B"):
        np.testing.assert_array_equal(getattr(lin, name), getattr(ref, name))
    assert np.all(lin.C < 0) or np.all(lin.C > 0)  # the drag damps the swing


def test_newton_failure_message_is_kept(vehicle):
    # The convergence test and its message are the same on both paths.
    bm = vehicle[4]
    for kernel in ("numba", "numpy"):
        with pytest.raises(SimulationError, match="static equilibrium not found in 1 Newton "
                                                  "iterations"):
            mb.static_equilibrium(bm, max_iter=1, kernel=kernel)


def test_bad_kernel_or_threads_names_argument(vehicle):
    bm = vehicle[4]
    with pytest.raises(InputError, match=r"`kernel` must be one of \('numba', 'numpy'\), got 'jax'"):
        mb.linearize(bm, kernel="jax")
    with pytest.raises(InputError, match=r"`kernel` must be one of .*got 'cuda'"):
        mb.static_equilibrium(bm, kernel="cuda")
    with pytest.raises(InputError, match=r"`threads` must be an integer >= 1, got 0"):
        mb.linearize(bm, threads=0)
    with pytest.raises(InputError, match=r"`threads` must be an integer >= 1, got 1.5"):
        mb.static_equilibrium(bm, threads=1.5)


def test_compiled_loop_has_no_reference_counting():
    # Performance guard, not numerics: the entry point allocates nothing (the work arrays
    # come from Python) and is compiled without numba's reference counting, like the RK4
    # kernel's time loop (each array argument or view otherwise costs an atomic pair).
    from robustmbs.multibody import _kernel

    for fn in (_kernel._fd_batch, _kernel._kin_wk_fill, _kernel._project_positions,
               _kernel._tangent_acc):
        assert fn.targetoptions.get("_nrt") is False, fn.__name__
