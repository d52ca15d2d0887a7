"""Where the time of an unsteady coupled point goes (issue 36, docs/models/unsteady.md "Cost").

Solves the steady points ``--from`` (ascending, Pa) of a paper scene on the rung given, then
integrates the unsteady point at ``--dp`` from the last of them (`integrate_unsteady`), and writes
one JSON line per time step: time, Q, step size, the coupling iterations the step took (failed
attempts included), each iteration's residual and Q change, the wall time so far. Options of the
integration: ``--set name=value`` for any `UnsteadyOptions` field (e.g. ``tol=1e-5``),
``--filter`` for the IQN-ILS QR filter.

Usage: python scripts/unsteady_point.py conforming --dp 28e3 --from 8e3 14e3 20e3
           [--fidelity navier-stokes] [--membrane neo-hookean] [--walls compliant] [--level 0]
           [--set t_max=14e-3 ...] [--filter 1e-10] -o OUT.jsonl
"""

import argparse
import dataclasses
import functools
import json
import logging
import time

from fsi_knot.core.scene import Scene
from fsi_knot.coupled import unsteady as U
from fsi_knot.coupled.accelerators import CouplingOptions
from fsi_knot.coupled.junction import CoupledJunction

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("shape", choices=("conforming", "rectangular"))
ap.add_argument("--dp", type=float, required=True, help="the unsteady point's applied pressure (Pa)")
ap.add_argument("--from", dest="start", type=float, nargs="+", required=True, help="steady points first (Pa)")
ap.add_argument("--fidelity", default="navier-stokes")
ap.add_argument("--membrane", default="neo-hookean")
ap.add_argument("--walls", default="compliant")
ap.add_argument("--level", type=int, default=0)
ap.add_argument("--set", action="append", default=[], help="UnsteadyOptions field=value")
ap.add_argument("--filter", type=float, default=None, help="IQN-ILS QR filter (default the coupling's)")
ap.add_argument("--filter-kind", choices=("max", "column"), default=None, help="what the filter is relative to")
ap.add_argument("-o", "--output", required=True)
a = ap.parse_args()

handler = logging.StreamHandler()
handler.setFormatter(logging.Formatter("%(asctime)s %(name)s: %(message)s"))
log = logging.getLogger("fsi_knot")
log.handlers[:] = [handler]
log.setLevel(logging.INFO)
log.propagate = False

fields = {f.name: f.type for f in dataclasses.fields(U.UnsteadyOptions)}
changes = {}
for kv in a.set:
    name, value = kv.split("=", 1)
    if name not in fields:
        ap.error(f"--set {name}: not an UnsteadyOptions field ({', '.join(sorted(fields))})")
    changes[name] = type(getattr(U.UnsteadyOptions(), name))(float(value) if "." in value or "e" in value else value)
opt = U.UnsteadyOptions(**changes)
if a.filter is not None or a.filter_kind is not None:
    extra = {} if a.filter_kind is None else {"filter_kind": a.filter_kind}
    if a.filter is not None:
        changes["filter_eps"] = a.filter
        opt = U.UnsteadyOptions(**changes)
    U.CouplingOptions = functools.partial(CouplingOptions, **extra)

sc = Scene.paper(a.shape)
dev = sc.device
sc = sc.replace(
    device=dataclasses.replace(
        dev,
        membrane=dataclasses.replace(dev.membrane, model=a.membrane),
        walls=dataclasses.replace(dev.walls, model=a.walls),
    ),
    numerics=sc.numerics.replace(fidelity=a.fidelity, level=a.level),
)
j = CoupledJunction(sc)
t0 = time.perf_counter()
for p in a.start:
    r = j.solve_steady(p, then_unsteady=False)
    print(json.dumps({"steady": p, "converged": r.converged, "Q": r.Q, "wall": time.perf_counter() - t0}), flush=True)
out = open(a.output, "w")
records, last_t = [], [0.0]


def callback(rec):
    records.append(rec)


def progress(n, t, Q):
    row = {
        "n": n,
        "t": t,
        "dt": t - last_t[0],
        "Q": Q,
        "iterations": len(records),
        "residuals": [float(f"{r.residual:.3e}") for r in records],
        "q_changes": [float(f"{r.q_change:.3e}") for r in records],
        "wall": time.perf_counter() - t0,
    }
    out.write(json.dumps(row) + "\n")
    out.flush()
    records.clear()
    last_t[0] = t


res, run = U.integrate_unsteady(j, a.dp, None, opt, progress=progress, callback=callback)
print(json.dumps({"dp": a.dp, "status": run.status, "Q": res.Q, "message": res.message, "wall": res.wall_time}))
