"""Uncertain joints and internal forces in a case (issue 6): ``[uncertainty.joints]`` and
``[uncertainty.elements]`` of the case file (docs/tutorials/cases.md), their germs in the case's
ParameterSpace, their values in the per-sample Parameters, and their effect on G through the
frequency path. The case is the embedded reference study with tables added."""

from __future__ import annotations

import math
import textwrap
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from robustmbs import multibody as mb
from robustmbs.errors import InputError
from robustmbs.stochastic import RandomDirection
from robustmbs.study import (
    build_case,
    default_config,
    load_config,
    parameter_space,
    propagate,
    sample_parameters,
    validate_config,
)
from robustmbs.study._case import case_of
from robustmbs.study._case_frequency import linear_arrays

SUSPENSION = [f"suspension_joint_{w}" for w in ("fl", "fr", "rl", "rr")]
Z = np.array([0.0, 0.0, 1.0])
SPEED = 6.0  # m/s, about the calibrated speed; fixed so that no calibration runs


def _config(joints=None, elements=None, *, vehicle=True):
    """The reference study with joint tables ``joints`` and element tables ``elements`` added
    (after its own ``tyre_*``); ``vehicle=False`` sets the reference study's own
    hyperparameters (bodies, tyres) to 0."""
    data = default_config().model_dump()
    data["execution"] = {"executor": "serial"}
    u = data["uncertainty"]
    if not vehicle:
        u["bodies"] = {pattern: {} for pattern in u["bodies"]}
        u["elements"]["tyre_*"] = {"components": [2]}
    if joints is not None:
        u["joints"] = joints
    if elements is not None:
        u["elements"] = {**u["elements"], **elements}
    return validate_config(data)


def _case(cfg):
    return case_of(cfg)  # cached per config: the tests below share the built models


ON = _config(joints={"suspension_joint_*": {"axis_dispersion": 0.05, "point_halfwidth": [0.01, 0.01, 0.005]}},
             elements={"suspension_*": {"stiffness_cov": 0.1}, "cushion_*": {"stiffness_cov": 0.1}})


def _tilt(axes: np.ndarray) -> np.ndarray:
    """Angle [rad] between unit vectors (..., 3) and the vertical, accurate near 0."""
    return np.arctan2(np.linalg.norm(np.cross(axes, Z), axis=-1), axes @ Z)


def _rotation(p: np.ndarray) -> np.ndarray:
    """Rotation matrices (S, 3, 3) of unit Euler parameters (S, 4), scalar first."""
    p0, p1, p2, p3 = p.T
    return np.stack([
        np.stack([1 - 2 * (p2**2 + p3**2), 2 * (p1 * p2 - p0 * p3), 2 * (p1 * p3 + p0 * p2)], -1),
        np.stack([2 * (p1 * p2 + p0 * p3), 1 - 2 * (p1**2 + p3**2), 2 * (p2 * p3 - p0 * p1)], -1),
        np.stack([2 * (p1 * p3 - p0 * p2), 2 * (p2 * p3 + p0 * p1), 1 - 2 * (p1**2 + p2**2)], -1),
    ], -2)


def _write(tmp_path: Path, tables: str) -> Path:
    """A case file: the embedded reference study with ``tables`` appended (TOML lets a table
    be declared after others)."""
    reference = resources.files("robustmbs.study").joinpath("reference_study.toml").read_text("utf-8")
    p = tmp_path / "study.toml"
    p.write_text(reference + textwrap.dedent(tables), "utf-8")
    return p


