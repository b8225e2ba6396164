"""Robust-design cases as data: the reference study as a case, a user's own factory, the two
frequency routes, design variables on stiffness, element forces against closed forms, errors.

References and tolerances:

- the embedded reference study against the numbers of the former vehicle-specific study path
  (recorded): the same operations in the same order, so equal bit for bit (no tolerance);
- the general (re-linearising) route against the affine one: the same linear model by two
  computations (closed-form damping slopes vs a new linearisation at each design): equal to
  the linearisation's finite-difference round-off, 1e-8 relative;
- a stiffness design variable against a brute-force rebuild of the model at each design:
  the same samples and linearisation, 1e-12 relative;
- the quarter car's dynamic tyre load against its closed-form frequency response
  (``quarter_car_frf``) integrated by the same quadrature: 1e-7 relative (the
  linearisation's central differences, step 1e-6).
"""

from __future__ import annotations

import dataclasses
import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from robustmbs import design as rd
from robustmbs.errors import InputError
from robustmbs.models import quarter_car_frf
from robustmbs.study import (
    CaseProblem,
    build_case,
    default_config,
    load_config,
    run_study,
    sensitivity,
    validate_config,
)
from robustmbs.study._case import sample_parameters
from robustmbs.study._case_frequency import CaseBank, frequency_rule, linear_arrays

TINY = dict(map_grid=3, map_samples=6, table_samples=8, time_samples=2, time_duration=8.0, time_transient=2.0,
            robustness_levels=(0.0, 1.0), robustness_grid=2, robustness_samples=4, maxfev=12, robustness_maxfev=8,
            sensitivity_samples=8)


def quarter_case(**changes) -> dict:
    """A quarter-car case as a dict (the tables of a TOML file)."""
    data = {
        "name": "quarter car test",
        "seed": 11,
        "model": {"factory": "quarter_car"},
        "uncertainty": {"bodies": {"sprung": {"mass_cov": 0.1}}, "elements": {"tyre": {"stiffness_cov": 0.1}}},
        "excitation": {"kind": "iso8608", "road_class": "C", "speed": 20.0, "tracks": [["road"]]},
        "time": {"duration": 12.0, "transient": 2.0},
        "design": {"variables": [
            {"name": "damping", "init": 1500.0, "lower": 300.0, "upper": 5000.0,
             "targets": [{"element": "suspension", "quantity": "damping"}]}]},
        "performance": [
            {"name": "comfort", "kind": "acceleration", "body": "sprung", "weighting": "Wk"},
            {"name": "tyre_load", "kind": "element_force", "element": "tyre", "weighting": "none", "weight": 1e-6}],
        "solver": {"n_frequencies": 200},
        "budget": {**TINY, "robustness_levels": [0.0, 1.0]},
        "execution": {"executor": "serial"},
    }
    for key, value in changes.items():
        data[key] = value
    return data


def bank_of(case, n: int, level: float = 1.0) -> CaseBank:
    params, mult = sample_parameters(case, np.arange(n), level)
    arrays = linear_arrays(case, params, mult, case.d_init, slopes=case.affine)
    return CaseBank(arrays, np.ones(n, bool), tuple(case.d_init), np.arange(n))


GOLDEN = Path(__file__).parent / "data" / "reference_tiny.json"


@pytest.mark.slow
def test_the_reference_study_gives_the_numbers_of_the_vehicle_specific_path(tmp_path):
    """The embedded reference study through the case path gives, bit for bit, the numbers the
    former vehicle-specific study path gave at the same tiny budget (recorded in
    tests/study/data/reference_tiny.json before that path was removed)."""
    golden = json.loads(GOLDEN.read_text("utf-8"))
    cfg = default_config().with_budget(**golden["budget"], sensitivity_samples=8).with_changes(
        "execution", executor="serial")
    s = run_study(cfg, out=tmp_path / "out", report=False).summary
    assert s["V"] == golden["V"]
    assert s["d_init"] == golden["d_init"] and s["d_opt"] == golden["d_opt"]
    for col in ("init", "opt", "init_time", "opt_time"):
        for key, value in golden[col].items():
            assert s[col][key] == value, (col, key)
    for key, value in golden["robustness"].items():
        assert s["robustness"][key] == value, key
    assert s["design_names"] == ["d3", "d5"] and s["performance_names"] == ["G1", "G2"]


