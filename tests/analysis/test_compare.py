"""`fsi-knot compare-experiments` (`fsi_knot.analysis.compare`): the secant calibration, the rung, the
numerical error of a point, the junction's relaxation time, the comparison file's rung records."""

import math

import numpy as np
import pytest

from fsi_knot.analysis.compare import (
    Rung,
    calibrate,
    choose_rung,
    discretisation_error,
    membrane_volume,
    point_error,
    relaxation,
    with_constant,
    with_modulus,
)
from fsi_knot.core.errors import InputError, SolverError
from fsi_knot.core.scene import Scene, load_scene
from fsi_knot.results.comparison import read_comparison, write_comparison


def test_with_modulus_changes_only_E():
    sc = Scene.paper("conforming")
    soft = with_modulus(sc, 2e5)
    assert soft.device.membrane.E == 2e5
    assert soft.device.membrane.thickness == sc.device.membrane.thickness
    assert soft.device.upper == sc.device.upper and soft.numerics == sc.numerics


# ---------------------------------------------------------------------------------------- the secant
@pytest.mark.parametrize("power, target", [(0.64, -6.8), (2.5, 7.0), (-1.3, 0.2)])
def test_secant_from_the_stated_value_finds_the_root_of_a_power_law(power, target):
    """`calibrate` from x0 (and x0/2): a power law is a line in (log x, log|f|), so the secant lands
    on the root at its second step, and the returned slope is the exponent."""
    f = lambda x: math.copysign(3.0, target) * x**power
    x, evals, slope = calibrate(f, target, 1.2, rtol=1e-9)
    assert x == pytest.approx((abs(target) / 3.0) ** (1 / power), rel=1e-9)
    assert len(evals) <= 3 and slope == pytest.approx(power, rel=1e-9)


def test_secant_probes_next_to_a_stated_value_that_nearly_meets_the_target():
    """f(x0) 0.3 % off the target: the second evaluation is 1 % from x0 (the least step), not at
    x0/2, and the root is found at the third."""
    f = lambda x: -6.8 * (x / 1.2) ** 0.64 * 1.003
    x, evals, _ = calibrate(f, -6.8, 1.2, rtol=1e-6)
    assert evals[1][0] == pytest.approx(1.2 * math.exp(-0.01), rel=1e-12)
    assert f(x) == pytest.approx(-6.8, rel=1e-6) and len(evals) <= 4


def test_secant_retreats_from_an_evaluation_that_fails():
    """f fails (a point that did not converge) below x = 1.2; its root is at 1.25. The first step
    (slope guess 1 against the true 2, capped at a factor 2) lands at 1.0, fails, and is taken
    again half-way back in log x (1.414); the secant then finds the root. Without retreats the
    failure is the calibration's."""

    def f(x):
        if x < 1.2:
            raise SolverError(f"a point did not converge at {x}")
        return 3.0 * x**2

    target = 3.0 * 1.25**2
    x, evals, slope = calibrate(f, target, 2.0, rtol=1e-9)
    assert x == pytest.approx(1.25, rel=1e-9) and slope == pytest.approx(2.0, rel=1e-6)
    assert evals[1][0] == pytest.approx(math.sqrt(2.0), rel=1e-12) and min(e[0] for e in evals) >= 1.2
    with pytest.raises(SolverError, match="did not converge"):
        calibrate(f, target, 2.0, retreats=0)


def test_secant_keeps_a_bracket_on_a_saturating_law():
    f = lambda x: -(1 + 10 * (1 - math.exp(-x / 3)))
    x, evals, _ = calibrate(f, -8.0, 20.0, rtol=1e-10, max_evaluations=40)
    assert f(x) == pytest.approx(-8.0, rel=1e-9)


def test_secant_refuses_what_it_cannot_fit():
    with pytest.raises(SolverError, match="outside"):  # the root is beyond the bounds
        calibrate(lambda x: x, 1e6, 1.0, bounds=(0.1, 10.0))
    with pytest.raises(SolverError, match="sign"):
        calibrate(lambda x: x, -1.0, 1.0)
    with pytest.raises(SolverError, match="does not change"):
        calibrate(lambda x: 2.0, 1.0, 1.0)


