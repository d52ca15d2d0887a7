"""Comparison files (`fsi-knot compare-experiments`): tables of rows, the solved points, a few curves.

Layout (``docs/results.md``, "Comparison files")::

    /                attrs: format = "fsi-knot-comparison", format_version, created, provenance,
                     and the comparison's own attributes (JSON where structured)
    /tables/<name>   attrs: rows (JSON list of row dicts), rungs (JSON list: the distinct rungs
                     of its rows, "unstated" for a row without one, the rig's baseline left
                     out), mixed_rungs (1 if more than one), and the table's own attributes
                     (e.g. its rung and constant)
    /points/         one dataset per field of the solved points (format_version >= 2), one row
                     per point, in the order they were solved
    /curves/<name>/  datasets with a ``units`` attribute
    /transient/      the integration state of an unsteady point in flight (attrs ``point``, JSON
                     {knot, rung, constant, value, dp}, and ``elapsed`` [s]; one dataset per name
                     of `unsteady.integrate_unsteady`'s state): ``--resume`` continues that point
    /states/<i>      the coupled state (membrane deflection dofs, then the compliant window's
                     wall profiles; m) of point i where it converged: a resumed run seeds its
                     solver's predictor with them (a point's ``"_state"`` key, not a field)

A comparison in progress is the same file written again after every point (`write_comparison`
writes to a temporary name and moves it into place), so a killed run keeps every point solved.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import h5py
import numpy as np

from ..core.errors import InputError
from .writer import _leaves, new_file, write_dataset

FORMAT = "fsi-knot-comparison"
FORMAT_VERSION = 2
#: the rung a row without one is stored under
UNSTATED = "unstated"
#: the "rung" of rows that no knot model made (the peristaltic rig's baseline: the rig alone)
RUNGLESS = "rig"
#: the units of the points' numeric fields (others "1")
POINT_UNITS = {"value": "SI", "dp": "Pa", "Q": "m^3/s", "Q_rms": "m^3/s", "wall_time": "s", "volume": "m^3"}


def _jsonable(v):
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, tuple):
        return list(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def table_rungs(rows: Sequence[Mapping]) -> list[str]:
    """The distinct rungs of a table's rows, in order of appearance (`UNSTATED` for a row without
    one); rows no rung made (`RUNGLESS`: the peristaltic rig alone, its baseline) are left out."""
    out: list[str] = []
    for r in rows:
        rung = r.get("rung") or UNSTATED
        if rung != RUNGLESS and rung not in out:
            out.append(rung)
    return out


def write_comparison(
    path: str | Path,
    attrs: Mapping[str, Any],
    tables: Mapping[str, list[dict]],
    curves: Mapping[str, Mapping[str, tuple[np.ndarray, str]]] | None = None,
    force: bool = False,
    points: Sequence[Mapping[str, Any]] | None = None,
    table_attrs: Mapping[str, Mapping[str, Any]] | None = None,
    transient: Mapping[str, Any] | None = None,
) -> Path:
    """Write a comparison file (to a temporary name, then moved into place). Every table records
    the rungs of its rows (``rungs``, ``mixed_rungs``), so that a table mixing rungs says so.
    ``transient``: ``{"point": {...}, "elapsed": s, "state": {name: array}}``, the unsteady point
    in flight (`read_comparison` gives it back)."""
    with new_file(path, FORMAT, FORMAT_VERSION, attrs, force=force, what="comparison file") as f:
        t = f.create_group("tables")
        for name, rows in tables.items():
            g = t.create_group(name)
            g.attrs["rows"] = json.dumps([{k: _jsonable(v) for k, v in r.items()} for r in rows], default=str)
            rungs = table_rungs(rows)
            g.attrs["rungs"] = json.dumps(rungs)
            g.attrs["mixed_rungs"] = int(len(rungs) > 1)
            for k, v in (table_attrs or {}).get(name, {}).items():
                g.attrs[k] = json.dumps(v) if isinstance(v, (dict, list, tuple)) else v
        if points:
            _write_points(f.create_group("points"), points)
            states = [(i, p.get("_state")) for i, p in enumerate(points)]
            if any(x is not None for _, x in states):
                g = f.create_group("states")
                for i, x in states:
                    if x is not None:
                        write_dataset(g, str(i), np.asarray(x, dtype=float), "m")
        if transient is not None:
            g = f.create_group("transient")
            g.attrs["point"] = json.dumps({k: _jsonable(v) for k, v in transient["point"].items()})
            g.attrs["elapsed"] = float(transient["elapsed"])
            for name, value in transient["state"].items():
                g.create_dataset(name, data=np.asarray(value))
        c = f.create_group("curves")
        for name, data in (curves or {}).items():
            g = c.create_group(name)
            for k, (arr, unit) in data.items():
                write_dataset(g, k, np.asarray(arr), unit)
    return Path(path)


def _write_points(g: h5py.Group, points: Sequence[Mapping[str, Any]]) -> None:
    names = [n for n in points[0] if not n.startswith("_")]  # "_state": /states
    for name in names:
        values = [p.get(name) for p in points]
        if all(isinstance(v, (bool, np.bool_)) for v in values):
            write_dataset(g, name, np.array(values, dtype=np.int8), "1")
        elif all(isinstance(v, (int, float, np.number)) and not isinstance(v, bool) for v in values):
            write_dataset(g, name, np.array(values, dtype=float), POINT_UNITS.get(name, "1"))
        else:
            text = ["" if v is None else (v if isinstance(v, str) else json.dumps(_jsonable(v))) for v in values]
            ds = g.create_dataset(name, data=np.array(text, dtype=h5py.string_dtype()))
            ds.attrs["units"] = "1"
    g.attrs["fields"] = json.dumps(names)


def read_points(f: h5py.File) -> list[dict]:
    """The solved points of an open comparison file (dicts, in the order they were solved; booleans
    as bool, text as str; a converged point's coupled state under ``"_state"`` where stored); []
    for a file without them."""
    g = f.get("points")
    if not isinstance(g, h5py.Group):
        return []
    try:
        names = json.loads(g.attrs.get("fields", "[]"))
    except ValueError:
        names = list(g)
    cols = {}
    for name in names:
        ds = g.get(name)
        if not isinstance(ds, h5py.Dataset):
            continue
        a = ds[()]
        if ds.dtype.kind in "OSU":
            cols[name] = [x.decode() if isinstance(x, bytes) else str(x) for x in a]
        elif ds.dtype == np.int8:
            cols[name] = [bool(x) for x in a]
        else:
            cols[name] = [float(x) for x in a]
    n = min((len(v) for v in cols.values()), default=0)
    out = [{k: v[i] for k, v in cols.items()} for i in range(n)]
    states = f.get("states")
    if isinstance(states, h5py.Group):
        for i, p in enumerate(out):
            if str(i) in states:
                p["_state"] = np.asarray(states[str(i)][()], dtype=float)
    return out


def read_comparison(path: str | Path) -> dict:
    """A comparison file: ``{"attrs", "tables": {name: [row dict]}, "table_attrs": {name: {...}},
    "points": [point dict], "curves": {name: {dataset: array}}, "transient": dict or None}`` (JSON
    attributes decoded); `InputError` if it is not one."""
    p = Path(path)
    try:
        f = h5py.File(p, "r", locking=False)
    except (OSError, FileNotFoundError) as exc:
        raise InputError(f"{str(p)!r} is not a readable comparison file ({exc})") from None
    with f:
        fmt = f.attrs.get("format", "")
        fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
        if fmt != FORMAT:
            raise InputError(f"{str(p)!r} is not an fsi-knot comparison file (format {fmt!r})")
        attrs = {k: _decode(v) for k, v in f.attrs.items()}
        tables, tattrs = {}, {}
        for name, g in f.get("tables", {}).items():
            rows = _decode(g.attrs.get("rows", "[]"))
            tables[name] = rows if isinstance(rows, list) else []
            tattrs[name] = {k: _decode(v) for k, v in g.attrs.items() if k != "rows"}
        curves = {
            name: {k: np.asarray(ds[()]) for k, ds in g.items() if isinstance(ds, h5py.Dataset)}
            for name, g in f.get("curves", {}).items()
            if isinstance(g, h5py.Group)
        }
        points = read_points(f)
        transient = _read_transient(f.get("transient"))
    return {
        "attrs": attrs,
        "tables": tables,
        "table_attrs": tattrs,
        "points": points,
        "curves": curves,
        "transient": transient,
    }


def _read_transient(g) -> dict | None:
    if not isinstance(g, h5py.Group) or "point" not in g.attrs:
        return None
    state = {k: np.asarray(g[k][()]) for k in _leaves(g)}
    return {"point": _decode(g.attrs["point"]), "elapsed": float(g.attrs.get("elapsed", 0.0)), "state": state}


def _decode(v):
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, str) and v[:1] in "[{":
        try:
            return json.loads(v)
        except ValueError:
            return v
    return v


# ----------------------------------------------------------------------------------------------
# several comparison files side by side (`make experiments`, the report)
# ----------------------------------------------------------------------------------------------
#: a prediction within this fraction of the measured number counts as agreeing (issue 37's 30 %)
AGREEMENT = 0.3
#: the roles of rows that are no test of the model: the constant was fitted to it, or the rig takes it
NOT_PREDICTED = ("calibration target", "rig input")


def _number(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def row_key(r: Mapping) -> tuple:
    """What identifies a quoted value across tables: quantity, knots, slope (``fit``), entries."""
    return (r.get("quantity", ""), tuple(r.get("knots") or ()), r.get("fit") or "", tuple(r.get("entries") or ()))


def joined_table(columns: Sequence[tuple[str, Mapping, str]], agreement: float = AGREEMENT) -> dict:
    """The rows of several stored tables side by side, one line per quoted value.

    ``columns``: (title, a comparison read by `read_comparison`, the table's name), e.g. the top
    rung's ``stated`` and ``fitted`` tables, a lower rung's, and ``reduced``. A column whose table
    is missing is kept, empty. Returns ``{"columns": [{"title", "table", "rungs", "mixed_rungs",
    "constant", "value", "agree", "compared"}], "rows": [{"quantity", "knots", "unit", "fit",
    "entries", "measured", "kind", "inferred", "spread", "note", "cells": [{"predicted", "error",
    "rung", "role", "within"} or None per column]}]}``. ``within``: whether ``|predicted -
    measured| <= agreement |measured|`` (None where not comparable). A column's ``agree`` /
    ``compared`` count the printed measured numbers it predicts (the main slope only: ``fit``
    empty or ``initial slope``), leaving out values inferred through a model (labelled
    ``inferred``) and rows that are no test of the model (`NOT_PREDICTED`: the calibration
    target, the rig's input). Every column keeps the rungs of its rows, so that a joined table
    cannot mix rungs without saying so."""
    order: list[tuple] = []
    by_col = []
    for _, comp, name in columns:
        rows = list((comp.get("tables") or {}).get(name, []))
        by_col.append({row_key(r): r for r in rows})
        for r in rows:
            if row_key(r) not in order:
                order.append(row_key(r))
    out_cols = []
    for (title, comp, name), rows in zip(columns, by_col):
        ta = (comp.get("table_attrs") or {}).get(name, {})
        rungs = table_rungs(list(rows.values()))
        out_cols.append(
            {
                "title": title,
                "table": name,
                "rungs": rungs,
                "mixed_rungs": int(len(rungs) > 1),
                "constant": ta.get("constant", ""),
                "value": ta.get("value"),
                "agree": 0,
                "compared": 0,
            }
        )
    out_rows = []
    for key in order:
        first = next(c[key] for c in by_col if key in c)
        measured = first.get("measured")
        kind = first.get("kind") or ""
        row = {
            "quantity": key[0],
            "knots": list(key[1]),
            "unit": first.get("unit", ""),
            "fit": key[2],
            "entries": list(key[3]),
            "measured": measured,
            "kind": kind,
            "inferred": kind == "inferred",
            "spread": first.get("spread"),
            "note": first.get("note", ""),
            "cells": [],
        }
        m = _number(measured)
        main_slope = key[2] in ("", "initial slope")
        for col, c in zip(out_cols, by_col):
            r = c.get(key)
            if r is None:
                row["cells"].append(None)
                continue
            p = _number(r.get("predicted"))
            within = None if (p is None or m is None or m == 0) else bool(abs(p - m) <= agreement * abs(m))
            role = r.get("role") or "prediction"
            row["cells"].append({"predicted": r.get("predicted"), "error": r.get("error"), "rung": r.get("rung") or UNSTATED, "role": role, "within": within})
            if within is not None and main_slope and kind != "inferred" and role not in NOT_PREDICTED:
                col["compared"] += 1
                col["agree"] += int(within)
        out_rows.append(row)
    return {"columns": out_cols, "rows": out_rows, "agreement": agreement}
