"""The compiled RK4 path (method="rk4-numba") against the numpy RK4 path, its oracle.

Both run the same algorithm (RK4 on the index-1 form, then the mass-weighted projection),
so they agree to round-off, with one documented exception: the numpy path iterates the
position projection until the *batch's* worst sample is below ``projection_tol``, the
kernel each sample on its own (so that a sample's result does not depend on the batch it
is in). With the default tolerance 1e-10 m the accepted states may then differ by up to
the tolerance, which the stiff tyres (190 kN/m on 40 kg) amplify to ~1e-8 relative in the
accelerations. The batched comparisons therefore use ``projection_tol=1e-13``, where both
projections converge fully and only round-off (~1e-12 relative) is left; single-sample
runs, where the two rules coincide, are compared at the default tolerance.
"""

import itertools

import numpy as np
import pytest

from robustmbs import multibody as mb
from robustmbs.errors import InputError
from robustmbs.models import quarter_car
from robustmbs.multibody import _kernel

DT = 1.0 / 512.0


def _rel(a, b):
    """Largest difference relative to the largest magnitude of the oracle channel."""
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _compare(res_k, res_n, tol, skip=()):
    assert res_k.stats["kernel"] == "numba"
    assert np.array_equal(res_k.status, res_n.status)
    for key, ref in res_n.data.items():
        if key.startswith("reaction_") or key in skip:
            continue
        assert key in res_k.data, key
        assert _rel(res_k.data[key], ref) < tol, (key, _rel(res_k.data[key], ref))


def _road(S, n, seed, scale=0.01):
    rng = np.random.default_rng(seed)
    # a rough but smooth random road: white noise integrated twice, 1 cm scale
    x = np.cumsum(np.cumsum(rng.standard_normal((S, n)), axis=1), axis=1)
    x -= x[:, :1]
    return scale * x / np.max(np.abs(x))


@pytest.fixture(scope="module")
def vehicle_batch(varied_vehicle):
    """Reference vehicle, 3 samples (conftest.varied_vehicle) on rough roads."""
    veh, asm, p = varied_vehicle
    S, n = p.n_samples, 400
    inputs = {name: mb.Signal(_road(S, n, k), dt=DT) for k, name in enumerate(veh.inputs)}
    return veh, asm, p, inputs


def test_vehicle_batch_equals_numpy(vehicle_batch):
    # Oracle: the numpy rk4 path; 0.5 s from the static equilibrium on a rough road.
    # Tolerance 1e-9 relative on every channel: round-off only (see the module notes).
    veh, _asm, p, inputs = vehicle_batch
    kw = dict(t_end=0.5, dt=DT, params=p, inputs=inputs, initial="equilibrium",
              points=veh.observation_points, reactions=True, projection_tol=1e-13)
    rk = mb.simulate(veh.model, method="rk4-numba", **kw)
    rn = mb.simulate(veh.model, method="rk4", **kw)
    _compare(rk, rn, 1e-9)
    assert np.all(rk.ok)
    # the samples really differ (so a mix-up of samples would be caught)
    acc = rk.point("P1", "acc")[:, :, 2]
    assert np.min(np.abs(acc[0] - acc[1]).max()) > 1e-2
    assert rk.constraint_drift["position"].max() < 1e-12


def test_vehicle_default_tolerance_single_sample(vehicle_batch):
    # One sample: both projection rules coincide, so even at the default projection
    # tolerance the two paths agree to round-off (1e-9 relative).
    veh, asm, _p, inputs = vehicle_batch
    p1 = asm.parameters(1)
    p1.set_body("body", mass=1380.0, com_offset=(0.04, -0.03, 0.015))
    inp1 = {k: mb.Signal(s.values[1], dt=DT) for k, s in inputs.items()}
    kw = dict(t_end=0.25, dt=DT, params=p1, inputs=inp1, initial="equilibrium",
              points=veh.observation_points, bodies=["body", "seat_rl"])
    _compare(mb.simulate(veh.model, method="rk4-numba", **kw),
             mb.simulate(veh.model, method="rk4", **kw), 1e-9)


