"""The stopping rule on an estimator's relative interval half-width (a mean, a variance, D).

The toy evaluator draws a performance vector ``G`` of two normal components per sample
from the sample's own generator. The oracle for where a run stops is the estimator itself,
computed here on the first ``k`` blocks of a run without a rule: the rule must stop at the
first ``k`` whose interval is narrow enough, and ``k - 1`` blocks (already past
``min_samples``) must not be.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robustmbs.errors import InputError
from robustmbs.stochastic import (
    BlockResult,
    MonteCarloResult,
    ProcessExecutor,
    SampleBlock,
    SampleStatus,
    SerialExecutor,
    StoppingRule,
    mean_estimate,
    precision_reached,
    relative_half_width,
    run_monte_carlo,
    variance_estimate,
)

BLOCK = 20
TARGET_G = np.array([4.0, 2.5])  # g*, a target the mean of G misses (D has a bias part)


@dataclass(frozen=True)
class Performance:
    """``G`` (n, 2): normal, mean (5, 3), standard deviations (1, 0.5); ``x`` (n,) a second
    output. ``diverge_above``: samples whose first component exceeds it are DIVERGED."""

    diverge_above: float | None = None

    def __call__(self, block: SampleBlock) -> BlockResult:
        z = np.array([g.standard_normal(2) for g in block.generators("parameters")])
        G = np.array([5.0, 3.0]) + np.array([1.0, 0.5]) * z
        status = np.zeros(len(block), np.int8)
        if self.diverge_above is not None:
            status[G[:, 0] > self.diverge_above] = SampleStatus.DIVERGED
        return BlockResult({"G": G, "x": z[:, 0]}, status)


def d_like(G: np.ndarray) -> Any:
    """The robust cost's estimate ``D = E ||G - g*||^2``: the mean of the squared distance."""
    return mean_estimate(((G - TARGET_G) ** 2).sum(axis=1))


class Shuffled:
    """An in-process executor that hands results back out of order (each group of four
    blocks in reverse), as a pool of workers may."""

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[tuple[Any, Any]]:
        group: list[Any] = []
        for item in items:
            group.append(item)
            if len(group) == 4:
                yield from ((it, fn(it)) for it in reversed(group))
                group = []
        yield from ((it, fn(it)) for it in reversed(group))

    def close(self) -> None:
        pass


def run(evaluate=None, executor=None, **kw) -> MonteCarloResult:
    kw.setdefault("seed", 5)
    kw.setdefault("block_size", BLOCK)
    return run_monte_carlo(evaluate or Performance(), executor=executor or SerialExecutor(), **kw)


