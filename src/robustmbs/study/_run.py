"""The study runner: the paper's application end to end, from a StudyConfig to a results directory.

Stages (each timed, each Monte Carlo stage stored under ``OUT/samples/`` so that a killed
run resumes with the same numbers):

1. calibrate the speed V (nominal model at d_init, frequency path: G1 = target);
2. linearise the Monte Carlo samples once (level 1; the damping slopes, see
   :mod:`robustmbs.study._problem`);
3. the cost map over the box and the optimum (frequency path, common random numbers);
4. Table 1: Monte Carlo at d_init and d_opt with intervals, and the convergence of D;
5. the time-domain verification (nonlinear, periodogram: the paper's method) at both;
6. the robustness of the optimum to the uncertainty level;
7. ``summary.json``, ``study.nc``, ``table1.md``/``.csv`` (the results contract), then the
   figures and the report when their modules are installed.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import json
import math
import platform
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy
import scipy.optimize as sopt
import xarray as xr

import robustmbs
from robustmbs import design as rd
from robustmbs.comfort import periodogram, weighting
from robustmbs.errors import InputError
from robustmbs.stochastic import make_executor, road_tracks, run_monte_carlo
from robustmbs.stochastic._seeds import sample_generator
from robustmbs.study._config import StudyConfig
from robustmbs.study._paper import PAPER
from robustmbs.study._problem import (
    LINEAR_FIELDS,
    LinearBank,
    LinearisationEvaluator,
    RideComfortProblem,
    TimeDomainEvaluator,
    affine_linear_model,
    build_vehicle,
    iso_road,
    sample_parameters,
    time_method,
    time_record,
)

__all__ = [
    "PAPER",
    "StudyResult",
    "calibrate_speed",
    "run_study",
]

#: The paper's results (Batou & Soize, section 5.3, Fig. 6 and Table 1), to compare with.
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
        The content of ``summary.json``.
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


# -- speed calibration --------------------------------------------------------------------------
def nominal_bank(config: StudyConfig) -> LinearBank:
    """The nominal model (level 0, one sample) linearised at d_init."""
    params = sample_parameters(config, [0], 0.0)
    arrays, _ = affine_linear_model(config, params, config.design.d_init)
    return LinearBank(arrays, np.ones(1, bool), tuple(config.design.d_init))


def nominal_G(config: StudyConfig, speed: float, d: Any = None, bank: LinearBank | None = None) -> np.ndarray:
    """G = (G1, G2) [m/s^2] of the nominal model at design ``d`` (default d_init), frequency path."""
    bank = nominal_bank(config) if bank is None else bank
    prob = RideComfortProblem(config, speed=speed, bank=lambda level: bank, n_samples=1)
    G, _ = prob.performance(config.design.d_init if d is None else d, 0.0)
    return G[0]


def calibrate_speed(config: StudyConfig) -> tuple[float, dict[str, Any]]:
    """The speed V [m/s], given or calibrated, and how it was obtained (for summary.json).

    With ``road.speed = "calibrate"``: the speed at which the nominal model (every uncertain
    parameter at its mean) at d_init, by the frequency path, has G1 equal to
    ``road.calibration_target``; found by Brent's method in ``road.calibration_bracket``. It
    is cheap and deterministic; the Monte Carlo mean of G1 at that speed is then a prediction.
    """
    r = config.road
    if r.speed != "calibrate":
        return float(r.speed), {"method": "given in the study file", "result": float(r.speed)}
    bank = nominal_bank(config)
    lo, hi = r.calibration_bracket

    def gap(v: float) -> float:
        return float(nominal_G(config, v, bank=bank)[0]) - r.calibration_target

    g_lo, g_hi = gap(lo), gap(hi)
    if g_lo * g_hi > 0:
        raise InputError(
            f"`road.calibration_bracket` = ({lo}, {hi}) m/s must bracket the speed at which the "
            f"nominal G1 = {r.calibration_target} m/s^2; there G1 = {g_lo + r.calibration_target:.3g} and "
            f"{g_hi + r.calibration_target:.3g} m/s^2"
        )
    v = float(sopt.brentq(gap, lo, hi, xtol=1e-6, rtol=1e-10))
    G = nominal_G(config, v, bank=bank)
    return v, {
        "method": "brentq on V so that G1 of the nominal model (mean parameters) at d_init, "
        "frequency path (linearised about the static equilibrium), equals the target",
        "quantity": "G1",
        "target": r.calibration_target,
        "bracket": [lo, hi],
        "result": v,
        "nominal_G": G.tolist(),
    }


# -- helpers ----------------------------------------------------------------------------------
def kept_lines(config: StudyConfig) -> int:
    """``lines`` of the design stages' RideComfortProblem: "nested" moves d3 at a fixed d5,
    so it keeps that d5's modal forms (RideComfortProblem.line); the other optimisers none."""
    return 2 if config.design.method == "nested" else 0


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


