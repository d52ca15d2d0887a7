"""Föppl–von Kármán plate law (``membrane.model = "fvk"``; docs/models/membrane.md).

Stored energy per reference area, plane stress, linear elasticity with the FvK mid-plane strain
``ε = sym ∇u + ½ ∇ζ⊗∇ζ`` (moderate rotations: |∇ζ|² kept only where it meets ∇u):

    W = ½ N:ε + (bending),   N = C [(1−ν) ε + ν tr(ε) I],   C = E τ / (1 − ν²)

with the C0 interior-penalty bending of ∇∇ζ (`fsi_knot.membrane.forms.bending_energy`,
B = E τ³ / (12 (1 − ν²))). The load is a dead load along ζ, ``∫ q δζ dX`` (the FvK
approximation of the pressure on the deformed surface). Valid for small strains and slopes
(a warning above |∇ζ| = 1).

**Pre-stress** (``membrane.prestress`` = N0 > 0, N/m): the stress resultant is ``N0 I + N(ε)``,
the energy gains ``∫ N0 tr(ε) dx`` (`fsi_knot.membrane.forms.prestress_energy`), so the transverse
equilibrium reads ``B ∇⁴ζ − (N0 I + N):∇∇ζ = q``. The elastic law about the pre-stressed flat state
is the stress-free one (valid for N0 ≪ E τ). With N0 = 0 the term is absent (the forms are the
law's without pre-stress).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Mapping

import ufl

from ...core import units as U
from ...core.params import MAX_PRESTRESS, Membrane, Validated, quantity
from .. import forms

#: interior-penalty parameter alpha (sigma = alpha B / h), the dolfinx demo's value. Measured on the
#: clamped square (16 cells/side): centre error -1.0 / -1.3 / -1.5 % for alpha = 8 / 16 / 32;
#: alpha <= 4 is not stable on coarse meshes (errors of changing sign, -107 % at 5 cells).
DEFAULT_PENALTY = 8.0

_PENALTY = dict(gt=0.0, le=1e6, doc="interior-penalty parameter alpha of the C0 bending term")


def with_prestress(constants: dict, prestress: float) -> dict:
    """A law's constants with ``N0`` (N/m) added when the pre-stress is not zero: a membrane without
    one compiles the forms it had before pre-stress existed (bit for bit the same solution)."""
    return {**constants, "N0": prestress} if prestress else constants


@dataclass(frozen=True)
class FvK(Validated):
    """Föppl–von Kármán plate: thickness τ (m), Young's modulus E (Pa), Poisson ratio ν."""

    name: ClassVar[str] = "fvk"
    section: ClassVar[str] = "fvk"
    slope_limit: ClassVar[float] = 1.0
    finite_kinematics: ClassVar[bool] = False
    thickness: float = quantity(35e-6, U.LENGTH, gt=0.0, le=1e-2, doc="thickness tau")
    E: float = quantity(1.2e6, U.PRESSURE, gt=0.0, le=1e12, doc="Young's modulus")
    nu: float = quantity(0.5, U.DIMENSIONLESS, gt=-1.0, le=0.5, doc="Poisson ratio")
    penalty: float = quantity(DEFAULT_PENALTY, U.DIMENSIONLESS, **_PENALTY)
    prestress: float = quantity(0.0, U.TENSION, ge=0.0, le=MAX_PRESTRESS, doc="uniform in-plane pre-tension N0")

    @classmethod
    def from_membrane(cls, membrane: Membrane, penalty: float = DEFAULT_PENALTY) -> FvK:
        return cls(
            thickness=membrane.thickness, E=membrane.E, nu=membrane.nu, penalty=penalty, prestress=membrane.prestress
        )

    @property
    def stretching_stiffness(self) -> float:
        """C = E τ / (1 − ν²) (N/m)."""
        return self.E * self.thickness / (1.0 - self.nu**2)

    @property
    def bending_stiffness(self) -> float:
        """B = E τ³ / (12 (1 − ν²)) (N m)."""
        return self.E * self.thickness**3 / (12.0 * (1.0 - self.nu**2))

    @property
    def constants(self) -> dict[str, float]:
        """C, B, nu, alpha, and N0 when there is a pre-stress (`with_prestress`)."""
        return with_prestress(
            dict(C=self.stretching_stiffness, B=self.bending_stiffness, nu=self.nu, alpha=self.penalty), self.prestress
        )

    def strain_energy(self, u, zeta, mesh, k: Mapping | None = None):
        k = self.constants if k is None else k
        stretch = forms.membrane_energy(u, zeta, k["C"], k["nu"])
        if "N0" in k:
            stretch = stretch + forms.prestress_energy(u, zeta, k["N0"])
        return stretch + forms.bending_energy(zeta, k["B"], k["nu"], k["alpha"], mesh)

    def load_work(self, q, u, zeta, du, dzeta, k: Mapping | None = None):
        return forms.dead_pressure_work(q, dzeta)

    def strain(self, u, zeta):
        return forms.membrane_strain(u, zeta)

    def curvature(self, u, zeta):
        return forms.curvature(zeta)

    def displaced_volume(self, u, zeta):
        """``∫ ζ dX`` (the in-plane motion is of higher order in FvK)."""
        return zeta * ufl.dx
