"""Straight segments with rigid and compliant walls (docs/models/walls.md)."""

import dataclasses

import numpy as np
import pytest

pytestmark = pytest.mark.fem

pytest.importorskip("gmsh")
from fsi_knot.core.errors import InputError
from fsi_knot.core.params import Channel, Fluid, Membrane, Walls
from fsi_knot.core.scene import Scene
from fsi_knot.fluid.duct import duct_resistance
from fsi_knot.walls.reference import gervais_flow, slit_channel_flow
from fsi_knot.walls.section import CompliantSection
from fsi_knot.walls.segment import FluxTable, StraightSegment, segment_drop, segment_flow

COMPLIANT = Walls(model="compliant")


@pytest.mark.parametrize("shape", ["conforming", "rectangular"])
def test_rigid_walls_are_the_exact_linear_duct(shape):
    sc = Scene.paper(shape)
    seg = StraightSegment.of_scene(sc)
    R = duct_resistance(sc.device.upper, sc.fluid)
    assert seg.table is None and seg.resistance == R
    for Q in (1e-9, -3e-9, 0.0):
        assert seg.drop(Q, p_out=5e3) == Q * R
    assert np.all(seg.flow(np.array([2e3, -40e3])) == np.array([2e3, -40e3]) / R)
    assert segment_drop(1e-9, 0.0, 0.02, sc.device.upper, Walls()) == pytest.approx(1e-9 * 2 * R, abs=0)


@pytest.fixture(scope="module")
def rectangular():
    return StraightSegment(Channel(shape="rectangular"), COMPLIANT)


def test_drop_and_flow_are_inverse_and_monotone(rectangular):
    seg = rectangular
    assert seg.table.error < 1e-8  # the interpolation error of K(p) at the check points
    dp = np.array([-15e3, -2e3, 1e3, 10e3, 40e3])
    for p_out in (0.0, 20e3):
        Q = seg.flow(dp, p_out)
        assert np.all(np.diff(Q) > 0) and np.all(np.sign(Q) == np.sign(dp))
        back = np.array([seg.drop(q, p_out) for q in Q])
        assert np.max(np.abs(back / dp - 1)) < 1e-10
    # compliant walls carry more flow than rigid ones for a positive channel pressure, and the
    # same drop carries more at a higher outlet pressure (wider channel)
    rigid = StraightSegment(Channel(shape="rectangular"))
    assert seg.flow(10e3) > rigid.flow(10e3) and seg.flow(10e3, 20e3) > seg.flow(10e3, 0.0)
    # dΔp/dQ = η L / K(p_in), against a finite difference of drop
    Q = seg.flow(20e3)
    fd = (seg.drop(Q * (1 + 1e-6)) - seg.drop(Q * (1 - 1e-6))) / (2e-6 * Q)
    assert seg.slope(Q) / fd == pytest.approx(1, abs=1e-6)
    assert segment_flow(10e3, 0.0, seg.length, seg.channel, COMPLIANT) == seg.flow(10e3)


def test_outside_the_table_is_an_input_error(rectangular):
    with pytest.raises(InputError, match="outside the compliant-wall table"):
        rectangular.flow(200e3)
    with pytest.raises(InputError, match="beyond the compliant-wall table"):
        rectangular.drop(1e-5)


def test_stiff_walls_tend_to_rigid():
    """E = 1e12 Pa: the compliant segment is the rigid one to 1e-6 (the table is scaled to K(0) exact)."""
    ch = Channel(shape="conforming")
    seg = StraightSegment(ch, Walls(model="compliant", E=1e12))
    assert seg.flow(40e3) * StraightSegment(ch).resistance / 40e3 == pytest.approx(1, abs=1e-6)


def test_the_walls_modulus_defaults_to_the_membranes():
    """One source of defaults: a membrane of half the modulus (no slab E given) halves the slab's.
    Linear elasticity moves the walls by p/E, so K_soft(p) = K(2p) and Q_soft(Δp) = Q(2Δp)/2 on
    the same mesh, to the interpolation of the two tables."""
    ch = Channel(shape="conforming")
    soft = StraightSegment(ch, COMPLIANT, membrane=Membrane(E=0.6e6))
    default = StraightSegment(ch, COMPLIANT)
    assert soft.flow(10e3) / (default.flow(20e3) / 2) == pytest.approx(1, abs=1e-7)  # 3e-9: the tables
    assert soft.flow(10e3) > default.flow(10e3)