# -- the case file ---------------------------------------------------------------------------
def test_tables_parse_and_enter_the_parameter_space(tmp_path):
    cfg = load_config(_write(tmp_path, """
        [uncertainty.joints."suspension_joint_f*"]
        axis_dispersion = 0.02
        [uncertainty.joints."suspension_joint_r*"]
        axis_dispersion = 0.03
        point_halfwidth = 0.004
        [uncertainty.elements."cushion_*"]
        stiffness_cov = 0.2
        """))
    u = cfg.uncertainty
    assert u.joints["suspension_joint_f*"].axis_dispersion == 0.02
    assert u.joints["suspension_joint_r*"].point_halfwidth == (0.004, 0.004, 0.004)
    assert u.elements["cushion_*"].stiffness_cov == 0.2
    case = build_case(cfg)
    hyper = parameter_space(case).hyperparameters()
    assert hyper["axis_suspension_joint_fl.dispersion"] == 0.02
    assert hyper["axis_suspension_joint_rr.dispersion"] == 0.03
    assert hyper["point_suspension_joint_rl.halfwidth"] == [0.004] * 3
    assert "point_suspension_joint_fl.halfwidth" not in hyper  # 0: nominal, no germs
    # a cushion corner: 20 kN/m horizontally, 15 kN/m vertically (REFERENCE_VEHICLE.md)
    assert hyper["stiffnessx_cushion_fl_0.mean"] == 20000.0 and hyper["stiffnessz_cushion_fl_0.mean"] == 15000.0
    assert hyper["stiffnessz_cushion_rr_3.cov"] == 0.2
    # the level scales them like the vehicle's own hyperparameters
    half = parameter_space(case, 0.5).hyperparameters()
    assert half["axis_suspension_joint_rr.dispersion"] == 0.015 and half["stiffnessz_cushion_fl_0.cov"] == 0.1


def test_the_reference_study_keeps_them_off():
    # The embedded case has no joint, suspension or cushion tables, and tables at 0 add no
    # germs: the reference study's germs (58) are unchanged either way.
    cfg = default_config()
    assert cfg.uncertainty.joints == {} and list(cfg.uncertainty.elements) == ["tyre_*"]
    assert parameter_space(_case(cfg)).n_germs == 58
    zero = _config(joints={"suspension_joint_*": {"axis_dispersion": 0.0, "point_halfwidth": 0.0}},
                   elements={"suspension_*": {"stiffness_cov": 0.0}, "cushion_*": {"stiffness_cov": 0.0}})
    assert parameter_space(_case(zero)).n_germs == 58
    # on: 4 axes (2 germs) and 4 points (3), 4 suspension springs (vertical only) and 16
    # cushions (3 axes each)
    assert parameter_space(_case(ON)).n_germs == 58 + 4 * 2 + 4 * 3 + 4 + 16 * 3


def test_bad_values_are_listed_with_their_place(tmp_path):
    p = _write(tmp_path, """
        [uncertainty.joints."suspension_joint_f*"]
        axis_dispersion = 0.7
        point_halfwidth = -1.0
        [uncertainty.elements."cushion_*"]
        stiffness_cov = 1.2
        mass_cov = 0.1
        """)
    with pytest.raises(InputError) as err:
        load_config(p)
    msg = str(err.value)
    assert "4 problems" in msg
    assert "`uncertainty.joints.suspension_joint_f*.axis_dispersion`: Input should be less than or equal to 0.5" in msg
    assert "`uncertainty.joints.suspension_joint_f*.point_halfwidth`: must be >= 0 m" in msg
    assert "`uncertainty.elements.cushion_*.stiffness_cov`: Input should be less than 1, got 1.2" in msg
    assert "`uncertainty.elements.cushion_*.mass_cov`: unknown key" in msg


