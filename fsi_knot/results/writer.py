"""Writing results files (layout: `fsi_knot.results.schema`, ``docs/results.md``).

Plain groups, datasets with a ``units`` attribute, string attributes (dicts and lists as JSON
text); nothing is pickled. A run is written point by point through `RunWriter`, which opens and
closes the file for every call, so a killed study loses at most the point in flight.

Damage is detectable: files are written in the HDF5 1.10 format (`LIBVER`: superblock and object
headers carry checksums) and every numeric dataset is chunked with the Fletcher-32 checksum
filter, so a read of damaged metadata or data fails instead of returning other numbers
(`fsi_knot.results.reader.check_integrity`).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

import h5py
import numpy as np

from ..core.errors import InputError
from . import schema as S
from .provenance import provenance
from .reader import check_results_file
from .runs import json_attr

#: HDF5 format bounds of every file the writer opens: the 1.10 format has checksums on the superblock,
#: the object headers and the group/attribute indexes (the 1.8-compatible default has none)
LIBVER = ("v110", "latest")


def h5_open(path: str | Path, mode: str) -> h5py.File:
    """``h5py.File(path, mode)`` in the checksummed format (`LIBVER`)."""
    return h5py.File(path, mode, libver=LIBVER)


def checksummed(data: np.ndarray) -> dict:
    """`create_dataset` keywords that checksum ``data``'s chunks (Fletcher-32), where HDF5 allows it:
    numeric data with at least one element (scalars and variable-length strings cannot be filtered)."""
    if data.ndim == 0 or data.size == 0 or data.dtype.kind not in "biuf":
        return {}
    return {"chunks": True, "fletcher32": True}


# ------------------------------------------------------------------------------------------------
# files, attributes, datasets
# ------------------------------------------------------------------------------------------------
def check_output_path(path: str | Path, *, exists_ok: bool, what: str = "output file") -> Path:
    """Validate an output path before any work: not a directory, parent a directory (or creatable),
    writable, and existing only if ``exists_ok``. Returns the path; `InputError` otherwise."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what} {str(p)!r} is a directory")
    if p.exists() and not p.is_file():  # a FIFO would block the first write, a device take anything
        raise InputError(f"{what} {str(p)!r} is not a regular file ({_kind(p)})")
    _check_parent(p, what)
    if p.exists() and not exists_ok:
        raise InputError(f"{what} {str(p)!r} exists: use --force to overwrite it")
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(f"{what} {str(p)!r} is not writable")
    return p


def _kind(p: Path) -> str:
    """What a path that is not a regular file or a directory is, for a message."""
    if p.is_fifo():
        return "a FIFO"
    if p.is_char_device() or p.is_block_device():
        return "a device"
    if p.is_socket():
        return "a socket"
    return "not a file"


def check_output_dir(path: str | Path, what: str = "output directory") -> Path:
    """Validate an output directory before any work: a directory, or a path where one can be created
    (its nearest existing ancestor a writable directory). Returns the path; `InputError` otherwise."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{what} {str(p)!r} is a file, not a directory")
    if p.is_dir():
        if not os.access(p, os.W_OK | os.X_OK):
            raise InputError(f"{what} {str(p)!r} is not writable")
        return p
    _check_parent(p, what)
    return p


def _check_parent(p: Path, what: str) -> None:
    """The nearest existing ancestor of ``p`` is a writable directory."""
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{what} {str(p)!r}: {str(parent)!r} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{what} {str(p)!r}: the directory {str(parent)!r} is not writable")


def _stamp(f: h5py.File, fmt: str, version: int, attrs: Mapping[str, Any]) -> None:
    """The root attributes every file of the package carries: format, version, creation time,
    provenance; then ``attrs``."""
    f.attrs["format"] = fmt
    f.attrs["format_version"] = version
    f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    f.attrs["provenance"] = json.dumps(provenance())
    set_attrs(f, attrs)


def create_store(path: str | Path, attrs: Mapping[str, Any] | None = None) -> None:
    """Create (or overwrite) an empty results file with the format attributes and ``attrs``."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with h5_open(p, "w") as f:
        _stamp(f, S.FORMAT, S.FORMAT_VERSION, {"validity_flags": S.validity_legend(), **(attrs or {})})


