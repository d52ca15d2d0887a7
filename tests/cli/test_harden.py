"""Hostile input on the newer commands (issue 39, items 11, 13-16, 18-20) and a command line that
shows its work (issue 38, item 5; issue 35, item 1: --membrane and --walls).

Bad input: exit status 2 and ONE line on stderr, ``fsi-knot <command>: error: ...``, before any
work, nothing on stdout, no file changed. Most cases run in process (`fsi_knot.cli.main`); the
ones that used to hang run the real command line in subprocesses with a time limit.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from law_helpers import patch_walk, write_synthetic_law

from fsi_knot.cli import build_parser, main
from fsi_knot.results.writer import RunWriter, create_store


@pytest.fixture(scope="module")
def law_file(tmp_path_factory):
    """A small valid law file (`law_helpers.write_synthetic_law`); copy it before changing it."""
    return write_synthetic_law(tmp_path_factory.mktemp("law") / "law.h5")


@pytest.fixture
def walk_here(monkeypatch):
    """`check_integrity`'s walk in this process (`law_helpers.patch_walk`): for files h5py changed."""
    patch_walk(monkeypatch)


ROOT = Path(__file__).resolve().parents[2]
HUGE = "1 kPa^999"  # 1e2997 Pa: overflowed in every place that read a quantity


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


def results_file(path, runs=("lubrication",), Q=lambda dp: 1e-11 * dp, scene=""):
    """A results file with runs of 4 points (0..30 kPa) of the paper's conforming [12], via the writer."""
    create_store(path, {"study": "", "study_name": "small"})
    for fid in runs:
        w = RunWriter(path, f"runs/paper_conforming/k12/{fid if fid == 'reduced' else fid + '_L0'}")
        w.start(
            {
                "scene": scene,
                "scene_name": "paper_conforming",
                "scene_id": "paper_conforming",
                "knot": "[12]",
                "fidelity": fid,
                "level": -1 if fid == "reduced" else 0,
                "grid": {},
                "n_points": 4,
            }
        )
        for dp in (0.0, 1e4, 2e4, 3e4):
            w.append({"dp": dp, "Q": Q(dp), "converged": True})
        w.finish()
    return path


def study_file(path, extra="", study="", points=3):
    path.write_text(
        f'[study]\nname = "s"\nscenes = ["paper_conforming"]\nfidelities = ["reduced"]\n{study}'
        f"[pressure]\npoints = {points}\n{extra}"
    )
    return path


# ---- item 11: quantities that overflow ------------------------------------------------------------
@pytest.mark.parametrize(
    "argv, command, text",
    [
        (["solve", "paper_conforming", "--dp", HUGE], "solve", "argument --dp: cannot read '1 kPa^999'"),
        (["reduced", "[12]", "--dp", HUGE], "reduced", "argument --dp: cannot read"),
        (["law", "paper_conforming", "-o", "{tmp}/l.h5", "--dp-max", HUGE], "law", "argument --dp-max: cannot"),
        (["membrane", "--load", HUGE], "membrane", "--load: cannot read"),
        (["membrane", "--E", "1 MPa^999"], "membrane", "E: cannot read"),
        (["membrane", "--thickness", "1 um^-999"], "membrane", "thickness: cannot read"),
        (["rectifier", "--amplitude", HUGE], "rectifier", "argument --amplitude: cannot read"),
        (["peristaltic", "--p-stall", HUGE], "peristaltic", "argument --p-stall: cannot read"),
        (["peristaltic", "--frequency", "1 kHz^999"], "peristaltic", "argument --frequency: cannot read"),
        (["solve", "paper_conforming", "--dp", "1 m^" + "9" * 5000], "solve", "exponent of"),
    ],
)
def test_overflowing_quantities_on_the_command_line(tmp_path, capsys, argv, command, text):
    one_line_error(capsys, [a.format(tmp=tmp_path) for a in argv], command, text)
    assert not (tmp_path / "l.h5").exists()


