"""Batch studies: layout, crash/resume, early validation, MPI equality."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import run_study_serial_and_mpi

from fsi_knot.core.errors import InputError
from fsi_knot.results.reader import run_status
from fsi_knot.results.schema import POINT_NAMES as POINT_FIELDS
from fsi_knot.study.runner import run_study
from fsi_knot.study.spec import load_study

STUDIES = os.path.join(os.path.dirname(__file__), "..", "studies")
FSI = [sys.executable, "-m", "fsi_knot"]


def study_file(
    tmp_path, fidelities='["reduced", "lubrication"]', points=7, extra="", scenes=("conforming", "rectangular")
):
    p = tmp_path / "st.toml"
    names = ", ".join(f'"paper_{s}.toml"' for s in scenes)
    p.write_text(f"""
[study]
name = "t"
scenes = [{names}]
fidelities = {fidelities}
levels = [0]
[pressure]
min = 0
max = "40 kPa"
points = {points}
{extra}
""")
    return p


@pytest.fixture(scope="module")
def three_points(tmp_path_factory):
    """One stored study shared by the tests that read or damage a finished one (copy it first):
    reduced and lubrication L0 of both paper scenes at 0, 20, 40 kPa, with fields. (study file,
    results file)."""
    pytest.importorskip("fsi_knot.fem.compat")
    d = tmp_path_factory.mktemp("three_points")
    p = study_file(d, points=3)
    out = d / "r.h5"
    run_study(load_study(p), out, progress=False)
    return p, out


def copy_of(three_points, tmp_path):
    """A copy of the shared study's results beside its study file: (study file, results file)."""
    import shutil

    p, out = three_points
    return p, Path(shutil.copy(out, tmp_path / "r.h5"))


def runs_of(path):
    out = {}
    with h5py.File(path, "r") as f:

        def visit(name, obj):
            if isinstance(obj, h5py.Group) and "fidelity" in obj.attrs:
                out[name] = {k: obj[k][:] for k in POINT_FIELDS} | {
                    "_n": int(obj.attrs["n_done"]),
                    "_status": obj.attrs["status"],
                    "_hist": len(obj["history"]) if "history" in obj else 0,
                }

        f.visititems(visit)
    return out


def test_study_validation_and_grid(tmp_path):
    s = load_study(study_file(tmp_path, extra='[grid]\n"membrane.E" = ["0.6 MPa", "1.2 MPa"]\n'))
    assert len(s.runs) == 2 * 2 * 2
    paths = {r.path for r in s.runs}
    assert "runs/paper_conforming__membrane.E=600000/k12/lubrication_L0" in paths
    assert {r.scene.device.membrane.E for r in s.runs} == {6e5, 1.2e6}


def test_max_level_limits_a_fidelity_to_its_lower_levels(tmp_path):
    p = study_file(tmp_path, fidelities='["lubrication", "stokes"]')
    p.write_text(p.read_text().replace("levels = [0]", "levels = [0, 1, 2]\nmax_level = {stokes = 1}"))
    paths = {r.path for r in load_study(p).runs}
    assert len(paths) == 2 * (3 + 2)
    assert "runs/paper_rectangular/k12/stokes_L1" in paths and "runs/paper_rectangular/k12/lubrication_L2" in paths
    assert not any(x.endswith("stokes_L2") for x in paths)
    for bad, message in (("{stokes = 9}", "study.max_level.stokes = 9"), ("{reduced = 1}", "not one of")):
        p.write_text(p.read_text().replace("max_level = {stokes = 1}", f"max_level = {bad}"))
        with pytest.raises(InputError, match=message):
            load_study(p)
        p.write_text(p.read_text().replace(f"max_level = {bad}", "max_level = {stokes = 1}"))


