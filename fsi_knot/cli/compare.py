"""``fsi-knot compare-experiments``: the paper's quoted values from first principles on one rung:
predicted with the stated constants, then with one constant fitted to one printed measurement,
beside the paper's reduced model."""

from __future__ import annotations

import dataclasses
import logging
import math

from ..core import units as U
from ..core.errors import InputError, SolverError
from ..core.params import LEVEL_META, MEMBRANE_MODELS, WALL_MODELS, Numerics, check_value, field_meta
from ..core.scene import load_scene
from ..results.writer import check_output_path
from .common import add_command, add_scene_argument, emit_json, progress_bar, quantity_type, scene_argument, table

log = logging.getLogger(__name__)

FLUIDS = ("auto", "lubrication", "stokes", "navier-stokes")
#: --constant: the names of `fsi_knot.analysis.compare.CONSTANTS` (a test keeps them the same; the
#: parser does not import the analysis)
CONSTANT_CHOICES = ("E", "tau", "prestress")
#: --unsteady-budget: the range of `Numerics.unsteady_budget`
BUDGET_META = field_meta(Numerics, "unsteady_budget")


def register(sub) -> None:
    p = add_command(
        sub,
        "compare-experiments",
        help="predict every quoted value from first principles, then with one constant fitted to a printed value",
        description="Predict every value the paper quotes with the scene's stated constants (E, tau, no pre-stress) "
        "on one rung (--fidelity, --membrane, --walls, --level; auto: the automatic choice), each knot solved directly "
        "along a pressure sweep with the estimated numerical error of every point; then fit ONE constant "
        "(--constant) to ONE printed measurement (--target; values inferred through a model are refused) and "
        "predict everything again with it; beside the paper's reduced model. Every point is stored as soon as "
        "it is solved (--resume continues a killed run). Progress on stderr (the points; -v logs each).",
        examples=[
            "fsi-knot compare-experiments --fidelity lubrication --membrane fvk --walls rigid -o exp_lub.h5",
            "fsi-knot compare-experiments --fidelity navier-stokes --membrane neo-hookean --walls compliant "
            "-o results/experiments_top.h5 --resume",
            "fsi-knot compare-experiments --fidelity stokes --membrane fvk --walls rigid --calibrate-only -o cal.h5",
        ],
    )
    add_scene_argument(p, required=False, alias=True, default="paper_conforming")
    p.add_argument("--rectifier", default="paper_rectifier", help="the [AB] unit (default: paper_rectifier)")
    p.add_argument("--fidelity", choices=FLUIDS, default="auto", help="fluid rung (default auto)")
    p.add_argument("--membrane", choices=("auto", *MEMBRANE_MODELS), default="auto", help="membrane law (default auto)")
    p.add_argument("--walls", choices=("auto", *WALL_MODELS), default="auto", help="walls (default auto)")
    p.add_argument("--level", type=int, default=None, help="mesh level (default: auto's, else 0)")
    p.add_argument(
        "--target",
        default="rectifier_limit_minus",
        metavar="ID",
        help="the printed measurement the constant is fitted to (an id of experiments.toml; default "
        "rectifier_limit_minus, Q- = -6.8 ml/min)",
    )
    p.add_argument(
        "--constant",
        choices=CONSTANT_CHOICES,
        default="E",
        help="the constant fitted (default E): the membrane's E, its thickness tau, or a uniform in-plane "
        "pre-tension prestress (N/m; stated 0, the fit starts at the N0 comparable to the stretching's tension "
        "at the target's pressure and stays > 0)",
    )
    p.add_argument(
        "--knots",
        nargs="+",
        default=None,
        metavar="KNOT",
        help="numbered knots solved (default [12] [1234] [1342] [135642])",
    )
    p.add_argument(
        "--unsteady-budget",
        type=quantity_type("--unsteady-budget", U.TIME, BUDGET_META),
        default=None,
        metavar="TIME",
        help="wall time an unsteady point's integration may take (e.g. 20min; 0: no limit, default: the scenes' "
        "numerics.unsteady_budget): past it the point is stored as not converged with its time mean so far",
    )
    p.add_argument("--calibrate-only", action="store_true", help="only the target's knot: the calibration")
    p.add_argument("-o", "--output", default="results/experiments.h5", help="comparison file (HDF5)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("--resume", action="store_true", help="continue the run stored in the output file")
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="with --resume: solve the stored run's failed points again (kept as failed otherwise)",
    )
    p.add_argument("--json", action="store_true", help="one JSON object on stdout (SI units)")
    p.set_defaults(func=cmd_compare)


