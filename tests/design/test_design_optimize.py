"""optimize: the toy's minimiser, the boundary optimum, paired neighbour checks, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs.design import METHODS, Box, DesignResult, cost_map, optimize
from robustmbs.errors import InputError

TARGET = np.array([1.0, 2.0])
BOX = Box([0.0, 0.0], [3.0, 3.0], names=("a", "b"))
XTOL = 1e-4


@pytest.mark.parametrize("method", METHODS)
def test_finds_the_minimiser(toy, method):
    # Two references. (1) The exact minimiser of the sampled cost D_N (a quadratic per
    # component with CRN, conftest.sample_minimiser): the optimiser sees exactly that
    # function, so only its own tolerance separates them; allowed 20 * xtol of the box
    # width (Nelder-Mead stops when the simplex is within xtol, its best vertex is then
    # within a few xtol; L-BFGS-B stops on a projected gradient of 1e-8 with 1e-6 forward
    # differences). Seen: <= 3e-5 of the width. (2) The true minimiser g*/(1 + s^2): D_N's
    # minimiser differs from it by Monte Carlo error, 4 delta-method standard deviations.
    res = optimize(toy.performance, BOX, target=TARGET, method=method, xtol=XTOL)
    assert isinstance(res, DesignResult) and res.success and res.method == method
    d_hat = toy.sample_minimiser(TARGET)
    np.testing.assert_allclose(res.d_opt, d_hat, atol=20 * XTOL * 3.0)
    truth = toy.true_minimiser(TARGET)
    assert np.all(np.abs(res.d_opt - truth) < 4 * toy.minimiser_sd(TARGET))
    # the cost reported is the estimate at d_opt, within 4 sigma of the closed form
    assert abs(res.cost.value - toy.true_cost(res.d_opt, TARGET)) < 4 * res.cost.stderr


def test_path_and_counts(toy):
    res = optimize(toy.performance, BOX, target=TARGET)
    np.testing.assert_array_equal(res.x0, BOX.centre)
    np.testing.assert_array_equal(res.path[0], res.x0)
    assert res.path.shape == (res.nfev, 2) and res.path_cost.shape == (res.nfev,)
    assert res.path_cost.min() == res.cost.value
    assert np.any(np.all(res.path == res.d_opt, axis=1))
    # every design evaluated once (cache), neighbours counted separately
    assert toy.calls == res.nfev + res.nfev_neighbours
    assert np.unique(res.path, axis=0).shape[0] == res.nfev
    assert all(BOX.contains(p) for p in res.path)


def test_start_from_cost_map_best_point(toy):
    m = cost_map(toy.performance, BOX, target=TARGET, n_grid=4)
    res = optimize(toy.performance, BOX, target=TARGET, cost_map=m)
    np.testing.assert_array_equal(res.x0, m.best_point)
    res2 = optimize(toy.performance, BOX, target=TARGET, cost_map=m, x0=[0.1, 0.1])
    np.testing.assert_array_equal(res2.x0, [0.1, 0.1])  # an explicit x0 wins


def test_optimum_on_the_boundary(toy):
    # a in [1.5, 3]: the cost is convex in a and its free minimiser (0.81) is below the
    # box, so the constrained optimum is a = 1.5 exactly (Nelder-Mead clips onto the bound);
    # b is free: its sampled minimiser, to the optimiser's tolerance as above.
    box = Box([1.5, 0.0], [3.0, 3.0])
    res = optimize(toy.performance, box, target=TARGET)
    assert res.d_opt[0] == pytest.approx(1.5, abs=20 * XTOL * 1.5)
    assert res.d_opt[1] == pytest.approx(toy.sample_minimiser(TARGET)[1], abs=20 * XTOL * 3)
    # the neighbour below the bound is outside the box: 3 comparisons, not 4
    assert len(res.neighbours) == 3
    assert {(nb.component, nb.sign) for nb in res.neighbours} == {(0, 1), (1, -1), (1, 1)}
    up = next(nb for nb in res.neighbours if nb.component == 0)
    assert up.difference.ci_low > 0  # moving into the box costs, significantly


@pytest.mark.parametrize("method", ["Powell", "L-BFGS-B"])
def test_boundary_other_methods(toy, method):
    res = optimize(toy.performance, Box([1.5, 0.0], [3.0, 3.0]), target=TARGET, method=method)
    assert res.d_opt[0] == pytest.approx(1.5, abs=1e-3)


def test_distinguishable_with_enough_samples(make_toy):
    # At N = 4000 each +/-5 % neighbour is worse by ~0.028 (a) or ~0.045 (b), with paired
    # standard errors 0.0016 to 0.0076 (t >= 5.9 seen): resolved. The unpaired errors are
    # 0.056 to 0.061, 8 to 36 times larger: without CRN the same check would need 60 to
    # 1300 times more samples.
    toy = make_toy(N=4000)
    res = optimize(toy.performance, BOX, target=TARGET)
    assert len(res.neighbours) == 4
    assert res.distinguishable and res.is_local_minimum
    for nb in res.neighbours:
        assert nb.difference.value > 0
        assert nb.difference.stderr < nb.difference.stderr_unpaired / 5
        assert not (nb.difference.ci_unpaired_low > 0)  # unpaired could not tell
        np.testing.assert_allclose(
            nb.point - res.d_opt, nb.sign * 0.05 * 3.0 * np.eye(2)[nb.component], atol=1e-12
        )


def test_not_distinguishable_at_a_tiny_step(toy):
    # 0.1 % of the width: the cost rises by ~(1+s^2) h^2 ~ 1e-5, far inside the paired CI.
    res = optimize(toy.performance, BOX, target=TARGET, neighbour_step=0.001)
    assert not res.distinguishable and not res.is_local_minimum
    assert all(not nb.difference.significant for nb in res.neighbours)


def test_batched_neighbours(toy):
    res = optimize(toy.performance, BOX, target=TARGET,
                   performance_batch=toy.performance_batch)
    assert toy.batch_calls == 1 and len(res.neighbours) == 4


def test_level_zero_reaches_the_target(toy):
    # Deterministic model: D = ||d - g*||^2, minimised at d = g* = (1, 2) with D = 0.
    res = optimize(toy.performance, BOX, target=TARGET, level=0.0)
    np.testing.assert_allclose(res.d_opt, TARGET, atol=20 * XTOL * 3)
    assert res.cost.variance_part == pytest.approx(0.0, abs=1e-24)
    assert res.cost.value < 1e-6
    assert res.level == 0.0


def test_designs_that_fail_are_avoided(toy):
    # All samples fail for a < 0.5: the optimiser sees +inf there and still finds the
    # sampled minimiser, which lies outside that region.
    def perf(d, level=1.0):
        G = toy.performance(d, level)
        return np.full_like(G, np.nan) if d[0] < 0.5 else G

    res = optimize(perf, BOX, target=TARGET, x0=[2.5, 2.5])
    np.testing.assert_allclose(res.d_opt, toy.sample_minimiser(TARGET), atol=20 * XTOL * 3)
    failed = np.isnan(res.path_cost)
    assert failed.any()  # the simplex did step there (5 times, seen) ...
    assert np.all(res.path[failed, 0] < 0.5) and np.all(res.path[~failed, 0] >= 0.5)
    assert res.cost.n_failed == 0  # ... and left


def test_progress_hook(toy, recorder):
    res = optimize(toy.performance, BOX, target=TARGET, maxfev=150, progress=recorder)
    assert recorder.starts == 1 and recorder.total == 150 + 4 and recorder.finished == 1
    assert recorder.advanced == res.nfev + res.nfev_neighbours


def test_maxfev_budget_is_reported(toy):
    res = optimize(toy.performance, BOX, target=TARGET, maxfev=8)
    assert not res.success and res.nfev <= 9
    assert "maximum" in res.message.lower()


def test_options_override(toy):
    res = optimize(toy.performance, BOX, target=TARGET, options={"xatol": 1e-2, "fatol": 1e-2})
    tight = optimize(toy.performance, BOX, target=TARGET)
    assert res.nfev < tight.nfev


# --- bad input --------------------------------------------------------------------------


def test_x0_outside_box(toy):
    with pytest.raises(InputError, match=r"`x0` must lie in the admissible box, got \[3.5 1. \]: "
                                         r"a = 3.5 not in \[0, 3\]"):
        optimize(toy.performance, BOX, target=TARGET, x0=[3.5, 1.0])
    with pytest.raises(InputError, match=r"`x0` must have shape \(2\)"):
        optimize(toy.performance, BOX, target=TARGET, x0=[1.0, 1.0, 1.0])


def test_target_wrong_length(toy):
    with pytest.raises(InputError, match=r"`target` must have length 2 \(n_g"):
        optimize(toy.performance, BOX, target=[1.0, 2.0, 3.0])


@pytest.mark.parametrize(
    ("kwargs", "msg"),
    [
        ({"method": "BFGS"}, r"`method` must be one of \['Nelder-Mead', 'Powell', 'L-BFGS-B', 'nested'\], "
                             r"got 'BFGS'"),
        ({"maxfev": 0}, "`maxfev` must be a positive integer, got 0"),
        ({"xtol": -1.0}, "`xtol` must be > 0, got -1.0"),
        ({"neighbour_step": 0.0}, r"`neighbour_step` must be in \(0.0, 0.5\], got 0.0"),
        ({"confidence": 2.0}, r"`confidence` must be in \(0, 1\), got 2.0"),
        ({"cost_map": "map"}, "`cost_map` must be a CostMap"),
        ({"options": [1]}, "`options` must be a mapping"),
    ],
)
def test_bad_arguments(toy, kwargs, msg):
    with pytest.raises(InputError, match=msg):
        optimize(toy.performance, BOX, target=TARGET, **kwargs)


def test_method_name_is_case_insensitive(toy):
    assert optimize(toy.performance, BOX, target=TARGET, method="powell").method == "Powell"
