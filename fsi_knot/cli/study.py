"""``fsi-knot study``: run a batch study into HDF5."""

from __future__ import annotations

import logging
from pathlib import Path

from ..core.errors import InputError
from .common import add_command, emit_json

log = logging.getLogger(__name__)


def register(sub) -> None:
    p = add_command(
        sub,
        "study",
        help="run a batch study (scenes x grid x fidelities x membranes x walls x levels) into HDF5",
        description="Run every run of a study file into one HDF5 file, point by point (a killed study loses "
        "at most the point in flight; --resume continues it, if the study and its runs are the same). "
        "Progress on stderr (points; the point in flight and its coupling iterations).",
        examples=[
            "fsi-knot study studies/default.toml -o results/default.h5",
            "mpirun -n 2 fsi-knot study studies/walls.toml -o results/walls.h5 --resume",
        ],
    )
    p.add_argument("study", metavar="STUDY.toml")
    p.add_argument("-o", "--output", help="HDF5 file (default: results/<study name>.h5)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted study in the same file")
    p.add_argument("--force", action="store_true", help="overwrite an existing results file")
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="with --resume: solve each run's failed points at its end again (kept as failed otherwise)",
    )
    p.add_argument("--json", action="store_true", help="one JSON summary on stdout")
    p.set_defaults(func=cmd_study)


def cmd_study(args) -> int:
    from ..results.reader import check_integrity, list_runs, open_results, run_status
    from ..study.runner import run_study
    from ..study.spec import load_study

    if args.retry_failed and not args.resume:
        raise InputError("--retry-failed: only with --resume (it solves a stored run's failed points again)")
    study = load_study(args.study)  # fails before any work on a bad file
    out = Path(args.output or f"results/{study.name}.h5")
    from ..fem.compat import MPI

    comm = MPI.COMM_WORLD
    err = None
    if comm.rank == 0 and args.resume and not args.force and (out.exists() or out.is_symlink()):
        try:  # the file to continue reads to its end (a damaged one can make HDF5 loop forever)
            check_integrity(out)
        except InputError as exc:
            err = str(exc)
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    summary = run_study(
        study,
        out,
        resume=args.resume,
        force=args.force,
        comm=comm,
        progress=not (args.no_progress or args.json),
        retry_failed=args.retry_failed,
    )
    if comm.rank != 0:
        return 0
    status = run_status(out)
    paths = {s.path for s in study.runs}
    with open_results(out) as f:
        failed = sum(r.n_failed for r in list_runs(f) if r.path in paths)
    if args.json:
        emit_json(
            {
                "output": str(out),
                "runs": [
                    {"path": s.path, "status": status[s.path][0], "points": status[s.path][1]} for s in study.runs
                ],
                "computed_now": summary,
                "failed_points": failed,
            }
        )
    else:
        print(
            f"study {study.name}: {len(study.runs)} runs in {out} ({sum(summary.values())} points computed now; "
            f"{failed} failed point(s) recorded)"
        )
        print(f"browse with: fsi-knot browse {out}")
    return 0
