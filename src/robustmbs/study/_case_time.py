"""The time path of a case (the paper's method): the nonlinear equations of motion integrated
over a realisation of the excitation from the static equilibrium, the periodogram of each
component's signal after the transient, and Eq. (7).

Each component's signal: an acceleration (the point's acceleration along the direction); a
relative displacement (the two points' positions along the direction); an element force
(``k delta + c delta'`` from the element's two points: along their line for a spring-damper,
along the world axis of a three-axis spring-damper's component).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustmbs import multibody as mb
from robustmbs.comfort import periodogram, weighted_rms
from robustmbs.stochastic import BlockResult, SampleBlock, SampleStatus, road_tracks, synthesize
from robustmbs.stochastic._seeds import sample_generator
from robustmbs.study._case import Case, apply_design, case_of, sample_parameters
from robustmbs.study._case_config import CaseConfig

__all__ = ["CaseTimeDomain", "TimeRecord", "excitation_signals", "time_method", "time_record", "time_run"]


@dataclass(frozen=True)
class TimeRecord:
    """Length, step, transient and fade-in of the time path's records [s]."""

    duration: float
    dt: float
    transient: float
    fade_in: float

    @property
    def n_t(self) -> int:
        return math.floor(self.duration / self.dt * (1.0 + 1e-12)) + 1


def time_record(config: CaseConfig) -> TimeRecord:
    """The records: the budget's shortened ones (``budget.time_*``), else ``[time]``'s."""
    b, r = config.budget, config.time
    transient = r.transient if b.time_transient is None else b.time_transient
    return TimeRecord(duration=r.duration if b.time_duration is None else b.time_duration,
                      dt=r.dt if b.time_dt is None else b.time_dt, transient=transient,
                      fade_in=min(r.fade_in, transient))


def time_method(config: CaseConfig) -> str:
    """The integrator: the configured one, or for "auto" the compiled RK4 when offered."""
    m = config.solver.time_method
    if m != "auto":
        return m
    return "rk4-numba" if "rk4-numba" in mb.METHODS else "rk4"


def excitation_signals(case: Case, speed: float | None, rec: TimeRecord, indices: Sequence[int]
                       ) -> np.ndarray:
    """The drivers' values (n, n_u, n_t) [m] for samples ``indices`` (stream "excitation").

    An ISO road: independent tracks, each input its track delayed by its distance behind the
    foremost input over the speed (exactly, as a phase per harmonic: ``road_tracks``); a PSD
    excitation: each input an independent stationary Gaussian process of its PSD
    (``synthesize``). A raised-cosine fade-in starts the run from the flat equilibrium.
    """
    out = _stationary(case, speed, rec, indices)
    ex = case.excitation
    if ex.harmonics:
        t = np.arange(rec.n_t) * rec.dt
        fade = np.sin(np.pi * np.minimum(t / rec.fade_in, 1.0) / 2.0) ** 2 if rec.fade_in > 0 else 1.0
        for name, fl, amp, phase in ex.harmonics:
            for u, inp in enumerate(ex.inputs):
                if inp == name:
                    out[:, u] += amp * np.cos(2.0 * np.pi * fl * t + phase) * fade
    return out


