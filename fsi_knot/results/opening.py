"""Opening results files and checking them for damage (layout: `fsi_knot.results.schema`,
``docs/results.md``); `fsi_knot.results.reader` re-exports these.

Damaged files: `check_integrity` reads the whole file in a child process with a time limit (some
damage makes the HDF5 library loop forever in a read that no signal interrupts); the commands call
it once before they read a file. A read that fails later anyway (`reading`) is an `InputError`
saying the file is damaged, not a traceback.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from ..core.errors import InputError
from . import schema as S
from .runs import as_text


def open_results(path: str | Path) -> h5py.File:
    """Open a results file read-only; `InputError` if it is missing, not HDF5 or not an fsi-knot file."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"results file {str(p)!r} does not exist")
    if p.is_dir():
        raise InputError(f"{str(p)!r} is a directory, not a results file")
    try:
        f = h5py.File(p, "r", locking=False)
    except TypeError:  # h5py without the locking keyword
        f = _open_plain(p)
    except OSError as exc:
        raise InputError(f"{str(p)!r} is not a readable HDF5 file ({_short(exc)})") from None
    try:
        fmt = as_text(f.attrs.get("format", ""))
    except (OSError, RuntimeError, KeyError) as exc:
        f.close()
        raise damaged(p, exc, "/") from None
    if fmt != S.FORMAT:
        f.close()
        owner = S.part_owner(p)
        if owner is not None:
            raise InputError(
                f"{str(p)!r} is the part file of rank {owner[1]} of a study under MPI (running, or killed): "
                f"its runs join {str(owner[0])!r} when the study ends or is resumed (--resume)"
            )
        raise InputError(f"{str(p)!r} is not an fsi-knot results file (no format={S.FORMAT!r} attribute)")
    return f


def check_results_file(path: str | Path) -> None:
    """`InputError` unless ``path`` is a readable fsi-knot results file."""
    open_results(path).close()


def _open_plain(p: Path) -> h5py.File:
    try:
        return h5py.File(p, "r")
    except OSError as exc:
        raise InputError(f"{str(p)!r} is not a readable HDF5 file ({_short(exc)})") from None


def _short(exc: Exception) -> str:
    text = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)  # KeyError's str() is a repr
    return text.splitlines()[0][:120] if text.strip() else type(exc).__name__


# ------------------------------------------------------------------------------------------------
# damaged files
# ------------------------------------------------------------------------------------------------
#: time limit of `check_integrity`: this many seconds plus the file size at `CHECK_RATE` bytes/s
CHECK_BASE_TIME = 10.0
CHECK_RATE = 20e6
_BLOCK = 16 << 20  # bytes per dataset read of the walk


def damaged(path: str | Path, exc: Exception | str, where: str = "") -> InputError:
    """The `InputError` of a results file that cannot be read (``exc``: why; ``where``: the object)."""
    why = exc if isinstance(exc, str) else _short(exc)
    at = f" at {where}" if where and where != "/" else ""
    return InputError(f"results file {str(path)!r} is damaged ({why}{at}): restore it from a copy or re-run the study")


def _from_h5py(exc: BaseException) -> bool:
    """Whether ``exc`` was raised inside h5py (an HDF5 call failed), not in our code."""
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is not None and "h5py" in tb.tb_frame.f_code.co_filename


@contextlib.contextmanager
def reading(path: str | Path):
    """Turn an HDF5 failure inside the block (an OSError or RuntimeError raised in h5py) into `damaged`
    (an `InputError`; a refusal of the system, such as a lock or permissions, into a plain one); any
    other exception passes (h5py's KeyError for a missing object is a programming error here)."""
    try:
        yield
    except (OSError, RuntimeError) as exc:
        if not _from_h5py(exc):
            raise
        if "errno" in str(exc):  # the system refused (permissions, a lock, a full disk): not damage
            raise InputError(f"results file {str(path)!r}: {_short(exc)}") from None
        raise damaged(path, exc) from None


