"""The study's figures: the paper's Figs. 2-7 and the Monte Carlo diagnostics, from a results directory.

Every figure is drawn from the files the study runner writes (``summary.json`` and
``study.nc``, see the results-directory contract) and nothing else, so figures can be redrawn
from a finished study without running anything. Figures are built on
:class:`matplotlib.figure.Figure` with the Agg canvas: no pyplot, no backend switch, no
global figure registry, so a library caller's matplotlib state is left as it was.

A figure whose variables a study did not write (a skipped stage) is skipped, not failed: the
reason is returned and written to ``figures/index.json``, which the report reads.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from robustmbs._files import atomic_path
from robustmbs.errors import InputError
from robustmbs.study._paper import PAPER
from robustmbs.study._summary import squared_units

__all__ = ["FIGURE_NAMES", "FIGURE_TITLES", "FigureFiles", "design_variables", "load_results", "make_figures",
           "paper_results", "performance_components"]

#: Report size: the page width of a one-column report at a readable 150 dpi.
_FIGSIZE = (6.4, 4.0)
_DPI = 150
_FORMATS = ("png", "pdf", "svg")
#: What :func:`make_figures` writes by default: SVG for the report's page, PNG and PDF as files.
_DEFAULT_FORMATS = ("png", "pdf", "svg")
_INDEX = "index.json"

#: Applied with ``matplotlib.rc_context`` only while drawing, then restored.
_RC: dict[str, Any] = {
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "legend.fontsize": 7.5,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "savefig.dpi": _DPI,
    # tick values outside [1e-3, 1e4] in powers of ten: a travel of 0.00022 m as plain decimals
    # ran into its neighbours on a third-width panel, a density of 120000 1/m spelled out
    "axes.formatter.limits": (-3, 4),
    # SVG text stays text (crisp, searchable, small) and ids are reproducible between runs
    "svg.fonttype": "none",
    "svg.hashsalt": "robustmbs",
}

#: Lines longer than this are rasterised inside the vector formats (a 100 s record at 100 Hz
#: is 10 000 points: as SVG paths it would weigh megabytes in the report).
_RASTER_POINTS = 4000

#: One colour per design, one line style per design (the paper's Fig. 7: d_init dashed, d_opt solid).
_STYLE = {
    "init": {"color": "tab:blue", "ls": "--", "label": "d_init"},
    "opt": {"color": "tab:red", "ls": "-", "label": "d_opt"},
}


#: Seat observation points of the reference vehicle (REFERENCE_VEHICLE.md, "Observation points").
_POINTS = ("P1 (front-left seat)", "P2 (rear-left seat)")


#: Today's names, where summary.json has no ``case`` entry (the reference vehicle study).
_DEFAULT_DESIGN = ({"name": "d3", "units": "N s/m", "description": "suspension damping"},
                   {"name": "d5", "units": "N s/m", "description": "seat damping"})
_DEFAULT_PERFORMANCE = ({"name": "G1", "units": "m/s^2", "description": "P1 (front-left seat)"},
                        {"name": "G2", "units": "m/s^2", "description": "P2 (rear-left seat)"})


def _entries(summary: Mapping[str, Any], key: str, default: tuple[dict[str, str], ...]) -> list[dict[str, str]]:
    """summary["case"][key] as a list of {"name", "units", "description"}, else ``default``."""
    case = summary.get("case")
    items = case.get(key) if isinstance(case, Mapping) else None
    if not isinstance(items, list) or not items or not all(isinstance(i, Mapping) and i.get("name") for i in items):
        return [dict(d) for d in default]
    return [{"name": str(i["name"]), "units": str(i.get("units") or "-"),
             "description": str(i.get("description") or "")} for i in items]


def design_variables(summary: Mapping[str, Any]) -> list[dict[str, str]]:
    """The study's design variables (name, units, description), from ``summary["case"]``.

    Falls back to the reference study's (d3, d5) for a summary without a ``case`` entry.
    """
    return _entries(summary, "design_variables", _DEFAULT_DESIGN)


#: A design variable of d_opt within this fraction of its range from a bound is "at" the bound
#: (the nested optimiser's tolerance, ``design.xtol``, is 1e-3 of the box by default).
_AT_BOUND = 1e-3


def bounds_reached(summary: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The design variables whose optimum lies on a bound of the admissible box.

    Parameters
    ----------
    summary : mapping
        A study's summary (``summary.json``): ``d_opt`` and ``case["design_variables"]`` with
        their ``lower`` and ``upper`` bounds.

    Returns
    -------
    list of dict
        ``{"name", "units", "bound": "lower" | "upper", "value"}`` for each variable of
        ``d_opt`` within 1e-3 of its range from a bound, in the case's order; empty when the
        summary does not say (no bounds, no d_opt). An optimum on the box's edge is the box's
        answer, not the model's: a wider box may lower the cost further.
    """
    items = _design_items(summary)
    d = summary.get("d_opt")
    if items is None or not isinstance(d, (list, tuple)) or len(d) != len(items):
        return []
    out = []
    for item, x in zip(items, d, strict=True):
        box = _range(item)
        try:
            v = float(x)
        except (TypeError, ValueError):
            continue
        if box is None or not math.isfinite(v):
            continue
        lo, hi = box
        tol = _AT_BOUND * (hi - lo)
        for which, b in (("lower", lo), ("upper", hi)):
            if abs(v - b) <= tol:
                out.append({"name": str(item.get("name")), "units": str(item.get("units") or "-"),
                            "bound": which, "value": b})
    return out


def design_ranges(summary: Mapping[str, Any]) -> list[tuple[float, float]] | None:
    """(lower, upper) of every design variable, from ``summary["case"]``; None where any is
    missing or not a finite, increasing pair."""
    items = _design_items(summary)
    boxes = [_range(item) for item in items or ()]
    return None if not boxes or None in boxes else boxes


def _design_items(summary: Mapping[str, Any]) -> list[Any] | None:
    """``summary["case"]["design_variables"]`` where it is a list, else None."""
    case = summary.get("case")
    items = case.get("design_variables") if isinstance(case, Mapping) else None
    return items if isinstance(items, list) else None


def _range(item: Any) -> tuple[float, float] | None:
    """A design variable's (lower, upper) where both are finite and increasing, else None."""
    try:
        lo, hi = float(item["lower"]), float(item["upper"])
    except (KeyError, TypeError, ValueError):
        return None
    return (lo, hi) if math.isfinite(lo) and math.isfinite(hi) and hi > lo else None


def performance_components(summary: Mapping[str, Any]) -> list[dict[str, str]]:
    """The study's performance components g (name, units, description), from ``summary["case"]``.

    Falls back to the reference study's (G1, G2) for a summary without a ``case`` entry.
    """
    return _entries(summary, "performance", _DEFAULT_PERFORMANCE)


def paper_results(summary: Mapping[str, Any]) -> Mapping[str, Any] | None:
    """The published results to compare with: ``summary["paper"]``; today's paper for a summary
    without ``case`` (the reference study before cases); None for a user's own case."""
    paper = summary.get("paper")
    if isinstance(paper, Mapping):
        return paper
    return None if "case" in summary else PAPER


class _Skip(InputError):
    """A figure that cannot be drawn from the data at hand; its message is the reason."""


