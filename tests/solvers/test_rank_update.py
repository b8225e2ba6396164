"""transfer_functions_rank_update: a family of low-rank damping changes from one modal form.

Checked against the per-design modal path (transfer_functions at each damping, the study's
per-design PSD and G: CaseProblem.psd and performance_batch) on the reference vehicle, and
against the quarter car's closed form, with a rank-1 change of the suspension damper that also
changes the output's Dv.
"""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs.errors import InputError
from robustmbs.models import quarter_car_frf
from robustmbs.solvers import transfer_functions, transfer_functions_rank_update
from robustmbs.study import CaseProblem, case_of, default_config, sample_parameters
from robustmbs.study._case_frequency import CaseBank, linear_arrays, mixing

QC = {"ms": 400.0, "mu": 40.0, "ks": 2.0e4, "cs": 1500.0, "kt": 2.0e5, "ct": 100.0}


def _quarter_car_arrays():
    """Quarter car in (zs, zu), input the road u, output the sprung acceleration."""
    ms, mu, ks, cs, kt, ct = (QC[k] for k in ("ms", "mu", "ks", "cs", "kt", "ct"))
    M = np.diag([ms, mu])[None]
    K = np.array([[ks, -ks], [-ks, ks + kt]])[None]
    C = np.array([[cs, -cs], [-cs, cs + ct]])[None]
    dC = np.array([[1.0, -1.0], [-1.0, 1.0]])[None]  # per N s/m of cs: rank 1
    B = np.zeros((1, 3, 2, 1))
    B[0, 0, 1, 0], B[0, 1, 1, 0] = kt, ct
    # zs'' = (-ks (zs - zu) - cs (zs' - zu')) / ms: Dv depends on cs too
    Dz = np.array([[[-ks, ks]]]) / ms
    Dv = np.array([[[-cs, cs]]]) / ms
    dDv = np.array([[[-1.0, 1.0]]]) / ms
    D = np.zeros((1, 3, 1, 1))
    return M, C, K, B, Dz, Dv, D, dC, dDv


def test_quarter_car_matches_closed_form():
    # reference: quarter_car_frf (closed form, 2 x 2 solve) at each cs; agreement to rounding
    # of a well-conditioned 4-state modal form (about 1e-12 relative), asserted at 1e-9
    M, C, K, B, Dz, Dv, D, dC, dDv = _quarter_car_arrays()
    f = np.geomspace(0.1, 50.0, 200)
    cs = np.array([300.0, 1500.0, 4000.0, 9000.0])
    H = transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, f, dC=dC, dDv=dDv, scales=cs - QC["cs"])
    assert H.shape == (1, cs.size, f.size, 1, 1)
    for j, c in enumerate(cs):
        ref = quarter_car_frf(f, **{**QC, "cs": c})["as"]
        np.testing.assert_allclose(H[0, j, :, 0, 0], ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_quarter_car_without_dv_update_is_a_different_model():
    # the dDv term matters: leaving it out must change the sprung acceleration (guards that the
    # test above really exercises it), by far more than rounding
    M, C, K, B, Dz, Dv, D, dC, dDv = _quarter_car_arrays()
    f = np.geomspace(0.5, 20.0, 50)
    with_dv = transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, f, dC=dC, dDv=dDv, scales=[2000.0])
    without = transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, f, dC=dC, scales=[2000.0])
    assert np.max(np.abs(with_dv - without)) > 1e-3 * np.max(np.abs(with_dv))


@pytest.fixture(scope="module")
def vehicle_bank():
    # the reference case: design variables (d3, d5), slopes C_0, Dv_0 (d3) and C_1, Dv_1 (d5)
    case = case_of(default_config())
    assert case.design_names == ("d3", "d5")
    params, mult = sample_parameters(case, np.arange(3), 1.0)
    arrays = linear_arrays(case, params, mult, case.d_init, slopes=True)
    return case, arrays, np.asarray(case.d_init, float)


GRID_D3 = np.array([400.0, 2217.0, 3800.0])
GRID_D5 = np.array([150.0, 700.0, 1900.0])


def test_vehicle_transfer_functions_match_per_design_path(vehicle_bank):
    # reference: transfer_functions (one eigendecomposition per design and sample) on a 3 x 3
    # grid; the update is exact algebra, so only rounding separates them (seen ~1e-12)
    _, arrays, d_ref = vehicle_bank
    f = np.geomspace(0.5, 80.0, 120)
    M, K, B, Dz, D = (arrays[k] for k in ("M", "K", "B", "Dz", "D"))
    worst = 0.0
    for d5 in GRID_D5:
        C = arrays["C"] + (d5 - d_ref[1]) * arrays["C_1"]
        Dv = arrays["Dv"] + (d5 - d_ref[1]) * arrays["Dv_1"]
        H = transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, f, dC=arrays["C_0"], dDv=arrays["Dv_0"],
                                           scales=GRID_D3 - d_ref[0])
        for j, d3 in enumerate(GRID_D3):
            a = d3 - d_ref[0]
            ref = transfer_functions(M, C + a * arrays["C_0"], K, B, Dz, Dv + a * arrays["Dv_0"], D, f)
            worst = max(worst, float(np.max(np.abs(H[:, j] - ref)) / np.max(np.abs(ref))))
    assert worst < 1e-8


