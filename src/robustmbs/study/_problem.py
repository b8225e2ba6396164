"""The ride-comfort problem of the paper (section 5) as functions of the design d = (d3, d5).

Two solvers answer "what is G = (G1, G2) for sample i at design d":

- the frequency path (the map and the optimisation): each sample is linearised once about
  its static equilibrium; G is Eq. (7) evaluated on the linearised model's transfer
  functions by a quadrature (:func:`frequency_rule`), straight from the modal form
  (:func:`robustmbs.solvers.weighted_output_power`). Exact for the linearised model but for
  the quadrature (about 1e-6 relative at the least damped corner of the box, 1e-12 at
  d_init, with the default 400 nodes), no time integration, no periodogram noise.
- the time path (the paper's method, the verification): the nonlinear equations of motion
  integrated over a road realisation from the static equilibrium, the periodogram of the
  accelerations after the transient, and Eq. (7).

The speed trick of the frequency path
-------------------------------------
The damping forces are linear in the damping coefficients and vanish at zero velocity, so
the static equilibrium, ``M``, ``K``, ``B`` and the position part ``Dz`` of the outputs do not
depend on d, while ``C`` and the velocity part ``Dv`` are affine in (d3, d5). Each sample is
linearised once, at ``d_ref``, and the slopes ``C3``, ``C5`` (per N s/m) follow in closed
form from the dampers' geometry at the equilibrium (:func:`affine_linear_model`); then for any d

    C(d) = C0 + (d3 - d3_ref) C3 + (d5 - d5_ref) C5,   Dv(d) likewise,

exactly (the map is linear). A design costs only one eigendecomposition of the 68 x 68
state matrix per sample, and G needs nothing of size (samples x frequencies): per sample
and frequency the modal sum, the mixing of the two road tracks (rear wheels: the front
ones delayed by L/V) and the weighted ``|.|^2`` are accumulated in compiled code.

``C3`` (the four suspension dampers) has rank 4, so at a fixed d5 every d3 is a rank-4
update of one modal form per sample (the Woodbury identity), which
:class:`robustmbs.solvers.OutputPowerFamily` reduces to a few polynomials in d3 per
frequency: a further d3 costs 1/150 to 1/270 of a design (benchmarks/bench_frequency.py).
The cost map (a tensor grid: ``rank_update=True`` of
:meth:`RideComfortProblem.performance_batch`) groups its designs by d5 that way, and
:meth:`RideComfortProblem.line` keeps one such family for a search over d3 at a fixed d5.

The PSDs themselves (figures, the comparison with the time path) come from
:func:`response_psd`, on any grid.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustmbs import multibody as mb
from robustmbs.comfort import periodogram, weighted_rms, weighting
from robustmbs.errors import InputError
from robustmbs.models import ReferenceVehicle, reference_vehicle
from robustmbs.solvers import (
    OutputPowerFamily,
    delayed_inputs_mixing,
    transfer_functions,
    transfer_functions_rank_update,
    weighted_output_power,
)
from robustmbs.stochastic import (
    BlockResult,
    Gamma,
    IsoRoad,
    ParameterSpace,
    RandomDirection,
    RandomPoint,
    RandomRigidBody,
    SampleBlock,
    SampleStatus,
    road_tracks,
)
from robustmbs.study._config import StudyConfig, match_names

__all__ = [
    "ComfortLine",
    "LinearBank",
    "LinearisationEvaluator",
    "RideComfortProblem",
    "TimeDomainEvaluator",
    "affine_linear_model",
    "apply_design",
    "build_vehicle",
    "frequency_grid",
    "frequency_rule",
    "parameter_space",
    "response_psd",
    "sample_parameters",
    "time_method",
    "time_run",
]

#: Order of the observation points in every (.., n_out, ..) array: P1 then P2.
POINTS = ("P1", "P2")
#: Names of the per-sample arrays of a linearisation (outputs of LinearisationEvaluator).
LINEAR_FIELDS = ("M", "K", "C0", "C3", "C5", "B", "Dz", "Dv0", "Dv3", "Dv5", "D")


# -- the model and its random parameters ------------------------------------------------------
@functools.lru_cache(maxsize=8)
def _vehicle(items: tuple[tuple[str, Any], ...]) -> tuple[ReferenceVehicle, mb.Assembly]:
    veh = reference_vehicle(**dict(items))
    return veh, veh.model.assemble()


def build_vehicle(config: StudyConfig) -> tuple[ReferenceVehicle, mb.Assembly]:
    """The reference vehicle with the study's overrides, and its assembly (cached per process).

    The dampers are set per sample from the design, so the vehicle is built at ``d_init``.
    """
    return _vehicle(_items(config))


def _items(config: StudyConfig) -> tuple[tuple[str, Any], ...]:
    d3, d5 = config.design.d_init
    return tuple(sorted({**config.model, "d3": d3, "d5": d5}.items()))


@dataclass(frozen=True)
class _JointLaw:
    """Random geometry of one joint: germ names of its axis and point (None: nominal)."""

    joint: str
    axis: str | None
    point: str | None


@dataclass(frozen=True)
class _ElementLaw:
    """Random stiffness of one force element: per component (None for a scalar spring) the
    germ name of its Gamma variable."""

    element: str
    kind: str
    components: tuple[tuple[int | None, str], ...]


def _joint_and_element_laws(config: StudyConfig, asm: mb.Assembly, params: mb.Parameters,
                            ) -> tuple[dict[str, Any], list[_JointLaw], list[_ElementLaw]]:
    """Random inputs of ``[uncertainty.joints]`` and ``[uncertainty.elements]`` (level 1),
    in the tables' order then the model's; a zero hyperparameter adds no random input, so
    that the germ layout, and every number, of a study without them are unchanged."""
    u = config.uncertainty
    random: dict[str, Any] = {}
    joints: list[_JointLaw] = []
    for pattern, names in match_names(u.joints, asm.joint_names).items():
        g = u.joints[pattern]
        for name in names:
            k = asm.joint_index(name)
            axis = point = None
            if g.axis_dispersion > 0:
                axis = f"axis_{name}"
                random[axis] = RandomDirection(params.joint_axis[0, k], g.axis_dispersion)
            if any(h > 0 for h in g.point_halfwidth):
                point = f"point_{name}"
                random[point] = RandomPoint(params.joint_point[0, k], np.asarray(g.point_halfwidth))
            if axis or point:
                joints.append(_JointLaw(name, axis, point))
    elements: list[_ElementLaw] = []
    all_elements = [n for kind in ("spring", "cartesian") for n in asm.element_names[kind]]
    for pattern, names in match_names(u.elements, all_elements).items():
        cov = u.elements[pattern].stiffness_cov
        if cov == 0:
            continue
        for name in names:
            kind, k = asm.element_index(name)
            if kind == "spring":
                nominal = {None: float(params.spring["stiffness"][0, k])}
            else:
                nominal = {c: float(params.cartesian["stiffness"][0, k, c]) for c in range(3)}
            comps = []
            for c, mean in nominal.items():
                if mean > 0:  # a zero stiffness (a free direction) stays zero
                    germ = f"k{'' if c is None else 'xyz'[c]}_{name}"
                    random[germ] = Gamma(mean=mean, cov=cov)
                    comps.append((c, germ))
            if comps:
                elements.append(_ElementLaw(name, kind, tuple(comps)))
    return random, joints, elements


def iso_road(config: StudyConfig) -> IsoRoad:
    """The study's ISO 8608 road: its class and spatial band (``[road]`` of the study file)."""
    return IsoRoad(config.road.road_class, n_band=tuple(config.road.spatial_band))


