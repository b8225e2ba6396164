"""The ``robustmbs`` command line: a thin adapter over :mod:`robustmbs.study`.

Every command reads a study file (none: the embedded reference study), calls one public
function, and formats its result. Bad input gives one clear message and exit code 2, no
traceback. Progress is shown with rich; the library itself never prints.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from robustmbs.errors import InputError

__all__ = ["app", "main"]

app = typer.Typer(
    name="robustmbs",
    help="Robust design of multibody systems under uncertainty (Monte Carlo ride comfort).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # help strings are plain text: units such as "[m/s]" would otherwise be taken as rich markup
    # tags and vanish from the help
    rich_markup_mode=None,
)
_err = Console(stderr=True)
_out = Console()

StudyFile = Annotated[Path | None, typer.Argument(help="Study file (TOML); default: the embedded reference study.")]
OutDir = Annotated[Path, typer.Option("--out", "-o", help="Results directory.")]
Seed = Annotated[int | None, typer.Option(help="Seed of the study (overrides the file).")]
Workers = Annotated[int | None, typer.Option(help="Worker processes (process or dask executor).")]
ExecutorOpt = Annotated[str | None, typer.Option("--executor", help="serial | process | dask.")]
Scheduler = Annotated[str | None, typer.Option(help="Address of a dask scheduler (with --executor dask).")]
DesignOpt = Annotated[
    tuple[float, float] | None, typer.Option("--design", "-d", help="Design d3 d5 [N s/m]; default d_init.")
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
    """Robust design of multibody systems under uncertainty (Monte Carlo ride comfort)."""


class _RichProgress:
    """The runner's progress protocol (stage, start, advance, finish) on a rich bar."""

    def __init__(self, progress: Progress):
        self.p = progress
        self.name = "working"
        self.task: Any = None

    def stage(self, name: str) -> None:
        self.name = name.replace("_", " ")

    def start(self, total: int) -> None:
        if self.task is not None:
            self.p.remove_task(self.task)
        self.task = self.p.add_task(self.name, total=total)

    def advance(self, n: int = 1) -> None:
        if self.task is not None:
            self.p.advance(self.task, n)

    def finish(self) -> None:
        pass


