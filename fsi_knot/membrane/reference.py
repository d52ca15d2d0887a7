"""Analytic and semi-analytic membrane references (pure numpy/scipy, SI units).

- `CLAMPED_SQUARE_COEFF` and `clamped_plate_coefficient`: small-deflection (Kirchhoff) clamped
  rectangular plate under uniform load, centre deflection ``alpha q a^4 / B`` (a = shorter side).
  The square value 0.00126532 is the converged series value (Timoshenko & Woinowsky-Krieger
  Table 35 print 0.00126; Taylor & Govindjee 2004 give 0.0012653). The function computes alpha
  for any aspect ratio by Chebyshev collocation of the clamped biharmonic problem.
- `strip_solution`: the paper's §3.1 long strip (width w, clamped at x = ±w/2) with bending
  and a self-consistent tension ``T = N0 + (C / 2w) ∫ ζ'^2 dx``, solved exactly for T by a scalar
  root find. ``C = E τ / (1 - ν²)`` (plane strain, the limit a long clamped window tends to) by
  default, or ``E τ`` as printed in the paper (``plane_strain=False``); N0 the membrane's
  pre-stress (``membrane.prestress``, 0 by default). At N0 > 0 and a vanishing load T = N0: the
  classical clamped strip under a uniform load with axial tension, ``B ζ'''' − N0 ζ'' = q``
  (`strip_profile`, closed form in sinh/cosh with β = w sqrt(N0/B)); for ``β ≫ 1`` the string
  ``ζ = q (w²/4 − x²) / (2 N0)`` (`string_deflection`).

Note: the paper prints the bending limit as ``Δp (x-w/2)^2 (x+w/2)^2 / (96 B)``; the clamped beam
gives ``/(24 B)`` (centre ``Δp w^4 / (384 B)``), which is what the exact profile tends to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..core.params import Membrane

#: centre deflection of a clamped square plate, uniform load: zeta_c = coeff * q a^4 / B
CLAMPED_SQUARE_COEFF = 0.00126532
#: clamped strip (beam) in the bending limit: zeta_c = q w^4 / (384 B)
CLAMPED_STRIP_COEFF = 1.0 / 384.0

_SMALL_BETA = 0.25  # below: Taylor series of the profile in beta^2 (the closed form cancels)


def linear_center_deflection(q: float, membrane: Membrane, a: float, b: float | None = None) -> float:
    """Small-deflection centre deflection (m) of a clamped a x b plate under uniform load q (Pa)."""
    b = a if b is None else b
    short = min(a, b)
    return clamped_plate_coefficient(max(a, b) / short) * q * short**4 / membrane.bending_stiffness


def _cheb(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev differentiation matrix and points on [-1, 1] (Trefethen, Spectral Methods, cheb.m)."""
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.hstack([2.0, np.ones(n - 1), 2.0]) * (-1.0) ** np.arange(n + 1)
    dx = x[:, None] - x[None, :]
    d = np.outer(c, 1.0 / c) / (dx + np.eye(n + 1))
    d -= np.diag(d.sum(axis=1))
    return d, x


