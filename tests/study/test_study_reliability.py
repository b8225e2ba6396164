"""The study's output folder and stores: nothing lost, nothing silently wrong (issue: reliability).

A user's files survive a run; a second run into a folder in use is refused naming the holder; an
output path that is a file is refused before anything runs; a damaged block is recomputed on
resume (reported, and the numbers equal an uninterrupted run); a stage whose every sample fails
ends with one clear error and its first reasons.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from robustmbs._files import OutputFolder
from robustmbs.errors import InputError
from robustmbs.study import build_case, run_study, validate_config

from .test_cases import quarter_case


def _case(**model_arguments):
    data = quarter_case()
    data["budget"] = {**data["budget"], "block_size": 2, "time_samples": 3}
    if model_arguments:
        data["model"] = {"factory": "quarter_car", "arguments": model_arguments}
    return build_case(validate_config(data))


def _numbers(s: dict) -> dict:
    return {k: v for k, v in s.items() if k not in ("timings_s", "store")}


def test_a_users_files_survive_and_a_second_run_is_refused(tmp_path):
    out = tmp_path / "out"
    (out / "samples").mkdir(parents=True)
    (out / "samples" / "my_notes.txt").write_text("mine", "utf-8")
    (out / "my_plot.png").write_bytes(b"png")
    s = run_study(_case(), out=out, report=False).summary
    assert (out / "samples" / "my_notes.txt").read_text("utf-8") == "mine"
    assert (out / "my_plot.png").read_bytes() == b"png"
    assert s["store"]["other_files_in_samples"] == ["my_notes.txt"]
    manifest = json.loads((out / ".robustmbs-manifest.json").read_text("utf-8"))["files"]
    assert {"summary.json", "study.nc", "table1.md", "table1.csv"} <= set(manifest)
    assert "my_plot.png" not in manifest
    # a second run again without --resume: its stores are rebuilt, the user's files stay
    run_study(_case(), out=out, report=False)
    assert (out / "samples" / "my_notes.txt").is_file() and (out / "my_plot.png").is_file()
    # a run holding the folder: another one is refused, naming the holder, and writes nothing
    with OutputFolder(out, run_id="the-first-run"):
        before = (out / "summary.json").read_bytes()
        with pytest.raises(InputError, match=r"in use.*the-first-run|the-first-run.*in use"):
            run_study(_case(), out=out, report=False)
        assert (out / "summary.json").read_bytes() == before


def test_an_output_path_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "results"
    f.write_text("not a folder", "utf-8")
    with pytest.raises(InputError, match=r"`out` must be a folder, got the file"):
        run_study(_case(), out=f, report=False)
    assert f.read_text("utf-8") == "not a folder"


def test_a_damaged_block_is_recomputed_on_resume(tmp_path):
    out = tmp_path / "out"
    first = run_study(_case(), out=out, report=False).summary
    blocks = sorted((out / "samples" / "time_domain").glob("block-*.nc"))
    assert len(blocks) >= 2
    raw = bytearray(blocks[0].read_bytes())
    raw[len(raw) // 2] ^= 0xFF  # one flipped byte in the middle of the block
    blocks[0].write_bytes(bytes(raw))
    blocks[1].write_bytes(blocks[1].read_bytes()[: 100])  # a truncated one
    again = run_study(_case(), out=out, resume=True, report=False).summary
    assert len(again["store"]["recomputed_blocks"]) == 2
    assert _numbers(again) == _numbers(first)


def test_every_sample_failing_is_one_clear_error(tmp_path):
    # no suspension spring: the sprung mass has no static equilibrium, in every sample
    with pytest.raises(InputError, match=r"all \d+ samples of the linearisation at level 1 failed; the first reasons"):
        run_study(_case(suspension_stiffness=0.0), out=tmp_path / "out", report=False)
    assert np.all([p.name != "summary.json" for p in (tmp_path / "out").iterdir()])


def test_a_killed_writes_temporary_is_removed_by_the_next_run(tmp_path):
    import os

    out = tmp_path / "out"
    out.mkdir()
    dead = out / ".summary.json.999999999.0123456789ab.tmp.json"  # no such process
    live = out / f".table1.md.{os.getpid()}.0123456789ab.tmp.md"  # this process: not stale
    dead.write_text("{", "utf-8")
    live.write_text("x", "utf-8")
    with OutputFolder(out):
        pass
    assert not dead.exists() and live.exists()


def test_no_room_for_study_nc_is_one_clear_error_before_writing(tmp_path, monkeypatch):
    import resource

    out = tmp_path / "out"
    run_study(_case(), out=out, report=False)
    before = (out / "study.nc").read_bytes()
    monkeypatch.setattr(resource, "getrlimit", lambda what: (1000, resource.RLIM_INFINITY))
    with pytest.raises(InputError, match=r"could not write .*study\.nc.*needs about \d+ bytes.*file-size limit 1000"):
        run_study(_case(), out=out, resume=True, report=False)
    assert (out / "study.nc").read_bytes() == before
