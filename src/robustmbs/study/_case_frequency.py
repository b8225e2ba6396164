"""The frequency path of a case: G from the linearised model of each (design, sample).

Each sample is linearised about its static equilibrium and every performance component is
an output row ``y = Dz z + Dv z' + D0 u + D1 u' + D2 u''`` of that linear model:

- an acceleration: the observation point's acceleration rows along the direction;
- a relative displacement: the two points' relative acceleration rows, with
  ``(2 pi f)^-4`` in the weight (``|X| = |A| / w^2`` for the stationary response, f > 0);
- an element force: ``k delta + c delta'`` with ``delta = g^T N z`` the element's deflection
  along its axis (``g^T N``: the rates of :func:`robustmbs.multibody.damping_derivatives`),
  and the driven massless end's input in ``D0``, ``D1``.

``G_k^2 = sum_j w_j W_k(f_j)^2 sum_t |(H(f_j) L(f_j))[k, t]|^2`` (Eq. 7 with the
excitation's mixing ``L``) by :func:`robustmbs.solvers.weighted_output_power`, one call per
distinct weight (components of one weighting share a modal form).

Two routes, the same numbers where both apply (tests):

- **affine** (every design variable a damping coefficient of dampers between dynamic bodies):
  the damping forces vanish at the equilibrium, so ``M``, ``K``, ``B`` and ``Dz`` do not depend
  on d and ``C``, ``Dv`` are affine in d with closed-form slopes; one linearisation per
  sample, each design an eigenproblem; designs that differ in the first variable alone are
  rank updates of one modal form (:class:`robustmbs.solvers.OutputPowerFamily`);
- **general** (stiffness, mass, rest length, joint geometry): the model is re-linearised at
  each design (static equilibrium and linearisation per design and sample).
"""

from __future__ import annotations

import collections
import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustmbs import multibody as mb
from robustmbs.errors import InputError
from robustmbs.solvers import OutputPowerFamily, weighted_output_power
from robustmbs.stochastic import BlockResult, SampleBlock
from robustmbs.study._case import (
    Case,
    apply_design,
    case_of,
    parameter_space,
    parameters_from_germs,
    sample_parameters,
)
from robustmbs.study._case_config import CaseConfig

__all__ = ["CaseBank", "CaseLinearisation", "CaseProblem", "frequency_rule", "linear_arrays", "mixing"]

#: Gauss-Legendre nodes per panel of the Eq. (7) rule (as the reference study's rule).
_GL_NODES = 8


def _zero_inputs(asm: mb.Assembly) -> dict[str, mb.Signal]:
    # the static equilibrium and the linearisation take the drivers at 0
    return {name: mb.Signal(np.zeros(4), 1.0) for name in asm.input_names}


def _band(case: Case, speed: float | None, band: tuple[float, float] | None = None) -> tuple[float, float]:
    lo, hi = case.config.solver.band if band is None else band
    ex = case.excitation
    if ex.kind == "iso8608":
        r_lo, r_hi = ex.road.frequency_band(speed)
    else:
        r_lo, r_hi = ex.band
    a, b = max(lo, r_lo), min(hi, r_hi)
    if not a < b:
        raise InputError(f"the excitation's band [{r_lo:g}, {r_hi:g}] Hz (speed {speed!r} m/s) must overlap "
                         f"`solver.band` {tuple(case.config.solver.band)} Hz for Eq. (7) to be non-zero")
    return a, b


