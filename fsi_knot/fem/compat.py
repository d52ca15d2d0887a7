"""The one place that knows the dolfinx version (Debian's 0.5.2).

Everything else imports dolfinx-facing helpers from here, so a move to a newer dolfinx
(``functionspace``, ``basix.ufl.element``, ``x.petsc_vec``, ...) touches this module only: each
helper says, where it applies, what changes in later versions. `tests/test_architecture.py` fails
when a version-sensitive call appears anywhere else. Importing this module on a machine without the
FEniCSx stack raises one clear `MissingDependency`.
"""

from __future__ import annotations

import logging
import math
import sys

import numpy as np

from ..core.errors import missing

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

__all__ = [
    "dolfinx",
    "ufl",
    "MPI",
    "PETSc",
    "gmshio",
    "DOLFINX_VERSION",
    "function_space",
    "vector_space",
    "mixed_space",
    "model_to_mesh",
    "create_submesh",
    "meshtags",
    "rectangle_mesh",
    "mesh_from_arrays",
    "cell_geometry",
    "cell_dofs",
    "owned_from_cells",
    "petsc_vec",
    "form_vector",
    "apply_lifting",
    "set_bc",
    "assemble_matrix_into",
    "assemble_rhs_into",
    "LinearSolver",
    "solve_linear",
    "expression",
    "eval_expression",
    "free_petsc_garbage",
    "cell_diameter_dg0",
    "versions",
    "NewtonSystem",
    "box_mesh",
]


# ---- spaces -----------------------------------------------------------------------------------
def function_space(mesh, family: str = "Lagrange", degree: int = 1):
    """Scalar Lagrange (or other family) space on ``mesh``."""
    # 0.7+: dolfinx.fem.functionspace(mesh, (family, degree))
    return dolfinx.fem.FunctionSpace(mesh, (family, degree))


def vector_space(mesh, family: str = "Lagrange", degree: int = 1, dim: int | None = None):
    """Vector-valued space with ``dim`` components (default: geometric dimension)."""
    # 0.7+: basix.ufl.element(family, mesh.basix_cell(), degree, shape=(dim,)) and fem.functionspace
    el = ufl.VectorElement(family, mesh.ufl_cell(), degree, dim=dim)
    return dolfinx.fem.FunctionSpace(mesh, el)


def tensor_space(mesh, family: str = "DG", degree: int = 1):
    """Rank-2 tensor-valued space (gdim x gdim) on ``mesh``."""
    # 0.7+: basix.ufl.element(family, mesh.basix_cell(), degree, shape=(gdim, gdim))
    return dolfinx.fem.FunctionSpace(mesh, ufl.TensorElement(family, mesh.ufl_cell(), degree))


def interpolator(target, ufl_expr):
    """A callable that interpolates ``ufl_expr`` into the Function ``target`` (compiled once)."""
    # 0.5.2: element.interpolation_points() is a method; 0.8+: a property
    ip = target.function_space.element.interpolation_points
    expr = dolfinx.fem.Expression(ufl_expr, ip() if callable(ip) else ip)
    return lambda: target.interpolate(expr)


def mixed_space(mesh, *elements):
    """Mixed space from (family, degree, shape) triples; shape None = scalar, int = vector dim."""
    # 0.7+: basix.ufl.element / basix.ufl.mixed_element and fem.functionspace
    els = []
    for family, degree, shape in elements:
        if shape is None:
            els.append(ufl.FiniteElement(family, mesh.ufl_cell(), degree))
        else:
            els.append(ufl.VectorElement(family, mesh.ufl_cell(), degree, dim=shape))
    return dolfinx.fem.FunctionSpace(mesh, ufl.MixedElement(els))


