"""The combined rung's point against the Stokes / FvK / rigid point, same level and pressures.

The paper's junction at one level, a sweep over ``--dp`` (default 5, 10, 20 kPa; each point
predicted from the previous one): the base rung (Stokes, FvK membrane, rigid walls) and the
combined one (``--fluid``, default Navier–Stokes; neo-Hookean membrane; compliant walls with the
block round the window). Reported per pressure: wall time of each and their ratio (target <= 4),
coupling iterations, the combined fluid's Newton steps, secant-round fallbacks and backtracks
(where its time goes), and each rung's set-up time (the block's responses, computed once per
geometry and cached on disk, are reported apart: ``block_setup``). Ratios from one run, no
assertions; JSON as bench/common.py's `report`.
"""

import argparse
import dataclasses
import time

from common import report, scene

from fsi_knot.core.params import Membrane, Walls
from fsi_knot.coupled.junction import CoupledJunction

ap = argparse.ArgumentParser()
ap.add_argument("--shape", default="conforming")
ap.add_argument("--level", type=int, default=0)
ap.add_argument("--fluid", default="navier-stokes")
ap.add_argument("--dp", default="5000,10000,20000")
a = ap.parse_args()
dps = [float(x) for x in a.dp.split(",")]
# where a Navier-Stokes point's time goes (`NavierStokesFluid`'s counters; 0 for Stokes): Newton
# steps of channels and network together, responses that fell back to secant rounds with a full
# solve by continuation, channel steps shortened by backtracking
COUNTERS = ("affine_steps", "secant_rounds", "backtracks")


def rung(fidelity, model, walls):
    sc = scene(a.shape, fidelity=fidelity, level=a.level)
    dev = dataclasses.replace(sc.device, membrane=Membrane(model=model), walls=Walls(model=walls))
    return sc.replace(device=dev)


out = {"shape": a.shape, "level": a.level, "fluid": a.fluid, "points": []}
runs = {}
for name, sc in (("base", rung("stokes", "fvk", "rigid")), ("combined", rung(a.fluid, "neo-hookean", "compliant"))):
    t0 = time.perf_counter()
    j = CoupledJunction(sc)
    setup = time.perf_counter() - t0
    out[f"setup_{name}"] = setup
    if j.walls is not None:
        out["block_setup"] = j.walls.setup_time
    j.solve(dps[0] / 10)  # warm-up (JIT, first factorisations), not timed
    rows = []
    for dp in dps:
        before = {k: getattr(j.fluid, k, 0) for k in COUNTERS}
        t0 = time.perf_counter()
        r = j.solve(dp)
        rows.append(
            {
                "dp": dp,
                "time": time.perf_counter() - t0,
                "converged": bool(r.converged),
                "Q": r.Q,
                "coupling_iterations": r.coupling_iterations,
                **{k: getattr(j.fluid, k, 0) - before[k] for k in COUNTERS},
            }
        )
        print(name, rows[-1], flush=True)
    runs[name] = rows
    j.close()
for b, c in zip(runs["base"], runs["combined"]):
    out["points"].append(
        {
            "dp": b["dp"],
            "time_base": b["time"],
            "time_combined": c["time"],
            "ratio": c["time"] / b["time"],
            "iterations_base": b["coupling_iterations"],
            "iterations_combined": c["coupling_iterations"],
            "Q_ratio": c["Q"] / b["Q"],
            **{k: c[k] for k in COUNTERS},
            "converged": b["converged"] and c["converged"],
        }
    )
report(f"combined_point_{a.shape}_L{a.level}", out)
