"""weighted_output_power: the weighted output power straight from the modal form.

Checked against closed forms (an oscillator under white noise, the quarter car), against the
PSD path (transfer_functions and psd_frequency_domain on the same nodes, to rounding), and for
its fallbacks (ill-conditioned eigenvectors, unstable models) and bad input. The modal form
has two routes, the real Schur form (the default) and dgeev (its fallback where the QR
iteration fails, forced here through the private ``_MODAL_ROUTE``), taken where the rows it
carries through the QR iteration (outputs + input columns, m) are fewer than the states N.
The closed-form tests run with both settings: the quarter car with one output (m = 3 < N = 4),
the random models and the vehicle take the Schur route by default; the one-degree-of-freedom
oscillators and the two-output quarter car (m >= N) take dgeev either way. The vehicle at the
corners of the design box compares the routes with each other and with the direct solve.
"""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs.errors import InputError
from robustmbs.models import quarter_car_frf
from robustmbs.solvers import _power as power_module
from robustmbs.solvers import _power_kernels as kernels
from robustmbs.solvers import (
    delayed_inputs_mixing,
    delayed_inputs_psd_matrix,
    frequency_response,
    psd_frequency_domain,
    transfer_functions,
    weighted_output_power,
)
from robustmbs.solvers._frequency import state_matrix

ROUTES = {"schur": kernels.ROUTE_SCHUR, "dgeev": kernels.ROUTE_DGEEV}


@pytest.fixture(params=sorted(ROUTES))
def route(request, monkeypatch):
    """Each modal route in turn: the Schur form (default) and dgeev (the fallback, forced)."""
    monkeypatch.setattr(power_module, "_MODAL_ROUTE", ROUTES[request.param])
    return request.param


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


def test_base_excited_oscillator_matches_closed_form(route):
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


def test_quarter_car_matches_closed_form_and_psd_path(qc, qc_lin, route):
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


def random_model(rng, S=4, n=8, nu=3, no=2):
    """A damped model with inputs and feed-through of all three orders (u, u', u'').
    With n = 8 the rows the Schur route carries (2 outputs + 3 orders x 3 inputs = 11) are
    fewer than the 16 states, so that route is the one taken (kernels.modal_form)."""
    A = rng.standard_normal((S, n, n))
    M = A @ np.swapaxes(A, 1, 2) + n * np.eye(n)
    K = 10 * (M + rng.standard_normal((S, n, n)) * 0.1)
    Cd = rng.standard_normal((S, n, n))
    C = 0.3 * (Cd @ np.swapaxes(Cd, 1, 2) + np.eye(n))
    B = rng.standard_normal((S, 3, n, nu))
    Dz, Dv = rng.standard_normal((S, no, n)), rng.standard_normal((S, no, n))
    D = rng.standard_normal((S, 3, no, nu))
    return M, C, K, B, Dz, Dv, D


def test_all_input_orders_and_feed_through_equal_the_direct_solve(route):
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


def test_threads_do_not_change_the_numbers(route):
    # threads split the samples only: the result is bitwise the same
    rng = np.random.default_rng(3)
    model = random_model(rng, S=12)
    f = np.linspace(0.1, 2.0, 40)
    a = weighted_output_power(*model, f, np.ones(f.size), np.eye(3)[:, :2])
    b = weighted_output_power(*model, f, np.ones(f.size), np.eye(3)[:, :2], threads=3)
    np.testing.assert_array_equal(a.power, b.power)


def test_fallback_to_the_direct_solve(monkeypatch, route):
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


def test_critically_damped_oscillator_still_matches_closed_form(route):
    # A double (defective) eigenvalue at zeta = 1: the eigenvectors are nearly parallel, so
    # the modal form is not trusted and the direct fallback answers (seen; a modal form with
    # a condition number just under the 1e10 threshold would lose up to ~1e-6). Reference:
    # the closed form of the first test (seen 6e-12), asserted at 1e-6.
    f, wq = gl_log_rule(1e-6, 1e3, 80)
    r = weighted_output_power(*base_excited_oscillator(1.0), f, wq / (2 * np.pi * f) ** 4, np.ones((1, 1)))
    tails = 1e-6 + 4.0 / (4 * np.pi**2 * 1e3)
    assert r.direct[0]
    assert abs((r.power[0, 0] + tails) / (5.0 / 8.0) - 1) < 1e-6