def _stats(c: rd.CostEstimate, solver: str) -> dict[str, Any]:
    """One column of Table 1 from a cost estimate."""
    return {
        "n_samples": int(c.n_total),
        "n_failed": int(c.n_failed),
        "mean_G": np.asarray(c.mean_G.value).tolist(),
        "mean_G_ci": np.stack([c.mean_G.ci_low, c.mean_G.ci_high], -1).tolist(),
        "var_G": np.asarray(c.var_G.value).tolist(),
        "var_G_ci": np.stack([c.var_G.ci_low, c.var_G.ci_high], -1).tolist(),
        "D": float(c.value),
        "D_ci": [float(c.ci_low), float(c.ci_high)],
        "variance_part": float(c.variance_part),
        "bias2": float(c.bias2),
        "solver": solver,
    }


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


# -- the runner ---------------------------------------------------------------------------------
class Session:
    """An executor and the linearised samples of each level, read through the Monte Carlo
    driver and its store (``samples_dir/linear_level<level>``), shared by the stages."""

    def __init__(self, config: StudyConfig, samples_dir: Path | None, *, progress: Any = None,
                 n_samples: int | None = None):
        self.config = config
        self.samples_dir = samples_dir
        self.progress = progress
        self.executor = make_executor(config.execution.executor, workers=config.execution.workers,
                                      scheduler=config.execution.scheduler)
        self.workers = _n_workers(self.executor)
        self.common_meta = {"model": config.model, "uncertainty": config.uncertainty.model_dump(),
                            "seed": config.seed}
        self.n_samples = n_samples
        self._banks: dict[float, LinearBank] = {}

    def block_size(self, n: int) -> int:
        return max(1, min(self.config.budget.block_size, math.ceil(n / self.workers)))

    def bank(self, level: float) -> LinearBank:
        lv = float(level)
        if lv not in self._banks:
            b = self.config.budget
            n = b.robustness_samples
            if self.n_samples is not None:
                n = self.n_samples
            elif lv == float(self.config.uncertainty.level):
                n = max(n, b.map_samples, b.table_samples)
            d_ref = np.asarray(self.config.design.d_init, float)
            bs = self.block_size(n)
            res = run_monte_carlo(
                LinearisationEvaluator(self.config, lv, (float(d_ref[0]), float(d_ref[1]))), n_samples=n,
                seed=self.config.seed, block_size=bs, executor=self.executor,
                store=None if self.samples_dir is None else self.samples_dir / f"linear_level{lv:g}",
                resume=True, progress=self.progress,
                metadata={**self.common_meta, "stage": "linearisation", "level": lv, "d_ref": d_ref,
                          "block_size": bs},
            )
            arrays = {k: np.asarray(res.outputs[k].values) for k in LINEAR_FIELDS}
            self._banks[lv] = LinearBank(arrays, res.status == 0, (float(d_ref[0]), float(d_ref[1])))
        return self._banks[lv]

    def close(self) -> None:
        self.executor.close()


