"""One job per function, for scripts and the command line: a deterministic run, a Monte Carlo
propagation at one design, the optimisation, the robustness analysis.

Each is a piece of :func:`robustmbs.study.run_study`, usable alone.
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
from robustmbs.stochastic._seeds import sample_generator
from robustmbs.study._config import StudyConfig
from robustmbs.study._problem import RideComfortProblem, TimeDomainEvaluator, time_run
from robustmbs.study._run import Session, calibrate_speed, kept_lines, nominal_bank

__all__ = ["DesignRun", "Propagation", "optimize_design", "propagate", "robustness_study", "simulate_design"]


def _design(config: StudyConfig, d: Any) -> np.ndarray:
    box = rd.Box(config.design.box.lower, config.design.box.upper, names=("d3", "d5"))
    return box.check_inside("d", config.design.d_init if d is None else d)


def _speed(config: StudyConfig, speed: float | None) -> float:
    if speed is None:
        return calibrate_speed(config)[0]
    if not (isinstance(speed, (int, float)) and np.isfinite(speed) and speed > 0):
        raise InputError(f"`speed` must be a finite number > 0 m/s, got {speed!r}")
    return float(speed)


@dataclass(frozen=True, eq=False)
class DesignRun:
    """One deterministic run of the nominal vehicle (every uncertain parameter at its mean).

    Attributes
    ----------
    d : ndarray, shape (2,)
        Design [N s/m].
    speed : float
        [m/s].
    t : ndarray, shape (n_t,)
        [s].
    road : ndarray, shape (4, n_t)
        Road under FL, FR, RL, RR [m] (the realisation of sample 0).
    acc : ndarray, shape (2, n_t)
        Vertical acceleration at P1, P2 [m/s^2].
    f : ndarray, shape (n_f,)
        [Hz].
    psd : ndarray, shape (2, n_f)
        Periodogram of ``acc`` after the transient [(m/s^2)^2/Hz].
    G : ndarray, shape (2,)
        Eq. (7) from ``psd`` [m/s^2] (time path).
    G_frequency : ndarray, shape (2,)
        Eq. (7) from the exact PSD of the linearised model [m/s^2] (frequency path).
    status : int
        0 if the integration succeeded.
    """

    d: np.ndarray
    speed: float
    t: np.ndarray = field(repr=False)
    road: np.ndarray = field(repr=False)
    acc: np.ndarray = field(repr=False)
    f: np.ndarray = field(repr=False)
    psd: np.ndarray = field(repr=False)
    G: np.ndarray
    G_frequency: np.ndarray
    status: int
    message: str = ""


def simulate_design(config: StudyConfig, d: Any = None, *, speed: float | None = None) -> DesignRun:
    """One deterministic nonlinear run of the nominal vehicle at design ``d`` (default d_init)
    over the road realisation of sample 0, with G by the time and the frequency path.

    The record's length and step are the budget's (``budget.time_duration``, ``time_dt``).
    """
    d = _design(config, d)
    v = _speed(config, speed)
    run = time_run(config, [tuple(d)], v, 0.0, [0], [sample_generator(config.seed, 0, "excitation")])
    bank = nominal_bank(config)
    prob = RideComfortProblem(config, speed=v, bank=lambda level: bank, n_samples=1)
    Gf, _ = prob.performance(d, 0.0)
    return DesignRun(d=d, speed=v, t=run["t"], road=run["road"][0], acc=run["acc"][0, 0], f=run["f"],
                     psd=run["psd"][0, 0], G=run["G"][0, 0], G_frequency=Gf[0], status=int(run["status"][0]),
                     message=run["message"][0])


@dataclass(frozen=True, eq=False)
class Propagation:
    """Monte Carlo at one design: the samples of G and the robust cost with its parts.

    Attributes
    ----------
    d : ndarray, shape (2,)
    speed : float
    solver : str
        "frequency" or "nonlinear".
    G : ndarray, shape (N, 2)
        [m/s^2]; NaN rows for failed samples.
    cost : robustmbs.design.CostEstimate
        D, its interval, mean and variance of G with intervals, n, n_failed.
    """

    d: np.ndarray
    speed: float
    solver: str
    G: np.ndarray = field(repr=False)
    cost: Any


def propagate(config: StudyConfig, d: Any = None, *, n_samples: int | None = None,
              solver: Literal["frequency", "nonlinear"] = "frequency", speed: float | None = None,
              out: str | Path | None = None, resume: bool = False, progress: Any = None) -> Propagation:
    """Propagate the uncertainty at one design (default d_init) by Monte Carlo.

    Parameters
    ----------
    config : StudyConfig
    d : array_like, shape (2,), optional
        Design [N s/m], inside the box.
    n_samples : int, optional
        Default ``budget.table_samples`` (frequency) or ``budget.time_samples`` (nonlinear).
    solver : {"frequency", "nonlinear"}
    speed : float, optional
        [m/s]; default as the study says (calibrated or given).
    out : path, optional
        Directory for the samples' store (``out/samples``), for ``resume``.
    """
    if solver not in ("frequency", "nonlinear"):
        raise InputError(f"`solver` must be 'frequency' or 'nonlinear', got {solver!r}")
    d = _design(config, d)
    v = _speed(config, speed)
    level = float(config.uncertainty.level)
    b = config.budget
    n = (b.table_samples if solver == "frequency" else b.time_samples) if n_samples is None else n_samples
    if not isinstance(n, int) or n < 2:
        raise InputError(f"`n_samples` must be an integer >= 2, got {n!r}")
    samples = None if out is None else Path(out) / "samples"
    if samples is not None:
        samples.mkdir(parents=True, exist_ok=True)
    session = Session(config, samples, progress=progress, n_samples=n)
    try:
        if solver == "frequency":
            prob = RideComfortProblem(config, speed=v, bank=session.bank, n_samples=n, threads=session.workers)
            G, ok = prob.performance(d, level)
        else:
            res = run_monte_carlo(
                TimeDomainEvaluator(config, (tuple(d),), v, level), n_samples=n, seed=config.seed,
                block_size=session.block_size(n), executor=session.executor,
                store=None if samples is None else samples / "propagate_time", resume=resume, progress=progress,
                metadata={**session.common_meta, "d": d, "speed": v, "road": config.road.model_dump()},
            )
            G = np.asarray(res.outputs["G"].values)[:, 0]
            ok = res.status == 0
    finally:
        session.close()
    G = np.where(ok[:, None], G, np.nan)
    return Propagation(d=d, speed=v, solver=solver, G=G,
                       cost=rd.robust_cost(G, config.design.target, ok=ok))


@dataclass(frozen=True, eq=False)
class Optimisation:
    """The cost map and the optimum (frequency path)."""

    speed: float
    cost_map: Any
    design: Any


def optimize_design(config: StudyConfig, *, speed: float | None = None, out: str | Path | None = None,
                    progress: Any = None) -> Optimisation:
    """The cost map over the box (``budget.map_grid``, ``budget.map_samples``) and the robust
    optimum from its best point (frequency path, common random numbers)."""
    v = _speed(config, speed)
    b, level = config.budget, float(config.uncertainty.level)
    box = rd.Box(config.design.box.lower, config.design.box.upper, names=("d3", "d5"))
    samples = None if out is None else Path(out) / "samples"
    session = Session(config, samples, progress=progress, n_samples=b.map_samples)
    try:
        prob = RideComfortProblem(config, speed=v, bank=session.bank, n_samples=b.map_samples,
                                  threads=session.workers, lines=kept_lines(config))
        # the whole grid in one batch, so that designs sharing d5 take the rank-update path
        m = rd.cost_map(prob.performance, box, target=config.design.target, n_grid=b.map_grid, level=level,
                        performance_batch=functools.partial(prob.performance_batch, rank_update=True))
        res = rd.optimize(prob.performance, box, target=config.design.target, cost_map=m,
                          method=config.design.method, level=level, performance_batch=prob.performance_batch,
                          maxfev=b.maxfev, xtol=config.design.xtol)
    finally:
        session.close()
    return Optimisation(speed=v, cost_map=m, design=res)


def robustness_study(config: StudyConfig, *, speed: float | None = None, out: str | Path | None = None,
                     progress: Any = None) -> Any:
    """Re-optimise at each level of ``budget.robustness_levels`` (coarse map, then the
    optimiser) and follow the reference optimum; returns a robustmbs.design.RobustnessResult."""
    v = _speed(config, speed)
    b = config.budget
    box = rd.Box(config.design.box.lower, config.design.box.upper, names=("d3", "d5"))
    samples = None if out is None else Path(out) / "samples"
    session = Session(config, samples, progress=progress, n_samples=b.robustness_samples)
    try:
        prob = RideComfortProblem(config, speed=v, bank=session.bank, n_samples=b.robustness_samples,
                                  threads=session.workers, lines=kept_lines(config))
        return rd.robustness(prob.performance, box, target=config.design.target, levels=b.robustness_levels,
                             reference_level=float(config.uncertainty.level), n_grid=b.robustness_grid,
                             method=config.design.method,
                             performance_batch=functools.partial(prob.performance_batch, rank_update=True),
                             maxfev=b.robustness_maxfev, xtol=config.design.xtol)
    finally:
        session.close()
