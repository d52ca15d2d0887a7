"""``fsi-knot solve``: one (or a few) coupled points of a single junction or of a knot of N units."""

from __future__ import annotations

import dataclasses
import logging
import sys

from ..core import units as U
from ..core.errors import InputError
from ..core.knots import MAX_SOLVED_UNITS, Knot
from ..core.params import (
    COUPLED_FIDELITIES,
    COUPLING_METHODS,
    KNOT_SOLVE_FIDELITIES,
    MEMBRANE_MODELS,
    STOKES_SOLVERS,
    WALL_MODELS,
    Numerics,
    field_meta,
)
from ..core.scene import load_scene
from ..results.writer import check_output_dir
from .common import add_command, add_scene_argument, emit_json, num, pressure_type, progress_bar, quantity_type, table

log = logging.getLogger(__name__)
#: the range of ``--eps-gap``: the field's (`params.Numerics.eps_gap`)
EPS_GAP_META = field_meta(Numerics, "eps_gap")
KEYS = ("dp", "Q", "dp_m_mean", "zeta_max", "R_upper", "R_lower", "coupling_iterations", "converged", "wall_time")


def register(sub) -> None:
    p = add_command(
        sub,
        "solve",
        help="coupled fluid-membrane solution of a junction or a knot",
        description="Solve the scene's knot (a single junction [12], or N units such as [1342]) from first "
        "principles at applied pressure(s) dp; the options override the scene's choices (fluid rung, "
        "membrane law, walls, mesh level, coupling). Progress on stderr (per point; with -v per coupling "
        "iteration).",
        examples=[
            "fsi-knot solve paper_conforming --dp 10kPa 40kPa --fidelity lubrication",
            'fsi-knot solve my_device.toml --dp 20kPa --knot "[1342]" --membrane neo-hookean --walls compliant',
        ],
    )
    add_scene_argument(p, required=True, alias=False)
    p.add_argument(
        "--dp",
        nargs="+",
        type=pressure_type("--dp"),
        required=True,
        metavar="PA",
        help="applied pressure(s) (Pa, or with units: 10kPa; |dp| <= 1e8 Pa); several run as a continuation sweep",
    )
    p.add_argument(
        "--knot",
        help=f'override the scene\'s knot, e.g. "[1342]" (several units: lubrication, stokes or navier-stokes, '
        f"at most {MAX_SOLVED_UNITS} units)",
    )
    p.add_argument("--fidelity", choices=(*COUPLED_FIDELITIES, "auto"), help="fluid rung: overrides numerics.fidelity")
    p.add_argument("--membrane", choices=MEMBRANE_MODELS, help="membrane law: overrides [membrane] model")
    p.add_argument("--walls", choices=WALL_MODELS, help="wall model: overrides [walls] model")
    p.add_argument("--level", type=int, help="override numerics.level (0..6)")
    p.add_argument("--coupling", choices=COUPLING_METHODS, help="override numerics.coupling")
    p.add_argument("--solver", choices=STOKES_SOLVERS, help="override numerics.stokes_solver")
    p.add_argument(
        "--eps-gap",
        type=quantity_type("--eps-gap", U.DIMENSIONLESS, EPS_GAP_META),
        metavar="E",
        help="override numerics.eps_gap, in (0, 1) (or a percentage: 2%%)",
    )
    p.add_argument(
        "--write-fields", metavar="DIR", help="write deflection, pressure, velocity (XDMF) of every point, time = dp"
    )
    p.add_argument("--json", action="store_true", help="one JSON object on stdout (SI units)")
    p.set_defaults(func=cmd_solve)


