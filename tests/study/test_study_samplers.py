"""The study's samplers (``budget.sampler = "mc" | "lhs" | "sobol"``, ``budget.replicates``).

References:

- Table 1's frequency columns of a replicated design are robustmbs.stochastic.replicate_mean
  and replicate_variance of the study's own samples (study.nc: G, the germs and each sample's
  replicate), to rounding (1e-12), and the germs are the sampler's;
- the sampler drives every uncertain input of the frequency path: the germs in study.nc are
  ReplicatedSampler's exactly, and the general (re-linearising) route evaluates the bank's
  germ rows, not the sample streams (against the affine route on the same rows, 1e-8: the
  linearisation's round-off, as in test_cases.py);
- the time path and its multi-fidelity columns use the Monte Carlo samples whatever the
  table's sampler: equal bit for bit to a plain run's;
- bad settings are InputErrors naming the key.
"""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest
import xarray as xr
from tests.study.test_cases import quarter_case

from robustmbs.errors import InputError
from robustmbs.stochastic import ReplicatedSampler, replicate_mean, replicate_variance
from robustmbs.study import CaseProblem, build_case, run_study, validate_config
from robustmbs.study._case import parameter_space, parameters_from_germs
from robustmbs.study._case_frequency import CaseBank, linear_arrays


def _case(sampler="mc", replicates=None, n=32):
    data = quarter_case()
    data["budget"] = {**data["budget"], "time_samples": 4, "table_samples": n, "sampler": sampler,
                      "replicates": replicates}
    return build_case(validate_config(data))


@pytest.mark.parametrize(("budget", "message"), [
    ({"sampler": "halton"}, "Input should be 'mc', 'lhs' or 'sobol'"),
    ({"sampler": "sobol"}, r"`budget.replicates` must be an integer >= 3 with `budget.sampler` = 'sobol'"),
    ({"sampler": "lhs", "replicates": 2}, r"`budget.replicates` must be an integer >= 3"),
    ({"replicates": 4}, r"`budget.replicates` = 4 applies to sampler 'lhs' or 'sobol' only"),
    ({"sampler": "lhs", "replicates": 3, "table_samples": 32}, r"multiple of `budget.replicates` = 3.*30 or 33"),
    ({"sampler": "sobol", "replicates": 4, "table_samples": 40},
     r"10 points per Sobol' replicate must be a power of two.*table_samples = 32 or 64"),
])
def test_bad_sampler_settings_are_input_errors_with_the_key(budget, message):
    data = quarter_case()
    data["budget"] = {**data["budget"], **budget}
    with pytest.raises(InputError, match=message):
        validate_config(data)