# ---- PETSc vectors, assembly, boundary conditions ----------------------------------------------
def free_petsc_garbage(comm) -> None:
    """Destroy the PETSc objects whose Python wrappers were collected on ``comm`` (collective).

    petsc4py 3.18 destroys no object when its wrapper goes, not even a serial one: it stashes it
    for a collective `PETSc.garbage_cleanup` (3.20 destroys serial ones at once). Without this
    call every temporary matrix or vector stays allocated; a level-3 Stokes point grew by 4 GB.
    """
    cleanup = getattr(PETSc, "garbage_cleanup", None)
    if cleanup is not None:
        cleanup(comm)


def petsc_vec(f):
    """The PETSc Vec of the Function ``f`` (it shares the memory of ``f.x.array``; do not destroy it)."""
    # 0.5.2-0.7: f.vector; 0.8+: f.x.petsc_vec
    return f.vector


def form_vector(L):
    """A new PETSc Vec laid out for the compiled linear form ``L`` (ghosted; the caller destroys it)."""
    # 0.10+: dolfinx.fem.petsc.create_vector wants the function space(s) of L rather than L itself
    return dolfinx.fem.petsc.create_vector(L)


def apply_lifting(b, a, bcs, x0=None, alpha: float = 1.0) -> None:
    """``b -= alpha A_j (g_j - x0_j)`` for the compiled bilinear forms ``a`` and lists of bcs ``bcs``
    (dolfinx's apply_lifting on a PETSc Vec; ``x0``: list of Vecs or None)."""
    # 0.5.2-0.7: keyword ``scale``; 0.8+: ``alpha``
    dolfinx.fem.petsc.apply_lifting(b, a, bcs=bcs, x0=[] if x0 is None else x0, scale=alpha)


def set_bc(b, bcs, x0=None, alpha: float = 1.0) -> None:
    """``b = alpha (g - x0)`` at the Dirichlet dofs of ``bcs`` (dolfinx's set_bc on a PETSc Vec)."""
    # 0.5.2-0.7: keyword ``scale``; 0.8+: ``alpha``
    dolfinx.fem.petsc.set_bc(b, bcs, x0, alpha)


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


class LinearSolver:
    """``a(u, v) = L(v)`` with Dirichlet ``bcs``, solved by a PETSc KSP; ``solve`` can be repeated
    (it reassembles both forms, so coefficients may change in between). Replaces dolfinx's
    ``LinearProblem`` (whose module and keywords move in later versions) step for step: the same
    assembly, lifting, options and solve.

    ``u``: the solution Function (default: a new one on the trial space). ``petsc_options``: KSP/PC
    options (names without prefix). Call `destroy` when done: petsc4py 3.18 does not free PETSc
    objects when their wrappers are collected (`free_petsc_garbage`).
    """

    def __init__(self, a, L, bcs, u=None, petsc_options: dict | None = None):
        # 0.8+: dolfinx.fem.petsc.LinearProblem takes a ``petsc_options_prefix`` and more; this
        # class is plain petsc4py on the helpers above, so only those move
        self._a, self._L = dolfinx.fem.form(a), dolfinx.fem.form(L)
        self.bcs = bcs
        self._A = dolfinx.fem.petsc.create_matrix(self._a)
        self._b = form_vector(self._L)
        self.u = dolfinx.fem.Function(a.arguments()[-1].ufl_function_space()) if u is None else u
        self._x = petsc_vec(self.u)
        self._ksp = PETSc.KSP().create(self.u.function_space.mesh.comm)
        self._ksp.setOperators(self._A)
        self._prefix = f"fsi_linear_{id(self)}_"
        self._options = dict(petsc_options or {})
        opts = PETSc.Options()
        for k, v in self._options.items():
            opts[self._prefix + k] = v
        self._ksp.setOptionsPrefix(self._prefix)
        self._ksp.setFromOptions()
        for obj in (self._A, self._b):
            obj.setOptionsPrefix(self._prefix)
            obj.setFromOptions()

    @property
    def ksp(self):
        return self._ksp

    def solve(self):
        """Assemble on the current coefficients and solve; returns `u` (ghosts updated)."""
        assemble_matrix_into(self._A, self._a, self.bcs)
        assemble_rhs_into(self._b, self._L, self._a, self.bcs)
        self._ksp.solve(self._b, self._x)
        self.u.x.scatter_forward()
        return self.u

    def destroy(self) -> None:
        """Free the KSP, matrix and vector (collective) and drop the options."""
        for name in ("_ksp", "_A", "_b"):
            obj = getattr(self, name)
            if obj is not None:
                obj.destroy()
                setattr(self, name, None)
        opts = PETSc.Options()
        for k in self._options:
            opts.delValue(self._prefix + k)
        self._options = {}


