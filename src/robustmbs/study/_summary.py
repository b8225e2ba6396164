"""The study's summary as a typed, frozen record: what ``summary.json`` holds, field by field.

:func:`robustmbs.study.run_study` fills a :class:`StudySummary` and writes its
:meth:`StudySummary.to_json`; readers (the command line, scripts) get it back with
:func:`load_summary`, which checks that every field is there (a summary of another version, or
a damaged file, is one clear error instead of a ``KeyError`` later).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robustmbs.errors import InputError

__all__ = ["StudySummary", "load_summary"]


def squared_units(units: str) -> str:
    """The square of a unit as the tables and figures write it: ``m`` -> ``m^2``, a compound
    unit in brackets, ``m/s^2`` -> ``(m/s^2)^2``."""
    return f"{units}^2" if units.isascii() and units.isalpha() else f"({units})^2"


@dataclass(frozen=True)
class StudySummary:
    """The summary of a study (``summary.json``).

    Attributes
    ----------
    name : str
        The case's name.
    case : dict
        The case's names, units, bounds, targets and constraints (:meth:`Case.describe`).
    design_names, performance_names : list of str
        The design variables and the performance components, in their order.
    V : float or None
        The speed [m/s] of an ISO road (None for a PSD excitation); ``V_calibration`` how.
    d_init, d_opt : list of float
        The initial and the robust design.
    target, weights : list of float
        g* and the weights of the cost ``D = E sum_k w_k (G_k - g*_k)^2``.
    level : float
        The uncertainty level of the study.
    init, opt, init_time, opt_time : dict
        The statistics at d_init and d_opt by the frequency and the time path: ``n_samples``,
        ``n_failed``, ``mean_G``, ``var_G`` with their intervals (the components' units), ``D``
        with its interval, ``variance_part``, ``bias2``, ``solver``, ``sampler`` ("mc"; the
        frequency columns "lhs" or "sobol" with ``budget.sampler``, then also ``replicates``,
        ``n_per_replicate`` and ``interval``: every interval from the replicates' spread,
        Student t with ``replicates - 1`` degrees of freedom, ``variance_part = D - bias2``).
    init_mf, opt_mf : dict or None
        The time path with the frequency path as a control variate (None with too few samples),
        always on the Monte Carlo samples (``low_fidelity_samples`` says so where the table's
        sampler is another).
    sensitivity : dict or None
        Sobol indices at d_opt (None when ``budget.sensitivity_samples`` is 0).
    time_vs_frequency : dict or None
        The two paths on the same samples.
    optimisation, robustness, budget, store, versions, config : dict
        How the optimum was found, its robustness to the level, the budget and the machine's
        workers, the store's recomputed blocks, the versions, the validated case file.
    distinguishable : bool
        Whether the optimum is told apart from its neighbours (paired differences).
    seed : int
    timings_s : dict of str to float
        Wall time of each stage [s].
    paper : dict or None
        The paper's published values, for the paper's own application.
    """

    name: str
    case: dict
    design_names: list
    performance_names: list
    V: float | None
    V_calibration: dict
    d_init: list
    d_opt: list
    target: list
    weights: list
    level: float
    init: dict
    opt: dict
    init_time: dict
    opt_time: dict
    time_vs_frequency: dict | None
    optimisation: dict
    distinguishable: bool
    budget: dict
    seed: int
    timings_s: dict
    store: dict
    robustness: dict
    versions: dict
    config: dict
    init_mf: dict | None = None
    opt_mf: dict | None = None
    sensitivity: dict | None = None
    paper: dict | None = field(default=None)

    def to_json(self) -> dict[str, Any]:
        """The content of ``summary.json`` (optional fields that are None left out)."""
        d = dataclasses.asdict(self)
        for key in ("init_mf", "opt_mf", "paper"):
            if d[key] is None:
                del d[key]
        return d

    @classmethod
    def from_json(cls, data: Any, *, source: str = "summary") -> StudySummary:
        """The summary from ``summary.json``'s content; one InputError naming what is missing."""
        if not isinstance(data, dict):
            raise InputError(f"{source} must hold a JSON object, got {type(data).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        required = {f.name for f in dataclasses.fields(cls)
                    if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
        missing = sorted(required - set(data))
        if missing:
            raise InputError(f"{source} is not a summary of this version of robustmbs: it lacks {missing}")
        return cls(**{k: v for k, v in data.items() if k in names})


def load_summary(out: str | Path) -> StudySummary:
    """The :class:`StudySummary` of a results directory (its ``summary.json``).

    Raises
    ------
    InputError
        No summary.json, not JSON, or not a summary of this version (the missing fields named).
    """
    path = Path(out) / "summary.json"
    if not path.is_file():
        raise InputError(f"`out` must be a results directory with summary.json, got {str(out)!r}")
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path} is not a study's summary (not valid JSON: {err})") from None
    return StudySummary.from_json(data, source=str(path))
