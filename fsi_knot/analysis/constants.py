"""The constant fitted on several rungs side by side, and which correction moved it.

`fsi-knot compare-experiments --calibrate-only` fits one constant (E or tau) to one printed
measurement on one rung (`fsi_knot.analysis.compare`). Run on rungs that differ by one
correction each (`make calibrations`), the fitted values say which physics moves the constant:

- `Fitted`: one calibration as stored (`read_fitted` takes the comparison file's
  ``calibration`` and ``rung`` attributes): the value, its uncertainty from the target's printed
  precision and from the numerical error, the target's prediction at the stated constant;
- `effects(fitted)`: every pair of rungs that differ in exactly one part (fluid, membrane law or
  walls; same mesh level and window), named by the correction that part adds (`CORRECTIONS`), with
  the ratio of the fitted constants and the change of the stated prediction.

SI throughout (E in Pa, tau in m, flows in the target's printed unit as stored). A calibration
that did not converge is kept (its message says why) and enters no effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

#: a part of a rung, and what changing it from the first value to the second adds
CORRECTIONS = {
    ("fluid", "lubrication", "stokes"): "3D Stokes flow",
    ("fluid", "stokes", "navier-stokes"): "inertia",
    ("fluid", "lubrication", "navier-stokes"): "3D flow and inertia",
    ("membrane", "fvk", "neo-hookean"): "finite strain",
    ("walls", "rigid", "compliant"): "compliant walls",
}
PARTS = ("fluid", "membrane", "walls")


@dataclass(frozen=True)
class Fitted:
    """One stored calibration (SI; ``stated_prediction`` in the target's unit)."""

    rung: Mapping  # fluid, membrane, walls, level, window, name (`compare.Rung.as_dict`)
    constant: str
    stated: float
    value: float
    sigma: float  # from the target's printed precision
    sigma_numerical: float  # from the prediction's estimated numerical error
    target: str
    measured: float
    stated_prediction: float  # the target predicted with the stated constant (first evaluation)
    evaluations: int
    converged: bool
    message: str = ""

    @property
    def name(self) -> str:
        return str(self.rung.get("name", ""))


def read_fitted(attrs: Mapping) -> Fitted:
    """The `Fitted` of a comparison file's attributes (`fsi_knot.results.comparison.read_comparison`
    ``["attrs"]``); `ValueError` if the file holds no calibration."""
    cal = attrs.get("calibration") or {}
    rung = attrs.get("rung") or {}
    if not cal or not rung:
        raise ValueError("the comparison file holds no calibration (run compare-experiments with a target)")
    evals = cal.get("evaluations") or []
    first = next((y for x, y in evals if math.isclose(x, cal["stated"], rel_tol=1e-12)), math.nan)
    return Fitted(
        rung=dict(rung),
        constant=str(cal["constant"]),
        stated=float(cal["stated"]),
        value=float(cal["value"]) if cal.get("converged") else math.nan,
        sigma=float(cal.get("sigma") or math.nan) if cal.get("converged") else math.nan,
        sigma_numerical=float(cal.get("sigma_numerical") or math.nan) if cal.get("converged") else math.nan,
        target=str(cal["target"]),
        measured=float(cal["measured"]),
        stated_prediction=float(first),
        evaluations=len(evals),
        converged=bool(cal.get("converged")),
        message=str(cal.get("message", "")),
    )


def _difference(a: Mapping, b: Mapping) -> tuple[str, str, str] | None:
    """The one part in which rung ``b`` differs from ``a`` (``(part, a's, b's)``), or None when
    they differ in none or several, or in level or window."""
    if a.get("level") != b.get("level") or bool(a.get("window", True)) != bool(b.get("window", True)):
        return None
    diff = [(p, a[p], b[p]) for p in PARTS if a[p] != b[p]]
    return diff[0] if len(diff) == 1 else None


def effects(fitted: Sequence[Fitted]) -> list[dict]:
    """Each correction's effect on the fitted constant: for every ordered pair of converged
    calibrations of the same constant and target whose rungs differ in one part, in the sense of
    `CORRECTIONS`, ``{"correction", "from", "to", "ratio"}`` (fitted constant with the
    correction over without it) and ``"prediction_change"`` (the stated prediction's relative
    change), ``"significant"`` (the ratio differs from 1 by more than the two fits' combined
    relative uncertainty from the printed precision)."""
    out = []
    for a in fitted:
        for b in fitted:
            if a is b or not (a.converged and b.converged) or (a.constant, a.target) != (b.constant, b.target):
                continue
            d = _difference(a.rung, b.rung)
            if d is None or d not in CORRECTIONS:
                continue
            ratio = b.value / a.value
            rel = math.hypot(a.sigma / a.value, b.sigma / b.value)
            out.append(
                {
                    "correction": CORRECTIONS[d],
                    "from": a.name,
                    "to": b.name,
                    "ratio": ratio,
                    "prediction_change": b.stated_prediction / a.stated_prediction - 1.0,
                    "significant": abs(ratio - 1.0) > rel,
                }
            )
    return out
