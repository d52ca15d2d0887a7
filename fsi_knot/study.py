"""Batch studies: base scenes x parameter grid x fidelities x levels, each swept in pressure.

A study file (TOML; paths relative to it)::

    [study]
    name = "default"
    scenes = ["paper_conforming.toml", "paper_rectangular.toml"]
    fidelities = ["reduced", "lubrication", "stokes"]
    levels = [0]                      # mesh levels of the FEM fidelities
    fields = true                     # store deflection / load maps per point (for browse)

    [pressure]                        # optional: replaces every scene's sweep
    min = "0 kPa"
    max = "40 kPa"
    points = 21

    [numerics]                        # optional: overrides for every run (fidelity/level are per run)
    coupling = "iqn-ils"

    [grid]                            # optional: dotted scene parameter -> values (cartesian product)
    "membrane.E" = ["0.6 MPa", "1.2 MPa"]

Results go to HDF5 (layout in `fsi_knot.store`), one group per run, written point by point:
a killed study loses at most the point in flight and ``--resume`` continues without duplicating
points. Under MPI the runs are shared out across ranks (one sub-communicator per rank); each rank
writes a part file and rank 0 merges them, so the file equals the serial one.
"""
from __future__ import annotations

import copy
import itertools
import json
import logging
import math
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from . import store
from . import units as U
from .errors import InputError
from .params import FIDELITIES
from .scene import Scene, load_scene, read_toml, scene_from_dict, scene_to_toml

log = logging.getLogger(__name__)

POINT_FIELDS = ("dp", "Q", "converged", "coupling_iterations", "wall_time", "dp_m_mean", "zeta_max", "zeta_center",
                "R_upper", "R_lower", "min_jacobian", "min_gap_ratio", "membrane_newton", "max_strain", "max_slope",
                "contact_fraction")
POINT_UNITS = {"dp": "Pa", "Q": "m^3/s", "converged": "1", "coupling_iterations": "1", "wall_time": "s",
               "dp_m_mean": "Pa", "zeta_max": "m", "zeta_center": "m", "R_upper": "Pa s/m^3", "R_lower": "Pa s/m^3",
               "min_jacobian": "1", "min_gap_ratio": "1", "membrane_newton": "1", "max_strain": "1",
               "max_slope": "1", "contact_fraction": "1"}
HISTORY_FIELDS = ("iteration", "residual", "q_change", "Q", "omega")
_STUDY_KEYS = ("name", "scenes", "fidelities", "levels", "fields")


@dataclass(frozen=True)
class RunSpec:
    """One run: a scene (grid values applied) at one fidelity and level."""

    scene: Scene
    scene_id: str
    fidelity: str
    level: int
    grid: dict = field(default_factory=dict)
    label: str | None = None         # path tail when it differs from the fidelity (auto runs)

    @property
    def path(self) -> str:
        from .reduced.knots import Knot
        knot = Knot.parse(self.scene.knot)
        knot = knot.canonical(all_symmetric(self.scene)) if not knot.letters else knot
        tail = self.label or (self.fidelity if self.fidelity == "reduced" else f"{self.fidelity}_L{self.level}")
        return f"runs/{self.scene_id}/{store.knot_key(str(knot))}/{tail}"

    @property
    def dp(self) -> np.ndarray:
        return self.scene.pressure.dp

    @property
    def cost(self) -> float:
        """Rough relative cost, to balance runs across ranks."""
        per_point = {"reduced": 0.001, "lubrication": 1.0, "stokes": 5.0 * 3.5**self.level,
                     "auto": 5.0}[self.fidelity]
        return per_point * len(self.dp)


def all_symmetric(scene: Scene) -> bool:
    return scene.device.symmetric


@dataclass(frozen=True)
class Study:
    name: str
    runs: tuple[RunSpec, ...]
    source: str = ""
    fields: bool = True


