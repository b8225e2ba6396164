"""The study end to end from the command line with a tiny budget: every output of the results
contract, resume after a kill gives identical numbers, and the cost decomposition holds."""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from robustmbs.cli import app


def _tiny_case() -> str:
    """The embedded reference study with seed 7, short records and a tiny budget."""
    from importlib import resources

    text = resources.files("robustmbs.study").joinpath("reference_study.toml").read_text("utf-8")
    text = text.replace("seed = 20140601", "seed = 7")
    text = text.replace("transient = 5.0", "transient = 1.0").replace("fade_in = 1.0", "fade_in = 0.5")
    return text[: text.index("[budget]")] + """[budget]
map_grid = 3
map_samples = 4
table_samples = 6
time_samples = 3
time_duration = 5.0
time_dt = 0.00390625
time_transient = 1.0
robustness_levels = [0.0, 1.0]
robustness_grid = 2
robustness_samples = 3
maxfev = 8
robustness_maxfev = 6
block_size = 2
sensitivity_samples = 8

[execution]
executor = "serial"
"""


TINY = _tiny_case()

SUMMARY_KEYS = {"V", "V_calibration", "d_init", "d_opt", "target", "init", "opt", "init_time", "opt_time",
                "budget", "seed", "timings_s", "paper", "robustness", "distinguishable", "versions"}
BLOCK_KEYS = {"n_samples", "n_failed", "mean_G", "mean_G_ci", "var_G", "var_G_ci", "D", "D_ci", "solver"}
VARIABLES = {
    "road_t": ("t_road",), "road_z": ("t_road",), "road_f": ("f_road",), "road_psd_target": ("f_road",),
    "road_psd_estimate": ("f_road",), "acc_f": ("f_acc",), "acc_psd_init": ("point", "f_acc"),
    "acc_psd_opt": ("point", "f_acc"), "acc_psd_init_freq": ("point", "f_acc"),
    "acc_psd_opt_freq": ("point", "f_acc"), "weight_f": ("f_w",), "weight_wk": ("f_w",), "map_d3": ("d3",),
    "map_d5": ("d5",), "map_D": ("d3", "d5"), "map_D_stderr": ("d3", "d5"), "map_var": ("d3", "d5"),
    "map_bias2": ("d3", "d5"), "G_init": ("sample", "g"), "G_opt": ("sample", "g"),
    "G_init_time": ("sample_time", "g"), "G_opt_time": ("sample_time", "g"), "conv_n": ("conv",),
    "conv_D_init": ("conv",), "conv_D_init_lo": ("conv",), "conv_D_init_hi": ("conv",), "conv_D_opt": ("conv",),
    "conv_D_opt_lo": ("conv",), "conv_D_opt_hi": ("conv",), "rob_level": ("level",),
    "rob_d_opt": ("level", "design"), "rob_D_opt": ("level",), "rob_D_opt_lo": ("level",),
    "rob_D_opt_hi": ("level",), "rob_D_ref": ("level",), "rob_D_ref_lo": ("level",), "rob_D_ref_hi": ("level",),
}


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("study")
    (root / "tiny.toml").write_text(TINY, "utf-8")
    res = CliRunner().invoke(app, ["study", str(root / "tiny.toml"), "--out", str(root / "out")])
    assert res.exit_code == 0, res.output
    assert "Table 1" in res.output
    return root


def _numbers(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in ("timings_s",)}


def test_every_output_of_the_contract(study_dir):
    out = study_dir / "out"
    s = json.loads((out / "summary.json").read_text("utf-8"))
    assert SUMMARY_KEYS <= set(s)
    for k in ("init", "opt", "init_time", "opt_time"):
        assert BLOCK_KEYS <= set(s[k]), k
        assert len(s[k]["mean_G"]) == 2 and np.shape(s[k]["var_G_ci"]) == (2, 2)
    assert s["init"]["solver"] == "frequency" and s["init_time"]["solver"] == "nonlinear"
    assert s["init"]["n_samples"] == 6 and s["init_time"]["n_samples"] == 3
    assert s["paper"]["d_opt"] == [665.0, 669.0] and s["seed"] == 7
    assert {"method", "target", "result"} <= set(s["V_calibration"]) and s["V_calibration"]["result"] == s["V"]
    assert set(s["timings_s"]) >= {"calibration", "linearisation", "cost_map", "optimisation", "time_domain",
                                    "robustness", "total"}
    assert isinstance(s["distinguishable"], bool)
    with xr.open_dataset(out / "study.nc", engine="h5netcdf") as ds:
        for name, dims in VARIABLES.items():
            assert name in ds, name
            assert ds[name].dims == dims, (name, ds[name].dims)
            assert "units" in ds[name].attrs, name
        assert ds.sizes["point"] == 2 and ds.sizes["g"] == 2 and ds.sizes["sample"] == 6
        assert ds.sizes["d3"] == 3 and ds.sizes["level"] == 2
        assert ds.attrs["V"] == s["V"] and list(ds.attrs["d_opt"]) == s["d_opt"]
        assert np.all(np.isfinite(ds["acc_psd_init"])) and np.all(ds["acc_psd_init_freq"] >= 0)
    md = (out / "table1.md").read_text("utf-8")
    for row in ("mean G1", "mean G2", "var G1", "var G2", "| D"):
        assert row in md
    csv = (out / "table1.csv").read_text("utf-8").splitlines()
    assert csv[0].startswith("quantity,initial_frequency") and len(csv) == 6
    assert csv[1].split(",")[-2:] == ["0.82", "0.68"]
    # the colleague's figures and report, when their modules exist
    from importlib.util import find_spec

    if find_spec("robustmbs.study._figures"):
        assert list((out / "figures").glob("*.png"))
    if find_spec("robustmbs.study._report"):
        assert (out / "report.html").is_file()


