"""Membrane solver: spaces, boundary conditions, SNES Newton, continuation, contact.

Design (docs/models/membrane.md): `MembraneSolver` compiles its forms once for a window mesh and a
`fsi_knot.core.params.Membrane`; `solve(load)` can then be called repeatedly with new loads (a
number in Pa, a callable ``q(x)``, a dolfinx Function, and/or an assembled nodal load), starting
from the previous solution (warm start). Mesh creation (`window_mesh`) is separate, so the fluid
coupling can pass its own 2D window mesh.

The constitutive law is an object (`fsi_knot.membrane.laws`, chosen by ``membrane.model``: FvK or
neo-Hookean) that supplies the stored energy of the mid-surface and the virtual work of the load
in terms of the solver's unknowns; the residual is ``δΠ_int − δW_load`` and the Jacobian its UFL
derivative. Everything else here is shared by the laws and never asks which law it has.

Discretisation: mixed P2 × P2 (in-plane u, 2 components; deflection ζ, both functions of the
reference point X), C0 interior penalty for bending (`fsi_knot.membrane.forms`). Unknowns are
scaled, ``ζ = τ ζ̂``, ``u = (τ²/ℓ) û`` with ℓ the shorter window side, and the energy is divided
by ``E τ⁵ / ((1-ν²) ℓ²)``, so that membrane and bending terms of the discrete system are O(1)
whatever the units and thickness.

Nonlinear solve: PETSc SNES (Newton with backtracking line search, MUMPS LU). Contact with the
channel walls is a penalty on the exact gap at the deformed surface's actual position
(`fsi_knot.membrane.contact`), with its semi-smooth linearisation. Load continuation
``q(λ) = q_prev + λ (q_target - q_prev)``, the walls' motion and the contact penalty going along
from the state's to the targets' (docs/models/membrane.md, "Contact"), with adaptive steps (a
step is cut by 4 when Newton fails, grown when it converges quickly); a cold start begins at the
load where the linear deflection is about one thickness and predicts each next state by power-law
scaling of the last one (ζ ∝ λ^p, u ∝ λ^2p, p measured on the path). Newton stops when the
residual is below ``rtol`` times the external load vector (scaled), or at round-off level after a
step < 1e-8.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core import units as U
from ..core.errors import InputError
from ..core.params import Channel, Membrane, Numerics, check_value
from ..fem.compat import (
    MPI,
    PETSc,
    apply_lifting,
    dolfinx,
    eval_expression,
    expression,
    form_vector,
    interpolator,
    mixed_space,
    petsc_vec,
    rectangle_mesh,
    set_bc,
    tensor_space,
    triangle_quadrature_points,
    ufl,
)
from ..fem.transfer import PointEvaluator, match_points
from .contact import (
    SAMPLE_DEGREE,
    Wall,
    channel_depth,  # noqa: F401  (re-exported: the walls of a junction's channels)
    contact_energy,
    lattice,
)
from .laws import DEFAULT_PENALTY, MembraneLaw, membrane_law
from .window import DEFAULT_LEVEL, cells_per_side, check_window

log = logging.getLogger(__name__)
#: SNES converged reasons by value (the membrane's failure messages name the last one)
_SNES_REASONS = {
    v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if not k.startswith("_") and isinstance(v, int)
}

# DEFAULT_PENALTY, the interior-penalty parameter alpha, now lives with the laws (imported above)
#: residual gap fraction kept open by the contact bounds: the scene default (`Numerics.eps_gap`)
DEFAULT_EPS_GAP = Numerics().eps_gap

_GAP_META = dict(dim=U.DIMENSIONLESS, gt=0.0, lt=1.0)

Depth = Wall | Channel | float | None


def window_mesh(
    width: float, length: float, level: int = DEFAULT_LEVEL, comm=None, center: tuple[float, float] = (0.0, 0.0)
):
    """Triangle mesh of the window ``|x - cx| <= width/2, |z - cz| <= length/2`` (m), gdim 2.

    Mesh coordinate x[0] is x (across the lower channel), x[1] is z. "Crossed" diagonals (four
    triangles per square) keep the 4-fold symmetry of a square window.
    """
    nx, nz = cells_per_side(width, length, level)
    comm = MPI.COMM_WORLD if comm is None else comm
    cx, cz = center
    corners = [np.array([cx - width / 2, cz - length / 2]), np.array([cx + width / 2, cz + length / 2])]
    return rectangle_mesh(comm, corners, [nx, nz], diagonal="crossed")


@dataclass(frozen=True)
class MembraneResult:
    """Outcome of one `MembraneSolver.solve` (SI units).

    ζ is the deflection of the material point X (the window point the membrane started at); with
    the in-plane motion u that point sits above ``X + u(X)`` (see `MembraneSolver.spatial_zeta`).

    center_deflection : ζ at the window centre (m), positive into the lower channel.
    mean_deflection : displaced volume / window area (m) (the law's `displaced_volume`:
        ``∫ζ dX`` for FvK, ``∫ζ det(I + ∇u) dX`` for the neo-Hookean law).
    max_deflection : signed ζ of largest magnitude over the dofs (m); max_abs_deflection = |.|.
    max_strain : largest principal mid-plane Green–Lagrange strain of the law (FvK:
        ``sym∇u + ½∇ζ⊗∇ζ``; neo-Hookean: the full ``½(C − I)``), sampled at the P2 nodes and
        centroid of every cell.
    max_stretch : largest principal stretch ``sqrt(1 + 2 max_strain)`` of the same strain.
    max_surface_strain : largest principal strain on either face, ``ε ± (τ/2) ∇∇ζ`` (Kirchhoff).
    max_bending_strain : ``(τ/2) max |principal curvature|``.
    max_slope : ``max |∇ζ|`` (a warning is logged above the law's `slope_limit`: 1 for FvK).
    newton_iterations : all Newton iterations of the solve (rejected steps included; the linear
        predictor solve of a cold start counts as one).
    load_steps / rejected_steps : accepted / cut continuation steps.
    converged : the full target load was reached; otherwise the state is the last accepted
        fraction ``load_fraction`` of the load increment.
    contact_fraction : area fraction in contact with a wall: the fraction of the sample points
        of every cell (`fsi_knot.membrane.contact.lattice`) within 1e-4 h0 of the gap line (or
        past it), weighted by cell area; None without walls.
    max_penetration : largest distance (m) by which the membrane passes the gap line ``ε h`` off
        a wall, at the deformed surface's actual position, over the same sample points (0 out of
        contact; None without walls).
    wall_time : seconds. ``zeta`` / ``u`` : copies of the solution Functions (m).
    start_residual : for a solve that failed before 1e-3 of its load increment, the residual of
        the state it started from under the load it started from, relative to Newton's reference
        (the state was converged there, to ``rtol``, unless the walls' bounds or the contact
        penalty moved since: then the start itself is out of equilibrium); NaN otherwise.
    """

    center_deflection: float
    mean_deflection: float
    max_deflection: float
    max_abs_deflection: float
    max_strain: float
    max_surface_strain: float
    max_bending_strain: float
    max_slope: float
    max_stretch: float
    newton_iterations: int
    load_steps: int
    rejected_steps: int
    converged: bool
    load_fraction: float
    contact_fraction: float | None
    max_penetration: float | None
    wall_time: float
    num_dofs: int
    start_residual: float = math.nan
    zeta: Any = field(default=None, repr=False, compare=False)
    u: Any = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """Scalar fields only (SI), e.g. for JSON."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d.pop("zeta")
        d.pop("u")
        return d


