"""Weighted output power straight from the modal form: G of Eq. (7) without the PSD arrays.

For each sample of a batch of linear models (the arrays of :func:`transfer_functions`) and
each output o,

    P_o = sum_j w_j sum_t |(H(f_j) L(f_j))[o, t]|^2 ,

where ``L(f)`` (n_u x n_t) mixes n_t independent unit-PSD processes into the n_u inputs (a
factor of the input cross-spectral matrix) and ``w_j`` are weights (quadrature weight x
frequency weighting^2 x input PSD). With the weights of a quadrature of Eq. (7) and the
weighting ``Wk``, ``G_o = sqrt(P_o)`` is the ride comfort index. The frequency sum, the input
mixing and the ``|.|^2`` accumulation are fused in compiled code per sample (threads over
samples): nothing of size (samples, frequencies, outputs, inputs) is formed.

:func:`weighted_output_power` evaluates one model per sample; :class:`OutputPowerFamily`
a family ``C + a dC`` of low-rank damping changes (``dC`` of rank r) from one modal form
per sample, keeping per sample and frequency the few numbers that make any further scale
``a`` cost ``O(r)`` per frequency.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustmbs._typing import ArrayLike, FloatArray
from robustmbs._validation import as_finite_array, check_nonnegative
from robustmbs.errors import InputError, ProblemCollector
from robustmbs.solvers import _power_kernels as _k
from robustmbs.solvers._frequency import (
    _MAX_EIGVEC_CONDITION,
    _frequencies,
    _thin_factors,
    _transfer,
    state_matrix,
)

__all__ = ["OutputPower", "OutputPowerFamily", "delayed_inputs_mixing", "weighted_output_power"]

#: Above this a-priori bound ``(1 + |a| ||W^T R U||)^r / |det(I - a W^T R U)|`` (at any
#: frequency) of the rounding-error growth of the family's polynomial form, a (sample,
#: scale) is recomputed by the plain path: the bound times the unit round-off (1.1e-16)
#: caps the relative error of the form's value at about 1e-10 (OutputPowerFamily, Notes).
_MAX_POLY_BOUND = 1e6
#: Samples per thread at least (the modal form dominates: ~1 ms per sample).
_MIN_THREAD_SAMPLES = 4
#: Largest real part of an eigenvalue, relative to max(|lambda|, 1), still called stable.
_STABILITY_TOL = 1e-9
#: How the kernels get a sample's modal form: the real Schur route (dgeev where its QR
#: iteration fails), or ``_k.ROUTE_DGEEV`` (the former route; tests compare the two).
_MODAL_ROUTE = _k.ROUTE_SCHUR


@dataclass(frozen=True, eq=False)
class OutputPower:
    """Weighted output power of a batch (result of :func:`weighted_output_power` and
    :meth:`OutputPowerFamily.power`).

    Attributes
    ----------
    power : ndarray, shape (n_samples, n_out) or (n_samples, n_scales, n_out)
        ``P_o = sum_j w_j sum_t |(H L)[o, t]|^2`` [unit of the output^2 when the weights
        carry the input PSD, e.g. (m/s^2)^2]; a family has one row per scale.
    unstable : ndarray of bool, shape (n_samples,)
        The (base) model of the sample has an eigenvalue with a clearly positive real part
        (``> 1e-9 max(|lambda|, 1)``): its "power" is the integral of ``|H|^2`` all the
        same, but no stationary response exists. For a family, checked at ``a = 0`` only.
    direct : ndarray of bool, shape (n_samples,)
        The sample's eigenvectors were too ill conditioned for the modal form (1-norm
        condition number above 1e10: those of the balanced state matrix on the Schur route,
        of the state matrix itself on the dgeev route, see :func:`weighted_output_power`,
        Notes) or LAPACK failed: it was solved directly, frequency by frequency (slower, as
        accurate).
    scales : ndarray, shape (n_scales,), optional
        The scales ``a`` of a family.
    rechecked : ndarray of bool, shape (n_samples, n_scales), optional
        (sample, scale) pairs of a family evaluated by the plain path instead of the
        polynomial form, whose error bound was exceeded at some frequency.

    Examples
    --------
    >>> r = OutputPower(power=np.array([[4.0, 9.0]]), unstable=np.zeros(1, bool),
    ...                 direct=np.zeros(1, bool))
    >>> r.rms.tolist()
    [[2.0, 3.0]]
    """

    power: FloatArray
    unstable: np.ndarray
    direct: np.ndarray
    scales: FloatArray | None = None
    rechecked: np.ndarray | None = None

    @property
    def rms(self) -> FloatArray:
        """``sqrt(power)``: the weighted RMS of each output (G of Eq. 7)."""
        return np.sqrt(self.power)


# -- boundary checks ------------------------------------------------------------------------
def _array(pc: ProblemCollector, name: str, value: Any, ndim: int) -> np.ndarray | None:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        pc.add(f"`{name}` must be an array of real numbers, got {type(value).__name__}")
        return None
    if a.ndim != ndim:
        pc.add(f"`{name}` must have {ndim} dimensions, got shape {a.shape}")
        return None
    if not np.all(np.isfinite(a)):
        pc.add(f"`{name}` must be finite, got {int(np.count_nonzero(~np.isfinite(a)))} non-finite values")
        return None
    return np.ascontiguousarray(a)


def _check_model(M: Any, C: Any, K: Any, B: Any, Dz: Any, Dv: Any, D: Any) -> tuple[np.ndarray, ...]:
    """The arrays of a batch of linear models as contiguous float arrays, or one InputError
    listing every problem."""
    pc = ProblemCollector()
    arrs = {name: _array(pc, name, v, nd) for name, v, nd in
            (("M", M, 3), ("C", C, 3), ("K", K, 3), ("B", B, 4), ("Dz", Dz, 3), ("Dv", Dv, 3), ("D", D, 4))}
    pc.raise_if_any()
    S, n = arrs["M"].shape[:2]
    no, nu = arrs["Dz"].shape[1], arrs["B"].shape[-1]
    expect = {"M": (S, n, n), "C": (S, n, n), "K": (S, n, n), "B": (S, 3, n, nu), "Dz": (S, no, n),
              "Dv": (S, no, n), "D": (S, 3, no, nu)}
    for name, shape in expect.items():
        if arrs[name].shape != shape:
            pc.add(f"`{name}` must have shape {shape} (S, n, n_out, n_u from `M`, `Dz`, `B`), got "
                   f"{arrs[name].shape}")
    if n < 1 or nu < 1 or no < 1:
        pc.add(f"the model must have at least one coordinate, input and output, got n = {n}, "
               f"n_u = {nu}, n_out = {no}")
    pc.raise_if_any()
    return tuple(arrs[k] for k in ("M", "C", "K", "B", "Dz", "Dv", "D"))


def _check_rule(f: ArrayLike, weights: ArrayLike, mixing: ArrayLike, nu: int
                ) -> tuple[FloatArray, FloatArray, np.ndarray]:
    ff = _frequencies(f)
    pc = ProblemCollector()
    try:
        w = np.asarray(weights, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"`weights` must be an array of real numbers, got {type(weights).__name__}") from None
    if w.shape != ff.shape:
        pc.add(f"`weights` must have the shape of `f` {ff.shape}, got {w.shape}")
    elif not np.all(np.isfinite(w)) or np.any(w < 0):
        pc.add(f"`weights` must be finite and >= 0, got min {float(np.min(w))!r}")
    L = np.asarray(mixing)
    if L.dtype.kind not in "biufc":
        pc.add(f"`mixing` must be a numeric array, got dtype {L.dtype}")
    elif L.ndim == 2:
        L = np.broadcast_to(L, (ff.size, *L.shape))
    if L.dtype.kind in "biufc" and (L.ndim != 3 or L.shape[:2] != (ff.size, nu) or L.shape[2] < 1):
        pc.add(f"`mixing` must have shape (n_f, n_u, n_t) = ({ff.size}, {nu}, n_t) or (n_u, n_t), "
               f"got {np.shape(mixing)}")
    elif L.dtype.kind in "biufc" and not np.all(np.isfinite(L)):
        pc.add("`mixing` must be finite, got non-finite values")
    pc.raise_if_any()
    return ff, np.ascontiguousarray(w), L.astype(complex)


def _check_threads(threads: object) -> int:
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InputError(f"`threads` must be an integer >= 1, got {threads!r}")
    return int(threads)


def _orders(B: np.ndarray) -> np.ndarray:
    """The orders k of ``B_k`` that are not all zero (an absent order costs nothing)."""
    return np.array([k for k in range(3) if np.any(B[:, k])], dtype=np.int64)


def _split_mixing(L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n_f, n_u, n_t) complex -> real and imaginary parts (n_u, n_t, n_f), frequency last."""
    Lt = np.moveaxis(L, 0, -1)
    return np.ascontiguousarray(Lt.real), np.ascontiguousarray(Lt.imag)