def test_cost_decomposition_identity_on_the_estimates(study_dir):
    # Eq. (6) on the estimates: D = variance part (1/n) + bias^2 exactly, the variance part is
    # (n-1)/n times the sum of the unbiased variances, and bias^2 = ||mean G - g*||^2.
    s = json.loads((study_dir / "out" / "summary.json").read_text("utf-8"))
    for k in ("init", "opt", "init_time", "opt_time"):
        b, n = s[k], s[k]["n_samples"] - s[k]["n_failed"]
        assert b["D"] == pytest.approx(b["variance_part"] + b["bias2"], rel=1e-12)
        assert b["variance_part"] == pytest.approx((n - 1) / n * sum(b["var_G"]), rel=1e-12)
        assert b["bias2"] == pytest.approx(sum((m - t) ** 2 for m, t in zip(b["mean_G"], s["target"], strict=True)),
                                           rel=1e-12)
    with xr.open_dataset(study_dir / "out" / "study.nc", engine="h5netcdf") as ds:
        assert np.allclose(ds["map_D"], ds["map_var"] + ds["map_bias2"], rtol=1e-12, atol=0)
        G = ds["G_init"].values
        y = np.sum((G - np.array(s["target"])) ** 2, axis=1)
        assert y.mean() == pytest.approx(s["init"]["D"], rel=1e-12)


def test_resume_after_a_kill_gives_identical_numbers(study_dir):
    out = study_dir / "out"
    again = study_dir / "again"
    shutil.copytree(out, again)
    # a killed run: the last block of the linearisation and of the time path never got written
    for store in ("linear_level1", "time_domain"):
        blocks = sorted((again / "samples" / store).glob("block-*.nc"))
        assert len(blocks) >= 2, store
        blocks[-1].unlink()
    (again / "summary.json").unlink()
    res = CliRunner().invoke(app, ["study", str(study_dir / "tiny.toml"), "--out", str(again), "--resume",
                                   "--no-report"])
    assert res.exit_code == 0, res.output
    a = json.loads((out / "summary.json").read_text("utf-8"))
    b = json.loads((again / "summary.json").read_text("utf-8"))
    assert _numbers(a) == _numbers(b)
    with xr.open_dataset(out / "study.nc", engine="h5netcdf") as da, \
            xr.open_dataset(again / "study.nc", engine="h5netcdf") as db:
        xr.testing.assert_identical(da, db)


def test_resume_refuses_another_study(study_dir, tmp_path):
    other = tmp_path / "other"
    shutil.copytree(study_dir / "out", other)
    res = CliRunner().invoke(app, ["study", str(study_dir / "tiny.toml"), "--out", str(other), "--resume",
                                   "--seed", "8"])
    assert res.exit_code == 2
    assert "seed" in res.output and "Traceback" not in res.output


def test_table1_reads_whole_in_an_80_column_terminal(study_dir):
    """The command's Table 1 at 80 columns: every estimate and interval on one line, nothing
    cut to an ellipsis (its nine columns of intervals used to be cut to "0.00…" there), and
    the paper's values under each of its quantities."""
    from rich.console import Console

    from robustmbs.cli import _table1
    from robustmbs.study._run import table_rows

    s = json.loads((study_dir / "out" / "summary.json").read_text("utf-8"))
    con = Console(width=80, record=True, file=io.StringIO(), markup=False, highlight=False)
    con.print(_table1(s, study_dir / "out"))
    text = con.export_text()
    assert "…" not in text
    lines = text.splitlines()
    # the three headers whole on one line: the narrow layout, not wrapped columns
    assert any("quantity, path" in ln and "initial design" in ln and "optimal design" in ln for ln in lines)
    for row in table_rows(s):
        for cell in row[1:]:  # every path's estimate at both designs, each whole on a line
            assert any(cell in ln for ln in lines), cell
    paper_rows = [ln for ln in lines if ln.strip().startswith("paper")]
    assert len(paper_rows) == 2 * len(s["performance_names"])  # means and variances
    assert f"{s['paper']['init']['mean_G'][0]:.4g}" in paper_rows[0]


