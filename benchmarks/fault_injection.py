"""Fault injection on a whole study through the command line (issue 12: nothing lost, nothing
silently wrong). Not a test of the suite: a longer script (about 7 minutes on a loaded 2-core
machine) that prints a table of outcomes and exits non-zero on any failure.

A small quarter-car study (the case of ``tests/study/test_cases.py:quarter_case()``, as TOML,
with 2-sample blocks) runs as ``robustmbs study`` in a subprocess. A hook in the child (the
CLI's own ``main``, preceded by a few lines that wrap the runner's stages and output writers)
announces each *event* (a stage of the study: calibration, linearisation, cost map,
optimisation, table, time domain, psd, robustness; an output: summary.json, study.nc,
table1.md, table1.csv, the figures, report.html) in a trace file, and on request injects a
fault there. The checks:

``kill``
    For each seed, a chain of runs: the first killed (SIGKILL, from a timer thread of the
    child: uncatchable, mid-work) at a random time inside the first event, each following
    ``--resume`` killed inside the next event, ..., then a last ``--resume`` to the end. Its
    summary must equal an uninterrupted run's (all but ``timings_s`` and ``store``); the
    folder must hold no temporary file. Seed 0's chain includes the figures and the report.
``damaged``
    In a finished folder one time-domain block gets a flipped byte and one linearisation
    block is cut short; ``--resume`` must list both as recomputed and give the same numbers.
``fsize``
    For each output, a ``--resume`` of a finished folder with ``RLIMIT_FSIZE`` set (in the
    child, on entering that output's write) to half that output's size: exit code 2, one
    ``error:`` line naming the file, no traceback; every output present before the run still
    whole (the tables equal, summary.json and study.nc readable with the same numbers) and no
    temporary file left.
``concurrent``
    A run held inside its time-domain stage while a second run into the same folder starts:
    the second is refused (exit 2, "in use", naming the holder, no traceback) and the first
    ends with the uninterrupted run's numbers.
``dask``
    The study on a Dask scheduler and two worker processes started here (``dask worker
    --no-nanny``: nothing restarts a killed one), 1-sample time-domain blocks: (1) one worker
    killed (SIGKILL) once the time-domain stage has stored a block: the other finishes the
    run with the numbers of an uninterrupted serial run; (2) in a new folder, every worker
    killed there: the run must stop within ``execution.no_worker_timeout`` with exit code 2 and
    one ``error:`` line (no hang, no traceback), keeping its blocks; (3) a new worker and
    ``--resume``: the serial run's numbers, the blocks stored before the kill reused.
``guard``
    The reference vehicle with ``tyre_stiffness = 2e7`` N/m (``[model.arguments]``) at dt =
    1/512 s: ``robustmbs propagate --solver nonlinear`` must count its samples failed (or
    stop with a clear error), ``robustmbs simulate`` must report a non-zero status.

Usage::

    .venv/bin/python benchmarks/fault_injection.py [--seeds 2] [--keep DIR] [--only kill,dask,fsize,...]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable

#: The quarter-car case of tests/study/test_cases.py:quarter_case(), tiny budget, 2-sample blocks
#: (several blocks per store, so that a kill lands between blocks as well as inside one).
CASE = """\
name = "quarter car fault injection"
seed = 11

[model]
factory = "quarter_car"

[uncertainty.bodies.sprung]
mass_cov = 0.1
[uncertainty.elements.tyre]
stiffness_cov = 0.1

[excitation]
kind = "iso8608"
road_class = "C"
speed = 20.0
tracks = [["road"]]

[time]
duration = 12.0
transient = 2.0

[[design.variables]]
name = "damping"
init = 1500.0
lower = 300.0
upper = 5000.0
targets = [{ element = "suspension", quantity = "damping" }]

[[performance]]
name = "comfort"
kind = "acceleration"
body = "sprung"
weighting = "Wk"

[[performance]]
name = "tyre_load"
kind = "element_force"
element = "tyre"
weighting = "none"
weight = 1e-6

[solver]
n_frequencies = 200