def shallow_ratios(height: float, betas, cells: int = 3):
    """Q_compliant / Q_rigid of a 1 mm wide rectangular slot of ``height`` in a 20 mm PDMS block,
    at the drops that open the slit law's centre by ``beta h0``, and the same ratio of the law."""
    w, E, nu, eta, L = 1e-3, 1.2e6, 0.5, 1e-3, 1e-2
    k = 2 * (1 - nu**2) * w / (E * height)
    sec = CompliantSection("rectangular", w, height, E, nu, 10e-3, 10e-3, 20e-3, "floor", cells_across=cells)
    try:
        K0 = sec.flux_factor(0.0)
        table = FluxTable.build(sec.flux_factor, 0.0, max(betas) / k, nodes=5)
    finally:
        sec.destroy()
    dp = np.array(betas) / k
    fe = table.P(dp) / (K0 * dp)
    law = slit_channel_flow(dp, 0.0, w, height, L, eta, E, nu) / (w * height**3 * dp / (12 * eta * L))
    return fe, law, k


def check_against_the_law(h_coarse: float, cells: int, measured: str):
    """At openings up to 60 % of h0 (the flow doubles) the relative difference d of Q/Q_rigid from
    the law is positive, below 3.5 % at h0/w = h_coarse/w, and nearly halves with h0/w."""
    betas = (0.1, 0.3, 0.6)
    fe1, law, _ = shallow_ratios(h_coarse, betas, cells)
    fe2, law2, k = shallow_ratios(h_coarse / 2, betas, cells)
    d1, d2 = fe1 / law - 1, fe2 / law2 - 1
    assert np.all(d1 > 0) and np.all(d2 > 0), measured
    assert d1[-1] < 0.035 and d2[-1] < 0.02, measured
    assert np.all(np.abs(d1 / d2 - 1.8) < 0.2), measured
    assert law[-1] > 1.9  # the range tested is strongly nonlinear
    return law2, k


def test_shallow_slot_follows_the_deformable_channel_law():
    """The published law for a shallow channel in thick PDMS (Christov et al. 2018's lubrication
    relation with the slit opening as the wall displacement; quartic in the pressures, as Gervais
    et al. 2006) is the limit h0/w -> 0 of this model: the difference is O(h0/w) (the slot's own
    height and side walls). h0/w = 0.04 and 0.02: d = 0.031 and 0.017 at 60 % opening."""
    law2, k = check_against_the_law(40e-6, 3, "measured d(0.6) 0.0311, 0.0170")
    # Gervais et al.'s uniform-height law with the slit's mean opening (π/4 of the centre's) is
    # within 5 % of the profile law here
    h, dp = 20e-6, 0.6 / k
    g = gervais_flow(dp, 0.0, 1e-3, h, 1e-2, 1e-3, np.pi / 4 * k) / (1e-3 * h**3 * dp / (12e-3 * 1e-2))
    assert abs(g / law2[-1] - 1) < 0.05


@pytest.mark.slow
def test_shallow_slot_follows_the_law_finer():
    """The same at h0/w = 0.02 and 0.01, 4 cells across the slot: d = 0.017 and 0.0095."""
    check_against_the_law(20e-6, 4, "measured d(0.6) 0.0172, 0.0095")


def test_scene_segments_of_both_sides(make_scene):
    sc = make_scene("conforming")
    sc = sc.replace(device=dataclasses.replace(sc.device, walls=COMPLIANT))
    up, low = StraightSegment.of_scene(sc, "upper"), StraightSegment.of_scene(sc, "lower")
    # the two sides differ only by where the glass is (under the floor or under the roof): slightly
    assert low.flow(40e3) / up.flow(40e3) == pytest.approx(1, abs=2e-3)
    assert up.flow(40e3) / StraightSegment.of_scene(make_scene("conforming")).flow(40e3) > 1.2
    with pytest.raises(InputError, match="side"):
        StraightSegment.of_scene(sc, "middle")
    assert Fluid().viscosity == up.fluid.viscosity


def test_departure_pressure(rectangular):
    """The drop where the compliant flow first differs from the rigid one by a budget."""
    seg = rectangular
    p1, p2 = seg.departure(0.01), seg.departure(0.02)
    assert 0 < p1 < p2 < 40e3
    assert seg.flow(p1) * seg.resistance / p1 == pytest.approx(1.01, abs=1e-8)
    assert StraightSegment(seg.channel).departure() == float("inf")
    # the 1 % drop of the paper rectangle, as p w / (E h0) (0.0049 measured; conforming 0.0042)
    assert 0.003 < p1 * seg.channel.width / (1.2e6 * seg.channel.height) < 0.007


