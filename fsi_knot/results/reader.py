"""Reading results files (layout: `fsi_knot.results.schema`, ``docs/results.md``).

The one reader of the package: browse, calibrate, the trade-off analysis, the CLI and the tests
all go through it. No argparse, no printing; everything returned is SI. Files are opened
read-only without locking, so a file being written by a running study can be read.

A *run group* is `schema.is_run`; the walk stops there. Paths are written without a leading
``/``, e.g. ``runs/paper_conforming/k12/stokes_L0``.

Opening a file and checking it for damage (`open_results`, `check_integrity`, `reading`) live in
`fsi_knot.results.opening` and are re-exported here.
"""

from __future__ import annotations

import fnmatch
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from ..core.errors import InputError
from ..core.params import FIDELITIES
from . import schema as S
from .opening import (  # noqa: F401  (the reader's API: opening and checking files)
    _short,
    check_integrity,
    check_results_file,
    damaged,
    open_results,
    reading,
    walk_file,
)
from .runs import (
    RunCurve,
    as_text,
    attr,
    converged_of,
    dataset,
    json_attr,
    n_done_of,
    reduced_at,
    run_models,
    run_reduced_curve,
    run_scene,
    run_warnings,
)
from .schema import is_run

_GLOB_CHARS = set("*?[")


# ------------------------------------------------------------------------------------------------
# walking
# ------------------------------------------------------------------------------------------------
def _one_line(v: Any) -> str:
    t = as_text(v) if v is not None else ""
    return t if t and "\n" not in t and len(t) < 80 else ""


def iter_run_groups(group: h5py.Group) -> Iterator[h5py.Group]:
    """Run groups at or under ``group``, in storage (alphabetical) order; does not enter run groups."""
    if is_run(group):
        yield group
        return
    for name in group:
        try:
            obj = group[name]  # not .get(): that turns a damaged object into None, a run silently lost
        except KeyError as exc:
            raise damaged(group.file.filename, exc, f"{group.name.rstrip('/')}/{name}") from None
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
    parts = S.part_files(Path(f.filename))
    if parts:
        hint += f"; {len(parts)} MPI part file(s) beside it hold runs not merged yet"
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
    warnings : list of str
        The validity warnings stored with the run (`runs.run_warnings`).
    n_outside : int or None
        Points outside the models' assumptions (non-zero ``validity`` bit mask); None if the run
        has no ``validity`` column (files written before it existed).
    membrane, walls : str
        The membrane law (``fvk``, ``neo-hookean``; ``reduced`` for a reduced run) and the wall model
        (``rigid``, ``compliant``) of the run: its attributes, or (files written before them) its
        stored scene's; ``""`` if neither says.
    in_flight : dict
        The unsteady point being integrated when the run was last checkpointed
        (``checkpoint/transient``): ``point`` (index), ``dp`` [Pa], ``t`` (time integrated, s),
        ``steps``; empty if none.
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
    warnings: list = field(default_factory=list)
    n_outside: int | None = None
    membrane: str = ""
    walls: str = ""
    in_flight: dict = field(default_factory=dict)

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


def run_record(g: h5py.Group) -> RunRecord:
    """The compact `RunRecord` of run group ``g`` (reads attributes plus dp, Q, converged, wall_time)."""
    path = g.name.lstrip("/")
    parts = path.split("/")
    fid = str(attr(g, "fidelity", ""))
    n = n_done_of(g)
    dp = dataset(g, "dp", n)
    Q = dataset(g, "Q", n)
    conv = converged_of(g, n)
    rec = RunRecord(
        path=path,
        scene_id=str(attr(g, "scene_id", parts[1] if len(parts) > 3 else "")),
        scene_name=str(attr(g, "scene_name", attr(g, "scene_id", parts[1] if len(parts) > 3 else ""))),
        knot=str(attr(g, "knot", "")),
        fidelity=fid,
        level=int(attr(g, "level", -1)),
        grid=json_attr(g, "grid", {}),
        status=str(attr(g, "status", "")),
        n_done=n,
        n_points=int(attr(g, "n_points", n)),
        failed=[int(i) for i in np.flatnonzero(~conv)],
    )
    ok = np.flatnonzero(conv & np.isfinite(dp))
    if ok.size:
        i = ok[np.argmax(np.abs(dp[ok]))]
        rec.dp_max, rec.Q_at_dp_max = float(dp[i]), float(Q[i])
        rec.Q_reduced_at_dp_max = float(reduced_at(g, dp[i : i + 1])[0])
    wt = np.array([attr(g, "wall_time")], float) if "wall_time" in g.attrs else dataset(g, "wall_time", n)
    rec.wall_time = float(np.nansum(wt)) if np.isfinite(wt).any() else math.nan
    for k in ("fluid_dofs", "membrane_dofs"):
        v = attr(g, k)
        setattr(rec, k, None if v is None else int(v))
    fg = g.get("fields")
    rec.has_fields = isinstance(fg, h5py.Group) and all(k in fg for k in ("points", "cells", "zeta"))
    rec.warnings = run_warnings(g)
    rec.membrane, rec.walls = run_models(g)
    tr = g.get("checkpoint/transient")
    if isinstance(tr, h5py.Group) and int(tr.attrs.get("point", -1)) >= n and "run/t" in tr:
        t = np.asarray(tr["run/t"])
        rec.in_flight = {
            "point": int(tr.attrs["point"]),
            "dp": float(tr.attrs.get("dp", math.nan)),
            "t": float(t[-1]) if t.size else 0.0,
            "steps": int(t.size),
        }
    if isinstance(g.get("validity"), h5py.Dataset):
        v = dataset(g, "validity", n)
        rec.n_outside = int(np.count_nonzero(np.isfinite(v) & (v != 0)))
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
        raise InputError(
            f"PATH {path!r} is inside run {inside!r}, not a run"
            if inside
            else f"PATH {path!r}: no runs under this group"
        )
    if filter:  # decide on path, status and knot before reading any dataset
        groups = [
            g
            for g in groups
            if matches(
                RunRecord(
                    path=g.name.lstrip("/"),
                    scene_id="",
                    scene_name="",
                    knot=str(attr(g, "knot", "")),
                    fidelity="",
                    level=-1,
                    grid={},
                    status=str(attr(g, "status", "")),
                    n_done=0,
                    n_points=0,
                ),
                filter,
            )
        ]
    return sort_records([run_record(g) for g in groups])


