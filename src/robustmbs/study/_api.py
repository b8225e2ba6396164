"""One job per function, for scripts and the command line, on any case: a deterministic run, a
Monte Carlo propagation at one design, the optimisation, the robustness analysis.

Each is a piece of :func:`robustmbs.study.run_study`, usable alone. Every function takes a
:class:`~robustmbs.study.StudyConfig` (a case file, validated) or a built
:class:`~robustmbs.study.Case`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from robustmbs import design as rd
from robustmbs.errors import InputError
from robustmbs.stochastic import run_monte_carlo
from robustmbs.study._case import Case, as_case
from robustmbs.study._case_frequency import CaseProblem
from robustmbs.study._case_time import CaseTimeDomain, time_run
from robustmbs.study._run import TIME_DIMS, CaseSession, _grids, _method, _time_units, calibrate_speed, nominal_bank

__all__ = ["DesignRun", "Optimisation", "Propagation", "optimize_design", "propagate", "robustness_study",
           "simulate_design"]


def _design(case: Case, d: Any) -> np.ndarray:
    box = rd.Box(case.lower, case.upper, names=case.design_names)
    return box.check_inside("d", case.d_init if d is None else d)


def _speed(case: Case, speed: float | None) -> float | None:
    if case.excitation.kind != "iso8608":
        if speed is not None:
            raise InputError(f"`speed` applies to an ISO road; this case's excitation is {case.excitation.kind!r}")
        return None
    if speed is None:
        return calibrate_speed(case)[0]
    if not (isinstance(speed, (int, float)) and np.isfinite(speed) and speed > 0):
        raise InputError(f"`speed` must be a finite number > 0 m/s, got {speed!r}")
    return float(speed)


@dataclass(frozen=True, eq=False)
class DesignRun:
    """One deterministic run of the nominal model (every uncertain parameter at its mean).

    Attributes
    ----------
    d : ndarray, shape (n_d,)
        Design.
    speed : float or None
        [m/s] (an ISO road).
    names : tuple of str
        The performance components, the order of the last axis of ``y``, ``psd``, ``G``.
    t : ndarray, shape (n_t,)
        [s].
    inputs : ndarray, shape (n_u, n_t)
        The drivers' values (the realisation of sample 0) [m].
    y : ndarray, shape (n_g, n_t)
        Each component's signal (acceleration, displacement or force).
    f : ndarray, shape (n_f,)
        [Hz].
    psd : ndarray, shape (n_g, n_f)
        Periodogram of ``y`` after the transient.
    G : ndarray, shape (n_g,)
        Eq. (7) from ``psd`` (time path), the components' units.
    G_frequency : ndarray, shape (n_g,)
        The same by the frequency path (the linearised model's exact PSD).
    status : int
        0 if the integration succeeded.
    """

    d: np.ndarray
    speed: float | None
    names: tuple[str, ...]
    t: np.ndarray = field(repr=False)
    inputs: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    f: np.ndarray = field(repr=False)
    psd: np.ndarray = field(repr=False)
    G: np.ndarray
    G_frequency: np.ndarray
    status: int
    message: str = ""


def simulate_design(config: Any, d: Any = None, *, speed: float | None = None) -> DesignRun:
    """One deterministic nonlinear run of the nominal model at design ``d`` (default d_init)
    over the excitation's realisation of sample 0, with G by the time and the frequency path.

    The record's length and step are the budget's (``budget.time_duration``, ``time_dt``).
    """
    case = as_case(config)
    d = _design(case, d)
    v = _speed(case, speed)
    run = time_run(case, [tuple(d)], v, 0.0, [0])
    bank = nominal_bank(case)
    Gf, _ = CaseProblem(case, speed=v, bank=lambda level: bank, n_samples=1).performance(d, 0.0)
    return DesignRun(d=d, speed=v, names=case.performance_names, t=run["t"], inputs=run["inputs"][0],
                     y=run["y"][0, 0], f=run["f"], psd=run["psd"][0, 0], G=run["G"][0, 0], G_frequency=Gf[0],
                     status=int(run["status"][0]), message=run["message"][0])


@dataclass(frozen=True, eq=False)
class Propagation:
    """Monte Carlo at one design: the samples of G and the robust cost with its parts.

    Attributes
    ----------
    d : ndarray, shape (n_d,)
    speed : float or None
    solver : str
        "frequency" or "nonlinear".
    names : tuple of str
        The performance components.
    G : ndarray, shape (N, n_g)
        The components' units; NaN rows for failed samples.
    cost : robustmbs.design.CostEstimate
        D (with the case's weights), its interval, mean and variance of the weighted G with
        intervals, n, n_failed.
    """

    d: np.ndarray
    speed: float | None
    solver: str
    names: tuple[str, ...]
    G: np.ndarray = field(repr=False)
    cost: Any


def _session(case: Case, out: str | Path | None, progress: Any, n: int) -> CaseSession:
    samples = None if out is None else Path(out) / "samples"
    if samples is not None:
        samples.mkdir(parents=True, exist_ok=True)
    return CaseSession(case, samples, progress=progress, n_samples=n)


def propagate(config: Any, d: Any = None, *, n_samples: int | None = None,
              solver: Literal["frequency", "nonlinear"] = "frequency", speed: float | None = None,
              out: str | Path | None = None, resume: bool = False, progress: Any = None) -> Propagation:
    """Propagate the uncertainty at one design (default d_init) by Monte Carlo.

    Parameters
    ----------
    config : StudyConfig or Case
    d : array_like, shape (n_d,), optional
        Design, inside the box.
    n_samples : int, optional
        Default ``budget.table_samples`` (frequency) or ``budget.time_samples`` (nonlinear).
    solver : {"frequency", "nonlinear"}
    speed : float, optional
        [m/s]; default as the case says (calibrated or given).
    out : path, optional
        Directory for the samples' store (``out/samples``), for ``resume``.
    """
    if solver not in ("frequency", "nonlinear"):
        raise InputError(f"`solver` must be 'frequency' or 'nonlinear', got {solver!r}")
    case = as_case(config)
    d = _design(case, d)
    v = _speed(case, speed)
    level = float(case.config.uncertainty.level)
    b = case.config.budget
    n = (b.table_samples if solver == "frequency" else b.time_samples) if n_samples is None else n_samples
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise InputError(f"`n_samples` must be an integer >= 2, got {n!r}")
    session = _session(case, out, progress, n)
    try:
        if solver == "frequency":
            prob = CaseProblem(case, speed=v, bank=session.bank, n_samples=n, threads=session.workers)
            G, ok = prob.performance(d, level)
        else:
            base = None if case.base_dir is None else str(case.base_dir)
            res = run_monte_carlo(
                CaseTimeDomain(case.config, base, (tuple(d),), v, level), n_samples=n, seed=case.config.seed,
                block_size=session.block_size(n), executor=session.executor,
                store=None if session.samples_dir is None else session.samples_dir / "propagate_time",
                resume=resume, progress=progress,
                metadata={**session.common_meta, "d": d.tolist(), "speed": v, "stage": "propagate"},
                dims=TIME_DIMS, units=_time_units(case),
            )
            G = np.asarray(res.outputs["G"].values)[:, 0]
            ok = res.status == 0
    finally:
        session.close()
    if not np.any(ok):
        why = "" if solver == "frequency" else f"; the first reasons: {[m for m in res.messages if m][:2]}"
        raise InputError(f"all {ok.size} samples of the {solver} path failed at the design {d.tolist()}{why}")
    G = np.where(ok[:, None], G, np.nan)
    return Propagation(d=d, speed=v, solver=solver, names=case.performance_names, G=G,
                       cost=rd.robust_cost(G * case.scale, case.target, ok=ok))


@dataclass(frozen=True, eq=False)
class Optimisation:
    """The cost map and the optimum (frequency path)."""

    speed: float | None
    cost_map: Any
    design: Any


def _problem(case: Case, session: CaseSession, speed: float | None, n: int, method: str) -> CaseProblem:
    return CaseProblem(case, speed=speed, bank=session.bank, n_samples=n, threads=session.workers,
                       lines=2 if method == "nested" else 0, scaled=True)


def optimize_design(config: Any, *, speed: float | None = None, out: str | Path | None = None,
                    progress: Any = None) -> Optimisation:
    """The cost map over the box (``budget.map_grid``, ``budget.map_samples``) and the robust
    optimum from its best point (frequency path, common random numbers)."""
    case = as_case(config)
    v = _speed(case, speed)
    cfg = case.config
    b, level, method = cfg.budget, float(cfg.uncertainty.level), _method(case)
    box = rd.Box(case.lower, case.upper, names=case.design_names)
    session = _session(case, out, progress, b.map_samples)
    try:
        prob = _problem(case, session, v, b.map_samples, method)
        # the whole grid in one batch, so that designs sharing all but the first component
        # take the rank-update route
        m = rd.cost_map(prob.performance, box, target=case.target, grids=_grids(case, b.map_grid), level=level,
                        performance_batch=functools.partial(prob.performance_batch, rank_update=True))
        res = rd.optimize(prob.performance, box, target=case.target, cost_map=m, method=method, level=level,
                          performance_batch=prob.performance_batch, maxfev=b.maxfev, xtol=cfg.design.xtol)
    finally:
        session.close()
    return Optimisation(speed=v, cost_map=m, design=res)


def robustness_study(config: Any, *, speed: float | None = None, out: str | Path | None = None,
                     progress: Any = None) -> Any:
    """Re-optimise at each level of ``budget.robustness_levels`` (coarse map, then the
    optimiser) and follow the reference optimum; returns a robustmbs.design.RobustnessResult."""
    case = as_case(config)
    v = _speed(case, speed)
    cfg = case.config
    b, method = cfg.budget, _method(case)
    box = rd.Box(case.lower, case.upper, names=case.design_names)
    session = _session(case, out, progress, b.robustness_samples)
    try:
        prob = _problem(case, session, v, b.robustness_samples, method)
        return rd.robustness(prob.performance, box, target=case.target, levels=b.robustness_levels,
                             reference_level=float(cfg.uncertainty.level), grids=_grids(case, b.robustness_grid),
                             method=method,
                             performance_batch=functools.partial(prob.performance_batch, rank_update=True),
                             maxfev=b.robustness_maxfev, xtol=cfg.design.xtol)
    finally:
        session.close()

