"""Why the Navier-Stokes Newton systems are solved by LU: the velocity block defeats AMG and ILU.

The undeformed lower channel at level 0 (a straight duct; rectangular by default). For each
channel pressure drop: converge Navier-Stokes, assemble the Newton Jacobian there, and take its
velocity block ``J_uu`` (viscous + linearised convection). Beside it the Stokes velocity block
``K_uu`` of the same mesh. Each is solved by right-preconditioned GMRES(200) to 1e-8 with one
BoomerAMG V-cycle (the Stokes solver's options) or ILU(0), right-hand side the velocity part of the
Newton residual after a 20 % step in the drop. Printed: iterations (a negative reason: no
convergence), and the smallest diagonal entry of ``J_uu`` relative to the largest viscous one
(negative: convection outweighs viscosity at the cell level).

Usage: ``python ns_velocity_block.py [--shape rectangular] [--drops 250 1000] (Pa)``
"""

import argparse

from common import report

from fsi_knot.fem.compat import PETSc
from fsi_knot.fem.mesh import load_junction
from fsi_knot.fluid.navier_stokes import ChannelNavierStokes, NSOptions
from fsi_knot.fluid.stokes import ITERATIVE_OPTIONS, ChannelStokes, StokesOptions
from geometry.crossing import WINDOW, JunctionGeometry

ap = argparse.ArgumentParser()
ap.add_argument("--shape", default="rectangular")
ap.add_argument("--drops", type=float, nargs="+", default=[250.0, 1000.0])
a = ap.parse_args()

ETA, RHO = 0.9e-3, 1000.0
ch = load_junction(JunctionGeometry(upper_shape=a.shape, lower_shape=a.shape, level=0), layered=True).lower
walls = [ch.wall, WINDOW]
ns = ChannelNavierStokes(ch.mesh, ch.facet_tags, ch.inlet, ch.outlet, walls, ETA, RHO, NSOptions(inlet="do-nothing"))
st = ChannelStokes(ch.mesh, ch.facet_tags, ch.inlet, ch.outlet, walls, ETA, StokesOptions(solver="mumps"))
st.solve()
iu = st.field_index_sets()[0][1]  # velocity rows; both channels number W alike on one mesh
K_uu = st.K.createSubMatrix(iu, iu)
AMG = {k[len("fieldsplit_u_") :]: v for k, v in ITERATIVE_OPTIONS.items() if k.startswith("fieldsplit_u_")}
PCS = {"boomeramg": AMG, "ilu0": {"pc_type": "ilu"}}
opts = PETSc.Options()


def gmres(M, b, name):
    pre = f"nsvb_{name}_"
    for k, v in {**PCS[name], "ksp_type": "gmres", "ksp_gmres_restart": "200", "ksp_pc_side": "right"}.items():
        opts[pre + k] = v
    ksp = PETSc.KSP().create()
    ksp.setOperators(M)
    ksp.setOptionsPrefix(pre)
    ksp.setTolerances(rtol=1e-8, max_it=400)
    ksp.setFromOptions()
    x = b.duplicate()
    ksp.solve(b, x)
    its, reason = ksp.getIterationNumber(), ksp.getConvergedReason()
    ksp.destroy()
    return its if reason > 0 else -its


res = {"shape": a.shape, "dofs": ns.num_dofs, "runs": []}
for dp in a.drops:
    f = ns.solve(dp)
    assert f.converged, f"Navier-Stokes did not converge at {dp} Pa"
    ns.residual(1.2 * dp)
    b_u = ns._newton.b.getSubVector(iu).copy()
    ns._newton.step()  # assembles J at the converged state (the step itself is not used)
    J_uu = ns._newton.A.createSubMatrix(iu, iu)
    d = J_uu.getDiagonal().array
    viscous = K_uu.getDiagonal().array
    ratio = float(d.min() / viscous[viscous < 1].max())  # (the Dirichlet rows hold 1)
    row = {"drop_Pa": dp, "Q_ml_min": f.Q_out * 6e7, "min_diag_J_over_max_viscous": ratio}
    for name in PCS:
        row[f"J_uu_{name}"] = gmres(J_uu, b_u, name)
        row[f"K_uu_{name}"] = gmres(K_uu, b_u, name)
    res["runs"].append(row)
    print(row, flush=True)
report("ns_velocity_block", res)
