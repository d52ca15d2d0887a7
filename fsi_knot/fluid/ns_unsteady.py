"""Time-dependent incompressible Navier-Stokes in one channel's meshed part, on a moving mesh.

    rho (∂u/∂t|_X + ((u - w)·∇)u) - ∇·(eta ∇u) + ∇p = 0,   ∇·u = 0          (ALE, SI)

``∂u/∂t|_X`` is the time derivative at a fixed mesh point and ``w`` the mesh velocity.
`UnsteadyChannel` is an `ns_channel.NSChannel` (Taylor-Hood P2-P1, the same mesh, walls, ports,
developed inlet, backflow term and Newton system as the steady `ChannelNavierStokes`) with the
inertia of a backward-differentiation step (`forms.bdf_inertia`):

* **BDF2** (`NSTimeOptions.order` = 2), its first step BDF1 (implicit Euler), with variable-step
  coefficients (`forms.bdf_coefficients`): second order in time (tested on the start-up of plane
  Poiseuille flow against its series solution, on a fixed and on a moving mesh).
* **Moving mesh (ALE).** The nodal values of the last two steps are the history; on the moved
  mesh they are the values at the same mesh points, so ``a_0 u^{n+1} + a_1 u^n + a_2 u^{n-1}``
  is ``∂u/∂t|_X``. The mesh velocity is the same difference of the node positions,
  ``w = a_0 x^{n+1} + a_1 x^n + a_2 x^{n-1}`` (BDF2-consistent: a mesh moving with constant
  nodal velocities has its exact ``w``), a P1 field, and the convective velocity is ``u - w``.
  In this non-conservative form a uniform flow is an exact discrete solution on any moving mesh
  (its nodal differences and its gradient vanish): the geometric conservation law holds
  identically (tested, with a flow that does depend on the mesh motion: Poiseuille flow across
  moving nodes). The step is solved on the mesh of the new time level, which the caller has
  moved before (`set_displacement`, at any time within the step: the mesh velocity follows).
* **Ports** as in the steady channel: ``p_in = Δp(t)``, ``p_out = 0``, and the developed inlet
  keeps the upstream port's velocity a multiple of its Stokes profile (quasi-developed inflow).
  The upstream port is that of the flow's direction at the step's start (the sign of the
  outlet flux of the last step; the drop's sign only from rest), held over the step: a
  decelerating flow may have a drop against its direction (its inertia), and its inflow stays
  developed where it comes in. The backflow term acts on the other port.
  That is exact for the mean flow and for slow changes; an oscillation of the port flow has the
  Stokes profile only where its Womersley number ``(h/2) sqrt(ω/ν)`` (`womersley_number`) is
  small, and on the junction's channels at 150-300 Hz it is 4.0-5.7 (conforming, h0 = 250 µm)
  and 1.9-2.7 (rectangular): the fluctuating part of the inflow is then flatter than the
  constraint lets it be (a port assumption, like the developed outflow). The start-up test uses
  do-nothing ports, whose transient profile is not the Stokes one. A velocity inlet
  (``inflow``) serves the benchmark (DFG 2D-2).
* **Convection** (`NSTimeOptions.convection`): "implicit" carries momentum with the step's own
  velocity (a nonlinear step); "extrapolated" with ``(1 + omega) u^n - omega u^{n-1}`` (omega =
  dt/dt_prev; ``u^n`` at a start), an Oseen step: linear in the new state, still second order
  (tested against the implicit step on a flow whose convection matters), and with a symmetric
  part ``rho a_0 M + K`` (plus port terms) that stays positive definite at any shear rate, where
  the implicit step's ``+ sym C(u)`` loses definiteness once the shear rate reaches about
  ``3/(2 dt)`` and its flux response can vanish (docs/models/unsteady.md, "Where it fails").
* **Newton per step** from a predictor (linear extrapolation of the last two steps), to
  ``max(rtol, step_rtol x the step's first residual)`` (relative to ``|F(0)|``, as the steady
  residual), at most ``max_it`` iterations. The factors (`NSOptions.factors`, default "kept"
  here): the step's Jacobian changes little from step to step (the mass term ``rho a_0`` holds
  it), so GMRES preconditioned with the LU factors of an earlier Jacobian converges in a few
  iterations, and the factors are renewed only when it stops doing so (measured in
  docs/models/unsteady.md: the factorisations of a level-0 junction channel fall from one per
  Newton iteration to one per tens of steps).

`step` takes one step at a pressure drop; `begin_step`, `solve_step`/`stage_step`/`commit_step`
and `end_step` take it in pieces (a step coupled to the network and the membrane: the mesh and
the drop change between the Newton iterations of one step); `run` integrates a fixed or
time-dependent drop.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from ..fem.compat import PETSc, cell_dofs, cell_geometry, dolfinx, free_petsc_garbage, ufl, vector_space
from . import forms
from .ns_channel import NSChannel, NSFlow, NSOptions

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class NSTimeOptions:
    """Options of the time integrator (solver internals). The step itself is the caller's."""

    order: int = 2  # 1: implicit Euler; 2: BDF2, its first step implicit Euler
    # a step's Newton iteration stops at |F| <= max(rtol, step_rtol r_0) |F(0)|, r_0 the relative
    # residual it started from (the predictor's)
    rtol: float = 1e-10
    step_rtol: float = 1e-5
    max_it: int = 12  # Newton iterations per step
    extrapolate: bool = True  # predictor: linear extrapolation of the last two steps (else the last)
    # "chord": Newton's method with the Jacobian of the last full iteration (its LU factors kept
    # over iterations and steps: an iteration is one residual assembly and one back-substitution),
    # renewed when an iteration reduces the residual by less than chord_rate, when the BDF
    # coefficients change (the first BDF2 step, a new dt) or the flow direction does; "newton":
    # the exact Jacobian assembled and factorised at every iteration (`NSOptions.factors` says how)
    jacobian: str = "chord"
    chord_rate: float = 0.3
    # what a chord iteration that stopped contracting renews: "factorise" the Jacobian at the
    # state (assembled and factorised: 25 back-substitutions' worth at level 0); "krylov" the
    # Newton step with the Jacobian assembled at the state and solved by GMRES preconditioned with
    # the factors held (`NSOptions.factors` "kept": refactorised only when GMRES needs more than
    # `NSOptions.refactor_after` iterations, or the BDF coefficients or the flow direction
    # changed), the chord iterations after it back-substituting with those factors. Where the
    # membrane moves the mesh at every coupling iteration (the conforming 32 kPa point from 1.1 ms)
    # the chord stops contracting at nearly every one
    renewal: str = "factorise"
    # the velocity that carries momentum in a step's convective term: "implicit" the step's own
    # (a nonlinear step, solved by Newton); "extrapolated" the second-order extrapolation of the
    # last two steps, ``(1 + omega) u^n - omega u^{n-1}`` (``u^n`` after a start; omega = dt/dt_prev),
    # which makes the step linear (an Oseen problem: one solve, no fold; module docstring)
    convection: str = "implicit"

    def __post_init__(self):
        if self.order not in (1, 2):
            raise ValueError(f"order = {self.order!r}: 1 or 2")
        if self.jacobian not in ("chord", "newton"):
            raise ValueError(f"jacobian = {self.jacobian!r}: 'chord' or 'newton'")
        if self.renewal not in ("factorise", "krylov"):
            raise ValueError(f"renewal = {self.renewal!r}: 'factorise' or 'krylov'")
        if self.convection not in ("implicit", "extrapolated"):
            raise ValueError(f"convection = {self.convection!r}: 'implicit' or 'extrapolated'")
        if not 0 < self.chord_rate < 1:
            raise ValueError(f"chord_rate = {self.chord_rate}: in (0, 1)")
        if not (0 < self.rtol < 1 and 0 < self.step_rtol < 1):
            raise ValueError(f"rtol = {self.rtol}, step_rtol = {self.step_rtol}: in (0, 1)")
        if self.max_it < 1:
            raise ValueError(f"max_it = {self.max_it}: at least 1")