def test_batch_equals_per_sample_loop(vehicle_batch):
    # Oracle: the kernel itself, one sample at a time (and the numpy path at the default
    # tolerance would not give this): a sample's result must not depend on its batch.
    # Exact equality is expected (same operations in the same order), threads or not.
    veh, asm, p, inputs = vehicle_batch
    kw = dict(t_end=0.2, dt=DT, initial="equilibrium", points=veh.observation_points)
    batch = mb.simulate(veh.model, method="rk4-numba", params=p, inputs=inputs, **kw)
    for s in range(p.n_samples):
        ps = asm.parameters(1)
        for name in ("mass", "inertia", "com_offset"):
            getattr(ps, name)[:] = getattr(p, name)[s:s + 1]
        for table in ("spring", "cartesian", "bushing"):
            for key, arr in getattr(p, table).items():
                getattr(ps, table)[key][:] = arr[s:s + 1]
        inp = {k: mb.Signal(sig.values[s], dt=DT) for k, sig in inputs.items()}
        one = mb.simulate(veh.model, method="rk4-numba", params=ps, inputs=inp, **kw)
        for key, arr in batch.data.items():
            np.testing.assert_array_equal(one.data[key][0], arr[s], err_msg=key)


def test_samples_sharing_a_road_share_the_massless_bodies_motion(vehicle_batch):
    # The designs of a study's sample share its road: the kernel computes the road
    # followers' motion once per group of samples with bit-equal drive and rows
    # (_kernel._groups). Oracle: each sample run alone, where it is its own group; exact
    # equality is expected (the same operations on the same numbers).
    veh, asm, _p, inputs = vehicle_batch
    damper, scales = veh.suspension_dampers[0], [0.4, 1.1, 0.6, 0.6]
    p = asm.parameters(4)
    kind, k = asm.element_index(damper)
    nominal = getattr(p, kind)["damping"][0, k].copy()
    dampings = [c * nominal for c in scales]
    p.set_element(damper, damping=np.stack(dampings))
    road = {k: s.values[0] for k, s in inputs.items()}
    other = {k: s.values[1] for k, s in inputs.items()}
    third = {k: s.values[2] for k, s in inputs.items()}
    rows = [road, other, road, third]  # samples 0 and 2 share a road; 1 and 3 differ
    batch_in = {k: mb.Signal(np.stack([r[k] for r in rows]), dt=DT) for k in veh.inputs}
    bm = asm.bind(p, inputs=batch_in)
    _, _, KN, _ = _kernel._pack(bm)
    f, df, ddf = _kernel._drive_arrays(bm, np.arange(5) * DT)
    order, gstart = _kernel._groups(KN, f, df, ddf)
    groups = [sorted(order[a:b].tolist()) for a, b in itertools.pairwise(gstart)]
    assert sorted(groups) == [[0, 2], [1], [3]]
    kw = dict(t_end=0.4, dt=DT, initial="equilibrium", points=veh.observation_points)
    batch = mb.simulate(veh.model, method="rk4-numba", params=p, inputs=batch_in, **kw)
    assert np.all(batch.ok)
    for s in range(4):
        ps = asm.parameters(1)
        ps.set_element(damper, damping=[dampings[s]])
        inp = {k: mb.Signal(rows[s][k], dt=DT) for k in veh.inputs}
        one = mb.simulate(veh.model, method="rk4-numba", params=ps, inputs=inp, **kw)
        for key, arr in batch.data.items():
            np.testing.assert_array_equal(one.data[key][0], arr[s], err_msg=key)
    # the two samples of the shared road really differ (their dampers do)
    acc = batch.point("P1", "acc")[:, :, 2]
    assert np.abs(acc[0] - acc[2]).max() > 1e-3


