"""The fluid rungs behind one interface: what the coupled junction needs of a fluid model.

`Fluid` is the protocol; `StokesFluid` (3D Taylor-Hood in both meshed channels),
`NavierStokesFluid` (the same with inertia) and `LubricationFluid` (2D Reynolds on both
footprints) implement it. The junction talks only to the protocol: it sets the deflection, asks
for the channels' response to the applied pressure through the lumped network, and turns the
network's port pressures into the transmural load on the membrane (``docs/models/fluid.md``, "Fluid").

A linear channel (Stokes, Reynolds) is described exactly by a unit-pressure-drop solve: its
response is exact in one step. A nonlinear one (Navier–Stokes) responds inexactly: one Newton
step per coupling iteration from its current state, at the channel pressure drop that the network
gives with the channel's current secant resistance; the junction iterates until the deflection,
the flow and every channel's Newton residual have converged together (``docs/models/coupling.md``,
"Coupling").
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from geometry.crossing import WINDOW, JunctionGeometry

from ..core.errors import FluidSolverError
from ..core.params import SIDES
from ..core.scene import Scene
from ..fem.compat import dof_coordinates, dolfinx, function_space
from ..fem.mesh import load_footprint, load_junction, load_window, mean_cell_size
from ..fem.transfer import PointEvaluator, match_points
from ..fluid.lubrication import ChannelReynolds
from ..fluid.motion import WallExtension, column_displacement
from ..fluid.navier_stokes import ChannelNavierStokes, NSOptions
from ..fluid.stokes import ChannelStokes, StokesOptions
from .network import JunctionNetwork, PortPressures


class Fluid(Protocol):
    """A fluid rung of the coupled junction (both channels).

    ``membrane_mesh``: the 2D window mesh the membrane is solved on; ``load_space``: the space of
    the transmural load; ``num_dofs``: fluid unknowns.
    """

    name: str
    membrane_mesh: object
    load_space: object
    mesh_size: float  # measured cell size of the fluid meshes (m), `fsi_knot.fem.mesh.mean_cell_size`

    def set_deflection(self, zeta, wall_motion=None) -> None:
        """Move the channels' geometry (or gap) to the membrane deflection ``zeta`` (m); with
        compliant walls round the window also to the walls set by `set_walls`, the gap clipped at
        the line of the moved far walls (``wall_motion``: {side: their motion away from the
        membrane plane, a Function on the membrane's deflection space, m})."""

    def wall_points(self) -> dict:
        """{side: (n, 3) points (m) on the channel's walls, or in the window's plane, whose
        displacement `set_walls` takes (the window's plane moves with the membrane's edges)}."""

    def set_walls(self, displacement: dict) -> None:
        """The displacement (m, (n, 3)) at `wall_points`; applied by `set_deflection`."""

    def wall_pressure(self, net: PortPressures, side: str) -> tuple[np.ndarray, np.ndarray]:
        """(axial coordinates (m), pressures (Pa)) on the walls of ``side`` from the last
        response (``net`` its network solution): the load of the compliant block."""

    def respond(self, network: JunctionNetwork, dp: float) -> tuple[PortPressures, dict]:
        """Both channels' response to the applied pressure ``dp`` (Pa) on the current geometry:
        the network's port pressures and {side: channel result with ``R`` (Pa s/m^3)}."""

    def consistent(self, net: PortPressures, flows: dict, tol: float) -> bool:
        """Whether the last response is a solution (a linear fluid's always is)."""

    def tighten(self, coupling_residual: float) -> None:
        """Set the accuracy of the next (inexact) response from the coupling residual; 1 starts a
        point coarse (a linear fluid responds exactly: nothing to set)."""

    def persist(self, full: bool) -> None:
        """Whether the next responses may use the fluid's costly fallbacks (``full``) or should
        fail fast, so that the junction's pressure sub-steps take over (a linear fluid has none)."""

    def flow_state(self):
        """The state a later response on the same geometry may start from (`set_flow_state`), or
        None (a linear fluid's response does not depend on it)."""

    def set_flow_state(self, state) -> None:
        """Put back a state taken by `flow_state`."""

    def load(self, net: PortPressures):
        """Transmural load q = p_upper - p_lower (Pa) on the window for the network's port pressures."""

    def min_jacobian(self) -> float:
        """Smallest det J / det J_ref of the moved fluid cells (1 without a moving mesh)."""

    def close(self) -> None:
        """Free PETSc objects now."""

    @property
    def num_dofs(self) -> int: ...


def junction_geometry(scene: Scene, level: int | None = None, margin: float | None = None) -> JunctionGeometry:
    """gmsh geometry of the scene's junction (margin default: the wider channel width)."""
    d, num = scene.device, scene.numerics
    m = margin if margin is not None else (num.margin if num.margin is not None else max(d.upper.width, d.lower.width))
    return JunctionGeometry(
        upper_shape=d.upper.shape,
        lower_shape=d.lower.shape,
        upper_width=d.upper.width,
        lower_width=d.lower.width,
        upper_height=d.upper.height,
        lower_height=d.lower.height,
        margin=m,
        level=num.level if level is None else level,
    )


class _Linear:
    """A linear fluid: a unit-pressure-drop solve of each channel describes it exactly."""

    def respond(self, network: JunctionNetwork, dp: float) -> tuple[PortPressures, dict]:
        flows = self.solve()
        return network.solve(dp, flows["upper"].R, flows["lower"].R), flows

    def consistent(self, net: PortPressures, flows: dict, tol: float) -> bool:
        return True

    def tighten(self, coupling_residual: float) -> None:
        pass

    def persist(self, full: bool) -> None:
        pass

    def flow_state(self):
        """None: a linear fluid's response does not depend on where its solve starts."""
        return None

    def set_flow_state(self, state) -> None:
        pass

    def load_with(self, net: PortPressures, fields: dict):
        """Transmural load q = p_upper - p_lower (Pa) from unit fields (`unit_fields`) scaled to
        the network's port pressures: ``p = p_out + Δp p̂`` in each channel (linear channels)."""
        pu = net.upper_out + net.dp_upper * fields["upper"]
        pl = net.lower_out + net.dp_lower * fields["lower"]
        q = dolfinx.fem.Function(self.load_space)
        q.x.array[:] = pu - pl
        return q


class StokesFluid(_Linear):
    """3D Taylor-Hood Stokes in both meshed channels (distributed over ``comm``)."""

    name = "stokes"

    def __init__(self, scene: Scene, geom: JunctionGeometry, comm):
        self.scene, self.comm = scene, comm
        self.jm = load_junction(geom, comm, layered=scene.numerics.mesh == "layered")
        self.membrane_mesh = self.jm.membrane
        opts = StokesOptions.from_numerics(scene.numerics)
        self.solvers, self._zeta_eval, self._p_idx = {}, {}, {}
        eta = scene.fluid.viscosity
        Vq = self.load_space = function_space(self.membrane_mesh, "Lagrange", 1)
        qx = Vq.tabulate_dof_coordinates()[:, :2]
        tol = 1e-9 * max(geom.upper_width, geom.lower_width)
        for side in SIDES:
            ch = self.jm.channel(side)
            cs = self.solvers[side] = self._channel(ch, eta, opts)
            self._zeta_eval[side] = PointEvaluator(self.membrane_mesh, cs.x_ref[:, [0, 2]], outside="zero")
            # window pressure dofs of this channel, gathered on every rank, matched to membrane P1
            # dofs by their points (`dof_coordinates`: tabulate_dof_coordinates put a rank's dofs
            # that no local cell touches at the origin, and the centre vertex took the pressure of
            # any of them, so Q under mpirun depended on the partition: 4e-5 at 10 kPa)
            Qs = cs.pressure_space()
            facets = ch.facet_tags.find(WINDOW)
            wdofs, qdofs = dolfinx.fem.locate_dofs_topological((cs.W.sub(1), Qs), 2, facets)
            coords = dof_coordinates(Qs)[qdofs][:, [0, 2]] if len(qdofs) else np.zeros((0, 2))
            all_coords = np.concatenate(comm.allgather(coords))
            idx = match_points(qx, all_coords, tol)
            if np.any(idx < 0):
                raise RuntimeError(f"{side} channel: window pressure dofs do not match the membrane vertices")
            self._p_idx[side] = (np.asarray(wdofs), idx)
        self.mesh_size = mean_cell_size([self.jm.channel(side).mesh for side in SIDES])
        self._extensions, self._wall_motion, self._wall_p = {}, {}, {}

    def _channel(self, ch, eta, opts):
        return ChannelStokes(ch.mesh, ch.facet_tags, ch.inlet, ch.outlet, [ch.wall, WINDOW], eta, opts)

    def set_deflection(self, zeta, wall_motion=None) -> None:
        eps = self.scene.numerics.eps_gap
        for side in SIDES:
            cs, channel = self.solvers[side], self.scene.device.channel(side)
            z = self._zeta_eval[side](zeta)
            motion = 0.0 if wall_motion is None else self._zeta_eval[side](wall_motion[side])
            dy = column_displacement(cs.x_ref, z, side, channel, eps, motion)
            walls = self._wall_motion.get(side)
            if walls is None:
                cs.set_displacement(dy)
            else:
                d = walls.copy()
                d[:, 1] += dy
                cs.set_motion(d)

    def wall_points(self) -> dict:
        """The boundary dofs (walls and window) of each channel's
        `fsi_knot.fluid.motion.WallExtension` (built here, once)."""
        if not self._extensions:
            for side in SIDES:
                ch = self.jm.channel(side)
                self._extensions[side] = WallExtension(ch.mesh, ch.facet_tags, [ch.wall], [WINDOW])
        return {side: ext.wall_points for side, ext in self._extensions.items()}

    def set_walls(self, displacement: dict) -> None:
        for side, values in displacement.items():
            self._wall_motion[side] = self._extensions[side](values)

    def _wall_dofs(self, side: str):
        """(mixed-space pressure dofs on the channel's walls, their axial coordinates), local."""
        if side not in self._wall_p:
            cs, ch = self.solvers[side], self.jm.channel(side)
            Qs = cs.pressure_space()
            wdofs, qdofs = dolfinx.fem.locate_dofs_topological((cs.W.sub(1), Qs), 2, ch.facet_tags.find(ch.wall))
            axis = 0 if side == "upper" else 2
            self._wall_p[side] = (np.asarray(wdofs), dof_coordinates(Qs)[qdofs][:, axis].copy())
        return self._wall_p[side]

    def _wall_values(self, side: str, offset: float, factor: float):
        wdofs, s = self._wall_dofs(side)
        p = offset + factor * self.solvers[side].w.x.array[wdofs]
        return np.concatenate(self.comm.allgather(s)), np.concatenate(self.comm.allgather(p))

    def wall_pressure(self, net: PortPressures, side: str):
        """The unit solve's wall pressure scaled to the network's drop, plus its outlet pressure."""
        if side == "upper":
            return self._wall_values(side, net.upper_out, net.dp_upper)
        return self._wall_values(side, net.lower_out, net.dp_lower)

    def solve(self):
        return {side: self.solvers[side].solve() for side in SIDES}

    def _window_pressure(self, side) -> np.ndarray:
        """The channel's pressure dofs on the window, matched to the membrane's P1 dofs (every rank)."""
        wdofs, idx = self._p_idx[side]
        vals = self.solvers[side].w.x.array[wdofs] if len(wdofs) else np.zeros(0)
        return np.concatenate(self.comm.allgather(vals))[idx]

    def unit_fields(self) -> dict:
        """{side: the last unit solve's window pressure at the load dofs}, detached from the solver
        (a knot's units share one fluid: each unit keeps its own fields)."""
        return {side: self._window_pressure(side) for side in SIDES}

    def load(self, net: PortPressures):
        """Transmural load q = p_upper - p_lower (Pa) at the membrane's P1 dofs (unit fields scaled)."""
        return self.load_with(net, self.unit_fields())

    def min_jacobian(self) -> float:
        return min(s.min_jacobian_ratio() for s in self.solvers.values())

    def close(self) -> None:
        """Free both channels' PETSc objects (`ChannelStokes.destroy`)."""
        for cs in self.solvers.values():
            cs.destroy()
        for ext in self._extensions.values():
            ext.destroy()

    @property
    def num_dofs(self) -> int:
        return sum(s.num_dofs for s in self.solvers.values())


class NavierStokesFluid(StokesFluid):
    """3D steady Navier–Stokes in both meshed channels (`ChannelNavierStokes`, developed inlets).

    Nonlinear: `respond` takes ``newton_steps`` Newton iterations per channel (more while the
    residual is above `FORCING`) from its current state, scaled to the pressure drop the network
    gives it with the channel's current secant resistance ``R = Δp/Q`` of that state (the
    unit-Stokes resistance of the reference geometry before any flow); `consistent` asks for every
    channel's Newton residual below `NS_TOL` and its flow equal to the network's to the coupling
    tolerance. The window pressure of a channel is its absolute
    pressure in the gauge ``p_out = 0`` plus the network's outlet pressure.
    """

    name = "navier-stokes"
    unit_fields = False  # the channel fields are the flow at the channel's pressure drop, not per Pa
    newton_steps = 1
    NS_TOL = 1e-9  # relative Newton residual |F|/|F(0)| of a converged channel
    FORCING = 1e-2  # more Newton steps while the residual is above this: a secant needs a sane state
    MAX_ROUNDS = 8  # network + Newton rounds per response
    BACKTRACKS = 4  # halvings of a channel step that did not reduce its residual
    # the backflow term on each channel's downstream port: from ~16 kPa on the conforming junction
    # the jet behind the window re-enters the meshed outlet, where the plain do-nothing port lets
    # kinetic energy in and the coupling stalls (docs/models/navier-stokes.md)
    # and pseudo-transient continuation where a channel's continuation in Δp gives up: on the
    # membrane of the conforming 25 kPa point the lower channel's branch ends (a bifurcation, not
    # a fold), and pseudo-time steps find a steady state beyond it (docs/models/navier-stokes.md);
    # where they do not, the physical transient (`march`) from the last converged state, whose
    # failed time steps are not retried with shorter ones (measured on the conforming 40 kPa
    # point, level 0: the same failure in 344 s instead of 1338 s; docs/models/navier-stokes.md, "Cost of a
    # failure"). The channels' Newton steps are solved by GMRES with the factors of an earlier
    # Jacobian (`NSOptions.factors` "kept", refactorised when GMRES needs more than 25 iterations),
    # also below `stokes.DIRECT_LIMIT`: a coupling evaluation moves the geometry a little and the
    # old factors still precondition well. Measured on the combined rung (neo-Hookean, compliant
    # walls, conforming, level 0; 4, 8, 12, 16, 20 kPa, two runs side by side): 20.5, 20.1, 22.5,
    # 32.7, 47.1 s a point against 36.4, 27.8, 27.8, 51.2, 58.2 s with a factorisation per step,
    # the same coupling iterations, Q the same to 2e-14
    ns_options = NSOptions(backflow=1.0, ptc_steps=100, march_steps=150, march_retries=0, factors="kept")

    def __init__(self, scene: Scene, geom: JunctionGeometry, comm):
        super().__init__(scene, geom, comm)
        self._R0 = {}
        for side, cs in self.solvers.items():
            self._R0[side] = cs.stokes(1.0).R  # unit Stokes on the reference geometry
            cs.reset()
        self._flows = {side: None for side in SIDES}
        self.forcing = self.FORCING
        self.affine_steps = 0  # Newton steps of channels + network together (`respond`)
        self.secant_rounds = 0  # responses that fell back to secant rounds
        self.backtracks = 0  # channel steps shortened by backtracking

    def _channel(self, ch, eta, opts):
        rho = self.scene.fluid.density
        walls = [ch.wall, WINDOW]
        return ChannelNavierStokes(ch.mesh, ch.facet_tags, ch.inlet, ch.outlet, walls, eta, rho, self.ns_options)

    def _secant(self, side: str) -> float:
        f = self._flows[side]
        return f.R if f is not None and f.dp != 0 and f.Q_out != 0 else self._R0[side]

    def solve(self):
        raise NotImplementedError("a Navier–Stokes channel has no unit solve: use respond(network, dp)")

    def respond(self, network: JunctionNetwork, dp: float) -> tuple[PortPressures, dict]:
        """Newton steps of both channels and the network together, until every channel's residual
        is below `forcing` (at most `MAX_ROUNDS`): an inexact solve whose accuracy the junction
        tightens as the coupling converges (`tighten`), so that the map it iterates is a function
        of the deflection to that accuracy. Each step: every channel stages one Newton step at the
        drop the network gives it with its secant resistance, with the step's exact affine
        dependence on the drop (`ChannelNavierStokes.stage_step`); the network picks the drops
        from those affine laws; the channels take their steps there. The flows then agree with
        the network's Q exactly. A step that does not reduce a channel's residual (Newton out of
        its basin, e.g. after a large move of the geometry) falls back to secant rounds with a
        full solve per channel (continuation in Δp: the only nested solve)."""
        if dp == 0:
            return self._respond_secant(network, dp)
        net, flows = None, None
        for _ in range(self.MAX_ROUNDS):
            guess = network.solve(dp, self._secant("upper"), self._secant("lower"))
            drops0 = {"upper": guess.dp_upper, "lower": guess.dp_lower}
            saved = {side: cs.state() for side, cs in self.solvers.items()}
            laws = {side: self.solvers[side].stage_step(drops0[side]) for side in SIDES}
            r_start = {side: self.solvers[side].staged_residual for side in SIDES}
            R = {side: 1.0 / laws[side][1] for side in SIDES}
            c = {side: drops0[side] - laws[side][0] * R[side] for side in SIDES}
            net = network.solve(dp, R["upper"], R["lower"], c["upper"], c["lower"])
            drops = {"upper": net.dp_upper, "lower": net.dp_lower}
            if not all(drops[side] * drops0[side] > 0 for side in SIDES):
                self._restore(saved)
                return self._respond_secant(network, dp)
            flows = {side: self.solvers[side].commit_step(drops[side]) for side in SIDES}
            self.affine_steps += 1
            for side in SIDES:  # backtracking on a step that did not reduce the residual
                if not flows[side].residual < max(r_start[side], self.forcing):
                    flows[side] = self._backtrack(side, saved[side][1], drops[side], r_start[side])
            if flows["upper"] is None or flows["lower"] is None:
                self._restore(saved)
                return self._respond_secant(network, dp)
            self._flows = flows
            if all(f.residual <= self.forcing and abs(f.Q_out / net.Q - 1) <= self.forcing for f in flows.values()):
                break
        return net, flows

    def _backtrack(self, side: str, start: np.ndarray, dpc: float, r_start: float):
        """The fraction 1/2, 1/4, ... (`BACKTRACKS` halvings) of the step just taken from ``start``
        that reduces the residual, as the channel's state; None if none does (the flux then no
        longer equals the network's Q: the next round corrects it)."""
        cs = self.solvers[side]
        full = cs.w.x.array.copy()
        lam = 1.0
        for _ in range(self.BACKTRACKS):
            lam *= 0.5
            cs.w.x.array[:] = start + lam * (full - start)
            f = cs.newton_step(dpc, 0)  # no iteration: the state's flow and residual
            if f.residual < r_start:
                self.backtracks += 1
                return f
        return None

    def _restore(self, saved) -> None:
        for side, state in saved.items():
            self.solvers[side].restore(state)

    def _respond_secant(self, network: JunctionNetwork, dp: float) -> tuple[PortPressures, dict]:
        """Rounds of (network with the channels' secant resistances, Newton steps per channel at
        the drops it gives, a full solve where they fail) until every channel's residual and its
        flow against the network's are below `forcing` (at most `MAX_ROUNDS`)."""
        self.secant_rounds += 1
        for _ in range(self.MAX_ROUNDS):
            net = network.solve(dp, self._secant("upper"), self._secant("lower"))
            flows = {side: self._step(side, net.dp_upper if side == "upper" else net.dp_lower) for side in SIDES}
            self._flows = flows
            if net.Q == 0 or all(
                f.residual <= self.forcing and abs(f.Q_out / net.Q - 1) <= self.forcing for f in flows.values()
            ):
                break
        return net, flows

    def _step(self, side: str, dpc: float):
        cs = self.solvers[side]
        if dpc == 0:
            return cs.solve(0.0)
        state = cs.state()
        f = cs.newton_step(dpc, self.newton_steps, scale=True, until=self.FORCING)
        if not f.residual <= self.FORCING:
            # Newton left its basin (e.g. a large step of the geometry): back to the state before,
            # and a full solve with continuation in dp (the only nested solve, as a fallback),
            # without repeating the Newton run at dpc from that state that just failed
            cs.restore(state)
            f = cs.solve(dpc, direct=False)
            if not f.converged:
                raise FluidSolverError(
                    f"{side} channel: Navier-Stokes did not converge at dp = {dpc:.4g} Pa (reached {f.dp:.4g} Pa)"
                    + self._unsettled(cs, dpc)
                )
        return f

    @staticmethod
    def _unsettled(cs, dpc: float) -> str:
        """What the channel's march fallback saw at the drop ``dpc``, for a failure message."""
        u = cs.unsettled
        if u is None or u[0] != dpc:
            return ""
        return (
            f"; its transient did not settle in {u[1] * 1e3:.3g} ms (steady residual {u[2]:.1e} to {u[3]:.1e} "
            "over the second half: the flow may be unsteady there)"
        )

    def persist(self, full: bool) -> None:
        """Pseudo-time steps and the march where a channel's continuation in Δp fails (``full``),
        or continuation only. A point's first attempt fails fast: where it jumps far from the
        last converged point (10 -> 40 kPa on the ladder), the fallbacks spent minutes on the
        channel geometries of its first coupling iterates, and the junction's pressure sub-steps,
        which take over after a failure, got the rectangular 40 kPa point at level 0 through in 330 s
        instead of 1557 s (docs/models/navier-stokes.md, "Cost of a failure")."""
        opts = self.ns_options if full else dataclasses.replace(self.ns_options, ptc_steps=0, march_steps=0)
        for cs in self.solvers.values():
            cs.opt = opts

    def flow_state(self) -> dict | None:
        """Each channel's state, ``{side: (Δp, velocity-pressure dof values)}`` (`state`): the start
        of a later response on the same geometry (the unsteady rung's start from a converged point,
        which would otherwise march to that point's flow from rest: 4-18 min on the conforming
        24 kPa point at level 0). On several processes the values are each rank's own: valid in
        memory, not in a file (a study's checkpoint keeps them on one process only)."""
        return {side: cs.state() for side, cs in self.solvers.items()}

    def set_flow_state(self, state: dict) -> None:
        """Put back each channel's state taken by `flow_state` (on the current geometry), and the
        secant resistances the next response starts from: those of that state. The response
        scales each channel's state to the drop those secants give (`stage_step`), so a secant
        left by another response (a failed attempt at 36 kPa: drops of 16.9 kPa for the restored
        24 kPa point's 11.2) would scale the restored flow by half again, and its Newton failed."""
        for side, st in state.items():
            cs = self.solvers[side]
            cs.restore(st)
            self._flows[side] = cs.newton_step(st[0], 0) if st[0] != 0 else None  # no iteration: its flow

    def reset(self) -> None:
        """Forget the flow: each channel at rest and the unit-Stokes secants, as after
        construction (the next response starts from Stokes, whatever responses came before)."""
        for cs in self.solvers.values():
            cs.reset()
        self._flows = {side: None for side in SIDES}

    def tighten(self, coupling_residual: float) -> None:
        """Set the inexactness of the next response from the coupling residual (Eisenstat-Walker
        style: a tenth of it, between `NS_TOL` and `FORCING`)."""
        self.forcing = float(min(self.FORCING, max(self.NS_TOL, 0.1 * coupling_residual)))

    def consistent(self, net: PortPressures, flows: dict, tol: float) -> bool:
        if net.Q == 0:
            return True
        return all(f.residual <= self.NS_TOL and abs(f.Q_out / net.Q - 1) <= tol for f in flows.values())

    def wall_pressure(self, net: PortPressures, side: str):
        """The channel's absolute wall pressure (gauge p_out = 0) plus the network's outlet pressure."""
        return self._wall_values(side, net.upper_out if side == "upper" else net.lower_out, 1.0)

    def load(self, net: PortPressures):
        """Transmural load q = p_upper - p_lower (Pa): each channel's pressure is absolute (gauge
        p_out = 0), offset by the network's outlet pressure."""
        pu = net.upper_out + self._window_pressure("upper")
        pl = net.lower_out + self._window_pressure("lower")
        q = dolfinx.fem.Function(self.load_space)
        q.x.array[:] = pu - pl
        return q


class LubricationFluid(_Linear):
    """2D Reynolds equation on both channels' footprints (redundant on every rank of ``comm``)."""

    name = "lubrication"

    def __init__(self, scene: Scene, geom: JunctionGeometry, comm):
        self.scene, self.comm = scene, comm
        win = load_window(geom, comm)
        fp = load_footprint(geom, comm, window=win.arrays)
        self.membrane_mesh = win.mesh
        self.load_space = function_space(self.membrane_mesh, "Lagrange", 2)
        qx = self.load_space.tabulate_dof_coordinates()[:, :2]
        self.solvers, self._zeta_eval, self._p_eval = {}, {}, {}
        for side in SIDES:
            cr = self.solvers[side] = ChannelReynolds(
                fp,
                side,
                scene.device.channel(side),
                scene.fluid.viscosity,
                wall_correction=scene.numerics.wall_correction,
            )
            self._zeta_eval[side] = PointEvaluator(self.membrane_mesh, cr.dof_x, outside="zero")
            self._p_eval[side] = PointEvaluator(cr.mesh, qx)
            if not np.all(self._p_eval[side].inside):
                raise RuntimeError(f"{side} footprint does not cover the window")
        self.mesh_size = mean_cell_size(fp.mesh)

    def set_deflection(self, zeta, wall_motion=None) -> None:
        # the far walls' motion (compliant walls) is the solvers' own (`set_walls`), over the footprint
        for side in SIDES:
            self.solvers[side].set_deflection(self._zeta_eval[side](zeta), self.scene.numerics.eps_gap)

    def wall_points(self) -> dict:
        """The far wall above (upper) / below (lower) every dof of each channel's footprint, then
        the membrane plane (y = 0) at the same dofs."""
        out = {}
        for side in SIDES:
            cr, ch = self.solvers[side], self.scene.device.channel(side)
            x, z = cr.dof_x[:, 0], cr.dof_x[:, 1]
            y = ch.depth(z) if side == "upper" else -ch.depth(x)
            out[side] = np.concatenate([np.column_stack([x, y, z]), np.column_stack([x, 0 * y, z])])
        return out

    def set_walls(self, displacement: dict) -> None:
        """The channel deepens by the far wall's motion away from the membrane plane's."""
        for side, d in displacement.items():
            n = len(d) // 2
            far, plane = d[:n, 1], d[n:, 1]
            self.solvers[side].set_walls(far - plane if side == "upper" else plane - far)

    def wall_pressure(self, net: PortPressures, side: str):
        """The unit footprint pressure scaled to the network's drop, plus its outlet pressure, at
        the channel's dofs (the wall pressure of a lubrication flow)."""
        cr = self.solvers[side]
        if side == "upper":
            return cr.dof_x[:, 0].copy(), net.upper_out + net.dp_upper * cr.p.x.array
        return cr.dof_x[:, 1].copy(), net.lower_out + net.dp_lower * cr.p.x.array

    def solve(self):
        return {side: self.solvers[side].solve() for side in SIDES}

    def unit_fields(self) -> dict:
        """{side: the last unit solve's pressure at the window's load dofs}, detached from the solver."""
        return {side: self._p_eval[side](self.solvers[side].p) for side in SIDES}

    def load(self, net: PortPressures):
        return self.load_with(net, self.unit_fields())

    def min_jacobian(self) -> float:
        return 1.0  # no moving mesh; see min_gap_ratio

    def close(self) -> None:
        """Free both channels' PETSc objects (`ChannelReynolds.destroy`)."""
        for cr in self.solvers.values():
            cr.destroy()

    @property
    def num_dofs(self) -> int:
        return sum(s.num_dofs for s in self.solvers.values())


FLUIDS = {"lubrication": LubricationFluid, "stokes": StokesFluid, "navier-stokes": NavierStokesFluid}