def _set_dotted(data: dict, key: str, value) -> None:
    parts = key.split(".")
    if parts[0] == "channel" and len(parts) == 2:        # both channels, also inside per-side tables
        ch = data.setdefault("channel", {})
        ch[parts[1]] = value
        for side in ("upper", "lower"):
            if isinstance(ch.get(side), dict) and parts[1] in ch[side]:
                ch[side][parts[1]] = value
        return
    d = data
    for p in parts[:-1]:
        d = d.setdefault(p, {})
        if not isinstance(d, dict):
            raise InputError(f"grid key {key!r}: {p!r} is not a table")
    d[parts[-1]] = value


def _grid_label(key: str, value) -> str:
    v = value if not isinstance(value, str) else U.to_si(value, _grid_dim(key), key) if _grid_dim(key) else value
    return f"{key}={v:.6g}" if isinstance(v, float) else f"{key}={v}"


def _grid_dim(key: str):
    from dataclasses import fields as dc_fields
    from .params import Channel, Fluid, Membrane, Numerics, Reduced, Tube
    table = {"membrane": Membrane, "fluid": Fluid, "tube": Tube, "reduced": Reduced, "numerics": Numerics,
             "channel": Channel}
    parts = key.split(".")
    cls = table.get(parts[0])
    if cls is None:
        raise InputError(f"grid key {key!r}: must start with one of {', '.join(table)}")
    name = parts[-1]
    for f in dc_fields(cls):
        if f.name == name:
            return f.metadata.get("dim")
    raise InputError(f"grid key {key!r}: {cls.__name__} has no field {name!r}")


def load_study(path: str | Path) -> Study:
    """Read and fully validate a study: every run's scene is built now, before any work."""
    p = Path(path)
    data, text = read_toml(p, "study")
    for key in data:
        if key not in ("study", "pressure", "numerics", "grid"):
            raise InputError(f"unknown key {key!r} in study {p.name}; allowed: study, pressure, numerics, grid")
    st = data.get("study")
    if not isinstance(st, dict):
        raise InputError(f"{p.name}: a study needs a [study] table (name, scenes, fidelities, levels)")
    for key in st:
        if key not in _STUDY_KEYS:
            raise InputError(f"unknown key {key!r} in [study]; allowed: {', '.join(_STUDY_KEYS)}")
    name = st.get("name", p.stem)
    if not isinstance(name, str) or not name or "/" in name:
        raise InputError(f"study.name = {name!r}: must be a non-empty string without '/'")
    scenes = st.get("scenes")
    if not isinstance(scenes, list) or not scenes or not all(isinstance(s, str) for s in scenes):
        raise InputError("study.scenes: must be a non-empty list of scene files")
    fids = st.get("fidelities", ["reduced", "lubrication", "stokes"])
    if not isinstance(fids, list) or not fids:
        raise InputError("study.fidelities: must be a non-empty list")
    for f in fids:
        if f not in FIDELITIES:
            raise InputError(f"study.fidelities: {f!r} must be one of {', '.join(map(repr, FIDELITIES))}")
    levels = st.get("levels", [0])
    if not isinstance(levels, list) or not levels or not all(isinstance(l, int) and not isinstance(l, bool)
                                                            and 0 <= l <= 6 for l in levels):
        raise InputError(f"study.levels = {levels!r}: must be a list of integers in [0, 6]")
    store_fields = st.get("fields", True)
    if not isinstance(store_fields, bool):
        raise InputError(f"study.fields = {store_fields!r}: must be true or false")
    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise InputError("[grid] must be a table of dotted keys -> lists")
    for key, vals in grid.items():
        _grid_dim(key)
        if not isinstance(vals, list) or not vals:
            raise InputError(f"grid.{key!r}: must be a non-empty list of values")
    combos = [dict(zip(grid, c)) for c in itertools.product(*grid.values())] if grid else [{}]

    runs = []
    seen = set()
    for sc_file in scenes:
        sp = (p.parent / sc_file) if not Path(sc_file).is_absolute() else Path(sc_file)
        base = load_scene(sp)
        base_data = tomllib.loads(base.source)
        for combo in combos:
            d = copy.deepcopy(base_data)
            if "pressure" in data:
                d["pressure"] = copy.deepcopy(data["pressure"])
            if "numerics" in data:
                d.setdefault("numerics", {}).update(copy.deepcopy(data["numerics"]))
            for k, v in combo.items():
                _set_dotted(d, k, v)
            scene_id = base.name + "".join(f"__{_grid_label(k, v)}" for k, v in combo.items())
            grid_si = {k: (U.to_si(v, _grid_dim(k), f"grid.{k}") if _grid_dim(k) and not isinstance(v, bool) else v)
                       for k, v in combo.items()}
            for fid in fids:
                for level in ([-1] if fid in ("reduced", "auto") else levels):
                    dd = copy.deepcopy(d)
                    if fid != "reduced":
                        dd.setdefault("numerics", {}).update({"fidelity": fid, "level": max(level, 0)})
                    scene = scene_from_dict(dd, default_name=base.name)
                    scene = scene.replace(source=scene_to_toml(scene))
                    if fid != "reduced":
                        from .reduced.knots import Knot
                        if Knot.parse(scene.knot).n_units != 1:
                            raise InputError(f"{sp.name}: knot {scene.knot} has several units; the {fid} fidelity "
                                             "solves single-junction knots only")
                    spec = RunSpec(scene, scene_id, fid, level, grid_si, label="auto" if fid == "auto" else None)
                    if spec.path in seen:
                        raise InputError(f"two runs would be stored at {spec.path}: scene names must be unique")
                    seen.add(spec.path)
                    runs.append(spec)
    return Study(name=name, runs=tuple(runs), source=text, fields=store_fields)


