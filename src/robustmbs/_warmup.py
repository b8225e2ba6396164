"""Compile a study's numba kernels ahead of it, in parallel processes, on a first run.

A fresh install has an empty numba cache, and the first ``robustmbs study`` used to compile
its kernels one after the other as each stage reached them: the time-domain RK4 kernel, the
compiled linearisation and the two output-power kernels, 85 s of a 133 s first run on a
quiet 2-core machine (issue 14). The kernels are ``cache=True``, so a compilation done in any
process serves every later one. The compile-ahead therefore runs tiny copies of the study's
own calls in spawned processes (:func:`warm_up`: all at once, returning when all are done);
the study then loads every kernel from the cache, in the parent and in its worker processes
alike. The jobs compile disjoint kernels: the equilibrium's job the equations of motion's
finite differences, the time path's job the RK4 kernel, the frequency path's job the
output-power kernels, its linearisations by the numpy differences. Measured by
benchmarks/bench_compile.py (reference study, fresh cache, CPU time of each job's process,
2026-12-20, two loaded cores), when the time path's job still compiled the finite
differences itself: the time path's job 92 s, the frequency path's 62 s; before, when both
compiled the finite differences, 95 s and 100 s.

The jobs call the same public functions as the command line (:func:`robustmbs.study.propagate`
and :func:`robustmbs.study.optimize_design`) on the user's own study file with a tiny
budget, so they compile exactly the specialisations that the study will ask for, whatever
the model. A job whose kernels are already cached is not started. A failed job is data (its
status and message); the study then compiles what is missing as it goes.

Only the time-domain stage integrates in time, and it comes after the frequency-path stages;
so the time path's RK4 kernel need not be ready when the study starts. :class:`CompileAhead`
runs three jobs (the equilibrium's finite differences, the frequency path's output-power
kernels, the time path's RK4 kernel) in as many processes as there are cores, at most three,
and the command line waits for each before the first stage that needs it
(:func:`jobs_for_stage`): on two cores the RK4 kernel compiles, in the process that compiled
the equations of motion for the equilibrium, while the frequency-path stages run.

Only the command line uses this module (it is above every library layer); the library
itself never spawns processes on its own.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

__all__ = ["CompileAhead", "WarmUp", "jobs_for_stage", "kernels_cached", "warm_up"]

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
#: whether the job is needed. The jobs compile disjoint sets: the equilibrium's job the
#: equations of motion's finite differences (``_fd_batch``: the static equilibrium and the
#: linearisation of every stage), the frequency path's job the output-power kernels alone,
#: its linearisations by the numpy differences (:func:`_numpy_differences`), the time path's
#: job the RK4 kernel (its static equilibrium loads ``_fd_batch`` and the equations of motion
#: from the cache, or from memory when it runs in the equilibrium's process). Measured
#: (benchmarks/bench_compile.py, fresh cache, CPU time of each job's process): both jobs
#: compiled ``_fd_batch`` before, 36 s of CPU time spent twice at once on two cores. In
#: submission order: on two cores the time path's job waits for the first free process, the
#: equilibrium's when that job ends first (measured: 47 s against the frequency path's 62 s).
#: It starts at once, and compiles ``_fd_batch`` itself too, when a process is free at the
#: start: three or more cores, or the frequency path's kernels cached (``_kernel.py`` edited).
_JOBS: dict[str, tuple[tuple[str, str], ...]] = {
    "equilibrium": (("robustmbs.multibody._kernel", "_fd_batch"),),
    "frequency path": (("robustmbs.solvers._power_kernels", "plain_power"),
                       ("robustmbs.solvers._power_kernels", "family_build")),
    "time path": (("robustmbs.multibody._kernel", "_batch_chunk"),),
}

#: The one stage that integrates in time (the RK4 kernel); every other stage of a study
#: solves on the frequency path, from linearisations.
_TIME_STAGES = frozenset({"time_domain"})
#: The stages on the frequency path alone (the linearisations and the output power).
_FREQUENCY_STAGES = frozenset({"calibration", "linearisation", "cost_map", "optimisation", "table",
                               "psd", "sensitivity", "robustness"})


def jobs_for_stage(stage: str) -> tuple[str, ...]:
    """The compile-ahead jobs whose kernels study stage ``stage`` uses.

    Parameters
    ----------
    stage : str
        A stage name of :func:`robustmbs.study.run_study` (``"calibration"``, ...,
        ``"time_domain"``); an unknown name asks for every job.

    Returns
    -------
    tuple of str
        Names of :data:`_JOBS`, in its order: every job for the time-domain stage (and an
        unknown one), the equilibrium's and the frequency path's for every other stage.
    """
    if stage in _TIME_STAGES or stage not in _FREQUENCY_STAGES:
        return tuple(_JOBS)
    return ("equilibrium", "frequency path")


@dataclass(frozen=True)
class WarmUp:
    """What :func:`warm_up` (or a :class:`CompileAhead`) did.

    Attributes
    ----------
    seconds : float
        Wall time from the jobs' start to the end of the last one [s] (0 when nothing
        needed compiling).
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
        One of ``"equilibrium"``, ``"frequency path"``, ``"time path"``.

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

    ``"equilibrium"`` linearises two samples at the initial design as the linearisation
    stage does (static equilibrium and finite differences, compiled); ``"frequency path"``
    runs with the numpy differences (:func:`_numpy_differences`); ``"time path"`` integrates
    two samples in time.
    """
    import robustmbs._threads  # noqa: F401  (one BLAS thread, as in the command line)
    from robustmbs.stochastic import SampleBlock
    from robustmbs.study import build_case, optimize_design, propagate, validate_config
    from robustmbs.study._case_frequency import CaseLinearisation

    if name not in _JOBS:
        raise ValueError(f"no warm-up job {name!r}; the jobs are {list(_JOBS)}")
    t0 = time.perf_counter()
    cfg = build_case(validate_config(dict(data), source="warm-up (tiny budget)"), base_dir)
    if name == "equilibrium":
        lin = CaseLinearisation(cfg.config, base_dir, float(cfg.config.uncertainty.level),
                                tuple(float(x) for x in cfg.d_init))
        lin(SampleBlock([0, 1], seed=cfg.config.seed))
    elif name == "time path":
        propagate(cfg, n_samples=2, solver="nonlinear", speed=speed)
    else:
        with _numpy_differences():
            propagate(cfg, n_samples=2, solver="frequency", speed=speed)
            optimize_design(cfg, speed=speed)
    return time.perf_counter() - t0


def _run_job(name: str, data: Mapping[str, Any], speed: float | None, base_dir: str | None) -> tuple[str, Any]:
    """:func:`_job` in a pool process: ``("ok", seconds)`` or ``("failed", message)``, never
    an exception (one that does not pickle would be lost with its message)."""
    try:
        return "ok", _job(name, data, speed, base_dir)
    except Exception as exc:  # failure as data: the study compiles what this job did not
        return "failed", f"{type(exc).__name__}: {exc}"


def _quiet_worker() -> None:
    """A pool process's initializer: Ctrl-C is the parent's (it stops the pool, :meth:`CompileAhead.close`);
    the terminal's SIGINT, sent to every process of the command, would otherwise end each
    job's process with its own traceback and let the pool start others in their place."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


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


