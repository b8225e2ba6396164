"""The ``robustmbs`` command line: a thin adapter over :mod:`robustmbs.study`.

Every command reads a study file (none: the embedded reference study), calls one public
function, and formats its result. Bad input gives one clear message and exit code 2, no
traceback. Progress is shown with rich; the library itself never prints.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from robustmbs.errors import InputError, SimulationError

__all__ = ["app", "main"]

app = typer.Typer(
    name="robustmbs",
    help="Robust design of multibody systems under uncertainty.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # help strings are plain text: units such as "[m/s]" would otherwise be taken as rich markup
    # tags and vanish from the help
    rich_markup_mode=None,
)
_err = Console(stderr=True)
_out = Console(markup=False, highlight=False)  # results hold units such as "[m/s^2]", not markup

StudyFile = Annotated[Path | None, typer.Argument(help="Case file (TOML); default: the embedded reference study.")]
OutDir = Annotated[Path, typer.Option("--out", "-o", help="Results directory.")]
Seed = Annotated[int | None, typer.Option(help="Seed of the study (overrides the file).")]
Workers = Annotated[int | None, typer.Option(help="Worker processes (process or dask executor).")]
ExecutorOpt = Annotated[str | None, typer.Option("--executor", help="serial | process | dask.")]
Scheduler = Annotated[str | None, typer.Option(help="Address of a dask scheduler (with --executor dask).")]
DesignOpt = Annotated[
    str | None, typer.Option("--design", "-d", help="Design: the design variables' values in their order, "
                             "comma- or space-separated (e.g. '665,669'); default d_init.")
]
Speed = Annotated[float | None, typer.Option(help="Speed [m/s]; default: the study's (calibrated or given).")]


def _print_version(value: bool) -> None:
    if value:
        from robustmbs import __version__

        _out.print(f"robustmbs {__version__}", highlight=False, markup=False)
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[bool, typer.Option("--version", callback=_print_version, is_eager=True,
                                          help="Print the installed version and exit.")] = False,
) -> None:
    """Robust design of multibody systems under uncertainty."""


class _RichProgress:
    """The runner's progress protocol (stage, start, advance, finish) on a rich bar."""

    def __init__(self, progress: Progress):
        self.p = progress
        self.name = "working"
        self.task: Any = None
        #: called with each stage's name before it starts (the compile-ahead's wait for the
        #: kernels that stage uses); not for the "compiling" line itself
        self.before_stage: Any = None

    def stage(self, name: str) -> None:
        if self.before_stage is not None and name != "compiling":
            self.before_stage(name)
        self.name = name.replace("_", " ")

    def compiling(self, on: bool) -> None:
        """Say on the bar that numba is compiling (a kernel the cache lacks) while it does."""
        if self.task is not None:
            self.p.update(self.task, description=f"{self.name} (compiling)" if on else self.name)

    def start(self, total: int) -> None:
        if self.task is not None:
            self.p.remove_task(self.task)
        self.task = self.p.add_task(self.name, total=total)

    def advance(self, n: int = 1) -> None:
        if self.task is not None:
            self.p.advance(self.task, n)

    def finish(self) -> None:
        pass


class _CompileWatch:
    """numba's compile events in this process during a run: the bar says "compiling" while a
    kernel missing from the cache compiles, and the time is summed (cache loads fire no
    event). Nested compilations (a kernel's callees) count once, from the outermost."""

    def __init__(self, progress: _RichProgress | None = None):
        import threading

        self.progress = progress
        self.seconds = 0.0
        self.names: set[str] = set()
        self._depth = 0
        self._t0 = 0.0
        self._lock = threading.Lock()

    def on_start(self, event: Any) -> None:
        import time

        with self._lock:
            if self._depth == 0:
                self._t0 = time.perf_counter()
                if self.progress is not None:
                    self.progress.compiling(True)
            self._depth += 1
            fn = getattr(event.data.get("dispatcher"), "py_func", None)
            if fn is not None:
                self.names.add(f"{fn.__module__}.{fn.__qualname__}")

    def on_end(self, event: Any) -> None:
        import time

        with self._lock:
            self._depth -= 1
            if self._depth == 0:
                self.seconds += time.perf_counter() - self._t0
                if self.progress is not None:
                    self.progress.compiling(False)

    def watching(self) -> Any:
        """A context manager that listens to ``numba:compile`` while it is open."""
        import numba.core.event as ev

        watch = self

        class _Forward(ev.Listener):  # numba's listener class, imported only when a run starts
            def on_start(self, event):
                watch.on_start(event)

            def on_end(self, event):
                watch.on_end(event)

        return ev.install_listener("numba:compile", _Forward())