def test_show_prints_table1_and_json_on_request(study_dir, tmp_path):
    """``robustmbs show`` prints the Table 1 that ``study`` ended with (JSON with --json), also
    for a summary with no multi-fidelity columns and no paper (a user's own case)."""
    out = study_dir / "out"
    s = json.loads((out / "summary.json").read_text("utf-8"))
    res = CliRunner().invoke(app, ["show", str(out)])
    assert res.exit_code == 0, res.output
    assert "Table 1" in res.output and "paper" in res.output
    assert ("multi-fidelity" in res.output) == ("init_mf" in s)
    assert f"{s['opt']['mean_G'][0]:.3g} [" in res.output
    res = CliRunner().invoke(app, ["show", str(out), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["d_opt"] == s["d_opt"]
    own = {k: v for k, v in s.items() if k not in ("init_mf", "opt_mf", "paper")}
    (tmp_path / "own").mkdir()
    (tmp_path / "own" / "summary.json").write_text(json.dumps(own), "utf-8")
    res = CliRunner().invoke(app, ["show", str(tmp_path / "own")])
    assert res.exit_code == 0, res.output
    assert "Table 1" in res.output and "multi-fidelity" not in res.output and "paper" not in res.output
    assert f"{s['init_time']['D']:.3g} [" in res.output


def test_table1_shows_an_interval_a_path_could_not_estimate_as_na(study_dir, tmp_path):
    """One verification sample left of two (the other failed) has no interval: NaN, written as
    null in summary.json. table1.md, the command's Table 1 and ``show`` then failed on
    formatting None (the study after writing summary.json, with a traceback); "n/a" instead.
    A summary whose blocks lack a key (another version's) is one message, no traceback."""
    from robustmbs.study._run import table_rows

    s = json.loads((study_dir / "out" / "summary.json").read_text("utf-8"))
    s["init_time"]["var_G_ci"][0] = [None, None]
    s["init_time"]["D_ci"] = [None, None]
    s["opt_time"]["mean_G"][1] = None
    rows = {r[0]: r for r in table_rows(s)}
    var_g1 = next(r for k, r in rows.items() if k.startswith("var "))
    assert var_g1[3].endswith("[n/a, n/a]") and rows["D"][3].endswith("[n/a, n/a]")
    (tmp_path / "na").mkdir()
    (tmp_path / "na" / "summary.json").write_text(json.dumps(s), "utf-8")
    res = CliRunner().invoke(app, ["show", str(tmp_path / "na")])
    assert res.exit_code == 0, res.output
    assert "[n/a, n/a]" in res.output
    del s["init_time"]["var_G_ci"]
    (tmp_path / "na" / "summary.json").write_text(json.dumps(s), "utf-8")
    res = CliRunner().invoke(app, ["show", str(tmp_path / "na")])
    assert res.exit_code == 2 and "var_G_ci" in res.output and "--json" in res.output, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


def test_table1_says_which_design_variable_sits_on_a_bound(study_dir):
    from rich.console import Console

    from robustmbs.cli import _table1

    s = json.loads((study_dir / "out" / "summary.json").read_text("utf-8"))
    low = s["case"]["design_variables"][1]["lower"]
    con = Console(width=80, record=True, file=io.StringIO(), markup=False, highlight=False)
    con.print(_table1({**s, "d_opt": [s["d_opt"][0], low]}, study_dir / "out"))
    text = con.export_text()
    name = s["case"]["design_variables"][1]["name"]
    assert f"{name} = {low:g}" in text and "lower bound" in text
    assert "[m/s^2]" in text and "[(m/s^2)^2]" in text  # a compound unit keeps its brackets when squared


def test_a_simple_unit_is_squared_without_brackets(study_dir):
    from robustmbs.study._run import table_rows

    s = json.loads((study_dir / "out" / "summary.json").read_text("utf-8"))
    perf = [dict(p) for p in s["case"]["performance"]]
    perf[0]["units"] = "m"
    rows = table_rows({**s, "case": {**s["case"], "performance": perf}})
    n_g = len(perf)
    assert rows[n_g][0] == f"var {s['performance_names'][0]} [m^2]"  # was "[(m)^2]"
    assert rows[n_g + 1][0].endswith("[(m/s^2)^2]")