def test_unstable_model_is_flagged(route):
    # negative damping: the modal "power" exists as a number, but the sample is flagged
    M, C, K, B, Dz, Dv, D = base_excited_oscillator(0.1)
    C = np.concatenate([C, -C])
    r = weighted_output_power(np.concatenate([M, M]), C, np.concatenate([K, K]), np.concatenate([B, B]),
                              np.concatenate([Dz, Dz]), np.concatenate([Dv, Dv]), np.concatenate([D, D]),
                              [0.1, 0.2], [1.0, 1.0], np.ones((1, 1)))
    assert r.unstable.tolist() == [False, True] and np.all(np.isfinite(r.power))


@pytest.fixture(scope="module")
def vehicle_bank():
    """Four varied samples of the study's vehicle, linearised once at d_init, with the
    damping slopes of d3 and d5 (the study's affine model)."""
    from robustmbs.study import case_of, default_config, sample_parameters
    from robustmbs.study._case_frequency import linear_arrays

    case = case_of(default_config())
    assert case.design_names == ("d3", "d5")  # slopes C_0, Dv_0 (d3) and C_1, Dv_1 (d5)
    params, mult = sample_parameters(case, np.arange(4), 1.0)
    arrays = linear_arrays(case, params, mult, case.d_init, slopes=True)
    return np.asarray(case.d_init, float), arrays


def vehicle_at(d0, arrays, designs):
    """The bank's model at each design (d3, d5), stacked design-major: S = 4 per design."""
    parts = []
    for d3, d5 in designs:
        a3, a5 = d3 - d0[0], d5 - d0[1]
        parts.append((arrays["M"], arrays["C"] + a3 * arrays["C_0"] + a5 * arrays["C_1"], arrays["K"], arrays["B"],
                      arrays["Dz"], arrays["Dv"] + a3 * arrays["Dv_0"] + a5 * arrays["Dv_1"], arrays["D"]))
    return tuple(np.concatenate(x) for x in zip(*parts, strict=True))


def test_schur_route_equals_dgeev_route_and_direct_solve_on_the_vehicle(vehicle_bank, monkeypatch):
    # Four samples at d_init and at the four corners of the design box [200, 4000] x
    # [100, 2000] N s/m (the least damped corner has the sharpest peaks). Reference 1: the
    # dgeev route (forced); reference 2: the oracle, one complex solve per frequency
    # (transfer_functions, method="direct"). Each is a rounding-level computation on a
    # 68-state matrix whose eigenvector condition number is ~1e2 (balanced, Schur route) to
    # ~3e3 (dgeev's V): seen 1.4e-13 between the routes and 2.2e-13 from the direct solve
    # on the power (both routes alike); asserted at 2e-12 (G = sqrt(P): half that).
    d0, arrays = vehicle_bank
    model = vehicle_at(d0, arrays, [d0, (200.0, 100.0), (200.0, 2000.0), (4000.0, 100.0), (4000.0, 2000.0)])
    f, wq = gl_log_rule(0.5, 17.3, 24)
    w = wq * 1e-5 / f**2
    L = delayed_inputs_mixing(f, delay=2.7 / 6.1)
    schur = weighted_output_power(*model, f, w, L, threads=2)
    monkeypatch.setattr(power_module, "_MODAL_ROUTE", kernels.ROUTE_DGEEV)
    dgeev = weighted_output_power(*model, f, w, L, threads=2)
    assert not (schur.direct.any() or dgeev.direct.any() or schur.unstable.any())
    direct = power_from_h(transfer_functions(*model, f, method="direct"), w, L)
    np.testing.assert_allclose(schur.power, dgeev.power, rtol=2e-12)
    np.testing.assert_allclose(schur.power, direct, rtol=2e-12)
    np.testing.assert_allclose(dgeev.power, direct, rtol=2e-12)
    # the routes are distinct computations (not one falling back to the other)
    assert not np.array_equal(schur.power, dgeev.power)