def _stationary(case: Case, speed: float | None, rec: TimeRecord, indices: Sequence[int]) -> np.ndarray:
    """The stationary Gaussian part of the drivers' values (n, n_u, n_t)."""
    ex = case.excitation
    n, nu = len(indices), len(ex.drivers)
    out = np.zeros((n, nu, rec.n_t))
    if ex.kind == "iso8608":
        distances = sorted({d for d in ex.delay_distance if d > 0})
        # one synthesis per distinct distance (the wheelbase of road_tracks), each from a fresh
        # copy of the sample's generators, so the front tracks are the same every time; with
        # no delayed input a dummy distance of one step, front tracks only
        for dist_k in distances or [rec.dt * speed]:
            rngs = [sample_generator(case.config.seed, int(i), "excitation") for i in indices]
            tr = road_tracks(ex.road, speed=speed, duration=rec.duration, dt=rec.dt, wheelbase=dist_k,
                             rngs=rngs, n_tracks=ex.n_tracks, fade_in=rec.fade_in)
            for u, (t, dist) in enumerate(zip(ex.track, ex.delay_distance, strict=True)):
                if t < 0:
                    continue
                if dist == 0:
                    out[:, u] = tr.front[:, t]
                elif dist == dist_k:
                    out[:, u] = tr.rear[:, t]
        return out
    t = np.arange(rec.n_t) * rec.dt
    fade = np.sin(np.pi * np.minimum(t / rec.fade_in, 1.0) / 2.0) ** 2 if rec.fade_in > 0 else 1.0
    rngs = [sample_generator(case.config.seed, int(i), "excitation") for i in indices]
    if ex.matrix is None:
        paths = [np.atleast_2d(synthesize((ex.f, ex.psd[k]), dt=rec.dt, n=rec.n_t, rng=rngs))
                 for k in range(ex.n_tracks)]
    else:
        paths = list(np.moveaxis(_correlated(ex, rec, rngs), 1, 0))
    for u, tk in enumerate(ex.track):
        if tk >= 0:
            out[:, u] = paths[tk] * fade
    return out


def _correlated(ex: Any, rec: TimeRecord, rngs: list) -> np.ndarray:
    """Correlated stationary Gaussian inputs (n, n_tracks, n_t) of PSD matrix S(f): the spectral
    representation with each harmonic's independent complex Gaussian coefficients mixed by a
    root of S (``S = L L^T``), so that every cross-spectrum is S's; the same grid and
    conventions as :func:`robustmbs.stochastic.synthesize`."""
    import scipy.fft

    from robustmbs.stochastic._process import _harmonic_series, _unit_coefficients, synthesis_frequencies

    n_fft = scipy.fft.next_fast_len(max(rec.n_t, 3), real=True)
    fk = synthesis_frequencies(dt=rec.dt, n_fft=n_fft)
    z = _unit_coefficients(rngs, n_series=ex.n_tracks, n_components=fk.size, method="random_amplitude")
    zc = np.einsum("kut,ntk->nuk", ex.factor(fk), z)
    return _harmonic_series(np.full(fk.size, np.sqrt(fk[0])), zc, n_fft=n_fft, n=rec.n_t, dt=rec.dt)


def _signals(case: Case, res: Any, params: mb.Parameters) -> np.ndarray:
    """Each component's signal (S, n_g, n_t) from a simulation with :attr:`Case.points`."""
    S = params.n_samples
    cols = []
    for o in case.outputs:
        if o.element is None:
            what = "acc" if o.kind == "acceleration" else "pos"
            y = sum(sign * np.einsum("stx,x->st", res.point(name, what), o.direction) for name, sign in o.points)
            cols.append(y)
            continue
        kind, k, comp, _, _ = o.element
        table = params.spring if kind == "spring" else params.cartesian
        stiff = (table["stiffness"][:, k] if comp is None else table["stiffness"][:, k, comp])[:, None]
        damp = (table["damping"][:, k] if comp is None else table["damping"][:, k, comp])[:, None]
        el = next(f for f in case.model.forces if f.name == o.element_name)

        def kin(name: str, point: Any, what: str, n_t: int = np.asarray(res.t).size) -> np.ndarray:
            if name in case.points:
                return res.point(name, what)
            # an end on the ground: a fixed point
            return np.broadcast_to(np.asarray(point, float) if what == "pos" else np.zeros(3), (S, n_t, 3))

        Pi, Vi = kin(o.name + "~i", el.point_i, "pos"), kin(o.name + "~i", el.point_i, "vel")
        Pj, Vj = kin(o.name + "~j", el.point_j, "pos"), kin(o.name + "~j", el.point_j, "vel")
        d, v = Pj - Pi, Vj - Vi
        if kind == "spring":
            length = np.linalg.norm(d, axis=-1)
            rate = np.einsum("stx,stx->st", d, v) / np.maximum(length, 1e-300)
            cols.append(stiff * length + damp * rate)
        else:
            cols.append(stiff * d[..., comp] + damp * v[..., comp])
    return np.stack(cols, axis=1) if S else np.zeros((0, case.n_g, 0))