def frequency_rule(case: Case, speed: float | None, band: tuple[float, float] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (7)'s quadrature on the case: composite Gauss-Legendre in ``ln f``, 8 nodes per
    panel, over the part of ``band`` (default ``solver.band``) where the excitation's PSD is
    non-zero.

    Returns
    -------
    f, w : ndarray, shape (n,)
        Nodes [Hz], increasing, and weights [Hz]: ``int g df ~ sum w_j g(f_j)``.
    """
    a, b = _band(case, speed, band)
    n_panels = -(-case.config.solver.n_frequencies // _GL_NODES)
    x, wx = np.polynomial.legendre.leggauss(_GL_NODES)
    edges = np.linspace(np.log(a), np.log(b), n_panels + 1)
    half = 0.5 * np.diff(edges)[:, None]
    u = (0.5 * (edges[:-1] + edges[1:]))[:, None] + half * x
    f = np.exp(u)
    return f.ravel(), (half * wx * f).ravel()


def mixing(case: Case, f: np.ndarray, speed: float | None) -> np.ndarray:
    """``L(f)`` (n_f, n_u, n_tracks): each driver from its track, delayed by its distance
    behind the foremost input over the speed (ISO road), or scaled by the square root of its
    PSD (kind 'psd'); drivers without an input name are not excited (zero rows)."""
    ex = case.excitation
    L = np.zeros((f.size, len(ex.drivers), max(ex.n_tracks, 1)), dtype=complex)
    if ex.matrix is not None:  # correlated inputs: each driver its input's row of a root of S(f)
        root = ex.factor(f)
        for u, t in enumerate(ex.track):
            if t >= 0:
                L[:, u, :] = root[:, t, :]
        return L
    for u, (t, dist) in enumerate(zip(ex.track, ex.delay_distance, strict=True)):
        if t < 0:
            continue
        if ex.kind == "iso8608":
            L[:, u, t] = np.exp(-2j * np.pi * f * (dist / speed)) if dist else 1.0
        else:
            L[:, u, t] = np.sqrt(np.interp(f, ex.f, ex.psd[t], left=0.0, right=0.0))
    return L


def _rows_of(a: np.ndarray, ks: np.ndarray, axis: int) -> np.ndarray:
    """The output rows ``ks`` of ``a`` along ``axis``, C-contiguous (numpy's fancy indexing on a
    later axis may return a strided array, which the compiled kernels would be specialised for
    anew, slower), and ``a`` itself when ``ks`` is every row in order."""
    if ks.size == a.shape[axis] and np.array_equal(ks, np.arange(ks.size)):
        return np.ascontiguousarray(a)
    return np.ascontiguousarray(np.take(a, ks, axis=axis))


def rules(case: Case, speed: float | None, base: tuple[np.ndarray, np.ndarray] | None = None
          ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """``[(output indices, f, weights, mixing)]``: one Eq. (7) rule per group of components
    that share their weighting, band and frequency factor (one modal form per group and
    sample); ``base``: the rule on ``solver.band`` (computed when not given). The nodes and
    the mixing are computed once per distinct band."""
    groups: dict[tuple, list[int]] = collections.OrderedDict()
    for k, o in enumerate(case.outputs):
        table = None if o.table is None else (o.table.f, o.table.gain)
        groups.setdefault((o.weighting, table, o.power, o.band), []).append(k)
    default = tuple(case.config.solver.band)
    per_band: dict[tuple[float, float], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    out = []
    for (_, _, power, band), ks in groups.items():
        if band not in per_band:
            f, qw = base if base is not None and band == default else frequency_rule(case, speed, band)
            per_band[band] = (f, qw, mixing(case, f, speed))
        f, qw, L = per_band[band]
        o = case.outputs[ks[0]]
        w = qw * o.magnitude(f) ** 2
        if case.excitation.kind == "iso8608":
            w = w * case.excitation.road.psd_temporal(f, speed)
        if power:
            w = w * (2.0 * np.pi * f) ** (-2.0 * power)
        out.append((np.array(ks), f, w, L))
        lines = _line_rule(case, o, power, band)
        if lines is not None:
            out.append((np.array(ks), *lines))
    return out


def _line_rule(case: Case, o: Any, power: int, band: tuple[float, float]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The harmonic inputs' spectral lines as an Eq. (7) "rule": one node per line frequency in
    the band, weight W(f)^2 (2 pi f)^(-2 power), mixing the lines' complex amplitudes
    ``A e^{i phi} / sqrt(2)`` (the mean power of ``A cos(w t + phi)`` is ``A^2 / 2``; lines of
    one frequency on several inputs add coherently)."""
    h = case.excitation.harmonics
    if not h:
        return None
    freqs = sorted({x[1] for x in h if band[0] <= x[1] <= band[1]})
    if not freqs:
        return None
    f = np.asarray(freqs, float)
    L = np.zeros((f.size, len(case.excitation.drivers), 1), dtype=complex)
    for u_name, fl, amp, phase in h:
        if band[0] <= fl <= band[1]:
            j = freqs.index(fl)
            for u, name in enumerate(case.excitation.inputs):
                if name == u_name:
                    L[j, u, 0] += amp * np.exp(1j * phase) / np.sqrt(2.0)
    w = o.magnitude(f) ** 2
    if power:
        w = w * (2.0 * np.pi * f) ** (-2.0 * power)
    return f, w, L


# -- linearisation --------------------------------------------------------------------------------
def _rows(case: Case, bm: mb.BoundModel, lin: mb.LinearModel) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                          dict[int, np.ndarray]]:
    """Output rows ``Dz``, ``Dv`` (S, n_g, n_f), ``D`` (S, 3, n_g, n_u) of every component, and
    the element forces' deflection rates ``g^T N`` (S, n_f) by output index."""
    S, nf = lin.M.shape[0], lin.M.shape[-1]
    nu = lin.B.shape[-1]
    Dz = np.zeros((S, case.n_g, nf))
    Dv = np.zeros((S, case.n_g, nf))
    D = np.zeros((S, 3, case.n_g, nu))
    rates: dict[int, np.ndarray] = {}
    forces = [o for o in case.outputs if o.element is not None]
    der = {}
    if forces:
        groups = {o.name: [(o.element_name, o.element[2])] for o in forces}
        der = mb.damping_derivatives(bm, lin, groups)
    p = bm.params
    for k, o in enumerate(case.outputs):
        if o.element is None:
            for name, sign in o.points:
                z, v, d = lin.outputs[name]
                Dz[:, k] += sign * np.einsum("i,sif->sf", o.direction, z)
                Dv[:, k] += sign * np.einsum("i,sif->sf", o.direction, v)
                D[:, :, k] += sign * np.einsum("i,soiu->sou", o.direction, d)
            continue
        kind, idx, comp, _bi, _bj = o.element
        table = p.spring if kind == "spring" else p.cartesian
        stiff = table["stiffness"][:, idx] if comp is None else table["stiffness"][:, idx, comp]
        damp = table["damping"][:, idx] if comp is None else table["damping"][:, idx, comp]
        g = der[o.name].rates[:, 0]
        rates[k] = g
        Dz[:, k] = stiff[:, None] * g
        Dv[:, k] = damp[:, None] * g
        # a driven massless end moves with its input: delta changes by -+ (e . axis) u
        el = next(f for f in case.model.forces if f.name == o.element_name)
        if kind == "spring":
            e = np.asarray(el.point_j, float) - np.asarray(el.point_i, float)
            e = e / np.linalg.norm(e)
        else:
            e = np.eye(3)[comp]
        for body, sign in ((el.body_i, -1.0), (el.body_j, 1.0)):
            if body is case.model.ground or body.name in case.asm.body_names[: case.asm.n_dynamic]:
                continue
            drv = next(j for j in case.model.joints if isinstance(j, mb.Driving) and body in (j.body_i, j.body_j))
            u = list(lin.input_names).index(drv.name)
            a = np.asarray(drv.axis, float)
            s = sign * float(np.dot(e, a / np.linalg.norm(a))) * (1.0 if drv.body_j is body else -1.0)
            D[:, 0, k, u] += s * stiff
            D[:, 1, k, u] += s * damp
    return Dz, Dv, D, rates


