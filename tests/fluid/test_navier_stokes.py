"""Steady Navier-Stokes (fsi_knot/fluid/navier_stokes.py, forms.navier_stokes_residual): benchmark,
exact flows, discrete identities, and the low-Reynolds-number limit.

* DFG benchmark 2D-1 (Schäfer & Turek 1996, "Benchmark computations of laminar flow around a
  cylinder", Notes Numer. Fluid Mech. 52, 547-566), Re = 20: reference values of the FEATFLOW page
  "DFG flow around cylinder, laminar case (Re=20)" (featflow.de/en/benchmarks/cfdbenchmarking/flow/
  dfg_benchmark1_re20.html, after Nabh 1998 and John & Matthies 2001): c_D = 5.57953523384,
  c_L = 0.010618948146, Δp = p(0.15, 0.2) - p(0.25, 0.2) = 0.11752016697 (Schäfer & Turek's
  own bounds: 5.57-5.59, 0.0104-0.0110, 0.1172-0.1176). Velocity inlet (Dirichlet), do-nothing
  outlet: the forms and `NewtonSystem` directly. Forces by the volume integral (Babuška-Miller):
  ``F_i = -F((u, p); (ψ e_i, 0))`` with ψ the P2 function that is 1 on the cylinder's dofs and 0 at
  every other dof (the discrete reaction force); ``c = 2 F / (rho U_mean² D)``.
* Exact developed flow: a 2D channel (the parabola is P2, so NS = Stokes = exact to round-off at
  any Re) and a 3D box duct (exact flux `rectangular_flux_factor`; NS = Stokes to well below the
  discretisation error with the developed inlet; the do-nothing inlet amplifies that error).
* Discrete identities on a deformed channel: ``Q_in = Q_out`` (continuity tested with q = 1) and
  ``Δp Q_in = ∫ eta ∇u:∇u + ∫ rho (∇u u)·u`` (the equations tested with (u, -p)) are discrete
  identities; ``Δp Q_in = ∫ eta ∇u:∇u + kinetic-energy flux`` is one only for the skew-symmetric
  convective form, for the plain form it holds to the discretisation error
  ``(rho/2) ∫ div(u_h) |u_h|²``.
* Re -> 0: ``Q_NS/Q_S - 1`` scales as Re² for a channel symmetric under flow reversal (mirrored
  mesh) and, by the reciprocal theorem (module docstring of navier_stokes.py), also for an
  asymmetric bump between equal port sections; as Re¹ for a contraction, with the coefficient
  ``-∫ rho (∇u_S u_S)·u_S / (Δp Q_S)``.
"""

import dataclasses
import math

import numpy as np
import pytest

pytestmark = pytest.mark.fem

from fsi_knot.fem.compat import MPI, NewtonSystem, dolfinx, mesh_from_arrays, mixed_space, ufl
from fsi_knot.fem.transfer import PointEvaluator
from fsi_knot.fluid import forms
from fsi_knot.fluid.duct import rectangular_flux_factor
from fsi_knot.fluid.navier_stokes import ChannelNavierStokes, NSOptions
from geometry import benchmarks as gb

COMM = MPI.COMM_WORLD


def dolfinx_mesh(tm):
    """dolfinx mesh and facet tags of a `TaggedMesh` (the arrays on rank 0)."""
    if COMM.rank == 0:
        arrays = tm.points, tm.cells, tm.cell_values, tm.facets, tm.facet_values
    else:
        arrays = (
            np.zeros((0, tm.points.shape[1])),
            np.zeros((0, tm.cells.shape[1]), np.int64),
            np.zeros(0, np.int32),
            np.zeros((0, tm.facets.shape[1]), np.int64),
            np.zeros(0, np.int32),
        )
    mesh, _, ft = mesh_from_arrays(COMM, *arrays)
    return mesh, ft


def channel(tm, **options) -> ChannelNavierStokes:
    mesh, ft = dolfinx_mesh(tm)
    return ChannelNavierStokes(mesh, ft, gb.INLET, gb.OUTLET, [gb.WALL], 1.0, 1.0, NSOptions(**options))


# ---- DFG 2D-1 -----------------------------------------------------------------------------------
DFG_REF = {"c_D": 5.57953523384, "c_L": 0.010618948146, "dp": 0.11752016697}
NU, U_MAX = 1e-3, 0.3  # rho = 1


def dfg_2d1(size: float) -> dict:
    """c_D, c_L, Δp of DFG 2D-1 on `geometry.benchmarks.dfg_channel(size, size / 4)`."""
    with gb.session():
        tm = gb.dfg_channel(size, size / 4).tagged_arrays(gdim=2)
    mesh, ft = dolfinx_mesh(tm)
    W = mixed_space(mesh, ("Lagrange", 2, 2), ("Lagrange", 1, None))
    V, _ = W.sub(0).collapse()

    def bc(tags, g):
        facets = np.concatenate([ft.find(t) for t in tags])
        return dolfinx.fem.dirichletbc(g, dolfinx.fem.locate_dofs_topological((W.sub(0), V), 1, facets), W.sub(0))

    H = gb.DFG_HEIGHT
    inflow = dolfinx.fem.Function(V)
    inflow.interpolate(lambda x: np.stack([4 * U_MAX * x[1] * (H - x[1]) / H**2, 0 * x[0]]))
    w = dolfinx.fem.Function(W)
    F = forms.navier_stokes_residual(w, ufl.TestFunction(W), NU, 1.0)  # outlet: do-nothing at p = 0
    ns = NewtonSystem(F, w, [bc([gb.WALL, gb.CYLINDER], dolfinx.fem.Function(V)), bc([gb.INLET], inflow)])
    r0 = ns.residual()
    for _ in range(10):  # from zero: the first step is the Stokes flow
        ns.step()
        if ns.residual() <= 1e-11 * r0:
            break
    else:
        raise AssertionError("Newton did not converge")
    ns.destroy()
    out = {}
    cylinder = ft.find(gb.CYLINDER)
    for i, name in ((0, "c_D"), (1, "c_L")):
        psi = dolfinx.fem.Function(W)
        psi.x.array[dolfinx.fem.locate_dofs_topological(W.sub(0).sub(i), 1, cylinder)] = 1.0
        force = -COMM.allreduce(
            dolfinx.fem.assemble_scalar(dolfinx.fem.form(forms.navier_stokes_residual(w, psi, NU, 1.0))), op=MPI.SUM
        )
        out[name] = 2.0 * force / ((2 * U_MAX / 3) ** 2 * 2 * gb.DFG_RADIUS)
    pe = PointEvaluator(mesh, np.array([[0.15, 0.2], [0.25, 0.2]]))
    vals = np.where(pe.inside, pe(w.sub(1).collapse()), 0.0)
    p = COMM.allreduce(vals, op=MPI.SUM) / COMM.allreduce(pe.inside.astype(float), op=MPI.SUM)
    out["dp"] = p[0] - p[1]
    return out