def test_general_route_equals_the_affine_route():
    case = build_case(validate_config(quarter_case()))
    assert case.affine
    general = dataclasses.replace(case, affine=False)
    bank_a, bank_g = bank_of(case, 5), bank_of(general, 5)
    ds = np.array([[1500.0], [400.0], [4200.0]])
    Ga, oka = CaseProblem(case, speed=20.0, bank=lambda lv: bank_a, n_samples=5).performance_batch(ds)
    Gg, okg = CaseProblem(general, speed=20.0, bank=lambda lv: bank_g, n_samples=5).performance_batch(ds)
    assert oka.all() and okg.all()
    np.testing.assert_allclose(Gg, Ga, rtol=1e-8)
    # and the rank-update family of the affine route
    Gr, _ = CaseProblem(case, speed=20.0, bank=lambda lv: bank_a, n_samples=5).performance_batch(ds, rank_update=True)
    np.testing.assert_allclose(Gr, Ga, rtol=1e-9)


def test_stiffness_variable_equals_a_rebuild_of_the_model_at_each_design():
    data = quarter_case()
    data["design"] = {"variables": [
        {"name": "spring_rate", "init": 22000.0, "lower": 10000.0, "upper": 60000.0,
         "targets": [{"element": "suspension", "quantity": "stiffness"}]}]}
    case = build_case(validate_config(data))
    assert not case.affine
    ks = np.array([12000.0, 22000.0, 50000.0])
    prob = CaseProblem(case, speed=20.0, bank=lambda lv: bank_of(case, 6), n_samples=6, scaled=True)
    G, ok = prob.performance_batch(ks[:, None])
    for j, k in enumerate(ks):
        # the same case with the spring rate in the model and a dummy design (the damper at its value)
        d = quarter_case(model={"factory": "quarter_car", "arguments": {"suspension_stiffness": float(k)}})
        ref = build_case(validate_config(d))
        Gr, okr = CaseProblem(ref, speed=20.0, bank=lambda lv, r=ref: bank_of(r, 6), n_samples=6,
                              scaled=True).performance_batch(ref.d_init[None])
        np.testing.assert_allclose(G[j], Gr[0], rtol=1e-12)
        D = rd.robust_cost(G[j], case.target, ok=ok[j]).value
        Dr = rd.robust_cost(Gr[0], ref.target, ok=okr[0]).value
        assert D == pytest.approx(Dr, rel=1e-12)


def test_tyre_load_against_the_closed_form_quarter_car():
    case = build_case(validate_config(quarter_case()))
    prob = CaseProblem(case, speed=20.0, bank=lambda lv: bank_of(case, 1, 0.0), n_samples=1)
    G, ok = prob.performance(case.d_init, 0.0)
    f, w = frequency_rule(case, 20.0)
    h = quarter_car_frf(f, ms=300.0, mu=40.0, ks=22000.0, cs=1500.0, kt=190000.0, ct=0.0)
    force = (190000.0 + 2j * np.pi * f * 0.0) * (1.0 - h["zu"])  # F / z_road, compression positive
    Sr = case.excitation.road.psd_temporal(f, 20.0)
    assert ok[0]
    assert G[0, 1] == pytest.approx(np.sqrt(np.sum(w * np.abs(force) ** 2 * Sr)), rel=1e-7)


