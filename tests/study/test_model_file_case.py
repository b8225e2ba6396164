"""A case whose model is a model file (``[model] file = ...``) runs through ``robustmbs study``
and gives the factory-based case's numbers; its errors name the file, the argument and the
known parameters."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from robustmbs.cli import app
from robustmbs.errors import InputError
from robustmbs.study import build_case, load_config

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

TINY_BUDGET = """[budget]
map_grid = 2
map_samples = 3
table_samples = 3
time_samples = 2
time_duration = 3.0
time_transient = 1.0
robustness_levels = [0.0, 1.0]
robustness_grid = 2
robustness_samples = 2
maxfev = 5
robustness_maxfev = 5
sensitivity_samples = 0

[execution]
executor = "serial"
"""


def _tiny(name: str, folder: Path) -> Path:
    text = (EXAMPLES / name).read_text("utf-8")
    text = text[: text.index("[budget]")] + TINY_BUDGET
    text = text.replace("duration = 40.0", "duration = 3.0").replace("transient = 4.0", "transient = 1.0")
    p = folder / name
    p.write_text(text, "utf-8")
    return p


def _study_numbers(summary: dict) -> dict:
    """The summary less what says how the model was given (its name and source) and the
    stage timings: everything the study computed."""
    out = json.loads(json.dumps(summary))
    for part in (out, out["config"]):
        part.pop("name")
    out.pop("timings_s")
    out["case"].pop("model")
    out["config"].pop("model")
    return out


def test_model_file_case_runs_and_gives_the_factory_case_numbers(tmp_path):
    runner = CliRunner()
    shutil.copy(EXAMPLES / "quarter_car_model.toml", tmp_path / "quarter_car_model.toml")
    summaries = []
    for name in ("quarter_car_file_case.toml", "quarter_car_case.toml"):
        case = _tiny(name, tmp_path)
        out = tmp_path / f"out_{case.stem}"
        res = runner.invoke(app, ["study", str(case), "--out", str(out), "--no-report"])
        assert res.exit_code == 0, res.output
        summaries.append(json.loads((out / "summary.json").read_text("utf-8")))
    a, b = (_study_numbers(s) for s in summaries)
    assert a == b  # bit-equal: the same model, the same samples
    assert a["d_opt"] != a["d_init"] and a["init"]["n_failed"] == 0
    assert summaries[0]["case"]["model"] == "file:quarter_car_model.toml"
    assert summaries[1]["case"]["model"] == "quarter_car"
    # the store records the model's digest: after an edit of the model file (the case file
    # unchanged), --resume refuses the old samples, naming what differs, instead of mixing
    # samples of two models
    model = tmp_path / "quarter_car_model.toml"
    model.write_text(model.read_text("utf-8").replace("tyre_damping = 0.0", "tyre_damping = 50.0"), "utf-8")
    case, out = tmp_path / "quarter_car_file_case.toml", tmp_path / "out_quarter_car_file_case"
    res = runner.invoke(app, ["study", str(case), "--out", str(out), "--no-report", "--resume"])
    flat = " ".join(res.output.split())
    assert res.exit_code != 0 and "Traceback" not in flat, res.output
    assert "settings that differ" in flat and "'model' (store 'sha256:" in flat, res.output
    assert json.loads((out / "summary.json").read_text("utf-8")) == summaries[0]  # the first run's kept


def test_model_file_case_errors(tmp_path):
    shutil.copy(EXAMPLES / "quarter_car_model.toml", tmp_path / "quarter_car_model.toml")
    case = _tiny("quarter_car_file_case.toml", tmp_path)
    text = case.read_text("utf-8")
    case.write_text(text.replace("sprung_mass = 300.0", "sprung_mas = 300.0"), "utf-8")
    with pytest.raises(InputError) as err:
        build_case(load_config(case), tmp_path)
    msg = str(err.value)
    assert "`model.file` = 'quarter_car_model.toml': " in msg
    assert "`model.arguments`: 'sprung_mas' is not a parameter of this model file; its parameters: [" in msg
    assert "'sprung_mass'" in msg
    case.write_text(text.replace('file = "quarter_car_model.toml"', 'file = "elsewhere.toml"'), "utf-8")
    with pytest.raises(InputError, match="existing model file"):
        build_case(load_config(case), tmp_path)
    case.write_text(text.replace('file = "quarter_car_model.toml"',
                                 'file = "quarter_car_model.toml"\nfactory = "quarter_car"'), "utf-8")
    with pytest.raises(InputError, match=r"`factory` .* or `file` .*, not both"):
        load_config(case)


def test_model_file_config_round_trips():
    cfg = load_config(EXAMPLES / "quarter_car_file_case.toml")
    assert cfg.model.factory is None and cfg.model.file == "quarter_car_model.toml"
    assert cfg.with_budget(map_grid=3).model == cfg.model
    assert load_config(EXAMPLES / "quarter_car_case.toml").model.source == "quarter_car"
    assert load_config().model.factory == "reference_vehicle"  # neither given: the reference vehicle