def test_overflowing_quantities_in_scenes_and_studies(tmp_path, capsys):
    scene = tmp_path / "walls.toml"
    scene.write_text(f'[walls]\nmodel = "compliant"\nE = "{HUGE}"\n')
    one_line_error(capsys, ["reduced", "[12]", scene], "reduced", "walls.E: cannot read")
    one_line_error(capsys, ["solve", scene, "--dp", "1kPa"], "solve", "walls.E: cannot read")
    out = tmp_path / "o.h5"
    st = study_file(tmp_path / "grid.toml", f'[grid]\n"walls.E" = ["{HUGE}"]\n')
    one_line_error(capsys, ["study", st, "-o", out], "study", "grid.walls.E: cannot read")
    st = tmp_path / "pressure.toml"
    st.write_text(f'[study]\nscenes = ["paper_conforming"]\nfidelities = ["reduced"]\n[pressure]\nmax = "{HUGE}"\n')
    one_line_error(capsys, ["study", st, "-o", out], "study", "pressure.max: cannot read")
    assert not out.exists()


# ---- item 13: compare-experiments ---------------------------------------------------------------
@pytest.mark.parametrize("damage", ["missing", "directory", "latin-1"])
def test_compare_experiments_without_its_data_file(tmp_path, capsys, monkeypatch, damage):
    """The shipped experiments.toml missing, a directory or not UTF-8 (an install that lost or damaged
    it): one line naming the file, before any work (they were FileNotFoundError, IsADirectoryError,
    UnicodeDecodeError tracebacks)."""
    from fsi_knot.core import resources

    data = tmp_path / "data"
    shutil.copytree(Path(resources.__file__).parents[1] / "data" / "scenes", data / "scenes")
    if damage == "directory":
        (data / "experiments.toml").mkdir()
    elif damage == "latin-1":
        (data / "experiments.toml").write_bytes("schema = 1 # Ä\n".encode("latin-1"))
    monkeypatch.setattr(resources, "_data", lambda: data)
    out = tmp_path / "c.h5"
    one_line_error(capsys, ["compare-experiments", "-o", out], "compare-experiments", "experiments.toml")
    assert not out.exists() and not list(tmp_path.glob("law_*"))


def test_compare_experiments_resume_refuses_another_run(tmp_path, capsys):
    """--resume continues the run stored in the file only: another target or constant is one line,
    exit 2, before any work, and the stored file is left as it was."""
    from fsi_knot.results.comparison import write_comparison

    out = tmp_path / "c.h5"
    write_comparison(out, {"target": "rectifier_limit_minus", "constant": "E"}, {})
    before = out.read_bytes()
    one_line_error(
        capsys,
        ["compare-experiments", "--resume", "--constant", "tau", "-o", out],
        "compare-experiments",
        "constant = 'E'",
    )
    argv = ["compare-experiments", "--resume", "--target", "rectifier_limit_plus", "-o", out]
    one_line_error(capsys, argv, "compare-experiments", "target = 'rectifier_limit_minus'")
    assert out.read_bytes() == before


# ---- item 15: damaged run attributes ----------------------------------------------------------------
RUN = "runs/paper_conforming/k12/lubrication_L0"


