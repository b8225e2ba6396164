"""The case file: a robust-design case for any model, as a TOML document validated into a
frozen :class:`CaseConfig`.

A case is the paper's method (sections 2-4) as data: ``X = (X^d, X^f)``, the design
``d = E{X^d}`` in an admissible set ``C_d``, a performance ``G_d = g(U_d)`` and a target
``g*``, and the robust cost ``D(d) = E||G_d - g*||^2`` to minimise. This module checks the
file's shape and values (every problem at once, with its place in the file); the names it
refers to (bodies, elements, joints, inputs) are checked against the model when the case is
built (:func:`robustmbs.study.build_case`), which needs the model.

Sections
--------
``[model]``
    ``factory``: a built-in (``"reference_vehicle"``, ``"quarter_car"``) or
    ``"package.module:function"`` (a module on the path or next to the case file), and its
    keyword ``arguments``; or ``file``: a model file (TOML, ``docs/tutorials/model-files.md``)
    relative to the case file's folder, ``arguments`` overriding its ``[parameters]``.
``[uncertainty]``
    ``level`` and tables keyed by shell-style name patterns: ``bodies`` (maximum-entropy
    random rigid body: ``mass_cov``, ``com_halfwidth``, ``inertia_dispersion``),
    ``elements`` (Gamma ``stiffness_cov`` / ``damping_cov`` on chosen ``components``),
    ``joints`` (random axes and points).
``[excitation]``
    ``kind = "iso8608"`` (a road on named ``tracks`` of inputs, delays from the geometry and
    the speed) or ``kind = "psd"`` (independent stationary Gaussian inputs of tabulated PSD).
``[time]``
    The records of the time path (the paper's method): duration, step, transient, fade-in.
``[[design.variables]]``
    Any number of named design variables, each with bounds, initial value, dispersion of
    ``X^d`` about its mean and the model parameters it sets (``targets``).
``[[performance]]``
    The components of g, each an output functional with a target and a weight.
``[solver]``, ``[budget]``, ``[execution]``
    As in the reference study file.
"""

from __future__ import annotations

import itertools
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from robustmbs.comfort import WEIGHTING_PARAMETERS
from robustmbs.errors import InputError
from robustmbs.stochastic import MAX_DIRECTION_DISPERSION, max_dispersion
from robustmbs.study._config import (
    _INERTIA_DISPERSION_MAX,
    BudgetConfig,
    Cov,
    ExecutionConfig,
    InertiaDispersion,
    JointUncertainty,
    NonNegativeFloat,
    Pair,
    PositiveFloat,
    SolverConfig,
    Vec3,
    _problems,
)

__all__ = [
    "BodyLaw",
    "CaseConfig",
    "DesignVariableConfig",
    "ElementLaw",
    "ExcitationConfig",
    "PerformanceConfig",
    "StudyConfig",
    "TargetConfig",
    "default_config",
    "is_case_document",
    "load_config",
    "validate_config",
]

