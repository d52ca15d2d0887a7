"""Mesh motion of the channels: an algebraic column map with the membrane, and a harmonic
extension of the compliant walls' displacement (`WallExtension`).

The membrane at ``y = 0`` moves to ``y = -zeta(x, z)`` (zeta > 0 into the lower channel). Each
channel's nodes move vertically, linearly between the membrane and the opposite wall, which stays:

    lower channel (-h_l(x) <= y <= 0):  dy = -zeta (1 + y / h_l(x))
    upper channel (0 <= y <= h_u(z)):   dy = -zeta (1 - y / h_u(z))

With ``zeta < h_l`` (the membrane keeps a gap) ``∂y'/∂y = 1 - zeta/h_l > 0``: the map is
invertible. On the layered meshes of `geometry.layered` every cell stays valid (its volume is a
vertical edge length times its footprint area); on unstructured gmsh meshes cells can still fold
where zeta varies steeply across a flat cell (at the clamped window edges near closure), which
`ChannelStokes.min_jacobian_ratio` detects and the junction reports as a failed point.
The membrane's P2 deflection respects the gap bound at its own nodes only (between nodes it can
overshoot by a fraction of the gap), so the deflection seen by the map is clipped to the same
admissible gap ``eps_gap h`` at every fluid node.
"""

from __future__ import annotations

import numpy as np

from ..core.params import Channel
from ..fem.compat import (
    PETSc,
    assemble_matrix_into,
    dof_coordinates,
    dolfinx,
    petsc_vec,
    set_bc,
    ufl,
    vector_space,
)
from ..fem.transfer import match_points


def admissible(zeta: np.ndarray, depth: np.ndarray, side: str, eps_gap: float) -> np.ndarray:
    """Clip the deflection so that the ``side`` channel keeps at least ``eps_gap`` of its depth open."""
    if side == "lower":
        return np.minimum(zeta, (1.0 - eps_gap) * depth)
    return np.maximum(zeta, -(1.0 - eps_gap) * depth)


def column_displacement(
    x: np.ndarray, zeta: np.ndarray, side: str, channel: Channel, eps_gap: float = 0.0, motion=0.0
) -> np.ndarray:
    """Vertical displacement (m) of nodes ``x`` (n, 3) of the ``side`` channel for deflection ``zeta`` (n,).

    ``motion``: the far wall's own motion away from the membrane plane in each node's column (m;
    compliant walls, moved by `WallExtension`); the deflection is clipped at the gap line of the
    moved wall, ``(1 - eps_gap)(h + motion)``, the membrane's own (`fsi_knot.membrane.contact`).
    """
    if side == "lower":
        d = channel.depth(x[:, 0])
        frac = np.divide(-x[:, 1], d, out=np.zeros(len(x)), where=d > 0)  # 0 at membrane, 1 at floor
    else:
        d = channel.depth(x[:, 2])
        frac = np.divide(x[:, 1], d, out=np.zeros(len(x)), where=d > 0)  # 0 at membrane, 1 at roof
    return -admissible(zeta, d + motion, side, eps_gap) * (1.0 - np.clip(frac, 0.0, 1.0))