def dfg_errors(size: float) -> dict:
    got = dfg_2d1(size)
    return {k: got[k] / DFG_REF[k] - 1 for k in DFG_REF}


def test_dfg_2d1_within_one_percent():
    """Size 0.02 away from the cylinder, 0.005 on it (31k dofs): measured errors c_D -0.09 %,
    c_L -0.50 %, Δp -0.07 %."""
    err = dfg_errors(0.02)
    for k, e in err.items():
        assert abs(e) < 0.01, (k, e)


@pytest.mark.slow
def test_dfg_2d1_converges():
    """Sizes 0.04, 0.02, 0.01, 0.005 (cylinder: size/4; 8k-480k dofs). Measured relative errors:
    c_D -3.7e-3, -9.2e-4, -2.3e-4, -6.0e-5; c_L -8.3e-3, -5.0e-3, -1.2e-3, -3.3e-4;
    Δp -1.6e-3, -6.9e-4, -1.4e-4, -6.2e-5 (about second order: the circle is a polygon)."""
    sizes = (0.04, 0.02, 0.01, 0.005)
    errs = [dfg_errors(s) for s in sizes]
    for k in DFG_REF:
        e = np.abs([x[k] for x in errs])
        assert np.all(np.diff(e) < 0), (k, e)  # monotone
        order = np.polyfit(np.log(sizes), np.log(e), 1)[0]
        assert order > 1.0, (k, order, e)
        assert e[-1] < 1e-3, (k, e)


# ---- exact developed flow -----------------------------------------------------------------------
@pytest.mark.parametrize("inlet", ["developed", "do-nothing"])
def test_straight_2d_channel_is_poiseuille_at_any_reynolds_number(inlet):
    """Plane Poiseuille flow is P2: NS = Stokes = exact ``Q = Δp H³/(12 eta L)`` to round-off
    (Re = Q/nu up to 1000; the first Newton step from the Stokes start already has |F| ~ 1e-12)."""
    L, H = 4.0, 1.0
    with gb.session():
        ns = channel(gb.constricted_channel(L, H, bump_height=0.0, size=0.1), inlet=inlet)
    for re in (1.0, 100.0, 1000.0):
        dp = re * 12 * L / H**3
        f = ns.solve(dp)
        assert f.converged and f.newton_iterations <= 2
        assert f.Q_out == pytest.approx(dp * H**3 / (12 * L), rel=1e-9)
        assert f.Q_in == pytest.approx(f.Q_out, rel=1e-12)
    ns.destroy()


def box_duct(size_factor: float, inlet: str):
    w, h, L = 1e-3, 0.5e-3, 4e-3
    with gb.session():
        tm = gb.box_duct(L, w, h, h / size_factor).tagged_arrays()
    mesh, ft = dolfinx_mesh(tm)
    ETA, RHO = 1e-3, 1000.0
    ns = ChannelNavierStokes(mesh, ft, gb.INLET, gb.OUTLET, [gb.WALL], ETA, RHO, NSOptions(inlet=inlet))
    d_h = 2 * w * h / (w + h)

    def dp_for(re):  # Re = rho U D_h / eta of the exact developed flow
        return re * ETA / (RHO * d_h) * w * h * ETA * L / rectangular_flux_factor(w, h)

    exact = lambda dp: dp * rectangular_flux_factor(w, h) / (ETA * L)
    return ns, dp_for, exact


def test_rectangular_duct_3d_ns_is_the_exact_developed_flow():
    """Box duct 1 x 0.5 x 4 mm, tetrahedra of h/3 (14.5k dofs), Re_Dh = rho U D_h/eta = 10 and 100.
    Measured: Stokes/exact - 1 = -3.8e-3 (discretisation); NS/Stokes - 1 = -5e-5 and +5.3e-4
    (developed inlet; 2-3 Newton iterations from the warm start; -7.3e-4 at Re 300). The do-nothing inlet
    agrees at Re 10 (-2e-5) but departs as Re grows: +5.4e-3 at Re 40 (and no convergence from
    Re ~ 50 on this mesh)."""
    ns, dp_for, exact = box_duct(3.0, "developed")
    for re in (10.0, 100.0):
        dp = dp_for(re)
        q_s = ns.stokes(dp).Q_out
        f = ns.solve(dp)
        assert f.converged
        assert q_s / exact(dp) - 1 == pytest.approx(0.0, abs=5e-3)  # the discretisation error
        assert f.Q_out / q_s - 1 == pytest.approx(0.0, abs=1.5e-3)
        assert f.Q_in == pytest.approx(f.Q_out, rel=1e-10)
    ns.destroy()
    ns, dp_for, exact = box_duct(3.0, "do-nothing")
    dev = {}
    for re in (10.0, 40.0):
        dp = dp_for(re)
        q_s = ns.stokes(dp).Q_out
        f = ns.solve(dp)
        assert f.converged
        dev[re] = f.Q_out / q_s - 1
    ns.destroy()
    assert abs(dev[10.0]) < 1e-4
    assert abs(dev[40.0]) > 1e-3  # the inflow do-nothing condition amplifies the discretisation error


