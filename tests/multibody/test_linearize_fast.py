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

Also here: the velocity columns alone (``velocity_only``, a given ``basis``), which are the
full linearisation's own passes, and the closed-form derivatives with respect to damping
coefficients (``damping_derivatives``), against the quarter car's damping matrix in closed
form and against differencing two linearisations in the coefficient.
"""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs import multibody as mb
from robustmbs.errors import InputError, SimulationError
from robustmbs.models import quarter_car
from robustmbs.multibody import damping_derivatives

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
def vehicle(varied_vehicle):
    """Reference vehicle, 3 samples (conftest.varied_vehicle), linearised both ways."""
    veh, asm, p = varied_vehicle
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
    # the velocity columns alone fall back the same way, to the numpy path's own values
    vel = mb.linearize(bm, equilibrium=lin.equilibrium, velocity_only=True)
    assert vel.kernel == lin.kernel
    np.testing.assert_array_equal(vel.C, ref.C)
    assert np.all(np.isnan(vel.K)) and np.all(np.isnan(vel.B))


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


# -- the velocity columns alone ---------------------------------------------------------------
def test_velocity_only_is_the_full_linearisation_s_columns(vehicle):
    # Oracle: the full linearisation from the same equilibrium. The velocity-only job runs
    # the same passes (one evaluation at the equilibrium to factorise C M^-1 C^T, then the
    # 2 n_f velocity columns) with the same arithmetic, so C and Dv are equal bitwise, on
    # both paths; what it does not compute is NaN, never a plausible number.
    veh, _, _, _, bm, eq_n, _, lin_n, lin_k = vehicle
    pts = veh.observation_points
    for kernel, full in (("numba", lin_k), ("numpy", lin_n)):
        vel = mb.linearize(bm, equilibrium=eq_n, points=pts, velocity_only=True, kernel=kernel)
        assert vel.kernel == kernel
        np.testing.assert_array_equal(vel.C, full.C)
        np.testing.assert_array_equal(vel.M, full.M)
        np.testing.assert_array_equal(vel.basis, full.basis)
        for point, (Dz, Dv, D) in vel.outputs.items():
            np.testing.assert_array_equal(Dv, full.outputs[point][1])
            assert np.all(np.isnan(Dz)) and np.all(np.isnan(D))
        assert np.all(np.isnan(vel.K)) and np.all(np.isnan(vel.B))


def test_velocity_columns_are_exact_for_a_large_step(vehicle):
    # The vehicle's forces are linear in the velocities, so its accelerations are a
    # quadratic polynomial of them at fixed positions and the central difference is exact
    # at any step (linearize's notes). Reference: the default step 1e-6, whose round-off
    # (~1e-16 of the static forces / 2e-6) is ~1e-10 of C; a step of 1 m/s has ~1e-15.
    # A wrong claim (a cubic term, a nonlinear damper) would differ by O(1) of some entry.
    veh, _, _, _, bm, _, eq_k, _, _ = vehicle
    lin = mb.linearize(bm, equilibrium=eq_k, points=veh.observation_points)
    big = mb.linearize(bm, equilibrium=eq_k, points=veh.observation_points, basis=lin.basis,
                       velocity_only=True, eps=1.0)
    assert _rel(big.C, lin.C) < TOL
    for point in lin.outputs:
        assert _rel(big.outputs[point][1], lin.outputs[point][1]) < TOL


def test_given_basis_is_used_and_checked(vehicle):
    # A given basis replaces the SVD: the one the SVD gives, passed back, gives the same
    # matrices bitwise. A basis that is not orthonormal, or not in the null space of the
    # constraint Jacobian at the equilibrium (one of the reference configuration, 0.2 m
    # and a degree away), or of the wrong shape, is refused with its measure named.
    veh, _, _, _, bm, eq_n, _, _, lin_k = vehicle
    again = mb.linearize(bm, equilibrium=eq_n, points=veh.observation_points,
                         basis=lin_k.basis)
    for name in ("M", "K", "C", "B", "basis"):
        np.testing.assert_array_equal(getattr(again, name), getattr(lin_k, name))
    with pytest.raises(InputError, match=r"`basis` must have shape \(3, 54, 34\).*got shape "
                                         r"\(3, 54, 33\)"):
        mb.linearize(bm, equilibrium=eq_n, basis=lin_k.basis[..., :-1], velocity_only=True)
    with pytest.raises(InputError, match=r"`basis` must have orthonormal columns, got "
                                         r"\|N\^T N - I\| = 3"):
        mb.linearize(bm, equilibrium=eq_n, basis=2.0 * lin_k.basis, velocity_only=True)
    with pytest.raises(InputError, match="`basis` must be finite"):
        mb.linearize(bm, equilibrium=eq_n, basis=np.full_like(lin_k.basis, np.nan))
    st = bm.reference_state()
    ref_eq = mb.Equilibrium(state=st, residual=np.zeros(3), iterations=0, t=0.0)
    ref_basis = mb.linearize(bm, equilibrium=ref_eq, velocity_only=True).basis
    with pytest.raises(InputError, match=r"`basis` must span the null space .* got \|C N\| / "
                                         r"\|C\| = .*another equilibrium"):
        mb.linearize(bm, equilibrium=eq_n, basis=ref_basis, velocity_only=True)


# -- derivatives with respect to damping coefficients ------------------------------------------
def test_damping_derivatives_quarter_car_closed_form():
    # Reference: the quarter car's damping in closed form. In the vertical velocities
    # (zs', zu') its damping matrix is cs [[1, -1], [-1, 1]] + ct [[0, 0], [0, 1]] (the road
    # follower's motion is imposed), so in tangent coordinates z' (x' = N z')
    # dC/dcs = N_z^T [[1, -1], [-1, 1]] N_z and dC/dct = N_z^T [[0, 0], [0, 1]] N_z, N_z the
    # vertical rows of N; the sprung acceleration is -(cs (zs' - zu') + ...) / ms, so its
    # dDv/dcs = -[1, -1] N_z / ms and dDv/dct = 0. Exact formulas, so round-off: 1e-12.
    qc = quarter_car()
    asm = qc.model.assemble()
    p = asm.parameters(2)
    p.set_body("sprung", mass=[400.0, 300.0])
    p.set_element("suspension", damping=[1500.0, 900.0])
    bm = asm.bind(p, inputs={qc.input: 0.0})
    pts = {"s": ("sprung", None)}
    lin = mb.linearize(bm, points=pts)
    der = damping_derivatives(bm, lin, {"cs": [("suspension", None)], "ct": [("tyre", None)]},
                              points=pts)
    Nz = lin.basis[:, [2, 8]]  # the z rows of the sprung and unsprung bodies
    Es = np.array([[1.0, -1.0], [-1.0, 1.0]])
    Et = np.array([[0.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(der["cs"].C, np.swapaxes(Nz, 1, 2) @ Es @ Nz, rtol=0, atol=1e-12)
    np.testing.assert_allclose(der["ct"].C, np.swapaxes(Nz, 1, 2) @ Et @ Nz, rtol=0, atol=1e-12)
    ms = np.array([400.0, 300.0])
    dv = -(np.array([1.0, -1.0]) @ Nz) / ms[:, None]
    np.testing.assert_allclose(der["cs"].outputs["s"][:, 2], dv, rtol=0, atol=1e-12)
    np.testing.assert_allclose(der["cs"].outputs["s"][:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(der["ct"].outputs["s"], 0.0, atol=1e-12)
    # and the model's C is its dampers' sum (it has no other damping)
    cs, ct = p.spring["damping"].T
    C = cs[:, None, None] * der["cs"].C + ct[:, None, None] * der["ct"].C
    assert _rel(C, lin.C) < TOL
    assert der["cs"].members == (("suspension", None),)
    np.testing.assert_allclose(np.swapaxes(der["cs"].rates, 1, 2) @ der["cs"].rates, der["cs"].C)


def _raised(asm, p, names, h):
    q = p.copy()
    for name in names:
        q.cartesian["damping"][:, asm.element_index(name)[1], 2] += h
    return q


def test_damping_derivatives_equal_differences_of_linearisations(vehicle):
    # Reference: the damping matrix and output velocity matrices of the vehicle with the
    # group's dampers raised by h = 500 N s/m, minus those at the fixture's, over h (the
    # map is linear, so any h). Two routes: (a) the numpy oracle at its default step, whose
    # round-off (~1e-10 of C, module notes) over the change h dC/dc gives ~2e-9 of dC/dc
    # (seen 1.5e-9), hence 1e-7; (b) the compiled velocity columns at a step of 1 m/s,
    # exact but for the round-off of the forces (~1e-16 of 1e4 N against h x 1 m/s), seen
    # 6e-15, hence 1e-11. The suspension group (rank 4) and the seat cushions (16 dampers on
    # 4 seats: heave, roll and pitch of each, rank 12); the tyres, attached to the massless
    # road followers, exercise the massless bodies' motion.
    veh, asm, p, inputs, bm, eq_n, _, _, lin_k = vehicle
    pts = veh.observation_points
    tyres = [n for n in asm.element_names["cartesian"] if n.startswith("tyre")]
    groups = {"d3": veh.suspension_dampers, "d5": veh.seat_dampers, "ct": tyres}
    der = damping_derivatives(bm, lin_k, {g: [(n, 2) for n in names] for g, names in groups.items()},
                              points=pts)
    h = 500.0
    for g, names in groups.items():
        bmh = asm.bind(_raised(asm, p, names, h), inputs=inputs)
        for kernel, eps, tol in (("numpy", 1e-6, 1e-7), ("numba", 1.0, 1e-11)):
            kw = dict(equilibrium=eq_n, points=pts, basis=lin_k.basis, velocity_only=True,
                      kernel=kernel, eps=eps)
            lo, hi = mb.linearize(bm, **kw), mb.linearize(bmh, **kw)
            assert _rel(der[g].C, (hi.C - lo.C) / h) < tol, (g, kernel)
            for point in pts:
                ref = (hi.outputs[point][1] - lo.outputs[point][1]) / h
                scale = np.max(np.abs(der[g].C))  # Dv3 is zero (the seats are free bodies)
                assert np.max(np.abs(der[g].outputs[point] - ref)) < tol * max(
                    np.max(np.abs(ref)), 1e-6 * scale), (g, kernel, point)
        dC = der[g].C
        np.testing.assert_allclose(dC, np.swapaxes(dC, 1, 2), rtol=0, atol=1e-12 * np.max(np.abs(dC)))
        assert np.min(np.linalg.eigvalsh(dC)) > -1e-12 * np.max(np.abs(dC))
        rank = {"d3": 4, "d5": 12, "ct": 4}[g]
        assert all(np.linalg.matrix_rank(c) == rank for c in dC), g
    # the seats are free bodies: the suspension dampers do not accelerate them at once
    assert all(np.all(der["d3"].outputs[pt] == 0) for pt in pts)
    assert np.max(np.abs(der["d5"].outputs["P1"])) > 1e-3


def test_damping_derivatives_bad_input(vehicle):
    # Every problem of the groups at once, each naming the group, the member and what is
    # expected; a linearisation of another batch is refused.
    _, asm, p, inputs, bm, _, _, _, lin_k = vehicle
    with pytest.raises(InputError) as err:
        damping_derivatives(bm, lin_k, {
            "a": [("nope", 2)],
            "b": [("suspension_fl", 3)],
            "c": [("suspension_fl", 2), ("suspension_fl", 2)],
            "d": "suspension_fl",
            "e": [["suspension_fl", 2]],
            "f": [("suspension_fl", None)],
            "g": [("suspension_fl", 2.0)],
        })
    msgs = err.value.problems
    assert len(msgs) == 7
    assert "`groups['a']`: no force element named 'nope'" in msgs[0]
    assert "component of cartesian element 'suspension_fl' must be one of (0, 1, 2), got 3" in msgs[1]
    assert "member ('suspension_fl', 2) is listed twice" in msgs[2]
    assert "`groups['d']` must be a non-empty sequence" in msgs[3]
    assert "each member must be a tuple (element name, component), got ['suspension_fl', 2]" in msgs[4]
    assert "got None" in msgs[5]
    assert "must be one of (0, 1, 2), got 2.0" in msgs[6]
    with pytest.raises(InputError, match="`groups` must be a mapping"):
        damping_derivatives(bm, lin_k, [("suspension_fl", 2)])
    one = asm.bind(_one(p, 0), inputs=inputs)
    with pytest.raises(InputError, match=r"`lin` must be a linearisation of `bm` .*\(1, 54, n_f\)\), "
                                         r"got a basis of shape \(3, 54, 34\)"):
        damping_derivatives(one, lin_k, {"d3": [("suspension_fl", 2)]})


def test_damping_derivatives_refuse_other_elements():
    # An actuator (a Python callable) and a nonlinear spring law have no damping coefficient.
    m = pendulum()
    m.add_force(mb.Actuator(m.bodies[0], (0.0, 0.0, 0.0), force=lambda t, P, V: -0.1 * V,
                            name="drag"))
    m.add_force(mb.SpringDamper(m.ground, (0.0, 0.0, -2.0), m.bodies[0], (0.0, 0.0, -0.5),
                                law=lambda d, v: 10.0 * d + v ** 3, name="cubic"))
    bm = m.assemble().bind()
    lin = mb.linearize(bm)
    with pytest.raises(InputError) as err:
        damping_derivatives(bm, lin, {"c": [("drag", None), ("cubic", None)]})
    assert "element 'drag' is of kind 'actuator'" in err.value.problems[0]
    assert "spring-damper 'cubic' has a nonlinear law" in err.value.problems[1]
