"""Running a study: every run of a `Study`, point by point, into one results file.

Each run goes through a `fsi_knot.results.writer.RunWriter`: a killed study loses at most the
point in flight, and ``--resume`` continues without duplicating points (the junction's last
converged states, pressure sub-steps of the point in flight included, are checkpointed, so the
predictor restarts where it stopped). Under MPI the runs
are shared out across ranks (`fsi_knot.study.scheduler`). Progress is shown on rank 0 (tqdm) and
logged; every point is checked against the models' assumptions and the warnings are stored.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from pathlib import Path

import h5py
import numpy as np

from ..analysis.fidelity import Choice, resolve_auto
from ..analysis.validity import assess
from ..core.errors import InputError, SolverError
from ..core.scene import parse_toml, scene_to_toml
from ..fem.compat import MPI
from ..reduced.network import KnotNetwork, reduced_curve
from ..results.reader import run_status
from ..results.schema import part_path
from ..results.writer import RunWriter, check_output_path, create_store, open_store
from . import scheduler
from .spec import RunSpec, Study

log = logging.getLogger(__name__)


def _run_attrs(spec: RunSpec) -> dict:
    sc = spec.scene
    return {
        "scene": sc.source,
        "scene_name": sc.name,
        "scene_id": spec.scene_id,
        "knot": sc.knot,
        "fidelity": spec.fidelity,
        "level": spec.level,
        "grid": spec.grid,
        "n_points": len(spec.dp),
        "membrane": spec.membrane,
        "walls": spec.walls,
        "walls_window": spec.walls_window,
    }


def check_walls_open(scene, where: str = "", dp=()) -> None:
    """`InputError` if the scene's compliant walls close a channel within the pressures of the wall
    model's table (`fsi_knot.walls.segment.ChannelClosedError`), so that the model (small strain,
    linear elasticity) has no answer at any applied pressure, or if an applied pressure of ``dp``
    (Pa) leaves that table (the channel pressures lie between 0 and dp). Builds the sections' tables
    (seconds; cached, so the solve that follows reuses them); nothing for rigid walls."""
    if not scene.device.walls.compliant:
        return
    from ..coupled.network import JunctionNetwork

    try:
        net = JunctionNetwork.build(scene.device, scene.fluid, 0.0, 0.0)
    except SolverError as exc:
        E, _ = scene.device.walls.elastic(scene.device.membrane)
        raise InputError(
            f"{where}walls.model = 'compliant' with walls.E = {E:g} Pa: {exc}; the wall model (small strain, "
            "linear elasticity) cannot solve this scene: stiffer walls (walls.E; the paper's PDMS 1.2 MPa), "
            "thicker slabs (walls.upper_thickness, walls.lower_thickness) or walls.model = 'rigid'"
        ) from None
    tables = [seg.table for seg in net.segments or () if seg.table is not None]
    lo, hi = max(t.lo for t in tables), min(t.hi for t in tables)
    bad = [float(p) for p in dp if not lo <= p <= hi]
    if bad:
        raise InputError(
            f"{where}dp = {bad[0]:g} Pa: outside the compliant-wall model's table [{lo:g}, {hi:g}] Pa "
            "(the channel pressures lie between 0 and dp); walls.model = 'rigid' takes any pressure"
        )


def _reduced(spec: RunSpec):
    sc = spec.scene
    return reduced_curve(sc.knot, sc.device, sc.fluid, sc.reduced, spec.dp, dp_max=sc.pressure.dp_max)


def _choice_attrs(choice: Choice | None) -> dict:
    if choice is None:
        return {}
    return {"auto_choice": choice.as_dict(), "fidelity_chosen": choice.fidelity, "level_chosen": choice.level}


class _ReducedPoint:
    """A reduced-model point as the validity checks and the writer read it."""

    def __init__(self, dp: float, Q: float, dp_m_mean: float):
        self.dp, self.Q, self.dp_m_mean = dp, Q, dp_m_mean
        self.converged, self.coupling_iterations, self.wall_time = True, 0, 0.0


class _Warnings:
    """The validity of each point of a run, and each kind of warning once per run (its first)."""

    def __init__(self, scene, fidelity: str | None = None):
        self.scene, self.fidelity, self.seen = scene, fidelity, set()

    def check(self, point) -> tuple[dict, list[str]]:
        v = assess(self.scene, point, self.fidelity)
        new = [w for f, w in zip(v.flags, v.warnings) if f not in self.seen]
        self.seen.update(v.flags)
        return {"reynolds": v.reynolds, "validity": v.mask}, new


def run_reduced(spec: RunSpec, path: Path, choice: Choice | None = None) -> int:
    """The reduced model of ``spec`` into ``path``; the number of points of the run."""
    sc = spec.scene
    net = KnotNetwork(sc.knot, sc.device, sc.fluid, sc.reduced)
    Q = net.Q(spec.dp)
    dpm = net.transmural(Q)
    w = RunWriter(path, spec.path)
    n0 = w.start(_run_attrs(spec), reduced_curve=_reduced(spec), extra=_choice_attrs(choice))
    checks = _Warnings(sc, "reduced")
    t0 = time.perf_counter()
    for i in range(n0, len(spec.dp)):
        point = _ReducedPoint(float(spec.dp[i]), float(Q[i]), float(dpm[:, i].mean()) if dpm.size else math.nan)
        columns, new = checks.check(point)
        w.append({**vars(point), **columns}, warnings=new)
    w.finish(wall_time=time.perf_counter() - t0)
    return len(spec.dp)


def run_coupled(
    spec: RunSpec, path: Path, comm, store_fields: bool, tick, choice: Choice | None = None, follow=None
) -> int:
    """Solve the points of ``spec`` not yet stored in ``path``; the number solved now.
    ``tick(n, spec, point)`` after each stored point, ``follow(spec, dp, IterationRecord)`` after
    each coupling iteration (both progress only).

    Collective over ``comm`` (the junction's communicator); rank 0 of it writes.
    """
    from ..coupled.knot import coupled_solver

    root = comm.rank == 0
    w = RunWriter(path, spec.path)
    with coupled_solver(spec.scene, comm) as junction:  # frees its PETSc objects before the next run
        maps = junction.membrane_maps()
        n0, seeds = None, None
        if root:
            extra = {
                **_choice_attrs(choice),
                "fluid_dofs": junction.fluid.num_dofs,
                "membrane_dofs": junction.membrane.num_dofs,
                "setup_time": junction.setup_time,
                "mesh_size": junction.fluid.mesh_size,
            }
            mesh = (maps.points, maps.cells, len(maps.zeta_dofs)) if store_fields else None
            n0 = w.start(_run_attrs(spec), reduced_curve=_reduced(spec), fields_mesh=mesh, extra=extra)
            seeds = w.seeds()
        n0 = comm.bcast(n0, root=0)
        serial = comm.size == 1  # a rank's own values (flows, an integration's state): serial only
        flow = w.flow_seed() if root and serial else None
        unsteady = comm.bcast(w.unsteady_points() if root else None, root=0)
        junction.seed(comm.bcast(seeds, root=0), flow=flow, unsteady=unsteady)
        checks = _Warnings(spec.scene)
        done = 0
        for i in range(n0, len(spec.dp)):
            dp = float(spec.dp[i])
            # a point resumed from a checkpoint counts the time spent on it before the kill
            carried = w.carried_time(i) if root and i == n0 else 0.0
            # killed in its sub-steps: its first attempt failed then, do not repeat it
            first_failed = comm.bcast(bool(root and i == n0 and w.in_substeps(i, dp)), root=0)
            # and in which sub-step sequence: its remaining stages come first
            sequence = comm.bcast(w.sequence(i) if root and first_failed else (), root=0)
            t0 = time.perf_counter()

            def checkpoint(states, sequence, i=i, t0=t0, carried=carried):
                w.checkpoint(
                    states,
                    point=i,
                    elapsed=carried + time.perf_counter() - t0,
                    sequence=sequence,
                    flow=junction.flow_seed() if serial else None,
                )

            # an unsteady point keeps its integration state in the checkpoint as it goes, and a
            # resumed one continues from it
            def save(state, i=i, t0=t0, carried=carried):
                w.checkpoint_transient(state, point=i, elapsed=carried + time.perf_counter() - t0)

            resume = w.transient(i) if serial and i == n0 else None
            if resume is not None:
                first_failed = True  # the unsteady rung was running: its steady attempt had failed
            r = junction.solve(
                dp,
                callback=(lambda rec, dp=dp: follow(spec, dp, rec)) if follow else None,
                checkpoint=checkpoint if root else None,
                first_failed=first_failed,
                sequence=sequence,
                transient=(save, resume) if serial else None,
            )
            if carried:
                r.wall_time += carried
                r.message += f" (resumed from a checkpoint: wall time includes {carried:.0f} s before the interruption)"
            columns, new = checks.check(r)
            for msg in new:
                log.warning("%s: %s", spec.path, msg)
            fields = None
            if store_fields:
                m = junction.membrane_maps()
                fields = {"zeta": m.zeta, "q": m.q, "zeta_dofs": m.zeta_dofs}
            if root:
                w.append(
                    {**r.as_dict(history=False), **columns},
                    r.history,
                    fields,
                    warnings=new,
                    failure=r.message if not r.converged else None,
                    note=r.message if r.converged and r.message != "converged" else None,
                )
            done += 1
            tick(1, spec, r)
        if root:
            w.finish()
    return done


def _flat(scene) -> dict:
    """A scene as {dotted key: value}, through this version's TOML of it (so scenes written by an older
    version compare by their values, missing keys taking today's defaults)."""
    out = {}

    def walk(d, prefix):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                out[f"{prefix}{k}"] = v

    walk(parse_toml(scene_to_toml(scene), scene.name), "")
    return out


def run_difference(g, spec: RunSpec) -> str | None:
    """How the stored run group ``g`` differs from ``spec`` (what a resume would continue), or None:
    its fidelity and level (an auto run: its chosen rung is not compared), membrane law and walls,
    number of points, scene (every value, through this version's scene) and stored pressures."""
    from ..results.runs import attr, dataset, n_done_of, run_scene

    def values(a, b):
        return f"{a!r} in the file, {b!r} in this study"

    if spec.label != "auto":
        for key, want in (("fidelity", spec.fidelity), ("level", spec.level)):
            have = attr(g, key)
            if have != want:
                return f"{key} ({values(have, want)})"
    # an auto run that chose the reduced model stores that model's membrane law and walls
    chosen = spec if spec.label != "auto" else dataclasses.replace(spec, fidelity=str(attr(g, "fidelity", "")))
    for key, want in (("membrane", chosen.membrane), ("walls", chosen.walls)):
        have = attr(g, key)
        if have is not None and have != want:
            return f"{key} ({values(have, want)})"
    have_n = attr(g, "n_points")
    if have_n is not None and have_n != len(spec.dp):
        return f"number of pressures ({values(have_n, len(spec.dp))})"
    try:
        stored = run_scene(g)
    except InputError as exc:
        return f"stored scene, which this version does not read ({exc})"
    a, b = _flat(stored), _flat(spec.scene)
    changed = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    if changed:
        shown = "; ".join(
            f"{k} = {a.get(k, '(none)')!r} in the file, {b.get(k, '(none)')!r} in this study" for k in changed[:3]
        )
        return f"scene ({shown}" + (f"; and {len(changed) - 3} more)" if len(changed) > 3 else ")")
    n = n_done_of(g)
    dp = dataset(g, "dp", n)
    if n > len(spec.dp) or not np.allclose(dp, spec.dp[:n], rtol=1e-12, atol=0.0):
        return "pressures at its stored points"
    return None


def check_resume(study: Study, out: Path) -> None:
    """`InputError` unless ``out`` (and the MPI part files beside it) may be continued by ``study``:
    the file was written by a study of the same name, and every run of ``study`` already stored
    matches its spec (`run_difference`). Reads only; the error names the run and the difference."""
    from ..results.reader import attr, open_results
    from ..results.schema import is_run, part_files

    with open_results(out) as f:
        name = attr(f, "study_name", "")
    if name != study.name:
        what = f"study {name!r}" if name else "no study (it was not written by `fsi-knot study`)"
        raise InputError(
            f"--resume: {out} holds {what}, not study {study.name!r}: resume it with the study file that wrote "
            "it, or write this study to another file (-o) or over it (--force)"
        )
    for path in [out, *part_files(out)]:
        with open_results(path) if path == out else h5py.File(path, "r") as f:
            for spec in study.runs:
                g = f.get(spec.path)
                if not is_run(g):
                    continue
                diff = run_difference(g, spec)
                if diff:
                    raise InputError(
                        f"--resume: run {spec.path} in {path} was computed with another {diff}: a resumed "
                        "run continues its own spec; restore the study file that wrote it, or write this study to "
                        "another file (-o) or over it (--force)"
                    )


def prepare_output(study: Study, out: Path, resume: bool, force: bool, retry_failed: bool = False) -> None:
    """Check ``out`` and create it (fresh study) or check it and merge left-over parts (resume).

    Refuses, without touching the file, an existing file without ``resume``/``force``, both
    flags, ``retry_failed`` without ``resume``, and ``resume`` on anything that is not an
    fsi-knot results file. ``retry_failed``: each run's trailing failed points are taken out
    (`RunWriter.retract_failed`), so that the resume solves them again.
    """
    if resume and force:
        raise InputError("--resume and --force exclude each other")
    if retry_failed and not resume:
        raise InputError("--retry-failed: only with --resume (it solves a stored run's failed points again)")
    check_output_path(out, exists_ok=True, what="results file")
    if out.exists() and not (resume or force):
        raise InputError(f"{out} exists: use --resume to continue it or --force to overwrite it")
    if force or not out.exists():
        scheduler.clear_parts(out)
        create_store(out, {"study": study.source, "study_name": study.name})
    else:
        open_store(out, append=True).close()  # refuses a file that is not ours, untouched
        check_resume(study, out)  # a resume continues the same study, run by run (untouched if not)
        scheduler.merge_parts(out)
        if retry_failed:
            stored = run_status(out)
            for s in study.runs:
                if s.path in stored:
                    n = RunWriter(out, s.path).retract_failed()
                    if n:
                        log.info("%s: %d failed point(s) at its end to be solved again", s.path, n)


def run_study(
    study: Study,
    out: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    comm=None,
    progress: bool = True,
    retry_failed: bool = False,
) -> dict:
    """Run every run of ``study`` into ``out``. Collective over ``comm`` (default COMM_WORLD).

    Returns a summary {run path: points computed now}. An existing file needs ``resume`` or
    ``force``; ``retry_failed`` (with ``resume``) solves each run's trailing failed points again.
    """
    comm = comm or MPI.COMM_WORLD
    out = Path(out)
    err = None
    if comm.rank == 0:
        try:
            if resume and not force and out.is_file():
                check_resume(study, out)  # read only, and quick: before the walls' section solves
            for s in study.runs:
                if s.fidelity != "reduced":
                    check_walls_open(s.scene, f"run {s.path}: ", s.dp)
            prepare_output(study, out, resume, force, retry_failed)
        except (InputError, OSError) as exc:
            err = str(exc)
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    status = comm.bcast(run_status(out) if comm.rank == 0 else None, root=0)
    todo = [s for s in study.runs if status.get(s.path, ("", 0))[0] != "done"]
    mine = scheduler.share_out(todo, comm.size, order=study.runs)[comm.rank]
    target = out if comm.size == 1 else part_path(out, comm.rank)
    if comm.size > 1 and mine:
        scheduler.continue_in_part(out, target, mine)
    total = sum(len(s.dp) - status.get(s.path, ("", 0))[1] for s in mine)
    bar = None
    if progress and comm.rank == 0 and total:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="pt", desc=f"study {study.name}", dynamic_ncols=True)

    def label(spec, dp):
        return f"{spec.fidelity} L{spec.level} dp={dp / 1e3:.3g} kPa"

    def tick(n, spec, point=None):
        if bar is not None:
            bar.update(n)
            if point is not None:
                bar.set_postfix_str(f"{label(spec, point.dp)} {'ok' if point.converged else 'FAILED'}")
        elif point is not None:
            log.info(
                "rank %d: %s dp = %g Pa %s",
                comm.rank,
                spec.path,
                point.dp,
                "converged" if point.converged else "FAILED",
            )

    def follow(spec, dp, rec):
        """A coupling iteration ``rec`` of the point in flight (one can take an hour at the extremes)."""
        if bar is not None:
            bar.set_postfix_str(f"{label(spec, dp)}: iteration {rec.iteration}, residual {rec.residual:.1e}")

    summary = {}
    for s in mine:
        log.info("rank %d: run %s (%d points)", comm.rank, s.path, len(s.dp))
        choice = None
        if s.fidelity == "auto":
            sc, choice = resolve_auto(s.scene)
            check_walls_open(sc, f"run {s.path}: ", s.dp)  # the walls auto chose
            s = RunSpec(
                sc,
                s.scene_id,
                sc.numerics.fidelity if choice.fidelity != "reduced" else "reduced",
                choice.level,
                s.grid,
                label="auto",
            )
        if s.fidelity == "reduced":
            n = run_reduced(s, target, choice)
            tick(n - status.get(s.path, ("", 0))[1], s)
        else:
            n = run_coupled(s, target, MPI.COMM_SELF, study.fields, tick, choice, follow)
        summary[s.path] = n
    if bar is not None:
        bar.close()
    scheduler.idle_barrier(comm)
    if comm.rank == 0 and comm.size > 1:
        scheduler.merge_parts(out)
    scheduler.idle_barrier(comm)
    merged = {}
    for part in comm.allgather(summary):
        merged.update(part)
    return merged
