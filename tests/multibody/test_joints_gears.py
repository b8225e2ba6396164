"""Distance joints, gear pairs and racks and pinions against closed forms and an independent
integration; the compiled path against the numpy path (issue 13)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from robustmbs import multibody as mb
from robustmbs.errors import InputError, ModelError

G = 9.81


def _angle_z(p: np.ndarray) -> np.ndarray:
    """Unwrapped rotation about z of Euler parameters (..., n_t, 4) of a body turning about z."""
    return np.unwrap(2 * np.arctan2(p[..., 3], p[..., 0]), axis=-1)


# --- distance ----------------------------------------------------------------------------
def _distance_pendulum(L: float, th0: float) -> mb.Model:
    m = mb.Model(gravity=(0, 0, -G))
    bob = m.add_body("bob", 1.0, np.diag([1e-3, 2e-3, 3e-3]),
                     (L * np.sin(th0), 0.0, -L * np.cos(th0)))
    m.add_joint(mb.Distance(m.ground, (0, 0, 0), bob, bob.position, name="rod"))
    return m


def test_distance_pendulum_is_the_mathematical_pendulum():
    """A body hung by a distance joint through its centre of mass: its centre swings as
    theta'' = -(g/L) sin(theta) (independent integration, 60 degrees: far from linear) and
    the rod's tension is m (g cos(theta) + L theta'^2); the body's rotation stays free."""
    L, th0 = 0.7, np.pi / 3
    # the reactions are evaluated on the output grid: every 10th step keeps the test fast
    res = mb.simulate(_distance_pendulum(L, th0), method="rk4-numba", t_end=1.5, dt=1e-3,
                      save_every=10, reactions=True)
    assert res.stats["kernel"] == "numba"
    ref = solve_ivp(lambda t, y: (y[1], -G / L * np.sin(y[0])), (0, 1.5), (th0, 0.0),
                    t_eval=res.t, rtol=1e-12, atol=1e-12)
    th, om = ref.y
    want = np.stack([L * np.sin(th), np.zeros_like(th), -L * np.cos(th)], -1)
    r = res.position("bob")
    assert np.max(np.abs(r - want)) < 1e-8
    F, T = res.reaction("rod")
    tension = G * np.cos(th) + L * om**2
    # the force on the bob pulls it to the pivot, along -r / L
    np.testing.assert_allclose(F, -tension[:, None] * want / L, atol=1e-7)
    assert np.max(np.abs(T)) < 1e-9  # no torque about the bob's point
    assert np.max(np.abs(res.multipliers()[:, 0] - tension)) < 1e-7


def test_distance_refuses_coincident_points_and_zero_length():
    m = mb.Model()
    b = m.add_body("b", 1.0, np.eye(3), (1, 0, 0))
    with pytest.raises(InputError, match="coincide"):
        mb.Distance(m.ground, (1, 0, 0), b, (1, 0, 0), name="d")
    for length in (0.0, -1.0, float("inf"), "1.0", True):  # -1 said '>= 0', '1.0' was taken
        with pytest.raises(InputError, match="`length` of joint 'd' must be a finite number > 0 m"):
            mb.Distance(m.ground, (0, 0, 0), b, (1, 0, 0), length=length, name="d")
    assert mb.Distance(m.ground, (0, 0, 0), b, (1, 0, 0), length=np.float32(0.5), name="d").length == 0.5


# --- gears -------------------------------------------------------------------------------
JA, JB = 0.05, 0.2  # kg m^2 about the gears' axes
TEETH = (12, 30)


def _gears(*, internal: bool = False, torque: float = 2.0, flip_b: bool = False) -> mb.Model:
    m = mb.Model(gravity=(0, 0, -G))
    a = m.add_body("A", 2.0, np.diag([0.3, 0.3, JA]), (0, 0, 0))
    b = m.add_body("B", 3.0, np.diag([0.4, 0.4, JB]), (0.3, 0, 0))
    ja = m.add_joint(mb.Revolute(m.ground, a, (0, 0, 0), (0, 0, 1), name="ja"))
    # a joint may have its gear as body i: the angle is the gear's about the axis either way
    jb = m.add_joint(mb.Revolute(b, m.ground, (0.3, 0, 0), (0, 0, -1 if flip_b else 1),
                                 name="jb"))
    m.add_joint(mb.Gear(ja, jb, *TEETH, internal=internal, name="mesh"))
    m.add_force(mb.AppliedLoad(a, (0, 0, 0), torque=(0, 0, torque), name="motor"))
    return m