def first_block_meeting(ref: MonteCarloResult, estimator, target: float, min_samples: int) -> int:
    """The oracle: the first k whose first k blocks' successful samples meet the target."""
    G = np.asarray(ref.outputs["G"].values)
    ok = ref.status == 0
    for k in range(1, ref.n_samples // BLOCK + 1):
        sel = G[: k * BLOCK][ok[: k * BLOCK]]
        if sel.shape[0] >= min_samples and precision_reached(estimator(sel), target):
            return k
    raise AssertionError("the reference run never meets the target: enlarge it")


def same(a: MonteCarloResult, b: MonteCarloResult) -> None:
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_array_equal(a.status, b.status)
    assert a.outputs["G"].values.tobytes() == b.outputs["G"].values.tobytes()
    assert (a.stop_reason, a.converged) == (b.stop_reason, b.converged)


@pytest.fixture(scope="module")
def reference() -> MonteCarloResult:
    return run(n_samples=2000)


@pytest.mark.parametrize(
    ("estimator", "target"),
    [
        pytest.param(d_like, 0.12, id="D-like"),
        pytest.param(variance_estimate, 0.25, id="variance"),
        pytest.param(None, 0.02, id="default-mean"),
    ],
)
def test_stops_at_the_first_block_whose_interval_is_narrow_enough(reference, estimator, target):
    own = mean_estimate if estimator is None else estimator
    k = first_block_meeting(reference, own, target, min_samples=30)
    rule = StoppingRule(target_rel_half_width=target, on="G", estimator=estimator)
    res = run(n_samples=2000, stop=rule)
    assert (res.stop_reason, res.converged, res.n_samples) == ("target", True, k * BLOCK)
    # Past min_samples one block earlier, so it is the width that held the run back.
    assert (k - 1) * BLOCK >= 30
    before = np.asarray(reference.outputs["G"].values)[: (k - 1) * BLOCK]
    assert not precision_reached(own(before), target)
    assert np.all(relative_half_width(own(res.values("G"))) <= target)
    # The samples are those of an unstopped run, bit for bit.
    assert res.outputs["G"].values.tobytes() == reference.outputs["G"].values[: k * BLOCK].tobytes()


def test_the_design_layers_robust_cost_is_an_estimator(reference):
    # The rule takes the design layer's D as a callable (a CostEstimate: Hall's interval).
    from robustmbs.design import robust_cost

    def cost(G):
        return robust_cost(G, TARGET_G)

    k = first_block_meeting(reference, cost, 0.12, min_samples=30)
    res = run(n_samples=2000, stop=StoppingRule(target_rel_half_width=0.12, on="G", estimator=cost))
    assert (res.stop_reason, res.converged, res.n_samples) == ("target", True, k * BLOCK)
    assert k > 2 and not precision_reached(cost(res.values("G")[: (k - 1) * BLOCK]), 0.12)


def test_the_default_estimator_is_the_mean_and_differs_from_the_stderr_rule(reference):
    dflt = run(n_samples=2000, stop=StoppingRule(target_rel_half_width=0.02, on="G"))
    explicit = run(n_samples=2000, stop=StoppingRule(target_rel_half_width=0.02, on="G", estimator=mean_estimate))
    same(dflt, explicit)
    # The half-width is t_{n-1} (about 1.97) standard errors: the same number as a stderr
    # target is met far earlier.
    assert run(n_samples=2000, stop=StoppingRule(target_rel_stderr=0.02, on="G")).n_samples < dflt.n_samples


def test_failed_samples_are_left_out_of_what_the_estimator_sees():
    seen: list[np.ndarray] = []

    def recording(G):
        seen.append(np.array(G))
        return variance_estimate(G)

    ev = Performance(diverge_above=6.0)
    res = run(ev, n_samples=2000, stop=StoppingRule(target_rel_half_width=0.25, on="G", estimator=recording))
    assert res.stop_reason == "target" and res.n_failed > 0
    np.testing.assert_array_equal(seen[-1], res.values("G"))
    assert seen[-1].shape == (res.n_ok, 2) and np.all(np.isfinite(seen[-1]))
    # One call per block from min_samples (30 successful samples) on: the end of the run
    # reuses the last verdict rather than calling again.
    n_ok = np.cumsum(res.status == 0)[BLOCK - 1 :: BLOCK]
    assert len(seen) == np.count_nonzero(n_ok >= 30)


def test_the_same_stop_whatever_the_order_blocks_finish_in():
    rule = StoppingRule(target_rel_half_width=0.12, on="G", estimator=d_like)
    ref = run(n_samples=2000, stop=rule)
    same(run(n_samples=2000, stop=rule, executor=Shuffled()), ref)


def test_the_same_stop_on_worker_processes(monkeypatch):
    # Workers unpickle Performance by reference: they must import this module by pytest's name.
    root = Path(__file__).resolve().parents[len(__name__.split(".")) - 1]
    monkeypatch.syspath_prepend(str(root))
    rule = StoppingRule(target_rel_half_width=0.25, on="G", estimator=variance_estimate)
    ref = run(n_samples=1000, stop=rule)
    with ProcessExecutor(2) as ex:
        same(run(n_samples=1000, stop=rule, executor=ex), ref)


def test_resume_stops_at_the_same_block(tmp_path):
    rule = StoppingRule(target_rel_half_width=0.12, on="G", estimator=d_like)
    ref = run(n_samples=2000, stop=rule)
    # Interrupted after 5 blocks (a budget), then resumed with the rule: the same k.
    store = tmp_path / "run"
    part = run(n_samples=2000, stop=StoppingRule(max_samples=5 * BLOCK), store=store)
    assert part.n_samples == 5 * BLOCK
    resumed = run(n_samples=2000, stop=rule, store=store, resume=True)
    same(resumed, ref)
    assert resumed.n_loaded == 5 * BLOCK
    # Resumed again from the store it wrote (every block stored): still the same k, and
    # streaming the outputs (keep_in_memory=False) keeps the rule's samples all the same.
    again = run(n_samples=2000, stop=rule, store=store, resume=True, keep_in_memory=False)
    with again:
        same(again, ref)
        assert again.n_loaded == ref.n_samples


def test_converged_is_false_when_the_budget_ends_first(reference):
    rule = StoppingRule(target_rel_half_width=0.01, on="G", estimator=variance_estimate)
    res = run(n_samples=200, stop=rule)
    assert (res.n_samples, res.stop_reason, res.converged) == (200, "completed", False)
    assert not precision_reached(variance_estimate(res.values("G")), 0.01)


def test_min_samples_holds_back_an_early_stop():
    rule = StoppingRule(target_rel_half_width=0.9, on="G", estimator=variance_estimate, min_samples=100)
    res = run(n_samples=1000, block_size=10, stop=rule)
    assert (res.n_samples, res.stop_reason) == (100, "target")


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        (
            dict(target_rel_stderr=0.1, target_rel_half_width=0.1, on="G"),
            r"give one of `target_rel_stderr` and `target_rel_half_width`, got both "
            r"\(target_rel_stderr=0.1, target_rel_half_width=0.1\)",
        ),
        (dict(target_rel_half_width=0.0, on="G"), r"`target_rel_half_width` must be > 0, got 0.0"),
        (
            dict(target_rel_half_width=0.1),
            r"`on` must name the output that `target_rel_half_width` applies to, got None",
        ),
        (dict(target_rel_half_width=0.1, on=3), r"`on` must name the output .* got 3"),
        (
            dict(target_rel_half_width=0.1, on="G", estimator="variance"),
            r"`estimator` must be a callable estimator\(samples\) returning an Estimate, got 'variance'",
        ),
        (
            dict(on="G", estimator=variance_estimate),
            r"`on` is used only with `target_rel_stderr` or `target_rel_half_width`, got on='G' and no target",
        ),
        (
            dict(estimator=variance_estimate),
            r"`estimator` is used only with `target_rel_half_width`, got estimator=variance_estimate "
            r"and no target_rel_half_width",
        ),
        (
            dict(target_rel_stderr=0.1, on="G", estimator=variance_estimate),
            r"`estimator` is used only with `target_rel_half_width`",
        ),
    ],
)
def test_rule_refuses_bad_values(kwargs, pattern):
    with pytest.raises(InputError, match=pattern):
        StoppingRule(**kwargs)


