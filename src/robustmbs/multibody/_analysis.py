"""Static equilibrium and linearisation about it, in independent (tangent) coordinates.

Independent coordinates ``z`` are increments along an orthonormal basis ``N`` (6 n_d x n_f,
per sample) of the null space of the constraint Jacobian at the equilibrium: a configuration
``q* (+) N z`` (translations added, body-frame rotation increments composed by the
exponential map), projected back onto the constraints. ``n_f = 6 n_d - rank(C)`` is the
number of degrees of freedom.

The linear model is obtained by central differences of the full nonlinear index-1
accelerations (Eq. 1, reactions included), so it contains every term that the nonlinear
model has to first order, geometric stiffness of loaded joints included:

    M z'' + C z' + K z = B0 u + B1 u' + B2 u''

with ``M = N^T M N``, ``u`` the driving-constraint values (e.g. the road under each wheel).
Outputs (accelerations of body points) are linearised the same way:
``y = Dz z + Dv z' + D0 u + D1 u' + D2 u''``.

Two implementations of the same differences: the compiled one (``kernel="numba"``, the
default, :mod:`robustmbs.multibody._kernel_linear`), each sample's columns in one compiled
call, and the numpy one (``kernel="numpy"``), one batched array evaluation per column, kept
as the oracle and used whenever the compiled kernel cannot run the model (Python-callable
force laws, joint friction: ``_kernel.unsupported_reason``). They agree to the round-off
of the evaluations divided by the step, about 1e-10 relative on the reference vehicle.
Measured there (one core, batches of 64 and 256, benchmarks/bench_linearisation.py): the
equilibrium and the linearisation of a sample take 30 ms by numpy, 1.8 ms compiled.

Two cheaper questions about the same linear model. ``linearize(velocity_only=True)``
computes the velocity columns alone (``C`` and the outputs' ``Dv``: the same passes as the
full job, 0.4 ms per vehicle sample compiled), e.g. for a model that differs in its dampers
only, at the same equilibrium and ``basis``. :func:`damping_derivatives` gives the
derivatives of ``C`` and ``Dv`` with respect to damping coefficients in closed form (the
dampers' rate Jacobians, no evaluation of Eq. 1: 0.05 ms per vehicle sample for the study's
two design groups), which the study's design slopes need.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from robustmbs._validation import check_count
from robustmbs.errors import InputError, ProblemCollector, SimulationError
from robustmbs.multibody._assembly import BoundModel, State
from robustmbs.multibody._rotations import quat_multiply, quat_to_matrix, rotvec_to_quat, skew

__all__ = [
    "DampingDerivative",
    "Equilibrium",
    "LinearModel",
    "damping_derivatives",
    "linearize",
    "static_equilibrium",
]

#: The implementations of the finite differences (module notes).
KERNELS = ("numba", "numpy")


def _increment(st: State, dx: np.ndarray) -> State:
    """State moved by tangent increments ``dx`` (S, nd, 6): world translation, body rotation."""
    p = quat_multiply(st.p, rotvec_to_quat(dx[..., 3:]))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    return State(st.r + dx[..., :3], p, st.v.copy(), st.w.copy())


def _null_basis(C: np.ndarray, n_dof: int) -> np.ndarray:
    """Orthonormal basis of the null space of C (S, nr, n): (S, n, n_dof)."""
    _, _, Vh = np.linalg.svd(C, full_matrices=True)
    return np.swapaxes(Vh[:, Vh.shape[1] - n_dof :, :], 1, 2)


def _mass_apply(bm: BoundModel, a: np.ndarray) -> np.ndarray:
    """M a for tangent accelerations a (S, nd, 6)."""
    out = np.empty_like(a)
    out[..., :3] = bm.m[..., None] * a[..., :3]
    out[..., 3:] = np.einsum("sbij,sbj->sbi", bm.J, a[..., 3:])
    return out


@dataclass(frozen=True)
class Equilibrium:
    """Static equilibrium of a batch: the state, residual generalized force, iterations."""

    state: State
    residual: np.ndarray  # (S,) max |N^T Q| [N or N m]
    iterations: int
    t: float
    #: which implementation ran: "numba", "numpy" or "numpy (fallback: <why>)"
    kernel: str = "numpy"


def _drive_at(bm: BoundModel, t: float):
    return tuple(x[0] for x in bm.drive(np.array([t])))


def _check_kernel(kernel: str, threads: int) -> int:
    if kernel not in KERNELS:
        raise InputError(f"`kernel` must be one of {KERNELS}, got {kernel!r}")
    return check_count("threads", threads)


def _choose(bm: BoundModel, kernel: str) -> tuple[bool, str]:
    """(compiled?, what to report) for the requested kernel."""
    if kernel == "numpy":
        return False, "numpy"
    # numba is imported at the first compiled call, as by simulate: not by the package
    from robustmbs.multibody._kernel import unsupported_reason

    reason = unsupported_reason(bm)
    return (True, "numba") if reason is None else (False, f"numpy (fallback: {reason})")


def _basis(bm: BoundModel, C: np.ndarray) -> np.ndarray:
    S, nd = bm.n_samples, bm.nd
    if bm.n_rows:
        return _null_basis(C, bm.asm.n_dof)
    return np.broadcast_to(np.eye(6 * nd), (S, 6 * nd, 6 * nd))


def _not_found(max_iter: int, res: np.ndarray) -> SimulationError:
    return SimulationError(
        f"static equilibrium not found in {max_iter} Newton iterations (residual "
        f"{np.max(res):.3g} relative to m g): the model may be unstable (a free degree of "
        "freedom without a spring) or the start too far from equilibrium"
    )


def static_equilibrium(
    bm: BoundModel, *, t: float = 0.0, initial: State | None = None, tol: float = 1e-8,
    max_iter: int = 50, kernel: str = "numba", threads: int = 1,
) -> Equilibrium:
    """Static equilibrium under gravity and preloads, with the drivers held at time ``t``.

    Newton's method on the generalized forces in independent coordinates, ``N^T M a(q) = 0``
    at zero velocity, with a finite-difference Jacobian (one projected evaluation per degree
    of freedom) and a projection onto the constraints after each update.

    Parameters
    ----------
    bm : BoundModel
        The bound model (``Assembly.bind``) for a batch of parameter sets.
    t : float
        Time at which the drivers' values are taken [s].
    initial : State, optional
        Starting state (default: the reference configuration); its velocities are ignored.
    tol : float
        Convergence tolerance on the generalized forces, relative to the weights ``m |g|``.
    max_iter : int
        Newton iterations at most.
    kernel : {"numba", "numpy"}
        The compiled evaluations (default; the numpy path is used instead, and reported,
        when the model has elements the kernel cannot run) or the numpy ones (the oracle).
    threads : int
        Threads over disjoint sample ranges for the compiled path (default 1: the studies
        parallelise over worker processes already).

    Returns
    -------
    Equilibrium
        ``kernel`` says which implementation ran.

    Notes
    -----
    Each sample iterates until its own residual ``max |N^T M a| / (max(m) max(1, |g|))``
    is below ``tol`` and is then left alone, so that its equilibrium does not depend on the
    other samples of its batch. Both implementations take the same steps; the compiled one
    differs by round-off (tests/multibody/test_linearize_fast.py).

    Examples
    --------
    >>> from robustmbs.models import quarter_car
    >>> qc = quarter_car()
    >>> bm = qc.model.assemble().bind(inputs={qc.input: 0.0})
    >>> eq = static_equilibrium(bm)
    >>> eq.kernel, bool(eq.residual.max() < 1e-6)
    ('numba', True)
    """
    threads = _check_kernel(kernel, threads)
    drive = _drive_at(bm, t)
    st = (bm.reference_state() if initial is None else initial).copy()
    st.v[:] = 0.0
    st.w[:] = 0.0
    # per sample, like the convergence test, so that the batch does not change a sample
    scale = np.max(bm.m, axis=1, initial=0.0) * max(1.0, float(np.linalg.norm(bm.g)))
    compiled, used = _choose(bm, kernel)
    if compiled:
        eq = _equilibrium_numba(bm, st, drive, scale, t, tol, max_iter, threads)
        if eq is not None:
            return eq
        used = "numpy (fallback: a compiled evaluation failed in some sample)"
    return _equilibrium_numpy(bm, st, drive, scale, t, tol, max_iter, used)


def _equilibrium_numba(bm: BoundModel, st: State, drive, scale: np.ndarray, t: float,
                       tol: float, max_iter: int, threads: int) -> Equilibrium | None:
    """The compiled Newton iterations (``_kernel_linear``); None if an evaluation failed."""
    from robustmbs.multibody import _kernel_linear

    it_ = _kernel_linear.EquilibriumIteration(bm, st.r, st.p, drive, scale, threads=threads)
    res = np.full(bm.n_samples, np.inf)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (the count is reported after the loop)
        if not it_.ok:
            return None
        res = it_.step(_basis(bm, it_.C), tol)
        if not it_.ok:
            return None
        if np.max(res) < tol:
            break
    else:
        raise _not_found(max_iter, res)
    out = State(it_.r, it_.p, np.zeros_like(st.v), np.zeros_like(st.w))
    return Equilibrium(state=out, residual=res * scale, iterations=it, t=t, kernel="numba")


def _equilibrium_numpy(bm: BoundModel, st: State, drive, scale: np.ndarray, t: float,
                       tol: float, max_iter: int, used: str) -> Equilibrium:
    """The numpy Newton iterations: one batched evaluation per Jacobian column."""
    kin = bm.kinematics(*drive)
    st, _, _ = bm.project(st, kin, drive, velocities=False)
    S, nd = bm.n_samples, bm.nd
    n_dof = bm.asm.n_dof

    def gen_force(s: State, N: np.ndarray) -> np.ndarray:
        a, dw, _ = bm.accelerations(t, s, kin, drive)
        Ma = _mass_apply(bm, np.concatenate([a, dw], -1)).reshape(S, 6 * nd)
        return np.einsum("snf,sn->sf", N, Ma)

    it = 0
    res = np.full(S, np.inf)
    for it in range(1, max_iter + 1):  # noqa: B007 (the count is reported after the loop)
        r, R, v, W = bm._full(st, kin)
        _, C, _, _ = bm.constraint_terms(drive, r, R, v, W, kin)
        N = _basis(bm, C)
        g0 = gen_force(st, N)
        res = np.max(np.abs(g0), axis=-1) / scale
        if np.max(res) < tol:
            break
        eps = 1e-6
        Jm = np.empty((S, n_dof, n_dof))
        for k in range(n_dof):  # one batched evaluation per degree of freedom
            dx = (N[:, :, k] * eps).reshape(S, nd, 6)
            sk, _, _ = bm.project(_increment(st, dx), kin, drive, velocities=False)
            Jm[:, :, k] = (gen_force(sk, N) - g0) / eps
        dz = -np.linalg.solve(Jm, g0[..., None])[..., 0]
        # limit the step to 0.5 m / 0.5 rad so a poor start cannot throw the model away
        dx = np.einsum("snf,sf->sn", N, dz).reshape(S, nd, 6)
        big = np.max(np.abs(dx), axis=(1, 2))
        dx *= np.minimum(1.0, 0.5 / np.maximum(big, 1e-300))[:, None, None]
        new, _, _ = bm.project(_increment(st, dx), kin, drive, velocities=False)
        # converged samples keep their state: a sample's equilibrium must not depend on the
        # other samples of its batch
        on = (res >= tol)[:, None, None]
        st = State(np.where(on, new.r, st.r), np.where(on, new.p, st.p), st.v, st.w)
    else:
        raise _not_found(max_iter, res)
    return Equilibrium(state=st, residual=res * scale, iterations=it, t=t, kernel=used)


@dataclass(frozen=True)
class LinearModel:
    """Linearised equations ``M z'' + C z' + K z = B0 u + B1 u' + B2 u''`` of a batch.

    Attributes
    ----------
    M, C, K : ndarray, shape (S, n_f, n_f)
        Mass, damping and stiffness matrices in independent coordinates.
    B : ndarray, shape (S, 3, n_f, n_u)
        Input matrices for the driver values u and their first and second derivatives.
        (``K``, ``B`` and the outputs' ``Dz`` and ``D`` are NaN from
        ``linearize(velocity_only=True)``.)
    basis : ndarray, shape (S, 6 n_d, n_f)
        Tangent basis N: body increments ``dx = N z``.
    outputs : dict
        ``name -> (Dz (S, 3, n_f), Dv (S, 3, n_f), D (S, 3, 3, n_u))``, with
        ``D[s, order, component, u]`` (order 0, 1, 2 for u, u', u''): the world
        acceleration of a point, for z, z' and u, u', u''.
    input_names : tuple of str
        The driving constraints, in the order of u.
    equilibrium : Equilibrium
    kernel : str
        Which implementation computed the differences: "numba", "numpy" or
        "numpy (fallback: <why>)".
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    B: np.ndarray
    basis: np.ndarray
    outputs: dict
    input_names: tuple[str, ...]
    equilibrium: Equilibrium
    kernel: str = "numpy"

    @property
    def n_dof(self) -> int:
        return self.M.shape[-1]

    def state_matrix(self) -> np.ndarray:
        """First-order state matrix A (S, 2 n_f, 2 n_f) for x = (z, z')."""
        S, n = self.M.shape[0], self.n_dof
        Minv = np.linalg.inv(self.M)
        A = np.zeros((S, 2 * n, 2 * n))
        A[:, :n, n:] = np.eye(n)
        A[:, n:, :n] = -Minv @ self.K
        A[:, n:, n:] = -Minv @ self.C
        return A

    def modes(self) -> dict[str, np.ndarray]:
        """Natural frequencies [Hz], damping ratios and mode shapes (body increments), sorted
        by frequency; one row per sample.

        Returns
        -------
        dict with ``frequency`` (S, n_f), ``damping_ratio`` (S, n_f) and ``shape``
        (S, 6 n_d, n_f) complex.

        Notes
        -----
        An under-damped mode is a conjugate pair ``lambda = -zeta w +- i w sqrt(1 - zeta^2)``:
        ``w = |lambda|``, ``zeta = -Re(lambda) / |lambda|``. An over-damped mode is a pair of
        real eigenvalues ``l1, l2 < 0`` with ``l1 l2 = w^2`` and ``l1 + l2 = -2 zeta w``
        (``zeta > 1``); the two real eigenvalues of one mode are paired by the likeness of
        their displacement shapes, and the slower one's shape is reported. A mode without
        stiffness has ``w = 0`` (``zeta`` is then 0 undamped, inf damped).
        """
        A = self.state_matrix()
        lam, V = np.linalg.eig(A)
        S, n = self.M.shape[0], self.n_dof
        freq = np.empty((S, n))
        zeta = np.empty((S, n))
        shapes = np.empty((S, self.basis.shape[1], n), dtype=complex)
        for s in range(S):  # post-processing per sample, not a hot loop
            ls, Vs = lam[s], V[s, :n]
            real = np.abs(ls.imag) <= 1e-9 * np.maximum(1.0, np.abs(ls))
            w, z, sel = [], [], []
            for k in np.flatnonzero(~real & (ls.imag > 0)):
                w.append(abs(ls[k]))
                z.append(-ls[k].real / abs(ls[k]))
                sel.append(k)
            left = list(np.flatnonzero(real))
            while left:
                k = left.pop(0)
                if not left:  # cannot happen for a real matrix; report it alone
                    w.append(abs(ls[k].real)), z.append(1.0), sel.append(k)
                    break
                u = Vs[:, k].real
                like = [abs(u @ Vs[:, j].real) / max(np.linalg.norm(u) * np.linalg.norm(Vs[:, j].real),
                                                     1e-300) for j in left]
                j = left.pop(int(np.argmax(like)))
                l1, l2 = ls[k].real, ls[j].real
                wn = np.sqrt(max(l1 * l2, 0.0))
                w.append(wn)
                z.append(-(l1 + l2) / (2 * wn) if wn > 0 else (0.0 if l1 == l2 == 0 else np.inf))
                sel.append(k if abs(l1) <= abs(l2) else j)
            o = np.argsort(w, kind="stable")
            freq[s] = np.asarray(w)[o] / (2 * np.pi)
            zeta[s] = np.asarray(z)[o]
            shapes[s] = self.basis[s] @ Vs[:, np.asarray(sel)[o]]
        return {"frequency": freq, "damping_ratio": zeta, "shape": shapes}


def linearize(
    bm: BoundModel,
    *,
    equilibrium: Equilibrium | None = None,
    points: dict | None = None,
    t: float = 0.0,
    eps: float = 1e-6,
    basis: np.ndarray | None = None,
    velocity_only: bool = False,
    kernel: str = "numba",
    threads: int = 1,
) -> LinearModel:
    """Linearise the model about a static equilibrium (computed when not given).

    Parameters
    ----------
    bm : BoundModel
    equilibrium : Equilibrium, optional
    points : dict, optional
        ``{name: (body, point or None)}``: outputs, the world acceleration of body points
        (``None``: the body's centre of mass).
    t : float
        Time of the equilibrium when it is computed here [s].
    eps : float
        Central-difference step (tangent coordinates [m, rad] and their rates [m/s,
        rad/s], inputs [m]).
    basis : ndarray, shape (S, 6 n_d, n_f), optional
        Tangent basis N at the equilibrium, e.g. the ``basis`` of another linearisation
        about the same equilibrium, so that both are in the same coordinates (default: the
        SVD of the constraint Jacobian there). It must be orthonormal and in the null
        space of the constraint Jacobian.
    velocity_only : bool
        Only the velocity columns: ``C`` and the outputs' ``Dv``, ``2 n_f + 1`` evaluations
        per sample and no projection instead of about ``4 n_f + 6 n_u`` evaluations and
        ``2 n_f`` projections, with the values the full linearisation gives; ``K``, ``B``
        and the outputs' ``Dz`` and ``D`` are NaN. For models that differ in their
        velocity-dependent forces alone (dampers), which share the equilibrium.
    kernel : {"numba", "numpy"}
        The compiled differences (default; the numpy path is used instead, and reported in
        ``LinearModel.kernel``, when the model has elements the kernel cannot run) or the
        numpy ones (the oracle). Also used for the equilibrium when it is computed here.
    threads : int
        Threads over disjoint sample ranges for the compiled path (default 1: the studies
        parallelise over worker processes already).

    Returns
    -------
    LinearModel

    Notes
    -----
    Per sample, ``2 n_f`` projected position perturbations, ``2 n_f`` velocity perturbations
    and ``6 n_u`` perturbations of the driver values and rates, each one evaluation of the
    accelerations (module notes). The mass matrix is ``N^T M N`` exactly.

    The velocity columns are exact for any ``eps`` where the forces are linear in the
    velocities (the dampers the compiled kernel supports): the accelerations are then a
    quadratic polynomial of the velocities at fixed positions (gyroscopic and centripetal
    terms), whose central difference is its linear term. A larger step, e.g. 1 m/s with
    ``velocity_only``, keeps the damping forces far above the round-off of the static
    forces, which the differences divide by ``2 eps``.

    Examples
    --------
    >>> from robustmbs.models import quarter_car
    >>> qc = quarter_car()
    >>> bm = qc.model.assemble().bind(inputs={qc.input: 0.0})
    >>> lin = linearize(bm, points={"s": ("sprung", None)})
    >>> lin.kernel, lin.M.shape, lin.B.shape
    ('numba', (1, 2, 2), (1, 3, 2, 1))

    The damping matrix of the same model with its damper doubled, in the same coordinates:

    >>> p = bm.params.copy()
    >>> p.spring["damping"] *= 2.0
    >>> bm2 = qc.model.assemble().bind(p, inputs={qc.input: 0.0})
    >>> lin2 = linearize(bm2, equilibrium=lin.equilibrium, basis=lin.basis,
    ...                  velocity_only=True, eps=1.0)
    >>> bool(np.allclose(lin2.C, 2 * lin.C, rtol=1e-9)), bool(np.isnan(lin2.K).all())
    (True, True)
    """
    threads = _check_kernel(kernel, threads)
    if equilibrium is None:
        equilibrium = static_equilibrium(bm, t=t, kernel=kernel, threads=threads)
    asm = bm.asm
    t = equilibrium.t
    st0 = equilibrium.state
    drive0 = _drive_at(bm, t)
    kin0 = bm.kinematics(*drive0)
    r, R, v, W = bm._full(st0, kin0)
    _, C, _, _ = bm.constraint_terms(drive0, r, R, v, W, kin0)
    N = _basis(bm, C).copy() if basis is None else _check_basis(bm, C, basis)
    pts = _output_points(bm, points)
    compiled, used = _choose(bm, kernel)
    cols = None
    if compiled:
        from robustmbs.multibody import _kernel_linear

        cols = _kernel_linear.linear_columns(bm, st0, N, drive0, eps, pts, threads=threads,
                                             velocity_only=velocity_only)
        if cols is None:
            used = "numpy (fallback: a compiled evaluation failed in some sample)"
    if cols is None:
        cols = _columns_numpy(bm, st0, N, drive0, kin0, eps, pts, t, velocity_only)
    Kh, Ch, B, Dz, Dv, Du = cols
    # mass matrix in independent coordinates; K and C scaled by it (symmetric for a
    # conservative, non-gyroscopic model)
    Mz = _tangent_mass(bm, N)
    Bm = np.einsum("sfg,sogu->sofu", Mz, B)
    outputs = {name: (Dz[o], Dv[o], Du[o]) for o, (name, _, _) in enumerate(pts)}
    return LinearModel(
        M=Mz, C=Mz @ Ch, K=Mz @ Kh, B=Bm, basis=N, outputs=outputs,
        input_names=tuple(asm.driver_names), equilibrium=equilibrium, kernel=used,
    )


def _output_points(bm: BoundModel, points: Mapping | None) -> list:
    """``[(name, body index (1,), local point (S, 1, 3))]`` of ``{name: (body, point or
    None)}`` (None: the centre of mass)."""
    asm, S = bm.asm, bm.n_samples
    pts = []
    for name, (bname, P) in (points or {}).items():
        k = asm.body_index(bname)
        if P is None:
            s_loc = np.zeros((S, 1, 3))
        else:
            s_loc = asm._local_point(bm.params, np.array([k]), np.broadcast_to(np.asarray(P, float), (S, 1, 3)))
        pts.append((name, np.array([k]), s_loc))
    return pts


def _tangent_mass(bm: BoundModel, N: np.ndarray) -> np.ndarray:
    """``N^T M N`` (S, n_f, n_f), M block diagonal: m I and J per dynamic body."""
    S, n6, nf = N.shape
    Nb = N.reshape(S, bm.nd, 6, nf)
    MN = np.empty_like(Nb)
    MN[:, :, :3] = bm.m[:, :, None, None] * Nb[:, :, :3]
    MN[:, :, 3:] = bm.J @ Nb[:, :, 3:]
    return np.swapaxes(N, 1, 2) @ MN.reshape(S, n6, nf)


def _check_basis(bm: BoundModel, C: np.ndarray, basis) -> np.ndarray:
    """The given tangent basis as a fresh float array, checked: shape, orthonormal columns,
    null space of the constraint Jacobian C (S, n_rows, 6 n_d)."""
    S, n6, nf = bm.n_samples, 6 * bm.nd, bm.asm.n_dof
    N = np.array(basis, dtype=float)
    if N.shape != (S, n6, nf):
        raise InputError(f"`basis` must have shape {(S, n6, nf)} (samples, 6 n_d, n_f), got "
                         f"shape {N.shape}")
    if not np.all(np.isfinite(N)):
        raise InputError("`basis` must be finite, got NaN or infinite entries")
    # 1e-8: an SVD basis is orthonormal and annihilates C to ~1e-15; a basis of another
    # equilibrium or model is off by far more than that
    off = float(np.max(np.abs(np.swapaxes(N, 1, 2) @ N - np.eye(nf)), initial=0.0))
    if off > 1e-8:
        raise InputError(f"`basis` must have orthonormal columns, got |N^T N - I| = {off:.3g}")
    if C.shape[1]:
        scale = max(float(np.max(np.abs(C))), 1e-300)
        leak = float(np.max(np.abs(C @ N))) / scale
        if leak > 1e-8:
            raise InputError("`basis` must span the null space of the constraint Jacobian at "
                             f"the equilibrium, got |C N| / |C| = {leak:.3g} (a basis of "
                             "another equilibrium?)")
    return N


def _columns_numpy(bm: BoundModel, st0: State, N: np.ndarray, drive0, kin0, eps: float,
                   pts: list, t: float, velocity_only: bool = False) -> tuple[np.ndarray, ...]:
    """The central differences of :func:`linearize` by batched numpy evaluations (the
    oracle): ``Kh, Ch, B, Dz, Dv, Du`` as ``_kernel_linear.linear_columns`` returns them
    (with ``velocity_only``, Ch and Dv alone, the others NaN)."""
    S, nd = bm.n_samples, bm.nd
    n_dof = N.shape[-1]

    def evaluate(st: State, drive):
        # the massless bodies' motion depends on the drivers alone: solve it once for the
        # position and velocity columns (about half the cost of an evaluation otherwise)
        kin = kin0 if drive is drive0 else bm.kinematics(*drive)
        a, dw, _ = bm.accelerations(t, st, kin, drive)
        acc = np.concatenate([a, dw], -1).reshape(S, 6 * nd)
        zdd = np.einsum("snf,sn->sf", N, acc)
        ys = [bm.point_kinematics(st, kin, (a, dw), b, s)[2][:, 0] for _, b, s in pts]
        return zdd, ys

    nu = len(bm.motions)
    skip = np.full if velocity_only else (lambda shape, _: np.zeros(shape))
    Kh = skip((S, n_dof, n_dof), np.nan)
    Ch = np.empty((S, n_dof, n_dof))
    B = skip((S, 3, n_dof, nu), np.nan)
    ny = len(pts)
    Dz = skip((ny, S, 3, n_dof), np.nan)
    Dv = np.zeros((ny, S, 3, n_dof))
    Du = skip((ny, S, 3, 3, nu), np.nan)
    for k in range(n_dof):  # finite differences: one batched evaluation pair per column
        if not velocity_only:
            dx = (N[:, :, k] * eps).reshape(S, nd, 6)
            sp, _, _ = bm.project(_increment(st0, dx), kin0, drive0, velocities=False)
            sm, _, _ = bm.project(_increment(st0, -dx), kin0, drive0, velocities=False)
            zp, yp = evaluate(sp, drive0)
            zm, ym = evaluate(sm, drive0)
            Kh[:, :, k] = -(zp - zm) / (2 * eps)
            for o in range(ny):
                Dz[o, :, :, k] = (yp[o] - ym[o]) / (2 * eps)
        vel = (N[:, :, k] * eps).reshape(S, nd, 6)
        sp = st0.copy()
        sp.v, sp.w = st0.v + vel[..., :3], st0.w + vel[..., 3:]
        sm = st0.copy()
        sm.v, sm.w = st0.v - vel[..., :3], st0.w - vel[..., 3:]
        zp, yp = evaluate(sp, drive0)
        zm, ym = evaluate(sm, drive0)
        Ch[:, :, k] = -(zp - zm) / (2 * eps)
        for o in range(ny):
            Dv[o, :, :, k] = (yp[o] - ym[o]) / (2 * eps)
    for order in range(0 if velocity_only else 3):
        for k in range(nu):
            dp = [x.copy() for x in drive0]
            dm = [x.copy() for x in drive0]
            dp[order][:, k] += eps
            dm[order][:, k] -= eps
            zp, yp = evaluate(st0, tuple(dp))
            zm, ym = evaluate(st0, tuple(dm))
            B[:, order, :, k] = (zp - zm) / (2 * eps)
            for o in range(ny):
                Du[o, :, order, :, k] = (yp[o] - ym[o]) / (2 * eps)
    return Kh, Ch, B, Dz, Dv, Du


# -- derivatives with respect to damping coefficients ----------------------------------------
@dataclass(frozen=True)
class DampingDerivative:
    """Derivatives of a linearisation with respect to one damping coefficient ``c`` that a
    group of force-element components share (:func:`damping_derivatives`).

    Attributes
    ----------
    C : ndarray, shape (S, n_f, n_f)
        ``dC/dc``, symmetric positive semi-definite, of rank at most the group's size
        [damping matrix units per N s/m].
    outputs : dict
        ``name -> dDv/dc`` (S, 3, n_f): the derivative of each output's velocity matrix.
    rates : ndarray, shape (S, n_m, n_f)
        Deflection rate of each member along its damped direction per unit tangent
        velocity [m/s per unit of z'], in the order of ``members``: ``C = rates^T rates``.
    members : tuple of (str, int or None)
        The group's (element name, component).
    """

    C: np.ndarray
    outputs: dict
    rates: np.ndarray
    members: tuple[tuple[str, int | None], ...]


#: Element kinds whose damping is a coefficient per component (and the components).
_DAMPED = {"spring": (None,), "cartesian": (0, 1, 2)}


def _damping_members(bm: BoundModel, groups) -> dict[str, list[tuple[str, int, int | None]]]:
    """``{group: [(kind, index, component)]}``, every problem of ``groups`` raised at once."""
    if not isinstance(groups, Mapping):
        raise InputError("`groups` must be a mapping {name: [(element, component), ...]}, got "
                         f"{type(groups).__name__}")
    pc = ProblemCollector()
    out = {}
    for g, members in groups.items():
        arg = f"`groups[{g!r}]`"
        if isinstance(members, (str, bytes)) or not isinstance(members, Sequence) or not members:
            pc.add(f"{arg} must be a non-empty sequence of (element name, component), got "
                   f"{members!r}")
            continue
        rows = []
        for mem in members:
            if not (isinstance(mem, tuple) and len(mem) == 2 and isinstance(mem[0], str)):
                pc.add(f"{arg}: each member must be a tuple (element name, component), got {mem!r}")
                continue
            name, comp = mem
            try:
                kind, k = bm.asm.element_index(name)
            except InputError as e:
                pc.add(f"{arg}: {e}")
                continue
            if kind not in _DAMPED:
                pc.add(f"{arg}: element {name!r} is of kind {kind!r}; damping derivatives are "
                       "given for spring-dampers (component None) and Cartesian spring-dampers "
                       "(component 0, 1 or 2)")
            elif not (comp is None if kind == "spring" else (
                    isinstance(comp, (int, np.integer)) and not isinstance(comp, bool)
                    and comp in _DAMPED[kind])):
                pc.add(f"{arg}: component of {kind} element {name!r} must be one of "
                       f"{_DAMPED[kind]}, got {comp!r}")
            elif kind == "spring" and any(j == k for j, _ in bm.sp_laws):
                pc.add(f"{arg}: spring-damper {name!r} has a nonlinear law: its force is not "
                       "linear in a damping coefficient")
            elif (kind, k, comp) in rows:
                pc.add(f"{arg}: member {mem!r} is listed twice")
            else:
                rows.append((kind, k, comp))
        out[g] = rows
    pc.raise_if_any()
    return out


def damping_derivatives(
    bm: BoundModel,
    lin: LinearModel,
    groups: Mapping[str, Sequence[tuple[str, int | None]]],
    *,
    points: Mapping[str, tuple[str, Sequence[float] | None]] | None = None,
) -> dict[str, DampingDerivative]:
    """Derivatives of the damping matrix and of the outputs' velocity matrices of a
    linearisation with respect to damping coefficients, in closed form.

    Parameters
    ----------
    bm : BoundModel
        The bound model that was linearised (its geometry; the damping values do not
        matter: the derivatives do not depend on them).
    lin : LinearModel
        Its linearisation (:func:`linearize`): the equilibrium, the tangent basis and ``M``.
    groups : mapping
        ``{name: [(element, component), ...]}``: each group is one coefficient ``c`` set on
        all its members, a member being a spring-damper (component None) or one axis of a
        Cartesian spring-damper's frame (component 0, 1 or 2).
    points : dict, optional
        The outputs, as given to :func:`linearize` (``{name: (body, point or None)}``).

    Returns
    -------
    dict
        ``name -> DampingDerivative``, per unit of the group's coefficient [N s/m].

    Notes
    -----
    A member's damping force is ``c`` times its deflection rate ``rho = g^T x'`` along
    its direction (the spring's unit vector, the frame's axis), ``g^T = e^T (J_j - J_i)``
    with ``J_i`` the velocity Jacobian of its point on body i; it does work ``-c rho^2``,
    so its generalized force is ``-c g g^T x'``. In tangent coordinates ``x' = N z'`` and,
    as the multipliers drop out of ``N^T`` (``C N = 0``) and nothing else depends on ``c``,

        dC/dc = sum over members of (N^T g)(g^T N) = rates^T rates.

    The change of the accelerations lies in the tangent space (the constraint terms do not
    depend on ``c``), ``dx'' = -N M^-1 dC z'``, so an output point's
    ``dDv/dc = -(J_P N) M^-1 dC/dc``, ``J_P N`` its acceleration per unit tangent
    acceleration (zero on a massless body, whose motion the drivers impose). Exact: no
    differences; the same as differencing two linearisations in ``c``, to their round-off
    (tests/multibody/test_linearize_fast.py). Cost: batched array operations, no loop over
    samples: 0.05 ms per sample of the reference vehicle for the study's two groups (20
    dampers) and 2 points, where one ``linearize(velocity_only=True)`` takes 0.4 ms
    compiled (benchmarks/bench_linearisation.py).

    Only ``C`` and the outputs' ``Dv`` are returned. A member with a point on a driven
    massless body (a tyre on its road follower) also changes the input matrix of ``u'``
    (``B[:, 1]``) and the outputs' ``u'`` feed-through, which are not derived here: an affine
    model in such a coefficient needs those from two linearisations. (The study's d3 and d5
    join dynamic bodies only.)

    Examples
    --------
    >>> from robustmbs.models import quarter_car
    >>> qc = quarter_car()
    >>> bm = qc.model.assemble().bind(inputs={qc.input: 0.0})
    >>> lin = linearize(bm, points={"s": ("sprung", None)})
    >>> der = damping_derivatives(bm, lin, {"cs": [("suspension", None)], "ct": [("tyre", None)]},
    ...                           points={"s": ("sprung", None)})
    >>> der["cs"].C.shape, der["cs"].outputs["s"].shape
    ((1, 2, 2), (1, 3, 2))

    Its dampers are all the damping of the quarter car, which is linear in them:

    >>> cs, ct = bm.params.spring["damping"][0]
    >>> bool(np.allclose(cs * der["cs"].C + ct * der["ct"].C, lin.C, rtol=1e-8))
    True
    """
    S, nd, nb = bm.n_samples, bm.nd, bm.nb
    N = lin.basis
    if N.ndim != 3 or N.shape[:2] != (S, 6 * nd):
        raise InputError(f"`lin` must be a linearisation of `bm` (basis of shape (S, 6 n_d, n_f) "
                         f"= ({S}, {6 * nd}, n_f)), got a basis of shape {N.shape}")
    members = _damping_members(bm, groups)
    pts = _output_points(bm, points)
    nf = N.shape[-1]
    st = lin.equilibrium.state
    tables = {"spring": (bm.sp_i, bm.sp_si, bm.sp_j, bm.sp_sj),
              "cartesian": (bm.ca_i, bm.ca_si, bm.ca_j, bm.ca_sj)}
    massless = any(nd <= b < nb for rows in members.values() for kind, k, _ in rows
                   for b in (tables[kind][0][k], tables[kind][2][k],
                             bm.ca_f[k] if kind == "cartesian" else nb))
    # positions and rotations, ground last; the massless bodies' only where a member needs
    # them (their motion is a Newton solve of its own)
    r = np.zeros((S, nb + 1, 3))
    R = np.broadcast_to(np.eye(3), (S, nb + 1, 3, 3)).copy()
    r[:, :nd] = st.r
    R[:, :nd] = quat_to_matrix(st.p / np.linalg.norm(st.p, axis=-1, keepdims=True))
    if massless:
        kin = bm.kinematics(*_drive_at(bm, lin.equilibrium.t))
        r[:, nd:nb], R[:, nd:nb] = kin.r, kin.R
    else:
        r[:, nd:nb], R[:, nd:nb] = np.nan, np.nan
    Nb = N.reshape(S, nd, 6, nf)

    def point(b: np.ndarray, s_loc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World position (S, n, 3) and tangent velocity Jacobian (S, n, 3, n_f) of the
        points s_loc (S, n, 3) of bodies b (n,): v_P = v_b + (R_b w_b) x s_w."""
        sw = np.einsum("snij,snj->sni", R[:, b], s_loc)
        J = np.zeros((S, len(b), 3, nf))
        dyn = b < nd
        if np.any(dyn):
            bd = b[dyn]
            J[:, dyn] = Nb[:, bd, :3] - skew(sw[:, dyn]) @ (R[:, bd] @ Nb[:, bd, 3:])
        return r[:, b] + sw, J

    # (M^-1 (J_P N)^T) for every output at once (M is symmetric): one solve for all groups
    if pts:
        JP = np.concatenate([point(b, s_loc)[1][:, 0] for _, b, s_loc in pts], axis=1)
        X = np.swapaxes(np.linalg.solve(lin.M, np.swapaxes(JP, 1, 2)), 1, 2)
    out = {}
    for g, rows in members.items():
        G = np.empty((S, len(rows), nf))
        for kind in _DAMPED:
            sel = [m for m, (kd, _, _) in enumerate(rows) if kd == kind]
            if not sel:
                continue
            k = np.array([rows[m][1] for m in sel])
            bi, si, bj, sj = tables[kind]
            Pi, Ji = point(bi[k], si[:, k])
            Pj, Jj = point(bj[k], sj[:, k])
            if kind == "spring":
                d = Pj - Pi
                e = d / np.maximum(np.linalg.norm(d, axis=-1), 1e-300)[..., None]
            else:  # the frame's axis: column `component` of its rotation
                axes = np.eye(3)[[rows[m][2] for m in sel]]
                e = np.einsum("snij,nj->sni", R[:, bm.ca_f[k]], axes)
            G[:, sel] = np.einsum("sni,snif->snf", e, Jj - Ji)
        dC = np.swapaxes(G, 1, 2) @ G
        dDv = -X @ dC if pts else None
        outs = {name: dDv[:, 3 * o : 3 * o + 3] for o, (name, _, _) in enumerate(pts)}
        out[g] = DampingDerivative(C=dC, outputs=outs, rates=G,
                                   members=tuple(tuple(m) for m in groups[g]))
    return out