def linear_arrays(case: Case, params: mb.Parameters, multipliers: np.ndarray, d: Any, *, slopes: bool
                  ) -> dict[str, np.ndarray]:
    """Linearise a batch at design ``d`` (its design parameters are overwritten).

    Returns
    -------
    dict of ndarray
        ``M``, ``K``, ``C`` (S, n_f, n_f), ``B`` (S, 3, n_f, n_u), ``Dz``, ``Dv`` (S, n_g, n_f),
        ``D`` (S, 3, n_g, n_u); with ``slopes`` (an affine case) also ``C_k``, ``Dv_k`` per
        design variable k: the change per unit of ``d_k`` (closed form,
        :func:`robustmbs.multibody.damping_derivatives`).
    """
    apply_design(case, params, d, multipliers)
    bm = case.asm.bind(params, inputs=_zero_inputs(case.asm))
    eq = mb.static_equilibrium(bm)
    lin = mb.linearize(bm, equilibrium=eq, points=case.points)
    Dz, Dv, D, rates = _rows(case, bm, lin)
    out = {"M": lin.M, "K": lin.K, "C": lin.C, "B": lin.B, "Dz": Dz, "Dv": Dv, "D": D}
    if slopes:
        for k, v in enumerate(case.variables):
            groups = {f"{v.name}:{j}": members for j, members in enumerate(v.damping_members.values())}
            der = mb.damping_derivatives(bm, lin, groups, points=case.points)
            m = multipliers[:, k]
            Ck = sum(fac * der[g].C for g, fac in zip(groups, v.damping_members, strict=True))
            Dvk = np.zeros_like(Dv)
            for o_idx, o in enumerate(case.outputs):
                if o.element is None:
                    for g, fac in zip(groups, v.damping_members, strict=True):
                        for name, sign in o.points:
                            Dvk[:, o_idx] += fac * sign * np.einsum("i,sif->sf", o.direction, der[g].outputs[name])
                else:  # the force's own damper set by this variable: c g^T N changes with d
                    for t in v.targets:
                        if t.name == o.element_name and t.component == o.element[2]:
                            Dvk[:, o_idx] += t.factor * rates[o_idx]
            out[f"C_{k}"] = m[:, None, None] * Ck
            out[f"Dv_{k}"] = m[:, None, None] * Dvk
    return out


