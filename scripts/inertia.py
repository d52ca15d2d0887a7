"""`make inertia` post-processing: Stokes against Navier-Stokes at the same level and pressures.

Per scene: a table of Q for both rungs, their relative difference and the window Reynolds number
(the stored ``reynolds`` of the Stokes point), the first pressure where the difference passes 1 %,
and a figure (Q(dp) of both; |difference| against the Reynolds number).
"""

import argparse
import math

import numpy as np

from fsi_knot.analysis.validity import FIT_WINDOW, fit_effect_law
from fsi_knot.cli.common import table
from fsi_knot.core.units import convert
from fsi_knot.results.reader import check_integrity, open_results, read_curve, run_paths
from fsi_knot.results.runs import dataset, n_done_of

ap = argparse.ArgumentParser()
ap.add_argument("h5", nargs="+", help="study files; the points of the same scene, level and fidelity are merged")
ap.add_argument("--plot", default="results/inertia.png")
a = ap.parse_args()
for path in a.h5:
    check_integrity(path)


def ml(q):
    return float(convert(q, "ml/min"))


# (scene, level) -> fidelity -> {dp: (Q, converged, window Re')}; the first file wins a duplicate
points = {}
for h5 in a.h5:
    with open_results(h5) as f:
        for path in run_paths(f):
            run = path.split("/", 1)[1]
            c = read_curve(f, run)
            n = n_done_of(f[path])
            re = dataset(f[path], "reynolds", n) if "reynolds" in f[path] else np.full(len(c.dp), np.nan)
            d = points.setdefault((run.split("/")[0], c.level), {}).setdefault(c.fidelity, {})
            for i, dp in enumerate(c.dp):
                d.setdefault(float(dp), (float(c.Q[i]), bool(c.converged[i]), float(re[i])))

curves = []
for (scene, level), d in sorted(points.items()):
    if "stokes" not in d or "navier-stokes" not in d:
        continue
    s, n = d["stokes"], d["navier-stokes"]
    rows, first = [], math.nan
    for dp in sorted(s):
        if dp == 0 or dp not in n:
            continue
        (qs, ok_s, re), (qn, ok_n, _) = s[dp], n[dp]
        diff = qn / qs - 1 if ok_s and ok_n else math.nan
        if abs(diff) > 0.01 and math.isnan(first):
            first = dp
        rows.append(
            [
                f"{dp / 1e3:g}",
                f"{ml(qs):.4g}" if ok_s else "failed",
                f"{ml(qn):.4g}" if ok_n else "failed",
                "-" if math.isnan(diff) else f"{diff:+.2e}",
                f"{re:.3g}",
            ]
        )
        curves.append((scene, level, dp, qs, qn, diff, re))
    print(f"{scene} level {level}: Navier-Stokes against Stokes")
    print(table(["dp [kPa]", "Q Stokes [ml/min]", "Q Navier-Stokes [ml/min]", "NS/Stokes - 1", "window Re'"], rows))
    print("difference passes 1 % at " + ("no pressure" if math.isnan(first) else f"{first / 1e3:g} kPa"))
    mine = [c for c in curves if c[0] == scene and c[1] == level]
    c_fit, p, n_fit, _ = fit_effect_law([c[6] for c in mine], [c[5] for c in mine])
    if n_fit >= 2:
        print(
            f"law |NS/Stokes - 1| = {c_fit:.3g} Re'^{p:.3g} (least squares in log-log over the {n_fit} "
            f"converged points with {FIT_WINDOW[0]:g} < |difference| < {FIT_WINDOW[1]:g})"
        )
    print()

if curves:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for scene in sorted({c[0] for c in curves}):
        for level in sorted({c[1] for c in curves if c[0] == scene}):
            cs = [c for c in curves if c[0] == scene and c[1] == level]
            dp = np.array([c[2] for c in cs]) / 1e3
            name = f"{scene} L{level}"
            (line,) = ax1.plot(dp, [ml(c[3]) for c in cs], "-", label=f"{name} Stokes")
            ax1.plot(dp, [ml(c[4]) for c in cs], "o--", color=line.get_color(), label=f"{name} Navier-Stokes")
            ok = [c for c in cs if c[5] == c[5] and c[5] != 0]
            ax2.loglog([c[6] for c in ok], [abs(c[5]) for c in ok], "o-", color=line.get_color(), label=name)
    ax2.axhline(0.01, color="k", lw=0.8, ls=":")
    ax1.set(xlabel="Δp [kPa]", ylabel="Q [ml/min]", title="Q(Δp): Stokes (lines), Navier-Stokes (dots)")
    ax2.set(xlabel="window Reynolds number Re'", ylabel="|Q_NS / Q_Stokes - 1|", title="what inertia changes")
    ax1.legend(fontsize=7)
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(a.plot, dpi=130)
    print(f"wrote {a.plot}")
