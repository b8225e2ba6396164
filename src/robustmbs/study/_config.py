"""The study file: a TOML document validated into a frozen :class:`StudyConfig`.

A study is the paper's application (section 5) as data: the model (the reference vehicle,
with keyword overrides), the probabilistic model of the fixed parameters X^f, the road, the
design problem (initial design, admissible box, target), the solvers, the Monte Carlo budget,
the seed and where the samples run. Every section forbids unknown keys, and every problem of a
file is reported at once, with its place in the file (``design.box.lower[0]``), before
anything runs.
"""

from __future__ import annotations

import fnmatch
import functools
import inspect
import math
import tomllib
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from robustmbs.errors import InputError
from robustmbs.stochastic import MAX_DIRECTION_DISPERSION, max_dispersion

__all__ = [
    "FULL_BUDGET",
    "BudgetConfig",
    "DesignConfig",
    "ElementUncertainty",
    "ExecutionConfig",
    "JointUncertainty",
    "RoadConfig",
    "SolverConfig",
    "StudyConfig",
    "UncertaintyConfig",
    "default_config",
    "load_config",
    "match_names",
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


class ElementUncertainty(_Section):
    """Random stiffness of the force elements whose names match a pattern (section 3 (iii)).

    Each non-zero stiffness of each matched element (the scalar of a spring-damper, each
    axis of a three-axis spring-damper) is an independent Gamma variable of mean its
    nominal value and coefficient of variation ``stiffness_cov``; 0 leaves it nominal.
    """

    stiffness_cov: Cov = 0.0


def _default_joints() -> dict[str, JointUncertainty]:
    return {"suspension_joint_*": JointUncertainty()}


def _default_elements() -> dict[str, ElementUncertainty]:
    return {"suspension_*": ElementUncertainty(), "cushion_*": ElementUncertainty()}


@functools.lru_cache(maxsize=1)
def _vehicle_names() -> tuple[dict[str, bool], dict[str, str], frozenset[str]]:
    """Joints of the reference vehicle (name: has an axis), its force elements (name: kind)
    and its tyres; the names do not depend on the keyword overrides."""
    from robustmbs.models import reference_vehicle

    veh = reference_vehicle()
    joints = {j.name: hasattr(j, "axis") for j in veh.model.joints}
    elements = {f.name: f.kind for f in veh.model.forces}
    return joints, elements, frozenset(veh.tyres)


def match_names(patterns: Iterable[str], names: Iterable[str]) -> dict[str, list[str]]:
    """The names (in their order) that each shell-style pattern matches (``fnmatch``, case-sensitive).

    Examples
    --------
    >>> match_names(["suspension_joint_f*"], ["suspension_joint_fl", "suspension_joint_rl"])
    {'suspension_joint_f*': ['suspension_joint_fl']}
    """
    names = list(names)
    return {p: [n for n in names if fnmatch.fnmatchcase(n, p)] for p in patterns}


def _matches_a_joint(pattern: str) -> str:
    names = list(_vehicle_names()[0])
    if not match_names([pattern], names)[pattern]:
        raise ValueError(f"pattern {pattern!r} matches no joint of the model; joints: {names}")
    return pattern


def _matches_an_element(pattern: str) -> str:
    names = list(_vehicle_names()[1])
    if not match_names([pattern], names)[pattern]:
        raise ValueError(f"pattern {pattern!r} matches no force element of the model; elements: {names}")
    return pattern


# Patterns are checked as the tables' keys, so that an unknown name is listed with the
# tables' other problems (a check of the whole table runs only once its values are valid).
JointPattern = Annotated[str, AfterValidator(_matches_a_joint)]
ElementPattern = Annotated[str, AfterValidator(_matches_an_element)]


def _group_problems(what: str, groups: Mapping[str, Any], names: Iterable[str],
                    ) -> tuple[list[str], dict[str, list[str]]]:
    names = list(names)
    matched = match_names(groups, names)
    problems, owner = [], {}
    for pattern, hits in matched.items():
        for n in hits:
            if n in owner:
                problems.append(f"{what} {n!r} is matched by both {owner[n]!r} and {pattern!r}")
            owner.setdefault(n, pattern)
    return problems, matched


class UncertaintyConfig(_Section):
    """Hyperparameters of X^f (REFERENCE_VEHICLE.md, "Uncertain fixed parameters").

    Every coefficient of variation, half-width and dispersion is multiplied by ``level``
    (0: the deterministic model, 1: the reference probabilistic model).

    ``joints`` and ``elements`` map shell-style patterns of joint / force-element names
    (``"suspension_joint_*"``) to :class:`JointUncertainty` / :class:`ElementUncertainty`:
    the uncertain joints and internal forces of the paper's section 3 (ii), (iii). A pattern
    must match at least one name, and no name two patterns.
    """

    level: NonNegativeFloat = 1.0
    body_mass_cov: Cov = 0.10
    seat_mass_cov: Cov = 0.15
    body_com_halfwidth: Vec3 = (0.05, 0.05, 0.02)
    seat_com_halfwidth: Vec3 = (0.03, 0.03, 0.03)
    body_inertia_dispersion: InertiaDispersion = 0.10
    seat_inertia_dispersion: InertiaDispersion = 0.10
    tyre_stiffness_cov: Cov = 0.10
    tyre_damping_cov: Cov = 0.10
    joints: dict[JointPattern, JointUncertainty] = Field(default_factory=_default_joints)
    elements: dict[ElementPattern, ElementUncertainty] = Field(default_factory=_default_elements)

    @field_validator("joints")
    @classmethod
    def _joint_names(cls, v: dict[str, JointUncertainty]) -> dict[str, JointUncertainty]:
        joints, _, _ = _vehicle_names()
        problems, matched = _group_problems("joint", v, joints)
        for pattern, group in v.items():
            no_axis = [n for n in matched[pattern] if not joints[n]]
            if group.axis_dispersion > 0 and no_axis:
                problems.append(f"{pattern!r}: `axis_dispersion` = {group.axis_dispersion:g} rad, but "
                                f"joints {no_axis} have no axis (spherical or fixed)")
        if problems:
            raise ValueError("; ".join(problems))
        return v

    @field_validator("elements")
    @classmethod
    def _element_names(cls, v: dict[str, ElementUncertainty]) -> dict[str, ElementUncertainty]:
        _, elements, tyres = _vehicle_names()
        problems, matched = _group_problems("element", v, elements)
        for pattern, group in v.items():
            if group.stiffness_cov == 0:
                continue
            wrong = [n for n in matched[pattern]
                     if elements[n] not in ("spring_damper", "cartesian_spring_damper")]
            if wrong:
                problems.append(f"{pattern!r}: `stiffness_cov` applies to spring-dampers and three-axis "
                                f"spring-dampers, not to {wrong}")
            tyre = [n for n in matched[pattern] if n in tyres]
            if tyre:
                problems.append(f"{pattern!r} matches the tyres {tyre}, whose vertical stiffness is "
                                "`tyre_stiffness_cov`; match the other elements only")
        if problems:
            raise ValueError("; ".join(problems))
        return v


class RoadConfig(_Section):
    """The ISO 8608 road, the speed and the time records of the paper's method."""

    road_class: Literal["A", "B", "C", "D", "E", "F", "G", "H"] = "D"
    #: spatial frequency band of the road PSD [cycle/m]; default the ISO 8608 band, which at
    #: 6 m/s ends at 17 Hz (the seats' response above it is filtered by the tyres)
    spatial_band: Pair = (0.011, 2.83)
    speed: PositiveFloat | Literal["calibrate"] = "calibrate"
    calibration_target: PositiveFloat = 0.82
    calibration_bracket: Pair = (2.0, 20.0)
    duration: PositiveFloat = 100.0
    dt: PositiveFloat = 1.0 / 512.0
    transient: NonNegativeFloat = 5.0
    fade_in: NonNegativeFloat = 1.0

    @model_validator(mode="after")
    def _consistent(self) -> RoadConfig:
        lo, hi = self.calibration_bracket
        if lo >= hi:
            raise ValueError(f"`calibration_bracket` must have low < high m/s, got ({lo}, {hi})")
        n_lo, n_hi = self.spatial_band
        if not 0.0 < n_lo < n_hi:
            raise ValueError(f"`spatial_band` must satisfy 0 < n_min < n_max cycle/m, got ({n_lo}, {n_hi})")
        if self.transient + 1.0 > self.duration:
            raise ValueError(
                f"`transient` ({self.transient} s) must leave at least 1 s of the `duration` "
                f"({self.duration} s) for the PSD estimate"
            )
        if self.fade_in > self.transient:
            raise ValueError(
                f"`fade_in` ({self.fade_in} s) must lie inside the `transient` ({self.transient} s) "
                "that the PSD estimate discards"
            )
        return self


class BoxConfig(_Section):
    """The admissible box C_d, [N s/m]."""

    lower: Pair = (200.0, 100.0)
    upper: Pair = (4000.0, 2000.0)

    @model_validator(mode="after")
    def _nonempty(self) -> BoxConfig:
        bad = [
            f"lower[{i}] = {a:g} must be < upper[{i}] = {b:g} ({'empty' if a == b else 'inverted'} interval)"
            for i, (a, b) in enumerate(zip(self.lower, self.upper, strict=True))
            if a >= b
        ]
        if bad:
            raise ValueError("; ".join(bad))
        return self


class DesignConfig(_Section):
    """The design problem: d = (d3, d5) [N s/m], its box, the target g* [m/s^2]."""

    d_init: Pair = (2217.0, 318.0)
    box: BoxConfig = BoxConfig()
    target: tuple[NonNegativeFloat, NonNegativeFloat] = (0.0, 0.0)
    method: Literal["Nelder-Mead", "Powell", "L-BFGS-B", "nested"] = "nested"
    #: the optimiser's tolerance on d, whichever the method, a fraction of each box width (optimize's
    #: ``xtol``): 1e-3 of the box is 3.8 and 1.9 N s/m, 50 times below the +/-5 % neighbours at
    #: which the Monte Carlo still tells the optimum apart
    xtol: Annotated[float, Field(gt=0.0, lt=0.1)] = 1e-3

    @model_validator(mode="after")
    def _inside(self) -> DesignConfig:
        out = [
            f"d_init[{i}] = {d:g} must lie in the box [{lo:g}, {hi:g}]"
            for i, (d, lo, hi) in enumerate(zip(self.d_init, self.box.lower, self.box.upper, strict=True))
            if lo < hi and not lo <= d <= hi
        ]
        if out:
            raise ValueError("; ".join(out))
        return self


class SolverConfig(_Section):
    """Solvers: the frequency path for the map and the optimisation, the time path to verify."""

    design: Literal["frequency"] = "frequency"
    n_frequencies: Annotated[int, Field(ge=50, le=20000)] = 400
    time_method: str = "auto"
    band: Pair = (0.5, 80.0)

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

    @field_validator("robustness_levels")
    @classmethod
    def _levels(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if not v:
            raise ValueError("must hold at least one level")
        if len(set(v)) != len(v):
            raise ValueError(f"must be distinct, got {list(v)}")
        return v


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
}


class ExecutionConfig(_Section):
    """Where the Monte Carlo blocks run."""

    executor: Literal["serial", "process", "dask"] = "process"
    workers: Annotated[int, Field(ge=1)] | None = None
    scheduler: str | None = None

    @model_validator(mode="after")
    def _consistent(self) -> ExecutionConfig:
        if self.scheduler is not None and self.executor != "dask":
            raise ValueError(f"`scheduler` is used only with executor = 'dask', got {self.executor!r}")
        if self.workers is not None and self.executor == "serial":
            raise ValueError("`workers` must not be set with executor = 'serial'")
        return self


def _vehicle_keywords() -> dict[str, inspect.Parameter]:
    from robustmbs.models import reference_vehicle

    params = inspect.signature(reference_vehicle).parameters
    # The dampers are the design: they come from [design], never from [model].
    return {k: p for k, p in params.items() if k not in ("d3", "d5")}


class StudyConfig(_Section):
    """A whole study. Build with :func:`load_config` or :func:`default_config`.

    Examples
    --------
    >>> cfg = StudyConfig(seed=3, design={"d_init": (1000.0, 500.0)})
    >>> cfg.design.d_init, cfg.road.road_class, cfg.budget.map_grid
    ((1000.0, 500.0), 'D', 9)
    """

    name: str = "reference ride-comfort study"
    seed: Annotated[int, Field(ge=0)] = 20140601
    model: dict[str, float | tuple[float, ...]] = Field(default_factory=dict)
    uncertainty: UncertaintyConfig = UncertaintyConfig()
    road: RoadConfig = RoadConfig()
    design: DesignConfig = DesignConfig()
    solver: SolverConfig = SolverConfig()
    budget: BudgetConfig = BudgetConfig()
    execution: ExecutionConfig = ExecutionConfig()

    @model_validator(mode="after")
    def _admissible_at_every_level(self) -> StudyConfig:
        # Each level replaces `uncertainty.level` for one stage and multiplies every
        # dispersion; a product out of range would fail only when that stage runs, after
        # the stages before it (the robustness stage, at the highest level, comes last).
        u = self.uncertainty
        levels = {"uncertainty.level": u.level}
        levels.update({f"budget.robustness_levels[{i}]": x for i, x in enumerate(self.budget.robustness_levels)})
        bounds = {
            "body_mass_cov": (1.0, "a Gamma law's coefficient of variation"),
            "seat_mass_cov": (1.0, "a Gamma law's coefficient of variation"),
            "tyre_stiffness_cov": (1.0, "a Gamma law's coefficient of variation"),
            "tyre_damping_cov": (1.0, "a Gamma law's coefficient of variation"),
            "body_inertia_dispersion": (_INERTIA_DISPERSION_MAX, "the SG+ dispersion of a 3x3 inertia tensor"),
            "seat_inertia_dispersion": (_INERTIA_DISPERSION_MAX, "the SG+ dispersion of a 3x3 inertia tensor"),
        }
        values = {key: (getattr(u, key), bound, False, what) for key, (bound, what) in bounds.items()}
        for pattern, g in u.joints.items():
            values[f"joints.{pattern}.axis_dispersion"] = (
                g.axis_dispersion, MAX_DIRECTION_DISPERSION, True, "a RandomDirection's dispersion, rad")
        for pattern, e in u.elements.items():
            values[f"elements.{pattern}.stiffness_cov"] = (e.stiffness_cov, 1.0, False,
                                                           "a Gamma law's coefficient of variation")
        bad = [
            f"`{where}` = {level:g} scales `uncertainty.{key}` = {x:g} to "
            f"{level * x:g}, which must be {'<=' if closed else '<'} {bound:.6g} ({what}); lower "
            f"the level or the hyperparameter"
            for where, level in levels.items()
            for key, (x, bound, closed, what) in values.items()
            if (level * x > bound if closed else level * x >= bound)
        ]
        if bad:
            raise ValueError("; ".join(bad))
        return self

    @field_validator("model")
    @classmethod
    def _model_keys(cls, v: dict[str, Any]) -> dict[str, Any]:
        known = _vehicle_keywords()
        problems = []
        for key, value in v.items():
            if key not in known:
                problems.append(f"unknown key {key!r}; expected one of {sorted(known)}")
                continue
            default = known[key].default
            vals = value if isinstance(value, tuple) else (value,)
            n_expected = len(default) if isinstance(default, tuple) else 1
            if len(vals) != n_expected:
                problems.append(f"{key!r} must have {n_expected} value(s), got {len(vals)}")
            elif not all(math.isfinite(x) for x in vals):
                problems.append(f"{key!r} must be finite, got {value!r}")
            elif key != "gravity" and not key.endswith(("_x", "_z", "_y")) and any(x < 0 for x in vals):
                problems.append(f"{key!r} must be >= 0, got {value!r}")
        if problems:
            raise ValueError("; ".join(problems))
        return v

    def with_budget(self, **changes: Any) -> StudyConfig:
        """A copy with budget entries changed (validated)."""
        data = self.model_dump()
        data["budget"].update(changes)
        return validate_config(data)

    def with_changes(self, section: str, **changes: Any) -> StudyConfig:
        """A copy with entries of one section changed (validated); ``section=""``: top level."""
        data = self.model_dump()
        (data[section] if section else data).update(changes)
        return validate_config(data)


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


def validate_config(data: dict[str, Any], *, source: str = "study") -> StudyConfig:
    """Validate a study given as a dict (the TOML document's tables); one InputError for all problems."""
    try:
        return StudyConfig.model_validate(data)
    except ValidationError as err:
        raise InputError(_problems(err, source)) from None


def load_config(path: str | Path | None = None, **overrides: Any) -> StudyConfig:
    """Read and validate a study file (TOML); None gives the embedded reference study.

    Parameters
    ----------
    path : str or pathlib.Path, optional
        The study file. Default: ``robustmbs/study/reference_study.toml``.
    **overrides
        Top-level entries replacing the file's (e.g. ``seed=3``).

    Returns
    -------
    StudyConfig

    Raises
    ------
    InputError
        One error listing every problem, each with its place in the file (``design.box.lower[0]``).

    Examples
    --------
    >>> cfg = load_config()
    >>> cfg.design.d_init, cfg.road.speed
    ((2217.0, 318.0), 'calibrate')
    """
    if path is None:
        text = resources.files("robustmbs.study").joinpath("reference_study.toml").read_text("utf-8")
        source = "reference_study.toml (embedded)"
    else:
        p = Path(path)
        if not p.is_file():
            raise InputError(f"`path` must be an existing study file (TOML), got {str(p)!r}")
        text = p.read_text("utf-8")
        source = str(p)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{source}: not valid TOML: {err}") from None
    data.update(overrides)
    return validate_config(data, source=source)


def default_config() -> StudyConfig:
    """The embedded reference study (the paper's application with the reference vehicle)."""
    return load_config(None)
