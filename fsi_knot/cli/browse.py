"""``fsi-knot browse``: list, tabulate and plot stored results (library side: `fsi_knot.results.reader`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core import units as U
from ..core.errors import InputError
from ..core.params import SIDES
from ..core.scene import parameter_dim
from ..results import reader as B
from ..results import runs as R
from ..results.schema import part_files, validity_names
from .common import add_command, check_plot_path, emit_json, num, table

ML_MIN = "ml/min"


def register(sub) -> None:
    p = add_command(
        sub,
        "browse",
        help="list / tabulate / plot stored results",
        description="Without PATH: every run of the file, one line each, grouped by scene. "
        "PATH = a run group: its points; a group or prefix: the runs under it.",
        examples=[
            "fsi-knot browse results/default.h5",
            "fsi-knot browse results/default.h5 paper_conforming/k12 --plot q_dp.png",
            "fsi-knot browse results/default.h5 runs/paper_conforming/k12/stokes_L0 --point -1 --plot maps.png",
        ],
    )
    p.add_argument("file", metavar="F.h5", help="results file written by `fsi-knot study`")
    p.add_argument(
        "path",
        nargs="?",
        metavar="PATH",
        help="run group, scene/knot group or path prefix, e.g. runs/paper_conforming/k12 "
        "(the leading runs/ may be left out)",
    )
    p.add_argument(
        "--filter",
        metavar="TEXT",
        help="keep runs whose path contains TEXT (or glob, e.g. '*stokes_L1'; or a status: running)",
    )
    p.add_argument(
        "--plot",
        metavar="OUT.png",
        help="Q-dp of all fidelities/levels of a scene/knot group (a run: its group); "
        "with --point: deflection and transmural-pressure maps of a FEM run",
    )
    p.add_argument(
        "--point",
        nargs="?",
        type=int,
        const=-1,
        metavar="K",
        help="point K of a FEM run (negative counts from the end; default: last)",
    )
    p.add_argument("--json", action="store_true", help="one JSON object on stdout (SI units)")
    p.set_defaults(func=cmd_browse)


# ---- presentation (user units) ----------------------------------------------------------------------
#: columns of `run_table`: (name, source dataset, display unit, header)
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


def format_grid_value(key: str, value) -> str:
    """A grid value (SI) for people: ``format_grid_value('membrane.E', 6e5) == '600 kPa'``."""
    try:
        dim = parameter_dim(key)
    except InputError:
        dim = None
    return U.fmt_auto(value, dim)


def run_table(g) -> dict[str, np.ndarray]:
    """The run's points in user units.

    Returns
    -------
    dict
        ``dp`` [kPa], ``Q`` [ml/min], ``Q_reduced`` [ml/min] (reduced model at the same dp),
        ``dp_m`` [kPa] (mean transmural pressure), ``zeta_max`` [µm] (signed), ``gap_ratio`` [1]
        (min residual gap / channel depth), ``iterations`` [1], ``converged`` (bool); NaN where not
        applicable.
    """
    n = R.n_done_of(g)
    dp = R.dataset(g, "dp", n)
    out: dict[str, np.ndarray] = {}
    for name, src, unit, _ in TABLE_COLUMNS:
        if name == "Q_reduced":
            a = R.reduced_at(g, dp)
        elif name == "converged":
            out[name] = R.converged_of(g, n)
            continue
        else:
            a = R.dataset(g, src, n)
        out[name] = U.convert(a, unit) if unit else a
    return out


def scene_summary(scene: dict) -> list[str]:
    """A few human lines of the scene's key parameters (user units)."""
    if not scene:
        return []
    lines = []
    ch = scene.get("channel", {})
    sides = []
    for side in SIDES:
        c = {**{k: v for k, v in ch.items() if not isinstance(v, dict)}, **(ch.get(side) or {})}
        if c:
            sides.append(
                f"{side} {c.get('shape', '?')} w={_q(c.get('width'), 'µm')} h0={_q(c.get('height'), 'µm')}"
                f" L={_q(c.get('length'), 'mm')}"
            )
    if sides:
        lines.append("; ".join(sides))
    m = scene.get("membrane", {})
    t = scene.get("tube", {})
    fl = scene.get("fluid", {})
    lines.append(
        f"membrane tau={_q(m.get('thickness'), 'µm')} E={_q(m.get('E'), 'MPa')} nu={m.get('nu', '?')} "
        f"edges={m.get('edges', '?')}; tube a={_q(t.get('radius'), 'mm')} Lc={_q(t.get('length'), 'mm')}; "
        f"viscosity {_q(fl.get('viscosity'), 'mPa s')}"
    )
    nu = scene.get("numerics", {})
    if nu:
        keys = ("coupling", "tol", "Q_tol", "max_iterations", "eps_gap", "mesh")
        lines.append("numerics " + " ".join(f"{k}={nu[k]}" for k in keys if k in nu))
    return lines


