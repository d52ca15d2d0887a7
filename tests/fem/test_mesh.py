"""dolfinx loader (fsi_knot.fem.mesh): submeshes with facet tags, membrane mesh, 2D meshes, MPI."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import run_under_mpirun

pytestmark = pytest.mark.fem

compat = pytest.importorskip("fsi_knot.fem.compat")  # skips cleanly without the FEniCSx stack

import ufl  # noqa: E402
from dolfinx import fem  # noqa: E402
from mpi4py import MPI  # noqa: E402

from fsi_knot.fem import mesh as fm  # noqa: E402
from geometry import crossing as gc  # noqa: E402
from geometry import footprint as gf  # noqa: E402


def integral(msh, measure) -> float:
    value = fem.assemble_scalar(fem.form(fem.Constant(msh, 1.0) * measure))
    return msh.comm.allreduce(value, op=MPI.SUM)


def vertex_coordinates(msh) -> np.ndarray:
    """Coordinates of the topological vertices of a P1 mesh (cell-wise vertex order = dofmap order)."""
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim, 0)
    c2v = msh.topology.connectivity(tdim, 0).array
    x = np.zeros((msh.topology.index_map(0).size_local + msh.topology.index_map(0).num_ghosts, 3))
    x[c2v] = msh.geometry.x[compat.cell_geometry(msh).ravel()]
    return x


def entity_points(msh, dim, entities) -> np.ndarray:
    """Coordinates of the vertices of the given entities of dimension ``dim`` (this process)."""
    msh.topology.create_connectivity(dim, 0)
    e2v = msh.topology.connectivity(dim, 0).array.reshape(-1, dim + 1)
    return vertex_coordinates(msh)[np.unique(e2v[np.asarray(entities, dtype=np.int64)])]


def key(x) -> set:
    return set(map(tuple, np.round(np.asarray(x) / 1e-12).astype(np.int64)))


def facet_points(msh, tags, value) -> set:
    """Rounded coordinates of the vertices of the facets with tag ``value`` (this process)."""
    facets = np.asarray(tags.indices)[np.asarray(tags.values) == value]
    return key(entity_points(msh, msh.topology.dim - 1, facets))


@pytest.fixture(
    scope="module",
    params=[{}, {"upper_width": 0.6e-3, "lower_shape": "rectangular"}],
    ids=["square-conforming", "nonsquare-mixed"],
)
def junction(request):
    return fm.load_junction(gc.JunctionGeometry(**request.param))


def test_submesh_volumes_and_port_areas(junction):
    jm, g = junction, junction.geom
    for ch in (jm.upper, jm.lower):
        m = ch.mesh
        assert m.topology.dim == 3 and m.geometry.dim == 3
        dx = ufl.Measure("dx", domain=m)
        ds = ufl.Measure("ds", domain=m, subdomain_data=ch.facet_tags)
        shape = g.channel(ch.name)[0]
        tol = 1e-10 if shape == "rectangular" else 1.5e-2  # flat facets under the parabolic roof
        assert integral(m, dx) == pytest.approx(g.volume(ch.name), rel=tol)
        for port in (ch.inlet, ch.outlet):
            assert integral(m, ds(port)) == pytest.approx(g.section_area(ch.name), rel=4 * tol)
        assert integral(m, ds(gc.WINDOW)) == pytest.approx(g.window_area, rel=1e-12)
        # every boundary facet of the channel is tagged with one of its four tags
        parts = sum(integral(m, ds(t)) for t in (gc.WINDOW, ch.inlet, ch.outlet, ch.wall))
        assert parts == pytest.approx(integral(m, ufl.ds(domain=m)), rel=1e-12)
        values = set(np.unique(ch.facet_tags.values))
        assert values <= set(fm.CHANNEL_TAGS[ch.tag]) and len(values) == 4


def test_combined_mesh_tags(junction):
    jm, g = junction, junction.geom
    dx = ufl.Measure("dx", domain=jm.mesh, subdomain_data=jm.cell_tags)
    dS = ufl.Measure("dS", domain=jm.mesh, subdomain_data=jm.facet_tags)
    assert integral(jm.mesh, dx(gc.UPPER)) == pytest.approx(
        integral(jm.upper.mesh, ufl.dx(domain=jm.upper.mesh)), rel=1e-12
    )
    assert integral(jm.mesh, dS(gc.WINDOW)) == pytest.approx(g.window_area, rel=1e-12)


def test_membrane_matches_window(junction):
    jm, g = junction, junction.geom
    mem = jm.membrane
    assert mem.comm.size == 1 and mem.geometry.dim == 2 and mem.topology.dim == 2
    assert integral(mem, ufl.dx(domain=mem)) == pytest.approx(g.window_area, rel=1e-12)
    ds = ufl.Measure("ds", domain=mem, subdomain_data=jm.membrane_facet_tags)
    assert integral(mem, ds(gc.WINDOW_EDGE_X)) == pytest.approx(2 * g.upper_width, rel=1e-12)
    assert integral(mem, ds(gc.WINDOW_EDGE_Z)) == pytest.approx(2 * g.lower_width, rel=1e-12)
    assert mem.topology.index_map(2).size_local == len(jm.window.cells)
    assert np.array_equal(mem.geometry.x[:, :2], jm.window.points[jm.membrane_nodes])
    # membrane vertices (x, z) == 3D window vertices, seen from both submeshes
    mem_pts = key(mem.geometry.x[:, :2])
    assert len(mem_pts) == len(jm.window.points)
    for ch in (jm.upper, jm.lower):
        pts = facet_points(ch.mesh, ch.facet_tags, gc.WINDOW)
        assert all(y == 0 for _, y, _ in pts)
        assert {(x, z) for x, _, z in pts} <= mem_pts
    # serially the union over the window is complete
    if jm.comm.size == 1:
        for ch in (jm.upper, jm.lower):
            assert {(x, z) for x, _, z in facet_points(ch.mesh, ch.facet_tags, gc.WINDOW)} == mem_pts


def test_load_from_msh(tmp_path):
    g = gc.JunctionGeometry(upper_shape="rectangular", lower_shape="rectangular")
    path = tmp_path / "j.msh"
    with gc.session():
        gc.build_junction(g).write(path)
    jm = fm.load_junction(path)
    assert jm.geom is None
    for ch in (jm.upper, jm.lower):
        assert integral(ch.mesh, ufl.dx(domain=ch.mesh)) == pytest.approx(g.volume(ch.name), rel=1e-10)
    with pytest.raises(ValueError, match="not a junction"):
        with gc.session():
            gf.build_window(g).write(tmp_path / "w.msh")
        fm.load_junction(tmp_path / "w.msh")


def test_window_and_footprint_meshes(junction):
    g = junction.geom
    w = fm.load_window(g)
    assert w.mesh.geometry.dim == 2
    assert integral(w.mesh, ufl.dx(domain=w.mesh)) == pytest.approx(g.window_area, rel=1e-12)
    ds = ufl.Measure("ds", domain=w.mesh, subdomain_data=w.facet_tags)
    assert integral(w.mesh, ds(gf.WINDOW_EDGE_X)) == pytest.approx(2 * g.upper_width, rel=1e-12)
    for matched in (None, junction.window):
        f = fm.load_footprint(g, window=matched)
        dx = ufl.Measure("dx", domain=f.mesh, subdomain_data=f.cell_tags)
        ds = ufl.Measure("ds", domain=f.mesh, subdomain_data=f.facet_tags)
        dS = ufl.Measure("dS", domain=f.mesh, subdomain_data=f.facet_tags)
        assert integral(f.mesh, dx(gc.WINDOW)) == pytest.approx(g.window_area, rel=1e-12)
        assert integral(f.mesh, dx(gf.UPPER_ARMS)) == pytest.approx(2 * g.margin * g.upper_width, rel=1e-12)
        assert integral(f.mesh, dx(gf.LOWER_ARMS)) == pytest.approx(2 * g.margin * g.lower_width, rel=1e-12)
        assert integral(f.mesh, ds(gc.UPPER_INLET)) == pytest.approx(g.upper_width, rel=1e-12)
        assert integral(f.mesh, ds(gc.LOWER_OUTLET)) == pytest.approx(g.lower_width, rel=1e-12)
        assert integral(f.mesh, dS(gf.WINDOW_EDGE_Z)) == pytest.approx(2 * g.lower_width, rel=1e-12)
    # matched: the footprint's window vertices are the membrane's
    cells = np.asarray(f.cell_tags.indices)[np.asarray(f.cell_tags.values) == gc.WINDOW]
    fp = key(entity_points(f.mesh, 2, cells)[:, :2])
    assert fp == key(junction.membrane.geometry.x[:, :2]) and len(cells) == len(junction.window.cells)


def test_distributed_planar_mesh():
    w = fm.load_window(gc.JunctionGeometry(upper_width=0.5e-3), comm=MPI.COMM_WORLD, distributed=True)
    assert integral(w.mesh, ufl.dx(domain=w.mesh)) == pytest.approx(0.96e-3 * 0.5e-3, rel=1e-12)


MPI_SCRIPT = textwrap.dedent("""
    import numpy as np, ufl
    from mpi4py import MPI
    from dolfinx import fem
    from fsi_knot.fem import mesh as fm
    from geometry import crossing as gc
    comm = MPI.COMM_WORLD
    g = gc.JunctionGeometry(upper_width=0.7e-3, level=0)
    jm = fm.load_junction(g)
    one = lambda m, dx: comm.allreduce(fem.assemble_scalar(fem.form(fem.Constant(m, 1.0) * dx)), op=MPI.SUM)
    for ch in (jm.upper, jm.lower):
        m = ch.mesh
        assert m.topology.index_map(3).size_local < m.topology.index_map(3).size_global  # distributed
        ds = ufl.Measure("ds", domain=m, subdomain_data=ch.facet_tags)
        assert abs(one(m, ufl.dx(domain=m)) / g.volume(ch.name) - 1) < 1.5e-2
        assert abs(one(m, ds(gc.WINDOW)) / g.window_area - 1) < 1e-12
        parts = sum(one(m, ds(t)) for t in (gc.WINDOW, ch.inlet, ch.outlet, ch.wall))
        assert abs(parts / one(m, ufl.ds(domain=m)) - 1) < 1e-12
    mem = jm.membrane
    assert mem.comm.size == 1
    assert abs(fem.assemble_scalar(fem.form(fem.Constant(mem, 1.0) * ufl.dx(domain=mem))) / g.window_area - 1) < 1e-12
    # window vertices of both submeshes, gathered, are exactly the membrane vertices
    from test_mesh import entity_points, key
    mem_pts = key(mem.geometry.x[:, :2])
    for ch in (jm.upper, jm.lower):
        f = np.asarray(ch.facet_tags.indices)[np.asarray(ch.facet_tags.values) == gc.WINDOW]
        pts = set().union(*comm.allgather(key(entity_points(ch.mesh, 2, f)[:, [0, 2]])))
        assert pts == mem_pts, (len(pts), len(mem_pts))
    fp = fm.load_footprint(g, window=jm.window)
    assert fp.mesh.comm.size == 1
    print("OK", comm.rank, comm.size)