@pytest.mark.parametrize(
    "extra, message",
    [
        ('[grid]\n"membrane.colour" = [1]\n', "no field 'colour'"),
        ('[grid]\n"membrane.E" = ["-1 MPa"]\n', "membrane.E = -1e+06 Pa"),
        ("[numerics]\nlevel = 99\n", "numerics.level = 99"),
        ('[pressure]\nmax = "4 m"\n', "pressure.max"),
        ("[bogus]\n", "unknown key 'bogus'"),
    ],
)
def test_bad_study_fails_before_any_work_and_keeps_results(tmp_path, extra, message):
    out = tmp_path / "r.h5"
    out.write_bytes(b"precious")
    p = (
        study_file(tmp_path, extra=extra)
        if not extra.startswith("[pressure]")
        else study_file(tmp_path).with_name("st.toml")
    )
    if extra.startswith("[pressure]"):
        p.write_text(p.read_text().replace('max = "40 kPa"', 'max = "4 m"'))
    r = subprocess.run([*FSI, "study", str(p), "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert out.read_bytes() == b"precious"


def test_existing_file_needs_force_or_resume(tmp_path):
    out = tmp_path / "r.h5"
    out.write_bytes(b"precious")
    r = subprocess.run(
        [*FSI, "study", str(study_file(tmp_path)), "-o", str(out)], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2 and "--force" in r.stderr and out.read_bytes() == b"precious"


@pytest.mark.fem
def test_layout_is_documented_and_h5ls_readable(three_points):
    _, out = three_points
    with h5py.File(out) as f:
        assert f.attrs["format"] == "fsi-knot-results" and "scenes" in f.attrs["study"]
        g = f["runs/paper_rectangular/k12/lubrication_L0"]
        assert g.attrs["status"] == "done" and g.attrs["n_done"] == 3 and g.attrs["level"] == 0
        assert "rectangular" in g.attrs["scene"] and json.loads(g.attrs["provenance"])["git_revision"]
        for k in POINT_FIELDS:
            assert g[k].shape == (3,) and "units" in g[k].attrs
        assert g["Q"].attrs["units"] == "m^3/s" and g["reduced/Q"].shape == (3,)
        assert len(g["history"]) == 3 and g["fields/zeta"].shape[0] == 3
    ls = subprocess.run(["h5ls", "-r", str(out)], capture_output=True, text=True).stdout
    assert "/runs/paper_conforming/k12/reduced/Q" in ls and "lubrication_L0/history/p0002" in ls


@pytest.mark.fem
def test_kill_and_resume_equals_uninterrupted(three_points, tmp_path):
    """The shared 3-point study run again by the command line, killed hard after the first
    converged point of its first FEM run, and resumed: the same file as the uninterrupted run."""
    p, full = three_points
    part = tmp_path / "part.h5"
    proc = subprocess.Popen(
        [*FSI, "-v", "study", str(p), "-o", str(part), "--no-progress"], stderr=subprocess.PIPE, text=True
    )
    seen = 0
    for line in proc.stderr:  # kill hard in the middle of the first FEM run
        if " dp = " in line and "converged" in line:
            seen += 1
            if seen == 1:
                os.kill(proc.pid, signal.SIGKILL)
                break
    proc.wait(timeout=60)
    st = run_status(part)
    assert any(s == "running" for s, _ in st.values())  # really interrupted
    r = subprocess.run(
        [*FSI, "study", str(p), "-o", str(part), "--resume", "--no-progress"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    # only what was missing is computed: the points after n_done of the interrupted run(s)
    remaining = sum(3 - n for path, (s, n) in st.items() if s != "done") + 3 * (len(runs_of(full)) - len(st))
    assert f"({remaining} points computed now" in r.stdout, (remaining, r.stdout)
    a, b = runs_of(part), runs_of(full)
    assert a.keys() == b.keys()
    for name in b:
        assert a[name]["_n"] == b[name]["_n"] == 3 and a[name]["_status"] == "done"
        assert a[name]["_hist"] == b[name]["_hist"]  # no duplicated or lost points
        assert np.array_equal(a[name]["dp"], b[name]["dp"])
        # the resumed points start without the IQN-ILS history of the lost process (the predictor
        # is restored from the stored deflections): equal within the coupling tolerance 1e-6
        assert np.allclose(a[name]["Q"], b[name]["Q"], rtol=1e-5, atol=0)
    # resuming a finished study does nothing
    assert run_study(load_study(p), part, resume=True, progress=False) == {}


@pytest.mark.fem
@pytest.mark.parametrize("fields", [True, False])
def test_every_run_checkpoints_its_converged_states(three_points, lubrication_study, fields):
    """The runner hands the junction's checkpoint to the writer: after a run, its `checkpoint`
    holds the last converged states in solve order (at most 4), the last one the stored point's
    deflection, with or without the membrane maps (what `--resume` seeds the predictor from).
    With fields: the shared 3-point study; without: the conftest's 5-point lubrication study."""
    out = three_points[1] if fields else lubrication_study
    runs = ("paper_conforming", "paper_rectangular") if fields else ("paper_conforming",)
    with h5py.File(out, "r") as f:
        for scene in runs:
            g = f[f"runs/{scene}/k12/lubrication_L0"]
            c = g["checkpoint"]
            n = len(c["dp"][()])
            assert n == min(len(g["dp"][()]), 4)
            np.testing.assert_array_equal(c["dp"][()], g["dp"][()][-n:])  # all converged, in solve order
            assert c["zeta_dofs"].shape[0] == n and np.abs(c["zeta_dofs"][-1]).max() > 1e-6
            assert ("fields" in g) == fields
            if fields:
                np.testing.assert_array_equal(c["zeta_dofs"][-1], g["fields/zeta_dofs"][-1])


@pytest.mark.fem
def test_a_point_resumed_from_a_checkpoint_counts_the_time_before_the_kill(three_points, tmp_path):
    """A study killed while solving its third point, with a checkpoint taken 100 s into it: the
    resumed point's wall time includes those 100 s and its note says so; the points before it are
    kept as they were."""
    p, out = copy_of(three_points, tmp_path)
    before = {k: v for k, v in runs_of(out).items() if k.endswith("lubrication_L0")}
    with h5py.File(out, "a") as f:  # what a kill during point 2 leaves behind
        for shape in ("conforming", "rectangular"):
            g = f[f"runs/paper_{shape}/k12/lubrication_L0"]
            g.attrs["n_done"], g.attrs["status"] = 2, "running"
            g["checkpoint"].attrs["point"], g["checkpoint"].attrs["elapsed"] = 2, 100.0
            g.attrs["notes"] = "{}"
    run_study(load_study(p), out, resume=True, progress=False)
    after = runs_of(out)
    with h5py.File(out, "r") as f:
        for name, b in before.items():
            a = after[name]
            assert a["_n"] == 3 and a["_status"] == "done"
            np.testing.assert_array_equal(a["wall_time"][:2], b["wall_time"][:2])
            assert 100.0 < a["wall_time"][2] < 100.0 + 10 * b["wall_time"][2] + 5
            assert "includes 100 s before the interruption" in json.loads(f[name].attrs["notes"])["2"]


@pytest.mark.fem
def test_a_point_killed_in_its_substeps_resumes_them_without_a_new_first_attempt(three_points, tmp_path):
    """A checkpoint taken while solving the last point that holds a state short of it (a
    sub-step: those follow only a failed first attempt) resumes the rest of its sub-step sequence
    from there, and the point says its first attempt was not repeated; a checkpoint of the point's own pressure (killed
    before it was stored) or of an earlier point only reseeds the predictor."""
    from fsi_knot.results.writer import RunWriter

    p, out = copy_of(three_points, tmp_path)
    before = runs_of(out)
    run = "runs/paper_conforming/k12/lubrication_L0"
    with h5py.File(out, "a") as f:  # what a kill after a sub-step at 30 kPa of point 2 leaves behind
        g = f[run]
        g.attrs["n_done"], g.attrs["status"] = 2, "running"
        z = g["checkpoint/zeta_dofs"][()]
        g.attrs["notes"] = "{}"
    w = RunWriter(out, run)
    assert not w.in_substeps(2, 40e3)  # the finished run's checkpoint: point 2 and its own state
    states = [(0.0, z[0]), (20e3, z[1]), (30e3, 0.5 * (z[1] + z[2]))]
    w.checkpoint(states, point=2, elapsed=10.0, sequence=(20e3, 30e3, 35e3, 40e3))
    assert w.in_substeps(2, 40e3) and not w.in_substeps(1, 40e3) and not w.in_substeps(2, 30e3)
    run_study(load_study(p), out, resume=True, progress=False)
    with h5py.File(out, "r") as f:
        g = f[run]
        assert g.attrs["status"] == "done" and g["converged"][2]
        # the rest of the interrupted sequence (35 kPa, then 40 kPa), no first attempt at 40 kPa
        note = json.loads(g.attrs["notes"])["2"]
        assert (
            "converged after 3 pressure sub-steps, 1 of them after the interruption (first attempt: failed before "
            "the interruption" in note
        ), note
        assert g["Q"][2] == pytest.approx(before[run]["Q"][2], rel=1e-5)


@pytest.mark.fem
def test_a_point_killed_in_its_unsteady_integration_is_handed_its_state_back(three_points, tmp_path, monkeypatch):
    """A kill while the last point was integrated in time leaves its integration state in the
    run's checkpoint (`RunWriter.checkpoint_transient`): the resumed study hands that state to
    the point (`CoupledJunction.solve`'s ``transient``), says its steady attempt failed before
    (not repeated), gives it a ``save`` that keeps the next state for that point, and the stored
    point takes the state away."""
    from fsi_knot.coupled.junction import CoupledJunction
    from fsi_knot.results.writer import RunWriter

    p, out = copy_of(three_points, tmp_path)
    run = "runs/paper_conforming/k12/lubrication_L0"
    with h5py.File(out, "a") as f:
        g = f[run]
        g.attrs["n_done"], g.attrs["status"] = 2, "running"
        z = g["checkpoint/zeta_dofs"][()]
        g.attrs["notes"] = "{}"
    w = RunWriter(out, run)
    w.checkpoint([(0.0, z[0]), (20e3, z[1])], point=2, elapsed=50.0)  # after the failed steady attempt
    planted = {"dp": np.array(40e3), "run/t": np.arange(5.0), "fluid/upper/w": np.ones(7)}
    w.checkpoint_transient(planted, point=2, elapsed=80.0)
    seen, original = [], CoupledJunction.solve

    def solve(self, dp, callback=None, checkpoint=None, first_failed=False, sequence=(), transient=None):
        if dp == 40e3 and self.scene.name.endswith("conforming") and transient is not None:
            save, resume = transient
            seen.append((dp, first_failed, None if resume is None else dict(resume)))
            save({**planted, "run/t": np.arange(6.0)})
            assert w.transient(2)["run/t"].size == 6
        return original(self, dp, callback, checkpoint, False, sequence)

    monkeypatch.setattr(CoupledJunction, "solve", solve)
    run_study(load_study(p), out, resume=True, progress=False)
    assert len(seen) == 1
    dp, first_failed, resume = seen[0]
    assert first_failed and set(resume) == set(planted)
    assert all(np.array_equal(resume[k], v) for k, v in planted.items())
    with h5py.File(out, "r") as f:
        assert f[run].attrs["n_done"] == 3 and "transient" not in f[run]["checkpoint"]
        assert "includes 80 s before the interruption" in json.loads(f[run].attrs["notes"])["2"]


@pytest.mark.slow
def test_mpi_study_equals_serial(tmp_path):
    serial, par = run_study_serial_and_mpi(study_file(tmp_path, points=5), tmp_path)
    assert not list(tmp_path.glob("p.h5.part*"))
    a, b = runs_of(par), runs_of(serial)
    assert a.keys() == b.keys()
    for name in b:
        assert a[name]["_n"] == b[name]["_n"]
        assert np.array_equal(a[name]["dp"], b[name]["dp"])
        assert np.allclose(a[name]["Q"], b[name]["Q"], rtol=1e-9)


@pytest.mark.fem
def test_progress_shows_the_coupling_iterations_of_the_point_in_flight(tmp_path, capsys):
    """A point can take an hour at the extremes: the bar's postfix follows its coupling iterations."""
    p = study_file(tmp_path, fidelities='["lubrication"]', points=2, scenes=("conforming",))
    run_study(load_study(p), tmp_path / "r.h5", progress=True)
    err = capsys.readouterr().err
    assert "lubrication L0 dp=40 kPa: iteration 1, residual" in err
    assert "lubrication L0 dp=40 kPa ok" in err  # and the point's outcome once done


@pytest.mark.fem
def test_retry_failed_solves_a_runs_failed_points_at_its_end_again(three_points, tmp_path, capsys):
    """`--resume --retry-failed`: the lubrication run's last two points marked failed in the stored
    file (converged 0, a failure entry, a wrong Q) are taken out and solved again: the run is done
    with 3 points, their Q the original ones, no failure left, one history group each. A failed
    point followed by a converged one stays (the sweep is in order). `--retry-failed` without
    `--resume`: one line, exit 2. A plain `--resume` leaves the failed points as they are."""
    from fsi_knot.cli import main
    from fsi_knot.results.writer import RunWriter

    p, out = copy_of(three_points, tmp_path)
    run = "runs/paper_rectangular/k12/lubrication_L0"
    with h5py.File(out, "r+") as f:
        g = f[run]
        Q = g["Q"][:].copy()
        g["converged"][1:] = 0
        g["Q"][1:] = -1.0
        g.attrs["failures"] = json.dumps({"1": "broken by the test", "2": "broken by the test"})
    assert main(["study", str(p), "-o", str(out), "--retry-failed", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--retry-failed" in err[0]
    assert run_study(load_study(p), out, resume=True, progress=False) == {}  # kept as they are
    assert run_study(load_study(p), out, resume=True, retry_failed=True, progress=False) == {run: 2}
    with h5py.File(out, "r") as f:
        g = f[run]
        assert g.attrs["n_done"] == 3 and g.attrs["status"] == "done" and list(g["converged"][:]) == [1, 1, 1]
        np.testing.assert_allclose(g["Q"][:], Q, rtol=1e-6)
        assert json.loads(g.attrs.get("failures", "{}")) == {} and len(g["history"]) == 3
    with h5py.File(out, "r+") as f:
        f[run]["converged"][1] = 0
    assert RunWriter(out, run).retract_failed() == 0  # not at the end: stays
