"""Sharing a study's runs out over MPI ranks.

Whole runs are the unit of work: each rank solves its runs on its own communicator
(``COMM_SELF``) and writes them to a part file ``<out>.part<rank>``; rank 0 merges the parts into
the results file afterwards (and before a resumed study starts), so the file equals the serial
one. Runs are balanced greedily by their estimated cost (`RunSpec.cost`), largest first.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Sequence

import h5py
import numpy as np

from ..results.schema import part_files
from ..results.writer import copy_run, h5_open, merge_runs
from .spec import RunSpec


def share_out(runs: Sequence[RunSpec], size: int, order: Sequence[RunSpec] | None = None) -> list[list[RunSpec]]:
    """Runs of each of ``size`` ranks: the largest runs first, each to the least loaded rank; within
    a rank, in the order of ``order`` (default: ``runs``)."""
    load = [0.0] * size
    out: list[list[RunSpec]] = [[] for _ in range(size)]
    for s in sorted(runs, key=lambda s: -s.cost):
        r = int(np.argmin(load))
        load[r] += s.cost
        out[r].append(s)
    order = list(order if order is not None else runs)
    return [sorted(mine, key=order.index) for mine in out]


def idle_barrier(comm, poll: float = 0.5) -> None:
    """A barrier that sleeps while it waits: Open MPI's blocking barrier polls at full speed, so a
    rank that finished its runs early took a core from the ranks still solving (measured: a
    whole core for an hour of a study's last run)."""
    if comm.size == 1:
        return
    req = comm.Ibarrier()
    while not req.Test():
        time.sleep(poll)


def clear_parts(out: Path) -> None:
    """Delete left-over part files of ``out`` (a fresh study)."""
    for part in part_files(out):
        part.unlink()


def merge_parts(out: Path) -> None:
    """Merge every part file of ``out`` into it and delete them."""
    merge_runs(out, part_files(out))


def continue_in_part(out: Path, part: Path, runs: Sequence[RunSpec]) -> None:
    """Copy the partial runs among ``runs`` from ``out`` into ``part`` (a resumed study continues them there)."""
    with h5_open(part, "a") as pf, h5py.File(out, "r") as f:
        for s in runs:
            if s.path in f and s.path not in pf:
                copy_run(f, pf, s.path)