# ---- discrete identities on a deformed channel ----------------------------------------------------
def deformed(ns, amplitude=0.15):
    """Push the roof of the 2D channel down by a smooth bump (nodes move linearly in y)."""
    x = ns.x_ref
    ns.set_displacement(-amplitude * np.exp(-4 * (x[:, 0] - 0.3) ** 2) * x[:, 1])
    ratio = ns.min_jacobian_ratio()
    assert 0.5 < ratio < 1.0
    return ratio


@pytest.fixture(scope="module")
def asymmetric():
    with gb.session():
        return gb.constricted_channel(fall=0.3, size=0.08)


@pytest.mark.parametrize("skew", [False, True])
def test_mass_and_energy_balance_on_a_deformed_channel(asymmetric, skew):
    """Re = Q/nu ~ 50 on the asymmetric constriction with a deformed roof. Discrete identities to
    solver tolerance: Q_in = Q_out; Δp Q_in = ∫ eta ∇u:∇u + convective work. The kinetic-energy
    balance Δp Q_in = ∫ eta ∇u:∇u + KE flux out is one for the skew form; for the plain form
    it misses (rho/2) ∫ div(u_h)|u_h|² (measured 2.9e-5 of the power on this mesh; mass and the
    discrete energy identity: 4e-16)."""
    ns = channel(asymmetric, skew=skew)
    deformed(ns)
    q1 = ns.stokes(1.0).Q_out
    f = ns.solve(50.0 / q1)
    assert f.converged and f.Q_out > 40.0
    assert f.Q_in == pytest.approx(f.Q_out, rel=1e-12)
    assert f.power == pytest.approx(f.energy + f.convective_work, rel=1e-10)
    ke_gap = abs(f.power - f.energy - f.kinetic_energy_flux) / f.power
    if skew:
        assert ke_gap < 1e-10
    else:
        assert 1e-10 < ke_gap < 1e-3
    ns.destroy()


def test_backflow_term_is_inactive_without_backflow(asymmetric):
    """The directional backflow term on the outlet vanishes where the flow leaves: same solution."""
    out = []
    for beta in (0.0, 1.0):
        ns = channel(asymmetric, backflow=beta)
        q1 = ns.stokes(1.0).Q_out
        f = ns.solve(50.0 / q1)
        assert f.converged and f.backflow_work == 0.0
        out.append(f.Q_out)
        ns.destroy()
    # the same discrete problem, but another generated kernel (its operations in another order):
    # the two Newton solves agree to their tolerance (rtol 1e-10 on the residual), not to rounding
    # (7.5e-11 apart on one machine, closer on another)
    assert out[1] == pytest.approx(out[0], rel=1e-9)


def test_backflow_term_acts_on_the_downstream_port_in_either_direction():
    """A contraction run backwards is a sudden expansion whose recirculation reaches the
    downstream port (here the port tagged inlet) at Re ~ 200: the backflow term works there
    (> 0) and only there, so the mesh mirrored about x = 0 (ports swapped) with the flow forward
    gives exactly the opposite flux; the discrete energy identity includes its work. Forward
    through the contraction nothing re-enters and the term is idle."""
    with gb.session():
        tm = gb.constricted_channel(length=3.0, bump_height=0.5, rise=0.15, fall=math.inf, size=0.06)
    swap = {gb.INLET: gb.OUTLET, gb.OUTLET: gb.INLET}
    image = dataclasses.replace(
        tm,
        points=tm.points * np.array([-1.0, 1.0]),
        cells=tm.cells[:, ::-1],
        facet_values=np.array([swap.get(int(v), int(v)) for v in tm.facet_values], np.int32),
    )
    a, b, plain = channel(tm, backflow=1.0), channel(image, backflow=1.0), channel(tm)
    dp = 100.0 / a.stokes(1.0).Q_out  # Re = Q/nu ~ 200 backwards
    back, mirrored, without = a.solve(-dp), b.solve(dp), plain.solve(-dp)
    assert back.converged and mirrored.converged and without.converged
    assert back.backflow_work > 1e-3 * back.power and without.backflow_work == 0.0  # measured 1.6e-3
    assert back.Q_out == pytest.approx(-mirrored.Q_out, rel=1e-11)
    assert back.Q_out / without.Q_out - 1 > 1e-2  # measured +4.4 %: the term changes the flow where fluid re-enters
    assert back.power == pytest.approx(back.energy + back.convective_work + back.backflow_work, rel=1e-10)
    forward = a.solve(dp)
    assert forward.converged and forward.backflow_work == 0.0
    for s in (a, b, plain):
        s.destroy()