def test_names_are_checked_against_the_model(tmp_path):
    # The file's shape is valid; its names are checked when the case is built, every problem
    # at once: a pattern matching no joint lists the joints, an uncertain parameter that a
    # design variable also sets is refused (d3 sets the suspensions' vertical damping).
    cfg = load_config(_write(tmp_path, """
        [uncertainty.joints."suspension_jont_*"]
        axis_dispersion = 0.01
        [uncertainty.elements."suspension_*"]
        damping_cov = 0.1
        """))
    with pytest.raises(InputError) as err:
        build_case(cfg)
    msg = str(err.value)
    joints = [j.name for j in _case(default_config()).model.joints]
    assert (f"`uncertainty.joints.suspension_jont_*`: joint 'suspension_jont_*' matches no joint of the model; "
            f"its joints: {joints}") in msg
    assert ("`design.variables[0] (d3).targets[0]`: the damping of 'suspension_fl' is also uncertain in "
            "[uncertainty.elements]; give the design variable its own `cov` instead") in msg
    # their stiffness is not a design variable: no clash
    ok = load_config(_write(tmp_path, '[uncertainty.elements."suspension_*"]\nstiffness_cov = 0.1\n'))
    assert [w[1] for w in build_case(ok)._laws if w[0] == "element"][-4:] == [
        f"stiffnessz_suspension_{w}" for w in ("fl", "fr", "rl", "rr")]


def test_a_joint_without_an_axis_refuses_axis_dispersion(tmp_path):
    # A ball joint has a point and no axis: an axis dispersion on it is refused, its point
    # half-width accepted. The model: the shaker rig of docs/tutorials/cases.md with a lid on a ball.
    (tmp_path / "ball_rig.py").write_text(textwrap.dedent("""
        import numpy as np
        from robustmbs import multibody as mb

        def rig():
            m = mb.Model(gravity=(0, 0, -9.81), name="rig")
            box = m.add_body("box", 50.0, np.eye(3), (0, 0, 0.3))
            lid = m.add_body("lid", 2.0, 0.01 * np.eye(3), (0, 0, 0.5))
            table = m.add_body("table", 0.0, position=(0, 0, 0))
            m.add_joint(mb.Prismatic(m.ground, table, (0, 0, 0), (0, 0, 1), name="table_guide"))
            m.add_joint(mb.Driving(m.ground, table, (0, 0, 0), (0, 0, 1), "shaker", name="table_drive"))
            m.add_joint(mb.Prismatic(m.ground, box, (0, 0, 0.3), (0, 0, 1), name="box_guide"))
            m.add_joint(mb.Spherical(box, lid, (0, 0, 0.4), name="lid_ball"))
            m.add_force(mb.SpringDamper(table, (0, 0, 0), box, (0, 0, 0.3), stiffness=2e4, damping=200.0,
                                        name="isolator"))
            return m
        """), "utf-8")
    data = {
        "model": {"factory": "ball_rig:rig"},
        "excitation": {"kind": "psd", "inputs": ["shaker"], "f": [1.0, 50.0], "psd": [1e-8, 1e-8]},
        "design": {"variables": [{"name": "c", "init": 200.0, "lower": 20.0, "upper": 2000.0,
                                  "targets": [{"element": "isolator", "quantity": "damping"}]}]},
        "performance": [{"name": "vib", "body": "box", "weighting": "none"}],
    }
    with pytest.raises(InputError) as err:
        build_case(validate_config({**data, "uncertainty": {"joints": {"*": {"axis_dispersion": 0.01}}}}),
                   base_dir=tmp_path)
    msg = str(err.value)
    assert "`uncertainty.joints.*`: joint 'lid_ball' has no axis (spherical)" in msg
    assert "box_guide" not in msg and "table_guide" not in msg  # the prismatic joints have one
    case = build_case(validate_config({**data, "uncertainty": {"joints": {"lid_ball": {"point_halfwidth": 0.001}}}}),
                      base_dir=tmp_path)
    assert [w[:2] for w in case._laws] == [("joint_point", "point_lid_ball")]