# ---------------------------------------------------------------------------------------- the rung
def test_rung_of_a_knot_of_several_units_is_capped_and_named():
    top = Rung("navier-stokes", "neo-hookean", "compliant", 0)
    assert top.for_knot("[12]") == top and top.for_knot("[AB]") == top
    multi = top.for_knot("[1342]")
    assert (multi.fluid, multi.membrane, multi.walls, multi.window) == ("stokes", "neo-hookean", "compliant", False)
    assert top.name == "navier-stokes/neo-hookean/compliant L0"
    assert multi.name == "stokes/neo-hookean/compliant-segments L0"
    sc = top.apply(Scene.paper("conforming"))
    assert sc.numerics.fidelity == "navier-stokes" and sc.device.membrane.model == "neo-hookean"
    assert sc.device.walls.compliant and sc.device.walls.window


def test_explicit_rung_needs_no_auto():
    rung, info = choose_rung(Scene.paper("conforming"), "lubrication", "fvk", "rigid", 1)
    assert rung == Rung("lubrication", "fvk", "rigid", 1) and "auto" not in info
    with pytest.raises(InputError, match="--membrane"):
        choose_rung(Scene.paper("conforming"), "lubrication", "mooney", "rigid", 0)


def test_with_constant_fits_the_membrane_and_keeps_the_walls():
    """E is the membrane's: the walls keep the stated modulus (a compliant slab does not soften with it)."""
    sc = Scene.paper("conforming")
    soft = with_constant(sc, "E", 3e5)
    assert soft.device.membrane.E == 3e5 and soft.device.walls.elastic(soft.device.membrane)[0] == 1.2e6
    thin = with_constant(sc, "tau", 30e-6)
    assert thin.device.membrane.thickness == 30e-6 and thin.device.membrane.E == sc.device.membrane.E
    with pytest.raises(InputError, match="--constant"):
        with_constant(sc, "nu", 0.4)


# ---------------------------------------------------------------------------------------- the errors
SUMMARY = {
    "conforming": {
        "stokes_L0": {"error": 0.007, "time": 9.0},
        "navier-stokes_L0": {"error": math.inf, "time": 100.0},
        "lubrication_L0": {
            "error": 0.004,
            "time": 0.8,
            "points": [
                {"dp": 2e3, "state": "judged", "error": 0.0003},
                {"dp": 10e3, "state": "judged", "error": 0.0014},
                {"dp": 40e3, "state": "failed"},
            ],
        },
    },
    "rectangular": {"stokes_L0": {"error": 0.02, "time": 9.0}},
}


def test_discretisation_error_from_the_ladder():
    """The worst judged error up to the first ladder pressure covering |dp|; Navier-Stokes without a
    judged error takes Stokes' at its level; a device of two shapes takes the worse."""
    sc = Scene.paper("conforming")
    lub = Rung("lubrication", "fvk", "rigid", 0)
    assert discretisation_error(sc, lub, 1e3, SUMMARY) == pytest.approx(0.0003)
    assert discretisation_error(sc, lub, -8e3, SUMMARY) == pytest.approx(0.0014)
    assert discretisation_error(sc, lub, 40e3, SUMMARY) == pytest.approx(0.0014)  # the failed point has no error
    ns = Rung("navier-stokes", "neo-hookean", "compliant", 0)
    assert discretisation_error(sc, ns, 40e3, SUMMARY) == pytest.approx(0.007)
    rect = load_scene("paper_rectifier")  # rounded over rectangular: the worse of the two
    assert discretisation_error(rect, ns, 40e3, SUMMARY) == pytest.approx(0.02)
    assert math.isnan(discretisation_error(sc, Rung("stokes", "fvk", "rigid", 2), 1e3, SUMMARY))


