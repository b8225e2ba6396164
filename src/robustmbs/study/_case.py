"""A robust-design case resolved against its model: the one place that knows the model, the
design variables' model parameters, the random laws X^f, the excitation's layout and the
output functionals.

:func:`build_case` imports the model factory, builds the model and checks every name the
case file uses (every problem at once: a pattern that matches nothing lists the names that
exist). The stages of the study then read what they need from the :class:`Case`:

- :func:`parameter_space` / :func:`sample_parameters` / :func:`apply_design`: the samples
  of ``X = (X^d, X^f)`` as per-sample model parameters;
- :attr:`Case.points`, :attr:`Case.outputs`: what to observe and how each performance
  component is formed from it (frequency and time paths alike);
- :attr:`Case.excitation`: the inputs, their tracks and delays, the PSDs.

A Case is rebuilt in each worker process from its config (:func:`case_of`, cached), so
that a user's factory module is imported there too.
"""

from __future__ import annotations

import contextlib
import fnmatch
import functools
import hashlib
import importlib
import inspect
import json
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robustmbs import multibody as mb
from robustmbs.errors import InputError, ProblemCollector
from robustmbs.stochastic import (
    Gamma,
    IsoRoad,
    ParameterSpace,
    RandomDirection,
    RandomPoint,
    RandomPositiveDefiniteMatrix,
    RandomRigidBody,
)
from robustmbs.study._case_config import BUILTIN_FACTORIES, CaseConfig

__all__ = ["Case", "DesignVariable", "Output", "apply_design", "as_case", "build_case", "case_of",
           "parameter_space", "parameters_from_germs", "sample_parameters"]


# -- the model ------------------------------------------------------------------------------
@contextlib.contextmanager
def _on_path(folder: Path | None) -> Iterator[None]:
    if folder is None:
        yield
        return
    entry = str(folder)
    added = entry not in sys.path
    if added:
        sys.path.insert(0, entry)
    try:
        yield
    finally:
        if added:
            with contextlib.suppress(ValueError):
                sys.path.remove(entry)


def _factory(spec: str, base_dir: Path | None) -> Any:
    """The callable named by ``spec`` ("module:function" or a built-in)."""
    module_name, _, fn_name = BUILTIN_FACTORIES.get(spec, spec).partition(":")
    with _on_path(base_dir):
        try:
            module = importlib.import_module(module_name)
        except Exception as err:  # any import failure is the user's module: say which and why
            where = f" (searched the case file's folder {str(base_dir)!r} and the Python path)" if base_dir else ""
            raise InputError(f"`model.factory` = {spec!r}: module {module_name!r} cannot be imported{where}: "
                             f"{type(err).__name__}: {err}") from None
    fn = getattr(module, fn_name, None)
    if not callable(fn):
        public = sorted(n for n in dir(module) if not n.startswith("_") and callable(getattr(module, n)))
        raise InputError(f"`model.factory` = {spec!r}: module {module_name!r} has no function {fn_name!r}; "
                         f"its callables: {public}")
    return fn


def _model_file(file: str, arguments: dict[str, Any], base_dir: Path | None) -> mb.Model:
    """The model of the model file ``file`` (relative to the case file's folder), with
    ``arguments`` overriding its parameters."""
    path = Path(file)
    if not path.is_absolute():
        path = (Path.cwd() if base_dir is None else base_dir) / path
    try:
        return mb.load_model(path, **arguments).model
    except InputError as err:
        # the loader names its overrides `overrides`; here they are the case's `model.arguments`
        raise InputError([f"`model.file` = {file!r}: " + p.replace("`overrides`", "`model.arguments`")
                          for p in err.problems]) from None


def _model_of(built: Any, spec: str) -> mb.Model:
    model = built if isinstance(built, mb.Model) else getattr(built, "model", None)
    if not isinstance(model, mb.Model):
        raise InputError(f"`model.factory` = {spec!r} must return a robustmbs.multibody.Model (or an object "
                         f"with a `.model` Model), got {type(built).__name__}")
    return model


# -- the resolved pieces ----------------------------------------------------------------------
@dataclass(frozen=True)
class Target:
    """One model parameter set by a design variable: ``value = factor * X^d``."""

    where: str                  # "spring" | "cartesian" | "body" | "joint"
    index: int
    quantity: str
    component: int | None
    factor: float
    name: str                   # the element / body / joint name


@dataclass(frozen=True)
class DesignVariable:
    """A design variable resolved against the model."""

    name: str
    init: float
    lower: float
    upper: float
    units: str
    cov: float
    targets: tuple[Target, ...]

    @property
    def damping_members(self) -> dict[float, list[tuple[str, int | None]]]:
        """``{factor: [(element, component)]}`` of a damping variable (the groups of
        :func:`robustmbs.multibody.damping_derivatives`)."""
        out: dict[float, list[tuple[str, int | None]]] = {}
        for t in self.targets:
            out.setdefault(t.factor, []).append((t.name, t.component))
        return out


