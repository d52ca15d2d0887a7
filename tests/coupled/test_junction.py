"""The coupled single junction (issue: Stokes/lubrication + network + FvK membrane + coupling)."""

import contextlib
import json
import math
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.fem

from conftest import paper_scene

import geometry.footprint as gf
import geometry.layered as gl
from fsi_knot.core.params import Channel, Device, Membrane, Numerics
from fsi_knot.core.scene import Scene
from fsi_knot.coupled.fluids import LubricationFluid, StokesFluid, junction_geometry
from fsi_knot.coupled.junction import CoupledJunction, PointResult
from fsi_knot.coupled.network import JunctionNetwork
from fsi_knot.fem.compat import MPI, dolfinx, function_space
from fsi_knot.fem.transfer import PointEvaluator
from fsi_knot.fluid.duct import rectangular_flux_factor, section_flux_factor
from geometry.crossing import (
    LOWER,
    LOWER_INLET,
    LOWER_OUTLET,
    LOWER_WALL,
    UPPER,
    UPPER_INLET,
    UPPER_OUTLET,
    UPPER_WALL,
    WINDOW_EDGE_X,
    WINDOW_EDGE_Z,
)
from geometry.model import TaggedMesh


def scene(shape="conforming", fidelity="lubrication", level=0, E=1.2e6, **num):
    return paper_scene(shape, Membrane(E=E), fidelity=fidelity, level=level, **num)


@pytest.fixture(scope="module")
def stokes0():
    return CoupledJunction(scene(fidelity="stokes"))


# ---- the rigid limit against the exact duct network ---------------------------------------------
#: Relative error of one meshed channel part's resistance at level 0 (layered mesh, rigid window),
#: against the exact duct of the same length. Rectangular: 0.39 % measured, < 0.5 % asserted by
#: tests/fluid/test_stokes_rigid.py. Conforming: 2.4 % measured; the flat facets under the parabolic
#: roof lose about 1.5 % of the section area at level 0 (tests/geometry) and the conductance of a
#: shallow section goes with the cube of the depth, so it is the larger one.
MESHED_PART_ERROR = {"rectangular": 5e-3, "conforming": 3e-2}


@pytest.mark.parametrize("shape", ["conforming", "rectangular"])
def test_rigid_limit_is_the_exact_duct_network(shape, stokes0):
    """With the membrane held flat, [12] is 4 Hagen-Poiseuille tubes and two straight ducts of length
    2L + w (the window is part of both channels):

        R_exact = 4 * 8 eta Lc / (pi a^4) + 2 eta (2L + w) / ∫phi dA

    with ∫phi dA from the exact series (rectangle) or a separate P2 section solve (parabola). Only
    the two meshed parts (length w + 2m each) carry discretisation error, so the expected deviation
    is at most MESHED_PART_ERROR x (their exact share of R_exact): 0.29 % (conforming; 0.23 %
    measured) and 0.062 % (rectangular; 0.049 % measured) for the paper's devices at level 0.
    """
    j = stokes0 if shape == "conforming" else CoupledJunction(scene(shape, fidelity="stokes"))
    sc = j.scene
    dev, eta = sc.device, sc.fluid.viscosity
    ch, tube = dev.lower, dev.tube
    assert dev.upper == ch  # identical channels
    if shape == "rectangular":
        phi = rectangular_flux_factor(ch.width, ch.height)
    else:  # a separate, coarser solve than the cached one the network uses (its error is < 1e-6)
        phi = section_flux_factor(ch.shape, ch.width, ch.height, cells_across=32)
    R_tube = 8 * eta * tube.length / (math.pi * tube.radius**4)
    R_exact = 4 * R_tube + 2 * eta * (2 * ch.length + ch.width) / phi
    meshed_share = 2 * eta * (ch.width + 2 * j.geom.margin) / phi / R_exact
    R_rigid = 1.0 / j.rigid_flow(1.0)
    assert abs(R_rigid / R_exact - 1) <= MESHED_PART_ERROR[shape] * meshed_share, R_rigid / R_exact - 1
    if shape == "conforming":
        # sanity (same fluid code, not verification): at vanishing load the coupling adds nothing
        r = j.solve(1e-3)
        assert r.converged and abs(r.zeta_max) < 1e-9
        assert r.Q * R_rigid / 1e-3 == pytest.approx(1.0, abs=1e-6)


