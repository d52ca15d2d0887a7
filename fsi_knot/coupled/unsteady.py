"""The unsteady coupled point of the junction: Navier-Stokes in time, the membrane quasi-static.

Where the steady Navier-Stokes point fails (no steady flow that Newton, its continuation and its
fallbacks reach; issue 36), the measured flow rate is a time mean. `solve_unsteady` integrates
the coupled junction in time at the applied pressure ``dp``:

* **Fluid**: both meshed channels as time integrators (`fluid.ns_unsteady.UnsteadyChannel`: BDF2,
  its first step BDF1, on the moving mesh with the ALE terms, the chord iteration), on the
  junction's own meshes, with the ports and backflow term of the steady rung (`UnsteadyFluid`).
* **Network**: the scene's lumped network (`network.JunctionNetwork`) with the inertia of its
  tubes and straight segments (`InertialNetwork`, rigid walls): each carries ``Δp = R Q + I dQ/dt``,
  ``I = ρ ℓ/A`` (plug flow), ``dQ/dt`` by the same BDF2 difference as the channels, so the
  network stays affine in Q within a step. Measured against its resistance at 200 Hz a tube's
  inertance is 44 times larger (0.5 mm radius, 21.5 cm: Womersley number 19) and a straight
  segment's 4.5 (conforming) or 1.5 times (rectangular): the lumped path's impedance at the
  flow's frequencies is inertial, and a quasi-static network would let Q follow every change of
  the junction's resistance at once (`UnsteadyOptions.network_inertia` False: that model; the
  plug-flow inertance is the high-frequency limit of a pipe's, right for Womersley numbers
  above about 3). With compliant straight segments the network is quasi-static (their
  pressure-dependent law has no inertial form here), and the segments' volume storage is not in
  it either.
* **Membrane**: the scene's law and walls, quasi-static (`MembraneSolver.solve` at every
  coupling iteration: its inertia is neglected). With the paper's membrane (35 µm PDMS, 1.2 MPa,
  0.96 mm window) its lowest natural frequency in vacuo is 2.6 kHz (`membrane_frequency`: the
  clamped plate's, a lower bound, tension raises it), against 150-300 Hz of the flow: the
  inertial force is ``(f/f_1)² <= 1.4 %`` of the elastic one, and the membrane's mass per area
  (0.034 kg/m²) is about 1 % of the fluid's added mass over it (`ρ w²/h`, a few kg/m²), which the
  fluid model carries.
* **Each step strongly coupled**: the partitioned fixed point on the deflection at the new time
  level (`accelerators.solve_fixed_point`, IQN-ILS with the secant columns of the last
  `UnsteadyOptions.reuse` steps), predicted by quadratic extrapolation of the last three steps;
  each evaluation moves the mesh (the mesh velocity follows), takes chord/Newton iterations of
  both channels together with the network (`UnsteadyFluid.respond`: the step's residual is
  affine in the channel drop, so the network picks the drops exactly) until their residual is
  below a tenth of the coupling residual, and solves the membrane for the window load. A step
  has converged when the deflection has (`UnsteadyOptions.tol`) and both channels' step
  residuals are at their tolerance. A step that does not converge is taken
  again with half the step (`halvings`); a step that no halving gets through rewinds the
  integration to a state kept 1-2 ms before and goes on from there with shorter steps
  (`rewinds`), else the point fails.
* **Steps**: `UnsteadyOptions.dt`, doubled up to `dt_max` while the estimated local error of Q
  (`step_error`, Milne's device) stays below `time_tol`/8 and halved back above `time_tol`
  (`next_step`; docs/models/unsteady.md, "Step size").
* **When to stop** (after every step, windows of `UnsteadyOptions.window` seconds):
  *settled*: Q of the last `settle_steps` steps within `settle_tol` of the last (a steady state,
  reached by the transient: ``unsteady`` False, Q that steady state's); *steady*: the steady
  rung, tried from the transient's state when Q relaxes onto a value (`approaching`), converged;
  *relaxed*: the relaxation's predicted remaining change is at most `relax_tol` (``unsteady``
  False, Q its extrapolated limit, `relaxed_limit`); *quiet*: over the last `quiet_window` Q
  fluctuates within a band of `quiet_floor` to `mean_tol` of its mean with no drift (`quiet_band`; ``unsteady`` True, Q
  that window's mean, known to `mean_tol` whatever the flow does inside the band); *stationary*: over the
  last `quiet_window` or `window` the time mean of Q is known to `mean_tol`, its 95 % interval
  from the means of `batches` batches (`stationary_window`; ``unsteady`` True, Q that window's
  mean, the message gives the interval); at `t_max` without either the point is not converged
  (its Q is the last window's mean, the message gives its interval).

The point result (`junction.PointResult`) stores the time-mean ``Q``, its rms fluctuation
``Q_rms`` over the last window, the dominant ``frequency`` (Hz, 0 for a settled flow), the
``time_integrated`` (s) and the flag ``unsteady``; the other summaries (deflection, resistances,
gaps) are those of the last step, and ``coupling_iterations`` counts all steps'. The start
(`_initial_state`) is the junction's converged point nearest to ``dp`` (of the same sign), its
deflection and its flow, recomputed by the steady rung on that deflection; the applied pressure
then goes from that point's to ``dp`` over `UnsteadyOptions.ramp` (2 ms, smoothly) per `ramp_step`
(4 kPa) of the change, at least 2 ms. Without a
converged point: rest, and the pressure ramped up from 0.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from geometry.crossing import WINDOW

from ..core.errors import FluidSolverError, InputError, SolverError
from ..core.params import SIDES
from ..fem.compat import cell_dofs, dolfinx
from ..fluid.ns_unsteady import NSTimeOptions, UnsteadyChannel
from .accelerators import CouplingOptions, make_accelerator, solve_fixed_point
from .network import JunctionNetwork, PortPressures

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class UnsteadyOptions:
    """Options of the unsteady coupled point (SI; solver internals, module docstring)."""

    dt: float = 1e-4  # time step (s): 30-70 steps per period of the 3-7 ms the flow shows
    # the step grows (doubling, at most to dt_max, after `hold` steps at one size, once the
    # pressure ramp is over) while the estimated local error of Q per step, `step_error`, stays
    # below time_tol/8 (a doubled step has 8 times BDF2's local error), and halves back (not below
    # dt) above time_tol: a relaxation onto a steady flow is then taken in steps of dt_max (its
    # limit does not depend on the step), an oscillation in steps that resolve it. dt_max = dt:
    # fixed steps. Each change of step renews both channels' Jacobians (twice: BDF2's variable-
    # step coefficients change again at the next step), hence `hold`
    dt_max: float = 4e-4  # at least two steps per `probe_window`
    time_tol: float = 2e-5
    hold: int = 10
    t_max: float = 60e-3  # the most time integrated (s), longer by as much as a ramp exceeds `ramp`
    window: float = 15e-3  # averaging window (s)
    # stationary: over the last quiet_window or the last window after the ramp, the time mean of Q
    # is known to mean_tol (relative): the 95 % confidence half-width from the means of `batches`
    # equal batches of the window (Student's t, batches - 1 degrees of freedom) is at most mean_tol
    # of the mean (`stationary_window`; on the shorter window half of it, for a flow whose rms is
    # at most half of it: an irregular flow correlated over longer than a batch narrows the
    # interval below the truth, a periodic one widens it). The conforming 28 kPa combined point fluctuates
    # irregularly by +-0.2 %: the band test below never passes, and two full windows whose means
    # agree (the test this replaced) needed 30 ms after the ramp, 57 min there
    mean_tol: float = 2e-3
    batches: int = 4
    # quiet: over the last quiet_window after the ramp (longer than the longest period the flow
    # shows, 7 ms), Q stays within a band of mean_tol of its mean, and the means of the window's
    # halves differ by at most mean_tol/4 (no drift): the time mean is then known to mean_tol
    # whatever the flow does inside the band
    quiet_window: float = 8e-3
    # ... and the band is at least quiet_floor: a flow whose Q moves by less (the coupling's noise
    # on a relaxation: 5e-5 on the conforming 2 kPa point) is steady, and left to the settled and
    # relaxed tests, which give its steady value
    quiet_floor: float = 1e-4
    settle_tol: float = 1e-8  # settled: Q of the last settle_steps steps within this of the last
    settle_steps: int = 10
    # approach to a steady state: when Q relaxes monotonically (three consecutive `probe_window`
    # means change in one sense, by geometrically shrinking amounts) and the remaining change
    # this geometric decay predicts is at most `probe_tol` of Q, the steady rung is tried from the
    # transient's state (deflection and flow: the steady Newton's start is then inside its basin,
    # which the continuation in dp missed); a steady solution ends the point. At most one probe per
    # `probe_every` seconds, a wait that doubles after each failed probe (a failed probe costs a
    # steady attempt, one to two minutes at level 0; the conforming 30 kPa point's failed alike,
    # the lower channel's Newton stopping near a 12.6 kPa drop each time)
    probe_window: float = 1e-3
    probe_tol: float = 5e-3
    probe_every: float = 5e-3
    # relaxed: a relaxation (the probe's test) whose predicted remaining change is at most this
    # (half of mean_tol) has reached its steady value; Q is the value the geometric decay
    # extrapolates to, exact for an exponential approach (the conforming 30 kPa point relaxes with
    # a time constant growing from 4 to 7 ms, then wobbles by 2e-4: at 2e-4 it had not stopped
    # after 33 CPU min, over the 20 min budget; at 1e-3 it stopped at 18.4 ms, its extrapolated Q
    # 1.9e-3 below the long integration's plateau, the growing time constant's shortfall: within
    # mean_tol, the tolerance of a stationary point's mean)
    relax_tol: float = 1e-3
    tol: float = 1e-6  # coupling tolerance of a step (relative change of the deflection)
    max_coupling: int = 30  # coupling iterations per step
    reuse: int = 10  # IQN-ILS: the steps whose secant columns are kept
    # IQN-ILS QR filter of the step's least squares (`CouplingOptions.filter_eps`, relative to each
    # column's norm: `filter_kind` "column", QR2): columns reused from earlier steps that are nearly
    # dependent made the first update of a step overshoot. Measured on the conforming 28 kPa
    # combined point, steps 9-15 of the ramp (scripts/unsteady_point.py): 16-27 coupling
    # iterations a step without a filter (1e-10, the steady rung's), 8-12 with either filter at
    # 1e-3, Q the same to 2e-6. The filter relative to the largest column (QR1) drops the small
    # columns of a step's last iterations, which a stiff sequence needs (test_accelerators)
    filter_eps: float = 1e-3
    # IQN-ILS: a step whose residual grows past restart_growth times its first one drops
    # the columns reused from earlier steps (`CouplingOptions.restart_growth`; 0: never). Measured
    # from archive/top_rung.h5 (docs/models/unsteady.md, "Where it fails"): the conforming 28 kPa
    # point from its last step, 100 steps of 1e-4 s in 770 coupling iterations against 932, none
    # retried either way, the same stationary mean; the 32 kPa ramp (extrapolated convection) to
    # 2.6 ms in 26 steps, none retried, 346 iterations, against 31 steps, 10 retried, 692
    restart_growth: float = 2.0
    halvings: int = 2  # a failed step is retried with half the step, at most this many times
    # a step that no halving gets through rewinds the integration to the older of its last two
    # marks (its whole state, kept after the first step and then every `rewind_every` of simulated
    # time: 1-2 `rewind_every` before the failure), and from there the steps are dt/2 per rewind so
    # far until `rewind_every` past the failure, at most `rewinds` times a point (0: the point fails
    # at that step). Where this happens the flow is irregular: another path of steps through the
    # event is another sample of the same statistically stationary flow, and the record stays one
    # trajectory (the mark's series, then the new steps). Measured: docs/models/unsteady.md,
    # "Rewinding past a failed step"
    rewinds: int = 2
    rewind_every: float = 1e-3
    # a step of dt that converged only shorter: keep the shorter step (True) or go back to dt at
    # the next step (`after_retry`); off until measured on the points the default got through
    keep_short: bool = False
    network_inertia: bool = True  # the lumped network's tubes and straight segments carry inertia
    # a coupling iterate whose staged channel laws no flow through the compliant chain serves
    # (`network._solve_chain`: a straight segment leaves its table) is evaluated with the chain
    # projected onto the tables (`network._project_chain`: bounded drops and loads, never a
    # converged step) instead of failing the iterate; False: it fails, and the coupling retreats
    project_chain: bool = True
    # the applied pressure goes from the start point's to dp over this time (s), smoothly: a jump
    # moves the quasi-static membrane in one step against the fluid's inertia (added mass), and
    # the coupling of that step, without a secant history yet, took more than 30 iterations
    ramp: float = 2e-3
    # ... per ramp_step of the change (Pa), at least `ramp`: a 4 kPa change (24 -> 28 kPa on the
    # conforming combined point) took its 2 ms without a retried step; 8 kPa in 2 ms (20 -> 28 kPa)
    # and 32 kPa from rest had steps fail as the pressure neared its end (the network reversing the
    # upper channel's drop), the flow far behind the pressure
    ramp_step: float = 4e3
    # the channels' integrator: a coupling iteration takes one chord iteration of each channel,
    # and a step needs several coupling iterations anyway, so the Jacobian (a factorisation: 25
    # chord iterations' worth at level 0) is renewed only when the chord stops contracting; a
    # channel has converged at |F| <= 1e-8 |F(0)| or 1e-5 of the step's first residual (a step
    # changes the flow by 1e-4 to 1e-3 of itself: its Newton error is then far below). The
    # renewal is a Newton step solved by GMRES with the factors held (`NSTimeOptions.renewal`
    # "krylov"): measured on the conforming 32 kPa point's first 1.6 ms (level 0, two runs side
    # by side, the chord renewed at nearly every coupling iteration from 1.1 ms), the channels
    # took 326 s against 411 s with a factorisation per renewal, Q the same to 1e-6
    time: NSTimeOptions = NSTimeOptions(chord_rate=0.7, rtol=1e-8, renewal="krylov")
    # the integration's state is handed to the caller's `save` (a study keeps it in its results
    # file, `RunWriter.checkpoint_transient`) after the first step that ends this many seconds of
    # wall time after the last hand-over (0: after every step): a point of 1-2 h at level 0 then
    # loses at most this much to a kill, and resumes where it was (`integrate_unsteady`'s
    # ``resume``). One hand-over writes about 3 MB (the last window's deflections) in under 1 s
    checkpoint_every: float = 300.0
    # the wall time (s) one integration may take (0: no limit; `Numerics.unsteady_budget`, which
    # `solve_unsteady` takes it from): past it the point stops after its step, not converged, its
    # Q the time mean so far after the ramp (`_mean_so_far`), status "budget". A resumed
    # integration counts from its resume. Issue 36's budget for a level-0 point is 20 min; the
    # conforming 32 kPa point of the combined rung at level 0 needs about six times that
    wall_budget: float = 0.0
    # a coupling iterate whose window load exceeds load_limit times the point's pressure (the
    # larger of its start's and its own) fails its evaluation at once (`CoupledJunction.max_load`),
    # instead of the membrane's continuation trying to reach it (0: no limit). Measured on the
    # rectifier's -40 kPa point of the combined rung (level 0, 5 minutes from its checkpoint at
    # 6 ms): 32 membrane solves converged in 1 continuation step and 2-4 Newton iterations (0.1 s),
    # their loads at most 1.1 times |dp|; the 3 that failed had loads of 0.7-2.8e8 Pa (2000-7000
    # times |dp|) and took 19-46 s and 510-1267 Newton iterations each: 97 % of the membrane's time.
    # The accepted states of the conforming 32 kPa point peak at 7 times |dp| on the window's edge
    load_limit: float = 100.0

    def __post_init__(self):
        if self.ramp < 0:
            raise InputError(f"unsteady ramp = {self.ramp!r} s: must be >= 0")
        if not self.ramp_step > 0:
            raise InputError(f"unsteady ramp_step = {self.ramp_step!r} Pa: must be > 0")
        for name in (
            "dt",
            "t_max",
            "window",
            "mean_tol",
            "quiet_window",
            "quiet_floor",
            "settle_tol",
            "tol",
            "probe_window",
            "probe_every",
            "relax_tol",
            "rewind_every",
        ):
            if not getattr(self, name) > 0:
                raise InputError(f"unsteady {name} = {getattr(self, name)!r}: must be > 0")
        if self.t_max < self.dt:
            raise InputError(f"unsteady t_max = {self.t_max:g} s: at least dt = {self.dt:g} s")
        if not self.dt_max >= self.dt:
            raise InputError(f"unsteady dt_max = {self.dt_max!r} s: at least dt = {self.dt:g} s")
        if not 0 <= self.filter_eps < 1:
            raise InputError(f"unsteady filter_eps = {self.filter_eps!r}: must be in [0, 1)")
        if not self.time_tol > 0:
            raise InputError(f"unsteady time_tol = {self.time_tol!r}: must be > 0")
        if self.hold < 3:
            raise InputError(f"unsteady hold = {self.hold!r}: at least 3 steps")
        if not self.load_limit >= 0:
            raise InputError(f"unsteady load_limit = {self.load_limit!r}: must be >= 0")
        if not self.wall_budget >= 0:
            raise InputError(f"unsteady wall_budget = {self.wall_budget!r} s: must be >= 0")
        if not self.checkpoint_every >= 0:
            raise InputError(f"unsteady checkpoint_every = {self.checkpoint_every!r} s: must be >= 0")
        if not (isinstance(self.rewinds, int) and self.rewinds >= 0):
            raise InputError(f"unsteady rewinds = {self.rewinds!r}: an integer >= 0")
        if not 2 <= self.batches <= 20:
            raise InputError(f"unsteady batches = {self.batches!r}: must be in [2, 20]")


def membrane_frequency(membrane, width: float, density: float = 965.0) -> float:
    """Lowest natural frequency (Hz) of the flat membrane clamped on a square window of side
    ``width`` (m), in vacuo, without tension: ``f_1 = (35.99/(2π w²)) sqrt(B/(ρ_s τ))`` (the
    clamped square plate, Leissa 1969), ``B`` the bending stiffness and ``ρ_s`` the membrane's
    density (kg/m³, PDMS 965). A deflected membrane is stiffer (its tension adds), so this is a
    lower bound; the fluid's added mass is the fluid model's."""
    return 35.99 / (2 * math.pi * width**2) * math.sqrt(membrane.bending_stiffness / (density * membrane.thickness))


@dataclass
class InertialNetwork:
    """`JunctionNetwork` (rigid walls) whose tubes and straight segments carry the inertia of
    plug flow, ``Δp = R Q + I dQ/dt`` with ``I = ρ ℓ/A`` (Pa s²/m³), and ``dQ/dt = a_0 Q + h``
    at the step in progress (`set_rate`: BDF coefficients and the history term ``h = a_1 Q^n +
    a_2 Q^{n-1}``). `solve` has the signature of `JunctionNetwork.solve` (and is it when no
    rate is set, or with compliant segments, which stay quasi-static)."""

    network: JunctionNetwork
    I_tube: float  # one connector tube
    I_upper: float  # one straight length of the upper channel
    I_lower: float
    a0: float = 0.0
    h: float = 0.0

    @classmethod
    def build(cls, network: JunctionNetwork, device, fluid, margin_upper: float, margin_lower: float):
        t = device.tube
        I_tube = fluid.density * t.length / (math.pi * t.radius**2)
        I_side = {
            side: fluid.density * (device.channel(side).length - m) / device.channel(side).area
            for side, m in (("upper", margin_upper), ("lower", margin_lower))
        }
        return cls(network, I_tube, I_side["upper"], I_side["lower"])

    @property
    def inertance(self) -> float:
        """The whole lumped path's (Pa s²/m³): 4 tubes and 4 straight lengths."""
        return 4 * self.I_tube + 2 * self.I_upper + 2 * self.I_lower

    def set_rate(self, a0: float, h: float) -> None:
        self.a0, self.h = float(a0), float(h)

    def solve(self, dp, R_upper, R_lower, offset_upper=0.0, offset_lower=0.0, project=False) -> PortPressures:
        net = self.network
        if net.segments is not None or (self.a0 == 0.0 and self.h == 0.0):
            return net.solve(dp, R_upper, R_lower, offset_upper, offset_lower, project)
        It, Iu, Il = self.I_tube, self.I_upper, self.I_lower
        Q = (dp - offset_upper - offset_lower - self.inertance * self.h) / (
            net.R_lumped + self.inertance * self.a0 + R_upper + R_lower
        )
        rate = self.a0 * Q + self.h
        ui = dp - Q * (net.R_tube + net.R_straight_upper) - (It + Iu) * rate
        uo = ui - (Q * R_upper + offset_upper)
        li = uo - Q * (net.R_straight_upper + 2 * net.R_tube + net.R_straight_lower) - (Iu + 2 * It + Il) * rate
        lo = li - (Q * R_lower + offset_lower)
        return PortPressures(Q, ui, uo, li, lo)