def _integrate(case: Case, designs: np.ndarray, level: float, idx: np.ndarray, u: np.ndarray,
               rec: TimeRecord, halvings: int) -> tuple[np.ndarray, np.ndarray, list[list[str]], np.ndarray]:
    """The nonlinear run of samples ``idx`` at every design, at the step ``rec.dt / 2**halvings``
    and saved on the record's own grid (every ``2**halvings``-th step).

    The drivers are the Catmull-Rom interpolants (:class:`~robustmbs.multibody.Signal`) of the
    same records ``u`` (n, n_u, n_t) at ``rec.dt``: the same input function of time whatever the
    step (the coarse run already evaluates it between its samples, at its half steps).

    Returns ``y`` (n_designs, n, n_g, n_t) each component's signal (0 where not finite),
    ``status`` (n_designs, n) the integrator's, ``messages`` [design][sample] and the output
    times ``t`` (n_t,) [s].
    """
    n, nd = idx.size, len(designs)
    params, mult = sample_parameters(case, idx, level, repeat=nd)
    apply_design(case, params, np.repeat(designs, n, axis=0), mult)
    inputs = {}
    for k, name in enumerate(case.excitation.inputs):
        if name and name not in inputs:
            inputs[name] = mb.Signal(np.tile(u[:, k], (nd, 1)), rec.dt)
    bm = case.asm.bind(params, inputs=inputs)
    eq = mb.static_equilibrium(bm)
    every = 2**halvings
    # a refined run ends where the first one did: its step count is exactly `every` times the
    # first's (simulate rounds duration / dt to whole steps)
    t_end = rec.duration if every == 1 else round(rec.duration / rec.dt) * rec.dt
    res = mb.simulate(bm, t_end=t_end, dt=rec.dt / every, save_every=every, method=time_method(case.config),
                      initial=eq.state, bodies=None, points=case.points)
    y = _signals(case, res, params)  # (nd n, n_g, n_t)
    y = np.where(np.isfinite(y), y, 0.0)  # a diverged run is reported by status
    messages = [list(res.message)[k * n : (k + 1) * n] for k in range(nd)]
    return y.reshape(nd, n, *y.shape[1:]), np.asarray(res.status).reshape(nd, n), messages, np.asarray(res.t)