_FIDELITY_ORDER = {f: i for i, f in enumerate(FIDELITIES)}


def sort_records(records: list[RunRecord]) -> list[RunRecord]:
    """Order runs by scene, grid values (numerically), knot, fidelity (reduced, lubrication, stokes), level."""

    def key(r: RunRecord):
        def value(v):
            return (0, float(v), "") if isinstance(v, (int, float)) and not isinstance(v, bool) else (1, 0.0, str(v))

        grid = tuple((k, value(v)) for k, v in sorted(r.grid.items()))
        return (r.scene_name, grid, r.scene_id, r.knot, _FIDELITY_ORDER.get(r.fidelity, 9), r.fidelity, r.level, r.path)

    return sorted(records, key=key)


def select_runs(records: list[RunRecord], prefix: str | None = None, filter: str | None = None) -> list[RunRecord]:
    """Records whose path starts with ``prefix`` (whole path components) and that match ``filter``."""
    p = normalize_path(prefix)
    out = []
    for r in records:
        if p and not (
            r.path == p or r.path.startswith(p + "/") or r.path.startswith(f"runs/{p}/") or r.path == f"runs/{p}"
        ):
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
    info = {
        "file": str(f.filename),
        "format": attr(f, "format"),
        "format_version": attr(f, "format_version"),
        "created": attr(f, "created", ""),
        "study_name": attr(f, "study_name", "") or _one_line(attr(f, "study", "")),
        "provenance": json_attr(f, "provenance", {}),
        "calibration": [],
    }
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
        series.append(
            {
                "label": r.label,
                "fidelity": r.fidelity,
                "level": r.level,
                "dp": dataset(g, "dp", r.n_done),
                "Q": dataset(g, "Q", r.n_done),
                "converged": converged_of(g, r.n_done),
            }
        )
        c = run_reduced_curve(g)
        if c and (not reduced or (reduced.get("label") != "reduced model" and len(c["dp"]) > len(reduced["dp"]))):
            reduced = {"dp": c["dp"], "Q": c["Q"], "label": "reduced model (stored with the run)"}
    return series, reduced


# ------------------------------------------------------------------------------------------------
# whole-file summaries and curves for the analyses
# ------------------------------------------------------------------------------------------------
def run_status(path: str | Path) -> dict[str, tuple[str, int]]:
    """{run path: (status, n_done)} of an existing results file ({} if it does not exist)."""
    p = Path(path)
    if not p.exists():
        return {}
    with open_results(p) as f:
        return {g.name.lstrip("/"): (str(attr(g, "status", "")), n_done_of(g)) for g in iter_run_groups(f)}


def normalise_run(run: str) -> str:
    """``'/runs/s/k/t'``, ``'runs/s/k/t'`` or ``'s/k/t'`` -> ``'s/k/t'``."""
    r = run.strip().strip("/")
    return r[len(S.RUNS) + 1 :] if r.startswith(S.RUNS + "/") else r


def read_curve(f: h5py.File, run: str) -> RunCurve:
    """One stored run (scene and points) of an open file; `InputError` naming the known runs."""
    r = normalise_run(run)
    g = f.get(f"{S.RUNS}/{r}")
    if not is_run(g) or r.count("/") != 2:
        known = [p[len(S.RUNS) + 1 :] for p in run_paths(f)]
        raise InputError(f"run {run!r} not in {f.filename}; runs: {', '.join(known) if known else 'none'}")
    for name in ("dp", "Q"):
        if name not in g:
            raise InputError(f"run {r}: dataset {name!r} missing")
    n = n_done_of(g)
    return RunCurve(
        run=r,
        scene=run_scene(g),
        fidelity=str(attr(g, "fidelity")),
        level=int(attr(g, "level", -1)),
        dp=dataset(g, "dp", n),
        Q=dataset(g, "Q", n),
        converged=converged_of(g, n),
    )


def read_calibration(path: str | Path, run: str | None = None) -> list[dict]:
    """Stored fits as dicts (attributes decoded, datasets as arrays), optionally of one run."""
    out = []
    with open_results(path) as f:
        cal = f.get(S.CALIBRATION)
        if not isinstance(cal, h5py.Group):
            return out
        want = normalise_run(run) if run else None

        def visit(name, obj):
            if isinstance(obj, h5py.Group) and "method" in obj.attrs:
                if want and normalise_run(str(attr(obj, "run"))) != want:
                    return
                d = {k: attr(obj, k) for k in obj.attrs}
                for k in ("fitted", "at_bound", "membrane"):
                    if isinstance(d.get(k), str):
                        d[k] = json.loads(d[k]) if d[k] else ([] if k != "membrane" else {})
                for k in obj:
                    d[k] = obj[k][()]
                d["path"] = obj.name
                out.append(d)

        cal.visititems(visit)
    return out
