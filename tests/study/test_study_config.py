"""The case (study) file: the embedded reference study, the paper-scale budget, and one error
listing every problem with its place in the file."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import pytest

from robustmbs.errors import InputError
from robustmbs.study import FULL_BUDGET, build_case, default_config, load_config

EXAMPLE = Path(__file__).parents[2] / "examples" / "reference_study.toml"


def test_embedded_study_is_the_reference_one():
    # The reference numbers of REFERENCE_VEHICLE.md, "Robust design" and "Uncertain fixed parameters".
    cfg = default_config()
    assert cfg.model.factory == "reference_vehicle" and cfg.model.arguments == {}
    v = cfg.design.variables
    assert [x.name for x in v] == ["d3", "d5"]
    assert (v[0].init, v[0].lower, v[0].upper) == (2217.0, 200.0, 4000.0)
    assert (v[1].init, v[1].lower, v[1].upper) == (318.0, 100.0, 2000.0)
    assert [p.target for p in cfg.performance] == [0.0, 0.0]
    u = cfg.uncertainty
    assert (u.bodies["body"].mass_cov, u.bodies["seat_*"].mass_cov) == (0.10, 0.15)
    assert u.bodies["body"].com_halfwidth == (0.05, 0.05, 0.02) and u.bodies["seat_*"].com_halfwidth == (0.03,) * 3
    assert (u.elements["tyre_*"].stiffness_cov, u.elements["tyre_*"].damping_cov) == (0.10, 0.10)
    e = cfg.excitation
    assert e.road_class == "D" and e.speed == "calibrate" and e.calibration.target == 0.82
    assert cfg.time.duration == 100.0 and cfg.time.dt == 1 / 512
    case = build_case(cfg)
    # the design variables' model parameters: the four suspension dampers and the sixteen cushions
    assert len(case.variables[0].targets) == 4 and len(case.variables[1].targets) == 16
    assert case.affine and case.excitation.delay_distance == (0.0, 0.0, 2.7, 2.7)  # the wheelbase, m


def test_embedded_file_equals_the_example():
    text = resources.files("robustmbs.study").joinpath("reference_study.toml").read_text("utf-8")
    assert text == EXAMPLE.read_text("utf-8")
    assert load_config(EXAMPLE) == default_config()


def test_full_budget_is_paper_scale():
    cfg = default_config().with_budget(**FULL_BUDGET)
    assert cfg.budget.map_grid == 21 and cfg.budget.map_samples >= 500 and cfg.budget.table_samples == 2000


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "case.toml"
    p.write_text(text, "utf-8")
    return p


def test_every_problem_listed_with_its_place(tmp_path):
    p = _write(tmp_path, """