def cmd_compare(args) -> int:
    from ..analysis.compare import DEFAULT_KNOTS, shipped_experiments, target_entry
    from ..core.knots import Knot

    if args.force and args.resume:
        raise InputError("--force and --resume: give one (--resume continues the stored run, --force starts again)")
    if args.retry_failed and not args.resume:
        raise InputError("--retry-failed: only with --resume (it solves a stored run's failed points again)")
    out = check_output_path(args.output, exists_ok=args.force or args.resume, what="comparison file")
    if args.level is not None:
        check_value("--level", args.level, LEVEL_META)
    ex = shipped_experiments()  # the paper's values: the shipped data file reads (before any work)
    target_entry(ex, args.target)  # a printed measurement, not an inferred value
    knots = tuple(str(Knot.parse(k)) for k in (args.knots or DEFAULT_KNOTS))
    if any(Knot.parse(k).letters for k in knots):
        raise InputError("--knots: numbered knots only (the rectifier [AB] is always solved)")
    scenes = [load_scene(s) for s in (scene_argument(args) or "paper_conforming", args.rectifier)]
    if args.unsteady_budget is not None:
        scenes = [
            s.replace(numerics=dataclasses.replace(s.numerics, unsteady_budget=args.unsteady_budget)) for s in scenes
        ]
    if not Knot.parse(scenes[1].knot).letters:
        raise InputError(f"--rectifier {scenes[1].name}: its knot {scenes[1].knot} is not a letter knot ([AB])")
    points, transient = [], None
    if args.resume and out.exists():
        points, transient = _resume(out, args)

    from ..analysis.compare import choose_rung, compare_experiments, summary_lines

    rung, info = choose_rung(scenes[1], args.fidelity, args.membrane, args.walls, args.level)
    log.info(
        "compare-experiments on %s (%s)", rung.name, "auto" if "auto" in info.get("requested", {}).values() else "given"
    )
    bar = progress_bar(args, None, f"points on {rung.name}")
    # the unsteady point in flight rides along with every write until it is a point
    state = {"comparison": None, "force": args.force or args.resume, "transient": transient}

    def store() -> None:  # the whole file again: every point solved so far is kept
        if state["comparison"] is not None:
            _write(out, state["comparison"], args, force=state["force"], transient=state["transient"])
            state["force"] = True

    def on_point(p) -> None:
        state["transient"] = None
        store()

    def on_transient(t) -> None:
        state["transient"] = t
        store()

    def on_stage(c) -> None:
        state["comparison"] = c
        store()

    try:
        c = compare_experiments(
            scenes[0],
            scenes[1],
            rung,
            info,
            target=args.target,
            constant=args.constant,
            knots=knots,
            points=points,
            on_point=on_point,
            on_stage=on_stage,
            progress=bar.update if bar is not None else None,
            calibrate_only=args.calibrate_only,
            transient=transient,
            on_transient=on_transient,
        )
    except SolverError as exc:
        raise SolverError(
            f"{exc}; the points solved so far are in {out} (--resume keeps a failed point as failed, "
            "--resume --retry-failed solves it again; --force solves everything again)"
        ) from exc
    finally:
        if bar is not None:
            bar.close()
    _write(out, c, args, force=True)
    if args.json:
        emit_json(
            {**c.attrs(), "tables": {n: [r.as_dict() for r in rows] for n, rows in c.rows.items()}, "output": str(out)}
        )
        return 0
    for line in summary_lines(c):
        print(line)
    print(side_by_side(c))
    print(f"written to {out} ({len(c.points)} points)")
    return 0


def _resume(out, args) -> tuple[list, dict | None]:
    """The stored run's points (its failed ones left out with ``--retry-failed``) and its unsteady
    point in flight (or None)."""
    from ..results.comparison import read_comparison

    d = read_comparison(out)
    a = d["attrs"]
    for key, mine in (("target", args.target), ("constant", args.constant)):
        stored = a.get(key)
        if stored not in (None, "", mine):
            raise InputError(f"--resume: {out} holds a run with {key} = {stored!r}, not {mine!r}")
    points = d["points"]
    if args.retry_failed:
        failed = [p for p in points if not p.get("converged")]
        log.info("--retry-failed: %d failed point(s) of %s solved again", len(failed), out)
        points = [p for p in points if p.get("converged")]
    return points, d.get("transient")


def _write(out, c, args, force: bool, transient=None) -> None:
    from ..analysis.compare import column_names, rows_table
    from ..results.comparison import write_comparison

    names = column_names(c.rung, c.constant, c.calibration)
    tables = {k: rows_table(rows) for k, rows in c.rows.items() if rows}
    tattrs = {}
    for k in tables:
        tattrs[k] = {
            "title": names.get(k, k),
            "rung": "reduced" if k == "reduced" else c.rung.name,
            "constant": c.constant,
        }
        if k == "fitted" and c.calibration is not None:
            tattrs[k]["value"] = c.calibration.value
        elif k == "stated":
            tattrs[k]["value"] = c.stated
    done = "fitted" in c.rows or (c.calibration is not None and not c.calibration.converged)
    attrs = {**c.attrs(), "target": args.target, "status": "done" if done else "partial"}
    write_comparison(out, attrs, tables, points=c.points, table_attrs=tattrs, force=force, transient=transient)


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.3g}"
    text = str(v)
    return text if len(text) <= 28 else text[:25] + "..."


def side_by_side(c) -> str:
    """One line per quoted quantity: measured (``(inferred)`` where not printed), then each column's
    prediction with its estimated numerical error."""
    from ..analysis.compare import column_names

    names = column_names(c.rung, c.constant, c.calibration)
    order = [k for k in ("stated", "fitted", "reduced") if c.rows.get(k)]
    key = lambda r: (r.quantity, r.knots, r.fit, r.entries)
    keyed = {k: {key(r): r for r in c.rows[k]} for k in order}
    base = c.rows["reduced"]
    lines = []
    for r in base:
        cells = []
        for k in order:
            x = keyed[k].get(key(r))
            if x is None:
                cells.append("-")
            else:
                e = f" ± {x.error:.2g}" if isinstance(x.error, float) and math.isfinite(x.error) and x.error > 0 else ""
                cells.append(_cell(x.predicted) + e + (" (target)" if x.role == "calibration target" else ""))
        meas = (
            _cell(r.measured)
            + (" (inferred)" if r.inferred else "")
            + (" (rig input)" if r.role == "rig input" else "")
        )
        lines.append([r.quantity, " ".join(r.knots)[:24], r.fit, r.unit, meas, *cells])
    return table(["quantity", "knots", "slope", "unit", "measured", *(names[k] for k in order)], lines)


# kept for callers that format the units of a constant
def constant_text(name: str, value: float) -> str:
    from ..analysis.compare import CONSTANTS

    unit = CONSTANTS[name][1]
    return f"{U.convert(value, unit):.4g} {unit}"
