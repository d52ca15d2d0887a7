"""`make paper-figures`: Fig. 4A (thin/thick membranes), 6 (reduced knots) and 7B (rectifier) analogues."""
import argparse
import shutil
import tomllib
from pathlib import Path

import h5py
import numpy as np

from fsi_knot.cli.common import table
from fsi_knot.reduced.applications import PAPER_YIELD
from fsi_knot.units import convert

ap = argparse.ArgumentParser()
ap.add_argument("h5")
ap.add_argument("outdir")
a = ap.parse_args()
out = Path(a.outdir)
runs = {}
with h5py.File(a.h5, "r") as f:
    def visit(name, g):
        if isinstance(g, h5py.Group) and "fidelity" in g.attrs:
            n = int(g.attrs["n_done"])
            sc = tomllib.loads(g.attrs["scene"])
            conv = np.asarray(g["converged"][:n], bool)
            runs[name] = dict(scene=sc["name"], tau=sc["membrane"]["thickness"], fid=g.attrs["fidelity"],
                              level=int(g.attrs["level"]), dp=g["dp"][:n][conv], Q=g["Q"][:n][conv],
                              dp_red=g["reduced/dp"][:], Q_red=g["reduced/Q"][:])
    f.visititems(visit)

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

styles = {"reduced": dict(color="k", ls="--"), "lubrication": dict(color="tab:blue", marker="o"),
          "stokes": dict(color="tab:orange", marker="s")}
# Fig. 4A: [12], thin and thick membranes, conforming and rectangular (dp >= 0)
fig, axes = plt.subplots(1, 2, figsize=(11, 4.3), constrained_layout=True)
for ax, scene in zip(axes, ("paper_conforming", "paper_rectangular")):
    for r in runs.values():
        if r["scene"] != scene:
            continue
        m = r["dp"] >= 0
        thick = r["tau"] > 1e-3
        lab = f"{r['fid']}{'' if r['fid'] == 'reduced' else ' L%d' % r['level']}, tau = {'3 mm' if thick else '35 um'}"
        ax.plot(convert(r["dp"][m], "kPa"), convert(r["Q"][m], "ml/min"), label=lab, alpha=0.5 if thick else 1.0,
                **{**styles[r["fid"]], **({"ls": ":"} if thick else {})})
    ax.set_title(f"{scene} [12] (cf. paper Fig. 4A)", fontsize=10)
    ax.set_xlabel("Δp [kPa]"); ax.set_ylabel("Q [ml/min]"); ax.grid(alpha=0.3); ax.legend(fontsize=7)
fig.savefig(out / "fig4a_single_junction.png", dpi=130)

# Fig. 7B: the rectifier in both directions, and its yield
fig, ax = plt.subplots(figsize=(6, 4.3), constrained_layout=True)
rows = []
for r in runs.values():
    if r["scene"] != "paper_rectifier" or r["tau"] > 1e-3:
        continue
    lab = r["fid"] + ("" if r["fid"] == "reduced" else f" L{r['level']}")
    ax.plot(convert(r["dp"], "kPa"), convert(r["Q"], "ml/min"), label=lab, **styles[r["fid"]])
    for amp in (10e3, 20e3, 40e3):
        qp = r["Q"][np.isclose(r["dp"], amp)]
        qm = r["Q"][np.isclose(r["dp"], -amp)]
        if qp.size and qm.size:
            rows.append([lab, f"{amp / 1e3:g}", f"{convert(qp[0], 'ml/min'):.3g}", f"{convert(qm[0], 'ml/min'):.3g}",
                         f"{100 * (qp[0] - abs(qm[0])) / abs(qm[0]):.1f}", f"{100 * PAPER_YIELD[amp]:.0f}"])
ax.axhline(0, color="grey", lw=0.5); ax.axvline(0, color="grey", lw=0.5)
ax.set_title("rectifier [AB]: rounded over rectangular (cf. paper Fig. 7B)", fontsize=10)
ax.set_xlabel("Δp [kPa]"); ax.set_ylabel("Q [ml/min]"); ax.grid(alpha=0.3); ax.legend(fontsize=8)
fig.savefig(out / "fig7b_rectifier.png", dpi=130)
print(table(["model", "amplitude [kPa]", "Q+ [ml/min]", "Q- [ml/min]", "Y [%]", "Y paper [%]"], rows,
            title="rectifier yield under a square wave (quasi-static)"))
src = out / "reduced_table1.png"
if src.exists():
    shutil.copy(src, out / "fig6_reduced_knots.png")
print(f"wrote {out}/fig4a_single_junction.png, fig6_reduced_knots.png, fig7b_rectifier.png")