@pytest.mark.parametrize("internal", [False, True])
def test_gear_pair_reflected_inertia_and_ratio_over_many_turns(internal):
    """A constant torque on gear a: alpha_a = tau / (J_a + ratio^2 J_b), the ratio held to
    1e-9 rad while gear a turns 7.8 times (through every wrap of its angle), the mesh torque
    on gear b equal to J_b alpha_b."""
    tau, ratio = 2.0, TEETH[0] / TEETH[1] * (1 if internal else -1)
    gear = _gears(internal=internal, torque=tau).joints[-1]
    assert gear.ratio == pytest.approx(ratio)
    res = mb.simulate(_gears(internal=internal, torque=tau), method="rk4-numba", t_end=2.0,
                      dt=1e-3, save_every=10, reactions=True)
    assert res.stats["kernel"] == "numba"
    th_a, th_b = _angle_z(res.orientation("A")), _angle_z(res.orientation("B"))
    alpha = tau / (JA + ratio**2 * JB)
    np.testing.assert_allclose(th_a, 0.5 * alpha * res.t**2, rtol=1e-8, atol=1e-12)
    assert th_a[-1] > 7.5 * 2 * np.pi
    assert np.max(np.abs(th_b - ratio * th_a)) < 1e-9
    _, T = res.reaction("mesh")  # the mesh's torque on gear b
    np.testing.assert_allclose(T[1:, 2], JB * ratio * alpha, rtol=1e-7)


def test_gear_angle_of_a_gear_that_is_body_i_of_its_joint():
    """Gear b as body i of its joint with the axis reversed: the same motion."""
    a = mb.simulate(_gears(), method="rk4-numba", t_end=0.5, dt=1e-3)
    b = mb.simulate(_gears(flip_b=True), method="rk4-numba", t_end=0.5, dt=1e-3)
    th_a = _angle_z(a.orientation("A"))
    # about -z the relation reverses the sense: theta_b(-z) = -(12/30) theta_a -> +z: opposite
    np.testing.assert_allclose(_angle_z(b.orientation("B")), TEETH[0] / TEETH[1] * th_a,
                               atol=1e-9)


def test_gear_refuses_moving_carrier_and_bad_teeth():
    m = mb.Model()
    c = m.add_body("carrier", 1.0, np.eye(3))
    a = m.add_body("a", 1.0, np.eye(3))
    b = m.add_body("b", 1.0, np.eye(3), (0.3, 0, 0))
    ja = mb.Revolute(c, a, (0, 0, 0), (0, 0, 1), name="ja")
    jb = mb.Revolute(m.ground, b, (0.3, 0, 0), (0, 0, 1), name="jb")
    with pytest.raises(InputError, match="moving carrier"):
        mb.Gear(ja, jb, 10, 20, name="g")
    ja = mb.Revolute(m.ground, a, (0, 0, 0), (0, 0, 1), name="ja")
    with pytest.raises(InputError, match="`teeth_b` of joint 'g' must be an integer >= 1"):
        mb.Gear(ja, jb, 10, 2.5, name="g")
    with pytest.raises(InputError, match="`joint_b` of joint 'g' must be a Revolute"):
        mb.Gear(ja, mb.Prismatic(m.ground, b, (0, 0, 0), (1, 0, 0)), 10, 20, name="g")
    m.add_joint(ja)
    m.add_joint(mb.Gear(ja, jb, 10, 20, name="g"))  # jb never added
    with pytest.raises(ModelError, match="joint 'jb' of gear 'g' is not in the model"):
        m.assemble()


# --- rack and pinion ---------------------------------------------------------------------
RHO, JP, MR = 0.05, 0.01, 4.0


def _rack(*, tau: float = 3.0, spring: float = 0.0) -> mb.Model:
    """A pinion on the ground (axis y) and a vertical rack (axis z) under gravity."""
    m = mb.Model(gravity=(0, 0, -G))
    p = m.add_body("pinion", 1.0, np.diag([0.02, JP, 0.02]), (0, 0, 0))
    r = m.add_body("rack", MR, np.diag([0.1, 0.1, 0.01]), (RHO, 0, 0))
    jp = m.add_joint(mb.Revolute(m.ground, p, (0, 0, 0), (0, 1, 0), name="jp"))
    jr = m.add_joint(mb.Prismatic(m.ground, r, (RHO, 0, 0), (0, 0, 1), name="jr"))
    m.add_joint(mb.RackPinion(jp, jr, RHO, name="mesh"))
    if tau:
        m.add_force(mb.AppliedLoad(p, (0, 0, 0), torque=(0, tau, 0), name="motor"))
    if spring:
        m.add_force(mb.TorsionalSpringDamper(jp, spring=spring, name="coil"))
    return m