def _q(v, unit: str) -> str:
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return "?"
    return f"{U.convert(float(v), unit):.4g} {unit}"


# ---- helpers --------------------------------------------------------------------------------------
def _kpa(x):
    return num(U.convert(x, "kPa"))


def _mlmin(x):
    return num(U.convert(x, ML_MIN))


def _grid_text(rec, keys) -> list[str]:
    return [format_grid_value(k, rec.grid[k]) if k in rec.grid else "-" for k in keys]


def _listing(recs, title: str) -> str:
    """One line per run, grouped by scene (base scene name); status counts at the end."""
    out = [title]
    scenes: dict[str, list] = {}
    for r in recs:
        scenes.setdefault(r.scene_name or r.scene_id, []).append(r)
    for name, rs in scenes.items():
        keys = sorted({k for r in rs for k in r.grid})
        width = max(len(r.path) for r in rs)  # paths left-aligned (table() right-aligns)
        heads = (
            ["path".ljust(width)]
            + keys
            + [
                "membrane",
                "walls",
                "status",
                "points",
                "failed",
                "outside",
                "dp_max [kPa]",
                "Q [ml/min]",
                "Q/Q_red",
                "wall [s]",
            ]
        )
        rows = []
        for r in rs:
            ratio = r.Q_at_dp_max / r.Q_reduced_at_dp_max if r.Q_reduced_at_dp_max else math.nan
            rows.append(
                [r.path.ljust(width)]
                + _grid_text(r, keys)
                + [
                    r.membrane or "?",
                    r.walls or "?",
                    r.status or "?",
                    f"{r.n_done}/{r.n_points}",
                    str(r.n_failed) if r.n_failed else "-",
                    str(r.n_outside) if r.n_outside else "-",
                    _kpa(r.dp_max),
                    _mlmin(r.Q_at_dp_max),
                    "-" if r.fidelity == "reduced" or not math.isfinite(ratio) else f"{ratio:.3f}",
                    num(r.wall_time, ".3g"),
                ]
            )
        out.append("")
        out.append(table(heads, rows, title=f"scene {name}: {len(rs)} run(s)"))
    counts = B.status_counts(recs)
    st = ", ".join(f"{v} {k}" for k, v in counts.items() if k not in ("failed_points", "runs_with_failures"))
    out.append("")
    outside = [r.n_outside for r in recs if r.n_outside]
    out.append(
        f"{len(recs)} run(s): {st or 'none'}; {counts['failed_points']} failed point(s) "
        f"in {counts['runs_with_failures']} run(s)"
        + (f"; {sum(outside)} point(s) outside the models' assumptions in {len(outside)} run(s)" if outside else "")
    )
    return "\n".join(out)


