"""A uniform in-plane membrane pre-stress N0 (``membrane.prestress``, dolfinx): the tension-dominated
limit against the exact tensioned membrane, the pre-tensioned plate against the classical clamped
strip with axial tension (and its rate under refinement), N0 = 0 is the law without the term, the
two laws agree at small deflection, the flat pre-stressed state is in equilibrium."""

import math

import numpy as np
import pytest

from fsi_knot.core.errors import InputError
from fsi_knot.core.params import Membrane
from fsi_knot.core.scene import scene_from_dict, scene_to_toml
from fsi_knot.membrane import reference as R

pytestmark = pytest.mark.fem

ufl = pytest.importorskip("ufl")
S = pytest.importorskip("fsi_knot.membrane.solver")
from fsi_knot.membrane import forms, laws  # noqa: E402

A = 0.96e-3  # the paper's window side (m)
PAPER = Membrane()
MODELS = ("fvk", "neo-hookean")


def solve(membrane, q, level, width=A, length=A):
    solver = S.MembraneSolver(S.window_mesh(width, length, level), membrane)
    res = solver.solve(q)
    assert res.converged
    return solver, res


# ---- the parameter ------------------------------------------------------------------------------
@pytest.mark.parametrize("value", [-1e-3, float("nan"), 2e6, "1 N/m"])
def test_bad_prestress_is_a_one_line_error_naming_the_field(value):
    with pytest.raises(InputError) as exc:
        Membrane(prestress=value)
    msg = str(exc.value)
    assert "membrane.prestress" in msg and "N/m" in msg and "\n" not in msg


def test_prestress_has_units_at_the_edges():
    sc = scene_from_dict({"membrane": {"prestress": "250 mN/m"}})
    assert sc.device.membrane.prestress == pytest.approx(0.25, rel=1e-15)
    assert scene_from_dict(__import__("tomllib").loads(scene_to_toml(sc))) == sc.replace(source="")
    with pytest.raises(InputError, match=r"membrane\.prestress.*N/m"):
        scene_from_dict({"membrane": {"prestress": "1 kPa"}})


# ---- (a) the tension-dominated limit ------------------------------------------------------------
#: a very thin, soft membrane under a large pre-tension: bending length sqrt(B/N0) = 3e-5 of the
#: window, elastic tension ~1e-7 N0 at the load below (slopes 0.008)
STRING = dict(thickness=1e-6, E=1e4, prestress=1.0)
Q_STRING = 8 * 1.0 * 0.002 / A  # centre deflection of the string: 0.002 w


def _string_error(model, level):
    m = Membrane(model=model, **STRING)
    solver, res = solve(m, Q_STRING, level)
    x = np.linspace(-A / 2, A / 2, 13)
    pts = np.c_[x, 0.3 * x[::-1]]
    ref = lambda p: R.tensioned_rectangle_deflection(Q_STRING, m.prestress, A, A, p[:, 0], p[:, 1])  # noqa: E731
    zc = float(ref(np.zeros((1, 2)))[0])
    profile = np.max(np.abs(solver.deflection_at(pts) - ref(pts))) / zc
    return res.center_deflection / zc - 1.0, profile


@pytest.mark.parametrize("model", MODELS)
def test_tension_dominated_membrane_is_the_exact_tensioned_membrane(model):
    """−N0 ∇²ζ = q on the clamped square (`reference.tensioned_rectangle_deflection`; its long
    limit is the string q X (w − X) / (2 N0)): the deflection is set by N0 alone, to 4e-5 (centre)
    and 2e-4 (a diagonal profile) at level 1, and converges under refinement (P2: faster than h²)."""
    (c0, p0), (c1, p1) = [_string_error(model, k) for k in (0, 1)]
    # measured: centre -2.6e-4 / -1.7e-5 (FvK), -1.2e-5 (neo-Hookean); profile 1.2e-3 / 1.2e-4
    assert abs(c1) < 4e-5 and p1 < 2e-4
    assert math.log2(abs(c0) / abs(c1)) > 2.0 and math.log2(p0 / p1) > 2.0
    # a pre-stress twice as large halves the deflection (no elastic tension in this limit)
    m2 = Membrane(model=model, **{**STRING, "prestress": 2.0})
    _, r2 = solve(m2, Q_STRING, 1)
    _, r1 = solve(Membrane(model=model, **STRING), Q_STRING, 1)
    assert r2.center_deflection == pytest.approx(0.5 * r1.center_deflection, rel=1e-5)


