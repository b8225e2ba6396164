"""Print the README's Table 1 rows from a reference-study summary.json (the numbers the README
quotes come from here): ``python docs/reference-study/readme_table.py docs/reference-study/summary.json``."""

import json
import sys


def cell(col: dict, key: str, i: int | None) -> str:
    v = col[key] if i is None else col[key][i]
    lo, hi = col[f"{key}_ci"] if i is None else col[f"{key}_ci"][i]
    return f"{v:.3g} [{lo:.3g}, {hi:.3g}]"


s = json.load(open(sys.argv[1], encoding="utf-8"))
p = s["paper"]
for label, key, i, unit in (("mean G1", "mean_G", 0, "m/s^2"), ("mean G2", "mean_G", 1, "m/s^2"),
                            ("var G1", "var_G", 0, "m^2/s^4"), ("var G2", "var_G", 1, "m^2/s^4"),
                            ("D", "D", None, "m^2/s^4")):
    paper = ("", "") if i is None else (f"{p['init'][key][i]:.2g}", f"{p['opt'][key][i]:.2g}")
    cells = [cell(s[c], key, i) for c in ("init", "opt", "init_time", "opt_time")]
    print(f"| {label} [{unit}] | " + " | ".join(cells) + f" | {paper[0]} | {paper[1]} |")
print(f"\nd_opt = ({s['d_opt'][0]:.0f}, {s['d_opt'][1]:.0f}) N s/m, V = {s['V']:.3f} m/s, "
      f"stages {s['timings_s']['total']:.0f} s")
if "init_mf" in s:
    for key, label in (("init", "d_init"), ("opt", "d_opt")):
        t, m = s[f"{key}_time"], s[f"{key}_mf"]
        wt, wm = t["D_ci"][1] - t["D_ci"][0], m["D_ci"][1] - m["D_ci"][0]
        print(f"multi-fidelity D at {label}: {m['D']:.3g} [{m['D_ci'][0]:.3g}, {m['D_ci'][1]:.3g}] with "
              f"{m['n_samples']} time-domain + {m['n_extra']} frequency-path samples: interval {wt / wm:.2f}x "
              f"narrower than the time path's alone ({wt:.3g} -> {wm:.3g}), variance reduction "
              f"{m['D_variance_reduction']:.2f}, worth {m['D_n_equivalent']:.0f} time-domain runs")
if s.get("sensitivity"):
    for comp, groups in s["sensitivity"]["indices"].items():
        top = sorted(groups.items(), key=lambda kv: -kv[1]["total"])[:3]
        print(f"Sobol total indices of {comp}: " + ", ".join(
            f"{g} {e['total']:.2f} [{e['total_ci'][0]:.2f}, {e['total_ci'][1]:.2f}]" for g, e in top))