[budget]
map_grid = 3
map_samples = 6
table_samples = 8
time_samples = 4
time_duration = 8.0
time_transient = 2.0
robustness_levels = [0.0, 1.0]
robustness_grid = 2
robustness_samples = 4
maxfev = 12
robustness_maxfev = 8
block_size = 2

[execution]
executor = "serial"
"""

OUTPUTS = ["summary.json", "study.nc", "table1.md", "table1.csv"]
REPORT = ["figures", "report.html"]

#: The child: the CLI's main with the runner's stages and output writers wrapped. Environment:
#: FI_TRACE (file: one JSON line per event, flushed), FI_KILL ("event:delay_s": SIGKILL that
#: long after entering the event), FI_FSIZE ("event:bytes": RLIMIT_FSIZE on entering it),
#: FI_HOLD ("event:seconds": sleep on entering it, holding the folder).
HOOK = textwrap.dedent("""\
    import contextlib, functools, json, os, resource, signal, sys, threading, time
    from pathlib import Path
    import robustmbs._files as files
    import robustmbs.study._run as run
    import robustmbs.study._figures as figures
    import robustmbs.study._report as report

    def spec(name):
        v = os.environ.get(name)
        if not v:
            return None, None
        event, _, x = v.rpartition(":")
        return event, float(x)

    KILL, FSIZE, HOLD = spec("FI_KILL"), spec("FI_FSIZE"), spec("FI_HOLD")
    TRACE = os.environ.get("FI_TRACE")

    def event(name):
        if TRACE:
            with open(TRACE, "a") as fh:
                fh.write(json.dumps({"event": name, "t": time.monotonic()}) + "\\n")
        if KILL[0] == name:
            threading.Timer(KILL[1], os.kill, (os.getpid(), signal.SIGKILL)).start()
        if FSIZE[0] == name:
            resource.setrlimit(resource.RLIMIT_FSIZE, (int(FSIZE[1]), resource.RLIM_INFINITY))
        if HOLD[0] == name:
            time.sleep(HOLD[1])

    enter = run._Stage.__enter__
    def stage_enter(self):
        event(self.name)
        return enter(self)
    run._Stage.__enter__ = stage_enter

    def named(target):
        name = Path(target).name
        return None if name.startswith(".") else name

    write_bytes = files.write_bytes
    def write_bytes_hooked(path, data):
        if named(path):
            event(named(path))
        return write_bytes(path, data)
    files.write_bytes = write_bytes_hooked

    atomic = files.atomic_path
    @contextlib.contextmanager
    def atomic_hooked(path):
        if named(path):
            event(named(path))
        with atomic(path) as tmp:
            yield tmp
    files.atomic_path = atomic_hooked

    make_figures = figures.make_figures
    def figures_hooked(*a, **k):
        event("figures")
        return make_figures(*a, **k)
    figures.make_figures = figures_hooked

    write_report = report.write_report
    def report_hooked(*a, **k):
        event("report.html")
        return write_report(*a, **k)
    report.write_report = report_hooked

    from robustmbs.cli import main
    sys.argv = ["robustmbs", *sys.argv[1:]]
    main()
