"""The pre-stressed references (pure numpy/scipy): the clamped strip with axial tension and
self-consistent stretching, the string, the tensioned rectangle."""

import math

import numpy as np
import pytest

from fsi_knot.core.params import Membrane
from fsi_knot.membrane import reference as R

W = 0.96e-3
PAPER = Membrane()


def classical(q, N0, B, w, x):
    """B ζ'''' − N0 ζ'' = q, ζ = ζ' = 0 at x = ±L (L = w/2), k = sqrt(N0/B): the textbook form
    ``q (L² − x²) / (2 N0) + q L (cosh kx − cosh kL) / (N0 k sinh kL)``."""
    L, k = w / 2, math.sqrt(N0 / B)
    return q * (L**2 - x**2) / (2 * N0) + q * L * (np.cosh(k * x) - math.cosh(k * L)) / (N0 * k * math.sinh(k * L))


@pytest.mark.parametrize("beta0", [0.5, 4.0, 40.0])
def test_small_load_prestressed_strip_is_the_classical_strip_with_axial_tension(beta0):
    B = PAPER.bending_stiffness
    m = Membrane(prestress=beta0**2 * B / W**2)
    q = 1e-5  # the elastic tension is ~1e-12 of N0 or less
    s = R.strip_solution(q, m, W)
    assert s.tension == pytest.approx(m.prestress, rel=1e-8) and s.beta == pytest.approx(beta0, rel=1e-8)
    x = np.linspace(-W / 2, W / 2, 41)
    ref = classical(q, m.prestress, B, W, x)
    assert np.max(np.abs(s.deflection(x) - ref)) < 1e-8 * ref[20]
    assert R.strip_solution(0.0, m, W).tension == m.prestress


@pytest.mark.parametrize("q", [50.0, 2e3, 4e4])
@pytest.mark.parametrize("N0", [0.1, 5.0])
def test_prestressed_strip_tension_is_the_prestress_plus_the_stretching(q, N0):
    m = Membrane(prestress=N0)
    s = R.strip_solution(q, m, W)
    x = np.linspace(-W / 2, W / 2, 20001)
    _, df = R.strip_profile(x / W, s.beta)
    slope = q * W**3 / m.bending_stiffness * df
    stretching = m.stretching_stiffness / (2 * W) * np.trapz(slope**2, x)
    assert N0 + stretching == pytest.approx(s.tension, rel=1e-6)
    # more tension than without pre-stress, less than the two added; even in q
    bare = R.strip_solution(q, PAPER, W)
    assert bare.tension < s.tension < bare.tension + N0
    assert R.strip_solution(-q, m, W).center_deflection == pytest.approx(-s.center_deflection, rel=1e-12)


def test_zero_prestress_is_the_strip_without_it():
    for q in (1e-3, 2e3, 1e6):
        assert R.strip_solution(q, Membrane(prestress=0.0), W) == R.strip_solution(q, PAPER, W)


def test_large_prestress_is_the_string():
    m = Membrane(prestress=1e4)  # beta0 = 1270
    q = 10.0
    s = R.strip_solution(q, m, W)
    x = np.linspace(-W / 2, W / 2, 11)
    string = R.string_deflection(q, m.prestress, W, x)
    assert string[5] == pytest.approx(q * W**2 / (8 * m.prestress), rel=1e-14)
    # the clamped boundary layers take 4/beta of the centre deflection (as without pre-stress)
    assert s.center_deflection == pytest.approx(string[5] * (1 - 4 / s.beta), rel=1e-5)
    X = x + W / 2
    assert np.allclose(string, q * X * (W - X) / (2 * m.prestress), rtol=1e-12, atol=1e-25)


def test_tensioned_rectangle_solves_the_membrane_equation():
    q, T, a, b = 3.0, 0.7, W, 1.7 * W
    f = lambda x, z: R.tensioned_rectangle_deflection(q, T, a, b, x, z)  # noqa: E731
    # -T Laplacian = q at interior points (finite differences), zero on the edges
    h = 1e-3 * a
    x, z = np.array([0.0, 0.2 * a, -0.35 * a]), np.array([0.0, -0.3 * b, 0.4 * b])
    lap = (f(x + h, z) + f(x - h, z) + f(x, z + h) + f(x, z - h) - 4 * f(x, z)) / h**2
    assert np.allclose(-T * lap, q, rtol=1e-4)
    s = np.linspace(-0.5, 0.5, 9)
    edge = np.abs(np.r_[f(a / 2, s * b), f(s * a, -b / 2)])
    assert np.max(edge) < 1e-7 * f(0.0, 0.0)  # the series converges like n^-2 on the ends z = ±b/2
    # the square is symmetric in x <-> z (the series is not written so), long ones tend to the string
    p = np.array([0.31, -0.12]) * a
    sq = lambda x, z: R.tensioned_rectangle_deflection(q, T, a, a, x, z)  # noqa: E731
    assert sq(p[0], p[1]) == pytest.approx(sq(p[1], p[0]), rel=1e-10)
    assert R.tensioned_rectangle_deflection(q, T, a, 8 * a, 0.1 * a, 0.0) == pytest.approx(
        R.string_deflection(q, T, a, 0.1 * a), rel=1e-5
    )
    # the square's centre, -∇²ζ = 1 on a unit square: 0.0736713 (half the Prandtl stress function
    # of a square bar in torsion, 0.1473 a²; Timoshenko & Goodier §109)
    assert sq(0.0, 0.0) * T / (q * a**2) == pytest.approx(0.0736713, rel=2e-6)