def run_study(config: StudyConfig, *, out: str | Path = "robustmbs-results", resume: bool = False,
              progress: Any = None, report: bool = True) -> StudyResult:
    """Run the whole study and write the results directory.

    Parameters
    ----------
    config : StudyConfig
        The study (:func:`robustmbs.study.load_config`).
    out : str or pathlib.Path
        Results directory (created). Its ``samples/`` subdirectory holds the Monte Carlo
        stores; without ``resume`` it is emptied first.
    resume : bool
        Reuse the samples already stored under ``out/samples`` (same study: the seed and the
        hyperparameters are checked) and compute only the missing ones; the numbers are
        identical to an uninterrupted run.
    progress : object, optional
        ``stage(name)``, ``start(total)``, ``advance(n)``, ``finish()`` (a rich bar in the
        CLI); the library never prints.
    report : bool
        Also draw the figures and write ``report.html`` (when those modules are installed).

    Returns
    -------
    StudyResult

    Notes
    -----
    The outputs follow the results contract: ``summary.json`` (speed and its calibration,
    designs, Table 1 columns by the frequency path and by the time path, budget, seed, stage
    timings, the paper's values, robustness, distinguishability, versions), ``study.nc``
    (road, PSDs, weighting, cost map, samples of G, convergence of D, robustness) and
    ``table1.md``/``table1.csv``.
    """
    if not isinstance(config, StudyConfig):
        raise InputError(f"`config` must be a StudyConfig (see load_config), got {type(config).__name__}")
    for name, flag in (("resume", resume), ("report", report)):
        if not isinstance(flag, bool):
            raise InputError(f"`{name}` must be True or False, got {flag!r}")
    out = Path(out)
    prog = progress if progress is not None else _NullStudyProgress()
    out.mkdir(parents=True, exist_ok=True)
    samples_dir = out / "samples"
    if not resume and samples_dir.exists():
        shutil.rmtree(samples_dir)
    samples_dir.mkdir(exist_ok=True)
    timings: dict[str, float] = {}
    t_start = time.perf_counter()
    cfg, b = config, config.budget
    level = float(cfg.uncertainty.level)
    target = np.asarray(cfg.design.target, float)
    box = rd.Box(cfg.design.box.lower, cfg.design.box.upper, names=("d3", "d5"))
    d_init = np.asarray(cfg.design.d_init, float)
    session = Session(cfg, samples_dir, progress=prog)
    ex, workers, bank = session.executor, session.workers, session.bank
    common_meta = session.common_meta

    try:
        with _Stage("calibration", timings, prog):
            speed, calibration = calibrate_speed(cfg)
        with _Stage("linearisation", timings, prog):
            bank(level)
        lines = kept_lines(cfg)
        p_map = RideComfortProblem(cfg, speed=speed, bank=bank, n_samples=b.map_samples, threads=workers,
                                   lines=lines)
        with _Stage("cost_map", timings, prog):
            # the whole tensor grid in one call: each d5 gets one modal form per sample and its d3
            # values rank-4 updates (RideComfortProblem.performance_batch, rank_update=True)
            cmap = rd.cost_map(p_map.performance, box, target=target, n_grid=b.map_grid, level=level,
                               performance_batch=functools.partial(p_map.performance_batch, rank_update=True),
                               batch_size=None, progress=prog)
        with _Stage("optimisation", timings, prog):
            opt = rd.optimize(p_map.performance, box, target=target, cost_map=cmap, method=cfg.design.method,
                              level=level, performance_batch=p_map.performance_batch, maxfev=b.maxfev,
                              xtol=cfg.design.xtol,
                              progress=prog)
        d_opt = np.asarray(opt.d_opt, float)
        p_tab = RideComfortProblem(cfg, speed=speed, bank=bank, n_samples=b.table_samples, threads=workers)
        with _Stage("table", timings, prog):
            G_tab, ok_tab = p_tab.performance_batch(np.stack([d_init, d_opt]), level)
            c_init = rd.robust_cost(G_tab[0], target, ok=ok_tab[0])
            c_opt = rd.robust_cost(G_tab[1], target, ok=ok_tab[1])
            conv_init = _convergence(G_tab[0], target)
            conv_opt = _convergence(G_tab[1], target)
        with _Stage("time_domain", timings, prog):
            td = TimeDomainEvaluator(cfg, (tuple(d_init), tuple(d_opt)), speed, level)
            bs = max(1, min(b.block_size, math.ceil(b.time_samples / workers)))
            rec = time_record(cfg)
            tres = run_monte_carlo(
                td, n_samples=b.time_samples, seed=cfg.seed, block_size=bs, executor=ex,
                store=samples_dir / "time_domain", resume=True, progress=prog,
                metadata={**common_meta, "stage": "time_domain", "level": level, "designs": [d_init, d_opt],
                          "speed": speed, "road": cfg.road.model_dump(), "record": rec.__dict__,
                          "method": time_method(cfg), "block_size": bs},
            )
            G_time = np.asarray(tres.outputs["G"].values)  # (n, 2 designs, 2)
            ok_time = tres.status == 0
            ct_init = rd.robust_cost(G_time[:, 0], target, ok=ok_time)
            ct_opt = rd.robust_cost(G_time[:, 1], target, ok=ok_time)
            acc_f = td.frequencies()
            psd_time = np.asarray(tres.outputs["psd"].values)[ok_time]  # (n_ok, 2, 2, n_f)
        with _Stage("psd", timings, prog):
            # Fig. 4's frequency-path curves: the mean over the time path's own samples (the
            # first time_samples), like for like with the periodogram mean beside them, and 30
            # times cheaper at the paper's scale than the 2000 Table-1 samples on this grid
            p_psd = RideComfortProblem(cfg, speed=speed, bank=bank, n_samples=min(b.time_samples, b.table_samples),
                                       threads=workers)
            psd_freq = p_psd.psd(np.stack([d_init, d_opt]), level, f=acc_f)  # (2, n_time, 2, n_f)
            # the samples the time path kept (its failed runs are out of its mean)
            psd_freq_mean = np.nanmean(psd_freq[:, ok_time[: psd_freq.shape[1]]], axis=1)
            road_data = _road_realisation(cfg, speed)
        with _Stage("robustness", timings, prog):
            levels = tuple(float(x) for x in b.robustness_levels)
            p_rob = RideComfortProblem(cfg, speed=speed, bank=bank, n_samples=b.robustness_samples,
                                       threads=workers, lines=lines)
            rob = rd.robustness(
                p_rob.performance, box, target=target, levels=levels, reference_level=level,
                n_grid=b.robustness_grid, method=cfg.design.method,
                performance_batch=functools.partial(p_rob.performance_batch, rank_update=True),
                maxfev=b.robustness_maxfev, xtol=cfg.design.xtol, progress=prog,
            )
    finally:
        session.close()

    # same samples by both paths: how far the linearised frequency path is from the paper's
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
            "per design [init, opt] and point [P1, P2], on the same samples",
        }
    timings["total"] = time.perf_counter() - t_start
    summary = {
        "name": cfg.name,
        "V": speed,
        "V_calibration": {**calibration, "mean_G1_monte_carlo": float(np.asarray(c_init.mean_G.value)[0])},
        "d_init": d_init.tolist(),
        "d_opt": d_opt.tolist(),
        "target": target.tolist(),
        "level": level,
        "init": _stats(c_init, "frequency"),
        "opt": _stats(c_opt, "frequency"),
        "init_time": _stats(ct_init, "nonlinear"),
        "opt_time": _stats(ct_opt, "nonlinear"),
        "time_vs_frequency": agreement,
        "optimisation": {
            "method": opt.method, "success": opt.success, "message": opt.message, "nfev": opt.nfev,
            "nfev_neighbours": opt.nfev_neighbours, "x0": np.asarray(opt.x0).tolist(),
            "is_local_minimum": opt.is_local_minimum, "neighbour_step": opt.neighbour_step,
            "map_best": None if cmap.best_point is None else np.asarray(cmap.best_point).tolist(),
        },
        "distinguishable": bool(opt.distinguishable),
        "budget": {
            **b.model_dump(),
            "time_record": rec.__dict__,
            "time_method": time_method(cfg),
            "frequency_points": int(p_map.f.size),
            "executor": cfg.execution.executor,
            "workers": workers,
        },
        "seed": cfg.seed,
        "timings_s": timings,
        "paper": PAPER,
        "robustness": {
            "levels": np.asarray(rob.levels).tolist(),
            "reference_level": rob.reference_level,
            "d_opt": np.asarray(rob.d_opt).tolist(),
            "D_opt": np.asarray(rob.D_opt).tolist(),
            "D_opt_ci": np.stack([rob.D_opt_ci_low, rob.D_opt_ci_high], -1).tolist(),
            "d_ref": np.asarray(rob.d_ref).tolist(),
            "D_ref": np.asarray(rob.D_ref).tolist(),
            "D_ref_ci": np.stack([rob.D_ref_ci_low, rob.D_ref_ci_high], -1).tolist(),
            "regret": [float(r.value) for r in rob.regret],
            "n_samples": b.robustness_samples,
            "grid": b.robustness_grid,
        },
        "versions": {
            "robustmbs": robustmbs.__version__, "numpy": np.__version__, "scipy": scipy.__version__,
            "xarray": xr.__version__, "python": platform.python_version(),
        },
        "config": cfg.model_dump(),
    }
    summary = _jsonable(summary)
    ds = _dataset(cfg, summary, road_data, acc_f, psd_time, psd_freq_mean, cmap, G_tab, G_time, ok_time,
                  conv_init, conv_opt, rob)
    _write(out, summary, ds)
    if report:
        _extras(out)
    return StudyResult(out=out, summary=summary, dataset=ds, design=opt, cost_map=cmap, robustness=rob,
                       timings_s=timings)