@pytest.mark.parametrize(
    "damage, text",
    [
        (lambda g: g.attrs.__setitem__("n_done", "abc"), "n_done = 'abc' is not an integer"),
        (lambda g: g.attrs.__setitem__("n_done", -3), "n_done = -3 is not an integer >= 0"),
        (lambda g: g.attrs.__setitem__("n_done", 9), "n_done = 9 but"),
        (lambda g: g.attrs.__setitem__("level", 0.5), "level = 0.5"),
        (lambda g: g.attrs.__setitem__("grid", "{not json"), "grid is not JSON"),
        (lambda g: (g.__delitem__("Q"), g.__setitem__("Q", np.array([b"0", b"1", b"2", b"3"]))), "/Q holds"),
        (lambda g: (g.__delitem__("dp"), g.create_group("dp")), "/dp is a group"),
    ],
)
def test_damaged_run_attributes_browse_calibrate(tmp_path, capsys, walk_here, damage, text):
    """The results file's damage check covers attributes and column types: one line naming the run's
    attribute or dataset, exit 2, the file unchanged (they were tracebacks). (The files are changed
    through h5py: the check's walk runs in process, `walk_here`.)"""
    f = results_file(tmp_path / "r.h5")
    with h5py.File(f, "a") as h:
        damage(h[RUN])
    before = f.read_bytes()
    for argv in (["browse", f], ["browse", f, RUN], ["calibrate", f, "--methods", "a", "--straight", "paper"]):
        one_line_error(capsys, argv, argv[0], "is damaged", text)
    assert f.read_bytes() == before


