"""The study file: defaults, the embedded file, and one error listing every problem with its place."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

import pytest

from robustmbs.errors import InputError
from robustmbs.study import FULL_BUDGET, StudyConfig, default_config, load_config

EXAMPLE = Path(__file__).parents[2] / "examples" / "reference_study.toml"


def test_embedded_study_is_the_reference_one():
    # The reference numbers of REFERENCE_VEHICLE.md, "Robust design" and "Uncertain fixed parameters".
    cfg = default_config()
    assert cfg.design.d_init == (2217.0, 318.0)
    assert cfg.design.box.lower == (200.0, 100.0) and cfg.design.box.upper == (4000.0, 2000.0)
    assert cfg.design.target == (0.0, 0.0)
    u = cfg.uncertainty
    assert (u.body_mass_cov, u.seat_mass_cov, u.tyre_stiffness_cov, u.tyre_damping_cov) == (0.10, 0.15, 0.10, 0.10)
    assert u.body_com_halfwidth == (0.05, 0.05, 0.02) and u.seat_com_halfwidth == (0.03, 0.03, 0.03)
    assert cfg.road.road_class == "D" and cfg.road.duration == 100.0 and cfg.road.dt == 1 / 512
    assert cfg.road.speed == "calibrate" and cfg.road.calibration_target == 0.82
    assert cfg.solver.design == "frequency"


def test_embedded_file_equals_the_example_and_the_defaults():
    text = resources.files("robustmbs.study").joinpath("reference_study.toml").read_text("utf-8")
    assert text == EXAMPLE.read_text("utf-8")
    assert StudyConfig.model_validate(tomllib.loads(text)) == StudyConfig()


def test_full_budget_is_paper_scale():
    cfg = default_config().with_budget(**FULL_BUDGET)
    assert cfg.budget.map_grid == 21 and cfg.budget.map_samples >= 500 and cfg.budget.table_samples == 2000


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "study.toml"
    p.write_text(text, "utf-8")
    return p


def test_every_problem_listed_with_its_place(tmp_path):
    p = _write(tmp_path, """
seed = -1
colour = "red"
[model]
wheel_mas = 40.0
[uncertainty]
body_mass_cov = 1.5
[road]
speed = "fast"
[design]
d_init = [-10.0, 318.0]
target = [0.0, 0.0, 0.0]
[design.box]
lower = [4000.0, 100.0]
upper = [200.0, 100.0]
[budget]
map_samples = "many"
""")
    with pytest.raises(InputError) as info:
        load_config(p)
    problems = info.value.problems
    text = "\n".join(problems)
    for place in ("`seed`", "`colour`", "`model`", "`uncertainty.body_mass_cov`", "`road.speed`",
                  "`design.d_init[0]`", "`design.target`", "`design.box`", "`budget.map_samples`"):
        assert place in text, f"{place} missing from:\n{text}"
    assert "unknown key" in text and "wheel_mas" in text
    assert "lower[0] = 4000 must be < upper[0] = 200 (inverted interval)" in text
    assert "lower[1] = 100 must be < upper[1] = 100 (empty interval)" in text
    assert "got -10.0" in text and "got 1.5" in text
    assert len(problems) >= 9
    assert str(p) in problems[0]


def test_d_init_outside_box_and_road_inconsistencies(tmp_path):
    p = _write(tmp_path, """
[design]
d_init = [5000.0, 318.0]
[road]
transient = 150.0
""")
    with pytest.raises(InputError) as info:
        load_config(p)
    text = str(info.value)
    assert "`design`" in text and "d_init[0] = 5000 must lie in the box [200, 4000]" in text
    assert "`road`" in text and "`transient` (150.0 s)" in text


def test_bad_toml_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="not valid TOML"):
        load_config(_write(tmp_path, "seed = = 3"))
    with pytest.raises(InputError, match="`path` must be an existing study file"):
        load_config(tmp_path / "nope.toml")


def test_model_overrides_are_checked_against_the_vehicle():
    cfg = StudyConfig(model={"seat_mass": 90.0, "body_inertia": (450.0, 2000.0, 2200.0)})
    assert cfg.model["seat_mass"] == 90.0
    with pytest.raises(InputError, match="'body_inertia' must have 3 value"):
        load_config(None, model={"body_inertia": [1.0, 2.0]})
    with pytest.raises(InputError, match="'d3'"):
        load_config(None, model={"d3": 1000.0})  # the dampers are the design, not the model


def test_execution_settings():
    with pytest.raises(InputError, match=r"`execution`.*scheduler"):
        load_config(None, execution={"executor": "process", "scheduler": "tcp://x:1"})
    with pytest.raises(InputError, match=r"`solver\.time_method`"):
        load_config(None, solver={"time_method": "euler"})
    with pytest.raises(InputError, match=r"`design\.xtol`.*0\.5"):
        load_config(None, design={"xtol": 0.5})
    assert load_config(None, design={"method": "Nelder-Mead"}).design.method == "Nelder-Mead"


def test_a_dispersion_out_of_range_at_some_level_is_refused_before_anything_runs():
    # Each level scales every dispersion; seat_mass_cov = 0.6 is a valid Gamma law at level 1
    # but 1.2 at the robustness stage's level 2, which used to fail only there, after the map,
    # the optimum and Table 1 had run. The bound is that of the laws themselves: cov < 1 for
    # Gamma, sqrt((n+1)/(n+5)) = 0.7071 for the 3x3 SG+ inertia (robustmbs.stochastic).
    cfg = default_config()
    with pytest.raises(InputError) as info:
        cfg.with_changes("uncertainty", seat_mass_cov=0.6)
    text = str(info.value)
    assert "`budget.robustness_levels[4]` = 2 scales `uncertainty.seat_mass_cov` = 0.6 to 1.2" in text
    assert "robustness_levels[3]" not in text  # 1.5 x 0.6 = 0.9 is admissible
    with pytest.raises(InputError, match=r"`uncertainty.level` = 3 scales `uncertainty.body_inertia_dispersion`"):
        cfg.with_budget(robustness_levels=(1.0,)).with_changes("uncertainty", level=3.0, body_inertia_dispersion=0.3)
    # Up to the library's own bound, not a rounded copy of it (0.7 before).
    ok = cfg.with_budget(robustness_levels=(0.0, 1.0)).with_changes("uncertainty", body_inertia_dispersion=0.705)
    assert ok.uncertainty.body_inertia_dispersion == 0.705



def test_road_spatial_band_is_validated_and_reaches_the_road(tmp_path):
    # the road PSD's band [cycle/m] is a study setting (default: the ISO 8608 band)
    from robustmbs.study._problem import iso_road

    assert iso_road(default_config()).n_band == (0.011, 2.83)
    wide = load_config(_write(tmp_path, "[road]\nspatial_band = [0.011, 13.4]\n"))
    assert iso_road(wide).n_band == (0.011, 13.4)
    with pytest.raises(InputError, match="spatial_band"):
        load_config(_write(tmp_path, "[road]\nspatial_band = [3.0, 1.0]\n"))
