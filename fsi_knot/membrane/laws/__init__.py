"""Membrane laws: the constitutive model of the mid-surface behind one energy interface.

One law per module, each a frozen, self-validating dataclass (SI units) built from the scene's
`fsi_knot.core.params.Membrane` by `membrane_law`, keyed on ``membrane.model``
(`fsi_knot.core.params.MEMBRANE_MODELS`):

- `FvK` (``"fvk"``, `fsi_knot.membrane.laws.fvk`): Föppl–von Kármán plate, linear elasticity,
  moderate rotations, dead load;
- `NeoHookean` (``"neo-hookean"``, `fsi_knot.membrane.laws.neo_hookean`): thin incompressible
  neo-Hookean membrane at finite strain, C0 interior-penalty bending, follower pressure.

Both take the membrane's uniform pre-stress N0 (``membrane.prestress``): FvK as ``N0 I`` added to
its stress resultant, the neo-Hookean law as a constant surface tension on the change of area; a
constant ``N0`` of the forms only when N0 > 0 (`fsi_knot.membrane.laws.fvk.with_prestress`).

The solver (`fsi_knot.membrane.solver.MembraneSolver`) depends only on the `MembraneLaw`
protocol: it owns the unknowns (mixed P2 × P2: in-plane u, 2 components, and deflection ζ), the
boundary conditions, the contact bounds, the continuation and SNES; a law owns the physics. All
methods return pure UFL (no dolfinx), with u and ζ in metres (possibly UFL expressions of the
scaled unknowns) and the law's coefficients taken from ``k``, a mapping from the names of
`MembraneLaw.constants` to UFL constants (the solver makes them once, so that the compiled forms do
not depend on the parameter values), or the plain floats when ``k`` is None.
"""

from __future__ import annotations

from typing import ClassVar, Mapping, Protocol, runtime_checkable

from ...core.params import MEMBRANE_MODELS, Membrane, check_value
from .fvk import DEFAULT_PENALTY, FvK
from .neo_hookean import NeoHookean

__all__ = ["DEFAULT_PENALTY", "LAWS", "FvK", "MembraneLaw", "NeoHookean", "membrane_law"]


@runtime_checkable
class MembraneLaw(Protocol):
    """What the membrane solver needs from a constitutive law (all energies in J, SI units).

    name : the ``membrane.model`` key. slope_limit : largest ``|∇ζ|`` inside the law's range of
    validity (the solver logs a warning above it; ``inf``: none). finite_kinematics : whether the
    in-plane motion u belongs to the geometry (the membrane point X sits above X + u(X)); False
    when u is a small correction the law's kinematics neglect (FvK). thickness : τ (m), sets the
    solver's scales. penalty : the interior-penalty parameter α of the C0 bending term.
    """

    name: ClassVar[str]
    slope_limit: ClassVar[float]
    finite_kinematics: ClassVar[bool]
    thickness: float
    penalty: float

    @property
    def constants(self) -> dict[str, float]:
        """Named coefficients of the forms (SI), in a fixed order."""

    def strain_energy(self, u, zeta, mesh, k: Mapping | None = None):
        """Stored energy of the mid-surface (stretching + bending), a UFL form (J)."""

    def load_work(self, q, u, zeta, du, dzeta, k: Mapping | None = None):
        """Virtual work of the pressure q (Pa, positive along +ζ) on (δu, δζ), a UFL form (J)."""

    def strain(self, u, zeta):
        """The mid-surface Green–Lagrange strain the law uses (2x2 UFL tensor), for output."""

    def curvature(self, u, zeta):
        """The curvature measure of the bending energy (2x2, 1/m), for output."""

    def displaced_volume(self, u, zeta):
        """Volume between the deformed and the flat membrane, a UFL form (m³)."""


#: the laws by ``membrane.model``
LAWS: dict[str, type] = {FvK.name: FvK, NeoHookean.name: NeoHookean}


def membrane_law(membrane: Membrane, penalty: float = DEFAULT_PENALTY) -> MembraneLaw:
    """The law of ``membrane.model`` with the membrane's parameters (raises `InputError`)."""
    check_value("membrane.model", membrane.model, dict(choices=MEMBRANE_MODELS))
    return LAWS[membrane.model].from_membrane(membrane, penalty=penalty)
