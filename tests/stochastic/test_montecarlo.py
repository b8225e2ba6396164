"""The Monte Carlo driver: contract, determinism, resume, failures, stopping, bad input.

The toy evaluator draws three uniforms per sample from the sample's own generator; its
output ``u`` is their sum, of known mean 3/2 and variance 3/12, and ``parts`` the three
draws. A slow, obviously correct loop over samples (one generator at a time) is the oracle
the batched driver is compared with, bitwise.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robustmbs.errors import InputError, ModelError
from robustmbs.stochastic import (
    BlockResult,
    MonteCarloResult,
    NullProgress,
    SampleBlock,
    SampleStatus,
    SerialExecutor,
    StoppingRule,
    mean_estimate,
    run_monte_carlo,
)
from robustmbs.stochastic._seeds import sample_generator


@dataclass
class Uniforms:
    """Sum of three uniforms per sample, with optional injected failures.

    ``diverge_above``: samples whose sum exceeds it are marked DIVERGED. ``raise_at``: the
    block holding this sample index raises ZeroDivisionError. ``nan_at``: this sample's
    output is NaN though reported ok. ``interrupt_at``: the block holding this index raises
    KeyboardInterrupt (a user pressing Ctrl-C). ``calls`` records the blocks evaluated.
    """

    diverge_above: float | None = None
    raise_at: int | None = None
    nan_at: int | None = None
    interrupt_at: int | None = None
    delay_s: float = 0.0
    calls: list[tuple[int, int]] = field(default_factory=list)

    def __call__(self, block: SampleBlock) -> BlockResult:
        self.calls.append((int(block.indices[0]), int(block.indices[-1]) + 1))
        if self.interrupt_at is not None and self.interrupt_at in block.indices:
            raise KeyboardInterrupt
        if self.raise_at is not None and self.raise_at in block.indices:
            raise ZeroDivisionError("division by zero in the model")
        time.sleep(self.delay_s)
        parts = np.array([g.uniform(size=3) for g in block.generators("parameters")])
        u = parts.sum(axis=1)
        status = np.zeros(len(block), np.int8)
        if self.diverge_above is not None:
            status[u > self.diverge_above] = SampleStatus.DIVERGED
        if self.nan_at is not None:
            u[block.indices == self.nan_at] = np.nan
        return BlockResult({"u": u, "parts": parts}, status)


def serial(evaluate, **kw) -> MonteCarloResult:
    kw.setdefault("seed", 11)
    return run_monte_carlo(evaluate, executor=SerialExecutor(), **kw)


def assert_same(a: MonteCarloResult, b: MonteCarloResult) -> None:
    """Bitwise the same samples, statuses and messages."""
    assert a.seed == b.seed
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_array_equal(a.status, b.status)
    assert a.messages == b.messages
    assert a.outputs.identical(b.outputs)
    for name in a.outputs.data_vars:
        assert a.outputs[name].values.tobytes() == b.outputs[name].values.tobytes()


class Recorder:
    def __init__(self) -> None:
        self.events: list[tuple[str, int | None]] = []

    def start(self, total: int) -> None:
        self.events.append(("start", total))

    def advance(self, n: int = 1) -> None:
        self.events.append(("advance", n))

    def finish(self) -> None:
        self.events.append(("finish", None))


def test_sample_block_generators_are_the_per_sample_streams():
    block = SampleBlock(np.array([5, 6, 7]), seed=3)
    for i, g in zip(block.indices, block.generators("excitation"), strict=True):
        assert g.standard_normal() == sample_generator(3, int(i), "excitation").standard_normal()
    assert len(block) == 3 and not block.indices.flags.writeable


def test_outputs_match_a_sample_by_sample_loop_bitwise():
    res = serial(Uniforms(), n_samples=37, block_size=5)
    oracle = np.array([sample_generator(11, i, "parameters").uniform(size=3) for i in range(37)])
    assert res.outputs["parts"].values.tobytes() == oracle.tobytes()
    assert res.outputs["u"].values.tobytes() == oracle.sum(axis=1).tobytes()
    assert res.outputs["parts"].dims == ("sample", "parts_dim_0")
    assert res.outputs["sample"].values.tolist() == list(range(37))


def test_moments_of_a_known_law():
    # Sum of three U(0, 1): mean 1.5, variance 0.25; 4 standard errors.
    res = serial(Uniforms(), n_samples=2000, block_size=256)
    m, v = res.mean("u"), res.variance("u")
    assert abs(m.value - 1.5) < 4 * m.stderr and abs(v.value - 0.25) < 4 * v.stderr
    assert (res.n_samples, res.n_ok, res.n_failed, res.stop_reason) == (2000, 2000, 0, "completed")
    c = res.covariance("parts")
    assert c.value.shape == (3, 3)
    np.testing.assert_allclose(np.diag(c.value), 1 / 12, atol=4 * np.diag(c.stderr).max())
    q = res.quantile("u", 0.5)
    assert q.ci_low <= 1.5 <= q.ci_high
    pdf = res.pdf("u", [1.5])  # true density at the mode: 3/4
    assert abs(pdf.value[0] - 0.75) < 4 * pdf.stderr[0] + 0.05  # + smoothing bias, h ~ 0.1
    cc = res.convergence("u", n_points=5)
    assert cc.n[-1] == 2000 and cc.value[-1] == m.value
    assert "n_samples=2000" in repr(res) and "'u'" in repr(res)


@pytest.mark.parametrize("block_size", [1, 7, 64, 500])
def test_block_size_does_not_change_the_result(block_size):
    ref = serial(Uniforms(), n_samples=200, block_size=50)
    assert_same(serial(Uniforms(), n_samples=200, block_size=block_size), ref)


@settings(max_examples=15, deadline=None)
@given(n=st.integers(1, 60), block_size=st.integers(1, 70))
def test_any_chunking_gives_the_reference_samples(n, block_size):
    res = serial(Uniforms(), n_samples=n, block_size=block_size, seed=5)
    oracle = [sample_generator(5, i, "parameters").uniform(size=3).sum() for i in range(n)]
    assert res.outputs["u"].values.tolist() == oracle


def test_interrupted_run_resumes_to_the_uninterrupted_result(tmp_path):
    ref = serial(Uniforms(), n_samples=100, block_size=10)
    store = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        serial(Uniforms(interrupt_at=55), n_samples=100, block_size=10, store=store)
    assert len(list(store.glob("block-*.nc"))) == 5  # blocks 0..4 were done and kept
    again = Uniforms()
    res = serial(again, n_samples=100, block_size=10, store=store, resume=True)
    assert again.calls == [(s, s + 10) for s in range(50, 100, 10)]  # only the missing ones
    assert res.n_loaded == 50
    assert_same(res, ref)


def test_run_stopped_after_some_blocks_resumes_to_the_full_result(tmp_path):
    ref = serial(Uniforms(), n_samples=90, block_size=20)
    store = tmp_path / "run"
    part = serial(Uniforms(), n_samples=90, block_size=20, store=store, stop=StoppingRule(40))
    assert part.n_samples == 40 and part.stop_reason == "max_samples"
    again = Uniforms()
    res = serial(again, n_samples=90, block_size=20, store=store, resume=True)
    assert again.calls == [(40, 60), (60, 80), (80, 90)] and res.n_loaded == 40
    assert_same(res, ref)
    lazy = serial(Uniforms(), n_samples=90, block_size=20, store=store, resume=True, keep_in_memory=False)
    with lazy:
        assert lazy.n_loaded == 90
        assert_same(lazy, ref)


def test_resume_with_another_seed_or_metadata_names_what_differs(tmp_path):
    store = tmp_path / "run"
    meta = {"cov_mass": 0.1, "speed_m_s": 6.0, "road": "D"}
    serial(Uniforms(), n_samples=20, block_size=10, store=store, metadata=meta)
    with pytest.raises(InputError, match=r"`seed` must match the store's, got 12 .* has 11"):
        serial(Uniforms(), n_samples=20, block_size=10, store=store, resume=True, metadata=meta, seed=12)
    other = {"cov_mass": 0.15, "speed_m_s": 6.0, "extra": 1}
    with pytest.raises(InputError) as err:
        serial(Uniforms(), n_samples=20, block_size=10, store=store, resume=True, metadata=other)
    msg = str(err.value)
    assert "'cov_mass' (store 0.1, given 0.15)" in msg
    assert "'extra' (not in the store" in msg and "'road' (only in the store" in msg
    assert "speed_m_s" not in msg
    with pytest.raises(InputError, match=r"already holds 2 block file\(s\).*resume=True"):
        serial(Uniforms(), n_samples=20, block_size=10, store=store, metadata=meta)


def test_failed_samples_are_recorded_counted_and_left_out():
    ev = Uniforms(diverge_above=2.2, raise_at=23, nan_at=41)
    res = serial(ev, n_samples=60, block_size=10)
    status = res.status
    assert np.all(status[20:30] == SampleStatus.EVALUATOR_ERROR)
    assert all("ZeroDivisionError: division by zero in the model" in m for m in res.messages[20:30])
    assert status[41] == SampleStatus.NONFINITE_OUTPUT and "'u' is not finite" in res.messages[41]
    diverged = np.flatnonzero(status == SampleStatus.DIVERGED)
    assert diverged.size > 0 and all("diverged: try" in res.messages[i] for i in diverged)
    assert res.n_failed == 10 + 1 + diverged.size == np.count_nonzero(status)
    # Failed samples are NaN in the outputs, never averaged in.
    u = res.outputs["u"].values
    assert np.all(np.isnan(u[status != 0])) and np.all(np.isfinite(u[status == 0]))
    ok = u[status == 0]
    assert res.mean("u").value == mean_estimate(ok).value and res.mean("u").n == res.n_ok
    assert res.values("u").shape == (res.n_ok,)
    assert all(m == "" for m, s in zip(res.messages, status, strict=True) if s == 0)


def test_an_input_error_in_the_evaluator_stops_the_run_at_once():
    def bad(block):
        raise ModelError("`mass` of body 'seat' must be > 0 kg, got -85")

    with pytest.raises(ModelError, match="`mass` of body 'seat'"):
        serial(bad, n_samples=10)


def test_evaluator_breaking_the_contract_is_reported():
    with pytest.raises(InputError, match=r"`evaluate` must return a BlockResult, got dict"):
        serial(lambda b: {"u": np.zeros(len(b))}, n_samples=3)
    with pytest.raises(InputError, match=r"one status per sample of the block \(3\), got 2"):
        serial(lambda b: BlockResult({"u": np.zeros(2)}), n_samples=3)

    def changing(block):
        width = 2 if block.indices[0] == 0 else 3
        return BlockResult({"u": np.zeros((len(block), width))})

    with pytest.raises(InputError, match=r"same outputs for every block, got u \(n, 3\).*u \(n, 2\)"):
        serial(changing, n_samples=10, block_size=5)


def test_stops_on_the_target_relative_standard_error():
    # rel. stderr of the mean of u ~ 0.5 / (1.5 sqrt(n)): 0.02 is reached near n = 280.
    rule = StoppingRule(target_rel_stderr=0.02, on="u")
    res = serial(Uniforms(), n_samples=5000, block_size=20, stop=rule)
    assert res.stop_reason == "target" and res.converged is True
    assert res.n_samples < 5000 and res.n_samples % 20 == 0
    assert res.mean("u").rel_stderr <= 0.02
    shorter = serial(Uniforms(), n_samples=res.n_samples - 20, block_size=20)
    assert shorter.mean("u").rel_stderr > 0.02  # one block fewer was not enough
    capped = serial(Uniforms(), n_samples=100, block_size=20, stop=rule)
    assert capped.n_samples == 100 and capped.converged is False
    # The rule sees blocks in index order, whatever the block size's chunking of time.
    assert_same(serial(Uniforms(), n_samples=5000, block_size=20, stop=rule), res)


def test_min_samples_holds_back_an_early_stop():
    rule = StoppingRule(target_rel_stderr=0.5, on="u", min_samples=100)
    res = serial(Uniforms(), n_samples=1000, block_size=10, stop=rule)
    assert res.n_samples == 100 and res.stop_reason == "target"


def test_stops_on_the_sample_and_time_budgets():
    res = serial(Uniforms(), n_samples=500, block_size=16, stop=StoppingRule(max_samples=50))
    assert (res.n_samples, res.stop_reason, res.converged) == (50, "max_samples", None)
    slow = Uniforms(delay_s=0.02)
    res = serial(slow, n_samples=400, block_size=4, stop=StoppingRule(time_budget_s=0.1))
    assert res.stop_reason == "time_budget" and 4 <= res.n_samples < 400
    assert res.n_samples % 4 == 0 and res.elapsed_s >= 0.1


def test_progress_is_told_planned_done_and_finished(tmp_path):
    rec = Recorder()
    serial(Uniforms(), n_samples=25, block_size=10, progress=rec, store=tmp_path / "s")
    assert rec.events == [("start", 25), ("advance", 10), ("advance", 10), ("advance", 5), ("finish", None)]
    rec = Recorder()
    with pytest.raises(KeyboardInterrupt):
        serial(Uniforms(interrupt_at=0), n_samples=25, progress=rec)
    assert rec.events == [("start", 25), ("finish", None)]
    NullProgress().advance(3)


def test_keep_in_memory_false_streams_to_the_store(tmp_path):
    ref = serial(Uniforms(raise_at=3), n_samples=30, block_size=8)
    with serial(Uniforms(raise_at=3), n_samples=30, block_size=8, store=tmp_path / "s", keep_in_memory=False) as lazy:
        assert lazy.outputs["u"].chunks is not None  # dask-backed, read on demand
        assert lazy.mean("u").value == ref.mean("u").value
        assert_same(lazy, ref)


def test_result_methods_refuse_unknown_outputs_and_too_few_samples():
    res = serial(Uniforms(diverge_above=0.0), n_samples=5)
    assert res.n_ok == 0
    with pytest.raises(InputError, match=r"`name` must be an output of the run, got 'v'.*'u'"):
        res.mean("v")
    with pytest.raises(InputError, match=r"output 'u' has 0 successful sample\(s\) out of 5"):
        res.variance("u")


def test_block_result_checks_its_fields():
    assert BlockResult({"x": np.ones(2)}, message=("", "")).status.dtype == np.int8
    cases = [
        (dict(outputs=[1, 2]), r"`outputs` must be a dict"),
        (dict(outputs={"status": np.ones(2)}), r"names must be Python identifiers.*'status'"),
        (dict(outputs={"a b": np.ones(2)}), r"names must be Python identifiers.*'a b'"),
        (dict(outputs={"x": np.ones(2) * 1j}), r"`outputs\['x'\]` must be a real array"),
        (dict(outputs={"x": 1.0}), r"`outputs\['x'\]` must be a real array.*shape \(\)"),
        (dict(outputs={}), r"`status` must be given when `outputs` is empty"),
        (dict(outputs={"x": np.ones(2)}, status=[0, 300]), r"`status` must be a 1-D array of int8"),
        (dict(outputs={"x": np.ones(3)}, status=[0, 0]), r"must all have 2 samples.*\{'x': 3\}"),
        (dict(outputs={"x": np.ones(2)}, message=("",)), r"`message` must be a tuple of 2"),
    ]
    for kwargs, pattern in cases:
        with pytest.raises(InputError, match=pattern):
            BlockResult(**kwargs)


def test_sample_block_checks_its_fields():
    with pytest.raises(InputError, match=r"`indices` must be a non-empty 1-D array"):
        SampleBlock([], seed=1)
    with pytest.raises(InputError, match=r"`indices` must be .*integers >= 0"):
        SampleBlock([0.5, 1.5], seed=1)
    with pytest.raises(InputError, match=r"`seed` must be a non-negative integer, got -1"):
        SampleBlock([0], seed=-1)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        (dict(n_samples=0), r"`n_samples` must be an integer >= 1, got 0"),
        (dict(n_samples=-5), r"`n_samples` must be an integer >= 1, got -5"),
        (dict(n_samples=10.0), r"`n_samples` must be an integer >= 1, got 10.0"),
        (dict(n_samples=True), r"`n_samples` must be an integer >= 1, got True"),
        (dict(block_size=0), r"`block_size` must be an integer >= 1, got 0"),
        (dict(block_size=-1), r"`block_size` must be an integer >= 1, got -1"),
        (dict(seed=1.5), r"`seed` must be a non-negative integer, got 1.5"),
        (dict(seed="7"), r"`seed` must be a non-negative integer, got '7'"),
        (dict(seed=-3), r"`seed` must be a non-negative integer, got -3"),
        (dict(executor="mpi"), r"`executor` must be an Executor, None or one of.*got 'mpi'"),
        (dict(executor=object()), r"`executor` must have a map_unordered"),
        (dict(stop=100), r"`stop` must be a StoppingRule or None, got 100"),
        (dict(progress=object()), r"`progress` must have methods.*without start, advance"),
        (dict(keep_in_memory=False), r"`keep_in_memory` may be False only with a `store`"),
        (dict(resume="yes"), r"`resume` must be True or False, got 'yes'"),
        (dict(metadata={"f": object()}), r"`metadata` must be JSON-serialisable"),
        (dict(metadata={1: 2}), r"`metadata` keys must be strings, got \[1\]"),
        (
            dict(stop=StoppingRule(target_rel_stderr=0.1, on="v")),
            r"`stop.on` must name an output of `evaluate`, got 'v'; the outputs are \['parts', 'u'\]",
        ),
    ],
)
def test_run_refuses_bad_input(kwargs, pattern):
    args = dict(n_samples=10, seed=1, executor=SerialExecutor()) | kwargs
    with pytest.raises(InputError, match=pattern):
        run_monte_carlo(Uniforms(), **args)


def test_run_refuses_an_evaluator_that_is_not_callable():
    with pytest.raises(InputError, match=r"`evaluate` must be a callable evaluate\(block\), got 3"):
        run_monte_carlo(3, n_samples=10, seed=1)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        (dict(max_samples=0), r"`max_samples` must be an integer >= 1, got 0"),
        (dict(target_rel_stderr=-0.1, on="u"), r"`target_rel_stderr` must be > 0, got -0.1"),
        (dict(target_rel_stderr=0.1), r"`on` must name the output.*got None"),
        (dict(on="u"), r"`on` is used only with `target_rel_stderr`"),
        (dict(time_budget_s=0), r"`time_budget_s` must be > 0 s, got 0"),
        (dict(min_samples=1), r"`min_samples` must be an integer >= 2, got 1"),
    ],
)
def test_stopping_rule_refuses_bad_values(kwargs, pattern):
    with pytest.raises(InputError, match=pattern):
        StoppingRule(**kwargs)


def test_seed_may_exceed_64_bits(tmp_path):
    big = 2**70 + 3
    res = serial(Uniforms(), n_samples=4, seed=big, store=tmp_path / "s")
    assert res.seed == big
    again = serial(Uniforms(), n_samples=4, seed=big, store=tmp_path / "s", resume=True)
    assert again.n_loaded == 4 and math.isfinite(again.mean("u").value)


def test_memory_estimate_counts_results_and_worker_buffers_and_refuses_too_much():
    from robustmbs.stochastic import check_memory, estimate_memory

    est = estimate_memory(n_samples=10**6, values_per_sample=100, block_size=64, workers=4,
                          work_per_sample=10**6)
    assert est.results == 10**6 * 100 * 8 and est.workers == 4 * 64 * 10**6
    assert est.total == est.results + est.workers
    streamed = estimate_memory(n_samples=10**6, values_per_sample=100, block_size=64, workers=4,
                               keep_in_memory=False)
    assert streamed.results == 0
    # --samples 1e12 on a record of 8193 frequencies x 2 outputs: refused before any work
    huge = estimate_memory(n_samples=10**12, values_per_sample=2 * 8193, block_size=32, workers=2)
    assert huge.available is not None and huge.available > 0
    with pytest.raises(InputError, match=r"^the time-domain stage needs about .* GiB of memory .*"
                                         r"reduce the number of samples"):
        check_memory(huge, what="the time-domain stage")
    small = estimate_memory(n_samples=16, values_per_sample=2 * 8193, block_size=8, workers=2)
    assert check_memory(small) is small
    with pytest.raises(InputError, match=r"`values_per_sample` must be an integer >= 0, got -1"):
        estimate_memory(n_samples=1, values_per_sample=-1, block_size=1, workers=1)
