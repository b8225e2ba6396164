"""The frequency path of the reference case: the affine damping model, the modal PSDs against
direct solves, the wheel-input PSD, the calibration, the Eq. (7) rule, rank updates and lines,
failure as data, and the time path against the frequency path."""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs import multibody as mb
from robustmbs.comfort import weighted_rms, weighting
from robustmbs.errors import InputError
from robustmbs.stochastic import IsoRoad, wheel_psd_matrix
from robustmbs.study import CaseProblem, build_case, calibrate_speed, default_config, parameter_space
from robustmbs.study._case import apply_design, sample_parameters
from robustmbs.study._case_frequency import CaseBank, frequency_rule, linear_arrays
from robustmbs.study._case_time import time_run

CFG = default_config()
CASE = build_case(CFG)
ROAD = IsoRoad("D")
D_INIT = tuple(CASE.d_init)


@pytest.fixture(scope="module")
def linearised():
    params, mult = sample_parameters(CASE, [0, 1], 1.0)
    arrays = linear_arrays(CASE, params.copy(), mult, CASE.d_init, slopes=True)
    return params, mult, arrays


def _bank(arrays, ok=None) -> CaseBank:
    n = arrays["M"].shape[0]
    return CaseBank(arrays, np.ones(n, bool) if ok is None else np.asarray(ok), D_INIT)


def _problem(arrays, ok=None, case=CASE, **kw) -> CaseProblem:
    bank = _bank(arrays, ok)
    return CaseProblem(case, speed=6.0, bank=lambda level: bank, n_samples=bank.n_samples, **kw)


def _affine(arrays, d):
    dd = np.asarray(d, float) - CASE.d_init
    C = arrays["C"] + sum(dd[k] * arrays[f"C_{k}"] for k in range(2))
    Dv = arrays["Dv"] + sum(dd[k] * arrays[f"Dv_{k}"] for k in range(2))
    return C, Dv


def test_affine_damping_equals_direct_linearisation(linearised):
    # Reference: linear_arrays at the other design itself (new equilibrium, new linearisation).
    # C and Dv are exactly affine in (d3, d5), so the only gap is the finite differences of
    # both linearisations (central, eps = 1e-6): round-off of order 1e-16 |a| / eps, far
    # below the 1e-7 relative tolerance.
    params, mult, arrays = linearised
    d = np.array([900.0, 1200.0])
    direct = linear_arrays(CASE, params.copy(), mult, d, slopes=False)
    C, Dv = _affine(arrays, d)
    assert np.max(np.abs(C - direct["C"])) < 1e-7 * np.max(np.abs(direct["C"]))
    assert np.max(np.abs(Dv - direct["Dv"])) < 1e-7 * np.max(np.abs(direct["Dv"]))
    # what does not depend on d: M, K, B, Dz
    assert np.max(np.abs(direct["K"] - arrays["K"])) < 1e-6 * np.max(np.abs(arrays["K"]))
    assert np.allclose(direct["M"], arrays["M"], rtol=1e-9, atol=1e-9 * np.max(np.abs(arrays["M"])))
    assert np.allclose(direct["Dz"], arrays["Dz"], rtol=1e-6, atol=1e-6 * np.max(np.abs(arrays["Dz"])))


def _direct_psd(arrays, d, f):
    """The obvious oracle: one linear solve (K - w^2 M + i w C) Z = B per frequency, then the
    diagonal of conj(H) S_in H^T with S_in from stochastic.wheel_psd_matrix (its documented
    convention: rear = front delayed by the wheelbase over the speed)."""
    w = 2 * np.pi * f
    s = 1j * w[None, :, None, None]
    C, Dv = _affine(arrays, d)
    B = arrays["B"]
    Z = np.linalg.solve(arrays["K"][:, None] + s**2 * arrays["M"][:, None] + s * C[:, None],
                        (B[:, None, 0] + s * B[:, None, 1] + s**2 * B[:, None, 2]).astype(complex))
    D = arrays["D"]
    H = (arrays["Dz"][:, None] + s * Dv[:, None]) @ Z + (D[:, None, 0] + s * D[:, None, 1] + s**2 * D[:, None, 2])
    S_in = wheel_psd_matrix(ROAD, f, speed=6.0, wheelbase=2.7)
    return np.einsum("swpi,wij,swpj->spw", np.conj(H), S_in, H).real


