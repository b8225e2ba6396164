"""OutputPowerFamily: the weighted power of a family C + a dC from one modal form per sample.

Checked against weighted_output_power on the model at each scale (the plain path), against the
quarter car's closed form, on the reference vehicle with the study's suspension-damper slope
(rank 4) over and beyond the design box, and for its fallbacks and bad input; on both modal
routes (the real Schur form, the default, and dgeev, its fallback, forced through the private
``_MODAL_ROUTE``).
"""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs.errors import InputError
from robustmbs.models import quarter_car_frf
from robustmbs.solvers import OutputPowerFamily, delayed_inputs_mixing, weighted_output_power
from robustmbs.solvers import _power as power_module
from robustmbs.solvers import _power_kernels as kernels

ROUTES = {"schur": kernels.ROUTE_SCHUR, "dgeev": kernels.ROUTE_DGEEV}


@pytest.fixture(params=sorted(ROUTES))
def route(request, monkeypatch):
    """Each modal route in turn: the Schur form (default) and dgeev (the fallback, forced)."""
    monkeypatch.setattr(power_module, "_MODAL_ROUTE", ROUTES[request.param])
    return request.param


QC = {"ms": 400.0, "mu": 40.0, "ks": 2.0e4, "cs": 1500.0, "kt": 2.0e5, "ct": 100.0}


def gl_log_rule(lo, hi, panels, m=8):
    x, w = np.polynomial.legendre.leggauss(m)
    e = np.linspace(np.log(lo), np.log(hi), panels + 1)
    h = np.diff(e)[:, None] / 2
    u = e[:-1, None] + h + h * x
    return np.exp(u).ravel(), (h * w * np.exp(u)).ravel()


def quarter_car():
    """Quarter car in (zs, zu), input the road, output the sprung acceleration; dC, dDv per
    N s/m of the suspension damper (rank 1; Dv depends on it too)."""
    ms, mu, ks, cs, kt, ct = (QC[k] for k in ("ms", "mu", "ks", "cs", "kt", "ct"))
    M = np.diag([ms, mu])[None]
    K = np.array([[ks, -ks], [-ks, ks + kt]])[None]
    C = np.array([[cs, -cs], [-cs, cs + ct]])[None]
    dC = np.array([[1.0, -1.0], [-1.0, 1.0]])[None]
    B = np.zeros((1, 3, 2, 1))
    B[0, 0, 1, 0], B[0, 1, 1, 0] = kt, ct
    Dz, Dv, dDv = np.array([[[-ks, ks]]]) / ms, np.array([[[-cs, cs]]]) / ms, np.array([[[-1.0, 1.0]]]) / ms
    return (M, C, K, B, Dz, Dv, np.zeros((1, 3, 1, 1))), dC, dDv


def plain_at(model, dC, dDv, scales, f, w, L):
    """The oracle: weighted_output_power of the model at each scale, (S, n_a, n_out)."""
    M, C, K, B, Dz, Dv, D = model
    out = []
    for a in scales:
        dv = Dv if dDv is None else Dv + a * dDv
        out.append(weighted_output_power(M, C + a * dC, K, B, Dz, dv, D, f, w, L).power)
    return np.stack(out, axis=1)


def test_quarter_car_family_matches_closed_form_and_plain_path(route):
    # Reference 1: quarter_car_frf at each cs (closed form), weighted: the family is exact
    # algebra, so rounding of a 4-state modal form (seen 2e-15): 1e-9. Reference 2: the plain
    # path at each cs (one eigendecomposition per scale; seen 4e-15): 1e-10.
    model, dC, dDv = quarter_car()
    f, wq = gl_log_rule(0.2, 30.0, 20)
    cs = np.array([100.0, 300.0, 1500.0, 4000.0, 9000.0])
    fam = OutputPowerFamily(*model, f, wq, np.ones((1, 1)), dC=dC, dDv=dDv)
    r = fam.power(cs - QC["cs"])
    assert r.power.shape == (1, cs.size, 1) and fam.rank == 1
    exact = [np.sum(wq * np.abs(quarter_car_frf(f, **{**QC, "cs": c})["as"]) ** 2) for c in cs]
    np.testing.assert_allclose(r.power[0, :, 0], exact, rtol=1e-9)
    np.testing.assert_allclose(r.power, plain_at(model, dC, dDv, cs - QC["cs"], f, wq, np.ones((1, 1))),
                               rtol=1e-10)
    np.testing.assert_array_equal(r.scales, cs - QC["cs"])
    assert not r.rechecked.any()
    # leaving dDv out is another model: it must change the answer by far more than rounding
    other = OutputPowerFamily(*model, f, wq, np.ones((1, 1)), dC=dC).power([2000.0])
    assert abs(other.power[0, 0, 0] / fam.power([2000.0]).power[0, 0, 0] - 1) > 1e-3