@contextlib.contextmanager
def new_file(path: str | Path, fmt: str, version: int, attrs: Mapping[str, Any], *, force: bool, what: str):
    """A new file of its own format (a law, a comparison): checked like any output path, stamped
    (`_stamp`), filled by the caller, written to ``<name>.tmp`` and moved into place only when the
    body finished, so a crash leaves no half-written file under the name."""
    p = check_output_path(path, exists_ok=force, what=what)
    tmp = p.with_name(p.name + ".tmp")
    with h5_open(tmp, "w") as f:
        _stamp(f, fmt, version, attrs)
        yield f
    tmp.replace(p)


def open_store(path: str | Path, force: bool = False, append: bool = False) -> h5py.File:
    """Open a results file for writing: a new file is created; an existing one is refused unless
    ``force`` (overwrite) or ``append`` (it must then be an fsi-knot results file)."""
    p = Path(path)
    if p.exists() and not (force or append):
        raise InputError(f"{p} exists: use --force to overwrite it (or --resume to continue it)")
    if p.exists() and append:
        check_results_file(p)
        return h5_open(p, "a")
    create_store(p)
    return h5_open(p, "a")


def set_attrs(group: h5py.Group, attrs: Mapping[str, Any]) -> None:
    """Write attributes: scalars and strings as is, None as '', dicts/lists as JSON text."""
    for k, v in attrs.items():
        if v is None:
            v = ""
        elif isinstance(v, (dict, list, tuple)):
            v = json.dumps(v)
        elif isinstance(v, (bool, np.bool_)):
            v = int(v)
        group.attrs[k] = v


def write_dataset(group: h5py.Group, name: str, data, units: str | None = None) -> h5py.Dataset:
    """(Re)write a dataset with its ``units`` attribute (default from `schema.UNITS`)."""
    if name in group:
        del group[name]
    data = np.asarray(data)
    ds = group.create_dataset(name, data=data, **checksummed(data))
    ds.attrs["units"] = units if units is not None else S.UNITS.get(name, "1")
    _describe(ds)
    return ds


def _describe(ds: h5py.Dataset) -> None:
    """The dataset's ``description`` attribute (`schema.description`), and on a ``validity`` mask
    what its bits mean (``validity_flags``, `schema.validity_legend`)."""
    ds.attrs["description"] = S.description(ds.name)
    if ds.name.rsplit("/", 1)[-1] == "validity":
        ds.attrs["validity_flags"] = S.validity_legend()


def write_reduced_curve(group: h5py.Group, curve, network=None) -> None:
    """Store a `ReducedCurve` in ``group`` (attribute model="reduced"); with its network, also the
    per-junction transmural pressures ``dp_m`` and resistances ``R_j``."""
    set_attrs(
        group,
        {
            "knot": curve.knot,
            "category": curve.category,
            "model": "reduced",
            **{k: getattr(curve, k) for k, _ in S.REDUCED_ATTRS},
        },
    )
    for k, u in S.REDUCED_ATTRS:
        group.attrs[f"{k}_units"] = u
    write_dataset(group, "dp", curve.dp)
    write_dataset(group, "Q", curve.Q)
    if network is not None:
        write_dataset(group, "dp_m", network.transmural(curve.Q))
        write_dataset(group, "R_j", network.junction_resistances(curve.Q))


def _extendable(group: h5py.Group, name: str, tail: tuple, dtype, unit: str, rows: int, **filters) -> h5py.Dataset:
    """An empty checksummed dataset that grows along its first axis (rows of shape ``tail``),
    chunked by ``rows`` rows, with its ``units`` attribute."""
    ds = group.create_dataset(
        name,
        shape=(0, *tail),
        maxshape=(None, *tail),
        dtype=dtype,
        chunks=(rows, *tail),
        fletcher32=True,
        **filters,
    )
    ds.attrs["units"] = unit
    _describe(ds)
    return ds