def test_point_error_adds_what_the_rung_leaves_off():
    """The top rung carries only its discretisation error; the lowest rung adds inertia (from Q),
    finite strain (from the slope) and the walls (from dp), each from its law; a knot of several
    units adds the rigid block round the windows; an effect beyond its law's fitted range counts
    at most 100 % and is named."""
    from fsi_knot.analysis.validity import finite_strain_effect, inertia_effect, reduced_reynolds, walls_effect

    sc = Scene.paper("conforming")
    Q, slope, dp = 2e-8, 0.5, 20e3
    top = point_error(sc, Rung("navier-stokes", "neo-hookean", "compliant", 0), dp, Q, slope, SUMMARY)
    assert set(top) == {"discretisation", "total", "unknown", "extrapolated"} and top["total"] == pytest.approx(0.007)
    low = point_error(sc, Rung("lubrication", "fvk", "rigid", 0), dp, Q, slope, SUMMARY)
    want = 0.0014 + inertia_effect(reduced_reynolds(sc, Q), ("conforming",))
    want += finite_strain_effect(slope, ("conforming",)) + walls_effect(sc, dp)
    assert low["total"] == pytest.approx(want, rel=1e-12)
    seg = point_error(sc, Rung("stokes", "neo-hookean", "compliant", 0, window=False), 40e3, Q, slope, SUMMARY)
    assert seg["window_walls"] == pytest.approx(0.155, rel=1e-12)
    fast = point_error(sc, Rung("lubrication", "neo-hookean", "compliant", 0), dp, 1e-5, slope, SUMMARY)
    assert fast["inertia"] > 1 and "inertia" in fast["extrapolated"] and fast["total"] <= 1.0 + 0.0014 + 1e-12


# ---------------------------------------------------------------------------------------- relaxation
def test_membrane_volume_integrates_p1_exactly():
    """∫ ζ dA of a linear ζ = a + b x + c z over a unit square of two triangles: a + b/2 + c/2."""
    from types import SimpleNamespace

    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    cells = np.array([[0, 1, 2], [0, 2, 3]])
    z = 0.3 + 2.0 * pts[:, 0] - 1.0 * pts[:, 1]
    assert membrane_volume(SimpleNamespace(points=pts, cells=cells, zeta=z)) == pytest.approx(0.3 + 1.0 - 0.5)


def test_relaxation_time_of_a_linear_junction():
    """A junction whose membrane sweeps V = c dp and carries Q = dp / R: τ = R c at every step; the
    switch between ±dp displaces 2 c dp against |Q| T / 2."""
    c, R, T = 2e-15, 3e11, 25.0
    pts = [
        {"knot": "[AB]", "kind": "point", "converged": True, "dp": s * d, "Q": s * d / R, "volume": s * c * d}
        for d in (5e3, 10e3, 40e3)
        for s in (1, -1)
    ]
    r = relaxation(pts, "[AB]", T)
    assert r["tau"] == pytest.approx(R * c, rel=1e-12) and r["ratio"] == pytest.approx(R * c / T, rel=1e-12)
    for sw in r["switch"]:
        assert sw["fraction"] == pytest.approx(2 * c * sw["dp"] / (sw["dp"] / R * T / 2), rel=1e-12)


# ---------------------------------------------------------------------------------------- the file
def test_every_table_records_its_rungs(tmp_path):
    """A comparison file cannot mix rungs without saying so: each table stores the distinct rungs of
    its rows (a row without one is "unstated") and a mixed_rungs flag; its own rung, the points and
    the attributes read back."""
    rows_one = [{"quantity": "flow_rate", "predicted": 1.0, "rung": "stokes/fvk/rigid L0"}] * 2
    rows_two = [
        {"quantity": "flow_rate", "knots": ["[12]"], "rung": "navier-stokes/neo-hookean/compliant L0"},
        {"quantity": "actuation_pressure", "knots": ["[1234]"], "rung": "stokes/neo-hookean/compliant-segments L0"},
        {"quantity": "trend", "knots": []},
    ]
    pts = [
        {"knot": "[AB]", "rung": "stokes/fvk/rigid L0", "dp": -5e3, "Q": -1e-8, "converged": True, "message": "ok"},
        {"knot": "[AB]", "rung": "stokes/fvk/rigid L0", "dp": -1e4, "Q": math.nan, "converged": False, "message": "x"},
    ]
    path = write_comparison(
        tmp_path / "c.h5",
        {"calibration": {"rung": "stokes/fvk/rigid L0", "value": 7.7e5}},
        {"one": rows_one, "two": rows_two},
        points=pts,
        table_attrs={"one": {"rung": "stokes/fvk/rigid L0", "title": "a/b, c"}},
    )
    d = read_comparison(path)
    assert d["table_attrs"]["one"]["rungs"] == ["stokes/fvk/rigid L0"] and d["table_attrs"]["one"]["mixed_rungs"] == 0
    assert d["table_attrs"]["one"]["rung"] == "stokes/fvk/rigid L0" and d["table_attrs"]["one"]["title"] == "a/b, c"
    two = d["table_attrs"]["two"]
    assert two["mixed_rungs"] == 1 and two["rungs"] == [
        "navier-stokes/neo-hookean/compliant L0",
        "stokes/neo-hookean/compliant-segments L0",
        "unstated",
    ]
    assert d["attrs"]["calibration"]["rung"] == "stokes/fvk/rigid L0"
    assert [p["converged"] for p in d["points"]] == [True, False] and d["points"][0]["message"] == "ok"
    assert d["points"][0]["Q"] == -1e-8 and math.isnan(d["points"][1]["Q"])