def _road_realisation(cfg: StudyConfig, speed: float) -> dict[str, np.ndarray]:
    """Sample 0's front-left track (the time path's), its periodogram and the target PSD."""
    veh, _ = build_vehicle(cfg)
    rec = time_record(cfg)
    road = iso_road(cfg)
    tr = road_tracks(road, speed=speed, duration=rec.duration, dt=rec.dt, wheelbase=veh.wheelbase,
                     rngs=[sample_generator(cfg.seed, 0, "excitation")], fade_in=rec.fade_in)
    z = np.asarray(tr.front[0, 0])
    spec = periodogram(z, 1.0 / rec.dt, transient=rec.transient)
    hi = road.frequency_band(speed)[1] * 1.5
    keep = (spec.f > 0) & (spec.f <= hi)
    return {"t": tr.t, "z": z, "f": spec.f[keep], "psd": spec.S[keep], "target": road.psd_temporal(spec.f[keep], speed)}


def _dataset(cfg, summary, road, acc_f, psd_time, psd_freq_mean, cmap, G_tab, G_time, ok_time,
             conv_init, conv_opt, rob) -> xr.Dataset:
    acc_u = {"units": "(m/s^2)^2/Hz"}
    wf = np.geomspace(0.1, 400.0, 400)
    G_time = np.where(ok_time[:, None, None], G_time, np.nan)
    tmean = np.nanmean(psd_time, axis=0) if psd_time.shape[0] else np.full((2, 2, acc_f.size), np.nan)
    pt = ("point", "f_acc")
    same = "frequency path, on the time path's samples"
    road_long = {
        "z": "front-left road elevation, sample 0",
        "target": "ISO 8608 target PSD (temporal, one-sided)",
        "psd": "periodogram of road_z after the transient",
    }
    data = {
        "road_t": (("t_road",), road["t"], {"units": "s", "long_name": "time"}),
        "road_z": (("t_road",), road["z"], {"units": "m", "long_name": road_long["z"]}),
        "road_f": (("f_road",), road["f"], {"units": "Hz"}),
        "road_psd_target": (("f_road",), road["target"], {"units": "m^2/Hz", "long_name": road_long["target"]}),
        "road_psd_estimate": (("f_road",), road["psd"], {"units": "m^2/Hz", "long_name": road_long["psd"]}),
        "acc_f": (("f_acc",), acc_f, {"units": "Hz"}),
        "acc_psd_init": (pt, tmean[0], {**acc_u, "long_name": "mean PSD of P1/P2 vertical acc. at d_init, time path"}),
        "acc_psd_opt": (pt, tmean[1], {**acc_u, "long_name": "mean PSD of P1/P2 vertical acc. at d_opt, time path"}),
        "acc_psd_init_freq": (pt, psd_freq_mean[0], {**acc_u, "long_name": f"mean PSD at d_init, {same}"}),
        "acc_psd_opt_freq": (pt, psd_freq_mean[1], {**acc_u, "long_name": f"mean PSD at d_opt, {same}"}),
        "weight_f": (("f_w",), wf, {"units": "Hz"}),
        "weight_wk": (("f_w",), weighting(wf, "Wk"), {"units": "1", "long_name": "ISO 2631-1 Wk magnitude"}),
        "map_d3": (("d3",), cmap.grids[0], {"units": "N s/m"}),
        "map_d5": (("d5",), cmap.grids[1], {"units": "N s/m"}),
        "map_D": (("d3", "d5"), cmap.D, {"units": "m^2/s^4", "long_name": "robust cost D(d)"}),
        "map_D_stderr": (("d3", "d5"), cmap.stderr, {"units": "m^2/s^4"}),
        "map_var": (("d3", "d5"), cmap.variance_part, {"units": "m^2/s^4", "long_name": "variance part of D"}),
        "map_bias2": (("d3", "d5"), cmap.bias2, {"units": "m^2/s^4", "long_name": "squared bias part of D"}),
        "G_init": (("sample", "g"), G_tab[0], {"units": "m/s^2", "long_name": "G at d_init, frequency path"}),
        "G_opt": (("sample", "g"), G_tab[1], {"units": "m/s^2", "long_name": "G at d_opt, frequency path"}),
        "G_init_time": (("sample_time", "g"), G_time[:, 0], {"units": "m/s^2", "long_name": "G at d_init, time path"}),
        "G_opt_time": (("sample_time", "g"), G_time[:, 1], {"units": "m/s^2", "long_name": "G at d_opt, time path"}),
        "conv_n": (("conv",), conv_init["n"], {"units": "1", "long_name": "number of samples"}),
        "rob_level": (("level",), np.asarray(rob.levels), {"units": "1", "long_name": "uncertainty level"}),
        "rob_d_opt": (("level", "design"), np.asarray(rob.d_opt), {"units": "N s/m"}),
        "rob_D_opt": (("level",), np.asarray(rob.D_opt), {"units": "m^2/s^4"}),
        "rob_D_opt_lo": (("level",), np.asarray(rob.D_opt_ci_low), {"units": "m^2/s^4"}),
        "rob_D_opt_hi": (("level",), np.asarray(rob.D_opt_ci_high), {"units": "m^2/s^4"}),
        "rob_D_ref": (("level",), np.asarray(rob.D_ref),
                      {"units": "m^2/s^4", "long_name": "D of the reference-level optimum"}),
        "rob_D_ref_lo": (("level",), np.asarray(rob.D_ref_ci_low), {"units": "m^2/s^4"}),
        "rob_D_ref_hi": (("level",), np.asarray(rob.D_ref_ci_high), {"units": "m^2/s^4"}),
    }
    n_conv = min(conv_init["n"].size, conv_opt["n"].size)
    data["conv_n"] = (("conv",), conv_init["n"][:n_conv], data["conv_n"][2])
    for name, conv in (("init", conv_init), ("opt", conv_opt)):
        for key, suffix in (("D", ""), ("lo", "_lo"), ("hi", "_hi")):
            data[f"conv_D_{name}{suffix}"] = (("conv",), conv[key][:n_conv], {"units": "m^2/s^4"})
    ds = xr.Dataset({k: xr.Variable(dims, np.asarray(v), attrs) for k, (dims, v, attrs) in data.items()})
    ds = ds.assign_coords(point=["P1", "P2"], g=["G1", "G2"], design=["d3", "d5"])
    ds.attrs.update({
        "title": "robustmbs ride-comfort robust-design study",
        "V": summary["V"], "V_units": "m/s",
        "d_init": summary["d_init"], "d_opt": summary["d_opt"], "d_units": "N s/m",
        "seed": cfg.seed, "robustmbs_version": robustmbs.__version__,
    })
    return ds