def scene_with_overrides(args):
    scene = load_scene(args.scene)
    changes = {
        k: v
        for k, v in (
            ("fidelity", args.fidelity),
            ("level", args.level),
            ("coupling", args.coupling),
            ("stokes_solver", getattr(args, "solver", None)),
            ("eps_gap", getattr(args, "eps_gap", None)),
        )
        if v is not None
    }
    if changes:
        scene = scene.replace(numerics=dataclasses.replace(scene.numerics, **changes))
    dev = scene.device
    if getattr(args, "membrane", None) is not None:
        dev = dataclasses.replace(dev, membrane=dataclasses.replace(dev.membrane, model=args.membrane))
    if getattr(args, "walls", None) is not None:
        dev = dataclasses.replace(dev, walls=dataclasses.replace(dev.walls, model=args.walls))
    scene = scene.replace(device=dev)
    if getattr(args, "knot", None) is not None:
        scene = scene.replace(knot=str(Knot.parse(args.knot)))
    knot = Knot.parse(scene.knot).check_solved_units(f"knot {scene.knot}")
    if knot.n_units > 1:
        if scene.numerics.fidelity not in KNOT_SOLVE_FIDELITIES:
            raise InputError(
                f"numerics.fidelity = {scene.numerics.fidelity!r}: a knot of {knot.n_units} units is solved "
                f"with one of {', '.join(map(repr, KNOT_SOLVE_FIDELITIES))}"
            )
        knot.check_one_device()
        if getattr(args, "write_fields", None):
            raise InputError("--write-fields: writes one junction's fields; not available for a knot of several units")
    if scene.numerics.fidelity not in (*COUPLED_FIDELITIES, "auto"):
        raise InputError(
            f"numerics.fidelity = {scene.numerics.fidelity!r}: `solve` needs 'lubrication', 'stokes' "
            "or 'auto' (use `fsi-knot reduced` for the reduced model)"
        )
    return scene


def failure_line(points) -> str:
    """The last line on stderr when points did not converge: how many, why each, where the history is."""
    failed = [p for p in points if not p.converged]
    why = "; ".join(f"dp = {p.dp:g} Pa: {' '.join((p.message or 'no reason recorded').split())}" for p in failed)
    return (
        f"fsi-knot solve: error: {len(failed)} of {len(points)} point(s) did not converge ({why}); "
        "the coupling iteration history of each point is in the --json output (`history`)"
    )


