"""Kept against fresh LU factors of the Navier-Stokes Newton steps, same junction, level and pressures.

`NSOptions.factors`: "fresh" factorises every Newton step's Jacobian; "kept" solves each step by
GMRES preconditioned with the factors of an earlier Jacobian, renewed when GMRES needs more than
`refactor_after` iterations (the default above 150k dofs per channel, level 2). The paper's
junction at one level, a sweep over ``--dp`` (default 2, 10 kPa; each point predicted from the
previous one), once with each. Reported per pressure: wall time of each and their ratio, coupling
iterations, factorisations and GMRES iterations per channel, and the relative difference of Q
(the same solution to the solver tolerance). At level 2 the fresh run uses "released" (factors
freed after each step), as a "fresh" junction would hold both channels' factors anyway.
Ratios from one run, no assertions; JSON as bench/common.py's `report`.
"""

import argparse
import dataclasses
import time

from common import report, scene

from fsi_knot.coupled import fluids
from fsi_knot.coupled.junction import CoupledJunction

ap = argparse.ArgumentParser()
ap.add_argument("--shape", default="conforming")
ap.add_argument("--level", type=int, default=0)
ap.add_argument("--dp", default="2000,10000")
ap.add_argument("--refactor-after", type=int, default=25)
a = ap.parse_args()
dps = [float(x) for x in a.dp.split(",")]

default = fluids.NavierStokesFluid.ns_options
modes = {
    "fresh": dataclasses.replace(default, factors="released" if a.level >= 2 else "fresh"),
    "kept": dataclasses.replace(default, factors="kept", refactor_after=a.refactor_after),
}
runs = {}
for name, options in modes.items():
    fluids.NavierStokesFluid.ns_options = options  # the channels' options (a class attribute)
    try:
        t0 = time.perf_counter()
        j = CoupledJunction(scene(a.shape, fidelity="navier-stokes", level=a.level))
        setup = time.perf_counter() - t0
    finally:
        fluids.NavierStokesFluid.ns_options = default
    chans = j.fluid.solvers
    rows = []
    for dp in dps:
        before = {k: (c.n_factorizations, c._newton.krylov_iterations) for k, c in chans.items()}
        t0 = time.perf_counter()
        r = j.solve(dp)
        t = time.perf_counter() - t0
        rows.append(
            {
                "dp": dp,
                "time": t,
                "Q": r.Q,
                "converged": bool(r.converged),
                "coupling_iterations": r.coupling_iterations,
                "factorizations": {k: c.n_factorizations - before[k][0] for k, c in chans.items()},
                "gmres_iterations": {k: c._newton.krylov_iterations - before[k][1] for k, c in chans.items()},
            }
        )
        print(name, rows[-1], flush=True)
    runs[name] = {"setup": setup, "points": rows}
    j.close()

out = {"shape": a.shape, "level": a.level, "refactor_after": a.refactor_after, "setup": {}, "points": []}
out["setup"] = {k: v["setup"] for k, v in runs.items()} | {"ratio": runs["kept"]["setup"] / runs["fresh"]["setup"]}
for f, k in zip(runs["fresh"]["points"], runs["kept"]["points"]):
    out["points"].append(
        {
            "dp": f["dp"],
            "time_fresh": f["time"],
            "time_kept": k["time"],
            "ratio": k["time"] / f["time"],
            "coupling_iterations": [f["coupling_iterations"], k["coupling_iterations"]],
            "factorizations": [f["factorizations"], k["factorizations"]],
            "gmres_iterations_kept": k["gmres_iterations"],
            "Q_difference": abs(k["Q"] - f["Q"]) / abs(f["Q"]),
            "converged": f["converged"] and k["converged"],
        }
    )
report(f"ns_factors_{a.shape}_L{a.level}", out)