def solve_linear(a, L, bcs, petsc_options: dict | None = None, u=None):
    """Solve ``a(u, v) = L(v)`` once (a `LinearSolver` that is destroyed again); returns ``u``."""
    solver = LinearSolver(a, L, bcs, u=u, petsc_options=petsc_options)
    try:
        return solver.solve()
    finally:
        solver.destroy()


# ---- expressions ------------------------------------------------------------------------------
def expression(ufl_expr, reference_points):
    """Compiled UFL expression to be evaluated at ``reference_points`` (n, tdim) of every cell."""
    # 0.5.2 (and later): dolfinx.fem.Expression(expr, X); only its `eval` changes (eval_expression)
    return dolfinx.fem.Expression(ufl_expr, reference_points)


def triangle_quadrature_points(degree: int) -> np.ndarray:
    """(n, 2) reference points of the default quadrature of ``degree`` on a triangle: where a form
    with ``metadata={"quadrature_degree": degree}`` is integrated."""
    # 0.5.2 (basix 0.5) and later: basix.make_quadrature(cell, degree) -> (points, weights), the
    # rule FFCx uses for the "default" scheme
    import basix

    return np.asarray(basix.make_quadrature(basix.CellType.triangle, int(degree))[0], dtype=float)


def eval_expression(expr, mesh, cells) -> np.ndarray:
    """Values of the `expression` ``expr`` in the local ``cells`` of ``mesh``:
    (len(cells), n_points * value_size) array."""
    # 0.5.2: expr.eval(cells); 0.7+: expr.eval(mesh, cells)
    return expr.eval(cells)


# ---- dofmaps, geometry ------------------------------------------------------------------------
def cell_dofs(V) -> np.ndarray:
    """Flat array of the dofs of every local cell of ``V`` (a subspace numbers them as its parent)."""
    # 0.5.2: dofmap.list is an AdjacencyList; 0.7+: a (ncells, ndofs) array (use .ravel())
    return V.dofmap.list.array


def cell_geometry(mesh) -> np.ndarray:
    """Geometry dofmap as a (local + ghost cells, nodes per cell) array: the rows of
    ``mesh.geometry.x`` of every cell's nodes, in dolfinx's cell-local order."""
    # 0.5.2: geometry.dofmap is an AdjacencyList (flat .array); 0.7+: it is this 2D array itself
    dm = mesh.geometry.dofmap
    return dm.array.reshape(-1, mesh.geometry.cmap.create_dof_layout().num_dofs)


def owned_from_cells(V, dofs: np.ndarray, values: np.ndarray, fill: float) -> np.ndarray:
    """Values at the owned dofs of ``V`` (local numbering), given at the local dofs ``dofs``.

    Every rank sends what its cells know to the owners: on a parallel submesh a rank can own
    dofs that none of its own cells touch. Unset dofs get ``fill``.
    """
    im = V.dofmap.index_map
    v = PETSc.Vec().createMPI((im.size_local, im.size_global), comm=V.mesh.comm)
    v.set(fill)
    v.setValues(
        im.local_to_global(np.asarray(dofs, dtype=np.int32)).astype(PETSc.IntType),
        np.asarray(values, dtype=float),
        addv=PETSc.InsertMode.INSERT_VALUES,
    )
    v.assemblyBegin()
    v.assemblyEnd()
    out = v.array.copy()
    v.destroy()
    return out