def cmd_solve(args) -> int:
    scene = scene_with_overrides(args)  # all input checked before the FEniCSx stack is imported
    if args.write_fields:
        check_output_dir(args.write_fields, "--write-fields directory")

    from ..analysis.fidelity import resolve_auto
    from ..analysis.validity import validity_warnings
    from ..coupled.knot import coupled_solver
    from ..fem.compat import MPI
    from ..reduced.network import KnotNetwork
    from ..study.runner import check_walls_open

    check_walls_open(scene, dp=args.dp)  # walls that close a channel, pressures beyond their table: refused

    scene, choice = resolve_auto(scene)
    if choice is not None:
        check_walls_open(scene, dp=args.dp)  # the walls auto chose
    if choice is not None and choice.fidelity == "reduced":  # the reduced model meets the tolerance: solve at L0
        scene = scene.replace(numerics=scene.numerics.replace(fidelity="lubrication", level=0))
        log.warning(
            "auto fidelity chose the reduced model; `solve` runs the cheapest FEM rung (lubrication L0) "
            "and reports the reduced Q beside it"
        )
    comm = MPI.COMM_WORLD
    root = comm.rank == 0
    junction = coupled_solver(scene, comm)
    reduced = KnotNetwork(scene.knot, scene.device, scene.fluid, scene.reduced)
    points = []
    from ..coupled.output import FieldWriter

    fields = FieldWriter(junction, args.write_fields) if args.write_fields else None  # every point, time = dp
    bar = progress_bar(args, len(args.dp), f"solve {scene.name} {scene.knot}", root=root)
    verbose = getattr(args, "verbose", 0) > 0

    def follow(h, dp):
        log.info("  iteration %d: residual %.3e, dQ/Q %.3e", h.iteration, h.residual, h.q_change)
        if bar is not None and verbose:
            bar.set_postfix_str(f"dp={dp / 1e3:.4g} kPa: iteration {h.iteration}, residual {h.residual:.1e}")

    try:
        for dp in args.dp:
            log.info("solving dp = %g Pa", dp)
            if bar is not None:
                bar.set_postfix_str(f"dp={dp / 1e3:.4g} kPa")
            r = junction.solve(dp, callback=lambda h, dp=dp: follow(h, dp))
            points.append(r)
            if fields is not None:
                fields.write(r)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"dp={dp / 1e3:.4g} kPa {'ok' if r.converged else 'FAILED'}")
    finally:
        if bar is not None:
            bar.close()
        if fields is not None:
            fields.close()
    warnings = []
    for p in points:
        for w in validity_warnings(scene, p):
            if w.split(" at dp")[0] not in {x.split(" at dp")[0] for x in warnings}:
                warnings.append(w)
                if root:
                    log.warning("%s", w)
    if not root:
        return 0 if all(p.converged for p in points) else 1
    info = {
        "scene": scene.name,
        "knot": scene.knot,
        "fidelity": scene.numerics.fidelity,
        "membrane": scene.device.membrane.model,
        "walls": scene.device.walls.model,
        "level": scene.numerics.level,
        "coupling": scene.numerics.coupling,
        "fluid_dofs": junction.fluid.num_dofs,
        "membrane_dofs": junction.membrane.num_dofs,
        "setup_time": junction.setup_time,
        "warnings": warnings,
        "auto_choice": choice.as_dict() if choice else None,
    }
    if args.json:
        body = [p.as_dict() for p in points]
        for b, p in zip(body, points):
            b["Q_reduced"] = float(reduced.Q(p.dp))
        obj = (
            {**info, **body[-1]}
            if len(body) == 1
            else {**info, "points": body, **{k: [b[k] for b in body] for k in KEYS}}
        )
        emit_json(obj)
    else:
        print(
            f"scene {scene.name} {scene.knot}: {scene.numerics.fidelity} level {scene.numerics.level}, "
            f"{scene.device.membrane.model} membrane, {scene.device.walls.model} walls, "
            f"{junction.fluid.num_dofs} fluid + {junction.membrane.num_dofs} membrane dofs, "
            f"coupling {scene.numerics.coupling} (tol {scene.numerics.tol:g})"
        )
        if choice is not None:
            print(f"auto fidelity ({choice.source}): {choice.reason}")
        rows = [
            [
                num(U.convert(p.dp, "kPa")),
                num(U.convert(p.Q, "ml/min")),
                num(U.convert(float(reduced.Q(p.dp)), "ml/min")),
                num(U.convert(p.dp_m_mean, "kPa")),
                num(U.convert(p.zeta_max, "um")),
                f"{p.min_gap_ratio:.3f}",
                f"{p.R_upper:.4g}",
                f"{p.R_lower:.4g}",
                p.coupling_iterations,
                "yes" if p.converged else "NO",
                f"{p.wall_time:.1f}",
            ]
            for p in points
        ]
        print(
            table(
                [
                    "dp [kPa]",
                    "Q [ml/min]",
                    "Q reduced",
                    "dp_m [kPa]",
                    "zeta_max [um]",
                    "gap/h",
                    "R_upper",
                    "R_lower",
                    "iters",
                    "conv",
                    "time [s]",
                ],
                rows,
            )
        )
        if points[-1].units:
            print(f"units at dp = {num(U.convert(points[-1].dp, 'kPa'))} kPa:")
            print(
                table(
                    ["unit", "p_upper in [kPa]", "p_lower in [kPa]", "dp_m [kPa]", "zeta_max [um]", "gap/h"],
                    [
                        [
                            u["unit"],
                            num(U.convert(u["upper_in"], "kPa")),
                            num(U.convert(u["lower_in"], "kPa")),
                            num(U.convert(u["dp_m_mean"], "kPa")),
                            num(U.convert(u["zeta_max"], "um")),
                            f"{u['min_gap_ratio']:.3f}",
                        ]
                        for u in points[-1].units
                    ],
                )
            )
        for p in points:
            if not p.converged or p.substeps:
                print(f"dp = {p.dp:g} Pa: {p.message}")
        if args.write_fields:
            print(f"fields written to {args.write_fields}/")
    if not all(p.converged for p in points):
        sys.stdout.flush()
        print(failure_line(points), file=sys.stderr)
        return 1
    return 0