# ---- the lumped network: Kirchhoff's laws along the chain ---------------------------------------
def chain(net: JunctionNetwork, R_upper: float, R_lower: float) -> list[tuple[str | None, float]]:
    """The elements of [12] in flow order for dp > 0 (docs/models/network.md, "Ports and the lumped network"),
    each with the name of the port that follows it."""
    t, su, sl = net.R_tube, net.R_straight_upper, net.R_straight_lower
    return [
        (None, t),
        ("upper_in", su),
        ("upper_out", R_upper),
        (None, su),
        (None, t),
        (None, t),
        ("lower_in", sl),
        ("lower_out", R_lower),
        (None, sl),
        (None, t),
    ]


def test_network_pressures_add_up_along_the_chain():
    """For random resistances and both signs of dp: walking the chain element by element with the
    network's Q reproduces its port pressures, the pressure drops of all ten elements add up to dp
    (the outlet is at 0 Pa), and the power dp Q is the sum of the elements' dissipations Q^2 R_i."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        R = 10.0 ** rng.uniform(9, 12, 5)
        net = JunctionNetwork(R_tube=R[0], R_straight_upper=R[1], R_straight_lower=R[2])
        dp = float(rng.choice([-1, 1]) * 10.0 ** rng.uniform(0, 5))
        ports = net.solve(dp, R[3], R[4])
        p, seen = dp, {}
        for port, Ri in chain(net, R[3], R[4]):
            p -= ports.Q * Ri
            if port is not None:
                seen[port] = p
                assert getattr(ports, port) == pytest.approx(p, rel=1e-12, abs=1e-12 * abs(dp)), port
        assert len(seen) == 4
        assert abs(p) <= 1e-12 * abs(dp)  # Kirchhoff: the drops add up to dp
        dissipated = sum(ports.Q**2 * Ri for _, Ri in chain(net, R[3], R[4]))
        assert dp * ports.Q == pytest.approx(dissipated, rel=1e-12)
        assert ports.dp_upper == pytest.approx(ports.Q * R[3], rel=1e-12)
        assert ports.dp_lower == pytest.approx(ports.Q * R[4], rel=1e-12)


def test_stokes_point_carries_the_network_flow_through_every_port(stokes0):
    """At 10 kPa (deformed geometry, R_lower > R_upper): the Stokes fields of each channel, scaled by
    that channel's pressure drop from the network, carry the network's Q through both of its ports
    (flux continuity between the lumped chain and the meshed channels; a chain that mixed up the two
    channels' resistances would break it)."""
    j = stokes0
    r = j.solve(10e3)
    assert r.converged and r.coupling_iterations <= 12
    assert 0 < r.min_jacobian <= 1 and np.isfinite(r.Q)
    assert r.R_lower > 1.05 * r.R_upper  # the lower channel is throttled
    assert 0 < r.dp_m_mean < 10e3 and r.zeta_max > 0
    flows = j.fluid.solve()  # the unit solves at the geometry of the converged point
    ports = j.network.solve(r.dp, flows["upper"].R, flows["lower"].R)
    assert ports.Q == pytest.approx(r.Q, rel=1e-9)
    for side, drop in (("upper", ports.dp_upper), ("lower", ports.dp_lower)):
        u = flows[side]
        assert u.R == pytest.approx(getattr(r, f"R_{side}"), rel=1e-9)
        assert drop * u.Q_in == pytest.approx(r.Q, rel=1e-8), side
        assert drop * u.Q_out == pytest.approx(r.Q, rel=1e-8), side


@pytest.mark.parametrize(
    "shape, methods",
    [
        ("conforming", ("aitken", "iqn-ils")),
        pytest.param("conforming", ("constant", "aitken", "iqn-ils"), marks=pytest.mark.slow),
        pytest.param("rectangular", ("constant", "aitken", "iqn-ils"), marks=pytest.mark.slow),
    ],
)
def test_accelerations_agree(shape, methods):
    """Constant relaxation, Aitken and IQN-ILS converge to the same flow at 10 and 40 kPa (the
    fast suite: Aitken and IQN-ILS; constant relaxation takes tens of iterations)."""
    Q = {}
    for method in methods:
        j = CoupledJunction(scene(shape, coupling=method, tol=1e-7, max_iterations=200))
        res = [j.solve(dp) for dp in (10e3, 40e3)]
        assert all(r.converged for r in res), method
        Q[method] = np.array([r.Q for r in res])
        if method != "constant":
            assert max(r.coupling_iterations for r in res) < 25
    for m in methods[:-1]:
        assert np.allclose(Q[m], Q["iqn-ils"], rtol=2e-6)


# ---- flow reversal: the symmetry of identical channels, on meshes related by the same map ------
# For identical channels the map T: (x, y, z) -> (-z, -y, -x) takes the device onto itself with the
# two channels swapped (upper inlet <-> lower outlet, upper outlet <-> lower inlet), and dp -> -dp
# onto the reversed flow: zeta(x, z) -> -zeta(-z, -x), Q -> -Q, R_upper <-> R_lower, up to a constant
# pressure. The gmsh window and footprint meshes are not invariant under T, so reversing dp on the SAME
# mesh differs by the discretisation error. The discrete problem is exactly T-symmetric between a mesh
# M and its image T(M) (same cells, mapped nodes, swapped tags): the reversed flow on T(M) must equal
# the mirrored forward flow on M to the coupling tolerance. The layered 3D mesh of identical channels
# (Stokes, Navier-Stokes) is itself T-invariant (geometry.layered, tests/geometry/test_symmetric.py):
# there M = T(M) up to the numbering, and dp -> -dp on M is the mirrored flow to round-off.
SWAP = {
    UPPER: LOWER,
    LOWER: UPPER,
    gf.UPPER_ARMS: gf.LOWER_ARMS,
    gf.LOWER_ARMS: gf.UPPER_ARMS,
    UPPER_INLET: LOWER_OUTLET,
    LOWER_OUTLET: UPPER_INLET,
    UPPER_OUTLET: LOWER_INLET,
    LOWER_INLET: UPPER_OUTLET,
    UPPER_WALL: LOWER_WALL,
    LOWER_WALL: UPPER_WALL,
    WINDOW_EDGE_X: WINDOW_EDGE_Z,
    WINDOW_EDGE_Z: WINDOW_EDGE_X,
}


def mirror_points(x: np.ndarray) -> np.ndarray:
    """T on points: (x, z) -> (-z, -x) in the membrane plane, (x, y, z) -> (-z, -y, -x) in 3D."""
    return -np.asarray(x)[:, ::-1]


def mirrored(m: TaggedMesh) -> TaggedMesh:
    swap = np.vectorize(lambda t: SWAP.get(int(t), int(t)), otypes=[np.int32])
    cells, facets = m.cells.copy(), m.facets.copy()
    return TaggedMesh(mirror_points(m.points), cells, swap(m.cell_values), facets, swap(m.facet_values))


class _MirroredModel:
    def __init__(self, model):
        self._model = model

    def tagged_arrays(self, gdim=None):
        return mirrored(self._model.tagged_arrays(gdim=gdim))


@contextlib.contextmanager
def mirrored_meshes(monkeypatch):
    """Every gmsh 2D mesh the junction builds (window, footprint) replaced by its image under T. The
    layered 3D mesh of identical channels is built over `geometry.footprint.build_symmetric_footprint`,
    which is T-invariant, so this leaves it as it is."""
    window, footprint = gf.build_window, gf.build_footprint
    with monkeypatch.context() as mp:
        mp.setattr(gf, "build_window", lambda g: _MirroredModel(window(g)))
        mp.setattr(gf, "build_footprint", lambda g: _MirroredModel(footprint(g)))
        mp.setattr(gl, "build_footprint", gf.build_footprint)
        yield


def assert_mirrored(a, j_a, b, j_b, tol):
    """``b`` (on ``j_b``) is the T-image of ``a`` (on ``j_a``), to ``tol`` relative."""
    assert a.converged and b.converged
    assert b.Q == pytest.approx(-a.Q, rel=tol)
    assert b.zeta_max == pytest.approx(-a.zeta_max, rel=tol)
    assert b.dp_m_mean == pytest.approx(-a.dp_m_mean, rel=tol)
    assert b.R_upper == pytest.approx(a.R_lower, rel=tol) and b.R_lower == pytest.approx(a.R_upper, rel=tol)
    x = j_a.membrane.Vz.tabulate_dof_coordinates()[:, :2]  # every P2 dof of M; T maps them onto T(M)'s
    z_b = PointEvaluator(j_b.fluid.membrane_mesh, mirror_points(x))(j_b.zeta)
    z_a = j_a.zeta.x.array
    assert np.max(np.abs(z_b + z_a)) <= tol * np.max(np.abs(z_a))


def test_reversal_on_the_mirrored_mesh_is_the_mirrored_solution(monkeypatch):
    """dp -> -dp on T(M) gives the T-image of dp on M, in both directions, to the coupling tolerance
    (lubrication, level 0; measured 1e-15). On the same mesh M the reversal differs by 3e-6 in Q and
    more in the field (the discretisation error of an asymmetric mesh), which is why M is compared
    with T(M)."""
    sc = scene()
    tol = sc.numerics.tol
    j = CoupledJunction(sc)
    with mirrored_meshes(monkeypatch):
        jt = CoupledJunction(sc)
    for dp in (10e3, -10e3):
        a = j.solve(dp)
        b = jt.solve(-dp)
        assert_mirrored(a, j, b, jt, tol)


def test_identical_channels_are_equal_on_the_symmetric_layered_mesh(stokes0):
    """The layered Stokes mesh of identical channels is T-invariant, so the two channels are the
    same discrete channel: equal resistances to round-off, flat (measured 2.6e-15) and under a
    T-invariant deflection ``zeta(x, z) = -zeta(-z, -x)`` that bulges 0.4 h0 into each channel
    (measured 2.9e-12, the Stokes solver's tolerance). On the old mesh over the gmsh footprint they
    differed by the discretisation: 1.2e-4 flat and 2.9e-4 deflected (conforming, level 0)."""
    f = stokes0.fluid
    ch = stokes0.scene.device.upper
    assert stokes0.scene.device.lower == ch
    w, h0 = ch.width, ch.height
    zeta = dolfinx.fem.Function(function_space(f.membrane_mesh, "Lagrange", 2))
    try:
        f.set_deflection(zeta)
        flat = f.solve()
        assert flat["upper"].R == pytest.approx(flat["lower"].R, rel=3e-14)
        zeta.interpolate(
            lambda x: 0.4 * h0 / w * (x[0] + x[1]) * (1 - 4 * x[0] ** 2 / w**2) * (1 - 4 * x[1] ** 2 / w**2)
        )
        f.set_deflection(zeta)
        bent = f.solve()
        assert bent["upper"].R == pytest.approx(bent["lower"].R, rel=3e-11)
        assert bent["upper"].R > 1.005 * flat["upper"].R  # the deflection is not negligible (+0.72 %)
    finally:
        zeta.x.array[:] = 0.0
        f.set_deflection(zeta)


@pytest.mark.slow
def test_reversal_on_the_symmetric_layered_mesh_is_exact():
    """Q(-dp) = -Q(dp) on the same mesh: the paper's conforming [12], level 0, FvK membrane, rigid
    walls, +-20 kPa, each from a cold start. The layered mesh is T-invariant, so the reversed point
    is the mirrored one to round-off: measured |Q(dp) + Q(-dp)| / Q(dp) = 6.2e-13 (Stokes; steady
    Navier-Stokes 1.4e-15, not run here: 7 min), against 2.9e-5 (Stokes) and 2.2e-3 (Navier-Stokes)
    on the old mesh over the gmsh footprint."""
    sc = paper_scene("conforming", fidelity="stokes", level=0)
    j, jt = CoupledJunction(sc), CoupledJunction(sc)
    a, b = j.solve(20e3), jt.solve(-20e3)
    assert abs(a.Q + b.Q) <= 6e-12 * abs(a.Q)
    assert_mirrored(a, j, b, jt, 1e-10)


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["conforming", "rectangular"])
def test_closure_and_contact_converge_as_the_gap_shrinks(shape):
    """A soft membrane closes the conforming channel / touches the rectangular floor at 40 kPa."""
    Q = []
    for eps in (0.04, 0.02, 0.01):
        j = CoupledJunction(scene(shape, E=0.2e6, eps_gap=eps))
        r = [j.solve(dp) for dp in (10e3, 20e3, 40e3)][-1]
        assert r.converged and np.isfinite(r.Q) and r.Q > 0
        # at the wall, keeping the gap (to the contact penalty's tolerance, 1e-3 of the depth)
        assert r.min_gap_ratio == pytest.approx(eps, abs=1e-3)
        Q.append(r.Q)
    d = np.abs(np.diff(Q))
    assert d[1] < 0.6 * d[0] and d[1] < 1e-2 * Q[-1]