def _run_text(g, rec) -> str:
    lines = [
        f"run {rec.path}",
        f"  scene {rec.scene_name} (id {rec.scene_id}), knot {rec.knot}, fidelity {rec.fidelity}"
        + (f", level {rec.level}" if rec.level >= 0 else "")
        + f", membrane {rec.membrane or '?'}, walls {rec.walls or '?'}"
        + f"; status {rec.status or '?'}, {rec.n_done}/{rec.n_points} point(s), {rec.n_failed} failed",
    ]
    if rec.in_flight:
        fl = rec.in_flight
        lines.append(
            f"  in flight: point {fl['point']} (dp {fl['dp'] / 1e3:g} kPa), unsteady, {1e3 * fl['t']:.3g} ms "
            f"integrated in {fl['steps']} steps at its last checkpoint (--resume continues it)"
        )
    if rec.grid:
        lines.append("  grid: " + ", ".join(f"{k} = {format_grid_value(k, v)}" for k, v in rec.grid.items()))
    lines += [f"  {s}" for s in scene_summary(R.scene_of(g))]
    cost = []
    if rec.fluid_dofs is not None:
        cost.append(f"dofs: fluid {rec.fluid_dofs}, membrane {rec.membrane_dofs}")
    if "setup_time" in g.attrs:
        cost.append(f"setup {float(g.attrs['setup_time']):.3g} s")
    if math.isfinite(rec.wall_time):
        per = f" ({rec.wall_time / rec.n_done:.3g} s/point)" if rec.n_done else ""
        cost.append(f"wall time {rec.wall_time:.3g} s{per}")
    if cost:
        lines.append("  " + "; ".join(cost))
    red = R.run_reduced_curve(g)
    if red:
        extra = []
        if "Q_limit" in red:
            extra.append(f"Q_limit = {_mlmin(red['Q_limit'])} ml/min")
        if "dp_actuation" in red:
            extra.append(f"dp_actuation = {_kpa(red['dp_actuation'])} kPa")
        if extra:
            lines.append("  reduced model: " + ", ".join(extra))
    t = run_table(g)
    validity = R.dataset(g, "validity", rec.n_done) if rec.n_outside is not None else None
    unsteady = np.nan_to_num(R.dataset(g, "unsteady", rec.n_done)) > 0
    rows = []
    for i in range(rec.n_done):
        row = [str(i)]
        for name, _src, _unit, _h in TABLE_COLUMNS:
            v = t[name][i]
            if name == "converged":
                row.append(("mean" if unsteady[i] else "yes") if v else "NO")
            elif name == "iterations":
                row.append(str(int(v)) if math.isfinite(v) else "-")
            elif name == "gap_ratio":
                row.append(num(float(v), ".3f"))
            else:
                row.append(num(float(v)))
        if validity is not None:
            row.append(_flags(validity[i]))
        rows.append(row)
    lines.append("")
    heads = ["#"] + [h for *_x, h in TABLE_COLUMNS] + (["validity"] if validity is not None else [])
    lines.append(table(heads, rows))
    if rec.failed:
        lines.append(f"not converged: point(s) {', '.join(map(str, rec.failed))}")
    if unsteady.any():
        f, rms = R.dataset(g, "frequency", rec.n_done), R.dataset(g, "Q_rms", rec.n_done)
        Q = R.dataset(g, "Q", rec.n_done)
        lines.append(
            "unsteady (Q is the time mean; 'mean' in conv): "
            + ", ".join(
                f"point {i} ({num(float(f[i]), '.0f')} Hz, rms {num(float(rms[i] / Q[i]) * 100, '.2g')} % of Q)"
                for i in np.flatnonzero(unsteady)
            )
        )
    if rec.warnings:
        lines.append(f"warnings stored with the run ({len(rec.warnings)}):")
        lines += [f"  {w}" for w in rec.warnings]
    return "\n".join(lines)


def _flags(mask: float) -> str:
    """The validity flags of a point, e.g. ``'reynolds,slope'``; ``'-'`` inside every assumption."""
    if not math.isfinite(mask) or int(mask) == 0:
        return "-"
    return ",".join(validity_names(int(mask)))


def _plot_curves(f, recs, out, title: str) -> str:
    from ..viz.curves import fidelity_curves

    groups = sorted({r.group_path for r in recs})
    if len(groups) != 1:
        shown = ", ".join(groups[:3]) + (", ..." if len(groups) > 3 else "")
        raise InputError(
            f"--plot needs one scene/knot group; the selection covers {len(groups)}: {shown}"
            if groups
            else "--plot: no runs selected"
        )
    series, reduced = B.group_curves(f, recs)
    fidelity_curves(series, out, reduced=reduced, title=title or groups[0])
    return groups[0]


# ---- command --------------------------------------------------------------------------------------
def cmd_browse(args) -> int:
    if args.plot:
        check_plot_path(args.plot)
    B.check_integrity(args.file)  # once, before anything reads it: a damaged file can make HDF5 loop
    with B.reading(args.file):
        return _browse(args)


