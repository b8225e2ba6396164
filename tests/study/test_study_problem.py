"""The ride-comfort problem: the affine-damping trick, the modal FRF against its oracle, the
wheel-input PSD, the calibration and the time path against the frequency path."""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs import multibody as mb
from robustmbs.comfort import weighted_rms, weighting
from robustmbs.errors import InputError
from robustmbs.stochastic import IsoRoad, wheel_psd_matrix
from robustmbs.stochastic._seeds import sample_generator
from robustmbs.study import calibrate_speed, default_config, parameter_space
from robustmbs.study._problem import (
    POINTS,
    LinearBank,
    RideComfortProblem,
    affine_linear_model,
    apply_design,
    build_vehicle,
    frequency_grid,
    frequency_rule,
    linear_model_at,
    response_psd,
    sample_parameters,
    time_run,
)

CFG = default_config()
ROAD = IsoRoad("D")


@pytest.fixture(scope="module")
def linearised():
    params = sample_parameters(CFG, [0, 1], 1.0)
    arrays, base = affine_linear_model(CFG, params, CFG.design.d_init)
    return params, arrays, base


def test_affine_damping_equals_direct_linearisation(linearised):
    # Reference: mb.linearize at the other design itself (new equilibrium, new linearisation).
    # C and Dv are exactly affine in (d3, d5), so the only gap is the finite differences of
    # both linearisations (central, eps = 1e-6): round-off of order 1e-16 |a| / eps, far
    # below the 1e-7 relative tolerance.
    params, arrays, base = linearised
    veh, asm = build_vehicle(CFG)
    d = np.array([900.0, 1200.0])
    p2 = params.copy()
    apply_design(CFG, p2, d)
    bm = asm.bind(p2, inputs={n: mb.Signal(np.zeros(4), 1.0) for n in asm.input_names})
    direct = mb.linearize(bm, points=veh.observation_points)
    trick = linear_model_at(base, arrays, CFG.design.d_init, d)
    scale = np.max(np.abs(direct.C))
    assert np.max(np.abs(trick.C - direct.C)) < 1e-7 * scale
    for p in POINTS:
        dv_t, dv_d = trick.outputs[p][1][:, 2], direct.outputs[p][1][:, 2]
        assert np.max(np.abs(dv_t - dv_d)) < 1e-7 * np.max(np.abs(dv_d))
    # what does not depend on d: the equilibrium, M, K, B, Dz
    assert np.max(np.abs(direct.K - base.K)) < 1e-6 * np.max(np.abs(base.K))
    assert np.allclose(direct.M, base.M, rtol=1e-9, atol=1e-9 * np.max(np.abs(base.M)))
    assert np.allclose(direct.equilibrium.state.r, base.equilibrium.state.r, atol=1e-9)


def test_modal_frf_equals_solve_per_frequency(linearised):
    # Reference: the obvious oracle, one linear solve (K - w^2 M + i w C) Z = B per frequency.
    # Both are exact; the gap is round-off amplified by the eigenvector condition number.
    _, arrays, _ = linearised
    f = frequency_grid(CFG, 6.0)
    ds = np.array([[2217.0, 318.0], [200.0, 100.0], [4000.0, 2000.0]])
    kw = {"speed": 6.0, "wheelbase": 2.7, "road": ROAD}
    a = response_psd(arrays, CFG.design.d_init, ds, f, **kw)
    b = response_psd(arrays, CFG.design.d_init, ds, f, method="direct", **kw)
    assert a.shape == (3, 2, 2, f.size)
    assert np.max(np.abs(a - b)) < 1e-9 * np.max(b)


def test_wheel_inputs_psd_is_the_cross_spectral_form(linearised):
    # Reference: the diagonal of conj(H) S_in H^T with S_in from stochastic.wheel_psd_matrix
    # (its documented convention); here H is rebuilt from the direct solve.
    _, arrays, _ = linearised
    f = np.array([0.8, 1.3, 4.5, 11.0])
    w = 2 * np.pi * f
    s = 1j * w[None, :, None, None]
    C, Dv = arrays["C0"], arrays["Dv0"]
    Z = np.linalg.solve(arrays["K"][:, None] + s**2 * arrays["M"][:, None] + s * C[:, None],
                        (arrays["B"][:, None, 0] + s * arrays["B"][:, None, 1]).astype(complex))
    H = (arrays["Dz"][:, None] + s * Dv[:, None]) @ Z  # (S, n_f, 2, 4)
    S_in = wheel_psd_matrix(ROAD, f, speed=6.0, wheelbase=2.7)
    ref = np.einsum("swpi,wij,swpj->spw", np.conj(H), S_in, H).real
    got = response_psd(arrays, CFG.design.d_init, [CFG.design.d_init], f, speed=6.0, wheelbase=2.7, road=ROAD)[0]
    assert np.allclose(got, ref, rtol=1e-9, atol=0)