# ---- the Newton interface ----------------------------------------------------------------------
def test_newton_steps_warm_start_and_continuation(asymmetric):
    """k Newton steps report (Q, residual) and converge quadratically; after a small deformation a
    warm-started solve needs few iterations; with too few iterations per step the continuation
    in Δp halves the step and still reaches the target, and a hopeless solve reports failure at
    the last Δp it reached."""
    ns = channel(asymmetric)
    q1 = ns.stokes(1.0).Q_out
    dp = 100.0 / q1  # Re ~ 100
    ns.reset()
    res = []
    for _ in range(8):  # the first step from the zero state is the Stokes flow at dp
        f = ns.newton_step(dp, 1)
        res.append(f.residual)
        if f.converged:
            break
    assert f.converged and f.newton_iterations == 1 and len(res) <= 7
    r = np.array(res)
    assert np.all(np.diff(r) < 0) and r[-1] < r[-2] ** 1.5  # quadratic at the end
    ref = f.Q_out
    deformed(ns, 0.05)
    before = ns.residual(dp)  # the old state on the new geometry
    g = ns.newton_step(dp, 1)  # one inexact step
    assert g.newton_iterations == 1 and g.residual < 0.1 * before and not g.converged
    h = ns.solve(dp)  # warm start
    assert h.converged and h.newton_iterations <= 4 and h.Q_out < ref
    # continuation: from Stokes at Re ~ 1000 with at most 6 iterations per Δp step (measured: 3
    # failed and 4 accepted steps, 37 iterations; with the default 20, one step of 8 iterations).
    # With 5 the continuation used all 6 halvings and a step ended at 1.6e-10 against rtol 1e-10,
    # so one more failed step (seen once, in a parallel test run) made it give up
    ns2 = channel(asymmetric, max_it=6)
    k = ns2.solve(10 * dp, u0="stokes")
    assert k.converged and k.continuation_steps > 1 and k.dp == 10 * dp
    ns3 = channel(asymmetric, max_it=3, max_halvings=2)
    m = ns3.solve(3 * dp, u0="stokes")
    assert not m.converged and 0 <= m.dp < 3 * dp
    assert ns3.residual(m.dp) <= ns3.opt.rtol if m.dp > 0 else m.Q_out == 0.0  # the last converged state
    for s in (ns, ns2, ns3):
        s.destroy()


def narrowed(ns, amplitude=0.3):
    """A coupling step's move of the geometry: the roof of `deformed`, pushed further down."""
    x = ns.x_ref
    ns.set_displacement(-amplitude * np.exp(-4 * (x[:, 0] - 0.3) ** 2) * x[:, 1])


def test_a_newton_run_out_of_its_basin_stops_at_its_stall_window(asymmetric):
    """Re ~ 600, converged, then the roof narrowed (`narrowed`): Newton from the old state at the
    same drop wanders with |F|/|F(0)| between 0.04 and 0.5 for all of max_it = 20 iterations
    (measured). With the stall window (`NSOptions.stall` = 4: |F| not halved in 4 iterations)
    the same run stops after a few, unconverged, at a residual of that plateau."""
    out = {}
    for stall in (0, 4):
        ns = channel(asymmetric, stall=stall)
        dp = 600.0 / ns.stokes(1.0).Q_out
        assert ns.solve(dp, u0="stokes").converged
        narrowed(ns)
        out[stall] = ns.newton_step(dp, 20)
        ns.destroy()
    assert not out[0].converged and out[0].newton_iterations == 20 and out[0].residual > 1e-2
    assert not out[4].converged and 4 < out[4].newton_iterations <= 8 and out[4].residual > 1e-2


def test_continuation_after_a_geometry_move_climbs_from_a_lower_drop_on_the_new_geometry(asymmetric):
    """After the move of the stall test the warm start fails at the target. Halving the Δp step
    towards the old state's drop (the target itself) cannot lower the Reynolds number, and did
    not converge in 6 halvings (140 Newton iterations, measured before the change); the halvings
    now run from 0 on the new geometry, the old state scaled as the start. The solve converges to
    the solution of a cold start on that geometry, in fewer Newton iterations than that."""
    ns = channel(asymmetric)
    dp = 600.0 / ns.stokes(1.0).Q_out
    assert ns.solve(dp, u0="stokes").converged
    narrowed(ns)
    f = ns.solve(dp)
    cold = channel(asymmetric)
    narrowed(cold)
    c = cold.solve(dp, u0="stokes")
    assert f.converged and c.converged and f.dp == dp
    assert f.continuation_steps >= 2  # the direct attempt failed
    assert f.Q_out == pytest.approx(c.Q_out, rel=1e-9)
    assert f.newton_iterations < c.newton_iterations  # measured 16 against 32
    # the coupled fluid's fallback: its inexact Newton run from the old state failed, so the
    # solve skips the same run at the target (direct=False) and takes the halved step at once
    again = channel(asymmetric)
    assert again.solve(dp, u0="stokes").converged
    narrowed(again)
    start = again.state()
    g = again.newton_step(dp, 1, scale=True, until=1e-2)
    assert not g.converged and g.residual > 1e-2
    again.restore(start)
    h = again.solve(dp, direct=False)
    assert h.converged and h.Q_out == pytest.approx(f.Q_out, rel=1e-12)
    assert h.newton_iterations == f.newton_iterations - g.newton_iterations  # measured 10 = 16 - 6
    for s in (ns, cold, again):
        s.destroy()


def test_pseudo_transient_continuation_reaches_the_steady_state_the_continuation_misses(asymmetric):
    """Where continuation in Δp gives up (3 Newton iterations per step, 2 halvings, Re ~ 300 from
    Stokes), `NSOptions.ptc_steps` marches in pseudo-time from the last converged state to the
    steady solution at the target: the steady residual is below rtol with the pseudo-time term
    switched off again, and Q is that of a converged continuation (the same branch, to 1e-8).
    Without it the same solve fails."""
    ref = channel(asymmetric, max_it=5)
    dp = 300.0 / ref.stokes(1.0).Q_out
    q_ref = ref.solve(dp, u0="stokes")
    assert q_ref.converged
    plain = channel(asymmetric, max_it=3, max_halvings=2)
    assert not plain.solve(dp, u0="stokes").converged
    ptc = channel(asymmetric, max_it=3, max_halvings=2, ptc_steps=300, ptc_tau0=1e-3)
    f = ptc.solve(dp, u0="stokes")
    assert f.converged and f.dp == dp
    assert ptc._inv_tau.value == 0.0 and ptc.residual(dp) <= ptc.opt.rtol
    assert f.Q_out == pytest.approx(q_ref.Q_out, rel=1e-8)
    assert f.Q_in == pytest.approx(f.Q_out, rel=1e-10)
    for s in (ref, plain, ptc):
        s.destroy()