@dataclass(frozen=True)
class Output:
    """How one performance component is formed.

    ``points``: names in :attr:`Case.points` whose accelerations (frequency path) or
    positions (time path) enter, with signs; ``direction`` (3,); ``power``: the frequency
    path's weight carries ``(2 pi f)^(-2 power)`` (displacements from accelerations);
    ``element``: for an element force, ``(kind, index, component, body_i, body_j)``.
    """

    name: str
    kind: str
    units: str
    weighting: str | None
    target: float
    weight: float
    direction: np.ndarray
    points: tuple[tuple[str, float], ...] = ()
    power: int = 0
    element: tuple[str, int, int | None, int, int] | None = None
    element_name: str = ""
    description: str = ""
    band: tuple[float, float] | None = None
    table: Any = None

    def magnitude(self, f: np.ndarray) -> np.ndarray:
        """The frequency weighting's magnitude at ``f`` [Hz] (1 without one)."""
        from robustmbs.comfort import weighting

        if self.table is not None:
            return self.table.magnitude(f)
        return np.ones_like(f) if self.weighting is None else weighting(f, self.weighting)


@dataclass(frozen=True)
class Excitation:
    """The inputs of the case: ``drivers`` (the linear model's input order), each driver's
    ``track`` (index of its independent process) and ``delay_distance`` [m] behind the
    foremost input; for kind 'psd' the table ``f``, ``psd`` (n_tracks, n_f)."""

    kind: str
    drivers: tuple[str, ...]
    inputs: tuple[str, ...]
    track: tuple[int, ...]
    delay_distance: tuple[float, ...]
    n_tracks: int
    road: IsoRoad | None = None
    f: np.ndarray | None = None
    psd: np.ndarray | None = None
    matrix: np.ndarray | None = None
    #: deterministic harmonic inputs: (input, frequency [Hz], amplitude, phase [rad])
    harmonics: tuple[tuple[str, float, float, float], ...] = ()

    def factor(self, f: np.ndarray) -> np.ndarray:
        """A square root ``L(f)`` of the inputs' PSD matrix, ``S = L L^T`` (n_f, n_tracks,
        n_tracks), the matrix interpolated linearly on the table and zero outside it (kind
        'psd' with cross-spectra; the eigen-decomposition's root, exact for a semi-definite S)."""
        assert self.matrix is not None and self.f is not None
        S = np.stack([[np.interp(f, self.f, self.matrix[a, b], left=0.0, right=0.0)
                       for b in range(self.n_tracks)] for a in range(self.n_tracks)])
        S = np.moveaxis(S, -1, 0)  # (n_f, n, n)
        lam, V = np.linalg.eigh(S)
        return V * np.sqrt(np.maximum(lam, 0.0))[:, None, :]

    @property
    def band(self) -> tuple[float, float] | None:
        """Frequencies [Hz] where a PSD table is non-zero (kind 'psd')."""
        if self.f is None or self.psd is None:
            return None
        nz = np.flatnonzero(np.any(self.psd > 0, axis=0))
        return float(self.f[max(nz[0] - 1, 0)]), float(self.f[min(nz[-1] + 1, self.f.size - 1)])