def check_integrity(path: str | Path, timeout: float | None = None) -> None:
    """`InputError` unless ``path`` is a readable fsi-knot results file that reads to the end.

    Reads every group, attribute and dataset of the file in a child process, which is killed after
    ``timeout`` seconds (default `CHECK_BASE_TIME` plus the size at `CHECK_RATE`): damaged HDF5
    metadata can make the library loop forever, uninterruptibly. Before that, the global heap
    collections (where string attributes live; they have no checksum) are checked for the damage
    that makes HDF5 1.10 loop. A file that changes while it is checked (a study writing it) is
    checked again. Call it once per command, before the file is opened (`open_results` does not).
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"results file {str(p)!r} does not exist")
    if p.is_dir():
        raise InputError(f"{str(p)!r} is a directory, not a results file")
    for attempt in range(3):
        before = _stamp(p)
        try:
            _check_heaps(p)
            _check_in_child(p, timeout)
            return
        except InputError:
            if attempt == 2 or _stamp(p) == before:
                raise
        time.sleep(0.2)


def _stamp(p: Path) -> tuple[int, int]:
    st = p.stat()
    return st.st_size, st.st_mtime_ns


def _check_heaps(p: Path) -> None:
    """`damaged` if a global heap collection ("GCOL", format version 1) does not parse to its end.

    HDF5 1.10 loops forever on a collection whose objects were zeroed (an object of index 0 and size
    0 never advances its parser); this check finds that without the library. An intact collection is
    a sequence of objects (index, references, reserved, size: 16 bytes; data padded to 8 bytes)
    ending with the free-space object (index 0) that reaches exactly to its end. The objects are the
    writer's variable-length strings, which never hold a NUL byte: one that does was zeroed in part
    (HDF5 would return it cut short, silently).
    """
    size = p.stat().st_size
    if size < 16:
        return
    with open(p, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as m:
        i = m.find(b"GCOL")
        while i >= 0:
            head = m[i : i + 16]
            n = struct.unpack_from("<Q", head, 8)[0] if len(head) == 16 else 0
            # a collection header: version 1, reserved bytes zero, at least 4 KiB inside the file
            if head[4:8] == b"\x01\x00\x00\x00" and 4096 <= n <= size - i:
                _check_collection(p, m, i, i + n)
            i = m.find(b"GCOL", i + 4)


def _check_collection(p: Path, m, start: int, end: int) -> None:
    q = start + 16
    while q + 16 <= end:
        index, _refs, _reserved, size = struct.unpack_from("<HHIQ", m, q)
        if index == 0:  # the free space: the last object
            if q + size != end:
                raise damaged(p, f"global heap collection at byte {start} is inconsistent")
            return
        if q + 16 + size > end:
            break
        if m.find(b"\x00", q + 16, q + 16 + size) >= 0:  # the writer's strings never hold NUL: zeroed text
            raise damaged(p, f"a string in the global heap collection at byte {start} holds NUL bytes")
        q += 16 + (size + 7) // 8 * 8
    if q > end:
        raise damaged(p, f"global heap collection at byte {start} is inconsistent")


def _check_in_child(p: Path, timeout: float | None) -> None:
    if timeout is None:
        timeout = CHECK_BASE_TIME + p.stat().st_size / CHECK_RATE
    root = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
    code = "import sys; from fsi_knot.results.opening import walk_file; sys.exit(walk_file(sys.argv[1]))"
    try:
        r = subprocess.run(
            [sys.executable, "-c", code, str(p)],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        raise damaged(p, f"reading it did not finish within {timeout:.0f} s: HDF5 loops on damaged metadata") from None
    if r.returncode == 0:
        return
    lines = r.stderr.strip().splitlines()
    if lines and r.returncode in (1, 2):
        last = lines[-1]
    else:
        last = f"the HDF5 library crashed reading it (status {r.returncode})"
    if r.returncode == 2:  # the message of open_results (not HDF5, not an fsi-knot file, damaged root)
        raise InputError(last)
    raise damaged(p, last)


def walk_file(path: str) -> int:
    """Read every group, attribute and dataset of a results file (the child of `check_integrity`).

    Returns 0 if everything reads; else prints one line on stderr and returns 2 (`open_results`
    refused the file: its message) or 1 (an object does not read: what failed, where). Uses h5py's
    low-level calls (three times faster than its mappings on a file of many runs), link by link.
    """
    from h5py import h5a, h5d, h5g, h5o, h5s

    try:
        f = open_results(path)
    except InputError as exc:
        print(exc, file=sys.stderr)
        return 2
    where = "/"

    def visit(oid, path: str, depth: int) -> None:
        nonlocal where
        where = path or "/"
        keys = []
        h5a.iterate(oid, lambda key, info=None: keys.append(key))  # reading inside the callback can
        for key in keys:  # crash h5py on damaged attribute storage: the names first
            a = h5a.open(oid, key)
            if a.get_space().get_simple_extent_type() != h5s.NULL:
                a.read(np.empty(a.shape, dtype=a.dtype))
        if isinstance(oid, h5g.GroupID):
            if depth > 64:
                raise RuntimeError("groups nested more than 64 deep (a link cycle)")
            for name in list(oid):  # links by name (H5Ovisit crashes on some damaged files)
                where = child = f"{path}/{name.decode(errors='replace')}"
                visit(h5o.open(oid, name), child, depth + 1)
        elif isinstance(oid, h5d.DatasetID):
            space = oid.get_space()
            if space.get_simple_extent_type() == h5s.NULL or space.get_simple_extent_npoints() == 0:
                return
            if space.get_simple_extent_npoints() * oid.dtype.itemsize <= _BLOCK or not space.shape:
                oid.read(h5s.ALL, h5s.ALL, np.empty(space.shape, dtype=oid.dtype))
            else:  # large: in blocks of rows
                ds = h5py.Dataset(oid)
                step = max(1, _BLOCK * ds.shape[0] // (ds.size * ds.dtype.itemsize))
                for i in range(0, ds.shape[0], step):
                    ds[i : i + step]

    try:
        with f:
            visit(f.id, "", 0)
    except Exception as exc:  # any failure to read an object of the file means damage here
        print(f"{_short(exc)} at {where}", file=sys.stderr)
        return 1
    return 0