def _progress() -> Progress:
    return Progress(TextColumn("[bold]{task.description:<14}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), console=_err, transient=False)


def _fail(err: Exception) -> None:
    _err.print(f"[red]error:[/red] {err}", highlight=False, markup=True, soft_wrap=True)
    raise typer.Exit(code=2)


def _config(study: Path | None, *, seed: int | None = None, samples: int | None = None,
            executor: str | None = None, workers: int | None = None, scheduler: str | None = None,
            full: bool = False) -> Any:
    from robustmbs.study import FULL_BUDGET, load_config

    cfg = load_config(study)
    data = cfg.model_dump()
    if full:
        data["budget"].update(FULL_BUDGET)
    if seed is not None:
        data["seed"] = seed
    if samples is not None:
        for key in ("map_samples", "table_samples"):
            data["budget"][key] = samples
    if executor is not None:
        data["execution"]["executor"] = executor
        if executor != "dask":
            data["execution"]["scheduler"] = None
        if executor == "serial":
            data["execution"]["workers"] = None
    if workers is not None:
        data["execution"]["workers"] = workers
    if scheduler is not None:
        data["execution"]["scheduler"] = scheduler
    from robustmbs.study._config import validate_config

    return validate_config(data, source=str(study) if study else "reference study (with options)")


def _is_case(study: Path | None) -> bool:
    """Whether ``study`` is a case file (design variables, performance components) rather
    than a reference-study file; a file that cannot be read is left to the loaders' errors."""
    if study is None:
        return False
    import tomllib

    from robustmbs.study import is_case_document

    try:
        return is_case_document(tomllib.loads(Path(study).read_bytes().decode("utf-8")))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        return False


def _case(study: Path, *, seed: int | None = None, samples: int | None = None, executor: str | None = None,
          workers: int | None = None, scheduler: str | None = None, full: bool = False) -> Any:
    """The case file with the command line's overrides (validated)."""
    from robustmbs.study import FULL_BUDGET, load_case_config, validate_case_config

    data = load_case_config(study).model_dump()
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
    return validate_case_config(data, source=f"{study} (with options)")


def _study_case(study_file: Path, out: Path, resume: bool, report: bool, **options: Any) -> None:
    """``robustmbs study CASE.toml``: the study of a user's case."""
    from robustmbs.study import run_case
    from robustmbs.study._case_run import table_rows

    try:
        cfg = _case(study_file, **options)
        with _progress() as p:
            res = run_case(cfg, out=out, resume=resume, progress=_RichProgress(p), report=report,
                           base_dir=Path(study_file).resolve().parent)
    except InputError as err:
        _fail(err)
        return
    s = res.summary
    d_opt = ", ".join(f"{n} = {v:.4g}" for n, v in zip(s["design_names"], s["d_opt"], strict=True))
    t = Table(title=f"{s['name']}: d_opt ({d_opt})")
    for col in ("", "initial", "optimal", "initial (time)", "optimal (time)"):
        t.add_column(col)
    for row in table_rows(s):
        t.add_row(*row)
    _out.print(t)
    _out.print(f"results in {out} ({s['timings_s']['total']:.0f} s)")


def _compile_ahead(cfg: Any, progress: _RichProgress) -> None:
    """Compile the study's kernels before it, in parallel, when numba's cache lacks them; say so."""
    from robustmbs._warmup import warm_up

    w = warm_up(cfg, progress=progress)
    if not w.compiled:
        return
    jobs = ", ".join(f"{k} {v:.0f} s" for k, v in w.jobs.items())
    _err.print(f"compiled the numba kernels in {w.seconds:.0f} s ({jobs or 'none'}; first run: later runs "
               "load them from the cache)", highlight=False, markup=False)
    for name, why in w.failed.items():
        _err.print(f"compiling the {name} ahead failed ({why}); the study compiles it as it goes",
                   highlight=False, markup=False)


def _g(x: Any) -> str:
    return f"{float(x):.4g}"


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
                                       "at Table 1 (about 70 s on 2 cores).")] = False,
    report: Annotated[bool, typer.Option(help="Draw the figures and write report.html.")] = True,
    compile_ahead: Annotated[bool, typer.Option(help="On a first run (numba cache empty), compile the kernels "
                                                "first, the time and the frequency path in parallel processes.")]
    = True,
) -> None:
    """Run the whole robust-design study and write OUT (summary.json, study.nc, table1, figures, report)."""
    from robustmbs.study import run_study

    if _is_case(study_file):
        _study_case(study_file, out, resume, report, seed=seed, samples=samples, executor=executor,
                    workers=workers, scheduler=scheduler, full=full)
        return
    try:
        cfg = _config(study_file, seed=seed, samples=samples, executor=executor, workers=workers,
                      scheduler=scheduler, full=full)
        with _progress() as p:
            progress = _RichProgress(p)
            if compile_ahead:
                _compile_ahead(cfg, progress)
            res = run_study(cfg, out=out, resume=resume, progress=progress, report=report)
    except InputError as err:
        _fail(err)
        return
    s = res.summary
    t = Table(title=f"Table 1 (V = {s['V']:.3f} m/s, d_opt = ({s['d_opt'][0]:.0f}, {s['d_opt'][1]:.0f}) N s/m)")
    for col in ("", "initial", "optimal", "initial (time)", "optimal (time)", "paper init", "paper opt"):
        t.add_column(col)
    p_ = s["paper"]
    for label, key, i in (("mean G1", "mean_G", 0), ("mean G2", "mean_G", 1), ("var G1", "var_G", 0),
                          ("var G2", "var_G", 1)):
        t.add_row(label, *(_g(s[c][key][i]) for c in ("init", "opt", "init_time", "opt_time")),
                  _g(p_["init"][key][i]), _g(p_["opt"][key][i]))
    t.add_row("D", *(_g(s[c]["D"]) for c in ("init", "opt", "init_time", "opt_time")), "", "")
    _out.print(t)
    _out.print(f"results in {out} ({s['timings_s']['total']:.0f} s)")


