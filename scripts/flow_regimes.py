"""The flow regime of every stored Navier–Stokes point of the top-rung studies: steady,
unsteady (a time mean) or failed, with the section, level, membrane law and walls of its run
(`fsi_knot.analysis.regimes`). Writes the JSON `auto` reads.

    python scripts/flow_regimes.py archive/top_rung*.h5 --out fsi_knot/data/flow_regimes.json

(`make regimes`; files without a Navier-Stokes run add nothing.)
"""

import argparse
import json

from fsi_knot.analysis.regimes import run_regimes

ap = argparse.ArgumentParser()
ap.add_argument("files", nargs="+")
ap.add_argument("--out", required=True)
a = ap.parse_args()

entries = [e for path in a.files for e in run_regimes(path)]
with open(a.out, "w", encoding="utf-8") as f:
    json.dump(entries, f, indent=1)
    f.write("\n")
for e in entries:
    marks = " ".join(f"{p['dp'] / 1e3:g}:{p['regime'][0]}" for p in e["points"])
    print(f"{e['run']} ({e['membrane']}, {e['walls']}): {marks}")
