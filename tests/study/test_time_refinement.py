"""Step refinement of the time path where the case allows it (``solver.refine``, issue 12).

The unstable-integration case of the issue on the quarter car: a tyre of 2e7 N/m puts the wheel
hop (about 118 Hz, lambda dt = 1.45 at 1/512 s) beyond what RK4 integrates accurately at the
default step. Without refinement every time-domain sample is failed with that reason (the study
stops with one error); with ``refine = 3`` each is run again at 1/1024 s on the same excitation
record, counted in the summary, and agrees with the frequency path as a sound sample does.
"""

from __future__ import annotations

import numpy as np
import pytest

from robustmbs.errors import InputError
from robustmbs.study import build_case, run_study, validate_config
from robustmbs.study._case_time import time_run

from .test_cases import quarter_case


def _stiff_tyre_case(refine: int, **budget):
    data = quarter_case()
    data["model"] = {"factory": "quarter_car", "arguments": {"tyre_stiffness": 2e7}}
    data["budget"] = {**data["budget"], "time_samples": 4, **budget}
    data["solver"] = {**data["solver"], "refine": refine}
    return build_case(validate_config(data))


def test_without_refinement_the_stiff_tyre_fails_every_time_sample(tmp_path):
    with pytest.raises(InputError, match=r"all 4 samples of the time-domain verification failed.*"
                                         r"dt = 0.00195312 s is too coarse for 'rk4"):
        run_study(_stiff_tyre_case(0), out=tmp_path / "out", report=False)


def test_refinement_halves_the_step_and_agrees_with_the_frequency_path(tmp_path):
    s = run_study(_stiff_tyre_case(3), out=tmp_path / "out", report=False).summary
    ref = s["budget"]["time_refinement"]
    # one halving suffices (the guard's advice: dt <= 0.00118 s), for every sample
    assert ref["refine"] == 3 and ref["n_refined"] == 4 and ref["n_failed"] == 0
    assert ref["refined_steps_s"] == {f"{1 / 1024:.6g}": 4}
    agree = s["time_vs_frequency"]
    assert agree["samples"] == 4
    mean_rel = np.asarray(agree["mean_relative_difference"])  # (design [init, opt], component)
    max_rel = np.asarray(agree["max_abs_relative_difference"])
    # as with the default tyre at this budget (8 s records: mean differences of 1-5 %, single
    # samples up to 20 % at d_init from the periodogram's own noise); without the refinement
    # these samples are failed, not numbers
    assert np.all(np.abs(mean_rel) < 0.06), mean_rel
    assert np.all(max_rel[0] < 0.25) and np.all(max_rel < 0.5), max_rel

def test_a_refined_sample_is_the_same_record_at_the_finer_step():
    # the sample's message names the step; the excitation record (and so the output grid) is
    # the one at time.dt, whatever step integrated it
    case = _stiff_tyre_case(2, time_duration=4.0)
    run = time_run(case, [tuple(case.d_init)], 20.0, 1.0, [5])
    assert run["status"].tolist() == [0]
    assert run["dt"].tolist() == [1 / 1024]
    assert run["message"][0].startswith("refined: integrated at dt = 0.000976562 s (the step halved 1 times")
    assert "too coarse" in run["message"][0]
    assert run["t"].size == run["inputs"].shape[-1] == round(4.0 * 512) + 1
    assert np.all(np.isfinite(run["G"])) and np.all(run["G"] > 0)
    sound = time_run(_stiff_tyre_case(0, time_duration=4.0), [tuple(case.d_init)], 20.0, 1.0, [5])
    assert sound["status"].tolist() == [1] and sound["dt"].tolist() == [1 / 512]
    np.testing.assert_array_equal(sound["inputs"], run["inputs"])