def dof_coordinates(V) -> np.ndarray:
    """Coordinates (m, (owned + ghost dofs, 3)) of the dofs of ``V`` (not a subspace), also at
    the dofs that none of this rank's cells touch.

    0.5.2's ``tabulate_dof_coordinates`` takes each dof's point from the local cells: on a
    parallel submesh (`create_submesh`) a rank's dofmap can hold dofs, owned or ghost, that no
    local cell touches, and it leaves them at the origin (the layered level-0 channels under
    ``mpirun -n 2``: a few on each rank's window, where they matched the membrane's centre
    vertex). Their points come from the ranks whose cells touch them, through their owners.
    Collective.
    """
    # 0.7+: the same (tabulate_dof_coordinates is unchanged; the submesh's index maps may differ)
    x = V.tabulate_dof_coordinates().copy()
    im = V.dofmap.index_map
    touched = np.zeros(im.size_local + im.num_ghosts, dtype=bool)
    touched[cell_dofs(V)] = True
    comm = V.mesh.comm
    if not comm.allreduce(not touched.all(), op=MPI.LOR):
        return x
    ref = np.flatnonzero(touched).astype(np.int32)
    ghosts = np.asarray(im.ghosts, dtype=PETSc.IntType)
    v = PETSc.Vec().createGhost(ghosts, (im.size_local, im.size_global), comm=comm)
    for k in range(x.shape[1]):
        v.array[:] = owned_from_cells(V, ref, x[ref, k], fill=np.nan)
        v.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        with v.localForm() as local:
            x[~touched, k] = local.array[~touched]
    v.destroy()
    if comm.allreduce(bool(np.isnan(x).any()), op=MPI.LOR):
        raise RuntimeError("dof_coordinates: a dof that no rank's cells touch")
    return x


# ---- meshes -----------------------------------------------------------------------------------
def model_to_mesh(model, comm=MPI.COMM_WORLD, rank: int = 0, gdim: int = 3):
    """gmsh model -> (mesh, cell_tags, facet_tags)."""
    # 0.10+: returns a MeshData named tuple (mesh, cell_tags, facet_tags, ...)
    return gmshio.model_to_mesh(model, comm, rank, gdim=gdim)


def create_submesh(mesh, dim: int, entities):
    """Submesh of entities of dimension ``dim``: (submesh, entity_map, vertex_map, geom_map)."""
    # 0.10+: the maps become EntityMap objects instead of arrays
    return dolfinx.mesh.create_submesh(mesh, dim, np.asarray(entities, dtype=np.int32))


def rectangle_mesh(comm, corners, n, diagonal: str = "right"):
    """Triangle mesh of the rectangle with opposite ``corners`` [(x0, y0), (x1, y1)] and ``n``
    = [nx, ny] squares, each cut along ``diagonal`` ("left", "right", "crossed", ...); gdim 2."""
    # 0.7+: a dtype keyword (float64 default) and the same positional arguments
    return dolfinx.mesh.create_rectangle(
        comm, corners, n, dolfinx.mesh.CellType.triangle, diagonal=getattr(dolfinx.mesh.DiagonalType, diagonal)
    )


def meshtags(mesh, dim: int, indices, values):
    """MeshTags with indices sorted (dolfinx requires it)."""
    indices = np.asarray(indices, dtype=np.int32)
    values = np.asarray(values, dtype=np.int32)
    order = np.argsort(indices)
    return dolfinx.mesh.meshtags(mesh, dim, indices[order], values[order])


def cell_diameter_dg0(mesh):
    """UFL cell diameter (used by interior-penalty forms)."""
    return ufl.CellDiameter(mesh)


def versions() -> dict[str, str]:
    """Versions of the numerical stack, for provenance."""
    return {
        "dolfinx": DOLFINX_VERSION,
        "petsc": ".".join(str(v) for v in PETSc.Sys.getVersion()),
        "mpi": MPI.Get_library_version().replace("\x00", "").splitlines()[0].strip(),
    }