def test_march_fallback_reaches_the_steady_state_the_continuation_misses(asymmetric):
    """The `NSOptions.march_steps` fallback of `solve` (the physical transient, then Newton) where
    the continuation gives up (the failing solve of the PTC test above, pseudo-time steps off):
    the target is reached, its steady residual is below rtol and Q is that of a converged
    continuation (to 1e-8). With too few time steps it fails, and `unsettled` reports the march:
    the drop, the time marched (3 steps) and a residual range above rtol."""
    ref = channel(asymmetric, max_it=5)
    dp = 300.0 / ref.stokes(1.0).Q_out
    q_ref = ref.solve(dp, u0="stokes")
    assert q_ref.converged
    ns = channel(asymmetric, max_it=3, max_halvings=2, march_steps=600, march_dt=5e-4)
    f = ns.solve(dp, u0="stokes")
    assert f.converged and f.dp == dp
    assert ns._inv_tau.value == 0.0 and ns.residual(dp) <= ns.opt.rtol
    assert f.Q_out == pytest.approx(q_ref.Q_out, rel=1e-8)
    assert ns.unsettled is None
    short = channel(asymmetric, max_it=3, max_halvings=2, march_steps=3, march_dt=5e-4)
    g = short.solve(dp, u0="stokes")
    assert not g.converged
    drop, t, lo, hi = short.unsettled
    assert drop == dp and t == pytest.approx(3 * 5e-4) and short.opt.rtol < lo <= hi
    # Newton tried after every step (settle 1.0) and failing (3 iterations): the march goes on in
    # rounds, and the time it reports is that of all of them (4 steps)
    rounds = channel(asymmetric, max_it=3, max_halvings=2, march_steps=4, march_dt=5e-4, march_settle=1.0)
    assert not rounds.solve(dp, u0="stokes").converged
    assert rounds.unsettled[1] == pytest.approx(4 * 5e-4)
    for s in (ref, ns, short, rounds):
        s.destroy()


def test_march_retries_a_failing_time_step_with_half_of_it(asymmetric):
    """From rest at Re ~ 300 with 3 Newton iterations per step, a time step of 0.01 s fails (its
    Newton iteration does not reach the step tolerance). Without retries the march ends there with
    nothing marched; with one halving allowed each step is taken at 0.005 s (the full step tried
    first each time, as the step doubles back towards dt), the times add up, and the steady
    residual falls."""
    out = {}
    for retries in (0, 1):
        ns = channel(asymmetric, max_it=3, march_retries=retries)
        dp = 300.0 / ns.stokes(1.0).Q_out
        ns.reset()
        out[retries] = ns.march(dp, 1e-2, 4)
        ns.destroy()
    assert out[0].failed and out[0].t.size == 0
    m = out[1]
    assert not m.failed and np.allclose(m.t, [0.005, 0.01, 0.015, 0.02], rtol=1e-12)
    assert np.all(m.newton_iterations > 3)  # the failed full step's iterations count too
    assert np.all(np.diff(m.residual) < 0)


def startup_flux(t: float, dp: float, L: float, H: float, nu: float, eta: float) -> float:
    """Flux per unit depth of plane Poiseuille flow started from rest at t = 0 (pressure gradient
    G = dp/L switched on): ``Q = G H³/(12 eta) - Σ_{n odd} 8 G H³/(eta π⁴ n⁴) exp(-n² π² nu t/H²)``
    (the series solution of u_t = nu u_yy + G/rho, u = 0 at y = 0, H; Σ 8/(π⁴ n⁴) = 1/12)."""
    G = dp / L
    n = np.arange(1, 400, 2)
    return G * H**3 / eta * (1 / 12 - np.sum(8 / (np.pi**4 * n**4) * np.exp(-(n**2) * np.pi**2 * nu * t / H**2)))


def test_march_is_first_order_in_time_on_the_start_up_of_poiseuille_flow():
    """`march` from rest in a straight 2D channel (do-nothing ports: the transient profile is not the
    Stokes one, and convection vanishes identically) against the series solution of the start-up
    flow: the flux error at t = 0.05 H²/nu halves with dt (implicit Euler, observed order 1 within
    0.15), and a long march settles on the exact steady Poiseuille flux and stops there."""
    L, H = 2.0, 1.0  # eta = rho = 1: nu = 1
    with gb.session():
        ns = channel(gb.constricted_channel(L, H, bump_height=0.0, size=0.05), inlet="do-nothing")
    dp, t_end = 12.0, 0.05
    errors = []
    for n in (5, 10, 20):
        ns.reset()
        m = ns.march(dp, t_end / n, n)
        assert not m.failed and m.t.size == n and m.t[-1] == pytest.approx(t_end)
        assert m.Q_in[-1] == pytest.approx(m.Q_out[-1], rel=1e-10)
        errors.append(abs(m.Q_out[-1] / startup_flux(t_end, dp, L, H, 1.0, 1.0) - 1))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 0.02 and np.all(np.abs(orders - 1) < 0.15), (errors, orders)
    m = ns.march(dp, 0.05, 200, until=1e-8)  # from t = 0.05 on; e^(-π² t) reaches 1e-8 near t = 2
    assert m.residual[-1] <= 1e-8 < m.residual[-2] and m.t.size < 200
    assert m.Q_out[-1] == pytest.approx(dp * H**3 / (12 * L), rel=1e-7)
    ns.destroy()