def test_overlaps_and_levels_are_refused():
    cfg = _config(joints={"suspension_joint_*": {}, "suspension_joint_fl": {"axis_dispersion": 0.01}},
                  elements={"tyre_f*": {"stiffness_cov": 0.1}})
    with pytest.raises(InputError) as err:
        build_case(cfg)
    msg = str(err.value)
    assert "joint 'suspension_joint_fl' is matched by both 'suspension_joint_*' and 'suspension_joint_fl'" in msg
    # the reference study's own tyre table already holds the tyres
    assert "element 'tyre_fl' is matched by both 'tyre_*' and 'tyre_f*'" in msg
    assert "element 'tyre_rl'" not in msg
    # every robustness level times the dispersion must stay within RandomDirection's 0.5 rad
    data = default_config().model_dump()
    data["uncertainty"]["joints"] = {"suspension_joint_*": {"axis_dispersion": 0.3}}
    data["uncertainty"]["elements"]["cushion_*"] = {"stiffness_cov": 0.6}
    with pytest.raises(InputError) as err:
        validate_config(data)
    msg = str(err.value)
    assert ("`budget.robustness_levels[4]` = 2 scales `uncertainty.joints.suspension_joint_*.axis_dispersion` "
            "= 0.3 to 0.6, which must be <= 0.5") in msg
    assert "`uncertainty.elements.cushion_*.stiffness_cov` = 0.6 to 1.2, which must be < 1" in msg
    data["budget"]["robustness_levels"] = [0.0, 1.0, 1.5]
    assert validate_config(data).uncertainty.joints["suspension_joint_*"].axis_dispersion == 0.3


# -- the sampled parameters ---------------------------------------------------------------
def test_sampled_axes_are_unit_vectors_with_the_requested_dispersion():
    # Reference: the closed forms of RandomDirection (mean tilt sigma sqrt(pi/2), mean square
    # tilt 2 sigma^2) on 2000 samples per joint; tolerance 4 standard errors of the means.
    x = parameter_space(_case(ON)).sample(ON.seed, np.arange(2000))
    law = RandomDirection(Z, 0.05)
    tilts = []
    for name in SUSPENSION:
        a = x[f"axis_{name}"]
        assert np.allclose(np.linalg.norm(a, axis=1), 1.0, rtol=0, atol=1e-15)
        t = _tilt(a)
        for v, expected in ((t, law.mean_angle), (t**2, 2 * law.dispersion**2)):
            assert abs(v.mean() - expected) < 4 * v.std(ddof=1) / math.sqrt(v.size)
        tilts.append(t)
    # each joint independent: sample correlation of the tilts ~ N(0, 1/n); 4 sigma
    assert np.all(np.abs(np.corrcoef(tilts)[np.triu_indices(4, 1)]) < 4 / math.sqrt(2000))
    # the level scales the rotation vector: the tilt exactly (to rounding)
    half = parameter_space(_case(ON), 0.5).sample(ON.seed, np.arange(50))
    assert np.allclose(_tilt(half[f"axis_{SUSPENSION[0]}"]), 0.5 * tilts[0][:50], rtol=1e-12, atol=1e-15)
    # switching them on leaves the vehicle's own samples as they were (its germs come first)
    off = parameter_space(_case(default_config())).sample(ON.seed, np.arange(50))
    for key in ("stiffnessz_tyre_fl", "dampingz_tyre_rr", "body.inertia", "seat_rl.mass"):
        assert np.array_equal(off[key], x[key][:50])


def test_parameters_carry_the_sampled_geometry_and_stiffness():
    case = _case(ON)
    params, mult = sample_parameters(case, [3, 4, 5], 1.0, repeat=2)
    assert np.array_equal(mult, np.ones((6, 2)))  # d3, d5 deterministic
    x = parameter_space(case).sample(ON.seed, [3, 4, 5])
    asm = case.asm
    for name in SUSPENSION:
        k = asm.joint_index(name)
        assert np.array_equal(params.joint_axis[:, k], np.tile(x[f"axis_{name}"], (2, 1)))
        assert np.array_equal(params.joint_point[:, k], np.tile(x[f"point_{name}"], (2, 1)))
    _, k = asm.element_index("suspension_rl")
    assert np.array_equal(params.cartesian["stiffness"][:3, k], np.stack(
        [np.zeros(3), np.zeros(3), x["stiffnessz_suspension_rl"]], axis=1))  # no lateral stiffness: stays 0
    _, k = asm.element_index("cushion_fr_2")
    assert np.array_equal(params.cartesian["stiffness"][3:, k], np.stack(
        [x["stiffnessx_cushion_fr_2"], x["stiffnessy_cushion_fr_2"], x["stiffnessz_cushion_fr_2"]], axis=1))