def test_groups_split_for_threads_and_compare_bits():
    # _groups: equal bits group (NaN included: the same inputs give the same motion), a group
    # larger than max_size is cut so that a batch on one road still uses every thread, and
    # _split balances the samples over the threads without cutting a group.
    KN = (None,) * 4 + tuple(np.zeros((6, 2, 3)) for _ in range(4))
    f = np.zeros((6, 5, 1))
    f[:, 2, 0] = np.nan
    f[5, 3, 0] = 1.0  # sample 5 on its own road
    order, gstart = _kernel._groups(KN, f, f.copy(), f.copy())
    assert gstart.tolist() == [0, 5, 6] and order.tolist() == [0, 1, 2, 3, 4, 5]
    order, gstart = _kernel._groups(KN, f, f.copy(), f.copy(), max_size=3)
    assert gstart.tolist() == [0, 3, 5, 6]
    assert _kernel._split(gstart, 2).tolist() == [0, 1, 3]
    assert _kernel._split(gstart, 1).tolist() == [0, 3]
    # equal positions but another velocity (the digest sees only f): not the same motion
    df = f.copy()
    df[4, 1, 0] = 2.0
    order, gstart = _kernel._groups(KN, f, df, f.copy())
    assert gstart.tolist() == [0, 4, 5, 6] and order.tolist() == [0, 1, 2, 3, 4, 5]


def test_a_group_stops_where_its_motion_fails(vehicle_batch, monkeypatch):
    # End to end: a non-finite drive value at a mid-step point (made in the drive arrays,
    # which Signal itself refuses) fails the followers' Newton there, and every sample of
    # that group stops there (the kernel's STATUS_KINEMATICS, a failed sample to simulate)
    # at t = (n + 1/2) h, the message naming the massless bodies; the sample on another road
    # runs on, equal to its run alone.
    veh, asm, _p, inputs = vehicle_batch
    p = asm.parameters(3)
    rows = [0, 0, 1]
    batch_in = {k: mb.Signal(s.values[rows], dt=DT) for k, s in inputs.items()}
    drive = _kernel._drive_arrays

    def broken(bm, tt):
        f, df, ddf = drive(bm, tt)
        if bm.n_samples == 3:
            f[:2, 41] = np.nan  # the mid-step point of step 20, samples 0 and 1
        return f, df, ddf

    monkeypatch.setattr(_kernel, "_drive_arrays", broken)
    kw = dict(t_end=0.1, dt=DT, initial="equilibrium", points=veh.observation_points)
    res = mb.simulate(veh.model, method="rk4-numba", params=p, inputs=batch_in, **kw)
    assert res.status.tolist() == [1, 1, 0]
    for s in (0, 1):
        assert "massless bodies did not converge at t = 0.0400391 s" in res.message[s]
    one = mb.simulate(veh.model, method="rk4-numba", params=asm.parameters(1),
                      inputs={k: mb.Signal(s.values[1], dt=DT) for k, s in inputs.items()}, **kw)
    np.testing.assert_array_equal(res.data["r"][2], one.data["r"][0])


def test_kinematics_table_reports_the_first_failing_point(vehicle_batch):
    # The motion table of a chunk stops at the first point where the followers' Newton
    # fails (a non-finite drive value here, which Signal itself refuses, so the drive
    # arrays are edited: a NaN residual must count as not converged), the point from which
    # _steps stops every sample of the group with status 2 (STATUS_KINEMATICS).
    _veh, asm, p, inputs = vehicle_batch
    bm = asm.bind(p, inputs=inputs)
    _, _, KN, _ = _kernel._pack(bm)
    f, df, ddf = _kernel._drive_arrays(bm, np.arange(9) * 0.5 * DT)
    KNs = KN[:4] + tuple(x[0] for x in KN[4:8]) + KN[8:]
    tab = tuple(np.zeros((9, bm.nk, 3, 3) if q == 1 else (9, bm.nk, 3)) for q in range(6))
    assert _kernel._kin_table(bm.nb, KNs, f[0], df[0], ddf[0], _kernel._kin_wk(bm.nb, KNs), tab) == 9
    f[0, 5, 0] = np.nan
    assert _kernel._kin_table(bm.nb, KNs, f[0], df[0], ddf[0], _kernel._kin_wk(bm.nb, KNs), tab) == 5