def test_a_users_factory_module_through_the_cli(tmp_path):
    from typer.testing import CliRunner

    from robustmbs.cli import app

    (tmp_path / "my_rig.py").write_text(textwrap.dedent('''
        import numpy as np
        from robustmbs import multibody as mb

        def rig(mass=50.0):
            m = mb.Model(gravity=(0, 0, -9.81), name="rig")
            box = m.add_body("box", mass, np.eye(3), (0, 0, 0.3))
            base = m.add_body("table", 0.0, position=(0, 0, 0))
            m.add_joint(mb.Prismatic(m.ground, base, (0, 0, 0), (0, 0, 1), name="table_guide"))
            m.add_joint(mb.Driving(m.ground, base, (0, 0, 0), (0, 0, 1), "shaker", name="table_drive"))
            m.add_joint(mb.Prismatic(m.ground, box, (0, 0, 0.3), (0, 0, 1), name="box_guide"))
            m.add_force(mb.SpringDamper(base, (0, 0, 0), box, (0, 0, 0.3), stiffness=2e4, damping=200.0,
                                        name="isolator"))
            return m
    '''))
    (tmp_path / "rig.toml").write_text(textwrap.dedent('''
        name = "shaker rig"
        seed = 3
        [model]
        factory = "my_rig:rig"
        [uncertainty.bodies.box]
        mass_cov = 0.1
        [excitation]
        kind = "psd"
        inputs = ["shaker"]
        f = [1.0, 50.0]
        psd = [1e-8, 1e-8]
        [time]
        duration = 8.0
        transient = 2.0
        [[design.variables]]
        name = "isolator_damping"
        units = "N s/m"
        init = 200.0
        lower = 20.0
        upper = 2000.0
        targets = [{ element = "isolator", quantity = "damping" }]
        [[performance]]
        name = "box_vibration"
        body = "box"
        weighting = "none"
        [solver]
        n_frequencies = 100
        band = [1.0, 50.0]
        [budget]
        map_grid = 5
        map_samples = 6
        table_samples = 8
        time_samples = 2
        robustness_levels = [0.0, 1.0]
        robustness_grid = 3
        robustness_samples = 4
        maxfev = 12
        robustness_maxfev = 8
        [execution]
        executor = "serial"
    '''))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["study", str(tmp_path / "rig.toml"), "--out", str(out), "--no-report"])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["design_names"] == ["isolator_damping"] and s["performance_names"] == ["box_vibration"]
    assert 20.0 <= s["d_opt"][0] <= 2000.0 and s["opt"]["D"] <= s["init"]["D"] * (1 + 1e-9)
    assert "box_vibration" in (out / "table1.md").read_text()


def test_bad_cases_get_one_error_listing_every_problem(tmp_path):
    data = quarter_case()
    data["design"] = {"variables": [
        {"name": "damping", "init": 9000.0, "lower": 300.0, "upper": 5000.0,
         "targets": [{"element": "suspension*", "quantity": "damping"}]},
        {"name": "k", "init": 1.0, "lower": 5.0, "upper": 2.0,
         "targets": [{"element": "spring", "quantity": "stiffness"}]}]}
    with pytest.raises(InputError) as err:
        validate_config(data)
    msg = str(err.value)
    assert "`init` = 9000 must lie in [300, 5000]" in msg and "inverted interval" in msg
    # names are checked against the model, all at once, with the names that exist
    data = quarter_case()
    data["design"]["variables"][0]["targets"] = [{"element": "no_such_damper", "quantity": "damping"}]
    data["performance"][0]["body"] = "chassis"
    data["uncertainty"]["elements"] = {"tire": {"stiffness_cov": 0.1}}
    with pytest.raises(InputError) as err:
        build_case(validate_config(data))
    msg = str(err.value)
    assert "'no_such_damper' matches no element" in msg and "'suspension'" in msg
    assert "body 'chassis' is not in the model" in msg and "'sprung'" in msg
    assert "'tire' matches no element" in msg
    with pytest.raises(InputError, match=r"module .nowhere_to_be_found. cannot be imported.*ModuleNotFoundError"):
        build_case(validate_config(quarter_case(model={"factory": "nowhere_to_be_found:build"})))
    cal = quarter_case()
    cal["excitation"] = {**cal["excitation"], "speed": "calibrate",
                         "calibration": {"component": "G9", "target": 1.0}}
    with pytest.raises(InputError, match=r"`excitation\.calibration\.component` = .G9. must be one of"):
        validate_config(cal)
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"\xff\xfe binary")
    with pytest.raises(InputError, match="must be UTF-8 text"):
        load_config(bad)


