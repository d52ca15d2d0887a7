"""The coupled junction with the Navier–Stokes rung (docs/models/navier-stokes.md).

The symmetry argument behind the low-Re tests: with the membrane flat, the [12] junction of two
identical channels is mapped onto itself by the reflection that reverses the flow (each channel's
axis reversed, the channels swapped), and the convective term is even in u. So the exact Q(Δp) is
odd, ``Q = G Δp + a3 Δp^3 + ...``: inertia changes Q at second order in the Reynolds number,
``Q_NS / Q_Stokes - 1 ∝ Re^2 ∝ Δp^2``. The layered mesh of identical channels is invariant under
that map (geometry.layered), so the discrete Q(Δp) is odd too, to round-off: its even part
``(Q(Δp) + Q(-Δp)) / 2`` vanishes (on the old mesh over the gmsh footprint it was a discretisation
artefact, falling with h).
"""

import dataclasses
import math

import numpy as np
import pytest

pytestmark = pytest.mark.fem

from conftest import paper_scene

from fsi_knot.core.errors import FluidSolverError, InputError
from fsi_knot.coupled.fluids import NavierStokesFluid
from fsi_knot.coupled.junction import CoupledJunction


@pytest.fixture(scope="module")
def ns0():
    return CoupledJunction(paper_scene("conforming", fidelity="navier-stokes", level=0))


@pytest.fixture(scope="module")
def stokes_R0():
    """The rigid resistance of the same discretisation without inertia (density 1e-6 kg/m^3:
    Re 1e-9 of the real one) (Pa s/m^3). The Stokes rung differs from it at the 1e-5 level (its
    inlet is a plain pressure port, the Navier–Stokes inlet a developed profile)."""
    sc = paper_scene("conforming", fidelity="navier-stokes", level=0)
    sc = sc.replace(fluid=dataclasses.replace(sc.fluid, density=1e-6))
    return 1.0 / CoupledJunction(sc).rigid_flow(1.0)


@pytest.mark.slow
def test_rigid_junction_inertia_is_second_order_in_reynolds_number(ns0, stokes_R0):
    """The flat-membrane junction's channels are straight ducts, whose developed flow has no
    inertial correction; what the discrete Navier–Stokes Q keeps is an artefact of the
    unstructured mesh (it falls with h). The symmetry argument holds for it as well: the odd part
    of Q(Δp) departs from the creeping flow as Δp² (measured ratios of the relative departure at
    2Δp and Δp: 3.97 / 3.95 / 3.90 from 31 Pa to 250 Pa, window Re 0.1 to 0.8; 4 in the limit; the
    departure 4e-6 at 250 Pa), and the even part is zero to the Newton tolerance on the
    mirror-invariant mesh (measured 3.4e-12 at 31 Pa, 0 to 3e-16 above; on the old mesh it was
    the mesh's asymmetry, Q ∝ Δp², linear in Δp)."""
    dps = [31.25, 62.5, 125.0, 250.0]
    odd, even = [], []
    for dp in dps:
        a, b = ns0.rigid_flow(dp, tol=1e-11), ns0.rigid_flow(-dp, tol=1e-11)
        odd.append(0.5 * (a - b) * stokes_R0 / dp - 1)
        even.append(0.5 * (a + b) * stokes_R0 / dp)
    ratios = [odd[i + 1] / odd[i] for i in range(3)]
    assert ratios[0] == pytest.approx(4.0, rel=0.03)
    assert abs(ratios[0] - 4) < abs(ratios[1] - 4) < abs(ratios[2] - 4)  # the Re^2 limit is approached
    assert max(abs(v) for v in even) < 1e-10  # mirror-invariant mesh: the Newton tolerance (measured 3.4e-12)
    assert max(abs(v) for v in odd) < 1e-5  # an artefact: small


def test_rigid_junction_conserves_mass_and_energy(ns0):
    """At 10 kPa (window Re about 30): every channel carries the network's Q in and out (mass, to
    the solver tolerance), the port power equals dissipation + convective work (the discrete
    energy identity), and the physical balance power = dissipation + kinetic-energy flux out holds
    up to the discretisation error of ``(rho/2) ∫ div(u_h) |u_h|^2`` (level 0: 1.9e-3 of the
    power, 14 % of the convective work; the flow leaves the short meshed outlet part flatter than
    it entered, so the net kinetic-energy flux out is negative)."""
    ns0.zeta.x.array[:] = 0.0
    ns0.fluid.set_deflection(ns0.zeta)
    Q = ns0.rigid_flow(10e3)
    net, flows = ns0.fluid.respond(ns0.network, 10e3)
    assert ns0.fluid.consistent(net, flows, 1e-8)
    for f in flows.values():
        assert f.Q_in == pytest.approx(Q, rel=1e-8) and f.Q_out == pytest.approx(Q, rel=1e-8)
        assert f.power == pytest.approx(f.energy + f.convective_work, rel=1e-8)
        assert abs(f.power - f.energy - f.kinetic_energy_flux) < 5e-3 * f.power  # L0: 1.9e-3
        assert f.convective_work != 0.0  # inertia is on