# ------------------------------------------------------------------------------------------------
# one run, point by point
# ------------------------------------------------------------------------------------------------
class RunWriter:
    """The run group ``run`` (a `schema.run_path`) of the results file ``target``.

    `start` creates or reopens the group, `append` adds one point (its columns, coupling history
    and membrane maps), `checkpoint` keeps the junction's last converged states (`seeds` reads
    them back), `finish` marks it done. A point counts once ``n_done`` is raised, which
    `append` does last; `start` drops anything written past ``n_done`` (a point interrupted while
    being written). ``target`` is a path (opened and closed by every call: what a study does) or
    an open, writable `h5py.File` (many small runs at once).
    """

    def __init__(self, target: str | Path | h5py.File, run: str):
        self.target = target if isinstance(target, h5py.File) else Path(target)
        self.run = run

    def _open(self):
        if isinstance(self.target, h5py.File):
            return contextlib.nullcontext(self.target)
        return h5_open(self.target, "a")

    def start(
        self, attrs: Mapping[str, Any], reduced_curve=None, fields_mesh=None, extra: Mapping[str, Any] | None = None
    ) -> int:
        """Create the run (``attrs``: the `schema.RUN_ATTRS` known before solving) or reopen it
        (a resumed run keeps its first attributes and provenance); set ``extra`` attributes,
        store the reduced curve and, with ``fields_mesh = (points, cells, n_dofs)``, the membrane
        maps' mesh. Returns the number of points already stored."""
        with self._open() as f:
            new = self.run not in f
            g = f.require_group(self.run)
            if new:
                set_attrs(g, {**attrs, "n_done": 0, "provenance": provenance()})
            g.attrs["status"] = "running"
            for c in S.POINT_COLUMNS:
                if c.name not in g:
                    _extendable(g, c.name, (), c.dtype, c.unit, rows=64)
            if reduced_curve is not None:
                write_reduced_curve(g.require_group(S.REDUCED_GROUP), reduced_curve)
            if fields_mesh is not None and "fields" not in g:
                fg = g.create_group("fields")
                pts, cells, ndofs = fields_mesh
                for (name, unit, _), data in zip(S.FIELD_MESH, (pts, cells)):
                    write_dataset(fg, name, data, unit)
                for (name, unit, _), n in zip(S.FIELD_COLUMNS, (len(pts), len(pts), ndofs)):
                    _extendable(fg, name, (n,), np.float64, unit, rows=1, compression="gzip")
            set_attrs(g, extra or {})
            return self._truncate(g)

    @staticmethod
    def _truncate(g: h5py.Group) -> int:
        n = int(g.attrs.get("n_done", 0))
        for c in S.POINT_COLUMNS:
            if c.name in g and g[c.name].shape[0] != n:
                g[c.name].resize((n,))
        if "fields" in g:
            for name, _, _ in S.FIELD_COLUMNS:
                ds = g["fields"].get(name)
                if ds is not None and ds.shape[0] != n:
                    ds.resize((n, ds.shape[1]))
        if "history" in g:
            for k in list(g["history"]):
                if int(k[1:]) >= n:
                    del g["history"][k]
        return n

    def checkpoint(
        self,
        states: Iterable[tuple[float, np.ndarray]],
        point: int = -1,
        elapsed: float = 0.0,
        sequence: Iterable[float] = (),
        flow=None,
    ) -> None:
        """Replace the run's checkpoint with ``states`` = [(dp, deflection dofs), ...], the
        junction's last converged states (`CoupledJunction.solve`'s ``checkpoint``), taken while
        solving point ``point`` after ``elapsed`` s of wall time on it (see `carried_time`), in the
        pressure sub-step ``sequence`` [Pa] (its stages, the point's own pressure last; empty
        outside sub-steps; see `sequence`). ``flow``: ``(dp, {side: (drop, values)}[, x])``, the
        fluid's state at one of them (`CoupledJunction.flow_seed`; ``x`` the coupled state of an
        unsteady point's last step, whose flow it is; see `flow_seed`), or None (none kept; an
        earlier one is removed)."""
        states = list(states)
        sequence = np.asarray(list(sequence), float)
        if not states:
            return
        dp = np.array([d for d, _ in states], float)
        z = np.stack([np.asarray(z, float) for _, z in states])
        with self._open() as f:
            c = f[self.run].require_group(S.CHECKPOINT_GROUP)
            # resized and written in place: a deleted and re-created dataset leaves much of its
            # old space unused in the file (measured: 19 kB a rewrite of 4 x 5000 values)
            for (name, unit, _), d in zip(S.CHECKPOINT_COLUMNS, (dp, z)):
                ds = c.get(name)
                if ds is None or ds.shape[1:] != d.shape[1:]:
                    if ds is not None:
                        del c[name]
                    ds = _extendable(c, name, d.shape[1:], np.float64, unit, rows=4)
                ds.resize(d.shape)
                ds[...] = d
            c.attrs["point"], c.attrs["elapsed"] = int(point), float(elapsed)
            self._write_flow(c, flow)
            if S.CHECKPOINT_TRANSIENT in c:  # a new set of states: no integration in flight
                del c[S.CHECKPOINT_TRANSIENT]
            if sequence.size:
                c.attrs["sequence"] = sequence
            elif "sequence" in c.attrs:
                del c.attrs["sequence"]

    @staticmethod
    def _write_flow(c: h5py.Group, flow) -> None:
        g = c.get(S.CHECKPOINT_FLOW)
        if flow is None:
            if g is not None:
                del c[S.CHECKPOINT_FLOW]
            return
        dp, state, x = flow if len(flow) == 3 else (*flow, None)
        g = c.require_group(S.CHECKPOINT_FLOW)
        if x is None and "x" in g:
            del g["x"]
        items = list(state.items()) + ([] if x is None else [("x", (math.nan, x))])
        for side, (drop, values) in items:
            values = np.asarray(values, np.float64)
            ds = g.get(side)
            if ds is None or ds.shape != values.shape:  # same shape: rewritten in place (no lost space)
                if ds is not None:
                    del g[side]
                ds = g.create_dataset(side, shape=values.shape, dtype=np.float64)
                # velocity and pressure dofs together; x: deflection dofs, then the walls' profiles
                ds.attrs["units"] = "m, Pa" if side == "x" else "m/s, Pa"
                _describe(ds)
            ds[...] = values
            ds.attrs["drop"] = float(drop)
        g.attrs["dp"] = float(dp)

    def checkpoint_transient(self, state: Mapping[str, np.ndarray], point: int, elapsed: float) -> None:
        """Keep ``state``, the integration state of the unsteady point ``point`` in flight
        (`unsteady.integrate_unsteady`'s ``save``: ``{name: array}``, names with ``/``), after
        ``elapsed`` s of wall time on it, in the run's checkpoint (which its failed steady attempt
        wrote: `checkpoint`). Arrays are rewritten in place, resized along their first axis (the
        series grow; a deleted and re-created dataset would leave its space unused in the file);
        0-d ones are attributes. The group is complete only once its ``point`` attribute is set,
        last (`transient` reads nothing else)."""
        with self._open() as f:
            c = f[self.run].require_group(S.CHECKPOINT_GROUP)
            g = c.require_group(S.CHECKPOINT_TRANSIENT)
            g.attrs["point"] = -1  # incomplete while being written
            for name, value in state.items():
                a = np.asarray(value)
                if a.ndim == 0:
                    if name in g:
                        del g[name]
                    g.attrs[name] = a.item()
                    continue
                if name in g.attrs:
                    del g.attrs[name]
                ds = g.get(name)
                if ds is None or ds.shape[1:] != a.shape[1:] or ds.dtype != a.dtype:
                    if ds is not None:
                        del g[name]
                    ds = g.create_dataset(
                        name, shape=(0, *a.shape[1:]), maxshape=(None, *a.shape[1:]), dtype=a.dtype, fletcher32=True
                    )
                    ds.attrs["description"] = f"state of the unsteady point's integration in flight: {name}"
                ds.resize(a.shape)
                if a.size:
                    ds[...] = a
            for name in [k for k in _leaves(g) if k not in state]:
                del g[name]
            for name in [k for k in g.attrs if k != "point" and k not in state]:
                del g.attrs[name]
            c.attrs["elapsed"] = float(elapsed)
            g.attrs["point"] = int(point)

    def transient(self, point: int) -> dict | None:
        """The integration state `checkpoint_transient` kept for point ``point``, or None (none,
        another point's, or one whose writing was interrupted)."""
        with self._open() as f:
            c = self._checkpoint_of(f, point)
            g = None if c is None else c.get(S.CHECKPOINT_TRANSIENT)
            if not isinstance(g, h5py.Group) or int(g.attrs.get("point", -1)) != point:
                return None
            out = {k: np.asarray(v) for k, v in g.attrs.items() if k != "point"}
            return out | {k: np.asarray(g[k]) for k in _leaves(g)}

    def unsteady_points(self) -> list[float]:
        """The applied pressures [Pa] of the stored points that are unsteady (``unsteady`` = 1)."""
        with self._open() as f:
            g = f[self.run]
            n = int(g.attrs.get("n_done", 0))
            if not n or "unsteady" not in g:
                return []
            return [float(d) for d, u in zip(g["dp"][:n], g["unsteady"][:n]) if u]

    def flow_seed(self):
        """``(dp, {side: (drop, values)}, x)`` of the checkpoint's fluid state (`checkpoint`'s
        ``flow``; ``x`` None for a steady point's, an unsteady point's last step's coupled state
        otherwise), or None (none stored, or its dp is not one of the checkpoint's states)."""
        with self._open() as f:
            c = f[self.run].get(S.CHECKPOINT_GROUP)
            g = c.get(S.CHECKPOINT_FLOW) if isinstance(c, h5py.Group) else None
            if not isinstance(g, h5py.Group) or "dp" not in g.attrs or "dp" not in c:
                return None
            dp = float(g.attrs["dp"])
            if not np.any(np.asarray(c["dp"]) == dp):
                return None
            flows = {side: (float(g[side].attrs["drop"]), np.asarray(g[side])) for side in g if side != "x"}
            return dp, flows, (np.asarray(g["x"]) if "x" in g else None)

    def carried_time(self, point: int) -> float:
        """Wall time [s] already spent on point ``point`` before the study was killed: the
        ``elapsed`` of a checkpoint taken while solving it (0 if there is none)."""
        with self._open() as f:
            c = self._checkpoint_of(f, point)
            return 0.0 if c is None else float(c.attrs.get("elapsed", 0.0))

    def in_substeps(self, point: int, dp: float) -> bool:
        """Whether point ``point`` (at ``dp``, Pa) was killed in its pressure sub-steps: the
        checkpoint was taken while solving it and does not hold ``dp`` itself. It is written
        after a converged attempt or a failed first attempt (before the sub-steps that follow only
        such a failure), so the first attempt failed before the kill and need not be repeated
        (`CoupledJunction.solve`'s ``first_failed``)."""
        with self._open() as f:
            c = self._checkpoint_of(f, point)
            if c is None or "dp" not in c:
                return False
            return not bool(np.any(np.isclose(np.asarray(c["dp"]), dp, rtol=1e-12, atol=0.0)))

    def sequence(self, point: int) -> tuple[float, ...]:
        """The pressure sub-step sequence [Pa] point ``point`` was in when the checkpoint was taken
        while solving it (its stages, the point's pressure last), or ``()``: none recorded, or the
        checkpoint is another point's (`CoupledJunction.solve`'s ``sequence``)."""
        with self._open() as f:
            c = self._checkpoint_of(f, point)
            if c is None or "sequence" not in c.attrs:
                return ()
            return tuple(float(v) for v in np.atleast_1d(c.attrs["sequence"]))

    def _checkpoint_of(self, f: h5py.File, point: int) -> h5py.Group | None:
        """The run's checkpoint group if it was taken while solving point ``point``, else None."""
        c = f[self.run].get(S.CHECKPOINT_GROUP)
        if not isinstance(c, h5py.Group) or int(c.attrs.get("point", -1)) != point:
            return None
        return c

    def seeds(self, count: int = 4) -> list[tuple[float, np.ndarray]]:
        """(dp, deflection dofs) of the last ``count`` converged states to restart a predictor: the
        run's checkpoint (which may hold sub-steps of a point killed in flight), or in a file
        without one the last converged stored points with fields."""
        with self._open() as f:
            g = f[self.run]
            c = g.get(S.CHECKPOINT_GROUP)
            if isinstance(c, h5py.Group) and "dp" in c and "zeta_dofs" in c:
                dp, z = np.asarray(c["dp"]), np.asarray(c["zeta_dofs"])
                return [(float(d), z[i]) for i, d in enumerate(dp)][-count:]
            n = int(g.attrs.get("n_done", 0))
            if not n or "fields" not in g:
                return []
            conv = np.asarray(g["converged"][:n], bool)
            return [(float(g["dp"][i]), np.asarray(g["fields/zeta_dofs"][i])) for i in np.flatnonzero(conv)[-count:]]

    def append(
        self,
        point,
        history: Iterable = (),
        fields: Mapping[str, np.ndarray] | None = None,
        warnings: Iterable[str] = (),
        failure: str | None = None,
        note: str | None = None,
    ) -> int:
        """Add one point: ``point`` has the `schema.POINT_COLUMNS` as attributes or keys (missing
        ones are stored as NaN / 0), ``history`` records with the `schema.HISTORY_COLUMNS` as
        attributes, ``fields`` the per-point maps. ``warnings`` extend the run's list; ``failure`` /
        ``note`` say why the point failed / how it converged. Returns the point's index."""
        get = point.get if isinstance(point, Mapping) else (lambda k, d=None: getattr(point, k, d))
        history = list(history)
        with self._open() as f:
            g = f[self.run]
            n = int(g.attrs["n_done"])
            for c in S.POINT_COLUMNS:
                ds = g[c.name]
                ds.resize((n + 1,))
                ds[n] = c.cast(get(c.name, math.nan))
            if history:
                h = g.require_group("history").create_group(f"p{n:04d}")
                for c in S.HISTORY_COLUMNS:
                    write_dataset(h, c.name, np.array([getattr(r, c.name) for r in history], dtype=float), c.unit)
            if fields is not None and "fields" in g:
                for name, _, _ in S.FIELD_COLUMNS:
                    ds = g["fields"][name]
                    ds.resize((n + 1, ds.shape[1]))
                    ds[n] = fields[name]
            warnings = list(warnings)
            if warnings:
                g.attrs["warnings"] = json.dumps(json_attr(g, "warnings", []) + warnings)
            for key, msg in (("failures", failure), ("notes", note)):
                if msg:
                    d = json_attr(g, key, {})
                    d[str(n)] = msg
                    g.attrs[key] = json.dumps(d)
            c = g.get(S.CHECKPOINT_GROUP)
            if isinstance(c, h5py.Group) and int(c.attrs.get("point", -1)) == n and S.CHECKPOINT_TRANSIENT in c:
                del c[S.CHECKPOINT_TRANSIENT]  # its integration is over
            g.attrs["n_done"] = n + 1  # last: a point counts only once everything is written
        return n

    def retract_failed(self) -> int:
        """Take the run's trailing failed points back out (``--resume --retry-failed``: a resume
        then solves them again), returns how many: ``n_done`` first (a crash after it leaves the
        run as if they had never been stored), then their columns, fields, history, failure and
        note entries; a done run is running again. A failed point followed by a stored one stays
        (the points are a sweep in order; solving it again would drop the later ones). The
        checkpoint stays: its states are converged points', the predictor's seeds."""
        with self._open() as f:
            g = f[self.run]
            n = int(g.attrs.get("n_done", 0))
            conv = np.asarray(g["converged"][:n]) if "converged" in g else np.ones(n)
            k = n
            while k > 0 and not conv[k - 1]:
                k -= 1
            if k == n:
                return 0
            g.attrs["n_done"] = k
            for c in S.POINT_COLUMNS:
                if c.name in g:
                    g[c.name].resize((k,))
            if "fields" in g:
                for name, _, _ in S.FIELD_COLUMNS:
                    if name in g["fields"] and g["fields"][name].shape[0] > k:
                        g["fields"][name].resize((k, g["fields"][name].shape[1]))
            hist = g.get("history")
            for i in range(k, n):
                if isinstance(hist, h5py.Group) and f"p{i:04d}" in hist:
                    del hist[f"p{i:04d}"]
            for key in ("failures", "notes"):
                d = json_attr(g, key, {})
                if any(str(i) in d for i in range(k, n)):
                    g.attrs[key] = json.dumps({j: m for j, m in d.items() if not k <= int(j) < n})
            if g.attrs.get("status") == "done":
                g.attrs["status"] = "running"
            return n - k

    def finish(self, **attrs) -> None:
        """Mark the run done (and set ``attrs``)."""
        with self._open() as f:
            g = f[self.run]
            set_attrs(g, attrs)
            g.attrs["status"] = "done"


