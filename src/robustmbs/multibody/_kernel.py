"""Compiled fast path of the RK4 integration of Eq. (1): one numba kernel, all samples at once.

The numpy path of :func:`robustmbs.multibody.simulate` (``method="rk4"``) evaluates the
equations of motion with whole-batch array operations: its cost is ~10 ms per step whatever
the batch (interpreter and temporary-array overhead on a 13-body model), so 100 s of the
reference vehicle at h = 1/512 s takes minutes. This module is the same algorithm written as
plain loops compiled by numba (``method="rk4-numba"``), one sample per loop iteration, the
samples of a batch shared among threads; it is tested against the numpy path (the oracle)
to round-off.

What it computes, step by step, exactly as the numpy path does (see ``_simulate._rk4`` and
``BoundModel.accelerations`` / ``project`` / ``kinematics``):

1. the motion of the massless bodies at t + h/2 and t + h (Newton on their six constraint
   rows to the ground from the reference configuration, then two 6x6 solves for velocity
   and acceleration), tabulated for a whole chunk of steps before it (it depends on the
   drive alone, not on the state);
2. one classical RK4 step of the dynamic bodies (Euler parameters, body-frame angular
   velocities), the accelerations at each stage from the index-1 form of Eq. (1);
3. the mass-weighted projection of positions (Newton) and velocities onto the constraints;
4. the accelerations at the projected state, which are the first stage of the next step and
   the recorded accelerations.

Structure exploited (what makes it fast)
----------------------------------------
* ``M`` is block diagonal: ``1/m`` and ``J'^-1`` per body are precomputed per sample.
* Every constraint row touches at most two bodies, so ``C`` is stored as (n_rows, 2, 6)
  blocks and ``C M^-1 C^T`` is built from the pairs of rows sharing a body; it is
  factorised by a Cholesky that starts each row at its first non-zero entry
  (:func:`_cholesky`; n_rows = 20 for the reference vehicle): with the rows of a model of
  64 rows or more in a banded order (``Assembly._banded_order``) it costs O(n b^2) instead
  of O(n^3), the same factor bit for bit as the dense loops.
* The massless bodies' motion is computed once per group of samples that share their drive
  and those bodies' rows, bit for bit (:func:`_groups`): in a study the designs of one
  sample share its road. Measured on the reference vehicle (benchmarks/bench_vehicle_batch.py,
  its last line: 8 roads x 2 designs, 20 s): 1.08x in wall time, 9 % less CPU, bit-equal
  (the motion is ~16 % of a sample's cost).
* No allocation in the time loop: work arrays are allocated once per sample per chunk of
  ``KERNEL_CHUNK`` steps; 3-vectors are tuples (registers); arrays are indexed, not sliced.
* No reference counting in the time loop: its functions allocate nothing and are compiled
  with ``_nrt=False`` (``_JIT_LOOP``). With numba's reference counting every array argument,
  tuple element or view bound to a variable costs an atomic increment and decrement; a
  profile (perf) put those at a third of the kernel's time. The arrays are owned by the
  allocating callers (:func:`_kin_wk`, :func:`_batch_chunk`) for the whole call.
* ``fastmath`` is limited to fused multiply-adds and the sign of zero, which keep NaN and
  infinity tests (the divergence check) valid; the oracle comparisons are unchanged.
* A sample's result does not depend on its batch: each sample iterates its own position
  projection to ``projection_tol`` (the numpy path iterates until the batch's worst sample
  converges, so its states differ from the kernel's by up to that tolerance).

Compilation: the first call in a fresh environment compiles the kernel (30 to 70 s on two
loaded cores); numba's on-disk cache (``cache=True``, in ``__pycache__``) makes later
processes load it in about a second.

The same equations of motion also give the finite differences of ``linearize`` and
``static_equilibrium`` (the last compiled section, :func:`_fd_batch`, driven by
:mod:`robustmbs.multibody._kernel_linear`); its first call compiles for 8 s more (16 s
when it comes first).

The driver values ``f, df, ddf`` of the driving constraints are evaluated by the numpy
``BoundModel.drive`` in chunks of steps on the half-step grid (the signals' interpolation is
vectorised and cheap). The massless bodies' motion is computed in the kernel rather than by
``BoundModel.kinematics``: measured on the reference vehicle, the numpy version costs about
90 us per time point and sample (16 s per 256-step chunk of 64 samples), more than the whole
compiled step; the kernel's version is tested against it.

Force laws given as data (:mod:`robustmbs.multibody._laws`: polynomials, monotone cubic
tables, bump stops) in nonlinear point-to-point and torsional elements, and applied loads
scaled by a time function, are compiled (:func:`_law`, :func:`_forces`): the loads' time
functions are extra columns of the drive table, after the driving constraints'. Angle rows
(``JointDriver`` of a revolute joint) are row type 2 (:func:`_row`): ``atan2`` of two
``dot1`` products, the error wrapped to [-pi, pi) in :func:`_cterms`; a distance joint's
row is type 3, a gear's 4 and a rack and pinion's 5 (their layout in :func:`_row_tables`).
Measured
(benchmarks/bench_engine.py, a 7-link chain with a constant torque and tabulated laws): 121
us per step against 16 ms on the numpy path (134x), the same positions to 2e-17 m.

Not supported (the caller falls back to numpy and says why, see :func:`unsupported_reason`):
force elements given by Python callables (actuators, point-to-point actuators, spring-dampers
with a nonlinear ``law``: the slow escape hatch) and joint friction.

Energies and reactions: the kernel saves the states and multipliers at the output times and
integrates the dissipated and input work as two more states of its RK4 step
(:func:`_powers` at every stage); ``simulate`` evaluates the stored energies and the joint
reactions from the saved states with the numpy path's own functions.
"""

from __future__ import annotations

import hashlib
import itertools
import math
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

from robustmbs.errors import ModelError
from robustmbs.multibody._laws import pack_laws
from robustmbs.multibody._rotations import quat_from_matrix

__all__ = ["integrate_rk4", "kinematics_numba", "unsupported_reason"]

STATUS_OK = 0
STATUS_DIVERGED = 1
STATUS_KINEMATICS = 2

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}
#: The functions of the time loop allocate nothing, so they are compiled without numba's
#: reference counting (``_nrt=False``): with it, every array argument, tuple element and
#: view bound to a variable cost an atomic increment and decrement, which measured a third
#: of the kernel's time. The arrays they index are owned by the allocating callers
#: (:func:`_kin_wk`, :func:`_batch_chunk`), alive for the whole call.
#: ``fastmath`` only for fused multiply-adds and the sign of zero: neither changes a NaN or
#: infinity test (the divergence check relies on them), and round-off stays ~1e-16.
_JIT_LOOP = {**_JIT, "_nrt": False, "fastmath": {"contract", "nsz"}}

@intrinsic
def _rt(typingctx, x):  # pragma: no cover - compiled
    """``x`` as a run-time value of its plain type (a literal ``6`` as int64, ``False`` as bool).

    numba compiles a function called with a constant argument (``_lu(A, piv, 6)``) once more
    for that value (``Literal[int](6)``), beside the specialisation for a variable, and every
    caller then links and optimises both copies of it and of everything it calls: measured
    (benchmarks/bench_compile.py), ``_accelerations`` was compiled three times (``reuse``
    False, True and a variable). Wrapping the constants in this makes one specialisation per
    function; LLVM still sees the constant after inlining.
    """
    def codegen(context, builder, sig, args):
        return context.cast(builder, args[0], sig.args[0], sig.return_type)

    return types.unliteral(x)(x), codegen


#: Steps per kernel call: bounds the driver-value arrays (3 x (2 chunk + 1) x S x n_drivers
#: floats, 25 MB for 64 samples and 4 drivers) and each thread's table of the massless bodies'
#: motion (24 x (2 chunk + 1) x n_massless floats, 6 MB for 4 bodies) while keeping the
#: per-call overhead negligible.
KERNEL_CHUNK = 4096


# ---------------------------------------------------------------------------------------
# 3-vector algebra on tuples (kept in registers)
# ---------------------------------------------------------------------------------------
@numba.njit(**_JIT_LOOP)
def _v(x):
    return (x[0], x[1], x[2])


@numba.njit(**_JIT_LOOP)
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@numba.njit(**_JIT_LOOP)
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@numba.njit(**_JIT_LOOP)
def _sc(c, a):
    return (c * a[0], c * a[1], c * a[2])


@numba.njit(**_JIT_LOOP)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@numba.njit(**_JIT_LOOP)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@numba.njit(**_JIT_LOOP)
def _mv(R, x):
    return (
        R[0, 0] * x[0] + R[0, 1] * x[1] + R[0, 2] * x[2],
        R[1, 0] * x[0] + R[1, 1] * x[1] + R[1, 2] * x[2],
        R[2, 0] * x[0] + R[2, 1] * x[1] + R[2, 2] * x[2],
    )


@numba.njit(**_JIT_LOOP)
def _puti(out, i, a):
    out[i, 0] = a[0]
    out[i, 1] = a[1]
    out[i, 2] = a[2]


@numba.njit(**_JIT_LOOP)
def _acci(out, i, a):
    out[i, 0] += a[0]
    out[i, 1] += a[1]
    out[i, 2] += a[2]


@numba.njit(**_JIT_LOOP)
def _put(out, a):
    out[0] = a[0]
    out[1] = a[1]
    out[2] = a[2]


@numba.njit(**_JIT_LOOP)
def _quat_to_matrix(p0, p1, p2, p3, R, b):
    """Rotation matrix of unit Euler parameters into R[b]."""
    R[b, 0, 0] = 1 - 2 * (p2 * p2 + p3 * p3)
    R[b, 0, 1] = 2 * (p1 * p2 - p0 * p3)
    R[b, 0, 2] = 2 * (p1 * p3 + p0 * p2)
    R[b, 1, 0] = 2 * (p1 * p2 + p0 * p3)
    R[b, 1, 1] = 1 - 2 * (p1 * p1 + p3 * p3)
    R[b, 1, 2] = 2 * (p2 * p3 - p0 * p1)
    R[b, 2, 0] = 2 * (p1 * p3 - p0 * p2)
    R[b, 2, 1] = 2 * (p2 * p3 + p0 * p1)
    R[b, 2, 2] = 1 - 2 * (p1 * p1 + p2 * p2)


@numba.njit(**_JIT_LOOP)
def _qmul(a0, a1, a2, a3, b0, b1, b2, b3):
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


@numba.njit(**_JIT_LOOP)
def _rotvec_to_quat(x, y, z):
    ang = math.sqrt(x * x + y * y + z * z)
    if ang < 1e-4:
        k = 0.5 - ang * ang / 48.0
    else:
        k = math.sin(0.5 * ang) / ang
    return (math.cos(0.5 * ang), k * x, k * y, k * z)