@pytest.fixture(scope="module")
def equilibrium_on():
    case = _case(ON)
    params, _ = sample_parameters(case, np.arange(8), 1.0)
    asm = case.asm
    bm = asm.bind(params, inputs={n: mb.Signal(np.zeros(4), 1.0) for n in asm.input_names})
    return params, asm, bm, mb.static_equilibrium(bm)


def test_constraints_hold_at_the_static_equilibrium_of_every_sample(equilibrium_on):
    # Reference: the constraint equations themselves (phi = 0). Tolerance: the projection
    # tolerance of the equilibrium, 1e-10, with room for rounding.
    params, asm, bm, eq = equilibrium_on
    drive = tuple(v[0] for v in bm.drive(np.array([eq.t])))
    pos, vel = bm.constraint_residuals(eq.state, bm.kinematics(*drive), drive)
    assert np.all(pos < 1e-10) and np.all(vel < 1e-10)
    # Each wheel has sunk along its own sampled axis: in the body frame its displacement from
    # the reference configuration is parallel to the axis (a prismatic joint, axis fixed in
    # the body; the relative rotation is locked). Tolerance: the same 1e-10 on a ~0.1 m travel.
    b = asm.body_index("body")
    R_b = _rotation(eq.state.p[:, b])
    # the body's frame origin: its centre of mass is offset by the sampled com (body frame)
    o_b = eq.state.r[:, b] - np.einsum("sij,sj->si", R_b, params.com_offset[:, b])
    for name in SUSPENSION:
        w = asm.body_index("wheel_" + name[-2:])
        rel = np.einsum("sji,sj->si", R_b, eq.state.r[:, w] - o_b) - (asm.ref_r[w] - asm.ref_r[b])
        travel = np.linalg.norm(rel, axis=1)
        assert np.all(travel > 0.02)
        axis = params.joint_axis[:, asm.joint_index(name)]
        assert np.max(np.linalg.norm(np.cross(rel, axis), axis=1) / travel) < 1e-9


def test_affine_damping_holds_with_uncertain_joints_and_stiffness():
    # Reference: the linearisation at the other design itself (linear_arrays without slopes:
    # a new equilibrium and linearisation), as tests/study/test_cases.py does for the general
    # route. Joint geometry and stiffness do not involve the velocities, so C and Dv stay
    # affine in (d3, d5); the gap is the finite differences of the linearisations (eps = 1e-6:
    # round-off ~1e-16 / eps), far below 1e-7 relative.
    case = _case(ON)
    assert case.affine
    params, mult = sample_parameters(case, [0, 1], 1.0)
    d0 = case.d_init
    base = linear_arrays(case, params.copy(), mult, d0, slopes=True)
    d = np.array([700.0, 1500.0])
    direct = linear_arrays(case, params.copy(), mult, d, slopes=False)
    C = base["C"] + sum((d[k] - d0[k]) * base[f"C_{k}"] for k in range(case.n_d))
    Dv = base["Dv"] + sum((d[k] - d0[k]) * base[f"Dv_{k}"] for k in range(case.n_d))
    assert np.max(np.abs(C - direct["C"])) < 1e-7 * np.max(np.abs(direct["C"]))
    for g in range(case.n_g):  # G1, G2: the seats' vertical accelerations
        assert np.max(np.abs(Dv[:, g] - direct["Dv"][:, g])) < 1e-7 * np.max(np.abs(direct["Dv"][:, g]))
    assert np.max(np.abs(direct["K"] - base["K"])) < 1e-6 * np.max(np.abs(base["K"]))