def _progress() -> Progress:
    return Progress(TextColumn("[bold]{task.description:<14}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), console=_err, transient=False)


def _fail(err: Exception) -> None:
    _err.print(f"[red]error:[/red] {err}", highlight=False, markup=True, soft_wrap=True)
    raise typer.Exit(code=2)


def _config(study: Path | None, *, seed: int | None = None, samples: int | None = None,
            executor: str | None = None, workers: int | None = None, scheduler: str | None = None,
            full: bool = False) -> Any:
    """The case file (none: the embedded reference study) with the command line's overrides."""
    from robustmbs.study import FULL_BUDGET, load_config, validate_config

    data = load_config(study).model_dump()
    if full:
        data["budget"].update(FULL_BUDGET)
    if seed is not None:
        data["seed"] = seed
    if samples is not None:
        for key in ("map_samples", "table_samples"):
            data["budget"][key] = samples
    ex = data["execution"]
    if executor is not None:
        ex["executor"] = executor
        if executor != "dask":
            ex["scheduler"] = None
        if executor == "serial":
            ex["workers"] = None
    if workers is not None:
        ex["workers"] = workers
    if scheduler is not None:
        ex["scheduler"] = scheduler
    return validate_config(data, source=f"{study if study else 'reference study'} (with options)")


def _case(cfg: Any, study: Path | None) -> Any:
    """The built case; a factory module next to the case file is importable."""
    from robustmbs.study import build_case

    return build_case(cfg, None if study is None else Path(study).resolve().parent)


def _compile_ahead(case: Any, progress: _RichProgress) -> Any:
    """Start compiling the study's kernels beside it, when numba's cache lacks them.

    Returns the running :class:`robustmbs._warmup.CompileAhead`: the progress object waits,
    before each stage, for the jobs whose kernels that stage uses (the frequency-path stages
    start once the equilibrium's and the output-power kernels are compiled; the time-domain
    stage also waits for the RK4 kernel, which compiles meanwhile)."""
    from robustmbs._warmup import CompileAhead, jobs_for_stage

    ahead = CompileAhead(case, progress=progress).start()
    said: set[str] = set()

    def before(stage: str) -> None:
        ahead.wait(jobs_for_stage(stage))
        left = [j for j in ahead.pending() if j not in said]
        if left:  # once per job: what still compiles while the stages run
            said.update(left)
            _err.print(f"compiling the {' and '.join(left)} kernels beside the stages (the first stage "
                       "that uses them waits for them)", highlight=False, markup=False)

    if ahead.compiled:
        progress.before_stage = before
    return ahead


def _compile_report(ahead: Any) -> None:
    """Say what the compile-ahead did (nothing on a warm cache)."""
    if ahead is None or not ahead.compiled:
        return
    w = ahead.result()
    jobs = ", ".join(f"{k} {v:.0f} s" for k, v in w.jobs.items())
    _err.print(f"compiled the numba kernels in {w.seconds:.0f} s beside the stages ({jobs or 'none'}; first run: "
               "later runs load them from the cache)", highlight=False, markup=False)
    for name, why in w.failed.items():
        _err.print(f"compiling the {name} ahead failed ({why}); the study compiled it as it went",
                   highlight=False, markup=False)


def _g(x: Any) -> str:
    return f"{float(x):.4g}"


def _design(text: str | None) -> list[float] | None:
    """``--design '665,669'`` (or '665 669') as floats; the case checks their number and box."""
    if text is None:
        return None
    parts = [p for p in text.replace(",", " ").split() if p]
    try:
        return [float(p) for p in parts]
    except ValueError:
        raise InputError(f"`--design` must be numbers separated by commas or spaces, got {text!r}") from None


def _dv(x: Any) -> str:
    """A design value to four significant digits, without an exponent from 1e4 to 1e9: a
    stiffness of 100000 N/m read "1e+05" beside the "100000 N/m" of the line under it."""
    x = float(f"{float(x):.4g}")  # rounded first: 9999.7 is 10000, not "1e+04"
    if np.isfinite(x) and 1e4 <= abs(x) < 1e9:
        return f"{x:.0f}"
    return f"{x:.4g}"


def _d(names: Any, d: Any) -> str:
    return ", ".join(f"{n} = {_dv(v)}" for n, v in zip(names, d, strict=True))


@app.command()
def study(
    study_file: StudyFile = None,
    out: OutDir = Path("robustmbs-results"),
    samples: Annotated[int | None, typer.Option(help="Samples per design for the map and Table 1.")] = None,
    seed: Seed = None,
    workers: Workers = None,
    executor: ExecutorOpt = None,
    scheduler: Scheduler = None,
    resume: Annotated[bool, typer.Option("--resume", help="Reuse the samples stored in OUT/samples.")] = False,
    full: Annotated[bool, typer.Option("--full", help="The paper-scale budget: 21 x 21 x 500 map, 2000 samples "
                                       "at Table 1, Sobol indices from 256 rows (about 2.5 minutes of stages "
                                       "on 2 cores for the reference study).")] = False,
    report: Annotated[bool, typer.Option(help="Draw the figures and write report.html.")] = True,
    compile_ahead: Annotated[bool, typer.Option(help="On a first run (numba cache empty), compile the kernels "
                                                "in parallel processes beside the study, each one ready before "
                                                "the first stage that uses it.")]
    = True,
) -> None:
    """Run the whole robust-design study of a case and write OUT (summary.json, study.nc, table1, figures,
    report)."""
    from robustmbs.study import run_study

    try:
        cfg = _config(study_file, seed=seed, samples=samples, executor=executor, workers=workers,
                      scheduler=scheduler, full=full)
        case = _case(cfg, study_file)
        ahead = None
        with _progress() as p:
            progress = _RichProgress(p)
            try:
                if compile_ahead:
                    ahead = _compile_ahead(case, progress)
                watch = _CompileWatch(progress)
                with watch.watching():
                    res = run_study(case, out=out, resume=resume, progress=progress, report=report)
            finally:
                if ahead is not None:  # a study that stopped early stops its jobs too
                    ahead.close()
    except (InputError, SimulationError) as err:
        _fail(err)
        return
    _compile_report(ahead)
    if watch.names:  # kernels the cache lacked, compiled in this process as the stages ran
        _err.print(f"compiled {len(watch.names)} numba function(s) during the stages in {watch.seconds:.0f} s "
                   "(later runs load them from the cache)", highlight=False, markup=False)
    _out.print(_table1(res.summary, out))
    _out.print(f"results in {out} ({res.summary['timings_s']['total']:.0f} s)")


def _table1(s: dict, out: Path) -> Table:
    """Table 1 for the terminal: a row per quantity and path, the two designs side by side.

    Three columns (the quantity or the path, the initial design, the optimal one), so that
    it reads in an 80-column terminal: the paths (frequency, time, multi-fidelity) and the
    paper's values are rows under each quantity, not columns (nine columns of intervals
    were cut to "0.00…" at 80 columns). The files keep the wide layout (table1.md, .csv).
    """
    from rich import box

    from robustmbs.study._figures import bounds_reached
    from robustmbs.study._run import table_rows

    speed = "" if s["V"] is None else f"V = {s['V']:.3f} m/s, "
    t = Table(title=f"Table 1, {s['name']}: {speed}d_opt ({_d(s['design_names'], s['d_opt'])})",
              caption=f"each path's estimate (its samples), 95 % confidence interval in brackets; the full "
                      f"table: {out / 'table1.md'}", box=box.SIMPLE_HEAD, pad_edge=False)
    for col in ("quantity, path", "initial design", "optimal design"):
        t.add_column(col)
    paths = [f"frequency ({s['init']['n_samples']})", f"time ({s['init_time']['n_samples']})"]
    if "init_mf" in s:
        paths.append("multi-fidelity")
    paper = s.get("paper")
    n_g = len(s["performance_names"])
    rows = table_rows(s)
    for k, row in enumerate(rows):
        t.add_row(row[0], "", "")
        for p, name in enumerate(paths):
            t.add_row(f"  {name}", row[1 + 2 * p], row[2 + 2 * p])
        key, i = ("mean_G", k) if k < n_g else ("var_G", k - n_g) if k < 2 * n_g else (None, None)
        if paper and key is not None:
            t.add_row("  paper", _g(paper["init"][key][i]), _g(paper["opt"][key][i]))
        t.rows[-1].end_section = k < len(rows) - 1
    bounds = bounds_reached(s)
    if bounds:  # the box's answer, not the model's: said under the table, where d_opt is read
        t.caption += "".join(f"\n{b['name']} = {_dv(b['value'])} {b['units']} is at its {b['bound']} bound: a wider "
                             "range may lower D" for b in bounds)
    return t


@app.command()
def simulate(
    study_file: StudyFile = None,
    design: DesignOpt = None,
    speed: Speed = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Write simulate.nc here.")] = None,
) -> None:
    """One deterministic run of the nominal model: each component's signal, its PSD and G."""
    from robustmbs.study import simulate_design

    try:
        case = _case(_config(study_file), study_file)
        run = simulate_design(case, _design(design), speed=speed)
    except (InputError, SimulationError) as err:
        _fail(err)
        return
    speed_txt = "" if run.speed is None else f", V = {run.speed:.3f} m/s"
    _out.print(f"d: {_d(case.design_names, run.d)}{speed_txt}, status {run.status} {run.message}".rstrip())
    for k, o in enumerate(case.outputs):
        # a failed integration has no time-path value (its zeros would read as a number)
        tp = _g(run.G[k]) if run.status == 0 else "failed"
        _out.print(f"{o.name}: time path {tp}, frequency path {_g(run.G_frequency[k])} {o.units}")
    if out is not None:
        import xarray as xr

        out.mkdir(parents=True, exist_ok=True)
        xr.Dataset(
            {"y": (("g", "t"), run.y), "inputs": (("driver", "t"), run.inputs, {"units": "m"}),
             "psd": (("g", "f"), run.psd), "G": (("g",), run.G)},
            coords={"t": run.t, "f": run.f, "g": list(case.performance_names),
                    "driver": list(case.excitation.drivers), "units": ("g", [o.units for o in case.outputs])},
        ).to_netcdf(out / "simulate.nc", engine="h5netcdf")
        _out.print(f"written {out / 'simulate.nc'}")


@app.command()
def propagate(
    study_file: StudyFile = None,
    design: DesignOpt = None,
    samples: Annotated[int | None, typer.Option(help="Number of Monte Carlo samples.")] = None,
    solver: Annotated[str, typer.Option(help="frequency | nonlinear.")] = "frequency",
    speed: Speed = None,
    seed: Seed = None,
    workers: Workers = None,
    executor: ExecutorOpt = None,
) -> None:
    """Monte Carlo at one design: mean and variance of G with intervals, and the cost D."""
    from robustmbs.study import propagate as _propagate

    try:
        case = _case(_config(study_file, seed=seed, executor=executor, workers=workers), study_file)
        res = _propagate(case, _design(design), n_samples=samples, solver=solver, speed=speed)  # type: ignore[arg-type]
    except (InputError, SimulationError) as err:
        _fail(err)
        return
    c = res.cost
    speed_txt = "" if res.speed is None else f", V = {res.speed:.3f} m/s"
    _out.print(f"d: {_d(case.design_names, res.d)}{speed_txt}, {res.solver} path, {c.n} samples "
               f"({c.n_failed} failed)")
    for i, o in enumerate(case.outputs):
        s = case.scale[i]
        _out.print(f"{o.name} [{o.units}]: mean {_g(c.mean_G.value[i] / s)} [{_g(c.mean_G.ci_low[i] / s)}, "
                   f"{_g(c.mean_G.ci_high[i] / s)}], variance {_g(c.var_G.value[i] / s**2)} "
                   f"[{_g(c.var_G.ci_low[i] / s**2)}, {_g(c.var_G.ci_high[i] / s**2)}]")
    _out.print(f"D = {_g(c.value)} [{_g(c.ci_low)}, {_g(c.ci_high)}] = variance {_g(c.variance_part)} "
               f"+ bias^2 {_g(c.bias2)}")


@app.command()
def optimize(
    study_file: StudyFile = None,
    samples: Annotated[int | None, typer.Option(help="Samples per design.")] = None,
    speed: Speed = None,
    seed: Seed = None,
) -> None:
    """The cost map over the box and the robust optimum d_opt (frequency path)."""
    from robustmbs.study import optimize_design

    try:
        case = _case(_config(study_file, seed=seed, samples=samples, executor="serial"), study_file)
        res = optimize_design(case, speed=speed)
    except (InputError, SimulationError) as err:
        _fail(err)
        return
    r = res.design
    speed_txt = "" if res.speed is None else f"V = {res.speed:.3f} m/s; "
    _out.print(f"{speed_txt}d_opt: {_d(case.design_names, r.d_opt)}, D = {_g(r.cost.value)} "
               f"[{_g(r.cost.ci_low)}, {_g(r.cost.ci_high)}]; distinguishable from its neighbours: "
               f"{r.distinguishable}")


@app.command()
def robustness(
    study_file: StudyFile = None,
    speed: Speed = None,
    seed: Seed = None,
) -> None:
    """The optimum and its cost against the uncertainty level."""
    from robustmbs.study import robustness_study

    try:
        case = _case(_config(study_file, seed=seed), study_file)
        r = robustness_study(case, speed=speed)
    except (InputError, SimulationError) as err:
        _fail(err)
        return
    t = Table(title="robustness to the uncertainty level")
    for col in ("level", *(f"{n} opt" for n in case.design_names), "D(d_opt)", "D(d_ref)"):
        t.add_column(col)
    for k, lv in enumerate(r.levels):
        t.add_row(f"{lv:g}", *(_dv(x) for x in r.d_opt[k]), _g(r.D_opt[k]), _g(r.D_ref[k]))
    _out.print(t)


@app.command()
def sensitivity(
    study_file: StudyFile = None,
    design: DesignOpt = None,
    samples: Annotated[int, typer.Option(help="Rows N of the pick-freeze design (N (2 + groups) "
                                         "linearisations).")] = 64,
    speed: Speed = None,
) -> None:
    """Sobol indices (first-order, total, with 95 % intervals) of each performance component and of
    the robust cost at a design, per group of uncertain inputs (frequency path)."""
    from robustmbs.study import sensitivity as _sensitivity

    try:
        case = _case(_config(study_file), study_file)
        res = _sensitivity(case, _design(design), n=samples, speed=speed)
    except (InputError, SimulationError) as err:
        _fail(err)
        return
    d = res.as_dict(case.performance_names)
    _out.print(f"d: {_d(case.design_names, res.d)}; {res.n} rows ({res.n_failed} failed)")
    for name, groups in d["indices"].items():
        t = Table(title=f"Sobol indices of {name}" + (" (the robust cost's integrand)" if name == "D" else ""))
        for col in ("group", "first-order", "95 % interval", "total", "95 % interval "):
            t.add_column(col)
        for g, e in sorted(groups.items(), key=lambda kv: -kv[1]["total"]):
            t.add_row(g, _g(e["first"]), f"[{_g(e['first_ci'][0])}, {_g(e['first_ci'][1])}]", _g(e["total"]),
                      f"[{_g(e['total_ci'][0])}, {_g(e['total_ci'][1])}]")
        _out.print(t)


@app.command(name="show")
def show(
    out: Annotated[Path, typer.Argument(help="A results directory.")] = Path("robustmbs-results"),
    samples: Annotated[bool, typer.Option("--samples", help="Print each sample's inputs beside its G (frequency "
                                          "path) as a table instead of Table 1.")] = False,
    csv: Annotated[Path | None, typer.Option(help="With --samples: write the table to this CSV file too.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary's designs and frequency-path "
                                          "statistics as JSON (full precision) instead of Table 1.")] = False,
) -> None:
    """Print Table 1 of a results directory (the table a study run ends with), its summary as JSON,
    or each sample's inputs and outputs."""
    from robustmbs.study import load_summary

    try:
        s = load_summary(out)
        if samples:
            from robustmbs.study import samples_table

            df = samples_table(out)
            if csv is not None:
                df.to_csv(csv)
            _out.print(df.to_string(max_rows=40, max_cols=12))
            return
    except (InputError, SimulationError) as err:
        _fail(err)
        return
    if as_json:
        _out.print_json(data={"name": s.name, "V": s.V, "design_names": s.design_names, "d_init": s.d_init,
                              "d_opt": s.d_opt, "init": s.init, "opt": s.opt})
        return
    data = dataclasses.asdict(s)
    for key in ("init_mf", "opt_mf", "paper"):  # absent, not None, in a summary.json without them
        if data.get(key) is None:
            data.pop(key, None)
    try:
        table = _table1(data, out)
    except (KeyError, IndexError, TypeError) as err:
        # load_summary checks the top-level fields only; a block of another version's summary
        # lacking a statistic is one message, not a traceback (the JSON needs none of them)
        _fail(InputError(f"{out / 'summary.json'} has no Table 1 of this version of robustmbs (missing or "
                         f"malformed: {err}); `robustmbs show --json` prints its designs and statistics"))
        return
    _out.print(table)


def main() -> None:
    """Entry point of the ``robustmbs`` script."""
    np.seterr(all="ignore")  # the library reports failures as data, not floating-point warnings
    app()
