"""Stochastic solvers: three interchangeable ways to get response PSDs of a batch.

- ``"nonlinear"``: the equations of motion (Eq. 1) integrated in time, then the
  periodogram (:func:`psd_nonlinear_time`; the paper's way, the reference);
- ``"linear"``: the model linearised about its static equilibrium, integrated exactly for
  piecewise-linear inputs (:func:`simulate_linear`, :func:`psd_linear_time`; fast);
- ``"frequency"``: the linearised model's transfer functions (:func:`frequency_response`),
  ``S_y = conj(H) S_in H^T`` with no time integration (:func:`psd_frequency_domain`).

:func:`transfer_functions` is the array-level engine of :func:`frequency_response` (for
callers holding the matrices, such as a bank of samples at many designs);
:func:`transfer_functions_rank_update` evaluates a whole family ``C + a dC`` of low-rank
damping changes from one modal form per sample (the study's cost map).
:func:`weighted_output_power` returns the weighted power of each output (the square of
G in Eq. 7) straight from the modal form, never the PSD arrays, and
:class:`OutputPowerFamily` does the same for a family ``C + a dC`` at any number of scales
(the study's map and optimisation); :func:`delayed_inputs_mixing` is their input mixing for
rear wheels that see the front tracks delayed. :func:`response_psd` dispatches by name; all
PSD paths return a :class:`ResponsePSD`. The inputs of a batch are an :class:`Excitation`
(time histories and cross-spectral matrix).
"""

from robustmbs.solvers._dispatch import METHODS, Excitation, psd_nonlinear_time, response_psd
from robustmbs.solvers._frequency import (
    delayed_inputs_psd_matrix,
    frequency_response,
    psd_frequency_domain,
    transfer_functions,
    transfer_functions_rank_update,
)
from robustmbs.solvers._linear_time import discretize_foh, psd_linear_time, simulate_linear
from robustmbs.solvers._power import (
    OutputPower,
    OutputPowerFamily,
    delayed_inputs_mixing,
    weighted_output_power,
)
from robustmbs.solvers._result import STATUS_DIVERGED, STATUS_OK, STATUS_UNSTABLE, ResponsePSD

__all__ = [
    "METHODS",
    "STATUS_DIVERGED",
    "STATUS_OK",
    "STATUS_UNSTABLE",
    "Excitation",
    "OutputPower",
    "OutputPowerFamily",
    "ResponsePSD",
    "delayed_inputs_mixing",
    "delayed_inputs_psd_matrix",
    "discretize_foh",
    "frequency_response",
    "psd_frequency_domain",
    "psd_linear_time",
    "psd_nonlinear_time",
    "response_psd",
    "simulate_linear",
    "transfer_functions",
    "transfer_functions_rank_update",
    "weighted_output_power",
]