@pytest.mark.slow
@pytest.mark.parametrize("shape, order", [("conforming", 1.5), ("rectangular", 0.8)])
def test_segment_ratio_converges_under_refinement(shape, order):
    """Q_compliant/Q_rigid at 40 kPa on 8, 12, 16 cells across converges monotonically, observed
    order > 1.5 (conforming; 2.0 measured) and > 0.8 (rectangular, 1.0 measured: the slab's
    re-entrant 270° corners at the rectangle's floor make the stress singular, r^-0.46); the
    Richardson estimate of the default's (12 cells) error is below 2e-3."""
    ch = Channel(shape=shape)
    r = np.array([StraightSegment(ch, COMPLIANT, cells=n).flow(40e3) for n in (8, 12, 16)])
    r = r * StraightSegment(ch).resistance / 40e3
    d1, d2 = r[1] - r[0], r[2] - r[1]
    assert abs(r[2] / r[1] - 1) < 1e-3 and d1 * d2 > 0
    # observed order q of an error C h^q, h = 1/n: d1/d2 = (8^-q - 12^-q) / (12^-q - 16^-q)
    from scipy.optimize import brentq

    q = brentq(lambda q: (8.0**-q - 12.0**-q) / (12.0**-q - 16.0**-q) - d1 / d2, 0.1, 10)
    assert q > order, (r, q)
    assert abs(d2 / ((12 / 16) ** -q - 1) + d2) / r[1] < 2e-3


def test_the_docs_segment_table_is_the_models():
    """docs/models/walls.md, "Measured": every row of the segment table (Q rigid, Q compliant and
    their ratio for the paper's upper channels at 2-40 kPa, 1 cm, outlet at 0) and the drops where
    Q first differs by 1 / 2 / 5 %, as pressures and as wall numbers, are what the segment model
    gives to the printed digits (the page's numbers are typed: this keeps them the code's)."""
    import re
    from pathlib import Path

    from fsi_knot.core.units import convert

    text = (Path(__file__).resolve().parents[2] / "docs" / "models" / "walls.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| (conforming|rectangular)[^|]* \| (\d+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|$", text, re.M)
    assert len(rows) == 8
    segs, E = {}, {}
    for shape in ("conforming", "rectangular"):
        sc = Scene.paper(shape)
        soft = sc.replace(device=dataclasses.replace(sc.device, walls=COMPLIANT))
        segs[shape] = StraightSegment.of_scene(sc, "upper"), StraightSegment.of_scene(soft, "upper")
        E[shape] = soft.device.walls.elastic(soft.device.membrane)[0]

    def printed(cell: str, value: float) -> bool:  # ``value`` rounded to the digits printed is ``cell``
        decimals = len(cell.partition(".")[2])
        return abs(float(cell) - value) <= 0.5 * 10.0**-decimals * (1 + 1e-9)

    for shape, dp, q_rigid, q_soft, ratio in rows:
        rigid, soft = segs[shape]
        qr, qs = (float(convert(s.flow(float(dp) * 1e3), "ml/min")) for s in (rigid, soft))
        assert printed(q_rigid, qr) and printed(q_soft, qs) and printed(ratio, qs / qr), (shape, dp)
    onset = {s: [segs[s][1].departure(b) for b in (0.01, 0.02, 0.05)] for s in segs}
    flat = " ".join(text.split())
    c, r = ([f"{p / 1e3:#.3g}" for p in onset[s]] for s in ("conforming", "rectangular"))
    r[0] = f"{onset['rectangular'][0] / 1e3:#.2g}"
    assert f"**{c[0]} kPa** (conforming) and **{r[0]} kPa** (rectangular)" in flat
    assert f"by 2 % at {c[1]} and {r[1]} kPa, by 5 % at {c[2]} and {r[2]} kPa." in flat
    x = {
        s: " / ".join(f"{p * segs[s][1].channel.width / (E[s] * segs[s][1].channel.height):.2g}" for p in onset[s])
        for s in segs
    }
    assert f"thresholds are {x['conforming']} (conforming) and {x['rectangular']} (rectangular)" in flat