def test_linear_constraints_between_design_variables(tmp_path):
    # Reference: the unconstrained optimum of the quarter car's (damping, spring rate) lies where
    # damping + 0.1 spring_rate > 2500 is violated or not; the constrained optimum must satisfy
    # the constraint (an extreme barrier: inadmissible designs cost +inf) and cost no less than
    # the unconstrained one.
    data = quarter_case()
    data["design"] = {"method": "Nelder-Mead", "variables": [
        {"name": "damping", "init": 1500.0, "lower": 300.0, "upper": 5000.0,
         "targets": [{"element": "suspension", "quantity": "damping"}]},
        {"name": "spring_rate", "init": 22000.0, "lower": 10000.0, "upper": 60000.0,
         "targets": [{"element": "suspension", "quantity": "stiffness"}]}]}
    free = run_study(build_case(validate_config(data)), out=tmp_path / "free", report=False).summary
    d0 = free["d_opt"]
    # a constraint through the initial design that excludes the free optimum
    a = 1.0 if d0[0] + 0.1 * d0[1] < 1500.0 + 2200.0 else -1.0
    bound = a * (1500.0 + 0.1 * 22000.0)
    data["design"]["constraints"] = [{"coefficients": {"damping": a, "spring_rate": 0.1 * a}, "lower": bound}]
    case = build_case(validate_config(data))
    assert not case.admissible([d0])[0] and case.admissible([case.d_init])[0]
    con = run_study(case, out=tmp_path / "con", report=False).summary
    value = a * (con["d_opt"][0] + 0.1 * con["d_opt"][1])
    assert value >= bound - 1e-9 * abs(bound)
    assert con["opt"]["D"] >= free["opt"]["D"] * (1 - 1e-9)
    assert con["case"]["constraints"][0]["lower"] == bound
    bad = dict(data)
    bad["design"] = {**data["design"], "constraints": [{"coefficients": {"dampin": 1.0}, "upper": 0.0}]}
    with pytest.raises(InputError, match=r"name design variables \['dampin'\] that do not exist"):
        validate_config(bad)
    bad["design"] = {**data["design"], "constraints": [{"coefficients": {"damping": 1.0}, "upper": 0.0}]}
    with pytest.raises(InputError, match="the initial design must be admissible"):
        validate_config(bad)


def test_the_time_path_columns_sharpened_by_the_frequency_path(tmp_path):
    # The multi-fidelity columns are robustmbs.design.multifidelity_cost of the study's own
    # samples (study.nc): the time path's G with the frequency path's G on the same samples and
    # on the table's further ones; equal to rounding (1e-12), and labelled in table1.md.
    import xarray as xr

    data = quarter_case()
    data["budget"] = {**data["budget"], "time_samples": 6, "table_samples": 40}
    res = run_study(build_case(validate_config(data)), out=tmp_path / "out", report=False)
    s = res.summary
    assert s["init_mf"]["n_samples"] == 6 and s["init_mf"]["n_extra"] == 34
    with xr.open_dataset(tmp_path / "out" / "study.nc", engine="h5netcdf") as ds:
        scale = np.array([1.0, 1e-3])  # sqrt of the weights 1, 1e-6
        target = np.zeros(2)
        c = rd.multifidelity_cost(ds["G_init_time"].values * scale, ds["G_init"].values[:6] * scale,
                                  ds["G_init"].values[6:] * scale, target)
    assert s["init_mf"]["D"] == pytest.approx(float(c.D.value), rel=1e-12)
    assert s["init_mf"]["D_variance_reduction"] == pytest.approx(float(c.D.variance_reduction), rel=1e-12)
    np.testing.assert_allclose(s["init_mf"]["mean_G"], np.asarray(c.mean_G.value) / scale, rtol=1e-12)
    md = (tmp_path / "out" / "table1.md").read_text("utf-8")
    assert "initial (time, multi-fidelity)" in md and "control variate" in md


def test_sobol_indices_of_the_case_and_an_input_that_cannot_matter():
    # Reference: the unsprung mass's inertia cannot change the quarter car's response (its
    # prismatic guide locks the rotation), so both its indices are zero exactly (its AB rows
    # give the very same model as A); the other two groups share the variance: the total
    # indices are at least the first-order ones within their intervals, and sum to about 1
    # for this additive-ish model (1 within 0.35 at N = 128).

    data = quarter_case()
    data["uncertainty"]["bodies"]["unsprung"] = {"inertia_dispersion": 0.3}
    case = build_case(validate_config(data))
    res = sensitivity(case, n=128, speed=20.0)
    d = res.as_dict(case.performance_names)
    assert set(d["indices"]) == {"comfort", "tyre_load", "D"}
    for comp in ("comfort", "tyre_load", "D"):
        idx = d["indices"][comp]
        assert set(idx) == {"sprung", "unsprung", "stiffness_tyre"}
        assert idx["unsprung"]["first"] == 0.0 and idx["unsprung"]["total"] == 0.0
        assert idx["sprung"]["total"] + idx["stiffness_tyre"]["total"] == pytest.approx(1.0, abs=0.35)
    # the comfort of the quarter car is driven by the sprung mass far more than by the tyre
    assert d["indices"]["comfort"]["sprung"]["total"] > d["indices"]["comfort"]["stiffness_tyre"]["total"]


