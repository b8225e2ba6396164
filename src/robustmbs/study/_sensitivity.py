"""Global sensitivity of a case: which uncertain inputs drive the variance of each performance
component and of the robust cost's integrand, at a design, by the frequency path.

First-order and total Sobol indices (:func:`robustmbs.stochastic.sobol_indices`: Saltelli 2010,
Jansen 1999, delta-method intervals) of groups of the case's germs, from a pick-freeze design
(:func:`robustmbs.stochastic.pick_freeze_germs`) whose ``A`` rows are the study's own samples.
Default groups: one per law of ``[uncertainty]`` (each random body, each random stiffness or
damping of an element component, each joint axis and point) and one per random design
variable. The road's randomness does not enter the frequency path (its G is the expectation of
the response's power), so it is no group here: in the time path it adds the periodogram's
sampling noise, which ``time_vs_frequency`` of the summary measures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from robustmbs.errors import InputError
from robustmbs.stochastic import SobolIndices, germ_groups, pick_freeze_germs, sobol_indices
from robustmbs.study._case import Case, as_case, parameter_space, parameters_from_germs
from robustmbs.study._case_frequency import CaseBank, CaseProblem, linear_arrays

__all__ = ["Sensitivity", "sensitivity"]

#: Rows linearised at once (bounds the bank's memory: about 40 kB a vehicle sample).
_CHUNK = 256


@dataclass(frozen=True, eq=False)
class Sensitivity:
    """Sobol indices of a case at one design.

    Attributes
    ----------
    d : ndarray, shape (n_d,)
        The design.
    n : int
        Rows N of the pick-freeze design (``N (2 + n_groups)`` model evaluations).
    groups : dict of str to list of str
        Each group's germ names (the parameter space's inputs).
    components : SobolIndices
        Indices of each performance component (trailing axis: the components, in the case's
        order).
    cost : SobolIndices
        Indices of the robust cost's integrand ``Y = sum_k w_k (G_k - g*_k)^2`` (D = E Y).
    n_failed : int
        Rows left out because a sample failed in one of the design's matrices.
    """

    d: np.ndarray
    n: int
    groups: dict[str, list[str]]
    components: SobolIndices
    cost: SobolIndices
    n_failed: int

    def as_dict(self, names: tuple[str, ...]) -> dict[str, Any]:
        """JSON-able: ``{"design", "n", "groups", "indices": {component or "D": {group: ...}}}``."""
        first, total = self.components.as_dict(), self.cost.as_dict()
        out: dict[str, Any] = {}
        for k, name in enumerate(names):
            out[name] = {g: {key: (v[k] if key in ("first", "total") else [v[0][k], v[1][k]])
                             for key, v in entry.items()} for g, entry in first.items()}
        out["D"] = total
        return {"design": np.asarray(self.d).tolist(), "n": self.n, "groups": self.groups, "indices": out,
                "n_failed": self.n_failed,
                "method": "Saltelli (2010) first-order (centred outputs) and Jansen (1999) total indices, "
                          "delta-method 95 % intervals, frequency path"}


def _groups(case: Case, level: float) -> tuple[dict[str, np.ndarray], dict[str, list[str]], int]:
    space = parameter_space(case, level)
    cols = germ_groups(space)
    names = {g: [g] for g in cols}
    return cols, names, space.n_germs


def sensitivity(config: Any, d: Any = None, *, n: int = 64, speed: float | None = None, level: float | None = None,
                threads: int = 1) -> Sensitivity:
    """Sobol indices of every performance component and of the robust cost at design ``d``.

    Parameters
    ----------
    config : StudyConfig or Case
    d : array_like, shape (n_d,), optional
        The design (default d_init).
    n : int
        Rows N of the pick-freeze design, >= 8: ``N (2 + n_groups)`` linearisations.
    speed : float, optional
        [m/s] of an ISO road (default: calibrated or given, as the case says).
    level : float, optional
        Uncertainty level (default the case's).
    threads : int
        Threads of the frequency path (the numbers do not depend on it).

    Returns
    -------
    Sensitivity
    """
    from robustmbs.study._api import _design, _speed

    case = as_case(config)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 8:
        raise InputError(f"`n` must be an integer >= 8 (rows of the pick-freeze design), got {n!r}")
    d = _design(case, d)
    v = _speed(case, speed)
    lv = float(case.config.uncertainty.level if level is None else level)
    cols, names, n_germs = _groups(case, lv)
    if not cols:
        raise InputError("the case has no uncertain input (every dispersion is 0 at this level): nothing to "
                         "apportion the variance to")
    design = pick_freeze_germs(int(n), cols, n_germs=n_germs, seed=case.config.seed)
    rows = np.concatenate([design.A, design.B, *design.AB], axis=0)
    G = np.full((rows.shape[0], case.n_g), np.nan)
    for lo in range(0, rows.shape[0], _CHUNK):
        sl = slice(lo, min(rows.shape[0], lo + _CHUNK))
        params, mult = parameters_from_germs(case, rows[sl], lv)
        try:
            arrays = linear_arrays(case, params, mult, d, slopes=False)
        except Exception as err:  # any failure of a chunk is reported as an InputError, not raised raw
            raise InputError(f"the sensitivity's linearisation failed for rows {sl.start}..{sl.stop - 1}: "
                             f"{type(err).__name__}: {err}") from None
        if case.affine:  # the affine route's bank: slopes of zero length are never used at d itself
            arrays = {**arrays, **{f"{x}_{k}": np.zeros_like(arrays[x]) for k in range(case.n_d)
                                   for x in ("C", "Dv")}}
        # the rows' germs go with the bank: the general route re-linearises from them (without
        # them it would redraw the study's own Monte Carlo samples, not the pick-freeze rows)
        bank = CaseBank(arrays, np.ones(sl.stop - sl.start, bool), tuple(d), germs=rows[sl])
        prob = CaseProblem(case, speed=v, bank=lambda level, b=bank: b, n_samples=bank.n_samples, threads=threads)
        G[sl] = prob.performance_batch(d[None], lv)[0][0]
    N, ng = int(n), len(design.names)
    blocks = G.reshape(2 + ng, N, case.n_g)
    good = np.all(np.isfinite(blocks), axis=(0, 2))
    if good.sum() < 8:
        raise InputError(f"only {int(good.sum())} of the {N} rows of the sensitivity design are valid at every "
                         "matrix: the case fails too often at this design")
    b = blocks[:, good]
    Y = np.sum((b * case.scale - case.target) ** 2, axis=-1)
    comp = sobol_indices(b[0], b[1], b[2:], names=design.names)
    cost = sobol_indices(Y[0], Y[1], Y[2:], names=design.names)
    return Sensitivity(d=d, n=int(good.sum()), groups=names, components=comp, cost=cost,
                       n_failed=int(N - good.sum()))