def test_march_settles_on_the_steady_solution_of_a_deformed_channel(asymmetric):
    """At Re ~ 100 on the asymmetric bump (convection acting) the march from the Stokes flow settles
    on the steady solution `solve` finds: steady residual <= rtol, Q equal to 1e-8; the state is
    accepted as a converged one."""
    ref = channel(asymmetric)
    dp = 100.0 / ref.stokes(1.0).Q_out
    q = ref.solve(dp, u0="stokes")
    assert q.converged
    ns = channel(asymmetric)
    ns.stokes(dp)
    m = ns.march(dp, 0.5, 400, window=10)  # the plateau test does not stop a settling march
    assert m.steady and not m.failed and not m.plateau and m.t.size < 400
    assert np.all(np.diff(m.residual[-5:]) < 0)  # it settles, not oscillates
    assert m.Q_out[-1] == pytest.approx(q.Q_out, rel=1e-8)
    assert ns.solve(dp).newton_iterations == 0  # the accepted state is the warm start
    # a march that does not get anywhere (steps of 1 ns, far below the flow's time scales) keeps
    # its residual within 1e-6 of the start: the window stops it after 2 x 10 steps
    ns.stokes(dp)
    still = ns.march(dp, 1e-9, 100, window=10)
    assert still.plateau and not still.steady and still.t.size == 20
    assert still.residual.min() > 0.99 * still.residual.max()
    for s in (ref, ns):
        s.destroy()


def test_staged_step_is_the_newton_step_at_the_drop_the_network_picks(asymmetric):
    """`stage_step` at one drop and `commit_step` at another take exactly the Newton step at the
    second drop (the residual is affine in Δp), and the staged affine law gives its flux exactly:
    what lets the coupled junction take one Newton step of a channel and the network together."""
    a, b = channel(asymmetric), channel(asymmetric)
    q1 = a.stokes(1.0).Q_out
    dp0, dp1 = 30.0 / q1, 36.0 / q1  # Re ~ 30 (a nonlinear step)
    for ns in (a, b):
        ns.stokes(dp0)
        ns.newton_step(dp0, 1)  # some state that is not converged
    Q0, S = a.stage_step(dp0)
    assert a.staged_residual == pytest.approx(b.residual(dp0), rel=1e-12) and S > 0
    fa = a.commit_step(dp1)
    fb = b.newton_step(dp1, 1, scale=False)
    assert np.max(np.abs(a.w.x.array - b.w.x.array)) <= 1e-9 * np.max(np.abs(b.w.x.array))
    assert fa.Q_out == pytest.approx(Q0 + S * (dp1 - dp0), rel=1e-10)
    assert fa.residual == pytest.approx(fb.residual, rel=1e-6)
    with pytest.raises(ValueError, match="sign"):
        a.stage_step(dp0)
        a.commit_step(-dp0)
    for ns in (a, b):
        ns.destroy()


def test_stability_gives_the_tangent_of_the_branch(asymmetric):
    """`stability` at a converged state at Re ~ 60: ``S`` equals the central difference of two
    converged solves ``(Q(Δp + h) - Q(Δp - h)) / 2h`` (the tangent of a nonlinear branch, not the
    secant ``Q/Δp``), and the state is unchanged."""
    ns = channel(asymmetric, inlet="do-nothing", rtol=1e-13)
    dp = 60.0 / ns.stokes(1.0).Q_out
    f = ns.solve(dp)
    assert f.converged
    before = ns.w.x.array.copy()
    S, mu = ns.stability(dp, iterations=200)
    assert np.array_equal(ns.w.x.array, before) and ns.residual(dp) <= 1e-13
    h = 1e-3 * dp
    q = [ns.solve(dp + s * h).Q_out for s in (1, -1)]
    fd = (q[0] - q[1]) / (2 * h)
    assert S == pytest.approx(fd, rel=1e-5)
    assert abs(S / (f.Q_out / dp) - 1) > 1e-2  # the tangent differs from the secant here
    ns.destroy()


@pytest.mark.skipif(COMM.size > 1, reason="a dense eigenvalue check of the whole Jacobian")
def test_stability_mu_is_the_smallest_eigenvalue_of_the_jacobian():
    """On a coarse asymmetric constriction (about 500 dofs) at Re ~ 20: ``mu`` of `stability` equals
    the smallest |eigenvalue| of the assembled Jacobian (dense; do-nothing ports, so no
    constrained mode) to 1e-6."""
    with gb.session():
        ns = channel(gb.constricted_channel(fall=0.3, size=0.4), inlet="do-nothing", rtol=1e-13)
    dp = 20.0 / ns.stokes(1.0).Q_out
    assert ns.solve(dp).converged
    _, mu = ns.stability(dp, iterations=200)
    A = ns._newton.A  # J at the state: assembled by `stability` (no constrained mode alters it)
    n = A.getSize()[0]
    lam = np.sort(np.abs(np.linalg.eigvals(A.getValues(range(n), range(n)))))
    assert lam[0] < 0.5 * lam[1]  # an isolated smallest eigenvalue: inverse iteration converges
    assert mu == pytest.approx(lam[0], rel=1e-6)
    ns.destroy()


