"""No traceback, no hang, no damage, on any input (issue 17, items 12-18).

Bad input: exit status 2 and ONE line on stderr, ``fsi-knot <command>: error: <message>``, before any
work, nothing on stdout. Most cases run in-process (`fsi_knot.cli.main` returns the status); a few
run the real command line in a subprocess.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from fsi_knot.cli import main
from fsi_knot.results.writer import RunWriter, create_store

ROOT = Path(__file__).resolve().parents[2]


def run(*args, env=None, timeout=120):
    """The command line in a subprocess, importing this checkout's package."""
    env = {**os.environ, **(env or {})}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [env.get("PYTHONPATH"), str(ROOT)]))
    return subprocess.run(
        [sys.executable, "-m", "fsi_knot", *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env
    )


def one_line_error(capsys, argv, command, *texts, status=2):
    """``main(argv)`` returns ``status`` with one error line naming ``texts``, nothing on stdout."""
    assert main([str(a) for a in argv]) == status
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "", out
    assert len(lines) == 1, err
    assert lines[0].startswith(f"fsi-knot {command}: error: "), lines[0]
    for t in texts:
        assert t in lines[0], (t, lines[0])
    return lines[0]


def small_results_file(path):
    """A results file with one lubrication run of 4 points, written through the writer."""
    create_store(path, {"study": "", "study_name": "small"})
    w = RunWriter(path, "runs/paper_conforming/k12/lubrication_L0")
    w.start(
        {
            "scene": "",
            "scene_name": "paper_conforming",
            "scene_id": "paper_conforming",
            "knot": "[12]",
            "fidelity": "lubrication",
            "level": 0,
            "grid": {},
            "n_points": 4,
        }
    )
    for dp in (0.0, 1e4, 2e4, 3e4):
        w.append({"dp": dp, "Q": 1e-11 * dp, "converged": True})
    w.finish()
    return path


# ---- item 12: scenes and studies that are not text, tables that are not tables ----------------------
@pytest.fixture
def binary_files(tmp_path):
    h5 = tmp_path / "scene.h5"
    with h5py.File(h5, "w") as f:
        f["x"] = np.arange(10.0)
    raw = tmp_path / "raw.toml"
    raw.write_bytes(bytes(range(256)) * 4)
    return h5, raw


def test_non_utf8_scene_reduced_solve(binary_files, capsys):
    for path in binary_files:
        one_line_error(capsys, ["reduced", "[12]", "--scene", path], "reduced", repr(str(path)), "not UTF-8")
        one_line_error(capsys, ["solve", path, "--dp", "1kPa"], "solve", repr(str(path)), "not UTF-8")


def test_non_utf8_study_and_study_scene(binary_files, tmp_path, capsys):
    h5, raw = binary_files
    for path in binary_files:
        one_line_error(capsys, ["study", path, "-o", tmp_path / "o.h5"], "study", repr(str(path)), "not UTF-8")
    st = tmp_path / "s.toml"
    st.write_text(f'[study]\nscenes = ["{h5.name}"]\nfidelities = ["reduced"]\n')
    one_line_error(capsys, ["study", st, "-o", tmp_path / "o.h5"], "study", "scene file", "not UTF-8")
    assert not (tmp_path / "o.h5").exists()


@pytest.mark.parametrize(
    "text, message",
    [
        ("channel = 5", "[channel] must be a table"),
        ('channel = "wide"', "[channel] must be a table"),
        ("channel = [1, 2]", "[channel] must be a table"),
        ("membrane = 3", "[membrane] must be a table"),
        ("[channel]\nupper = 2", "[channel.upper] must be a table"),
        ('[channel]\nlower = "x"', "[channel.lower] must be a table"),
        ('numerics = "x"', "[numerics] must be a table"),
        ("fluid = []", "[fluid] must be a table"),
        ("tube = true", "[tube] must be a table"),
        ("reduced = 1.5", "[reduced] must be a table"),
        ("pressure = 0", "[pressure] must be a table"),
        ('[pressure]\nvalues = "abc"', "pressure.values = 'abc': must be a list of pressures"),
        ("[pressure]\nvalues = [1, {a = 1}]", "pressure.values"),
        ("[membrane]\nE = 1" + "0" * 400, "membrane.E"),
        ("[pressure]\npoints = 1" + "0" * 400, "pressure.points"),
        ("[pressure]\nvalues = [1" + "0" * 400 + "]", "pressure.values"),
        ('[membrane]\nE = "1e400 Pa"', "membrane.E = inf: must be finite"),
    ],
)
def test_scene_values_of_the_wrong_kind(tmp_path, capsys, text, message):
    p = tmp_path / "s.toml"
    p.write_text(text + "\n")
    one_line_error(capsys, ["reduced", "[12]", "--scene", p], "reduced", message)


def test_rectifier_amplitude_zero(capsys):
    one_line_error(capsys, ["rectifier", "--amplitude", "0"], "rectifier", "--amplitude", "0 Pa", "(0, 1e+08] Pa")
    one_line_error(capsys, ["rectifier", "--amplitude", "5kPa", "-5kPa"], "rectifier", "-5000 Pa", "(0, 1e+08]")


# ---- item 13: output paths checked before any work --------------------------------------------------
def test_solve_write_fields_onto_a_file(tmp_path, capsys):
    target = tmp_path / "fields"
    target.write_text("keep")
    line = one_line_error(
        capsys,
        ["solve", "paper_conforming", "--dp", "1kPa", "--fidelity", "lubrication", "--write-fields", target],
        "solve",
        "--write-fields directory",
        "is a file",
    )
    assert target.read_text() == "keep", line


def test_plot_onto_a_directory_browse_calibrate_reduced_study(tmp_path, capsys):
    f = small_results_file(tmp_path / "r.h5")
    before = f.read_bytes()
    d = tmp_path / "fig.png"
    d.mkdir()
    one_line_error(capsys, ["browse", f, "runs/paper_conforming/k12", "--plot", d], "browse", "is a directory")
    one_line_error(capsys, ["calibrate", f, "--straight", "paper", "--plot", d], "calibrate", "is a directory")
    assert f.read_bytes() == before  # no fit was stored
    out = tmp_path / "t.h5"
    one_line_error(capsys, ["reduced-study", "-o", out, "--plot", d], "reduced-study", "is a directory")
    one_line_error(capsys, ["reduced-study", "-o", out, "--plot", tmp_path / "fig"], "reduced-study", "suffix")
    assert not out.exists()
    afile = tmp_path / "afile"
    afile.write_text("")
    one_line_error(capsys, ["reduced-study", "-o", afile / "x.h5"], "reduced-study", "is a file, not a directory")
    one_line_error(capsys, ["browse", f, "--plot", afile / "x.png"], "browse", "is a file, not a directory")


# ---- item 15: study --resume on a 0-byte file -------------------------------------------------------
def test_resume_on_empty_file_leaves_it_untouched(tmp_path, capsys):
    st = tmp_path / "s.toml"
    st.write_text('[study]\nscenes = ["paper_conforming"]\nfidelities = ["reduced"]\n[pressure]\npoints = 3\n')
    empty = tmp_path / "empty.h5"
    empty.write_bytes(b"")
    stamp = empty.stat().st_mtime_ns
    one_line_error(capsys, ["study", st, "-o", empty, "--resume", "--json"], "study", "empty.h5")
    assert empty.read_bytes() == b"" and empty.stat().st_mtime_ns == stamp


# ---- item 14: a damaged results file is refused at the entry of study --resume ---------------------
@pytest.mark.fem
def test_resume_on_a_damaged_file_refuses_untouched(tmp_path, capsys):
    pytest.importorskip("fsi_knot.fem.compat")
    st = tmp_path / "s.toml"
    st.write_text('[study]\nscenes = ["paper_conforming"]\nfidelities = ["reduced"]\n[pressure]\npoints = 3\n')
    out = tmp_path / "r.h5"
    assert main(["study", str(st), "-o", str(out), "--no-progress"]) == 0
    capsys.readouterr()
    data = bytearray(out.read_bytes())
    i = data.index(b"GCOL")  # a global heap collection: zeroed objects make HDF5 1.10 loop forever
    data[i + 16 : i + 16 + 1000] = bytes(1000)
    out.write_bytes(bytes(data))
    try:  # a subprocess: without the check, HDF5 never returns
        r = run("study", st, "-o", out, "--resume", timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("study --resume on a damaged file did not end")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "r.h5' is damaged" in lines[0], r.stderr
    assert out.read_bytes() == bytes(data)


# ---- item 16: pressure options take the scene's range -----------------------------------------------
@pytest.mark.parametrize(
    "argv, texts",
    [
        (["reduced", "[12]", "--dp", "1e12"], ["argument --dp: 1e+12 Pa: must be in [-1e+08, 1e+08] Pa"]),
        (["reduced", "[12]", "--dp", "-2e8"], ["argument --dp: -2e+08 Pa"]),
        (["reduced", "[12]", "--dp", "nan"], ["argument --dp: nan: must be finite"]),
        (["reduced", "[12]", "--dp", "1e400"], ["argument --dp: inf: must be finite"]),
        (["solve", "paper_conforming", "--dp", "1e12"], ["argument --dp: 1e+12 Pa"]),
        (["solve", "paper_conforming", "--dp", "10kPa", "inf"], ["argument --dp: inf: must be finite"]),
        (["rectifier", "--amplitude", "1e9"], ["argument --amplitude: 1e+09 Pa: must be in (0, 1e+08] Pa"]),
        (["peristaltic", "--p-stall", "1e9"], ["argument --p-stall: 1e+09 Pa"]),
        (["peristaltic", "--p-stall", "0"], ["argument --p-stall: 0 Pa: must be in (0, 1e+08] Pa"]),
        (["peristaltic", "--frequency", "inf"], ["argument --frequency: inf: must be finite"]),
        (["membrane", "--load", "1e12"], ["--load = 1e+12 Pa: must be in [-1e+08, 1e+08] Pa"]),
        (["membrane", "--load", "nan"], ["--load = nan: must be finite"]),
    ],
)
def test_pressure_options_in_range(capsys, argv, texts):
    one_line_error(capsys, argv, argv[0], *texts)


@pytest.mark.parametrize("option, command", [("--amplitude", "rectifier"), ("--p-stall", "peristaltic")])
def test_pressure_option_names_itself(capsys, option, command):
    line = one_line_error(capsys, [command, option, "3 m"], command, f"argument {option}: '3 m' is not a pressure")
    assert "--dp" not in line


# ---- item 17: solve reports the points that failed --------------------------------------------------
@pytest.mark.fem
def test_solve_failure_ends_with_one_line(tmp_path, capsys):
    pytest.importorskip("fsi_knot.fem.compat")
    sc = tmp_path / "fail.toml"
    sc.write_text(
        '[numerics]\nfidelity = "lubrication"\nlevel = 0\ncoupling = "constant"\nmax_iterations = 1\nsubsteps = 0\n'
    )
    assert main(["solve", str(sc), "--dp", "20kPa", "--json"]) == 1
    out, err = capsys.readouterr()
    d = json.loads(out)  # the point is still printed
    assert d["converged"] is False and d["history"] and d["message"]
    last = err.strip().splitlines()[-1]
    assert last.startswith("fsi-knot solve: error: 1 of 1 point(s) did not converge (dp = 20000 Pa: "), last
    assert d["message"].split()[0] in last and "--json" in last and "history" in last


# ---- item 18: argparse errors are one line ----------------------------------------------------------
@pytest.mark.parametrize(
    "argv, command, text",
    [
        (["reduced", "[12]", "--bogus"], "reduced", "unrecognized arguments: --bogus"),
        (["reduced"], "reduced", "the following arguments are required: knot"),
        (["knots", "x"], "knots", "argument N: invalid int value: 'x'"),
        (["reduced", "[12]", "--shape", "round"], "reduced", "argument --shape: invalid choice: 'round'"),
        (["solve", "paper_conforming"], "solve", "the following arguments are required: --dp"),
        (["browse"], "browse", "required: F.h5"),
        (["calibrate", "x.h5", "--methods", "z"], "calibrate", "argument --methods: invalid choice"),
    ],
)
def test_argparse_errors_one_line(capsys, argv, command, text):
    one_line_error(capsys, argv, command, text)


def test_argparse_errors_one_line_subprocess():
    r = run("reduced", "[12]", "--dp", "1e12", "--json")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.splitlines() == ["fsi-knot reduced: error: argument --dp: 1e+12 Pa: must be in [-1e+08, 1e+08] Pa"]
    r = run("reduced", "--help")
    assert r.returncode == 0 and r.stdout.startswith("usage: fsi-knot reduced") and "--dp" in r.stdout


# ---- a missing gmsh is exit status 3, like a missing dolfinx ----------------------------------------
@pytest.mark.fem
def test_missing_gmsh_is_exit_3(tmp_path):
    pytest.importorskip("fsi_knot.fem.compat")
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "gmsh.py").write_text('raise ModuleNotFoundError("No module named \'gmsh\'", name="gmsh")\n')
    r = run("solve", "paper_conforming", "--dp", "1kPa", "--fidelity", "lubrication", env={"PYTHONPATH": str(fake)})
    assert r.returncode == 3, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fsi-knot solve: error: gmsh") and "make setup" in lines[0]


# ---- a solve a command cannot go on without: exit status 1, one line, what it stored kept ----------
def test_a_failed_solve_is_one_line_and_exit_1(capsys, tmp_path, monkeypatch):
    """compare-experiments whose calibration meets a point that did not converge (the top rung's
    rectifier at -40 kPa): one line naming the failure and the file, no traceback."""
    from fsi_knot.analysis import compare
    from fsi_knot.core.errors import SolverError

    def fails(*args, **kwargs):
        raise SolverError("rectifier_limit_minus: no prediction at E = 1.2e+06\n(a point did not converge)")

    monkeypatch.setattr(compare, "compare_experiments", fails)
    monkeypatch.setattr(compare, "choose_rung", lambda *a: (compare.Rung("lubrication", "fvk", "rigid", 0), {}))
    out = tmp_path / "cal.h5"
    argv = ["compare-experiments", "--fidelity", "lubrication", "--calibrate-only", "-o", out, "--no-progress"]
    one_line_error(capsys, argv, "compare-experiments", "no prediction at E = 1.2e+06 (a point", str(out), status=1)
