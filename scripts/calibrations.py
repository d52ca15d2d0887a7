"""`make calibrations` post-processing: the constant fitted on each rung, and which correction moved it
(`fsi_knot.analysis.constants`), as the docs' measured page shows the archived ones
(`fsi_knot.report.measured.calibration_tables`).

Usage: python scripts/calibrations.py results/calibration_*.h5 [--table results/calibrations.md] [--json]

One line per file: the rung, the constant fitted with its uncertainty from the target's printed
precision and from the estimated numerical error, the target predicted with the stated constant.
Below: each pair of rungs that differ by one correction, the ratio of their fitted constants.
"""

import argparse
import json
from pathlib import Path

from fsi_knot.analysis.constants import effects, read_fitted
from fsi_knot.report.measured import calibration_tables
from fsi_knot.results.comparison import read_comparison

ap = argparse.ArgumentParser()
ap.add_argument("h5", nargs="+", help="comparison files of `compare-experiments --calibrate-only`")
ap.add_argument("--table", default=None, help="write the Markdown table here")
ap.add_argument("--json", action="store_true", help="the rows as JSON on stdout")
a = ap.parse_args()

fitted, missing = [], []
for path in a.h5:
    try:
        fitted.append((Path(path).name, read_fitted(read_comparison(path)["attrs"])))
    except (OSError, ValueError) as exc:
        missing.append(f"{path}: {exc}")

text = calibration_tables(fitted) + "".join(f"\n- not read: {m}" for m in missing) + "\n"
if a.table:
    with open(a.table, "w") as fh:
        fh.write(text)
if a.json:
    found = [f for _, f in fitted]
    print(
        json.dumps({"fitted": [f.__dict__ for f in found], "effects": effects(found), "missing": missing}, default=str)
    )
else:
    print(text, end="")
