"""Frequency domain: transfer functions of the linearised model and ``S_y = conj(H) S_in H^T``.

The linear model of :func:`robustmbs.multibody.linearize`,
``M z'' + C z' + K z = B0 u + B1 u' + B2 u''`` with outputs
``y = Dz z + Dv z' + D0 u + D1 u' + D2 u''``, is written in first-order form
``x' = A x + G0 u + G1 u' + G2 u''``, ``x = (z, z')``, ``G_k = [0; M^-1 B_k]``,
``y = Cx x + D0 u + D1 u' + D2 u''``, ``Cx = [Dz, Dv]``. Both the transfer functions here
and the exact time integration of :mod:`._linear_time` start from that form.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numba
import numpy as np

from robustmbs._typing import ArrayLike, FloatArray
from robustmbs._validation import as_finite_array, check_nonnegative
from robustmbs.errors import InputError
from robustmbs.multibody import LinearModel
from robustmbs.solvers._result import STATUS_OK, STATUS_UNSTABLE, ResponsePSD

__all__ = [
    "delayed_inputs_psd_matrix",
    "frequency_response",
    "psd_frequency_domain",
    "transfer_functions",
    "transfer_functions_rank_update",
]

#: Above this condition number of a sample's eigenvector matrix the modal form is not
#: trusted (defective or nearly defective eigenvalues) and the direct solve is used.
_MAX_EIGVEC_CONDITION = 1e10
#: Frequencies per block of the modal evaluation: bounds the (S, block, 2 n_f) work array.
_BLOCK = 256
#: Most complex elements of one (S, block, 2 n_f) work array of the modal evaluation.
_BLOCK_ELEMENTS = 4_000_000
#: Fewest samples per thread of :func:`transfer_functions`.
_MIN_THREAD_SAMPLES = 128
#: Singular values of a damping change below this fraction of its largest one are numerically
#: zero: they set the rank r of :func:`transfer_functions_rank_update` (kept, not dropped).
_RANK_TOL = 1e-12
#: Fewest samples per thread of :func:`transfer_functions_rank_update`.
_MIN_THREAD_SAMPLES_UPDATE = 8


def _check_lin(lin: object) -> LinearModel:
    if not isinstance(lin, LinearModel):
        raise InputError(
            f"`lin` must be a LinearModel from robustmbs.multibody.linearize, got "
            f"{type(lin).__name__}"
        )
    return lin


def _output_matrices(
    lin: LinearModel, output_names: Sequence[str] | str | None, component: int
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Output names, ``Cx`` (S, n_out, 2 n_f) and ``D`` (S, 3, n_out, n_u) of one component."""
    if output_names is None:
        names = tuple(lin.outputs)
    elif isinstance(output_names, str):
        names = (output_names,)
    else:
        names = tuple(output_names)
    if not names:
        raise InputError(
            f"`output_names` must name at least one output of the linear model "
            f"({list(lin.outputs)}), got {output_names!r}"
        )
    unknown = [n for n in names if n not in lin.outputs]
    if unknown:
        raise InputError(
            f"`output_names` must be outputs of the linear model {list(lin.outputs)} (set by "
            f"linearize(points=...)), got unknown {unknown}"
        )
    if isinstance(component, bool) or component not in (0, 1, 2):
        raise InputError(f"`component` must be 0, 1 or 2 (world x, y, z), got {component!r}")
    Cx = np.stack(
        [np.concatenate([lin.outputs[n][0][:, component], lin.outputs[n][1][:, component]], -1)
         for n in names],
        axis=1,
    )
    # linearize stores D[s, order, component, u] (orders u, u', u''); checked by the tests
    # against the quarter car's unsprung-mass response, where D0 = kt/mu and D1 = ct/mu
    D = np.stack([lin.outputs[n][2][:, :, component] for n in names], axis=2)  # (S, 3, o, u)
    return names, Cx, D


def _input_matrices(lin: LinearModel) -> np.ndarray:
    """``G_k = [0; M^-1 B_k]``, shape (S, 3, 2 n_f, n_u)."""
    S, n = lin.M.shape[0], lin.n_dof
    nu = lin.B.shape[-1]
    G = np.zeros((S, 3, 2 * n, nu))
    G[:, :, n:] = np.linalg.solve(lin.M[:, None], lin.B)
    return G