@dataclass(frozen=True, eq=False)
class Case:
    """A case built against its model (:func:`build_case`).

    Attributes
    ----------
    config : CaseConfig
    base_dir : pathlib.Path or None
        The case file's folder (a factory module may live there).
    model : Model
    asm : Assembly
    variables : tuple of DesignVariable
    outputs : tuple of Output
        In the order of the performance components: G is ``(..., n_g)`` in this order.
    points : dict
        ``{name: (body, point or None)}``: the observation points of every output.
    excitation : Excitation
    affine : bool
        Every design variable is a damping coefficient of linear dampers between dynamic
        bodies: the linear model is affine in d with ``M``, ``K``, ``B`` fixed (the fast
        frequency path: one linearisation per sample, closed-form slopes, rank updates).
    model_digest : str
        ``sha256:<hex>`` of the built model (:func:`_model_digest`): what the samples depend
        on beyond the case file's text (a model file's or a factory's contents).
    """

    config: CaseConfig
    base_dir: Path | None
    model: mb.Model
    asm: mb.Assembly
    variables: tuple[DesignVariable, ...]
    outputs: tuple[Output, ...]
    points: dict
    excitation: Excitation
    affine: bool
    _laws: tuple = field(repr=False, default=())
    model_digest: str = ""

    @property
    def design_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)

    @property
    def performance_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.outputs)

    @property
    def n_d(self) -> int:
        return len(self.variables)

    @property
    def n_g(self) -> int:
        return len(self.outputs)

    @property
    def d_init(self) -> np.ndarray:
        return np.array([v.init for v in self.variables])

    @property
    def lower(self) -> np.ndarray:
        return np.array([v.lower for v in self.variables])

    @property
    def upper(self) -> np.ndarray:
        return np.array([v.upper for v in self.variables])

    @property
    def target(self) -> np.ndarray:
        """g* in the cost's scaled units (``sqrt(weight) * target``)."""
        return np.array([np.sqrt(o.weight) * o.target for o in self.outputs])

    def admissible(self, ds: Any) -> np.ndarray:
        """Whether each design (n, n_d) satisfies ``[[design.constraints]]`` (the box is the
        design layer's); shape (n,)."""
        ds = np.atleast_2d(np.asarray(ds, float))
        ok = np.ones(ds.shape[0], dtype=bool)
        for c in self.config.design.constraints:
            a = np.array([c.coefficients.get(n, 0.0) for n in self.design_names])
            v = ds @ a
            # a relative tolerance: a design on the boundary is admissible despite rounding
            tol = 1e-12 * (np.abs(ds) @ np.abs(a) + 1.0)
            if c.lower is not None:
                ok &= v >= c.lower - tol
            if c.upper is not None:
                ok &= v <= c.upper + tol
        return ok

    @property
    def scale(self) -> np.ndarray:
        """``sqrt(weight)`` per component: the design layer sees ``G * scale``."""
        return np.array([np.sqrt(o.weight) for o in self.outputs])

    def describe(self) -> dict[str, Any]:
        """The case's names, units, bounds and targets (``summary.json["case"]``)."""
        return {
            "model": self.config.model.source,
            "design_variables": [
                {"name": v.name, "units": v.units, "lower": v.lower, "upper": v.upper, "init": v.init,
                 "cov": v.cov, "targets": [f"{t.quantity} of {t.name}" + ("" if t.component is None else
                                                                         f"[{t.component}]") +
                                           ("" if t.factor == 1.0 else f" x {t.factor:g}") for t in v.targets]}
                for v in self.variables
            ],
            "performance": [
                {"name": o.name, "kind": o.kind, "units": o.units, "target": o.target, "weight": o.weight,
                 "weighting": o.weighting or "none", "band": list(o.band), "description": o.description}
                for o in self.outputs
            ],
            "constraints": [c.model_dump() for c in self.config.design.constraints],
            "inputs": list(self.excitation.inputs),
            "affine_in_design": self.affine,
        }


def _matches(pattern: str, names: Sequence[str]) -> list[str]:
    return [n for n in names if fnmatch.fnmatchcase(n, pattern)]


def _no_match(what: str, where: str, pattern: str, names: Sequence[str]) -> str:
    plural = "bodies" if what == "body" else f"{what}s"
    return f"`{where}`: {what} {pattern!r} matches no {what} of the model; its {plural}: {list(names)}"