@pytest.mark.slow
def test_lubrication_tends_to_stokes_in_thin_channels():
    """Frozen deflection: the lubrication/Stokes resistance change agree better as h0/w -> 0."""
    errors = {}
    for shape, side in (("conforming", "upper"), ("rectangular", "lower")):
        errs = []
        for h0 in (250e-6, 125e-6, 62.5e-6):
            ch = Channel(shape=shape, height=h0)
            base = Scene(device=Device(upper=ch, lower=ch))
            ratio = {}
            for fid, cls in (("stokes", StokesFluid), ("lubrication", LubricationFluid)):
                sc = base.replace(numerics=Numerics(fidelity=fid, level=0))
                f = cls(sc, junction_geometry(sc), MPI.COMM_WORLD)
                z = dolfinx.fem.Function(function_space(f.membrane_mesh, "Lagrange", 2))
                w = ch.width
                z.interpolate(
                    lambda x: 0.6 * ch.depth(x[0]) * np.cos(np.pi * x[1] / w) ** 2 * (1 - 4 * x[0] ** 2 / w**2)
                )
                R0 = f.solve()[side].R
                f.set_deflection(z)
                ratio[fid] = f.solve()[side].R / R0
            errs.append(abs(ratio["lubrication"] / ratio["stokes"] - 1))
        errors[shape] = errs
        assert errs[0] > errs[1] > errs[2], (shape, errs)
    assert errors["rectangular"][2] < 0.03 and errors["conforming"][2] < 0.01


