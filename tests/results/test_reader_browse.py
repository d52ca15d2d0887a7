"""``fsi-knot browse`` and `fsi_knot.browse`: listings, run tables in user units, JSON, figures, bad input.

Most tests use synthetic files written with plain h5py in the layout of `fsi_knot.study` (fast);
one FEM test writes a real study through the library.
"""

import json
import math
import subprocess
import sys
from dataclasses import dataclass

import h5py
import numpy as np
import pytest

from fsi_knot.cli import main
from fsi_knot.cli.browse import format_grid_value, run_table
from fsi_knot.core.errors import InputError
from fsi_knot.core.scene import Scene, scene_to_toml
from fsi_knot.results import reader as B
from fsi_knot.results import runs as R
from fsi_knot.results.schema import part_path
from fsi_knot.results.writer import RunWriter, create_store
from fsi_knot.study.scheduler import merge_parts

SCENE_TEXT = scene_to_toml(Scene.paper())
RUN = "runs/paper_conforming__membrane.E=600000/k12/lubrication_L0"


def _mesh(n=7, w=0.96e-3):
    x = np.linspace(-w / 2, w / 2, n)
    X, Z = np.meshgrid(x, x, indexing="ij")
    pts = np.column_stack([X.ravel(), Z.ravel()])
    cells = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1
            cells += [(a, b, c), (a, c, d)]
    return pts, np.array(cells, np.int32)


@dataclass
class _Curve:  # what the writer reads of a reduced curve
    dp: np.ndarray
    Q: np.ndarray
    knot: str = "[12]"
    category: str = "serial"
    Q_limit: float = 4.2e-8
    Q_at_dp_max: float = 4.2e-8 * np.tanh(3.0)
    dp_max: float = 30e3
    dp_actuation: float = 3e3
    R_linear: float = 1e12


@dataclass
class _Record:  # one coupling iteration
    iteration: float
    residual: float
    q_change: float
    Q: float
    omega: float


def write_run(
    path,
    run,
    fidelity,
    level,
    *,
    n_points=4,
    n_done=None,
    failed=(),
    grid=None,
    fields=False,
    scene_id="paper_conforming",
    q_scale=1e-11,
    history=True,
):
    """One run through the results writer (values are made up); ``n_done < n_points`` leaves it running."""
    n_done = n_points if n_done is None else n_done
    w = RunWriter(path, run)
    rdp = np.linspace(0.0, 30e3, n_points)
    pts, cells = _mesh()
    w.start(
        {
            "scene": SCENE_TEXT,
            "scene_name": "paper_conforming",
            "scene_id": scene_id,
            "knot": "[12]",
            "fidelity": fidelity,
            "level": level,
            "grid": grid or {},
            "n_points": n_points,
        },
        reduced_curve=_Curve(rdp, 4.2e-8 * np.tanh(rdp / 1e4)),
        fields_mesh=(pts, cells, len(pts)) if fields else None,
        extra={"fluid_dofs": 1234, "membrane_dofs": 321, "setup_time": 0.1} if fidelity != "reduced" else {},
    )
    bump = np.cos(np.pi * pts[:, 0] / 0.96e-3) * np.cos(np.pi * pts[:, 1] / 0.96e-3)
    for i, dp in enumerate(rdp[:n_done]):
        Q = 4.2e-8 * np.tanh(dp / 1e4) if fidelity == "reduced" else q_scale * dp
        point = {
            "dp": dp,
            "Q": Q,
            "converged": i not in failed,
            "coupling_iterations": 5,
            "wall_time": 0.5,
            "dp_m_mean": 0.5 * dp,
            "zeta_max": 1e-8 * dp,
            "min_gap_ratio": 1 - dp / 60e3,
        }
        maps = (
            {"zeta": 1e-8 * dp * bump, "q": 0.5 * dp + 100 * pts[:, 1] / 1e-3 * dp / 1e3, "zeta_dofs": 1e-8 * dp * bump}
            if fields
            else None
        )
        hist = [_Record(k, 1.0, 1.0, Q, 0.5) for k in range(3)] if history else ()
        w.append(point, hist, maps, failure="made up" if i in failed else None)
    if n_done == n_points:
        w.finish()