# -- building -----------------------------------------------------------------------------------
def build_case(config: CaseConfig, base_dir: str | Path | None = None) -> Case:
    """Build the model of a case and resolve every name of the case against it.

    Parameters
    ----------
    config : CaseConfig
        The validated case (:func:`robustmbs.study.load_config`).
    base_dir : str or pathlib.Path, optional
        The case file's folder: a factory module next to it is importable.

    Returns
    -------
    Case

    Raises
    ------
    InputError
        One error listing every problem with its place: a factory that cannot be imported
        (its module and the import error), a pattern or name that matches nothing (with the
        names that exist), a design variable on a parameter that is also uncertain, ...
    """
    if not isinstance(config, CaseConfig):
        raise InputError(f"`config` must be a CaseConfig (see load_config), got {type(config).__name__}")
    base = None if base_dir is None else Path(base_dir).resolve()
    spec = config.model.source
    if config.model.file is not None:
        model = _model_file(config.model.file, config.model.arguments, base)
    else:
        fn = _factory(spec, base)
        try:
            built = fn(**config.model.arguments)
        except InputError as err:
            raise InputError(f"`model.arguments`: the factory {spec!r} refused them: {err}") from None
        except TypeError as err:
            raise InputError(f"`model.arguments` of {spec!r}: {err}") from None
        except Exception as err:  # a user's factory may fail in any way: say which and with what
            raise InputError(f"`model.arguments`: the factory {spec!r} failed with {config.model.arguments!r}: "
                             f"{type(err).__name__}: {err}") from None
        model = _model_of(built, spec)
    try:
        asm = model.assemble()
    except InputError as err:
        raise InputError(f"`model`: the model of {spec!r} cannot be assembled: {err}") from None
    except Exception as err:
        raise InputError(f"`model`: the model of {spec!r} cannot be assembled: {type(err).__name__}: {err}") from None
    pc = ProblemCollector()
    bodies = [b.name for b in model.bodies]
    dynamic = set(asm.body_names[: asm.n_dynamic])
    forces = {f.name: f for f in model.forces}
    joints = {j.name: j for j in model.joints}
    laws = _laws(config, asm, model, pc)
    variables = _variables(config, asm, forces, bodies, joints, pc, laws)
    excitation = _excitation(config, asm, model, pc)
    points: dict[str, tuple[str, Any]] = {}
    outputs = []
    for k, p in enumerate(config.performance):
        where = f"performance[{k}] ({p.name})"
        direction = np.asarray(p.direction, float)
        direction = direction / max(np.linalg.norm(direction), 1e-300)
        weighting = None if p.weighting == "none" else p.weighting
        common = dict(name=p.name, kind=p.kind, units=p.units, weighting=weighting, target=p.target,
                      weight=p.weight, direction=direction, description=p.description,
                      band=tuple(config.solver.band if p.band is None else p.band), table=p.weighting_table)
        if p.kind in ("acceleration", "relative_displacement"):
            ok = True
            for key, b in (("body", p.body), ("relative_body", p.relative_body)):
                if b is not None and b not in bodies:
                    pc.add(f"`{where}.{key}`: body {b!r} is not in the model; its bodies: {bodies}")
                    ok = False
            if not ok:
                continue
            points[p.name] = (p.body, None if p.point is None else tuple(p.point))
            pts: list[tuple[str, float]] = [(p.name, 1.0)]
            if p.kind == "relative_displacement":
                points[p.name + "~rel"] = (p.relative_body, None if p.relative_point is None else
                                           tuple(p.relative_point))
                pts.append((p.name + "~rel", -1.0))
            outputs.append(Output(**common, points=tuple(pts), power=2 if p.kind == "relative_displacement" else 0))
        else:
            el = forces.get(p.element)
            if el is None:
                pc.add(f"`{where}.element`: element {p.element!r} is not in the model; its elements: "
                       f"{list(forces)}")
                continue
            kind, k_el = asm.element_index(p.element)
            if kind == "spring":
                if p.component is not None:
                    pc.add(f"`{where}.component`: spring-damper {p.element!r} has one axis (its line); leave "
                           "`component` out")
                    continue
                if getattr(el, "law", None) is not None:
                    pc.add(f"`{where}.element`: {p.element!r} has a nonlinear law; element_force needs a linear "
                           "spring-damper")
                    continue
            elif kind == "cartesian":
                if p.component is None:
                    pc.add(f"`{where}.component`: three-axis spring-damper {p.element!r} needs `component` "
                           "(0, 1 or 2)")
                    continue
                if el.frame is not None and el.frame is not model.ground:
                    pc.add(f"`{where}.element`: {p.element!r} acts in the frame of body {el.frame.name!r}; "
                           "element_force supports three-axis spring-dampers in the world frame")
                    continue
            else:
                pc.add(f"`{where}.element`: {p.element!r} is a {el.kind}; element_force takes spring-dampers "
                       "and three-axis spring-dampers")
                continue
            bi, bj = asm.body_index(el.body_i.name) if el.body_i is not model.ground else asm.n_bodies, \
                asm.body_index(el.body_j.name) if el.body_j is not model.ground else asm.n_bodies
            for b in (el.body_i, el.body_j):
                if b is not model.ground and b.name not in dynamic and _driver_of(model, b) is None:
                    pc.add(f"`{where}.element`: {p.element!r} joins massless body {b.name!r}, which no driving "
                           "joint to the ground moves")
            points[p.name + "~i"] = (el.body_i.name, tuple(el.point_i)) if el.body_i is not model.ground else None
            points[p.name + "~j"] = (el.body_j.name, tuple(el.point_j)) if el.body_j is not model.ground else None
            points = {k2: v for k2, v in points.items() if v is not None}
            outputs.append(Output(**common, element=(kind, k_el, p.component, bi, bj), element_name=p.element))
    pc.raise_if_any()
    affine = all(t.quantity == "damping" and _between_dynamic(model, forces[t.name], dynamic)
                 for v in variables for t in v.targets)
    return Case(config=config, base_dir=base, model=model, asm=asm, variables=tuple(variables),
                outputs=tuple(outputs), points=points, excitation=excitation, affine=affine, _laws=tuple(laws),
                model_digest=_model_digest(model, config, base))


def _model_digest(model: mb.Model, config: CaseConfig, base: Path | None) -> str:
    """``sha256:<hex>`` of what the case's model is: its model file (:func:`robustmbs.multibody.
    dump_model`: every body, joint, element and number, whatever file or factory built it), or,
    for a model holding Python callables (which have no text), the bytes of the model file or
    of the factory's source file (not of the modules it imports; where no source can be read,
    the factory's name), with the arguments. The results store records it, so that ``--resume`` after an
    edit of the model file or the factory refuses the old samples instead of mixing them in."""
    try:
        text = mb.dump_model(model).encode("utf-8")
    except InputError:  # a callable in the model: the source it came from stands for it
        if config.model.file is not None:
            path = Path(config.model.file)
            path = path if path.is_absolute() else (Path.cwd() if base is None else base) / path
        else:
            fn = _factory(config.model.source, base)
            try:
                path = Path(inspect.getsourcefile(fn) or "")
            except TypeError:  # a built-in or C function: no source to read
                path = Path("")
        args = json.dumps(config.model.arguments, sort_keys=True, default=str).encode()
        try:
            text = path.read_bytes() + args
        except OSError:  # no source to read: the factory's name and arguments stand for it (an
            # edit of its code then goes unseen; modules it imports are never hashed)
            text = config.model.source.encode() + args
    return "sha256:" + hashlib.sha256(text).hexdigest()