def test_failed_point_is_recorded_not_raised():
    j = CoupledJunction(scene(max_iterations=1, substeps=0))
    r = j.solve(20e3)
    assert not r.converged and r.coupling_iterations == 1 and len(r.history) == 1
    assert "not converged" in r.message
    assert j.solve(0.0).converged  # the junction is still usable


def test_failed_point_is_retried_by_pressure_substeps():
    """A cold start at 40 kPa needs 10 iterations; capped at 8 it fails, then 4 sub-steps recover it."""
    ref = CoupledJunction(scene(max_iterations=100, substeps=0)).solve(40e3)
    assert ref.converged and ref.coupling_iterations > 8
    r = CoupledJunction(scene(max_iterations=8)).solve(40e3)
    assert r.converged and r.substeps == 3 and "sub-steps" in r.message
    assert r.Q == pytest.approx(ref.Q, rel=1e-5)
    off = CoupledJunction(scene(max_iterations=8, substeps=0)).solve(40e3)
    assert not off.converged and off.substeps == 0


def _failing_from_the_second_iterate(j, at=40e3, fast_only=False, repeat=False):
    """Make ``j``'s map raise a fluid failure at its second evaluation at ``at`` Pa (``repeat``:
    and at every later one there), if ``fast_only`` only where the fluid was told to fail fast;
    returns the list of (dp, deflection) it was evaluated at and that of the ``persist`` calls."""
    from fsi_knot.core.errors import FluidSolverError

    calls, persisted, evaluate = [], [], j._evaluate
    j.fluid.persist = persisted.append

    def spy(dp, x):
        calls.append((dp, x.copy()))
        n = sum(c[0] == at for c in calls)
        if dp == at and (n == 2 or (repeat and n > 2)) and (not fast_only or persisted[-1:] == [False]):
            raise FluidSolverError("lower channel: no steady state on this iterate (injected)")
        return evaluate(dp, x)

    j._evaluate = spy
    return calls, persisted