def test_modal_psd_equals_the_direct_solve_with_the_wheel_psd_matrix(linearised):
    # Both are exact for the linear model; the gap is round-off amplified by the eigenvector
    # condition number: 1e-9 of the peak.
    _, _, arrays = linearised
    prob = _problem(arrays)
    f = np.geomspace(0.5, 16.0, 40)
    for d in ([2217.0, 318.0], [200.0, 100.0], [4000.0, 2000.0]):
        got = prob.psd([d], 1.0, f)[0]
        ref = _direct_psd(arrays, d, f)
        assert got.shape == (2, 2, f.size)
        assert np.max(np.abs(got - ref)) < 1e-9 * np.max(ref)


def test_agrees_with_the_solvers_layer_at_another_design(linearised):
    # Reference: robustmbs.solvers.psd_frequency_domain, an independent implementation of
    # conj(H) S_in H^T on a LinearModel, fed a direct linearisation at the design (no affine
    # trick): the linearisations' finite differences only, 1e-7.
    from robustmbs.solvers import psd_frequency_domain

    params, mult, arrays = linearised
    d = np.array([665.0, 669.0])
    p = params.copy()
    apply_design(CASE, p, d, mult)
    bm = CASE.asm.bind(p, inputs={n: mb.Signal(np.zeros(4), 1.0) for n in CASE.asm.input_names})
    lm = mb.linearize(bm, points=CASE.points)
    f = np.geomspace(0.5, 16.0, 60)
    ref = psd_frequency_domain(lm, f, wheel_psd_matrix(ROAD, f, speed=6.0, wheelbase=2.7), ["G1", "G2"]).psd
    got = _problem(arrays).psd([d], 1.0, f)[0]
    np.testing.assert_allclose(got, ref[..., 2, :] if ref.ndim == 4 else ref, rtol=1e-7, atol=1e-12 * np.max(got))


def test_calibrated_speed_matches_the_target():
    # Reference: REFERENCE_VEHICLE.md: G1 = 0.82 at about 6 m/s in another multibody code.
    v, info = calibrate_speed(CFG)
    assert info["target"] == 0.82 and abs(info["nominal_G"][0] - 0.82) < 1e-6
    assert 4.5 < v < 7.5
    assert 0.8 < info["nominal_G"][1] < 1.1


def test_common_random_numbers_and_level_zero():
    # Sample i draws the same germs whatever the design, the batch, or the level's size.
    space = parameter_space(CASE)
    a = space.sample(CFG.seed, [0, 1, 2])
    b = space.sample(CFG.seed, [2])
    kt = "stiffnessz_tyre_fl"
    assert np.array_equal(a[kt][2:], b[kt]) and np.array_equal(a["body.inertia"][2:], b["body.inertia"])
    zero = parameter_space(CASE, 0.0).sample(CFG.seed, [0, 5])
    assert np.all(zero[kt] == 190000.0) and np.all(zero["seat_fl.mass"] == 85.0)
    assert np.all(zero["body.com"] == 0.0)


def test_problem_rows_follow_samples(linearised):
    _, _, arrays = linearised
    prob = _problem(arrays, ok=[True, False])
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
    case = build_case(CFG.with_budget(time_duration=40.0, time_dt=1 / 256, time_transient=2.0))
    run = time_run(case, [D_INIT], 6.0, 0.0, [0])
    assert run["status"][0] == 0
    params, mult = sample_parameters(case, [0], 0.0)
    arrays = linear_arrays(case, params, mult, case.d_init, slopes=True)
    f = run["f"][(run["f"] > 0.0) & (run["f"] <= 81.0)]
    S = _problem(arrays, case=case).psd([D_INIT], 0.0, f)[0, 0]
    q = weighting(f, "Wk") ** 2 * S * ((f >= 0.5) & (f <= 80.0))
    rel_sd_G = 0.5 * np.sqrt(2.0 * np.sum(q**2, axis=-1)) / np.sum(q, axis=-1)
    G_freq = weighted_rms(f, S, band=(0.5, 80.0))
    G_time = run["G"][0, 0]
    assert np.all(np.abs(G_time / G_freq - 1.0) < 4 * rel_sd_G), (G_time, G_freq, rel_sd_G)


