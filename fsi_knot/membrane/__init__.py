"""Föppl–von Kármán membrane in the window (DESIGN.md §4).

- `forms`: UFL forms (FvK strain, membrane and C0 interior-penalty bending energy, load);
- `solver`: `MembraneSolver` (compile once, solve many loads with warm starts, SNES Newton,
  load continuation, VI contact bounds), `window_mesh`, `MembraneResult`;
- `reference`: analytic references (clamped plate, the paper's §3.1 strip), numpy/scipy only.

Importing this package does not import dolfinx; the solver names below load on first use.
"""
from __future__ import annotations

import importlib

_SOLVER_NAMES = ("MembraneSolver", "MembraneResult", "window_mesh", "solve_window", "channel_depth",
                 "cells_per_side", "check_window", "check_level", "DEFAULT_LEVEL", "DEFAULT_PENALTY",
                 "DEFAULT_EPS_GAP", "N0", "MAX_LEVEL")
__all__ = list(_SOLVER_NAMES) + ["reference"]


def __getattr__(name: str):
    if name in _SOLVER_NAMES:
        return getattr(importlib.import_module(f"{__name__}.solver"), name)
    if name in ("reference", "forms", "solver"):
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
