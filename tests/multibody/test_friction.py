"""Coulomb friction in revolute and prismatic joints (JointFriction), against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import simpson

from robustmbs import multibody as mb
from robustmbs.errors import InputError, ModelError

G = 9.81


# -- a block on a slope: stick or slip -------------------------------------------------------
THETA = math.radians(30.0)
DOWN = np.array([math.cos(THETA), 0.0, -math.sin(THETA)])
MU_SLOPE = np.array([0.0, 0.2, 0.8])  # frictionless, slip (tan 30 deg = 0.577 > 0.2), stick
V_REG_SLOPE = 1e-2  # m/s
T_SLOPE = 0.5


@pytest.fixture(scope="module")
def slope():
    # Two identical blocks, one in a joint (ground, block), one in (block, ground): the two
    # sign conventions of the friction force must give the same motion.
    m = mb.Model(gravity=(0, 0, -G))
    a = m.add_body("a", mass=2.0, inertia=np.diag([0.01] * 3), position=(0, 0, 0))
    b = m.add_body("b", mass=2.0, inertia=np.diag([0.01] * 3), position=(0, 1, 0))
    ja = m.add_joint(mb.Prismatic(m.ground, a, point=(0, 0, 0), axis=DOWN))
    jb = m.add_joint(mb.Prismatic(b, m.ground, point=(0, 1, 0), axis=DOWN))
    fa = m.add_force(mb.JointFriction(ja, mu=0.3, v_reg=V_REG_SLOPE))
    fb = m.add_force(mb.JointFriction(jb, mu=0.3, v_reg=V_REG_SLOPE))
    asm = m.assemble()
    params = asm.parameters(len(MU_SLOPE))
    params.set_element(fa.name, mu=MU_SLOPE)
    params.set_element(fb.name, mu=MU_SLOPE)
    # RK4 is stable while mu N / (m v_reg) h < 2.78: 680 1/s * 2e-3 s = 1.4
    res = mb.simulate(asm, params=params, t_end=T_SLOPE, dt=2e-3, reactions=True)
    return res, ja, jb


def test_block_on_a_slope_slides_by_the_closed_form(slope):
    res, _, _ = slope
    assert np.all(res.ok)
    x = res.position("a") @ DOWN
    acc = G * (math.sin(THETA) - MU_SLOPE * math.cos(THETA))
    exact = 0.5 * acc * T_SLOPE**2
    # Frictionless: x = g sin(theta) t^2 / 2, which RK4 integrates exactly (round-off only).
    assert abs(x[0, -1] - exact[0]) < 1e-12
    # Sliding (mu = 0.2): the regularised friction mu N tanh(v / v_reg) is smaller than mu N,
    # so the block runs ahead of x(t) = g (sin - mu cos) t^2 / 2, by at most dv t where
    # dv = mu g cos(theta) * int (1 - tanh(a t / v_reg)) dt = mu g cos(theta) v_reg ln 2 / a
    # is the velocity it gains while the friction builds up (the true velocity exceeds a t,
    # so this bounds the integral): 1.8 mm here, on 0.40 m.
    ahead = x[1, -1] - exact[1]
    bound = MU_SLOPE[1] * G * math.cos(THETA) * V_REG_SLOPE * math.log(2.0) / acc[1] * T_SLOPE
    assert 0.0 < ahead <= bound
    assert ahead > 0.5 * bound  # and the bound is not vacuous: the excess is of that order


def test_block_on_a_slope_sticks_with_the_creep_of_the_regularisation(slope):
    res, _, _ = slope
    x = res.position("a") @ DOWN
    v = res.velocity("a") @ DOWN
    # Stuck (mu = 0.8 > tan 30 deg): the exact law holds the block; the regularised one lets
    # it creep at v_c = v_reg artanh(tan(theta) / mu), where the friction balances the
    # weight. The transient decays at mu g cos(theta) (1 - (tan/mu)^2) / v_reg = 330 1/s, so
    # at t = 0.5 s v equals v_c to round-off (1e-9 relative allows for RK4's error), and the
    # distance crept is below v_c t.
    v_c = V_REG_SLOPE * math.atanh(math.tan(THETA) / MU_SLOPE[2])
    assert v[2, -1] == pytest.approx(v_c, rel=1e-9)
    assert 0.0 < x[2, -1] <= v_c * T_SLOPE
    assert x[2, -1] < 0.02 * (x[1, -1])  # a creep, not a slide


def test_block_on_a_slope_normal_reaction_and_both_joint_orders(slope):
    res, ja, jb = slope
    # The normal reaction is m g cos(theta) whatever the friction (the friction acts along
    # the guide through the centre of mass, so the fixed point converges at once).
    for joint in (ja, jb):
        F, _ = res.reaction(joint.name)
        assert np.allclose(np.linalg.norm(F, axis=-1), 2.0 * G * math.cos(THETA), rtol=1e-12)
    # The block in the (block, ground) joint moves like the one in (ground, block).
    xa = res.position("a") @ DOWN
    xb = res.position("b") @ DOWN
    assert np.allclose(xa, xb, rtol=0, atol=1e-12)
    assert res.bound.friction.stats["max_iterations"] == 1
    assert max(res.constraint_drift["position"]) < 1e-10


# -- a block dragged by a moving massless carriage --------------------------------------------
def test_block_on_a_conveyor_catches_up_with_the_closed_form_lag():
    # A massless carriage moves at V along x; a block resting on it (prismatic joint along
    # x) is dragged by friction: exact Coulomb law, acceleration mu g until it moves with
    # the carriage at t = V / (mu g), and then x = V t - V^2 / (2 mu g). With tanh(w / v_reg)
    # for the slip speed w, the block lags further by the integral of w (coth(w / v_reg) - 1)
    # dw / (mu g) over w in (0, V), which tends to v_reg^2 pi^2 / (12 mu g) for V >> v_reg
    # (exponentially small remainder): a closed form of the regularised model. Both sides of
    # the joint are tried: carriage as body i and as body j (the massless body's side of the
    # row then gives the force). RK4 with h = 2e-3 s on the 10 ms transient: relative error
    # below 1e-4 of the lag, taken as the tolerance.
    V, mu, v_reg, T = 0.5, 0.5, 0.05, 0.4
    m = mb.Model(gravity=(0, 0, -G))
    cart = m.add_body("cart", mass=0.0, position=(0, 0, 0))
    m.add_joint(mb.Prismatic(m.ground, cart, point=(0, 0, 0), axis=(1, 0, 0)))
    m.add_joint(mb.Driving(m.ground, cart, point=(0, 0, 0), axis=(1, 0, 0),
                           motion=mb.FunctionMotion(lambda t: V * t, lambda t: V + 0 * t, lambda t: 0 * t)))
    c = m.add_body("c", mass=1.0, inertia=np.diag([0.01] * 3), position=(0, 0, 0.1))
    d = m.add_body("d", mass=1.0, inertia=np.diag([0.01] * 3), position=(0, 0, 0.2))
    jc = m.add_joint(mb.Prismatic(cart, c, point=(0, 0, 0.1), axis=(1, 0, 0)))
    jd = m.add_joint(mb.Prismatic(d, cart, point=(0, 0, 0.2), axis=(1, 0, 0)))
    m.add_force(mb.JointFriction(jc, mu=mu, v_reg=v_reg))
    m.add_force(mb.JointFriction(jd, mu=mu, v_reg=v_reg))
    res = mb.simulate(m, t_end=T, dt=2e-3)
    lag = math.pi**2 * v_reg**2 / (12 * mu * G)
    exact = V * T - V**2 / (2 * mu * G)
    for body in (c, d):
        x = res.position(body.name)[-1, 0]
        assert exact - x == pytest.approx(lag, rel=1e-3)
        assert res.velocity(body.name)[-1, 0] == pytest.approx(V, rel=1e-9)


# -- a pendulum losing energy in its pin -------------------------------------------------------
def _pendulum(mu=0.3, radius=0.05, v_reg=1e-2):
    m = mb.Model(gravity=(0, 0, -G))
    arm = m.add_body("arm", mass=1.0, inertia=np.diag([0.02] * 3), position=(0.5, 0, 0))
    pin = m.add_joint(mb.Revolute(m.ground, arm, point=(0, 0, 0), axis=(0, 1, 0)))
    fr = m.add_force(mb.JointFriction(pin, mu=mu, radius=radius, v_reg=v_reg))
    return m, pin, fr


def test_pendulum_loses_energy_at_the_friction_power():
    # dE/dt = -mu r N |omega| tanh(|omega| / v_reg), N the radial pin reaction, released from
    # the horizontal: compared over 1 s (half a swing) with E(0) - E(T) from the energies.
    # Tolerances: (1) the time integral of the power on the 5 ms output grid (Simpson) across
    # the reversal of omega, where |omega| has a corner: error below mu r N |alpha| h^2 / 4
    # = 2e-5 J (the frictionless sample shows RK4's own energy error, 1e-8 J); (2) the plain
    # Coulomb power mu r N |omega| exceeds the regularised one by at most
    # max_x x (1 - tanh x) v_reg mu r N = 0.28 v_reg mu r N at each instant.
    mu, r, v_reg, T, h = 0.3, 0.05, 1e-2, 1.0, 5e-3
    m, pin, fr = _pendulum(mu, r, v_reg)
    asm = m.assemble()
    params = asm.parameters(2)
    mus = np.array([0.0, mu])
    params.set_element(fr.name, mu=mus)
    res = mb.simulate(asm, params=params, t_end=T, dt=h, reactions=True, energies=True)
    E = res.energy()
    F, _ = res.reaction(pin.name)
    N = np.linalg.norm(F[..., [0, 2]], axis=-1)  # perpendicular to the axis y
    omega = np.abs(res.angular_velocity("arm")[..., 1])
    power = mus[:, None] * r * N * omega * np.tanh(omega / v_reg)
    lost = E[:, 0] - E[:, -1]
    predicted = simpson(power, x=res.t)
    assert abs(lost[0]) < 1e-7
    alpha = np.max(np.abs(np.gradient(omega[1], res.t)))
    assert abs(lost[1] - predicted[1]) < mu * r * N[1].max() * alpha * h**2 / 4
    assert lost[1] > 0.5  # friction took a sizeable share of the 4.9 J drop
    coulomb = simpson(mu * r * N[1] * omega[1], x=res.t)
    assert 0.0 <= coulomb - predicted[1] <= 0.28 * v_reg * mu * r * N[1].max() * T
    # kappa ~ mu r m d / J_O = 0.03: about log(1e-12) / log(0.03) = 8 iterations
    assert 5 <= res.bound.friction.stats["max_iterations"] <= 10


def test_the_energy_balance_counts_the_friction_work():
    # E + W_diss - W_in = E(0) with friction's power (mu r N tanh(s / v_reg) s, N from each
    # RK4 stage's multipliers) in W_diss: the balance closes to RK4's error (the frictionless
    # sample's, 1e-8 J over this swing), not to the ~0.5 J friction takes
    mu, r, v_reg = 0.3, 0.05, 1e-2
    m, _, fr = _pendulum(mu, r, v_reg)
    asm = m.assemble()
    params = asm.parameters(2)
    params.set_element(fr.name, mu=np.array([0.0, mu]))
    res = mb.simulate(asm, params=params, t_end=1.0, dt=5e-3, energies=True)
    lost = res.energy("total")[:, 0] - res.energy("total")[:, -1]
    assert lost[1] > 0.5 and abs(res.energy("dissipated")[0, -1]) < 1e-12
    assert res.energy("dissipated")[1, -1] == pytest.approx(lost[1], rel=1e-6)
    assert np.max(np.abs(res.energy("balance"))) < 1e-6 * lost[1]


def test_fixed_point_equals_the_applied_torque_it_implies():
    # Oracle: the same pendulum without friction, with the friction torque that the fixed
    # point reports (-mu r N tanh(omega / v_reg) about the axis, N from its multipliers)
    # applied as an external torque: the accelerations must agree to the iteration's
    # tolerance (1e-12 relative on N; 1e-10 on the accelerations leaves room for rounding).
    mu, r, v_reg = 0.4, 0.1, 1e-2
    m, _, _ = _pendulum(mu, r, v_reg)
    asm = m.assemble()
    bm = asm.bind(asm.parameters(1))
    st = bm.reference_state()
    drive = tuple(x[0] for x in bm.drive(np.array([0.0])))
    kin = bm.kinematics(*drive)
    st.w[:] = (0.0, 2.0, 0.0)
    st.v[:] = (0.0, 0.0, -1.0)  # omega x r for the arm's centre of mass at (0.5, 0, 0)
    st, _, _ = bm.project(st, kin, drive)
    a, dw, lam = bm.accelerations(0.0, st, kin, drive)
    F, _ = bm.joint_reactions(st, kin, lam)
    N = float(np.linalg.norm(F[0, 0, [0, 2]]))
    omega = float(st.w[0, 0, 1])
    torque = np.array([0.0, -mu * r * N * math.tanh(omega / v_reg), 0.0])

    m2 = mb.Model(gravity=(0, 0, -G))
    arm2 = m2.add_body("arm", mass=1.0, inertia=np.diag([0.02] * 3), position=(0.5, 0, 0))
    m2.add_joint(mb.Revolute(m2.ground, arm2, point=(0, 0, 0), axis=(0, 1, 0)))
    m2.add_force(mb.Actuator(arm2, point=(0.5, 0, 0), torque=torque))
    bm2 = m2.assemble().bind()
    a2, dw2, lam2 = bm2.accelerations(0.0, st, kin, drive)
    assert np.allclose(a, a2, rtol=1e-10, atol=1e-12)
    assert np.allclose(dw, dw2, rtol=1e-10, atol=1e-12)
    assert np.allclose(lam, lam2, rtol=1e-10, atol=1e-12)
    assert abs(torque[1]) > 0.05  # a real friction torque: 0.4 * 0.1 * 2.1 N


def test_self_locking_sample_fails_instead_of_returning_a_wrong_answer():
    # A pin of 50 m radius on a 0.5 m arm: kappa = mu r m d / J_O ~ 90 > 1, no fixed point
    # (self-locking); that sample gets NaN accelerations, the other is unaffected.
    m, _, fr = _pendulum(mu=1.0, radius=50.0)
    asm = m.assemble()
    params = asm.parameters(2)
    params.set_element(fr.name, mu=[0.0, 1.0])
    bm = asm.bind(params)
    st = bm.reference_state()
    drive = tuple(x[0] for x in bm.drive(np.array([0.0])))
    kin = bm.kinematics(*drive)
    st.w[:] = (0.0, 2.0, 0.0)
    st, _, _ = bm.project(st, kin, drive)
    a, _, _ = bm.accelerations(0.0, st, kin, drive)
    assert np.all(np.isfinite(a[0])) and np.all(np.isnan(a[1]))
    assert bm.friction.stats["not_converged"] == 1


def test_friction_at_rest_leaves_the_static_equilibrium_unchanged():
    # No sliding, no friction: the equilibrium of the block on the slope held by a spring
    # is the frictionless one, and the fast kernel is not used for a model with friction.
    m = mb.Model(gravity=(0, 0, -G))
    blk = m.add_body("blk", mass=2.0, inertia=np.diag([0.01] * 3), position=(0, 0, 0))
    j = m.add_joint(mb.Prismatic(m.ground, blk, point=(0, 0, 0), axis=DOWN))
    m.add_force(mb.SpringDamper(m.ground, -DOWN, blk, (0, 0, 0), stiffness=1000.0))
    m.add_force(mb.JointFriction(j, mu=0.5, v_reg=1e-3))
    bm = m.assemble().bind()
    eq = mb.static_equilibrium(bm)
    x = float(eq.state.r[0, 0] @ DOWN)
    assert x == pytest.approx(2.0 * G * math.sin(THETA) / 1000.0, rel=1e-8)
    res = mb.simulate(m, t_end=2e-3, dt=1e-3, method="rk4-numba")
    assert res.stats["kernel"].startswith("numpy (fallback: joint friction")


# -- bad input ---------------------------------------------------------------------------------
def test_bad_friction_elements_are_refused():
    m, pin, _ = _pendulum()
    arm = m.body("arm")
    ball = mb.Spherical(m.ground, arm, point=(0, 0, 0))
    with pytest.raises(InputError, match="`joint` of a JointFriction must be a Revolute or Prismatic"):
        mb.JointFriction(ball, mu=0.1)
    with pytest.raises(InputError, match=r"`mu` of friction element 'f' must be finite and >= 0 \[-\], got -0.1"):
        mb.JointFriction(pin, mu=-0.1, radius=0.01, name="f")
    with pytest.raises(InputError, match=r"`radius` of friction element 'f' must be given .* got None"):
        mb.JointFriction(pin, mu=0.1, name="f")
    with pytest.raises(InputError, match=r"`v_reg` of friction element 'f' must be finite and > 0 \[rad/s\], got 0"):
        mb.JointFriction(pin, mu=0.1, radius=0.01, v_reg=0, name="f")
    slider = mb.Prismatic(m.ground, arm, point=(0, 0, 0), axis=(1, 0, 0))
    with pytest.raises(InputError, match="`radius` of friction element 'f' applies to revolute joints only"):
        mb.JointFriction(slider, mu=0.1, radius=0.01, name="f")


def test_friction_in_a_joint_outside_the_model_or_twice_is_refused():
    m, pin, _ = _pendulum()
    other = mb.Revolute(m.ground, m.body("arm"), point=(0, 0, 0), axis=(0, 1, 0), name="other")
    m.add_force(mb.JointFriction(other, mu=0.1, radius=0.01))
    m.add_force(mb.JointFriction(pin, mu=0.1, radius=0.01, name="again"))
    with pytest.raises(ModelError) as err:
        m.assemble()
    text = str(err.value)
    assert "acts in joint 'other', which is not in model" in text
    assert f"joint '{pin.name}' has two friction elements" in text


def test_bad_per_sample_friction_coefficients_are_refused():
    m, _, fr = _pendulum()
    asm = m.assemble()
    params = asm.parameters(3)
    params.set_element(fr.name, mu=[0.1, -0.2, 0.3])
    bad = rf"`mu` of friction element '{fr.name}' must be finite and >= 0, got -0.2 \(sample 1\)"
    with pytest.raises(InputError, match=bad):
        asm.bind(params)
    with pytest.raises(InputError, match=rf"'{fr.name}' has no parameter 'stiffness'; expected one of \['mu'\]"):
        params.set_element(fr.name, stiffness=1.0)
    with pytest.raises(InputError, match="must broadcast to shape"):
        params.set_element(fr.name, mu=[0.1, 0.2])