class MembraneSolver:
    """The membrane on a 2D window mesh; compile once, solve many times.

    Parameters
    ----------
    mesh : dolfinx Mesh, 2D triangles, gdim 2, an axis-aligned rectangle (x[0] = x, x[1] = z), m.
    membrane : thickness, E, nu, the law ``model``, in-plane ``edges`` ("immovable": u = 0;
        "sliding": u·n = 0) and ``prestress`` (a uniform in-plane pre-tension N0, N/m, in the
        law's energy; the scales below stay the elastic ones).
    lower_depth, upper_depth : optional walls the membrane can touch: the lower / upper channel
        (`channel_depth`, or the `Channel` itself), or a uniform depth (m). The gap
        ``(1-eps_gap) h(x) ∓ ζ >= 0`` holds at the deformed surface's actual in-plane position x
        (`fsi_knot.membrane.contact`), to the penetration `contact_penetration` of the depth.
        A compliant wall's own motion away from the membrane plane (m) goes into the Function
        ``wall_motion[side]`` on `Vz` (zero: rigid), before a solve.
    eps_gap : residual gap fraction kept open, in (0, 1).
    penalty : interior-penalty parameter alpha (dimensionless) of the law's bending term.
    law : a `fsi_knot.membrane.laws.MembraneLaw` to use instead of ``membrane_law(membrane,
        penalty)`` (e.g. a law with its own parameters); ``membrane`` still sets the edges and
        the scales.
    rtol : Newton tolerance on the residual relative to the load vector (scaled units).
    max_newton, max_steps : Newton iterations per step, continuation steps per solve.
    petsc_options : extra PETSc options (names without prefix, e.g. ``{"snes_monitor": ""}``) for
        this solver's SNES and its KSP/PC (default: MUMPS LU).
    """

    def __init__(
        self,
        mesh,
        membrane: Membrane | None = None,
        *,
        lower_depth: Depth = None,
        upper_depth: Depth = None,
        eps_gap: float = DEFAULT_EPS_GAP,
        penalty: float = DEFAULT_PENALTY,
        rtol: float = 1e-9,
        max_newton: int = 30,
        max_steps: int = 200,
        petsc_options: dict | None = None,
        law: MembraneLaw | None = None,
    ):
        self.membrane = membrane = Membrane() if membrane is None else membrane
        if mesh.topology.dim != 2 or mesh.geometry.dim != 2:
            raise InputError(
                f"mesh: the window mesh must be 2D with gdim 2 (got tdim "
                f"{mesh.topology.dim}, gdim {mesh.geometry.dim})"
            )
        check_value("eps_gap", eps_gap, _GAP_META)
        check_value("penalty", penalty, dict(dim=U.DIMENSIONLESS, gt=0.0, le=1e6))
        self.law = membrane_law(membrane, penalty) if law is None else law
        self.mesh, self.comm = mesh, mesh.comm
        self.eps_gap, self.penalty, self.rtol = eps_gap, penalty, rtol
        self.max_newton, self.max_steps = max_newton, max_steps

        x = mesh.geometry.x[:, :2]
        lo, hi = np.empty(2), np.empty(2)
        self.comm.Allreduce(x.min(axis=0) if len(x) else np.full(2, np.inf), lo, op=MPI.MIN)
        self.comm.Allreduce(x.max(axis=0) if len(x) else np.full(2, -np.inf), hi, op=MPI.MAX)
        self.bbox = (lo, hi)
        self.width, self.length = float(hi[0] - lo[0]), float(hi[1] - lo[1])
        check_window(self.width, self.length)
        self.center = 0.5 * (lo + hi)

        # scales: zeta = Z zeta_hat, u = U u_hat, energy / E_ref
        tau, self.ell = membrane.thickness, min(self.width, self.length)
        self._Z, self._U = tau, tau**2 / self.ell
        self._E_ref = membrane.stretching_stiffness * tau**4 / self.ell**2

        self.V = V = mixed_space(mesh, ("Lagrange", 2, 2), ("Lagrange", 2, None))
        self.Vu, self._u_map = V.sub(0).collapse()
        self.Vz, self._z_map = V.sub(1).collapse()
        self._u_map, self._z_map = np.asarray(self._u_map), np.asarray(self._z_map)
        self._n_owned = V.dofmap.index_map.size_local * V.dofmap.index_map_bs
        self.num_dofs = V.dofmap.index_map.size_global * V.dofmap.index_map_bs

        self._w = dolfinx.fem.Function(V)  # scaled state (u_hat, zeta_hat)
        self._grad_u = None  # (u, ∇u, its interpolation): `_displacement_and_gradient`
        self.load = dolfinx.fem.Function(self.Vz)  # target load q (Pa); may be edited in place
        self._q = dolfinx.fem.Function(self.Vz)  # load in the forms during continuation
        self._q_done = dolfinx.fem.Function(self.Vz)  # load of the current state
        self.nodal_load = None  # target nodal load (N per zeta dof) or None
        self._nodal_done = np.zeros(len(self._z_map))

        self._build_walls(lower_depth, upper_depth)
        self._build_forms()
        self._build_bcs()
        self._build_snes(petsc_options or {})
        self._post = None

    # ------------------------------------------------------------------ setup
    def _build_forms(self) -> None:
        law, mesh = self.law, self.mesh
        c = lambda v: dolfinx.fem.Constant(mesh, PETSc.ScalarType(v))  # noqa: E731
        # the law's coefficients, then the scales (one Constant each: forms compile once)
        self._c = {name: c(value) for name, value in law.constants.items()}
        self._c.update(Z=c(self._Z), U=c(self._U), inv_E=c(1.0 / self._E_ref))
        k = self._c
        uh, zh = ufl.split(self._w)
        u, zeta = k["U"] * uh, k["Z"] * zh
        energy = k["inv_E"] * law.strain_energy(u, zeta, mesh, k)
        if self.walls:
            # the penalty on the gap at the surface's actual in-plane position (law's kinematics)
            self._c["k_contact"] = c(0.0)
            # the penalty's smoothing width: the design penetration at the load scale
            self._c["contact_smoothing"] = c(self.contact_penetration * min(w.height for w in self.walls))
            X = ufl.SpatialCoordinate(mesh)
            x = X + u if law.finite_kinematics else X
            dxc = ufl.dx(metadata={"quadrature_degree": SAMPLE_DEGREE})
            # each wall's own motion away from the membrane plane (compliant walls; m), at the
            # reference point X (it varies over the window's width, u over a fraction of it)
            # (the target motion is `wall_motion`, set by the caller; the forms see `_motion`,
            # which a solve's continuation takes from the motion its state is in equilibrium
            # with, `_motion_done`, to the target together with the load)
            self.wall_motion = {w.side: dolfinx.fem.Function(self.Vz) for w in self.walls}
            self._motion = {w.side: dolfinx.fem.Function(self.Vz) for w in self.walls}
            self._motion_done = {w.side: np.zeros(len(self._z_map)) for w in self.walls}
            motions = [self._motion[w.side] for w in self.walls]
            energy += k["inv_E"] * contact_energy(
                zeta,
                x,
                self.walls,
                self.eps_gap,
                k["k_contact"],
                dxc,
                smoothing=k["contact_smoothing"],
                motions=motions,
            )
            # the gap / h0 on a lattice of every cell (everywhere) and where the penalty acts
            qp = triangle_quadrature_points(SAMPLE_DEGREE)
            gaps = [w.gap(zeta, x, self.eps_gap, d) / w.height for w, d in zip(self.walls, motions)]
            self._gap_exprs = [(expression(g, lattice()), expression(g, qp)) for g in gaps]
            # how far the membrane has moved towards each wall (/ h0): where a wall meets the
            # membrane plane at a clamped edge (the parabola's side walls) gap and move are both 0
            self._toward_exprs = [expression(w.sign * zeta / w.height, lattice()) for w in self.walls]
        v, dw = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        vu, vz = ufl.split(v)
        # residual = internal virtual work - load virtual work (scaled like the energy)
        work = law.load_work(self._q, u, zeta, k["U"] * vu, k["Z"] * vz, k)
        residual = ufl.derivative(energy, self._w, v) - k["inv_E"] * work
        self._F = dolfinx.fem.form(residual)
        self._J = dolfinx.fem.form(ufl.derivative(residual, self._w, dw))
        # external load on the flat membrane, scaled like the residual (for tolerances and the
        # linear predictor; every law's load work reduces to it at zero state)
        vz = ufl.TestFunctions(self.V)[1]
        self._L = dolfinx.fem.form(k["inv_E"] * k["Z"] * self._q * vz * ufl.dx)
        self._mean = dolfinx.fem.form(law.displaced_volume(u, zeta))
        self._A = dolfinx.fem.petsc.create_matrix(self._J)
        self._b = form_vector(self._F)
        self._fext = self._b.duplicate()
        self._nodal_vec = self._b.duplicate()  # scaled nodal load in mixed layout (owned part)
        self._nodal_vec.set(0.0)

    def _build_bcs(self) -> None:
        mesh, V = self.mesh, self.V
        tdim = mesh.topology.dim
        mesh.topology.create_connectivity(tdim - 1, tdim)
        facets = dolfinx.mesh.exterior_facet_indices(mesh.topology)
        (x0, z0), (x1, z1) = self.bbox
        tol = 1e-8 * self.ell
        mid = dolfinx.mesh.compute_midpoints(mesh, tdim - 1, facets)[:, :2] if len(facets) else np.zeros((0, 2))
        on_x = (np.abs(mid[:, 0] - x0) < tol) | (np.abs(mid[:, 0] - x1) < tol)
        on_z = (np.abs(mid[:, 1] - z0) < tol) | (np.abs(mid[:, 1] - z1) < tol)
        bad = self.comm.allreduce(int(np.sum(~(on_x | on_z))), op=MPI.SUM)
        if bad:
            raise InputError(
                f"mesh: {bad} boundary facets are not on the edges of the bounding box; "
                "the window mesh must be an axis-aligned rectangle"
            )
        zero = PETSc.ScalarType(0.0)

        def bc(sub, fac):
            dofs = dolfinx.fem.locate_dofs_topological(sub, tdim - 1, fac)
            return dolfinx.fem.dirichletbc(zero, dofs, sub)

        ux, uz = V.sub(0).sub(0), V.sub(0).sub(1)
        self.bcs = [bc(V.sub(1), facets)]  # zeta = 0 (the slope is clamped by Nitsche terms)
        if self.membrane.edges == "immovable":
            self.bcs += [bc(ux, facets), bc(uz, facets)]
        else:  # sliding: only the normal in-plane displacement is held
            self.bcs += [bc(ux, facets[on_x]), bc(uz, facets[on_z])]

    def _build_walls(self, lower_depth: Depth, upper_depth: Depth) -> None:
        """The walls the membrane can touch (`fsi_knot.membrane.contact.Wall`) and what the
        contact measures need: cell areas, and a penalty stiffness set per solve."""
        self.walls = tuple(
            Wall.of(d, side) for d, side in ((lower_depth, "lower"), (upper_depth, "upper")) if d is not None
        )
        self.contact_load_scale = None  # Pa; None: the largest target load of each solve
        self._k_scale = None  # the load scale the penalty was last set for
        self.wall_motion = {}  # side: the wall's own motion away from the membrane plane (Vz, m)
        self._motion, self._motion_done = {}, {}  # the forms' motion, the state's (`_apply_load_fraction`)
        self._m0 = None
        self.contact_stiffness = 0.0  # Pa/m, the penalty of the last solve (its target)
        self._k_done, self._k0 = 0.0, 0.0  # the penalty the state is in equilibrium with; a solve's start's
        if not self.walls:
            return
        # the in-plane displacement dofs at each zeta dof's node (for the predictor's clip)
        zx = self.Vz.tabulate_dof_coordinates()[:, :2]
        ux = self.Vu.tabulate_dof_coordinates()[:, :2]
        idx = match_points(zx, ux, 1e-9 * self.ell)
        if np.any(idx < 0):
            raise RuntimeError("membrane: the in-plane and deflection dofs do not share their nodes")
        self._node_u = np.stack([self._u_map[2 * idx], self._u_map[2 * idx + 1]], axis=1)
        ncell = self.mesh.topology.index_map(2).size_local
        cells = np.arange(ncell, dtype=np.int32)
        area = expression(0.5 * abs(ufl.JacobianDeterminant(self.mesh)), np.array([[1.0 / 3.0, 1.0 / 3.0]]))
        self._cell_area = eval_expression(area, self.mesh, cells).ravel()

    def _build_snes(self, options: dict) -> None:
        snes = PETSc.SNES().create(self.comm)
        prefix = f"fsi_membrane_{id(self)}_"
        snes.setOptionsPrefix(prefix)
        opts = PETSc.Options()
        # Newton with backtracking; full steps with contact (measured on the paper's membrane at
        # 30-80 kPa: the penalty's semi-smooth Newton takes 10-40 % fewer iterations)
        defaults = {
            "snes_linesearch_type": "basic" if self.walls else "bt",
            "ksp_type": "preonly",
            "pc_type": "lu",
            "pc_factor_mat_solver_type": "mumps",
        }
        for k, v in {**defaults, **options}.items():
            opts[prefix + k] = v
        snes.setType("newtonls")
        snes.setFunction(self._residual, self._b)
        snes.setJacobian(self._jacobian, self._A)
        snes.setConvergenceTest(self._converged)
        self._fnorm_ext = 1.0
        snes.setFromOptions()
        for k in list(defaults) + list(options):
            opts.delValue(prefix + k)
        self.snes = snes
        # a separate linear solver for the linear (small-deflection) predictor
        ksp = PETSc.KSP().create(self.comm)
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType("mumps")
        self._ksp = ksp

    # ------------------------------------------------------------------ callbacks
    def _set_state(self, x: PETSc.Vec) -> None:
        x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        w = petsc_vec(self._w)
        x.copy(w)
        w.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)

    def _residual(self, snes, x, b) -> None:
        self._set_state(x)
        with b.localForm() as bl:
            bl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(b, self._F)
        apply_lifting(b, [self._J], [self.bcs], x0=[x], alpha=-1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        b.axpy(-1.0, self._nodal_vec)
        set_bc(b, self.bcs, x, -1.0)

    def _converged(self, snes, it, norms):
        """Newton convergence test (scaled units; ``f`` = norm of the external load vector).

        Converged when ``|F| <= rtol |f|``, or when the last Newton step was below 1e-8 of the
        state while ``|F| <= 1e-5 |f|`` (on fine meshes round-off keeps |F| above rtol |f|;
        Newton's quadratic convergence makes the state exact to ~1e-16 after such a step).
        """
        xnorm, step, fnorm = norms
        R = PETSc.SNES.ConvergedReason
        if not math.isfinite(fnorm):
            return R.DIVERGED_FNORM_NAN
        if fnorm <= self.rtol * self._fnorm_ext:
            return R.CONVERGED_FNORM_ABS
        if it > 0 and step <= 1e-8 * xnorm and fnorm <= 1e-5 * self._fnorm_ext:
            return R.CONVERGED_SNORM_RELATIVE
        if it >= self.max_newton:
            return R.DIVERGED_MAX_IT
        return R.ITERATING

    def _jacobian(self, snes, x, A, P) -> None:
        self._set_state(x)
        A.zeroEntries()
        dolfinx.fem.petsc.assemble_matrix(A, self._J, bcs=self.bcs)
        A.assemble()

    # ------------------------------------------------------------------ loads
    def set_load(self, q) -> None:
        """Set the target pressure load q (Pa, positive along +ζ, into the lower channel).

        ``q``: a number, a callable ``q(x)`` (x of shape (3, n); x[0] = x, x[1] = z), or a dolfinx
        Function on this mesh (interpolated into the P2 load space). The Function `load` may
        also be edited in place between solves.
        """
        if isinstance(q, dolfinx.fem.Function):
            if q.function_space == self.Vz or q.function_space == self.load.function_space:
                self.load.x.array[:] = q.x.array
            else:
                self.load.interpolate(q)
        elif callable(q):
            self.load.interpolate(lambda x: np.broadcast_to(np.asarray(q(x), dtype=float), x.shape[1]).copy())
        else:
            check_value("load", q, dict(dim=U.PRESSURE, ge=-1e9, le=1e9))
            self.load.x.array[:] = float(q)
        if not np.all(np.isfinite(self.load.x.array)):
            raise InputError("load: must be finite")

    def set_nodal_load(self, f) -> None:
        """Set an assembled nodal load (N per ζ dof, i.e. ∫ q φ_i), added to the pressure load.

        ``f``: a Function on `Vz` (its vector holds the nodal forces), a local array over the dofs
        of `Vz` (ghosts included; only owned entries are used), or None to remove it.
        """
        if f is None:
            self.nodal_load = None
            return
        arr = f.x.array if isinstance(f, dolfinx.fem.Function) else np.asarray(f, dtype=float)
        if arr.shape != (len(self._z_map),):
            raise InputError(f"nodal_load: expected {len(self._z_map)} local values, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InputError("nodal_load: must be finite")
        self.nodal_load = arr.copy()

    def state(self) -> tuple:
        """A copy of the current state (scaled solution, its load, its nodal load, the contact
        penalty and the walls' motion it is in equilibrium with): what `restore` takes back
        (several membranes of one mesh can share a solver, e.g. a knot's units)."""
        motion = {side: m.copy() for side, m in self._motion_done.items()}
        w, q, n = self._w.x.array.copy(), self._q_done.x.array.copy(), self._nodal_done.copy()
        return w, q, n, self._k_done or self.contact_stiffness, motion

    def restore(self, state) -> None:
        """Return to a state from `state` (the next `solve` continues from it), with the penalty it
        was in equilibrium with: a penalty a later solve raised would put the restored state out
        of equilibrium (an unsteady step retried after a failed attempt that raised it ten-fold
        started at a residual 70 times the load's, and its membrane Newton took no load step)."""
        w, q, n, k, motion = state
        self._w.x.array[:] = w
        for side, m in motion.items():
            self._motion_done[side][:] = m
            self._motion[side].x.array[:] = m
        self._q_done.x.array[:] = q
        self._nodal_done[:] = n
        if self.walls and k > 0:
            self.contact_stiffness = self._k_done = k
            self._c["k_contact"].value = k

    def reset(self) -> None:
        """Forget the current state (zero deflection at zero load)."""
        self._w.x.array[:] = 0.0
        self._q_done.x.array[:] = 0.0
        self._nodal_done[:] = 0.0
        for side, m in self._motion_done.items():  # (the flat state is in equilibrium with any walls)
            m[:] = self.wall_motion[side].x.array
            self._motion[side].x.array[:] = m

    # ------------------------------------------------------------------ continuation
    def _apply_load_fraction(self, lam: float, q0: np.ndarray, n0: np.ndarray) -> float:
        """Put q0 + lam (target - q0) into the forms, and the walls' motion from the state's to the
        target's alike (`wall_motion`); return the norm of the external load."""
        self._q.x.array[:] = q0 + lam * (self.load.x.array - q0)
        self._walls_at(lam)
        nodal_t = self.nodal_load if self.nodal_load is not None else np.zeros_like(n0)
        nodal = n0 + lam * (nodal_t - n0)
        self._nodal_vec.set(0.0)
        own = self._z_map < self._n_owned
        self._nodal_vec.array_w[self._z_map[own]] = nodal[own] * (self._Z / self._E_ref)
        self._current_nodal = nodal
        with self._fext.localForm() as fl:
            fl.set(0.0)
        dolfinx.fem.petsc.assemble_vector(self._fext, self._L)
        self._fext.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._fext.axpy(1.0, self._nodal_vec)
        set_bc(self._fext, self.bcs, alpha=0.0)
        return self._fext.norm()

    def _walls_at(self, lam: float) -> None:
        """Put the walls' motion and the contact penalty at the load fraction ``lam`` of a solve
        into the forms (`_motion`, ``k_contact``): from its state's (`_m0`, `_k0`) to the targets."""
        for side, m0 in (self._m0 or {}).items():
            self._motion[side].x.array[:] = m0 + lam * (self.wall_motion[side].x.array - m0)
        if self.walls:
            self._c["k_contact"].value = self._penalty_at(lam)

    def _penalty_at(self, lam: float) -> float:
        """The contact penalty at a load fraction: from the state's (`_k_done`) to the target
        (`contact_stiffness`) geometrically. A penalty raised tenfold or more at once (a solve whose
        penetration passed its bound, `solve`) put the state's contact force out of balance by as
        much, and Newton failed at the start of the next solve (at 1e3 times the load's residual,
        a floor moved 5 % of its depth into the membrane)."""
        k0, k1 = self._k0, self.contact_stiffness
        if k0 <= 0.0 or k1 <= 0.0 or k0 == k1:
            return k1
        return k0 * (k1 / k0) ** lam

    def _unit_load_norm(self) -> float:
        """Norm of the external load vector of a uniform 1 Pa (scaled units; computed once): the
        floor of Newton's reference load, for a solve from zero load to zero load."""
        if getattr(self, "_f_unit", None) is None:
            self._q.x.array[:] = 1.0
            with self._fext.localForm() as fl:
                fl.set(0.0)
            dolfinx.fem.petsc.assemble_vector(self._fext, self._L)
            self._fext.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            set_bc(self._fext, self.bcs, alpha=0.0)
            self._f_unit = self._fext.norm()
            self._q.x.array[:] = 0.0
        return self._f_unit

    def _linear_solution(self) -> PETSc.Vec:
        """Small-deflection solution at the current load (Jacobian at zero state)."""
        x = petsc_vec(self._w).duplicate()
        x.set(0.0)
        self._jacobian(None, x, self._A, self._A)
        self._residual(None, x, self._b)
        self._ksp.setOperators(self._A)
        dx = x.duplicate()
        self._ksp.solve(self._b, dx)
        dx.scale(-1.0)
        return dx

    def _zeta_norm(self, x: PETSc.Vec) -> float:
        own = self._z_map[self._z_map < self._n_owned]
        loc = np.max(np.abs(x.array_r[own])) if len(own) else 0.0
        return self.comm.allreduce(loc, op=MPI.MAX)

    def _scale_state(self, x: PETSc.Vec, r: float, p: float) -> PETSc.Vec:
        """Copy of x with zeta scaled by r^p and u by r^(2p) (homogeneous-path predictor)."""
        y = x.copy()
        own_z = self._z_map[self._z_map < self._n_owned]
        own_u = self._u_map[self._u_map < self._n_owned]
        y.array_w[own_z] *= r**p
        y.array_w[own_u] *= r ** (2 * p)
        return y

    def solve(self, load=None, *, nodal_load=None, warm_start: bool = True) -> MembraneResult:
        """Solve for the target load (see `set_load`), continuing from the current state.

        ``warm_start=False`` restarts from zero deflection. Returns a `MembraneResult`; on failure
        (``converged=False``) the state is left at the last accepted load fraction and a warning
        is logged.
        """
        t0 = time.perf_counter()
        if load is not None:
            self.set_load(load)
        if nodal_load is not None:
            self.set_nodal_load(nodal_load)
        if not warm_start:
            self.reset()
        self._set_contact_stiffness()
        res = self._solve_load(t0)
        for _ in range(self.CONTACT_RETRIES):
            pen = self._penalty_penetration
            if not (res.converged and pen > 0.5 * self.penetration_tol):
                break
            # the contact pressure is more concentrated than the load scale assumed: stiffen
            # the penalty (to a tenth of the accepted penetration where it acts) and solve the
            # same load again from this state
            self.contact_stiffness *= max(4.0, 10.0 * pen / self.penetration_tol)
            log.info(
                "membrane: penetration %.2g of the depth; penalty raised to %.3g Pa/m", pen, self.contact_stiffness
            )
            its = res.newton_iterations
            res = self._solve_load(t0)
            res = dataclasses.replace(res, newton_iterations=res.newton_iterations + its)
        return res

    #: how often a solve may stiffen its contact penalty when the penetration exceeds its bound
    CONTACT_RETRIES = 3
    #: the penetration the penalty is designed for, at a contact pressure equal to the load scale,
    #: and the largest one accepted where it acts (the penalty stiffens above half of it), as
    #: fractions of the wall's depth h0; between those points the P2 surface may pass the line by
    #: an interpolation error that the penalty cannot remove (`MembraneResult.max_penetration`)
    contact_penetration = 2e-5
    penetration_tol = 1e-3

    def _set_contact_stiffness(self) -> None:
        """The penalty k = p / (δ h0) (Pa/m) from the load scale p (`contact_load_scale`, or the
        largest target load), δ = `contact_penetration` and the shallowest wall's h0. With a set
        `contact_load_scale`, k is kept (as raised by a solve) until the scale changes: the
        coupling iterations of one point see one penalty."""
        if not self.walls:
            return
        p = self.contact_load_scale
        if p is None:
            loc = float(np.max(np.abs(self.load.x.array), initial=0.0))
            p = self.comm.allreduce(loc, op=MPI.MAX)
        elif p == self._k_scale:
            return  # the same load scale (a coupled point's iterations): keep k, raised or not
        self._k_scale = p
        h0 = min(w.height for w in self.walls)
        self.contact_stiffness = max(float(p), 1.0) / (self.contact_penetration * h0)
        self._c["k_contact"].value = self.contact_stiffness

    def _solve_load(self, t0: float) -> MembraneResult:
        """Continuation from the current state to the target load (the body of `solve`)."""
        q0, n0 = self._q_done.x.array.copy(), self._nodal_done.copy()
        # the walls move with the load: a compliant wall's iterate that moved a floor into the
        # state would start the continuation out of equilibrium (a coupled iterate's membrane
        # then failed at its start, at 0.6-7.9e3 times the load's residual)
        self._m0 = {side: m.copy() for side, m in self._motion_done.items()}
        self._k0 = self._k_done  # ... and so does the penalty (`_penalty_at`)
        x = petsc_vec(self._w).copy()
        loaded = bool(np.any(q0) or np.any(n0))
        homogeneous = self._zeta_norm(x) == 0.0 and not self.comm.allreduce(loaded, op=MPI.LOR)
        its = rejected = steps = 0
        last_reason, renewed = 0, False
        lam, dlam = 0.0, 1.0
        history = [(0.0, x.copy())]
        x_lin = None
        # Newton's tolerance is relative to the larger of the step's load and the load the solve
        # starts from (unloading to zero: the target's is 0, and a contact penalty's smoothing
        # keeps the residual of the flat state from being exactly 0)
        f_start = max(self._apply_load_fraction(0.0, q0, n0), self._unit_load_norm())
        if homogeneous:
            fnorm = self._apply_load_fraction(1.0, q0, n0)
            if fnorm == 0.0:  # zero load on a zero state: nothing to do
                self._accept(1.0, q0, n0)
                return self._result(0, 0, 0, True, 1.0, t0)
            x_lin = self._linear_solution()
            its += 1
            zmax = self._zeta_norm(x_lin)  # in units of tau
            dlam = min(1.0, 1.0 / zmax) if zmax > 0 else 1.0
        while lam < 1.0 and steps + rejected < self.max_steps:
            lam_try = min(1.0, lam + dlam)
            if 1.0 - lam_try < 1e-12:
                lam_try = 1.0
            fnorm = self._apply_load_fraction(lam_try, q0, n0)
            guess = self._predict(history, lam_try, homogeneous, x_lin)
            self._clip(guess)
            self._fnorm_ext = max(fnorm, f_start)
            self.snes.setTolerances(max_it=self.max_newton)
            self.snes.solve(None, guess)
            n_it, reason = self.snes.getIterationNumber(), self.snes.getConvergedReason()
            its += n_it
            last_reason = reason
            failed_solve = reason == PETSc.SNES.ConvergedReason.DIVERGED_LINEAR_SOLVE
            if failed_solve and not renewed and self._renew_factorisation():
                renewed = True
                continue  # the same increment again, its factorisation analysed afresh
            renewed = False
            ok = reason > 0 and np.isfinite(self.snes.getFunctionNorm())
            log.debug("membrane step lam=%.4g its=%d reason=%d", lam_try, n_it, reason)
            if ok:
                steps += 1
                x = guess
                lam = lam_try
                history.append((lam, x.copy()))
                history = history[-2:]
                self._set_state(x)
                grow = 4.0 if n_it <= 4 else (2.0 if n_it <= 8 else 1.0)
                dlam = dlam * grow
            else:
                rejected += 1
                dlam *= 0.25
                if dlam < 1e-10:
                    break
        converged = lam >= 1.0
        self._set_state(history[-1][1])
        start = math.nan
        if not converged and lam < 1e-3:  # did it fail at its start? (the load barely moved)
            self._apply_load_fraction(0.0, q0, n0)
            x0 = history[0][1]
            self._residual(None, x0, self._b)
            start = self._b.norm() / f_start
            self._set_state(history[-1][1])
        self._accept(lam, q0, n0)
        if not converged and self.comm.rank == 0:
            log.warning(
                "membrane: Newton failed to reach the target load (fraction %.3g after %d steps, %d rejected%s; "
                "the last Newton run: %s)",
                lam,
                steps,
                rejected,
                "" if math.isnan(start) else f"; the start's residual {start:.2g} of the reference",
                _SNES_REASONS.get(last_reason, str(last_reason)),
            )
        return dataclasses.replace(self._result(its, steps, rejected, converged, lam, t0), start_residual=start)

    def _mumps_error(self) -> int:
        """INFOG(1) of the last MUMPS factorisation of the Newton system (0: none or not MUMPS)."""
        pc = self.snes.getKSP().getPC()
        if pc.getFactorSolverType() != "mumps":
            return 0
        return int(pc.getFactorMatrix().getMumpsInfog(1))

    def _renew_factorisation(self) -> bool:
        """After a failed linear solve: when MUMPS ran out of workspace (INFOG(1) = -8, -9, -11,
        -14), drop the factorisation so that the next one analyses the current Jacobian afresh
        and say so. The analysis (its pivot order and workspace estimate, which depend on the
        matrix' values) is otherwise made once, for the first Jacobian, and a stiffer contact
        penalty's delayed pivots exceed it: doubling the allowance (ICNTL(14)) five times did not
        help on the conforming 32 kPa point, a fresh analysis did. False: another failure."""
        code = self._mumps_error()
        if code not in (-8, -9, -11, -14):
            return False
        self.snes.getKSP().getPC().reset()  # keeps its type and factor solver (`_build_snes`)
        self.factorisations_renewed += 1
        log.info("membrane: MUMPS workspace too small (INFOG(1) = %d); the factorisation is analysed afresh", code)
        return True

    #: how often the solver analysed its factorisation afresh (`_renew_factorisation`)
    factorisations_renewed = 0

    def _clip(self, x: PETSc.Vec) -> None:
        """Keep a predicted state's nodes off the walls: each ζ dof within the gap line above its
        node's actual position (a predictor far past a wall costs the penalty's Newton many
        iterations; the solution itself is set by the penalty)."""
        if not self.walls:
            return
        own = self._z_map < self._n_owned
        zi, ui = self._z_map[own], self._node_u[own]
        pos = self.Vz.tabulate_dof_coordinates()[own, :2]
        if self.law.finite_kinematics:
            pos = pos + self._U * x.array_r[ui]
        z = x.array_r[zi] * self._Z
        for w in self.walls:
            d = self._motion[w.side].x.array[own]
            line = w.sign * w.gap(0.0 * z, pos, self.eps_gap, d)  # the gap line's ζ (m)
            z = np.minimum(z, line) if w.sign > 0 else np.maximum(z, line)
        x.array_w[zi] = z / self._Z

    def _predict(self, history, lam_try, homogeneous, x_lin) -> PETSc.Vec:
        lam1, x1 = history[-1]
        if homogeneous and lam1 == 0.0:
            y = x_lin.copy()
            y.scale(lam_try)
            return y
        if homogeneous:
            p = 1.0
            if len(history) > 1 and history[-2][0] > 0.0:
                lam0, x0 = history[-2]
                z0, z1 = self._zeta_norm(x0), self._zeta_norm(x1)
                if z0 > 0 and z1 > 0:
                    p = min(1.0, max(1.0 / 3.0, math.log(z1 / z0) / math.log(lam1 / lam0)))
            return self._scale_state(x1, lam_try / lam1, p)
        if len(history) > 1:
            lam0, x0 = history[-2]
            y = x1.copy()
            y.axpy((lam_try - lam1) / (lam1 - lam0), x1 - x0)
            return y
        return x1.copy()

    def _accept(self, lam: float, q0: np.ndarray, n0: np.ndarray) -> None:
        self._q_done.x.array[:] = q0 + lam * (self.load.x.array - q0)
        self._walls_at(lam)
        for side, m in self._motion_done.items():
            m[:] = self._motion[side].x.array
        if self.walls:
            self._k_done = float(self._c["k_contact"].value)
        nodal_t = self.nodal_load if self.nodal_load is not None else np.zeros_like(n0)
        self._nodal_done[:] = n0 + lam * (nodal_t - n0)

    # ------------------------------------------------------------------ output
    @property
    def zeta(self):
        """Deflection ζ (m) as a new Function on `Vz` (positive into the lower channel)."""
        z = dolfinx.fem.Function(self.Vz, name="zeta")
        z.x.array[:] = self._Z * self._w.x.array[self._z_map]
        return z

    @property
    def u(self):
        """In-plane displacement u (m) as a new Function on `Vu`."""
        u = dolfinx.fem.Function(self.Vu, name="u")
        u.x.array[:] = self._U * self._w.x.array[self._u_map]
        return u

    def deflection_at(self, points) -> np.ndarray:
        """ζ (m) at points (n, 2) or (n, 3) (x, z), on every process (collective).

        The points are reference (material) points X: ζ there is the deflection of the membrane
        point that started at X (see `spatial_deflection_at` for the deflection above a window
        point). Each process evaluates the points in its part of the mesh (up to 1e-3 of a cell
        size outside it, so that points on the boundary are found); the found values are averaged
        over the processes, NaN where no process found a point.
        """
        return self._values_at(points, self.zeta)

    def displacement_at(self, points) -> np.ndarray:
        """In-plane displacement u (m), shape (n, 2), at reference points (collective; see
        `deflection_at`)."""
        return self._values_at(points, self.u)

    def _values_at(self, points, function) -> np.ndarray:
        """Values of ``function`` at reference points (collective; see `deflection_at`)."""
        return self._all_values_at(points, (function,))[0]

    def _all_values_at(self, points, functions) -> list[np.ndarray]:
        """Values of each of ``functions`` at reference points, located once (collective)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        ev = PointEvaluator(self.mesh, pts[:, :2], outside="nan", tol=1e-3)
        found = ev.inside
        cnt = self.comm.allreduce(found.astype(int), op=MPI.SUM)
        out = []
        for function in functions:
            vals = ev(function)
            mask = found if vals.ndim == 1 else found[:, None]
            tot = self.comm.allreduce(np.where(mask, vals, 0.0), op=MPI.SUM)
            c = cnt if vals.ndim == 1 else cnt[:, None]
            with np.errstate(invalid="ignore"):
                out.append(np.where(c > 0, tot / np.maximum(c, 1), np.nan))
        return out

    def deformed_positions(self) -> np.ndarray:
        """(n, 2) in-plane positions ``X + u(X)`` (m) of the local ζ dofs (collective).

        Where the membrane point of each ζ dof sits over the window: a pressure known at window
        points (e.g. a fluid's) belongs at these positions, ``q(X) = p(X + u(X))``.
        """
        X = self.Vz.tabulate_dof_coordinates()[:, :2]
        return X + self._all_ranks(X, self.displacement_at)

    def _all_ranks(self, X: np.ndarray, f) -> np.ndarray:
        """f of every rank's local points, evaluated collectively; this rank's part."""
        parts = self.comm.allgather(X)
        vals = f(np.concatenate(parts))
        start = sum(len(p) for p in parts[: self.comm.rank])
        return vals[start : start + len(X)]

    def spatial_deflection_at(self, points, *, tol: float = 1e-12, max_iter: int = 30) -> np.ndarray:
        """ζ (m) of the membrane above the window points x (n, 2) (collective).

        The membrane point above x started at the X that solves ``X + u(X) = x``; found by
        Newton's method on that map, whose Jacobian is ``I + ∇u`` (∇u of the P2 u interpolated
        exactly into DG1; points kept in the window, whose edges map onto themselves), to ``tol``
        of the window size in ``|X + u(X) - x|``. Equal to `deflection_at` where u = 0 (FvK
        treats u as a small correction: use `deflection_at`). NaN where it does not converge.
        The fixed point ``X <- x - u(X)`` this replaced contracts only by |∇u| per iteration (25
        iterations a call on the pressed conforming membrane, as long as its solve); Newton takes 3-4.
        """
        x = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
        lo, hi = self.bbox
        u, grad = self._displacement_and_gradient()
        zeta = self.zeta
        X = x.copy()
        eye = np.eye(2)
        for _ in range(max_iter):
            # ζ with u and ∇u at each iterate (the points located once): the converged one's is the answer
            uX, G, zX = self._all_values_at(X, (u, grad, zeta))
            r = X + uX - x
            live = np.all(np.isfinite(r), axis=1) & np.all(np.isfinite(G), axis=1)
            if float(np.max(np.abs(r[live]), initial=0.0)) <= tol * self.ell:
                return np.where(live, zX, np.nan)
            J = eye + G[live].reshape(-1, 2, 2)  # J[i, j] = delta_ij + du_i/dX_j
            X[live] = np.clip(X[live] - np.linalg.solve(J, r[live][..., None])[..., 0], lo, hi)
            X[~live] = self.center  # (not found: evaluated harmlessly, NaN at the end)
        return np.full(len(x), np.nan)

    def _displacement_and_gradient(self):
        """u (m) and ∇u (dimensionless, DG1: exact for the P2 u) of the current state, as
        Functions kept by the solver (the interpolation compiled once)."""
        if self._grad_u is None:
            u = dolfinx.fem.Function(self.Vu, name="u")
            g = dolfinx.fem.Function(tensor_space(self.mesh, "DG", 1), name="grad_u")
            self._grad_u = (u, g, interpolator(g, ufl.grad(u)))
        u, g, interpolate = self._grad_u
        u.x.array[:] = self._U * self._w.x.array[self._u_map]
        interpolate()
        return u, g

    def spatial_zeta(self):
        """The deflection above the window points, ``ζ(X(x))``, as a new Function on `Vz` (m).

        What a fluid whose mesh follows the membrane vertically over fixed window points should
        see (collective). Equals `zeta` when u = 0.
        """
        f = dolfinx.fem.Function(self.Vz, name="zeta_spatial")
        x = self.Vz.tabulate_dof_coordinates()[:, :2]
        f.x.array[:] = self._all_ranks(x, self.spatial_deflection_at)
        return f

    def surface_zeta(self):
        """The membrane surface's deflection above the window's ζ dofs, as a new Function on `Vz` (m).

        What a fluid whose mesh follows the membrane vertically over fixed window points should
        see: `spatial_zeta` for a law with finite kinematics (neo-Hookean), `zeta` for FvK, whose
        kinematics neglect the in-plane motion (collective).
        """
        return self.spatial_zeta() if self.law.finite_kinematics else self.zeta

    def load_points(self) -> np.ndarray:
        """(n, 2) window points (m) where the load on each local ζ dof acts (collective).

        `deformed_positions` for a law with finite kinematics, the dof coordinates for FvK: a
        pressure field known at window points p(x) is applied as ``q(X) = p(load point of X)``.
        """
        if self.law.finite_kinematics:
            return self.deformed_positions()
        return self.Vz.tabulate_dof_coordinates()[:, :2].copy()

    def _post_expressions(self):
        if self._post is None:
            k = self._c
            uh, zh = ufl.split(self._w)
            u, zeta = k["U"] * uh, k["Z"] * zh
            eps = self.law.strain(u, zeta)
            kap = self.law.curvature(u, zeta)
            pts = np.array([[0, 0], [1, 0], [0, 1], [0.5, 0.5], [0, 0.5], [0.5, 0], [1 / 3, 1 / 3]], dtype=float)
            expr = ufl.as_vector(
                [eps[0, 0], eps[0, 1], eps[1, 1], kap[0, 0], kap[0, 1], kap[1, 1], ufl.grad(zeta)[0], ufl.grad(zeta)[1]]
            )
            self._post = expression(expr, pts)
        return self._post

    def _result(self, its, steps, rejected, converged, lam, t0) -> MembraneResult:
        zeta, u = self.zeta, self.u
        comm = self.comm
        n_own_z = self.Vz.dofmap.index_map.size_local
        zl = zeta.x.array[:n_own_z]
        i = int(np.argmax(np.abs(zl))) if len(zl) else -1
        loc = (float(abs(zl[i])), float(zl[i])) if i >= 0 else (0.0, 0.0)
        zmax_abs, zmax = max(comm.allgather(loc))
        zc = float(self.deflection_at(self.center[None, :])[0])
        zmean = comm.allreduce(dolfinx.fem.assemble_scalar(self._mean), op=MPI.SUM) / (self.width * self.length)

        ncell = self.mesh.topology.index_map(2).size_local
        cells = np.arange(ncell, dtype=np.int32)
        vals = eval_expression(self._post_expressions(), self.mesh, cells).reshape(ncell, -1, 8)
        e11, e12, e22, k11, k12, k22, g1, g2 = np.moveaxis(vals, -1, 0)

        def pmax(a, b, c):
            return 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b**2)

        h = 0.5 * self.membrane.thickness
        kap_abs = np.maximum(np.abs(pmax(k11, k12, k22)), np.abs(pmax(-k11, -k12, -k22)))
        surf = np.maximum(
            pmax(e11 + h * k11, e12 + h * k12, e22 + h * k22), pmax(e11 - h * k11, e12 - h * k12, e22 - h * k22)
        )

        def gmax(a):
            return comm.allreduce(float(np.max(a)) if a.size else -np.inf, op=MPI.MAX)

        contact = penetration = None
        self._penalty_penetration = 0.0
        if self.walls:
            contact, penetration, self._penalty_penetration = self._contact_measures()
        slope = gmax(np.hypot(g1, g2))
        if slope > self.law.slope_limit and comm.rank == 0:
            log.warning(
                "membrane: max slope |grad zeta| = %.2f; the %s model (slopes up to %g) is "
                "outside its range of validity",
                slope,
                self.law.name,
                self.law.slope_limit,
            )
        max_strain = gmax(pmax(e11, e12, e22))
        return MembraneResult(
            center_deflection=zc,
            mean_deflection=float(zmean),
            max_deflection=zmax,
            max_abs_deflection=zmax_abs,
            max_strain=max_strain,
            max_surface_strain=gmax(surf),
            max_bending_strain=h * gmax(kap_abs),
            max_slope=slope,
            max_stretch=math.sqrt(max(1.0 + 2.0 * max_strain, 0.0)),
            newton_iterations=int(its),
            load_steps=int(steps),
            rejected_steps=int(rejected),
            converged=bool(converged),
            load_fraction=float(lam),
            contact_fraction=contact,
            max_penetration=penetration,
            wall_time=time.perf_counter() - t0,
            num_dofs=int(self.num_dofs),
            zeta=zeta,
            u=u,
        )

    def _contact_measures(self) -> tuple[float, float, float]:
        """(contact area fraction, largest penetration (m), largest penetration / wall depth h0
        where the penalty acts): the first two on a lattice of every cell
        (`fsi_knot.membrane.contact.lattice`), at the surface's actual position."""
        ncell = self.mesh.topology.index_map(2).size_local
        cells = np.arange(ncell, dtype=np.int32)
        active = np.zeros((ncell, len(lattice())), dtype=bool)
        metres = at_quadrature = 0.0
        thr = 0.1 * self.penetration_tol
        for wall, (everywhere, penalised), toward in zip(self.walls, self._gap_exprs, self._toward_exprs):
            g = eval_expression(everywhere, self.mesh, cells).reshape(ncell, -1)  # gap / h0
            moved = eval_expression(toward, self.mesh, cells).reshape(ncell, -1)
            # in contact: within a tenth of the accepted penetration of the gap line (a P2
            # surface pressed on a wall by the penalty wobbles about the line by ~1e-5 h0), away
            # from the clamped edges
            active |= (g < thr) & (moved > thr)
            metres = max(metres, -float(np.min(g, initial=0.0)) * wall.height)
            gq = eval_expression(penalised, self.mesh, cells)
            at_quadrature = max(at_quadrature, -float(np.min(gq, initial=0.0)))
        metres = self.comm.allreduce(metres, op=MPI.MAX)
        at_quadrature = self.comm.allreduce(at_quadrature, op=MPI.MAX)
        area = self._cell_area[:ncell]
        num = self.comm.allreduce(float(np.sum(area * active.mean(axis=1))), op=MPI.SUM)
        den = self.comm.allreduce(float(np.sum(area)), op=MPI.SUM)
        return num / den, metres, at_quadrature


def solve_window(
    width: float,
    length: float,
    load,
    membrane: Membrane | None = None,
    *,
    level: int = DEFAULT_LEVEL,
    comm=None,
    **solver_options,
) -> MembraneResult:
    """Membrane-only scene: build `window_mesh`, a `MembraneSolver`, and solve for ``load`` (Pa)."""
    mesh = window_mesh(width, length, level, comm)
    return MembraneSolver(mesh, membrane, **solver_options).solve(load)