def new_file(path, study_name="synthetic"):
    create_store(path, {"study": "", "study_name": study_name})
    return path


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """2 grid values x (reduced, lubrication L0 with failed point 2 and fields, stokes L0 running 2/4 points)."""
    path = tmp_path_factory.mktemp("browse") / "synthetic.h5"
    new_file(path)
    for E in (600000, 1200000):
        sid = f"paper_conforming__membrane.E={E}"
        grid = {"membrane.E": float(E)}
        write_run(path, f"runs/{sid}/k12/reduced", "reduced", -1, grid=grid, scene_id=sid)
        write_run(
            path, f"runs/{sid}/k12/lubrication_L0", "lubrication", 0, grid=grid, scene_id=sid, failed=(2,), fields=True
        )
        write_run(path, f"runs/{sid}/k12/stokes_L0", "stokes", 0, grid=grid, scene_id=sid, n_done=2, fields=True)
    with h5py.File(path, "a") as f:
        f.create_group("calibration/paper_conforming__membrane.E=600000").attrs["L_eff"] = 3.5e-4
    return path


# ---- library --------------------------------------------------------------------------------------
def test_list_runs_records(synthetic):
    with B.open_results(synthetic) as f:
        recs = B.list_runs(f)
        assert len(recs) == 6 and len({r.path for r in recs}) == 6
        assert not any(r.path.endswith("/reduced/reduced") or "/reduced/" in r.path.split("k12")[1] for r in recs)
        r = next(r for r in recs if r.path == RUN)
        assert (r.fidelity, r.level, r.knot, r.status, r.n_done, r.n_points) == ("lubrication", 0, "[12]", "done", 4, 4)
        assert r.grid == {"membrane.E": 600000.0} and r.failed == [2] and r.has_fields
        assert r.dp_max == 30e3 and r.Q_at_dp_max == pytest.approx(3e-7)
        assert r.Q_reduced_at_dp_max == pytest.approx(4.2e-8 * np.tanh(3.0))
        st = next(r for r in recs if r.fidelity == "stokes")
        assert st.status == "running" and (st.n_done, st.n_points) == (2, 4) and st.dp_max == 10e3
        assert B.status_counts(recs) == {"done": 4, "running": 2, "failed_points": 2, "runs_with_failures": 2}
        # selection: group path, prefix without runs/, glob, substring, status
        assert len(B.list_runs(f, "paper_conforming__membrane.E=600000/k12")) == 3
        assert len(B.list_runs(f, "runs/paper_conforming__membrane.E=1")) == 3  # string prefix
        assert [r.fidelity for r in B.list_runs(f, filter="*stokes_L0")] == ["stokes", "stokes"]
        assert len(B.list_runs(f, filter="lubrication")) == 2
        assert len(B.list_runs(f, filter="running")) == 2
        assert len(B.select_runs(recs, "paper_conforming__membrane.E=600000", "*_L0")) == 2


def test_run_table_user_units(synthetic):
    with B.open_results(synthetic) as f:
        t = run_table(B.get_run(f, RUN))
    # point 1: dp = 10 kPa; Q = 1e-11 * 1e4 = 1e-7 m^3/s = 1e-7 * 1e6 ml * 60 /min = 6 ml/min
    assert t["dp"][1] == pytest.approx(10.0)
    assert t["Q"][1] == pytest.approx(6.0)
    assert t["Q_reduced"][1] == pytest.approx(4.2e-8 * np.tanh(1.0) * 6e7)
    assert t["dp_m"][1] == pytest.approx(5.0)  # 5000 Pa
    assert t["zeta_max"][1] == pytest.approx(100.0)  # 1e-4 m = 100 µm
    assert t["gap_ratio"][1] == pytest.approx(1 - 1 / 6)
    assert list(t["converged"]) == [True, True, False, True]
    assert format_grid_value("membrane.E", 6e5) == "600 kPa"
    assert format_grid_value("membrane.thickness", 35e-6) == "35 µm"