def test_sensitivity_on_the_general_route_equals_the_affine_route():
    """The general (re-linearising) route evaluates the pick-freeze rows themselves: the same
    indices as the affine route to the two routes' agreement (1e-8, as above). (It once
    redrew the study's Monte Carlo samples instead: every block equal, the indices garbage.)"""
    case = build_case(validate_config(quarter_case()))
    assert case.affine
    general = dataclasses.replace(case, affine=False)
    a = sensitivity(case, n=16, speed=20.0).as_dict(case.performance_names)["indices"]
    g = sensitivity(general, n=16, speed=20.0).as_dict(case.performance_names)["indices"]
    assert a.keys() == g.keys()
    for comp in a:
        for group in a[comp]:
            for kind in ("first", "total"):
                assert g[comp][group][kind] == pytest.approx(a[comp][group][kind], rel=1e-6, abs=1e-9), \
                    (comp, group, kind)


def test_each_samples_inputs_are_in_the_results_beside_its_outputs(tmp_path):
    # Reference: the parameters the study's frequency path used, rebuilt independently from the
    # seed (sample_parameters): equal exactly; the CLI prints and writes the same table.
    from typer.testing import CliRunner

    from robustmbs.cli import app
    from robustmbs.study import load_samples, samples_table

    data = quarter_case()
    case = build_case(validate_config(data))
    run_study(case, out=tmp_path / "out", report=False)
    ds = load_samples(tmp_path / "out")
    n = ds.sizes["sample"]
    params, _ = sample_parameters(case, np.arange(n), 1.0)
    k = case.asm.body_index("sprung")
    np.testing.assert_array_equal(ds["x_sprung_mass"].values, params.mass[:, k])
    np.testing.assert_array_equal(ds["x_sprung_inertia"].values, params.inertia[:, k])
    _, e = case.asm.element_index("tyre")
    np.testing.assert_array_equal(ds["x_stiffness_tyre"].values, params.spring["stiffness"][:, e])
    assert ds["x_sprung_mass"].attrs["units"] == "kg" and ds["x_stiffness_tyre"].attrs["units"] == "N/m"
    assert ds["x_germs"].dims == ("sample", "germ") and str(ds["germ"].values[0]) == "sprung[0]"
    table = samples_table(tmp_path / "out")
    assert table.shape[0] == n and "x_sprung_com[z]" in table.columns and "G_opt[comfort]" in table.columns
    res = CliRunner().invoke(app, ["show", str(tmp_path / "out"), "--samples", "--csv", str(tmp_path / "s.csv")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "s.csv").read_text("utf-8").splitlines()[0].startswith("sample,G_init[comfort]")


def test_random_bushing_matrices_and_joint_friction_from_the_case_file(tmp_path):
    # Reference: the laws' own means (an SG+ random matrix has mean the nominal matrix; a Gamma
    # of mean mu): the sample means over 400 samples within 4 standard errors.
    (tmp_path / "arm_rig.py").write_text(textwrap.dedent('''
        import numpy as np
        from robustmbs import multibody as mb

        def rig():
            m = mb.Model(gravity=(0, 0, -9.81), name="arm on a mount")
            base = m.add_body("base", 0.0, position=(0, 0, 0))
            m.add_joint(mb.Prismatic(m.ground, base, (0, 0, 0), (0, 0, 1), name="base_guide"))
            m.add_joint(mb.Driving(m.ground, base, (0, 0, 0), (0, 0, 1), "floor", name="floor_drive"))
            frame = m.add_body("frame", 20.0, np.diag([0.4, 0.4, 0.4]), (0, 0, 0))
            K = np.diag([2e4, 2e4, 2e4, 500.0, 500.0, 500.0])
            m.add_force(mb.BushingSpringDamper(base, frame, point=(0, 0, 0), stiffness=K, damping=2e-3 * K,
                                               name="mount"))
            arm = m.add_body("arm", 1.0, np.diag([1e-3, 0.03, 0.03]), (0.3, 0, 0.1))
            hinge = m.add_joint(mb.Revolute(frame, arm, point=(0, 0, 0.1), axis=(0, 1, 0), name="hinge"))
            m.add_force(mb.JointFriction(hinge, mu=0.15, radius=0.01, v_reg=0.05, name="pin_friction"))
            return m
    '''))
    data = quarter_case()
    data["model"] = {"factory": "arm_rig:rig"}
    data["uncertainty"] = {"elements": {"mount": {"stiffness_dispersion": 0.2},
                                        "pin_friction": {"friction_cov": 0.3}}}
    data["excitation"] = {"kind": "psd", "inputs": ["floor"], "f": [1.0, 20.0], "psd": [1e-8, 1e-8]}
    data["design"] = {"variables": [{"name": "c", "init": 1.0, "lower": 0.5, "upper": 2.0,
                                     "targets": [{"element": "mount", "quantity": "damping", "component": 0}]}]}
    data["performance"] = [{"name": "frame_vibration", "body": "frame", "weighting": "none"}]
    with pytest.raises(InputError, match=r"'mount' is a bushing element; \['damping_cov'\] do not apply"):
        d = {**data, "uncertainty": {"elements": {"mount": {"damping_cov": 0.1}}}}
        build_case(validate_config(d), tmp_path)
    with pytest.raises(InputError, match="three-axis spring-dampers"):  # a design variable on a bushing
        build_case(validate_config(data), tmp_path)
    data["design"]["variables"][0]["targets"] = [{"joint": "hinge", "quantity": "point_x"}]
    data["design"]["variables"][0].update(init=0.0, lower=-0.01, upper=0.01)
    case = build_case(validate_config(data), tmp_path)
    params, _ = sample_parameters(case, np.arange(400), 1.0)
    _, kb = case.asm.element_index("mount")
    Ks = params.bushing["stiffness"][:, kb]
    K0 = np.diag([2e4, 2e4, 2e4, 500.0, 500.0, 500.0])
    assert np.all(np.linalg.eigvalsh(Ks) > 0) and np.std(Ks[:, 0, 0]) > 0
    se = Ks.std(axis=0) / np.sqrt(400) + 1e-9 * np.abs(K0).max()
    assert np.all(np.abs(Ks.mean(axis=0) - K0) < 4 * se)
    _, kf = case.asm.element_index("pin_friction")
    mu = params.friction["mu"][:, kf]
    assert abs(mu.mean() - 0.15) < 4 * 0.15 * 0.3 / np.sqrt(400) and abs(mu.std() / 0.15 - 0.3) < 0.06
    # the hinge point as a design variable: its x coordinate set in every sample
    from robustmbs.study._case import apply_design

    apply_design(case, params, [0.004])
    assert np.all(params.joint_point[:, case.asm.joint_index("hinge"), 0] == 0.004)


def test_a_weighting_table_and_a_band_of_ones_own():
    # References: (1) a table of the Wk magnitude on 2000 log-spaced points gives Wk's G to the
    # table's interpolation error (1e-4, linear in ln f at steps of 0.0036); (2) a component
    # band [1, 8] Hz gives the trapezoid of the exact PSD on a 20 000-point grid of that band
    # (its error 1e-7), to the rule's 1e-6.
    from robustmbs.comfort import weighted_rms, weighting

    ft = np.geomspace(0.4, 90.0, 2000)
    data = quarter_case()
    data["performance"] = [
        {"name": "wk", "body": "sprung", "weighting": "Wk"},
        {"name": "table", "body": "sprung", "weighting": "table",
         "weighting_table": {"f": ft.tolist(), "gain": weighting(ft, "Wk").tolist()}},
        {"name": "narrow", "body": "sprung", "weighting": "none", "band": [1.0, 8.0]},
    ]
    case = build_case(validate_config(data))
    prob = CaseProblem(case, speed=20.0, bank=lambda lv: bank_of(case, 3), n_samples=3)
    G, ok = prob.performance_batch(case.d_init[None])
    assert ok.all()
    np.testing.assert_allclose(G[0, :, 1], G[0, :, 0], rtol=1e-4)
    f = np.linspace(1.0, 8.0, 20000)
    S = prob.psd(case.d_init[None], 1.0, f)[0, :, 2]
    np.testing.assert_allclose(G[0, :, 2], weighted_rms(f, S, kind=None, band=(1.0, 8.0)), rtol=1e-6)
    bad = quarter_case()
    bad["performance"] = [{"name": "x", "body": "sprung", "weighting": "table"}]
    with pytest.raises(InputError, match="`weighting` = 'table' goes with a `weighting_table`"):
        validate_config(bad)
    bad["performance"] = [{"name": "x", "body": "sprung", "band": [0.1, 200.0]}]
    with pytest.raises(InputError, match=r"`band` \(0.1, 200.0\) Hz must lie inside `solver.band`"):
        validate_config(bad)


@pytest.mark.slow
def test_a_case_from_a_users_module_on_dask_workers_gives_the_serial_numbers(tmp_path):
    # The same samples by any executor (seeds by sample index): a local Dask cluster of two
    # worker processes, which import the case's factory module from its folder, gives the
    # serial run's summary exactly.
    (tmp_path / "qc_rig.py").write_text("from robustmbs.models import quarter_car\n\n\ndef rig():\n"
                                        "    return quarter_car(sprung_mass=320.0)\n")
    data = quarter_case(model={"factory": "qc_rig:rig"})
    serial = run_study(build_case(validate_config(data), tmp_path), out=tmp_path / "serial", report=False).summary
    data["execution"] = {"executor": "dask", "workers": 2}
    dask = run_study(build_case(validate_config(data), tmp_path), out=tmp_path / "dask", report=False).summary
    for key in ("d_opt", "init", "opt", "init_time", "opt_time", "robustness"):
        assert dask[key] == serial[key], key


def test_three_design_variables_map_and_figure_slices(tmp_path):
    # n_d = 3 on the general route: a 3 x 3 x 3 full-factorial map in study.nc over the three
    # named dimensions, an optimum inside the box, and the figure of pairwise slices.
    from robustmbs.study import make_figures

    data = quarter_case()
    data["design"] = {"variables": [
        {"name": "damping", "init": 1500.0, "lower": 300.0, "upper": 5000.0,
         "targets": [{"element": "suspension", "quantity": "damping"}]},
        {"name": "spring_rate", "init": 22000.0, "lower": 10000.0, "upper": 60000.0,
         "targets": [{"element": "suspension", "quantity": "stiffness"}]},
        {"name": "tyre_damping", "init": 100.0, "lower": 10.0, "upper": 500.0,
         "targets": [{"element": "tyre", "quantity": "damping"}]}]}
    res = run_study(build_case(validate_config(data)), out=tmp_path / "out", report=False)
    assert res.dataset["map_D"].dims == ("damping", "spring_rate", "tyre_damping")
    assert res.dataset["map_D"].shape == (3, 3, 3)
    lo, hi = np.array([300.0, 10000.0, 10.0]), np.array([5000.0, 60000.0, 500.0])
    assert np.all(lo <= res.summary["d_opt"]) and np.all(res.summary["d_opt"] <= hi)
    files = make_figures(tmp_path / "out", formats=("png",))
    assert files["fig6_cost_map"] and files["fig6_cost_map"][0].is_file()
    assert "pair of the 3 design variables" in files.captions["fig6_cost_map"]


def test_correlated_inputs_from_a_psd_matrix(tmp_path):
    # References: (1) the frequency path's mixing is a root of the inputs' PSD matrix,
    # L L^T = S at every node (1e-12); (2) fully coherent inputs (S_ab = S_aa = S_bb) are the
    # same path in the time domain (to rounding); (3) a co-spectrum that S cannot have is refused.
    from robustmbs.study._case_frequency import mixing
    from robustmbs.study._case_time import excitation_signals, time_record

    (tmp_path / "two_tables.py").write_text(textwrap.dedent('''
        import numpy as np
        from robustmbs import multibody as mb

        def rig():
            m = mb.Model(gravity=(0, 0, -9.81), name="box on two tables")
            box = m.add_body("box", 50.0, np.eye(3), (0, 0, 0.3))
            m.add_joint(mb.Prismatic(m.ground, box, (0, 0, 0.3), (0, 0, 1), name="box_guide"))
            for k, x in (("a", -0.5), ("b", 0.5)):
                t = m.add_body(f"table_{k}", 0.0, position=(x, 0, 0))
                m.add_joint(mb.Prismatic(m.ground, t, (x, 0, 0), (0, 0, 1), name=f"guide_{k}"))
                m.add_joint(mb.Driving(m.ground, t, (x, 0, 0), (0, 0, 1), k, name=f"drive_{k}"))
                m.add_force(mb.SpringDamper(t, (x, 0, 0), box, (x, 0, 0.3), stiffness=1e4, damping=100.0,
                                            name=f"isolator_{k}"))
            return m
    '''))
    data = quarter_case(model={"factory": "two_tables:rig"})
    data["uncertainty"] = {"bodies": {"box": {"mass_cov": 0.1}}}
    f_tab = [1.0, 10.0, 40.0]
    data["excitation"] = {"kind": "psd", "inputs": ["a", "b"], "f": f_tab, "psd": [[1e-8, 2e-8, 1e-8],
                                                                                   [1e-8, 2e-8, 1e-8]],
                          "cross": [{"inputs": ["a", "b"], "psd": [1e-8, 2e-8, 1e-8]}]}
    data["design"] = {"variables": [{"name": "c", "init": 100.0, "lower": 10.0, "upper": 1000.0,
                                     "targets": [{"element": "isolator_*", "quantity": "damping"}]}]}
    data["performance"] = [{"name": "box_acc", "body": "box", "weighting": "none"}]
    case = build_case(validate_config(data), tmp_path)
    f = np.geomspace(1.0, 40.0, 30)
    L = mixing(case, f, None)
    S = np.einsum("fut,fvt->fuv", L, L.conj()).real
    s = np.interp(f, f_tab, [1e-8, 2e-8, 1e-8])
    np.testing.assert_allclose(S, s[:, None, None] * np.ones((1, 2, 2)), rtol=1e-12, atol=1e-22)
    u = excitation_signals(case, None, time_record(case.config), [0, 1])
    np.testing.assert_allclose(u[:, 0], u[:, 1], rtol=0, atol=1e-12 * np.abs(u).max())
    assert np.std(u[:, 0]) > 0
    # the study runs on it, both paths
    s = run_study(case, out=tmp_path / "out", report=False).summary
    assert np.all(np.isfinite(s["opt"]["mean_G"])) and s["opt_time"]["n_failed"] == 0
    data["excitation"]["cross"] = [{"inputs": ["a", "b"], "psd": [3e-8, 2e-8, 1e-8]}]
    with pytest.raises(InputError, match=r"not positive semi-definite at f = \[1.0\] Hz"):
        build_case(validate_config(data), tmp_path)


def test_a_harmonic_input_beside_the_road():
    # References: (1) the frequency path adds the line's power W(f)^2 |H(f)|^2 A^2 / 2 with H the
    # quarter car's closed-form sprung acceleration per road displacement (1e-7: the
    # linearisation); (2) the time path with the line alone gives it as the periodogram's G^2
    # (within 2 %: the Hann window spreads the line over neighbouring bins, all in the band).
    from robustmbs.comfort import weighting
    from robustmbs.study._case_time import time_run

    base = quarter_case()
    base["performance"] = base["performance"][:1]
    base["uncertainty"] = {}
    with_line = dict(base)
    with_line["excitation"] = {**base["excitation"],
                               "harmonics": [{"input": "road", "frequency": 3.0, "amplitude": 2e-3, "phase": 0.4}]}
    G2 = []
    for data in (base, with_line):
        case = build_case(validate_config(data))
        prob = CaseProblem(case, speed=20.0, bank=lambda lv, c=case: bank_of(c, 1, 0.0), n_samples=1)
        G2.append(prob.performance(case.d_init, 0.0)[0][0, 0] ** 2)
    h = quarter_car_frf(np.array([3.0]), ms=300.0, mu=40.0, ks=22000.0, cs=1500.0, kt=190000.0, ct=0.0)["as"][0]
    line = weighting(np.array([3.0]), "Wk")[0] ** 2 * abs(h) ** 2 * 2e-3**2 / 2
    assert G2[1] - G2[0] == pytest.approx(line, rel=1e-7)
    # the time path with the line alone (a negligible stationary part): the periodogram's G^2
    alone = dict(base)
    alone["excitation"] = {"kind": "psd", "inputs": ["road"], "f": [0.5, 80.0], "psd": [1e-30, 1e-30],
                           "harmonics": with_line["excitation"]["harmonics"]}
    Gt = time_run(build_case(validate_config(alone)), [(1500.0,)], None, 0.0, [0])["G"][0, 0, 0] ** 2
    assert Gt == pytest.approx(line, rel=0.02)
    bad = dict(with_line)
    bad["excitation"] = {**base["excitation"], "harmonics": [{"input": "roadd", "frequency": 3.0, "amplitude": 1e-3}]}
    with pytest.raises(InputError, match=r"`excitation.harmonics\[0\].input`: 'roadd' is not an input"):
        build_case(validate_config(bad))
