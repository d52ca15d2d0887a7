"""The neo-Hookean membrane law (dolfinx): small-load agreement with FvK, the exact inflated strip
at finite strain, convergence under refinement, contact, edges and symmetry; the law interface."""

import math

import numpy as np
import pytest
from conftest import assert_mirrored_load_pair, assert_square_symmetry

from fsi_knot.core.errors import InputError
from fsi_knot.core.params import MEMBRANE_MODELS, Channel, Membrane
from fsi_knot.membrane import laws
from fsi_knot.membrane import reference as R
from fsi_knot.membrane import reference_finite as RF

pytestmark = pytest.mark.fem

ufl = pytest.importorskip("ufl")
S = pytest.importorskip("fsi_knot.membrane.solver")
from fsi_knot.membrane.laws.neo_hookean import stretching_energy_density  # noqa: E402

A = 0.96e-3  # the paper's window side (m)
PAPER = Membrane()
NH = Membrane(model="neo-hookean")


# ---- the law interface (UFL only) -------------------------------------------------------------
def test_one_law_per_model_behind_one_interface():
    assert tuple(laws.LAWS) == MEMBRANE_MODELS
    fvk, nh = laws.membrane_law(PAPER), laws.membrane_law(NH)
    assert isinstance(fvk, laws.FvK) and isinstance(nh, laws.NeoHookean)
    for law in (fvk, nh):
        assert isinstance(law, laws.MembraneLaw) and law.thickness == PAPER.thickness
    assert nh.mu == pytest.approx(PAPER.E / 3) and nh.bending_stiffness == pytest.approx(PAPER.bending_stiffness)
    assert fvk.constants == dict(C=PAPER.stretching_stiffness, B=PAPER.bending_stiffness, nu=0.5, alpha=8.0)
    assert laws.membrane_law(NH, penalty=16.0).penalty == 16.0


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: laws.membrane_law(Membrane(model="neo-hookean", nu=0.3)), "membrane.nu"),
        (lambda: laws.NeoHookean(mu=-1.0), "neo_hookean.mu"),
        (lambda: laws.NeoHookean(quadrature_degree=0), "neo_hookean.quadrature_degree"),
        (lambda: laws.FvK(thickness=0.0), "fvk.thickness"),
        (lambda: Membrane(model="mooney"), "membrane.model"),
    ],
)
def test_bad_law_parameters_name_the_field(call, field):
    with pytest.raises(InputError) as exc:
        call()
    assert field in str(exc.value) and "\n" not in str(exc.value)


def test_energy_density_is_the_neo_hookean_and_linearises_to_plane_stress_svk():
    rng = np.random.default_rng(4)
    for scale in (1e-6, 1e-2, 0.3):
        e = rng.uniform(-1, 1, (2, 2)) * scale
        e = 0.5 * (e + e.T)
        W = float(stretching_energy_density(ufl.as_matrix(e.tolist()), 1.0)(()))
        C = np.eye(2) + 2 * e
        exact = 0.5 * (np.trace(C) + 1 / np.linalg.det(C) - 3)
        svk = np.trace(e) ** 2 + np.sum(e * e)  # mu tau [(tr E)^2 + E:E] = E tau/(1-nu^2) [...] at nu = 1/2
        assert W == pytest.approx(exact, rel=1e-12 if scale > 1e-4 else 1e-6)
        assert W == pytest.approx(svk, rel=3 * scale)


# ---- dolfinx ------------------------------------------------------------------------------------
def solve(membrane, q, level=S.DEFAULT_LEVEL, width=A, length=A, **kw):
    solver = S.MembraneSolver(S.window_mesh(width, length, level), membrane, **kw)
    res = solver.solve(q)
    assert res.converged
    return solver, res