class UnsteadyFluid:
    """Both channels of a junction's Navier-Stokes rung as time integrators: the `Fluid` protocol
    of `fluids` for one time step at a time (`begin_step`, then the junction's evaluations, then
    `end_step`).

    Built on the meshes of the junction's `fluids.NavierStokesFluid` (``steady``), which moves
    them (`set_deflection`, its column map and walls) and evaluates the deflection; the channels
    are `UnsteadyChannel` with that rung's ports and backflow term.
    """

    name = "navier-stokes-unsteady"

    def __init__(self, steady, time_options: NSTimeOptions | None = None):
        self.steady, self.scene, self.comm = steady, steady.scene, steady.comm
        self.membrane_mesh, self.load_space, self.mesh_size = steady.membrane_mesh, steady.load_space, steady.mesh_size
        fl = self.scene.fluid
        self.channels, self._p_idx, self._drop = {}, {}, {}
        for side in SIDES:
            ch, cs = steady.jm.channel(side), steady.solvers[side]
            opts = dataclasses.replace(cs.opt, factors="fresh", ptc_steps=0, march_steps=0)
            uc = self.channels[side] = UnsteadyChannel(
                ch.mesh,
                ch.facet_tags,
                ch.inlet,
                ch.outlet,
                [ch.wall, WINDOW],
                fl.viscosity,
                fl.density,
                opts,
                time_options,
                x_ref=cs.x_ref,
            )
            # the window pressure dofs and the walls' pressure are the steady channel's (its map to
            # the load space was made on the reference mesh; the walls round the window move the
            # nodes in the plane, so matching by the current coordinates fails: it did at 40 kPa)
            if not np.array_equal(cell_dofs(uc.W), cell_dofs(cs.W)):
                raise RuntimeError(f"{side} channel: the time integrator's dofs differ from the steady channel's")
            self._p_idx[side] = steady._p_idx[side]
        self.steps_taken = 0
        self.inertial = None  # InertialNetwork: set by `use_inertia`
        self._Q = [None, None]  # Q of the last two steps (the network's inertia)

    def use_inertia(self, network: JunctionNetwork, margin: float) -> None:
        """Give the lumped network the inertia of its tubes and straight segments."""
        dev = self.scene.device
        self.inertial = InertialNetwork.build(network, dev, self.scene.fluid, margin, margin)

    # ---- the state ---------------------------------------------------------------------------------
    def start(self) -> None:
        """Each channel's initial condition: the steady channel's current state (its drop and
        flow), on the current geometry; the clock at 0 and dQ/dt = 0."""
        for side, uc in self.channels.items():
            dpc, values = self.steady.solvers[side].state()
            uc.w.x.array[:] = values
            uc.start(dp=dpc)
            self._drop[side] = dpc
        Q0 = self.channels["upper"].fluxes()[1]
        self._Q = [Q0, Q0]

    def history(self) -> tuple:
        return {side: uc.history_state() for side, uc in self.channels.items()}, dict(self._drop), list(self._Q)

    def restore(self, saved) -> None:
        states, drops, Qs = saved
        for side, uc in self.channels.items():
            uc.restore_history(states[side])
        self._drop, self._Q = dict(drops), list(Qs)

    def packed(self) -> dict:
        """`history` as ``{name: array}`` (a checkpoint's part, `unpack` takes it back), with
        each channel's count of full iterations (the point's series counts them)."""
        states, drops, Qs = self.history()
        out = {"Q": np.array(Qs, float)}
        for side, (dp, w, hist, xs, dt_prev, t, steps) in states.items():
            c = f"{side}/"
            out |= {c + "dp": np.array(dp), c + "w": w, c + "t": np.array(t), c + "steps": np.array(steps)}
            out |= {c + f"w_hist{k}": h for k, h in enumerate(hist)}
            out |= {c + f"x_hist{k}": x for k, x in enumerate(xs) if x is not None}
            if dt_prev is not None:
                out[c + "dt_prev"] = np.array(dt_prev)
            out[c + "drop"] = np.array(drops[side])
            out[c + "jacobians"] = np.array(self.channels[side].jacobians)
        return out

    def unpack(self, state) -> None:
        """Put back a `packed` state (between steps; the geometry is the caller's)."""
        states, drops = {}, {}
        for side, uc in self.channels.items():
            c = f"{side}/"
            hist = tuple(np.asarray(state[c + f"w_hist{k}"]) for k in range(len(uc._w_hist)))
            xs = [np.asarray(state[c + f"x_hist{k}"]) if c + f"x_hist{k}" in state else None for k in range(2)]
            dt_prev = float(state[c + "dt_prev"]) if c + "dt_prev" in state else None
            dp, w, t, steps = (
                float(state[c + "dp"]),
                np.asarray(state[c + "w"]),
                float(state[c + "t"]),
                state[c + "steps"],
            )
            states[side] = (dp, w, hist, xs, dt_prev, t, int(steps))
            drops[side] = float(state[c + "drop"])
            uc.jacobians = int(state[c + "jacobians"])
        self.restore((states, drops, [float(q) for q in state["Q"]]))

    def begin_step(self, dt: float) -> None:
        self.forcing = 1.0  # a step's first evaluation is at the predicted deflection
        for uc in self.channels.values():
            uc.begin_step(dt)
        if self.inertial is not None:  # dQ/dt with the channels' BDF coefficients
            a0, a1, a2 = (float(c.value) for c in self.channels["upper"]._a)
            self.inertial.set_rate(a0, a1 * self._Q[0] + a2 * self._Q[1])

    def end_step(self, Q: float) -> None:
        """Accept the step, whose flow rate was ``Q`` (m^3/s)."""
        for uc in self.channels.values():
            uc.end_step()
        self._Q = [float(Q), self._Q[0]]
        self.steps_taken += 1

    # ---- the Fluid protocol ------------------------------------------------------------------------
    def set_deflection(self, zeta, wall_motion=None) -> None:
        self.steady.set_deflection(zeta, wall_motion)  # moves the shared meshes (and their walls)
        for uc in self.channels.values():
            uc.geometry_moved()

    def wall_points(self) -> dict:
        return self.steady.wall_points()

    def set_walls(self, displacement: dict) -> None:
        self.steady.set_walls(displacement)  # applied to the shared meshes by `set_deflection`

    def wall_pressure(self, net: PortPressures, side: str):
        """The channel's step pressure on its walls (gauge p_out = 0) plus the network's outlet
        pressure: the load of the compliant block (`fsi_knot.coupled.walls.WindowWalls`)."""
        wdofs, s = self.steady._wall_dofs(side)
        offset = net.upper_out if side == "upper" else net.lower_out
        p = offset + self.channels[side].w.x.array[wdofs]
        return np.concatenate(self.comm.allgather(s)), np.concatenate(self.comm.allgather(p))

    def respond(self, network: JunctionNetwork, dp: float) -> tuple[PortPressures, dict]:
        """``rounds`` chord/Newton iterations of both channels' step together with the network:
        each channel stages its iteration with its exact affine dependence on its drop, the
        network picks the drops, the channels take their iterations there (their fluxes then
        equal the network's Q). An iteration that makes a channel's residual worse is taken
        again from the state before it, with a fresh Jacobian."""
        if dp == 0:
            raise FluidSolverError("the unsteady rung needs a nonzero applied pressure")
        net = flows = None
        for _ in range(self.MAX_ROUNDS):
            for attempt in range(2):
                saved = {side: uc.state() for side, uc in self.channels.items()}
                # each channel staged at its own drop (which inertia may have turned against dp)
                drops0 = {
                    side: self._drop[side] if abs(self._drop[side]) >= 1e-3 else math.copysign(1e-3, dp)
                    for side in SIDES
                }
                laws = {side: self._stage(side, drops0[side], saved[side]) for side in SIDES}
                r_start = {side: self.channels[side].staged_residual for side in SIDES}
                R = {side: 1.0 / laws[side][1] for side in SIDES}
                c = {side: drops0[side] - laws[side][0] * R[side] for side in SIDES}
                solver = self.inertial.solve if self.inertial is not None else network.solve
                net = solver(dp, R["upper"], R["lower"], c["upper"], c["lower"], project=self.project)
                drops = {"upper": net.dp_upper, "lower": net.dp_lower}
                flows = {side: self.channels[side].commit_step(drops[side]) for side in SIDES}
                worse = [side for side in SIDES if not flows[side].residual <= max(r_start[side], 1e-300)]
                if not worse or attempt == 1:
                    break
                for side, uc in self.channels.items():
                    uc.restore(saved[side])  # commit_step renewed the Jacobian of the worse one
            if not all(math.isfinite(f.residual) for f in flows.values()):
                raise FluidSolverError("a channel's time step diverged")
            self._drop = drops
            if all(self.channels[s].step_converged(f.residual) or f.residual <= self.forcing for s, f in flows.items()):
                break
        return net, flows

    def _stage(self, side: str, drop0: float, saved) -> tuple[float, float]:
        """The channel's staged step (`UnsteadyChannel.stage_step`): ``(Q0, S)``. A staged law
        whose flow does not grow with the drop (S <= 0; the network would pick absurd drops from
        it, measured up to 4.9 MPa on the conforming 28 kPa point) may come from a chord Jacobian
        of another geometry: the channel is staged again from its state with a fresh one, and if
        S is still not positive the evaluation fails. A fresh Jacobian does not rule S <= 0 out:
        the port load is the drop times the flux functional q, so S = q·J⁻¹q, positive where the
        symmetric part of the step's Jacobian, (3/(2 dt)) M + K + sym C(u), is positive definite;
        the convective part's, sym(∇u) from the linearised (δu·∇)u, is not, and with a throat's
        shear rate near 3/(2 dt) S can pass through 0 (measured on the conforming 32 kPa point at
        3.25 ms: S ≈ −1e-15 at dt = 5e-5 s, and the same step converged at 2.5e-5 s;
        docs/models/unsteady.md, "Where it fails"). A non-positive S of at most `CLOSED` of the
        open channel's conductance is a channel closed at this iterate, staged with |S|."""
        uc = self.channels[side]
        Q0, S = uc.stage_step(drop0)
        if S > 0 and math.isfinite(S):
            return Q0, S
        log.info("unsteady %s channel: staged dQ/d(drop) = %.3g; staging again with a fresh Jacobian", side, S)
        uc.restore(saved)
        uc.renew_jacobian()
        Q0, S = uc.stage_step(drop0)
        if S > 0 and math.isfinite(S):
            return Q0, S
        # a channel closed at this iterate (the membrane at the contact gap across its width): its
        # flux hardly responds to its drop, and the sign of that vanishing response is not the
        # channel's; staged with |S|, the network's chain (projected) gives it a bounded drop
        open_ = 1.0 / self.steady._R0[side]  # the undeformed channel's Stokes conductance
        if math.isfinite(S) and abs(S) <= self.CLOSED * open_:
            log.info("unsteady %s channel: staged dQ/d(drop) = %.3g, %.2g of the open channel's: closed, staged "
                     "with |S|", side, S, abs(S) / open_)  # fmt: skip
            return Q0, max(abs(S), 1e-12 * open_)
        raise FluidSolverError(f"the {side} channel's flow does not grow with its drop (dQ/d(drop) = {S:.3g})")

    #: a staged |dQ/d(drop)| at most this fraction of the undeformed channel's conductance is a
    #: closed channel (`_stage`): at the contact gap (2 % of the depth, `Numerics.eps_gap`) across
    #: the window the conductance is about 1e-5 of the open one (measured: |S| 5e-16 against
    #: 1e-11 on the conforming 36 kPa point's retried steps)
    CLOSED = 1e-3

    def consistent(self, net: PortPressures, flows: dict, tol: float) -> bool:
        return net.exact and all(
            self.channels[side].step_converged(f.residual) and abs(f.Q_out / net.Q - 1) <= tol
            for side, f in flows.items()
        )

    def tighten(self, coupling_residual: float) -> None:
        """The next response iterates the channels until their step residual is below a tenth of
        the coupling residual (Eisenstat-Walker, as the steady rung; at most `MAX_ROUNDS` chord
        iterations): an evaluation inexact by more than the deflection's change makes the secants
        of IQN-ILS noise (measured: 13-17 coupling iterations per step with one iteration per
        evaluation)."""
        r = float(coupling_residual)
        # converged in the deflection: the channels to their step tolerance (else the point's
        # last iterations would tighten them a decade each)
        self.forcing = 0.1 * r if r >= self.coupling_tol else 0.0

    MAX_ROUNDS = 4
    # a channel's drop may turn against dp (a decelerating flow's inertia: -1.3 kPa in the upper
    # channel of the conforming 32 kPa point near its ramp's end, against 31.5 kPa applied); its
    # ports follow the flow's direction over a step, not the drop's sign (`UnsteadyChannel`)
    forcing = 1.0
    coupling_tol = 1e-6  # the deflection's tolerance (`UnsteadyOptions.tol`)
    project = True  # the compliant chain projected at iterates it cannot serve (`UnsteadyOptions.project_chain`)

    def flow_state(self):
        """None: the transient's state is the integrators' (`history`), not a steady start."""
        return None

    def set_flow_state(self, state) -> None:
        pass

    def persist(self, full: bool) -> None:
        pass

    def load(self, net: PortPressures):
        """Transmural load q = p_upper - p_lower (Pa) at the load dofs (each channel's pressure in
        the gauge p_out = 0, offset by the network's outlet pressure)."""
        q = dolfinx.fem.Function(self.load_space)
        q.x.array[:] = net.upper_out + self._window_pressure("upper") - net.lower_out - self._window_pressure("lower")
        return q

    def _window_pressure(self, side) -> np.ndarray:
        wdofs, idx = self._p_idx[side]
        vals = self.channels[side].w.x.array[wdofs] if len(wdofs) else np.zeros(0)
        return np.concatenate(self.comm.allgather(vals))[idx]

    def min_jacobian(self) -> float:
        return self.steady.min_jacobian()

    def close(self) -> None:
        for uc in self.channels.values():
            uc.destroy()

    @property
    def num_dofs(self) -> int:
        return sum(uc.num_dofs for uc in self.channels.values())