def test_released_factors_give_the_same_newton_iterations(asymmetric):
    """``NSOptions.factors = "released"`` (one channel's LU factors in memory at a time) frees the
    factors after every Newton step and factorises from scratch at the next: the same solves,
    so the same continuation, Newton iterations, staged step and stability estimate as with the
    factors kept (to round-off), and one factorisation per step either way."""
    kept, freed = channel(asymmetric, factors="fresh"), channel(asymmetric, factors="released")
    assert not kept._release and freed._release
    dp = 300.0 / [ns.stokes(1.0) for ns in (kept, freed)][1].Q_out  # Re ~ 300: continuation steps
    out = [ns.solve(dp, u0="stokes") for ns in (kept, freed)]
    assert out[0].converged and out[0].newton_iterations > 3
    assert out[1].newton_iterations == out[0].newton_iterations
    assert out[1].continuation_steps == out[0].continuation_steps
    assert out[1].Q_out == pytest.approx(out[0].Q_out, rel=1e-12)
    assert freed.n_factorizations == kept.n_factorizations
    staged = [ns.stage_step(1.1 * dp) for ns in (kept, freed)]
    assert staged[1] == pytest.approx(staged[0], rel=1e-10)
    stab = [ns.stability(dp, iterations=20) for ns in (kept, freed)]
    assert stab[1] == pytest.approx(stab[0], rel=1e-8)
    for ns in (kept, freed):
        ns.destroy()


@pytest.mark.parametrize("refactor_after", [30, 1])
def test_kept_factors_give_the_same_solution_with_fewer_factorisations(asymmetric, refactor_after):
    """``NSOptions.factors = "kept"`` (GMRES preconditioned by the LU factors of an earlier
    Jacobian, renewed when GMRES needs more than ``refactor_after`` iterations): the same
    converged flow, staged step and stability estimate as one factorisation per step, over a
    continuation to Re ~ 300 and a move of the geometry. With ``refactor_after`` = 30 most steps
    need no factorisation (measured: 5 against 15); with 1 nearly every solve falls back on fresh
    factors, and the result is still the same."""
    direct, kept = channel(asymmetric), channel(asymmetric, factors="kept", refactor_after=refactor_after)
    assert direct.factors == "fresh" and kept.factors == "kept"
    dp = 300.0 / [ns.stokes(1.0) for ns in (direct, kept)][1].Q_out
    out = [ns.solve(dp, u0="stokes") for ns in (direct, kept)]
    assert out[0].converged and out[1].converged and out[0].continuation_steps > 0
    assert out[1].Q_out == pytest.approx(out[0].Q_out, rel=1e-10)
    y = direct.mesh.geometry.x[:, 1]
    bump = 0.02 * np.sin(np.pi * (y - y.min()) / (y.max() - y.min()))
    for ns in (direct, kept):
        ns.set_displacement(bump)
    moved = [ns.solve(1.2 * dp) for ns in (direct, kept)]
    assert moved[0].converged and moved[1].converged
    assert moved[1].Q_out == pytest.approx(moved[0].Q_out, rel=1e-10)
    staged = [ns.stage_step(1.1 * dp) for ns in (direct, kept)]
    assert staged[1] == pytest.approx(staged[0], rel=1e-8)
    stab = [ns.stability(1.2 * dp, iterations=20) for ns in (direct, kept)]
    assert stab[1] == pytest.approx(stab[0], rel=1e-6)
    if refactor_after > 1:
        assert kept.n_factorizations < direct.n_factorizations / 2 and kept._newton.krylov_iterations > 0
        # a chord's back-substitution (`resolve(factors_only=True)`) uses the factors held, an
        # earlier Jacobian's, not GMRES on the last one; with fresh factors the two agree
        nt = kept._newton
        kept.set_displacement(1.5 * bump)
        kept.residual(1.2 * dp)
        n = nt.factorizations
        nt.step()  # the Jacobian on the moved geometry, solved by GMRES with the factors held
        assert nt.factorizations == n
        rhs = nt.b.copy()
        chord, exact = rhs.duplicate(), rhs.duplicate()
        nt.resolve(rhs, chord, factors_only=True)
        nt.resolve(rhs, exact)
        assert (chord - exact).norm() > 1e-6 * exact.norm()
        nt.renew_factors()
        nt.step()  # factorises the Jacobian at the state
        nt.resolve(rhs, chord, factors_only=True)
        nt.resolve(rhs, exact)
        assert (chord - exact).norm() <= 1e-9 * exact.norm()
    for ns in (direct, kept):
        ns.destroy()


# ---- Re -> 0 ----------------------------------------------------------------------------------
def inertial_correction(tm, inlet="developed"):
    """(Re, Q_NS/Q_S - 1, reciprocal-theorem prediction -W_S/(Δp Q_S)) for Re = Q/nu in [0.03, 0.3]."""
    ns = channel(tm, inlet=inlet, rtol=1e-13)
    q1 = ns.stokes(1.0).Q_out
    re = np.geomspace(0.03, 0.3, 4)
    dq, pred = [], []
    for r in re:
        dp = r / q1
        s = ns.stokes(dp)
        pred.append(-s.convective_work / (dp * s.Q_out))
        f = ns.solve(dp)
        assert f.converged
        dq.append(f.Q_out / s.Q_out - 1)
    ns.destroy()
    return re, np.array(dq), np.array(pred)


def slope(re, dq):
    return np.polyfit(np.log(re), np.log(np.abs(dq)), 1)[0]


@pytest.mark.parametrize("inlet", ["developed", "do-nothing"])
def test_symmetric_constriction_is_reversible_and_quadratic_in_re(inlet):
    """Mirror-symmetric mesh: Q(-Δp) = -Q(Δp) to round-off, and Q_NS/Q_S - 1 ∝ Re² (measured
    slope 1.9999, ΔQ/Q = -1.5e-7 at Re = 0.03, -1.5e-5 at 0.3; the first-order term vanishes to
    round-off)."""
    with gb.session():
        tm = gb.constricted_channel(size=0.08)
    ns = channel(tm, inlet=inlet, rtol=1e-13)
    q1 = ns.stokes(1.0).Q_out
    fwd, back = ns.solve(30.0 / q1), ns.solve(-30.0 / q1)
    assert back.Q_out == pytest.approx(-fwd.Q_out, rel=1e-10)
    ns.destroy()
    re, dq, _ = inertial_correction(tm, inlet)
    assert np.all(dq < 0)
    assert slope(re, dq) == pytest.approx(2.0, abs=0.05)