def _browse(args) -> int:
    with B.open_results(args.file) as f:
        path = B.resolve_path(f, args.path) if args.path else ""
        obj = f.get(path) if path else f
        run = obj if B.is_run(obj) else None
        if args.point is not None and run is None:
            raise InputError("--point needs PATH to be a run group (e.g. runs/<scene>/<knot>/stokes_L0)")
        if run is not None:
            return _cmd_run(f, run, args)
        recs = B.list_runs(f, path or None, args.filter)
        plot_group = _plot_curves(f, recs, args.plot, "") if args.plot else None
        info = B.file_info(f)
        parts = [str(q) for q in part_files(Path(f.filename))]
        if args.json:
            emit_json(
                {
                    "file": info["file"],
                    "path": path,
                    "filter": args.filter,
                    "study_name": info["study_name"],
                    "format_version": info["format_version"],
                    "created": info["created"],
                    "calibration": info["calibration"],
                    "counts": B.status_counts(recs),
                    "runs": [r.as_dict() for r in recs],
                    "plot": args.plot,
                    "plot_group": plot_group,
                    "parts": parts,
                }
            )
            return 0
        what = f"runs under {path}" if path else "runs"
        title = (
            f"{info['file']}: study {info['study_name'] or '?'} (created {info['created'] or '?'}), "
            f"{len(recs)} {what}" + (f" matching {args.filter!r}" if args.filter else "")
        )
        print(_listing(recs, title))
        if parts:
            print(
                f"note: {len(parts)} MPI part file(s) beside it ("
                + ", ".join(Path(q).name for q in parts[:3])
                + (", ..." if len(parts) > 3 else "")
                + ") hold runs of a study under MPI, running or killed: they appear here when it ends or is resumed"
            )
        if info["calibration"] and not path:
            cal = info["calibration"]
            print(f"calibration: {len(cal)} group(s): " + ", ".join(cal[:6]) + (", ..." if len(cal) > 6 else ""))
        if args.plot:
            print(f"wrote {args.plot} (Q-dp of {plot_group})")
    return 0


def _cmd_run(f, g, args) -> int:
    from ..viz.maps import membrane_maps

    rec = B.run_record(g)
    point = None
    if args.point is not None:
        point = R.point_fields(g, args.point)
    if args.plot:
        if point is not None:
            membrane_maps(
                point["points"],
                point["cells"],
                point["zeta"],
                point["q"],
                args.plot,
                window=point["window"],
                title=f"{rec.path}  point {point['index']}: Δp = {U.convert(point['dp'], 'kPa'):.4g} kPa, "
                f"Q = {U.convert(point['Q'], ML_MIN):.4g} ml/min" + ("" if point["converged"] else "  (NOT converged)"),
            )
        else:
            sibs = B.list_runs(f, rec.group_path, args.filter)
            _plot_curves(f, sibs, args.plot, "")
    if args.json:
        data, units = R.run_datasets(g)
        obj = {
            "file": str(f.filename),
            "path": rec.path,
            "runs": [rec.as_dict()],
            "run": rec.as_dict(),
            "datasets": data,
            "units": units,
            "reduced": R.run_reduced_curve(g),
            "warnings": rec.warnings,
            "scene": R.scene_of(g),
            "history": R.run_history(g),
            "plot": args.plot,
        }
        if point is not None:
            obj["point"] = {k: v for k, v in point.items()}
        emit_json(obj)
        return 0
    print(_run_text(g, rec))
    if point is not None:

        def rng(v, unit):
            v = np.asarray(v, float)[np.isfinite(v)]
            return (
                f"{num(U.convert(float(v.min()), unit))} .. {num(U.convert(float(v.max()), unit))} {unit}"
                if v.size
                else "not stored"
            )

        print(
            f"point {point['index']}: dp = {_kpa(point['dp'])} kPa, Q = {_mlmin(point['Q'])} ml/min"
            f"{'' if point['converged'] else ' (NOT converged)'}, zeta {rng(point['zeta'], 'µm')}, "
            f"q {rng(point['q'], 'kPa')} on {len(point['points'])} nodes"
        )
    if args.plot:
        print(f"wrote {args.plot}")
    return 0