def test_small_load_neo_hookean_equals_fvk():
    # linear regime: centre deflection about 0.1 tau; the laws differ by terms of the order of the
    # strain (strain truncation, follower load, nonlinear material), here ~5e-5
    q = 0.1 * PAPER.thickness / R.linear_center_deflection(1.0, PAPER, A)
    _, fvk = solve(PAPER, q)
    _, nh = solve(NH, q)
    assert nh.center_deflection == pytest.approx(fvk.center_deflection, rel=0.005)
    assert abs(nh.center_deflection / fvk.center_deflection - 1) < 2 * nh.max_strain
    assert nh.max_slope == pytest.approx(fvk.max_slope, rel=1e-3)
    assert nh.max_strain == pytest.approx(fvk.max_strain, rel=0.05)
    assert nh.max_stretch == pytest.approx(math.sqrt(1 + 2 * nh.max_strain), rel=1e-14)
    # (at 0.1 tau both are already 0.5 % stiffer than the linear plate: the FvK stretching)
    # at 0.01 tau the default level is within 1 % of the classical plate (as for FvK), and at a
    # vanishing load the two laws are the same linear plate
    q1 = 0.1 * q
    _, nh1 = solve(NH, q1)
    classical = R.CLAMPED_SQUARE_COEFF * q1 * A**4 / PAPER.bending_stiffness
    assert nh1.center_deflection == pytest.approx(classical, rel=0.01)
    _, fvk0 = solve(PAPER, 1e-3, level=1)
    _, nh0 = solve(NH, 1e-3, level=1)
    assert nh0.center_deflection == pytest.approx(fvk0.center_deflection, rel=1e-6)


@pytest.mark.slow
def test_small_load_level_3_within_half_a_percent_of_the_classical_plate():
    q = 0.01 * PAPER.thickness / R.linear_center_deflection(1.0, PAPER, A)
    _, nh = solve(NH, q, level=3)
    assert nh.center_deflection == pytest.approx(R.CLAMPED_SQUARE_COEFF * q * A**4 / PAPER.bending_stiffness, rel=0.005)


# ---- the long window at finite strain: exact inflated strip -------------------------------------
ASPECT = 8  # long window: the centre section is in plane strain (aspect 6 and 12 differ by 2e-4)
THIN = Membrane(model="neo-hookean", thickness=5e-6)
THETA = 1.2  # half angle of the arc: centre deflection 0.34 w, edge slope tan(1.2) = 2.6, stretch 1.29


def strip_case(membrane, level):
    q = RF.strip_pressure(THETA, membrane.E / 3, membrane.thickness, A)
    ref = RF.inflated_strip(q, membrane, A)
    solver, res = solve(membrane, q, level=level, length=ASPECT * A)
    X = np.linspace(-A / 2, A / 2, 41)
    P = np.c_[X, np.zeros_like(X)]
    zeta = solver.deflection_at(P)
    u = solver.displacement_at(P)
    err = dict(
        centre=res.center_deflection / ref.center_deflection - 1,
        profile=np.max(np.abs(zeta - ref.deflection(X))) / ref.center_deflection,
        u=np.max(np.abs(u[:, 0] - ref.displacement(X))) / np.max(np.abs(ref.displacement(X))),
        u_long=np.max(np.abs(u[:, 1])) / A,
    )
    return solver, res, ref, err