def _between_dynamic(model: mb.Model, el: Any, dynamic: set[str]) -> bool:
    return all(b is model.ground or b.name in dynamic for b in (el.body_i, el.body_j))


def _driver_of(model: mb.Model, body: Any) -> Any:
    """The driving joint between the ground and ``body`` (None if there is none)."""
    for j in model.joints:
        if isinstance(j, mb.Driving) and {j.body_i.name, j.body_j.name} == {model.ground.name, body.name}:
            return j
    return None


def _claimed(table: dict, names: list[str], what: str, pc: ProblemCollector) -> Iterator[tuple[str, Any, str]]:
    """``(pattern, law, name)`` for every name each pattern of an uncertainty table matches; a
    pattern that matches nothing, and a name two patterns match, are problems."""
    owner: dict[str, str] = {}
    section = f"uncertainty.{'bodies' if what == 'body' else what + 's'}"
    for pattern, law in table.items():
        hits = _matches(pattern, names)
        if not hits:
            pc.add(_no_match(what, f"{section}.{pattern}", pattern, names))
        for name in hits:
            if name in owner:
                pc.add(f"`{section}`: {what} {name!r} is matched by both {owner[name]!r} and {pattern!r}")
                continue
            owner[name] = pattern
            yield pattern, law, name


def _laws(config: CaseConfig, asm: mb.Assembly, model: mb.Model, pc: ProblemCollector) -> list[tuple]:
    """The random laws of X^f, in germ order: bodies, elements, joints (each table in its
    order, the model's order within a pattern); a zero hyperparameter adds no random input."""
    u = config.uncertainty
    params = asm.parameters(1)
    laws: list[tuple] = []
    dynamic = list(asm.body_names[: asm.n_dynamic])
    for _pattern, law, name in _claimed(u.bodies, dynamic, "body", pc):
        if law.mass_cov == 0 and law.inertia_dispersion == 0 and not any(law.com_halfwidth):
            continue
        k = asm.body_index(name)
        rb = RandomRigidBody(float(params.mass[0, k]), np.zeros(3), params.inertia[0, k],
                             mass_cov=law.mass_cov, com_halfwidth=np.asarray(law.com_halfwidth),
                             inertia_dispersion=law.inertia_dispersion)
        laws.append(("body", name, name, rb))
    elements = [f.name for f in model.forces]
    for pattern, law, name in _claimed(u.elements, elements, "element", pc):
        kind, k = asm.element_index(name)
        where = f"uncertainty.elements.{pattern}"
        wrong = [key for key, applies in (
            ("stiffness_cov", kind in ("spring", "cartesian")), ("damping_cov", kind in ("spring", "cartesian")),
            ("stiffness_dispersion", kind == "bushing"), ("damping_dispersion", kind == "bushing"),
            ("friction_cov", kind == "friction")) if getattr(law, key) and not applies]
        if wrong:
            pc.add(f"`{where}`: {name!r} is a {kind} element; {wrong} do not apply to it (stiffness_cov, "
                   "damping_cov: spring-dampers and three-axis spring-dampers; stiffness_dispersion, "
                   "damping_dispersion: bushings; friction_cov: joint friction)")
            continue
        if kind == "bushing":
            for quantity in ("stiffness", "damping"):
                delta = getattr(law, f"{quantity}_dispersion")
                mean = params.bushing[quantity][0, k]
                if delta > 0 and np.any(mean):
                    if np.min(np.linalg.eigvalsh(mean)) <= 0:
                        pc.add(f"`{where}.{quantity}_dispersion`: the {quantity} matrix of bushing {name!r} is "
                               "not positive definite: an SG+ random matrix needs a positive-definite mean")
                        continue
                    laws.append(("element", f"{quantity}_{name}", (name, kind, k, None, quantity),
                                 RandomPositiveDefiniteMatrix(mean, dispersion=delta)))
            continue
        if kind == "friction":
            mean = float(params.friction["mu"][0, k])
            if law.friction_cov > 0 and mean > 0:
                laws.append(("element", f"mu_{name}", (name, kind, k, None, "mu"),
                             Gamma(mean=mean, cov=law.friction_cov)))
            continue
        if kind not in ("spring", "cartesian"):
            continue
        table = params.spring if kind == "spring" else params.cartesian
        if kind == "spring":
            if law.components is not None:
                pc.add(f"`uncertainty.elements.{pattern}.components`: spring-damper {name!r} has one value; "
                       "leave `components` out")
                continue
            comps: tuple[int | None, ...] = (None,)
        else:
            comps = tuple(law.components) if law.components is not None else (0, 1, 2)
        for c in comps:
            for quantity, cov in (("stiffness", law.stiffness_cov), ("damping", law.damping_cov)):
                mean = float(table[quantity][0, k] if c is None else table[quantity][0, k, c])
                if cov > 0 and mean > 0:  # a zero value (a free direction) stays zero
                    germ = f"{quantity}{'' if c is None else 'xyz'[c]}_{name}"
                    laws.append(("element", germ, (name, kind, k, c, quantity), Gamma(mean=mean, cov=cov)))
    joints = [j.name for j in model.joints]
    for pattern, law, name in _claimed(u.joints, joints, "joint", pc):
        k = asm.joint_index(name)
        joint = model.joints[joints.index(name)]
        if law.axis_dispersion > 0:
            if not hasattr(joint, "axis"):
                pc.add(f"`uncertainty.joints.{pattern}`: joint {name!r} has no axis ({joint.kind})")
            else:
                laws.append(("joint_axis", f"axis_{name}", name,
                             RandomDirection(params.joint_axis[0, k], law.axis_dispersion)))
        if any(h > 0 for h in law.point_halfwidth):
            laws.append(("joint_point", f"point_{name}", name,
                         RandomPoint(params.joint_point[0, k], np.asarray(law.point_halfwidth))))
    return laws


