"""`compare-experiments --constant prestress`: a membrane pre-stress N0 as the calibrated constant
(`fsi_knot.analysis.compare`: stated_constant, with_constant, prestress_scale, calibrate_constant):
the start of its secant, its recovery of a known N0, its refusal of a target no N0 > 0 reaches."""

import math

import pytest

from fsi_knot.analysis.compare import (
    CONSTANTS,
    calibrate_constant,
    prestress_scale,
    stated_constant,
    with_constant,
)
from fsi_knot.core.errors import InputError, SolverError
from fsi_knot.core.params import Membrane
from fsi_knot.core.scene import Scene, load_scene
from fsi_knot.membrane import reference as R
from fsi_knot.results.comparison import read_comparison


def test_prestress_is_a_constant_of_the_membrane_only():
    sc = Scene.paper("conforming")
    assert stated_constant(sc, "prestress") == 0.0
    tense = with_constant(sc, "prestress", 2.5)
    assert tense.device.membrane.prestress == 2.5 and stated_constant(tense, "prestress") == 2.5
    assert tense.device.membrane.replace(prestress=0.0) == sc.device.membrane
    assert tense.device.walls == sc.device.walls and tense.device.upper == sc.device.upper
    with pytest.raises(InputError, match="membrane.prestress"):
        with_constant(sc, "prestress", -1.0)


def test_the_cli_offers_every_constant():
    from fsi_knot.cli.compare import CONSTANT_CHOICES

    assert CONSTANT_CHOICES == tuple(CONSTANTS) and "prestress" in CONSTANTS
    assert CONSTANTS["prestress"][1] == "N/m"


def test_prestress_scale_is_the_tension_of_the_stretched_strip():
    """The start of the secant: the tension the membrane's own stretching carries at the target's
    pressure (the long strip's stretching limit); the exact strip with bending has 6 % less at
    40 kPa, and with N0 equal to the scale the strip's deflection falls by about 1.47 (the
    stretching limit: (T − N0) T² = T_el³, with N0 = T_el T = 1.4656 T_el)."""
    sc = load_scene("paper_rectifier")
    m, w = sc.device.membrane, min(sc.device.upper.width, sc.device.lower.width)
    N = prestress_scale(sc, 40e3)
    assert N == pytest.approx(15.1, rel=0.01)
    strip = R.strip_solution(40e3, m, w)
    assert strip.tension == pytest.approx(N, rel=0.08)
    tense = R.strip_solution(40e3, Membrane(prestress=N), w)
    assert strip.center_deflection / tense.center_deflection == pytest.approx(1.4656, rel=0.03)
    assert prestress_scale(sc, -40e3) == N and prestress_scale(sc, 5e3) == pytest.approx(N / 4, rel=1e-12)


# ------------------------------------------------------------------------------ the secant from 0
def _stiffening(y_inf=-11.2, y_zero=-9.6, N_half=2.0):
    """A flow that a pre-stress raises from y_zero (N0 = 0) towards y_inf, as the rectifier's Q-."""
    return lambda N: y_inf + (y_zero - y_inf) / (1.0 + N / N_half)


@pytest.mark.parametrize("N_true", [0.05, 3.0, 40.0])
def test_the_prestress_secant_recovers_a_known_value_from_its_scale(N_true):
    f = _stiffening()
    target = f(N_true)
    x, evals, slope = calibrate_constant(f, target, "prestress", 0.0, f(0.0), 15.1, rtol=1e-10, max_evaluations=30)
    assert x == pytest.approx(N_true, rel=1e-6)
    assert evals[0] == (0.0, f(0.0)) and evals[1][0] == 15.1  # f(0) is kept, the secant starts at the scale
    assert all(x > 0 for x, _ in evals[1:]) and math.isfinite(slope) and slope != 0


def test_the_prestress_secant_refuses_a_target_that_asks_for_a_softer_membrane():
    f = _stiffening()
    calls = []

    def counted(N):
        calls.append(N)
        return f(N)

    with pytest.raises(SolverError, match="no pre-stress"):
        calibrate_constant(counted, -6.8, "prestress", 0.0, f(0.0), scale=15.1)
    assert calls == [15.1]  # one evaluation: the scale
    # f(0) on the target: N0 = 0 is the fit, with no further evaluation
    x, evals, slope = calibrate_constant(counted, f(0.0), "prestress", 0.0, f(0.0), scale=15.1)
    assert x == 0.0 and evals == [(0.0, f(0.0))] and math.isnan(slope) and calls == [15.1]
    # a root below scale / 1000 is outside the secant's bounds
    with pytest.raises(SolverError, match="outside"):
        calibrate_constant(f, f(1e-4), "prestress", 0.0, f(0.0), scale=15.1, rtol=1e-12, max_evaluations=30)
    with pytest.raises(InputError, match="start"):
        calibrate_constant(f, -10.0, "prestress", 0.0, f(0.0), scale=0.0)


