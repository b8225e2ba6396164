"""The study of any case, end to end: from a :class:`Case` to a results directory.

The stages, each a function of the case (and each Monte Carlo stage stored under
``OUT/samples/`` so that a killed run resumes with the same numbers):

1. :func:`calibrate` the speed when the case asks for it (the nominal model at d_init);
2. :meth:`CaseSession.bank`: the samples linearised once per level (an affine case) or their
   validity checked (the general route re-linearises per design);
3. the cost map over the box (every pair of variables for n_d = 2; a full factorial for
   n_d = 1 or 3+, shown as slices through its best point) and the optimum;
4. the statistics at d_init and d_opt with intervals, and the convergence of D;
5. the sensitivity at d_opt (when ``budget.sensitivity_samples`` asks for it) and the robustness
   of the optimum to the uncertainty level;
6. the time-domain verification (the paper's method) at both designs and the frequency path's
   PSDs at its frequencies: last, as no stage before needs it (on a first run the command line
   compiles the RK4 kernel beside the stages before it);
7. ``summary.json``, ``study.nc``, ``table1.md``/``.csv``, the figures and the report.

Names in every output come from the case (design variables, performance components).
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import platform
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy
import scipy.optimize as sopt
import xarray as xr

import robustmbs
from robustmbs import design as rd
from robustmbs._files import OutputError, OutputFolder
from robustmbs.comfort import periodogram, weighting
from robustmbs.errors import InputError
from robustmbs.stochastic import (
    MonteCarloSampler,
    ReplicatedSampler,
    check_memory,
    estimate_memory,
    make_executor,
    make_sampler,
    replicate_mean,
    replicate_variance,
    run_monte_carlo,
)
from robustmbs.stochastic._store import BlockStore
from robustmbs.study._case import Case, as_case, build_case, parameter_space
from robustmbs.study._case_config import CaseConfig
from robustmbs.study._case_frequency import CaseBank, CaseLinearisation, CaseProblem, field_names
from robustmbs.study._case_time import CaseTimeDomain, excitation_signals, time_method, time_record
from robustmbs.study._paper import PAPER
from robustmbs.study._summary import StudySummary, squared_units

__all__ = ["PAPER", "CaseSession", "StudyResult", "calibrate_speed", "load_samples", "nominal_bank", "run_case",
           "run_study", "samples_table"]

class _NullStudyProgress:
    def stage(self, name: str) -> None:
        pass

    def start(self, total: int) -> None:
        pass

    def advance(self, n: int = 1) -> None:
        pass

    def finish(self) -> None:
        pass


@dataclass(frozen=True, eq=False)
class StudyResult:
    """What :func:`run_study` wrote, in memory.

    Attributes
    ----------
    out : pathlib.Path
        The results directory.
    summary : dict
        The content of ``summary.json`` (:attr:`typed`: the same as a :class:`StudySummary`).
    dataset : xarray.Dataset
        The content of ``study.nc``.
    design : robustmbs.design.DesignResult
        The optimisation (frequency path).
    cost_map : robustmbs.design.CostMap
    robustness : robustmbs.design.RobustnessResult
    timings_s : dict of str to float
        Wall time of each stage [s].
    """

    out: Path
    summary: dict
    dataset: xr.Dataset = field(repr=False)
    design: Any = field(repr=False)
    cost_map: Any = field(repr=False)
    robustness: Any = field(repr=False)
    timings_s: dict = field(default_factory=dict)

    @property
    def typed(self) -> Any:
        """The summary as a :class:`~robustmbs.study.StudySummary`."""
        return StudySummary.from_json(self.summary)



def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _convergence(G: np.ndarray, target: np.ndarray, n_points: int = 20) -> dict[str, np.ndarray]:
    """Running estimate of D and its interval against N (first N valid samples)."""
    Gv = G[np.all(np.isfinite(G), axis=1)]
    n_max = Gv.shape[0]
    ns = np.unique(np.geomspace(min(5, n_max), n_max, n_points).astype(int))
    ns = ns[ns >= 2]
    est = [rd.robust_cost(Gv[:n], target) for n in ns]
    return {
        "n": ns,
        "D": np.array([e.value for e in est]),
        "lo": np.array([e.ci_low for e in est]),
        "hi": np.array([e.ci_high for e in est]),
    }


def _n_workers(ex: Any) -> int:
    return int(getattr(ex, "n_workers", None) or getattr(ex, "workers", None) or 1)


class _Stage:
    """Times a stage and tells the progress object its name."""

    def __init__(self, name: str, timings: dict[str, float], progress: Any):
        self.name, self.timings, self.progress = name, timings, progress

    def __enter__(self) -> _Stage:
        stage = getattr(self.progress, "stage", None)
        if callable(stage):
            stage(self.name)
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.timings[self.name] = self.timings.get(self.name, 0.0) + time.perf_counter() - self.t0


def _extras(folder: OutputFolder) -> None:
    """The figures and the report of the results (matplotlib is imported here only), recorded in
    the folder's manifest as files this run wrote."""
    from robustmbs.study._figures import make_figures
    from robustmbs.study._report import write_report

    files = make_figures(folder.path)
    for paths in files.values():
        for path in paths:
            folder.record(Path(path).relative_to(folder.path))
    folder.record(Path(write_report(folder.path)).relative_to(folder.path))


#: Most designs of a full-factorial cost map with three or more variables.
_MAX_MAP_DESIGNS = 729


def _speed_needed(case: Case) -> bool:
    return case.excitation.kind == "iso8608"


def nominal_bank(case: Case) -> CaseBank:
    """The nominal model (level 0, one sample) linearised at d_init."""
    from robustmbs.study._case import sample_parameters
    from robustmbs.study._case_frequency import linear_arrays

    params, mult = sample_parameters(case, [0], 0.0)
    arrays = linear_arrays(case, params, mult, case.d_init, slopes=case.affine)
    return CaseBank(arrays, np.ones(1, bool), tuple(case.d_init), np.arange(1))


def calibrate_speed(config: Any) -> tuple[float | None, dict[str, Any]]:
    """The speed [m/s] of an ISO road, given or calibrated, and how (for summary.json).

    With ``excitation.speed = "calibrate"``: Brent's method in ``calibration.bracket`` on the
    speed at which the nominal model (every uncertain parameter at its mean) at d_init, by
    the frequency path, has the calibration component equal to its target.
    """
    case = as_case(config)
    e = case.config.excitation
    if not _speed_needed(case):
        return None, {"method": "no speed (a PSD excitation)", "result": None}
    if e.speed != "calibrate":
        return float(e.speed), {"method": "given in the case file", "result": float(e.speed)}
    cal = e.calibration
    k = case.performance_names.index(cal.component)
    bank = nominal_bank(case)

    def value(v: float) -> np.ndarray:
        prob = CaseProblem(case, speed=v, bank=lambda level: bank, n_samples=1)
        return prob.performance(case.d_init, 0.0)[0][0]

    def gap(v: float) -> float:
        return float(value(v)[k]) - cal.target

    lo, hi = cal.bracket
    g_lo, g_hi = gap(lo), gap(hi)
    if not g_lo * g_hi <= 0:
        raise InputError(
            f"`excitation.calibration.bracket` = ({lo}, {hi}) m/s must bracket the speed at which the nominal "
            f"{cal.component} = {cal.target}; there it is {g_lo + cal.target:.4g} and {g_hi + cal.target:.4g}")
    v = float(sopt.brentq(gap, lo, hi, xtol=1e-6, rtol=1e-10))
    return v, {
        "method": f"brentq on V so that {cal.component} of the nominal model (mean parameters) at d_init, "
        "frequency path (linearised about the static equilibrium), equals the target",
        "quantity": cal.component, "target": cal.target, "bracket": [lo, hi], "result": v,
        "nominal_G": value(v).tolist(),
    }