def _inverse_if_well_conditioned(V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched inverse of eigenvector matrices (S, N, N) and a mask of those not trusted.

    The 1-norm condition number ``||V|| ||V^-1||`` flags defective or nearly defective
    eigenvalues (a modal form would lose accuracy there); far cheaper than an SVD.
    """
    with np.errstate(all="ignore"):
        try:
            Vi = np.linalg.inv(V)
        except np.linalg.LinAlgError:
            Vi = np.stack([np.linalg.pinv(v) for v in V])  # rare: exactly singular V
        cond = np.linalg.norm(V, 1, axis=(1, 2)) * np.linalg.norm(Vi, 1, axis=(1, 2))
    return Vi, ~np.isfinite(cond) | (cond > _MAX_EIGVEC_CONDITION)


def _frequencies(f: ArrayLike) -> FloatArray:
    ff = as_finite_array("f", f)
    if ff.ndim != 1 or ff.size < 1:
        raise InputError(f"`f` must be a 1-D array of frequencies in Hz, got shape {ff.shape}")
    if np.any(ff < 0):
        raise InputError(f"`f` must be >= 0 Hz, got min {float(ff.min())!r}")
    return ff


def _unstable(lam: np.ndarray) -> np.ndarray:
    """Samples (S,) whose eigenvalues (S, N) have a clearly positive real part."""
    scale = np.maximum(np.max(np.abs(lam), axis=-1), 1.0)
    return np.max(lam.real, axis=-1) > 1e-9 * scale


def frequency_response(
    lin: LinearModel,
    f: ArrayLike,
    output_names: Sequence[str] | str | None = None,
    component: int = 2,
    *,
    method: str = "modal",
) -> np.ndarray:
    """Transfer functions from the driver values ``u`` to output accelerations.

    Parameters
    ----------
    lin : LinearModel
        From :func:`robustmbs.multibody.linearize`, with output points.
    f : array_like, shape (n_f,)
        Frequencies [Hz], >= 0.
    output_names : sequence of str, optional
        Outputs of ``lin`` (default all, in their order).
    component : int
        World component of the acceleration, 0, 1 or 2 (default vertical, z).
    method : {"modal", "direct"}
        ``"modal"`` (default): one eigendecomposition of the state matrix per sample, reused
        at every frequency; ``"direct"``: one batched complex solve of the n_f x n_f dynamic
        stiffness per frequency (the oracle). Samples whose eigenvectors are too ill
        conditioned for the modal form (condition number above 1e10) are always solved
        directly.

    Returns
    -------
    H : ndarray of complex, shape (n_samples, n_f, n_out, n_u)
        ``Y(w) = H(w) U(w)`` [m/s^2 per unit of u], u in ``lin.input_names`` order.

    Notes
    -----
    Fourier convention ``X(w) = int x(t) exp(-i w t) dt``, ``w = 2 pi f``, so ``d/dt -> i w``:

    .. math:: H(w) = (D_z + i w D_v)(K - w^2 M + i w C)^{-1}(B_0 + i w B_1 - w^2 B_2)
              + D_0 + i w D_1 - w^2 D_2 .

    Modal form: with ``A = V diag(lambda) V^{-1}`` the first-order state matrix,
    ``H = Cx V diag(1/(i w - lambda)) V^{-1} (G0 + i w G1 - w^2 G2) + D(w)``, which costs
    ``O(n)`` per sample, frequency and input instead of the direct ``O(n^3)``. On the
    reference vehicle (34 degrees of freedom) with 64 samples and 4 096 frequencies the
    modal form took 0.3 s and the direct solve 5 s on two cores (measured), and both agree to
    about 1e-10 relative, so the modal form is the default.

    Examples
    --------
    >>> import numpy as np
    >>> from robustmbs import multibody as mb
    >>> from robustmbs.models import quarter_car
    >>> asm = quarter_car().model.assemble()
    >>> bm = asm.bind(asm.parameters(1), inputs={"road": mb.Signal(np.zeros(2), dt=1.0)})
    >>> lin = mb.linearize(bm, points={"s": ("sprung", None)})
    >>> H = frequency_response(lin, [0.0, 1.0], ["s"])
    >>> H.shape, round(float(abs(H[0, 0, 0, 0])), 9)
    ((1, 2, 1, 1), 0.0)
    """
    lin = _check_lin(lin)
    ff = _frequencies(f)
    if method not in ("modal", "direct"):
        raise InputError(f"`method` must be 'modal' or 'direct', got {method!r}")
    _, Cx, D = _output_matrices(lin, output_names, component)
    n = lin.n_dof
    return transfer_functions(lin.M, lin.C, lin.K, lin.B, Cx[:, :, :n], Cx[:, :, n:], D, ff,
                              method=method)


def transfer_functions(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    B: np.ndarray,
    Dz: np.ndarray,
    Dv: np.ndarray,
    D: np.ndarray,
    f: ArrayLike,
    *,
    method: str = "modal",
    threads: int = 1,
) -> np.ndarray:
    """Transfer functions of the arrays of a linear model (the engine of :func:`frequency_response`).

    For callers that hold the matrices rather than a :class:`~robustmbs.multibody.LinearModel`
    (a bank of linearised samples at many designs), and that need only some outputs and inputs:
    pass only those rows of ``Dz``, ``Dv``, ``D`` and columns of ``B``, ``D``; the cost of the
    modal evaluation is proportional to their product.

    Parameters
    ----------
    M, C, K : ndarray, shape (S, n, n)
        Mass, damping and stiffness in the independent coordinates z.
    B : ndarray, shape (S, 3, n, n_u)
        Input matrices of u, u', u'' (orders that are all zero cost nothing).
    Dz, Dv : ndarray, shape (S, n_out, n)
        Output rows for z and z'.
    D : ndarray, shape (S, 3, n_out, n_u)
        Feed-through of u, u', u''.
    f : array_like, shape (n_f,)
        Frequencies [Hz], >= 0.
    method : {"modal", "direct"}
        See :func:`frequency_response`.
    threads : int
        Threads over disjoint ranges of samples (numpy's LAPACK and matmul release the GIL);
        the result does not depend on it.

    Returns
    -------
    H : ndarray of complex, shape (S, n_f, n_out, n_u)

    Notes
    -----
    Modal form (module notes): one eigendecomposition ``A = V diag(lambda) V^-1`` of the
    first-order state matrix per sample, then
    ``H(w) = (Cx V) diag(1/(i w - lambda)) (V^-1 G(w)) + D(w)`` with only the requested rows
    ``Cx = [Dz, Dv]`` and columns ``G_k = [0; M^-1 B_k]``: the orders of G are stacked side by
    side so that each block of frequencies is one batched matmul. Samples whose eigenvector
    matrix has a condition number above 1e10 are solved directly, as is every sample with
    ``method="direct"``.

    Examples
    --------
    >>> import numpy as np
    >>> M, C, K = np.eye(1)[None], 0.2 * np.eye(1)[None], np.eye(1)[None]
    >>> B = np.zeros((1, 3, 1, 1)); B[0, 0] = 1.0      # z'' + 0.2 z' + z = u
    >>> Dz, Dv, D = np.ones((1, 1, 1)), np.zeros((1, 1, 1)), np.zeros((1, 3, 1, 1))
    >>> H = transfer_functions(M, C, K, B, Dz, Dv, D, [0.0])
    >>> complex(np.round(H[0, 0, 0, 0], 12))
    (1+0j)
    """
    ff = _frequencies(f)
    if method not in ("modal", "direct"):
        raise InputError(f"`method` must be 'modal' or 'direct', got {method!r}")
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InputError(f"`threads` must be an integer >= 1, got {threads!r}")
    S = M.shape[0]
    # a thread per at least _MIN_THREAD_SAMPLES samples: below that the split costs more than it saves
    n_thr = max(1, min(int(threads), S // _MIN_THREAD_SAMPLES))
    if n_thr == 1:
        return _transfer(M, C, K, B, Dz, Dv, D, ff, method)
    from concurrent.futures import ThreadPoolExecutor

    cuts = np.linspace(0, S, n_thr + 1).round().astype(int)
    parts = [slice(int(a), int(b)) for a, b in itertools.pairwise(cuts)]
    with ThreadPoolExecutor(n_thr) as ex:
        out = list(ex.map(lambda sl: _transfer(M[sl], C[sl], K[sl], B[sl], Dz[sl], Dv[sl], D[sl], ff, method),
                          parts))
    return np.concatenate(out, axis=0)


def state_matrix(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First-order state matrix ``A = [[0, I], [-M^-1 K, -M^-1 C]]`` (S, 2n, 2n) of
    ``x = [z, z']`` and ``M^-1`` (S, n, n), for ``M, C, K`` of shape (S, n, n)."""
    n = M.shape[-1]
    Minv = np.linalg.inv(M)
    A = np.zeros((M.shape[0], 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -Minv @ K
    A[:, n:, n:] = -Minv @ C
    return A, Minv


def _transfer(M, C, K, B, Dz, Dv, D, ff, method):
    S, n = M.shape[0], M.shape[-1]
    n_out, nu = Dz.shape[1], B.shape[-1]
    s = 2j * np.pi * ff
    powers = np.stack([np.ones_like(s), s, s * s])  # (3, n_f): 1, i w, -w^2
    used = [k for k in range(3) if np.any(D[:, k] != 0)]
    H = np.zeros((S, ff.size, n_out, nu), dtype=complex)
    for k in used:
        H += powers[k, None, :, None, None] * D[:, None, k]
    direct = np.ones(S, dtype=bool) if method == "direct" else np.zeros(S, dtype=bool)
    if method == "modal":
        A, Minv = state_matrix(M, C, K)
        orders = [k for k in range(3) if np.any(B[:, k] != 0)]
        lam, V = np.linalg.eig(A)
        Vi, bad = _inverse_if_well_conditioned(V)
        direct |= bad
        # V^-1 G_k = V^-1[:, n:] M^-1 B_k: only the velocity half of V^-1 meets G
        MB = np.concatenate([Minv @ B[:, k] for k in orders], axis=-1) if orders else np.zeros((S, n, 0))
        W = Vi[:, :, n:] @ MB  # (S, N, n_orders * n_u)
        CV = np.concatenate([Dz, Dv], axis=-1) @ V  # (S, o, N)
        # (S, N, o * n_orders * n_u): each block of frequencies is one matmul R @ CVW
        CVW = (CV[:, :, :, None] * W[:, None, :, :]).transpose(0, 2, 1, 3).reshape(S, 2 * n, -1)
        # frequencies per block: bounds the (S, block, N) complex work array to ~64 MB
        block = max(8, min(_BLOCK, _BLOCK_ELEMENTS // max(1, S * 2 * n)))
        for lo in range(0, ff.size, block):
            sl = slice(lo, lo + block)
            R = 1.0 / (s[None, sl, None] - lam[:, None, :])  # (S, b, N)
            Hb = (R @ CVW).reshape(S, -1, n_out, len(orders), nu)
            for j, k in enumerate(orders):
                H[:, sl] += powers[k, sl, None, None] * Hb[:, :, :, j]
    idx = np.flatnonzero(direct)
    if idx.size:
        Mi, Ci, Ki, Bi = M[idx], C[idx], K[idx], B[idx].astype(complex)
        Dzi, Dvi = Dz[idx], Dv[idx]
        for j, sj in enumerate(s):  # one batched solve per frequency, all samples at once
            Z = np.linalg.solve(Ki + sj * Ci + sj * sj * Mi, Bi[:, 0] + sj * Bi[:, 1] + sj * sj * Bi[:, 2])
            H[idx, j] += (Dzi + sj * Dvi) @ Z
    return H


def transfer_functions_rank_update(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    B: np.ndarray,
    Dz: np.ndarray,
    Dv: np.ndarray,
    D: np.ndarray,
    f: ArrayLike,
    *,
    dC: np.ndarray,
    scales: ArrayLike,
    dDv: np.ndarray | None = None,
    threads: int = 1,
) -> np.ndarray:
    """Transfer functions of a family ``C + a dC`` of dampings: one modal form, low-rank updates.

    The transfer functions of :func:`transfer_functions` for each model
    ``(M, C + a_j dC, K, B, Dz, Dv + a_j dDv, D)``, ``a_j`` in ``scales``, from a single
    eigendecomposition per sample (at ``a = 0``) and the Woodbury identity: when ``dC`` has
    a low rank r (four suspension dampers: r = 4), each frequency and scale costs an r x r
    solve instead of a 2 n x 2 n eigendecomposition per scale. Exact (no approximation in
    ``a``): it agrees with :func:`transfer_functions` at each ``C + a_j dC`` to rounding.

    Parameters
    ----------
    M, C, K : ndarray, shape (S, n, n)
        Mass, damping (at ``a = 0``) and stiffness in the independent coordinates z.
    B : ndarray, shape (S, 3, n, n_u)
        Input matrices of u, u', u''.
    Dz, Dv : ndarray, shape (S, n_out, n)
        Output rows for z and z' (``Dv`` at ``a = 0``).
    D : ndarray, shape (S, 3, n_out, n_u)
        Feed-through of u, u', u''.
    f : array_like, shape (n_f,)
        Frequencies [Hz], >= 0.
    dC : ndarray, shape (S, n, n)
        Change of the damping per unit of ``a`` (any matrix; its numerical rank is used).
    scales : array_like, shape (n_a,)
        The values ``a_j`` (for a damper coefficient: ``d - d_ref`` [N s/m] with ``dC`` per
        N s/m).
    dDv : ndarray, shape (S, n_out, n), optional
        Change of ``Dv`` per unit of ``a`` (default zero).
    threads : int
        Threads over disjoint ranges of samples; the result does not depend on it.

    Returns
    -------
    H : ndarray of complex, shape (S, n_a, n_f, n_out, n_u)
        ``H[:, j]`` is :func:`transfer_functions` of the model at ``a_j``.

    Notes
    -----
    First-order form (module notes) with ``A = V diag(lambda) V^-1`` at ``a = 0``. With the
    thin factorisation ``dC = P Q^T`` (an SVD, r columns), the change of the state matrix is
    ``a U W^T``, ``U = [0; -M^-1 P]``, ``W = [0; Q]`` (the damping enters the velocity rows
    only), and ``Cx(a) = Cx + a [0, dDv]``. With ``R = (sI - A)^-1 = V diag(1/(s - lambda)) V^-1``
    the Woodbury identity gives

    .. math:: (sI - A - a U W^T)^{-1} = R + a R U (I_r - a W^T R U)^{-1} W^T R ,

    written in the form without ``S^{-1}`` so that ``a = 0`` and numerically zero singular
    values are harmless. Per sample the products ``Cx V``, ``W^T V``, ``V^-1 G``, ``V^-1 U``
    are formed once; per frequency the small matrices ``Cx R G``, ``Cx R U``, ``W^T R G``,
    ``W^T R U`` (and their ``dDv`` counterparts) come from one batched matmul, and per scale
    only an r x r solve with partial pivoting remains (compiled):

    .. math:: H(a) = Cx R G + a\\,dCx R G + a (Cx R U + a\\,dCx R U)(I_r - a W^T R U)^{-1} W^T R G + D(s).

    Samples whose eigenvector matrix at ``a = 0`` has a condition number above 1e10 are
    evaluated by :func:`transfer_functions` at each scale instead.

    References
    ----------
    M. A. Woodbury, *Inverting modified matrices*, Memorandum Report 42, Statistical Research
    Group, Princeton University, 1950. W. W. Hager, Updating the inverse of a matrix, *SIAM
    Review* 31 (1989) 221-239.

    Examples
    --------
    >>> import numpy as np
    >>> M, C, K = np.eye(1)[None], 0.2 * np.eye(1)[None], np.eye(1)[None]
    >>> B = np.zeros((1, 3, 1, 1)); B[0, 0] = 1.0      # z'' + (0.2 + a) z' + z = u
    >>> Dz, Dv, D = np.ones((1, 1, 1)), np.zeros((1, 1, 1)), np.zeros((1, 3, 1, 1))
    >>> H = transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, [1 / (2 * np.pi)],
    ...                                    dC=np.eye(1)[None], scales=[0.0, 0.8])
    >>> np.round(H[0, :, 0, 0, 0], 12).tolist()          # 1 / (i (0.2 + a))
    [-5j, -1j]
    """
    ff = _frequencies(f)
    a = as_finite_array("scales", scales)
    if a.ndim != 1 or a.size < 1:
        raise InputError(f"`scales` must be a 1-D array of at least one value, got shape {a.shape}")
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InputError(f"`threads` must be an integer >= 1, got {threads!r}")
    dC = np.asarray(dC, dtype=float)
    if dC.shape != np.shape(C):
        raise InputError(f"`dC` must have the shape of `C` {np.shape(C)}, got {dC.shape}")
    if not np.all(np.isfinite(dC)):
        raise InputError("`dC` must be finite, got non-finite values")
    if dDv is not None:
        dDv = np.asarray(dDv, dtype=float)
        if dDv.shape != np.shape(Dv):
            raise InputError(f"`dDv` must have the shape of `Dv` {np.shape(Dv)}, got {dDv.shape}")
        if not np.all(np.isfinite(dDv)):
            raise InputError("`dDv` must be finite, got non-finite values")
        if not np.any(dDv):
            dDv = None
    S = M.shape[0]
    n_thr = max(1, min(int(threads), S // _MIN_THREAD_SAMPLES_UPDATE))

    def part(sl: slice) -> np.ndarray:
        return _transfer_rank_update(M[sl], C[sl], K[sl], B[sl], Dz[sl], Dv[sl], D[sl], ff, dC[sl],
                                     None if dDv is None else dDv[sl], a)

    if n_thr == 1:
        return part(slice(0, S))
    from concurrent.futures import ThreadPoolExecutor

    cuts = np.linspace(0, S, n_thr + 1).round().astype(int)
    with ThreadPoolExecutor(n_thr) as ex:
        out = list(ex.map(part, [slice(int(lo), int(hi)) for lo, hi in itertools.pairwise(cuts)]))
    return np.concatenate(out, axis=0)


@numba.njit(cache=False, nogil=True, error_model="numpy")
def _woodbury_scales(Hm, dHm, CU, dCU, WU, WG, a, out):  # pragma: no cover - compiled
    """``out[b, j] = Hm + a_j dHm + a_j (CU + a_j dCU) (I - a_j WU)^-1 WG`` for each batch row b.

    The row side ``Z = (CU + a dCU) (I - a WU)^-1`` is solved (n_out <= n_u right-hand sides),
    as ``(I - a WU)^T Z^T = (CU + a dCU)^T`` by Gaussian elimination with partial pivoting on
    ``|re| + |im|`` (LAPACK's getrf/getrs choice); a singular system (an undamped mode at that
    frequency) gives inf/nan, as the direct solve does.
    """
    nb, o, m = Hm.shape
    r = WU.shape[1]
    T = np.empty((r, r), dtype=np.complex128)
    Z = np.empty((r, o), dtype=np.complex128)
    for b in range(nb):
        for j in range(a.size):
            t = a[j]
            for p in range(r):
                for q in range(r):
                    T[p, q] = -t * WU[b, q, p]
                T[p, p] += 1.0
                for q in range(o):
                    Z[p, q] = CU[b, q, p] + t * dCU[b, q, p]
            for k in range(r):
                piv = k
                big = abs(T[k, k].real) + abs(T[k, k].imag)
                for p in range(k + 1, r):
                    v = abs(T[p, k].real) + abs(T[p, k].imag)
                    if v > big:
                        big = v
                        piv = p
                if piv != k:
                    for q in range(r):
                        tmp = T[k, q]
                        T[k, q] = T[piv, q]
                        T[piv, q] = tmp
                    for q in range(o):
                        tmp = Z[k, q]
                        Z[k, q] = Z[piv, q]
                        Z[piv, q] = tmp
                inv = 1.0 / T[k, k]
                T[k, k] = inv
                for p in range(k + 1, r):
                    lk = T[p, k] * inv
                    for q in range(k + 1, r):
                        T[p, q] -= lk * T[k, q]
                    for q in range(o):
                        Z[p, q] -= lk * Z[k, q]
            for k in range(r - 1, -1, -1):
                for q in range(o):
                    acc = Z[k, q]
                    for p in range(k + 1, r):
                        acc -= T[k, p] * Z[p, q]
                    Z[k, q] = acc * T[k, k]
            for p in range(o):
                for q in range(m):
                    acc = 0j
                    for k in range(r):
                        acc += Z[k, p] * WG[b, k, q]
                    out[b, j, p, q] = Hm[b, p, q] + t * (dHm[b, p, q] + acc)


def _thin_factors(dC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``dC = P Q^T`` with r columns (the largest numerical rank over the samples): (S, n, r) each.

    Singular values below ``_RANK_TOL`` of the largest are numerically zero; the r kept per
    sample include them where that sample's rank is lower (kept rather than dropped: exact).
    """
    Us, sv, Vt = np.linalg.svd(dC)
    top = sv[:, :1]
    rank = np.sum(sv > _RANK_TOL * np.where(top > 0, top, np.inf), axis=1)
    r = int(rank.max()) if rank.size else 0
    return Us[:, :, :r] * sv[:, None, :r], np.swapaxes(Vt[:, :r, :], 1, 2)


def _transfer_rank_update(M, C, K, B, Dz, Dv, D, ff, dC, dDv, a):
    S, n = M.shape[0], M.shape[-1]
    N = 2 * n
    n_out, nu = Dz.shape[1], B.shape[-1]
    s = 2j * np.pi * ff
    powers = np.stack([np.ones_like(s), s, s * s])
    H = np.zeros((S, a.size, ff.size, n_out, nu), dtype=complex)
    if S == 0:
        return H
    P, Q = _thin_factors(dC)
    r = P.shape[-1]
    A, Minv = state_matrix(M, C, K)
    lam, V = np.linalg.eig(A)
    Vi, bad = _inverse_if_well_conditioned(V)
    orders = [k for k in range(3) if np.any(B[:, k] != 0)]
    feed = [k for k in range(3) if np.any(D[:, k] != 0)]
    mo = len(orders) * nu
    MB = np.concatenate([Minv @ B[:, k] for k in orders], axis=-1) if orders else np.zeros((S, n, 0))
    Vv = Vi[:, :, n:]  # only the velocity half of V^-1 meets G and U
    right = np.concatenate([Vv @ MB, -(Vv @ (Minv @ P))], axis=-1)  # (S, N, mo + r): V^-1 G, V^-1 U
    rows = [np.concatenate([Dz, Dv], axis=-1) @ V, np.swapaxes(Q, 1, 2) @ V[:, n:]]  # Cx V, W^T V
    if dDv is not None:
        rows.append(dDv @ V[:, n:])  # [0, dDv] V
    left = np.concatenate(rows, axis=1)  # (S, L, N)
    L, Rr = left.shape[1], right.shape[-1]
    # (S, N, L * Rr): each block of frequencies is one matmul with diag(1/(s - lambda))
    LR = (left[:, :, :, None] * right[:, None, :, :]).transpose(0, 2, 1, 3).reshape(S, N, L * Rr)
    block = max(1, min(_BLOCK, _BLOCK_ELEMENTS // max(1, S * L * Rr)))
    good = np.flatnonzero(~bad)
    for lo in range(0, ff.size, block):
        sl = slice(lo, lo + block)
        fb = s[sl].size
        Y = (1.0 / (s[None, sl, None] - lam[good, None, :]) @ LR[good]).reshape(good.size, fb, L, Rr)

        def by_order(Z: np.ndarray, sl: slice = sl) -> np.ndarray:
            """Sum over the orders k of s^k Z[..., k-th block of n_u columns]."""
            out = np.zeros((*Z.shape[:-1], nu), dtype=complex)
            for j, k in enumerate(orders):
                out += powers[k, sl, None, None] * Z[..., j * nu : (j + 1) * nu]
            return out

        Hm = by_order(Y[:, :, :n_out, :mo])
        for k in feed:
            Hm += powers[k, sl, None, None] * D[good, None, k]
        WG = by_order(Y[:, :, n_out : n_out + r, :mo])
        CU = Y[:, :, :n_out, mo:]
        WU = Y[:, :, n_out : n_out + r, mo:]
        if dDv is not None:
            dHm, dCU = by_order(Y[:, :, n_out + r :, :mo]), Y[:, :, n_out + r :, mo:]
        else:
            dHm, dCU = np.zeros_like(Hm), np.zeros_like(CU)
        nb = good.size * fb
        res = np.empty((nb, a.size, n_out, nu), dtype=complex)
        _woodbury_scales(
            *(np.ascontiguousarray(x.reshape(nb, *x.shape[2:])) for x in (Hm, dHm, CU, dCU, WU, WG)),
            np.ascontiguousarray(a, dtype=np.float64), res,
        )
        H[good, :, sl] = res.reshape(good.size, fb, a.size, n_out, nu).transpose(0, 2, 1, 3, 4)
    for i in np.flatnonzero(bad):  # rare: no trusted modal form at a = 0; each scale on its own
        for j, aj in enumerate(a):
            H[i, j] = _transfer(M[i : i + 1], C[i : i + 1] + aj * dC[i : i + 1], K[i : i + 1], B[i : i + 1],
                                Dz[i : i + 1], Dv[i : i + 1] + (0.0 if dDv is None else aj * dDv[i : i + 1]),
                                D[i : i + 1], ff, "modal")[0]
    return H


def delayed_inputs_psd_matrix(
    f: ArrayLike, psd: ArrayLike, *, delay: float, n_tracks: int = 2
) -> np.ndarray:
    """Cross-spectral matrix of ``[front tracks..., rear tracks...]``, rear = front delayed.

    Parameters
    ----------
    f : array_like, shape (n_f,)
        Frequencies [Hz], >= 0.
    psd : array_like, shape (n_f,)
        One-sided PSD of every (independent) track at ``f`` [m^2/Hz].
    delay : float
        Delay ``tau = L / V`` of the rear wheels [s], >= 0.
    n_tracks : int
        Independent tracks (2: inputs ordered [FL, FR, RL, RR]).

    Returns
    -------
    ndarray of complex, shape (n_f, 2 n_tracks, 2 n_tracks)
        ``S_in[f, i, j]`` in the convention of
        :func:`robustmbs.stochastic.wheel_psd_matrix` (which builds the same matrix from an
        ISO 8608 road): ``S_ij = lim (2/T) E{conj(X_i) X_j}``, so that
        ``S_y = conj(H) S_in H^T``.

    Notes
    -----
    ``x_rear(t) = x_front(t - tau)`` gives ``X_rear(w) = exp(-i w tau) X_front(w)``, hence
    ``S_{front,rear} = S exp(-i w tau)`` and ``S_{rear,front} = S exp(+i w tau)``.

    Examples
    --------
    >>> S = delayed_inputs_psd_matrix([0.0, 1.0], [1.0, 1.0], delay=0.25)
    >>> S.shape, complex(np.round(S[1, 0, 2], 12))
    ((2, 4, 4), -1j)
    """
    ff = _frequencies(f)
    p = as_finite_array("psd", psd, (ff.size,))
    if np.any(p < 0):
        raise InputError(f"`psd` must be >= 0 (a PSD), got min {float(p.min())!r}")
    tau = check_nonnegative("delay", delay, "s")
    if isinstance(n_tracks, bool) or not isinstance(n_tracks, (int, np.integer)) or n_tracks < 1:
        raise InputError(f"`n_tracks` must be an integer >= 1, got {n_tracks!r}")
    m = int(n_tracks)
    shift = np.exp(-2j * np.pi * ff * tau)
    out = np.zeros((ff.size, 2 * m, 2 * m), dtype=complex)
    for i in range(m):
        out[:, i, i] = p
        out[:, m + i, m + i] = p
        out[:, i, m + i] = p * shift
        out[:, m + i, i] = p * np.conj(shift)
    return out


def _psd_from_h(H: np.ndarray, S_in: np.ndarray) -> np.ndarray:
    """``diag(conj(H) S_in H^T)``: (S, n_f, o, u), (n_f | S n_f, u, u) -> (S, o, n_f)."""
    sub = "fij" if S_in.ndim == 3 else "sfij"
    Sy = np.einsum(f"sfoi,{sub},sfoj->sof", np.conj(H), S_in, H, optimize=True)
    return np.maximum(Sy.real, 0.0)


def psd_frequency_domain(
    lin: LinearModel,
    f: ArrayLike,
    S_in: ArrayLike,
    output_names: Sequence[str] | str | None = None,
    component: int = 2,
    *,
    method: str = "modal",
) -> ResponsePSD:
    """Response PSDs of a linear model to stationary inputs: ``S_y = conj(H) S_in H^T``.

    Parameters
    ----------
    lin : LinearModel
        With output points (:func:`robustmbs.multibody.linearize`).
    f : array_like, shape (n_f,)
        Frequencies [Hz].
    S_in : array_like of complex, shape (n_f, n_u, n_u) or (n_samples, n_f, n_u, n_u)
        One-sided cross-spectral matrix of the driver values, in ``lin.input_names`` order,
        in the convention of :func:`robustmbs.stochastic.wheel_psd_matrix` /
        :func:`delayed_inputs_psd_matrix` [unit^2/Hz].
    output_names : sequence of str, optional
        Outputs (default all).
    component : int
        World component of the acceleration (default 2, vertical).
    method : {"modal", "direct"}
        See :func:`frequency_response`.

    Returns
    -------
    ResponsePSD
        ``psd`` (n_samples, n_out, n_f); a sample whose linear model is unstable gets status 2
        and NaN rows (a PSD of an unstable system does not exist).

    Notes
    -----
    With ``Y = H U`` and ``S_ij = lim (2/T) E{conj(U_i) U_j}``,
    ``S_y,pp = sum_ij conj(H_pi) S_ij H_pj`` (Bendat & Piersol, multiple-input systems). No
    time integration and no estimation error: exact for the linearised model.

    References
    ----------
    J. S. Bendat, A. G. Piersol, *Random Data*, 4th ed., Wiley, 2010, ch. 7.

    Examples
    --------
    >>> import numpy as np
    >>> from robustmbs import multibody as mb
    >>> from robustmbs.models import quarter_car
    >>> asm = quarter_car().model.assemble()
    >>> bm = asm.bind(asm.parameters(2), inputs={"road": mb.Signal(np.zeros(2), dt=1.0)})
    >>> lin = mb.linearize(bm, points={"s": ("sprung", None)})
    >>> f = np.linspace(0.5, 20.0, 40)
    >>> r = psd_frequency_domain(lin, f, np.full((40, 1, 1), 1e-4 + 0j), ["s"])
    >>> r.psd.shape, r.method
    ((2, 1, 40), 'frequency')
    """
    lin = _check_lin(lin)
    ff = _frequencies(f)
    names, _, _ = _output_matrices(lin, output_names, component)
    S, nu = lin.M.shape[0], lin.B.shape[-1]
    Sin = np.asarray(S_in)
    if Sin.shape not in ((ff.size, nu, nu), (S, ff.size, nu, nu)):
        raise InputError(
            f"`S_in` must have shape (n_f, n_u, n_u) = {(ff.size, nu, nu)} or "
            f"(n_samples, n_f, n_u, n_u), got {Sin.shape}"
        )
    Sin = Sin.astype(complex)
    if not np.all(np.isfinite(Sin)):
        raise InputError("`S_in` must be finite, got non-finite values")
    H = frequency_response(lin, ff, names, component, method=method)
    psd = _psd_from_h(H, Sin)
    lam = np.linalg.eigvals(lin.state_matrix())
    bad = _unstable(lam)
    status = np.where(bad, STATUS_UNSTABLE, STATUS_OK).astype(np.int8)
    psd[bad] = np.nan
    msgs = tuple(
        f"sample {s}: the linearised model is unstable (max Re(lambda) = "
        f"{lam[s].real.max():.3g} 1/s): no stationary response; check its parameters"
        if bad[s] else ""
        for s in range(S)
    )
    return ResponsePSD(
        f=ff, psd=psd, output_names=names, status=status, message=msgs, method="frequency",
        settings={"component": component, "transfer": method},
    )