_QUANTITY_TABLE = {"damping": "damping", "stiffness": "stiffness", "rest_length": "rest_length"}


def _variables(config: CaseConfig, asm: mb.Assembly, forces: dict, bodies: list[str], joints: dict,
               pc: ProblemCollector, laws: list[tuple]) -> list[DesignVariable]:
    random_params = {(w[2][0], w[2][4], w[2][3]) for w in laws if w[0] == "element"}
    random_bodies = {w[2] for w in laws if w[0] == "body"}
    taken: dict[tuple, str] = {}
    out = []
    for i, v in enumerate(config.design.variables):
        targets = []
        for j, t in enumerate(v.targets):
            where = f"design.variables[{i}] ({v.name}).targets[{j}]"
            if t.element is not None:
                hits = _matches(t.element, list(forces))
                if not hits:
                    pc.add(_no_match("element", where + ".element", t.element, list(forces)))
                for name in hits:
                    kind, k = asm.element_index(name)
                    if kind not in ("spring", "cartesian"):
                        pc.add(f"`{where}`: element {name!r} is a {kind}; design variables set spring-dampers and "
                               "three-axis spring-dampers")
                        continue
                    if kind == "spring" and t.component is not None:
                        pc.add(f"`{where}.component`: spring-damper {name!r} has one value; leave it out")
                        continue
                    if kind == "cartesian" and t.component is None:
                        pc.add(f"`{where}.component`: three-axis spring-damper {name!r} needs `component` 0, 1 or 2")
                        continue
                    if t.quantity == "rest_length" and kind != "spring":
                        pc.add(f"`{where}`: `rest_length` applies to spring-dampers, not to {kind} {name!r}")
                        continue
                    if t.quantity not in _QUANTITY_TABLE:
                        pc.add(f"`{where}`: quantity {t.quantity!r} does not apply to element {name!r}")
                        continue
                    if t.quantity == "damping" and kind == "spring" and getattr(forces[name], "law", None) is not None:
                        pc.add(f"`{where}`: spring-damper {name!r} has a nonlinear law; its damping is not a "
                               "coefficient")
                        continue
                    key = (name, t.quantity, t.component)
                    if key in random_params:
                        pc.add(f"`{where}`: the {t.quantity} of {name!r} is also uncertain in [uncertainty.elements]; "
                               "give the design variable its own `cov` instead")
                        continue
                    if key in taken:
                        pc.add(f"`{where}`: the {t.quantity} of {name!r} is already set by design variable "
                               f"{taken[key]!r}")
                        continue
                    taken[key] = v.name
                    targets.append(Target(kind, k, t.quantity, t.component, t.factor, name))
            elif t.body is not None:
                hits = _matches(t.body, bodies)
                dyn = set(asm.body_names[: asm.n_dynamic])
                if not hits:
                    pc.add(_no_match("body", where + ".body", t.body, bodies))
                for name in hits:
                    if name not in dyn:
                        pc.add(f"`{where}`: body {name!r} is massless; its mass is not a design variable")
                    elif name in random_bodies:
                        pc.add(f"`{where}`: body {name!r} is also uncertain in [uncertainty.bodies]; its mass "
                               "cannot be both")
                    elif ("mass", name) in taken:
                        pc.add(f"`{where}`: the mass of {name!r} is already set by {taken[('mass', name)]!r}")
                    else:
                        taken[("mass", name)] = v.name
                        targets.append(Target("body", asm.body_index(name), "mass", None, t.factor, name))
            else:
                hits = _matches(t.joint or "", list(joints))
                if not hits:
                    pc.add(_no_match("joint", where + ".joint", t.joint or "", list(joints)))
                for name in hits:
                    c = "xyz".index(t.quantity[-1])
                    targets.append(Target("joint", asm.joint_index(name), "point", c, t.factor, name))
        out.append(DesignVariable(v.name, v.init, v.lower, v.upper, v.units, v.cov, tuple(targets)))
    return out