def test_kinematics_of_massless_bodies_equal_numpy(vehicle_batch):
    # Oracle: BoundModel.kinematics (numpy Newton + 6x6 solves) at 7 times; same algorithm,
    # round-off only: 1e-12 absolute on positions [m], 1e-9 on velocities/accelerations.
    _veh, asm, p, inputs = vehicle_batch
    bm = asm.bind(p, inputs=inputs)
    t = np.linspace(0.0, 0.7, 7)
    kin = bm.kinematics(*bm.drive(t))
    r, R, v, W, a, al = _kernel.kinematics_numba(bm, t)
    np.testing.assert_allclose(r, kin.r, rtol=0, atol=1e-12)
    np.testing.assert_allclose(R, kin.R, rtol=0, atol=1e-12)
    for got, ref in ((v, kin.v), (W, kin.W), (a, kin.a), (al, kin.alpha)):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * (1 + np.max(np.abs(ref))))


def _double_pendulum():
    m = mb.Model(gravity=(0, 0, -9.81))
    a = m.add_body("a", 2.0, np.diag([0.02, 0.15, 0.15]), (0.5, 0, 0))
    b = m.add_body("b", 1.0, np.diag([0.01, 0.08, 0.09]), (1.5, 0, 0.1),
                   angular_velocity=(0.3, 0.0, 0.2))
    m.add_joint(mb.Revolute(m.ground, a, (0, 0, 0), (0, 1, 0), name="hinge"))
    m.add_joint(mb.Spherical(a, b, (1.0, 0, 0), name="ball"))
    m.add_force(mb.SpringDamper(m.ground, (0.0, 0.0, 1.0), b, (1.5, 0.0, 0.1), stiffness=30.0,
                                damping=0.5, name="spring"))
    return m


def test_pendulum_equals_numpy():
    # Oracle: numpy rk4. A revolute arm carrying a ball-jointed 3D pendulum and a
    # point-to-point spring: dot1 and dot2 rows on ground-body and body-body pairs, large
    # rotations; 2 samples with different masses. 1e-9 relative: round-off (module notes).
    m = _double_pendulum()
    asm = m.assemble()
    p = asm.parameters(2)
    p.set_body("b", mass=[1.0, 1.7])
    p.set_element("spring", stiffness=[30.0, 10.0])
    # 300 steps of 2 ms (the numpy oracle's 1000 steps of 1 ms took 10 s): the arm still
    # swings through 1.5 m, and the agreement is round-off at any length
    kw = dict(t_end=0.6, dt=2e-3, params=p, points={"tip": ("b", (2.0, 0.0, 0.1))},
              reactions=True, projection_tol=1e-13)
    rk = mb.simulate(m, method="rk4-numba", **kw)
    _compare(rk, mb.simulate(m, method="rk4", **kw), 1e-9)
    # a large motion really happened
    assert np.ptp(rk.position("b")[:, :, 2]) > 0.3


def test_bushing_free_body_equals_numpy():
    # Oracle: numpy rk4. A spinning body held only by a 6x6 bushing (no joints: the
    # unconstrained branch of the kernel; rotation-vector coupling in the bushing).
    m = mb.Model(gravity=(0, 0, -9.81))
    body = m.add_body("block", 3.0, np.diag([0.05, 0.08, 0.1]), (0, 0, 0.2),
                      angular_velocity=(1.0, -2.0, 3.0), velocity=(0.1, 0.0, 0.2))
    K = np.diag([2e3, 3e3, 4e3, 20.0, 30.0, 40.0])
    K[0, 4] = K[4, 0] = 10.0
    m.add_force(mb.BushingSpringDamper(m.ground, body, (0, 0, 0.2), stiffness=K,
                                       damping=0.01 * K, name="mount"))
    kw = dict(t_end=0.5, dt=1e-3, points={"corner": ("block", (0.1, 0.1, 0.3))})
    rk = mb.simulate(m, method="rk4-numba", **kw)
    _compare(rk, mb.simulate(m, method="rk4", **kw), 1e-9)


def test_quarter_car_equals_numpy():
    # Oracle: numpy rk4 on the quarter car (point-to-point springs, a massless road
    # follower driven by a Signal), one sample, default projection tolerance.
    qc = quarter_car(tyre_damping=100.0)
    road = mb.Signal(_road(1, 600, 7, scale=0.02)[0], dt=DT)
    kw = dict(t_end=1.0, dt=DT, inputs={qc.input: road}, initial="equilibrium")
    rk = mb.simulate(qc.model, method="rk4-numba", **kw)
    rn = mb.simulate(qc.model, method="rk4", **kw)
    _compare(rk, rn, 1e-9)
    assert rk.position("sprung").shape == rn.position("sprung").shape