# ------------------------------------------------------------------------------------------------
# moving runs between files (MPI part files)
# ------------------------------------------------------------------------------------------------
def _leaves(g: h5py.Group) -> list[str]:
    """The paths of the datasets under ``g``, relative to it."""
    out = []
    g.visititems(lambda name, obj: out.append(name) if isinstance(obj, h5py.Dataset) else None)
    return out


def copy_run(src: h5py.File, dst: h5py.File, run: str) -> None:
    """Copy the run group ``run`` of ``src`` into ``dst``, replacing a copy already there.

    Object by object (groups, datasets with their filters, attributes with their types), not by
    ``H5Ocopy`` (``Group.copy``): HDF5 1.10.8 crashes (segmentation fault) copying a group whose
    attributes are in dense storage (more than 8, in the `LIBVER` format), as every run group's are.
    """
    if run in dst:
        del dst[run]
    parent, name = run.rsplit("/", 1)
    _copy_tree(src[run], dst.require_group(parent), name)


def _copy_attrs(src, dst) -> None:
    for key in src.attrs:
        dst.attrs.create(key, src.attrs[key], dtype=src.attrs.get_id(key).dtype)


def _copy_tree(obj, parent: h5py.Group, name: str) -> None:
    if isinstance(obj, h5py.Group):
        g = parent.create_group(name)
        _copy_attrs(obj, g)
        for key in obj:
            _copy_tree(obj[key], g, key)
        return
    filters = {}
    if obj.chunks is not None:
        filters = dict(
            chunks=obj.chunks,
            maxshape=obj.maxshape,
            compression=obj.compression,
            compression_opts=obj.compression_opts,
            shuffle=obj.shuffle,
            fletcher32=obj.fletcher32,
        )
    d = parent.create_dataset(name, data=obj[()], dtype=obj.dtype, **filters)
    _copy_attrs(obj, d)


