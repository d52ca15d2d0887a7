"""UFL forms of the membrane laws (no solver logic here): kinematics, energies, load work.

Fields are written in physical units (m) but may be UFL expressions such as ``U * u_hat``
(the solver scales its unknowns); all coefficients are UFL constants or plain floats. The laws
(`fsi_knot.membrane.laws`) assemble their energies from these pieces.

Kinematics, on a 2D mesh of the window in the (x, z) plane (mesh coordinates x[0] = x,
x[1] = z): the mid-surface point X moves to φ = X + (u₁, u₂, ζ) in the right-handed frame
(x, z, −y) (ζ positive into the lower channel), with tangents a_α = ∂φ/∂X_α.

- full Green–Lagrange strain of the mid-surface ``E = ½(C − I)``,
  ``C = (I + ∇u)ᵀ(I + ∇u) + ∇ζ⊗∇ζ`` (`green_lagrange_strain`, `right_cauchy_green`);
- its FvK truncation ``ε = sym ∇u + ½ ∇ζ ⊗ ∇ζ`` (`membrane_strain`).

Föppl–von Kármán (FvK) stored energy (J; the law `fsi_knot.membrane.laws.FvK`):

    Π(u, ζ) = ∫ ½ N(ε):ε dx + Π_b(ζ)

- stress resultant (N/m) ``N = C [(1−ν) ε + ν tr(ε) I]``, C = E τ / (1 − ν²);
- bending by the C0 interior-penalty method on continuous Lagrange (P2) ζ (Brenner & Sung 2005;
  the dolfinx biharmonic demo uses the Laplacian variant of the same forms):

      Π_b = ∫ ½ M(κ):κ dx − Σ_F ∫ {M_nn} ⟦∂ₙζ⟧ ds + Σ_F ∫ σ/(2 h_F) ⟦∂ₙζ⟧² ds,

  κ = ∇∇ζ (elementwise), M = B [(1−ν) κ + ν tr(κ) I], B = E τ³ / (12 (1 − ν²)), σ = α B,
  F over interior facets (jump of the normal slope) and boundary facets (Nitsche terms imposing
  the clamped condition ∂ₙζ = 0; ζ = 0 itself is imposed strongly by the solver).

Pre-stress (a uniform isotropic in-plane pre-tension N0, N/m, `fsi_knot.core.params.Membrane`;
absent when N0 = 0): in FvK the stress resultant becomes ``N0 I + N(ε)``, i.e. the energy gains the
work of N0 on the strain, ``∫ N0 tr(ε) dx`` (`prestress_energy`); for the neo-Hookean law the work of
a constant surface tension on the change of area, ``∫ N0 (J_s − 1) dX``, ``J_s = |a₁ × a₂| =
sqrt(det C)`` (`surface_tension_energy`). Both linearise to ``½ ∫ N0 |∇ζ|² dx`` in ζ; their in-plane
parts (``N0 div u``; ``N0 (det F − 1)`` at ζ = 0, a null Lagrangian) do no work on a u held normal
to the edges (immovable or sliding): a uniform N0 is self-equilibrated in the plane.

Load work (J, linear in the virtual displacement (δu, δζ)): a dead load along ζ,
``∫ q δζ dX`` (`dead_pressure_work`, FvK), or a follower pressure on the deformed surface,
``∫ q n·δφ da = ∫ q (a₁ × a₂)·δφ dX`` (`follower_pressure_work`).
"""

from __future__ import annotations

import ufl


def membrane_strain(u, zeta):
    """FvK mid-plane strain ``sym ∇u + ½ ∇ζ⊗∇ζ`` (dimensionless)."""
    return ufl.sym(ufl.grad(u)) + 0.5 * ufl.outer(ufl.grad(zeta), ufl.grad(zeta))


def stress_resultant(eps, C, nu):
    """Plane-stress membrane force per length (N/m): ``C [(1-ν) ε + ν tr(ε) I]``."""
    return C * ((1.0 - nu) * eps + nu * ufl.tr(eps) * ufl.Identity(2))


def curvature(zeta):
    """Linearised curvature tensor ``∇∇ζ`` (1/m), elementwise (discontinuous for P2)."""
    return ufl.grad(ufl.grad(zeta))


def bending_moment(kappa, B, nu):
    """Bending moment per length (N): ``B [(1-ν) κ + ν tr(κ) I]``."""
    return B * ((1.0 - nu) * kappa + nu * ufl.tr(kappa) * ufl.Identity(2))


def membrane_energy(u, zeta, C, nu):
    """Stretching energy ``∫ ½ N:ε dx`` (J)."""
    eps = membrane_strain(u, zeta)
    return 0.5 * ufl.inner(stress_resultant(eps, C, nu), eps) * ufl.dx


