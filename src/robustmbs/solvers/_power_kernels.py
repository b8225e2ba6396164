"""Compiled kernels of :mod:`._power`: modal blocks per sample, the weighted power, the family.

Layout: every per-frequency quantity is stored with the frequency axis last and real and
imaginary parts in separate arrays, so that the innermost loops run over contiguous
frequencies and vectorise (SIMD); the few small matrices (outputs x inputs, r x r) are
outer loops. Nothing here validates input: :mod:`._power` does, once, at the boundary.

The modal form of a sample comes from LAPACK called directly (scipy's ``cython_lapack``
exports) through a small intrinsic that takes the routine's address as an argument:
numba's own ``np.linalg.eig`` refuses real matrices with complex eigenvalues, and a ctypes
function pointer held as a global would make every kernel uncachable (numba warns, and the
tests turn warnings into errors); an address baked in as a constant would be stale in the
next process. The addresses travel together in :data:`LAPACK`.

Two routes give the same quantities (``R V`` and ``V^-1 G``, see :func:`_modal_schur`):
the default, a real Schur form that carries only the rows ``[R; G^T]`` through the QR
iteration (``dgebal`` scaling, ``dgehrd``, ``dormhr``, ``dlahqr``, ``dtrevc``, then a block
back-substitution), and ``dgeev`` with a dense inverse, the fallback where ``dlahqr`` does
not converge (and the route :data:`ROUTE_DGEEV` forces, for comparisons).
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import get_cython_function_address, intrinsic


def _lapack(name: str) -> int:
    return get_cython_function_address("scipy.linalg.cython_lapack", name)


#: Address of LAPACK's ``dgeev`` in scipy (LP64 ``int``).
DGEEV = _lapack("dgeev")
#: Addresses the kernels take, in this order: dgeev, dgebal, dgehrd, dormhr, dlahqr, dtrevc.
LAPACK = tuple(_lapack(name) for name in ("dgeev", "dgebal", "dgehrd", "dormhr", "dlahqr", "dtrevc"))

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

#: Status of a sample's modal form: usable, or to be solved directly (and why).
MODAL_OK = 0
MODAL_ILL_CONDITIONED = 1
MODAL_FAILED = 2
#: The Schur route did not converge (dlahqr's INFO > 0): the kernel goes on with dgeev.
_SCHUR_FAILED = -1

#: Modal routes: the Schur form (default; dgeev where dlahqr fails), or dgeev only.
ROUTE_SCHUR = 0
ROUTE_DGEEV = 1


@intrinsic
def _call(typingctx, fn, args):  # pragma: no cover - compiled
    """``fn(p_0, ..., p_k)`` for a C function of pointer arguments returning void: ``fn`` is
    its address, ``args`` a tuple of arrays whose data pointers are passed.

    Arrays, not their ``.ctypes.data``: numba frees an array after its last use in the
    code, and an address taken before the call does not count as one; passed here, every
    buffer is an argument of the call and alive through it (a buffer freed early and
    reused by the next small allocation is how LAPACK once read a zeroed SIDE).
    """
    # contiguous arrays only: LAPACK reads a strided view's data pointer as dense storage
    if not (isinstance(fn, types.Integer) and isinstance(args, types.BaseTuple)
            and all(isinstance(a, types.Array) and a.layout in ("C", "F") for a in args)):
        return None
    sig = types.void(fn, args)

    def codegen(context, builder, signature, llargs):
        tys = signature.args[1]
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [i8p] * len(tys))
        f = builder.inttoptr(llargs[0], fnty.as_pointer())
        ptrs = []
        for ty, val in zip(tys, cgutils.unpack_tuple(builder, llargs[1], len(tys)), strict=True):
            ptrs.append(builder.bitcast(context.make_array(ty)(context, builder, val).data, i8p))
        builder.call(f, ptrs)
        return context.get_dummy_value()

    return sig, codegen


#: The two one-line argument helpers below are inlined by numba (before typing): called with
#: constants (``_char(78)``, ``_i32(0)``) they were otherwise compiled once per value
#: (``Literal[int](78)``), eight specialisations of one-liners (benchmarks/bench_compile.py).
_JIT_INLINE = {**_JIT, "inline": "always"}


@numba.njit(**_JIT_INLINE)
def _i32(v):  # pragma: no cover - compiled
    """A LAPACK integer (or LOGICAL) argument."""
    return np.array([v], np.int32)


@numba.njit(**_JIT_INLINE)
def _char(code):  # pragma: no cover - compiled
    """A LAPACK CHARACTER*1 argument, by its ASCII code."""
    return np.array([code], np.uint8)


@numba.njit(**_JIT)
def _dgeev(at, dgeev):  # pragma: no cover - compiled
    """Eigenvalues and right eigenvectors of the real matrix whose transpose is ``at`` (a
    C-ordered transpose is the Fortran order LAPACK reads; ``at`` is overwritten).

    Returns ``wr, wi, vt, info``: ``vt[k]`` is LAPACK's k-th column of V (a complex pair
    k, k+1 is stored as its real and imaginary parts, the one with ``wi > 0`` first).
    """
    n = at.shape[0]
    wr = np.empty(n)
    wi = np.empty(n)
    vt = np.empty((n, n))
    vl = np.empty(1)
    ni = _i32(n)
    lw = 8 * n  # >= 4 n, LAPACK's minimum with eigenvectors; 8 n lets dhseqr block
    work = np.empty(lw)
    info = _i32(0)
    _call(dgeev, (_char(78), _char(86), ni, at, ni, wr, wi, vl, _i32(1), vt, ni, work, _i32(lw), info))  # N, V
    return wr, wi, vt, info[0]


@numba.njit(**_JIT)
def _state_t(X, n):  # pragma: no cover - compiled
    """``A^T`` (C-ordered: LAPACK's column-major A) of ``A = [[0, I], [-X_K, -X_C]]``,
    ``X = M^-1 [K, C, ...]``."""
    at = np.zeros((2 * n, 2 * n))
    for i in range(n):
        at[n + i, i] = 1.0
        for j in range(n):
            at[j, n + i] = -X[i, j]
            at[n + j, n + i] = -X[i, n + j]
    return at


@numba.njit(**_JIT)
def _modal_dgeev(X, Rz, Rv, max_cond, dgeev):  # pragma: no cover - compiled
    """``(status, wr, wi, RV, Y)`` of :func:`_modal_schur` by ``dgeev`` and a dense inverse."""
    n = Rz.shape[1]
    N = 2 * n
    e1 = np.empty(0)
    e2 = np.empty((0, 0))
    wr, wi, vt, info = _dgeev(_state_t(X, n), dgeev)
    if info != 0:
        return MODAL_FAILED, e1, e1, e2, e2
    # V^-1 through V^T (= vt, C-ordered); the 1-norm condition number ||V||_1 ||V^-1||_1
    # flags defective or nearly defective eigenvalues, where the modal form would lose
    # accuracy. V is LAPACK's real storage of the eigenvectors (a conjugate pair as its real
    # and imaginary parts): a real similarity of the complex V by 2 x 2 blocks, whose
    # condition number is the complex one's within a factor of 2.
    try:
        vit = np.linalg.inv(vt)  # (V^T)^-1 = (V^-1)^T
    except Exception:  # singular V: no modal form
        return MODAL_ILL_CONDITIONED, wr, wi, e2, e2
    nv = 0.0
    ni = 0.0
    for k in range(N):
        a = 0.0
        b = 0.0
        for i in range(N):
            a += abs(vt[k, i])  # column k of V
            b += abs(vit[k, i])  # column k of V^-1 (row k of its transpose)
        nv = max(nv, a)
        ni = max(ni, b)
    if not (nv * ni <= max_cond):
        return MODAL_ILL_CONDITIONED, wr, wi, e2, e2
    # rows of V^-1 on the inputs' columns: only the velocity half of V^-1 meets G and U
    right = np.ascontiguousarray(X[:, 2 * n :])  # (n, no nu + r): M^-1 B_k..., M^-1 P
    vv = np.ascontiguousarray(vit[n:, :].T)  # (N, n): V^-1[:, n:]
    Y = np.dot(vv, right)  # (N, no nu + r)
    # rows R V = Rz V[:n] + Rv V[n:]
    RV = np.dot(Rz, np.ascontiguousarray(vt[:, :n].T)) + np.dot(Rv, np.ascontiguousarray(vt[:, n:].T))
    return MODAL_OK, wr, wi, RV, Y


@numba.njit(**_JIT)
def _modal_schur(X, Rz, Rv, max_cond, lapack):  # pragma: no cover - compiled
    """``R V`` and ``V^-1 G`` of the state matrix from its real Schur form, never forming V.

    ``X = M^-1 [K, C, B_k..., P]`` (n, 2 n + c), ``R = [Rz, Rv]`` (Lr, 2 n) and
    ``G = [0; X[:, 2n:]]`` (2 n, c). Returns ``(status, wr, wi, RV, Y)``: the eigenvalues
    ``wr + i wi`` (a conjugate pair as k, k + 1 with ``wi[k] > 0``), ``RV = R V`` (Lr, 2 n)
    and ``Y = V^-1 G`` (2 n, c) in LAPACK's real storage of the eigenvectors (a pair as the
    real and imaginary parts of the one with ``wi > 0``), the quantities of ``dgeev``'s
    route up to the scaling of each eigenvector, which the residues ``(R v_k)(V^-1 G)_k``
    do not see. ``status``: MODAL_OK, MODAL_ILL_CONDITIONED, or _SCHUR_FAILED where
    ``dlahqr`` does not converge (use :func:`_modal_dgeev`).

    Notes
    -----
    ``dgebal`` (scaling only) gives ``A_b = D^-1 A D`` with D a diagonal of powers of 2, so
    ``R (sI - A)^-1 G = (R D) (sI - A_b)^-1 (D^-1 G)`` exactly; then ``dgehrd``
    ``A_b = Q H Q^T``, ``dormhr`` the m = Lr + c rows ``Z = [R D; (D^-1 G)^T] Q``, and
    ``dlahqr`` ``H = Zs T Zs^T`` with ``Z <- Z Zs`` on those m rows only, so that with
    ``U = Q Zs`` (orthogonal), ``Z = [R D U; (U^T D^-1 G)^T]``. ``dtrevc`` gives the
    eigenvectors W of T (``T W = W Lambda``), block upper triangular (2 x 2 diagonal blocks
    at pairs); with ``V_b = U W`` the eigenvectors of ``A_b``, ``R D V_b = (R D U) W`` and
    ``V_b^-1 D^-1 G = W^-1 (U^T D^-1 G)`` by block back-substitution. The cost is about
    that of ``dgeev``'s QR iteration on m rows instead of 2 n, and no dense inverse.

    Condition number: the modal form is computed in the balanced basis, so the one that
    bounds its error is that of ``V_b``; ``cond_2(V_b) = cond_2(W)`` (U orthogonal), with
    W's columns scaled to unit 2-norm as ``dgeev`` scales V's. The check uses the 1-norm
    ``||W||_1 ||W^-1||_1`` (within a factor 2 n of ``cond_2``), against the threshold
    ``dgeev``'s route applies to ``||V||_1 ||V^-1||_1``; ``V = D V_b`` there, whose
    condition number can differ from ``V_b``'s by up to ``max(D) / min(D)``.

    ``dlahqr``'s documentation asks for ``IHIZ >= IHI``: here ``IHIZ = m`` (the rows carried),
    which its reference implementation (the one scipy's OpenBLAS ships) allows, as it
    touches Z only in rows ``ILOZ..IHIZ``, columns ``ILO..IHI``. Z is allocated N x N
    (``LDZ = N``, as documented) so that an implementation that ignored IHIZ would do more
    work, not write outside the buffer; one that refused it (INFO < 0) sends the sample to
    ``dgeev``. The tests compare this route with ``dgeev``'s and with a direct solve.
    """
    dgebal = lapack[1]
    dgehrd = lapack[2]
    dormhr = lapack[3]
    dlahqr = lapack[4]
    dtrevc = lapack[5]
    n = Rz.shape[1]
    N = 2 * n
    nr = Rz.shape[0]
    c = X.shape[1] - 2 * n
    m = nr + c
    e1 = np.empty(0)
    e2 = np.empty((0, 0))
    at = _state_t(X, n)  # Fortran A
    # Z as Fortran (m, N) with LDZ = N (rows m..N-1 unused, zero), i.e. C-ordered
    # zt[j, i] = Z[i, j]: LDZ >= N as dlahqr documents, so that even an implementation that
    # updated every row would stay inside the buffer (see Notes)
    zt = np.zeros((N, N))
    for j in range(n):
        for i in range(nr):
            zt[j, i] = Rz[i, j]
            zt[n + j, i] = Rv[i, j]
        for q in range(c):
            zt[n + j, nr + q] = X[j, 2 * n + q]
    nN = _i32(N)
    one = _i32(1)
    nm = _i32(m)
    info = _i32(0)
    # balancing by scaling only: it is what restores dgeev's accuracy here (the state
    # matrix's blocks differ by ~ |lambda|^2); permutations would only isolate eigenvalues
    # the QR iteration finds anyway, at the cost of ILO/IHI bookkeeping
    d = np.empty(N)
    _call(dgebal, (_char(83), nN, at, nN, _i32(0), _i32(0), d, info))  # "S"
    if info[0] != 0:
        return _SCHUR_FAILED, e1, e1, e2, e2
    for j in range(N):
        for i in range(nr):
            zt[j, i] *= d[j]  # R D: the columns of R
        for i in range(nr, m):
            zt[j, i] /= d[j]  # D^-1 G: the rows of G (powers of 2: exact)
    # dgehrd and dormhr block with NB <= NBMAX = 64 and a T of TSIZE = 65 * 64 = 4160
    # (LAPACK 3.x): their optimal LWORK is at most 64 max(N, m) + 4160 (dormhr with side
    # "R" needs M * NB + TSIZE); with less they would only block less
    lw = 64 * max(N, m) + 4160
    lwork = _i32(lw)
    work = np.empty(lw)
    tau = np.empty(N)
    _call(dgehrd, (nN, one, nN, at, nN, tau, work, lwork, info))
    if info[0] != 0:
        return _SCHUR_FAILED, e1, e1, e2, e2
    _call(dormhr, (_char(82), _char(78), nm, nN, one, nN, at, nN, tau, zt, nN, work, lwork, info))  # R, N
    if info[0] != 0:
        return _SCHUR_FAILED, e1, e1, e2, e2
    for j in range(N):  # the reflectors are used: H is upper Hessenberg
        for i in range(j + 2, N):
            at[j, i] = 0.0
    wr = np.empty(N)
    wi = np.empty(N)
    _call(dlahqr, (one, one, nN, one, nN, at, nN, wr, wi, one, nm, zt, nN, info))  # WANTT, WANTZ
    if info[0] != 0:  # > 0: no convergence; < 0: an argument refused
        return _SCHUR_FAILED, e1, e1, e2, e2
    # eigenvectors of T (SIDE "R", HOWMNY "A": SELECT and VL not referenced): wt[k] is
    # column k of W (Fortran W); dtrevc needs 3 N of work
    wt = np.empty((N, N))
    _call(dtrevc, (_char(82), _char(65), _i32(0), nN, at, nN, np.empty(1), one, wt, nN, nN, _i32(0), work, info))
    if info[0] != 0:
        return _SCHUR_FAILED, e1, e1, e2, e2
    # block starts (a pair is one 2 x 2 block) and dgeev's scaling: unit 2-norm per
    # eigenvector (a pair: its real and imaginary parts together)
    start = np.empty(N, np.int64)
    nb = 0
    k = 0
    while k < N:
        start[nb] = k
        nb += 1
        s = 2 if (wi[k] > 0.0 and k + 1 < N) else 1
        acc = 0.0
        for kk in range(k, k + s):
            for j in range(N):
                acc += wt[kk, j] * wt[kk, j]
        inv = 1.0 / np.sqrt(acc)
        for kk in range(k, k + s):
            for j in range(N):
                wt[kk, j] *= inv
        k += s
    # W^-1 by block back-substitution, all its columns at once: row block p of W^-1 is
    # zero left of column p (W^-1 is block upper triangular too), so N^3 / 6 flops
    wi_ = np.zeros((N, N))  # W^-1, C-ordered (row j, column c)
    for j in range(N):
        wi_[j, j] = 1.0
    for b in range(nb - 1, -1, -1):
        p = start[b]
        s = (start[b + 1] if b + 1 < nb else N) - p
        if s == 1:
            piv = wt[p, p]
            for col in range(p, N):
                wi_[p, col] /= piv
        else:
            a11 = wt[p, p]  # W[p, p]
            a12 = wt[p + 1, p]  # W[p, p + 1]
            a21 = wt[p, p + 1]
            a22 = wt[p + 1, p + 1]
            det = a11 * a22 - a12 * a21
            for col in range(p, N):
                x1 = wi_[p, col]
                x2 = wi_[p + 1, col]
                wi_[p, col] = (a22 * x1 - a12 * x2) / det
                wi_[p + 1, col] = (a11 * x2 - a21 * x1) / det
        for t in range(p, p + s):
            for row in range(p):
                wrt = wt[t, row]  # W[row, t]
                if wrt != 0.0:
                    for col in range(p, N):
                        wi_[row, col] -= wrt * wi_[t, col]
    nv = 0.0
    for k in range(N):
        a = 0.0
        for j in range(N):
            a += abs(wt[k, j])
        nv = max(nv, a)
    colsum = np.zeros(N)
    for j in range(N):
        for col in range(N):
            colsum[col] += abs(wi_[j, col])
    ni = 0.0
    for col in range(N):
        ni = max(ni, colsum[col])
    # a zero pivot leaves inf or NaN in W^-1 (and max() would drop a NaN): not trusted
    if not (np.isfinite(colsum.sum()) and nv * ni <= max_cond):
        return MODAL_ILL_CONDITIONED, wr, wi, e2, e2
    RV = np.ascontiguousarray(np.dot(wt, np.ascontiguousarray(zt[:, :nr])).T)  # (R D U) W
    Y = np.dot(wi_, np.ascontiguousarray(zt[:, nr:m]))  # W^-1 (U^T D^-1 G)
    return MODAL_OK, wr, wi, RV, Y


@numba.njit(**_JIT)
def modal_form(X, Rz, Rv, max_cond, lapack, route):  # pragma: no cover - compiled
    """``(status, used, wr, wi, RV, Y)``: the modal form of :func:`_modal_schur` by ``route``
    (ROUTE_SCHUR, which falls back to ``dgeev`` where dlahqr does not converge, or
    ROUTE_DGEEV), ``used`` the route that gave it; status MODAL_FAILED where the matrices
    are not finite or dgeev fails too.

    The Schur route carries m = (output rows + input columns) rows through the QR iteration
    instead of the N of a full Schur basis: it is taken only where m < N, where it saves
    work and where Z's N x N buffer holds the rows within dlahqr's documented ``LDZ >= N``
    and ``IHIZ <= N``; a smaller model (m >= N) takes dgeev."""
    for v in X.flat:
        if not np.isfinite(v):  # LAPACK would only report an "illegal value" (and print)
            e1 = np.empty(0)
            e2 = np.empty((0, 0))
            return MODAL_FAILED, route, e1, e1, e2, e2
    N = 2 * Rz.shape[1]
    if route == ROUTE_SCHUR and Rz.shape[0] + X.shape[1] - N < N:
        status, wr, wi, RV, Y = _modal_schur(X, Rz, Rv, max_cond, lapack)
        if status != _SCHUR_FAILED:
            return status, ROUTE_SCHUR, wr, wi, RV, Y
    status, wr, wi, RV, Y = _modal_dgeev(X, Rz, Rv, max_cond, lapack[0])
    return status, ROUTE_DGEEV, wr, wi, RV, Y


@numba.njit(**_JIT)
def sample_blocks(M, C, K, B, orders, Rz, Rv, P, D, omega, max_cond, lapack, route, Yt):  # pragma: no cover
    """The small transfer matrices of one sample at every frequency, from its modal form.

    With the first-order form ``x' = A x + G(s) u``, ``G(s) = sum_k s^k [0; M^-1 B_k]`` and
    rows ``R = [Rz, Rv]`` acting on ``x = (z, z')``, and extra columns ``U = [0; -M^-1 P]``,
    fills ``Yt`` (Lr * Rc, 2 n_f) with ``R (sI - A)^-1 [G(s), U] + [D(s), 0]`` at
    ``s = i omega_j``: row ``i * Rc + j`` holds entry (i, j), real parts in the first n_f
    columns, imaginary parts in the last n_f. ``lapack`` is :data:`LAPACK`, ``route`` the
    modal route (:func:`modal_form`).

    Returns ``(status, max Re(lambda), max |lambda|)``; ``status`` is MODAL_OK, or
    MODAL_ILL_CONDITIONED / MODAL_FAILED (``Yt`` is then not filled: solve directly).
    """
    n = M.shape[0]
    N = 2 * n
    nu = B.shape[2]
    r = P.shape[1]
    Lr = Rz.shape[0]
    Rc = nu + r
    nf = omega.size
    no = orders.size
    # M^-1 [K, C, B_k..., P] in one factorisation
    rhs = np.empty((n, 2 * n + no * nu + r))
    rhs[:, :n] = K
    rhs[:, n : 2 * n] = C
    for j in range(no):
        rhs[:, 2 * n + j * nu : 2 * n + (j + 1) * nu] = B[orders[j]]
    rhs[:, 2 * n + no * nu :] = P
    try:
        X = np.linalg.solve(M, rhs)
    except Exception:  # numba raises LinAlgError for a singular M
        return MODAL_FAILED, np.nan, np.nan
    status, _, wr, wi, RV, Y = modal_form(X, Rz, Rv, max_cond, lapack, route)
    if status == MODAL_FAILED:
        return MODAL_FAILED, np.nan, np.nan
    maxre = -np.inf
    scale = 0.0
    for k in range(N):
        maxre = max(maxre, wr[k])
        scale = max(scale, np.hypot(wr[k], wi[k]))
    if status != MODAL_OK:
        return status, maxre, scale
    # residues (pair trick): a pair (lambda, conj lambda) with residue X + iZ contributes
    # X (rho + sigma) + Z i (rho - sigma), rho = 1/(s - lambda), sigma = 1/(s - conj lambda),
    # so the frequency sum is one real matrix product
    XT = np.zeros((Lr * Rc, N))
    lr = np.empty(Lr, np.complex128)
    rc = np.empty(Rc, np.complex128)
    k = 0
    while k < N:
        pair = wi[k] > 0.0 and k + 1 < N
        lam = complex(wr[k], wi[k]) if pair else complex(wr[k], 0.0)
        for i in range(Lr):
            lr[i] = complex(RV[i, k], RV[i, k + 1]) if pair else complex(RV[i, k], 0.0)
        # G columns: the orders absorbed, s^q/(s - lambda) = lambda^q/(s - lambda) + polynomial
        for u in range(nu):
            rc[u] = 0.0
        for j in range(no):
            lq = 1.0 + 0.0j
            for _ in range(orders[j]):
                lq *= lam
            for u in range(nu):
                y = complex(Y[k, j * nu + u], -Y[k + 1, j * nu + u]) * 0.5 if pair else complex(Y[k, j * nu + u], 0.0)
                rc[u] += lq * y
        for q in range(r):
            c = no * nu + q
            y = complex(Y[k, c], -Y[k + 1, c]) * 0.5 if pair else complex(Y[k, c], 0.0)
            rc[nu + q] = -y
        for i in range(Lr):
            for j in range(Rc):
                v = lr[i] * rc[j]
                XT[i * Rc + j, k] = v.real
                if pair:
                    XT[i * Rc + j, k + 1] = v.imag
        k += 2 if pair else 1
    Pm = np.empty((N, 2 * nf))
    k = 0
    while k < N:
        a = wr[k]
        if wi[k] > 0.0 and k + 1 < N:
            b = wi[k]
            for f in range(nf):
                w = omega[f]
                # rho = 1/(i w - a - i b), sigma = 1/(i w - a + i b)
                d1 = a * a + (w - b) * (w - b)
                d2 = a * a + (w + b) * (w + b)
                rr, ri = -a / d1, -(w - b) / d1
                sr, si = -a / d2, -(w + b) / d2
                Pm[k, f] = rr + sr
                Pm[k, nf + f] = ri + si
                Pm[k + 1, f] = -(ri - si)  # i (rho - sigma)
                Pm[k + 1, nf + f] = rr - sr
            k += 2
        else:
            for f in range(nf):
                w = omega[f]
                d1 = a * a + w * w
                Pm[k, f] = -a / d1
                Pm[k, nf + f] = -w / d1
            k += 1
    Yt[:, :] = np.dot(XT, Pm)
    # constants of the absorbed orders: R (G1 + A G2) + s R G2, and the feed-through D(s)
    E0 = np.zeros((Lr, nu))
    E1 = np.zeros((Lr, nu))
    for j in range(no):
        q = orders[j]
        MB = X[:, 2 * n + j * nu : 2 * n + (j + 1) * nu]
        if q == 1:
            E0 += np.dot(Rv, np.ascontiguousarray(MB))
        elif q == 2:
            MCMB = np.dot(np.ascontiguousarray(X[:, n : 2 * n]), np.ascontiguousarray(MB))
            E0 += np.dot(Rz, np.ascontiguousarray(MB)) - np.dot(Rv, MCMB)
            E1 += np.dot(Rv, np.ascontiguousarray(MB))
    for i in range(Lr):
        for u in range(nu):
            e0 = E0[i, u] + D[0, i, u]
            e1 = E1[i, u] + D[1, i, u]
            e2 = D[2, i, u]
            row = i * Rc + u
            for f in range(nf):
                w = omega[f]
                Yt[row, f] += e0 - w * w * e2
                Yt[row, nf + f] += w * e1
    return MODAL_OK, maxre, scale


@numba.njit(**_JIT)
def plain_power(s0, s1, M, C, K, B, orders, Rz, Rv, P, D, omega, weights, Lre, Lim, max_cond, lapack,
                route, power, status, maxre, scale):  # pragma: no cover - compiled
    """``power[s, o] = sum_f w_f sum_t |(H(f) L(f))[o, t]|^2`` for samples ``s0 <= s < s1``.

    ``Lre``, ``Lim`` (n_u, n_t, n_f): the mixing; ``Rz``, ``Rv`` (S, n_out, n) the output rows.
    """
    nu = B.shape[3]
    no = Rz.shape[1]
    nt = Lre.shape[1]
    nf = omega.size
    Yt = np.empty((no * nu, 2 * nf))
    hr = np.empty(nf)
    hi = np.empty(nf)
    for s in range(s0, s1):
        st, mr, sc = sample_blocks(M[s], C[s], K[s], B[s], orders, Rz[s], Rv[s], P[s], D[s], omega,
                                   max_cond, lapack, route, Yt)
        status[s] = st
        maxre[s] = mr
        scale[s] = sc
        if st != MODAL_OK:
            continue
        for o in range(no):
            acc = 0.0
            for t in range(nt):
                hr[:] = 0.0
                hi[:] = 0.0
                for u in range(nu):
                    row = o * nu + u
                    for f in range(nf):
                        a = Yt[row, f]
                        b = Yt[row, nf + f]
                        hr[f] += a * Lre[u, t, f] - b * Lim[u, t, f]
                        hi[f] += a * Lim[u, t, f] + b * Lre[u, t, f]
                for f in range(nf):
                    acc += weights[f] * (hr[f] * hr[f] + hi[f] * hi[f])
            power[s, o] = acc


@numba.njit(**_JIT)
def _cmac(ar, ai, br, bi, cr, ci):  # pragma: no cover - compiled
    """``a += b * c`` elementwise on split complex 1-D arrays (frequencies: SIMD lanes)."""
    for f in range(ar.size):
        ar[f] += br[f] * cr[f] - bi[f] * ci[f]
        ai[f] += br[f] * ci[f] + bi[f] * cr[f]


@numba.njit(**_JIT)
def _mix(out_r, out_i, Yt, row0, Rc, nu, Lre, Lim, t, nf):  # pragma: no cover - compiled
    """``out = sum_u Y[row0 + u] L[u, t]`` at every frequency (one row block of Yt mixed)."""
    out_r[:] = 0.0
    out_i[:] = 0.0
    for u in range(nu):
        row = row0 + u
        _cmac(out_r, out_i, Yt[row, :nf], Yt[row, nf:], Lre[u, t], Lim[u, t])


@numba.njit(**_JIT)
def family_build(s0, s1, M, C, K, B, orders, Rz, Rv, P, D, omega, sqrtw, Lre, Lim, max_cond, lapack,
                 route, n_out, has_d, HmL, dHmL, poly, num, normW, status, maxre, scale):  # pragma: no cover
    """The per-frequency data of a family ``C + a P Q^T``, ``Dv + a dDv`` for samples s0..s1-1.

    Rows of ``Rz, Rv``: the outputs [Dz, Dv] (n_out), then [0, dDv] (n_out, if ``has_d``),
    then [0, Q^T] (r); columns: the inputs, then ``U = [0; -M^-1 P]`` (r). With
    ``Hm = Cx R G + D``, ``dHm = dCx R G``, ``CU = Cx R U``, ``dCU = dCx R U``, ``WU = W^T R U``,
    ``WG = W^T R G`` (``R = (sI - A)^-1``), the Woodbury identity gives

        H(a) L = Hm L + a dHm L + a (CU + a dCU) (I - a WU)^-1 WG L,

    and with ``(I - a WU)^-1 = adj(I - a WU) / det(I - a WU)`` (Faddeev-LeVerrier: both are
    polynomials in a, of degrees r - 1 and r), ``H(a) L = HmL + a dHmL + a N(a) / p(a)``.
    Stored, each times sqrt(w_f): ``HmL``, ``dHmL`` (S, 2, o, t, n_f) (re, im); ``poly``
    (S, 2, r, n_f): p_1..p_r (p_0 = 1); ``num`` (S, 2, r + has_d, o, t, n_f): the
    coefficients of N; ``normW`` (S, n_f): the infinity norm of WU (for the error bound of the evaluation).
    """
    nu = B.shape[3]
    Lr = Rz.shape[1]
    r = P.shape[2]
    Rc = nu + r
    nt = Lre.shape[1]
    nf = omega.size
    o_d = n_out if has_d else 0  # rows [n_out, 2 n_out): dCx, when present
    o_w = n_out + o_d  # first row of W^T
    Yt = np.empty((Lr * Rc, 2 * nf))
    # per-frequency work (re, im): WG L, the adjugate terms M_k, X_k = M_k WG L, T = W M_k
    GLr = np.empty((r, nt, nf))
    GLi = np.empty((r, nt, nf))
    Mr = np.empty((r, r, nf))
    Mi = np.empty((r, r, nf))
    Tr = np.empty((r, r, nf))
    Ti = np.empty((r, r, nf))
    Xr = np.zeros((r + 1, r, nt, nf))
    Xi = np.zeros((r + 1, r, nt, nf))
    acc = np.empty(nf)
    for s in range(s0, s1):
        st, mr, sc = sample_blocks(M[s], C[s], K[s], B[s], orders, Rz[s], Rv[s], P[s], D[s], omega,
                                   max_cond, lapack, route, Yt)
        status[s] = st
        maxre[s] = mr
        scale[s] = sc
        if st != MODAL_OK:
            continue
        for o in range(n_out):
            for t in range(nt):
                _mix(HmL[s, 0, o, t], HmL[s, 1, o, t], Yt, o * Rc, Rc, nu, Lre, Lim, t, nf)
                if has_d:
                    _mix(dHmL[s, 0, o, t], dHmL[s, 1, o, t], Yt, (o_d + o) * Rc, Rc, nu, Lre, Lim, t, nf)
        for q in range(r):
            for t in range(nt):
                _mix(GLr[q, t], GLi[q, t], Yt, (o_w + q) * Rc, Rc, nu, Lre, Lim, t, nf)
        # infinity norm of WU: entry (p, q) is row (o_w + p) Rc + nu + q
        normW[s] = 0.0
        for p in range(r):
            acc[:] = 0.0
            for q in range(r):
                row = (o_w + p) * Rc + nu + q
                for f in range(nf):
                    acc[f] += np.sqrt(Yt[row, f] ** 2 + Yt[row, nf + f] ** 2)
            for f in range(nf):
                normW[s, f] = max(normW[s, f], acc[f])
        # Faddeev-LeVerrier: M_1 = I, c_k = -tr(W M_k) / k, M_{k+1} = W M_k + c_k I;
        # adj(I - a W) = sum_k a^(k-1) M_k, det(I - a W) = 1 + sum_k c_k a^k
        for p in range(r):
            for q in range(r):
                Mr[p, q] = 1.0 if p == q else 0.0
                Mi[p, q] = 0.0
        for k in range(1, r + 1):
            for p in range(r):  # X_{k-1} = M_k (WG L)
                for t in range(nt):
                    Xr[k - 1, p, t] = 0.0
                    Xi[k - 1, p, t] = 0.0
                    for q in range(r):
                        _cmac(Xr[k - 1, p, t], Xi[k - 1, p, t], Mr[p, q], Mi[p, q], GLr[q, t], GLi[q, t])
            cr = poly[s, 0, k - 1]
            ci = poly[s, 1, k - 1]
            cr[:] = 0.0
            ci[:] = 0.0
            if k == r:  # the last coefficient needs only the trace of W M_r
                for p in range(r):
                    for m in range(r):
                        row = (o_w + p) * Rc + nu + m
                        _cmac(cr, ci, Yt[row, :nf], Yt[row, nf:], Mr[m, p], Mi[m, p])
            else:
                for p in range(r):  # T = W M_k and its trace
                    for q in range(r):
                        Tr[p, q] = 0.0
                        Ti[p, q] = 0.0
                        for m in range(r):
                            row = (o_w + p) * Rc + nu + m
                            _cmac(Tr[p, q], Ti[p, q], Yt[row, :nf], Yt[row, nf:], Mr[m, q], Mi[m, q])
                    for f in range(nf):
                        cr[f] += Tr[p, p, f]
                        ci[f] += Ti[p, p, f]
            for f in range(nf):
                cr[f] = -cr[f] / k
                ci[f] = -ci[f] / k
            if k < r:
                for p in range(r):
                    for q in range(r):
                        for f in range(nf):
                            Mr[p, q, f] = Tr[p, q, f] + (cr[f] if p == q else 0.0)
                            Mi[p, q, f] = Ti[p, q, f]
                    for f in range(nf):
                        Mi[p, p, f] += ci[f]
        # N(a) = sum_j a^j (CU X_j + dCU X_{j-1}), X_r = 0: degree r - 1, or r with dCU
        for j in range(num.shape[2]):
            for o in range(n_out):
                for t in range(nt):
                    nr_ = num[s, 0, j, o, t]
                    ni_ = num[s, 1, j, o, t]
                    nr_[:] = 0.0
                    ni_[:] = 0.0
                    for q in range(r):
                        if j < r:
                            row = o * Rc + nu + q
                            _cmac(nr_, ni_, Yt[row, :nf], Yt[row, nf:], Xr[j, q, t], Xi[j, q, t])
                        if has_d and j > 0:
                            row = (o_d + o) * Rc + nu + q
                            _cmac(nr_, ni_, Yt[row, :nf], Yt[row, nf:], Xr[j - 1, q, t], Xi[j - 1, q, t])
                    for f in range(nf):
                        nr_[f] *= sqrtw[f]
                        ni_[f] *= sqrtw[f]
        for o in range(n_out):
            for t in range(nt):
                for c in range(2):
                    for f in range(nf):
                        HmL[s, c, o, t, f] *= sqrtw[f]
                        if has_d:
                            dHmL[s, c, o, t, f] *= sqrtw[f]


@numba.njit(**_JIT)
def family_power(s0, s1, scales, has_d, HmL, dHmL, poly, num, normW, max_bound, power, suspect
                 ):  # pragma: no cover - compiled
    """``power[s, j, o] = sum_f sum_t |HmL + a dHmL + a N(a) / p(a)|^2`` at ``a = scales[j]``.

    ``suspect[s, j]`` is set where the a-priori bound ``(1 + |a| ||WU||)^r / |p(a)|`` of the
    rounding error of the polynomial form exceeds ``max_bound`` at some frequency (the caller
    recomputes those by the plain path).
    """
    r = poly.shape[2]
    mb2 = max_bound * max_bound
    n_out = HmL.shape[2]
    nt = HmL.shape[3]
    nf = HmL.shape[4]
    dr = np.empty(nf)
    di = np.empty(nf)
    ir_ = np.empty(nf)
    ii_ = np.empty(nf)
    nr_ = np.empty(nf)
    ni_ = np.empty(nf)
    for s in range(s0, s1):
        for j in range(scales.size):
            a = scales[j]
            aa = abs(a)
            # p(a) by Horner, p_0 = 1
            dr[:] = 0.0
            di[:] = 0.0
            for k in range(r - 1, -1, -1):
                for f in range(nf):
                    dr[f] = dr[f] * a + poly[s, 0, k, f]
                    di[f] = di[f] * a + poly[s, 1, k, f]
            violations = 0.0  # a sum, not a flag, so that the loop vectorises
            for f in range(nf):
                xr = dr[f] * a + 1.0
                xi = di[f] * a
                m2 = xr * xr + xi * xi
                b = 1.0 + aa * normW[s, f]
                bound = 1.0
                for _ in range(r):
                    bound *= b
                violations += 0.0 if bound * bound <= mb2 * m2 else 1.0  # NaN counts
                ir_[f] = xr / m2
                ii_[f] = -xi / m2
            suspect[s, j] = violations > 0.0
            for o in range(n_out):
                acc = 0.0
                for t in range(nt):
                    nr_[:] = 0.0
                    ni_[:] = 0.0
                    for k in range(num.shape[2] - 1, -1, -1):
                        for f in range(nf):
                            nr_[f] = nr_[f] * a + num[s, 0, k, o, t, f]
                            ni_[f] = ni_[f] * a + num[s, 1, k, o, t, f]
                    for f in range(nf):
                        qr = nr_[f] * ir_[f] - ni_[f] * ii_[f]
                        qi = nr_[f] * ii_[f] + ni_[f] * ir_[f]
                        yr = HmL[s, 0, o, t, f] + a * qr
                        yi = HmL[s, 1, o, t, f] + a * qi
                        if has_d:
                            yr += a * dHmL[s, 0, o, t, f]
                            yi += a * dHmL[s, 1, o, t, f]
                        acc += yr * yr + yi * yi
                power[s, j, o] = acc
