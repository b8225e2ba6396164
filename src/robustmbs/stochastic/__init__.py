"""robustmbs.stochastic: the probabilistic model and the Monte Carlo solver.

Random inputs by mean and dispersion (Gamma and other scalar laws, the maximum-entropy random
rigid body, SG+ random matrices, random joint directions and points), samplers (Monte Carlo,
Latin hypercube, scrambled Sobol) and the parameter space; stationary Gaussian processes and
the ISO 8608 road; per-sample generators; the Monte Carlo driver with its executors, store and
estimators.
"""

from robustmbs.stochastic._estimators import (
    ConvergenceCurve,
    Estimate,
    convergence_curve,
    covariance_estimate,
    mean_estimate,
    pdf_estimate,
    precision_reached,
    quantile_estimate,
    relative_half_width,
    variance_estimate,
)
from robustmbs.stochastic._executors import (
    DaskExecutor,
    Executor,
    ProcessExecutor,
    SerialExecutor,
    make_executor,
)
from robustmbs.stochastic._iso8608_constants import (
    ISO8608_BAND,
    ISO8608_CLASSES,
    ISO8608_N0,
    ISO8608_WAVINESS,
    RoadClassBounds,
)
from robustmbs.stochastic._joint_geometry import (
    MAX_DIRECTION_DISPERSION,
    RandomDirection,
    RandomPoint,
)
from robustmbs.stochastic._matrices import (
    RandomPositiveDefiniteMatrix,
    estimate_dispersion,
    max_dispersion,
    sg_plus,
    sg_plus_transform,
)
from robustmbs.stochastic._montecarlo import (
    BlockResult,
    MemoryEstimate,
    MonteCarloResult,
    NullProgress,
    Progress,
    SampleBlock,
    SampleStatus,
    StoppingRule,
    check_memory,
    estimate_memory,
    load_monte_carlo,
    run_monte_carlo,
)
from robustmbs.stochastic._multifidelity import (
    MultiFidelityEstimate,
    multifidelity_mean,
    multifidelity_variance,
)
from robustmbs.stochastic._parameters import DesignParameter, ParameterSpace
from robustmbs.stochastic._process import synthesis_frequencies, synthesize
from robustmbs.stochastic._replicates import replicate_mean, replicate_variance
from robustmbs.stochastic._rigid_body import (
    InertiaProperties,
    RandomRigidBody,
    is_realisable,
)
from robustmbs.stochastic._road import IsoRoad, RoadTracks, road_tracks, wheel_psd_matrix
from robustmbs.stochastic._samplers import (
    SAMPLER_NAMES,
    LatinHypercubeSampler,
    MonteCarloSampler,
    ReplicatedSampler,
    Sampler,
    SobolSampler,
    make_sampler,
)
from robustmbs.stochastic._seeds import (
    STREAMS,
    sample_generator,
    sample_generators,
    sample_seed_sequence,
)
from robustmbs.stochastic._sensitivity import (
    PickFreezeDesign,
    SobolIndices,
    germ_groups,
    pick_freeze_germs,
    sobol_indices,
)
from robustmbs.stochastic._variables import (
    Deterministic,
    Gamma,
    LogNormal,
    RandomInput,
    TruncatedNormal,
    Uniform,
)

__all__ = [
    "ISO8608_BAND",
    "ISO8608_CLASSES",
    "ISO8608_N0",
    "ISO8608_WAVINESS",
    "MAX_DIRECTION_DISPERSION",
    "SAMPLER_NAMES",
    "STREAMS",
    "BlockResult",
    "ConvergenceCurve",
    "DaskExecutor",
    "DesignParameter",
    "Deterministic",
    "Estimate",
    "Executor",
    "Gamma",
    "InertiaProperties",
    "IsoRoad",
    "LatinHypercubeSampler",
    "LogNormal",
    "MemoryEstimate",
    "MonteCarloResult",
    "MonteCarloSampler",
    "MultiFidelityEstimate",
    "NullProgress",
    "ParameterSpace",
    "PickFreezeDesign",
    "ProcessExecutor",
    "Progress",
    "RandomDirection",
    "RandomInput",
    "RandomPoint",
    "RandomPositiveDefiniteMatrix",
    "RandomRigidBody",
    "ReplicatedSampler",
    "RoadClassBounds",
    "RoadTracks",
    "SampleBlock",
    "SampleStatus",
    "Sampler",
    "SerialExecutor",
    "SobolIndices",
    "SobolSampler",
    "StoppingRule",
    "TruncatedNormal",
    "Uniform",
    "check_memory",
    "convergence_curve",
    "covariance_estimate",
    "estimate_dispersion",
    "estimate_memory",
    "germ_groups",
    "is_realisable",
    "load_monte_carlo",
    "make_executor",
    "make_sampler",
    "max_dispersion",
    "mean_estimate",
    "multifidelity_mean",
    "multifidelity_variance",
    "pdf_estimate",
    "pick_freeze_germs",
    "precision_reached",
    "quantile_estimate",
    "relative_half_width",
    "replicate_mean",
    "replicate_variance",
    "road_tracks",
    "run_monte_carlo",
    "sample_generator",
    "sample_generators",
    "sample_seed_sequence",
    "sg_plus",
    "sg_plus_transform",
    "sobol_indices",
    "synthesis_frequencies",
    "synthesize",
    "variance_estimate",
    "wheel_psd_matrix",
]