class CaseSession:
    """An executor and the linearised samples of each level, read through the Monte Carlo
    driver and its store (``samples_dir/linear_level<level>``), shared by the stages."""

    def __init__(self, case: Case, samples_dir: Path | None, *, progress: Any = None, n_samples: int | None = None):
        cfg = case.config
        self.case, self.samples_dir, self.progress = case, samples_dir, progress
        self.executor = make_executor(cfg.execution.executor, workers=cfg.execution.workers,
                                      scheduler=cfg.execution.scheduler,
                                      no_worker_timeout=cfg.execution.no_worker_timeout)
        self.workers = _n_workers(self.executor)
        # everything a sample's result depends on: the whole case but the budget and execution
        data = cfg.model_dump()
        self.common_meta = {"case": json.dumps({k: v for k, v in data.items() if k not in ("budget", "execution",
                                                                                            "name")},
                                               sort_keys=True, default=str),
                            "model": case.model_digest, "seed": cfg.seed}
        self.n_samples = n_samples
        self.recomputed: list[str] = []
        self._banks: dict[float, CaseBank] = {}
        self._sampler_banks: dict[tuple[float, str], CaseBank] = {}

    def block_size(self, n: int) -> int:
        return max(1, min(self.case.config.budget.block_size, math.ceil(n / self.workers)))

    def bank(self, level: float) -> CaseBank:
        lv = float(level)
        if lv not in self._banks:
            b, case = self.case.config.budget, self.case
            n = b.robustness_samples
            if self.n_samples is not None:
                n = self.n_samples
            elif lv == float(case.config.uncertainty.level):
                n = max(n, b.map_samples, b.table_samples)
            d_ref = tuple(float(x) for x in case.d_init)
            bs = self.block_size(n)
            base = None if case.base_dir is None else str(case.base_dir)
            res = run_monte_carlo(
                CaseLinearisation(case.config, base, lv, d_ref), n_samples=n, seed=case.config.seed,
                block_size=bs, executor=self.executor,
                store=None if self.samples_dir is None else self.samples_dir / f"linear_level{lv:g}",
                resume=True, progress=self.progress,
                metadata={**self.common_meta, "stage": "linearisation", "level": lv, "d_ref": list(d_ref)},
                dims=_bank_dims(case), units=_bank_units(case),
            )
            self.recomputed += list(res.recomputed)
            if not np.any(res.status == 0):
                raise InputError(_all_failed(f"the linearisation at level {lv:g}", res))
            # writable C arrays: read back from the store they may be read-only views, which the
            # compiled kernels would be specialised for anew (slower, with a performance warning)
            arrays = {k: np.require(res.outputs[k].values, dtype=float, requirements=("C", "W"))
                      for k in field_names(case)}
            self._banks[lv] = CaseBank(arrays, res.status == 0, d_ref, np.arange(n))
        return self._banks[lv]

    def sampler_bank(self, level: float, sampler: ReplicatedSampler) -> CaseBank:
        """The samples ``0 .. sampler.n_total - 1`` of ``sampler`` at ``level``, linearised as
        :meth:`bank` does, in their own store (``samples_dir/linear_level<level>_<kind><R>x<n>``: a design of other
        sizes is another store, so a budget change stays resumable)."""
        lv, case = float(level), self.case
        key = (lv, json.dumps(sampler.hyperparameters(), sort_keys=True))
        if key not in self._sampler_banks:
            n = sampler.n_total
            d_ref = tuple(float(x) for x in case.d_init)
            base = None if case.base_dir is None else str(case.base_dir)
            res = run_monte_carlo(
                CaseLinearisation(case.config, base, lv, d_ref, sampler), n_samples=n, seed=case.config.seed,
                block_size=self.block_size(n), executor=self.executor,
                store=None if self.samples_dir is None else self.samples_dir
                / f"linear_level{lv:g}_{sampler.kind}{sampler.replicates}x{sampler.n_per_replicate}",
                resume=True, progress=self.progress,
                metadata={**self.common_meta, "stage": "linearisation", "level": lv, "d_ref": list(d_ref),
                          "sampler": sampler.hyperparameters()},
                dims=_bank_dims(case), units=_bank_units(case),
            )
            self.recomputed += list(res.recomputed)
            if not np.any(res.status == 0):
                raise InputError(_all_failed(f"the linearisation of the {sampler.kind} design at level {lv:g}", res))
            arrays = {k: np.require(res.outputs[k].values, dtype=float, requirements=("C", "W"))
                      for k in field_names(case)}
            germs = sampler.uniforms(case.config.seed, np.arange(n), parameter_space(case).n_germs)
            self._sampler_banks[key] = CaseBank(arrays, res.status == 0, d_ref, np.arange(n), germs)
        return self._sampler_banks[key]

    def close(self) -> None:
        self.executor.close()


#: Fewest time-domain samples, valid by both paths, for the multi-fidelity columns (their
#: leave-one-out coefficients need them: robustmbs.stochastic.multifidelity_mean).
_MF_MIN_PAIRS = 4


def _mf_stats(c: Any, scale: np.ndarray) -> dict[str, Any]:
    """A multi-fidelity column of the statistics table (the time path with the frequency path as
    its control variate), G in the components' own units."""
    m, v, D = c.mean_G, c.var_G, c.D
    return {
        "n_samples": int(D.n), "n_extra": int(D.m), "n_failed": int(c.n_failed),
        "mean_G": (np.asarray(m.value) / scale).tolist(),
        "mean_G_ci": (np.stack([m.ci_low, m.ci_high], -1) / scale[:, None]).tolist(),
        "var_G": (np.asarray(v.value) / scale**2).tolist(),
        "var_G_ci": (np.stack([v.ci_low, v.ci_high], -1) / scale[:, None] ** 2).tolist(),
        "D": float(D.value), "D_ci": [float(D.ci_low), float(D.ci_high)],
        "D_variance_reduction": float(D.variance_reduction), "D_n_equivalent": float(D.n_equivalent),
        "mean_G_variance_reduction": np.asarray(m.variance_reduction, float).tolist(),
        "solver": "nonlinear with the frequency path as control variate (multi-fidelity)",
    }


def _all_failed(stage: str, res: Any) -> str:
    """The message of a stage whose every sample failed: the count and the first reasons."""
    msgs = [m for m in res.messages if m][:3]
    return (f"all {res.status.size} samples of {stage} failed; the first reasons: " + " | ".join(msgs)
            + " (the stored samples are kept: fix the case and run again; `--resume` reuses what is valid)")