def mesh_from_arrays(comm, points, cells, cell_values=None, facets=None, facet_values=None):
    """P1 simplex mesh with cell and facet MeshTags from plain arrays (as gmshio does in 0.5.2).

    ``points`` (n, gdim) and ``cells`` (m, tdim + 1) / ``facets`` (k, tdim), indices into
    ``points``. On a communicator of several ranks, the data may sit on one rank (the others pass
    empty arrays with the right number of columns); on COMM_SELF each rank passes its own copy.
    Missing values give all-zero cell tags / empty facet tags. Returns (mesh, cell_tags, facet_tags).
    """
    # 0.7+: the coordinate element is basix.ufl.element("Lagrange", cell, 1, shape=(gdim,)), and
    # cpp.io.distribute_entity_data / meshtags_from_entities take other arguments
    from dolfinx import cpp as _cpp

    points = np.ascontiguousarray(points, dtype=np.float64)
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    gdim, tdim = points.shape[1], cells.shape[1] - 1
    cell = ufl.Cell({1: "interval", 2: "triangle", 3: "tetrahedron"}[tdim], geometric_dimension=gdim)
    mesh = dolfinx.mesh.create_mesh(comm, cells, points, ufl.Mesh(ufl.VectorElement("Lagrange", cell, 1)))

    def tags(dim, entities, values):
        entities = np.ascontiguousarray(entities, dtype=np.int64).reshape(-1, dim + 1)
        values = np.ascontiguousarray(values, dtype=np.int32)
        local, vals = _cpp.io.distribute_entity_data(
            mesh._mesh if hasattr(mesh, "_mesh") else mesh, dim, entities, values
        )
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


# ---- nonlinear problems -----------------------------------------------------------------------
#: kept-factor GMRES (`NewtonSystem`, ``refactor_after`` > 0) solves to this relative true residual
KRYLOV_RTOL = 1e-10
#: ... and gives up after this many iterations (renewing the factors) when its mean rate so far
#: would need more than ``refactor_after`` in all: a failing solve then costs a few solves with
#: the factors instead of ``refactor_after`` (2 s each at level 2)
KRYLOV_PROBE = 5