def _clamped_operators(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Second and fourth derivatives on interior Chebyshev points for u = (1-x^2) v, v(±1) = 0.

    This representation satisfies u = u' = 0 at x = ±1 (Trefethen, program p38).
    """
    d, x = _cheb(n)
    d2, d3, d4 = d @ d, d @ d @ d, d @ d @ d @ d
    s = np.diag(np.hstack([0.0, 1.0 / (1.0 - x[1:-1] ** 2), 0.0]))
    one = np.diag(1.0 - x**2)
    d2c = (one @ d2 - 4.0 * np.diag(x) @ d - 2.0 * np.eye(n + 1)) @ s
    d4c = (one @ d4 - 8.0 * np.diag(x) @ d3 - 12.0 * d2) @ s
    return d2c[1:-1, 1:-1], d4c[1:-1, 1:-1]


def clamped_plate_coefficient(aspect: float = 1.0, n: int = 28) -> float:
    """alpha in ``zeta_c = alpha q a^4 / B`` for a clamped a x (aspect a) plate, aspect >= 1.

    Chebyshev collocation of ``B ∇⁴ζ = q`` with ζ = ∂ζ/∂n = 0 on all edges, ``n`` points per
    direction (spectrally accurate: 1e-8 relative at the default n for aspect <= 10).
    """
    if not aspect >= 1.0:
        raise ValueError(f"aspect = {aspect!r}: must be >= 1 (a is the shorter side)")
    n = n + (n % 2)  # even: x = 0 is a node
    d2, d4 = _clamped_operators(n)
    eye = np.eye(n - 1)
    sx, sz = 2.0, 2.0 / aspect  # d/dx = (2/a) d/dX with a = 1
    op = sx**4 * np.kron(d4, eye) + 2.0 * sx**2 * sz**2 * np.kron(d2, d2) + sz**4 * np.kron(eye, d4)
    zeta = np.linalg.solve(op, np.ones((n - 1) ** 2)).reshape(n - 1, n - 1)
    return float(zeta[n // 2 - 1, n // 2 - 1])


# ----------------------------------------------------------------------------- strip (§3.1)
def strip_profile(xi, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Dimensionless clamped-strip profile f(ξ) and f'(ξ), ξ = x / w in [-1/2, 1/2].

    f solves ``f'''' - β² f'' = 1``, f = f' = 0 at ξ = ±1/2, so that
    ``ζ(x) = (q w⁴ / B) f(x / w)`` (paper eq. for ζ(x) with β = w sqrt(T / B)). Evaluated in an
    overflow-free exponential form for β >= 0.25 and by its Taylor series in β² below
    (both accurate to ~3e-10 relative at the switch).
    """
    xi = np.asarray(xi, dtype=float)
    if beta < 0:
        raise ValueError("beta must be >= 0")
    if beta < _SMALL_BETA:
        b2 = beta**2
        den = 1.0 + b2 / 24.0 + b2**2 / 1920.0 + b2**3 / 322560.0
        x2 = xi**2
        f = (
            -(x2 - 0.25) / 2.0 * (1.0 / 24.0 + b2 / 1920.0 + b2**2 / 322560.0)
            + (x2**2 - 1.0 / 16.0) / 24.0
            + b2 * (x2**3 - 1.0 / 64.0) / 720.0
            + b2**2 * (x2**4 - 1.0 / 256.0) / 40320.0
        ) / den
        df = (
            xi
            * (
                (x2 / 6.0 - 1.0 / 24.0)
                + b2 * (x2**2 / 120.0 - 1.0 / 1920.0)
                + b2**2 * (x2**3 / 5040.0 - 1.0 / 322560.0)
            )
            / den
        )
        return f, df
    a = np.abs(xi)
    em = math.exp(-beta)
    # cosh(beta xi)/sinh(beta/2), cosh(beta/2)/sinh(beta/2), sinh(beta xi)/sinh(beta/2), overflow-free
    ch = np.exp(beta * (a - 0.5)) * (1.0 + np.exp(-2.0 * beta * a)) / (1.0 - em)
    coth = (1.0 + em) / (1.0 - em)
    sh = np.sign(xi) * np.exp(beta * (a - 0.5)) * (1.0 - np.exp(-2.0 * beta * a)) / (1.0 - em)
    f = (0.25 - xi**2) / (2.0 * beta**2) + (ch - coth) / (2.0 * beta**3)
    df = -xi / beta**2 + sh / (2.0 * beta**2)
    return f, df


def strip_slope_integral(beta: float) -> float:
    """I(β) = ∫_{-1/2}^{1/2} f'(ξ)² dξ (closed form for β >= 2, Gauss-Legendre below)."""
    if beta >= 2.0:
        em = math.exp(-beta)
        coth = (1.0 + em) / (1.0 - em)
        inv_s2 = 0.0 if beta > 700 else 1.0 / math.sinh(beta / 2.0) ** 2
        return 2.0 * (1.0 / (24.0 * beta**4) - 3.0 * coth / (8.0 * beta**5) + 1.0 / beta**6 - inv_s2 / (16.0 * beta**4))
    t, wt = np.polynomial.legendre.leggauss(40)
    xi = 0.25 * (t + 1.0)  # [0, 1/2]; f'^2 is even
    _, df = strip_profile(xi, beta)
    return float(2.0 * 0.25 * np.sum(wt * df**2))


@dataclass(frozen=True)
class StripSolution:
    """Clamped strip with bending and self-consistent tension (SI).

    Attributes: width w (m), load q (Pa), bending stiffness B (N m), stretching stiffness C used
    in the tension (N/m), tension T (N/m), beta = w sqrt(T / B), centre deflection (m).
    """

    width: float
    load: float
    bending_stiffness: float
    stretching_stiffness: float
    tension: float
    beta: float
    center_deflection: float

    def deflection(self, x) -> np.ndarray:
        """ζ(x) (m) at x (m), |x| <= w/2 (positive in the direction of the load)."""
        if self.load == 0.0:
            return np.zeros_like(np.asarray(x, dtype=float))
        f, _ = strip_profile(np.asarray(x, dtype=float) / self.width, self.beta)
        return self.load * self.width**4 / self.bending_stiffness * f


def strip_solution(q: float, membrane: Membrane, width: float, *, plane_strain: bool = True) -> StripSolution:
    """Solve ``B ζ'''' - T ζ'' = q``, ζ = ζ' = 0 at ±w/2, ``T = N0 + (C/2w) ∫ ζ'^2 dx`` for T.

    ``C = E τ/(1-ν²)`` when ``plane_strain`` (a long window), else ``E τ`` (the paper's eq.);
    ``N0 = membrane.prestress``. With ζ = (q w⁴/B) f(x/w; β) and T = β² B / w², the tension
    condition reads ``(β² − β0²) / I(β) = C q² w⁸ / (2 B³)``, β0 = w sqrt(N0/B), whose left side
    increases monotonically from 0 to ∞ for β > β0; solved for ln β (N0 = 0) or ln(β² − β0²)
    (N0 > 0) by Brent's method. Sign of q gives the sign of ζ (T is even in q).
    """
    B = membrane.bending_stiffness
    C = membrane.stretching_stiffness if plane_strain else membrane.E * membrane.thickness
    N0 = membrane.prestress
    if q == 0.0:
        return StripSolution(width, 0.0, B, C, N0, width * math.sqrt(N0 / B), 0.0)
    rhs = math.log(C) + 2.0 * math.log(abs(q)) + 8.0 * math.log(width) - math.log(2.0) - 3.0 * math.log(B)
    if N0 > 0.0:
        return _prestressed_strip(q, width, B, C, N0, rhs)

    def g(lnb: float) -> float:
        b = math.exp(lnb)
        return 2.0 * lnb - math.log(strip_slope_integral(b)) - rhs

    lo, hi = -30.0, 30.0
    if g(lo) > 0.0:  # vanishing tension: pure bending to machine precision
        beta = 0.0
    else:
        beta = math.exp(brentq(g, lo, hi, xtol=1e-14, rtol=1e-14, maxiter=200))
    f0, _ = strip_profile(np.array([0.0]), beta)
    zc = q * width**4 / B * float(f0[0])
    return StripSolution(width, q, B, C, beta**2 * B / width**2, beta, zc)


def _prestressed_strip(q: float, width: float, B: float, C: float, N0: float, rhs: float) -> StripSolution:
    """`strip_solution` with a pre-stress: the root of ``g(s) = s − ln I(β(s)) − rhs``, ``β² = β0²
    + e^s``, increasing in s (I decreases with β); ``g >= 0`` from ``s = rhs + ln I(β0)`` on."""
    b0sq = width**2 * N0 / B

    def g(s: float) -> float:
        return s - math.log(strip_slope_integral(math.sqrt(b0sq + math.exp(s)))) - rhs

    hi = rhs + math.log(strip_slope_integral(math.sqrt(b0sq))) + 1e-9
    lo = hi - 8.0
    while g(lo) > 0.0:
        lo -= 8.0
    beta = math.sqrt(b0sq + math.exp(brentq(g, lo, hi, xtol=1e-14, rtol=1e-14, maxiter=200)))
    f0, _ = strip_profile(np.array([0.0]), beta)
    zc = q * width**4 / B * float(f0[0])
    return StripSolution(width, q, B, C, beta**2 * B / width**2, beta, zc)


def string_deflection(q: float, tension: float, width: float, x) -> np.ndarray:
    """The string (tension T, no bending) across a strip clamped at x = ±w/2 under a uniform load q:
    ``ζ = q (w²/4 − x²) / (2 T)`` (m), i.e. ``q X (w − X) / (2 T)`` with X = x + w/2 from an edge."""
    x = np.asarray(x, dtype=float)
    return q * (0.25 * width**2 - x**2) / (2.0 * tension)


def tensioned_rectangle_deflection(q: float, tension: float, a: float, b: float, x, z, terms: int = 200) -> np.ndarray:
    """A membrane of uniform tension T (no bending) over the clamped a x b rectangle |x| <= a/2,
    |z| <= b/2 under a uniform load q: ``−T ∇²ζ = q``, ζ = 0 on the edges (m). The string across
    x less the harmonic functions that clamp the ends z = ±b/2 (a cosine series, odd n):

        ζ = (4 q a² / (T π³)) Σ (−1)^((n−1)/2) n⁻³ cos(nπx/a) [1 − cosh(nπz/a) / cosh(nπb/(2a))]

    (from ``a²/4 − x² = (8a²/π³) Σ (−1)^((n−1)/2) n⁻³ cos(nπx/a)``); at b ≫ a the centre tends to
    the string's `string_deflection` as ``1 − (32/π³) / cosh(πb/(2a))``.
    """
    x, z = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(z, dtype=float))
    ends = np.zeros(x.shape)  # the harmonic part: exponentially convergent inside the rectangle
    for i in range(terms):
        n = 2 * i + 1
        k = n * math.pi / a
        # cosh(k z) / cosh(k b / 2), overflow-free for |z| <= b/2
        ratio = np.exp(k * (np.abs(z) - b / 2)) * (1.0 + np.exp(-2.0 * k * np.abs(z))) / (1.0 + math.exp(-k * b))
        ends += (-1.0) ** i / n**3 * np.cos(k * x) * ratio
    return string_deflection(q, tension, a, x) - 4.0 * q * a**2 / (tension * math.pi**3) * ends


def strip_beta_stretching_limit(q: float, membrane: Membrane, width: float, *, plane_strain: bool = True) -> float:
    """β for β >> 1 (paper's eq. for β): ``(C w⁸ q² / (24 B³))^(1/6)``.

    With C = E τ this is the paper's ``3^(1/3) sqrt(2(1-ν²)) (q/E)^(1/3) (w/τ)^(4/3)``.
    """
    B = membrane.bending_stiffness
    C = membrane.stretching_stiffness if plane_strain else membrane.E * membrane.thickness
    return (C * width**8 * q**2 / (24.0 * B**3)) ** (1.0 / 6.0)
