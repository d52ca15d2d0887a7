"""Read fsi-knot results files (HDF5, layout in `fsi_knot.study` / `fsi_knot.store`) for people and scripts.

Library side of ``fsi-knot browse``: no argparse, no printing. Everything returned is SI unless a
function says otherwise (`run_table` is in user units: kPa, ml/min, µm).

A *run group* is a group with a ``fidelity`` attribute; the walk stops there (its ``reduced/``
subgroup, which also carries ``fidelity``, is part of the run, not a run). Paths are written without
a leading ``/``, e.g. ``runs/paper_conforming/k12/stokes_L0``.
"""
from __future__ import annotations

import fnmatch
import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from . import units as U
from .errors import InputError
from .store import FORMAT, json_attr

#: columns of `run_table`: (name, source dataset, SI unit -> display unit, header)
TABLE_COLUMNS = (
    ("dp", "dp", "kPa", "dp [kPa]"),
    ("Q", "Q", "ml/min", "Q [ml/min]"),
    ("Q_reduced", None, "ml/min", "Q red [ml/min]"),
    ("dp_m", "dp_m_mean", "kPa", "dp_m [kPa]"),
    ("zeta_max", "zeta_max", "µm", "zeta_max [µm]"),
    ("gap_ratio", "min_gap_ratio", None, "gap ratio"),
    ("iterations", "coupling_iterations", None, "iter"),
    ("converged", "converged", None, "conv"),
)

_GLOB_CHARS = set("*?[")


