"""robustmbs.study: robust-design studies of any model, from one file or command.

A study runs a **case**: a model (a factory of one's own module or a built-in), its uncertain
parameters X^f, its named design variables X^d, the excitation, and the performance
components g with their targets g*. The embedded default is the paper's application, the
reference vehicle on an ISO 8608 road (``reference_study.toml``).

- :func:`load_config` / :func:`default_config`: a case file (TOML), validated into a
  :class:`CaseConfig` (alias :data:`StudyConfig`; one error listing every problem with its
  place in the file); :func:`build_case` resolves it against its model into a :class:`Case`
  (every name checked, every problem at once);
- :func:`run_study` (alias :func:`run_case`): the whole study into a results directory
  (``summary.json``, ``study.nc``, ``table1.md``/``.csv``, the figures and the report);
- the pieces, for scripts and the command line: :func:`calibrate_speed`,
  :func:`simulate_design` (one deterministic run), :func:`propagate` (Monte Carlo at one
  design), :func:`optimize_design`, :func:`robustness_study`, :func:`sensitivity` (Sobol
  indices per group of uncertain inputs), and :class:`CaseProblem`
  (``performance(d, level)`` for :mod:`robustmbs.design`);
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
from robustmbs.study._case import Case, as_case, build_case, case_of, parameter_space, sample_parameters
from robustmbs.study._case_config import (
    CaseConfig,
    StudyConfig,
    default_config,
    is_case_document,
    load_config,
    validate_config,
)
from robustmbs.study._case_frequency import CaseProblem
from robustmbs.study._config import FULL_BUDGET
from robustmbs.study._run import (
    PAPER,
    StudyResult,
    calibrate_speed,
    load_samples,
    run_case,
    run_study,
    samples_table,
)
from robustmbs.study._sensitivity import Sensitivity, sensitivity
from robustmbs.study._summary import StudySummary, load_summary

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
    "Sensitivity",
    "StudyConfig",
    "StudyResult",
    "StudySummary",
    "as_case",
    "build_case",
    "calibrate_speed",
    "case_of",
    "default_config",
    "is_case_document",
    "load_config",
    "load_results",
    "load_samples",
    "load_summary",
    "make_figures",
    "optimize_design",
    "parameter_space",
    "propagate",
    "robustness_study",
    "run_case",
    "run_study",
    "sample_parameters",
    "samples_table",
    "sensitivity",
    "simulate_design",
    "validate_config",
    "write_report",
]
