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
import sys
from pathlib import Path

from fsi_knot.report.comparison import joined, markdown
from fsi_knot.viz.experiments import plot_comparison

ap = argparse.ArgumentParser()
ap.add_argument("h5", help="the main comparison file (its reduced table is the last column)")
ap.add_argument("--also", action="append", default=[], help="more comparison files (e.g. a lower rung)")
ap.add_argument("--table", default=None, help="write the Markdown table here")
ap.add_argument("--plot", default=None, help="write the figure here (PNG)")
ap.add_argument("--json", action="store_true", help="the joined table as JSON on stdout")
a = ap.parse_args()

paths = [a.h5, *a.also]
table, files = joined(paths)
text = markdown(table, files, [Path(p).name for p in paths])

if a.table:
    Path(a.table).parent.mkdir(parents=True, exist_ok=True)
    Path(a.table).write_text(text + "\n", encoding="utf-8")
if a.plot:
    plot_comparison(table, a.plot)
if a.json:
    json.dump(table, sys.stdout, default=str)
    print()
else:
    print(text)
