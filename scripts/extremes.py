"""`make extremes` summary: for every run, what converged, iterations, worst final residual, failures."""
import argparse
import json
import tomllib
from pathlib import Path

import h5py
import numpy as np

from fsi_knot.cli.common import table

ap = argparse.ArgumentParser()
ap.add_argument("h5")
ap.add_argument("--out", default="results/extremes_summary.txt")
a = ap.parse_args()
rows, failures, totals = [], [], [0, 0]
with h5py.File(a.h5, "r") as f:
    def visit(name, g):
        if not (isinstance(g, h5py.Group) and "fidelity" in g.attrs):
            return
        n = int(g.attrs["n_done"])
        conv = np.asarray(g["converged"][:n], bool)
        last_res = [float(g[f"history/p{i:04d}/residual"][-1]) for i in range(n) if f"history/p{i:04d}" in g]
        sc = tomllib.loads(g.attrs["scene"])
        m = sc["membrane"]
        rows.append([sc["channel"]["lower"]["shape"][:4], g.attrs["fidelity"], f"{m['thickness'] * 1e6:g}",
                     f"{m['E'] / 1e6:g}", f"{conv.sum()}/{n}", int(np.max(g["coupling_iterations"][:n])),
                     f"{max(last_res):.1e}" if last_res else "-",
                     f"{np.nanmin(g['min_gap_ratio'][:n]):.3f}", f"{np.nanmin(g['min_jacobian'][:n]):.3f}",
                     f"{np.nanmax(g['max_slope'][:n]):.2f}", f"{np.nanmax(g['max_strain'][:n]):.2f}"])
        totals[0] += int(conv.sum())
        totals[1] += n
        for k, msg in json.loads(g.attrs.get("failures", "{}") or "{}").items():
            failures.append(f"{name} point {k} (dp = {g['dp'][int(k)]:.4g} Pa): {msg}")
    f.visititems(visit)
text = table(["shape", "fidelity", "tau [um]", "E [MPa]", "converged", "max iters", "worst residual", "min gap",
              "min jac", "max slope", "max strain"], rows,
             title=f"extremes: {totals[0]}/{totals[1]} points converged")
text += "\n" + ("\n".join(["failed points:"] + failures) if failures else "no failed point") + "\n"
print(text)
Path(a.out).write_text(text)