# ---- item 16: hangs ---------------------------------------------------------------------------------
def test_inputs_that_hung_end_at_once(tmp_path):
    """study --resume onto a FIFO, peristaltic --frequency / --ripple 1e308, solve --knot of 400 units:
    one line and exit 2 in seconds (they hung). Real command lines, in parallel, each with a time limit."""
    fifo = tmp_path / "fifo.h5"
    os.mkfifo(fifo)
    st = study_file(tmp_path / "s.toml")
    knot = "[" + " ".join(str(i) for i in range(1, 801)) + "]"
    cases = {
        "study": (["study", st, "-o", fifo, "--resume"], "not a regular file"),
        "peristaltic": (["peristaltic", "--frequency", "1e308"], "argument --frequency: 1e+308 Hz: must be in [0.01"),
        "peristaltic ": (["peristaltic", "--ripple", "1e308"], "argument --ripple: 1e+308: must be in [0, 1]"),
        "solve": (["solve", "paper_conforming", "--knot", knot, "--dp", "1kPa"], "400 units; a first-principles"),
    }
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    procs = {
        name: subprocess.Popen(
            [sys.executable, "-m", "fsi_knot", *map(str, argv)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            text=True,
            env=env,
        )
        for name, (argv, _) in cases.items()
    }
    try:
        for name, proc in procs.items():
            try:
                out, err = proc.communicate(timeout=90)
            except subprocess.TimeoutExpired:
                pytest.fail(f"{name}: did not end (a hang)")
            lines = err.strip().splitlines()
            assert proc.returncode == 2 and out == "" and len(lines) == 1, (name, err[-2000:])
            assert lines[0].startswith(f"fsi-knot {name.strip()}: error: ") and cases[name][1] in lines[0], lines
    finally:
        for proc in procs.values():
            proc.kill()


# ---- item 18: writes that should be refusals ---------------------------------------------------------
def test_calibrate_refuses_a_reduced_run(tmp_path, capsys):
    f = results_file(tmp_path / "r.h5", runs=("reduced", "lubrication"))
    before = f.read_bytes()
    for run in ("runs/paper_conforming/k12/reduced", "paper_conforming/k12/reduced"):
        one_line_error(
            capsys, ["calibrate", f, "--run", run, "--store", "--straight", "paper"], "calibrate", "a reduced run"
        )
    assert f.read_bytes() == before


def test_a_study_whose_limits_leave_no_run_is_refused(tmp_path, capsys):
    st = tmp_path / "none.toml"
    st.write_text(
        '[study]\nscenes = ["paper_conforming"]\nfidelities = ["stokes"]\nknots = ["[1342]"]\n'
        "max_units = {stokes = 1}\n"
    )
    out = tmp_path / "o.h5"
    one_line_error(capsys, ["study", st, "-o", out], "study", "has no runs", "study.max_units = {stokes = 1}")
    assert not out.exists()


# ---- item 19: one-line errors ----------------------------------------------------------------------
def test_fifo_outputs_are_one_line(tmp_path, capsys):
    fifo = tmp_path / "out.h5"
    os.mkfifo(fifo)
    f = results_file(tmp_path / "r.h5")
    st = study_file(tmp_path / "s.toml")
    png = tmp_path / "fig.png"
    os.mkfifo(png)
    for argv in (
        ["study", st, "-o", fifo],
        ["reduced-study", "-o", fifo],
        ["law", "paper_conforming", "-o", fifo],
        ["compare-experiments", "-o", fifo],
        ["calibrate", f, "--straight", "paper", "-o", fifo],
        ["browse", f, "--plot", png],
        ["calibrate", f, "--straight", "paper", "--plot", png],
    ):
        one_line_error(capsys, argv, argv[0], "is not a regular file (a FIFO)")


def test_calibrate_on_runs_without_usable_points_is_one_line(tmp_path, capsys):
    """All-NaN runs: the error alone (no WARNING line before it, as there used to be)."""
    f = results_file(tmp_path / "r.h5", runs=("lubrication", "stokes"), Q=lambda dp: np.nan)
    one_line_error(capsys, ["calibrate", f, "--straight", "paper"], "calibrate", "no run has 3 or more usable points")


# ---- item 20: decided and documented -------------------------------------------------------------------
@pytest.mark.parametrize(
    "knot, text",
    [
        ("[１２]", "invalid characters '１２'"),  # fullwidth digits
        ("[١٢]", "invalid characters"),  # Arabic-Indic digits
        ("[1,,2]", "an empty label between separators"),
        ("[ab]", "channel letters are capitals (write '[AB]')"),
    ],
)
def test_knot_notation_is_refused_alike_everywhere(tmp_path, capsys, knot, text):
    one_line_error(capsys, ["reduced", knot], "reduced", text)
    one_line_error(capsys, ["solve", "paper_conforming", "--knot", knot, "--dp", "1kPa"], "solve", text)
    scene = tmp_path / "k.toml"
    scene.write_text(f'knot = "{knot}"\n')
    one_line_error(capsys, ["rectifier", scene], "rectifier", text)


def test_letter_knots_of_several_units_are_refused_alike(capsys):
    """`reduced` took "[ABCD]" as [1234] while `solve` refused it: both refuse it now."""
    for argv in (["reduced", "[ABCD]"], ["solve", "paper_conforming", "--knot", "[ABCD]", "--dp", "1kPa"]):
        one_line_error(capsys, argv, argv[0], "'[ABCD]': letters label non-identical units", "'[1234]'")
    assert main(["reduced", "[AB]", "paper_rectifier", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["knot"] == "[AB]"


def test_reduced_law_refuses_scene_and_shape(law_file, capsys):
    """A law file fixes the device: --scene, SCENE and --shape with --law are refused (they were ignored)."""
    for argv, option in (
        (["[1342]", "--law", law_file, "--shape", "rectangular"], "--shape 'rectangular' with --law"),
        (["[1342]", "paper_rectangular", "--law", law_file], "SCENE 'paper_rectangular' with --law"),
        (["[1342]", "--law", law_file, "--scene", "paper_conforming"], "SCENE 'paper_conforming' with --law"),
    ):
        one_line_error(capsys, ["reduced", *argv], "reduced", option)


# ---- issue 38, item 5: the CLI shows its work ------------------------------------------------------
def test_every_command_has_a_description_and_an_example():
    parser = build_parser()
    assert set(parser.commands) >= {"scenes", "solve", "calibrate", "law", "compare-experiments", "study"}
    for name, p in parser.commands.items():
        assert p.description and len(p.description) > 40, name
        assert p.epilog and p.epilog.startswith("example") and f"fsi-knot {name}" in p.epilog, name
        assert "-v" in p.format_help() and "--no-progress" in p.format_help(), name


def test_global_options_anywhere(capsys):
    for argv in (
        ["-v", "--no-progress", "reduced", "[12]", "--dp", "1kPa", "--json"],
        ["reduced", "[12]", "--dp", "1kPa", "--json", "-v", "--no-progress"],
        ["reduced", "-vv", "[12]", "--no-progress", "--dp", "1kPa", "--json"],
    ):
        assert main(argv) == 0, argv
        assert json.loads(capsys.readouterr().out)["knot"] == "[12]"
    args = build_parser().parse_args(["-v", "study", "s.toml", "-v", "--no-progress"])
    assert args.verbose == 1 and args.no_progress
    args = build_parser().parse_args(["-vv", "law", "paper_conforming", "-o", "x.h5"])
    assert args.verbose == 2 and not args.no_progress


def test_physical_options_take_units(capsys):
    assert (
        main(["peristaltic", "--frequency", "1.4Hz", "--ripple", "100%", "--configurations", "baseline", "--json"]) == 0
    )
    setup = json.loads(capsys.readouterr().out)["setup"]
    assert setup["frequency"] == 1.4 and setup["ripple"] == 1.0
    p = build_parser()
    assert p.parse_args(["solve", "x", "--dp", "1kPa", "--eps-gap", "2%"]).eps_gap == pytest.approx(0.02)
    assert p.parse_args(["law", "x", "-o", "l.h5", "--refine", "5%", "--dp-max", "40kPa"]).refine == pytest.approx(0.05)
    one_line_error(capsys, ["peristaltic", "--frequency", "3 m"], "peristaltic", "'3 m' is not a frequency")


def test_one_way_to_name_a_scene(capsys):
    """A positional SCENE (file or shipped name) in every command that takes a scene; --scene kept."""
    for argv in (["reduced", "[12]", "paper_rectangular"], ["reduced", "[12]", "--scene", "paper_rectangular"]):
        assert main([*argv, "--dp", "1kPa", "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["scene"] == "paper_rectangular"
    assert main(["rectifier", "paper_rectifier", "--amplitude", "5kPa", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scene"] == "paper_rectifier"
    assert main(["peristaltic", "paper_rectangular", "--configurations", "baseline", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scene"] == "paper_rectangular"
    p = build_parser()
    for argv in (["reduced-study", "paper_rectangular"], ["compare-experiments", "paper_rectangular"]):
        assert p.parse_args(argv).scene == "paper_rectangular"
    one_line_error(capsys, ["reduced", "[12]", "a.toml", "--scene", "b.toml"], "reduced", "name the scene once")


def test_scenes_are_listed_and_a_wrong_name_lists_them(capsys):
    from fsi_knot.core.resources import shipped_scenes

    assert main(["scenes", "--json"]) == 0
    names = [s["name"] for s in json.loads(capsys.readouterr().out)["scenes"]]
    assert names == shipped_scenes() and "paper_conforming" in names
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    assert all(n in out for n in names)
    for argv in (["solve", "paper_conformnig", "--dp", "1kPa"], ["reduced", "[12]", "paper_conformnig"]):
        one_line_error(capsys, argv, argv[0], "'paper_conformnig' does not exist", *names)


def test_calibrate_writes_only_where_told(tmp_path, capsys):
    """No --store and no -o: nothing written (it used to store /calibration in the file it read);
    --store: into the file; -o: into that file only. Each says where. A progress bar on stderr.
    (A stand-in run: the reduced model's own curve of the paper's scene, 1.5 times stronger.)"""
    from fsi_knot.core.scene import Scene, scene_to_toml
    from fsi_knot.reduced.network import KnotNetwork

    sc = Scene.paper()
    net = KnotNetwork(sc.knot, sc.device, sc.fluid, sc.reduced)
    f = results_file(tmp_path / "r.h5", Q=lambda dp: 1.5 * float(net.Q(dp)), scene=scene_to_toml(sc))
    before = f.read_bytes()
    argv = ["calibrate", str(f), "--methods", "a", "--straight", "paper"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert f.read_bytes() == before and "not stored (--store" in out
    assert "calibrate" in err and "1/1" in err  # the bar: one step per run
    other = tmp_path / "fits.h5"
    assert main([*argv, "-o", str(other), "--no-progress"]) == 0
    out, err = capsys.readouterr()
    assert f.read_bytes() == before and f"in {other}" in out and err == ""
    with h5py.File(other, "r") as h:
        assert "calibration/paper_conforming/k12/lubrication_L0/a-paper-paper" in h
    assert main([*argv, "--store", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    fit = "/calibration/paper_conforming/k12/lubrication_L0/a-paper-paper"
    assert d["stored_in"] == str(f) and d["stored"] == [fit]
    with h5py.File(f, "r") as h:
        assert "calibration/paper_conforming/k12/lubrication_L0/a-paper-paper" in h
    one_line_error(capsys, [*argv, "--store", "-o", other], "calibrate", "not allowed with argument")


def make_variable(text: str, name: str) -> str:
    """The value of the Makefile variable ``name`` (a one-line ``NAME = value``)."""
    import re

    (value,) = re.findall(rf"^{name} \??= (.*)$", text, flags=re.M)
    return value


def test_makefile_command_lines_parse():
    """Every `fsi-knot` line of the Makefile parses with today's options (`make study` and `make
    calibrate` store the calibration with --store)."""
    import re
    import shlex

    text = (ROOT / "Makefile").read_text()
    lines = [line.split("$(FSI) ", 1)[1] for line in text.splitlines() if "$(FSI) " in line and "@echo" not in line]
    assert lines
    parser = build_parser()
    for line in lines:
        line = line.replace("$(STUDY_FLAGS)", "--force")
        line = line.replace("$(CAL)", make_variable(text, "CAL"))
        line = re.sub(r"\$\((\w+)\)", lambda m: {"RESULTS": "results"}.get(m.group(1), "x"), line)
        args = parser.parse_args(shlex.split(line))
        if args.command == "calibrate":
            assert args.store, line


# ---- issue 35, item 1 and issue 38, item 5: solve --membrane/--walls, with its progress ------------
def test_solve_membrane_and_walls_options(capsys):
    from fsi_knot.cli.solve import scene_with_overrides

    p = build_parser()
    args = p.parse_args(
        ["solve", "paper_conforming", "--dp", "1kPa", "--membrane", "neo-hookean", "--walls", "compliant"]
    )
    scene = scene_with_overrides(args)
    assert scene.device.membrane.model == "neo-hookean" and scene.device.walls.model == "compliant"
    args = p.parse_args(["solve", "paper_conforming", "--dp", "1kPa"])
    assert scene_with_overrides(args).device.membrane.model == "fvk"
    one_line_error(
        capsys, ["solve", "paper_conforming", "--dp", "1kPa", "--walls", "soft"], "solve", "argument --walls: invalid"
    )


@pytest.mark.fem
def test_solve_shows_its_work():
    """One lubrication point (the real command line: its logging, not pytest's): a progress bar on
    stderr (per point), with -v (after the command) each coupling iteration logged above the bar,
    not through it; the header names the membrane law and the walls it used."""
    pytest.importorskip("fsi_knot.fem.compat")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    argv = ["solve", "paper_conforming", "--dp", "2kPa", "--fidelity", "lubrication", "--membrane", "neo-hookean"]
    r = subprocess.run(
        [sys.executable, "-m", "fsi_knot", *argv, "-v"], capture_output=True, text=True, timeout=300, env=env
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "neo-hookean membrane, rigid walls" in r.stdout
    assert "solve paper_conforming [12]" in r.stderr and "1/1" in r.stderr
    logged = [line for line in r.stderr.split("\n") if "iteration 1:" in line]
    assert logged and all(line.split("\r")[-1].startswith("INFO ") for line in logged), logged
