"""First-principles junction laws end to end: tabulate (`fsi_knot.coupled.law`), estimate the
interpolation error, store (`fsi_knot.results.law`), load as a `fsi_knot.reduced.law.JunctionLaw`.

The error estimate: the table is also solved at the centres of every other grid cell; the
spline's relative error in each meshed resistance there (max and median) is the stated error
of the law. A knot's flow inherits at most that error times the share of its meshed parts in its
total resistance (`flow_error`), which is how the law-based network is checked against direct
solves (`docs/models/network.md`, "Junction law").
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from ..core.scene import Scene, scene_to_toml
from ..reduced.law import JunctionLaw, LawCurve
from ..results.law import FIELDS, read_law, write_law

#: the unit of each table field (the results layer's, `converged` aside: the table's own)
_UNITS = {k: u for k, u in FIELDS.items() if k != "converged"}


def interpolation_error(law: JunctionLaw, check_P, check_s, check: dict, converged) -> dict:
    """{"R_upper": max, "R_upper_median": ..., "R_lower": ..., ...}: the law's relative error in
    each resistance at the validation points (converged ones only)."""
    out = {}
    for a, first in enumerate(law.first):
        ok = np.asarray(converged[a], bool)
        lf, ls, _ = law.log_resistances(check_P[ok], check_s[ok], first)
        own = {"R_upper": lf, "R_lower": ls} if first == "upper" else {"R_lower": lf, "R_upper": ls}
        for name, logv in own.items():
            e = np.abs(np.exp(logv) / check[name][a][ok] - 1)
            if e.size:
                out[name] = max(out.get(name, 0.0), float(e.max()))
                out[f"{name}_median"] = max(out.get(f"{name}_median", 0.0), float(np.median(e)))
    return out


def build_law(
    scene: Scene,
    out: str | Path,
    dp_max: float,
    nP: int = 9,
    ns: int = 8,
    force: bool = False,
    progress=None,
    refine_to: float | None = None,
) -> tuple[JunctionLaw, dict]:
    """Tabulate the scene's unit at its fidelity and level (refined where the validation points
    are off by more than ``refine_to``, `fsi_knot.coupled.law.tabulate_law`), estimate the
    error, write ``out``. Returns the law and the file's attributes."""
    from ..coupled.law import TABLE_FIELDS, tabulate_law
    from ..results.writer import check_output_path

    check_output_path(out, exists_ok=force, what="law file")  # before any work
    if scene.device.walls.compliant:
        from ..core.errors import InputError

        raise InputError(
            "walls.model = 'compliant': the junction-law network takes the straight segments as linear "
            "resistances; solve knots with compliant walls directly (fsi-knot solve --knot)"
        )
    t = tabulate_law(scene, dp_max, nP, ns, progress=progress, refine_to=refine_to)
    law = _law(
        t.P,
        t.s,
        t.first,
        t.values["R_upper"],
        t.values["R_lower"],
        t.R_tube,
        t.R_straight_upper,
        t.R_straight_lower,
        scene.device.symmetric,
    )
    err = interpolation_error(law, t.check_P, t.check_s, t.check, t.check_converged)
    attrs = {
        **t.attrs,
        "scene": scene_to_toml(scene),
        "scene_name": scene.name,
        "first": list(t.first),
        "symmetric": bool(scene.device.symmetric),
        "R_tube": t.R_tube,
        "R_straight_upper": t.R_straight_upper,
        "R_straight_lower": t.R_straight_lower,
        "error": err,
        "n_failed": int((~t.converged).sum() + (~t.check_converged).sum()),
    }
    arrays = {"P": (t.P, "Pa"), "s": (t.s, "1"), "converged": (t.converged.astype(np.int8), "1")}
    arrays.update({k: (t.values[k], _UNITS[k]) for k in TABLE_FIELDS})
    check = {"P": (t.check_P, "Pa"), "s": (t.check_s, "1"), "converged": (t.check_converged.astype(np.int8), "1")}
    check.update({k: (t.check[k], _UNITS[k]) for k in TABLE_FIELDS})
    write_law(out, arrays, check, attrs, force=force)
    return dataclasses.replace(law, error=err), attrs


def _law(P, s, first, Ru, Rl, Rt, Rsu, Rsl, symmetric, error=None) -> JunctionLaw:
    return JunctionLaw(
        P=np.asarray(P),
        s=np.asarray(s),
        first=tuple(first),
        R_upper=np.asarray(Ru),
        R_lower=np.asarray(Rl),
        R_tube=float(Rt),
        R_straight_upper=float(Rsu),
        R_straight_lower=float(Rsl),
        symmetric=bool(symmetric),
        error=dict(error or {}),
    )


def load_law(path: str | Path) -> tuple[JunctionLaw, dict]:
    """The `JunctionLaw` of a law file and the file's attributes (`InputError` if it is not one)."""
    arrays, _, attrs = read_law(path)
    first = json.loads(attrs["first"]) if isinstance(attrs.get("first"), str) else list(attrs["first"])
    err = json.loads(attrs["error"]) if isinstance(attrs.get("error"), str) else {}
    law = _law(
        arrays["P"],
        arrays["s"],
        first,
        arrays["R_upper"],
        arrays["R_lower"],
        attrs["R_tube"],
        attrs["R_straight_upper"],
        attrs["R_straight_lower"],
        bool(attrs.get("symmetric", 1)),
        err,
    )
    return law, attrs


def flow_error(law: JunctionLaw, curve: LawCurve) -> np.ndarray:
    """Relative error bound of each Q of ``curve`` from the law's stated resistance errors: the
    largest stated error times the meshed parts' share of the knot's total resistance."""
    e = max(law.error.get("R_upper", np.nan), law.error.get("R_lower", np.nan))
    meshed = np.nansum(curve.R_first + curve.R_second, axis=1)
    n = curve.R_first.shape[1]
    lumped = n * (law.lumped("upper") + law.lumped("lower"))
    return e * meshed / (meshed + lumped)