def test_point_fields_and_range(synthetic):
    with B.open_results(synthetic) as f:
        g = B.get_run(f, RUN)
        p = R.point_fields(g, -1)
        assert p["index"] == 3 and p["zeta"].shape == (49,) and p["cells"].shape[1] == 3
        assert p["window"] == pytest.approx((0.96e-3, 0.96e-3))
        assert R.point_fields(g, 0)["index"] == 0
        rect = {"channel": {"upper": {"width": 1e-3}, "lower": {"width": 0.5e-3}}}
        assert R.window_size(rect) == (0.5e-3, 1e-3)  # x spans the lower width, z the upper one
        with pytest.raises(InputError, match="valid -4..3"):
            R.point_fields(g, 4)
        with pytest.raises(InputError, match="no stored membrane fields"):
            R.point_fields(B.get_run(f, RUN.replace("lubrication_L0", "reduced")), 0)


# ---- command line ---------------------------------------------------------------------------------
def test_cli_listing(synthetic, capsys):
    assert main(["browse", str(synthetic)]) == 0
    out = capsys.readouterr().out
    assert out.count("runs/paper_conforming__") == 6
    assert "membrane.E" in out and "600 kPa" in out and "1.2 MPa" in out
    assert "6 run(s): 4 done, 2 running; 2 failed point(s) in 2 run(s)" in out
    assert "calibration: 1 group(s): calibration/paper_conforming__membrane.E=600000" in out
    assert main(["browse", str(synthetic), "paper_conforming__membrane.E=600000/k12"]) == 0
    assert sum(line.startswith("runs/") for line in capsys.readouterr().out.splitlines()) == 3


def test_cli_run_table(synthetic, capsys):
    assert main(["browse", str(synthetic), RUN]) == 0
    out = capsys.readouterr().out
    for text in (
        "fidelity lubrication, level 0",
        "membrane.E = 600 kPa",
        "dofs: fluid 1234, membrane 321",
        "dp [kPa]",
        "Q [ml/min]",
        "Q red [ml/min]",
        "zeta_max [µm]",
        "gap ratio",
        "not converged: point(s) 2",
    ):
        assert text in out, text
    row1 = next(line.split() for line in out.splitlines() if line.split()[:2] == ["1", "10"])
    assert row1[:6] == ["1", "10", "6", f"{4.2e-8 * np.tanh(1.0) * 6e7:.4g}", "5", "100"]
    row2 = next(line.split() for line in out.splitlines() if line.split()[:2] == ["2", "20"])
    assert row2[8] == "NO" and row1[8] == "yes" and row1[-1] == "-"  # point 2 did not converge; no flags


