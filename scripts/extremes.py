"""`make extremes` summary: for every run, what converged, iterations, worst final residual, failures.

Reads one or more study files (lubrication on the full grid, Stokes on its corners) and writes the
table to ``--out`` as well as stdout.
"""
import argparse
import tomllib
from pathlib import Path

import h5py
import numpy as np

from fsi_knot.cli.common import table
from fsi_knot.store import json_attr

ap = argparse.ArgumentParser()
ap.add_argument("h5", nargs="+")
ap.add_argument("--out", default="results/extremes_summary.txt")
a = ap.parse_args()
rows, failures, notes = [], [], []
totals = {"points": 0, "converged": 0, "substepped": 0}


def visit(name, g):
    if not (isinstance(g, h5py.Group) and "fidelity" in g.attrs):
        return
    n = int(g.attrs["n_done"])
    conv = np.asarray(g["converged"][:n], bool)
    final = np.array([g[f"history/p{i:04d}/residual"][-1] if f"history/p{i:04d}" in g else np.nan
                      for i in range(n)])
    run_notes = json_attr(g, "notes", {})
    sc = tomllib.loads(g.attrs["scene"])
    m = sc["membrane"]
    its = np.asarray(g["coupling_iterations"][:n])
    rows.append([sc["channel"]["lower"]["shape"][:4], g.attrs["fidelity"], f"{m['thickness'] * 1e6:g}",
                 f"{m['E'] / 1e6:g}", f"{conv.sum()}/{n}", len(run_notes),
                 f"{np.median(its[conv]):.0f}" if conv.any() else "-", int(its.max()),
                 f"{np.nanmax(final[conv]):.1e}" if conv.any() else "-",
                 f"{np.nanmin(g['min_gap_ratio'][:n]):.3f}", f"{np.nanmin(g['min_jacobian'][:n]):.3f}",
                 f"{np.nanmax(g['max_slope'][:n]):.2f}", f"{np.nanmax(g['max_strain'][:n]):.2f}"])
    totals["points"] += n
    totals["converged"] += int(conv.sum())
    totals["substepped"] += len(run_notes)
    for k, msg in json_attr(g, "failures", {}).items():
        failures.append(f"{name} point {k} (dp = {g['dp'][int(k)]:.4g} Pa): {msg}")
    for k, msg in run_notes.items():
        notes.append(f"{name} point {k} (dp = {g['dp'][int(k)]:.4g} Pa): {msg}")


for path in a.h5:
    with h5py.File(path, "r") as f:
        f.visititems(visit)
text = table(["shape", "fidelity", "tau [um]", "E [MPa]", "converged", "sub-stepped", "median iters", "max iters",
              "worst residual (conv.)", "min gap", "min jac", "max slope", "max strain"], rows,
             title=(f"extremes: {totals['converged']}/{totals['points']} points converged "
                    f"({totals['substepped']} after pressure sub-steps)"))
text += "\n" + ("\n".join(["failed points:"] + failures) if failures else "no failed point") + "\n"
if notes:
    text += "\n".join(["points converged after sub-steps:"] + notes) + "\n"
print(text)
Path(a.out).parent.mkdir(parents=True, exist_ok=True)
Path(a.out).write_text(text)
