"""The command line's compile-ahead (robustmbs._warmup): its jobs run on the user's study with a
tiny budget, and nothing is started where the kernels are cached."""

from __future__ import annotations

import pytest

from robustmbs import _warmup
from robustmbs.study import build_case, default_config, validate_config


def test_tiny_copy_validates_and_keeps_the_model():
    cfg = default_config()
    data, speed = _warmup._tiny(cfg)
    tiny = validate_config(data, source="test")
    assert tiny.execution.executor == "serial" and tiny.budget.map_grid == 2 and tiny.budget.time_samples == 2
    assert tiny.budget.time_transient > cfg.time.fade_in and tiny.budget.time_duration > tiny.budget.time_transient
    assert tiny.model == cfg.model and tiny.uncertainty == cfg.uncertainty and speed > 0
    assert tiny.design == cfg.design and tiny.performance == cfg.performance and tiny.excitation == cfg.excitation
    # a built case gives the same tiny copy as its config
    assert _warmup._tiny(build_case(cfg)) == (data, speed)


def test_tiny_copy_follows_the_case_file_time_and_speed():
    cfg = default_config().with_changes("time", fade_in=2.0).with_changes("excitation", speed=14.0)
    data, speed = _warmup._tiny(cfg)
    tiny = validate_config(data, source="test")
    assert tiny.budget.time_transient > 2.0 and speed == 14.0


@pytest.mark.parametrize("job", ["equilibrium", "frequency path", "time path"])
def test_each_job_runs_in_process(job):
    # the same calls a spawned job makes; with a warm cache this is seconds
    data, speed = _warmup._tiny(default_config())
    assert _warmup._job(job, data, speed) > 0.0


def test_nothing_starts_when_every_kernel_is_cached(monkeypatch):
    monkeypatch.setattr(_warmup, "kernels_cached", lambda job: True)

    calls: list[str] = []

    class Recorder:
        def stage(self, name):
            calls.append(name)

        def start(self, total):
            calls.append("start")

        def advance(self, n=1):
            pass

        def finish(self):
            pass

    w = _warmup.warm_up(default_config(), progress=Recorder())
    assert not w.compiled and w.seconds == 0.0 and set(w.skipped) == {"equilibrium", "time path", "frequency path"}
    assert calls == []  # no "compiling" line on a warm cache


def test_cache_check_reads_numba_index():
    # whatever the cache holds (under pytest -n auto the jobs above may run in another worker),
    # the check answers a bool and never raises
    assert isinstance(_warmup.kernels_cached("frequency path"), bool)
    assert _warmup.kernels_cached("no such job") is False  # anything unexpected: not cached


def test_frequency_job_uses_the_numpy_differences_and_restores_them():
    # the frequency path's job leaves the compiled differences (_fd_batch) to the time path's
    # job, which compiles them anyway: inside, static equilibria take the numpy route
    from robustmbs import multibody as mb
    from robustmbs.models import quarter_car

    qc = quarter_car()
    bm = qc.model.assemble().bind(inputs={qc.input: 0.0})
    with _warmup._numpy_differences():
        assert mb.static_equilibrium(bm).kernel.startswith("numpy")
    assert mb.static_equilibrium(bm).kernel == "numba"


def test_a_failed_job_is_data():
    # in the pool process: a job's exception comes back as its message, never raised
    data, speed = _warmup._tiny(default_config())
    status, message = _warmup._run_job("no such job", data, speed, None)
    assert status == "failed" and "no such job" in message


def test_every_stage_of_a_study_is_placed_on_a_path():
    # the command line waits before each stage for the jobs of jobs_for_stage(stage); a stage
    # it does not know waits for every job (safe, but a first run loses the overlap), so each
    # stage run_study announces must be known, and only the time-domain stage needs the RK4
    # kernel, after every frequency-path stage
    from robustmbs.study import run_study

    names: list[str] = []

    class Recorder:
        def stage(self, name):
            names.append(name)

        def start(self, total):
            pass

        def advance(self, n=1):
            pass

        def finish(self):
            pass

    cfg = default_config()
    data, _ = _warmup._tiny(cfg)
    data["budget"].update(robustness_levels=[0.0, 1.0], robustness_grid=2, robustness_samples=2,
                          robustness_maxfev=5, sensitivity_samples=8)
    import tempfile

    with tempfile.TemporaryDirectory() as out:
        run_study(validate_config(data, source="test"), out=out, progress=Recorder(), report=False)
    known = _warmup._FREQUENCY_STAGES | _warmup._TIME_STAGES
    assert set(names) <= known, set(names) - known
    assert {_warmup.jobs_for_stage(n) == ("equilibrium", "frequency path") for n in names
            if n != "time_domain"} == {True}
    assert "time path" in _warmup.jobs_for_stage("time_domain")
    assert names.index("time_domain") > max(names.index(n) for n in names if n not in ("psd", "time_domain"))