def bending_energy(zeta, B, nu, alpha, mesh, clamped: bool = True):
    """C0 interior-penalty bending energy (J) for continuous ζ.

    ``alpha`` is the dimensionless penalty (σ = α B / h_F, h_F the average cell diameter of the
    two cells sharing an interior facet, the cell diameter on the boundary). ``clamped`` adds the
    symmetric Nitsche terms for ∂ₙζ = 0 on the whole boundary; without it the boundary is
    simply supported in the natural sense (zero normal moment).
    """
    n = ufl.FacetNormal(mesh)
    h = ufl.CellDiameter(mesh)
    kappa = curvature(zeta)
    M = bending_moment(kappa, B, nu)
    energy = 0.5 * ufl.inner(M, kappa) * ufl.dx
    # interior facets: jump of the normal slope and average normal moment
    slope_jump = ufl.jump(ufl.grad(zeta), n)
    mnn_avg = ufl.inner(ufl.avg(M) * n("+"), n("+"))
    h_avg = ufl.avg(h)
    energy += (-mnn_avg * slope_jump + 0.5 * alpha * B / h_avg * slope_jump**2) * ufl.dS
    if clamped:
        slope = ufl.dot(ufl.grad(zeta), n)
        mnn = ufl.inner(M * n, n)
        energy += (-mnn * slope + 0.5 * alpha * B / h * slope**2) * ufl.ds
    return energy


def prestress_energy(u, zeta, N0):
    """Work of a uniform isotropic pre-tension N0 (N/m) on the FvK strain, ``∫ N0 tr(ε) dx`` (J).

    Its variation is ``∫ N0 I : δε dx``: with `membrane_energy` the stress resultant is
    ``N0 I + N(ε)``, so that the transverse equilibrium carries ``(N0 I + N) : ∇∇ζ``.
    """
    return N0 * ufl.tr(membrane_strain(u, zeta)) * ufl.dx


def area_change(u, zeta):
    """Change of the mid-surface's area per reference area, ``J_s − 1 = sqrt(det C) − 1`` (1).

    ``J_s = |a₁ × a₂|`` (`deformed_tangents`); with C = I + 2E, ``det C = 1 + x``,
    ``x = 2 tr E + 4 det E`` (E the full Green–Lagrange strain), written ``x / (1 + sqrt(1 + x))``:
    no round-off from ``sqrt(det C) − 1`` at small strain.
    """
    E = green_lagrange_strain(u, zeta)
    x = 2.0 * ufl.tr(E) + 4.0 * ufl.det(E)
    return x / (1.0 + ufl.sqrt(1.0 + x))


def surface_tension_energy(u, zeta, N0, dx=None):
    """Work of a constant isotropic surface tension N0 (N/m) on the change of area,
    ``∫ N0 (J_s − 1) dX`` (J): N0 times the deformed area less the window's. Its Cauchy stress
    resultant is N0 I on the deformed surface, whatever the deformation."""
    return N0 * area_change(u, zeta) * (ufl.dx if dx is None else dx)


def right_cauchy_green(u, zeta):
    """Right Cauchy–Green tensor of the mid-surface ``(I + ∇u)ᵀ(I + ∇u) + ∇ζ⊗∇ζ`` (2x2)."""
    F = ufl.Identity(2) + ufl.grad(u)
    return F.T * F + ufl.outer(ufl.grad(zeta), ufl.grad(zeta))


def green_lagrange_strain(u, zeta):
    """Full Green–Lagrange strain ``½(C − I) = sym ∇u + ½ ∇uᵀ∇u + ½ ∇ζ⊗∇ζ`` of the mid-surface.

    Written without the identity, so that small strains carry no round-off from ``C − I``.
    """
    G = ufl.grad(u)
    return ufl.sym(G) + 0.5 * G.T * G + 0.5 * ufl.outer(ufl.grad(zeta), ufl.grad(zeta))


def deformed_tangents(u, zeta):
    """Tangents ``a_α = ∂φ/∂X_α`` (3-vectors, frame (x, z, −y)) of ``φ = X + (u₁, u₂, ζ)``."""
    G, g = ufl.grad(u), ufl.grad(zeta)
    a1 = ufl.as_vector([1.0 + G[0, 0], G[1, 0], g[0]])
    a2 = ufl.as_vector([G[0, 1], 1.0 + G[1, 1], g[1]])
    return a1, a2


def dead_pressure_work(q, dzeta):
    """Virtual work of a transverse dead load ``∫ q δζ dX`` (J); q in Pa, positive along +ζ."""
    return q * dzeta * ufl.dx


def follower_pressure_work(q, u, zeta, du, dzeta, dx=None):
    """Virtual work of a pressure on the deformed surface ``∫ q (a₁ × a₂)·δφ dX`` (J).

    ``a₁ × a₂ = n da/dX`` is the area-weighted normal of the deformed surface; it is ``+e_ζ`` on
    the flat membrane, so q > 0 pushes along +ζ (into the lower channel). ``δφ = (δu, δζ)``.
    Not the derivative of an energy in general (non-uniform q, moving edges): a residual term.
    """
    a1, a2 = deformed_tangents(u, zeta)
    dphi = ufl.as_vector([du[0], du[1], dzeta])
    return q * ufl.dot(ufl.cross(a1, a2), dphi) * (ufl.dx if dx is None else dx)


def principal_max(t):
    """Largest eigenvalue of a symmetric 2x2 UFL tensor (for post-processing only)."""
    mean = 0.5 * (t[0, 0] + t[1, 1])
    rad = ufl.sqrt(0.25 * (t[0, 0] - t[1, 1]) ** 2 + t[0, 1] ** 2)
    return mean + rad
