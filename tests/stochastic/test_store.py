"""The results store: its files as other tools see them, atomic writes, loading back.

The layout under test is the one documented in robustmbs.stochastic._store: one netCDF file
per block, ``block-<start>-<stop>.nc``, with ``sample``, ``status``, ``message``, the outputs
and the attributes ``format``, ``seed``, ``metadata``, ``metadata_digest``, ``checksum``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from robustmbs.errors import InputError
from robustmbs.stochastic import (
    BlockResult,
    SampleBlock,
    SampleStatus,
    SerialExecutor,
    load_monte_carlo,
    run_monte_carlo,
)


def evaluate(block: SampleBlock) -> BlockResult:
    """Normal draws, a 2x2 output, a failure at sample 3 and a raising block at 10..14."""
    if 12 in block.indices:
        raise RuntimeError("solver exploded: é")
    z = np.array([g.standard_normal(4) for g in block.generators("parameters")])
    status = np.where(block.indices == 3, SampleStatus.SOLVER_FAILURE, 0)
    msg = tuple("Newton: no convergence" if i == 3 else "" for i in block.indices)
    return BlockResult({"z": z[:, 0], "m": z.reshape(-1, 2, 2)}, status, msg)


def run(tmp_path, **kw):
    kw = (
        dict(
            n_samples=23,
            seed=99,
            block_size=5,
            store=tmp_path / "store",
            executor=SerialExecutor(),
            metadata={"level": 1.0, "d": np.array([665, 669])},
        )
        | kw
    )
    return run_monte_carlo(evaluate, **kw)


def test_one_complete_file_per_block_and_no_leftovers(tmp_path):
    run(tmp_path)
    names = sorted(p.name for p in (tmp_path / "store").iterdir())
    assert names == [f"block-{s:010d}-{min(s + 5, 23):010d}.nc" for s in range(0, 23, 5)]


def test_a_block_file_holds_samples_status_messages_outputs_and_metadata(tmp_path):
    res = run(tmp_path)
    with xr.open_dataset(tmp_path / "store" / "block-0000000000-0000000005.nc") as ds:
        assert ds["sample"].values.tolist() == [0, 1, 2, 3, 4]
        assert ds["status"].values.tolist() == [0, 0, 0, SampleStatus.SOLVER_FAILURE, 0]
        assert ds["message"].values.tolist()[3] == "Newton: no convergence"
        assert ds["m"].dims == ("sample", "m_dim_0", "m_dim_1")
        assert ds["z"].values[:3].tobytes() == res.outputs["z"].values[:3].tobytes()
        assert np.isnan(ds["z"].values[3])  # a failed sample's output: NaN, not its value
        assert ds.attrs["format"] == "robustmbs.montecarlo.block/2"
        assert ds.attrs["checksum"].startswith("sha256:") and len(ds.attrs["checksum"]) == 71
        assert ds.attrs["metadata_digest"].startswith("sha256:")
        assert ds.attrs["seed"] == "99"
        assert json.loads(ds.attrs["metadata"]) == {"d": [665, 669], "level": 1.0}
    with xr.open_dataset(tmp_path / "store" / "block-0000000010-0000000015.nc") as ds:
        # The block whose evaluation raised: statuses and messages, no outputs.
        assert set(ds.data_vars) == {"status", "message"}
        assert np.all(ds["status"].values == SampleStatus.EVALUATOR_ERROR)
        assert "RuntimeError: solver exploded: é" in ds["message"].values[0]


def test_temporary_files_are_not_taken_for_blocks(tmp_path):
    run(tmp_path, n_samples=10)
    store = tmp_path / "store"
    # What a kill during a write leaves behind: a hidden, partial temporary file.
    (store / ".block-0000000010-0000000015.nc.123.abc.tmp").write_bytes(b"CDF\x02partial")
    (store / "notes.txt").write_text("not a block")
    res = run(tmp_path, n_samples=15, resume=True)
    assert res.n_loaded == 10 and res.n_samples == 15
    assert (store / "block-0000000010-0000000015.nc").exists()


def test_load_gives_back_the_run(tmp_path):
    res = run(tmp_path)
    back = load_monte_carlo(tmp_path / "store")
    assert back.stop_reason == "loaded" and back.n_loaded == 23 and back.seed == 99
    assert back.metadata == {"d": [665, 669], "level": 1.0}
    assert back.outputs.identical(res.outputs)
    np.testing.assert_array_equal(back.status, res.status)
    assert back.messages == res.messages
    with load_monte_carlo(tmp_path / "store", keep_in_memory=False) as lazy:
        # The raising block has no variables in its file: it is filled with NaN lazily.
        assert lazy.outputs["m"].chunks is not None
        assert lazy.outputs.load().identical(res.outputs)
        assert lazy.n_failed == res.n_failed == 6


def test_load_refuses_an_empty_store_a_gap_and_mixed_runs(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=r"`store` must hold block files, got none"):
        load_monte_carlo(tmp_path / "empty")
    run(tmp_path)
    (tmp_path / "store" / "block-0000000005-0000000010.nc").unlink()
    with pytest.raises(InputError, match=r"no gap.*got block 10..14 after samples 0..4"):
        load_monte_carlo(tmp_path / "store")
    run(tmp_path, store=tmp_path / "other", seed=7, n_samples=10)
    src = tmp_path / "other" / "block-0000000005-0000000010.nc"
    src.rename(tmp_path / "store" / "block-0000000005-0000000010.nc")
    with pytest.raises(InputError, match=r"`seed` must match the store's, got 99 .* has 7"):
        load_monte_carlo(tmp_path / "store")


def test_store_must_be_a_directory(tmp_path):
    f = tmp_path / "file.nc"
    f.write_text("x")
    with pytest.raises(InputError, match=r"`store` must be a directory, got the file"):
        run(tmp_path, store=f)
    with pytest.raises(InputError, match=r"`store` must be a directory path, got 3"):
        run(tmp_path, store=3)


# -- checksums: a damaged block is recomputed, never trusted --------------------------------
def _corrupt_one_value(path, value: float) -> None:
    """Overwrite one stored float64 (netCDF-3 is big-endian) with another, in place."""
    raw = path.read_bytes()
    old = np.array(value, dtype=">f8").tobytes()
    assert old in raw
    path.write_bytes(raw.replace(old, np.array(value + 0.75, dtype=">f8").tobytes(), 1))


@pytest.mark.parametrize("damage", ["one value", "garbage", "truncated", "empty"])
def test_a_damaged_block_is_recomputed_and_reported(tmp_path, damage):
    ref = run(tmp_path / "ref")
    res = run(tmp_path)
    victim = tmp_path / "store" / "block-0000000005-0000000010.nc"
    if damage == "one value":
        _corrupt_one_value(victim, float(res.outputs["z"].values[6]))
    elif damage == "garbage":
        victim.write_bytes(np.random.default_rng(0).bytes(victim.stat().st_size))
    elif damage == "truncated":
        victim.write_bytes(victim.read_bytes()[: victim.stat().st_size // 2])
    else:
        victim.write_bytes(b"")
    with pytest.raises(InputError, match=r"block-0000000005-0000000010.nc .*resume=True"):
        load_monte_carlo(tmp_path / "store")
    again = run(tmp_path, resume=True)
    assert again.n_recomputed == 1 and "block-0000000005-0000000010.nc" in again.recomputed[0]
    assert again.n_loaded == 23 - 5
    assert again.outputs.identical(ref.outputs)  # the corrupted value is not in the result
    assert (tmp_path / "store" / "block-0000000005-0000000010.nc.damaged").exists()
    assert run(tmp_path, resume=True).n_recomputed == 0  # the recomputed block is intact
    assert load_monte_carlo(tmp_path / "store").outputs.identical(ref.outputs)


def test_a_block_from_before_checksums_is_not_trusted(tmp_path):
    run(tmp_path)
    victim = tmp_path / "store" / "block-0000000000-0000000005.nc"
    raw = victim.read_bytes().replace(b"robustmbs.montecarlo.block/2", b"robustmbs.montecarlo.block/1")
    victim.write_bytes(raw)
    again = run(tmp_path, resume=True)
    assert again.n_recomputed == 1 and "format 'robustmbs.montecarlo.block/1'" in again.recomputed[0]


def test_resume_names_the_nested_settings_that_differ(tmp_path):
    meta = {"solver": {"band": [0.5, 80.0], "n": 400}, "road": {"dt": 0.001953125}, "level": 1}
    run(tmp_path, metadata=meta)
    changed = {"solver": {"band": [0.5, 40.0], "n": 400}, "road": {"dt": 0.001953125}, "level": 1.0}
    with pytest.raises(InputError, match=r"settings that differ: 'solver.band' \(store \[0.5, 80.0\], "
                                         r"given \[0.5, 40.0\]\)$"):
        run(tmp_path, metadata=changed, resume=True)
    # Key order and numpy types do not matter: the metadata is canonical before comparing.
    same = {"level": np.int64(1), "road": {"dt": 0.001953125}, "solver": {"n": 400, "band": (0.5, 80.0)}}
    assert run(tmp_path, metadata=same, resume=True).n_loaded == 23


def per_sample(block: SampleBlock) -> BlockResult:
    """Like ``evaluate`` without the raising block: every result is the sample's own."""
    z = np.array([g.standard_normal(4) for g in block.generators("parameters")])
    return BlockResult({"z": z[:, 0], "m": z.reshape(-1, 2, 2)})


def test_resume_with_another_block_size_reuses_the_stored_blocks(tmp_path):
    ref = run_monte_carlo(per_sample, n_samples=23, seed=99, executor=SerialExecutor())

    def again(**kw):
        return run_monte_carlo(per_sample, **(dict(n_samples=23, seed=99, executor=SerialExecutor(),
                                                   store=tmp_path / "s", resume=True) | kw))

    again(n_samples=12, block_size=4, resume=False)  # blocks 0-4, 4-8, 8-12
    res = again(block_size=5)  # then 12-17, 17-22, 22-23
    assert res.n_loaded == 12 and res.outputs.identical(ref.outputs)
    assert load_monte_carlo(tmp_path / "s").outputs.identical(ref.outputs)
    # A shorter resumed run takes the first samples of a longer stored block.
    short = again(n_samples=10, block_size=7)
    assert short.n_loaded == 10 and short.outputs.identical(ref.outputs.isel(sample=slice(0, 10)))
    with again(n_samples=10, block_size=7, keep_in_memory=False) as lazy:
        assert lazy.outputs.load().identical(ref.outputs.isel(sample=slice(0, 10)))