def test_calibrated_speed_matches_the_target():
    # Reference: REFERENCE_VEHICLE.md: G1 = 0.82 at about 6 m/s in another multibody code.
    v, info = calibrate_speed(CFG)
    assert info["target"] == 0.82 and abs(info["nominal_G"][0] - 0.82) < 1e-6
    assert 4.5 < v < 7.5
    assert 0.8 < info["nominal_G"][1] < 1.1


def test_common_random_numbers_and_level_zero():
    # Sample i draws the same germs whatever the design, the batch, or the level's size.
    space = parameter_space(CFG)
    a = space.sample(CFG.seed, [0, 1, 2])
    b = space.sample(CFG.seed, [2])
    assert np.array_equal(a["kt_fl"][2:], b["kt_fl"]) and np.array_equal(a["body.inertia"][2:], b["body.inertia"])
    zero = parameter_space(CFG, 0.0).sample(CFG.seed, [0, 5])
    assert np.all(zero["kt_fl"] == 190000.0) and np.all(zero["seat_fl.mass"] == 85.0)
    assert np.all(zero["body.com"] == 0.0)


def test_problem_rows_follow_samples(linearised):
    _, arrays, _ = linearised
    bank = LinearBank(arrays, np.array([True, False]), CFG.design.d_init)
    prob = RideComfortProblem(CFG, speed=6.0, bank=lambda level: bank, n_samples=2)
    G, ok = prob.performance_batch([[2217.0, 318.0], [665.0, 669.0]])
    assert G.shape == (2, 2, 2) and ok.tolist() == [[True, False], [True, False]]
    assert np.all(np.isnan(G[:, 1])) and np.all(G[:, 0] > 0)
    g1, _ = prob.performance([665.0, 669.0])
    assert np.array_equal(g1[0], G[1, 0])


def test_time_path_agrees_with_frequency_path_on_the_nominal_model():
    # Reference: the frequency path (exact PSD of the linearised model). The nominal vehicle
    # is nearly linear about its equilibrium, so the gap is the periodogram's statistical
    # error: G^2 is a sum over bins of chi-square(2) ordinates (random road amplitudes), of
    # relative standard deviation sqrt(sum q^2) / sum q with q = Wk^2 S on the bins; the Hann
    # taper correlates neighbours (about doubles the variance). Tolerance: 4 sigma on G.
    cfg = CFG.with_budget(time_duration=40.0, time_dt=1 / 256, time_transient=2.0)
    run = time_run(cfg, [cfg.design.d_init], 6.0, 0.0, [0], [sample_generator(cfg.seed, 0, "excitation")])
    assert run["status"][0] == 0
    params = sample_parameters(cfg, [0], 0.0)
    arrays, _ = affine_linear_model(cfg, params, cfg.design.d_init)
    f = run["f"][(run["f"] > 0.0) & (run["f"] <= 81.0)]
    S = response_psd(arrays, cfg.design.d_init, [cfg.design.d_init], f, speed=6.0, wheelbase=2.7, road=ROAD)[0, 0]
    q = weighting(f, "Wk") ** 2 * S * ((f >= 0.5) & (f <= 80.0))
    rel_sd_G = 0.5 * np.sqrt(2.0 * np.sum(q**2, axis=-1)) / np.sum(q, axis=-1)
    G_freq = weighted_rms(f, S, band=(0.5, 80.0))
    G_time = run["G"][0, 0]
    assert np.all(np.abs(G_time / G_freq - 1.0) < 4 * rel_sd_G), (G_time, G_freq, rel_sd_G)


def test_agrees_with_the_solvers_layer_at_another_design(linearised):
    # Reference: robustmbs.solvers.psd_frequency_domain, an independent implementation of
    # conj(H) S_in H^T on a LinearModel; here fed the model of linear_model_at (the affine
    # trick). Both are exact for the linear model: agreement to round-off.
    from robustmbs.solvers import psd_frequency_domain

    _, arrays, base = linearised
    d = np.array([665.0, 669.0])
    f = np.geomspace(0.5, 80.0, 60)
    lm = linear_model_at(base, arrays, CFG.design.d_init, d)
    ref = psd_frequency_domain(lm, f, wheel_psd_matrix(ROAD, f, speed=6.0, wheelbase=2.7), list(POINTS)).psd
    got = response_psd(arrays, CFG.design.d_init, [d], f, speed=6.0, wheelbase=2.7, road=ROAD)[0]
    assert np.allclose(got, ref, rtol=1e-8, atol=1e-12 * np.max(ref))