@app.command()
def simulate(
    study_file: StudyFile = None,
    design: DesignOpt = None,
    speed: Speed = None,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Write simulate.nc here.")] = None,
) -> None:
    """One deterministic run of the nominal vehicle: time histories and PSDs at P1/P2, G1, G2."""
    from robustmbs.study import simulate_design

    try:
        cfg = _config(study_file)
        run = simulate_design(cfg, design, speed=speed)
    except InputError as err:
        _fail(err)
        return
    _out.print(f"d = ({run.d[0]:.0f}, {run.d[1]:.0f}) N s/m, V = {run.speed:.3f} m/s, status {run.status}")
    _out.print(f"time path:      G1 = {_g(run.G[0])}  G2 = {_g(run.G[1])} m/s^2")
    _out.print(f"frequency path: G1 = {_g(run.G_frequency[0])}  G2 = {_g(run.G_frequency[1])} m/s^2")
    if out is not None:
        import xarray as xr

        out.mkdir(parents=True, exist_ok=True)
        xr.Dataset(
            {"acc": (("point", "t"), run.acc, {"units": "m/s^2"}), "road": (("wheel", "t"), run.road, {"units": "m"}),
             "psd": (("point", "f"), run.psd, {"units": "(m/s^2)^2/Hz"}), "G": (("point",), run.G, {"units": "m/s^2"})},
            coords={"t": run.t, "f": run.f, "point": ["P1", "P2"], "wheel": ["FL", "FR", "RL", "RR"]},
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
        cfg = _config(study_file, seed=seed, executor=executor, workers=workers)
        res = _propagate(cfg, design, n_samples=samples, solver=solver, speed=speed)  # type: ignore[arg-type]
    except InputError as err:
        _fail(err)
        return
    c = res.cost
    _out.print(f"d = ({res.d[0]:.0f}, {res.d[1]:.0f}) N s/m, V = {res.speed:.3f} m/s, {res.solver} path, "
               f"{c.n} samples ({c.n_failed} failed)")
    for i in range(2):
        _out.print(f"G{i + 1}: mean {_g(c.mean_G.value[i])} [{_g(c.mean_G.ci_low[i])}, {_g(c.mean_G.ci_high[i])}], "
                   f"variance {_g(c.var_G.value[i])} [{_g(c.var_G.ci_low[i])}, {_g(c.var_G.ci_high[i])}]")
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
        cfg = _config(study_file, seed=seed, samples=samples, executor="serial")
        res = optimize_design(cfg, speed=speed)
    except InputError as err:
        _fail(err)
        return
    r = res.design
    _out.print(f"V = {res.speed:.3f} m/s; d_opt = ({r.d_opt[0]:.1f}, {r.d_opt[1]:.1f}) N s/m, "
               f"D = {_g(r.cost.value)} [{_g(r.cost.ci_low)}, {_g(r.cost.ci_high)}]; "
               f"distinguishable from its neighbours: {r.distinguishable}")


@app.command()
def robustness(
    study_file: StudyFile = None,
    speed: Speed = None,
    seed: Seed = None,
) -> None:
    """The optimum and its cost against the uncertainty level."""
    from robustmbs.study import robustness_study

    try:
        cfg = _config(study_file, seed=seed)
        r = robustness_study(cfg, speed=speed)
    except InputError as err:
        _fail(err)
        return
    t = Table(title="robustness to the uncertainty level")
    for col in ("level", "d3 opt", "d5 opt", "D(d_opt)", "D(d_ref)"):
        t.add_column(col)
    for k, lv in enumerate(r.levels):
        t.add_row(f"{lv:g}", f"{r.d_opt[k, 0]:.0f}", f"{r.d_opt[k, 1]:.0f}", _g(r.D_opt[k]), _g(r.D_ref[k]))
    _out.print(t)


@app.command(name="show")
def show(out: Annotated[Path, typer.Argument(help="A results directory.")] = Path("robustmbs-results")) -> None:
    """Print the summary of a results directory."""
    try:
        path = out / "summary.json"
        if not path.is_file():
            raise InputError(f"`out` must be a results directory with summary.json, got {str(out)!r}")
        s = json.loads(path.read_text("utf-8"))
    except InputError as err:
        _fail(err)
        return
    _out.print_json(data={k: s[k] for k in ("V", "d_init", "d_opt", "init", "opt") if k in s})


def main() -> None:
    """Entry point of the ``robustmbs`` script."""
    np.seterr(all="ignore")  # the library reports failures as data, not floating-point warnings
    app()
