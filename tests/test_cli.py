"""The command line: each command on a tiny study, and bad input as one message with exit code 2."""

from __future__ import annotations

import re
from importlib.metadata import version
from pathlib import Path

import pytest
import typer
import xarray as xr
from typer.testing import CliRunner

from robustmbs.cli import app


def _tiny() -> str:
    """The embedded reference study at a given speed, with short records and a tiny budget."""
    from importlib import resources

    text = resources.files("robustmbs.study").joinpath("reference_study.toml").read_text("utf-8")
    text = text.replace("seed = 20140601", "seed = 3").replace('speed = "calibrate"', "speed = 6.0")
    text = text.replace("transient = 5.0", "transient = 1.0").replace("fade_in = 1.0", "fade_in = 0.5")
    text = text[: text.index("[excitation.calibration]")] + text[text.index("[time]"):]
    return text[: text.index("[budget]")] + """[budget]
map_grid = 2
map_samples = 3
table_samples = 3
time_samples = 2
time_duration = 4.0
time_dt = 0.00390625
time_transient = 1.0
robustness_levels = [0.0, 1.0]
robustness_grid = 2
robustness_samples = 2
maxfev = 5
robustness_maxfev = 5
sensitivity_samples = 0

[execution]
executor = "serial"
"""


TINY = _tiny()

runner = CliRunner()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("cli") / "tiny.toml"
    p.write_text(TINY, "utf-8")
    return p


def test_help_lists_the_commands():
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    for cmd in ("study", "simulate", "propagate", "optimize", "robustness"):
        assert cmd in res.output


def test_version_is_the_installed_metadata():
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"robustmbs {version('robustmbs')}"


def _flat(text: str) -> str:
    """Whitespace runs to one space: the help is wrapped to the terminal's width."""
    return re.sub(r"\s+", " ", text).strip()


def _commands() -> list[tuple[list[str], object]]:
    root = typer.main.get_command(app)
    # typer vendors its own click: the group is recognised by its commands, not by click's class
    return [([], root)] + [([name], cmd) for name, cmd in sorted(root.commands.items())]


_COMMANDS = _commands()


@pytest.mark.parametrize(("path", "command"), _COMMANDS, ids=[" ".join(p) or "robustmbs" for p, _ in _COMMANDS])
def test_help_shows_every_help_string_whole(path, command):
    # every option's and argument's help, and the command's own text, appear verbatim (units in
    # brackets such as "[m/s]" were once swallowed as rich markup: "Speed ; default...")
    res = runner.invoke(app, [*path, "--help"], terminal_width=100)
    assert res.exit_code == 0, res.output
    shown = _flat(res.output)
    texts = [p.help for p in command.params if getattr(p, "help", None)]
    assert texts, f"{path}: no help strings found to check"
    if command.help:
        texts.append(command.help.split("\n\n")[0])
    for text in texts:
        assert _flat(text) in shown, f"`robustmbs {' '.join(path)} --help` lost text of {text!r}"
    # the docstrings' reST markup is not the terminal's: no ``literal`` or :func: role shown as is
    assert "``" not in shown and not re.search(r":(?:func|class|mod|meth|data):", shown), shown


def test_simulate_writes_histories_and_psds(tiny, tmp_path):
    res = runner.invoke(app, ["simulate", str(tiny), "--design", "665,669", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "G1: time path" in res.output and "frequency path" in res.output and "d: d3 = 665, d5 = 669" in res.output
    with xr.open_dataset(tmp_path / "simulate.nc", engine="h5netcdf") as ds:
        assert ds["y"].dims == ("g", "t") and ds.sizes["t"] == 1025 and ds["G"].shape == (2,)
        assert list(ds["g"].values) == ["G1", "G2"] and ds["inputs"].shape == (4, 1025)


def test_propagate_reports_mean_variance_and_cost(tiny):
    res = runner.invoke(app, ["propagate", str(tiny), "--samples", "3"])
    assert res.exit_code == 0, res.output
    assert "G1 [m/s^2]: mean" in res.output and "D = " in res.output and "bias^2" in res.output


def test_optimize_and_robustness(tiny):
    res = runner.invoke(app, ["optimize", str(tiny)])
    assert res.exit_code == 0, res.output
    assert "d_opt: d3 = " in res.output
    res = runner.invoke(app, ["robustness", str(tiny)])
    assert res.exit_code == 0, res.output
    assert "robustness to the uncertainty level" in res.output


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["study", "missing.toml"], "`path` must be an existing case file"),
        (["study", "--executor", "threads"], "`execution.executor`"),
        (["propagate", "--design", "5000,300"], "`d`"),
        (["propagate", "--design", "5000,a"], "`--design` must be numbers"),
        (["propagate", "--design", "500"], "`d`"),
        (["propagate", "--solver", "exact"], "`solver` must be 'frequency' or 'nonlinear'"),
    ],
)
def test_bad_input_is_one_message_and_exit_code_2(args, expected, tiny):
    args = [a if a != "TINY" else str(tiny) for a in args]
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert expected in res.output
    assert "Traceback" not in res.output


