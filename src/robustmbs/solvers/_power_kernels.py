"""Compiled kernels of :mod:`._power`: modal blocks per sample, the weighted power, the family.

Layout: every per-frequency quantity is stored with the frequency axis last and real and
imaginary parts in separate arrays, so that the innermost loops run over contiguous
frequencies and vectorise (SIMD); the few small matrices (outputs x inputs, r x r) are
outer loops. Nothing here validates input: :mod:`._power` does, once, at the boundary.

LAPACK's ``dgeev`` is called directly (scipy's ``cython_lapack`` export) through a small
intrinsic that takes the routine's address as an argument: numba's own ``np.linalg.eig``
refuses real matrices with complex eigenvalues, and a ctypes function pointer held as a
global would make every kernel uncachable (numba warns, and the tests turn warnings into
errors).
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import get_cython_function_address, intrinsic

#: Address of LAPACK's ``dgeev`` in scipy (LP64 ``int``), passed to the kernels.
DGEEV = get_cython_function_address("scipy.linalg.cython_lapack", "dgeev")

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

#: Status of a sample's modal form: usable, or to be solved directly (and why).
MODAL_OK = 0
MODAL_ILL_CONDITIONED = 1
MODAL_FAILED = 2


@intrinsic
def _call_ptr14(typingctx, fn, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13):  # pragma: no cover
    """``fn(a0, ..., a13)`` for a C function of 14 pointer arguments; ``fn`` and the ``a_i``
    are addresses (integers)."""
    sig = types.void(fn, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13)

    def codegen(context, builder, signature, args):
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [i8p] * 14)
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(x, i8p) for x in args[1:]])
        return context.get_dummy_value()

    return sig, codegen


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
    ni = np.array([n], np.int32)
    one = np.array([1], np.int32)
    jn = np.array([78], np.uint8)  # "N"
    jv = np.array([86], np.uint8)  # "V"
    lw = 8 * n  # >= 4 n, LAPACK's minimum with eigenvectors; 8 n lets dhseqr block
    lwork = np.array([lw], np.int32)
    work = np.empty(lw)
    info = np.zeros(1, np.int32)
    _call_ptr14(dgeev, jn.ctypes.data, jv.ctypes.data, ni.ctypes.data, at.ctypes.data, ni.ctypes.data,
                wr.ctypes.data, wi.ctypes.data, vl.ctypes.data, one.ctypes.data, vt.ctypes.data,
                ni.ctypes.data, work.ctypes.data, lwork.ctypes.data, info.ctypes.data)
    return wr, wi, vt, info[0]


@numba.njit(**_JIT)
def sample_blocks(M, C, K, B, orders, Rz, Rv, P, D, omega, max_cond, dgeev, Yt):  # pragma: no cover
    """The small transfer matrices of one sample at every frequency, from its modal form.

    With the first-order form ``x' = A x + G(s) u``, ``G(s) = sum_k s^k [0; M^-1 B_k]`` and
    rows ``R = [Rz, Rv]`` acting on ``x = (z, z')``, and extra columns ``U = [0; -M^-1 P]``,
    fills ``Yt`` (Lr * Rc, 2 n_f) with ``R (sI - A)^-1 [G(s), U] + [D(s), 0]`` at
    ``s = i omega_j``: row ``i * Rc + j`` holds entry (i, j), real parts in the first n_f
    columns, imaginary parts in the last n_f.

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
    # state matrix, transposed (LAPACK's column-major order)
    at = np.zeros((N, N))
    for i in range(n):
        at[n + i, i] = 1.0
        for j in range(n):
            at[j, n + i] = -X[i, j]
            at[n + j, n + i] = -X[i, n + j]
    wr, wi, vt, info = _dgeev(at, dgeev)
    if info != 0:
        return MODAL_FAILED, np.nan, np.nan
    maxre = -np.inf
    scale = 0.0
    for k in range(N):
        maxre = max(maxre, wr[k])
        scale = max(scale, np.hypot(wr[k], wi[k]))
    # V^-1 through V^T (= vt, C-ordered); the 1-norm condition number ||V||_1 ||V^-1||_1
    # flags defective or nearly defective eigenvalues, where the modal form would lose
    # accuracy. V is LAPACK's real storage of the eigenvectors (a conjugate pair as its real
    # and imaginary parts): a real similarity of the complex V by 2 x 2 blocks, whose
    # condition number is the complex one's within a factor of 2.
    try:
        vit = np.linalg.inv(vt)  # (V^T)^-1 = (V^-1)^T
    except Exception:  # singular V: no modal form
        return MODAL_ILL_CONDITIONED, maxre, scale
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
        return MODAL_ILL_CONDITIONED, maxre, scale
    # rows of V^-1 on the inputs' columns: only the velocity half of V^-1 meets G and U
    right = np.ascontiguousarray(X[:, 2 * n :])  # (n, no nu + r): M^-1 B_k..., M^-1 P
    vv = np.ascontiguousarray(vit[n:, :].T)  # (N, n): V^-1[:, n:]
    Y = np.dot(vv, right)  # (N, no nu + r)
    # rows R V = Rz V[:n] + Rv V[n:]
    RV = np.dot(Rz, np.ascontiguousarray(vt[:, :n].T)) + np.dot(Rv, np.ascontiguousarray(vt[:, n:].T))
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
def plain_power(s0, s1, M, C, K, B, orders, Rz, Rv, P, D, omega, weights, Lre, Lim, max_cond, dgeev,
                power, status, maxre, scale):  # pragma: no cover - compiled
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
                                   max_cond, dgeev, Yt)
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
def family_build(s0, s1, M, C, K, B, orders, Rz, Rv, P, D, omega, sqrtw, Lre, Lim, max_cond, dgeev,
                 n_out, has_d, HmL, dHmL, poly, num, normW, status, maxre, scale):  # pragma: no cover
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
                                   max_cond, dgeev, Yt)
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
