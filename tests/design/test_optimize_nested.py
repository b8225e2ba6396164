"""optimize(method="nested"): the profile search, its use of the map, its budget, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs.design import Box, cost_map, optimize
from robustmbs.errors import InputError

TARGET = np.array([1.0, 2.0])
BOX = Box([0.0, 0.0], [3.0, 3.0], names=("a", "b"))


def test_nested_from_the_map_finds_the_sampled_minimiser(toy):
    # Reference: the exact minimiser of the sampled cost (conftest.sample_minimiser). The
    # map's best point (7 x 7) brackets it; both Brent searches stop within xatol = 1e-4 of
    # the unit box, so 20 xatol of the width (3) is a loose bound (seen: < 1e-4 of it).
    m = cost_map(toy.performance, BOX, target=TARGET, n_grid=7)
    res = optimize(toy.performance, BOX, target=TARGET, method="nested", cost_map=m)
    assert res.success and res.method == "nested"
    np.testing.assert_allclose(res.d_opt, toy.sample_minimiser(TARGET), atol=20 * 1e-4 * 3.0)
    # inside the map's cells next to its best point: one step (0.5) in b, two in a
    assert abs(res.d_opt[1] - m.best_point[1]) <= 0.5 + 1e-12
    assert abs(res.d_opt[0] - m.best_point[0]) <= 1.0 + 1e-12


def test_nested_evaluates_few_outer_values(toy):
    # The point of the method: many designs, few distinct values of the outer component
    # (the expensive one for the solvers it is meant for). Bounded Brent to 1e-4 over the
    # whole [0, 1] takes at most ~25 outer values; each inner search several designs.
    res = optimize(toy.performance, BOX, target=TARGET, method="nested")
    outer = np.unique(res.path[:, 1])
    assert outer.size <= 30
    assert res.nfev >= 4 * outer.size
    # the other component as outer: the same optimum
    res0 = optimize(toy.performance, BOX, target=TARGET, method="nested", options={"outer": 0})
    np.testing.assert_allclose(res0.d_opt, res.d_opt, atol=20 * 1e-4 * 3.0)
    assert np.unique(res0.path[:, 0]).size <= 30


def test_nested_budget_reported(toy):
    # an inner budget too small to converge is reported, not hidden
    res = optimize(toy.performance, BOX, target=TARGET, method="nested", options={"inner_maxiter": 2})
    assert not res.success and "inner search(es) did not converge" in res.message


def test_nested_follows_a_minimum_outside_the_first_window():
    # A narrow valley b = 0.25 a + 0.1 with its minimum at a = 2.6 (D = 0 there, exactly):
    # the 7 x 7 map's best point is far from it along a, outside the first window (two map
    # steps in a, one in b), so the windows must move. Reference: the closed-form minimiser
    # (2.6, 0.75), to 20 xatol of the width; Nelder-Mead from the same map finds it too.
    xi = np.random.default_rng(5).standard_normal((50, 2)) * 1e-9  # CRN rows, negligible spread

    def perf(d, level=1.0):
        a, b = d
        return np.array([10.0 * (b - 0.25 * a - 0.1), a - 2.6])[None] + xi

    m = cost_map(perf, BOX, target=[0.0, 0.0], n_grid=7)
    for outer in (0, 1):
        res = optimize(perf, BOX, target=[0.0, 0.0], method="nested", cost_map=m, options={"outer": outer})
        assert res.success, res.message
        np.testing.assert_allclose(res.d_opt, [2.6, 0.75], atol=20 * 1e-4 * 3.0)


def test_nested_on_the_boundary(toy):
    # a in [1.5, 3]: the constrained optimum is a = 1.5 (the free minimiser 0.81 lies below);
    # bounded Brent approaches the bound to within its tolerance (xatol of the unit box).
    box = Box([1.5, 0.0], [3.0, 3.0])
    res = optimize(toy.performance, box, target=TARGET, method="nested")
    assert res.d_opt[0] == pytest.approx(1.5, abs=20 * 1e-4 * 1.5)


@pytest.mark.parametrize(
    ("options", "msg"),
    [
        ({"outer": 2}, r"`options\['outer'\]` must be 0 or 1 \(a component index\), got 2"),
        ({"fatol": 1.0}, r"`options` of method 'nested' must be among .*got \['fatol'\]"),
        ({"inner_maxiter": 0}, r"`options\['inner_maxiter'\]` must be a positive integer, got 0"),
    ],
)
def test_nested_bad_options(toy, options, msg):
    with pytest.raises(InputError, match=msg):
        optimize(toy.performance, BOX, target=TARGET, method="nested", options=options)


def test_nested_needs_two_components(make_toy):
    toy3 = make_toy(n=3)
    with pytest.raises(InputError, match="`method` 'nested' needs a design of 2 components, got n_d = 3"):
        optimize(toy3.performance, Box([0.0] * 3, [3.0] * 3), target=[1.0, 2.0, 1.0], method="nested")
