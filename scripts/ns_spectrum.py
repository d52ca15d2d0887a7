"""Where a steady top-rung point stops being the flow (issue 36, docs/models/unsteady.md "Where it
fails"): the spectra of a converged steady point, seeded from a study's results file.

* ``channel`` (default): the linear stability of one channel's steady flow on the point's fixed
  geometry, its drop prescribed: the eigenvalues ``λ`` (1/s) of ``J v = λ M v`` nearest 0, ``J``
  the Jacobian of the steady residual, ``M`` the velocity mass (ρ), the developed inlet's profile
  dofs and the walls held (a perturbation does not change the inflow's profile). With
  ``M du/dt = -F`` a mode grows where ``Re λ < 0``; ``Im λ/2π`` is its frequency (Hz). The channel
  is then continued in its own drop, ``--factors`` times the point's, and the spectrum taken at
  each converged drop: a real eigenvalue crossing 0 with Q going on smoothly is a steady
  bifurcation of the branch (not a fold: there Q(drop) turns), a complex pair crossing a Hopf one.
  Shift-invert Arnoldi (scipy ARPACK, a sparse LU of ``J``): serial only.
* ``coupled``: the eigenvalues of the steady coupled map's Jacobian ``dG/dx`` (``G`` one coupling
  evaluation: fluid, membrane, walls; finite differences of ``1e-4 |x|``, each evaluation solved
  to the fluid's tolerance). A real eigenvalue reaching +1 is a limit point of the coupled steady
  branch; ``|λ| < 1`` throughout means the plain fixed point contracts there.

One JSON line per spectrum on stdout and in ``-o``.

Usage: python scripts/ns_spectrum.py [channel|coupled] --dp 20e3 [--side lower]
           [--factors 1 1.2 1.4 1.5 1.6 1.7 2] [--study studies/top_rung.toml]
           [--seed archive/top_rung.h5] [-k 6] -o OUT.jsonl
Measured (conforming top rung, level 0; docs/models/unsteady.md): a few minutes per spectrum.
"""

import argparse
import json
import logging
import shutil
import tempfile
import time
from pathlib import Path

import dolfinx.fem.petsc
import numpy as np
import scipy.sparse as sp
import ufl
from mpi4py import MPI
from scipy.sparse.linalg import LinearOperator, eigs, splu

from fsi_knot.coupled.knot import coupled_solver
from fsi_knot.fem.compat import assemble_matrix_into
from fsi_knot.results.writer import RunWriter
from fsi_knot.study.spec import load_study

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("kind", nargs="?", default="channel", choices=("channel", "coupled"))
ap.add_argument("--dp", type=float, nargs="+", required=True, help="the steady points (Pa), solved in this order")
ap.add_argument("--side", default="lower", choices=("upper", "lower"))
ap.add_argument("--factors", type=float, nargs="+", default=[1.0, 1.2, 1.4, 1.5, 1.6, 1.7, 2.0])
ap.add_argument("--study", default="studies/top_rung.toml")
ap.add_argument("--seed", default="archive/top_rung.h5", help="results file whose checkpoint seeds the points")
ap.add_argument("-k", type=int, default=6, help="eigenvalues per spectrum")
ap.add_argument("-o", "--output", required=True)
a = ap.parse_args()
if MPI.COMM_WORLD.size != 1:
    ap.error("serial only (the spectra use a scipy LU)")

logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s: %(message)s")  # as the CLI does

spec = load_study(a.study).runs[0]
copy = Path(tempfile.mkdtemp()) / "seed.h5"  # the writer may touch the file it reads
shutil.copy(a.seed, copy)
seed = RunWriter(copy, spec.path)
out = open(a.output, "w")
t0 = time.perf_counter()


def emit(row):
    row["wall"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(row), flush=True)
    out.write(json.dumps(row) + "\n")
    out.flush()


def csr(A):
    ai, aj, av = A.getValuesCSR()
    return sp.csr_matrix((av, aj, ai), shape=A.getSize())


def pairs(lam):
    order = np.argsort(np.abs(lam))
    return [[float(lam[i].real), float(lam[i].imag)] for i in order]


def channel_spectrum(ch, k):
    """λ nearest 0 of J v = λ M v at the channel's current state (module docstring)."""
    nt = ch._newton
    ch._residual(ch._dp)  # the state's constraints and drop
    assemble_matrix_into(nt.A, nt._J, nt.bcs)
    J = csr(nt.A)
    u, v = ufl.TrialFunctions(ch.W)[0], ufl.TestFunctions(ch.W)[0]
    Mp = dolfinx.fem.petsc.assemble_matrix(dolfinx.fem.form(ch.density * ufl.inner(u, v) * ufl.dx))
    Mp.assemble()
    M = csr(Mp)
    Mp.destroy()
    held = [np.asarray(bc.dof_indices()[0]) for bc in nt.bcs]
    if nt._mode is not None:
        held.append(np.asarray(nt._mode[0]))
    free = np.ones(J.shape[0], bool)
    free[np.concatenate(held).astype(np.int64)] = False
    Jf, Mf = J[free][:, free].tocsc(), M[free][:, free].tocsr()
    lu = splu(Jf, permc_spec="COLAMD")
    mu, _ = eigs(LinearOperator(Jf.shape, matvec=lambda x: lu.solve(Mf @ x), dtype=float), k=k, which="LM", tol=1e-6)
    return pairs(1.0 / mu)


with coupled_solver(spec.scene, MPI.COMM_WORLD) as j:
    j.seed(seed.seeds(), flow=seed.flow_seed(), unsteady=seed.unsteady_points())
    for dp in a.dp:
        r = j.solve_steady(dp)
        emit({"dp": dp, "converged": r.converged, "Q": r.Q, "message": r.message})
        if not r.converged:
            continue
        if a.kind == "channel":
            ch = j.fluid.solvers[a.side]
            d0 = ch._dp
            for f in a.factors:
                if f != 1.0:
                    flow = ch.solve(f * d0)
                    ok, reached, Q = bool(flow.converged), float(flow.dp), float(flow.Q_out)
                else:
                    ok, reached, Q = True, d0, float(ch.fluxes()[1])
                row = {"dp": dp, "side": a.side, "factor": f, "drop": f * d0, "converged": ok, "reached": reached}
                emit({**row, "Q": Q, "lambda": channel_spectrum(ch, a.k)})
                if not ok:
                    break
        else:
            xs = j._converged[-1][1].copy()
            j.membrane.contact_load_scale = abs(dp)

            def G(x, dp=dp):
                j.fluid.tighten(0.0)  # each evaluation to the fluid's tolerance
                return j._evaluate(dp, x)[0]

            g0 = G(xs)
            eps = 1e-4 * np.linalg.norm(xs)

            def jv(v, g0=g0, xs=xs, eps=eps):
                v = np.real(np.asarray(v).ravel())
                nv = np.linalg.norm(v)
                return np.zeros_like(xs) if nv == 0 else (G(xs + eps * v / nv) - g0) / eps * nv

            n = len(xs)
            lam = eigs(LinearOperator((n, n), matvec=jv, dtype=float), k=a.k, ncv=max(20, 2 * a.k + 1), tol=1e-3)[0]
            residual = float(np.linalg.norm(g0 - xs) / np.linalg.norm(xs))
            emit({"dp": dp, "coupled": True, "fixed_point_residual": residual, "lambda": pairs(lam)[::-1]})