def _n_processes(n_jobs: int) -> int:
    """Processes for ``n_jobs`` jobs: one per core this process may use, at least two, at
    most one per job (each job is one single-threaded compilation)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        cores = os.cpu_count() or 2
    return max(1, min(n_jobs, max(2, cores)))


class CompileAhead:
    """The compile-ahead jobs of one study, in spawned processes that run beside it.

    :meth:`start` begins every job whose kernels the cache lacks; :meth:`wait` blocks until
    given jobs have ended (the command line calls it before each stage, with
    :func:`jobs_for_stage`); :meth:`close` ends the pool, stopping a job still running (a
    study that stopped early: its half-compiled kernels are not in the cache, numba writes
    an index last). Use as a context manager.

    Parameters
    ----------
    config : Case or StudyConfig
        The built case or its validated configuration (its model and solvers; its budget is
        replaced by a tiny one and its executor by "serial" in the jobs).
    progress : object, optional
        The command line's progress object: while :meth:`wait` waits, ``stage("compiling")``,
        ``start(n_jobs)`` and ``advance()`` as each job ends, then ``finish()``.
    """

    def __init__(self, config: Any, *, progress: Any = None):
        self.config = config
        self.progress = progress
        self.needed = [j for j in _JOBS if not kernels_cached(j)]
        self.skipped = tuple(j for j in _JOBS if j not in self.needed)
        self._pool: Any = None
        self._workers: tuple[Any, ...] = ()
        self._results: dict[str, Any] = {}
        self._t0 = 0.0
        self._ended: dict[str, float] = {}
        self.jobs: dict[str, float] = {}
        self.failed: dict[str, str] = {}

    def start(self) -> CompileAhead:
        """Start the jobs the cache lacks (none: nothing starts); returns ``self``."""
        import multiprocessing as mp

        if not self.needed or self._pool is not None:
            return self
        data, speed = _tiny(self.config)
        base = getattr(self.config, "base_dir", None)
        self._t0 = time.perf_counter()
        # spawn, not fork: the parent may hold threads (numba, BLAS) that fork would copy mid-state
        before = set(mp.active_children())
        self._pool = mp.get_context("spawn").Pool(_n_processes(len(self.needed)), initializer=_quiet_worker)
        # the pool's processes as started: Pool replaces one that dies but never returns the job
        # it was running, so wait() watches these (they end only when the pool ends)
        self._workers = tuple(set(mp.active_children()) - before)
        for j in self.needed:  # in _JOBS's order: the time path's last, into the first free process
            self._results[j] = self._pool.apply_async(_run_job, (j, data, speed, None if base is None else str(base)))
        return self

    @property
    def compiled(self) -> bool:
        """Whether any job was started."""
        return bool(self.needed)

    def pending(self) -> tuple[str, ...]:
        """The started jobs that have not ended yet."""
        return tuple(j for j in self._results if j not in self._ended)

    def _collect(self, job: str, timeout: float | None) -> bool:
        res = self._results[job]
        res.wait(timeout)
        if not res.ready():
            return False
        try:
            status, value = res.get()
        except Exception as exc:  # a result that did not come back (unpicklable): data, as a job's failure
            status, value = "failed", f"{type(exc).__name__}: {exc}"
        if status == "ok":
            self.jobs[job] = float(value)
        else:
            self.failed[job] = str(value)
        self._ended[job] = time.perf_counter() - self._t0
        return True

    def _lost(self) -> str | None:
        """Why the pool can no longer return every job (a process of it ended), else None."""
        for p in self._workers:
            if p.exitcode is not None:
                return f"a compile-ahead process ended (exit code {p.exitcode}) before its job returned"
        return None

    def _abandon(self, why: str) -> None:
        """Every job not ended yet fails with ``why``; the pool stops (the study compiles them)."""
        for j in self.pending():
            if not self._collect(j, 0.0):
                self.failed[j] = why
                self._ended[j] = time.perf_counter() - self._t0
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None

    def wait(self, jobs: Iterable[str] | None = None) -> float:
        """Block until ``jobs`` (default: all) have ended; returns the seconds waited.

        A job whose process died (killed, out of memory, a crash in the compiler) ends as
        failed, with every other job not ended yet: the pool is stopped.

        Parameters
        ----------
        jobs : iterable of str, optional
            Names of :data:`_JOBS`; jobs not started (cached) are ignored.

        Returns
        -------
        float
            Wall time spent waiting [s] (0 when they had all ended).
        """
        names = tuple(_JOBS) if jobs is None else tuple(jobs)
        todo = [j for j in names if j in self._results and j not in self._ended]
        if not todo:
            return 0.0
        t0 = time.perf_counter()
        if self.progress is not None:
            getattr(self.progress, "stage", lambda _: None)("compiling")
            self.progress.start(len(todo))
        while todo:
            for j in list(todo):
                if self._collect(j, 0.2):  # a timeout, also for the last one: _lost() is polled
                    todo.remove(j)
                    if self.progress is not None:
                        self.progress.advance(1)
            why = self._lost() if todo else None
            if why is not None:
                self._abandon(why)
                if self.progress is not None:
                    self.progress.advance(len(todo))
                todo = []
        if self.progress is not None:
            self.progress.finish()
        return time.perf_counter() - t0

    def close(self) -> None:
        """End the pool: at once when every job has ended, else stopping those still running
        (a job that ended but was not waited for is counted first)."""
        if self._pool is None:
            return
        for j in self.pending():
            self._collect(j, 0.0)
        if self.pending():
            self._pool.terminate()
        else:
            self._pool.close()
        self._pool.join()
        self._pool = None

    def result(self) -> WarmUp:
        """What ran so far: the seconds from the start to the last job that ended."""
        return WarmUp(max(self._ended.values(), default=0.0), jobs=dict(self.jobs), skipped=self.skipped,
                      failed=dict(self.failed))

    def __enter__(self) -> CompileAhead:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close()


def warm_up(config: Any, *, progress: Any = None) -> WarmUp:
    """Compile the kernels a study of ``config`` will use, in parallel processes, if not cached.

    Every job at once, returning when all have ended; the command line instead keeps a
    :class:`CompileAhead` beside the study and waits for each job before the first stage
    that needs it.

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
    with CompileAhead(config, progress=progress) as ahead:
        ahead.wait()
        return ahead.result()