def test_long_window_matches_the_exact_inflated_strip():
    # tau/w = 1/192: the bending layer at the clamped edges is l_b = sqrt(B/T) = 0.64 tau = 3 um and
    # changes the exact centre deflection by about -l_b/w = -1/beta = -0.3 % (tests of
    # reference_finite); the strip without bending is the reference
    solver, res, ref, err = strip_case(THIN, level=0)
    assert ref.center_deflection > 0.3 * A and ref.edge_slope > 2.5  # far beyond FvK
    assert abs(err["centre"]) < 0.01 and err["profile"] < 0.01
    assert err["u"] < 0.03 and err["u_long"] < 1e-12  # plane strain at the centre section
    # the membrane above window points (spatial) is the arc x -> sqrt(R^2 - x^2) - R cos(theta)
    x = np.linspace(-0.45 * A, 0.45 * A, 19)
    zs = solver.spatial_deflection_at(np.c_[x, np.zeros_like(x)])
    assert np.max(np.abs(zs - ref.spatial_deflection(x))) < 0.01 * ref.center_deflection
    # the ζ dofs of the centre section move to X + u(X) with the exact in-plane displacement
    X = solver.Vz.tabulate_dof_coordinates()[:, :2]
    mid = np.abs(X[:, 1]) < 1e-9 * A
    xd, u_ref = solver.deformed_positions()[mid], ref.displacement(X[mid, 0])
    assert np.max(np.abs(xd[:, 0] - X[mid, 0] - u_ref)) < 0.03 * np.max(np.abs(u_ref))
    assert np.max(np.abs(xd[:, 1])) < 1e-12 * A
    # the FvK strip at the same load is far off (its range of validity is small slopes)
    fvk = R.strip_solution(ref.load, THIN, A)
    assert fvk.center_deflection < 0.8 * ref.center_deflection


@pytest.mark.slow
def test_long_window_strip_level_1():
    _, _, _, err = strip_case(THIN, level=1)
    assert abs(err["centre"]) < 0.005 and err["profile"] < 0.005 and err["u"] < 0.01


# ---- convergence under refinement at finite strain ----------------------------------------------
@pytest.mark.slow
def test_strip_converges_to_the_exact_solution():
    # tau = 1 um: the bending layer (0.6 um, 1/beta = 7e-4) is far below the mesh size, so the
    # discrete problem is the membrane's; the error against the exact arc falls fast (measured:
    # centre 2.6e-4 -> 7e-6, profile 1.1e-3 -> 6e-5, in-plane 8e-3 -> 4e-4 from level 0 to 1, order
    # > 4) and, at level 2, stops at the bending correction (~1e-4), which the reference has not
    thin = Membrane(model="neo-hookean", thickness=1e-6)
    e0 = strip_case(thin, level=0)[3]
    e1 = strip_case(thin, level=1)[3]
    for key in ("centre", "profile", "u"):
        order = math.log2(abs(e0[key]) / abs(e1[key]))
        assert order > 2.0, (key, e0[key], e1[key])
    assert abs(e1["centre"]) < 1e-4 and e1["profile"] < 3e-4 and e1["u"] < 2e-3


@pytest.mark.slow
def test_square_window_converges_at_finite_strain():
    # the paper's membrane on a 0.35 mm window (tau/w = 0.1) at 100 kPa: max strain 0.25, slope 1.
    # The bending layer at the clamped edges, l_b = sqrt(B/T) ~ 20 um, is resolved from level 2 on
    # (h = 17.5 um); on the 0.96 mm window it is resolved only at level 3 (l_b ~ 25 um, h = 24 um)
    # and levels 1-3 oscillate by 0.07 % (FvK likewise), so no order can be observed there.
    # Measured, levels 1-3: order 0.71 (centre, GCI 0.4 %), 1.02 (mean, GCI 0.8 %); levels 2-4:
    # 1.47 and 1.56 (GCI 0.05 %, 0.14 %): the order grows towards the asymptotic range.
    from fsi_knot.analysis.gci import grid_convergence

    w = 0.35e-3
    levels = (1, 2, 3)
    res = [solve(NH, 1e5, level=k, width=w, length=w)[1] for k in levels]
    h = [w / (5 * 2**k) for k in levels]
    for f in ([r.center_deflection for r in res], [r.mean_deflection for r in res]):
        gc = grid_convergence(h, f)
        assert gc.status == "asymptotic" and gc.order > 0.5, gc
        assert gc.gci < 0.01
    assert res[-1].max_strain > 0.2 and res[-1].max_slope > 0.9