# -- G ------------------------------------------------------------------------------------
N = 24


@pytest.fixture(scope="module")
def G_off():
    return propagate(_config(), n_samples=N, speed=SPEED).G


def test_zero_dispersion_gives_the_reference_samples_bit_for_bit(G_off):
    # Reference: the reference study's own samples (no tables). Hyperparameters at 0 add no
    # germs; at level 0 the laws give the nominal axes, points and stiffnesses exactly.
    zero = _config(joints={"suspension_joint_*": {"axis_dispersion": 0.0, "point_halfwidth": 0.0}},
                   elements={"suspension_*": {"stiffness_cov": 0.0}, "cushion_*": {"stiffness_cov": 0.0}})
    assert np.array_equal(propagate(zero, n_samples=4, speed=SPEED).G, G_off[:4])
    p_on, _ = sample_parameters(_case(ON), [0, 1], 0.0)
    p_ref, _ = sample_parameters(_case(_config()), [0, 1], 0.0)
    for a, b in ((p_on.joint_axis, p_ref.joint_axis), (p_on.joint_point, p_ref.joint_point),
                 (p_on.cartesian["stiffness"], p_ref.cartesian["stiffness"]), (p_on.mass, p_ref.mass)):
        assert np.array_equal(a, b)


def test_tilted_suspension_axes_change_G(G_off):
    # With common random numbers (the same vehicle germs), each sample's G moves. A tilt
    # lets the wheel travel partly along the tyre's horizontal stiffness (100 kN/m), which
    # adds about k_h sin^2(tilt) to the suspension's vertical stiffness (22-24 kN/m): a
    # stiffer ride, so G rises on average. Reference: G off, paired; 4 standard errors of the
    # paired mean difference.
    G = propagate(_config(joints={"suspension_joint_*": {"axis_dispersion": 0.1}}), n_samples=N, speed=SPEED).G
    dG = G - G_off
    assert np.all(dG != 0.0)
    assert np.all(dG.mean(axis=0) > 4 * dG.std(axis=0, ddof=1) / math.sqrt(N)), dG.mean(axis=0)
    assert not np.array_equal(G.var(axis=0), G_off.var(axis=0))


def test_the_point_of_a_prismatic_joint_does_not_move_G(G_off):
    # A prismatic joint locks the relative rotation, so shifting its point shifts the line by
    # a vector fixed in both bodies: the same relative motion. Reference: G off; tolerance
    # the Newton tolerance of the static equilibrium (1e-8 relative; 2.5e-10 seen).
    G = propagate(_config(joints={"suspension_joint_*": {"point_halfwidth": 0.02}}), n_samples=4, speed=SPEED).G
    assert np.allclose(G, G_off[:4], rtol=1e-8, atol=0)


def test_uncertain_stiffness_adds_variance():
    # With the vehicle's own parameters deterministic (their hyperparameters 0), G off has
    # variance 0 exactly (every sample the nominal model); uncertain suspension and cushion
    # stiffnesses (the cushion's set the seat modes, 4-5 Hz, in the Wk band) make it positive.
    off = propagate(_config(vehicle=False), n_samples=6, speed=SPEED).G
    assert np.all(off == off[0])
    on = propagate(_config(elements={"suspension_*": {"stiffness_cov": 0.2}, "cushion_*": {"stiffness_cov": 0.2}},
                           vehicle=False), n_samples=6, speed=SPEED).G
    assert np.all(on.var(axis=0, ddof=1) > 0)
    # a 20 % spread of the stiffnesses moves G by a few percent, not by orders of magnitude
    assert np.all(np.abs(on / off[0] - 1.0).max(axis=0) > 0.01)
    assert np.all(np.abs(on / off[0] - 1.0).max(axis=0) < 0.5)