def test_a_sweep_may_start_at_zero_pressure(ns0):
    """dp = 0 is the first point of a study's sweep: the coupled point converges with no flow and
    no deflection (the secant resistance is then undefined: NaN, not a ZeroDivisionError that
    ended the whole study)."""
    r = ns0.solve(0.0)
    assert r.converged and r.Q == 0.0 and r.zeta_max == 0.0
    assert math.isnan(r.R_upper) and math.isnan(r.R_lower)


def test_navier_stokes_fluid_has_no_unit_solve(ns0):
    with pytest.raises(NotImplementedError):
        ns0.fluid.solve()
    assert isinstance(ns0.fluid, NavierStokesFluid)


def test_unknown_fidelity_names_the_choices():
    with pytest.raises(InputError, match="navier-stokes"):
        CoupledJunction(paper_scene("conforming", fidelity="stokes-ish"))


@pytest.mark.slow
def test_coupled_point_tends_to_the_creeping_flow_faster_than_the_rigid_artefact(ns0, stokes_R0):
    """The coupled junction (membrane free, coupling tolerance 1e-9) against the same
    discretisation without inertia, at ±250 and ±500 Pa (odd parts): the relative difference is
    the rigid junction's mesh artefact (above) plus the inertia of the flow through the deflected
    window. The latter is O(Re²) times a growing function of the deflection (the reciprocal
    theorem gives no O(Re) term for equal port sections, and a straight duct none at all), so it
    grows faster than Δp² (measured exponent 3.2; differences -2.0e-6 / -1.8e-5 of Q) and it
    lowers Q. Measured relative differences 2.0e-6 and -3.4e-6 (the artefact 4.0e-6 and 1.4e-5)."""
    sc = paper_scene("conforming", fidelity="navier-stokes", level=0, tol=1e-9)
    ns = CoupledJunction(sc)
    creep = CoupledJunction(sc.replace(fluid=dataclasses.replace(sc.fluid, density=1e-6)))

    def odd(j, dp):
        a, b = j.solve(dp), j.solve(-dp)
        assert a.converged and b.converged
        return 0.5 * (a.Q - b.Q)

    inertia = []
    for dp in (250.0, 500.0):
        rel = odd(ns, dp) / odd(creep, dp) - 1
        a, b = ns0.rigid_flow(dp, tol=1e-11), ns0.rigid_flow(-dp, tol=1e-11)
        artefact = 0.5 * (a - b) * stokes_R0 / dp - 1
        assert abs(rel) < 1e-5
        inertia.append(rel - artefact)
    assert inertia[0] < 0 and inertia[1] < 0
    assert 2.5 < np.log2(inertia[1] / inertia[0]) < 4.5


@pytest.mark.slow
def test_the_inertia_law_predicts_a_point_it_was_not_fitted_to():
    """The law behind the Reynolds check (`INERTIA_LAW`, fitted to `make inertia` at 1-17 kPa on the
    sweep's pressures) against a coupled Stokes / Navier-Stokes pair at 7 kPa, which is not one of
    them: the measured change of Q matches the law's estimate at that point's window Reynolds
    number within twice the law's scatter (its rms in the log, 1.5 %; measured 1.28 %, the law
    1.27 % at Re' 19.5)."""
    from fsi_knot.analysis.validity import INERTIA_LAW, inertia_effect, reduced_reynolds

    q = {}
    for fid in ("stokes", "navier-stokes"):
        j = CoupledJunction(paper_scene("conforming", fidelity=fid, level=0))
        for dp in (2e3, 4e3, 7e3):
            r = j.solve(dp)
            assert r.converged
        q[fid] = r.Q
        j.close()
    measured = 1 - q["navier-stokes"] / q["stokes"]
    re = reduced_reynolds(j.scene, q["stokes"])
    assert abs(np.log(inertia_effect(re, "conforming") / measured)) <= 2 * INERTIA_LAW["conforming"].rms


def test_a_converged_points_flow_is_kept_and_starts_the_unsteady_rung_without_a_march(ns0):
    """After a converged point the junction keeps both channels' states (`flow_seed`, what a
    study's checkpoint stores). The unsteady rung's start from that point (`_initial_state`, on
    channels left elsewhere by a failed attempt: here reset to rest) restores them, and the
    steady response on the point's deflection is converged with fewer Newton steps than from rest
    (the march a resumed 28 kPa point took 4-18 min for), to the point's Q. A flow the start had
    to recompute is kept in its turn (each failed point of a study recomputed it: 5 min each)."""
    from fsi_knot.coupled import unsteady as us

    r = ns0.solve(6e3)
    assert r.converged
    dp, state, x = ns0.flow_seed()
    assert dp == 6e3 and set(state) == {"upper", "lower"} and x is None
    steps = {}
    for kept in (True, False):
        for cs in ns0.fluid.solvers.values():
            cs.reset()
        if not kept:
            ns0._flows = {}
        before = ns0.fluid.affine_steps
        x, d0 = us._initial_state(ns0, 7e3)
        steps[kept] = ns0.fluid.affine_steps - before
        assert d0 == 6e3 and np.array_equal(x, ns0._converged[-1][1])
        for cs in ns0.fluid.solvers.values():
            assert cs.fluxes()[1] == pytest.approx(r.Q, rel=1e-6)
        # a flow recomputed for the start is kept: the next start from that point restores it
        assert 6e3 in ns0._flows
    assert steps[True] < steps[False]