# -- the Eq. (7) rule and G straight from the modal form ----------------------------------------
def test_frequency_rule_covers_the_road_band_inside_the_comfort_band():
    # Reference: exact integrals. On [a, b] = [0.5, 2.83 V] Hz (the road PSD is zero above its
    # band) the rule integrates smooth functions of ln f to rounding: int df = b - a and
    # int f^-2 df = 1/a - 1/b, to 1e-12 relative (8-node Gauss-Legendre on panels 0.07 wide
    # in ln f is exact far beyond that for these).
    f, w = frequency_rule(CASE, 6.0)
    a, b = 0.5, 2.83 * 6.0
    assert f.size == 400 and np.all(np.diff(f) > 0) and np.all(w > 0)
    assert a < f[0] and f[-1] < b
    assert abs(w.sum() / (b - a) - 1) < 1e-12
    assert abs(np.sum(w / f**2) / (1 / a - 1 / b) - 1) < 1e-12
    # nodes rounded up to whole panels of 8
    assert frequency_rule(build_case(CFG.with_changes("solver", n_frequencies=100)), 6.0)[0].size == 104
    # at 40 m/s the road band [0.44, 113] Hz covers the comfort band: the rule is [0.5, 80]
    w40 = frequency_rule(CASE, 40.0)[1]
    assert abs(w40.sum() / 79.5 - 1) < 1e-12
    with pytest.raises(InputError, match=r"excitation's band .* \(speed 0.1 m/s\) must overlap `solver.band`"):
        frequency_rule(CASE, 0.1)


def test_performance_batch_equals_the_psd_path(linearised):
    # Reference: PSD arrays on a 12 800-point log grid and the trapezoid of weighted_rms, whose
    # own error is ~3e-8 (2e-6 at 1600 points, second order). The rule's error is 1.3e-6 at the
    # least damped corner and 1e-12 at d_init (bench_frequency.py, 200 samples): tolerances
    # 5e-6 at the corners, 1e-7 at d_init.
    _, _, arrays = linearised
    ds = np.array([[2217.0, 318.0], [200.0, 100.0], [4000.0, 2000.0]])
    prob = _problem(arrays)
    G, ok = prob.performance_batch(ds)
    f = np.geomspace(0.5, 80.0, 12800)
    top = ROAD.frequency_band(6.0)[1]
    f = np.union1d(f, [top, top * (1.0 + 1e-9)])
    ref = weighted_rms(f, prob.psd(ds, 1.0, f), kind="Wk", band=(0.5, 80.0))
    assert ok.all() and G.shape == (3, 2, 2)
    assert np.max(np.abs(G[0] / ref[0] - 1)) < 1e-7
    assert np.max(np.abs(G / ref - 1)) < 5e-6
    # more nodes converge on it: 12 800 Gauss-Legendre nodes agree with the fine trapezoid to
    # the latter's error (1e-7)
    fine = _problem(arrays, case=build_case(CFG.with_changes("solver", n_frequencies=12800)))
    assert np.max(np.abs(fine.performance_batch(ds)[0] / ref - 1)) < 1e-7