def test_bad_study_file_lists_every_problem(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[[design.variables]]\nname = 'c'\ninit = -1.0\nlower = 0.0\nupper = 1.0\ncolour = 1\n"
                 "targets = [{ element = 'x', quantity = 'damping' }]\n[[performance]]\nname = 'g'\nbody = 'b'\n"
                 "[budget]\nmap_grid = 1\n", "utf-8")
    res = runner.invoke(app, ["study", str(p), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2
    for place in ("design.variables[0]", "design.variables[0].colour", "budget.map_grid"):
        assert place in res.output
    assert not (tmp_path / "out").exists()  # refused before anything runs


def test_an_unreachable_dask_scheduler_is_one_message(tiny, tmp_path):
    # an address no scheduler can answer fails at once; a closed port takes the 10 s connect
    # timeout, tested where the executor is (tests/stochastic/test_executors.py, 2 s timeout)
    res = runner.invoke(app, ["study", str(tiny), "--out", str(tmp_path / "out"), "--executor", "dask",
                              "--scheduler", "no-such-scheme://x:1", "--no-compile-ahead"])
    assert res.exit_code == 2, res.output
    assert "could not be reached" in res.output and "Traceback" not in res.output


def test_the_bar_says_compiling_while_numba_compiles():
    # a function numba has never seen compiles (a cache miss fires numba's compile event);
    # its second call is a dispatch, no event: the bar says "(compiling)" during the first
    # only, the watch counts one function and some time
    import numba

    from robustmbs.cli import _CompileWatch, _RichProgress

    class Bar:
        def __init__(self):
            self.seen = []

        def add_task(self, description, total):
            return 0

        def update(self, task, description):
            self.seen.append(description)

    bar = Bar()
    progress = _RichProgress(bar)
    progress.stage("time_domain")
    progress.start(4)

    @numba.njit
    def fresh(x):
        return x * 2.0 + 1.0

    watch = _CompileWatch(progress)
    with watch.watching():
        assert fresh(1.0) == 3.0
        assert fresh(2.0) == 5.0
    assert bar.seen == ["time domain (compiling)", "time domain"]
    assert len(watch.names) == 1 and next(iter(watch.names)).endswith("fresh")
    assert watch.seconds > 0.0


def test_the_bar_waits_for_the_compile_ahead_before_each_stage_but_not_before_its_own_line(monkeypatch):
    # the compile-ahead's wait is the progress object's before_stage: called with each stage's
    # name (it waits there for the kernels that stage uses), not for its own "compiling" line
    from rich.progress import Progress

    from robustmbs import _warmup
    from robustmbs.cli import _compile_ahead, _RichProgress

    seen: list[str] = []
    bar = _RichProgress(Progress(disable=True))
    bar.before_stage = seen.append
    for name in ("calibration", "compiling", "time_domain"):
        bar.stage(name)
    assert seen == ["calibration", "time_domain"] and bar.name == "time domain"

    # a warm cache: nothing starts and no stage waits
    bar = _RichProgress(Progress(disable=True))
    monkeypatch.setattr(_warmup, "kernels_cached", lambda job: True)
    ahead = _compile_ahead(None, bar)
    assert not ahead.compiled and bar.before_stage is None and ahead.pending() == ()


def test_design_values_read_without_an_exponent():
    # The machine-mount example's Table 1 was titled "d_opt (mount_stiffness = 1e+05, ...)" above
    # "mount_stiffness = 100000 N/m is at its lower bound": four significant digits, no exponent
    # from 1e4 to 1e9, the usual short form elsewhere
    from robustmbs.cli import _d, _dv

    assert _d(["k", "c"], [1e5, 667.71]) == "k = 100000, c = 667.7"
    assert [_dv(x) for x in (22345.6, -15000.0, 532.23, 5.0, 0.001234, 2.5e9, 9999.7)] == \
        ["22350", "-15000", "532.2", "5", "0.001234", "2.5e+09", "10000"]