def parameter_space(config: StudyConfig, level: float | None = None) -> ParameterSpace:
    """X^f of the paper's section 5.2: the body and the four seats as random rigid bodies,
    and the vertical stiffness and damping of the four tyres as Gamma variables; and the
    uncertain joints and internal forces of ``[uncertainty.joints]`` / ``[uncertainty.elements]``.

    Parameters
    ----------
    config : StudyConfig
    level : float, optional
        Uncertainty level scaling every dispersion; default ``config.uncertainty.level``.

    Returns
    -------
    ParameterSpace
        Names ``body``, ``seat_fl`` ... (rigid bodies: ``.mass``, ``.com`` (offset from the
        nominal centre of mass, body frame, m), ``.inertia``) and ``kt_fl`` ..., ``ct_fl`` ...;
        then, where their hyperparameters are non-zero, ``axis_<joint>`` (unit vectors,
        RandomDirection about the nominal axis), ``point_<joint>`` (m, RandomPoint about the
        nominal point), both world frame at the reference configuration, and
        ``kx_<element>``, ``ky_``, ``kz_`` (three-axis spring-dampers) or ``k_<element>``
        (spring-dampers) [N/m], Gamma of mean the nominal stiffness.
        The germ layout does not depend on ``level`` (common random numbers across levels),
        and the joints' and elements' germs come after the vehicle's, so switching them on
        leaves every other sampled value as it was (with the Monte Carlo sampler, whose
        germs of a sample are one stream).

    Notes
    -----
    Each joint and element matched by a pattern is independent of the others. For the
    vehicle's prismatic suspension joints the point has no effect on the motion: the joint
    locks the relative rotation, so the line through any shifted point is the same relative
    motion; the axis does (the wheel travels along it). Stiffness and joint geometry do not
    involve the velocities, so the damping forces remain linear in the dampers and zero at
    the equilibrium: the affine-damping trick of the module notes still holds.

    Examples
    --------
    >>> from robustmbs.study import default_config
    >>> space = parameter_space(default_config())
    >>> space.n_germs
    58
    """
    u = config.uncertainty
    veh, asm = build_vehicle(config)
    params = asm.parameters(1)
    random: dict[str, Any] = {}
    for name, cov, half, disp in (
        ("body", u.body_mass_cov, u.body_com_halfwidth, u.body_inertia_dispersion),
        *((s, u.seat_mass_cov, u.seat_com_halfwidth, u.seat_inertia_dispersion) for s in veh.seats),
    ):
        k = asm.body_index(name)
        random[name] = RandomRigidBody(
            float(params.mass[0, k]), np.zeros(3), params.inertia[0, k],
            mass_cov=cov, com_halfwidth=np.asarray(half), inertia_dispersion=disp,
        )
    for tyre in veh.tyres:
        _, k = asm.element_index(tyre)
        w = tyre.removeprefix("tyre_")
        random[f"kt_{w}"] = Gamma(mean=float(params.cartesian["stiffness"][0, k, 2]), cov=u.tyre_stiffness_cov)
        random[f"ct_{w}"] = Gamma(mean=float(params.cartesian["damping"][0, k, 2]), cov=u.tyre_damping_cov)
    random.update(_joint_and_element_laws(config, asm, params)[0])
    space = ParameterSpace(random=random)
    return space.scaled(u.level if level is None else level)


def sample_parameters(config: StudyConfig, indices: Sequence[int] | np.ndarray, level: float,
                      *, repeat: int = 1) -> mb.Parameters:
    """Per-sample Parameters of the vehicle for samples ``indices`` of the study's seed.

    Parameters
    ----------
    config : StudyConfig
    indices : sequence of int, shape (n,)
        Sample indices; sample ``i`` draws from stream "parameters" of ``(seed, i)``.
    level : float
        Uncertainty level.
    repeat : int
        The batch holds ``repeat`` copies of the ``n`` samples, copy-major (row
        ``k n + j`` is sample ``indices[j]``): one copy per design of a batched run.

    Returns
    -------
    Parameters
        Batch of ``repeat * n``; the dampers are at ``d_init`` (see :func:`apply_design`).
    """
    veh, asm = build_vehicle(config)
    x = parameter_space(config, level).sample(config.seed, np.asarray(indices))
    n = len(indices)
    params = asm.parameters(n * repeat)

    def rep(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a] * repeat, axis=0) if repeat > 1 else a

    for name in ("body", *veh.seats):
        params.set_body(name, mass=rep(x[f"{name}.mass"]), inertia=rep(x[f"{name}.inertia"]),
                        com_offset=rep(x[f"{name}.com"]))
    for tyre in veh.tyres:
        _, k = asm.element_index(tyre)
        w = tyre.removeprefix("tyre_")
        # the vertical component (index 2) of the tyre's three-axis spring-damper
        params.cartesian["stiffness"][:, k, 2] = rep(x[f"kt_{w}"])
        params.cartesian["damping"][:, k, 2] = rep(x[f"ct_{w}"])
    _, joints, elements = _joint_and_element_laws(config, asm, params)
    for j in joints:
        params.set_joint(j.joint, axis=None if j.axis is None else rep(x[j.axis]),
                         point=None if j.point is None else rep(x[j.point]))
    for e in elements:
        kind, k = asm.element_index(e.element)
        stiffness = (params.spring if kind == "spring" else params.cartesian)["stiffness"][:, k].copy()
        for c, germ in e.components:
            if c is None:
                stiffness = rep(x[germ])
            else:
                stiffness[:, c] = rep(x[germ])
        params.set_element(e.element, stiffness=stiffness)
    return params


@functools.lru_cache(maxsize=8)
def _damper_indices(items: tuple[tuple[str, Any], ...]) -> tuple[np.ndarray, np.ndarray]:
    veh, asm = _vehicle(items)
    susp = np.array([asm.element_index(n)[1] for n in veh.suspension_dampers])
    seat = np.array([asm.element_index(n)[1] for n in veh.seat_dampers])
    return susp, seat


