"""Where the steady flow ends: the regime of every stored Navier–Stokes point, and what a scene
swept to a pressure should expect of it (docs/models/unsteady.md).

A point of the Navier–Stokes rung is *steady* (the steady solve converged, or the unsteady rung
settled onto a steady state), *unsteady* (its Q is a time mean: the ``unsteady`` column) or
*failed* (neither, for the reason its run records). The regimes of the stored top-rung studies
(``make regimes``: the section shape, level, membrane law and walls of each run, and the regime
and wall time of each point) are shipped as ``fsi_knot/data/flow_regimes.json``; `auto`
(`fsi_knot.analysis.fidelity`) reads them to say, before any work, from which pressure a
Navier–Stokes choice will need the unsteady rung (up to its budget of 20 min per point at level 0,
against about a minute for a steady point) and where such points failed.

Assumption: the regime of a point depends on its section shape, membrane law, walls and level,
and on the applied pressure, not on the sweep it was part of (the path dependence of
collapsible-channel flows, with co-existing steady branches, is a caveat: docs/models/unsteady.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.errors import InputError
from ..results.reader import attr, dataset, iter_run_groups, open_results, read_curve

REGIMES = ("steady", "unsteady", "failed")


def section_shape(scene) -> str:
    """The key under which stored data of a scene are kept (the trade-off summary, the regimes):
    its channels' common section shape, or ``"mixed"``."""
    d = scene.device
    return d.lower.shape if d.lower.shape == d.upper.shape else "mixed"


def point_regime(converged: bool, unsteady: bool) -> str:
    """The regime of one stored point: ``"unsteady"`` (a time mean), ``"steady"`` or ``"failed"``."""
    if not converged:
        return "failed"
    return "unsteady" if unsteady else "steady"


def run_regimes(path: str | Path) -> list[dict]:
    """The regimes of every Navier–Stokes run of a results file: ``[{"run", "shape", "level",
    "membrane", "walls", "points": [{"dp" (Pa), "regime", "time" (s)}]}]`` (stored points only; a
    run's points not yet computed are absent). `InputError` for a file that is not a results file."""
    out = []
    with open_results(path) as f:
        for g in iter_run_groups(f):
            if str(attr(g, "fidelity")) != "navier-stokes":
                continue
            run = g.name.lstrip("/").split("/", 1)[1]
            curve = read_curve(f, run)
            n = len(curve.dp)
            unsteady = np.nan_to_num(dataset(g, "unsteady", n))
            times = dataset(g, "wall_time", n)
            dev = curve.scene.device
            points = [
                {"dp": float(d), "regime": point_regime(bool(c), bool(u)), "time": float(t)}
                for d, c, u, t in zip(curve.dp, curve.converged, unsteady, times)
            ]
            out.append(
                {
                    "run": run,
                    "shape": section_shape(curve.scene),
                    "level": int(curve.level),
                    "membrane": dev.membrane.model,
                    "walls": dev.walls.model,
                    "points": points,
                }
            )
    return out


def expected_regime(entries: list[dict], shape: str, level: int, membrane: str, walls: str, dp: float) -> dict | None:
    """What the stored regimes say of a Navier–Stokes sweep to ``|dp|`` (Pa) with these choices:
    ``{"run", "level", "exact", "steady_to", "unsteady_from", "failed_from", "points"}`` (Pa; None
    where no such point is stored below ``|dp|``), from the run of the same shape, membrane law and
    walls at the level nearest to ``level`` (``exact``: that level itself); None if there is none
    (the regime is then not known). ``points``: that run's points up to ``|dp|``."""
    same = [e for e in entries if e["shape"] == shape and e["membrane"] == membrane and e["walls"] == walls]
    same = [e for e in same if any(p["dp"] != 0 for p in e["points"])]
    if not same:
        return None
    e = min(same, key=lambda e: (abs(e["level"] - level), -len(e["points"])))
    pts = sorted(
        (p for p in e["points"] if abs(p["dp"]) <= abs(dp) * (1 + 1e-9) and p["dp"] != 0), key=lambda p: abs(p["dp"])
    )

    def first(regime):
        return next((abs(p["dp"]) for p in pts if p["regime"] == regime), None)

    steady = [abs(p["dp"]) for p in pts if p["regime"] == "steady"]
    return {
        "run": e["run"],
        "level": e["level"],
        "exact": e["level"] == level,
        "steady_to": max(steady) if steady else None,
        "unsteady_from": first("unsteady"),
        "failed_from": first("failed"),
        "points": pts,
    }


def regime_text(r: dict | None, dp: float) -> str:
    """One line for the decision (`auto`): where the Navier–Stokes points of the scene will be
    steady, unsteady or failed on the stored evidence."""
    if r is None:
        return "flow regime: no stored Navier–Stokes run of this section, membrane law and walls: not known"
    where = f"level {r['level']}" + ("" if r["exact"] else " (the nearest stored level)")
    top = f"{abs(dp) / 1e3:.3g} kPa"
    if not r["points"]:
        return f"flow regime: the stored run ({where}) has no point up to {top}: not known"
    parts = []
    if r["steady_to"] is not None:
        parts.append(f"steady to {r['steady_to'] / 1e3:.3g} kPa")
    if r["unsteady_from"] is not None:
        parts.append(f"unsteady from {r['unsteady_from'] / 1e3:.3g} kPa (the unsteady rung: up to 20 min a point)")
    if r["failed_from"] is not None:
        parts.append(f"failed from {r['failed_from'] / 1e3:.3g} kPa")
    stored = max(abs(p["dp"]) for p in r["points"])
    beyond = "" if stored >= abs(dp) * (1 - 1e-9) else f"; nothing stored from {stored / 1e3:.3g} to {top}"
    return f"flow regime ({r['run']}, {where}): " + ", ".join(parts) + beyond


def check_entries(entries) -> list[dict]:
    """The shipped regimes as read (`InputError` naming what is malformed)."""
    if not isinstance(entries, list):
        raise InputError("flow regimes: expected a list of runs")
    for e in entries:
        for key in ("run", "shape", "level", "membrane", "walls", "points"):
            if key not in e:
                raise InputError(f"flow regimes: a run without {key!r}")
        for p in e["points"]:
            if p.get("regime") not in REGIMES:
                raise InputError(f"flow regimes: run {e['run']}: regime {p.get('regime')!r} not one of {REGIMES}")
    return entries