def merge_runs(out: str | Path, parts: Iterable[str | Path], delete: bool = True) -> None:
    """Copy every run group of the files ``parts`` into ``out`` (replacing older copies)."""
    parts = [Path(p) for p in parts]
    if not parts:
        return
    with h5_open(out, "a") as f:
        for part in parts:
            with h5py.File(part, "r") as pf:
                runs = []
                pf.visititems(lambda name, obj: runs.append(name) if S.is_run(obj) else None)
                for run in runs:
                    copy_run(pf, f, run)
    if delete:
        for part in parts:
            part.unlink()


# ------------------------------------------------------------------------------------------------
# analyses stored beside the runs
# ------------------------------------------------------------------------------------------------
def write_calibration(path: str | Path, fits, residual_text: str, uncertainty_text: str) -> list[str]:
    """Store fits under ``/calibration/<run>/<key>``, replacing any older calibration of each run.

    ``fits``: objects with ``run`` (path without ``runs/``), ``method`` (and ``key``, the group name,
    default the method), ``as_dict(arrays=False)``
    and the arrays ``dp``, ``Q``, ``Q_fit``, ``used``. The groups carry ``run_fidelity``, never
    ``fidelity``, so run scanners skip them.
    """
    prov = json.dumps(provenance())
    written = []
    with h5_open(path, "a") as f:
        root = f.require_group(S.CALIBRATION)
        root.attrs["residual_definition"] = residual_text
        root.attrs["uncertainty"] = uncertainty_text
        root.attrs["layout"] = "calibration/<scene_id>/<knot>/<fidelity>_L<level>/<method>"
        for run in dict.fromkeys(fit.run for fit in fits):
            gpath = f"{S.CALIBRATION}/{run}"
            if gpath in f:
                del f[gpath]
            rg = f.require_group(gpath)
            rg.attrs["run"] = f"{S.RUNS}/{run}"
            rg.attrs["provenance"] = prov
            for fit in (x for x in fits if x.run == run):
                g = rg.create_group(getattr(fit, "key", fit.method))
                d = fit.as_dict(arrays=False)
                d["run_fidelity"] = d.pop("fidelity")
                d["run_level"] = d.pop("level")
                d.update(
                    run=f"{S.RUNS}/{run}",
                    residual_definition=residual_text,
                    uncertainty=uncertainty_text,
                    provenance=prov,
                )
                set_attrs(g, d)
                for k, u in (
                    ("L_eff", "m"),
                    ("dp_I", "Pa"),
                    ("sigma_L_eff", "m"),
                    ("sigma_dp_I", "Pa"),
                    ("L_eff_paper", "m"),
                    ("dp_I_paper", "Pa"),
                    ("residual", "1"),
                    ("residual_max", "1"),
                    ("correlation", "1"),
                    ("wall_time", "s"),
                ):
                    g.attrs[f"{k}_units"] = u
                write_dataset(g, "dp", fit.dp, "Pa")
                write_dataset(g, "Q", fit.Q, "m^3/s")
                write_dataset(g, "Q_fit", fit.Q_fit, "m^3/s")
                write_dataset(g, "used", np.asarray(fit.used).astype(np.int8), "1")
                used = np.asarray(fit.used, bool)
                scale = np.max(np.abs(fit.Q[used])) if used.any() else math.nan
                write_dataset(g, "residual", np.where(used, (fit.Q_fit - fit.Q) / scale, math.nan), "1")
                written.append(g.name)
    return written