def _excitation(config: CaseConfig, asm: mb.Assembly, model: mb.Model, pc: ProblemCollector) -> Excitation:
    e = config.excitation
    drivers = [j for j in model.joints if isinstance(j, mb.Driving)]
    by_name = {j.name: j for j in drivers}
    order = [by_name[n] for n in asm.driver_names]
    inputs = [j.motion if isinstance(j.motion, str) else None for j in order]
    named = [n for n in inputs if n is not None]
    if not named:
        pc.add(f"`excitation`: the model has no named inputs (driving joints with an input name) to excite; "
               f"its drivers: {asm.driver_names}")
        return Excitation(e.kind, tuple(asm.driver_names), (), (), (), 0)
    if e.kind == "psd":  # one process per listed input (correlated through `cross`, if given)
        groups = [[n] for n in e.inputs or ()]
    elif e.tracks is not None:
        groups = [list(t) for t in e.tracks]
    else:  # one track per input
        groups = [[n] for n in dict.fromkeys(named)]
    track_of: dict[str, int] = {}
    for t, grp in enumerate(groups):
        for n in grp:
            if n not in named:
                pc.add(f"`excitation.{'tracks' if e.kind == 'iso8608' else 'inputs'}`: input {n!r} is not an input "
                       f"of the model; its inputs: {sorted(set(named))}")
            elif n in track_of:
                pc.add(f"`excitation`: input {n!r} is listed twice")
            else:
                track_of[n] = t
    missing = sorted(set(named) - set(track_of))
    if missing:
        pc.add(f"`excitation`: the model's inputs {missing} are not excited; list every input "
               f"(the model's inputs: {sorted(set(named))})")
    direction = np.asarray(e.direction, float)
    direction = direction / max(np.linalg.norm(direction), 1e-300)
    along = [float(np.dot(j.point, direction)) for j in order]
    front = max(along[k] for k in range(len(order)) if inputs[k] is not None)
    # the distance of each input behind the foremost one: its delay is distance / speed
    distance = [front - a if e.kind == "iso8608" else 0.0 for a in along]
    track = [track_of.get(n, -1) if n is not None else -1 for n in inputs]
    road = f = psd = None
    if e.kind == "iso8608":
        road = IsoRoad(e.road_class, n_band=tuple(e.spatial_band))
    matrix = None
    if e.kind != "iso8608":
        f = np.asarray(e.f, float)
        psd = np.asarray(e.psd_rows(), float)
        if e.cross:
            names = list(e.inputs)
            matrix = np.zeros((len(names), len(names), f.size))
            for t in range(len(names)):
                matrix[t, t] = psd[t]
            for c in e.cross:
                a, b = names.index(c.inputs[0]), names.index(c.inputs[1])
                matrix[a, b] = matrix[b, a] = np.asarray(c.psd, float)
            lam = np.linalg.eigvalsh(np.moveaxis(matrix, -1, 0))
            bad = np.flatnonzero(lam[:, 0] < -1e-9 * np.maximum(lam[:, -1], 1e-300))
            if bad.size:
                pc.add(f"`excitation.cross`: the inputs' PSD matrix is not positive semi-definite at f = "
                       f"{f[bad].tolist()} Hz (a co-spectrum larger than the PSDs allow, |S_ab|^2 <= S_aa S_bb)")
    harmonics = []
    for i, hcfg in enumerate(e.harmonics):
        if hcfg.input not in named:
            pc.add(f"`excitation.harmonics[{i}].input`: {hcfg.input!r} is not an input of the model; its inputs: "
                   f"{sorted(set(named))}")
        else:
            harmonics.append((hcfg.input, hcfg.frequency, hcfg.amplitude, hcfg.phase))
    return Excitation(e.kind, tuple(asm.driver_names), tuple(n or "" for n in inputs), tuple(track),
                      tuple(distance), len(groups), road, f, psd, matrix, tuple(harmonics))


@functools.lru_cache(maxsize=8)
def _cached(text: str, base: str | None, stamp: tuple[int, int] | None = None) -> Case:
    from robustmbs.study._case_config import validate_config

    return build_case(validate_config(json.loads(text)), base)


def as_case(config: Any) -> Case:
    """``config`` if it is a built :class:`Case`, else the built case of a :class:`CaseConfig`
    (cached per process)."""
    if isinstance(config, Case):
        return config
    if isinstance(config, CaseConfig):
        return case_of(config)
    raise InputError(f"`config` must be a StudyConfig (a validated case file: load_config) or a Case, got "
                     f"{type(config).__name__}")


