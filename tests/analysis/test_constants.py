"""The fitted constant across rungs (`fsi_knot.analysis.constants`): which correction moved it."""

import math

import pytest

from fsi_knot.analysis.constants import effects, read_fitted


def _attrs(fluid, membrane, walls, value, first, converged=True, level=0, sigma=1e3):
    name = f"{fluid}/{membrane}/{walls} L{level}"
    evals = [[1.2e6, first], [0.6e6, first / 2], [value, -6.8]]
    return {
        "rung": {"fluid": fluid, "membrane": membrane, "walls": walls, "level": level, "window": True, "name": name},
        "calibration": {
            "constant": "E",
            "stated": 1.2e6,
            "value": value,
            "sigma": sigma,
            "sigma_numerical": 10 * sigma,
            "target": "rectifier_limit_minus",
            "measured": -6.8,
            "precision": 0.05,
            "evaluations": evals,
            "converged": converged,
            "message": "" if converged else "calibration: no root",
        },
    }


def test_read_fitted_takes_the_stated_prediction_from_the_evaluation_at_the_stated_constant():
    f = read_fitted(_attrs("stokes", "fvk", "rigid", 0.8e6, -9.0))
    assert f.name == "stokes/fvk/rigid L0"
    assert f.value == 0.8e6 and f.stated_prediction == -9.0 and f.evaluations == 3
    with pytest.raises(ValueError, match="no calibration"):
        read_fitted({"rung": {}, "calibration": {}})


def test_a_failed_calibration_is_kept_without_a_value():
    f = read_fitted(_attrs("stokes", "fvk", "rigid", 0.8e6, -9.0, converged=False))
    assert not f.converged and math.isnan(f.value) and "no root" in f.message


def test_effects_pair_rungs_differing_in_one_part_in_the_sense_of_the_correction():
    base = read_fitted(_attrs("lubrication", "fvk", "rigid", 0.80e6, -9.6))
    stokes = read_fitted(_attrs("stokes", "fvk", "rigid", 0.90e6, -9.0))
    nh = read_fitted(_attrs("stokes", "neo-hookean", "rigid", 1.00e6, -8.0))
    both = read_fitted(_attrs("lubrication", "neo-hookean", "compliant", 2.0e6, -7.0))  # two parts from base
    e = effects([base, stokes, nh, both])
    got = {(x["correction"], x["from"], x["to"]): x for x in e}
    assert set(got) == {
        ("3D Stokes flow", "lubrication/fvk/rigid L0", "stokes/fvk/rigid L0"),
        ("finite strain", "stokes/fvk/rigid L0", "stokes/neo-hookean/rigid L0"),
    }
    s = got[("3D Stokes flow", "lubrication/fvk/rigid L0", "stokes/fvk/rigid L0")]
    assert s["ratio"] == pytest.approx(0.90 / 0.80)
    assert s["prediction_change"] == pytest.approx(-9.0 / -9.6 - 1)
    assert s["significant"]


def test_effects_leave_out_other_levels_failed_fits_and_changes_within_the_precision():
    a = read_fitted(_attrs("stokes", "fvk", "rigid", 1.0e6, -9.0, sigma=0.05e6))
    b = read_fitted(_attrs("stokes", "fvk", "compliant", 1.01e6, -8.9, sigma=0.05e6))
    c = read_fitted(_attrs("stokes", "neo-hookean", "rigid", 1.0e6, -9.0, level=1))
    d = read_fitted(_attrs("navier-stokes", "fvk", "rigid", 1.0e6, -9.0, converged=False))
    e = effects([a, b, c, d])
    assert [(x["correction"], x["significant"]) for x in e] == [("compliant walls", False)]
