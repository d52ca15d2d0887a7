"""`make experiments` post-processing: the comparison files of `fsi-knot compare-experiments` side by
side, one line per quoted value (`fsi_knot.results.comparison.joined_table`), as a Markdown table
and a figure of prediction against measurement (`fsi_knot.viz.experiments.plot_comparison`).

Usage: python scripts/experiments.py results/experiments.h5 [--also results/experiments_lub.h5 ...]
       [--table results/experiments.md] [--plot results/experiments.png] [--json]

Columns: measured (labelled 'inferred' where the paper does not print it); each file's prediction
with the stated constants and with the fitted one (its rung in the header, every cell with its
estimated numerical error); the paper's reduced model (from the first file). The last lines count,
per column, the printed measured values predicted within 30 %.
"""

import argparse
import json
import math
import sys
from pathlib import Path

from fsi_knot.analysis.compare import CONSTANTS
from fsi_knot.core.units import convert
from fsi_knot.results.comparison import joined_table, read_comparison
from fsi_knot.viz.experiments import plot_comparison

ap = argparse.ArgumentParser()
ap.add_argument("h5", help="the main comparison file (its reduced table is the last column)")
ap.add_argument("--also", action="append", default=[], help="more comparison files (e.g. a lower rung)")
ap.add_argument("--table", default=None, help="write the Markdown table here")
ap.add_argument("--plot", default=None, help="write the figure here (PNG)")
ap.add_argument("--json", action="store_true", help="the joined table as JSON on stdout")
a = ap.parse_args()

files = [read_comparison(p) for p in [a.h5, *a.also]]
columns = []
for path, comp in zip([a.h5, *a.also], files):
    ta = comp["table_attrs"]
    status = comp["attrs"].get("status", "")
    for name in ("stated", "fitted"):
        title = ta.get(name, {}).get("title", f"{Path(path).name}: {name}")
        columns.append((title + (" [partial]" if status != "done" else ""), comp, name))
columns.append(("reduced model (paper constants)", files[0], "reduced"))
joined = joined_table(columns)


def cell(v, err=None) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        if not math.isfinite(v):
            return "nan"
        e = f" ± {err:.2g}" if isinstance(err, (int, float)) and math.isfinite(err) and err > 0 else ""
        return f"{v:.3g}{e}"
    return str(v)


def fitted_text(comp) -> str:
    cal = comp["attrs"].get("calibration") or {}
    if not cal:
        return "no calibration stored"
    if not cal.get("converged"):
        return f"calibration failed: {cal.get('message', '')}"
    unit = CONSTANTS[cal.get("constant", "E")][1]
    scale = convert(1.0, unit)
    return (
        f"{cal.get('constant')} fitted to {cal.get('target')} "
        f"(measured {cal.get('measured')} ± {cal.get('precision')}): "
        f"{cal['value'] * scale:.4g} ± {cal['sigma'] * scale:.2g} {unit} from the printed precision "
        f"(± {(cal.get('sigma_numerical') or math.nan) * scale:.2g} {unit} from the numerical error), "
        f"stated {cal['stated'] * scale:.4g} {unit}, on {cal.get('rung')}"
    )


lines = ["| quantity | knots | unit | measured | " + " | ".join(c["title"] for c in joined["columns"]) + " |"]
lines.append("|" + "---|" * (4 + len(joined["columns"])))
for r in joined["rows"]:
    meas = cell(r["measured"]) + (" (inferred)" if r["inferred"] else "")
    if isinstance(r.get("spread"), (int, float)):
        meas += f" ± {r['spread']:.2g}"
    cells = []
    for c in r["cells"]:
        if c is None:
            cells.append("–")
            continue
        t = cell(c["predicted"], c["error"])
        t += " (target)" if c["role"] == "calibration target" else (" (rig input)" if c["role"] == "rig input" else "")
        cells.append(t)
    q = r["quantity"] + (f" [{r['fit']}]" if r["fit"] and r["fit"] != "initial slope" else "")
    lines.append(f"| {q} | {' '.join(r['knots'])} | {r['unit']} | {meas} | " + " | ".join(cells) + " |")
lines.append("")
for c in joined["columns"]:
    mixed = " (MIXED RUNGS)" if c["mixed_rungs"] else ""
    lines.append(
        f"- {c['title']}: {c['agree']} of {c['compared']} printed measured values within 30 %; "
        f"rungs {', '.join(c['rungs'])}{mixed}"
    )
for path, comp in zip([a.h5, *a.also], files):
    lines.append(f"- {Path(path).name}: {fitted_text(comp)}")
text = "\n".join(lines)

if a.table:
    Path(a.table).parent.mkdir(parents=True, exist_ok=True)
    Path(a.table).write_text(text + "\n", encoding="utf-8")
if a.plot:
    plot_comparison(joined, a.plot)
if a.json:
    json.dump(joined, sys.stdout, default=str)
    print()
else:
    print(text)