class WallExtension:
    """The displacement of a channel's walls carried into its mesh: a harmonic extension.

    ``-Δd = 0`` (each component, P1 on the channel's linear mesh) with ``d`` given on the facets
    of ``wall_tags`` (the compliant walls) and of ``fixed_tags`` (the window, whose plane moves
    with the membrane's clamped edges; the membrane's deflection from it is the column map's, on
    top) and natural conditions on the ports (whose sections deform with the walls). Assembled
    and LU-factorised once; each call is one solve.
    How the interior moves does not change the flow's solution on the moved boundary, only the
    cells' quality; walls move by micrometres against cells of tens of micrometres.

    Parameters
    ----------
    mesh, facet_tags : the channel mesh (P1 geometry) and its facet tags.
    wall_tags, fixed_tags : facet tags of the walls and of the window.
    """

    def __init__(self, mesh, facet_tags, wall_tags, fixed_tags):
        fdim = mesh.topology.dim - 1
        V = self.V = vector_space(mesh, "Lagrange", 1, dim=3)
        u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        a = ufl.inner(ufl.grad(u), ufl.grad(v)) * ufl.dx
        fixed = np.concatenate([facet_tags.find(int(t)) for t in fixed_tags]).astype(np.int32)
        walls = np.concatenate([facet_tags.find(int(t)) for t in wall_tags]).astype(np.int32)
        dofs_fixed = dolfinx.fem.locate_dofs_topological(V, fdim, fixed)
        dofs_walls = dolfinx.fem.locate_dofs_topological(V, fdim, walls)
        # one Dirichlet condition on the window's and the walls' dofs (the window's edges are both)
        self._dofs = np.unique(np.concatenate([dofs_fixed, dofs_walls])).astype(np.int32)
        self._g = dolfinx.fem.Function(V)
        self.bcs = [dolfinx.fem.dirichletbc(self._g, self._dofs)]
        x = dof_coordinates(V)  # also at dofs no local cell touches (a parallel submesh)
        #: reference coordinates of the window's and the walls' dofs, where `__call__` takes the
        #: boundary's displacement
        self.wall_points = x[self._dofs].copy()
        idx = match_points(mesh.geometry.x, x, 1e-9 * float(np.ptp(x, axis=0).max()))
        if np.any(idx < 0):
            raise RuntimeError("wall extension: the P1 dofs are not the mesh's geometry nodes")
        self._node_dof = idx
        self._columns = self._column_map(mesh)
        # both on the geometry at construction (the reference): the channel's mesh moves later
        # (`ChannelStokes.set_motion`), and a lifting assembled on the moved mesh against the
        # reference factors made the extension depend on the previous motion (see `__call__`)
        self._a = dolfinx.fem.form(a)
        self._A = dolfinx.fem.petsc.create_matrix(self._a)
        assemble_matrix_into(self._A, self._a, self.bcs)
        self._K = dolfinx.fem.petsc.create_matrix(self._a)  # without the conditions: the lifting
        assemble_matrix_into(self._K, self._a, [])
        self._b = self._K.createVecLeft()
        self._d = dolfinx.fem.Function(V)
        self._ksp = PETSc.KSP().create(mesh.comm)
        self._ksp.setOperators(self._A)
        self._ksp.setType("preonly")
        self._ksp.getPC().setType("lu")
        self._ksp.getPC().setFactorSolverType("mumps")

    def __call__(self, wall_values: np.ndarray) -> np.ndarray:
        """Displacement (m, (n, 3)) of the mesh's geometry nodes (local order of
        ``mesh.geometry.x``) for the boundary's displacement at `wall_points` (m, (n_w, 3)).

        On a layered mesh (nodes in vertical columns, `geometry.layered`) the vertical component
        is linear along each column between its ends' values (the boundary's), so that the column
        map of the membrane on top (`column_displacement`, linear in the same columns) keeps every
        cell valid while the deflection keeps a gap to the moved wall: the harmonic extension's
        own vertical component is not linear in the column, and near closure (a gap of
        ``eps_gap`` of the depth) its curvature folded cells (measured: det J/det J_ref down to
        -3000 at 24 kPa, conforming, compliant walls round the window).

        The extension is harmonic on the reference geometry, whatever the mesh's current one:
        the lifting ``-K g`` takes the Laplacian ``K`` assembled at construction, as the factors
        do. (Assembled on the moved mesh, it made the result depend on the previous motion: near
        closure, where the moved cells are compressed to ``eps_gap`` of their height, the in-plane
        motion of the nodes inside grew to 13 µm under walls moving by 1 µm, and the cells folded
        from one coupling iteration to the next: the rectangular [12] at 20 kPa, Stokes/FvK,
        compliant walls, det J ratio to -4, Q by 10 % between iterates 1e-6 h0 apart.)"""
        g = self._g.x.array.reshape(-1, 3)
        g[:] = 0.0
        g[self._dofs] = wall_values
        self._K.mult(petsc_vec(self._g), self._b)
        self._b.scale(-1.0)
        set_bc(self._b, self.bcs)
        self._ksp.solve(self._b, petsc_vec(self._d))
        self._d.x.scatter_forward()
        d = self._d.x.array.reshape(-1, 3)[self._node_dof].copy()
        if self._columns is not None:
            top, bottom, s = self._columns
            dy = np.concatenate(self._comm.allgather(d[:, 1]))
            d[:, 1] = (1.0 - s) * dy[top] + s * dy[bottom]
        return d

    def _column_map(self, mesh):
        """(index of each local node's column top and bottom in the gathered node list, its
        fraction of the way down), or None when the nodes do not stand in vertical columns."""
        x = mesh.geometry.x
        self._comm = mesh.comm
        parts = mesh.comm.allgather(x)
        xg = np.concatenate(parts)
        scale = float(np.ptp(xg, axis=0).max())
        keys = np.round(xg[:, [0, 2]] / (1e-9 * scale)).astype(np.int64)
        _, col = np.unique(keys, axis=0, return_inverse=True)
        col = col.ravel()
        order = np.lexsort((xg[:, 1], col))  # by column, then upwards
        first = np.r_[True, col[order][1:] != col[order][:-1]]
        start = np.flatnonzero(first)
        stop = np.r_[start[1:], len(order)]
        bottom_of, top_of = np.empty(col.max() + 1, int), np.empty(col.max() + 1, int)
        bottom_of[col[order[start]]], top_of[col[order[stop - 1]]] = order[start], order[stop - 1]
        n_local = len(x)
        offset = sum(len(a) for a in parts[: mesh.comm.rank])
        mine = col[offset : offset + n_local]
        top, bottom = top_of[mine], bottom_of[mine]
        height = xg[top, 1] - xg[bottom, 1]
        if np.mean(height > 1e-9 * scale) < 0.5:
            return None  # not a layered mesh: most nodes alone in their column
        s = np.divide(xg[top, 1] - x[:, 1], height, out=np.zeros(n_local), where=height > 1e-9 * scale)
        return top, bottom, s

    def destroy(self) -> None:
        """Free the PETSc objects now."""
        for name in ("_ksp", "_A", "_K", "_b"):
            obj = getattr(self, name, None)
            if obj is not None:
                obj.destroy()
                setattr(self, name, None)