@pytest.fixture(scope="module")
def vehicle_family_data():
    from robustmbs.study import case_of, default_config, sample_parameters
    from robustmbs.study._case_frequency import linear_arrays

    # the reference case's design variables are (d3, d5): slopes C_0, Dv_0 (d3), C_1, Dv_1 (d5)
    case = case_of(default_config())
    assert case.design_names == ("d3", "d5")
    params, mult = sample_parameters(case, np.arange(4), 1.0)
    arrays = linear_arrays(case, params, mult, case.d_init, slopes=True)
    f, wq = gl_log_rule(0.5, 17.3, 24)
    w = wq * 1e-5 / f**2
    L = delayed_inputs_mixing(f, delay=2.7 / 6.1)
    d5 = 100.0 - case.d_init[1]  # the least damped seats
    model = (arrays["M"], arrays["C"] + d5 * arrays["C_1"], arrays["K"], arrays["B"], arrays["Dz"],
             arrays["Dv"] + d5 * arrays["Dv_1"], arrays["D"])
    return model, arrays["C_0"], arrays["Dv_0"], f, w, L


def test_vehicle_family_over_and_beyond_the_box(vehicle_family_data):
    # Reference: the plain path at each d3 (one eigendecomposition per design). The scales
    # d3 - 2217 span the box [200, 4000] N s/m and beyond: d3 = 0 (no suspension damping: the
    # sharpest peaks) and 1e5. The polynomial form's error bound stays far below its
    # threshold here (nothing rechecked); seen 1e-11 at d3 = 0, 1e-13 in the box: 1e-9.
    model, C3, Dv3, f, w, L = vehicle_family_data
    fam = OutputPowerFamily(*model, f, w, L, dC=C3, dDv=Dv3, threads=2)
    assert fam.rank == 4 and fam.n_samples == 4
    scales = np.array([0.0, 200.0, 1000.0, 2217.0, 4000.0, 1e5]) - 2217.0
    r = fam.power(scales)
    np.testing.assert_allclose(r.power, plain_at(model, C3, Dv3, scales, f, w, L), rtol=1e-9)
    assert not r.rechecked.any() and not r.direct.any() and not r.unstable.any()
    # the study's slope has no Dv part (the seat rows do not see the suspension dampers)
    assert not np.any(Dv3)
    nf, o, t, rank = f.size, 2, 2, 4
    assert fam.nbytes == 4 * nf * (16 * (o * t + rank + rank * o * t) + 8)


def test_thin_factors_and_threads_give_the_same_numbers(vehicle_family_data):
    # dC given as its thin factors P Q^T is the same family; threads split samples only
    model, C3, _, f, w, L = vehicle_family_data
    scales = [-1500.0, 0.0, 1500.0]
    fam = OutputPowerFamily(*model, f, w, L, dC=C3)
    a = fam.power(scales)
    P, Q = fam.factors
    assert P.shape == Q.shape == (4, C3.shape[1], 4)
    np.testing.assert_allclose(np.einsum("sir,sjr->sij", P, Q), C3, atol=1e-12 * np.abs(C3).max())
    b = OutputPowerFamily(*model, f, w, L, dC=(P, Q), threads=2).power(scales)
    np.testing.assert_allclose(a.power, b.power, rtol=1e-13)
    # 8 samples (the 4 twice): two threads of 4
    model8, C38 = tuple(np.concatenate([x, x]) for x in model), np.concatenate([C3, C3])
    c = OutputPowerFamily(*model8, f, w, L, dC=C38, threads=2).power(scales)
    d = OutputPowerFamily(*model8, f, w, L, dC=C38, threads=1).power(scales)
    np.testing.assert_array_equal(c.power, d.power)
    np.testing.assert_array_equal(c.power[4:], a.power)


def test_guard_and_base_fallback_recompute_by_the_plain_path(vehicle_family_data, monkeypatch, route):
    # With the error-bound threshold at 0 every (sample, scale) is recomputed by the plain
    # path, and with the eigenvector threshold at 1 every base is untrusted: both must give
    # the polynomial form's numbers to rounding (1e-10).
    model, C3, Dv3, f, w, L = vehicle_family_data
    scales = [-2000.0, 500.0]
    ref = OutputPowerFamily(*model, f, w, L, dC=C3, dDv=Dv3).power(scales)
    monkeypatch.setattr(power_module, "_MAX_POLY_BOUND", 0.0)
    guarded = OutputPowerFamily(*model, f, w, L, dC=C3, dDv=Dv3).power(scales)
    assert guarded.rechecked.all()
    np.testing.assert_allclose(guarded.power, ref.power, rtol=1e-10)
    monkeypatch.setattr(power_module, "_MAX_EIGVEC_CONDITION", 1.0)
    base = OutputPowerFamily(*model, f, w, L, dC=C3, dDv=Dv3).power(scales)
    assert base.direct.all() and not base.rechecked.any()
    np.testing.assert_allclose(base.power, ref.power, rtol=1e-10)


