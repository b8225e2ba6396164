"""Large models: the rows in a banded order and the kernel's envelope Cholesky (issue 13)."""

from __future__ import annotations

import numba
import numpy as np

from robustmbs import multibody as mb
from robustmbs.multibody import _kernel
from robustmbs.multibody._assembly import BANDED_ROWS


def _chain(n: int) -> mb.Model:
    """n links of 0.3 m hinged about y, hanging along x (5 rows a joint)."""
    m = mb.Model(gravity=(0, 0, -9.81))
    prev = m.ground
    for k in range(n):
        b = m.add_body(f"l{k}", 1.0, np.diag([7.5e-4, 7.5e-3, 7.5e-3]), ((k + 0.5) * 0.3, 0, 0),
                       angular_velocity=(0.1, 0.5, 0))
        m.add_joint(mb.Revolute(prev, b, (k * 0.3, 0, 0), (0, 1, 0), name=f"h{k}"))
        prev = b
    return m


def _dense_loops_py(L, n):
    """The plain dense Cholesky in place, every row from column 0 (the kernel's loops
    before the envelope): the oracle of the envelope's bit-for-bit claim, compiled below
    with the kernel's own flags (their fused multiply-adds round differently from Python's)."""
    for j in range(n):
        d = L[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            x = L[i, j]
            for k in range(j):
                x -= L[i, k] * L[j, k]
            L[i, j] = x / d


_dense_loops = numba.njit(**{**_kernel._JIT_LOOP, "cache": False})(_dense_loops_py)


def test_envelope_cholesky_is_the_dense_one_bit_for_bit():
    rng = np.random.default_rng(3)
    n, band = 40, 4
    A = np.zeros((n, n))
    for i in range(n):
        for j in range(max(0, i - band), i):
            A[i, j] = A[j, i] = rng.normal()
    A[np.arange(n), np.arange(n)] = 2 * band + 1.0  # diagonally dominant: SPD
    A[20:, :10] = A[:10, 20:] = 0.0
    A[25, 3] = A[3, 25] = 0.5  # one long row: the envelope, not the band, is what is kept
    L = A.copy()
    assert _kernel._cholesky(L, n)
    D = A.copy()
    _dense_loops(D, n)
    np.testing.assert_array_equal(np.tril(L), np.tril(D))
    np.testing.assert_allclose(np.tril(L), np.linalg.cholesky(A), rtol=0, atol=1e-13)
    bad = A.copy()
    bad[7, 7] = -1.0
    assert not _kernel._cholesky(bad, n)


def test_large_model_rows_are_banded_and_the_kernel_equals_numpy():
    small = _chain(BANDED_ROWS // 5 - 1).assemble()  # below the threshold: joints' order
    assert np.all(np.diff(small.dyn_rows) > 0)
    model = _chain(15)  # 75 rows
    asm = model.assemble()
    rows = asm.dyn_rows
    assert len(rows) >= BANDED_ROWS and not np.all(np.diff(rows) > 0)
    assert np.array_equal(np.sort(rows), asm.dyn_rows_all)  # a reordering, nothing dropped
    a = mb.simulate(model, method="rk4", t_end=0.01, dt=1e-3, reactions=True)
    b = mb.simulate(model, method="rk4-numba", t_end=0.01, dt=1e-3, reactions=True)
    assert b.stats["kernel"] == "numba"
    for key in ("r", "p", "v", "w"):
        assert np.max(np.abs(a.data[key] - b.data[key])) < 1e-9, key
    la, lb = a.multipliers(), b.multipliers()
    assert np.max(np.abs(la - lb)) < 1e-9 * np.max(np.abs(la))
