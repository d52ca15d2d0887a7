"""The docs' page of measured results, generated from the study files kept in ``archive/``
(``archive/README.md``): ``docs/generated/measured.md``, written by ``make docs``
(``scripts/measured_page.py``).

Every number on the page is read from those files through the results layer and the analyses
that own them (`fsi_knot.analysis.tradeoff`, `fsi_knot.analysis.refit`), beside the constants the
package ships (`fsi_knot.analysis.validity`, `fsi_knot.analysis.fidelity`); the model pages link
to it instead of quoting the numbers. A study file that is not in the folder gives a line saying
so (and the make target that makes it) in place of its tables; a file that is not a results file,
or holds another study, is an `InputError`. The text depends on the files alone (no date, no
machine), so that a test can regenerate it and compare.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..analysis import fidelity as F
from ..analysis import validity as V
from ..analysis.compare import CONSTANTS, WINDOW_WALLS_POINTS
from ..analysis.constants import effects, read_fitted
from ..analysis.refit import (
    CONFIDENCE,
    Factor,
    cost_factor,
    factor,
    level_factors,
    ns_time_ratios,
    pairs,
    refit_law,
)
from ..analysis.tradeoff import analyse, point_state, read_rungs, summary
from ..core.errors import InputError
from ..core.units import convert
from ..results.comparison import read_comparison
from ..results.reader import open_results, read_curve
from ..results.runs import dataset
from .collect import FileView, read_results_file


@dataclass(frozen=True)
class Study:
    """An archived study file the page reads: its name in the folder, the study it must hold
    (the file's ``study_name``) and the make target that makes it."""

    file: str
    study: str
    target: str


#: the archived study files, by the key the sections use (archive/README.md)
STUDIES = {
    "tradeoff": Study("tradeoff_quick.h5", "tradeoff_quick", "make tradeoff-quick"),
    "tradeoff_ns_l2": Study("tradeoff_ns_l2.h5", "tradeoff_ns_l2", "make tradeoff-ns-l2"),
    "walls": Study("walls.h5", "walls", "make walls"),
    "membrane_law": Study("membrane_law.h5", "membrane_law", "make membrane-law"),
    "inertia": Study("inertia.h5", "inertia", "make inertia"),
    "top_rung_rungs": Study("top_rung_rungs.h5", "top_rung_rungs", "make study-top_rung_rungs"),
    "top_rung": Study("top_rung.h5", "top_rung", "make study-top_rung"),
    "top_rung_rect": Study("top_rung_rect.h5", "top_rung_rect", "make study-top_rung_rect"),
}
#: the studies of the top-rung section, and the order of its rows (fluid, membrane, walls)
_TOP_RUNG = ("top_rung_rungs", "top_rung", "top_rung_rect")
_TOP_ORDER = {"fvk": 0, "neo-hookean": 1, "rigid": 0, "compliant": 1}
#: a paired study: its correction (`fsi_knot.analysis.refit.CORRECTIONS`), the variants without and
#: with it as the tables name them, and the law's abscissa. The sections' anchors (``{#walls}``, ...)
#: are what the model pages link to; ``mkdocs build --strict`` fails on a link to a missing one.
_PAIRED = {
    "walls": ("walls", "rigid", "compliant", "wall number x"),
    "membrane_law": ("finite_strain", "FvK", "neo-Hookean", "FvK slope"),
}
_SHAPES = ("conforming", "rectangular")
#: the rungs of the paired studies (`make walls`, `make membrane-law`)
_RUNGS = (("lubrication", 0), ("stokes", 0))
#: the ladder's rungs in the order the tables list them (cheapest model first)
_FIDELITY_ORDER = {"reduced": 0, "lubrication": 1, "stokes": 2, "navier-stokes": 3}


def _rung_key(fidelity: str, level: int) -> tuple:
    return (_FIDELITY_ORDER.get(fidelity, 9), level)


# ------------------------------------------------------------------------------------------------
# formatting (the page's only number formats)
# ------------------------------------------------------------------------------------------------
def num(v, digits: int = 4) -> str:
    """``v`` to ``digits`` significant digits; ``–`` for None or NaN."""
    if v is None or not math.isfinite(float(v)):
        return "–"
    return f"{float(v):.{digits}g}"


def flow(Q) -> str:
    """A flow rate [m^3/s] in ml/min, 4 significant digits (``failed`` for NaN: a failed point)."""
    return "failed" if Q is None or not math.isfinite(float(Q)) else num(convert(float(Q), "ml/min"), 4)


def percent(v, digits: int = 3, sign: bool = True) -> str:
    """A relative change as a percentage (``+1.83 %``)."""
    if v is None or not math.isfinite(float(v)):
        return "–"
    return f"{100 * float(v):{'+' if sign else ''}.{digits}g} %"


def kpa(dp) -> str:
    return num(convert(float(dp), "kPa"), 4)


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def table(headers, rows) -> str:
    """A markdown table (cells escaped)."""
    out = ["| " + " | ".join(_cell(h) for h in headers) + " |", "|" + "---|" * len(headers)]
    out += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def _missing(key: str, archive: Path) -> str:
    s = STUDIES[key]
    return (
        f"*Not generated: `{archive.name}/{s.file}` is not there (study `{s.study}`; `{s.target}` makes it, "
        "archive/README.md says how a file is archived).*"
    )


# ------------------------------------------------------------------------------------------------
# reading
# ------------------------------------------------------------------------------------------------
def read_archive(archive: str | Path) -> dict[str, FileView | None]:
    """{key of `STUDIES`: the file's view (runs, attributes), or None if the file is not there}.

    Every file present is checked for damage and must hold its study (`InputError` otherwise)."""
    archive = Path(archive)
    if not archive.is_dir():
        raise InputError(f"archive folder {str(archive)!r} does not exist")
    out: dict[str, FileView | None] = {}
    for key, s in STUDIES.items():
        path = archive / s.file
        if not path.is_file():
            out[key] = None
            continue
        view = read_results_file(path)
        if view.info.get("study_name") != s.study:
            raise InputError(
                f"{path}: holds study {view.info.get('study_name')!r}, not {s.study!r} (archive/README.md)"
            )
        out[key] = view
    return out


# ------------------------------------------------------------------------------------------------
# sections
# ------------------------------------------------------------------------------------------------
def _files_section(archive: Path, views: dict) -> str:
    rows = []
    for key, s in STUDIES.items():
        v = views[key]
        if v is None:
            rows.append([f"`{s.file}`", s.study, "not archived", "", "", "", s.target])
            continue
        n = sum(r.n_done for r in v.runs)
        ok = sum(int(np.count_nonzero(r.converged)) for r in v.runs)
        prov = v.info.get("provenance") or {}
        rows.append(
            [
                f"`{s.file}`",
                s.study,
                str(v.info.get("created", ""))[:10],
                str(prov.get("git_revision", "")),
                len(v.runs),
                f"{ok}/{n}",
                num(sum(r.wall_time for r in v.runs) / 60, 3),
            ]
        )
    return (
        "## The files {#files}\n\n"
        f"The study files in `{archive.name}/` that this page reads (how each was made: archive/README.md). "
        "A run's wall time is that of its points on the machine that ran it, with other work beside it.\n\n"
        + table(["file", "study", "created", "git revision", "runs", "converged points", "run time [min]"], rows)
    )


def _split(rung: str) -> tuple[str, int]:
    """``"stokes_L1"`` -> ``("stokes", 1)``; ``"reduced"`` -> ``("reduced", -1)``."""
    name, _, level = rung.partition("_L")
    return name, int(level) if level else -1


def _tradeoff_section(archive: Path, views: dict) -> str:
    if views["tradeoff"] is None:
        return "## Speed and accuracy: the trade-off ladder {#tradeoff}\n\n" + _missing("tradeoff", archive)
    quick = views["tradeoff"].path
    extra = [views["tradeoff_ns_l2"].path] if views["tradeoff_ns_l2"] is not None else []
    rows, refs = analyse(quick, extra)
    summ = summary(rows)
    parts = [
        "## Speed and accuracy: the trade-off ladder {#tradeoff}",
        f"`{STUDIES['tradeoff'].file}` joined with `{STUDIES['tradeoff_ns_l2'].file}` (the Navier–Stokes rung at "
        "level 2), analysed by `fsi_knot.analysis.tradeoff` ([Speed and accuracy](../models/speed-accuracy.md)): "
        "each rung's error in Q against the grid-convergence reference that leaves it out. *failed*: no "
        "converged point; *unjudged*: converged without a reference. The summary of these rows is "
        "`fsi_knot/data/tradeoff_summary.json`, which `auto` reads.",
    ]
    if not extra:
        parts.append(_missing("tradeoff_ns_l2", archive))
    by_rung = {(r.shape, r.rung, r.dp): r for r in rows}
    rungs = read_rungs(quick)
    for path in extra:  # as `analyse` joins them: a rung of the extra file replaces the ladder's
        for shape, rs in read_rungs(path).items():
            have = {(r.fidelity, r.level) for r in rs}
            rungs[shape] = [r for r in rungs.get(shape, []) if (r.fidelity, r.level) not in have] + rs
    for shape in _SHAPES:
        if shape not in summ:
            continue
        dps = sorted({r.dp for r in rows if r.shape == shape})
        head = ["rung", "status", *[f"error {kpa(p)} kPa" for p in dps], "worst judged", "time per point [s]"]
        body = []
        for rung, d in sorted(summ[shape].items(), key=lambda kv: _rung_key(*_split(kv[0]))):
            cells = []
            for p in dps:
                r = by_rung.get((shape, rung, p))
                state = point_state(r) if r is not None else "–"
                cells.append(percent(r.error_Q, sign=False) if state == "judged" else state)
            body.append([rung, d["status"], *cells, percent(d["error"], sign=False), num(d["time"], 3)])
        parts.append(f"**{shape}**: errors in Q\n\n" + table(head, body))
        head = ["rung", *[f"Q {kpa(p)} kPa [ml/min]" for p in dps], *[f"time {kpa(p)} kPa [s]" for p in dps]]
        body = []
        for r in sorted(rungs.get(shape, []), key=lambda r: _rung_key(r.fidelity, r.level)):
            Q = [flow(r.Q[np.flatnonzero(r.dp == p)[0]]) if np.any(r.dp == p) else "–" for p in dps]
            t = [num(r.time[np.flatnonzero(r.dp == p)[0]], 3) if np.any(r.dp == p) else "–" for p in dps]
            body.append([r.name, *Q, *t])
        parts.append(f"**{shape}**: flow rate and wall time per point\n\n" + table(head, body))
        ref = refs.get(shape)
        if ref:
            body = [
                [kpa(p), st, num(o, 3), percent(g, sign=False), flow(q)]
                for p, st, o, g, q in zip(ref["dp"], ref["status_Q"], ref["order_Q"], ref["gci_Q"], ref["Q_ref"])
            ]
            parts.append(
                f"**{shape}**: the reference of all Stokes levels ({', '.join(f'L{lv}' for lv in ref['levels'])})\n\n"
                + table(["Δp [kPa]", "sequence", "observed order", "GCI", "Q reference [ml/min]"], body)
            )
    notes = _notes([views["tradeoff"], *([views["tradeoff_ns_l2"]] if extra else [])])
    if notes:
        parts.append("Points that failed, or converged only after pressure sub-steps:\n\n" + notes)
    return "\n\n".join(parts)


def _notes(files: list[FileView]) -> str:
    """The failed points and the points stored with a note on how they converged (the runs'
    ``failures`` and ``notes``), as a table ('' if none)."""
    rows = []
    for v in files:
        for r in v.runs:
            for k, why in sorted({**r.notes, **r.failures}.items()):
                state = "failed" if k in r.failures else "converged"
                rows.append([f"`{r.path.split('/', 1)[1]}`", kpa(r.dp[k]), state, why])
    return table(["run", "Δp [kPa]", "point", "how (the run's `failures` or `notes`)"], rows) if rows else ""


def _paired_section(key: str, archive: Path, views: dict) -> str:
    correction, off, on, abscissa = _PAIRED[key]
    title = {
        "walls": "## Compliant walls: rigid against compliant straight segments {#walls}",
        "membrane_law": "## Finite strain: the FvK against the neo-Hookean membrane {#finite-strain}",
    }[key]
    if views[key] is None:
        return f"{title}\n\n" + _missing(key, archive)
    law = V.WALLS_LAW if correction == "walls" else V.FINITE_STRAIN_LAW
    law_name = "WALLS_LAW" if correction == "walls" else "FINITE_STRAIN_LAW"
    intro = {
        "walls": "`make walls`: the paper's `[12]` with rigid and with compliant walls, FvK membrane, level 0. "
        "The compliant walls of these runs are the straight segments only: they were made (archive/README.md) "
        "before the block round the window existed, so they are today's `[walls] window = false`, although "
        "their stored scenes, read now, take the default `window = true`. *x*: the lower channel's wall number "
        "`|Δp| w / (E h0)`, the abscissa of `WALLS_LAW` ([Validity](../models/validity.md)).",
        "membrane_law": "`make membrane-law`: the paper's `[12]` with the FvK and with the neo-Hookean membrane, "
        "rigid walls, level 0. *slope*: the largest membrane slope of the coupled FvK point, the abscissa of "
        "`FINITE_STRAIN_LAW` ([Validity](../models/validity.md)). These runs predate the contact at the "
        "membrane's actual position ([Membrane: Contact](../models/membrane.md#contact)).",
    }[key]
    ps = pairs([views[key].path], correction)
    parts = [title, intro]
    for shape in _SHAPES:
        by = {(p.fidelity, p.level, p.dp): p for p in ps if p.shape == shape}
        dps = sorted({p.dp for p in ps if p.shape == shape})
        if not dps:
            continue
        shared = correction == "walls"  # the wall number is the scene's at dp, the same for every rung
        head = ["Δp [kPa]", abscissa] if shared else ["Δp [kPa]"]
        for fid, lv in _RUNGS:
            name = f"{fid} L{lv}"
            head += ([] if shared else [f"{abscissa} ({name})"]) + [
                f"Q {off}, {name} [ml/min]",
                f"Q {on}, {name} [ml/min]",
                f"change, {name}",
            ]
        head.append(f"{law_name} at {abscissa.split()[-1]}" + ("" if shared else f" ({_RUNGS[0][0]})"))
        body = []
        for dp in dps:
            first = by.get((_RUNGS[0][0], _RUNGS[0][1], dp))
            row = [kpa(dp)] + ([num(first.abscissa, 3) if first else "–"] if shared else [])
            for fid, lv in _RUNGS:
                p = by.get((fid, lv, dp))
                cells = [flow(p.Q_off), flow(p.Q_on), percent(p.effect)] if p is not None else ["–"] * 3
                row += ([] if shared else [num(p.abscissa, 3) if p is not None else "–"]) + cells
            row.append(percent(law[shape](first.abscissa), sign=False) if first else "–")
            body.append(row)
        parts.append(f"**{shape}**\n\n" + table(head, body))
    notes = _notes([views[key]])
    if notes:
        parts.append("Points that failed, or converged with a note:\n\n" + notes)
    if correction == "walls":
        (p1, e1), (p2, e2) = WINDOW_WALLS_POINTS
        parts.append(
            "The block round the window (today's default compliant walls, `window = true`) adds to these gains: "
            f"`WINDOW_WALLS_POINTS` (`fsi_knot.analysis.compare`) = {percent(e1)} at {kpa(p1)} kPa and "
            f"{percent(e2)} at "
            f"{kpa(p2)} kPa over the straight segments alone (conforming `[12]`, lubrication L0, FvK). Shipped, but "
            "measured by runs that are not archived: nothing checks it against stored points."
        )
    return "\n\n".join(parts)


def _law_cells(law) -> list[str]:
    return [num(law.c, 4), num(law.p, 4), f"{num(law.lo, 4)}–{num(law.hi, 4)}", str(law.n), percent(law.rms, 2, False)]


def _laws_section(archive: Path, views: dict) -> str:
    laws = (
        ("INERTIA_LAW", "inertia", "inertia", V.INERTIA_LAW),
        ("FINITE_STRAIN_LAW", "finite_strain", "membrane_law", V.FINITE_STRAIN_LAW),
        ("WALLS_LAW", "walls", "walls", V.WALLS_LAW),
    )
    cols = ("c", "p", "range", "points", "rms (log)")
    head = ["law", "section", *[f"shipped {c}" for c in cols], *[f"refit {c}" for c in cols], "drift"]
    body, missing = [], []
    for name, correction, key, shipped in laws:
        fits = refit_law([views[key].path], correction) if views[key] is not None else {}
        if views[key] is None:
            missing.append(_missing(key, archive).replace("*Not generated:", f"*{name}: not refitted:"))
        for shape in _SHAPES:
            fit = fits.get(shape)
            refit_cells = [*_law_cells(fit.law), num(fit.drift(shipped[shape]), 2)] if fit is not None else ["–"] * 6
            body.append([f"`{name}`", shape, *_law_cells(shipped[shape]), *refit_cells])
    return "\n\n".join(
        [
            "## The effect laws: shipped and refitted {#effect-laws}",
            "`|ΔQ/Q| = c x^p` per section (`fsi_knot.analysis.validity`, [Validity](../models/validity.md)): the "
            "shipped constants, and their refit from the archived study (`fsi_knot.analysis.refit`). *drift*: the "
            f"largest distance of the shipped law from the refit over the fitted range, in units of the refit's "
            f"{100 * CONFIDENCE:g} % confidence band (at most 1: the shipped law is the runs'; "
            "`tests/analysis/test_effect_laws.py`).",
            table(head, body),
            *missing,
        ]
    )


def _probe_section(archive: Path, views: dict) -> str:
    title = "## The probe's abscissas at 40 kPa {#probe}"
    if views["tradeoff"] is None:
        return f"{title}\n\n" + _missing("tradeoff", archive)
    head = ["section", "Re'", "INERTIA_LAW range", "slope", "FINITE_STRAIN_LAW range", "wall number"]
    head += ["WALLS_LAW range", "WALLS_LAW there"]
    body = []
    with_walls = {}
    if views["walls"] is not None:
        with_walls = {(p.shape, p.fidelity, p.level, p.dp): p for p in pairs([views["walls"].path], "walls")}
    with open_results(views["tradeoff"].path) as f:
        for shape in _SHAPES:
            run = f"paper_{shape}/k12/lubrication_L0"
            c = read_curve(f, run)
            k = np.flatnonzero(c.dp == 40e3)
            if not len(k) or not c.converged[k[0]]:
                continue
            g = f[f"runs/{run}"]
            re_, slope = dataset(g, "reynolds", c.dp.size)[k[0]], dataset(g, "max_slope", c.dp.size)[k[0]]
            x = V.wall_numbers(c.scene, 40e3)["lower"][1]
            measured = with_walls.get((shape, "lubrication", 0, 40e3))
            cells = [shape]
            for value, law in ((re_, V.INERTIA_LAW), (slope, V.FINITE_STRAIN_LAW), (x, V.WALLS_LAW)):
                cells += [num(value, 3), f"{law[shape].where(value)} ({num(law[shape].lo, 3)}–{num(law[shape].hi, 3)})"]
            there = percent(V.WALLS_LAW[shape](x), sign=False)
            if measured is not None:
                there += f" (measured {percent(measured.effect, sign=False)})"
            body.append([*cells, there])
    return "\n\n".join(
        [
            title,
            "`auto` evaluates the effect laws on its probe point, the coupled lubrication L0 point with the FvK "
            "membrane and rigid walls at the sweep's largest `|Δp|` "
            "([Speed and accuracy](../models/speed-accuracy.md)). For the paper's 0–40 kPa scenes that is the "
            f"coupled point the ladder stores at 40 kPa (`{STUDIES['tradeoff'].file}`, `lubrication_L0`; reached "
            "from other pressures, so the same to the coupling tolerance); the wall number follows from its scene. "
            "Above a law's range the effect is not known and `auto` switches the correction on.",
            table(head, body),
        ]
    )


def _factor_cells(f: Factor, shipped: float) -> list[str]:
    return [
        num(shipped, 3),
        num(f.value, 3),
        f"{num(f.lo, 3)}–{num(f.hi, 3)}",
        str(f.n),
        "yes" if f.holds(shipped) else "**no**",
    ]


def _factors_section(archive: Path, views: dict) -> str:
    head = ["constant", "what it is", "shipped", "measured", f"{100 * CONFIDENCE:g} % interval", "pairs", "inside"]
    body, parts = [], []
    title = "## The factors of `auto` against the archive {#factors}"
    if views["tradeoff"] is not None:
        lf = level_factors(views["tradeoff"].path)
        for name, key, what in (
            ("STOKES_TIME_GROWTH", "stokes_time", "Stokes wall time, level l+1 over l"),
            ("LUBRICATION_TIME_GROWTH", "lubrication_time", "lubrication wall time, level l+1 over l"),
            ("STOKES_ERROR_DECAY", "stokes_error", "Stokes level difference, l+1 over l"),
        ):
            body.append([f"`{name}`", what, *_factor_cells(lf[key], getattr(F, name))])
        paths = [views["tradeoff"].path] + ([views["tradeoff_ns_l2"].path] if views["tradeoff_ns_l2"] else [])
        ratios = ns_time_ratios(paths)
        low = factor([r for _, _, p, r, ok in ratios if ok and p <= 10e3])
        body.append(
            ["`NS_TIME_FACTOR`", "Navier–Stokes over Stokes point, up to 10 kPa", *_factor_cells(low, F.NS_TIME_FACTOR)]
        )
    else:
        parts.append(_missing("tradeoff", archive))
    for key, correction, name, what in (
        ("membrane_law", "finite_strain", "NEO_HOOKEAN_TIME_FACTOR", "neo-Hookean over FvK point"),
        ("walls", "walls", "COMPLIANT_TIME_FACTOR", "compliant over rigid walls point"),
    ):
        if views[key] is None:
            parts.append(_missing(key, archive))
            continue
        f = cost_factor([views[key].path], correction)
        body.append([f"`{name}`", what, *_factor_cells(f, getattr(F, name))])
    text = [
        title,
        "The quick estimate's per-level factors and the cost factors of `fsi_knot.analysis.fidelity`, against the "
        "ratios of the archived runs (`fsi_knot.analysis.refit`: geometric means, failed points left out; the "
        "cost factors leave out each run's first point, which carries its set-up).",
        table(head, body),
    ]
    if views["tradeoff"] is not None:
        by = {}
        for shape, lv, p, r, ok in ratios:
            by.setdefault((shape, lv), {})[p] = num(r, 3) + ("" if ok else " (failed)")
        dps = sorted({p for _, _, p, _, _ in ratios})
        rows = [[shape, f"L{lv}", *[d.get(p, "–") for p in dps]] for (shape, lv), d in sorted(by.items())]
        text.append(
            "Navier–Stokes point over Stokes point, wall time, per level and pressure (a failed Navier–Stokes point "
            "counts the time it took to fail):\n\n" + table(["section", "level", *[f"{kpa(p)} kPa" for p in dps]], rows)
        )
    return "\n\n".join(text + parts)


HEADER = """# Measured results (generated)

<!-- Generated by scripts/measured_page.py (make docs) from archive/*.h5; do not edit.
     tests/report/test_measured.py fails when this page is not what the archive gives. -->

Generated from the study files kept in `archive/` by `fsi_knot.report.measured` (`make docs` runs it
before building the site); every number below is read from them or is a constant the package ships.
The model pages link here instead of quoting these numbers. Flow rates in ml/min, changes relative
in Q, levels the mesh levels of [Geometry and meshes](../models/geometry.md)."""


def _top_rung_section(archive: Path, views: dict) -> str:
    title = "## The top rung, together {#top-rung}"
    intro = (
        "The paper's `[12]` on the combined rung (`make study-top_rung`, `make study-top_rung_rect`: "
        "Navier–Stokes, the neo-Hookean membrane, compliant walls with the block round the window, level 0) "
        "beside the Stokes rungs with one structural correction at a time (`make study-top_rung_rungs`). "
        "Q in ml/min; *mean*: an unsteady point's time mean ([Unsteady](../models/unsteady.md)); *failed*: a "
        "point that did not converge; –: not solved (a study not finished; its file resumes it, "
        "archive/README.md)."
    )
    present = [k for k in _TOP_RUNG if views.get(k) is not None]
    if not present:
        return f"{title}\n\n{intro}\n\n" + "\n\n".join(_missing(k, archive) for k in _TOP_RUNG)
    parts = [title, intro]
    parts += [_missing(k, archive) for k in _TOP_RUNG if views.get(k) is None]
    runs = [r for k in present for r in views[k].runs if r.fidelity != "reduced"]
    for shape in _SHAPES:
        mine = [r for r in runs if r.scene_id.startswith(f"paper_{shape}")]
        if not mine:
            continue
        mine.sort(
            key=lambda r: (
                _FIDELITY_ORDER.get(r.fidelity, 9),
                _TOP_ORDER.get(r.membrane, 9),
                _TOP_ORDER.get(r.walls, 9),
            )
        )
        dps = sorted({float(d) for r in mine for d in r.dp})
        body = []
        for r in mine:
            cells = []
            for dp in dps:
                at = np.flatnonzero(r.dp == dp)
                k = int(at[0]) if at.size else None
                if k is None:
                    cells.append("–")
                elif not r.converged[k]:
                    cells.append("failed")
                else:
                    mean = r.unsteady is not None and bool(r.unsteady[k])
                    cells.append(flow(r.Q[k]) + (" mean" if mean else ""))
            body.append([f"{r.fidelity}/{r.membrane}/{r.walls} L{r.level}"] + cells)
        parts.append(f"**{shape}**\n\n" + table(["rung"] + [f"{kpa(d)} kPa" for d in dps], body))
    notes = _notes([views[k] for k in present])
    if notes:
        parts.append("Points that failed, or converged with a note:\n\n" + notes)
    return "\n\n".join(parts)


#: the archived calibrations (`make calibrations`): one comparison file per rung
CALIBRATIONS = "calibration_*.h5"


def read_calibrations(archive: Path) -> list:
    """The `fsi_knot.analysis.constants.Fitted` of every archived calibration file, by name;
    `InputError` for a file that is not a comparison file holding a calibration."""
    out = []
    for path in sorted(archive.glob(CALIBRATIONS)):
        try:
            out.append((path.name, read_fitted(read_comparison(path)["attrs"])))
        except ValueError as exc:
            raise InputError(f"{path}: {exc}") from None
    return out


def _scaled(constant: str, v: float) -> str:
    """A fitted constant (SI) in its unit for people (`fsi_knot.analysis.compare.CONSTANTS`)."""
    return num(convert(v, CONSTANTS[constant][1]) if math.isfinite(v) else v, 4)


def calibration_tables(fitted) -> str:
    """The fitted constants (``[(file name, Fitted), ...]``) and, below, which correction moves
    them (`fsi_knot.analysis.constants.effects`), as markdown; `make calibrations` prints the same
    (``scripts/calibrations.py``)."""
    rows = []
    for name, f in fitted:
        rows.append(
            [
                f.name,
                f"`{name}`",
                f.constant,
                CONSTANTS[f.constant][1],
                _scaled(f.constant, f.value) if f.converged else f"failed: {f.message}",
                _scaled(f.constant, f.sigma),
                _scaled(f.constant, f.sigma_numerical),
                _scaled(f.constant, f.stated),
                f"{num(f.stated_prediction)} (measured {num(f.measured)}, {f.target})",
            ]
        )
    head = ["rung", "file", "constant", "unit", "fitted", "± printed precision", "± numerical", "stated"]
    text = "**Fitted**\n\n" + table(head + ["target at the stated value"], rows)
    eff = effects([f for _, f in fitted])
    if eff:
        erows = [
            [
                e["correction"],
                e["from"],
                e["to"],
                num(e["ratio"]),
                percent(e["prediction_change"]),
                "yes" if e["significant"] else "no",
            ]
            for e in eff
        ]
        text += "\n\n**Which correction moves it** (fitted with it over fitted without it)\n\n" + table(
            ["correction", "from", "to", "fitted ratio", "stated prediction change", "beyond the printed precision"],
            erows,
        )
    return text


def _calibrations_section(archive: Path) -> str:
    head = (
        "## The constant fitted on each rung {#calibrations}\n\n"
        "E fitted to one printed measurement on rungs one correction apart "
        "(`make calibrations`: `fsi-knot compare-experiments --calibrate-only`, "
        "[Which physics moves the constant](../experiments.md#which-physics-moves-the-constant)). "
        "Each constant and its uncertainties in its unit; the target "
        "predicted with the stated constant, in the target's printed unit."
    )
    fitted = read_calibrations(archive)
    if not fitted:
        return head + (
            f"\n\n*Not generated: no `{archive.name}/{CALIBRATIONS}` is there (`make calibrations` makes them, "
            "archive/README.md says how a file is archived).*"
        )
    return head + "\n\n" + calibration_tables(fitted)


#: the comparison files of `make experiments` the page reads, top rung first (archive/README.md)
EXPERIMENTS = (
    ("experiments.h5", "the top rung `auto` picks (`fsi-knot compare-experiments`)"),
    ("experiments_lub.h5", "lubrication/FvK/rigid (`--fidelity lubrication --membrane fvk --walls rigid`)"),
)


def _experiments_section(archive: Path) -> str:
    head = (
        "## The paper's measurements {#experiments}\n\n"
        "Every value the paper quotes, beside the predictions of the archived comparison files of "
        "`make experiments` ([Experiments](../experiments.md)): with the paper's stated constants (each "
        "file's line below gives its stated and fitted E) and with E fitted to one printed measurement, "
        "the rectifier's Q₋ (the *target*), "
        "each cell with its estimated numerical error; a value the paper does not print is labelled "
        "*inferred* and counts in no column."
    )
    present = [(name, what) for name, what in EXPERIMENTS if (archive / name).is_file()]
    missing = [
        f"*{what}: not generated: `{archive.name}/{name}` is not there (`make experiments` makes it, "
        "archive/README.md says how a file is archived).*"
        for name, what in EXPERIMENTS
        if not (archive / name).is_file()
    ]
    parts = [head, *missing]
    if present:
        from .comparison import joined, markdown

        table, files = joined([archive / name for name, _ in present])
        parts.append(markdown(table, files, [f"`{name}`" for name, _ in present]))
    return "\n\n".join(parts)


def measured_page(archive: str | Path) -> str:
    """The page's markdown from the study files in the folder ``archive`` (`STUDIES`)."""
    archive = Path(archive)
    views = read_archive(archive)
    sections = [
        HEADER,
        _files_section(archive, views),
        _tradeoff_section(archive, views),
        _paired_section("walls", archive, views),
        _paired_section("membrane_law", archive, views),
        _laws_section(archive, views),
        _probe_section(archive, views),
        _factors_section(archive, views),
        _top_rung_section(archive, views),
        _calibrations_section(archive),
        _experiments_section(archive),
    ]
    return "\n\n".join(sections).rstrip() + "\n"


def write_measured_page(archive: str | Path, out: str | Path) -> Path:
    """Write `measured_page` of ``archive`` to ``out`` (its folder made if needed); returns ``out``.
    Everything is read before the file is written."""
    text = measured_page(archive)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    return out