def test_a_sobol_table_from_its_replicates_and_the_time_path_unchanged(tmp_path):
    mc = run_study(_case(), out=tmp_path / "mc", report=False)
    qmc = run_study(_case("sobol", 4), out=tmp_path / "sobol", report=False)
    s = qmc.summary
    assert s["budget"]["sampler"] == "sobol" and s["budget"]["replicates"] == 4
    assert s["init"]["sampler"] == "sobol" and s["init"]["replicates"] == 4 and s["init"]["n_per_replicate"] == 8
    # the design's linearisations have a store of their own, named by the design's sizes (a
    # budget change is another store, not a refused resume)
    assert [p.name for p in (tmp_path / "sobol" / "samples").glob("linear_level*_*")] == ["linear_level1_sobol4x8"]
    assert mc.summary["init"]["sampler"] == "mc"
    case = _case("sobol", 4)
    sampler = ReplicatedSampler("sobol", 8, 4)
    with xr.open_dataset(tmp_path / "sobol" / "study.nc", engine="h5netcdf") as ds:
        germs = ds["x_germs"].values
        rep = ds["x_replicate"].values
        G = {k: ds[k].values * case.scale for k in ("G_init", "G_opt")}
    np.testing.assert_array_equal(germs, sampler.uniforms(case.config.seed, np.arange(32),
                                                          parameter_space(case).n_germs))
    assert rep.tolist() == np.repeat(np.arange(4), 8).tolist()
    for key, col in (("G_init", "init"), ("G_opt", "opt")):
        m, v = replicate_mean(G[key], rep), replicate_variance(G[key], rep)
        D = replicate_mean(np.sum((G[key] - case.target) ** 2, axis=1), rep)
        np.testing.assert_allclose(s[col]["mean_G"], np.asarray(m.value) / case.scale, rtol=1e-12)
        np.testing.assert_allclose(s[col]["var_G_ci"], np.stack([v.ci_low, v.ci_high], -1) / case.scale[:, None] ** 2,
                                   rtol=1e-12)
        assert s[col]["D"] == pytest.approx(D.value, rel=1e-12)
        assert s[col]["D_ci"] == pytest.approx([D.ci_low, D.ci_high], rel=1e-12)
    # the design's samples are not the Monte Carlo ones, the time path's are
    assert s["init"]["D"] != mc.summary["init"]["D"]
    for col in ("init_time", "opt_time", "init_mf", "opt_mf"):
        for k, val in mc.summary[col].items():
            assert s[col][k] == val, (col, k)
    assert "Monte Carlo samples" in s["init_mf"]["low_fidelity_samples"]
    md = (tmp_path / "sobol" / "table1.md").read_text("utf-8")
    assert "scrambled Sobol': 4 independent replicates of 8 points" in md
    assert "independent Monte Carlo samples" in (tmp_path / "mc" / "table1.md").read_text("utf-8")
    from robustmbs.study._report import write_report

    # the page of a copy without study.nc: its sampler line is written from summary.json (the
    # init block), and without study.nc write_report draws no figures (all seven in three
    # formats took ~8 s here; they are tested in test_figures.py and test_study_run.py)
    shutil.copytree(tmp_path / "sobol", tmp_path / "page", ignore=shutil.ignore_patterns("study.nc", "samples"))
    html = write_report(tmp_path / "page").read_text("utf-8")
    assert "scrambled Sobol&#x27;, 4 independent replicates of 8 points (intervals: Student t" in html
    # every figure draws from a replicated design's study.nc (its convergence curves are the
    # replicates' running means): PNG only, the formats' own drawing is test_figures.py's
    from robustmbs.study import make_figures

    figs = make_figures(tmp_path / "sobol", formats=("png",))
    # this case has one design variable: only the two cost-map figures are skipped, for that
    assert set(figs.skipped) == {"fig6_cost_map", "cost_decomposition"}
    assert all("two design variables" in why for why in figs.skipped.values())
    assert all(len(files) == 1 for name, files in figs.items() if name not in figs.skipped)
    # resumed: the design's store is reused and gives the same numbers
    again = run_study(_case("sobol", 4), out=tmp_path / "sobol", report=False, resume=True)
    assert again.summary["init"] == s["init"]


def test_the_general_route_evaluates_the_germ_rows_of_its_bank():
    case = _case("lhs", 3, 12)
    assert case.affine
    general = dataclasses.replace(case, affine=False)
    germs = ReplicatedSampler("lhs", 4, 3).uniforms(case.config.seed, np.arange(12), parameter_space(case).n_germs)

    def bank(c):
        params, mult = parameters_from_germs(c, germs, 1.0)
        arrays = linear_arrays(c, params, mult, c.d_init, slopes=c.affine)
        return CaseBank(arrays, np.ones(12, bool), tuple(c.d_init), np.arange(12), germs)

    ds = np.array([[1500.0], [600.0]])
    ba, bg = bank(case), bank(general)
    Ga, oka = CaseProblem(case, speed=20.0, bank=lambda lv: ba, n_samples=12).performance_batch(ds)
    Gg, okg = CaseProblem(general, speed=20.0, bank=lambda lv: bg, n_samples=12).performance_batch(ds)
    assert oka.all() and okg.all()
    np.testing.assert_allclose(Gg, Ga, rtol=1e-8)