def test_a_first_attempt_fails_fast_and_the_substeps_persist():
    """The first attempt at a point that sub-steps can follow stops at the first failure of its
    map (no halved coupling step), with the fluid told to skip its costly fallbacks; the
    sub-steps run with both. Without sub-steps the only attempt persists and halves the step."""
    j = CoupledJunction(scene())
    assert j.solve(10e3).converged
    calls, persisted = _failing_from_the_second_iterate(j, fast_only=True)
    r = j.solve(40e3)
    assert r.converged and r.substeps == 3 and "injected" in r.message, r.message
    assert persisted == [False] + [True] * 4  # the first attempt, 3 sub-steps, the final point
    second = [i for i, c in enumerate(calls) if c[0] == 40e3][1]
    assert calls[second + 1][0] < 40e3  # no retreat: the next evaluation is the first sub-step's

    j = CoupledJunction(scene(substeps=0))
    assert j.solve(10e3).converged
    calls, persisted = _failing_from_the_second_iterate(j)
    r = j.solve(40e3)
    assert persisted == [True]
    at = [x for dp, x in calls if dp == 40e3]
    assert r.converged and "1 coupling step(s) halved" in r.message, r.message
    np.testing.assert_allclose(at[2], 0.5 * (at[0] + at[1]))  # half-way back to the first iterate