def _run_ranges(fn: Callable[[int, int], None], S: int, threads: int) -> None:
    """``fn(s0, s1)`` over disjoint sample ranges, on up to ``threads`` threads (the kernels
    release the GIL); the result does not depend on the split."""
    n_thr = max(1, min(threads, S // _MIN_THREAD_SAMPLES))
    if n_thr == 1:
        fn(0, S)
        return
    cuts = np.linspace(0, S, n_thr + 1).round().astype(int)
    with ThreadPoolExecutor(n_thr) as ex:
        for fu in [ex.submit(fn, int(a), int(b)) for a, b in itertools.pairwise(cuts)]:
            fu.result()


def _unstable(maxre: np.ndarray, scale: np.ndarray) -> np.ndarray:
    return maxre > _STABILITY_TOL * np.maximum(scale, 1.0)


def _direct_power(M, C, K, B, Dz, Dv, D, ff, w, L) -> np.ndarray:
    """The oracle: ``H`` by a complex solve per frequency, then the weighted sum (S, n_out)."""
    H = _transfer(M, C, K, B, Dz, Dv, D, ff, "direct")  # (S, n_f, o, u)
    HL = H @ L[None]  # (S, n_f, o, t)
    return np.einsum("f,sfot->so", w, HL.real**2 + HL.imag**2)


def _eigenvalue_stats(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """max Re(lambda) and max |lambda| of the state matrices (for samples solved directly);
    NaN for a sample whose M is singular or whose eigenvalues LAPACK cannot find, so that one
    such sample does not stop the batch."""
    maxre, scale = np.full(M.shape[0], np.nan), np.full(M.shape[0], np.nan)
    for s in range(M.shape[0]):  # the rare samples of the fallback: a loop costs nothing here
        try:
            lam = np.linalg.eigvals(state_matrix(M[s : s + 1], C[s : s + 1], K[s : s + 1])[0])[0]
        except np.linalg.LinAlgError:
            continue
        maxre[s], scale[s] = lam.real.max(), np.abs(lam).max()
    return maxre, scale


# -- one model per sample -------------------------------------------------------------------
def weighted_output_power(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    B: np.ndarray,
    Dz: np.ndarray,
    Dv: np.ndarray,
    D: np.ndarray,
    f: ArrayLike,
    weights: ArrayLike,
    mixing: ArrayLike,
    *,
    threads: int = 1,
) -> OutputPower:
    """Weighted power of each output, ``sum_j w_j sum_t |(H(f_j) L(f_j))[o, t]|^2``, per sample.

    The quantity under the square root of Eq. (7) when ``f, weights`` are a quadrature rule
    times the frequency weighting squared and the input PSD, computed from one modal form
    per sample, with no (samples x frequencies x outputs x inputs) array.

    Parameters
    ----------
    M, C, K : ndarray, shape (S, n, n)
        Mass, damping and stiffness in the independent coordinates z (one model per sample).
    B : ndarray, shape (S, 3, n, n_u)
        Input matrices of u, u', u'' (orders that are all zero cost nothing).
    Dz, Dv : ndarray, shape (S, n_out, n)
        Output rows for z and z'.
    D : ndarray, shape (S, 3, n_out, n_u)
        Feed-through of u, u', u''.
    f : array_like, shape (n_f,)
        Frequencies [Hz], >= 0 (the nodes of a quadrature rule).
    weights : array_like, shape (n_f,)
        ``w_j >= 0``: quadrature weight [Hz] x weighting^2 x input PSD [unit^2/Hz].
    mixing : array_like of complex, shape (n_f, n_u, n_t) or (n_u, n_t)
        ``L(f)``: the inputs ``U = L xi`` in terms of n_t independent processes of unit PSD,
        so that the input cross-spectral matrix is ``conj(L) L^T`` (the convention of
        :func:`delayed_inputs_psd_matrix`); for a Hermitian ``S_in = C C^H`` (Cholesky),
        ``L = conj(C)``. :func:`delayed_inputs_mixing` builds it for delayed tracks.
    threads : int
        Threads over disjoint ranges of samples; the result does not depend on it.

    Returns
    -------
    OutputPower
        ``power`` (S, n_out); ``rms`` is its square root; ``unstable`` and ``direct`` flag
        samples (see :class:`OutputPower`).

    Notes
    -----
    Per sample, with ``A = V diag(lambda) V^-1`` the first-order state matrix of
    :func:`transfer_functions`, the input orders are absorbed into the residues
    by ``s/(s - lambda) = 1 + lambda/(s - lambda)`` (and likewise for ``s^2``), so that

    .. math:: H(s) = \\sum_k \\frac{c_k \\hat g_k^T}{s - \\lambda_k} + E_0 + s E_1 + s^2 E_2,
              \\quad \\hat g_k = (V^{-1} G_0)_k + \\lambda_k (V^{-1} G_1)_k
              + \\lambda_k^2 (V^{-1} G_2)_k ,

    ``c_k = Cx v_k``, ``E_0 = D_0 + Cx (G_1 + A G_2)``, ``E_1 = D_1 + Cx G_2``, ``E_2 = D_2``.
    A real model's modes come in conjugate pairs with conjugate residues ``X + iZ``; a pair
    contributes ``X (rho + sigma) + Z i (rho - sigma)`` (``rho``, ``sigma`` its two
    resolvents), so the sum over modes at every frequency is one real matrix product
    (BLAS). The mixing and ``|.|^2`` follow in the same compiled loop, frequencies
    innermost. V itself is never formed: only ``Cx V`` and ``V^-1 G_k`` are needed. With
    ``D^-1 A D = U T U^T`` (LAPACK: ``dgebal``'s scaling D, powers of 2; ``dgehrd``;
    ``dlahqr``, the QR iteration ``dgeev`` itself uses below 75 states) computed with only
    the m rows ``[Cx D; (D^-1 G)^T]`` carried through the orthogonal transformations, and
    ``T W = W Lambda`` (``dtrevc``; W block upper triangular), the eigenvectors are
    ``V = D U W``, so ``Cx V = (Cx D U) W`` and ``V^-1 G = W^-1 (U^T D^-1 G)`` by block
    back-substitution. ``dgeev`` and a dense inverse take over where the iteration does not
    converge and for models with m not below the number of states N, where carrying the rows
    saves nothing. Samples whose eigenvectors have a condition number above 1e10 are solved
    directly per frequency (``direct``): on the Schur route the 1-norm condition number of W
    (columns of unit 2-norm), whose 2-norm one is that of ``U W``, the eigenvectors of the
    balanced matrix, in which the modal form is computed; on the dgeev route that of V.
    Cost on the reference vehicle (68 states, 4 inputs, 2 outputs): 0.88 ms per sample
    against 1.23 ms by ``dgeev`` and an inverse (benchmarks/bench_frequency.py, which also
    times random models of N = 100 and 200 states, where ``dgeev`` iterates by ``dlaqr0``:
    seen 2.3 vs 3.6 ms and 14.1 vs 17.1 ms for the Schur route and ``dgeev``).

    Examples
    --------
    A unit oscillator ``z'' + 2 zeta z' + z = u`` (``zeta = 0.1``) under white noise of unit
    one-sided PSD: the displacement's mean square is ``int_0^inf |H|^2 df = 1 / (8 zeta)``;
    here a Gauss-Legendre rule in ``ln f`` (80 panels of 8 nodes over [1e-6, 1e3] Hz).

    >>> import numpy as np
    >>> M, C, K = np.eye(1)[None], 0.2 * np.eye(1)[None], np.eye(1)[None]
    >>> B = np.zeros((1, 3, 1, 1)); B[0, 0] = 1.0
    >>> Dz, Dv, D = np.ones((1, 1, 1)), np.zeros((1, 1, 1)), np.zeros((1, 3, 1, 1))
    >>> x, w = np.polynomial.legendre.leggauss(8)
    >>> e = np.linspace(np.log(1e-6), np.log(1e3), 81)
    >>> h = np.diff(e)[:, None] / 2
    >>> u = e[:-1, None] + h + h * x
    >>> f, wf = np.exp(u).ravel(), (h * w * np.exp(u)).ravel()   # df = f du
    >>> r = weighted_output_power(M, C, K, B, Dz, Dv, D, f, wf, np.ones((1, 1)))
    >>> round(float(r.power[0, 0] * 8 * 0.1), 5)
    1.0
    """
    M, C, K, B, Dz, Dv, D = _check_model(M, C, K, B, Dz, Dv, D)
    ff, w, L = _check_rule(f, weights, mixing, B.shape[-1])
    threads = _check_threads(threads)
    S, n = M.shape[:2]
    power = np.full((S, Dz.shape[1]), np.nan)
    status = np.zeros(S, np.int64)
    maxre, scale = np.zeros(S), np.zeros(S)
    omega = 2.0 * np.pi * ff
    orders = _orders(B)
    Lre, Lim = _split_mixing(L)
    P0 = np.zeros((S, n, 0))

    def part(s0: int, s1: int) -> None:
        _k.plain_power(s0, s1, M, C, K, B, orders, Dz, Dv, P0, D, omega, w, Lre, Lim,
                       _MAX_EIGVEC_CONDITION, _k.LAPACK, _MODAL_ROUTE, power, status, maxre, scale)

    _run_ranges(part, S, threads)
    direct = status != _k.MODAL_OK
    idx = np.flatnonzero(direct)
    if idx.size:
        power[idx] = _direct_power(M[idx], C[idx], K[idx], B[idx], Dz[idx], Dv[idx], D[idx], ff, w, L)
        maxre[idx], scale[idx] = _eigenvalue_stats(M[idx], C[idx], K[idx])
    return OutputPower(power=power, unstable=_unstable(maxre, scale), direct=direct)


def delayed_inputs_mixing(f: ArrayLike, *, delay: float, n_tracks: int = 2) -> np.ndarray:
    """The mixing ``L(f)`` of :func:`weighted_output_power` for rear inputs = front delayed.

    Parameters
    ----------
    f : array_like, shape (n_f,)
        Frequencies [Hz], >= 0.
    delay : float
        ``tau = L / V`` [s], >= 0.
    n_tracks : int
        Independent tracks (2: inputs [FL, FR, RL, RR]).

    Returns
    -------
    ndarray of complex, shape (n_f, 2 n_tracks, n_tracks)
        ``L[:, i, i] = 1`` (front wheel of track i), ``L[:, n_tracks + i, i] = exp(-i w tau)``
        (its rear wheel): ``psd * conj(L) L^T`` is :func:`delayed_inputs_psd_matrix`.

    Examples
    --------
    >>> L = delayed_inputs_mixing([0.0, 1.0], delay=0.25)
    >>> L.shape, complex(np.round(L[1, 2, 0], 12))
    ((2, 4, 2), -1j)
    """
    ff = _frequencies(f)
    tau = check_nonnegative("delay", delay, "s")
    if isinstance(n_tracks, bool) or not isinstance(n_tracks, (int, np.integer)) or n_tracks < 1:
        raise InputError(f"`n_tracks` must be an integer >= 1, got {n_tracks!r}")
    m = int(n_tracks)
    out = np.zeros((ff.size, 2 * m, m), dtype=complex)
    shift = np.exp(-2j * np.pi * ff * tau)
    for i in range(m):
        out[:, i, i] = 1.0
        out[:, m + i, i] = shift
    return out


# -- a family C + a dC ------------------------------------------------------------------------
class OutputPowerFamily:
    """Weighted output power of a family ``C + a dC``, ``Dv + a dDv`` for any scales ``a``.

    One eigendecomposition per sample (at ``a = 0``) and, per frequency, a few small
    matrices reduced to polynomials in ``a``; then :meth:`power` costs ``O(r)`` per sample,
    frequency and scale (``dC`` of rank r; four suspension dampers: r = 4), for as many
    calls as wanted (a search over a damping coefficient).

    Parameters
    ----------
    M, C, K, B, Dz, Dv, D, f, weights, mixing
        As :func:`weighted_output_power`; ``C`` and ``Dv`` at ``a = 0``.
    dC : ndarray, shape (S, n, n), or tuple (P, Q) of ndarray, shape (S, n, r)
        Change of the damping per unit of ``a`` (its numerical rank is used, singular
        values below 1e-12 of the largest are zero), or its thin factors ``dC = P Q^T``.
    dDv : ndarray, shape (S, n_out, n), optional
        Change of ``Dv`` per unit of ``a`` (default zero).
    threads : int
        Threads over samples (building and :meth:`power`); results do not depend on it.

    Attributes
    ----------
    n_samples, rank : int
    factors : tuple of ndarray, shape (S, n, r)
        ``(P, Q)``, ``dC = P Q^T``: pass them as ``dC`` to another family of the same change
        (another base ``C``) to skip the factorisation.
    unstable, direct : ndarray of bool, shape (S,)
        Of the base model, as in :class:`OutputPower`.
    nbytes : int
        Memory held per family [bytes]: ``S n_f (o t (1 + d) + r + (r + d) o t)`` complex
        numbers plus ``S n_f`` reals (o outputs, t tracks, d = 1 with a ``dDv``, else 0);
        on the reference vehicle (o = t = 2, r = 4, no dDv) 392 bytes per sample and
        frequency: 78 MB for 500 samples on 400 frequencies.

    Notes
    -----
    With ``dC = P Q^T`` the state matrix changes by ``a U W^T``, ``U = [0; -M^-1 P]``,
    ``W = [0; Q]``, and ``Cx(a) = Cx + a dCx``, ``dCx = [0, dDv]``. With ``R = (sI - A)^-1``
    at ``a = 0`` (modal form, as :func:`weighted_output_power`, the orders absorbed), the
    Woodbury identity gives, with the mixing ``L`` applied,

    .. math:: H(a) L = H_m L + a\\,dH_m L + a (C_U + a\\,dC_U)(I_r - a W_U)^{-1} W_G L ,

    ``H_m = Cx R G + D``, ``dH_m = dCx R G``, ``C_U = Cx R U``, ``dC_U = dCx R U``,
    ``W_U = W^T R U``, ``W_G = W^T R G``: all from one real matrix product over the modes
    per sample. ``(I - a W_U)^{-1} = adj(I - a W_U) / det(I - a W_U)`` where both are
    polynomials in ``a`` (Faddeev-LeVerrier), so per frequency the family keeps
    ``H_m L``, ``dH_m L``, the r coefficients of the determinant and the r + 1 matrix
    coefficients of ``(C_U + a dC_U) adj(I - a W_U) W_G L``, each times ``sqrt(w_j)``; a
    scale then costs Horner's rule and one division per frequency, with the frequencies in
    SIMD lanes. The rounding error of this form is bounded by about
    ``u (1 + |a| ||W_U||)^r / |det(I - a W_U)|`` relative (``u`` the unit round-off): where
    that exceeds 1e6 u at some frequency, the (sample, scale) is recomputed by
    :func:`weighted_output_power` on the model at ``a`` (``rechecked``); so is every scale
    of a sample without a trusted modal form at ``a = 0``. Stability is checked at
    ``a = 0`` only.

    References
    ----------
    M. A. Woodbury, *Inverting modified matrices*, Memorandum Report 42, Princeton
    University, 1950. D. K. Faddeev, V. N. Faddeeva, *Computational Methods of Linear
    Algebra*, Freeman, 1963, section 24 (the Leverrier-Faddeev method).

    Examples
    --------
    The oscillator of :func:`weighted_output_power` with damping ``0.2 + a``: the power is
    ``1 / (8 zeta)``, ``zeta = (0.2 + a) / 2``, for every scale.

    >>> import numpy as np
    >>> M, C, K = np.eye(1)[None], 0.2 * np.eye(1)[None], np.eye(1)[None]
    >>> B = np.zeros((1, 3, 1, 1)); B[0, 0] = 1.0
    >>> Dz, Dv, D = np.ones((1, 1, 1)), np.zeros((1, 1, 1)), np.zeros((1, 3, 1, 1))
    >>> x, w = np.polynomial.legendre.leggauss(8)
    >>> e = np.linspace(np.log(1e-6), np.log(1e3), 81)
    >>> h = np.diff(e)[:, None] / 2
    >>> u = e[:-1, None] + h + h * x
    >>> f, wf = np.exp(u).ravel(), (h * w * np.exp(u)).ravel()
    >>> fam = OutputPowerFamily(M, C, K, B, Dz, Dv, D, f, wf, np.ones((1, 1)), dC=np.eye(1)[None])
    >>> a = np.array([0.0, 0.2, 1.0])
    >>> p = fam.power(a).power[0, :, 0]
    >>> np.round(p * 8 * (0.2 + a) / 2, 5).tolist()
    [1.0, 1.0, 1.0]
    """

    def __init__(self, M: np.ndarray, C: np.ndarray, K: np.ndarray, B: np.ndarray, Dz: np.ndarray,
                 Dv: np.ndarray, D: np.ndarray, f: ArrayLike, weights: ArrayLike, mixing: ArrayLike, *,
                 dC: np.ndarray | tuple[np.ndarray, np.ndarray], dDv: np.ndarray | None = None,
                 threads: int = 1):
        M, C, K, B, Dz, Dv, D = _check_model(M, C, K, B, Dz, Dv, D)
        ff, w, L = _check_rule(f, weights, mixing, B.shape[-1])
        self.threads = _check_threads(threads)
        S, n = M.shape[:2]
        no, nu = Dz.shape[1], B.shape[-1]
        Pf, Qf = self._factors(dC, S, n)
        if dDv is not None:
            dDv = np.asarray(dDv, dtype=float)
            if dDv.shape != Dv.shape:
                raise InputError(f"`dDv` must have the shape of `Dv` {Dv.shape}, got {dDv.shape}")
            if not np.all(np.isfinite(dDv)):
                raise InputError("`dDv` must be finite, got non-finite values")
            if not np.any(dDv):
                dDv = None
        has_d = dDv is not None
        r = Pf.shape[-1]
        self._model = (M, C, K, B, Dz, Dv, D)
        self.factors = (Pf, Qf)
        self._dC = np.einsum("sir,sjr->sij", Pf, Qf)
        self._dDv = dDv
        self._rule = (ff, w, L)
        self.n_samples, self.rank, self.n_outputs = S, r, no
        nt = L.shape[-1]
        zeros = np.zeros((S, no, n))
        # C order explicitly: numpy lays a concatenation out like its inputs, and with one output
        # row beside the transposed factors that is neither C nor F order, which the kernel
        # would be compiled for anew (slower, with a NumbaPerformanceWarning)
        Rz = np.ascontiguousarray(np.concatenate([Dz, *([zeros] if has_d else []), np.zeros((S, r, n))], axis=1))
        Rv = np.ascontiguousarray(np.concatenate([Dv, *([dDv] if has_d else []), np.swapaxes(Qf, 1, 2)], axis=1))
        Dpad = np.zeros((S, 3, Rz.shape[1], nu))
        Dpad[:, :, :no] = D
        nf = ff.size
        self._HmL = np.zeros((S, 2, no, nt, nf))
        self._dHmL = np.zeros((S, 2, no, nt, nf)) if has_d else np.zeros((S, 2, no, nt, 0))
        self._poly = np.zeros((S, 2, r, nf))
        self._num = np.zeros((S, 2, r + int(has_d), no, nt, nf))
        self._normW = np.zeros((S, nf))
        status = np.zeros(S, np.int64)
        maxre, scale = np.zeros(S), np.zeros(S)
        omega = 2.0 * np.pi * ff
        orders = _orders(B)
        Lre, Lim = _split_mixing(L)
        sqrtw = np.sqrt(w)
        Pc = np.ascontiguousarray(Pf)

        def part(s0: int, s1: int) -> None:
            _k.family_build(s0, s1, M, C, K, B, orders, Rz, Rv, Pc, Dpad, omega, sqrtw, Lre, Lim,
                            _MAX_EIGVEC_CONDITION, _k.LAPACK, _MODAL_ROUTE, no, has_d, self._HmL, self._dHmL,
                            self._poly, self._num, self._normW, status, maxre, scale)

        _run_ranges(part, S, self.threads)
        self._has_d = has_d
        self.direct = status != _k.MODAL_OK
        idx = np.flatnonzero(self.direct)
        if idx.size:
            maxre[idx], scale[idx] = _eigenvalue_stats(M[idx], C[idx], K[idx])
        self.unstable = _unstable(maxre, scale)

    @staticmethod
    def _factors(dC: Any, S: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(dC, tuple):
            if len(dC) != 2:
                raise InputError(f"`dC` given as factors must be a pair (P, Q), got {len(dC)} items")
            P, Q = (np.asarray(x, dtype=float) for x in dC)
            if P.ndim != 3 or P.shape[:2] != (S, n) or Q.shape != P.shape:
                raise InputError(f"`dC` factors P, Q must both have shape (S, n, r) = ({S}, {n}, r), got "
                                 f"{P.shape} and {Q.shape}")
            if not (np.all(np.isfinite(P)) and np.all(np.isfinite(Q))):
                raise InputError("`dC` factors must be finite, got non-finite values")
            return np.ascontiguousarray(P), np.ascontiguousarray(Q)
        d = np.asarray(dC, dtype=float)
        if d.shape != (S, n, n):
            raise InputError(f"`dC` must have the shape of `C` {(S, n, n)}, got {d.shape}")
        if not np.all(np.isfinite(d)):
            raise InputError("`dC` must be finite, got non-finite values")
        return _thin_factors(d)

    @property
    def nbytes(self) -> int:
        return int(sum(a.nbytes for a in (self._HmL, self._dHmL, self._poly, self._num, self._normW)))

    def power(self, scales: ArrayLike) -> OutputPower:
        """Weighted output power at ``C + a dC``, ``Dv + a dDv`` for each ``a`` in ``scales``.

        Parameters
        ----------
        scales : array_like, shape (n_a,)
            Finite values of ``a`` (a damping coefficient's offset from the base, with
            ``dC`` per unit of it).

        Returns
        -------
        OutputPower
            ``power`` (S, n_a, n_out), ``scales``, ``rechecked``; ``unstable`` and
            ``direct`` of the base.

        Notes
        -----
        Stability is known at the base (``a = 0``) and for the pairs recomputed by the plain
        path (NaN power where unstable); other scales are not checked. A family of passive
        changes (``dC`` positive semi-definite, ``C + a dC`` too: dampers with non-negative
        coefficients) keeps a stable base stable; for scales that make a damping negative,
        check with :func:`weighted_output_power`.
        """
        a = as_finite_array("scales", scales)
        if a.ndim != 1 or a.size < 1:
            raise InputError(f"`scales` must be a 1-D array of at least one value, got shape {a.shape}")
        S, no = self.n_samples, self.n_outputs
        power = np.full((S, a.size, no), np.nan)
        suspect = np.zeros((S, a.size), dtype=np.bool_)

        def part(s0: int, s1: int) -> None:
            _k.family_power(s0, s1, a, self._has_d, self._HmL, self._dHmL, self._poly, self._num,
                            self._normW, _MAX_POLY_BOUND, power, suspect)

        _run_ranges(part, S, self.threads)
        redo = suspect | self.direct[:, None]
        si, ji = np.nonzero(redo)
        if si.size:
            M, C, K, B, Dz, Dv, D = self._model
            aa = a[ji][:, None, None]
            dv = Dv[si] if self._dDv is None else Dv[si] + aa * self._dDv[si]
            ff, w, L = self._rule
            res = weighted_output_power(M[si], C[si] + aa * self._dC[si], K[si], B[si], Dz[si], dv, D[si],
                                        ff, w, L, threads=self.threads)
            # a pair recomputed by the plain path knows its own stability: unstable is no power
            power[si, ji] = np.where(res.unstable[:, None], np.nan, res.power)
        return OutputPower(power=power, unstable=self.unstable.copy(), direct=self.direct.copy(), scales=a,
                           rechecked=redo & ~self.direct[:, None])