def test_rack_and_pinion_reflected_mass():
    """x = rho theta; the rack's mass reflected to the pinion, gravity on the rack as a
    torque: alpha = (tau - m g rho) / (J_p + m rho^2); the mesh force on the rack is
    m (g + a)."""
    tau = 3.0
    res = mb.simulate(_rack(tau=tau), method="rk4-numba", t_end=1.0, dt=1e-3, save_every=10,
                      reactions=True)
    assert res.stats["kernel"] == "numba"
    th = np.unwrap(2 * np.arctan2(res.orientation("pinion")[:, 2],
                                  res.orientation("pinion")[:, 0]))
    alpha = (tau - MR * G * RHO) / (JP + MR * RHO**2)
    np.testing.assert_allclose(th, 0.5 * alpha * res.t**2, rtol=1e-8, atol=1e-12)
    assert th[-1] > 2 * np.pi  # more than a turn: the wrapped row holds on
    x = res.position("rack")[:, 2]
    assert np.max(np.abs(x - RHO * th)) < 1e-10
    F, _ = res.reaction("mesh")
    np.testing.assert_allclose(F[1:, 2], MR * (G + RHO * alpha), rtol=1e-7)


@pytest.mark.parametrize("radius", [-0.05, 0.0, float("nan"), "0.05", True])
def test_rack_refuses_a_radius_that_is_not_a_positive_number(radius):
    m = _rack(tau=0.0)
    jp, jr = (j for j in m.joints if j.name in ("jp", "jr"))
    with pytest.raises(InputError, match=r"`radius` of joint 'bad' must be a finite number > 0 m"):
        mb.RackPinion(jp, jr, radius, name="bad")


def test_rack_equilibrium_and_linearisation():
    """With a coil spring k on the pinion: equilibrium k theta = -m g rho, and the one mode
    omega^2 = k / (J_p + m rho^2) (the rows in static_equilibrium and linearize)."""
    k = 40.0
    bm = _rack(tau=0.0, spring=k).assemble().bind()
    eq = mb.static_equilibrium(bm)
    rack_z = eq.state.r[0, 1, 2]
    assert rack_z == pytest.approx(RHO * (-MR * G * RHO / k), rel=1e-7)
    lin = mb.linearize(bm, equilibrium=eq)
    assert lin.n_dof == 1
    w2 = lin.K[0, 0, 0] / lin.M[0, 0, 0]
    assert w2 == pytest.approx(k / (JP + MR * RHO**2), rel=1e-5)


# --- the compiled path against numpy -----------------------------------------------------
def _all_three() -> mb.Model:
    """Gear a drives gear b, whose joint is also the pinion of a horizontal rack; a
    pendulum hangs from the rack by a distance joint and swings out of plane."""
    m = _gears(torque=1.5)
    b = m.bodies[[x.name for x in m.bodies].index("B")]
    r = m.add_body("rack", 2.0, np.diag([0.05, 0.05, 0.01]), (0.3, 0.1, 0.0))
    jr = m.add_joint(mb.Prismatic(m.ground, r, (0.3, 0.1, 0.0), (1, 0, 0), name="jr"))
    jb = m.joints[[j.name for j in m.joints].index("jb")]
    m.add_joint(mb.RackPinion(jb, jr, 0.1, name="rp"))
    bob = m.add_body("bob", 0.5, np.diag([1e-3, 1e-3, 1e-3]), (0.5, 0.3, -0.4),
                     velocity=(0, 0.5, 0))
    m.add_joint(mb.Distance(r, (0.3, 0.1, 0.0), bob, (0.5, 0.3, -0.4), name="rod"))
    _ = b
    return m


def test_compiled_equals_numpy():
    model = _all_three()
    a = mb.simulate(model, method="rk4", t_end=0.06, dt=1e-3, reactions=True)
    b = mb.simulate(model, method="rk4-numba", t_end=0.06, dt=1e-3, reactions=True)
    assert b.stats["kernel"] == "numba"
    for key in ("r", "p", "v", "w"):
        scale = max(1.0, float(np.max(np.abs(a.data[key]))))
        assert np.max(np.abs(a.data[key] - b.data[key])) < 1e-9 * scale, key
    lam_a, lam_b = a.multipliers(), b.multipliers()
    assert np.max(np.abs(lam_a - lam_b)) < 1e-9 * np.max(np.abs(lam_a))
    # the bob swings: the test exercises the distance row in 3D, not a resting body
    assert np.ptp(a.position("bob")[:, 1]) > 1e-3