def field_names(case: Case) -> tuple[str, ...]:
    """The arrays of a linearisation bank (the store's outputs)."""
    base = ("M", "K", "C", "B", "Dz", "Dv", "D")
    return base + tuple(f"{x}_{k}" for k in range(case.n_d) for x in ("C", "Dv")) if case.affine else base


@dataclass(frozen=True)
class CaseLinearisation:
    """Evaluator of the Monte Carlo driver: each sample linearised at ``d_ref`` (with the
    damping slopes of an affine case). At level 0 every sample is the nominal model:
    linearised once and repeated."""

    config: CaseConfig
    base_dir: str | None
    level: float
    d_ref: tuple[float, ...]
    #: where the germs come from (a robustmbs.stochastic sampler); None: the samples' own
    #: Monte Carlo streams (sample_parameters)
    sampler: Any = None

    def __call__(self, block: SampleBlock) -> BlockResult:
        case = case_of(self.config, self.base_dir)
        idx = block.indices[:1] if self.level == 0.0 else block.indices
        params, mult = _parameters(case, idx, self.level, None if self.sampler is None else self.sampler.uniforms(
            self.config.seed, idx, parameter_space(case).n_germs))
        arrays = linear_arrays(case, params, mult, self.d_ref, slopes=case.affine)
        if self.level == 0.0:
            arrays = {k: np.repeat(v, len(block), axis=0) for k, v in arrays.items()}
        return BlockResult(arrays)


def _parameters(case: Case, idx: np.ndarray, level: float, germs: np.ndarray | None
                ) -> tuple[mb.Parameters, np.ndarray]:
    """The samples' parameters: from their own streams, or from given germ rows (a sampler's)."""
    if germs is None:
        return sample_parameters(case, idx, level)
    return parameters_from_germs(case, germs, level)


