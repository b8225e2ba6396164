"""robustmbs.study: robust-design studies, from one file or command.

- robust-design cases for any model: :func:`load_case_config` (a case file, TOML) into a
  :class:`CaseConfig`, :func:`build_case` against its model into a :class:`Case`, and
  :func:`run_case` (the whole study of it into a results directory), with
  :class:`CaseProblem` (``performance(d, level)`` for :mod:`robustmbs.design`);

The reference ride-comfort study of the paper:

- :func:`load_config` / :func:`default_config`: a study file (TOML), validated into a
  :class:`StudyConfig` (one error listing every problem with its place in the file);
- :func:`run_study`: the whole study into a results directory (``summary.json``,
  ``study.nc``, ``table1.md``/``.csv``, then figures and report);
- the pieces, for scripts and the command line: :func:`calibrate_speed`,
  :func:`simulate_design` (one deterministic run), :func:`propagate` (Monte Carlo at one
  design), :func:`optimize_design`, :func:`robustness_study`, and
  :class:`RideComfortProblem` (``performance(d, level)`` for :mod:`robustmbs.design`);
- from a finished results directory: :func:`make_figures` (the paper's figures and more) and
  :func:`write_report` (a self-contained HTML report), with :data:`PAPER_RESULTS`.
"""

from typing import Any

from robustmbs.study._api import (
    DesignRun,
    Optimisation,
    Propagation,
    optimize_design,
    propagate,
    robustness_study,
    simulate_design,
)
from robustmbs.study._case import Case, build_case, case_of
from robustmbs.study._case_config import CaseConfig, is_case_document, load_case_config, validate_case_config
from robustmbs.study._case_frequency import CaseProblem
from robustmbs.study._case_run import calibrate, run_case
from robustmbs.study._config import FULL_BUDGET, StudyConfig, default_config, load_config
from robustmbs.study._problem import RideComfortProblem, parameter_space
from robustmbs.study._run import PAPER, StudyResult, calibrate_speed, run_study

# The figures and the report need matplotlib, which takes about a second to import: they
# are loaded on first use, so that importing the study (a Monte Carlo worker does) stays cheap.
_LAZY = {
    "FIGURE_NAMES": "robustmbs.study._figures",
    "FigureFiles": "robustmbs.study._figures",
    "load_results": "robustmbs.study._figures",
    "make_figures": "robustmbs.study._figures",
    "PAPER_RESULTS": "robustmbs.study._report",
    "write_report": "robustmbs.study._report",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "FIGURE_NAMES",
    "FULL_BUDGET",
    "PAPER",
    "PAPER_RESULTS",
    "Case",
    "CaseConfig",
    "CaseProblem",
    "DesignRun",
    "FigureFiles",
    "Optimisation",
    "Propagation",
    "RideComfortProblem",
    "StudyConfig",
    "StudyResult",
    "build_case",
    "calibrate",
    "calibrate_speed",
    "case_of",
    "default_config",
    "is_case_document",
    "load_case_config",
    "load_config",
    "load_results",
    "make_figures",
    "optimize_design",
    "parameter_space",
    "propagate",
    "robustness_study",
    "run_case",
    "run_study",
    "simulate_design",
    "validate_case_config",
    "write_report",
]
