"""weighted_output_power: the weighted output power straight from the modal form.

Checked against closed forms (an oscillator under white noise, the quarter car), against the
PSD path (transfer_functions and psd_frequency_domain on the same nodes, to rounding), and for
its fallbacks (ill-conditioned eigenvectors, unstable models) and bad input.
"""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs.errors import InputError
from robustmbs.models import quarter_car_frf
from robustmbs.solvers import _power as power_module
from robustmbs.solvers import (
    delayed_inputs_mixing,
    delayed_inputs_psd_matrix,
    frequency_response,
    psd_frequency_domain,
    transfer_functions,
    weighted_output_power,
)


def gl_log_rule(lo: float, hi: float, panels: int, m: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss-Legendre in ln f over [lo, hi] Hz: nodes and weights [Hz]."""
    x, w = np.polynomial.legendre.leggauss(m)
    e = np.linspace(np.log(lo), np.log(hi), panels + 1)
    h = np.diff(e)[:, None] / 2
    u = e[:-1, None] + h + h * x
    return np.exp(u).ravel(), (h * w * np.exp(u)).ravel()


def lin_arrays(lin, names):
    """M, C, K, B, Dz, Dv, D of a LinearModel's vertical outputs ``names``."""
    Dz = np.stack([lin.outputs[n][0][:, 2] for n in names], axis=1)
    Dv = np.stack([lin.outputs[n][1][:, 2] for n in names], axis=1)
    D = np.stack([lin.outputs[n][2][:, :, 2] for n in names], axis=2)
    return lin.M, lin.C, lin.K, lin.B, Dz, Dv, D


def power_from_h(H, w, L):
    """The oracle: sum_j w_j sum_t |(H L)[o, t]|^2 from transfer functions (S, n_f, o, u)."""
    HL = H @ L
    return np.einsum("f,sfot->so", w, np.abs(HL) ** 2)


def base_excited_oscillator(zeta: float):
    """z'' + 2 zeta (z' - u') + (z - u) = 0; output the absolute acceleration z''."""
    M, K = np.eye(1)[None], np.eye(1)[None]
    C = 2 * zeta * np.eye(1)[None]
    B = np.zeros((1, 3, 1, 1))
    B[0, 0], B[0, 1] = 1.0, 2 * zeta
    Dz, Dv = -np.ones((1, 1, 1)), -2 * zeta * np.ones((1, 1, 1))
    D = np.zeros((1, 3, 1, 1))
    D[0, 0], D[0, 1] = 1.0, 2 * zeta
    return M, C, K, B, Dz, Dv, D


def test_base_excited_oscillator_matches_closed_form():
    # Reference: with a base acceleration of unit one-sided PSD the absolute acceleration has
    # the transmissibility T = (1 + 2 zeta s) / (s^2 + 2 zeta s + 1), and
    # int_0^inf |T|^2 df = (1 + 4 zeta^2) / (8 zeta) (the standard integral of a second-order
    # rational function). The rule covers [1e-6, 1e3] Hz; the tails left out are added to
    # first order (|T|^2 ~ 1 below, ~ (2 zeta / w)^2 above), leaving their second-order terms
    # (~1e-9) and the quadrature's error (seen 2e-10 in all): 1e-7 relative.
    zeta = 0.2
    f, wq = gl_log_rule(1e-6, 1e3, 80)
    w = wq / (2 * np.pi * f) ** 4  # displacement PSD of a unit-PSD base acceleration
    r = weighted_output_power(*base_excited_oscillator(zeta), f, w, np.ones((1, 1)))
    tails = 1e-6 + (2 * zeta) ** 2 / (4 * np.pi**2 * 1e3)
    exact = (1 + 4 * zeta**2) / (8 * zeta)
    assert r.power.shape == (1, 1) and not r.direct[0] and not r.unstable[0]
    assert abs((r.power[0, 0] + tails) / exact - 1) < 1e-7
    np.testing.assert_allclose(r.rms, np.sqrt(r.power))


def test_quarter_car_matches_closed_form_and_psd_path(qc, qc_lin):
    # Reference 1: quarter_car_frf (the exact 2-dof solution) on the same nodes; the engine's
    # linear model comes from central differences on a linear model, so the gap is round-off
    # amplified by the differences (seen 4e-11): 1e-6 relative. Reference 2: the PSD path
    # (frequency_response, modal) on the same nodes and weights: the same algebra summed in
    # another order, so rounding only (seen 2e-16): 1e-12. The unsprung output has the
    # feed-through kt/mu u + ct/mu u' and the tyre damping an order-1 input: both exercised.
    car, _ = qc
    f, wq = gl_log_rule(0.3, 40.0, 30)
    w = wq * 1e-4 / f**2  # any positive weights will do
    r = weighted_output_power(*lin_arrays(qc_lin, ["s", "u"]), f, w, np.ones((1, 1)))
    ref = quarter_car_frf(f, **car.params)
    exact = [np.sum(w * np.abs(ref["as"]) ** 2), np.sum(w * np.abs((2 * np.pi * f) ** 2 * ref["zu"]) ** 2)]
    np.testing.assert_allclose(r.power, np.broadcast_to(exact, (3, 2)), rtol=1e-6)
    H = frequency_response(qc_lin, f, ["s", "u"])
    np.testing.assert_allclose(r.power, power_from_h(H, w, np.ones((f.size, 1, 1))), rtol=1e-12)


def test_vehicle_equals_the_cross_spectral_psd_path(vehicle):
    # Reference: psd_frequency_domain, the diagonal of conj(H) S_in H^T with the cross-spectral
    # matrix of delayed tracks (delayed_inputs_psd_matrix): an independent implementation of
    # the input convention, so the mixing L (rear = front delayed) must reproduce it. Both
    # exact for the linear model; rounding of two summation orders (seen 4e-14): 1e-12.
    _, _, _, lin = vehicle
    f, wq = gl_log_rule(0.5, 17.0, 20)
    psd = 1e-5 / f**2
    tau = 2.7 / 6.0
    r = weighted_output_power(*lin_arrays(lin, ["P1", "P2"]), f, wq * psd, delayed_inputs_mixing(f, delay=tau),
                              threads=2)
    S = psd_frequency_domain(lin, f, delayed_inputs_psd_matrix(f, psd, delay=tau), ["P1", "P2"]).psd
    np.testing.assert_allclose(r.power, np.einsum("f,sof->so", wq, S), rtol=1e-12)
    assert not r.direct.any() and not r.unstable.any()


def random_model(rng, S=4, n=5, nu=3, no=2):
    """A damped model with inputs and feed-through of all three orders (u, u', u'')."""
    A = rng.standard_normal((S, n, n))
    M = A @ np.swapaxes(A, 1, 2) + n * np.eye(n)
    K = 10 * (M + rng.standard_normal((S, n, n)) * 0.1)
    Cd = rng.standard_normal((S, n, n))
    C = 0.3 * (Cd @ np.swapaxes(Cd, 1, 2) + np.eye(n))
    B = rng.standard_normal((S, 3, n, nu))
    Dz, Dv = rng.standard_normal((S, no, n)), rng.standard_normal((S, no, n))
    D = rng.standard_normal((S, 3, no, nu))
    return M, C, K, B, Dz, Dv, D


def test_all_input_orders_and_feed_through_equal_the_direct_solve():
    # Reference: transfer_functions(method="direct"), one complex solve per frequency (the
    # oracle), for a model with B0, B1, B2 and D0, D1, D2 all non-zero, complex mixing from a
    # Cholesky factor of a random Hermitian S_in (L = conj(chol)). The orders absorbed into the
    # residues and the constants R (G1 + A G2) + s R G2 are exact algebra: rounding of the
    # modal form (seen 4e-16), asserted at 1e-10.
    rng = np.random.default_rng(7)
    model = random_model(rng)
    f = np.linspace(0.05, 3.0, 60)
    w = rng.uniform(0.5, 1.0, f.size)
    X = rng.standard_normal((f.size, 3, 3)) + 1j * rng.standard_normal((f.size, 3, 3))
    Sin = X @ np.conj(np.swapaxes(X, 1, 2)) + np.eye(3)
    L = np.conj(np.linalg.cholesky(Sin))
    r = weighted_output_power(*model, f, w, L)
    H = transfer_functions(*model, f, method="direct")
    np.testing.assert_allclose(r.power, power_from_h(H, w, L), rtol=1e-10)
    # the same through the cross-spectral form: sum_j w_j diag(conj(H) S_in H^T)
    Sy = np.einsum("sfoi,fij,sfoj,f->so", np.conj(H), Sin, H, w).real
    np.testing.assert_allclose(r.power, Sy, rtol=1e-10)


def test_threads_do_not_change_the_numbers():
    # threads split the samples only: the result is bitwise the same
    rng = np.random.default_rng(3)
    model = random_model(rng, S=12)
    f = np.linspace(0.1, 2.0, 40)
    a = weighted_output_power(*model, f, np.ones(f.size), np.eye(3)[:, :2])
    b = weighted_output_power(*model, f, np.ones(f.size), np.eye(3)[:, :2], threads=3)
    np.testing.assert_array_equal(a.power, b.power)


def test_fallback_to_the_direct_solve(monkeypatch):
    # With the eigenvector condition threshold at 1 every sample is "ill conditioned" and
    # solved per frequency: the same numbers as the modal form to rounding (seen 1e-14).
    rng = np.random.default_rng(5)
    model = random_model(rng)
    f = np.linspace(0.1, 2.0, 30)
    modal = weighted_output_power(*model, f, np.ones(f.size), np.eye(3))
    monkeypatch.setattr(power_module, "_MAX_EIGVEC_CONDITION", 1.0)
    direct = weighted_output_power(*model, f, np.ones(f.size), np.eye(3))
    assert direct.direct.all() and not modal.direct.any()
    np.testing.assert_allclose(direct.power, modal.power, rtol=1e-10)
    np.testing.assert_array_equal(direct.unstable, modal.unstable)


def test_critically_damped_oscillator_still_matches_closed_form():
    # A double (defective) eigenvalue at zeta = 1: the eigenvectors are nearly parallel, so
    # the modal form is not trusted and the direct fallback answers (seen; a modal form with
    # a condition number just under the 1e10 threshold would lose up to ~1e-6). Reference:
    # the closed form of the first test (seen 6e-12), asserted at 1e-6.
    f, wq = gl_log_rule(1e-6, 1e3, 80)
    r = weighted_output_power(*base_excited_oscillator(1.0), f, wq / (2 * np.pi * f) ** 4, np.ones((1, 1)))
    tails = 1e-6 + 4.0 / (4 * np.pi**2 * 1e3)
    assert r.direct[0]
    assert abs((r.power[0, 0] + tails) / (5.0 / 8.0) - 1) < 1e-6


def test_unstable_model_is_flagged():
    # negative damping: the modal "power" exists as a number, but the sample is flagged
    M, C, K, B, Dz, Dv, D = base_excited_oscillator(0.1)
    C = np.concatenate([C, -C])
    r = weighted_output_power(np.concatenate([M, M]), C, np.concatenate([K, K]), np.concatenate([B, B]),
                              np.concatenate([Dz, Dz]), np.concatenate([Dv, Dv]), np.concatenate([D, D]),
                              [0.1, 0.2], [1.0, 1.0], np.ones((1, 1)))
    assert r.unstable.tolist() == [False, True] and np.all(np.isfinite(r.power))


def test_delayed_mixing_is_a_factor_of_the_delayed_psd_matrix():
    # psd conj(L) L^T must be delayed_inputs_psd_matrix (its documented convention)
    f = np.array([0.0, 0.7, 3.1])
    L = delayed_inputs_mixing(f, delay=0.3, n_tracks=2)
    S = delayed_inputs_psd_matrix(f, np.full(3, 2.0), delay=0.3, n_tracks=2)
    np.testing.assert_allclose(2.0 * np.conj(L) @ np.swapaxes(L, 1, 2), S, atol=1e-15)
    with pytest.raises(InputError, match=r"`delay` must be >= 0 s, got -1"):
        delayed_inputs_mixing(f, delay=-1)
    with pytest.raises(InputError, match=r"`n_tracks` must be an integer >= 1, got 0"):
        delayed_inputs_mixing(f, delay=0.1, n_tracks=0)


def test_bad_input_names_argument_and_value():
    M, C, K, B, Dz, Dv, D = base_excited_oscillator(0.1)
    f, w, L = [0.5, 1.0], [1.0, 1.0], np.ones((1, 1))
    with pytest.raises(InputError, match=r"`C` must have shape \(1, 1, 1\).*got \(1, 2, 2\)"):
        weighted_output_power(M, np.zeros((1, 2, 2)), K, B, Dz, Dv, D, f, w, L)
    with pytest.raises(InputError, match=r"`K` must be finite, got 1 non-finite"):
        weighted_output_power(M, C, K * np.nan, B, Dz, Dv, D, f, w, L)
    with pytest.raises(InputError, match=r"`B` must have 4 dimensions, got shape \(1, 1, 1\)"):
        weighted_output_power(M, C, K, B[:, 0], Dz, Dv, D, f, w, L)
    with pytest.raises(InputError, match=r"`weights` must be finite and >= 0, got min -1.0"):
        weighted_output_power(M, C, K, B, Dz, Dv, D, f, [1.0, -1.0], L)
    with pytest.raises(InputError, match=r"`weights` must have the shape of `f` \(2,\), got \(3,\)"):
        weighted_output_power(M, C, K, B, Dz, Dv, D, f, [1.0, 1.0, 1.0], L)
    with pytest.raises(InputError, match=r"`mixing` must have shape \(n_f, n_u, n_t\) = \(2, 1, n_t\)"):
        weighted_output_power(M, C, K, B, Dz, Dv, D, f, w, np.ones((2, 1)))
    with pytest.raises(InputError, match=r"`f` must be >= 0 Hz, got min -1.0"):
        weighted_output_power(M, C, K, B, Dz, Dv, D, [-1.0, 1.0], w, L)
    with pytest.raises(InputError, match=r"`threads` must be an integer >= 1, got 0"):
        weighted_output_power(M, C, K, B, Dz, Dv, D, f, w, L, threads=0)