def rank_update_psd(case, arrays, d_ref, ds, f, speed):
    """PSD (n_designs, S, n_g, n_f) [(m/s^2)^2/Hz] of the case's outputs by rank updates: one
    modal form per sample and d5, the d3 values of that d5 by transfer_functions_rank_update
    (slope C_0, Dv_0), then the road's mixing (the rear wheels delayed) and its PSD."""
    L = mixing(case, f, speed)
    S_road = case.excitation.road.psd_temporal(f, speed)
    M, K, B, Dz, D = (arrays[k] for k in ("M", "K", "B", "Dz", "D"))
    out = np.empty((ds.shape[0], M.shape[0], case.n_g, f.size))
    for d5 in np.unique(ds[:, 1]):
        js = np.flatnonzero(ds[:, 1] == d5)
        C = arrays["C"] + (d5 - d_ref[1]) * arrays["C_1"]
        Dv = arrays["Dv"] + (d5 - d_ref[1]) * arrays["Dv_1"]
        H = transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, f, dC=arrays["C_0"], dDv=arrays["Dv_0"],
                                           scales=ds[js, 0] - d_ref[0])
        HL = np.einsum("sjfou,fut->jsfot", H, L)
        out[js] = np.moveaxis((np.abs(HL) ** 2).sum(-1), 2, 3) * S_road
    return out


def test_vehicle_psd_and_G_match_per_design_path(vehicle_bank):
    # reference: the study's per-design path (CaseProblem.psd, performance_batch) on the same
    # 3 x 3 tensor grid, plus one design alone in its d5 (taken by the per-design path)
    case, arrays, d_ref = vehicle_bank
    mesh = np.meshgrid(GRID_D3, GRID_D5, indexing="ij")
    ds = np.concatenate([np.stack([m.ravel() for m in mesh], -1), [[1000.0, 333.0]]])
    bank = CaseBank(arrays, np.ones(3, bool), tuple(d_ref))
    prob = CaseProblem(case, speed=20.0, bank=lambda level: bank, n_samples=3)
    fast = rank_update_psd(case, arrays, d_ref, ds, prob.f, prob.speed)
    slow = prob.psd(ds, 1.0, prob.f)
    assert fast.shape == slow.shape == (ds.shape[0], 3, 2, prob.f.size)
    np.testing.assert_allclose(fast, slow, rtol=1e-8, atol=1e-8 * slow.max())
    G_fast, ok_fast = prob.performance_batch(ds, 1.0, rank_update=True)
    G_slow, ok_slow = prob.performance_batch(ds, 1.0)
    assert ok_slow.all()
    np.testing.assert_allclose(G_fast, G_slow, rtol=1e-8)
    np.testing.assert_array_equal(ok_fast, ok_slow)
    # the PSD is the one G integrates: G_k^2 = int W_k^2 S_k df on the problem's rule
    (ks, w), = prob.groups
    G_psd = np.sqrt(np.einsum("f,dsgf->dsg", w / case.excitation.road.psd_temporal(prob.f, prob.speed), slow))
    np.testing.assert_allclose(G_psd[..., ks], G_slow, rtol=1e-8)


def test_threads_and_zero_scale():
    # threads split the samples only; a = 0 is the unmodified model (transfer_functions)
    rng = np.random.default_rng(3)
    M, C, K, B, Dz, Dv, D, dC, dDv = (np.repeat(x, 16, axis=0) for x in _quarter_car_arrays())
    C = C * rng.uniform(0.5, 2.0, (16, 1, 1))
    f = np.linspace(0.0, 30.0, 31)
    one = transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, f, dC=dC, dDv=dDv, scales=[0.0, 500.0])
    two = transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, f, dC=dC, dDv=dDv, scales=[0.0, 500.0],
                                         threads=2)
    np.testing.assert_array_equal(one, two)
    ref = transfer_functions(M, C, K, B, Dz, Dv, D, f)
    np.testing.assert_allclose(one[:, 0], ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())


def test_bad_input():
    M, C, K, B, Dz, Dv, D, dC, dDv = _quarter_car_arrays()
    with pytest.raises(InputError, match=r"`scales` must be a 1-D array.*\(1, 2\)"):
        transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, [1.0], dC=dC, scales=[[1.0, 2.0]])
    with pytest.raises(InputError, match=r"`dC` must have the shape of `C` \(1, 2, 2\), got \(2, 2\)"):
        transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, [1.0], dC=dC[0], scales=[1.0])
    with pytest.raises(InputError, match=r"`dDv` must have the shape"):
        transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, [1.0], dC=dC, dDv=dDv[0], scales=[1.0])
    with pytest.raises(InputError, match=r"`threads` must be an integer >= 1, got 0"):
        transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, [1.0], dC=dC, scales=[1.0], threads=0)
    with pytest.raises(InputError, match=r"`scales`"):
        transfer_functions_rank_update(M, C, K, B, Dz, Dv, D, [1.0], dC=dC, scales=[np.nan])