def test_compile_ahead_runs_a_job_beside_the_caller_and_stops_one_still_running(monkeypatch):
    # spawned processes (a warm cache here, so the equilibrium's job is an import and a few
    # linearisations): wait() returns once that job has ended, with its time; a job still
    # running when close() comes is stopped, not waited for
    monkeypatch.setattr(_warmup, "kernels_cached", lambda job: job != "equilibrium")
    with _warmup.CompileAhead(default_config()) as ahead:
        assert ahead.needed == ["equilibrium"] and ahead.pending() == ("equilibrium",)
        assert ahead.wait(_warmup.jobs_for_stage("table")) > 0.0
        assert ahead.pending() == () and ahead.wait() == 0.0
    w = ahead.result()
    assert not w.failed and w.jobs["equilibrium"] > 0.0 and w.seconds >= w.jobs["equilibrium"]
    assert set(w.skipped) == {"frequency path", "time path"}

    import time

    ahead = _warmup.CompileAhead(default_config()).start()
    t0 = time.perf_counter()
    ahead.close()  # at once: the spawned process is still importing
    assert ahead.pending() == ("equilibrium",) and time.perf_counter() - t0 < 5.0


def test_a_killed_job_process_is_a_failed_job_not_a_hang(monkeypatch, tmp_path):
    # multiprocessing.Pool never returns the job of a process that died while running it (the
    # kernel's OOM killer, a crash in LLVM); wait() must notice, count the job failed and return,
    # not block forever. The job here kills its own process (a module the spawned process imports).
    import importlib
    import threading

    (tmp_path / "_killed_job.py").write_text(
        "import os, signal\n\n\ndef run(name, data, speed, base_dir):\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(_warmup, "_run_job", importlib.import_module("_killed_job").run)
    monkeypatch.setattr(_warmup, "kernels_cached", lambda job: job == "time path")
    ahead = _warmup.CompileAhead(default_config()).start()
    try:
        waiter = threading.Thread(target=ahead.wait, daemon=True)
        waiter.start()
        waiter.join(60.0)
        assert not waiter.is_alive(), "wait() hangs on a job whose process was killed"
        assert ahead.pending() == () and set(ahead.failed) == {"equilibrium", "frequency path"}
        assert "exit code -9" in ahead.failed["equilibrium"] and not ahead.result().jobs
    finally:
        if ahead._pool is not None:
            ahead._pool.terminate()  # without the fix: the pool still waits for its lost jobs
        ahead.close()


def test_ctrl_c_is_the_parents_and_close_leaves_no_process(monkeypatch, tmp_path):
    # the terminal's Ctrl-C reaches every process of the command: a job's process ignores it
    # (no traceback from each, no replacement process started), the parent's close() stops the
    # jobs still running, and no process of the pool is left behind
    import importlib
    import os
    import signal
    import time

    (tmp_path / "_slow_job.py").write_text(
        "import os, time\n\n\ndef run(name, data, speed, base_dir):\n"
        f"    open(os.path.join({str(tmp_path)!r}, name), 'w').close()\n"
        "    time.sleep(60)\n    return 'ok', 60.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(_warmup, "_run_job", importlib.import_module("_slow_job").run)
    monkeypatch.setattr(_warmup, "kernels_cached", lambda job: job == "time path")
    ahead = _warmup.CompileAhead(default_config()).start()
    workers = ahead._workers
    try:
        deadline = time.monotonic() + 60.0
        while not all((tmp_path / j).exists() for j in ahead.needed) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert len(workers) == 2 and all((tmp_path / j).exists() for j in ahead.needed)
        for p in workers:
            os.kill(p.pid, signal.SIGINT)
        time.sleep(1.0)
        assert all(p.exitcode is None for p in workers)  # still compiling
        assert ahead.wait([]) == 0.0 and ahead.pending() == ("equilibrium", "frequency path")
    finally:
        t0 = time.perf_counter()
        ahead.close()
    assert time.perf_counter() - t0 < 10.0 and all(p.exitcode is not None for p in workers)


def test_a_job_ended_but_not_waited_for_is_counted_at_close(monkeypatch, tmp_path):
    # a study that never waited for a job (it stopped early, or no stage used it) still reports
    # the job that did end: close() counts it instead of terminating it as still running
    import importlib
    import time

    (tmp_path / "_quick_job.py").write_text("def run(name, data, speed, base_dir):\n    return 'ok', 0.5\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(_warmup, "_run_job", importlib.import_module("_quick_job").run)
    monkeypatch.setattr(_warmup, "kernels_cached", lambda job: job != "equilibrium")
    ahead = _warmup.CompileAhead(default_config()).start()
    deadline = time.monotonic() + 60.0
    while not ahead._results["equilibrium"].ready() and time.monotonic() < deadline:
        time.sleep(0.1)
    ahead.close()
    assert ahead.pending() == () and ahead.result().jobs == {"equilibrium": 0.5}