def modal_inputs(M, C, K, B, Dz, Dv):
    """What the kernels give modal_form: X = M^-1 [K, C, B_0, B_1, B_2] and the rows."""
    return np.linalg.solve(M, np.concatenate([K, C, *B], axis=1)), Dz, Dv


def test_modal_form_takes_the_schur_route_and_flags_defective_modes(vehicle_bank):
    # The default route must be the Schur form itself, not its dgeev fallback, on a vehicle
    # sample (68 states, 17 rows carried), a random model (16 states, 11 rows) and the
    # quarter car (4 states, 3 rows); a model that would carry as many rows as it has states
    # (the oscillators below: 2 states, 3 rows) takes dgeev on either route (the Schur
    # route's buffer and savings need m < N); ROUTE_DGEEV forces dgeev. The critically damped oscillator
    # (a double, defective eigenvalue: condition number ~1e16 on both routes) is flagged by
    # both, a lightly damped one (~1.1 and ~1.2) by neither.
    _, arrays = vehicle_bank
    vehicle = tuple(arrays[k][0] for k in ("M", "C", "K", "B", "Dz", "Dv"))
    rng = np.random.default_rng(7)
    rand = tuple(x[0] for x in random_model(rng)[:6])
    quarter = (np.diag([400.0, 40.0]), np.array([[1500.0, -1500.0], [-1500.0, 1600.0]]),
               np.array([[2e4, -2e4], [-2e4, 2.2e5]]), np.array([[[0.0], [2e5]], [[0.0], [100.0]]]),
               np.array([[-50.0, 50.0]]), np.array([[-3.75, 3.75]]))
    for M, C, K, B, Dz, Dv in (vehicle, rand, quarter):
        X, Rz, Rv = modal_inputs(M, C, K, B, Dz, Dv)
        N = 2 * M.shape[0]
        small = Rz.shape[0] + X.shape[1] - N >= N
        assert not small
        lam = np.linalg.eigvals(state_matrix(M[None], C[None], K[None])[0][0])
        for rt in (kernels.ROUTE_SCHUR, kernels.ROUTE_DGEEV):
            status, used, wr, wi, RV, Y = kernels.modal_form(X, Rz, Rv, 1e10, kernels.LAPACK, rt)
            assert (status, used) == (kernels.MODAL_OK, rt)
            assert RV.shape == (Rz.shape[0], N) and Y.shape == (N, X.shape[1] - N)
            # the same eigenvalues as numpy's (a pair stored as wr +/- i wi, wi > 0 first)
            assert np.all(wi[:-1][wi[:-1] > 0] == -wi[1:][wi[:-1] > 0])
            np.testing.assert_allclose(np.sort_complex(wr + 1j * wi), np.sort_complex(lam),
                                       rtol=0, atol=1e-9 * np.abs(lam).max())
    for zeta, expected in ((1.0, kernels.MODAL_ILL_CONDITIONED), (0.1, kernels.MODAL_OK)):
        M, C, K, B, Dz, Dv, _ = base_excited_oscillator(zeta)
        X, Rz, Rv = modal_inputs(M[0], C[0], K[0], B[0], Dz[0], Dv[0])
        assert Rz.shape[0] + X.shape[1] - 2 >= 2  # m >= N
        for rt in (kernels.ROUTE_SCHUR, kernels.ROUTE_DGEEV):
            assert kernels.modal_form(X, Rz, Rv, 1e10, kernels.LAPACK, rt)[:2] == (expected, kernels.ROUTE_DGEEV)
    # the Schur route's own flag: two uncoupled critically damped oscillators (a defective
    # double eigenvalue -1 twice; 4 states, 1 output row + 1 input column carried)
    M2, C2, K2 = np.eye(2), 2.0 * np.eye(2), np.eye(2)
    B0 = np.ones((1, 2, 1))  # the displacement order only
    X2, Rz2, Rv2 = modal_inputs(M2, C2, K2, B0, np.array([[1.0, 1.0]]), np.zeros((1, 2)))
    assert Rz2.shape[0] + X2.shape[1] - 4 < 4
    assert kernels.modal_form(X2, Rz2, Rv2, 1e10, kernels.LAPACK, kernels.ROUTE_SCHUR)[:2] == (
        kernels.MODAL_ILL_CONDITIONED, kernels.ROUTE_SCHUR)
    # non-finite matrices never reach LAPACK (which would only print "illegal value")
    X[0, 0] = np.inf
    assert kernels.modal_form(X, Rz, Rv, 1e10, kernels.LAPACK, kernels.ROUTE_SCHUR)[0] == kernels.MODAL_FAILED