def _table_rows(summary: dict) -> list[list[str]]:
    def cell(col: dict, key: str, i: int | None) -> str:
        v = col[key] if i is None else col[key][i]
        ci = col[f"{key}_ci"] if i is None else col[f"{key}_ci"][i]
        return f"{v:.3g} [{ci[0]:.3g}, {ci[1]:.3g}]"

    p = summary["paper"]
    rows = []
    for label, key, i, unit in (("mean G1", "mean_G", 0, "m/s^2"), ("mean G2", "mean_G", 1, "m/s^2"),
                                ("var G1", "var_G", 0, "m^2/s^4"), ("var G2", "var_G", 1, "m^2/s^4"),
                                ("D", "D", None, "m^2/s^4")):
        paper_i = "" if i is None else f"{p['init'][key][i]:.3g}"
        paper_o = "" if i is None else f"{p['opt'][key][i]:.3g}"
        rows.append([f"{label} [{unit}]", cell(summary["init"], key, i), cell(summary["opt"], key, i),
                     cell(summary["init_time"], key, i), cell(summary["opt_time"], key, i), paper_i, paper_o])
    return rows


_TABLE_HEAD = ["quantity", "initial (frequency)", "optimal (frequency)", "initial (time)", "optimal (time)",
               "paper initial", "paper optimal"]