# ------------------------------------------------------------------------------------------------
# HDF5 writing, one point at a time
# ------------------------------------------------------------------------------------------------
def _create_run_group(f: h5py.File, spec: RunSpec, fields_mesh=None) -> h5py.Group:
    new = spec.path not in f
    g = f.require_group(spec.path)
    if new:           # a resumed run keeps its n_done (and the provenance of its first points)
        store.set_attrs(g, {"scene": spec.scene.source, "scene_name": spec.scene.name, "scene_id": spec.scene_id,
                            "knot": spec.scene.knot, "fidelity": spec.fidelity, "level": spec.level,
                            "grid": spec.grid, "n_points": len(spec.dp), "n_done": 0,
                            "provenance": store.provenance()})
    g.attrs["status"] = "running"
    for name in POINT_FIELDS:
        if name not in g:
            dt = np.int8 if name == "converged" else (np.int32 if name in ("coupling_iterations", "membrane_newton")
                                                      else np.float64)
            ds = g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dt, chunks=(64,))
            ds.attrs["units"] = POINT_UNITS[name]
    _write_reduced(g, spec)
    if fields_mesh is not None and "fields" not in g:
        fg = g.create_group("fields")
        pts, cells, ndofs = fields_mesh
        store.write_dataset(fg, "points", pts, "m")
        store.write_dataset(fg, "cells", cells, "1")
        for name, n, unit in (("zeta", len(pts), "m"), ("q", len(pts), "Pa"), ("zeta_dofs", ndofs, "m")):
            ds = fg.create_dataset(name, shape=(0, n), maxshape=(None, n), dtype=np.float64, chunks=(1, n),
                                   compression="gzip")
            ds.attrs["units"] = unit
    return g


def _write_reduced(g: h5py.Group, spec: RunSpec) -> None:
    from .reduced.network import KnotNetwork, reduced_curve
    sc = spec.scene
    net = KnotNetwork(sc.knot, sc.device, sc.fluid, sc.reduced)
    curve = reduced_curve(net.knot, sc.device, sc.fluid, sc.reduced, spec.dp, dp_max=sc.pressure.dp_max)
    rg = g.require_group("reduced")
    store.write_reduced_curve(rg, curve)