""")


class Child:
    """One ``robustmbs`` command in a subprocess, with the hook."""

    def __init__(self, args: list[str], *, env: dict[str, str] | None = None):
        # without FI_* variables the hook only runs the CLI
        full_env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "COLUMNS": "200", **(env or {})}
        self.proc = subprocess.Popen([PYTHON, "-c", HOOK, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=full_env)
        self.args = args

    def wait(self, timeout: float = 300.0) -> tuple[int, str, str]:
        out, err = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, out, err


def run_cli(args: list[str], **kw: Any) -> tuple[int, str, str]:
    return Child(args, **kw).wait()


def numbers(summary: dict) -> dict:
    """What must not depend on interruptions: the summary but its timings and store notes."""
    return {k: v for k, v in summary.items() if k not in ("timings_s", "store")}


def read_summary(folder: Path) -> dict | None:
    try:
        return json.loads((folder / "summary.json").read_text("utf-8"))
    except (OSError, ValueError):
        return None


def temporaries(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob(".*.tmp*"))


def trace(path: Path) -> list[tuple[str, float]]:
    if not path.is_file():
        return []
    return [(d["event"], d["t"]) for d in map(json.loads, path.read_text().splitlines())]


class Table:
    """The outcomes: one row per check."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, str, bool, str]] = []

    def add(self, check: str, case: str, ok: bool, note: str = "") -> None:
        self.rows.append((check, case, ok, note))
        print(f"  {'PASS' if ok else 'FAIL'}  {check:<11} {case:<34} {note}", flush=True)

    def print(self) -> None:
        print("\n| check | case | outcome | note |\n|---|---|---|---|")
        for check, case, ok, note in self.rows:
            print(f"| {check} | {case} | {'PASS' if ok else 'FAIL'} | {note} |")
        n_fail = sum(not ok for *_, ok, _ in self.rows)
        print(f"\n{len(self.rows)} checks, {n_fail} failed")


def study_args(case: Path, out: Path, *, resume: bool = False, report: bool = False) -> list[str]:
    return ["study", str(case), "--out", str(out), *(["--resume"] if resume else []),
            *([] if report else ["--no-report"])]


def clean_error(rc: int, err: str) -> tuple[bool, str]:
    """Exit code 2 with an ``error:`` line and no traceback."""
    line = next((x for x in err.splitlines() if x.startswith("error:")), "")
    ok = rc == 2 and bool(line) and "Traceback" not in err
    if not line:
        return ok, f"rc {rc}: " + " | ".join(err.strip().splitlines()[-2:])[:140]
    flaws = ([] if rc == 2 else [f"rc {rc}"]) + (["a traceback on stderr"] if "Traceback" in err else [])
    return ok, (f"{', '.join(flaws)} after: " if flaws else "") + line[:110]


# -- the checks ---------------------------------------------------------------------------------
def reference(work: Path, case: Path, table: Table) -> tuple[dict, dict[str, float], Path]:
    """An uninterrupted run with the report: the numbers to compare with, each event's duration."""
    out, tr = work / "reference", work / "reference.trace"
    t0 = time.perf_counter()
    rc, _, err = run_cli(study_args(case, out, report=True), env={"FI_TRACE": str(tr)})
    s = read_summary(out)
    if rc != 0 or s is None:
        table.add("reference", "uninterrupted run", False, f"rc {rc}: {err.strip()[-300:]}")
        raise SystemExit(1)
    events = trace(tr)
    durations: dict[str, float] = {}
    for (name, t), (_, t_next) in itertools.pairwise(events):
        durations.setdefault(name, t_next - t)
    durations.setdefault(events[-1][0], 0.05)
    table.add("reference", "uninterrupted run", True, f"{time.perf_counter() - t0:.0f} s wall, "
              f"{len(events)} events: " + ", ".join(dict.fromkeys(n for n, _ in events)))
    return s, durations, out