# ---- contact ------------------------------------------------------------------------------------
def contact_run(channel, q, eps, level=1):
    solver, res = solve(
        NH,
        q,
        level=level,
        eps_gap=eps,
        lower_depth=S.channel_depth(channel, "lower"),
        upper_depth=S.channel_depth(channel, "upper"),
    )
    # the gap at the surface's actual position X + u(X), at the dofs and between them: within
    # 1e-3 h0 of the gap line everywhere, and touching
    X = np.concatenate(
        [solver.Vz.tabulate_dof_coordinates()[:, :2], np.random.default_rng(3).uniform(-A / 2, A / 2, (4000, 2))]
    )
    x = X + solver.displacement_at(X)
    gap = (1 - eps) * channel.depth(x[:, 0]) - solver.deflection_at(X)
    assert -1e-3 * channel.height <= gap.min() <= 0
    assert res.contact_fraction is not None and res.contact_fraction > 0
    return solver, res


def test_contact_with_rectangular_channel_beyond_the_free_limit_pressure():
    # 80 kPa: beyond the free membrane's limit pressure (about 52 kPa on this window: no equilibrium
    # without the floor); the in-plane motion is 4.5 % of w here
    ch = Channel(shape="rectangular")
    solver, res = contact_run(ch, 8e4, 0.02)
    assert res.max_deflection == pytest.approx(0.98 * ch.height, abs=1e-3 * ch.height)
    assert 0.3 < res.contact_fraction < 0.5
    moved = solver.deformed_positions() - solver.Vz.tabulate_dof_coordinates()[:, :2]
    assert np.max(np.abs(moved)) > 0.02 * A


@pytest.mark.slow
def test_contact_with_conforming_channel():
    # the gap holds at the membrane point's actual position X + u(X) (u outwards, up to 0.1 w
    # here), over the parabolic floor (the reference-point bounds of before passed the gap line by
    # up to 5.9 eps h0 at 80 kPa)
    ch = Channel(shape="conforming")
    solver, res = contact_run(ch, 8e4, 0.05)
    assert 0.2 < res.contact_fraction < 0.6
    assert res.max_deflection <= (0.95 + 1e-3) * ch.height


# ---- edges, symmetry, warm starts ---------------------------------------------------------------
@pytest.fixture(scope="module")
def square_pm():
    """Square window, level 1, q = +/- 10 kPa with the neo-Hookean law."""
    mesh = S.window_mesh(A, A, 1)
    sp, sm = S.MembraneSolver(mesh, NH), S.MembraneSolver(mesh, NH)
    return sp, sp.solve(1e4), sm, sm.solve(-1e4)


def test_follower_load_sign_gives_mirror_deflection(square_pm):
    _, rp, _, rm = square_pm
    assert_mirrored_load_pair(rp, rm)


def test_neo_hookean_square_has_fourfold_symmetry(square_pm):
    sp, rp = square_pm[:2]
    assert_square_symmetry(sp, rp, A)
    # the deflection above window points: the inverse of X -> X + u(X), consistent at the dofs
    zs = sp.spatial_zeta()
    x = sp.deformed_positions()
    tol = 1e-9 * rp.max_abs_deflection
    assert np.allclose(sp.spatial_deflection_at(x[::7]), rp.zeta.x.array[::7], rtol=0, atol=tol)
    assert np.max(zs.x.array) == pytest.approx(rp.max_deflection, rel=1e-9)
    off = np.abs(zs.x.array - rp.zeta.x.array)
    assert np.max(off) > 0.01 * rp.max_abs_deflection  # the material has moved outwards
    # what a fluid over the window should see, and where its pressure acts, per law
    assert np.array_equal(sp.surface_zeta().x.array, zs.x.array)
    assert np.array_equal(sp.load_points(), x)
    fvk = S.MembraneSolver(sp.mesh, PAPER)
    fvk.solve(1e4)
    assert np.array_equal(fvk.surface_zeta().x.array, fvk.zeta.x.array)
    assert np.array_equal(fvk.load_points(), fvk.Vz.tabulate_dof_coordinates()[:, :2])
    # the displaced volume counts the in-plane motion (the graph over the window, not over X): the
    # material moves outwards, stretching the deep centre, so it exceeds the mean of ζ over X
    from fsi_knot.fem.compat import dolfinx

    over_X = dolfinx.fem.assemble_scalar(dolfinx.fem.form(rp.zeta * ufl.dx)) / A**2
    assert rp.mean_deflection > 1.005 * over_X