def _write(out: Path, summary: dict, ds: xr.Dataset) -> None:
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", "utf-8")
    tmp = out / "study.nc.part"
    ds.to_netcdf(tmp, engine="h5netcdf")
    tmp.replace(out / "study.nc")
    rows = _table_rows(summary)
    s = summary
    md = [
        "# Table 1: statistics of G at the initial and the optimal design",
        "",
        f"V = {s['V']:.3f} m/s; d_init = ({s['d_init'][0]:.0f}, {s['d_init'][1]:.0f}) N s/m; "
        f"d_opt = ({s['d_opt'][0]:.0f}, {s['d_opt'][1]:.0f}) N s/m (paper: (665, 669)). "
        f"Frequency path: {s['init']['n_samples']} samples; time path: {s['init_time']['n_samples']} samples; "
        "95 % confidence intervals in brackets.",
        "",
        "| " + " | ".join(_TABLE_HEAD) + " |",
        "|" + "---|" * len(_TABLE_HEAD),
        *("| " + " | ".join(r) + " |" for r in rows),
        "",
    ]
    (out / "table1.md").write_text("\n".join(md), "utf-8")
    import csv

    with open(out / "table1.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["quantity", "initial_frequency", "initial_frequency_lo", "initial_frequency_hi",
                    "optimal_frequency", "optimal_frequency_lo", "optimal_frequency_hi",
                    "initial_time", "optimal_time", "paper_initial", "paper_optimal"])
        p = s["paper"]
        for label, key, i in (("mean_G1", "mean_G", 0), ("mean_G2", "mean_G", 1), ("var_G1", "var_G", 0),
                              ("var_G2", "var_G", 1), ("D", "D", None)):
            def val(col: dict, key: str = key, i: int | None = i) -> tuple[float, float, float]:
                v = col[key] if i is None else col[key][i]
                ci = col[f"{key}_ci"] if i is None else col[f"{key}_ci"][i]
                return v, ci[0], ci[1]

            vi, vo = val(s["init"]), val(s["opt"])
            w.writerow([label, *vi, *vo, val(s["init_time"])[0], val(s["opt_time"])[0],
                        "" if i is None else p["init"][key][i], "" if i is None else p["opt"][key][i]])


def _extras(out: Path) -> None:
    """The colleague's figures and report, when their modules are installed."""
    for module, fn in (("robustmbs.study._figures", "make_figures"), ("robustmbs.study._report", "write_report")):
        if importlib.util.find_spec(module) is not None:
            f: Callable[..., Any] | None = getattr(importlib.import_module(module), fn, None)
            if f is not None:
                f(out)