# -- the Eq. (7) rule and G straight from the modal form ----------------------------------------
def test_frequency_rule_covers_the_road_band_inside_the_comfort_band():
    # Reference: exact integrals. On [a, b] = [0.5, 2.83 V] Hz (the road PSD is zero above its
    # band) the rule integrates smooth functions of ln f to rounding: int df = b - a and
    # int f^-2 df = 1/a - 1/b, to 1e-12 relative (8-node Gauss-Legendre on panels 0.07 wide
    # in ln f is exact far beyond that for these).
    f, w = frequency_rule(CFG, 6.0)
    a, b = 0.5, 2.83 * 6.0
    assert f.size == 400 and np.all(np.diff(f) > 0) and np.all(w > 0)
    assert a < f[0] and f[-1] < b
    assert abs(w.sum() / (b - a) - 1) < 1e-12
    assert abs(np.sum(w / f**2) / (1 / a - 1 / b) - 1) < 1e-12
    np.testing.assert_array_equal(frequency_grid(CFG, 6.0), f)
    # nodes rounded up to whole panels of 8
    assert frequency_rule(CFG.with_changes("solver", n_frequencies=100), 6.0)[0].size == 104
    # at 40 m/s the road band [0.44, 113] Hz covers the comfort band: the rule is [0.5, 80]
    w40 = frequency_rule(CFG, 40.0)[1]
    assert abs(w40.sum() / 79.5 - 1) < 1e-12
    with pytest.raises(InputError, match=r"road band at speed 0.1 m/s.*must overlap the comfort band"):
        frequency_rule(CFG, 0.1)


def _fine_psd_path(arrays, ds, speed=6.0):
    """G by the PSD path on a 12 800-point log grid and the trapezoid (the former method)."""
    f = np.geomspace(0.5, 80.0, 12800)
    top = ROAD.frequency_band(speed)[1]
    f = np.union1d(f, [top, top * (1.0 + 1e-9)])
    S = response_psd(arrays, CFG.design.d_init, ds, f, speed=speed, wheelbase=2.7, road=ROAD)
    return weighted_rms(f, S, kind="Wk", band=(0.5, 80.0))


def test_performance_batch_equals_the_psd_path(linearised):
    # Reference: the former path (PSD arrays of response_psd, trapezoid of weighted_rms) on a
    # 12 800-point grid, whose own error is ~3e-8 (2e-6 at 1600 points, second order). The new
    # rule's error is 1.3e-6 at the least damped corner and 1e-12 at d_init (bench_frequency.py,
    # 200 samples): tolerances 5e-6 at the corners, 1e-7 at d_init.
    _, arrays, _ = linearised
    ds = np.array([[2217.0, 318.0], [200.0, 100.0], [4000.0, 2000.0]])
    bank = LinearBank(arrays, np.ones(2, bool), CFG.design.d_init)
    prob = RideComfortProblem(CFG, speed=6.0, bank=lambda level: bank, n_samples=2)
    G, ok = prob.performance_batch(ds)
    ref = _fine_psd_path(arrays, ds)
    assert ok.all() and G.shape == (3, 2, 2)
    assert np.max(np.abs(G[0] / ref[0] - 1)) < 1e-7
    assert np.max(np.abs(G / ref - 1)) < 5e-6
    # more nodes converge on it: 12 800 Gauss-Legendre nodes agree with the fine trapezoid
    # to the latter's error (1e-7)
    fine = RideComfortProblem(CFG.with_changes("solver", n_frequencies=12800), speed=6.0,
                              bank=lambda level: bank, n_samples=2)
    assert np.max(np.abs(fine.performance_batch(ds)[0] / ref - 1)) < 1e-7


def test_rank_update_and_line_equal_the_plain_path(linearised):
    # Reference: the plain path (one eigendecomposition per design and sample). The grouped
    # path (one per d5) and the line (one per d5, kept) are exact algebra of the same modal
    # forms: rounding (seen 1e-13), asserted at 1e-10.
    _, arrays, _ = linearised
    bank = LinearBank(arrays, np.ones(2, bool), CFG.design.d_init)
    prob = RideComfortProblem(CFG, speed=6.0, bank=lambda level: bank, n_samples=2, threads=2)
    d3s, d5s = [200.0, 1500.0, 4000.0], [100.0, 669.0]
    grid = np.array([[a, b] for a in d3s for b in d5s] + [[900.0, 333.0]])
    G_plain, ok_plain = prob.performance_batch(grid)
    G_rank, ok_rank = prob.performance_batch(grid, rank_update=True)
    np.testing.assert_allclose(G_rank, G_plain, rtol=1e-10)
    np.testing.assert_array_equal(ok_rank, ok_plain)
    n0 = prob.n_evaluations
    line = prob.line(669.0)
    G_line, ok_line = line.G(d3s)
    np.testing.assert_allclose(G_line, G_plain[grid[:, 1] == 669.0], rtol=1e-10)
    assert ok_line.all() and prob.n_evaluations == n0 + 3
    assert line.nbytes == 2 * prob.f.size * 392  # 24 complex + 1 real per sample and node
    G_more, _ = line.G(2217.0)  # a further d3 at the same d5
    np.testing.assert_allclose(G_more[0], prob.performance([2217.0, 669.0])[0], rtol=1e-10)
    with pytest.raises(InputError, match=r"`d3s` must be a 1-D array of finite dampings"):
        line.G([np.nan])