""")


@pytest.mark.slow
def test_loader_under_mpirun(tmp_path):
    script = tmp_path / "mpi_loader.py"
    script.write_text(MPI_SCRIPT)
    run = run_under_mpirun(script, timeout=300, path=[Path(__file__).parent])  # the script imports test_mesh
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.count("OK") == 2


DOF_COORDINATES_SCRIPT = textwrap.dedent("""
    import numpy as np
    from mpi4py import MPI
    from fsi_knot.fem import compat, mesh as fm
    from geometry import crossing as gc
    comm = MPI.COMM_WORLD
    jm = fm.load_junction(gc.JunctionGeometry(level=0), layered=True)
    for ch in (jm.upper, jm.lower):
        V = compat.function_space(ch.mesh, "Lagrange", 1)
        im = V.dofmap.index_map
        n = im.size_local + im.num_ghosts
        x = compat.dof_coordinates(V)
        untouched = n - len(np.unique(compat.cell_dofs(V)))
        g = np.concatenate(comm.allgather(im.local_to_global(np.arange(n, dtype=np.int32))))
        X = np.concatenate(comm.allgather(x))
        nodes = np.concatenate(comm.allgather(ch.mesh.geometry.x))
        # a global dof has one point on every rank, distinct dofs distinct points, the mesh's nodes
        order = np.argsort(g, kind="stable")
        g, X = g[order], X[order]
        first = np.r_[True, g[1:] != g[:-1]]
        spread = np.max(np.abs(X - np.repeat(X[first], np.diff(np.r_[np.flatnonzero(first), len(g)]), axis=0)))
        points = np.unique(np.round(X[first] / 1e-12).astype(np.int64), axis=0)
        mesh_points = np.unique(np.round(nodes / 1e-12).astype(np.int64), axis=0)
        untouched = comm.allreduce(untouched)
        if comm.rank == 0:
            print(ch.name, "untouched", untouched, "spread", spread, "points", len(points), "dofs", im.size_global)
        assert spread < 1e-15, spread
        assert len(points) == im.size_global and np.array_equal(points, mesh_points)
    print("OK", comm.rank)
""")


@pytest.mark.slow
def test_dof_coordinates_of_distributed_submesh(tmp_path):
    """`compat.dof_coordinates` on the channel submeshes over two ranks: every global dof has the
    same point on each rank that holds it, and the points are the mesh's nodes, one per dof.
    (``tabulate_dof_coordinates`` puts the dofs that no local cell touches at the origin; the
    window pressure of the centre vertex then came from one of them, `StokesFluid`.)"""
    script = tmp_path / "dof_coordinates.py"
    script.write_text(DOF_COORDINATES_SCRIPT)
    run = run_under_mpirun(script, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    assert run.stdout.count("OK") == 2
