"""Shared fixtures: the shipped scenes, a scene factory, one small stored study, PETSc clean-up.

Tests are grouped by layer (tests/<layer>/, as in docs/architecture.md); `slow` marks the long
ones (``make test-slow``), `fem` the ones that need the FEniCSx stack.
"""

from __future__ import annotations

import dataclasses
import gc
import sys

import pytest

from fsi_knot.core.params import Membrane, Numerics
from fsi_knot.core.resources import shipped_scenes
from fsi_knot.core.scene import Scene, load_scene


def paper_scene(shape: str = "conforming", membrane: Membrane | None = None, **numerics) -> Scene:
    """The paper's [12] scene of ``shape``, with another membrane and ``[numerics]`` values if given."""
    sc = Scene.paper(shape)
    if membrane is not None:
        sc = sc.replace(device=dataclasses.replace(sc.device, membrane=membrane))
    return sc.replace(numerics=dataclasses.replace(Numerics(), **numerics)) if numerics else sc


def run_under_mpirun(script, timeout: float, ranks: int = 2, path=()):
    """Run the Python file ``script`` under ``mpirun -n ranks --oversubscribe`` (as root, the
    repository, tests/ and the folders ``path`` importable, from the repository's root); the
    `subprocess.run` result (``subprocess.TimeoutExpired`` after ``timeout`` seconds). Skips the
    test without mpirun."""
    import os
    import shutil
    import subprocess
    from pathlib import Path

    mpirun = shutil.which("mpirun")
    if mpirun is None:
        pytest.skip("mpirun not found")
    root = Path(__file__).resolve().parents[1]
    env = dict(
        os.environ,
        OMPI_ALLOW_RUN_AS_ROOT="1",
        OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
        PYTHONPATH=os.pathsep.join([str(root), str(root / "tests"), *map(str, path), os.environ.get("PYTHONPATH", "")]),
    )
    return subprocess.run(
        [mpirun, "-n", str(ranks), "--oversubscribe", sys.executable, str(script)],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def run_study_serial_and_mpi(study, tmp_path, ranks: int = 2):
    """Run the study file ``study`` once serially (in process) and once under ``mpirun -n ranks``
    (``fsi-knot study``); returns the two output paths (serial, parallel). Fails the test if the
    MPI run fails."""
    import os
    import subprocess

    from fsi_knot.study.runner import run_study
    from fsi_knot.study.spec import load_study

    serial, par = tmp_path / "s.h5", tmp_path / "p.h5"
    run_study(load_study(study), serial, progress=False)
    env = {
        **os.environ,
        "OMPI_ALLOW_RUN_AS_ROOT": "1",
        "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
        "OPENBLAS_NUM_THREADS": "1",
    }
    r = subprocess.run(
        [
            "mpirun",
            "-n",
            str(ranks),
            "--oversubscribe",
            sys.executable,
            "-m",
            "fsi_knot",
            "study",
            str(study),
            "-o",
            str(par),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=900,
        env=env,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return serial, par


def assert_mirrored_load_pair(rp, rm) -> None:
    """Membrane results at loads +q and -q (any law): the deflection flips, the in-plane motion
    does not (the reflection zeta -> -zeta maps the problem onto itself)."""
    import numpy as np

    assert rp.converged and rm.converged and rp.center_deflection > 0
    assert rm.center_deflection == pytest.approx(-rp.center_deflection, rel=1e-8)
    assert np.allclose(rm.zeta.x.array, -rp.zeta.x.array, atol=1e-8 * rp.max_abs_deflection)
    assert np.allclose(rm.u.x.array, rp.u.x.array, atol=1e-7 * np.max(np.abs(rp.u.x.array)))


def assert_square_symmetry(solver, result, side: float) -> None:
    """A square window of ``side`` (m) under uniform load: the deflection at 40 random points equals
    that at their images under the 8 symmetries of the square; the maximum is at the centre."""
    import numpy as np

    p = np.random.default_rng(3).uniform(-side / 2, side / 2, (40, 2))
    z = solver.deflection_at(p)
    tol = 1e-7 * result.max_abs_deflection
    for image in (p[:, ::-1], p * [-1, 1], p * [1, -1], -p[:, ::-1]):
        assert np.allclose(solver.deflection_at(image), z, atol=tol)
    assert result.max_deflection == pytest.approx(result.center_deflection, rel=1e-10)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """Under ``pytest -n`` (`make test`), send each test module to one worker: the modules' shared
    fixtures (a stored study, a junction, compliant-wall tables) are then built once, not once
    per worker that gets one of their tests."""
    from xdist.scheduler import LoadScopeScheduling

    return LoadScopeScheduling(config, log)


@pytest.fixture(scope="session")
def make_scene():
    """`paper_scene`: ``make_scene("rectangular", Membrane(E=2e5), fidelity="stokes", level=1)``."""
    return paper_scene


@pytest.fixture(scope="session")
def shipped():
    """{name: Scene} of the scenes shipped in fsi_knot/data/scenes."""
    return {name: load_scene(name) for name in shipped_scenes()}


@pytest.fixture(scope="session")
def lubrication_study(tmp_path_factory):
    """A small stored study (reduced + lubrication level 0 of the paper's conforming [12], 5 points to
    20 kPa, no fields; about 5 s): the path of its results file. Copy it before changing it."""
    pytest.importorskip("fsi_knot.fem.compat")
    from fsi_knot.study.runner import run_study
    from fsi_knot.study.spec import load_study

    d = tmp_path_factory.mktemp("lubrication_study")
    (d / "study.toml").write_text(
        '[study]\nname = "cal"\nscenes = ["paper_conforming"]\n'
        'fidelities = ["reduced", "lubrication"]\nlevels = [0]\nfields = false\n'
        '[pressure]\nmin = 0\nmax = "20 kPa"\npoints = 5\n'
    )
    out = d / "r.h5"
    run_study(load_study(d / "study.toml"), out, progress=False)
    return out


@pytest.fixture(autouse=True, scope="module")
def _free_petsc_objects():
    """After each test module: collect the Python wrappers and destroy their PETSc objects
    (petsc4py 3.18 frees nothing when a wrapper goes; see fsi_knot.fem.compat.free_petsc_garbage)."""
    yield
    if "fsi_knot.fem.compat" in sys.modules:
        from fsi_knot.fem.compat import MPI, free_petsc_garbage

        gc.collect()
        free_petsc_garbage(MPI.COMM_WORLD)
        free_petsc_garbage(MPI.COMM_SELF)