def test_neo_hookean_is_softer_than_fvk_at_large_load_and_warm_starts(square_pm):
    sp, rp = square_pm[:2]
    fvk = S.MembraneSolver(sp.mesh, PAPER).solve(1e4)
    assert rp.center_deflection > 1.05 * fvk.center_deflection  # strain softening of the NH law
    warm = sp.solve(1.1e4)
    assert warm.converged and warm.load_steps == 1 and warm.newton_iterations <= 6
    cold = S.MembraneSolver(sp.mesh, NH).solve(1.1e4)
    assert warm.center_deflection == pytest.approx(cold.center_deflection, rel=1e-8)
    sp.solve(1e4)  # leave the fixture's state as it was


def test_sliding_edges_with_neo_hookean():
    # the edges keep their normal position and slide along themselves; unlike FvK (0.2 % softer),
    # the neo-Hookean centre deflection hardly changes (+0.07 % at 20 kPa, level 1)
    mesh = S.window_mesh(A, A, 1)
    imm = S.MembraneSolver(mesh, NH).solve(2e4)
    solver = S.MembraneSolver(mesh, NH.replace(edges="sliding"))
    sli = solver.solve(2e4)
    assert imm.converged and sli.converged
    assert sli.center_deflection == pytest.approx(imm.center_deflection, rel=0.01)
    X = solver.Vz.tabulate_dof_coordinates()[:, :2]
    edge = X[np.abs(np.abs(X[:, 0]) - A / 2) < 1e-9 * A]
    u = solver.displacement_at(edge)
    assert np.max(np.abs(u[:, 0])) < 1e-12 * A and np.max(np.abs(u[:, 1])) > 1e-3 * A


def test_the_surface_above_a_window_point_inverts_the_in_plane_map_by_newton(monkeypatch):
    """A manufactured state: u = (c (a^2 - X^2), 0) (exact in P2; |du/dX| up to 2ca = 0.4, the
    pressed conforming membrane's), zeta = X. The surface above x is then zeta(X*) = X*, X* the
    root of c X^2 - X + (x - c a^2) = 0 near x; Newton reaches it to 1e-12 of the window in a few
    evaluations, where the fixed point X <- x - u(X) (rate 0.4) needed about 30."""
    a, c = A / 2, 0.2 / (A / 2)
    solver = S.MembraneSolver(S.window_mesh(A, A, 0), NH)
    u = interpolated(solver.Vu, lambda X: np.stack([c * (a**2 - X[0] ** 2), 0 * X[0]]))
    z = interpolated(solver.Vz, lambda X: X[0].copy())
    solver._w.x.array[solver._u_map] = u.x.array / solver._U
    solver._w.x.array[solver._z_map] = z.x.array / solver._Z
    calls = []
    evaluate = solver._all_values_at
    monkeypatch.setattr(solver, "_all_values_at", lambda *args: calls.append(1) or evaluate(*args))
    x = np.random.default_rng(3).uniform(-a, a, (500, 2))
    exact = (1 - np.sqrt(1 - 4 * c * (x[:, 0] - c * a**2))) / (2 * c)
    assert np.max(np.abs(solver.spatial_deflection_at(x) - exact)) < 1e-11 * A
    assert len(calls) <= 7  # Newton's iterations (each evaluates zeta too)


def interpolated(V, f):
    """A dolfinx Function on V interpolating f (points (3, n) -> values)."""
    out = S.dolfinx.fem.Function(V)
    out.interpolate(f)
    return out