def kill_chains(work: Path, case: Path, ref: dict, durations: dict[str, float], seeds: int, table: Table) -> None:
    for seed in range(seeds):
        rng = random.Random(seed)
        out = work / f"kill-{seed}"
        with_report = seed == 0
        # the events of the uninterrupted run in their order (a stage added to the runner is
        # covered without listing it here); the two small tables go with the outputs before them
        events = [e for e in durations if e not in ("table1.md", "table1.csv") and (with_report or e not in REPORT)]
        landed = []
        t0 = time.perf_counter()
        for i, ev in enumerate(events):
            delay = rng.uniform(0.0, max(durations.get(ev, 0.05), 1e-3))
            tr = work / f"kill-{seed}-{i}.trace"
            rc, _, err = run_cli(study_args(case, out, resume=i > 0, report=with_report),
                                 env={"FI_KILL": f"{ev}:{delay:.4f}", "FI_TRACE": str(tr)})
            seen = [n for n, _ in trace(tr)]
            if rc != -signal.SIGKILL:
                # the run ended before the timer fired: it is a complete run, which must be right too
                landed.append(f"{ev}: ended rc {rc}")
                if rc != 0:
                    table.add("kill", f"seed {seed}: in {ev}", False, f"rc {rc}: {err.strip()[-200:]}")
            else:
                landed.append(f"{ev}+{delay:.3f}s->{seen[-1] if seen else '?'}")
        rc, _, err = run_cli(study_args(case, out, resume=True, report=with_report))
        s = read_summary(out)
        same = s is not None and numbers(s) == numbers(ref)
        tmp = temporaries(out)
        extra = ""
        if with_report:
            manifest = json.loads((out / ".robustmbs-manifest.json").read_text("utf-8"))["files"]
            has_report = (out / "report.html").is_file() and "report.html" in manifest
            same = same and has_report
            extra = "" if has_report else ", report.html missing"
        table.add("kill", f"seed {seed}: {len(events)} kills then resume", rc == 0 and same and not tmp,
                  f"{time.perf_counter() - t0:.0f} s; summary {'equal' if same else 'DIFFERS'}"
                  f"{extra}{', temporaries ' + str(tmp) if tmp else ''}; kills landed in: "
                  + "; ".join(x.split('->')[-1] for x in landed))