def test_badly_scaled_vehicle_coordinates_give_the_same_power(vehicle_bank, route):
    # As below, on a vehicle sample (the Schur route is taken there: 17 rows carried, 68
    # states): z = S zeta with S = diag(1e-3 .. 1e3) spreads the state matrix's entries over
    # 1e12; dgebal's exact scaling and its inverse on R's columns and G's rows keep the power
    # equal to the SI model's to rounding: seen 3.5e-13 (Schur) and 2.0e-13 (dgeev) on four
    # samples, 2.3e-9 on the Schur route with the balancing switched off; asserted at 1e-10.
    _, arrays = vehicle_bank
    M, C, K, B, Dz, Dv = (arrays[k][:1] for k in ("M", "C", "K", "B", "Dz", "Dv"))
    D = arrays["D"][:1]
    Sd = np.diag(np.geomspace(1e-3, 1e3, M.shape[1]))
    f, wq = gl_log_rule(0.5, 80.0, 12)
    w = wq * 1e-4 / f**2
    L = np.ones((4, 1))  # the four wheels as one input
    ref = weighted_output_power(M, C, K, B, Dz, Dv, D, f, w, L)
    scaled = weighted_output_power(Sd @ M @ Sd, Sd @ C @ Sd, Sd @ K @ Sd, Sd @ B, Dz @ Sd, Dv @ Sd, D, f, w, L)
    assert not scaled.direct.any()
    np.testing.assert_allclose(scaled.power, ref.power, rtol=1e-10)


def test_badly_scaled_coordinates_give_the_same_power(qc_lin, route):
    # The transfer functions do not depend on the units of the coordinates: z = S zeta with
    # S = diag(1e-4, ..., 1e4) gives M' = S M S (C, K alike), B' = S B, Dz' = Dz S,
    # Dv' = Dv S and the same power. The state matrix's entries then spread over 1e16: the
    # Schur route (taken here: one output, m = 3 < N = 4) balances it (dgebal's scaling, exact
    # powers of 2) and its inverse transforms go on R's columns and G's rows; with balancing
    # switched off this test saw 1.3e-8, with it the scaled model agrees with the SI one to
    # rounding: 1e-10.
    M, C, K, B, Dz, Dv, D = lin_arrays(qc_lin, ["u"])
    Sd = np.diag(np.geomspace(1e-4, 1e4, M.shape[1]))
    f, wq = gl_log_rule(0.3, 40.0, 30)
    w = wq * 1e-4 / f**2
    ref = weighted_output_power(M, C, K, B, Dz, Dv, D, f, w, np.ones((1, 1)))
    scaled = weighted_output_power(Sd @ M @ Sd, Sd @ C @ Sd, Sd @ K @ Sd, Sd @ B, Dz @ Sd, Dv @ Sd, D, f, w,
                                   np.ones((1, 1)))
    assert not scaled.direct.any()
    np.testing.assert_allclose(scaled.power, ref.power, rtol=1e-10)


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
