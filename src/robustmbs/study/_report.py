"""The study report: one self-contained HTML page from a results directory.

The page opens with a short summary (the answer, the confidence in it, the comparison with
the paper where there is one); the details follow, each folded in a ``<details>`` block. It
embeds every figure as inline SVG (crisp at any zoom; a base64 PNG where no SVG was drawn)
and links the other formats; its tables sort by a click on a column head (a few lines of
inline script, no library). It opens anywhere, offline, sent by mail: no network, no external
style sheet or script. Every piece of text taken from the results is escaped with
:func:`html.escape`.

Its numbers come from ``summary.json`` (the runner's estimates with their confidence
intervals) and, for what the summary lacks, from ``study.nc``; the paper's values from the
summary's ``paper`` entry, else from :data:`PAPER_RESULTS`.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robustmbs._files import write_text
from robustmbs.study._figures import (
    FIGURE_NAMES,
    FIGURE_TITLES,
    bounds_reached,
    design_variables,
    load_results,
    make_figures,
    paper_results,
    performance_components,
)
from robustmbs.study._paper import PAPER, PAPER_TITLE

__all__ = ["PAPER_RESULTS", "write_report"]

#: The paper's published results (paper.txt section 5.3: Fig. 6 for d_opt, Table 1 for the
#: statistics of G), used where summary.json does not carry them.
PAPER_RESULTS = PAPER  # the public name of the report module for the paper values


_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; color: #1d1d1f;
       max-width: 62rem; margin: 2rem auto; padding: 0 1rem; line-height: 1.45; }
h1 { font-size: 1.6rem; margin-bottom: 0.2rem; }
h2 { font-size: 1.2rem; margin-top: 2.2rem; border-bottom: 1px solid #ccc; padding-bottom: 0.2rem; }
h3 { font-size: 1.0rem; margin-top: 1.4rem; }
p.sub { color: #555; margin-top: 0; }
table { border-collapse: collapse; margin: 0.6rem 0 1rem 0; font-size: 0.88rem; }
th, td { border: 1px solid #d0d0d0; padding: 0.25rem 0.55rem; text-align: left; vertical-align: top;
         overflow-wrap: anywhere; }
th { background: #f2f4f7; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
table.kv td:first-child { color: #444; white-space: nowrap; }
.ok { color: #17663a; font-weight: 600; }
.warn { color: #9a3412; font-weight: 600; }
.box { background: #f7f9fc; border: 1px solid #d7dee8; border-radius: 6px; padding: 0.6rem 1rem; }
figure { margin: 1.2rem 0 2rem 0; }
figure img, figure svg { width: 100%; max-width: 960px; height: auto; border: 1px solid #e3e3e3; display: block; }
details { margin: 0.8rem 0; border-top: 1px solid #ccc; padding-top: 0.3rem; }
details > summary { cursor: pointer; font-size: 1.15rem; font-weight: 600; padding: 0.3rem 0; }
details[open] > summary { margin-bottom: 0.4rem; }
table.sortable th { cursor: pointer; user-select: none; }
table.sortable th[aria-sort="ascending"]::after { content: " \\25B2"; font-size: 0.7em; }
table.sortable th[aria-sort="descending"]::after { content: " \\25BC"; font-size: 0.7em; }
.answer { font-size: 1.05rem; }
figcaption { font-size: 0.88rem; color: #333; margin-top: 0.3rem; }
.note { font-size: 0.85rem; color: #555; }
code { background: #f2f2f2; padding: 0 0.2rem; border-radius: 3px; }
"""

#: Sorts a table by the clicked column: numbers by value (the first number in the cell, so an
#: interval sorts by its lower end), other cells as text; "n/a" last. No library, no network.
_JS = r"""
document.querySelectorAll("table.sortable").forEach(function (table) {
  var heads = table.tHead ? table.tHead.rows[0].cells : [];
  Array.prototype.forEach.call(heads, function (th, col) {
    th.title = "sort by this column";
    th.addEventListener("click", function () {
      var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
      var dir = th.getAttribute("aria-sort") === "ascending" ? -1 : 1;
      Array.prototype.forEach.call(heads, function (h) { h.removeAttribute("aria-sort"); });
      th.setAttribute("aria-sort", dir > 0 ? "ascending" : "descending");
      function key(row) {
        var t = row.cells[col] ? row.cells[col].textContent.trim() : "";
        var m = t.replace(/\u2212/g, "-").match(/[-+]?\d*\.?\d+(?:e[-+]?\d+)?/i);
        return m && /^[\[(±+\-\d.]/.test(t) ? parseFloat(m[0]) : (t === "n/a" ? null : t.toLowerCase());
      }
      rows.sort(function (a, b) {
        var x = key(a), y = key(b);
        if (x === null || y === null) { return x === y ? 0 : (x === null ? 1 : -1); }
        if (typeof x === typeof y) { return (x < y ? -1 : x > y ? 1 : 0) * dir; }
        return (typeof x === "number" ? -1 : 1) * dir;
      });
      rows.forEach(function (r) { body.appendChild(r); });
    });
  });
});
"""