def damaged_blocks(work: Path, case: Path, ref: dict, ref_out: Path, table: Table) -> None:
    out = work / "damaged"
    shutil.copytree(ref_out, out)
    td = sorted((out / "samples" / "time_domain").glob("block-*.nc"))
    lin = sorted((out / "samples" / "linear_level1").glob("block-*.nc"))
    raw = bytearray(td[0].read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    td[0].write_bytes(bytes(raw))
    lin[-1].write_bytes(lin[-1].read_bytes()[: len(lin[-1].read_bytes()) // 3])
    rc, _, err = run_cli(study_args(case, out, resume=True))
    s = read_summary(out)
    rec = [] if s is None else s["store"]["recomputed_blocks"]
    ok = rc == 0 and s is not None and numbers(s) == numbers(ref) and len(rec) == 2
    table.add("damaged", "flipped byte + truncated block", ok,
              f"recomputed {rec}" if rc == 0 else f"rc {rc}: {err.strip()[-200:]}")


def _intact(out: Path, before: dict[str, bytes], ref: dict) -> list[str]:
    """The outputs present before a failed run that are no longer whole."""
    import xarray as xr

    bad = []
    for name, data in before.items():
        p = out / name
        if not p.is_file():
            bad.append(f"{name} gone")
        elif name == "summary.json":
            s = read_summary(out)
            if s is None or numbers(s) != numbers(ref):
                bad.append("summary.json changed")
        elif name == "study.nc":
            try:
                with xr.open_dataset(p, engine="h5netcdf") as ds:
                    ds.load()
            except Exception as exc:  # any failure to read it back is the finding
                bad.append(f"study.nc unreadable ({type(exc).__name__})")
        elif name.startswith("figures/"):
            if p.stat().st_size == 0 or (p.suffix == ".png" and not p.read_bytes().endswith(b"IEND\xaeB`\x82")):
                bad.append(f"{name} truncated")
        elif p.read_bytes() != data:
            bad.append(f"{name} changed")
    return bad


def file_size_limit(work: Path, case: Path, ref: dict, ref_out: Path, table: Table) -> None:
    targets = [*OUTPUTS, *REPORT]
    for ev in targets:
        out = work / f"fsize-{ev}"
        shutil.copytree(ref_out, out)
        if ev == "figures":
            size = min(p.stat().st_size for p in (out / "figures").glob("*.png"))
        else:
            size = (out / ev).stat().st_size
        limit = max(1, size // 2)
        keep = ["summary.json", "study.nc", "table1.md", "table1.csv", "report.html",
                *(str(p.relative_to(out)) for p in (out / "figures").glob("*.png"))]
        before = {n: (out / n).read_bytes() for n in keep}
        rc, _, err = run_cli(study_args(case, out, resume=True, report=ev in REPORT),
                             env={"FI_FSIZE": f"{ev}:{limit}"})
        ok, note = clean_error(rc, err)
        names_it = ev.split(".")[0] in note
        broken = _intact(out, before, ref)
        tmp = temporaries(out)
        table.add("fsize", f"{ev} (limit {limit} B)", ok and names_it and not broken and not tmp,
                  f"{note}{'; NOT naming the file' if ok and not names_it else ''}"
                  f"{'; broken: ' + ', '.join(broken) if broken else ''}"
                  f"{'; temporaries left: ' + str(tmp[:3]) if tmp else ''}")


def concurrent(work: Path, case: Path, ref: dict, table: Table) -> None:
    out, tr = work / "concurrent", work / "concurrent.trace"
    first = Child(study_args(case, out), env={"FI_HOLD": "time_domain:8", "FI_TRACE": str(tr)})
    t0 = time.monotonic()
    while "time_domain" not in [n for n, _ in trace(tr)]:
        if first.proc.poll() is not None or time.monotonic() - t0 > 120:
            table.add("concurrent", "second run into a folder in use", False, "the first run never got there")
            return
        time.sleep(0.1)
    rc2, _, err2 = run_cli(study_args(case, out))
    rc1, _, err1 = first.wait()
    ok2, note = clean_error(rc2, err2)
    s = read_summary(out)
    same = rc1 == 0 and s is not None and numbers(s) == numbers(ref)
    table.add("concurrent", "second run into a folder in use", ok2 and "in use" in err2 and same,
              f"second: {note}; first: rc {rc1}, summary {'equal' if same else 'DIFFERS ' + err1.strip()[-150:]}")


#: Seconds without a live Dask worker before the study stops (``execution.no_worker_timeout``).
DASK_TIMEOUT = 5.0


def _dask_numbers(summary: dict) -> dict:
    """:func:`numbers` without what names the executor (results do not depend on it)."""
    out = {k: v for k, v in numbers(summary).items() if k != "config"}
    out["budget"] = {k: v for k, v in summary["budget"].items() if k not in ("executor", "workers")}
    return out


class _DaskCluster:
    """A scheduler and ``dask worker --no-nanny`` processes, each its own subprocess."""

    def __init__(self, work: Path):
        self.file = work / "scheduler.json"
        self.file.unlink(missing_ok=True)
        self.env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
        self.scheduler = subprocess.Popen(
            [PYTHON, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(self.file)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=self.env)
        self.workers: list[subprocess.Popen] = []
        t0 = time.monotonic()
        while not self.file.is_file() or not self.file.read_text().strip():
            if time.monotonic() - t0 > 60 or self.scheduler.poll() is not None:
                raise RuntimeError("the Dask scheduler did not start")
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written in one go, but give the scheduler its moment
        self.address = json.loads(self.file.read_text())["address"]

    def add_workers(self, n: int) -> list[subprocess.Popen]:
        from distributed import Client

        new = [subprocess.Popen(
            [PYTHON, "-m", "distributed.cli.dask_worker", self.address, "--nthreads", "1", "--no-nanny",
             "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=self.env)
            for _ in range(n)]
        self.workers += new
        with Client(self.address, set_as_default=False, timeout=30) as client:
            t0 = time.monotonic()
            while len(client.scheduler_info(n_workers=-1)["workers"]) < len(self.alive()):
                if time.monotonic() - t0 > 180:
                    raise RuntimeError("the Dask workers did not start")
                time.sleep(0.2)
        return new

    def alive(self) -> list[subprocess.Popen]:
        return [w for w in self.workers if w.poll() is None]

    def close(self) -> None:
        for p in [*self.workers, self.scheduler]:
            if p.poll() is None:
                p.kill()
            p.wait(30)


def _first_block(out: Path, proc: subprocess.Popen, limit: float = 300.0) -> bool:
    """Wait until the time-domain stage of the run in ``out`` has stored a block."""
    t0 = time.monotonic()
    while not list((out / "samples" / "time_domain").glob("block-*.nc")):
        if proc.poll() is not None or time.monotonic() - t0 > limit:
            return False
        time.sleep(0.05)
    return True


def dask_workers(work: Path, table: Table) -> None:
    """Workers lost, one and then all, and a resume on a new worker (module notes, ``dask``)."""
    text = CASE.replace("time_samples = 4", "time_samples = 6").replace("block_size = 2", "block_size = 1")
    serial_case = work / "dask_serial.toml"
    serial_case.write_text(text, "utf-8")
    rc, _, err = run_cli(study_args(serial_case, work / "dask-reference"))
    ref = read_summary(work / "dask-reference")
    if rc != 0 or ref is None:
        table.add("dask", "serial reference", False, f"rc {rc}: {err.strip()[-200:]}")
        return
    cluster = _DaskCluster(work)
    try:
        case = work / "dask.toml"
        case.write_text(text.replace('executor = "serial"', f'executor = "dask"\nscheduler = "{cluster.address}"\n'
                                     f"no_worker_timeout = {DASK_TIMEOUT}"), "utf-8")
        # (1) one of two workers killed mid-stage: the other one finishes the run
        cluster.add_workers(2)
        out = work / "dask-one-lost"
        child = Child(study_args(case, out))
        landed = _first_block(out, child.proc)
        if landed:
            cluster.alive()[0].send_signal(signal.SIGKILL)
        rc, _, err = child.wait()
        s = read_summary(out)
        same = s is not None and _dask_numbers(s) == _dask_numbers(ref)
        table.add("dask", "one of two workers killed", landed and rc == 0 and same,
                  ("" if landed else "the kill did not land in the time-domain stage; ")
                  + (f"summary {'equal' if same else 'DIFFERS'}" if rc == 0 else f"rc {rc}: {err.strip()[-200:]}"))
        # (2) every worker killed mid-stage: a clear stop within the timeout, blocks kept
        cluster.add_workers(2 - len(cluster.alive()))
        out = work / "dask-all-lost"
        child = Child(study_args(case, out))
        landed = _first_block(out, child.proc)
        for w in cluster.alive():
            w.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        try:
            rc, _, err = child.wait(timeout=DASK_TIMEOUT + 120)
        except subprocess.TimeoutExpired:
            child.proc.kill()
            child.wait()
            table.add("dask", "every worker killed", False, f"HANGS: no end {DASK_TIMEOUT + 120:g} s after the kill")
            return
        waited = time.monotonic() - killed
        ok, note = clean_error(rc, err)
        kept = {p.name: p.stat().st_mtime_ns for p in (out / "samples" / "time_domain").glob("block-*.nc")}
        ok = ok and landed and "no live Dask worker" in note and DASK_TIMEOUT <= waited < DASK_TIMEOUT + 60
        table.add("dask", "every worker killed", ok and bool(kept) and read_summary(out) is None,
                  f"stopped {waited:.1f} s after the kill (timeout {DASK_TIMEOUT:g} s), {len(kept)} of 6 "
                  f"blocks kept: {note}")
        # (3) a new worker, --resume: the serial run's numbers, the kept blocks reused
        cluster.add_workers(1)
        rc, _, err = run_cli(study_args(case, out, resume=True))
        s = read_summary(out)
        same = s is not None and _dask_numbers(s) == _dask_numbers(ref)
        reused = all((out / "samples" / "time_domain" / n).stat().st_mtime_ns == t for n, t in kept.items())
        table.add("dask", "a new worker, then --resume", rc == 0 and same and reused,
                  (f"summary {'equal' if same else 'DIFFERS'}, the {len(kept)} kept blocks "
                   f"{'reused' if reused else 'WRITTEN AGAIN'}") if rc == 0 else f"rc {rc}: {err.strip()[-200:]}")
    finally:
        cluster.close()


def guards(work: Path, table: Table) -> None:
    text = (ROOT / "src" / "robustmbs" / "study" / "reference_study.toml").read_text("utf-8")
    text = text.replace('factory = "reference_vehicle"',
                        'factory = "reference_vehicle"\narguments = { tyre_stiffness = 2e7 }', 1)
    text = text.replace("[budget]\n", "[budget]\ntime_duration = 6.0\ntime_transient = 2.0\n", 1)
    text = text.replace('executor = "process"', 'executor = "serial"')
    case = work / "stiff_tyre.toml"
    case.write_text(text, "utf-8")
    rc, out, err = run_cli(["propagate", str(case), "--solver", "nonlinear", "--samples", "2"])
    line = next((x for x in out.splitlines() if "failed)" in x), "")
    if rc == 0:
        ok = "(2 failed)" in line
        note = line.strip()
    else:
        ok, note = clean_error(rc, err)
        ok = ok and "fail" in note
    table.add("guard", "propagate, tyre 2e7 N/m, dt 1/512 s", ok, note[:160])
    rc, out, err = run_cli(["simulate", str(case)])
    status = next((x for x in out.replace("\n", " ").split(", ") if x.startswith("status")), "")
    ok = rc == 0 and status.startswith("status") and not status.startswith("status 0")
    table.add("guard", "simulate, tyre 2e7 N/m, dt 1/512 s", ok, " ".join(status.split())[:160])
    # where the case allows refinement (solver.refine): the same samples valid, at a finer step,
    # and their mean G within a few per cent of the frequency path's on the same samples (40 s
    # records: at 6 s the periodogram's own noise is +-25 % on two samples, default tyre too)
    refined = work / "stiff_tyre_refined.toml"
    refined.write_text(text.replace("[solver]\n", "[solver]\nrefine = 3\n", 1).replace(
        "time_duration = 6.0", "time_duration = 40.0", 1), "utf-8")
    got = {}
    for solver in ("nonlinear", "frequency"):
        rc, out, err = run_cli(["propagate", str(refined), "--solver", solver, "--samples", "2"])
        got[solver] = (rc, out, err)
    rc, out, err = got["nonlinear"]
    line = next((x for x in out.splitlines() if "failed)" in x), "")

    def means(text: str) -> list[float]:
        return [float(x.split("mean ")[1].split()[0]) for x in text.splitlines() if ": mean " in x]

    mt, mf = means(out), means(got["frequency"][1])
    rel = [abs(a / b - 1.0) for a, b in zip(mt, mf, strict=False)]
    ok = rc == 0 and "(0 failed)" in line and len(rel) == len(mf) > 0 and max(rel) < 0.05
    table.add("guard", "propagate, same, solver.refine = 3", ok,
              (f"{line.strip()}; mean G time/frequency - 1: " + ", ".join(f"{r:.3f}" for r in rel))[:160]
              if rc == 0 else f"rc {rc}: {err.strip()[-150:]}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2, help="kill chains (seed 0 includes the figures and the report)")
    ap.add_argument("--keep", type=Path, default=None, help="work in this folder and keep it")
    ap.add_argument("--only", default="kill,damaged,fsize,concurrent,guard,dask", help="comma-separated checks")
    a = ap.parse_args()
    only = set(a.only.split(","))
    work = a.keep if a.keep is not None else Path(tempfile.mkdtemp(prefix="robustmbs-faults-"))
    work.mkdir(parents=True, exist_ok=True)
    case = work / "quarter_car.toml"
    case.write_text(CASE, "utf-8")
    table = Table()
    t0 = time.perf_counter()
    try:
        ref, durations, ref_out = (reference(work, case, table) if only - {"guard", "dask"}
                                   else (None, {}, work))
        if "damaged" in only:
            damaged_blocks(work, case, ref, ref_out, table)
        if "concurrent" in only:
            concurrent(work, case, ref, table)
        if "fsize" in only:
            file_size_limit(work, case, ref, ref_out, table)
        if "guard" in only:
            guards(work, table)
        if "dask" in only:
            dask_workers(work, table)
        if "kill" in only:
            kill_chains(work, case, ref, durations, a.seeds, table)
    finally:
        if a.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    table.print()
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    return 1 if any(not ok for *_, ok, _ in table.rows) else 0


if __name__ == "__main__":
    sys.exit(main())