# ---- statistics of Q(t) -----------------------------------------------------------------------------
def time_mean(t: np.ndarray, y: np.ndarray, t0: float, t1: float) -> tuple[float, float]:
    """(mean, rms of y - mean) over the steps ending in (t0, t1], each step's value weighted by
    its length (the steps' end values: BDF2's time levels)."""
    t, y = np.asarray(t), np.asarray(y)
    sel = (t > t0 + 1e-15) & (t <= t1 + 1e-15)
    if not sel.any():
        return math.nan, math.nan
    h = np.diff(np.concatenate([[t0], t[sel]]))
    h[0] = h[1] if len(h) > 1 else h[0]  # the first step of the window: its own length
    m = float(np.sum(h * y[sel]) / np.sum(h))
    return m, float(math.sqrt(np.sum(h * (y[sel] - m) ** 2) / np.sum(h)))


def dominant_frequency(t: np.ndarray, y: np.ndarray, t0: float, t1: float) -> float:
    """The frequency (Hz) of the largest peak of the spectrum of y over (t0, t1] (resampled
    onto its smallest step, mean removed, Hann window); 0 if y is constant there."""
    t, y = np.asarray(t), np.asarray(y)
    sel = (t > t0 + 1e-15) & (t <= t1 + 1e-15)
    ts, ys = t[sel], y[sel]
    if ts.size < 8:
        return 0.0
    h = float(np.min(np.diff(ts)))
    grid = np.arange(ts[0], ts[-1] + 0.5 * h, h)
    yy = np.interp(grid, ts, ys)
    yy = yy - yy.mean()
    if not np.any(np.abs(yy) > 1e-14 * max(np.abs(ys).max(), 1e-300)):
        return 0.0
    spec = np.abs(np.fft.rfft(yy * np.hanning(len(yy))))
    freqs = np.fft.rfftfreq(len(yy), h)
    k = int(np.argmax(spec[1:])) + 1
    return float(freqs[k])


