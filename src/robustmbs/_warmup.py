"""Compile a study's numba kernels ahead of it, in parallel processes, on a first run.

A fresh install has an empty numba cache, and the first ``robustmbs study`` used to compile
its kernels one after the other as each stage reached them: the time-domain RK4 kernel, the
compiled linearisation and the two output-power kernels, 85 s of a 133 s first run on a
quiet 2-core machine (issue 14). The kernels are ``cache=True``, so a compilation done in any
process serves every later one. :func:`warm_up` therefore runs a tiny copy of the study's
own calls in two spawned processes at once, one per solver path, and returns when both are
done; the study that follows loads every kernel from the cache, in the parent and in its
worker processes alike. The two jobs compile disjoint kernels: the time path's job the
equations of motion's (the finite differences of its static equilibrium, then the RK4
kernel), the frequency path's job the output-power kernels, its linearisations by the numpy
differences. Measured by benchmarks/bench_compile.py (reference study, fresh cache, CPU time
of each job's process, 2026-12-20, two loaded cores): the time path's job 92 s, the frequency
path's 62 s; before, when both compiled the finite differences, 95 s and 100 s.

The jobs call the same public functions as the command line (:func:`robustmbs.study.propagate`
and :func:`robustmbs.study.optimize_design`) on the user's own study file with a tiny
budget, so they compile exactly the specialisations that the study will ask for, whatever
the model. A job whose kernels are already cached is not started. A failed job is data (its
status and message); the study then compiles what is missing as it goes.

Only the command line uses this module (it is above every library layer); the library
itself never spawns processes on its own.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

__all__ = ["WarmUp", "kernels_cached", "warm_up"]

#: The tiny budget of the warm-up jobs: the kernels' types do not depend on the sizes.
_TINY_BUDGET: dict[str, Any] = {
    "map_grid": 2,
    "map_samples": 2,
    "table_samples": 2,
    "time_samples": 2,
    "time_dt": 1.0 / 256.0,
    "maxfev": 5,
    "block_size": 2,
}

#: Kernel (module, dispatcher name) that each job compiles: its index in the cache says
#: whether the job is needed. The two jobs compile disjoint sets: the time path's job the
#: equations of motion's kernels (``_fd_batch`` for its static equilibrium, then the RK4
#: kernel), the frequency path's job the output-power kernels alone, its linearisations by
#: the numpy differences (:func:`_numpy_differences`). Measured (benchmarks/bench_compile.py,
#: fresh cache, CPU time of each job's process): both jobs compiled ``_fd_batch`` before, 36 s
#: of CPU time spent twice at once on two cores.
_JOBS: dict[str, tuple[tuple[str, str], ...]] = {
    "time path": (("robustmbs.multibody._kernel", "_fd_batch"),
                  ("robustmbs.multibody._kernel", "_batch_chunk")),
    "frequency path": (("robustmbs.solvers._power_kernels", "plain_power"),
                       ("robustmbs.solvers._power_kernels", "family_build")),
}


@dataclass(frozen=True)
class WarmUp:
    """What :func:`warm_up` did.

    Attributes
    ----------
    seconds : float
        Wall time of the warm-up [s] (0 when nothing needed compiling).
    jobs : dict of str to float
        Job name -> its own wall time in its process [s], for every job that ran and succeeded.
    skipped : tuple of str
        Jobs not started because their kernels were already in the cache.
    failed : dict of str to str
        Job name -> the error it stopped on (the study compiles those kernels itself).
    """

    seconds: float
    jobs: dict[str, float] = field(default_factory=dict)
    skipped: tuple[str, ...] = ()
    failed: dict[str, str] = field(default_factory=dict)

    @property
    def compiled(self) -> bool:
        """Whether any job ran."""
        return bool(self.jobs or self.failed)


def kernels_cached(job: str) -> bool:
    """Whether every kernel of warm-up ``job`` has an index in numba's cache newer than its source.

    The check reads numba's own cache locator (``NUMBA_CACHE_DIR`` or ``__pycache__``); it
    says nothing of the signatures inside the index, so a stale answer costs one compilation
    in the study, never a wrong result. Anything unexpected counts as not cached.

    Parameters
    ----------
    job : str
        One of ``"time path"``, ``"frequency path"``.

    Returns
    -------
    bool
    """
    import importlib

    try:
        for module, name in _JOBS[job]:
            mod = importlib.import_module(module)
            index = getattr(mod, name)._cache._cache_file._index_path
            if not os.path.isfile(index) or os.path.getmtime(index) < os.path.getmtime(mod.__file__):
                return False
    except Exception:  # numba's private cache API moved: assume a first run
        return False
    return True


@contextmanager
def _numpy_differences() -> Iterator[None]:
    """Inside: this process's static equilibria and linearisations use the numpy differences.

    For the frequency path's job: the compiled differences (``_kernel._fd_batch``) are the
    time path job's to compile (its static equilibrium needs them first), and compiling them
    in both jobs at once cost their compile time twice on two cores. The numpy differences
    are the compiled ones' oracle (equal to round-off), and the output-power kernels this job
    compiles take the linear model's arrays whichever differences made them (the same dtypes
    and layouts: benchmarks/bench_compile.py lists every kernel's specialisations).
    """
    from robustmbs.multibody import _analysis

    choose = getattr(_analysis, "_choose", None)
    if not callable(choose):  # moved: the job fails (as data) rather than compile twice
        raise RuntimeError("robustmbs.multibody._analysis._choose is gone: cannot keep the "
                           "frequency path's warm-up off the compiled differences")
    _analysis._choose = lambda bm, kernel: (False, "numpy (compile-ahead job)")
    try:
        yield
    finally:
        _analysis._choose = choose


def _job(name: str, data: Mapping[str, Any], speed: float | None, base_dir: str | None = None) -> float:
    """Run one warm-up job in this (spawned) process; returns its wall time [s].

    ``"frequency path"`` runs with the numpy differences (:func:`_numpy_differences`).
    """
    import robustmbs._threads  # noqa: F401  (one BLAS thread, as in the command line)
    from robustmbs.study import build_case, optimize_design, propagate, validate_config

    t0 = time.perf_counter()
    cfg = build_case(validate_config(dict(data), source="warm-up (tiny budget)"), base_dir)
    if name == "time path":
        propagate(cfg, n_samples=2, solver="nonlinear", speed=speed)
    else:
        with _numpy_differences():
            propagate(cfg, n_samples=2, solver="frequency", speed=speed)
            optimize_design(cfg, speed=speed)
    return time.perf_counter() - t0


def _tiny(config: Any) -> tuple[dict[str, Any], float | None]:
    data = getattr(config, "config", config).model_dump()  # a built case or its config
    budget = data.get("budget", {})
    budget.update({k: v for k, v in _TINY_BUDGET.items() if k in budget})
    execution = data.get("execution", {})
    execution.update({"executor": "serial", "workers": None, "scheduler": None})
    time_cfg = data.get("time", {})
    if "time_duration" in budget and isinstance(time_cfg, Mapping):
        # the shortest record the time path's checks accept: the fade-in inside the transient,
        # and a few seconds beyond it (longer than any wheelbase delay at a road speed)
        fade = time_cfg.get("fade_in")
        transient = (float(fade) if isinstance(fade, (int, float)) else 1.0) + 0.5
        budget.update({"time_transient": transient, "time_duration": transient + 2.5})
    # a given speed, so that no job calibrates (both would compile the frequency kernels); a
    # PSD excitation has no speed
    ex = data.get("excitation", {})
    if not isinstance(ex, Mapping) or ex.get("kind", "iso8608") != "iso8608":
        return data, None
    speed = ex.get("speed")
    return data, float(speed) if isinstance(speed, (int, float)) and speed > 0 else 6.0


def warm_up(config: Any, *, progress: Any = None) -> WarmUp:
    """Compile the kernels a study of ``config`` will use, in parallel processes, if not cached.

    Parameters
    ----------
    config : Case or StudyConfig
        The built case or its validated configuration (its model and solvers; its budget is replaced by a
        tiny one and its executor by "serial" in the jobs).
    progress : object, optional
        The command line's progress object: ``stage("compiling")``, ``start(n_jobs)`` and
        ``advance()`` as each job ends.

    Returns
    -------
    WarmUp
        Its wall time, each job's time, the jobs skipped (already cached) and the jobs that
        failed with their messages. Never raises for a failed job.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    needed = [j for j in _JOBS if not kernels_cached(j)]
    skipped = tuple(j for j in _JOBS if j not in needed)
    if not needed:
        return WarmUp(0.0, skipped=skipped)
    data, speed = _tiny(config)
    if progress is not None:
        getattr(progress, "stage", lambda _: None)("compiling")
        progress.start(len(needed))
    t0 = time.perf_counter()
    jobs: dict[str, float] = {}
    failed: dict[str, str] = {}
    # spawn, not fork: the parent may hold threads (numba, BLAS) that fork would copy mid-state
    with ProcessPoolExecutor(max_workers=len(needed), mp_context=mp.get_context("spawn")) as ex:
        base = getattr(config, "base_dir", None)
        futures = {ex.submit(_job, j, data, speed, None if base is None else str(base)): j for j in needed}
        for fut in as_completed(futures):
            name = futures[fut]
            try:
                jobs[name] = float(fut.result())
            except Exception as exc:  # the study compiles what a failed job did not
                failed[name] = f"{type(exc).__name__}: {exc}"
            if progress is not None:
                progress.advance(1)
    if progress is not None:
        progress.finish()
    return WarmUp(time.perf_counter() - t0, jobs=jobs, skipped=skipped, failed=failed)