seed = -1
colour = "red"
[model]
factory = "not a factory"
[uncertainty.bodies.body]
mass_cov = 1.5
[excitation]
speed = "fast"
[[design.variables]]
name = "d3"
init = -10.0
lower = 4000.0
upper = 200.0
targets = [{ element = "suspension_*", quantity = "damping", component = 2 }]
[[design.variables]]
name = "d5"
init = 100.0
lower = 100.0
upper = 100.0
targets = [{ element = "cushion_*", quantity = "damping", component = 2 }]
[[design.variables]]
name = "d6"
init = 1.0
lower = 0.0
upper = 2.0
targets = [{ body = "seat_fl", quantity = "damping" }]
[[performance]]
name = "G1"
body = "seat_fl"
weighting = "Wz"
[budget]
map_samples = "many"
""")
    with pytest.raises(InputError) as info:
        load_config(p)
    problems = info.value.problems
    text = "\n".join(problems)
    for place in ("`seed`", "`colour`", "`model.factory`", "`uncertainty.bodies.body.mass_cov`", "`excitation.speed`",
                  "`design.variables[0]`", "`design.variables[1]`", "`design.variables[2].targets[0]`",
                  "`performance[0]`", "`budget.map_samples`"):
        assert place in text, f"{place} missing from:\n{text}"
    assert "unknown key" in text and "colour" in text
    assert "`lower` = 4000 must be < `upper` = 200 (inverted interval)" in text
    assert "`lower` = 100 must be < `upper` = 100 (empty interval)" in text
    assert "quantity 'damping' needs exactly `element`" in text
    assert "`weighting` must be 'none', 'table' or one of" in text
    assert "got -1" in text and "got 1.5" in text
    assert str(p) in problems[0]


def test_init_outside_the_box_and_time_inconsistencies():
    with pytest.raises(InputError) as info:
        load_config(None, time={"transient": 150.0})
    assert "`time`" in str(info.value) and "`transient` (150.0 s)" in str(info.value)
    with pytest.raises(InputError, match=r"`time.dt` = 0.01 s puts the time path's Nyquist frequency .* 50 Hz below"):
        load_config(None, time={"dt": 0.01})
    cfg = default_config().model_dump()
    cfg["design"]["variables"][0]["init"] = 5000.0
    from robustmbs.study import validate_config

    with pytest.raises(InputError, match=r"`init` = 5000 must lie in \[200, 4000\]"):
        validate_config(cfg)
    with pytest.raises(InputError, match="unreasonably wide"):
        cfg["design"]["variables"][0].update(init=300.0, upper=1e300)
        validate_config(cfg)


def test_bad_toml_missing_file_and_binary(tmp_path):
    with pytest.raises(InputError, match="not valid TOML"):
        load_config(_write(tmp_path, "seed = = 3"))
    with pytest.raises(InputError, match="`path` must be an existing case file"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(InputError, match=r"must be an existing case file \(TOML\), got .* \(a folder\)"):
        load_config(tmp_path)
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000, "utf-8")
    with pytest.raises(InputError, match=r"not valid TOML|nested too deeply"):
        load_config(deep)


def test_model_arguments_are_checked_by_the_factory():
    case = build_case(load_config(None, model={"factory": "reference_vehicle", "arguments": {"seat_mass": 90.0}}))
    assert float(case.asm.parameters(1).mass[0, case.asm.body_index("seat_fl")]) == 90.0
    with pytest.raises(InputError, match=r"`model.arguments` of 'reference_vehicle'.*wheel_mas"):
        build_case(load_config(None, model={"factory": "reference_vehicle", "arguments": {"wheel_mas": 40.0}}))
    # a keyword in the file's own form, a list for a tuple, reaches the factory
    case = build_case(load_config(None, model={"factory": "reference_vehicle",
                                               "arguments": {"cushion_corner": [0.18, 0.18, -0.15]}}))
    assert case.n_d == 2


def test_execution_settings():
    with pytest.raises(InputError, match=r"`execution`.*scheduler"):
        load_config(None, execution={"executor": "process", "scheduler": "tcp://x:1"})
    with pytest.raises(InputError, match=r"`solver\.time_method`"):
        load_config(None, solver={"time_method": "euler"})
    cfg = default_config()
    with pytest.raises(InputError, match=r"`design\.xtol`.*0\.5"):
        cfg.with_changes("design", xtol=0.5)
    assert cfg.with_changes("design", method="Nelder-Mead").design.method == "Nelder-Mead"
    with pytest.raises(InputError, match="'nested' needs 2 design variables"):
        d = cfg.model_dump()["design"]
        d["variables"] = d["variables"][:1]
        cfg.with_changes("design", **d)


def test_a_dispersion_out_of_range_at_some_level_is_refused_before_anything_runs():
    # Each level scales every dispersion; a seat mass cov of 0.6 is a valid Gamma law at level 1
    # but 1.2 at the robustness stage's level 2, which used to fail only there, after the map,
    # the optimum and Table 1 had run. The bound is that of the laws themselves: cov < 1 for
    # Gamma, sqrt((n+1)/(n+5)) = 0.7071 for the 3x3 SG+ inertia (robustmbs.stochastic).
    cfg = default_config()
    u = cfg.model_dump()["uncertainty"]
    u["bodies"]["seat_*"]["mass_cov"] = 0.6
    with pytest.raises(InputError) as info:
        cfg.with_changes("uncertainty", **u)
    text = str(info.value)
    assert "`budget.robustness_levels[4]` = 2 scales `uncertainty.bodies.seat_*.mass_cov` = 0.6 to 1.2" in text
    assert "robustness_levels[3]" not in text  # 1.5 x 0.6 = 0.9 is admissible
    u = cfg.model_dump()["uncertainty"]
    u["bodies"]["body"]["inertia_dispersion"] = 0.3
    with pytest.raises(InputError, match=r"`uncertainty.level` = 3 scales `uncertainty.bodies.body.inertia_disp"):
        cfg.with_budget(robustness_levels=(1.0,)).with_changes("uncertainty", **{**u, "level": 3.0})
    # up to the library's own bound, not a rounded copy of it
    u["bodies"]["body"]["inertia_dispersion"] = 0.705
    ok = cfg.with_budget(robustness_levels=(0.0, 1.0)).with_changes("uncertainty", **u)
    assert ok.uncertainty.bodies["body"].inertia_dispersion == 0.705


def test_road_spatial_band_is_validated_and_reaches_the_road():
    # the road PSD's band [cycle/m] is a case setting (default: the ISO 8608 band)
    assert build_case(default_config()).excitation.road.n_band == (0.011, 2.83)
    e = default_config().model_dump()["excitation"]
    wide = default_config().with_changes("excitation", **{**e, "spatial_band": (0.011, 13.4)})
    assert build_case(wide).excitation.road.n_band == (0.011, 13.4)
    with pytest.raises(InputError, match="spatial_band"):
        default_config().with_changes("excitation", **{**e, "spatial_band": (3.0, 1.0)})