def test_unstable_or_invalid_samples_are_not_ok(linearised):
    # Failure is data: a sample whose linear model is unstable (negative damping) gets ok
    # False and NaN G at every design, by both paths, and the line; the other sample is kept.
    _, arrays, _ = linearised
    bad = {k: v.copy() for k, v in arrays.items()}
    for k in ("C0", "C3", "C5"):
        bad[k][1] *= -1.0
    bank = LinearBank(bad, np.ones(2, bool), CFG.design.d_init)
    prob = RideComfortProblem(CFG, speed=6.0, bank=lambda level: bank, n_samples=2)
    for G, ok in (prob.performance_batch([[2217.0, 318.0], [500.0, 318.0]], rank_update=rank)
                  for rank in (False, True)):
        assert ok.tolist() == [[True, False], [True, False]]
        assert np.all(np.isnan(G[:, 1])) and np.all(G[:, 0] > 0)
    G, ok = prob.line(318.0).G([2217.0])
    assert ok.tolist() == [[True, False]] and np.isnan(G[0, 1]).all()


def test_kept_lines_serve_single_designs(linearised):
    # performance() through kept lines (the "nested" optimiser's inner searches) equals the
    # plain path to the family's rounding (1e-10, as the rank-update test above); the least
    # recently used line is dropped beyond `lines`.
    _, arrays, _ = linearised
    bank = LinearBank(arrays, np.ones(2, bool), CFG.design.d_init)
    plain = RideComfortProblem(CFG, speed=6.0, bank=lambda level: bank, n_samples=2)
    kept = RideComfortProblem(CFG, speed=6.0, bank=lambda level: bank, n_samples=2, lines=1)
    for d in ([2217.0, 318.0], [900.0, 318.0], [900.0, 669.0], [2217.0, 318.0]):
        np.testing.assert_allclose(kept.performance(d)[0], plain.performance(d)[0], rtol=1e-10)
    assert list(kept._lines) == [(1.0, 318.0)]
    # a batch takes the designs of a kept d5 from the line, the others by the plain path
    ds = [[700.0, 318.0], [700.0, 500.0], [2217.0, 318.0]]
    G, ok = kept.performance_batch(ds)
    np.testing.assert_allclose(G, plain.performance_batch(ds)[0], rtol=1e-10)
    assert G.shape == (3, 2, 2) and ok.all() and list(kept._lines) == [(1.0, 318.0)]
    with pytest.raises(InputError, match=r"`lines` must be an integer >= 0 \(lines kept\), got -1"):
        RideComfortProblem(CFG, speed=6.0, bank=lambda level: bank, n_samples=2, lines=-1)


def test_a_repeated_bank_is_solved_once(linearised):
    # Level 0 repeats the nominal model in every row: the problem solves one row and repeats
    # it; the reference is the same bank evaluated row by row (a copy that differs in one
    # ulp of one entry, so that it is not recognised as repeated), equal to 1e-12.
    _, arrays, _ = linearised
    rep = {k: np.repeat(v[:1], 3, axis=0) for k, v in arrays.items()}
    nudged = {k: v.copy() for k, v in rep.items()}
    nudged["M"][2, 0, 0] = np.nextafter(nudged["M"][2, 0, 0], np.inf)
    ds = [[2217.0, 318.0], [900.0, 318.0], [900.0, 669.0]]
    out = []
    for a in (rep, nudged):
        bank = LinearBank(a, np.ones(3, bool), CFG.design.d_init)
        prob = RideComfortProblem(CFG, speed=6.0, bank=lambda level, bank=bank: bank, n_samples=3)
        out.append((prob.performance_batch(ds, 0.0, rank_update=True), prob.line(318.0, 0.0).G([500.0]),
                    prob.psd(ds[:1], 0.0).shape, prob._copies[0.0]))
    (G, ok), (Gl, _), shape, copies = out[0]
    (G_ref, _), (Gl_ref, _), shape_ref, copies_ref = out[1]
    assert (copies, copies_ref) == (3, 1) and G.shape == (3, 3, 2) and ok.all() and shape == shape_ref
    np.testing.assert_allclose(G, G_ref, rtol=1e-12)
    np.testing.assert_allclose(Gl, Gl_ref, rtol=1e-12)
