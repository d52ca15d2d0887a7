"""What a report shows, read from results and comparison files alone (SI, plain Python objects).

Everything goes through the results layer's readers; nothing here knows the HDF5 layout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.errors import InputError
from ..results import comparison as C
from ..results import law as L
from ..results import reader as R
from ..results import schema as S
from ..results import summaries
from ..results.runs import dataset, json_attr, run_datasets, run_history, run_reduced_curve


@dataclass
class RunView:
    """One run of a results file, as the report shows it (SI)."""

    path: str
    label: str
    scene_id: str
    knot: str
    fidelity: str
    level: int
    status: str
    n_done: int
    n_points: int
    columns: dict  # name -> array of the first n_done values (the point columns present)
    failures: dict  # point index -> reason
    notes: dict  # point index -> how it converged
    warnings: list
    histories: list  # per point: {name: list}
    reduced: dict
    provenance: dict
    has_fields: bool
    wall_time: float
    membrane: str = ""  # the membrane law of the run (`reader.RunRecord.membrane`)
    walls: str = ""  # its wall model

    @property
    def dp(self) -> np.ndarray:
        return self.columns.get("dp", np.zeros(0))

    @property
    def Q(self) -> np.ndarray:
        return self.columns.get("Q", np.full(self.n_done, math.nan))

    @property
    def converged(self) -> np.ndarray:
        c = self.columns.get("converged")
        return np.ones(self.n_done, bool) if c is None else np.asarray(c) != 0

    @property
    def validity(self) -> np.ndarray | None:
        return self.columns.get("validity")

    @property
    def unsteady(self) -> np.ndarray | None:
        """The ``unsteady`` column where the file has one (points whose flow did not settle)."""
        return self.columns.get("unsteady")

    @property
    def group(self) -> str:
        return self.path.rsplit("/", 1)[0]


@dataclass
class FileView:
    """One input file of a report."""

    path: Path
    kind: str  # "results" | "comparison" | "law"
    info: dict = field(default_factory=dict)  # root attributes (study name, created, provenance, ...)
    runs: list = field(default_factory=list)  # RunView
    calibration: list = field(default_factory=list)  # stored fits (dicts, `reader.read_calibration`)
    tradeoff: dict = field(default_factory=dict)  # shape -> arrays (`summaries.read_tradeoff`)
    knots: dict = field(default_factory=dict)  # `summaries.read_knots_summary`
    comparison: dict = field(default_factory=dict)  # `summaries.read_comparison`
    validity_flags: tuple = S.VALIDITY_FLAGS

    @property
    def groups(self) -> dict[str, list]:
        """Runs by scene/knot group, in the readers' order."""
        out: dict[str, list] = {}
        for r in self.runs:
            out.setdefault(r.group, []).append(r)
        return out


def _run_view(g, rec: R.RunRecord) -> RunView:
    n = rec.n_done
    data, _ = run_datasets(g)
    columns = {name: np.asarray(data[name][:n]) for name in data if len(data[name]) >= n and name in _COLUMNS}
    for name in ("dp", "Q"):
        columns.setdefault(name, dataset(g, name, n))
    if "unsteady" in data:
        columns["unsteady"] = np.asarray(data["unsteady"][:n])
    return RunView(
        path=rec.path,
        label=rec.label,
        scene_id=rec.scene_id,
        knot=rec.knot,
        fidelity=rec.fidelity,
        level=rec.level,
        status=rec.status,
        n_done=n,
        n_points=rec.n_points,
        columns=columns,
        failures={int(k): str(v) for k, v in json_attr(g, "failures", {}).items() if str(k).lstrip("-").isdigit()},
        notes={int(k): str(v) for k, v in json_attr(g, "notes", {}).items() if str(k).lstrip("-").isdigit()},
        warnings=rec.warnings,
        histories=run_history(g),
        reduced=run_reduced_curve(g) if rec.fidelity != "reduced" else {},
        provenance=json_attr(g, "provenance", {}),
        has_fields=rec.has_fields,
        wall_time=rec.wall_time,
        membrane=rec.membrane,
        walls=rec.walls,
    )


_COLUMNS = set(S.POINT_NAMES)


def read_results_file(path: Path) -> FileView:
    """The runs and stored analyses of a results file (checked for damage first)."""
    R.check_integrity(path)
    view = FileView(path=path, kind="results")
    with R.reading(path), R.open_results(path) as f:
        view.info = R.file_info(f)
        legend = json_attr(f, "validity_flags", {})
        if legend:  # the bit names the file itself gives
            view.validity_flags = tuple(str(legend[k]).split(":", 1)[0] for k in sorted(legend, key=int))
        for rec in R.list_runs(f):
            view.runs.append(_run_view(f[rec.path], rec))
        view.tradeoff = summaries.read_tradeoff(f)
        view.knots = summaries.read_knots_summary(f)
    view.calibration = R.read_calibration(path)
    return view


def read_file(path: str | Path) -> FileView:
    """A results, comparison or junction-law file; `InputError` for anything else."""
    p = Path(path)
    fmt = summaries.file_format(p)
    if fmt == S.FORMAT:
        return read_results_file(p)
    if fmt == C.FORMAT:
        comp = summaries.read_comparison(p)
        return FileView(path=p, kind="comparison", info=comp["attrs"], comparison=comp)
    if fmt == L.FORMAT:
        _, _, attrs = L.read_law(p)
        return FileView(path=p, kind="law", info={k: summaries.decoded_json(v) for k, v in attrs.items()})
    raise InputError(
        f"{str(p)!r} is not an fsi-knot results, comparison or law file "
        f"(format {fmt!r}; a report reads the files of `fsi-knot study`, `reduced-study`, `compare-experiments`, `law`)"
    )