def _truncate(g: h5py.Group) -> int:
    """Drop anything written past ``n_done`` (a point interrupted while being written)."""
    n = int(g.attrs.get("n_done", 0))
    for name in POINT_FIELDS:
        if name in g and g[name].shape[0] != n:
            g[name].resize((n,))
    if "fields" in g:
        for name in ("zeta", "q", "zeta_dofs"):
            if name in g["fields"] and g["fields"][name].shape[0] != n:
                g["fields"][name].resize((n, g["fields"][name].shape[1]))
    if "history" in g:
        for k in list(g["history"]):
            if int(k[1:]) >= n:
                del g["history"][k]
    return n


def _append_point(g: h5py.Group, point: dict, history=None, fields=None) -> None:
    n = int(g.attrs["n_done"])
    for name in POINT_FIELDS:
        ds = g[name]
        ds.resize((n + 1,))
        v = point.get(name, math.nan)
        if ds.dtype.kind in "iu":
            v = int(bool(v)) if name == "converged" else (int(v) if v == v else 0)   # NaN -> 0 for counts
        ds[n] = v
    if history:
        h = g.require_group("history").create_group(f"p{n:04d}")
        for name in HISTORY_FIELDS:
            store.write_dataset(h, name, np.array([getattr(r, name) for r in history], dtype=float), "1")
    if fields is not None and "fields" in g:
        for name in ("zeta", "q", "zeta_dofs"):
            ds = g["fields"][name]
            ds.resize((n + 1, ds.shape[1]))
            ds[n] = fields[name]
    g.attrs["n_done"] = n + 1     # last: a point counts only once everything is written


# ------------------------------------------------------------------------------------------------
def _run_reduced(spec: RunSpec, path: Path, choice=None) -> int:
    from .reduced.network import KnotNetwork
    sc = spec.scene
    net = KnotNetwork(sc.knot, sc.device, sc.fluid, sc.reduced)
    Q = net.Q(spec.dp)
    dpm = net.transmural(Q)
    with h5py.File(path, "a") as f:
        g = _create_run_group(f, spec)
        _truncate(g)
        if choice is not None:
            store.set_attrs(g, {"auto_choice": choice.as_dict(), "fidelity_chosen": "reduced", "level_chosen": -1})
        t0 = time.perf_counter()
        for i in range(int(g.attrs["n_done"]), len(spec.dp)):
            _append_point(g, {"dp": spec.dp[i], "Q": Q[i], "converged": True, "coupling_iterations": 0,
                              "wall_time": 0.0, "dp_m_mean": dpm[:, i].mean() if dpm.size else math.nan})
        g.attrs["status"] = "done"
        g.attrs["wall_time"] = time.perf_counter() - t0
    return len(spec.dp)


def _fields_of(junction):
    """(points, cells, zeta at vertices, q at vertices, zeta dofs) of the junction's current state."""
    from .compat import dolfinx, function_space
    V1 = function_space(junction.fluid.membrane_mesh, "Lagrange", 1)
    pts = V1.tabulate_dof_coordinates()[:, :2]
    cells = V1.dofmap.list.array.reshape(-1, 3)
    z = dolfinx.fem.Function(V1)
    z.interpolate(junction.zeta)
    q = dolfinx.fem.Function(V1)
    if junction.last_load is not None:
        q.interpolate(junction.last_load)
    return pts, cells, z.x.array.copy(), q.x.array.copy(), junction.zeta.x.array.copy()


def _run_coupled(spec: RunSpec, path: Path, comm, store_fields: bool, tick, choice=None) -> int:
    from .junction import CoupledJunction
    with CoupledJunction(spec.scene, comm) as junction:   # frees its PETSc objects before the next run
        return _sweep(junction, spec, path, comm, store_fields, tick, choice)