@pytest.mark.parametrize("retry", ["unsteady", "substeps"])
def test_a_failed_navier_stokes_first_attempt_goes_to_the_unsteady_rung_without_substeps(monkeypatch, retry):
    """``numerics.ns_retry``: with "unsteady" a Navier-Stokes point (here the lubrication map
    named so: only the name decides) whose first attempt fails is handed to the unsteady rung
    at once: the attempt failed fast (the fluid told so), no sub-step is evaluated, the
    checkpoint holds the states it started from; resumed (``first_failed``) nothing is evaluated
    before the unsteady rung. With "substeps" the sub-steps recover the point first."""
    from fsi_knot.coupled import unsteady

    handed = []

    def spy(junction, dp, steady=None, options=None, progress=None, save=None, resume=None):
        handed.append((dp, steady.message))
        return PointResult(dp=dp, converged=True, unsteady=True, message="unsteady")

    monkeypatch.setattr(unsteady, "solve_unsteady", spy)
    j = CoupledJunction(scene(ns_retry=retry))
    assert j.solve(10e3).converged
    j.fluid.name = "navier-stokes"
    calls, persisted = _failing_from_the_second_iterate(j, fast_only=True)
    saved = []
    r = j.solve(40e3, checkpoint=lambda states, seq: saved.append((states, seq)))
    if retry == "substeps":
        assert r.converged and r.substeps == 3 and not handed and persisted == [False] + [True] * 4
        return
    assert handed and handed[0][0] == 40e3 and "injected" in handed[0][1] and r.unsteady
    assert persisted == [False] and {dp for dp, _ in calls} == {40e3}
    assert [d for d, _ in saved[-1][0]] == [10e3] and saved[-1][1] == ()
    calls.clear()
    r = j.solve(40e3, first_failed=True)
    assert calls == [] and len(handed) == 2 and "not repeated" in handed[1][1]


def test_a_failed_substep_says_why():
    """The reason a sub-step failed is in the point's message (after a fast first attempt, the
    persistent sub-step is the one whose fluid fallbacks ran and can tell why)."""
    j = CoupledJunction(scene())
    assert j.solve(10e3).converged
    first_stage = float(np.geomspace(10e3, 40e3, 5)[1])
    _failing_from_the_second_iterate(j)  # the first attempt at 40 kPa fails
    _failing_from_the_second_iterate(j, at=first_stage, repeat=True)  # and so does the first sub-step
    r = j.solve(40e3)
    assert not r.converged
    assert f"4 sub-steps failed at {first_stage:.4g} Pa (evaluation failed after 2 halvings" in r.message, r.message
    assert "injected" in r.message.split("retries:")[1], r.message


def test_the_checkpoint_holds_the_substeps_and_a_resumed_point_starts_from_the_last():
    """Every converged attempt, sub-steps included, reaches ``checkpoint``, and so does a failed
    first attempt before its sub-steps (unchanged states: a kill in the first sub-step resumes
    without it); a junction seeded from the checkpoint taken after the second sub-step anchors its
    own sub-steps there (the point killed in flight resumes from 20 kPa, not from 10 kPa) and
    reaches the same point."""
    j = CoupledJunction(scene())
    saved, sequences = [], []

    def keep(states, sequence):
        saved.append(states)
        sequences.append(sequence)

    assert j.solve(10e3, checkpoint=keep).converged
    assert [d for d, _ in saved[-1]] == [10e3]
    _failing_from_the_second_iterate(j)
    done = j.solve(40e3, checkpoint=keep)
    stages = np.geomspace(10e3, 40e3, 5)[1:]
    assert done.converged and done.substeps == 3
    # outside sub-steps no sequence; in them, the whole sequence, ending at the point
    assert sequences[:2] == [(), ()] and all(s == pytest.approx(stages) for s in sequences[2:])
    # after 10 kPa: one state per converged attempt, each appended (at most 4 kept)
    assert [d for d, _ in saved[-1]] == pytest.approx([*stages[:3], 40e3])
    assert [len(s) for s in saved] == [1, 1, 2, 3, 4, 4]
    # the failed first attempt at 40 kPa: the states it started from, which lack 40 kPa
    assert [d for d, _ in saved[1]] == [10e3] and np.array_equal(saved[1][0][1], saved[0][0][1])
    after_two = saved[3]  # 10 kPa and the first two sub-steps (14.1, 20 kPa)
    assert after_two[-1][0] == pytest.approx(stages[1])

    resumed = CoupledJunction(scene())
    resumed.seed(after_two)
    evaluated, _ = _failing_from_the_second_iterate(resumed)
    r = resumed.solve(40e3)
    assert r.converged and r.substeps == 3, r.message
    first_substep = next(dp for dp, _ in evaluated if dp != 40e3)
    assert first_substep == pytest.approx(np.geomspace(stages[1], 40e3, 5)[1])  # anchored at 20 kPa
    assert r.Q == pytest.approx(done.Q, rel=1e-5)  # the same point within the coupling tolerance

    # told that its first attempt failed before the kill, it goes straight to those sub-steps
    again = CoupledJunction(scene())
    again.seed(after_two)
    evaluated, _ = _failing_from_the_second_iterate(again)
    r = again.solve(40e3, first_failed=True)
    assert r.converged and r.substeps == 3 and "not repeated" in r.message, r.message
    assert evaluated[0][0] == pytest.approx(np.geomspace(stages[1], 40e3, 5)[1])  # no 40 kPa attempt first
    assert r.Q == pytest.approx(done.Q, rel=1e-5)