def _stats(s: Mapping[str, Any]) -> list[tuple[str, str, int | None, str]]:
    """(label, summary key, component index, units) of every statistic of Table 1, from the case."""
    comps = performance_components(s)
    out: list[tuple[str, str, int | None, str]] = []
    for i, c in enumerate(comps):
        out.append((f"mean {c['name']}", "mean_G", i, _units(c["units"])))
    for i, c in enumerate(comps):
        out.append((f"variance {c['name']}", "var_G", i, _units(c["units"], squared=True)))
    units = {c["units"] for c in comps}
    out.append(("D = E{‖g − g*‖²}", "D", None, _units(units.pop(), squared=True) if len(units) == 1 else "-"))
    return out


_SUPERSCRIPTS = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def _units(u: str, *, squared: bool = False) -> str:
    """'m/s^2' -> 'm/s²'; ``squared``: the units of a variance, 'm²/s⁴'."""
    import re

    if squared:
        u = re.sub(r"([A-Za-z]+)(?:\^(-?\d+))?", lambda m: f"{m.group(1)}^{2 * int(m.group(2) or 1)}", u)
    return re.sub(r"\^\(?(-?\d+)\)?", lambda m: m.group(1).translate(_SUPERSCRIPTS), u)


class _Html(str):
    """Markup already escaped: cells and blocks of this type are inserted as they are."""


# --------------------------------------------------------------------------- formatting


def _e(x: Any) -> str:
    return x if isinstance(x, _Html) else html.escape(str(x))


def _float(x: Any) -> float | None:
    if isinstance(x, bool) or x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _num(x: Any, sig: int = 3, *, zeros: bool = True) -> str:
    """A number to ``sig`` significant digits; "n/a" for what is missing or not finite.

    ``zeros`` keeps significant trailing zeros (an estimate 1.50 is not 1.5); settings echoed
    from the study file are shown as given (0.82, not 0.8200).
    """
    v = _float(x)
    if v is None:
        return "n/a"
    if v != 0 and (abs(v) >= 1e5 or abs(v) < 1e-3):
        return f"{v:.{sig - 1}e}"
    return f"{v:#.{sig}g}".rstrip(".") if zeros else f"{v:.{sig}g}"


def _pct(fraction: float) -> str:
    p = 100.0 * fraction
    return f"{p:.2g} %" if abs(p) < 100 else f"{p:.0f} %"


def _ci(ci: Any) -> str:
    pair = _pair(ci)
    return "n/a" if pair is None else f"[{_num(pair[0])}, {_num(pair[1])}]"


def _pair(x: Any) -> tuple[float, float] | None:
    if isinstance(x, (list, tuple)) and len(x) == 2:
        a, b = _float(x[0]), _float(x[1])
        if a is not None and b is not None:
            return a, b
    return None


def _vector(x: Any) -> list[float] | None:
    if isinstance(x, (list, tuple)) and x:
        v = [_float(e) for e in x]
        if all(e is not None for e in v):
            return v  # type: ignore[return-value]
    return None


def _dvalue(x: float) -> str:
    """One design value: whole units from 100 up (a stiffness of 100000 N/m, not 1.00e+05), three
    significant digits below."""
    return f"{x:.0f}" if abs(x) >= 100 else _num(x, 3, zeros=False)


def _design(d: Any, units: str = "N s/m") -> str:
    """'(532, 586) N s/m' for any number of components; "n/a" where missing."""
    v = _vector(d)
    if v is None:
        return "n/a"
    return "(" + ", ".join(_dvalue(x) for x in v) + f") {units}"


def _value(x: Any) -> str:
    """Any JSON value as short text; a mapping as ``{key: value, ...}`` (where :func:`_kv`
    nests no deeper table)."""
    if isinstance(x, bool):
        return "yes" if x else "no"
    if x is None:
        return "n/a"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, float):
        return _num(x, 6, zeros=False)
    if isinstance(x, (list, tuple)):
        if len(x) > 12:
            return f"[{', '.join(_value(v) for v in x[:12])}, ... ({len(x)} values)]"
        return "[" + ", ".join(_value(v) for v in x) + "]"
    if isinstance(x, Mapping):  # deeper than _kv nests: "{key: value, ...}" in the same words
        return "{" + ", ".join(f"{k}: {_value(v)}" for k, v in x.items()) + "}"
    return str(x)