def test_cli_json(synthetic, capsys):
    assert main(["browse", str(synthetic), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert len(d["runs"]) == 6 and d["counts"]["running"] == 2
    rec = next(r for r in d["runs"] if r["path"] == RUN)
    assert rec["Q_at_dp_max"] == pytest.approx(3e-7) and rec["failed"] == [2]
    assert main(["browse", str(synthetic), RUN, "--json", "--point", "1"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["runs"][0]["path"] == RUN and d["datasets"]["dp"] == [0.0, 10e3, 20e3, 30e3]
    assert d["units"]["Q"] == "m^3/s" and d["datasets"]["zeta_center"] == [None] * 4  # NaN -> null
    assert d["point"]["index"] == 1 and len(d["point"]["zeta"]) == 49 and len(d["history"]) == 4


def test_cli_plots(synthetic, tmp_path, capsys):
    qdp = tmp_path / "qdp.png"
    assert main(["browse", str(synthetic), RUN, "--plot", str(qdp)]) == 0  # a run: its group
    assert qdp.stat().st_size > 20_000
    grp = tmp_path / "grp.png"
    assert main(["browse", str(synthetic), "paper_conforming__membrane.E=1200000/k12", "--plot", str(grp)]) == 0
    assert grp.stat().st_size > 20_000
    maps = tmp_path / "maps.png"
    assert main(["browse", str(synthetic), RUN, "--point", "--plot", str(maps)]) == 0  # default: last point
    assert maps.stat().st_size > 30_000 and "point 3" in capsys.readouterr().out
    maps0 = tmp_path / "maps0.png"  # uniform fields at dp = 0
    assert (
        main(["browse", str(synthetic), RUN.replace("lubrication", "stokes"), "--point", "-2", "--plot", str(maps0)])
        == 0
    )
    assert maps0.stat().st_size > 20_000


def test_many_runs_list_reads_little_and_is_compact(tmp_path, capsys, monkeypatch):
    path = tmp_path / "many.h5"
    new_file(path, "many")
    with h5py.File(path, "a") as f:
        for i in range(30):
            sid = f"paper_conforming__membrane.E={6e5 + 1e4 * i:.6g}"
            grid = {"membrane.E": 6e5 + 1e4 * i}
            write_run(f, f"runs/{sid}/k12/reduced", "reduced", -1, grid=grid, scene_id=sid, n_points=21, history=False)
            write_run(
                f,
                f"runs/{sid}/k12/lubrication_L0",
                "lubrication",
                0,
                grid=grid,
                scene_id=sid,
                n_points=21,
                failed=(3,) if i % 10 == 0 else (),
                history=False,
            )
            write_run(
                f,
                f"runs/{sid}/k12/stokes_L1",
                "stokes",
                1,
                grid=grid,
                scene_id=sid,
                n_points=21,
                n_done=21 if i % 4 else 7,
                history=False,
            )
    # the listing reads a few columns per run, never the whole file: count the dataset reads
    # (a measure of work that does not depend on the machine; timings belong in bench/)
    reads = []
    getitem = h5py.Dataset.__getitem__
    monkeypatch.setattr(h5py.Dataset, "__getitem__", lambda ds, key: reads.append(ds.name) or getitem(ds, key))
    assert main(["browse", str(path)]) == 0
    monkeypatch.undo()
    out = capsys.readouterr().out
    per_run = {}
    for name in reads:
        per_run.setdefault(name.rsplit("/", 1)[0], set()).add(name.rsplit("/", 1)[1])
    assert max(len(v) for v in per_run.values()) <= 8, max(per_run.values(), key=len)
    assert not any("history" in n or "fields" in n for n in reads)
    lines = out.splitlines()
    assert sum(line.startswith("runs/") for line in lines) == 90 and len(lines) < 90 + 15
    assert "90 run(s): 82 done, 8 running; 3 failed point(s) in 3 run(s)" in out
    assert main(["browse", str(path), "--filter", "*stokes_L1", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["runs"]) == 30


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "fsi_knot", "browse", *args], capture_output=True, text=True, timeout=120
    )


def test_bad_input_exit_2_one_line(synthetic, tmp_path):
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = 1
    text = tmp_path / "t.h5"
    text.write_text("not hdf5")
    cases = [
        ([str(tmp_path / "missing.h5")], "does not exist"),
        ([str(text)], "not a readable HDF5 file"),
        ([str(plain)], "not an fsi-knot results file"),
        ([str(synthetic), "runs/nope"], "no run at or under it"),
        ([str(synthetic), RUN + "/dp"], "is a dataset"),
        ([str(synthetic), RUN, "--point", "9"], "--point 9"),
        ([str(synthetic), "--point", "0"], "--point needs PATH to be a run"),
        ([str(synthetic), "--plot", str(tmp_path / "x.png")], "needs one scene/knot group"),
    ]
    for args, message in cases:
        r = run_cli(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1 and message in r.stderr, (args, r.stderr)


def test_unmerged_mpi_part_files_are_named_not_hidden(tmp_path, capsys):
    """A study under MPI keeps each rank's runs in a part file until it ends (or is resumed): the
    listing says so, the part file itself says what it is, and a merge makes the note go."""
    out = new_file(tmp_path / "s.h5")
    write_run(out, "runs/a/k12/lubrication_L0", "lubrication", 0, scene_id="a")
    part = part_path(out, 1)
    h5py.File(part, "w").close()  # as a rank starts it: no file-level attributes
    write_run(part, "runs/b/k12/stokes_L0", "stokes", 0, n_done=1, scene_id="b")
    (tmp_path / "s.h5.partial").write_text("not a part file")
    assert main(["browse", str(out)]) == 0
    text = capsys.readouterr().out
    assert "1 run(s)" in text and "note: 1 MPI part file(s) beside it (s.h5.part1) hold runs" in text
    assert main(["browse", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["parts"] == [str(part)]
    r = run_cli(str(part))
    assert r.returncode == 2 and "is the part file of rank 1 of a study under MPI" in r.stderr
    assert repr(str(out)) in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = run_cli(str(out), "runs/b")
    assert r.returncode == 2 and "1 MPI part file(s) beside it hold runs not merged yet" in r.stderr
    merge_parts(out)
    assert not part.exists() and main(["browse", str(out)]) == 0
    text = capsys.readouterr().out
    assert "2 run(s)" in text and "part file" not in text


# ---- a real study written through the library ----------------------------------------------------
@pytest.mark.fem
def test_library_study_roundtrip(tmp_path, capsys):
    pytest.importorskip("fsi_knot.fem.compat")
    from fsi_knot.study.runner import run_study
    from fsi_knot.study.spec import load_study

    st = tmp_path / "s.toml"
    st.write_text(
        '[study]\nname = "t"\nscenes = ["paper_conforming"]\nfidelities = ["reduced", "lubrication"]\n'
        'levels = [0]\n[pressure]\nmin = 0\nmax = "20 kPa"\npoints = 3\n'
    )
    out = tmp_path / "t.h5"
    run_study(load_study(st), out, progress=False)
    assert main(["browse", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {r["fidelity"] for r in d["runs"]} == {"reduced", "lubrication"} and len(d["runs"]) == 2
    lub = next(r for r in d["runs"] if r["fidelity"] == "lubrication")
    with h5py.File(out, "r") as f:
        q_si = f[lub["path"]]["Q"][1]
    assert main(["browse", str(out), lub["path"]]) == 0
    row = next(line.split() for line in capsys.readouterr().out.splitlines() if line.split()[:2] == ["1", "10"])
    assert float(row[2]) == pytest.approx(q_si * 6e7, rel=1e-3)
    png = tmp_path / "m.png"
    assert main(["browse", str(out), lub["path"], "--point", "-1", "--plot", str(png)]) == 0
    assert png.stat().st_size > 30_000
    png = tmp_path / "q.png"
    assert main(["browse", str(out), lub["path"].rsplit("/", 1)[0], "--plot", str(png)]) == 0
    assert png.stat().st_size > 20_000
    assert math.isfinite(lub["Q_reduced_at_dp_max"])


# ---- validity flags and stored warnings -----------------------------------------------------------
def test_browse_shows_validity_and_warnings(tmp_path, capsys):
    """A run's stored warnings and each point's validity flags are visible in browse (text and JSON),
    and the listing counts the points outside the models' assumptions."""
    from fsi_knot.results.schema import VALIDITY_FLAGS

    path = new_file(tmp_path / "v.h5")
    bit = {name: 1 << i for i, name in enumerate(VALIDITY_FLAGS)}
    masks = [0, bit["reynolds"], bit["reynolds"] | bit["slope"], 0]
    msgs = ["reduced Reynolds number 14 > 1.0 at dp = 1e+04 Pa: inertia", "membrane slope 0.56 > 0.5 at dp = 2e+04 Pa"]
    w = RunWriter(path, RUN)
    w.start(
        {
            "scene": SCENE_TEXT,
            "scene_name": "paper_conforming",
            "scene_id": RUN.split("/")[1],
            "knot": "[12]",
            "fidelity": "lubrication",
            "level": 0,
            "grid": {},
            "n_points": 4,
        }
    )
    for i, m in enumerate(masks):
        w.append(
            {"dp": 1e4 * i, "Q": 1e-11 * i, "converged": True, "validity": m},
            warnings=msgs[i - 1 : i] if i in (1, 2) else (),
        )
    w.finish()
    write_run(path, "runs/paper_conforming/k12/reduced", "reduced", -1)  # validity 0 everywhere
    assert main(["browse", str(path), RUN]) == 0
    out = capsys.readouterr().out
    rows = {
        line.split()[0]: line.split() for line in out.splitlines() if line.split()[:1] in (["0"], ["1"], ["2"], ["3"])
    }
    assert "validity" in out
    assert [rows[k][-1] for k in "0123"] == ["-", "reynolds", "reynolds,slope", "-"]
    assert "warnings stored with the run (2):" in out and all(m in out for m in msgs)
    assert main(["browse", str(path)]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith(RUN))
    assert "outside" in out and line.split()[6] == "2"  # path, membrane, walls, status, points, failed, outside
    assert "2 point(s) outside the models' assumptions in 1 run(s)" in out
    assert main(["browse", str(path), RUN, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["warnings"] == msgs and d["run"]["n_outside"] == 2 and d["datasets"]["validity"] == masks
    assert main(["browse", str(path), "--json"]) == 0
    recs = {r["path"]: r for r in json.loads(capsys.readouterr().out)["runs"]}
    assert recs[RUN]["warnings"] == msgs and recs["runs/paper_conforming/k12/reduced"]["n_outside"] == 0


def test_unsteady_points_are_stored_and_shown_as_time_means(tmp_path, capsys):
    """A point of the unsteady rung keeps its flag, rms, frequency and integrated time in the file
    (`schema.POINT_COLUMNS`), and browse marks it: 'mean' in the conv column and a line naming its
    frequency and rms; a steady point stays 'yes', a failed one 'NO'."""
    path = new_file(tmp_path / "u.h5")
    w = RunWriter(path, RUN)
    w.start(
        {
            "scene": SCENE_TEXT,
            "scene_name": "paper_conforming",
            "scene_id": RUN.split("/")[1],
            "knot": "[12]",
            "fidelity": "navier-stokes",
            "level": 0,
            "grid": {},
            "n_points": 3,
        }
    )
    w.append({"dp": 1e4, "Q": 1e-7, "converged": True})
    w.append(
        {
            "dp": 3e4,
            "Q": 1.6e-7,
            "converged": True,
            "unsteady": True,
            "Q_rms": 3.2e-9,
            "frequency": 212.0,
            "time_integrated": 0.045,
        }
    )
    w.append({"dp": 4e4, "Q": 1.7e-7, "converged": False}, failure="made up")
    w.finish()
    with h5py.File(path) as f:
        g = f[RUN]
        assert list(g["unsteady"][:]) == [0, 1, 0]
        assert g["frequency"][1] == 212.0 and g["frequency"].attrs["units"] == "Hz"
        assert g["Q_rms"][1] == 3.2e-9 and g["time_integrated"][1] == 0.045
    assert main(["browse", str(path), RUN]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.split()[:1] in (["0"], ["1"], ["2"])]
    assert [r[-2] for r in rows] == ["yes", "mean", "NO"]  # conv, then the validity flags
    assert "point 1 (212 Hz, rms 2 % of Q)" in out


def test_browse_names_the_unsteady_point_in_flight(tmp_path, capsys):
    """A run killed (or still running) while integrating an unsteady point: browse names that
    point, its pressure and how far its last checkpoint got (text and JSON); once the point is
    stored, nothing is in flight."""
    path = new_file(tmp_path / "f.h5")
    w = RunWriter(path, RUN)
    attrs = {"scene": SCENE_TEXT, "scene_name": "paper_conforming", "scene_id": RUN.split("/")[1]}
    w.start({**attrs, "knot": "[12]", "fidelity": "navier-stokes", "level": 0, "grid": {}, "n_points": 3})
    w.append({"dp": 1e4, "Q": 1e-7, "converged": True})
    w.checkpoint([(1e4, np.zeros(5))], point=1, elapsed=30.0)
    w.checkpoint_transient({"dp": np.array(3.2e4), "run/t": np.arange(1, 55) * 7e-5}, point=1, elapsed=90.0)
    assert main(["browse", str(path), RUN]) == 0
    out = capsys.readouterr().out
    assert "in flight: point 1 (dp 32 kPa), unsteady, 3.78 ms integrated in 54 steps" in out
    assert main(["browse", str(path), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)["runs"][0]
    assert rec["in_flight"] == {"point": 1, "dp": 3.2e4, "t": pytest.approx(3.78e-3), "steps": 54}
    w.append({"dp": 3.2e4, "Q": 1e-7, "converged": True, "unsteady": 1})
    assert main(["browse", str(path), RUN]) == 0
    assert "in flight" not in capsys.readouterr().out