def _resumed_from(states, at=-1.0, repeat=False, **num):
    """A fresh junction seeded with the checkpointed ``states``, and the list of the (dp,
    deflection) its map is evaluated at (failing as `_failing_from_the_second_iterate` says; the
    default ``at`` is never evaluated: nothing fails)."""
    j = CoupledJunction(scene(**num))
    j.seed(states)
    evaluated, _ = _failing_from_the_second_iterate(j, at=at, repeat=repeat)
    return j, evaluated


def test_a_point_resumed_in_its_substeps_takes_the_rest_of_the_interrupted_sequence():
    """Killed after the second of the sub-steps 14.1, 20, 28.3 kPa to 40 kPa and told that
    sequence, a resumed point solves 28.3 kPa and then 40 kPa (the path the uninterrupted run
    took), not four new sub-steps from 20 kPa, and reaches the same point; told a sequence that
    does not end at the point, it ignores it; if the rest of the sequence fails, the longer
    sequence (16 sub-steps from 20 kPa, with ``numerics.substeps`` = 2) follows."""
    j = CoupledJunction(scene())
    assert j.solve(10e3).converged
    _failing_from_the_second_iterate(j)
    saved = []
    done = j.solve(40e3, checkpoint=lambda states, seq: saved.append((states, seq)))
    stages = tuple(np.geomspace(10e3, 40e3, 5)[1:])
    after_two, seq = saved[2]  # after the failed attempt, 14.1 and 20 kPa, in the 4-stage sequence
    assert after_two[-1][0] == pytest.approx(stages[1]) and seq == pytest.approx(stages)

    resumed, evaluated = _resumed_from(after_two)
    r = resumed.solve(40e3, first_failed=True, sequence=seq)
    assert r.converged and r.substeps == 3, r.message
    assert "3 pressure sub-steps, 1 of them after the interruption" in r.message, r.message
    assert sorted({dp for dp, _ in evaluated}) == pytest.approx([stages[2], 40e3])
    assert r.Q == pytest.approx(done.Q, rel=1e-5)

    other, evaluated = _resumed_from(after_two)
    r = other.solve(40e3, first_failed=True, sequence=(30e3, 35e3))
    assert r.converged and "after the interruption" not in r.message, r.message
    assert evaluated[0][0] == pytest.approx(np.geomspace(stages[1], 40e3, 5)[1])  # 4 new ones from 20 kPa

    failing, evaluated = _resumed_from(after_two, at=stages[2], repeat=True, substeps=2)
    r = failing.solve(40e3, first_failed=True, sequence=seq)
    assert f"4 sub-steps failed at {stages[2]:.4g} Pa" in r.message, r.message
    longer = np.geomspace(stages[1], 40e3, 17)[1:]
    assert [dp for dp, _ in evaluated if dp != stages[2]][0] == pytest.approx(longer[0])


def test_sweep_through_zero_starts_the_new_direction_afresh():
    """After reverse-flow points, the first forward point must not inherit their IQN-ILS secant
    history (it points the wrong way): it converges like a cold start, without sub-steps."""
    cold = CoupledJunction(scene()).solve(20e3)
    j = CoupledJunction(scene())
    for dp in (-40e3, -20e3, 0.0):
        assert j.solve(dp).converged
    r = j.solve(20e3)
    assert r.converged and r.substeps == 0 and r.coupling_iterations <= cold.coupling_iterations
    assert r.Q == pytest.approx(cold.Q, rel=1e-5)