def case_of(config: CaseConfig, base_dir: str | Path | None = None) -> Case:
    """The built case of ``config`` (cached per process: evaluators rebuild it in workers;
    a model file's modification time and size are part of the key, so that an edited model
    file is read again)."""
    base = None if base_dir is None else str(base_dir)
    stamp = None
    if config.model.file is not None:
        path = Path(config.model.file)
        path = path if path.is_absolute() else (Path.cwd() if base is None else Path(base)) / path
        with contextlib.suppress(OSError):
            st = path.stat()
            stamp = (st.st_mtime_ns, st.st_size)
    return _cached(config.model_dump_json(), base, stamp)


# -- samples of X = (X^d, X^f) ----------------------------------------------------------------------
def parameter_space(case: Case, level: float | None = None) -> ParameterSpace:
    """X^f (and the design variables' dispersions) of a case at an uncertainty level.

    The germs are laid out as the laws of ``[uncertainty]`` (bodies, elements, joints, in
    their tables' order and the model's order within a pattern), then one germ per random
    design variable (``xd_<name>``, a Gamma multiplier of mean 1); the layout does not depend
    on the level (common random numbers across levels). ``case`` may be a Case or its config.
    """
    case = as_case(case)
    random: dict[str, Any] = {w[1]: w[3] for w in case._laws}
    for v in case.variables:
        if v.cov > 0:
            random[f"xd_{v.name}"] = Gamma(mean=1.0, cov=v.cov)
    space = ParameterSpace(random=random)
    return space.scaled(case.config.uncertainty.level if level is None else level)


def sample_parameters(case: Case, indices: Sequence[int] | np.ndarray, level: float, *, repeat: int = 1
                      ) -> tuple[mb.Parameters, np.ndarray]:
    """Per-sample parameters of samples ``indices`` and the design variables' multipliers.

    Returns
    -------
    params : Parameters
        Batch of ``repeat * n`` (copy-major: row ``k n + j`` is sample ``indices[j]``), the
        design variables' parameters at ``d_init`` (see :func:`apply_design`).
    multipliers : ndarray, shape (repeat * n, n_d)
        ``X^d / d`` per sample (1 for a deterministic design variable).
    """
    case = as_case(case)
    idx = np.asarray(indices)
    x = parameter_space(case, level).sample(case.config.seed, idx)
    return _parameters_of(case, x, idx.size, repeat)


def parameters_from_germs(case: Case, germs: np.ndarray, level: float) -> tuple[mb.Parameters, np.ndarray]:
    """:func:`sample_parameters` for given germ vectors (n, n_germs) of :func:`parameter_space`
    (a pick-freeze design's rows, say) instead of the study's sample streams."""
    case = as_case(case)
    germs = np.atleast_2d(np.asarray(germs, float))
    x = parameter_space(case, level).transform(germs)
    return _parameters_of(case, x, germs.shape[0], 1)


def _parameters_of(case: Case, x: dict[str, np.ndarray], n: int, repeat: int) -> tuple[mb.Parameters, np.ndarray]:
    params = case.asm.parameters(n * repeat)

    def rep(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a] * repeat, axis=0) if repeat > 1 else a

    for kind, germ, what, _ in case._laws:
        if kind == "body":
            params.set_body(what, mass=rep(x[f"{germ}.mass"]), inertia=rep(x[f"{germ}.inertia"]),
                            com_offset=rep(x[f"{germ}.com"]))
        elif kind == "element":
            _, ekind, k, c, quantity = what
            table = {"spring": params.spring, "cartesian": params.cartesian, "bushing": params.bushing,
                     "friction": params.friction}[ekind]
            if c is None:
                table[quantity][:, k] = rep(x[germ])
            else:
                table[quantity][:, k, c] = rep(x[germ])
        elif kind == "joint_axis":
            params.set_joint(what, axis=rep(x[germ]))
        elif kind == "joint_point":
            params.set_joint(what, point=rep(x[germ]))
    mult = np.ones((n * repeat, case.n_d))
    for k, v in enumerate(case.variables):
        if v.cov > 0:
            mult[:, k] = rep(x[f"xd_{v.name}"])
    apply_design(case, params, case.d_init, mult)
    return params, mult


def apply_design(case: Case, params: mb.Parameters, d: Any, multipliers: np.ndarray | None = None) -> None:
    """Set the design into ``params`` in place: each target ``= factor * d_k * multiplier``.

    ``d`` has shape (n_d,) (every sample) or (n_samples, n_d).
    """
    S = params.n_samples
    d = np.broadcast_to(np.asarray(d, dtype=float), (S, case.n_d))
    m = np.ones((S, case.n_d)) if multipliers is None else multipliers
    for k, v in enumerate(case.variables):
        value = d[:, k] * m[:, k]
        for t in v.targets:
            x = t.factor * value
            if t.where in ("spring", "cartesian"):
                table = params.spring if t.where == "spring" else params.cartesian
                if t.component is None:
                    table[t.quantity][:, t.index] = x
                else:
                    table[t.quantity][:, t.index, t.component] = x
            elif t.where == "body":
                params.mass[:, t.index] = x
            else:
                params.joint_point[:, t.index, t.component] = x