@numba.njit(**_JIT_LOOP)
def _rotvec_of_matrix(R):
    """Rotation vector of R: Shepperd's quaternion (p0 >= 0), then the logarithm map."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    k = 0
    best = tr
    if R[0, 0] > best:
        k, best = 1, R[0, 0]
    if R[1, 1] > best:
        k, best = 2, R[1, 1]
    if R[2, 2] > best:
        k = 3
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q0, q1, q2, q3 = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q0, q1, q2, q3 = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q0, q1, q2, q3 = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q0, q1, q2, q3 = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    if q0 < 0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    sn = math.sqrt(q1 * q1 + q2 * q2 + q3 * q3)
    if sn < 1e-12:
        c = 2.0
    else:
        c = 2.0 * math.atan2(sn, q0) / sn
    return (c * q1, c * q2, c * q3)


# ---------------------------------------------------------------------------------------
# small dense linear algebra, in place
# ---------------------------------------------------------------------------------------
@numba.njit(**_JIT_LOOP)
def _cholesky(A, n):
    """Lower Cholesky factor in place (upper triangle ignored); False if not SPD.

    Row by row, each row from its first non-zero entry: the factor is zero left of it too
    (the envelope holds the fill), so the skipped terms are exact zeros and the factor is
    bit for bit that of the plain dense loops (same terms, same order). With the rows of
    a large model in a banded order (``Assembly.dyn_rows``, reverse Cuthill-McKee) this is
    O(n b^2) for a band b instead of O(n^3 / 3): measured in benchmarks/bench_engine.py
    (a 50-link chain's 250 rows, 3.4 ms -> 0.07 ms per factorisation; 1000 rows, 235 ms ->
    0.8 ms)."""
    for i in range(n):
        f = 0
        while f < i and A[i, f] == 0.0:
            f += 1
        for j in range(f, i):
            x = A[i, j]
            for k in range(f, j):
                x -= A[i, k] * A[j, k]
            A[i, j] = x / A[j, j]
        d = A[i, i]
        for k in range(f, i):
            d -= A[i, k] * A[i, k]
        if not d > 0.0:
            return False
        A[i, i] = math.sqrt(d)
    return True


@numba.njit(**_JIT_LOOP)
def _chol_solve(L, n, b):
    for i in range(n):
        x = b[i]
        for k in range(i):
            x -= L[i, k] * b[k]
        b[i] = x / L[i, i]
    for i in range(n - 1, -1, -1):
        x = b[i]
        for k in range(i + 1, n):
            x -= L[k, i] * b[k]
        b[i] = x / L[i, i]


@numba.njit(**_JIT_LOOP)
def _lu(A, piv, n):
    """LU with partial pivoting in place; False if singular."""
    for j in range(n):
        p = j
        big = abs(A[j, j])
        for i in range(j + 1, n):
            if abs(A[i, j]) > big:
                p, big = i, abs(A[i, j])
        if big == 0.0:
            return False
        piv[j] = p
        if p != j:
            for k in range(n):
                A[j, k], A[p, k] = A[p, k], A[j, k]
        for i in range(j + 1, n):
            A[i, j] /= A[j, j]
            f = A[i, j]
            for k in range(j + 1, n):
                A[i, k] -= f * A[j, k]
    return True


@numba.njit(**_JIT_LOOP)
def _lu_solve(A, piv, n, b):
    for j in range(n):
        p = piv[j]
        if p != j:
            b[j], b[p] = b[p], b[j]
    for i in range(n):
        x = b[i]
        for k in range(i):
            x -= A[i, k] * b[k]
        b[i] = x
    for i in range(n - 1, -1, -1):
        x = b[i]
        for k in range(i + 1, n):
            x -= A[i, k] * b[k]
        b[i] = x / A[i, i]


@numba.njit(**_JIT_LOOP)
def _lu_solve_at(A, piv, o, n, b):
    """:func:`_lu_solve` with the factors in rows ``o ... o + n - 1`` of ``A`` and ``piv``
    (pivots relative to ``o``): a slice would be a view, an atomic reference-count pair."""
    for j in range(n):
        p = piv[o + j]
        if p != j:
            b[j], b[p] = b[p], b[j]
    for i in range(n):
        x = b[i]
        for k in range(i):
            x -= A[o + i, k] * b[k]
        b[i] = x
    for i in range(n - 1, -1, -1):
        x = b[i]
        for k in range(i + 1, n):
            x -= A[o + i, k] * b[k]
        b[i] = x / A[o + i, i]


# ---------------------------------------------------------------------------------------
# one constraint row (the two primitives of _assembly.Assembly._row_coefficients)
# ---------------------------------------------------------------------------------------
@numba.njit(**_JIT_LOOP)
def _g3(A, i):
    return (A[i, 0], A[i, 1], A[i, 2])


@numba.njit(**_JIT_LOOP)
def _mvi(R, i, x):
    """R[i] @ x without making a view of R[i] (views cost reference counting)."""
    return (
        R[i, 0, 0] * x[0] + R[i, 0, 1] * x[1] + R[i, 0, 2] * x[2],
        R[i, 1, 0] * x[0] + R[i, 1, 1] * x[1] + R[i, 1, 2] * x[2],
        R[i, 2, 0] * x[0] + R[i, 2, 1] * x[1] + R[i, 2, 2] * x[2],
    )


@numba.njit(**_JIT_LOOP)
def _mtvi(R, i, x):
    """R[i].T @ x without a view."""
    return (
        R[i, 0, 0] * x[0] + R[i, 1, 0] * x[1] + R[i, 2, 0] * x[2],
        R[i, 0, 1] * x[0] + R[i, 1, 1] * x[1] + R[i, 2, 1] * x[2],
        R[i, 0, 2] * x[0] + R[i, 1, 2] * x[1] + R[i, 2, 2] * x[2],
    )


@numba.njit(**_JIT_LOOP)
def _atan2_terms(x, y, xd, yd, qx, qy):
    """The angle ``atan2(y, x)``, the quadratic velocity term of its second derivative and
    ``rho2 = x^2 + y^2``, from ``x``, ``y``, their rates ``xd``, ``yd`` and the quadratic
    terms ``qx``, ``qy`` of their second derivatives:
    ``d2/dt2 atan2(y, x) = (x y'' - y x'') / rho2 - 2 (x x' + y y') (x y' - y x') / rho2^2``.
    Shared by the angle-driver rows and the gear and rack rows (:func:`_ground_angle`)."""
    rho2 = x * x + y * y
    quad = (x * qy - y * qx) / rho2 - 2 * (x * xd + y * yd) * (x * yd - y * xd) / (rho2 * rho2)
    return math.atan2(y, x), quad, rho2


@numba.njit(**_JIT_LOOP)
def _ground_angle(a, c, b, W):
    """``_assembly._ground_angle``: the angle ``atan2(c . b, a . b)`` of a body about a
    ground-fixed axis, its quadratic velocity term and ``k`` (``dtheta/dt = k . W``)."""
    x = _dot(a, b)
    y = _dot(c, b)
    wb = _cross(W, b)
    wwb = _cross(W, wb)
    th, quad, rho2 = _atan2_terms(x, y, _dot(a, wb), _dot(c, wb), _dot(a, wwb), _dot(c, wwb))
    bc = _cross(b, c)
    ba = _cross(b, a)
    kk = ((x * bc[0] - y * ba[0]) / rho2, (x * bc[1] - y * ba[1]) / rho2,
          (x * bc[2] - y * ba[2]) / rho2)
    return th, quad, kk


@numba.njit(**_JIT_LOOP)
def _row(typ, al_, bl_, si_, sj_, k, rA, RA, vA, WA, i, j, cc):
    """phi and the quadratic velocity term of row ``k`` (local vectors ``al_[k]`` ...)
    between bodies ``i`` and ``j`` of the full body arrays; world coefficients [ct, cw]
    of side i in ``cc[0]``, of side j in ``cc[1]``. Indices instead of views: this is the
    innermost call."""
    Wi_ = _g3(WA, i)
    Wj_ = _g3(WA, j)
    al = _g3(al_, k)
    if typ == 0:  # dot1: a_i . b_j = 0
        a = _mvi(RA, i, al)
        b = _mvi(RA, j, _g3(bl_, k))
        axb = _cross(a, b)
        wa = _cross(Wi_, a)
        wb = _cross(Wj_, b)
        phi = _dot(a, b)
        quad = _dot(_cross(Wi_, wa), b) + 2 * _dot(wa, wb) + _dot(a, _cross(Wj_, wb))
        for m in range(3):
            cc[0, m] = 0.0
            cc[1, m] = 0.0
            cc[0, 3 + m] = axb[m]
            cc[1, 3 + m] = -axb[m]
        return phi, quad
    if typ == 2:  # angle (JointDriver of a revolute joint): atan2(c_i . b_j, a_i . b_j)
        a = _mvi(RA, i, al)
        b = _mvi(RA, j, _g3(bl_, k))
        c = _mvi(RA, i, _g3(si_, k))
        x = _dot(a, b)
        y = _dot(c, b)
        axb = _cross(a, b)
        cxb = _cross(c, b)
        dW = _sub(Wi_, Wj_)
        wa = _cross(Wi_, a)
        wb = _cross(Wj_, b)
        wc = _cross(Wi_, c)
        qx = _dot(_cross(Wi_, wa), b) + 2 * _dot(wa, wb) + _dot(a, _cross(Wj_, wb))
        qy = _dot(_cross(Wi_, wc), b) + 2 * _dot(wc, wb) + _dot(c, _cross(Wj_, wb))
        th, quad, rho2 = _atan2_terms(x, y, _dot(axb, dW), _dot(cxb, dW), qx, qy)
        for m in range(3):
            gm = (x * cxb[m] - y * axb[m]) / rho2
            cc[0, m] = 0.0
            cc[1, m] = 0.0
            cc[0, 3 + m] = gm
            cc[1, 3 + m] = -gm
        return th, quad
    if typ == 3:  # distance: |P_j - P_i| - length (length in al_[k, 0])
        swi = _mvi(RA, i, _g3(si_, k))
        swj = _mvi(RA, j, _g3(sj_, k))
        d = _sub(_add(_g3(rA, j), swj), _add(_g3(rA, i), swi))
        dd = _sub(_add(_g3(vA, j), _cross(Wj_, swj)), _add(_g3(vA, i), _cross(Wi_, swi)))
        ln = math.sqrt(_dot(d, d))
        e = _sc(1.0 / ln, d)
        rate = _dot(e, dd)
        aq = _sub(_cross(Wj_, _cross(Wj_, swj)), _cross(Wi_, _cross(Wi_, swi)))
        quad = (_dot(dd, dd) - rate * rate) / ln + _dot(e, aq)
        cwi = _cross(e, swi)
        cwj = _cross(swj, e)
        for m in range(3):
            cc[0, m] = -e[m]
            cc[1, m] = e[m]
            cc[0, 3 + m] = cwi[m]
            cc[1, 3 + m] = cwj[m]
        return ln - al_[k, 0], quad
    if typ == 4 or typ == 5:  # gear, rack and pinion (_assembly._Prims: the slots' layout)
        th_a, q_a, k_a = _ground_angle(al, _g3(si_, k), _mvi(RA, i, _g3(bl_, k)), Wi_)
        if typ == 4:
            bb = (bl_[k, 6], bl_[k, 7], bl_[k, 8])
            th_b, q_b, k_b = _ground_angle(_g3(sj_, k), (bl_[k, 3], bl_[k, 4], bl_[k, 5]),
                                           _mvi(RA, j, bb), Wj_)
            ratio, mm = bl_[k, 9], bl_[k, 10]
            z = mm * (ratio * th_a + th_b)
            phi = ((z + math.pi) % (2 * math.pi) - math.pi) / mm
            for m in range(3):
                cc[0, m] = 0.0
                cc[1, m] = 0.0
                cc[0, 3 + m] = ratio * k_a[m]
                cc[1, 3 + m] = k_b[m]
            return phi, ratio * q_a + q_b
        u = _g3(sj_, k)
        rad = bl_[k, 3]
        z = th_a - (_dot(u, _g3(rA, j)) - bl_[k, 4]) / rad
        phi = rad * ((z + math.pi) % (2 * math.pi) - math.pi)
        for m in range(3):
            cc[0, m] = 0.0
            cc[1, m] = -u[m]
            cc[0, 3 + m] = rad * k_a[m]
            cc[1, 3 + m] = 0.0
        return phi, rad * q_a
    # dot2: a_i . (P_j - P_i) = f(t)
    a2 = _mvi(RA, i, al)
    swi = _mvi(RA, i, _g3(si_, k))
    swj = _mvi(RA, j, _g3(sj_, k))
    ri_ = _g3(rA, i)
    Pi = _add(ri_, swi)
    Pj = _add(_g3(rA, j), swj)
    d = _sub(Pj, Pi)
    vPi = _add(_g3(vA, i), _cross(Wi_, swi))
    vPj = _add(_g3(vA, j), _cross(Wj_, swj))
    dd = _sub(vPj, vPi)
    wa2 = _cross(Wi_, a2)
    phi = _dot(a2, d)
    quad = (
        _dot(_cross(Wi_, wa2), d)
        + 2 * _dot(wa2, dd)
        + _dot(a2, _sub(_cross(Wj_, _cross(Wj_, swj)), _cross(Wi_, _cross(Wi_, swi))))
    )
    cwi = _cross(a2, _sub(Pj, ri_))
    cwj = _cross(swj, a2)
    for m in range(3):
        cc[0, m] = -a2[m]
        cc[1, m] = a2[m]
        cc[0, 3 + m] = cwi[m]
        cc[1, 3 + m] = cwj[m]
    return phi, quad


# ---------------------------------------------------------------------------------------
# massless bodies
# ---------------------------------------------------------------------------------------
@numba.njit(**_JIT_LOOP)
def _kinematics(nb, KN, f, df, ddf, kr, kR, kv, kW, ka, kal, wk):
    """Motion of every massless body from the driver values f, df, ddf (n_drivers,).

    Mirrors ``BoundModel.kinematics``: Newton from the reference configuration on the
    body's six rows to the ground (tol 1e-12, 25 iterations), then velocity and
    acceleration from the 6x6 system at the solution. Returns False without convergence.
    The row tables are flat, row ``6 k + q`` being row ``q`` of massless body ``k``, and
    every array is indexed, never sliced or chosen by a condition: each such view is an
    atomic reference-count pair, which measured a third of the kernel's time.
    """
    typ, bi, _bj, drv, ka_, kb_, ksi, ksj, ref_r, ref_p = KN
    Ck, piv, res, cc, r2, R2, v2, W2, phi0, C0, L0, piv0, ok0 = wk
    nk = ref_r.shape[0]
    # two-body arrays: index 0 the massless body, index 1 the ground (zero, identity)
    for k in range(nk):
        o = 6 * k
        r0, r1, r2_ = ref_r[k, 0], ref_r[k, 1], ref_r[k, 2]
        p0, p1, p2, p3 = ref_p[k, 0], ref_p[k, 1], ref_p[k, 2], ref_p[k, 3]
        for m in range(3):
            v2[0, m] = 0.0
            W2[0, m] = 0.0
        converged = False
        for it in range(25):
            if it == 0:
                # the first Newton step starts from the reference configuration, the same at
                # every time: its residual rows and factorised Jacobian are precomputed
                err = 0.0
                for q in range(6):
                    phi = phi0[o + q]
                    if drv[o + q] >= 0:
                        phi -= f[drv[o + q]]
                    res[q] = -phi
                    # a non-finite residual must fail the test below, which max() skips
                    err = max(err, abs(phi)) if phi == phi else math.inf
                if err < 1e-12:
                    for q in range(6):
                        for m in range(6):
                            Ck[q, m] = C0[o + q, m]
                    r2[0, 0], r2[0, 1], r2[0, 2] = r0, r1, r2_
                    _quat_to_matrix(p0, p1, p2, p3, R2, _rt(0))
                    converged = True
                    break
                if not ok0[k]:
                    return False
                _lu_solve_at(L0, piv0, o, 6, res)
                r0 += res[0]
                r1 += res[1]
                r2_ += res[2]
                d0, d1, d2, d3 = _rotvec_to_quat(res[3], res[4], res[5])
                p0, p1, p2, p3 = _qmul(d0, d1, d2, d3, p0, p1, p2, p3)
                nrm = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2 + p3 * p3)
                p0, p1, p2, p3 = p0 / nrm, p1 / nrm, p2 / nrm, p3 / nrm
                continue
            _quat_to_matrix(p0, p1, p2, p3, R2, _rt(0))
            r2[0, 0], r2[0, 1], r2[0, 2] = r0, r1, r2_
            err = 0.0
            for q in range(6):
                side = 0 if bi[o + q] < nb else 1
                phi, _ = _row(typ[o + q], ka_, kb_, ksi, ksj, o + q, r2, R2, v2, W2, side,
                              1 - side, cc)
                if drv[o + q] >= 0:
                    phi -= f[drv[o + q]]
                res[q] = -phi
                err = max(err, abs(phi)) if phi == phi else math.inf
                for m in range(6):
                    Ck[q, m] = cc[side, m]
            if err < 1e-12:
                converged = True
                break
            if not _lu(Ck, piv, _rt(6)):
                return False
            _lu_solve(Ck, piv, _rt(6), res)
            r0 += res[0]
            r1 += res[1]
            r2_ += res[2]
            d0, d1, d2, d3 = _rotvec_to_quat(res[3], res[4], res[5])
            p0, p1, p2, p3 = _qmul(d0, d1, d2, d3, p0, p1, p2, p3)
            nrm = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2 + p3 * p3)
            p0, p1, p2, p3 = p0 / nrm, p1 / nrm, p2 / nrm, p3 / nrm
        if not converged:
            return False
        # Ck holds the Jacobian at the solution (same position as the final residual check)
        if not _lu(Ck, piv, _rt(6)):
            return False
        for q in range(6):
            res[q] = df[drv[o + q]] if drv[o + q] >= 0 else 0.0
        _lu_solve(Ck, piv, _rt(6), res)
        for m in range(3):
            v2[0, m] = res[m]
            W2[0, m] = res[3 + m]
        for q in range(6):
            side = 0 if bi[o + q] < nb else 1
            _, quad = _row(typ[o + q], ka_, kb_, ksi, ksj, o + q, r2, R2, v2, W2, side,
                           1 - side, cc)
            res[q] = -quad + (ddf[drv[o + q]] if drv[o + q] >= 0 else 0.0)
        _lu_solve(Ck, piv, _rt(6), res)
        for m in range(3):
            kr[k, m] = r2[0, m]
            kv[k, m] = v2[0, m]
            kW[k, m] = W2[0, m]
            ka[k, m] = res[m]
            kal[k, m] = res[3 + m]
            for n in range(3):
                kR[k, m, n] = R2[0, m, n]
    return True


@numba.njit(**_JIT)
def _kin_wk(nb, KN):
    """Work arrays of :func:`_kinematics`: 6x6 system, pivots, right side, row coefficients,
    two-body arrays (the massless body, the ground), and the residual rows, Jacobian and
    its LU factors at the reference configuration (the start of every Newton solve), flat
    like the row tables."""
    nk = KN[8].shape[0]
    R2 = np.zeros((2, 3, 3))
    for m in range(3):
        R2[1, m, m] = 1.0
    wk = (np.zeros((6, 6)), np.zeros(6, dtype=np.int64), np.zeros(6), np.zeros((2, 6)),
          np.zeros((2, 3)), R2, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(6 * nk),
          np.zeros((6 * nk, 6)), np.zeros((6 * nk, 6)), np.zeros(6 * nk, dtype=np.int64),
          np.zeros(nk, dtype=np.bool_))
    _kin_wk_fill(nb, KN, wk)
    return wk


@numba.njit(**_JIT_LOOP)
def _kin_wk_fill(nb, KN, wk):
    """The reference-configuration part of the work arrays ``wk`` of :func:`_kinematics`
    (:func:`_kin_wk`) for the rows ``KN``; its 6x6 system and pivots serve as scratch."""
    typ, bi, _bj, _drv, ka_, kb_, ksi, ksj, ref_r, ref_p = KN
    L6, p6, _res, cc, r2, R2, v2, W2, phi0, C0, L0, piv0, ok0 = wk
    for k in range(ref_r.shape[0]):
        _quat_to_matrix(ref_p[k, 0], ref_p[k, 1], ref_p[k, 2], ref_p[k, 3], R2, _rt(0))
        for m in range(3):
            r2[0, m] = ref_r[k, m]
        for q in range(6):
            kq = 6 * k + q
            side = 0 if bi[kq] < nb else 1
            phi0[kq], _ = _row(typ[kq], ka_, kb_, ksi, ksj, kq, r2, R2, v2, W2, side,
                               1 - side, cc)
            for m in range(6):
                C0[kq, m] = cc[side, m]
                L6[q, m] = cc[side, m]
        ok0[k] = _lu(L6, p6, _rt(6))
        for q in range(6):
            piv0[6 * k + q] = p6[q]
            for m in range(6):
                L0[6 * k + q, m] = L6[q, m]


# ---------------------------------------------------------------------------------------
# equations of motion of one sample
# ---------------------------------------------------------------------------------------
@numba.njit(**_JIT_LOOP)
def _fill(nd, r, p, v, w, kin, rA, RA, vA, WA):
    """Full body arrays (dynamic, massless, ground) as BoundModel._full builds them."""
    kr, kR, kv, kW = kin[0], kin[1], kin[2], kin[3]
    for b in range(nd):
        q0, q1, q2, q3 = p[b, 0], p[b, 1], p[b, 2], p[b, 3]
        nrm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        _quat_to_matrix(q0 / nrm, q1 / nrm, q2 / nrm, q3 / nrm, RA, b)
        for k in range(3):
            rA[b, k] = r[b, k]
            vA[b, k] = v[b, k]
        _puti(WA, b, _mvi(RA, b, _g3(w, b)))
    for k in range(kr.shape[0]):
        for m in range(3):
            rA[nd + k, m] = kr[k, m]
            vA[nd + k, m] = kv[k, m]
            WA[nd + k, m] = kW[k, m]
            for n in range(3):
                RA[nd + k, m, n] = kR[k, m, n]


@numba.njit(**_JIT_LOOP)
def _law(LW, q, x):
    """Value of law ``q`` of the law table at ``x`` (``_laws.Law.value``, its oracle)."""
    kind, par, off, cnt, X, Y, M = LW
    kd = kind[q]
    if kd == 0:  # polynomial c1 x + c2 x|x| + c3 x^3
        return par[q, 0] * x + par[q, 1] * x * abs(x) + par[q, 2] * x * x * x
    if kd == 2:  # bump stop: sign, clearance, stiffness, exponent
        pen = par[q, 0] * x - par[q, 1]
        if pen <= 0.0:
            return 0.0
        return par[q, 0] * par[q, 2] * pen ** par[q, 3]
    o, n = off[q], cnt[q]
    if x < X[o]:
        return Y[o] + M[o] * (x - X[o])
    if x > X[o + n - 1]:
        return Y[o + n - 1] + M[o + n - 1] * (x - X[o + n - 1])
    lo, hi = 0, n - 1  # largest k with X[k] <= x, at most n - 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if X[o + mid] <= x:
            lo = mid
        else:
            hi = mid
    k = o + lo
    h = X[k + 1] - X[k]
    t = (x - X[k]) / h
    u = 1.0 - t
    return ((1 + 2 * t) * u * u * Y[k] + t * u * u * h * M[k] + t * t * (3 - 2 * t) * Y[k + 1]
            + t * t * (t - 1) * h * M[k + 1])


@numba.njit(**_JIT_LOOP)
def _law_sum(LW, q0, q1, x):
    s = 0.0
    for q in range(q0, q1):
        s += _law(LW, q, x)
    return s


@numba.njit(**_JIT_LOOP)
def _forces(nd, IN, FE, rA, RA, vA, WA, F, T, f):
    """World forces at the centres of mass and torques about them (BoundModel.forces);
    ``f`` the drive row, whose columns after the drivers' are the loads' time functions.

    The elements' forces on the massless bodies and the ground (rows ``nd ..`` of F, T)
    are kept too: :func:`_powers` takes the work the massless bodies' motion does on the
    elements from them (the dynamics reads rows ``< nd`` only). Applied loads act on
    dynamic bodies only (on a massless body they do nothing)."""
    m, _, _, g = IN
    (sp_i, sp_j, sp_si, sp_sj, sp_k, sp_c, sp_l0,
     ca_i, ca_j, ca_f, ca_si, ca_sj, ca_k, ca_c, ca_d0,
     bu_i, bu_j, bu_si, bu_sj, bu_K, bu_C, bu_R0, Rrel, dR,
     ld_b, ld_s, ld_F, ld_T, ld_fol, ld_col,
     nl_i, nl_j, nl_si, nl_sj, nl_l0, nl_L,
     to_i, to_j, to_a, to_b, to_c, to_th0, to_L,
     lw_kind, lw_par, lw_off, lw_cnt, lw_x, lw_y, lw_m) = FE
    LW = (lw_kind, lw_par, lw_off, lw_cnt, lw_x, lw_y, lw_m)
    F[:] = 0.0
    T[:] = 0.0
    for b in range(nd):
        for k in range(3):
            F[b, k] = m[b] * g[k]
    for e in range(sp_i.shape[0]):
        i, j = sp_i[e], sp_j[e]
        swi = _mvi(RA, i, _g3(sp_si, e))
        swj = _mvi(RA, j, _g3(sp_sj, e))
        d = _sub(_add(_g3(rA, j), swj), _add(_g3(rA, i), swi))
        vi = _add(_g3(vA, i), _cross(_g3(WA, i), swi))
        vj = _add(_g3(vA, j), _cross(_g3(WA, j), swj))
        ln = math.sqrt(_dot(d, d))
        u = _sc(1.0 / max(ln, 1e-300), d)
        ten = sp_k[e] * (ln - sp_l0[e]) + sp_c[e] * _dot(u, _sub(vj, vi))
        fj = _sc(-ten, u)
        _acci(F, i, _sc(-1.0, fj))
        _acci(T, i, _cross(swi, _sc(-1.0, fj)))
        _acci(F, j, fj)
        _acci(T, j, _cross(swj, fj))
    for e in range(ca_i.shape[0]):
        i, j, fr = ca_i[e], ca_j[e], ca_f[e]
        swi = _mvi(RA, i, _g3(ca_si, e))
        swj = _mvi(RA, j, _g3(ca_sj, e))
        d = _sub(_add(_g3(rA, j), swj), _add(_g3(rA, i), swi))
        vi = _add(_g3(vA, i), _cross(_g3(WA, i), swi))
        vj = _add(_g3(vA, j), _cross(_g3(WA, j), swj))
        dl = _sub(_mtvi(RA, fr, d), _g3(ca_d0, e))
        dd = _mtvi(RA, fr, _sub(vj, vi))
        fl = (ca_k[e, 0] * dl[0] + ca_c[e, 0] * dd[0], ca_k[e, 1] * dl[1] + ca_c[e, 1] * dd[1],
              ca_k[e, 2] * dl[2] + ca_c[e, 2] * dd[2])
        fj = _sc(-1.0, _mvi(RA, fr, fl))
        _acci(F, i, _sc(-1.0, fj))
        _acci(T, i, _cross(swi, _sc(-1.0, fj)))
        _acci(F, j, fj)
        _acci(T, j, _cross(swj, fj))
    for e in range(bu_i.shape[0]):
        i, j = bu_i[e], bu_j[e]
        swi = _mvi(RA, i, _g3(bu_si, e))
        swj = _mvi(RA, j, _g3(bu_sj, e))
        d = _sub(_add(_g3(rA, j), swj), _add(_g3(rA, i), swi))
        vi = _add(_g3(vA, i), _cross(_g3(WA, i), swi))
        vj = _add(_g3(vA, j), _cross(_g3(WA, j), swj))
        for a in range(3):
            for c in range(3):
                Rrel[a, c] = RA[i, 0, a] * RA[j, 0, c] + RA[i, 1, a] * RA[j, 1, c] + RA[i, 2, a] * RA[j, 2, c]
        for a in range(3):
            for c in range(3):
                dR[a, c] = (Rrel[a, 0] * bu_R0[e, c, 0] + Rrel[a, 1] * bu_R0[e, c, 1]
                            + Rrel[a, 2] * bu_R0[e, c, 2])
        th = _rotvec_of_matrix(dR)
        e3 = _mtvi(RA, i, d)
        ed3 = _mtvi(RA, i, _sub(vj, vi))
        ew3 = _mtvi(RA, i, _sub(_g3(WA, j), _g3(WA, i)))
        ex = (e3[0], e3[1], e3[2], th[0], th[1], th[2])
        edx = (ed3[0], ed3[1], ed3[2], ew3[0], ew3[1], ew3[2])
        w0 = w1 = w2 = w3 = w4 = w5 = 0.0
        for c in range(6):
            w0 += bu_K[e, 0, c] * ex[c] + bu_C[e, 0, c] * edx[c]
            w1 += bu_K[e, 1, c] * ex[c] + bu_C[e, 1, c] * edx[c]
            w2 += bu_K[e, 2, c] * ex[c] + bu_C[e, 2, c] * edx[c]
            w3 += bu_K[e, 3, c] * ex[c] + bu_C[e, 3, c] * edx[c]
            w4 += bu_K[e, 4, c] * ex[c] + bu_C[e, 4, c] * edx[c]
            w5 += bu_K[e, 5, c] * ex[c] + bu_C[e, 5, c] * edx[c]
        fj = _sc(-1.0, _mvi(RA, i, (w0, w1, w2)))
        tj = _sc(-1.0, _mvi(RA, i, (w3, w4, w5)))
        _acci(F, i, _sc(-1.0, fj))
        _acci(T, i, _cross(swi, _sc(-1.0, fj)))
        _acci(T, i, _sc(-1.0, tj))
        _acci(F, j, fj)
        _acci(T, j, _cross(swj, fj))
        _acci(T, j, tj)
    for e in range(ld_b.shape[0]):
        b = ld_b[e]
        sc = f[ld_col[e]]
        if ld_fol[e]:
            Fv = _sc(sc, _mvi(RA, b, _g3(ld_F, e)))
            Tv = _sc(sc, _mvi(RA, b, _g3(ld_T, e)))
        else:
            Fv = _sc(sc, _g3(ld_F, e))
            Tv = _sc(sc, _g3(ld_T, e))
        if b < nd:
            sw = _mvi(RA, b, _g3(ld_s, e))
            _acci(F, b, Fv)
            _acci(T, b, _cross(sw, Fv))
            _acci(T, b, Tv)
    for e in range(nl_i.shape[0]):
        i, j = nl_i[e], nl_j[e]
        swi = _mvi(RA, i, _g3(nl_si, e))
        swj = _mvi(RA, j, _g3(nl_sj, e))
        d = _sub(_add(_g3(rA, j), swj), _add(_g3(rA, i), swi))
        vi = _add(_g3(vA, i), _cross(_g3(WA, i), swi))
        vj = _add(_g3(vA, j), _cross(_g3(WA, j), swj))
        ln = math.sqrt(_dot(d, d))
        u = _sc(1.0 / max(ln, 1e-300), d)
        rate = _dot(u, _sub(vj, vi))
        ten = (_law_sum(LW, nl_L[e, 0], nl_L[e, 1], ln - nl_l0[e])
               + _law_sum(LW, nl_L[e, 1], nl_L[e, 2], rate))
        fj = _sc(-ten, u)
        _acci(F, i, _sc(-1.0, fj))
        _acci(T, i, _cross(swi, _sc(-1.0, fj)))
        _acci(F, j, fj)
        _acci(T, j, _cross(swj, fj))
    for e in range(to_i.shape[0]):
        i, j = to_i[e], to_j[e]
        a = _mvi(RA, i, _g3(to_a, e))
        c = _mvi(RA, i, _g3(to_c, e))
        b = _mvi(RA, j, _g3(to_b, e))
        x = _dot(a, b)
        y = _dot(c, b)
        rho2 = x * x + y * y
        gv = _sc(1.0 / rho2, _sub(_sc(x, _cross(c, b)), _sc(y, _cross(a, b))))
        th = (math.atan2(y, x) - to_th0[e] + math.pi) % (2 * math.pi) - math.pi
        rate = _dot(gv, _sub(_g3(WA, i), _g3(WA, j)))
        tau = (_law_sum(LW, to_L[e, 0], to_L[e, 1], th)
               + _law_sum(LW, to_L[e, 1], to_L[e, 2], rate))
        tj = _sc(tau, gv)
        _acci(T, i, _sc(-1.0, tj))
        _acci(T, j, tj)


@numba.njit(**_JIT_LOOP)
def _powers(nd, nb, FE, wk, lam, v, w, f):
    """Dissipated and input power [W] of one sample at the state of the last
    :func:`_accelerations` call (its body arrays, forces, rows and multipliers ``lam`` in
    ``wk``; ``v, w`` the dynamic bodies' velocities it was called with):
    ``BoundModel.dissipation`` and ``BoundModel.input_power``, their oracles."""
    rA, RA, vA, WA, F, T, Cb, Cbod = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7]
    (sp_i, sp_j, sp_si, sp_sj, _sp_k, sp_c, _sp_l0,
     ca_i, ca_j, ca_f, ca_si, ca_sj, ca_k, ca_c, ca_d0,
     bu_i, bu_j, bu_si, bu_sj, _bu_K, bu_C, _bu_R0, _Rrel, _dR,
     ld_b, ld_s, ld_F, ld_T, ld_fol, ld_col,
     nl_i, nl_j, nl_si, nl_sj, _nl_l0, nl_L,
     to_i, to_j, to_a, to_b, to_c, _to_th0, to_L,
     lw_kind, lw_par, lw_off, lw_cnt, lw_x, lw_y, lw_m) = FE
    LW = (lw_kind, lw_par, lw_off, lw_cnt, lw_x, lw_y, lw_m)
    pin = 0.0
    # the constraint forces on the dynamic bodies: -lambda . (C x)
    for k in range(lam.shape[0]):
        cx = 0.0
        for side in range(2):
            b = Cbod[k, side]
            if b >= 0:
                for m in range(3):
                    cx += Cb[k, side, m] * v[b, m] + Cb[k, side, 3 + m] * w[b, m]
        pin -= lam[k] * cx
    # the elements' forces on the massless bodies, moved by the drive
    for b in range(nd, nb):
        pin -= _dot(_g3(F, b), _g3(vA, b)) + _dot(_g3(T, b), _g3(WA, b))
    for e in range(ld_b.shape[0]):
        b = ld_b[e]
        if b < nd:
            sc = f[ld_col[e]]
            if ld_fol[e]:
                Fv = _sc(sc, _mvi(RA, b, _g3(ld_F, e)))
                Tv = _sc(sc, _mvi(RA, b, _g3(ld_T, e)))
            else:
                Fv = _sc(sc, _g3(ld_F, e))
                Tv = _sc(sc, _g3(ld_T, e))
            sw = _mvi(RA, b, _g3(ld_s, e))
            vP = _add(_g3(vA, b), _cross(_g3(WA, b), sw))
            pin += _dot(Fv, vP) + _dot(Tv, _g3(WA, b))
    pd = 0.0
    for e in range(sp_i.shape[0]):
        i, j = sp_i[e], sp_j[e]
        swi = _mvi(RA, i, _g3(sp_si, e))
        swj = _mvi(RA, j, _g3(sp_sj, e))
        d = _sub(_add(_g3(rA, j), swj), _add(_g3(rA, i), swi))
        vi = _add(_g3(vA, i), _cross(_g3(WA, i), swi))
        vj = _add(_g3(vA, j), _cross(_g3(WA, j), swj))
        rate = _dot(_sc(1.0 / math.sqrt(_dot(d, d)), d), _sub(vj, vi))
        pd += sp_c[e] * rate * rate
    for e in range(ca_i.shape[0]):
        i, j, fr = ca_i[e], ca_j[e], ca_f[e]
        swi = _mvi(RA, i, _g3(ca_si, e))
        swj = _mvi(RA, j, _g3(ca_sj, e))
        vi = _add(_g3(vA, i), _cross(_g3(WA, i), swi))
        vj = _add(_g3(vA, j), _cross(_g3(WA, j), swj))
        dd = _mtvi(RA, fr, _sub(vj, vi))
        pd += ca_c[e, 0] * dd[0] * dd[0] + ca_c[e, 1] * dd[1] * dd[1] + ca_c[e, 2] * dd[2] * dd[2]
        # the rotating frame's work on the spring (BoundModel.dissipation's notes)
        ev = _mtvi(RA, fr, _sub(_add(_g3(rA, j), swj), _add(_g3(rA, i), swi)))
        wx = _cross(_mtvi(RA, fr, _g3(WA, fr)), ev)
        for k in range(3):
            pd += ca_k[e, k] * (ev[k] - ca_d0[e, k]) * wx[k]
    for e in range(bu_i.shape[0]):
        i, j = bu_i[e], bu_j[e]
        swi = _mvi(RA, i, _g3(bu_si, e))
        swj = _mvi(RA, j, _g3(bu_sj, e))
        vi = _add(_g3(vA, i), _cross(_g3(WA, i), swi))
        vj = _add(_g3(vA, j), _cross(_g3(WA, j), swj))
        ed3 = _mtvi(RA, i, _sub(vj, vi))
        ew3 = _mtvi(RA, i, _sub(_g3(WA, j), _g3(WA, i)))
        edx = (ed3[0], ed3[1], ed3[2], ew3[0], ew3[1], ew3[2])
        for a in range(6):
            for c in range(6):
                pd += edx[a] * bu_C[e, a, c] * edx[c]
    for e in range(nl_i.shape[0]):
        i, j = nl_i[e], nl_j[e]
        swi = _mvi(RA, i, _g3(nl_si, e))
        swj = _mvi(RA, j, _g3(nl_sj, e))
        d = _sub(_add(_g3(rA, j), swj), _add(_g3(rA, i), swi))
        vi = _add(_g3(vA, i), _cross(_g3(WA, i), swi))
        vj = _add(_g3(vA, j), _cross(_g3(WA, j), swj))
        rate = _dot(_sc(1.0 / max(math.sqrt(_dot(d, d)), 1e-300), d), _sub(vj, vi))
        pd += _law_sum(LW, nl_L[e, 1], nl_L[e, 2], rate) * rate
    for e in range(to_i.shape[0]):
        i, j = to_i[e], to_j[e]
        a = _mvi(RA, i, _g3(to_a, e))
        c = _mvi(RA, i, _g3(to_c, e))
        b = _mvi(RA, j, _g3(to_b, e))
        x = _dot(a, b)
        y = _dot(c, b)
        gv = _sc(1.0 / (x * x + y * y), _sub(_sc(x, _cross(c, b)), _sc(y, _cross(a, b))))
        rate = _dot(gv, _sub(_g3(WA, i), _g3(WA, j)))
        pd += _law_sum(LW, to_L[e, 1], to_L[e, 2], rate) * rate
    return pd, pin


@numba.njit(**_JIT_LOOP)
def _cterms(nd, nb, CN, kin, rA, RA, vA, WA, f, df, ddf, Cb, Cbod, phi, gam, vrhs, cc):
    """Rows of the dynamic bodies: phi, C blocks (body-frame angular columns), gamma and the
    velocity right side, with the massless bodies' motion moved to the right
    (BoundModel.constraint_terms and _kin_velocity_terms)."""
    typ, bi, bj, drv, a_, b_, si, sj = CN
    ka, kal, kv, kW = kin[4], kin[5], kin[2], kin[3]
    for k in range(typ.shape[0]):
        i, j = bi[k], bj[k]
        ph, quad = _row(typ[k], a_, b_, si, sj, k, rA, RA, vA, WA, i, j, cc)
        dk = drv[k]
        if dk >= 0:
            phi[k] = ph - f[dk]
            if typ[k] == 2:  # an angle's error, wrapped to [-pi, pi)
                phi[k] = (phi[k] + math.pi) % (2 * math.pi) - math.pi
            g_ = -quad + ddf[dk]
            vr = df[dk]
        else:
            phi[k] = ph
            g_ = -quad
            vr = 0.0
        for side in range(2):
            b = i if side == 0 else j
            if b < nd:
                Cbod[k, side] = b
                for m in range(3):
                    Cb[k, side, m] = cc[side, m]
                cwb = _mtvi(RA, b, (cc[side, 3], cc[side, 4], cc[side, 5]))
                for m in range(3):
                    Cb[k, side, 3 + m] = cwb[m]
            else:
                Cbod[k, side] = -1
                if b < nb:
                    q = b - nd
                    for m in range(3):
                        g_ -= cc[side, m] * ka[q, m] + cc[side, 3 + m] * kal[q, m]
                        vr -= cc[side, m] * kv[q, m] + cc[side, 3 + m] * kW[q, m]
        gam[k] = g_
        vrhs[k] = vr


@numba.njit(**_JIT_LOOP)
def _schur(nr, IN, Cb, Cbod, MiCt, A):
    """MiCt = M^-1 C^T by blocks and the Cholesky factor of A = C M^-1 C^T, in place."""
    m, _, Jinv, _ = IN
    for k in range(nr):
        for side in range(2):
            b = Cbod[k, side]
            if b < 0:
                for q in range(6):
                    MiCt[k, side, q] = 0.0
                continue
            im = 1.0 / m[b]
            for q in range(3):
                MiCt[k, side, q] = Cb[k, side, q] * im
            for q in range(3):
                MiCt[k, side, 3 + q] = (Jinv[b, q, 0] * Cb[k, side, 3]
                                        + Jinv[b, q, 1] * Cb[k, side, 4]
                                        + Jinv[b, q, 2] * Cb[k, side, 5])
    for k in range(nr):
        for ll in range(k + 1):
            x = 0.0
            for sk in range(2):
                bk = Cbod[k, sk]
                if bk < 0:
                    continue
                for sl in range(2):
                    if Cbod[ll, sl] == bk:
                        for q in range(6):
                            x += Cb[k, sk, q] * MiCt[ll, sl, q]
            A[k, ll] = x
    return _cholesky(A, nr)


@numba.njit(**_JIT_LOOP)
def _c_times(nr, Cb, Cbod, x, out):
    """out = C x for x of shape (nd, 6)."""
    for k in range(nr):
        s = 0.0
        for side in range(2):
            b = Cbod[k, side]
            if b >= 0:
                for q in range(6):
                    s += Cb[k, side, q] * x[b, q]
        out[k] = s


@numba.njit(**_JIT_LOOP)
def _sub_minv_ct(nr, Cbod, MiCt, y, x):
    """x -= M^-1 C^T y."""
    for k in range(nr):
        for side in range(2):
            b = Cbod[k, side]
            if b >= 0:
                for q in range(6):
                    x[b, q] -= MiCt[k, side, q] * y[k]


@numba.njit(**_JIT_LOOP)
def _accelerations(nd, nb, IN, CN, FE, r, p, v, w, kin, f, df, ddf, wk, acc, lam, reuse):
    """Accelerations acc (nd, 6) = (world a, body dw'/dt) and multipliers lam (nr,).

    ``reuse``: the positions are those of the last :func:`_project`, whose factorised
    ``C M^-1 C^T`` (a function of positions alone) is still in the work arrays."""
    rA, RA, vA, WA, F, T, Cb, Cbod, MiCt, A, phi, gam, vrhs, y, cc, _x6 = wk
    m, J, Jinv, _ = IN
    nr = phi.shape[0]
    _fill(nd, r, p, v, w, kin, rA, RA, vA, WA)
    _forces(nd, IN, FE, rA, RA, vA, WA, F, T, f)
    for b in range(nd):
        wb = _g3(w, b)
        Tb = _mtvi(RA, b, _g3(T, b))
        Jw = _mvi(J, b, wb)
        Qw = _sub(Tb, _cross(wb, Jw))
        aw = _mvi(Jinv, b, Qw)
        im = m[b]
        for k in range(3):
            acc[b, k] = F[b, k] / im
            acc[b, 3 + k] = aw[k]
    if nr == 0:
        return True
    _cterms(nd, nb, CN, kin, rA, RA, vA, WA, f, df, ddf, Cb, Cbod, phi, gam, vrhs, cc)
    if not reuse and not _schur(nr, IN, Cb, Cbod, MiCt, A):
        return False
    _c_times(nr, Cb, Cbod, acc, y)
    for k in range(nr):
        y[k] -= gam[k]
    _chol_solve(A, nr, y)
    _sub_minv_ct(nr, Cbod, MiCt, y, acc)
    for k in range(nr):
        lam[k] = y[k]
    return True


@numba.njit(**_JIT_LOOP)
def _project(nd, nb, IN, CN, r, p, v, w, kin, f, df, ddf, wk, tol):
    """Mass-weighted projection of positions (Newton, 10 iterations at most) and velocities
    onto the constraints (BoundModel.project); returns the position and velocity residuals."""
    _rA, _RA, _vA, _WA, _F, _T, Cb, Cbod, MiCt, A, phi, _gam, vrhs, y, _cc, x6 = wk
    nr = phi.shape[0]
    if nr == 0:
        return 0.0, 0.0, True
    # positions: the Newton of the linearisation's projection, which leaves the rows at the
    # final positions in wk
    if not _project_positions(nd, nb, IN, CN, r, p, v, w, kin, f, df, ddf, wk, tol):
        return np.inf, np.inf, False
    ep = 0.0
    for k in range(nr):
        ep = max(ep, abs(phi[k]))
    if not _schur(nr, IN, Cb, Cbod, MiCt, A):
        return np.inf, np.inf, False
    for b in range(nd):
        for k in range(3):
            x6[b, k] = v[b, k]
            x6[b, 3 + k] = w[b, k]
    _c_times(nr, Cb, Cbod, x6, y)
    for k in range(nr):
        y[k] -= vrhs[k]
    _chol_solve(A, nr, y)
    _sub_minv_ct(nr, Cbod, MiCt, y, x6)
    for b in range(nd):
        for k in range(3):
            v[b, k] = x6[b, k]
            w[b, k] = x6[b, 3 + k]
    _c_times(nr, Cb, Cbod, x6, y)
    ev = 0.0
    for k in range(nr):
        ev = max(ev, abs(y[k] - vrhs[k]))
    return ep, ev, True


@numba.njit(**_JIT_LOOP)
def _qkin(p, w, out):
    """dp/dt = 1/2 p (x) (0, w') for every body; out (nd, 4)."""
    for b in range(p.shape[0]):
        q = _qmul(p[b, 0], p[b, 1], p[b, 2], p[b, 3], 0.0, w[b, 0], w[b, 1], w[b, 2])
        for k in range(4):
            out[b, k] = 0.5 * q[k]


@numba.njit(**_JIT_LOOP)
def _stage(h, r, p, v, w, dr, dp, dv, dw, r2, p2, v2, w2):
    """State + h * derivative (the _advance of _simulate)."""
    for b in range(r.shape[0]):
        for k in range(3):
            r2[b, k] = r[b, k] + h * dr[b, k]
            v2[b, k] = v[b, k] + h * dv[b, k]
            w2[b, k] = w[b, k] + h * dw[b, k]
        for k in range(4):
            p2[b, k] = p[b, k] + h * dp[b, k]


# ---------------------------------------------------------------------------------------
# one sample over one chunk of steps
# ---------------------------------------------------------------------------------------
@numba.njit(**_JIT_LOOP)
def _kin_table(nb, KN, f, df, ddf, kwk, tab):
    """Motion of the massless bodies at the points ``1 .. 2 nc`` of a chunk's half-step grid
    (``tab[q][n]`` for point n, the layout of ``kin_m``/``kin_e`` in :func:`_steps`).

    Returns the first point where their Newton solve fails, or ``f.shape[0]`` when none
    does. The motion is a function of the drive alone (``f, df, ddf``) and of the rows
    ``KN``: :func:`_batch_chunk` computes it once for all the samples that share both.
    """
    tr, tR, tv, tW, ta, tal = tab
    for n in range(1, f.shape[0]):
        if not _kinematics(nb, KN, f[n], df[n], ddf[n], tr[n], tR[n], tv[n], tW[n], ta[n],
                           tal[n], kwk):
            return n
    return f.shape[0]


@numba.njit(**_JIT_LOOP)
def _steps(nd, nb, IN, CN, FE, r, p, v, w, acc, step0, nc, h, f, df, ddf, tab, kfail,
           save_every, saved, pt_b, pt_s, o_r, o_p, o_v, o_w, o_a, o_dw, o_ppos, o_pvel,
           o_pacc, o_lam, tol, status, drift, t0, wk, lam, rk, en, o_en):
    """Advance one sample by ``nc`` steps from step ``step0``; outputs written in place.

    The time loop, on the work arrays ``wk``, ``lam`` and ``rk`` that :func:`_batch_chunk`
    allocates (nothing is allocated here). ``tab`` and ``kfail`` are the massless bodies'
    motion over the chunk (:func:`_kin_table`). ``en`` (4,): the dissipated and input work
    [J] so far and the two powers [W] at the current state; ``o_en`` (n_out, 2) their saved
    work, or (0, 2) when not wanted. With ``o_en`` not empty, the dissipated and input
    work ride along as two more states of the same RK4 step (their powers at each stage,
    :func:`_powers`), so that ``E(t) + W_diss(t) - W_in(t) = E(0)`` holds to the
    integrator's accuracy."""
    works = o_en.shape[0] > 0
    pd2 = pi2 = pd3 = pi3 = 0.0
    tr, tR, tv, tW, ta, tal = tab
    kp0, kp1, kp2, kp3, k2, k3, k4, r2, p2, v2, w2, r3, p3, v3, w3, r4, p4, v4, w4 = rk
    nr = CN[0].shape[0]
    rA, RA, vA, WA = wk[0], wk[1], wk[2], wk[3]
    c = h / 6.0
    hh = 0.5 * h
    n_pts = pt_b.shape[0]
    for kstep in range(nc):
        n = step0 + kstep
        im, ie = 2 * kstep + 1, 2 * kstep + 2
        if im >= kfail:
            status[0] = STATUS_KINEMATICS
            drift[2] = t0 + (n + 0.5) * h
            return
        if ie >= kfail:
            status[0] = STATUS_KINEMATICS
            drift[2] = t0 + (n + 1) * h
            return
        kin_m = (tr[im], tR[im], tv[im], tW[im], ta[im], tal[im])
        kin_e = (tr[ie], tR[ie], tv[ie], tW[ie], ta[ie], tal[ie])
        # classical RK4 (_simulate._rk4), stage 1 = acc at the current state
        _qkin(p, w, kp0)
        k1v, k1w = acc[:, :3], acc[:, 3:]
        _stage(hh, r, p, v, w, v, kp0, k1v, k1w, r2, p2, v2, w2)
        ok = _accelerations(nd, nb, IN, CN, FE, r2, p2, v2, w2, kin_m, f[im], df[im], ddf[im],
                            wk, k2, lam, _rt(False))
        if works:
            pd2, pi2 = _powers(nd, nb, FE, wk, lam, v2, w2, f[im])
        _qkin(p2, w2, kp1)
        _stage(hh, r, p, v, w, v2, kp1, k2[:, :3], k2[:, 3:], r3, p3, v3, w3)
        ok &= _accelerations(nd, nb, IN, CN, FE, r3, p3, v3, w3, kin_m, f[im], df[im],
                             ddf[im], wk, k3, lam, _rt(False))
        if works:
            pd3, pi3 = _powers(nd, nb, FE, wk, lam, v3, w3, f[im])
        _qkin(p3, w3, kp2)
        _stage(h, r, p, v, w, v3, kp2, k3[:, :3], k3[:, 3:], r4, p4, v4, w4)
        ok &= _accelerations(nd, nb, IN, CN, FE, r4, p4, v4, w4, kin_e, f[ie], df[ie],
                             ddf[ie], wk, k4, lam, _rt(False))
        if works:
            pd4, pi4 = _powers(nd, nb, FE, wk, lam, v4, w4, f[ie])
            en[0] += c * (en[2] + 2 * pd2 + 2 * pd3 + pd4)
            en[1] += c * (en[3] + 2 * pi2 + 2 * pi3 + pi4)
        _qkin(p4, w4, kp3)
        big = 0.0
        for b in range(nd):
            for k in range(3):
                r[b, k] = r[b, k] + c * (v[b, k] + 2 * v2[b, k] + 2 * v3[b, k] + v4[b, k])
                v[b, k] = v[b, k] + c * (acc[b, k] + 2 * k2[b, k] + 2 * k3[b, k] + k4[b, k])
                w[b, k] = w[b, k] + c * (acc[b, 3 + k] + 2 * k2[b, 3 + k] + 2 * k3[b, 3 + k]
                                         + k4[b, 3 + k])
                big = max(big, abs(r[b, k]), abs(v[b, k]), abs(w[b, k]))
            nrm = 0.0
            for k in range(4):
                p[b, k] = p[b, k] + c * (kp0[b, k] + 2 * kp1[b, k] + 2 * kp2[b, k]
                                         + kp3[b, k])
                nrm += p[b, k] * p[b, k]
            nrm = math.sqrt(nrm)
            for k in range(4):
                p[b, k] /= nrm
        # the numpy path's divergence test: non-finite or |x| > 1e8 in (r, v, w)
        if not ok or not big <= 1e8:
            status[0] = STATUS_DIVERGED
            drift[2] = t0 + (n + 1) * h
            return
        ep, ev, ok = _project(nd, nb, IN, CN, r, p, v, w, kin_e, f[ie], df[ie], ddf[ie], wk,
                              tol)
        drift[0] = max(drift[0], ep)
        drift[1] = max(drift[1], ev)
        ok &= _accelerations(nd, nb, IN, CN, FE, r, p, v, w, kin_e, f[ie], df[ie], ddf[ie],
                             wk, acc, lam, _rt(True))
        if not ok:
            status[0] = STATUS_DIVERGED
            drift[2] = t0 + (n + 1) * h
            return
        if works:  # the first stage's powers of the next step, at the projected state
            en[2], en[3] = _powers(nd, nb, FE, wk, lam, v, w, f[ie])
        if (n + 1) % save_every == 0:
            j = (n + 1) // save_every
            for q in range(saved.shape[0]):
                b = saved[q]
                for k in range(3):
                    o_r[j, q, k] = r[b, k]
                    o_v[j, q, k] = v[b, k]
                    o_w[j, q, k] = w[b, k]
                    o_a[j, q, k] = acc[b, k]
                    o_dw[j, q, k] = acc[b, 3 + k]
                for k in range(4):
                    o_p[j, q, k] = p[b, k]
            if o_lam.shape[0]:
                for k in range(nr):
                    o_lam[j, k] = lam[k]
            if works:
                o_en[j, 0] = en[0]
                o_en[j, 1] = en[1]
            if n_pts:
                _fill(nd, r, p, v, w, kin_e, rA, RA, vA, WA)
            for q in range(n_pts):
                b = pt_b[q]
                Rb = RA[b]
                sw = _mv(Rb, pt_s[q])
                Wb = _v(WA[b])
                if b < nd:
                    ab = (acc[b, 0], acc[b, 1], acc[b, 2])
                    al = _mv(Rb, (acc[b, 3], acc[b, 4], acc[b, 5]))
                elif b < nb:
                    ab = _v(kin_e[4][b - nd])
                    al = _v(kin_e[5][b - nd])
                else:
                    ab = (0.0, 0.0, 0.0)
                    al = (0.0, 0.0, 0.0)
                _put(o_ppos[j, q], _add(_v(rA[b]), sw))
                _put(o_pvel[j, q], _add(_v(vA[b]), _cross(Wb, sw)))
                _put(o_pacc[j, q], _add(_add(ab, _cross(al, sw)), _cross(Wb, _cross(Wb, sw))))


@numba.njit(**_JIT)
def _batch_chunk(g0, g1, order, gstart, nd, nb, nk, IN, CN, KN, FE, r, p, v, w, acc, step0, nc,
                 h, f, df, ddf, save_every, saved, pt_b, pt_s, o_r, o_p, o_v, o_w, o_a, o_dw,
                 o_ppos, o_pvel, o_pacc, o_lam, tol, status, drift, t0, en, o_en):
    """Advance the samples of groups ``g0 <= g < g1`` by ``nc`` steps (:func:`_steps`);
    per-sample arrays sliced here, work arrays allocated here once per sample and chunk.

    Group g holds the samples ``order[gstart[g]:gstart[g + 1]]``, which share their drive
    and their massless bodies' rows (:func:`integrate_rk4` groups them): the bodies' motion
    over the chunk is computed once per group (:func:`_kin_table`, about 16 % of a sample's
    cost on the reference vehicle) and read by each of its samples.

    Parallelism is by Python threads over disjoint group ranges (the function releases
    the GIL): measured, numba's ``parallel=True`` on this function multiplied its compile
    time without running faster on two cores.

    Compile time: numba links into every compiled function the IR of everything it calls
    and optimises and compiles the whole again, so each level between this entry point and
    the equations of motion costs their compile time once more. The work arrays are
    therefore allocated here, not in a per-sample function between this one and
    :func:`_steps`. Measured by benchmarks/bench_compile.py (fresh cache, 2026-12-20): that
    level's own share was 7.3 s, yet the time path's job took 87.9 s of compiling with it and
    87.9 s without it (the entry point's own share grew from 12.5 to 13.6 s and the rest
    moved within the noise); one level fewer is simpler, not measurably faster."""
    m, J, Jinv, g = IN
    ctyp, cbi, cbj, cdrv, ca, cb, csi, csj = CN
    ktyp, kbi, kbj, kdrv, kka, kkb, ksi, ksj, kref_r, kref_p = KN
    (sp_i, sp_j, sp_si, sp_sj, sp_k, sp_c, sp_l0,
     ca_i, ca_j, ca_f, ca_si, ca_sj, ca_k, ca_c, ca_d0,
     bu_i, bu_j, bu_si, bu_sj, bu_K, bu_C, bu_R0) = FE[:22]
    (ld_b, ld_s, ld_F, ld_T, ld_fol, ld_col, nl_i, nl_j, nl_si, nl_sj, nl_l0, nl_L,
     to_i, to_j, to_a, to_b, to_c, to_th0, to_L) = FE[22:41]
    LW = FE[41:]
    # thread-private copies of the shared tables: with reference counting in the loop,
    # sharing them between threads made the cache lines bounce (measured); the loop no longer
    # counts references, and the copies (a few hundred bytes) keep the tables thread-local
    g = g.copy()
    ctyp, cbi, cbj, cdrv = ctyp.copy(), cbi.copy(), cbj.copy(), cdrv.copy()
    ktyp, kbi, kbj, kdrv = ktyp.copy(), kbi.copy(), kbj.copy(), kdrv.copy()
    kref_r, kref_p = kref_r.copy(), kref_p.copy()
    sp_i, sp_j, ca_i, ca_j, ca_f = sp_i.copy(), sp_j.copy(), ca_i.copy(), ca_j.copy(), ca_f.copy()
    ca_d0, bu_i, bu_j, bu_R0 = ca_d0.copy(), bu_i.copy(), bu_j.copy(), bu_R0.copy()
    saved, pt_b = saved.copy(), pt_b.copy()
    Rrel, dR = np.zeros((3, 3)), np.zeros((3, 3))
    nr = ctyp.shape[0]
    npt = 2 * nc + 1
    tab = (np.zeros((npt, nk, 3)), np.zeros((npt, nk, 3, 3)), np.zeros((npt, nk, 3)),
           np.zeros((npt, nk, 3)), np.zeros((npt, nk, 3)), np.zeros((npt, nk, 3)))
    for gi in range(g0, g1):
        live = False
        for q in range(gstart[gi], gstart[gi + 1]):
            live |= status[order[q]] == STATUS_OK
        if not live:
            continue
        s = order[gstart[gi]]
        KNs = (ktyp, kbi, kbj, kdrv, kka[s], kkb[s], ksi[s], ksj[s], kref_r, kref_p)
        kfail = _kin_table(nb, KNs, f[s], df[s], ddf[s], _kin_wk(nb, KNs), tab)
        for q in range(gstart[gi], gstart[gi + 1]):
            s = order[q]
            if status[s] != STATUS_OK:
                continue
            INs = (m[s], J[s], Jinv[s], g)
            CNs = (ctyp, cbi, cbj, cdrv, ca[s], cb[s], csi[s], csj[s])
            FEs = (sp_i, sp_j, sp_si[s], sp_sj[s], sp_k[s], sp_c[s], sp_l0[s],  # noqa: RUF005
                   ca_i, ca_j, ca_f, ca_si[s], ca_sj[s], ca_k[s], ca_c[s], ca_d0,
                   bu_i, bu_j, bu_si[s], bu_sj[s], bu_K[s], bu_C[s], bu_R0, Rrel, dR,
                   ld_b, ld_s[s], ld_F, ld_T, ld_fol, ld_col,
                   nl_i, nl_j, nl_si[s], nl_sj[s], nl_l0, nl_L,
                   to_i, to_j, to_a[s], to_b[s], to_c[s], to_th0, to_L) + LW
            # work arrays: allocated once per sample and chunk, never inside the time loop
            rA = np.zeros((nb + 1, 3))
            RA = np.zeros((nb + 1, 3, 3))
            for k in range(3):
                RA[nb, k, k] = 1.0
            vA = np.zeros((nb + 1, 3))
            WA = np.zeros((nb + 1, 3))
            wk = (rA, RA, vA, WA, np.zeros((nb + 1, 3)), np.zeros((nb + 1, 3)),
                  np.zeros((nr, 2, 6)), -np.ones((nr, 2), dtype=np.int64), np.zeros((nr, 2, 6)),
                  np.zeros((nr, nr)), np.zeros(nr), np.zeros(nr), np.zeros(nr), np.zeros(nr),
                  np.zeros((2, 6)), np.zeros((nd, 6)))
            lam = np.zeros(nr)
            kp0, kp1, kp2, kp3 = np.zeros((nd, 4)), np.zeros((nd, 4)), np.zeros((nd, 4)), np.zeros((nd, 4))
            k2, k3, k4 = np.zeros((nd, 6)), np.zeros((nd, 6)), np.zeros((nd, 6))
            r2, p2, v2, w2 = np.zeros((nd, 3)), np.zeros((nd, 4)), np.zeros((nd, 3)), np.zeros((nd, 3))
            r3, p3, v3, w3 = np.zeros((nd, 3)), np.zeros((nd, 4)), np.zeros((nd, 3)), np.zeros((nd, 3))
            r4, p4, v4, w4 = np.zeros((nd, 3)), np.zeros((nd, 4)), np.zeros((nd, 3)), np.zeros((nd, 3))
            rk = (kp0, kp1, kp2, kp3, k2, k3, k4, r2, p2, v2, w2, r3, p3, v3, w3, r4, p4, v4, w4)
            _steps(nd, nb, INs, CNs, FEs, r[s], p[s], v[s], w[s], acc[s], step0, nc, h, f[s],
                   df[s], ddf[s], tab, kfail, save_every, saved, pt_b, pt_s[s], o_r[s], o_p[s],
                   o_v[s], o_w[s], o_a[s], o_dw[s], o_ppos[s], o_pvel[s], o_pacc[s], o_lam[s],
                   tol, status[s:s + 1], drift[s], t0, wk, lam, rk, en[s], o_en[s])


# ---------------------------------------------------------------------------------------
# finite differences of one sample: linearisation and static equilibrium
# ---------------------------------------------------------------------------------------
# Driven from robustmbs.multibody._kernel_linear. They live in this file, not there,
# because numba's on-disk cache watches only the file a function is defined in: a caller
# in another file would keep running a stale copy of the functions it inlines from here
# after they are edited (numba issues #6845, #8396).
#
# Compile time shaped the layout. Every compiled function links in, optimises again and
# compiles to machine code everything it calls, so each level of functions between an
# entry point and the equations of motion costs their compile time once more, and so does
# every entry point. Hence one entry point for the four jobs (:func:`_fd_batch`), allocating
# nothing (the caller's work arrays), its passes in one loop with one call site of the
# projection and one of the accelerations, and its two helpers around them inlined by
# numba (``inline="always"``). Measured for the first call in a fresh environment (two
# loaded cores): 36 s with an entry point per job and a compiled per-sample level, 16 s
# this way, 8 s when the RK4 kernel is already compiled (it shares the equations of motion).
_JIT_INLINE = {**_JIT_LOOP, "inline": "always"}
#: Jobs of :func:`_fd_batch`: project the positions, one Newton step, linearise, linearise
#: the velocities alone (the passes of FD_LINEAR that give C and the outputs' Dv).
FD_PROJECT, FD_NEWTON, FD_LINEAR, FD_VELOCITY = 0, 1, 2, 3


@numba.njit(**_JIT_LOOP)
def _move(nd, r0, p0, dx, c, r, p):
    """``(r, p) = (r0, p0) (+) c dx`` for tangent increments dx (nd, 6): world translations
    added, body-frame rotations composed by the exponential map (``_analysis._increment``)."""
    for b in range(nd):
        for k in range(3):
            r[b, k] = r0[b, k] + c * dx[b, k]
        d0, d1, d2, d3 = _rotvec_to_quat(c * dx[b, 3], c * dx[b, 4], c * dx[b, 5])
        q0, q1, q2, q3 = _qmul(p0[b, 0], p0[b, 1], p0[b, 2], p0[b, 3], d0, d1, d2, d3)
        nrm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        p[b, 0], p[b, 1], p[b, 2], p[b, 3] = q0 / nrm, q1 / nrm, q2 / nrm, q3 / nrm


@numba.njit(**_JIT_LOOP)
def _column(nd, N, k, x6):
    """Column k of the tangent basis N (6 nd, n_f) as increments x6 (nd, 6)."""
    for b in range(nd):
        for q in range(6):
            x6[b, q] = N[6 * b + q, k]


@numba.njit(**_JIT_LOOP)
def _copy2(a, b):
    for i in range(a.shape[0]):
        for k in range(a.shape[1]):
            b[i, k] = a[i, k]


@numba.njit(**_JIT_INLINE)
def _project_positions(nd, nb, IN, CN, r, p, v, w, kin, f, df, ddf, wk, tol):
    """Mass-weighted projection of the positions alone, ``BoundModel.project(velocities=
    False)``: Newton until max |phi| < tol, 10 steps at most. False if ``C M^-1 C^T`` is
    singular. Leaves in ``wk`` the rows (``_cterms``) at the final positions, and no
    factorisation to reuse. Also the position half of the RK4 step's :func:`_project`."""
    rA, RA, vA, WA, _F, _T, Cb, Cbod, MiCt, A, phi, gam, vrhs, y, cc, x6 = wk
    nr = phi.shape[0]
    for it in range(11):
        _fill(nd, r, p, v, w, kin, rA, RA, vA, WA)
        _cterms(nd, nb, CN, kin, rA, RA, vA, WA, f, df, ddf, Cb, Cbod, phi, gam, vrhs, cc)
        err = 0.0
        for k in range(nr):
            err = max(err, abs(phi[k]))
        if err < tol or it == 10:
            return True
        if not _schur(nr, IN, Cb, Cbod, MiCt, A):
            return False
        for k in range(nr):
            y[k] = phi[k]
        _chol_solve(A, nr, y)
        x6[:] = 0.0
        _sub_minv_ct(nr, Cbod, MiCt, y, x6)  # dx = -M^-1 C^T A^-1 phi
        _move(nd, r, p, x6, 1.0, r, p)
    return True


@numba.njit(**_JIT_INLINE)
def _tangent_acc(nd, nb, IN, CN, FE, r, p, v, w, kin, f, df, ddf, wk, acc, lam, reuse, N,
                 mass, z, pt_b, pt_s, y):
    """Accelerations of one state in tangent coordinates, ``z = N^T acc`` (n_f,), or with
    ``mass`` the generalized force ``N^T M acc``; and the world accelerations y (n_pts, 3)
    of the output points (``BoundModel.point_kinematics``). ``reuse`` as in
    :func:`_accelerations`."""
    m, J = IN[0], IN[1]
    if not _accelerations(nd, nb, IN, CN, FE, r, p, v, w, kin, f, df, ddf, wk, acc, lam, reuse):
        return False
    RA, WA = wk[1], wk[3]  # filled by _accelerations at this state
    for q in range(pt_b.shape[0]):
        b = pt_b[q]
        sw = _mvi(RA, b, _g3(pt_s, q))
        Wb = _g3(WA, b)
        if b < nd:
            ab = (acc[b, 0], acc[b, 1], acc[b, 2])
            al = _mvi(RA, b, (acc[b, 3], acc[b, 4], acc[b, 5]))
        elif b < nb:
            ab = _g3(kin[4], b - nd)
            al = _g3(kin[5], b - nd)
        else:
            ab = (0.0, 0.0, 0.0)
            al = (0.0, 0.0, 0.0)
        _puti(y, q, _add(_add(ab, _cross(al, sw)), _cross(Wb, _cross(Wb, sw))))
    if mass:
        for b in range(nd):
            aw = _mvi(J, b, (acc[b, 3], acc[b, 4], acc[b, 5]))
            for q in range(3):
                acc[b, q] *= m[b]
                acc[b, 3 + q] = aw[q]
    for c in range(z.shape[0]):
        x = 0.0
        for b in range(nd):
            for q in range(6):
                x += N[6 * b + q, c] * acc[b, q]
        z[c] = x
    return True


@numba.njit(**_JIT_LOOP)
def _dense_c(nd, wk, Cd):
    """The dynamic rows' Jacobian C (n_rows, 6 nd), body-frame angular columns
    (``BoundModel.constraint_terms``), from the blocks of the last :func:`_cterms`."""
    Cb, Cbod = wk[6], wk[7]
    Cd[:] = 0.0
    for k in range(Cb.shape[0]):
        for side in range(2):
            b = Cbod[k, side]
            if b >= 0:
                for q in range(6):
                    Cd[k, 6 * b + q] += Cb[k, side, q]


@numba.njit(**_JIT_LOOP)
def _fd_batch(s0, s1, job, nd, nb, IN, CN, KN, FE, st0, N, drv, num, pts, out, Cd, res,
              status, work):
    """The finite differences of samples ``s0 <= s < s1`` (threads over sample ranges, as
    :func:`_batch_chunk` over group ranges, each with its own ``work``: ``_kernel_linear._work``).

    ``job`` is ``FD_LINEAR``: the central differences of ``_analysis.linearize`` about
    ``st0 = (r0, p0, v0, w0)``, into ``out = (Kh, Ch, Bh, Dz, Dv, Du)``: Kh, Ch (S, n_f,
    n_f) = -dz''/dz, -dz''/dz'; Bh (S, 3, n_f, n_u) = dz''/d(u, u', u''); Dz, Dv (S, n_pts,
    3, n_f) and Du (S, n_pts, 3, 3, n_u) of the points ``pts = (body, local point)``.
    ``FD_VELOCITY``: the passes of FD_LINEAR at the positions (r0, p0) alone (one to
    factorise ``C M^-1 C^T``, then the 2 n_f velocity columns), which fill Ch and Dv only
    (the other arrays of ``out`` may be empty) with the same values as FD_LINEAR.
    ``FD_NEWTON``: one Newton step of ``_analysis.static_equilibrium`` at zero velocity, in
    place on (r0, p0): the residual ``res = max |N^T M a| / scale`` and, where it is not
    below tol, the forward-difference Jacobian (step eps), the step (at most 0.5 m /
    0.5 rad) and the projection. ``FD_PROJECT``: the projection of (r0, p0) alone. After
    these two, C at the new positions is in ``Cd`` (for the next tangent basis).
    ``num = (eps, tol, projection tol, scale (S,))``, ``drv = (u, u', u'')`` (S, n_u).
    status[s] = 1 where an evaluation failed (a singular ``C M^-1 C^T`` or Jacobian, a
    massless body's position not found).

    Every evaluation of a sample is one pass of a single loop, with one call site of the
    projection and one of the accelerations, in this one function (section notes).
    """
    m, J, Jinv, g = IN
    ctyp, cbi, cbj, cdrv, ca, cb, csi, csj = CN
    ktyp, kbi, kbj, kdrv, kka, kkb, ksi, ksj, kref_r, kref_p = KN
    (sp_i, sp_j, sp_si, sp_sj, sp_k, sp_c, sp_l0,
     ca_i, ca_j, ca_f, ca_si, ca_sj, ca_k, ca_c, ca_d0,
     bu_i, bu_j, bu_si, bu_sj, bu_K, bu_C, bu_R0) = FE[:22]
    (ld_b, ld_s, ld_F, ld_T, ld_fol, ld_col, nl_i, nl_j, nl_si, nl_sj, nl_l0, nl_L,
     to_i, to_j, to_a, to_b, to_c, to_th0, to_L) = FE[22:41]
    LW = FE[41:]
    R0, P0, V0, W0 = st0
    F0, DF0, DDF0 = drv
    eps, tol, ptol, scale = num
    pt_b, PT_S = pts
    KH, CH, BH, DZ, DV, DU = out
    (wk, kwk, kin0, kin1, r, p, v, w, x6, acc, lam, zp, zm, g0, yp, ym, fd, Jm, piv, Rrel,
     dR) = work
    # the inputs are the drivers' motions (``fd``'s columns, as ``_columns_numpy``): the
    # drive's further columns are the applied loads' time functions, held at t
    nr, nf, nu, npt = ctyp.shape[0], N.shape[2], fd.shape[1], pt_b.shape[0]
    h2 = 2.0 * eps
    lin = job == FD_LINEAR or job == FD_VELOCITY
    first = 2 * nf if job == FD_VELOCITY else 0
    if job == FD_LINEAR:
        # positions (2 n_f); (r0, p0) once, whose factorised C M^-1 C^T (a function of the
        # positions alone) then serves the velocities (2 n_f) and the drivers' u'' and u'
        # (4 n_u: the massless bodies' positions do not move); u last (2 n_u)
        n_pass = 4 * nf + 1 + 6 * nu
    elif job == FD_VELOCITY:
        n_pass = 4 * nf + 1  # passes first = 2 n_f (r0, p0) to 4 n_f of FD_LINEAR
    elif job == FD_NEWTON:
        n_pass = nf + 2  # the residual, the Jacobian's columns, the step
    else:
        n_pass = 1
    for s in range(s0, s1):
        INs = (m[s], J[s], Jinv[s], g)
        CNs = (ctyp, cbi, cbj, cdrv, ca[s], cb[s], csi[s], csj[s])
        KNs = (ktyp, kbi, kbj, kdrv, kka[s], kkb[s], ksi[s], ksj[s], kref_r, kref_p)
        FEs = (sp_i, sp_j, sp_si[s], sp_sj[s], sp_k[s], sp_c[s], sp_l0[s],  # noqa: RUF005
               ca_i, ca_j, ca_f, ca_si[s], ca_sj[s], ca_k[s], ca_c[s], ca_d0,
               bu_i, bu_j, bu_si[s], bu_sj[s], bu_K[s], bu_C[s], bu_R0, Rrel, dR,
               ld_b, ld_s[s], ld_F, ld_T, ld_fol, ld_col,
               nl_i, nl_j, nl_si[s], nl_sj[s], nl_l0, nl_L,
               to_i, to_j, to_a[s], to_b[s], to_c[s], to_th0, to_L) + LW
        r0, p0, v0, w0, Ns = R0[s], P0[s], V0[s], W0[s], N[s]
        f0, df0, ddf0, pt_s = F0[s], DF0[s], DDF0[s], PT_S[s]
        Kh, Ch, Bh, Dz, Dv, Du = KH[s], CH[s], BH[s], DZ[s], DV[s], DU[s]
        _kin_wk_fill(nb, KNs, kwk)
        ok = _kinematics(nb, KNs, f0, df0, ddf0, kin0[0], kin0[1], kin0[2], kin0[3], kin0[4],
                         kin0[5], kwk)
        _copy2(v0, v)
        _copy2(w0, w)
        rs = 0.0 if ok else np.inf
        for it in range(first, n_pass if ok else first):
            kin, f, df, ddf = kin0, f0, df0, ddf0
            reuse, project, evaluate, plus = False, False, True, True
            k = 0
            # -- the state of this pass
            if lin:
                if it < 2 * nf:
                    k, plus = it // 2, it % 2 == 0
                    _column(nd, Ns, k, x6)
                    _move(nd, r0, p0, x6, eps if plus else -eps, r, p)
                    project = True
                elif it == 2 * nf:
                    _copy2(r0, r)
                    _copy2(p0, p)
                elif it <= 4 * nf:
                    k, plus = (it - 2 * nf - 1) // 2, (it - 2 * nf - 1) % 2 == 0
                    c = eps if plus else -eps
                    for b in range(nd):
                        for q in range(3):
                            v[b, q] = v0[b, q] + c * Ns[6 * b + q, k]
                            w[b, q] = w0[b, q] + c * Ns[6 * b + 3 + q, k]
                    reuse = True
                else:
                    jj = it - 4 * nf - 1
                    order, k, plus = 2 - jj // (2 * nu), (jj % (2 * nu)) // 2, jj % 2 == 0
                    _copy2(v0, v)
                    _copy2(w0, w)
                    for i in range(nu):
                        fd[0, i], fd[1, i], fd[2, i] = f0[i], df0[i], ddf0[i]
                    fd[order, k] += eps if plus else -eps
                    ok = _kinematics(nb, KNs, fd[0], fd[1], fd[2], kin1[0], kin1[1], kin1[2],
                                     kin1[3], kin1[4], kin1[5], kwk)
                    kin, f, df, ddf = kin1, fd[0], fd[1], fd[2]
                    reuse = order > 0
            elif job == FD_NEWTON:
                if it == 0:
                    _copy2(r0, r)
                    _copy2(p0, p)
                elif it <= nf:
                    _column(nd, Ns, it - 1, x6)
                    _move(nd, r0, p0, x6, eps, r, p)
                    project = True
                else:
                    ok = _lu(Jm, piv, nf)
                    for c in range(nf):
                        zm[c] = -g0[c]
                    if ok:
                        _lu_solve(Jm, piv, nf, zm)
                    big = 0.0
                    for b in range(nd):
                        for q in range(6):
                            x = 0.0
                            for c in range(nf):
                                x += Ns[6 * b + q, c] * zm[c]
                            x6[b, q] = x
                            big = max(big, abs(x))
                    # at most 0.5 m / 0.5 rad so that a poor start cannot throw the model away
                    _move(nd, r0, p0, x6, min(1.0, 0.5 / max(big, 1e-300)), r, p)
                    project, evaluate = True, False
            else:
                _copy2(r0, r)
                _copy2(p0, p)
                project, evaluate = True, False
            # -- one call site each
            if ok and project and nr:
                ok = _project_positions(nd, nb, INs, CNs, r, p, v, w, kin, f, df, ddf, wk, ptol)
            if ok and evaluate:
                ok = _tangent_acc(nd, nb, INs, CNs, FEs, r, p, v, w, kin, f, df, ddf, wk, acc,
                                  lam, reuse, Ns, job == FD_NEWTON, zp if plus else zm, pt_b,
                                  pt_s, yp if plus else ym)
            if not ok:
                break
            # -- what it gives
            if lin and not plus:
                if it < 2 * nf:
                    for c in range(nf):
                        Kh[c, k] = -(zp[c] - zm[c]) / h2
                    for q in range(npt):
                        for i in range(3):
                            Dz[q, i, k] = (yp[q, i] - ym[q, i]) / h2
                elif it <= 4 * nf:
                    for c in range(nf):
                        Ch[c, k] = -(zp[c] - zm[c]) / h2
                    for q in range(npt):
                        for i in range(3):
                            Dv[q, i, k] = (yp[q, i] - ym[q, i]) / h2
                else:
                    order = 2 - (it - 4 * nf - 1) // (2 * nu)
                    for c in range(nf):
                        Bh[order, c, k] = (zp[c] - zm[c]) / h2
                    for q in range(npt):
                        for i in range(3):
                            Du[q, order, i, k] = (yp[q, i] - ym[q, i]) / h2
            elif job == FD_NEWTON and it == 0:
                for c in range(nf):
                    g0[c] = zp[c]
                    rs = max(rs, abs(zp[c]))
                rs /= scale[s]
                if rs < tol:  # converged: the positions stay as they are (r, p = r0, p0)
                    break
            elif job == FD_NEWTON and it <= nf:
                for c in range(nf):
                    Jm[c, it - 1] = (zp[c] - g0[c]) / eps
        if ok and not lin:
            _copy2(r, r0)
            _copy2(p, p0)
            if nr:
                # the last rows evaluated in wk are those of the final positions (the
                # projection, or the accelerations of a converged sample)
                _dense_c(nd, wk, Cd[s])
        res[s] = rs
        status[s] = 0 if ok else 1


# ---------------------------------------------------------------------------------------
# Python side: packing a BoundModel, the driver loop
# ---------------------------------------------------------------------------------------
def unsupported_reason(bm, *, energies: bool = False) -> str | None:
    """Why the compiled kernel cannot run ``bm``, or None when it can.

    Parameters
    ----------
    bm : BoundModel
    energies : bool
        Whether energies are to be saved; accepted for every model the kernel runs (the
        kernel integrates the dissipated and input work, ``simulate`` evaluates the stored
        energies at the saved states), kept for the callers that pass it.

    Returns
    -------
    str or None
        A sentence naming the element or option that needs the numpy path.

    Examples
    --------
    >>> from robustmbs import multibody as mb
    >>> from robustmbs.models import reference_vehicle
    >>> veh = reference_vehicle()
    >>> flat = {n: mb.Signal(np.zeros(2), dt=1.0) for n in veh.inputs}
    >>> bm = veh.model.assemble().bind(inputs=flat)
    >>> unsupported_reason(bm) is None, unsupported_reason(bm, energies=True) is None
    (True, True)
    """
    asm = bm.asm
    if getattr(asm, "frictions", None):
        return (f"joint friction {asm.frictions[0].name!r} depends on the reactions (solved by "
                "the numpy path's fixed point)")
    compiled = (len(asm.springs) + len(asm.cartesians) + len(asm.bushings) + len(asm.loads)
                + len(asm.nonlinear) + len(asm.torsions))
    others = len(asm.actuators) + len(asm.p2p)
    if compiled + others != len(asm.model.forces):
        known = (*asm.springs, *asm.cartesians, *asm.bushings, *asm.actuators, *asm.p2p,
                 *asm.loads, *asm.nonlinear, *asm.torsions)
        new = [f for f in asm.model.forces if not any(f is k for k in known)]
        return f"force element {new[0].name!r} ({type(new[0]).__name__}) has no compiled form"
    if asm.actuators:
        return f"actuator {asm.actuators[0].name!r} is a Python callable"
    if asm.p2p:
        return f"point-to-point actuator {asm.p2p[0].name!r} is a Python callable"
    if bm.sp_laws:
        k = bm.sp_laws[0][0]
        return f"spring-damper {asm.springs[k].name!r} has a nonlinear law (a Python callable)"
    if getattr(asm, "frictions", None):
        return (f"joint friction {asm.frictions[0].name!r} needs the reaction fixed point of "
                "the numpy path")
    return None


# Always fresh, writable, C-contiguous arrays: a read-only or strided input would be another
# numba type, hence another compilation of the whole kernel (tens of seconds).
def _f64(x) -> np.ndarray:
    return np.array(x, dtype=np.float64, order="C", copy=True)


def _i64(x) -> np.ndarray:
    return np.array(x, dtype=np.int64, order="C", copy=True)


def _row_tables(bm, rows: np.ndarray):
    """Per-row primitive data for full row indices ``rows`` (any shape): type (0 dot1,
    1 dot2, 2 angle, 3 distance, 4 gear, 5 rack and pinion), bodies, local vectors a, b,
    s_i, s_j of shape (S, *rows.shape, 3); ``b`` is (S, *rows.shape, 11) when gear or rack
    rows are among them (their extra vectors and scalars after b: the width of an array is
    not part of its numba type, so the kernel's signatures stay those of every model)."""
    asm = bm.asm
    p1, p2 = bm.prims
    S = bm.n_samples
    n1 = asm.n_dot1
    flat = np.asarray(rows, dtype=np.int64).reshape(-1)
    n = flat.size
    coupler = asm.row_gear[flat] | asm.row_rack[flat]
    wb = 11 if np.any(coupler) else 3
    a = np.zeros((S, n, 3))
    b = np.zeros((S, n, wb))
    si = np.zeros((S, n, 3))
    sj = np.zeros((S, n, 3))
    typ = (flat >= n1).astype(np.int64)
    typ[asm.row_angle[flat]] = 2  # angle rows: a, b and c (in the s_i slot)
    typ[asm.row_dist[flat]] = 3  # distance rows: length in a[..., 0], s_i, s_j
    typ[asm.row_gear[flat]] = 4
    typ[asm.row_rack[flat]] = 5
    for k, rr in enumerate(flat):  # assembly-time tables, not the time loop
        if rr < n1:
            a[:, k], b[:, k, :3] = p1.a[:, rr], p1.b[:, rr]
            if asm.row_angle[rr]:
                si[:, k] = p1.c[:, rr]
            if coupler[k]:
                # gear: a, s_i = n1, n2 of gear a; b = (b_a, n2_b, b_b, ratio, m); s_j = n1_b.
                # rack: a, s_i = n1, n2 of the pinion; b = (b_p, radius, x0); s_j = u_rack
                x = p1.x[:, rr]
                si[:, k] = p1.c[:, rr]
                sj[:, k] = x[:, 0:3]
                if asm.row_gear[rr]:
                    b[:, k, 3:6], b[:, k, 6:9], b[:, k, 9:11] = x[:, 3:6], x[:, 6:9], x[:, 9:11]
                else:
                    b[:, k, 3:5] = x[:, 3:5]
        else:
            q = rr - n1
            a[:, k], si[:, k], sj[:, k] = p2.a[:, q], p2.si[:, q], p2.sj[:, q]
    shp = np.shape(rows)
    return (_i64(typ.reshape(shp)), _i64(asm.row_bi[flat].reshape(shp)),
            _i64(asm.row_bj[flat].reshape(shp)), a.reshape(S, *shp, 3),
            b.reshape(S, *shp, wb), si.reshape(S, *shp, 3), sj.reshape(S, *shp, 3))


def _pack(bm):
    """The kernel's tuples (inertia, dynamic rows, massless-body rows, force elements)."""
    asm = bm.asm
    S, nd, nb = bm.n_samples, bm.nd, bm.nb
    IN = (_f64(bm.m), _f64(bm.J), _f64(bm.Jinv), _f64(bm.g))
    typ, bi, bj, a, b, si, sj = _row_tables(bm, bm.rows)
    CN = (typ, bi, bj, _i64(bm.rows_driver), _f64(a), _f64(b), _f64(si), _f64(sj))
    # flat: row 6 k + q is row q of massless body k (see _kinematics)
    kr = asm.kin_rows.reshape(-1) if bm.nk else np.zeros(0, dtype=np.int64)
    typ, bi, bj, a, b, si, sj = _row_tables(bm, kr)
    ref_p = quat_from_matrix(asm.ref_R[nd:nb]) if bm.nk else np.zeros((0, 4))
    KN = (typ, bi, bj, _i64(bm.kin_rows_driver.reshape(-1)), _f64(a), _f64(b), _f64(si),
          _f64(sj), _f64(asm.ref_r[nd:nb].reshape(-1, 3)), _f64(ref_p.reshape(-1, 4)))
    nbu = len(bm.bu_i)
    FE = (_i64(bm.sp_i), _i64(bm.sp_j), _f64(bm.sp_si), _f64(bm.sp_sj),
          _f64(bm.sp_k.reshape(S, -1)), _f64(bm.sp_c.reshape(S, -1)),
          _f64(bm.sp_l0.reshape(S, -1)),
          _i64(bm.ca_i), _i64(bm.ca_j), _i64(bm.ca_f), _f64(bm.ca_si), _f64(bm.ca_sj),
          _f64(bm.ca_k.reshape(S, -1, 3)), _f64(bm.ca_c.reshape(S, -1, 3)),
          _f64(np.reshape(bm.ca_d0, (-1, 3))),
          _i64(bm.bu_i), _i64(bm.bu_j), _f64(bm.bu_si), _f64(bm.bu_sj),
          _f64(bm.bu_k.reshape(S, -1, 6, 6)), _f64(bm.bu_c.reshape(S, -1, 6, 6)),
          _f64(bm.bu_Rrel0 if nbu else np.zeros((0, 3, 3))))
    FE = FE + _pack_laws(bm)
    return IN, CN, KN, FE


def _pack_laws(bm):
    """The kernel's tables of applied loads, nonlinear and torsional elements and laws."""
    asm = bm.asm
    S = bm.n_samples
    laws = []

    def ranges(elements):
        out = np.zeros((len(elements), 3), dtype=np.int64)
        for e, el in enumerate(elements):
            out[e, 0] = len(laws)
            laws.extend(el.springs)
            out[e, 1] = len(laws)
            laws.extend(el.dampers)
            out[e, 2] = len(laws)
        return out

    nl_L = ranges(asm.nonlinear)
    to_L = ranges(asm.torsions)
    nld = len(asm.loads)
    LD = (_i64(bm.ld_b), _f64(bm.ld_s.reshape(S, -1, 3)), _f64(bm.ld_F.reshape(-1, 3)),
          _f64(bm.ld_T.reshape(-1, 3)), _i64(bm.ld_follow.astype(np.int64)),
          _i64(len(asm.drivers) + np.arange(nld)))
    NL = (_i64(bm.nl_i), _i64(bm.nl_j), _f64(bm.nl_si.reshape(S, -1, 3)),
          _f64(bm.nl_sj.reshape(S, -1, 3)), _f64(bm.nl_l0), _i64(nl_L))
    TO = (_i64(bm.to_i), _i64(bm.to_j), _f64(bm.to_a), _f64(bm.to_b), _f64(bm.to_c),
          _f64(bm.to_th0), _i64(to_L))
    kind, par, off, cnt, x, y, m = pack_laws(laws)
    LW = (_i64(kind), _f64(par.reshape(-1, 4)), _i64(off), _i64(cnt), _f64(x), _f64(y), _f64(m))
    return LD + NL + TO + LW


def _drive_arrays(bm, tt):
    f, df, ddf = bm.drive(tt)  # (n_t, S, n_drivers)
    return tuple(_f64(x.transpose(1, 0, 2)) for x in (f, df, ddf))


@numba.njit(**_JIT)
def _kin_points(nb, KN, f, df, ddf, kr, kR, kv, kW, ka, kal):
    """Massless-body motion at several time points of one sample (for tests)."""
    kwk = _kin_wk(nb, KN)
    for n in range(f.shape[0]):
        if not _kinematics(nb, KN, f[n], df[n], ddf[n], kr[n], kR[n], kv[n], kW[n], ka[n],
                           kal[n], kwk):
            return False
    return True


def kinematics_numba(bm, t: np.ndarray):
    """Motion of the massless bodies at times ``t`` by the kernel's code.

    Parameters
    ----------
    bm : BoundModel
    t : ndarray, shape (n_t,)
        Times [s].

    Returns
    -------
    r, R, v, W, a, alpha : ndarray
        World position [m], rotation matrix, velocity [m/s], angular velocity [rad/s],
        acceleration [m/s^2] and angular acceleration [rad/s^2] of each massless body,
        shapes (n_t, n_samples, n_kinematic, 3) (R: (..., 3, 3)), as
        ``BoundModel.kinematics(*bm.drive(t))`` returns them.
    """
    _, _, KN, _ = _pack(bm)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    f, df, ddf = _drive_arrays(bm, t)
    S, nk, nt = bm.n_samples, bm.nk, t.shape[0]
    out = [np.zeros((S, nt, nk, 3)), np.zeros((S, nt, nk, 3, 3))] + [
        np.zeros((S, nt, nk, 3)) for _ in range(4)]
    for s in range(S):
        KNs = KN[:4] + tuple(x[s] for x in KN[4:8]) + KN[8:]
        if not _kin_points(bm.nb, KNs, f[s], df[s], ddf[s], *(o[s] for o in out)):
            raise ModelError("the positions of the massless bodies did not converge: check the "
                             "driving constraints' inputs for jumps or non-finite values")
    return tuple(np.moveaxis(o, 0, 1) for o in out)


def _groups(KN, f, df, ddf, max_size: int | None = None):
    """Samples that share their massless bodies' motion over a chunk: equal rows ``KN``
    (the per-sample tables) and equal drive ``f, df, ddf`` (S, n_points, n_drivers),
    bit for bit (a digest finds the candidates, a comparison of the bits decides).

    Returns ``order`` (S,), the samples group by group, and ``gstart`` (n_groups + 1,): group
    g is ``order[gstart[g]:gstart[g + 1]]``, its first sample the one whose tables are used.
    In a study, the designs of one sample share its road: one motion serves them all.
    ``max_size`` cuts larger groups into pieces, so that a batch on one road still spreads
    over the threads (each piece computes the motion again: ~16 % of its samples' cost).
    """
    S = f.shape[0]
    per_sample = tuple(x.view(np.int64) for x in (*KN[4:8], f, df, ddf))  # bits, NaN-safe
    groups: dict[bytes, list[list[int]]] = {}
    for s in range(S):
        # the digest of the rows and the positions f finds the candidates (a third of the
        # bytes: hashing is ~1 % of a chunk of distinct roads); the comparison takes them all
        h = hashlib.blake2b(digest_size=16)
        for x in per_sample[:5]:
            h.update(x[s].tobytes())
        for members in groups.setdefault(h.digest(), []):
            if all(np.array_equal(x[s], x[members[0]]) for x in per_sample):
                members.append(s)
                break
        else:
            groups[h.digest()].append([s])
    size = S if max_size is None else max(1, int(max_size))
    lists = [m[i:i + size] for ms in groups.values() for m in ms for i in range(0, len(m), size)]
    lists.sort(key=lambda m: m[0])
    order = _i64([s for m in lists for s in m])
    gstart = _i64(np.cumsum([0] + [len(m) for m in lists]))
    return order, gstart


def _split(gstart, n_threads: int) -> np.ndarray:
    """Group bounds of ``n_threads`` ranges with about equal numbers of samples."""
    n_groups = len(gstart) - 1
    if n_threads <= 1 or n_groups <= 1:
        return np.array([0, n_groups])
    targets = np.linspace(0, gstart[-1], n_threads + 1)[1:-1]
    cuts = np.searchsorted(gstart, targets)
    return np.unique(np.concatenate([[0], np.clip(cuts, 1, n_groups - 1), [n_groups]]))


def integrate_rk4(bm, st, acc0, *, t0: float, dt: float, n_steps: int, save_every: int,
                  saved: list[int], points: list, reactions: bool, data: dict,
                  tol: float = 1e-10, progress=None, chunk: int = KERNEL_CHUNK,
                  threads: int | None = None, works: np.ndarray | None = None):
    """Run the compiled RK4 loop of ``simulate(method="rk4-numba")`` in place.

    Parameters
    ----------
    bm : BoundModel
    st : State
        Consistent initial state (projected), batch of ``S`` samples.
    acc0 : tuple of ndarray
        Accelerations at the initial state, (S, nd, 3) world and (S, nd, 3) body.
    t0, dt : float
        Initial time and step [s].
    n_steps, save_every : int
    saved : list of int
        Indices of the dynamic bodies whose channels are in ``data``.
    points : list of (name, body index array (1,), local point (S, 1, 3))
    reactions : bool
        Whether ``data["lambda"]`` is filled.
    data : dict of ndarray
        The output channels of :class:`SimulationResult`, row 0 already recorded; rows
        ``1 ...`` are written here.
    threads : int, optional
        Threads over disjoint ranges of sample groups (``_groups``; default: numba's thread
        count, the cores).
    works : ndarray, shape (S, n_out, 2), optional
        Filled in place with the dissipated and input work [J] from ``t0`` at the output
        times (integrated with the state by the same RK4 step); on entry, ``works[:, 0]``
        holds the dissipated and input *powers* [W] at the initial state
        (``BoundModel.dissipation`` and ``input_power``), overwritten by zeros.

    Returns
    -------
    status : ndarray of int8, shape (S,)
        0 ok, 1 diverged (or the massless bodies' Newton failed).
    drift_p, drift_v : ndarray, shape (S,)
        Largest position and velocity constraint residuals after projection [m, m/s].
    t_fail : ndarray, shape (S,)
        Time of failure [s] (NaN when ok).
    """
    S, nd, nk, nb = bm.n_samples, bm.nd, bm.nk, bm.nb
    IN, CN, KN, FE = _pack(bm)
    r, p, v, w = (_f64(x).copy() for x in (st.r, st.p, st.v, st.w))
    acc = _f64(np.concatenate(acc0, -1)).copy()
    n_out = n_steps // save_every + 1
    ns = len(saved)
    saved_a = _i64(saved)
    if ns:
        o = [data[k] for k in ("r", "p", "v", "w", "a", "dw")]
    else:
        o = [np.zeros((S, 1, 0, 4 if k == "p" else 3)) for k in ("r", "p", "v", "w", "a", "dw")]
    npt = len(points)
    pt_b = _i64([int(b[0]) for _, b, _ in points])
    pt_s = _f64(np.concatenate([s for _, _, s in points], axis=1) if npt else np.zeros((S, 0, 3)))
    pos = np.full((S, n_out, npt, 3), np.nan)
    vel = np.full((S, n_out, npt, 3), np.nan)
    pacc = np.full((S, n_out, npt, 3), np.nan)
    lam = data["lambda"] if reactions else np.zeros((S, 0, bm.n_rows))
    en = np.zeros((S, 4))
    if works is None:
        o_en = np.zeros((S, 0, 2))
    else:
        o_en = works
        en[:, 2:] = works[:, 0]
        works[:, 0] = 0.0
    status = np.zeros(S, dtype=np.int64)
    drift = np.zeros((S, 3))
    drift[:, 2] = np.nan
    n_threads = numba.config.NUMBA_NUM_THREADS if threads is None else int(threads)
    n_threads = max(1, min(S, n_threads))
    pool = ThreadPoolExecutor(n_threads) if n_threads > 1 else None
    step = 0
    while step < n_steps:
        nc = min(chunk, n_steps - step)
        tt = t0 + dt * (step + 0.5 * np.arange(2 * nc + 1))
        f, df, ddf = _drive_arrays(bm, tt)
        order, gstart = _groups(KN, f, df, ddf, max_size=-(-S // n_threads))
        bounds = _split(gstart, n_threads)
        args = (order, gstart, nd, nb, nk, IN, CN, KN, FE, r, p, v, w, acc, step, nc, float(dt),
                f, df, ddf, int(save_every), saved_a, pt_b, pt_s, *o, pos, vel, pacc, lam,
                float(tol), status, drift, float(t0), en, o_en)
        if len(bounds) == 2:
            _batch_chunk(0, len(gstart) - 1, *args)
        else:
            futs = [pool.submit(_batch_chunk, int(a), int(b), *args)
                    for a, b in itertools.pairwise(bounds)]
            for fu in futs:
                fu.result()
        step += nc
        if progress is not None:
            progress.advance(nc)
    if pool is not None:
        pool.shutdown()
    for q, (name, _, _) in enumerate(points):
        data[f"point_pos:{name}"][:, 1:] = pos[:, 1:, q]
        data[f"point_vel:{name}"][:, 1:] = vel[:, 1:, q]
        data[f"point_acc:{name}"][:, 1:] = pacc[:, 1:, q]
    st.r, st.p, st.v, st.w = r, p, v, w
    return status.astype(np.int8), drift[:, 0].copy(), drift[:, 1].copy(), drift[:, 2].copy()


def failure_message(s: int, t: float, status: int, dt: float) -> str:
    """The per-sample message of a failed kernel run (same advice as the numpy path)."""
    if status == STATUS_KINEMATICS:
        return (f"sample {s}: the positions of the massless bodies did not converge at "
                f"t = {t:.6g} s: check the driving constraints' inputs for jumps or "
                "non-finite values")
    return (f"sample {s} diverged at t = {t:.6g} s with method 'rk4-numba': reduce `dt` "
            f"(now {dt:g} s), use method='generalized-alpha' for stiff elements, or check "
            "the sample's parameters")
