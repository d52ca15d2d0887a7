"""The top rung, together: any fluid x membrane law x walls in one coupled point; each correction
switched off by its own parameter gives the rung without it (docs/models/coupling.md).

The compliant walls here include the 3D block round the window (`fsi_knot.walls.block`) on a
small device (4 mm wide block, 1.5 mm slabs), whose responses are computed once per session and
kept in a temporary cache."""

from __future__ import annotations

import dataclasses

import pytest
from conftest import paper_scene

from fsi_knot.core.params import Membrane, Walls

pytestmark = [pytest.mark.fem, pytest.mark.slow]

J = pytest.importorskip("fsi_knot.coupled.junction")

SMALL_BLOCK = dict(upper_thickness=1.5e-3, lower_thickness=1.5e-3, slab_width=4e-3)


@pytest.fixture(scope="module", autouse=True)
def block_cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("FSI_KNOT_CACHE", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()


def scene(
    fidelity="lubrication",
    model="neo-hookean",
    walls="compliant",
    E_walls=None,
    density=None,
    shape="conforming",
    **num,
):
    sc = paper_scene(shape, Membrane(model=model), fidelity=fidelity, level=0, **num)
    dev = dataclasses.replace(sc.device, walls=Walls(model=walls, E=E_walls, **SMALL_BLOCK))
    sc = sc.replace(device=dev)
    if density is not None:
        sc = sc.replace(fluid=dataclasses.replace(sc.fluid, density=density))
    return sc


def solve(sc, dps):
    with J.CoupledJunction(sc) as j:
        out = [j.solve(dp) for dp in dps]
    assert all(r.converged for r in out), [r.message for r in out]
    return out


def test_the_compliant_window_opens_the_junction():
    """Compliant walls round the window carry more than the straight segments' alone, and the
    straight segments' more than rigid walls (each wall that yields to the pressure widens a
    channel)."""
    dp = 20e3
    rigid = solve(scene(walls="rigid"), [dp])[0]
    segments = solve(_segments_only(), [dp])[0]
    window = solve(scene(), [dp])[0]
    assert rigid.Q < segments.Q < window.Q
    assert window.wall_max > 0 and segments.wall_max == 0


def _segments_only():
    sc = scene()
    return sc.replace(device=dataclasses.replace(sc.device, walls=dataclasses.replace(sc.device.walls, window=False)))


def test_stiff_walls_are_rigid_walls():
    """Walls a million times stiffer than PDMS: the combined point (neo-Hookean membrane,
    compliant segments and window) equals the rigid-walled one to 1e-6 (the walls move by p/E)."""
    dp = 20e3
    stiff = solve(scene(E_walls=1e12), [dp])[0]
    rigid = solve(scene(walls="rigid"), [dp])[0]
    assert stiff.Q == pytest.approx(rigid.Q, rel=1e-6)


def test_small_strain_neo_hookean_is_fvk():
    """At 10 Pa the strains are ~1e-5: the neo-Hookean combined point (compliant walls round the
    window included) is the FvK one to 1e-6."""
    nh = solve(scene(), [10.0])[0]
    fvk = solve(scene(model="fvk"), [10.0])[0]
    assert nh.Q == pytest.approx(fvk.Q, rel=1e-6)


@pytest.mark.slow
def test_without_inertia_navier_stokes_is_stokes():
    """Density 1e-6 of water's: the Navier–Stokes combined point (neo-Hookean, compliant walls
    round the window) equals the Stokes one to 1e-6 (the inertial correction is O(Re²))."""
    dp = 10e3
    ns = solve(scene(fidelity="navier-stokes", density=1e-3), [dp])[0]
    st = solve(scene(fidelity="stokes"), [dp])[0]
    assert ns.Q == pytest.approx(st.Q, rel=1e-6)


def test_reversal_mirrors_q_on_the_combined_rung():
    """The paper's junction has the same section in both channels: a half-turn about the window's
    diagonal swaps them and turns the forward flow into the reversed one. With rigid walls the
    device is invariant under it, and so is the neo-Hookean membrane: on the half-turn invariant
    mesh, Stokes + neo-Hookean reverses to the solver tolerance. The compliant block is not
    invariant: its top face is free and its bottom bonded to glass, so the pressurised channel
    opens more when it is the upper one (forward flow) than the lower one over the glass: Q(dp) >
    -Q(-dp), the walls' largest motion larger forward (measured 1.2e-3 in Q, 8.4 against 6.8 um at
    10 kPa). Walls loaded with the network's pressures (outlet at 0) instead of the gauge pressures
    (for dp < 0 the outlet is the pressurised end) were 2.8e-2 off, the other way."""
    dp = 10e3
    fwd, rev = solve(scene(fidelity="stokes", walls="rigid"), [dp, -dp])
    assert abs(fwd.Q + rev.Q) <= 1e-8 * fwd.Q
    fwd, rev = solve(scene(fidelity="stokes"), [dp, -dp])
    assert fwd.Q > -rev.Q > (1 - 3e-3) * fwd.Q
    assert fwd.wall_max > rev.wall_max > 0


def test_the_membrane_on_the_moving_flat_floor_converges():
    """The rectangular junction, Stokes/FvK, compliant walls: from 12 kPa on, the membrane lies on
    the lower channel's flat floor, which the block moves away by a sixth of the depth. The
    fluid's cells in the film left under it keep eps of their height (the column's gap), and the
    point converges (measured 6 iterations at 20 kPa, det J ratio 0.021). With the walls'
    extension lifted on the moved mesh (`fsi_knot.fluid.motion.WallExtension`) the film's cells
    folded (det J ratio -2.1) and the coupling stagnated at a residual of 8e-4."""
    eps = 0.02
    sc = scene(fidelity="stokes", model="fvk", shape="rectangular", substeps=0, eps_gap=eps)
    out = solve(sc, [12e3, 20e3])
    assert out[-1].contact_fraction > 0
    assert all(r.min_jacobian > 0.5 * eps for r in out)
