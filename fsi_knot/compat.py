"""The one place that knows the dolfinx version (Debian's 0.5.2).

Everything else imports dolfinx-facing helpers from here, so a move to a newer dolfinx
(``functionspace``, ``basix.ufl.element``, ``bb_tree``, ...) touches this module only.
Importing it on a machine without the FEniCSx stack raises one clear `MissingDependency`.
"""
from __future__ import annotations

import numpy as np

from .errors import missing

try:  # the Debian FEniCSx stack; not pip-installable here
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
