"""The lumped network with compliant straight segments (`fsi_knot.coupled.network`, walls layer):
Kirchhoff's laws through nonlinear segments, the rigid limit, an independent reference (the
shallow-channel law of Christov et al. / Gervais et al. in its small-deformation limit) and a
coupled point against the stored `make walls` run."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from fsi_knot.core.errors import InputError, SolverError
from fsi_knot.core.knots import Knot
from fsi_knot.core.params import Channel, Fluid, Membrane, Tube, Walls
from fsi_knot.core.scene import Scene
from fsi_knot.coupled.network import JunctionNetwork, KnotPath

pytestmark = pytest.mark.fem
M = 0.96e-3
ARCHIVE = Path(__file__).resolve().parents[2] / "archive"


@pytest.fixture(scope="module")
def nets():
    """(scene, rigid network, compliant network, stiff network) of the paper's rectangular device;
    the stiff one (E = 1e11 Pa) on coarse section solves (4 cells across h0: the table is scaled
    to the exact K(0), and such walls hardly move)."""
    from fsi_knot.walls.segment import StraightSegment

    sc = Scene.paper("rectangular")
    soft = dataclasses.replace(sc.device, walls=Walls(model="compliant"))
    rigid = JunctionNetwork.build(sc.device, sc.fluid, M, M)
    stiff = Walls(model="compliant", E=1e11)
    segments = tuple(
        StraightSegment(
            sc.device.channel(s), stiff, sc.fluid, sc.device.channel(s).length - M, sc.device.membrane, s, cells=4
        )
        for s in ("upper", "lower")
    )
    return (
        sc,
        rigid,
        JunctionNetwork.build(soft, sc.fluid, M, M),
        dataclasses.replace(rigid, segments=segments),
    )


@pytest.mark.parametrize("dp", [3e3, 4e4, -2.5e4])
def test_every_segment_carries_the_network_flow(nets, dp):
    """Walking the chain with the network's ports, each compliant straight length, evaluated by its
    explicit flow integral (`StraightSegment.flow`, not the root finder the network uses), carries
    Q; the tubes and meshed parts take Q R; the drops add up to dp."""
    _, rigid, soft, _ = nets
    Ru, Rl = 3e10, 6e10
    n = soft.solve(dp, Ru, Rl)
    p0 = max(0.0, -dp)  # the lower port is at gauge 0 for the walls
    su, sl = soft.straight("upper"), soft.straight("lower")
    # from the outlet (gauge p0) upstream
    lo = p0 + n.lower_out
    seg_down_lower_in = lo
    t1 = p0 + n.Q * soft.R_tube  # the outlet tube
    assert float(sl.flow(seg_down_lower_in - t1, t1)) == pytest.approx(n.Q, rel=1e-9)
    assert n.lower_in - n.lower_out == pytest.approx(n.Q * Rl, rel=1e-12)
    assert n.upper_in - n.upper_out == pytest.approx(n.Q * Ru, rel=1e-12)
    up_in_gauge = p0 + n.upper_in
    inlet = p0 + dp
    assert float(su.flow(inlet - n.Q * soft.R_tube - up_in_gauge, up_in_gauge)) == pytest.approx(n.Q, rel=1e-9)
    # compliant walls open with pressure: more flow than rigid walls, same sign
    r = rigid.solve(dp, Ru, Rl)
    assert np.sign(n.Q) == np.sign(dp) and abs(n.Q) > abs(r.Q)


def test_stiff_walls_are_the_rigid_network(nets):
    _, rigid, _, stiff = nets
    for dp in (1e4, -4e4):
        assert stiff.solve(dp, 2e10, 9e10).Q == pytest.approx(rigid.solve(dp, 2e10, 9e10).Q, rel=1e-5)


def test_knot_path_with_compliant_walls(nets):
    """The one-unit path is the junction network; in a two-unit path every channel's drop is Q R,
    and with rigid walls the serial [1234] at dp is one unit at dp/2 exactly, while compliant
    walls carry more (the upstream unit's segments sit at the higher gauge pressure)."""
    _, rigid, soft, _ = nets
    R = {(0, "upper"): 2e10, (0, "lower"): 5e10}
    Q, (ports,) = KnotPath(Knot.parse("[12]"), soft).solve(3e4, R)
    ref = soft.solve(3e4, 2e10, 5e10)
    assert Q == pytest.approx(ref.Q, rel=1e-10) and ports.lower_in == pytest.approx(ref.lower_in, rel=1e-9)
    knot = Knot.parse("[1342]")
    R2 = {(u, s): 3e10 for u, s in knot.order}
    Q2, ports2 = KnotPath(knot, soft).solve(3e4, R2)
    for p in ports2:
        assert p.dp_upper == pytest.approx(Q2 * 3e10, rel=1e-10) and p.dp_lower == pytest.approx(Q2 * 3e10, rel=1e-10)
    serial = Knot.parse("[1234]")
    R4 = {(u, s): R[(0, s)] for u, s in serial.order}
    for net, compare in ((rigid, "equal"), (soft, "more")):
        Q4, _ = KnotPath(serial, net).solve(3e4, R4)
        half = net.solve(1.5e4, 2e10, 5e10).Q
        if compare == "equal":
            assert Q4 == pytest.approx(half, rel=1e-12)
        else:
            assert Q4 > 1.01 * half


# ---- an independent reference: the shallow-channel law in its small-deformation limit ---------
#: a 1 mm x 40 um slot in 5 mm of PDMS on each side (h0/w = 0.04, far from the side walls)
SLOT = dict(width=1e-3, height=40e-6, E=1.2e6, nu=0.5, slab=5e-3)
#: the slot model's gain over the law's at small opening, measured: +5.6 to +6.3 % of the gain at
#: h0/w = 0.04 (+3.1 % at 0.02: O(h0/w), the slot's own height and side walls; the segment
#: against the law: tests/walls/test_segment.py)
SLOT_GAIN_TOL = 0.08


@pytest.fixture(scope="module")
def slot_networks():
    """A junction network of two shallow slots with compliant walls (coarse section solves: 3
    cells across h0) and its rigid twin, with the elements of the chain for the reference."""
    from fsi_knot.fluid.duct import duct_resistance
    from fsi_knot.reduced.laws import tube_resistance
    from fsi_knot.walls.segment import StraightSegment

    ch = Channel(shape="rectangular", width=SLOT["width"], height=SLOT["height"], length=1e-2)
    walls = Walls(
        model="compliant",
        E=SLOT["E"],
        nu=SLOT["nu"],
        upper_thickness=SLOT["slab"],
        lower_thickness=SLOT["slab"],
        slab_width=2 * SLOT["slab"],
    )
    fluid = Fluid()
    segments = tuple(
        StraightSegment(ch, walls, fluid, ch.length - M, Membrane(), side, p_range=(-500.0, 4e3), cells=3)
        for side in ("upper", "lower")
    )
    Rt, Rs = tube_resistance(Tube(), fluid), duct_resistance(ch, fluid, ch.length - M)
    soft = JunctionNetwork(R_tube=Rt, R_straight_upper=Rs, R_straight_lower=Rs, segments=segments)
    rigid = JunctionNetwork(R_tube=Rt, R_straight_upper=Rs, R_straight_lower=Rs)
    return soft, rigid, Rs, fluid.viscosity, ch.length - M


def slit_chain_flow(channels, dp, R_tube, eta, L, compliant=True):
    """Q (m^3/s) of a chain of channels (their meshed resistances, in flow order), each a tube, a
    straight slot of length ``L``, the meshed part, a slot and a tube, under ``dp`` (Pa) with the
    downstream end at gauge 0: every slot by `fsi_knot.walls.reference.slit_channel_flow`
    (``compliant``) or by its rigid limit ``w h0^3 dp / (12 eta L)``; an independent solve
    (bracketed roots, no flux table)."""
    from fsi_knot.walls.reference import slit_channel_flow

    w, h, E, nu = SLOT["width"], SLOT["height"], SLOT["E"], SLOT["nu"]
    elements = [e for R in channels for e in (R_tube, "slot", R, "slot", R_tube)]
    if dp < 0:
        elements = elements[::-1]

    def inlet(Q):  # walk upstream from the outlet at gauge 0
        p = 0.0
        for e in reversed(elements):
            if e != "slot":
                p += Q * e
            elif compliant:
                p = brentq(lambda x: slit_channel_flow(x, p, w, h, L, eta, E, nu) - Q, p, p + 1e5, xtol=1e-12)
            else:
                p += Q * 12 * eta * L / (w * h**3)
        return p

    Q = brentq(lambda Q: inlet(Q) - abs(dp), 0.0, abs(dp) / sum(e for e in elements if e != "slot"), xtol=1e-30)
    return math.copysign(Q, dp)


@pytest.mark.parametrize("dp", [400.0, 1600.0, -1600.0])
def test_compliant_network_follows_the_shallow_channel_law(slot_networks, dp):
    """Small deformation (the law's centre opening k|dp| <= 5 % of h0, k = 2 (1 - nu^2) w / (E h0)):
    the compliant network's gain Q_compliant/Q_rigid - 1 is that of the same chain with every
    straight slot following the shallow-channel law, to O(h0/w): the network's gauge pressures
    (outlet at atmospheric, either flow direction) and its order of elements are what the law
    sees (the gain of a segment grows with the sum of its end pressures, so a segment given another
    gauge pressure changes it at first order)."""
    soft, rigid, Rs, eta, L = slot_networks
    Ru, Rl = 0.1 * Rs, 0.2 * Rs
    gain = soft.solve(dp, Ru, Rl).Q / rigid.solve(dp, Ru, Rl).Q - 1
    law = slit_chain_flow([Ru, Rl], dp, rigid.R_tube, eta, L) / slit_chain_flow(
        [Ru, Rl], dp, rigid.R_tube, eta, L, compliant=False
    )
    law -= 1
    assert 0.01 * abs(dp) / 1600 < law < 0.06  # small, and not negligible
    assert 0 < gain / law - 1 < SLOT_GAIN_TOL, (gain, law)


def test_compliant_knot_path_follows_the_shallow_channel_law(slot_networks):
    """The nested [1342] path of four slot channels against the law's chain, as above."""
    soft, rigid, Rs, eta, L = slot_networks
    knot = Knot.parse("[1342]")
    R = {(u, s): (0.1 if s == "upper" else 0.2) * Rs for u, s in knot.order}
    chain = [R[c] for c in knot.order]
    gain = KnotPath(knot, soft).solve(1600.0, R)[0] / KnotPath(knot, rigid).solve(1600.0, R)[0] - 1
    law = slit_chain_flow(chain, 1600.0, rigid.R_tube, eta, L) / slit_chain_flow(
        chain, 1600.0, rigid.R_tube, eta, L, compliant=False
    )
    assert 0 < gain / (law - 1) - 1 < SLOT_GAIN_TOL, (gain, law - 1)


def stored_walls_gain(shape: str, rung: str, dp: float) -> float:
    """Q_compliant / Q_rigid - 1 of the stored `make walls` run (archive/walls.h5) at ``dp``."""
    from fsi_knot.results.reader import open_results, read_curve

    Q = {}
    with open_results(ARCHIVE / "walls.h5") as f:
        for model in ("rigid", "compliant"):
            c = read_curve(f, f"paper_{shape}__walls.model={model}/k12/{rung}")
            (i,) = np.flatnonzero(c.dp == dp)
            assert c.converged[i]
            Q[model] = c.Q[i]
    return Q["compliant"] / Q["rigid"] - 1


def test_coupled_point_with_compliant_walls_carries_more(nets):
    """The rectangular junction at 12 kPa (lubrication L0), solved cold: compliant straight
    segments (``window = false``: the walls the stored sweep had) raise Q by the gain of the
    stored `make walls` sweep (12.8 %, docs/generated/measured.md) to 3 % of it (the sweep reached
    12 kPa from 8 kPa: the coupling tolerance separates the two)."""
    from fsi_knot.coupled.junction import CoupledJunction

    sc = nets[0]
    sc = sc.replace(numerics=dataclasses.replace(sc.numerics, fidelity="lubrication", level=0))
    soft = sc.replace(device=dataclasses.replace(sc.device, walls=Walls(model="compliant", window=False)))
    out = {}
    for s in (sc, soft):
        with CoupledJunction(s) as j:
            r = j.solve(12e3)
            assert r.converged
            out[s.device.walls.model] = r.Q
    stored = stored_walls_gain("rectangular", "lubrication_L0", 12e3)
    assert 0.1 < stored < 0.15
    assert out["compliant"] / out["rigid"] - 1 == pytest.approx(stored, rel=0.03)


def test_a_segments_outlet_end_stays_where_it_is_whichever_way_the_flow_runs(nets):
    """`StraightSegment.flow(dp, p_out)` and `drop(Q, p_out)`: ``p_out`` is the pressure at the
    segment's outlet end, downstream for a positive drop and upstream for a negative one (the
    flow then enters there): a negative drop to 20 kPa is the positive drop from 15 kPa with the
    flow reversed, not a drop whose downstream end is at 20 kPa."""
    seg = nets[2].straight("upper")
    back = float(seg.flow(-5e3, 20e3))
    assert back == pytest.approx(-float(seg.flow(5e3, 15e3)), rel=1e-12)
    assert back != pytest.approx(-float(seg.flow(5e3, 20e3)), rel=1e-3)  # the gauge matters
    assert seg.drop(back, 20e3) == pytest.approx(-5e3, rel=1e-9)


class _BoundedSegment:
    """A straight length whose drop is linear up to |Q| = Q_max and leaves its table beyond (as a
    `StraightSegment` does for a trial flow far too large)."""

    def __init__(self, R, Q_max):
        self.R, self.Q_max = R, Q_max

    def drop(self, Q, p):
        if abs(Q) > self.Q_max:
            raise InputError(f"Q = {Q:g} beyond the table")
        return Q * self.R


def test_a_chain_no_flow_matches_is_a_failed_solve():
    """Where the flow the drop asks for lies beyond a segment's table, the root of the chain is
    the table's edge (the walk jumps to inf there): a `SolverError` that the coupled point
    records (and the unsteady step retries), not a TypeError, and not an InputError (exit 2) an
    hour into a solve. The same drop within the table is solved."""
    Rt, Rs = 1e11, 2e11
    seg = _BoundedSegment(Rs, Q_max=1e-7)
    net = JunctionNetwork(R_tube=Rt, R_straight_upper=Rs, R_straight_lower=Rs, segments=(seg, seg))
    total = 4 * Rt + 4 * Rs + 3e10 + 6e10
    ok = net.solve(0.5e-7 * total, 3e10, 6e10)
    assert ok.Q == pytest.approx(0.5e-7, rel=1e-9)
    with pytest.raises(SolverError, match="no flow through the compliant-wall chain"):
        net.solve(2e-7 * total, 3e10, 6e10)


class _TabledSegment:
    """A straight length with a linear drop ``Q Rs`` and a table of gauge pressures [lo, hi], as a
    `StraightSegment`'s: an outlet pressure outside it, or an inlet pressure beyond it, is an
    `InputError` (a zero drop is not checked)."""

    def __init__(self, Rs, lo, hi):
        self.Rs = Rs
        self.table = type("Table", (), {"lo": lo, "hi": hi})()

    def drop(self, Q, p_out):
        if Q == 0:
            return 0.0
        if not self.table.lo <= p_out <= self.table.hi or not self.table.lo <= p_out + Q * self.Rs <= self.table.hi:
            raise InputError("beyond the table")
        return Q * self.Rs


@pytest.mark.parametrize("dp", [30e3, -30e3])
def test_a_chain_whose_offsets_take_small_flows_beyond_the_table_is_solved(dp):
    """A coupling iterate's channel laws ``Q R + c`` with a large offset in the channel the walk
    reaches first (the lower one, from the outlet): the flows of the right sign smaller than
    about a third of the root take the walk beyond the segments' table (below it for dp > 0,
    above it for dp < 0, whose walk starts at gauge |dp| and falls), while the root lies inside
    it. The chain is linear, so the root is known: ``Q = (dp - c_u - c_l)/(4 Rt + 4 Rs + R_u +
    R_l)``. The walk once called any excursion "+inf" for a positive trial flow and "-inf" for a
    negative one, which made the jump at Q = 0 the root ("Q = 0 takes a straight segment out of
    its table"): the failure of every halving of some unsteady steps (the conforming 32 kPa point,
    the rectifier's -40 kPa point). The excursion's sign is the pressure's. The network's rigid
    guess is made small (its straight lengths' R 100 times the segments'), inside the excursion.
    With the excursion at the root too, the solve fails."""
    Rt, Rs, R = 1e10, 1e10, 1e12
    seg = _TabledSegment(Rs, lo=-20e3, hi=100e3)
    net = JunctionNetwork(R_tube=Rt, R_straight_upper=100 * Rs, R_straight_lower=100 * Rs, segments=(seg, seg))
    cu, cl = (10e3, -30e3) if dp > 0 else (-60e3, 80e3)
    n = net.solve(dp, R, R, cu, cl)
    Q = (dp - cu - cl) / (4 * Rt + 4 * Rs + 2 * R)
    assert n.Q == pytest.approx(Q, rel=1e-9) and np.sign(n.Q) == np.sign(dp)
    assert n.dp_upper == pytest.approx(Q * R + cu, rel=1e-9) and n.dp_lower == pytest.approx(Q * R + cl, rel=1e-9)
    with pytest.raises(SolverError, match="no flow through the compliant-wall chain"):
        net.solve(dp, R, R, *((10e3, -60e3) if dp > 0 else (-60e3, 120e3)))


@pytest.mark.parametrize("dp", [3e3, 4e4, -2.5e4])
def test_the_projected_chain_is_the_chain_where_a_flow_serves_it(nets, dp):
    """`_project_chain` (the unsteady coupling's evaluation of iterates the chain cannot serve)
    clips nothing where `_solve_chain` has a solution: the same Q and port pressures, on the
    paper's compliant segments with affine channel laws of either sign of offset."""
    from fsi_knot.coupled.network import _project_chain, _solve_chain

    soft = nets[2]
    chain = [("upper", 3e10, 0.2 * dp), ("lower", 6e10, -0.1 * dp)]
    Q, ports = _solve_chain(soft, dp, chain)
    Qp, ports_p = _project_chain(soft, dp, chain)
    assert Qp == pytest.approx(Q, rel=1e-9)
    np.testing.assert_allclose(np.ravel(ports_p), np.ravel(ports), rtol=1e-9, atol=1e-6 * abs(dp))
    assert soft.solve(dp, 3e10, 6e10, 0.2 * dp, -0.1 * dp, project=True).exact


@pytest.mark.parametrize("dp", [30e3, -30e3])
def test_the_projected_chain_is_bounded_and_continuous_where_no_flow_serves_it(dp):
    """The lower channel's offset swept past the point where no flow keeps the chain inside its
    tables (the last case of the test above): `solve` fails there, with ``project`` it returns
    an evaluation marked inexact whose pressures stay inside the table (in the outlet-at-0
    gauge) and whose Q joins the exact branch without a jump (a coupled map the quasi-Newton
    iteration can take secants of). Where a flow serves, it is the solution, marked exact."""
    Rt, Rs, R = 1e10, 1e10, 1e12
    seg = _TabledSegment(Rs, lo=-20e3, hi=100e3)
    net = JunctionNetwork(R_tube=Rt, R_straight_upper=100 * Rs, R_straight_lower=100 * Rs, segments=(seg, seg))
    p0 = max(0.0, -dp)
    cu = 10e3 if dp > 0 else -60e3
    cls = np.linspace(-30e3, -60e3, 61) if dp > 0 else np.linspace(80e3, 120e3, 81)
    Qs, exact = [], []
    for cl in cls:
        n = net.solve(dp, R, R, cu, cl, project=True)
        try:
            ref = net.solve(dp, R, R, cu, cl)
        except SolverError:
            ref = None
        assert n.exact == (ref is not None)
        if ref is not None:
            assert n.Q == pytest.approx(ref.Q, rel=1e-9) and n.lower_in == pytest.approx(ref.lower_in, rel=1e-9)
        pressures = np.array([n.upper_in, n.upper_out, n.lower_in, n.lower_out]) + p0
        assert np.all(pressures >= -20e3 - 1e-6) and np.all(pressures <= 100e3 + 1e-6)
        Qs.append(n.Q)
        exact.append(n.exact)
    assert any(exact) and not all(exact)  # the sweep crosses the edge
    jumps = np.abs(np.diff(Qs))
    assert jumps.max() <= 3 * np.median(jumps[np.array(exact[1:]) & np.array(exact[:-1])])


def test_an_inexact_chain_is_never_a_converged_step():
    """`UnsteadyFluid.consistent`: a step whose last evaluation had the chain projected is not
    accepted whatever its channels say (they are not asked)."""
    from fsi_knot.coupled.network import PortPressures
    from fsi_knot.coupled.unsteady import UnsteadyFluid

    net = PortPressures(1e-7, 3e4, 2e4, 1e4, 0.0, exact=False)
    assert UnsteadyFluid.consistent(object(), net, {"upper": None, "lower": None}, 1e-6) is False
