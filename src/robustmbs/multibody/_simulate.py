"""Time integration of Eq. (1) for a batch of samples: one entry point, :func:`simulate`.

Methods
-------
``"rk4"``
    Classical Runge-Kutta of order 4 on the index-1 form (accelerations and multipliers
    from Eq. (1) at each stage), fixed step, followed at each step by a mass-weighted
    projection of positions and velocities onto the constraints (the "index-1 scheme with
    projection" of Hairer & Wanner, Solving ODEs II, VII.2), which keeps drift at the
    projection tolerance over any run length. Explicit: stable while ``|lambda| h < 2.78``
    for every eigenvalue ``lambda`` of the linearised system (about 1400 1/s at h = 1/512 s,
    well above the reference vehicle's fastest mode); the fast path.
``"rk4-numba"``
    The same RK4 + projection compiled with numba (robustmbs.multibody._kernel), all samples
    advanced together in parallel; equal to ``"rk4"`` to round-off. Falls back to ``"rk4"``
    for Python-callable force elements and joint friction (``result.stats["kernel"]`` says
    which ran and why). Reactions and energies are computed on this path too: the kernel
    saves every dynamic body's state and the multipliers at the output times and
    integrates the dissipated and input work with the state; the reactions and stored
    energies are evaluated from the saved states by the numpy path's functions, once per
    output time (``result.stats["outputs_s"]``, their cost). The first call compiles the
    kernel (cached on disk afterwards).
``"generalized-alpha"``
    Implicit Lie-group generalized-alpha method (Chung & Hulbert 1993, J. Appl. Mech.
    60:371-375; Lie-group form of Brüls, Cardona & Arnold 2012, Mech. Mach. Theory
    48:121-137) on the same index-1 form, with spectral radius at infinity
    ``rho_inf`` (default 0.8 < 1: high-frequency numerical damping), a modified Newton
    iteration with a finite-difference Jacobian refreshed when convergence slows, and the
    same projection. Second order; unconditionally stable for linear problems: for stiff
    force elements.
``"RK45"``, ``"DOP853"``, ``"Radau"``, ``"BDF"``, ``"LSODA"``
    scipy.integrate.solve_ivp with error-controlled steps (``rtol``, ``atol``) on the
    index-1 form with Baumgarte stabilisation (Baumgarte 1972,
    Comput. Methods Appl. Mech. Eng. 1:1-16), outputs on the uniform grid; for
    smooth problems where a fixed step would be wasteful. The batch is one ODE system to
    solve_ivp, so its samples share the step sizes: a sample's result depends on its batch
    within ``rtol``/``atol`` (the fixed-step methods treat every sample on its own).

Guards
------
A sample whose integration is unstable or inaccurate at its step fails (a status and a
message that says what to change), it is never returned as a number (``guard=True``, the
default; ``result.stats["guard"]`` says what was checked):

* Before the run (``"rk4"``, ``"rk4-numba"``): the model linearised at the initial state
  (:func:`~robustmbs.multibody.linearize` about that state, the drivers at ``t0``), and
  each eigenvalue ``lambda`` with ``Re lambda <= 0`` tested against RK4's stability
  function ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``, ``z = lambda dt``: ``|R(z)| > 1`` is
  outside the stability region (which reaches 2.785 on the negative real axis and
  2 sqrt 2 = 2.828 on the imaginary axis), status 3. Inside it, the error of the mode's
  free response over the run, ``max_n |R(z)^n - exp(n z)|`` (a step-doubling estimate done
  on the linear model, exactly), above ``accuracy_tol`` is status 4: RK4 damps and delays
  a mode at ``|z|`` near 1 by several per cent a step. Modes growing physically
  (``Re lambda > 0``) are left to the bound below.
* After the run (every method): the saved positions and velocities of bodies and points,
  non-finite or beyond :data:`BOUND_FACTOR` times the model's own scales (its size, the
  drivers' amplitude and rate, the initial velocities, a free fall over the run, and the
  linearised model's fastest rate), status 1. During the run, the numpy paths also stop a
  sample at a non-finite state or one beyond 1e8 (to keep the batch's solves finite).

A stable run's numbers are not changed by the guards.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robustmbs._validation import check_positive
from robustmbs.errors import InputError
from robustmbs.multibody._assembly import Assembly, BoundModel, Parameters, State
from robustmbs.multibody._rotations import (
    quat_kinematics,
    quat_multiply,
    quat_to_rotvec,
    rotvec_to_quat,
)

__all__ = ["METHODS", "SimulationResult", "simulate"]

METHODS = ("rk4", "rk4-numba", "generalized-alpha", "RK45", "DOP853", "Radau", "BDF", "LSODA")
#: The energy channels saved with ``energies=True`` (``SimulationResult.energy``).
ENERGY_CHANNELS = ("kinetic", "gravitational", "elastic", "total", "dissipated", "input")
#: Output times evaluated together by :func:`_outputs_from_states` (bounds the massless
#: bodies' motion table: 21 floats per time, sample and body).
_OUTPUT_CHUNK = 256

STATUS_OK = 0
#: The response became non-finite or grew beyond the model's own bound, or the step puts an
#: eigenvalue of the linearised model outside the explicit integrator's stability region.
STATUS_DIVERGED = 1
STATUS_STEP_UNSTABLE = STATUS_DIVERGED
#: (2 is the solvers' "unstable linear model", robustmbs.solvers.STATUS_UNSTABLE.)
#: The step integrates a mode of the linearised model with an error above ``accuracy_tol``.
STATUS_STEP_INACCURATE = 3


@dataclass(frozen=True)
class SimulationResult:
    """Time histories of a batch run; arrays have the batch axis first unless squeezed.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
        Output times [s] (uniform grid).
    data : dict of ndarray
        Channels: ``r``, ``p``, ``v``, ``w``, ``a``, ``dw`` of the saved dynamic bodies
        (S, n_t, n_saved, k); ``point_pos|vel|acc:NAME`` (S, n_t, 3); ``lambda`` (S, n_t, nr)
        and ``reaction_force|torque:JOINT`` (S, n_t, 3) when reactions are saved;
        ``energy:kinetic|gravitational|elastic|total|dissipated|input`` (S, n_t).
    status : ndarray, shape (n_samples,)
        0 ok; 1 diverged (non-finite, or beyond the model's own bound), or the step is
        outside the explicit integrator's stability region; 3 the step is too coarse for
        the accuracy asked (``accuracy_tol``). Failed samples' channels are NaN.
    message : tuple of str
        Per-sample message ('' when ok), with the time of failure and advice.
    constraint_drift : dict of ndarray
        ``position`` and ``velocity``: maximum constraint residual over the run, per sample.
    """

    t: np.ndarray
    data: dict[str, np.ndarray]
    body_names: tuple[str, ...]
    status: np.ndarray
    message: tuple[str, ...]
    constraint_drift: dict[str, np.ndarray]
    method: str
    dt: float
    squeeze: bool
    stats: dict[str, Any] = field(default_factory=dict)
    bound: BoundModel | None = field(default=None, repr=False)

    @property
    def n_samples(self) -> int:
        return int(self.status.shape[0])

    @property
    def ok(self) -> np.ndarray:
        return self.status == STATUS_OK

    def _get(self, key: str, body: str | None = None):
        if key not in self.data:
            raise InputError(f"channel {key!r} was not saved; saved channels: {sorted(self.data)}")
        x = self.data[key]
        if body is not None:
            if body not in self.body_names:
                raise InputError(
                    f"body {body!r} was not saved; saved bodies: {list(self.body_names)}"
                )
            x = x[:, :, self.body_names.index(body)]
        return x[0] if self.squeeze else x

    def position(self, body: str) -> np.ndarray:
        """World centre-of-mass position [m], (n_t, 3) or (S, n_t, 3)."""
        return self._get("r", body)

    def velocity(self, body: str) -> np.ndarray:
        """World centre-of-mass velocity [m/s]."""
        return self._get("v", body)

    def acceleration(self, body: str) -> np.ndarray:
        """World centre-of-mass acceleration [m/s^2]."""
        return self._get("a", body)

    def angular_acceleration(self, body: str) -> np.ndarray:
        """Body-frame angular acceleration dw'/dt [rad/s^2]."""
        return self._get("dw", body)

    def orientation(self, body: str) -> np.ndarray:
        """Euler parameters (..., n_t, 4)."""
        return self._get("p", body)

    def angular_velocity(self, body: str) -> np.ndarray:
        """Body-frame angular velocity [rad/s]."""
        return self._get("w", body)

    def point(self, name: str, what: str = "acc") -> np.ndarray:
        """A saved point's ``pos``, ``vel`` or ``acc`` (world) [m, m/s, m/s^2]."""
        return self._get(f"point_{what}:{name}")

    def energy(self, kind: str = "total") -> np.ndarray:
        """An energy [J] of a run with ``energies=True``, (n_t,) or (S, n_t).

        ``kinetic``, ``gravitational``, ``elastic`` (every element that stores energy:
        springs, bushings, the integrals of nonlinear spring laws), ``total`` (their sum),
        ``dissipated`` (the work of every damper since ``t0``, >= 0, plus the work of the
        rotating frames of Cartesian springs given in a moving body's axes, which has
        either sign: such a spring is not conservative), ``input`` (the work
        done on the model since ``t0`` by drivers, the massless bodies' prescribed motion,
        applied loads and Python-callable elements: ``BoundModel.input_power``), or
        ``balance``, ``total + dissipated - input - total(t0)``: zero for an exact
        integration, the integrator's energy error otherwise.

        The works ride along with the state in the RK4 methods (two more states of the
        same step), so the balance holds to RK4's accuracy, O(h^4); generalized-alpha
        integrates them by the trapezoidal rule over each step, the scipy methods over
        the output grid (second order in its step). Joint friction's work (the numpy
        path's) is dissipation, with the normal force of each stage's multipliers.
        """
        if kind == "balance":
            tot = self._get("energy:total")
            return (tot + self._get("energy:dissipated") - self._get("energy:input")
                    - tot[..., :1])
        return self._get(f"energy:{kind}")

    def multipliers(self) -> np.ndarray:
        """Lagrange multipliers of the independent constraint rows."""
        return self._get("lambda")

    def reaction(self, joint: str) -> tuple[np.ndarray, np.ndarray]:
        """World force [N] and torque [N m] that ``joint`` applies to its body j, the torque
        about the joint's point on body j; each (n_t, 3) or (S, n_t, 3).

        Saved with ``reactions=True``; derived from the multipliers of the joint's rows
        (``-C_j^T lambda``). The reactions of joints listed in ``Assembly.indeterminate``
        are one admissible split among many; joints of massless bodies give NaN.
        """
        key = f"reaction_force:{joint}"
        if key not in self.data:
            if self.bound is not None and joint not in self.bound.asm.joint_names:
                raise InputError(
                    f"no joint named {joint!r}; joints: {self.bound.asm.joint_names}"
                )
            raise InputError("joint reactions were not saved: run with reactions=True")
        return self._get(key), self._get(f"reaction_torque:{joint}")


def _as_bound(model, params, inputs) -> BoundModel:
    if isinstance(model, BoundModel):
        if params is not None or inputs:
            # they would be ignored silently: a BoundModel carries its own
            raise InputError(
                "`params` and `inputs` cannot be given with a BoundModel, which carries its "
                "own: pass its Assembly (`bm.asm`) to simulate other parameters or inputs"
            )
        return model
    asm = model if isinstance(model, Assembly) else model.assemble()
    if params is None:
        params = asm.parameters(1)
    if not isinstance(params, Parameters):
        raise InputError(f"`params` must be Parameters from Assembly.parameters(), got {params!r}")
    return asm.bind(params, inputs=inputs)


def _deriv(bm: BoundModel, t: float, st: State, kin, drive):
    a, dw, lam = bm.accelerations(t, st, kin, drive)
    return a, dw, lam


def simulate(
    model,
    *,
    t_end: float,
    dt: float,
    method: str = "rk4",
    params: Parameters | None = None,
    inputs: dict | None = None,
    t0: float = 0.0,
    initial: State | str = "reference",
    save_every: int = 1,
    bodies: str | list[str] | None = "all",
    points: dict[str, tuple[str, Any]] | None = None,
    reactions: bool = False,
    energies: bool = False,
    rho_inf: float = 0.8,
    rtol: float = 1e-6,
    atol: float = 1e-9,
    projection_tol: float = 1e-10,
    chunk: int = 256,
    progress=None,
    guard: bool = True,
    accuracy_tol: float = 0.1,
) -> SimulationResult:
    """Integrate the equations of motion (Eq. 1) of a batch of parameter sets in time.

    Parameters
    ----------
    model : Model, Assembly or BoundModel
        What to simulate; a Model is assembled.
    t_end, dt : float
        Final time and step (the output grid step times ``save_every``) [s].
    method : str
        One of :data:`METHODS` (see the module notes).
    params : Parameters, optional
        Per-sample parameters (batch of ``n_samples``); default the nominal model, and the
        batch axis is then squeezed from the outputs.
    inputs : dict, optional
        Motions of the named inputs of driving constraints (e.g. one road Signal per wheel
        with one row per sample).
    initial : State or str
        ``"reference"``: the reference configuration (shifted centres of mass), projected
        onto the constraints (consistent initial conditions); ``"equilibrium"``: the static
        equilibrium at ``t0``; or a :class:`State` (it is projected too).
    save_every : int
        Keep one step in ``save_every`` on the output grid.
    bodies : "all", list of str or None
        Dynamic bodies whose states and accelerations are saved.
    points : dict, optional
        ``{name: (body, point)}``: body points (world, reference configuration; ``None`` for
        the body's actual centre of mass) whose position, velocity and acceleration are saved.
    reactions, energies : bool
        Save the Lagrange multipliers and the joint reactions / the energies, the
        dissipated and the input work (:meth:`SimulationResult.energy`).
    rho_inf : float
        Spectral radius at infinity of generalized-alpha, in [0, 1].
    rtol, atol : float
        Tolerances of the error-controlled scipy methods.
    progress : object, optional
        ``start(total)``, ``advance(n)``, ``finish()``; called once per chunk.
    guard : bool
        Check the step before the run and the response after it (module notes, "Guards");
        a sample that fails gets a non-zero status and a message, the others are
        unchanged. False: only the non-finite / 1e8 test during the run.
    accuracy_tol : float
        Largest error, relative to its amplitude, allowed on the free response of any mode
        of the linearised model over the run (explicit methods), > 0 (default 0.1).

    Returns
    -------
    SimulationResult

    Examples
    --------
    >>> import numpy as np
    >>> from robustmbs import multibody as mb
    >>> m = mb.Model(gravity=(0, 0, -9.81))
    >>> arm = m.add_body("arm", mass=1.0, inertia=np.diag([1e-3] * 3), position=(1, 0, 0))
    >>> _ = m.add_joint(mb.Revolute(m.ground, arm, point=(0, 0, 0), axis=(0, 1, 0)))
    >>> res = mb.simulate(m, t_end=0.5, dt=1e-3)
    >>> res.position("arm").shape
    (501, 3)
    """
    if method not in METHODS:
        raise InputError(f"`method` must be one of {list(METHODS)}, got {method!r}")
    check_positive("dt", dt, "s")
    check_positive("t_end", t_end - t0 if np.isfinite(t_end) else np.nan, "s (t_end - t0)")
    if not isinstance(save_every, (int, np.integer)) or save_every < 1:
        raise InputError(f"`save_every` must be an integer >= 1, got {save_every!r}")
    if not 0.0 <= rho_inf <= 1.0:
        raise InputError(f"`rho_inf` must be in [0, 1], got {rho_inf!r}")
    if not isinstance(guard, bool):
        raise InputError(f"`guard` must be True or False, got {guard!r}")
    check_positive("accuracy_tol", accuracy_tol)
    squeeze = params is None and not isinstance(model, BoundModel)
    bm = _as_bound(model, params, inputs)
    asm = bm.asm
    S, nd = bm.n_samples, bm.nd
    n_steps = round((t_end - t0) / dt)
    if n_steps < 1:
        raise InputError(f"`t_end` - `t0` must cover at least one step of {dt} s")
    # saved bodies
    if bodies == "all":
        saved = list(range(nd))
    elif bodies is None:
        saved = []
    else:
        saved = []
        for b in bodies:
            k = asm.body_index(b)
            if k >= nd:
                raise InputError(f"body {b!r} is massless: save it as a point instead")
            saved.append(k)
    saved_names = tuple(asm.body_names[k] for k in saved)
    pts = []
    for name, (bname, P) in (points or {}).items():
        k = asm.body_index(bname)
        if P is None:
            s_loc = np.zeros((S, 1, 3))
        else:
            Pw = np.broadcast_to(np.asarray(P, dtype=float), (S, 1, 3))
            s_loc = asm._local_point(bm.params, np.array([k]), Pw)
        pts.append((name, np.array([k]), s_loc))

    # initial state: consistent with the constraints
    drive0 = bm.drive(np.array([t0]))
    drive0 = tuple(x[0] for x in drive0)
    kin0 = bm.kinematics(*drive0)
    if isinstance(initial, State):
        st = initial.copy()
    elif initial == "reference":
        st = bm.reference_state()
    elif initial == "equilibrium":
        from robustmbs.multibody._analysis import static_equilibrium

        st = static_equilibrium(bm, t=t0).state
    else:
        raise InputError(f"`initial` must be 'reference', 'equilibrium' or a State, got {initial!r}")
    st, _, _ = bm.project(st, kin0, drive0, tol=projection_tol)
    st_start = st.copy()

    n_out = n_steps // save_every + 1
    t_out = t0 + dt * save_every * np.arange(n_out)
    data: dict[str, np.ndarray] = {}
    ns = len(saved)
    if ns:
        for key, k in (("r", 3), ("p", 4), ("v", 3), ("w", 3), ("a", 3), ("dw", 3)):
            data[key] = np.full((S, n_out, ns, k), np.nan)
    for name, _, _ in pts:
        for what in ("pos", "vel", "acc"):
            data[f"point_{what}:{name}"] = np.full((S, n_out, 3), np.nan)
    if reactions:
        data["lambda"] = np.full((S, n_out, bm.n_rows), np.nan)
    if energies:
        for kname in ENERGY_CHANNELS:
            data[f"energy:{kname}"] = np.full((S, n_out), np.nan)
    # dissipated and input work since t0 (S, 2), advanced with the state
    works = np.zeros((S, 2))

    def power(t, s, kin, drv, lam):
        """Dissipated and input power [W], (S, 2)."""
        diss = bm.dissipation(s, kin)
        if bm.friction is not None:
            diss = diss + bm.friction_power(s, kin, drv, lam)
        return np.stack([diss, bm.input_power(t, s, kin, drv, lam)], -1)
    # joint reactions go to their own table, merged at the end (the compiled path fills it
    # from its saved states)
    reac: dict[str, np.ndarray] = {}
    if reactions:
        for jname in asm.joint_names:
            for what in ("force", "torque"):
                reac[f"reaction_{what}:{jname}"] = np.full((S, n_out, 3), np.nan)
    status = np.zeros(S, dtype=np.int8)
    messages = [""] * S
    # before any step; a flagged sample is still integrated (the run may say when it
    # diverged) and is failed whatever the run gives
    pre = _precheck(bm, st, t0, dt, n_steps, method, accuracy_tol) if guard else None
    drift_p = np.zeros(S)
    drift_v = np.zeros(S)

    def record(j, t, st, kin, acc, lam):
        if ns:
            data["r"][:, j] = st.r[:, saved]
            data["p"][:, j] = st.p[:, saved]
            data["v"][:, j] = st.v[:, saved]
            data["w"][:, j] = st.w[:, saved]
            data["a"][:, j] = acc[0][:, saved]
            data["dw"][:, j] = acc[1][:, saved]
        for name, b, s_loc in pts:
            pos, vel, ac = bm.point_kinematics(st, kin, acc, b, s_loc)
            data[f"point_pos:{name}"][:, j] = pos[:, 0]
            data[f"point_vel:{name}"][:, j] = vel[:, 0]
            data[f"point_acc:{name}"][:, j] = ac[:, 0]
        if reactions:
            data["lambda"][:, j] = lam
            rf, rt = bm.joint_reactions(st, kin, lam)
            for k, jname in enumerate(asm.joint_names):
                reac[f"reaction_force:{jname}"][:, j] = rf[:, k]
                reac[f"reaction_torque:{jname}"][:, j] = rt[:, k]
        if energies:
            e = bm.energies(st, kin)
            for kname, val in e.items():
                data[f"energy:{kname}"][:, j] = val
            data["energy:dissipated"][:, j] = works[:, 0]
            data["energy:input"][:, j] = works[:, 1]

    def check(st, t, good):
        x = np.concatenate([st.r, st.v, st.w], -1).reshape(S, -1)
        bad = ~np.all(np.isfinite(x), axis=1) | (np.max(np.abs(x), axis=1) > 1e8)
        bad &= good
        for s in np.flatnonzero(bad):
            status[s] = STATUS_DIVERGED
            messages[s] = (
                f"sample {s} diverged at t = {t:.6g} s with method {method!r}: reduce `dt` "
                f"(now {dt:g} s), use method='generalized-alpha' for stiff elements, or check "
                "the sample's parameters"
            )
        return bad

    def sanitize(st, ref):
        """Replace diverged samples by a harmless state so batched solves stay finite."""
        bad = status != STATUS_OK
        if np.any(bad):
            st.r[bad], st.p[bad], st.v[bad], st.w[bad] = ref.r[bad], ref.p[bad], ref.v[bad], ref.w[bad]
        return st

    ref_state = st.copy()
    a0, dw0, lam0 = bm.accelerations(t0, st, kin0, drive0)
    pw = power(t0, st, kin0, drive0, lam0) if energies else None
    record(0, t0, st, kin0, (a0, dw0), lam0)
    stats: dict[str, Any] = {"n_steps": n_steps, "rhs_evaluations": 1}
    if pre is not None:
        stats["guard"] = dict(pre.info)
    if progress is not None:
        progress.start(n_steps)

    # -- compiled fast path (robustmbs.multibody._kernel); the numpy "rk4" is its oracle --
    if method == "rk4-numba":
        from robustmbs.multibody import _kernel

        reason = _kernel.unsupported_reason(bm, energies=energies)
        stats["kernel"] = "numba" if reason is None else f"numpy (fallback: {reason})"
        if reason is None:
            # reactions and energies need every dynamic body's saved state
            kdata, ksaved = data, saved
            if (reactions or energies) and len(saved) < nd:
                ksaved = list(range(nd))
                kdata = dict(data)
                for key, x0 in (("r", st.r), ("p", st.p), ("v", st.v), ("w", st.w),
                                ("a", a0), ("dw", dw0)):
                    kdata[key] = np.full((S, n_out, nd, x0.shape[-1]), np.nan)
                    kdata[key][:, 0] = x0
            kworks = None
            if energies:
                kworks = np.zeros((S, n_out, 2))
                kworks[:, 0] = pw
            kst, kdp, kdv, kfail = _kernel.integrate_rk4(
                bm, st, (a0, dw0), t0=t0, dt=dt, n_steps=n_steps, save_every=save_every,
                saved=ksaved, points=pts, reactions=reactions, data=kdata, tol=projection_tol,
                progress=progress, works=kworks)
            if kdata is not data:
                for key in ("r", "p", "v", "w", "a", "dw"):
                    if key in data:
                        data[key][:] = kdata[key][:, :, saved]
            if reactions or energies:
                import time

                tic = time.perf_counter()
                _outputs_from_states(bm, t_out, kdata, kworks, reac, data, reactions, energies)
                stats["outputs_s"] = time.perf_counter() - tic
            drift_p[:], drift_v[:] = kdp, kdv
            for s in np.flatnonzero((kst != 0) & (status == STATUS_OK)):
                status[s] = STATUS_DIVERGED
                messages[s] = _kernel.failure_message(int(s), kfail[s], int(kst[s]), dt)
            stats["rhs_evaluations"] += 4 * n_steps
        else:
            method = "rk4"
    # -- end of the compiled fast path --
    if method in ("rk4", "generalized-alpha"):
        integ = _rk4 if method == "rk4" else _GeneralizedAlpha(bm, dt, rho_inf)
        acc = (a0, dw0)
        step = 0
        while step < n_steps:
            nc = min(chunk, n_steps - step)
            # motions of massless bodies on the half-step grid of this chunk (vectorised in time)
            tt = t0 + dt * (step + 0.5 * np.arange(2 * nc + 1))
            f, df, ddf = bm.drive(tt)
            kin_c = bm.kinematics(f, df, ddf)
            for k in range(nc):
                n = step + k
                t = t0 + n * dt
                get = lambda m, kk=k, kc=kin_c, f=f, df=df, ddf=ddf: (  # noqa: E731
                    kc.at(2 * kk + m), (f[2 * kk + m], df[2 * kk + m], ddf[2 * kk + m]))
                if method == "rk4":
                    st, dwork = integ(bm, t, dt, st, acc, get, power if energies else None, pw)
                    stats["rhs_evaluations"] += 3
                else:
                    st = integ.step(t, st, acc, get)
                kin1, drv1 = get(2)
                good = status == STATUS_OK
                check(st, t + dt, good)
                st = sanitize(st, ref_state)
                st, ep, ev = bm.project(st, kin1, drv1, tol=projection_tol)
                drift_p[:] = np.maximum(drift_p, np.where(status == 0, ep, 0.0))
                drift_v[:] = np.maximum(drift_v, np.where(status == 0, ev, 0.0))
                a1, dw1, lam1 = bm.accelerations(t + dt, st, kin1, drv1)
                stats["rhs_evaluations"] += 1
                if energies:  # the works: RK4's own quadrature, or the trapezoid (g.-alpha)
                    pw1 = power(t + dt, st, kin1, drv1, lam1)
                    works += dwork if method == "rk4" else 0.5 * dt * (pw + pw1)
                    pw = pw1
                if method == "generalized-alpha":
                    integ.accept(a1, dw1)
                acc = (a1, dw1)
                if (n + 1) % save_every == 0:
                    record((n + 1) // save_every, t + dt, st, kin1, acc, lam1)
            step += nc
            if progress is not None:
                progress.advance(nc)
        if method == "generalized-alpha":
            stats.update(integ.stats)
    elif method != "rk4-numba":
        last = {"t": t0, "P": pw}

        def trapezoid(t, s, kin, drv, lam):
            """The works over the output grid (scipy's dense steps are not seen here)."""
            if energies:
                P = power(t, s, kin, drv, lam)
                works[:] += 0.5 * (t - last["t"]) * (last["P"] + P)
                last["t"], last["P"] = t, P

        st = _scipy_integrate(bm, method, t0, dt, n_steps, save_every, st, rtol, atol, record,
                              status, messages, stats, (drift_p, drift_v), trapezoid)
    if progress is not None:
        progress.finish()
    if reactions:
        data.update(reac)
    if pre is not None:
        for s in np.flatnonzero(pre.status):
            if status[s] == STATUS_OK:
                status[s], messages[s] = pre.status[s], pre.messages[s]
            else:  # it diverged in the run too: say why, and what step would do
                messages[s] = f"{messages[s]}; {pre.messages[s]}"
        scales = _response_scales(bm, st_start, t0, t0 + n_steps * dt, pre.omega, dt)
        _bound_check(data, st_start, saved, pts, scales, status, messages, method, dt)
        stats["guard"]["bound_factor"] = BOUND_FACTOR
        stats["guard"]["failed"] = int(np.count_nonzero(status))
    for arr in data.values():
        if arr.ndim >= 2:
            arr[status != STATUS_OK] = np.nan
    return SimulationResult(
        t=t_out, data=data, body_names=saved_names, status=status, message=tuple(messages),
        constraint_drift={"position": drift_p, "velocity": drift_v}, method=method, dt=dt,
        squeeze=squeeze, stats=stats, bound=bm,
    )


def _outputs_from_states(bm: BoundModel, t_out: np.ndarray, kdata: dict, kworks, reac: dict,
                         data: dict, reactions: bool, energies: bool) -> None:
    """Joint reactions and energies of a compiled run from its saved states, in place.

    ``kdata`` holds every dynamic body's ``r, p, v, w`` (S, n_t, nd, k) and ``lambda`` at the
    output times ``t_out``; ``kworks`` (S, n_t, 2) the dissipated and input work the kernel
    integrated. The numpy path's own functions (``joint_reactions``, ``energies``) are
    evaluated once per output time, all samples at once; the massless bodies' motion at
    those times comes from the kernel's code (``kinematics_numba``), in chunks of
    :data:`_OUTPUT_CHUNK` times.
    """
    from robustmbs.multibody._assembly import Kinematics
    from robustmbs.multibody._kernel import kinematics_numba

    asm = bm.asm
    for c0 in range(0, t_out.shape[0], _OUTPUT_CHUNK):
        tc = t_out[c0:c0 + _OUTPUT_CHUNK]
        kin_c = Kinematics(*kinematics_numba(bm, tc)) if bm.nk else bm.kinematics(*bm.drive(tc))
        for q in range(tc.shape[0]):
            j = c0 + q
            st = State(*(np.ascontiguousarray(kdata[k][:, j]) for k in ("r", "p", "v", "w")))
            if not np.all(np.isfinite(st.r)):  # a failed sample: NaN rows, left as they are
                st = State(*(np.nan_to_num(x) for x in (st.r, st.p, st.v, st.w)))
                st.p[np.all(st.p == 0.0, axis=-1)] = (1.0, 0.0, 0.0, 0.0)
            kin = kin_c.at(q)
            if reactions:
                rf, rt = bm.joint_reactions(st, kin, kdata["lambda"][:, j])
                for k, jname in enumerate(asm.joint_names):
                    reac[f"reaction_force:{jname}"][:, j] = rf[:, k]
                    reac[f"reaction_torque:{jname}"][:, j] = rt[:, k]
            if energies:
                for kname, val in bm.energies(st, kin).items():
                    data[f"energy:{kname}"][:, j] = val
    if energies:
        data["energy:dissipated"][:] = kworks[..., 0]
        data["energy:input"][:] = kworks[..., 1]


def _advance(st: State, h: float, dv, dw, dr=None, dp=None) -> State:
    return State(
        st.r + h * (st.v if dr is None else dr),
        st.p + h * (quat_kinematics(st.p, st.w) if dp is None else dp),
        st.v + h * dv,
        st.w + h * dw,
    )


def _rk4(bm: BoundModel, t: float, h: float, st: State, acc, get, power=None, p1=None):
    """One classical RK4 step; ``acc`` holds the accelerations at (t, st) (first stage).

    With ``power(t, state, kin, drive, lam) -> (S, m)`` and its value ``p1`` at (t, st),
    the integrals of those powers over the step ride along as m more states of the same
    step; returns the new state and them ((S, m), or None without ``power``)."""
    k1r, k1p, k1v, k1w = st.v, quat_kinematics(st.p, st.w), acc[0], acc[1]
    s2 = _advance(st, 0.5 * h, k1v, k1w, k1r, k1p)
    kin, drv = get(1)
    k2v, k2w, lam2 = bm.accelerations(t + 0.5 * h, s2, kin, drv)
    k2r, k2p = s2.v, quat_kinematics(s2.p, s2.w)
    s3 = _advance(st, 0.5 * h, k2v, k2w, k2r, k2p)
    k3v, k3w, lam3 = bm.accelerations(t + 0.5 * h, s3, kin, drv)
    k3r, k3p = s3.v, quat_kinematics(s3.p, s3.w)
    work = None
    if power is not None:
        work = p1 + 2 * power(t + 0.5 * h, s2, kin, drv, lam2) + 2 * power(
            t + 0.5 * h, s3, kin, drv, lam3)
    s4 = _advance(st, h, k3v, k3w, k3r, k3p)
    kin, drv = get(2)
    k4v, k4w, lam4 = bm.accelerations(t + h, s4, kin, drv)
    k4r, k4p = s4.v, quat_kinematics(s4.p, s4.w)
    c = h / 6.0
    if power is not None:
        work = c * (work + power(t + h, s4, kin, drv, lam4))
    p = st.p + c * (k1p + 2 * k2p + 2 * k3p + k4p)
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    return State(
        st.r + c * (k1r + 2 * k2r + 2 * k3r + k4r),
        p,
        st.v + c * (k1v + 2 * k2v + 2 * k3v + k4v),
        st.w + c * (k1w + 2 * k2w + 2 * k3w + k4w),
    ), work


class _GeneralizedAlpha:
    """Lie-group generalized-alpha on the index-1 form; see the module notes."""

    def __init__(self, bm: BoundModel, h: float, rho: float):
        self.bm, self.h = bm, h
        self.am = (2 * rho - 1) / (rho + 1)
        self.af = rho / (rho + 1)
        self.gamma = 0.5 + self.af - self.am
        self.beta = 0.25 * (self.gamma + 0.5) ** 2
        self.apseudo = None
        self.acc = None
        self.jac_lu = None
        # residual_evaluations: the equations of motion evaluated by the Newton iterations
        # and the Jacobians, on top of the one per step in rhs_evaluations
        self.stats = {"newton_iterations": 0, "jacobian_updates": 0, "steps": 0,
                      "newton_unconverged": 0, "residual_evaluations": 0}

    def _config(self, st: State, ap_new):
        h, b, g = self.h, self.beta, self.gamma
        ap = self.apseudo
        dq = h * np.concatenate([st.v, st.w], -1) + h * h * ((0.5 - b) * ap + b * ap_new)
        v_new = np.concatenate([st.v, st.w], -1) + h * ((1 - g) * ap + g * ap_new)
        p = quat_multiply(st.p, rotvec_to_quat(dq[..., 3:]))
        p /= np.linalg.norm(p, axis=-1, keepdims=True)
        return State(st.r + dq[..., :3], p, v_new[..., :3].copy(), v_new[..., 3:].copy())

    def _residual(self, t1, st, a_new, get):
        ap_new = ((1 - self.af) * a_new + self.af * self.acc - self.am * self.apseudo) / (1 - self.am)
        s1 = self._config(st, ap_new)
        kin, drv = get(2)
        a, dw, _ = self.bm.accelerations(t1, s1, kin, drv)
        self.stats["residual_evaluations"] += 1
        return a_new - np.concatenate([a, dw], -1), s1, ap_new

    def _jacobian(self, t1, st, a_new, get, r0):
        """Finite-difference Jacobian of the residual w.r.t. the new accelerations."""
        S, nd = st.r.shape[:2]
        n = 6 * nd
        # per-sample step: a sample's iteration matrix must not depend on its batch
        eps = 1e-6 * np.maximum(1.0, np.max(np.abs(a_new.reshape(S, n)), axis=-1))
        Jm = np.empty((S, n, n))
        for k in range(n):  # construction of the iteration matrix, not a time-step loop
            da = np.zeros_like(a_new).reshape(S, n)
            da[:, k] = eps
            rk, _, _ = self._residual(t1, st, a_new + da.reshape(S, nd, 6), get)
            Jm[:, :, k] = (rk - r0).reshape(S, n) / eps[:, None]
        self.stats["jacobian_updates"] += 1
        return np.linalg.inv(Jm)

    def step(self, t, st: State, acc, get) -> State:
        if self.acc is None:
            self.acc = np.concatenate(acc, -1)
            self.apseudo = self.acc.copy()
        S, nd = st.r.shape[:2]
        n = 6 * nd
        t1 = t + self.h
        a_new = self.acc.copy()
        res, s1, ap_new = self._residual(t1, st, a_new, get)
        if self.jac_lu is None:
            self.jac_lu = self._jacobian(t1, st, a_new, get, res)
        # convergence, updates and Jacobian refreshes are decided per sample, so that a
        # sample's result does not depend on the other samples of its batch
        scale = 1.0 + np.max(np.abs(self.acc.reshape(S, n)), axis=-1)
        for it in range(12):
            active = np.max(np.abs(res.reshape(S, n)), axis=-1) >= 1e-9 * scale
            if not np.any(active):
                break
            if it in (4, 8):
                jac = self._jacobian(t1, st, a_new, get, res)
                self.jac_lu = np.where(active[:, None, None], jac, self.jac_lu)
            step = np.einsum("sij,sj->si", self.jac_lu, res.reshape(S, n)).reshape(S, nd, 6)
            a_new = np.where(active[:, None, None], a_new - step, a_new)
            res, s1, ap_new = self._residual(t1, st, a_new, get)
            self.stats["newton_iterations"] += 1
        else:
            active = np.max(np.abs(res.reshape(S, n)), axis=-1) >= 1e-9 * scale
            self.stats["newton_unconverged"] += int(np.count_nonzero(active))
        self.stats["steps"] += 1
        self._ap_new = ap_new
        return s1

    def accept(self, a1, dw1):
        self.apseudo = self._ap_new
        self.acc = np.concatenate([a1, dw1], -1)


def _scipy_integrate(bm, method, t0, dt, n_steps, save_every, st, rtol, atol, record, status,
                     messages, stats, drift, on_output):
    """Error-controlled integration with scipy on the index-1 form + Baumgarte terms.

    The drift of the saved states (Baumgarte bounds it, nothing projects it away) is
    accumulated into ``drift = (position, velocity)``.
    """
    from scipy.integrate import solve_ivp

    S, nd = bm.n_samples, bm.nd
    t_eval = t0 + dt * save_every * np.arange(n_steps // save_every + 1)
    t_end = t0 + dt * n_steps
    shapes = [(S, nd, 3), (S, nd, 4), (S, nd, 3), (S, nd, 3)]
    sizes = [int(np.prod(s)) for s in shapes]

    def unpack(y):
        parts = np.split(y, np.cumsum(sizes)[:-1])
        return State(*[p.reshape(s) for p, s in zip(parts, shapes, strict=True)])

    alpha_b = 10.0  # Baumgarte gains [1/s]: critically damped drift of time constant 0.1 s

    def rhs(t, y):
        s = unpack(y)
        drv = tuple(x[0] for x in bm.drive(np.array([t])))
        kin = bm.kinematics(*drv)
        a, dw, _ = bm.accelerations(t, s, kin, drv)
        if bm.n_rows:
            # Baumgarte: pull position and velocity drift back along the projection, for
            # the rotations too (orientation drift is most of a jointed body's drift)
            s2, _, _ = bm.project(s, kin, drv, tol=1e-12, max_iter=1)
            p1 = s.p / np.linalg.norm(s.p, axis=-1, keepdims=True)
            p2 = s2.p / np.linalg.norm(s2.p, axis=-1, keepdims=True)
            dth = quat_to_rotvec(quat_multiply(p1 * np.array([1.0, -1.0, -1.0, -1.0]), p2))
            a = a + alpha_b * (s2.v - s.v) + alpha_b**2 * (s2.r - s.r)
            dw = dw + alpha_b * (s2.w - s.w) + alpha_b**2 * dth
        stats["rhs_evaluations"] += 1
        p = s.p / np.linalg.norm(s.p, axis=-1, keepdims=True)
        return np.concatenate([s.v.ravel(), quat_kinematics(p, s.w).ravel(), a.ravel(), dw.ravel()])

    y0 = np.concatenate([st.r.ravel(), st.p.ravel(), st.v.ravel(), st.w.ravel()])
    sol = solve_ivp(rhs, (t0, t_end), y0, method=method, t_eval=t_eval, rtol=rtol, atol=atol)
    stats["scipy_status"] = sol.status
    stats["scipy_message"] = sol.message
    for j in range(1, sol.y.shape[1]):
        s = unpack(sol.y[:, j])
        s.p = s.p / np.linalg.norm(s.p, axis=-1, keepdims=True)
        drv = tuple(x[0] for x in bm.drive(np.array([sol.t[j]])))
        kin = bm.kinematics(*drv)
        a, dw, lam = bm.accelerations(sol.t[j], s, kin, drv)
        on_output(sol.t[j], s, kin, drv, lam)
        record(j, sol.t[j], s, kin, (a, dw), lam)
        ep, ev = bm.constraint_residuals(s, kin, drv)
        np.maximum(drift[0], ep, out=drift[0])
        np.maximum(drift[1], ev, out=drift[1])
        st = s
    if sol.status != 0:
        for k in range(S):
            status[k] = STATUS_DIVERGED
            messages[k] = f"solve_ivp({method}) failed: {sol.message}; try method='generalized-alpha'"
    return st


# -- divergence and accuracy guards ---------------------------------------------------------
#: Extent of the classical RK4's absolute-stability region ``|R(z)| <= 1`` along the axes,
#: quoted in the messages: [-2.785, 0] on the negative real axis, [-2.828, 2.828] (2 sqrt 2)
#: on the imaginary axis (Hairer & Wanner, Solving ODEs II, IV.2, Fig. 2.1).
RK4_REAL_EXTENT = 2.785293563
RK4_IMAG_EXTENT = 2.0 * np.sqrt(2.0)
#: The post-run bound: a response this many times the model's own scales (see
#: :func:`_response_scales`) counts as diverged. An unstable integration grows
#: geometrically, so it crosses such a factor within a few dozen steps of becoming visible,
#: while no bounded physical motion of the model comes near it.
BOUND_FACTOR = 1.0e3
#: Points of the run (log-spaced) at which the accuracy check evaluates a mode's free-response
#: error: enough to find the maximum of that smooth function of n to a few per cent.
_N_ERROR_POINTS = 128
#: Driver values sampled for the response scales (the bound needs their size, not their peaks
#: to the last step).
_N_DRIVE_POINTS = 2049
_EXPLICIT = ("rk4", "rk4-numba")


def _rk4_amplification(z: np.ndarray) -> np.ndarray:
    """RK4's stability function ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`` (``z = lambda h``)."""
    return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))


def _free_mode_error(z: np.ndarray, n_steps: int, tol: float) -> np.ndarray:
    """``max over 1 <= n <= n_steps of |R(z)^n - exp(n z)|``, per eigenvalue ``z``.

    Parameters
    ----------
    z : ndarray of complex, any shape
        Eigenvalues of the linearised model times the step, for modes with ``Re z <= 0``.
    n_steps : int
        Steps of the run.
    tol : float
        The accuracy tolerance: the search stops once both responses have decayed below
        ``tol / 2`` (the error is below ``tol`` at every later step).

    Returns
    -------
    ndarray, shape of ``z``
        The largest error of RK4's free response of each mode, relative to its initial
        amplitude, over the run: the amplitude and phase error per step compounded over the
        mode's memory (its decay time, at most the run).
    """
    zf = z.reshape(-1, 1)
    Rz, Ez = _rk4_amplification(zf), np.exp(zf)
    rho = np.maximum(np.abs(Rz), np.abs(Ez))
    with np.errstate(divide="ignore"):
        n_decay = np.log(0.5 * tol) / np.log(np.minimum(rho, 1.0 - 1e-16))
    n_max = np.clip(np.ceil(n_decay), 1.0, float(n_steps))
    nn = np.round(n_max ** np.linspace(0.0, 1.0, _N_ERROR_POINTS)[None, :])
    with np.errstate(all="ignore"):
        err = np.max(np.abs(Rz**nn - np.exp(nn * zf)), axis=1)
    return err.reshape(z.shape)


@dataclass(frozen=True)
class _Precheck:
    """What the pre-run check found, per sample."""

    status: np.ndarray  # (S,) int8: 0, STATUS_STEP_UNSTABLE or STATUS_STEP_INACCURATE
    messages: list[str]
    omega: np.ndarray  # (S,) largest |lambda| of the linearised model [1/s]; NaN if unknown
    info: dict[str, Any]


def _precheck(bm: BoundModel, st: State, t0: float, dt: float, n_steps: int, method: str,
              accuracy_tol: float) -> _Precheck:
    """Linearise about the initial state and test ``lambda h`` against RK4's region.

    Unstable: an eigenvalue with ``Re lambda <= 0`` (a mode the physics does not amplify)
    whose ``|R(lambda h)| > 1``. Inaccurate: such a mode whose free response RK4 gets wrong
    by more than ``accuracy_tol`` of its amplitude over the run (:func:`_free_mode_error`).
    Modes with ``Re lambda > 0`` grow physically and are left to the post-run bound. For the
    implicit and error-controlled methods only ``omega`` (the post-run bound's rate) is
    wanted; it is computed for them too, where the linearisation runs.
    """
    from robustmbs.errors import ModelError, SimulationError
    from robustmbs.multibody._analysis import Equilibrium, linearize

    S = bm.n_samples
    status = np.zeros(S, dtype=np.int8)
    messages = [""] * S
    omega = np.full(S, np.nan)
    try:
        eq = Equilibrium(state=st.copy(), residual=np.zeros(S), iterations=0, t=t0)
        lin = linearize(bm, equilibrium=eq, kernel="numba" if method == "rk4-numba" else "numpy")
        lam = np.linalg.eigvals(lin.state_matrix())  # (S, 2 n_f)
    except (SimulationError, ModelError, np.linalg.LinAlgError, FloatingPointError) as exc:
        reason = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        return _Precheck(status, messages, omega,
                         {"precheck": f"skipped: the linearisation at the initial state failed ({reason})"})
    if lam.shape[1] == 0:
        return _Precheck(status, messages, np.zeros(S), {"precheck": "no degree of freedom"})
    finite = np.all(np.isfinite(lam), axis=1)
    omega = np.where(finite, np.max(np.abs(np.where(np.isfinite(lam), lam, 0.0)), axis=1), np.nan)
    info: dict[str, Any] = {"precheck": "ok", "max_abs_lambda_h": float(np.nanmax(omega, initial=0.0) * dt)}
    if method not in _EXPLICIT:
        info["precheck"] = f"only the rate of the bound (method {method!r} is not explicit)"
        return _Precheck(status, messages, omega, info)
    z = lam * dt
    # Re z <= 0 up to the finite differences' error of the eigenvalues (a rigid or undamped
    # mode is marginal: its eigenvalue may come out with a real part of 1e-9 |lambda|);
    # a mode is amplified by the step when |R(z)| exceeds 1 and the exact |exp(z)| both
    stable_mode = z.real <= 1e-6 * np.abs(z)
    amp = np.where(stable_mode, np.abs(_rk4_amplification(z)) / np.maximum(1.0, np.abs(np.exp(z))), 0.0)
    err = np.zeros(z.shape)
    err[stable_mode] = _free_mode_error(z[stable_mode], n_steps, accuracy_tol)
    worst_err = np.max(err, axis=1)
    info["max_free_mode_error"] = float(np.max(worst_err))
    for s in range(S):  # messages for the few flagged samples
        if not finite[s]:
            status[s] = STATUS_STEP_UNSTABLE
            messages[s] = (f"sample {s}: the model linearised at the initial state has non-finite "
                           "eigenvalues; check the sample's parameters")
            continue
        k = int(np.argmax(amp[s]))
        if amp[s, k] > 1.0 + 1e-9:
            zk = z[s, k]
            status[s] = STATUS_STEP_UNSTABLE
            messages[s] = (
                f"sample {s}: the step dt = {dt:g} s is outside the stability region of "
                f"{method!r}: the linearised model's eigenvalue {lam[s, k]:.4g} 1/s gives "
                f"lambda dt = {zk:.3g} (|lambda dt| = {abs(zk):.3g}; RK4 is stable only while "
                f"|R(lambda dt)| <= 1, up to {RK4_REAL_EXTENT:.3f} on the negative real axis and "
                f"{RK4_IMAG_EXTENT:.3f} on the imaginary axis) and amplifies it by "
                f"{amp[s, k]:.3g} per step: use dt <= "
                f"{_accurate_dt(lam[s, k], dt, n_steps, accuracy_tol):.3g} s (stable below "
                f"{_stable_dt(lam[s, k], dt):.3g} s, within `accuracy_tol` = {accuracy_tol:g} "
                "below the first), or method='generalized-alpha' for stiff elements")
        elif worst_err[s] > accuracy_tol:
            k = int(np.argmax(err[s]))
            zk = z[s, k]
            status[s] = STATUS_STEP_INACCURATE
            messages[s] = (
                f"sample {s}: the step dt = {dt:g} s is too coarse for {method!r}: the "
                f"linearised model's mode lambda = {lam[s, k]:.4g} 1/s (|lambda dt| = "
                f"{abs(zk):.3g}, {abs(lam[s, k].imag) / (2 * np.pi):.4g} Hz) is integrated "
                f"with an error of {worst_err[s]:.2g} of its amplitude over the run (allowed "
                f"`accuracy_tol` = {accuracy_tol:g}): use dt <= "
                f"{_accurate_dt(lam[s, k], dt, n_steps, accuracy_tol):.3g} s, or "
                "method='generalized-alpha' for stiff elements")
    return _Precheck(status, messages, omega, info)


def _stable_dt(lam: complex, dt: float) -> float:
    """The largest step that keeps ``lam * dt`` in RK4's stability region (bisection on the
    ray through ``lam``), times 0.9 for margin."""
    lo, hi = 0.0, dt
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if abs(_rk4_amplification(np.asarray(lam * mid))) <= 1.0:
            lo = mid
        else:
            hi = mid
    return 0.9 * lo


def _accurate_dt(lam: complex, dt: float, n_steps: int, tol: float) -> float:
    """The largest step (bisection, times 0.9) at which mode ``lam`` passes the accuracy
    check over the same duration ``n_steps dt``."""
    T = n_steps * dt
    lo, hi = 0.0, dt
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        n = max(1, round(T / mid))
        if _free_mode_error(np.asarray([lam * mid]), n, tol)[0] <= tol:
            lo = mid
        else:
            hi = mid
    return 0.9 * lo


def _model_extent(asm: Assembly) -> float:
    """Largest distance from the world origin of a joint's or force element's points
    (world coordinates, reference configuration) [m]: the model's size, with the ground's
    attachment points, which the bodies' centres alone miss."""
    extent = 0.0
    for item in (*asm.model.joints, *asm.model.forces):
        for name in ("point", "point_i", "point_j"):
            x = getattr(item, name, None)
            try:
                a = np.asarray(x, dtype=float)
            except (TypeError, ValueError):
                continue
            if a.shape == (3,) and np.all(np.isfinite(a)):
                extent = max(extent, float(np.linalg.norm(a)))
    return extent


def _response_scales(bm: BoundModel, st: State, t0: float, t_end: float, omega: np.ndarray,
                     dt: float) -> dict[str, np.ndarray]:
    """Per-sample scales of displacement [m], velocity [m/s] and angular velocity [rad/s]
    that a physical motion of the model stays within, from the model itself.

    ``D = L + U + |v0| T + |g| T^2 / 2``: the model's size ``L`` (largest distance of a
    body's centre from the world origin at the start), the drivers' largest value ``U``,
    and what the initial velocities and a free fall cover in the run's duration ``T``.
    ``V = |v0| + U' + |g| T + omega D`` and ``W = |w0| + pi omega``, with ``omega`` the
    fastest rate of the linearised model (``pi / dt``, the output grid's Nyquist rate, where
    it is not known).
    """
    S = bm.n_samples
    T = t_end - t0
    g = float(np.linalg.norm(bm.g))
    L = np.maximum(np.max(np.linalg.norm(st.r, axis=-1), axis=1, initial=0.0), _model_extent(bm.asm))
    v0 = np.max(np.linalg.norm(st.v, axis=-1), axis=1, initial=0.0)
    w0 = np.max(np.linalg.norm(st.w, axis=-1), axis=1, initial=0.0)
    U = np.zeros(S)
    dU = np.zeros(S)
    if bm.asm.driver_names:
        tt = np.linspace(t0, t_end, _N_DRIVE_POINTS)
        f, df, _ = bm.drive(tt)  # (n_t, S, n_drivers)
        U = np.max(np.abs(f), axis=(0, 2))
        dU = np.max(np.abs(df), axis=(0, 2))
    om = np.where(np.isfinite(omega), omega, np.pi / dt)
    D = np.maximum(L + U + v0 * T + 0.5 * g * T * T, 1e-6)
    # floors for a model without dynamics or rates: covering D, or one turn, in the run
    V = np.maximum(v0 + dU + g * T + om * D, D / T)
    W = np.maximum(w0 + np.pi * om, 2.0 * np.pi / T)
    return {"position": D, "velocity": V, "angular_velocity": W}


def _bound_check(data: dict[str, np.ndarray], st0: State, saved: list[int], pts: list, scales,
                 status: np.ndarray, messages: list[str], method: str, dt: float) -> None:
    """Flag (in place) the samples whose saved response is non-finite or beyond
    ``BOUND_FACTOR`` times the model's scales: status 1 with a message."""
    S = status.shape[0]
    worst = np.zeros(S)  # largest ratio response / bound over the channels checked
    what = [""] * S
    nonfinite = np.zeros(S, dtype=bool)

    def test(x: np.ndarray, ref: np.ndarray | None, bound: np.ndarray, label: str) -> None:
        # x: (S, n_t, ..., 3); the norm over the last axis, the max over the rest
        y = x if ref is None else x - ref
        with np.errstate(invalid="ignore"):
            mag = np.linalg.norm(y, axis=-1).reshape(S, -1)
        nonfinite[:] |= ~np.all(np.isfinite(mag), axis=1)
        peak = np.max(np.where(np.isfinite(mag), mag, 0.0), axis=1, initial=0.0)
        ratio = peak / bound
        for s in np.flatnonzero(ratio > worst):
            worst[s], what[s] = ratio[s], f"{label} reached {peak[s]:.3g} (bound {BOUND_FACTOR * bound[s]:.3g})"

    if saved:
        test(data["r"], st0.r[:, None, saved], scales["position"], "a body's displacement [m]")
        test(data["v"], None, scales["velocity"], "a body's velocity [m/s]")
        test(data["w"], None, scales["angular_velocity"], "a body's angular velocity [rad/s]")
    for name, _, _ in pts:
        pos = data[f"point_pos:{name}"]
        test(pos, pos[:, :1], scales["position"], f"point {name!r}'s displacement [m]")
        test(data[f"point_vel:{name}"], None, scales["velocity"], f"point {name!r}'s velocity [m/s]")
    bad = (status == STATUS_OK) & (nonfinite | (worst > BOUND_FACTOR))
    for s in np.flatnonzero(bad):
        status[s] = STATUS_DIVERGED
        cause = "the response is not finite" if nonfinite[s] else what[s]
        messages[s] = (
            f"sample {s} diverged with method {method!r}: {cause}, beyond {BOUND_FACTOR:g} times "
            f"the model's own scale: reduce `dt` (now {dt:g} s), use "
            "method='generalized-alpha' for stiff elements, or check the sample's parameters")