# ---------------------------------------------------------------------------------------- the command
def test_an_inferred_target_is_refused_before_any_work(tmp_path, capsys):
    """The [12] flow at 40 kPa is inferred through the reduced model: fitting to it would fit one
    model to another. One line, exit 2, no file."""
    from fsi_knot.cli import main

    out = tmp_path / "c.h5"
    for target, text in (
        ("flow_12_at_40kpa", "inferred"),
        ("membrane_youngs_modulus", "not a printed measured"),
        ("x", "no such entry"),
    ):
        assert main(["compare-experiments", "--target", target, "--fidelity", "lubrication", "-o", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and text in err[0], err
    assert not out.exists()


@pytest.mark.slow
def test_calibration_recovers_a_known_modulus_and_records_its_rung(tmp_path, monkeypatch, capsys):
    """The verification of the calibration: a synthetic "measurement" of the rectifier's Q- made by
    the same rung (lubrication L0, FvK, rigid walls) at E = 0.8 MPa replaces the printed -6.8 ml/min;
    `compare-experiments --calibrate-only`, starting from the stated 1.2 MPa, recovers 0.8 MPa
    within the calibration's tolerance (rtol 1e-3 in Q, over the slope d ln|Q|/d ln E). The file
    records the rung of the calibration, of every table and of every row and point."""
    import dataclasses

    import fsi_knot.analysis.compare as C
    from fsi_knot.analysis.experiments import Experiments
    from fsi_knot.cli import main

    monkeypatch.setattr(C, "RECTIFIER_GRID", (20.0, 40.0))  # two points per sweep: enough for Q(-40 kPa)
    E_true = 0.8e6
    rung = Rung("lubrication", "fvk", "rigid", 0)
    curves = C.Curves(load_scene("paper_conforming"), load_scene("paper_rectifier"), rung)
    Q_true = curves.sweep("[AB]", E_true, (-20e3, -40e3))[-1]["Q"]
    ex = C.shipped_experiments()
    synthetic = Experiments(
        ex.schema,
        tuple(dataclasses.replace(e, value=Q_true / C.ML_MIN) if e.id == C.DEFAULT_TARGET else e for e in ex),
    )
    monkeypatch.setattr(C, "shipped_experiments", lambda: synthetic)
    out = tmp_path / "cal.h5"
    argv = ["compare-experiments", "--fidelity", "lubrication", "--membrane", "fvk", "--walls", "rigid", "--level", "0"]
    assert main([*argv, "--calibrate-only", "-o", str(out), "--no-progress"]) == 0
    d = read_comparison(out)
    cal = d["attrs"]["calibration"]
    assert cal["converged"] and cal["stated"] == 1.2e6
    assert cal["value"] == pytest.approx(E_true, rel=1.5e-3 / abs(cal["slope"]))
    assert cal["sigma"] > 0 and cal["rung"] == rung.name == d["attrs"]["rung_name"]
    for name, attrs in d["table_attrs"].items():
        assert attrs["rung"] == ("reduced" if name == "reduced" else rung.name)
        assert attrs["rungs"] == (["reduced"] if name == "reduced" else [rung.name]) and attrs["mixed_rungs"] == 0
    fitted = d["tables"]["fitted"]
    assert all(r["rung"] for r in fitted)
    target = [r for r in fitted if C.DEFAULT_TARGET in r["entries"]]
    assert target and target[0]["role"] == "calibration target"
    assert {p["rung"] for p in d["points"]} == {rung.name} and d["attrs"]["status"] == "done"


def test_a_resumed_sweep_solves_only_the_points_not_stored(monkeypatch):
    """`Curves` with the points of a killed run (read back from its file) solves only the missing
    pressures of the same knot, rung and constant value; a point of another rung or value is not
    taken for one of this run."""
    import fsi_knot.analysis.compare as C

    rung = Rung("lubrication", "fvk", "rigid", 0)
    stored = [
        {"knot": "[12]", "rung": rung.name, "constant": "E", "value": 1.2e6, "dp": 2e3, "Q": 1e-8, "converged": True},
        {"knot": "[12]", "rung": "stokes/fvk/rigid L0", "constant": "E", "value": 1.2e6, "dp": 4e3, "Q": 2e-8,
         "converged": True},
        {"knot": "[12]", "rung": rung.name, "constant": "E", "value": 7e5, "dp": 4e3, "Q": 3e-8, "converged": True},
    ]  # fmt: skip
    solved = []

    def fake_solve(self, knot, value, todo, r):
        solved.append((knot, value, tuple(todo), r.name))
        for dp in todo:
            self.points.append({"knot": knot, "rung": r.name, "constant": "E", "value": value, "dp": dp, "Q": 0.0})

    monkeypatch.setattr(C.Curves, "_solve", fake_solve)
    curves = C.Curves(Scene.paper("conforming"), load_scene("paper_rectifier"), rung, points=list(stored))
    pts = curves.sweep("[12]", 1.2e6, (2e3, 4e3))
    assert solved == [("[12]", 1.2e6, (4e3,), rung.name)]
    assert pts[0]["Q"] == 1e-8 and pts[1]["Q"] == 0.0
    curves.sweep("[12]", 1.2e6, (2e3, 4e3))
    assert len(solved) == 1  # nothing left to solve


def test_rig_rows_of_a_knot_whose_error_reaches_100_percent():
    """A rung that leaves off corrections beyond their laws' ranges can estimate an error >= 100 %:
    the rig's rows then carry an infinite error and say so (the lower bound, the flow scaled by
    1 - e <= 0, has no operating point: it raised ValueError from brentq and ended the run); below
    100 % the error is the rig's half-difference between the flow scaled by 1 ± e."""
    from types import SimpleNamespace

    from fsi_knot.analysis.compare import peristaltic_column
    from fsi_knot.analysis.experiments import load_experiments

    R = 3e11
    dp = np.linspace(0.0, 90e3, 10)

    def flow_with(err):
        pts = [{"dp": d, "Q": d / R, "error": err} for d in dp[1:]]
        return SimpleNamespace(curve=lambda knot: (dp, dp / R, pts))

    curves = SimpleNamespace(rung=Rung("lubrication", "fvk", "rigid", 0))
    ex = load_experiments()
    rows = peristaltic_column(ex, flow_with(1.2), curves, configurations=["[12]"])
    assert rows and all(r.error == math.inf and "unbounded" in r.note for r in rows)
    rows = peristaltic_column(ex, flow_with(0.1), curves, configurations=["[12]"])
    mean = [r for r in rows if r.quantity == "mean_flow"][0]
    assert 0 < mean.error < 0.15 * mean.predicted


class _FakeSolver:
    """A coupled solver that records how it was seeded and converges every point to a state
    that encodes its dp (for `Curves._solve`'s resume)."""

    seeded: list = []
    solved: list = []
    calls: list = []
    kill_at = None
    STATE = {"fluid/upper/w": np.arange(4.0), "run/t": np.array([1e-4, 2e-4]), "zetas/x": np.ones((2, 3))}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def seed(self, points, flow=None, unsteady=()):
        type(self).seeded.append(([(d, np.asarray(x).copy()) for d, x in points], sorted(unsteady)))
        self._states = list(points)

    def solve(self, dp, first_failed=False, transient=None):
        type(self).solved.append(dp)
        type(self).calls.append((dp, first_failed, transient))
        if type(self).kill_at == dp and transient[1] is None:  # killed in its integration, after a checkpoint
            transient[0](type(self).STATE)
            raise KeyboardInterrupt
        self._states = [*getattr(self, "_states", []), (dp, np.full(3, dp))][-4:]
        import types

        return types.SimpleNamespace(
            Q=dp * 1e-12, converged=True, unsteady=False, Q_rms=math.nan, coupling_iterations=3, wall_time=1.0,
            max_slope=0.1, max_strain=0.01, contact_fraction=0.0, message="converged",
        )  # fmt: skip

    def converged_states(self):
        return [(d, np.asarray(x).copy()) for d, x in self._states]

    def membrane_maps(self):
        raise RuntimeError("no maps in the fake")


def test_a_resumed_sweep_seeds_its_predictor_with_the_stored_states(monkeypatch, tmp_path):
    """A sweep killed after its 5 and 10 kPa points and resumed from its file (the states written
    and read back by the comparison file) seeds the new solver with those states, of the same
    sign and below the first pressure left (an unsteady one marked so), before it solves 20 kPa;
    the negative branch, with nothing stored, is not seeded. The new points carry their own
    states for the next resume. Without stored states nothing is seeded (the old files)."""
    import fsi_knot.analysis.compare as C
    import fsi_knot.coupled.knot as K

    monkeypatch.setattr(K, "coupled_solver", lambda scene, comm: _FakeSolver())
    rung = Rung("lubrication", "fvk", "rigid", 0)
    sc, rect = Scene.paper("conforming"), load_scene("paper_rectifier")
    first = C.Curves(sc, rect, rung)
    first.sweep("[AB]", 1.2e6, (5e3, 10e3))
    first.points[1]["unsteady"] = True
    assert [p["_state"][0] for p in first.points] == [5e3, 10e3]
    write_comparison(tmp_path / "c.h5", {}, {}, points=first.points)
    stored = read_comparison(tmp_path / "c.h5")["points"]
    _FakeSolver.seeded.clear()
    _FakeSolver.solved.clear()
    again = C.Curves(sc, rect, rung, points=stored)
    pts = again.sweep("[AB]", 1.2e6, (5e3, 10e3, 20e3, -5e3))
    assert _FakeSolver.solved == [20e3, -5e3]
    assert len(_FakeSolver.seeded) == 1
    seeded, unsteady = _FakeSolver.seeded[0]
    assert [d for d, _ in seeded] == [5e3, 10e3] and unsteady == [10e3]
    np.testing.assert_array_equal(seeded[1][1], np.full(3, 10e3))
    assert pts[2]["_state"][0] == 20e3
    _FakeSolver.seeded.clear()
    bare = [{k: v for k, v in p.items() if k != "_state"} for p in stored]
    C.Curves(sc, rect, rung, points=bare).sweep("[AB]", 1.2e6, (5e3, 10e3, 20e3))
    assert _FakeSolver.seeded == []


def test_retry_failed_needs_resume_and_drops_the_failed_points(tmp_path, capsys):
    """`--retry-failed` without `--resume`: one line, exit 2, before any work. With it, the
    stored run's failed points are left out of what the resume starts from (so they are solved
    again), the converged ones kept."""
    import types

    from fsi_knot.cli import main
    from fsi_knot.cli.compare import _resume

    out = tmp_path / "c.h5"
    assert main(["compare-experiments", "--retry-failed", "--fidelity", "lubrication", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--retry-failed" in err[0] and not out.exists()
    pts = [
        {"knot": "[AB]", "dp": -2e4, "Q": -1e-7, "converged": True},
        {"knot": "[AB]", "dp": -4e4, "Q": math.nan, "converged": False},
    ]
    write_comparison(out, {"constant": "E"}, {}, points=pts)
    args = types.SimpleNamespace(target="rectifier_limit_minus", constant="E", retry_failed=False)
    assert [p["dp"] for p in _resume(out, args)[0]] == [-2e4, -4e4]
    args.retry_failed = True
    assert [p["dp"] for p in _resume(out, args)[0]] == [-2e4]


def test_a_killed_unsteady_point_continues_from_its_checkpoint(monkeypatch, tmp_path):
    """An unsteady point killed in its integration after a checkpoint: the state handed to
    `on_transient` goes through the comparison file (nested names, arrays intact) and the resumed
    sweep gives it back to that point's solve, its steady attempt not repeated
    (``first_failed``), its wall time counting the time before the kill; the other points are
    solved as usual, and once the point is stored no state is left in flight."""
    import time as _time

    import fsi_knot.analysis.compare as C
    import fsi_knot.coupled.knot as K

    monkeypatch.setattr(K, "coupled_solver", lambda scene, comm: _FakeSolver())
    rung = Rung("navier-stokes", "neo-hookean", "compliant", 0)
    sc, rect = Scene.paper("conforming"), load_scene("paper_rectifier")
    kept = []
    _FakeSolver.calls.clear()
    _FakeSolver.kill_at = 20e3
    monkeypatch.setattr(_time, "perf_counter", lambda: 100.0)
    first = C.Curves(sc, rect, rung, on_transient=kept.append)
    with pytest.raises(KeyboardInterrupt):
        first.sweep("[AB]", 1.2e6, (10e3, 20e3, -5e3))
    assert len(kept) == 1 and kept[0]["point"]["dp"] == 20e3 and kept[0]["elapsed"] == 0.0
    kept[0]["elapsed"] = 600.0
    write_comparison(tmp_path / "c.h5", {}, {}, points=first.points, transient=kept[0])
    d = read_comparison(tmp_path / "c.h5")
    t = d["transient"]
    assert t["point"] == {"knot": "[AB]", "rung": rung.name, "constant": "E", "value": 1.2e6, "dp": 20e3}
    assert t["elapsed"] == 600.0 and set(t["state"]) == set(_FakeSolver.STATE)
    for k, v in _FakeSolver.STATE.items():
        np.testing.assert_array_equal(t["state"][k], v)
    _FakeSolver.calls.clear()
    again = C.Curves(sc, rect, rung, points=d["points"], transient=t, on_transient=kept.append)
    pts = again.sweep("[AB]", 1.2e6, (10e3, 20e3, -5e3))
    (dp1, ff1, tr1), (dp2, ff2, tr2) = _FakeSolver.calls
    assert (dp1, ff1, dp2, ff2) == (20e3, True, -5e3, False)
    assert tr1[1] is t["state"] and tr2[1] is None
    assert pts[1]["wall_time"] == pytest.approx(601.0) and "resumed from a checkpoint" in pts[1]["message"]
    assert again.transient is None
    _FakeSolver.kill_at = None


def test_the_unsteady_budget_option_reaches_both_scenes_and_is_checked(monkeypatch, tmp_path, capsys):
    """``--unsteady-budget 20min``: both scenes (the numbered knots' and the rectifier's) are
    solved with ``numerics.unsteady_budget`` = 1200 s; without it they keep their own (0: none);
    a negative budget is one line naming the option and its range, exit 2, before any work."""
    import fsi_knot.analysis.compare as C
    from fsi_knot.cli import main

    seen = []

    def spy(scene, rectifier, *a, **k):
        seen.append((scene.numerics.unsteady_budget, rectifier.numerics.unsteady_budget))
        raise KeyboardInterrupt  # no work: the scenes are what this test looks at

    monkeypatch.setattr(C, "compare_experiments", spy)
    RUNG = ["--fidelity", "lubrication", "--membrane", "fvk", "--walls", "rigid", "--level", "0"]  # no auto probe
    for extra, want in ((["--unsteady-budget", "20min"], (1200.0, 1200.0)), ([], (0.0, 0.0))):
        seen.clear()
        out = tmp_path / f"c{len(extra)}.h5"
        argv = ["compare-experiments", *RUNG, "--no-progress", "-o", str(out), *extra]
        with pytest.raises(KeyboardInterrupt):
            main(argv)
        assert seen == [want]
    out = tmp_path / "bad.h5"
    assert main(["compare-experiments", "--unsteady-budget", "-5min", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--unsteady-budget" in err[0] and "[0, 1e+06] s" in err[0] and not out.exists()
