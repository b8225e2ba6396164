"""Declared dimension names and units of Monte Carlo outputs, in the result and in the store.

An output may declare the names of its axes after ``sample`` (``dims``) and its units; the
undeclared ones keep ``<name>_dim_k``. The names are labels: a store written without them
(as every store before they existed) is read and resumed bit for bit, and a resumed run
whose stored blocks carry the fallback names gives its outputs the declared ones.
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from robustmbs.errors import InputError
from robustmbs.stochastic import BlockResult, SampleBlock, SerialExecutor, load_monte_carlo, run_monte_carlo

DIMS = {"G": ("design", "component"), "psd": ("design", "component", "frequency")}
UNITS = {"G": "m/s^2", "psd": "m^2/s^4/Hz"}


def evaluate(block: SampleBlock) -> BlockResult:
    z = np.array([g.standard_normal(2 * 3 + 2 * 3 * 5) for g in block.generators("parameters")])
    n = len(block)
    return BlockResult({"G": z[:, :6].reshape(n, 2, 3), "psd": z[:, 6:].reshape(n, 2, 3, 5), "t": z[:, 0]})


def run(tmp_path, **kw):
    args = dict(n_samples=12, seed=5, block_size=4, store=tmp_path / "store", executor=SerialExecutor(),
                metadata={"stage": "test"}) | kw
    return run_monte_carlo(evaluate, **args)


@pytest.mark.parametrize("keep", [True, False])
def test_declared_dims_and_units_in_the_result_the_files_and_a_load(tmp_path, keep):
    res = run(tmp_path, dims=DIMS, units=UNITS, keep_in_memory=keep)
    assert res.outputs["G"].dims == ("sample", "design", "component")
    assert res.outputs["psd"].dims == ("sample", "design", "component", "frequency")
    assert res.outputs["t"].dims == ("sample",)
    assert res.outputs["G"].attrs["units"] == "m/s^2" and "units" not in res.outputs["t"].attrs
    with xr.open_dataset(tmp_path / "store" / "block-0000000004-0000000008.nc", engine="scipy") as ds:
        assert ds["psd"].dims == ("sample", "design", "component", "frequency")
        assert ds["psd"].attrs["units"] == "m^2/s^4/Hz"
    res.close()
    plain = run(tmp_path / "plain", store=None).outputs["G"].values
    for k in (True, False):
        back = load_monte_carlo(tmp_path / "store", keep_in_memory=k)
        assert back.outputs["psd"].dims == ("sample", "design", "component", "frequency")
        assert back.outputs["G"].attrs["units"] == "m/s^2"
        assert back.outputs["G"].values.tobytes() == plain.tobytes()
        back.close()


def test_undeclared_outputs_keep_the_fallback_names(tmp_path):
    res = run(tmp_path, dims={"G": ("design", "component")})
    assert res.outputs["psd"].dims == ("sample", "psd_dim_0", "psd_dim_1", "psd_dim_2")
    assert res.outputs["G"].dims == ("sample", "design", "component")


@pytest.mark.parametrize("keep", [True, False])
def test_a_store_written_without_dims_resumes_bit_for_bit_with_the_declared_names(tmp_path, keep):
    # the first 8 samples stored as every store before declared dimensions (the fallback names)
    run(tmp_path, n_samples=8)
    with xr.open_dataset(tmp_path / "store" / "block-0000000000-0000000004.nc", engine="scipy") as ds:
        assert ds["G"].dims == ("sample", "G_dim_0", "G_dim_1")
    res = run(tmp_path, dims=DIMS, units=UNITS, resume=True, keep_in_memory=keep)
    assert res.n_loaded == 8
    assert res.outputs["G"].dims == ("sample", "design", "component")
    assert res.outputs["psd"].attrs["units"] == "m^2/s^4/Hz"
    fresh = run(tmp_path / "fresh")
    for name in ("G", "psd", "t"):
        assert res.outputs[name].values.tobytes() == fresh.outputs[name].values.tobytes(), name
    res.close()
    # the mixed store (old and new blocks) loads with the declared names of its new blocks
    back = load_monte_carlo(tmp_path / "store", keep_in_memory=keep)
    assert back.outputs["G"].dims == ("sample", "design", "component")
    back.close()


def test_bad_declarations_are_input_errors_naming_the_output(tmp_path):
    with pytest.raises(InputError, match=r"dims\['G'\].*distinct identifiers"):
        run(tmp_path / "a", dims={"G": ("design", "design")})
    with pytest.raises(InputError, match=r"dims\['G'\].*other than 'sample'"):
        run(tmp_path / "b", dims={"G": ("sample", "component")})
    with pytest.raises(InputError, match=r"dims\['G'\].*each of the output's 2 axes"):
        run(tmp_path / "c", dims={"G": ("design",)})
    with pytest.raises(InputError, match="'H', which is not an output"):
        run(tmp_path / "d", dims={"H": ("x",)})
    with pytest.raises(InputError, match="'component' has length 5 in output 'psd' and 3 in 'G'"):
        run(tmp_path / "e", dims={"G": ("design", "component"), "psd": ("design", "freq", "component")})
    with pytest.raises(InputError, match="`units` must be a dict"):
        run(tmp_path / "f", units={"G": 1.0})
    # a dimension named as an output: xarray made that output a coordinate, the block a damaged file
    for x, keep in (("g", True), ("h", False)):
        with pytest.raises(InputError, match=r"dims\['G'\]` names dimension 't', which is the name of an output"):
            run(tmp_path / x, dims={"G": ("t", "component")}, keep_in_memory=keep)
    with pytest.raises(InputError, match="dimension 't', which is the name of an output"):
        run_monte_carlo(evaluate, n_samples=4, seed=5, block_size=4, executor=SerialExecutor(),
                        dims={"G": ("t", "component")})
    # nothing was written by a refused declaration
    assert not any((tmp_path / x / "store").exists() and any((tmp_path / x / "store").iterdir()) for x in "acdegh")