@dataclass(frozen=True, eq=False)
class CaseBank:
    """The linearised samples of one level: arrays (batch axis first), which are valid, the
    reference design, (for the general route) the samples' indices, and their germ rows when a
    sampler other than the samples' own streams drew them (the general route re-linearises
    from these)."""

    arrays: Mapping[str, np.ndarray]
    ok: np.ndarray
    d_ref: tuple[float, ...]
    indices: np.ndarray | None = None
    germs: np.ndarray | None = None

    @property
    def n_samples(self) -> int:
        return int(self.ok.size)

    @functools.cached_property
    def valid(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        good = np.flatnonzero(self.ok)
        return good, {k: np.require(v[good], dtype=float, requirements=("C", "W")) for k, v in self.arrays.items()}

    def head(self, n: int) -> CaseBank:
        return CaseBank({k: v[:n] for k, v in self.arrays.items()}, self.ok[:n], self.d_ref,
                        None if self.indices is None else self.indices[:n],
                        None if self.germs is None else self.germs[:n])


#: (design, sample) pairs per call of the plain path (bounds the copies of their matrices).
_PAIR_CHUNK = 1024
#: Samples per family of the grouped path.
_FAMILY_CHUNK = 256


class CaseProblem:
    """``performance(d, level)`` and ``performance_batch(ds, level)`` of a case for
    :mod:`robustmbs.design`: G (N, n_g) [the components' units] by the frequency path.

    Parameters
    ----------
    case : Case
    speed : float or None
        Speed [m/s] of an ISO road (None for a PSD excitation).
    bank : callable
        ``bank(level) -> CaseBank``: the linearised samples of a level.
    n_samples : int
        Samples used (the first ``n_samples`` of the bank).
    threads : int
        Threads over samples (the numbers do not depend on it).
    lines : int
        :meth:`line` objects kept by :meth:`performance` (affine cases with two or more
        variables: a search along the first variable at fixed others is then cheap).
    scaled : bool
        Return ``sqrt(weight_k) G_k`` (the design layer's G, whose target is
        :attr:`Case.target`) instead of G.
    """

    def __init__(self, case: Case, *, speed: float | None, bank: Callable[[float], CaseBank], n_samples: int,
                 threads: int = 1, lines: int = 0, scaled: bool = False):
        self.case = case
        self.speed = None if speed is None else float(speed)
        self._bank_fn = bank
        self._banks: dict[float, CaseBank] = {}
        self._copies: dict[float, int] = {}
        self._solved_banks: dict[float, CaseBank] = {}
        self.n_samples = int(n_samples)
        self.threads = int(threads)
        self.lines = int(lines) if case.affine and case.n_d >= 1 else 0
        self._lines: collections.OrderedDict[tuple, CaseLine] = collections.OrderedDict()
        self._factors: dict[tuple, Any] = {}
        self._general: dict[float, tuple[mb.Parameters, np.ndarray, np.ndarray]] = {}
        self.scale = case.scale if scaled else np.ones(case.n_g)
        self.f, self.quadrature_weights = frequency_rule(case, self.speed)
        self.mixing = mixing(case, self.f, self.speed)
        #: the Eq. (7) rules of the groups of components: (output indices, f, weights, mixing)
        self.rules = rules(case, self.speed, (self.f, self.quadrature_weights))
        self.groups = [(ks, w) for ks, _, w, _ in self.rules]
        self.n_evaluations = 0

    # -- banks -------------------------------------------------------------------------------
    def bank(self, level: float) -> CaseBank:
        level = float(level)
        if level not in self._banks:
            self._banks[level] = self._bank_fn(level).head(self.n_samples)
        return self._banks[level]

    def _solved(self, level: float) -> CaseBank:
        """The bank the solvers see; a level-0 bank (one model repeated) as its one sample."""
        level = float(level)
        if level not in self._copies:
            b = self.bank(level)
            same = b.n_samples > 1 and bool(np.all(b.ok)) and all(
                bool(np.all(v == v[:1])) for v in b.arrays.values())
            self._copies[level] = b.n_samples if same else 1
            self._solved_banks[level] = b.head(1) if same else b
        return self._solved_banks[level]

    def _finish(self, level: float, power: np.ndarray, stable: np.ndarray, good: np.ndarray, n: int
                ) -> tuple[np.ndarray, np.ndarray]:
        nds = power.shape[0]
        G = np.full((nds, n, self.case.n_g), np.nan)
        ok = np.zeros((nds, n), dtype=bool)
        fine = stable & np.all(np.isfinite(power), axis=-1)
        G[:, good] = np.sqrt(np.where(fine[..., None], power, np.nan)) * self.scale
        ok[:, good] = fine
        reps = self._copies.get(float(level), 1)
        if reps > 1:
            G, ok = np.repeat(G, reps, axis=1), np.repeat(ok, reps, axis=1)
        return G, ok

    # -- the affine route -----------------------------------------------------------------------
    def _model_at(self, arrays: Mapping[str, np.ndarray], i: np.ndarray, dd: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        C = arrays["C"][i].copy()
        Dv = arrays["Dv"][i].copy()
        for k in range(self.case.n_d):
            C += dd[:, k, None, None] * arrays[f"C_{k}"][i]
            Dv += dd[:, k, None, None] * arrays[f"Dv_{k}"][i]
        return C, Dv

    def _power(self, M, C, K, B, Dz, Dv, D) -> tuple[np.ndarray, np.ndarray]:
        power = np.zeros((M.shape[0], self.case.n_g))
        stable = np.ones(M.shape[0], dtype=bool)
        for ks, f, w, L in self.rules:
            r = weighted_output_power(M, C, K, B, _rows_of(Dz, ks, 1), _rows_of(Dv, ks, 1), _rows_of(D, ks, 2),
                                      f, w, L, threads=self.threads)
            power[:, ks] += r.power  # a group may have several rules (the stationary part, harmonics)
            stable &= ~r.unstable
        return power, stable

    def _plain(self, arrays: Mapping[str, np.ndarray], d_ref: np.ndarray, ds: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        S, nds = arrays["M"].shape[0], ds.shape[0]
        power = np.empty((nds, S, self.case.n_g))
        stable = np.empty((nds, S), dtype=bool)
        pairs = np.arange(nds * S)  # design-major: pair p is design p // S, sample p % S
        for lo in range(0, pairs.size, _PAIR_CHUNK):
            p = pairs[lo : lo + _PAIR_CHUNK]
            j, i = p // S, p % S
            C, Dv = self._model_at(arrays, i, ds[j] - d_ref)
            pw, st = self._power(arrays["M"][i], C, arrays["K"][i], arrays["B"][i], arrays["Dz"][i], Dv,
                                 arrays["D"][i])
            power[j, i], stable[j, i] = pw, st
        return power, stable

    def _family_power(self, level: float, rest: np.ndarray, d0s: np.ndarray, samples: slice
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Power (n, S_chunk, n_g) of the designs ``(d0, rest)`` for ``d0`` in ``d0s``: one modal
        form per sample at ``(d_ref_0, rest)``, the first variable by rank updates."""
        bank = self._solved(level)
        _, arrays = bank.valid
        d_ref = np.asarray(bank.d_ref, float)
        sub = {k: v[samples] for k, v in arrays.items()}
        S = sub["M"].shape[0]
        dd = np.zeros((S, self.case.n_d))
        dd[:, 1:] = rest - d_ref[1:]
        C, Dv = self._model_at(sub, np.arange(S), dd)
        power = np.zeros((d0s.size, S, self.case.n_g))
        stable = np.ones(S, dtype=bool)
        for gi, (ks, f, w, L) in enumerate(self.rules):
            key = (float(level), samples.start, samples.stop, gi)
            fam = OutputPowerFamily(sub["M"], C, sub["K"], sub["B"], _rows_of(sub["Dz"], ks, 1), _rows_of(Dv, ks, 1),
                                    _rows_of(sub["D"], ks, 2), f, w, L,
                                    dC=self._factors.get(key, sub["C_0"]), dDv=_rows_of(sub["Dv_0"], ks, 1),
                                    threads=self.threads)
            self._factors[key] = fam.factors
            r = fam.power(d0s - d_ref[0])
            power[:, :, ks] += np.swapaxes(r.power, 0, 1)
            stable &= ~r.unstable
        return power, np.broadcast_to(stable, (d0s.size, S))

    def _grouped(self, level: float, rest: np.ndarray, d0s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        S = self._solved(level).valid[0].size
        power = np.empty((d0s.size, S, self.case.n_g))
        stable = np.empty((d0s.size, S), dtype=bool)
        for lo in range(0, S, _FAMILY_CHUNK):
            sl = slice(lo, min(S, lo + _FAMILY_CHUNK))
            power[:, sl], stable[:, sl] = self._family_power(level, rest, d0s, sl)
        return power, stable

    # -- the general route ------------------------------------------------------------------------
    def _general_power(self, level: float, ds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """Re-linearise every (design, sample): power (n, S_valid, n_g), stability, the valid
        samples, the bank's size."""
        level = float(level)
        bank = self.bank(level)
        if level not in self._general:
            idx = np.arange(bank.n_samples) if bank.indices is None else bank.indices
            params, mult = _parameters(self.case, idx, level, bank.germs)
            good = np.flatnonzero(bank.ok)
            self._general[level] = (params, mult, good)
        params, mult, good = self._general[level]
        power = np.full((ds.shape[0], good.size, self.case.n_g), np.nan)
        stable = np.zeros((ds.shape[0], good.size), dtype=bool)
        sub = _take(params, good)
        for j, d in enumerate(ds):
            try:
                a = linear_arrays(self.case, sub.copy(), mult[good], d, slopes=False)
            except (mb.SimulationError, InputError, np.linalg.LinAlgError):
                continue  # no equilibrium or no linearisation at this design: every sample fails
            power[j], stable[j] = self._power(a["M"], a["C"], a["K"], a["B"], a["Dz"], a["Dv"], a["D"])
        return power, stable, good, bank.n_samples

    # -- the design layer's interface ----------------------------------------------------------
    def performance_batch(self, ds: Any, level: float = 1.0, *, rank_update: bool = False
                          ) -> tuple[np.ndarray, np.ndarray]:
        """G (n_designs, N, n_g) and ok (n_designs, N) at designs ``ds`` (n_designs, n_d).

        With ``rank_update`` (an affine case), the designs that share every component but
        the first with another design are taken together by rank updates; the numbers are
        the plain path's to rounding.
        """
        ds = np.atleast_2d(np.asarray(ds, float))
        if self.case.config.design.constraints:
            # an inadmissible design (linear constraints) fails in every sample: its cost is
            # NaN, which the optimiser takes as +inf (an extreme barrier)
            adm = self.case.admissible(ds)
            if not adm.all():
                n = self.bank(level).n_samples
                G = np.full((ds.shape[0], n, self.case.n_g), np.nan)
                ok = np.zeros((ds.shape[0], n), dtype=bool)
                if adm.any():
                    G[adm], ok[adm] = self.performance_batch(ds[adm], level, rank_update=rank_update)
                return G, ok
        self.n_evaluations += ds.shape[0]
        if not self.case.affine:
            power, stable, good, n = self._general_power(level, ds)
            self._copies.setdefault(float(level), 1)
            return self._finish(level, power, stable, good, n)
        if self._lines and not rank_update:
            keys = [(float(level), *map(float, d[1:])) for d in ds]
            on = [k in self._lines for k in keys]
            if any(on):
                parts = {}
                for j in np.flatnonzero(on):
                    parts[int(j)] = self._lines[keys[j]].G(ds[j, :1])
                    self.n_evaluations -= 1  # counted by the line
                rest = np.flatnonzero(~np.asarray(on))
                if rest.size:
                    self.n_evaluations -= rest.size
                    G_r, ok_r = self.performance_batch(ds[rest], level)
                    parts.update({int(j): (G_r[k : k + 1], ok_r[k : k + 1]) for k, j in enumerate(rest)})
                return (np.concatenate([parts[j][0] for j in range(ds.shape[0])]),
                        np.concatenate([parts[j][1] for j in range(ds.shape[0])]))
        bank = self._solved(level)
        good, arrays = bank.valid
        nds = ds.shape[0]
        power = np.empty((nds, good.size, self.case.n_g))
        stable = np.empty((nds, good.size), dtype=bool)
        if good.size:
            single = np.ones(nds, dtype=bool)
            if rank_update and self.case.n_d >= 1:
                rests, group = np.unique(ds[:, 1:], axis=0, return_inverse=True)
                group = np.ravel(group)
                for g in range(rests.shape[0]):
                    js = np.flatnonzero(group == g)
                    if js.size > 1:
                        single[js] = False
                        power[js], stable[js] = self._grouped(level, rests[g], ds[js, 0])
            rest = np.flatnonzero(single)
            if rest.size:
                power[rest], stable[rest] = self._plain(arrays, np.asarray(bank.d_ref, float), ds[rest])
        return self._finish(level, power, stable, good, bank.n_samples)

    def performance(self, d: Any, level: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """G (N, n_g) and ok (N,) at one design ``d`` (n_d,); through a kept :meth:`line`
        of its other components when ``lines > 0``."""
        d = np.asarray(d, float)
        if not self.lines or not self.case.admissible(d).all():
            G, ok = self.performance_batch(d[None], level)
            return G[0], ok[0]
        key = (float(level), *map(float, d[1:]))
        line = self._lines.get(key)
        if line is None:
            line = self._lines[key] = self.line(d[1:], level)
            while len(self._lines) > self.lines:
                self._lines.popitem(last=False)
        self._lines.move_to_end(key)
        G, ok = line.G(d[:1])
        return G[0], ok[0]

    def line(self, rest: Sequence[float], level: float = 1.0) -> CaseLine:
        """G along the first design variable at fixed others ``rest`` (one modal form per
        sample now, any value of the first variable cheap later)."""
        if not self.case.affine:
            raise InputError("`line` needs an affine case (every design variable a damping coefficient)")
        return CaseLine(self, np.atleast_1d(np.asarray(rest, float)), float(level))

    def psd(self, ds: Any, level: float, f: np.ndarray) -> np.ndarray:
        """PSD (n_designs, N, n_g, n_f) of each component's output on ``f`` [units^2/Hz]
        (the weighting not applied; the frequency factor of a displacement applied)."""
        from robustmbs.solvers import transfer_functions

        ds = np.atleast_2d(np.asarray(ds, float))
        bank = self.bank(level)
        good = np.flatnonzero(bank.ok)
        out = np.full((ds.shape[0], bank.n_samples, self.case.n_g, f.size), np.nan)
        L = mixing(self.case, f, self.speed)
        S_in = np.ones(f.size)
        if self.case.excitation.kind == "iso8608":
            S_in = self.case.excitation.road.psd_temporal(f, self.speed)
        pw = np.array([(2 * np.pi * np.maximum(f, 1e-300)) ** (-2.0 * o.power) for o in self.case.outputs])
        if not self.case.affine:  # the general route re-linearises the same samples at each design
            idx = np.arange(bank.n_samples) if bank.indices is None else bank.indices
            params, mult = _parameters(self.case, idx, level, bank.germs)
        for j, d in enumerate(ds):
            if self.case.affine:
                _, arrays = bank.valid
                dd = np.broadcast_to(d - np.asarray(bank.d_ref), (good.size, self.case.n_d))
                C, Dv = self._model_at(arrays, np.arange(good.size), dd)
                a = {**arrays, "C": C, "Dv": Dv}
            else:
                a = linear_arrays(self.case, _take(params, good), mult[good], d, slopes=False)
            H = transfer_functions(a["M"], a["C"], a["K"], a["B"], a["Dz"], a["Dv"], a["D"], f, threads=self.threads)
            HL = np.einsum("sfou,fut->sfot", H, L)
            out[j][good] = np.moveaxis((np.abs(HL) ** 2).sum(-1), 1, 2) * S_in * pw
        return out


def _take(params: mb.Parameters, rows: np.ndarray) -> mb.Parameters:
    """The samples ``rows`` of a batch of parameters."""
    p = params.copy()
    return mb.Parameters(p.assembly, p.mass[rows], p.inertia[rows], p.com_offset[rows], p.joint_point[rows],
                         p.joint_axis[rows], {k: v[rows] for k, v in p.spring.items()},
                         {k: v[rows] for k, v in p.cartesian.items()}, {k: v[rows] for k, v in p.bushing.items()},
                         {k: v[rows] for k, v in p.friction.items()})


class CaseLine:
    """G of every sample of a :class:`CaseProblem` along its first design variable at fixed
    other components: one modal form per sample and weight group, any value cheap later."""

    def __init__(self, problem: CaseProblem, rest: np.ndarray, level: float):
        self.problem, self.rest, self.level = problem, rest, level
        bank = problem._solved(level)
        self._good = bank.valid[0]
        self._n = bank.n_samples
        d_ref = np.asarray(bank.d_ref, float)
        self._families = []
        if self._good.size:
            _, arrays = bank.valid
            S = arrays["M"].shape[0]
            dd = np.zeros((S, problem.case.n_d))
            dd[:, 1:] = rest - d_ref[1:]
            C, Dv = problem._model_at(arrays, np.arange(S), dd)
            for ks, f, w, L in problem.rules:
                fam = OutputPowerFamily(arrays["M"], C, arrays["K"], arrays["B"], _rows_of(arrays["Dz"], ks, 1),
                                        _rows_of(Dv, ks, 1), _rows_of(arrays["D"], ks, 2), f, w, L,
                                        dC=arrays["C_0"], dDv=_rows_of(arrays["Dv_0"], ks, 1),
                                        threads=problem.threads)
                self._families.append((ks, fam))
        self._d0_ref = d_ref[0]

    def G(self, d0s: Any) -> tuple[np.ndarray, np.ndarray]:
        """G (n, N, n_g) and ok (n, N) at the designs ``(d0, rest)`` for ``d0`` in ``d0s``."""
        d0 = np.atleast_1d(np.asarray(d0s, dtype=float))
        if d0.ndim != 1 or d0.size < 1 or not np.all(np.isfinite(d0)):
            raise InputError(f"`d0s` must be a 1-D array of finite values, got {d0s!r}")
        p = self.problem
        p.n_evaluations += d0.size
        power = np.zeros((d0.size, self._good.size, p.case.n_g))
        stable = np.ones((d0.size, self._good.size), dtype=bool)
        for ks, fam in self._families:
            r = fam.power(d0 - self._d0_ref)
            power[:, :, ks] += np.swapaxes(r.power, 0, 1)
            stable &= ~r.unstable[None, :]
        return p._finish(self.level, power, stable, self._good, self._n)
