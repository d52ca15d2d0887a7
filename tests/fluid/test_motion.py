"""Mesh motion with compliant walls (fsi_knot/fluid/motion.py): the walls' harmonic extension
with the membrane's column map on top keeps every cell of the layered channel mesh valid while
the deflection keeps its gap to the moved floor."""

import numpy as np
import pytest

pytestmark = pytest.mark.fem

from fsi_knot.core.params import Channel
from fsi_knot.fem.compat import cell_geometry
from fsi_knot.fem.mesh import load_junction
from fsi_knot.fluid.motion import WallExtension, column_displacement
from geometry.crossing import WINDOW, JunctionGeometry

EPS = 0.02


@pytest.fixture(scope="module")
def lower():
    g = JunctionGeometry(upper_shape="conforming", lower_shape="conforming", level=0)
    ch = load_junction(g, layered=True).channel("lower")
    return ch, WallExtension(ch.mesh, ch.facet_tags, [ch.wall], [WINDOW]), Channel(shape="conforming")


def min_volume_ratio(mesh, x_ref, d) -> float:
    """min over cells of the moved tetrahedron's signed volume over its reference volume."""
    tdim = mesh.topology.dim
    dm = cell_geometry(mesh)[: mesh.topology.index_map(tdim).size_local]

    def vol(x):
        X = x[dm]
        return np.linalg.det(np.stack([X[:, k] - X[:, 0] for k in (1, 2, 3)], axis=1))

    return float(np.min(vol(x_ref + d) / vol(x_ref)))


def test_deflection_near_the_moved_floor_keeps_every_cell_valid(lower):
    """The floor sinks by up to 8 % of the depth under a narrow Gaussian bump (a quarter of the
    window wide; the block's motion at 40 kPa is of that order) while the membrane plane stays;
    the membrane deflects to its gap line at the moved floor, (1 - eps)(h + motion), everywhere.
    Every cell keeps a positive volume, at least about eps of its own (the column's remaining
    gap): measured 0.020 = eps. With the harmonic extension's own vertical component (not linear
    along the columns) cells fold: measured -0.028."""
    ch, ext, channel = lower
    x_ref = ch.mesh.geometry.x.copy()
    h0, w = channel.height, 0.96e-3

    def bump(p):
        return np.exp(-4 * ((p[:, 0] / (0.25 * w)) ** 2 + (p[:, 2] / (0.25 * w)) ** 2))

    P = ext.wall_points
    depth = channel.depth(P[:, 0])
    frac = np.divide(-P[:, 1], depth, out=np.zeros(len(depth)), where=depth > 0)
    walls = np.zeros_like(P)
    walls[:, 1] = -0.08 * h0 * bump(P) * np.clip(frac, 0, 1)  # the floor sinks, the plane stays

    d = ext(walls)
    motion = 0.08 * h0 * bump(x_ref)
    zeta = (1 - EPS) * (channel.depth(x_ref[:, 0]) + motion)
    d[:, 1] += column_displacement(x_ref, zeta, "lower", channel, EPS, motion)
    assert min_volume_ratio(ch.mesh, x_ref, d) > 0.3 * EPS


def test_extension_is_the_reference_one_whatever_the_mesh_moved_to(lower):
    """An affine displacement constant along the channel's axis (z; the ports take natural
    conditions) is harmonic, so the P1 extension of its boundary values is the displacement
    itself at every node (the column map keeps it: it is linear along the columns). It must stay
    so after the channel's mesh has moved, as it does between coupling iterations
    (`ChannelStokes.set_motion`): here squeezed to the gap line of the floor, eps of its depth
    left over the window. A lifting assembled on the moved mesh against the reference factors
    gave interior nodes an in-plane motion of 13 µm under walls moving by 1 µm, which depended
    on the previous iterate (measured: the rectangular [12] at 20 kPa, Stokes/FvK, compliant
    walls: det J ratio down to -4, Q by 10 % between iterates 1e-6 h0 apart; the coupling
    stagnated)."""
    ch, ext, channel = lower
    mesh = ch.mesh
    x_ref = mesh.geometry.x.copy()
    h0 = channel.height
    G = np.array([[1.0, 0.5, 0.0], [0.2, -0.8, 0.0], [-0.6, 0.1, 0.0]]) * 2e-3  # gradient, 1/m
    t = np.array([0.3, -0.5, 0.2]) * 1e-6

    def affine(p):
        return p @ G.T + t

    exact = affine(x_ref)
    fresh = ext(affine(ext.wall_points))
    assert np.max(np.abs(fresh - exact)) < 1e-9 * h0

    # the membrane at its gap line over the whole lower channel (the floor stays)
    zeta = (1 - EPS) * channel.depth(x_ref[:, 0])
    try:
        mesh.geometry.x[:, 1] = x_ref[:, 1] + column_displacement(x_ref, zeta, "lower", channel, EPS)
        moved = ext(affine(ext.wall_points))
    finally:
        mesh.geometry.x[:] = x_ref
    assert np.max(np.abs(moved - exact)) < 1e-9 * h0
