"""The coupled single junction [12]: fluid (stokes | lubrication) + lumped network + FvK membrane.

One point (applied pressure dp) is a partitioned fixed point on the deflection zeta (the ζ dofs
of the membrane's P2 space):

    zeta -> move the fluid geometry / gap -> unit solves of both channels (R_upper, R_lower, p̂)
         -> network: Q and port pressures -> load q = p_upper - p_lower on the window
         -> membrane (Newton, warm start) -> new zeta

accelerated by constant relaxation, Aitken or IQN-ILS (`fsi_knot.coupled.accelerators`), with a predictor
from earlier points and every iterate projected onto the admissible gap. Each channel is linear
for a fixed geometry, so the network scales unit fields instead of re-solving per pressure.
A point that does not converge is returned with ``converged = False`` and its history.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import FluidSolverError, InputError, MembraneSolverError, SolverError
from ..core.knots import Knot
from ..core.scene import Scene
from ..fem.compat import MPI, cell_dofs, dolfinx, free_petsc_garbage, function_space, ufl
from ..fem.transfer import PointEvaluator
from ..membrane.solver import MembraneSolver, channel_depth
from .accelerators import Bounds, CouplingOptions, make_accelerator, solve_fixed_point
from .fluids import FLUIDS, junction_geometry
from .network import JunctionNetwork
from .walls import WindowWalls

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MembraneMaps:
    """The membrane state on its P1 vertices, for storage and figures (SI).

    ``points`` (n, 2) vertex coordinates (x, z) [m], ``cells`` (m, 3) triangles, ``zeta`` (n,)
    deflection [m], ``q`` (n,) transmural load [Pa] (0 before any point), ``zeta_dofs`` the
    deflection at the membrane's own dofs (what `CoupledJunction.seed` takes back).
    """

    points: np.ndarray
    cells: np.ndarray
    zeta: np.ndarray
    q: np.ndarray
    zeta_dofs: np.ndarray


# ------------------------------------------------------------------------------------------------
@dataclass
class PointResult:
    """One coupled point (SI units)."""

    dp: float
    Q: float = math.nan
    dp_m_mean: float = math.nan  # window-averaged transmural pressure (Pa)
    zeta_max: float = math.nan  # signed deflection of largest magnitude (m)
    zeta_center: float = math.nan
    R_upper: float = math.nan  # meshed parts at the converged geometry (Pa s/m^3)
    R_lower: float = math.nan
    coupling_iterations: int = 0
    converged: bool = False
    wall_time: float = 0.0
    min_jacobian: float = math.nan  # min det J / det J_ref of the fluid cells (stokes)
    min_gap_ratio: float = math.nan  # min over the window of the open gap / undeformed depth
    membrane_newton: int = 0
    max_strain: float = math.nan
    max_slope: float = math.nan
    contact_fraction: float = math.nan
    message: str = ""
    substeps: int = 0  # intermediate pressures solved first (a retry after failure)
    wall_max: float = 0.0  # largest displacement of the compliant walls round the window (m)
    # the unsteady rung (coupled/unsteady.py): Q is then the time mean, Q_rms its rms fluctuation
    # (m^3/s), frequency the dominant one (Hz), time_integrated the time integrated (s)
    unsteady: bool = False
    Q_rms: float = math.nan
    frequency: float = math.nan
    time_integrated: float = 0.0
    history: list = field(default_factory=list)  # IterationRecord per coupling iteration
    units: list = field(default_factory=list)  # a knot of several units: per-unit summaries (dicts)

    SCALARS = (
        "dp",
        "Q",
        "dp_m_mean",
        "zeta_max",
        "zeta_center",
        "R_upper",
        "R_lower",
        "coupling_iterations",
        "converged",
        "wall_time",
        "min_jacobian",
        "min_gap_ratio",
        "membrane_newton",
        "max_strain",
        "max_slope",
        "contact_fraction",
        "substeps",
        "wall_max",
        "unsteady",
        "Q_rms",
        "frequency",
        "time_integrated",
    )

    def as_dict(self, history: bool = True) -> dict:
        d = {k: getattr(self, k) for k in self.SCALARS}
        d["message"] = self.message
        if history:
            d["history"] = [dataclasses.asdict(h) for h in self.history]
        if self.units:
            d["units"] = [dict(u) for u in self.units]
        return d


class CoupledJunction:
    """A single-junction scene solved at one fidelity and level; `solve(dp)` per point.

    Parameters
    ----------
    scene : Scene — device, fluid and `scene.numerics` (fidelity, level, coupling, ...)
    comm : MPI communicator of the 3D fluid (the membrane is redundant on every rank)
    """

    #: whether compliant walls round the window are solved (`fsi_knot.coupled.walls`)
    window_walls = True

    def __init__(self, scene: Scene, comm=MPI.COMM_WORLD):
        num = scene.numerics
        if num.fidelity not in FLUIDS:
            raise InputError(
                f"numerics.fidelity = {num.fidelity!r}: a coupled junction needs one of {', '.join(map(repr, FLUIDS))}"
            )
        self.knot = Knot.parse(scene.knot)
        self._check_knot(scene)
        t0 = time.perf_counter()
        self.scene, self.comm = scene, comm
        self.geom = junction_geometry(scene)
        self.network = JunctionNetwork.build(scene.device, scene.fluid, self.geom.margin, self.geom.margin)
        self.fluid = FLUIDS[num.fidelity](scene, self.geom, comm)
        dev = scene.device
        self.membrane = MembraneSolver(
            self.fluid.membrane_mesh,
            dev.membrane,
            lower_depth=channel_depth(dev.lower, "lower"),
            upper_depth=channel_depth(dev.upper, "upper"),
            eps_gap=num.eps_gap,
        )
        Vz = self.membrane.Vz
        zx = Vz.tabulate_dof_coordinates()
        self._depth_lower = dev.lower.depth(zx[:, 0])
        self._depth_upper = dev.upper.depth(zx[:, 1])
        self._nz = len(zx)
        # the compliant block round the window (its pressure profiles join the coupled state)
        self.walls = None
        if dev.walls.window_compliant and self.window_walls:
            self.walls = WindowWalls(scene, self.geom, self.fluid, self.membrane)
        elif dev.walls.window_compliant:
            log.warning(
                "%s: the walls round the windows are kept rigid (the straight segments are compliant)",
                type(self).__name__,
            )
        free = np.full(0 if self.walls is None else self.walls.size, np.inf)
        self.bounds = Bounds(
            lower=np.concatenate([-(1 - num.eps_gap) * self._depth_upper, -free]),
            upper=np.concatenate([(1 - num.eps_gap) * self._depth_lower, free]),
        )
        self.zeta = dolfinx.fem.Function(Vz)
        self._center = PointEvaluator(self.fluid.membrane_mesh, np.zeros((1, 2)))
        self.options = CouplingOptions.from_numerics(num)
        self.accelerator = make_accelerator(self.options)
        self._area = dev.upper.width * dev.lower.width
        self._converged: list[tuple[float, np.ndarray]] = []  # (dp, zeta) of converged points
        # the fluid's state (`Fluid.flow_state`) of the converged points that have one, by dp
        # (an unsteady point's: its last step, `unsteady.Transient`): where the unsteady rung starts
        self._flows: dict[float, object] = {}
        self._unsteady: set[float] = set()  # the dp of converged points that were unsteady
        self._sign = 0.0  # flow direction of the last nonzero point (IQN history is per direction)
        self.fluid_solves = 0
        self.last_load = None  # transmural load (Function) of the last solved point
        # the largest window load (Pa) an evaluation hands the membrane, None: any (the unsteady
        # rung sets it, `UnsteadyOptions.load_limit`): a larger one fails the evaluation at once
        self.max_load = None
        self.setup_time = time.perf_counter() - t0
        log.info(
            "%s junction, level %d: %d fluid dofs, %d membrane dofs, set up in %.1f s",
            num.fidelity,
            num.level,
            self.fluid.num_dofs,
            self.membrane.num_dofs,
            self.setup_time,
        )

    def _check_knot(self, scene: Scene) -> None:
        if self.knot.n_units != 1:
            raise InputError(
                f"knot = {scene.knot!r}: a single junction solves one-unit knots ([12]); "
                "several units are solved by fsi_knot.coupled.knot.CoupledKnot"
            )

    def _reset_membrane(self) -> None:
        """Forget the membrane state (after a failed point)."""
        self.membrane.reset()

    def close(self) -> None:
        """Free the fluid solvers' PETSc objects; the junction cannot solve afterwards.

        A study that builds one junction after another must call it (or use ``with``): otherwise
        each discarded Stokes junction keeps its meshes and matrices alive.
        """
        self.fluid.close()
        if self.walls is not None:
            self.walls.destroy()
        free_petsc_garbage(self.comm)
        free_petsc_garbage(MPI.COMM_SELF)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    #: whether converged points keep the fluid's state (`flow_seed`); a knot's units share one
    #: fluid, whose state after a point is only its last unit's
    carries_flow = True

    def seed(self, points, flow=None, unsteady=()) -> None:
        """Start the predictor from earlier solutions: ``points`` = [(dp, deflection dofs), ...]
        (e.g. the last converged points of a stored run, `MembraneMaps.zeta_dofs`); ``flow``: a
        ``(dp, state, x)`` of `flow_seed`, the fluid's state at one of them (ignored when its dp
        is not among them); ``unsteady``: the dp of those that were unsteady points (their
        time-mean deflection has no steady flow to start an integration from)."""
        self._unsteady = {float(d) for d in unsteady}
        pad = 0 if self.walls is None else self.walls.size
        self._converged = [
            (float(dp), np.asarray(z, dtype=float).copy() if len(z) != self._nz else np.concatenate([z, np.zeros(pad)]))
            for dp, z in points
        ][-4:]
        self._flows = {}
        if flow is not None and self.carries_flow and any(d == float(flow[0]) for d, _ in self._converged):
            from .unsteady import Transient

            dp, state, x = flow
            self._flows[float(dp)] = state if x is None else Transient(np.asarray(x, dtype=float).copy(), state)

    def converged_states(self) -> list[tuple[float, np.ndarray]]:
        """``(dp, coupled state)`` of the last converged points, copies (`seed`'s ``points``: a
        later solver of the same scene and level restarts its predictor from them)."""
        return [(d, np.asarray(x, dtype=float).copy()) for d, x in self._converged]

    def _record_flow(self, dp: float, state, unsteady: bool) -> None:
        """After the point ``dp`` joined the converged points: keep the flows of those points only,
        ``state`` (a `Fluid.flow_state`, an `unsteady.Transient` or None) as this point's, and
        whether it was unsteady."""
        dp = float(dp)
        kept = {d for d, _ in self._converged}
        self._flows = {d: f for d, f in self._flows.items() if d in kept and d != dp}
        if state is not None:
            self._flows[dp] = state
        if unsteady:
            self._unsteady.add(dp)
        else:
            self._unsteady.discard(dp)

    def flow_seed(self):
        """``(dp, state, x)``: the fluid's state (`Fluid.flow_state`) at the last converged point
        that has one, ``x`` None for a steady point's, the coupled state of its last step for an
        unsteady point's (`unsteady.Transient`); or None (a linear fluid, a knot, no such point).
        On several processes the state is each rank's own."""
        from .unsteady import Transient

        if not self.carries_flow:
            return None
        for dp, _ in reversed(self._converged):
            f = self._flows.get(dp)
            if isinstance(f, Transient):
                return dp, f.flows, f.x
            if f is not None:
                return dp, f, None
        return None

    def membrane_maps(self) -> MembraneMaps:
        """The current deflection and load on the membrane's P1 vertices (`MembraneMaps`)."""
        V1 = function_space(self.fluid.membrane_mesh, "Lagrange", 1)
        z = dolfinx.fem.Function(V1)
        z.interpolate(self.zeta)
        q = dolfinx.fem.Function(V1)
        if self.last_load is not None:
            q.interpolate(self.last_load)
        return MembraneMaps(
            points=V1.tabulate_dof_coordinates()[:, :2],
            cells=cell_dofs(V1).reshape(-1, 3),
            zeta=z.x.array.copy(),
            q=q.x.array.copy(),
            zeta_dofs=self.zeta.x.array.copy(),
        )

    # ---- one evaluation of the fixed-point map ------------------------------------------------
    def _evaluate(self, dp: float, x: np.ndarray):
        motion = None
        if self.walls is not None:
            self._move_bounds(self.walls.apply(x[self._nz :]))
            motion = self.membrane.wall_motion
        self.zeta.x.array[:] = x[: self._nz]
        self.fluid.set_deflection(self.zeta, motion)
        net, flows = self.fluid.respond(self.network, dp)
        self.fluid_solves += 1
        q = self.fluid.load(net)
        if self.max_load is not None:
            q_max = self.comm.allreduce(float(np.max(np.abs(q.x.array), initial=0.0)), op=MPI.MAX)
            if not q_max <= self.max_load:
                raise MembraneSolverError(
                    f"the window load reaches {q_max:.3g} Pa, beyond the {self.max_load:.3g} Pa allowed "
                    "(an iterate far from the solution): not handed to the membrane"
                )
        res = self.membrane.solve(self._material_load(q))
        free_petsc_garbage(MPI.COMM_SELF)  # the redundant membrane's (and footprints') temporaries
        if not res.converged:
            start = "" if math.isnan(res.start_residual) else f"; its start's residual {res.start_residual:.2g}"
            frac = f"load fraction {res.load_fraction:.3g}{start}"
            raise MembraneSolverError(f"membrane Newton did not converge ({frac})")
        # the fluid follows the surface above its fixed window points (for FvK: zeta itself)
        surface = self.membrane.surface_zeta() if self.membrane.law.finite_kinematics else res.zeta
        x_new = surface.x.array.copy()
        if self.walls is not None:
            x_new = np.concatenate([x_new, self._walls_state(net, dp)])
        # a nonlinear fluid is solved inexactly: as accurate as the coupling needs next
        self.fluid.tighten(float(np.linalg.norm(x_new - x) / max(np.linalg.norm(x_new), 1e-300)))
        return x_new, net.Q, (net, flows, q, res)

    def _move_bounds(self, far: dict) -> None:
        """The deflection's bounds at the gap lines of the far walls moved by ``far`` (m)."""
        eps = self.scene.numerics.eps_gap
        self.bounds.upper[: self._nz] = (1 - eps) * (self._depth_lower + far["lower"])
        self.bounds.lower[: self._nz] = -(1 - eps) * (self._depth_upper + far["upper"])

    def _walls_state(self, net, dp: float) -> np.ndarray:
        """The walls' part of the coupled state under the last response of the junction's fluid
        as it is now (the unsteady rung swaps in its time integrators, whose pressure is the
        step's; the walls were built with the steady rung's)."""
        return self.walls.state(net, dp, self.fluid)

    def _material_load(self, q):
        """The fluid's load (known over fixed window points) at the membrane's material points:
        ``q(X) = p(X + u(X))`` for a law with finite kinematics, ``q`` itself for FvK."""
        if not self.membrane.law.finite_kinematics:
            return q
        mesh = q.function_space.mesh
        pts = self.membrane.load_points()
        # an iterate far from the solution may carry material points past the clamped edge: they
        # take the load at the nearest window point (the window is the box of the membrane mesh,
        # which is redundant on every rank)
        xy = mesh.geometry.x[:, :2]
        pts = np.clip(pts, xy.min(axis=0), xy.max(axis=0)) if pts.size else pts
        qm = dolfinx.fem.Function(self.membrane.Vz)
        qm.x.array[:] = PointEvaluator(mesh, pts)(q)
        if not np.all(np.isfinite(qm.x.array)):
            raise FluidSolverError("the window load at the membrane's material points is not finite")
        return qm

    def _consistent(self, out) -> bool:
        """A converged deflection is a solution only if the fluid's last response was one
        (a nonlinear channel: its Newton residual and its flow against the network's)."""
        net, flows, _, _ = out
        return self.fluid.consistent(net, flows, self.options.tol)

    def _predict(self, dp: float) -> np.ndarray:
        """State predicted from earlier converged points of the same sign: the deflection by
        tension scaling, the walls' pressure profiles (compliant window) in proportion to dp."""
        pts = [(d, z) for d, z in self._converged if d != 0 and np.sign(d) == np.sign(dp)]
        if not pts or dp == 0:
            return np.zeros(self.bounds.upper.shape)
        pts.sort(key=lambda p: abs(abs(p[0]) - abs(dp)))
        nz, d1 = self._nz, pts[0][0]
        walls = pts[0][1][nz:] * (dp / d1)
        s = np.cbrt(abs(dp))
        if len(pts) == 1:
            z1 = pts[0][1][:nz]
            zeta = z1 * s / np.cbrt(abs(d1))
        else:
            (d1, z1), (d2, z2) = (pts[0][0], pts[0][1][:nz]), (pts[1][0], pts[1][1][:nz])
            s1, s2 = np.cbrt(abs(d1)), np.cbrt(abs(d2))
            # linear in s = |dp|^(1/3) (the tension-dominated scaling zeta ~ dp^(1/3))
            zeta = z1 if s1 == s2 else z1 + (z1 - z2) / (s1 - s2) * (s - s1)
        return self.bounds.project(np.concatenate([zeta, walls]))

    def solve(
        self,
        dp: float,
        callback=None,
        checkpoint=None,
        first_failed: bool = False,
        sequence=(),
        transient=None,
    ) -> PointResult:
        """`solve_steady`; where the Navier-Stokes rung finds no steady point, the unsteady one
        (`fsi_knot.coupled.unsteady.solve_unsteady`: the time-mean flow).

        With ``numerics.ns_retry = "unsteady"`` (the default) a Navier-Stokes point whose first
        attempt fails goes to the unsteady rung at once, without pressure sub-steps: the
        integration in time from the nearest converged point is the continuation (it ends on the
        steady point where the transient relaxes onto one, `solve_unsteady`'s probe), and it picks
        the branch the flow takes where steady branches co-exist. Measured on the conforming
        junction (NS, neo-Hookean, compliant walls, level 0): the 24 kPa point's four sub-steps took
        1531 s (docs/models/unsteady.md, "Cost").

        ``transient = (save, resume)``: the unsteady rung's checkpoints (`unsteady.integrate_unsteady`'s
        ``save`` and ``resume``; either None): ``resume``, the state of this point's integration
        when it was killed, continues it (its steady attempt then is not repeated)."""
        ns = self.fluid.name == "navier-stokes" and dp != 0
        in_time = ns and self.scene.numerics.ns_retry == "unsteady"
        r = self.solve_steady(dp, callback, checkpoint, first_failed, sequence, then_unsteady=in_time)
        if not r.converged and ns:
            from .unsteady import solve_unsteady

            attempt = r.wall_time
            save, resume = transient or (None, None)
            r = solve_unsteady(self, dp, steady=r, save=save, resume=resume)
            r.wall_time += attempt  # the point's time: the failed steady attempt's too
            if r.converged and checkpoint is not None:
                # its state (time-mean deflection, last step) for a resume: the checkpoint holds
                # only the states of its failed first attempt otherwise
                checkpoint(list(self._converged), ())
        return r

    def solve_steady(
        self,
        dp: float,
        callback=None,
        checkpoint=None,
        first_failed: bool = False,
        sequence: Sequence[float] = (),
        then_unsteady: bool = False,
    ) -> PointResult:
        """Coupled solution at applied pressure ``dp`` (Pa). Never raises for a failed point.

        A point that fails from the predictor is retried by continuation: ``4**k`` pressure
        sub-steps (k = 1..numerics.substeps, geometric in |dp|) from the nearest converged point of
        the same sign, each sub-step warm-starting the next. The result says how many it took.
        Where sub-steps can follow, the first attempt fails fast: no costly fluid fallbacks
        (`Fluid.persist`) and no halved coupling steps (`CouplingOptions.retreats`); the sub-steps
        have both (docs/models/navier-stokes.md, "Cost of a failure").

        ``checkpoint(points, sequence)``, if given, is called after every converged attempt,
        sub-steps included, and once after a failed first attempt, before its sub-steps, with the
        predictor's converged states [(dp, deflection dofs), ...] (what `seed` takes) and the
        sub-step sequence being run (its stages in Pa, ending with ``dp``; ``()`` outside
        sub-steps): a point killed in its sub-steps resumes from the last of them and skips the
        first attempt. ``first_failed`` says that its first attempt is known to have failed (a
        resumed point whose checkpoint holds sub-steps, `RunWriter.in_substeps`): the sub-steps
        start at once, with the stages of ``sequence`` (the interrupted one, `RunWriter.sequence`)
        beyond the last converged state, so the resumed point takes the path an uninterrupted run
        would have taken; then, if those fail, the longer sequences as usual.

        ``then_unsteady``: the unsteady rung follows a failure (`solve`, a Navier-Stokes point),
        not sub-steps: the first attempt then fails fast too, is checkpointed, and is not repeated
        on resume (``first_failed``).
        """
        if not math.isfinite(dp):
            raise InputError(f"dp = {dp!r}: must be finite")
        t0 = time.perf_counter()
        then_unsteady = then_unsteady and dp != 0
        retry = dp != 0 and not then_unsteady and self.scene.numerics.substeps > 0
        fast = retry or then_unsteady

        def marked(seq: tuple[float, ...]):
            # the caller's checkpoint, told the sub-step sequence its states were taken in
            return None if checkpoint is None else (lambda states: checkpoint(states, seq))

        mark = marked(())
        if fast and first_failed:
            first = PointResult(dp=float(dp), message="failed before the interruption (not repeated)")
            what = "the unsteady rung" if then_unsteady else "its pressure sub-steps"
            log.info("dp = %g Pa: resuming %s (the first attempt failed before)", dp, what)
        else:
            first = self._solve_point(dp, callback, full=not fast, checkpoint=mark)
        if first.converged or not fast:
            return first
        if mark is not None and not first_failed:
            # the same states, now taken while solving this point: a kill in the sub-steps below
            # resumes them without repeating this failed attempt (`RunWriter.in_substeps`)
            mark(list(self._converged))
        if not retry:
            return first
        done = [abs(d) for d, _ in self._converged if np.sign(d) == np.sign(dp) and abs(d) < abs(dp)]
        a = max(done, default=0.0)
        plan = []  # (the sequence, its stages still to solve)
        resumed = np.asarray(sequence, float) if first_failed else np.empty(0)
        if resumed.size and math.isclose(resumed[-1], dp, rel_tol=1e-12):
            plan.append((resumed, [s for s in resumed if abs(s) > a * (1 + 1e-12)]))
        elif resumed.size:
            log.warning("dp = %g Pa: the interrupted sub-steps %s do not end at it; ignored", dp, resumed)
        for k in range(1, self.scene.numerics.substeps + 1):
            n = 4**k
            if plan and n <= len(plan[0][0]):
                continue  # the resumed sequence had as many stages or more
            # geometric from the anchor (or from |dp|/1e3, where the response is near linear)
            stages = (
                np.geomspace(a, abs(dp), n + 1)[1:] if a > 1e-3 * abs(dp) else np.geomspace(1e-3 * abs(dp), abs(dp), n)
            ) * np.sign(dp)
            plan.append((stages, list(stages)))
        notes = []
        for stages, todo in plan:
            n = len(stages)
            self.accelerator = make_accelerator(self.options)  # drop the failed attempt's history
            if len(todo) < n:
                log.info("dp = %g Pa: resuming %d of its %d pressure sub-steps at %g Pa", dp, len(todo), n, todo[0])
            else:
                log.info("dp = %g Pa: retrying with %d pressure sub-steps from %g Pa", dp, n, a * np.sign(dp))
            step = marked(tuple(float(s) for s in stages))
            for stage in todo[:-1]:
                r = self._solve_point(float(stage), checkpoint=step)
                if not r.converged:
                    notes.append(f"{n} sub-steps failed at {stage:.4g} Pa ({r.message})")
                    break
            else:
                r = self._solve_point(dp, callback, checkpoint=step)
                if r.converged:
                    r.substeps = n - 1
                    resumed_note = f", {len(todo) - 1} of them after the interruption" if len(todo) < n else ""
                    r.message = (
                        f"converged after {n - 1} pressure sub-steps{resumed_note} (first attempt: {first.message})"
                    )
                    r.wall_time = time.perf_counter() - t0
                    log.info("dp = %g Pa: %s", dp, r.message)
                    return r
                notes.append(f"{n} sub-steps: final point {r.message}")
        first.message += "; retries: " + "; ".join(notes)
        first.wall_time = time.perf_counter() - t0
        return first

    def _solve_point(self, dp: float, callback=None, full: bool = True, checkpoint=None) -> PointResult:
        """One attempt at ``dp`` from the predictor; ``full = False`` fails fast (no costly fluid
        fallbacks, no halved coupling steps); ``checkpoint`` as in `solve`."""
        t0 = time.perf_counter()
        self.fluid.persist(full)
        options = self.options if full else dataclasses.replace(self.options, retreats=0)
        out = PointResult(dp=float(dp))
        if dp != 0 and np.sign(dp) != self._sign:
            if self._sign != 0:  # the other direction's secant history points the wrong way
                self.accelerator = make_accelerator(self.options)
            self._sign = float(np.sign(dp))
        x0 = self._predict(dp)
        # one contact penalty for all the coupling iterations of the point (the load is at most dp)
        self.membrane.contact_load_scale = abs(float(dp))
        self.fluid.tighten(1.0)  # a new point starts coarse
        scale = 1e-12 * max(self.scene.device.upper.height, self.scene.device.lower.height)
        try:
            fp = solve_fixed_point(
                lambda x: self._evaluate(dp, x),
                x0,
                self.accelerator,
                options,
                bounds=self.bounds,
                x_scale=scale,
                callback=callback,
                accept=self._consistent,
            )
        except SolverError as exc:  # a fluid/linear-solver failure: record it (anything else is a bug)
            out.message = f"failed: {exc}"
            out.wall_time = time.perf_counter() - t0
            log.warning("dp = %g Pa: %s", dp, out.message)
            self._reset_membrane()
            return out
        out.history, out.coupling_iterations, out.converged, out.message = (
            fp.history,
            fp.iterations,
            fp.converged,
            fp.message,
        )
        if fp.output is not None:
            self._fill(out, fp)
        if out.converged and not out.min_jacobian > 0:
            out.converged = False
            out.message = (
                f"inverted fluid cells (min det J ratio {out.min_jacobian:.3g}): refine the level or "
                "raise numerics.eps_gap"
            )
        if out.converged:
            self._converged.append((float(dp), fp.x.copy()))
            self._converged = self._converged[-4:]
            self._record_flow(dp, self.fluid.flow_state() if self.carries_flow else None, unsteady=False)
            if checkpoint is not None:
                checkpoint(list(self._converged))
        else:
            log.warning("dp = %g Pa: coupling %s", dp, out.message)
            self._reset_membrane()
        out.wall_time = time.perf_counter() - t0
        return out

    def _fill(self, out: PointResult, fp) -> None:
        """The point's summaries from the fixed point's last output."""
        net, flows, q, res = fp.output
        self.last_load = q
        zeta = fp.x[: self._nz]
        self.zeta.x.array[:] = zeta
        out.Q = net.Q
        out.R_upper, out.R_lower = flows["upper"].R, flows["lower"].R
        out.dp_m_mean = self._mean(q)
        i = int(np.argmax(np.abs(zeta)))
        out.zeta_max = float(zeta[i])
        out.zeta_center = float(self._center(self.zeta)[0])
        out.min_jacobian = self.fluid.min_jacobian()
        out.min_gap_ratio = self.min_gap_ratio(zeta)
        out.membrane_newton = res.newton_iterations
        out.max_strain, out.max_slope = res.max_strain, res.max_slope
        out.contact_fraction = res.contact_fraction if res.contact_fraction is not None else 0.0
        out.wall_max = 0.0 if self.walls is None else self.walls.max_motion()

    def min_gap_ratio(self, zeta: np.ndarray) -> float:
        """Smallest open gap over the undeformed depth, in either channel, for the deflection dofs
        ``zeta`` (m), to the far walls as they are (compliant walls move them); 1 where a channel
        has no depth (outside its section)."""
        move = self.membrane.wall_motion
        hl = self._depth_lower + (move["lower"].x.array if "lower" in move else 0.0)
        hu = self._depth_upper + (move["upper"].x.array if "upper" in move else 0.0)
        gl = np.divide(hl - zeta, self._depth_lower, out=np.ones_like(zeta), where=self._depth_lower > 0)
        gu = np.divide(hu + zeta, self._depth_upper, out=np.ones_like(zeta), where=self._depth_upper > 0)
        return float(min(gl.min(), gu.min()))

    def _mean(self, q) -> float:
        form = dolfinx.fem.form(q * ufl.dx)
        return float(dolfinx.fem.assemble_scalar(form)) / self._area

    def rigid_flow(self, dp: float, max_iterations: int = 50, tol: float | None = None) -> float:
        """Q (m^3/s) with the membrane held flat (the fluid's response on the undeformed geometry,
        repeated until it is consistent to ``tol``, default the coupling tolerance: once for a
        linear fluid)."""
        self.zeta.x.array[:] = 0.0
        if self.walls is not None:  # the walls rigid, too
            self.fluid.set_walls({side: np.zeros_like(p) for side, p in self.fluid.wall_points().items()})
        self.fluid.set_deflection(self.zeta)
        self.fluid.persist(True)
        tol = self.options.tol if tol is None else float(tol)
        for _ in range(max_iterations):
            self.fluid.tighten(tol)
            net, flows = self.fluid.respond(self.network, dp)
            if self.fluid.consistent(net, flows, tol):
                return net.Q
        raise FluidSolverError(
            f"rigid flow at dp = {dp:g} Pa: the channels did not settle in {max_iterations} responses"
        )
