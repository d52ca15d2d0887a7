"""The LU factorisation of a channel's Navier-Stokes Jacobian: BLAS threads, ordering, low rank.

At level 2 the LU factorisations are 94 % of a Navier-Stokes point (README, "Kept LU factors at
level 2"). This times one Newton step with a factorisation (assembly, numeric LU, the two solves
of the bordered system) on the paper's lower channel at ``--level``, at the Stokes state of
``--dp``, for variants of the same MUMPS LU, each in its own process (OpenBLAS reads its thread
count at start-up):

``threads-1``  the default: one BLAS thread (what every rank of an MPI study uses)
``threads-N``  one BLAS thread per core (what a one-process study target sets)
``amf``        MUMPS ordering AMF (ICNTL(7) = 2) instead of its automatic choice
``blr``        block low-rank factors (ICNTL(35) = 2, CNTL(7) = 1e-6): approximate factors

Reported per variant: the median time of ``--reps`` steps and its ratio to ``threads-1``, the
ordering MUMPS used (INFOG(7): 2 AMF, 3 SCOTCH, 4 PORD, 5 METIS), the entries of the factors
(INFOG(29)), the factorisation's memory (INFOG(22), MB) and the outlet flux after the steps (the
same to the solver tolerance, except for ``blr``, whose steps are inexact). Debian's MUMPS is
built with PORD only: ICNTL(7) = 3 or 5 falls back to it. Ratios from one run, no assertions.
"""

import argparse
import json
import os
import subprocess
import sys

VARIANTS = {
    "threads-1": ({"OPENBLAS_NUM_THREADS": "1"}, {}),
    "threads-N": ({"OPENBLAS_NUM_THREADS": str(os.cpu_count() or 1)}, {}),
    "amf": ({"OPENBLAS_NUM_THREADS": "1"}, {"icntl_7": "2"}),
    "blr": ({"OPENBLAS_NUM_THREADS": "1"}, {"icntl_35": "2", "cntl_7": "1e-6"}),
}

ap = argparse.ArgumentParser()
ap.add_argument("--shape", default="rectangular")
ap.add_argument("--level", type=int, default=1)
ap.add_argument("--dp", type=float, default=2000.0, help="channel pressure drop (Pa)")
ap.add_argument("--reps", type=int, default=2)
ap.add_argument("--variants", default=",".join(VARIANTS))
ap.add_argument("--child", help=argparse.SUPPRESS)
a = ap.parse_args()


def child(name: str) -> dict:
    import dataclasses

    from common import median, scene, timed
    from petsc4py import PETSc

    from fsi_knot.coupled import fluids
    from fsi_knot.coupled.junction import CoupledJunction

    for key, value in VARIANTS[name][1].items():
        PETSc.Options().setValue("ns_mat_mumps_" + key, value)  # the channels' KSP prefix "ns_"
    fluids.NavierStokesFluid.ns_options = dataclasses.replace(fluids.NavierStokesFluid.ns_options, factors="fresh")
    j = CoupledJunction(scene(a.shape, fidelity="navier-stokes", level=a.level))
    c = j.fluid.solvers["lower"]
    c.stokes(a.dp)
    steps = [timed(c.newton_step, a.dp, 1) for _ in range(a.reps)]
    flow, times = steps[-1][0], [t for _, t in steps]
    F = c._newton.ksp.getPC().getFactorMatrix()
    out = {
        "time": median(times),
        "ordering": F.getMumpsInfog(7),
        "factor_entries": F.getMumpsInfog(29),
        "memory_MB": F.getMumpsInfog(22),
        "Q_out": flow.Q_out,
        "dofs": c.num_dofs,
    }
    j.close()
    return out


if a.child:
    print("RESULT " + json.dumps(child(a.child)), flush=True)
    sys.exit(0)

from common import report  # noqa: E402

rows = {}
for name in a.variants.split(","):
    env = os.environ | VARIANTS[name][0]
    args = [sys.executable, __file__, "--child", name] + sys.argv[1:]
    run = subprocess.run(args, env=env, capture_output=True, text=True, check=True)
    rows[name] = json.loads(run.stdout.split("RESULT ", 1)[1])
    print(name, rows[name], flush=True)
base = rows.get("threads-1")
for r in rows.values():
    if base:
        r["ratio"] = r["time"] / base["time"]
        r["Q_difference"] = abs(r["Q_out"] - base["Q_out"]) / abs(base["Q_out"])
report(f"ns_lu_{a.shape}_L{a.level}", {"shape": a.shape, "level": a.level, "dp": a.dp, "variants": rows})