def time_run(case: Case, designs: Sequence[Sequence[float]], speed: float | None, level: float,
             indices: Sequence[int] | np.ndarray) -> dict[str, Any]:
    """The time path for samples ``indices`` at each design.

    A sample whose run fails at some design (the integrator's guards: the step outside RK4's
    stability region or too coarse for its accuracy, a diverged response) is run again at
    every design with the step halved, up to ``solver.refine`` times (0: never, the default),
    on the same records and the same output grid (:func:`_integrate`); it fails as before if
    it still fails at the last step.

    Returns
    -------
    dict
        ``t`` (n_t,) [s]; ``y`` (n, n_designs, n_g, n_t) each component's signal; ``inputs``
        (n, n_u, n_t); ``f`` (n_f,) [Hz] and ``psd`` (n, n_designs, n_g, n_f) the
        periodogram after the transient; ``G`` (n, n_designs, n_g) (unscaled);
        ``status`` (n,) int8 and ``message``; ``dt`` (n,) [s] the step each sample was
        integrated with (``time.dt`` unless refined).
    """
    rec = time_record(case.config)
    idx = np.asarray(indices)
    n = idx.size
    d = np.asarray(designs, float)
    u = excitation_signals(case, speed, rec, idx)
    y, status, messages, t = _integrate(case, d, level, idx, u, rec, 0)
    first = [_failure(messages, status, j) for j in range(n)]  # the reasons at time.dt
    halvings = np.zeros(n, int)
    refine = case.config.solver.refine
    for h in range(1, refine + 1):
        again = np.flatnonzero(np.any(status != 0, axis=0))
        if again.size == 0:
            break
        y_h, st_h, msg_h, _ = _integrate(case, d, level, idx[again], u[again], rec, h)
        y[:, again], status[:, again], halvings[again] = y_h, st_h, h
        for k in range(len(d)):
            for a, j in enumerate(again):
                messages[k][j] = msg_h[k][a]
    ok = np.all(status == 0, axis=0)
    spec = periodogram(y.reshape(-1, *y.shape[2:]), 1.0 / rec.dt, transient=rec.transient)
    G = np.stack([weighted_rms(spec.f, spec.S[:, k], kind=o.weighting, band=o.band) if o.table is None else
                  weighted_rms(spec.f, spec.S[:, k] * o.table.magnitude(np.maximum(spec.f, 1e-300)) ** 2,
                               kind=None, band=o.band)
                  for k, o in enumerate(case.outputs)], axis=-1)

    def by_sample(a: np.ndarray) -> np.ndarray:
        return np.moveaxis(a.reshape(len(d), n, *a.shape[1:]), 0, 1)

    steps = rec.dt / 2.0 ** halvings
    message = []
    for j in range(n):
        if halvings[j] == 0:
            message.append("" if ok[j] else "nonlinear integration failed: " + first[j])
        elif ok[j]:
            message.append(f"refined: integrated at dt = {steps[j]:g} s (the step halved {halvings[j]} times, "
                           f"`solver.refine` = {refine}; outputs on the dt = {rec.dt:g} s grid) after failing "
                           f"at dt = {rec.dt:g} s: {first[j]}")
        else:
            message.append(f"nonlinear integration failed at dt = {rec.dt:g} s and at every step down to "
                           f"{steps[j]:g} s (`solver.refine` = {refine}): {_failure(messages, status, j)}")
    return {
        "t": t, "y": by_sample(y.reshape(-1, *y.shape[2:])), "inputs": u,
        "f": spec.f, "psd": by_sample(spec.S), "G": by_sample(G),
        "status": np.where(ok, SampleStatus.OK, SampleStatus.DIVERGED).astype(np.int8),
        "message": tuple(message), "dt": steps,
    }


def _failure(messages: list[list[str]], status: np.ndarray, j: int) -> str:
    """Sample ``j``'s reasons at each design that failed ("" if none did)."""
    return "; ".join(f"design {k}: {messages[k][j]}" for k in range(len(messages))
                     if status[k, j] != 0 and messages[k][j])


@dataclass(frozen=True)
class CaseTimeDomain:
    """Evaluator of the Monte Carlo driver: the time path at several designs.

    Outputs ``G`` (n_designs, n_g) (unscaled, the components' units) and ``psd``
    (n_designs, n_g, n_f) on the periodogram's grid up to the top of ``solver.band``.
    """

    config: CaseConfig
    base_dir: str | None
    designs: tuple[tuple[float, ...], ...]
    speed: float | None
    level: float

    def frequencies(self) -> np.ndarray:
        rec = time_record(self.config)
        n_kept = rec.n_t - math.ceil(rec.transient / rec.dt - 1e-9)
        f = np.fft.rfftfreq(n_kept, rec.dt)
        return f[f <= self.config.solver.band[1] * (1.0 + 1e-12)]

    def __call__(self, block: SampleBlock) -> BlockResult:
        case = case_of(self.config, self.base_dir)
        run = time_run(case, self.designs, self.speed, self.level, block.indices)
        keep = run["f"] <= self.config.solver.band[1] * (1.0 + 1e-12)
        outputs = {"G": run["G"], "psd": run["psd"][..., keep]}
        if self.config.solver.refine:
            outputs["dt"] = run["dt"]  # which samples were refined, to which step [s]
        return BlockResult(outputs, status=run["status"], message=run["message"])
