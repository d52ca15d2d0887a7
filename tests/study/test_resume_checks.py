"""A resumed study continues its own runs or is refused (issue 39, item 17); studies set the membrane
law and the walls beside the fidelity and every run records them (issue 35, item 1); compliant walls
that close a channel are refused before any work (issue 39, item 14). The last test mutates a valid
study and its results file in many ways.

The studies are reduced-model ones (milliseconds a run) unless marked: what is checked is the
bookkeeping, which does not depend on the rung.
"""

import json
import os
import shutil

import h5py
import numpy as np
import pytest

pytest.importorskip("fsi_knot.fem.compat")  # `fsi-knot study` runs under MPI's communicator

from law_helpers import walk_in_process  # noqa: E402

from fsi_knot.cli import main  # noqa: E402
from fsi_knot.core.errors import InputError  # noqa: E402
from fsi_knot.study.spec import load_study  # noqa: E402

RUN = "runs/paper_conforming/k12/reduced"


def write_study(path, name="A", scene="paper_conforming", points=3, extra="", study=""):
    path.write_text(
        f'[study]\nname = "{name}"\nscenes = ["{scene}"]\nfidelities = ["reduced"]\n{study}'
        f'[pressure]\nmin = 0\nmax = "40 kPa"\npoints = {points}\n{extra}'
    )
    return path