#: The built-in model factories a case may name without a module.
BUILTIN_FACTORIES = {
    "reference_vehicle": "robustmbs.models:reference_vehicle",
    "quarter_car": "robustmbs.models:quarter_car",
}


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ModelConfig(_Section):
    """The model: a factory and its keyword arguments, or a model file (TOML, path relative
    to the case file's folder) and the parameters of its ``[parameters]`` table that
    ``arguments`` override. Neither given: the reference vehicle's factory."""

    factory: str | None = None
    file: str | None = None
    arguments: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _default_factory(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("factory") is None and data.get("file") is None:
            data = {**data, "factory": "reference_vehicle"}
        return data

    @model_validator(mode="after")
    def _one_source(self) -> ModelConfig:
        if self.factory is not None and self.file is not None:
            raise ValueError("give `factory` (a Python function) or `file` (a model file), not both")
        return self

    @field_validator("file")
    @classmethod
    def _file(cls, v: str | None) -> str | None:
        if v is not None and not v.strip():
            raise ValueError("must be the path of a model file (TOML), relative to the case file's folder")
        return v

    @property
    def source(self) -> str:
        """The factory's name or ``file:<path>`` (for summaries and messages)."""
        return self.factory if self.factory is not None else f"file:{self.file}"

    @field_validator("factory")
    @classmethod
    def _factory(cls, v: str | None) -> str | None:
        if v is None or v in BUILTIN_FACTORIES:
            return v
        module, sep, fn = v.partition(":")
        if not sep or not module or not fn.isidentifier() or not all(p.isidentifier() for p in module.split(".")):
            raise ValueError(f"must be a built-in ({sorted(BUILTIN_FACTORIES)}) or 'package.module:function'")
        return v


class BodyLaw(_Section):
    """The maximum-entropy random rigid body of the bodies a pattern matches (Batou & Soize
    2012): Gamma mass of coefficient of variation ``mass_cov``, centre of mass uniform in a
    box of half-widths ``com_halfwidth`` [m] (body frame), SG+ inertia of dispersion
    ``inertia_dispersion``."""

    mass_cov: Cov = 0.0
    com_halfwidth: Vec3 = (0.0, 0.0, 0.0)
    inertia_dispersion: InertiaDispersion = 0.0


class ElementLaw(_Section):
    """Random parameters of the force elements a pattern matches.

    * spring-dampers and three-axis spring-dampers: Gamma stiffness and damping, each non-zero
      value of the chosen ``components`` (a three-axis spring-damper's axes 0, 1, 2; None:
      all; a spring-damper has one value) an independent Gamma of mean its nominal value;
    * bushings: their 6x6 stiffness and damping matrices as random positive-definite matrices
      of Soize's nonparametric model (SG+, mean the nominal matrix) of dispersion
      ``stiffness_dispersion`` / ``damping_dispersion``;
    * joint friction: a Gamma Coulomb coefficient of coefficient of variation ``friction_cov``.
    """

    stiffness_cov: Cov = 0.0
    damping_cov: Cov = 0.0
    components: tuple[Annotated[int, Field(ge=0, le=2)], ...] | None = None
    stiffness_dispersion: Annotated[float, Field(ge=0, lt=max_dispersion(6), allow_inf_nan=False)] = 0.0
    damping_dispersion: Annotated[float, Field(ge=0, lt=max_dispersion(6), allow_inf_nan=False)] = 0.0
    friction_cov: Cov = 0.0


class UncertaintyCaseConfig(_Section):
    """X^f: pattern tables of random bodies, elements and joints; ``level`` scales them all."""

    level: NonNegativeFloat = 1.0
    bodies: dict[str, BodyLaw] = Field(default_factory=dict)
    elements: dict[str, ElementLaw] = Field(default_factory=dict)
    joints: dict[str, JointUncertainty] = Field(default_factory=dict)


class CalibrationConfig(_Section):
    """Calibrate the speed so that the nominal model's ``component`` at the initial design
    equals ``target`` (Brent's method in ``bracket``)."""

    component: str
    target: PositiveFloat
    bracket: Pair = (2.0, 20.0)

    @model_validator(mode="after")
    def _bracket(self) -> CalibrationConfig:
        if self.bracket[0] >= self.bracket[1]:
            raise ValueError(f"`bracket` must have low < high m/s, got {self.bracket}")
        return self


class CrossSpectrumConfig(_Section):
    """The (real) co-spectral density of two inputs of a PSD excitation on the table's ``f``:
    ``S_ab(f)`` [unit^2/Hz]; the inputs' PSD matrix must stay positive semi-definite."""

    inputs: tuple[str, str]
    psd: tuple[float, ...] = Field(min_length=2)

    @model_validator(mode="after")
    def _distinct(self) -> CrossSpectrumConfig:
        if self.inputs[0] == self.inputs[1]:
            raise ValueError(f"`inputs` must be two different inputs, got {list(self.inputs)}")
        if not all(np.isfinite(x) for x in self.psd):
            raise ValueError("`psd` must be finite")
        return self


class HarmonicConfig(_Section):
    """A deterministic harmonic input ``A cos(2 pi f t + phase)`` added to a model input (an
    unbalance, a pump's pulsation) beside the stationary excitation."""

    input: str
    frequency: PositiveFloat
    amplitude: PositiveFloat
    phase: float = Field(default=0.0, allow_inf_nan=False)


class ExcitationConfig(_Section):
    """The excitation: an ISO 8608 road on tracks of inputs, or tabulated PSDs on inputs.

    ``kind = "iso8608"``: ``tracks`` lists, per independent track (left, right, ...), the
    model inputs that follow it; each input's delay behind the foremost input of the model
    is its distance along ``direction`` [m] divided by the speed (from the driving joints'
    points: the wheelbase delay). ``kind = "psd"``: each of ``inputs`` is an independent
    stationary Gaussian process of one-sided PSD ``psd`` [unit^2/Hz] on the frequencies
    ``f`` [Hz] (linear interpolation, zero outside).
    """

    kind: Literal["iso8608", "psd"] = "iso8608"
    road_class: Literal["A", "B", "C", "D", "E", "F", "G", "H"] = "D"
    spatial_band: Pair = (0.011, 2.83)
    speed: PositiveFloat | Literal["calibrate"] = 10.0
    calibration: CalibrationConfig | None = None
    tracks: tuple[tuple[str, ...], ...] | None = None
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    inputs: tuple[str, ...] | None = None
    f: tuple[NonNegativeFloat, ...] | None = None
    psd: tuple[NonNegativeFloat, ...] | tuple[tuple[NonNegativeFloat, ...], ...] | None = None
    cross: tuple[CrossSpectrumConfig, ...] = ()
    harmonics: tuple[HarmonicConfig, ...] = ()

    @model_validator(mode="after")
    def _consistent(self) -> ExcitationConfig:
        problems = []
        if self.kind == "iso8608":
            if not 0.0 < self.spatial_band[0] < self.spatial_band[1]:
                problems.append(f"`spatial_band` must satisfy 0 < n_min < n_max cycle/m, got {self.spatial_band}")
            if self.speed == "calibrate" and self.calibration is None:
                problems.append("`speed` = 'calibrate' needs an [excitation.calibration] table "
                                "(component, target, bracket)")
            if self.inputs is not None or self.f is not None or self.psd is not None:
                problems.append("`inputs`, `f` and `psd` belong to kind = 'psd'; an ISO 8608 road uses `tracks`")
            if sum(x * x for x in self.direction) < 1e-24:
                problems.append(f"`direction` must be a non-zero vector, got {self.direction}")
        else:
            if self.tracks is not None:
                problems.append("`tracks` belongs to kind = 'iso8608'; a PSD excitation uses `inputs`")
        if self.kind == "iso8608" and self.cross:
            problems.append("`cross` belongs to kind = 'psd'")
            if self.speed == "calibrate" or self.calibration is not None:
                problems.append("a PSD excitation has no speed to calibrate")
            if not self.inputs:
                problems.append("kind = 'psd' needs `inputs`, the model inputs it drives")
            if self.f is None or self.psd is None:
                problems.append("kind = 'psd' needs the table `f` [Hz] and `psd` [unit^2/Hz]")
            else:
                f = list(self.f)
                if len(f) < 2 or any(b <= a for a, b in itertools.pairwise(f)):
                    problems.append(f"`f` must hold at least 2 strictly increasing frequencies, got {f}")
                rows = [self.psd] if not self.psd or not isinstance(self.psd[0], tuple) else list(self.psd)
                n_in = len(self.inputs or ())
                if len(rows) not in (1, n_in):
                    problems.append(f"`psd` must be one row (every input) or one row per input ({n_in}), "
                                    f"got {len(rows)} rows")
                for i, c in enumerate(self.cross):
                    if len(c.psd) != len(f):
                        problems.append(f"`cross[{i}].psd` must have one value per frequency ({len(f)}), got "
                                        f"{len(c.psd)}")
                    unknown = [x for x in c.inputs if x not in (self.inputs or ())]
                    if unknown:
                        problems.append(f"`cross[{i}].inputs` {unknown} are not among `inputs` "
                                        f"{list(self.inputs or ())}")
                for r, row in enumerate(rows):
                    if len(row) != len(f):
                        problems.append(f"`psd` row {r} must have one value per frequency ({len(f)}), got {len(row)}")
                    elif not any(x > 0 for x in row):
                        problems.append(f"`psd` row {r} must have a positive value somewhere")
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def psd_rows(self) -> tuple[tuple[float, ...], ...]:
        """The PSD table, one row per input (kind = 'psd')."""
        assert self.psd is not None and self.inputs is not None
        if isinstance(self.psd[0], tuple):
            return tuple(self.psd)  # type: ignore[arg-type]
        return tuple(tuple(self.psd) for _ in self.inputs)  # type: ignore[arg-type]


class TimeConfig(_Section):
    """The time path's records (the paper's method): [0, duration] at step dt, the PSD
    estimate after ``transient``, a raised-cosine fade-in of the excitation."""

    duration: PositiveFloat = 100.0
    dt: PositiveFloat = 1.0 / 512.0
    transient: NonNegativeFloat = 5.0
    fade_in: NonNegativeFloat = 1.0

    @model_validator(mode="after")
    def _consistent(self) -> TimeConfig:
        problems = []
        if self.transient + 1.0 > self.duration:
            problems.append(f"`transient` ({self.transient} s) must leave at least 1 s of the `duration` "
                            f"({self.duration} s) for the PSD estimate")
        if self.fade_in > self.transient:
            problems.append(f"`fade_in` ({self.fade_in} s) must lie inside the `transient` ({self.transient} s)")
        if self.dt * 4 > self.duration:
            problems.append(f"`dt` ({self.dt} s) must be far below the `duration` ({self.duration} s)")
        if problems:
            raise ValueError("; ".join(problems))
        return self


Quantity = Literal["damping", "stiffness", "rest_length", "mass", "point_x", "point_y", "point_z"]


class TargetConfig(_Section):
    """One model parameter a design variable sets: ``value = factor * X^d``.

    ``element`` with ``quantity`` damping, stiffness (``component`` 0-2 of a three-axis
    spring-damper; none for a spring-damper) or rest_length; ``body`` with ``mass``;
    ``joint`` with ``point_x``, ``point_y``, ``point_z`` (world, reference configuration).
    Names may be shell-style patterns: every element / body / joint matched is set.
    """

    quantity: Quantity
    element: str | None = None
    body: str | None = None
    joint: str | None = None
    component: Annotated[int, Field(ge=0, le=2)] | None = None
    factor: float = Field(default=1.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _one_owner(self) -> TargetConfig:
        owners = [k for k in ("element", "body", "joint") if getattr(self, k) is not None]
        need = {"damping": "element", "stiffness": "element", "rest_length": "element", "mass": "body",
                "point_x": "joint", "point_y": "joint", "point_z": "joint"}[self.quantity]
        if owners != [need]:
            raise ValueError(f"quantity {self.quantity!r} needs exactly `{need}` (a name or pattern), got "
                             f"{owners or 'none'}")
        if self.factor == 0.0:
            raise ValueError("`factor` must be non-zero")
        return self


class DesignVariableConfig(_Section):
    """A design variable ``X^d``: its mean ``d`` is designed in ``[lower, upper]``; with
    ``cov`` > 0 it is random about ``d`` (Gamma of mean d, the paper's X^d)."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]
    init: float = Field(allow_inf_nan=False)
    lower: float = Field(allow_inf_nan=False)
    upper: float = Field(allow_inf_nan=False)
    units: str = ""
    cov: Cov = 0.0
    targets: tuple[TargetConfig, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _box(self) -> DesignVariableConfig:
        problems = []
        if not self.lower < self.upper:
            problems.append(f"`lower` = {self.lower:g} must be < `upper` = {self.upper:g} "
                            f"({'empty' if self.lower == self.upper else 'inverted'} interval)")
        elif not self.lower <= self.init <= self.upper:
            problems.append(f"`init` = {self.init:g} must lie in [{self.lower:g}, {self.upper:g}]")
        # a box wider than 1e12 times its magnitude is a typo, not a design space: the
        # optimiser's tolerance (a fraction of the width) would exceed every sensible value
        span = self.upper - self.lower
        scale = max(abs(self.lower), abs(self.upper), 1e-300)
        if span > 1e12 or (scale > 1e12 and span / scale > 1e-3):
            problems.append(f"the interval [{self.lower:g}, {self.upper:g}] is unreasonably wide "
                            "(over 1e12): give the admissible range of the variable")
        if self.cov > 0 and self.lower <= 0:
            problems.append(f"`cov` = {self.cov:g} makes X^d a Gamma variable of mean d, which needs d > 0: "
                            f"`lower` must be > 0, got {self.lower:g}")
        if problems:
            raise ValueError("; ".join(problems))
        return self


class LinearConstraintConfig(_Section):
    """A linear constraint between design variables besides the box:
    ``lower <= sum_k coefficients[name_k] d_k <= upper`` (either bound may be left out)."""

    coefficients: dict[str, float] = Field(min_length=1)
    lower: float | None = Field(default=None, allow_inf_nan=False)
    upper: float | None = Field(default=None, allow_inf_nan=False)

    @model_validator(mode="after")
    def _bounds(self) -> LinearConstraintConfig:
        if self.lower is None and self.upper is None:
            raise ValueError("give `lower`, `upper` or both")
        if self.lower is not None and self.upper is not None and self.lower > self.upper:
            raise ValueError(f"`lower` = {self.lower:g} must be <= `upper` = {self.upper:g}")
        if not all(np.isfinite(c) for c in self.coefficients.values()):
            raise ValueError("`coefficients` must be finite numbers")
        return self

    def value(self, names: tuple[str, ...], d: Any) -> float:
        """``sum_k coefficients[name_k] d_k`` at the design ``d`` (n_d,)."""
        return float(sum(self.coefficients.get(n, 0.0) * float(x) for n, x in zip(names, d, strict=True)))


class DesignCaseConfig(_Section):
    """The design problem: the variables (their box is the admissible set C_d) and the optimiser.

    ``method = "auto"``: the profile search "nested" for two variables of an affine case
    (designs sharing the second variable are rank updates), else bounded Nelder-Mead."""

    variables: tuple[DesignVariableConfig, ...] = Field(min_length=1)
    method: Literal["auto", "Nelder-Mead", "Powell", "L-BFGS-B", "nested"] = "auto"
    xtol: Annotated[float, Field(gt=0.0, lt=0.1)] = 1e-3
    constraints: tuple[LinearConstraintConfig, ...] = ()

    @model_validator(mode="after")
    def _names(self) -> DesignCaseConfig:
        problems = []
        names = [v.name for v in self.variables]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            problems.append(f"design variable names must be distinct, got {dup} more than once")
        if self.method == "nested" and len(names) != 2:
            problems.append(f"`method` = 'nested' needs 2 design variables, got {len(names)}")
        init = tuple(v.init for v in self.variables)
        for i, c in enumerate(self.constraints):
            unknown = sorted(set(c.coefficients) - set(names))
            if unknown:
                problems.append(f"constraints[{i}]: `coefficients` name design variables {unknown} that do not "
                                f"exist; the variables: {names}")
                continue
            a = c.value(tuple(names), init)
            if (c.lower is not None and a < c.lower) or (c.upper is not None and a > c.upper):
                problems.append(f"constraints[{i}]: the initial design gives {a:g}, outside [{c.lower}, {c.upper}]: "
                                "the initial design must be admissible")
        if self.constraints and self.method in ("nested", "L-BFGS-B"):
            problems.append(f"`method` = {self.method!r} cannot honour `constraints` (they are an extreme "
                            "barrier: an inadmissible design costs +inf); use 'Nelder-Mead', 'Powell' or 'auto'")
        if problems:
            raise ValueError("; ".join(problems))
        return self


class WeightingTableConfig(_Section):
    """A frequency weighting of one's own: its magnitude ``gain`` [1] at the frequencies ``f``
    [Hz], interpolated linearly in ``ln f``, zero outside the table."""

    f: tuple[PositiveFloat, ...] = Field(min_length=2)
    gain: tuple[NonNegativeFloat, ...] = Field(min_length=2)

    @model_validator(mode="after")
    def _table(self) -> WeightingTableConfig:
        if len(self.f) != len(self.gain):
            raise ValueError(f"`f` and `gain` must have the same length, got {len(self.f)} and {len(self.gain)}")
        if any(b <= a for a, b in zip(self.f, self.f[1:], strict=False)):
            raise ValueError("`f` must be strictly increasing")
        if not any(g > 0 for g in self.gain):
            raise ValueError("`gain` must be positive somewhere")
        return self

    def magnitude(self, f: np.ndarray) -> np.ndarray:
        """The weighting's magnitude at ``f`` [Hz] (f > 0)."""
        return np.interp(np.log(f), np.log(np.asarray(self.f)), np.asarray(self.gain), left=0.0, right=0.0)


class PerformanceConfig(_Section):
    """One component of g, an output functional of the response, with its target and weight.

    ``kind``:

    * ``"acceleration"``: the frequency-weighted RMS (Eq. 7) of the acceleration of a point
      (``body``, ``point`` in world coordinates at the reference configuration, default its
      centre of mass) along ``direction`` [m/s^2];
    * ``"relative_displacement"``: the RMS of the displacement of that point relative to a
      point of ``relative_body`` (``relative_point``) along ``direction`` (suspension
      travel) [m];
    * ``"element_force"``: the RMS of the dynamic force of a linear spring-damper
      (``element``; a three-axis spring-damper's ``component``, in the world frame) [N]
      (dynamic tyre load).

    ``weighting``: an ISO 2631-1 weighting (Wk, Wd, Wc, ...), "none", or "table" with a
    ``weighting_table`` of one's own; integrated over ``band`` (default ``solver.band``).
    The cost is ``D = E{sum_k weight_k (G_k - target_k)^2}``.
    """

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]
    kind: Literal["acceleration", "relative_displacement", "element_force"] = "acceleration"
    body: str | None = None
    point: tuple[float, float, float] | None = None
    relative_body: str | None = None
    relative_point: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    element: str | None = None
    component: Annotated[int, Field(ge=0, le=2)] | None = None
    weighting: str = "Wk"
    weighting_table: WeightingTableConfig | None = None
    band: Pair | None = None
    target: NonNegativeFloat = 0.0
    weight: PositiveFloat = 1.0
    description: str = ""

    @model_validator(mode="after")
    def _fields(self) -> PerformanceConfig:
        problems = []
        if self.kind in ("acceleration", "relative_displacement"):
            if self.body is None:
                problems.append(f"kind {self.kind!r} needs `body`")
            if self.element is not None or self.component is not None:
                problems.append(f"`element` and `component` belong to kind 'element_force', not {self.kind!r}")
            if sum(x * x for x in self.direction) < 1e-24:
                problems.append(f"`direction` must be a non-zero vector, got {self.direction}")
        if self.kind == "relative_displacement" and self.relative_body is None:
            problems.append("kind 'relative_displacement' needs `relative_body`")
        if self.kind != "relative_displacement" and (self.relative_body or self.relative_point):
            problems.append("`relative_body` and `relative_point` belong to kind 'relative_displacement'")
        if self.kind == "element_force":
            if self.element is None:
                problems.append("kind 'element_force' needs `element`")
            if self.body is not None or self.point is not None:
                problems.append("kind 'element_force' takes `element`, not `body`/`point`")
        if self.weighting not in ("none", "table") and self.weighting not in WEIGHTING_PARAMETERS:
            problems.append(f"`weighting` must be 'none', 'table' or one of {sorted(WEIGHTING_PARAMETERS)}, "
                            f"got {self.weighting!r}")
        if (self.weighting == "table") != (self.weighting_table is not None):
            problems.append("`weighting` = 'table' goes with a `weighting_table` (f, gain), and only then")
        if self.band is not None and not self.band[0] < self.band[1]:
            problems.append(f"`band` must be (low, high) Hz with low < high, got {self.band}")
        if problems:
            raise ValueError("; ".join(problems))
        return self

    @property
    def units(self) -> str:
        return {"acceleration": "m/s^2", "relative_displacement": "m", "element_force": "N"}[self.kind]


class CaseConfig(_Section):
    """A whole robust-design case. Build with :func:`load_config` (a TOML file) or from a
    dict with :func:`validate_config`; :func:`robustmbs.study.build_case` resolves it
    against its model."""

    name: str = "robust-design case"
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 1
    model: ModelConfig = ModelConfig()
    uncertainty: UncertaintyCaseConfig = UncertaintyCaseConfig()
    excitation: ExcitationConfig = ExcitationConfig()
    time: TimeConfig = TimeConfig()
    design: DesignCaseConfig
    performance: tuple[PerformanceConfig, ...] = Field(min_length=1)
    solver: SolverConfig = SolverConfig()
    budget: BudgetConfig = BudgetConfig()
    execution: ExecutionConfig = ExecutionConfig()

    @model_validator(mode="after")
    def _cross(self) -> CaseConfig:
        problems = []
        names = [p.name for p in self.performance]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            problems.append(f"performance names must be distinct, got {dup} more than once")
        cal = self.excitation.calibration
        if cal is not None and cal.component not in names:
            problems.append(f"`excitation.calibration.component` = {cal.component!r} must be one of the "
                            f"performance components {names}")
        b = self.budget
        if b.time_transient is not None and b.time_duration is not None and b.time_transient + 1.0 > b.time_duration:
            problems.append(f"`budget.time_transient` ({b.time_transient} s) must leave at least 1 s of "
                            f"`budget.time_duration` ({b.time_duration} s)")
        dvars = {v.name for v in self.design.variables}
        clash = sorted(dvars & set(names))
        if clash:
            problems.append(f"names {clash} are both design variables and performance components")
        lo, hi = self.solver.band
        dt = self.time.dt if b.time_dt is None else b.time_dt
        if 0.5 / dt <= hi:
            where = "budget.time_dt" if b.time_dt is not None else "time.dt"
            problems.append(f"`{where}` = {dt:g} s puts the time path's Nyquist frequency 1/(2 dt) = {0.5 / dt:g} Hz "
                            f"below the top of `solver.band` ({hi:g} Hz): the periodogram would miss the band's top; "
                            f"use dt < {0.5 / hi:g} s")
        for k, p in enumerate(self.performance):
            if p.band is not None and not (lo <= p.band[0] and p.band[1] <= hi):
                problems.append(f"performance[{k}] ({p.name}): `band` {p.band} Hz must lie inside `solver.band` "
                                f"{self.solver.band} Hz")
        problems += self._level_problems()
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def _level_problems(self) -> list[str]:
        # Each level replaces `uncertainty.level` for one stage and multiplies every
        # dispersion; a product out of its law's range would fail only when that stage runs,
        # after the stages before it (the robustness stage, at the highest level, comes last).
        u = self.uncertainty
        levels = {"uncertainty.level": u.level}
        levels.update({f"budget.robustness_levels[{i}]": x for i, x in enumerate(self.budget.robustness_levels)})
        gamma, sg = (1.0, False, "a Gamma law's coefficient of variation"), \
            (_INERTIA_DISPERSION_MAX, False, "the SG+ dispersion of a 3x3 inertia tensor")
        values: dict[str, tuple[float, tuple[float, bool, str]]] = {}
        for p, law in u.bodies.items():
            values[f"uncertainty.bodies.{p}.mass_cov"] = (law.mass_cov, gamma)
            values[f"uncertainty.bodies.{p}.inertia_dispersion"] = (law.inertia_dispersion, sg)
        sg6 = (max_dispersion(6), False, "the SG+ dispersion of a 6x6 matrix")
        for p, law in u.elements.items():
            values[f"uncertainty.elements.{p}.stiffness_cov"] = (law.stiffness_cov, gamma)
            values[f"uncertainty.elements.{p}.damping_cov"] = (law.damping_cov, gamma)
            values[f"uncertainty.elements.{p}.friction_cov"] = (law.friction_cov, gamma)
            values[f"uncertainty.elements.{p}.stiffness_dispersion"] = (law.stiffness_dispersion, sg6)
            values[f"uncertainty.elements.{p}.damping_dispersion"] = (law.damping_dispersion, sg6)
        for p, law in u.joints.items():
            values[f"uncertainty.joints.{p}.axis_dispersion"] = (
                law.axis_dispersion, (MAX_DIRECTION_DISPERSION, True, "a RandomDirection's dispersion, rad"))
        for i, v in enumerate(self.design.variables):
            values[f"design.variables[{i}].cov"] = (v.cov, gamma)
        return [
            f"`{where}` = {level:g} scales `{key}` = {x:g} to {level * x:g}, which must be "
            f"{'<=' if closed else '<'} {bound:.6g} ({what}); lower the level or the hyperparameter"
            for where, level in levels.items()
            for key, (x, (bound, closed, what)) in values.items()
            if (level * x > bound if closed else level * x >= bound)
        ]

    @property
    def design_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.design.variables)

    @property
    def performance_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.performance)

    def with_budget(self, **changes: Any) -> CaseConfig:
        """A copy with budget entries changed (validated)."""
        data = self.model_dump()
        data["budget"].update(changes)
        return validate_config(data)

    def with_changes(self, section: str, **changes: Any) -> CaseConfig:
        """A copy with entries of one section changed (validated); ``section=""``: top level."""
        data = self.model_dump()
        (data[section] if section else data).update(changes)
        return validate_config(data)