@dataclass(frozen=True)
class _Results:
    """What a figure is drawn from: the parsed ``summary.json`` and the loaded ``study.nc``."""

    summary: Mapping[str, Any]
    ds: Any  # xarray.Dataset or None when study.nc is absent

    def has(self, name: str) -> bool:
        return self.ds is not None and name in self.ds.variables

    def var(self, name: str, dims: tuple[str, ...] | None = None) -> np.ndarray:
        """Variable ``name`` as a float array, its axes ordered as ``dims`` where named."""
        if not self.has(name):
            raise _Skip(f"variable `{name}` is not in study.nc")
        v = self.ds[name]
        if dims is not None and set(dims) == set(v.dims):
            v = v.transpose(*dims)
        a = np.asarray(v.values, dtype=float)
        if dims is not None and a.ndim != len(dims):
            raise _Skip(f"variable `{name}` must have {len(dims)} dimension(s) {dims}, got dims {v.dims}")
        return a

    def dim(self, name: str) -> str:
        """The (only) dimension name of the 1-D variable ``name``."""
        if not self.has(name):
            raise _Skip(f"variable `{name}` is not in study.nc")
        dims = self.ds[name].dims
        if len(dims) != 1:
            raise _Skip(f"variable `{name}` must be 1-D, got dims {dims}")
        return str(dims[0])

    def units(self, name: str, default: str) -> str:
        u = self.ds[name].attrs.get("units") if self.has(name) else None
        return _tex_units(str(u)) if u else default

    def design(self, which: str) -> np.ndarray | None:
        """``d_init`` or ``d_opt`` [N s/m] from summary.json, else from the dataset's attributes."""
        for source in (self.summary, {} if self.ds is None else self.ds.attrs):
            value = source.get(which)
            if value is not None:
                try:
                    d = np.asarray(value, dtype=float).reshape(-1)
                except (TypeError, ValueError):
                    continue
                if d.size == len(design_variables(self.summary)) and np.all(np.isfinite(d)):
                    return d
        return None

    def speed(self) -> float | None:
        for source in (self.summary, {} if self.ds is None else self.ds.attrs):
            try:
                v = float(source.get("V"))
            except (TypeError, ValueError):
                continue
            if math.isfinite(v) and v > 0:
                return v
        return None


@dataclass(frozen=True)
class _Spec:
    name: str
    title: str
    paper: str | None
    requires: tuple[str, ...]
    draw: Callable[[_Results], tuple[Figure, str]]


