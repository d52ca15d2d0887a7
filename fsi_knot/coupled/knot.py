"""A knot of N identical units solved directly: N coupled junctions in one partitioned point.

See `docs/models/network.md`, "Knots". Each unit is a junction of the scene's device with its own
membrane; the 2N channels are in series in the knot's flow order (`KnotPath`: a tube and a
straight length at each end of every channel, as in the single junction). One point is a fixed
point on the stacked deflections ``x = (zeta_1, ..., zeta_N)``:

    x -> for every unit: move the shared fluid to zeta_k, unit solves (R_upper, R_lower, p̂)
      -> the knot's path: one Q, every channel's port pressures
      -> for every unit: load q_k = p_upper - p_lower, its membrane (own state) -> new zeta_k

accelerated by the same IQN-ILS (or Aitken / constant) on the stacked vector, with the same
predictor, bounds and pressure sub-steps as `CoupledJunction` (which this extends). The units
share one fluid (meshes, forms, solver objects: only the deflection differs) and one membrane
solver whose state is swapped per unit. Linear fluid rungs only (lubrication, Stokes): their unit
fields describe a channel exactly, so each unit needs one solve per coupling iteration.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.errors import FluidSolverError, InputError, MembraneSolverError
from ..core.knots import Knot
from ..core.params import KNOT_SOLVE_FIDELITIES, SIDES
from ..core.scene import Scene
from ..fem.compat import MPI, dolfinx, free_petsc_garbage
from .accelerators import Bounds
from .junction import CoupledJunction, MembraneMaps, PointResult
from .network import KnotPath

#: fluid rungs a knot of several units can use (linear: unit fields scale with the port pressures)
KNOT_FLUIDS = KNOT_SOLVE_FIDELITIES


class CoupledKnot(CoupledJunction):
    """A knot of ``scene.knot`` (any sequence of identical units, e.g. "[1342]"), one point per
    `solve(dp)`; the API and `PointResult` of `CoupledJunction`, with per-unit summaries in
    ``PointResult.units`` and the scalar columns taken over all units (see `_fill`).

    Compliant walls: the straight segments of the knot's path are compliant; the block round
    each unit's window is kept rigid (`window_walls`; a knot's units would each need their own
    block state in the fixed point)."""

    carries_flow = False  # the units share the fluid objects
    window_walls = False

    def _check_knot(self, scene: Scene) -> None:
        if scene.numerics.fidelity not in KNOT_FLUIDS:
            raise InputError(
                f"numerics.fidelity = {scene.numerics.fidelity!r}: a knot of several units is solved "
                f"with one of {', '.join(map(repr, KNOT_FLUIDS))}"
            )
        if self.knot.letters and self.knot.n_units > 1:
            raise InputError(
                f"knot = {scene.knot!r}: a scene has one device; non-identical units beyond one "
                "([AB]) are not supported by the direct solve"
            )

    def __init__(self, scene: Scene, comm=MPI.COMM_WORLD):
        t0 = time.perf_counter()
        super().__init__(scene, comm)
        n = self.n_units = self.knot.n_units
        self.path = KnotPath(self.knot, self.network)
        self._m = len(self.zeta.x.array)
        one = self.bounds
        self.bounds = Bounds(lower=np.tile(one.lower, n), upper=np.tile(one.upper, n))
        self._states = [self.membrane.state() for _ in range(n)]
        self._x = np.zeros(n * self._m)
        self._ns_states: dict = {}  # (unit, side) -> the Navier-Stokes channel's state of that unit
        self._secants: dict = {}  # (unit, side) -> its last secant resistance (Pa s/m^3)
        self.last_loads = [None] * n
        self.setup_time = time.perf_counter() - t0

    # ---- stacked vectors ---------------------------------------------------------------------
    def _block(self, x: np.ndarray, k: int) -> np.ndarray:
        return x[k * self._m : (k + 1) * self._m]

    def _reset_membrane(self) -> None:
        self.membrane.reset()
        self._states = [self.membrane.state() for _ in range(self.n_units)]

    def _unit_flows(self, dp: float, x: np.ndarray):
        """Every unit's channel flows and window fields on its deflection (blocks of ``x``), and
        the path's solution: ``(Q, ports, flows per unit, fields per unit)``.

        Linear channels: one unit solve each, scaled by the path (`fields` per Pa). Navier-Stokes:
        the units share the channel solvers, each keeping its own state; rounds of (the path with
        every channel's secant resistance, each unit's channels solved at the drops it gives,
        warm-started from the unit's own state) until every channel carries the path's Q to the
        fluid's current forcing (`NavierStokesFluid.tighten`); `fields` are then the channels'
        absolute pressures (gauge p_out = 0)."""
        fl = self.fluid
        if fl.name != "navier-stokes":
            R, fields, flows_all = {}, [], []
            for k in range(self.n_units):
                self.zeta.x.array[:] = self._block(x, k)
                fl.set_deflection(self.zeta)
                flows = fl.solve()
                self.fluid_solves += 1
                fields.append(fl.unit_fields())
                flows_all.append(flows)
                for side in SIDES:
                    R[(k, side)] = flows[side].R
            Q, ports = self.path.solve(dp, R)
            return Q, ports, flows_all, fields
        if dp == 0:
            R = {(k, side): fl._R0[side] for k in range(self.n_units) for side in SIDES}
            Q, ports = self.path.solve(0.0, R)
            for side in SIDES:
                fl.solvers[side].reset()
            flows = {side: fl.solvers[side].solve(0.0) for side in SIDES}
            n_load = dolfinx.fem.Function(fl.load_space).x.array.size
            fields = [{side: np.zeros(n_load) for side in SIDES} for _ in range(self.n_units)]
            return Q, ports, [flows] * self.n_units, fields
        R = {key: self._secants.get(key, fl._R0[key[1]]) for key in self._unit_keys()}
        for _ in range(fl.MAX_ROUNDS):
            Q, ports = self.path.solve(dp, R)
            flows_all, fields = [], []
            for k in range(self.n_units):
                self.zeta.x.array[:] = self._block(x, k)
                fl.set_deflection(self.zeta)
                drops = {"upper": ports[k].dp_upper, "lower": ports[k].dp_lower}
                flows = {}
                for side in SIDES:
                    cs = fl.solvers[side]
                    if (k, side) in self._ns_states:
                        cs.restore(self._ns_states[(k, side)])
                    else:
                        cs.reset()
                    f = cs.solve(drops[side])
                    if not f.converged:
                        raise FluidSolverError(
                            f"unit {k + 1}, {side} channel: Navier-Stokes did not converge at dp = "
                            f"{drops[side]:.4g} Pa (reached {f.dp:.4g} Pa)"
                        )
                    self._ns_states[(k, side)] = cs.state()
                    flows[side] = f
                    R[(k, side)] = f.R
                self.fluid_solves += 1
                fields.append({side: fl._window_pressure(side) for side in SIDES})
                flows_all.append(flows)
            if all(abs(f.Q_out / Q - 1) <= fl.forcing for fs in flows_all for f in fs.values()):
                break
        self._secants = dict(R)
        return Q, ports, flows_all, fields

    def _unit_keys(self):
        return [(k, side) for k in range(self.n_units) for side in SIDES]

    def _load(self, port, field):
        """Unit load: linear channels' per-Pa fields scaled by the port drops, Navier-Stokes'
        absolute pressures offset by the ports' outlet pressures."""
        if self.fluid.name != "navier-stokes":
            return self.fluid.load_with(port, field)
        q = dolfinx.fem.Function(self.fluid.load_space)
        q.x.array[:] = port.upper_out + field["upper"] - port.lower_out - field["lower"]
        return q

    def _evaluate(self, dp: float, x: np.ndarray):
        Q, ports, flows_all, fields = self._unit_flows(dp, x)
        x_new = np.empty_like(x)
        loads, results = [], []
        for k in range(self.n_units):
            q = self._load(ports[k], fields[k])
            self.membrane.restore(self._states[k])
            res = self.membrane.solve(self._material_load(q))
            free_petsc_garbage(MPI.COMM_SELF)
            if not res.converged:
                raise MembraneSolverError(
                    f"unit {k + 1}: membrane Newton did not converge (load fraction {res.load_fraction:.3g})"
                )
            surface = self.membrane.surface_zeta() if self.membrane.law.finite_kinematics else res.zeta
            x_new[k * self._m : (k + 1) * self._m] = surface.x.array
            self._states[k] = self.membrane.state()
            loads.append(q)
            results.append(res)
        if self.fluid.name == "navier-stokes":
            self.fluid.tighten(float(np.linalg.norm(x_new - x) / max(np.linalg.norm(x_new), 1e-300)))
        return x_new, Q, (ports, flows_all, loads, results)

    def _consistent(self, out) -> bool:
        """Linear fluids respond exactly; Navier-Stokes channels at the coupling's last forcing:
        consistent once every channel carries the path's Q to the coupling tolerance."""
        if self.fluid.name != "navier-stokes":
            return True
        ports, flows_all = out[0], out[1]
        Q = ports[0].Q
        tol = self.options.tol
        return Q == 0 or all(abs(f.Q_out / Q - 1) <= tol for fs in flows_all for f in fs.values())

    def _fill(self, out: PointResult, fp) -> None:
        """Per-unit summaries in ``out.units``; the scalar columns over all units: the largest
        |zeta| (signed), strain, slope and contact fraction, the smallest gap and Jacobian, the
        summed Newton iterations and meshed resistances per side, and ``dp_m_mean`` /
        ``zeta_center`` of the most deflected unit."""
        ports, flows_all, loads, results = fp.output
        self._x = fp.x.copy()
        self.last_loads = loads
        out.Q = ports[0].Q
        units = []
        for k in range(self.n_units):
            zeta = self._block(fp.x, k)
            self.zeta.x.array[:] = zeta
            self.fluid.set_deflection(self.zeta)
            i = int(np.argmax(np.abs(zeta)))
            res = results[k]
            units.append(
                {
                    "unit": k + 1,
                    "R_upper": flows_all[k]["upper"].R,
                    "R_lower": flows_all[k]["lower"].R,
                    "upper_in": ports[k].upper_in,
                    "upper_out": ports[k].upper_out,
                    "lower_in": ports[k].lower_in,
                    "lower_out": ports[k].lower_out,
                    "dp_m_mean": self._mean(loads[k]),
                    "zeta_max": float(zeta[i]),
                    "zeta_center": float(self._center(self.zeta)[0]),
                    "min_jacobian": self.fluid.min_jacobian(),
                    "min_gap_ratio": self.min_gap_ratio(zeta),
                    "membrane_newton": res.newton_iterations,
                    "max_strain": res.max_strain,
                    "max_slope": res.max_slope,
                    "contact_fraction": res.contact_fraction if res.contact_fraction is not None else 0.0,
                }
            )
        out.units = units
        top = max(units, key=lambda u: abs(u["zeta_max"]))
        out.zeta_max, out.zeta_center, out.dp_m_mean = top["zeta_max"], top["zeta_center"], top["dp_m_mean"]
        out.R_upper = sum(u["R_upper"] for u in units)
        out.R_lower = sum(u["R_lower"] for u in units)
        out.min_jacobian = min(u["min_jacobian"] for u in units)
        out.min_gap_ratio = min(u["min_gap_ratio"] for u in units)
        out.membrane_newton = sum(u["membrane_newton"] for u in units)
        out.max_strain = max(u["max_strain"] for u in units)
        out.max_slope = max(u["max_slope"] for u in units)
        out.contact_fraction = max(u["contact_fraction"] for u in units)

    def membrane_maps(self) -> MembraneMaps:
        """Every unit's deflection and load on the P1 vertices, the units side by side: unit k's
        copy of the window is shifted by ``1.25 k`` window widths in x; ``zeta_dofs`` is the
        stacked deflection (what `seed` takes back)."""
        base = self._unit_maps(0)
        width = float(np.ptp(base.points[:, 0])) if len(base.points) else 0.0
        parts = [base] + [self._unit_maps(k) for k in range(1, self.n_units)]
        npts = len(base.points)
        points = np.concatenate([p.points + np.array([1.25 * width * k, 0.0]) for k, p in enumerate(parts)])
        cells = np.concatenate([p.cells + k * npts for k, p in enumerate(parts)])
        return MembraneMaps(
            points=points,
            cells=cells,
            zeta=np.concatenate([p.zeta for p in parts]),
            q=np.concatenate([p.q for p in parts]),
            zeta_dofs=self._x.copy(),
        )

    def _unit_maps(self, k: int) -> MembraneMaps:
        self.zeta.x.array[:] = self._block(self._x, k)
        self.last_load = self.last_loads[k]
        return super().membrane_maps()

    def rigid_flow(self, dp: float, max_iterations: int = 50, tol: float | None = None) -> float:
        """Q (m^3/s) with every membrane held flat."""
        if self.fluid.name == "navier-stokes":
            return self._unit_flows(dp, np.zeros(self.n_units * self._m))[0]
        self.zeta.x.array[:] = 0.0
        self.fluid.set_deflection(self.zeta)
        flows = self.fluid.solve()
        R = {(k, side): flows[side].R for k in range(self.n_units) for side in SIDES}
        return self.path.solve(dp, R)[0]


def coupled_solver(scene: Scene, comm=MPI.COMM_WORLD) -> CoupledJunction:
    """The direct solver of the scene's knot: `CoupledJunction` for one unit, `CoupledKnot` for more."""
    return CoupledKnot(scene, comm) if Knot.parse(scene.knot).n_units > 1 else CoupledJunction(scene, comm)