#: The former name of the study file's config: a study file is a case file.
StudyConfig = CaseConfig


def validate_config(data: dict[str, Any], *, source: str = "case") -> CaseConfig:
    """Validate a case given as a dict (the TOML document's tables); one InputError for all problems."""
    try:
        return CaseConfig.model_validate(data)
    except ValidationError as err:
        raise InputError(_problems(err, source)) from None


def load_config(path: str | Path | None = None, **overrides: Any) -> CaseConfig:
    """Read and validate a case (study) file, TOML; None gives the embedded reference study.

    Parameters
    ----------
    path : str or pathlib.Path, optional
        The case file. Default: ``robustmbs/study/reference_study.toml``, the paper's
        application with the reference vehicle.
    **overrides
        Top-level entries replacing the file's (e.g. ``seed=3``).

    Returns
    -------
    CaseConfig

    Raises
    ------
    InputError
        One error listing every problem, each with its place in the file.

    Examples
    --------
    >>> cfg = load_config()
    >>> cfg.design_names, cfg.performance_names, cfg.excitation.speed
    (('d3', 'd5'), ('G1', 'G2'), 'calibrate')
    """
    if path is None:
        raw = resources.files("robustmbs.study").joinpath("reference_study.toml").read_bytes()
        source = "reference_study.toml (embedded)"
    else:
        p = Path(path)
        if not p.is_file():
            what = "a folder" if p.is_dir() else "missing"
            raise InputError(f"`path` must be an existing case file (TOML), got {str(p)!r} ({what})")
        try:
            raw = p.read_bytes()
        except OSError as err:
            raise InputError(f"`path` {str(p)!r} cannot be read: {err.strerror}") from None
        source = str(p)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(f"{source}: a case file must be UTF-8 text (TOML), but byte {err.start} is not "
                         "UTF-8") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{source}: not valid TOML: {err}") from None
    except RecursionError:
        raise InputError(f"{source}: nested too deeply to be a case file") from None
    data.update(overrides)
    return validate_config(data, source=source)


def default_config() -> CaseConfig:
    """The embedded reference study (the paper's application with the reference vehicle)."""
    return load_config(None)


def is_case_document(data: dict[str, Any]) -> bool:
    """Whether a TOML document is a case file (it declares design variables or performance
    components) rather than a reference-study file."""
    design = data.get("design")
    return "performance" in data or (isinstance(design, dict) and "variables" in design)
