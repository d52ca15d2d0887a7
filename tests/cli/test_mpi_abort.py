"""An unexpected error on one rank of an MPI run aborts every rank (fsi_knot/cli/__init__.py).

A study under ``mpirun -n 2`` whose rank 0 raised (a ValueError in a channel's step) left rank 1
waiting in a collective call, both busy for an hour, until killed by hand. Here a command that
raises on rank 0 while rank 1 waits at a barrier must end, with a nonzero status and the error
printed, within the timeout (before the fix it never ended).
"""

import subprocess

import pytest
from conftest import run_under_mpirun

SCRIPT = """
import sys
from mpi4py import MPI
import fsi_knot.cli as cli

def boom(args):
    if MPI.COMM_WORLD.rank == 0:
        raise RuntimeError("a bug on rank 0")
    MPI.COMM_WORLD.barrier()
    return 0

build = cli.build_parser

def patched():
    p = build()
    p.commands["scenes"].set_defaults(func=boom)
    return p

cli.build_parser = patched
sys.exit(cli.main(["scenes"]))
"""


def test_an_error_on_one_rank_aborts_the_mpi_run(tmp_path):
    script = tmp_path / "boom.py"
    script.write_text(SCRIPT)
    try:
        run = run_under_mpirun(script, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("the other rank kept waiting: the run did not end within 60 s")
    assert run.returncode != 0
    assert "a bug on rank 0" in run.stderr + run.stdout