class FigureFiles(dict[str, list[Path]]):
    """What :func:`make_figures` wrote: figure name -> files (empty list for a skipped figure).

    Attributes
    ----------
    skipped : dict of str to str
        Skipped figure name -> the reason (for example the variable the study did not write).
    captions : dict of str to str
        Figure name -> caption, for every figure drawn.
    """

    def __init__(self, *args: Any, skipped: Mapping[str, str] | None = None,
                 captions: Mapping[str, str] | None = None, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.skipped: dict[str, str] = dict(skipped or {})
        self.captions: dict[str, str] = dict(captions or {})


# --------------------------------------------------------------------------- helpers


def _tex_units(u: str) -> str:
    """'m^2 s^-4' -> mathtext exponents, so a unit attribute reads as typeset."""
    return re.sub(r"\^\((-?\d+)\)|\^(-?\d+)", lambda m: f"$^{{{m.group(1) or m.group(2)}}}$", u)


def _new_figure(ncols: int = 1, nrows: int = 1, **kw: Any) -> tuple[Figure, Any]:
    # a second row of panels gets its own height (two rows in one panel's height were unreadable)
    fig = Figure(figsize=(_FIGSIZE[0], _FIGSIZE[1] * (1.0 if nrows == 1 else 0.75 * nrows)), dpi=_DPI,
                 layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=True, **kw)
    return fig, axes


def _positive(x: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    """Keep the points where x and every y are finite and > 0 (a log axis cannot show the rest)."""
    keep = np.isfinite(x) & (x > 0)
    for y in ys:
        keep &= np.isfinite(y) & (y > 0)
    return (x[keep], *(y[keep] for y in ys))


def _upto(fmax: float, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points of an increasing x up to the first one beyond ``fmax`` (the line still reaches
    the axis' edge). The reference study's seat PSDs go to 76 Hz (7601 points) and Fig. 4 shows
    [0, 20] Hz: whole, each line was over the rasterisation limit and went into the SVG and PDF
    as a bitmap; cut, the lines are vector paths (crisp when zoomed). An x that is not
    increasing is kept whole."""
    if x.size < 2 or np.any(np.diff(x) < 0):
        return x, y
    n = int(np.searchsorted(x, fmax, side="right")) + 1
    return x[:n], y[:n]


def _fmt_d(d: np.ndarray | None, units: str = "") -> str:
    """' = (2217, 318) N s/m', or '' where the design is not known; values under 100 to three
    significant digits (a rest length of 0.35 m is not "0")."""
    if d is None:
        return ""
    return " = (" + ", ".join(_dvalue(x) for x in d) + f") {units}".rstrip()


def _dvalue(x: float) -> str:
    """A design value: whole units from 100 up, three significant digits below."""
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"


def _track(r: _Results, default: str) -> str:
    """The input whose realisation and PSD the road figures show, without an article: 'input
    road_fl' (study.nc's ``road_z`` long name), ``default`` for a store that does not say."""
    long_name = str(r.ds["road_z"].attrs.get("long_name", "")) if r.has("road_z") else ""
    m = re.match(r"input (.+), sample 0$", long_name)
    return f"input {m.group(1)}" if m else default


def _d_units(summary: Mapping[str, Any]) -> str:
    """The design variables' unit where they share one, else '' (a damping beside a stiffness)."""
    units = {v["units"] for v in design_variables(summary)}
    return units.pop() if len(units) == 1 else ""


def _label(v: Mapping[str, str]) -> str:
    """'suspension damping d3 [N s/m]': an axis label for a design variable or a component."""
    desc = v.get("description", "")
    return f"{desc + ' ' if desc and len(desc) < 30 else ''}{v['name']} [{_tex_units(v['units'])}]"


def _rasterise_long(ax: Any) -> None:
    for line in ax.get_lines():
        if len(line.get_xdata()) > _RASTER_POINTS:
            line.set_rasterized(True)


def _same_length(name_x: str, x: np.ndarray, name_y: str, y: np.ndarray) -> None:
    if x.shape[-1] != y.shape[-1]:
        raise _Skip(f"`{name_y}` has {y.shape[-1]} points along its last axis but `{name_x}` has {x.shape[-1]}")


def _log_bin_mean(f: np.ndarray, s: np.ndarray, per_decade: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Average a raw periodogram in log-spaced bins: its scatter (chi-square, 2 dof) hides the trend."""
    f, s = _positive(f, s)
    if f.size < 2:
        return f, s
    edges = np.logspace(np.log10(f[0]), np.log10(f[-1]), max(2, int(per_decade * np.log10(f[-1] / f[0])) + 1))
    idx = np.clip(np.digitize(f, edges) - 1, 0, edges.size - 2)
    count = np.bincount(idx, minlength=edges.size - 1)
    keep = count > 0
    fm = np.bincount(idx, weights=f, minlength=edges.size - 1)[keep] / count[keep]
    sm = np.bincount(idx, weights=s, minlength=edges.size - 1)[keep] / count[keep]
    return fm, sm


# --------------------------------------------------------------------------- figures


def _fig2_road_psd(r: _Results) -> tuple[Figure, str]:
    f = r.var("road_f", (r.dim("road_f"),))
    target = r.var("road_psd_target", (r.dim("road_f"),))
    est = r.var("road_psd_estimate", (r.dim("road_f"),))
    _same_length("road_f", f, "road_psd_target", target)
    _same_length("road_f", f, "road_psd_estimate", est)
    # an ISO 8608 road has a speed; a case's tabulated input PSD has none, and neither its
    # road, its class nor a spatial frequency
    V = r.speed()
    source = "ISO 8608 class PSD" if V is not None else "case's input PSD"
    fig, ax = _new_figure()
    fe, se = _positive(f, est)
    ax.loglog(fe, se, color="0.65", lw=0.5, label="periodogram of one realisation")
    fb, sb = _log_bin_mean(f, est)
    ax.loglog(fb, sb, color="tab:blue", lw=1.4, marker="o", ms=2.5, label="periodogram, log-bin average")
    ft, st = _positive(f, target)
    ax.loglog(ft, st, color="k", lw=1.6, ls="--", label=f"target: {source}" if V is not None else
              f"target: the {source}")
    if ft.size:
        ax.axvspan(ft[0], ft[-1], color="tab:green", alpha=0.08, lw=0,
                   label=f"{'ISO 8608 band' if V is not None else 'band of the target'} [{ft[0]:.3g}, {ft[-1]:.3g}] Hz")
        # outside the band the estimate is rounding noise (~1e-35): frame the target instead
        ax.set_ylim(float(st.min()) * 1e-2, float(st.max()) * 1e2)
    if V is not None:
        top = ax.secondary_xaxis("top", functions=(lambda x, V=V: x / V, lambda n, V=V: n * V))
        top.set_xlabel("spatial frequency n [cycle/m]")
        ax.set_xlabel("temporal frequency f = n V [Hz]")
        label = _track(r, "front-left track")
        what = f"the {label}"
        ax.set_title(f"Road elevation PSD ({label}) at V = {V:.3g} m/s")
    else:
        ax.set_xlabel("frequency f [Hz]")
        what = f"the {_track(r, 'first input')}"
        ax.set_title(f"PSD of {what}")
    ax.set_ylabel(f"one-sided PSD [{r.units('road_psd_target', 'm$^2$/Hz')}]")
    # below the axes: inside, it covered the log-bin average's markers below the band
    fig.legend(loc="outside lower center", ncols=2)
    speed = "" if V is None else f" at V = {V:.3g} m/s"
    paper = V is not None and paper_results(r.summary) is not None  # the paper's figure is a road's
    cap = (f"PSD of {what}{speed}: the periodogram of one synthesised realisation (raw, and averaged "
           f"in log-spaced bins) against the {source} it is synthesised from; the shaded band is where the "
           "target is non-zero" + (" (cf. the paper's Fig. 2)." if paper else "."))
    return fig, cap


def _fig3_road_realisation(r: _Results) -> tuple[Figure, str]:
    t = r.var("road_t", (r.dim("road_t"),))
    z = r.var("road_z", (r.dim("road_t"),))
    _same_length("road_t", t, "road_z", z)
    fig, (a0, a1) = _new_figure(ncols=2, width_ratios=(2.0, 1.0))
    # mm reads better than m for centimetre-scale roughness
    a0.plot(t, 1e3 * z, color="tab:brown", lw=0.5)
    zoom = (t >= 0.0) & (t <= 5.0)
    a1.plot(t[zoom], 1e3 * z[zoom], color="tab:brown", lw=1.0)
    a1.set_xlim(0.0, 5.0)
    a0.axvspan(0.0, 5.0, color="0.5", alpha=0.15, lw=0, label="zoom [0, 5] s")
    for ax in (a0, a1):
        ax.set_xlabel("time t [s]")
    V = r.speed()
    track = _track(r, "front-left track")
    a0.set_ylabel("road elevation z [mm]" if V is not None else "input z [mm]")
    a0.set_title(f"{track[:1].upper()}{track[1:]}, full record")
    a1.set_title("Zoom on [0, 5] s")
    a0.legend(loc="upper right")
    speed = "" if V is None else f" at V = {V:.3g} m/s"
    cap = (f"One realisation of the {track}{speed}, over the "
           "whole record (left) and its zoom on [0, 5] s (right)"
           + (" (cf. the paper's Fig. 3)." if V is not None and paper_results(r.summary) is not None else "."))
    return fig, cap


def _fig4_acc_psd(r: _Results) -> tuple[Figure, str]:
    fdim = r.dim("acc_f")
    f = r.var("acc_f", (fdim,))
    series: dict[str, np.ndarray] = {}
    for key in ("init", "opt"):
        a = r.var(f"acc_psd_{key}", ("point", fdim))
        _same_length("acc_f", f, f"acc_psd_{key}", a)
        if a.shape[0] < 1:
            raise _Skip(f"`acc_psd_{key}` must hold at least one component, got shape {a.shape}")
        series[key] = a
    n = min(series["init"].shape[0], series["opt"].shape[0], _MAX_PANELS)
    freq: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for key in ("init", "opt"):
        name = f"acc_psd_{key}_freq"
        if r.has(name):
            other = [d for d in r.ds[name].dims if d != "point"]
            fd = str(other[0]) if other else fdim
            ff = f if fd == fdim else _frequency_axis(r, fd)
            a = r.var(name, ("point", fd))
            _same_length(fd, ff, name, a)
            freq[key] = (ff, a)
    comps = performance_components(r.summary)[:n]
    while len(comps) < n:  # a summary naming fewer components than the store holds
        comps.append({"name": f"component {len(comps) + 1}", "units": "-", "description": ""})
    # one y axis only for one unit: the quarter car's comfort [m/s^2] and travel [m] share none
    same = len({c["units"] for c in comps}) == 1
    # a panel per component: one row of up to three, two rows beyond
    ncols = n if n <= 3 else -(-n // 2)
    fig, axes = _new_figure(ncols=ncols, nrows=-(-n // ncols), sharey=same)
    axes = np.atleast_1d(axes).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    axes = axes[:n]
    fmax = _psd_fmax(r, f)
    short = 34 if ncols <= 2 else 24  # characters of a title that fit its panel's width
    for p, ax in enumerate(axes):
        for key in ("init", "opt"):
            st = _STYLE[key]
            x, y = _upto(fmax, *_positive(f, series[key][p]))
            ax.semilogy(x, y, color=st["color"], ls=st["ls"], lw=1.5, label=f"{st['label']}, time domain")
            if key in freq:
                ff, a = freq[key]
                x, y = _upto(fmax, *_positive(ff, a[p]))
                ax.semilogy(x, y, color="k" if key == "opt" else "0.35", ls=st["ls"], lw=0.7,
                            label=f"{st['label']}, frequency domain")
        ax.set_xlim(0.0, fmax)
        ax.set_xlabel("frequency f [Hz]")
        # the component's name and the first clause of its description ("G1: front-left seat"),
        # the name alone where that would not fit a half-width title
        head = comps[p]["description"].split(",")[0].strip()
        title = f"{comps[p]['name']}: {head}" if head else comps[p]["name"]
        ax.set_title(title if len(title) <= short else comps[p]["name"])
        if p % ncols == 0 or not same:
            ax.set_ylabel(f"mean one-sided PSD [{_tex_units(squared_units(comps[p]['units']))}/Hz]")
        # six decades below the peak: beyond the input's band the spectra drop to rounding noise
        rows = range(n) if same else (p,)
        shown = [series[k][q] for k in series for q in rows]
        shown += [a[q] for _, a in freq.values() for q in rows]
        peak = max(float(np.max(a[np.isfinite(a)], initial=0.0)) for a in shown)
        if peak > 0 and (p == 0 or not same):
            ax.set_ylim(peak * 1e-6, peak * 3.0)
    if n <= 2:
        axes[0].legend(loc="lower left")
    else:  # a third of the width is too narrow to hold it over the lines
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=2)
    published = paper_results(r.summary)
    names = [c["name"] for c in comps]
    which = (f"{names[0]}" if n == 1 else f"{names[0]} (left) and {names[1]} (right)" if n == 2
             else ", ".join(names[:-1]) + f" and {names[-1]} (panels in that order)")
    held = min(series["init"].shape[0], series["opt"].shape[0])
    if held > n:  # the panels stop at _MAX_PANELS: say so
        which += f", the first {n} of the {held} components"
    cap = (f"Sample mean of the PSD of {which}, at "
           f"d_init{_fmt_d(r.design('d_init'), _d_units(r.summary))} (dashed) and "
           f"d_opt{_fmt_d(r.design('d_opt'), _d_units(r.summary))} (solid): "
           "thick lines from the nonlinear time-domain runs (periodogram, the paper's method), thin lines "
           "from the frequency-domain solver where available"
           + (" (cf. the paper's Fig. 4)." if published is not None else "."))
    return fig, cap


#: Fig. 4 draws a panel per performance component, up to this many.
_MAX_PANELS = 6


def _psd_fmax(r: _Results, f: np.ndarray) -> float:
    """The upper end of Fig. 4's frequency axis [Hz]: the paper's 20 Hz (the reference road's band
    ends at 17.3 Hz), or where the excitation's PSD ends, 15 % beyond, when that is higher (a
    machine on a floor excited to 80 Hz was cut at 20 Hz), at most the PSDs' last frequency."""
    top = float(np.max(f[np.isfinite(f)], initial=0.0))
    fmax = 20.0
    if r.has("road_f") and r.has("road_psd_target"):
        fr = np.asarray(r.ds["road_f"].values, dtype=float).ravel()
        s = np.asarray(r.ds["road_psd_target"].values, dtype=float).ravel()
        if fr.shape == s.shape:
            band = fr[np.isfinite(s) & (s > 0) & np.isfinite(fr)]
            if band.size:
                fmax = max(fmax, 1.15 * float(band.max()))
    return min(fmax, top) or 20.0


def _frequency_axis(r: _Results, dim: str) -> np.ndarray:
    """The frequency values of dimension ``dim``: its coordinate, else a 1-D variable on it in Hz."""
    if r.ds is not None and dim in r.ds.coords:
        return np.asarray(r.ds[dim].values, dtype=float)
    for v in r.ds.variables.values():
        if v.dims == (dim,) and str(v.attrs.get("units", "")).strip() == "Hz":
            return np.asarray(v.values, dtype=float)
    raise _Skip(f"no frequency axis found for dimension `{dim}`")


def _fig5_weighting(r: _Results) -> tuple[Figure, str]:
    f = r.var("weight_f", (r.dim("weight_f"),))
    w = r.var("weight_wk", (r.dim("weight_f"),))
    _same_length("weight_f", f, "weight_wk", w)
    fig, ax = _new_figure()
    x, y = _positive(f, w)
    ax.loglog(x, y, color="tab:purple", lw=1.6, label="|Wk(f)|, ISO 2631-1")
    band = _comfort_band()
    ax.axvspan(*band, color="tab:green", alpha=0.08, lw=0,
               label=f"integration band of G, [{band[0]:g}, {band[1]:g}] Hz")
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel("weighting magnitude |Wk| [-]")
    ax.set_title("ISO 2631-1 frequency weighting Wk (vertical, seated)")
    ax.legend(loc="lower center")
    cap = ("Magnitude of the ISO 2631-1 frequency weighting Wk applied to the vertical seat acceleration "
           "in the ride comfort index G, Eq. (7); G integrates over the shaded band (cf. the paper's Fig. 5).")
    return fig, cap


def _comfort_band() -> tuple[float, float]:
    from robustmbs.comfort import COMFORT_BAND

    return float(COMFORT_BAND[0]), float(COMFORT_BAND[1])


def _map_axes(r: _Results, field: str = "map_D") -> tuple[np.ndarray, np.ndarray, tuple[str, str]]:
    """The two design axes of a 2-D map: ``map_d3``/``map_d5`` (the reference study's names), else
    the field's own dims, named after the first two design variables, with their coordinates."""
    names = [v["name"] for v in design_variables(r.summary)]
    if len(names) < 2:
        raise _Skip(f"a cost map needs two design variables, the study has {len(names)}")
    if r.has(f"map_{names[0]}") and r.has(f"map_{names[1]}"):
        dims = (r.dim(f"map_{names[0]}"), r.dim(f"map_{names[1]}"))
        return r.var(f"map_{names[0]}", (dims[0],)), r.var(f"map_{names[1]}", (dims[1],)), dims
    if not r.has(field) or len(r.ds[field].dims) != 2:
        raise _Skip(f"`{field}` must be a 2-D map over ({names[0]}, {names[1]})")
    dims = (names[0], names[1]) if set(r.ds[field].dims) == set(names[:2]) else tuple(map(str, r.ds[field].dims))
    if not all(d in r.ds.coords for d in dims):
        raise _Skip(f"`{field}` has no coordinate values along {dims}")
    return (np.asarray(r.ds[dims[0]].values, dtype=float), np.asarray(r.ds[dims[1]].values, dtype=float),
            (dims[0], dims[1]))


def _map_field(r: _Results, name: str, dims: tuple[str, str], d3: np.ndarray, d5: np.ndarray) -> np.ndarray:
    z = r.var(name, dims)
    if z.shape != (d3.size, d5.size):
        raise _Skip(f"`{name}` must have shape (len({dims[0]}), len({dims[1]})) = {(d3.size, d5.size)}, "
                    f"got {z.shape}")
    return z


#: A map whose largest value exceeds its smallest (positive) one this many times is coloured on
#: a log scale.
_LOG_SPAN = 10.0


def _log_ticks(lo: float, hi: float, most: int = 8) -> list[float]:
    """Round ticks in ``[lo, hi]`` for a log colour bar: 1-2-5 per decade over up to three
    decades, else powers of ten, every few of them, at most about ``most`` ticks.

    A cost whose minimum nears zero (the bias² map where the mean meets g*) spans many
    decades: 1-2-5 over ten of them were 30 labels, overlapping on the colour bar.
    """
    e0, e1 = int(np.floor(np.log10(lo))), int(np.ceil(np.log10(hi)))
    if e1 - e0 <= 3:
        cand = np.outer(10.0 ** np.arange(e0, e1 + 1), (1.0, 2.0, 5.0)).ravel()
    else:
        step = max(1, -(-(e1 - e0 + 1) // most))  # ceil: every step-th decade
        cand = 10.0 ** np.arange(e0 - e0 % step, e1 + 1, step)
    return [float(t) for t in cand if lo <= t <= hi]


def _contours(fig: Figure, ax: Any, x: np.ndarray, y: np.ndarray, z: np.ndarray, label: str,
               bins: int = 20, *, limits: tuple[float, float] | None = None,
               colorbar_axes: Any = None) -> None:
    """Filled contours of ``z`` (x, y) with a colour bar, on a log scale where z spans more than
    :data:`_LOG_SPAN` (the cost maps and the slices of three or more design variables alike).

    ``limits``: the colour scale's (lo, hi), z's own range by default; ``colorbar_axes``: the
    axes the colour bar serves (``ax`` by default; several panels on one scale share one), False
    for none."""
    zm = np.ma.masked_invalid(z.T)  # contourf wants [y, x]
    if zm.count() == 0:
        raise _Skip("the cost map holds no finite value")
    lo, hi = (float(zm.min()), float(zm.max())) if limits is None else limits
    ax.grid(False)  # grid lines over filled contours read as contour lines
    log = lo > 0 and hi > _LOG_SPAN * lo
    if log:
        # a cost spanning more than a decade: geometric levels, or the valley around the optimum
        # (the part a designer reads) is one colour under a few high corners (the reference
        # map: D from 0.44 to 10, its linear levels 0.5 apart)
        levels = np.geomspace(lo, hi, bins + 1)
        cs = ax.contourf(x, y, zm, levels=levels, cmap="viridis", norm=LogNorm(lo, hi))
        ax.contour(x, y, zm, levels=levels[::2], colors="k", linewidths=0.3, alpha=0.5)
    elif hi > lo:
        levels = MaxNLocator(nbins=bins).tick_values(lo, hi)  # round level values label the colour bar
        cs = ax.contourf(x, y, zm, levels=levels, cmap="viridis")
        ax.contour(x, y, zm, levels=levels[::2], colors="k", linewidths=0.3, alpha=0.5)
    else:  # a flat map has no contour levels
        cs = ax.pcolormesh(x, y, zm, cmap="viridis", shading="nearest")
    if colorbar_axes is False:  # a panel of a shared scale: another call draws its bar
        return
    cb = fig.colorbar(cs, ax=ax if colorbar_axes is None else colorbar_axes, label=label)
    if log:  # round values label the log colour bar (the levels themselves are not round)
        ticks = _log_ticks(lo, hi)
        cb.set_ticks(ticks, labels=[f"{t:g}" for t in ticks])
        cb.ax.minorticks_off()


def _filled_map(fig: Figure, ax: Any, d3: np.ndarray, d5: np.ndarray, z: np.ndarray, label: str,
                r: _Results) -> None:
    _contours(fig, ax, d3, d5, z, label)
    dv = design_variables(r.summary)
    ax.set_xlabel(_label(dv[0]))
    ax.set_ylabel(_label(dv[1]))


def _mark_designs(ax: Any, r: _Results, *, paper: bool = True) -> None:
    # Markers only, named in a legend outside the axes: the computed and the paper's optima sit
    # a few grid cells apart, and labels drawn beside them covered the other one's marker.
    # The paper's optimum is a hollow ring drawn under the others: where the two optima nearly
    # coincide, the computed one's star still shows inside it.
    marks = [("d_init", r.design("d_init"), {"marker": "o", "ms": 8, "mfc": "white", "mec": "k", "zorder": 5}),
             ("d_opt", r.design("d_opt"), {"marker": "*", "ms": 11, "mfc": "tab:red", "mec": "k", "zorder": 6})]
    published = paper_results(r.summary)
    if paper and published is not None and published.get("d_opt") is not None:
        marks.append(("paper d_opt", np.asarray(published["d_opt"], dtype=float),
                      {"marker": "o", "ms": 16, "mfc": "none", "mec": "orange", "mew": 2.2, "zorder": 4}))
    units = _d_units(r.summary)
    for label, d, style in marks:
        if d is None or d.size < 2:
            continue
        # not clipped: an optimum on a bound of the box sits on the axes' edge (the machine
        # mount's in a corner showed a quarter of its star)
        ax.plot(d[0], d[1], ls="none", label=f"{label}{_fmt_d(d, units)}", clip_on=False, **style)


def _fig6_cost_map(r: _Results) -> tuple[Figure, str]:
    if len(design_variables(r.summary)) >= 3:
        return _cost_map_slices(r)
    d3, d5, dims = _map_axes(r)
    D = _map_field(r, "map_D", dims, d3, d5)
    fig, ax = _new_figure()
    _filled_map(fig, ax, d3, d5, D, f"cost D [{r.units('map_D', 'm$^2$/s$^4$')}]", r)
    _mark_designs(ax, r)
    handles, labels = ax.get_legend_handles_labels()
    if handles:  # below the axes: a legend inside would hide part of the map or a marker
        fig.legend(handles, labels, loc="outside lower center", ncols=len(handles))
    ax.set_title("Robust cost D(d) = E{||g_d - g*||²} over the admissible designs")
    published = paper_results(r.summary)
    names = ", ".join(v["name"] for v in design_variables(r.summary)[:2])
    marked = ("the initial design, the computed optimum and the paper's optimum marked (cf. the paper's Fig. 6)"
              if published is not None else "the initial design and the computed optimum marked")
    cap = f"Monte Carlo estimate of the cost D(d) on a {d3.size} x {d5.size} grid of ({names}), with {marked}."
    if r.has("map_D_stderr"):
        se = _map_field(r, "map_D_stderr", dims, d3, d5)
        rel = np.nanmax(np.abs(se) / np.abs(D), initial=0.0, where=np.isfinite(se / D) & (D != 0))
        cap += f" The largest relative standard error of D on the grid is {100 * rel:.2g} %."
    return fig, cap


def _cost_map_slices(r: _Results) -> tuple[Figure, str]:
    """Three or more design variables: the cost map's full factorial cut through its best point,
    one panel per pair of variables (the others held at the best point's values)."""
    dv = design_variables(r.summary)
    names = [v["name"] for v in dv]
    if len(names) < 3:
        raise _Skip(f"slices are drawn for three or more design variables, the study has {len(names)}")
    if not r.has("map_D") or tuple(map(str, r.ds["map_D"].dims)) != tuple(names):
        raise _Skip(f"`map_D` must be a map over {tuple(names)}")
    D = np.asarray(r.ds["map_D"].values, dtype=float)
    if not np.isfinite(D).any():
        raise _Skip("the cost map holds no finite value")
    # the grids are the variables map_<name> on each dimension (the dimensions have no coordinates)
    grids = [np.asarray(r.ds[f"map_{n}"].values if r.has(f"map_{n}") else r.ds[n].values, dtype=float)
             for n in names]
    best = np.unravel_index(int(np.nanargmin(D)), D.shape)
    pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))][:6]
    fig, axes = _new_figure(ncols=min(3, len(pairs)), nrows=-(-len(pairs) // 3))
    axes = np.atleast_1d(axes).ravel()
    unit = r.units("map_D", "m$^2$/s$^4$")
    d_init, d_opt = r.design("d_init"), r.design("d_opt")
    cuts = [D[tuple(slice(None) if k in (i, j) else best[k] for k in range(len(names)))] for i, j in pairs]
    # one colour scale and one colour bar for every slice: they are cuts of one D, and a bar per
    # panel left three panels a sliver each
    lims = (float(min(np.nanmin(c) for c in cuts)), float(max(np.nanmax(c) for c in cuts)))
    shown = list(axes[:len(pairs)])
    for n_ax, (ax, (i, j), z) in enumerate(zip(axes, pairs, cuts, strict=False)):
        _contours(fig, ax, grids[i], grids[j], z, f"D [{unit}]", bins=12, limits=lims,
                  colorbar_axes=shown if n_ax == len(pairs) - 1 else False)
        for d, style in ((d_init, {"marker": "o", "ms": 7, "mfc": "white", "mec": "k"}),
                         (d_opt, {"marker": "*", "ms": 10, "mfc": "tab:red", "mec": "k"})):
            if d is not None and d.size == len(names):
                ax.plot(d[i], d[j], ls="none", clip_on=False, **style)
        ax.set_xlabel(_label(dv[i]))
        ax.set_ylabel(_label(dv[j]))
    for ax in axes[len(pairs):]:
        ax.set_visible(False)
    held = ", ".join(f"{names[k]} = {grids[k][best[k]]:.4g}" for k in range(len(names)))
    cap = (f"The robust cost D over each pair of the {len(names)} design variables, the others held at the "
           f"best point of the {' x '.join(str(g.size) for g in grids)} grid ({held}); circle: d_init, star: "
           "d_opt (projected).")
    return fig, cap


def _cost_decomposition(r: _Results) -> tuple[Figure, str]:
    d3, d5, dims = _map_axes(r, "map_var")
    var = _map_field(r, "map_var", dims, d3, d5)
    bias2 = _map_field(r, "map_bias2", dims, d3, d5)
    fig, axes = _new_figure(ncols=2, sharey=True)
    unit = r.units("map_var", "m$^2$/s$^4$")
    _filled_map(fig, axes[0], d3, d5, var, f"[{unit}]", r)
    _filled_map(fig, axes[1], d3, d5, bias2, f"[{r.units('map_bias2', 'm$^2$/s$^4$')}]", r)
    axes[1].set_ylabel("")
    axes[0].set_title("variance part E{||G - E G||²}")
    axes[1].set_title("bias part ||g* - E G||²")
    for ax in axes:
        _mark_designs(ax, r, paper=False)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:  # one legend for both panels, below them
        fig.legend(handles, labels, loc="outside lower center", ncols=len(handles))
    cap = ("The two parts of the cost, D = variance + bias², Eq. (6), over the same grid as the cost map: "
           f"the summed variance of {', '.join(v['name'] for v in performance_components(r.summary))} (left) and "
           "the squared distance of their mean to the target (right).")
    return fig, cap


def _kde_curve(ax: Any, x: np.ndarray, grid: np.ndarray, **kw: Any) -> None:
    from scipy.stats import gaussian_kde

    if x.size >= 2 and np.ptp(x) > 0:
        ax.plot(grid, gaussian_kde(x)(grid), **kw)
    elif x.size:  # a degenerate sample has no density: show where it sits
        ax.axvline(float(x[0]), **kw)


def _finite_rows(a: np.ndarray) -> np.ndarray:
    return a[np.all(np.isfinite(a), axis=1)]


def _samples(r: _Results, name: str) -> np.ndarray:
    """Samples of G, shape (n_finite_samples, n_g): the contract's [sample, g], failed rows left out."""
    if not r.has(name):
        raise _Skip(f"variable `{name}` is not in study.nc")
    v = r.ds[name]
    if "g" in v.dims:
        v = v.transpose(..., "g")
    g = np.asarray(v.values, dtype=float)
    n_g = len(performance_components(r.summary))
    if g.ndim != 2 or g.shape[1] != n_g:
        raise _Skip(f"`{name}` must have dims [sample, g={n_g}], got dims {v.dims} and shape {g.shape}")
    return _finite_rows(g)


def _fig7_pdfs(r: _Results) -> tuple[Figure, str]:
    G = {key: _samples(r, f"G_{key}") for key in ("init", "opt")}
    Gt = {key: _samples(r, f"G_{key}_time") for key in ("init", "opt") if r.has(f"G_{key}_time")}
    if any(g.shape[0] == 0 for g in G.values()):
        raise _Skip("`G_init` or `G_opt` holds no finite sample")
    comps = performance_components(r.summary)
    fig, axes = _new_figure(ncols=len(comps))
    axes = np.atleast_1d(axes)
    for j, ax in enumerate(axes):
        unit = _tex_units(comps[j]["units"])
        every = np.concatenate([g[:, j] for g in (*G.values(), *Gt.values())])
        span = float(np.ptp(every)) or max(abs(float(every[0])), 1.0) * 0.1
        grid = np.linspace(every.min() - 0.25 * span, every.max() + 0.25 * span, 400)
        for key in ("init", "opt"):
            st = _STYLE[key]
            _kde_curve(ax, G[key][:, j], grid, color=st["color"], ls=st["ls"], lw=1.6,
                       label=f"{st['label']}, frequency domain (N = {G[key].shape[0]})")
            if key in Gt:
                ax.vlines(Gt[key][:, j], 0.0, 0.06 if key == "init" else 0.1, transform=ax.get_xaxis_transform(),
                          color=st["color"], lw=0.8, alpha=0.8,
                          label=f"{st['label']}, time-domain samples (N = {Gt[key].shape[0]})")
        ax.set_ylim(bottom=0.0)
        ax.set_xlabel(f"{comps[j]['name']} [{unit}]")
        desc = comps[j]["description"]
        ax.set_title(f"PDF of {comps[j]['name']}" + (f", {desc}" if desc and len(desc) < 30 else ""))
    axes[0].set_ylabel(f"probability density [1/({_tex_units(comps[0]['units'])})]")
    # one legend for both panels, below them, so that it hides no curve
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=2)
    rug = " Rug marks: the time-domain (nonlinear) samples." if Gt else ""
    names = ", ".join(c["name"] for c in comps)
    cf = "(cf. the paper's Fig. 7.) " if paper_results(r.summary) is not None else ""
    cap = (f"Kernel density estimates (Gaussian kernel, Scott's bandwidth) of the performance components {names} "
           "(one panel each, left to right) from the frequency-domain Monte Carlo samples, at "
           f"d_init{_fmt_d(r.design('d_init'), _d_units(r.summary))} (dashed) and "
           f"d_opt{_fmt_d(r.design('d_opt'), _d_units(r.summary))} (solid).{rug} "
           f"{cf}Valid samples: N = {G['init'].shape[0]} at d_init, "
           f"{G['opt'].shape[0]} at d_opt; failed samples (non-finite G) are left out.")
    return fig, cap


def _fig_convergence(r: _Results) -> tuple[Figure, str]:
    cdim = r.dim("conv_n")
    n = r.var("conv_n", (cdim,))
    fig, ax = _new_figure()
    for key in ("init", "opt"):
        st = _STYLE[key]
        D = r.var(f"conv_D_{key}", (cdim,))
        _same_length("conv_n", n, f"conv_D_{key}", D)
        if r.has(f"conv_D_{key}_lo") and r.has(f"conv_D_{key}_hi"):
            lo = r.var(f"conv_D_{key}_lo", (cdim,))
            hi = r.var(f"conv_D_{key}_hi", (cdim,))
            _same_length("conv_n", n, f"conv_D_{key}_lo", lo)
            _same_length("conv_n", n, f"conv_D_{key}_hi", hi)
            ok = np.isfinite(lo) & np.isfinite(hi) & (n > 0)
            ax.fill_between(n[ok], lo[ok], hi[ok], color=st["color"], alpha=0.18, lw=0,
                            label=f"95 % CI at {st['label']}")
        ok = np.isfinite(D) & (n > 0)
        ax.plot(n[ok], D[ok], color=st["color"], ls=st["ls"], lw=1.4,
                label=f"D({st['label']}){_fmt_d(r.design(f'd_{key}'), _d_units(r.summary))}")
    ax.set_xscale("log")
    ax.set_xlabel("number of Monte Carlo samples N [-]")
    ax.set_ylabel(f"running estimate of D [{r.units('conv_D_init', 'm$^2$/s$^4$')}]")
    ax.set_title("Convergence of the Monte Carlo estimate of D")
    ax.legend(loc="upper right")
    cap = ("Running Monte Carlo estimate of the cost D and its 95 % confidence interval against the number "
           "of samples N, at the initial and the optimal design; the optimum is distinguishable where the "
           "two bands separate.")
    return fig, cap


def _fig_robustness(r: _Results) -> tuple[Figure, str]:
    ldim = r.dim("rob_level")
    lev = r.var("rob_level", (ldim,))
    dopt = r.var("rob_d_opt", None)
    v = r.ds["rob_d_opt"]
    if dopt.ndim == 2 and ldim in v.dims:
        dopt = np.asarray(v.transpose(ldim, ...).values, dtype=float)
    dvars = design_variables(r.summary)
    if dopt.ndim == 1 and len(dvars) == 1:
        dopt = dopt[:, None]
    if dopt.shape != (lev.size, len(dvars)):
        raise _Skip(f"`rob_d_opt` must have shape (len(rob_level), {len(dvars)}) = {(lev.size, len(dvars))}, "
                    f"got {dopt.shape}")
    D = r.var("rob_D_opt", (ldim,))
    _same_length("rob_level", lev, "rob_D_opt", D)
    fig, (a0, a1) = _new_figure(ncols=2)
    ref_level = _reference_level(r)
    published = paper_results(r.summary)
    paper_d = None if published is None or published.get("d_opt") is None else list(published["d_opt"])
    styles = (("tab:blue", "o"), ("tab:orange", "s"), ("tab:green", "^"), ("tab:purple", "D"))
    units = {v["units"] for v in dvars}
    # variables of different units (a stiffness near 1e5 N/m beside a damping near 700 N s/m)
    # share no scale: each is drawn as its place in its admissible range, which says too
    # whether it moves towards a bound
    ranges = design_ranges(r.summary) if len(units) > 1 else None
    if ranges is not None and len(ranges) != len(dvars):
        ranges = None
    for k, v in enumerate(dvars):
        colour, marker = styles[k % len(styles)]
        if ranges is None:
            a0.plot(lev, dopt[:, k], marker=marker, color=colour, label=v["name"])
        else:
            lo, hi = ranges[k]
            a0.plot(lev, (dopt[:, k] - lo) / (hi - lo), marker=marker, color=colour,
                    label=f"{v['name']} in [{_dvalue(lo)}, {_dvalue(hi)}] {_tex_units(v['units'])}")
        if paper_d is not None and len(paper_d) == len(dvars) and ranges is None:
            a0.plot(ref_level, paper_d[k], marker="X", ms=8, mfc=colour, mec="k", ls="none",
                    label=f"paper {v['name']} = {paper_d[k]:.0f} (level {ref_level:g})")
    # short enough for a half-width panel ("[-] (x nominal dispersion)" ran past the right edge)
    a0.set_xlabel("uncertainty level [x nominal dispersion]")
    if ranges is not None:
        a0.set_ylim(-0.05, 1.05)
        a0.set_ylabel("optimal design, place in its range [-]")
    else:
        a0.set_ylabel(f"optimal design [{_tex_units(units.pop()) if len(units) == 1 else 'own units'}]")
    a0.set_title("Optimum d_opt vs uncertainty level")
    errs = _err(r, "rob_D_opt", ldim, D)
    a1.errorbar(lev, D, yerr=errs, fmt="o-", color="tab:red", capsize=3, ms=4,
                label="D(d_opt at that level), 95 % CI")
    if r.has("rob_D_ref"):
        Dr = r.var("rob_D_ref", (ldim,))
        _same_length("rob_level", lev, "rob_D_ref", Dr)
        # dodged sideways so that the two error bars at one level stay apart
        dodge = 0.015 * (float(np.ptp(lev)) or 1.0)
        a1.errorbar(lev + dodge, Dr, yerr=_err(r, "rob_D_ref", ldim, Dr), fmt="s--", color="0.3", capsize=3, ms=4,
                    label=f"D(d_opt of level {ref_level:g}), 95 % CI")
    a1.set_xlabel("uncertainty level [x nominal dispersion]")
    a1.set_ylabel(f"cost D [{r.units('rob_D_opt', 'm$^2$/s$^4$')}]")
    a1.set_title("Cost at the optimum vs level")
    # one legend for both panels, below them: inside, "best" still covered a design's marker
    h0, l0 = a0.get_legend_handles_labels()
    h1, l1 = a1.get_legend_handles_labels()
    # three columns where they fit the width (about 100 characters at this size), else two
    fig.legend(h0 + h1, l0 + l1, loc="outside lower center", ncols=3 if 3 * max(map(len, l0 + l1)) <= 100 else 2)
    place = ("" if ranges is None else
             ", each variable as its place in its admissible range, 0 at the lower bound and 1 at the upper")
    cap = ("Robustness of the optimum to the level of uncertainty (every dispersion scaled by the level): "
           f"the optimal design at each level (left{place}), and the cost there with its 95 % confidence interval, "
           f"beside the cost of the level-{ref_level:g} optimum evaluated at each level (right).")
    return fig, cap


def _reference_level(r: _Results) -> float:
    rob = r.summary.get("robustness")
    if isinstance(rob, Mapping):
        try:
            v = float(rob.get("reference_level", 1.0))
            if math.isfinite(v):
                return v
        except (TypeError, ValueError):
            pass
    return 1.0


def _err(r: _Results, name: str, ldim: str, mid: np.ndarray) -> np.ndarray | None:
    if not (r.has(f"{name}_lo") and r.has(f"{name}_hi")):
        return None
    lo = r.var(f"{name}_lo", (ldim,))
    hi = r.var(f"{name}_hi", (ldim,))
    # errorbar refuses negative lengths; a CI that excludes its estimate is drawn as touching it
    return np.vstack([np.clip(mid - lo, 0.0, None), np.clip(hi - mid, 0.0, None)])


#: The figures, in report order. ``requires`` are the study.nc variables without which a figure is skipped.
_SPECS: tuple[_Spec, ...] = (
    _Spec("fig2_road_psd", "Road elevation PSD", "Fig. 2",
          ("road_f", "road_psd_target", "road_psd_estimate"), _fig2_road_psd),
    _Spec("fig3_road_realisation", "Road realisation", "Fig. 3", ("road_t", "road_z"), _fig3_road_realisation),
    _Spec("fig4_acc_psd", "Seat acceleration PSDs", "Fig. 4", ("acc_f", "acc_psd_init", "acc_psd_opt"),
          _fig4_acc_psd),
    _Spec("fig5_weighting", "Wk weighting", "Fig. 5", ("weight_f", "weight_wk"), _fig5_weighting),
    _Spec("fig6_cost_map", "Cost map", "Fig. 6", ("map_D",), _fig6_cost_map),
    _Spec("cost_decomposition", "Cost decomposition", None, ("map_var", "map_bias2"),
          _cost_decomposition),
    _Spec("fig7_pdfs", "PDFs of the performance components", "Fig. 7", ("G_init", "G_opt"), _fig7_pdfs),
    _Spec("convergence_D", "Convergence of D", None, ("conv_n", "conv_D_init", "conv_D_opt"), _fig_convergence),
    _Spec("robustness", "Robustness to the uncertainty level", None,
          ("rob_level", "rob_d_opt", "rob_D_opt"), _fig_robustness),
)

#: Names of every figure :func:`make_figures` can draw, in report order.
FIGURE_NAMES: tuple[str, ...] = tuple(s.name for s in _SPECS)
#: Figure name -> (short title, the paper's figure it reproduces or None).
FIGURE_TITLES: dict[str, tuple[str, str | None]] = {s.name: (s.title, s.paper) for s in _SPECS}


def _case_title(name: str, r: _Results) -> str:
    """A figure's short title for this study: :data:`FIGURE_TITLES`' (the reference study's)
    where the study compares with the paper, else one that does not name the vehicle (a machine
    on a vibrating floor has no seat, and a tabulated input PSD no road)."""
    if paper_results(r.summary) is not None:
        return FIGURE_TITLES[name][0]
    road = r.speed() is not None
    return {"fig2_road_psd": "Road elevation PSD" if road else "Input PSD",
            "fig3_road_realisation": "Road realisation" if road else "Input realisation",
            "fig4_acc_psd": "PSDs of the performance components"}.get(name, FIGURE_TITLES[name][0])


# --------------------------------------------------------------------------- entry points


def _check_out_dir(out_dir: Any) -> Path:
    try:
        out = Path(out_dir)
    except TypeError:
        raise InputError(f"`out_dir` must be a path to a results directory, got {out_dir!r}") from None
    if not out.is_dir():
        raise InputError(f"`out_dir` must be an existing results directory, got {str(out)!r}")
    return out


def load_results(out_dir: str | Path) -> tuple[dict[str, Any], Any]:
    """Read a results directory: the parsed ``summary.json`` and the loaded ``study.nc``.

    Parameters
    ----------
    out_dir : str or Path
        The study's results directory (the runner's OUT).

    Returns
    -------
    summary : dict
        The parsed ``summary.json``.
    ds : xarray.Dataset or None
        ``study.nc`` loaded into memory (the file is closed again), or None if there is none.
        netCDF-3 files are read with scipy, netCDF-4 (HDF5) files with h5netcdf.

    Raises
    ------
    InputError
        ``out_dir`` is not a directory, its ``summary.json`` is missing or not a JSON object, or
        its ``study.nc`` is not a netCDF file that can be read here.
    """
    out = _check_out_dir(out_dir)
    path = out / "summary.json"
    if not path.is_file():
        raise InputError(f"`out_dir` must hold the study's summary.json, got {str(out)!r} without it")
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"`out_dir`/summary.json must be valid JSON, got {str(path)!r}: {exc}") from None
    if not isinstance(summary, dict):
        raise InputError(f"`out_dir`/summary.json must hold a JSON object, got {type(summary).__name__}")
    nc = out / "study.nc"
    return summary, (_open_study(nc) if nc.is_file() else None)


def _open_study(path: Path) -> Any:
    """Load study.nc whichever netCDF flavour it is.

    The contract names h5netcdf (netCDF-4/HDF5), but h5netcdf no longer installs h5py, so a
    runner may write netCDF-3 through scipy as the results store does; the file's magic bytes
    say which engine reads it.
    """
    import xarray as xr

    with open(path, "rb") as fh:
        magic = fh.read(8)
    if magic.startswith(b"CDF"):
        engine = "scipy"
    elif magic.startswith(b"\x89HDF"):
        engine = "h5netcdf"
    else:
        raise InputError(f"`out_dir`/study.nc must be a netCDF-3 or netCDF-4 file, got {str(path)!r} "
                         f"starting with {magic!r}")
    try:
        with xr.open_dataset(path, engine=engine) as opened:
            return opened.load()
    except ImportError as exc:
        raise InputError(f"`out_dir`/study.nc is netCDF-4 (HDF5) and needs h5py to be read: {exc}") from None
    except (OSError, ValueError, TypeError) as exc:  # truncated or corrupt file
        raise InputError(f"`out_dir`/study.nc could not be read ({engine}), got {str(path)!r}: {exc}") from None


def _check_formats(formats: Any) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = (formats,)
    try:
        fmts = tuple(str(f).lower().lstrip(".") for f in formats)
    except TypeError:
        raise InputError(f"`formats` must be a sequence of file formats from {_FORMATS}, got {formats!r}") from None
    bad = [f for f in fmts if f not in _FORMATS]
    if not fmts or bad:
        raise InputError(f"`formats` must be a non-empty sequence of formats from {_FORMATS}, got {formats!r}")
    return tuple(dict.fromkeys(fmts))


def _save(fig: Figure, fig_dir: Path, name: str, formats: Iterable[str]) -> list[Path]:
    # Lay the figure out once and freeze it: constrained layout would otherwise redo its
    # iterative solve in every savefig, about half the cost of a figure.
    for ax in fig.axes:
        _rasterise_long(ax)
    fig.draw_without_rendering()
    fig.set_layout_engine("none")
    paths = []
    for fmt in formats:
        path = fig_dir / f"{name}.{fmt}"
        # no creation date in the PDF/SVG: a redrawn figure of the same study is the same file
        meta = {"CreationDate": None} if fmt == "pdf" else ({"Date": None} if fmt == "svg" else None)
        # atomically: a failed write (disk full) leaves the previous figure, and says which
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, dpi=_DPI, metadata=meta)
        paths.append(path)
    return paths


def make_figures(out_dir: str | Path, *, formats: Iterable[str] = _DEFAULT_FORMATS) -> FigureFiles:
    """Draw every figure of a finished study into ``out_dir/figures/``.

    Parameters
    ----------
    out_dir : str or Path
        The study's results directory, holding ``summary.json`` and ``study.nc`` as the study
        runner writes them (the results-directory contract).
    formats : iterable of str, default ("png", "pdf", "svg")
        File formats to write, each of "png", "pdf", "svg". The report embeds the SVG files in
        its page (the PNG where no SVG was drawn) and links the others.

    Returns
    -------
    FigureFiles
        A dict, figure name -> list of files written (one per format), with an empty list for
        a skipped figure; its ``skipped`` attribute maps each skipped figure to the reason and
        ``captions`` each drawn figure to its caption. Both are also written to
        ``figures/index.json``.

    Raises
    ------
    InputError
        ``out_dir`` is not a results directory (no ``summary.json``), or ``formats`` is empty or
        names an unknown format.

    Notes
    -----
    The figures, in :data:`FIGURE_NAMES` order: ``fig2_road_psd`` (road PSD, periodogram of one
    realisation against the ISO 8608 target), ``fig3_road_realisation`` (the record and its
    zoom on [0, 5] s), ``fig4_acc_psd`` (mean PSDs of the performance components, a panel each, up
    to six: the seat accelerations at P1 and P2 on the reference study; time and frequency domain,
    at d_init and d_opt; to 20 Hz, or past the end of the excitation's PSD when that is higher),
    ``fig5_weighting`` (ISO 2631-1 Wk),
    ``fig6_cost_map`` (filled contours of D(d3, d5) with d_init, d_opt and the paper's optimum),
    ``cost_decomposition`` (its variance and bias parts, Eq. 6), ``fig7_pdfs`` (kernel densities
    of G1 and G2, d_init dashed, d_opt solid, time-domain samples as rug marks),
    ``convergence_D`` (running D with its 95 % CI against N) and ``robustness`` (d_opt and its
    cost against the uncertainty level). ``figN`` reproduces the paper's Fig. N.

    A figure is skipped, with its reason, when a variable it needs is not in ``study.nc`` (or
    there is no ``study.nc``) or does not have the contract's dimensions; the other figures are
    drawn all the same. Densities are Gaussian kernel estimates with Scott's bandwidth
    (:class:`scipy.stats.gaussian_kde`); failed samples (non-finite G) are left out of them.

    References
    ----------
    .. [1] "Robust design in multibody dynamics - application to vehicle ride-comfort
       optimization", section 5 and Figs. 2-7.

    Examples
    --------
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> import numpy as np, xarray as xr
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = Path(tmp)
    ...     _ = (out / "summary.json").write_text(json.dumps({"V": 6.0}))
    ...     f = np.geomspace(0.1, 100.0, 200)
    ...     ds = xr.Dataset({"weight_f": ("f_w", f), "weight_wk": ("f_w", 1.0 / (1.0 + f / 8.0))})
    ...     ds.to_netcdf(out / "study.nc", engine="scipy")
    ...     files = make_figures(out, formats=("png",))
    ...     print([p.name for p in files["fig5_weighting"]], len(files.skipped))
    ['fig5_weighting.png'] 8
    """
    fmts = _check_formats(formats)
    summary, ds = load_results(out_dir)
    fig_dir = Path(out_dir) / "figures"
    fig_dir.mkdir(exist_ok=True)
    results = _Results(summary, ds)
    written: dict[str, list[Path]] = {}
    skipped: dict[str, str] = {}
    captions: dict[str, str] = {}
    with mpl.rc_context(_RC):
        for spec in _SPECS:
            missing = [v for v in spec.requires if not results.has(v)]
            if ds is None:
                skipped[spec.name] = "study.nc is not in the results directory"
            elif missing:
                skipped[spec.name] = "study.nc has no " + ", ".join(f"`{m}`" for m in missing)
            else:
                try:
                    fig, caption = spec.draw(results)
                except _Skip as exc:
                    skipped[spec.name] = str(exc)
                else:
                    written[spec.name] = _save(fig, fig_dir, spec.name, fmts)
                    captions[spec.name] = caption
                    continue
            written[spec.name] = []
            for fmt in fmts:  # a stale file from an earlier run would contradict the note
                (fig_dir / f"{spec.name}.{fmt}").unlink(missing_ok=True)
    paper = paper_results(summary) is not None
    index = {
        "figures": {
            name: {
                "title": _case_title(name, results),
                "paper": FIGURE_TITLES[name][1] if paper else None,
                "caption": captions.get(name),
                "files": [p.name for p in written[name]],
            }
            for name in FIGURE_NAMES
        },
        "skipped": skipped,
    }
    (fig_dir / _INDEX).write_text(json.dumps(index, indent=2), encoding="utf-8")
    return FigureFiles(written, skipped=skipped, captions=captions)