def test_rank_update_and_line_equal_the_plain_path(linearised):
    # Reference: the plain path (one eigendecomposition per design and sample). The grouped
    # path (one per d5) and the line (one per d5, kept) are exact algebra of the same modal
    # forms: rounding (seen 1e-13), asserted at 1e-10.
    _, _, arrays = linearised
    prob = _problem(arrays, threads=2)
    d3s, d5s = [200.0, 1500.0, 4000.0], [100.0, 669.0]
    grid = np.array([[a, b] for a in d3s for b in d5s] + [[900.0, 333.0]])
    G_plain, ok_plain = prob.performance_batch(grid)
    G_rank, ok_rank = prob.performance_batch(grid, rank_update=True)
    np.testing.assert_allclose(G_rank, G_plain, rtol=1e-10)
    np.testing.assert_array_equal(ok_rank, ok_plain)
    n0 = prob.n_evaluations
    line = prob.line([669.0])
    G_line, ok_line = line.G(d3s)
    np.testing.assert_allclose(G_line, G_plain[grid[:, 1] == 669.0], rtol=1e-10)
    assert ok_line.all() and prob.n_evaluations == n0 + 3
    G_more, _ = line.G(2217.0)  # a further d3 at the same d5
    np.testing.assert_allclose(G_more[0], prob.performance([2217.0, 669.0])[0], rtol=1e-10)
    with pytest.raises(InputError, match=r"`d0s` must be a 1-D array of finite values"):
        line.G([np.nan])


def test_unstable_or_invalid_samples_are_not_ok(linearised):
    # Failure is data: a sample whose linear model is unstable (negative damping) gets ok
    # False and NaN G at every design, by both paths, and the line; the other sample is kept.
    _, _, arrays = linearised
    bad = {k: v.copy() for k, v in arrays.items()}
    for k in ("C", "C_0", "C_1"):
        bad[k][1] *= -1.0
    prob = _problem(bad)
    for G, ok in (prob.performance_batch([[2217.0, 318.0], [500.0, 318.0]], rank_update=rank)
                  for rank in (False, True)):
        assert ok.tolist() == [[True, False], [True, False]]
        assert np.all(np.isnan(G[:, 1])) and np.all(G[:, 0] > 0)
    G, ok = prob.line([318.0]).G([2217.0])
    assert ok.tolist() == [[True, False]] and np.isnan(G[0, 1]).all()


def test_kept_lines_serve_single_designs(linearised):
    # performance() through kept lines (the "nested" optimiser's inner searches) equals the
    # plain path to the family's rounding (1e-10, as the rank-update test above); the least
    # recently used line is dropped beyond `lines`.
    _, _, arrays = linearised
    plain = _problem(arrays)
    kept = _problem(arrays, lines=1)
    for d in ([2217.0, 318.0], [900.0, 318.0], [900.0, 669.0], [2217.0, 318.0]):
        np.testing.assert_allclose(kept.performance(d)[0], plain.performance(d)[0], rtol=1e-10)
    assert list(kept._lines) == [(1.0, 318.0)]
    # a batch takes the designs of a kept d5 from the line, the others by the plain path
    ds = [[700.0, 318.0], [700.0, 500.0], [2217.0, 318.0]]
    G, ok = kept.performance_batch(ds)
    np.testing.assert_allclose(G, plain.performance_batch(ds)[0], rtol=1e-10)
    assert G.shape == (3, 2, 2) and ok.all() and list(kept._lines) == [(1.0, 318.0)]


def test_a_repeated_bank_is_solved_once(linearised):
    # Level 0 repeats the nominal model in every row: the problem solves one row and repeats
    # it; the reference is the same bank evaluated row by row (a copy that differs in one
    # ulp of one entry, so that it is not recognised as repeated), equal to 1e-12.
    _, _, arrays = linearised
    rep = {k: np.repeat(v[:1], 3, axis=0) for k, v in arrays.items()}
    nudged = {k: v.copy() for k, v in rep.items()}
    nudged["M"][2, 0, 0] = np.nextafter(nudged["M"][2, 0, 0], np.inf)
    ds = [[2217.0, 318.0], [900.0, 318.0], [900.0, 669.0]]
    out = []
    for a in (rep, nudged):
        prob = _problem(a)
        out.append((prob.performance_batch(ds, 0.0, rank_update=True), prob.line([318.0], 0.0).G([500.0]),
                    prob._copies[0.0]))
    (G, ok), (Gl, _), copies = out[0]
    (G_ref, _), (Gl_ref, _), copies_ref = out[1]
    assert (copies, copies_ref) == (3, 1) and G.shape == (3, 3, 2) and ok.all()
    np.testing.assert_allclose(G, G_ref, rtol=1e-12)
    np.testing.assert_allclose(Gl, Gl_ref, rtol=1e-12)
