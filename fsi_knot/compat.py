"""The one place that knows the dolfinx version (Debian's 0.5.2).

Everything else imports dolfinx-facing helpers from here, so a move to a newer dolfinx
(``functionspace``, ``basix.ufl.element``, ``bb_tree``, ...) touches this module only.
Importing it on a machine without the FEniCSx stack raises one clear `MissingDependency`.
"""
from __future__ import annotations

import logging
import sys

import numpy as np

from .errors import missing

try:  # the Debian FEniCSx stack; not pip-installable here
    import petsc4py
    if "petsc4py.PETSc" not in sys.modules:
        # PETSc's own signal handlers turn a closed pipe (`fsi-knot ... | head`) into an MPI abort
        petsc4py.init(["fsi-knot", "-no_signal_handler"])
    import dolfinx
    import dolfinx.fem
    import dolfinx.fem.petsc
    import dolfinx.geometry
    import dolfinx.io
    import dolfinx.mesh
    import ufl
    from dolfinx.io import gmshio  # must be imported explicitly in 0.5.2
    from mpi4py import MPI
    from petsc4py import PETSc
except ImportError as exc:  # pragma: no cover - exercised only on machines without the stack
    raise missing("dolfinx/petsc4py (the FEniCSx stack)", exc) from exc

DOLFINX_VERSION = dolfinx.__version__


def _quiet_jit(record: logging.LogRecord) -> bool:
    """ffcx 0.5 compiles forms with cffi ``verbose=True``: drop its INFO lines on the root logger."""
    return not (record.name == "root" and record.levelno <= logging.INFO)


logging.getLogger().addFilter(_quiet_jit)

__all__ = ["dolfinx", "ufl", "MPI", "PETSc", "gmshio", "DOLFINX_VERSION", "function_space",
           "vector_space", "mixed_space", "model_to_mesh", "create_submesh", "meshtags",
           "eval_at_points", "cell_diameter_dg0", "versions"]


def function_space(mesh, family: str = "Lagrange", degree: int = 1):
    """Scalar Lagrange (or other family) space on ``mesh``."""
    return dolfinx.fem.FunctionSpace(mesh, (family, degree))


def vector_space(mesh, family: str = "Lagrange", degree: int = 1, dim: int | None = None):
    """Vector-valued space with ``dim`` components (default: geometric dimension)."""
    el = ufl.VectorElement(family, mesh.ufl_cell(), degree, dim=dim)
    return dolfinx.fem.FunctionSpace(mesh, el)


def mixed_space(mesh, *elements):
    """Mixed space from (family, degree, shape) triples; shape None = scalar, int = vector dim."""
    els = []
    for family, degree, shape in elements:
        if shape is None:
            els.append(ufl.FiniteElement(family, mesh.ufl_cell(), degree))
        else:
            els.append(ufl.VectorElement(family, mesh.ufl_cell(), degree, dim=shape))
    return dolfinx.fem.FunctionSpace(mesh, ufl.MixedElement(els))


def free_petsc_garbage(comm) -> None:
    """Destroy the PETSc objects whose Python wrappers were collected on ``comm`` (collective).

    petsc4py 3.18 destroys no object when its wrapper goes, not even a serial one: it stashes it
    for a collective `PETSc.garbage_cleanup` (3.20 destroys serial ones at once). Without this
    call every temporary matrix or vector stays allocated; a level-3 Stokes point grew by 4 GB.
    """
    cleanup = getattr(PETSc, "garbage_cleanup", None)
    if cleanup is not None:
        cleanup(comm)


def assemble_matrix_into(A, a, bcs, diagonal: float = 1.0) -> None:
    """Reassemble the compiled form ``a`` into the existing matrix ``A`` (Dirichlet rows get ``diagonal``)."""
    A.zeroEntries()
    dolfinx.fem.petsc.assemble_matrix(A, a, bcs=bcs, diagonal=diagonal)
    A.assemble()


