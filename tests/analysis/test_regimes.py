"""Flow regimes of the stored Navier–Stokes points, and what `auto` says of them
(`fsi_knot.analysis.regimes`, docs/models/unsteady.md)."""

import json
from pathlib import Path

import pytest

from fsi_knot.analysis import fidelity
from fsi_knot.analysis.regimes import check_entries, expected_regime, point_regime, regime_text, run_regimes
from fsi_knot.core.errors import InputError
from fsi_knot.core.resources import flow_regimes

ROOT = Path(__file__).resolve().parents[2]


def entry(level, regimes, membrane="neo-hookean", walls="compliant", shape="conforming"):
    """A stored run: ``regimes`` = {dp (kPa): "s" | "u" | "f"}."""
    names = {"s": "steady", "u": "unsteady", "f": "failed"}
    return {
        "run": f"paper_{shape}/k12/navier-stokes_L{level}",
        "shape": shape,
        "level": level,
        "membrane": membrane,
        "walls": walls,
        "points": [{"dp": 1e3 * d, "regime": names[r], "time": 60.0} for d, r in sorted(regimes.items())],
    }


def test_a_points_regime_is_its_converged_and_unsteady_flags():
    assert point_regime(True, False) == "steady"
    assert point_regime(True, True) == "unsteady"
    assert point_regime(False, False) == point_regime(False, True) == "failed"


def test_the_expected_regime_comes_from_the_same_choices_at_the_nearest_level():
    """Steady to 24 kPa, unsteady from 28, failed from 32 on level 0; a level-1 sweep gets the
    level-0 run (not exact) when that is all there is, its own when stored; a sweep that stops
    below the unsteady pressure expects none; another membrane law or walls: not known."""
    l0 = entry(0, {0: "s", 12: "s", 24: "s", 28: "u", 32: "f", 36: "f"})
    l2 = entry(2, {0: "s", 40: "s"})
    r = expected_regime([l0], "conforming", 1, "neo-hookean", "compliant", 40e3)
    assert (r["level"], r["exact"]) == (0, False)
    assert (r["steady_to"], r["unsteady_from"], r["failed_from"]) == (24e3, 28e3, 32e3)
    text = regime_text(r, 40e3)
    assert "unsteady from 28 kPa" in text and "failed from 32 kPa" in text and "nothing stored from 36 to 40" in text
    low = expected_regime([l0], "conforming", 0, "neo-hookean", "compliant", 24e3)
    assert low["exact"] and low["unsteady_from"] is None and low["failed_from"] is None
    assert "unsteady" not in regime_text(low, 24e3)
    assert expected_regime([l0, l2], "conforming", 2, "neo-hookean", "compliant", 40e3)["steady_to"] == 40e3
    assert expected_regime([l0], "conforming", 0, "fvk", "compliant", 40e3) is None
    assert expected_regime([l0], "rectangular", 0, "neo-hookean", "compliant", 40e3) is None
    assert "not known" in regime_text(None, 40e3)
    # a reversed sweep reads the same magnitudes
    assert expected_regime([l0], "conforming", 0, "neo-hookean", "compliant", -30e3)["unsteady_from"] == 28e3


def test_the_shipped_regimes_are_those_of_the_archived_runs():
    """`make regimes` wrote the shipped file from archive/top_rung*.h5: it cannot drift from them."""
    got = [e for path in sorted((ROOT / "archive").glob("top_rung*.h5")) for e in run_regimes(path)]
    shipped = check_entries(flow_regimes())
    assert json.loads(json.dumps(got)) == shipped
    assert {e["shape"] for e in shipped} == {"conforming", "rectangular"}


def test_malformed_regimes_are_refused_by_name():
    with pytest.raises(InputError, match="regime 'settled'"):
        bad = entry(0, {4: "s"})
        bad["points"][0]["regime"] = "settled"
        check_entries([bad])
    with pytest.raises(InputError, match="without 'walls'"):
        check_entries([{k: v for k, v in entry(0, {4: "s"}).items() if k != "walls"}])


def test_auto_says_from_where_its_navier_stokes_points_need_the_unsteady_rung(monkeypatch):
    """A Navier-Stokes choice carries the stored regime of its section, membrane law and walls,
    and says it in its reasons (a warning where points failed); a choice below Navier-Stokes
    carries none."""
    from test_fidelity import SUMMARY, probe, scene

    l0 = entry(0, {4: "s", 8: "u", 12: "f"}, membrane="fvk", walls="compliant")
    monkeypatch.setattr(fidelity, "flow_regimes", lambda: [l0])
    sc = scene(0.02, dp_max=8e3)
    c = fidelity.choose_fidelity(sc, SUMMARY, probe=probe(sc, 40.0, 0.3))
    assert (c.fluid, c.level, c.membrane, c.walls) == ("navier-stokes", 0, "fvk", "compliant")
    assert c.regime["unsteady_from"] == 8e3 and c.regime["failed_from"] is None and c.regime["exact"]
    assert any("unsteady from 8 kPa" in line for line in c.reasons)
    low = scene(0.5, dp_max=8e3)
    c = fidelity.choose_fidelity(low, SUMMARY, probe=probe(low, 40.0, 0.3))
    assert c.fluid != "navier-stokes" and c.regime is None