def _refinement(refine: int, res: Any, dt: float) -> dict[str, Any] | None:
    """What ``solver.refine`` did in the time-domain stage (None when it is 0): the valid samples
    integrated at a refined step, by step [s], and the samples failed in spite of it."""
    if not refine:
        return None
    ok = res.status == 0
    steps = np.asarray(res.outputs["dt"].values)[ok]
    finer = steps[steps < dt]
    values, counts = np.unique(finer, return_counts=True)
    return {"refine": int(refine), "dt": float(dt), "n_refined": int(finer.size),
            "refined_steps_s": {f"{v:.6g}": int(c) for v, c in zip(values, counts, strict=True)},
            "n_failed": int(np.count_nonzero(~ok)),
            "note": "samples whose integration failed at dt were run again with the step halved, up to "
                    "`refine` times, on the same excitation record and output grid; the failed ones failed at "
                    "every step"}


#: The Monte Carlo stores this study writes under OUT/samples (cleared without --resume).
_STORES = ("linear_level", "time_domain", "propagate_time")


def _clear_stores(samples: Path) -> list[str]:
    """Without --resume: delete the block files of this study's stores and nothing else; return
    the other files found there (a user's), which are left alone."""
    kept = []
    for sub in sorted(samples.iterdir()):
        if sub.is_dir() and not sub.is_symlink() and sub.name.startswith(_STORES):
            kept += [f"{sub.name}/{n}" for n in BlockStore(sub).clear()]
        else:
            kept.append(sub.name)
    return kept