@dataclass(frozen=True)
class Transient:
    """The last step of an unsteady point (SI): its coupled state ``x`` (deflection dofs, then the
    walls') and each channel's ``(drop, dof values)``. A later point's integration starts from it
    (`_initial_state`): the time-mean deflection such a point leaves for the predictor has no
    steady flow of its own to recompute (the steady rung failed there), and a start from rest
    ramps the whole pressure against the fluid's added mass."""

    x: np.ndarray
    flows: dict


@dataclass
class UnsteadyRun:
    """The time series of an unsteady point (SI): one entry per step."""

    t: list = dataclasses.field(default_factory=list)
    Q: list = dataclasses.field(default_factory=list)
    zeta_center: list = dataclasses.field(default_factory=list)
    coupling_iterations: list = dataclasses.field(default_factory=list)
    jacobians: list = dataclasses.field(default_factory=list)  # both channels' full Newton iterations
    status: str = ""  # "settled", "steady", "relaxed", "quiet", "stationary", "t_max", "budget", "failed"
    start_dp: float = 0.0  # the applied pressure of the state it started from (Pa; 0: rest)


def solve_unsteady(
    junction, dp: float, steady=None, options: UnsteadyOptions | None = None, progress=None, save=None, resume=None
):
    """The unsteady coupled point of ``junction`` (a `CoupledJunction` of the Navier-Stokes rung)
    at the applied pressure ``dp`` (Pa): a `PointResult` (module docstring). ``steady``: the
    failed steady attempt's result (its message is kept); ``progress(step, t, Q)`` after every
    step; ``save``/``resume``: the integration's checkpoints (`integrate_unsteady`). ``options``
    default: `UnsteadyOptions` with the scene's ``numerics.unsteady_budget``. Never raises for a
    failed point."""
    if options is None:
        options = UnsteadyOptions(wall_budget=junction.scene.numerics.unsteady_budget)
    return integrate_unsteady(junction, dp, steady, options, progress, save=save, resume=resume)[0]