def write_tradeoff(
    path: str | Path,
    rows,
    refs: Mapping[str, Mapping],
    method: str,
    ref_columns: Iterable[tuple[str, str]],
    row_columns: Iterable[tuple[str, str]],
) -> None:
    """Store a trade-off analysis under ``/tradeoff/<shape>/`` (replacing an older one).

    ``refs[shape]``: the reference arrays named in ``ref_columns`` (name, unit) and ``levels``;
    ``rows``: objects with ``shape``, ``rung`` and the attributes named in ``row_columns``.
    """
    rows = list(rows)
    with h5_open(path, "a") as f:
        if S.TRADEOFF in f:
            del f[S.TRADEOFF]
        top = f.create_group(S.TRADEOFF)
        top.attrs["method"] = method
        top.attrs["provenance"] = json.dumps(provenance())
        for shape, ref in refs.items():
            g = top.create_group(shape)
            sel = [r for r in rows if r.shape == shape]
            set_attrs(g, {k: v for k, v in ref.items() if not isinstance(v, (list, np.ndarray)) or k == "levels"})
            for name, unit in ref_columns:
                write_dataset(g, name, np.asarray(ref[name]), unit)
            _describe(g.create_dataset("rung", data=np.array([r.rung for r in sel], dtype=h5py.string_dtype())))
            for name, unit in row_columns:
                write_dataset(g, name, np.array([getattr(r, name) for r in sel]), unit)