@dataclass(frozen=True)
class NSStep:
    """One time step of `UnsteadyChannel` (SI)."""

    t: float  # time at its end (s)
    dt: float  # its length (s)
    dp: float  # pressure drop at its end (Pa)
    Q_in: float  # flux into the inlet (m^3/s; area per second in 2D)
    Q_out: float  # flux out of the outlet
    residual: float  # |F|/|F(0)| of the step's residual at its end
    newton_iterations: int
    converged: bool  # the residual reached the step's tolerance
    time: float  # wall time (s)


@dataclass(frozen=True)
class NSHistory:
    """`UnsteadyChannel.run`: one entry per step (SI)."""

    t: np.ndarray
    Q_in: np.ndarray
    Q_out: np.ndarray
    residual: np.ndarray  # the step residual at each step's end
    newton_iterations: np.ndarray
    failed: bool  # a step did not converge (the run stopped after it)
    time: float  # wall time (s)


class UnsteadyChannel(NSChannel):
    """Time-dependent Navier-Stokes (BDF2, ALE) in one channel (module docstring). Its results
    (`NSFlow`) carry the fluxes; their energies are nan.

    Parameters as `ChannelNavierStokes`, plus ``time`` (`NSTimeOptions`), ``x_ref`` (the
    reference node coordinates, when the mesh has been moved by another solver) and ``inflow``
    (a velocity inlet, `NSChannel`). ``options`` defaults to `NSOptions` with ``factors =
    "fresh"`` (the chord iteration keeps the factors of the last full iteration). The state at
    construction is at rest at ``t = 0``; `start` makes the current state (e.g. a steady
    solution put into `w`) the initial condition.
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
        options: NSOptions | None = None,
        time: NSTimeOptions | None = None,
        x_ref=None,
        inflow=None,
    ):
        self.topt = time or NSTimeOptions()
        options = options or NSOptions(factors="fresh")
        if self.topt.renewal == "krylov":
            options = dataclasses.replace(options, factors="kept")
        super().__init__(mesh, facet_tags, inlet, outlet, walls, viscosity, density, options, x_ref, inflow)
        gdim = mesh.geometry.dim
        # geometry node -> P1 dof of the mesh velocity (P1 geometry: the cells' vertex orders agree)
        V1 = self.mesh_velocity.function_space
        nodes = cell_geometry(mesh)
        dofs = cell_dofs(V1).reshape(nodes.shape)
        self._node_dof = np.full(mesh.geometry.x.shape[0], -1, dtype=np.int64)
        self._node_dof[nodes.ravel()] = dofs.ravel()
        self._gdim = gdim
        self.t = 0.0
        self.steps = 0
        self._x_hist = [mesh.geometry.x[:, :gdim].copy(), None]  # x^n, x^{n-1}
        self._dt_prev = None  # the last step's length (None: no step yet, the next is BDF1)
        self._dt = None  # the step in progress (None: between steps)
        self._r_start = None  # relative residual the step in progress started from
        self._renewed_at_floor = False  # the step in progress renewed its Jacobian below `_floor`
        self.factorizations_per_step = []
        self.jacobians = 0  # full Newton iterations (a Jacobian assembled; factorised, or GMRES: renewal)
        self.chord_iterations = 0  # iterations with the Jacobian of an earlier one
        self._jacobian_key = None  # (a_0, upstream port) of the Jacobian factorised last
        self._dFdp = None  # dF/dΔp (constant: F is affine in Δp), for the chord's staged steps
        self._sv_key = None  # the factorisation `_affine[2]` = J^-1 dF/dΔp was computed with
        self._factor_key = None  # (a_0, upstream port) of the factors held (renewal "krylov")
        self.start()

    _flow_scalars = ("Q_in", "Q_out")
    # the upstream port of the step in progress (+1/-1; None: the drop's sign) and |Δp| at its
    # start (the floor of its residual scale); class defaults, for the base constructor's solve
    _flow_side, _dp_start = None, 0.0

    def _extra_terms(self, u, v):
        """The BDF inertia and the ALE convective velocity ``u - w_mesh`` (all zero at first)."""
        mesh = self.mesh
        self._a = tuple(dolfinx.fem.Constant(mesh, PETSc.ScalarType(0.0)) for _ in range(3))
        self._w_hist = (dolfinx.fem.Function(self.W), dolfinx.fem.Function(self.W))  # w^n, w^{n-1}
        self.mesh_velocity = dolfinx.fem.Function(vector_space(mesh, "Lagrange", 1))
        hist = tuple(ufl.split(h)[0] for h in self._w_hist)
        self._w_ext = dolfinx.fem.Function(self.W)  # the extrapolated state ("extrapolated" convection)
        carrier = ufl.split(self._w_ext)[0] if self.topt.convection == "extrapolated" else u
        return carrier - self.mesh_velocity, forms.bdf_inertia(u, hist, self._a, v, self.density)

    # ---- the history ------------------------------------------------------------------------------
    def start(self, t: float = 0.0, dp: float | None = None) -> None:
        """The current state and geometry are the initial condition at time ``t`` (s); the next
        step is BDF1. ``dp``: the pressure drop the state belongs to (default: the last one)."""
        self._w_hist[0].x.array[:] = self.w.x.array
        self._w_hist[1].x.array[:] = self.w.x.array
        self._w_ext.x.array[:] = self.w.x.array
        self._x_hist = [self.mesh.geometry.x[:, : self._gdim].copy(), None]
        self._dt_prev = None
        self._between_steps()
        self.t, self.steps = float(t), 0
        if dp is not None:
            self._dp = float(dp)
        self._set_coefficients(0.0, 0.0, 0.0)
        self.mesh_velocity.x.array[:] = 0.0

    def _set_coefficients(self, *a) -> None:
        for c, v in zip(self._a, a):
            c.value = v

    def _update_mesh_velocity(self) -> None:
        """``w = a_0 x^{n+1} + a_1 x^n + a_2 x^{n-1}`` at the geometry nodes, into the P1 field."""
        if self._dt is None:
            return
        a0, a1, a2 = (float(c.value) for c in self._a)
        x = self.mesh.geometry.x[:, : self._gdim]
        wm = a0 * x + a1 * self._x_hist[0]
        if a2 != 0.0:
            wm += a2 * self._x_hist[1]
        arr = self.mesh_velocity.x.array.reshape(-1, self._gdim)
        arr[self._node_dof] = wm
        self.mesh_velocity.x.scatter_forward()

    def geometry_moved(self) -> None:
        """Another solver on the same mesh has moved its nodes (within a step: the new level's
        geometry): the mesh velocity follows."""
        self._geometry += 1
        self._update_mesh_velocity()

    def set_displacement(self, dy: np.ndarray) -> None:
        """Move the geometry nodes vertically (as `NSChannel.set_displacement`); within a step
        this is the geometry of the new time level, and the mesh velocity follows."""
        super().set_displacement(dy)
        self._update_mesh_velocity()

    # ---- a step in pieces ------------------------------------------------------------------------
    def begin_step(self, dt: float) -> None:
        """Start a step of ``dt`` (s): the BDF coefficients (BDF1 as the first step or with
        ``order`` 1), the predictor as the state, and the mesh velocity of the current geometry."""
        dt = float(dt)
        if not dt > 0.0:
            raise ValueError(f"dt = {dt!r} s: must be > 0")
        prev = self._dt_prev if self.topt.order == 2 else None
        self._set_coefficients(*forms.bdf_coefficients(dt, prev))
        self._dt, self._r_start, self._renewed_at_floor = dt, None, False
        Q = self._scalars_now(("Q_out",))["Q_out"]  # the state is w^n: its flow sets the step's ports
        self._flow_side = (1 if Q > 0 else -1) if Q != 0.0 else None
        self._dp_start = abs(self._dp)
        w_n, w_nm1 = (h.x.array for h in self._w_hist)
        extrapolated = w_n + (dt / self._dt_prev) * (w_n - w_nm1) if self._dt_prev is not None else w_n
        self._w_ext.x.array[:] = extrapolated
        self.w.x.array[:] = extrapolated if self.topt.extrapolate else w_n
        self._update_mesh_velocity()

    def _step_tolerance(self, dp: float) -> float:
        if self._r_start is None:
            self._r_start = self._residual(dp)
        return max(self.topt.rtol, self.topt.step_rtol * self._r_start)

    def solve_step(self, dp: float, max_it: int | None = None) -> NSFlow:
        """Newton iterations of the step in progress at the drop ``dp`` (Pa) from the current
        iterate, on the current geometry, to the step's tolerance (at most ``max_it``, default
        `NSTimeOptions.max_it`). ``converged`` of the result: that tolerance reached."""
        t0 = time.perf_counter()
        self._need_step("solve_step")
        dp = float(dp)
        tol = self._step_tolerance(dp)
        r, its = self._newton_run(dp, self.topt.max_it if max_it is None else max_it, tol)
        self._dp = dp
        return dataclasses.replace(self._flow(dp, its, 0, r, t0), converged=bool(r <= tol))

    def step_residual(self, dp: float) -> float:
        """``|F|/|F(0)|`` of the step in progress at the current iterate for the drop ``dp``."""
        self._need_step("step_residual")
        return self._residual(float(dp))

    def step_converged(self, residual: float) -> bool:
        """Whether a step residual (`step_residual`, a result's ``residual``) meets the tolerance
        of the step in progress."""
        return self._r_start is not None and residual <= max(self.topt.rtol, self.topt.step_rtol * self._r_start)

    def end_step(self) -> None:
        """Accept the step in progress: its state and geometry become the history, ``t += dt``."""
        self._need_step("end_step")
        self._w_hist[1].x.array[:] = self._w_hist[0].x.array
        self._w_hist[0].x.array[:] = self.w.x.array
        self._x_hist = [self.mesh.geometry.x[:, : self._gdim].copy(), self._x_hist[0]]
        self.t += self._dt
        self.steps += 1
        self._dt_prev = self._dt
        self._between_steps()

    def _between_steps(self) -> None:
        """No step in progress: nor its length, starting residual, ports or starting drop."""
        self._dt, self._r_start = None, None
        self._flow_side, self._dp_start = None, 0.0

    def _port_side(self, dp: float) -> int:
        """The upstream port of the step in progress: that of the flow's direction at its start
        (module docstring, "Ports"), whatever the drop's sign; the drop's sign between steps and
        from rest."""
        return self._flow_side if self._flow_side is not None else super()._port_side(dp)

    def _scale(self, dp: float) -> float:
        """As `NSChannel._scale`, the drop no less than a quarter of the step's starting one: a
        drop passing through 0 within a step (a decelerating flow) leaves the unit of its
        relative residuals finite."""
        return super()._scale(max(abs(dp), 0.25 * self._dp_start))

    def _need_step(self, name: str) -> None:
        if self._dt is None:
            raise RuntimeError(f"{name}: no step in progress (begin_step first)")

    # ---- the chord iteration ------------------------------------------------------------------------
    def renew_jacobian(self) -> None:
        """The next iteration assembles the Jacobian at its state (no chord) and factorises it
        (renewal "krylov": solves with it by GMRES on the factors held, refactorised if needed)."""
        self._jacobian_key = None

    def _chord(self) -> bool:
        """Whether the next iteration may reuse the last Jacobian (chord mode, factors of the
        current BDF coefficients and flow direction held)."""
        key = (float(self._a[0].value), self._upstream)
        return self.topt.jacobian == "chord" and self._jacobian_key == key

    def _full_step(self) -> None:
        """One Newton iteration with the Jacobian at the current state (assembled, factorised)."""
        self._before_full()
        self._newton.step()
        self._done_with_factors()
        self._after_full()

    def _before_full(self) -> None:
        """Renewal "krylov": factors of other BDF coefficients or another flow direction are
        renewed at this full iteration (GMRES with them would start from a different operator)."""
        key = (float(self._a[0].value), self._upstream)
        if self._newton.refactor_after > 0 and self._factor_key != key:
            self._newton.renew_factors()
        self._factorizations_before = self._newton.factorizations

    def _after_full(self) -> bool:
        """The bookkeeping of a full iteration: its key; returns whether it factorised."""
        key = (float(self._a[0].value), self._upstream)
        self.jacobians += 1
        self._jacobian_key = key if not self._release else None
        factored = self._newton.factorizations != self._factorizations_before
        if factored:
            self._factor_key = key
        return factored

    _factorizations_before = 0

    def _chord_step(self) -> None:
        """``w -= J_old^-1 F(w)`` with the residual last assembled (`_residual`); J_old that of the
        factors held (renewal "krylov": not the last full iteration's Jacobian)."""
        nt = self._newton
        nt.resolve(nt.b, nt.dx, factors_only=True)
        nt.x.axpy(-1.0, nt.dx)
        nt.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        self.chord_iterations += 1

    def _newton_run(self, dp: float, max_it: int, tol: float | None = None) -> tuple[float, int]:
        """As `NSChannel._newton_run`, with chord iterations where the Jacobian may be reused
        (`NSTimeOptions.jacobian`): a chord iteration that does not reduce the residual by
        `chord_rate` is kept if it reduced it at all (else undone) and the next is a full one."""
        if self.topt.jacobian != "chord":
            r, its = super()._newton_run(dp, max_it, tol)
            self.jacobians += its
            return r, its
        tol = self.opt.rtol if tol is None else tol
        r = r0 = self._residual(dp)
        its = 0
        while its < max_it and r > tol:
            chord = self._chord()
            if chord:
                self._chord_step()
            else:
                self._full_step()
            its += 1
            r_prev, r = r, self._residual(dp)
            if chord and not r < self.topt.chord_rate * r_prev and self._judged(r_prev):
                self._jacobian_key = None  # renew the Jacobian at the next iteration
                if not (math.isfinite(r) and r < r_prev):  # undo a chord step that did not help
                    self._newton.x.axpy(1.0, self._newton.dx)
                    r = self._residual(dp)
            if not math.isfinite(r) or r > self.opt.divergence * max(r0, 1.0):
                break
        log.debug("time step Newton at dp = %.6g Pa: %d iterations, residual %.3e -> %.3e", dp, its, r0, r)
        return r, its

    def stage_step(self, dp0: float, scale: bool = False) -> tuple[float, float]:
        """`NSChannel.stage_step` on the step's residual (the state is not scaled to ``dp0``); in
        chord mode with the Jacobian of an earlier iteration when it may be reused: one residual
        assembly and one back-substitution (``J^-1 dF/dΔp`` is kept with the factors, and
        ``dF/dΔp`` is constant: the residual is affine in Δp)."""
        self._need_step("stage_step")
        dp0 = float(dp0)
        self._step_tolerance(dp0)
        if not self._chord():
            self._before_full()
            out = super().stage_step(dp0, scale=False)
            # J^-1 dF/dΔp of this iteration is the chord's only where the factors are its own
            factored = self._after_full()
            self._sv_key = self._newton.factorizations if factored else None
            self._dFdp = self._affine[1].copy() if self._dFdp is None else self._dFdp
            return out
        if dp0 == 0.0:
            raise ValueError("stage_step: dp0 = 0 (a channel at rest has no Newton step to take)")
        nt = self._newton
        q, _, sv = self._affine
        if self._sv_key != nt.factorizations:  # J^-1 dF/dΔp with the factors held
            nt.resolve(self._dFdp, sv, factors_only=True)
            self._sv_key = nt.factorizations
        r0 = self._residual(dp0)
        self._chord_step()
        with q.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(q, self._q_form)
        q.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._staged = (dp0, r0)
        return float(q.dot(nt.x)), float(-q.dot(sv))

    def commit_step(self, dp: float) -> NSFlow:
        """`NSChannel.commit_step`; a chord step that did not reduce the residual by `chord_rate`
        renews the Jacobian at the next one."""
        r_staged = self.staged_residual
        flow = super().commit_step(dp)
        if not flow.residual < self.topt.chord_rate * r_staged and r_staged > self._floor():
            self._jacobian_key = None
        return flow

    def _floor(self) -> float:
        """The residual below which a commit's contraction is not judged, and a chord
        iteration's only once per step (ten times the step's tolerance: near it, round-off
        limits what any iteration gains)."""
        return 10.0 * max(self.topt.rtol, self.topt.step_rtol * (self._r_start or 0.0))

    def _judged(self, r_prev: float) -> bool:
        """Whether a chord iteration from ``r_prev`` that contracts by less than `chord_rate`
        renews the Jacobian: above `_floor` always, below it once per step. (Never below it, a
        stale Jacobian stalled there above the tolerance: DFG 2D-2 at t = 1.01 s contracted by
        0.37-1.0 from 2.6e-8 and ended its 12 iterations at 4.0e-9 against 2.6e-9; a fresh one
        reaches 1e-11 in one iteration.)"""
        if r_prev > self._floor():
            return True
        if self._renewed_at_floor:
            return False
        self._renewed_at_floor = True
        return True

    # ---- whole steps --------------------------------------------------------------------------------
    def step(self, dp: float, dt: float) -> NSStep:
        """One step of ``dt`` (s) to the drop ``dp`` (Pa) at its end, on the current geometry (a
        moving mesh: set the new level's geometry first). A step whose Newton iteration does not
        reach its tolerance is still taken (``converged`` False): the caller decides."""
        t0 = time.perf_counter()
        f0 = self.n_factorizations
        self.begin_step(dt)
        f = self.solve_step(dp)
        self.end_step()
        self.factorizations_per_step.append(self.n_factorizations - f0)
        return NSStep(
            t=self.t,
            dt=float(dt),
            dp=float(dp),
            Q_in=f.Q_in,
            Q_out=f.Q_out,
            residual=f.residual,
            newton_iterations=f.newton_iterations,
            converged=f.converged,
            time=time.perf_counter() - t0,
        )

    def run(self, dp, dt: float, steps: int, geometry=None, progress=None) -> NSHistory:
        """``steps`` steps of ``dt`` (s). ``dp``: a number (Pa) or a function of the time at the
        end of a step; ``geometry(t)``: the nodes' vertical displacement at time ``t`` (m, per
        local geometry node; None: the mesh stays); ``progress(k, step)`` after every step.
        Stops after a step that did not converge (``failed``)."""
        t0 = time.perf_counter()
        rows, failed = [], False
        for k in range(int(steps)):
            t_new = self.t + dt
            if geometry is not None:
                self.set_displacement(geometry(t_new))  # the new level's mesh (w follows in begin_step)
            s = self.step(dp(t_new) if callable(dp) else dp, dt)
            rows.append((s.t, s.Q_in, s.Q_out, s.residual, s.newton_iterations))
            if progress is not None:
                progress(k + 1, s)
            if not s.converged:
                failed = True
                log.warning("time step %d (t = %.6g s) did not converge: residual %.2e", k + 1, s.t, s.residual)
                break
        free_petsc_garbage(self.comm)
        cols = list(zip(*rows)) if rows else [()] * 5
        return NSHistory(
            *(np.asarray(c, dtype=float) for c in cols[:4]),
            np.asarray(cols[4], dtype=int),
            failed=failed,
            time=time.perf_counter() - t0,
        )

    def steady_residual(self, dp: float) -> float:
        """``|F|/|F(0)|`` of the STEADY residual (no inertia, no mesh velocity) at the current
        state for the drop ``dp``: how far the state is from a steady solution."""
        a = tuple(float(c.value) for c in self._a)
        wm, w_ext = self.mesh_velocity.x.array.copy(), self._w_ext.x.array.copy()
        self._set_coefficients(0.0, 0.0, 0.0)
        self.mesh_velocity.x.array[:] = 0.0
        self._w_ext.x.array[:] = self.w.x.array  # the state's own convection
        try:
            return self._residual(float(dp))
        finally:
            self._set_coefficients(*a)
            self.mesh_velocity.x.array[:] = wm
            self._w_ext.x.array[:] = w_ext

    @property
    def dt_last(self) -> float | None:
        """The length of the last step taken (s; None before the first)."""
        return self._dt_prev

    def history_state(self) -> tuple:
        """What `restore_history` takes back: the state, the history and the clock."""
        return (
            self._dp,
            self.w.x.array.copy(),
            tuple(h.x.array.copy() for h in self._w_hist),
            [None if x is None else x.copy() for x in self._x_hist],
            self._dt_prev,
            self.t,
            self.steps,
        )

    def restore_history(self, saved: tuple) -> None:
        """Put back a `history_state` (between steps); the geometry is the caller's."""
        self._dp, w, hist, xs, self._dt_prev, self.t, self.steps = saved
        self.w.x.array[:] = w
        for h, v in zip(self._w_hist, hist):
            h.x.array[:] = v
        self._x_hist = [None if x is None else x.copy() for x in xs]
        self._between_steps()

    def residual_scale(self, dp: float) -> float:
        """``|F(0)|`` of the drop ``dp`` (the unit of every relative residual here)."""
        return self._scale(float(dp))


def womersley_number(half_depth: float, frequency: float, viscosity: float, density: float) -> float:
    """``a sqrt(ω/ν)`` (dimensionless) of an oscillation of ``frequency`` (Hz) in a channel of
    half-depth ``a`` (m): below about 1 the oscillating profile is the quasi-steady one."""
    return half_depth * math.sqrt(2.0 * math.pi * frequency * density / viscosity)