class NewtonSystem:
    """Newton's method for ``F(w; v) = 0`` with Dirichlet ``bcs``: the residual and the exact Jacobian
    ``J = dF/dw`` assembled into fixed PETSc objects, and one direct solver (MUMPS LU) that keeps
    its symbolic factorisation over every later Jacobian (the pattern never changes).

    Replaces dolfinx's ``NonlinearProblem`` (dolfinx.fem.petsc) + ``NewtonSolver``
    (dolfinx.nls.petsc) step for step: the same assembly with the same sign conventions (the
    residual lifted with ``x0 = w`` and ``alpha = -1``, Dirichlet rows ``w - g``; the update
    ``w -= dw``), but the loop belongs to the caller: 0.5.2's NewtonSolver is a C++ loop that does
    not hand out the residual norm and cannot be stopped after ``k`` steps from a given state.
    0.10+: NonlinearProblem becomes a SNES wrapper (``dolfinx.fem.petsc.NonlinearProblem(F, u,
    petsc_options_prefix=...)``) and the old Newton loop is ``dolfinx.nls.petsc.NewtonSolver`` on
    ``NewtonSolverNonlinearProblem``; this class uses only `apply_lifting`/`set_bc` (keyword
    ``scale`` -> ``alpha``) and ``create_matrix`` (unchanged), so only those move.

    **Constrained mode** (`set_mode`): the values of ``w`` at the dofs ``dofs`` are ``alpha z``
    (``z`` given, ``alpha`` a free scalar), and the test functions are restricted alike: Newton on
    the Galerkin restriction of ``F`` to that subspace. Each step solves the bordered system by
    two solves with one factorisation (the mode dofs eliminated as Dirichlet rows, ``alpha`` by
    its Schur complement). The residual of the restricted problem is ``F`` off the mode dofs plus
    the scalar ``z·F``.

    **Kept factors** (``refactor_after`` > 0): a solve does not factorise the current Jacobian but runs
    right-preconditioned GMRES on it with the LU factors of an earlier one (to ``|r| <= KRYLOV_RTOL
    |rhs|``, the true residual); only when that takes more than ``refactor_after`` iterations (or
    its rate after `KRYLOV_PROBE` says it would) are the factors renewed (and the solve repeated
    with them). A Newton step on a slightly changed state
    or geometry then costs a few triangular solves instead of a factorisation. The steps are those
    of the exact Jacobian to ``KRYLOV_RTOL``, so Newton converges to the same solution, with
    the same test of convergence. ``refactor_after`` = 0: one factorisation per step, a direct solve.

    ``F``: UFL residual form (linear in the test function), ``w``: the unknown Function it depends
    on, ``J``: Jacobian form (default: ``ufl.derivative(F, w)``, exact). ``prefix``: PETSc
    options prefix of the KSP (``-<prefix>ksp_...``/``-<prefix>pc_...`` tune it). Call `destroy`.
    """

    def __init__(self, F, w, bcs, J=None, prefix: str = "newton_", refactor_after: int = 0):
        if J is None:
            J = ufl.derivative(F, w, ufl.TrialFunction(w.function_space))
        self.w, self.bcs = w, list(bcs)
        self._F, self._J = dolfinx.fem.form(F), dolfinx.fem.form(J)
        self.A = dolfinx.fem.petsc.create_matrix(self._J)
        self.b = form_vector(self._F)
        self.dx = self.A.createVecRight()
        self.x = petsc_vec(w)
        self.ksp = PETSc.KSP().create(w.function_space.mesh.comm)
        self.ksp.setOperators(self.A)
        self.refactor_after = int(refactor_after)
        if self.refactor_after > 0:
            self.ksp.setType("gmres")
            self.ksp.setPCSide(PETSc.PC.Side.RIGHT)
            self.ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)
            self.ksp.setGMRESRestart(self.refactor_after)
            self.ksp.setTolerances(rtol=KRYLOV_RTOL, atol=0.0, max_it=self.refactor_after)
            self.ksp.setInitialGuessNonzero(False)
            self.ksp.setConvergenceTest(self._krylov_test)
            self._bnorm = self._r0 = 0.0
        else:
            self.ksp.setType("preonly")
        pc = self.ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        self.ksp.setOptionsPrefix(prefix)
        self.ksp.setFromOptions()
        self.factorizations = 0  # numeric factorisations (the symbolic one is done once)
        self.krylov_iterations = 0  # GMRES iterations with kept factors (refactor_after > 0)
        self._factored = False  # factors of some Jacobian are held
        self._mode = None  # (owned local dofs, global rows, z, work vectors)

    # ---- the constrained mode ------------------------------------------------------------------
    def set_mode(self, dofs, values) -> None:
        """Constrain ``w`` at the local dofs ``dofs`` (ghosts allowed: only owned ones are used) to
        ``alpha * values`` (values at those dofs); None removes the constraint. `project` the state."""
        if dofs is None:
            self._free_mode()
            return
        im = self.w.function_space.dofmap.index_map
        n_owned = im.size_local * self.w.function_space.dofmap.index_map_bs
        dofs, values = np.asarray(dofs, dtype=np.int32), np.asarray(values, dtype=float)
        own = dofs < n_owned
        dofs, values = dofs[own], values[own]
        self._free_mode()
        z = self.A.createVecRight()
        z.set(0.0)
        z.array[dofs] = values
        rows = (dofs + self.A.getOwnershipRange()[0]).astype(PETSc.IntType)
        work = [z.duplicate() for _ in range(4)]
        work[3].set(0.0)  # d2, the initial guess of the next step's second solve
        self._mode = (dofs, rows, z, work)

    def _free_mode(self) -> None:
        if self._mode is not None:
            for v in [self._mode[2]] + self._mode[3]:
                v.destroy()
            self._mode = None

    def project(self) -> float:
        """Put the state on the constrained family: ``w|dofs = alpha z`` with the least-squares
        ``alpha`` (returned; 0 without a mode)."""
        if self._mode is None:
            return 0.0
        dofs, _, z, _ = self._mode
        zz = z.dot(z)
        alpha = self.x.dot(z) / zz if zz > 0 else 0.0
        self.x.array[dofs] = alpha * z.array[dofs]
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        return alpha

    # ---- Newton ---------------------------------------------------------------------------------
    def residual(self) -> float:
        """Assemble ``F(w)`` (Dirichlet rows ``w - g``) into `b`; returns the l2 norm of the residual
        of the (restricted) problem."""
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        with self.b.localForm() as loc:
            loc.set(0.0)
        dolfinx.fem.petsc.assemble_vector(self.b, self._F)
        apply_lifting(self.b, [self._J], [self.bcs], x0=[self.x], alpha=-1.0)
        return self._finish_residual()

    def _finish_residual(self) -> float:
        """Complete the assembled `b` (ghost sums, Dirichlet rows ``w - g``) and return the l2 norm
        of the residual of the (restricted) problem."""
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        set_bc(self.b, self.bcs, self.x, -1.0)
        if self._mode is None:
            return self.b.norm()
        dofs, _, z, _ = self._mode
        fz = z.dot(self.b)
        comm = self.w.function_space.mesh.comm
        off = comm.allreduce(float(np.dot(self.b.array, self.b.array) - np.dot(self.b.array[dofs], self.b.array[dofs])))
        return float(np.sqrt(max(off, 0.0) + fz**2 / z.dot(z)))

    def step(self) -> float:
        """One Newton step from the current ``w``, on the residual last assembled by `residual`
        (call it first): ``J(w) dw = F(w)``, ``w -= dw``. Returns ``|dw|`` (l2)."""
        assemble_matrix_into(self.A, self._J, self.bcs)
        if self._mode is None:
            self._solve(self.b, self.dx)
        else:
            # bordered system [[A00, A0z], [Az0, Azz]] [dw0; da] = [F0; z·F], dw = dw0 + da z
            dofs, rows, z, (y, yt, f0, d2) = self._mode
            self.A.mult(z, y)  # A z (its mode rows dropped below: A0z)
            self.A.multTranspose(z, yt)  # z^T A (Az0, on the non-mode dofs; d1, d2 vanish on the mode)
            azz, fz = z.dot(y), z.dot(self.b)
            self.b.copy(f0)
            f0.array[dofs] = 0.0
            y.array[dofs] = 0.0
            self.A.zeroRowsColumns(rows, diag=1.0)  # A00 (the pattern is kept)
            self._solve(f0, self.dx)
            # the same factorisation; with kept factors started from the last step's d2 (y = A z
            # changes little from one step to the next)
            self._solve(y, d2, step=False, guess=True)
            self._azz = azz
            da = (fz - yt.dot(self.dx)) / (azz - yt.dot(d2))
            self.dx.axpy(-da, d2)
            self.dx.axpy(da, z)
        self.x.axpy(-1.0, self.dx)
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        return self.dx.norm()

    def resolve(self, rhs, out, factors_only: bool = False) -> None:
        """``J out = rhs`` with the factorisation of the last `step` (the same bordered elimination
        of a constrained mode): the sensitivity of that step to a change of the residual. ``rhs``
        is left unchanged. ``factors_only``: with kept factors, one back-substitution with them
        (the Jacobian they were made of, not the last step's: a chord iteration) instead of GMRES
        on the last step's Jacobian (a direct solve: the same)."""
        if self._mode is None:
            self._solve(rhs, out, step=False, factors_only=factors_only)
            return
        dofs, _, z, (_, yt, f0, d2) = self._mode
        rz = z.dot(rhs)
        rhs.copy(f0)
        f0.array[dofs] = 0.0
        self._solve(f0, out, step=False, factors_only=factors_only)
        da = (rz - yt.dot(out)) / (self._azz - yt.dot(d2))
        out.axpy(-da, d2)
        out.axpy(da, z)

    def renew_factors(self) -> None:
        """The next solve factorises the current Jacobian (kept factors: instead of GMRES with the
        factors held; the symbolic factorisation is kept)."""
        self._factored = False

    def release(self) -> None:
        """Free the numeric factorisation (and the symbolic one) until the next `step`, which then
        factorises from scratch: one channel's factors in memory at a time, where a junction's two
        would not fit. `resolve` needs the factors of the last `step`: call it before this."""
        self.ksp.reset()
        self.ksp.setOperators(self.A)
        self._factored = False

    def _krylov_test(self, ksp, its, rnorm):
        """Kept-factor GMRES: converged at ``|r| <= KRYLOV_RTOL |rhs|``; failed at ``refactor_after``
        iterations, or from `KRYLOV_PROBE` on when the mean rate so far would not get there
        within them."""
        reason = PETSc.KSP.ConvergedReason
        if its == 0:
            self._r0 = rnorm
        target = KRYLOV_RTOL * self._bnorm
        if rnorm <= target:
            return reason.CONVERGED_RTOL
        if its >= self.refactor_after:
            return reason.DIVERGED_MAX_IT
        if its >= KRYLOV_PROBE and self._r0 > 0:
            rate = (rnorm / self._r0) ** (1.0 / its)
            if rate >= 1.0 or its + math.log(target / rnorm) / math.log(rate) > self.refactor_after:
                return reason.DIVERGED_MAX_IT
        return reason.ITERATING

    def _solve(self, rhs, out, step: bool = True, guess: bool = False, factors_only: bool = False) -> None:
        """``A out = rhs``. Direct: a step's solve factorises A (``step``), later ones reuse it.
        Kept factors: GMRES with them (from ``out`` if ``guess``), renewed (A factorised, the
        solve repeated) when it fails."""
        kept = self.refactor_after > 0
        if kept and factors_only and self._factored:
            pc = self.ksp.getPC()
            pc.setReusePreconditioner(True)  # (else PCApply would factorise a changed A first)
            pc.apply(rhs, out)
            return
        if kept:
            self.ksp.setInitialGuessNonzero(bool(guess))  # (a direct solve has no initial guess)
            self._bnorm = rhs.norm()
        if kept and self._factored:
            self.ksp.getPC().setReusePreconditioner(True)
            self.ksp.solve(rhs, out)
            self.krylov_iterations += self.ksp.getIterationNumber()
            if self.ksp.getConvergedReason() > 0:
                return
        if kept:
            self.ksp.getPC().setReusePreconditioner(False)  # A changed since its factors: factorise it
        self.ksp.solve(rhs, out)
        if step or self.refactor_after > 0:
            self.factorizations += 1
        self._factored = True
        if self.ksp.getConvergedReason() < 0:
            raise RuntimeError(f"Newton linear solve failed (reason {self.ksp.getConvergedReason()})")

    def destroy(self) -> None:
        """Free the KSP, matrix and vectors (collective)."""
        self._free_mode()
        for name in ("ksp", "A", "b", "dx"):
            obj = getattr(self, name)
            if obj is not None:
                obj.destroy()
                setattr(self, name, None)


def box_mesh(comm, corners, n):
    """Tetrahedral mesh of the box with opposite ``corners`` [(x0, y0, z0), (x1, y1, z1)] and
    ``n`` = [nx, ny, nz] cubes (each cut into 6 tetrahedra); gdim 3."""
    # 0.7+: a dtype keyword (float64 default) and the same positional arguments
    return dolfinx.mesh.create_box(comm, [np.asarray(c, dtype=float) for c in corners], n)