def test_e_and_tau_still_start_at_the_stated_value():
    f = lambda E: -6.8 * (E / 0.2e6) ** 0.6  # noqa: E731
    x, evals, _ = calibrate_constant(f, -6.8, "E", 1.2e6, f(1.2e6), scale=15.1, rtol=1e-10)
    assert x == pytest.approx(0.2e6, rel=1e-9) and evals[0][0] == 1.2e6


# ------------------------------------------------------------------------------ the rung itself
def _synthetic(monkeypatch, value):
    """The shipped data with the rectifier's Q- replaced by ``value`` (ml/min)."""
    import dataclasses

    import fsi_knot.analysis.compare as C
    from fsi_knot.analysis.experiments import Experiments

    ex = C.shipped_experiments()
    synthetic = Experiments(
        ex.schema, tuple(dataclasses.replace(e, value=value) if e.id == C.DEFAULT_TARGET else e for e in ex)
    )
    monkeypatch.setattr(C, "shipped_experiments", lambda: synthetic)


ARGV = ["compare-experiments", "--fidelity", "lubrication", "--membrane", "fvk", "--walls", "rigid", "--level", "0"]


@pytest.mark.slow
def test_calibration_recovers_a_known_prestress(tmp_path, monkeypatch, capsys):
    """The verification of a pre-stress calibration: a synthetic "measurement" of the rectifier's Q-
    made by the same rung (lubrication L0, FvK, rigid walls) at N0 = 3 N/m replaces the printed
    -6.8 ml/min; `compare-experiments --constant prestress --calibrate-only`, from the stated N0 = 0
    and the start 15 N/m (`prestress_scale` at 40 kPa), recovers 3 N/m within the calibration's
    tolerance (rtol 1e-3 in Q, over the slope d ln|Q|/d ln N0, measured 0.03-0.06)."""
    import fsi_knot.analysis.compare as C
    from fsi_knot.cli import main

    monkeypatch.setattr(C, "RECTIFIER_GRID", (20.0, 40.0))  # two points per sweep: enough for Q(-40 kPa)
    N_true = 3.0
    rung = C.Rung("lubrication", "fvk", "rigid", 0)
    curves = C.Curves(load_scene("paper_conforming"), load_scene("paper_rectifier"), rung, constant="prestress")
    Q_true = curves.sweep("[AB]", N_true, (-20e3, -40e3))[-1]["Q"]
    _synthetic(monkeypatch, Q_true / C.ML_MIN)
    out = tmp_path / "cal.h5"
    assert main([*ARGV, "--constant", "prestress", "--calibrate-only", "-o", str(out), "--no-progress"]) == 0
    d = read_comparison(out)
    cal = d["attrs"]["calibration"]
    assert cal["converged"] and cal["constant"] == "prestress" and cal["stated"] == 0.0
    assert cal["value"] == pytest.approx(N_true, rel=1.5e-3 / abs(cal["slope"]))
    assert cal["evaluations"][0][0] == 0.0 and all(x > 0 for x, _ in cal["evaluations"][1:])
    assert cal["sigma"] > 0 and cal["rung"] == rung.name == d["attrs"]["rung_name"]
    assert {p["constant"] for p in d["points"]} == {"prestress"} and d["attrs"]["status"] == "done"
    assert "prestress fitted to" in capsys.readouterr().out


@pytest.mark.slow
def test_the_printed_rectifier_limit_asks_for_no_prestress(tmp_path, monkeypatch, capsys):
    """The printed Q- = -6.8 ml/min on lubrication L0 / FvK / rigid: N0 = 0 gives -9.6 ml/min and a
    pre-stress makes |Q-| larger (-11.2 at 15 N/m), so no N0 > 0 fits; the run says so after one
    evaluation beyond the stated one, and keeps its file (status done, calibration not converged)."""
    import fsi_knot.analysis.compare as C
    from fsi_knot.cli import main

    monkeypatch.setattr(C, "RECTIFIER_GRID", (20.0, 40.0))
    out = tmp_path / "cal.h5"
    assert main([*ARGV, "--constant", "prestress", "--calibrate-only", "-o", str(out), "--no-progress"]) == 0
    cal = read_comparison(out)["attrs"]["calibration"]
    assert not cal["converged"] and "no pre-stress" in cal["message"]
    assert "prestress: calibration failed" in capsys.readouterr().out