def _sweep(junction, spec: RunSpec, path: Path, comm, store_fields: bool, tick, choice) -> int:
    """Solve the points of ``spec`` not yet stored in ``path`` with ``junction``; the number solved."""
    from .fidelity import validity_warnings
    root = comm.rank == 0
    warnings: list[str] = []
    with h5py.File(path, "a") if root else _nullcontext() as f:
        if root:
            pts, cells, *_rest, zd = _fields_of(junction)
            g = _create_run_group(f, spec, (pts, cells, len(zd)) if store_fields else None)
            n0 = _truncate(g)
            # restore the predictor from the stored deflections of the last converged points
            if n0 and "fields" in g:
                conv = np.asarray(g["converged"][:n0], bool)
                for i in np.flatnonzero(conv)[-4:]:
                    junction._converged.append((float(g["dp"][i]), np.asarray(g["fields/zeta_dofs"][i])))
            if choice is not None:
                store.set_attrs(g, {"auto_choice": choice.as_dict(), "fidelity_chosen": choice.fidelity,
                                    "level_chosen": choice.level})
            g.attrs["fluid_dofs"] = junction.fluid.num_dofs
            g.attrs["membrane_dofs"] = junction.membrane.num_dofs
            g.attrs["setup_time"] = junction.setup_time
    n0 = comm.bcast(n0 if root else None, root=0)
    junction._converged = list(comm.bcast(junction._converged if root else None, root=0))
    done = 0
    for i in range(n0, len(spec.dp)):
        r = junction.solve(float(spec.dp[i]))
        new = [w for w in validity_warnings(spec.scene, r) if w.split(" at dp")[0] not in
               {x.split(" at dp")[0] for x in warnings}]
        for w in new:
            log.warning("%s: %s", spec.path, w)
        warnings += new
        fields = None
        if store_fields:
            pts, cells, z, q, zd = _fields_of(junction)
            fields = {"zeta": z, "q": q, "zeta_dofs": zd}
        if root:
            with h5py.File(path, "a") as f:
                _append_point(f[spec.path], r.as_dict(history=False), r.history, fields)
                g = f[spec.path]
                if new:
                    g.attrs["warnings"] = json.dumps(store.json_attr(g, "warnings", []) + new)
                if not r.converged or r.substeps:   # why a point failed / needed sub-steps, by index
                    key = "failures" if not r.converged else "notes"
                    d = store.json_attr(g, key, {})
                    d[str(int(g.attrs["n_done"]) - 1)] = r.message
                    g.attrs[key] = json.dumps(d)
        done += 1
        tick(1, spec, r)
    if root:
        with h5py.File(path, "a") as f:
            f[spec.path].attrs["status"] = "done"
    return done


class _nullcontext:
    def __enter__(self):
        return None

    def __exit__(self, *a):
        return False


def _part(out: Path, rank: int) -> Path:
    return out.with_name(f"{out.name}.part{rank}")


def _merge_parts(out: Path, size: int) -> None:
    """Copy every run group of the part files into ``out`` (replacing older copies) and delete them."""
    parts = sorted(out.parent.glob(out.name + ".part*"))
    if not parts:
        return
    with h5py.File(out, "a") as f:
        for part in parts:
            with h5py.File(part, "r") as pf:
                def visit(name, obj):
                    if isinstance(obj, h5py.Group) and "fidelity" in obj.attrs:
                        if name in f:
                            del f[name]
                        f.require_group(name.rsplit("/", 1)[0])
                        pf.copy(obj, f[name.rsplit("/", 1)[0]], name=name.rsplit("/", 1)[1])
                pf.visititems(visit)
    for part in parts:
        part.unlink()


def run_status(out: Path) -> dict[str, tuple[str, int]]:
    """{run path: (status, n_done)} of an existing results file."""
    st = {}
    if not out.exists():
        return st
    with h5py.File(out, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Group) and "fidelity" in obj.attrs:
                st[name] = (str(obj.attrs.get("status", "")), int(obj.attrs.get("n_done", 0)))
        f.visititems(visit)
    return st


