"""Fixtures shared by the study's test files.

``synthetic_results``: the contract-shaped synthetic results directory of test_figures.py with
every figure drawn in every format and report.html written, once per session. test_figures.py,
test_report.py and test_report_browser.py each drew the same figures from the same directory
(~10 s each); they only read it (a test that writes next to it works on a copy).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("_study_synthetic_conftest", Path(__file__).with_name("test_figures.py"))
_synthetic = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_synthetic)


@pytest.fixture(scope="session")
def synthetic_results(tmp_path_factory):
    """(out, summary, figure files, report path) of the synthetic study, drawn once."""
    from robustmbs.study._figures import make_figures
    from robustmbs.study._report import write_report

    out = tmp_path_factory.mktemp("synthetic") / "robustmbs-results"
    summary = _synthetic.write_results(out)
    files = make_figures(out)  # png, pdf and svg: the report inlines the SVG and links the others
    return out, summary, files, write_report(out)