def _check_memory(case: Case, workers: int, block_size: int) -> None:
    """Refuse, before any work, a request that needs more memory than the machine has."""
    b = case.config.budget
    rec = time_record(case.config)
    n_lin = max(b.map_samples, b.table_samples, b.robustness_samples)
    nu = len(case.excitation.drivers)
    # the linearisation bank per sample: M, K, C and each design variable's slopes, at most
    # n_dof x n_dof each (an upper bound), and the input matrices B
    n_dof = case.asm.n_dof
    check_memory(estimate_memory(n_samples=n_lin, values_per_sample=(4 + 2 * case.n_d) * n_dof**2 + 3 * n_dof * nu,
                                 block_size=block_size, workers=workers),
                 what="the linearisation bank")
    # the time path: each sample's records (the bodies' states, the points, the inputs)
    channels = 13 * case.asm.n_dynamic + 9 * len(case.points) + nu
    # kept per sample: the periodogram (about n_t / 2 bins) of each component at the two designs
    check_memory(estimate_memory(n_samples=b.time_samples, values_per_sample=2 * case.n_g * (rec.n_t // 2),
                                 block_size=max(1, min(b.block_size, b.time_samples)), workers=workers,
                                 work_per_sample=2 * rec.n_t * channels * 8),
                 what=f"the time-domain stage ({b.time_samples} samples of {rec.n_t} steps at 2 designs)")


def _grids(case: Case, n_grid: int) -> list[np.ndarray]:
    n = n_grid if case.n_d <= 2 else max(2, min(n_grid, math.floor(_MAX_MAP_DESIGNS ** (1 / case.n_d))))
    return [np.linspace(v.lower, v.upper, n) for v in case.variables]


def _method(case: Case) -> str:
    m = case.config.design.method
    if m != "auto":
        return m
    return "nested" if case.n_d == 2 and case.affine and not case.config.design.constraints else "Nelder-Mead"


def _stats(c: rd.CostEstimate, solver: str, scale: np.ndarray) -> dict[str, Any]:
    """One column of the statistics table, G in the components' own units."""
    return {
        "n_samples": int(c.n_total), "n_failed": int(c.n_failed),
        "mean_G": (np.asarray(c.mean_G.value) / scale).tolist(),
        "mean_G_ci": (np.stack([c.mean_G.ci_low, c.mean_G.ci_high], -1) / scale[:, None]).tolist(),
        "var_G": (np.asarray(c.var_G.value) / scale**2).tolist(),
        "var_G_ci": (np.stack([c.var_G.ci_low, c.var_G.ci_high], -1) / scale[:, None] ** 2).tolist(),
        "D": float(c.value), "D_ci": [float(c.ci_low), float(c.ci_high)],
        "variance_part": float(c.variance_part), "bias2": float(c.bias2), "solver": solver,
        "sampler": "mc",
    }


def _replicate_stats(G: np.ndarray, target: np.ndarray, rep: np.ndarray, scale: np.ndarray,
                     sampler: ReplicatedSampler) -> dict[str, Any]:
    """One frequency column of the statistics table from a replicated design: G (N, n_g)
    scaled, NaN where a sample failed; every interval from the replicates' spread (Student t,
    R - 1 degrees of freedom), never from the independent-sample formula."""
    m = replicate_mean(G, rep)
    v = replicate_variance(G, rep)
    D = replicate_mean(np.sum((G - target) ** 2, axis=1), rep)
    bias2 = float(np.sum((np.asarray(m.value) - target) ** 2))
    return {
        "n_samples": int(G.shape[0]), "n_failed": int(G.shape[0] - D.n),
        "mean_G": (np.asarray(m.value) / scale).tolist(),
        "mean_G_ci": (np.stack([m.ci_low, m.ci_high], -1) / scale[:, None]).tolist(),
        "var_G": (np.asarray(v.value) / scale**2).tolist(),
        "var_G_ci": (np.stack([v.ci_low, v.ci_high], -1) / scale[:, None] ** 2).tolist(),
        "D": float(D.value), "D_ci": [float(D.ci_low), float(D.ci_high)],
        "variance_part": float(D.value) - bias2, "bias2": bias2, "solver": "frequency",
        "sampler": sampler.kind, "replicates": sampler.replicates, "n_per_replicate": sampler.n_per_replicate,
        "interval": f"Student t ({sampler.replicates - 1} degrees of freedom) over the {sampler.replicates} "
        "independent replicates: the means and D the mean of the replicates' estimates, the variances unbiased "
        "from the replicates' moments with a delete-one-replicate jackknife error",
    }


def _replicate_convergence(G: np.ndarray, target: np.ndarray, rep: np.ndarray) -> dict[str, np.ndarray]:
    """D and its interval against N for a replicated design: the first k replicates, k >= 2."""
    Y = np.sum((G - target) ** 2, axis=1)
    labels = np.unique(rep)
    est = [(int(np.sum(rep <= labels[k])), replicate_mean(Y[rep <= labels[k]], rep[rep <= labels[k]]))
           for k in range(1, labels.size)]
    return {"n": np.array([n for n, _ in est]), "D": np.array([e.value for _, e in est]),
            "lo": np.array([e.ci_low for _, e in est]), "hi": np.array([e.ci_high for _, e in est])}


def _g_units(case: Case) -> str:
    """The units of G: the components' own where they share one, else per component."""
    units = [o.units for o in case.outputs]
    return units[0] if len(set(units)) == 1 else "per component: " + ", ".join(
        f"{o.name} {o.units}" for o in case.outputs)


#: Dimensions of the time-domain stores' outputs after ``sample`` (CaseTimeDomain's G and psd).
TIME_DIMS: dict[str, tuple[str, ...]] = {"G": ("design", "g"), "psd": ("design", "g", "frequency")}


def _time_units(case: Case) -> dict[str, str]:
    """Units of the time-domain stores' outputs."""
    return {"G": _g_units(case), "psd": "(component units)^2/Hz"}


def _bank_dims(case: Case) -> dict[str, tuple[str, ...]]:
    """The linearisation bank's dimensions after ``sample`` (robustmbs.study._case_frequency.
    linear_arrays): tangent coordinates, the input matrices' order (B0, B1, B2), the inputs, the
    performance components."""
    square, rows = ("coordinate", "coordinate_col"), ("g", "coordinate")
    dims = {"M": square, "K": square, "C": square, "B": ("order", "coordinate", "input"), "Dz": rows, "Dv": rows,
            "D": ("order", "g", "input")}
    for k in range(case.n_d if case.affine else 0):
        dims[f"C_{k}"], dims[f"Dv_{k}"] = square, rows
    return dims


def _bank_units(case: Case) -> dict[str, str]:
    """Units of the bank's arrays: SI in the tangent coordinates (lengths in m, angles in rad)."""
    u = {"M": "kg, kg m^2 (SI, tangent coordinates)", "K": "N/m, N m/rad (SI, tangent coordinates)",
         "C": "N s/m, N m s/rad (SI, tangent coordinates)", "B": "SI (generalised force per unit input)",
         "Dz": "output units per tangent coordinate", "Dv": "output units per tangent velocity",
         "D": "output units per unit input"}
    for k, v in enumerate(case.variables if case.affine else ()):
        u[f"C_{k}"] = f"change of C per unit of {v.name} [{v.units or '1'}]"
        u[f"Dv_{k}"] = f"change of Dv per unit of {v.name} [{v.units or '1'}]"
    return u


def run_study(config: CaseConfig | Case, *, out: str | Path = "robustmbs-results", resume: bool = False,
             progress: Any = None, report: bool = True, base_dir: str | Path | None = None) -> StudyResult:
    """Run the study of a case and write the results directory.

    Parameters
    ----------
    config : CaseConfig or Case
        The case (:func:`robustmbs.study.load_config`: a case file, the embedded reference study
        by default; or built by :func:`build_case`).
    out : str or pathlib.Path
        Results directory (created); ``samples/`` holds the Monte Carlo stores.
    resume : bool
        Reuse the samples stored under ``out/samples`` (the same case: checked) and compute
        only the missing ones; the numbers are identical to an uninterrupted run.
    progress : object, optional
        ``stage(name)``, ``start(total)``, ``advance(n)``, ``finish()``.
    report : bool
        Also draw the figures and write ``report.html``.
    base_dir : str or pathlib.Path, optional
        The case file's folder (a factory module next to it), when ``config`` is a CaseConfig.

    Returns
    -------
    StudyResult
    """
    case = config if isinstance(config, Case) else build_case(config, base_dir) if isinstance(
        config, CaseConfig) else None
    if case is None:
        raise InputError(f"`config` must be a CaseConfig or a Case, got {type(config).__name__}")
    for name, flag in (("resume", resume), ("report", report)):
        if not isinstance(flag, bool):
            raise InputError(f"`{name}` must be True or False, got {flag!r}")
    rec = time_record(case.config)
    if rec.transient + 1.0 > rec.duration:
        raise InputError(f"the time path's transient ({rec.transient} s) must leave at least 1 s of its "
                         f"duration ({rec.duration} s): `budget.time_transient` / `time.transient`")
    with OutputFolder(out) as folder:
        return _run(case, folder, resume=resume, progress=progress, report=report)


def _run(case: Case, folder: OutputFolder, *, resume: bool, progress: Any, report: bool) -> StudyResult:
    """The stages of :func:`run_study` in a locked output folder."""
    cfg, b = case.config, case.config.budget
    rec = time_record(cfg)
    out = folder.path
    samples_dir = folder.subfolder("samples")
    others = [] if resume else _clear_stores(samples_dir)
    prog = progress if progress is not None else _NullStudyProgress()
    timings: dict[str, float] = {}
    t_start = time.perf_counter()
    level = float(cfg.uncertainty.level)
    target = case.target
    scale = case.scale
    box = rd.Box(case.lower, case.upper, names=case.design_names)
    d_init = case.d_init
    method = _method(case)
    session = CaseSession(case, samples_dir, progress=prog)
    workers = session.workers
    lines = 2 if method == "nested" else 0
    try:
        _check_memory(case, workers, session.block_size(max(b.map_samples, b.table_samples)))
    except InputError:
        session.close()
        raise

    def problem(n: int, lines: int = 0) -> CaseProblem:
        return CaseProblem(case, speed=speed, bank=session.bank, n_samples=n, threads=workers, lines=lines,
                           scaled=True)

    try:
        with _Stage("calibration", timings, prog):
            speed, calibration = calibrate_speed(case)
        with _Stage("linearisation", timings, prog):
            session.bank(level)
        p_map = problem(b.map_samples, lines)
        with _Stage("cost_map", timings, prog):
            cmap = rd.cost_map(p_map.performance, box, target=target, grids=_grids(case, b.map_grid), level=level,
                               performance_batch=functools.partial(p_map.performance_batch, rank_update=True),
                               batch_size=None, progress=prog)
        with _Stage("optimisation", timings, prog):
            opt = rd.optimize(p_map.performance, box, target=target, cost_map=cmap, method=method, level=level,
                              performance_batch=p_map.performance_batch, maxfev=b.maxfev, xtol=cfg.design.xtol,
                              progress=prog)
        d_opt = np.asarray(opt.d_opt, float)
        p_tab = problem(b.table_samples)
        with _Stage("table", timings, prog):
            G_tab, ok_tab = p_tab.performance_batch(np.stack([d_init, d_opt]), level)
            if b.sampler == "mc":
                col_init = _stats(rd.robust_cost(G_tab[0], target, ok=ok_tab[0]), "frequency", scale)
                col_opt = _stats(rd.robust_cost(G_tab[1], target, ok=ok_tab[1]), "frequency", scale)
                conv_init = _convergence(G_tab[0], target)
                conv_opt = _convergence(G_tab[1], target)
                G_out, sampler = G_tab, None
            else:
                # the table's own samples, drawn by the replicated design (the map, the optimiser,
                # the time path and its multi-fidelity columns keep the Monte Carlo samples above)
                sampler = make_sampler(b.sampler, b.table_samples, b.replicates)
                qbank = session.sampler_bank(level, sampler)
                p_q = CaseProblem(case, speed=speed, bank=lambda lv, qb=qbank: qb, n_samples=b.table_samples,
                                  threads=workers, scaled=True)
                G_q, ok_q = p_q.performance_batch(np.stack([d_init, d_opt]), level)
                G_q = np.where(ok_q[..., None], G_q, np.nan)
                rep_of = sampler.replicate_of(np.arange(b.table_samples))
                col_init = _replicate_stats(G_q[0], target, rep_of, scale, sampler)
                col_opt = _replicate_stats(G_q[1], target, rep_of, scale, sampler)
                conv_init = _replicate_convergence(G_q[0], target, rep_of)
                conv_opt = _replicate_convergence(G_q[1], target, rep_of)
                G_out = G_q
        sens = None
        if b.sensitivity_samples:
            if b.sensitivity_samples < 8:
                raise InputError(f"`budget.sensitivity_samples` must be 0 (no stage) or >= 8, got "
                                 f"{b.sensitivity_samples}")
            with _Stage("sensitivity", timings, prog):
                from robustmbs.study._sensitivity import sensitivity

                sens = sensitivity(case, d_opt, n=b.sensitivity_samples, speed=speed, threads=workers)
        with _Stage("robustness", timings, prog):
            levels = tuple(float(x) for x in b.robustness_levels)
            p_rob = problem(b.robustness_samples, lines)
            rob = rd.robustness(
                p_rob.performance, box, target=target, levels=levels, reference_level=level,
                grids=_grids(case, b.robustness_grid), method=method,
                performance_batch=functools.partial(p_rob.performance_batch, rank_update=True),
                maxfev=b.robustness_maxfev, xtol=cfg.design.xtol, progress=prog,
            )
        # the time path last: on a first run its RK4 kernel compiles beside the stages above
        # (the command line's compile-ahead), and none of them depends on it
        with _Stage("time_domain", timings, prog):
            base = None if case.base_dir is None else str(case.base_dir)
            td = CaseTimeDomain(cfg, base, (tuple(d_init), tuple(d_opt)), speed, level)
            bs = max(1, min(b.block_size, math.ceil(b.time_samples / workers)))
            tres = run_monte_carlo(
                td, n_samples=b.time_samples, seed=cfg.seed, block_size=bs, executor=session.executor,
                store=samples_dir / "time_domain", resume=True, progress=prog,
                metadata={**session.common_meta, "stage": "time_domain", "level": level,
                          "designs": [d_init.tolist(), d_opt.tolist()], "speed": speed, "record": rec.__dict__,
                          "method": time_method(cfg)},
                dims=TIME_DIMS, units=_time_units(case),
            )
            session.recomputed += list(tres.recomputed)
            if not np.any(tres.status == 0):
                raise InputError(_all_failed("the time-domain verification", tres))
            G_time = np.asarray(tres.outputs["G"].values) * scale  # (n, 2 designs, n_g), scaled
            ok_time = tres.status == 0
            refinement = _refinement(cfg.solver.refine, tres, rec.dt)
            ct_init = rd.robust_cost(G_time[:, 0], target, ok=ok_time)
            ct_opt = rd.robust_cost(G_time[:, 1], target, ok=ok_time)
            acc_f = td.frequencies()
            psd_time = np.asarray(tres.outputs["psd"].values)[ok_time]
        with _Stage("psd", timings, prog):
            p_psd = problem(min(b.time_samples, b.table_samples))
            psd_freq = p_psd.psd(np.stack([d_init, d_opt]), level, f=np.maximum(acc_f, 1e-9))
            psd_freq_mean = np.nanmean(psd_freq[:, ok_time[: psd_freq.shape[1]]], axis=1)
            excitation = _excitation_realisation(case, speed)
    finally:
        session.close()

    # the time path's statistics sharpened by the frequency path on the same samples (a control
    # variate: exactly unbiased for the means and D) and on the table's further samples
    mf: dict[str, Any] = {}
    pairs = 0
    if b.time_samples <= b.table_samples:
        pairs = int(np.sum(ok_time & np.all(np.isfinite(G_tab[:, : b.time_samples]), axis=(0, 2))))
    if pairs >= _MF_MIN_PAIRS:
        G_hi = np.where(ok_time[:, None, None], G_time, np.nan)
        for j, key in enumerate(("init_mf", "opt_mf")):
            c = rd.multifidelity_cost(G_hi[:, j], G_tab[j, : b.time_samples], G_tab[j, b.time_samples :], target)
            mf[key] = _mf_stats(c, scale)
            if b.sampler != "mc":
                mf[key]["low_fidelity_samples"] = (
                    f"the Monte Carlo samples 0..{b.table_samples - 1} (the time path's are the first "
                    f"{b.time_samples}), not the table's {b.sampler} design, which is not paired with the time path")
    G_freq_same = G_tab[:, : b.time_samples] if b.time_samples <= b.table_samples else None
    agreement = None
    if G_freq_same is not None:
        both = ok_time & np.all(np.isfinite(G_freq_same), axis=(0, 2))
        rel = G_time.transpose(1, 0, 2)[:, both] / G_freq_same[:, both] - 1.0
        agreement = {
            "samples": int(both.sum()),
            "mean_relative_difference": np.mean(rel, axis=1).tolist() if both.any() else None,
            "max_abs_relative_difference": np.max(np.abs(rel), axis=1).tolist() if both.any() else None,
            "note": "time path (nonlinear, periodogram) / frequency path (linearised, exact PSD) - 1, "
            "per design [init, opt] and component, on the same samples",
        }
    timings["total"] = time.perf_counter() - t_start
    typed = StudySummary(**_jsonable({
        "name": cfg.name,
        "case": case.describe(),
        "design_names": list(case.design_names),
        "performance_names": list(case.performance_names),
        "V": speed,
        "V_calibration": calibration,
        "d_init": d_init.tolist(),
        "d_opt": d_opt.tolist(),
        "target": [o.target for o in case.outputs],
        "weights": [o.weight for o in case.outputs],
        "level": level,
        "init": col_init,
        "opt": col_opt,
        "init_time": _stats(ct_init, "nonlinear", scale),
        "opt_time": _stats(ct_opt, "nonlinear", scale),
        "init_mf": mf.get("init_mf"), "opt_mf": mf.get("opt_mf"),
        "sensitivity": None if sens is None else sens.as_dict(case.performance_names),
        "time_vs_frequency": agreement,
        "optimisation": {
            "method": opt.method, "success": opt.success, "message": opt.message, "nfev": opt.nfev,
            "nfev_neighbours": opt.nfev_neighbours, "x0": np.asarray(opt.x0).tolist(),
            "is_local_minimum": opt.is_local_minimum, "neighbour_step": opt.neighbour_step,
            "map_best": None if cmap.best_point is None else np.asarray(cmap.best_point).tolist(),
            "route": "affine (rank updates)" if case.affine else "general (re-linearised per design)",
        },
        "distinguishable": bool(opt.distinguishable),
        "budget": {**b.model_dump(), "time_record": rec.__dict__, "time_method": time_method(cfg),
                   "frequency_points": int(p_map.f.size), "executor": cfg.execution.executor, "workers": workers,
                   **({} if refinement is None else {"time_refinement": refinement})},
        "seed": cfg.seed,
        "timings_s": timings,
        "store": {"recomputed_blocks": session.recomputed, "other_files_in_samples": others,
                  "note": "blocks found damaged on resume were recomputed, never trusted"},
        "robustness": {
            "levels": np.asarray(rob.levels).tolist(), "reference_level": rob.reference_level,
            "d_opt": np.asarray(rob.d_opt).tolist(), "D_opt": np.asarray(rob.D_opt).tolist(),
            "D_opt_ci": np.stack([rob.D_opt_ci_low, rob.D_opt_ci_high], -1).tolist(),
            "d_ref": np.asarray(rob.d_ref).tolist(), "D_ref": np.asarray(rob.D_ref).tolist(),
            "D_ref_ci": np.stack([rob.D_ref_ci_low, rob.D_ref_ci_high], -1).tolist(),
            "regret": [float(r.value) for r in rob.regret], "n_samples": b.robustness_samples,
            "grid": b.robustness_grid,
        },
        "versions": {"robustmbs": robustmbs.__version__, "numpy": np.__version__, "scipy": scipy.__version__,
                     "xarray": xr.__version__, "python": platform.python_version()},
        "config": cfg.model_dump(),
        # the paper's application: its numbers to compare with
        "paper": PAPER if cfg.model.factory == "reference_vehicle" and case.performance_names == ("G1", "G2")
        else None,
    }))
    summary = typed.to_json()
    ds = _dataset(case, summary, excitation, acc_f, psd_time, psd_freq_mean, cmap, G_out / scale,
                  G_time / scale, ok_time, conv_init, conv_opt, rob, sampler=sampler)
    _write(folder, summary, ds)
    if report:
        _extras(folder)
    return StudyResult(out=out, summary=summary, dataset=ds, design=opt, cost_map=cmap, robustness=rob,
                       timings_s=timings)


def load_samples(out: str | Path) -> xr.Dataset:
    """Each sample of a finished study, its inputs beside its outputs: ``G_init``, ``G_opt``
    (frequency path) and every ``x_*`` input of ``study.nc``, on the dimension ``sample``
    (``ds.to_dataframe()`` gives a table; multi-axis inputs stay as xarray variables).

    Parameters
    ----------
    out : str or pathlib.Path
        The results directory.

    Returns
    -------
    xarray.Dataset
    """
    path = Path(out) / "study.nc"
    if not path.is_file():
        raise InputError(f"`out` must be a results directory with study.nc, got {str(out)!r}")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            keep = [k for k, v in ds.data_vars.items() if v.dims[:1] == ("sample",)]
            return ds[keep].load()
    except (OSError, ValueError) as err:
        raise InputError(f"{path} cannot be read as a study's results: {err}") from None


def samples_table(out: str | Path) -> Any:
    """:func:`load_samples` as one row per sample (a pandas DataFrame): each component of G at
    d_init and d_opt and each input value, a vector's or tensor's entries as their own columns
    (``x_body_com[x]``, ``x_body_inertia[0,1]``); the germs are left out (they are in study.nc)."""
    import pandas as pd

    ds = load_samples(out)
    cols: dict[str, np.ndarray] = {}
    for name, v in ds.data_vars.items():
        if name == "x_germs":
            continue
        a = np.asarray(v.values)
        labels = [ds[d].values if d in ds.coords else np.arange(ds.sizes[d]) for d in v.dims[1:]]
        if a.ndim == 1:
            cols[name] = a
            continue
        for idx in np.ndindex(*a.shape[1:]):
            key = ",".join(str(labels[k][i]) for k, i in enumerate(idx))
            cols[f"{name}[{key}]"] = a[(slice(None), *idx)]
    return pd.DataFrame(cols, index=pd.Index(np.asarray(ds["sample"].values), name="sample"))


#: :func:`run_study` under the name of the case API.
run_case = run_study


def _excitation_realisation(case: Case, speed: float | None) -> dict[str, np.ndarray]:
    """Sample 0's first excited input, its periodogram and its target PSD."""
    rec = time_record(case.config)
    u = excitation_signals(case, speed, rec, [0])[0]
    k = next(i for i, t in enumerate(case.excitation.track) if t >= 0)
    z = u[k]
    spec = periodogram(z, 1.0 / rec.dt, transient=rec.transient)
    ex = case.excitation
    if ex.kind == "iso8608":
        hi = ex.road.frequency_band(speed)[1] * 1.5
        keep = (spec.f > 0) & (spec.f <= hi)
        target = ex.road.psd_temporal(spec.f[keep], speed)
    else:
        keep = (spec.f > 0) & (spec.f <= ex.f[-1] * 1.5)
        target = np.interp(spec.f[keep], ex.f, ex.psd[ex.track[k]], left=0.0, right=0.0)
    return {"t": np.arange(z.size) * rec.dt, "z": z, "f": spec.f[keep], "psd": spec.S[keep], "target": target,
            "input": ex.inputs[k]}


def _dataset(case, summary, road, acc_f, psd_time, psd_freq_mean, cmap, G_tab, G_time, ok_time,
             conv_init, conv_opt, rob, *, sampler: ReplicatedSampler | None = None) -> xr.Dataset:
    n_g = case.n_g
    G_time = np.where(ok_time[:, None, None], G_time, np.nan)
    tmean = np.nanmean(psd_time, axis=0) if psd_time.shape[0] else np.full((2, n_g, acc_f.size), np.nan)
    units = [o.units for o in case.outputs]
    # the components' own unit where they share one: Fig. 4's axis reads "(m/s^2)^2/Hz"
    pu = {"units": f"{squared_units(units[0])}/Hz" if len(set(units)) == 1 else "(component units)^2/Hz"}
    data: dict[str, tuple] = {
        "road_t": (("t_road",), road["t"], {"units": "s", "long_name": "time"}),
        "road_z": (("t_road",), road["z"], {"units": "m", "long_name": f"input {road['input']}, sample 0"}),
        "road_f": (("f_road",), road["f"], {"units": "Hz"}),
        "road_psd_target": (("f_road",), road["target"], {"long_name": "target PSD of the input (one-sided)"}),
        "road_psd_estimate": (("f_road",), road["psd"], {"long_name": "periodogram of road_z after the transient"}),
        "acc_f": (("f_acc",), acc_f, {"units": "Hz"}),
        # the PSDs' component axis is "point" as in the reference study's results (one per
        # performance component, named by the coordinate `point`)
        "acc_psd_init": (("point", "f_acc"), tmean[0], {**pu, "long_name": "mean PSD of each component at "
                                                                       "d_init, time path"}),
        "acc_psd_opt": (("point", "f_acc"), tmean[1], {**pu, "long_name": "mean PSD at d_opt, time path"}),
        "acc_psd_init_freq": (("point", "f_acc"), psd_freq_mean[0], {**pu, "long_name": "mean PSD at d_init, "
                                                                                 "frequency path, same samples"}),
        "acc_psd_opt_freq": (("point", "f_acc"), psd_freq_mean[1], {**pu, "long_name": "mean PSD at d_opt, "
                                                                               "frequency path, same samples"}),
        "G_init": (("sample", "g"), G_tab[0], {"long_name": "G at d_init, frequency path"}),
        "G_opt": (("sample", "g"), G_tab[1], {"long_name": "G at d_opt, frequency path"}),
        "G_init_time": (("sample_time", "g"), G_time[:, 0], {"long_name": "G at d_init, time path"}),
        "G_opt_time": (("sample_time", "g"), G_time[:, 1], {"long_name": "G at d_opt, time path"}),
        "rob_level": (("level",), np.asarray(rob.levels), {"units": "1", "long_name": "uncertainty level"}),
        "rob_d_opt": (("level", "design"), np.asarray(rob.d_opt), {}),
        "rob_D_opt": (("level",), np.asarray(rob.D_opt), {}),
        "rob_D_opt_lo": (("level",), np.asarray(rob.D_opt_ci_low), {}),
        "rob_D_opt_hi": (("level",), np.asarray(rob.D_opt_ci_high), {}),
        "rob_D_ref": (("level",), np.asarray(rob.D_ref), {"long_name": "D of the reference-level optimum"}),
        "rob_D_ref_lo": (("level",), np.asarray(rob.D_ref_ci_low), {}),
        "rob_D_ref_hi": (("level",), np.asarray(rob.D_ref_ci_high), {}),
    }
    dims = tuple(case.design_names)
    for name, grid, v in zip(dims, cmap.grids, case.variables, strict=True):
        data[f"map_{name}"] = ((name,), grid, {"units": v.units})
    for key, arr, long in (("map_D", cmap.D, "robust cost D(d)"), ("map_D_stderr", cmap.stderr, "its standard error"),
                           ("map_var", cmap.variance_part, "variance part of D"),
                           ("map_bias2", cmap.bias2, "squared bias part of D")):
        data[key] = (dims, np.asarray(arr), {"long_name": long})
    n_conv = min(conv_init["n"].size, conv_opt["n"].size)
    data["conv_n"] = (("conv",), conv_init["n"][:n_conv], {"units": "1", "long_name": "number of samples"})
    for name, conv in (("init", conv_init), ("opt", conv_opt)):
        for key, suffix in (("D", ""), ("lo", "_lo"), ("hi", "_hi")):
            data[f"conv_D_{name}{suffix}"] = (("conv",), conv[key][:n_conv], {})
    wf = np.geomspace(0.1, 400.0, 400)
    kinds = sorted({o.weighting for o in case.outputs if o.weighting is not None})
    if kinds:
        data["weight_f"] = (("f_w",), wf, {"units": "Hz"})
    for kind in kinds:
        data[f"weight_{kind.lower()}"] = (("f_w",), weighting(wf, kind),
                                          {"units": "1", "long_name": f"ISO 2631-1 {kind} magnitude"})
    # units: the components' own where they share one, else per component (coordinate g_units)
    g_units = units[0] if len(set(units)) == 1 else "per component: see g_units"
    d_units = _cost_units(case)
    for key in ("G_init", "G_opt", "G_init_time", "G_opt_time"):
        data[key][2].setdefault("units", g_units)
    for key in data:
        if key.startswith(("map_D", "map_var", "map_bias2", "rob_D", "conv_D")):
            data[key][2].setdefault("units", d_units)
    data["rob_d_opt"][2].setdefault("units", ", ".join(v.units or "1" for v in case.variables))
    data["road_psd_target"][2].setdefault("units", "m^2/Hz")
    data["road_psd_estimate"][2].setdefault("units", "m^2/Hz")
    data.update(_sample_inputs(case, G_tab.shape[1], sampler))
    ds = xr.Dataset({k: xr.Variable(dd, np.asarray(v), attrs) for k, (dd, v, attrs) in data.items()})
    ds = ds.assign_coords(g=list(case.performance_names), point=list(case.performance_names),
                          design=list(case.design_names), g_units=("g", units), sample=np.arange(G_tab.shape[1]),
                          sample_time=np.arange(G_time.shape[0]))
    if "xyz" in ds.dims:
        ds = ds.assign_coords(xyz=["x", "y", "z"])
    space = parameter_space(case)
    if space.n_germs:
        ds = ds.assign_coords(germ=[f"{n}[{k}]" for n, sl in space.germ_slices.items()
                                    for k in range(sl.stop - sl.start)])
    ds.attrs.update({"title": f"robustmbs robust-design study: {case.config.name}",
                     "V": np.nan if summary["V"] is None else summary["V"], "V_units": "m/s",
                     "d_init": summary["d_init"], "d_opt": summary["d_opt"], "seed": case.config.seed,
                     "robustmbs_version": robustmbs.__version__})
    return ds


#: Units of the random inputs' values, by the kind of law and its quantity.
_INPUT_UNITS = {"mass": "kg", "com": "m", "inertia": "kg m^2", "stiffness": "N/m", "damping": "N s/m",
                "axis": "1", "point": "m", "mu": "1"}


def _sample_inputs(case: Case, n: int, sampler: ReplicatedSampler | None = None) -> dict[str, tuple]:
    """Each sample's inputs X^f (and X^d multipliers) beside its outputs: the values of every
    random input of the frequency-path samples 0..n-1, their germs and seeds (sample ``i``
    draws from ``SeedSequence(seed, spawn_key=(i, stream))``), or the germs of ``sampler``'s
    design and each sample's replicate."""
    space = parameter_space(case)
    if not space.n_germs or n == 0:
        return {}
    idx = np.arange(n)
    germs = (MonteCarloSampler() if sampler is None else sampler).uniforms(case.config.seed, idx, space.n_germs)
    x = space.transform(germs)
    out: dict[str, tuple] = {}
    if sampler is not None:
        out["x_replicate"] = (("sample",), sampler.replicate_of(idx), {
            "units": "1", "long_name": f"the sample's replicate of the {sampler.kind} design (independent "
            f"randomisations of {sampler.n_per_replicate} points each)"})
    out |= {
        "x_germs": (("sample", "germ"), germs, {"units": "1", "long_name": "uniform germs of each sample's inputs, "
                                                 "laid out as the parameter space's germ slices"}),
        "x_seed": ((), np.int64(case.config.seed), {"long_name": "the study's seed (sample i: SeedSequence(seed, "
                                                     "spawn_key=(i, stream)))"}),
    }
    for kind, germ, what, _ in case._laws:
        if kind == "body":
            parts = (("mass", ("sample",)), ("com", ("sample", "xyz")), ("inertia", ("sample", "row", "col")))
            for part, dims in parts:
                long = f"{part} of body {what}" + (" (offset from the nominal centre of mass, body frame)"
                                                    if part == "com" else "")
                out[f"x_{germ}_{part}"] = (dims, x[f"{germ}.{part}"], {"units": _INPUT_UNITS[part], "long_name": long})
        elif kind == "element":
            name, ekind, _, c, quantity = what
            comp = "" if c is None else f", axis {'xyz'[c]}"
            dims = ("sample", "row6", "col6") if ekind == "bushing" else ("sample",)
            out[f"x_{germ}"] = (dims, x[germ], {"units": _INPUT_UNITS[quantity] if ekind != "bushing" else
                                                "SI (N/m, N/rad, N m/m, N m/rad)",
                                                "long_name": f"{quantity} of element {name}{comp}"})
        else:
            part = "axis" if kind == "joint_axis" else "point"
            out[f"x_{germ}"] = (("sample", "xyz"), x[germ], {
                "units": _INPUT_UNITS[part], "long_name": f"{part} of joint {what} (world, reference)"})
    for v in case.variables:
        if v.cov > 0:
            out[f"x_xd_{v.name}"] = (("sample",), x[f"xd_{v.name}"], {
                "units": "1", "long_name": f"X^d / d of design variable {v.name} (Gamma, mean 1)"})
    return out


def _room_for(path: Path, need: int) -> None:
    """Refuse, before writing, a file that the disk or the process's file-size limit cannot
    hold: HDF5 fails badly on a full disk (its clean-up after the error can crash the process),
    so study.nc is checked first (``need``: bytes, an estimate with margin)."""
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    free = shutil.disk_usage(path.parent).free
    if (soft != resource.RLIM_INFINITY and need > soft) or need > free:
        limit = f"the file-size limit {soft} bytes" if soft != resource.RLIM_INFINITY and need > soft else \
            f"{free} bytes free on the disk"
        raise OutputError(f"could not write {str(path)!r}: it needs about {need} bytes and there is room for "
                          f"{limit}; the previous file, if any, is left as it was (free space, or lower the "
                          "budget's sample counts)")


def _cost_units(case: Case) -> str:
    """The units of D: the components' squared unit where every weight is 1 and the units agree,
    else the weighted sum's (the weights carry the conversion)."""
    units = {o.units for o in case.outputs}
    if len(units) == 1 and all(o.weight == 1.0 for o in case.outputs):
        u = units.pop()
        return {"m/s^2": "m^2/s^4", "m": "m^2", "N": "N^2"}.get(u, f"({u})^2")
    return "sum of weight x (component units)^2"


def _fmt(v: float | None, ci: list[float | None]) -> str:
    """'0.83 [0.82, 0.841]'; "n/a" for what a path could not estimate (NaN in the study, null in
    summary.json: an interval from one valid verification sample)."""

    def g(x: float | None) -> str:
        return "n/a" if x is None or not math.isfinite(x) else f"{x:.3g}"

    return f"{g(v)} [{g(ci[0])}, {g(ci[1])}]"


def table_rows(summary: dict) -> list[list[str]]:
    """The statistics table: mean and variance of each component, D, at both designs by both paths."""
    names = summary["performance_names"]
    units = [p["units"] for p in summary["case"]["performance"]]
    cols = [summary[c] for c in _columns(summary)]
    rows = []
    for i, (n, u) in enumerate(zip(names, units, strict=True)):
        rows.append([f"mean {n} [{u}]", *(_fmt(c["mean_G"][i], c["mean_G_ci"][i]) for c in cols)])
    for i, (n, u) in enumerate(zip(names, units, strict=True)):
        rows.append([f"var {n} [{squared_units(u)}]", *(_fmt(c["var_G"][i], c["var_G_ci"][i]) for c in cols)])
    rows.append(["D", *(_fmt(c["D"], c["D_ci"]) for c in cols)])
    return rows


_HEAD = ["quantity", "initial (frequency)", "optimal (frequency)", "initial (time)", "optimal (time)"]
_HEAD_MF = ["initial (time, multi-fidelity)", "optimal (time, multi-fidelity)"]


def _columns(summary: dict) -> tuple[str, ...]:
    """The statistics table's columns: both paths at both designs, and the multi-fidelity ones."""
    base = ("init", "opt", "init_time", "opt_time")
    return base + (("init_mf", "opt_mf") if "init_mf" in summary else ())


def _sampler_text(col: dict) -> str:
    """How a frequency column's samples were drawn, for table1.md ('' for plain Monte Carlo)."""
    if col.get("sampler", "mc") == "mc":
        return " (independent Monte Carlo samples)"
    kind = {"sobol": "scrambled Sobol'", "lhs": "Latin hypercube"}.get(col["sampler"], col["sampler"])
    return (f" ({kind}: {col['replicates']} independent replicates of {col['n_per_replicate']} points; its "
            f"intervals Student t over the replicates, {col['replicates'] - 1} degrees of freedom)")


def _write(folder: OutputFolder, summary: dict, ds: xr.Dataset) -> None:
    """summary.json, study.nc and the tables, each written atomically (a failure leaves the
    previous file) and recorded in the folder's manifest."""
    folder.write_text("summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n")
    _room_for(folder.path / "study.nc", int(ds.nbytes * 1.1) + (1 << 20))
    # HDF5 writes into memory, the file is written by us: a full disk mid-write is then an
    # ordinary OSError (HDF5's own clean-up after a failed file write could crash the process)
    buf = io.BytesIO()
    import dask

    # the local scheduler's lock: with a Dask client as the process's default (a user's own),
    # xarray takes a distributed lock named after the target, which a BytesIO cannot name
    # (RuntimeError "Semaphore or Lock ... not known")
    with dask.config.set(scheduler="synchronous"):
        ds.to_netcdf(buf, engine="h5netcdf")
    folder.write_bytes("study.nc", buf.getvalue())
    s = summary
    head = _HEAD + (_HEAD_MF if "init_mf" in s else [])
    names = ", ".join(f"{n} = {v:.4g}" for n, v in zip(s["design_names"], s["d_opt"], strict=True))
    md = [
        f"# Statistics of G at the initial and the optimal design: {s['name']}", "",
        f"d_opt: {names}. Frequency path: {s['init']['n_samples']} samples{_sampler_text(s['init'])}; time path: "
        f"{s['init_time']['n_samples']} samples; 95 % confidence intervals in brackets."
        + (" Multi-fidelity: the time path's samples with the frequency path as a control variate, on "
           f"them and on {s['init_mf']['n_extra']} further frequency-path samples (exactly unbiased for the "
           f"means and D; D's variance reduced {s['init_mf']['D_variance_reduction']:.3g}x at d_init, "
           f"{s['opt_mf']['D_variance_reduction']:.3g}x at d_opt)." if "init_mf" in s else ""), "",
        "| " + " | ".join(head) + " |", "|" + "---|" * len(head),
        *("| " + " | ".join(r) + " |" for r in table_rows(s)), "",
    ]
    folder.write_text("table1.md", "\n".join(md))

    def write_csv(p: Path) -> None:
        with open(p, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            paper = s.get("paper")
            labels = ("initial_frequency", "optimal_frequency", "initial_time", "optimal_time",
                      "initial_time_multifidelity", "optimal_time_multifidelity")[: len(_columns(s))]
            w.writerow(["quantity", *(f"{c}{x}" for c in labels for x in ("", "_lo", "_hi")),
                        *(["paper_initial", "paper_optimal"] if paper else [])])
            keys = [("mean", "mean_G", i) for i in range(len(s["performance_names"]))] + \
                   [("var", "var_G", i) for i in range(len(s["performance_names"]))] + [("", "D", None)]
            for prefix, key, i in keys:
                label = "D" if i is None else f"{prefix}_{s['performance_names'][i]}"
                row = [label]
                for c in _columns(s):
                    v = s[c][key] if i is None else s[c][key][i]
                    ci = s[c][f"{key}_ci"] if i is None else s[c][f"{key}_ci"][i]
                    row += [v, ci[0], ci[1]]
                if paper:
                    row += ["", ""] if i is None else [paper["init"][key][i], paper["opt"][key][i]]
                w.writerow(row)

    with folder.atomic_path("table1.csv") as tmp:
        write_csv(tmp)