def assemble_rhs_into(b, L, a, bcs) -> None:
    """Reassemble ``L`` into the existing vector ``b``, lifted by ``a`` (None: no lifting) and with
    ``bcs`` set."""
    with b.localForm() as loc:
        loc.set(0.0)
    dolfinx.fem.petsc.assemble_vector(b, L)
    if a is not None:
        dolfinx.fem.petsc.apply_lifting(b, [a], bcs=[bcs])
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    dolfinx.fem.petsc.set_bc(b, bcs)


def cell_dofs(V) -> np.ndarray:
    """Flat array of the dofs of every local cell of ``V`` (a subspace numbers them as its parent)."""
    return V.dofmap.list.array


def owned_from_cells(V, dofs: np.ndarray, values: np.ndarray, fill: float) -> np.ndarray:
    """Values at the owned dofs of ``V`` (local numbering), given at the local dofs ``dofs``.

    Every rank sends what its cells know to the owners: on a parallel submesh a rank can own
    dofs that none of its own cells touch. Unset dofs get ``fill``.
    """
    im = V.dofmap.index_map
    v = PETSc.Vec().createMPI((im.size_local, im.size_global), comm=V.mesh.comm)
    v.set(fill)
    v.setValues(im.local_to_global(np.asarray(dofs, dtype=np.int32)).astype(PETSc.IntType),
                np.asarray(values, dtype=float), addv=PETSc.InsertMode.INSERT_VALUES)
    v.assemblyBegin()
    v.assemblyEnd()
    out = v.array.copy()
    v.destroy()
    return out


def model_to_mesh(model, comm=MPI.COMM_WORLD, rank: int = 0, gdim: int = 3):
    """gmsh model -> (mesh, cell_tags, facet_tags)."""
    return gmshio.model_to_mesh(model, comm, rank, gdim=gdim)


def create_submesh(mesh, dim: int, entities):
    """Submesh of entities of dimension ``dim``: (submesh, entity_map, vertex_map, geom_map)."""
    return dolfinx.mesh.create_submesh(mesh, dim, np.asarray(entities, dtype=np.int32))


def meshtags(mesh, dim: int, indices, values):
    """MeshTags with indices sorted (dolfinx requires it)."""
    indices = np.asarray(indices, dtype=np.int32)
    values = np.asarray(values, dtype=np.int32)
    order = np.argsort(indices)
    return dolfinx.mesh.meshtags(mesh, dim, indices[order], values[order])


