"""robustmbs.design: least-squares robust design (the paper's Eqs. 5-6).

The cost ``D(d) = E{||G_d - g*||^2} = E{||G_d - E G_d||^2} + ||g* - E G_d||^2`` estimated by
Monte Carlo with common random numbers (:func:`robust_cost`, :func:`paired_difference`), the
admissible box (:class:`Box`), the cost map on a grid (:func:`cost_map`), the optimum
(:func:`optimize`) and its robustness to the level of uncertainty (:func:`robustness`). The
layer is generic: it receives callables returning Monte Carlo samples and knows nothing of
vehicles.

The performance contract
------------------------
``performance(d, level) -> G`` or ``-> (G, ok)``
    Called positionally. ``d`` : ndarray, shape (n_d,), one design (a fresh copy).
    ``level`` : float >= 0, the factor that scales the uncertainty (1 is the nominal
    probabilistic model, 0 the deterministic one). ``G`` : array, shape (N, n_g), the N
    Monte Carlo samples of the performance vector G_d, drawn with the same sample seeds at
    every ``d`` and ``level`` (common random numbers: row ``i`` always comes from sample
    ``i``, e.g. through :func:`robustmbs.stochastic._seeds.sample_generator`). A failed
    sample is a row with a non-finite entry, or a row where the optional boolean mask ``ok``
    (shape (N,)) is false: it is left out of every statistic and counted in ``n_failed``,
    never averaged in. A design where every sample fails has a NaN cost (``+inf`` to an
    optimiser).

``performance_batch(ds, level) -> G`` or ``-> (G, ok)`` (optional, for speed)
    ``ds`` : ndarray, shape (n_designs, n_d); ``G`` : shape (n_designs, N, n_g); ``ok`` :
    shape (n_designs, N). Row ``k`` must equal ``performance(ds[k], level)``. When given it
    is used wherever several designs are needed at once (a cost map, the neighbours of an
    optimum), for a solver that evaluates many designs together.

N and n_g must be the same at every design and level; ``target`` must have length n_g.
"""

from robustmbs._progress import NullProgress, Progress
from robustmbs.design._box import Box
from robustmbs.design._cost import (
    CostDifference,
    CostEstimate,
    Estimate,
    paired_difference,
    robust_cost,
)
from robustmbs.design._map import CostMap, cost_map
from robustmbs.design._multifidelity import MultiFidelityCost, multifidelity_cost
from robustmbs.design._optimize import METHODS, DesignResult, NeighbourComparison, optimize
from robustmbs.design._robustness import RobustnessResult, robustness

__all__ = [
    "METHODS",
    "Box",
    "CostDifference",
    "CostEstimate",
    "CostMap",
    "DesignResult",
    "Estimate",
    "MultiFidelityCost",
    "NeighbourComparison",
    "NullProgress",
    "Progress",
    "RobustnessResult",
    "cost_map",
    "multifidelity_cost",
    "optimize",
    "paired_difference",
    "robust_cost",
    "robustness",
]