def test_on_must_be_an_output():
    pattern = r"`stop.on` must name an output of `evaluate`, got 'D'; the outputs are \['G', 'x'\]"
    with pytest.raises(InputError, match=pattern):
        run(n_samples=100, stop=StoppingRule(target_rel_half_width=0.1, on="D"))


def test_an_estimator_that_raises_is_one_input_error_naming_it():
    def cost_of_three(G):
        return mean_estimate(((G - np.zeros(3)) ** 2).sum(axis=1))  # a target of the wrong length

    rule = StoppingRule(target_rel_half_width=0.1, on="G", estimator=cost_of_three)
    with pytest.raises(
        InputError,
        match=r"`stop.estimator` .*cost_of_three raised ValueError: operands could not be broadcast.* on the 40 "
        r"successful samples of output 'G' \(shape \(40, 2\)\)",
    ) as err:
        run(n_samples=200, stop=rule)
    assert isinstance(err.value.__cause__, ValueError)


def test_an_estimator_that_writes_into_the_samples_is_refused():
    def centre_in_place(G):
        G -= G.mean(axis=0)
        return mean_estimate(G)

    rule = StoppingRule(target_rel_half_width=0.1, on="G", estimator=centre_in_place)
    with pytest.raises(InputError, match=r"centre_in_place raised ValueError: .*read-only"):
        run(n_samples=200, stop=rule)


def test_an_estimator_returning_no_interval_is_named():
    rule = StoppingRule(target_rel_half_width=0.1, on="G", estimator=lambda G: float(np.mean(G)))
    with pytest.raises(
        InputError, match=r"`stop.estimator` .*<lambda> must return an Estimate .* got float on the 40 successful"
    ):
        run(n_samples=200, stop=rule)
