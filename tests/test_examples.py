"""The worked examples run, with a tiny budget (their ``--quick`` flag)."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize(
    ("script", "expected"),
    [("uncertain_mechanism.py", ("initial design c = 10.0 N s/m", "robust design", "c_opt = "))],
)
def test_example_runs_quickly(script, expected, monkeypatch, capsys):
    # In-process, so that the suite's strict warning filter applies to the example too.
    monkeypatch.setattr(sys, "argv", [script, "--quick"])
    runpy.run_path(str(EXAMPLES / script), run_name="__main__")
    out = capsys.readouterr().out
    for text in expected:
        assert text in out
    assert "nan" not in out.lower()


CASES = ["reference_study.toml", "quarter_car_case.toml", "vehicle_three_dampers.toml", "machine_mount.toml"]


@pytest.mark.parametrize("name", CASES)
def test_example_case_files_build_and_run_a_tiny_study(name, tmp_path):
    """Every example case file validates, builds against its model (the machine's factory from
    its own module next to the file) and runs the whole study at a tiny budget; the embedded
    reference study is the copy in examples/."""
    from robustmbs.study import build_case, load_config, run_study

    tiny = dict(map_grid=2, map_samples=4, table_samples=4, time_samples=2, time_duration=4.0, time_transient=1.0,
                robustness_levels=(0.0, 1.0), robustness_grid=2, robustness_samples=3, maxfev=8, robustness_maxfev=6,
                sensitivity_samples=8)
    cfg = load_config(EXAMPLES / name, execution={"executor": "serial"}).with_budget(**tiny)
    case = build_case(cfg, EXAMPLES)
    res = run_study(case, out=tmp_path / "out", report=False)
    s = res.summary
    assert s["design_names"] == list(case.design_names)
    assert s["init"]["n_failed"] == 0 and s["init_time"]["n_failed"] == 0
    assert np.all(np.isfinite(s["init"]["mean_G"])) and np.all(np.isfinite(s["opt_time"]["mean_G"]))


def test_the_examples_reference_study_is_the_embedded_one():
    from importlib import resources

    embedded = resources.files("robustmbs.study").joinpath("reference_study.toml").read_text("utf-8")
    assert (EXAMPLES / "reference_study.toml").read_text("utf-8") == embedded
