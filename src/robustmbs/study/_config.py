"""The sections and value types that every study (case) file shares: the solvers, the Monte Carlo
budget, where the samples run, random joint geometry, and the paper-scale budget; and how a
pydantic validation error becomes one InputError that lists every problem with its place in
the file. The case file itself is :mod:`robustmbs.study._case_config`.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from robustmbs.stochastic import MAX_DIRECTION_DISPERSION, max_dispersion

__all__ = [
    "FULL_BUDGET",
    "BudgetConfig",
    "ExecutionConfig",
    "JointUncertainty",
    "SolverConfig",
]

PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Cov = Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)]
#: Bound (excluded) of the SG+ dispersion of a 3x3 inertia tensor, sqrt(4/8) (Soize 2000).
_INERTIA_DISPERSION_MAX = max_dispersion(3)
InertiaDispersion = Annotated[float, Field(ge=0, lt=_INERTIA_DISPERSION_MAX, allow_inf_nan=False)]
Vec3 = tuple[NonNegativeFloat, NonNegativeFloat, NonNegativeFloat]
Pair = tuple[PositiveFloat, PositiveFloat]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


DirectionDispersion = Annotated[float, Field(ge=0, le=MAX_DIRECTION_DISPERSION, allow_inf_nan=False)]


class JointUncertainty(_Section):
    """Random geometry of the joints whose names match a pattern (paper, section 3 (ii)).

    Each matched joint gets its own, independent laws: the axis a
    :class:`~robustmbs.stochastic.RandomDirection` about its nominal axis of standard
    deviation ``axis_dispersion`` [rad] per plane through the axis (revolute, prismatic and
    driving joints), the point a :class:`~robustmbs.stochastic.RandomPoint` uniform in the
    box of half-widths ``point_halfwidth`` [m] about its nominal point. 0 leaves it nominal
    (and adds no germs).
    """

    axis_dispersion: DirectionDispersion = 0.0
    point_halfwidth: Vec3 = (0.0, 0.0, 0.0)

    @field_validator("point_halfwidth", mode="before")
    @classmethod
    def _broadcast(cls, v: Any) -> Any:
        # one number: the same half-width along x, y and z
        if isinstance(v, int | float) and not isinstance(v, bool):
            if not v >= 0:
                raise ValueError("must be >= 0 m (a number or [hx, hy, hz])")
            return (v, v, v)
        return v


class SolverConfig(_Section):
    """Solvers: the frequency path for the map and the optimisation, the time path to verify.

    ``refine`` (0 to 6, default 0: off) lets the time path run a sample whose integration
    failed at the record's step (the integrator's guards: the step outside RK4's stability
    region or too coarse for its accuracy, a diverged response) again with the step halved, up
    to ``refine`` times, on the same excitation record and output grid; the sample's message
    and ``summary.json["budget"]["time_refinement"]`` say which step it took. A sample still
    failing at the last step fails as without refinement.
    """

    design: Literal["frequency"] = "frequency"
    n_frequencies: Annotated[int, Field(ge=50, le=20000)] = 400
    time_method: str = "auto"
    band: Pair = (0.5, 80.0)
    #: most halvings of the time path's step for a sample whose integration failed (each one
    #: doubles that sample's cost: 6 is 64 times the steps)
    refine: Annotated[int, Field(ge=0, le=6)] = 0

    @field_validator("time_method")
    @classmethod
    def _method(cls, v: str) -> str:
        from robustmbs.multibody import METHODS

        if v != "auto" and v not in METHODS:
            raise ValueError(f"must be 'auto' or one of {list(METHODS)}, got {v!r}")
        return v


class BudgetConfig(_Section):
    """How many samples and designs each stage spends (default: under a minute on 2 cores).

    ``time_duration`` and ``time_dt`` shorten the time records of the verification runs
    below the road's ``duration``/``dt`` (None: the road's); ``--full`` uses the road's.
    """

    map_grid: Annotated[int, Field(ge=2, le=101)] = 9
    map_samples: Annotated[int, Field(ge=2)] = 100
    table_samples: Annotated[int, Field(ge=2)] = 200
    time_samples: Annotated[int, Field(ge=2)] = 16
    time_duration: PositiveFloat | None = None
    time_dt: PositiveFloat | None = None
    time_transient: NonNegativeFloat | None = None
    robustness_levels: tuple[NonNegativeFloat, ...] = (0.0, 0.5, 1.0, 1.5, 2.0)
    robustness_grid: Annotated[int, Field(ge=2, le=51)] = 4
    robustness_samples: Annotated[int, Field(ge=2)] = 32
    maxfev: Annotated[int, Field(ge=5)] = 60
    robustness_maxfev: Annotated[int, Field(ge=5)] = 30
    block_size: Annotated[int, Field(ge=1)] = 32
    #: rows N of the Sobol pick-freeze design at d_opt (N (2 + n_groups) linearisations; 0: no
    #: sensitivity stage)
    sensitivity_samples: Annotated[int, Field(ge=0)] = 64
    #: where the statistics table's frequency-path samples come from: "mc" (independent
    #: samples), or ``replicates`` independent Latin hypercubes ("lhs") / scrambles of Sobol'
    #: ("sobol") of ``table_samples / replicates`` points each, whose intervals come from the
    #: spread of the replicates (robustmbs.stochastic.replicate_mean)
    sampler: Literal["mc", "lhs", "sobol"] = "mc"
    #: independent replicates of an "lhs" or "sobol" design (>= 3: the variances' jackknife
    #: interval needs the estimate on two replicates less one); not set for "mc"
    replicates: Annotated[int, Field(ge=1)] | None = None

    @field_validator("robustness_levels")
    @classmethod
    def _levels(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if not v:
            raise ValueError("must hold at least one level")
        if len(set(v)) != len(v):
            raise ValueError(f"must be distinct, got {list(v)}")
        return v

    @model_validator(mode="after")
    def _sampler(self) -> BudgetConfig:
        r, n = self.replicates, self.table_samples
        if self.sampler == "mc":
            if r is not None:
                raise ValueError(f"`budget.replicates` = {r} applies to sampler 'lhs' or 'sobol' only (Monte "
                                 "Carlo samples are independent: their intervals need no replicates); remove it "
                                 "or set `budget.sampler`")
            return self
        if r is None or r < 3:
            raise ValueError(f"`budget.replicates` must be an integer >= 3 with `budget.sampler` = "
                             f"{self.sampler!r} (the intervals come from the replicates' spread), got {r!r}")
        if n % r:
            raise ValueError(f"`budget.table_samples` = {n} must be a multiple of `budget.replicates` = {r} "
                             f"(each replicate is a design of table_samples / replicates points); nearest: "
                             f"{n - n % r} or {n - n % r + r}")
        m = n // r
        if self.sampler == "sobol" and m & (m - 1):
            lo = 1 << (m.bit_length() - 1)
            raise ValueError(f"`budget.table_samples` / `budget.replicates` = {n} / {r} = {m} points per Sobol' "
                             f"replicate must be a power of two (its balance holds for such sizes only): "
                             f"table_samples = {lo * r} or {2 * lo * r}")
        if m < 2:
            raise ValueError(f"`budget.table_samples` / `budget.replicates` = {m} must be >= 2 points per replicate")
        return self


#: The paper-scale budget (``robustmbs study --full``): a 21 x 21 map with 500 samples per
#: design, 2000 samples at Table 1, the time-domain verification (the paper's method: 100 s
#: records at 1/512 s) on 16 samples at both designs, which it compares with the frequency
#: path sample by sample (it is the costliest stage: ~0.8 s of wall time per 100 s record on
#: 2 cores; a study file may ask for more).
FULL_BUDGET: dict[str, Any] = {
    "map_grid": 21,
    "map_samples": 500,
    "table_samples": 2000,
    "time_samples": 16,
    "time_duration": None,
    "time_dt": None,
    "time_transient": None,
    "robustness_grid": 9,
    "robustness_samples": 200,
    "maxfev": 200,
    "robustness_maxfev": 100,
    "block_size": 50,
    "sensitivity_samples": 256,
}


class ExecutionConfig(_Section):
    """Where the Monte Carlo blocks run."""

    executor: Literal["serial", "process", "dask"] = "process"
    workers: Annotated[int, Field(ge=1)] | None = None
    scheduler: str | None = None
    #: seconds a Dask cluster may have no live worker, with blocks pending, before the run stops
    #: with a message (the finished blocks kept: start workers and resume); None: the
    #: executor's default (robustmbs.stochastic.DaskExecutor, 120 s). Used by executor = 'dask'
    #: only (the others have no workers to lose), so that a command line's --executor may
    #: change the executor of a file that sets it.
    no_worker_timeout: PositiveFloat | None = None

    @model_validator(mode="after")
    def _consistent(self) -> ExecutionConfig:
        if self.scheduler is not None and self.executor != "dask":
            raise ValueError(f"`scheduler` is used only with executor = 'dask', got {self.executor!r}")
        if self.workers is not None and self.executor == "serial":
            raise ValueError("`workers` must not be set with executor = 'serial'")
        return self


def _loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif isinstance(part, str) and part.startswith(("function-", "tagged-union")):
            continue  # pydantic's internal validator names, not places in the file
        elif part in ("float", "int", "str", "literal['calibrate']", "constrained-float", "none", "[key]"):
            continue  # the branch of a union that was tried
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _problems(err: ValidationError, source: str) -> list[str]:
    seen: dict[str, None] = {}
    for e in err.errors(include_url=False):
        msg = str(e["msg"]).removeprefix("Value error, ")
        value = e.get("input")
        shown = "" if e["type"] in ("missing", "extra_forbidden") or isinstance(value, dict) else f", got {value!r}"
        if e["type"] == "extra_forbidden":
            msg = "unknown key (not a setting of this section)"
        seen[f"{source}: `{_loc(tuple(e['loc']))}`: {msg}{shown}"] = None
    return list(seen)
