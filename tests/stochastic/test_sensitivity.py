"""Sobol indices by pick-freeze against closed forms: the Ishigami function and linear models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robustmbs.errors import InputError
from robustmbs.stochastic import (
    Gamma,
    MonteCarloSampler,
    ParameterSpace,
    SobolSampler,
    germ_groups,
    pick_freeze_germs,
    sobol_indices,
)

A_ISH, B_ISH = 7.0, 0.1


def ishigami(u):
    x = -math.pi + 2.0 * math.pi * np.asarray(u)
    x1, x2, x3 = x[..., 0], x[..., 1], x[..., 2]
    return np.sin(x1) + A_ISH * np.sin(x2) ** 2 + B_ISH * x3**4 * np.sin(x1)


def ishigami_indices():
    # Closed form (Ishigami & Homma 1990; Sobol' & Levitan 1999) for X_i ~ U(-pi, pi).
    a, b, p = A_ISH, B_ISH, math.pi
    V = a * a / 8 + b * p**4 / 5 + b * b * p**8 / 18 + 0.5
    V1 = 0.5 * (1 + b * p**4 / 5) ** 2
    V13 = 8 * b * b * p**8 / 225
    first = np.array([V1, a * a / 8, 0.0]) / V
    total = np.array([V1 + V13, a * a / 8, V13]) / V
    return first, total, V


def test_ishigami_indices_within_their_intervals():
    # Reference: the closed form (S = 0.314, 0.442, 0; T = 0.558, 0.442, 0.244). Tolerance:
    # 4 of the estimates' own standard errors (delta method), at fixed seed; the standard
    # errors themselves against the spread over 200 repetitions below.
    d = pick_freeze_germs(20_000, {"x1": [0], "x2": [1], "x3": [2]}, n_germs=3, seed=3)
    s = sobol_indices(ishigami(d.A), ishigami(d.B), ishigami(d.AB), names=d.names)
    first, total, V = ishigami_indices()
    assert s.names == ("x1", "x2", "x3") and s.n == 20_000
    assert np.all(np.abs(s.first.value - first) < 4 * s.first.stderr)
    assert np.all(np.abs(s.total.value - total) < 4 * s.total.stderr)
    assert np.all(s.first.stderr < 0.02) and np.all(s.total.stderr < 0.02)
    assert s.variance == pytest.approx(V, rel=0.05)
    assert s.as_dict()["x2"]["first_ci"][0] < first[1] < s.as_dict()["x2"]["first_ci"][1]


def test_delta_method_stderr_matches_the_spread_over_repetitions():
    # 200 repetitions at N = 500 (independent uniform matrices, the pick-freeze built by
    # hand): the mean standard error against the empirical standard deviation of the
    # estimates; their ratio has a sampling error of about 5 %, so 0.8-1.2 is 4 sigma.
    rng = np.random.default_rng(8)
    runs = []
    for _ in range(200):
        A, B = rng.uniform(size=(2, 500, 3))
        AB = np.repeat(A[None], 3, axis=0)
        for g in range(3):
            AB[g][:, g] = B[:, g]
        runs.append(sobol_indices(ishigami(A), ishigami(B), ishigami(AB)))
    for which in ("first", "total"):
        vals = np.array([getattr(r, which).value for r in runs])
        ses = np.array([getattr(r, which).stderr for r in runs])
        ratio = ses.mean(axis=0) / vals.std(axis=0, ddof=1)
        assert np.all((ratio > 0.8) & (ratio < 1.2)), (which, ratio)


def test_linear_model_groups_have_the_closed_form_indices():
    # Y = sum_i a_i u_i, u_i independent U(0, 1): no interactions, so S_g = T_g =
    # sum_{i in g} a_i^2 / sum a_i^2 for a group g of columns; groups overlap freely.
    a = np.array([1.0, 2.0, 0.5, 3.0])
    groups = {"first two": [0, 1], "x3": [2], "x4": slice(3, 4), "all": [0, 1, 2, 3]}
    d = pick_freeze_germs(20_000, groups, n_germs=4, seed=5, sampler=SobolSampler(n_total=20_000))

    def f(u):
        return np.asarray(u) @ a

    s = sobol_indices(f(d.A), f(d.B), f(d.AB), names=d.names)
    w = a**2 / np.sum(a**2)
    truth = np.array([w[0] + w[1], w[2], w[3], 1.0])
    np.testing.assert_allclose(s.first.value, truth, atol=max(4 * float(np.max(s.first.stderr)), 5e-3))
    np.testing.assert_allclose(s.total.value, truth, atol=max(4 * float(np.max(s.total.stderr)), 5e-3))



def test_indices_do_not_depend_on_the_outputs_mean():
    # A ride-comfort G is 0.42 +- 0.03: |mean| / sd ~ 13. Saltelli's first-order estimator on
    # the raw outputs has a variance that grows with mean^2 / V (the default study's first-order
    # index of the body was 2.1 [-1.7, 6.0] at N = 64); centred, the indices are those of the
    # zero-mean output to round-off, and the closed form S = (1/5, 4/5) lies within 4 of
    # their standard errors, which stay those of the zero-mean output.
    d = pick_freeze_germs(256, {"x1": [0], "x2": [1]}, n_germs=2, seed=4)

    def f(u):
        return np.asarray(u)[..., 0] + 2.0 * np.asarray(u)[..., 1]

    s0 = sobol_indices(f(d.A), f(d.B), f(d.AB))
    shift = 30.0  # mean 31.5 against sd 0.65: a ratio of 48
    s1 = sobol_indices(f(d.A) + shift, f(d.B) + shift, f(d.AB) + shift)
    np.testing.assert_allclose(s1.first.value, s0.first.value, atol=1e-9)
    np.testing.assert_allclose(s1.first.stderr, s0.first.stderr, atol=1e-9)
    np.testing.assert_allclose(s1.total.value, s0.total.value, atol=1e-9)
    assert np.all(np.abs(s1.first.value - [0.2, 0.8]) < 4 * s1.first.stderr)
    assert np.all(s1.first.stderr < 0.1)  # on the raw outputs: 1.8 and 3.7 here

def test_vector_outputs_are_separate_components():
    d = pick_freeze_germs(4000, {"x1": [0], "x2": [1]}, n_germs=2, seed=1)

    def f(u):
        u = np.asarray(u)
        return np.stack([u[..., 0], u[..., 1] + 0.0 * u[..., 0]], axis=-1)

    s = sobol_indices(f(d.A), f(d.B), f(d.AB))
    assert s.first.value.shape == (2, 2)
    np.testing.assert_allclose(s.total.value, [[1.0, 0.0], [0.0, 1.0]], atol=0.05)


def test_design_rows_are_the_studys_own_samples_and_groups_come_from_the_space():
    space = ParameterSpace(random={"k": Gamma(mean=1.0, cov=0.1), "c": Gamma(mean=2.0, cov=0.2)},
                           design={"d": 1.0})
    groups = germ_groups(space)
    assert {k: v.tolist() for k, v in groups.items()} == {"k": [0], "c": [1]}
    d = pick_freeze_germs(6, groups, n_germs=space.n_germs, seed=11)
    np.testing.assert_array_equal(d.A, MonteCarloSampler().uniforms(11, range(6), 2))
    assert not np.any(d.A == d.B)
    np.testing.assert_array_equal(d.AB[0][:, 0], d.B[:, 0])
    np.testing.assert_array_equal(d.AB[0][:, 1], d.A[:, 1])
    with pytest.raises(ValueError, match="read-only"):
        d.A[0, 0] = 0.5
    with pytest.raises(InputError, match=r"`groups\['g'\]` names inputs not in the space: \['x'\]"):
        germ_groups(space, {"g": ["k", "x"]})
    with pytest.raises(InputError, match=r"holds only deterministic inputs"):
        germ_groups(space, {"g": ["d"]})


def test_constant_output_has_nan_indices_and_bad_input_is_refused():
    s = sobol_indices(np.ones(10), np.ones(10), np.ones((2, 10)))
    assert np.all(np.isnan(s.first.value)) and np.all(np.isnan(s.total.stderr))
    with pytest.raises(InputError, match=r"`f_AB` must have shape \(n_groups,\) \+ \(10,\)"):
        sobol_indices(np.ones(10), np.ones(10), np.ones(10))
    with pytest.raises(InputError, match=r"`f_B` must have the shape of `f_A`"):
        sobol_indices(np.ones(10), np.ones(9), np.ones((1, 10)))
    with pytest.raises(InputError, match=r"`names` must hold 2 names"):
        sobol_indices(np.ones(10), np.ones(10), np.ones((2, 10)), names=["a"])
    with pytest.raises(InputError, match=r"distinct germ columns in 0..2, got \[3\]"):
        pick_freeze_germs(4, {"g": [3]}, n_germs=3, seed=0)
    with pytest.raises(InputError, match=r"`groups\['g'\]` must be a slice or a sequence"):
        pick_freeze_germs(4, {"g": "x"}, n_germs=3, seed=0)


def test_a_constant_component_has_nan_indices_whatever_its_value():
    # A component that no uncertain input moves (a constant 0.1 in every row) has V = 0, but
    # the mean of 64 copies of 0.1 is not 0.1 to the last bit: V came out 2e-34 > 0 and its
    # indices 0, not NaN, beside a varying component whose indices must stay untouched.
    d = pick_freeze_germs(64, {"x1": [0], "x2": [1]}, n_germs=2, seed=3)

    def f(u):
        u = np.asarray(u)
        return np.stack([u[..., 0] + 2.0 * u[..., 1], np.full(u.shape[:-1], 0.1)], axis=-1)

    s = sobol_indices(f(d.A), f(d.B), f(d.AB))
    for e in (s.first, s.total):
        assert np.all(np.isnan(e.value[:, 1])) and np.all(np.isnan(e.stderr[:, 1]))
        assert np.all(np.isfinite(e.value[:, 0])) and np.all(np.isfinite(e.stderr[:, 0]))
    assert s.variance[1] == 0.0 and s.variance[0] > 0.0
    ref = sobol_indices(f(d.A)[:, 0], f(d.B)[:, 0], f(d.AB)[..., 0])
    np.testing.assert_allclose(s.first.value[:, 0], ref.first.value, rtol=1e-12)
    for c in (0.42, 1.0 / 3.0, 7.0, -2.5e3):  # any constant, scalar outputs too
        one = np.full(64, c)
        assert np.all(np.isnan(sobol_indices(one, one, np.stack([one, one])).first.value)), c


def test_against_salib_when_installed():
    # SALib (not a dependency) computes the same Saltelli first-order and Jansen total
    # estimators: SALib.analyze.sobol normalises the outputs by the mean and standard deviation
    # of all of them, ``Y = (Y - Y.mean()) / Y.std()``, then applies first_order and
    # total_order. Its estimator functions are called here on that normalisation (its
    # analyze() itself fails with recent pandas in SALib 1.5.1): agreement to rounding.
    salib = pytest.importorskip("SALib.analyze.sobol")
    d = pick_freeze_germs(1024, {"x1": [0], "x2": [1], "x3": [2]}, n_germs=3, seed=2)
    fA, fB, fAB = ishigami(d.A), ishigami(d.B), ishigami(d.AB)
    s = sobol_indices(fA, fB, fAB)
    Y = np.concatenate([fA, fAB.ravel(), fB])
    m, sd = Y.mean(), Y.std()
    A, B, AB = (fA - m) / sd, (fB - m) / sd, (fAB - m) / sd
    np.testing.assert_allclose(s.first.value, [salib.first_order(A, AB[g], B) for g in range(3)], rtol=1e-10)
    np.testing.assert_allclose(s.total.value, [salib.total_order(A, AB[g], B) for g in range(3)], rtol=1e-10)