def eval_at_points(u, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate ``u`` at ``points`` (n, 3) on this process.

    Returns (values (n, value_size), found (n,) bool). Points outside the local part of the mesh
    get NaN and found = False; callers reduce across processes when the mesh is distributed.
    """
    mesh = u.function_space.mesh
    points = np.ascontiguousarray(points, dtype=np.float64)
    tree = dolfinx.geometry.BoundingBoxTree(mesh, mesh.topology.dim)
    candidates = dolfinx.geometry.compute_collisions(tree, points)
    colliding = dolfinx.geometry.compute_colliding_cells(mesh, candidates, points)
    vs = u.function_space.element.value_size if hasattr(u.function_space.element, "value_size") else 1
    out = np.full((points.shape[0], vs), np.nan)
    found = np.zeros(points.shape[0], dtype=bool)
    idx, cells = [], []
    for i in range(points.shape[0]):
        links = colliding.links(i)
        if len(links):
            idx.append(i)
            cells.append(links[0])
    if idx:
        vals = u.eval(points[idx], np.asarray(cells, dtype=np.int32))
        out[idx] = np.asarray(vals).reshape(len(idx), -1)
        found[idx] = True
    return out, found


def cell_diameter_dg0(mesh):
    """UFL cell diameter (used by interior-penalty forms)."""
    return ufl.CellDiameter(mesh)


def versions() -> dict[str, str]:
    """Versions of the numerical stack, for provenance."""
    return {"dolfinx": DOLFINX_VERSION,
            "petsc": ".".join(str(v) for v in PETSc.Sys.getVersion()),
            "mpi": MPI.Get_library_version().replace("\x00", "").splitlines()[0].strip()}


def mesh_from_arrays(comm, points, cells, cell_values=None, facets=None, facet_values=None):
    """P1 simplex mesh with cell and facet MeshTags from plain arrays (as gmshio does in 0.5.2).

    ``points`` (n, gdim) and ``cells`` (m, tdim + 1) / ``facets`` (k, tdim), indices into
    ``points``. On a communicator of several ranks, the data may sit on one rank (the others pass
    empty arrays with the right number of columns); on COMM_SELF each rank passes its own copy.
    Missing values give all-zero cell tags / empty facet tags. Returns (mesh, cell_tags, facet_tags).
    """
    from dolfinx import cpp as _cpp
    points = np.ascontiguousarray(points, dtype=np.float64)
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    gdim, tdim = points.shape[1], cells.shape[1] - 1
    cell = ufl.Cell({1: "interval", 2: "triangle", 3: "tetrahedron"}[tdim], geometric_dimension=gdim)
    mesh = dolfinx.mesh.create_mesh(comm, cells, points, ufl.Mesh(ufl.VectorElement("Lagrange", cell, 1)))

    def tags(dim, entities, values):
        entities = np.ascontiguousarray(entities, dtype=np.int64).reshape(-1, dim + 1)
        values = np.ascontiguousarray(values, dtype=np.int32)
        local, vals = _cpp.io.distribute_entity_data(mesh._mesh if hasattr(mesh, "_mesh") else mesh,
                                                     dim, entities, values)
        mesh.topology.create_connectivity(dim, 0)
        mesh.topology.create_connectivity(dim, tdim)
        adj = _cpp.graph.AdjacencyList_int32(local)
        return dolfinx.mesh.meshtags_from_entities(mesh, dim, adj, vals.astype(np.int32))

    ct = tags(tdim, cells, np.zeros(len(cells), np.int32) if cell_values is None else cell_values)
    if facets is None:
        ft = meshtags(mesh, tdim - 1, np.empty(0, np.int32), np.empty(0, np.int32))
    else:
        ft = tags(tdim - 1, facets, facet_values)
    return mesh, ct, ft


def eval_at_points_nearest(u, points: np.ndarray, rel_tol: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Like `eval_at_points`, but robust for points on or next to cell facets.

    dolfinx 0.5.2's ``compute_colliding_cells`` uses an absolute distance tolerance, so on
    millimetre-sized meshes it can miss points lying within ~1e-8 m of a facet (its GJK distance
    has errors of ~1e-5 of the cell size there). Missed points are
    assigned here to the nearest bounding-box candidate cell if their distance to it is below
    ``rel_tol`` times that cell's size (u is then evaluated, possibly a hair outside the cell).
    """
    out, found = eval_at_points(u, points)
    missing = np.flatnonzero(~found)
    if not len(missing):
        return out, found
    mesh = u.function_space.mesh
    tdim = mesh.topology.dim
    points = np.ascontiguousarray(points, dtype=np.float64)
    tree = dolfinx.geometry.BoundingBoxTree(mesh, tdim)
    candidates = dolfinx.geometry.compute_collisions(tree, points[missing])
    for k, i in enumerate(missing):
        cells = candidates.links(k)
        if not len(cells):
            continue
        d2 = dolfinx.geometry.squared_distance(mesh, tdim, cells, np.repeat(points[i:i + 1], len(cells), axis=0))
        j = int(np.argmin(d2))
        xc = mesh.geometry.x[mesh.geometry.dofmap.links(cells[j])]
        size = float(np.max(np.ptp(xc, axis=0)))
        if d2[j] <= (rel_tol * size) ** 2:
            out[i] = np.asarray(u.eval(points[i:i + 1], np.array([cells[j]], dtype=np.int32))).ravel()
            found[i] = True
    return out, found
