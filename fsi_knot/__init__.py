"""fsi-knot: first-principles fluid-structure reference solver for soft hydraulic knots.

Layers (DESIGN.md §8): `params`/`scene` (inputs, SI), `reduced` (the paper's model),
`geometry` (gmsh, separate package), FEM modules behind `compat`, and a thin `cli`.
"""
__version__ = "0.1.0"