def test_asymmetric_bump_between_equal_ports_is_still_quadratic(asymmetric):
    """Reciprocal theorem: the O(Re) term is the Stokes kinetic-energy flux out minus in, zero for
    equal port sections with developed flow, so an asymmetric bump is O(Re²) too (measured slope
    1.993); the discrete first-order term (unequal discrete port profiles) is 1.8 % of the
    correction at Re = 0.03 and 0.2 % at 0.3."""
    re, dq, pred = inertial_correction(asymmetric)
    assert slope(re, dq) == pytest.approx(2.0, abs=0.05)
    assert np.all(np.abs(pred) < 0.05 * np.abs(dq))


def test_contraction_is_linear_in_re_with_the_reciprocal_theorem_coefficient():
    """Floor rising to 0.4 H and staying (outlet 0.6 H): O(Re) with the predicted coefficient
    -∫ rho (∇u_S u_S)·u_S/(Δp Q_S) (measured slope 0.998, ΔQ/Q = -2.7e-4 at Re = 0.03, the
    prediction within 4e-4 of it)."""
    with gb.session():
        tm = gb.constricted_channel(fall=math.inf, size=0.08)
    re, dq, pred = inertial_correction(tm)
    assert np.all(dq < 0)  # the kinetic energy of the faster outlet flow is paid by the pressure drop
    assert slope(re, dq) == pytest.approx(1.0, abs=0.05)
    assert dq[0] == pytest.approx(pred[0], rel=1e-2)
    assert np.all(np.diff(np.abs(dq / pred - 1)) > 0)  # the remainder grows with Re


def test_mirror_gives_an_exactly_symmetric_mesh():
    with gb.session():
        tm = gb.constricted_channel(size=0.1)
    key = lambda p: set(map(tuple, np.round(p, 14)))
    assert key(tm.points) == key(tm.points * [-1.0, 1.0])
    assert sorted(np.unique(tm.facet_values)) == [gb.INLET, gb.OUTLET, gb.WALL]
    assert np.sum(tm.facet_values == gb.INLET) == np.sum(tm.facet_values == gb.OUTLET)


# ---- a channel of the paper's junction ---------------------------------------------------------------
@pytest.mark.slow
def test_junction_channel_matches_stokes_at_low_reynolds_number_and_follows_the_membrane():
    """The paper's conforming lower channel, layered level 0 (28.6k dofs), window Re' =
    (h0/w) rho Q/(eta w) = 1: NS flux and window pressures equal Δp times ChannelStokes' unit
    solution up to the discretisation artefacts of convection in this (straight) duct, which
    grow like Re' and fall like h²: measured Q +5.5e-5 (level 1: +2.8e-5), window pressure
    +1.0e-3 Δp (level 1: +4.4e-4 Δp). Then a membrane-like deflection of 0.4 h0 (warm start)
    lowers the flux."""
    from fsi_knot.core.params import Channel
    from fsi_knot.fem.mesh import load_junction
    from fsi_knot.fluid.motion import column_displacement
    from fsi_knot.fluid.stokes import ChannelStokes, StokesOptions
    from geometry.crossing import WINDOW, JunctionGeometry

    eta, rho, w, h0 = 0.9e-3, 1000.0, 0.96e-3, 250e-6
    ch = load_junction(JunctionGeometry(), layered=True).channel("lower")
    args = (ch.mesh, ch.facet_tags, ch.inlet, ch.outlet, [ch.wall, WINDOW], eta)
    cs = ChannelStokes(*args, StokesOptions(solver="mumps"))
    unit = cs.solve()
    ns = ChannelNavierStokes(*args, rho)
    dp = 1.0 * eta * w**2 / (rho * h0) / unit.Q_out  # Re' = 1 in Stokes terms
    f = ns.solve(dp)
    assert f.converged and f.newton_iterations <= 4
    assert f.Q_out / (dp * unit.Q_out) - 1 == pytest.approx(0.0, abs=2e-4)
    assert f.Q_in == pytest.approx(f.Q_out, rel=1e-10)
    assert f.power == pytest.approx(f.energy + f.convective_work, rel=1e-9)
    wdofs, _ = dolfinx.fem.locate_dofs_topological((ns.W.sub(1), ns.pressure_space()), 2, ch.facet_tags.find(WINDOW))
    p_ns, p_unit = ns.w.x.array[wdofs], cs.w.x.array[wdofs]
    assert np.max(np.abs(p_ns - dp * p_unit)) < 2e-3 * dp  # measured 1.0e-3 dp (∝ Re')
    # a membrane-like deflection into the lower channel
    x = ns.x_ref
    inside = (np.abs(x[:, 0]) < w / 2) & (np.abs(x[:, 2]) < w / 2)
    zeta = np.where(inside, 0.4 * h0 * (1 - (2 * x[:, 0] / w) ** 2) ** 2 * (1 - (2 * x[:, 2] / w) ** 2) ** 2, 0.0)
    ns.set_displacement(column_displacement(x, zeta, "lower", Channel(shape="conforming")))
    assert 0.0 < ns.min_jacobian_ratio() < 1.0
    g = ns.solve(dp)
    assert g.converged and g.newton_iterations <= 4 and g.Q_out < 0.9 * f.Q_out
    assert g.Q_in == pytest.approx(g.Q_out, rel=1e-10)
    ns.destroy()
    cs.destroy()