def integrate_unsteady(
    junction,
    dp: float,
    steady=None,
    options: UnsteadyOptions | None = None,
    progress=None,
    callback=None,
    save=None,
    resume=None,
):
    """`solve_unsteady` with its time series: ``(PointResult, UnsteadyRun)``; ``callback`` gets
    every coupling iteration's `IterationRecord` (as `CoupledJunction.solve`'s).

    ``save(state)``, if given, gets the integration's state after a step, every
    `UnsteadyOptions.checkpoint_every` seconds of wall time: ``{name: array}`` (SI), what
    ``resume`` takes to continue the same point (same ``dp``, options and junction) from that
    step, in this process or a later one: the channels' states, histories and clocks, the
    membrane's, the secant columns, the series, the last window's deflections and the step
    controller's state. The continued integration takes the steps the uninterrupted one takes,
    its states equal to within the solves' tolerances (the channels' Jacobians are renewed
    first: they are not kept)."""
    from .junction import PointResult  # (junction calls this module)

    opt = options or UnsteadyOptions()
    if junction.fluid.name != "navier-stokes":
        raise InputError(f"the unsteady rung needs the navier-stokes fluid, not {junction.fluid.name!r}")
    t_wall = time.perf_counter()
    out = PointResult(dp=float(dp))
    before = f" (steady attempt: {steady.message})" if steady is not None and steady.message else ""
    run = UnsteadyRun()
    recent = []  # (t, deflection) of the last window's steps: the time-mean deflection
    ufluid = UnsteadyFluid(junction.fluid, opt.time)
    ufluid.coupling_tol = opt.tol
    ufluid.project = opt.project_chain
    copt = CouplingOptions(
        method="iqn-ils",
        tol=opt.tol,
        max_iterations=opt.max_coupling,
        reuse=opt.reuse,
        filter_eps=opt.filter_eps,
        filter_kind="column",
        stall_window=0,
        retreats=1,
        restart_growth=opt.restart_growth,
    )
    accelerator = make_accelerator(copt)
    steady_fluid = junction.fluid
    dev = junction.scene.device
    scale = 1e-12 * max(dev.upper.height, dev.lower.height)
    if resume is not None:
        _check_resume(resume, dp, junction)
        # the last step's coupled state: the newest of the predictor's
        x, run.start_dp = np.asarray(resume["zetas/x"][0], float).copy(), float(resume["start_dp"])
    else:
        x, run.start_dp = _initial_state(junction, dp)
    # one contact penalty for all the coupling iterations of the point, as the steady point's
    # (`CoupledJunction._solve_point`): a resumed point comes here without a steady attempt, and
    # with no load scale the penalty followed each iterate's largest load (up to 20 times |dp| at
    # the conforming 32 kPa point's event), so that the membrane's map changed between iterations
    junction.membrane.contact_load_scale = abs(float(dp))
    ramp = opt.ramp * max(1.0, abs(dp - run.start_dp) / opt.ramp_step)
    # t_max as long beyond the ramp as beyond the shortest one
    opt = dataclasses.replace(opt, ramp=ramp, t_max=opt.t_max + ramp - opt.ramp)
    before = f", from the {run.start_dp:g} Pa point" + before if run.start_dp else ", from rest" + before
    zetas = [(0.0, x.copy())]  # (time, deflection) of the last three steps: the predictor
    fp, its_total, status, msg = None, 0, "t_max", ""
    steady_point, last_probe, wait = None, -math.inf, opt.probe_every
    center = junction._center
    try:
        junction.fluid = ufluid  # the junction's evaluation, on the time integrators
        if opt.load_limit:
            junction.max_load = opt.load_limit * max(abs(float(dp)), abs(run.start_dp))
        if opt.network_inertia:
            ufluid.use_inertia(junction.network, junction.geom.margin)
        _place(junction, x)
        ufluid.start()
        # the step, the steps taken at it, and the largest step allowed: a grown step that failed
        # to converge caps the rest of the point below its size. Measured on the conforming
        # 30 kPa point: steps of 4e-4 and 2e-4 s failed near 11 ms (iterates at which the network
        # reversed a channel's drop), 30 coupling iterations each; the lower channel is near its
        # steady limit point there (the steady probes stop at a 12.6 kPa drop), and a longer
        # step's Jacobian is nearer the steady one. A step of `dt` that fails is retried shorter,
        # and the next is `dt` again unless `keep_short` (`after_retry`): shorter steps did not
        # make the coupling easier (the fluid's added mass grows as the step shrinks; the combined
        # rung's 28 kPa point, kept at its halved steps, failed at ever shorter ones, down to
        # 6e-6 s by 1.3 ms, before the walls' and the penalty's mending)
        dt_now, since, dt_cap = opt.dt, 0, opt.dt_max
        next_log = 1e-3
        # rewinds: the marks (the last two states kept, `snapshot`), the time of the next one, the
        # rewinds taken, and the time until which the steps after a rewind are held short
        marks, next_mark, rewinds, held, held_cap = [], 0.0, 0, 0.0, dt_cap

        def put_back(state) -> tuple:
            """The objects back at the checkpoint or mark ``state``: ``(run, zetas, recent, loop)``."""
            ufluid.unpack(_part(state, "fluid/"))
            junction.membrane.restore(_unpack_membrane(_part(state, "membrane/")))
            accelerator.restore(_part(state, "accelerator/"))
            series = _unpack_run(state, run.start_dp)
            back = list(zip(np.asarray(state["zetas/t"]).tolist(), np.asarray(state["zetas/x"])))
            window = list(zip(np.asarray(state["recent/t"]).tolist(), np.asarray(state["recent/x"])))
            loop = {k: float(state["loop/" + k]) if "loop/" + k in state else _LOOP_DEFAULTS[k] for k in _LOOP}
            return series, back, window, loop

        if resume is not None:
            run, zetas, recent, loop = put_back(resume)
            dt_now, dt_cap, next_log, last_probe, wait = (loop[k] for k in _LOOP[:5])
            since, its_total, rewinds = int(loop["since"]), int(loop["its_total"]), int(loop["rewinds"])
            held, held_cap = loop["held"], loop["held_cap"]  # (the marks are not kept: one at the next step)
            log.info(
                "unsteady dp = %g Pa: resumed at t = %.4g ms (%d steps) from a checkpoint",
                dp,
                1e3 * ufluid.channels["upper"].t,
                len(run.t),
            )
        last_save = time.perf_counter()

        def snapshot() -> dict:
            state = (dt_now, dt_cap, next_log, last_probe, wait, since, its_total, rewinds, next_mark, held, held_cap)
            loop = dict(zip(_LOOP, state, strict=True))
            return {
                "dp": np.array(float(dp)),
                "start_dp": np.array(run.start_dp),
                **{"fluid/" + k: v for k, v in ufluid.packed().items()},
                **{"membrane/" + k: v for k, v in _pack_membrane(junction.membrane.state()).items()},
                **{"accelerator/" + k: v for k, v in accelerator.state().items()},
                **{"run/" + k: np.asarray(getattr(run, k), float) for k in _RUN_SERIES},
                "zetas/t": np.array([tt for tt, _ in zetas]),
                "zetas/x": np.array([z for _, z in zetas]),
                "recent/t": np.array([tt for tt, _ in recent]),
                "recent/x": np.array([z for _, z in recent]),
                **{"loop/" + k: np.array(float(v)) for k, v in loop.items()},
            }

        while ufluid.channels["upper"].t < opt.t_max - 1e-12 * opt.dt:
            h = planned = min(dt_now, opt.t_max - ufluid.channels["upper"].t)
            saved = (ufluid.history(), junction.membrane.state())
            for _ in range(opt.halvings + 1):
                ufluid.begin_step(h)
                x0 = _extrapolate(zetas, ufluid.channels["upper"].t + h)
                p_now = _ramped(run.start_dp, dp, ufluid.channels["upper"].t + h, opt.ramp)
                try:
                    fp = solve_fixed_point(
                        lambda z, p=p_now: junction._evaluate(p, z),
                        junction.bounds.project(x0),
                        accelerator,
                        copt,
                        bounds=junction.bounds,
                        x_scale=scale,
                        accept=junction._consistent,
                        callback=callback,
                    )
                except SolverError as exc:
                    fp, msg = None, str(exc)
                if fp is not None and fp.converged:
                    break
                msg = fp.message if fp is not None else msg
                ufluid.restore(saved[0])
                junction.membrane.restore(saved[1])
                accelerator = make_accelerator(copt)
                h *= 0.5
                t_now = 1e3 * ufluid.channels["upper"].t
                log.info("unsteady dp = %g Pa: step at t = %.4g ms retried with dt = %.3g s (%s)", dp, t_now, h, msg)
            else:
                if rewinds >= opt.rewinds or not marks:
                    status = "failed"
                    break
                # rewind: back to the older mark, and shorter steps from there until past the failure
                t_fail = ufluid.channels["upper"].t
                mark, marks = marks[0], marks[:1]
                rewinds += 1
                _place(junction, np.asarray(mark["zetas/x"][0], float))
                run, zetas, recent, loop = put_back(mark)
                next_log, last_probe, wait = loop["next_log"], loop["last_probe"], loop["wait"]
                next_mark = loop["next_mark"]
                accelerator = make_accelerator(copt)
                held_cap = loop["held_cap"] if loop["held"] else loop["dt_cap"]  # (a mark taken in a hold)
                held = t_fail + opt.rewind_every
                dt_now = dt_cap = opt.dt * 0.5**rewinds
                since = 0
                log.info(
                    "unsteady dp = %g Pa: no halving of the step at t = %.4g ms converged (%s); rewound to %.4g ms, "
                    "steps of %.3g s to %.4g ms (rewind %d of at most %d)",
                    dp,
                    1e3 * t_fail,
                    msg,
                    1e3 * ufluid.channels["upper"].t,
                    dt_now,
                    1e3 * held,
                    rewinds,
                    opt.rewinds,
                )
                continue
            if h < planned * (1 - 1e-9):
                dt_now, since, dt_cap = after_retry(planned, h, dt_now, since, dt_cap, opt)
                if dt_now < planned * (1 - 1e-9):
                    log.info("unsteady dp = %g Pa: step %.3g s kept after a retry of %.3g s", dp, dt_now, planned)
            net = fp.output[0]
            ufluid.end_step(net.Q)
            its_total += fp.iterations
            t = ufluid.channels["upper"].t
            zetas = [(t, fp.x.copy())] + zetas[:2]
            junction.zeta.x.array[:] = fp.x[: junction._nz]
            recent = [(tt, z) for tt, z in recent if tt > t - opt.window] + [(t, fp.x.copy())]
            run.t.append(t)
            run.Q.append(float(net.Q))
            run.zeta_center.append(float(center(junction.zeta)[0]))
            run.coupling_iterations.append(fp.iterations)
            run.jacobians.append(sum(uc.jacobians for uc in ufluid.channels.values()))
            if progress is not None:
                progress(len(run.t), t, net.Q)
            if t >= next_log - 1e-12:  # a line per millisecond integrated (the progress of a study)
                next_log = t + 1e-3
                took = time.perf_counter() - t_wall
                log.info(
                    "unsteady dp = %g Pa: t = %.4g ms, Q %.6g m^3/s (%d steps, %.0f s)",
                    dp,
                    1e3 * t,
                    net.Q,
                    len(run.t),
                    took,
                )
            dt_new, since = next_step(run.t, run.Q, h, since, opt.ramp, opt, dt_cap)
            if dt_new != dt_now and h == dt_now:
                log.info("unsteady dp = %g Pa: step %.3g -> %.3g s at t = %.4g ms", dp, dt_now, dt_new, 1e3 * t)
                dt_now = dt_new
                # the secants of steps of another size describe another map (the fluid's added
                # mass goes with 1/dt)
                accelerator = make_accelerator(copt)
            if held and t >= held - 1e-9 * opt.dt:  # past the failure a rewind went back from
                held, dt_cap = 0.0, held_cap
                if dt_now < opt.dt:
                    log.info("unsteady dp = %g Pa: step %.3g -> %.3g s at t = %.4g ms after a rewind", dp, dt_now,
                             opt.dt, 1e3 * t)  # fmt: skip
                    dt_now, since = opt.dt, 0
                    accelerator = make_accelerator(copt)
            if rewinds < opt.rewinds and t >= next_mark - 1e-9 * opt.dt:
                next_mark = t + opt.rewind_every
                marks = (marks + [{k: np.array(v, copy=True) for k, v in snapshot().items()}])[-2:]
            status = _stop(run, opt)
            if status:
                break
            if opt.wall_budget and time.perf_counter() - t_wall >= opt.wall_budget:
                status = "budget"
                break
            if t >= last_probe + wait and approaching(run.t, run.Q, t - opt.ramp, opt):
                last_probe = t
                steady_point = _probe_steady(junction, ufluid, steady_fluid, dp, fp.x, callback)
                if steady_point is not None:
                    status = "steady"
                    break
                _place(junction, fp.x)  # back on the step's geometry (the probe moved the meshes)
                wait *= 2.0
            if save is not None and time.perf_counter() - last_save >= opt.checkpoint_every:
                save(snapshot())
                last_save = time.perf_counter()
        else:
            status = "t_max"
        status = status or "t_max"
    finally:
        junction.fluid = steady_fluid
        junction.max_load = None
        # the flow of the last step, on its geometry: where the next point's integration starts
        snapshot = None
        if fp is not None and junction.carries_flow and status in ("quiet", "stationary", "settled", "relaxed"):
            flows = {side: (ufluid._drop[side], uc.w.x.array.copy()) for side, uc in ufluid.channels.items()}
            snapshot = Transient(fp.x.copy(), flows)
        ufluid.close()
    run.status = status
    t_end = run.t[-1] if run.t else 0.0
    out.time_integrated = t_end
    out.coupling_iterations = its_total
    if fp is not None and fp.output is not None and status not in ("failed", "steady"):
        junction._fill(out, fp)
        out.history = fp.history
    if status == "steady":
        its = out.coupling_iterations
        out = steady_point
        out.time_integrated, out.coupling_iterations = t_end, its + steady_point.coupling_iterations
        out.unsteady = False
        out.message = (
            f"steady: the transient approached a steady state in {1e3 * t_end:.3g} ms and the steady rung "
            f"converged from its state ({steady_point.coupling_iterations} coupling iterations){before}"
        )
    elif status == "budget":
        so_far = _mean_so_far(run, opt)
        if so_far is not None:
            t0, out.Q, out.Q_rms = so_far
            out.frequency = dominant_frequency(run.t, run.Q, t0, t_end)
        out.unsteady, out.converged = True, False
        out.message = (
            f"not converged: the wall-time budget of {opt.wall_budget:g} s (numerics.unsteady_budget) was spent "
            f"after {1e3 * t_end:.3g} ms of unsteady integration ({len(run.t)} steps){before}"
        ) + _partial_mean(run, opt, lead="")
    elif status == "failed":
        out.message = f"failed: unsteady step at t = {1e3 * t_end:.3g} ms did not converge ({msg}){before}"
        out.message += _partial_mean(run, opt)
        out.converged = False
        junction._reset_membrane()
    elif status == "settled":
        out.Q, out.Q_rms, out.frequency = run.Q[-1], 0.0, 0.0
        out.unsteady, out.converged = False, True
        out.message = f"settled on a steady state after {1e3 * t_end:.3g} ms of unsteady integration{before}"
    elif status == "relaxed":
        limit = relaxed_limit(run.t, run.Q, opt)
        out.Q, out.Q_rms, out.frequency = limit, 0.0, 0.0
        out.unsteady, out.converged = False, True
        out.message = (
            f"relaxed onto a steady flow after {1e3 * t_end:.3g} ms of unsteady integration: Q extrapolated "
            f"{abs(limit / run.Q[-1] - 1):.1e} beyond the last step's (the steady rung did not converge there){before}"
        )
    elif status == "quiet":
        w = span = opt.quiet_window
        out.Q, out.Q_rms = time_mean(run.t, run.Q, t_end - w, t_end)
        out.frequency = dominant_frequency(run.t, run.Q, t_end - w, t_end)
        out.unsteady, out.converged = True, True
        band = quiet_band(run.t, run.Q, t_end - opt.ramp, opt)
        out.message = (
            f"unsteady, quiet: Q within a band of {band:.1e} of its time mean over the last {1e3 * w:.3g} ms "
            f"(at most mean_tol = {opt.mean_tol:g}, no drift), rms {out.Q_rms / abs(out.Q):.2e} of it, "
            f"dominant frequency {out.frequency:.4g} Hz (resolution {1 / w:.3g} Hz), "
            f"after {1e3 * t_end:.3g} ms{before}"
        )
    else:
        w = stationary_window(run.t, run.Q, t_end - opt.ramp, opt) if status == "stationary" else None
        w = span = opt.window if w is None else w
        m, half = mean_interval(run.t, run.Q, t_end - w, t_end, opt.batches)
        out.Q, out.Q_rms = time_mean(run.t, run.Q, t_end - w, t_end)
        out.frequency = dominant_frequency(run.t, run.Q, t_end - w, t_end)
        out.unsteady = True
        out.converged = status == "stationary"
        what = "stationary" if out.converged else f"not stationary by t_max = {1e3 * opt.t_max:.3g} ms"
        rel = half / abs(m) if math.isfinite(half) and m else math.inf
        out.message = (
            f"unsteady, {what}: time-mean Q over the last {1e3 * w:.3g} ms known to {rel:.1e} (95 % interval "
            f"from {opt.batches} batch means; mean_tol {opt.mean_tol:g}), rms {out.Q_rms / abs(out.Q):.2e} of it, "
            f"dominant frequency {out.frequency:.4g} Hz, after {1e3 * t_end:.3g} ms{before}"
        )
    if rewinds:
        out.message += f"; {rewinds} rewind(s) past a step no halving got through (UnsteadyOptions.rewinds)"
    if status == "steady":
        pass  # the steady solve recorded its point for the predictor
    elif out.converged:  # the predictor of later points: the averaging window's mean deflection
        mean_zeta = np.mean([z for tt, z in recent if tt > t_end - span], axis=0) if out.unsteady else zetas[0][1]
        junction._converged.append((float(dp), np.asarray(mean_zeta).copy()))
        junction._converged = junction._converged[-4:]
        # the last step, settled and relaxed points' too: the steady rung did not converge there
        junction._record_flow(dp, snapshot, out.unsteady)
    out.wall_time = time.perf_counter() - t_wall
    log.info("dp = %g Pa: %s (%d steps, %.0f s)", dp, out.message, len(run.t), out.wall_time)
    return out, run


