"""write_report: one self-contained HTML page with every figure embedded and the study's numbers.

The results directory is the synthetic, contract-shaped one of test_figures.py (its
``write_results`` is loaded from there, so that both files test the same directory; the
drawn directory itself is the session fixture ``synthetic_results`` of conftest.py).
"""

from __future__ import annotations

import html
import importlib.util
import json
from html.parser import HTMLParser
from pathlib import Path

import pytest

from robustmbs.errors import InputError
from robustmbs.study._figures import FIGURE_NAMES, make_figures
from robustmbs.study._report import PAPER_RESULTS, write_report

_spec = importlib.util.spec_from_file_location("_study_synthetic", Path(__file__).with_name("test_figures.py"))
_synthetic = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_synthetic)
write_results = _synthetic.write_results



class _Collect(HTMLParser):
    """Every tag with its attributes; raises nothing, so the page is also checked to parse."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


@pytest.fixture(scope="module")
def report(synthetic_results) -> tuple[Path, dict, str]:
    # write_results(out), make_figures(out) and write_report(out), drawn once for this file,
    # test_figures.py and test_report_browser.py (tests/study/conftest.py); read only here
    out, summary, _, path = synthetic_results
    return out, summary, path.read_text(encoding="utf-8")


def test_report_is_written_and_parses(report):
    out, _, page = report
    assert (out / "report.html").is_file()
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    p = _Collect()
    p.feed(page)
    tags = [t for t, _ in p.tags]
    # self-contained: one inline script (the table sorter), no external style sheet, script or image
    assert tags.count("script") == 1 and not any(t == "link" for t in tags)
    for tag, attrs in p.tags:
        assert "src" not in attrs or attrs["src"].startswith("data:"), (tag, attrs)
        assert not str(attrs.get("href", "")).startswith(("http:", "https:", "//")), (tag, attrs)
    # the summary comes first, the details after it, folded
    assert page.index('id="summary"') < page.index("<details")
    assert page.count("<details") >= 8 and 'class="sortable"' in page


def test_every_figure_is_embedded_as_inline_svg(report):
    out, _, page = report
    p = _Collect()
    p.feed(page)
    figures = {a["id"] for t, a in p.tags if t == "figure"}
    assert figures == set(FIGURE_NAMES)
    svgs = [a for t, a in p.tags if t == "svg"]
    assert len(svgs) == len(FIGURE_NAMES) and all(a.get("role") == "img" and a.get("viewbox") for a in svgs)
    assert "<?xml" not in page and "<!DOCTYPE svg" not in page  # the prologs of the files are not in the page
    # the embedded markup is the file make_figures wrote, and every PNG and PDF is linked
    first = (out / "figures" / f"{FIGURE_NAMES[0]}.svg").read_text(encoding="utf-8")
    body = first[first.index("<svg") + 4:first.rindex("</svg>")]
    assert body in page
    links = {a["href"] for t, a in p.tags if t == "a"}
    assert {f"figures/{n}.pdf" for n in FIGURE_NAMES} | {f"figures/{n}.png" for n in FIGURE_NAMES} <= links
    assert {"summary.json", "study.nc", "table1.md", "table1.csv"} <= links
    assert page.count("<figcaption>") == len(FIGURE_NAMES)


def test_a_figure_redrawn_in_fewer_formats_is_shown_as_redrawn(tmp_path):
    # make_figures(formats=("png",)) over a directory drawn in every format leaves the older SVGs
    # (it deletes no file it did not write): the report embedded them, an older figure than the
    # PNG beside it; it now embeds only the files index.json lists for the last drawing
    out = tmp_path / "r"
    _synthetic.write_results(out, keep=("weight_f", "weight_wk"))
    make_figures(out, formats=("svg",))
    make_figures(out, formats=("png",))
    assert (out / "figures" / "fig5_weighting.svg").is_file()  # kept: the user may want it
    page = write_report(out).read_text("utf-8")
    p = _Collect()
    p.feed(page)
    assert not [a for t, a in p.tags if t == "svg"]
    assert 'src="data:image/png;base64,' in page


def test_table1_numbers_and_paper_values_are_shown(report):
    _, s, page = report
    text = html.unescape(page)

    def fmt(v: float) -> str:  # the report's 3 significant digits (every value here is in [1e-3, 1e5))
        return f"{v:#.3g}".rstrip(".")

    for block in ("init", "opt"):
        for key in ("mean_G", "var_G"):
            for i in range(2):
                lo, hi = s[block][f"{key}_ci"][i]
                assert f">{fmt(s[block][key][i])}<" in page, (block, key, i)
                assert f"[{fmt(lo)}, {fmt(hi)}]" in text, (block, key, i)
        assert f">{fmt(s[block]['D'])}<" in page
    # the paper's Table 1 and optimum
    for v in ("0.82", "0.90", "0.68", "0.69", "0.012", "0.017", "0.0078", "0.0091"):
        assert f">{v}<" in page, v
    assert "(665, 669) N s/m" in text and "(702, 655) N s/m" in text
    assert "+5.6 %" in text  # d3: 702 / 665 - 1


def test_settings_timings_robustness_and_distinguishability(report):
    _, _, page = report
    text = html.unescape(page)
    assert "6.0000 m/s" in text and "20240501" in text
    assert "bisection on mean G1 at d_init" in text  # how V was calibrated
    assert "verify_time" in text and "610.7" in text and "1428" in text  # stage time and total [s]
    assert "The optimum is resolved by the Monte Carlo: D(d_opt) differs from D at every neighbouring" in text
    assert "lower than at d_init beyond the Monte Carlo error" in text
    # robustness rows: level, d3 and d5 of the optimum at level 2
    assert "<td class=\"num\">760</td><td class=\"num\">620</td>" in page
    # the time-domain verification beside the frequency path
    assert "nonlinear" in text and "time vs frequency" in text


def test_text_from_results_is_escaped(report):
    _, _, page = report
    assert "synthetic &lt;study&gt; &amp; co" in page and "<study>" not in page


def test_missing_figure_is_listed_not_embedded(tmp_path):
    # only the cost-map variables, less map_D: the decomposition is drawn, the cost map is not
    write_results(tmp_path, keep=("map_d3", "map_d5", "map_var", "map_bias2"))
    make_figures(tmp_path, formats=("png",))
    page = write_report(tmp_path).read_text(encoding="utf-8")
    assert 'id="fig6_cost_map"' not in page and 'id="cost_decomposition"' in page
    assert "Figures not drawn" in page and "study.nc has no `map_D`" in html.unescape(page)
    assert page.count("data:image/png;base64,") == 1
    assert "figures/cost_decomposition.pdf" not in page  # only a PNG was drawn: no dead link


def test_minimal_summary_gives_a_page_with_gaps_marked(tmp_path):
    # a study that stopped after calibration: only V in the summary, no study.nc; the report
    # draws (no) figures itself and shows the paper's values with n/a beside them
    (tmp_path / "summary.json").write_text(json.dumps({"V": 6.0}))
    page = write_report(tmp_path).read_text(encoding="utf-8")
    assert (tmp_path / "figures" / "index.json").is_file()
    assert "n/a" in page and "data:image/png" not in page
    assert f">{PAPER_RESULTS['opt']['mean_G'][0]:.2f}<" in page
    assert "not distinguishable" not in page and "distinguishability not reported" in page


def test_unresolved_optimum_is_said_so(tmp_path):
    # `distinguishable` is the runner's neighbour test (design.optimize), not a comparison with d_init
    summary = {"V": 6.0, "distinguishable": False, "optimisation": {"neighbour_step": 0.05},
               "init": {"D": 1.5, "D_ci": [1.4, 1.6]}, "opt": {"D": 1.45, "D_ci": [1.35, 1.55]}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    text = html.unescape(write_report(tmp_path).read_text(encoding="utf-8"))
    assert "not resolved at this Monte Carlo budget" in text and "neighbours at ± 5 % of the box" in text
    assert "not lower than at d_init beyond the Monte Carlo error" in text  # overlapping intervals


def test_bad_input_names_argument_and_value(tmp_path):
    with pytest.raises(InputError, match=r"`out_dir` must be an existing results directory, got '.*missing'"):
        write_report(tmp_path / "missing")
    with pytest.raises(InputError, match=r"`out_dir` must hold the study's summary.json"):
        write_report(tmp_path)
    (tmp_path / "summary.json").write_text("[1, 2]")
    with pytest.raises(InputError, match=r"summary.json must hold a JSON object, got list"):
        write_report(tmp_path)


def test_budget_shows_the_records_that_ran_not_unset_overrides(tmp_path):
    # the budget's time_duration, time_dt and time_transient are overrides of [time]; unset, they
    # read "n/a" beside time_record (the records the stage ran: 100 s at 1/512 s)
    from robustmbs.study._report import _section_budget

    budget = {"time_samples": 16, "time_duration": None, "time_dt": None, "time_transient": None,
              "time_record": {"duration": 100.0, "dt": 0.001953125, "transient": 5.0}, "replicates": None}
    text = html.unescape(_section_budget({"budget": budget}))
    assert "time_record" in text and "100" in text and "0.00195312" in text
    for key in ("time_duration", "time_dt", "time_transient"):
        assert key not in text, key
    assert "replicates" in text  # other unset entries stay, as n/a
    set_ = html.unescape(_section_budget({"budget": {**budget, "time_duration": 20.0}}))
    assert "time_duration" in set_ and "time_dt" not in set_


def test_lists_of_mappings_are_nested_tables_not_python_reprs():
    # a case's design variables and performance components, as one line of Python reprs, made
    # the configuration table wide enough to push its values (the seed's among them) off the page
    from robustmbs.study._report import _kv

    page = _kv({"seed": 7, "design": {"variables": [{"name": "d3", "init": 2217.0, "targets": [
        {"element": "suspension_*", "component": 2}]}, {"name": "d5", "init": 318.0}]},
        "deep": {"a": {"b": {"c": {"d": 1, "e": None}}}}})
    text = html.unescape(page)
    assert "{'" not in text and "None" not in text
    assert text.count("<table") == 1 + 1 + 2 + 1 + 3  # root, design, each variable, d3's target, deep a-b-c
    assert "suspension_*" in text and "{d: 1, e: n/a}" in text


def test_sensitivity_section_lists_each_components_indices_by_total():
    from robustmbs.study._report import _section_sensitivity

    sens = {"design": [532.2, 586.2], "n": 64, "n_failed": 0, "method": "Saltelli (2010) first-order",
            "indices": {"G1": {"seat_fl": {"first": 0.25, "first_ci": [0.1, 0.4], "total": 0.3,
                                           "total_ci": [0.2, 0.4]},
                               "body": {"first": 0.6, "first_ci": [0.45, 0.75], "total": 0.69,
                                        "total_ci": [0.45, 0.93]}},
                        "D": {"body": {"first": 0.7, "first_ci": [0.5, 0.9], "total": 0.73, "total_ci": [0.49, 0.97]}}}}
    text = html.unescape(_section_sensitivity({"sensitivity": sens}))
    assert "(532, 586) N s/m" in text and "64 pick-freeze rows" in text
    assert text.index("body") < text.index("seat_fl")  # by total index, largest first
    assert "[0.450, 0.930]" in text and "0.690" in text and "robust cost's integrand" in text
    assert "did not run" in _section_sensitivity({"sensitivity": None})


def test_sensitivity_section_names_each_design_variable_in_its_own_units():
    # a user's case: a stiffness [N/m] and a damping [N s/m]; the section put the first one's
    # unit after the whole design, "(50000, 900) N/m". An entry that is not a mapping (a
    # damaged file) is "n/a", not an AttributeError that loses the whole report
    from robustmbs.study._report import _section_sensitivity

    case = {"design_variables": [{"name": "k", "units": "N/m"}, {"name": "c", "units": "N s/m"}]}
    sens = {"design": [5.0e4, 900.0], "n": 32,
            "indices": {"G1": {"body": {"first": 0.5, "first_ci": [0.2, 0.8], "total": 0.6,
                                        "total_ci": [0.3, 0.9]}, "seat": None}}}
    text = html.unescape(_section_sensitivity({"case": case, "sensitivity": sens}))
    assert ") N/m" not in text and ") N s/m" not in text
    assert "d (k, c) = (50000, 900) from" in text
    assert text.index("body") < text.index("seat") and "n/a" in text
    same = {"design_variables": [{"name": "c1", "units": "N s/m"}, {"name": "c2", "units": "N s/m"}]}
    text = html.unescape(_section_sensitivity({"case": same, "sensitivity": sens}))
    assert "(c1, c2) = (50000, 900) N s/m" in text


def test_an_optimum_on_a_bound_is_said_so():
    # the quarter car's optimal spring rate sat on its lower bound, 10000 N/m, and nothing said
    # so: the box's answer, not the model's
    from robustmbs.study._figures import bounds_reached
    from robustmbs.study._report import _section_summary

    case = {"design_variables": [{"name": "damping", "units": "N s/m", "lower": 300.0, "upper": 5000.0},
                                 {"name": "spring_rate", "units": "N/m", "lower": 1e4, "upper": 6e4}]}
    s = {"case": case, "d_opt": [2695.8, 10000.0], "d_init": [1500.0, 22000.0]}
    assert bounds_reached(s) == [{"name": "spring_rate", "units": "N/m", "bound": "lower", "value": 1e4}]
    assert bounds_reached({**s, "d_opt": [5000.0 - 4.0, 30000.0]})[0]["bound"] == "upper"  # within 1e-3 of 4700
    assert bounds_reached({**s, "d_opt": [2695.8, 10100.0]}) == []  # 2e-3 of the range inside
    assert bounds_reached({"d_opt": [1.0]}) == [] and bounds_reached({**s, "d_opt": [1.0]}) == []
    text = html.unescape(_section_summary(s))
    assert "spring_rate is at its lower bound (10000 N/m)" in text and "damping is at" not in text
    # the machine mount's stiffness at 1e5 N/m read "(1.00000e+05 N/m)" under "(100000, 668)"
    case["design_variables"][1].update(lower=1e5, upper=6e5)
    text = html.unescape(_section_summary({**s, "d_opt": [667.7, 1e5]}))
    assert "= (668, 100000)" in text and "spring_rate is at its lower bound (100000 N/m)" in text
