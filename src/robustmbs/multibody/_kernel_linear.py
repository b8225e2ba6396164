"""Compiled finite differences for :func:`~robustmbs.multibody.linearize` and
:func:`~robustmbs.multibody.static_equilibrium`: the Python side (packing, threads).

Both analyses are finite differences of the nonlinear accelerations of Eq. (1): linearize
takes ``4 n_f + 6 n_u`` evaluations and ``2 n_f`` position projections per sample (160 and
68 on the reference vehicle), static_equilibrium ``n_f`` projected evaluations per Newton
iteration. The numpy path makes each a batched array evaluation, about 100 us per sample
on the reference vehicle (interpreter and temporary arrays): 30 ms per sample for the two
analyses. Here each sample runs every column of its differences in one compiled call of
``_kernel._fd_batch``, built on the functions of the RK4 kernel (``_accelerations``,
``_kinematics``, the constraint rows; see there why the loops live in ``_kernel.py``),
about 4 us per evaluation: 1.8 ms per sample (benchmarks/bench_linearisation.py). This
module packs the arrays, allocates the work arrays and shares the samples among threads.

The arithmetic is that of the numpy path, column by column: the same tangent increments
(translations added, body-frame rotations by the exponential map), the same projection
(tolerance 1e-10, 10 Newton steps at most), the same differences of step ``eps``; the
tangent basis ``N`` is the numpy path's own (the SVD is done by numpy on the whole batch).
The two paths differ by the round-off of the evaluations, which the differences divide by
``eps``: about 1e-10 relative on the vehicle's matrices (tests/multibody/
test_linearize_fast.py). One saving the numpy path does not make: the velocity and
driver-rate columns, at the equilibrium positions, reuse one factorisation of
``C M^-1 C^T`` (a function of the positions alone), which leaves their values unchanged.
The velocity columns alone (``linearize(velocity_only=True)``, job ``FD_VELOCITY``) are
those passes of the full job and nothing else: ``2 n_f + 1`` evaluations, no projection,
the same values bitwise (0.25 ms per vehicle sample in the kernel, 0.4 ms with the numpy
set-up of ``linearize``).

A sample's result does not depend on its batch or the threads: each sample is computed
alone.
"""

from __future__ import annotations

import itertools
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from robustmbs.multibody import _kernel
from robustmbs.multibody._kernel import _f64, _i64, _pack

__all__ = ["EquilibriumIteration", "linear_columns"]


def _work(bm: Any, nf: int, npt: int) -> tuple:
    """Work arrays of ``_kernel._fd_batch`` for one thread (C-contiguous float64, int64
    and bool: the layouts ``_kernel._kin_wk`` and ``_batch_chunk`` allocate, so that the
    compiled equations of motion are shared with the RK4 kernel)."""
    nd, nb, nk, nr, nu = bm.nd, bm.nb, bm.nk, bm.n_rows, len(bm.motions)
    RA = np.zeros((nb + 1, 3, 3))
    RA[nb] = np.eye(3)
    wk = (np.zeros((nb + 1, 3)), RA, np.zeros((nb + 1, 3)), np.zeros((nb + 1, 3)),
          np.zeros((nb + 1, 3)), np.zeros((nb + 1, 3)), np.zeros((nr, 2, 6)),
          -np.ones((nr, 2), dtype=np.int64), np.zeros((nr, 2, 6)), np.zeros((nr, nr)),
          np.zeros(nr), np.zeros(nr), np.zeros(nr), np.zeros(nr), np.zeros((2, 6)),
          np.zeros((nd, 6)))
    R2 = np.zeros((2, 3, 3))
    R2[1] = np.eye(3)
    kwk = (np.zeros((6, 6)), np.zeros(6, dtype=np.int64), np.zeros(6), np.zeros((2, 6)),
           np.zeros((2, 3)), R2, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(6 * nk),
           np.zeros((6 * nk, 6)), np.zeros((6 * nk, 6)), np.zeros(6 * nk, dtype=np.int64),
           np.zeros(nk, dtype=np.bool_))

    def kin() -> tuple:
        return (np.zeros((nk, 3)), np.zeros((nk, 3, 3)), np.zeros((nk, 3)), np.zeros((nk, 3)),
                np.zeros((nk, 3)), np.zeros((nk, 3)))

    return (wk, kwk, kin(), kin(), np.zeros((nd, 3)), np.zeros((nd, 4)), np.zeros((nd, 3)),
            np.zeros((nd, 3)), np.zeros((nd, 6)), np.zeros((nd, 6)), np.zeros(nr),
            np.zeros(nf), np.zeros(nf), np.zeros(nf), np.zeros((npt, 3)), np.zeros((npt, 3)),
            np.zeros((3, nu)), np.zeros((nf, nf)), np.zeros(nf, dtype=np.int64),
            np.zeros((3, 3)), np.zeros((3, 3)))


