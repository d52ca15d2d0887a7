"""HDF5 results store (DESIGN.md §5): plain groups, datasets with ``units``, string attributes.

Layout::

    /                               format, format_version, created, provenance (JSON text)
    /runs/<scene>/<knot>/<fidelity>[_L<level>]/
        attrs: scene (TOML text), knot, category, fidelity, level, status, ...
        dp, Q, ... (one dataset per swept quantity, attribute ``units``)
        reduced/dp, reduced/Q   the reduced-model curve of the same scene
        history/...             per-point convergence histories (coupled fidelities)

Readable with plain h5py / h5ls; nothing is pickled. Writers flush after every point so a
killed run keeps what it had computed.
"""
from __future__ import annotations

import datetime as _dt
import getpass
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any, Mapping

import h5py
import numpy as np

from . import __version__
from .errors import InputError

FORMAT = "fsi-knot-results"
FORMAT_VERSION = 1

UNITS = {"dp": "Pa", "Q": "m^3/s", "dp_m": "Pa", "R_j": "Pa s/m^3", "dp_m_mean": "Pa",
         "zeta_max": "m", "zeta_center": "m", "R_upper": "Pa s/m^3", "R_lower": "Pa s/m^3",
         "coupling_iterations": "1", "converged": "1", "wall_time": "s", "residual": "1"}


def git_revision() -> str:
    """Short git revision of the source tree (with '-dirty'), or 'unknown'."""
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return (rev + ("-dirty" if dirty else "")) if rev else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance() -> dict[str, str]:
    """Package version, git revision, numerical-stack versions, time and machine."""
    import importlib.metadata as md
    info = {"fsi_knot": __version__, "git_revision": git_revision(),
            "time": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "machine": platform.node(), "platform": platform.platform(), "python": sys.version.split()[0],
            "user": getpass.getuser() if hasattr(os, "getuid") else "", "numpy": np.__version__,
            "h5py": h5py.__version__}
    for dist, key in (("fenics-dolfinx", "dolfinx"), ("petsc4py", "petsc4py")):
        try:
            info[key] = md.version(dist)
        except md.PackageNotFoundError:
            info[key] = "not installed"
    if "gmsh" in sys.modules:
        info["gmsh"] = getattr(sys.modules["gmsh"], "__version__", "?")
    return info


def open_store(path: str | Path, force: bool = False, append: bool = False) -> h5py.File:
    """Open a results file for writing.

    A new file is created; an existing one is refused unless ``force`` (overwrite) or ``append``.
    """
    p = Path(path)
    if p.exists() and not (force or append):
        raise InputError(f"{p} exists: use --force to overwrite it (or --resume to continue it)")
    p.parent.mkdir(parents=True, exist_ok=True)
    if p.exists() and append:
        f = h5py.File(p, "a")
        if f.attrs.get("format") != FORMAT:
            f.close()
            raise InputError(f"{p} is not an fsi-knot results file")
        return f
    f = h5py.File(p, "w")
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    f.attrs["provenance"] = json.dumps(provenance())
    return f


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


def json_attr(group: h5py.Group, name: str, default: dict | list) -> dict | list:
    """Read back an attribute that `set_attrs` wrote as JSON text; ``default`` (a dict or a list)
    when it is missing, empty, unparsable, or of another type."""
    v = group.attrs.get(name, "")
    if isinstance(v, bytes):
        v = v.decode()
    try:
        d = json.loads(v) if isinstance(v, str) and v else default
    except ValueError:
        return default
    return d if isinstance(d, type(default)) else default


def write_dataset(group: h5py.Group, name: str, data, units: str | None = None) -> h5py.Dataset:
    """(Re)write a dataset with its ``units`` attribute (default from `UNITS`)."""
    if name in group:
        del group[name]
    ds = group.create_dataset(name, data=np.asarray(data))
    ds.attrs["units"] = units if units is not None else UNITS.get(name, "1")
    return ds


def knot_key(knot: str) -> str:
    """HDF5-friendly name of a knot: '[1342]' -> 'k1342'."""
    return "k" + "".join(c for c in str(knot) if c.isalnum() or c == "_")


def write_reduced_curve(group: h5py.Group, curve, network=None) -> None:
    """Store a `ReducedCurve` (and per-junction transmural pressures) in ``group`` (attribute model="reduced")."""
    set_attrs(group, {"knot": curve.knot, "category": curve.category, "model": "reduced",
                      "Q_limit": curve.Q_limit, "Q_at_dp_max": curve.Q_at_dp_max, "dp_max": curve.dp_max,
                      "dp_actuation": curve.dp_actuation, "R_linear": curve.R_linear})
    for k, u in (("Q_limit", "m^3/s"), ("Q_at_dp_max", "m^3/s"), ("dp_max", "Pa"), ("dp_actuation", "Pa"),
                 ("R_linear", "Pa s/m^3")):
        group.attrs[f"{k}_units"] = u
    write_dataset(group, "dp", curve.dp)
    write_dataset(group, "Q", curve.Q)
    if network is not None:
        write_dataset(group, "dp_m", network.transmural(curve.Q))
        write_dataset(group, "R_j", network.junction_resistances(curve.Q))