@pytest.mark.parametrize("kept", [True, pytest.param(False, marks=pytest.mark.slow)])
def test_the_unsteady_start_does_not_depend_on_a_failed_attempt_before_it(ns0, kept):
    """The unsteady rung's start from a converged point restores that point's flow; a failed
    steady attempt before it (here: a response at 12 kPa on a deflection 1.5 times the point's,
    a flow on another geometry, as a failing point leaves it) must not change what the start does. The fluid's
    secant resistances are part of what the start restores: with those of the attempt the
    restored flow was scaled to the attempt's drops and its Newton failed (the conforming 36 kPa
    point's start in a study, docs/models/unsteady.md). Same Newton steps and the point's Q,
    attempt or not: one step from the kept flow (it is converged); without a kept flow the start
    is the one from rest either way (the slow case: 3 min)."""
    from fsi_knot.coupled import unsteady as us

    r = ns0.solve(6e3)
    assert r.converged
    flows = dict(ns0._flows) if kept else {}
    z = ns0._converged[-1][1]

    def fail_an_attempt():
        ns0.zeta.x.array[:] = 1.5 * z[: ns0._nz]
        ns0.fluid.set_deflection(ns0.zeta)
        ns0.fluid.persist(False)
        try:
            ns0.fluid.respond(ns0.network, 12e3)
        except FluidSolverError:  # a failure is what this stands for
            pass

    steps, Q = [], []
    for attempt in (False, True):
        ns0.fluid.reset()
        ns0._flows = dict(flows)
        if attempt:
            fail_an_attempt()
        before = ns0.fluid.affine_steps
        _, d0 = us._initial_state(ns0, 7e3)
        assert d0 == 6e3
        steps.append(ns0.fluid.affine_steps - before)
        Q.append([cs.fluxes()[1] for cs in ns0.fluid.solvers.values()])
    assert steps[1] == steps[0] and (steps[0] == 1 or not kept)  # measured: 1 and 5 (from rest)
    assert Q[1] == pytest.approx(Q[0], rel=1e-9) and Q[0] == pytest.approx([r.Q, r.Q], rel=1e-6)


def test_an_unsteady_points_last_step_starts_the_next_integration_as_it_was(ns0):
    """An unsteady point leaves its last step (`Transient`: the coupled state and each channel's
    flow) beside its time-mean deflection: the next point's integration starts from it as it was,
    geometry and flow, with no steady response (none exists there); `flow_seed` gives it with
    its coupled state (a resumed run starts there too, `seed`)."""
    from fsi_knot.coupled import unsteady as us

    r = ns0.solve(5e3)
    assert r.converged
    _, state, _ = ns0.flow_seed()
    x = ns0._converged[-1][1] * 1.01
    flows = {side: (drop, values * 1.01) for side, (drop, values) in state.items()}
    ns0._converged.append((5.5e3, ns0._converged[-1][1]))
    ns0._flows[5.5e3] = us.Transient(x, flows)
    before = ns0.fluid.affine_steps
    got, start = us._initial_state(ns0, 5.6e3)  # the nearest converged point: 5.5 kPa
    assert ns0.fluid.affine_steps == before and start == 5.5e3
    assert np.array_equal(got, x) and np.array_equal(ns0.zeta.x.array, x[: ns0._nz])
    for side, (drop, values) in flows.items():
        assert ns0.fluid.solvers[side].state()[0] == drop
        assert np.array_equal(ns0.fluid.solvers[side].state()[1], values)
    dp, got_flows, got_x = ns0.flow_seed()
    assert dp == 5.5e3 and np.array_equal(got_x, x)
    assert all(np.array_equal(got_flows[side][1], flows[side][1]) for side in flows)
    ns0.seed(list(ns0._converged), flow=(dp, got_flows, got_x))  # as a resumed run seeds it
    assert isinstance(ns0._flows[5.5e3], us.Transient) and np.array_equal(ns0._flows[5.5e3].x, x)


def test_an_unsteady_point_without_its_last_step_does_not_start_an_integration(ns0):
    """A resumed run knows which of its seeds were unsteady points (`seed`'s ``unsteady``, from
    the stored ``unsteady`` column): their time-mean deflection has no steady flow (the recompute
    failed after minutes and the start fell back to rest, on the conforming 32 kPa point resumed
    after the 28 kPa one), so the start passes over them to the nearest steady point."""
    from fsi_knot.coupled import unsteady as us

    r = ns0.solve(5e3)
    assert r.converged
    steady = [(d, z) for d, z in ns0._converged if d == 5e3][-1]
    ns0.seed([steady, (6e3, steady[1] * 1.01)], unsteady=[6e3])
    before = ns0.fluid.affine_steps
    _, start = us._initial_state(ns0, 7e3)
    assert start == 5e3 and ns0.fluid.affine_steps > before  # the 5 kPa flow, recomputed