def _mean_so_far(run: UnsteadyRun, opt: UnsteadyOptions) -> tuple[float, float, float] | None:
    """``(t0, mean, rms)`` of Q over the last `window` after the ramp, or as much of it as there
    is (from ``t0``, s), None before the ramp's end: what an integration stopped short of the
    stopping rule had (a failed step, the wall-time budget)."""
    if len(run.t) < 2 or run.t[-1] <= opt.ramp:
        return None
    t_end = run.t[-1]
    t0 = t_end - min(opt.window, t_end - opt.ramp)
    m, rms = time_mean(run.t, run.Q, t0, t_end)
    return t0, m, rms


def _partial_mean(run: UnsteadyRun, opt: UnsteadyOptions, lead: str = "before it, ") -> str:
    """What a point stopped short of the stopping rule had integrated, for its message: the time
    mean and rms of Q of `_mean_so_far`, '' before the ramp's end."""
    so_far = _mean_so_far(run, opt)
    if so_far is None:
        return ""
    t0, m, rms = so_far
    t_end = run.t[-1]
    return (
        f"; {lead}from {1e3 * t0:.3g} to {1e3 * t_end:.3g} ms, Q averaged {m:.6g} m^3/s "
        f"(rms {rms / abs(m):.1e} of it; not stationary by the stopping rule)"
    )


#: the step controller's and the probe's state in a checkpoint (`integrate_unsteady`'s ``save``)
_LOOP = (
    "dt_now",
    "dt_cap",
    "next_log",
    "last_probe",
    "wait",
    "since",
    "its_total",
    "rewinds",
    "next_mark",
    "held",
    "held_cap",
)
#: the loop's state in a checkpoint written before it had these (`integrate_unsteady`'s resume)
_LOOP_DEFAULTS = {"rewinds": 0.0, "next_mark": 0.0, "held": 0.0, "held_cap": 0.0}
#: the series of `UnsteadyRun` in a checkpoint
_RUN_SERIES = ("t", "Q", "zeta_center", "coupling_iterations", "jacobians")


def _part(state, prefix: str) -> dict:
    """The entries of a checkpoint ``state`` under ``prefix``, the prefix taken off."""
    return {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}


def _pack_membrane(saved) -> dict:
    """A `MembraneSolver.state` as ``{name: array}``."""
    w, q, n, k, motion = saved
    return {"w": w, "q": q, "nodal": n, "k": np.array(float(k)), **{f"motion/{s}": m for s, m in motion.items()}}