def test_solve_cli_json(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('name = "t"\n[numerics]\nfidelity = "lubrication"\nlevel = 0\n')
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "fsi_knot",
            "solve",
            str(p),
            "--dp",
            "10kPa",
            "--json",
            "--write-fields",
            str(tmp_path / "f"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for key in (
        "dp",
        "Q",
        "dp_m_mean",
        "zeta_max",
        "R_upper",
        "R_lower",
        "coupling_iterations",
        "converged",
        "wall_time",
    ):
        assert key in d
    assert d["converged"] and d["dp"] == 1e4 and d["Q"] > d["Q_reduced"]
    assert (tmp_path / "f" / "membrane.xdmf").exists() and (tmp_path / "f" / "lower.xdmf").exists()


def test_solve_cli_bad_input(tmp_path):
    p = tmp_path / "s.toml"
    # a knot of several units is solved directly, with a rung named (auto picks for one junction)
    p.write_text('knot = "[1342]"\n[numerics]\nfidelity = "auto"\n')
    r = subprocess.run(
        [sys.executable, "-m", "fsi_knot", "solve", str(p), "--dp", "1e3"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2 and "numerics.fidelity" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run(
        [sys.executable, "-m", "fsi_knot", "solve", str(p), "--knot", "[1342", "--dp", "1e3"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "unbalanced" in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_stokes_accelerations_agree_and_reverse():
    """Aitken and IQN-ILS reach the same Stokes points; the reversed sweep on another junction over
    the same (T-invariant) layered mesh is the T-image of the forward sweep to the coupling tolerance
    (measured 4e-12 at 40 kPa from a cold start when it was run on the mirrored mesh T(M) of the old,
    asymmetric one)."""
    Q, tol = {}, 1e-7
    jt = CoupledJunction(scene(fidelity="stokes", tol=tol))
    for method in ("aitken", "iqn-ils"):
        j = CoupledJunction(scene(fidelity="stokes", coupling=method, tol=tol))
        Q[method] = []
        for dp in (2e3, 10e3, 40e3):
            r = j.solve(dp)
            Q[method].append(r.Q)
            if method == "iqn-ils":  # the same sweep, reversed, on T(M)
                assert_mirrored(r, j, jt.solve(-dp), jt, tol)
    assert np.allclose(Q["aitken"], Q["iqn-ils"], rtol=2e-6)


@pytest.mark.slow
def test_mpi_stokes_point_equals_serial(tmp_path):
    import os

    p = tmp_path / "s.toml"
    p.write_text('name = "t"\n[numerics]\nfidelity = "stokes"\nlevel = 0\n')
    cmd = [sys.executable, "-m", "fsi_knot", "solve", str(p), "--dp", "10kPa", "--json"]
    env = {
        **os.environ,
        "OMPI_ALLOW_RUN_AS_ROOT": "1",
        "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
        "OPENBLAS_NUM_THREADS": "1",
    }
    serial = json.loads(subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env).stdout)
    par = subprocess.run(
        ["mpirun", "-n", "2", "--oversubscribe", *cmd], capture_output=True, text=True, timeout=900, env=env
    )
    assert par.returncode == 0, par.stderr[-2000:]
    d = json.loads(par.stdout)
    assert d["Q"] == pytest.approx(serial["Q"], rel=1e-6) and d["converged"]


WINDOW_LOAD_SCRIPT = """
import numpy as np
from mpi4py import MPI
from fsi_knot.core.params import Numerics
from fsi_knot.core.scene import Scene
from fsi_knot.coupled.fluids import StokesFluid, junction_geometry
scene = Scene(numerics=Numerics(fidelity="stokes", level=0))
geom = junction_geometry(scene)
serial = StokesFluid(scene, geom, MPI.COMM_SELF)
serial.solve()
ref = serial.unit_fields()
serial.close()
for _ in range(3):  # the partition of the distributed mesh differs from one load to the next
    fluid = StokesFluid(scene, geom, MPI.COMM_WORLD)
    fluid.solve()
    fields = fluid.unit_fields()
    fluid.close()
    err = MPI.COMM_WORLD.allreduce(max(np.max(np.abs(fields[s] - ref[s])) for s in ref), op=MPI.MAX)
    if MPI.COMM_WORLD.rank == 0:  # (the ranks' lines can interleave)
        print("ERR", repr(err), flush=True)
"""


@pytest.mark.slow
def test_window_pressure_on_two_ranks_is_the_serial_one(tmp_path):
    """The unit solves' window pressure at the membrane's load dofs, over two ranks, equals a serial
    copy's on each rank, on three partitions. The map is by dof points: the centre vertex took the
    pressure of any dof that no local cell touched (tabulate_dof_coordinates left them at the
    origin): wrong by 0.11-0.16 of the unit drop on 4 of 6 partitions, and Q of a point under
    mpirun moved by up to 4e-5 with the partition."""
    from conftest import run_under_mpirun

    script = tmp_path / "window_load.py"
    script.write_text(WINDOW_LOAD_SCRIPT)
    run = run_under_mpirun(script, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    errs = [float(line.split()[1]) for line in run.stdout.splitlines() if line.startswith("ERR")]
    assert len(errs) == 3 and max(errs) < 1e-10, errs