def apply_design(config: StudyConfig, params: mb.Parameters, d: Any) -> None:
    """Set the design into ``params`` in place: d3 on the four suspension dampers, d5 on the
    sixteen seat cushion dampers (vertical component of their three-axis spring-dampers).

    ``d`` has shape (2,) (every sample) or (n_samples, 2).
    """
    d = np.asarray(d, dtype=float)
    d = np.broadcast_to(d, (params.n_samples, 2))
    susp, seat = _damper_indices(_items(config))
    params.cartesian["damping"][:, susp, 2] = d[:, 0:1]
    params.cartesian["damping"][:, seat, 2] = d[:, 1:2]


def _zero_inputs(asm: mb.Assembly) -> dict[str, mb.Signal]:
    # A flat road: the static equilibrium and the linearisation take the drivers at 0.
    return {name: mb.Signal(np.zeros(4), 1.0) for name in asm.input_names}


# -- linearisation ------------------------------------------------------------------------------
def _vertical(lm: mb.LinearModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertical rows of the P1/P2 outputs: Dz, Dv (S, 2, n_f), D (S, 3 orders, 2, n_u)."""
    Dz = np.stack([lm.outputs[p][0][:, 2] for p in POINTS], axis=1)
    Dv = np.stack([lm.outputs[p][1][:, 2] for p in POINTS], axis=1)
    # outputs[p][2] is indexed (sample, order of derivative, xyz, input)
    D = np.stack([lm.outputs[p][2][:, :, 2] for p in POINTS], axis=2)
    return Dz, Dv, D


def affine_linear_model(config: StudyConfig, params: mb.Parameters, d_ref: Any,
                        ) -> tuple[dict[str, np.ndarray], mb.LinearModel]:
    """Linearise a batch once at ``d_ref`` and get the damping slopes (module notes).

    Parameters
    ----------
    config : StudyConfig
    params : Parameters
        The batch (its dampers are overwritten).
    d_ref : array_like, shape (2,)
        Reference design [N s/m].

    Returns
    -------
    arrays : dict of ndarray
        :data:`LINEAR_FIELDS`: ``M``, ``K``, ``C0``, ``C3``, ``C5`` (S, n_f, n_f) (C3, C5 per
        N s/m), ``B`` (S, 3, n_f, n_u), ``Dz``, ``Dv0``, ``Dv3``, ``Dv5`` (S, 2, n_f) and ``D``
        (S, 3, 2, n_u): vertical acceleration of P1, P2.
    base : LinearModel
        The linearisation at ``d_ref`` (for :func:`linear_model_at`).
    """
    veh, asm = build_vehicle(config)
    d_ref = np.asarray(d_ref, dtype=float)
    apply_design(config, params, d_ref)
    bm = asm.bind(params, inputs=_zero_inputs(asm))
    eq = mb.static_equilibrium(bm)
    base = mb.linearize(bm, equilibrium=eq, points=veh.observation_points)
    Dz, Dv0, D = _vertical(base)
    out = {"M": base.M, "K": base.K, "C0": base.C, "B": base.B, "Dz": Dz, "Dv0": Dv0, "D": D}
    slopes = _damping_slopes(veh, bm, base)
    for key, (Cj, Dvj) in zip(("3", "5"), slopes, strict=True):
        out["C" + key], out["Dv" + key] = Cj, Dvj
    apply_design(config, params, d_ref)
    return out, base


def _damping_slopes(veh: ReferenceVehicle, bm: mb.BoundModel, base: mb.LinearModel,
                    ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """``(C3, Dv3), (C5, Dv5)``: the slopes of C (S, n_f, n_f) and of the P1/P2 vertical rows
    of Dv (S, 2, n_f) per N s/m of d3 and d5, in closed form.

    Notes
    -----
    :func:`robustmbs.multibody.damping_derivatives`: each damper's force is its coefficient
    times its deflection rate ``g^T x'`` along its axis, so ``dC/dd_j = sum (N^T g)(g^T N)``
    over the dampers of d_j (the four suspension dampers; the vertical axis of the sixteen
    seat cushions' three-axis spring-dampers), and an output point's
    ``dDv/dd_j = -(J_P N) M_z^-1 dC/dd_j``. Exact, no differences: equal to round-off
    (1.5e-15 relative, 64 samples) to the differences of the applied forces that it replaced,
    at 0.05 instead of 2.5 ms per sample (benchmarks/bench_linearisation.py). The slopes
    depend on the geometry at the equilibrium of ``base`` alone, not on the dampers of ``bm``.
    """
    groups = {"d3": [(name, 2) for name in veh.suspension_dampers],
              "d5": [(name, 2) for name in veh.seat_dampers]}
    pts = veh.observation_points
    der = mb.damping_derivatives(bm, base, groups, points={p: pts[p] for p in POINTS})
    out = []
    for j in ("d3", "d5"):
        Dv = np.stack([der[j].outputs[p][:, 2] for p in POINTS], axis=1)
        out.append((der[j].C, Dv))
    return out[0], out[1]


def linear_model_at(base: mb.LinearModel, arrays: Mapping[str, np.ndarray], d_ref: Any, d: Any
                    ) -> mb.LinearModel:
    """The linear model at design ``d`` from the one at ``d_ref`` and the slopes (no new
    linearisation): ``C`` and the velocity part of every output replaced.

    Only the P1/P2 vertical rows of the outputs' ``Dv`` are updated (the ones the study uses).
    """
    dd = np.asarray(d, float) - np.asarray(d_ref, float)
    C = arrays["C0"] + dd[0] * arrays["C3"] + dd[1] * arrays["C5"]
    Dv = arrays["Dv0"] + dd[0] * arrays["Dv3"] + dd[1] * arrays["Dv5"]
    outputs = dict(base.outputs)
    for o, p in enumerate(POINTS):
        Dz_p, Dv_p, D_p = outputs[p]
        Dv_new = Dv_p.copy()
        Dv_new[:, 2] = Dv[:, o]
        outputs[p] = (Dz_p, Dv_new, D_p)
    return dataclasses.replace(base, C=C, outputs=outputs)


# -- frequency responses --------------------------------------------------------------------
#: Gauss-Legendre nodes per panel of the Eq. (7) rule; the number of panels follows from
#: ``solver.n_frequencies`` (benchmarks/bench_frequency.py: the order hardly matters at a
#: given number of nodes, 6 to 12 measured alike, the sharpest resonance peaks do).
_GL_NODES = 8


def frequency_rule(config: StudyConfig, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """The quadrature of Eq. (7): nodes [Hz] and weights [Hz], ``int g df ~ sum_j w_j g(f_j)``.

    Composite Gauss-Legendre in ``ln f``, 8 nodes per panel, panels of equal width in
    ``ln f`` over the part of the comfort band (``solver.band``) where the road PSD is
    non-zero (the road band ``IsoRoad.frequency_band(speed)``: the road PSD is
    discontinuous at its ends, so they are the ends of the rule and nothing is spent where
    the integrand is zero); ``solver.n_frequencies`` nodes, rounded up to whole panels.

    Parameters
    ----------
    config : StudyConfig
    speed : float
        Vehicle speed [m/s].

    Returns
    -------
    f, w : ndarray, shape (n,)
        Nodes, increasing, and positive weights [Hz].

    Notes
    -----
    In ``u = ln f``, ``int g df = int g(e^u) e^u du``: the resonance peaks of the seat
    accelerations have a width proportional to the modal damping ratio in ``u`` at every
    frequency, which is why the panels are uniform there. Convergence against a 12 800-node
    reference, G of 200 samples at d_init and the four corners of the box (worst case, the
    least damped corner d = (200, 100) N s/m): 320 nodes 1.3e-5, 352 5e-6, 400 1.3e-6,
    where the former trapezoid on 400 log-spaced points over the whole band gave 2.9e-5
    (benchmarks/bench_frequency.py prints the table).

    Examples
    --------
    >>> from robustmbs.study import default_config
    >>> f, w = frequency_rule(default_config(), 6.0)
    >>> f.size, round(float(w.sum()), 9), round(float(f[-1]), 2)   # [0.5, 2.83 * 6] Hz
    (400, 16.48, 16.96)
    """
    lo, hi = config.solver.band
    r_lo, r_hi = iso_road(config).frequency_band(speed)
    a, b = max(lo, r_lo), min(hi, r_hi)
    if not a < b:
        raise InputError(
            f"the road band at speed {speed!r} m/s, [{r_lo:g}, {r_hi:g}] Hz, must overlap the comfort band "
            f"`solver.band` {tuple(config.solver.band)} Hz for Eq. (7) to be non-zero"
        )
    n_panels = -(-config.solver.n_frequencies // _GL_NODES)
    x, wx = np.polynomial.legendre.leggauss(_GL_NODES)
    edges = np.linspace(np.log(a), np.log(b), n_panels + 1)
    half = 0.5 * np.diff(edges)[:, None]
    u = (0.5 * (edges[:-1] + edges[1:]))[:, None] + half * x
    f = np.exp(u)
    return f.ravel(), (half * wx * f).ravel()


def frequency_grid(config: StudyConfig, speed: float) -> np.ndarray:
    """The nodes [Hz] of the Eq. (7) quadrature, :func:`frequency_rule`, shape (n,).

    For plots of PSDs any grid will do (:func:`response_psd` takes one); to integrate on
    these nodes use the rule's weights, not a trapezoid.
    """
    return frequency_rule(config, speed)[0]


#: Most complex elements of the transfer functions held at once by :func:`response_psd`
#: ((design, sample) pairs x frequencies x 2 outputs x 4 inputs): ~128 MB.
_H_ELEMENTS = 8_000_000


def response_psd(arrays: Mapping[str, np.ndarray], d_ref: Any, ds: Any, f: np.ndarray, *,
                 speed: float, wheelbase: float, road: IsoRoad, method: str = "modal",
                 threads: int = 1, rank_update: bool = False) -> np.ndarray:
    """One-sided PSD of the P1/P2 vertical accelerations for each design and sample.

    Parameters
    ----------
    arrays : mapping
        A linearisation (:func:`affine_linear_model`), batch of S samples.
    d_ref : array_like, shape (2,)
        Its reference design [N s/m].
    ds : array_like, shape (n_designs, 2)
        Designs [N s/m].
    f : ndarray, shape (n_f,)
        Frequencies [Hz].
    speed, wheelbase : float
        [m/s], [m]: the rear wheels see the front tracks delayed by ``L / V``.
    road : IsoRoad
    method : {"modal", "direct"}
        :func:`robustmbs.solvers.transfer_functions`: eigendecomposition of the state matrix
        (fast) or a linear solve per frequency (the oracle; also used for any sample whose
        eigenvectors are ill-conditioned).
    threads : int
        Threads of the transfer functions (the result does not depend on it).
    rank_update : bool
        Designs that share their d5 with at least one other design (a tensor grid: the cost
        map) are evaluated by :func:`robustmbs.solvers.transfer_functions_rank_update`: one
        eigendecomposition per sample and d5, the d3 values by rank-4 updates (``C3``, the
        four suspension dampers). The same numbers to rounding (seen: 1e-12 relative), about
        8 times faster on a 21 x 21 grid (measured). Only with ``method="modal"``.

    Returns
    -------
    ndarray, shape (n_designs, S, 2, n_f)
        [(m/s^2)^2/Hz].

    Notes
    -----
    With ``H`` the FRF from the four wheel inputs (FL, FR, RL, RR) to the accelerations, and
    the rear inputs the front ones delayed, ``U_rear = e^{-i w tau} U_front`` (``tau = L/V``),
    the two independent tracks of PSD ``S_r(f)`` give
    ``S_y = (|H_FL + H_RL e^{-i w tau}|^2 + |H_FR + H_RR e^{-i w tau}|^2) S_r(f)``, the
    diagonal of ``conj(H) S_in H^T`` with ``S_in`` of :func:`robustmbs.stochastic.wheel_psd_matrix`.
    The (design, sample) pairs are evaluated together, in chunks: one batched
    eigendecomposition per chunk, with only the two vertical output rows and the four inputs.
    """
    ds = np.atleast_2d(np.asarray(ds, dtype=float))
    dd = ds - np.asarray(d_ref, float)
    f = np.asarray(f, float)
    w = 2.0 * np.pi * f
    M, K, B, Dz, D = arrays["M"], arrays["K"], arrays["B"], arrays["Dz"], arrays["D"]
    S, nds = M.shape[0], ds.shape[0]
    Sr = road.psd_temporal(f, speed)
    shift = np.exp(-1j * w * (wheelbase / speed))
    out = np.empty((nds, S, len(POINTS), w.size))
    if rank_update and method == "modal":
        d5s, group = np.unique(ds[:, 1], return_inverse=True)
        single = np.ones(nds, dtype=bool)
        for g in range(d5s.size):
            js = np.flatnonzero(group == g)
            if js.size < 2:
                continue
            single[js] = False
            out[js] = _psd_rank_update(arrays, dd[js], f, shift, Sr, threads)
        rest = np.flatnonzero(single)
        if rest.size:
            out[rest] = response_psd(arrays, d_ref, ds[rest], f, speed=speed, wheelbase=wheelbase, road=road,
                                     method=method, threads=threads)
        return out
    pairs = np.arange(nds * S)  # design-major: pair p is design p // S, sample p % S
    chunk = max(1, _H_ELEMENTS // (w.size * len(POINTS) * B.shape[-1]))
    for lo in range(0, pairs.size, chunk):
        p = pairs[lo : lo + chunk]
        j, i = p // S, p % S
        C = arrays["C0"][i] + dd[j, 0, None, None] * arrays["C3"][i] + dd[j, 1, None, None] * arrays["C5"][i]
        Dv = arrays["Dv0"][i] + dd[j, 0, None, None] * arrays["Dv3"][i] + dd[j, 1, None, None] * arrays["Dv5"][i]
        H = transfer_functions(M[i], C, K[i], B[i], Dz[i], Dv, D[i], f, method=method, threads=threads)
        left = H[..., 0] + H[..., 2] * shift[None, :, None]
        right = H[..., 1] + H[..., 3] * shift[None, :, None]
        psd = (left.real**2 + left.imag**2 + right.real**2 + right.imag**2) * Sr[None, :, None]
        out[j, i] = np.moveaxis(psd, 1, 2)
    return out


def _psd_rank_update(arrays: Mapping[str, np.ndarray], dd: np.ndarray, f: np.ndarray, shift: np.ndarray,
                     Sr: np.ndarray, threads: int) -> np.ndarray:
    """PSDs (n_designs, S, 2, n_f) of designs of one d5 (offsets ``dd`` from d_ref, (n_designs, 2)):
    the modal form at (d3_ref, d5), the d3 offsets as rank-r updates by ``C3`` and ``Dv3``."""
    M, K, B, Dz, D = arrays["M"], arrays["K"], arrays["B"], arrays["Dz"], arrays["D"]
    S, nds = M.shape[0], dd.shape[0]
    out = np.empty((nds, S, len(POINTS), f.size))
    chunk = max(1, _H_ELEMENTS // (nds * f.size * len(POINTS) * B.shape[-1]))
    d5 = dd[0, 1]
    for lo in range(0, S, chunk):
        i = slice(lo, lo + chunk)
        C = arrays["C0"][i] + d5 * arrays["C5"][i]
        Dv = arrays["Dv0"][i] + d5 * arrays["Dv5"][i]
        H = transfer_functions_rank_update(M[i], C, K[i], B[i], Dz[i], Dv, D[i], f, dC=arrays["C3"][i],
                                           dDv=arrays["Dv3"][i], scales=dd[:, 0], threads=threads)
        left = H[..., 0] + H[..., 2] * shift[:, None]  # (S_chunk, n_designs, n_f, 2)
        right = H[..., 1] + H[..., 3] * shift[:, None]
        psd = (left.real**2 + left.imag**2 + right.real**2 + right.imag**2) * Sr[:, None]
        out[:, i] = np.moveaxis(psd, (0, 1, 2, 3), (1, 0, 3, 2))
    return out


# -- Monte Carlo evaluators (picklable: run in worker processes) ------------------------------
@dataclass(frozen=True)
class LinearisationEvaluator:
    """Evaluator of the Monte Carlo driver: the affine linearisation of each sample.

    Outputs :data:`LINEAR_FIELDS`, one row per sample. At level 0 every sample is the nominal
    model: it is linearised once and repeated.
    """

    config: StudyConfig
    level: float
    d_ref: tuple[float, float]

    def __call__(self, block: SampleBlock) -> BlockResult:
        idx = block.indices[:1] if self.level == 0.0 else block.indices
        params = sample_parameters(self.config, idx, self.level)
        arrays, _ = affine_linear_model(self.config, params, self.d_ref)
        if self.level == 0.0:
            arrays = {k: np.repeat(v, len(block), axis=0) for k, v in arrays.items()}
        return BlockResult(arrays)


def time_method(config: StudyConfig) -> str:
    """The integrator of the time path: the configured one, or for "auto" a compiled fast
    path if the engine offers one, else "rk4"."""
    m = config.solver.time_method
    if m != "auto":
        return m
    fast = [x for x in mb.METHODS if any(k in x.lower() for k in ("kernel", "numba", "fast", "compiled"))]
    return fast[0] if fast else "rk4"


@dataclass(frozen=True)
class TimeRecord:
    """Length and step of the time path's records [s]."""

    duration: float
    dt: float
    transient: float
    fade_in: float


def time_record(config: StudyConfig) -> TimeRecord:
    """The records of the time path: the budget's shortened ones, else the road's."""
    b, r = config.budget, config.road
    duration = r.duration if b.time_duration is None else b.time_duration
    transient = r.transient if b.time_transient is None else b.time_transient
    return TimeRecord(
        duration=duration,
        dt=r.dt if b.time_dt is None else b.time_dt,
        transient=transient,
        fade_in=min(r.fade_in, transient),
    )


@dataclass(frozen=True)
class TimeDomainEvaluator:
    """Evaluator of the Monte Carlo driver: the paper's method at several designs.

    For each sample: its parameters (stream "parameters", the same as the frequency path's),
    its road (stream "excitation": ISO 8608 tracks, left and right independent, rear = front
    delayed by L/V and 0 before, a raised-cosine fade-in of ``fade_in`` s so that the run
    starts from the flat-road equilibrium without a step), the nonlinear integration from the
    static equilibrium, the periodogram (Hann) after the transient, Eq. (7).

    Outputs ``G`` (n_designs, 2) [m/s^2] and ``psd`` (n_designs, 2, n_f) [(m/s^2)^2/Hz] on the
    periodogram's grid up to the top of the comfort band.
    """

    config: StudyConfig
    designs: tuple[tuple[float, float], ...]
    speed: float
    level: float

    def frequencies(self) -> np.ndarray:
        rec = time_record(self.config)
        n = math.floor(rec.duration / rec.dt * (1.0 + 1e-12)) + 1
        n_kept = n - math.ceil(rec.transient / rec.dt - 1e-9)
        f = np.fft.rfftfreq(n_kept, rec.dt)
        return f[f <= self.config.solver.band[1] * (1.0 + 1e-12)]

    def __call__(self, block: SampleBlock) -> BlockResult:
        run = time_run(self.config, self.designs, self.speed, self.level, block.indices,
                       block.generators("excitation"))
        keep = run["f"] <= self.config.solver.band[1] * (1.0 + 1e-12)
        return BlockResult({"G": run["G"], "psd": run["psd"][..., keep]}, status=run["status"],
                           message=run["message"])


def time_run(config: StudyConfig, designs: Sequence[Sequence[float]], speed: float, level: float,
             indices: Sequence[int] | np.ndarray, rngs: Sequence[np.random.Generator]) -> dict[str, Any]:
    """The time path for samples ``indices`` at each design (see :class:`TimeDomainEvaluator`).

    Returns
    -------
    dict
        ``t`` (n_t,) [s]; ``acc`` (n, n_designs, 2, n_t) [m/s^2] vertical accelerations of
        P1, P2; ``road`` (n, 4, n_t) [m] wheel inputs (FL, FR, RL, RR); ``f`` (n_f,) [Hz] and
        ``psd`` (n, n_designs, 2, n_f) the periodogram after the transient; ``G``
        (n, n_designs, 2) [m/s^2]; ``status`` (n,) int8 and ``message``.
    """
    veh, asm = build_vehicle(config)
    rec = time_record(config)
    n, nd = len(indices), len(designs)
    params = sample_parameters(config, indices, level, repeat=nd)
    apply_design(config, params, np.repeat(np.asarray(designs, float), n, axis=0))
    tracks = road_tracks(
        iso_road(config), speed=speed, duration=rec.duration, dt=rec.dt,
        wheelbase=veh.wheelbase, rngs=list(rngs), fade_in=rec.fade_in,
    )
    wheels = tracks.wheel_inputs()  # (n, 4, n_t) in FL, FR, RL, RR order = veh.inputs
    inputs = {name: mb.Signal(np.tile(wheels[:, j], (nd, 1)), rec.dt) for j, name in enumerate(veh.inputs)}
    bm = asm.bind(params, inputs=inputs)
    eq = mb.static_equilibrium(bm)
    res = mb.simulate(bm, t_end=rec.duration, dt=rec.dt, method=time_method(config), initial=eq.state,
                      bodies=None, points=veh.observation_points)
    acc = np.stack([res.point(p, "acc")[..., 2] for p in POINTS], axis=1)  # (nd n, 2, n_t)
    status = np.asarray(res.status).reshape(nd, n)
    ok = np.all(status == 0, axis=0)
    messages = [list(res.message)[k * n : (k + 1) * n] for k in range(nd)]
    # a diverged run is reported by status; zeros keep the spectral estimate finite
    acc = np.where(np.isfinite(acc), acc, 0.0)
    spec = periodogram(acc, 1.0 / rec.dt, transient=rec.transient)
    G = weighted_rms(spec.f, spec.S, kind="Wk", band=config.solver.band)

    def by_sample(a: np.ndarray) -> np.ndarray:
        return np.moveaxis(a.reshape(nd, n, *a.shape[1:]), 0, 1)

    return {
        "t": np.asarray(res.t), "acc": by_sample(acc), "road": wheels, "f": spec.f, "psd": by_sample(spec.S),
        "G": by_sample(G),
        "status": np.where(ok, SampleStatus.OK, SampleStatus.DIVERGED).astype(np.int8),
        "message": tuple(
            "" if ok[j] else "nonlinear integration failed: " + "; ".join(
                f"design {k}: {messages[k][j]}" for k in range(nd) if messages[k][j])
            for j in range(n)
        ),
    }


# -- the problem for the design layer -----------------------------------------------------------
@dataclass(frozen=True, eq=False)
class LinearBank:
    """The linearised samples of one uncertainty level: arrays of :data:`LINEAR_FIELDS`
    (batch axis first, N samples), which samples are valid, and the reference design."""

    arrays: Mapping[str, np.ndarray]
    ok: np.ndarray
    d_ref: tuple[float, float]

    @property
    def n_samples(self) -> int:
        return int(self.ok.size)

    @functools.cached_property
    def valid(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Indices of the valid samples and their arrays (computed once, shared by every call)."""
        good = np.flatnonzero(self.ok)
        return good, {k: np.ascontiguousarray(v[good]) for k, v in self.arrays.items()}

    def head(self, n: int) -> LinearBank:
        """The first ``n`` samples."""
        return LinearBank({k: v[:n] for k, v in self.arrays.items()}, self.ok[:n], self.d_ref)

    def psd(self, ds: Any, f: np.ndarray, *, speed: float, wheelbase: float, road: IsoRoad,
            method: str = "modal", threads: int = 1, rank_update: bool = False) -> np.ndarray:
        """Response PSDs (n_designs, N, 2, n_f); NaN for invalid samples (``rank_update``:
        see :func:`response_psd`)."""
        out = np.full((np.atleast_2d(ds).shape[0], self.n_samples, len(POINTS), f.size), np.nan)
        good, arrays = self.valid
        if good.size:
            out[:, good] = response_psd(arrays, self.d_ref, ds, f, speed=speed, wheelbase=wheelbase,
                                        road=road, method=method, threads=threads, rank_update=rank_update)
        return out


#: (design, sample) pairs per call of the plain path: bounds the copies of their matrices
#: (about 40 kB a pair).
_PAIR_CHUNK = 1024
#: Samples per family of the grouped path (about 160 kB a sample on 400 nodes).
_FAMILY_CHUNK = 256


class RideComfortProblem:
    """``performance(d, level)`` and ``performance_batch(ds, level)`` for robustmbs.design.

    Parameters
    ----------
    config : StudyConfig
    speed : float
        Vehicle speed [m/s].
    bank : callable
        ``bank(level) -> LinearBank``: the linearised samples of a level (the runner reads
        them through the Monte Carlo driver and its store; called once per level).
    n_samples : int
        Samples used (the first ``n_samples`` of the bank): N of the design layer.
    threads : int
        Threads over samples of the frequency path (default 1; the runner passes its worker
        count). The numbers do not depend on it.
    lines : int
        How many :meth:`line` objects :meth:`performance` keeps, by d5 (default 0: none, each
        design on its own); see there.

    Attributes
    ----------
    f, quadrature_weights : ndarray, shape (n,)
        The Eq. (7) rule, :func:`frequency_rule` [Hz].
    weights : ndarray, shape (n,)
        ``quadrature_weights * Wk(f)^2 * S_r(f)``: with unit-PSD tracks, ``G^2`` is the
        weighted power of :func:`robustmbs.solvers.weighted_output_power`.
    mixing : ndarray of complex, shape (n, 4, 2)
        The wheels [FL, FR, RL, RR] from the left and right tracks, the rear ones delayed by
        ``wheelbase / speed`` (:func:`robustmbs.solvers.delayed_inputs_mixing`).

    Notes
    -----
    Row ``i`` of every G is sample ``i`` at every design and level (common random numbers).
    G is ``(n_designs, N, 2)`` [m/s^2]; ``ok`` is False, and G NaN, for a sample that is not
    valid in the bank or whose linear model at that design is unstable.

    Examples
    --------
    The nominal vehicle at d_init (one sample, level 0) on the calibrated road:

    >>> from robustmbs.study import default_config
    >>> cfg = default_config()
    >>> arrays, _ = affine_linear_model(cfg, sample_parameters(cfg, [0], 0.0), cfg.design.d_init)
    >>> bank = LinearBank(arrays, np.ones(1, bool), tuple(cfg.design.d_init))
    >>> prob = RideComfortProblem(cfg, speed=6.1218, bank=lambda level: bank, n_samples=1)
    >>> G, ok = prob.performance(cfg.design.d_init, 0.0)
    >>> np.round(G[0], 3).tolist(), bool(ok[0])
    ([0.82, 0.911], True)
    >>> line = prob.line(318.0, 0.0)                 # d5 = 318: any d3 is cheap now
    >>> G3, _ = line.G([2217.0, 1000.0])
    >>> round(float(G3[0, 0, 0]), 3)
    0.82
    """

    def __init__(self, config: StudyConfig, *, speed: float, bank: Callable[[float], LinearBank],
                 n_samples: int, threads: int = 1, lines: int = 0):
        self.config = config
        self.threads = int(threads)
        if isinstance(lines, bool) or not isinstance(lines, (int, np.integer)) or lines < 0:
            raise InputError(f"`lines` must be an integer >= 0 (lines kept), got {lines!r}")
        self.lines = int(lines)
        self._lines: collections.OrderedDict[tuple[float, float], ComfortLine] = collections.OrderedDict()
        self._copies: dict[float, int] = {}
        self._solved_banks: dict[float, LinearBank] = {}
        self.speed = float(speed)
        self.n_samples = int(n_samples)
        self._bank_fn = bank
        self._banks: dict[float, LinearBank] = {}
        self.road = iso_road(config)
        self.wheelbase = build_vehicle(config)[0].wheelbase
        self.f, self.quadrature_weights = frequency_rule(config, self.speed)
        self.weights = self.quadrature_weights * weighting(self.f, "Wk") ** 2 * self.road.psd_temporal(
            self.f, self.speed)
        self.mixing = delayed_inputs_mixing(self.f, delay=self.wheelbase / self.speed)
        self.n_evaluations = 0
        self._factors: dict[tuple[float, int | None, int | None], tuple[np.ndarray, np.ndarray]] = {}

    def bank(self, level: float) -> LinearBank:
        """The first ``n_samples`` of the level's bank (read once per level)."""
        level = float(level)
        if level not in self._banks:
            self._banks[level] = self._bank_fn(level).head(self.n_samples)
        return self._banks[level]

    def _solved(self, level: float) -> LinearBank:
        """The bank the solvers see: :meth:`bank`, or, when its samples are all one and the
        same model (level 0: the nominal model repeated), that one sample; every G is then
        repeated to ``n_samples`` rows (:meth:`_repeat`: the same numbers at 1/N of the cost)."""
        level = float(level)
        if level not in self._copies:
            b = self.bank(level)
            same = b.n_samples > 1 and bool(np.all(b.ok)) and all(
                bool(np.all(v == v[:1])) for v in b.arrays.values())
            self._copies[level] = b.n_samples if same else 1
            self._solved_banks[level] = b.head(1) if same else b
        return self._solved_banks[level]

    def _repeat(self, level: float, G: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """G (n, N, 2) and ok (n, N) with a repeated bank's one sample repeated N times."""
        reps = self._copies.get(float(level), 1)
        if reps == 1:
            return G, ok
        return np.repeat(G, reps, axis=1), np.repeat(ok, reps, axis=1)

    def psd(self, ds: Any, level: float, f: np.ndarray | None = None, *, rank_update: bool = False
            ) -> np.ndarray:
        """PSDs (n_designs, N, 2, n_f) on ``f`` (default: the nodes of the Eq. 7 rule)."""
        S = self._solved(level).psd(ds, self.f if f is None else f, speed=self.speed,
                                 wheelbase=self.wheelbase, road=self.road, threads=self.threads,
                                 rank_update=rank_update)
        return np.repeat(S, self._copies.get(float(level), 1), axis=1)

    # -- the frequency path -----------------------------------------------------------------
    def _plain(self, arrays: Mapping[str, np.ndarray], d_ref: np.ndarray, ds: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Weighted power (n_designs, S, 2) and stability (n_designs, S), one modal form per
        (design, sample)."""
        S, nds = arrays["M"].shape[0], ds.shape[0]
        dd = ds - d_ref
        power = np.empty((nds, S, len(POINTS)))
        stable = np.empty((nds, S), dtype=bool)
        pairs = np.arange(nds * S)  # design-major: pair p is design p // S, sample p % S
        for lo in range(0, pairs.size, _PAIR_CHUNK):
            p = pairs[lo : lo + _PAIR_CHUNK]
            j, i = p // S, p % S
            C = arrays["C0"][i] + dd[j, 0, None, None] * arrays["C3"][i] + dd[j, 1, None, None] * arrays["C5"][i]
            Dv = arrays["Dv0"][i] + dd[j, 0, None, None] * arrays["Dv3"][i] + dd[j, 1, None, None] * arrays["Dv5"][i]
            r = weighted_output_power(arrays["M"][i], C, arrays["K"][i], arrays["B"][i], arrays["Dz"][i], Dv,
                                      arrays["D"][i], self.f, self.weights, self.mixing, threads=self.threads)
            power[j, i] = r.power
            stable[j, i] = ~r.unstable
        return power, stable

    def _family(self, level: float, d5: float, samples: slice = slice(None)) -> OutputPowerFamily:
        """The family over d3 at ``d5`` (base: d3 = d3_ref) of the valid samples ``samples``."""
        bank = self._solved(level)
        _, arrays = bank.valid
        dd5 = d5 - bank.d_ref[1]
        sub = {k: v[samples] for k, v in arrays.items()}
        # the thin factors of C3 do not depend on d5: factorised once per level and samples
        key = (float(level), samples.start, samples.stop)
        fam = OutputPowerFamily(sub["M"], sub["C0"] + dd5 * sub["C5"], sub["K"], sub["B"], sub["Dz"],
                                sub["Dv0"] + dd5 * sub["Dv5"], sub["D"], self.f, self.weights, self.mixing,
                                dC=self._factors.get(key, sub["C3"]), dDv=sub["Dv3"], threads=self.threads)
        self._factors[key] = fam.factors
        return fam

    def _grouped(self, level: float, d5: float, d3s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_plain` for designs sharing ``d5``: one family per chunk of samples."""
        bank = self._solved(level)
        S = bank.valid[0].size
        power = np.empty((d3s.size, S, len(POINTS)))
        stable = np.empty((d3s.size, S), dtype=bool)
        for lo in range(0, S, _FAMILY_CHUNK):
            sl = slice(lo, min(S, lo + _FAMILY_CHUNK))
            fam = self._family(level, d5, sl)
            r = fam.power(d3s - bank.d_ref[0])
            power[:, sl] = np.swapaxes(r.power, 0, 1)
            stable[:, sl] = ~r.unstable[None, :]
        return power, stable

    def performance_batch(self, ds: Any, level: float = 1.0, *, rank_update: bool = False
                          ) -> tuple[np.ndarray, np.ndarray]:
        """G (n_designs, N, 2) [m/s^2] and ok (n_designs, N) at designs ``ds`` (n_designs, 2).

        G is Eq. (7) by :func:`frequency_rule` on the linearised model of each (design,
        sample), from :func:`robustmbs.solvers.weighted_output_power` (no PSD arrays). With
        ``rank_update`` (the cost map: ``ds`` a tensor grid, any size) the designs that share
        their d5 with another are taken one d5 at a time by
        :class:`robustmbs.solvers.OutputPowerFamily` (one modal form per sample and d5, the
        d3 values as rank-4 updates); the numbers are those of the default path to rounding.
        """
        ds = np.atleast_2d(np.asarray(ds, float))
        if self._lines and not rank_update:
            # designs on a kept line (the neighbours of a "nested" optimum along d3) from it
            keys = [(float(level), float(d5)) for d5 in ds[:, 1]]
            on = np.array([k in self._lines for k in keys])
            if on.any():
                parts = {int(j): self._lines[keys[j]].G(ds[j, :1]) for j in np.flatnonzero(on)}
                rest = np.flatnonzero(~on)
                if rest.size:
                    G_rest, ok_rest = self.performance_batch(ds[rest], level)
                    parts.update({int(j): (G_rest[k : k + 1], ok_rest[k : k + 1]) for k, j in enumerate(rest)})
                return (np.concatenate([parts[j][0] for j in range(ds.shape[0])]),
                        np.concatenate([parts[j][1] for j in range(ds.shape[0])]))
        bank = self._solved(level)
        good, arrays = bank.valid
        nds = ds.shape[0]
        G = np.full((nds, bank.n_samples, len(POINTS)), np.nan)
        ok = np.zeros((nds, bank.n_samples), dtype=bool)
        if good.size:
            d_ref = np.asarray(bank.d_ref, float)
            power = np.empty((nds, good.size, len(POINTS)))
            stable = np.empty((nds, good.size), dtype=bool)
            single = np.ones(nds, dtype=bool)
            if rank_update:
                d5s, group = np.unique(ds[:, 1], return_inverse=True)
                for g in range(d5s.size):
                    js = np.flatnonzero(group == g)
                    if js.size > 1:
                        single[js] = False
                        power[js], stable[js] = self._grouped(level, float(d5s[g]), ds[js, 0])
            rest = np.flatnonzero(single)
            if rest.size:
                power[rest], stable[rest] = self._plain(arrays, d_ref, ds[rest])
            fine = stable & np.all(np.isfinite(power), axis=-1)
            G[:, good] = np.sqrt(np.where(fine[..., None], power, np.nan))
            ok[:, good] = fine
        self.n_evaluations += nds
        return self._repeat(level, G, ok)

    def performance(self, d: Any, level: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """G (N, 2) [m/s^2] and ok (N,) at one design ``d`` (2,).

        With ``lines > 0`` the design is evaluated through the kept :meth:`line` of its d5
        (built at the first design of that d5, the least recently used one dropped beyond
        ``lines``): a search that moves d3 at a fixed d5, like the "nested" optimiser of
        :func:`robustmbs.design.optimize`, pays one modal form per sample and d5 only.
        :meth:`performance_batch` (without ``rank_update``) also takes the designs whose d5
        has a kept line from it, and builds none.
        """
        d = np.asarray(d, float)
        if not self.lines:
            G, ok = self.performance_batch(d[None], level)
            return G[0], ok[0]
        key = (float(level), float(d[1]))
        line = self._lines.get(key)
        if line is None:
            line = self._lines[key] = self.line(d[1], level)
            while len(self._lines) > self.lines:
                self._lines.popitem(last=False)
        self._lines.move_to_end(key)
        G, ok = line.G(d[:1])
        return G[0], ok[0]

    def line(self, d5: float, level: float = 1.0) -> ComfortLine:
        """G along d3 at a fixed ``d5``: one modal form per sample now, any d3 cheap later.

        Parameters
        ----------
        d5 : float
            Seat damping [N s/m].
        level : float
            Uncertainty level.

        Returns
        -------
        ComfortLine
            ``line.G(d3s) -> (G (n, N, 2), ok (n, N))``, the numbers of
            :meth:`performance_batch` at ``(d3, d5)`` for each ``d3`` of ``d3s`` (to rounding,
            about 1e-12 relative); its per-sample, per-frequency data (``nbytes``, about
            390 bytes a sample and node: 78 MB for 500 samples on 400 nodes) lives as long as
            the object.
        """
        return ComfortLine(self, float(d5), float(level))


class ComfortLine:
    """G of every sample of a :class:`RideComfortProblem` along d3 at one d5 and level.

    Built by :meth:`RideComfortProblem.line`: one modal form per sample (at
    d3 = d3_ref), then :meth:`G` costs 1/150 to 1/270 of a design per d3 value
    (:class:`robustmbs.solvers.OutputPowerFamily`); for a 1-D search over d3.
    """

    def __init__(self, problem: RideComfortProblem, d5: float, level: float):
        self.problem = problem
        self.d5 = d5
        self.level = level
        bank = problem._solved(level)
        self._good = bank.valid[0]
        self._n = bank.n_samples
        self._d_ref = np.asarray(bank.d_ref, float)
        self._family = problem._family(level, d5) if self._good.size else None

    @property
    def nbytes(self) -> int:
        """Memory of the kept per-frequency data [bytes]."""
        return 0 if self._family is None else self._family.nbytes

    def G(self, d3s: Any) -> tuple[np.ndarray, np.ndarray]:
        """G (n, N, 2) [m/s^2] and ok (n, N) at the designs ``(d3, d5)``, ``d3`` in ``d3s``."""
        d3 = np.atleast_1d(np.asarray(d3s, dtype=float))
        if d3.ndim != 1 or d3.size < 1 or not np.all(np.isfinite(d3)):
            raise InputError(f"`d3s` must be a 1-D array of finite dampings [N s/m], got {d3s!r}")
        G = np.full((d3.size, self._n, len(POINTS)), np.nan)
        ok = np.zeros((d3.size, self._n), dtype=bool)
        if self._family is not None:
            r = self._family.power(d3 - self._d_ref[0])
            power = np.swapaxes(r.power, 0, 1)
            fine = ~r.unstable[None, :] & np.all(np.isfinite(power), axis=-1)
            G[:, self._good] = np.sqrt(np.where(fine[..., None], power, np.nan))
            ok[:, self._good] = fine
        self.problem.n_evaluations += d3.size
        return self.problem._repeat(self.level, G, ok)