def _unpack_membrane(state) -> tuple:
    motion = {k: np.asarray(v) for k, v in _part(state, "motion/").items()}
    return np.asarray(state["w"]), np.asarray(state["q"]), np.asarray(state["nodal"]), float(state["k"]), motion


def _unpack_run(state, start_dp: float) -> UnsteadyRun:
    run = UnsteadyRun(start_dp=start_dp)
    for k in _RUN_SERIES:
        values = np.asarray(state["run/" + k]).tolist()
        setattr(run, k, [int(v) for v in values] if k in ("coupling_iterations", "jacobians") else values)
    return run


def _check_resume(state, dp: float, junction) -> None:
    """A checkpoint is resumed at its own pressure, on a junction of its own size."""
    if float(state["dp"]) != float(dp):
        raise InputError(f"unsteady resume: the checkpoint is of dp = {float(state['dp']):g} Pa, not {dp:g} Pa")
    n, x = len(junction.bounds.upper), np.asarray(state["zetas/x"])
    if x.ndim != 2 or x.shape[1] != n:
        raise InputError(f"unsteady resume: the checkpoint's state has {x.shape[-1]} values, not {n}")


def approaching(t, Q, t_since: float, opt: UnsteadyOptions, tol: float | None = None) -> bool:
    """Whether Q(t) relaxes onto a steady value near enough for the steady rung to be tried
    (`UnsteadyOptions.probe_window`, `probe_tol`). Over the last four windows of `probe_window`
    (4 ms: more than half the longest period the flow shows, 7 ms), Q moves step by step in one
    sense (an oscillation larger than the drift changes sense within half a period), the windows'
    means change by shrinking amounts, and the remaining change their geometric decay predicts
    (``d3 r/(1 - r)``, ``r = d3/d2``) is at most `probe_tol` of Q. ``t_since``: the time since the
    applied pressure stopped changing (s); the windows must lie after it."""
    w, n = opt.probe_window, 4
    if len(t) < 2 * n or t_since < n * w:
        return False
    t, Q = np.asarray(t), np.asarray(Q)
    t_end = t[-1]
    steps = np.diff(Q[t > t_end - n * w - 1e-15])
    if not (np.all(steps >= 0) or np.all(steps <= 0)):
        return False
    m = np.array([time_mean(t, Q, t_end - (n - k) * w, t_end - (n - 1 - k) * w)[0] for k in range(n)])
    if not np.all(np.isfinite(m)):
        return False
    d = np.diff(m)
    if np.all(d == 0):
        return True
    if not (np.all(d > 0) or np.all(d < 0)) or not np.all(np.abs(d[1:]) < np.abs(d[:-1])):
        return False
    r = d[-1] / d[-2]
    return abs(d[-1] * r / (1 - r)) <= (opt.probe_tol if tol is None else tol) * abs(m[-1])


def relaxed_limit(t, Q, opt: UnsteadyOptions) -> float:
    """The value a relaxation (`approaching`) tends to: the last window's mean plus the remaining
    change the geometric decay of the last four windows' means predicts, ``d3 r/(1 - r)``."""
    w, n = opt.probe_window, 4
    t, Q = np.asarray(t), np.asarray(Q)
    t_end = t[-1]
    m = np.array([time_mean(t, Q, t_end - (n - k) * w, t_end - (n - 1 - k) * w)[0] for k in range(n)])
    d = np.diff(m)
    if np.all(d == 0):
        return float(m[-1])
    r = d[-1] / d[-2]
    return float(m[-1] + d[-1] * r / (1 - r))


def _probe_steady(junction, ufluid, steady_fluid, dp: float, x: np.ndarray, callback):
    """The steady rung's attempt (`CoupledJunction._solve_point`, failing fast) at ``dp`` from the
    transient's current state: its deflection (and walls) ``x`` as the predictor, each channel's
    flow as the steady Newton's start. The converged `PointResult`, or None (the junction's
    predictor points, fluid and membrane are then as before the probe)."""
    kept, kept_flows = list(junction._converged), dict(junction._flows)
    saved = (ufluid.history(), junction.membrane.state())
    junction.fluid = steady_fluid
    try:
        for side in SIDES:
            steady_fluid.solvers[side].restore((ufluid._drop[side], ufluid.channels[side].w.x.array.copy()))
        junction._converged = [(float(dp), np.asarray(x, dtype=float).copy())]
        junction.accelerator = make_accelerator(junction.options)
        log.info("unsteady dp = %g Pa: Q approaches a steady value; trying the steady rung from the transient", dp)
        r = junction._solve_point(dp, callback, full=False)
    except SolverError as exc:
        r = None
        log.info("unsteady dp = %g Pa: the steady attempt failed (%s)", dp, exc)
    finally:
        junction.fluid = ufluid
    if r is not None and r.converged:
        junction._converged = (kept + junction._converged[-1:])[-4:]
        # the probe's point pruned the other points' flows (its own list held it alone)
        alive = {d for d, _ in junction._converged}
        junction._flows = {d: f for d, f in {**kept_flows, **junction._flows}.items() if d in alive}
        return r
    if r is not None:
        log.info("unsteady dp = %g Pa: the steady attempt failed (%s); integrating on", dp, r.message)
    junction._converged, junction._flows = kept, kept_flows
    ufluid.restore(saved[0])
    junction.membrane.restore(saved[1])
    return None


def step_error(t, Q) -> float:
    """Estimated local error of the last step's Q, relative to it: Milne's device for BDF2 with
    the quadratic predictor through the three steps before it, ``(2/11) |Q - Q_pred| / |Q|``
    (BDF2's error constant 2/9 against the extrapolation's 1, for equal steps; a fair estimate
    for steps that change by at most a factor 2). NaN with fewer than four steps."""
    if len(t) < 4:
        return math.nan
    hist = [(t[-2 - k], np.array([Q[-2 - k]])) for k in range(3)]
    pred = float(_extrapolate(hist, t[-1])[0])
    return 2.0 / 11.0 * abs(Q[-1] - pred) / max(abs(Q[-1]), 1e-300)


def after_retry(
    planned: float, h: float, dt_now: float, since: int, dt_cap: float, opt: UnsteadyOptions
) -> tuple[float, int, float]:
    """The step after one that converged only at ``h`` (s) of the ``planned`` size: ``(step, steps
    taken at it, largest step)``, from the current ``(dt_now, since, dt_cap)``. A grown step
    (above `dt`) that failed: back to the size that succeeded, not below ``dt``, and no growth
    to the failed size again. A step of ``dt`` that converged only shorter: the shorter step,
    kept (`next_step` grows it again when the error allows), with `UnsteadyOptions.keep_short`,
    instead of failing at ``dt`` at every step; else ``dt`` again, its count of steps going on.
    Measured on the conforming 32 kPa point (top rung, level 0): from 3.15 ms each step of 1e-4
    s failed at 1e-4 and 5e-5 s (a channel step whose flux no longer grows with its drop where
    the throat's shear rate reaches about 1/dt, `UnsteadyFluid._stage`) and converged at 2.5e-5
    or 1.25e-5 s, until at 3.32 ms no halving converged; with the shorter step kept the same
    point ran past 3.9 ms (docs/models/unsteady.md, "Where it fails"). Off by default: the 28
    kPa point, kept at its halved steps before the walls' and the penalty's mending, failed at
    ever shorter ones (the fluid's added mass grows as the step shrinks)."""
    if planned > opt.dt * (1 + 1e-9):
        return max(h, opt.dt), 0, max(min(dt_cap, 0.5 * planned), opt.dt)
    return (h, 0, dt_cap) if opt.keep_short else (dt_now, since, dt_cap)


def next_step(
    t, Q, h: float, since: int, t_steady: float, opt: UnsteadyOptions, h_max: float | None = None
) -> tuple[float, int]:
    """The next step size and the steps taken at it: ``(h', since')`` after a step of ``h`` (s)
    taken ``since`` steps after the last change, on the series ``t, Q`` (`UnsteadyOptions.dt_max`,
    `time_tol`, `hold`): halved when the last step's error estimate exceeds ``time_tol``, doubled
    when that of each of the last ``hold`` steps is below an eighth of it. ``t_steady``: the time
    the pressure stops changing (the ramp's end), before which the step stays. ``h_max``: the
    largest step (default ``dt_max``)."""
    err = step_error(t, Q)
    if not math.isfinite(err) or t[-1] < t_steady:
        return h, since + 1
    if err > opt.time_tol and h > opt.dt * (1 + 1e-9):
        return max(0.5 * h, opt.dt), 0
    if since + 1 >= opt.hold and 2.0 * h <= (opt.dt_max if h_max is None else h_max) * (1 + 1e-9):
        # over the last `hold` steps (an oscillation's estimate passes through 0 twice a period)
        worst = max(step_error(t[: len(t) - k], Q[: len(Q) - k]) for k in range(min(opt.hold, len(t) - 3)))
        if 8.0 * worst <= opt.time_tol:
            return 2.0 * h, 0
    return h, since + 1


def _extrapolate(history, t: float) -> np.ndarray:
    """The deflection at ``t`` extrapolated from ``history`` = [(t_k, zeta_k), ...] (newest
    first): the Lagrange polynomial through the last three (two, one) steps."""
    ts = [h[0] for h in history]
    out = np.zeros_like(history[0][1])
    for i, (ti, zi) in enumerate(history):
        w = 1.0
        for j, tj in enumerate(ts):
            if j != i:
                w *= (t - tj) / (ti - tj)
        out += w * zi
    return out


def _ramped(p0: float, p1: float, t: float, ramp: float) -> float:
    """The applied pressure at time ``t``: from ``p0`` to ``p1`` over ``ramp`` seconds, with zero
    slope at both ends (``3 s² - 2 s³``); ``p1`` from ``ramp`` on."""
    if ramp <= 0 or t >= ramp:
        return float(p1)
    s = t / ramp
    return float(p0 + (p1 - p0) * s * s * (3 - 2 * s))