def _threaded(fn: Any, S: int, threads: int, work: Any, *args: Any) -> None:
    """``fn(s0, s1, *args, work())`` over disjoint sample ranges, one per thread, each
    with its own work arrays (fn releases the GIL); serial for one thread or sample."""
    n = max(1, min(S, int(threads)))
    if n == 1:
        fn(0, S, *args, work())
        return
    bounds = np.linspace(0, S, n + 1).round().astype(int)
    with ThreadPoolExecutor(n) as pool:
        futs = [pool.submit(fn, int(a), int(b), *args, work())
                for a, b in itertools.pairwise(bounds)]
        for fu in futs:
            fu.result()


def _drive(drive: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    return tuple(_f64(x) for x in drive)


def _run(bm: Any, packed: tuple, job: int, r0: np.ndarray, p0: np.ndarray, v0: np.ndarray,
         w0: np.ndarray, N: np.ndarray, drive: tuple[np.ndarray, ...], *, eps: float,
         tol: float = 0.0, ptol: float, scale: np.ndarray | None = None,
         points: list = (), out: tuple[np.ndarray, ...] | None = None,
         Cd: np.ndarray | None = None, threads: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """One job of ``_kernel._fd_batch`` over the batch: (residuals (S,), status (S,)).

    Arrays a job does not use are passed empty, with the leading sample axis and the
    number of dimensions of the real ones (another layout would compile it again)."""
    S, nd = bm.n_samples, bm.nd
    npt = len(points)
    pt_b = _i64([int(b[0]) for _, b, _ in points])
    pt_s = _f64(np.concatenate([s for _, _, s in points], axis=1) if npt else np.zeros((S, 0, 3)))
    if out is None:
        out = (np.zeros((S, 0, 0)), np.zeros((S, 0, 0)), np.zeros((S, 3, 0, 0)),
               np.zeros((S, 0, 3, 0)), np.zeros((S, 0, 3, 0)), np.zeros((S, 0, 3, 3, 0)))
    if Cd is None:
        Cd = np.zeros((S, 0, 6 * nd))
    res = np.zeros(S)
    status = np.zeros(S, dtype=np.int64)
    _threaded(_kernel._fd_batch, S, threads, lambda: _work(bm, N.shape[-1], npt), job, nd,
              bm.nb, *packed, (r0, p0, v0, w0), _f64(N), drive,
              (float(eps), float(tol), float(ptol), _f64(np.ones(S) if scale is None else scale)),
              (pt_b, pt_s), out, Cd, res, status)
    return res, status


def linear_columns(bm: Any, st0: Any, N: np.ndarray, drive0: tuple[np.ndarray, ...],
                   eps: float, points: list, *, tol: float = 1e-10, threads: int = 1,
                   velocity_only: bool = False) -> tuple[np.ndarray, ...] | None:
    """The central differences of ``linearize`` for every sample, compiled.

    Parameters
    ----------
    bm : BoundModel
        A model the kernel supports (``_kernel.unsupported_reason(bm) is None``).
    st0 : State
        The equilibrium, batch of S samples.
    N : ndarray, shape (S, 6 nd, n_f)
        Tangent basis at ``st0``.
    drive0 : tuple of 3 ndarray, shape (S, n_u)
        Driver values u, u', u'' at the equilibrium's time.
    eps : float
        Central-difference step [m, rad, m/s, rad/s; input units].
    points : list of (name, body index array (1,), local point (S, 1, 3))
        Output points.
    tol : float
        Position-projection tolerance of the perturbed states [m].
    threads : int
        Threads over disjoint sample ranges.
    velocity_only : bool
        Only the velocity columns (``Ch`` and ``Dv``: ``2 n_f + 1`` evaluations per
        sample, no projection, the values of the full job); the other arrays are NaN.

    Returns
    -------
    tuple or None
        ``Kh, Ch`` (S, n_f, n_f) (``-dz''/dz``, ``-dz''/dz'``), ``B`` (S, 3, n_f, n_u)
        (``dz''/d(u, u', u'')``), ``Dz, Dv`` (n_pts, S, 3, n_f) and ``Du``
        (n_pts, S, 3, 3, n_u), in the layout of ``linearize``; None if an evaluation
        failed in some sample (a singular ``C M^-1 C^T`` or a massless body's position
        not found), for the caller to fall back on the numpy path.
    """
    S = bm.n_samples
    nf, nu, npt = N.shape[-1], len(bm.motions), len(points)
    # the arrays a job leaves alone keep their layout (another one would compile again)
    skip = np.full if velocity_only else (lambda shape, _: np.zeros(shape))
    out = (skip((S, nf, nf), np.nan), np.zeros((S, nf, nf)), skip((S, 3, nf, nu), np.nan),
           skip((S, npt, 3, nf), np.nan), np.zeros((S, npt, 3, nf)),
           skip((S, npt, 3, 3, nu), np.nan))
    job = _kernel.FD_VELOCITY if velocity_only else _kernel.FD_LINEAR
    _, status = _run(bm, _pack(bm), job, *(_f64(x) for x in (st0.r, st0.p, st0.v, st0.w)),
                     N, _drive(drive0), eps=eps, ptol=tol, points=points, out=out, threads=threads)
    if np.any(status):
        return None
    Kh, Ch, Bh, Dz, Dv, Du = out
    return Kh, Ch, Bh, np.moveaxis(Dz, 1, 0), np.moveaxis(Dv, 1, 0), np.moveaxis(Du, 1, 0)


class EquilibriumIteration:
    """The compiled iterations of ``static_equilibrium``: the packed model and the batch
    positions at zero velocity, stepped in place.

    Parameters
    ----------
    bm : BoundModel
        A model the kernel supports.
    r, p : ndarray, shape (S, nd, 3) and (S, nd, 4)
        Starting positions (projected onto the constraints on construction).
    drive : tuple of 3 ndarray, shape (S, n_u)
        Driver values held during the search.
    scale : ndarray, shape (S,)
        Force scale of the convergence test [N].
    eps : float
        Forward-difference step of the Jacobian [m, rad].
    projection_tol : float
        Position-projection tolerance [m].
    threads : int
        Threads over disjoint sample ranges.

    Attributes
    ----------
    r, p : ndarray
        The current positions.
    C : ndarray, shape (S, n_rows, 6 nd)
        Constraint Jacobian (body-frame angular columns) at the current positions.
    ok : bool
        False once an evaluation failed in some sample (for the caller to fall back on the
        numpy path).
    """

    def __init__(self, bm: Any, r: np.ndarray, p: np.ndarray, drive: tuple[np.ndarray, ...],
                 scale: np.ndarray, *, eps: float = 1e-6, projection_tol: float = 1e-10,
                 threads: int = 1):
        S, nd = bm.n_samples, bm.nd
        self.bm, self.packed = bm, _pack(bm)
        self.r, self.p = _f64(r), _f64(p)
        self._zero = np.zeros((S, nd, 3))
        self.drive = _drive(drive)
        self.scale = _f64(scale)
        self.eps, self.ptol, self.threads = float(eps), float(projection_tol), int(threads)
        self.C = np.zeros((S, bm.n_rows, 6 * nd))
        self.ok = True
        self._job(_kernel.FD_PROJECT, np.zeros((S, 6 * nd, 0)), 0.0)

    def _job(self, job: int, N: np.ndarray, tol: float) -> np.ndarray:
        res, status = _run(self.bm, self.packed, job, self.r, self.p, self._zero, self._zero,
                           N, self.drive, eps=self.eps, tol=tol, ptol=self.ptol,
                           scale=self.scale, Cd=self.C, threads=self.threads)
        self.ok = self.ok and not np.any(status)
        return res

    def step(self, N: np.ndarray, tol: float) -> np.ndarray:
        """Residuals ``max |N^T M a| / scale`` (S,) at the current positions; every sample
        at or above ``tol`` takes one Newton step (its positions and ``C`` updated).

        Parameters
        ----------
        N : ndarray, shape (S, 6 nd, n_f)
            Tangent basis at the current positions.
        tol : float
            Convergence tolerance of the residual.
        """
        return self._job(_kernel.FD_NEWTON, N, tol)
