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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robustmbs._validation import check_count
from robustmbs.errors import InputError, SimulationError
from robustmbs.multibody._assembly import BoundModel, State
from robustmbs.multibody._rotations import quat_multiply, rotvec_to_quat

__all__ = ["Equilibrium", "LinearModel", "linearize", "static_equilibrium"]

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
        Central-difference step (tangent coordinates [m, rad], inputs [m]).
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

    Examples
    --------
    >>> from robustmbs.models import quarter_car
    >>> qc = quarter_car()
    >>> bm = qc.model.assemble().bind(inputs={qc.input: 0.0})
    >>> lin = linearize(bm, points={"s": ("sprung", None)})
    >>> lin.kernel, lin.M.shape, lin.B.shape
    ('numba', (1, 2, 2), (1, 3, 2, 1))
    """
    threads = _check_kernel(kernel, threads)
    if equilibrium is None:
        equilibrium = static_equilibrium(bm, t=t, kernel=kernel, threads=threads)
    asm = bm.asm
    t = equilibrium.t
    st0 = equilibrium.state
    S = bm.n_samples
    drive0 = _drive_at(bm, t)
    kin0 = bm.kinematics(*drive0)
    r, R, v, W = bm._full(st0, kin0)
    _, C, _, _ = bm.constraint_terms(drive0, r, R, v, W, kin0)
    N = _basis(bm, C).copy()
    pts = []
    for name, (bname, P) in (points or {}).items():
        k = asm.body_index(bname)
        if P is None:
            s_loc = np.zeros((S, 1, 3))
        else:
            s_loc = asm._local_point(bm.params, np.array([k]), np.broadcast_to(np.asarray(P, float), (S, 1, 3)))
        pts.append((name, np.array([k]), s_loc))
    compiled, used = _choose(bm, kernel)
    cols = None
    if compiled:
        from robustmbs.multibody import _kernel_linear

        cols = _kernel_linear.linear_columns(bm, st0, N, drive0, eps, pts, threads=threads)
        if cols is None:
            used = "numpy (fallback: a compiled evaluation failed in some sample)"
    if cols is None:
        cols = _columns_numpy(bm, st0, N, drive0, kin0, eps, pts, t)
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


def _tangent_mass(bm: BoundModel, N: np.ndarray) -> np.ndarray:
    """``N^T M N`` (S, n_f, n_f), M block diagonal: m I and J per dynamic body."""
    S, n6, nf = N.shape
    Nb = N.reshape(S, bm.nd, 6, nf)
    MN = np.empty_like(Nb)
    MN[:, :, :3] = bm.m[:, :, None, None] * Nb[:, :, :3]
    MN[:, :, 3:] = bm.J @ Nb[:, :, 3:]
    return np.swapaxes(N, 1, 2) @ MN.reshape(S, n6, nf)


def _columns_numpy(bm: BoundModel, st0: State, N: np.ndarray, drive0, kin0, eps: float,
                   pts: list, t: float) -> tuple[np.ndarray, ...]:
    """The central differences of :func:`linearize` by batched numpy evaluations (the
    oracle): ``Kh, Ch, B, Dz, Dv, Du`` as ``_kernel_linear.linear_columns`` returns them."""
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
    Kh = np.empty((S, n_dof, n_dof))
    Ch = np.empty((S, n_dof, n_dof))
    B = np.zeros((S, 3, n_dof, nu))
    ny = len(pts)
    Dz = np.zeros((ny, S, 3, n_dof))
    Dv = np.zeros((ny, S, 3, n_dof))
    Du = np.zeros((ny, S, 3, 3, nu))
    for k in range(n_dof):  # finite differences: one batched evaluation pair per column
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
    for order in range(3):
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