def test_family_schur_and_dgeev_routes_agree_on_the_vehicle(vehicle_family_data, monkeypatch):
    # The family carries more rows through the QR iteration (outputs, the rank-4 factor Q^T:
    # 6) and more columns (inputs of two orders and U: 12). Reference: the same family built
    # on the dgeev route (forced), each scale's power compared, over the box and beyond
    # (d3 = 0 and 1e5); both are rounding-level on one 68-state modal form each (seen
    # 2.6e-13): 2e-12. Eight samples on two threads: the Schur route's numbers do not depend
    # on them (bitwise).
    model, C3, Dv3, f, w, L = vehicle_family_data
    scales = np.array([0.0, 200.0, 2217.0, 4000.0, 1e5]) - 2217.0
    schur = OutputPowerFamily(*model, f, w, L, dC=C3, dDv=Dv3, threads=2).power(scales)
    model8, C38 = tuple(np.concatenate([x, x]) for x in model), np.concatenate([C3, C3])
    twice = OutputPowerFamily(*model8, f, w, L, dC=C38, threads=2).power(scales)
    np.testing.assert_array_equal(twice.power[:4], twice.power[4:])
    np.testing.assert_array_equal(twice.power[:4], OutputPowerFamily(*model, f, w, L, dC=C3).power(scales).power)
    monkeypatch.setattr(power_module, "_MODAL_ROUTE", kernels.ROUTE_DGEEV)
    dgeev = OutputPowerFamily(*model, f, w, L, dC=C3, dDv=Dv3, threads=2).power(scales)
    assert not (schur.direct.any() or dgeev.direct.any() or schur.rechecked.any() or dgeev.rechecked.any())
    np.testing.assert_allclose(schur.power, dgeev.power, rtol=2e-12)
    assert not np.array_equal(schur.power, dgeev.power)  # two computations, not one


def test_bad_input():
    model, dC, dDv = quarter_car()
    f, w, L = [0.5, 1.0], [1.0, 1.0], np.ones((1, 1))
    fam = OutputPowerFamily(*model, f, w, L, dC=dC)
    with pytest.raises(InputError, match=r"`scales` must be a 1-D array of at least one value, got shape \(1, 2\)"):
        fam.power([[1.0, 2.0]])
    with pytest.raises(InputError, match=r"`scales`"):
        fam.power([np.nan])
    with pytest.raises(InputError, match=r"`dC` must have the shape of `C` \(1, 2, 2\), got \(2, 2\)"):
        OutputPowerFamily(*model, f, w, L, dC=dC[0])
    with pytest.raises(InputError, match=r"`dDv` must have the shape of `Dv` \(1, 1, 2\), got \(1, 2\)"):
        OutputPowerFamily(*model, f, w, L, dC=dC, dDv=dDv[0])
    with pytest.raises(InputError, match=r"`dC` factors P, Q must both have shape \(S, n, r\) = \(1, 2, r\)"):
        OutputPowerFamily(*model, f, w, L, dC=(np.ones((1, 2, 1)), np.ones((1, 3, 1))))
    with pytest.raises(InputError, match=r"`dC` given as factors must be a pair"):
        OutputPowerFamily(*model, f, w, L, dC=(np.ones((1, 2, 1)),))


def test_the_kernel_sees_c_ordered_rows_for_one_output_without_a_dDv(monkeypatch):
    # A family with one output row and no dDv: numpy laid the concatenation [Dv, Q^T] out like
    # its inputs (neither C nor F order), so the kernel was compiled for an 'A' array, slower,
    # with a NumbaPerformanceWarning (an error under this suite's filter on a fresh cache).
    seen = []
    real = kernels.family_build

    def spy(*args):
        seen.append([a.flags["C_CONTIGUOUS"] for a in args if isinstance(a, np.ndarray)])
        return real(*args)

    monkeypatch.setattr(kernels, "family_build", spy)
    # a three-mass chain, one output, a damping change of rank 2 < n: the factors' transpose
    # (S, 2, 3) beside the one output row (S, 1, 3)
    S, n = 3, 3
    K = 1e4 * np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 2.0]])
    model = [np.eye(n), 1e-2 * K + np.eye(n), K, np.zeros((3, n, 1)), np.eye(n)[2:], np.zeros((1, n)),
             np.zeros((3, 1, 1))]
    model[3][0, 0, 0] = 1e4
    dC = np.diag([1.0, 1.0, 0.0])
    rep = [np.repeat(np.asarray(a)[None], S, axis=0) for a in (*model, dC)]
    f, w = gl_log_rule(0.5, 20.0, 8)
    first = OutputPowerFamily(*rep[:7], f, w, np.ones((1, 1)), dC=rep[7], dDv=None)
    # the factors handed back (as the study does for a further family): C-ordered Q, whose
    # transpose is not
    OutputPowerFamily(*rep[:7], f, w, np.ones((1, 1)), dC=first.factors, dDv=None)
    assert len(seen) == 2 and all(all(flags) for flags in seen)
