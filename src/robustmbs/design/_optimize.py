"""The robust optimum d_opt = argmin over the box of the estimated cost (the paper's Eq. 5)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, final

import numpy as np
from scipy import optimize as sopt

from robustmbs._progress import Progress, as_progress
from robustmbs._typing import ArrayLike, FloatArray
from robustmbs._validation import check_in_range, check_positive
from robustmbs.design._box import Box
from robustmbs.design._cost import CostDifference, CostEstimate, paired_difference
from robustmbs.design._evaluate import Evaluator, PerformanceBatchFn, PerformanceFn
from robustmbs.design._map import CostMap
from robustmbs.errors import InputError

__all__ = ["METHODS", "DesignResult", "NeighbourComparison", "optimize"]

#: The optimisers offered: three scipy.optimize.minimize methods (all accept bounds) and
#: "nested", the profile search of :func:`optimize` (Notes) for problems that evaluate
#: designs sharing one component cheaply.
METHODS: tuple[str, ...] = ("Nelder-Mead", "Powell", "L-BFGS-B", "nested")

#: Inner searches of "nested" stop after this many designs unless ``options`` says otherwise.
_INNER_MAXITER = 50

# Edge of Nelder-Mead's first simplex, as a fraction of each box width: large enough that the
# first moves see the cost's shape rather than its rounding, small enough to stay local.
_SIMPLEX_STEP = 0.1


@final
@dataclass(frozen=True, eq=False)
class NeighbourComparison:
    """The optimum against one neighbour ``d_opt +/- step * width`` along one component.

    Attributes
    ----------
    component : int
        The component moved.
    sign : int
        +1 or -1, the direction.
    point : ndarray, shape (n_d,)
        The neighbouring design.
    cost : CostEstimate
        The cost there.
    difference : CostDifference
        ``D(neighbour) - D(d_opt)``, paired over the common random numbers.
    """

    component: int
    sign: int
    point: FloatArray
    cost: CostEstimate = field(repr=False)
    difference: CostDifference


@final
@dataclass(frozen=True, eq=False)
class DesignResult:
    """The robust optimum found, with the optimiser's diagnostics.

    Attributes
    ----------
    d_opt : ndarray, shape (n_d,)
        The design of smallest estimated cost among all designs the optimiser evaluated.
    cost : CostEstimate
        The cost at ``d_opt``: ``D``, its interval, the mean and variance of ``G``.
    success : bool
        Whether scipy's optimiser reported convergence.
    status : int
        scipy's status code.
    message : str
        scipy's message.
    method : str
        The optimiser used.
    nfev : int
        Number of designs evaluated by the optimiser (each is a Monte Carlo run of N
        samples; a design met twice is counted once).
    nfev_neighbours : int
        Further designs evaluated for the neighbour comparisons (those the optimiser had not
        met already).
    nit : int
        Iterations of the optimiser (0 where scipy does not report it).
    x0 : ndarray, shape (n_d,)
        The starting design.
    path : ndarray, shape (nfev, n_d)
        The designs evaluated, in order.
    path_cost : ndarray, shape (nfev,)
        The estimated cost at each.
    neighbours : tuple of NeighbourComparison
        The comparisons with the neighbours inside the box (a neighbour past a bound, for
        an optimum on the boundary, is left out).
    distinguishable : bool
        Whether ``D(d_opt)`` differs from ``D`` at every neighbour by more than the paired
        confidence interval of the difference: the Monte Carlo resolves the optimum to within
        ``neighbour_step`` of the box. False if there are no neighbours.
    is_local_minimum : bool
        Whether every neighbour is significantly worse (each difference's interval lies
        above 0).
    neighbour_step : float
        The neighbours' offset, a fraction of each box width.
    box : Box
        The admissible box.
    target : ndarray, shape (n_g,)
    level : float
        The uncertainty level.
    """

    d_opt: FloatArray
    cost: CostEstimate
    success: bool
    status: int
    message: str
    method: str
    nfev: int
    nfev_neighbours: int
    nit: int
    x0: FloatArray
    path: FloatArray = field(repr=False)
    path_cost: FloatArray = field(repr=False)
    neighbours: tuple[NeighbourComparison, ...] = field(repr=False)
    distinguishable: bool
    is_local_minimum: bool
    neighbour_step: float
    box: Box = field(repr=False)
    target: FloatArray = field(repr=False)
    level: float


def _check_method(method: Any) -> str:
    for m in METHODS:
        if isinstance(method, str) and method.lower() == m.lower():
            return m
    raise InputError(f"`method` must be one of {list(METHODS)}, got {method!r}")


def _check_maxfev(maxfev: Any, name: str = "maxfev") -> int:
    if isinstance(maxfev, bool) or not isinstance(maxfev, (int, np.integer)) or maxfev < 1:
        raise InputError(f"`{name}` must be a positive integer, got {maxfev!r}")
    return int(maxfev)


def _start_point(box: Box, x0: Any, cost_map: CostMap | None) -> FloatArray:
    if x0 is not None:
        return box.check_inside("x0", x0)
    if cost_map is not None:
        if not isinstance(cost_map, CostMap):
            raise InputError(
                f"`cost_map` must be a CostMap (from cost_map()), got {type(cost_map).__name__}"
            )
        if cost_map.best_point is not None:
            return box.check_inside("cost_map.best_point", cost_map.best_point)
    return box.centre


def _initial_simplex(u0: FloatArray) -> FloatArray:
    n = u0.size
    sim = np.tile(u0, (n + 1, 1))
    for i in range(n):
        # Step into the box so that no vertex starts clipped onto another.
        step = _SIMPLEX_STEP if u0[i] + _SIMPLEX_STEP <= 1.0 else -_SIMPLEX_STEP
        sim[i + 1, i] += step
    return sim


def _scipy_options(
    method: str, n_d: int, xtol: float, ftol: float, maxfev: int, options: Mapping[str, Any] | None
) -> dict[str, Any]:
    if method == "nested":
        opts: dict[str, Any] = {"xatol": xtol, "maxiter": maxfev, "inner_maxiter": _INNER_MAXITER,
                                "outer": n_d - 1}
    elif method == "Nelder-Mead":
        opts = {"xatol": xtol, "fatol": ftol, "maxfev": maxfev}
    elif method == "Powell":
        opts = {"xtol": xtol, "ftol": ftol, "maxfev": maxfev}
    else:
        # Forward differences in the unit box: the CRN estimate is smooth, but a step far
        # below the performance solver's own accuracy would difference its rounding.
        opts = {"ftol": ftol, "gtol": 1e-8, "maxfun": maxfev, "eps": 1e-6}
    if options is not None:
        if not isinstance(options, Mapping):
            raise InputError(f"`options` must be a mapping of scipy options, got {options!r}")
        opts.update(options)
    return opts


def optimize(
    performance: PerformanceFn,
    box: Box,
    *,
    target: ArrayLike,
    x0: ArrayLike | None = None,
    cost_map: CostMap | None = None,
    method: str = "Nelder-Mead",
    level: float = 1.0,
    performance_batch: PerformanceBatchFn | None = None,
    xtol: float = 1e-4,
    ftol: float = 1e-8,
    maxfev: int = 200,
    options: Mapping[str, Any] | None = None,
    neighbour_step: float = 0.05,
    confidence: float = 0.95,
    progress: Progress | None = None,
) -> DesignResult:
    """Find the robust design ``d_opt = argmin_{d in box} D(d)`` and say how well it is resolved.

    Parameters
    ----------
    performance : callable
        ``performance(d, level) -> G (N, n_g)`` or ``(G, ok)``, with common random numbers
        (the contract is in :mod:`robustmbs.design`).
    box : Box
        The admissible set ``C_d``.
    target : array_like, shape (n_g,)
        The target ``g*``.
    x0 : array_like, shape (n_d,), optional
        Starting design, inside the box. Default: the best point of ``cost_map`` if given,
        else the box centre.
    cost_map : CostMap, optional
        A map computed beforehand (often a coarse one); its best point starts the search.
    method : {"Nelder-Mead", "Powell", "L-BFGS-B", "nested"}, default "Nelder-Mead"
        The scipy.optimize.minimize method, run with the box as bounds. The derivative-free
        bounded Nelder-Mead is the default; L-BFGS-B uses forward differences and needs a
        finite cost everywhere in the box (no design where every sample fails). "nested"
        (two components only) minimises the profile ``min_{d_i} D(d)`` over the outer
        component by bounded Brent searches, one inner Brent search per outer value (Notes):
        for a solver whose designs sharing the outer component are cheap (the ride-comfort
        problem: one eigendecomposition per sample and seat damping, the suspension damping
        by low-rank updates).
    level : float, default 1.0
        The uncertainty level passed to ``performance``.
    performance_batch : callable, optional
        Batched variant, used to evaluate the neighbours of the optimum in one call.
    xtol : float, default 1e-4
        Tolerance on the design, as a fraction of each box width (Nelder-Mead's ``xatol``,
        Powell's ``xtol``).
    ftol : float, default 1e-8
        Tolerance on the cost relative to ``D(x0)`` (Nelder-Mead's ``fatol``, Powell's and
        L-BFGS-B's ``ftol``).
    maxfev : int, default 200
        Budget of designs the optimiser may evaluate ("nested": of outer values, each with
        an inner search of at most ``options["inner_maxiter"]`` (50) designs).
    options : mapping, optional
        Further scipy options; they override the ones above. "nested" takes ``xatol``,
        ``maxiter``, ``inner_maxiter`` and ``outer`` (the index of the outer component,
        default the last).
    neighbour_step : float, default 0.05
        Offset of the neighbours compared with the optimum, a fraction of each box width.
    confidence : float, default 0.95
        Level of the intervals.
    progress : Progress, optional
        Told ``start(maxfev + 2 n_d)`` (an upper bound), ``advance(1)`` per design evaluated,
        ``finish()``.

    Returns
    -------
    DesignResult

    Notes
    -----
    The optimiser works on ``u = (d - lower) / width`` in the unit box and minimises
    ``D(d(u)) / D(x0)`` (by ``D(x0)`` only when it is finite and positive), so that ``xtol``
    and ``ftol`` mean the same whatever the units. With common random numbers the estimated
    ``D_N(d)`` is one deterministic, smooth function of ``d``; the optimiser finds its
    minimiser, which differs from the true one by Monte Carlo error of order
    ``1/sqrt(N)``: no tolerance tighter than that buys accuracy on the true optimum. A design
    where every sample fails has cost ``+inf`` for the optimiser.

    Whether the optimum is resolved is judged by paired differences: for each neighbour
    ``d_opt +/- neighbour_step * width_i e_i`` inside the box, the interval of ``D(nb) -
    D(d_opt)`` from the per-sample differences (:func:`paired_difference`). Requiring every
    interval to exclude 0 is an intersection-union test, so its level needs no correction
    for the number of neighbours.

    "nested" writes ``min_d D(d) = min_{d_o} p(d_o)`` with the profile
    ``p(d_o) = min_{d_i} D(d_o, d_i)``, exact for any function. Both minimisations are
    bounded Brent searches (``scipy.optimize.minimize_scalar``, golden section with
    parabolic steps, to ``xatol`` in the unit box). With a ``cost_map`` the outer search
    runs over the map's cells next to its best point (one grid step either side) and each
    inner search over two steps either side (the inner minimiser moves with the outer
    value); without one, over the whole box. A search that ends next to its window's edge
    (not the box's) moves the window there, doubled, and searches again, so that a minimum
    outside the first window is followed; like every local search it finds the minimum that
    the map's best point leads to.

    Examples
    --------
    >>> xi = np.random.default_rng(2).standard_normal((400, 2))
    >>> def perf(d, level=1.0):
    ...     return d + level * 0.5 * d * xi
    >>> res = optimize(perf, Box([0.0, 0.0], [3.0, 3.0]), target=[1.0, 2.0])
    >>> res.success, np.round(res.d_opt, 1).tolist()
    (True, [0.8, 1.6])
    """
    if not isinstance(box, Box):
        raise InputError(f"`box` must be a robustmbs.design.Box, got {type(box).__name__}")
    method = _check_method(method)
    maxfev = _check_maxfev(maxfev)
    xtol = check_positive("xtol", xtol)
    ftol = check_positive("ftol", ftol)
    neighbour_step = check_in_range("neighbour_step", neighbour_step, 0.0, 0.5, closed="right")
    start = _start_point(box, x0, cost_map)
    prog = as_progress(progress)
    ev = Evaluator(
        performance,
        box,
        target=target,
        level=level,
        performance_batch=performance_batch,
        confidence=confidence,
        progress=prog,
    )
    opts = _scipy_options(method, box.n_d, xtol, ftol, maxfev, options)
    prog.start(maxfev + 2 * box.n_d)
    try:
        first = ev.cost(start)
        scale = first.value if np.isfinite(first.value) and first.value > 0 else 1.0

        def objective(u: FloatArray) -> float:
            v = ev.cost(box.from_unit(u)).value
            return float(v / scale) if np.isfinite(v) else float("inf")

        u0 = box.to_unit(start)
        if method == "nested":
            res = _nested(objective, box, u0, cost_map, opts)
        else:
            if method == "Nelder-Mead" and "initial_simplex" not in opts:
                opts["initial_simplex"] = _initial_simplex(u0)
            res = sopt.minimize(
                objective, u0, method=method, bounds=[(0.0, 1.0)] * box.n_d, options=opts
            )
        path, path_cost = ev.path_arrays()
        # The best design evaluated, not only scipy's x: a finite-difference probe or an
        # earlier vertex may be lower, and every one of them is a genuine estimate.
        finite = np.where(np.isfinite(path_cost), path_cost, np.inf)
        d_opt = path[int(np.argmin(finite))].copy()
        nfev = ev.nfev
        cost = ev.cost(d_opt)
        neighbours = _neighbours(ev, d_opt, cost, neighbour_step)
    finally:
        prog.finish()
    d_opt.setflags(write=False)
    x0_arr = start.copy()
    x0_arr.setflags(write=False)
    assert ev.target is not None
    return DesignResult(
        d_opt=d_opt,
        cost=cost,
        success=bool(res.success),
        status=int(res.status),
        message=str(res.message),
        method=method,
        nfev=nfev,
        nfev_neighbours=ev.nfev - nfev,
        nit=int(getattr(res, "nit", 0) or 0),
        x0=x0_arr,
        path=path,
        path_cost=path_cost,
        neighbours=neighbours,
        distinguishable=bool(neighbours) and all(nb.difference.significant for nb in neighbours),
        is_local_minimum=bool(neighbours)
        and all(nb.difference.ci_low > 0.0 for nb in neighbours),
        neighbour_step=neighbour_step,
        box=box,
        target=ev.target,
        level=ev.level,
    )


def _bracket(box: Box, u0: FloatArray, cost_map: CostMap | None, k: int, steps: int
             ) -> tuple[float, float]:
    """Unit-box interval of component ``k``: ``steps`` map grid steps either side of ``u0``
    (the whole [0, 1] without a map)."""
    if cost_map is None or cost_map.grids[k].size < 2:
        return 0.0, 1.0
    g = (np.asarray(cost_map.grids[k], float) - box.lower[k]) / box.width[k]
    h = float(np.max(np.diff(g)))
    return max(0.0, float(u0[k]) - steps * h), min(1.0, float(u0[k]) + steps * h)


def _nested(
    objective: Any, box: Box, u0: FloatArray, cost_map: CostMap | None, opts: Mapping[str, Any]
) -> sopt.OptimizeResult:
    """The profile search of :func:`optimize` (method "nested") on the unit box."""
    if box.n_d != 2:
        raise InputError(
            f"`method` 'nested' needs a design of 2 components, got n_d = {box.n_d}"
        )
    known = {"xatol", "maxiter", "inner_maxiter", "outer"}
    extra = sorted(set(opts) - known)
    if extra:
        raise InputError(f"`options` of method 'nested' must be among {sorted(known)}, got {extra}")
    o = opts["outer"]
    if isinstance(o, bool) or not isinstance(o, (int, np.integer)) or o not in (0, 1):
        raise InputError(f"`options['outer']` must be 0 or 1 (a component index), got {o!r}")
    i = 1 - int(o)
    xatol = check_positive("options['xatol']", opts["xatol"])
    maxiter = _check_maxfev(opts["maxiter"], "options['maxiter']")
    inner_maxiter = _check_maxfev(opts["inner_maxiter"], "options['inner_maxiter']")
    outer_b = _bracket(box, u0, cost_map, int(o), 1)
    inner_b = _bracket(box, u0, cost_map, i, 2)
    inner_ok: list[bool] = []
    best: dict[str, Any] = {"f": np.inf, "u": u0.copy()}

    def profile(uo: float) -> float:
        u = np.empty(2)
        u[o] = uo

        def f(ui: float) -> float:
            u[i] = ui
            v = objective(u)
            if v < best["f"]:
                best["f"], best["u"] = v, u.copy()
            return v

        r, ok = _window_min(f, inner_b, xatol, inner_maxiter)
        inner_ok.append(ok)
        return float(r.fun)

    r, outer_ok = _window_min(profile, outer_b, xatol, maxiter)
    success = outer_ok and all(inner_ok)
    n_bad = inner_ok.count(False)
    message = str(r.message)
    if not outer_ok:
        message += "; the outer search did not converge inside the box (budget or window moves)"
    if n_bad:
        message += f"; {n_bad} inner search(es) did not converge (inner_maxiter or window moves)"
    return sopt.OptimizeResult(x=best["u"], fun=best["f"], success=success, status=0 if success else 1,
                               message=message, nit=int(getattr(r, "nit", 0) or 0))


#: Times a "nested" search window may move before the search gives up (each move doubles it).
_WINDOW_MOVES = 6


def _window_min(f: Any, bounds: tuple[float, float], xatol: float, maxiter: int
                ) -> tuple[sopt.OptimizeResult, bool]:
    """Bounded Brent in a window of the unit interval that follows the minimum.

    A bounded search returns a point next to its window's edge when the minimum lies beyond
    it; then (unless that edge is the box's own) the window is doubled about that point and
    searched again, at most ``_WINDOW_MOVES`` times. Returns the last result and whether it
    converged strictly inside its window (or onto the box's bound)."""
    lo, hi = bounds
    for _ in range(_WINDOW_MOVES + 1):
        r = sopt.minimize_scalar(f, bounds=(lo, hi), method="bounded",
                                 options={"xatol": xatol, "maxiter": maxiter})
        x, width, near = float(r.x), hi - lo, 3.0 * xatol
        at_edge = (x - lo < near and lo > 0.0) or (hi - x < near and hi < 1.0)
        if not at_edge:
            return r, bool(r.success)
        lo, hi = max(0.0, x - width), min(1.0, x + width)
    return r, False


def neighbour_points(box: Box, d: FloatArray, step: float) -> list[tuple[int, int, FloatArray]]:
    """The designs ``d +/- step * width_i e_i`` that lie inside the box."""
    out = []
    for i in range(box.n_d):
        for sign in (-1, 1):
            p = np.array(d, dtype=float)
            p[i] += sign * step * box.width[i]
            if box.contains(p):
                out.append((i, sign, box.clip(p)))
    return out


def _neighbours(
    ev: Evaluator, d: FloatArray, cost: CostEstimate, step: float
) -> tuple[NeighbourComparison, ...]:
    pts = neighbour_points(ev.box, d, step)
    if not pts:
        return ()
    ests = ev.costs(np.array([p for _, _, p in pts]))
    out = []
    for (i, sign, p), est in zip(pts, ests, strict=True):
        p.setflags(write=False)
        out.append(NeighbourComparison(i, sign, p, est, paired_difference(est, cost)))
    return tuple(out)