# ---- (b) the pre-tensioned plate ----------------------------------------------------------------
#: the paper's membrane with beta0 = w sqrt(N0/B) = 4: bending and the pre-stress both matter (the
#: centre deflection is 0.72 of the plate's without pre-stress), at 1 Pa (0.008 tau: linear)
BETA0 = 4.0
PLATE = Membrane(prestress=BETA0**2 * PAPER.bending_stiffness / A**2)
ASPECT = 6  # the mid-section of a long window is the strip (end effects ~ exp(-pi b / 2w) ~ 1e-4)


def _plate_error(level, membrane=PLATE, q=1.0):
    solver, res = solve(membrane, q, level, A, ASPECT * A)
    ref = R.strip_solution(q, membrane, A)
    x = np.linspace(-A / 2, A / 2, 21)
    z = solver.deflection_at(np.c_[x, np.zeros_like(x)])
    return res.center_deflection / ref.center_deflection - 1.0, np.max(np.abs(z - ref.deflection(x))) / abs(
        ref.center_deflection
    )


def test_pretensioned_plate_is_the_clamped_strip_with_axial_tension():
    """B ζ'''' − N0 ζ'' = q, ζ = ζ' = 0 at ±w/2 (closed form in sinh/cosh, k = sqrt(N0/B)): the
    window's mid-section at levels 0 and 1, and the error falls at close to the C0-IP rate."""
    ref = R.strip_solution(1.0, PLATE, A)
    assert ref.beta == pytest.approx(BETA0, rel=1e-3)  # T = N0: the elastic tension is 6e-5 of it
    bare = R.strip_solution(1.0, PAPER, A).center_deflection
    assert ref.center_deflection < 0.8 * bare  # the pre-stress is no small correction here
    (c0, _), (c1, p1) = _plate_error(0), _plate_error(1)
    assert c0 < 0 and c1 < 0  # C0-IP on P2 is stiff, as for the clamped plate without pre-stress
    assert abs(c1) < 0.02 and p1 < 0.02
    assert math.log2(c0 / c1) > 1.3


@pytest.mark.slow
def test_pretensioned_plate_converges_at_its_rate():
    """Levels 1-3 (measured -1.73 %, -0.50 %, -0.13 %): the centre error falls like h^2 (C0-IP on
    P2), as the clamped square's without pre-stress (`test_clamped_square_convergence_rate`)."""
    err = [_plate_error(k)[0] for k in (1, 2, 3)]
    rates = [math.log2(err[i] / err[i + 1]) for i in range(2)]
    assert all(e < 0 for e in err) and abs(err[2]) < 2e-3
    assert 1.5 < rates[0] < 2.5 and 1.7 < rates[1] < 2.3


def test_pretensioned_strip_at_large_load_adds_the_elastic_tension():
    """At 20 kPa the tension is N0 plus the stretching's (T = N0 + (C/2w) ∫ ζ'² dx, the strip of
    `reference.strip_solution`: 10.8 N/m), with N0 = 5 N/m about half of it: FvK's N = N0 I + N(ε)
    at finite deflection (0.19 mm, beta = 42)."""
    m = Membrane(prestress=5.0)
    ref = R.strip_solution(2e4, m, A)
    assert 2.0 < ref.tension / m.prestress < 2.4
    centre, profile = _plate_error(1, m, 2e4)  # measured +0.64 %, 0.73 % (+0.58 % at N0 = 0)
    assert abs(centre) < 0.01 and profile < 0.01
    # without the pre-stress the strip deflects 22 % more: the tolerance above sees N0
    assert R.strip_solution(2e4, PAPER, A).center_deflection > 1.2 * ref.center_deflection