def test_fallback_to_numpy_is_reported():
    # Elements given by Python callables cannot run compiled: the numpy path runs and
    # stats say why. Energies run compiled (tests/multibody/test_compiled_outputs.py).
    m = _double_pendulum()
    m.add_force(mb.Actuator(m.bodies[0], (0.5, 0, 0), force=lambda t, P, V: -0.1 * V,
                            name="drag"))
    res = mb.simulate(m, method="rk4-numba", t_end=0.01, dt=1e-3)
    assert res.stats["kernel"].startswith("numpy (fallback: actuator 'drag'")
    res = mb.simulate(_double_pendulum(), method="rk4-numba", t_end=0.01, dt=1e-3, energies=True)
    assert res.stats["kernel"] == "numba"
    assert np.all(np.isfinite(res.energy()))


def test_joint_friction_falls_back_to_numpy():
    # Coulomb friction in a joint needs the reactions (a fixed point in the numpy path):
    # the kernel does not compile it and says so, and the numpy result is returned.
    m = mb.Model(gravity=(0, 0, -9.81))
    arm = m.add_body("arm", 1.0, np.diag([1e-3] * 3), (1, 0, 0))
    hinge = m.add_joint(mb.Revolute(m.ground, arm, (0, 0, 0), (0, 1, 0), name="hinge"))
    m.add_force(mb.JointFriction(hinge, 0.2, radius=0.01, name="pin"))
    kw = dict(t_end=0.05, dt=1e-3)
    res = mb.simulate(m, method="rk4-numba", **kw)
    assert res.stats["kernel"].startswith("numpy (fallback: joint friction 'pin'")
    np.testing.assert_array_equal(res.position("arm"), mb.simulate(m, method="rk4", **kw).position("arm"))


def test_diverged_sample_is_flagged_alone():
    # A sample with an absurdly stiff spring (|lambda| h >> 2.8) blows up the explicit
    # scheme; it gets status 1 and a message, the other sample is untouched (equal to a
    # run without the bad sample to round-off).
    m = _double_pendulum()
    asm = m.assemble()
    p = asm.parameters(2)
    p.set_element("spring", stiffness=[30.0, 3e9])
    res = mb.simulate(m, method="rk4-numba", t_end=0.2, dt=1e-3, params=p)
    assert res.status.tolist() == [0, 1]
    assert "sample 1 diverged" in res.message[1] and "rk4-numba" in res.message[1]
    assert np.all(np.isnan(res.data["r"][1]))
    good = mb.simulate(m, method="rk4-numba", t_end=0.2, dt=1e-3, params=asm.parameters(1))
    np.testing.assert_array_equal(res.data["r"][0], good.data["r"][0])


def test_bad_input_names_argument():
    with pytest.raises(InputError, match=r"`method` must be one of .*'rk4-numba'.*got 'rk4-numbaa'"):
        mb.simulate(_double_pendulum(), method="rk4-numbaa", t_end=0.1, dt=1e-3)
    with pytest.raises(InputError, match="dt"):
        mb.simulate(_double_pendulum(), method="rk4-numba", t_end=0.1, dt=-1e-3)


def test_time_loop_compiled_without_reference_counting():
    # Performance guard, not numerics: the functions of the time loop allocate nothing and
    # are compiled without numba's reference counting (each array argument, tuple element
    # or view otherwise costs an atomic increment/decrement pair: measured a third of the
    # kernel's time); the allocating entry points keep it.
    for fn in (_kernel._steps, _kernel._accelerations, _kernel._project, _kernel._kinematics,
               _kernel._row, _kernel._forces, _kernel._cterms, _kernel._schur):
        assert fn.targetoptions.get("_nrt") is False, fn.__name__
    for fn in (_kernel._kin_wk, _kernel._batch_chunk):
        assert fn.targetoptions.get("_nrt", True) is not False, fn.__name__