def _initial_state(junction, dp: float) -> tuple[np.ndarray, float]:
    """The start of the integration: ``(deflection, its applied pressure)``. The converged point
    of the same sign nearest to ``dp`` (`CoupledJunction.seed`/its converged points), whose flow
    the steady rung recomputes on its deflection (from that point's stored flow where the junction
    kept it, `CoupledJunction.flow_seed`, with the secants of that flow; else from rest, not from
    whatever a failed attempt left, and the recomputed flow is then kept); from an unsteady point, its
    last step (`Transient`) as it was, and an unsteady point without it is passed over. The
    channels' states then are that point's: the pressure is switched from its value to ``dp`` at
    t = 0. Without one, rest (the pressure switched on at t = 0)."""
    fluid = junction.fluid
    # an unsteady point's time-mean deflection has no steady flow (the recompute fails after
    # minutes, then the start is rest: measured on the conforming 32 kPa point resumed after the
    # 28 kPa one): only its last step starts an integration
    pts = [
        (d, z)
        for d, z in junction._converged
        if d != 0
        and np.sign(d) == np.sign(dp)
        and (d not in junction._unsteady or isinstance(junction._flows.get(d), Transient))
    ]
    if pts:
        d0, z0 = min(pts, key=lambda p: abs(abs(p[0]) - abs(dp)))
        state = junction._flows.get(d0)
        if isinstance(state, Transient):  # an unsteady point's last step: its flow as it was
            _place(junction, state.x)
            fluid.set_flow_state(state.flows)
            log.info("unsteady dp = %g Pa: starts from the last step of the unsteady %g Pa point", dp, d0)
            return np.asarray(state.x, dtype=float).copy(), float(d0)
        _place(junction, z0)
        if state is not None:  # that point's flow: the steady Newton converges from it at once
            fluid.set_flow_state(state)
            log.info("unsteady dp = %g Pa: the %g Pa point's flow restored", dp, d0)
        else:  # from rest, not from the flow a failed steady attempt left (another geometry)
            fluid.reset()
        fluid.persist(True)
        tol = junction.options.tol
        try:
            for _ in range(40):
                fluid.tighten(tol)
                net, flows = fluid.respond(junction.network, d0)
                if fluid.consistent(net, flows, tol):
                    log.info("unsteady dp = %g Pa: starts from the converged %g Pa point (Q %.6g m^3/s)", dp, d0, net.Q)
                    if state is None and junction.carries_flow:  # the next start from it restores it
                        junction._flows[d0] = fluid.flow_state()
                    return np.asarray(z0, dtype=float).copy(), float(d0)
        except SolverError as exc:
            log.warning("unsteady dp = %g Pa: the flow of the %g Pa point failed again (%s)", dp, d0, exc)
        log.warning("unsteady dp = %g Pa: the flow of the %g Pa point did not settle again; starting from rest", dp, d0)
    fluid.reset()
    x = np.zeros(len(junction.bounds.upper))
    _place(junction, x)
    return x, 0.0


def _place(junction, x: np.ndarray) -> None:
    """Put the junction's geometry at the coupled state ``x`` (its deflection dofs, then the walls'
    profiles when the block round the window is compliant), as its evaluation does."""
    motion = None
    if junction.walls is not None:
        junction._move_bounds(junction.walls.apply(x[junction._nz :]))
        motion = junction.membrane.wall_motion
    junction.zeta.x.array[:] = x[: junction._nz]
    junction.fluid.set_deflection(junction.zeta, motion)


def quiet_band(t, Q, t_since: float, opt: UnsteadyOptions) -> float | None:
    """The band of Q over the last `UnsteadyOptions.quiet_window`, ``(max - min) / |mean|``, when
    that window lies after the pressure stopped changing (``t_since``: the time since, s), holds at
    least ten steps, fluctuates (Q does not move in one sense throughout: a relaxation is left to
    the settled and relaxed tests, which give its steady value) and shows no drift (its halves'
    means differ by at most ``mean_tol / 4`` of the mean); None otherwise."""
    w = opt.quiet_window
    if len(t) == 0 or t_since < w:
        return None
    t, Q = np.asarray(t), np.asarray(Q)
    t_end = t[-1]
    inside = Q[t > t_end - w + 1e-15]
    if inside.size < 10:
        return None
    if turns(inside) < 3:
        return None  # a relaxation (with an overshoot or two) is not a fluctuation: settled and relaxed take it
    m, _ = time_mean(t, Q, t_end - w, t_end)
    a, _ = time_mean(t, Q, t_end - w, t_end - w / 2)
    b, _ = time_mean(t, Q, t_end - w / 2, t_end)
    if not (math.isfinite(m) and math.isfinite(a) and math.isfinite(b)) or m == 0:
        return None
    if abs(b - a) > 0.25 * opt.mean_tol * abs(m):
        return None
    return float((inside.max() - inside.min()) / abs(m))


def turns(y) -> int:
    """How often the series ``y`` changes its sense (sign changes of its steps, flat steps
    skipped): 0 for a monotone relaxation, 1-2 for one that overshoots, many for a fluctuation."""
    d = np.sign(np.diff(np.asarray(y, dtype=float)))
    d = d[d != 0]
    return int(np.count_nonzero(d[1:] != d[:-1]))


def _stop(run: UnsteadyRun, opt: UnsteadyOptions) -> str:
    """ "settled", "relaxed", "quiet", "stationary" or "" (go on) after the last step (module
    docstring)."""
    Q, t = run.Q, run.t
    n = opt.settle_steps
    if len(Q) >= n and max(abs(q - Q[-1]) for q in Q[-n:]) <= opt.settle_tol * abs(Q[-1]):
        return "settled"
    t_end = t[-1]
    if approaching(t, Q, t_end - opt.ramp, opt, tol=opt.relax_tol):
        return "relaxed"
    band = quiet_band(t, Q, t_end - opt.ramp, opt)
    if band is not None and opt.quiet_floor <= band <= opt.mean_tol:
        return "quiet"
    if stationary_window(t, Q, t_end - opt.ramp, opt) is not None:
        return "stationary"
    return ""


def mean_interval(t, Q, t0: float, t1: float, batches: int) -> tuple[float, float]:
    """The time mean of Q over (t0, t1] and the half-width of its 95 % confidence interval by
    batch means: the window cut into ``batches`` equal batches, ``t_{0.975, b-1} s/sqrt(b)`` with
    ``s`` the standard deviation of the batch means (Student's t; the batches taken as
    independent: a periodic flow whose period is longer than a batch widens the interval by its
    amplitude, an irregular one correlated over longer than a batch narrows it below the truth).
    NaN where a batch holds no step."""
    from scipy.stats import t as student

    means = batch_means(t, Q, t0, t1, batches)
    m = time_mean(t, Q, t0, t1)[0]
    if not np.all(np.isfinite(means)) or not math.isfinite(m):
        return math.nan, math.nan
    s = float(np.std(means, ddof=1))
    return m, float(student.ppf(0.975, batches - 1) * s / math.sqrt(batches))


def batch_means(t, Q, t0: float, t1: float, batches: int) -> np.ndarray:
    """The time means of Q over ``batches`` equal batches of (t0, t1] (`time_mean`)."""
    edges = np.linspace(t0, t1, batches + 1)
    return np.array([time_mean(t, Q, a, b)[0] for a, b in zip(edges[:-1], edges[1:])])


def stationary_window(t, Q, t_since: float, opt: UnsteadyOptions) -> float | None:
    """The averaging window (s) over which the time mean of Q is known to `UnsteadyOptions.mean_tol`:
    the shorter of `quiet_window` and `window` that lies after the pressure stopped changing
    (``t_since``: the time since, s) with a batch to spare, holds at least ``5 batches`` steps and
    whose mean's 95 % half-width (`mean_interval`) is at most ``mean_tol`` of it at every step of
    its last batch; the shorter window only for a flow whose rms there is at most half of
    ``mean_tol``, its half-width at most half of it. None if neither."""
    if len(t) == 0:
        return None
    t, Q = np.asarray(t), np.asarray(Q)
    t_end = t[-1]
    for w in sorted({opt.quiet_window, opt.window}):
        b = w / opt.batches
        inside = Q[t > t_end - w + 1e-15]
        if t_since < w + b or inside.size < 5 * opt.batches:
            continue
        # a flow that fluctuates: one that changes its sense fewer than three times (a relaxation,
        # with an overshoot or two), or moves by less than quiet_floor, is left to the settled
        # and relaxed tests, which give its steady value (with them off, a relaxing 2 kPa point
        # stopped here as "unsteady")
        m0 = abs(float(np.mean(inside)))
        if turns(inside) < 3 or inside.max() - inside.min() < opt.quiet_floor * m0:
            continue
        # the shorter window (about one of the flow's longest periods) only for a flow whose rms
        # is at most half of mean_tol, its interval at most half of it: batches of 2 ms are
        # shorter than the correlation of an irregular flow, which narrows their interval below
        # the truth (red noise of 3-4 ms and an rms of 2e-3 stopped up to 2 mean_tol off on it)
        short = w < opt.window
        tol = 0.5 * opt.mean_tol if short else opt.mean_tol
        if short:
            m, rms = time_mean(t, Q, t_end - w, t_end)
            if not (math.isfinite(rms) and rms <= 0.5 * opt.mean_tol * abs(m)):
                continue
        # at every step of the last batch (a test passed at one step only may be the phase of an
        # oscillation at which the batch means happen to agree)
        ends = np.flatnonzero(t > t_end - b + 1e-15)
        half_now = None  # the last step's half-width
        for k in ends[::-1]:
            m, half = mean_interval(t[: k + 1], Q[: k + 1], t[k] - w, t[k], opt.batches)
            half_now = half if half_now is None else half_now
            if not (math.isfinite(half) and m != 0 and half <= tol * abs(m)):
                break
        else:
            # no drift now: batch means that move in one sense by more than the half-width are a
            # relaxation's lag, not a fluctuation's scatter (tested at this step only: at every
            # one, some phase of an oscillation whose period is near a batch would stop it for good)
            half = half_now
            d = np.diff(batch_means(t, Q, t_end - w, t_end, opt.batches))
            if not ((np.all(d > 0) or np.all(d < 0)) and abs(float(np.sum(d))) > half):
                return float(w)
    return None