def _table(head: Sequence[Any], rows: Iterable[Sequence[Any]], *, cls: str = "sortable") -> str:
    out = [f'<table{f" class={chr(34)}{cls}{chr(34)}" if cls else ""}>', "<thead><tr>"]
    out += [f"<th>{_e(h)}</th>" for h in head]
    out.append("</tr></thead><tbody>")
    for row in rows:
        out.append("<tr>")
        for cell in row:
            numeric = not isinstance(cell, _Html) and _looks_numeric(str(cell))
            out.append(f'<td class="num">{_e(cell)}</td>' if numeric else f"<td>{_e(cell)}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _looks_numeric(s: str) -> bool:
    # right-aligned cells: numbers, intervals, signed differences, "n/a"
    return s == "n/a" or s[:1] in set("0123456789-+[±")


def _kv(mapping: Any, *, depth: int = 0) -> str:
    """A mapping as a two-column table, nested mappings (and lists of them: a case's design
    variables, its performance components) as nested tables."""
    if not isinstance(mapping, Mapping) or not mapping:
        return f"<p class='note'>{_e(_value(mapping)) if mapping not in (None, {}) else 'not reported'}</p>"
    rows = []
    for k, v in mapping.items():
        if isinstance(v, Mapping) and depth < 3:
            rows.append((str(k), _Html(_kv(v, depth=depth + 1))))
        elif (isinstance(v, (list, tuple)) and v and all(isinstance(x, Mapping) for x in v) and depth < 3):
            # one nested table per item: as text, a list of mappings was one line of Python
            # reprs wide enough to push every value of the table out of the page
            rows.append((str(k), _Html("".join(_kv(x, depth=depth + 1) for x in v))))
        else:
            rows.append((str(k), _value(v)))
    return _table(("item", "value"), rows, cls="kv")


def _flag(ok: bool | None, yes: str, no: str) -> _Html:
    if ok is None:
        return _Html("n/a")
    return _Html(f'<span class="ok">{_e(yes)}</span>' if ok else f'<span class="warn">{_e(no)}</span>')


# --------------------------------------------------------------------------- reading the summary


def _block(summary: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    b = summary.get(key)
    return b if isinstance(b, Mapping) else {}


def _stat(block: Mapping[str, Any], key: str, i: int | None) -> tuple[float | None, tuple[float, float] | None]:
    """(value, 95 % CI) of one statistic of a design block; None where the study did not report it."""
    v, ci = block.get(key), block.get(f"{key}_ci")
    if i is not None:
        v = v[i] if isinstance(v, list) and len(v) > i else None
        ci = ci[i] if isinstance(ci, list) and len(ci) > i else None
    return _float(v), _pair(ci)


_SYNONYMS = {"init": ("init", "initial", "d_init"), "opt": ("opt", "optimal", "d_opt")}


def _paper_stat(paper: Mapping[str, Any] | None, design: str, key: str, i: int) -> float | None:
    """The paper's value from its results (summary["paper"] in the runner's layout)."""
    if paper is None:
        return None
    for name in _SYNONYMS[design]:
        block = paper.get(name)
        if isinstance(block, Mapping):
            v = block.get(key)
            if isinstance(v, list) and len(v) > i and _float(v[i]) is not None:
                return _float(v[i])
    return None


def _paper_D(paper: Mapping[str, Any] | None, design: str, target: list[float] | None) -> float | None:
    """D implied by the paper's Table 1, sum(var) + ||mean - g*||², Eq. (6)."""
    if target is None or paper is None:
        return None
    m = [_paper_stat(paper, design, "mean_G", i) for i in range(len(target))]
    v = [_paper_stat(paper, design, "var_G", i) for i in range(len(target))]
    if any(x is None for x in (*m, *v)):
        return None
    return float(sum(v) + sum((mi - ti) ** 2 for mi, ti in zip(m, target, strict=True)))


def _in(ci: tuple[float, float] | None, x: float | None) -> bool | None:
    if ci is None or x is None:
        return None
    return ci[0] <= x <= ci[1]


def _rel(a: float | None, b: float | None) -> str:
    if a is None or b is None or b == 0:
        return "n/a"
    return f"{100.0 * (a / b - 1.0):+.1f} %"


# --------------------------------------------------------------------------- sections


def _dunits(s: Mapping[str, Any]) -> str:
    units = {v["units"] for v in design_variables(s)}
    return units.pop() if len(units) == 1 else ""


def _names(s: Mapping[str, Any]) -> str:
    return ", ".join(v["name"] for v in design_variables(s))


def _section_summary(s: Mapping[str, Any]) -> str:
    """The answer, the confidence in it and the comparison with the paper, in a few lines."""
    init, opt = _block(s, "init"), _block(s, "opt")
    paper = paper_results(s)
    D0, D0ci = _stat(init, "D", None)
    D1, D1ci = _stat(opt, "D", None)
    dist = s.get("distinguishable")
    verdict = (f"resolved by the Monte Carlo: {_DISTINGUISHABLE}" if dist is True else
               f"not resolved at this Monte Carlo budget: not every neighbour differs from it by more than "
               f"the error ({_neighbours(s)})" if dist is False else
               "distinguishability not reported")
    lower = _lower(D0ci, D1ci)
    better = ("lower than at d_init beyond the Monte Carlo error" if lower else
              "not lower than at d_init beyond the Monte Carlo error" if lower is False else "")
    units = _dunits(s)
    answer = (f"<p class='answer'><b>Optimal design ({_e(_names(s))}) = {_e(_design(s.get('d_opt'), units))}</b>"
              f", from d_init = {_e(_design(s.get('d_init'), units))}: the cost falls from "
              f"D(d_init) = {_e(_num(D0))} {_e(_ci(D0ci))} to D(d_opt) = {_e(_num(D1))} {_e(_ci(D1ci))} "
              f"({_e(_rel(D1, D0))}).</p>")
    items = [
        f"Cost at the optimum {better} (95 % confidence intervals)." if better else
        "The cost intervals are not reported.",
        f"The optimum is {verdict}.",
    ]
    if paper is not None:
        items.append(f"The paper's optimum is {_design(paper.get('d_opt'), units)}; at its designs the paper's "
                     "Table 1 values are compared with the computed intervals below.")
        hits = [(_in(_stat(_block(s, d), k, i)[1], _paper_stat(paper, d, k, i)))
                for d in ("init", "opt") for _, k, i, _ in _stats(s) if i is not None]
        known = [h for h in hits if h is not None]
        if known:
            items.append(f"{sum(known)} of {len(known)} of the paper's Table 1 values lie in the computed 95 % "
                         "intervals.")
    for b in bounds_reached(s):
        items.append(f"{b['name']} is at its {b['bound']} bound ({_dvalue(float(b['value']))} {b['units']}): "
                     "the optimum lies on the edge of the admissible designs, and a wider range may lower D "
                     "further.")
    if _float(s.get("V")) is not None:
        items.append(f"Speed V = {_num(s.get('V'), 4)} m/s; seed {_value(s.get('seed'))}.")
    return (f'<div class="box" id="summary">{answer}<ul>' + "".join(f"<li>{_e(i)}</li>" for i in items)
            + "</ul></div>")


_DISTINGUISHABLE = ("D(d_opt) differs from D at every neighbouring design by more than the paired (common "
                    "random numbers) confidence interval of the difference")


def _neighbours(s: Mapping[str, Any]) -> str:
    step = _float(_block(s, "optimisation").get("neighbour_step"))
    return "neighbours of d_opt" if step is None else f"neighbours at ± {_pct(step)} of the box"


def _lower(D0ci: tuple[float, float] | None, D1ci: tuple[float, float] | None) -> bool | None:
    """Whether D(d_opt) lies below D(d_init) with disjoint intervals (None if either is missing)."""
    return None if D0ci is None or D1ci is None else D1ci[1] < D0ci[0]


def _section_settings(s: Mapping[str, Any]) -> str:
    init, itime = _block(s, "init"), _block(s, "init_time")
    rows = [
        ("speed V", f"{_num(s.get('V'), 5)} m/s"),
        ("seed", _value(s.get("seed"))),
        (f"initial design d_init ({_names(s)})", _design(s.get("d_init"), _dunits(s))),
        ("target g*", f"{_value(s.get('target'))} {_stats(s)[0][3]}"),
        ("Monte Carlo solver (Table 1, cost map, optimisation)", _value(init.get("solver", "n/a"))),
        ("verification solver", _value(itime.get("solver", "n/a"))),
        ("samples per design (Monte Carlo / verification)",
         f"{_value(init.get('n_samples'))} / {_value(itime.get('n_samples'))}"),
        ("Table 1's sampler (frequency path)", _sampler(init)),
    ]
    if "level" in s:
        rows.append(("uncertainty level", _value(s.get("level"))))
    rows.append(("budget of every stage", _Html('<a href="#budget">Budget and optimiser</a> (below)')))
    out = [_table(("setting", "value"), rows, cls="kv")]
    if s.get("V_calibration") is not None:
        out.append("<h3>How V was calibrated</h3>")
        out.append("<p class='note'>The speed is the model's one calibrated value (REFERENCE_VEHICLE.md): chosen "
                   "so that G1 at d_init matches the paper's Table 1; everything else is a prediction.</p>")
        out.append(_kv(s.get("V_calibration")))
    return "".join(out)


def _sampler(col: Mapping[str, Any]) -> str:
    """How a frequency column's samples were drawn and where its intervals come from."""
    kind = col.get("sampler", "mc")
    if kind == "mc":
        return "Monte Carlo (independent samples; intervals from the samples)"
    name = {"sobol": "scrambled Sobol'", "lhs": "Latin hypercube"}.get(str(kind), str(kind))
    r, m = col.get("replicates"), col.get("n_per_replicate")
    return (f"{name}, {_value(r)} independent replicates of {_value(m)} points (intervals: Student t over the "
            "replicates' estimates, never the independent-sample formula)")


def _section_budget(s: Mapping[str, Any]) -> str:
    budget = s.get("budget")
    if isinstance(budget, Mapping) and isinstance(budget.get("time_record"), Mapping):
        # the budget's own time_* overrides, unset, read "n/a" beside the record that ran (the
        # [time] table's values): time_record alone says what the time-domain stage used
        budget = {k: v for k, v in budget.items()
                  if not (k in ("time_duration", "time_dt", "time_transient") and v is None)}
    out = ["<p class='note'>What each stage spent (samples, grid, records), as the runner reports it; "
           "time_record: the time-domain stage's records.</p>", _kv(budget)]
    if isinstance(s.get("optimisation"), Mapping):
        out.append("<h3>Optimisation</h3>")
        out.append(_kv(s["optimisation"]))
    if isinstance(s.get("config"), Mapping):
        # <details> folds the long study file away without any script
        out.append("<details><summary>The full study configuration</summary>")
        out.append(_kv(s["config"]))
        out.append("</details>")
    return "".join(out)


def _target(s: Mapping[str, Any]) -> list[float] | None:
    n_g = len(performance_components(s))
    t = _vector(s.get("target", [0.0] * n_g))
    return t if t is not None and len(t) == n_g else None


def _section_table1(s: Mapping[str, Any]) -> str:
    init, opt, paper = _block(s, "init"), _block(s, "opt"), paper_results(s)
    target = _target(s)
    rows = []
    for label, key, i, unit in _stats(s):
        row: list[Any] = [f"{label} [{unit}]"]
        for design, block in (("init", init), ("opt", opt)):
            v, ci = _stat(block, key, i)
            row += [_num(v), _ci(ci)]
            if paper is not None:
                pv = _paper_D(paper, design, target) if i is None else _paper_stat(paper, design, key, i)
                row += [_num(pv, 2 if i is not None else 3), _flag(_in(ci, pv), "yes", "no")]
        rows.append(row)
    if paper is not None:
        head = ("quantity", "initial: computed", "95 % CI", "paper", "paper in CI?",
                "optimal: computed", "95 % CI", "paper", "paper in CI?")
    else:
        head = ("quantity", "initial: computed", "95 % CI", "optimal: computed", "95 % CI")
    comps = " + ".join(f"var {c['name']}" for c in performance_components(s))
    note = ("<p class='note'>Computed: frequency-domain Monte Carlo (the study's solver for Table 1); samples: "
            + _e(_sampler(init)) + "."
            + (f" The paper's D is not published: it is derived from its Table 1 as {_e(comps)} + ‖mean g − g*‖², "
               "Eq. (6). The paper's values carry two significant digits." if paper is not None else "")
            + "</p>")
    return _table(head, rows) + note


def _section_optimum(s: Mapping[str, Any]) -> str:
    paper = paper_results(s)
    d, di = _vector(s.get("d_opt")), _vector(s.get("d_init"))
    dp = None if paper is None else _vector(paper.get("d_opt"))
    rows = []
    for k, v in enumerate(design_variables(s)):
        name = f"{v['name']} ({v['description']})" if v["description"] else v["name"]
        row: list[Any] = [f"{name} [{v['units']}]", "n/a" if di is None or k >= len(di) else _value(di[k]),
                          "n/a" if d is None or k >= len(d) else _value(d[k])]
        if paper is not None:
            pk = None if dp is None or k >= len(dp) else dp[k]
            row += ["n/a" if pk is None else _value(pk), _rel(None if d is None or k >= len(d) else d[k], pk)]
        rows.append(row)
    head = ("component", "initial", "computed optimum") + (("paper optimum", "computed vs paper")
                                                           if paper is not None else ())
    out = [_table(head, rows)]
    D0, D0ci = _stat(_block(s, "init"), "D", None)
    D1, D1ci = _stat(_block(s, "opt"), "D", None)
    gap = _lower(D0ci, D1ci)
    rows = [("D(d_init)", _num(D0), _ci(D0ci)), ("D(d_opt)", _num(D1), _ci(D1ci)),
            ("reduction D(d_opt)/D(d_init) − 1", _rel(D1, D0), "")]
    out.append(_table((f"cost [{_stats(s)[-1][3]}]", "estimate", "95 % CI"), rows))
    dist = s.get("distinguishable")
    out.append(f"<p>D(d_opt) below D(d_init), the two intervals disjoint: {_flag(gap, 'yes', 'no')}.<br>"
               f"Optimum distinguishable, {_e(_DISTINGUISHABLE)} ({_e(_neighbours(s))}): "
               f"{_flag(dist if isinstance(dist, bool) else None, 'yes', 'no')}.</p>")
    return "".join(out)


def _section_time_vs_frequency(s: Mapping[str, Any]) -> str:
    rows = []
    for design, label in (("init", "d_init"), ("opt", "d_opt")):
        fb, tb = _block(s, design), _block(s, f"{design}_time")
        for name, key, i, unit in _stats(s):
            fv, fci = _stat(fb, key, i)
            tv, tci = _stat(tb, key, i)
            overlap = None if fci is None or tci is None else (fci[0] <= tci[1] and tci[0] <= fci[1])
            rows.append((label, f"{name} [{unit}]", _num(fv), _ci(fci), _num(tv), _ci(tci), _rel(tv, fv),
                         _flag(overlap, "yes", "no")))
    f_solver = _block(s, "init").get("solver", "frequency")
    t_solver = _block(s, "init_time").get("solver", "time")
    out = [
        f"<p>Frequency path (solver <code>{_e(f_solver)}</code>: the model linearised about its static "
        "equilibrium, response PSD H S H* exactly) against the time path (solver "
        f"<code>{_e(t_solver)}</code>: the model integrated in time, PSD by periodogram, the paper's method). "
        "The time path has fewer samples, so its intervals are wider.</p>",
        _table(("design", "quantity", "frequency", "95 % CI", "time", "95 % CI", "time vs frequency",
                "CIs overlap?"), rows),
    ]
    agreement = s.get("time_vs_frequency")
    if isinstance(agreement, Mapping):
        out.append("<h3>Same-sample agreement</h3>")
        out.append(_kv(agreement))
    return "".join(out)


def _section_mc_errors(s: Mapping[str, Any]) -> str:
    rows = []
    for key, label in (("init", "d_init, frequency"), ("opt", "d_opt, frequency"),
                       ("init_time", "d_init, time"), ("opt_time", "d_opt, time")):
        b = _block(s, key)
        if not b:
            continue
        n, failed = b.get("n_samples"), b.get("n_failed")
        row: list[Any] = [label, _value(n), _flag(None if failed is None else failed == 0, _value(failed),
                                                 _value(failed))]
        for _, stat, i, _ in _stats(s):
            v, ci = _stat(b, stat, i)
            hw = None if v in (None, 0.0) or ci is None else 0.5 * (ci[1] - ci[0]) / abs(v)
            row.append("n/a" if hw is None else f"± {_pct(hw)}")
        rows.append(row)
    head = ("design, solver", "samples", "failed", *(label.replace("variance", "var") if i is not None else "D"
                                                     for label, _, i, _ in _stats(s)))
    return (_table(head, rows) + "<p class='note'>Half-width of each 95 % confidence interval relative to its "
            "estimate: the Monte Carlo error of the estimate (it shrinks as 1/√N). Failed samples are counted, "
            "not averaged in.</p>")


def _rob_from_summary(rob: Mapping[str, Any]) -> list[tuple[Any, ...]] | None:
    levels = rob.get("levels")
    if not isinstance(levels, list) or not levels:
        return None

    def at(key: str, k: int) -> Any:
        v = rob.get(key)
        return v[k] if isinstance(v, list) and len(v) > k else None

    return [(at("levels", k), at("d_opt", k), at("D_opt", k), at("D_opt_ci", k), at("D_ref", k), at("D_ref_ci", k))
            for k in range(len(levels))]


def _rob_from_dataset(ds: Any) -> list[tuple[Any, ...]] | None:
    if ds is None or not all(v in ds.variables for v in ("rob_level", "rob_d_opt", "rob_D_opt")):
        return None

    def col(name: str) -> list[Any]:
        return np.asarray(ds[name].values, dtype=float).tolist() if name in ds.variables else []

    lev, dopt, D = col("rob_level"), col("rob_d_opt"), col("rob_D_opt")
    lo, hi, R, Rlo, Rhi = (col(n) for n in ("rob_D_opt_lo", "rob_D_opt_hi", "rob_D_ref", "rob_D_ref_lo",
                                            "rob_D_ref_hi"))

    def get(a: list[Any], k: int) -> Any:
        return a[k] if len(a) > k else None

    return [(lev[k], get(dopt, k), get(D, k), [get(lo, k), get(hi, k)], get(R, k), [get(Rlo, k), get(Rhi, k)])
            for k in range(len(lev))]


def _section_robustness(s: Mapping[str, Any], ds: Any) -> str:
    rob = _block(s, "robustness")
    table = _rob_from_summary(rob) or _rob_from_dataset(ds)
    if not table:
        return "<p class='note'>The study did not run the robustness analysis.</p>"
    ref = rob.get("reference_level", 1.0)
    rows = []
    dvars = design_variables(s)
    for level, d, D, Dci, R, Rci in table:
        dd = _vector(d if isinstance(d, list) else [d])
        regret = None if _float(R) is None or _float(D) is None else _float(R) - _float(D)
        cells = ["n/a" if dd is None or k >= len(dd) else _value(dd[k]) for k in range(len(dvars))]
        rows.append((_value(level), *cells, _num(D), _ci(Dci), _num(R), _ci(Rci), _num(regret)))
    head = ("level", *(f"{v['name']} opt [{v['units']}]" for v in dvars), f"D(d_opt) [{_stats(s)[-1][3]}]",
            "95 % CI", f"D(level-{_value(ref)} optimum)", "95 % CI", "regret")
    return (_table(head, rows) + f"<p class='note'>Each level scales every dispersion of the uncertain "
            f"parameters (level {_e(_value(ref))} is the paper's). Regret: the cost of keeping the reference "
            "optimum at that level, minus the cost of that level's own optimum.</p>")


def _section_sensitivity(s: Mapping[str, Any]) -> str:
    """The Sobol indices of every component and of D at the design they were computed at."""
    sens = s.get("sensitivity")
    if not isinstance(sens, Mapping) or not isinstance(sens.get("indices"), Mapping) or not sens["indices"]:
        return "<p class='note'>The study did not run the sensitivity analysis (budget.sensitivity_samples = 0).</p>"
    # the design's own units where its variables share one (a stiffness beside a damping: none)
    out = [f"<p class='note'>Sobol indices at d ({_e(_names(s))}) = "
           f"{_e(_design(sens.get('design'), _dunits(s)).rstrip())} from "
           f"{_e(_value(sens.get('n')))} pick-freeze rows ({_e(_value(sens.get('n_failed', 0)))} failed; "
           f"{_e(str(sens.get('method', '')))}): the share of each component's variance due to a group of "
           "uncertain inputs alone (first-order) and with its interactions (total). An index whose "
           "interval is wide is not resolved by this many rows: raise budget.sensitivity_samples.</p>"]
    for name, groups in sens["indices"].items():
        if not isinstance(groups, Mapping):
            continue
        rows = []
        # an entry that is not a mapping (a damaged file) is a row of n/a, last
        entries = {g: e if isinstance(e, Mapping) else {} for g, e in groups.items()}
        for g, e in sorted(entries.items(), key=lambda kv: -(_float(kv[1].get("total")) or 0.0)):
            rows.append((str(g), _num(e.get("first")), _ci(e.get("first_ci")), _num(e.get("total")),
                         _ci(e.get("total_ci"))))
        title = f"{name} (the robust cost's integrand)" if name == "D" else str(name)
        out.append(f"<h3>{_e(title)}</h3>")
        out.append(_table(("group", "first-order", "95 % CI", "total", "95 % CI"), rows))
    return "".join(out)


def _section_timings(s: Mapping[str, Any]) -> str:
    t = s.get("timings_s")
    if not isinstance(t, Mapping) or not t:
        return "<p class='note'>No timings reported.</p>"
    stages = {str(k): _float(v) for k, v in t.items()}
    total = stages.pop("total", None)
    summed = sum(v for v in stages.values() if v is not None)
    total = total if total is not None else summed
    rows = [(k, _num(v, 4), "n/a" if v is None or not total else f"{100 * v / total:.1f} %")
            for k, v in stages.items()]
    rows.append((_Html("<b>total</b>"), _num(total, 4), "100 %"))
    return _table(("stage", "wall time [s]", "share"), rows)


def _section_figures(out: Path, index: Mapping[str, Any]) -> str:
    figs = index.get("figures", {}) if isinstance(index, Mapping) else {}
    skipped = index.get("skipped", {}) if isinstance(index, Mapping) else {}
    parts = []
    number = 0
    for name in FIGURE_NAMES:
        entry = figs.get(name, {}) if isinstance(figs, Mapping) else {}
        files = [str(f) for f in entry.get("files", [])] if isinstance(entry, Mapping) else []
        if name in skipped or not files:
            continue
        number += 1
        # the study's own title (index.json: a user's case has no seat), else the reference one
        title, paper = FIGURE_TITLES[name]
        title = str(entry.get("title") or title)
        paper = entry.get("paper", paper)
        # the caption says which of the paper's figures it reproduces
        caption = entry.get("caption") or (f"{title} (cf. the paper's {paper})." if paper else f"{title}.")
        # only the files the last drawing wrote (index.json): an SVG left by an earlier
        # make_figures in more formats would show an older figure than the PNG beside it
        drawn = {ext: out / "figures" / f"{name}.{ext}" for ext in ("png", "svg")
                 if f"{name}.{ext}" in files and (out / "figures" / f"{name}.{ext}").is_file()}
        links = " ".join(f'<a href="figures/{_e(f)}">{_e(Path(f).suffix[1:].upper())}</a>'
                         for f in files if not f.endswith(".svg") and (out / "figures" / f).is_file())
        inline = _inline_svg(drawn["svg"], title) if "svg" in drawn else None
        if inline is not None:
            img = inline
        elif "png" in drawn:
            png = drawn["png"]
            data = base64.b64encode(png.read_bytes()).decode("ascii")
            img = f'<img src="data:image/png;base64,{data}" alt="{_e(title)}" width="960">'
        else:
            img = "<p class='note'>No image was drawn for this figure.</p>"
        parts.append(f'<figure id="{_e(name)}">{img}<figcaption><b>Figure {number}. {_e(title)}.</b> '
                     f'{_e(caption)} {("Files: " + links) if links else ""}</figcaption></figure>')
    if skipped:
        parts.append("<h3>Figures not drawn</h3>")
        parts.append(_table(("figure", "reason"), [(k, v) for k, v in skipped.items()]))
    return "".join(parts) if parts else "<p class='note'>No figure was drawn.</p>"


def _inline_svg(path: Path, title: str) -> str | None:
    """The ``<svg>`` element of a matplotlib SVG file, ready to sit in the page (None if it is not one).

    The XML prolog and DOCTYPE go (they are not allowed inside HTML); a ``role`` and an
    ``aria-label`` make it an image with a name, like an ``<img alt>``.
    """
    text = path.read_text(encoding="utf-8", errors="replace")
    start = text.find("<svg")
    end = text.rfind("</svg>")
    if start < 0 or end < start:
        return None
    return text[start:start + 4] + f' role="img" aria-label="{_e(title)}"' + text[start + 4:end + 6]


def _section_files(out: Path, s: Mapping[str, Any]) -> str:
    names = ("summary.json", "study.nc", "table1.md", "table1.csv")
    links = [f'<a href="{n}">{n}</a>' for n in names if (out / n).is_file()]
    out_html = [f"<p>Results in this directory: {', '.join(links) or 'none found'}.</p>"]
    out_html.append("<h3>Versions</h3>")
    out_html.append(_kv(s.get("versions")))
    source = _block(s, "paper").get("source")
    out_html.append(f"<p class='note'>Paper: {_e(source or PAPER_TITLE)}.</p>")
    return "".join(out_html)


def _figure_index(out: Path) -> Mapping[str, Any]:
    path = out / "figures" / "index.json"
    if path.is_file():
        try:
            index = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            index = None
        if isinstance(index, Mapping):
            return index
    files = make_figures(out)
    return {
        "figures": {n: {"caption": files.captions.get(n), "files": [p.name for p in files[n]]} for n in files},
        "skipped": files.skipped,
    }


def write_report(out_dir: str | Path) -> Path:
    """Write ``report.html``, one self-contained page on a finished study, into ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        The study's results directory, holding ``summary.json`` (required), ``study.nc`` and
        the figures of :func:`make_figures` (drawn here first if ``figures/index.json`` is
        absent).

    Returns
    -------
    Path
        ``out_dir/report.html``.

    Raises
    ------
    InputError
        ``out_dir`` is not a results directory (no readable ``summary.json``).

    Notes
    -----
    Sections: key results; study settings (V and how it was calibrated, seed, solvers,
    samples); Table 1 computed (frequency-domain Monte Carlo, 95 % CI) beside the paper's
    values, with whether each published value lies in the interval; the optimum beside the
    paper's (665, 669) N s/m and D at both designs with its interval and distinguishability;
    time-domain against frequency-domain estimates; the Monte Carlo errors (relative CI
    half-widths, failed samples); the budget and the optimiser's record; the robustness
    table; timings per stage; every figure with its caption; links to the result files and
    the versions.

    Every figure is embedded as a base64 PNG data URI and the other formats are linked, so
    the page opens anywhere, without a script or a network. Whatever a study did not report
    is shown as "n/a", never guessed.

    References
    ----------
    .. [1] "Robust design in multibody dynamics - application to vehicle ride-comfort
       optimization", section 5.3 and Table 1.

    Examples
    --------
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = Path(tmp)
    ...     _ = (out / "summary.json").write_text(json.dumps({"V": 6.0, "d_opt": [700.0, 650.0]}))
    ...     page = write_report(out).read_text()
    ...     print("(700, 650) N s/m" in page, "(665, 669) N s/m" in page)
    True True
    """
    summary, ds = load_results(out_dir)
    out = Path(out_dir)
    index = _figure_index(out)
    name = summary.get("name")
    title = "robustmbs study report" + (f": {name}" if isinstance(name, str) and name else "")
    paper = paper_results(summary)
    sub = ("Robust design under uncertainty" + (f", compared with “{_e(PAPER_TITLE)}”" if paper is not None else "")
           + ".")

    def fold(title: str, content: str, *, anchor: str = "", open_: bool = False) -> str:
        # <details> folds a section away without any script; the summary line is its title
        ident = f' id="{anchor}"' if anchor else ""
        return f"<details{ident}{' open' if open_ else ''}><summary>{_e(title)}</summary>{content}</details>"

    table1 = ("Table 1: statistics of g at the initial and the optimal design, beside the paper's"
              if paper is not None else "Table 1: statistics of g at the initial and the optimal design")
    body = [
        f"<h1>{_e(title)}</h1>",
        f"<p class='sub'>{sub}</p>",
        "<h2>Summary</h2>", _section_summary(summary),
        fold(table1, _section_table1(summary), anchor="table1", open_=True),
        fold("Figures", _section_figures(out, index), anchor="figures", open_=True),
        fold("Optimum and cost", _section_optimum(summary), anchor="optimum"),
        fold("Time domain against frequency domain", _section_time_vs_frequency(summary), anchor="time"),
        fold("Monte Carlo errors", _section_mc_errors(summary), anchor="errors"),
        fold("Study settings", _section_settings(summary), anchor="settings"),
        fold("Budget and optimiser", _section_budget(summary), anchor="budget"),
        fold("Robustness to the level of uncertainty", _section_robustness(summary, ds), anchor="robustness"),
        fold("Sensitivity: Sobol indices", _section_sensitivity(summary), anchor="sensitivity"),
        fold("Timings", _section_timings(summary), anchor="timings"),
        fold("Files and versions", _section_files(out, summary), anchor="files"),
    ]
    page = ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{_e(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
            + "\n".join(body) + f"\n<script>{_JS}</script>\n</body>\n</html>\n")
    path = out / "report.html"
    write_text(path, page)  # atomically: a failed write leaves the previous report
    return path