# ---- (c) N0 = 0 is the law without pre-stress ---------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
def test_zero_prestress_is_the_law_without_the_term(model):
    """N0 = 0 compiles the forms of the law without pre-stress (the same UFL signature: every
    result bit for bit today's), and the solution is continuous in N0 at 0."""
    mesh = S.window_mesh(A, A, 0)
    V = S.mixed_space(mesh, ("Lagrange", 2, 2), ("Lagrange", 2, None))
    w = S.dolfinx.fem.Function(V)
    u, z = ufl.split(w)
    zero = laws.membrane_law(Membrane(model=model))
    assert "N0" not in zero.constants
    tiny = laws.membrane_law(Membrane(model=model, prestress=1e-3))
    assert tiny.constants["N0"] == 1e-3
    if model == "fvk":
        bare = forms.membrane_energy(u, z, zero.constants["C"], 0.5)
    else:
        from fsi_knot.membrane.laws.neo_hookean import stretching_energy_density

        dx = ufl.dx(metadata={"quadrature_degree": zero.quadrature_degree})
        bare = stretching_energy_density(forms.green_lagrange_strain(u, z), zero.constants["mu_tau"]) * dx
    bare = bare + forms.bending_energy(z, zero.constants["B"], 0.5, zero.constants["alpha"], mesh)
    assert zero.strain_energy(u, z, mesh).signature() == bare.signature()
    assert tiny.strain_energy(u, z, mesh).signature() != bare.signature()
    # continuity at 0: a pre-stress of 1e-9 of the plate's beta0 = 4 value moves the solution by ~1e-10
    q = 1.0
    _, r0 = solve(Membrane(model=model), q, 1)
    _, r_eps = solve(Membrane(model=model, prestress=1e-9 * PLATE.prestress), q, 1)
    _, r_plate = solve(Membrane(model=model, prestress=PLATE.prestress), q, 1)
    rel = r_eps.center_deflection / r0.center_deflection - 1.0
    assert -1e-8 < rel < 0.0
    assert r_plate.center_deflection < 0.9 * r0.center_deflection


# ---- (d) the two laws agree at small deflection -------------------------------------------------
@pytest.mark.parametrize("prestress", [PLATE.prestress, 2.0])
def test_both_laws_agree_at_small_deflection_with_prestress(prestress):
    """Square window, the paper's membrane, N0 at beta0 = 4 and at 2 N/m (beta0 = 18: tension-
    dominated), centre deflection 0.05 tau: FvK's N0 tr(ε) and the neo-Hookean surface tension
    N0 (J_s − 1) have the same linearisation, so the laws differ by terms of the order of the
    strain, as without pre-stress (`test_small_load_neo_hookean_equals_fvk`)."""
    fvk_m, nh_m = Membrane(prestress=prestress), Membrane(prestress=prestress, model="neo-hookean")
    _, probe = solve(fvk_m, 1.0, 0)
    q = 0.05 * PAPER.thickness / probe.center_deflection
    _, fvk = solve(fvk_m, q, 1)
    _, nh = solve(nh_m, q, 1)
    assert fvk.center_deflection == pytest.approx(0.05 * PAPER.thickness, rel=0.05)
    # measured: 3e-7 and 6e-6, at a largest strain of 1.2e-5
    assert abs(nh.center_deflection / fvk.center_deflection - 1) < min(2 * nh.max_strain, 1e-4)
    assert nh.max_slope == pytest.approx(fvk.max_slope, rel=1e-3)
    # and the pre-stress matters at this load: without it both deflect more
    _, bare = solve(PAPER, q, 1)
    assert bare.center_deflection > 1.2 * fvk.center_deflection


# ---- the flat pre-stressed state ----------------------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("edges", ["immovable", "sliding"])
def test_flat_prestressed_membrane_is_in_equilibrium(model, edges):
    """A uniform N0 is self-equilibrated in the plane: at zero load the flat, undisplaced state has
    zero residual (no in-plane motion, no deflection), for both in-plane edge conditions; a load
    then deflects it."""
    solver = S.MembraneSolver(S.window_mesh(A, A, 0), Membrane(model=model, edges=edges, prestress=3.0))
    x = S.petsc_vec(solver._w).duplicate()
    x.set(0.0)
    b = x.duplicate()
    solver._residual(None, x, b)
    unit = solver._unit_load_norm()  # the scaled load vector of 1 Pa
    assert b.norm() <= 1e-12 * 1e3 * unit  # round-off against a load of 1 kPa (measured 2e-15)
    # loaded, then unloaded: back to the flat, undisplaced state
    loaded = solver.solve(1e3)
    assert loaded.converged and loaded.center_deflection > 0.1 * PAPER.thickness
    res = solver.solve(0.0)
    assert res.converged and res.max_abs_deflection < 1e-9 * loaded.max_abs_deflection
    assert np.max(np.abs(solver.u.x.array)) < 1e-9 * loaded.max_abs_deflection