def run_study(study: Study, out: str | Path, *, resume: bool = False, force: bool = False, comm=None,
              progress: bool = True) -> dict:
    """Run every run of ``study`` into ``out``. Collective over ``comm`` (default COMM_WORLD).

    Returns a summary {run path: points computed now}. An existing file needs ``resume`` or ``force``.
    """
    from .compat import MPI
    comm = comm or MPI.COMM_WORLD
    out = Path(out)
    err = None
    if comm.rank == 0:
        try:
            if out.exists() and not (resume or force):
                raise InputError(f"{out} exists: use --resume to continue it or --force to overwrite it")
            if resume and force:
                raise InputError("--resume and --force exclude each other")
            if force or not out.exists():
                for part in out.parent.glob(out.name + ".part*"):
                    part.unlink()
                with store.open_store(out, force=True) as f:
                    f.attrs["study"] = study.source
                    f.attrs["study_name"] = study.name
            else:
                with store.open_store(out, append=True):
                    pass
                _merge_parts(out, comm.size)
        except (InputError, OSError) as exc:
            err = str(exc)
    err = comm.bcast(err, root=0)
    if err:
        raise InputError(err)
    status = comm.bcast(run_status(out) if comm.rank == 0 else None, root=0)
    todo = [s for s in study.runs if status.get(s.path, ("", 0))[0] != "done"]
    # greedy balancing of whole runs over ranks (largest first)
    load = [0.0] * comm.size
    mine = []
    for s in sorted(todo, key=lambda s: -s.cost):
        r = int(np.argmin(load))
        load[r] += s.cost
        if r == comm.rank:
            mine.append(s)
    mine.sort(key=lambda s: study.runs.index(s))
    target = out if comm.size == 1 else _part(out, comm.rank)
    if comm.size > 1 and mine:
        with h5py.File(target, "a") as pf, h5py.File(out, "r") as f:   # continue partial runs in the part file
            for s in mine:
                if s.path in f and s.path not in pf:
                    pf.require_group(s.path.rsplit("/", 1)[0])
                    f.copy(f[s.path], pf[s.path.rsplit("/", 1)[0]], name=s.path.rsplit("/", 1)[1])
    total = sum(len(s.dp) - status.get(s.path, ("", 0))[1] for s in mine)
    bar = None
    if progress and comm.rank == 0 and total:
        from tqdm import tqdm
        bar = tqdm(total=total, unit="pt", desc=f"study {study.name}", dynamic_ncols=True)

    def tick(n, spec, point=None):
        if bar is not None:
            bar.update(n)
            if point is not None:
                bar.set_postfix_str(f"{spec.fidelity} L{spec.level} dp={point.dp / 1e3:.3g} kPa "
                                    f"{'ok' if point.converged else 'FAILED'}")
        elif point is not None:
            log.info("rank %d: %s dp = %g Pa %s", comm.rank, spec.path, point.dp,
                     "converged" if point.converged else "FAILED")

    summary = {}
    for s in mine:
        log.info("rank %d: run %s (%d points)", comm.rank, s.path, len(s.dp))
        choice = None
        if s.fidelity == "auto":
            from .fidelity import resolve_auto
            sc, choice = resolve_auto(s.scene)
            s = RunSpec(sc, s.scene_id, sc.numerics.fidelity if choice.fidelity != "reduced" else "reduced",
                        choice.level, s.grid, label="auto")
        if s.fidelity == "reduced":
            n = _run_reduced(s, target, choice)
            tick(n - status.get(s.path, ("", 0))[1], s)
        else:
            n = _run_coupled(s, target, MPI.COMM_SELF, study.fields, tick, choice)
        summary[s.path] = n
    if bar is not None:
        bar.close()
    comm.Barrier()
    if comm.rank == 0 and comm.size > 1:
        _merge_parts(out, comm.size)
    comm.Barrier()
    merged = {}
    for part in comm.allgather(summary):
        merged.update(part)
    return merged
