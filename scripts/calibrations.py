"""`make calibrations` post-processing: the constant fitted on each rung, and which correction moved it
(`fsi_knot.analysis.constants`).

Usage: python scripts/calibrations.py results/calibration_*.h5 [--table results/calibrations.md] [--json]

One line per file: the rung, the constant fitted with its uncertainty from the target's printed
precision and from the estimated numerical error, the target predicted with the stated constant.
Below: each pair of rungs that differ by one correction, the ratio of their fitted constants.
"""

import argparse
import json
import math

from fsi_knot.analysis.constants import effects, read_fitted
from fsi_knot.results.comparison import read_comparison

ap = argparse.ArgumentParser()
ap.add_argument("h5", nargs="+", help="comparison files of `compare-experiments --calibrate-only`")
ap.add_argument("--table", default=None, help="write the Markdown table here")
ap.add_argument("--json", action="store_true", help="the rows as JSON on stdout")
a = ap.parse_args()

fitted, missing = [], []
for path in a.h5:
    try:
        fitted.append(read_fitted(read_comparison(path)["attrs"]))
    except (OSError, ValueError) as exc:
        missing.append(f"{path}: {exc}")


def scaled(f, v):
    unit, k = ("MPa", 1e-6) if f.constant == "E" else ("um", 1e6)
    return ("–" if not math.isfinite(v) else f"{v * k:.4g}"), unit


lines = [
    "| rung | constant | fitted | ± printed precision | ± numerical | stated | target at the stated value "
    "| evaluations |",
    "|---|---|---|---|---|---|---|---|",
]
for f in fitted:
    v, unit = scaled(f, f.value)
    s, _ = scaled(f, f.sigma)
    n, _ = scaled(f, f.sigma_numerical)
    st, _ = scaled(f, f.stated)
    fit = f"{v} {unit}" if f.converged else f"failed: {f.message}"
    lines.append(
        f"| {f.name} | {f.constant} | {fit} | {s} | {n} | {st} {unit} | {f.stated_prediction:.4g} "
        f"(measured {f.measured:g}) | {f.evaluations} |"
    )
eff = effects(fitted)
if eff:
    lines += ["", "| correction | from | to | fitted ratio | stated prediction change | beyond the precision |"]
    lines.append("|---|---|---|---|---|---|")
    for e in eff:
        lines.append(
            f"| {e['correction']} | {e['from']} | {e['to']} | {e['ratio']:.3f} | "
            f"{100 * e['prediction_change']:+.1f} % | {'yes' if e['significant'] else 'no'} |"
        )
lines += [f"- not read: {m}" for m in missing]
text = "\n".join(lines) + "\n"
if a.table:
    with open(a.table, "w") as fh:
        fh.write(text)
if a.json:
    print(json.dumps({"fitted": [f.__dict__ for f in fitted], "effects": eff, "missing": missing}, default=str))
else:
    print(text, end="")