# ------------------------------------------------------------------------------------------------
# opening and walking
# ------------------------------------------------------------------------------------------------
def open_results(path: str | Path) -> h5py.File:
    """Open a results file read-only; `InputError` if it is missing, not HDF5 or not an fsi-knot file.

    File locking is switched off so that a file being written by a running study can be read.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"results file {str(p)!r} does not exist")
    if p.is_dir():
        raise InputError(f"{str(p)!r} is a directory, not a results file")
    try:
        f = h5py.File(p, "r", locking=False)
    except TypeError:                      # h5py without the locking keyword
        f = _open_plain(p)
    except OSError as exc:
        raise InputError(f"{str(p)!r} is not a readable HDF5 file ({_short(exc)})") from None
    if _text(f.attrs.get("format", "")) != FORMAT:
        f.close()
        raise InputError(f"{str(p)!r} is not an fsi-knot results file (no format={FORMAT!r} attribute)")
    return f


def _open_plain(p: Path) -> h5py.File:
    try:
        return h5py.File(p, "r")
    except OSError as exc:
        raise InputError(f"{str(p)!r} is not a readable HDF5 file ({_short(exc)})") from None


def _short(exc: Exception) -> str:
    return str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__


def _one_line(v: Any) -> str:
    t = _text(v) if v is not None else ""
    return t if t and "\n" not in t and len(t) < 80 else ""


def _text(v: Any) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def is_run(obj) -> bool:
    """True for a run group (a group with a ``fidelity`` attribute)."""
    return isinstance(obj, h5py.Group) and "fidelity" in obj.attrs


def iter_run_groups(group: h5py.Group) -> Iterator[h5py.Group]:
    """Run groups at or under ``group``, in storage (alphabetical) order; does not enter run groups."""
    if is_run(group):
        yield group
        return
    for name in group:
        obj = group.get(name)
        if isinstance(obj, h5py.Group):
            yield from iter_run_groups(obj)


def normalize_path(path: str | None) -> str:
    """``'/runs/x/'`` -> ``'runs/x'``; empty or None -> ``''``."""
    return (path or "").strip().strip("/")


def resolve_path(f: h5py.File, path: str | None) -> str:
    """The stored path that ``path`` names: as given, or with ``runs/`` prepended if that exists.

    Returns the normalized path if it is a group, or a string prefix of at least one run path.
    Raises `InputError` if it names nothing (or a dataset).
    """
    p = normalize_path(path)
    if not p:
        return ""
    candidates = [p] if p.startswith("runs") else [p, f"runs/{p}"]
    for c in candidates:
        obj = f.get(c)
        if isinstance(obj, h5py.Dataset):
            raise InputError(f"PATH {path!r} is a dataset, not a run or a group of runs")
        if isinstance(obj, h5py.Group):
            return c
    paths = run_paths(f)
    for c in candidates:
        if any(r.startswith(c) for r in paths):
            return c
    hint = f"; e.g. {paths[0]!r}" if paths else ""
    raise InputError(f"PATH {path!r}: no run at or under it in {f.filename} ({len(paths)} run(s){hint})")


def run_paths(f: h5py.File) -> list[str]:
    """Paths of every run group in the file."""
    return [g.name.lstrip("/") for g in iter_run_groups(f)]


# ------------------------------------------------------------------------------------------------
# one compact record per run
# ------------------------------------------------------------------------------------------------
@dataclass
class RunRecord:
    """Summary of one run (SI units).

    Attributes
    ----------
    path : str
        HDF5 path of the run group, e.g. ``runs/paper_conforming/k12/stokes_L0``.
    scene_id, scene_name, knot, fidelity : str
    level : int
        Mesh level (-1 for reduced runs).
    grid : dict
        Dotted scene parameter -> SI value of the study grid point.
    status : str
        ``"done"`` or ``"running"`` (a killed study also leaves ``"running"``).
    n_done, n_points : int
        Points written / planned.
    failed : list of int
        Indices of points that did not converge.
    dp_max : float
        Largest |dp| among the converged points [Pa] (NaN if none).
    Q_at_dp_max, Q_reduced_at_dp_max : float
        Q [m^3/s] at ``dp_max``, computed and of the reduced model.
    wall_time : float
        Sum of the per-point wall times [s] (reduced runs: the run's wall time).
    fluid_dofs, membrane_dofs : int or None
        FEM sizes (None for reduced runs).
    has_fields : bool
        Whether membrane deflection / load maps are stored.
    """

    path: str
    scene_id: str
    scene_name: str
    knot: str
    fidelity: str
    level: int
    grid: dict
    status: str
    n_done: int
    n_points: int
    failed: list = field(default_factory=list)
    dp_max: float = math.nan
    Q_at_dp_max: float = math.nan
    Q_reduced_at_dp_max: float = math.nan
    wall_time: float = math.nan
    fluid_dofs: int | None = None
    membrane_dofs: int | None = None
    has_fields: bool = False

    @property
    def n_failed(self) -> int:
        return len(self.failed)

    @property
    def group_path(self) -> str:
        """Path of the scene/knot group holding the run."""
        return self.path.rsplit("/", 1)[0]

    @property
    def label(self) -> str:
        """``'stokes L0'``, ``'lubrication L1'``, ``'reduced'``."""
        return self.fidelity if self.fidelity == "reduced" or self.level < 0 else f"{self.fidelity} L{self.level}"

    def as_dict(self) -> dict:
        d = asdict(self)
        d["n_failed"] = self.n_failed
        return d


def _attr(g: h5py.Group, name: str, default=None):
    v = g.attrs.get(name, default)
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, np.generic):
        v = v.item()
    return v


def n_done_of(g: h5py.Group) -> int:
    """Points written (the ``n_done`` attribute, else the length of ``dp``)."""
    n = _attr(g, "n_done")
    if n is None:
        n = g["dp"].shape[0] if isinstance(g.get("dp"), h5py.Dataset) else 0
    return int(n)


def dataset(g: h5py.Group, name: str, n: int | None = None) -> np.ndarray:
    """``g[name][:n]`` as float (NaN-filled if the dataset is missing or not 1-D)."""
    n = n_done_of(g) if n is None else n
    ds = g.get(name)
    if not isinstance(ds, h5py.Dataset) or ds.ndim != 1:
        return np.full(n, np.nan)
    a = np.asarray(ds[:n], dtype=float)
    return a if a.shape[0] == n else np.concatenate([a, np.full(n - a.shape[0], np.nan)])


def converged_of(g: h5py.Group, n: int | None = None) -> np.ndarray:
    """Boolean convergence flags of the written points (all True if not stored, e.g. reduced studies)."""
    n = n_done_of(g) if n is None else n
    ds = g.get("converged")
    if not isinstance(ds, h5py.Dataset):
        return np.ones(n, bool)
    c = np.asarray(ds[:n]).astype(bool)
    return c if c.shape[0] == n else np.concatenate([c, np.zeros(n - c.shape[0], bool)])


def reduced_at(g: h5py.Group, dp: np.ndarray) -> np.ndarray:
    """The reduced-model Q [m^3/s] of the run's scene at the pressures ``dp`` [Pa] (NaN if unknown).

    Uses the run's ``reduced/`` curve (its own ``dp``/``Q`` for a reduced run without one): by index
    where the pressures coincide, else linear interpolation on a monotone curve.
    """
    dp = np.asarray(dp, float)
    src = g.get("reduced")
    if not isinstance(src, h5py.Group) or "Q" not in src:
        src = g if _attr(g, "fidelity") == "reduced" else None
    if src is None or not isinstance(src.get("dp"), h5py.Dataset) or not isinstance(src.get("Q"), h5py.Dataset):
        return np.full(dp.shape, np.nan)
    rdp = np.asarray(src["dp"][:], float).ravel()
    rq = np.asarray(src["Q"][:], float).ravel()
    if rdp.shape != rq.shape or rdp.size == 0:
        return np.full(dp.shape, np.nan)
    n = min(len(dp), len(rdp))
    if n == len(dp) and np.allclose(rdp[:n], dp, rtol=1e-9, atol=1e-9):
        return rq[:n].copy()
    if rdp.size > 1 and np.all(np.diff(rdp) > 0):
        out = np.interp(dp, rdp, rq)
        out[(dp < rdp[0] - 1e-9) | (dp > rdp[-1] + 1e-9)] = np.nan
        return out
    return np.array([rq[np.flatnonzero(np.isclose(rdp, v))[0]] if np.isclose(rdp, v).any() else np.nan
                     for v in dp])


def run_record(g: h5py.Group) -> RunRecord:
    """The compact `RunRecord` of run group ``g`` (reads attributes plus dp, Q, converged, wall_time)."""
    path = g.name.lstrip("/")
    parts = path.split("/")
    fid = str(_attr(g, "fidelity", ""))
    n = n_done_of(g)
    dp = dataset(g, "dp", n)
    Q = dataset(g, "Q", n)
    conv = converged_of(g, n)
    rec = RunRecord(path=path,
                    scene_id=str(_attr(g, "scene_id", parts[1] if len(parts) > 3 else "")),
                    scene_name=str(_attr(g, "scene_name", _attr(g, "scene_id", parts[1] if len(parts) > 3 else ""))),
                    knot=str(_attr(g, "knot", "")), fidelity=fid, level=int(_attr(g, "level", -1)),
                    grid=json_attr(g, "grid", {}), status=str(_attr(g, "status", "")), n_done=n,
                    n_points=int(_attr(g, "n_points", n)), failed=[int(i) for i in np.flatnonzero(~conv)])
    ok = np.flatnonzero(conv & np.isfinite(dp))
    if ok.size:
        i = ok[np.argmax(np.abs(dp[ok]))]
        rec.dp_max, rec.Q_at_dp_max = float(dp[i]), float(Q[i])
        rec.Q_reduced_at_dp_max = float(reduced_at(g, dp[i:i + 1])[0])
    wt = (np.array([_attr(g, "wall_time")], float) if "wall_time" in g.attrs
          else dataset(g, "wall_time", n))
    rec.wall_time = float(np.nansum(wt)) if np.isfinite(wt).any() else math.nan
    for k in ("fluid_dofs", "membrane_dofs"):
        v = _attr(g, k)
        setattr(rec, k, None if v is None else int(v))
    fg = g.get("fields")
    rec.has_fields = isinstance(fg, h5py.Group) and all(k in fg for k in ("points", "cells", "zeta"))
    return rec


def list_runs(f: h5py.File, path: str | None = None, filter: str | None = None) -> list[RunRecord]:
    """Records of the runs at or under ``path`` (group or string prefix) matching ``filter``.

    Parameters
    ----------
    f : h5py.File
        An open results file (`open_results`).
    path : str, optional
        A run group, a group (``runs/<scene_id>[/<knot>]``) or a string prefix of run paths; the
        leading ``runs/`` may be left out. `InputError` if nothing is there.
    filter : str, optional
        See `matches`.
    """
    p = resolve_path(f, path)
    obj = f.get(p) if p else f
    if isinstance(obj, h5py.Group):
        groups = list(iter_run_groups(obj))
    else:
        groups = [f[r] for r in run_paths(f) if r.startswith(p)]
    if p and not groups:
        inside = next((r for r in run_paths(f) if p.startswith(r + "/")), None)
        raise InputError(f"PATH {path!r} is inside run {inside!r}, not a run" if inside else
                         f"PATH {path!r}: no runs under this group")
    if filter:       # decide on path, status and knot before reading any dataset
        groups = [g for g in groups if matches(RunRecord(path=g.name.lstrip("/"), scene_id="", scene_name="", knot=str(
            _attr(g, "knot", "")), fidelity="", level=-1, grid={}, status=str(_attr(g, "status", "")), n_done=0,
            n_points=0), filter)]
    return sort_records([run_record(g) for g in groups])


_FIDELITY_ORDER = {"reduced": 0, "lubrication": 1, "stokes": 2}


def sort_records(records: list[RunRecord]) -> list[RunRecord]:
    """Order runs by scene, grid values (numerically), knot, fidelity (reduced, lubrication, stokes), level."""
    def key(r: RunRecord):
        def value(v):
            return (0, float(v), "") if isinstance(v, (int, float)) and not isinstance(v, bool) else (1, 0.0, str(v))
        grid = tuple((k, value(v)) for k, v in sorted(r.grid.items()))
        return (r.scene_name, grid, r.scene_id, r.knot, _FIDELITY_ORDER.get(r.fidelity, 9), r.fidelity, r.level,
                r.path)
    return sorted(records, key=key)


def select_runs(records: list[RunRecord], prefix: str | None = None, filter: str | None = None) -> list[RunRecord]:
    """Records whose path starts with ``prefix`` (whole path components) and that match ``filter``."""
    p = normalize_path(prefix)
    out = []
    for r in records:
        if p and not (r.path == p or r.path.startswith(p + "/") or r.path.startswith(f"runs/{p}/")
                      or r.path == f"runs/{p}"):
            continue
        if filter and not matches(r, filter):
            continue
        out.append(r)
    return out


def matches(rec: RunRecord, text: str | None) -> bool:
    """Whether a run matches a filter.

    A text with ``*``, ``?`` or ``[`` is a glob on the run path (``*stokes_L1``, ``runs/*E=6e+05*``);
    any other text is a case-insensitive substring of the path, or equals the status
    (``--filter running``) or the knot (``--filter [12]``).
    """
    if not text:
        return True
    if _GLOB_CHARS & set(text):
        return fnmatch.fnmatchcase(rec.path, text) or fnmatch.fnmatchcase(rec.path, f"runs/{text.lstrip('/')}")
    t = text.lower()
    return t in rec.path.lower() or t == rec.status.lower() or t == rec.knot.lower()


def status_counts(records: list[RunRecord]) -> dict[str, int]:
    """{status: number of runs}, plus ``failed_points`` and ``runs_with_failures``."""
    counts: dict[str, int] = {}
    for r in records:
        counts[r.status or "?"] = counts.get(r.status or "?", 0) + 1
    counts["failed_points"] = sum(r.n_failed for r in records)
    counts["runs_with_failures"] = sum(1 for r in records if r.n_failed)
    return counts


def file_info(f: h5py.File) -> dict:
    """Root attributes (study name, created, format version, provenance dict) and /calibration contents."""
    info = {"file": str(f.filename), "format": _attr(f, "format"), "format_version": _attr(f, "format_version"),
            "created": _attr(f, "created", ""),
            "study_name": _attr(f, "study_name", "") or _one_line(_attr(f, "study", "")),
            "provenance": json_attr(f, "provenance", {}), "calibration": []}
    cal = f.get("calibration")
    if isinstance(cal, h5py.Group):
        info["calibration"] = [f"calibration/{name}" for name in cal] or ["calibration"]
    return info


# ------------------------------------------------------------------------------------------------
# one run in detail
# ------------------------------------------------------------------------------------------------
def get_run(f: h5py.File, path: str) -> h5py.Group:
    """The run group at ``path`` (``runs/`` may be left out); `InputError` if it is not a run."""
    p = resolve_path(f, path)
    g = f.get(p)
    if not is_run(g):
        raise InputError(f"PATH {path!r} is not a run group (no 'fidelity' attribute)")
    return g


def run_datasets(g: h5py.Group) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Every 1-D per-point dataset of a run (first ``n_done`` values, SI) and its units."""
    n = n_done_of(g)
    data, units = {}, {}
    for name, ds in g.items():
        if isinstance(ds, h5py.Dataset) and ds.ndim == 1:
            a = np.asarray(ds[:n])
            data[name] = a.astype(float) if a.dtype.kind == "f" else a
            units[name] = _text(ds.attrs.get("units", ""))
    return data, units


def run_reduced_curve(g: h5py.Group) -> dict:
    """The reduced-model curve stored with the run: dp [Pa], Q [m^3/s] and its scalar attributes (SI)."""
    src = g.get("reduced")
    if not isinstance(src, h5py.Group):
        src = g if _attr(g, "fidelity") == "reduced" else None
    if src is None or "dp" not in src or "Q" not in src:
        return {}
    out = {"dp": np.asarray(src["dp"][:], float).ravel(), "Q": np.asarray(src["Q"][:], float).ravel()}
    for k in ("Q_limit", "Q_at_dp_max", "dp_max", "dp_actuation", "R_linear", "category"):
        if k in src.attrs:
            out[k] = _attr(src, k)
    return out


def run_history(g: h5py.Group) -> list[dict]:
    """Per-point coupling histories: a list (one per written point) of {name: list} (empty if none)."""
    h = g.get("history")
    if not isinstance(h, h5py.Group):
        return []
    out = []
    for k in sorted(h):
        pg = h[k]
        out.append({name: np.asarray(ds[:]).tolist() for name, ds in pg.items() if isinstance(ds, h5py.Dataset)})
    return out


def run_table(g: h5py.Group) -> dict[str, np.ndarray]:
    """The run's points in user units.

    Returns
    -------
    dict
        ``dp`` [kPa], ``Q`` [ml/min], ``Q_reduced`` [ml/min] (reduced model at the same dp),
        ``dp_m`` [kPa] (mean transmural pressure), ``zeta_max`` [µm] (signed), ``gap_ratio`` [1]
        (min residual gap / channel depth), ``iterations`` [1], ``converged`` (bool); NaN where not
        applicable.
    """
    n = n_done_of(g)
    dp = dataset(g, "dp", n)
    out: dict[str, np.ndarray] = {}
    for name, src, unit, _ in TABLE_COLUMNS:
        if name == "Q_reduced":
            a = reduced_at(g, dp)
        elif name == "converged":
            out[name] = converged_of(g, n)
            continue
        else:
            a = dataset(g, src, n)
        out[name] = U.convert(a, unit) if unit else a
    return out


def scene_of(g: h5py.Group) -> dict:
    """The run's scene as a dict (parsed from the ``scene`` TOML attribute, SI); {} if unreadable."""
    try:
        return tomllib.loads(str(_attr(g, "scene", "")))
    except (tomllib.TOMLDecodeError, TypeError):
        return {}


def window_size(scene: dict) -> tuple[float, float] | None:
    """(w_l, w_u) [m]: window extent along x (lower channel width) and z (upper channel width)."""
    ch = scene.get("channel", {}) if isinstance(scene.get("channel"), dict) else {}
    def width(side):
        w = (ch.get(side) or {}).get("width", ch.get("width"))
        return float(w) if isinstance(w, (int, float)) and not isinstance(w, bool) else None
    wl, wu = width("lower"), width("upper")
    return (wl, wu) if wl and wu else None


def scene_summary(scene: dict) -> list[str]:
    """A few human lines of the scene's key parameters (user units)."""
    if not scene:
        return []
    lines = []
    ch = scene.get("channel", {})
    sides = []
    for side in ("upper", "lower"):
        c = {**{k: v for k, v in ch.items() if not isinstance(v, dict)}, **(ch.get(side) or {})}
        if c:
            sides.append(f"{side} {c.get('shape', '?')} w={_q(c.get('width'), 'µm')} h0={_q(c.get('height'), 'µm')}"
                         f" L={_q(c.get('length'), 'mm')}")
    if sides:
        lines.append("; ".join(sides))
    m = scene.get("membrane", {})
    t = scene.get("tube", {})
    fl = scene.get("fluid", {})
    lines.append(f"membrane tau={_q(m.get('thickness'), 'µm')} E={_q(m.get('E'), 'MPa')} nu={m.get('nu', '?')} "
                 f"edges={m.get('edges', '?')}; tube a={_q(t.get('radius'), 'mm')} Lc={_q(t.get('length'), 'mm')}; "
                 f"viscosity {_q(fl.get('viscosity'), 'mPa s')}")
    nu = scene.get("numerics", {})
    if nu:
        keys = ("coupling", "tol", "Q_tol", "max_iterations", "eps_gap", "mesh")
        lines.append("numerics " + " ".join(f"{k}={nu[k]}" for k in keys if k in nu))
    return lines


def _q(v, unit: str) -> str:
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return "?"
    return f"{U.convert(float(v), unit):.4g} {unit}"


_DISPLAY = {U.PRESSURE: ("Pa", "kPa", "MPa", "GPa"), U.LENGTH: ("nm", "µm", "mm", "m"),
            U.VISCOSITY: ("mPa s", "Pa s"), U.TIME: ("ms", "s")}


def grid_dim(key: str):
    """Dimension of a dotted grid key (``membrane.E`` -> pressure), or None if unknown/dimensionless."""
    from dataclasses import fields as dc_fields
    from . import params as P
    cls = {"membrane": P.Membrane, "fluid": P.Fluid, "tube": P.Tube, "reduced": P.Reduced,
           "numerics": getattr(P, "Numerics", None), "channel": P.Channel}.get(key.split(".")[0])
    if cls is None:
        return None
    for f_ in dc_fields(cls):
        if f_.name == key.split(".")[-1]:
            return f_.metadata.get("dim")
    return None


def format_grid_value(key: str, value) -> str:
    """A grid value (SI) for people: ``format_grid_value('membrane.E', 6e5) == '0.6 MPa'``."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return str(value)
    units = _DISPLAY.get(grid_dim(key))
    if not units or value == 0:
        return f"{value:.4g}"
    chosen = units[0]
    for u in units:
        if abs(U.convert(value, u)) >= 1 - 1e-12:
            chosen = u
    return f"{U.convert(value, chosen):.4g} {chosen}"


# ------------------------------------------------------------------------------------------------
# data for the figures
# ------------------------------------------------------------------------------------------------
def group_curves(f: h5py.File, records: list[RunRecord]) -> tuple[list[dict], dict]:
    """Q-dp data of runs (one scene/knot group) for `fsi_knot.plots.fidelity_curves` (SI).

    Returns
    -------
    series : list of dict
        Per non-reduced run: ``label``, ``fidelity``, ``level``, ``dp`` [Pa], ``Q`` [m^3/s],
        ``converged`` (bool array); sorted by fidelity then level.
    reduced : dict
        The reduced-model curve (``dp``, ``Q``) of the reduced run if present, else the longest
        ``reduced/`` curve stored with a run; {} if none.
    """
    series, reduced = [], {}
    for r in sorted(records, key=lambda r: (_FIDELITY_ORDER.get(r.fidelity, 9), r.level)):
        g = f[r.path]
        if r.fidelity == "reduced":
            n = r.n_done
            reduced = {"dp": dataset(g, "dp", n), "Q": dataset(g, "Q", n), "label": "reduced model"}
            continue
        series.append({"label": r.label, "fidelity": r.fidelity, "level": r.level, "dp": dataset(g, "dp", r.n_done),
                       "Q": dataset(g, "Q", r.n_done), "converged": converged_of(g, r.n_done)})
        c = run_reduced_curve(g)
        if c and (not reduced or (reduced.get("label") != "reduced model" and len(c["dp"]) > len(reduced["dp"]))):
            reduced = {"dp": c["dp"], "Q": c["Q"], "label": "reduced model (stored with the run)"}
    return series, reduced


def point_index(g: h5py.Group, k: int | None) -> int:
    """Index of point ``k`` of a run (negative counts from the end; None = last); `InputError` if out of range."""
    n = n_done_of(g)
    if n == 0:
        raise InputError(f"run {g.name.lstrip('/')} has no points yet")
    k = -1 if k is None else int(k)
    if not -n <= k < n:
        raise InputError(f"--point {k}: run {g.name.lstrip('/')} has {n} point(s) (valid {-n}..{n - 1})")
    return k % n


def point_fields(g: h5py.Group, k: int | None = None) -> dict:
    """Membrane maps of point ``k`` of a FEM run (SI).

    Returns
    -------
    dict
        ``index``, ``dp`` [Pa], ``Q`` [m^3/s], ``converged``, ``points`` (n, 2) [m] node (x, z),
        ``cells`` (m, 3), ``zeta`` (n,) [m] deflection (positive into the lower channel), ``q`` (n,) [Pa]
        transmural load (NaN-filled if not stored), ``window`` (w_l, w_u) [m] or None.
    """
    i = point_index(g, k)
    fg = g.get("fields")
    if not isinstance(fg, h5py.Group) or not all(x in fg for x in ("points", "cells", "zeta")):
        why = "a reduced run" if _attr(g, "fidelity") == "reduced" else "the study was run with fields = false"
        raise InputError(f"run {g.name.lstrip('/')} has no stored membrane fields ({why})")
    if fg["zeta"].shape[0] <= i:
        raise InputError(f"run {g.name.lstrip('/')}: fields of point {i} are not stored")
    pts = np.asarray(fg["points"][:], float)
    out = {"index": i, "dp": float(dataset(g, "dp")[i]), "Q": float(dataset(g, "Q")[i]),
           "converged": bool(converged_of(g)[i]), "points": pts, "cells": np.asarray(fg["cells"][:], int),
           "zeta": np.asarray(fg["zeta"][i], float),
           "q": np.asarray(fg["q"][i], float) if "q" in fg and fg["q"].shape[0] > i else np.full(len(pts), np.nan),
           "window": window_size(scene_of(g))}
    return out
