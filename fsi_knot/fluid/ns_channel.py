"""One Navier-Stokes channel's discretisation, shared by the steady solver and the time integrator.

    rho (u·∇)u - ∇·(eta ∇u) + ∇p = 0,   ∇·u = 0        (plus rho ∂u/∂t for the integrator)

Taylor-Hood P2-P1 on one channel's meshed part, with the conventions of `ChannelStokes`
(fluid/stokes.py): the same mesh, facet tags, no-slip walls (channel walls and the membrane
window) and moving mesh (`set_displacement`, `x_ref`, `min_jacobian_ratio`). Forms:
`forms.navier_stokes_residual` (pure UFL, any dimension). `NSChannel` holds what the steady
solver (`navier_stokes.ChannelNavierStokes`: Newton with continuation) and the time integrator
(`ns_unsteady.UnsteadyChannel`: BDF2 on the moving mesh) share: the spaces, walls and ports, the
developed inlet, the backflow term, the Newton system with its LU factors (`NSOptions.factors`),
a Newton run with backtracking and its stall test, the channel's state, and one Newton step
staged with its exact sensitivity to the pressure drop (`stage_step`/`commit_step`: what the
coupled junction's network needs). A subclass adds its terms to the residual (`_extra_terms`).

**Ports.** The inlet carries ``p_in = Δp``, the outlet ``p_out = 0``: the problem depends only on
the difference (adding a constant to both port pressures adds it to ``p`` and changes nothing
else), so the channel is solved in the gauge ``p_out = 0`` and a caller with an outlet pressure
``P`` adds ``P`` to the pressure field. The natural condition of the Laplacian form,
``eta ∂u/∂n - p n = -p_port n`` (do-nothing), is exact for developed flow at a port, where
``(u·∇)u = 0`` as well: in a straight channel the Navier-Stokes flow with these ports is the
Stokes (Poiseuille) flow at any Reynolds number. Discretely this holds exactly where the discrete
Stokes flow is the exact one (a 2D channel: the parabola is P2); in a 3D duct the discrete Stokes
flow is developed only to the discretisation error, and convection carries that error downstream.
Two treatments of the upstream port (`NSOptions.inlet`):

``developed`` (default)  the velocity on the upstream port is the unit Stokes profile of that port
               (computed once, on the reference geometry, with do-nothing ports) times a free
               amplitude; the test functions are restricted alike, so the pressure condition
               holds in the mean of that profile (its virtual work: ``∫ (eta ∂u/∂n - p n)·φ ds =
               -p_in ∫ φ·n ds``). A Galerkin restriction of the do-nothing problem, exact for
               developed inflow, and the inflow of an advection-dominated problem is a Dirichlet
               condition again. The upstream port is the inlet for ``Δp >= 0``, the outlet below.
``do-nothing``  the natural condition on both ports. At an inflow port it admits the kinetic
               energy of any disturbance (``-(rho/2) ∫_in |δu|² u·n > 0``), and it amplifies the
               discretisation error of the near-port flow as Re grows. Measured (3D box duct
               1 x 0.5 mm, h/3 tetrahedra, tests/fluid/test_navier_stokes.py): NS/Stokes - 1 =
               -2e-5 at Re_Dh = 10, +5e-3 at 40, no convergence from 50; on the paper's lower
               channel at level 0 (undeformed: a straight duct) -3.9 % at window Re' = 10 and no
               convergence at 50. With ``developed``: |NS/Stokes - 1| <= 7e-4 up to Re_Dh = 300 on
               that duct.

**Backflow.** Where fluid re-enters through the downstream port, the do-nothing condition lets
kinetic energy in and Newton can fail. The verification problems and the undeformed junction
channels have none; `NSOptions.backflow` = 1 adds the directional stabilisation
``-(rho/2) min(u·n, 0) u·v`` on the downstream port of the current flow direction (the outlet
for ``Δp >= 0``, the inlet below; Braack & Mucha 2014), which vanishes where the flow leaves (off
by default here; the coupled junction switches it on, docs/models/navier-stokes.md). It is
never applied on the upstream port, where it would remove half the dynamic pressure
(inconsistent with developed flow). Its work ``-(rho/2) ∫ min(u·n, 0)|u|² >= 0`` enters the
discrete energy identity below.


**Energy.** Testing the discrete equations with ``(v, q) = (u_h, -p_h)`` gives the DISCRETE
identity (solver tolerance; the Laplacian dissipation ``∫ eta ∇u:∇u``, `forms.energy_form`, is the
one that matches the weak form exactly, as for Stokes)

    Δp Q_in = ∫ eta ∇u_h:∇u_h + ∫ rho (∇u_h u_h)·u_h  [+ backflow work]

and testing the continuity equation with ``q = 1`` gives ``Q_in = Q_out`` (discrete). The
physical balance "port power = dissipation + kinetic-energy flux out" replaces the convective
work by ``∫_∂Ω (rho/2)|u|² u·n``; for the plain convective form the two differ by
``-(rho/2) ∫ div(u_h) |u_h|²`` (a discretisation error), for the skew-symmetric form
(`NSOptions.skew`) they are equal (a discrete identity).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from ..fem.compat import (
    MPI,
    NewtonSystem,
    PETSc,
    cell_geometry,
    dolfinx,
    form_vector,
    free_petsc_garbage,
    function_space,
    mixed_space,
    set_bc,
    ufl,
)
from . import forms
from .stokes import DIRECT_LIMIT

log = logging.getLogger(__name__)
INLETS = ("developed", "do-nothing")
FACTORS = ("auto", "fresh", "kept", "released")


@dataclass(frozen=True)
class NSOptions:
    """Newton options of a channel (solver internals)."""

    rtol: float = 1e-10  # converged when |F(w)| <= rtol |F(0)|
    max_it: int = 20  # Newton iterations per continuation step
    max_halvings: int = 6  # continuation: at most this many halvings of the Δp step in one solve
    divergence: float = 1e4  # a Newton run stops when |F| exceeds this times its starting value
    backtracks: int = 4  # halvings of a Newton step that does not reduce |F| (0: plain Newton)
    # a Newton run stops (failed) when its last `stall` iterations did not bring |F| below half the
    # best value before them (0: never). Newton in its basin, damped or not, does that easily; out
    # of it |F| wanders on a plateau or grows, and a run left to max_it or to the divergence bound
    # cost up to max_it factorisations for nothing (measured in docs/models/navier-stokes.md, "Cost of a failure")
    stall: int = 4
    inlet: str = "developed"  # "developed" (inflow profile = Stokes port profile x a free amplitude) or "do-nothing"
    backflow: float = 0.0  # directional backflow stabilisation on the downstream port (0 off, 1 full)
    skew: bool = False  # Temam's skew-symmetric convective form instead of (∇u u)·v
    # the LU factors of a channel's Newton steps (`NewtonSystem`): "fresh" (a factorisation per
    # step, kept until the next), "kept" (each step solved by GMRES preconditioned with the factors
    # of an earlier Jacobian, renewed when GMRES needs more than refactor_after iterations; as
    # the Stokes solver's "reuse") or "released" (fresh, and freed after every step: a junction's
    # two channels never hold factors at the same time). "auto": "fresh" up to
    # stokes.DIRECT_LIMIT dofs, "kept" above, where a factorisation costs about 50 solves with
    # it (docs/models/navier-stokes.md)
    factors: str = "auto"
    refactor_after: int = 25
    # pseudo-transient continuation where the continuation in Δp fails (0: off): at most this
    # many implicit-Euler pseudo-time steps at the target Δp from the last converged state, one
    # Newton iteration each, the step growing as the steady residual falls (SER: tau = ptc_tau0
    # |F_0| / |F|); it finds steady states that Newton's basin around the branch misses
    ptc_steps: int = 0
    ptc_tau0: float = 1e-4  # first pseudo-time step (s): a fraction of the window's convective time
    # pseudo-transient continuation stops (failed) when the steady residual exceeds this times its
    # start (measured: a failing run went from 0.38 to 6e4 in its 100 steps)
    ptc_divergence: float = 100.0
    # where that fails too (or is off): at most this many steps of the physical transient (`march`,
    # implicit Euler with step march_dt, Newton per step) from the last converged state scaled to the
    # target, until the steady residual is below march_settle, then Newton (0: off); it reaches
    # steady states whose basin neither the continuation nor the pseudo-time path enters
    march_steps: int = 0
    march_dt: float = 1e-4  # s
    march_settle: float = 2e-3  # first steady residual to try Newton from (then a quarter, ...)
    march_retries: int = 2  # halvings of a time step whose Newton iteration fails (then the march fails)
    # the fallback march stops, unsettled, when the smallest steady residual of its last
    # march_window steps is not below 0.8 x that of the march_window steps before (0: never): a
    # flow that does not settle keeps a residual plateau (docs/models/navier-stokes.md, "Cost of a failure")
    march_window: int = 30

    def __post_init__(self):
        if self.inlet not in INLETS:
            raise ValueError(f"inlet = {self.inlet!r}: one of {', '.join(INLETS)}")
        if self.factors not in FACTORS:
            raise ValueError(f"factors = {self.factors!r}: one of {', '.join(FACTORS)}")
        if self.refactor_after < 1:
            raise ValueError(f"refactor_after = {self.refactor_after}: at least 1")


@dataclass(frozen=True)
class NSFlow:
    """State of a Navier-Stokes channel after `ChannelNavierStokes.solve` or `newton_step` (SI).

    Pressures are in the gauge ``p_out = 0`` (add the outlet pressure to the field).
    """

    dp: float  # pressure drop inlet - outlet (Pa) of the state: the target, or when not converged
    #            the last Δp the continuation reached on this geometry (0: none)
    Q_in: float  # flux into the inlet (m^3/s; area per second in 2D)
    Q_out: float  # flux out of the outlet
    newton_iterations: int  # Newton iterations of this call (all continuation steps)
    continuation_steps: int  # accepted Δp steps (1: the target was reached directly)
    converged: bool  # |F| <= rtol |F(0)| at the end
    residual: float  # |F(w)| / |F(0)| at the end (not converged: of the last failed Newton run)
    energy: float  # ∫ eta ∇u:∇u (W)
    convective_work: float  # ∫ rho (∇u u)·u (W; with the skew term when `skew`)
    kinetic_energy_flux: float  # Σ_ports ∫ (rho/2)|u|^2 u·n (W, net out)
    backflow_work: float  # work of the backflow term (W; 0 when off)
    time: float  # wall time (s)

    @property
    def R(self) -> float:
        """Secant resistance ``Δp / Q_out`` (Pa s/m^3); NaN without flow (Δp = 0: undefined)."""
        return self.dp / self.Q_out if self.Q_out != 0 else math.nan

    @property
    def power(self) -> float:
        """Power input by the ports, ``Σ p_port Q_into_port`` = ``Δp Q_in`` (W)."""
        return self.dp * self.Q_in


class _Newton(NewtonSystem):
    """`NewtonSystem` whose residual skips the lifting of the Dirichlet values where the state
    already takes them. The lifting adds ``J (g - w)`` over the Dirichlet columns, exactly zero
    then (every Newton step puts ``w = g`` on those dofs, and the walls' ``g = 0`` stays under
    any linear combination of states), but it assembles the Jacobian over the cells that touch
    them: measured 0.15 s of a 0.18 s residual on a level-0 junction channel (28.6k dofs). With
    a velocity inlet whose value just changed it is done as before."""

    def residual(self) -> float:
        if self._gap is None:
            self._gap = self.x.duplicate()
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        with self._gap.localForm() as loc:
            loc.set(0.0)
        set_bc(self._gap, self.bcs, self.x, 1.0)  # g - w on the Dirichlet rows, 0 elsewhere
        if self._gap.norm(PETSc.NormType.NORM_INFINITY) != 0.0:
            return super().residual()
        with self.b.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(self.b, self._F)
        return self._finish_residual()

    _gap = None

    def destroy(self) -> None:
        if self._gap is not None:
            self._gap.destroy()
            self._gap = None
        super().destroy()


class NSChannel:
    """Taylor-Hood Navier-Stokes on ``mesh`` with pressure ports ``inlet``/``outlet`` and no-slip
    ``walls`` (constructed like `ChannelStokes`, plus ``density``): what the steady solver and the
    time integrator share (module docstring). Not used by itself.

    Parameters
    ----------
    mesh : dolfinx Mesh (2D or 3D, P1 geometry)
    facet_tags : MeshTags of the boundary facets
    inlet, outlet : int
        Facet tags of the ports (``p = Δp`` at the inlet, 0 at the outlet).
    walls : sequence of int
        Facet tags with no slip (channel walls and the membrane window; a boundary that is
        neither a wall nor a port is a do-nothing boundary at zero pressure).
    viscosity, density : float
        Dynamic viscosity (Pa s) and density (kg/m^3).
    options : NSOptions
    x_ref : array, optional
        The reference (undeformed) node coordinates, default the mesh's coordinates now: a second
        solver on a mesh that another one has moved passes that one's `x_ref`.
    inflow : callable, optional
        A velocity inlet instead of the pressure inlet: ``u = s inflow(x)`` on the inlet facets
        (``inflow(x)`` as for ``Function.interpolate``, m/s; ``s`` = `inflow_scale`, 1 at first);
        the inlet's pressure port and the developed-inlet option are then not used (a benchmark's
        inflow, e.g. DFG).
    """

    def __init__(
        self,
        mesh,
        facet_tags,
        inlet: int,
        outlet: int,
        walls,
        viscosity: float,
        density: float,
        options=None,
        x_ref=None,
        inflow=None,
    ):
        self.mesh, self.opt = mesh, options or NSOptions()
        self.viscosity, self.density = float(viscosity), float(density)
        self.comm = mesh.comm
        gdim = mesh.geometry.dim
        self.W = mixed_space(mesh, ("Lagrange", 2, gdim), ("Lagrange", 1, None))
        V, _ = self.W.sub(0).collapse()
        fdim = mesh.topology.dim - 1
        wall_facets = np.concatenate([facet_tags.find(t) for t in walls] + [np.zeros(0, np.int32)]).astype(np.int32)
        dofs = dolfinx.fem.locate_dofs_topological((self.W.sub(0), V), fdim, wall_facets)
        self.bcs = [dolfinx.fem.dirichletbc(dolfinx.fem.Function(V), dofs, self.W.sub(0))]
        self._wall_dofs = np.asarray(dofs[0])
        self._inflow = None  # (Function of V, its values for s = 1) of a velocity inlet
        if inflow is not None:
            g = dolfinx.fem.Function(V)
            g.interpolate(inflow)
            in_dofs = dolfinx.fem.locate_dofs_topological((self.W.sub(0), V), fdim, facet_tags.find(inlet))
            # the walls' no-slip wins where they meet the inlet (the bcs are applied in order)
            self.bcs.append(dolfinx.fem.dirichletbc(g, in_dofs, self.W.sub(0)))
            self._inflow = (g, g.x.array.copy())
        self.inflow_scale = 1.0
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=facet_tags)
        self.ds = ds
        ports = (ds(inlet), ds(outlet))
        self._p_in = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))
        p_out = dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0))  # the gauge
        # backflow factors of (inlet, outlet): on the downstream port of the current flow direction
        self._beta = (
            dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0)),
            dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0)),
        )
        backflow = self._beta if self.opt.backflow else 0.0
        self.w = dolfinx.fem.Function(self.W)
        test = self._test = ufl.TestFunction(self.W)
        u_, v_ = ufl.split(self.w)[0], ufl.split(test)[0]
        advecting, extra = self._extra_terms(u_, v_)
        self._residual_args = dict(
            viscosity=self.viscosity,
            density=self.density,
            ds_ports=ports,
            p_ports=(self._p_in, p_out),
            backflow=backflow,
            skew=self.opt.skew,
            advecting=advecting,
        )
        F = forms.navier_stokes_residual(self.w, test, **self._residual_args)
        if extra is not None:
            F += extra
        self._F_ufl = F
        self.factors = self.opt.factors
        if self.factors == "auto":
            self.factors = "kept" if self.num_dofs > DIRECT_LIMIT else "fresh"
        self._release = self.factors == "released"
        refactor_after = self.opt.refactor_after if self.factors == "kept" else 0
        self._newton = _Newton(F, self.w, self.bcs, prefix="ns_", refactor_after=refactor_after)
        u, _ = ufl.split(self.w)
        compile_ = dolfinx.fem.form
        self._scalars = {
            "Q_in": compile_(-forms.flux(u, ds(inlet))),
            "Q_out": compile_(forms.flux(u, ds(outlet))),
            "energy": compile_(forms.energy_form(u, self.viscosity)),
            "convective_work": compile_(
                forms.convective_work(u, self.density)
                + (0.5 * self.density * ufl.div(u) * ufl.inner(u, u) * ufl.dx if self.opt.skew else 0)
            ),
            "kinetic_energy_flux": compile_(
                forms.kinetic_energy_flux(u, self.density, ds(inlet))
                + forms.kinetic_energy_flux(u, self.density, ds(outlet))
            ),
            "backflow_work": compile_(
                forms.backflow_work(u, self.density, ds(inlet), self._beta[0])
                + forms.backflow_work(u, self.density, ds(outlet), self._beta[1])
            ),
        }
        # the outlet flux as a linear functional of w (a vector: Q_out = q·w), for `stage_step`
        self._q_form = compile_(forms.flux(ufl.split(ufl.TestFunction(self.W))[0], ds(outlet)))
        self._affine = None  # (q, d, s) PETSc work vectors of `stage_step`, made on first use
        self._staged = None  # (dp0, s): the staged step
        # |F(0)| per Pa of pressure drop: the inlet port load with the Dirichlet rows zeroed
        unit = dolfinx.fem.form(forms.port_load(self.W, ds(inlet)))
        b = dolfinx.fem.petsc.assemble_vector(unit)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        set_bc(b, self.bcs, None, 0.0)
        self._unit_load = b.norm()
        b.destroy()
        self._inflow_load = 0.0  # |F(0)| of the unit inflow (a velocity inlet): its Dirichlet rows
        if self._inflow is not None:
            self._inflow_load = self._newton.residual()  # w = 0, p_in = 0: the rows w - g
        self.x_ref = mesh.geometry.x.copy() if x_ref is None else np.array(x_ref, dtype=float)
        self._dp = 0.0  # Δp of the current state w
        self._last = None  # (Δp, copy of w.x.array, geometry count) of the last converged state
        self._geometry = 0  # counts set_displacement calls
        self.port_profiles = {}  # developed inlet: {+1: inlet, -1: outlet} (dofs, unit Stokes velocity there)
        self._upstream = 0  # the port (+1 inlet, -1 outlet) whose profile is constrained now (0: none)
        if self.opt.inlet == "developed" and self._inflow is None:
            moved = mesh.geometry.x.copy()
            mesh.geometry.x[:] = self.x_ref  # the profiles of the reference geometry
            self._set_port_profiles(facet_tags.find(inlet), facet_tags.find(outlet), fdim)
            mesh.geometry.x[:] = moved

    def _extra_terms(self, u, v):
        """``(advecting velocity or None, extra residual terms or None)``: what a subclass adds to
        `forms.navier_stokes_residual` (``u``, ``v``: the velocity of the state and its test
        function). Called once by the constructor, before the Newton system is built; the extra
        terms must vanish (and add nothing to the Jacobian) until the subclass switches them on,
        since the developed inlet's profile is a Stokes solve of the residual as built."""
        return None, None

    def residual_functional(self, test):
        """The residual ``F(w; test)`` as a number-valued UFL form, ``test`` a Function of `W`
        (e.g. ``(ψ e_i, 0)`` with ψ = 1 on a body's dofs: minus the force on the body, the
        discrete reaction of Babuška-Miller), every term of the residual included."""
        return ufl.replace(self._F_ufl, {self._test: test})

    def _set_port_profiles(self, inlet_facets, outlet_facets, fdim) -> None:
        """Developed inlet: the unit Stokes solution (do-nothing ports, reference geometry) gives
        the inflow profile at either port; the upstream port's velocity is then constrained to
        that profile times a free amplitude (`NewtonSystem.set_mode`, `_constrain`)."""
        self.w.x.array[:] = 0.0
        self._residual(1.0)
        self._newton.step()  # = the unit Stokes solve
        self._done_with_factors()
        for sign, facets in ((1, inlet_facets), (-1, outlet_facets)):
            dofs = np.concatenate(
                [
                    dolfinx.fem.locate_dofs_topological(self.W.sub(0).sub(c), fdim, facets)
                    for c in range(self.mesh.geometry.dim)
                ]
            )
            dofs = np.setdiff1d(np.unique(dofs), self._wall_dofs).astype(np.int32)
            self.port_profiles[sign] = (dofs, self.w.x.array[dofs].copy())
        self.w.x.array[:] = 0.0

    def _port_side(self, dp: float) -> int:
        """The upstream port (+1 the inlet, -1 the outlet) of the flow at the drop ``dp``: the
        inlet for ``dp >= 0`` (a steady flow goes down its drop). The time integrator sets it by
        the flow's own direction instead (`ns_unsteady.UnsteadyChannel`)."""
        return 1 if dp >= 0 else -1

    def _constrain(self, dp: float) -> None:
        """Constrain the upstream port of the flow at the drop ``dp`` (developed inlet)."""
        side = self._port_side(dp)
        if self.port_profiles and side != self._upstream:
            self._newton.set_mode(*self.port_profiles[side])
            self._newton.project()
            self._upstream = side

    def _done_with_factors(self) -> None:
        """``factors = "released"``: free the LU factors once the solves with them are done."""
        if self._release:
            self._newton.release()

    @property
    def n_factorizations(self) -> int:
        """Numeric LU factorisations so far (one per Newton iteration, plus one for the port
        profiles of a developed inlet)."""
        return self._newton.factorizations

    # ---- geometry ---------------------------------------------------------------------------------
    @property
    def num_dofs(self) -> int:
        im = self.W.dofmap.index_map
        return im.size_global * self.W.dofmap.index_map_bs

    def set_displacement(self, dy: np.ndarray) -> None:
        """Move the geometry nodes vertically: ``y = y_ref + dy`` (dy per local geometry node, m).
        The state is kept: the next solve starts from it (warm start on the new geometry)."""
        self.mesh.geometry.x[:, 1] = self.x_ref[:, 1] + dy
        self._geometry += 1

    def set_motion(self, d: np.ndarray) -> None:
        """Move the geometry nodes: ``x = x_ref + d`` (d per local geometry node, (n, 3), m); the
        state is kept, as by `set_displacement`."""
        self.mesh.geometry.x[:] = self.x_ref + d
        self._geometry += 1

    def min_jacobian_ratio(self) -> float:
        """min over cells of det J(current) / det J(reference) (global; <= 0 means an inverted cell)."""
        tdim = self.mesh.topology.dim
        ncells = self.mesh.topology.index_map(tdim).size_local
        dm = cell_geometry(self.mesh)[:ncells]

        def dets(x):
            x = x[:, :tdim]
            return np.linalg.det(np.stack([x[dm[:, i]] - x[dm[:, 0]] for i in range(1, tdim + 1)], axis=1))

        local = float(np.min(dets(self.mesh.geometry.x) / dets(self.x_ref))) if ncells else np.inf
        return self.comm.allreduce(local, op=MPI.MIN)

    def destroy(self) -> None:
        """Free the solver's PETSc objects now (petsc4py 3.18 frees nothing when a wrapper goes)."""
        if self._affine is not None:
            for v in self._affine:
                v.destroy()
            self._affine = None
        if self._newton is not None:
            self._newton.destroy()
            self._newton = None
        free_petsc_garbage(self.comm)

    # ---- state --------------------------------------------------------------------------------------
    def _set_dp(self, dp: float) -> None:
        self._p_in.value = dp
        down = 1 if self._port_side(dp) > 0 else 0  # the downstream port (1 the outlet, 0 the inlet)
        self._beta[down].value = self.opt.backflow
        self._beta[1 - down].value = 0.0

    def _load_state(self, dp_from: float, values: np.ndarray | None, dp_to: float) -> None:
        """w = values scaled from Δp ``dp_from`` to ``dp_to`` (zero state when None or dp_from == 0)."""
        if values is None or dp_from == 0.0:
            self.w.x.array[:] = 0.0
        else:
            self.w.x.array[:] = values * (dp_to / dp_from)

    def state(self) -> tuple[float, np.ndarray]:
        """``(Δp, copy of w.x.array)`` of the current state, for `restore`."""
        return self._dp, self.w.x.array.copy()

    def restore(self, state: tuple[float, np.ndarray]) -> None:
        """Put back a state taken by `state` (the values as they are, on the current geometry)."""
        self._dp = state[0]
        self.w.x.array[:] = state[1]

    def fluxes(self) -> tuple[float, float]:
        """``(Q_in, Q_out)`` of the current state (m^3/s; area per second in 2D)."""
        s = self._scalars_now(("Q_in", "Q_out"))
        return s["Q_in"], s["Q_out"]

    def last_converged(self) -> tuple[float, np.ndarray] | None:
        """``(Δp, copy of w.x.array)`` of the last converged steady state (on whatever geometry it
        was computed), None if there is none."""
        return None if self._last is None else (self._last[0], self._last[1].copy())

    def reset(self) -> None:
        """Forget the state: the next `solve` starts from Stokes."""
        self.w.x.array[:] = 0.0
        self._dp, self._last = 0.0, None

    def _residual(self, dp: float) -> float:
        """|F(w)| / |F(0)| at the current state for pressure drop ``dp``."""
        self._constrain(dp)
        self._set_dp(dp)
        norm = self._newton.residual()
        scale = self._scale(dp)
        return norm / scale if scale > 0 else (0.0 if norm == 0 else math.inf)

    def _scale(self, dp: float) -> float:
        """``|F(0)|`` of the drop ``dp``: the port load (the Dirichlet rows zeroed), plus the unit
        inflow's rows times `inflow_scale` for a velocity inlet."""
        return abs(dp) * self._unit_load + abs(self.inflow_scale) * self._inflow_load

    def set_inflow(self, scale: float, inflow=None) -> None:
        """A velocity inlet: ``u = scale inflow(x)`` on the inlet from now on; ``inflow``: a new
        profile (callable as for ``Function.interpolate``), else the one given before."""
        if self._inflow is None:
            raise ValueError("set_inflow: this channel has a pressure inlet (no inflow was given)")
        g, unit = self._inflow
        if inflow is not None:
            g.interpolate(inflow)
            unit = g.x.array.copy()
            self._inflow = (g, unit)
        g.x.array[:] = float(scale) * unit
        self.inflow_scale = float(scale)

    def _newton_run(self, dp: float, max_it: int, tol: float | None = None) -> tuple[float, int]:
        """Newton iterations from the current state until the relative residual is <= ``tol``
        (default ``rtol``), diverged, stalled (`NSOptions.stall`) or ``max_it``; returns
        (relative residual, iterations)."""
        tol = self.opt.rtol if tol is None else tol
        r = r0 = self._residual(dp)
        its, history = 0, [r0]
        while its < max_it and r > tol:
            r_prev = r
            self._newton.step()
            self._done_with_factors()
            its += 1
            r = self._residual(dp)
            # backtracking: halve a step that did not reduce |F| (w -= dw was taken; add back halves)
            lam = 1.0
            for _ in range(self.opt.backtracks):
                if math.isfinite(r) and r < r_prev:
                    break
                lam *= 0.5
                self._newton.x.axpy(lam, self._newton.dx)
                r = self._residual(dp)
            history.append(r)
            if not math.isfinite(r) or r > self.opt.divergence * max(r0, 1.0):
                break
            k = self.opt.stall
            if k and its >= k and not min(history[-k:]) < 0.5 * min(history[:-k]):
                break
        log.debug("Newton at dp = %.6g Pa: %d iterations, residual %.3e -> %.3e", dp, its, r0, r)
        return r, its

    def _scalars_now(self, names=None) -> dict:
        """The scalars of the current state (all, or those ``names``)."""
        red = lambda f: self.comm.allreduce(dolfinx.fem.assemble_scalar(f), op=MPI.SUM)
        return {k: red(self._scalars[k]) for k in (names or self._scalars)}

    def _flow(self, dp, its, steps, r, t0) -> NSFlow:
        free_petsc_garbage(self.comm)  # this call's temporaries (collective, like the solve)
        return NSFlow(
            dp=dp,
            newton_iterations=its,
            continuation_steps=steps,
            converged=bool(r <= self.opt.rtol),
            residual=float(r),
            time=time.perf_counter() - t0,
            **{**dict.fromkeys(self._scalars, math.nan), **self._scalars_now(self._flow_scalars)},
        )

    #: the scalars a result carries (None: all; the others nan): the time integrator's results
    #: carry the fluxes only (each scalar is an assembly, and a coupled step makes many results)
    _flow_scalars = None

    def _accept(self, dp: float) -> None:
        self._dp = dp
        self._last = (dp, self.w.x.array.copy(), self._geometry)

    # ---- one Newton step of a channel inside a network ---------------------------------------------
    def stage_step(self, dp0: float, scale: bool = True) -> tuple[float, float]:
        """Stage one Newton step from the current state (first scaled from its Δp to ``dp0``) and
        its sensitivity to the pressure drop. The residual is affine in Δp, so the step taken at
        any drop ``dp`` is ``w0 - J^-1 F(w0; dp0) - (dp - dp0) J^-1 dF/dΔp``, and its outlet flux
        is exactly ``Q0 + S (dp - dp0)``: returns ``(Q0, S)`` (m^3/s, m^3/(s Pa)). One
        factorisation and two solves with it; `commit_step` takes the step at the drop a network
        chose, which makes it one Newton step of the channel and the network together. ``dp0``
        must not be 0, and the drops of a staged step keep its upstream port (`_port_side`). ``scale``
        False: the state as it is (a time step's iterate, whose inertia does not scale with Δp)."""
        dp0 = float(dp0)
        if dp0 == 0.0:
            raise ValueError("stage_step: dp0 = 0 (a channel at rest has no Newton step to take)")
        if scale and self._dp != 0.0 and dp0 != self._dp:
            self._load_state(self._dp, self.w.x.array.copy(), dp0)
        nt = self._newton
        if self._affine is None:
            self._affine = (form_vector(self._q_form), nt.b.duplicate(), nt.b.duplicate())
        q, d, sv = self._affine
        h = abs(dp0)
        self._residual(dp0 + math.copysign(h, dp0))
        nt.b.copy(d)
        r0 = self._residual(dp0)  # leaves F(w0; dp0) in the Newton system for the step
        d.axpy(-1.0, nt.b)
        d.scale(math.copysign(1.0 / h, dp0))  # dF/dΔp
        nt.step()
        nt.resolve(d, sv)
        self._done_with_factors()
        with q.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(q, self._q_form)
        q.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._staged = (dp0, r0)
        return float(q.dot(nt.x)), float(-q.dot(sv))

    def commit_step(self, dp: float) -> NSFlow:
        """Take the staged step (`stage_step`) at the pressure drop ``dp`` (Pa, with the upstream
        port of the staged one: its sign, for the steady channel). The result's ``residual`` is
        that of the new state at ``dp``; a step that made the residual worse is the caller's to
        undo (compare it with `staged_residual`, read before the commit)."""
        t0 = time.perf_counter()
        if self._staged is None:
            raise RuntimeError("commit_step without stage_step")
        dp, (dp0, _) = float(dp), self._staged
        if self._port_side(dp) != self._port_side(dp0):
            raise ValueError(f"commit_step: dp = {dp:g} Pa changes the upstream port (sign) of the staged {dp0:g} Pa")
        nt = self._newton
        nt.x.axpy(-(dp - dp0), self._affine[2])
        nt.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        self._staged = None
        r = self._residual(dp)
        self._dp = dp
        if r <= self.opt.rtol:
            self._accept(dp)
        return self._flow(dp, 1, 0, r, t0)

    @property
    def staged_residual(self) -> float:
        """``|F|/|F(0)|`` of the state a staged step starts from, at its drop (nan: none staged)."""
        return self._staged[1] if self._staged is not None else math.nan

    def residual(self, dp: float) -> float:
        """``|F(w)| / |F(0)|`` of the current state for the pressure drop ``dp`` (no solve)."""
        return self._residual(float(dp))

    # ---- fields -------------------------------------------------------------------------------------
    def pressure_space(self):
        """A P1 space on the channel mesh (as `ChannelStokes.pressure_space`): pair its dofs with the
        pressure dofs of W by ``locate_dofs_topological((W.sub(1), Q), ...)``. The pressure values in
        ``w.x.array`` are the absolute pressures for ``p_out = 0`` (not per unit Δp as for Stokes):
        the window load is ``p_out + w.x.array[dofs]``."""
        return function_space(self.mesh, "Lagrange", 1)

    def fields(self):
        """Collapsed copies (velocity, pressure) of the current solution (pressure gauge ``p_out = 0``)."""
        return self.w.sub(0).collapse(), self.w.sub(1).collapse()