def refused(capsys, argv, *texts):
    """``fsi-knot study ...`` refused: exit 2, one line naming ``texts``, nothing on stdout."""
    assert main([str(a) for a in argv]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and lines[0].startswith("fsi-knot study: error: "), err
    for t in texts:
        assert t in lines[0], (t, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def study_a(tmp_path_factory):
    """Study A (reduced, the paper's conforming [12], 3 points) and its finished results file."""
    d = tmp_path_factory.mktemp("a")
    st = write_study(d / "A.toml")
    out = d / "A.h5"
    assert main(["study", str(st), "-o", str(out), "--no-progress"]) == 0
    return st, out


@pytest.fixture
def copy_a(study_a, tmp_path):
    st, out = study_a
    shutil.copy(out, tmp_path / "A.h5")
    return tmp_path / "A.h5"


def test_the_same_study_resumes(study_a, copy_a, capsys):
    st, _ = study_a
    before = copy_a.read_bytes()
    assert main(["study", str(st), "-o", str(copy_a), "--resume", "--no-progress", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["computed_now"] == {}
    assert copy_a.read_bytes() == before  # finished runs are skipped, the file untouched


def test_a_resume_that_mixes_studies_is_refused(study_a, copy_a, tmp_path, capsys):
    """Study B onto A's file; A with another sweep; A's run paths with another scene (E = 0.2 MPa):
    each refused, naming the difference, the file untouched (they appended B's runs, mixed two sweeps
    in one dp column, and reported the old runs as done)."""
    before = copy_a.read_bytes()
    argv = ["-o", copy_a, "--resume", "--no-progress"]
    refused(capsys, ["study", write_study(tmp_path / "B.toml", name="B"), *argv], "holds study 'A', not study 'B'")
    refused(
        capsys,
        ["study", write_study(tmp_path / "A2.toml", points=5), *argv],
        f"run {RUN}",
        "number of pressures (3 in the file, 5 in this study)",
    )
    (tmp_path / "soft.toml").write_text('name = "paper_conforming"\n[membrane]\nE = "0.2 MPa"\n')
    refused(
        capsys,
        ["study", write_study(tmp_path / "A4.toml", scene="soft.toml"), *argv],
        "scene (membrane.E = 1200000.0 in the file, 200000.0 in this study)",
    )
    assert copy_a.read_bytes() == before


def test_a_changed_sweep_of_the_same_length_is_refused(study_a, copy_a, tmp_path, capsys):
    before = copy_a.read_bytes()
    st = tmp_path / "A.toml"
    st.write_text(study_a[0].read_text().replace('max = "40 kPa"', 'max = "30 kPa"'))
    refused(capsys, ["study", st, "-o", copy_a, "--resume"], "scene (pressure.max = 40000.0 in the file, 30000.0")
    assert copy_a.read_bytes() == before


def test_study_membranes_and_walls(tmp_path):
    """`[study] membranes` and `walls` set the choice of every run beside `fidelities`: one value
    overrides each scene's, several are an axis of the study (like a [grid] key)."""
    st = tmp_path / "m.toml"
    st.write_text(
        '[study]\nscenes = ["paper_conforming"]\nfidelities = ["reduced", "lubrication"]\n'
        'membranes = ["fvk", "neo-hookean"]\nwalls = ["compliant"]\n[pressure]\npoints = 3\n'
    )
    runs = {r.path: r for r in load_study(st).runs}
    fem = runs["runs/paper_conforming__membrane.model=neo-hookean/k12/lubrication_L0"]
    assert fem.scene.device.membrane.model == "neo-hookean" and fem.scene.device.walls.model == "compliant"
    assert (fem.membrane, fem.walls) == ("neo-hookean", "compliant")
    assert fem.grid == {"membrane.model": "neo-hookean"}
    assert runs["runs/paper_conforming__membrane.model=fvk/k12/reduced"].membrane == "reduced"
    assert len(runs) == 4
    for bad, text in (
        ('membranes = ["fvk", "rubber"]', "study.membranes = 'rubber'"),
        ("walls = []", "study.walls = []"),
        ('walls = ["rigid"]\n[grid]\n"walls.model" = ["rigid"]', "set the same choice"),
    ):
        st.write_text(f'[study]\nscenes = ["paper_conforming"]\n{bad}\n')
        with pytest.raises(InputError) as e:
            load_study(st)
        assert text in str(e.value), (bad, str(e.value))


@pytest.fixture
def lubrication_file(tmp_path):
    """A finished lubrication study of 3 points written as `run_study` writes it (its run attributes
    from `runner._run_attrs`), with made-up points: no FEM solve. Returns (study file, results file)."""
    from fsi_knot.results.writer import RunWriter, create_store
    from fsi_knot.study.runner import _run_attrs

    st = tmp_path / "lub.toml"
    st.write_text(
        '[study]\nname = "lub"\nscenes = ["paper_conforming"]\nfidelities = ["lubrication"]\nfields = false\n'
        "[pressure]\npoints = 3\n"
    )
    study = load_study(st)
    out = tmp_path / "lub.h5"
    create_store(out, {"study": study.source, "study_name": study.name})
    (spec,) = study.runs
    w = RunWriter(out, spec.path)
    w.start(_run_attrs(spec))
    for dp in spec.dp:
        w.append({"dp": float(dp), "Q": 1e-11 * float(dp), "converged": True})
    w.finish()
    return st, out


def test_runs_record_their_membrane_law_and_walls(study_a, lubrication_file, capsys):
    """Every stored run carries `membrane` and `walls` (a reduced run: the paper's junction law and
    rigid segments), and browse shows them."""
    with h5py.File(study_a[1], "r") as f:
        assert (f[RUN].attrs["membrane"], f[RUN].attrs["walls"]) == ("reduced", "rigid")
    _, out = lubrication_file
    run = "runs/paper_conforming/k12/lubrication_L0"
    with h5py.File(out, "r") as f:
        assert (f[run].attrs["membrane"], f[run].attrs["walls"]) == ("fvk", "rigid")
    assert main(["browse", str(out), run]) == 0
    assert "membrane fvk, walls rigid" in capsys.readouterr().out
    assert main(["browse", str(out), "--json"]) == 0
    recs = {r["path"]: r for r in json.loads(capsys.readouterr().out)["runs"]}
    assert (recs[run]["membrane"], recs[run]["walls"]) == ("fvk", "rigid")


def test_a_resume_with_another_membrane_law_or_walls_is_refused(lubrication_file, tmp_path, capsys):
    st, out = lubrication_file
    before = out.read_bytes()
    for line, text in (
        ('membranes = ["neo-hookean"]', "membrane ('fvk' in the file, 'neo-hookean' in this study)"),
        ('walls = ["compliant"]', "walls ('rigid' in the file, 'compliant' in this study)"),
    ):
        changed = tmp_path / "changed.toml"
        changed.write_text(st.read_text().replace("fields = false", f"fields = false\n{line}"))
        refused(capsys, ["study", changed, "-o", out, "--resume"], "run runs/paper_conforming/k12/lubrication_L0", text)
    assert out.read_bytes() == before


@pytest.mark.fem
def test_compliant_walls_that_close_the_channel_are_refused_before_any_work(tmp_path, capsys):
    """[walls] E = 30 kPa (inside the documented range) closes the channel within the wall model's
    table: `solve` and `study` refuse the scene with one line naming the walls' fields, before any
    coupled point and without writing a file (it was a SolverError traceback)."""
    scene = tmp_path / "soft_walls.toml"
    scene.write_text('[walls]\nmodel = "compliant"\nE = 30000\n[numerics]\nfidelity = "lubrication"\n')
    assert main(["solve", str(scene), "--dp", "5kPa"]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1, err
    assert "walls.E = 30000 Pa: the channel closes within [-20000, 100000] Pa" in lines[0] and "walls.E" in lines[0]
    st = tmp_path / "s.toml"
    st.write_text(f'[study]\nscenes = ["{scene.name}"]\nfidelities = ["lubrication"]\n[pressure]\npoints = 2\n')
    refused(capsys, ["study", st, "-o", tmp_path / "o.h5"], "the channel closes")
    assert not (tmp_path / "o.h5").exists()


@pytest.mark.slow
@pytest.mark.fem
def test_walls_of_one_pascal_are_refused():
    """[walls] E = 1 Pa (inside the documented range (0, 1e12] Pa) moves the walls by metres: the
    section table is meaningless and the scene is refused (it was accepted and solved). Two real
    section solves (about 10 s)."""
    import dataclasses

    from fsi_knot.core.params import Walls
    from fsi_knot.core.scene import Scene
    from fsi_knot.study.runner import check_walls_open

    sc = Scene.paper()
    sc = sc.replace(device=dataclasses.replace(sc.device, walls=Walls(model="compliant", E=1.0)))
    with pytest.raises(InputError, match="walls.E = 1 Pa: the channel's flux factor K.p. is not positive"):
        check_walls_open(sc)


def test_the_closure_is_a_solver_error_and_found_far_beyond_small_strain():
    """The section table finds a channel the walls close (K <= 0 at a node) and one turned inside out
    far beyond small strain (E of a few Pa: K positive at the nodes, but spanning decades, so that
    the interpolant misses its nodes and turns negative; it used to be accepted and solved)."""
    from fsi_knot.core.errors import SolverError
    from fsi_knot.walls.segment import ChannelClosedError, FluxTable

    with pytest.raises(ChannelClosedError, match="closes within"):
        FluxTable.build(lambda p: 1e-15 * (1 + p / 1e4), -20e3, 100e3)
    with pytest.raises(ChannelClosedError, match="not positive and smooth"):
        FluxTable.build(lambda p: 1e-15 * np.exp(p / 2000.0), -20e3, 100e3)
    assert issubclass(ChannelClosedError, SolverError)
    t = FluxTable.build(lambda p: 1e-15 * (1 + p / 1e5) ** 3, -20e3, 100e3)  # a smooth, open channel
    assert t.error < 1e-9


# ---- fuzz: many mutations of a study and of its results file ----------------------------------------
def _study_mutations(text):
    """(label, study text) pairs: each keeps the run paths but changes what the runs in the file were
    computed with (or the study's name)."""
    return [
        ("name", text.replace('name = "A"', 'name = "A2"')),
        ("points", text.replace("points = 3", "points = 4")),
        ("min", text.replace("min = 0", 'min = "-10 kPa"')),
        ("max", text.replace('max = "40 kPa"', "max = 40001")),
        ("eps_gap", text + "[numerics]\neps_gap = 0.03\n"),
        ("tol", text + "[numerics]\ntol = 1e-7\n"),
        ("membranes", text.replace("[pressure]", 'membranes = ["neo-hookean"]\n[pressure]')),
        ("walls", text.replace("[pressure]", 'walls = ["compliant"]\n[pressure]')),
        ("soft scene", text.replace('"paper_conforming"', '"soft.toml"')),
    ]


def _file_mutations():
    """(label, change of the results file through h5py) pairs."""
    return [
        ("study_name", lambda f: f.attrs.__setitem__("study_name", "B")),
        ("no study_name", lambda f: f.attrs.__delitem__("study_name")),
        ("n_done abc", lambda f: f[RUN].attrs.__setitem__("n_done", "abc")),
        ("n_done -3", lambda f: f[RUN].attrs.__setitem__("n_done", -3)),
        ("n_done 7", lambda f: f[RUN].attrs.__setitem__("n_done", 7)),
        ("fidelity", lambda f: f[RUN].attrs.__setitem__("fidelity", "stokes")),
        ("scene", lambda f: f[RUN].attrs.__setitem__("scene", f[RUN].attrs["scene"].replace("1200000.0", "2e5"))),
        ("scene garbage", lambda f: f[RUN].attrs.__setitem__("scene", "[[[")),
        ("dp", lambda f: f[RUN]["dp"].__setitem__(1, 123.0)),
        ("Q text", lambda f: (f[RUN].__delitem__("Q"), f[RUN].__setitem__("Q", np.array([b"a", b"b", b"c"])))),
        ("attr membrane", lambda f: f[RUN].attrs.__setitem__("membrane", "fvk")),
        ("attr walls", lambda f: f[RUN].attrs.__setitem__("walls", "compliant")),
        ("format", lambda f: f.attrs.__setitem__("format", "something-else")),
    ]


def test_fuzz_resume(study_a, tmp_path, capsys, monkeypatch):
    """Study A resumed after each mutation of its study file, and after each mutation of its results
    file (through h5py; and truncated, a directory, a FIFO): one line and exit 2, the file unchanged.
    Only the unchanged study onto the unchanged file resumes (nothing to do)."""
    from fsi_knot.results import opening

    st, out = study_a
    text = st.read_text()
    (tmp_path / "soft.toml").write_text('name = "paper_conforming"\n[membrane]\nE = "0.2 MPa"\n')
    seen = set()
    with monkeypatch.context() as m:  # the files are made or changed by h5py: the walk in process
        m.setattr(opening, "_check_in_child", lambda p, t, kind="results": walk_in_process(p, kind))
        for i, (label, changed) in enumerate(_study_mutations(text)):
            assert changed != text, label
            p = tmp_path / f"s{i}.toml"
            p.write_text(changed)
            f = tmp_path / f"s{i}.h5"
            shutil.copy(out, f)
            before = f.read_bytes()
            refused(capsys, ["study", p, "-o", f, "--resume"], "--resume")
            assert f.read_bytes() == before, label
            seen.add(label)
        for i, (label, change) in enumerate(_file_mutations()):
            f = tmp_path / f"f{i}.h5"
            shutil.copy(out, f)
            with h5py.File(f, "a") as h:
                change(h)
            before = f.read_bytes()
            refused(capsys, ["study", st, "-o", f, "--resume"], str(f))
            assert f.read_bytes() == before, label
            seen.add(label)
    cut = tmp_path / "cut.h5"
    cut.write_bytes(out.read_bytes()[: len(out.read_bytes()) // 2])
    refused(capsys, ["study", st, "-o", cut, "--resume"], "cut.h5")
    d = tmp_path / "dir.h5"
    d.mkdir()
    refused(capsys, ["study", st, "-o", d, "--resume"], "is a directory")
    fifo = tmp_path / "fifo.h5"
    os.mkfifo(fifo)
    refused(capsys, ["study", st, "-o", fifo, "--resume"], "not a regular file")
    assert len(seen) == len(_study_mutations(text)) + len(_file_mutations())
