"""`make tradeoff` post-processing: errors vs wall time of every rung, table, plot, summary JSON."""
import argparse
import json
from pathlib import Path

import numpy as np

from fsi_knot.cli.common import table
from fsi_knot.tradeoff import analyse, store_analysis, summary

ap = argparse.ArgumentParser()
ap.add_argument("h5")
ap.add_argument("--plot", default="results/tradeoff.png")
ap.add_argument("--summary", default="studies/tradeoff_summary.json")
a = ap.parse_args()
rows, refs = analyse(a.h5)
store_analysis(a.h5, rows, refs)
for shape, ref in refs.items():
    print(f"{shape}: reference = Richardson of stokes levels {ref['levels']}, observed order in Q "
          + ", ".join(f"{p:.2f}" for p in ref["order_Q"]))
rows.sort(key=lambda r: (r.shape, r.dp, r.time))
print(table(["shape", "dp [kPa]", "rung", "error Q", "error zeta_max", "time/point [s]", "dofs", "iterations"],
            [[r.shape, f"{r.dp / 1e3:g}", r.rung, f"{r.error_Q:.2e}", "-" if r.error_zeta != r.error_zeta else f"{r.error_zeta:.2e}",
              f"{r.time:.3g}", r.dofs, r.iterations] for r in rows]))
Path(a.summary).write_text(json.dumps(summary(rows), indent=1) + "\n")
print(f"wrote {a.summary}")

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
fig, axes = plt.subplots(1, len(refs), figsize=(6 * len(refs), 4.6), constrained_layout=True, squeeze=False)
markers = {2e3: "o", 10e3: "s", 40e3: "^"}
colors = {"reduced": "k", "lubrication": "tab:blue", "stokes": "tab:orange"}
for ax, shape in zip(axes[0], refs):
    sel = [r for r in rows if r.shape == shape]
    for rung in sorted({r.rung for r in sel}):
        rs = [r for r in sel if r.rung == rung]
        t = [max(r.time, 1e-4) for r in rs]
        ax.plot(t, [max(r.error_Q, 1e-7) for r in rs], "-", color=colors[rs[0].fidelity], alpha=0.25)
        for r in rs:
            ax.scatter(max(r.time, 1e-4), max(r.error_Q, 1e-7), marker=markers.get(r.dp, "x"),
                       color=colors[r.fidelity], alpha=0.4 + 0.2 * max(r.level, 0))
        ax.annotate(rung, (np.median(t), max(rs[-1].error_Q, 1e-7)), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xscale("log"); ax.set_yscale("log")
    ax.set_xlabel("wall time per point [s]"); ax.set_ylabel("relative error in Q")
    ax.set_title(f"{shape} [12]: error vs cost (markers: o 2, s 10, ^ 40 kPa)", fontsize=9)
    ax.grid(alpha=0.3, which="both")
fig.savefig(a.plot, dpi=130)
print(f"wrote {a.plot}")
