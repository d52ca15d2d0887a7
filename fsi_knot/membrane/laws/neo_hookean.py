"""Thin incompressible neo-Hookean membrane law (``membrane.model = "neo-hookean"``).

**Stretching** (exact for a thin incompressible neo-Hookean sheet in plane stress): with the 2D
right Cauchy–Green tensor of the mid-surface ``C = (I + ∇u)ᵀ(I + ∇u) + ∇ζ⊗∇ζ`` (the full
Green–Lagrange strain ``E = ½(C − I)``, no FvK truncation) and the thickness stretch
``λ₃ = 1/sqrt(det C)`` from incompressibility, the energy per reference area is

    W = (μτ/2) (tr C + 1/det C − 3),      μ = E/3

(`stretching_energy_density`, written in E without round-off). It linearises to the plane-stress
St Venant–Kirchhoff energy with E = 3μ, ν = 1/2, i.e. to the FvK membrane energy: at small loads
the two laws agree to the order of the strain (measured: 6e-6 relative at a centre deflection of
0.1 τ). The law requires ``membrane.nu = 0.5``.

**Load**: a follower pressure on the deformed surface, ``∫ q n·δφ da = ∫ q (a₁ × a₂)·δφ dX``
(`fsi_knot.membrane.forms.follower_pressure_work`), a residual term; its Jacobian (the load
stiffness) comes from UFL's derivative. Nodal loads of the solver stay dead loads along ζ.

**Bending: the C0 interior-penalty bending of ∇∇ζ of the FvK law, B = μτ³/3** (the same forms,
penalty and Nitsche clamp ∂ₙζ = 0), not a finite-rotation Kirchhoff–Love term. Why: in this thin
membrane bending matters only in boundary layers at the clamped edges, of width
``ℓ_b = sqrt(B/T) = τ / sqrt(3 (λ − λ⁻³))`` (tension T = μτ(λ − λ⁻³) at stretch λ), about
25–35 µm for the paper's membrane (τ = 35 µm, w = 0.96 mm) at 10–40 kPa. The whole bending effect
on the deflection is about ``−ℓ_b/w = −1/β`` (the FvK strip with bending against the exact strip
without: `fsi_knot.membrane.reference_finite`), and the measured sensitivity of the centre
deflection to B is ∂ ln ζ_c / ∂ ln B = −0.077 / −0.035 / −0.043 at 2 / 10 / 40 kPa (levels 2 / 3 /
3). What the linearised curvature neglects inside the layer is (i) the geometry of the deformed
graph: the bending energy of the arc, ½B κ² ds with κ = dφ/ds, is ½B ζ''² (1 + ζ'²)^{−5/2} dX
for a graph, i.e. an effective B lower by (1 + s²/6)^{−5/2} when averaged over the exponential
layer (⟨ζ'²⟩ = s²/6, s the slope outside it), and (ii) the thinning of the stretched sheet, the
current thickness τ/(λ₁λ₂) with λ₁λ₂ ≈ 1.02 / 1.07 / 1.03–1.17 in the layer. Measured s = 0.3 /
0.6 / 1.2, so ln(B_true/B) ≈ −0.1 / −0.3 / −0.8, and the model is too stiff in the layer by about
0.8 % / 1 % / 3–4 % of the centre deflection at 2 / 10 / 40 kPa (sensitivity × ln of the factor).
In the devices the floor (h0 = 120–250 µm) is reached near 20 kPa, where this is ≲ 2 %, against a
+16 % difference between the two laws. A finite-rotation C0 discretisation would need the jump of
the deformed normal across facets and a nonlinear Nitsche clamp (a non-convex bending energy,
more Newton steps); the linearised term keeps the two laws identical in the linear limit.

**Pre-stress** (``membrane.prestress`` = N0 > 0, N/m): the work of a constant isotropic surface
tension on the change of area of the mid-surface, ``∫ N0 (J_s − 1) dX`` with ``J_s = |a₁ × a₂| =
sqrt(det C)`` (`fsi_knot.membrane.forms.surface_tension_energy`): N0 times the deformed area less
the window's. Why this form: it is the simplest energy whose stress is N0 I on the deformed
surface (a tension that neither grows nor fades with the deformation), it needs no new reference
state (the elastic energy stays the stress-free one of the flat window), it vanishes for in-plane
motions that keep the edges (``∫ (det F − 1) dX`` is a null Lagrangian), and it linearises to the
FvK pre-stress ``½ ∫ N0 |∇ζ|² dX``: the two laws stay identical in the linear limit. A pre-stretched
elastic sheet (an unstressed state smaller than the window) would differ by an in-plane stiffening
of relative order N0 / (μτ), small for N0 ≪ μτ (14 N/m for the paper's membrane). With N0 = 0 the
term is absent.

Strain and curvature for the output: the full Green–Lagrange strain, and ∇∇ζ as above. The
displaced volume counts the in-plane motion, ``∫ ζ det(I + ∇u) dX``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Mapping

import ufl

from ...core import units as U
from ...core.errors import InputError
from ...core.params import MAX_PRESTRESS, Membrane, Validated, integer, quantity
from .. import forms
from .fvk import _PENALTY, DEFAULT_PENALTY, with_prestress

#: the only Poisson ratio of an incompressible solid (E = 3 mu)
INCOMPRESSIBLE_NU = 0.5


def stretching_energy_density(E, mu_tau):
    """``W = (μτ/2)(tr C + 1/det C − 3)`` (J/m²) in terms of the Green–Lagrange strain E.

    With C = I + 2E in 2D, ``tr C = 2 + 2 tr E`` and ``det C = 1 + 2 tr E + 4 det E``, so

        tr C + 1/det C − 3 = 4 [(tr E)² − det E + 2 tr E det E] / det C,

    the same function written without the O(1) terms that cancel (no round-off at small strain).
    Linearised: ``W ≈ μτ [(tr E)² + E:E]``, the plane-stress St Venant–Kirchhoff energy with
    ``E_Young = 3μ``, ``ν = 1/2``.
    """
    tr, det = ufl.tr(E), ufl.det(E)
    return 2.0 * mu_tau * (tr**2 - det + 2.0 * tr * det) / (1.0 + 2.0 * tr + 4.0 * det)


@dataclass(frozen=True)
class NeoHookean(Validated):
    """Incompressible neo-Hookean membrane: thickness τ (m), shear modulus μ (Pa).

    ``quadrature_degree``: of the stretching energy and the follower load (UFL's own estimate
    for the rational energy is far above what P2 needs).
    """

    name: ClassVar[str] = "neo-hookean"
    section: ClassVar[str] = "neo_hookean"
    slope_limit: ClassVar[float] = float("inf")
    finite_kinematics: ClassVar[bool] = True
    thickness: float = quantity(35e-6, U.LENGTH, gt=0.0, le=1e-2, doc="thickness tau")
    mu: float = quantity(0.4e6, U.PRESSURE, gt=0.0, le=1e12, doc="shear modulus mu = E/3")
    penalty: float = quantity(DEFAULT_PENALTY, U.DIMENSIONLESS, **_PENALTY)
    quadrature_degree: int = integer(4, ge=1, le=20, doc="quadrature degree of the finite-strain terms")
    prestress: float = quantity(0.0, U.TENSION, ge=0.0, le=MAX_PRESTRESS, doc="uniform in-plane pre-tension N0")

    @classmethod
    def from_membrane(cls, membrane: Membrane, penalty: float = DEFAULT_PENALTY) -> NeoHookean:
        """μ = E/3; refuses ν ≠ 1/2 (an incompressible law has no other Poisson ratio)."""
        if membrane.nu != INCOMPRESSIBLE_NU:
            raise InputError(
                f"membrane.nu = {membrane.nu:g}: the neo-hookean membrane is incompressible, "
                f"nu must be {INCOMPRESSIBLE_NU:g}"
            )
        return cls(thickness=membrane.thickness, mu=membrane.E / 3.0, penalty=penalty, prestress=membrane.prestress)

    @property
    def bending_stiffness(self) -> float:
        """B = μ τ³ / 3 = E τ³ / (12 (1 − ν²)) at ν = 1/2 (N m)."""
        return self.mu * self.thickness**3 / 3.0

    @property
    def constants(self) -> dict[str, float]:
        """mu_tau, B, nu, alpha, and N0 when there is a pre-stress (`with_prestress`)."""
        k = dict(mu_tau=self.mu * self.thickness, B=self.bending_stiffness, nu=INCOMPRESSIBLE_NU, alpha=self.penalty)
        return with_prestress(k, self.prestress)

    def _dx(self):
        return ufl.dx(metadata={"quadrature_degree": self.quadrature_degree})

    def strain_energy(self, u, zeta, mesh, k: Mapping | None = None):
        k = self.constants if k is None else k
        W = stretching_energy_density(forms.green_lagrange_strain(u, zeta), k["mu_tau"])
        energy = W * self._dx() + forms.bending_energy(zeta, k["B"], k["nu"], k["alpha"], mesh)
        if "N0" in k:
            energy = energy + forms.surface_tension_energy(u, zeta, k["N0"], dx=self._dx())
        return energy

    def load_work(self, q, u, zeta, du, dzeta, k: Mapping | None = None):
        return forms.follower_pressure_work(q, u, zeta, du, dzeta, dx=self._dx())

    def strain(self, u, zeta):
        return forms.green_lagrange_strain(u, zeta)

    def curvature(self, u, zeta):
        return forms.curvature(zeta)

    def displaced_volume(self, u, zeta):
        """``∫ ζ det(I + ∇u) dX``: the volume under the deformed surface, as a graph over (x, z)."""
        return zeta * ufl.det(ufl.Identity(2) + ufl.grad(u)) * ufl.dx
